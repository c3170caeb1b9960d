//! # balloon-autopilot
//!
//! The flight software of a ballonet-controlled superpressure balloon.
//!
//! ## Layout
//! - [`mission`]: mission items with MAVLink command semantics, validation, the pure
//!   executor, and the QGroundControl `.plan` / `QGC WPL 110` loaders.
//! - [`report`]: what a closed-loop run writes: time-series CSV, `summary.json`, PNG plots.
//! - [`mav`]: the only module that touches the `mavlink` crate: framing, UDP endpoints,
//!   conversion between MAVLink messages and domain types.
//!
//! Pure cores (mission, and later estimator and controllers) take inputs and time as
//! arguments; sockets, clocks and files live at the edges.

pub mod mav;
pub mod mission;
pub mod report;
