//! The HIL link over a real TCP connection on localhost, both ways round, against a fake
//! autopilot thread that frames the byte stream (`balloon_hil::FrameBuffer`) and answers every
//! `HIL_SENSOR` with `HIL_ACTUATOR_CONTROLS { controls[0] = 0.1 kg/s, controls[1] = 1 }`:
//! lockstep over a stream (one answer per set), the release and the blower command reaching
//! the model, and a `tcpout` link that waits for an autopilot that starts late.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::thread::JoinHandle;
use std::time::Duration;

use balloon_hil::dialect::{MavMessage, MavModeFlag};
use balloon_hil::{ActuatorCommand, FrameBuffer, actuator_message, encode_set};
use balloon_sim::config::Config;
use balloon_sim::hil::{self, LinkEnd, LinkOptions, StreamTransport};
use balloon_sim::link::Endpoint;
use balloon_sim::model::Phase;
use balloon_sim::sensors::SensorModel;
use balloon_sim::sim::Simulator;

/// Answers every HIL_SENSOR on `stream` until the peer closes; returns the times answered.
fn answer_all(mut stream: TcpStream) -> Vec<u64> {
    let mut frames = FrameBuffer::new();
    let mut buf = [0u8; 4096];
    let mut answered = Vec::new();
    let mut sequence = 0u8;
    loop {
        let n = match stream.read(&mut buf) {
            Ok(0) | Err(_) => return answered,
            Ok(n) => n,
        };
        for m in frames.push(&buf[..n]) {
            if let MavMessage::HIL_SENSOR(s) = m {
                let answer = actuator_message(
                    &ActuatorCommand {
                        time_us: s.time_usec,
                        blower_cmd_kgs: 0.1,
                        release: true,
                        cut: false,
                    },
                    MavModeFlag::empty(),
                );
                if stream
                    .write_all(&encode_set(&[answer], &mut sequence))
                    .is_err()
                {
                    return answered;
                }
                answered.push(s.time_usec);
            }
        }
    }
}

fn fly(endpoint: &str, steps: u64) -> (Simulator, hil::LinkSummary) {
    let cfg = Config::default();
    let mut sim = Simulator::new(&cfg);
    let mut sensors = SensorModel::for_config(&cfg);
    let endpoint: Endpoint = endpoint.parse().unwrap();
    let mut transport = StreamTransport::open(&endpoint).unwrap();
    let opts = LinkOptions {
        duration_s: Some(steps as f64 * sim.step_s()),
        resend_after: Duration::from_millis(200),
        ..LinkOptions::new("0.0.0.0:0".parse().unwrap())
    };
    let summary =
        hil::run_link_over(&mut sim, &mut sensors, &mut transport, &opts, |_| Ok(())).unwrap();
    (sim, summary)
}

fn autopilot_listening() -> (u16, JoinHandle<Vec<u64>>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let handle = std::thread::spawn(move || answer_all(listener.accept().unwrap().0));
    (port, handle)
}

#[test]
fn tcpout_flies_in_lockstep_with_an_autopilot_listening() {
    let (port, autopilot) = autopilot_listening();
    let (sim, summary) = fly(&format!("tcpout:127.0.0.1:{port}"), 50);
    assert_eq!(summary.end, LinkEnd::Duration);
    assert_eq!((summary.steps, summary.sets), (50, 51));
    assert!((sim.time_s() - 5.0).abs() < 1e-9, "{}", sim.time_s());
    assert_eq!(summary.released_at_s, Some(0.0));
    assert_ne!(sim.state.phase, Phase::Held);
    assert!((sim.actuators.blower_cmd_kgs - f64::from(0.1f32)).abs() < 1e-12);
    // Each instant answered once, in order (a resend before the connection was up is
    // answered again with the same time).
    let mut answered = autopilot.join().unwrap();
    answered.dedup();
    assert_eq!(answered.len(), 51, "{answered:?}");
    assert!(answered.windows(2).all(|w| w[1] == w[0] + 100_000));
}

#[test]
fn tcpout_waits_for_an_autopilot_that_starts_late() {
    // Reserve a port, then free it: nothing listens for the first half second.
    let port = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let autopilot = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(500));
        answer_all(
            TcpListener::bind(("127.0.0.1", port))
                .unwrap()
                .accept()
                .unwrap()
                .0,
        )
    });
    let (_, summary) = fly(&format!("tcpout:127.0.0.1:{port}"), 20);
    assert_eq!((summary.steps, summary.sets), (20, 21));
    assert!(summary.resends >= 1, "{summary:?}");
    assert!(autopilot.join().unwrap().len() >= 21);
}

#[test]
fn tcpin_flies_in_lockstep_with_an_autopilot_connecting() {
    let cfg = Config::default();
    let mut sim = Simulator::new(&cfg);
    let mut sensors = SensorModel::for_config(&cfg);
    let endpoint: Endpoint = "tcpin:127.0.0.1:0".parse().unwrap();
    let mut transport = StreamTransport::open(&endpoint).unwrap();
    let port = transport.local_addr().port();
    assert_ne!(port, 0);
    let autopilot =
        std::thread::spawn(move || answer_all(TcpStream::connect(("127.0.0.1", port)).unwrap()));
    let opts = LinkOptions {
        duration_s: Some(3.0),
        resend_after: Duration::from_millis(200),
        ..LinkOptions::new("0.0.0.0:0".parse().unwrap())
    };
    let summary =
        hil::run_link_over(&mut sim, &mut sensors, &mut transport, &opts, |_| Ok(())).unwrap();
    assert_eq!((summary.steps, summary.sets), (30, 31));
    drop(transport);
    let mut answered = autopilot.join().unwrap();
    answered.dedup();
    assert_eq!(answered.len(), 31);
}

#[test]
fn a_udp_endpoint_is_not_a_stream_transport() {
    let e: Endpoint = "udpout:127.0.0.1:4560".parse().unwrap();
    let err = StreamTransport::open(&e).err().unwrap().to_string();
    assert!(err.contains("not a byte stream"), "{err}");
}
