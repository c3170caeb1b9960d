//! The working ceiling: the highest pressure difference the cascade commands, set by what
//! the autopilot knows about its own uncertainty instead of a constant margin. The rule
//! and its figures are in `docs/control.md` (section 3).
//!
//! Two requirements stack up under the envelope limit `L` (500 Pa by default):
//!
//! - **Protection must not trip while the law rides the ceiling.** Protection
//!   ([`super::protection`]) deflates when its present dp reaches `L - deflate_margin`
//!   and refuses inflation (letting the predicted excess out) when its prediction
//!   reaches the same threshold
//!   (`deflate_margin` = the dp sensor's bias bound plus a reserve for what the
//!   prediction misses after it acts). The law keeps the covered noise of those inputs
//!   below it: the *clearance* is the standard deviation of each input during a noisy
//!   ride (computed from the linearised ride's impulse response: measurement noise, the
//!   truth's wander it causes, the flow meter's noise, plus a measured leftover) times
//!   `z_nuisance` = 4 for the hold and `z` = 5 for the deflation; the larger.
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
//! estimated in flight; the sun-heating rate is a fixed input (0: the sun feed-forward,
//! `super::sun`, removes the air loop's lag behind the sun by a flow term in the law
//! instead of a lower ceiling); the compression heating of a descent shows as a near-constant extra
//! superheat once the speed is steady, which the measured dp already contains.

use balloon_physics::atmosphere::Atmosphere;
use serde::{Deserialize, Serialize};

use super::protection::EnvelopeProtection;
use crate::estimator::Estimate;
use crate::vehicle::VehicleParams;

/// Altitude step of the ambient lapse rate's finite difference, m.
const LAPSE_STEP_M: f64 = 50.0;

/// The loop that rides the ceiling: the law's air time constant and the blower's lag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopShape {
    pub air_time_constant_s: f64,
    pub blower_time_constant_s: f64,
    /// dp per kg of ballonet air at the warmest gas temperature of a flight, Pa/kg.
    pub dp_per_kg_pa: f64,
}

/// Warmer than any gas the envelope holds in flight, K (the dp per kg of air grows with
/// the temperature).
const WARMEST_GAS_K: f64 = 300.0;

impl LoopShape {
    /// The cascade's air loop (`air_time_constant_s`) on the blower of `params`.
    pub fn of(params: &VehicleParams, air_time_constant_s: f64) -> Self {
        Self {
            air_time_constant_s,
            blower_time_constant_s: params.blower_time_constant_s,
            dp_per_kg_pa: balloon_physics::atmosphere::R_AIR_JKGK * WARMEST_GAS_K
                / params.volume_m3,
        }
    }
}

thread_local! {
    /// The last static margin computed, by its inputs' bits: the law asks every control
    /// period for a figure that changes only with the parameters (a memo: the result is
    /// the same with or without it).
    static MARGIN_MEMO: std::cell::Cell<Option<([u64; 13], f64)>> = const { std::cell::Cell::new(None) };
}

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
    /// Standard deviation of the blower flow meter's noise per sample, kg/s (protection's
    /// prediction uses the raw flow).
    pub flow_noise_sigma_kgs: f64,
    /// Coverage factor on the noise terms that guard the truth and the deflation
    /// (one-sided; 5 sigma: 2.9e-7 per look).
    pub coverage_sigmas: f64,
    /// Coverage factor of the clearance under protection's hold threshold. A hold on
    /// noise refuses inflation for a sample and lets out what the prediction strays over
    /// (~0.02 kg/s per pascal: a nuisance, not a hazard): 4 sigma, 3.2e-5 per
    /// look, with the prediction's ~2 s correlation ~0.2 holds per 10^4 s ride.
    pub nuisance_sigmas: f64,
    /// Wander of the truth dp while riding that the linear loop model leaves out, Pa (1
    /// sigma, added in quadrature): the nominal ride shows 0.45 Pa with only the dp noise
    /// on (the model gives 0.37: the gases' own response to the pumped air is not in it)
    /// and 0.10 Pa from the other sensors through the feed-forward.
    pub unmodelled_wander_pa: f64,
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
            flow_noise_sigma_kgs: 0.003,
            coverage_sigmas: 5.0,
            nuisance_sigmas: 4.0,
            unmodelled_wander_pa: 0.3,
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

    /// Protection refuses inflation (and lets the excess out) at `limit - this`
    /// (predicted dp), Pa: the same as the deflate margin. The prediction is never below
    /// the present dp it adds to, so the hold acts first; the law's clearance below keeps
    /// both from tripping on noise.
    pub fn hold_margin_pa(&self) -> f64 {
        self.deflate_margin_pa()
    }

    /// Room between the working ceiling and protection's thresholds, Pa: the covered noise
    /// of protection's inputs while the law rides the ceiling on noisy readings (the
    /// measurement noise itself, the truth's wander it causes through the loop, the model's
    /// leftover wander, the flow meter's noise through the raw-flow terms): the
    /// prediction at [`Self::nuisance_sigmas`] (a hold is a nuisance) and the present dp
    /// at [`Self::coverage_sigmas`] (a deflation is not); the larger.
    pub fn clearance_pa(&self, shape: LoopShape) -> f64 {
        let (_, pred_gain, now_gain) = self.ride_noise_gains(shape);
        let tau_l = super::protection::LEVEL_TIME_CONSTANT_S;
        let flow = |s: f64| self.flow_noise_sigma_kgs * shape.dp_per_kg_pa * s;
        let sd = |gain: f64, flow_pa: f64| {
            (self.dp_noise_sigma_pa * gain)
                .hypot(self.unmodelled_wander_pa)
                .hypot(flow_pa)
        };
        let hold = self.nuisance_sigmas * sd(pred_gain, flow(tau_l + shape.blower_time_constant_s));
        let deflate = self.coverage_sigmas * sd(now_gain, flow(tau_l));
        hold.max(deflate)
    }

    /// Standard deviations of the truth dp, of protection's (linear) prediction and of its
    /// present dp per unit of white measurement noise while the law rides the ceiling: the linearised
    /// ride (the air loop steering the measured dp every control period, the blower's
    /// first-order lag, the truth integrating the flow) driven by a unit impulse at each
    /// sample phase of the control period, the squares of the responses summed and
    /// averaged over the phases.
    pub fn ride_noise_gains(&self, shape: LoopShape) -> (f64, f64, f64) {
        let dt = self.sample_period_s.max(1e-3);
        let per = ((self.control_period_s / dt).round() as usize).max(1);
        let n = ((60.0 * (shape.air_time_constant_s + shape.blower_time_constant_s + 1.0)) / dt)
            .ceil() as usize;
        let (mut truth_sq, mut pred_sq, mut now_sq) = (0.0, 0.0, 0.0);
        for phase in 0..per {
            let (mut x, mut f, mut u) = (0.0f64, 0.0f64, 0.0f64);
            let mut measured = Vec::with_capacity(n);
            for k in 0..n {
                let y = x + if k == phase { 1.0 } else { 0.0 };
                if k % per == 0 {
                    u = -y / shape.air_time_constant_s.max(1e-3);
                }
                measured.push(y);
                truth_sq += x * x;
                f += (dt / shape.blower_time_constant_s.max(dt)).min(1.0) * (u - f);
                x += f * dt;
            }
            for (now, pred) in EnvelopeProtection::linear_response_of(&measured, dt) {
                now_sq += now * now;
                pred_sq += pred * pred;
            }
        }
        let per = per as f64;
        (
            (truth_sq / per).sqrt(),
            (pred_sq / per).sqrt(),
            (now_sq / per).sqrt(),
        )
    }

    /// Margin that keeps the truth under the limit while the law steers the measured dp,
    /// Pa: the bias bound plus the covered wander of the truth.
    pub fn truth_margin_pa(&self, shape: LoopShape) -> f64 {
        let truth = self.dp_noise_sigma_pa * self.ride_noise_gains(shape).0;
        self.dp_bias_bound_pa + self.coverage_sigmas * truth.hypot(self.unmodelled_wander_pa)
    }

    /// The state-independent margin below the limit, Pa: the larger of the two stacks.
    pub fn static_margin_pa(&self, shape: LoopShape) -> f64 {
        let key = [
            self.dp_noise_sigma_pa,
            self.dp_bias_bound_pa,
            self.sample_period_s,
            self.control_period_s,
            self.coverage_sigmas,
            self.nuisance_sigmas,
            self.unmodelled_wander_pa,
            self.prediction_reserve_pa,
            self.sun_heating_rate_kps,
            self.flow_noise_sigma_kgs,
            shape.air_time_constant_s,
            shape.blower_time_constant_s,
            shape.dp_per_kg_pa,
        ]
        .map(f64::to_bits);
        if let Some((k, m)) = MARGIN_MEMO.with(|c| c.get())
            && k == key
        {
            return m;
        }
        let m = (self.hold_margin_pa() + self.clearance_pa(shape)).max(self.truth_margin_pa(shape));
        MARGIN_MEMO.with(|c| c.set(Some((key, m))));
        m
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
            - self.static_margin_pa(LoopShape::of(params, air_time_constant_s))
            - self.tracking_pa(est, air_time_constant_s)
    }

    /// The working ceiling of a vehicle at rest (no tracking term), Pa.
    pub fn static_ceiling_pa(&self, params: &VehicleParams, air_time_constant_s: f64) -> f64 {
        params.dp_limit_pa - self.static_margin_pa(LoopShape::of(params, air_time_constant_s))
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
            gnss_used: true,
            altitude_sigma_m: 1.0,
            horizontal: None,
        }
    }

    #[test]
    fn the_margin_grows_with_the_uncertainty_and_stacks_in_order() {
        let b = CeilingBudget::default();
        let p = VehicleParams::default();
        // Order under the limit: ceiling < hold threshold <= deflate threshold < limit.
        let ceiling = b.static_ceiling_pa(&p, 4.0);
        let hold = p.dp_limit_pa - b.hold_margin_pa();
        let deflate = p.dp_limit_pa - b.deflate_margin_pa();
        assert!(ceiling < hold && hold <= deflate && deflate < p.dp_limit_pa);
        // Default sensors: a margin of ~10 Pa, far below the old constant 50 Pa.
        let shape = LoopShape::of(&p, 4.0);
        let m = b.static_margin_pa(shape);
        println!(
            "deflate {} hold {} clearance {} truth {} static {m} gains {:?}",
            b.deflate_margin_pa(),
            b.hold_margin_pa(),
            b.clearance_pa(shape),
            b.truth_margin_pa(shape),
            b.ride_noise_gains(shape)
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
                coverage_sigmas: 8.0,
                ..b
            },
            CeilingBudget {
                nuisance_sigmas: 5.0,
                ..b
            },
            CeilingBudget {
                flow_noise_sigma_kgs: 0.01,
                ..b
            },
        ] {
            assert!(worse.static_ceiling_pa(&p, 4.0) < ceiling, "{worse:?}");
        }
        // Perfect knowledge leaves only the reserve.
        let perfect = CeilingBudget {
            dp_noise_sigma_pa: 0.0,
            dp_bias_bound_pa: 0.0,
            unmodelled_wander_pa: 0.0,
            flow_noise_sigma_kgs: 0.0,
            ..b
        };
        assert_eq!(perfect.static_margin_pa(shape), b.prediction_reserve_pa);
    }

    #[test]
    fn the_blower_lag_amplifies_the_truth_wander() {
        let b = CeilingBudget::default();
        let lag = |tau: f64| {
            b.ride_noise_gains(LoopShape {
                blower_time_constant_s: tau,
                ..LoopShape::of(&VehicleParams::default(), 4.0)
            })
        };
        // Without lag: the first-order loop's sqrt(dt / 2T) = 0.354 (sampled: a little
        // more, the command is held for the period).
        let (t0, _, _) = lag(0.1);
        assert!(t0 > 0.33 && t0 < 0.42, "{t0}");
        // The default 2 s lag: ~0.5, as the nominal ride shows (truth dp sd 0.45-0.56 Pa
        // with 1 Pa of sensor noise, docs/control.md).
        let (t2, p2, _) = lag(2.0);
        assert!(t2 > t0 && t2 < 0.6, "{t2}");
        assert!(lag(3.0).0 > t2);
        // The prediction sees the noise itself too: more than its open-loop gain.
        assert!(p2 > EnvelopeProtection::prediction_noise_gain(0.1), "{p2}");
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
