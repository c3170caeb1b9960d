//! Missions with MAVLink command semantics for a balloon that controls only its altitude.
//!
//! # Layout
//! - [`item`]: the raw `MISSION_ITEM_INT` form ([`MissionItem`]) and the `MAV_CMD` /
//!   `MAV_FRAME` ids used.
//! - [`frame`]: the one conversion of an altitude in a `MAV_FRAME` to m AMSL (items and
//!   commands), and the frames it refuses.
//! - [`validate`](mod@validate): [`validate()`] turns items into a typed [`Plan`] of [`Step`]s (altitudes in
//!   m AMSL, limits checked) or a [`MissionError`] naming the item, with its
//!   `MAV_MISSION_RESULT` code for the `MISSION_ACK`.
//! - [`executor`]: the pure [`Executor`]: `step(time_s, altitude_m, vertical_speed_mps)`
//!   gives the target altitude, the current item and the items reached. No clock, no I/O.
//! - [`formats`]: QGroundControl `.plan` ([`formats::qgc_plan`]) and `QGC WPL 110`
//!   ([`formats::wpl`]) readers and writers (the vehicle's own store, which survives a
//!   restart, is `balloon_autopilot::storage::mission`).
//!
//! Data flow: file or MAVLink upload -> `Vec<MissionItem>` -> [`validate()`] -> [`Plan`] ->
//! [`Executor`] -> target altitude for the altitude controller.
//!
//! Mission item 0 is the first real item: there is no home slot (see [`formats`] for how
//! the ArduPilot-style home row of WPL files is handled). Home is the launch point, given
//! in [`MissionLimits`].

pub mod executor;
pub mod formats;
pub mod frame;
pub mod item;
pub mod validate;

pub use executor::{ConfigError, Executor, ExecutorConfig, ExecutorOutput, SetCurrentError};
pub use formats::{
    FileError, FileFormat, HomePosition, Location, MissionFile, ParseError, ParseReason,
    load_and_validate, load_file, parse, parse_all, parse_plan_json, parse_wpl, read_file,
    to_plan_json, to_wpl,
};
pub use item::MissionItem;
pub use validate::{
    Field, ItemError, MissionError, MissionLimits, NearStart, Plan, Repeat, Step,
    near_start_targets, validate, validate_all, validate_item,
};
