//! The vehicle over MAVLink: wraps the pure [`Autopilot`] core with ground-station links
//! and the simulator (HIL) link.
//!
//! One task owns the core; every link has a receive task that forwards messages into one
//! channel, so the core is never shared. Heartbeat and telemetry run on the wall clock
//! (tokio timers) whatever the simulation speed; the core's clock is the simulator's
//! (`HIL_SENSOR.time_usec`), so a lockstep run is deterministic.
//!
//! Simulator link contract (see `docs/mavlink.md`): per step the simulator sends
//! `NAMED_VALUE_FLOAT` SIM_THE / SIM_TAIR / SIM_FLOW (helium K, air K, blower flow kg/s) and
//! SIM_TENS / SIM_PODT / SIM_PODP (load cell N, pod inclinometer rad), `HIL_GPS`, `HIL_STATE_QUATERNION`, and last `HIL_SENSOR` (pressures in hPa, ambient
//! temperature in degC); the autopilot answers each `HIL_SENSOR` with
//! `HIL_ACTUATOR_CONTROLS` echoing its `time_usec`, `controls[0]` = blower command in kg/s,
//! `controls[1]` = 1 to release the launch hold.
//!
//! Missions: the mission protocol is [`super::mission_protocol`] (pure); this file only routes
//! its requests and outputs, ticks its timeouts on the telemetry timer, broadcasts
//! `MISSION_CURRENT` when the current item or the mission state changes, and keeps the mission
//! store (`ServerConfig::mission_store`) in step with the mission and its current item.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use mavlink::MessageData;
use mavlink::types::CharArray;
use tokio::sync::mpsc;

use super::dialect::*;
use super::mission_protocol::{self, MissionProtocol, Output as MissionOutput, Peer, Target};
use super::{Endpoint, Inbound, LinkConfig, MavLink, Received};
use crate::flight_log::FlightLog;
use crate::storage::mission::{self as store, StoredMission};
use balloon_flight::autopilot::{Autopilot, FlightMode, MissionState as CoreMissionState, Refusal};
use balloon_flight::estimator::Measurements;
use balloon_flight::params::{PARAMS, ParamStore};

/// PX4 custom-mode encoding (main mode bits 16-23, sub mode bits 24-31).
pub mod px4 {
    pub const MAIN_MANUAL: u8 = 1;
    pub const MAIN_ALTCTL: u8 = 2;
    pub const MAIN_AUTO: u8 = 4;
    pub const SUB_AUTO_TAKEOFF: u8 = 2;
    pub const SUB_AUTO_LOITER: u8 = 3;
    pub const SUB_AUTO_MISSION: u8 = 4;

    pub fn encode(main: u8, sub: u8) -> u32 {
        (u32::from(main) << 16) | (u32::from(sub) << 24)
    }

    pub fn decode(custom_mode: u32) -> (u8, u8) {
        (
            ((custom_mode >> 16) & 0xff) as u8,
            ((custom_mode >> 24) & 0xff) as u8,
        )
    }
}

/// The MAV_CMD ids handled (as numbers, so unknown ones can be answered too).
pub mod cmd {
    pub const NAV_TAKEOFF: u16 = 22;
    pub const DO_SET_MODE: u16 = 176;
    pub const DO_SET_MISSION_CURRENT: u16 = 224;
    pub const DO_CHANGE_ALTITUDE: u16 = 186;
    pub const DO_REPOSITION: u16 = 192;
    pub const MISSION_START: u16 = 300;
    pub const COMPONENT_ARM_DISARM: u16 = 400;
    pub const GET_HOME_POSITION: u16 = 410;
    pub const SET_MESSAGE_INTERVAL: u16 = 511;
    pub const REQUEST_MESSAGE: u16 = 512;
    pub const REQUEST_AUTOPILOT_CAPABILITIES: u16 = 520;
    pub const DO_SET_STANDARD_MODE: u16 = 262;
    /// Manual blower flow, param1 kg/s (MAV_CMD_USER_1).
    pub const USER_1_BLOWER: u16 = 31010;
}

/// Start of every event line the vehicle writes to stderr: `event t=123.4 s: text`.
pub const EVENT_PREFIX: &str = "event t=";

/// How the vehicle process is set up.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    pub system_id: u8,
    /// Ground-station links (`udpout:` or `udpin:`).
    pub gcs: Vec<Endpoint>,
    /// The simulator link (`udpin:` where HIL_SENSOR arrives).
    pub sim: Option<Endpoint>,
    pub param_file: Option<PathBuf>,
    pub tlog: Option<PathBuf>,
    /// Sensor silence after which the failsafe engages.
    pub sim_timeout: Duration,
    pub home_lat_deg: f64,
    pub home_lon_deg: f64,
    /// The flight log CSV ([`crate::flight_log`]), one row per second of flight time.
    pub flight_log: Option<PathBuf>,
    /// Where the mission and its current item are kept across restarts (rewritten
    /// atomically whenever either changes); `None`: not kept.
    pub mission_store: Option<PathBuf>,
}

/// How often a MISSION_ITEM_REACHED is repeated with the 1 Hz MISSION_CURRENT, after the
/// first send (as PX4 does): MAVSDK decides "mission finished" from it, and UDP loses packets.
const REACHED_REPEATS: u8 = 5;

/// A message with the link it came in on.
struct Incoming {
    link: usize,
    received: Received,
}

/// Latest HIL values that HIL_SENSOR does not carry.
#[derive(Debug, Default, Clone, Copy)]
struct HilExtras {
    helium_k: Option<f64>,
    air_k: Option<f64>,
    flow_kgs: Option<f64>,
    /// Load cell (N) and pod inclinometer (rad); display only.
    cable_tension_n: Option<f64>,
    pod_theta_rad: Option<f64>,
    pod_phi_rad: Option<f64>,
    gps_alt_m: Option<f64>,
    gps_vd_mps: Option<f64>,
    lat_e7: i32,
    lon_e7: i32,
    vn_cms: i16,
    ve_cms: i16,
    attitude: [f32; 3],
    rates: [f32; 3],
}

/// Telemetry stream ids and their default rates (Hz).
const STREAMS: &[(u32, f64)] = &[
    (1, 1.0),   // SYS_STATUS
    (33, 2.0),  // GLOBAL_POSITION_INT
    (141, 2.0), // ALTITUDE
    (74, 2.0),  // VFR_HUD
    (30, 2.0),  // ATTITUDE
    (29, 2.0),  // SCALED_PRESSURE
    (245, 1.0), // EXTENDED_SYS_STATE
    (42, 1.0),  // MISSION_CURRENT
    (251, 1.0), // NAMED_VALUE_FLOAT (the balloon's own quantities)
    (242, 0.2), // HOME_POSITION
    (436, 0.5), // CURRENT_MODE
];

/// The modes the vehicle offers (AVAILABLE_MODES, index = position + 1): flight mode, the
/// MAVLink standard mode it is, MAV_MODE_PROPERTY bits, name.
const MODES: [(FlightMode, MavStandardMode, u32, &str); 3] = [
    (
        FlightMode::Manual,
        MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD,
        1, // ADVANCED: the operator drives the blower
        "MANUAL",
    ),
    (
        FlightMode::AltitudeHold,
        MavStandardMode::MAV_STANDARD_MODE_ALTITUDE_HOLD,
        0,
        "ALTHOLD",
    ),
    (
        FlightMode::Mission,
        MavStandardMode::MAV_STANDARD_MODE_MISSION,
        4, // AUTO_MODE
        "MISSION",
    ),
];

/// The vehicle process state.
pub struct Vehicle {
    cfg: ServerConfig,
    ap: Autopilot,
    params: ParamStore,
    links: Vec<Arc<MavLink>>,
    sim_link: Option<usize>,
    extras: HilExtras,
    last_sensor: Option<Instant>,
    /// Interval per message id, s (None = disabled).
    /// Per link (SET_MESSAGE_INTERVAL acts on the link it came in on, as in PX4): interval
    /// per message id, s (None = disabled), and when each was last sent.
    intervals: Vec<HashMap<u32, Option<f64>>>,
    last_sent: Vec<HashMap<u32, Instant>>,
    boot: Instant,
    last_readings: Option<Measurements>,
    statustext_id: u16,
    flight_log: Option<FlightLog>,
    /// The mode CURRENT_MODE last announced (it is sent again on every change).
    announced_mode: FlightMode,
    /// The mission protocol; a partner's route is (link index, peer address).
    missions: MissionProtocol<(usize, SocketAddr)>,
    /// (current item, state, item count) last announced in MISSION_CURRENT.
    mission_announced: Option<(u16, CoreMissionState, usize)>,
    /// The current item in the mission store.
    stored_current: u16,
    /// The last item reached and how many repeats of its MISSION_ITEM_REACHED are left.
    reached_repeat: Option<(u16, u8)>,
    last_reached_repeat: Option<Instant>,
    /// Operator notices waiting for a ground station to hear them (startup problems).
    pending_notices: Vec<(u8, String)>,
}

fn text<const N: usize>(s: &str) -> CharArray<N> {
    CharArray::from(s)
}

/// A MAVLink fixed-size name (param_id, NAMED_VALUE_FLOAT name) as text, NULs stripped;
/// empty if it is not UTF-8.
pub(super) fn name_of<const N: usize>(chars: &CharArray<N>) -> String {
    chars
        .to_str()
        .unwrap_or("")
        .trim_end_matches('\0')
        .to_string()
}

fn severity(s: u8) -> MavSeverity {
    match s {
        0 => MavSeverity::MAV_SEVERITY_EMERGENCY,
        1 => MavSeverity::MAV_SEVERITY_ALERT,
        2 => MavSeverity::MAV_SEVERITY_CRITICAL,
        3 => MavSeverity::MAV_SEVERITY_ERROR,
        4 => MavSeverity::MAV_SEVERITY_WARNING,
        5 => MavSeverity::MAV_SEVERITY_NOTICE,
        _ => MavSeverity::MAV_SEVERITY_INFO,
    }
}

impl Vehicle {
    pub async fn open(
        cfg: ServerConfig,
        ap: Autopilot,
        params: ParamStore,
    ) -> anyhow::Result<Self> {
        use anyhow::Context;
        let identity = super::Identity::new(cfg.system_id, 1)?;
        let mut links = Vec::new();
        for (i, e) in cfg.gcs.iter().enumerate() {
            let lc = LinkConfig {
                identity,
                tlog: if i == 0 { cfg.tlog.clone() } else { None },
                ..LinkConfig::default()
            };
            links.push(Arc::new(
                MavLink::open(e, lc)
                    .await
                    .with_context(|| format!("opening {e}"))?,
            ));
        }
        let sim_link = match &cfg.sim {
            Some(e) => {
                let lc = LinkConfig {
                    identity,
                    ..LinkConfig::default()
                };
                links.push(Arc::new(
                    MavLink::open(e, lc)
                        .await
                        .with_context(|| format!("opening {e}"))?,
                ));
                Some(links.len() - 1)
            }
            None => None,
        };
        let ap_mode = ap.mode();
        let flight_log = match &cfg.flight_log {
            Some(path) => Some(FlightLog::create(path).context("creating the flight log")?),
            None => None,
        };
        let default_intervals: HashMap<u32, Option<f64>> = STREAMS
            .iter()
            .map(|(id, hz)| (*id, Some(1.0 / hz)))
            .collect();
        let intervals = vec![default_intervals; links.len()];
        let last_sent = vec![HashMap::new(); links.len()];
        let stored_current = ap.mission_current();
        Ok(Self {
            missions: MissionProtocol::new(cfg.system_id, 1),
            mission_announced: None,
            stored_current,
            reached_repeat: None,
            last_reached_repeat: None,
            pending_notices: Vec::new(),
            cfg,
            ap,
            params,
            links,
            sim_link,
            extras: HilExtras::default(),
            last_sensor: None,
            intervals,
            last_sent,
            boot: Instant::now(),
            last_readings: None,
            statustext_id: 0,
            flight_log,
            announced_mode: ap_mode,
        })
    }

    /// Local address of link `i` (tests bind port 0).
    pub fn local_addr(&self, i: usize) -> SocketAddr {
        self.links[i].local_addr()
    }

    pub fn autopilot(&self) -> &Autopilot {
        &self.ap
    }

    /// Queues a STATUSTEXT for the operator, sent once a ground station can hear it (startup
    /// problems such as a damaged mission store).
    pub fn notice(&mut self, severity: u8, text: impl Into<String>) {
        self.pending_notices.push((severity, text.into()));
    }

    /// Runs until `shutdown` resolves.
    pub async fn run(
        mut self,
        shutdown: impl std::future::Future<Output = ()>,
    ) -> anyhow::Result<()> {
        use anyhow::Context;
        let (tx, mut rx) = mpsc::channel::<Incoming>(1024);
        // The simulator link is read in this loop itself (the lockstep hot path: one hop
        // fewer per step than a receive task and the channel); ground links by their tasks.
        let sim = self.sim_link.map(|i| (i, self.links[i].clone()));
        for (i, link) in self.links.iter().enumerate() {
            if Some(i) == self.sim_link {
                continue;
            }
            let link = link.clone();
            let tx = tx.clone();
            tokio::spawn(async move {
                loop {
                    match link.recv().await {
                        Ok(received) => {
                            if tx.send(Incoming { link: i, received }).await.is_err() {
                                break;
                            }
                        }
                        Err(e) => {
                            tracing::error!("link {i}: {e}");
                            tokio::time::sleep(Duration::from_millis(100)).await;
                        }
                    }
                }
            });
        }
        let mut heartbeat = tokio::time::interval(Duration::from_secs(1));
        let mut telemetry = tokio::time::interval(Duration::from_millis(100));
        tokio::pin!(shutdown);
        loop {
            tokio::select! {
                _ = &mut shutdown => break,
                r = async {
                    match &sim {
                        Some((i, l)) => (*i, l.recv().await),
                        None => std::future::pending().await,
                    }
                } => match r {
                    (link, Ok(received)) => self.handle(Incoming { link, received }).await,
                    (link, Err(e)) => {
                        tracing::error!("link {link}: {e}");
                        tokio::time::sleep(Duration::from_millis(100)).await;
                    }
                },
                Some(inc) = rx.recv() => self.handle(inc).await,
                _ = heartbeat.tick() => {
                    self.check_sim_link();
                    let hb = self.heartbeat();
                    self.broadcast(&hb).await;
                }
                _ = telemetry.tick() => self.telemetry().await,
            }
        }
        for l in &self.links {
            let _ = l.flush_tlog();
        }
        if let Some(log) = &mut self.flight_log {
            log.flush().context("flushing the flight log")?;
        }
        Ok(())
    }

    /// A flight-log row if this sample starts a new second; a write error is reported once
    /// and ends the log (the vehicle flies on).
    async fn record_flight_log(&mut self, time_us: u64, dp_pa: f64) {
        let Some(log) = &mut self.flight_log else {
            return;
        };
        if let Err(e) = log.record(time_us, &self.ap, dp_pa) {
            self.flight_log = None;
            self.statustext(3, &format!("flight log stopped: {e}"))
                .await;
        }
    }

    async fn broadcast(&self, msg: &MavMessage) {
        for (i, l) in self.links.iter().enumerate() {
            if Some(i) != self.sim_link {
                let _ = l.broadcast(msg).await;
            }
        }
    }

    async fn reply(&self, link: usize, peer: SocketAddr, msg: &MavMessage) {
        let _ = self.links[link].send_to(peer, msg).await;
    }

    fn check_sim_link(&mut self) {
        if self.sim_link.is_some()
            && let Some(t) = self.last_sensor
            && t.elapsed() > self.cfg.sim_timeout
        {
            self.ap.set_link_lost(true);
        }
    }

    async fn flush_events(&mut self) {
        for e in self.ap.take_events() {
            // The flight's event log, in flight time (stderr; balloon-sitl keeps it).
            eprintln!("{EVENT_PREFIX}{:.1} s: {}", e.time_s, e.text);
            self.statustext(e.severity, &e.text).await;
        }
        for seq in self.ap.take_reached() {
            let msg = MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq });
            self.broadcast(&msg).await;
            self.reached_repeat = Some((seq, REACHED_REPEATS));
        }
        self.mission_progress().await;
    }

    /// Startup notices, once a ground station can hear them (checked on the telemetry timer,
    /// not per lockstep step).
    async fn flush_notices(&mut self) {
        if !self.pending_notices.is_empty() && self.gcs_listening() {
            for (severity, text) in std::mem::take(&mut self.pending_notices) {
                self.statustext(severity, &text).await;
            }
        }
    }

    fn gcs_listening(&self) -> bool {
        self.links
            .iter()
            .enumerate()
            .any(|(i, l)| Some(i) != self.sim_link && !l.broadcast_targets().is_empty())
    }

    /// MISSION_CURRENT at once when the current item, the state or the mission changes (the
    /// protocol asks for it; the 1 Hz stream alone would lag), and the store kept in step.
    async fn mission_progress(&mut self) {
        let now = (
            self.ap.mission_current(),
            self.ap.mission_state(),
            self.ap.mission_items().len(),
        );
        if self.mission_announced == Some(now) {
            return;
        }
        self.mission_announced = Some(now);
        if let Some(m) = self.message(42) {
            self.broadcast(&m).await;
        }
        if now.0 != self.stored_current {
            self.persist_mission().await;
        }
    }

    /// Writes the mission and its current item to the store, if there is one.
    async fn persist_mission(&mut self) {
        self.stored_current = self.ap.mission_current();
        let Some(path) = self.cfg.mission_store.clone() else {
            return;
        };
        let mission = StoredMission {
            items: self.ap.mission_items().to_vec(),
            current: self.stored_current,
        };
        if let Err(e) = store::save(&path, &mission) {
            tracing::error!("{e}");
            self.statustext(3, &format!("mission not saved: {e}")).await;
        }
    }

    /// Routes one mission-protocol request and carries out what the protocol says.
    async fn mission_request(
        &mut self,
        link: usize,
        peer: SocketAddr,
        header: &mavlink::MavHeader,
        to: Target,
        request: mission_protocol::Request,
    ) {
        let from = Peer {
            system_id: header.system_id as u8,
            component_id: header.component_id,
            route: (link, peer),
        };
        let now_s = self.boot.elapsed().as_secs_f64();
        let outputs = self.missions.handle(now_s, from, to, request, &mut self.ap);
        self.mission_outputs(outputs).await;
    }

    async fn mission_outputs(&mut self, outputs: Vec<MissionOutput<(usize, SocketAddr)>>) {
        for o in outputs {
            match o {
                MissionOutput::Reply { to, message } => {
                    self.reply(to.route.0, to.route.1, &message).await;
                }
                MissionOutput::MissionCurrent => {
                    self.mission_announced = None; // announce now, even if unchanged
                    self.mission_progress().await;
                }
                MissionOutput::MissionChanged => self.persist_mission().await,
                MissionOutput::Notice { severity, text } => self.statustext(severity, &text).await,
            }
        }
    }

    /// STATUSTEXT, split into 50-character chunks sharing an id when longer (MAVLink 2).
    async fn statustext(&mut self, sev: u8, s: &str) {
        let chunks: Vec<String> = s
            .chars()
            .collect::<Vec<_>>()
            .chunks(50)
            .map(|c| c.iter().collect())
            .collect();
        let id = if chunks.len() > 1 {
            self.statustext_id = self.statustext_id.wrapping_add(1).max(1);
            self.statustext_id
        } else {
            0
        };
        for (i, chunk) in chunks.iter().enumerate() {
            let msg = MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity: severity(sev),
                text: text(chunk),
                id,
                chunk_seq: i as u8,
            });
            self.broadcast(&msg).await;
        }
    }

    // ---- Incoming ----
    async fn handle(&mut self, inc: Incoming) {
        let Incoming { link, received } = inc;
        let peer = received.peer;
        let header = received.header;
        if Some(link) == self.sim_link {
            if let Inbound::Message(m) = &received.message {
                self.handle_sim(link, peer, m).await;
            }
            return;
        }
        match received.message {
            Inbound::Command(raw) => {
                // A command id the dialect lacks: answer UNSUPPORTED.
                let ack = raw.ack(MavResult::MAV_RESULT_UNSUPPORTED, &header);
                let _ = self.links[link].send_command_ack(peer, &ack).await;
            }
            Inbound::Message(m) => self.handle_gcs(link, peer, &header, m).await,
            Inbound::MissionItem(raw) => {
                let (to, request) = mission_protocol::Request::from_raw_item(&raw);
                self.mission_request(link, peer, &header, to, request).await;
            }
        }
        self.flush_events().await;
    }

    async fn handle_sim(&mut self, link: usize, peer: SocketAddr, m: &MavMessage) {
        match m {
            MavMessage::NAMED_VALUE_FLOAT(d) => {
                let name = name_of(&d.name);
                let v = f64::from(d.value);
                match name.as_str() {
                    "SIM_THE" => self.extras.helium_k = Some(v),
                    "SIM_TAIR" => self.extras.air_k = Some(v),
                    "SIM_FLOW" => self.extras.flow_kgs = Some(v),
                    "SIM_TENS" => self.extras.cable_tension_n = Some(v),
                    "SIM_PODT" => self.extras.pod_theta_rad = Some(v),
                    "SIM_PODP" => self.extras.pod_phi_rad = Some(v),
                    _ => {}
                }
            }
            MavMessage::HIL_GPS(d) => {
                self.extras.gps_alt_m = Some(f64::from(d.alt) / 1000.0);
                self.extras.gps_vd_mps = Some(f64::from(d.vd) / 100.0);
                self.extras.lat_e7 = d.lat;
                self.extras.lon_e7 = d.lon;
                self.extras.vn_cms = d.vn;
                self.extras.ve_cms = d.ve;
            }
            MavMessage::HIL_STATE_QUATERNION(d) => {
                let q = nalgebra_free_euler(d.attitude_quaternion);
                self.extras.attitude = q;
                self.extras.rates = [d.rollspeed, d.pitchspeed, d.yawspeed];
            }
            MavMessage::HIL_SENSOR(d) => {
                let e = self.extras;
                let (Some(he), Some(air), Some(flow), Some(alt), Some(vd)) =
                    (e.helium_k, e.air_k, e.flow_kgs, e.gps_alt_m, e.gps_vd_mps)
                else {
                    return; // an incomplete set: wait for the next
                };
                let m = Measurements {
                    time_s: d.time_usec as f64 / 1e6,
                    static_pressure_pa: f64::from(d.abs_pressure) * 100.0,
                    dp_pa: f64::from(d.diff_pressure) * 100.0,
                    helium_temperature_k: he,
                    air_temperature_k: air,
                    ambient_temperature_k: f64::from(d.temperature) + 273.15,
                    gps_altitude_m: alt,
                    gps_velocity_down_mps: vd,
                    blower_flow_kgs: flow,
                };
                self.last_sensor = Some(Instant::now());
                if self.ap.link_lost() {
                    self.ap.set_link_lost(false);
                }
                self.last_readings = Some(m);
                let cmd = self.ap.on_measurements(&m);
                let mut controls = [0.0f32; 16];
                controls[0] = cmd.blower_cmd_kgs as f32;
                controls[1] = if cmd.release { 1.0 } else { 0.0 };
                let reply = MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
                    time_usec: d.time_usec,
                    controls,
                    mode: self.base_mode(),
                    // Said explicitly: the generated bitflags' Default is their first flag.
                    flags: HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
                });
                self.reply(link, peer, &reply).await;
                self.record_flight_log(d.time_usec, m.dp_pa).await;
                self.flush_events().await;
            }
            _ => {}
        }
    }

    /// The fields both command messages share: (command, param1..7, frame for COMMAND_INT).
    /// COMMAND_INT's x/y (degE7) become params 5/6; the balloon ignores them.
    fn command_fields(m: &MavMessage) -> Option<(MavCmd, [f32; 7], Option<u8>)> {
        match m {
            MavMessage::COMMAND_LONG(d) => Some((
                d.command,
                [
                    d.param1, d.param2, d.param3, d.param4, d.param5, d.param6, d.param7,
                ],
                None,
            )),
            MavMessage::COMMAND_INT(d) => Some((
                d.command,
                [
                    d.param1, d.param2, d.param3, d.param4, d.x as f32, d.y as f32, d.z,
                ],
                Some(d.frame as u32 as u8),
            )),
            _ => None,
        }
    }

    async fn handle_gcs(
        &mut self,
        link: usize,
        peer: SocketAddr,
        header: &mavlink::MavHeader,
        m: MavMessage,
    ) {
        if let Some((command, p, frame)) = Self::command_fields(&m) {
            let result = self
                .command(link, peer, command as u32 as u16, p, frame)
                .await;
            let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command,
                result,
                target_system: header.system_id as u8,
                target_component: header.component_id,
                ..Default::default()
            });
            self.reply(link, peer, &ack).await;
            return;
        }
        match m {
            MavMessage::PARAM_REQUEST_LIST(_) => {
                for i in 0..self.params.len() {
                    if let Some(msg) = self.param_value(i) {
                        self.reply(link, peer, &msg).await;
                    }
                }
            }
            MavMessage::PARAM_REQUEST_READ(d) => {
                let name = name_of(&d.param_id);
                let index = if d.param_index >= 0 {
                    Some(d.param_index as usize)
                } else {
                    ParamStore::index_of(&name)
                };
                if let Some(msg) = index.and_then(|i| self.param_value(i)) {
                    self.reply(link, peer, &msg).await;
                }
            }
            MavMessage::PARAM_SET(d) => {
                let name = name_of(&d.param_id);
                match self.params.set(&name, f64::from(d.param_value)) {
                    Ok(i) => {
                        let (v, s) = self.params.apply(self.ap.params(), self.ap.settings());
                        self.ap.reconfigure(v, s);
                        if let Some(path) = &self.cfg.param_file
                            && let Err(e) = crate::storage::params::save(&self.params, path)
                        {
                            self.statustext(3, &format!("param save failed: {e}")).await;
                        }
                        if let Some(msg) = self.param_value(i) {
                            self.broadcast(&msg).await;
                        }
                    }
                    Err(e) => {
                        self.statustext(4, &e.to_string()).await;
                        // Echo the unchanged value so the client sees it was refused.
                        if let Some(msg) =
                            ParamStore::index_of(&name).and_then(|i| self.param_value(i))
                        {
                            self.reply(link, peer, &msg).await;
                        }
                    }
                }
            }
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(d) => {
                let frame = d.coordinate_frame as u32 as u8;
                let alt = self.to_amsl(f64::from(d.alt), frame);
                if let Err(e) = self.ap.set_target_altitude(alt) {
                    self.statustext(4, &format!("position target refused: {e}"))
                        .await;
                }
            }
            other => {
                if let Some((to, request)) = mission_protocol::Request::from_message(&other) {
                    self.mission_request(link, peer, header, to, request).await;
                }
            }
        }
    }

    /// Altitude in a MAV_FRAME to AMSL (relative frames add home).
    fn to_amsl(&self, z: f64, frame: u8) -> f64 {
        match frame {
            3 | 6 | 11 => z + self.ap.params().home_altitude_m,
            _ => z,
        }
    }

    async fn command(
        &mut self,
        link: usize,
        peer: SocketAddr,
        id: u16,
        p: [f32; 7],
        frame: Option<u8>,
    ) -> MavResult {
        let refused = |r: Result<(), Refusal>| r.err();
        let outcome: Option<Refusal> = match id {
            cmd::COMPONENT_ARM_DISARM => {
                if p[0] >= 0.5 {
                    refused(self.ap.arm(true))
                } else if (p[1] - 21196.0).abs() < 0.5 {
                    self.ap.force_disarm();
                    None
                } else {
                    refused(self.ap.arm(false))
                }
            }
            cmd::NAV_TAKEOFF => {
                let alt = if p[6].is_nan() {
                    let rel = self
                        .params
                        .get(ParamStore::index_of("MIS_TAKEOFF_ALT").unwrap_or(usize::MAX))
                        .map_or(19_990.0, |(_, v)| v);
                    rel + self.ap.params().home_altitude_m
                } else {
                    f64::from(p[6])
                };
                refused(self.ap.takeoff(alt))
            }
            cmd::DO_CHANGE_ALTITUDE => {
                let alt = self.to_amsl(f64::from(p[0]), p[1] as u8);
                refused(self.ap.set_target_altitude(alt))
            }
            cmd::DO_REPOSITION => {
                let alt = self.to_amsl(f64::from(p[6]), frame.unwrap_or(0));
                if p[6].is_nan() {
                    None // no altitude given: nothing for a balloon to do
                } else {
                    let r = refused(self.ap.set_target_altitude(alt));
                    if r.is_none() {
                        self.statustext(6, "reposition: altitude honoured, horizontal position ignored (the balloon drifts)").await;
                    }
                    r
                }
            }
            cmd::DO_SET_MODE => match self.decode_mode(p[1], p[2]) {
                Some(mode) => refused(self.ap.set_mode(mode)),
                None => Some(Refusal::Mission(format!(
                    "unknown mode {} / {}",
                    p[1], p[2]
                ))),
            },
            cmd::MISSION_START => refused(self.ap.start_mission()),
            cmd::DO_SET_MISSION_CURRENT => {
                let (result, outputs) = self.missions.set_current_command(p[0], p[1], &mut self.ap);
                self.mission_outputs(outputs).await;
                return result;
            }
            cmd::USER_1_BLOWER => refused(self.ap.manual_blower(f64::from(p[0]))),
            cmd::REQUEST_MESSAGE if p[0] as u32 == 435 => {
                // param2: 0 = every mode, else the 1-based index of one.
                let index = p[1];
                let wanted: Vec<usize> = if index == 0.0 {
                    (0..MODES.len()).collect()
                } else if index >= 1.0 && index <= MODES.len() as f32 && index.fract() == 0.0 {
                    vec![index as usize - 1]
                } else {
                    return MavResult::MAV_RESULT_DENIED;
                };
                for i in wanted {
                    let msg = Self::available_mode(i);
                    self.reply(link, peer, &msg).await;
                }
                None
            }
            cmd::DO_SET_STANDARD_MODE => {
                let wanted = p[0];
                match MODES.iter().find(|(_, standard, _, _)| {
                    *standard != MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD
                        && *standard as u32 as f32 == wanted
                }) {
                    Some((mode, _, _, _)) => refused(self.ap.set_mode(*mode)),
                    // The spec's answer for a standard mode the vehicle does not have.
                    None => return MavResult::MAV_RESULT_FAILED,
                }
            }
            cmd::REQUEST_MESSAGE => {
                let id = p[0] as u32;
                if id == NAMED_VALUE_FLOAT_DATA::ID {
                    for msg in self.named_values() {
                        self.reply(link, peer, &msg).await;
                    }
                    None
                } else {
                    match self.message(id) {
                        Some(msg) => {
                            self.reply(link, peer, &msg).await;
                            None
                        }
                        // A stream with nothing to report yet (no sensor data).
                        None if STREAMS.iter().any(|(s, _)| *s == id) => {
                            return MavResult::MAV_RESULT_TEMPORARILY_REJECTED;
                        }
                        None => return MavResult::MAV_RESULT_UNSUPPORTED,
                    }
                }
            }
            cmd::REQUEST_AUTOPILOT_CAPABILITIES => {
                let msg = self.autopilot_version();
                self.reply(link, peer, &msg).await;
                None
            }
            cmd::GET_HOME_POSITION => {
                if let Some(msg) = self.message(242) {
                    self.reply(link, peer, &msg).await;
                }
                None
            }
            cmd::SET_MESSAGE_INTERVAL => {
                let id = p[0] as u32;
                let us = p[1];
                if !us.is_finite() {
                    return MavResult::MAV_RESULT_DENIED;
                }
                let default = STREAMS
                    .iter()
                    .find(|(s, _)| *s == id)
                    .map(|(_, hz)| 1.0 / hz);
                let value = if us < 0.0 {
                    None
                } else if us == 0.0 {
                    default
                } else {
                    Some(f64::from(us) / 1e6)
                };
                // Every stream of the table (some have nothing to say before the first
                // sensor data, NAMED_VALUE_FLOAT is a group) and anything message() builds.
                if default.is_none() && self.message(id).is_none() {
                    return MavResult::MAV_RESULT_UNSUPPORTED;
                }
                self.intervals[link].insert(id, value);
                None
            }
            _ => return MavResult::MAV_RESULT_UNSUPPORTED,
        };
        match outcome {
            None => MavResult::MAV_RESULT_ACCEPTED,
            Some(r) => {
                self.statustext(4, &format!("command {id} denied: {r}"))
                    .await;
                MavResult::MAV_RESULT_DENIED
            }
        }
    }

    /// DO_SET_MODE: p2 either a full PX4 custom_mode (>= 65536) or the PX4 main mode with
    /// p3 the sub mode.
    fn decode_mode(&self, p2: f32, p3: f32) -> Option<FlightMode> {
        let (main, sub) = if p2 >= 65_536.0 {
            px4::decode(p2 as u32)
        } else {
            (p2 as u8, if p3.is_finite() { p3 as u8 } else { 0 })
        };
        match (main, sub) {
            (px4::MAIN_MANUAL, _) => Some(FlightMode::Manual),
            (px4::MAIN_ALTCTL, _) => Some(FlightMode::AltitudeHold),
            (px4::MAIN_AUTO, px4::SUB_AUTO_LOITER) => Some(FlightMode::AltitudeHold),
            (px4::MAIN_AUTO, px4::SUB_AUTO_MISSION) => Some(FlightMode::Mission),
            _ => None,
        }
    }

    /// AVAILABLE_MODES for `MODES[i]`.
    fn available_mode(i: usize) -> MavMessage {
        let (mode, standard, properties, name) = MODES[i];
        MavMessage::AVAILABLE_MODES(AVAILABLE_MODES_DATA {
            number_modes: MODES.len() as u8,
            mode_index: i as u8 + 1,
            standard_mode: standard,
            custom_mode: Self::custom_mode_of(mode),
            properties: MavModeProperty::from_bits_truncate(properties),
            mode_name: text(name),
        })
    }

    fn standard_mode_of(mode: FlightMode) -> MavStandardMode {
        MODES.iter().find(|(m, _, _, _)| *m == mode).map_or(
            MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD,
            |(_, s, _, _)| *s,
        )
    }

    fn custom_mode(&self) -> u32 {
        Self::custom_mode_of(self.ap.mode())
    }

    fn custom_mode_of(mode: FlightMode) -> u32 {
        match mode {
            FlightMode::Manual => px4::encode(px4::MAIN_MANUAL, 0),
            FlightMode::AltitudeHold => px4::encode(px4::MAIN_AUTO, px4::SUB_AUTO_LOITER),
            FlightMode::Mission => px4::encode(px4::MAIN_AUTO, px4::SUB_AUTO_MISSION),
        }
    }

    fn base_mode(&self) -> MavModeFlag {
        let mut m = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if self.ap.is_armed() {
            m |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        if self.sim_link.is_some() {
            m |= MavModeFlag::MAV_MODE_FLAG_HIL_ENABLED;
        }
        m
    }

    fn heartbeat(&self) -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.custom_mode(),
            mavtype: MavType::MAV_TYPE_FREE_BALLOON,
            autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
            base_mode: self.base_mode(),
            system_status: if self.ap.link_lost() {
                MavState::MAV_STATE_CRITICAL
            } else if self.ap.is_released() {
                MavState::MAV_STATE_ACTIVE
            } else {
                MavState::MAV_STATE_STANDBY
            },
            mavlink_version: 3,
        })
    }

    fn autopilot_version(&self) -> MavMessage {
        let caps = MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2;
        MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
            capabilities: caps,
            flight_sw_version: 0x0001_0000,
            uid: 0xBA11_0000 + u64::from(self.cfg.system_id),
            ..Default::default()
        })
    }

    fn param_value(&self, i: usize) -> Option<MavMessage> {
        let (def, v) = self.params.get(i)?;
        Some(MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: v as f32,
            param_count: PARAMS.len() as u16,
            param_index: i as u16,
            param_id: text(def.name),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }))
    }

    fn time_boot_ms(&self) -> u32 {
        (self.ap.time_s() * 1000.0) as u32
    }

    /// The message with this id, built now (None if the vehicle does not produce it).
    fn message(&self, id: u32) -> Option<MavMessage> {
        let est = self.ap.estimate();
        let alt = est.map_or(self.ap.params().home_altitude_m, |e| e.altitude_m);
        let vs = est.map_or(0.0, |e| e.vertical_speed_mps);
        let home = self.ap.params().home_altitude_m;
        let x = &self.extras;
        let lat = if x.lat_e7 != 0 {
            x.lat_e7
        } else {
            (self.cfg.home_lat_deg * 1e7) as i32
        };
        let lon = if x.lon_e7 != 0 {
            x.lon_e7
        } else {
            (self.cfg.home_lon_deg * 1e7) as i32
        };
        Some(match id {
            0 => self.heartbeat(),
            1 => MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                onboard_control_sensors_present:
                    MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
                        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS,
                onboard_control_sensors_enabled:
                    MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
                        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS,
                onboard_control_sensors_health: if self.ap.link_lost() || est.is_none() {
                    MavSysStatusSensor::empty()
                } else {
                    MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
                        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
                },
                voltage_battery: u16::MAX,
                current_battery: -1,
                battery_remaining: -1,
                ..Default::default()
            }),
            33 => MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                time_boot_ms: self.time_boot_ms(),
                lat,
                lon,
                alt: (alt * 1000.0) as i32,
                relative_alt: ((alt - home) * 1000.0) as i32,
                vx: x.vn_cms,
                vy: x.ve_cms,
                vz: (-vs * 100.0) as i16,
                hdg: u16::MAX,
            }),
            141 => MavMessage::ALTITUDE(ALTITUDE_DATA {
                time_usec: (self.ap.time_s() * 1e6) as u64,
                altitude_monotonic: est.map_or(f32::NAN, |e| e.baro_altitude_m as f32),
                altitude_amsl: alt as f32,
                altitude_local: (alt - home) as f32,
                altitude_relative: (alt - home) as f32,
                altitude_terrain: f32::NAN,
                bottom_clearance: f32::NAN,
            }),
            74 => MavMessage::VFR_HUD(VFR_HUD_DATA {
                airspeed: 0.0,
                groundspeed: (f32::from(x.vn_cms).hypot(f32::from(x.ve_cms))) / 100.0,
                alt: alt as f32,
                climb: vs as f32,
                heading: 0,
                throttle: (self.ap.command().blower_cmd_kgs.abs()
                    / self.ap.params().blower_max_flow_kgs
                    * 100.0) as u16,
            }),
            30 => MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: self.time_boot_ms(),
                roll: x.attitude[0],
                pitch: x.attitude[1],
                yaw: x.attitude[2],
                rollspeed: x.rates[0],
                pitchspeed: x.rates[1],
                yawspeed: x.rates[2],
            }),
            29 => {
                let r = self.last_readings?;
                MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA {
                    time_boot_ms: self.time_boot_ms(),
                    press_abs: (r.static_pressure_pa / 100.0) as f32,
                    press_diff: (r.dp_pa / 100.0) as f32,
                    temperature: ((r.ambient_temperature_k - 273.15) * 100.0) as i16,
                    temperature_press_diff: 0,
                })
            }
            245 => MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                landed_state: if self.ap.is_released() {
                    MavLandedState::MAV_LANDED_STATE_IN_AIR
                } else {
                    MavLandedState::MAV_LANDED_STATE_ON_GROUND
                },
            }),
            436 => MavMessage::CURRENT_MODE(CURRENT_MODE_DATA {
                standard_mode: Self::standard_mode_of(self.ap.mode()),
                custom_mode: self.custom_mode(),
                intended_custom_mode: self.custom_mode(),
            }),
            42 => MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
                seq: self.ap.mission_current(),
                total: self.ap.mission_items().len() as u16,
                mission_state: match self.ap.mission_state() {
                    CoreMissionState::NoMission => MissionState::MISSION_STATE_NO_MISSION,
                    CoreMissionState::NotStarted => MissionState::MISSION_STATE_NOT_STARTED,
                    CoreMissionState::Active => MissionState::MISSION_STATE_ACTIVE,
                    CoreMissionState::Paused => MissionState::MISSION_STATE_PAUSED,
                    CoreMissionState::Complete => MissionState::MISSION_STATE_COMPLETE,
                },
                mission_id: mission_protocol::mission_id(self.ap.mission_items()),
                ..Default::default()
            }),
            242 => MavMessage::HOME_POSITION(HOME_POSITION_DATA {
                latitude: (self.cfg.home_lat_deg * 1e7) as i32,
                longitude: (self.cfg.home_lon_deg * 1e7) as i32,
                altitude: (home * 1000.0) as i32,
                q: [1.0, 0.0, 0.0, 0.0],
                approach_x: f32::NAN,
                approach_y: f32::NAN,
                approach_z: f32::NAN,
                ..Default::default()
            }),
            148 => self.autopilot_version(),
            _ => return None,
        })
    }

    /// The balloon's own quantities as NAMED_VALUE_FLOAT.
    fn named_values(&self) -> Vec<MavMessage> {
        let Some(e) = self.ap.estimate() else {
            return Vec::new();
        };
        let c = self.ap.control_output();
        [
            ("AIR_KG", e.ballonet_air_kg),
            ("BLOW_CMD", self.ap.command().blower_cmd_kgs),
            (
                "BLOW_FLOW",
                self.last_readings.map_or(f64::NAN, |r| r.blower_flow_kgs),
            ),
            ("T_HE", e.helium_temperature_k),
            ("T_AIR", e.air_temperature_k),
            ("HEAVY_KG", e.heaviness_kg),
            ("DP_PA", e.dp_pa),
            ("DP_CMD", c.commanded_dp_pa),
            ("TGT_ALT", self.ap.target_altitude_m().unwrap_or(f64::NAN)),
            ("CABLE_N", self.extras.cable_tension_n.unwrap_or(f64::NAN)),
            (
                "POD_TH_DEG",
                self.extras.pod_theta_rad.map_or(f64::NAN, f64::to_degrees),
            ),
            (
                "POD_PH_DEG",
                self.extras.pod_phi_rad.map_or(f64::NAN, f64::to_degrees),
            ),
        ]
        .iter()
        .map(|(n, v)| {
            MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
                time_boot_ms: self.time_boot_ms(),
                value: *v as f32,
                name: text(n),
            })
        })
        .collect()
    }

    async fn telemetry(&mut self) {
        let now = Instant::now();
        if self.ap.mode() != self.announced_mode {
            self.announced_mode = self.ap.mode();
            if let Some(m) = self.message(436) {
                self.broadcast(&m).await;
            }
        }
        // Each link at its own rates; a message due on several links is built once.
        let mut built: HashMap<u32, Vec<MavMessage>> = HashMap::new();
        for link in 0..self.links.len() {
            if Some(link) == self.sim_link {
                continue;
            }
            let due: Vec<u32> = self.intervals[link]
                .iter()
                .filter_map(|(id, iv)| {
                    let iv = (*iv)?;
                    let last = self.last_sent[link].get(id).copied();
                    (last.is_none_or(|t| now.duration_since(t).as_secs_f64() >= iv - 0.05))
                        .then_some(*id)
                })
                .collect();
            for id in due {
                self.last_sent[link].insert(id, now);
                let msgs = built.entry(id).or_insert_with(|| {
                    if id == NAMED_VALUE_FLOAT_DATA::ID {
                        self.named_values()
                    } else {
                        self.message(id).into_iter().collect()
                    }
                });
                for m in msgs.iter() {
                    let _ = self.links[link].broadcast(m).await;
                }
            }
        }
        // MISSION_ITEM_REACHED again once a second of wall time (MAVSDK's progress needs it).
        if let Some((seq, left @ 1..)) = self.reached_repeat
            && self
                .last_reached_repeat
                .is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1))
        {
            self.last_reached_repeat = Some(now);
            let msg = MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq });
            self.broadcast(&msg).await;
            self.reached_repeat = Some((seq, left - 1));
        }
        let outputs = self.missions.tick(self.boot.elapsed().as_secs_f64());
        self.mission_outputs(outputs).await;
        self.flush_notices().await;
        self.flush_events().await;
    }
}

/// Roll, pitch, yaw from a (w, x, y, z) quaternion.
fn nalgebra_free_euler(q: [f32; 4]) -> [f32; 3] {
    let [w, x, y, z] = q.map(f64::from);
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    [roll as f32, pitch as f32, yaw as f32]
}
