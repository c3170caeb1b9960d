//! Fault injection: hardware failures the simulator can stage on purpose, for testing the
//! autopilot's failsafes. Explicit configuration only, off by default: a `[[faults]]` table
//! per fault in the TOML configuration, or `--fault KIND@START_S[..END_S][:FLOW_KGS]`
//! (repeatable) on `balloon-sim run|link` and `balloon-sitl`. Without faults nothing here
//! changes a flight (no noise is drawn differently, no command altered).
//!
//! | kind | what the hardware does while active | argument |
//! |---|---|---|
//! | `gnss-loss` | the GNSS receiver has no fix: it holds its last fix and says NO_FIX (`HIL_GPS.fix_type` 1 on the link) | none |
//! | `blower-stuck` | the blower runs at `flow_kgs` (positive inflates) whatever it is commanded | `flow_kgs`, required |
//! | `blower-off` | the blower delivers nothing (stuck off) | none |
//! | `blower-reversed` | the blower runs against its command | none |
//! | `imu-loss` | the pod's IMU (accelerometer, gyro, magnetometer) sends nothing: `HIL_SENSOR` carries no IMU fields | none |
//!
//! A fault is active from `start_s` (inclusive) to `end_s` (exclusive; absent: to the end of
//! the run), in sim time. Blower faults act on what the blower is made to do (the model's
//! first-order lag and flow limit still apply, so the flow meter reads the faulty flow as
//! it would on hardware); the first active blower fault wins. The ground-station link loss
//! is not a simulator fault: a test stages it by stopping its own heartbeat.
//!
//! Known limitations: during a `gnss-loss` the truth message's latitude/longitude
//! (`HIL_STATE_QUATERNION`, display only) hold too, as they are the sensor model's; blower
//! faults change the blower only (no valve or sensor fault kinds yet).

use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, check};

/// Kinds of faults.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    GnssLoss,
    BlowerStuck,
    BlowerOff,
    BlowerReversed,
    ImuLoss,
}

impl FaultKind {
    pub const ALL: [Self; 5] = [
        Self::GnssLoss,
        Self::BlowerStuck,
        Self::BlowerOff,
        Self::BlowerReversed,
        Self::ImuLoss,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Self::GnssLoss => "gnss-loss",
            Self::BlowerStuck => "blower-stuck",
            Self::BlowerOff => "blower-off",
            Self::BlowerReversed => "blower-reversed",
            Self::ImuLoss => "imu-loss",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// One staged fault.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fault {
    pub kind: FaultKind,
    /// Sim time it begins, s.
    pub start_s: f64,
    /// Sim time it ends, s (absent: never).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end_s: Option<f64>,
    /// `blower-stuck`: the flow the blower runs at, kg/s (positive inflates).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flow_kgs: Option<f64>,
}

/// Latest start or end of a fault, s of sim time (115 days: longer than any run).
const MAX_TIME_S: f64 = 1.0e7;
/// Largest stuck flow, kg/s (the model clamps it to the blower's limit anyway).
const MAX_FLOW_KGS: f64 = 10.0;

impl Fault {
    /// Parses `KIND@START_S[..END_S][:FLOW_KGS]`, e.g. `gnss-loss@3000..3600`,
    /// `blower-stuck@2000:0.3`, `blower-off@100`; validated.
    pub fn parse(spec: &str) -> Result<Self, ConfigError> {
        let bad = |reason: String| ConfigError::Invalid {
            field: "--fault",
            reason,
        };
        let kinds = FaultKind::ALL.map(FaultKind::name).join(", ");
        let (kind, rest) = spec.split_once('@').ok_or_else(|| {
            bad(format!(
                "`{spec}`: expected KIND@START_S[..END_S][:FLOW_KGS], KIND one of {kinds}"
            ))
        })?;
        let kind = FaultKind::parse(kind)
            .ok_or_else(|| bad(format!("`{kind}` is not a fault kind: allowed {kinds}")))?;
        let (times, arg) = match rest.split_once(':') {
            Some((t, a)) => (t, Some(a)),
            None => (rest, None),
        };
        let (start, end) = match times.split_once("..") {
            Some((s, e)) => (s, Some(e)),
            None => (times, None),
        };
        let number = |what: &str, s: &str| {
            s.trim()
                .parse::<f64>()
                .map_err(|_| bad(format!("`{spec}`: {what} `{s}` is not a number")))
        };
        let fault = Self {
            kind,
            start_s: number("start", start)?,
            end_s: end.map(|e| number("end", e)).transpose()?,
            flow_kgs: arg.map(|a| number("flow", a)).transpose()?,
        };
        fault.validate()?;
        Ok(fault)
    }

    /// Ranges and arguments (the field names are the TOML keys).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field: &'static str, reason: String| ConfigError::Invalid { field, reason };
        check("faults.start_s", self.start_s, 0.0, MAX_TIME_S)?;
        if self.kind == FaultKind::GnssLoss && self.start_s <= 0.0 {
            return Err(bad(
                "faults.start_s",
                "a gnss-loss must start after 0 s: the vehicle needs one fix to start".into(),
            ));
        }
        if let Some(end) = self.end_s {
            check("faults.end_s", end, 0.0, MAX_TIME_S)?;
            if end <= self.start_s {
                return Err(bad(
                    "faults.end_s",
                    format!("{end} must be after start_s {}", self.start_s),
                ));
            }
        }
        match (self.kind, self.flow_kgs) {
            (FaultKind::BlowerStuck, Some(f)) => {
                check("faults.flow_kgs", f, -MAX_FLOW_KGS, MAX_FLOW_KGS)?
            }
            (FaultKind::BlowerStuck, None) => {
                return Err(bad(
                    "faults.flow_kgs",
                    "blower-stuck needs the flow it is stuck at (`:FLOW_KGS`)".into(),
                ));
            }
            (k, Some(_)) => {
                return Err(bad(
                    "faults.flow_kgs",
                    format!("{} takes no flow", k.name()),
                ));
            }
            (_, None) => {}
        }
        Ok(())
    }

    /// Active at sim time `t_s`.
    pub fn active(&self, t_s: f64) -> bool {
        t_s >= self.start_s && self.end_s.is_none_or(|e| t_s < e)
    }
}

/// What the blower is made to do at `t_s` when commanded `cmd_kgs` (the command itself
/// without an active blower fault).
pub fn blower_command(faults: &[Fault], t_s: f64, cmd_kgs: f64) -> f64 {
    let active = faults.iter().find(|f| {
        f.active(t_s)
            && matches!(
                f.kind,
                FaultKind::BlowerStuck | FaultKind::BlowerOff | FaultKind::BlowerReversed
            )
    });
    match active.map(|f| (f.kind, f.flow_kgs)) {
        Some((FaultKind::BlowerStuck, Some(flow))) => flow,
        Some((FaultKind::BlowerOff, _)) => 0.0,
        Some((FaultKind::BlowerReversed, _)) => -cmd_kgs,
        _ => cmd_kgs,
    }
}

/// The GNSS receiver has no fix at `t_s`.
pub fn gnss_lost(faults: &[Fault], t_s: f64) -> bool {
    faults
        .iter()
        .any(|f| f.kind == FaultKind::GnssLoss && f.active(t_s))
}

/// The pod's IMU sends nothing at `t_s`.
pub fn imu_lost(faults: &[Fault], t_s: f64) -> bool {
    faults
        .iter()
        .any(|f| f.kind == FaultKind::ImuLoss && f.active(t_s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_with_their_optional_parts() {
        assert_eq!(
            Fault::parse("gnss-loss@3000..3600").unwrap(),
            Fault {
                kind: FaultKind::GnssLoss,
                start_s: 3000.0,
                end_s: Some(3600.0),
                flow_kgs: None
            }
        );
        assert_eq!(
            Fault::parse("blower-stuck@2000:0.3").unwrap(),
            Fault {
                kind: FaultKind::BlowerStuck,
                start_s: 2000.0,
                end_s: None,
                flow_kgs: Some(0.3)
            }
        );
        let f = Fault::parse("blower-reversed@10..20").unwrap();
        assert_eq!((f.kind, f.end_s), (FaultKind::BlowerReversed, Some(20.0)));
    }

    #[test]
    fn bad_specs_are_refused_with_the_reason() {
        for (spec, says) in [
            ("gnss-loss", "expected KIND@START_S"),
            ("gps-loss@10", "not a fault kind: allowed gnss-loss"),
            ("blower-off@x", "start `x` is not a number"),
            ("blower-off@20..10", "must be after start_s"),
            ("blower-stuck@10", "needs the flow"),
            ("blower-off@10:0.2", "takes no flow"),
            ("blower-stuck@10:99", "out of range"),
            ("gnss-loss@0", "must start after 0 s"),
            ("blower-off@-5", "out of range"),
        ] {
            let e = Fault::parse(spec).unwrap_err().to_string();
            assert!(e.contains(says), "{spec}: {e}");
        }
    }

    #[test]
    fn faults_act_only_while_active() {
        let faults = [
            Fault::parse("blower-off@10..20").unwrap(),
            Fault::parse("blower-stuck@30:0.25").unwrap(),
            Fault::parse("blower-reversed@5..40").unwrap(),
            Fault::parse("gnss-loss@100..200").unwrap(),
        ];
        assert_eq!(blower_command(&faults, 0.0, 0.4), 0.4);
        assert_eq!(blower_command(&faults, 7.0, 0.4), -0.4);
        assert_eq!(
            blower_command(&faults, 10.0, 0.4),
            0.0,
            "the first active wins"
        );
        assert_eq!(blower_command(&faults, 20.0, 0.4), -0.4, "end is exclusive");
        assert_eq!(blower_command(&faults, 35.0, -0.4), 0.25);
        assert_eq!(blower_command(&[], 35.0, -0.4), -0.4);
        assert!(!gnss_lost(&faults, 99.9));
        assert!(gnss_lost(&faults, 100.0));
        assert!(!gnss_lost(&faults, 200.0));
        let imu = [Fault::parse("imu-loss@0..50").unwrap()];
        assert!(imu_lost(&imu, 0.0) && imu_lost(&imu, 49.9));
        assert!(!imu_lost(&imu, 50.0) && !imu_lost(&faults, 0.0));
    }
}
