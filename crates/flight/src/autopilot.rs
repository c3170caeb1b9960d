//! The flight core: modes, arming, release, targets, missions, and the control pipeline
//! estimator -> controller -> envelope protection -> blower. Pure: no sockets, no
//! clocks. The caller feeds sensor readings with their timestamps and gets the actuator
//! command; ground-station requests arrive as method calls and are refused with a reason.
//!
//! Product rules:
//! - The vehicle starts held on the ground. Arming alone does not release it; a takeoff
//!   command or a mission start does (the "autonomous vertical takeoff").
//! - Targets are metres AMSL; out-of-range or non-finite targets are refused and the
//!   previous target stays.
//! - Every blower command, manual ones included, passes the envelope protection.
//! - MISSION mode flies the mission whenever the vehicle is armed: entering MISSION armed, or
//!   arming in MISSION, begins a mission that has not started (at its current item, 0 unless
//!   `MISSION_SET_CURRENT` or a restored store moved it; a held vehicle is released) or
//!   resumes a paused one. Leaving MISSION for ALTHOLD or MANUAL pauses it; the paused time
//!   does not count as mission time, so a timed schedule resumes where it stopped.
//! - A new mission replaces the old one only once it is complete and valid
//!   ([`Autopilot::replace_mission`]); in MISSION mode and armed it is flown from item 0 at once.
//! - Every sensor sample passes the sensor check ([`crate::sensor_check`]) before anything
//!   else. A rejected sample changes nothing: not the flight clock ([`Autopilot::time_s`],
//!   event times), not the estimate, not the control schedule; the held command stays. After
//!   [`FAILSAFE_REJECTIONS`] rejected samples in a row the blower is stopped (sensor
//!   failsafe, as for a lost link) until a sample is adopted again.
//! - A new sensor session (the sensor clock restarted, e.g. a new simulator) is flown on at
//!   once. Kept: mission and mission item, mode, arming, release, targets, parameters, the
//!   controller's state and the ballonet air estimate. Reset: the estimator's time base and
//!   its altitude filter (restarted from the new GNSS readings). Every stored flight time
//!   (mission start and pause, control and protection schedules, the reach monitor) moves to
//!   the new clock as if its first sample came right after the last one of the old session:
//!   the gap does not count as mission time.

use serde::Serialize;

use crate::control::cascade::CascadeConfig;
use crate::control::protection::{EnvelopeProtection, ProtectionAction};
use crate::control::reach::ReachMonitor;
use crate::control::{ControlOutput, Controller, ControllerKind};
use crate::estimator::{Estimate, Estimator, Measurements};
use crate::mission::{
    Executor, ExecutorConfig, MissionError, MissionItem, MissionLimits, Plan, validate,
};
use crate::sensor_check::{
    FAILSAFE_REJECTIONS, RejectionReport, SensorCheck, SensorLimits, Verdict,
};
use crate::vehicle::VehicleParams;

/// Shortest flight time between two envelope-protection events, s.
const PROTECTION_EVENT_GAP_S: f64 = 30.0;

/// Flight modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FlightMode {
    /// Blower by operator command (still protected).
    Manual,
    /// Hold / guided: fly to the current altitude target.
    AltitudeHold,
    /// Fly the mission.
    Mission,
}

impl FlightMode {
    pub fn name(self) -> &'static str {
        match self {
            Self::Manual => "MANUAL",
            Self::AltitudeHold => "ALTHOLD",
            Self::Mission => "MISSION",
        }
    }
}

/// Why a request was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    #[error("altitude {value} m out of range [{min:.0}, {max:.0}] AMSL")]
    AltitudeOutOfRange { value: f64, min: f64, max: f64 },
    #[error("blower {value} kg/s out of range [-{max}, {max}]")]
    FlowOutOfRange { value: f64, max: f64 },
    #[error("vehicle is not armed")]
    NotArmed,
    #[error("no mission loaded")]
    NoMission,
    #[error("refusing to disarm in flight")]
    InFlight,
    #[error("{0}")]
    Mission(String),
    #[error("manual blower command needs MANUAL mode")]
    NotManual,
}

/// How much an operator event matters, most severe first (the `MAV_SEVERITY` scale without
/// DEBUG: the core reports nothing at that level). One scale for the core's events and the
/// vehicle's own notices; the MAVLink boundary maps it to `MAV_SEVERITY`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
pub enum Severity {
    /// The system is unusable.
    Emergency,
    /// Act at once.
    Alert,
    /// A failure of a primary system (the sensor link lost).
    Critical,
    /// A failure of a secondary system (a file not saved, a command refused by the mission).
    Error,
    /// A refusal or a condition the operator should know (a command denied, a forced disarm).
    Warning,
    /// Unusual but not an error (the link restored, an upload restarted).
    Notice,
    /// Normal operation (mode changes, mission progress).
    Info,
}

/// Events for the operator (STATUSTEXT on MAVLink).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Event {
    pub time_s: f64,
    pub severity: Severity,
    pub text: String,
}

/// Mission progress.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MissionState {
    NoMission,
    NotStarted,
    Active,
    Paused,
    Complete,
}

/// Tunable settings (the parameters of the autopilot).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Settings {
    pub controller: ControllerKind,
    /// Control period, s (paper: 1 s).
    pub control_period_s: f64,
    /// Paper controller: threshold per period, Pa.
    pub paper_threshold_pa: f64,
    pub executor: ExecutorConfig,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            controller: ControllerKind::Cascade,
            control_period_s: 1.0,
            paper_threshold_pa: 20.0,
            executor: ExecutorConfig::default(),
        }
    }
}

/// What the core asks of the hardware.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ActuatorCommand {
    pub blower_cmd_kgs: f64,
    /// Release the launch hold (latched once set).
    pub release: bool,
}

/// The autopilot's state and logic.
#[derive(Debug, Clone)]
pub struct Autopilot {
    params: VehicleParams,
    settings: Settings,
    sensors: SensorCheck,
    /// In the sensor failsafe (see the product rules).
    sensor_failsafe: bool,
    estimator: Estimator,
    controller: Controller,
    protection: EnvelopeProtection,
    armed: bool,
    released: bool,
    mode: FlightMode,
    target_altitude_m: Option<f64>,
    manual_blower_kgs: f64,
    mission_items: Vec<MissionItem>,
    mission: Option<Executor>,
    mission_state: MissionState,
    /// Vehicle time at which mission time was 0, s; moved forward by every pause.
    mission_started_s: f64,
    /// Vehicle time at which the mission was paused, s.
    mission_paused_at_s: Option<f64>,
    mission_current: u16,
    reached: Vec<u16>,
    last_control_s: Option<f64>,
    last_sample_s: Option<f64>,
    raw_cmd_kgs: f64,
    output: ControlOutput,
    command: ActuatorCommand,
    protection_action: ProtectionAction,
    last_protection_event_s: f64,
    events: Vec<Event>,
    now_s: f64,
    link_lost: bool,
    reach: ReachMonitor,
}

impl Autopilot {
    pub fn new(params: VehicleParams, settings: Settings) -> Self {
        let mut controller = Controller::new(settings.controller, params);
        if let Controller::Paper(p) = &mut controller {
            p.cfg.threshold_pa = settings.paper_threshold_pa;
        }
        Self {
            params,
            settings,
            sensors: SensorCheck::new(SensorLimits::for_vehicle(&params)),
            sensor_failsafe: false,
            estimator: Estimator::new(params),
            controller,
            protection: {
                let mut p = EnvelopeProtection::new(params.dp_limit_pa, params.blower_max_flow_kgs);
                p.blower_time_constant_s = params.blower_time_constant_s;
                p
            },
            armed: false,
            released: false,
            mode: FlightMode::AltitudeHold,
            target_altitude_m: None,
            manual_blower_kgs: 0.0,
            mission_items: Vec::new(),
            mission: None,
            mission_state: MissionState::NoMission,
            mission_started_s: 0.0,
            mission_paused_at_s: None,
            mission_current: 0,
            reached: Vec::new(),
            last_control_s: None,
            last_sample_s: None,
            raw_cmd_kgs: 0.0,
            output: ControlOutput::default(),
            command: ActuatorCommand {
                blower_cmd_kgs: 0.0,
                release: false,
            },
            protection_action: ProtectionAction::None,
            last_protection_event_s: f64::NEG_INFINITY,
            events: Vec::new(),
            now_s: 0.0,
            link_lost: false,
            reach: ReachMonitor::default(),
        }
    }

    // ---- Accessors ----
    pub fn params(&self) -> &VehicleParams {
        &self.params
    }
    pub fn settings(&self) -> &Settings {
        &self.settings
    }
    pub fn estimate(&self) -> Option<&Estimate> {
        self.estimator.estimate()
    }
    pub fn is_armed(&self) -> bool {
        self.armed
    }
    pub fn is_released(&self) -> bool {
        self.released
    }
    pub fn mode(&self) -> FlightMode {
        self.mode
    }
    pub fn target_altitude_m(&self) -> Option<f64> {
        self.target_altitude_m
    }
    pub fn control_output(&self) -> &ControlOutput {
        &self.output
    }
    pub fn command(&self) -> &ActuatorCommand {
        &self.command
    }
    pub fn protection_action(&self) -> ProtectionAction {
        self.protection_action
    }
    pub fn mission_items(&self) -> &[MissionItem] {
        &self.mission_items
    }
    pub fn mission_state(&self) -> MissionState {
        self.mission_state
    }
    pub fn mission_current(&self) -> u16 {
        self.mission_current
    }
    /// Mission items completed since the last call (MISSION_ITEM_REACHED).
    pub fn take_reached(&mut self) -> Vec<u16> {
        std::mem::take(&mut self.reached)
    }
    /// Operator events since the last call.
    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }
    /// The flight clock: the time of the last adopted sensor sample, s (0 before any).
    pub fn time_s(&self) -> f64 {
        self.now_s
    }

    // ---- Sensor trust (for the vehicle: STATUSTEXT, SYS_STATUS, flight log) ----
    /// The sensor check: counts per reason, the last rejection, the session, health per
    /// sensor.
    pub fn sensor_check(&self) -> &SensorCheck {
        &self.sensors
    }
    /// Rejected sensor samples since the last call, at most one report per reason (count
    /// since the last call, total, the last one): send them at the operator's rate.
    pub fn take_sensor_rejections(&mut self) -> Vec<RejectionReport> {
        self.sensors.take_rejections()
    }
    /// Every sensor trusted now (SYS_STATUS health; per sensor:
    /// [`SensorCheck::healthy`]).
    pub fn sensors_healthy(&self) -> bool {
        self.sensors.all_healthy()
    }
    /// What the last sample was found to be: a flight log writes rows for adopted samples
    /// only, and starts over its clock on a [`Verdict::NewSession`].
    pub fn last_sample(&self) -> Option<Verdict> {
        self.sensors.last_verdict()
    }
    /// In the sensor failsafe (blower stopped because every recent sample was rejected).
    pub fn sensor_failsafe(&self) -> bool {
        self.sensor_failsafe
    }

    fn event(&mut self, severity: Severity, text: impl Into<String>) {
        self.events.push(Event {
            time_s: self.now_s,
            severity,
            text: text.into(),
        });
    }

    /// The altitudes a target may have.
    pub fn limits(&self) -> MissionLimits {
        MissionLimits {
            home_altitude_m: self.params.home_altitude_m,
            min_altitude_m: self.params.min_altitude_m(),
            max_altitude_m: self.params.max_altitude_m(),
        }
    }

    fn check_altitude(&self, altitude_m: f64) -> Result<f64, Refusal> {
        let l = self.limits();
        if altitude_m.is_finite()
            && altitude_m >= l.min_altitude_m
            && altitude_m <= l.max_altitude_m
        {
            Ok(altitude_m)
        } else {
            Err(Refusal::AltitudeOutOfRange {
                value: altitude_m,
                min: l.min_altitude_m,
                max: l.max_altitude_m,
            })
        }
    }

    // ---- Settings ----
    /// Replaces parameters and settings (after a PARAM_SET). The controller is rebuilt
    /// if its kind changed.
    pub fn reconfigure(&mut self, params: VehicleParams, settings: Settings) {
        let rebuild = settings.controller != self.settings.controller
            || settings.paper_threshold_pa != self.settings.paper_threshold_pa;
        self.params = params;
        self.settings = settings;
        self.estimator.set_params(params);
        self.sensors.set_limits(SensorLimits::for_vehicle(&params));
        if rebuild {
            self.controller = Controller::new(settings.controller, params);
            if let Controller::Paper(p) = &mut self.controller {
                p.cfg.threshold_pa = settings.paper_threshold_pa;
            }
        } else {
            self.controller.set_params(params);
        }
        self.protection.limit_pa = params.dp_limit_pa;
        self.protection.max_flow_kgs = params.blower_max_flow_kgs;
        self.protection.blower_time_constant_s = params.blower_time_constant_s;
    }

    // ---- Operator requests ----
    pub fn arm(&mut self, arm: bool) -> Result<(), Refusal> {
        if arm == self.armed {
            return Ok(());
        }
        if !arm && self.released {
            return Err(Refusal::InFlight);
        }
        self.armed = arm;
        self.event(Severity::Info, if arm { "Armed" } else { "Disarmed" });
        if arm && self.mode == FlightMode::Mission {
            self.begin_or_resume_mission();
        }
        Ok(())
    }

    /// Forced disarm (MAVLink magic 21196): allowed in flight, the blower stops.
    pub fn force_disarm(&mut self) {
        self.armed = false;
        self.event(Severity::Warning, "Disarmed by force: blower stopped");
    }

    /// NAV_TAKEOFF: release and climb to `altitude_m` (AMSL).
    pub fn takeoff(&mut self, altitude_m: f64) -> Result<(), Refusal> {
        let alt = self.check_altitude(altitude_m)?;
        if !self.armed {
            return Err(Refusal::NotArmed);
        }
        self.target_altitude_m = Some(alt);
        self.mode = FlightMode::AltitudeHold;
        if !self.released {
            self.released = true;
            self.event(
                Severity::Info,
                format!("Takeoff: released, climbing to {alt:.0} m"),
            );
        }
        Ok(())
    }

    /// A new altitude target (DO_CHANGE_ALTITUDE, DO_REPOSITION, position target).
    /// Switches a mission or manual vehicle to altitude hold.
    pub fn set_target_altitude(&mut self, altitude_m: f64) -> Result<(), Refusal> {
        let alt = self.check_altitude(altitude_m)?;
        self.target_altitude_m = Some(alt);
        if self.mode != FlightMode::AltitudeHold {
            self.set_mode(FlightMode::AltitudeHold)?;
        }
        Ok(())
    }

    pub fn set_mode(&mut self, mode: FlightMode) -> Result<(), Refusal> {
        if mode == self.mode {
            return Ok(());
        }
        match mode {
            FlightMode::Mission => {
                if self.mission.is_none() || self.mission_items.is_empty() {
                    return Err(Refusal::NoMission);
                }
            }
            FlightMode::AltitudeHold => {
                self.pause_mission();
                if self.target_altitude_m.is_none() {
                    self.target_altitude_m = self.estimate().map(|e| e.altitude_m);
                }
            }
            FlightMode::Manual => {
                self.pause_mission();
                self.manual_blower_kgs = 0.0;
            }
        }
        self.event(
            Severity::Info,
            format!("Mode {} -> {}", self.mode.name(), mode.name()),
        );
        self.mode = mode;
        if mode == FlightMode::Mission && self.armed {
            self.begin_or_resume_mission();
        }
        Ok(())
    }

    fn pause_mission(&mut self) {
        if self.mission_state == MissionState::Active {
            self.mission_state = MissionState::Paused;
            self.mission_paused_at_s = Some(self.now_s);
            self.event(
                Severity::Info,
                format!("Mission paused at item {}", self.mission_current),
            );
        }
    }

    /// In MISSION mode and armed: begin a mission not started yet at its current item, or
    /// resume a paused one (mission time continues where it stopped).
    fn begin_or_resume_mission(&mut self) {
        match self.mission_state {
            MissionState::NotStarted => {
                self.mission_started_s = self.now_s;
                self.mission_paused_at_s = None;
                self.mission_state = MissionState::Active;
                let from = self.mission_current;
                self.release_for_mission();
                self.event(Severity::Info, format!("Mission started at item {from}"));
            }
            MissionState::Paused => {
                if let Some(at) = self.mission_paused_at_s.take() {
                    self.mission_started_s += (self.now_s - at).max(0.0);
                }
                self.mission_state = MissionState::Active;
                self.release_for_mission();
                self.event(
                    Severity::Info,
                    format!("Mission resumed at item {}", self.mission_current),
                );
            }
            MissionState::NoMission | MissionState::Active | MissionState::Complete => {}
        }
    }

    fn release_for_mission(&mut self) {
        if !self.released {
            self.released = true;
            self.event(Severity::Info, "Mission start: released");
        }
    }

    /// Manual blower flow (kg/s), only in MANUAL mode.
    pub fn manual_blower(&mut self, flow_kgs: f64) -> Result<(), Refusal> {
        let max = self.params.blower_max_flow_kgs;
        if !flow_kgs.is_finite() || flow_kgs.abs() > max {
            return Err(Refusal::FlowOutOfRange {
                value: flow_kgs,
                max,
            });
        }
        if self.mode != FlightMode::Manual {
            return Err(Refusal::NotManual);
        }
        self.manual_blower_kgs = flow_kgs;
        Ok(())
    }

    /// Validates and installs a mission. The previous mission stays on error.
    pub fn set_mission(&mut self, items: Vec<MissionItem>) -> Result<(), Refusal> {
        self.replace_mission(items)
            .map_err(|e| Refusal::Mission(e.to_string()))
    }

    /// Validates `items` against [`Self::limits`] and, only if they are valid, replaces the
    /// mission (the error keeps its item number and `MAV_MISSION_RESULT`). The new mission
    /// starts at item 0; in MISSION mode and armed it is flown at once. An empty list clears
    /// the mission.
    pub fn replace_mission(&mut self, items: Vec<MissionItem>) -> Result<(), MissionError> {
        let plan = validate(&items, &self.limits())?;
        if items.is_empty() {
            self.clear_mission();
            return Ok(());
        }
        self.install_plan(items, plan);
        Ok(())
    }

    /// The check [`Self::replace_mission`] makes, without installing anything.
    pub fn check_mission(&self, items: &[MissionItem]) -> Result<Plan, MissionError> {
        validate(items, &self.limits())
    }

    fn install_plan(&mut self, items: Vec<MissionItem>, plan: Plan) {
        // `Settings::executor` was validated when the settings were made; should it ever be
        // invalid, fall back to the defaults rather than lose the mission.
        let exec = Executor::new(plan.clone(), self.settings.executor).unwrap_or_else(|e| {
            self.event(
                Severity::Error,
                format!("{e}: mission uses the default acceptance"),
            );
            Executor::new(plan, ExecutorConfig::default())
                .expect("the default executor config is valid")
        });
        let n = items.len();
        let replacing = self.mission_state != MissionState::NoMission;
        self.mission_items = items;
        self.mission = Some(exec);
        self.mission_current = 0;
        self.mission_state = MissionState::NotStarted;
        self.mission_paused_at_s = None;
        self.event(
            Severity::Info,
            if replacing {
                format!("Mission of {n} items accepted, replacing the previous one")
            } else {
                format!("Mission of {n} items accepted")
            },
        );
        if self.mode == FlightMode::Mission && self.armed {
            self.begin_or_resume_mission();
        }
    }

    /// Clears the mission (MISSION_CLEAR_ALL). In MISSION mode the vehicle switches to
    /// ALTHOLD and holds the target it had.
    pub fn clear_mission(&mut self) {
        let had = !self.mission_items.is_empty();
        self.mission_items.clear();
        self.mission = None;
        self.mission_state = MissionState::NoMission;
        self.mission_current = 0;
        self.mission_paused_at_s = None;
        if self.mode == FlightMode::Mission {
            self.event(Severity::Info, "Mode MISSION -> ALTHOLD (mission cleared)");
            self.mode = FlightMode::AltitudeHold;
        }
        if had {
            self.event(Severity::Info, "Mission cleared");
        }
    }

    /// MISSION_START: releases the vehicle if held and flies the mission from item 0.
    pub fn start_mission(&mut self) -> Result<(), Refusal> {
        if self.mission.is_none() || self.mission_items.is_empty() {
            return Err(Refusal::NoMission);
        }
        if !self.armed {
            return Err(Refusal::NotArmed);
        }
        if self.mission_state == MissionState::Active && self.mode == FlightMode::Mission {
            return Ok(()); // idempotent
        }
        if let Some(m) = &mut self.mission {
            let _ = m.set_current(0);
        }
        self.mission_current = 0;
        self.mission_started_s = self.now_s;
        self.mission_paused_at_s = None;
        self.mission_state = MissionState::Active;
        if !self.released {
            self.released = true;
            self.event(Severity::Info, "Mission start: released");
        }
        if self.mode != FlightMode::Mission {
            self.event(
                Severity::Info,
                format!("Mode {} -> MISSION", self.mode.name()),
            );
            self.mode = FlightMode::Mission;
        }
        Ok(())
    }

    /// MISSION_SET_CURRENT: continue at item `seq` (it begins at the next control step;
    /// jump counters restart). A complete mission becomes active again in MISSION mode,
    /// paused otherwise.
    pub fn set_mission_current(&mut self, seq: u16) -> Result<(), Refusal> {
        let m = self.mission.as_mut().ok_or(Refusal::NoMission)?;
        m.set_current(seq)
            .map_err(|e| Refusal::Mission(e.to_string()))?;
        self.mission_current = seq;
        if self.mission_state == MissionState::Complete {
            if self.mode == FlightMode::Mission {
                self.mission_state = MissionState::Active;
            } else {
                self.mission_state = MissionState::Paused;
                self.mission_paused_at_s = Some(self.now_s);
            }
        }
        Ok(())
    }

    /// The simulator link was lost (true) or came back (false).
    pub fn set_link_lost(&mut self, lost: bool) {
        if lost != self.link_lost {
            self.link_lost = lost;
            if lost {
                self.event(
                    Severity::Critical,
                    "Sensor link lost: failsafe, blower stopped",
                );
            } else {
                self.event(Severity::Notice, "Sensor link restored: resuming");
            }
        }
    }

    pub fn link_lost(&self) -> bool {
        self.link_lost
    }

    // ---- The control pipeline ----
    /// Feeds one set of sensor readings; returns the actuator command to hold. The sensor
    /// check comes first: a rejected sample gets the held command and changes nothing else
    /// (see the product rules).
    pub fn on_measurements(&mut self, m: &Measurements) -> ActuatorCommand {
        match self.sensors.check(m) {
            Verdict::Rejected(_) => return self.hold_rejected(),
            Verdict::NewSession { previous_s } => self.begin_sensor_session(m.time_s, previous_s),
            Verdict::Adopted | Verdict::Repeat => {}
        }
        self.now_s = m.time_s;
        if self.sensor_failsafe {
            self.sensor_failsafe = false;
            self.event(Severity::Notice, "Sensor data valid again: resuming");
        }
        let Some(est) = self.estimator.update(m) else {
            return self.command;
        };
        let sample_dt = self
            .last_sample_s
            .map_or(0.0, |t| (est.time_s - t).max(0.0));
        self.last_sample_s = Some(est.time_s);
        let due = match self.last_control_s {
            None => true,
            Some(t) => est.time_s - t >= self.settings.control_period_s - 1e-9,
        };
        if due {
            self.control(&est);
        }
        self.protect(&est, m.blower_flow_kgs, sample_dt)
    }

    /// A rejected sample: the held command, or a stopped blower in the sensor failsafe.
    fn hold_rejected(&mut self) -> ActuatorCommand {
        if self.sensors.in_failsafe() && !self.sensor_failsafe {
            self.sensor_failsafe = true;
            self.event(
                Severity::Critical,
                format!(
                    "Sensor data rejected {FAILSAFE_REJECTIONS}x in a row: failsafe, blower stopped"
                ),
            );
        }
        if self.sensor_failsafe {
            self.command.blower_cmd_kgs = 0.0;
        }
        self.command
    }

    /// The first sample of a new sensor session at `time_s`; the old one ended at
    /// `previous_s`. See the product rules for what is kept and what restarts.
    fn begin_sensor_session(&mut self, time_s: f64, previous_s: f64) {
        let offset_s = time_s - previous_s;
        self.estimator.restart_session();
        self.mission_started_s += offset_s;
        if let Some(at) = &mut self.mission_paused_at_s {
            *at += offset_s;
        }
        self.last_control_s = self.last_control_s.map(|t| t + offset_s);
        self.last_sample_s = self.last_sample_s.map(|t| t + offset_s);
        self.last_protection_event_s += offset_s;
        self.reach.shift_time(offset_s);
        self.now_s = time_s;
        self.event(
            Severity::Warning,
            format!("Sensor clock restarted ({previous_s:.1} s -> {time_s:.1} s): new session"),
        );
    }

    /// One control period: mission executor, then the controller (or the manual command).
    fn control(&mut self, est: &Estimate) {
        let dt = self
            .last_control_s
            .map_or(self.settings.control_period_s, |t| est.time_s - t);
        self.last_control_s = Some(est.time_s);

        if self.mode == FlightMode::Mission
            && self.mission_state == MissionState::Active
            && let Some(exec) = &mut self.mission
        {
            {
                let out = exec.step(
                    est.time_s - self.mission_started_s,
                    est.altitude_m,
                    est.vertical_speed_mps,
                );
                if let Some(t) = out.target_altitude_m {
                    let min = self.params.landing_altitude_m();
                    self.target_altitude_m = Some(t.max(min));
                }
                for seq in &out.reached {
                    self.events.push(Event {
                        time_s: self.now_s,
                        severity: Severity::Info,
                        text: format!("Mission item {seq} reached"),
                    });
                }
                self.reached.extend_from_slice(&out.reached);
                if let Some(c) = out.current_seq {
                    self.mission_current = c;
                }
                if out.finished {
                    self.mission_state = MissionState::Complete;
                    self.event(Severity::Info, "Mission complete");
                }
            }
        }

        let flying = self.flying();
        let (raw, output) = match (self.mode, self.target_altitude_m) {
            _ if !flying => (0.0, ControlOutput::default()),
            (FlightMode::Manual, _) => (self.manual_blower_kgs, ControlOutput::default()),
            (_, Some(target)) => {
                let out = self.controller.step(est, target, dt);
                (out.blower_cmd_kgs, out)
            }
            (_, None) => (0.0, ControlOutput::default()),
        };
        self.output = output;
        self.raw_cmd_kgs = raw;
        if flying
            && self.mode != FlightMode::Manual
            && let Some(target) = self.target_altitude_m
        {
            let ceiling = CascadeConfig::default().working_ceiling_pa(&self.params, est);
            if let Some(msg) =
                self.reach
                    .update(est, target, ceiling, self.settings.executor.acceptance_m)
            {
                self.event(Severity::Warning, msg);
            }
        }
    }

    fn flying(&self) -> bool {
        self.released && self.armed && !self.link_lost
    }

    /// The last stage, at every sample: envelope protection on the held command.
    fn protect(&mut self, est: &Estimate, flow_kgs: f64, dt_s: f64) -> ActuatorCommand {
        let dp_per_kg_pa =
            balloon_physics::atmosphere::R_AIR_JKGK * est.air_temperature_k / self.params.volume_m3;
        let ambient_rate_pa_s = -est.ambient_density_kgm3
            * balloon_physics::atmosphere::Atmosphere::gravity_mps2(est.altitude_m)
            * est.vertical_speed_mps;
        let (cmd, action) = self.protection.apply(
            self.raw_cmd_kgs,
            est.dp_pa,
            est.ballonet_air_kg,
            flow_kgs,
            dp_per_kg_pa,
            ambient_rate_pa_s,
            dt_s,
        );
        // Reported when protection starts acting, at most once per PROTECTION_EVENT_GAP_S of
        // flight time: near the limit it can toggle every sample.
        if action != self.protection_action
            && matches!(action, ProtectionAction::Deflate | ProtectionAction::Hold)
            && est.time_s - self.last_protection_event_s >= PROTECTION_EVENT_GAP_S
        {
            self.last_protection_event_s = est.time_s;
            let sev = if action == ProtectionAction::Deflate {
                Severity::Error
            } else {
                Severity::Warning
            };
            self.event(sev, format!("Envelope protection: {}", action.describe()));
        }
        self.protection_action = action;
        // Disarmed or link lost: blower stopped unless protection must deflate.
        let cmd = if self.flying() || action == ProtectionAction::Deflate {
            cmd
        } else {
            0.0
        };
        self.command = ActuatorCommand {
            blower_cmd_kgs: cmd,
            release: self.released,
        };
        self.command
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::item::{cmd, frame};

    /// Readings of a vehicle standing at `altitude_m` at time `time_s`.
    fn readings(time_s: f64, altitude_m: f64) -> Measurements {
        let atm = balloon_physics::atmosphere::Atmosphere::standard();
        let state = atm.at(altitude_m);
        Measurements {
            time_s,
            static_pressure_pa: state.pressure_pa,
            dp_pa: 100.0,
            helium_temperature_k: state.temperature_k,
            air_temperature_k: state.temperature_k,
            ambient_temperature_k: state.temperature_k,
            gps_altitude_m: altitude_m,
            gps_velocity_down_mps: 0.0,
            blower_flow_kgs: 0.0,
        }
    }

    fn item(seq: u16, command: u16, p1: f32, z: f32) -> MissionItem {
        MissionItem {
            seq,
            frame: if command == cmd::DO_CHANGE_ALTITUDE || command == cmd::NAV_DELAY {
                frame::MISSION
            } else {
                frame::GLOBAL
            },
            command,
            autocontinue: true,
            param1: p1,
            z,
            ..Default::default()
        }
    }

    /// Change to 15 km, wait 100 s, change to 12 km.
    fn timed() -> Vec<MissionItem> {
        vec![
            item(0, cmd::DO_CHANGE_ALTITUDE, 15_000.0, 0.0),
            item(1, cmd::NAV_DELAY, 100.0, 0.0),
            item(2, cmd::DO_CHANGE_ALTITUDE, 12_000.0, 0.0),
        ]
    }

    fn autopilot() -> Autopilot {
        Autopilot::new(VehicleParams::default(), Settings::default())
    }

    // ---- Sensor trust (issue "Trust", item 1) ----
    use crate::sensor_check::{RejectReason, SESSION_SAMPLES};

    /// Sample period of the sensor-trust flights, s (the simulator's 10 Hz).
    const DT_S: f64 = 0.1;

    /// Armed, released, holding 15 km, at 15 km.
    fn flying_at_15_km() -> Autopilot {
        let mut ap = autopilot();
        ap.arm(true).unwrap();
        ap.takeoff(15_000.0).unwrap();
        ap
    }

    /// Samples `from..to` (sample numbers at `DT_S`) of a vehicle at `altitude_m`, with the
    /// clock starting at `t0_s`; returns the commands. So that the command has something to
    /// respond to, the envelope reads 500 Pa (at its limit) over samples 600..700.
    fn fly(ap: &mut Autopilot, t0_s: f64, from: u32, to: u32, altitude_m: f64) -> Vec<f64> {
        (from..to)
            .map(|k| {
                let mut m = readings(t0_s + f64::from(k) * DT_S, altitude_m);
                if (600..700).contains(&k) {
                    m.dp_pa = 500.0;
                }
                ap.on_measurements(&m).blower_cmd_kgs
            })
            .collect()
    }

    /// Flies `bad` in the middle of a flight and the same flight without it: everything
    /// after it is the same, sample for sample, and the command responds to the new target.
    fn a_bad_frame_changes_nothing(bad: Measurements, reason: RejectReason) {
        let (mut with, mut without) = (flying_at_15_km(), flying_at_15_km());
        let a = fly(&mut with, 0.0, 0, 300, 15_000.0);
        let b = fly(&mut without, 0.0, 0, 300, 15_000.0);
        assert_eq!(a, b);
        let held = *with.command();
        assert_eq!(with.on_measurements(&bad), held, "the held command");
        assert_eq!(with.time_s(), 299.0 * DT_S, "the flight clock did not move");
        assert_eq!(with.last_sample().map(|v| v.adopted()), Some(false));
        assert_eq!(with.sensor_check().count(reason), 1, "{bad:?}");
        assert!(!with.sensors_healthy());
        let a = fly(&mut with, 0.0, 300, 1_200, 15_000.0);
        let b = fly(&mut without, 0.0, 300, 1_200, 15_000.0);
        assert_eq!(a, b, "the flight goes on as if the frame had never come");
        assert_eq!(with.estimate(), without.estimate());
        assert_eq!(with.time_s(), without.time_s());
        assert_eq!(
            (a[299], a[300], a[400]),
            (0.5, -0.5, 0.5),
            "the blower command responds to the envelope pressure"
        );
        assert!(with.sensors_healthy(), "healthy again 10 s later");
        assert_eq!(with.sensor_check().total_rejected(), 1);
        let events = |ap: &mut Autopilot| {
            ap.take_events()
                .into_iter()
                .map(|e| (e.time_s, e.text))
                .collect::<Vec<_>>()
        };
        assert_eq!(events(&mut with), events(&mut without));
    }

    #[test]
    fn a_far_future_frame_mid_flight_is_rejected_and_the_flight_goes_on() {
        // time_usec = now + 10^12 us.
        a_bad_frame_changes_nothing(readings(30.0 + 1e6, 15_000.0), RejectReason::TimeJump);
    }

    #[test]
    fn an_all_ones_time_usec_mid_flight_is_rejected_and_the_flight_goes_on() {
        a_bad_frame_changes_nothing(
            readings(u64::MAX as f64 / 1e6, 15_000.0),
            RejectReason::TimeImplausible,
        );
    }

    #[test]
    fn a_single_backwards_spike_is_rejected_and_the_old_session_continues() {
        a_bad_frame_changes_nothing(readings(0.0, 15_000.0), RejectReason::TimeBackwards);
    }

    #[test]
    fn out_of_range_readings_are_rejected_and_counted() {
        let spoilt = |f: fn(&mut Measurements)| {
            let mut m = readings(30.0, 15_000.0);
            f(&mut m);
            m
        };
        a_bad_frame_changes_nothing(
            spoilt(|m| m.static_pressure_pa = -5.0),
            RejectReason::StaticPressureRange,
        );
        a_bad_frame_changes_nothing(spoilt(|m| m.dp_pa = 1e9), RejectReason::DpRange);
        a_bad_frame_changes_nothing(
            spoilt(|m| m.air_temperature_k = 0.0),
            RejectReason::TemperatureRange,
        );
        a_bad_frame_changes_nothing(
            spoilt(|m| m.gps_altitude_m = 2.1e6),
            RejectReason::GnssAltitudeRange,
        );
        a_bad_frame_changes_nothing(
            spoilt(|m| m.gps_velocity_down_mps = -327.68),
            RejectReason::GnssVerticalSpeedRange,
        );
        a_bad_frame_changes_nothing(
            spoilt(|m| m.blower_flow_kgs = f64::NAN),
            RejectReason::BlowerFlowRange,
        );
        a_bad_frame_changes_nothing(
            spoilt(|m| m.gps_altitude_m = 16_000.0),
            RejectReason::GnssAltitudeJump,
        );
        a_bad_frame_changes_nothing(
            spoilt(|m| m.static_pressure_pa *= 2.0),
            RejectReason::StaticPressureJump,
        );
    }

    #[test]
    fn rejections_are_reported_once_per_reason_with_their_count() {
        let mut ap = flying_at_15_km();
        fly(&mut ap, 0.0, 0, 10, 15_000.0);
        for _ in 0..3 {
            ap.on_measurements(&readings(1e6, 15_000.0));
        }
        let mut m = readings(1.0, 15_000.0);
        m.dp_pa = f64::INFINITY;
        ap.on_measurements(&m);
        let r = ap.take_sensor_rejections();
        let got: Vec<_> = r.iter().map(|r| (r.reason, r.count)).collect();
        assert_eq!(
            got,
            [(RejectReason::TimeJump, 3), (RejectReason::DpRange, 1)]
        );
        assert_eq!(
            ap.sensor_check().last_rejection().map(|r| r.reason),
            Some(RejectReason::DpRange)
        );
        assert!(ap.take_sensor_rejections().is_empty());
    }

    #[test]
    fn a_clock_restarted_at_0_is_a_new_session_resumed_at_once() {
        // Defect 2: a new simulator after 1000 s of flight; its clock starts at 0, and its
        // balloon is at 14 km.
        let mut ap = flying_at_15_km();
        fly(&mut ap, 0.0, 0, 10_000, 15_000.0);
        let old_s = 9_999.0 * DT_S;
        assert_eq!(ap.time_s(), old_s);
        ap.take_events();
        let mut t = 0.0;
        for k in 1..=SESSION_SAMPLES {
            ap.on_measurements(&readings(t, 14_000.0));
            if k < SESSION_SAMPLES {
                assert_eq!(ap.time_s(), old_s, "sample {k} is not adopted yet");
                t += DT_S;
            }
        }
        assert_eq!(ap.time_s(), t, "adopted at sample {SESSION_SAMPLES}");
        assert_eq!(ap.sensor_check().session(), 1);
        let est = *ap.estimate().unwrap();
        assert_eq!(est.time_s, t);
        assert!(
            (est.altitude_m - 14_000.0).abs() < 5.0,
            "the filter restarted from the new fix: {}",
            est.altitude_m
        );
        let events = ap.take_events();
        assert!(
            events
                .iter()
                .any(|e| e.text.contains("new session") && e.time_s == t),
            "{events:?}"
        );
        // Kept: arming, release, mode and target; the controller runs on the new clock.
        assert!(ap.is_armed() && ap.is_released());
        assert_eq!(ap.mode(), FlightMode::AltitudeHold);
        assert_eq!(ap.target_altitude_m(), Some(15_000.0));
        let before = ap.control_output().commanded_vertical_speed_mps;
        for k in 1..=20 {
            ap.on_measurements(&readings(t + f64::from(k) * DT_S, 14_000.0));
        }
        assert!(ap.estimate().unwrap().time_s > t);
        assert_ne!(
            ap.control_output().commanded_vertical_speed_mps,
            before,
            "the controller works on the new estimate"
        );
        assert!(ap.command().blower_cmd_kgs.is_finite());
    }

    #[test]
    fn mission_time_continues_across_a_new_sensor_session() {
        let mut ap = autopilot();
        ap.set_mission(timed()).unwrap();
        ap.arm(true).unwrap();
        ap.on_measurements(&readings(1_000.0, 10.0));
        ap.set_mode(FlightMode::Mission).unwrap();
        for k in 1..=50 {
            ap.on_measurements(&readings(1_000.0 + f64::from(k), 10.0));
        }
        assert_eq!(ap.target_altitude_m(), Some(15_000.0));
        // The clock restarts at 0 (1 Hz samples): adopted at the fifth sample, t = 4.
        let restart = f64::from(SESSION_SAMPLES - 1);
        for k in 0..=restart as u32 + 40 {
            ap.on_measurements(&readings(f64::from(k), 10.0));
        }
        assert_eq!(ap.sensor_check().session(), 1);
        // 50 s of the 100 s delay were flown; about 50 remain after the restart.
        assert_eq!(
            ap.target_altitude_m(),
            Some(15_000.0),
            "the delay is not over"
        );
        for k in restart as u32 + 41..=restart as u32 + 55 {
            ap.on_measurements(&readings(f64::from(k), 10.0));
        }
        assert_eq!(ap.target_altitude_m(), Some(12_000.0));
        assert_eq!(ap.mission_state(), MissionState::Complete);
    }

    #[test]
    fn data_rejected_for_20_samples_stops_the_blower_until_good_data_returns() {
        let mut ap = flying_at_15_km();
        fly(&mut ap, 0.0, 0, 300, 15_000.0);
        ap.take_events();
        let mut m = readings(30.0, 15_000.0);
        m.dp_pa = f64::NAN;
        let mut last = 0.0;
        for _ in 0..crate::sensor_check::FAILSAFE_REJECTIONS {
            last = ap.on_measurements(&m).blower_cmd_kgs;
        }
        assert!(ap.sensor_failsafe());
        assert_eq!(last, 0.0, "blower stopped");
        let e = ap.take_events();
        assert_eq!(e.len(), 1, "{e:?}");
        assert_eq!(e[0].severity, Severity::Critical);
        ap.on_measurements(&readings(30.0, 15_000.0));
        assert!(!ap.sensor_failsafe());
        assert!(ap.take_events()[0].text.contains("resuming"));
    }

    #[test]
    fn mission_mode_then_arm_begins_the_mission_and_releases() {
        let mut ap = autopilot();
        ap.set_mission(timed()).unwrap();
        ap.set_mode(FlightMode::Mission).unwrap();
        assert_eq!(ap.mission_state(), MissionState::NotStarted);
        assert!(!ap.is_released(), "disarmed: nothing starts");
        ap.arm(true).unwrap();
        assert_eq!(ap.mission_state(), MissionState::Active);
        assert!(ap.is_released());
    }

    #[test]
    fn arm_then_mission_mode_begins_at_the_current_item() {
        let mut ap = autopilot();
        ap.set_mission(timed()).unwrap();
        ap.set_mission_current(2).unwrap();
        ap.arm(true).unwrap();
        assert!(!ap.is_released(), "arming alone does not release");
        ap.set_mode(FlightMode::Mission).unwrap();
        assert_eq!(ap.mission_state(), MissionState::Active);
        ap.on_measurements(&readings(0.0, 10.0));
        ap.on_measurements(&readings(1.0, 10.0));
        assert_eq!(ap.target_altitude_m(), Some(12_000.0), "item 2, not item 0");
    }

    #[test]
    fn paused_time_does_not_count_as_mission_time() {
        let mut ap = autopilot();
        ap.set_mission(timed()).unwrap();
        ap.arm(true).unwrap();
        ap.set_mode(FlightMode::Mission).unwrap();
        let mut t = 0.0;
        let mut fly_until = |ap: &mut Autopilot, end: f64| {
            while t <= end {
                ap.on_measurements(&readings(t, 10.0));
                t += 1.0;
            }
        };
        fly_until(&mut ap, 50.0);
        assert_eq!(ap.target_altitude_m(), Some(15_000.0));
        ap.set_mode(FlightMode::AltitudeHold).unwrap();
        assert_eq!(ap.mission_state(), MissionState::Paused);
        fly_until(&mut ap, 200.0);
        assert_eq!(ap.target_altitude_m(), Some(15_000.0), "held while paused");
        ap.set_mode(FlightMode::Mission).unwrap();
        assert_eq!(ap.mission_state(), MissionState::Active);
        // 51 s of the 100 s delay were flown before the pause: 49 s remain after t = 201.
        fly_until(&mut ap, 245.0);
        assert_eq!(
            ap.target_altitude_m(),
            Some(15_000.0),
            "the delay is not over"
        );
        fly_until(&mut ap, 255.0);
        assert_eq!(ap.target_altitude_m(), Some(12_000.0));
        assert_eq!(ap.mission_state(), MissionState::Complete);
    }

    #[test]
    fn an_invalid_mission_leaves_the_old_one_in_force() {
        let mut ap = autopilot();
        ap.set_mission(timed()).unwrap();
        let mut bad = timed();
        bad[2].param1 = 90_000.0;
        let err = ap.replace_mission(bad).unwrap_err();
        assert_eq!(err.item(), Some(2));
        assert_eq!(ap.mission_items(), &timed()[..]);
        assert_eq!(ap.mission_state(), MissionState::NotStarted);
    }

    #[test]
    fn a_new_mission_in_flight_is_flown_from_item_0_and_a_clear_holds_the_target() {
        let mut ap = autopilot();
        ap.set_mission(timed()).unwrap();
        ap.arm(true).unwrap();
        ap.set_mode(FlightMode::Mission).unwrap();
        ap.on_measurements(&readings(0.0, 10.0));
        ap.on_measurements(&readings(1.0, 10.0));
        let new = vec![item(0, cmd::DO_CHANGE_ALTITUDE, 11_000.0, 0.0)];
        ap.replace_mission(new).unwrap();
        assert_eq!(ap.mission_state(), MissionState::Active);
        ap.on_measurements(&readings(2.0, 10.0));
        assert_eq!(ap.target_altitude_m(), Some(11_000.0));
        ap.clear_mission();
        assert_eq!(ap.mode(), FlightMode::AltitudeHold);
        assert_eq!(ap.mission_state(), MissionState::NoMission);
        assert_eq!(ap.target_altitude_m(), Some(11_000.0));
        assert_eq!(ap.set_mode(FlightMode::Mission), Err(Refusal::NoMission));
    }
}
