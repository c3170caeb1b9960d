//! # balloon-sitl
//!
//! Software in the loop: the flight core flying the simulator, in one process or as the two
//! real processes over MAVLink, and what a run leaves on disk. This is the only crate that
//! links both the flight code and the simulator.
//!
//! ## Layout
//! - [`in_process`]: the in-process closed loop (model + sensors + flight core) behind
//!   `balloon-sitl --in-process` and the batch mode.
//! - [`batch`]: dispersed batches (`--batch N`): the variations, one row per run with
//!   each target's outcome, `batch.csv`, `batch.parquet`, the histograms and the batch
//!   report; the thread pool (`--jobs`), the shards (`--shard I/C`) and their merge.
//! - [`orchestrate`]: the two-process run (`balloon-autopilot` and `balloon-sim link` as
//!   children, the ground-station control link, the join of their records).
//! - [`report`]: what a closed-loop run writes: time-series CSV, `summary.json`, PNG plots.
//! - [`measurements`]: the one place where the simulator's sensor readings become the flight
//!   core's measurements (the HIL link carries the same fields over MAVLink).

pub mod batch;
pub mod in_process;
pub mod orchestrate;
pub mod report;

use balloon_flight::estimator::Measurements;
use balloon_sim::sensors::SensorReadings;

/// What the flight core is given for one set of simulated sensor readings (the fields the
/// HIL link carries; the load cell and the inclinometer are display only).
pub fn measurements(r: &SensorReadings) -> Measurements {
    Measurements {
        time_s: r.time_s,
        static_pressure_pa: r.static_pressure_pa,
        dp_pa: r.dp_pa,
        helium_temperature_k: r.helium_temperature_k,
        air_temperature_k: r.air_temperature_k,
        ambient_temperature_k: r.ambient_temperature_k,
        gps_altitude_m: r.gps_altitude_m,
        gps_velocity_down_mps: r.gps_velocity_ned_mps[2],
        blower_flow_kgs: r.blower_flow_kgs,
        // Without a fix the receiver's held readings are not a fix: as the HIL link's NO_FIX.
        gnss_fix_age_s: if r.gnss_fix { 0.0 } else { f64::INFINITY },
        gps_horizontal: Some(balloon_flight::estimator::HorizontalFix {
            latitude_deg: r.latitude_deg,
            longitude_deg: r.longitude_deg,
            velocity_north_mps: r.gps_velocity_ned_mps[0],
            velocity_east_mps: r.gps_velocity_ned_mps[1],
        }),
    }
}
