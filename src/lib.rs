//! # balloon-autopilot
//!
//! The MAVLink vehicle: the pure flight core (`balloon-flight`) behind ground-station links
//! and the simulator (HIL) link, with the files a vehicle keeps. This crate is the I/O edge
//! of the flight code; it links neither the simulator nor the SITL harness.
//!
//! ## Layout
//! - [`mav`]: the only module that touches the `mavlink` crate: framing, UDP endpoints, the
//!   event loop, commands, parameters, modes, telemetry streams, the mission protocol, HIL.
//! - [`storage`]: files that must survive a crash: the one atomic write (temporary file,
//!   fsync, rename, directory fsync), the mission store and the parameter file.
//! - [`flight_log`]: the `--flight-log` CSV (the flight core's record columns, one row per
//!   second of flight time), and the same rows in the `--ulog` file.
//! - [`ulog`]: the PX4 ULog writer (header, definitions, samples, logged strings). Pure over
//!   a `Write`.
//! - [`vehicle_file`]: the vehicle sections of a TOML configuration (`--config`), read with
//!   the schema of `balloon-physics`.
//!
//! Pure cores take inputs and time as arguments; sockets, clocks and files live here and in
//! the binary.

pub mod flight_log;
pub mod mav;
pub mod storage;
pub mod ulog;
pub mod vehicle_file;
