//! The sun's feed-forward: the gases' warming (sunrise) or cooling (sunset) rate the
//! autopilot expects from the sun's elevation, which it computes from its own clock (UTC)
//! and GNSS position with the same solar-position code the simulator uses
//! (`balloon_physics::sun`, NREL SPA). Pure: UTC and position in, a rate out.
//!
//! **The model.** Seen from the balloon the sun's direct beam switches on when the sun's
//! centre climbs over the *dipped* horizon (`-acos(R / (R + h))`, -4.5 deg at 20 km) and
//! the air mass in its path falls steeply over the next few degrees; in the simulator's
//! radiation balance (docs/model.md 5c) the gases' superheat follows the elevation through
//! that band at a nearly constant slope (measured at 20 km, 40 N, summer: +2.2 K from -4.5
//! to +3 deg, ~0.3 K/deg; the same fall at sunset). So the predicted rate is
//!
//! `dT/dt = gain_k_per_deg x de/dt` while the elevation is in
//! `[-dip, -dip + BAND_DEG]`, else 0,
//!
//! with `de/dt` the elevation's rate over the next [`RATE_STEP_S`] (positive at sunrise,
//! negative at sunset). `gain_k_per_deg` is the `CTL_SUN_FF` parameter (0 = off): the film's
//! absorptivity and emissivity set it, and the autopilot cannot know them, so the team
//! sets it from flight data.
//!
//! **What the law does with it** ([`super::cascade`]): only while the law rides an
//! envelope limit does the gases' temperature move the limit, so only there is it fed
//! forward: the predicted pressure rate `P_in / T_gas x dT/dt` is taken out of the blower
//! flow (venting as a sunrise raises the dp at the working ceiling; filling as a sunset
//! lowers it at the taut floor) instead of following the measured dp one air-loop time
//! constant late.
//! Holding a full envelope's altitude needs nothing: the gases' temperature does not
//! change the buoyancy of a fixed volume.
//!
//! Known limitations: clouds, albedo and the film's properties are not known to the
//! autopilot (one gain for the whole band); the band's shape (a constant slope) is a fit
//! to the simulator's sky, not to flight data; no rate outside the band (the slow daily
//! swing is left to the feedback).

use balloon_physics::sun;
use balloon_physics::utc::Utc;

/// Width of the transition band above the dipped horizon, deg: where the simulator's
/// superheat follows the elevation at a near-constant slope (measured: it flattens above
/// ~+3 deg at 20 km, i.e. ~7.5 deg above the dipped horizon).
pub const BAND_DEG: f64 = 8.0;
/// Time step of the elevation's rate, s (the sun moves at most 0.25 deg/min; a minute
/// gives the rate to ~1e-4 deg/s with SPA's 3e-4 deg accuracy).
pub const RATE_STEP_S: f64 = 60.0;
/// Largest `CTL_SUN_FF`, K/deg: ten times the measured slope.
pub const MAX_GAIN_K_PER_DEG: f64 = 3.0;

/// The predicted gases' heating rate from the sun, K/s (negative: cooling), at `utc` over
/// (`latitude_deg`, `longitude_deg`) at `altitude_m`; 0 with the gain 0, outside the band,
/// or where the sun cannot be computed (non-finite inputs, a latitude beyond the poles).
pub fn heating_rate_kps(
    gain_k_per_deg: f64,
    utc: Utc,
    latitude_deg: f64,
    longitude_deg: f64,
    altitude_m: f64,
) -> f64 {
    if gain_k_per_deg <= 0.0 || !gain_k_per_deg.is_finite() || !altitude_m.is_finite() {
        return 0.0;
    }
    let at = |u: Utc| sun::position(u, latitude_deg, longitude_deg, altitude_m.max(0.0));
    let (Ok(now), Ok(next)) = (at(utc), at(utc.plus_s(RATE_STEP_S))) else {
        return 0.0;
    };
    let above_dip_deg = now.elevation_deg + sun::horizon_dip_deg(altitude_m);
    if !(0.0..=BAND_DEG).contains(&above_dip_deg) {
        return 0.0;
    }
    let rate_deg_s = (next.elevation_deg - now.elevation_deg) / RATE_STEP_S;
    let r = gain_k_per_deg.min(MAX_GAIN_K_PER_DEG) * rate_deg_s;
    if r.is_finite() { r } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn utc(s: &str) -> Utc {
        Utc::parse(s).expect("utc")
    }

    // 40 N 116 E, summer solstice 2026: sunrise at the ground ~21:00 UTC the day before;
    // seen from 20 km the sun's centre crosses the dipped horizon (-4.5 deg) ~20 min earlier.
    const LAT: f64 = 40.0;
    const LON: f64 = 116.0;

    #[test]
    fn off_at_noon_and_at_midnight_and_with_a_zero_gain() {
        // Local noon ~04:15 UTC, midnight ~16:15 UTC.
        assert_eq!(
            heating_rate_kps(0.3, utc("2026-06-21T04:15:00Z"), LAT, LON, 20_000.0),
            0.0
        );
        assert_eq!(
            heating_rate_kps(0.3, utc("2026-06-21T16:15:00Z"), LAT, LON, 20_000.0),
            0.0
        );
        assert_eq!(
            heating_rate_kps(0.0, utc("2026-06-20T20:50:00Z"), LAT, LON, 20_000.0),
            0.0
        );
    }

    #[test]
    fn warms_after_the_sun_clears_the_dipped_horizon_and_cools_before_it_sets() {
        // Scan the morning of the solstice for the band: the rate is positive inside it,
        // of the gain times the sun's ~0.0028 deg/s climb at 40 N.
        let mut warm = Vec::new();
        let mut t = utc("2026-06-20T19:30:00Z");
        for _ in 0..240 {
            let r = heating_rate_kps(0.3, t, LAT, LON, 20_000.0);
            assert!(r >= 0.0, "{r} at {t:?}");
            if r > 0.0 {
                warm.push(r);
            }
            t = t.plus_s(30.0);
        }
        // The band is 8 deg wide: at ~0.17 deg/min, ~47 min, i.e. ~94 samples of 30 s.
        assert!(warm.len() > 70 && warm.len() < 120, "{}", warm.len());
        let mean = warm.iter().sum::<f64>() / warm.len() as f64;
        assert!(mean > 0.3 * 0.0020 && mean < 0.3 * 0.0035, "{mean}");
        // The evening: cooling, the mirror image.
        let mut cool = 0;
        let mut t = utc("2026-06-21T10:30:00Z");
        for _ in 0..240 {
            let r = heating_rate_kps(0.3, t, LAT, LON, 20_000.0);
            assert!(r <= 0.0, "{r} at {t:?}");
            cool += usize::from(r < 0.0);
            t = t.plus_s(30.0);
        }
        assert!(cool > 70 && cool < 120, "{cool}");
    }

    #[test]
    fn bad_inputs_give_no_rate_rather_than_a_panic() {
        let t = utc("2026-06-20T20:50:00Z");
        for (lat, lon, alt, g) in [
            (f64::NAN, LON, 20_000.0, 0.3),
            (LAT, f64::INFINITY, 20_000.0, 0.3),
            (95.0, LON, 20_000.0, 0.3),
            (LAT, LON, f64::NAN, 0.3),
            (LAT, LON, 20_000.0, f64::NAN),
            (LAT, LON, 20_000.0, -1.0),
        ] {
            let r = heating_rate_kps(g, t, lat, lon, alt);
            assert!(r.is_finite(), "{lat} {lon} {alt} {g}: {r}");
        }
    }
}
