//! # balloon-sim
//!
//! The vehicle model of a ballonet-controlled superpressure balloon with a slung pod,
//! standing in for the hardware.
//!
//! ## Layout
//! - [`atmosphere`], [`statics`]: re-exported from `balloon-physics`, the physics the
//!   autopilot shares (US Standard Atmosphere 1976, gravity, equilibrium relations).
//! - [`config`]: the TOML configuration, strict and validated.
//! - [`model`]: the state, the equations (thermodynamics, blower, 8-DOF motion) and RK4.
//! - [`radiation`]: the envelope film's radiation balance (sun, albedo, Earth and sky
//!   infrared, emission, convection), the default heat input of the gases.
//! - [`power`]: solar panels, battery, avionics loads and the blower's electrical power
//!   (an empty battery stops the blower).
//! - [`wind`]: wind profile and seeded turbulence.
//! - [`weather`]: weather sources (the standard atmosphere with the wind table, a
//!   radiosonde sounding, a GRIB2 forecast field) for the air at a point and time.
//! - [`sensors`]: what the hardware would measure (the pod's IMU included), with
//!   configurable noise and bias.
//! - [`faults`]: staged hardware faults (GNSS loss, blower stuck, off, reversed, IMU loss) for
//!   testing the autopilot's failsafes; off unless configured.
//! - [`descent`]: after a cut-down (flight termination): the pod under its parachute and
//!   the freed balloon as point masses, and the landing point.
//! - [`sky`]: the simulated UTC's sun seen from the balloon (held between updates).
//! - [`sim`]: a simulator = model + state + turbulence + clock, stepping at its rate with
//!   commands held between control instants.
//! - [`hil`]: the hardware-in-the-loop link to the autopilot (MAVLink 2 over UDP, TCP or
//!   serial, lockstep on `HIL_SENSOR` / `HIL_ACTUATOR_CONTROLS`); the wire contract itself is
//!   the `balloon-hil` crate's, the endpoints and stream transports [`link`]'s
//!   (`balloon-link`, shared with the autopilot).
//! - [`table1`]: the paper's Table 1 recomputed from first principles.
//!
//! The model is pure: no I/O, no clocks. The binary `balloon-sim` adds the command line.

pub mod config;
pub mod descent;
pub mod faults;
pub mod hil;
pub mod model;
pub mod power;
pub mod radiation;
pub mod sensors;
pub mod sim;
pub mod sky;
pub mod table1;
pub mod weather;
pub mod wind;

pub use balloon_link as link;
pub use balloon_physics::{atmosphere, statics};
