//! `MavLink` over real UDP sockets on 127.0.0.1, port 0: what a ground station sees.
//!
//! The "ground stations" here are plain `tokio::net::UdpSocket`s that build their frames with
//! the `mavlink` crate (v1) or the codec under test with a GCS identity (v2), and decode the
//! vehicle's answers with the codec.

use std::net::SocketAddr;
use std::time::Duration;

use balloon_autopilot::mav::codec::{self, Frame, Identity, Inbound, RawCommandKind};
use balloon_autopilot::mav::dialect::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, MavAutopilot, MavMessage, MavModeFlag, MavResult, MavState,
    MavType, TIMESYNC_DATA,
};
use balloon_autopilot::mav::{LinkConfig, MavLink, MavlinkVersion, Received, tlog};
use mavlink::{MAVLinkV1MessageRaw, MavHeader, MessageData};
use rand::{Rng, SeedableRng};
use tokio::net::UdpSocket;
use tokio::time::timeout;

/// Generous for loopback; a test that waits this long has failed anyway.
const WAIT: Duration = Duration::from_secs(5);
/// How long "nothing else arrives" is watched for.
const QUIET: Duration = Duration::from_millis(200);

fn gcs_a() -> Identity {
    Identity::new(255, 190).unwrap()
}

fn gcs_b() -> Identity {
    Identity::new(254, 190).unwrap()
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_FREE_BALLOON,
        autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    })
}

/// A small request/response message with a tag to tell answers apart (PING is deprecated in
/// the dialect; MAVSDK's timesync uses TIMESYNC the same way).
fn ping(tag: i64) -> MavMessage {
    MavMessage::TIMESYNC(TIMESYNC_DATA {
        tc1: 0,
        ts1: tag,
        target_system: 0,
        target_component: 0,
    })
}

fn v1_frame(header: MavHeader, msg: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV1MessageRaw::new();
    raw.serialize_message(header, msg);
    raw.raw_bytes().to_vec()
}

async fn udpin_vehicle(config: LinkConfig) -> MavLink {
    MavLink::open(&"udpin:127.0.0.1:0".parse().unwrap(), config)
        .await
        .expect("bind udpin on port 0")
}

async fn client() -> UdpSocket {
    UdpSocket::bind("127.0.0.1:0").await.expect("bind client")
}

async fn recv(link: &MavLink) -> Received {
    timeout(WAIT, link.recv())
        .await
        .expect("vehicle received nothing in time")
        .expect("recv failed")
}

/// Reads one datagram and decodes every valid frame in it.
async fn read_frames(sock: &UdpSocket) -> (SocketAddr, Vec<Frame>) {
    let mut buf = vec![0u8; 65_536];
    let (n, from) = timeout(WAIT, sock.recv_from(&mut buf))
        .await
        .expect("client received nothing in time")
        .expect("client recv");
    let frames = codec::frames(&buf[..n]).filter_map(Result::ok).collect();
    (from, frames)
}

async fn read_one(sock: &UdpSocket) -> Frame {
    let (_, mut frames) = read_frames(sock).await;
    assert_eq!(frames.len(), 1, "{frames:?}");
    frames.remove(0)
}

async fn assert_quiet(sock: &UdpSocket) {
    let mut buf = [0u8; 512];
    if let Ok(r) = timeout(QUIET, sock.recv_from(&mut buf)).await {
        panic!("unexpected datagram: {r:?}");
    }
}

#[tokio::test]
async fn two_peers_on_one_udpin_each_get_their_own_replies() {
    let vehicle = udpin_vehicle(LinkConfig::default()).await;
    let to = vehicle.local_addr();
    let (a, b) = (client().await, client().await);
    a.send_to(&codec::encode(gcs_a(), 0, &ping(1)), to)
        .await
        .unwrap();
    b.send_to(&codec::encode(gcs_b(), 0, &ping(2)), to)
        .await
        .unwrap();

    for _ in 0..2 {
        let r = recv(&vehicle).await;
        let Inbound::Message(MavMessage::TIMESYNC(p)) = r.message else {
            panic!("{r:?}")
        };
        // Answer the peer that asked, echoing its tag.
        let reply = MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: 1,
            target_system: r.header.system_id as u8,
            target_component: r.header.component_id,
            ..p
        });
        vehicle.send_to(r.peer, &reply).await.unwrap();
    }

    let got_a = read_one(&a).await;
    let got_b = read_one(&b).await;
    let seq_of = |f: &Frame| match &f.message {
        Inbound::Message(MavMessage::TIMESYNC(p)) => (p.ts1, p.target_system),
        other => panic!("{other:?}"),
    };
    assert_eq!(seq_of(&got_a), (1, 255), "A gets the answer to A's ping");
    assert_eq!(seq_of(&got_b), (2, 254), "B gets the answer to B's ping");
    assert_quiet(&a).await;
    assert_quiet(&b).await;

    let mut peers = vehicle.peers();
    peers.sort();
    let mut want = vec![a.local_addr().unwrap(), b.local_addr().unwrap()];
    want.sort();
    assert_eq!(peers, want);

    // A broadcast reaches both; each peer sees its own gap-free sequence.
    assert_eq!(vehicle.broadcast(&heartbeat()).await.unwrap(), 2);
    for (sock, reply_seq) in [(&a, got_a.header.sequence), (&b, got_b.header.sequence)] {
        let hb = read_one(sock).await;
        assert_eq!(hb.message, Inbound::Message(heartbeat()));
        assert_eq!(hb.header.sequence, reply_seq.wrapping_add(1));
        assert_eq!((hb.header.system_id, hb.header.component_id), (1, 1));
        assert_eq!(hb.version, MavlinkVersion::V2);
    }
}

#[tokio::test]
async fn v1_and_v2_frames_are_both_accepted() {
    let vehicle = udpin_vehicle(LinkConfig::default()).await;
    let to = vehicle.local_addr();
    let gcs = client().await;
    let header = gcs_a().header(3);
    let v1 = v1_frame(header, &gcs_heartbeat());
    let v2 = codec::encode(gcs_a(), 4, &gcs_heartbeat());
    gcs.send_to(&v1, to).await.unwrap();
    gcs.send_to(&v2, to).await.unwrap();
    // Several frames in one datagram, as MAVProxy and routers send them.
    gcs.send_to(&[v1.clone(), v2.clone()].concat(), to)
        .await
        .unwrap();

    let versions: Vec<_> = [
        recv(&vehicle).await,
        recv(&vehicle).await,
        recv(&vehicle).await,
        recv(&vehicle).await,
    ]
    .into_iter()
    .map(|r| {
        assert_eq!(r.message, Inbound::Message(gcs_heartbeat()));
        assert_eq!(r.header.system_id, 255);
        r.version
    })
    .collect();
    assert_eq!(
        versions,
        [
            MavlinkVersion::V1,
            MavlinkVersion::V2,
            MavlinkVersion::V1,
            MavlinkVersion::V2
        ]
    );
    let stats = vehicle.stats();
    assert_eq!(
        (stats.datagrams_in, stats.frames_in, stats.frames_in_v1),
        (3, 4, 2)
    );
    assert_eq!(stats.bytes_skipped, 0);
}

#[tokio::test]
async fn random_datagrams_do_not_break_the_link() {
    let vehicle = std::sync::Arc::new(udpin_vehicle(LinkConfig::default()).await);
    let to = vehicle.local_addr();
    // The vehicle reads while the noise arrives, as it would in flight.
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
    let reader = {
        let vehicle = vehicle.clone();
        tokio::spawn(async move {
            loop {
                let r = vehicle.recv().await.expect("recv");
                if tx.send(r).is_err() {
                    break;
                }
            }
        })
    };
    let noise = client().await;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    const NOISE_DATAGRAMS: u64 = 300;
    for i in 0..NOISE_DATAGRAMS {
        let mut d = vec![0u8; rng.random_range(1..400)];
        rng.fill(&mut d[..]);
        // Every third datagram starts like a frame, to reach the deeper checks.
        if i % 3 == 0 {
            d[0] = if i % 2 == 0 { 0xFD } else { 0xFE };
        }
        noise.send_to(&d, to).await.unwrap();
        if i % 20 == 19 {
            // Pace the burst so the kernel's receive buffer does not drop datagrams.
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    }
    let gcs = client().await;
    gcs.send_to(&codec::encode(gcs_a(), 0, &ping(77)), to)
        .await
        .unwrap();

    loop {
        let r = timeout(WAIT, rx.recv()).await.expect("no ping").unwrap();
        if r.message == Inbound::Message(ping(77)) {
            assert_eq!(r.peer, gcs.local_addr().unwrap());
            vehicle.send_to(r.peer, &ping(78)).await.unwrap();
            break;
        }
    }
    assert_eq!(
        read_one(&gcs).await.message,
        Inbound::Message(ping(78)),
        "the link still answers after the noise"
    );
    reader.abort();
    let stats = vehicle.stats();
    assert_eq!(stats.datagrams_in, NOISE_DATAGRAMS + 1);
    assert!(stats.bytes_skipped > 0);
    let rejected = stats.no_frame
        + stats.truncated
        + stats.unsupported_flags
        + stats.unknown_message
        + stats.bad_crc
        + stats.malformed;
    assert!(rejected >= NOISE_DATAGRAMS, "{stats:?}");
    assert!(
        !vehicle.peers().contains(&noise.local_addr().unwrap()),
        "a sender of noise is not a peer"
    );
}

#[tokio::test]
async fn udpout_sends_before_it_has_heard_anything() {
    let gcs = client().await;
    let gcs_addr = gcs.local_addr().unwrap();
    let endpoint = format!("udpout:127.0.0.1:{}", gcs_addr.port())
        .parse()
        .unwrap();
    let vehicle = MavLink::open(&endpoint, LinkConfig::default())
        .await
        .unwrap();
    assert!(vehicle.peers().is_empty());
    assert_eq!(vehicle.broadcast_targets(), vec![gcs_addr]);

    assert_eq!(vehicle.broadcast(&heartbeat()).await.unwrap(), 1);
    let (from, frames) = read_frames(&gcs).await;
    assert_eq!(from.port(), vehicle.local_addr().port());
    let hb = &frames[0];
    assert_eq!(hb.message, Inbound::Message(heartbeat()));
    assert_eq!(hb.version, MavlinkVersion::V2);
    assert_eq!(
        (
            hb.header.system_id,
            hb.header.component_id,
            hb.header.sequence
        ),
        (1, 1, 0),
        "vehicle identity 1/1, never the crate default 255/0"
    );

    // The ground station answers to where the heartbeat came from; the vehicle replies.
    gcs.send_to(&codec::encode(gcs_a(), 0, &ping(5)), from)
        .await
        .unwrap();
    let r = recv(&vehicle).await;
    assert_eq!(r.peer, gcs_addr);
    vehicle.send_to(r.peer, &ping(6)).await.unwrap();
    let reply = read_one(&gcs).await;
    assert_eq!(reply.message, Inbound::Message(ping(6)));
    assert_eq!(
        reply.header.sequence, 1,
        "the remote's sequence goes on from the heartbeat, no jump when it is heard"
    );
}

#[tokio::test]
async fn udpout_to_a_closed_port_keeps_receiving() {
    let closed = client().await.local_addr().unwrap(); // socket dropped: port closed
    let endpoint = format!("udpout:127.0.0.1:{}", closed.port())
        .parse()
        .unwrap();
    let vehicle = MavLink::open(&endpoint, LinkConfig::default())
        .await
        .unwrap();
    for _ in 0..3 {
        // ICMP port unreachable may come back as ConnectionRefused on the next call.
        let _ = vehicle.broadcast(&heartbeat()).await;
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // The ground station starts late, on the port the vehicle sends to (udpout answers only
    // its remote).
    let gcs = UdpSocket::bind(closed)
        .await
        .expect("rebind the closed port");
    let to = SocketAddr::from(([127, 0, 0, 1], vehicle.local_addr().port()));
    gcs.send_to(&codec::encode(gcs_a(), 0, &ping(9)), to)
        .await
        .unwrap();
    assert_eq!(recv(&vehicle).await.message, Inbound::Message(ping(9)));
}

#[tokio::test]
async fn udpout_answers_only_its_remote_and_counts_the_others() {
    let gcs = client().await;
    let endpoint = format!("udpout:127.0.0.1:{}", gcs.local_addr().unwrap().port())
        .parse()
        .unwrap();
    let vehicle = MavLink::open(&endpoint, LinkConfig::default())
        .await
        .unwrap();
    assert!(
        vehicle.local_addr().ip().is_loopback(),
        "a loopback remote is served from the loopback address: {}",
        vehicle.local_addr()
    );
    assert_eq!(vehicle.warning(), None);
    let stranger = client().await;
    stranger
        .send_to(&codec::encode(gcs_b(), 0, &ping(1)), vehicle.local_addr())
        .await
        .unwrap();
    gcs.send_to(&codec::encode(gcs_a(), 0, &ping(2)), vehicle.local_addr())
        .await
        .unwrap();
    let r = recv(&vehicle).await;
    assert_eq!(
        r.message,
        Inbound::Message(ping(2)),
        "the stranger's ping is not seen"
    );
    assert_eq!(r.peer, gcs.local_addr().unwrap());
    let stats = vehicle.stats();
    assert_eq!((stats.foreign_source, stats.datagrams_in), (1, 2));
    assert_eq!(vehicle.peers(), vec![gcs.local_addr().unwrap()]);
}

#[tokio::test]
async fn udpout_to_another_host_warns_that_it_sends_from_every_interface() {
    let endpoint = "udpout:192.0.2.1:14550".parse().unwrap();
    let vehicle = MavLink::open(&endpoint, LinkConfig::default())
        .await
        .unwrap();
    assert!(vehicle.local_addr().ip().is_unspecified());
    let warning = vehicle.warning().expect("a warning");
    assert!(warning.contains("?bind=ADDR"), "{warning}");
    let bound = "udpout:192.0.2.1:14550?bind=127.0.0.1".parse().unwrap();
    let vehicle = MavLink::open(&bound, LinkConfig::default()).await.unwrap();
    assert_eq!(vehicle.local_addr().ip().to_string(), "127.0.0.1");
    assert_eq!(vehicle.warning(), None);
}

/// COMMAND_LONG with command id 31999, built by hand as pymavlink does.
fn command_long_31999(seq: u8) -> Vec<u8> {
    let mut payload = Vec::new();
    for p in [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0] {
        payload.extend_from_slice(&p.to_le_bytes());
    }
    payload.extend_from_slice(&31999u16.to_le_bytes());
    payload.extend_from_slice(&[1, 1, 0]);
    let mut frame = vec![0xFD, payload.len() as u8, 0, 0, seq, 255, 190, 76, 0, 0];
    frame.extend_from_slice(&payload);
    let crc = mavlink::calculate_crc(&frame[1..], COMMAND_LONG_DATA::EXTRA_CRC);
    frame.extend_from_slice(&crc.to_le_bytes());
    frame
}

#[tokio::test]
async fn unknown_command_id_is_answered_unsupported() {
    let vehicle = udpin_vehicle(LinkConfig::default()).await;
    let gcs = client().await;
    gcs.send_to(&command_long_31999(0), vehicle.local_addr())
        .await
        .unwrap();
    let r = recv(&vehicle).await;
    let Inbound::Command(cmd) = &r.message else {
        panic!("{r:?}")
    };
    assert_eq!(cmd.command, 31999);
    assert!(matches!(cmd.kind, RawCommandKind::Long { params, .. } if params[6] == 7.0));
    vehicle
        .send_command_ack(
            r.peer,
            &cmd.ack(MavResult::MAV_RESULT_UNSUPPORTED, &r.header),
        )
        .await
        .unwrap();

    let mut buf = [0u8; 300];
    let (n, _) = timeout(WAIT, gcs.recv_from(&mut buf))
        .await
        .unwrap()
        .unwrap();
    let ack = &buf[..n];
    assert_eq!(&ack[..10], &[0xFD, 10, 0, 0, 0, 1, 1, 77, 0, 0]);
    assert_eq!(u16::from_le_bytes([ack[10], ack[11]]), 31999);
    assert_eq!(ack[12], MavResult::MAV_RESULT_UNSUPPORTED as u8);
    assert_eq!((ack[18], ack[19]), (255, 190), "addressed to the requester");
    let crc = mavlink::calculate_crc(&ack[1..20], 143);
    assert_eq!(u16::from_le_bytes([ack[20], ack[21]]), crc);
}

#[tokio::test]
async fn silent_peer_expires_and_stops_getting_broadcasts() {
    let vehicle = udpin_vehicle(LinkConfig {
        peer_timeout: Duration::from_millis(300),
        ..LinkConfig::default()
    })
    .await;
    let to = vehicle.local_addr();
    let (a, b) = (client().await, client().await);
    a.send_to(&codec::encode(gcs_a(), 0, &gcs_heartbeat()), to)
        .await
        .unwrap();
    b.send_to(&codec::encode(gcs_b(), 0, &gcs_heartbeat()), to)
        .await
        .unwrap();
    recv(&vehicle).await;
    recv(&vehicle).await;
    assert_eq!(vehicle.peers().len(), 2);

    tokio::time::sleep(Duration::from_millis(400)).await;
    b.send_to(&codec::encode(gcs_b(), 1, &gcs_heartbeat()), to)
        .await
        .unwrap();
    recv(&vehicle).await;
    assert_eq!(vehicle.peers(), vec![b.local_addr().unwrap()]);
    assert_eq!(vehicle.broadcast(&heartbeat()).await.unwrap(), 1);
    assert_eq!(read_one(&b).await.message, Inbound::Message(heartbeat()));
    assert_quiet(&a).await;
}

#[tokio::test]
async fn tlog_records_both_directions() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("link.tlog");
    let vehicle = udpin_vehicle(LinkConfig {
        tlog: Some(path.clone()),
        ..LinkConfig::default()
    })
    .await;
    let gcs = client().await;
    let sent_by_gcs = codec::encode(gcs_a(), 0, &ping(1));
    gcs.send_to(&sent_by_gcs, vehicle.local_addr())
        .await
        .unwrap();
    let r = recv(&vehicle).await;
    vehicle.send_to(r.peer, &ping(2)).await.unwrap();
    let sent_by_vehicle = read_one(&gcs).await.bytes;
    let before = tlog::timestamp_us(std::time::SystemTime::now());
    drop(vehicle); // flushes

    let bytes = std::fs::read(&path).unwrap();
    let records: Vec<_> = tlog::records(&bytes).collect::<Result<_, _>>().unwrap();
    assert_eq!(records.len(), 2);
    assert_eq!(records[0].frame, &sent_by_gcs[..]);
    assert_eq!(records[1].frame, &sent_by_vehicle[..]);
    for r in &records {
        assert!(r.timestamp_us <= before && before - r.timestamp_us < 10_000_000);
        assert_eq!(r.timestamp_us & 3, 0, "link bits clear");
    }
}

#[tokio::test]
async fn recv_is_cancel_safe_in_select() {
    let vehicle = std::sync::Arc::new(udpin_vehicle(LinkConfig::default()).await);
    let gcs = client().await;
    let to = vehicle.local_addr();
    // Two frames in one datagram; a timer branch fires between the two recv calls.
    let both = [
        codec::encode(gcs_a(), 0, &ping(1)),
        codec::encode(gcs_a(), 1, &ping(2)),
    ]
    .concat();
    gcs.send_to(&both, to).await.unwrap();
    let mut got = Vec::new();
    let mut ticks = 0;
    while got.len() < 2 {
        tokio::select! {
            r = vehicle.recv() => got.push(r.unwrap().message),
            _ = tokio::time::sleep(Duration::from_millis(1)) => {
                ticks += 1;
                assert!(ticks < 5_000, "frames lost");
            }
        }
    }
    assert_eq!(
        got,
        vec![Inbound::Message(ping(1)), Inbound::Message(ping(2))]
    );
}

#[tokio::test]
async fn bind_error_names_the_endpoint() {
    let taken = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let endpoint = format!("udpin:127.0.0.1:{}", taken.local_addr().unwrap().port())
        .parse()
        .unwrap();
    let err = MavLink::open(&endpoint, LinkConfig::default())
        .await
        .unwrap_err();
    assert!(err.to_string().contains("udpin:127.0.0.1:"), "{err}");
}

/// A datagram of several frames (a simulator set) is read once: `recv` returns the first
/// frame, `try_pending` the others in order without touching the socket, then `None`; the
/// next datagram is read whole again by `recv` (the buffer is not zeroed between reads, so
/// a shorter datagram after a long one must not show the long one's tail).
#[tokio::test]
async fn the_frames_of_one_datagram_are_pending_after_the_first() {
    let vehicle = udpin_vehicle(LinkConfig::default()).await;
    let gcs = client().await;
    let to = vehicle.local_addr();
    let mut set = Vec::new();
    for (seq, tag) in (0u8..).zip(1..=5) {
        set.extend(codec::encode(gcs_a(), seq, &ping(tag)));
    }
    gcs.send_to(&set, to).await.expect("send the set");
    let tag = |r: &Received| match &r.message {
        Inbound::Message(MavMessage::TIMESYNC(t)) => t.ts1,
        other => panic!("not a TIMESYNC: {other:?}"),
    };
    assert_eq!(tag(&recv(&vehicle).await), 1);
    let rest: Vec<i64> = std::iter::from_fn(|| vehicle.try_pending())
        .map(|r| tag(&r))
        .collect();
    assert_eq!(rest, [2, 3, 4, 5]);
    assert!(vehicle.try_pending().is_none());

    gcs.send_to(&codec::encode(gcs_a(), 5, &ping(6)), to)
        .await
        .expect("send one frame");
    assert_eq!(tag(&recv(&vehicle).await), 6);
    assert!(
        vehicle.try_pending().is_none(),
        "only the short datagram's frame"
    );
    assert_eq!(vehicle.stats().bytes_skipped, 0);
}
