//! The autopilot's side of a flight record: what it estimated and commanded, one row per
//! second of flight time.
//!
//! The same columns come out of both closed loops: the in-process run
//! ([`crate::sitl`]) puts them next to the simulator's truth in one time series, and the
//! autopilot process (`balloon-autopilot --flight-log FILE`) writes them as a CSV that
//! `balloon-sitl` joins with the simulator's truth CSV after a two-process run. Like the
//! onboard log of a real autopilot, its clock is the flight clock (the sensor time), not
//! the wall clock: in lockstep it is one row per simulated second at any speed.
//!
//! [`autopilot_values`] is pure; [`FlightLog`] is the file edge.

use std::path::Path;

use crate::autopilot::{Autopilot, MissionState};
use crate::control::protection::ProtectionAction;
use crate::report::{CsvStream, ReportError};

/// The autopilot's columns (name, unit), in order, after `time`.
pub const AUTOPILOT_COLUMNS: &[(&str, &str)] = &[
    ("target_altitude", "m"),
    ("est_altitude", "m"),
    ("est_vertical_speed", "mps"),
    ("cmd_vertical_speed", "mps"),
    ("est_heaviness", "kg"),
    ("cmd_heaviness", "kg"),
    ("est_ballonet_air", "kg"),
    ("cmd_ballonet_air", "kg"),
    ("dp_estimate", "pa"),
    ("dp_cmd", "pa"),
    ("dp_limit", "pa"),
    ("blower_cmd", "kgs"),
    ("protection", "code"),
    ("mission_seq", "n"),
    ("mission_state", "code"),
];

/// Number of [`AUTOPILOT_COLUMNS`].
pub const AUTOPILOT_COLUMN_COUNT: usize = 15;
const _: () = assert!(AUTOPILOT_COLUMNS.len() == AUTOPILOT_COLUMN_COUNT);

/// `protection` column: 0 none, 1 clamped, 2 hold, 3 deflate, 4 empty, 5 invalid input.
pub fn protection_code(a: ProtectionAction) -> f64 {
    match a {
        ProtectionAction::None => 0.0,
        ProtectionAction::Clamped => 1.0,
        ProtectionAction::Hold => 2.0,
        ProtectionAction::Deflate => 3.0,
        ProtectionAction::Empty => 4.0,
        ProtectionAction::Invalid => 5.0,
    }
}

/// `mission_state` column: the MAVLink `MISSION_STATE` values (1 no mission, 2 not started,
/// 3 active, 4 paused, 5 complete).
pub fn mission_state_code(s: MissionState) -> f64 {
    match s {
        MissionState::NoMission => 1.0,
        MissionState::NotStarted => 2.0,
        MissionState::Active => 3.0,
        MissionState::Paused => 4.0,
        MissionState::Complete => 5.0,
    }
}

/// The autopilot's row after its latest sample; `dp_measured_pa` is the envelope pressure
/// difference it was given. NaN where there is no estimate (before the first sample) or no
/// target.
pub fn autopilot_values(ap: &Autopilot, dp_measured_pa: f64) -> [f64; AUTOPILOT_COLUMN_COUNT] {
    let est = ap.estimate();
    let e = |f: fn(&crate::estimator::Estimate) -> f64| est.map_or(f64::NAN, f);
    let c = ap.control_output();
    [
        ap.target_altitude_m().unwrap_or(f64::NAN),
        e(|x| x.altitude_m),
        e(|x| x.vertical_speed_mps),
        c.commanded_vertical_speed_mps,
        e(|x| x.heaviness_kg),
        c.commanded_heaviness_kg,
        e(|x| x.ballonet_air_kg),
        c.commanded_air_kg,
        dp_measured_pa,
        c.commanded_dp_pa,
        ap.params().dp_limit_pa,
        ap.command().blower_cmd_kgs,
        protection_code(ap.protection_action()),
        f64::from(ap.mission_current()),
        mission_state_code(ap.mission_state()),
    ]
}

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

    /// Flushes the rows written so far to the file.
    pub fn flush(&mut self) -> Result<(), ReportError> {
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::autopilot::Settings;
    use crate::vehicle::VehicleParams;

    #[test]
    fn one_row_per_new_second_and_nan_before_an_estimate() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.csv");
        let cfg = balloon_sim::config::Config::default();
        let ap = Autopilot::new(VehicleParams::from_sim_config(&cfg), Settings::default());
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
        assert!(lines[0].ends_with(",mission_seq_n,mission_state_code"));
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
