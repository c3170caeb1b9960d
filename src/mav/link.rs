//! The async MAVLink link: one endpoint socket, its peers, its counters, its tlog.
//!
//! Owns the socket I/O around the pure parts: [`super::endpoint`] says where to send,
//! [`super::codec`] turns bytes into frames and back, [`super::tlog`] records both directions.
//!
//! All methods take `&self`, so one `Arc<MavLink>` can serve a receive task and a telemetry
//! task at once. [`MavLink::recv`] is cancel-safe (a datagram is queued in the same poll that
//! reads it), so it can sit in a `tokio::select!` next to timers. Receive problems that are not
//! fatal (garbage, bad CRCs, unknown ids, ICMP "port unreachable" from a closed ground
//! station) are counted in [`LinkStats`] and logged, never returned: `recv` only returns a
//! message or a fatal error.
//!
//! Signing ([`super::signing`]): a link opened with [`LinkConfig::signing`] checks every
//! received frame with the shared [`Signing`] state before it is queued (refused frames are
//! counted per reason and never reach the vehicle, the tlog or the peer table) and signs every
//! frame it sends. The tlog holds what was accepted and sent, never SETUP_SIGNING (it carries
//! the key in clear).
//!
//! `udpout` links answer only their remote: a datagram from any other source is dropped whole
//! and counted in [`LinkStats::foreign_source`].
//!
//! Stream links (`tcpin`, `tcpout`, `serial`: [`super::stream`]) carry the same frames in a
//! byte stream: one [`StreamDecoder`] per connection keeps a frame cut across reads. Their peers
//! are their open connections (a connected TCP client gets telemetry before it says anything; a
//! serial device is one peer, [`super::stream::SERIAL_PEER`]). A connection coming or going is
//! an operator notice ([`MavLink::take_notices`]), never an error: the link reconnects by
//! itself.

use std::collections::VecDeque;
use std::io;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, SystemTime};

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};
use tokio::net::UdpSocket;
use tokio::time::Instant;

use super::codec::{
    self, CodecError, Frame, Identity, Inbound, RawCommandAck, Severity, StreamDecoder, encode,
    encode_command_ack,
};
use super::endpoint::{DEFAULT_PEER_TIMEOUT, Endpoint, MAX_PEERS, PeerTable};
use super::signing::{self, Refusal, SETUP_SIGNING_ID, Signing, Verdict};
use super::stream::{StreamEvent, StreamIo};
use super::tlog::{TlogError, TlogWriter};

/// The vehicle's one signing state, shared by its ground links.
pub type SharedSigning = Arc<Mutex<Signing>>;

/// The signing timestamp of the wall clock now.
pub fn signing_now() -> u64 {
    signing::timestamp_from_unix(
        SystemTime::now()
            .duration_since(SystemTime::UNIX_EPOCH)
            .unwrap_or_default(),
    )
}

/// Receive buffer size: the largest UDP payload, so no datagram is ever cut short.
const RECV_BUFFER_LEN: usize = 65_536;

/// Linux's errno for "message too long".
const EMSGSIZE: i32 = 90;

/// How often buffered tlog records are flushed to the OS at most. A crash loses at most this
/// much log; a flush per datagram would be one syscall per telemetry message.
const TLOG_FLUSH_INTERVAL: Duration = Duration::from_secs(1);

/// How a link is set up.
#[derive(Debug, Clone)]
pub struct LinkConfig {
    /// Our system and component id on every frame we send.
    pub identity: Identity,
    /// Silence after which a `udpin` peer stops receiving broadcasts.
    pub peer_timeout: Duration,
    /// Record every frame received and sent to this `.tlog` file.
    pub tlog: Option<PathBuf>,
    /// Check received frames and sign sent ones with this state (`None`: no signing at all,
    /// as on the simulator link).
    pub signing: Option<SharedSigning>,
    /// The link id in the signature of the frames this link sends.
    pub signing_link_id: u8,
    /// Stamp the tlog with this flight clock (µs of flight time, [`FLIGHT_CLOCK_UNSET`]
    /// before the first sample) added to the wall time the link opened, instead of the wall
    /// clock (see [`TlogClock`]).
    pub tlog_flight_clock: Option<TlogClock>,
}

/// The flight clock a tlog can be stamped with: µs of flight time, shared by the vehicle
/// loop (which sets it at every adopted sensor sample) and the link (which reads it).
pub type TlogClock = Arc<std::sync::atomic::AtomicU64>;

/// [`TlogClock`] before the first sensor sample: the tlog stamps the link's opening time.
pub const FLIGHT_CLOCK_UNSET: u64 = u64::MAX;

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            identity: Identity::DEFAULT,
            peer_timeout: DEFAULT_PEER_TIMEOUT,
            tlog: None,
            signing: None,
            signing_link_id: 0,
            tlog_flight_clock: None,
        }
    }
}

/// One message received.
#[derive(Debug, Clone, PartialEq)]
pub struct Received {
    /// Where it came from: pass this to [`MavLink::send_to`] to answer.
    pub peer: SocketAddr,
    /// Sender ids and sequence number.
    pub header: MavHeader,
    /// MAVLink 1 or 2.
    pub version: MavlinkVersion,
    /// `true` if it carried a MAVLink 2 signature (verified only if `authenticated`).
    pub signed: bool,
    /// Signing is on and the frame carried a correct, fresh signature.
    pub authenticated: bool,
    /// The message, or a command the dialect cannot represent.
    pub message: Inbound,
}

/// Counters of one link. Every received byte ends up in exactly one of `frames_in` (as part of
/// a frame) or `bytes_skipped`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Datagrams received.
    pub datagrams_in: u64,
    /// Valid frames received (MAVLink 1 and 2).
    pub frames_in: u64,
    /// Of those, MAVLink 1 frames.
    pub frames_in_v1: u64,
    /// Of those, frames with a signature trailer (checked only while signing is on).
    pub frames_in_signed: u64,
    /// Frames accepted with a correct signature (signing on).
    pub frames_in_authenticated: u64,
    /// Signing on: frames dropped for having no signature (MAVLink 1 included).
    pub unsigned: u64,
    /// Signing on: frames dropped for a signature that does not match the key.
    pub bad_signature: u64,
    /// Signing on: frames dropped as replays (an old timestamp).
    pub replay: u64,
    /// Signing on: correctly signed frames of a new stream dropped while the stream table was
    /// full.
    pub signing_streams_full: u64,
    /// `udpout`: datagrams dropped because they came from another address than the remote.
    pub foreign_source: u64,
    /// Received bytes that were not part of a valid frame.
    pub bytes_skipped: u64,
    /// Runs of bytes without a frame marker.
    pub no_frame: u64,
    /// Frames cut short by the end of the datagram.
    pub truncated: u64,
    /// MAVLink 2 frames with flags we do not support.
    pub unsupported_flags: u64,
    /// Frames with a message id not in the dialect.
    pub unknown_message: u64,
    /// Frames whose checksum did not match.
    pub bad_crc: u64,
    /// Frames whose payload the dialect rejected.
    pub malformed: u64,
    /// Receive errors from the socket that were not fatal.
    pub recv_errors: u64,
    /// Frames sent.
    pub frames_out: u64,
    /// Sends that failed.
    pub send_errors: u64,
}

impl LinkStats {
    fn count(&mut self, err: &CodecError) {
        let counter = match err {
            CodecError::NoFrame { .. } => &mut self.no_frame,
            CodecError::Truncated { .. } => &mut self.truncated,
            CodecError::UnsupportedFlags { .. } => &mut self.unsupported_flags,
            CodecError::UnknownMessage { .. } => &mut self.unknown_message,
            CodecError::BadCrc { .. } => &mut self.bad_crc,
            CodecError::Malformed { .. } => &mut self.malformed,
        };
        *counter += 1;
    }

    fn count_refusal(&mut self, refusal: Refusal) {
        let counter = match refusal {
            Refusal::Unsigned => &mut self.unsigned,
            Refusal::BadSignature => &mut self.bad_signature,
            Refusal::Replay => &mut self.replay,
            Refusal::StreamsFull => &mut self.signing_streams_full,
        };
        *counter += 1;
    }
}

/// What can go wrong on a link.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The endpoint's socket could not be bound (or its host resolved).
    #[error("cannot open MAVLink endpoint {endpoint}")]
    Bind {
        /// The endpoint.
        endpoint: Endpoint,
        /// The OS error.
        source: io::Error,
    },
    /// Reading the socket failed.
    #[error("MAVLink receive failed on {local}")]
    Recv {
        /// Our local address.
        local: SocketAddr,
        /// The OS error.
        source: io::Error,
    },
    /// Sending to a peer failed.
    #[error("MAVLink send to {peer} failed")]
    Send {
        /// The destination.
        peer: SocketAddr,
        /// The OS error.
        source: io::Error,
    },
    /// The tlog could not be created or written.
    #[error(transparent)]
    Tlog(#[from] TlogError),
    /// A stream link's background task ended (it never does while the link is open).
    #[error("MAVLink stream link {endpoint} stopped")]
    StreamStopped {
        /// The endpoint.
        endpoint: Endpoint,
    },
}

impl LinkError {
    /// How serious this error is; see [`classify_io`].
    pub fn severity(&self) -> Severity {
        match self {
            LinkError::Bind { .. } | LinkError::Tlog(_) | LinkError::StreamStopped { .. } => {
                Severity::Fatal
            }
            LinkError::Recv { source, .. } | LinkError::Send { source, .. } => classify_io(source),
        }
    }
}

/// Classifies a socket error. On UDP most errors concern one datagram or one peer, not the
/// socket (and on a stream link one connection): an ICMP "port unreachable" from a ground station that closed shows up as
/// `ConnectionRefused` on the next call, a route flap as `NetworkUnreachable`, a full send
/// buffer as `WouldBlock`. Anything else (a closed descriptor, no permission) is fatal.
pub fn classify_io(err: &io::Error) -> Severity {
    use io::ErrorKind::*;
    match err.kind() {
        Interrupted | WouldBlock | TimedOut => Severity::Transient,
        ConnectionRefused | ConnectionReset | ConnectionAborted | HostUnreachable
        | NetworkUnreachable | NetworkDown | AddrNotAvailable => Severity::Transient,
        // A stream link's connection that went, or whose queue is full: that peer only.
        NotConnected | BrokenPipe => Severity::Transient,
        // One datagram too large for the path (EMSGSIZE has no ErrorKind).
        _ if err.raw_os_error() == Some(EMSGSIZE) => Severity::Transient,
        _ => Severity::Fatal,
    }
}

struct State {
    peers: PeerTable,
    /// Frames received but not yet returned by `recv`.
    pending: VecDeque<Received>,
    stats: LinkStats,
    tlog: Option<TlogWriter<std::io::BufWriter<std::fs::File>>>,
    last_tlog_flush: Instant,
    /// Sequence for the fixed `udpout` remote and for destinations not in the peer table.
    fallback_sequence: u8,
    /// The first tlog write error, reported once by the next `recv`/`send`.
    tlog_error: Option<TlogError>,
    /// Stream links: the frame decoder of each connection.
    decoders: std::collections::HashMap<SocketAddr, StreamDecoder>,
    /// Stream links: the outgoing sequence of each connection.
    stream_sequences: std::collections::HashMap<SocketAddr, u8>,
    /// Connections that came or went, for the operator (taken by [`MavLink::take_notices`]).
    notices: Vec<LinkNotice>,
}

/// A connection of a stream link that came or went.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LinkNotice {
    /// `true` when it came up, `false` when it went or failed.
    pub up: bool,
    /// What happened, for the operator.
    pub text: String,
}

/// How a link moves bytes.
enum Io {
    /// `udpin` / `udpout`: one socket, one datagram per send.
    Udp(UdpSocket),
    /// `tcpin` / `tcpout` / `serial`.
    Stream(StreamIo),
}

/// A MAVLink link over one UDP socket or one byte-stream transport.
pub struct MavLink {
    io: Io,
    local: SocketAddr,
    endpoint: Endpoint,
    /// `Some` for `udpout`: broadcasts go here, heard or not.
    remote: Option<SocketAddr>,
    identity: Identity,
    signing: Option<SharedSigning>,
    signing_link_id: u8,
    /// For the operator, from binding (a `udpout` socket on every interface).
    warning: Option<String>,
    /// The tlog's flight clock, if it is stamped with flight time, and the wall time it
    /// counts from.
    tlog_flight_clock: Option<(TlogClock, SystemTime)>,
    state: Mutex<State>,
}

impl std::fmt::Debug for MavLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MavLink")
            .field("endpoint", &self.endpoint)
            .field("local", &self.local)
            .field("remote", &self.remote)
            .field("identity", &self.identity)
            .finish_non_exhaustive()
    }
}

impl MavLink {
    /// Binds the endpoint's socket (or starts its stream transport) and opens the tlog, if any.
    pub async fn open(endpoint: &Endpoint, config: LinkConfig) -> Result<Self, LinkError> {
        let bind_error = |source| LinkError::Bind {
            endpoint: endpoint.clone(),
            source,
        };
        let (io, local, remote, warning) = match endpoint {
            Endpoint::UdpIn { .. } | Endpoint::UdpOut { .. } => {
                let bound = endpoint.bind().await.map_err(bind_error)?;
                let local = bound.socket.local_addr().map_err(bind_error)?;
                (Io::Udp(bound.socket), local, bound.remote, bound.warning)
            }
            Endpoint::TcpIn { host, port, .. } => {
                let s = StreamIo::tcp_in(host, *port).await.map_err(bind_error)?;
                let local = s.local_addr();
                (Io::Stream(s), local, None, None)
            }
            Endpoint::TcpOut { host, port, .. } => {
                let s = StreamIo::tcp_out(host, *port);
                (Io::Stream(s), super::stream::SERIAL_PEER, None, None)
            }
            Endpoint::Serial { device, baud, .. } => {
                let s = StreamIo::serial(device, *baud);
                (Io::Stream(s), super::stream::SERIAL_PEER, None, None)
            }
        };
        let tlog = config.tlog.as_ref().map(TlogWriter::create).transpose()?;
        tracing::info!(%endpoint, %local, ?remote, "MAVLink link open");
        if let Some(w) = &warning {
            tracing::warn!("{w}");
        }
        Ok(Self {
            io,
            local,
            endpoint: endpoint.clone(),
            remote,
            identity: config.identity,
            signing: config.signing,
            signing_link_id: config.signing_link_id,
            warning,
            tlog_flight_clock: config.tlog_flight_clock.map(|c| (c, SystemTime::now())),
            state: Mutex::new(State {
                peers: PeerTable::new(config.peer_timeout, MAX_PEERS),
                pending: VecDeque::new(),
                stats: LinkStats::default(),
                tlog,
                last_tlog_flush: Instant::now(),
                fallback_sequence: 0,
                tlog_error: None,
                decoders: Default::default(),
                stream_sequences: Default::default(),
                notices: Vec::new(),
            }),
        })
    }

    /// The time a tlog record is stamped with: the wall clock, or (flight clock) the link's
    /// opening time plus the flight time.
    fn tlog_time(&self) -> SystemTime {
        match &self.tlog_flight_clock {
            None => SystemTime::now(),
            Some((clock, opened)) => match clock.load(std::sync::atomic::Ordering::Relaxed) {
                FLIGHT_CLOCK_UNSET => *opened,
                us => *opened + Duration::from_micros(us),
            },
        }
    }

    /// Connections of a stream link that came or went since the last call (empty for UDP).
    pub fn take_notices(&self) -> Vec<LinkNotice> {
        std::mem::take(&mut self.lock().notices)
    }

    /// The bound local address (the real port when the endpoint said port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// The endpoint this link was opened on.
    pub fn endpoint(&self) -> &Endpoint {
        &self.endpoint
    }

    /// Our ids on the wire.
    pub fn identity(&self) -> Identity {
        self.identity
    }

    /// A problem with how the link was opened that the operator should hear of (a `udpout`
    /// socket bound to every interface).
    pub fn warning(&self) -> Option<&str> {
        self.warning.as_deref()
    }

    /// Peers heard within the peer timeout, in the order first heard (UDP); the open
    /// connections (stream links).
    pub fn peers(&self) -> Vec<SocketAddr> {
        match &self.io {
            Io::Udp(_) => self.lock().peers.live(Instant::now()),
            Io::Stream(s) => s.connected(),
        }
    }

    /// Where [`broadcast`](Self::broadcast) sends now: the fixed remote for `udpout`, every
    /// live peer for `udpin`.
    pub fn broadcast_targets(&self) -> Vec<SocketAddr> {
        match self.remote {
            Some(remote) => vec![remote],
            None => self.peers(),
        }
    }

    /// A snapshot of the counters.
    pub fn stats(&self) -> LinkStats {
        self.lock().stats
    }

    /// Receives the next message. Cancel-safe. Returns an error only when the socket fails in a
    /// way classified [`Severity::Fatal`] or the tlog cannot be written.
    pub async fn recv(&self) -> Result<Received, LinkError> {
        // Allocated only when the queue is empty and the socket must be read; never zeroed:
        // `recv_buf_from` writes into its spare capacity (a 64 KiB memset per datagram was
        // 4 % of the autopilot's time in lockstep, docs/performance.md "Lockstep").
        let mut buf: Vec<u8> = Vec::new();
        loop {
            {
                let mut state = self.lock();
                if let Some(err) = state.tlog_error.take() {
                    return Err(err.into());
                }
                if let Some(received) = state.pending.pop_front() {
                    return Ok(received);
                }
            }
            let socket = match &self.io {
                Io::Udp(socket) => socket,
                Io::Stream(s) => {
                    match s.next().await {
                        Some(event) => self.on_stream_event(event),
                        None => {
                            return Err(LinkError::StreamStopped {
                                endpoint: self.endpoint.clone(),
                            });
                        }
                    }
                    continue;
                }
            };
            if buf.capacity() < RECV_BUFFER_LEN {
                buf = Vec::with_capacity(RECV_BUFFER_LEN);
            }
            buf.clear();
            match socket.recv_buf_from(&mut buf).await {
                Ok((n, peer)) => self.ingest(&buf[..n], peer),
                Err(source) => {
                    let err = LinkError::Recv {
                        local: self.local,
                        source,
                    };
                    if err.severity() == Severity::Fatal {
                        return Err(err);
                    }
                    tracing::debug!(error = %err, "MAVLink receive error, continuing");
                    self.lock().stats.recv_errors += 1;
                }
            }
        }
    }

    /// The next message already received and queued, without touching the socket: the rest
    /// of a datagram that [`Self::recv`] returned the first message of (a simulator set is
    /// one datagram of several frames, handled in one pass of the event loop).
    pub fn try_pending(&self) -> Option<Received> {
        self.lock().pending.pop_front()
    }

    /// One event of a stream link: bytes through the connection's decoder into the pending
    /// queue, a connection's coming or going into the notices. Synchronous, as `ingest`.
    fn on_stream_event(&self, event: StreamEvent) {
        match event {
            StreamEvent::Data { peer, bytes } => {
                let (items, consumed) = {
                    let mut state = self.lock();
                    state.stats.datagrams_in += 1;
                    state.decoders.entry(peer).or_default().push(&bytes)
                };
                self.ingest_frames(items, consumed, peer, false);
            }
            StreamEvent::Up { peer, text } => {
                tracing::info!(endpoint = %self.endpoint, "{text}");
                let mut state = self.lock();
                state.decoders.insert(peer, StreamDecoder::default());
                state.stream_sequences.insert(peer, 0);
                state.notices.push(LinkNotice { up: true, text });
            }
            StreamEvent::Closed { peer, text } | StreamEvent::Down { peer, text } => {
                tracing::warn!(endpoint = %self.endpoint, "{text}");
                let mut state = self.lock();
                // A frame cut by the disconnection is gone with it.
                if let Some(d) = state.decoders.remove(&peer) {
                    state.stats.bytes_skipped += d.pending_len() as u64;
                }
                state.stream_sequences.remove(&peer);
                state.notices.push(LinkNotice { up: false, text });
            }
        }
    }

    /// Decodes one datagram into the pending queue. Synchronous: no await between the socket
    /// read and the queue, which is what makes `recv` cancel-safe.
    fn ingest(&self, datagram: &[u8], peer: SocketAddr) {
        {
            let mut state = self.lock();
            state.stats.datagrams_in += 1;
            if self.remote.is_some_and(|remote| remote != peer) {
                // udpout answers its remote only: not parsed, not a peer, not logged.
                state.stats.foreign_source += 1;
                state.stats.bytes_skipped += datagram.len() as u64;
                tracing::debug!(%peer, remote = ?self.remote, "datagram from a foreign source dropped");
                return;
            }
        }
        self.ingest_frames(codec::frames(datagram), datagram.len(), peer, true);
    }

    /// The frames (and rejected runs) of `len` received bytes from `peer` into the pending
    /// queue, through signing, the counters, the tlog and (`udp`) the peer table.
    fn ingest_frames(
        &self,
        items: impl IntoIterator<Item = Result<Frame, CodecError>>,
        len: usize,
        peer: SocketAddr,
        udp: bool,
    ) {
        let now = Instant::now();
        let wall = self.tlog_time();
        let mut state = self.lock();
        let state = &mut *state;
        let mut signing = self
            .signing
            .as_ref()
            .map(|s| s.lock().unwrap_or_else(|e| e.into_inner()));
        let signing_now = signing.as_ref().map_or(0, |_| signing_now());
        let signing_on = signing.as_ref().is_some_and(|s| s.active());
        let mut in_frames = 0usize;
        let mut accepted = 0usize;
        let mut talked = false;
        let mut authenticated_any = false;
        for item in items {
            match item {
                Ok(frame) => {
                    in_frames += frame.bytes.len();
                    state.stats.frames_in += 1;
                    if frame.version == MavlinkVersion::V1 {
                        state.stats.frames_in_v1 += 1;
                    }
                    if frame.signed {
                        state.stats.frames_in_signed += 1;
                    }
                    let verdict = match signing.as_mut() {
                        Some(s) => s.check(&frame.bytes, signing_now),
                        None => Verdict::Accept {
                            authenticated: false,
                        },
                    };
                    let authenticated = match verdict {
                        Verdict::Accept { authenticated } => authenticated,
                        Verdict::Refuse(refusal) => {
                            state.stats.count_refusal(refusal);
                            tracing::debug!(
                                %peer, ?refusal, id = frame.message.message_id(),
                                "MAVLink frame refused by signing"
                            );
                            continue;
                        }
                    };
                    accepted += 1;
                    authenticated_any |= authenticated;
                    if authenticated {
                        state.stats.frames_in_authenticated += 1;
                    }
                    // With signing on only a key holder "talks" (an unsigned RADIO_STATUS is
                    // let through but must not rank its sender above heartbeat-only peers).
                    talked |= !matches!(frame.message, Inbound::Message(MavMessage::HEARTBEAT(_)))
                        && (authenticated || !signing_on);
                    // SETUP_SIGNING carries the key in clear: never in the log.
                    if frame.message.message_id() != SETUP_SIGNING_ID
                        && let Some(tlog) = state.tlog.as_mut()
                        && let Err(e) = tlog.write_frame(wall, &frame.bytes)
                    {
                        state.tlog_error.get_or_insert(e);
                    }
                    state.pending.push_back(Received {
                        peer,
                        header: frame.header,
                        version: frame.version,
                        signed: frame.signed,
                        authenticated,
                        message: frame.message,
                    });
                }
                Err(err) => {
                    state.stats.count(&err);
                    // Per frame at debug only: a flood would be a log line per frame; the
                    // vehicle reports the counts, rate-limited ([`super::refusals`]).
                    tracing::debug!(
                        %peer, error = %err, severity = ?codec::classify(&err),
                        "MAVLink frame dropped"
                    );
                }
            }
        }
        drop(signing);
        state.stats.bytes_skipped += len.saturating_sub(in_frames) as u64;
        // Only a sender of accepted MAVLink becomes a peer: a port scanner, or a stranger
        // without the key once signing is on, gets no telemetry (unsigned heartbeats are
        // accepted, see `super::signing`). A stream link's peers are its connections.
        if udp {
            if accepted > 0 && state.peers.heard(peer, now, talked, authenticated_any) {
                tracing::info!(%peer, local = %self.local, "new MAVLink peer");
            }
            for gone in state.peers.expire(now) {
                tracing::info!(peer = %gone, "MAVLink peer timed out");
            }
        }
        Self::maybe_flush_tlog(state, now);
    }

    /// Sends `msg` to `peer` as MAVLink 2 with our identity and the peer's own sequence.
    pub async fn send_to(&self, peer: SocketAddr, msg: &MavMessage) -> Result<(), LinkError> {
        let bytes = self.prepare(peer, |seq| encode(self.identity, seq, msg))?;
        tracing::trace!(%peer, msg = msg.message_name(), "MAVLink send");
        self.transmit(peer, &bytes).await
    }

    /// Sends a `COMMAND_ACK` with a raw command id (for commands the dialect lacks) to `peer`.
    pub async fn send_command_ack(
        &self,
        peer: SocketAddr,
        ack: &RawCommandAck,
    ) -> Result<(), LinkError> {
        let bytes = self.prepare(peer, |seq| encode_command_ack(self.identity, seq, ack))?;
        self.transmit(peer, &bytes).await
    }

    /// Sends `msg` to every [broadcast target](Self::broadcast_targets). Per-peer failures that
    /// are not fatal are counted and logged; returns how many sends succeeded.
    pub async fn broadcast(&self, msg: &MavMessage) -> Result<usize, LinkError> {
        let mut sent = 0;
        for peer in self.broadcast_targets() {
            match self.send_to(peer, msg).await {
                Ok(()) => sent += 1,
                Err(err) if err.severity() != Severity::Fatal => {
                    tracing::debug!(error = %err, "MAVLink broadcast to one peer failed");
                }
                Err(err) => return Err(err),
            }
        }
        Ok(sent)
    }

    /// Takes the sequence number for `peer`, encodes, and logs the frame to the tlog.
    fn prepare(
        &self,
        peer: SocketAddr,
        encode_with: impl FnOnce(u8) -> Vec<u8>,
    ) -> Result<Vec<u8>, LinkError> {
        let mut state = self.lock();
        let state = &mut *state;
        if let Some(err) = state.tlog_error.take() {
            return Err(err.into());
        }
        // The udpout remote keeps the counter it started with before it was ever heard, so its
        // sequence has no jump when it becomes a peer.
        let peer_seq = if Some(peer) == self.remote {
            None
        } else if let Some(seq) = state.stream_sequences.get_mut(&peer) {
            let s = *seq;
            *seq = s.wrapping_add(1);
            Some(s)
        } else {
            state.peers.take_sequence(peer)
        };
        let seq = peer_seq.unwrap_or_else(|| {
            let seq = state.fallback_sequence;
            state.fallback_sequence = seq.wrapping_add(1);
            seq
        });
        let mut bytes = encode_with(seq);
        if let Some(signing) = &self.signing {
            let mut signing = signing.lock().unwrap_or_else(|e| e.into_inner());
            bytes = signing.sign(bytes, self.signing_link_id, signing_now());
        }
        if let Some(tlog) = state.tlog.as_mut() {
            tlog.write_frame(self.tlog_time(), &bytes)?;
        }
        Self::maybe_flush_tlog(state, Instant::now());
        Ok(bytes)
    }

    async fn transmit(&self, peer: SocketAddr, bytes: &[u8]) -> Result<(), LinkError> {
        let sent = match &self.io {
            Io::Udp(socket) => socket.send_to(bytes, peer).await.map(|_| ()),
            Io::Stream(s) => s.send(peer, bytes.to_vec()),
        };
        match sent {
            Ok(()) => {
                self.lock().stats.frames_out += 1;
                Ok(())
            }
            Err(source) => {
                self.lock().stats.send_errors += 1;
                Err(LinkError::Send { peer, source })
            }
        }
    }

    fn maybe_flush_tlog(state: &mut State, now: Instant) {
        if now.saturating_duration_since(state.last_tlog_flush) < TLOG_FLUSH_INTERVAL {
            return;
        }
        state.last_tlog_flush = now;
        if let Some(tlog) = state.tlog.as_mut()
            && let Err(e) = tlog.flush()
        {
            state.tlog_error.get_or_insert(e);
        }
    }

    /// Flushes the tlog now (also done on drop). The error is the first write or flush
    /// failure since the last report (records lost then are not recovered by this flush),
    /// or this flush's own.
    pub fn flush_tlog(&self) -> Result<(), LinkError> {
        let mut state = self.lock();
        let earlier = state.tlog_error.take();
        let now = match state.tlog.as_mut() {
            Some(tlog) => tlog.flush(),
            None => Ok(()),
        };
        match (earlier, now) {
            (Some(e), _) | (None, Err(e)) => Err(e.into()),
            (None, Ok(())) => Ok(()),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic while holding the lock leaves counters and queues consistent enough to go on.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Drop for MavLink {
    fn drop(&mut self) {
        if let Some(tlog) = self.lock().tlog.as_mut()
            && let Err(e) = tlog.flush()
        {
            tracing::warn!(error = %e, "tlog flush on close failed");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classify_io_connection_refused_is_transient() {
        let e = io::Error::from(io::ErrorKind::ConnectionRefused);
        assert_eq!(classify_io(&e), Severity::Transient);
    }

    #[test]
    fn classify_io_would_block_is_transient() {
        let e = io::Error::from(io::ErrorKind::WouldBlock);
        assert_eq!(classify_io(&e), Severity::Transient);
    }

    #[test]
    fn classify_io_unreachable_is_transient() {
        let e = io::Error::from(io::ErrorKind::NetworkUnreachable);
        assert_eq!(classify_io(&e), Severity::Transient);
    }

    #[test]
    fn classify_io_message_too_long_is_transient() {
        let e = io::Error::from_raw_os_error(EMSGSIZE);
        assert_eq!(classify_io(&e), Severity::Transient);
    }

    #[test]
    fn classify_io_bad_descriptor_is_fatal() {
        let e = io::Error::from_raw_os_error(9); // EBADF
        assert_eq!(classify_io(&e), Severity::Fatal);
    }

    #[test]
    fn classify_io_permission_denied_is_fatal() {
        let e = io::Error::from(io::ErrorKind::PermissionDenied);
        assert_eq!(classify_io(&e), Severity::Fatal);
    }

    #[test]
    fn bind_and_tlog_errors_are_fatal() {
        let e = LinkError::Bind {
            endpoint: "udpin:0.0.0.0:1".parse().unwrap(),
            source: io::Error::from(io::ErrorKind::AddrInUse),
        };
        assert_eq!(e.severity(), Severity::Fatal);
    }
}
