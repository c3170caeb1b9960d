//! # MAVLink boundary
//!
//! The only module that imports the `mavlink` crate (0.21, ardupilotmega dialect, a superset
//! of common). Everything MAVLink-shaped enters and leaves the vehicle here.
//!
//! # Layout
//! - [`endpoint`]: `udpout:` / `udpin:` / `tcpin:` / `tcpout:` / `serial:` URLs, binding, and
//!   the pure [`PeerTable`](endpoint::PeerTable) (last-heard time and outgoing sequence per
//!   UDP peer).
//! - [`stream`]: the byte-stream transports (TCP server and client, serial device): their
//!   connections, reconnection, a bounded write queue per connection.
//! - [`codec`]: datagram to frames (MAVLink 1 and 2, several per datagram, garbage skipped,
//!   every rejection counted and [classified](codec::classify)); message to MAVLink 2 bytes with
//!   the vehicle's [`Identity`](codec::Identity); raw `COMMAND_LONG` / `COMMAND_INT` /
//!   `COMMAND_ACK` for command ids the dialect lacks. Pure.
//! - [`tlog`]: the `.tlog` format (big-endian µs timestamp + raw frame) that pymavlink's
//!   `mavlogdump.py`, MAVExplorer and QGroundControl read.
//! - [`mission_protocol`]: the mission protocol (upload, download, clear, set current; fence
//!   and rally refused) as a pure state machine with time passed in. Pure.
//! - [`server`]: the vehicle process's event loop: sockets, timers, the routing of inbound
//!   messages to the rooms below and the sending of what they answer. [`server::Vehicle`],
//!   [`server::ServerConfig`], [`server::EVENT_PREFIX`].
//! - [`commands`]: `COMMAND_LONG` / `COMMAND_INT` (and `SET_POSITION_TARGET_GLOBAL_INT`) as a
//!   pure function: a command in, `MAV_RESULT` and effects out; every command altitude through
//!   the one frame conversion of `balloon_flight::mission::frame`. Pure.
//! - [`params`]: the parameter protocol (`PARAM_REQUEST_LIST` / `_READ` / `PARAM_SET`) on the
//!   core's parameter table, `PARAM_VALUE`, saving the parameter file. Pure but for the save.
//! - [`modes`]: the PX4 custom-mode encoding, the modes offered, HEARTBEAT base/custom mode,
//!   `AVAILABLE_MODES` / `CURRENT_MODE`, decoding `DO_SET_MODE` / `DO_SET_STANDARD_MODE`. Pure.
//! - [`streams`]: the periodic messages by the dialect's ids, the per-client scheduler, and the
//!   builders of every message the vehicle reports about itself (SYS_STATUS, positions,
//!   NAMED_VALUE_FLOAT, ...). Pure.
//! - [`hil`]: the simulator (HIL) link on the vehicle side: HIL_SENSOR and friends in, the core
//!   fed, HIL_ACTUATOR_CONTROLS out, the sensor-silence failsafe.
//! - [`refusals`]: refused inbound frames counted per reason and reported at most once per
//!   reason per 10 s (a rate limiter with time passed in). Pure.
//! - [`signing`]: MAVLink 2 signing: the key, the timestamps (never back, persisted ahead),
//!   checking received frames (unsigned, wrong key, replay), signing sent ones, the
//!   SETUP_SIGNING rule. Pure; the HMAC is the crate's.
//! - [`statustext`]: the one operator-severity scale ([`StatusSeverity`]) and STATUSTEXT
//!   chunking. Pure.
//! - [`client`]: [`GroundClient`](client::GroundClient), the ground-station side that
//!   `balloon-sitl` drives an autopilot process with (find it, command it, watch progress).
//! - [`link`]: [`MavLink`](link::MavLink), the async (tokio) link over one socket or stream
//!   transport: `recv`, `send_to`, `broadcast`, counters, optional tlog of both directions,
//!   connection notices.
//!
//! The crate's own `udpin` connection is not used: it answers only the most recent sender and
//! sends nothing before it has heard one, so a second ground station or a listen-only one
//! would get nothing (measured with the crate's 0.21 `udpin`). The crate is
//! used for what it is good at: the dialect's message types, their CRC extras, payload parsing
//! and MAVLink 2 serialisation.
//!
//! # Unknown command ids
//! `COMMAND_LONG` / `COMMAND_INT` with a command id that is not in the dialect's `MavCmd` enum
//! fail to parse in the crate (`ParserError::InvalidEnum { enum_type: "MavCmd" }`). The codec
//! decodes them by hand into [`codec::RawCommand`] ([`codec::Inbound::Command`]); the vehicle
//! answers with [`codec::RawCommand::ack`] and [`link::MavLink::send_command_ack`], which
//! writes the `COMMAND_ACK` by hand too (its `command` field is a `MavCmd` as well).
//! `MISSION_ITEM_INT` / `MISSION_ITEM` with an unknown command, frame or mission type are
//! decoded by hand the same way ([`codec::Inbound::MissionItem`]), so an upload carrying one is
//! refused with `MAV_MISSION_UNSUPPORTED` instead of stalling.
//!
//! # Known limitations
//! - **Signing needs a key first.** Without `--signing-key` (or before a key is set) signed
//!   frames are accepted unchecked and anyone who can reach a ground port can command the
//!   vehicle; with a key see [`signing`] (one key for every ground link; the simulator link is
//!   never signed).
//! - **Stream links have no flow control option** (RTS/CTS); a serial device is one peer.
//! - **One dialect.** Messages outside ardupilotmega are counted as `unknown_message` and
//!   dropped; their CRC cannot be checked, so they cannot be forwarded either (no routing).
//! - **32-bit-system-id frames are never sent**; frames with the crate's non-standard 32-bit
//!   system id flag are rejected on input.
//! - **Peers are source addresses.** A ground station that sends from one port and listens on
//!   another is not supported on `udpin`; use a `udpout` link to its listening port.
//! - **`udpout` answers its remote only**: datagrams from other addresses are dropped and
//!   counted; a ground station that sends from another port than the one the vehicle sends to
//!   needs a `udpin` link.
//! - A `udpin` socket tracks at most [`endpoint::MAX_PEERS`] peers; when full, heartbeat-only
//!   peers go first ([`endpoint::PeerTable::heard`]), so a listen-only ground station that
//!   only heartbeats can be pushed out by a crowd of strangers (give it a `udpout` link).
//!
//! # Boundary rules
//! - Commands and parameter requests for another system or component are ignored, no ack
//!   ([`codec::Identity::is_addressed_by`]); mission requests likewise (the protocol also
//!   accepts component 190).
//! - Refused frames are reported as counts, at most one STATUSTEXT per reason per 10 s
//!   ([`refusals`]).
//! - The mission store is written before `MISSION_ACK` ACCEPTED; one mission upload at a time
//!   across ground stations ([`mission_protocol`]).
//! - With signing on, unsigned, badly signed and replayed frames are dropped before any room
//!   sees them (HEARTBEAT and RADIO_STATUS excepted), and a peer that signed correctly keeps
//!   its place in a full peer table ([`signing`], [`endpoint::PeerTable::heard`]).

pub mod client;
pub mod codec;
pub mod commands;
pub mod endpoint;
pub mod hil;
pub mod link;
pub mod mission_protocol;
pub mod modes;
pub mod params;
pub mod refusals;
pub mod server;
pub mod signing;
pub mod statustext;
pub mod stream;
pub mod streams;
pub mod tlog;

/// The dialect the vehicle speaks, re-exported so that conversion code elsewhere in this
/// module tree names one path.
pub use mavlink::dialects::ardupilotmega as dialect;
pub use mavlink::{MavHeader, MavlinkVersion};

pub use codec::{Identity, Inbound, RawCommand, RawCommandAck, RawMissionItem, Severity};
pub use endpoint::Endpoint;
pub use link::{LinkConfig, LinkError, LinkNotice, LinkStats, MavLink, Received, SharedSigning};
pub use statustext::StatusSeverity;
