//! The HIL link over real UDP sockets on localhost, against a fake autopilot thread that
//! answers every `HIL_SENSOR` with `HIL_ACTUATOR_CONTROLS { controls[0] = 0.1 kg/s,
//! controls[1] = 1 (release) }`: lockstep (one answer per set, sim time advancing by one
//! step per answer), the release latch and the blower command reaching the model, an
//! autopilot that starts late (resends, no lost or skipped steps), pacing, and the
//! determinism of the `link` subcommand's CSV.

use std::net::{SocketAddr, UdpSocket};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use balloon_sim::config::Config;
use balloon_sim::hil::{self, LinkEnd, LinkOptions, LinkSummary};
use balloon_sim::model::Phase;
use balloon_sim::sensors::SensorModel;
use balloon_sim::sim::Simulator;
use mavlink::dialects::ardupilotmega::{
    HIL_ACTUATOR_CONTROLS_DATA, HilActuatorControlsFlags, MavMessage, MavModeFlag,
};
use mavlink::{MavHeader, MavlinkVersion, Message};

const BIN: &str = env!("CARGO_BIN_EXE_balloon-sim");
const BLOWER_KGS: f32 = 0.1;

/// What the fake autopilot saw.
#[derive(Debug, Default)]
struct Seen {
    /// Message ids in arrival order.
    ids: Vec<u32>,
    /// `HIL_SENSOR.time_usec` of every set received (resends included), in order.
    sensor_times: Vec<u64>,
    /// `time_usec` of every answer sent.
    answered: Vec<u64>,
    /// Source system and component ids of the frames.
    identities: Vec<(u32, u8)>,
}

struct FakeAutopilot {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    handle: JoinHandle<Seen>,
}

impl FakeAutopilot {
    /// Binds 127.0.0.1:0; ignores everything for `silent_for` after the first datagram,
    /// then answers every HIL_SENSOR (MAVLink 2, system 1 component 1).
    fn spawn(silent_for: Duration) -> Self {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        socket
            .set_read_timeout(Some(Duration::from_millis(20)))
            .unwrap();
        let addr = socket.local_addr().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let handle = std::thread::spawn(move || {
            let mut seen = Seen::default();
            let mut first: Option<Instant> = None;
            let mut buf = [0u8; 2048];
            let mut seq = 0u8;
            while !flag.load(Ordering::Relaxed) {
                let Ok((n, from)) = socket.recv_from(&mut buf) else {
                    continue;
                };
                let t0 = *first.get_or_insert_with(Instant::now);
                let mut reader = mavlink::MavlinkReader::new(&buf[..n]);
                while let Ok((h, msg)) = reader.read_any_message::<MavMessage>() {
                    seen.ids.push(msg.message_id());
                    seen.identities.push((h.system_id, h.component_id));
                    let MavMessage::HIL_SENSOR(s) = msg else {
                        continue;
                    };
                    seen.sensor_times.push(s.time_usec);
                    if t0.elapsed() < silent_for {
                        continue;
                    }
                    let mut controls = [0.0f32; 16];
                    controls[0] = BLOWER_KGS;
                    controls[1] = 1.0;
                    let answer = MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
                        time_usec: s.time_usec,
                        flags: HilActuatorControlsFlags::empty(),
                        controls,
                        mode: MavModeFlag::empty(),
                    });
                    let header = MavHeader {
                        system_id: 1,
                        component_id: 1,
                        sequence: seq,
                    };
                    seq = seq.wrapping_add(1);
                    let mut out = Vec::new();
                    mavlink::write_versioned_msg(&mut out, MavlinkVersion::V2, header, &answer)
                        .unwrap();
                    // Noise the sim must ignore: garbage, then the answer.
                    socket.send_to(b"\xfd\x09not mavlink", from).unwrap();
                    socket.send_to(&out, from).unwrap();
                    seen.answered.push(s.time_usec);
                }
            }
            seen
        });
        Self { addr, stop, handle }
    }

    fn finish(self) -> Seen {
        self.stop.store(true, Ordering::Relaxed);
        self.handle.join().unwrap()
    }
}

fn fly(cfg: &Config, opts: impl Fn(SocketAddr) -> LinkOptions, silent_for: Duration) -> Flight {
    let autopilot = FakeAutopilot::spawn(silent_for);
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut sim = Simulator::new(cfg);
    let mut sensors = SensorModel::new(&cfg.sensors, &cfg.launch);
    let mut instants = Vec::new();
    let started = Instant::now();
    let summary = hil::run_link(
        &mut sim,
        &mut sensors,
        &socket,
        &opts(autopilot.addr),
        |s| {
            instants.push((s.time_s(), s.state.ballonet_air_kg()));
            Ok(())
        },
    )
    .unwrap();
    let wall = started.elapsed();
    Flight {
        sim,
        summary,
        instants,
        seen: autopilot.finish(),
        wall,
    }
}

struct Flight {
    sim: Simulator,
    summary: LinkSummary,
    instants: Vec<(f64, f64)>,
    seen: Seen,
    wall: Duration,
}

fn for_duration(d: f64) -> impl Fn(SocketAddr) -> LinkOptions {
    move |peer| LinkOptions {
        duration_s: Some(d),
        ..LinkOptions::new(peer)
    }
}

#[test]
fn lockstep_one_answer_per_set_releases_and_blows() {
    let cfg = Config::default();
    // A generous resend timeout, so that a loaded test machine cannot cause a resend.
    let opts = |peer| LinkOptions {
        duration_s: Some(30.0),
        resend_after: Duration::from_secs(10),
        ..LinkOptions::new(peer)
    };
    let f = fly(&cfg, opts, Duration::ZERO);
    let step_us = 100_000u64;

    assert_eq!(f.summary.end, LinkEnd::Duration);
    assert_eq!(f.summary.steps, 300);
    assert_eq!(f.summary.sets, 301);
    assert_eq!(f.summary.resends, 0, "answered at once: {:?}", f.summary);
    assert_eq!(f.summary.released_at_s, Some(0.0));
    assert_eq!(f.sim.state.phase, Phase::Flying);
    assert!((f.sim.time_s() - 30.0).abs() < 1e-9);

    // One set per instant, each exactly SYSTEM_TIME, BATTERY_STATUS, NAMED_VALUE_FLOAT x6,
    // HIL_GPS, HIL_STATE_QUATERNION, HIL_SENSOR (last), all from system 1 component 51.
    let expected: Vec<u32> = (0..301)
        .flat_map(|_| [2, 147, 251, 251, 251, 251, 251, 251, 113, 115, 107])
        .collect();
    assert_eq!(f.seen.ids, expected);
    assert!(f.seen.identities.iter().all(|&i| i == (1, 51)));
    let times: Vec<u64> = (0..=300).map(|k| k * step_us).collect();
    assert_eq!(
        f.seen.sensor_times, times,
        "strictly increasing by one step"
    );
    assert_eq!(f.seen.answered, times, "one answer per set");

    // The callback saw every instant once, one step apart.
    assert_eq!(f.instants.len(), 301);
    for (k, (t, _)) in f.instants.iter().enumerate() {
        assert!((t - k as f64 * 0.1).abs() < 1e-9, "instant {k} at {t}");
    }

    // Released from the first answer on; the blower ran at 0.1 kg/s behind its lag:
    // m(T) - m(0) = c (T - tau (1 - exp(-T / tau))).
    let c = f64::from(BLOWER_KGS);
    let tau = cfg.blower.time_constant_s;
    let t = 30.0;
    let expected_gain = c * (t - tau * (1.0 - (-t / tau).exp()));
    let gain = f.sim.state.ballonet_air_kg() - cfg.gas.initial_ballonet_air_kg;
    assert!(
        (gain / expected_gain - 1.0).abs() < 2e-3,
        "ballonet air grew {gain} kg, expected {expected_gain} kg"
    );
    assert!(
        f.sim.state.altitude_m() > cfg.launch.altitude_m + 10.0,
        "flying"
    );
    assert_eq!(f.sim.actuators.blower_cmd_kgs, c);
}

#[test]
fn a_late_autopilot_gets_resends_and_no_step_is_lost_or_skipped() {
    let cfg = Config::default();
    let late = fly(&cfg, for_duration(5.0), Duration::from_secs(1));
    assert!(late.summary.resends >= 1, "{:?}", late.summary);
    assert_eq!(late.summary.steps, 50);
    assert_eq!(late.summary.sets, 51);
    assert!(late.wall >= Duration::from_secs(1));

    // The t = 0 set came again and again until answered, then every instant in order.
    let times = &late.seen.sensor_times;
    let zeros = times.iter().take_while(|&&t| t == 0).count();
    assert!(zeros >= 2, "{times:?}");
    assert!(
        times
            .windows(2)
            .all(|w| w[1] == w[0] || w[1] == w[0] + 100_000)
    );
    let mut distinct = times.clone();
    distinct.dedup();
    assert_eq!(distinct, (0..=50).map(|k| k * 100_000).collect::<Vec<_>>());
    assert_eq!(late.instants.len(), 51);

    // The same flight as with a prompt autopilot: waiting changed nothing.
    let prompt = fly(&cfg, for_duration(5.0), Duration::ZERO);
    assert_eq!(late.sim.state, prompt.sim.state);
    assert_eq!(late.instants, prompt.instants);
}

#[test]
fn speed_paces_sim_time_to_wall_time() {
    let cfg = Config::default();
    let f = fly(
        &cfg,
        |peer| LinkOptions {
            duration_s: Some(1.0),
            speed: Some(2.0),
            ..LinkOptions::new(peer)
        },
        Duration::ZERO,
    );
    assert_eq!(f.summary.steps, 10);
    assert!(f.wall >= Duration::from_millis(500), "{:?}", f.wall);
    assert!(f.wall < Duration::from_secs(5), "{:?}", f.wall);
}

fn link_csv(dir: &std::path::Path, name: &str, duration: &str) -> String {
    let autopilot = FakeAutopilot::spawn(Duration::ZERO);
    let out = dir.join(name);
    let o = Command::new(BIN)
        .args([
            "link",
            "--connect",
            &autopilot.addr.to_string(),
            "--duration",
            duration,
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    autopilot.finish();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read_to_string(out).unwrap()
}

#[test]
fn link_cli_writes_the_run_columns_at_1_hz_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let a = link_csv(dir.path(), "a.csv", "20");
    let b = link_csv(dir.path(), "b.csv", "20");
    assert_eq!(a, b, "same config, same CSV");
    let lines: Vec<&str> = a.lines().collect();
    assert_eq!(lines.len(), 1 + 21, "header + t = 0..=20 s");
    assert!(lines[0].starts_with("time_s,phase,regime,altitude_m"));
    let cols = lines[0].split(',').count();
    for (k, line) in lines[1..].iter().enumerate() {
        let v: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        assert_eq!(v.len(), cols);
        assert!((v[0] - k as f64).abs() < 1e-6, "row {k}: t = {}", v[0]);
        assert_eq!(v[1], 1.0, "flying from the first answer");
    }
    let blower = lines[0]
        .split(',')
        .position(|c| c == "blower_cmd_kgs")
        .unwrap();
    let last: Vec<f64> = lines[21].split(',').map(|x| x.parse().unwrap()).collect();
    assert!((last[blower] - f64::from(BLOWER_KGS)).abs() < 1e-6);

    // The header is `run`'s.
    let run_out = dir.path().join("run.csv");
    let o = Command::new(BIN)
        .args(["run", "--duration", "1", "--out", run_out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success());
    let run = std::fs::read_to_string(run_out).unwrap();
    assert_eq!(run.lines().next(), Some(lines[0]));
}

#[test]
fn link_cli_rejects_bad_arguments_with_exit_2() {
    for args in [
        &["link", "--speed", "0"][..],
        &["link", "--speed", "-1"],
        &["link", "--speed", "fast"],
        &["link", "--duration", "-5"],
        &["link", "--connect", "nowhere"],
    ] {
        let o = Command::new(BIN).args(args).output().unwrap();
        assert_eq!(
            o.status.code(),
            Some(2),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
}
