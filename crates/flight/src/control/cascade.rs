//! The cascade altitude controller:
//! altitude error -> vertical speed -> heaviness (bounded by the envelope) -> ballonet air
//! -> blower flow.
//!
//! - **Speed profile.** `w_des = sign(e) min(k_h |e|, sqrt(2 a_brake |e|))`: linear near
//!   the target (time constant `1/k_h`), and far from it the fastest speed from which the
//!   balloon can still stop in the remaining distance with the lightness/heaviness the
//!   envelope allows. Beyond that the heaviness limit caps the speed: the balloon then
//!   travels at the terminal speed of the envelope-limited heaviness, which is the
//!   minimum-time bound of [`super::bound`].
//! - **Heaviness.** Drag feed-forward for `w_des` plus a proportional term on the speed
//!   error plus a slow, clamped integral of the altitude error near the target.
//! - **Envelope limits.** While full, heaviness maps 1:1 to ballonet air and each kg of air
//!   raises the pressure difference by `R T / V`; the heaviness command is clamped so
//!   that the resulting difference stays in `[dp_min, working ceiling]`. The working
//!   ceiling is the limit minus a margin set by the uncertainty ([`super::ceiling`]):
//!   the dp sensor's noise and bias, protection's room above the law, and the lag of the
//!   air loop behind the gases' warming.
//! - **Slack regime.** Ballonet air at ambient temperature adds no lift, so the law
//!   pre-fills the ballonet to the air mass that makes the envelope full and neutral *at
//!   the target altitude*: it becomes full just below the target instead of climbing to
//!   the ceiling of the launch fill. On the way up, the air is first vented at the
//!   blower's full rate (a smaller gas volume has less drag, so the slack balloon climbs
//!   faster with the same free lift), and the refill starts when the time left to the
//!   target is the refill's time at full rate plus a margin ([`CascadeConfig::refill_margin_s`]).
//! - **Flow.** Air error over a time constant, plus the feed-forward that keeps the
//!   pressure difference constant while the ambient pressure changes with altitude;
//!   within the blower limit.
//! - **Sun feed-forward** (`CTL_SUN_FF`, [`super::sun`]; off by default). While the
//!   heaviness command is held at an envelope limit, the limit moves with the gases'
//!   temperature: the pressure rate the sun is predicted to cause, `P_in / T_gas x dT/dt`,
//!   is taken out of the flow (`k` kg per Pa), so the blower vents as a sunrise warms the
//!   gases at the ceiling and fills as a sunset cools them at the taut floor, instead of
//!   following the measured dp a loop time constant late. Away from the limits it does
//!   nothing: a full envelope's buoyancy does not depend on the gases' temperature. The
//!   working ceiling is not lowered for the sun (its tracking term keeps its
//!   `sun_heating_rate_kps` at 0): with the lag fed forward there is no lag to leave room for.

use balloon_physics::atmosphere::{Atmosphere, R_AIR_JKGK};
use serde::{Deserialize, Serialize};

use super::ControlOutput;
use super::ceiling::CeilingBudget;
use crate::estimator::Estimate;
use crate::vehicle::VehicleParams;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CascadeConfig {
    /// Lowest pressure difference commanded while full (keeps the envelope taut), Pa.
    pub dp_min_pa: f64,
    /// What sets the margin below the envelope limit for the highest commanded difference.
    pub ceiling: CeilingBudget,
    /// Gain of the linear part of the speed profile, 1/s.
    pub altitude_gain_per_s: f64,
    /// Fraction of the available lightness/heaviness counted on for braking.
    pub brake_fraction: f64,
    /// Time constant of the vertical-speed loop, s.
    pub speed_time_constant_s: f64,
    /// Integral gain on altitude error, kg per (m s).
    pub integral_gain_kg_per_ms: f64,
    /// Integral active within this altitude error, m.
    pub integral_zone_m: f64,
    /// Integral authority, kg.
    pub integral_limit_kg: f64,
    /// Time constant of the air-mass loop while full, s.
    pub air_time_constant_s: f64,
    /// Time constant of the pre-fill while slack, s.
    pub prefill_time_constant_s: f64,
    /// Slack climb: the refill of the ballonet (to the target's neutral air) starts when
    /// the time to the target at the current speed is the refill's time at the blower's
    /// full rate plus this, s.
    pub refill_margin_s: f64,
    /// Slowest climb speed assumed when estimating the time to the target, m/s.
    pub refill_min_speed_mps: f64,
}

impl Default for CascadeConfig {
    fn default() -> Self {
        Self {
            dp_min_pa: 30.0,
            ceiling: CeilingBudget::default(),
            altitude_gain_per_s: 1.0 / 60.0,
            brake_fraction: 0.5,
            speed_time_constant_s: 20.0,
            integral_gain_kg_per_ms: 2.0e-5,
            integral_zone_m: 30.0,
            integral_limit_kg: 0.5,
            air_time_constant_s: 4.0,
            prefill_time_constant_s: 20.0,
            refill_margin_s: 30.0,
            refill_min_speed_mps: 0.2,
        }
    }
}

impl CascadeConfig {
    /// The working ceiling in the state `est` for a vehicle with `params`, Pa (the one
    /// rule, used by the law and by the reach monitor).
    pub fn working_ceiling_pa(&self, params: &VehicleParams, est: &Estimate) -> f64 {
        self.ceiling
            .working_ceiling_pa(params, est, self.air_time_constant_s)
    }
}

#[derive(Debug, Clone)]
pub struct CascadeController {
    pub params: VehicleParams,
    pub cfg: CascadeConfig,
    atm: Atmosphere,
    integral_kg: f64,
    /// Target of the slack-climb refill decision, and whether the refill has started.
    refill_target_m: f64,
    refilling: bool,
    /// The gases' heating rate the sun feed-forward predicts, K/s (0: off); set each
    /// control period by the autopilot ([`super::sun`]).
    pub sun_heating_rate_kps: f64,
}

impl CascadeController {
    pub fn new(params: VehicleParams, cfg: CascadeConfig) -> Self {
        Self {
            params,
            cfg,
            atm: Atmosphere::standard(),
            integral_kg: 0.0,
            refill_target_m: f64::NAN,
            refilling: false,
            sun_heating_rate_kps: 0.0,
        }
    }

    /// Highest pressure difference the law commands in the state `est`, Pa.
    pub fn dp_max_pa(&self, est: &Estimate) -> f64 {
        self.cfg.working_ceiling_pa(&self.params, est)
    }

    /// Rate at which the sun is predicted to change a full envelope's pressure difference,
    /// Pa/s (the feed-forward's `sun_heating_rate_kps` on the inner pressure; 0 when off).
    pub fn sun_dp_rate_pa_s(&self, est: &Estimate) -> f64 {
        let rate_kps = self.sun_heating_rate_kps;
        if rate_kps == 0.0 {
            return 0.0;
        }
        let p_in = est.ambient_pressure_pa + est.dp_pa.max(0.0);
        let t_gas = 0.5 * (est.helium_temperature_k + est.air_temperature_k);
        let r = p_in / t_gas.max(1.0) * rate_kps;
        if r.is_finite() { r } else { 0.0 }
    }

    /// Ballonet air that makes the envelope full and neutral at `altitude_m` (displaced
    /// air = total mass, by the standard atmosphere), kg.
    pub fn neutral_air_kg(&self, altitude_m: f64) -> f64 {
        let v = &self.params;
        let rho = self.atm.at(altitude_m).density_kgm3;
        (rho * v.volume_m3 - v.helium_mass_kg - v.fixed_mass_kg()).max(0.0)
    }

    pub fn step(&mut self, est: &Estimate, target_altitude_m: f64, dt_s: f64) -> ControlOutput {
        let v = self.params;
        let c = self.cfg;
        let g = Atmosphere::gravity_mps2(est.altitude_m);
        let rho = est.ambient_density_kgm3;
        let err_m = target_altitude_m - est.altitude_m;
        let k_h = v.volume_m3 / (R_AIR_JKGK * est.air_temperature_k); // kg of air per Pa
        let inertia_kg = v.helium_mass_kg
            + est.ballonet_air_kg
            + v.fixed_mass_kg()
            + v.virtual_mass_coefficient * rho * v.volume_m3;
        let drag_k = 0.5 * rho * v.drag_coefficient * v.full_drag_area_m2(); // N/(m/s)^2

        // Available heaviness range (kg) if full.
        let h_max = est.heaviness_kg + (self.dp_max_pa(est) - est.dp_pa) * k_h;
        let h_min = est.heaviness_kg + (c.dp_min_pa - est.dp_pa) * k_h;
        let brake_kg = if err_m > 0.0 {
            h_max.max(0.0) // heaviness brakes an ascent
        } else {
            (-h_min).max(0.0) // lightness brakes a descent
        };
        let a_brake = (c.brake_fraction * brake_kg * g / inertia_kg).max(1e-4);
        let w_des = err_m.signum()
            * (c.altitude_gain_per_s * err_m.abs()).min((2.0 * a_brake * err_m.abs()).sqrt());

        if err_m.abs() < c.integral_zone_m && dt_s > 0.0 {
            self.integral_kg = (self.integral_kg - c.integral_gain_kg_per_ms * err_m * dt_s)
                .clamp(-c.integral_limit_kg, c.integral_limit_kg);
        }
        let drag_ff_kg = -drag_k * w_des * w_des.abs() / g;
        let speed_fb_kg =
            inertia_kg * (est.vertical_speed_mps - w_des) / (c.speed_time_constant_s * g);
        let h_cmd = drag_ff_kg + speed_fb_kg + self.integral_kg;

        // Keeps dp constant while the ambient pressure changes (isothermal).
        let ff_kgs = -k_h * rho * g * est.vertical_speed_mps;
        let (flow, air_cmd, h_out, dp_cmd) = if est.full {
            let h = h_cmd.clamp(h_min.min(h_max), h_max);
            let at_limit = h_cmd >= h_max || h_cmd <= h_min;
            let sun_kgs = if at_limit {
                -k_h * self.sun_dp_rate_pa_s(est)
            } else {
                0.0
            };
            let air_cmd = (est.ballonet_air_kg + h - est.heaviness_kg).max(0.0);
            let flow = (air_cmd - est.ballonet_air_kg) / c.air_time_constant_s + ff_kgs + sun_kgs;
            let dp_cmd = est.dp_pa + (h - est.heaviness_kg) / k_h;
            (flow, air_cmd, h, dp_cmd)
        } else {
            let neutral_kg = self.neutral_air_kg(target_altitude_m);
            if self.refill_target_m != target_altitude_m {
                self.refill_target_m = target_altitude_m;
                self.refilling = false;
            }
            let refill_s = (neutral_kg - est.ballonet_air_kg).max(0.0) / v.blower_max_flow_kgs
                + c.refill_margin_s;
            let to_go_s = err_m / est.vertical_speed_mps.max(c.refill_min_speed_mps);
            if err_m <= 0.0 || to_go_s <= refill_s {
                self.refilling = true;
            }
            if self.refilling {
                let flow = (neutral_kg - est.ballonet_air_kg) / c.prefill_time_constant_s;
                (flow, neutral_kg, est.heaviness_kg, 0.0)
            } else {
                // Climbing slack, far from the target: empty the ballonet.
                (-v.blower_max_flow_kgs, 0.0, est.heaviness_kg, 0.0)
            }
        };
        ControlOutput {
            blower_cmd_kgs: flow.clamp(-v.blower_max_flow_kgs, v.blower_max_flow_kgs),
            commanded_dp_pa: dp_cmd,
            commanded_vertical_speed_mps: w_des,
            commanded_heaviness_kg: h_out,
            commanded_air_kg: air_cmd,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A slack balloon at `altitude_m` climbing at `w_mps` with `air_kg` in the ballonet.
    fn slack(altitude_m: f64, w_mps: f64, air_kg: f64) -> Estimate {
        let a = Atmosphere::standard().at(altitude_m);
        Estimate {
            time_s: 0.0,
            altitude_m,
            vertical_speed_mps: w_mps,
            full: false,
            dp_pa: 0.0,
            ambient_pressure_pa: a.pressure_pa,
            ambient_temperature_k: a.temperature_k,
            ambient_density_kgm3: a.density_kgm3,
            helium_temperature_k: a.temperature_k,
            air_temperature_k: a.temperature_k,
            helium_volume_m3: 500.0,
            ballonet_volume_m3: 0.0,
            ballonet_air_kg: air_kg,
            heaviness_kg: -4.0,
            baro_altitude_m: altitude_m,
            gnss_used: true,
            altitude_sigma_m: 1.0,
            horizontal: None,
        }
    }

    #[test]
    fn slack_climb_empties_the_ballonet_then_refills_in_time() {
        let p = VehicleParams::default();
        let mut c = CascadeController::new(p, CascadeConfig::default());
        let target = 15_000.0;
        let neutral = c.neutral_air_kg(target);
        assert!(neutral > 100.0 && neutral < 200.0, "{neutral}");
        // Far below the target: vent at the full rate.
        let out = c.step(&slack(11_000.0, 2.5, 200.0), target, 1.0);
        assert_eq!(out.blower_cmd_kgs, -p.blower_max_flow_kgs);
        assert_eq!(out.commanded_air_kg, 0.0);
        // Empty, 1000 m to go at 3 m/s (333 s) > refill (neutral / F + 30 s): keep venting.
        let refill_s = neutral / p.blower_max_flow_kgs + 30.0;
        assert!(1_000.0 / 3.0 > refill_s);
        let out = c.step(&slack(14_000.0, 3.0, 0.0), target, 1.0);
        assert!(out.blower_cmd_kgs < 0.0);
        // Closer: the time to go is the refill time: refill at the full rate.
        let out = c.step(&slack(target - 3.0 * refill_s + 1.0, 3.0, 0.0), target, 1.0);
        assert_eq!(out.blower_cmd_kgs, p.blower_max_flow_kgs);
        assert_eq!(out.commanded_air_kg, neutral);
        // Latched: slower (longer time to go) it keeps refilling.
        let out = c.step(&slack(target - 3.0 * refill_s, 0.5, 50.0), target, 1.0);
        assert_eq!(out.blower_cmd_kgs, p.blower_max_flow_kgs);
        // A new target above starts a new decision: vent again.
        let out = c.step(&slack(12_000.0, 2.5, 80.0), 16_000.0, 1.0);
        assert_eq!(out.blower_cmd_kgs, -p.blower_max_flow_kgs);
    }

    /// A full envelope at `altitude_m`, at rest, its dp `dp_pa`, neutral.
    fn full(altitude_m: f64, dp_pa: f64) -> Estimate {
        Estimate {
            full: true,
            dp_pa,
            vertical_speed_mps: 0.0,
            heaviness_kg: 0.0,
            ballonet_air_kg: 200.0,
            ..slack(altitude_m, 0.0, 200.0)
        }
    }

    #[test]
    fn the_sun_feed_forward_acts_only_at_an_envelope_limit() {
        let p = VehicleParams::default();
        let target = 10_000.0;
        let flow = |rate_kps: f64, est: &Estimate, target_m: f64| {
            let mut c = CascadeController::new(p, CascadeConfig::default());
            c.sun_heating_rate_kps = rate_kps;
            c.step(est, target_m, 1.0).blower_cmd_kgs
        };
        // At the target, dp mid-range: no limit binds, the sun changes nothing.
        let mid = full(target, 250.0);
        assert_eq!(flow(0.002, &mid, target), flow(0.0, &mid, target));
        // Asked far down at the ceiling: a warming sun vents by k P_in / T x rate.
        let c0 = CascadeController::new(p, CascadeConfig::default());
        let ceiling = c0.dp_max_pa(&full(target, 480.0));
        let top = full(target, ceiling);
        let k = p.volume_m3 / (R_AIR_JKGK * top.air_temperature_k);
        let expect = -k * (top.ambient_pressure_pa + ceiling) / top.helium_temperature_k * 0.002;
        let got = flow(0.002, &top, 3_000.0) - flow(0.0, &top, 3_000.0);
        assert!(expect < -0.004, "{expect}");
        assert!(
            (got - expect).abs() < 0.02 * expect.abs(),
            "{got} vs {expect}"
        );
        // Asked far up at the taut floor: a setting sun (cooling) fills.
        let floor = full(target, 30.0);
        let got = flow(-0.002, &floor, 20_000.0) - flow(0.0, &floor, 20_000.0);
        assert!(got > 0.001, "{got}");
    }

    #[test]
    fn slack_above_the_target_prefills_to_its_neutral_air() {
        let p = VehicleParams::default();
        let mut c = CascadeController::new(p, CascadeConfig::default());
        let out = c.step(&slack(16_000.0, 0.5, 20.0), 15_000.0, 1.0);
        assert_eq!(out.commanded_air_kg, c.neutral_air_kg(15_000.0));
        assert_eq!(out.blower_cmd_kgs, p.blower_max_flow_kgs);
    }
}
