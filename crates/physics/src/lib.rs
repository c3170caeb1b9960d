//! # balloon-physics
//!
//! The physics that the flight code and the simulator share, in one place, as PX4's
//! `src/lib/atmosphere` and ArduPilot's `AP_Baro` atmosphere serve both the vehicle and
//! SITL. Neither side owns these facts; both depend on this crate, and this crate depends on
//! neither.
//!
//! ## Layout
//! - [`atmosphere`]: US Standard Atmosphere 1976 (geometric altitude), gravity, the gas
//!   constant of air, a non-standard day.
//! - [`statics`]: equilibrium relations of the buoyancy body (free lift, neutral air,
//!   equilibrium pressure difference, ceiling), used by the simulator's `inspect` and Table 1
//!   and by the autopilot's controllers and bound.
//! - [`vehicle`]: the vehicle description (the `[envelope]`, `[gas]`, `[pod]`, `[blower]`,
//!   `[launch]` sections), one schema and one set of defaults for both sides, validated with
//!   the field name and the allowed range.
//! - [`utc`]: UTC instants (Unix seconds, RFC 3339 text): the launch time and the clock.
//! - [`sun`]: the sun's position (NREL SPA via `solar-positioning`), the horizon's dip at
//!   altitude and the direct solar flux after the air mass above.
//!
//! Pure: no I/O, no clocks, no randomness.

pub mod atmosphere;
pub mod statics;
pub mod sun;
pub mod utc;
pub mod vehicle;
