//! # balloon-sim
//!
//! The vehicle model of a ballonet-controlled superpressure balloon with a slung pod.
//!
//! ## Layout
//! - [`atmosphere`]: US Standard Atmosphere 1976 and gravity (shared with the autopilot).

pub mod atmosphere;
