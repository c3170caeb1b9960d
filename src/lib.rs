//! # balloon-autopilot
//!
//! The flight software of a ballonet-controlled superpressure balloon.
//!
//! ## Layout
//! - [`vehicle`]: what the autopilot believes about its vehicle (masses, limits).
//! - [`estimator`]: sensor readings -> altitude, vertical speed, regime, air mass,
//!   heaviness.
//! - [`control`]: the paper's controller, the cascade controller, the minimum-time bound,
//!   and the envelope protection stage.
//! - [`mission`]: mission items with MAVLink command semantics, validation, the pure
//!   executor, and the QGroundControl `.plan` / `QGC WPL 110` loaders.
//! - [`autopilot`]: the flight core: modes, arming, release, targets, the control
//!   pipeline. Pure; the processes wrap it.
//! - [`params`]: the parameter table (REAL32 on the wire), ranges, atomic persistence.
//! - [`flight_log`]: the autopilot's columns of a flight record (estimates, commands), and
//!   the `--flight-log` CSV the autopilot process writes.
//! - [`orchestrate`]: the two-process SITL run (processes, the control link, the join of
//!   their records) behind `balloon-sitl` without `--in-process`.
//! - [`sitl`]: the in-process closed loop (model + sensors + core) behind `balloon-sitl`.
//! - [`report`]: what a closed-loop run writes: time-series CSV, `summary.json`, PNG plots.
//! - [`mav`]: the only module that touches the `mavlink` crate: framing, UDP endpoints,
//!   conversion between MAVLink messages and domain types.
//!
//! Pure cores take inputs and time as arguments; sockets, clocks and files live at the
//! edges (the binaries, [`mav`], [`report`]).

pub mod autopilot;
pub mod control;
pub mod estimator;
pub mod flight_log;
pub mod mav;
pub mod mission;
pub mod orchestrate;
pub mod params;
pub mod report;
pub mod sitl;
pub mod vehicle;
