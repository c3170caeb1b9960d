//! The `--flight-log` CSV the autopilot process writes: `time_s` then the flight core's
//! [`AUTOPILOT_COLUMNS`], one row per second of flight time (the sensor clock, not the wall
//! clock: in lockstep it is one row per simulated second at any speed), in the record format
//! of `balloon-record` (the same as the simulator-side time series, so `balloon-sitl` can
//! join the two after a two-process run).

use std::path::Path;

use balloon_flight::autopilot::Autopilot;
use balloon_flight::flight_record::{AUTOPILOT_COLUMNS, autopilot_values};
use balloon_record::{CsvStream, ReportError};

/// The `--flight-log` CSV: `time_s` then [`AUTOPILOT_COLUMNS`], one row at the first sample
/// of each new second of flight time (a resent sample of the same instant writes nothing).
#[derive(Debug)]
pub struct FlightLog {
    out: CsvStream,
    /// The whole second of the last row, or None before the first.
    last_second: Option<u64>,
    row: Vec<f64>,
}

impl FlightLog {
    /// Creates (truncates) `path` and writes the header.
    pub fn create(path: &Path) -> Result<Self, ReportError> {
        let mut columns = vec![("time", "s")];
        columns.extend_from_slice(AUTOPILOT_COLUMNS);
        Ok(Self {
            out: CsvStream::create(path, &columns)?,
            last_second: None,
            row: Vec::with_capacity(columns.len()),
        })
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
        self.out.write_row(&self.row)?;
        Ok(true)
    }

    /// A new sensor session began (its clock restarted): the next sample writes a row
    /// whatever its time, and the rows go on from the new clock.
    pub fn restart_session(&mut self) {
        self.last_second = None;
    }

    /// Flushes the rows written so far to the file.
    pub fn flush(&mut self) -> Result<(), ReportError> {
        self.out.flush()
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
