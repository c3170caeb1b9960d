//! Where the pod lands after a flight termination: the winds the vehicle observed
//! ([`WindLog`]) and the parachute descent integrated through them
//! ([`predict_landing`]). Pure: no clock, no I/O.
//!
//! Winds: a balloon drifts with the air, so its GNSS horizontal velocity at an altitude is
//! the wind there (to within the lag of its drag, seconds). While released and before a
//! termination the autopilot records it per altitude band of [`WIND_BAND_M`] (the mean of
//! every sample in the band); the ascent fills the bands from the ground to the float. A band
//! never visited takes the nearest visited bands' winds (linear between two, constant beyond
//! the ends); with no sample at all the air is taken as still.
//!
//! Descent: after the cut the pod falls under its parachute at the terminal rate
//! `v_t(h) = sqrt(2 m g(h) / (rho(h) Cd A))`, with `rho` of the US Standard Atmosphere 1976
//! (the autopilot's model of the air), `m` the pod mass and `Cd A` the descent drag area of
//! the vehicle description (`balloon_physics::vehicle::PodConfig::descent_drag_area_m2`),
//! and drifts with the wind of its altitude. Quasi-steady: the seconds the pod takes to reach
//! its terminal rate after the cut are not modelled (at 20 km the pod reaches 20 m/s in about
//! 2 s, 40 m of fall). Steps of [`STEP_S`] with the midpoint rule; the ground is the launch
//! site's elevation (no terrain model).

use std::collections::BTreeMap;

use balloon_physics::atmosphere::Atmosphere;
use serde::Serialize;

use crate::fence::{LatLon, offset};

/// Altitude band of the wind log, m.
pub const WIND_BAND_M: f64 = 250.0;
/// Integration step of the descent, s.
pub const STEP_S: f64 = 1.0;
/// The descent is given up after this long, s (a pod that does not come down: a drag area
/// too large to be real).
const MAX_DESCENT_S: f64 = 48.0 * 3600.0;

/// Horizontal winds per altitude band.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WindLog {
    /// Band index -> (sum of north, sum of east m/s, samples).
    bands: BTreeMap<i64, (f64, f64, u32)>,
}

impl WindLog {
    fn band(altitude_m: f64) -> i64 {
        (altitude_m / WIND_BAND_M).floor() as i64
    }

    /// One observation of the air's velocity (north, east m/s) at `altitude_m`. Non-finite
    /// values are ignored.
    pub fn record(&mut self, altitude_m: f64, north_mps: f64, east_mps: f64) {
        if !(altitude_m.is_finite() && north_mps.is_finite() && east_mps.is_finite()) {
            return;
        }
        let b = self.bands.entry(Self::band(altitude_m)).or_default();
        b.0 += north_mps;
        b.1 += east_mps;
        b.2 += 1;
    }

    pub fn is_empty(&self) -> bool {
        self.bands.is_empty()
    }

    fn mean(b: &(f64, f64, u32)) -> (f64, f64) {
        let n = f64::from(b.2.max(1));
        (b.0 / n, b.1 / n)
    }

    /// The wind (north, east m/s) at `altitude_m` (see the module doc).
    pub fn at(&self, altitude_m: f64) -> (f64, f64) {
        let k = Self::band(altitude_m);
        if let Some(b) = self.bands.get(&k) {
            return Self::mean(b);
        }
        let below = self.bands.range(..k).next_back();
        let above = self.bands.range(k + 1..).next();
        match (below, above) {
            (Some((kb, b)), Some((ka, a))) => {
                let f = (k - kb) as f64 / (ka - kb) as f64;
                let (b, a) = (Self::mean(b), Self::mean(a));
                (b.0 + f * (a.0 - b.0), b.1 + f * (a.1 - b.1))
            }
            (Some((_, b)), None) | (None, Some((_, b))) => Self::mean(b),
            (None, None) => (0.0, 0.0),
        }
    }
}

/// What falls: the pod under its parachute.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Parachute {
    pub mass_kg: f64,
    /// Descent drag area `Cd A` (canopy and pod), m^2.
    pub drag_area_m2: f64,
}

impl Parachute {
    /// Terminal descent rate at `altitude_m` in the standard atmosphere, m/s (positive down).
    pub fn terminal_rate_mps(&self, altitude_m: f64) -> f64 {
        let a = Atmosphere::standard().at(altitude_m);
        (2.0 * self.mass_kg * a.gravity_mps2 / (a.density_kgm3 * self.drag_area_m2)).sqrt()
    }
}

/// A predicted landing.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LandingPrediction {
    pub point: LatLon,
    /// Time from the cut to the ground, s.
    pub descent_time_s: f64,
    /// Descent rate at the ground, m/s.
    pub ground_rate_mps: f64,
    /// Horizontal drift from the cut, m.
    pub drift_m: f64,
}

/// Integrates the descent from `start` at `altitude_m` to `ground_altitude_m` (see the module
/// doc). A start at or below the ground lands where it is.
pub fn predict_landing(
    start: LatLon,
    altitude_m: f64,
    ground_altitude_m: f64,
    chute: &Parachute,
    wind: &WindLog,
) -> LandingPrediction {
    let (mut h, mut t, mut east, mut north) = (altitude_m, 0.0, 0.0, 0.0);
    while h > ground_altitude_m && t < MAX_DESCENT_S {
        let v_mid = chute.terminal_rate_mps(h - 0.5 * chute.terminal_rate_mps(h) * STEP_S);
        // The last step is cut to the ground.
        let dt = STEP_S.min((h - ground_altitude_m) / v_mid);
        let h_mid = h - 0.5 * v_mid * dt;
        let (wn, we) = wind.at(h_mid);
        north += wn * dt;
        east += we * dt;
        h -= v_mid * dt;
        t += dt;
        if dt < STEP_S {
            break;
        }
    }
    LandingPrediction {
        point: offset(start, east, north),
        descent_time_s: t,
        ground_rate_mps: chute.terminal_rate_mps(ground_altitude_m),
        drift_m: east.hypot(north),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fence::{distance_m, local_en_m};

    const CHUTE: Parachute = Parachute {
        mass_kg: 30.0,
        drag_area_m2: 16.15,
    };

    fn start() -> LatLon {
        LatLon {
            latitude_deg: 40.0,
            longitude_deg: 116.0,
        }
    }

    /// `integral dh / v_t(h)` from the ground to `h0` by Simpson's rule on 1 m panels: the
    /// descent time without the integrator's steps.
    fn quadrature_time_s(h0: f64) -> f64 {
        let n = (h0 as usize) & !1;
        let dh = h0 / n as f64;
        let f = |h: f64| 1.0 / CHUTE.terminal_rate_mps(h);
        let mut s = f(0.0) + f(h0);
        for k in 1..n {
            s += f(k as f64 * dh) * if k % 2 == 1 { 4.0 } else { 2.0 };
        }
        s * dh / 3.0
    }

    #[test]
    fn terminal_rate_is_the_drag_balance() {
        // 30 kg on 16.15 m^2 at sea level: sqrt(2 * 30 * 9.80665 / (1.225 * 16.15)) = 5.45 m/s.
        let v0 = CHUTE.terminal_rate_mps(0.0);
        assert!((v0 - 5.45).abs() < 0.01, "{v0}");
        // Thinner air, faster fall: at 20 km rho is 0.0889 kg/m^3.
        let v20 = CHUTE.terminal_rate_mps(20_000.0);
        assert!(
            (v20 / v0 - (1.225_f64 / 0.0889).sqrt()).abs() < 0.02,
            "{v20}"
        );
    }

    #[test]
    fn still_air_lands_below_the_cut_after_the_integral_of_the_descent() {
        let p = predict_landing(start(), 20_000.0, 0.0, &CHUTE, &WindLog::default());
        assert!(distance_m(p.point, start()) < 1e-6);
        let want = quadrature_time_s(20_000.0);
        assert!(
            (p.descent_time_s - want).abs() / want < 1e-3,
            "{} vs {want}",
            p.descent_time_s
        );
        assert!((p.ground_rate_mps - 5.45).abs() < 0.01);
        let ground = predict_landing(start(), -5.0, 0.0, &CHUTE, &WindLog::default());
        assert_eq!((ground.descent_time_s, ground.drift_m), (0.0, 0.0));
    }

    #[test]
    fn a_uniform_wind_drifts_the_pod_by_wind_times_descent_time() {
        let mut wind = WindLog::default();
        for h in (0..20_000).step_by(100) {
            wind.record(f64::from(h), 3.0, -4.0);
        }
        let p = predict_landing(start(), 20_000.0, 0.0, &CHUTE, &wind);
        let t = quadrature_time_s(20_000.0);
        let (east, north) = local_en_m(start(), p.point);
        assert!((north - 3.0 * t).abs() < 0.01 * 3.0 * t, "{north}");
        assert!((east + 4.0 * t).abs() < 0.01 * 4.0 * t, "{east}");
        assert!((p.drift_m - 5.0 * p.descent_time_s).abs() < 1.0);
    }

    #[test]
    fn the_wind_log_averages_bands_and_fills_gaps() {
        let mut w = WindLog::default();
        assert_eq!(w.at(1_000.0), (0.0, 0.0), "no samples: still air");
        w.record(100.0, 2.0, 0.0);
        w.record(200.0, 4.0, 0.0); // the same band: mean 3
        w.record(10_100.0, 13.0, 10.0);
        w.record(f64::NAN, 100.0, 100.0);
        assert_eq!(w.at(0.0), (3.0, 0.0));
        assert_eq!(w.at(10_000.0), (13.0, 10.0));
        assert_eq!(
            w.at(30_000.0),
            (13.0, 10.0),
            "constant above the highest band"
        );
        assert_eq!(w.at(-100.0), (3.0, 0.0), "constant below the lowest");
        // Halfway between band 0 and band 40.
        let (n, e) = w.at(5_000.0);
        assert!((n - 8.0).abs() < 1e-9 && (e - 5.0).abs() < 1e-9, "{n} {e}");
    }
}
