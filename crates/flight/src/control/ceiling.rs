//! The working ceiling: the highest pressure difference the cascade commands, set by what
//! the autopilot knows about its own uncertainty instead of a constant margin. The rule
//! and its figures are in `docs/control.md` (section 3).
//!
//! Two requirements stack up under the envelope limit `L` (500 Pa by default):
//!
//! - **Protection must not trip while the law rides the ceiling.** Protection
//!   ([`super::protection`]) deflates when its filtered dp reaches `L - deflate_margin`
//!   (the dp sensor's bias bound plus a reserve for what its prediction misses) and holds
//!   inflation when its prediction reaches `L - hold_margin` (the deflate margin plus the
//!   noise of the filtered dp, times the coverage `z`). The law keeps `z` times the
//!   noise of the prediction below that: `clearance = z sigma g_pred`, where `g_pred` is
//!   the prediction filter's noise gain (computed from its impulse response).
//! - **The truth must stay under the limit.** The law steers the *measured* dp: the truth
//!   is lower or higher by the sensor's bias (at most `dp_bias_bound_pa`) and by the
//!   measurement noise that the air loop passes on: with a loop time constant `T` sampled
//!   every control period `dt`, a first-order loop turns white noise of `sigma` into
//!   `sigma sqrt(dt / 2T)`.
//!
//! The static margin is the larger of the two stacks. On top of it comes the **tracking
//! term**, which depends on the state: the air loop follows a rising dp with a lag of
//! `T` times the rise rate. The gases warm when the vehicle descends into warmer air
//! (below the tropopause, `dT/dh w > 0`) and at sunrise; a full envelope's inner pressure
//! rises with them at `P_in / T` per kelvin, so the law lowers its command by
//! `T (P_in / T_gas) (max(0, dT/dh w) + sun_heating_rate)`. (The ambient pressure change
//! itself is fed forward by the law and is not a tracking error.)
//!
//! Known limitations: the noise and bias figures are the sensor's specification, not
//! estimated in flight; the sun-heating rate is an input (0 while the simulator's sun does
//! not rise or set); the compression heating of a descent shows as a near-constant extra
//! superheat once the speed is steady, which the measured dp already contains.

use balloon_physics::atmosphere::Atmosphere;
use serde::{Deserialize, Serialize};

use super::protection::EnvelopeProtection;
use crate::estimator::Estimate;
use crate::vehicle::VehicleParams;

/// Altitude step of the ambient lapse rate's finite difference, m.
const LAPSE_STEP_M: f64 = 50.0;

/// What the autopilot knows about the uncertainty of the pressure difference it steers.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CeilingBudget {
    /// Standard deviation of the dp transducer's noise per sample, Pa (its specification).
    pub dp_noise_sigma_pa: f64,
    /// Largest offset of the dp transducer, Pa (its specification).
    pub dp_bias_bound_pa: f64,
    /// Sensor sample period seen by protection, s.
    pub sample_period_s: f64,
    /// Control period of the law, s.
    pub control_period_s: f64,
    /// Coverage factor on every noise term (one-sided; 5 sigma: 2.9e-7 per look).
    pub coverage_sigmas: f64,
    /// What protection's prediction may miss after it acts (flow meter noise over the
    /// blower's lag, the filter's own lag on a fast rise), Pa.
    pub prediction_reserve_pa: f64,
    /// Heating rate of the gases the law must expect from the sun (sunrise), K/s.
    pub sun_heating_rate_kps: f64,
}

impl Default for CeilingBudget {
    fn default() -> Self {
        Self {
            dp_noise_sigma_pa: 1.0,
            dp_bias_bound_pa: 2.0,
            sample_period_s: 0.1,
            control_period_s: 1.0,
            coverage_sigmas: 5.0,
            prediction_reserve_pa: 1.0,
            sun_heating_rate_kps: 0.0,
        }
    }
}

impl CeilingBudget {
    /// Protection deflates at `limit - this` (filtered dp), Pa.
    pub fn deflate_margin_pa(&self) -> f64 {
        self.dp_bias_bound_pa + self.prediction_reserve_pa
    }

    /// Protection refuses inflation at `limit - this` (predicted dp), Pa: the deflate
    /// margin plus the covered noise of the filtered dp, so that a ride just under the
    /// hold threshold does not reach the deflate one on noise alone.
    pub fn hold_margin_pa(&self) -> f64 {
        self.deflate_margin_pa()
            + self.coverage_sigmas
                * self.dp_noise_sigma_pa
                * EnvelopeProtection::level_noise_gain(self.sample_period_s)
    }

    /// Room between the working ceiling and protection's hold threshold, Pa.
    pub fn clearance_pa(&self) -> f64 {
        self.coverage_sigmas
            * self.dp_noise_sigma_pa
            * EnvelopeProtection::prediction_noise_gain(self.sample_period_s)
    }

    /// Margin that keeps the truth under the limit while the law steers the measured dp
    /// with an air loop of time constant `air_time_constant_s`, Pa.
    pub fn truth_margin_pa(&self, air_time_constant_s: f64) -> f64 {
        let loop_gain = (self.control_period_s / (2.0 * air_time_constant_s.max(1e-3)))
            .sqrt()
            .min(1.0);
        self.dp_bias_bound_pa + self.coverage_sigmas * self.dp_noise_sigma_pa * loop_gain
    }

    /// The state-independent margin below the limit, Pa: the larger of the two stacks.
    pub fn static_margin_pa(&self, air_time_constant_s: f64) -> f64 {
        (self.hold_margin_pa() + self.clearance_pa()).max(self.truth_margin_pa(air_time_constant_s))
    }

    /// Rate (Pa/s) at which warming gases raise a full envelope's pressure now.
    pub fn thermal_rate_pa_s(&self, est: &Estimate) -> f64 {
        let atm = Atmosphere::standard();
        let h = est.altitude_m;
        let lapse_k_per_m = (atm.at(h + LAPSE_STEP_M).temperature_k
            - atm.at(h - LAPSE_STEP_M).temperature_k)
            / (2.0 * LAPSE_STEP_M);
        let warming_kps =
            (lapse_k_per_m * est.vertical_speed_mps).max(0.0) + self.sun_heating_rate_kps.max(0.0);
        let p_in = est.ambient_pressure_pa + est.dp_pa.max(0.0);
        let t_gas = 0.5 * (est.helium_temperature_k + est.air_temperature_k);
        let rate = p_in / t_gas.max(1.0) * warming_kps;
        if rate.is_finite() { rate } else { 0.0 }
    }

    /// The tracking term: the lag of the air loop behind the thermal rise, Pa.
    pub fn tracking_pa(&self, est: &Estimate, air_time_constant_s: f64) -> f64 {
        air_time_constant_s.max(0.0) * self.thermal_rate_pa_s(est)
    }

    /// The working ceiling now, Pa.
    pub fn working_ceiling_pa(
        &self,
        params: &VehicleParams,
        est: &Estimate,
        air_time_constant_s: f64,
    ) -> f64 {
        params.dp_limit_pa
            - self.static_margin_pa(air_time_constant_s)
            - self.tracking_pa(est, air_time_constant_s)
    }

    /// The working ceiling of a vehicle at rest (no tracking term), Pa.
    pub fn static_ceiling_pa(&self, params: &VehicleParams, air_time_constant_s: f64) -> f64 {
        params.dp_limit_pa - self.static_margin_pa(air_time_constant_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn est(altitude_m: f64, w_mps: f64) -> Estimate {
        let a = Atmosphere::standard().at(altitude_m);
        Estimate {
            time_s: 0.0,
            altitude_m,
            vertical_speed_mps: w_mps,
            full: true,
            dp_pa: 480.0,
            ambient_pressure_pa: a.pressure_pa,
            ambient_temperature_k: a.temperature_k,
            ambient_density_kgm3: a.density_kgm3,
            helium_temperature_k: a.temperature_k + 2.0,
            air_temperature_k: a.temperature_k + 2.0,
            helium_volume_m3: 300.0,
            ballonet_volume_m3: 980.0,
            ballonet_air_kg: 400.0,
            heaviness_kg: 0.1,
            baro_altitude_m: altitude_m,
        }
    }

    #[test]
    fn the_margin_grows_with_the_uncertainty_and_stacks_in_order() {
        let b = CeilingBudget::default();
        let p = VehicleParams::default();
        // Order under the limit: ceiling < hold threshold < deflate threshold < limit.
        let ceiling = b.static_ceiling_pa(&p, 4.0);
        let hold = p.dp_limit_pa - b.hold_margin_pa();
        let deflate = p.dp_limit_pa - b.deflate_margin_pa();
        assert!(ceiling < hold && hold < deflate && deflate < p.dp_limit_pa);
        // Default sensors: a margin of ~10 Pa, far below the old constant 50 Pa.
        let m = b.static_margin_pa(4.0);
        println!(
            "deflate {} hold {} clearance {} truth {} static {m}",
            b.deflate_margin_pa(),
            b.hold_margin_pa(),
            b.clearance_pa(),
            b.truth_margin_pa(4.0)
        );
        assert!(m > 5.0 && m < 15.0, "{m}");
        // Each source of uncertainty can only lower the ceiling.
        for worse in [
            CeilingBudget {
                dp_noise_sigma_pa: 2.0,
                ..b
            },
            CeilingBudget {
                dp_bias_bound_pa: 5.0,
                ..b
            },
            CeilingBudget {
                prediction_reserve_pa: 3.0,
                ..b
            },
            CeilingBudget {
                coverage_sigmas: 6.0,
                ..b
            },
        ] {
            assert!(worse.static_ceiling_pa(&p, 4.0) < ceiling, "{worse:?}");
        }
        // Perfect knowledge leaves only the reserve.
        let perfect = CeilingBudget {
            dp_noise_sigma_pa: 0.0,
            dp_bias_bound_pa: 0.0,
            ..b
        };
        assert_eq!(perfect.static_margin_pa(4.0), b.prediction_reserve_pa);
    }

    #[test]
    fn descending_into_warmer_air_lowers_the_ceiling() {
        let b = CeilingBudget::default();
        let p = VehicleParams::default();
        let stat = b.static_ceiling_pa(&p, 4.0);
        // In the isothermal stratosphere, or climbing, or at rest: no tracking term.
        assert_eq!(b.working_ceiling_pa(&p, &est(15_000.0, -3.0), 4.0), stat);
        assert_eq!(b.working_ceiling_pa(&p, &est(10_000.0, 1.0), 4.0), stat);
        assert_eq!(b.working_ceiling_pa(&p, &est(10_000.0, 0.0), 4.0), stat);
        // Below the tropopause, descending at 0.7 m/s: 6.5 K/km x 0.7 m/s = 4.6 mK/s on
        // ~27 kPa at ~225 K: ~0.55 Pa/s, ~2.2 Pa over the 4 s loop.
        let track = stat - b.working_ceiling_pa(&p, &est(10_500.0, -0.7), 4.0);
        assert!(track > 1.8 && track < 2.6, "{track}");
        // A rising sun adds its rate.
        let sunrise = CeilingBudget {
            sun_heating_rate_kps: 0.01,
            ..b
        };
        // 0.01 K/s on ~12 kPa at ~219 K: 0.55 Pa/s, 2.2 Pa over the loop.
        let t = stat - sunrise.working_ceiling_pa(&p, &est(15_000.0, 0.0), 4.0);
        assert!(t > 1.8 && t < 2.6, "{t}");
    }
}
