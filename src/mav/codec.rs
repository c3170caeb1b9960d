//! Framing: datagrams in, frames out; messages in, MAVLink 2 bytes out.
//!
//! Owns the byte-level format. It is pure (no sockets, no clocks) and never panics on input.
//!
//! # In: MAVLink 1 and 2
//! [`frames`] scans one datagram and yields every frame in it. A datagram may hold several
//! frames, with garbage between them. The scanner is our own, not the crate's
//! `MavlinkReader`, because the reader drops bad candidates without saying why, and the link
//! must count unknown message ids, bad CRCs and truncated frames. The crate still does the
//! part that knows the dialect: `MavMessage::extra_crc` for the checksum, `MavMessage::parse`
//! for the payload (which zero-fills MAVLink 2's truncated payloads and MAVLink 1's missing
//! extension fields).
//!
//! Bytes that do not start a valid frame are skipped one at a time, so a real frame that
//! starts inside a rejected candidate is still found. Each run of rejected bytes between two
//! good frames yields exactly one [`CodecError`], named after the first candidate in the run
//! (or [`CodecError::NoFrame`] if the run holds no frame marker at all).
//!
//! # In: byte streams (TCP, serial)
//! [`StreamDecoder`] is the same scanner for a byte stream: bytes come in arbitrary chunks, so
//! a frame cut by the end of a chunk is kept until the rest arrives instead of being reported
//! truncated. A marker whose announced frame could still complete waits for at most one frame
//! length (280 bytes); a false marker in noise is then rejected like any bad candidate and the
//! scan resumes one byte later, so a radio link's noise never blocks the frames behind it.
//!
//! # Unknown command ids
//! The ardupilotmega dialect of `mavlink` 0.21 types `COMMAND_LONG.command` and
//! `COMMAND_INT.command` as the `MavCmd` enum, and its parser fails with
//! `ParserError::InvalidEnum { enum_type: "MavCmd", .. }` on an id that is not in the enum
//! (31999, say). The crate's readers then drop the frame and the client waits for a
//! `COMMAND_ACK` that never comes. So when `COMMAND_LONG` (76) or `COMMAND_INT` (75) fails
//! with `InvalidEnum` (the command id, or `COMMAND_INT.frame`), the payload is decoded here
//! field by field into a [`RawCommand`] (the CRC has been checked already) and handed up as
//! [`Inbound::Command`]. `COMMAND_ACK.command` is a `MavCmd` too, so the answer cannot be
//! built as a `MavMessage` either: [`encode_command_ack`] writes it from a [`RawCommandAck`].
//!
//! Mission items have the same problem: `MISSION_ITEM_INT.command` is a `MavCmd` and its
//! `frame` and `mission_type` are enums too, so an upload carrying a command the dialect lacks
//! would be dropped and the upload would stall on re-requests instead of being refused with
//! `MAV_MISSION_UNSUPPORTED`. `MISSION_ITEM_INT` (73) and `MISSION_ITEM` (39) that fail with
//! `InvalidEnum` are decoded by hand into a [`RawMissionItem`] ([`Inbound::MissionItem`]).
//!
//! # Out: MAVLink 2 only
//! [`encode`] writes MAVLink 2 frames with the vehicle's [`Identity`] (1/1 by default, never
//! the crate's `MavHeader::default()` 255/0, which is a ground station) and the sequence
//! number the caller passes (the link keeps one counter per peer).
//!
//! # Text fields
//! [`char_array`] and [`name_of`] convert between text and the fixed-size, NUL-padded
//! character fields (`param_id`, `NAMED_VALUE_FLOAT.name`, `STATUSTEXT.text`).

use mavlink::dialects::ardupilotmega::{
    COMMAND_ACK_DATA, COMMAND_INT_DATA, COMMAND_LONG_DATA, MISSION_ITEM_INT_DATA, MavMessage,
    MavResult,
};
use mavlink::error::ParserError;
use mavlink::types::CharArray;
use mavlink::{MAVLinkV2MessageRaw, MavHeader, MavlinkVersion, Message, MessageData};

/// `MISSION_ITEM` (39), deprecated for `MISSION_ITEM_INT` but still to be accepted (mission
/// protocol spec); named by number because the dialect's struct is marked deprecated.
const MISSION_ITEM_ID: u32 = 39;
const MISSION_ITEM_NAME: &str = "MISSION_ITEM";

/// Start-of-frame marker of MAVLink 1.
pub const STX_V1: u8 = 0xFE;
/// Start-of-frame marker of MAVLink 2.
pub const STX_V2: u8 = 0xFD;
/// MAVLink 1 header length, marker included.
const V1_HEADER_LEN: usize = 6;
/// MAVLink 2 header length, marker included.
const V2_HEADER_LEN: usize = 10;
const CHECKSUM_LEN: usize = 2;
/// MAVLink 2 signature trailer: link id (1), timestamp (6), signature (6).
const SIGNATURE_LEN: usize = 13;
/// The only MAVLink 2 incompatibility flag in the standard (MAVLINK_IFLAG_SIGNED). The
/// crate's own 32-bit system id flag (0x02) is not MAVLink and is rejected.
const IFLAG_SIGNED: u8 = 0x01;
/// `MAV_COMP_ID_AUTOPILOT1`: the component ground stations look for.
pub const DEFAULT_COMPONENT_ID: u8 = 1;
/// The system id of a single vehicle.
pub const DEFAULT_SYSTEM_ID: u8 = 1;

/// Who we are on the wire: the system and component id of every frame we send.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Identity {
    system_id: u8,
    component_id: u8,
}

/// An [`Identity`] that no vehicle may use.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IdentityError {
    /// System id 0 addresses every system.
    #[error("system_id 0 is the broadcast address; a vehicle needs 1..=255")]
    BroadcastSystemId,
    /// Component id 0 addresses every component.
    #[error("component_id 0 is MAV_COMP_ID_ALL; an autopilot is component 1 (1..=255 allowed)")]
    BroadcastComponentId,
}

impl Identity {
    /// System 1, component 1 (`MAV_COMP_ID_AUTOPILOT1`).
    pub const DEFAULT: Self = Self {
        system_id: DEFAULT_SYSTEM_ID,
        component_id: DEFAULT_COMPONENT_ID,
    };

    /// Checks that neither id is a broadcast id.
    pub fn new(system_id: u8, component_id: u8) -> Result<Self, IdentityError> {
        if system_id == 0 {
            return Err(IdentityError::BroadcastSystemId);
        }
        if component_id == 0 {
            return Err(IdentityError::BroadcastComponentId);
        }
        Ok(Self {
            system_id,
            component_id,
        })
    }

    /// Our system id.
    pub fn system_id(&self) -> u8 {
        self.system_id
    }

    /// Our component id.
    pub fn component_id(&self) -> u8 {
        self.component_id
    }

    /// Whether a message addressed to (`target_system`, `target_component`) is for us: each id
    /// 0 (broadcast) or ours. Others are ignored without an answer, as PX4 and ArduPilot do (a
    /// command for system 2 is not ours to refuse). MAVSDK addresses component 1, pymavlink and
    /// MAVProxy 0 or the heartbeat's component (1): all pass.
    pub fn is_addressed_by(&self, target_system: u8, target_component: u8) -> bool {
        (target_system == 0 || target_system == self.system_id)
            && (target_component == 0 || target_component == self.component_id)
    }

    /// The header of a frame we send with sequence number `sequence`.
    pub fn header(&self, sequence: u8) -> MavHeader {
        MavHeader {
            system_id: u32::from(self.system_id),
            component_id: self.component_id,
            sequence,
        }
    }
}

impl Default for Identity {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// What one received frame carries.
#[derive(Debug, Clone, PartialEq)]
// A parsed message is handled once and dropped; boxing it would only add an allocation.
#[allow(clippy::large_enum_variant)]
pub enum Inbound {
    /// A message the dialect parsed.
    Message(MavMessage),
    /// A `COMMAND_LONG` / `COMMAND_INT` the dialect could not parse (unknown command id, or an
    /// unknown `COMMAND_INT.frame`), decoded field by field. Answer it, e.g. with
    /// `MAV_RESULT_UNSUPPORTED` via [`RawCommand::ack`].
    Command(RawCommand),
    /// A `MISSION_ITEM_INT` / `MISSION_ITEM` the dialect could not parse (a command, frame or
    /// mission type it does not know), decoded field by field.
    MissionItem(RawMissionItem),
}

impl Inbound {
    /// The MAVLink message id.
    pub fn message_id(&self) -> u32 {
        match self {
            Inbound::Message(m) => m.message_id(),
            Inbound::Command(c) => c.message_id(),
            Inbound::MissionItem(i) => i.message_id(),
        }
    }

    /// The message name, `COMMAND_LONG` / `COMMAND_INT` for raw commands.
    pub fn message_name(&self) -> &'static str {
        match self {
            Inbound::Message(m) => m.message_name(),
            Inbound::Command(c) => match c.kind {
                RawCommandKind::Long { .. } => COMMAND_LONG_DATA::NAME,
                RawCommandKind::Int { .. } => COMMAND_INT_DATA::NAME,
            },
            Inbound::MissionItem(i) => match i.position {
                RawPosition::Int { .. } => MISSION_ITEM_INT_DATA::NAME,
                RawPosition::Float { .. } => MISSION_ITEM_NAME,
            },
        }
    }
}

/// A mission item the dialect could not represent, with its fields as raw numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct RawMissionItem {
    pub target_system: u8,
    pub target_component: u8,
    pub seq: u16,
    /// `MAV_FRAME` as a raw number.
    pub frame: u8,
    /// `MAV_CMD` id.
    pub command: u16,
    pub current: u8,
    pub autocontinue: u8,
    /// param1..param4.
    pub params: [f32; 4],
    /// param5/param6, in the encoding of the message they came in.
    pub position: RawPosition,
    /// param7.
    pub z: f32,
    /// `MAV_MISSION_TYPE` as a raw number (0 when a MAVLink 1 frame lacks the extension).
    pub mission_type: u8,
    /// Why the dialect refused it.
    pub rejected: RejectedEnum,
}

/// param5/param6 of a [`RawMissionItem`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RawPosition {
    /// `MISSION_ITEM_INT`: latitude/longitude in degE7 (or raw integers).
    Int { x: i32, y: i32 },
    /// `MISSION_ITEM` (deprecated): floats, degrees for global frames.
    Float { x: f32, y: f32 },
}

impl RawMissionItem {
    /// 73 for `MISSION_ITEM_INT`, 39 for `MISSION_ITEM`.
    pub fn message_id(&self) -> u32 {
        match self.position {
            RawPosition::Int { .. } => MISSION_ITEM_INT_DATA::ID,
            RawPosition::Float { .. } => MISSION_ITEM_ID,
        }
    }
}

/// An enum field value the dialect does not know.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RejectedEnum {
    /// The enum type as the crate names it, e.g. `"MavCmd"` or `"MavFrame"`.
    pub enum_type: &'static str,
    /// The value on the wire.
    pub value: u64,
}

/// A command the dialect could not represent, with its fields as raw numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct RawCommand {
    /// The `MAV_CMD` id.
    pub command: u16,
    /// Addressed system (0 = all).
    pub target_system: u8,
    /// Addressed component (0 = all).
    pub target_component: u8,
    /// The fields that differ between the two command messages.
    pub kind: RawCommandKind,
    /// Why the dialect refused it.
    pub rejected: RejectedEnum,
}

/// The `COMMAND_LONG` / `COMMAND_INT` specific fields of a [`RawCommand`].
#[derive(Debug, Clone, PartialEq)]
pub enum RawCommandKind {
    /// `COMMAND_LONG` (76).
    Long {
        /// param1..param7; unused ones are NaN by convention.
        params: [f32; 7],
        /// 0 on the first send; MAVSDK does not increment it on resend.
        confirmation: u8,
    },
    /// `COMMAND_INT` (75).
    Int {
        /// param1..param4.
        params: [f32; 4],
        /// param5: latitude (degE7) or local x, depending on `frame`.
        x: i32,
        /// param6: longitude (degE7) or local y.
        y: i32,
        /// param7: altitude (m) or local z.
        z: f32,
        /// `MAV_FRAME` as a raw number.
        frame: u8,
        /// Unused, 0.
        current: u8,
        /// Unused, 0.
        autocontinue: u8,
    },
}

impl RawCommand {
    /// 76 for `COMMAND_LONG`, 75 for `COMMAND_INT`.
    pub fn message_id(&self) -> u32 {
        match self.kind {
            RawCommandKind::Long { .. } => COMMAND_LONG_DATA::ID,
            RawCommandKind::Int { .. } => COMMAND_INT_DATA::ID,
        }
    }

    /// The `COMMAND_ACK` answering this command, addressed to the `requester`'s ids.
    pub fn ack(&self, result: MavResult, requester: &MavHeader) -> RawCommandAck {
        RawCommandAck {
            command: self.command,
            result,
            progress: 0,
            result_param2: 0,
            target_system: u8::try_from(requester.system_id).unwrap_or(0),
            target_component: requester.component_id,
        }
    }
}

/// A `COMMAND_ACK` whose command id is a raw number, so it can answer any command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawCommandAck {
    /// The `MAV_CMD` id being answered.
    pub command: u16,
    /// The result.
    pub result: MavResult,
    /// Progress in percent for `MAV_RESULT_IN_PROGRESS`, else 0.
    pub progress: u8,
    /// Command-specific detail, usually 0.
    pub result_param2: i32,
    /// The requester's system id.
    pub target_system: u8,
    /// The requester's component id.
    pub target_component: u8,
}

/// One frame received, parsed and checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Sender ids and sequence number.
    pub header: MavHeader,
    /// MAVLink 1 or 2 framing.
    pub version: MavlinkVersion,
    /// `true` for a MAVLink 2 frame with a signature trailer. The signature is NOT verified
    /// (see the module docs of [`crate::mav`]).
    pub signed: bool,
    /// The content.
    pub message: Inbound,
    /// The whole frame as received, marker to checksum (and signature), for the tlog.
    pub bytes: Vec<u8>,
}

/// Why bytes of a datagram did not become a frame.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CodecError {
    /// Bytes without any frame marker.
    #[error("{bytes} bytes without a MAVLink frame marker")]
    NoFrame {
        /// How many bytes.
        bytes: usize,
    },
    /// A frame marker whose announced length runs past the end of the datagram.
    #[error("truncated MAVLink frame: {needed} bytes announced, {available} in the datagram")]
    Truncated {
        /// Length the header announces (or the minimum header length).
        needed: usize,
        /// Bytes left in the datagram from the marker on.
        available: usize,
    },
    /// A MAVLink 2 frame with incompatibility flags we do not implement.
    #[error("MAVLink 2 frame with unsupported incompatibility flags {flags:#04x}")]
    UnsupportedFlags {
        /// The flags byte.
        flags: u8,
    },
    /// A message id not in the ardupilotmega dialect (so its CRC cannot be checked either).
    #[error("unknown message id {id}")]
    UnknownMessage {
        /// The message id.
        id: u32,
    },
    /// A known message id whose checksum does not match.
    #[error("bad CRC on message id {id}: frame says {received:#06x}, computed {computed:#06x}")]
    BadCrc {
        /// The message id.
        id: u32,
        /// The checksum in the frame.
        received: u16,
        /// The checksum of the bytes.
        computed: u16,
    },
    /// A message with a valid CRC whose payload the dialect rejects (e.g. an enum value it
    /// does not know, outside the command messages).
    #[error("message id {id} does not parse: {reason}")]
    Malformed {
        /// The message id.
        id: u32,
        /// The crate's error text.
        reason: String,
    },
}

/// What a receive error means for the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    /// Expected on a shared link (another dialect's messages): count, log at debug.
    Silent,
    /// Damaged or foreign input, or a passing socket condition: count, log at warn, go on.
    Transient,
    /// The link cannot go on: stop and report.
    Fatal,
}

/// Classifies a codec error. No codec error is fatal: a datagram is self-contained, so bad
/// bytes in one never affect the next.
pub fn classify(err: &CodecError) -> Severity {
    match err {
        // Ground stations and companions speak dialects with messages we do not have.
        CodecError::UnknownMessage { .. } => Severity::Silent,
        CodecError::NoFrame { .. }
        | CodecError::Truncated { .. }
        | CodecError::UnsupportedFlags { .. }
        | CodecError::BadCrc { .. }
        | CodecError::Malformed { .. } => Severity::Transient,
    }
}

/// Iterates over the frames (and rejected runs) of one datagram.
pub fn frames(datagram: &[u8]) -> Frames<'_> {
    Frames {
        buf: datagram,
        pos: 0,
        pending: None,
    }
}

/// Iterator returned by [`frames`].
#[derive(Debug)]
pub struct Frames<'a> {
    buf: &'a [u8],
    pos: usize,
    /// A good frame found after a rejected run: the run's error is yielded first.
    pending: Option<Frame>,
}

impl Iterator for Frames<'_> {
    type Item = Result<Frame, CodecError>;

    fn next(&mut self) -> Option<Self::Item> {
        if let Some(frame) = self.pending.take() {
            return Some(Ok(frame));
        }
        let run_start = self.pos;
        if run_start >= self.buf.len() {
            return None;
        }
        let mut first_error: Option<CodecError> = None;
        let mut at = run_start;
        while let Some(offset) = self.buf[at..]
            .iter()
            .position(|&b| b == STX_V1 || b == STX_V2)
        {
            let start = at + offset;
            match parse_frame(&self.buf[start..]) {
                Ok(frame) => {
                    self.pos = start + frame.bytes.len();
                    if start == run_start {
                        return Some(Ok(frame));
                    }
                    self.pending = Some(frame);
                    return Some(Err(first_error.unwrap_or(CodecError::NoFrame {
                        bytes: start - run_start,
                    })));
                }
                Err(e) => {
                    first_error.get_or_insert(e);
                    at = start + 1;
                }
            }
        }
        self.pos = self.buf.len();
        Some(Err(first_error.unwrap_or(CodecError::NoFrame {
            bytes: self.buf.len() - run_start,
        })))
    }
}

/// The longest MAVLink frame: a signed MAVLink 2 frame with a 255-byte payload.
pub const MAX_FRAME_LEN: usize = V2_HEADER_LEN + 255 + CHECKSUM_LEN + SIGNATURE_LEN;

/// The frames of a byte stream, fed in chunks as they arrive (see the module docs). Pure.
#[derive(Debug, Default, Clone)]
pub struct StreamDecoder {
    /// Bytes received and not yet consumed: at most one incomplete frame candidate (and the
    /// bytes after its marker) between two calls.
    buf: Vec<u8>,
}

impl StreamDecoder {
    /// Bytes held for a frame that has not arrived whole yet.
    pub fn pending_len(&self) -> usize {
        self.buf.len()
    }

    /// Feeds `bytes`; returns the frames and rejected runs complete so far, and how many
    /// bytes they consumed (frames plus skipped bytes; the rest is held for the next call).
    pub fn push(&mut self, bytes: &[u8]) -> (Vec<Result<Frame, CodecError>>, usize) {
        self.buf.extend_from_slice(bytes);
        let mut out = Vec::new();
        let mut run_start = 0;
        let mut first_error: Option<CodecError> = None;
        let mut at = 0;
        let consumed = loop {
            let Some(offset) = self.buf[at..]
                .iter()
                .position(|&b| b == STX_V1 || b == STX_V2)
            else {
                // No marker left: everything from the run's start is garbage.
                if run_start < self.buf.len() {
                    out.push(Err(first_error.take().unwrap_or(CodecError::NoFrame {
                        bytes: self.buf.len() - run_start,
                    })));
                }
                break self.buf.len();
            };
            let start = at + offset;
            match parse_frame(&self.buf[start..]) {
                Ok(frame) => {
                    if start > run_start {
                        out.push(Err(first_error.take().unwrap_or(CodecError::NoFrame {
                            bytes: start - run_start,
                        })));
                    }
                    first_error = None;
                    run_start = start + frame.bytes.len();
                    at = run_start;
                    out.push(Ok(frame));
                }
                // Not complete yet, and no complete frame behind it that would prove it a
                // false marker: keep it (and report the garbage before it, if any).
                Err(CodecError::Truncated { .. })
                    if self.buf.len() - start < MAX_FRAME_LEN
                        && !self.complete_frame_after(start) =>
                {
                    if start > run_start {
                        out.push(Err(first_error.take().unwrap_or(CodecError::NoFrame {
                            bytes: start - run_start,
                        })));
                    }
                    break start;
                }
                Err(e) => {
                    first_error.get_or_insert(e);
                    at = start + 1;
                }
            }
        };
        self.buf.drain(..consumed);
        (out, consumed)
    }

    /// Whether a valid frame starts somewhere after `start`: then the candidate at `start`,
    /// which announces a frame longer than what arrived, is noise (waiting for it would hold
    /// up a real command until a frame length of further bytes came).
    fn complete_frame_after(&self, start: usize) -> bool {
        (start + 1..self.buf.len())
            .any(|p| matches!(self.buf[p], STX_V1 | STX_V2) && parse_frame(&self.buf[p..]).is_ok())
    }
}

/// Parses the frame that starts at `buf[0]` (a marker byte).
fn parse_frame(buf: &[u8]) -> Result<Frame, CodecError> {
    let truncated = |needed: usize| CodecError::Truncated {
        needed,
        available: buf.len(),
    };
    let version = match buf.first() {
        Some(&STX_V1) => MavlinkVersion::V1,
        Some(&STX_V2) => MavlinkVersion::V2,
        _ => return Err(CodecError::NoFrame { bytes: buf.len() }),
    };
    let (header_len, signed) = match version {
        MavlinkVersion::V1 => (V1_HEADER_LEN, false),
        MavlinkVersion::V2 => {
            let flags = *buf.get(2).ok_or(truncated(V2_HEADER_LEN + CHECKSUM_LEN))?;
            if flags & !IFLAG_SIGNED != 0 {
                return Err(CodecError::UnsupportedFlags { flags });
            }
            (V2_HEADER_LEN, flags & IFLAG_SIGNED != 0)
        }
    };
    let payload_len = usize::from(*buf.get(1).ok_or(truncated(header_len + CHECKSUM_LEN))?);
    let checksum_at = header_len + payload_len;
    let frame_len = checksum_at + CHECKSUM_LEN + if signed { SIGNATURE_LEN } else { 0 };
    if buf.len() < frame_len {
        return Err(truncated(frame_len));
    }
    let (sequence, system_id, component_id, id) = match version {
        MavlinkVersion::V1 => (buf[2], buf[3], buf[4], u32::from(buf[5])),
        MavlinkVersion::V2 => (
            buf[4],
            buf[5],
            buf[6],
            u32::from_le_bytes([buf[7], buf[8], buf[9], 0]),
        ),
    };
    let payload = &buf[header_len..checksum_at];
    let received = u16::from_le_bytes([buf[checksum_at], buf[checksum_at + 1]]);
    let computed = mavlink::calculate_crc(&buf[1..checksum_at], MavMessage::extra_crc(id));
    if received != computed {
        // `extra_crc` answers 0 for an unknown id, so only now ask whether the id exists.
        return Err(if MavMessage::default_message_from_id(id).is_none() {
            CodecError::UnknownMessage { id }
        } else {
            CodecError::BadCrc {
                id,
                received,
                computed,
            }
        });
    }
    let message = match MavMessage::parse(version, id, payload) {
        Ok(m) => Inbound::Message(m),
        Err(ParserError::InvalidEnum { enum_type, value })
            if id == COMMAND_LONG_DATA::ID || id == COMMAND_INT_DATA::ID =>
        {
            Inbound::Command(raw_command(id, payload, RejectedEnum { enum_type, value }))
        }
        Err(ParserError::InvalidEnum { enum_type, value })
            if id == MISSION_ITEM_INT_DATA::ID || id == MISSION_ITEM_ID =>
        {
            Inbound::MissionItem(raw_mission_item(
                id,
                payload,
                RejectedEnum { enum_type, value },
            ))
        }
        Err(ParserError::UnknownMessage { id }) => return Err(CodecError::UnknownMessage { id }),
        Err(e) => {
            return Err(CodecError::Malformed {
                id,
                reason: e.to_string(),
            });
        }
    };
    Ok(Frame {
        header: MavHeader {
            system_id: u32::from(system_id),
            component_id,
            sequence,
        },
        version,
        signed,
        message,
        bytes: buf[..frame_len].to_vec(),
    })
}

/// Little-endian reader over a payload zero-extended to `N` bytes (MAVLink 2 drops trailing
/// zero bytes; MAVLink 1 has no extension fields).
struct Payload<const N: usize> {
    bytes: [u8; N],
    at: usize,
}

impl<const N: usize> Payload<N> {
    fn new(payload: &[u8]) -> Self {
        let mut bytes = [0u8; N];
        let n = payload.len().min(N);
        bytes[..n].copy_from_slice(&payload[..n]);
        Self { bytes, at: 0 }
    }

    fn take<const K: usize>(&mut self) -> [u8; K] {
        let mut out = [0u8; K];
        out.copy_from_slice(&self.bytes[self.at..self.at + K]);
        self.at += K;
        out
    }

    fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take())
    }

    fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.take())
    }

    fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take())
    }

    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
}

/// Decodes a `MISSION_ITEM_INT` (73) or `MISSION_ITEM` (39) payload in wire order: param1..4,
/// x, y, z, seq, command, target system and component, frame, current, autocontinue, and the
/// mission_type extension. Both messages have the same layout; x/y are i32 in the first and
/// f32 in the second.
fn raw_mission_item(id: u32, payload: &[u8], rejected: RejectedEnum) -> RawMissionItem {
    // Both are 38 bytes with the extension.
    let mut p = Payload::<{ MISSION_ITEM_INT_DATA::ENCODED_LEN }>::new(payload);
    let params = [p.f32(), p.f32(), p.f32(), p.f32()];
    let position = if id == MISSION_ITEM_INT_DATA::ID {
        RawPosition::Int {
            x: p.i32(),
            y: p.i32(),
        }
    } else {
        RawPosition::Float {
            x: p.f32(),
            y: p.f32(),
        }
    };
    RawMissionItem {
        params,
        position,
        z: p.f32(),
        seq: p.u16(),
        command: p.u16(),
        target_system: p.u8(),
        target_component: p.u8(),
        frame: p.u8(),
        current: p.u8(),
        autocontinue: p.u8(),
        mission_type: p.u8(),
        rejected,
    }
}

/// Decodes a `COMMAND_LONG` (76) or `COMMAND_INT` (75) payload in wire order (MAVLink sorts
/// fields by size: floats and int32 first, then the u16 command, then the u8 fields).
fn raw_command(id: u32, payload: &[u8], rejected: RejectedEnum) -> RawCommand {
    if id == COMMAND_LONG_DATA::ID {
        let mut p = Payload::<{ COMMAND_LONG_DATA::ENCODED_LEN }>::new(payload);
        let params = [
            p.f32(),
            p.f32(),
            p.f32(),
            p.f32(),
            p.f32(),
            p.f32(),
            p.f32(),
        ];
        let command = p.u16();
        let target_system = p.u8();
        let target_component = p.u8();
        let confirmation = p.u8();
        RawCommand {
            command,
            target_system,
            target_component,
            kind: RawCommandKind::Long {
                params,
                confirmation,
            },
            rejected,
        }
    } else {
        let mut p = Payload::<{ COMMAND_INT_DATA::ENCODED_LEN }>::new(payload);
        let params = [p.f32(), p.f32(), p.f32(), p.f32()];
        let x = p.i32();
        let y = p.i32();
        let z = p.f32();
        let command = p.u16();
        let target_system = p.u8();
        let target_component = p.u8();
        let frame = p.u8();
        let current = p.u8();
        let autocontinue = p.u8();
        RawCommand {
            command,
            target_system,
            target_component,
            kind: RawCommandKind::Int {
                params,
                x,
                y,
                z,
                frame,
                current,
                autocontinue,
            },
            rejected,
        }
    }
}

/// Serialises `msg` as one MAVLink 2 frame from `identity` with sequence number `sequence`.
pub fn encode(identity: Identity, sequence: u8, msg: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(identity.header(sequence), msg);
    raw.raw_bytes().to_vec()
}

/// Serialises a `COMMAND_ACK` with a raw command id as one MAVLink 2 frame.
pub fn encode_command_ack(identity: Identity, sequence: u8, ack: &RawCommandAck) -> Vec<u8> {
    let mut payload = [0u8; COMMAND_ACK_DATA::ENCODED_LEN];
    payload[0..2].copy_from_slice(&ack.command.to_le_bytes());
    payload[2] = ack.result as u8;
    payload[3] = ack.progress;
    payload[4..8].copy_from_slice(&ack.result_param2.to_le_bytes());
    payload[8] = ack.target_system;
    payload[9] = ack.target_component;
    encode_raw_v2(
        identity,
        sequence,
        COMMAND_ACK_DATA::ID,
        COMMAND_ACK_DATA::EXTRA_CRC,
        &payload,
    )
}

/// Frames a payload as MAVLink 2, dropping trailing zero bytes (at least one byte stays).
fn encode_raw_v2(
    identity: Identity,
    sequence: u8,
    id: u32,
    extra_crc: u8,
    payload: &[u8],
) -> Vec<u8> {
    let mut len = payload.len().min(255);
    while len > 1 && payload[len - 1] == 0 {
        len -= 1;
    }
    let id_bytes = id.to_le_bytes();
    let mut out = Vec::with_capacity(V2_HEADER_LEN + len + CHECKSUM_LEN);
    out.extend_from_slice(&[
        STX_V2,
        len as u8,
        0, // incompatibility flags
        0, // compatibility flags
        sequence,
        identity.system_id,
        identity.component_id,
        id_bytes[0],
        id_bytes[1],
        id_bytes[2],
    ]);
    out.extend_from_slice(&payload[..len]);
    let crc = mavlink::calculate_crc(&out[1..], extra_crc);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// `s` as a fixed-size character field, NUL-padded (cut at `N` bytes if longer).
pub fn char_array<const N: usize>(s: &str) -> CharArray<N> {
    CharArray::from(s)
}

/// A fixed-size character field (param_id, NAMED_VALUE_FLOAT name) as text, NULs stripped;
/// empty if it is not UTF-8.
pub fn name_of<const N: usize>(chars: &CharArray<N>) -> String {
    chars
        .to_str()
        .unwrap_or("")
        .trim_end_matches('\0')
        .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{
        COMMAND_ACK_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavFrame, MavModeFlag, MavState,
        MavType, TIMESYNC_DATA,
    };
    use mavlink::{MAVLinkV1MessageRaw, MavHeader};
    use proptest::prelude::*;

    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0x0004_0000,
            mavtype: MavType::MAV_TYPE_FREE_BALLOON,
            autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn gcs(seq: u8) -> MavHeader {
        MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: seq,
        }
    }

    fn v1(header: MavHeader, msg: &MavMessage) -> Vec<u8> {
        let mut raw = MAVLinkV1MessageRaw::new();
        raw.serialize_message(header, msg);
        raw.raw_bytes().to_vec()
    }

    fn v2(header: MavHeader, msg: &MavMessage) -> Vec<u8> {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message(header, msg);
        raw.raw_bytes().to_vec()
    }

    /// A COMMAND_LONG with a raw command id, built by hand as a client would send it.
    fn command_long_raw(command: u16, params: [f32; 7], seq: u8) -> Vec<u8> {
        let mut payload = Vec::new();
        for p in params {
            payload.extend_from_slice(&p.to_le_bytes());
        }
        payload.extend_from_slice(&command.to_le_bytes());
        payload.extend_from_slice(&[1, 1, 0]);
        encode_raw_v2(
            Identity::new(255, 190).unwrap(),
            seq,
            COMMAND_LONG_DATA::ID,
            COMMAND_LONG_DATA::EXTRA_CRC,
            &payload,
        )
    }

    fn collect(buf: &[u8]) -> (Vec<Frame>, Vec<CodecError>) {
        let mut frames = Vec::new();
        let mut errors = Vec::new();
        for item in super::frames(buf) {
            match item {
                Ok(f) => frames.push(f),
                Err(e) => errors.push(e),
            }
        }
        (frames, errors)
    }

    #[test]
    fn decodes_v1_and_v2_with_sender_ids() {
        let mut buf = v1(gcs(7), &heartbeat());
        buf.extend(v2(gcs(8), &heartbeat()));
        let (frames, errors) = collect(&buf);
        assert!(errors.is_empty(), "{errors:?}");
        assert_eq!(frames.len(), 2);
        assert_eq!(frames[0].version, MavlinkVersion::V1);
        assert_eq!(frames[1].version, MavlinkVersion::V2);
        assert_eq!(frames[0].header, gcs(7));
        assert_eq!(frames[1].header, gcs(8));
        for f in &frames {
            assert_eq!(f.message, Inbound::Message(heartbeat()));
        }
        assert_eq!(frames[0].bytes.len() + frames[1].bytes.len(), buf.len());
    }

    #[test]
    fn skips_garbage_between_frames_with_one_error_per_run() {
        let mut buf = b"hello".to_vec();
        buf.extend(v2(gcs(0), &heartbeat()));
        buf.extend([0x00, 0x11, 0x22]);
        buf.extend(v2(gcs(1), &heartbeat()));
        buf.extend(b"tail");
        let (frames, errors) = collect(&buf);
        assert_eq!(frames.len(), 2);
        assert_eq!(
            errors,
            vec![
                CodecError::NoFrame { bytes: 5 },
                CodecError::NoFrame { bytes: 3 },
                CodecError::NoFrame { bytes: 4 },
            ]
        );
    }

    #[test]
    fn finds_a_frame_inside_a_rejected_candidate() {
        // A marker whose announced length swallows the real frame that follows it.
        let mut buf = vec![STX_V1, 200];
        buf.extend(v2(gcs(3), &heartbeat()));
        let (frames, errors) = collect(&buf);
        assert_eq!(frames.len(), 1);
        assert_eq!(errors.len(), 1);
        assert!(matches!(
            errors[0],
            CodecError::Truncated { needed: 208, .. }
        ));
    }

    /// Feeds `chunks` one by one; all frames and errors, and the bytes consumed.
    fn stream(chunks: &[&[u8]]) -> (Vec<Frame>, Vec<CodecError>, usize, StreamDecoder) {
        let mut d = StreamDecoder::default();
        let (mut frames, mut errors, mut consumed) = (Vec::new(), Vec::new(), 0);
        for c in chunks {
            let (items, n) = d.push(c);
            consumed += n;
            for item in items {
                match item {
                    Ok(f) => frames.push(f),
                    Err(e) => errors.push(e),
                }
            }
        }
        (frames, errors, consumed, d)
    }

    #[test]
    fn stream_decoder_keeps_a_frame_cut_across_chunks() {
        let a = v2(gcs(1), &heartbeat());
        let b = v1(gcs(2), &heartbeat());
        let mut all = a.clone();
        all.extend(&b);
        // Every split point, and byte by byte.
        for cut in 0..=all.len() {
            let (frames, errors, consumed, d) = stream(&[&all[..cut], &all[cut..]]);
            assert!(errors.is_empty(), "cut {cut}: {errors:?}");
            assert_eq!(frames.len(), 2, "cut {cut}");
            assert_eq!((consumed, d.pending_len()), (all.len(), 0));
        }
        let bytes: Vec<&[u8]> = all.chunks(1).collect();
        let (frames, errors, _, _) = stream(&bytes);
        assert_eq!((frames.len(), errors.len()), (2, 0));
    }

    #[test]
    fn stream_decoder_reports_garbage_and_resumes_after_a_false_marker() {
        let hb = v2(gcs(3), &heartbeat());
        // Noise, then a false marker announcing a long frame, then a real frame: the real
        // frame comes out at once, not after 200 more bytes.
        let mut buf = b"noise".to_vec();
        buf.extend([STX_V1, 200, 7]);
        buf.extend(&hb);
        let (frames, errors, consumed, d) = stream(&[&buf]);
        assert_eq!(frames.len(), 1);
        assert_eq!(errors.len(), 1, "{errors:?}");
        assert_eq!((consumed, d.pending_len()), (buf.len(), 0));
        // A lone marker at the end waits; garbage with no marker is consumed.
        let (frames, errors, consumed, d) = stream(&[b"abc", &[STX_V2, 9]]);
        assert!(frames.is_empty());
        assert_eq!(errors, vec![CodecError::NoFrame { bytes: 3 }]);
        assert_eq!((consumed, d.pending_len()), (3, 2));
        // A false marker with nothing valid behind it is given up after one frame length.
        let mut junk = vec![STX_V1, 250];
        junk.extend(std::iter::repeat_n(0x55, MAX_FRAME_LEN));
        let (frames, errors, consumed, d) = stream(&[&junk]);
        assert!(frames.is_empty());
        assert_eq!(errors.len(), 1);
        assert_eq!((consumed, d.pending_len()), (junk.len(), 0));
    }

    #[test]
    fn reports_truncated_frame() {
        let full = v2(gcs(0), &heartbeat());
        let (frames, errors) = collect(&full[..full.len() - 1]);
        assert!(frames.is_empty());
        assert_eq!(
            errors,
            vec![CodecError::Truncated {
                needed: full.len(),
                available: full.len() - 1
            }]
        );
        assert_eq!(
            collect(&[STX_V2]).1,
            vec![CodecError::Truncated {
                needed: 12,
                available: 1
            }]
        );
    }

    #[test]
    fn reports_bad_crc() {
        let mut buf = v2(gcs(0), &heartbeat());
        let n = buf.len();
        buf[n - 1] ^= 0xFF;
        let (frames, errors) = collect(&buf);
        assert!(frames.is_empty());
        assert!(
            matches!(errors[..], [CodecError::BadCrc { id: 0, .. }]),
            "{errors:?}"
        );
    }

    #[test]
    fn reports_unknown_message_id() {
        let buf = encode_raw_v2(Identity::DEFAULT, 0, 60_000, 0, &[1, 2, 3]);
        let (frames, errors) = collect(&buf);
        assert!(frames.is_empty());
        assert_eq!(errors, vec![CodecError::UnknownMessage { id: 60_000 }]);
    }

    #[test]
    fn reports_unsupported_incompat_flags() {
        let mut buf = v2(gcs(0), &heartbeat());
        buf[2] = 0x02; // the crate's non-standard 32-bit system id flag
        assert_eq!(
            collect(&buf).1[0],
            CodecError::UnsupportedFlags { flags: 0x02 }
        );
    }

    #[test]
    fn reports_malformed_payload() {
        // HEARTBEAT with MAV_TYPE 250: a valid CRC around an enum value the dialect lacks.
        let mut payload = [0u8; HEARTBEAT_DATA::ENCODED_LEN];
        payload[4] = 250;
        let buf = encode_raw_v2(
            Identity::DEFAULT,
            0,
            HEARTBEAT_DATA::ID,
            HEARTBEAT_DATA::EXTRA_CRC,
            &payload,
        );
        let (_, errors) = collect(&buf);
        assert!(
            matches!(&errors[..], [CodecError::Malformed { id: 0, reason }] if reason.contains("MavType")),
            "{errors:?}"
        );
    }

    #[test]
    fn accepts_signed_frame_without_verifying() {
        let mut buf = v2(gcs(0), &heartbeat());
        buf[2] = IFLAG_SIGNED;
        let n = buf.len();
        let crc = mavlink::calculate_crc(&buf[1..n - 2], HEARTBEAT_DATA::EXTRA_CRC);
        buf[n - 2..].copy_from_slice(&crc.to_le_bytes());
        buf.extend([0u8; SIGNATURE_LEN]);
        let (frames, errors) = collect(&buf);
        assert!(errors.is_empty(), "{errors:?}");
        assert!(frames[0].signed);
        assert_eq!(frames[0].bytes.len(), buf.len());
    }

    #[test]
    fn dialect_rejects_unknown_mav_cmd_so_we_decode_it_raw() {
        // The crate itself fails on command id 31999: this is why raw_command exists.
        let buf = command_long_raw(31999, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0], 9);
        let payload = &buf[V2_HEADER_LEN..buf.len() - CHECKSUM_LEN];
        assert!(matches!(
            MavMessage::parse(MavlinkVersion::V2, COMMAND_LONG_DATA::ID, payload),
            Err(ParserError::InvalidEnum {
                enum_type: "MavCmd",
                value: 31999
            })
        ));
        let (frames, errors) = collect(&buf);
        assert!(errors.is_empty(), "{errors:?}");
        let Inbound::Command(cmd) = &frames[0].message else {
            panic!("expected a raw command, got {:?}", frames[0].message);
        };
        assert_eq!(cmd.command, 31999);
        assert_eq!((cmd.target_system, cmd.target_component), (1, 1));
        assert_eq!(
            cmd.kind,
            RawCommandKind::Long {
                params: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0],
                confirmation: 0
            }
        );
        assert_eq!(
            cmd.rejected,
            RejectedEnum {
                enum_type: "MavCmd",
                value: 31999
            }
        );
        assert_eq!(frames[0].message.message_name(), "COMMAND_LONG");
    }

    #[test]
    fn raw_command_decoder_agrees_with_the_crate_on_known_commands() {
        let long = COMMAND_LONG_DATA {
            param1: 148.0,
            param2: f32::NAN,
            param7: -3.5,
            command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
            target_system: 1,
            target_component: 1,
            confirmation: 2,
            ..Default::default()
        };
        let buf = v2(gcs(0), &MavMessage::COMMAND_LONG(long.clone()));
        let raw = raw_command(
            COMMAND_LONG_DATA::ID,
            &buf[V2_HEADER_LEN..buf.len() - CHECKSUM_LEN],
            RejectedEnum {
                enum_type: "test",
                value: 0,
            },
        );
        assert_eq!(raw.command, long.command as u16);
        let RawCommandKind::Long {
            params,
            confirmation,
        } = raw.kind
        else {
            panic!()
        };
        assert_eq!(params[0], 148.0);
        assert!(params[1].is_nan());
        assert_eq!(params[6], -3.5);
        assert_eq!(confirmation, 2);

        let int = COMMAND_INT_DATA {
            param1: -1.0,
            x: 473_977_420,
            y: 85_455_940,
            z: 20_000.0,
            command: MavCmd::MAV_CMD_DO_REPOSITION,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL,
            current: 0,
            autocontinue: 1,
            ..Default::default()
        };
        let buf = v1(gcs(0), &MavMessage::COMMAND_INT(int.clone()));
        let raw = raw_command(
            COMMAND_INT_DATA::ID,
            &buf[V1_HEADER_LEN..buf.len() - CHECKSUM_LEN],
            RejectedEnum {
                enum_type: "test",
                value: 0,
            },
        );
        assert_eq!(raw.command, int.command as u16);
        assert_eq!(
            raw.kind,
            RawCommandKind::Int {
                params: [-1.0, 0.0, 0.0, 0.0],
                x: 473_977_420,
                y: 85_455_940,
                z: 20_000.0,
                frame: MavFrame::MAV_FRAME_GLOBAL as u8,
                current: 0,
                autocontinue: 1
            }
        );
    }

    #[test]
    fn command_int_with_unknown_frame_is_handed_up_raw() {
        let mut payload = [0u8; COMMAND_INT_DATA::ENCODED_LEN];
        payload[28..30].copy_from_slice(&(MavCmd::MAV_CMD_DO_REPOSITION as u16).to_le_bytes());
        payload[32] = 200; // no such MAV_FRAME
        let buf = encode_raw_v2(
            Identity::DEFAULT,
            0,
            COMMAND_INT_DATA::ID,
            COMMAND_INT_DATA::EXTRA_CRC,
            &payload,
        );
        let (frames, _) = collect(&buf);
        let Inbound::Command(cmd) = &frames[0].message else {
            panic!("{:?}", frames[0].message)
        };
        assert_eq!(cmd.rejected.enum_type, "MavFrame");
        assert_eq!(cmd.command, MavCmd::MAV_CMD_DO_REPOSITION as u16);
    }

    #[test]
    fn raw_ack_matches_crate_encoding_for_a_known_command() {
        let ack = RawCommandAck {
            command: MavCmd::MAV_CMD_REQUEST_MESSAGE as u16,
            result: MavResult::MAV_RESULT_UNSUPPORTED,
            progress: 0,
            result_param2: 0,
            target_system: 255,
            target_component: 190,
        };
        let crate_msg = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
            result: MavResult::MAV_RESULT_UNSUPPORTED,
            target_system: 255,
            target_component: 190,
            ..Default::default()
        });
        assert_eq!(
            encode_command_ack(Identity::DEFAULT, 42, &ack),
            encode(Identity::DEFAULT, 42, &crate_msg)
        );
    }

    #[test]
    fn unsupported_ack_for_unknown_command_decodes_as_raw_bytes() {
        let cmd_buf = command_long_raw(31999, [f32::NAN; 7], 0);
        let (frames, _) = collect(&cmd_buf);
        let Inbound::Command(cmd) = &frames[0].message else {
            panic!()
        };
        let ack = cmd.ack(MavResult::MAV_RESULT_UNSUPPORTED, &frames[0].header);
        assert_eq!((ack.target_system, ack.target_component), (255, 190));
        let out = encode_command_ack(Identity::DEFAULT, 5, &ack);
        // Our own decoder cannot represent COMMAND_ACK(31999) either: it must be Malformed,
        // with a valid CRC (a bad CRC would say BadCrc).
        let (_, errors) = collect(&out);
        assert!(
            matches!(&errors[..], [CodecError::Malformed { id: 77, reason }] if reason.contains("MavCmd")),
            "{errors:?}"
        );
        assert_eq!(&out[..10], &[STX_V2, 10, 0, 0, 5, 1, 1, 77, 0, 0]);
        assert_eq!(
            &out[10..20],
            &[0xFF, 0x7C, 3, 0, 0, 0, 0, 0, 255, 190],
            "31999 LE, MAV_RESULT_UNSUPPORTED, progress, result_param2, requester ids"
        );
    }

    #[test]
    fn encode_uses_vehicle_identity_not_crate_default() {
        let out = encode(Identity::DEFAULT, 17, &heartbeat());
        assert_eq!(out[0], STX_V2);
        assert_eq!((out[4], out[5], out[6]), (17, 1, 1));
        let (frames, errors) = collect(&out);
        assert!(errors.is_empty());
        assert_eq!(frames[0].header, Identity::DEFAULT.header(17));
        assert_eq!(frames[0].message, Inbound::Message(heartbeat()));
    }

    #[test]
    fn identity_rejects_broadcast_ids() {
        assert_eq!(Identity::new(0, 1), Err(IdentityError::BroadcastSystemId));
        assert_eq!(
            Identity::new(1, 0),
            Err(IdentityError::BroadcastComponentId)
        );
        assert_eq!(Identity::new(42, 1).unwrap().system_id(), 42);
        assert_eq!(Identity::default(), Identity::new(1, 1).unwrap());
    }

    #[test]
    fn only_broadcast_or_our_ids_address_us() {
        let us = Identity::new(1, 1).unwrap();
        // What MAVSDK (1/1), pymavlink and MAVProxy (0 or 1) send.
        for (s, c) in [(1, 1), (0, 0), (1, 0), (0, 1)] {
            assert!(us.is_addressed_by(s, c), "{s}/{c}");
        }
        for (s, c) in [(2, 1), (2, 0), (255, 1), (1, 2), (1, 190), (0, 190)] {
            assert!(!us.is_addressed_by(s, c), "{s}/{c}");
        }
        assert!(Identity::new(42, 1).unwrap().is_addressed_by(42, 1));
        assert!(!Identity::new(42, 1).unwrap().is_addressed_by(1, 1));
    }

    #[test]
    fn v1_frame_of_message_with_extensions_zero_fills_them() {
        // TIMESYNC.target_system/target_component are MAVLink 2 extensions.
        let mut sync = TIMESYNC_DATA {
            tc1: 0,
            ts1: 123,
            target_system: 7,
            target_component: 8,
        };
        let (frames, errors) = collect(&v1(gcs(0), &MavMessage::TIMESYNC(sync.clone())));
        assert!(errors.is_empty(), "{errors:?}");
        sync.target_system = 0;
        sync.target_component = 0;
        assert_eq!(
            frames[0].message,
            Inbound::Message(MavMessage::TIMESYNC(sync))
        );
    }

    #[test]
    fn classify_unknown_message_is_silent() {
        assert_eq!(
            classify(&CodecError::UnknownMessage { id: 1 }),
            Severity::Silent
        );
    }

    #[test]
    fn classify_no_frame_is_transient() {
        assert_eq!(
            classify(&CodecError::NoFrame { bytes: 3 }),
            Severity::Transient
        );
    }

    #[test]
    fn classify_truncated_is_transient() {
        assert_eq!(
            classify(&CodecError::Truncated {
                needed: 20,
                available: 3
            }),
            Severity::Transient
        );
    }

    #[test]
    fn classify_unsupported_flags_is_transient() {
        assert_eq!(
            classify(&CodecError::UnsupportedFlags { flags: 4 }),
            Severity::Transient
        );
    }

    #[test]
    fn classify_bad_crc_is_transient() {
        assert_eq!(
            classify(&CodecError::BadCrc {
                id: 0,
                received: 1,
                computed: 2
            }),
            Severity::Transient
        );
    }

    #[test]
    fn classify_malformed_is_transient() {
        assert_eq!(
            classify(&CodecError::Malformed {
                id: 0,
                reason: String::new()
            }),
            Severity::Transient
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        #[test]
        fn random_bytes_never_panic(
            bytes in proptest::collection::vec(any::<u8>(), 0..600)
        ) {
            let mut consumed = 0usize;
            for f in super::frames(&bytes).flatten() {
                consumed += f.bytes.len();
            }
            prop_assert!(consumed <= bytes.len());
        }
    }

    /// Seeded, not proptest: garbage can (rarely) contain a frame with a valid CRC that
    /// overlaps ours, and a fixed seed keeps that from turning into a flaky test.
    #[test]
    fn frames_survive_garbage_around_them() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x0ba1_100a);
        for round in 0..5000u32 {
            let mut before = vec![0u8; rng.random_range(0..64)];
            rng.fill(&mut before[..]);
            // Half the rounds end the garbage on a marker with a length that swallows the frame.
            if round % 2 == 0 {
                before.extend([if round % 4 == 0 { STX_V1 } else { STX_V2 }, 60]);
            }
            let mut after = vec![0u8; rng.random_range(0..64)];
            rng.fill(&mut after[..]);
            let frame = encode(Identity::DEFAULT, round as u8, &heartbeat());
            let mut buf = before;
            buf.extend(&frame);
            buf.extend(&after);
            let found = super::frames(&buf)
                .filter_map(Result::ok)
                .any(|f| f.bytes == frame);
            assert!(found, "round {round}: frame lost in {buf:02x?}");
        }
    }

    /// A mission item payload in wire order, built by hand as a client would send it.
    fn mission_item_raw(
        id: u32,
        extra_crc: u8,
        xy: [[u8; 4]; 2],
        command: u16,
        frame: u8,
    ) -> Vec<u8> {
        let mut payload = Vec::new();
        for p in [1.5f32, 2.0, 3.0, 4.0] {
            payload.extend_from_slice(&p.to_le_bytes());
        }
        payload.extend_from_slice(&xy[0]);
        payload.extend_from_slice(&xy[1]);
        payload.extend_from_slice(&123.5f32.to_le_bytes());
        payload.extend_from_slice(&7u16.to_le_bytes()); // seq
        payload.extend_from_slice(&command.to_le_bytes());
        payload.extend_from_slice(&[1, 1, frame, 0, 1, 0]); // target, frame, current, auto, type
        encode_raw_v2(Identity::new(255, 190).unwrap(), 0, id, extra_crc, &payload)
    }

    #[test]
    fn mission_items_with_unknown_enums_are_decoded_by_hand() {
        let int = mission_item_raw(
            MISSION_ITEM_INT_DATA::ID,
            MISSION_ITEM_INT_DATA::EXTRA_CRC,
            [(-5i32).to_le_bytes(), 9i32.to_le_bytes()],
            60_000,
            0,
        );
        let (frames, errors) = collect(&int);
        assert!(errors.is_empty(), "{errors:?}");
        let Inbound::MissionItem(item) = &frames[0].message else {
            panic!("{:?}", frames[0].message)
        };
        assert_eq!(frames[0].message.message_name(), "MISSION_ITEM_INT");
        assert_eq!(
            (item.seq, item.command, item.frame, item.z, item.params[0]),
            (7, 60_000, 0, 123.5, 1.5)
        );
        assert_eq!(item.position, RawPosition::Int { x: -5, y: 9 });
        assert_eq!(
            (item.target_system, item.autocontinue, item.mission_type),
            (1, 1, 0)
        );
        assert_eq!(item.rejected.enum_type, "MavCmd");
        // Legacy MISSION_ITEM with an unknown frame: x/y are floats.
        #[allow(deprecated)]
        let legacy_crc = mavlink::dialects::ardupilotmega::MISSION_ITEM_DATA::EXTRA_CRC;
        let legacy = mission_item_raw(
            MISSION_ITEM_ID,
            legacy_crc,
            [47.5f32.to_le_bytes(), 8.25f32.to_le_bytes()],
            16,
            200,
        );
        let (frames, _) = collect(&legacy);
        let Inbound::MissionItem(item) = &frames[0].message else {
            panic!("{:?}", frames[0].message)
        };
        assert_eq!(frames[0].message.message_id(), 39);
        assert_eq!(item.position, RawPosition::Float { x: 47.5, y: 8.25 });
        assert_eq!((item.command, item.frame), (16, 200));
        assert_eq!(item.rejected.enum_type, "MavFrame");
    }
}
