//! The hygiene of the MAVLink boundary over real UDP: messages for another system are
//! ignored, a flood of refused frames reaches the operator as a few counted lines, and a crowd
//! of heartbeat-only strangers on the udpin socket does not cut the real ground station off.

mod common;

use std::sync::Arc;
use std::time::Duration;

use balloon_autopilot::mav::codec::{Identity, encode};
use balloon_autopilot::mav::dialect::*;
use balloon_autopilot::mav::{Inbound, MavLink};
use mavlink::types::CharArray;
use tokio::net::UdpSocket;

/// `DO_SET_MODE` to PX4 MANUAL (custom mode 1 << 16) for `target_system`.
fn set_manual(target_system: u8) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: 1.0, // MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        param2: 1.0, // PX4 main mode MANUAL
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        target_system,
        target_component: 1,
        ..Default::default()
    })
}

const MANUAL: u32 = 1 << 16;

/// Messages received for `wait`.
async fn collect(link: &MavLink, wait: Duration) -> Vec<MavMessage> {
    let mut out = Vec::new();
    let deadline = tokio::time::Instant::now() + wait;
    while let Ok(Ok(r)) = tokio::time::timeout_at(deadline, link.recv()).await {
        if let Inbound::Message(m) = r.message {
            out.push(m);
        }
    }
    out
}

fn acks(msgs: &[MavMessage]) -> Vec<MavResult> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::COMMAND_ACK(a) => Some(a.result),
            _ => None,
        })
        .collect()
}

fn heartbeat_modes(msgs: &[MavMessage]) -> Vec<u32> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::HEARTBEAT(h) => Some(h.custom_mode),
            _ => None,
        })
        .collect()
}

fn param_values(msgs: &[MavMessage], name: &str) -> Vec<f32> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::PARAM_VALUE(d) if d.param_id.to_str().ok() == Some(name) => {
                Some(d.param_value)
            }
            _ => None,
        })
        .collect()
}

#[tokio::test]
async fn a_command_or_param_set_for_system_2_is_ignored_and_for_system_1_is_acked() {
    let (gcs_addr, _sim) = common::vehicle(Duration::from_secs(30)).await;
    let gcs = common::link_to(gcs_addr, 255, 190).await;
    gcs.broadcast(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
        .await
        .unwrap();

    // For system 2: no ack, the mode stays.
    gcs.broadcast(&set_manual(2)).await.unwrap();
    let got = collect(&gcs, Duration::from_millis(2500)).await;
    assert!(acks(&got).is_empty(), "acked a command for system 2");
    let modes = heartbeat_modes(&got);
    assert!(!modes.is_empty());
    assert!(
        modes.iter().all(|m| *m != MANUAL),
        "mode changed: {modes:?}"
    );

    // A PARAM_SET for system 2: no PARAM_VALUE, the value unchanged.
    let set = |target_system: u8, value: f32| {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value,
            target_system,
            target_component: 1,
            param_id: CharArray::from("BLOW_MAX"),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    };
    let read = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: 1,
        target_component: 1,
        param_id: CharArray::from("BLOW_MAX"),
    });
    gcs.broadcast(&read).await.unwrap();
    let before = param_values(&collect(&gcs, Duration::from_millis(500)).await, "BLOW_MAX");
    assert_eq!(before.len(), 1);
    let other = if before[0] == 0.5 { 0.6 } else { 0.5 };
    gcs.broadcast(&set(2, other)).await.unwrap();
    let got = collect(&gcs, Duration::from_millis(500)).await;
    assert!(
        param_values(&got, "BLOW_MAX").is_empty(),
        "answered a set for 2"
    );
    let read_for_2 = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: 2,
        target_component: 1,
        param_id: CharArray::from("BLOW_MAX"),
    });
    gcs.broadcast(&read_for_2).await.unwrap();
    gcs.broadcast(&read).await.unwrap();
    let after = param_values(&collect(&gcs, Duration::from_millis(500)).await, "BLOW_MAX");
    assert_eq!(after, before, "one answer (ours), the value unchanged");

    // The same command for system 1: acked, and the mode changes.
    gcs.broadcast(&set_manual(1)).await.unwrap();
    let got = collect(&gcs, Duration::from_millis(2500)).await;
    assert_eq!(acks(&got), [MavResult::MAV_RESULT_ACCEPTED]);
    assert!(heartbeat_modes(&got).contains(&MANUAL));
}

/// "Refused N frame(s) (bad CRC) ..." -> N.
fn bad_crc_count(text: &str) -> Option<u64> {
    let rest = text.strip_prefix("Refused ")?;
    if !text.contains("(bad CRC)") {
        return None;
    }
    rest.split_whitespace().next()?.parse().ok()
}

#[tokio::test]
async fn a_thousand_bad_crc_datagrams_are_a_few_counted_notices() {
    let (gcs_addr, _sim) = common::vehicle(Duration::from_secs(30)).await;
    let gcs = Arc::new(common::link_to(gcs_addr, 255, 190).await);
    // The ground station keeps talking, so it stays a peer and hears the notices.
    let beat = {
        let gcs = gcs.clone();
        tokio::spawn(async move {
            loop {
                let _ = gcs
                    .broadcast(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
                    .await;
                tokio::time::sleep(Duration::from_millis(500)).await;
            }
        })
    };
    tokio::time::sleep(Duration::from_millis(300)).await;

    let mut frame = encode(
        Identity::new(255, 190).unwrap(),
        0,
        &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
    );
    let last = frame.len() - 1;
    frame[last] ^= 0xff; // the checksum's high byte
    let stranger = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    for _ in 0..1000 {
        stranger.send_to(&frame, gcs_addr).await.unwrap();
    }

    let mut texts = Vec::new();
    let mut total = 0;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(15);
    while total < 1000 {
        let Ok(Ok(r)) = tokio::time::timeout_at(deadline, gcs.recv()).await else {
            break;
        };
        if let Inbound::Message(MavMessage::STATUSTEXT(s)) = r.message {
            let text = s.text.to_str().unwrap_or_default().to_string();
            if let Some(n) = bad_crc_count(&text) {
                total += n;
                texts.push(text);
            }
        }
    }
    beat.abort();
    assert_eq!(total, 1000, "{texts:?}");
    assert!((1..=3).contains(&texts.len()), "{texts:?}");
    assert!(
        texts.iter().any(|t| t.contains("frames (bad CRC)")),
        "{texts:?}"
    );
}

#[tokio::test]
async fn fifty_heartbeat_strangers_do_not_cut_the_ground_station_off() {
    let (gcs_addr, _sim) = common::vehicle(Duration::from_secs(30)).await;
    let gcs = Arc::new(common::link_to(gcs_addr, 255, 190).await);
    // The real ground station: a heartbeat a second and a parameter read now and then, as
    // QGroundControl and MAVSDK talk (commands, PINGs, parameter reads).
    let talk = {
        let gcs = gcs.clone();
        tokio::spawn(async move {
            let read = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
                param_index: 0,
                target_system: 1,
                target_component: 1,
                param_id: CharArray::from(""),
            });
            loop {
                let _ = gcs
                    .broadcast(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
                    .await;
                let _ = gcs.broadcast(&read).await;
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
        })
    };
    tokio::time::sleep(Duration::from_millis(300)).await;

    // 50 strangers, each a heartbeat every 100 ms: the table (32) is always full of them.
    let mut strangers = Vec::new();
    for i in 0..50u8 {
        let socket = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let hb = encode(
            Identity::new(100 + i, 1).unwrap(),
            0,
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
        );
        strangers.push(tokio::spawn(async move {
            loop {
                let _ = socket.send_to(&hb, gcs_addr).await;
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        }));
    }
    // Let the crowd fill the table, then listen for 3 s.
    tokio::time::sleep(Duration::from_secs(1)).await;
    let got = collect(&gcs, Duration::from_secs(3)).await;
    for s in &strangers {
        s.abort();
    }
    talk.abort();
    let heartbeats = heartbeat_modes(&got).len();
    let sys_status = got
        .iter()
        .filter(|m| matches!(m, MavMessage::SYS_STATUS(_)))
        .count();
    assert!(heartbeats >= 2, "{heartbeats} HEARTBEAT in 3 s");
    assert!(sys_status >= 2, "{sys_status} SYS_STATUS in 3 s");
}

#[tokio::test]
#[allow(deprecated)] // the _INT frames: what MAVSDK, QGroundControl and MAVProxy send
async fn the_mission_store_holds_the_new_mission_when_the_accepted_ack_arrives() {
    use balloon_autopilot::mav::server::{ServerConfig, Vehicle};
    use balloon_autopilot::storage::mission as store;
    use balloon_flight::autopilot::{Autopilot, Settings};
    use balloon_flight::params::ParamStore;
    use balloon_flight::vehicle::VehicleParams;

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mission.store");
    let cfg = balloon_physics::vehicle::VehicleDescription::default();
    let params = VehicleParams::from_description(&cfg);
    let settings = Settings::default();
    let server = ServerConfig {
        sim_timeout: Duration::from_secs(30),
        mission_store: Some(path.clone()),
        ..common::server_config(&["udpin:127.0.0.1:0"], None)
    };
    let store_params = ParamStore::from_settings(&params, &settings);
    let v = Vehicle::open(server, Autopilot::new(params, settings), store_params)
        .await
        .unwrap();
    let addr = v.local_addr(0);
    let running = common::Running::start(v);
    let gcs = common::link_to(addr, 255, 190).await;

    let item = |seq: u16| {
        let (command, frame, x, y, z) = if seq == 0 {
            (
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                MavFrame::MAV_FRAME_GLOBAL_INT,
                0,
                0,
                15_000.0,
            )
        } else {
            (
                MavCmd::MAV_CMD_NAV_LOITER_TIME,
                MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                473_977_418,
                85_455_939,
                10_000.0 + f32::from(seq),
            )
        };
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: if seq == 0 { 0.0 } else { 60.0 },
            x,
            y,
            z,
            seq,
            command,
            target_system: 1,
            target_component: 1,
            frame,
            autocontinue: 1,
            ..Default::default()
        })
    };
    let n = 3u16;
    gcs.broadcast(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: n,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }))
    .await
    .unwrap();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
    let stored_at_ack = loop {
        let r = tokio::time::timeout_at(deadline, gcs.recv())
            .await
            .expect("the upload ends within 5 s")
            .unwrap();
        match r.message {
            Inbound::Message(MavMessage::MISSION_REQUEST_INT(q)) => {
                gcs.broadcast(&item(q.seq)).await.unwrap();
            }
            Inbound::Message(MavMessage::MISSION_ACK(a)) => {
                assert_eq!(a.mavtype, MavMissionResult::MAV_MISSION_ACCEPTED);
                // Read at once: the ack must not have gone out before the write.
                break store::load(&path).unwrap();
            }
            _ => {}
        }
    };
    let stored = stored_at_ack.expect("a store exists when the ack arrives");
    assert_eq!(stored.items.len(), usize::from(n));
    assert_eq!(stored.items[2].z, 10_002.0);
    running.stop().await.unwrap();
}
