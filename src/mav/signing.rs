//! MAVLink 2 message signing: the key, the timestamps, and the rules for what is accepted.
//!
//! Pure: no sockets, no clocks, no files. The caller passes the wall clock in as a signing
//! timestamp ([`timestamp_from_unix`]), hands every received frame to [`Signing::check`] and
//! every frame it sends to [`Signing::sign`], and persists [`Signing::persist_due`] when it
//! says so. The signature itself (SHA-256 over key, header, payload, CRC, link id and
//! timestamp, first 48 bits) is the `mavlink` crate's
//! (`MAVLinkV2MessageRaw::calculate_signature`); its `SigningData` is not used because its
//! state cannot be persisted or seeded, it reads the wall clock itself, and it has no
//! SETUP_SIGNING handling.
//!
//! # Rules (docs/mavlink.md, "Signing", has the threat model)
//! While no key is set (none, or the all-zero key), everything is accepted as before and
//! nothing we send is signed. Once a key is set:
//! 1. Every frame we send on a ground link is signed, with a timestamp that never goes back:
//!    at start the larger of the persisted one and the wall clock, then strictly increasing per
//!    frame, and never below a timestamp accepted from a ground station.
//! 2. A received frame with a correct signature is accepted and marks its sender
//!    authenticated, unless it is a replay: its timestamp is not above the last one accepted
//!    from its stream (link id, system id, component id), or, for a stream not seen before,
//!    more than [`NEW_STREAM_WINDOW`] behind our timestamp (the MAVLink C library's rule).
//! 3. An unsigned frame (MAVLink 1 frames cannot be signed) or one whose signature does not
//!    match is dropped, except [`UNSIGNED_ALLOWED`] (HEARTBEAT, RADIO_STATUS: what PX4 lets
//!    through; ArduPilot lets radio status through): those are accepted unauthenticated.
//! 4. SETUP_SIGNING ([`setup_decision`]): while no key is set, only from a link the operator
//!    marked (`signing-setup` in its URL) and only with a key file to keep it in; once a key
//!    is set, only correctly signed (rule 2 already dropped everything else). An all-zero key
//!    turns signing off, as in ArduPilot and PX4.
//!
//! # Known limitations
//! - One key for every ground link (as ArduPilot and PX4 do). The simulator link is never
//!   signed: it is a local process link, not a ground link.
//! - The stream table holds [`MAX_STREAMS`] streams; when it is full, a stream whose last
//!   timestamp is beyond the new-stream window is forgotten (its old frames are refused as
//!   stale anyway); if none is, the new stream is refused ([`Refusal::StreamsFull`]).
//! - Signing authenticates; it does not encrypt: telemetry and commands stay readable on the
//!   wire, and SETUP_SIGNING carries the key in clear (hence the marked link).

use std::collections::HashMap;
use std::fmt;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::{HEARTBEAT_DATA, MavMessage, RADIO_STATUS_DATA};
use mavlink::{MAVLinkV2MessageRaw, Message, MessageData};

/// Secret key length, bytes.
pub const KEY_LEN: usize = 32;
/// The 2015-01-01 00:00:00 UTC epoch of signing timestamps, in Unix seconds.
pub const EPOCH_2015_UNIX_S: u64 = 1_420_070_400;
/// Signing timestamp units per second (the unit is 10 µs).
pub const UNITS_PER_S: u64 = 100_000;
/// A stream not seen before is refused if its timestamp is this far behind ours (one minute,
/// the MAVLink C library's and pymavlink's value).
pub const NEW_STREAM_WINDOW: u64 = 60 * UNITS_PER_S;
/// Streams (link id, system id, component id) remembered for replay protection. Only frames
/// signed with the key create one, so this bounds what key holders can use, not strangers.
pub const MAX_STREAMS: usize = 64;
/// How far ahead of the timestamp in use the persisted one is written: after a restart the
/// vehicle starts from it, so it must be above every timestamp sent before the restart.
pub const PERSIST_MARGIN: u64 = 60 * UNITS_PER_S;
/// Messages accepted without a (correct) signature once signing is on: HEARTBEAT (so a ground
/// station that has not been given the key yet is still seen and gets telemetry) and
/// RADIO_STATUS (injected by radios that cannot sign), as PX4 does.
pub const UNSIGNED_ALLOWED: [u32; 2] = [HEARTBEAT_DATA::ID, RADIO_STATUS_DATA::ID];
/// The SETUP_SIGNING message id (256).
pub const SETUP_SIGNING_ID: u32 = mavlink::dialects::ardupilotmega::SETUP_SIGNING_DATA::ID;

/// MAVLink 2 start-of-frame marker, header length, incompatibility flag "signed" and the
/// signature trailer: link id (1), timestamp (6), signature (6).
const STX_V2: u8 = 0xFD;
const V2_HEADER_LEN: usize = 10;
const CHECKSUM_LEN: usize = 2;
const IFLAG_SIGNED: u8 = 0x01;
const SIGNATURE_LEN: usize = 13;
const SIGNATURE_VALUE_LEN: usize = 6;
const TIMESTAMP_LEN: usize = 6;
/// The largest MAVLink 2 frame: header, 255 payload bytes, CRC, signature.
const MAX_FRAME_LEN: usize = V2_HEADER_LEN + 255 + CHECKSUM_LEN + SIGNATURE_LEN;

/// The signing timestamp (10 µs units since 2015-01-01) of a time `since_unix_epoch`; 0 before
/// 2015 (a clock that was never set).
pub fn timestamp_from_unix(since_unix_epoch: Duration) -> u64 {
    let us = since_unix_epoch.as_micros();
    let epoch_us = u128::from(EPOCH_2015_UNIX_S) * 1_000_000;
    (us.saturating_sub(epoch_us) / 10).min(u128::from(u64::MAX)) as u64
}

/// A 32-byte signing secret. Its `Debug` and `Display` never show it.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey([u8; KEY_LEN]);

impl fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(if self.is_disabled() {
            "SigningKey(all zero: signing off)"
        } else {
            "SigningKey(<secret>)"
        })
    }
}

/// Why a key file's text is not a key. Never carries the text itself.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyFormatError {
    /// Not 64 characters (after one optional trailing newline).
    #[error(
        "expected {expected} hexadecimal characters (a 32-byte key) and an optional newline, \
         found {found} characters"
    )]
    Length {
        /// 64.
        expected: usize,
        /// What was found.
        found: usize,
    },
    /// A character that is not 0-9, a-f or A-F.
    #[error("character {position} is not a hexadecimal digit (0-9, a-f)")]
    NotHex {
        /// 1-based position.
        position: usize,
    },
}

impl SigningKey {
    /// The key as given (e.g. SETUP_SIGNING's `secret_key`).
    pub fn new(bytes: [u8; KEY_LEN]) -> Self {
        Self(bytes)
    }

    /// The all-zero key: signing off.
    pub fn disabled() -> Self {
        Self([0; KEY_LEN])
    }

    /// Parses a key file's text: 64 hexadecimal characters, one trailing newline (`\n` or
    /// `\r\n`) allowed.
    pub fn from_hex(text: &str) -> Result<Self, KeyFormatError> {
        let hex = text
            .strip_suffix("\r\n")
            .or_else(|| text.strip_suffix('\n'))
            .unwrap_or(text);
        if hex.len() != 2 * KEY_LEN || !hex.is_ascii() {
            return Err(KeyFormatError::Length {
                expected: 2 * KEY_LEN,
                found: hex.chars().count(),
            });
        }
        let digit = |i: usize| {
            char::from(hex.as_bytes()[i])
                .to_digit(16)
                .map(|d| d as u8)
                .ok_or(KeyFormatError::NotHex { position: i + 1 })
        };
        let mut bytes = [0u8; KEY_LEN];
        for (i, b) in bytes.iter_mut().enumerate() {
            *b = (digit(2 * i)? << 4) | digit(2 * i + 1)?;
        }
        Ok(Self(bytes))
    }

    /// The key file's text: 64 lowercase hexadecimal characters and a newline.
    pub fn to_hex_line(&self) -> String {
        let mut s: String = self.0.iter().map(|b| format!("{b:02x}")).collect();
        s.push('\n');
        s
    }

    /// `true` for the all-zero key, which means "signing off".
    pub fn is_disabled(&self) -> bool {
        self.0.iter().all(|&b| b == 0)
    }

    fn bytes(&self) -> &[u8; KEY_LEN] {
        &self.0
    }
}

/// Why a received frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// No signature (or a MAVLink 1 frame) on a message that must be signed.
    Unsigned,
    /// A signature that does not match the key.
    BadSignature,
    /// A correct signature with a timestamp already used in its stream, or too old for a new
    /// stream.
    Replay,
    /// A correct signature from a new stream while the stream table is full of live streams.
    StreamsFull,
}

/// What [`Signing::check`] decided about one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Hand it on; `authenticated`: it carried a correct, fresh signature.
    Accept {
        /// The frame was signed with the key and was not a replay.
        authenticated: bool,
    },
    /// Drop it and count the reason.
    Refuse(Refusal),
}

/// The vehicle's signing state: the key, the timestamp, the streams seen.
#[derive(Debug, Clone)]
pub struct Signing {
    key: Option<SigningKey>,
    /// The next timestamp we may use (every one we used or accepted is below it... or equal
    /// for an accepted one, see [`Signing::check`]).
    timestamp: u64,
    /// Last accepted timestamp per (link id, system id, component id).
    streams: HashMap<(u8, u8, u8), u64>,
    /// The value last handed out by [`Signing::persist_due`] (or loaded at start).
    persisted: u64,
}

impl Signing {
    /// Signing with `key` (`None` or the all-zero key: off), starting from the larger of the
    /// `persisted` timestamp and the wall clock `now`.
    pub fn new(key: Option<SigningKey>, persisted: u64, now: u64) -> Self {
        Self {
            key: key.filter(|k| !k.is_disabled()),
            timestamp: persisted.max(now),
            streams: HashMap::new(),
            persisted,
        }
    }

    /// `true` while a key is set: outgoing frames are signed and incoming ones checked.
    pub fn active(&self) -> bool {
        self.key.is_some()
    }

    /// The timestamp the next signed frame would carry at wall clock `now` (at least).
    pub fn timestamp(&self) -> u64 {
        self.timestamp
    }

    /// Sets a new key (SETUP_SIGNING, after [`setup_decision`] allowed it and the key file was
    /// written): the all-zero key turns signing off. The timestamp becomes at least
    /// `initial_timestamp`; the streams are forgotten (frames under the old key no longer
    /// verify anyway).
    pub fn set_key(&mut self, key: SigningKey, initial_timestamp: u64, now: u64) {
        self.key = Some(key).filter(|k| !k.is_disabled());
        self.timestamp = self.timestamp.max(initial_timestamp).max(now);
        self.streams.clear();
    }

    /// Decides about one received frame (`frame`: the whole frame, marker to signature, as
    /// the codec found it with a valid CRC) at wall clock `now`.
    pub fn check(&mut self, frame: &[u8], now: u64) -> Verdict {
        let Some(key) = &self.key else {
            return Verdict::Accept {
                authenticated: false,
            };
        };
        let allowed_unsigned = message_id(frame).is_some_and(|id| UNSIGNED_ALLOWED.contains(&id));
        let refuse = |r: Refusal| {
            if allowed_unsigned {
                Verdict::Accept {
                    authenticated: false,
                }
            } else {
                Verdict::Refuse(r)
            }
        };
        let Some(trailer) = Trailer::of(frame) else {
            return refuse(Refusal::Unsigned);
        };
        if signature(key, frame) != Some(trailer.signature) {
            return refuse(Refusal::BadSignature);
        }
        self.timestamp = self.timestamp.max(now);
        let stream = (trailer.link_id, frame[5], frame[6]);
        match self.streams.get(&stream) {
            Some(&last) if trailer.timestamp <= last => return refuse(Refusal::Replay),
            Some(_) => {}
            None => {
                if trailer.timestamp.saturating_add(NEW_STREAM_WINDOW) < self.timestamp {
                    return refuse(Refusal::Replay);
                }
                if self.streams.len() >= MAX_STREAMS && !self.forget_a_stale_stream() {
                    return refuse(Refusal::StreamsFull);
                }
            }
        }
        self.streams.insert(stream, trailer.timestamp);
        // A key holder's clock ahead of ours moves ours on (the C library does the same): our
        // frames must not look older than theirs to a third party.
        self.timestamp = self.timestamp.max(trailer.timestamp);
        Verdict::Accept {
            authenticated: true,
        }
    }

    /// Removes the stream with the oldest timestamp if it is beyond the new-stream window
    /// (its old frames would be refused as stale anyway); `false` if there is none.
    fn forget_a_stale_stream(&mut self) -> bool {
        let oldest = self
            .streams
            .iter()
            .min_by_key(|(_, t)| **t)
            .map(|(k, t)| (*k, *t));
        match oldest {
            Some((k, t)) if t.saturating_add(NEW_STREAM_WINDOW) < self.timestamp => {
                self.streams.remove(&k);
                true
            }
            _ => false,
        }
    }

    /// Signs `frame` (an unsigned MAVLink 2 frame as [`super::codec::encode`] writes it) for
    /// link `link_id` at wall clock `now`; returns it unchanged while signing is off, or if it
    /// is not an unsigned MAVLink 2 frame of a known message.
    pub fn sign(&mut self, mut frame: Vec<u8>, link_id: u8, now: u64) -> Vec<u8> {
        let Some(key) = &self.key else {
            return frame;
        };
        let Some(id) = message_id(&frame) else {
            return frame;
        };
        if frame[0] != STX_V2 || frame[2] & IFLAG_SIGNED != 0 {
            return frame;
        }
        let checksum_at = V2_HEADER_LEN + usize::from(frame[1]);
        if frame.len() != checksum_at + CHECKSUM_LEN {
            return frame;
        }
        // The flag is covered by the CRC: set it, then checksum again.
        frame[2] |= IFLAG_SIGNED;
        let crc = mavlink::calculate_crc(&frame[1..checksum_at], MavMessage::extra_crc(id));
        frame[checksum_at..].copy_from_slice(&crc.to_le_bytes());
        self.timestamp = self.timestamp.max(now);
        let ts = self.timestamp;
        self.timestamp += 1;
        frame.push(link_id);
        frame.extend_from_slice(&ts.to_le_bytes()[..TIMESTAMP_LEN]);
        frame.extend_from_slice(&[0; SIGNATURE_VALUE_LEN]);
        if let Some(sig) = signature(key, &frame) {
            let at = frame.len() - SIGNATURE_VALUE_LEN;
            frame[at..].copy_from_slice(&sig);
        }
        frame
    }

    /// The timestamp to write to the timestamp file now, if one is due: when the timestamp in
    /// use has come within half of [`PERSIST_MARGIN`] of the last value written (about every
    /// 30 s of wall time while signing). The value is [`PERSIST_MARGIN`] ahead, so a restart
    /// starts above every timestamp used before it. Call [`Self::persisted`] once written.
    pub fn persist_due(&self) -> Option<u64> {
        (self.active() && self.timestamp.saturating_add(PERSIST_MARGIN / 2) > self.persisted)
            .then(|| self.persist_value())
    }

    /// The value to persist now regardless of [`Self::persist_due`] (shutdown, key change).
    pub fn persist_value(&self) -> u64 {
        self.timestamp.saturating_add(PERSIST_MARGIN)
    }

    /// Records that `value` was written to the timestamp file.
    pub fn persisted(&mut self, value: u64) {
        self.persisted = self.persisted.max(value);
    }
}

/// What SETUP_SIGNING may do, given the state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetupDecision {
    /// Write the key file, then set the key.
    Apply,
    /// Refused; the reason for the operator's STATUSTEXT.
    Refuse(&'static str),
}

/// The SETUP_SIGNING rule: `active` signing is on; `authenticated` the message carried a
/// correct signature; `link_marked` it came on a link marked `signing-setup`; `have_file` a
/// `--signing-key` file was given to keep the key in.
pub fn setup_decision(
    active: bool,
    authenticated: bool,
    link_marked: bool,
    have_file: bool,
) -> SetupDecision {
    if !have_file {
        SetupDecision::Refuse("no --signing-key file to keep a key in")
    } else if active && !authenticated {
        SetupDecision::Refuse("signing is on: SETUP_SIGNING must be signed with the current key")
    } else if !active && !link_marked {
        SetupDecision::Refuse(
            "no key set: SETUP_SIGNING is accepted only on a link marked signing-setup",
        )
    } else {
        SetupDecision::Apply
    }
}

/// The message id of a MAVLink 1 or 2 frame (header only; `None` if too short).
fn message_id(frame: &[u8]) -> Option<u32> {
    match frame.first()? {
        0xFE => frame.get(5).map(|&id| u32::from(id)),
        &STX_V2 => {
            let b = frame.get(7..10)?;
            Some(u32::from_le_bytes([b[0], b[1], b[2], 0]))
        }
        _ => None,
    }
}

/// The signature trailer of a signed MAVLink 2 frame.
struct Trailer {
    link_id: u8,
    timestamp: u64,
    signature: [u8; SIGNATURE_VALUE_LEN],
}

impl Trailer {
    /// `None` for a MAVLink 1 frame, an unsigned MAVLink 2 frame, or a frame whose length does
    /// not fit its header.
    fn of(frame: &[u8]) -> Option<Self> {
        if *frame.first()? != STX_V2 || frame.get(2)? & IFLAG_SIGNED == 0 {
            return None;
        }
        let len = V2_HEADER_LEN + usize::from(frame[1]) + CHECKSUM_LEN + SIGNATURE_LEN;
        if frame.len() != len {
            return None;
        }
        let t = &frame[len - SIGNATURE_LEN..];
        let mut ts = [0u8; 8];
        ts[..TIMESTAMP_LEN].copy_from_slice(&t[1..1 + TIMESTAMP_LEN]);
        let mut signature = [0u8; SIGNATURE_VALUE_LEN];
        signature.copy_from_slice(&t[1 + TIMESTAMP_LEN..]);
        Some(Self {
            link_id: t[0],
            timestamp: u64::from_le_bytes(ts),
            signature,
        })
    }
}

/// The 48-bit signature of a signed MAVLink 2 frame under `key` (the crate computes it over
/// the frame's own link id and timestamp); `None` if the frame is not one.
fn signature(key: &SigningKey, frame: &[u8]) -> Option<[u8; SIGNATURE_VALUE_LEN]> {
    if frame.len() > MAX_FRAME_LEN || frame.first() != Some(&STX_V2) {
        return None;
    }
    let mut buf = [0u8; mavlink::consts::MAX_FRAME_SIZE];
    buf[..frame.len()].copy_from_slice(frame);
    let raw = MAVLinkV2MessageRaw::from_bytes_unparsed(buf);
    let mut out = [0u8; SIGNATURE_VALUE_LEN];
    raw.calculate_signature(key.bytes(), &mut out);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mav::codec::{self, Identity};
    use mavlink::dialects::ardupilotmega::{
        COMMAND_LONG_DATA, HEARTBEAT_DATA, MavCmd, MavMessage, RADIO_STATUS_DATA,
    };

    const T0: u64 = 37_200_000_000_000; // 2026, in 10 µs units since 2015

    fn key(b: u8) -> SigningKey {
        SigningKey::new([b; KEY_LEN])
    }

    fn command() -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            param1: 1.0,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    }

    /// A frame from a ground station (255/190) signed with `k` on link `link` at `ts`.
    fn signed(msg: &MavMessage, k: &SigningKey, link: u8, ts: u64) -> Vec<u8> {
        let plain = codec::encode(Identity::new(255, 190).unwrap(), 7, msg);
        let mut gcs = Signing::new(Some(k.clone()), 0, ts);
        gcs.sign(plain, link, ts)
    }

    fn plain(msg: &MavMessage) -> Vec<u8> {
        codec::encode(Identity::new(255, 190).unwrap(), 7, msg)
    }

    fn authenticated() -> Verdict {
        Verdict::Accept {
            authenticated: true,
        }
    }

    fn unauthenticated() -> Verdict {
        Verdict::Accept {
            authenticated: false,
        }
    }

    #[test]
    fn timestamps_count_10_us_since_2015() {
        assert_eq!(
            timestamp_from_unix(Duration::from_secs(EPOCH_2015_UNIX_S)),
            0
        );
        assert_eq!(
            timestamp_from_unix(Duration::from_secs(EPOCH_2015_UNIX_S + 1)),
            100_000
        );
        assert_eq!(
            timestamp_from_unix(Duration::from_micros(EPOCH_2015_UNIX_S * 1_000_000 + 25)),
            2
        );
        assert_eq!(
            timestamp_from_unix(Duration::from_secs(5)),
            0,
            "before 2015"
        );
    }

    #[test]
    fn key_text_round_trips_and_bad_text_is_named_without_echoing_it() {
        let k = SigningKey::new(core::array::from_fn(|i| i as u8 * 7));
        let line = k.to_hex_line();
        assert_eq!(line.len(), 65);
        assert_eq!(SigningKey::from_hex(&line).unwrap(), k);
        assert_eq!(SigningKey::from_hex(line.trim_end()).unwrap(), k);
        assert_eq!(
            SigningKey::from_hex(&line.to_uppercase()).unwrap(),
            k,
            "upper case hex is hex"
        );
        assert_eq!(
            SigningKey::from_hex("abc"),
            Err(KeyFormatError::Length {
                expected: 64,
                found: 3
            })
        );
        let mut bad = line.clone();
        bad.replace_range(9..10, "g");
        assert_eq!(
            SigningKey::from_hex(&bad),
            Err(KeyFormatError::NotHex { position: 10 })
        );
        let shown = format!("{k:?} {}", SigningKey::from_hex(&bad).unwrap_err());
        assert!(!shown.contains(&line[..16]), "{shown}");
    }

    #[test]
    fn off_accepts_everything_and_signs_nothing() {
        let mut s = Signing::new(None, 0, T0);
        assert!(!s.active());
        assert_eq!(s.check(&plain(&command()), T0), unauthenticated());
        let f = plain(&command());
        assert_eq!(s.sign(f.clone(), 0, T0), f);
        let mut zero = Signing::new(Some(SigningKey::disabled()), 0, T0);
        assert!(!zero.active(), "the all-zero key is signing off");
        assert_eq!(zero.sign(f.clone(), 0, T0), f);
    }

    #[test]
    fn signed_with_the_key_is_accepted_and_parses_as_a_signed_frame() {
        let k = key(0x42);
        let mut vehicle = Signing::new(Some(k.clone()), 0, T0);
        let frame = signed(&command(), &k, 3, T0 + 10);
        let parsed: Vec<_> = codec::frames(&frame).collect();
        assert!(
            matches!(&parsed[..], [Ok(f)] if f.signed && f.bytes == frame),
            "{parsed:?}"
        );
        assert_eq!(vehicle.check(&frame, T0), authenticated());
    }

    #[test]
    fn unsigned_and_wrong_key_are_refused_but_heartbeat_and_radio_status_pass() {
        let k = key(0x42);
        let mut vehicle = Signing::new(Some(k.clone()), 0, T0);
        assert_eq!(
            vehicle.check(&plain(&command()), T0),
            Verdict::Refuse(Refusal::Unsigned)
        );
        assert_eq!(
            vehicle.check(&signed(&command(), &key(0x43), 0, T0), T0),
            Verdict::Refuse(Refusal::BadSignature)
        );
        // A flipped payload bit with the CRC fixed up: the signature no longer matches.
        let mut tampered = signed(&command(), &k, 0, T0 + 1);
        tampered[V2_HEADER_LEN] ^= 1;
        assert_eq!(
            vehicle.check(&tampered, T0),
            Verdict::Refuse(Refusal::BadSignature)
        );
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        let radio = MavMessage::RADIO_STATUS(RADIO_STATUS_DATA::default());
        assert_eq!(vehicle.check(&plain(&hb), T0), unauthenticated());
        assert_eq!(vehicle.check(&plain(&radio), T0), unauthenticated());
        assert_eq!(
            vehicle.check(&signed(&hb, &key(9), 0, T0), T0),
            unauthenticated(),
            "a heartbeat under another key is let through, but does not authenticate"
        );
        // MAVLink 1 cannot be signed.
        let mut v1 = mavlink::MAVLinkV1MessageRaw::new();
        v1.serialize_message(Identity::new(255, 190).unwrap().header(0), &command());
        assert_eq!(
            vehicle.check(v1.raw_bytes(), T0),
            Verdict::Refuse(Refusal::Unsigned)
        );
    }

    #[test]
    fn a_replayed_frame_and_an_older_one_of_the_same_stream_are_refused() {
        let k = key(1);
        let mut vehicle = Signing::new(Some(k.clone()), 0, T0);
        let first = signed(&command(), &k, 0, T0 + 100);
        assert_eq!(vehicle.check(&first, T0), authenticated());
        assert_eq!(
            vehicle.check(&first, T0),
            Verdict::Refuse(Refusal::Replay),
            "the same frame again"
        );
        assert_eq!(
            vehicle.check(&signed(&command(), &k, 0, T0 + 99), T0),
            Verdict::Refuse(Refusal::Replay),
            "older than the last of its stream"
        );
        assert_eq!(
            vehicle.check(&signed(&command(), &k, 0, T0 + 101), T0),
            authenticated()
        );
        // Another link id is another stream: its own history.
        assert_eq!(
            vehicle.check(&signed(&command(), &k, 1, T0 + 50), T0),
            authenticated()
        );
    }

    #[test]
    fn a_new_stream_more_than_a_minute_old_is_refused() {
        let k = key(1);
        let mut vehicle = Signing::new(Some(k.clone()), 0, T0);
        let stale = T0 - NEW_STREAM_WINDOW - 1;
        assert_eq!(
            vehicle.check(&signed(&command(), &k, 0, stale), T0),
            Verdict::Refuse(Refusal::Replay)
        );
        assert_eq!(
            vehicle.check(&signed(&command(), &k, 0, T0 - NEW_STREAM_WINDOW + 1), T0),
            authenticated()
        );
    }

    #[test]
    fn outgoing_timestamps_strictly_increase_never_go_back_and_follow_accepted_ones() {
        let k = key(5);
        // Persisted ahead of a wall clock that went back: the persisted value wins.
        let mut vehicle = Signing::new(Some(k.clone()), T0 + 1000, T0);
        let ts_of = |f: &[u8]| Trailer::of(f).unwrap().timestamp;
        let a = vehicle.sign(plain(&command()), 0, T0);
        let b = vehicle.sign(plain(&command()), 0, T0);
        let c = vehicle.sign(plain(&command()), 0, T0 - 5000);
        assert_eq!(ts_of(&a), T0 + 1000);
        assert!(ts_of(&a) < ts_of(&b) && ts_of(&b) < ts_of(&c));
        // A key holder ahead of us moves us on.
        let ahead = T0 + 10 * UNITS_PER_S;
        assert_eq!(
            vehicle.check(&signed(&command(), &k, 0, ahead), T0),
            authenticated()
        );
        assert!(ts_of(&vehicle.sign(plain(&command()), 0, T0)) >= ahead);
        // What we sign, a ground station with the key accepts.
        let mut gcs = Signing::new(Some(k), 0, T0);
        assert_eq!(
            gcs.check(&vehicle.sign(plain(&command()), 2, T0), T0),
            authenticated()
        );
    }

    #[test]
    fn persisting_is_periodic_and_ahead_of_every_timestamp_used() {
        let k = key(5);
        let mut vehicle = Signing::new(Some(k), 0, T0);
        let first = vehicle.persist_due().expect("nothing persisted yet");
        assert_eq!(first, T0 + PERSIST_MARGIN);
        vehicle.persisted(first);
        assert_eq!(vehicle.persist_due(), None, "not on every frame");
        for _ in 0..1000 {
            vehicle.sign(plain(&command()), 0, T0 + UNITS_PER_S);
        }
        assert_eq!(vehicle.persist_due(), None);
        // 31 s later the persisted value is less than half a margin ahead: write again.
        vehicle.sign(plain(&command()), 0, T0 + 31 * UNITS_PER_S);
        let next = vehicle.persist_due().expect("due after 31 s");
        assert!(next > vehicle.timestamp() && next > first);
        // A restart from the persisted value starts above everything sent.
        let restarted = Signing::new(Some(key(5)), next, T0);
        assert!(restarted.timestamp() > vehicle.timestamp());
        assert_eq!(
            Signing::new(None, 0, T0).persist_due(),
            None,
            "nothing to persist while off"
        );
    }

    #[test]
    fn a_new_key_replaces_the_old_and_the_zero_key_turns_signing_off() {
        let mut vehicle = Signing::new(None, 0, T0);
        vehicle.set_key(key(7), T0 + 500, T0);
        assert!(vehicle.active());
        assert!(
            vehicle.timestamp() >= T0 + 500,
            "initial_timestamp honoured"
        );
        assert_eq!(
            vehicle.check(&signed(&command(), &key(7), 0, T0 + 600), T0),
            authenticated()
        );
        vehicle.set_key(key(8), 0, T0);
        assert_eq!(
            vehicle.check(&signed(&command(), &key(7), 0, T0 + 700), T0),
            Verdict::Refuse(Refusal::BadSignature),
            "the old key no longer works"
        );
        vehicle.set_key(SigningKey::disabled(), 0, T0);
        assert!(!vehicle.active());
        assert_eq!(vehicle.check(&plain(&command()), T0), unauthenticated());
    }

    #[test]
    fn the_stream_table_is_bounded_and_forgets_only_stale_streams() {
        let k = key(3);
        let mut vehicle = Signing::new(Some(k.clone()), 0, T0);
        let from = |sys: u8, ts: u64| {
            let f = codec::encode(Identity::new(sys, 190).unwrap(), 0, &command());
            Signing::new(Some(k.clone()), 0, ts).sign(f, 0, ts)
        };
        for sys in 1..=MAX_STREAMS as u8 {
            assert_eq!(vehicle.check(&from(sys, T0), T0), authenticated());
        }
        assert_eq!(
            vehicle.check(&from(200, T0 + 1), T0),
            Verdict::Refuse(Refusal::StreamsFull),
            "every stream is live"
        );
        // Two minutes on, the old streams are stale: a new one takes a place.
        let later = T0 + 2 * NEW_STREAM_WINDOW;
        assert_eq!(vehicle.check(&from(200, later), later), authenticated());
    }

    proptest::proptest! {
        /// Whatever the bytes (the link passes only frames the codec accepted, but the check
        /// must not trust that), checking and signing never panic, and a frame with any byte
        /// of its signed part changed is never authenticated.
        #[test]
        fn check_and_sign_never_panic_and_tampering_never_authenticates(
            bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..300),
            at in 0usize..1000,
            flip in 1u8..=255,
        ) {
            let k = key(0x11);
            let mut vehicle = Signing::new(Some(k.clone()), 0, T0);
            let _ = vehicle.check(&bytes, T0);
            let _ = vehicle.sign(bytes.clone(), 0, T0);
            let mut frame = signed(&command(), &k, 0, T0 + 5);
            let at = at % (frame.len() - SIGNATURE_VALUE_LEN);
            frame[at] ^= flip;
            proptest::prop_assert_ne!(vehicle.check(&frame, T0), authenticated());
        }
    }

    #[test]
    fn setup_rule() {
        use SetupDecision::*;
        assert_eq!(setup_decision(false, false, true, true), Apply);
        assert_eq!(setup_decision(true, true, false, true), Apply);
        assert!(
            matches!(setup_decision(false, false, false, true), Refuse(r) if r.contains("signing-setup"))
        );
        assert!(
            matches!(setup_decision(true, false, true, true), Refuse(r) if r.contains("signed"))
        );
        assert!(
            matches!(setup_decision(false, false, true, false), Refuse(r) if r.contains("--signing-key"))
        );
    }
}
