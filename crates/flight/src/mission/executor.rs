//! The mission executor: a plain state machine that walks a [`Plan`] and says which
//! altitude to hold. No clock and no I/O: the caller passes mission time (s since the
//! mission started), the measured altitude and vertical speed to [`Executor::step`].
//!
//! Semantics, per step kind:
//! - An altitude counts as *reached* when it is within [`ExecutorConfig::acceptance_m`] of
//!   the target **and** the vertical speed is below [`ExecutorConfig::settled_speed_mps`]:
//!   a balloon climbing at 5 m/s through its float altitude has not arrived; it will
//!   overshoot and settle. A non-finite altitude or speed never counts as reached.
//! - `Takeoff` sets the target (the release itself is the caller's business: starting the
//!   mission releases the vehicle) and completes when reached.
//! - `Waypoint` completes `hold_s` after it was reached. Leaving the band during the hold
//!   does not restart it.
//! - `ChangeAltitude` sets the target and completes at once, like any DO command.
//! - `LoiterTime` reaches its altitude (if it has one) and then holds `time_s`;
//!   `LoiterUnlimited` never completes (only `set_current` leaves it).
//! - `Delay` and `ConditionDelay` wait `time_s`, keeping the current target. Known
//!   limitation: ArduPilot runs a CONDITION item alongside the NAV item before it; here
//!   every item runs after the previous one, so both delays behave the same.
//! - `Jump` jumps `repeat` times (MAVLink repeat count; -1 = forever) and then falls
//!   through. Counters start at 0 when the executor is made and on `set_current`.
//! - `Land` targets the ground altitude and completes when it is reached (within
//!   acceptance and settled: touched down). `landing` stays set until an item sets
//!   another target.
//! - After the last item the mission is finished and the last target is held.
//!
//! Time: an item that completes on time (delays, holds) ends at its nominal end time, and
//! the next item starts from that instant, not from the step that noticed it. So a
//! timed schedule keeps its boundaries exactly, whatever the step interval. Timers keep
//! running while the altitude input is NaN: a sensor dropout does not stretch a schedule.
//! A non-finite `time_s` makes a step change nothing.
//!
//! `reached` reports NAV and CONDITION items when they complete (what
//! `MISSION_ITEM_REACHED` is for); DO items (`ChangeAltitude`, `Jump`) are not reported.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::validate::{Plan, Repeat, Step};

/// At most this many items start in one [`Executor::step`]. Items that complete at once
/// (DO items, zero waits, time catching up) chain within a step; a `DO_JUMP` loop made
/// only of such items would otherwise spin for ever inside one call.
pub const MAX_ITEMS_PER_STEP: usize = 1024;

/// How the executor decides that an altitude is reached.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExecutorConfig {
    /// Half-width of the band around the target that counts as reached, m. The default
    /// 50 m covers the ~30 m steady offset the paper reports for its pressure-difference
    /// controller (240 Pa held instead of 200 Pa), so an event-driven mission does not stall
    /// on a controller that settles just outside a tighter band; it is still small next to
    /// the kilometre-scale altitude changes of a mission.
    pub acceptance_m: f64,
    /// Largest |vertical speed| that counts as settled, m/s. The balloon climbs at up to
    /// ~9 m/s; 0.5 m/s separates passing through from having arrived.
    pub settled_speed_mps: f64,
}

impl Default for ExecutorConfig {
    fn default() -> Self {
        Self {
            acceptance_m: 50.0,
            settled_speed_mps: 0.5,
        }
    }
}

/// A configuration value outside its allowed range.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("executor config: {field} = {value}: expected {expected}")]
pub struct ConfigError {
    pub field: &'static str,
    pub value: f64,
    pub expected: &'static str,
}

impl ExecutorConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = |field, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(ConfigError {
                    field,
                    value,
                    expected: "a finite number > 0",
                })
            }
        };
        positive("acceptance_m", self.acceptance_m)?;
        positive("settled_speed_mps", self.settled_speed_mps)
    }
}

/// What the executor says after a step.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ExecutorOutput {
    /// The altitude to hold, m AMSL; `None` until an item sets one.
    pub target_altitude_m: Option<f64>,
    /// The item being executed; `None` once the mission is finished (or empty).
    pub current_seq: Option<u16>,
    /// Items completed in this step, in order (for `MISSION_ITEM_REACHED`).
    pub reached: Vec<u16>,
    /// All items done; the last target is held.
    pub finished: bool,
    /// The target is a landing target (`NAV_LAND`).
    pub landing: bool,
}

/// `MISSION_SET_CURRENT` to an item that does not exist.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("no mission item {seq}: the mission has {count} items")]
pub struct SetCurrentError {
    pub seq: u16,
    pub count: usize,
}

/// Where the current item is.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Not begun. It begins at `at_s` (the nominal end of the previous item), or with
    /// `None` at the time of the next step.
    Start { at_s: Option<f64> },
    /// Waiting for the target altitude.
    Reaching,
    /// Counting the item's wait from `since_s`.
    Waiting { since_s: f64 },
}

/// Walks a [`Plan`]; see the module documentation for the semantics.
#[derive(Debug, Clone)]
pub struct Executor {
    plan: Plan,
    config: ExecutorConfig,
    /// Index of the current item; `plan.len()` once finished.
    current: usize,
    phase: Phase,
    target_altitude_m: Option<f64>,
    landing: bool,
    /// Jumps done so far, per item (only DO_JUMP entries are used).
    jumps_done: Vec<u16>,
}

impl Executor {
    pub fn new(plan: Plan, config: ExecutorConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        Ok(Self {
            jumps_done: vec![0; plan.len()],
            plan,
            config,
            current: 0,
            phase: Phase::Start { at_s: None },
            target_altitude_m: None,
            landing: false,
        })
    }

    pub fn plan(&self) -> &Plan {
        &self.plan
    }

    /// Continue the mission at `seq` (`MISSION_SET_CURRENT`): the item begins at the next
    /// step, jump counters restart, the current target is kept until the item sets one.
    pub fn set_current(&mut self, seq: u16) -> Result<(), SetCurrentError> {
        if usize::from(seq) >= self.plan.len() {
            return Err(SetCurrentError {
                seq,
                count: self.plan.len(),
            });
        }
        self.current = usize::from(seq);
        self.phase = Phase::Start { at_s: None };
        self.jumps_done.fill(0);
        Ok(())
    }

    /// Advance the mission to `time_s` (mission time, s) given the measured altitude (m
    /// AMSL) and vertical speed (m/s, up positive).
    pub fn step(
        &mut self,
        time_s: f64,
        altitude_m: f64,
        vertical_speed_mps: f64,
    ) -> ExecutorOutput {
        let mut reached = Vec::new();
        if time_s.is_finite() {
            let config = self.config;
            let arrived = |target: Option<f64>| {
                target.is_some_and(|target| {
                    (altitude_m - target).abs() <= config.acceptance_m
                        && vertical_speed_mps.abs() < config.settled_speed_mps
                })
            };
            for _ in 0..MAX_ITEMS_PER_STEP {
                let before = self.current;
                let Some(&step) = self.plan.steps().get(before) else {
                    break;
                };
                let Some(report) = self.advance(step, time_s, &arrived) else {
                    break;
                };
                if report {
                    reached.push(before as u16);
                }
            }
        }
        ExecutorOutput {
            target_altitude_m: self.target_altitude_m,
            current_seq: (self.current < self.plan.len()).then_some(self.current as u16),
            reached,
            finished: self.current >= self.plan.len(),
            landing: self.landing,
        }
    }

    /// Run the current item at `time_s`. `None`: it is still running. `Some(report)`: it
    /// is done (or jumped) and the executor moved on; `report` says whether it counts as
    /// reached.
    fn advance(
        &mut self,
        step: Step,
        time_s: f64,
        arrived: &dyn Fn(Option<f64>) -> bool,
    ) -> Option<bool> {
        // When this item began (or begins now): the previous item's end, else this step.
        let begin_s = match self.phase {
            Phase::Start { at_s: Some(at_s) } => at_s,
            _ => time_s,
        };
        let (goal_m, wait_s) = match step {
            Step::ChangeAltitude { altitude_m } => {
                self.set_target(altitude_m, false);
                self.next(begin_s);
                return Some(false);
            }
            Step::Jump { target_seq, repeat } => {
                let done = &mut self.jumps_done[self.current];
                let jump = match repeat {
                    Repeat::Forever => true,
                    Repeat::Times(times) if *done < times => {
                        *done += 1;
                        true
                    }
                    Repeat::Times(_) => false,
                };
                if jump {
                    self.current = usize::from(target_seq);
                    self.phase = Phase::Start {
                        at_s: Some(begin_s),
                    };
                } else {
                    self.next(begin_s);
                }
                return Some(false);
            }
            Step::Takeoff { altitude_m } => (Some(altitude_m), Some(0.0)),
            Step::Waypoint { altitude_m, hold_s } => (Some(altitude_m), Some(hold_s)),
            Step::LoiterTime { altitude_m, time_s } => (altitude_m, Some(time_s)),
            Step::LoiterUnlimited { altitude_m } => (altitude_m, None),
            Step::Delay { time_s } | Step::ConditionDelay { time_s } => (None, Some(time_s)),
            Step::Land { ground_altitude_m } => (Some(ground_altitude_m), Some(0.0)),
        };
        if let Phase::Start { .. } = self.phase {
            self.phase = match goal_m {
                Some(goal_m) => {
                    self.set_target(goal_m, matches!(step, Step::Land { .. }));
                    Phase::Reaching
                }
                None => Phase::Waiting { since_s: begin_s },
            };
        }
        if self.phase == Phase::Reaching {
            if !arrived(self.target_altitude_m) {
                return None;
            }
            self.phase = Phase::Waiting { since_s: time_s };
        }
        let Phase::Waiting { since_s } = self.phase else {
            return None;
        };
        let end_s = since_s + wait_s?;
        if time_s < end_s {
            return None;
        }
        self.next(end_s);
        Some(true)
    }

    fn next(&mut self, end_s: f64) {
        self.current += 1;
        self.phase = Phase::Start { at_s: Some(end_s) };
    }

    fn set_target(&mut self, altitude_m: f64, landing: bool) {
        self.target_altitude_m = Some(altitude_m);
        self.landing = landing;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::item::{MissionItem, cmd, frame};
    use crate::mission::validate::{MissionLimits, validate};

    /// A mission item in the absolute frame with param1, param2 and z.
    fn item(command: u16, p1: f32, p2: f32, z: f32) -> MissionItem {
        MissionItem {
            frame: frame::GLOBAL,
            command,
            autocontinue: true,
            param1: p1,
            param2: p2,
            z,
            ..Default::default()
        }
    }

    fn executor(mut items: Vec<MissionItem>) -> Executor {
        for (seq, item) in items.iter_mut().enumerate() {
            item.seq = seq as u16;
        }
        let plan = validate(&items, &MissionLimits::default()).unwrap();
        Executor::new(plan, ExecutorConfig::default()).unwrap()
    }

    #[test]
    fn empty_plan_is_finished_at_once() {
        let out = executor(vec![]).step(0.0, 10.0, 0.0);
        assert!(out.finished);
        assert_eq!((out.current_seq, out.target_altitude_m), (None, None));
    }

    #[test]
    fn bad_config_is_refused() {
        let config = ExecutorConfig {
            acceptance_m: f64::NAN,
            ..Default::default()
        };
        let error = Executor::new(Plan::default(), config).unwrap_err();
        assert_eq!(error.field, "acceptance_m");
        let config = ExecutorConfig {
            settled_speed_mps: 0.0,
            ..Default::default()
        };
        assert_eq!(
            Executor::new(Plan::default(), config).unwrap_err().field,
            "settled_speed_mps"
        );
    }

    #[test]
    fn takeoff_completes_when_reached_and_settled() {
        let mut ex = executor(vec![item(cmd::NAV_TAKEOFF, 0.0, 0.0, 20_000.0)]);
        let out = ex.step(0.0, 10.0, 0.0);
        assert_eq!(out.target_altitude_m, Some(20_000.0));
        assert_eq!(out.current_seq, Some(0));
        // Passing through the band while climbing is not arriving.
        assert!(ex.step(4000.0, 20_000.0, 4.0).reached.is_empty());
        // Settled, but outside the band.
        assert!(ex.step(4100.0, 20_060.0, 0.1).reached.is_empty());
        let out = ex.step(4200.0, 20_040.0, -0.2);
        assert_eq!(out.reached, vec![0]);
        assert!(out.finished);
        assert_eq!(out.current_seq, None);
        // Finished: the last target is held.
        let out = ex.step(9000.0, 19_000.0, 0.0);
        assert_eq!(out.target_altitude_m, Some(20_000.0));
        assert!(out.finished && out.reached.is_empty());
    }

    #[test]
    fn nan_inputs_never_reach() {
        let mut ex = executor(vec![item(cmd::NAV_TAKEOFF, 0.0, 0.0, 1000.0)]);
        assert!(ex.step(0.0, f64::NAN, 0.0).reached.is_empty());
        assert!(ex.step(1.0, 1000.0, f64::NAN).reached.is_empty());
        assert!(ex.step(2.0, f64::INFINITY, 0.0).reached.is_empty());
        assert_eq!(ex.step(3.0, 1000.0, 0.0).reached, vec![0]);
    }

    #[test]
    fn non_finite_time_changes_nothing() {
        let mut ex = executor(vec![item(cmd::NAV_DELAY, 10.0, -1.0, 0.0)]);
        ex.step(0.0, 10.0, 0.0);
        assert!(ex.step(f64::NAN, 10.0, 0.0).reached.is_empty());
        assert!(ex.step(f64::INFINITY, 10.0, 0.0).reached.is_empty());
        assert_eq!(ex.step(10.0, 10.0, 0.0).reached, vec![0]);
    }

    #[test]
    fn waypoint_holds_after_reaching() {
        let mut ex = executor(vec![
            item(cmd::NAV_WAYPOINT, 100.0, 0.0, 5000.0),
            item(cmd::NAV_WAYPOINT, 0.0, 0.0, 6000.0),
        ]);
        ex.step(0.0, 10.0, 3.0);
        ex.step(1000.0, 5000.0, 0.0); // reached at 1000 s: hold until 1100 s
        assert!(ex.step(1050.0, 5100.0, 0.0).reached.is_empty()); // left the band: still holding
        let out = ex.step(1100.0, 5000.0, 0.0);
        assert_eq!(out.reached, vec![0]);
        assert_eq!(out.target_altitude_m, Some(6000.0));
        assert_eq!(out.current_seq, Some(1));
    }

    #[test]
    fn change_altitude_is_immediate_and_not_reported() {
        let mut ex = executor(vec![
            item(cmd::DO_CHANGE_ALTITUDE, 12_000.0, frame::GLOBAL.into(), 0.0),
            item(cmd::NAV_DELAY, 60.0, -1.0, 0.0),
        ]);
        let out = ex.step(0.0, 10.0, 0.0);
        assert_eq!(out.target_altitude_m, Some(12_000.0));
        assert_eq!(out.current_seq, Some(1));
        assert!(out.reached.is_empty());
    }

    #[test]
    fn loiter_time_reaches_then_holds() {
        let mut ex = executor(vec![item(cmd::NAV_LOITER_TIME, 600.0, 0.0, 15_000.0)]);
        ex.step(0.0, 10_000.0, 0.0);
        assert!(ex.step(700.0, 12_000.0, 3.0).reached.is_empty()); // not there: no clock yet
        ex.step(2000.0, 15_010.0, 0.1); // reached: 600 s from now
        assert!(ex.step(2599.0, 15_010.0, 0.0).reached.is_empty());
        assert_eq!(ex.step(2600.0, 15_010.0, 0.0).reached, vec![0]);
    }

    #[test]
    fn loiter_without_altitude_keeps_the_target() {
        let mut ex = executor(vec![
            item(cmd::DO_CHANGE_ALTITUDE, 8000.0, 0.0, 0.0),
            item(cmd::NAV_LOITER_TIME, 30.0, 0.0, f32::NAN),
        ]);
        let out = ex.step(0.0, 10.0, 5.0); // far from 8000 m: the loiter does not wait for it
        assert_eq!(out.target_altitude_m, Some(8000.0));
        assert_eq!(ex.step(30.0, 10.0, 5.0).reached, vec![1]);
    }

    #[test]
    fn loiter_unlimited_never_completes() {
        let mut ex = executor(vec![
            item(cmd::NAV_LOITER_UNLIM, 0.0, 0.0, 3000.0),
            item(cmd::NAV_LAND, 0.0, 0.0, 10.0),
        ]);
        for t in 0..100 {
            let out = ex.step(f64::from(t) * 1000.0, 3000.0, 0.0);
            assert!(out.reached.is_empty() && !out.finished);
            assert_eq!(out.current_seq, Some(0));
        }
        ex.set_current(1).unwrap();
        assert!(ex.step(1e5, 3000.0, 0.0).landing);
    }

    #[test]
    fn delays_keep_the_current_target() {
        let mut ex = executor(vec![
            item(cmd::NAV_TAKEOFF, 0.0, 0.0, 1000.0),
            item(cmd::NAV_DELAY, 50.0, -1.0, 0.0),
            item(cmd::CONDITION_DELAY, 25.0, 0.0, 0.0),
        ]);
        ex.step(0.0, 10.0, 0.0);
        assert_eq!(ex.step(100.0, 1000.0, 0.0).reached, vec![0]);
        let out = ex.step(150.0, 1000.0, 0.0);
        assert_eq!(out.reached, vec![1]);
        assert_eq!(out.target_altitude_m, Some(1000.0));
        let out = ex.step(174.9, 1000.0, 0.0);
        assert!(out.reached.is_empty());
        let out = ex.step(175.0, 1000.0, 0.0);
        assert_eq!(out.reached, vec![2]);
        assert!(out.finished);
        assert_eq!(out.target_altitude_m, Some(1000.0));
    }

    #[test]
    fn delay_before_any_target_has_no_target() {
        let mut ex = executor(vec![item(cmd::NAV_DELAY, 5.0, -1.0, 0.0)]);
        assert_eq!(ex.step(0.0, 10.0, 0.0).target_altitude_m, None);
    }

    #[test]
    fn land_descends_then_finishes_on_the_ground() {
        let mut ex = executor(vec![
            item(cmd::NAV_TAKEOFF, 0.0, 0.0, 1000.0),
            item(cmd::NAV_LAND, 0.0, 0.0, 12.0),
        ]);
        assert!(!ex.step(0.0, 10.0, 0.0).landing);
        let out = ex.step(300.0, 1000.0, 0.0);
        assert!(out.landing);
        assert_eq!(out.target_altitude_m, Some(12.0));
        assert!(ex.step(500.0, 40.0, -2.0).reached.is_empty()); // still descending
        let out = ex.step(520.0, 12.0, 0.0);
        assert_eq!(out.reached, vec![1]);
        assert!(out.finished && out.landing);
    }

    #[test]
    fn jump_repeats_the_given_number_of_times() {
        // 0: delay 10 s, 1: jump to 0 twice, 2: delay 1 s.
        let mut ex = executor(vec![
            item(cmd::NAV_DELAY, 10.0, -1.0, 0.0),
            item(cmd::DO_JUMP, 0.0, 2.0, 0.0),
            item(cmd::NAV_DELAY, 1.0, -1.0, 0.0),
        ]);
        let mut reached = Vec::new();
        for t in 0..=40 {
            reached.extend(ex.step(f64::from(t), 10.0, 0.0).reached);
        }
        // Three passes through the delay (the first and two repeats), then the last item.
        assert_eq!(reached, vec![0, 0, 0, 2]);
        assert!(ex.step(41.0, 10.0, 0.0).finished);
    }

    #[test]
    fn jump_zero_times_falls_through() {
        let mut ex = executor(vec![
            item(cmd::DO_CHANGE_ALTITUDE, 500.0, 0.0, 0.0),
            item(cmd::DO_JUMP, 0.0, 0.0, 0.0),
            item(cmd::DO_CHANGE_ALTITUDE, 600.0, 0.0, 0.0),
        ]);
        let out = ex.step(0.0, 10.0, 0.0);
        assert!(out.finished);
        assert_eq!(out.target_altitude_m, Some(600.0));
    }

    #[test]
    fn jump_forever_keeps_looping() {
        let mut ex = executor(vec![
            item(cmd::NAV_DELAY, 10.0, -1.0, 0.0),
            item(cmd::DO_JUMP, 0.0, -1.0, 0.0),
        ]);
        let mut count = 0;
        for t in 0..=10_000 {
            count += ex.step(f64::from(t), 10.0, 0.0).reached.len();
        }
        assert_eq!(count, 1000);
        assert!(!ex.step(10_001.0, 10.0, 0.0).finished);
    }

    #[test]
    fn endless_jump_loop_without_waits_does_not_hang() {
        let mut ex = executor(vec![
            item(cmd::DO_CHANGE_ALTITUDE, 500.0, 0.0, 0.0),
            item(cmd::DO_JUMP, 0.0, -1.0, 0.0),
        ]);
        let out = ex.step(0.0, 10.0, 0.0);
        assert_eq!(out.target_altitude_m, Some(500.0));
        assert!(!out.finished);
    }

    #[test]
    fn set_current_restarts_an_item_and_its_jumps() {
        let mut ex = executor(vec![
            item(cmd::NAV_DELAY, 10.0, -1.0, 0.0),
            item(cmd::DO_JUMP, 0.0, 1.0, 0.0),
            item(cmd::NAV_TAKEOFF, 0.0, 0.0, 3000.0),
        ]);
        assert_eq!(ex.set_current(3), Err(SetCurrentError { seq: 3, count: 3 }));
        ex.step(0.0, 10.0, 0.0);
        ex.set_current(2).unwrap();
        let out = ex.step(1.0, 10.0, 0.0);
        assert_eq!(
            (out.current_seq, out.target_altitude_m),
            (Some(2), Some(3000.0))
        );
        assert!(ex.step(2.0, 3000.0, 0.0).finished);
        // After the end: restart at 0; the delay runs from the next step, the jump again once.
        ex.set_current(0).unwrap();
        let mut reached = Vec::new();
        for t in 100..=130 {
            reached.extend(ex.step(f64::from(t), 3000.0, 0.0).reached);
        }
        assert_eq!(reached, vec![0, 0, 2]);
    }

    /// The paper's Eq 46 as a timed mission, stepped at an interval that does not divide
    /// the boundaries: each target change happens at the first step at or after it.
    #[test]
    fn timed_schedule_keeps_its_boundaries() {
        for dt in [1.0, 7.0, 333.0] {
            let mut ex = executor(vec![
                item(cmd::DO_CHANGE_ALTITUDE, 20_000.0, 0.0, 0.0),
                item(cmd::NAV_DELAY, 5000.0, -1.0, 0.0),
                item(cmd::DO_CHANGE_ALTITUDE, 10_000.0, 0.0, 0.0),
                item(cmd::NAV_DELAY, 3000.0, -1.0, 0.0),
                item(cmd::DO_CHANGE_ALTITUDE, 15_000.0, 0.0, 0.0),
                item(cmd::NAV_DELAY, 2000.0, -1.0, 0.0),
            ]);
            let mut t = 0.0;
            while t < 12_000.0 {
                // Whatever the vehicle does, the schedule is a function of time only.
                let out = ex.step(t, f64::NAN, f64::NAN);
                let expected = if t < 5000.0 {
                    20_000.0
                } else if t < 8000.0 {
                    10_000.0
                } else {
                    15_000.0
                };
                assert_eq!(out.target_altitude_m, Some(expected), "t = {t}, dt = {dt}");
                assert_eq!(out.finished, t >= 10_000.0, "t = {t}, dt = {dt}");
                t += dt;
            }
        }
    }

    /// A first-order vehicle flying the event-driven profile: each step is reached, held
    /// 600 s, and only then does the next begin.
    #[test]
    fn event_driven_profile_with_simulated_vehicle() {
        let mut ex = executor(vec![
            item(cmd::NAV_TAKEOFF, 0.0, 0.0, 20_000.0),
            item(cmd::NAV_LOITER_TIME, 600.0, 0.0, 20_000.0),
            item(cmd::NAV_LOITER_TIME, 600.0, 0.0, 10_000.0),
            item(cmd::NAV_LOITER_TIME, 600.0, 0.0, 15_000.0),
        ]);
        let (dt, mut altitude_m, mut speed_mps) = (1.0, 10.0, 0.0);
        let mut events = Vec::new();
        let mut t = 0.0;
        while t < 30_000.0 {
            let out = ex.step(t, altitude_m, speed_mps);
            for seq in &out.reached {
                events.push((*seq, t, altitude_m));
            }
            if out.finished {
                break;
            }
            // Climb or sink towards the target at up to 5 m/s, slowing over the last 500 m.
            let target_m = out.target_altitude_m.unwrap();
            speed_mps = ((target_m - altitude_m) / 100.0).clamp(-5.0, 5.0);
            altitude_m += speed_mps * dt;
            t += dt;
        }
        let seqs: Vec<u16> = events.iter().map(|e| e.0).collect();
        assert_eq!(seqs, vec![0, 1, 2, 3]);
        let at = |seq: usize| events[seq].1;
        // Takeoff: about (20 000 - 10) / 5 s of climb plus the slow approach.
        assert!(
            (4000.0..4500.0).contains(&at(0)),
            "takeoff reached at {}",
            at(0)
        );
        // Already at 20 km: the first loiter is just its hold.
        assert_eq!(at(1) - at(0), 600.0);
        // The descent to 10 km takes at least 2000 s before its 600 s hold.
        assert!(at(2) - at(1) > 2000.0 + 600.0);
        assert!(at(3) - at(2) > 1000.0 + 600.0);
        for (seq, target) in [(0, 20_000.0), (1, 20_000.0), (2, 10_000.0), (3, 15_000.0)] {
            assert!((events[seq].2 - target).abs() <= 50.0);
        }
        let out = ex.step(t + 5000.0, altitude_m, 0.0);
        assert!(out.finished);
        assert_eq!(out.target_altitude_m, Some(15_000.0));
    }

    #[test]
    fn catching_up_after_a_long_gap() {
        // Time jumps from 0 to 9000 s: the schedule runs all the items that were due.
        let mut ex = executor(vec![
            item(cmd::DO_CHANGE_ALTITUDE, 20_000.0, 0.0, 0.0),
            item(cmd::NAV_DELAY, 5000.0, -1.0, 0.0),
            item(cmd::DO_CHANGE_ALTITUDE, 10_000.0, 0.0, 0.0),
            item(cmd::NAV_DELAY, 3000.0, -1.0, 0.0),
            item(cmd::DO_CHANGE_ALTITUDE, 15_000.0, 0.0, 0.0),
            item(cmd::NAV_DELAY, 2000.0, -1.0, 0.0),
        ]);
        ex.step(0.0, 10.0, 0.0);
        let out = ex.step(9000.0, 10.0, 0.0);
        assert_eq!(out.reached, vec![1, 3]);
        assert_eq!(out.target_altitude_m, Some(15_000.0));
        assert_eq!(out.current_seq, Some(5));
        assert!(ex.step(10_000.0, 10.0, 0.0).finished);
    }
}
