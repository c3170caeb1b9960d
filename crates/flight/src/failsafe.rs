//! Failsafes: the pure decisions of when a failure begins and ends, and what the vehicle
//! does about it. Time is always an argument; the autopilot core ([`crate::autopilot`])
//! owns one [`Failsafes`] and carries out the actions (mode, target, blower).
//!
//! | failsafe | trigger | action parameter | other parameters |
//! |---|---|---|---|
//! | ground-station link | no ground-station HEARTBEAT for `FS_GCS_TIMEOUT` s of wall time, after at least one was heard | `FS_GCS_ACT` ([`FailsafeAction`], default continue) | `FS_SAFE_ALT` |
//! | GNSS | the latest 3-D fix older than `FS_GNSS_TIMEOUT` s of flight time, or the receiver reports no 3-D fix | `FS_GNSS_ACT` ([`FailsafeAction`], default continue; always flown on the barometer) | `FS_SAFE_ALT` |
//! | blower | measured flow differs from the expected flow (the command through the blower's lag) by more than `FS_BLOW_THR` for `FS_BLOW_TIME` s | `FS_BLOW_ACT` ([`BlowerAction`], default report) | |
//! | sensor link | no sensor set for the link timeout, or [`crate::sensor_check::FAILSAFE_REJECTIONS`] rejected samples in a row | none: the blower stops (nothing else can be done without sensors) | |
//!
//! Rules:
//! - **Ground-station link.** Wall-clock time, not flight time: a ground station sends its
//!   heartbeat at 1 Hz of wall time whatever the simulation speed, so a timeout in flight
//!   time would fire in milliseconds of a fast lockstep run. The failsafe is armed by the
//!   first heartbeat heard: a vehicle that never heard a ground station (SITL without one,
//!   a balloon flying a preloaded mission) is not in it. Regained on the next heartbeat;
//!   the vehicle stays in the mode the action chose (the operator resumes the mission), as
//!   PX4 does.
//! - **GNSS.** The estimator decides each sample whether the GNSS fix is usable (its age
//!   against `FS_GNSS_TIMEOUT`, [`crate::estimator`]) and flies on the barometer with the
//!   offset it learnt while GNSS was good; this module turns that into the failsafe's
//!   events and action. The mission continues on the barometer unless `FS_GNSS_ACT` says
//!   otherwise.
//! - **Blower.** The expected flow is the previous command through a first-order lag of
//!   the blower's time constant (`BLOW_TAU`), as the hardware follows it. A mismatch is
//!   classified ([`BlowerFault`]) when it has persisted. No flow while deflating an
//!   (estimated) nearly empty ballonet ([`BLOWER_EMPTY_MARGIN_KG`]) is not judged: the
//!   blower cannot pull air out of an empty ballonet, and that is not a failure (an inflow
//!   then is one). Cleared after the flow has
//!   agreed with the expectation for `FS_BLOW_TIME` s again, unless the action stopped the
//!   blower: then the failure is latched (a stopped blower cannot show that it works) until
//!   the operator writes `FS_BLOW_ACT` (any value: an acknowledgement).
//! - **Actions** ([`FailsafeAction`]) are taken once, when the failure begins, and only in
//!   flight (armed and released); the operator can override them at once.
//!
//! Known limitations:
//! - A blower stuck at a flow close to the command (within `FS_BLOW_THR`) is not detected.
//! - The classification is what the mismatch looks like when the failure is declared: a
//!   blower stuck inflating while the controller already turned to deflating against it
//!   reads as reversed; the history that would tell them apart is not kept.
//! - Termination (code 3) is offered for the ground-station link only (`FS_GCS_ACT`): the
//!   "terminate after a timeout" rule is `FS_GCS_TIMEOUT` itself (set it long, hours, when
//!   the action is 3). Losing GNSS is not a reason to cut a pod down (`FS_GNSS_ACT` <= 2).

use serde::Serialize;

/// Estimated ballonet air below which a deflating command is not judged, kg: the blower
/// delivers nothing from an empty ballonet, and the estimate of a slack ballonet is the
/// flow meter's integral, which drifts by a few kg over a flight.
pub const BLOWER_EMPTY_MARGIN_KG: f64 = 5.0;

/// What the vehicle does when the ground-station link or the GNSS is lost. The codes are
/// the parameter values (`FS_GCS_ACT`, `FS_GNSS_ACT`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FailsafeAction {
    /// 0: keep flying what it flies (the mission), as long-duration balloons do.
    Continue,
    /// 1: ALTHOLD at the altitude it has when the failure begins.
    Hold,
    /// 2: ALTHOLD at `FS_SAFE_ALT` if above it (a descent), else at the current altitude.
    Descend,
    /// 3: flight termination ([`crate::autopilot::Autopilot::terminate`]): the pod is cut
    /// away. Ground-station link only.
    Terminate,
}

impl FailsafeAction {
    /// The highest parameter code (`FS_GCS_ACT`).
    pub const MAX_CODE: u8 = 3;
    /// The highest code for the GNSS failsafe (`FS_GNSS_ACT`): no termination.
    pub const MAX_GNSS_CODE: u8 = 2;

    pub fn code(self) -> u8 {
        match self {
            Self::Continue => 0,
            Self::Hold => 1,
            Self::Descend => 2,
            Self::Terminate => 3,
        }
    }

    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Self::Continue),
            1 => Some(Self::Hold),
            2 => Some(Self::Descend),
            3 => Some(Self::Terminate),
            _ => None,
        }
    }
}

/// What the vehicle does when the blower fails (`FS_BLOW_ACT`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BlowerAction {
    /// 0: report (STATUSTEXT, SYS_STATUS) and keep commanding.
    Report,
    /// 1: report and command 0 (a reversed blower driven harder only makes it worse); latched.
    Stop,
}

impl BlowerAction {
    pub const MAX_CODE: u8 = 1;

    pub fn code(self) -> u8 {
        match self {
            Self::Report => 0,
            Self::Stop => 1,
        }
    }

    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Self::Report),
            1 => Some(Self::Stop),
            _ => None,
        }
    }
}

/// The failsafe parameters (SI).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FailsafeConfig {
    pub gcs_action: FailsafeAction,
    /// Ground-station silence that is a lost link, s of wall time.
    pub gcs_timeout_s: f64,
    /// Altitude of the descend action, m AMSL.
    pub safe_altitude_m: f64,
    pub gnss_action: FailsafeAction,
    /// Age of the latest GNSS fix beyond which GNSS is lost, s of flight time.
    pub gnss_timeout_s: f64,
    pub blower_action: BlowerAction,
    /// Largest |measured - expected| blower flow that is not a failure, kg/s.
    pub blower_threshold_kgs: f64,
    /// How long a mismatch must last to be a failure (and agreement to clear it), s.
    pub blower_time_s: f64,
}

impl Default for FailsafeConfig {
    fn default() -> Self {
        Self {
            gcs_action: FailsafeAction::Continue,
            // PX4's COM_DL_LOSS_T default.
            gcs_timeout_s: 10.0,
            safe_altitude_m: 10_000.0,
            gnss_action: FailsafeAction::Continue,
            // 20 samples at the simulator's 10 Hz; a flight receiver reports at 1-10 Hz.
            gnss_timeout_s: 2.0,
            blower_action: BlowerAction::Report,
            // 10 % of the 0.5 kg/s blower, 17 sigma of the flow meter's 0.003 kg/s noise.
            blower_threshold_kgs: 0.05,
            // 2.5 blower time constants (2 s): a healthy blower has followed by then.
            blower_time_s: 5.0,
        }
    }
}

/// How the blower disagrees with its command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BlowerFault {
    /// Commanded, but no flow.
    StuckOff,
    /// Flow, but not commanded.
    StuckOn,
    /// Flow against the command.
    Reversed,
    /// Flow in the right direction, but not the commanded amount.
    WrongFlow,
}

impl BlowerFault {
    /// Classifies a mismatch of `measured` against `expected` (kg/s) at `threshold`.
    pub fn classify(expected_kgs: f64, measured_kgs: f64, threshold_kgs: f64) -> Self {
        let commanded = expected_kgs.abs() >= threshold_kgs;
        let flowing = measured_kgs.abs() >= threshold_kgs;
        match (commanded, flowing) {
            (true, false) => Self::StuckOff,
            (false, true) => Self::StuckOn,
            (true, true) if expected_kgs.signum() != measured_kgs.signum() => Self::Reversed,
            _ => Self::WrongFlow,
        }
    }

    pub fn describe(self) -> &'static str {
        match self {
            Self::StuckOff => "no flow",
            Self::StuckOn => "flow without command",
            Self::Reversed => "flow reversed",
            Self::WrongFlow => "flow differs from command",
        }
    }
}

/// A change of a failsafe's state, for the autopilot to act on and report.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Transition {
    GcsLost {
        silent_s: f64,
    },
    GcsRegained,
    GnssLost,
    GnssRegained,
    BlowerFailed {
        fault: BlowerFault,
        expected_kgs: f64,
        measured_kgs: f64,
    },
    BlowerRecovered,
}

/// What the blower monitor is given at one sensor sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlowerSample {
    /// Flight time, s.
    pub time_s: f64,
    /// Since the previous sample, s.
    pub dt_s: f64,
    /// The command held since the previous sample (what the blower was told), kg/s.
    pub held_cmd_kgs: f64,
    /// The flow meter, kg/s.
    pub measured_kgs: f64,
    /// Estimated ballonet air, kg.
    pub air_kg: f64,
    /// The blower's time constant (`BLOW_TAU`), s.
    pub time_constant_s: f64,
}

/// The failsafes' states.
#[derive(Debug, Clone, Default)]
pub struct Failsafes {
    /// Wall time of the last ground-station heartbeat, s (None: never heard).
    gcs_heard_s: Option<f64>,
    gcs_lost: bool,
    gnss_lost: bool,
    /// The blower flow expected now (the commands through the lag), kg/s.
    blower_expected_kgs: f64,
    /// Since when the flow disagrees / agrees (flight time), s.
    blower_bad_since_s: Option<f64>,
    blower_good_since_s: Option<f64>,
    blower_fault: Option<BlowerFault>,
    blower_latched: bool,
}

impl Failsafes {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn gcs_lost(&self) -> bool {
        self.gcs_lost
    }
    pub fn gnss_lost(&self) -> bool {
        self.gnss_lost
    }
    pub fn blower_fault(&self) -> Option<BlowerFault> {
        self.blower_fault
    }
    /// The blower is to be stopped (failed with the stop action).
    pub fn blower_stopped(&self) -> bool {
        self.blower_latched
    }
    /// Whether a ground station was ever heard (the link failsafe is armed).
    pub fn gcs_heard(&self) -> bool {
        self.gcs_heard_s.is_some()
    }

    // ---- Ground-station link ----
    /// A ground-station heartbeat at wall time `wall_s`.
    pub fn gcs_heartbeat(&mut self, wall_s: f64) -> Option<Transition> {
        self.gcs_heard_s = Some(wall_s);
        if std::mem::take(&mut self.gcs_lost) {
            Some(Transition::GcsRegained)
        } else {
            None
        }
    }

    /// The link check at wall time `wall_s`.
    pub fn check_gcs(&mut self, wall_s: f64, cfg: &FailsafeConfig) -> Option<Transition> {
        let heard = self.gcs_heard_s?;
        let silent_s = wall_s - heard;
        if !self.gcs_lost && silent_s > cfg.gcs_timeout_s {
            self.gcs_lost = true;
            return Some(Transition::GcsLost { silent_s });
        }
        None
    }

    // ---- GNSS ----
    /// Whether the estimator used GNSS for the latest estimate.
    pub fn gnss(&mut self, gnss_used: bool) -> Option<Transition> {
        match (self.gnss_lost, gnss_used) {
            (false, false) => {
                self.gnss_lost = true;
                Some(Transition::GnssLost)
            }
            (true, true) => {
                self.gnss_lost = false;
                Some(Transition::GnssRegained)
            }
            _ => None,
        }
    }

    // ---- Blower ----
    /// One sensor sample ([`BlowerSample`]).
    pub fn blower(&mut self, x: &BlowerSample, cfg: &FailsafeConfig) -> Option<Transition> {
        let BlowerSample {
            time_s,
            dt_s,
            held_cmd_kgs,
            measured_kgs,
            air_kg,
            time_constant_s,
        } = *x;
        let k = if time_constant_s > 0.0 {
            -(-dt_s / time_constant_s).exp_m1()
        } else {
            1.0
        };
        self.blower_expected_kgs += k * (held_cmd_kgs - self.blower_expected_kgs);
        let expected = self.blower_expected_kgs;
        if self.blower_latched {
            return None;
        }
        // An empty ballonet gives no air: no flow then is no failure (inflow still is one).
        let empty = expected < 0.0
            && air_kg < BLOWER_EMPTY_MARGIN_KG
            && measured_kgs.abs() <= cfg.blower_threshold_kgs;
        let bad = !empty && (measured_kgs - expected).abs() > cfg.blower_threshold_kgs;
        let lasted = |since: Option<f64>| since.is_some_and(|t| time_s - t >= cfg.blower_time_s);
        if bad {
            self.blower_good_since_s = None;
            let since = *self.blower_bad_since_s.get_or_insert(time_s);
            if self.blower_fault.is_none() && lasted(Some(since)) {
                let fault = BlowerFault::classify(expected, measured_kgs, cfg.blower_threshold_kgs);
                self.blower_fault = Some(fault);
                self.blower_latched = cfg.blower_action == BlowerAction::Stop;
                return Some(Transition::BlowerFailed {
                    fault,
                    expected_kgs: expected,
                    measured_kgs,
                });
            }
        } else {
            self.blower_bad_since_s = None;
            let since = *self.blower_good_since_s.get_or_insert(time_s);
            if self.blower_fault.is_some() && lasted(Some(since)) {
                self.blower_fault = None;
                return Some(Transition::BlowerRecovered);
            }
        }
        None
    }

    /// The operator wrote `FS_BLOW_ACT`: a latched blower failure is acknowledged and the
    /// blower judged afresh.
    pub fn reset_blower(&mut self) {
        self.blower_fault = None;
        self.blower_latched = false;
        self.blower_bad_since_s = None;
        self.blower_good_since_s = None;
    }

    /// A new sensor session moves the blower's flight-time marks to the new clock.
    pub fn shift_time(&mut self, offset_s: f64) {
        for t in [&mut self.blower_bad_since_s, &mut self.blower_good_since_s]
            .into_iter()
            .flatten()
        {
            *t += offset_s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gcs_failsafe_is_armed_by_the_first_heartbeat_only() {
        let cfg = FailsafeConfig::default();
        let mut f = Failsafes::new();
        assert_eq!(f.check_gcs(1e6, &cfg), None, "never heard: never lost");
        assert_eq!(f.gcs_heartbeat(100.0), None);
        assert_eq!(f.check_gcs(110.0, &cfg), None, "at the timeout: not yet");
        assert_eq!(
            f.check_gcs(110.5, &cfg),
            Some(Transition::GcsLost { silent_s: 10.5 })
        );
        assert!(f.gcs_lost());
        assert_eq!(f.check_gcs(200.0, &cfg), None, "reported once");
        assert_eq!(f.gcs_heartbeat(201.0), Some(Transition::GcsRegained));
        assert!(!f.gcs_lost());
    }

    #[test]
    fn gnss_transitions_follow_the_estimator() {
        let mut f = Failsafes::new();
        assert_eq!(f.gnss(true), None);
        assert_eq!(f.gnss(false), Some(Transition::GnssLost));
        assert_eq!(f.gnss(false), None);
        assert_eq!(f.gnss(true), Some(Transition::GnssRegained));
    }

    #[test]
    fn blower_faults_are_classified() {
        let t = 0.05;
        assert_eq!(BlowerFault::classify(0.4, 0.0, t), BlowerFault::StuckOff);
        assert_eq!(BlowerFault::classify(0.0, 0.3, t), BlowerFault::StuckOn);
        assert_eq!(BlowerFault::classify(0.4, -0.4, t), BlowerFault::Reversed);
        assert_eq!(BlowerFault::classify(0.4, 0.2, t), BlowerFault::WrongFlow);
    }

    /// Feeds `seconds` of 10 Hz samples of a blower commanded `cmd` that delivers
    /// `deliver(expected)`; returns the transitions with their times.
    fn run(
        f: &mut Failsafes,
        cfg: &FailsafeConfig,
        t0: f64,
        seconds: f64,
        cmd: f64,
        deliver: impl Fn(f64) -> f64,
    ) -> Vec<(f64, Transition)> {
        let mut out = Vec::new();
        let mut flow = 0.0_f64;
        let n = (seconds * 10.0) as u32;
        for k in 1..=n {
            let t = t0 + f64::from(k) * 0.1;
            // The true blower: a first-order lag of what it is made to do (2 s).
            flow += (1.0 - (-0.1_f64 / 2.0).exp()) * (deliver(cmd) - flow);
            if let Some(tr) = f.blower(
                &BlowerSample {
                    time_s: t,
                    dt_s: 0.1,
                    held_cmd_kgs: cmd,
                    measured_kgs: flow,
                    air_kg: 50.0,
                    time_constant_s: 2.0,
                },
                cfg,
            ) {
                out.push((t, tr));
            }
        }
        out
    }

    #[test]
    fn a_healthy_blower_following_its_lag_never_fails() {
        let cfg = FailsafeConfig::default();
        let mut f = Failsafes::new();
        for (t0, cmd) in [(0.0, 0.5), (60.0, -0.5), (120.0, 0.0), (180.0, 0.3)] {
            assert!(run(&mut f, &cfg, t0, 60.0, cmd, |c| c).is_empty());
        }
    }

    #[test]
    fn a_stuck_off_blower_fails_after_the_persistence_time_and_recovers() {
        let cfg = FailsafeConfig::default();
        let mut f = Failsafes::new();
        let tr = run(&mut f, &cfg, 0.0, 30.0, 0.4, |_| 0.0);
        assert_eq!(tr.len(), 1, "{tr:?}");
        let (t, Transition::BlowerFailed { fault, .. }) = tr[0] else {
            panic!("{tr:?}")
        };
        assert_eq!(fault, BlowerFault::StuckOff);
        // The mismatch exceeds 0.05 kg/s from about 0.26 s (the lag), then 5 s persist.
        assert!((5.0..6.0).contains(&t), "{t}");
        assert_eq!(f.blower_fault(), Some(BlowerFault::StuckOff));
        assert!(!f.blower_stopped(), "report only by default");
        // The blower works again (it starts from 0 and follows): recovered 5 s after it agrees.
        let tr = run(&mut f, &cfg, 30.0, 30.0, 0.0, |c| c);
        assert_eq!(tr.len(), 1, "{tr:?}");
        assert_eq!(tr[0].1, Transition::BlowerRecovered);
        assert!(f.blower_fault().is_none());
    }

    #[test]
    fn reversed_and_stuck_on_are_told_apart() {
        let cfg = FailsafeConfig::default();
        let mut f = Failsafes::new();
        let tr = run(&mut f, &cfg, 0.0, 20.0, 0.4, |c| -c);
        assert!(matches!(
            tr[0].1,
            Transition::BlowerFailed {
                fault: BlowerFault::Reversed,
                ..
            }
        ));
        let mut f = Failsafes::new();
        let tr = run(&mut f, &cfg, 0.0, 20.0, 0.0, |_| 0.3);
        assert!(matches!(
            tr[0].1,
            Transition::BlowerFailed {
                fault: BlowerFault::StuckOn,
                ..
            }
        ));
    }

    #[test]
    fn the_stop_action_latches_until_acknowledged() {
        let cfg = FailsafeConfig {
            blower_action: BlowerAction::Stop,
            ..FailsafeConfig::default()
        };
        let mut f = Failsafes::new();
        run(&mut f, &cfg, 0.0, 20.0, 0.4, |_| 0.0);
        assert!(f.blower_stopped());
        assert!(
            run(&mut f, &cfg, 20.0, 60.0, 0.0, |c| c).is_empty(),
            "latched"
        );
        assert!(f.blower_fault().is_some());
        f.reset_blower();
        assert!(!f.blower_stopped() && f.blower_fault().is_none());
    }

    #[test]
    fn deflating_an_empty_ballonet_is_not_a_failure() {
        let cfg = FailsafeConfig::default();
        let mut f = Failsafes::new();
        for k in 1..=300 {
            let t = f64::from(k) * 0.1;
            assert_eq!(
                f.blower(
                    &BlowerSample {
                        time_s: t,
                        dt_s: 0.1,
                        held_cmd_kgs: -0.5,
                        measured_kgs: 0.0,
                        air_kg: 1.0,
                        time_constant_s: 2.0
                    },
                    &cfg
                ),
                None
            );
        }
        // But air going in while it is told to deflate is a failure, empty or not.
        let tr: Vec<_> = (301..=400)
            .filter_map(|k| {
                f.blower(
                    &BlowerSample {
                        time_s: f64::from(k) * 0.1,
                        dt_s: 0.1,
                        held_cmd_kgs: -0.5,
                        measured_kgs: 0.1,
                        air_kg: 1.0,
                        time_constant_s: 2.0,
                    },
                    &cfg,
                )
            })
            .collect();
        assert!(
            matches!(
                tr[..],
                [Transition::BlowerFailed {
                    fault: BlowerFault::Reversed,
                    ..
                }]
            ),
            "{tr:?}"
        );
    }

    #[test]
    fn action_codes_round_trip() {
        for c in 0..=FailsafeAction::MAX_CODE {
            assert_eq!(FailsafeAction::from_code(c).unwrap().code(), c);
        }
        assert_eq!(
            FailsafeAction::from_code(3),
            Some(FailsafeAction::Terminate)
        );
        assert_eq!(FailsafeAction::from_code(4), None);
        for c in 0..=BlowerAction::MAX_CODE {
            assert_eq!(BlowerAction::from_code(c).unwrap().code(), c);
        }
    }
}
