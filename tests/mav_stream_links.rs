//! The vehicle over TCP stream links, ground station and simulator alike: a stand-in simulator
//! on `tcpin` gets its steps answered, a ground client on `tcpin` sees the sensors healthy, and
//! a frame cut across two TCP segments (with a pause between them) is still one command.

mod common;

use std::net::SocketAddr;
use std::time::Duration;

use balloon_autopilot::mav::dialect::*;
use balloon_autopilot::mav::server::Vehicle;
use balloon_autopilot::mav::{Endpoint, Identity, Inbound, LinkConfig, MavLink, codec};
use balloon_flight::autopilot::{Autopilot, Settings};
use balloon_flight::params::ParamStore;
use balloon_flight::vehicle::VehicleParams;
use common::{sim_step, sys_status, wait_for};
use mavlink::MessageData;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

async fn tcp_vehicle() -> (SocketAddr, SocketAddr) {
    let cfg = balloon_physics::vehicle::VehicleDescription::default();
    let params = VehicleParams::from_description(&cfg);
    let settings = Settings::default();
    let store = ParamStore::from_settings(&params, &settings);
    let server = common::server_config(&["tcpin:127.0.0.1:0"], Some("tcpin:127.0.0.1:0"));
    let v = Vehicle::open(server, Autopilot::new(params, settings), store)
        .await
        .unwrap();
    let (gcs, sim) = (v.local_addr(0), v.local_addr(1));
    tokio::spawn(v.run(std::future::pending()));
    (gcs, sim)
}

/// A `tcpout` link to `addr`, once connected.
async fn tcp_client(addr: SocketAddr, system_id: u8, component_id: u8) -> MavLink {
    let endpoint: Endpoint = format!("tcpout:{addr}").parse().unwrap();
    let link = MavLink::open(
        &endpoint,
        LinkConfig {
            identity: Identity::new(system_id, component_id).unwrap(),
            ..LinkConfig::default()
        },
    )
    .await
    .unwrap();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
    while link.peers().is_empty() {
        assert!(tokio::time::Instant::now() < deadline, "never connected");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    link
}

#[tokio::test]
async fn simulator_and_ground_station_over_tcp() {
    let (gcs_addr, sim_addr) = tcp_vehicle().await;
    let sim = tcp_client(sim_addr, 1, 51).await;
    let gcs = tcp_client(gcs_addr, 255, 190).await;
    // A connected TCP client gets the telemetry before it has said anything.
    let hb = wait_for(&gcs, |m| match m {
        MavMessage::HEARTBEAT(h) => Some(h.mavtype),
        _ => None,
    })
    .await;
    assert_eq!(hb, MavType::MAV_TYPE_FREE_BALLOON);
    sim_step(&sim, 1_000_000).await;
    sim_step(&sim, 1_100_000).await;
    let d = sys_status(&gcs).await;
    let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS;
    assert!(d.onboard_control_sensors_health.contains(sensors), "{d:?}");
}

#[tokio::test]
async fn a_frame_cut_across_tcp_segments_is_one_command() {
    let (gcs_addr, _sim) = tcp_vehicle().await;
    let mut raw = tokio::net::TcpStream::connect(gcs_addr).await.unwrap();
    raw.set_nodelay(true).unwrap();
    let request = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: AUTOPILOT_VERSION_DATA::ID as f32,
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    let bytes = codec::encode(Identity::new(255, 190).unwrap(), 0, &request);
    let (a, b) = bytes.split_at(7);
    raw.write_all(a).await.unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    raw.write_all(b).await.unwrap();
    // Read the vehicle's stream until the COMMAND_ACK for it.
    let mut decoder = codec::StreamDecoder::default();
    let mut buf = vec![0u8; 4096];
    let deadline = tokio::time::Instant::now() + Duration::from_secs(3);
    loop {
        let n = tokio::time::timeout_at(deadline, raw.read(&mut buf))
            .await
            .expect("a COMMAND_ACK within 3 s")
            .unwrap();
        assert!(n > 0, "the vehicle closed the connection");
        let (items, _) = decoder.push(&buf[..n]);
        let acked = items.into_iter().flatten().any(|f| {
            matches!(
                f.message,
                Inbound::Message(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                    command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
                    result: MavResult::MAV_RESULT_ACCEPTED,
                    ..
                }))
            )
        });
        if acked {
            break;
        }
    }
}
