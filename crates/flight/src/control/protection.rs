//! Envelope protection: the last stage between any controller (or a manual command) and
//! the blower. No command can bypass it.
//!
//! It runs at every sensor sample (not only at the control period), because near the
//! limit the pressure difference moves by tens of pascals per second at low altitude,
//! where one kilogram of ballonet air is ~60 Pa.
//!
//! The measured dp is first low-passed ([`LEVEL_TIME_CONSTANT_S`]) so that the sensor's
//! noise does not trip the rules (their margins and the law's working ceiling are set
//! from that noise: [`super::ceiling`]). The prediction of what dp will be if inflation
//! stops now:
//!
//! `dp_now = level + (e + u) tau_level`,
//! `dp_pred = dp_now + max(0, flow R T / V tau_blower - dP_amb/dt H) + max(0, u) H`
//!
//! with `e = flow R T / V - dP_amb/dt` the rise the blower and the ambient pressure
//! explain now (the measured flow unfiltered: the blower can add tens of Pa/s), `u` the
//! filtered rise rate minus `e` through the same filters (what neither explains: the
//! gases warming), `H` = [`LOOKAHEAD_S`]: the level corrected for its filter's lag, the
//! air still in the lagging blower net of the compression over the horizon (while the law
//! rides the ceiling on a descent its inflow only replaces what the compression takes),
//! and the unexplained rise extrapolated. The deflate rule uses `dp_now`.
//!
//! Rules, in order:
//! 1. `dp_now` at or above `limit - deflate_margin`, or a raw reading at or above the
//!    limit: deflate at full flow (`Deflate`).
//! 2. dp_pred at or above `limit - hold_margin`: no inflation, and the predicted excess
//!    let out over [`BLEED_TIME_S`] (`Hold`: the command is at most
//!    `-(dp_pred - threshold) / (R T / V) / BLEED_TIME_S`, 0 with an empty ballonet). A
//!    prediction just over the threshold (noise) refuses inflation and lets out next to
//!    nothing; a real transient (a climb that fills the envelope while the gases warm and
//!    the blower still delivers) is answered before `dp_now` reaches the deflate threshold,
//!    whatever the law asks. Until the 1000-run batch of issue 11 this rule only refused
//!    inflation, and 15 of 1000 dispersed runs peaked at 500.1-502.1 Pa at the end of the
//!    climb to 15 km: the law, seeing the ceiling near, asked -0.02 kg/s, so nothing held
//!    back the rise until `dp_now` reached 497 Pa, and the deflation came one blower lag late.
//! 3. The battery is low ([`LowBattery`]: its state of charge fell below `BAT_LOW_SOC` and
//!    has not yet risen [`LOW_BATTERY_HYSTERESIS`] above it): no inflation, the command is at
//!    most 0 (`LowBattery`). Inflating is what costs energy (the compression work); letting
//!    air out does not, so rules 1 and 2 still deflate. The battery's own cut-off stops
//!    the blower only at empty; this rule keeps the charge for the night's avionics.
//! 4. The ballonet is (estimated) empty and the command deflates: hold (`Empty`).
//! 5. The command exceeds the blower's limit: clamp (`Clamped`).
//!
//! A non-finite command becomes 0 (`Invalid`). The margins come from
//! [`super::ceiling::CeilingBudget`] (the sensor's bias and noise).

use serde::Serialize;

use super::ceiling::CeilingBudget;

/// Time constant of the low-pass on the measured dp, s.
pub const LEVEL_TIME_CONSTANT_S: f64 = 1.0;
/// Time constant of the filter on the dp rise rate, s.
pub const RATE_TIME_CONSTANT_S: f64 = 2.0;
/// Prediction horizon for the dp trend beyond the filter's lag, s.
pub const LOOKAHEAD_S: f64 = 2.0;
/// Time over which rule 2 lets out the predicted excess, s: about one blower lag, so that
/// an excess of ~25 Pa (half a kilogram of air at ~50 Pa/kg) asks the full rate, and the
/// pascal a noisy prediction may stray over the threshold asks ~0.02 kg/s for a sample.
pub const BLEED_TIME_S: f64 = 1.0;

/// How far above `BAT_LOW_SOC` the state of charge must climb before inflation is allowed
/// again: 5 % of capacity, about an hour of panel surplus at the default sizing, so that the
/// rule does not chatter around the threshold with the noise of the load.
pub const LOW_BATTERY_HYSTERESIS: f64 = 0.05;

/// The low-battery rule's state (rule 3): engaged below the threshold, released above the
/// threshold plus [`LOW_BATTERY_HYSTERESIS`]. Without a battery reading it keeps its state
/// (a reading that stops arriving does not release it). A threshold of 0 turns it off.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct LowBattery {
    pub engaged: bool,
}

impl LowBattery {
    /// Takes the latest state of charge ([0, 1], `None`: no reading) and the threshold;
    /// returns whether the rule is engaged.
    pub fn update(&mut self, soc: Option<f64>, threshold: f64) -> bool {
        if threshold.is_nan() || threshold <= 0.0 {
            self.engaged = false;
        } else if let Some(soc) = soc.filter(|s| s.is_finite()) {
            if soc < threshold {
                self.engaged = true;
            } else if soc > threshold + LOW_BATTERY_HYSTERESIS {
                self.engaged = false;
            }
        }
        self.engaged
    }
}

/// The linear part of the protection's dp filter: filtered level and rise rate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
struct DpFilter {
    level_pa: Option<f64>,
    rate_pa_s: f64,
    /// The explained rise rate (blower and ambient pressure) through the level's filter
    /// and then the rate's, so that it lags as `rate_pa_s` does, Pa/s.
    explained_level_pa_s: f64,
    explained_pa_s: f64,
}

impl DpFilter {
    fn step(&mut self, dp_pa: f64, dt_s: f64) {
        match self.level_pa {
            None => self.level_pa = Some(dp_pa),
            Some(last) if dt_s > 0.0 => {
                let level = last + (dt_s / LEVEL_TIME_CONSTANT_S).min(1.0) * (dp_pa - last);
                let k = (dt_s / RATE_TIME_CONSTANT_S).min(1.0);
                self.rate_pa_s += k * ((level - last) / dt_s - self.rate_pa_s);
                self.level_pa = Some(level);
            }
            Some(_) => {}
        }
    }

    fn step_explained(&mut self, rate_pa_s: f64, dt_s: f64) {
        self.explained_level_pa_s +=
            (dt_s / LEVEL_TIME_CONSTANT_S).min(1.0) * (rate_pa_s - self.explained_level_pa_s);
        self.explained_pa_s += (dt_s / RATE_TIME_CONSTANT_S).min(1.0)
            * (self.explained_level_pa_s - self.explained_pa_s);
    }

    /// The level corrected for its lag (signed): the present dp's estimate as the measured
    /// noise sees it.
    fn linear_now_pa(&self) -> f64 {
        self.level_pa.unwrap_or(0.0) + self.rate_pa_s * LEVEL_TIME_CONSTANT_S
    }

    /// The level plus the rate over the level filter's lag and the lookahead (signed): the
    /// prediction's response to the measured dp while the rise is not the blower's.
    fn linear_prediction_pa(&self) -> f64 {
        self.level_pa.unwrap_or(0.0) + self.rate_pa_s * (LEVEL_TIME_CONSTANT_S + LOOKAHEAD_S)
    }

    /// Root sum of squares of the impulse response of `out` at sample period `dt_s`: the
    /// output's standard deviation for unit white noise in.
    fn noise_gain(dt_s: f64, out: fn(&DpFilter) -> f64) -> f64 {
        let mut f = DpFilter {
            level_pa: Some(0.0),
            ..DpFilter::default()
        };
        let horizon = (20.0 * RATE_TIME_CONSTANT_S.max(LEVEL_TIME_CONSTANT_S) / dt_s).ceil();
        let mut sum = 0.0;
        for i in 0..(horizon as usize).max(1) {
            f.step(if i == 0 { 1.0 } else { 0.0 }, dt_s);
            sum += out(&f).powi(2);
        }
        sum.sqrt()
    }
}

/// Why protection changed a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ProtectionAction {
    None,
    /// Over the deflate threshold: forced full deflation.
    Deflate,
    /// Near the limit: inflation refused, the predicted excess let out.
    Hold,
    /// Battery low: inflation refused.
    LowBattery,
    /// Ballonet empty: deflation refused.
    Empty,
    /// Command beyond the blower's capacity.
    Clamped,
    /// Non-finite command replaced by 0.
    Invalid,
}

impl ProtectionAction {
    pub fn describe(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Deflate => "envelope pressure near limit: deflating",
            Self::Hold => "envelope pressure approaching limit: inflation held, excess let out",
            Self::LowBattery => "battery low: inflation refused",
            Self::Empty => "ballonet empty: deflation held",
            Self::Clamped => "blower command clamped to its limit",
            Self::Invalid => "invalid blower command replaced by 0",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EnvelopeProtection {
    pub limit_pa: f64,
    /// Inflation is refused when the predicted dp is within this of the limit, Pa.
    pub hold_margin_pa: f64,
    /// Full deflation when dp is within this of the limit, Pa.
    pub deflate_margin_pa: f64,
    pub max_flow_kgs: f64,
    /// Blower response time constant, s.
    pub blower_time_constant_s: f64,
    /// The low-battery rule (rule 3), updated by the caller ([`LowBattery::update`]).
    pub low_battery: LowBattery,
    filter: DpFilter,
    last: Prediction,
}

/// The parts of the last prediction, for logs and tests.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Prediction {
    /// Filtered dp, Pa.
    pub level_pa: f64,
    /// Filtered rise rate, Pa/s.
    pub rate_pa_s: f64,
    /// What the lagging blower still adds beyond the compression, Pa.
    pub in_pipe_pa: f64,
    /// Rise rate not explained by the blower and the ambient pressure, Pa/s.
    pub other_rate_pa_s: f64,
    /// The predicted dp, Pa.
    pub predicted_pa: f64,
}

impl EnvelopeProtection {
    /// Protection with the margins of the default [`CeilingBudget`].
    pub fn new(limit_pa: f64, max_flow_kgs: f64) -> Self {
        Self::with_budget(limit_pa, max_flow_kgs, &CeilingBudget::default())
    }

    pub fn with_budget(limit_pa: f64, max_flow_kgs: f64, budget: &CeilingBudget) -> Self {
        Self {
            limit_pa,
            hold_margin_pa: budget.hold_margin_pa(),
            deflate_margin_pa: budget.deflate_margin_pa(),
            max_flow_kgs,
            blower_time_constant_s: 2.0,
            low_battery: LowBattery::default(),
            filter: DpFilter::default(),
            last: Prediction::default(),
        }
    }

    /// Standard deviation of the filtered present dp (the deflate rule's input) for unit
    /// white noise per sample.
    pub fn level_noise_gain(sample_period_s: f64) -> f64 {
        DpFilter::noise_gain(sample_period_s, DpFilter::linear_now_pa)
    }

    /// Standard deviation of the prediction (its linear part) for unit white noise per
    /// sample.
    pub fn prediction_noise_gain(sample_period_s: f64) -> f64 {
        DpFilter::noise_gain(sample_period_s, DpFilter::linear_prediction_pa)
    }

    /// The linear parts of the present dp and of the prediction over a sequence of
    /// measured dp deviations (one per sample, from a filter at rest): what the deflate and
    /// the hold rules do with noise.
    pub fn linear_response_of(measured_pa: &[f64], sample_period_s: f64) -> Vec<(f64, f64)> {
        let mut f = DpFilter {
            level_pa: Some(0.0),
            ..DpFilter::default()
        };
        measured_pa
            .iter()
            .map(|&x| {
                f.step(x, sample_period_s);
                (f.linear_now_pa(), f.linear_prediction_pa())
            })
            .collect()
    }

    /// The parts of the last prediction.
    pub fn last_prediction(&self) -> Prediction {
        self.last
    }

    /// The filtered dp, Pa (None before the first sample).
    pub fn filtered_dp_pa(&self) -> Option<f64> {
        self.filter.level_pa
    }

    /// Filters one command. `dp_pa` measured, `air_kg` estimated, `flow_kgs` measured,
    /// `dp_per_kg_pa` the dp rise per kg of air (R T_air / V), `ambient_rate_pa_s` the rate
    /// of the ambient static pressure (positive while descending), `dt_s` since last call.
    #[allow(clippy::too_many_arguments)]
    pub fn apply(
        &mut self,
        cmd_kgs: f64,
        dp_pa: f64,
        air_kg: f64,
        flow_kgs: f64,
        dp_per_kg_pa: f64,
        ambient_rate_pa_s: f64,
        dt_s: f64,
    ) -> (f64, ProtectionAction) {
        if dp_pa.is_finite() {
            self.filter.step(dp_pa, dt_s);
        }
        let level = self.filter.level_pa.unwrap_or(dp_pa);
        let ambient = if ambient_rate_pa_s.is_finite() {
            ambient_rate_pa_s
        } else {
            0.0
        };
        let dp_per_kg = if dp_per_kg_pa.is_finite() {
            dp_per_kg_pa.max(0.0)
        } else {
            0.0
        };
        // The blower's share of the present rise (the measured flow, unfiltered: the
        // blower can add tens of Pa/s), and the rise it and the ambient pressure explain.
        let flow_rate_pa_s = if flow_kgs.is_finite() {
            flow_kgs.max(0.0) * dp_per_kg
        } else {
            0.0
        };
        let explained_pa_s = flow_rate_pa_s - ambient;
        self.filter.step_explained(explained_pa_s, dt_s);
        // What neither explains (the gases warming), lag-matched.
        let other_rate_pa_s = self.filter.rate_pa_s - self.filter.explained_pa_s;
        // The present dp: the level plus its lag, the explained part taken as it is now.
        let now_pa = level + (explained_pa_s + other_rate_pa_s) * LEVEL_TIME_CONSTANT_S;
        // What the blower and the ambient pressure will still add if inflation stops now:
        // the air in the lagging blower, minus the compression (plus the expansion of a
        // climb) over the horizon.
        let in_pipe_pa =
            (flow_rate_pa_s * self.blower_time_constant_s - ambient * LOOKAHEAD_S).max(0.0);
        let dp_pred = now_pa + in_pipe_pa + other_rate_pa_s.max(0.0) * LOOKAHEAD_S;
        self.last = Prediction {
            level_pa: level,
            rate_pa_s: self.filter.rate_pa_s,
            in_pipe_pa,
            other_rate_pa_s,
            predicted_pa: dp_pred,
        };
        // A raw reading at the limit is acted on at once, not after the filter's lag (riding
        // the working ceiling it is ~7 sigma of sensor noise away).
        if now_pa >= self.limit_pa - self.deflate_margin_pa || dp_pa >= self.limit_pa {
            return (-self.max_flow_kgs, ProtectionAction::Deflate);
        }
        if !cmd_kgs.is_finite() {
            return (0.0, ProtectionAction::Invalid);
        }
        let hold_at_pa = self.limit_pa - self.hold_margin_pa;
        if dp_pred >= hold_at_pa {
            let bleed_kgs = if air_kg > 0.0 && dp_per_kg > 0.0 {
                ((dp_pred - hold_at_pa) / (dp_per_kg * BLEED_TIME_S)).min(self.max_flow_kgs)
            } else {
                0.0
            };
            if cmd_kgs > -bleed_kgs {
                return (-bleed_kgs, ProtectionAction::Hold);
            }
        }
        if self.low_battery.engaged && cmd_kgs > 0.0 {
            return (0.0, ProtectionAction::LowBattery);
        }
        if cmd_kgs < 0.0 && air_kg <= 0.0 {
            return (0.0, ProtectionAction::Empty);
        }
        if cmd_kgs.abs() > self.max_flow_kgs {
            return (
                cmd_kgs.clamp(-self.max_flow_kgs, self.max_flow_kgs),
                ProtectionAction::Clamped,
            );
        }
        (cmd_kgs, ProtectionAction::None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn low_battery_refuses_inflation_with_hysteresis_and_still_deflates() {
        let mut p = EnvelopeProtection::new(500.0, 0.5);
        let apply = |p: &mut EnvelopeProtection, cmd: f64, dp: f64| {
            p.apply(cmd, dp, 100.0, 0.0, 50.0, 0.0, 0.1)
        };
        let thr = 0.15;
        // Above the threshold: inflation as asked.
        assert!(!p.low_battery.update(Some(0.30), thr));
        assert_eq!(apply(&mut p, 0.2, 200.0), (0.2, ProtectionAction::None));
        // Below: refused; deflation still allowed.
        assert!(p.low_battery.update(Some(0.149), thr));
        assert_eq!(
            apply(&mut p, 0.2, 200.0),
            (0.0, ProtectionAction::LowBattery)
        );
        assert_eq!(apply(&mut p, -0.2, 200.0), (-0.2, ProtectionAction::None));
        // Recharging: still refused up to threshold + hysteresis, then released.
        for soc in [0.16, 0.18, 0.199, 0.2] {
            assert!(p.low_battery.update(Some(soc), thr), "{soc}");
        }
        assert!(!p.low_battery.update(Some(0.2001), thr));
        assert_eq!(apply(&mut p, 0.2, 200.0), (0.2, ProtectionAction::None));
        // Between the two thresholds from above: not engaged (the band keeps the state).
        assert!(!p.low_battery.update(Some(0.17), thr));
        // No reading keeps the state; a threshold of 0 turns the rule off.
        assert!(p.low_battery.update(Some(0.1), thr));
        assert!(p.low_battery.update(None, thr));
        assert!(p.low_battery.update(Some(f64::NAN), thr));
        assert!(!p.low_battery.update(Some(0.1), 0.0));
        // Near the limit the envelope rules come first: deflate whatever the battery says.
        p.low_battery.update(Some(0.0), thr);
        let mut q = p;
        let (cmd, action) = q.apply(0.2, 500.0, 100.0, 0.0, 50.0, 0.0, 0.1);
        assert!(
            cmd < 0.0 && action != ProtectionAction::LowBattery,
            "{cmd} {action:?}"
        );
    }

    /// Deterministic standard normal samples (xorshift + Box-Muller): no rand in the core.
    struct Noise(u64);
    impl Noise {
        fn uniform(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        fn normal(&mut self) -> f64 {
            let (u, v) = (self.uniform(), self.uniform());
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        }
    }

    fn hold_threshold(p: &EnvelopeProtection) -> f64 {
        p.limit_pa - p.hold_margin_pa
    }

    #[test]
    fn margins_come_from_the_budget() {
        let b = CeilingBudget::default();
        let p = EnvelopeProtection::new(500.0, 0.5);
        assert_eq!(p.deflate_margin_pa, b.deflate_margin_pa());
        assert_eq!(p.hold_margin_pa, b.hold_margin_pa());
        assert!(p.hold_margin_pa >= p.deflate_margin_pa);
    }

    #[test]
    fn passes_ordinary_commands() {
        let mut p = EnvelopeProtection::new(500.0, 0.5);
        assert_eq!(
            p.apply(0.2, 200.0, 50.0, 0.0, 50.0, 0.0, 0.1),
            (0.2, ProtectionAction::None)
        );
    }

    #[test]
    fn deflates_near_the_limit_whatever_is_asked() {
        let mut p = EnvelopeProtection::new(500.0, 0.5);
        assert_eq!(
            p.apply(0.5, 499.0, 50.0, 0.0, 50.0, 0.0, 0.1),
            (-0.5, ProtectionAction::Deflate)
        );
        assert_eq!(
            p.apply(f64::NAN, 499.5, 50.0, 0.0, 50.0, 0.0, 0.1),
            (-0.5, ProtectionAction::Deflate)
        );
        // A raw reading at the limit deflates at once.
        let mut r = EnvelopeProtection::new(500.0, 0.5);
        r.apply(0.0, 480.0, 50.0, 0.0, 50.0, 0.0, 0.1);
        assert_eq!(
            r.apply(0.5, 500.0, 50.0, 0.0, 50.0, 0.0, 0.1),
            (-0.5, ProtectionAction::Deflate)
        );
        // Below it the level is filtered: a step from 480 to 499 deflates within 2.5 s.
        let mut q = EnvelopeProtection::new(500.0, 0.5);
        q.apply(0.0, 480.0, 50.0, 0.0, 50.0, 0.0, 0.1);
        let first = (1..=40).find(|_| {
            q.apply(0.0, 499.0, 50.0, 0.0, 50.0, 0.0, 0.1).1 == ProtectionAction::Deflate
        });
        assert!(first.is_some_and(|k| k <= 25), "{first:?}");
    }

    #[test]
    fn holds_inflation_when_the_pipe_or_the_trend_approaches_the_limit() {
        let h = hold_threshold(&EnvelopeProtection::new(500.0, 0.5));
        // Steady dp 15 Pa under the hold threshold for 10 s with `flow` measured and the
        // ambient pressure rising at `ambient`; then the action on an inflation command.
        let steady = |flow: f64, ambient: f64| {
            let mut p = EnvelopeProtection::new(500.0, 0.5);
            for _ in 0..100 {
                p.apply(0.0, h - 15.0, 50.0, flow, 50.0, ambient, 0.1);
            }
            p.apply(0.3, h - 15.0, 50.0, flow, 50.0, ambient, 0.1)
        };
        // 0.2 kg/s still flowing through a 2 s blower at 50 Pa/kg: 20 Pa in the pipe.
        // Held, and the ~5 Pa of predicted excess let out (~0.1 kg/s).
        let (cmd, action) = steady(0.2, 0.0);
        assert_eq!(action, ProtectionAction::Hold);
        assert!((-0.15..-0.05).contains(&cmd), "{cmd}");
        // Without flow in the pipe the same dp is accepted.
        assert_eq!(steady(0.0, 0.0).1, ProtectionAction::None);
        // Descending, the same flow only replaces what the compression takes (10 Pa/s):
        // accepted.
        assert_eq!(steady(0.2, 10.0).1, ProtectionAction::None);
        // Climbing full with the blower off, the ambient pressure falling at 10 Pa/s
        // raises dp by 20 Pa over the horizon: held.
        let (cmd, action) = steady(0.0, -10.0);
        assert_eq!(action, ProtectionAction::Hold);
        assert!((-0.15..-0.05).contains(&cmd), "{cmd}");
        // A rising trend also holds: 10 Pa/s, 2.5 s ahead.
        let mut r = EnvelopeProtection::new(500.0, 0.5);
        let mut dp = h - 60.0;
        let mut held = None;
        for k in 0..100 {
            dp += 1.0; // 10 Pa/s at 0.1 s
            if r.apply(0.3, dp, 50.0, 0.0, 50.0, 0.0, 0.1).1 == ProtectionAction::Hold {
                held = Some(k);
                break;
            }
        }
        let k = held.expect("held");
        // Held at least ~1 s before the raw dp reaches the threshold.
        assert!(
            h - (h - 60.0 + f64::from(k + 1)) > 10.0,
            "held at sample {k}"
        );
        // Deflation is still allowed there.
        assert_eq!(
            r.apply(-0.3, dp, 50.0, 0.0, 50.0, 0.0, 0.1).1,
            ProtectionAction::None
        );
    }

    /// Regression (issue 11's 1000-run batch): the climb to 15 km filled the envelope at
    /// 2.5 m/s with the gases warming by ~0.1 K/s and the blower still delivering; the law
    /// asked a small deflation, so the hold rule (which only refused inflation) let the
    /// rise run on until the deflate rule, one blower lag too late (502 Pa).
    #[test]
    fn a_predicted_excess_is_let_out_whatever_the_law_asks() {
        let h = hold_threshold(&EnvelopeProtection::new(500.0, 0.5));
        // dp 30 Pa under the threshold and rising at 20 Pa/s, 0.3 kg/s still in the pipe,
        // the ambient pressure falling at 5 Pa/s (a full climb).
        let rising = |cmd: f64| {
            let mut p = EnvelopeProtection::new(500.0, 0.5);
            let mut dp = h - 30.0 - 20.0 * 3.0;
            let mut out = (0.0, ProtectionAction::None);
            for _ in 0..30 {
                dp += 2.0;
                out = p.apply(cmd, dp, 150.0, 0.3, 48.0, -5.0, 0.1);
            }
            (out, p.last_prediction())
        };
        let ((cmd, action), pred) = rising(-0.02);
        // The pipe alone (0.3 kg/s x 2 s x 48 Pa/kg + 5 Pa/s x 2 s) puts it ~10 Pa over.
        assert!(pred.predicted_pa > h + 8.0, "{pred:?}");
        assert_eq!(action, ProtectionAction::Hold);
        // The excess over BLEED_TIME_S: ten times the law's -0.02 kg/s.
        let want = ((pred.predicted_pa - h) / (48.0 * BLEED_TIME_S)).min(0.5);
        assert_eq!(cmd, -want);
        assert!(cmd <= -0.15, "{cmd}");
        // An inflation command gets the same; a deeper deflation than the bleed passes.
        assert_eq!(rising(0.3).0.0, cmd);
        assert_eq!(rising(-0.5).0, (-0.5, ProtectionAction::None));
        // Just over the threshold the bleed is next to nothing.
        let mut q = EnvelopeProtection::new(500.0, 0.5);
        for _ in 0..200 {
            q.apply(0.0, h - 2.0, 150.0, 0.0, 48.0, -1.5, 0.1);
        }
        let (c, a) = q.apply(0.1, h - 2.0, 150.0, 0.0, 48.0, -1.5, 0.1);
        let over = q.last_prediction().predicted_pa - h;
        assert!(over > 0.0 && over < 2.0, "{over}");
        assert_eq!(a, ProtectionAction::Hold);
        assert!(c > -0.05 && c <= 0.0, "{c}");
        // With an empty ballonet there is nothing to let out: 0.
        let mut e = EnvelopeProtection::new(500.0, 0.5);
        for _ in 0..200 {
            e.apply(0.0, h - 2.0, 0.0, 0.0, 48.0, -1.5, 0.1);
        }
        assert_eq!(
            e.apply(0.1, h - 2.0, 0.0, 0.0, 48.0, -1.5, 0.1),
            (0.0, ProtectionAction::Hold)
        );
    }

    #[test]
    fn a_noisy_ride_at_the_working_ceiling_trips_nothing() {
        // The law rides the ceiling on a descent (its inflow, 0.04 kg/s, replaces what the
        // compression takes, 2 Pa/s); the sensor adds the budget's noise. 10^5 samples
        // (~3 h at 10 Hz): neither Hold nor Deflate.
        let b = CeilingBudget::default();
        let mut p = EnvelopeProtection::new(500.0, 0.5);
        let ceiling = b.static_ceiling_pa(&crate::vehicle::VehicleParams::default(), 4.0);
        let mut n = Noise(0x9e37_79b9_7f4a_7c15);
        for k in 0..100_100 {
            let dp = ceiling + b.dp_noise_sigma_pa * n.normal();
            let (_, a) = p.apply(0.04, dp, 300.0, 0.04, 50.0, 2.0, b.sample_period_s);
            // The first 10 s: the filters start from rest.
            assert!(
                k < 100 || !matches!(a, ProtectionAction::Hold | ProtectionAction::Deflate),
                "{a:?} at {dp}"
            );
        }
    }

    #[test]
    fn noise_gains_match_the_filter_on_white_noise() {
        let dt = 0.1;
        let (g_level, g_pred) = (
            EnvelopeProtection::level_noise_gain(dt),
            EnvelopeProtection::prediction_noise_gain(dt),
        );
        // The level alone would be sqrt(dt / (2 tau - dt)) = 0.229 (first-order filter at
        // 0.1 s / 1 s); its lag correction adds the rate's noise.
        assert!(g_level > (dt / (2.0 * LEVEL_TIME_CONSTANT_S - dt)).sqrt());
        let mut f = DpFilter::default();
        let mut n = Noise(12345);
        let (mut s1, mut s2, mut p1, mut p2, mut count) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for i in 0..400_000 {
            f.step(n.normal(), dt);
            if i > 1_000 {
                let (l, q) = (f.linear_now_pa(), f.linear_prediction_pa());
                s1 += l;
                s2 += l * l;
                p1 += q;
                p2 += q * q;
                count += 1.0;
            }
        }
        let sd = |a: f64, b: f64| (b / count - (a / count).powi(2)).sqrt();
        assert!(
            (sd(s1, s2) / g_level - 1.0).abs() < 0.03,
            "{} {g_level}",
            sd(s1, s2)
        );
        assert!(
            (sd(p1, p2) / g_pred - 1.0).abs() < 0.03,
            "{} {g_pred}",
            sd(p1, p2)
        );
    }

    #[test]
    fn no_deflation_of_an_empty_ballonet_and_clamping() {
        let mut p = EnvelopeProtection::new(500.0, 0.5);
        assert_eq!(
            p.apply(-0.2, 100.0, 0.0, 0.0, 50.0, 0.0, 0.1),
            (0.0, ProtectionAction::Empty)
        );
        assert_eq!(
            p.apply(2.0, 100.0, 10.0, 0.0, 50.0, 0.0, 0.1),
            (0.5, ProtectionAction::Clamped)
        );
        assert_eq!(
            p.apply(f64::INFINITY, 100.0, 10.0, 0.0, 50.0, 0.0, 0.1),
            (0.0, ProtectionAction::Invalid)
        );
    }
}
