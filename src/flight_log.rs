//! The onboard flight log: the `--flight-log` CSV the autopilot process writes, `time_s` then
//! the flight core's [`AUTOPILOT_COLUMNS`], one row per second of flight time (the sensor clock,
//! not the wall clock: in lockstep it is one row per simulated second at any speed), in the
//! record format of `balloon-record` (the same as the simulator-side time series, so
//! `balloon-sitl` can join the two after a two-process run); and the same rows, with the
//! vehicle's events, as a PX4 ULog file (`--ulog`, [`crate::ulog`]) that log viewers open.

use std::io::BufWriter;
use std::path::Path;

use balloon_flight::autopilot::Autopilot;
use balloon_flight::flight_record::{AUTOPILOT_COLUMNS, autopilot_values};
use balloon_record::{CsvStream, ReportError};

use crate::ulog::ULogWriter;

/// The ULog of a flight log, on its file.
type ULogFile = ULogWriter<BufWriter<std::fs::File>>;

/// The `--flight-log` CSV: `time_s` then [`AUTOPILOT_COLUMNS`], one row at the first sample
/// of each new second of flight time (a resent sample of the same instant writes nothing).
#[derive(Debug)]
pub struct FlightLog {
    out: Option<CsvStream>,
    /// The ULog, created at the first sample (its header holds the start time).
    ulog: Option<ULogState>,
    /// The whole second of the last row, or None before the first.
    last_second: Option<u64>,
    row: Vec<f64>,
}

/// The ULog side of a flight log: its path until the first sample opens it.
#[derive(Debug)]
enum ULogState {
    Pending {
        path: std::path::PathBuf,
        params: Vec<(String, f32)>,
    },
    Open(ULogFile),
}

impl FlightLog {
    /// Creates (truncates) `path` and writes the header.
    pub fn create(path: &Path) -> Result<Self, ReportError> {
        Self::create_with(Some(path), None, Vec::new())
    }

    /// A flight log to the CSV `csv` and / or the ULog `ulog` (either may be absent), with the
    /// parameters at start for the ULog's `P` messages. The CSV is created now; the ULog file
    /// is created now too (so a bad path is an error at start) and written from the first
    /// sample on (its header carries the start time).
    pub fn create_with(
        csv: Option<&Path>,
        ulog: Option<&Path>,
        params: Vec<(String, f32)>,
    ) -> Result<Self, ReportError> {
        let mut columns = vec![("time", "s")];
        columns.extend_from_slice(AUTOPILOT_COLUMNS);
        let out = csv.map(|p| CsvStream::create(p, &columns)).transpose()?;
        let ulog = match ulog {
            Some(path) => {
                std::fs::File::create(path).map_err(|source| ReportError::Io {
                    path: path.to_owned(),
                    source,
                })?;
                Some(ULogState::Pending {
                    path: path.to_owned(),
                    params,
                })
            }
            None => None,
        };
        Ok(Self {
            out,
            ulog,
            last_second: None,
            row: Vec::with_capacity(columns.len()),
        })
    }

    /// The ULog field names: the CSV columns after `time_s`.
    fn ulog_fields() -> Vec<String> {
        AUTOPILOT_COLUMNS
            .iter()
            .map(|(name, unit)| format!("{name}_{unit}"))
            .collect()
    }

    /// The ULog, opened at `time_us` if this is the first sample.
    fn ulog_at(&mut self, time_us: u64) -> Result<Option<&mut ULogFile>, ReportError> {
        if let Some(ULogState::Pending { path, params }) = &self.ulog {
            let path = path.clone();
            let io = |source| ReportError::Io {
                path: path.clone(),
                source,
            };
            let file = std::fs::File::create(&path).map_err(io)?;
            let w = ULogWriter::new(BufWriter::new(file), time_us, &Self::ulog_fields(), params)
                .map_err(io)?;
            self.ulog = Some(ULogState::Open(w));
        }
        Ok(match &mut self.ulog {
            Some(ULogState::Open(w)) => Some(w),
            _ => None,
        })
    }

    /// One of the vehicle's events into the ULog (`L`, at its flight time), if there is one.
    pub fn event(&mut self, severity: u8, time_s: f64, text: &str) -> Result<(), ReportError> {
        let time_us = (time_s.max(0.0) * 1e6) as u64;
        if let Some(w) = self.ulog_at(time_us)? {
            w.log(severity, time_us, text).map_err(ulog_error)?;
        }
        Ok(())
    }

    /// Records the autopilot after the sample of `time_us` (µs of flight time) if it is the
    /// first of a new second. Returns whether a row was written.
    pub fn record(
        &mut self,
        time_us: u64,
        ap: &Autopilot,
        dp_measured_pa: f64,
    ) -> Result<bool, ReportError> {
        let second = time_us / 1_000_000;
        if self.last_second.is_some_and(|s| second <= s) {
            return Ok(false);
        }
        self.last_second = Some(second);
        self.row.clear();
        self.row.push(time_us as f64 * 1e-6);
        self.row
            .extend_from_slice(&autopilot_values(ap, dp_measured_pa));
        if let Some(out) = &mut self.out {
            out.write_row(&self.row)?;
        }
        let row = std::mem::take(&mut self.row);
        let written = match self.ulog_at(time_us) {
            Ok(Some(w)) => w.sample(time_us, &row[1..]).map_err(ulog_error),
            Ok(None) => Ok(()),
            Err(e) => Err(e),
        };
        self.row = row;
        written?;
        Ok(true)
    }

    /// A new sensor session began (its clock restarted): the next sample writes a row
    /// whatever its time, and the rows go on from the new clock.
    pub fn restart_session(&mut self) {
        self.last_second = None;
    }

    /// Flushes the rows written so far to the files.
    pub fn flush(&mut self) -> Result<(), ReportError> {
        if let Some(out) = &mut self.out {
            out.flush()?;
        }
        if let Some(ULogState::Open(w)) = &mut self.ulog {
            w.flush().map_err(ulog_error)?;
        }
        Ok(())
    }
}

fn ulog_error(source: std::io::Error) -> ReportError {
    ReportError::Io {
        path: "ULog".into(),
        source,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use balloon_flight::autopilot::Settings;
    use balloon_flight::flight_record::AUTOPILOT_COLUMN_COUNT;
    use balloon_flight::vehicle::VehicleParams;

    #[test]
    fn one_row_per_new_second_and_nan_before_an_estimate() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.csv");
        let ap = Autopilot::new(VehicleParams::default(), Settings::default());
        let mut log = FlightLog::create(&path).unwrap();
        let times = [
            0, 100_000, 999_999, 1_000_000, 1_000_000, 1_900_000, 3_000_000,
        ];
        let written: Vec<bool> = times
            .iter()
            .map(|&t| log.record(t, &ap, 12.5).unwrap())
            .collect();
        assert_eq!(written, [true, false, false, true, false, false, true]);
        log.flush().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 4, "{text}");
        assert!(lines[0].starts_with("time_s,target_altitude_m,est_altitude_m,"));
        assert!(lines[0].ends_with(
            ",mission_seq_n,mission_state_code,terminated_bool,predicted_landing_lat_deg,\
             predicted_landing_lon_deg"
        ));
        let row: Vec<&str> = lines[2].split(',').collect();
        assert_eq!(row.len(), 1 + AUTOPILOT_COLUMN_COUNT);
        assert_eq!(row[0], "1.0");
        // No target and no estimate yet (NaN is an empty cell); the measured dp and the
        // limit are known.
        assert_eq!(row[1], "");
        assert_eq!(row[2], "");
        assert_eq!(row[9], "12.5");
        assert_eq!(row[11], "500.0");
        assert_eq!(row[15], "1.0", "no mission");
    }
}
