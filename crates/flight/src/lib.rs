//! # balloon-flight
//!
//! The flight core of a ballonet-controlled superpressure balloon: everything the autopilot
//! decides, as plain deterministic code. No sockets, no clocks, no threads, no randomness, no
//! file writes: inputs and time come in as arguments, commands go out as values. The MAVLink
//! vehicle (`balloon-autopilot`) and the SITL harness (`balloon-sitl`) wrap it; it depends on
//! the shared physics (`balloon-physics`) and on nothing of the simulator.
//!
//! ## Layout
//! - [`vehicle`]: what the autopilot believes about its vehicle (masses, limits).
//! - [`sensor_check`]: which sensor samples are trusted (clock, ranges, jumps, a restarted
//!   sensor clock), with counts per reason for the operator.
//! - [`estimator`]: sensor readings -> altitude, vertical speed, regime, air mass,
//!   heaviness.
//! - [`control`]: the paper's controller, the cascade controller, the minimum-time bound,
//!   and the envelope protection stage.
//! - [`mission`]: mission items with MAVLink command semantics, the altitude frames,
//!   validation, the pure executor, and the QGroundControl `.plan` / `QGC WPL 110` formats.
//! - [`failsafe`]: ground-station link, GNSS and blower failsafes: triggers, recovery,
//!   actions (pure; the autopilot carries them out).
//! - [`fence`]: the geofence items (`MISSION_TYPE_FENCE`), their validation, the breach test.
//! - [`landing`]: the winds observed and the parachute descent: the predicted landing point.
//! - [`autopilot`]: the autopilot core: modes, arming, release, targets, the control
//!   pipeline, the geofence action and the flight termination.
//! - [`params`]: the parameter table (REAL32 on the wire), ranges, the file text.
//! - [`flight_record`]: the autopilot's columns of a flight record (estimates, commands).
//!
//! The sensor -> sensor check -> estimator -> controller -> protection -> blower path is
//! [`autopilot::Autopilot::on_measurements`].

pub mod autopilot;
pub mod control;
pub mod estimator;
pub mod failsafe;
pub mod fence;
pub mod flight_record;
pub mod landing;
pub mod mission;
pub mod params;
pub mod sensor_check;
pub mod vehicle;
