//! The minimum time of an altitude change: a lower bound on what any controller can do
//! that keeps the pressure difference at or below `dp_max` and the blower within its rate.
//! The derivation and its argument are in `docs/control.md` (section 4).
//!
//! The bound is computed on a one-dimensional model of the vertical motion that gives the
//! vehicle every benefit of the doubt: the blower has no lag, the pod moves with the balloon
//! and has no drag, there is no wind, and the gas superheats are given (measured in the run
//! being judged, or assumed). What it keeps is what limits the speed: the gas statics of both
//! regimes (slack and full), the pressure limit, the blower's rate, the vertical inertia
//! with the added mass (`c_vm rho V_gas`), the drag of the gas volume's equivalent sphere,
//! and the braking needed not to pass the target by more than the allowed overshoot.
//!
//! - **Descents** ([`descent_time_s`]). A heavy balloon is full, and the heaviest state at
//!   an altitude is the one holding the most air, at `dp_max`. With the altitude as the
//!   independent variable, the kinetic energy `E = w^2/2` obeys `dE/dz = a(h, w)` with
//!   `a` at most the acceleration of that heaviest state; by the comparison theorem for a
//!   scalar ODE no trajectory has more speed at any altitude than the solution of
//!   `dE/dz = a_max`. Backwards from the lowest allowed stop, the same argument with the
//!   largest deceleration (the lightest state, air vented at will) caps the speed from
//!   which the vehicle can still stop. The time is `integral dh / min(w_fwd, w_brake)`.
//! - **Climbs** ([`climb_time_s`]). A light balloon can be slack, and what a climb can
//!   gain depends on how fast the ballonet is emptied (the drag area shrinks with the air),
//!   so the air budget `m(t) >= m0 - F t` matters and time must be the independent
//!   variable. Every term of the vertical acceleration is bounded by a function
//!   `A(t, h, w)` that does not decrease with the altitude (lift with the gases at ambient
//!   pressure, full-envelope cap at the lowest altitude, drag at the current altitude,
//!   smallest or largest virtual mass by the sign of the force), maximised over the air
//!   masses the budget allows at time t. The system `h' = w, w' <= A(t, h, w)` is then
//!   quasi-monotone and, by the comparison theorem for such systems (Kamke, Mueller), no
//!   trajectory is above the solution of `h' = w, w' = A`. The braking cap of the descent
//!   (here with the heaviness at `dp_max`) bounds `h'` near the target.
//!
//! Known limitations: the superheats are inputs (the gases' temperatures follow the
//! trajectory, so a very different controller would see different ones); a climb's bound
//! does not charge the refill of the ballonet that the stop needs (see `docs/control.md`).

use balloon_physics::atmosphere::{AmbientState, Atmosphere, R_AIR_JKGK};

use crate::vehicle::VehicleParams;

/// Cross-section of the sphere of volume V over V^(2/3): pi (3 / (4 pi))^(2/3).
const SPHERE_AREA_PER_V23: f64 = 1.208_993_965_512_352_3;

/// Altitude step of the descent integration, m.
const DESCENT_STEP_M: f64 = 2.0;

/// Time step of the climb integration, s.
const CLIMB_STEP_S: f64 = 0.5;

/// Air masses tried when maximising over the air the budget allows.
const AIR_SAMPLES: usize = 48;

/// A climb's trajectory is assumed to stay above its start minus this, m (the bound's
/// surrogates are built on that range).
pub const CLIMB_DIP_ALLOWANCE_M: f64 = 100.0;

/// Superheat used for the braking cap of a climb, K: colder gases hold more air at
/// `dp_max`, so this gives more heaviness (a stronger brake) than any run sees.
const BRAKING_SUPERHEAT_K: f64 = -10.0;

/// Drag multiplier of the braking caps. Braking is the one place where the model's
/// relaxations would not favour the vehicle: the pod's drag (~1 % of the balloon's) and a
/// horizontal wind relative to the balloon (which raises `|v_rel|` above `|w|`) both help
/// to stop. 1.5 covers the pod and a relative wind up to ~1.1 times the vertical speed.
/// (In the runs of `sitl/tests/control_cascade.rs` the braking caps do not bind at
/// all.)
const BRAKING_DRAG_FACTOR: f64 = 1.5;

/// Longest time a bound integrates before calling the change impossible, s.
const MAX_TIME_S: f64 = 1.0e6;

/// Gas temperatures above the ambient one, K.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Superheat {
    pub helium_k: f64,
    pub air_k: f64,
}

impl Superheat {
    pub fn new(helium_k: f64, air_k: f64) -> Self {
        Self { helium_k, air_k }
    }
}

/// An altitude change and the limits it is flown under.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub from_m: f64,
    pub to_m: f64,
    /// The change is done on first coming this close to the target, m.
    pub tolerance_m: f64,
    /// How far past the target the vehicle may go before it stops, m.
    pub overshoot_m: f64,
    /// Highest pressure difference allowed, Pa.
    pub dp_max_pa: f64,
}

impl Step {
    /// The criteria: reached within 1 % of the step, overshoot below 1 %.
    pub fn one_percent(from_m: f64, to_m: f64, dp_max_pa: f64) -> Self {
        let d = 0.01 * (to_m - from_m).abs();
        Self {
            from_m,
            to_m,
            tolerance_m: d,
            overshoot_m: d,
            dp_max_pa,
        }
    }

    /// Exactly to the target, without passing it.
    pub fn exact(from_m: f64, to_m: f64, dp_max_pa: f64) -> Self {
        Self {
            from_m,
            to_m,
            tolerance_m: 0.0,
            overshoot_m: 0.0,
            dp_max_pa,
        }
    }

    /// The same step with another target (same tolerance, overshoot and limit).
    pub fn to(self, to_m: f64) -> Self {
        Self { to_m, ..self }
    }
}

/// Lower bound of the time (s) of `step` with the gases at ambient temperature.
pub fn minimum_time_s(params: &VehicleParams, step: &Step) -> f64 {
    minimum_time_with_superheat_s(params, step, Superheat::default())
}

/// Lower bound of the time (s) of `step` with constant superheats. Infinite if the
/// superheat leaves no heaviness below `dp_max` somewhere on a descent.
pub fn minimum_time_with_superheat_s(
    params: &VehicleParams,
    step: &Step,
    superheat: Superheat,
) -> f64 {
    if step.to_m < step.from_m {
        descent_time_s(params, step, &|_| superheat)
    } else {
        climb_time_s(params, step, &|_| superheat)
    }
}

/// The vertical-motion model of the bound.
struct Vertical {
    p: VehicleParams,
    atm: Atmosphere,
}

impl Vertical {
    fn new(params: &VehicleParams) -> Self {
        Self {
            p: *params,
            atm: Atmosphere::standard(),
        }
    }

    fn helium_nrt(&self, a: &AmbientState, s: Superheat) -> f64 {
        self.p.helium_mass_kg * self.p.helium_gas_constant_jkgk * (a.temperature_k + s.helium_k)
    }

    /// Volume the gases would fill at ambient pressure, m^3.
    fn ambient_volume_m3(&self, a: &AmbientState, air_kg: f64, s: Superheat) -> f64 {
        (self.helium_nrt(a, s) + air_kg * R_AIR_JKGK * (a.temperature_k + s.air_k)) / a.pressure_pa
    }

    /// Ballonet air (kg) with which a full envelope holds `dp_pa` (negative: not possible).
    fn air_at_dp_kg(&self, a: &AmbientState, dp_pa: f64, s: Superheat) -> f64 {
        (self.p.volume_m3 * (a.pressure_pa + dp_pa) - self.helium_nrt(a, s))
            / (R_AIR_JKGK * (a.temperature_k + s.air_k))
    }

    fn total_mass_kg(&self, air_kg: f64) -> f64 {
        self.p.helium_mass_kg + air_kg + self.p.fixed_mass_kg()
    }

    /// Gas volume, m^3: the envelope volume when full.
    fn gas_volume_m3(&self, a: &AmbientState, air_kg: f64, s: Superheat) -> f64 {
        self.ambient_volume_m3(a, air_kg, s).min(self.p.volume_m3)
    }

    /// Lift (buoyancy minus weight) in kg: `rho V_gas - M`.
    fn lift_kg(&self, a: &AmbientState, air_kg: f64, s: Superheat) -> f64 {
        a.density_kgm3 * self.gas_volume_m3(a, air_kg, s) - self.total_mass_kg(air_kg)
    }

    /// Drag per squared speed, N/(m/s)^2.
    fn drag_per_w2(&self, a: &AmbientState, gas_volume_m3: f64) -> f64 {
        let c = gas_volume_m3.cbrt();
        0.5 * a.density_kgm3 * self.p.drag_coefficient * SPHERE_AREA_PER_V23 * c * c
    }

    /// Mass plus added mass, kg.
    fn virtual_mass_kg(&self, a: &AmbientState, air_kg: f64, gas_volume_m3: f64) -> f64 {
        self.total_mass_kg(air_kg)
            + self.p.virtual_mass_coefficient * a.density_kgm3 * gas_volume_m3
    }

    /// Upward acceleration of the 1-D model, m/s^2 (w positive up), with the drag
    /// multiplied by `drag_factor`.
    fn accel_up(
        &self,
        a: &AmbientState,
        air_kg: f64,
        s: Superheat,
        w: f64,
        drag_factor: f64,
    ) -> f64 {
        let v = self.gas_volume_m3(a, air_kg, s);
        let lift = self.lift_kg(a, air_kg, s);
        (a.gravity_mps2 * lift - drag_factor * self.drag_per_w2(a, v) * w * w.abs())
            / self.virtual_mass_kg(a, air_kg, v)
    }

    /// Air masses to try in `[lo, hi]`: evenly spaced, plus the mass at which the envelope
    /// just becomes full (the kink of the lift), if inside.
    fn air_candidates(&self, a: &AmbientState, lo: f64, hi: f64, s: Superheat) -> Vec<f64> {
        let hi = hi.max(lo);
        let mut v: Vec<f64> = (0..=AIR_SAMPLES)
            .map(|i| lo + (hi - lo) * i as f64 / AIR_SAMPLES as f64)
            .collect();
        let just_full = self.air_at_dp_kg(a, 0.0, s);
        if just_full > lo && just_full < hi {
            v.push(just_full);
        }
        v
    }

    /// Largest braking deceleration (m/s^2, positive) of a vehicle moving at speed `w`
    /// in the direction `dir` (+1 up, -1 down), air anywhere in `[0, air at dp_max]`.
    fn braking_decel(&self, h: f64, w: f64, dir: f64, dp_max: f64, s: Superheat) -> f64 {
        let a = self.atm.at(h);
        let hi = self.air_at_dp_kg(&a, dp_max, s).max(0.0);
        self.air_candidates(&a, 0.0, hi, s)
            .into_iter()
            .map(|m| -dir * self.accel_up(&a, m, s, dir * w, BRAKING_DRAG_FACTOR))
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Largest acceleration (m/s^2) in the direction of travel `dir` at speed `w` with the
    /// air anywhere in `[0, air at dp_max]` (the blower's rate relaxed away).
    fn drive_accel(&self, h: f64, w: f64, dir: f64, dp_max: f64, s: Superheat) -> f64 {
        let a = self.atm.at(h);
        let hi = self.air_at_dp_kg(&a, dp_max, s).max(0.0);
        self.air_candidates(&a, 0.0, hi, s)
            .into_iter()
            .map(|m| dir * self.accel_up(&a, m, s, dir * w, 1.0))
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Kinetic energy per mass (m^2/s^2) along a uniform altitude grid `h_i = h_start +
    /// i dh`, integrating `dE/dh = f(h, w)` (RK4) from `E = e_start` at `h_start`; kept >= 0.
    fn energy_profile(
        &self,
        h_start: f64,
        dh: f64,
        n: usize,
        e_start: f64,
        f: &dyn Fn(f64, f64) -> f64,
    ) -> Vec<f64> {
        let mut e = Vec::with_capacity(n + 1);
        let mut y = e_start;
        e.push(y);
        let rate = |h: f64, y: f64| f(h, (2.0 * y.max(0.0)).sqrt());
        let step = dh.abs();
        for i in 0..n {
            let h = h_start + i as f64 * dh;
            let k1 = rate(h, y);
            let k2 = rate(h + 0.5 * dh, y + 0.5 * step * k1);
            let k3 = rate(h + 0.5 * dh, y + 0.5 * step * k2);
            let k4 = rate(h + dh, y + step * k3);
            y = (y + step / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)).max(0.0);
            e.push(y);
        }
        e
    }
}

/// Lower bound of a descent's time (s): from rest at `step.from_m` to first coming within
/// `step.tolerance_m` above `step.to_m`, able to stop before `step.to_m - step.overshoot_m`.
/// `superheat_at(h)` gives the gas superheats by altitude (m). Infinite if some altitude
/// on the way offers no heaviness below `dp_max` (the vehicle cannot get through it).
pub fn descent_time_s(
    params: &VehicleParams,
    step: &Step,
    superheat_at: &dyn Fn(f64) -> Superheat,
) -> f64 {
    assert!(step.to_m < step.from_m, "not a descent: {step:?}");
    let model = Vertical::new(params);
    let dp_max = step.dp_max_pa;
    let reach_m = step.to_m + step.tolerance_m;
    let stop_m = step.to_m - step.overshoot_m;
    // One grid from the start down to the lowest stop, with the reach altitude on a node.
    let n_travel = (((step.from_m - reach_m) / DESCENT_STEP_M).ceil() as usize).max(1);
    let dh = (step.from_m - reach_m) / n_travel as f64;
    let n_band = ((reach_m - stop_m) / dh).ceil() as usize;
    let band_dh = if n_band > 0 {
        (reach_m - stop_m) / n_band as f64
    } else {
        0.0
    };
    // Braking: backwards (upwards) from the stop, deceleration of a vehicle moving down.
    let brake = |h: f64, w: f64| model.braking_decel(h, w, -1.0, dp_max, superheat_at(h));
    let e_band = model.energy_profile(stop_m, band_dh, n_band, 0.0, &brake);
    let e_brake_reach = *e_band.last().unwrap_or(&0.0);
    // Continue the braking profile up from the reach altitude to the start.
    let mut e_brake_up = model.energy_profile(reach_m, dh, n_travel, e_brake_reach, &brake);
    e_brake_up.reverse(); // index i: altitude from_m - i dh
    let drive = |h: f64, w: f64| model.drive_accel(h, w, -1.0, dp_max, superheat_at(h));
    let e_fwd = model.energy_profile(step.from_m, -dh, n_travel, 0.0, &drive);
    let w: Vec<f64> = e_fwd
        .iter()
        .zip(&e_brake_up)
        .map(|(f, b)| (2.0 * f.min(*b).max(0.0)).sqrt())
        .collect();
    let mut t = 0.0;
    for i in 0..n_travel {
        let mean = 0.5 * (w[i] + w[i + 1]);
        if mean <= 0.0 {
            return f64::INFINITY;
        }
        t += dh / mean;
    }
    t
}

/// Lower bound of a climb's time (s): from a neutral full float at rest at `step.from_m`
/// (ballonet air `rho V - m_He - m_fixed`) to first coming within `step.tolerance_m` below
/// `step.to_m`, able to stop before `step.to_m + step.overshoot_m`. `superheat_at(t)` gives
/// the gas superheats by time since the start of the climb (s). Valid for trajectories
/// that do not go more than [`CLIMB_DIP_ALLOWANCE_M`] below the start.
pub fn climb_time_s(
    params: &VehicleParams,
    step: &Step,
    superheat_at: &dyn Fn(f64) -> Superheat,
) -> f64 {
    assert!(step.to_m > step.from_m, "not a climb: {step:?}");
    let model = Vertical::new(params);
    let p = &model.p;
    let atm = model.atm;
    let reach_m = step.to_m - step.tolerance_m;
    let stop_m = step.to_m + step.overshoot_m;
    let h_lo = step.from_m - CLIMB_DIP_ALLOWANCE_M;
    let low = atm.at(h_lo);
    let high = atm.at(stop_m);
    let start = atm.at(step.from_m);
    let air0_kg = (start.density_kgm3 * p.volume_m3 - model.total_mass_kg(0.0)).max(0.0);
    let flow = p.blower_max_flow_kgs;
    // Running minimum of the ambient temperature from h_lo up, on a 10 m table: with it the
    // superheat's share of the lift, s / T, never decreases with altitude.
    let t_table_dh = 10.0;
    let n_t = ((stop_m - h_lo) / t_table_dh).ceil() as usize + 1;
    let mut t_runmin = Vec::with_capacity(n_t);
    let mut tmin = f64::INFINITY;
    for i in 0..n_t {
        tmin = tmin.min(atm.at(h_lo + i as f64 * t_table_dh).temperature_k);
        t_runmin.push(tmin);
    }
    let t_min_k = tmin;
    let t_runmin_at = |h: f64| {
        let i = (((h - h_lo) / t_table_dh).floor().max(0.0) as usize).min(n_t - 1);
        t_runmin[i]
    };
    // Braking cap: backwards (downwards) from the highest stop, deceleration of a vehicle
    // moving up, with generous (cold) gases.
    let cold = Superheat::new(BRAKING_SUPERHEAT_K, BRAKING_SUPERHEAT_K);
    let brake_dh = 2.0;
    let n_brake = ((stop_m - h_lo) / brake_dh).ceil() as usize;
    let e_brake = model.energy_profile(stop_m, -brake_dh, n_brake, 0.0, &|h, w| {
        model.braking_decel(h, w, 1.0, step.dp_max_pa, cold)
    });
    let w_brake = |h: f64| {
        let x = (stop_m - h) / brake_dh;
        if x <= 0.0 {
            return 0.0;
        }
        let i = x.floor() as usize;
        if i >= n_brake {
            return f64::INFINITY;
        }
        let f = x - i as f64;
        (2.0 * (e_brake[i] * (1.0 - f) + e_brake[i + 1] * f)).sqrt()
    };

    // A(t, h, w): the largest upward acceleration over the air masses the budget allows,
    // every term replaced by a bound that does not decrease with altitude.
    let accel_bound = |t: f64, h: f64, w: f64| -> f64 {
        let s = superheat_at(t);
        let a = atm.at(h);
        let cap_kg = model.air_at_dp_kg(&low, step.dp_max_pa, s).max(0.0);
        let lo = (air0_kg - flow * t).max(0.0);
        let hi = (air0_kg + flow * t).min(cap_kg).max(lo);
        let t_he = if s.helium_k >= 0.0 {
            t_runmin_at(h)
        } else {
            low.temperature_k
        };
        let t_air = if s.air_k >= 0.0 {
            t_runmin_at(h)
        } else {
            low.temperature_k
        };
        let r = p.helium_gas_constant_jkgk / R_AIR_JKGK;
        // Candidates: the sampled range plus the kinks of the surrogates (where the ambient
        // lift meets the full cap, and where the smallest added mass switches form).
        let mut cands = model.air_candidates(&a, lo, hi, s);
        let r_he = p.helium_mass_kg * r;
        let kinks = [
            (low.density_kgm3 * p.volume_m3 - r_he * (1.0 + s.helium_k / t_he))
                / (1.0 + s.air_k / t_air),
            (high.density_kgm3 * p.volume_m3 - r_he * (1.0 + s.helium_k.min(0.0) / t_min_k))
                / (1.0 + s.air_k.min(0.0) / t_min_k),
        ];
        cands.extend(kinks.into_iter().filter(|m| *m > lo && *m < hi));
        cands
            .into_iter()
            .map(|m| {
                // Lift with the gases at ambient pressure (>= the full envelope's) ...
                let ambient_lift = p.helium_mass_kg * r * (1.0 + s.helium_k / t_he)
                    + m * s.air_k / t_air
                    - p.helium_mass_kg
                    - p.fixed_mass_kg();
                // ... and the full envelope's at the lowest altitude.
                let full_lift = low.density_kgm3 * p.volume_m3 - model.total_mass_kg(m);
                let lift = ambient_lift.min(full_lift);
                let g = if lift >= 0.0 {
                    low.gravity_mps2
                } else {
                    a.gravity_mps2
                };
                let v = model.gas_volume_m3(&a, m, s);
                let drag = if w >= 0.0 {
                    -model.drag_per_w2(&a, v) * w * w
                } else {
                    model.drag_per_w2(&low, model.gas_volume_m3(&low, m, s)) * w * w
                };
                let num = g * lift + drag;
                let inertia = if num >= 0.0 {
                    let amb = (p.helium_mass_kg * r * (1.0 + s.helium_k.min(0.0) / t_min_k))
                        + m * (1.0 + s.air_k.min(0.0) / t_min_k);
                    let rho_v = (high.density_kgm3 * p.volume_m3).min(amb);
                    model.total_mass_kg(m) + p.virtual_mass_coefficient * rho_v
                } else {
                    model.total_mass_kg(m)
                        + p.virtual_mass_coefficient * low.density_kgm3 * p.volume_m3
                };
                num / inertia
            })
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let rate = |t: f64, h: f64, w: f64| (w.min(w_brake(h)), accel_bound(t, h, w));
    let dt = CLIMB_STEP_S;
    let (mut t, mut h, mut w) = (0.0f64, step.from_m, 0.0f64);
    while t < MAX_TIME_S {
        let (a1, b1) = rate(t, h, w);
        let (a2, b2) = rate(t + 0.5 * dt, h + 0.5 * dt * a1, w + 0.5 * dt * b1);
        let (a3, b3) = rate(t + 0.5 * dt, h + 0.5 * dt * a2, w + 0.5 * dt * b2);
        let (a4, b4) = rate(t + dt, h + dt * a3, w + dt * b3);
        let h_next = h + dt / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
        let w_next = w + dt / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4);
        if h_next >= reach_m {
            return t + dt * (reach_m - h) / (h_next - h);
        }
        if w_next <= 0.0 && b1 <= 0.0 && t > air0_kg / flow + 10.0 {
            // At rest with no upward acceleration left and the ballonet empty: the target
            // cannot be reached.
            return f64::INFINITY;
        }
        t += dt;
        h = h_next;
        w = w_next;
    }
    f64::INFINITY
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descent_and_climb_bounds_are_finite_and_ordered() {
        let p = VehicleParams::default();
        let down = minimum_time_s(&p, &Step::exact(20_000.0, 10_000.0, 450.0));
        let up = minimum_time_s(&p, &Step::exact(10_000.0, 15_000.0, 450.0));
        // Descent at ~2-4 m/s over 10 km; climb at ~2-3 m/s over 5 km.
        assert!(down > 2_000.0 && down < 6_000.0, "{down}");
        assert!(up > 1_000.0 && up < 3_000.0, "{up}");
        // A wider working range can only be faster.
        assert!(minimum_time_s(&p, &Step::exact(20_000.0, 10_000.0, 500.0)) < down);
        // A tolerance band can only be faster.
        assert!(minimum_time_s(&p, &Step::one_percent(20_000.0, 10_000.0, 450.0)) < down);
        assert!(minimum_time_s(&p, &Step::one_percent(10_000.0, 15_000.0, 450.0)) < up);
        // Superheat costs heaviness on the way down and adds free lift on the way up.
        let hot = Superheat::new(2.0, 2.0);
        let step = Step::exact(20_000.0, 11_000.0, 450.0);
        assert!(minimum_time_with_superheat_s(&p, &step, hot) > minimum_time_s(&p, &step));
        let step = Step::exact(10_000.0, 15_000.0, 450.0);
        assert!(minimum_time_with_superheat_s(&p, &step, hot) < up);
        // Enough superheat leaves no heaviness at 10 km: the descent is impossible.
        let step = Step::exact(20_000.0, 10_000.0, 450.0);
        assert!(minimum_time_with_superheat_s(&p, &step, Superheat::new(4.0, 4.0)).is_infinite());
    }

    #[test]
    fn descent_bound_is_the_terminal_speed_integral_where_inertia_does_not_matter() {
        // Over a long descent, the bound is close to integral dh / w_terminal with the
        // heaviness at dp_max (the previous form of this bound) and never below it by much:
        // inertia and braking only add.
        let p = VehicleParams::default();
        let m = Vertical::new(&p);
        let (from, to) = (20_000.0, 12_000.0);
        let mut t_term = 0.0;
        let n = 4000;
        let dh = (from - to) / n as f64;
        for i in 0..n {
            let h = from - (i as f64 + 0.5) * dh;
            let a = m.atm.at(h);
            let s = Superheat::default();
            let air = m.air_at_dp_kg(&a, 450.0, s);
            let heavy = -m.lift_kg(&a, air, s);
            let w = (a.gravity_mps2 * heavy / m.drag_per_w2(&a, p.volume_m3)).sqrt();
            t_term += dh / w;
        }
        let b = minimum_time_s(&p, &Step::exact(from, to, 450.0));
        assert!(b > t_term && b < 1.02 * t_term, "{b} vs {t_term}");
    }

    #[test]
    fn drag_per_speed_squared_does_not_increase_with_altitude() {
        // The climb bound uses the drag at the current altitude as a bound that does not
        // decrease the acceleration bound with altitude (module doc).
        let p = VehicleParams::default();
        let m = Vertical::new(&p);
        for s in [
            Superheat::default(),
            Superheat::new(3.0, 3.0),
            Superheat::new(-3.0, -3.0),
        ] {
            for air in [0.0, 50.0, 150.0, 300.0, 450.0] {
                let mut prev = f64::INFINITY;
                for i in 0..=400 {
                    let h = 5_000.0 + 50.0 * i as f64;
                    let a = m.atm.at(h);
                    let c = m.drag_per_w2(&a, m.gas_volume_m3(&a, air, s));
                    assert!(c <= prev * (1.0 + 1e-12), "{air} kg at {h} m");
                    prev = c;
                }
            }
        }
    }

    #[test]
    fn climb_bound_charges_the_venting_rate() {
        // With a faster blower the ballonet empties sooner: the bound can only drop.
        let p = VehicleParams::default();
        let step = Step::one_percent(10_000.0, 15_000.0, 450.0);
        let slow = minimum_time_s(&p, &step);
        let fast = minimum_time_s(
            &VehicleParams {
                blower_max_flow_kgs: 2.0,
                ..p
            },
            &step,
        );
        assert!(fast < slow, "{fast} vs {slow}");
    }
}
