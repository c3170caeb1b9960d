//! [`ReachMonitor`]: tells the operator, once per target, that the vehicle has stopped short
//! of its target because the envelope has nothing left to give.
//!
//! A superpressure balloon holds only a band of altitudes, and the band moves with the sun:
//! below some altitude the heaviness it needs would take a pressure difference above the
//! ceiling (the limit minus the controller's margin; sun-warmed ballonet air raises the
//! pressure without adding weight), and above the float of its helium with an empty
//! ballonet there is no air left to vent. Targets are range-checked against the ground and
//! the ceiling altitude only, because the lower edge of the band depends on the gas
//! temperatures of the moment; so the vehicle flies as far as it can and this monitor says
//! so when it has stalled there. Pure: time comes in with the estimate.
//!
//! Stalled means: at the end of its authority (full and within [`CEILING_BAND_PA`] of the
//! working ceiling on the way down, an empty ballonet on the way up), outside the
//! acceptance band, and no closer to the target by more than [`STALL_PROGRESS_M`] for
//! [`STALL_S`]. Progress, not speed: in turbulence the vertical speed of a stalled
//! vehicle swings by tenths of a m/s around zero.

use crate::estimator::Estimate;

/// Flight time a stall must last before it is reported, s.
pub const STALL_S: f64 = 1200.0;
/// Less progress than this towards the target over [`STALL_S`] counts as stalled, m
/// (an average below 0.025 m/s).
pub const STALL_PROGRESS_M: f64 = 30.0;
/// Within this of the pressure ceiling counts as "at the ceiling", Pa.
pub const CEILING_BAND_PA: f64 = 10.0;
/// Less ballonet air than this counts as empty, kg.
pub const EMPTY_AIR_KG: f64 = 1.0;

/// Watches one target at a time (see the module doc).
#[derive(Debug, Clone, Default)]
pub struct ReachMonitor {
    target_m: Option<f64>,
    /// Start of the present stall and the distance to the target then, m.
    stalled_since_s: Option<f64>,
    best_error_m: f64,
    reported: bool,
}

impl ReachMonitor {
    /// Moves the monitor's times by `offset_s` (a new sensor session rebased the clock).
    pub fn shift_time(&mut self, offset_s: f64) {
        if let Some(t) = &mut self.stalled_since_s {
            *t += offset_s;
        }
    }

    /// Feeds one control period. `dp_ceiling_pa` is the highest pressure difference the
    /// controller will command; `acceptance_m` how close counts as reached. Returns the
    /// message to report, at most once per target.
    pub fn update(
        &mut self,
        est: &Estimate,
        target_m: f64,
        dp_ceiling_pa: f64,
        acceptance_m: f64,
    ) -> Option<String> {
        if self.target_m != Some(target_m) {
            *self = Self {
                target_m: Some(target_m),
                ..Self::default()
            };
        }
        let error_m = target_m - est.altitude_m;
        let at_authority_end = error_m.abs() > acceptance_m
            && if error_m < 0.0 {
                est.full && est.dp_pa >= dp_ceiling_pa - CEILING_BAND_PA
            } else {
                est.ballonet_air_kg < EMPTY_AIR_KG
            };
        if !at_authority_end {
            self.stalled_since_s = None;
            return None;
        }
        // A stall restarts whenever the vehicle has come closer by the progress step.
        if self.stalled_since_s.is_none() || error_m.abs() < self.best_error_m - STALL_PROGRESS_M {
            self.stalled_since_s = Some(est.time_s);
            self.best_error_m = error_m.abs();
        }
        let since = self.stalled_since_s.unwrap_or(est.time_s);
        if self.reported || est.time_s - since < STALL_S {
            return None;
        }
        self.reported = true;
        Some(if error_m < 0.0 {
            format!(
                "Target {target_m:.0} m out of reach now: holding {:.0} m, envelope at its \
                 {dp_ceiling_pa:.0} Pa ceiling (no heaviness left)",
                est.altitude_m
            )
        } else {
            format!(
                "Target {target_m:.0} m out of reach: holding {:.0} m with an empty ballonet",
                est.altitude_m
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn est(t: f64, alt: f64, vs: f64, dp: f64, air: f64) -> Estimate {
        Estimate {
            time_s: t,
            altitude_m: alt,
            vertical_speed_mps: vs,
            full: true,
            dp_pa: dp,
            ambient_pressure_pa: 27_000.0,
            ambient_temperature_k: 224.0,
            ambient_density_kgm3: 0.42,
            helium_temperature_k: 226.0,
            air_temperature_k: 227.0,
            helium_volume_m3: 265.0,
            ballonet_volume_m3: 1015.0,
            ballonet_air_kg: air,
            heaviness_kg: 0.0,
            baro_altitude_m: alt,
            gnss_used: true,
            altitude_sigma_m: 1.0,
            horizontal: None,
        }
    }

    #[test]
    fn a_descent_stalled_at_the_ceiling_is_reported_once_after_the_stall_time() {
        let mut m = ReachMonitor::default();
        let mut said = Vec::new();
        for t in 0..4000 {
            // Turbulence: the speed swings by +-0.3 m/s and the altitude by +-10 m.
            let wobble = (f64::from(t) * 0.05).sin();
            let e = est(
                f64::from(t),
                9825.0 + 10.0 * wobble,
                0.3 * wobble,
                447.0,
                430.0,
            );
            if let Some(s) = m.update(&e, 3000.0, 450.0, 50.0) {
                said.push((t, s));
            }
        }
        assert_eq!(said.len(), 1, "{said:?}");
        assert_eq!(f64::from(said[0].0), STALL_S);
        assert!(said[0].1.contains("3000 m out of reach"), "{}", said[0].1);
        // A new target is watched afresh.
        let e = est(5000.0, 9825.0, 0.01, 447.0, 430.0);
        assert!(m.update(&e, 2000.0, 450.0, 50.0).is_none());
        let e = est(5000.0 + STALL_S, 9825.0, 0.01, 447.0, 430.0);
        assert!(m.update(&e, 2000.0, 450.0, 50.0).is_some());
    }

    #[test]
    fn progress_reached_or_below_the_ceiling_is_not_a_stall() {
        let mut m = ReachMonitor::default();
        for t in 0..4000 {
            let t = f64::from(t);
            // Creeping down at 0.05 m/s at the ceiling: still progressing.
            assert!(
                m.update(
                    &est(t, 12_000.0 - 0.05 * t, -0.05, 449.0, 400.0),
                    10_000.0,
                    450.0,
                    50.0
                )
                .is_none()
            );
        }
        let mut m = ReachMonitor::default();
        for t in 0..4000 {
            let t = f64::from(t);
            // Holding short of the target with pressure to spare: the controller is not out
            // of authority (it may be settling), so nothing is said.
            assert!(
                m.update(&est(t, 10_200.0, 0.0, 300.0, 400.0), 10_000.0, 450.0, 50.0)
                    .is_none()
            );
            // Reached.
            assert!(
                m.update(&est(t, 10_020.0, 0.0, 449.0, 400.0), 10_000.0, 450.0, 50.0)
                    .is_none()
            );
        }
        // A stall that makes progress before the stall time restarts the clock.
        let mut m = ReachMonitor::default();
        let mut at =
            |t: f64, alt: f64| m.update(&est(t, alt, 0.0, 447.0, 430.0), 3000.0, 450.0, 50.0);
        assert!((0..1000).all(|t| at(f64::from(t), 9825.0).is_none()));
        assert!((1000..2100).all(|t| at(f64::from(t), 9790.0).is_none()));
        assert!(at(2200.0, 9790.0).is_some());
    }

    #[test]
    fn a_climb_stalled_with_an_empty_ballonet_is_reported() {
        let mut m = ReachMonitor::default();
        let said: Vec<String> = (0..1300)
            .filter_map(|t| {
                m.update(
                    &est(f64::from(t), 20_003.0, 0.0, 240.0, 0.2),
                    20_400.0,
                    450.0,
                    50.0,
                )
            })
            .collect();
        assert_eq!(said.len(), 1);
        assert!(said[0].contains("empty ballonet"), "{}", said[0]);
    }
}
