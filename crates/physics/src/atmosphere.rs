//! US Standard Atmosphere 1976, 0 to 86 km geometric altitude, plus gravity.
//!
//! This is the one atmosphere of the project: the simulator uses it (optionally with a
//! non-standard day) as the truth, and the autopilot uses the standard day as its model.
//!
//! The standard is defined on *geopotential* altitude; callers give *geometric* altitude
//! and it is converted here (errata: mixing the two moves the 20 km pressure by ~1 %).
//! Layers are the seven of the 1976 standard below 86 km geopotential (84.85 km);
//! above that the last layer is extrapolated (the vehicle never goes there).

use serde::{Deserialize, Serialize};

/// Gas constant of air, J/(kg K): R* / M0 of the 1976 standard (8.31432 / 0.0289644 =
/// 287.05307). One value for air everywhere, ambient and ballonet (errata). Written as the
/// quotient: the literal that stood here (287.05287) was 7e-7 off its own definition.
pub const R_AIR_JKGK: f64 = 8.314_32 / 0.028_964_4;
/// Standard gravity, m/s^2.
pub const G0_MPS2: f64 = 9.806_65;
/// Effective Earth radius of the 1976 standard for the geopotential conversion, m.
pub const EARTH_RADIUS_M: f64 = 6_356_766.0;

/// Layer bases: geopotential altitude (m), base temperature (K), lapse rate (K/m).
const LAYERS: [(f64, f64, f64); 7] = [
    (0.0, 288.15, -0.0065),
    (11_000.0, 216.65, 0.0),
    (20_000.0, 216.65, 0.001),
    (32_000.0, 228.65, 0.0028),
    (47_000.0, 270.65, 0.0),
    (51_000.0, 270.65, -0.0028),
    (71_000.0, 214.65, -0.002),
];
/// Sea-level standard pressure, Pa.
pub const P0_PA: f64 = 101_325.0;

/// Base pressures of the layers, Pa, computed once per process from the hydrostatic
/// equation so that the profile is continuous to machine precision. They depend on no
/// parameter of the day, and [`Atmosphere::standard`] is built at every barometer sample
/// (the estimator's), so the table is kept rather than recomputed (six `powf`/`exp`).
fn layer_base_pressures() -> [f64; 7] {
    static TABLE: std::sync::OnceLock<[f64; 7]> = std::sync::OnceLock::new();
    *TABLE.get_or_init(compute_layer_base_pressures)
}

fn compute_layer_base_pressures() -> [f64; 7] {
    let mut p = [0.0; 7];
    p[0] = P0_PA;
    for i in 1..7 {
        let (h0, t0, lapse) = LAYERS[i - 1];
        p[i] = layer_pressure(p[i - 1], t0, lapse, LAYERS[i].0 - h0);
    }
    p
}

fn layer_pressure(p_base: f64, t_base: f64, lapse: f64, dh: f64) -> f64 {
    let k = G0_MPS2 / R_AIR_JKGK;
    if lapse == 0.0 {
        p_base * (-k * dh / t_base).exp()
    } else {
        p_base * (t_base / (t_base + lapse * dh)).powf(k / lapse)
    }
}

/// Ambient state at one altitude.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AmbientState {
    pub temperature_k: f64,
    pub pressure_pa: f64,
    pub density_kgm3: f64,
    pub gravity_mps2: f64,
}

/// Deviation of the day from the standard: temperature offset and pressure scale.
/// The truth atmosphere of the simulator can be non-standard while the autopilot assumes
/// the standard day; the difference is what its altitude estimate must cope with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Atmosphere {
    /// Added to the standard temperature at every altitude, K.
    pub temperature_offset_k: f64,
    /// Multiplies the standard pressure at every altitude (1 = standard).
    pub pressure_scale: f64,
    #[serde(skip)]
    base_pressures_pa: [f64; 7],
}

impl Default for Atmosphere {
    fn default() -> Self {
        Self::standard()
    }
}

impl Atmosphere {
    /// The standard day.
    pub fn standard() -> Self {
        Self::non_standard(0.0, 1.0)
    }

    /// A day with a temperature offset and a pressure scale.
    pub fn non_standard(temperature_offset_k: f64, pressure_scale: f64) -> Self {
        Self {
            temperature_offset_k,
            pressure_scale,
            base_pressures_pa: layer_base_pressures(),
        }
    }

    /// Rebuilds the cached table after deserialisation (serde skips it).
    pub fn rebuilt(self) -> Self {
        Self::non_standard(self.temperature_offset_k, self.pressure_scale)
    }

    /// Geopotential altitude (m) of a geometric altitude (m).
    pub fn geopotential_m(geometric_altitude_m: f64) -> f64 {
        EARTH_RADIUS_M * geometric_altitude_m / (EARTH_RADIUS_M + geometric_altitude_m)
    }

    /// Gravity at a geometric altitude, m/s^2 (inverse square law).
    pub fn gravity_mps2(geometric_altitude_m: f64) -> f64 {
        let r = EARTH_RADIUS_M / (EARTH_RADIUS_M + geometric_altitude_m);
        G0_MPS2 * r * r
    }

    /// Standard temperature (K) and pressure (Pa) at a geopotential altitude.
    fn standard_tp(&self, h_geopotential_m: f64) -> (f64, f64) {
        let i = LAYERS
            .iter()
            .rposition(|l| h_geopotential_m >= l.0)
            .unwrap_or(0);
        let (h0, t0, lapse) = LAYERS[i];
        let dh = h_geopotential_m - h0;
        (
            t0 + lapse * dh,
            layer_pressure(self.base_pressures_pa[i], t0, lapse, dh),
        )
    }

    /// Ambient state at a geometric altitude (m).
    pub fn at(&self, geometric_altitude_m: f64) -> AmbientState {
        let h = Self::geopotential_m(geometric_altitude_m);
        let (t_std, p_std) = self.standard_tp(h);
        let temperature_k = t_std + self.temperature_offset_k;
        let pressure_pa = p_std * self.pressure_scale;
        AmbientState {
            temperature_k,
            pressure_pa,
            density_kgm3: pressure_pa / (R_AIR_JKGK * temperature_k),
            gravity_mps2: Self::gravity_mps2(geometric_altitude_m),
        }
    }

    /// Vertical gradient of ambient pressure, Pa/m (hydrostatic: dP/dz = -rho g).
    pub fn pressure_gradient_pa_per_m(&self, geometric_altitude_m: f64) -> f64 {
        let a = self.at(geometric_altitude_m);
        -a.density_kgm3 * a.gravity_mps2
    }

    /// Geometric altitude (m) at which the ambient pressure equals `pressure_pa`, within
    /// -500 m to 80 km (clamped there; NaN for NaN). Used by the autopilot's barometric
    /// altitude. The closed-form inverse of the layer equations
    /// ([`Self::closed_form_altitude_m`]); until issue 15 this was a 60-halving bisection
    /// on [`Self::at`], which it matches to 6e-11 m (test `closed_form_agrees_with_bisection`;
    /// docs/performance.md says what that changed: nothing in a flight with GNSS).
    pub fn altitude_for_pressure_m(&self, pressure_pa: f64) -> f64 {
        let (lowest_m, highest_m) = BAROMETRIC_RANGE_M;
        if pressure_pa.is_nan() {
            return f64::NAN;
        }
        let z = self.closed_form_altitude_m(pressure_pa);
        if z.is_nan() {
            // An infinite pressure (below everything) or a negative one (above).
            return if pressure_pa > 0.0 {
                lowest_m
            } else {
                highest_m
            };
        }
        z.clamp(lowest_m, highest_m)
    }

    /// Geometric altitude (m) of `pressure_pa` from the layer equations solved for the
    /// altitude (`dh = -(R T0 / g0) ln(p / p_b)` in an isothermal layer,
    /// `dh = (T0 / L) ((p / p_b)^(-L R / g0) - 1)` in the others), extended past the
    /// first and last layers like [`Self::at`]. Agrees with the bisection to ~6e-11 m
    /// (rounding only); NaN for NaN input, +-inf or NaN for non-positive pressures.
    pub fn closed_form_altitude_m(&self, pressure_pa: f64) -> f64 {
        let p_std = pressure_pa / self.pressure_scale;
        let i = self
            .base_pressures_pa
            .iter()
            .rposition(|&p_base| p_std <= p_base)
            .unwrap_or(0);
        let (h0, t0, lapse) = LAYERS[i];
        let k = G0_MPS2 / R_AIR_JKGK;
        let ratio = p_std / self.base_pressures_pa[i];
        let dh = if lapse == 0.0 {
            -(t0 / k) * ratio.ln()
        } else {
            (t0 / lapse) * (ratio.powf(-lapse / k) - 1.0)
        };
        let h = h0 + dh;
        EARTH_RADIUS_M * h / (EARTH_RADIUS_M - h)
    }
}

/// The altitudes that [`Atmosphere::altitude_for_pressure_m`] answers in, m: from below
/// any launch site to above any balloon (the bracket of the bisection it replaced).
pub const BAROMETRIC_RANGE_M: (f64, f64) = (-500.0, 80_000.0);

#[cfg(test)]
mod tests {
    use super::*;

    /// Published US Standard Atmosphere 1976 values at geometric altitudes
    /// (NOAA-S/T 76-1562, Table I): altitude m, T K, P Pa, rho kg/m^3.
    const TABLE: [(f64, f64, f64, f64); 7] = [
        (0.0, 288.150, 101_325.0, 1.2250),
        (5_000.0, 255.676, 54_048.0, 0.736_43),
        (10_000.0, 223.252, 26_500.0, 0.413_51),
        (15_000.0, 216.650, 12_111.0, 0.194_76),
        (20_000.0, 216.650, 5_529.3, 0.088_910),
        (25_000.0, 221.552, 2_549.2, 0.040_084),
        (32_000.0, 228.490, 889.06, 0.013_555),
    ];

    #[test]
    fn matches_published_table() {
        let atm = Atmosphere::standard();
        for (h, t, p, rho) in TABLE {
            let a = atm.at(h);
            assert!(
                (a.temperature_k - t).abs() < 0.01,
                "T at {h}: {}",
                a.temperature_k
            );
            assert!(
                ((a.pressure_pa - p) / p).abs() < 2e-4,
                "P at {h}: {}",
                a.pressure_pa
            );
            assert!(
                ((a.density_kgm3 - rho) / rho).abs() < 3e-4,
                "rho at {h}: {}",
                a.density_kgm3
            );
        }
    }

    #[test]
    fn gravity_falls_with_altitude() {
        assert!((Atmosphere::gravity_mps2(0.0) - G0_MPS2).abs() < 1e-12);
        let g20 = Atmosphere::gravity_mps2(20_000.0);
        assert!((g20 - 9.7452).abs() < 1e-3, "{g20}");
    }

    #[test]
    fn geometric_differs_from_geopotential_at_20km() {
        // The errata's warning: 20 km geometric is ~63 m of geopotential below 20 km.
        let h = Atmosphere::geopotential_m(20_000.0);
        assert!((h - 19_937.3).abs() < 0.5, "{h}");
    }

    #[test]
    fn non_standard_day_shifts_temperature_and_pressure() {
        let atm = Atmosphere::non_standard(5.0, 1.01);
        let std = Atmosphere::standard().at(15_000.0);
        let a = atm.at(15_000.0);
        assert!((a.temperature_k - std.temperature_k - 5.0).abs() < 1e-9);
        assert!((a.pressure_pa / std.pressure_pa - 1.01).abs() < 1e-12);
    }

    #[test]
    fn altitude_for_pressure_inverts() {
        let atm = Atmosphere::standard();
        for h in [10.0, 9_000.0, 15_000.0, 20_000.0, 31_000.0] {
            let p = atm.at(h).pressure_pa;
            assert!((atm.altitude_for_pressure_m(p) - h).abs() < 1e-3);
        }
    }

    /// The bisection that `altitude_for_pressure_m` was until issue 15 (60 halvings).
    fn reference_bisection_m(atm: &Atmosphere, pressure_pa: f64) -> f64 {
        let (mut lo, mut hi) = (-500.0, 80_000.0);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if atm.at(mid).pressure_pa > pressure_pa {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }

    /// Pressures spread log-uniformly from 0.5 Pa (above 80 km) to 120 kPa (below
    /// -500 m), from a fixed xorshift sequence.
    fn sample_pressures_pa(n: usize) -> Vec<f64> {
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        (0..n)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                let u = (x >> 11) as f64 / (1u64 << 53) as f64;
                0.5 * (240_000.0f64).powf(u)
            })
            .collect()
    }

    #[test]
    fn altitude_for_pressure_is_clamped_to_its_range() {
        let atm = Atmosphere::standard();
        for (p, z) in [
            (1e9, -500.0),
            (f64::INFINITY, -500.0),
            (0.0, 80_000.0),
            (1e-3, 80_000.0),
        ] {
            assert_eq!(atm.altitude_for_pressure_m(p), z, "p = {p}");
        }
        assert!(atm.altitude_for_pressure_m(f64::NAN).is_nan());
        // Negative pressures are not in the profile: the top of the range.
        assert_eq!(atm.altitude_for_pressure_m(-1.0), 80_000.0);
    }

    #[test]
    fn closed_form_agrees_with_bisection() {
        let atm = Atmosphere::non_standard(3.0, 1.01);
        let mut worst_m: f64 = 0.0;
        for p in sample_pressures_pa(100_000) {
            let z = reference_bisection_m(&atm, p);
            if z > -499.0 && z < 79_999.0 {
                worst_m = worst_m.max((atm.closed_form_altitude_m(p) - z).abs());
            }
        }
        // Rounding only (~4 ulp at 80 km).
        assert!(worst_m < 1e-10, "worst {worst_m:e} m");
        for p in sample_pressures_pa(100_000) {
            let fast = Atmosphere::standard().altitude_for_pressure_m(p);
            let plain = reference_bisection_m(&Atmosphere::standard(), p);
            assert!(
                (fast - plain).abs() < 1e-10,
                "p = {p:e} Pa: {fast} vs {plain}"
            );
        }
    }

    #[test]
    fn profile_is_continuous_at_layer_bases() {
        let atm = Atmosphere::standard();
        for (hg, _, _) in LAYERS.iter().skip(1).take(3) {
            let z = EARTH_RADIUS_M * hg / (EARTH_RADIUS_M - hg);
            let below = atm.at(z - 1e-6).pressure_pa;
            let above = atm.at(z + 1e-6).pressure_pa;
            assert!(((below - above) / below).abs() < 1e-9);
        }
    }
}
