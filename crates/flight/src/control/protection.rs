//! Envelope protection: the last stage between any controller (or a manual command) and
//! the blower. No command can bypass it.
//!
//! It runs at every sensor sample (not only at the control period), because near the
//! limit the pressure difference moves by tens of pascals per second at low altitude,
//! where one kilogram of ballonet air is ~60 Pa.
//!
//! The prediction `dp_pred` adds to the measured dp what the air still flowing through the
//! lagging blower will add (`max(flow, 0) x tau_blower x R T / V`) and the filtered dp
//! trend over `lookahead_s` (thermal effects).
//!
//! Rules, in order:
//! 1. dp at or above `limit - deflate_margin`: deflate at full flow (`Deflate`).
//! 2. dp_pred at or above `limit - hold_margin` and the command inflates: hold (`Hold`).
//! 3. The ballonet is (estimated) empty and the command deflates: hold (`Empty`).
//! 4. The command exceeds the blower's limit: clamp (`Clamped`).
//!
//! A non-finite command becomes 0 (`Invalid`).

use serde::Serialize;

/// Why protection changed a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ProtectionAction {
    None,
    /// Over the deflate threshold: forced full deflation.
    Deflate,
    /// Near the limit: inflation refused.
    Hold,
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
            Self::Hold => "envelope pressure approaching limit: inflation held",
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
    /// Prediction horizon for the dp trend, s (covers the blower's lag).
    pub lookahead_s: f64,
    pub max_flow_kgs: f64,
    /// Blower response time constant, s.
    pub blower_time_constant_s: f64,
    last_dp_pa: Option<f64>,
    rate_pa_s: f64,
}

impl EnvelopeProtection {
    pub fn new(limit_pa: f64, max_flow_kgs: f64) -> Self {
        Self {
            limit_pa,
            hold_margin_pa: 30.0,
            deflate_margin_pa: 15.0,
            lookahead_s: 2.0,
            max_flow_kgs,
            blower_time_constant_s: 2.0,
            last_dp_pa: None,
            rate_pa_s: 0.0,
        }
    }

    /// Filters one command. `dp_pa` measured, `air_kg` estimated, `flow_kgs` measured,
    /// `dp_per_kg_pa` the dp rise per kg of air (R T_air / V), `dt_s` since last call.
    pub fn apply(
        &mut self,
        cmd_kgs: f64,
        dp_pa: f64,
        air_kg: f64,
        flow_kgs: f64,
        dp_per_kg_pa: f64,
        dt_s: f64,
    ) -> (f64, ProtectionAction) {
        if let Some(last) = self.last_dp_pa
            && dt_s > 0.0
            && dp_pa.is_finite()
        {
            // First-order filter of the trend, 1 s time constant.
            let k = dt_s.min(1.0);
            self.rate_pa_s += k * ((dp_pa - last) / dt_s - self.rate_pa_s);
        }
        if dp_pa.is_finite() {
            self.last_dp_pa = Some(dp_pa);
        }
        let in_pipe_pa = if flow_kgs.is_finite() && dp_per_kg_pa.is_finite() {
            flow_kgs.max(0.0) * self.blower_time_constant_s * dp_per_kg_pa.max(0.0)
        } else {
            0.0
        };
        let dp_pred = dp_pa + in_pipe_pa + self.rate_pa_s.max(0.0) * self.lookahead_s;
        if dp_pa >= self.limit_pa - self.deflate_margin_pa {
            return (-self.max_flow_kgs, ProtectionAction::Deflate);
        }
        if !cmd_kgs.is_finite() {
            return (0.0, ProtectionAction::Invalid);
        }
        if cmd_kgs > 0.0 && dp_pred >= self.limit_pa - self.hold_margin_pa {
            return (0.0, ProtectionAction::Hold);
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
    fn passes_ordinary_commands() {
        let mut p = EnvelopeProtection::new(500.0, 0.5);
        assert_eq!(
            p.apply(0.2, 200.0, 50.0, 0.0, 50.0, 1.0),
            (0.2, ProtectionAction::None)
        );
    }

    #[test]
    fn deflates_near_the_limit_whatever_is_asked() {
        let mut p = EnvelopeProtection::new(500.0, 0.5);
        assert_eq!(
            p.apply(0.5, 490.0, 50.0, 0.0, 50.0, 1.0),
            (-0.5, ProtectionAction::Deflate)
        );
        assert_eq!(
            p.apply(f64::NAN, 495.0, 50.0, 0.0, 50.0, 1.0),
            (-0.5, ProtectionAction::Deflate)
        );
    }

    #[test]
    fn holds_inflation_when_the_trend_approaches_the_limit() {
        let mut p = EnvelopeProtection::new(500.0, 0.5);
        // 0.2 kg/s still flowing through a 2 s blower at 50 Pa/kg: 20 Pa in the pipe.
        assert_eq!(
            p.apply(0.3, 455.0, 50.0, 0.2, 50.0, 1.0),
            (0.0, ProtectionAction::Hold)
        );
        // Without flow in the pipe the same dp is accepted.
        let mut q = EnvelopeProtection::new(500.0, 0.5);
        assert_eq!(
            q.apply(0.3, 455.0, 50.0, 0.0, 50.0, 1.0).1,
            ProtectionAction::None
        );
        // A rising trend also holds: 10 Pa/s for 2 s from 440 -> 460 + 20 >= 470.
        let mut r = EnvelopeProtection::new(500.0, 0.5);
        r.apply(0.0, 430.0, 50.0, 0.0, 50.0, 1.0);
        assert_eq!(
            r.apply(0.3, 440.0, 50.0, 0.0, 50.0, 1.0).1,
            ProtectionAction::None
        );
        assert_eq!(
            r.apply(0.3, 450.0, 50.0, 0.0, 50.0, 1.0),
            (0.0, ProtectionAction::Hold)
        );
        // Deflation is still allowed there.
        assert_eq!(
            r.apply(-0.3, 460.0, 50.0, 0.0, 50.0, 1.0).1,
            ProtectionAction::None
        );
    }

    #[test]
    fn no_deflation_of_an_empty_ballonet_and_clamping() {
        let mut p = EnvelopeProtection::new(500.0, 0.5);
        assert_eq!(
            p.apply(-0.2, 100.0, 0.0, 0.0, 50.0, 1.0),
            (0.0, ProtectionAction::Empty)
        );
        assert_eq!(
            p.apply(2.0, 100.0, 10.0, 0.0, 50.0, 1.0),
            (0.5, ProtectionAction::Clamped)
        );
        assert_eq!(
            p.apply(f64::INFINITY, 100.0, 10.0, 0.0, 50.0, 1.0),
            (0.0, ProtectionAction::Invalid)
        );
    }
}
