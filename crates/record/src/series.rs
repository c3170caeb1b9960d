//! [`TimeSeries`]: the sampled record of a run, as named `f64` columns with units, and its
//! CSV writers.
//!
//! Storage is column-major (one `Vec<f64>` per column) because every consumer after the
//! run (plots, summaries) reads whole columns; the CSV writer walks it row by row through
//! a `BufWriter`, so writing 20,000 rows x 60 columns is a single pass with no
//! intermediate string of the whole file. A run that must not keep its samples in memory
//! can write rows as they come with [`CsvStream`] instead; both produce the same bytes.
//!
//! # CSV format
//! - Header: the column headers `name_unit` (or `name` for an empty unit), comma
//!   separated. Names and units are `[A-Za-z0-9_]`, so no field ever needs quoting.
//! - Values: the shortest text that parses back to the same `f64` (Rust's `{:?}`:
//!   `0.1`, `100.0`, `1e-7`), `inf` / `-inf` for infinities, and an empty field for NaN,
//!   which throughout this crate means "not available at this sample".
//! - Line ends are `\n`.

use std::collections::HashMap;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::ReportError;

/// Buffer of the CSV writers: large enough that a 60-column row (~1 KiB) never spans many
/// system calls, small enough not to matter next to the data.
const CSV_BUFFER_BYTES: usize = 256 * 1024;

/// Refers to one column of the [`TimeSeries`] that returned it; cheap to copy, so a
/// simulation loop can set cells without looking names up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ColumnId(usize);

impl ColumnId {
    /// Position of the column, in the order the columns were added (= CSV order).
    pub fn index(self) -> usize {
        self.0
    }
}

#[derive(Debug, Clone, PartialEq)]
struct Column {
    header: String,
    unit: String,
    values: Vec<f64>,
}

/// Named `f64` columns of equal length, one row per sample.
///
/// Columns are known by their header `name_unit` (`altitude_m`). A column added after
/// rows were pushed is back-filled with NaN, and a row started with [`TimeSeries::row`]
/// holds NaN in every cell that is not set, so "this quantity was not available" is
/// always NaN, never a made-up zero.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TimeSeries {
    columns: Vec<Column>,
    by_header: HashMap<String, usize>,
    rows: usize,
}

/// The row just appended by [`TimeSeries::row`]; every cell starts as NaN.
#[derive(Debug)]
pub struct RowMut<'a> {
    series: &'a mut TimeSeries,
}

impl RowMut<'_> {
    /// Sets one cell of this row.
    ///
    /// # Panics
    /// If `id` was returned by another series and is out of range for this one (a
    /// programming error, not a data error).
    pub fn set(&mut self, id: ColumnId, value: f64) -> &mut Self {
        let values = &mut self.series.columns[id.0].values;
        if let Some(last) = values.last_mut() {
            *last = value;
        }
        self
    }
}

/// The header of a column: `name_unit`, or `name` when the unit is empty.
fn header_of(name: &str, unit: &str) -> String {
    if unit.is_empty() {
        name.to_owned()
    } else {
        format!("{name}_{unit}")
    }
}

fn is_header_safe(s: &str) -> bool {
    s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_')
}

impl TimeSeries {
    /// An empty series with no columns.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a column named `name` with unit `unit` (both `[A-Za-z0-9_]`, the unit may be
    /// empty for a dimensionless or enumerated quantity); its header is `name_unit`.
    ///
    /// Existing rows get NaN in the new column.
    pub fn add_column(&mut self, name: &str, unit: &str) -> Result<ColumnId, ReportError> {
        if name.is_empty() || !is_header_safe(name) || !is_header_safe(unit) {
            return Err(ReportError::InvalidColumnName {
                name: name.to_owned(),
                unit: unit.to_owned(),
            });
        }
        let header = header_of(name, unit);
        if self.by_header.contains_key(&header) {
            return Err(ReportError::DuplicateColumn { header });
        }
        let id = ColumnId(self.columns.len());
        let mut values = Vec::with_capacity(self.rows.max(self.capacity_hint()));
        values.resize(self.rows, f64::NAN);
        self.by_header.insert(header.clone(), id.0);
        self.columns.push(Column {
            header,
            unit: unit.to_owned(),
            values,
        });
        Ok(id)
    }

    fn capacity_hint(&self) -> usize {
        self.columns.first().map_or(0, |c| c.values.capacity())
    }

    /// Reserves room for `additional` more rows in every column.
    pub fn reserve(&mut self, additional: usize) {
        for column in &mut self.columns {
            column.values.reserve(additional);
        }
    }

    /// Appends one row, given in column order (the order of [`TimeSeries::add_column`]).
    pub fn push_row(&mut self, row: &[f64]) -> Result<(), ReportError> {
        if row.len() != self.columns.len() {
            return Err(ReportError::RowLength {
                expected: self.columns.len(),
                got: row.len(),
            });
        }
        for (column, &value) in self.columns.iter_mut().zip(row) {
            column.values.push(value);
        }
        self.rows += 1;
        Ok(())
    }

    /// Appends a row of NaN and returns it for setting cells by [`ColumnId`]:
    ///
    /// ```
    /// # use balloon_record::TimeSeries;
    /// let mut ts = TimeSeries::new();
    /// let t = ts.add_column("time", "s").unwrap();
    /// let h = ts.add_column("altitude", "m").unwrap();
    /// ts.row().set(t, 0.0).set(h, 18_000.0);
    /// ts.row().set(t, 1.0); // altitude not available: NaN
    /// assert_eq!(ts.len(), 2);
    /// assert!(ts.column("altitude_m").unwrap()[1].is_nan());
    /// ```
    pub fn row(&mut self) -> RowMut<'_> {
        for column in &mut self.columns {
            column.values.push(f64::NAN);
        }
        self.rows += 1;
        RowMut { series: self }
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.rows
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.rows == 0
    }

    /// Number of columns.
    pub fn column_count(&self) -> usize {
        self.columns.len()
    }

    /// The column headers, in CSV order.
    pub fn headers(&self) -> impl ExactSizeIterator<Item = &str> {
        self.columns.iter().map(|c| c.header.as_str())
    }

    /// The id of the column with this header (`altitude_m`).
    pub fn id(&self, header: &str) -> Option<ColumnId> {
        self.by_header.get(header).copied().map(ColumnId)
    }

    /// The values of the column with this header (`altitude_m`).
    pub fn column(&self, header: &str) -> Option<&[f64]> {
        self.id(header).map(|id| self.values(id))
    }

    /// Like [`TimeSeries::column`], but a missing column is an error naming it.
    pub fn require(&self, header: &str) -> Result<&[f64], ReportError> {
        self.column(header)
            .ok_or_else(|| ReportError::MissingColumn {
                header: header.to_owned(),
            })
    }

    /// The values of a column.
    ///
    /// # Panics
    /// If `id` belongs to another, wider series.
    pub fn values(&self, id: ColumnId) -> &[f64] {
        &self.columns[id.0].values
    }

    /// The unit of the column with this header (`"m"` for `altitude_m`).
    pub fn unit(&self, header: &str) -> Option<&str> {
        self.id(header).map(|id| self.columns[id.0].unit.as_str())
    }

    /// Writes the series as CSV to `path` (see the module doc for the format).
    pub fn write_csv(&self, path: impl AsRef<Path>) -> Result<(), ReportError> {
        let path = path.as_ref();
        let io_err = |source| ReportError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = File::create(path).map_err(io_err)?;
        let mut out = BufWriter::with_capacity(CSV_BUFFER_BYTES, file);
        self.write_csv_to(&mut out).map_err(io_err)?;
        out.flush().map_err(io_err)
    }

    /// Writes the series as CSV to any writer. Give it a buffered writer: it writes field
    /// by field.
    pub fn write_csv_to<W: Write>(&self, mut out: W) -> io::Result<()> {
        write_header(&mut out, self.headers())?;
        for row in 0..self.rows {
            let mut first = true;
            for column in &self.columns {
                if !first {
                    out.write_all(b",")?;
                }
                first = false;
                write_value(&mut out, column.values[row])?;
            }
            out.write_all(b"\n")?;
        }
        Ok(())
    }
}

fn write_header<'a, W: Write>(
    out: &mut W,
    headers: impl IntoIterator<Item = &'a str>,
) -> io::Result<()> {
    for (i, header) in headers.into_iter().enumerate() {
        if i > 0 {
            out.write_all(b",")?;
        }
        out.write_all(header.as_bytes())?;
    }
    out.write_all(b"\n")
}

/// A numeric CSV read back: headers as written and column-major values (an empty or
/// unparsable field is NaN). Reads this module's format and any other comma-separated
/// numeric file with a header line, such as `balloon-sim`'s.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CsvTable {
    pub headers: Vec<String>,
    pub columns: Vec<Vec<f64>>,
}

impl CsvTable {
    /// Parses CSV text. A row with the wrong number of fields (a line cut short by an
    /// interrupted writer, say) ends the table there: what came before is kept.
    pub fn parse(text: &str) -> Self {
        let mut lines = text.lines();
        let headers: Vec<String> = lines
            .next()
            .unwrap_or("")
            .split(',')
            .map(|h| h.trim().to_string())
            .filter(|h| !h.is_empty())
            .collect();
        let mut columns = vec![Vec::new(); headers.len()];
        for line in lines {
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != headers.len() {
                break;
            }
            for (column, field) in columns.iter_mut().zip(fields) {
                column.push(field.trim().parse().unwrap_or(f64::NAN));
            }
        }
        Self { headers, columns }
    }

    /// Reads and parses `path`.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, ReportError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ReportError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self::parse(&text))
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.columns.first().map_or(0, Vec::len)
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The column with this header.
    pub fn column(&self, header: &str) -> Option<&[f64]> {
        self.headers
            .iter()
            .position(|h| h == header)
            .map(|i| self.columns[i].as_slice())
    }

    /// The column with this header, or [`ReportError::MissingColumn`].
    pub fn require(&self, header: &str) -> Result<&[f64], ReportError> {
        self.column(header)
            .ok_or_else(|| ReportError::MissingColumn {
                header: header.to_string(),
            })
    }
}

/// One CSV field: empty for NaN, else the shortest round-trip text, exactly as `{:?}`
/// writes it. Values that `{:?}` writes in decimal notation (zero and magnitudes in
/// [`RYU_DECIMAL_RANGE`]) go through `ryu`, which finds the same shortest digits and
/// writes them the same way in that range, about 3x faster than `core::fmt` (the 1 Hz
/// rows of a long flight are millions of fields); the rest (exponent notation,
/// infinities) and the rare exact ties ([`may_be_decimal_tie`]) through `{:?}` itself.
/// Test: `ryu_fields_equal_debug_format`.
fn write_value<W: Write>(out: &mut W, value: f64) -> io::Result<()> {
    if value.is_nan() {
        Ok(())
    } else if value == 0.0
        || (RYU_DECIMAL_RANGE.contains(&value.abs()) && !may_be_decimal_tie(value))
    {
        out.write_all(ryu::Buffer::new().format_finite(value).as_bytes())
    } else {
        write!(out, "{value:?}")
    }
}

/// Magnitudes that `{:?}` writes in decimal notation, `0.0001` to `9999999999999998.0`
/// (outside it, `1e-5`, `1e16`); `ryu` uses decimal notation over a wider range
/// (from 1e-5), so it is used only inside this one.
const RYU_DECIMAL_RANGE: std::ops::Range<f64> = 1e-4..1e16;

/// Whether `value` could lie exactly halfway between two shortest round-trip candidates,
/// where `ryu` takes the even digit and `core::fmt` rounds half up (`1000000000000000.25`:
/// `...0.2` against `...0.3`). A tie needs an exact decimal expansion of at most 18
/// significant digits (one more than the at most 17 of the shortest form): with
/// `value = m 2^-f`, `m` odd, `f >= 1`, that expansion is the digits of `m 5^f`. Such
/// values are short binary fractions (`1 + 2^-17`) or above ~1e14; computed values
/// almost never are, and those that are take the `{:?}` path.
fn may_be_decimal_tie(value: f64) -> bool {
    const MAX_TIE_DIGITS_VALUE: u64 = 1_000_000_000_000_000_000; // 10^18
    let bits = value.to_bits();
    let biased_exponent = ((bits >> 52) & 0x7ff) as i64;
    let fraction = bits & ((1u64 << 52) - 1);
    let (mantissa, exponent) = if biased_exponent == 0 {
        (fraction, -1074)
    } else {
        (fraction | (1u64 << 52), biased_exponent - 1075)
    };
    if mantissa == 0 {
        return false;
    }
    let trailing = i64::from(mantissa.trailing_zeros());
    let odd = mantissa >> trailing;
    let fraction_bits = -(exponent + trailing);
    // 5^26 > 10^18: from 26 fractional bits on, no odd m gives 18 digits or fewer.
    (1..=25).contains(&fraction_bits) && odd < MAX_TIE_DIGITS_VALUE / 5u64.pow(fraction_bits as u32)
}

/// Writes CSV rows as they are produced, for a run that does not keep its samples: the
/// same format as [`TimeSeries::write_csv`].
#[derive(Debug)]
pub struct CsvStream {
    out: BufWriter<File>,
    path: PathBuf,
    columns: usize,
}

impl CsvStream {
    /// Creates `path` and writes the header. `columns` are `(name, unit)` pairs, checked
    /// like [`TimeSeries::add_column`].
    pub fn create(path: impl AsRef<Path>, columns: &[(&str, &str)]) -> Result<Self, ReportError> {
        // Validate through a throw-away series so the rules are written once.
        let mut check = TimeSeries::new();
        for (name, unit) in columns {
            check.add_column(name, unit)?;
        }
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(|source| ReportError::Io {
            path: path.clone(),
            source,
        })?;
        let mut stream = Self {
            out: BufWriter::with_capacity(CSV_BUFFER_BYTES, file),
            path,
            columns: columns.len(),
        };
        let written = write_header(&mut stream.out, check.headers());
        stream.io(written)?;
        Ok(stream)
    }

    fn io(&self, result: io::Result<()>) -> Result<(), ReportError> {
        result.map_err(|source| ReportError::Io {
            path: self.path.clone(),
            source,
        })
    }

    /// Writes one row, in the column order given to [`CsvStream::create`].
    pub fn write_row(&mut self, row: &[f64]) -> Result<(), ReportError> {
        if row.len() != self.columns {
            return Err(ReportError::RowLength {
                expected: self.columns,
                got: row.len(),
            });
        }
        let mut written = Ok(());
        for (i, &value) in row.iter().enumerate() {
            if i > 0 {
                written = written.and_then(|()| self.out.write_all(b","));
            }
            written = written.and_then(|()| write_value(&mut self.out, value));
        }
        written = written.and_then(|()| self.out.write_all(b"\n"));
        self.io(written)
    }

    /// Flushes the rows written so far to the file; the stream stays open.
    pub fn flush(&mut self) -> Result<(), ReportError> {
        let flushed = self.out.flush();
        self.io(flushed)
    }

    /// Flushes and closes the file; dropping the stream flushes too, but loses the error.
    pub fn finish(mut self) -> Result<(), ReportError> {
        let flushed = self.out.flush();
        self.io(flushed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The field text of one value through `write_value`.
    fn field_of(value: f64) -> String {
        let mut bytes = Vec::new();
        write_value(&mut bytes, value).expect("write to Vec");
        String::from_utf8(bytes).expect("ASCII")
    }

    #[test]
    fn ryu_fields_equal_debug_format() {
        // Every bit pattern class: random bits (all exponents, subnormals), random values
        // spread over the decimal range, the range's ends and their neighbours, integers.
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let mut values = vec![
            0.0,
            -0.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
        ];
        for edge in [1e-4, 1e16, 1e-5, 1.0, 0.1, 1e15] {
            let b = f64::to_bits(edge);
            for v in [b - 2, b - 1, b, b + 1, b + 2] {
                values.push(f64::from_bits(v));
                values.push(-f64::from_bits(v));
            }
        }
        // Exact ties and near-ties: short binary fractions and values above 1e14.
        values.extend([
            1e15 + 0.25,
            1.0 + 2f64.powi(-17),
            524_288.0 + 2f64.powi(-11),
        ]);
        for _ in 0..100_000 {
            let fraction_bits = (next() % 40) as i32;
            let odd = (next() >> (11 + next() % 50)) | 1;
            values.push(odd as f64 * 2f64.powi(-fraction_bits));
        }
        for _ in 0..300_000 {
            values.push(f64::from_bits(next()));
            let u = (next() >> 11) as f64 / (1u64 << 53) as f64;
            values.push(1e-5 * 10f64.powf(22.0 * u));
            values.push(-((next() >> 20) as f64));
            values.push((next() >> 11) as f64 / 1024.0);
        }
        for v in values.into_iter().filter(|v| !v.is_nan()) {
            assert_eq!(field_of(v), format!("{v:?}"), "bits {:#x}", v.to_bits());
        }
        assert_eq!(field_of(f64::NAN), "");
    }

    fn csv_of(ts: &TimeSeries) -> String {
        let mut bytes = Vec::new();
        ts.write_csv_to(&mut bytes).expect("write to Vec");
        String::from_utf8(bytes).expect("CSV is UTF-8")
    }

    #[test]
    fn header_is_name_unit_and_nan_is_empty() {
        let mut ts = TimeSeries::new();
        ts.add_column("time", "s").unwrap();
        ts.add_column("altitude", "m").unwrap();
        ts.add_column("mode", "").unwrap();
        ts.push_row(&[0.0, 18_000.5, 1.0]).unwrap();
        ts.push_row(&[1.0, f64::NAN, f64::INFINITY]).unwrap();
        assert_eq!(
            csv_of(&ts),
            "time_s,altitude_m,mode\n0.0,18000.5,1.0\n1.0,,inf\n"
        );
    }

    #[test]
    fn values_round_trip_through_the_text() {
        let mut ts = TimeSeries::new();
        ts.add_column("x", "").unwrap();
        let values = [0.1, -1e-7, 1e300, 123_456.789_012_345, -0.0, 5e-324];
        for v in values {
            ts.push_row(&[v]).unwrap();
        }
        let text = csv_of(&ts);
        let parsed: Vec<f64> = text
            .lines()
            .skip(1)
            .map(|l| l.parse().expect("parses"))
            .collect();
        assert_eq!(parsed.len(), values.len());
        for (a, b) in parsed.iter().zip(values) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
    }

    #[test]
    fn row_builder_leaves_unset_cells_nan_and_late_columns_are_backfilled() {
        let mut ts = TimeSeries::new();
        let t = ts.add_column("time", "s").unwrap();
        ts.row().set(t, 0.0);
        let h = ts.add_column("altitude", "m").unwrap();
        ts.row().set(t, 1.0).set(h, 2.0);
        assert_eq!(ts.values(t), &[0.0, 1.0]);
        let alt = ts.column("altitude_m").unwrap();
        assert!(alt[0].is_nan());
        assert_eq!(alt[1], 2.0);
        assert_eq!(ts.unit("altitude_m"), Some("m"));
        assert_eq!(ts.id("altitude_m"), Some(h));
    }

    #[test]
    fn bad_names_duplicates_and_short_rows_are_rejected() {
        let mut ts = TimeSeries::new();
        ts.add_column("a", "m").unwrap();
        assert!(matches!(
            ts.add_column("a", "m"),
            Err(ReportError::DuplicateColumn { .. })
        ));
        for (name, unit) in [("", "m"), ("a,b", "m"), ("a", "m/s"), ("h\u{e9}", "")] {
            assert!(
                matches!(
                    ts.add_column(name, unit),
                    Err(ReportError::InvalidColumnName { .. })
                ),
                "{name:?} {unit:?}"
            );
        }
        assert!(matches!(
            ts.push_row(&[1.0, 2.0]),
            Err(ReportError::RowLength {
                expected: 1,
                got: 2
            })
        ));
        assert!(matches!(
            ts.require("b_m"),
            Err(ReportError::MissingColumn { .. })
        ));
    }

    #[test]
    fn stream_writes_the_same_bytes_as_the_series() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.csv");
        let mut ts = TimeSeries::new();
        ts.add_column("time", "s").unwrap();
        ts.add_column("dp", "pa").unwrap();
        let mut stream = CsvStream::create(&path, &[("time", "s"), ("dp", "pa")]).unwrap();
        for i in 0..10 {
            let row = [f64::from(i), if i % 3 == 0 { f64::NAN } else { 0.5 }];
            ts.push_row(&row).unwrap();
            stream.write_row(&row).unwrap();
        }
        assert!(stream.write_row(&[1.0]).is_err());
        stream.finish().unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), csv_of(&ts));
    }

    #[test]
    fn a_table_reads_back_what_the_series_wrote_and_stops_at_a_cut_line() {
        let mut ts = TimeSeries::new();
        ts.add_column("time", "s").unwrap();
        ts.add_column("dp", "pa").unwrap();
        ts.push_row(&[0.0, 1.5]).unwrap();
        ts.push_row(&[1.0, f64::NAN]).unwrap();
        ts.push_row(&[2.0, f64::INFINITY]).unwrap();
        let table = CsvTable::parse(&(csv_of(&ts) + "3.0"));
        assert_eq!(table.headers, ["time_s", "dp_pa"]);
        assert_eq!(table.len(), 3);
        assert_eq!(table.require("time_s").unwrap(), [0.0, 1.0, 2.0]);
        let dp = table.column("dp_pa").unwrap();
        assert_eq!((dp[0], dp[1].is_nan(), dp[2]), (1.5, true, f64::INFINITY));
        assert!(table.column("altitude_m").is_none());
        assert!(matches!(
            table.require("x"),
            Err(ReportError::MissingColumn { .. })
        ));
        assert!(CsvTable::parse("").is_empty());
    }
}
