//! The sun seen from the balloon: position (NREL's Solar Position Algorithm, from the
//! `solar-positioning` crate), the horizon's dip at altitude, and the direct solar flux
//! after the air mass above the balloon.
//!
//! - Position: topocentric (parallax for the observer's height), **without refraction**
//!   (a balloon at 20 km has almost no air above it to bend the ray, and the radiation model
//!   wants the geometric direction). Elevation is degrees above the astronomical horizon
//!   (the plane normal to the local vertical); azimuth degrees clockwise from north.
//!   SPA's uncertainty is +-0.0003 deg (Reda & Andreas 2003, NREL/TP-560-34302), Delta T is
//!   the crate's Espenak-Meeus estimate unless given.
//! - Horizon: seen from altitude h above a spherical Earth of radius R the horizon dips by
//!   `acos(R / (R + h))` below the astronomical horizon (4.53 deg at 20 km), so the sun's
//!   centre is visible down to that elevation ([`above_horizon`]).
//! - Direct flux: `S = S0 / r^2 * tau`, S0 = [`SOLAR_CONSTANT_WM2`] at 1 AU, r the
//!   Earth-Sun distance from SPA, and the transmittance of the air mass above the balloon
//!   after Kreith & Kreider (1974, NCAR-TN/STR-65) as EarthSHAB's `radiation.py` uses it:
//!   `AM = (p / p0) (sqrt(1229 + (614 sin e)^2) - 614 sin e)`,
//!   `tau = (exp(-0.65 AM) + exp(-0.095 AM)) / 2`.
//!
//! Known limitations: a sun below the astronomical horizon (but above the dipped one) is
//! given the same air-mass formula with a negative sine, which underestimates the long
//! grazing path through the dense air below the balloon; no refraction, no limb (the sun is
//! a point at its centre).

use solar_positioning::{Location, SolarEvents, SolarPositions, time::JulianDate};

use crate::utc::Utc;

/// Total solar irradiance at 1 AU, W/m^2 (Kopp & Lean 2011, SORCE/TIM: 1360.8 +- 0.5).
pub const SOLAR_CONSTANT_WM2: f64 = 1361.0;
/// Sea-level pressure of the air-mass formula, Pa.
const AIR_MASS_REFERENCE_PRESSURE_PA: f64 = 101_325.0;
/// Mean radius of the Earth, m (the horizon-dip sphere).
pub const EARTH_MEAN_RADIUS_M: f64 = 6_371_000.0;

/// Why a sun position could not be computed (coordinates out of range, time not finite).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("sun position: {0}")]
pub struct SunError(pub String);

/// Where the sun is, seen from one point at one instant.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SunPosition {
    /// Topocentric elevation of the sun's centre above the astronomical horizon, deg, no
    /// refraction.
    pub elevation_deg: f64,
    /// Azimuth, deg clockwise from north, [0, 360).
    pub azimuth_deg: f64,
    /// Earth-Sun distance, AU.
    pub distance_au: f64,
}

/// Delta T (TT - UT1), s, estimated for the instant (Espenak & Meeus polynomials with the
/// crate's updated fits).
pub fn delta_t_s(utc: Utc) -> f64 {
    solar_positioning::delta_t::estimate(utc.decimal_year()).unwrap_or(69.0)
}

/// The sun's position at `utc` seen from (`latitude_deg`, `longitude_deg`, `altitude_m`
/// above sea level), with Delta T estimated.
pub fn position(
    utc: Utc,
    latitude_deg: f64,
    longitude_deg: f64,
    altitude_m: f64,
) -> Result<SunPosition, SunError> {
    position_with_delta_t(utc, latitude_deg, longitude_deg, altitude_m, delta_t_s(utc))
}

/// [`position`] with an explicit Delta T, s.
pub fn position_with_delta_t(
    utc: Utc,
    latitude_deg: f64,
    longitude_deg: f64,
    altitude_m: f64,
    delta_t_s: f64,
) -> Result<SunPosition, SunError> {
    let err = |e: solar_positioning::Error| SunError(e.to_string());
    let jd = JulianDate::new(utc.julian_date(), delta_t_s).map_err(err)?;
    let prepared = SolarPositions::new()
        .for_time_from_julian(jd)
        .map_err(err)?;
    let location = Location {
        latitude: latitude_deg,
        longitude: longitude_deg,
    };
    let p = prepared.at(location, altitude_m, None).map_err(err)?;
    Ok(SunPosition {
        elevation_deg: p.elevation_angle(),
        azimuth_deg: p.azimuth(),
        distance_au: prepared.earth_radius_vector().unwrap_or(1.0),
    })
}

/// Dip of the horizon below the astronomical horizon seen from `altitude_m` above the
/// ground sphere, deg (0 at or below sea level). Geometric, no refraction.
pub fn horizon_dip_deg(altitude_m: f64) -> f64 {
    let h = altitude_m.max(0.0);
    (EARTH_MEAN_RADIUS_M / (EARTH_MEAN_RADIUS_M + h))
        .acos()
        .to_degrees()
}

/// Whether the sun's centre at `elevation_deg` is above the horizon seen from `altitude_m`.
pub fn above_horizon(elevation_deg: f64, altitude_m: f64) -> bool {
    elevation_deg > -horizon_dip_deg(altitude_m)
}

/// Relative air mass above a point at ambient pressure `pressure_pa` for a sun at
/// `elevation_deg` (Kreith & Kreider; 1 for the zenith at sea level, ~0.055 at 20 km).
pub fn air_mass(elevation_deg: f64, pressure_pa: f64) -> f64 {
    let s = 614.0 * elevation_deg.to_radians().sin();
    (pressure_pa / AIR_MASS_REFERENCE_PRESSURE_PA) * ((1229.0 + s * s).sqrt() - s)
}

/// Direct-beam transmittance of an air mass (Kreith & Kreider).
pub fn transmittance(air_mass: f64) -> f64 {
    0.5 * ((-0.65 * air_mass).exp() + (-0.095 * air_mass).exp())
}

/// Direct solar flux on a surface normal to the beam at a point with ambient pressure
/// `pressure_pa` and horizon dip of `altitude_m`, W/m^2: zero when the sun is below that
/// horizon.
pub fn direct_flux_wm2(sun: &SunPosition, altitude_m: f64, pressure_pa: f64) -> f64 {
    if !above_horizon(sun.elevation_deg, altitude_m) {
        return 0.0;
    }
    SOLAR_CONSTANT_WM2 / (sun.distance_au * sun.distance_au)
        * transmittance(air_mass(sun.elevation_deg, pressure_pa))
}

/// Sunrise, solar noon (upper transit) and sunset of the UTC day that contains `day`, at a
/// ground site, with the standard -0.8333 deg horizon (refraction and the sun's radius):
/// the times almanacs publish. `None` where the day has no such event (polar day or night).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DayEvents {
    pub sunrise: Option<Utc>,
    pub solar_noon: Option<Utc>,
    pub sunset: Option<Utc>,
}

/// [`DayEvents`] between `start` and 24 h later (a whole local day when `start` is local
/// midnight expressed in UTC).
pub fn day_events(
    start: Utc,
    latitude_deg: f64,
    longitude_deg: f64,
    delta_t_s: f64,
) -> Result<DayEvents, SunError> {
    let err = |e: solar_positioning::Error| SunError(e.to_string());
    let (a, b) = (start.julian_date(), start.julian_date() + 1.0);
    let location = Location {
        latitude: latitude_deg,
        longitude: longitude_deg,
    };
    let events = SolarEvents::new();
    let horizon = solar_positioning::Horizon::SunriseSunset;
    let to_utc = |jd: f64| Utc::from_unix_s((jd - crate::utc::UNIX_EPOCH_JULIAN_DATE) * 86_400.0);
    Ok(DayEvents {
        sunrise: events
            .next_rise_from_julian(a, b, location, delta_t_s, horizon)
            .map_err(err)?
            .map(to_utc),
        solar_noon: events
            .next_transit_from_julian(a, b, longitude_deg, delta_t_s)
            .map_err(err)?
            .map(to_utc),
        sunset: events
            .next_set_from_julian(a, b, location, delta_t_s, horizon)
            .map_err(err)?
            .map(to_utc),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn horizon_dips_with_altitude() {
        assert_eq!(horizon_dip_deg(0.0), 0.0);
        assert_eq!(horizon_dip_deg(-100.0), 0.0);
        // acos(6371 / 6391) = 4.5340 deg.
        assert!((horizon_dip_deg(20_000.0) - 4.5340).abs() < 1e-4);
        assert!(above_horizon(-4.0, 20_000.0));
        assert!(!above_horizon(-4.0, 1_000.0));
    }

    #[test]
    fn thin_air_above_the_balloon_passes_almost_all_the_beam() {
        // Zenith sun at sea level: AM = sqrt(1229 + 614^2) - 614 = 1.0003.
        assert!((air_mass(90.0, 101_325.0) - 1.0).abs() < 1e-3);
        let sea = transmittance(air_mass(90.0, 101_325.0));
        let float = transmittance(air_mass(90.0, 5_529.0));
        assert!(sea > 0.6 && sea < 0.75, "{sea}");
        assert!(float > 0.97 && float < 1.0, "{float}");
        let sun = SunPosition {
            elevation_deg: 30.0,
            azimuth_deg: 180.0,
            distance_au: 1.0,
        };
        let s = direct_flux_wm2(&sun, 20_000.0, 5_529.0);
        assert!(s > 1300.0 && s < SOLAR_CONSTANT_WM2, "{s}");
        let set = SunPosition {
            elevation_deg: -5.0,
            ..sun
        };
        assert_eq!(direct_flux_wm2(&set, 20_000.0, 5_529.0), 0.0);
    }

    #[test]
    fn bad_coordinates_are_an_error_not_a_panic() {
        let t = Utc::from_unix_s(1.7e9);
        assert!(position(t, 91.0, 0.0, 0.0).is_err());
        assert!(position(t, 0.0, f64::NAN, 0.0).is_err());
        assert!(position(Utc::from_unix_s(f64::NAN), 0.0, 0.0, 0.0).is_err());
    }
}
