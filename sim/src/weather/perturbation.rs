//! A seeded, correlated perturbation of a weather file's winds: the forecast error of a
//! Monte Carlo batch (`balloon-sitl --batch` with `--weather`), as ASTRA and BLE perturb
//! their forecasts.
//!
//! ## The field
//! Each wind component gets `d(x) = sigma sqrt(2 / K) sum_k cos(k_k . x + phi_k)` over
//! K = [`MODES`] random Fourier modes, with `x = (north / L_h, east / L_h, altitude / L_v,
//! t / T)` (m, m, m, s: the world frame about the launch point and the sim time) and each
//! mode's wavevector drawn from the standard normal in those four scaled coordinates, its
//! phase uniform in [0, 2 pi). This is the random-feature form of a stationary Gaussian
//! field: mean 0, standard deviation `sigma`, correlation
//! `exp(-(dn^2 + de^2) / (2 L_h^2) - dz^2 / (2 L_v^2) - dt^2 / (2 T^2))` (exactly so as
//! K grows; within a few per cent at K = 64). The two components are independent. Drawn
//! once per seed (ChaCha8): one run, one forecast error, smooth in space and time, the same
//! for every evaluation of the model at a point.
//!
//! Defaults (what the batch uses): sigma 2 m/s (the order of a one-day GFS forecast's
//! vector wind error in the lower stratosphere), L_h 300 km, L_v 2 km, T 12 h.
//!
//! Pure: no I/O, no clock; randomness only from the seed.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Fourier modes per component.
pub const MODES: usize = 64;

/// `[weather.perturbation]`: off unless `sigma_mps > 0`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerturbationConfig {
    /// Standard deviation of each horizontal wind component's perturbation, m/s (0: off).
    pub sigma_mps: f64,
    /// Horizontal correlation length, m.
    pub horizontal_length_m: f64,
    /// Vertical correlation length, m.
    pub vertical_length_m: f64,
    /// Correlation time, s.
    pub time_scale_s: f64,
    pub seed: u64,
}

impl Default for PerturbationConfig {
    fn default() -> Self {
        Self {
            sigma_mps: 0.0,
            horizontal_length_m: 300_000.0,
            vertical_length_m: 2_000.0,
            time_scale_s: 12.0 * 3600.0,
            seed: 1,
        }
    }
}

/// The batch's forecast error: [`PerturbationConfig::default`] with 2 m/s.
pub const BATCH_SIGMA_MPS: f64 = 2.0;

/// The drawn field.
#[derive(Debug, Clone, PartialEq)]
pub struct WindPerturbation {
    sigma_mps: f64,
    scale: [f64; 4],
    /// Per component (north, east): MODES of (wavevector in scaled coordinates, phase).
    modes: [Vec<([f64; 4], f64)>; 2],
}

impl WindPerturbation {
    /// Draws the field; `None` if the perturbation is off.
    pub fn new(cfg: &PerturbationConfig) -> Option<Self> {
        if cfg.sigma_mps <= 0.0 {
            return None;
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed);
        let mut draw = || -> Vec<([f64; 4], f64)> {
            (0..MODES)
                .map(|_| {
                    let mut k = [0.0; 4];
                    for x in &mut k {
                        *x = StandardNormal.sample(&mut rng);
                    }
                    (k, rng.random_range(0.0..std::f64::consts::TAU))
                })
                .collect()
        };
        let north = draw();
        let east = draw();
        Some(Self {
            sigma_mps: cfg.sigma_mps,
            scale: [
                1.0 / cfg.horizontal_length_m,
                1.0 / cfg.horizontal_length_m,
                1.0 / cfg.vertical_length_m,
                1.0 / cfg.time_scale_s,
            ],
            modes: [north, east],
        })
    }

    /// The perturbation (NED m/s, z = 0) at a world-frame position (m) and sim time (s).
    pub fn at(&self, position_ned_m: &Vector3<f64>, time_s: f64) -> Vector3<f64> {
        let x = [
            position_ned_m.x * self.scale[0],
            position_ned_m.y * self.scale[1],
            -position_ned_m.z * self.scale[2],
            time_s * self.scale[3],
        ];
        let amp = self.sigma_mps * (2.0 / MODES as f64).sqrt();
        let component = |modes: &[([f64; 4], f64)]| {
            modes
                .iter()
                .map(|(k, phi)| (k[0] * x[0] + k[1] * x[1] + k[2] * x[2] + k[3] * x[3] + phi).cos())
                .sum::<f64>()
                * amp
        };
        Vector3::new(component(&self.modes[0]), component(&self.modes[1]), 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(seed: u64) -> WindPerturbation {
        WindPerturbation::new(&PerturbationConfig {
            sigma_mps: 2.0,
            seed,
            ..PerturbationConfig::default()
        })
        .unwrap()
    }

    #[test]
    fn off_by_default() {
        assert!(WindPerturbation::new(&PerturbationConfig::default()).is_none());
    }

    #[test]
    fn seeded_and_different_between_seeds() {
        let p = Vector3::new(1000.0, -5000.0, -20_000.0);
        assert_eq!(field(3).at(&p, 100.0), field(3).at(&p, 100.0));
        assert_ne!(field(3).at(&p, 100.0), field(4).at(&p, 100.0));
    }

    /// Over many seeds (the ensemble a batch draws): mean 0, the configured sigma, and the
    /// Gaussian correlation at one horizontal length, one vertical length and one time scale.
    #[test]
    fn ensemble_has_the_configured_spread_and_correlation() {
        let n = 4000;
        let o = Vector3::new(0.0, 0.0, -20_000.0);
        let lags = [
            (Vector3::new(300_000.0, 0.0, -20_000.0), 0.0),
            (Vector3::new(0.0, 0.0, -22_000.0), 0.0),
            (o, 12.0 * 3600.0),
        ];
        let (mut sum, mut sum2) = (0.0, 0.0);
        let mut cross = [0.0; 3];
        for seed in 0..n {
            let f = field(seed);
            let a = f.at(&o, 0.0).y;
            sum += a;
            sum2 += a * a;
            for (c, (p, t)) in cross.iter_mut().zip(&lags) {
                *c += a * f.at(p, *t).y;
            }
        }
        let mean = sum / n as f64;
        let var = sum2 / n as f64;
        assert!(mean.abs() < 0.1, "{mean}");
        assert!((var.sqrt() - 2.0).abs() < 0.1, "{}", var.sqrt());
        for c in cross {
            let rho = c / n as f64 / var;
            // exp(-1/2) = 0.607
            assert!((rho - 0.607).abs() < 0.06, "{rho}");
        }
    }
}
