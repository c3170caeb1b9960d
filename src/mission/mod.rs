//! Missions with MAVLink command semantics for a balloon that controls only its altitude.
//!
//! # Layout
//! - [`item`]: the raw `MISSION_ITEM_INT` form ([`MissionItem`]) and the `MAV_CMD` /
//!   `MAV_FRAME` ids used.
//! - [`plan`]: [`validate`] turns items into a typed [`Plan`] of [`Step`]s (altitudes in
//!   m AMSL, limits checked) or a [`MissionError`] naming the item, with its
//!   `MAV_MISSION_RESULT` code for the `MISSION_ACK`.
//! - [`executor`]: the pure [`Executor`]: `step(time_s, altitude_m, vertical_speed_mps)`
//!   gives the target altitude, the current item and the items reached. No clock, no I/O.
//! - [`files`]: QGroundControl `.plan` and `QGC WPL 110` readers and writers.
//! - [`store`]: the vehicle's own mission on disk (exact, atomic), so that it survives a
//!   restart.
//!
//! Data flow: file or MAVLink upload -> `Vec<MissionItem>` -> [`validate`] -> [`Plan`] ->
//! [`Executor`] -> target altitude for the altitude controller.
//!
//! Mission item 0 is the first real item: there is no home slot (see [`files`] for how
//! the ArduPilot-style home row of WPL files is handled). Home is the launch point, given
//! in [`MissionLimits`].

pub mod executor;
pub mod files;
pub mod item;
pub mod plan;
pub mod store;

pub use executor::{ConfigError, Executor, ExecutorConfig, ExecutorOutput, SetCurrentError};
pub use files::{
    FileError, FileFormat, HomePosition, Location, MissionFile, ParseError, ParseReason,
    load_and_validate, load_file, parse, parse_plan_json, parse_wpl, read_file, to_plan_json,
    to_wpl,
};
pub use item::MissionItem;
pub use plan::{
    Field, ItemError, MissionError, MissionLimits, Plan, Repeat, Step, validate, validate_item,
};
