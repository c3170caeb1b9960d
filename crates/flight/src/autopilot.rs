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
//! - Failsafes ([`crate::failsafe`]: ground-station link, GNSS, blower; the sensor link and
//!   the sensor failsafe above) are checked at every adopted sample (the ground-station link
//!   on the vehicle's timer, in wall time). Their action is taken once when the failure
//!   begins and only in flight; each begins and ends with an event. A GNSS loss is flown on
//!   the barometer ([`crate::estimator`]); a blower failure with `FS_BLOW_ACT` = stop stops
//!   the blower (even against the envelope protection: a reversed blower would inflate)
//!   until the operator sets `FS_BLOW_ACT` back to report.
//! - The geofence ([`crate::fence`]) is checked on every adopted sample with a GNSS
//!   horizontal fix while the vehicle is released and not terminated. Entering a breach
//!   takes the `GF_ACTION` ([`FenceAction`]) once: none, a warning, or a flight termination;
//!   leaving it is reported and re-arms the action. A breach on the ground (held) is only
//!   reported. A new fence replaces the old one only once complete and valid
//!   ([`Autopilot::replace_fence`]).
//! - Flight termination ([`Autopilot::terminate`], the one entry for the command
//!   `MAV_CMD_DO_FLIGHTTERMINATION`, the fence action and the failsafes) cuts the pod away
//!   under its parachute. It is irreversible for the flight: the cut is latched in every
//!   later [`ActuatorCommand`], the blower is off, requests that would fly (arm, takeoff,
//!   targets, modes, manual blower, mission start or set-current) are refused with
//!   [`Refusal::Terminated`]; disarming is allowed. At the cut the landing point is predicted
//!   ([`crate::landing`]) from the estimated position and the winds observed while released
//!   (recorded on every adopted sample with a fix until the cut) and reported.

use serde::Serialize;

use crate::control::cascade::CascadeConfig;
use crate::control::protection::{EnvelopeProtection, ProtectionAction};
use crate::control::reach::ReachMonitor;
use crate::control::{ControlOutput, Controller, ControllerKind};
use crate::estimator::{Estimate, Estimator, Measurements};
use crate::failsafe::{
    BlowerAction, BlowerSample, FailsafeAction, FailsafeConfig, Failsafes, Transition,
};
use crate::fence::{Breach, Fence, FenceError, LatLon, validate_fence};
use crate::landing::{LandingPrediction, Parachute, WindLog, predict_landing};
use crate::mission::{
    Executor, ExecutorConfig, MissionError, MissionItem, MissionLimits, Plan, near_start_targets,
    validate,
};
use crate::sensor_check::{
    FAILSAFE_REJECTIONS, RejectionReport, SensorCheck, SensorLimits, Verdict,
};
use crate::vehicle::VehicleParams;

/// Shortest flight time between two envelope-protection events, s.
const PROTECTION_EVENT_GAP_S: f64 = 30.0;
/// Items completing at once that a new mission's events name one by one; the rest are
/// counted in one more event (a STATUSTEXT each: a long list would flood a radio link).
const NEAR_START_REPORTED: usize = 3;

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
    #[error("flight terminated: the pod is cut away")]
    Terminated,
}

/// What the vehicle does when it breaches its geofence: the `GF_ACTION` parameter, with
/// PX4's numbers. PX4's 2 (hold), 3 (return) and 5 (land) are refused as parameter values:
/// a balloon holds its altitude anyway and cannot steer back; "land" is what 4 does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FenceAction {
    /// 0: nothing (the breach is reported once all the same).
    None,
    /// 1: a warning (STATUSTEXT WARNING) at each breach.
    #[default]
    Warning,
    /// 4: flight termination at a breach in flight.
    Terminate,
}

impl FenceAction {
    /// From the parameter's value (PX4 numbering); `None` for values this vehicle refuses.
    pub fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Self::None),
            1 => Some(Self::Warning),
            4 => Some(Self::Terminate),
            _ => None,
        }
    }

    pub fn code(self) -> u8 {
        match self {
            Self::None => 0,
            Self::Warning => 1,
            Self::Terminate => 4,
        }
    }
}

/// Why the flight was terminated.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TerminationCause {
    /// `MAV_CMD_DO_FLIGHTTERMINATION` from an operator.
    Command,
    /// A geofence breach with `GF_ACTION` 4; the text says which zone.
    Geofence(String),
    /// A failsafe chose termination; the text names it.
    Failsafe(String),
}

impl std::fmt::Display for TerminationCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Command => write!(f, "operator command"),
            Self::Geofence(z) => write!(f, "geofence breach, {z}"),
            Self::Failsafe(w) => write!(f, "failsafe: {w}"),
        }
    }
}

/// A flight termination, as it happened.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Termination {
    /// Flight time of the cut, s.
    pub time_s: f64,
    pub cause: TerminationCause,
    /// The estimated position at the cut (none without a GNSS fix).
    pub position: Option<LatLon>,
    /// The estimated altitude at the cut, m AMSL.
    pub altitude_m: f64,
    /// The predicted landing (none without a fix).
    pub predicted_landing: Option<LandingPrediction>,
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
    pub failsafe: FailsafeConfig,
    /// What a geofence breach does (`GF_ACTION`).
    pub fence_action: FenceAction,
    /// Battery state of charge below which inflation is refused (`BAT_LOW_SOC`, protection
    /// rule 3); 0 turns the rule off.
    pub battery_low_soc: f64,
    /// Sun feed-forward gain (`CTL_SUN_FF`, [`crate::control::sun`]): the gases' superheat
    /// gained per degree of sun elevation through the horizon band, K/deg; 0 turns it off.
    pub sun_ff_k_per_deg: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            controller: ControllerKind::Cascade,
            control_period_s: 1.0,
            paper_threshold_pa: 20.0,
            executor: ExecutorConfig::default(),
            failsafe: FailsafeConfig::default(),
            fence_action: FenceAction::default(),
            battery_low_soc: 0.15,
            sun_ff_k_per_deg: 0.0,
        }
    }
}

/// What the core asks of the hardware.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ActuatorCommand {
    pub blower_cmd_kgs: f64,
    /// Release the launch hold (latched once set).
    pub release: bool,
    /// Cut the pod away (flight termination; latched once set).
    pub cut: bool,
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
    /// The latest battery state of charge ([`Self::set_battery_soc`]).
    battery_soc: Option<f64>,
    /// UTC of the latest sample, s since the Unix epoch ([`Self::set_utc`]).
    utc_unix_s: Option<f64>,
    /// The sun feed-forward's latest predicted heating rate, K/s.
    sun_heating_rate_kps: f64,
    events: Vec<Event>,
    now_s: f64,
    link_lost: bool,
    reach: ReachMonitor,
    failsafes: Failsafes,
    fence_items: Vec<MissionItem>,
    fence: Fence,
    /// The breach the vehicle is in, if any.
    breach: Option<Breach>,
    /// Winds observed while released, before a termination.
    winds: WindLog,
    termination: Option<Termination>,
}

/// The horizontal wind at the vehicle ([`Autopilot::wind_estimate`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindEstimate {
    /// Time of the estimate it comes from, s.
    pub time_s: f64,
    /// Wind towards the north and the east (where the air moves), m/s.
    pub north_mps: f64,
    pub east_mps: f64,
    /// Altitude of the estimate, m AMSL.
    pub altitude_m: f64,
}

impl WindEstimate {
    /// Horizontal speed, m/s.
    pub fn speed_mps(&self) -> f64 {
        self.north_mps.hypot(self.east_mps)
    }

    /// Meteorological direction: where the wind blows *from*, deg clockwise from north in
    /// [0, 360) (a wind towards the east is from 270).
    pub fn from_direction_deg(&self) -> f64 {
        (-self.east_mps)
            .atan2(-self.north_mps)
            .to_degrees()
            .rem_euclid(360.0)
    }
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
                cut: false,
            },
            protection_action: ProtectionAction::None,
            last_protection_event_s: f64::NEG_INFINITY,
            battery_soc: None,
            utc_unix_s: None,
            sun_heating_rate_kps: 0.0,
            events: Vec::new(),
            now_s: 0.0,
            link_lost: false,
            reach: ReachMonitor::default(),
            failsafes: Failsafes::new(),
            fence_items: Vec::new(),
            fence: Fence::default(),
            breach: None,
            winds: WindLog::default(),
            termination: None,
        }
        .with_gnss_timeout()
    }

    fn with_gnss_timeout(mut self) -> Self {
        self.estimator.gnss_timeout_s = self.settings.failsafe.gnss_timeout_s;
        self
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

    /// The wind where the vehicle is: a released balloon drifts with the air, so its GNSS
    /// horizontal velocity is the wind (to within the lag of its drag, seconds; the balloon
    /// does not fly through the air, it only rises and sinks in it). `None` before the
    /// release (held at the launch site, the vehicle does not move with the wind) and
    /// without a GNSS fix. The same samples feed the wind log of the landing prediction.
    pub fn wind_estimate(&self) -> Option<WindEstimate> {
        if !self.released {
            return None;
        }
        let est = self.estimate()?;
        let fix = est.horizontal?;
        Some(WindEstimate {
            time_s: est.time_s,
            north_mps: fix.velocity_north_mps,
            east_mps: fix.velocity_east_mps,
            altitude_m: est.altitude_m,
        })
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
    /// The fence items as uploaded (for a download) and the validated fence.
    pub fn fence_items(&self) -> &[MissionItem] {
        &self.fence_items
    }
    pub fn fence(&self) -> &Fence {
        &self.fence
    }
    /// The breach the vehicle is in now, if any.
    pub fn breach(&self) -> Option<&Breach> {
        self.breach.as_ref()
    }
    /// The flight termination, once it happened.
    pub fn termination(&self) -> Option<&Termination> {
        self.termination.as_ref()
    }
    pub fn is_terminated(&self) -> bool {
        self.termination.is_some()
    }
    /// The winds observed so far.
    pub fn winds(&self) -> &WindLog {
        &self.winds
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

    // ---- Failsafes (for the vehicle: STATUSTEXT, SYS_STATUS, HEARTBEAT) ----
    /// The ground-station link, GNSS and blower failsafes' states.
    pub fn failsafes(&self) -> &Failsafes {
        &self.failsafes
    }
    /// A failsafe of the vehicle's own systems engaged: sensor link, sensor data, GNSS,
    /// blower (`HEARTBEAT` CRITICAL). Not the ground-station link: a ground station that
    /// hears the vehicle has the link, and a script that sent one heartbeat and went quiet
    /// would otherwise see a healthy vehicle as critical ([`Failsafes::gcs_lost`] tells).
    pub fn in_failsafe(&self) -> bool {
        self.link_lost
            || self.sensor_failsafe
            || self.failsafes.gnss_lost()
            || self.failsafes.blower_fault().is_some()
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
        if settings.failsafe.blower_action == BlowerAction::Report
            && self.failsafes.blower_stopped()
        {
            self.failsafes.reset_blower();
            self.event(
                Severity::Notice,
                "Blower failure acknowledged (FS_BLOW_ACT 0): blower commanded again",
            );
        }
        self.params = params;
        self.settings = settings;
        self.estimator.set_params(params);
        self.estimator.gnss_timeout_s = settings.failsafe.gnss_timeout_s;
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
        if arm && self.is_terminated() {
            return Err(Refusal::Terminated);
        }
        if !arm && self.released && !self.is_terminated() {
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
        self.refuse_if_terminated()?;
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
        self.refuse_if_terminated()?;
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
        self.refuse_if_terminated()?;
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
        if self.is_terminated() {
            return;
        }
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
        self.refuse_if_terminated()?;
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
    /// Sets the mission (the `--mission` file, the store): see [`Self::replace_mission`].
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
        // Items that complete at once because the vehicle is already at their target when they
        // start (from home, or from the current altitude in flight): said, not refused.
        let start_m = match (self.released, self.estimate()) {
            (true, Some(e)) => e.altitude_m,
            _ => self.params.home_altitude_m,
        };
        let near = near_start_targets(&plan, start_m, self.settings.executor.acceptance_m);
        let near_texts: Vec<String> = near
            .iter()
            .take(NEAR_START_REPORTED)
            .map(ToString::to_string)
            .chain((near.len() > NEAR_START_REPORTED).then(|| {
                format!(
                    "{} more mission items are within the acceptance band of where the vehicle \
                     will be (mission check lists them)",
                    near.len() - NEAR_START_REPORTED
                )
            }))
            .collect();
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
        for text in near_texts {
            self.event(Severity::Warning, text);
        }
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
        self.refuse_if_terminated()?;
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
        self.refuse_if_terminated()?;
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

    fn refuse_if_terminated(&self) -> Result<(), Refusal> {
        if self.is_terminated() {
            Err(Refusal::Terminated)
        } else {
            Ok(())
        }
    }

    // ---- Geofence and termination ----
    /// Validates `items` as a fence and, only if valid, replaces the fence (an empty list
    /// clears it; clearing no fence says nothing). The breach state restarts: the next sample is checked against the new
    /// fence.
    pub fn replace_fence(&mut self, items: Vec<MissionItem>) -> Result<(), FenceError> {
        let fence = validate_fence(&items)?;
        let n = fence.zones.len();
        let had = !self.fence.is_empty();
        self.fence = fence;
        self.fence_items = items;
        self.breach = None;
        if n > 0 {
            self.event(Severity::Info, format!("Geofence of {n} zones accepted"));
        } else if had {
            self.event(Severity::Info, "Geofence cleared");
        }
        Ok(())
    }

    /// Flight termination: cuts the pod away (see the product rules). The one entry for
    /// the command, the geofence action and the failsafes. Returns `true` if this call
    /// terminated the flight, `false` if it was terminated already (the first cause stays).
    /// Allowed in any state, on the ground too (a cut-down on the pad drops the pod where
    /// it stands).
    pub fn terminate(&mut self, cause: TerminationCause) -> bool {
        if self.termination.is_some() {
            return false;
        }
        let est = self.estimator.estimate().copied();
        let position = est.and_then(|e| e.horizontal).map(|h| h.position());
        let altitude_m = est.map_or(self.params.home_altitude_m, |e| e.altitude_m);
        let chute = Parachute {
            mass_kg: self.params.pod_mass_kg,
            drag_area_m2: self.params.pod_descent_drag_area_m2,
        };
        let predicted_landing = position.map(|p| {
            predict_landing(
                p,
                altitude_m,
                self.params.ground_altitude_m,
                &chute,
                &self.winds,
            )
        });
        self.event(
            Severity::Emergency,
            format!("Flight termination ({cause}): pod cut away at {altitude_m:.0} m"),
        );
        match &predicted_landing {
            Some(l) => self.event(
                Severity::Alert,
                format!(
                    "Predicted landing {:.5}, {:.5} in {:.0} s, drift {:.1} km",
                    l.point.latitude_deg,
                    l.point.longitude_deg,
                    l.descent_time_s,
                    l.drift_m / 1000.0
                ),
            ),
            None => self.event(Severity::Alert, "Predicted landing unknown: no GNSS fix"),
        }
        self.termination = Some(Termination {
            time_s: self.now_s,
            cause,
            position,
            altitude_m,
            predicted_landing,
        });
        self.command.cut = true;
        self.command.blower_cmd_kgs = 0.0;
        self.raw_cmd_kgs = 0.0;
        true
    }

    /// The winds and the geofence, on an adopted sample (see the product rules).
    fn watch_position(&mut self, est: &Estimate) {
        let Some(fix) = est.horizontal else {
            return;
        };
        if self.termination.is_some() {
            return;
        }
        if self.released {
            self.winds.record(
                est.altitude_m,
                fix.velocity_north_mps,
                fix.velocity_east_mps,
            );
        }
        if self.fence.is_empty() {
            return;
        }
        let breach = self.fence.check(fix.position());
        if breach == self.breach {
            return;
        }
        match &breach {
            Some(b) => {
                let what = self.fence.describe(b);
                let at = format!("{:.5}, {:.5}", fix.latitude_deg, fix.longitude_deg);
                let action = if self.released {
                    self.settings.fence_action
                } else {
                    FenceAction::Warning
                };
                match action {
                    FenceAction::None => {
                        self.event(Severity::Notice, format!("Geofence breach: {what} at {at}"))
                    }
                    FenceAction::Warning => self.event(
                        Severity::Warning,
                        format!("Geofence breach: {what} at {at}"),
                    ),
                    FenceAction::Terminate => {
                        self.event(
                            Severity::Critical,
                            format!("Geofence breach: {what} at {at}: terminating"),
                        );
                        self.breach = breach.clone();
                        self.terminate(TerminationCause::Geofence(what));
                        return;
                    }
                }
            }
            None => self.event(Severity::Notice, "Geofence: back inside"),
        }
        self.breach = breach;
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

    /// A ground-station HEARTBEAT at wall time `wall_s` (s of the vehicle's monotonic clock).
    pub fn gcs_heartbeat(&mut self, wall_s: f64) {
        if let Some(t) = self.failsafes.gcs_heartbeat(wall_s) {
            self.failsafe_transition(t);
        }
    }

    /// The ground-station link check at wall time `wall_s` (the vehicle's timer).
    pub fn check_gcs_link(&mut self, wall_s: f64) {
        let cfg = self.settings.failsafe;
        if let Some(t) = self.failsafes.check_gcs(wall_s, &cfg) {
            self.failsafe_transition(t);
        }
    }

    /// Reports a failsafe transition and takes its action.
    fn failsafe_transition(&mut self, t: Transition) {
        let cfg = self.settings.failsafe;
        match t {
            Transition::GcsLost { silent_s } => {
                if cfg.gcs_action == FailsafeAction::Terminate && self.armed && self.released {
                    self.event(
                        Severity::Critical,
                        format!("Ground station link lost ({silent_s:.0} s silent): terminating"),
                    );
                    self.terminate(TerminationCause::Failsafe(
                        "ground-station link lost".into(),
                    ));
                    return;
                }
                let what = self.failsafe_action(cfg.gcs_action);
                self.event(
                    Severity::Critical,
                    format!("Ground station link lost ({silent_s:.0} s silent): {what}"),
                );
            }
            Transition::GcsRegained => {
                self.event(Severity::Notice, "Ground station link regained");
            }
            Transition::GnssLost => {
                let what = self.failsafe_action(cfg.gnss_action);
                let sigma = self.estimate().map_or(f64::NAN, |e| e.altitude_sigma_m);
                self.event(
                    Severity::Critical,
                    format!("GNSS lost: barometric altitude (+-{sigma:.0} m), {what}"),
                );
            }
            Transition::GnssRegained => {
                self.event(Severity::Notice, "GNSS fix regained");
            }
            Transition::BlowerFailed {
                fault,
                expected_kgs,
                measured_kgs,
            } => {
                let what = match cfg.blower_action {
                    BlowerAction::Report => "reporting only",
                    BlowerAction::Stop => "blower stopped",
                };
                self.event(
                    Severity::Critical,
                    format!(
                        "Blower failure: {} (expected {expected_kgs:.2} kg/s, measured \
                         {measured_kgs:.2} kg/s): {what}",
                        fault.describe()
                    ),
                );
            }
            Transition::BlowerRecovered => {
                self.event(
                    Severity::Notice,
                    "Blower flow agrees with the command again",
                );
            }
        }
    }

    /// Takes a link or GNSS failsafe action; says what it did.
    fn failsafe_action(&mut self, action: FailsafeAction) -> String {
        if !(self.armed && self.released) {
            return "not flying, no action".into();
        }
        let here_m = self
            .estimate()
            .map(|e| e.altitude_m)
            .or(self.target_altitude_m);
        let target_m = match action {
            FailsafeAction::Continue => {
                return if self.mode == FlightMode::Mission
                    && self.mission_state == MissionState::Active
                {
                    "continuing the mission".into()
                } else {
                    format!("continuing in {}", self.mode.name())
                };
            }
            // Termination is taken where the transition is reported (GCS link only); here
            // (the GNSS failsafe cannot be set to it) it holds.
            FailsafeAction::Hold | FailsafeAction::Terminate => here_m,
            FailsafeAction::Descend => {
                here_m.map(|h| h.min(self.settings.failsafe.safe_altitude_m))
            }
        };
        let Some(target_m) = target_m else {
            return "no altitude known, no action".into();
        };
        let l = self.limits();
        let target_m = target_m.clamp(l.min_altitude_m, l.max_altitude_m);
        self.target_altitude_m = Some(target_m);
        if self.mode != FlightMode::AltitudeHold {
            // ALTHOLD is always allowed.
            let _ = self.set_mode(FlightMode::AltitudeHold);
        }
        match action {
            FailsafeAction::Descend => format!("descending to {target_m:.0} m"),
            _ => format!("holding {target_m:.0} m"),
        }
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
        self.watch_position(&est);
        let sample_dt = self
            .last_sample_s
            .map_or(0.0, |t| (est.time_s - t).max(0.0));
        self.last_sample_s = Some(est.time_s);
        self.check_failsafes(&est, m.blower_flow_kgs, sample_dt);
        let due = match self.last_control_s {
            None => true,
            Some(t) => est.time_s - t >= self.settings.control_period_s - 1e-9,
        };
        if due {
            self.control(&est);
        }
        self.protect(&est, m.blower_flow_kgs, sample_dt)
    }

    /// The GNSS and blower failsafes at an adopted sample.
    fn check_failsafes(&mut self, est: &Estimate, flow_kgs: f64, dt_s: f64) {
        if let Some(t) = self.failsafes.gnss(est.gnss_used) {
            self.failsafe_transition(t);
        }
        let cfg = self.settings.failsafe;
        let sample = BlowerSample {
            time_s: est.time_s,
            dt_s,
            held_cmd_kgs: self.command.blower_cmd_kgs,
            measured_kgs: flow_kgs,
            air_kg: est.ballonet_air_kg,
            time_constant_s: self.params.blower_time_constant_s,
        };
        if let Some(t) = self.failsafes.blower(&sample, &cfg) {
            self.failsafe_transition(t);
        }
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
        self.failsafes.shift_time(offset_s);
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
                self.sun_heating_rate_kps = self.predicted_sun_heating_kps(est);
                self.controller
                    .set_sun_heating_rate_kps(self.sun_heating_rate_kps);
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

    /// The sun feed-forward's rate for this period, K/s: needs the gain, UTC and a
    /// horizontal fix.
    fn predicted_sun_heating_kps(&self, est: &Estimate) -> f64 {
        let gain = self.settings.sun_ff_k_per_deg;
        match (self.utc_unix_s, est.horizontal) {
            (Some(utc), Some(fix)) if gain > 0.0 => crate::control::sun::heating_rate_kps(
                gain,
                balloon_physics::utc::Utc::from_unix_s(utc),
                fix.latitude_deg,
                fix.longitude_deg,
                est.altitude_m,
            ),
            _ => 0.0,
        }
    }

    fn flying(&self) -> bool {
        self.released && self.armed && !self.link_lost && self.termination.is_none()
    }

    /// The last stage, at every sample: envelope protection on the held command.
    /// The battery's latest state of charge, [0, 1] (from the simulator's or the power
    /// system's battery monitor; `None`: no reading), for protection's low-battery rule.
    /// Engaging and releasing the rule are reported as events.
    pub fn set_battery_soc(&mut self, soc: Option<f64>) {
        self.battery_soc = soc;
        let was = self.protection.low_battery.engaged;
        let now = self
            .protection
            .low_battery
            .update(soc, self.settings.battery_low_soc);
        if now != was {
            let pct = soc.map_or(f64::NAN, |s| s * 100.0);
            if now {
                self.event(
                    Severity::Warning,
                    format!("Battery low ({pct:.0} %): inflation refused"),
                );
            } else {
                self.event(
                    Severity::Notice,
                    format!("Battery recovered ({pct:.0} %): inflation allowed"),
                );
            }
        }
    }

    /// UTC of the sample about to be given to [`Self::on_measurements`], s since the Unix
    /// epoch (the simulator's `SYSTEM_TIME` on the HIL link, the GNSS receiver's time on
    /// hardware; `None`: not known, and the sun feed-forward rests). Non-finite is `None`.
    pub fn set_utc(&mut self, utc_unix_s: Option<f64>) {
        self.utc_unix_s = utc_unix_s.filter(|t| t.is_finite());
    }

    /// The sun feed-forward's predicted heating rate of the gases at the last control
    /// period, K/s (0: off, no UTC or position, or the sun outside the horizon band).
    pub fn sun_heating_rate_kps(&self) -> f64 {
        self.sun_heating_rate_kps
    }

    /// The latest battery state of charge given to [`Self::set_battery_soc`].
    pub fn battery_soc(&self) -> Option<f64> {
        self.battery_soc
    }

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
        // Disarmed or link lost: blower stopped unless protection must deflate. A blower
        // stopped by its failsafe stays stopped; after a termination the blower is gone with
        // the balloon: always stopped.
        let cmd = if self.failsafes.blower_stopped() || self.termination.is_some() {
            0.0
        } else if self.flying() || action == ProtectionAction::Deflate {
            cmd
        } else {
            0.0
        };
        self.command = ActuatorCommand {
            blower_cmd_kgs: cmd,
            release: self.released,
            cut: self.termination.is_some(),
        };
        self.command
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wind_direction_is_where_it_blows_from() {
        let w = |north_mps, east_mps| WindEstimate {
            time_s: 0.0,
            north_mps,
            east_mps,
            altitude_m: 0.0,
        };
        assert!((w(0.0, 20.0).from_direction_deg() - 270.0).abs() < 1e-9);
        assert!((w(-5.0, 0.0).from_direction_deg() - 0.0).abs() < 1e-9);
        assert!((w(3.0, 0.0).from_direction_deg() - 180.0).abs() < 1e-9);
        assert!((w(0.0, -1.0).from_direction_deg() - 90.0).abs() < 1e-9);
        assert!((w(3.0, 4.0).speed_mps() - 5.0).abs() < 1e-12);
    }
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
            gnss_fix_age_s: 0.0,
            gps_horizontal: None,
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
    fn a_mission_whose_targets_are_where_the_vehicle_will_be_is_accepted_with_warnings() {
        // QGroundControl's simple_square.plan on this vehicle: 30 m AMSL targets, home 10 m.
        let mut ap = autopilot();
        let home = ap.params().home_altitude_m;
        let items: Vec<MissionItem> = (0..5)
            .map(|i| item(i, cmd::NAV_WAYPOINT, 0.0, (home + 20.0) as f32))
            .chain([item(5, cmd::NAV_WAYPOINT, 0.0, 15_000.0)])
            .collect();
        ap.set_mission(items).unwrap();
        let warnings: Vec<String> = ap
            .take_events()
            .into_iter()
            .filter(|e| e.severity == Severity::Warning)
            .map(|e| e.text)
            .collect();
        assert_eq!(warnings.len(), NEAR_START_REPORTED + 1, "{warnings:?}");
        assert!(
            warnings[0].starts_with("mission item 0: target 30.0 m AMSL is within the 50 m")
                && warnings[0].contains("of home (10.0 m AMSL)"),
            "{}",
            warnings[0]
        );
        assert!(
            warnings[1].contains("of item 0's target"),
            "{}",
            warnings[1]
        );
        assert!(
            warnings[3].starts_with("2 more mission items"),
            "{}",
            warnings[3]
        );
        // A mission that moves is said nothing of.
        ap.set_mission(timed()).unwrap();
        assert!(
            ap.take_events()
                .iter()
                .all(|e| e.severity != Severity::Warning)
        );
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

    // ---- Failsafes (issue 10, item 4) ----
    use crate::failsafe::{BlowerAction, BlowerFault, FailsafeAction, FailsafeConfig};

    fn with_failsafe(cfg: FailsafeConfig) -> Autopilot {
        Autopilot::new(
            VehicleParams::default(),
            Settings {
                failsafe: cfg,
                ..Settings::default()
            },
        )
    }

    /// Flying the timed mission (target 15 km) at 15 km for 100 s of 1 Hz samples.
    fn in_mission(cfg: FailsafeConfig) -> Autopilot {
        let mut ap = with_failsafe(cfg);
        ap.set_mission(timed()).unwrap();
        ap.arm(true).unwrap();
        ap.start_mission().unwrap();
        for k in 0..50 {
            ap.on_measurements(&readings(f64::from(k), 15_000.0));
        }
        ap.take_events();
        ap
    }

    fn texts(ap: &mut Autopilot) -> Vec<String> {
        ap.take_events().into_iter().map(|e| e.text).collect()
    }

    #[test]
    fn no_ground_station_ever_heard_is_no_link_loss() {
        let mut ap = in_mission(FailsafeConfig {
            gcs_action: FailsafeAction::Hold,
            ..FailsafeConfig::default()
        });
        ap.check_gcs_link(1e6);
        assert!(!ap.failsafes().gcs_lost());
        assert!(texts(&mut ap).is_empty());
        assert_eq!(ap.mode(), FlightMode::Mission);
    }

    #[test]
    fn gcs_link_loss_by_default_continues_the_mission_and_says_so() {
        let mut ap = in_mission(FailsafeConfig::default());
        ap.gcs_heartbeat(100.0);
        ap.check_gcs_link(109.0);
        assert!(!ap.failsafes().gcs_lost());
        ap.check_gcs_link(110.5);
        assert!(ap.failsafes().gcs_lost());
        let e = ap.take_events();
        assert_eq!(e.len(), 1, "{e:?}");
        assert_eq!(e[0].severity, Severity::Critical);
        assert_eq!(
            e[0].text,
            "Ground station link lost (10 s silent): continuing the mission"
        );
        assert_eq!(ap.mode(), FlightMode::Mission);
        assert_eq!(ap.mission_state(), MissionState::Active);
        ap.gcs_heartbeat(111.0);
        assert_eq!(texts(&mut ap), ["Ground station link regained"]);
        assert!(!ap.failsafes().gcs_lost());
    }

    #[test]
    fn gcs_link_loss_with_hold_holds_the_current_altitude() {
        let mut ap = in_mission(FailsafeConfig {
            gcs_action: FailsafeAction::Hold,
            ..FailsafeConfig::default()
        });
        ap.gcs_heartbeat(0.0);
        ap.check_gcs_link(20.0);
        assert_eq!(ap.mode(), FlightMode::AltitudeHold);
        assert_eq!(ap.mission_state(), MissionState::Paused);
        let here = ap.estimate().unwrap().altitude_m;
        assert_eq!(ap.target_altitude_m(), Some(here));
        let t = texts(&mut ap);
        assert!(
            t.iter()
                .any(|s| s
                    == &format!("Ground station link lost (20 s silent): holding {here:.0} m")),
            "{t:?}"
        );
        // Regained: the vehicle stays where the action put it; the operator resumes.
        ap.gcs_heartbeat(21.0);
        assert_eq!(ap.mode(), FlightMode::AltitudeHold);
    }

    #[test]
    fn gcs_link_loss_with_descend_goes_to_the_safe_altitude_only_downwards() {
        let mut ap = in_mission(FailsafeConfig {
            gcs_action: FailsafeAction::Descend,
            safe_altitude_m: 12_000.0,
            ..FailsafeConfig::default()
        });
        ap.gcs_heartbeat(0.0);
        ap.check_gcs_link(11.0);
        assert_eq!(ap.target_altitude_m(), Some(12_000.0));
        assert_eq!(ap.mode(), FlightMode::AltitudeHold);
        // Below the safe altitude already: hold where it is.
        let mut ap = in_mission(FailsafeConfig {
            gcs_action: FailsafeAction::Descend,
            safe_altitude_m: 18_000.0,
            ..FailsafeConfig::default()
        });
        ap.gcs_heartbeat(0.0);
        ap.check_gcs_link(11.0);
        let here = ap.estimate().unwrap().altitude_m;
        assert_eq!(ap.target_altitude_m(), Some(here));
    }

    #[test]
    fn gcs_link_loss_with_terminate_cuts_the_pod_away_once() {
        let mut ap = in_mission(FailsafeConfig {
            gcs_action: FailsafeAction::Terminate,
            gcs_timeout_s: 3600.0,
            ..FailsafeConfig::default()
        });
        ap.gcs_heartbeat(0.0);
        ap.check_gcs_link(3599.0);
        assert!(!ap.is_terminated(), "before the timeout nothing happens");
        ap.check_gcs_link(3601.0);
        assert!(ap.is_terminated());
        let t = texts(&mut ap);
        assert!(
            t.iter()
                .any(|s| s == "Ground station link lost (3601 s silent): terminating"),
            "{t:?}"
        );
        assert!(
            t.iter()
                .any(|s| s.starts_with("Flight termination (failsafe: ground-station link lost)")),
            "{t:?}"
        );
        let cmd = ap.on_measurements(&readings(4000.0, 15_000.0));
        assert!(cmd.cut, "the cut is commanded");
        assert_eq!(cmd.blower_cmd_kgs, 0.0);
        // Regained: a termination is irreversible.
        ap.gcs_heartbeat(3700.0);
        assert!(ap.is_terminated());
    }

    #[test]
    fn gcs_link_loss_with_terminate_on_the_ground_does_not_cut() {
        let mut ap = with_failsafe(FailsafeConfig {
            gcs_action: FailsafeAction::Terminate,
            ..FailsafeConfig::default()
        });
        ap.on_measurements(&readings(0.0, 10.0));
        ap.gcs_heartbeat(0.0);
        ap.check_gcs_link(11.0);
        assert!(!ap.is_terminated());
    }

    #[test]
    fn gcs_link_loss_on_the_ground_takes_no_action() {
        let mut ap = with_failsafe(FailsafeConfig {
            gcs_action: FailsafeAction::Hold,
            ..FailsafeConfig::default()
        });
        ap.on_measurements(&readings(0.0, 10.0));
        ap.gcs_heartbeat(0.0);
        ap.check_gcs_link(11.0);
        assert!(ap.failsafes().gcs_lost());
        assert!(!ap.is_released());
        assert!(
            texts(&mut ap)
                .iter()
                .any(|t| t.ends_with("not flying, no action")),
        );
    }

    /// 1 Hz samples from `from` to `to` s at 15 km whose GNSS fix is `age(t)` s old.
    fn fly_gnss(ap: &mut Autopilot, from: u32, to: u32, age: impl Fn(f64) -> f64) {
        for k in from..to {
            let t = f64::from(k);
            let mut m = readings(t, 15_000.0);
            m.gnss_fix_age_s = age(t);
            ap.on_measurements(&m);
        }
    }

    #[test]
    fn gnss_loss_flies_the_mission_on_the_barometer_and_recovers() {
        let mut ap = in_mission(FailsafeConfig::default());
        fly_gnss(&mut ap, 50, 60, |_| 0.0);
        // The fix stops at t = 60 (held by the receiver): lost once older than 2 s.
        fly_gnss(&mut ap, 60, 90, |t| t - 60.0);
        assert!(ap.failsafes().gnss_lost() && ap.in_failsafe());
        let e = ap.take_events();
        let lost: Vec<_> = e
            .iter()
            .filter(|e| e.text.starts_with("GNSS lost"))
            .collect();
        assert_eq!(lost.len(), 1, "{e:?}");
        assert_eq!(lost[0].time_s, 63.0);
        assert_eq!(lost[0].severity, Severity::Critical);
        assert!(
            lost[0].text.ends_with("continuing the mission"),
            "{}",
            lost[0].text
        );
        let est = *ap.estimate().unwrap();
        assert!(!est.gnss_used);
        assert!(est.altitude_sigma_m >= crate::estimator::BARO_OFFSET_SIGMA_M);
        assert!(
            (est.altitude_m - 15_000.0).abs() < 10.0,
            "{}",
            est.altitude_m
        );
        assert_eq!(ap.mode(), FlightMode::Mission);
        assert_eq!(ap.mission_state(), MissionState::Active);
        // The mission goes on in flight time: the 100 s delay ends, 12 km is next.
        fly_gnss(&mut ap, 90, 200, |t| t - 60.0);
        assert_eq!(ap.target_altitude_m(), Some(12_000.0));
        assert_eq!(ap.mission_state(), MissionState::Complete);
        // A receiver that says "no fix" (infinite age) is lost as well; then the fix returns.
        fly_gnss(&mut ap, 200, 210, |_| 0.0);
        assert_eq!(
            texts(&mut ap)
                .iter()
                .filter(|t| *t == "GNSS fix regained")
                .count(),
            1
        );
        fly_gnss(&mut ap, 210, 211, |_| f64::INFINITY);
        assert!(ap.failsafes().gnss_lost(), "no fix: lost at once");
    }

    #[test]
    fn gnss_loss_with_hold_holds_on_the_barometer() {
        let mut ap = in_mission(FailsafeConfig {
            gnss_action: FailsafeAction::Hold,
            ..FailsafeConfig::default()
        });
        fly_gnss(&mut ap, 50, 80, |_| f64::INFINITY);
        assert_eq!(ap.mode(), FlightMode::AltitudeHold);
        assert_eq!(ap.mission_state(), MissionState::Paused);
    }

    /// 10 Hz samples at 15 km, holding 15 km, whose flow meter reads `flow(cmd)` of the
    /// command held; the envelope reads 500 Pa (at its limit, so the protection deflates at
    /// full flow) from sample 100 on. Returns the commands.
    fn fly_blower(
        ap: &mut Autopilot,
        from: u32,
        to: u32,
        mut flow: impl FnMut(f64) -> f64,
    ) -> Vec<f64> {
        (from..to)
            .map(|k| {
                let mut m = readings(f64::from(k) * DT_S, 15_000.0);
                m.dp_pa = if k >= 100 { 500.0 } else { 100.0 };
                m.blower_flow_kgs = flow(ap.command().blower_cmd_kgs);
                ap.on_measurements(&m).blower_cmd_kgs
            })
            .collect()
    }

    #[test]
    fn a_blower_that_does_not_follow_is_reported_after_the_persistence_time() {
        let mut ap = flying_at_15_km();
        ap.on_measurements(&readings(0.0, 15_000.0));
        // A healthy blower: a first-order lag of 2 s (BLOW_TAU) behind the command.
        let mut flow = 0.0;
        let cmds = fly_blower(&mut ap, 1, 100, |c| {
            flow += (1.0 - (-DT_S / 2.0_f64).exp()) * (c - flow);
            flow
        });
        assert!(
            ap.failsafes().blower_fault().is_none(),
            "a following blower is healthy"
        );
        assert!(cmds.iter().all(|c| c.is_finite()));
        ap.take_events();
        // From sample 100 the protection deflates at 0.5 kg/s; the blower delivers nothing.
        let cmds = fly_blower(&mut ap, 100, 300, |_| 0.0);
        assert_eq!(cmds[199], -0.5, "report only: still commanding");
        let e: Vec<_> = ap
            .take_events()
            .into_iter()
            .filter(|e| e.text.starts_with("Blower failure"))
            .collect();
        assert_eq!(e.len(), 1);
        // The fault from t = 10 s: 5 s of persistence once the expected flow has swung
        // past the threshold (under 2 s from +0.5 to -0.5 kg/s through the lag).
        assert!((15.0..17.0).contains(&e[0].time_s), "{}", e[0].time_s);
        let t = &e[0].text;
        assert!(
            t.starts_with("Blower failure: no flow (expected -0.4"),
            "{t}"
        );
        assert!(t.ends_with("measured 0.00 kg/s): reporting only"), "{t}");
        assert_eq!(ap.failsafes().blower_fault(), Some(BlowerFault::StuckOff));
        assert!(ap.in_failsafe());
    }

    #[test]
    fn the_stop_action_stops_the_blower_until_fs_blow_act_is_set_back() {
        let cfg = FailsafeConfig {
            blower_action: BlowerAction::Stop,
            ..FailsafeConfig::default()
        };
        let mut ap = with_failsafe(cfg);
        ap.arm(true).unwrap();
        ap.takeoff(15_000.0).unwrap();
        ap.on_measurements(&readings(0.0, 15_000.0));
        fly_blower(&mut ap, 1, 100, |c| c);
        // Reversed: the blower inflates when told to deflate.
        let cmds = fly_blower(&mut ap, 100, 300, |c| -c);
        assert!(ap.failsafes().blower_stopped());
        assert_eq!(
            *cmds.last().unwrap(),
            0.0,
            "stopped, even against the protection"
        );
        assert!(texts(&mut ap).iter().any(
            |t| t.starts_with("Blower failure: flow reversed") && t.ends_with("blower stopped")
        ));
        let mut s = *ap.settings();
        s.failsafe.blower_action = BlowerAction::Report;
        ap.reconfigure(*ap.params(), s);
        assert!(!ap.failsafes().blower_stopped());
        assert_eq!(
            texts(&mut ap),
            ["Blower failure acknowledged (FS_BLOW_ACT 0): blower commanded again"]
        );
        let cmds = fly_blower(&mut ap, 300, 301, |c| c);
        assert_eq!(cmds[0], -0.5, "commanded again");
    }

    // ---- Geofence and termination (issue 10, item 5) ----
    use crate::fence::{cmd as fence_cmd, distance_m};

    /// Readings at `altitude_m` drifting east at 10 m/s: at time `t` the vehicle is
    /// `10 t` m east of (40, 116).
    fn drifting(time_s: f64, altitude_m: f64) -> Measurements {
        let p = crate::fence::offset(
            LatLon {
                latitude_deg: 40.0,
                longitude_deg: 116.0,
            },
            10.0 * time_s,
            0.0,
        );
        Measurements {
            gps_horizontal: Some(crate::estimator::HorizontalFix {
                latitude_deg: p.latitude_deg,
                longitude_deg: p.longitude_deg,
                velocity_north_mps: 0.0,
                velocity_east_mps: 10.0,
            }),
            ..readings(time_s, altitude_m)
        }
    }

    /// An inclusion circle of 1 km about (40, 116).
    fn circle_1_km() -> Vec<MissionItem> {
        vec![MissionItem {
            frame: frame::GLOBAL_INT,
            command: fence_cmd::CIRCLE_INCLUSION,
            param1: 1_000.0,
            x: 400_000_000,
            y: 1_160_000_000,
            ..Default::default()
        }]
    }

    /// Flies 15 km drifting east with `action` for `seconds` at 1 Hz; returns the events.
    fn fly_through_the_fence(action: FenceAction, seconds: u32) -> (Autopilot, Vec<Event>) {
        let mut ap = Autopilot::new(
            VehicleParams::default(),
            Settings {
                fence_action: action,
                ..Settings::default()
            },
        );
        ap.replace_fence(circle_1_km()).unwrap();
        ap.arm(true).unwrap();
        ap.takeoff(15_000.0).unwrap();
        let mut events = vec![];
        for k in 0..seconds {
            ap.on_measurements(&drifting(f64::from(k), 15_000.0));
            events.extend(ap.take_events());
        }
        (ap, events)
    }

    #[test]
    fn a_breach_with_gf_action_4_terminates_once_and_predicts_the_landing() {
        let (mut ap, events) = fly_through_the_fence(FenceAction::Terminate, 200);
        let t = ap.termination().expect("terminated").clone();
        // 1 km at 10 m/s: the first sample outside is at 101 s.
        assert_eq!(t.time_s, 101.0);
        assert!(matches!(t.cause, TerminationCause::Geofence(ref z) if z.contains("outside")));
        let l = t.predicted_landing.expect("a prediction");
        // The winds observed were 10 m/s east at 15 km only: the drift is 10 m/s times the
        // descent time, eastward, from the cut.
        let at = t.position.unwrap();
        assert!((l.drift_m - 10.0 * l.descent_time_s).abs() < 1.0, "{l:?}");
        assert!((distance_m(at, l.point) - l.drift_m).abs() < 0.01 * l.drift_m);
        assert!(l.point.longitude_deg > at.longitude_deg);
        assert!(ap.command().cut && ap.command().blower_cmd_kgs == 0.0);
        let texts: Vec<_> = events.iter().map(|e| e.text.as_str()).collect();
        assert_eq!(
            texts
                .iter()
                .filter(|t| t.starts_with("Flight termination"))
                .count(),
            1,
            "{texts:?}"
        );
        assert!(texts.iter().any(|t| t.starts_with("Predicted landing 40.")));
        // Irreversible: nothing that would fly is taken, a second termination changes nothing.
        assert_eq!(ap.arm(true), Ok(()), "already armed: no change");
        assert_eq!(ap.takeoff(15_000.0), Err(Refusal::Terminated));
        assert_eq!(ap.set_target_altitude(12_000.0), Err(Refusal::Terminated));
        assert_eq!(ap.set_mode(FlightMode::Manual), Err(Refusal::Terminated));
        assert_eq!(ap.start_mission(), Err(Refusal::Terminated));
        assert!(!ap.terminate(TerminationCause::Command));
        assert_eq!(
            ap.termination().unwrap().time_s,
            101.0,
            "the first cause stays"
        );
        ap.arm(false).unwrap();
        assert_eq!(ap.arm(true), Err(Refusal::Terminated));
        for k in 200..260 {
            let c = ap.on_measurements(&drifting(f64::from(k), 15_000.0));
            assert!(c.cut && c.blower_cmd_kgs == 0.0);
        }
    }

    #[test]
    fn a_breach_with_gf_action_1_warns_once_per_breach_and_flies_on() {
        let (ap, events) = fly_through_the_fence(FenceAction::Warning, 200);
        assert!(!ap.is_terminated() && !ap.command().cut);
        let warnings: Vec<_> = events
            .iter()
            .filter(|e| e.text.starts_with("Geofence breach"))
            .collect();
        assert_eq!(warnings.len(), 1, "{events:?}");
        assert_eq!(
            (warnings[0].time_s, warnings[0].severity),
            (101.0, Severity::Warning)
        );
        assert!(ap.breach().is_some());
        let (ap, events) = fly_through_the_fence(FenceAction::None, 200);
        assert!(!ap.is_terminated());
        assert!(
            events
                .iter()
                .all(|e| e.severity != Severity::Warning || !e.text.starts_with("Geofence"))
        );
    }

    #[test]
    fn a_breach_on_the_ground_is_only_reported() {
        let mut ap = Autopilot::new(
            VehicleParams::default(),
            Settings {
                fence_action: FenceAction::Terminate,
                ..Settings::default()
            },
        );
        ap.replace_fence(circle_1_km()).unwrap();
        for k in 0..200 {
            ap.on_measurements(&drifting(f64::from(k), 10.0));
        }
        assert!(!ap.is_terminated());
        assert!(
            ap.take_events()
                .iter()
                .any(|e| e.text.starts_with("Geofence breach"))
        );
    }

    #[test]
    fn an_invalid_fence_leaves_the_old_one_and_the_command_terminates_without_a_fix() {
        let mut ap = autopilot();
        ap.replace_fence(circle_1_km()).unwrap();
        let mut bad = circle_1_km();
        bad[0].param1 = -1.0;
        assert!(ap.replace_fence(bad).is_err());
        assert_eq!(ap.fence_items(), &circle_1_km()[..]);
        ap.arm(true).unwrap();
        ap.takeoff(15_000.0).unwrap();
        ap.on_measurements(&readings(0.0, 15_000.0));
        assert!(ap.terminate(TerminationCause::Command));
        let t = ap.termination().unwrap();
        assert_eq!((t.position, t.predicted_landing), (None, None));
        assert!(
            ap.take_events()
                .iter()
                .any(|e| e.text.contains("no GNSS fix"))
        );
        assert!(ap.on_measurements(&readings(1.0, 15_000.0)).cut);
    }
}
