//! Shutdown of the vehicle process: `Vehicle::run` stops and joins its receive tasks before
//! it returns (so every socket is closed), and a log it cannot flush is an error, not a
//! silent loss.

mod common;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use balloon_autopilot::mav::dialect::*;
use balloon_autopilot::mav::server::{ServerConfig, Vehicle};
use balloon_flight::autopilot::{Autopilot, Settings};
use balloon_flight::params::ParamStore;
use balloon_flight::vehicle::VehicleParams;
use common::Running;

async fn vehicle(tlog: Option<PathBuf>) -> (Vehicle, SocketAddr) {
    let params = VehicleParams::default();
    let settings = Settings::default();
    let cfg = ServerConfig {
        tlog,
        ..common::server_config(&["udpin:127.0.0.1:0"], None)
    };
    let store = ParamStore::from_settings(&params, &settings);
    let v = Vehicle::open(cfg, Autopilot::new(params, settings), store)
        .await
        .unwrap();
    let addr = v.local_addr(0);
    (v, addr)
}

/// A ground station that says hello to `addr` and waits for the vehicle's heartbeat.
async fn greet(addr: SocketAddr) {
    let gcs = common::link_to(addr, 255, 190).await;
    let hello = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    });
    gcs.broadcast(&hello).await.unwrap();
    let heard = tokio::time::timeout(Duration::from_secs(5), async {
        loop {
            gcs.broadcast(&hello).await.unwrap();
            if let Ok(Ok(r)) = tokio::time::timeout(Duration::from_millis(300), gcs.recv()).await
                && matches!(
                    r.message,
                    balloon_autopilot::mav::Inbound::Message(MavMessage::HEARTBEAT(_))
                )
            {
                return;
            }
        }
    })
    .await;
    assert!(heard.is_ok(), "no heartbeat from the vehicle");
}

#[tokio::test]
async fn run_returns_with_every_receive_task_joined_and_its_socket_closed() {
    // Regression: the receive tasks were never signalled or joined; each kept its link (and
    // its socket) alive after `run` returned, for as long as the runtime lived.
    let (v, addr) = vehicle(None).await;
    let running = Running::start(v);
    greet(addr).await;
    let result = running.stop().await;
    assert!(result.is_ok(), "{result:?}");
    // The port is free again: nothing holds the vehicle's socket any more.
    let rebound = std::net::UdpSocket::bind(addr);
    assert!(
        rebound.is_ok(),
        "the ground link's socket is still open: {rebound:?}"
    );
}

#[cfg(target_os = "linux")]
#[tokio::test]
async fn a_tlog_that_cannot_be_flushed_is_an_error_at_shutdown() {
    // Regression: tlog flush errors at shutdown were dropped (`let _ = l.flush_tlog()`), so a
    // full disk lost the end of the log without a word. /dev/full accepts the open and fails
    // every write with ENOSPC.
    let (v, addr) = vehicle(Some(PathBuf::from("/dev/full"))).await;
    let running = Running::start(v);
    greet(addr).await;
    let result = running.stop().await;
    let error = format!("{:#}", result.expect_err("the lost tlog is reported"));
    assert!(error.contains("tlog"), "{error}");
}
