//! MAVLink 2 signing end to end over real UDP on loopback: a vehicle with a `--signing-key`
//! file and a ground link marked `signing-setup`, ground stations that are plain UDP sockets
//! signing their frames with the vehicle's own signing module (pytest does the same with
//! pymavlink and MAVProxy, whose signing code is independent of ours).
//!
//! What it shows: an unsigned SETUP_SIGNING on the marked link sets the key (file written 0600
//! before use); from then on unsigned, wrong-key and replayed commands get no answer and are
//! reported, a signed one is answered with a signed ack; an unsigned HEARTBEAT still makes a
//! peer; a second ground station's SET_MESSAGE_INTERVAL does not change the first one's
//! stream; the timestamp file is written at shutdown and is above every timestamp sent.

mod common;

use std::net::SocketAddr;
use std::path::Path;
use std::time::Duration;

use balloon_autopilot::mav::codec::{self, Frame, Identity};
use balloon_autopilot::mav::dialect::*;
use balloon_autopilot::mav::server::{ServerConfig, SigningFiles, Vehicle};
use balloon_autopilot::mav::signing::{Signing, SigningKey, Verdict};
use balloon_autopilot::mav::{Inbound, link::signing_now};
use balloon_autopilot::storage::signing as key_store;
use balloon_flight::autopilot::{Autopilot, Settings};
use balloon_flight::params::ParamStore;
use balloon_flight::vehicle::VehicleParams;
use mavlink::MessageData;
use tokio::net::UdpSocket;
use tokio::time::{Instant, timeout_at};

const KEY: [u8; 32] = [0x5a; 32];

async fn signing_vehicle(key_file: &Path, gcs_url: &str) -> (Vehicle, SocketAddr) {
    signing_vehicle_with(key_file, gcs_url, Settings::default()).await
}

async fn signing_vehicle_with(
    key_file: &Path,
    gcs_url: &str,
    settings: Settings,
) -> (Vehicle, SocketAddr) {
    let cfg = balloon_physics::vehicle::VehicleDescription::default();
    let params = VehicleParams::from_description(&cfg);
    let store = ParamStore::from_settings(&params, &settings);
    let loaded = key_store::load(key_file).unwrap();
    let server = ServerConfig {
        signing: Some(SigningFiles {
            key_file: key_file.to_owned(),
            key: loaded.key,
            persisted_timestamp: loaded.timestamp,
        }),
        ..common::server_config(&[gcs_url], None)
    };
    let v = Vehicle::open(server, Autopilot::new(params, settings), store)
        .await
        .unwrap();
    let addr = v.local_addr(0);
    (v, addr)
}

/// A ground station: a socket, its ids, and (once it has the key) its signer.
struct Gcs {
    sock: UdpSocket,
    vehicle: SocketAddr,
    id: Identity,
    seq: u8,
    signer: Option<Signing>,
    /// Every STATUSTEXT seen so far, chunks concatenated (long texts come in 50-character
    /// chunks).
    texts: String,
}

impl Gcs {
    async fn new(vehicle: SocketAddr, system_id: u8) -> Self {
        Self {
            sock: UdpSocket::bind("127.0.0.1:0").await.unwrap(),
            vehicle,
            id: Identity::new(system_id, 190).unwrap(),
            seq: 0,
            signer: None,
            texts: String::new(),
        }
    }

    fn frame(&mut self, msg: &MavMessage) -> Vec<u8> {
        self.seq = self.seq.wrapping_add(1);
        let plain = codec::encode(self.id, self.seq, msg);
        match &mut self.signer {
            Some(s) => s.sign(plain, 0, signing_now()),
            None => plain,
        }
    }

    async fn send(&mut self, msg: &MavMessage) -> Vec<u8> {
        let f = self.frame(msg);
        self.send_bytes(&f).await;
        f
    }

    async fn send_bytes(&self, bytes: &[u8]) {
        self.sock.send_to(bytes, self.vehicle).await.unwrap();
    }

    fn seen(&mut self, f: &Frame) {
        if let Some(t) = statustext(f) {
            self.texts.push_str(&t);
        }
    }

    /// Every frame received within `wait`.
    async fn frames_for(&mut self, wait: Duration) -> Vec<Frame> {
        let deadline = Instant::now() + wait;
        let mut out = Vec::new();
        let mut buf = vec![0u8; 65_536];
        while let Ok(Ok((n, _))) = timeout_at(deadline, self.sock.recv_from(&mut buf)).await {
            for f in codec::frames(&buf[..n]).filter_map(Result::ok) {
                self.seen(&f);
                out.push(f);
            }
        }
        out
    }

    /// Waits up to `wait` for a frame `pick` accepts.
    async fn wait_for<T>(
        &mut self,
        wait: Duration,
        mut pick: impl FnMut(&Frame) -> Option<T>,
    ) -> Option<T> {
        let deadline = Instant::now() + wait;
        let mut buf = vec![0u8; 65_536];
        while let Ok(Ok((n, _))) = timeout_at(deadline, self.sock.recv_from(&mut buf)).await {
            for f in codec::frames(&buf[..n]).filter_map(Result::ok) {
                self.seen(&f);
                if let Some(t) = pick(&f) {
                    return Some(t);
                }
            }
        }
        None
    }

    /// Waits up to `wait` until the STATUSTEXTs seen contain `text`.
    async fn said(&mut self, wait: Duration, text: &str) -> bool {
        let deadline = Instant::now() + wait;
        while !self.texts.contains(text) && Instant::now() < deadline {
            self.heartbeat().await;
            self.frames_for(Duration::from_millis(300)).await;
        }
        self.texts.contains(text)
    }

    async fn heartbeat(&mut self) {
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            ..Default::default()
        });
        self.send(&hb).await;
    }
}

fn request_version() -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        param1: AUTOPILOT_VERSION_DATA::ID as f32,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

fn setup_signing(key: [u8; 32]) -> MavMessage {
    MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
        initial_timestamp: signing_now(),
        target_system: 1,
        target_component: 1,
        secret_key: key,
    })
}

fn ack_of(f: &Frame) -> Option<MavResult> {
    match &f.message {
        Inbound::Message(MavMessage::COMMAND_ACK(a))
            if a.command == MavCmd::MAV_CMD_REQUEST_MESSAGE =>
        {
            Some(a.result)
        }
        _ => None,
    }
}

fn statustext(f: &Frame) -> Option<String> {
    match &f.message {
        Inbound::Message(MavMessage::STATUSTEXT(t)) => Some(codec::name_of(&t.text)),
        _ => None,
    }
}

const WAIT: Duration = Duration::from_secs(3);
const QUIET: Duration = Duration::from_millis(700);

#[tokio::test]
async fn signing_set_up_then_unsigned_wrong_key_and_replayed_commands_refused_signed_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let key_file = dir.path().join("signing.key");
    let (v, addr) = signing_vehicle(&key_file, "udpin:127.0.0.1:0?signing-setup").await;
    let running = common::Running::start(v);
    let mut gcs = Gcs::new(addr, 255).await;

    // No key yet: an unsigned command works as before.
    gcs.send(&request_version()).await;
    assert_eq!(
        gcs.wait_for(WAIT, ack_of).await,
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );

    // Unsigned SETUP_SIGNING on the marked link sets the key; the file is written owner-only.
    gcs.send(&setup_signing(KEY)).await;
    gcs.signer = Some(Signing::new(Some(SigningKey::new(KEY)), 0, signing_now()));
    assert!(
        gcs.said(WAIT, "Signing key set").await,
        "no STATUSTEXT about the key: {}",
        gcs.texts
    );
    let text = std::fs::read_to_string(&key_file).unwrap();
    assert_eq!(SigningKey::from_hex(&text).unwrap(), SigningKey::new(KEY));
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&key_file).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
    }

    // Signed with the key: answered, and the answer is signed with the key.
    let captured = gcs.send(&request_version()).await;
    let mut verifier = Signing::new(Some(SigningKey::new(KEY)), 0, signing_now());
    let ack = gcs
        .wait_for(WAIT, |f| ack_of(f).map(|r| (r, f.clone())))
        .await
        .expect("a signed command is answered");
    assert_eq!(ack.0, MavResult::MAV_RESULT_ACCEPTED);
    assert!(ack.1.signed, "the ack is signed");
    assert_eq!(
        verifier.check(&ack.1.bytes, signing_now()),
        Verdict::Accept {
            authenticated: true
        }
    );

    // The same frame again (a replay): no answer.
    gcs.send_bytes(&captured).await;
    assert_eq!(gcs.wait_for(QUIET, ack_of).await, None, "replay answered");
    // Unsigned: no answer.
    let signer = gcs.signer.take();
    gcs.send(&request_version()).await;
    assert_eq!(gcs.wait_for(QUIET, ack_of).await, None, "unsigned answered");
    // Another key: no answer.
    gcs.signer = Some(Signing::new(
        Some(SigningKey::new([7; 32])),
        0,
        signing_now(),
    ));
    gcs.send(&request_version()).await;
    assert_eq!(
        gcs.wait_for(QUIET, ack_of).await,
        None,
        "wrong key answered"
    );
    // An unsigned SETUP_SIGNING cannot change the key now, even on the marked link.
    gcs.signer = None;
    gcs.send(&setup_signing([9; 32])).await;
    gcs.signer = signer;
    // The refusals are reported, counted per reason (rate-limited, on the 1 s timer).
    for reason in ["(unsigned)", "(bad signature)", "(replayed timestamp)"] {
        assert!(
            gcs.said(Duration::from_secs(4), reason).await,
            "{reason} not reported: {}",
            gcs.texts
        );
    }
    assert_eq!(
        SigningKey::from_hex(&std::fs::read_to_string(&key_file).unwrap()).unwrap(),
        SigningKey::new(KEY),
        "an unsigned SETUP_SIGNING changed the key"
    );
    // And the signed ground station still works.
    gcs.send(&request_version()).await;
    assert_eq!(
        gcs.wait_for(WAIT, ack_of).await,
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );

    running.stop().await.unwrap();
    let persisted: u64 = std::fs::read_to_string(key_store::timestamp_path(&key_file))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert!(
        persisted > signing_now(),
        "the persisted timestamp is ahead of everything sent"
    );

    // A restart reads the key: an unsigned command is refused at once, a signed one works,
    // and the first signed frame the vehicle sends carries a timestamp above the persisted
    // value minus its margin (never back).
    let (v, addr) = signing_vehicle(&key_file, "udpin:127.0.0.1:0").await;
    let running = common::Running::start(v);
    let mut gcs = Gcs::new(addr, 255).await;
    gcs.send(&request_version()).await;
    assert_eq!(gcs.wait_for(QUIET, ack_of).await, None);
    gcs.signer = Some(Signing::new(Some(SigningKey::new(KEY)), 0, signing_now()));
    gcs.send(&request_version()).await;
    let f = gcs
        .wait_for(WAIT, |f| ack_of(f).map(|_| f.clone()))
        .await
        .expect("answered after restart");
    let ts = {
        let b = &f.bytes;
        let t = &b[b.len() - 12..b.len() - 6];
        u64::from_le_bytes([t[0], t[1], t[2], t[3], t[4], t[5], 0, 0])
    };
    assert!(
        ts >= persisted,
        "timestamp {ts} went back below {persisted}"
    );
    running.stop().await.unwrap();
}

#[tokio::test]
async fn setup_signing_is_refused_on_an_unmarked_link() {
    let dir = tempfile::tempdir().unwrap();
    let key_file = dir.path().join("signing.key");
    let (v, addr) = signing_vehicle(&key_file, "udpin:127.0.0.1:0").await;
    let running = common::Running::start(v);
    let mut gcs = Gcs::new(addr, 255).await;
    gcs.send(&setup_signing(KEY)).await;
    assert!(
        gcs.said(WAIT, "SETUP_SIGNING refused: no key set").await,
        "{}",
        gcs.texts
    );
    assert!(
        gcs.said(WAIT, "marked signing-setup").await,
        "{}",
        gcs.texts
    );
    assert!(!key_file.exists());
    gcs.send(&request_version()).await;
    assert_eq!(
        gcs.wait_for(WAIT, ack_of).await,
        Some(MavResult::MAV_RESULT_ACCEPTED),
        "still unsigned"
    );
    running.stop().await.unwrap();
}

#[tokio::test]
async fn with_signing_on_an_unsigned_heartbeat_makes_a_peer_and_a_peers_interval_is_its_own() {
    let dir = tempfile::tempdir().unwrap();
    let key_file = dir.path().join("signing.key");
    key_store::save_key(&key_file, &SigningKey::new(KEY)).unwrap();
    let (v, addr) = signing_vehicle(&key_file, "udpin:127.0.0.1:0").await;
    let running = common::Running::start(v);
    // A listener without the key: heartbeats only; it is a peer and gets (signed) telemetry.
    let mut listener = Gcs::new(addr, 250).await;
    listener.heartbeat().await;
    // A signed ground station switches ALTITUDE off for itself.
    let mut gcs = Gcs::new(addr, 255).await;
    gcs.signer = Some(Signing::new(Some(SigningKey::new(KEY)), 0, signing_now()));
    gcs.heartbeat().await;
    let off = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        param1: ALTITUDE_DATA::ID as f32,
        param2: -1.0,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    gcs.send(&off).await;
    let acked = gcs
        .wait_for(WAIT, |f| match &f.message {
            Inbound::Message(MavMessage::COMMAND_ACK(a))
                if a.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL =>
            {
                Some(a.result)
            }
            _ => None,
        })
        .await;
    assert_eq!(acked, Some(MavResult::MAV_RESULT_ACCEPTED));
    // Over the next 2 s: the listener still gets ALTITUDE (2 Hz), the ground station none.
    let (a, b) = tokio::join!(
        listener.frames_for(Duration::from_secs(2)),
        gcs.frames_for(Duration::from_secs(2))
    );
    let altitude = |fs: &[Frame]| {
        fs.iter()
            .filter(|f| matches!(f.message, Inbound::Message(MavMessage::ALTITUDE(_))))
            .count()
    };
    assert!(
        altitude(&a) >= 2,
        "the listener lost ALTITUDE: {}",
        altitude(&a)
    );
    assert_eq!(altitude(&b), 0, "the ground station switched it off");
    assert!(a.iter().all(|f| f.signed), "telemetry is signed");
    running.stop().await.unwrap();
}

#[tokio::test]
async fn with_signing_on_a_strangers_unsigned_heartbeats_do_not_hold_off_the_link_failsafe() {
    let dir = tempfile::tempdir().unwrap();
    let key_file = dir.path().join("signing.key");
    key_store::save_key(&key_file, &SigningKey::new(KEY)).unwrap();
    let mut settings = Settings::default();
    settings.failsafe.gcs_timeout_s = 1.0;
    let (v, addr) = signing_vehicle_with(&key_file, "udpin:127.0.0.1:0", settings).await;
    let running = common::Running::start(v);
    let mut gcs = Gcs::new(addr, 255).await;
    gcs.signer = Some(Signing::new(Some(SigningKey::new(KEY)), 0, signing_now()));
    let mut stranger = Gcs::new(addr, 200).await;
    // The signed ground station beats at 3 Hz for 2.5 s: its link is there.
    for _ in 0..8 {
        gcs.heartbeat().await;
        stranger.heartbeat().await;
        gcs.frames_for(Duration::from_millis(300)).await;
    }
    assert!(
        !gcs.texts.contains("Ground station link lost"),
        "{}",
        gcs.texts
    );
    // Then only the stranger beats, unsigned: the link is lost all the same.
    let deadline = Instant::now() + WAIT;
    while !gcs.texts.contains("Ground station link lost") && Instant::now() < deadline {
        stranger.heartbeat().await;
        gcs.frames_for(Duration::from_millis(300)).await;
    }
    assert!(
        gcs.texts.contains("Ground station link lost"),
        "unsigned heartbeats kept the link alive: {}",
        gcs.texts
    );
    running.stop().await.unwrap();
}
