//! The sky at the balloon: the simulated UTC and the sun seen from the balloon's position
//! (`balloon_physics::sun`: NREL SPA, topocentric, no refraction; the horizon's dip at
//! altitude; the direct flux after the air mass above).
//!
//! The sun moves 0.25 deg a minute at most, so it is computed once every
//! [`SKY_UPDATE_PERIOD_S`] of simulated time and held in between (a zero-order hold, like
//! the gusts): at most 0.004 deg behind, and one SPA evaluation per simulated second
//! instead of forty RK4 stages.

use serde::Serialize;

use balloon_physics::sun::{self, SunPosition};
use balloon_physics::utc::Utc;

/// How often the sun is recomputed, s of simulated time.
pub const SKY_UPDATE_PERIOD_S: f64 = 1.0;

/// The sun as the balloon saw it at `computed_at_s`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sky {
    /// Simulation time of the computation, s.
    pub computed_at_s: f64,
    /// Topocentric sun elevation, deg (no refraction); -90 when it could not be computed.
    pub sun_elevation_deg: f64,
    /// Sun azimuth, deg clockwise from north.
    pub sun_azimuth_deg: f64,
    /// The sun's centre is above the horizon as seen from the balloon's altitude.
    pub above_horizon: bool,
    /// Direct solar flux normal to the beam at the balloon, W/m^2 (0 below the horizon).
    pub direct_flux_wm2: f64,
    /// Direct flux normal to the beam at the ground below, W/m^2 (for the albedo term).
    pub ground_direct_flux_wm2: f64,
}

impl Sky {
    /// The sky at `utc` for a balloon at (`latitude_deg`, `longitude_deg`, `altitude_m`)
    /// with ambient pressure `pressure_pa`; `ground_pressure_pa` is the pressure at the
    /// ground below. A position the sun cannot be computed for (a latitude past the pole
    /// after a very long drift) reads as night rather than failing the run.
    pub fn at(
        time_s: f64,
        utc: Utc,
        latitude_deg: f64,
        longitude_deg: f64,
        altitude_m: f64,
        pressure_pa: f64,
        ground_pressure_pa: f64,
    ) -> Self {
        let lat = latitude_deg.clamp(-90.0, 90.0);
        let lon = (longitude_deg + 180.0).rem_euclid(360.0) - 180.0;
        match sun::position(utc, lat, lon, altitude_m) {
            Ok(p) => Self::of_position(time_s, &p, altitude_m, pressure_pa, ground_pressure_pa),
            Err(_) => Self::night(time_s),
        }
    }

    /// The sky for a known sun position.
    pub fn of_position(
        time_s: f64,
        p: &SunPosition,
        altitude_m: f64,
        pressure_pa: f64,
        ground_pressure_pa: f64,
    ) -> Self {
        Self {
            computed_at_s: time_s,
            sun_elevation_deg: p.elevation_deg,
            sun_azimuth_deg: p.azimuth_deg,
            above_horizon: sun::above_horizon(p.elevation_deg, altitude_m),
            direct_flux_wm2: sun::direct_flux_wm2(p, altitude_m, pressure_pa),
            // The ground sees the sun only above its own (undipped) horizon.
            ground_direct_flux_wm2: sun::direct_flux_wm2(p, 0.0, ground_pressure_pa),
        }
    }

    /// No sun.
    pub fn night(time_s: f64) -> Self {
        Self {
            computed_at_s: time_s,
            sun_elevation_deg: -90.0,
            sun_azimuth_deg: 0.0,
            above_horizon: false,
            direct_flux_wm2: 0.0,
            ground_direct_flux_wm2: 0.0,
        }
    }

    /// Whether the held value is due for an update at `time_s`.
    pub fn is_due(&self, time_s: f64) -> bool {
        time_s >= self.computed_at_s + SKY_UPDATE_PERIOD_S - 1e-9 || time_s < self.computed_at_s
    }
}

#[cfg(test)]
mod tests {
    use crate::config::Config;
    use crate::sim::Simulator;

    #[test]
    fn the_clock_carries_utc_and_the_morning_sun_climbs() {
        let cfg = Config::default();
        let mut sim = Simulator::new(&cfg);
        let o0 = sim.outputs();
        assert_eq!(o0.utc_unix_s, cfg.launch.utc.unix_s());
        // 05:44 local mean solar time at 40 N on the solstice: the sun is up, low, in the
        // north-east.
        assert!(
            o0.sun_elevation_deg > 5.0 && o0.sun_elevation_deg < 20.0,
            "{o0:?}"
        );
        assert!(
            o0.sun_azimuth_deg > 45.0 && o0.sun_azimuth_deg < 90.0,
            "{o0:?}"
        );
        sim.advance(3_600.0);
        let o1 = sim.outputs();
        assert!((o1.utc_unix_s - o0.utc_unix_s - 3_600.0).abs() < 1e-6);
        // An hour later it is ~10 deg higher (15 deg/h times the sine of the path's slope).
        let climb = o1.sun_elevation_deg - o0.sun_elevation_deg;
        assert!(climb > 8.0 && climb < 13.0, "{climb}");
        // Held for at most one update period: the held value is that of the last second.
        assert!(sim.time_s() - sim.state.sky.computed_at_s <= super::SKY_UPDATE_PERIOD_S);
    }
}
