//! The vehicle process: the event loop that puts the pure [`Autopilot`] core behind
//! ground-station links and the simulator (HIL) link. It owns the sockets, the timers and the
//! files; what the vehicle says and does is decided in the rooms beside it, and this file only
//! routes each inbound message to its room and carries out what comes back:
//!
//! | inbound | room | what the loop does with the answer |
//! |---|---|---|
//! | simulator link (HIL_SENSOR, HIL_GPS, ...) | [`super::hil`] | sends HIL_ACTUATOR_CONTROLS back, writes the flight log |
//! | COMMAND_LONG / COMMAND_INT | [`super::commands`] | applies the core request, carries out the effects, sends COMMAND_ACK |
//! | SET_POSITION_TARGET_GLOBAL_INT | [`super::commands::position_target`] | applies the core request; a refusal is a STATUSTEXT |
//! | PARAM_* | [`super::params`] | replies, reconfigures the core, saves the parameter file |
//! | MISSION_* | [`super::mission_protocol`] | replies, announces MISSION_CURRENT, keeps the mission store |
//! | SETUP_SIGNING | [`super::signing::setup_decision`] | writes the key file, then sets the key; a STATUSTEXT either way |
//! | TIMESYNC | [`super::streams::timesync_reply`] | answers a request at once |
//!
//! Failsafes: a HEARTBEAT of type GCS from another system is the ground-station link's
//! fact (wall time since boot); the link check runs on the heartbeat timer; the decisions
//! are the core's ([`balloon_flight::failsafe`]).
//!
//! Outbound: HEARTBEAT on a 1 s timer; the periodic messages of [`super::streams`] on a 100 ms
//! timer, per client at that client's rates ([`super::streams::LinkSchedules`]: per peer on
//! `udpin`, per link on `udpout`); CURRENT_MODE
//! ([`super::modes`]) at once on a mode change; the core's events as STATUSTEXT
//! ([`super::statustext`]) and on stderr ([`EVENT_PREFIX`]); refused inbound frames as a
//! counted STATUSTEXT per reason at most every 10 s ([`super::refusals`]); MISSION_ITEM_REACHED on arrival
//! and repeated [`REACHED_REPEATS`] times at 1 Hz.
//!
//! One task owns the core; every ground link has a receive task that forwards messages into
//! one channel, so the core is never shared. The simulator link is read in the loop itself
//! (the lockstep hot path), a set's frames (one datagram) in one pass of the loop. Heartbeat and telemetry run on the wall clock (tokio timers)
//! whatever the simulation speed; the core's clock is the simulator's (`HIL_SENSOR.time_usec`),
//! so a lockstep run is deterministic.
//!
//! Missions: the mission protocol is [`super::mission_protocol`] (pure); this file only routes
//! its requests and outputs, ticks its timeouts on the telemetry timer, broadcasts
//! `MISSION_CURRENT` when the current item or the mission state changes, and keeps the mission
//! store (`ServerConfig::mission_store`) in step with the mission and its current item. The
//! protocol puts a mission change before the ack that accepts it and the outputs are carried
//! out in order, so the store is written (atomically) before MISSION_ACK ACCEPTED leaves; a
//! failed write is a STATUSTEXT and the mission is flown from memory.
//!
//! Addressing: commands and parameter requests for another system or component are ignored
//! without an answer ([`super::Identity::is_addressed_by`]); the mission protocol filters its
//! own requests.
//!
//! Signing ([`super::signing`]): with a `--signing-key` file ([`ServerConfig::signing`]) the
//! ground links share one [`super::signing::Signing`] state (the simulator link is never
//! signed); the links check and sign, this loop handles SETUP_SIGNING and writes the
//! timestamp file when [`super::signing::Signing::persist_due`] says so (checked on the 1 s
//! heartbeat timer) and at shutdown. Without a key file the links get no signing state at all
//! and SETUP_SIGNING is refused.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::sync::mpsc;

use super::commands::{self, Decision, Effect, Requested};
use super::dialect::*;
use super::hil::Hil;
use super::mission_protocol::{self, MissionProtocol, Output as MissionOutput, Peer, Target};
use super::refusals::{self, RefusalReports};
use super::signing::{self as sign, SetupDecision, Signing, SigningKey};
use super::statustext::{StatusSeverity, StatusTexts};
use super::streams::{self, LinkSchedules, Telemetry};
use super::{Endpoint, Inbound, LinkConfig, MavLink, Received, SharedSigning, modes, params};
use crate::flight_log::FlightLog;
use crate::storage::mission::{self as store, StoredMission};
use crate::storage::signing as key_store;
use balloon_flight::autopilot::{Autopilot, FlightMode, MissionState as CoreMissionState};
use balloon_flight::params::ParamStore;
use balloon_flight::sensor_check::Verdict;
use mavlink::MessageData;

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
    /// Stamp the tlog with flight time (the sensor clock) instead of the wall clock.
    pub tlog_flight_time: bool,
    /// Sensor silence after which the failsafe engages.
    pub sim_timeout: Duration,
    pub home_lat_deg: f64,
    pub home_lon_deg: f64,
    /// The flight log CSV ([`crate::flight_log`]), one row per second of flight time.
    pub flight_log: Option<PathBuf>,
    /// The same flight log, and the events, as a PX4 ULog file ([`crate::ulog`]).
    pub ulog: Option<PathBuf>,
    /// Where the mission and its current item are kept across restarts (rewritten
    /// atomically whenever either changes); `None`: not kept.
    pub mission_store: Option<PathBuf>,
    /// MAVLink signing on the ground links; `None`: no signing, SETUP_SIGNING refused.
    pub signing: Option<SigningFiles>,
}

/// The signing key file and what it held at start ([`crate::storage::signing::load`]).
#[derive(Debug, Clone)]
pub struct SigningFiles {
    /// The key file (`--signing-key`); the timestamp file is beside it.
    pub key_file: PathBuf,
    /// The key read from it (`None`: no file yet; the all-zero key: signing off).
    pub key: Option<SigningKey>,
    /// The timestamp read from the timestamp file (0 if none).
    pub persisted_timestamp: u64,
}

/// How often a MISSION_ITEM_REACHED is repeated with the 1 Hz MISSION_CURRENT, after the
/// first send (as PX4 does): MAVSDK decides "mission finished" from it, and UDP loses packets.
pub const REACHED_REPEATS: u8 = 5;
/// The wall-clock period of those repeats.
const REACHED_REPEAT_PERIOD: Duration = Duration::from_secs(1);

/// How long shutdown waits for the receive tasks to end before aborting them (they end at
/// once unless a socket call hangs).
const SHUTDOWN_JOIN_TIMEOUT: Duration = Duration::from_secs(2);
/// Refused sensor samples are reported at most this often (one line per reason, counted).
const SENSOR_REPORT_PERIOD: Duration = Duration::from_secs(10);

/// HEARTBEAT period (MAVSDK's heartbeat timeout is 3 s); the sensor-silence check runs with it.
const HEARTBEAT_PERIOD: Duration = Duration::from_secs(1);
/// Telemetry tick: the finest message interval (10 Hz), mission-protocol timeouts, notices.
pub const TELEMETRY_PERIOD: Duration = Duration::from_millis(100);
/// Pause after a receive error before reading the link again, so a persistent error does not
/// spin the loop.
const RECV_ERROR_PAUSE: Duration = Duration::from_millis(100);
/// Ground-link messages waiting for the loop; a full queue holds the receive tasks back.
const INBOUND_QUEUE: usize = 1024;

/// A message with the link it came in on.
struct Incoming {
    link: usize,
    received: Received,
}

/// The vehicle process state.
pub struct Vehicle {
    cfg: ServerConfig,
    /// Our ids (component 1): what inbound commands and parameter requests must address.
    identity: super::Identity,
    ap: Autopilot,
    params: ParamStore,
    links: Vec<Arc<MavLink>>,
    sim_link: Option<usize>,
    hil: Hil,
    /// Per link, per client (SET_MESSAGE_INTERVAL acts for the peer that sent it on `udpin`,
    /// for the link on `udpout`): message intervals and when each was last sent.
    schedules: Vec<LinkSchedules>,
    /// The ground links' signing state, if there is a key file.
    signing: Option<SharedSigning>,
    boot: Instant,
    statustexts: StatusTexts,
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
    pending_notices: Vec<(StatusSeverity, String)>,
    /// When refused sensor samples were last reported.
    last_sensor_report: Option<Instant>,
    /// The rate limiter of the refused-frame reports.
    refused_frames: RefusalReports,
    /// The flight clock a `--tlog-clock flight` tlog is stamped with (µs, set per sample).
    flight_clock: super::link::TlogClock,
    /// HIGH_LATENCY2 on the `high-latency` links (MAV_CMD_CONTROL_HIGH_LATENCY); on at start.
    high_latency_on: bool,
    /// Per link: when its last HIGH_LATENCY2 left (high-latency links only).
    high_latency_sent: Vec<Option<Instant>>,
}

impl Vehicle {
    pub async fn open(
        cfg: ServerConfig,
        ap: Autopilot,
        params: ParamStore,
    ) -> anyhow::Result<Self> {
        use anyhow::Context;
        let identity = super::Identity::new(cfg.system_id, 1)?;
        let signing: Option<SharedSigning> = cfg.signing.as_ref().map(|f| {
            Arc::new(std::sync::Mutex::new(Signing::new(
                f.key.clone(),
                f.persisted_timestamp,
                super::link::signing_now(),
            )))
        });
        let flight_clock: super::link::TlogClock = Arc::new(std::sync::atomic::AtomicU64::new(
            super::link::FLIGHT_CLOCK_UNSET,
        ));
        let mut links = Vec::new();
        for (i, e) in cfg.gcs.iter().enumerate() {
            let lc = LinkConfig {
                identity,
                tlog: if i == 0 { cfg.tlog.clone() } else { None },
                tlog_flight_clock: (i == 0 && cfg.tlog_flight_time).then(|| flight_clock.clone()),
                signing: signing.clone(),
                // The link id in our signatures: the link's index (as ArduPilot uses its
                // channel number).
                signing_link_id: u8::try_from(i).unwrap_or(u8::MAX),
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
        let flight_log = if cfg.flight_log.is_some() || cfg.ulog.is_some() {
            let values: Vec<(String, f32)> = (0..params.len())
                .filter_map(|i| params.get(i))
                .map(|(def, v)| (def.name.to_string(), v as f32))
                .collect();
            Some(
                FlightLog::create_with(cfg.flight_log.as_deref(), cfg.ulog.as_deref(), values)
                    .context("creating the flight log")?,
            )
        } else {
            None
        };
        let schedules = links
            .iter()
            .map(|l| {
                if l.endpoint().serves_many() {
                    LinkSchedules::per_peer()
                } else {
                    LinkSchedules::per_link()
                }
            })
            .collect();
        let mut pending_notices = Vec::new();
        for l in &links {
            if let Some(w) = l.warning() {
                eprintln!("balloon-autopilot: warning: {w}");
                pending_notices.push((StatusSeverity::Warning, w.to_string()));
            }
        }
        let stored_current = ap.mission_current();
        Ok(Self {
            identity,
            missions: MissionProtocol::new(cfg.system_id, 1),
            mission_announced: None,
            stored_current,
            reached_repeat: None,
            last_reached_repeat: None,
            pending_notices,
            last_sensor_report: None,
            refused_frames: RefusalReports::new(Instant::now(), refusals::REPORT_PERIOD),
            high_latency_on: true,
            flight_clock,
            high_latency_sent: vec![None; links.len()],
            cfg,
            ap,
            params,
            links,
            sim_link,
            hil: Hil::default(),
            schedules,
            signing,
            boot: Instant::now(),
            statustexts: StatusTexts::default(),
            flight_log,
            announced_mode: ap_mode,
        })
    }

    /// Local address of link `i` (tests bind port 0): the ground links in the order of
    /// `ServerConfig::gcs`, then the simulator link.
    pub fn local_addr(&self, i: usize) -> SocketAddr {
        self.links[i].local_addr()
    }

    pub fn autopilot(&self) -> &Autopilot {
        &self.ap
    }

    /// Queues a STATUSTEXT for the operator, sent once a ground station can hear it (startup
    /// problems such as a damaged mission store).
    pub fn notice(&mut self, severity: StatusSeverity, text: impl Into<String>) {
        self.pending_notices.push((severity, text.into()));
    }

    /// Runs until `shutdown` resolves.
    pub async fn run(
        mut self,
        shutdown: impl std::future::Future<Output = ()>,
    ) -> anyhow::Result<()> {
        let (tx, mut rx) = mpsc::channel::<Incoming>(INBOUND_QUEUE);
        // Shutdown of the receive tasks: the loop below says so on `stop`, then waits for
        // every task to end (each holds its link; the sockets close when they have).
        let (stop, stopped) = tokio::sync::watch::channel(false);
        let mut receivers = tokio::task::JoinSet::new();
        // The simulator link is read in this loop itself (the lockstep hot path: one hop
        // fewer per step than a receive task and the channel); ground links by their tasks.
        let sim = self.sim_link.map(|i| (i, self.links[i].clone()));
        for (i, link) in self.links.iter().enumerate() {
            if Some(i) == self.sim_link {
                continue;
            }
            let link = link.clone();
            let tx = tx.clone();
            let mut stopped = stopped.clone();
            receivers.spawn(async move {
                loop {
                    let received = tokio::select! {
                        // A closed channel (the loop is gone) means stop as well.
                        _ = stopped.wait_for(|stop| *stop) => break,
                        r = link.recv() => r,
                    };
                    match received {
                        Ok(received) => {
                            if tx.send(Incoming { link: i, received }).await.is_err() {
                                break;
                            }
                        }
                        Err(e) => {
                            tracing::error!("link {i}: {e}");
                            tokio::time::sleep(RECV_ERROR_PAUSE).await;
                        }
                    }
                }
            });
        }
        drop(tx);
        let mut heartbeat = tokio::time::interval(HEARTBEAT_PERIOD);
        let mut telemetry = tokio::time::interval(TELEMETRY_PERIOD);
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
                    (link, Ok(received)) => {
                        self.handle(Incoming { link, received }).await;
                        // The rest of the set's datagram in the same pass (one select per
                        // set, not per frame: the lockstep hot path).
                        if let Some((_, l)) = &sim {
                            while let Some(received) = l.try_pending() {
                                self.handle(Incoming { link, received }).await;
                            }
                        }
                    }
                    (link, Err(e)) => {
                        tracing::error!("link {link}: {e}");
                        tokio::time::sleep(RECV_ERROR_PAUSE).await;
                    }
                },
                Some(inc) = rx.recv() => self.handle(inc).await,
                _ = heartbeat.tick() => {
                    self.check_sim_link();
                    self.ap.check_gcs_link(self.boot.elapsed().as_secs_f64());
                    self.flush_events().await;
                    let hb = self.view().heartbeat();
                    self.broadcast(&hb).await;
                    self.report_sensor_rejections().await;
                    self.report_refused_frames().await;
                    self.report_link_notices().await;
                    self.persist_signing_timestamp(false).await;
                }
                _ = telemetry.tick() => self.telemetry().await,
            }
        }
        self.shut_down(stop, receivers, rx).await
    }

    /// The end of [`Self::run`]: the receive tasks stopped and joined (so every socket is
    /// closed when this returns), then every log flushed. Every failure is reported: the
    /// first one is the error, the others go to the log.
    async fn shut_down(
        mut self,
        stop: tokio::sync::watch::Sender<bool>,
        mut receivers: tokio::task::JoinSet<()>,
        rx: mpsc::Receiver<Incoming>,
    ) -> anyhow::Result<()> {
        let _ = stop.send(true);
        // A task blocked on a full queue ends when the queue goes away.
        drop(rx);
        let mut errors: Vec<anyhow::Error> = Vec::new();
        if let Err(e) = self.write_signing_timestamp(true) {
            errors.push(e.context("saving the signing timestamp"));
        }
        let joined = tokio::time::timeout(SHUTDOWN_JOIN_TIMEOUT, async {
            while let Some(r) = receivers.join_next().await {
                if let Err(e) = r {
                    tracing::error!("a receive task failed: {e}");
                }
            }
        })
        .await;
        if joined.is_err() {
            receivers.abort_all();
            errors.push(anyhow::anyhow!(
                "{} receive task(s) did not stop within {:?}",
                receivers.len(),
                SHUTDOWN_JOIN_TIMEOUT
            ));
            while receivers.join_next().await.is_some() {}
        }
        for (i, l) in self.links.iter().enumerate() {
            if let Err(e) = l.flush_tlog() {
                errors
                    .push(anyhow::Error::new(e).context(format!("flushing the tlog of link {i}")));
            }
        }
        if let Some(log) = &mut self.flight_log
            && let Err(e) = log.flush()
        {
            errors.push(anyhow::Error::new(e).context("flushing the flight log"));
        }
        let mut errors = errors.into_iter();
        match errors.next() {
            None => Ok(()),
            Some(first) => {
                for e in errors {
                    tracing::error!("{e:#}");
                }
                Err(first)
            }
        }
    }

    /// Sensor samples the core refused since the last report, one STATUSTEXT per reason with
    /// its count, at most every [`SENSOR_REPORT_PERIOD`] (a flood of bad frames is one line
    /// per reason, not one per frame).
    async fn report_sensor_rejections(&mut self) {
        let now = Instant::now();
        if self
            .last_sensor_report
            .is_some_and(|t| now.saturating_duration_since(t) < SENSOR_REPORT_PERIOD)
        {
            return;
        }
        let reports = self.ap.take_sensor_rejections();
        if reports.is_empty() {
            return;
        }
        self.last_sensor_report = Some(now);
        for r in reports {
            self.statustext(StatusSeverity::Warning, &r.to_string())
                .await;
        }
    }

    /// Frames the links refused (bad CRC, malformed, ...), counted per reason and told to the
    /// operator at most once per reason per [`refusals::REPORT_PERIOD`] ([`super::refusals`]):
    /// a flood is a line every 10 s with its count, not a STATUSTEXT per frame.
    async fn report_refused_frames(&mut self) {
        let stats: Vec<super::LinkStats> = self.links.iter().map(|l| l.stats()).collect();
        let lines = self
            .refused_frames
            .poll(Instant::now(), refusals::totals(&stats));
        for line in lines {
            tracing::warn!("{line}");
            self.statustext(StatusSeverity::Warning, &line).await;
        }
    }

    /// Stream connections that came or went (a TCP client, a serial device), on stderr and as
    /// STATUSTEXT to every ground station that can hear (a lost connection is a WARNING, a new
    /// one a NOTICE). The simulator link's are logged and said too: it may be a serial cable.
    async fn report_link_notices(&mut self) {
        let notices: Vec<(usize, super::LinkNotice)> = self
            .links
            .iter()
            .enumerate()
            .flat_map(|(i, l)| l.take_notices().into_iter().map(move |n| (i, n)))
            .collect();
        for (i, n) in notices {
            let text = format!("link {i}: {}", n.text);
            eprintln!("balloon-autopilot: {text}");
            let severity = if n.up {
                StatusSeverity::Notice
            } else {
                StatusSeverity::Warning
            };
            self.statustext(severity, &text).await;
        }
    }

    /// What telemetry reads, now.
    fn view(&self) -> Telemetry<'_> {
        Telemetry {
            ap: &self.ap,
            hil: &self.hil,
            system_id: self.cfg.system_id,
            home_lat_deg: self.cfg.home_lat_deg,
            home_lon_deg: self.cfg.home_lon_deg,
            hil_enabled: self.sim_link.is_some(),
            sensors_fresh: self.hil.fresh(self.cfg.sim_timeout, Instant::now()),
            imu: self.hil.imu_status(self.cfg.sim_timeout, Instant::now()),
        }
    }

    /// A flight-log row if this sample starts a new second; a write error is reported once
    /// and ends the log (the vehicle flies on).
    async fn record_flight_log(&mut self, time_us: u64, dp_pa: f64) {
        let Some(log) = &mut self.flight_log else {
            return;
        };
        if let Err(e) = log.record(time_us, &self.ap, dp_pa) {
            self.flight_log = None;
            self.statustext(StatusSeverity::Error, &format!("flight log stopped: {e}"))
                .await;
        }
    }

    /// `msg` to every ground link but the high-latency ones (they carry HIGH_LATENCY2 and
    /// command acks only).
    async fn broadcast(&self, msg: &MavMessage) {
        for (i, l) in self.links.iter().enumerate() {
            if Some(i) != self.sim_link && !self.is_high_latency(i) {
                let _ = l.broadcast(msg).await;
            }
        }
    }

    /// Whether ground link `link` is marked `high-latency`.
    fn is_high_latency(&self, link: usize) -> bool {
        Some(link) != self.sim_link && self.links[link].endpoint().high_latency_s().is_some()
    }

    /// HIGH_LATENCY2 on each high-latency link whose interval is over (while switched on).
    async fn send_high_latency(&mut self, now: Instant) {
        if !self.high_latency_on {
            return;
        }
        for i in 0..self.links.len() {
            let Some(interval_s) = self.links[i].endpoint().high_latency_s() else {
                continue;
            };
            if Some(i) == self.sim_link {
                continue;
            }
            let due = self.high_latency_sent[i].is_none_or(|t| {
                now.saturating_duration_since(t).as_secs_f64()
                    >= f64::from(interval_s) - streams::EARLY_S
            });
            if due {
                self.high_latency_sent[i] = Some(now);
                let msg = self.view().high_latency2();
                let _ = self.links[i].broadcast(&msg).await;
            }
        }
    }

    async fn reply(&self, link: usize, peer: SocketAddr, msg: &MavMessage) {
        let _ = self.links[link].send_to(peer, msg).await;
    }

    fn check_sim_link(&mut self) {
        if self.sim_link.is_some() {
            self.hil
                .check_timeout(&mut self.ap, self.cfg.sim_timeout, Instant::now());
        }
    }

    async fn flush_events(&mut self) {
        for e in self.ap.take_events() {
            // The flight's event log, in flight time (stderr; balloon-sitl keeps it; the ULog).
            eprintln!("{EVENT_PREFIX}{:.1} s: {}", e.time_s, e.text);
            if let Some(log) = &mut self.flight_log
                && let Err(err) = log.event(
                    super::statustext::mav_severity(e.severity) as u8,
                    e.time_s,
                    &e.text,
                )
            {
                tracing::error!("flight log: {err}");
            }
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
        if let Some(m) = self.view().message(MISSION_CURRENT_DATA::ID) {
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
            self.statustext(StatusSeverity::Error, &format!("mission not saved: {e}"))
                .await;
        }
    }

    /// Writes the geofence to its store (next to the mission store), if there is one.
    async fn persist_fence(&mut self) {
        let Some(path) = self.cfg.mission_store.as_deref().map(store::fence_path) else {
            return;
        };
        let fence = StoredMission {
            items: self.ap.fence_items().to_vec(),
            current: 0,
        };
        if let Err(e) = store::save(&path, &fence) {
            tracing::error!("{e}");
            self.statustext(StatusSeverity::Error, &format!("geofence not saved: {e}"))
                .await;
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
                MissionOutput::FenceChanged => self.persist_fence().await,
                MissionOutput::Notice { severity, text } => self.statustext(severity, &text).await,
            }
        }
    }

    /// STATUSTEXT to every ground station ([`StatusTexts`] chunks long texts).
    async fn statustext(&mut self, severity: StatusSeverity, text: &str) {
        for msg in self.statustexts.messages(severity, text) {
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
                if !self
                    .identity
                    .is_addressed_by(raw.target_system, raw.target_component)
                {
                    return; // not for us: no answer
                }
                // A command the dialect could not parse (its id, or COMMAND_INT's frame,
                // unknown to it): nothing the vehicle handles.
                let ack = raw.ack(MavResult::MAV_RESULT_UNSUPPORTED, &header);
                let _ = self.links[link].send_command_ack(peer, &ack).await;
            }
            Inbound::Message(m) => {
                self.handle_gcs(link, peer, &header, received.authenticated, m)
                    .await
            }
            // No mission traffic on a high-latency link.
            Inbound::MissionItem(_) if self.is_high_latency(link) => {}
            Inbound::MissionItem(raw) => {
                let (to, request) = mission_protocol::Request::from_raw_item(&raw);
                self.mission_request(link, peer, &header, to, request).await;
            }
        }
        self.flush_events().await;
    }

    /// One message of the simulator link ([`super::hil`]); a completed step is answered where
    /// it came from.
    async fn handle_sim(&mut self, link: usize, peer: SocketAddr, m: &MavMessage) {
        let Some(step) = self.hil.on_message(m, &mut self.ap, Instant::now()) else {
            return;
        };
        self.reply(link, peer, &step.reply).await;
        // Only samples the core adopted are logged: a refused one (a time far in the future,
        // say) must not move the log's clock; a new sensor session restarts it.
        if matches!(
            self.ap.last_sample(),
            Some(Verdict::NewSession { .. } | Verdict::Adopted)
        ) {
            self.flight_clock
                .store(step.time_usec, std::sync::atomic::Ordering::Relaxed);
        }
        match self.ap.last_sample() {
            Some(Verdict::NewSession { .. }) => {
                if let Some(log) = &mut self.flight_log {
                    log.restart_session();
                }
                self.record_flight_log(step.time_usec, step.dp_pa).await;
            }
            Some(Verdict::Adopted) => self.record_flight_log(step.time_usec, step.dp_pa).await,
            _ => {}
        }
        self.flush_events().await;
    }

    async fn handle_gcs(
        &mut self,
        link: usize,
        peer: SocketAddr,
        header: &mavlink::MavHeader,
        authenticated: bool,
        m: MavMessage,
    ) {
        // A high-latency link carries commands (and their acks) and heartbeats, nothing else:
        // no parameter, mission or other traffic there (the MAVLink high-latency protocol).
        if self.is_high_latency(link)
            && commands::fields(&m).is_none()
            && !matches!(m, MavMessage::HEARTBEAT(_))
        {
            return;
        }
        if let Some((command, p, frame)) = commands::fields(&m) {
            if !commands::for_us(&m, self.identity) {
                return; // for another system or component: no effect, no ack
            }
            let result = self
                .command(link, peer, header, command as u16, p, frame)
                .await;
            self.reply(link, peer, &commands::ack(command, result, header))
                .await;
            return;
        }
        if let Some(outputs) = params::handle(&m, &mut self.params, self.identity) {
            self.param_outputs(link, peer, outputs).await;
            return;
        }
        match m {
            MavMessage::SETUP_SIGNING(d) => {
                if self
                    .identity
                    .is_addressed_by(d.target_system, d.target_component)
                {
                    self.setup_signing(link, authenticated, &d).await;
                }
            }
            // A ground station's heartbeat (not our own system's): the link failsafe's fact,
            // in wall time ([`balloon_flight::failsafe`]). With signing on only a signed heartbeat
            // counts: HEARTBEAT passes unsigned, and a stranger's must not hold the failsafe off.
            MavMessage::HEARTBEAT(h)
                if h.mavtype == MavType::MAV_TYPE_GCS
                    && header.system_id != u32::from(self.cfg.system_id)
                    && (authenticated || !self.signing_active()) =>
            {
                self.ap.gcs_heartbeat(self.boot.elapsed().as_secs_f64());
            }
            // TIMESYNC requests are answered at once (the round trip is what the sender
            // measures); replies to someone else's requests are ignored.
            MavMessage::TIMESYNC(d) => {
                let now_ns = (self.ap.time_s() * 1e9) as i64;
                if let Some(reply) = streams::timesync_reply(&d, header, self.identity, now_ns) {
                    self.reply(link, peer, &reply).await;
                }
            }
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(d) => {
                let frame = d.coordinate_frame as u32 as u8;
                let refusal = match commands::position_target(d.alt, frame, &self.command_state()) {
                    Ok(request) => request
                        .apply(&mut self.ap)
                        .err()
                        .map(commands::position_target_refused),
                    Err(notice) => Some(notice),
                };
                if let Some(notice) = refusal {
                    self.effects(link, peer, vec![notice]).await;
                }
            }
            other => {
                if let Some((to, request)) = mission_protocol::Request::from_message(&other) {
                    self.mission_request(link, peer, header, to, request).await;
                }
            }
        }
    }

    /// `true` while a signing key is set: only authenticated frames speak for a peer then.
    fn signing_active(&self) -> bool {
        self.signing
            .as_ref()
            .is_some_and(|s| s.lock().unwrap_or_else(|e| e.into_inner()).active())
    }

    /// SETUP_SIGNING ([`sign::setup_decision`]): the key file is written (owner-only) before
    /// the key is used, so a key the vehicle signs with survives a restart; a refusal or a
    /// failed write leaves signing as it was. The answer is a STATUSTEXT (the message has no
    /// ack); it never contains the key.
    async fn setup_signing(&mut self, link: usize, authenticated: bool, d: &SETUP_SIGNING_DATA) {
        let marked = self.links[link].endpoint().signing_setup();
        let (Some(files), Some(signing)) = (self.cfg.signing.clone(), self.signing.clone()) else {
            let SetupDecision::Refuse(why) =
                sign::setup_decision(false, authenticated, marked, false)
            else {
                return;
            };
            self.signing_refused(why).await;
            return;
        };
        let active = signing.lock().unwrap_or_else(|e| e.into_inner()).active();
        if let SetupDecision::Refuse(why) =
            sign::setup_decision(active, authenticated, marked, true)
        {
            self.signing_refused(why).await;
            return;
        }
        let key = SigningKey::new(d.secret_key);
        if let Err(e) = key_store::save_key(&files.key_file, &key) {
            let text = format!(
                "signing key not saved to {}: {e}; signing unchanged",
                files.key_file.display()
            );
            tracing::error!("{text}");
            self.statustext(StatusSeverity::Error, &text).await;
            return;
        }
        let off = key.is_disabled();
        signing.lock().unwrap_or_else(|e| e.into_inner()).set_key(
            key,
            d.initial_timestamp,
            super::link::signing_now(),
        );
        if let Err(e) = self.write_signing_timestamp(true) {
            tracing::error!("{e:#}");
        }
        let text = if off {
            "Signing disabled by SETUP_SIGNING (all-zero key)"
        } else {
            "Signing key set by SETUP_SIGNING: signing on"
        };
        tracing::warn!(link, "{text}");
        self.statustext(StatusSeverity::Notice, text).await;
    }

    async fn signing_refused(&mut self, why: &str) {
        let text = format!("SETUP_SIGNING refused: {why}");
        tracing::warn!("{text}");
        self.statustext(StatusSeverity::Warning, &text).await;
    }

    /// Writes the signing timestamp file if it is due (`force`: now, at shutdown or after a
    /// key change); a failure is reported (STATUSTEXT, log) and tried again at the next tick.
    async fn persist_signing_timestamp(&mut self, force: bool) {
        if let Err(e) = self.write_signing_timestamp(force) {
            let text = format!("{e:#}");
            tracing::error!("{text}");
            self.statustext(StatusSeverity::Error, &text).await;
        }
    }

    fn write_signing_timestamp(&self, force: bool) -> anyhow::Result<()> {
        let (Some(files), Some(signing)) = (&self.cfg.signing, &self.signing) else {
            return Ok(());
        };
        let mut signing = signing.lock().unwrap_or_else(|e| e.into_inner());
        let value = match (force && signing.active(), signing.persist_due()) {
            (true, _) => signing.persist_value(),
            (false, Some(v)) => v,
            (false, None) => return Ok(()),
        };
        key_store::save_timestamp(&files.key_file, value).map_err(|e| {
            anyhow::anyhow!(
                "signing timestamp not saved to {}: {e}",
                key_store::timestamp_path(&files.key_file).display()
            )
        })?;
        signing.persisted(value);
        Ok(())
    }

    async fn param_outputs(&mut self, link: usize, peer: SocketAddr, outputs: Vec<params::Output>) {
        for o in outputs {
            match o {
                params::Output::Reply(m) => self.reply(link, peer, &m).await,
                params::Output::Broadcast(m) => self.broadcast(&m).await,
                params::Output::Changed => {
                    let (v, s) = self.params.apply(self.ap.params(), self.ap.settings());
                    self.ap.reconfigure(v, s);
                    if let Some((severity, text)) =
                        params::save(&self.params, self.cfg.param_file.as_deref())
                    {
                        self.statustext(severity, &text).await;
                    }
                }
                params::Output::Notice { severity, text } => self.statustext(severity, &text).await,
            }
        }
    }

    /// What a command reads besides its own fields.
    fn command_state(&self) -> commands::State {
        commands::State {
            home_altitude_m: self.ap.params().home_altitude_m,
            takeoff_altitude_above_home_m: params::takeoff_altitude_above_home_m(&self.params),
            have_sensor_data: self.hil.last_readings.is_some(),
            have_imu_data: self.hil.imu.iter().any(Option::is_some),
            has_high_latency_link: (0..self.links.len()).any(|i| self.is_high_latency(i)),
        }
    }

    /// One command ([`commands::decide`]): the core asked if it decides, the effects carried
    /// out; the result for the ack.
    async fn command(
        &mut self,
        link: usize,
        peer: SocketAddr,
        header: &mavlink::MavHeader,
        id: u16,
        p: [f32; 7],
        frame: Option<u8>,
    ) -> MavResult {
        let (result, effects) = match commands::decide(id, p, frame, &self.command_state()) {
            Decision::Done { result, effects } => (result, effects),
            Decision::Core { request, on_accept } => {
                let answer = request.apply(&mut self.ap);
                commands::settle(id, answer, on_accept)
            }
            Decision::SetMissionCurrent {
                seq_param,
                reset_param,
            } => {
                let from = Peer {
                    system_id: header.system_id as u8,
                    component_id: header.component_id,
                    route: (link, peer),
                };
                let (result, outputs) =
                    self.missions
                        .set_current_command(&from, seq_param, reset_param, &mut self.ap);
                self.mission_outputs(outputs).await;
                (result, Vec::new())
            }
        };
        self.effects(link, peer, effects).await;
        result
    }

    /// Carries out a command's effects for the requester at (`link`, `peer`).
    async fn effects(&mut self, link: usize, peer: SocketAddr, effects: Vec<Effect>) {
        for e in effects {
            match e {
                Effect::Reply(Requested::Message(id)) => {
                    for msg in self.view().messages(id) {
                        self.reply(link, peer, &msg).await;
                    }
                }
                Effect::Reply(Requested::AvailableMode(i)) => {
                    if let Some(msg) = modes::available_mode(i) {
                        self.reply(link, peer, &msg).await;
                    }
                }
                Effect::SetMessageInterval {
                    message_id,
                    interval_s,
                } => self.schedules[link]
                    .for_peer(peer)
                    .set_interval(message_id, interval_s),
                Effect::SetHighLatency(on) => {
                    if self.high_latency_on != on {
                        self.high_latency_on = on;
                        // Due at once when switched on.
                        self.high_latency_sent.iter_mut().for_each(|t| *t = None);
                        let text = if on {
                            "High-latency link on: HIGH_LATENCY2 sent"
                        } else {
                            "High-latency link off: nothing sent on it"
                        };
                        tracing::info!("{text}");
                        self.statustext(StatusSeverity::Info, text).await;
                    }
                }
                Effect::ReportInterval { message_id } => {
                    let msg =
                        streams::message_interval(message_id, self.schedules[link].for_peer(peer));
                    self.reply(link, peer, &msg).await;
                }
                Effect::Notice { severity, text } => self.statustext(severity, &text).await,
            }
        }
    }

    async fn telemetry(&mut self) {
        let now = Instant::now();
        if self.ap.mode() != self.announced_mode {
            self.announced_mode = self.ap.mode();
            self.broadcast(&modes::current_mode(self.ap.mode())).await;
        }
        // Each client at its own rates; a message due for several is built once.
        let mut due: Vec<(usize, SocketAddr, Vec<u32>)> = Vec::new();
        let normal: Vec<usize> = (0..self.links.len())
            .filter(|link| Some(*link) != self.sim_link && !self.is_high_latency(*link))
            .collect();
        for link in normal {
            let targets = self.links[link].broadcast_targets();
            for (peer, ids) in self.schedules[link].due(now, &targets) {
                due.push((link, peer, ids));
            }
        }
        {
            let view = self.view();
            let mut built: HashMap<u32, Vec<MavMessage>> = HashMap::new();
            for (link, peer, ids) in &due {
                for id in ids {
                    let msgs = built.entry(*id).or_insert_with(|| view.messages(*id));
                    for m in msgs.iter() {
                        let _ = self.links[*link].send_to(*peer, m).await;
                    }
                }
            }
        }
        self.send_high_latency(now).await;
        // MISSION_ITEM_REACHED again once a second of wall time (MAVSDK's progress needs it).
        if let Some((seq, left @ 1..)) = self.reached_repeat
            && self
                .last_reached_repeat
                .is_none_or(|t| now.duration_since(t) >= REACHED_REPEAT_PERIOD)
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
