//! What the vehicle's integration tests share: a vehicle with a udpin ground link and a
//! udpin simulator link on loopback, links to it, and a stand-in simulator step.
#![allow(dead_code)] // each test binary uses its own subset

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use balloon_autopilot::mav::dialect::*;
use balloon_autopilot::mav::server::{ServerConfig, Vehicle};
use balloon_autopilot::mav::{Endpoint, Identity, Inbound, LinkConfig, MavLink};
use balloon_flight::autopilot::{Autopilot, Settings};
use balloon_flight::params::ParamStore;
use balloon_flight::vehicle::VehicleParams;
use mavlink::MessageData;
use mavlink::types::CharArray;

/// A vehicle (not yet running) with one udpin ground link and a udpin simulator link, its
/// sensor-silence timeout and optional flight log: (vehicle, ground address, simulator
/// address).
pub async fn open_vehicle(
    sim_timeout: Duration,
    flight_log: Option<PathBuf>,
) -> (Vehicle, SocketAddr, SocketAddr) {
    let cfg = balloon_physics::vehicle::VehicleDescription::default();
    let params = VehicleParams::from_description(&cfg);
    let settings = Settings::default();
    let store = ParamStore::from_settings(&params, &settings);
    let server = ServerConfig {
        sim_timeout,
        flight_log,
        ..server_config(&["udpin:127.0.0.1:0"], Some("udpin:127.0.0.1:0"))
    };
    let v = Vehicle::open(server, Autopilot::new(params, settings), store)
        .await
        .unwrap();
    let (gcs, sim) = (v.local_addr(0), v.local_addr(1));
    (v, gcs, sim)
}

/// A vehicle running until [`Running::stop`], which returns what `run` returned.
pub struct Running {
    stop: tokio::sync::oneshot::Sender<()>,
    run: tokio::task::JoinHandle<anyhow::Result<()>>,
}

impl Running {
    pub fn start(v: Vehicle) -> Self {
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let run = tokio::spawn(v.run(async {
            let _ = stopped.await;
        }));
        Self { stop, run }
    }

    /// Asks for shutdown and waits (at most 5 s) for `run` to return.
    pub async fn stop(self) -> anyhow::Result<()> {
        let _ = self.stop.send(());
        tokio::time::timeout(Duration::from_secs(5), self.run)
            .await
            .expect("run returns after shutdown")
            .expect("run did not panic")
    }
}

/// A running vehicle: (ground address, simulator address).
pub async fn vehicle(sim_timeout: Duration) -> (SocketAddr, SocketAddr) {
    let (v, gcs, sim) = open_vehicle(sim_timeout, None).await;
    tokio::spawn(v.run(std::future::pending()));
    (gcs, sim)
}

pub async fn link_to(addr: SocketAddr, system_id: u8, component_id: u8) -> MavLink {
    let endpoint = Endpoint::udpout(addr);
    MavLink::open(
        &endpoint,
        LinkConfig {
            identity: Identity::new(system_id, component_id).unwrap(),
            ..LinkConfig::default()
        },
    )
    .await
    .unwrap()
}

/// The first message `pick` accepts within 3 s.
pub async fn wait_for<T>(link: &MavLink, mut pick: impl FnMut(&MavMessage) -> Option<T>) -> T {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(3);
    while let Ok(Ok(r)) = tokio::time::timeout_at(deadline, link.recv()).await {
        if let Inbound::Message(m) = r.message
            && let Some(t) = pick(&m)
        {
            return t;
        }
    }
    panic!("nothing arrived");
}

/// SYS_STATUS on request (the first one after the ack, so it was built now).
pub async fn sys_status(gcs: &MavLink) -> SYS_STATUS_DATA {
    let request = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: SYS_STATUS_DATA::ID as f32,
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    gcs.broadcast(&request).await.unwrap();
    // The requested message is sent before the ack; skip periodic ones sent earlier by
    // taking the last SYS_STATUS before the ack.
    let mut last = None;
    wait_for(gcs, |m| match m {
        MavMessage::SYS_STATUS(d) => {
            last = Some(d.clone());
            None
        }
        MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_REQUEST_MESSAGE => {
            assert_eq!(a.result, MavResult::MAV_RESULT_ACCEPTED);
            Some(())
        }
        _ => None,
    })
    .await;
    last.expect("SYS_STATUS before the ack")
}

pub fn named(name: &str, value: f32) -> MavMessage {
    MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
        time_boot_ms: 0,
        value,
        name: CharArray::from(name),
    })
}

/// One simulator step at the launch site; waits for the vehicle's answer.
pub async fn sim_step(sim: &MavLink, time_usec: u64) {
    for m in [
        named("SIM_THE", 288.0),
        named("SIM_TAIR", 288.0),
        named("SIM_FLOW", 0.0),
        MavMessage::HIL_GPS(HIL_GPS_DATA {
            time_usec,
            lat: 470_000_000,
            lon: 80_000_000,
            alt: 10_000,
            fix_type: 3,
            ..Default::default()
        }),
        MavMessage::HIL_SENSOR(HIL_SENSOR_DATA {
            time_usec,
            abs_pressure: 1012.0,
            diff_pressure: 0.5,
            temperature: 15.0,
            ..Default::default()
        }),
    ] {
        sim.broadcast(&m).await.unwrap();
    }
    let echoed = wait_for(sim, |m| match m {
        MavMessage::HIL_ACTUATOR_CONTROLS(d) => Some(d.time_usec),
        _ => None,
    })
    .await;
    assert_eq!(echoed, time_usec);
}

/// The vehicle's server configuration for a test: system 1, these ground links and
/// simulator link, a 2 s sensor timeout, home at the default launch site, no files.
/// Tests change what they need with struct update syntax.
pub fn server_config(gcs: &[&str], sim: Option<&str>) -> ServerConfig {
    let cfg = balloon_physics::vehicle::VehicleDescription::default();
    ServerConfig {
        system_id: 1,
        gcs: gcs.iter().map(|g| g.parse().unwrap()).collect(),
        sim: sim.map(|s| s.parse().unwrap()),
        param_file: None,
        tlog: None,
        sim_timeout: Duration::from_secs(2),
        home_lat_deg: cfg.launch.latitude_deg,
        home_lon_deg: cfg.launch.longitude_deg,
        flight_log: None,
        ulog: None,
        tlog_flight_time: false,
        mission_store: None,
        signing: None,
    }
}
