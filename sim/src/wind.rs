//! Horizontal wind: an altitude table (linear interpolation, constant beyond the ends) and
//! optional seeded first-order Gauss-Markov turbulence.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::config::TurbulenceConfig;

/// Wind profile: rows of (altitude m, north m/s, east m/s), strictly increasing altitude.
#[derive(Debug, Clone, PartialEq)]
pub struct WindProfile {
    rows: Vec<[f64; 3]>,
}

impl WindProfile {
    pub fn new(rows: &[[f64; 3]]) -> Self {
        Self {
            rows: rows.to_vec(),
        }
    }

    /// No wind at any altitude.
    pub fn calm() -> Self {
        Self::new(&[[0.0, 0.0, 0.0]])
    }

    /// Wind velocity (NED, m/s; the air moves this way) at a geometric altitude.
    pub fn at(&self, altitude_m: f64) -> Vector3<f64> {
        let r = &self.rows;
        let first = r[0];
        let last = r[r.len() - 1];
        let (n, e) = if altitude_m <= first[0] {
            (first[1], first[2])
        } else if altitude_m >= last[0] {
            (last[1], last[2])
        } else {
            let i = r.partition_point(|row| row[0] <= altitude_m);
            let (a, b) = (r[i - 1], r[i]);
            let f = (altitude_m - a[0]) / (b[0] - a[0]);
            (a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2]))
        };
        Vector3::new(n, e, 0.0)
    }
}

/// Seeded gusts: each component is an Ornstein-Uhlenbeck process with the configured
/// standard deviation and correlation time, sampled exactly at the step interval.
#[derive(Debug, Clone)]
pub struct Turbulence {
    cfg: TurbulenceConfig,
    rng: ChaCha8Rng,
    gust_ned_mps: Vector3<f64>,
}

impl Turbulence {
    pub fn new(cfg: &TurbulenceConfig) -> Self {
        Self {
            cfg: cfg.clone(),
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            gust_ned_mps: Vector3::zeros(),
        }
    }

    /// Advances the gusts by `dt_s` and returns them (zero when disabled).
    pub fn advance(&mut self, dt_s: f64) -> Vector3<f64> {
        if !self.cfg.enabled {
            return Vector3::zeros();
        }
        let phi = (-dt_s / self.cfg.time_constant_s).exp();
        let k = (1.0 - phi * phi).sqrt();
        let sig = [
            self.cfg.horizontal_sigma_mps,
            self.cfg.horizontal_sigma_mps,
            self.cfg.vertical_sigma_mps,
        ];
        for (i, s) in sig.iter().enumerate() {
            let n: f64 = StandardNormal.sample(&mut self.rng);
            self.gust_ned_mps[i] = phi * self.gust_ned_mps[i] + k * s * n;
        }
        self.gust_ned_mps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_and_clamps() {
        let w = WindProfile::new(&[[0.0, 0.0, 0.0], [1000.0, 10.0, -10.0]]);
        assert_eq!(w.at(500.0), Vector3::new(5.0, -5.0, 0.0));
        assert_eq!(w.at(-10.0), Vector3::zeros());
        assert_eq!(w.at(5000.0), Vector3::new(10.0, -10.0, 0.0));
    }

    #[test]
    fn turbulence_is_seeded_and_has_the_configured_spread() {
        let cfg = TurbulenceConfig {
            enabled: true,
            horizontal_sigma_mps: 2.0,
            vertical_sigma_mps: 0.5,
            time_constant_s: 5.0,
            seed: 42,
        };
        let mut a = Turbulence::new(&cfg);
        let mut b = Turbulence::new(&cfg);
        let mut sum2 = 0.0;
        let n = 200_000;
        for _ in 0..n {
            let ga = a.advance(0.1);
            assert_eq!(ga, b.advance(0.1));
            sum2 += ga.x * ga.x;
        }
        let sigma = (sum2 / n as f64).sqrt();
        assert!((sigma - 2.0).abs() < 0.15, "{sigma}");
    }
}
