//! A forecast field: u, v, temperature and geopotential height on isobaric levels, on a
//! regular latitude/longitude grid, at several forecast times; interpolated in 4-D.
//!
//! ## Interpolation (as tawhiri does for GFS)
//! 1. **Time and space**: the two forecast times around `t` and the four grid points
//!    around (lat, lon) give eight columns; each level's u, v, T and geopotential height
//!    are combined with the trilinear weights (linear in time, bilinear in lat/lon degrees)
//!    into one column at the point.
//! 2. **Vertical**: the altitude is converted to geopotential height and located between
//!    the two levels of the column around it; u, v and T are linear in geopotential height
//!    there and the logarithm of pressure too (the levels' pressures are exact, so the
//!    pressure is continuous and hydrostatic to within the layer's curvature).
//! 3. Density from the gas law with the project's one gas constant (dry air).
//!
//! ## Outside the field
//! - Above the top or below the bottom level: the end level's T, u, v are held and the
//!   pressure follows the isothermal hydrostatic layer from it.
//! - Beyond the grid's edges or its first/last forecast time: the nearest edge (time) is
//!   used. Both are flagged [`Sample::outside`](super::Sample); the simulator counts them
//!   and the run warns. The launch point and start time must be inside
//!   ([`ForecastField::check_point`]): a forecast that does not contain them is an error
//!   before the flight.
//!
//! Longitudes: the grid's own convention (0..360 or -180..180); a query longitude is
//! shifted by whole turns into the grid's range. A grid that wraps round the globe is not
//! interpolated across its seam (the edge is held, flagged outside).

use nalgebra::Vector3;

use super::{AirPoint, Sample, ambient_from};
use crate::atmosphere::{Atmosphere, G0_MPS2, R_AIR_JKGK};

/// The four variables of one (time, level) plane, each `lats.len() * lons.len()` values,
/// latitude-major (index `i_lat * n_lon + i_lon`).
#[derive(Debug, Clone, PartialEq)]
pub struct Plane {
    /// Eastward wind, m/s.
    pub u_mps: Vec<f64>,
    /// Northward wind, m/s.
    pub v_mps: Vec<f64>,
    /// Temperature, K.
    pub t_k: Vec<f64>,
    /// Geopotential height, gpm.
    pub gh_m: Vec<f64>,
}

/// The field. Axes ascending (latitude, longitude, time) and pressure descending (so that
/// level index grows with height).
#[derive(Debug, Clone, PartialEq)]
pub struct ForecastField {
    /// Reference (analysis) time, for messages: `YYYY-MM-DDTHH:MM:SSZ`.
    pub reference_time: String,
    pub lats_deg: Vec<f64>,
    pub lons_deg: Vec<f64>,
    /// Isobaric levels, Pa, descending.
    pub levels_pa: Vec<f64>,
    /// Forecast times, s after the reference time, ascending.
    pub times_s: Vec<f64>,
    /// Planes indexed `[i_time * levels + i_level]`.
    pub planes: Vec<Plane>,
}

/// Index below `x` in an ascending axis and the fraction towards the next; clamped at
/// the ends (second value: was it outside).
fn bracket(axis: &[f64], x: f64) -> ((usize, usize, f64), bool) {
    let n = axis.len();
    if n == 1 {
        return ((0, 0, 0.0), x != axis[0]);
    }
    if x <= axis[0] {
        return ((0, 0, 0.0), x < axis[0]);
    }
    if x >= axis[n - 1] {
        return ((n - 1, n - 1, 0.0), x > axis[n - 1]);
    }
    let i = axis.partition_point(|a| *a <= x) - 1;
    ((i, i + 1, (x - axis[i]) / (axis[i + 1] - axis[i])), false)
}

/// One interpolated column: per level (gh m, T K, u m/s, v m/s).
type Column = Vec<[f64; 4]>;

impl ForecastField {
    /// Checks the shape and the values; errors say which axis or plane is wrong.
    pub fn validate(&self) -> Result<(), String> {
        let strictly = |name: &str, a: &[f64], ascending: bool| {
            if a.is_empty() {
                return Err(format!("no {name}"));
            }
            if a.iter().any(|x| !x.is_finite())
                || a.windows(2)
                    .any(|w| (w[1] > w[0]) != ascending || w[1] == w[0])
            {
                return Err(format!("{name} are not strictly monotonic"));
            }
            Ok(())
        };
        strictly("latitudes", &self.lats_deg, true)?;
        strictly("longitudes", &self.lons_deg, true)?;
        strictly("isobaric levels", &self.levels_pa, false)?;
        strictly("forecast times", &self.times_s, true)?;
        if self.levels_pa.len() < 2 {
            return Err(format!(
                "needs at least 2 isobaric levels, found {}",
                self.levels_pa.len()
            ));
        }
        let n = self.lats_deg.len() * self.lons_deg.len();
        if self.planes.len() != self.levels_pa.len() * self.times_s.len() {
            return Err("planes do not match levels x times".into());
        }
        for (k, p) in self.planes.iter().enumerate() {
            let (it, il) = (k / self.levels_pa.len(), k % self.levels_pa.len());
            let at = format!(
                "{} hPa at +{} h",
                self.levels_pa[il] / 100.0,
                self.times_s[it] / 3600.0
            );
            for (name, vals, lo, hi) in [
                ("u (m/s)", &p.u_mps, -250.0, 250.0),
                ("v (m/s)", &p.v_mps, -250.0, 250.0),
                ("temperature (K)", &p.t_k, 150.0, 350.0),
                ("geopotential height (gpm)", &p.gh_m, -1000.0, 80_000.0),
            ] {
                if vals.len() != n {
                    return Err(format!(
                        "{name} at {at}: {} values for {n} grid points",
                        vals.len()
                    ));
                }
                if let Some(v) = vals.iter().find(|v| !(lo..=hi).contains(*v)) {
                    return Err(format!(
                        "{name} at {at}: value {v} is out of range: allowed [{lo}, {hi}] (a missing value or a corrupt message)"
                    ));
                }
            }
        }
        Ok(())
    }

    pub fn describe(&self) -> String {
        format!(
            "forecast field from {}: {} x {} points (lat {:.2}..{:.2}, lon {:.2}..{:.2}), {} levels ({:.0}..{:.0} hPa), {} times (+{:.1}..+{:.1} h)",
            self.reference_time,
            self.lats_deg.len(),
            self.lons_deg.len(),
            self.lats_deg[0],
            self.lats_deg[self.lats_deg.len() - 1],
            self.lons_deg[0],
            self.lons_deg[self.lons_deg.len() - 1],
            self.levels_pa.len(),
            self.levels_pa[0] / 100.0,
            self.levels_pa[self.levels_pa.len() - 1] / 100.0,
            self.times_s.len(),
            self.times_s[0] / 3600.0,
            self.times_s[self.times_s.len() - 1] / 3600.0,
        )
    }

    /// The query longitude shifted by whole turns into the grid's range (if it can be).
    fn grid_lon(&self, lon_deg: f64) -> f64 {
        let lo = self.lons_deg[0];
        let shifted = lo + (lon_deg - lo).rem_euclid(360.0);
        if shifted <= self.lons_deg[self.lons_deg.len() - 1] {
            shifted
        } else {
            // Outside either way: pick the nearer edge's side.
            let hi = self.lons_deg[self.lons_deg.len() - 1];
            if shifted - hi < lo + 360.0 - shifted {
                shifted
            } else {
                shifted - 360.0
            }
        }
    }

    /// Error unless the point is inside the grid and the time inside the forecast times.
    pub fn check_point(&self, p: &AirPoint) -> Result<(), String> {
        let (_, lat_out) = bracket(&self.lats_deg, p.latitude_deg);
        let (_, lon_out) = bracket(&self.lons_deg, self.grid_lon(p.longitude_deg));
        let (_, t_out) = bracket(&self.times_s, p.time_s);
        if lat_out || lon_out {
            return Err(format!(
                "the launch point {:.4} N {:.4} E is outside the grid (lat {:.2}..{:.2}, lon {:.2}..{:.2})",
                p.latitude_deg,
                p.longitude_deg,
                self.lats_deg[0],
                self.lats_deg[self.lats_deg.len() - 1],
                self.lons_deg[0],
                self.lons_deg[self.lons_deg.len() - 1]
            ));
        }
        if t_out {
            return Err(format!(
                "the start time +{:.2} h after {} is outside the forecast times +{:.2}..+{:.2} h (set weather.start_offset_s)",
                p.time_s / 3600.0,
                self.reference_time,
                self.times_s[0] / 3600.0,
                self.times_s[self.times_s.len() - 1] / 3600.0
            ));
        }
        Ok(())
    }

    /// The column at a point and time (step 1 of the module doc) and whether it was outside.
    fn column(&self, p: &AirPoint) -> (Column, bool) {
        let ((la0, la1, fla), lat_out) = bracket(&self.lats_deg, p.latitude_deg);
        let ((lo0, lo1, flo), lon_out) = bracket(&self.lons_deg, self.grid_lon(p.longitude_deg));
        let ((t0, t1, ft), t_out) = bracket(&self.times_s, p.time_s);
        let n_lon = self.lons_deg.len();
        let n_lev = self.levels_pa.len();
        let corners = [
            (la0 * n_lon + lo0, (1.0 - fla) * (1.0 - flo)),
            (la0 * n_lon + lo1, (1.0 - fla) * flo),
            (la1 * n_lon + lo0, fla * (1.0 - flo)),
            (la1 * n_lon + lo1, fla * flo),
        ];
        let mut col = vec![[0.0; 4]; n_lev];
        for (it, wt) in [(t0, 1.0 - ft), (t1, ft)] {
            if wt == 0.0 {
                continue;
            }
            for (il, c) in col.iter_mut().enumerate() {
                let plane = &self.planes[it * n_lev + il];
                for &(k, w) in &corners {
                    let w = w * wt;
                    c[0] += w * plane.gh_m[k];
                    c[1] += w * plane.t_k[k];
                    c[2] += w * plane.u_mps[k];
                    c[3] += w * plane.v_mps[k];
                }
            }
        }
        (col, lat_out || lon_out || t_out)
    }

    /// Geometric altitude range (m) of the levels above the point at its time.
    pub fn altitude_range_m(&self, p: &AirPoint) -> (f64, f64) {
        let (col, _) = self.column(p);
        let to_geometric = super::sounding::geometric_m;
        (to_geometric(col[0][0]), to_geometric(col[col.len() - 1][0]))
    }

    /// The air at a point (steps 2 and 3 of the module doc).
    pub fn sample(&self, p: &AirPoint) -> Sample {
        let (col, mut outside) = self.column(p);
        let h = Atmosphere::geopotential_m(p.altitude_m);
        let n = col.len();
        let ln_p = |i: usize| self.levels_pa[i].ln();
        let (pressure_pa, t_k, u, v) = if h < col[0][0] || h > col[n - 1][0] {
            outside = true;
            let i = if h < col[0][0] { 0 } else { n - 1 };
            let [gh, t, u, v] = col[i];
            let p = (ln_p(i) - G0_MPS2 * (h - gh) / (R_AIR_JKGK * t)).exp();
            (p, t, u, v)
        } else {
            // Levels are by increasing height (pressure descending); find the layer.
            let i = col[..n - 1].iter().rposition(|c| c[0] <= h).unwrap_or(0);
            let (a, b) = (col[i], col[i + 1]);
            let f = if b[0] > a[0] {
                (h - a[0]) / (b[0] - a[0])
            } else {
                0.0
            };
            let lerp = |x: f64, y: f64| x + f * (y - x);
            (
                lerp(ln_p(i), ln_p(i + 1)).exp(),
                lerp(a[1], b[1]),
                lerp(a[2], b[2]),
                lerp(a[3], b[3]),
            )
        };
        Sample {
            ambient: ambient_from(pressure_pa, t_k, p.altitude_m),
            wind_ned_mps: Vector3::new(v, u, 0.0),
            outside,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2 x 2 grid, 2 levels, 2 times; every variable a known linear function of lat,
    /// lon, level and time, so that trilinear interpolation reproduces it exactly.
    fn field() -> ForecastField {
        let lats = vec![40.0, 41.0];
        let lons = vec![116.0, 117.0];
        let levels = vec![10_000.0, 5_000.0];
        let times = vec![0.0, 10_800.0];
        let mut planes = Vec::new();
        for t in &times {
            for (il, _) in levels.iter().enumerate() {
                let mut pl = Plane {
                    u_mps: vec![],
                    v_mps: vec![],
                    t_k: vec![],
                    gh_m: vec![],
                };
                for la in &lats {
                    for lo in &lons {
                        let (dla, dlo, dt) = (la - 40.0, lo - 116.0, t / 10_800.0);
                        pl.u_mps
                            .push(10.0 + 4.0 * dla + 2.0 * dlo + 6.0 * dt + 5.0 * il as f64);
                        pl.v_mps.push(-3.0 + dla - dlo + dt);
                        pl.t_k.push(216.0 + 2.0 * dla + il as f64 * 4.0 + 3.0 * dt);
                        pl.gh_m.push(16_000.0 + il as f64 * 4_500.0 + 10.0 * dla);
                    }
                }
                planes.push(pl);
            }
        }
        ForecastField {
            reference_time: "2026-01-01T00:00:00Z".into(),
            lats_deg: lats,
            lons_deg: lons,
            levels_pa: levels,
            times_s: times,
            planes,
        }
    }

    fn at(lat: f64, lon: f64, gh: f64, t: f64) -> AirPoint {
        AirPoint {
            latitude_deg: lat,
            longitude_deg: lon,
            altitude_m: super::super::sounding::geometric_m(gh),
            time_s: t,
        }
    }

    #[test]
    fn interpolates_between_grid_points_levels_and_times() {
        let f = field();
        f.validate().unwrap();
        // Halfway in lat and lon, a quarter in time, the middle of the layer (gh at that
        // lat: 16 005 + 2 250).
        let s = f.sample(&at(40.5, 116.5, 18_255.0, 2_700.0));
        assert!(!s.outside);
        let u = 10.0 + 2.0 + 1.0 + 1.5 + 2.5;
        let v = -3.0 + 0.5 - 0.5 + 0.25;
        let t = 216.0 + 1.0 + 2.0 + 0.75;
        assert!((s.wind_ned_mps.y - u).abs() < 1e-9, "{}", s.wind_ned_mps);
        assert!((s.wind_ned_mps.x - v).abs() < 1e-9);
        assert!((s.ambient.temperature_k - t).abs() < 1e-9);
        // ln p halfway between the levels: the geometric mean.
        let p = (10_000.0f64 * 5_000.0).sqrt();
        assert!(
            (s.ambient.pressure_pa - p).abs() < 1e-6,
            "{}",
            s.ambient.pressure_pa
        );
    }

    #[test]
    fn at_a_level_gives_its_pressure() {
        let f = field();
        let s = f.sample(&at(40.0, 116.0, 16_000.0, 0.0));
        assert!((s.ambient.pressure_pa - 10_000.0).abs() < 1e-6);
        assert!((s.wind_ned_mps.y - 10.0).abs() < 1e-9);
    }

    #[test]
    fn outside_in_space_time_or_height_is_flagged_and_held() {
        let f = field();
        let inside = f.sample(&at(41.0, 117.0, 18_000.0, 10_800.0));
        let beyond = f.sample(&at(42.0, 118.0, 18_000.0, 20_000.0));
        assert!(!inside.outside && beyond.outside);
        assert!((inside.wind_ned_mps - beyond.wind_ned_mps).norm() < 1e-9);
        let above = f.sample(&at(40.0, 116.0, 21_500.0, 0.0));
        assert!(above.outside && above.ambient.pressure_pa < 5_000.0);
        assert!(f.check_point(&at(40.5, 116.5, 0.0, 0.0)).is_ok());
        let err = f.check_point(&at(45.0, 116.5, 0.0, 0.0)).unwrap_err();
        assert!(err.contains("outside the grid"), "{err}");
        let err = f.check_point(&at(40.5, 116.5, 0.0, 20_000.0)).unwrap_err();
        assert!(err.contains("start time"), "{err}");
    }

    #[test]
    fn longitudes_shift_into_the_grid_convention() {
        let mut f = field();
        f.lons_deg = vec![250.0, 251.0];
        let a = f.sample(&at(40.5, -109.5, 18_000.0, 0.0));
        let b = f.sample(&at(40.5, 250.5, 18_000.0, 0.0));
        assert!(!a.outside);
        assert_eq!(a, b);
    }

    #[test]
    fn missing_values_are_rejected_with_the_level() {
        let mut f = field();
        f.planes[1].t_k[2] = 9.999e20;
        let err = f.validate().unwrap_err();
        assert!(
            err.contains("temperature") && err.contains("50 hPa"),
            "{err}"
        );
    }
}
