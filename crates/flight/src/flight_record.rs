//! The autopilot's side of a flight record: what it estimated and commanded, one row per
//! second of flight time.
//!
//! The same columns come out of both closed loops: the in-process run
//! (`balloon_sitl::in_process`) puts them next to the simulator's truth in one time series, and the
//! autopilot process (`balloon-autopilot --flight-log FILE`) writes them as a CSV that
//! `balloon-sitl` joins with the simulator's truth CSV after a two-process run. Like the
//! onboard log of a real autopilot, its clock is the flight clock (the sensor time), not
//! the wall clock: in lockstep it is one row per simulated second at any speed.
//!
//! Pure: the columns and the values of one row. The file edge is the vehicle's
//! `balloon_autopilot::flight_log::FlightLog`; the in-process run puts the same values
//! into its time series.

use crate::autopilot::{Autopilot, MissionState};
use crate::control::protection::ProtectionAction;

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
    // Flight termination (appended last, so the columns before keep their places): 1 from
    // the cut on, and the landing point predicted at the cut (NaN before, or without a fix).
    ("terminated", "bool"),
    ("predicted_landing_lat", "deg"),
    ("predicted_landing_lon", "deg"),
];

/// Number of [`AUTOPILOT_COLUMNS`].
pub const AUTOPILOT_COLUMN_COUNT: usize = 18;
const _: () = assert!(AUTOPILOT_COLUMNS.len() == AUTOPILOT_COLUMN_COUNT);

/// `protection` column: 0 none, 1 clamped, 2 hold, 3 deflate, 4 empty, 5 invalid input,
/// 6 battery low.
pub fn protection_code(a: ProtectionAction) -> f64 {
    match a {
        ProtectionAction::None => 0.0,
        ProtectionAction::Clamped => 1.0,
        ProtectionAction::Hold => 2.0,
        ProtectionAction::Deflate => 3.0,
        ProtectionAction::Empty => 4.0,
        ProtectionAction::Invalid => 5.0,
        ProtectionAction::LowBattery => 6.0,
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
        if ap.is_terminated() { 1.0 } else { 0.0 },
        predicted(ap).map_or(f64::NAN, |p| p.latitude_deg),
        predicted(ap).map_or(f64::NAN, |p| p.longitude_deg),
    ]
}

fn predicted(ap: &Autopilot) -> Option<crate::fence::LatLon> {
    ap.termination()
        .and_then(|t| t.predicted_landing)
        .map(|l| l.point)
}
