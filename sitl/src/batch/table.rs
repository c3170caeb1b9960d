//! `batch.parquet`: the rows of a batch as an Apache Parquet table, one row per run, the
//! columns of `batch.csv` (flat, same names) with full precision: every float is the
//! run's `f64`, so a merge that reads shards back writes the same `batch.csv` as the
//! unsharded run.
//!
//! Written with the `parquet` crate's column writer and read back with its record reader
//! (no Arrow arrays: the feature set is kept small, see `Cargo.toml`); pandas, polars,
//! DuckDB and pyarrow read the file as any other. Uncompressed, one row group.
//!
//! Types: `run` and `seed` UINT_64; `completed` and `burst` BOOLEAN; measurements DOUBLE
//! (NaN where the CSV has an empty field); per target `k`: `target{k}_status` a string
//! (`reached`, `out_of_reach`, `not_reached`, `not_commanded`) and the rest optional
//! (null when the target was not commanded, or was not reached, or has no report).
//!
//! One source of truth: [`COLUMNS`] is the schema, [`cells_of`] and [`row_of_cells`] the
//! two directions, tested as a round trip.

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use parquet::basic::{ConvertedType, LogicalType, Repetition, Type as Physical};
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::record::Field;
use parquet::schema::types::Type;

use super::{BatchRow, MAX_TARGETS, Physics, TargetOutcome};
use crate::report::ReportError;

/// The file name beside `batch.csv`.
pub const FILE_NAME: &str = "batch.parquet";

/// What a column holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    U64,
    Bool,
    /// A required double (NaN allowed).
    F64,
    /// A nullable double.
    OptF64,
    /// A required UTF-8 string.
    Str,
    /// A nullable UTF-8 string.
    OptStr,
}

/// One value of a row.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    U64(u64),
    Bool(bool),
    F64(Option<f64>),
    Str(Option<String>),
}

/// The columns of the run, before the target groups.
const RUN_COLUMNS: [(&str, Kind); 14] = [
    ("run", Kind::U64),
    ("seed", Kind::U64),
    ("completed", Kind::Bool),
    ("burst", Kind::Bool),
    ("sim_time_s", Kind::F64),
    ("max_dp_pa", Kind::F64),
    ("max_blower_flow_kgs", Kind::F64),
    ("max_vertical_speed_ms", Kind::F64),
    ("max_overshoot_m", Kind::F64),
    ("dp_bias_pa", Kind::F64),
    ("final_helium_superheat_k", Kind::F64),
    ("min_dp_pa", Kind::F64),
    ("blower_energy_kwh", Kind::F64),
    ("min_battery_soc", Kind::F64),
];

/// The columns of target `k` (1-based in the name), after [`RUN_COLUMNS`].
const TARGET_COLUMNS: [(&str, Kind); 8] = [
    ("m", Kind::OptF64),
    ("status", Kind::Str),
    ("reached_s", Kind::OptF64),
    ("closest_m", Kind::OptF64),
    ("neutral_dp_pa", Kind::OptF64),
    ("physics", Kind::OptStr),
    ("why", Kind::OptStr),
    ("hold_rms_m", Kind::OptF64),
];

/// The table's columns, in order.
pub fn columns() -> Vec<(String, Kind)> {
    let mut c: Vec<(String, Kind)> = RUN_COLUMNS
        .iter()
        .map(|(n, k)| (n.to_string(), *k))
        .collect();
    for t in 1..=MAX_TARGETS {
        c.extend(
            TARGET_COLUMNS
                .iter()
                .map(|(n, k)| (format!("target{t}_{n}"), *k)),
        );
    }
    c
}

/// The values of `r` in the order of [`columns`].
pub fn cells_of(r: &BatchRow) -> Vec<Cell> {
    let f = |v: f64| Cell::F64(Some(v));
    let mut c = vec![
        Cell::U64(r.run as u64),
        Cell::U64(r.seed),
        Cell::Bool(r.completed),
        Cell::Bool(r.burst),
        f(r.sim_time_s),
        f(r.max_dp_pa),
        f(r.max_blower_flow_kgs),
        f(r.max_vertical_speed_ms),
        f(r.max_overshoot_m),
        f(r.dp_bias_pa),
        f(r.helium_superheat_k),
        f(r.min_dp_pa),
        f(r.blower_energy_kwh),
        f(r.min_battery_soc),
    ];
    for k in 0..MAX_TARGETS {
        match r.targets.get(k) {
            Some(t) => c.extend([
                f(t.altitude_m),
                Cell::Str(Some(t.status().to_string())),
                Cell::F64(t.reached_at_s),
                f(t.closest_m),
                f(t.neutral_dp_pa),
                Cell::Str(Some(t.physics.name().to_string())),
                Cell::Str(t.report.clone()),
                Cell::F64(t.hold_error_m),
            ]),
            None => c.extend([
                Cell::F64(None),
                Cell::Str(Some("not_commanded".into())),
                Cell::F64(None),
                Cell::F64(None),
                Cell::F64(None),
                Cell::Str(None),
                Cell::Str(None),
                Cell::F64(None),
            ]),
        }
    }
    c
}

/// The row back from its values ([`cells_of`]'s inverse); `Err` names the column that
/// is missing or of the wrong type.
pub fn row_of_cells(c: &[Cell]) -> Result<BatchRow, String> {
    let names = columns();
    if c.len() != names.len() {
        return Err(format!("{} columns, expected {}", c.len(), names.len()));
    }
    let wrong = |i: usize| format!("column {} has the wrong type", names[i].0);
    let u = |i: usize| match &c[i] {
        Cell::U64(v) => Ok(*v),
        _ => Err(wrong(i)),
    };
    let b = |i: usize| match &c[i] {
        Cell::Bool(v) => Ok(*v),
        _ => Err(wrong(i)),
    };
    let of = |i: usize| match &c[i] {
        Cell::F64(v) => Ok(*v),
        _ => Err(wrong(i)),
    };
    let f = |i: usize| of(i)?.ok_or_else(|| format!("column {} is null", names[i].0));
    let s = |i: usize| match &c[i] {
        Cell::Str(v) => Ok(v.clone()),
        _ => Err(wrong(i)),
    };
    let mut targets = Vec::new();
    for k in 0..MAX_TARGETS {
        let o = RUN_COLUMNS.len() + k * TARGET_COLUMNS.len();
        let Some(altitude_m) = of(o)? else {
            continue;
        };
        let physics_name = s(o + 5)?.unwrap_or_default();
        let physics = Physics::from_name(&physics_name).ok_or_else(|| {
            format!(
                "column {}: `{physics_name}` is not a physics class",
                names[o + 5].0
            )
        })?;
        targets.push(TargetOutcome {
            altitude_m,
            reached_at_s: of(o + 2)?,
            report: s(o + 6)?,
            closest_m: f(o + 3)?,
            neutral_dp_pa: f(o + 4)?,
            physics,
            hold_error_m: of(o + 7)?,
        });
    }
    Ok(BatchRow {
        run: usize::try_from(u(0)?).map_err(|_| wrong(0))?,
        seed: u(1)?,
        completed: b(2)?,
        burst: b(3)?,
        sim_time_s: f(4)?,
        max_dp_pa: f(5)?,
        max_blower_flow_kgs: f(6)?,
        max_vertical_speed_ms: f(7)?,
        max_overshoot_m: f(8)?,
        dp_bias_pa: f(9)?,
        helium_superheat_k: f(10)?,
        min_dp_pa: f(11)?,
        blower_energy_kwh: f(12)?,
        min_battery_soc: f(13)?,
        targets,
    })
}

/// `batch.parquet` could not be read back (missing, not Parquet, or not a batch table).
#[derive(Debug, thiserror::Error)]
#[error("cannot read {}: {message}", path.display())]
pub struct ReadError {
    pub path: std::path::PathBuf,
    pub message: String,
}

fn read_err(path: &Path, e: impl std::fmt::Display) -> ReadError {
    ReadError {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn parquet_err(path: &Path, e: impl std::fmt::Display) -> ReportError {
    ReportError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(e.to_string()),
    }
}

fn schema() -> Result<Type, parquet::errors::ParquetError> {
    let fields = columns()
        .into_iter()
        .map(|(name, kind)| {
            let (physical, repetition) = match kind {
                Kind::U64 => (Physical::INT64, Repetition::REQUIRED),
                Kind::Bool => (Physical::BOOLEAN, Repetition::REQUIRED),
                Kind::F64 => (Physical::DOUBLE, Repetition::REQUIRED),
                Kind::OptF64 => (Physical::DOUBLE, Repetition::OPTIONAL),
                Kind::Str => (Physical::BYTE_ARRAY, Repetition::REQUIRED),
                Kind::OptStr => (Physical::BYTE_ARRAY, Repetition::OPTIONAL),
            };
            let mut t = Type::primitive_type_builder(&name, physical).with_repetition(repetition);
            t = match kind {
                Kind::U64 => t
                    .with_logical_type(Some(LogicalType::integer(64, false)))
                    .with_converted_type(ConvertedType::UINT_64),
                Kind::Str | Kind::OptStr => t
                    .with_logical_type(Some(LogicalType::String))
                    .with_converted_type(ConvertedType::UTF8),
                _ => t,
            };
            t.build().map(Arc::new)
        })
        .collect::<Result<Vec<_>, _>>()?;
    Type::group_type_builder("batch")
        .with_fields(fields)
        .build()
}

/// Writes `rows` to `dir/batch.parquet`.
pub fn write_parquet(dir: &Path, rows: &[BatchRow]) -> Result<std::path::PathBuf, ReportError> {
    let path = dir.join(FILE_NAME);
    let file = File::create(&path).map_err(|source| ReportError::Io {
        path: path.clone(),
        source,
    })?;
    let e = |err: parquet::errors::ParquetError| parquet_err(&path, err);
    let cells: Vec<Vec<Cell>> = rows.iter().map(cells_of).collect();
    let props = Arc::new(WriterProperties::builder().build());
    let mut writer =
        SerializedFileWriter::new(file, Arc::new(schema().map_err(e)?), props).map_err(e)?;
    if !rows.is_empty() {
        let mut group = writer.next_row_group().map_err(e)?;
        let mut i = 0;
        while let Some(mut col) = group.next_column().map_err(e)? {
            let present: Vec<i16> = cells
                .iter()
                .map(|c| match &c[i] {
                    Cell::F64(None) | Cell::Str(None) => 0,
                    _ => 1,
                })
                .collect();
            let defs =
                matches!(columns()[i].1, Kind::OptF64 | Kind::OptStr).then_some(&present[..]);
            match columns()[i].1 {
                Kind::U64 => {
                    let v: Vec<i64> = cells
                        .iter()
                        .filter_map(|c| match &c[i] {
                            // UINT_64: the bits of the u64 in an INT64.
                            Cell::U64(x) => Some(*x as i64),
                            _ => None,
                        })
                        .collect();
                    col.typed::<Int64Type>()
                        .write_batch(&v, None, None)
                        .map_err(e)?;
                }
                Kind::Bool => {
                    let v: Vec<bool> = cells
                        .iter()
                        .filter_map(|c| match &c[i] {
                            Cell::Bool(x) => Some(*x),
                            _ => None,
                        })
                        .collect();
                    col.typed::<BoolType>()
                        .write_batch(&v, None, None)
                        .map_err(e)?;
                }
                Kind::F64 | Kind::OptF64 => {
                    let v: Vec<f64> = cells
                        .iter()
                        .filter_map(|c| match &c[i] {
                            Cell::F64(x) => *x,
                            _ => None,
                        })
                        .collect();
                    col.typed::<DoubleType>()
                        .write_batch(&v, defs, None)
                        .map_err(e)?;
                }
                Kind::Str | Kind::OptStr => {
                    let v: Vec<ByteArray> = cells
                        .iter()
                        .filter_map(|c| match &c[i] {
                            Cell::Str(Some(x)) => Some(ByteArray::from(x.as_str())),
                            _ => None,
                        })
                        .collect();
                    col.typed::<ByteArrayType>()
                        .write_batch(&v, defs, None)
                        .map_err(e)?;
                }
            }
            col.close().map_err(e)?;
            i += 1;
        }
        group.close().map_err(e)?;
    }
    writer.close().map_err(e)?;
    Ok(path)
}

/// Reads the rows of `dir/batch.parquet`, in the file's order.
pub fn read_parquet(dir: &Path) -> Result<Vec<BatchRow>, ReadError> {
    let path = dir.join(FILE_NAME);
    let file = File::open(&path).map_err(|err| read_err(&path, err))?;
    let e = |err: parquet::errors::ParquetError| read_err(&path, err);
    let reader = SerializedFileReader::new(file).map_err(e)?;
    let names = columns();
    let mut rows = Vec::new();
    for row in reader.get_row_iter(None).map_err(e)? {
        let row = row.map_err(e)?;
        let mut cells = Vec::with_capacity(names.len());
        let fields: Vec<(&String, &Field)> = row.get_column_iter().collect();
        for (name, kind) in &names {
            let field = fields
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, f)| *f)
                .ok_or_else(|| read_err(&path, format!("column {name} missing")))?;
            let cell = match (kind, field) {
                (Kind::U64, Field::ULong(v)) => Cell::U64(*v),
                (Kind::Bool, Field::Bool(v)) => Cell::Bool(*v),
                (Kind::F64 | Kind::OptF64, Field::Double(v)) => Cell::F64(Some(*v)),
                (Kind::OptF64, Field::Null) => Cell::F64(None),
                (Kind::Str | Kind::OptStr, Field::Str(v)) => Cell::Str(Some(v.clone())),
                (Kind::OptStr, Field::Null) => Cell::Str(None),
                _ => {
                    return Err(read_err(
                        &path,
                        format!("column {name}: unexpected value {field:?}"),
                    ));
                }
            };
            cells.push(cell);
        }
        rows.push(row_of_cells(&cells).map_err(|m| read_err(&path, m))?);
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(run: usize, targets: usize) -> BatchRow {
        BatchRow {
            run,
            seed: u64::MAX - run as u64,
            completed: run.is_multiple_of(2),
            burst: false,
            sim_time_s: 18_365.1 + run as f64 / 3.0,
            max_dp_pa: 494.812_345_678_9,
            max_blower_flow_kgs: 0.5,
            max_vertical_speed_ms: 3.7,
            max_overshoot_m: 1.9,
            dp_bias_pa: -1.25,
            helium_superheat_k: 2.0 / 3.0,
            min_dp_pa: f64::NAN,
            blower_energy_kwh: 0.55,
            min_battery_soc: 0.88,
            targets: (0..targets)
                .map(|k| TargetOutcome {
                    altitude_m: 20_000.0 - 5_000.0 * k as f64,
                    reached_at_s: (k != 1).then_some(7_169.0 + k as f64),
                    report: (k == 1).then(|| "holding 10846 m, \"ceiling\"".to_string()),
                    closest_m: 10_846.5,
                    neutral_dp_pa: 501.25,
                    physics: [Physics::UnderCeiling, Physics::BeyondLimit][k % 2],
                    hold_error_m: (k != 1).then_some(0.83),
                })
                .collect(),
        }
    }

    fn same(a: &BatchRow, b: &BatchRow) -> bool {
        // NaN != NaN: compare the bits of the fields that may be NaN.
        a.min_dp_pa.to_bits() == b.min_dp_pa.to_bits()
            && BatchRow {
                min_dp_pa: 0.0,
                ..a.clone()
            } == BatchRow {
                min_dp_pa: 0.0,
                ..b.clone()
            }
    }

    #[test]
    fn cells_round_trip_every_field() {
        for t in 0..=MAX_TARGETS {
            let r = row(3, t);
            let c = cells_of(&r);
            assert_eq!(c.len(), columns().len());
            assert!(same(&row_of_cells(&c).unwrap(), &r), "{t} targets");
        }
    }

    #[test]
    fn the_file_round_trips_bit_for_bit_and_has_the_csv_names() {
        let dir = tempfile::tempdir().unwrap();
        let rows: Vec<BatchRow> = (0..5).map(|i| row(i, i % 4)).collect();
        write_parquet(dir.path(), &rows).unwrap();
        let back = read_parquet(dir.path()).unwrap();
        assert_eq!(back.len(), rows.len());
        for (a, b) in back.iter().zip(&rows) {
            assert!(same(a, b), "{a:?}\n{b:?}");
        }
        let csv_header = super::super::csv_header();
        for (name, _) in columns() {
            assert!(csv_header.split(',').any(|h| h == name), "{name}");
        }
        assert_eq!(csv_header.split(',').count(), columns().len());
    }

    #[test]
    fn an_empty_batch_writes_a_readable_file() {
        let dir = tempfile::tempdir().unwrap();
        write_parquet(dir.path(), &[]).unwrap();
        assert!(read_parquet(dir.path()).unwrap().is_empty());
    }

    #[test]
    fn a_file_that_is_not_a_batch_table_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let e = read_parquet(dir.path()).unwrap_err().to_string();
        assert!(
            e.starts_with("cannot read ") && e.contains("batch.parquet"),
            "{e}"
        );
        write_parquet(dir.path(), &[row(0, 1)]).unwrap();
        let bytes = std::fs::read(dir.path().join(FILE_NAME)).unwrap();
        for cut in [bytes.len() / 2, 3] {
            std::fs::write(dir.path().join(FILE_NAME), &bytes[..cut]).unwrap();
            let e = read_parquet(dir.path()).unwrap_err().to_string();
            assert!(e.contains("batch.parquet: "), "{e}");
        }
        std::fs::write(dir.path().join(FILE_NAME), vec![7u8; 4096]).unwrap();
        assert!(read_parquet(dir.path()).is_err());
    }

    #[test]
    fn a_wrong_type_names_the_column() {
        let mut c = cells_of(&row(0, 1));
        c[5] = Cell::Bool(true);
        assert!(row_of_cells(&c).unwrap_err().contains("max_dp_pa"));
        let mut c = cells_of(&row(0, 1));
        c[RUN_COLUMNS.len() + 5] = Cell::Str(Some("sideways".into()));
        assert!(row_of_cells(&c).unwrap_err().contains("target1_physics"));
    }
}
