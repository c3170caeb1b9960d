//! The standard-modes service of the vehicle process over real UDP: AVAILABLE_MODES (all,
//! one, a bad index), CURRENT_MODE on request and on change, and DO_SET_STANDARD_MODE; and
//! message rates per link (SET_MESSAGE_INTERVAL on one link leaves the others alone).
//!
//! pymavlink 2.4.50's dialects predate AVAILABLE_MODES / CURRENT_MODE (ids 435 / 436), so
//! the client here is the crate's own codec on a UDP socket; QGroundControl asks for both.

mod common;

use std::net::SocketAddr;
use std::time::Duration;

use balloon_autopilot::mav::dialect::*;
use balloon_autopilot::mav::server::Vehicle;
use balloon_autopilot::mav::{Inbound, MavLink};
use balloon_flight::autopilot::{Autopilot, Settings};
use balloon_flight::params::ParamStore;
use balloon_flight::vehicle::VehicleParams;

async fn vehicle() -> SocketAddr {
    vehicle_with_links(1).await[0]
}

/// A vehicle serving `n` udpin ground links; their addresses.
async fn vehicle_with_links(n: usize) -> Vec<SocketAddr> {
    let cfg = balloon_physics::vehicle::VehicleDescription::default();
    let params = VehicleParams::from_description(&cfg);
    let settings = Settings::default();
    let store = ParamStore::from_settings(&params, &settings);
    let gcs = vec!["udpin:127.0.0.1:0"; n];
    let server = common::server_config(&gcs, None);
    let v = Vehicle::open(server, Autopilot::new(params, settings), store)
        .await
        .unwrap();
    let addrs = (0..n).map(|i| v.local_addr(i)).collect();
    tokio::spawn(v.run(std::future::pending()));
    addrs
}

async fn client(vehicle: SocketAddr) -> MavLink {
    common::link_to(vehicle, 255, 190).await
}

fn command(cmd: MavCmd, p1: f32, p2: f32) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p1,
        param2: p2,
        command: cmd,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

/// Messages received for `wait` (or until `stop` says so), in order.
async fn collect(
    link: &MavLink,
    wait: Duration,
    mut stop: impl FnMut(&MavMessage) -> bool,
) -> Vec<MavMessage> {
    let mut out = Vec::new();
    let deadline = tokio::time::Instant::now() + wait;
    while let Ok(Ok(r)) = tokio::time::timeout_at(deadline, link.recv()).await {
        if let Inbound::Message(m) = r.message {
            let done = stop(&m);
            out.push(m);
            if done {
                break;
            }
        }
    }
    out
}

fn ack_of(msgs: &[MavMessage], cmd: MavCmd) -> Option<MavResult> {
    msgs.iter().find_map(|m| match m {
        MavMessage::COMMAND_ACK(a) if a.command == cmd => Some(a.result),
        _ => None,
    })
}

fn is_ack(m: &MavMessage, cmd: MavCmd) -> bool {
    matches!(m, MavMessage::COMMAND_ACK(a) if a.command == cmd)
}

fn modes(msgs: &[MavMessage]) -> Vec<AVAILABLE_MODES_DATA> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::AVAILABLE_MODES(d) => Some(d.clone()),
            _ => None,
        })
        .collect()
}

fn name(d: &AVAILABLE_MODES_DATA) -> String {
    d.mode_name
        .to_str()
        .unwrap()
        .trim_end_matches('\0')
        .to_string()
}

#[tokio::test]
async fn available_modes_current_mode_and_set_standard_mode() {
    let addr = vehicle().await;
    let link = client(addr).await;
    let wait = Duration::from_secs(3);
    let request = MavCmd::MAV_CMD_REQUEST_MESSAGE;

    // All modes: three, indexed from 1, with their standard modes and PX4 custom modes.
    link.broadcast(&command(request, 435.0, 0.0)).await.unwrap();
    let got = collect(&link, wait, |m| is_ack(m, request)).await;
    assert_eq!(ack_of(&got, request), Some(MavResult::MAV_RESULT_ACCEPTED));
    let all = modes(&got);
    assert_eq!(all.len(), 3, "{all:?}");
    assert!(all.iter().all(|d| d.number_modes == 3));
    assert_eq!(
        all.iter().map(|d| d.mode_index).collect::<Vec<_>>(),
        [1, 2, 3]
    );
    assert_eq!(
        all.iter().map(name).collect::<Vec<_>>(),
        ["MANUAL", "ALTHOLD", "MISSION"]
    );
    assert_eq!(
        all.iter().map(|d| d.standard_mode).collect::<Vec<_>>(),
        [
            MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD,
            MavStandardMode::MAV_STANDARD_MODE_ALTITUDE_HOLD,
            MavStandardMode::MAV_STANDARD_MODE_MISSION
        ]
    );
    // PX4 encoding: main mode in bits 16-23, sub mode in 24-31 (AUTO = 4, LOITER = 3).
    assert_eq!(all[1].custom_mode, (4 << 16) | (3 << 24));
    assert!(
        all[2]
            .properties
            .contains(MavModeProperty::MAV_MODE_PROPERTY_AUTO_MODE)
    );

    // One mode by index; an index beyond the list is denied and sends nothing.
    link.broadcast(&command(request, 435.0, 3.0)).await.unwrap();
    let got = collect(&link, wait, |m| is_ack(m, request)).await;
    let one = modes(&got);
    assert_eq!((one.len(), one[0].mode_index), (1, 3));
    link.broadcast(&command(request, 435.0, 9.0)).await.unwrap();
    let got = collect(&link, wait, |m| is_ack(m, request)).await;
    assert_eq!(ack_of(&got, request), Some(MavResult::MAV_RESULT_DENIED));
    assert!(modes(&got).is_empty());

    // The current mode: hold (ALTHOLD) at start.
    link.broadcast(&command(request, 436.0, 0.0)).await.unwrap();
    let got = collect(&link, wait, |m| is_ack(m, request)).await;
    let current = got.iter().find_map(|m| match m {
        MavMessage::CURRENT_MODE(d) => Some(d.clone()),
        _ => None,
    });
    assert_eq!(
        current.map(|c| c.standard_mode),
        Some(MavStandardMode::MAV_STANDARD_MODE_ALTITUDE_HOLD)
    );

    // DO_SET_STANDARD_MODE: MISSION without a mission is denied; LAND is not a mode of
    // this vehicle (FAILED, as the spec says); ALTITUDE_HOLD is accepted.
    let set = MavCmd::MAV_CMD_DO_SET_STANDARD_MODE;
    for (standard, expect) in [
        (6.0, MavResult::MAV_RESULT_DENIED),
        (7.0, MavResult::MAV_RESULT_FAILED),
        (0.0, MavResult::MAV_RESULT_FAILED),
        (4.0, MavResult::MAV_RESULT_ACCEPTED),
    ] {
        link.broadcast(&command(set, standard, 0.0)).await.unwrap();
        let got = collect(&link, wait, |m| is_ack(m, set)).await;
        assert_eq!(ack_of(&got, set), Some(expect), "standard mode {standard}");
    }

    // A mode change is announced with CURRENT_MODE at once (not only at the 0.5 Hz rate).
    let mode_manual = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: 1.0, // MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        param2: 1.0, // PX4 main mode MANUAL
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    link.broadcast(&mode_manual).await.unwrap();
    let got = collect(&link, Duration::from_millis(1500), |m| {
        matches!(m, MavMessage::CURRENT_MODE(d)
            if d.standard_mode == MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD)
    })
    .await;
    assert_eq!(
        ack_of(&got, MavCmd::MAV_CMD_DO_SET_MODE),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert!(
        got.iter().any(|m| matches!(m, MavMessage::CURRENT_MODE(d)
            if d.custom_mode == 1 << 16)),
        "no CURRENT_MODE for MANUAL within 1.5 s"
    );
}

#[tokio::test]
async fn message_intervals_are_per_link() {
    let addrs = vehicle_with_links(2).await;
    let (fast, slow) = (client(addrs[0]).await, client(addrs[1]).await);
    // Both links must have heard their client before they send it anything.
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
    fast.broadcast(&hb).await.unwrap();
    slow.broadcast(&hb).await.unwrap();
    let set = MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL;
    fast.broadcast(&command(set, 141.0, 100_000.0))
        .await
        .unwrap();
    let got = collect(&fast, Duration::from_secs(2), |m| is_ack(m, set)).await;
    assert_eq!(ack_of(&got, set), Some(MavResult::MAV_RESULT_ACCEPTED));

    // ALTITUDE (141) over the same 3 s on both links: 10 Hz on the one that asked, the
    // default 2 Hz on the other.
    let count = |msgs: &[MavMessage]| {
        msgs.iter()
            .filter(|m| matches!(m, MavMessage::ALTITUDE(_)))
            .count()
    };
    let wait = Duration::from_secs(3);
    let (a, b) = tokio::join!(
        collect(&fast, wait, |_| false),
        collect(&slow, wait, |_| false)
    );
    let (n_fast, n_slow) = (count(&a), count(&b));
    assert!(n_fast >= 20, "fast link: {n_fast} ALTITUDE in 3 s");
    assert!(
        (3..=10).contains(&n_slow),
        "slow link: {n_slow} ALTITUDE in 3 s"
    );
}
