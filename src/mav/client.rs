//! [`GroundClient`]: the ground-station side of a link, as `balloon-sitl` needs it to drive
//! an autopilot process: find the vehicle by its HEARTBEAT, send commands until they are
//! acknowledged, and watch progress (flight time, mission state, STATUSTEXT).
//!
//! It binds `udpin:127.0.0.1:0`; give the autopilot `--gcs udpout:127.0.0.1:PORT` with
//! [`GroundClient::local_port`]. Its identity is system 255, component 190
//! (MAV_COMP_ID_MISSIONPLANNER), like QGroundControl's.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use mavlink::MessageData;

use super::dialect::*;
use super::{Endpoint, Identity, Inbound, LinkConfig, LinkError, MavLink};

/// System and component id of the client.
pub const CLIENT_SYSTEM_ID: u8 = 255;
pub const CLIENT_COMPONENT_ID: u8 = 190;
/// Tries of a command (one per second) before giving up.
const COMMAND_TRIES: u8 = 10;

/// The commands the client sends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    Arm,
    MissionStart,
    /// MISSION_CURRENT and GLOBAL_POSITION_INT every `interval_s` of wall time.
    FastProgress {
        interval_s: f64,
    },
}

/// Why a command did not go through.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    #[error("no autopilot heard yet")]
    NoVehicle,
    #[error("the autopilot answered {command} with {result}")]
    Refused { command: String, result: String },
    #[error("no COMMAND_ACK for {command} after {COMMAND_TRIES} tries")]
    NoAck { command: String },
    #[error(transparent)]
    Link(#[from] LinkError),
}

/// What the client has seen of the vehicle.
#[derive(Debug, Default, Clone)]
pub struct Watch {
    /// Flight time of the latest GLOBAL_POSITION_INT (`time_boot_ms`: the autopilot's clock,
    /// the simulator's in lockstep), s.
    pub time_s: f64,
    /// Estimated altitude AMSL of the latest GLOBAL_POSITION_INT, m.
    pub altitude_m: f64,
    /// MISSION_CURRENT.mission_state (MAVLink MISSION_STATE value), once heard.
    pub mission_state: Option<u8>,
    /// MISSION_CURRENT.seq and .total.
    pub mission_item: (u16, u16),
    /// `time_s` when MISSION_STATE_COMPLETE was first seen.
    pub completed_at_s: Option<f64>,
    /// STATUSTEXTs as `t~T s: text` (T = `time_s` when it arrived).
    pub events: Vec<String>,
    /// Wall time of the latest message from the vehicle.
    pub last_heard: Option<Instant>,
}

impl Watch {
    fn see(&mut self, m: &MavMessage) {
        self.last_heard = Some(Instant::now());
        match m {
            MavMessage::GLOBAL_POSITION_INT(d) => {
                self.time_s = f64::from(d.time_boot_ms) / 1e3;
                self.altitude_m = f64::from(d.alt) / 1e3;
            }
            MavMessage::MISSION_CURRENT(d) => {
                self.mission_state = Some(d.mission_state as u8);
                self.mission_item = (d.seq, d.total);
                if d.mission_state == MissionState::MISSION_STATE_COMPLETE
                    && self.completed_at_s.is_none()
                {
                    self.completed_at_s = Some(self.time_s);
                }
            }
            MavMessage::STATUSTEXT(d) => self.events.push(format!(
                "t~{:.0} s: {}",
                self.time_s,
                super::codec::name_of(&d.text)
            )),
            _ => {}
        }
    }
}

/// A ground station on one UDP socket (see the module doc).
pub struct GroundClient {
    link: MavLink,
    /// The autopilot's address and system id, once heard.
    vehicle: Option<(SocketAddr, u8)>,
    watch: Watch,
    acks: Vec<(MavCmd, MavResult)>,
}

impl GroundClient {
    pub async fn open() -> Result<Self, LinkError> {
        let endpoint = Endpoint::UdpIn {
            host: "127.0.0.1".into(),
            port: 0,
            options: super::endpoint::LinkOptions::default(),
        };
        let identity =
            Identity::new(CLIENT_SYSTEM_ID, CLIENT_COMPONENT_ID).unwrap_or(Identity::DEFAULT);
        let link = MavLink::open(
            &endpoint,
            LinkConfig {
                identity,
                ..LinkConfig::default()
            },
        )
        .await?;
        Ok(Self {
            link,
            vehicle: None,
            watch: Watch::default(),
            acks: Vec::new(),
        })
    }

    /// The local UDP port the autopilot must send to.
    pub fn local_port(&self) -> u16 {
        self.link.local_addr().port()
    }

    /// The autopilot (address, system id), once its HEARTBEAT was heard.
    pub fn vehicle(&self) -> Option<(SocketAddr, u8)> {
        self.vehicle
    }

    pub fn watch(&self) -> &Watch {
        &self.watch
    }

    /// The STATUSTEXTs seen so far, removed from the watch.
    pub fn take_events(&mut self) -> Vec<String> {
        std::mem::take(&mut self.watch.events)
    }

    /// Receives for up to `wait`, noting everything. Cancel-safe at message granularity.
    pub async fn pump(&mut self, wait: Duration) {
        let deadline = tokio::time::Instant::now() + wait;
        while let Ok(Ok(r)) = tokio::time::timeout_at(deadline, self.link.recv()).await {
            if let Inbound::Message(m) = &r.message {
                if let MavMessage::HEARTBEAT(h) = m
                    && h.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
                    && let Ok(system) = u8::try_from(r.header.system_id)
                {
                    self.vehicle = Some((r.peer, system));
                }
                if let MavMessage::COMMAND_ACK(d) = m {
                    self.acks.push((d.command, d.result));
                }
                self.watch.see(m);
            }
        }
    }

    /// Sends a command (COMMAND_LONG), resent every second until acknowledged.
    pub async fn command(&mut self, command: Command) -> Result<(), ClientError> {
        let (peer, system) = self.vehicle.ok_or(ClientError::NoVehicle)?;
        let (cmd, params) = match command {
            Command::Arm => (MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0]),
            Command::MissionStart => (MavCmd::MAV_CMD_MISSION_START, [0.0, 0.0]),
            Command::FastProgress { interval_s } => {
                for id in [MISSION_CURRENT_DATA::ID, GLOBAL_POSITION_INT_DATA::ID] {
                    self.command_long(
                        peer,
                        system,
                        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                        [id as f32, (interval_s * 1e6) as f32],
                    )
                    .await?;
                }
                return Ok(());
            }
        };
        self.command_long(peer, system, cmd, params).await
    }

    async fn command_long(
        &mut self,
        peer: SocketAddr,
        system: u8,
        command: MavCmd,
        params: [f32; 2],
    ) -> Result<(), ClientError> {
        for confirmation in 0..COMMAND_TRIES {
            self.acks.clear();
            let msg = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                param1: params[0],
                param2: params[1],
                command,
                target_system: system,
                target_component: 1,
                confirmation,
                ..Default::default()
            });
            self.link.send_to(peer, &msg).await?;
            let deadline = Instant::now() + Duration::from_secs(1);
            while Instant::now() < deadline {
                self.pump(Duration::from_millis(50)).await;
                if let Some((_, result)) = self.acks.iter().find(|(c, _)| *c == command) {
                    if *result == MavResult::MAV_RESULT_ACCEPTED {
                        return Ok(());
                    }
                    return Err(ClientError::Refused {
                        command: format!("{command:?}"),
                        result: format!("{result:?}"),
                    });
                }
            }
        }
        Err(ClientError::NoAck {
            command: format!("{command:?}"),
        })
    }
}
