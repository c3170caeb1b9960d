//! Endpoint URLs and the peer table of a UDP link.
//!
//! Owns two things and no socket I/O beyond binding:
//! - [`Endpoint`]: the parsed form of `udpout:HOST:PORT` and `udpin:ADDR:PORT` (the
//!   `scheme://` spelling that MAVSDK uses is accepted too), with [`Endpoint::bind`] to get a
//!   socket for it.
//! - [`PeerTable`]: who is talking to us on a socket, when each peer was last heard, and the
//!   outgoing sequence number of each. It is pure: time is an argument.
//!
//! The two modes differ on purpose:
//! - `udpout` has a fixed remote. We send to it from the first tick on (the `mavlink` crate's
//!   `udpin` sends nothing until it has heard a packet) and answer only it: datagrams from any
//!   other source are dropped and counted (`LinkStats::foreign_source`). The socket is bound
//!   to the loopback address when the remote is a loopback address, to `bind=ADDR` when the
//!   URL gives one (`udpout:HOST:PORT?bind=ADDR`), else to the unspecified address (every
//!   interface) with a warning ([`BoundEndpoint::warning`]). The filter is in user space, not
//!   a `connect`ed socket: a connected UDP socket turns the ICMP "port unreachable" of a
//!   ground station that is not running yet into an error on the next send, which would
//!   drop a frame; an unconnected one ignores it.
//! - `udpin` binds and serves any number of peers. A peer is created by the first valid
//!   MAVLink frame it sends and expires after [`DEFAULT_PEER_TIMEOUT`] of silence; broadcasts go
//!   to every live peer and replies go to the peer that asked. The `mavlink` crate's `udpin`
//!   only knows the most recent sender, which breaks parameter and mission transactions as soon
//!   as a second ground station is on the same port.
//!
//! URL options, after `?`, `&`-separated: `bind=ADDR` (udpout only: the local IP address to
//! send from) and `signing-setup` (either mode: this link may set the first signing key with
//! an unsigned SETUP_SIGNING; see `super::signing`). Unknown options are refused by name.
//! Binding to a named interface (SO_BINDTODEVICE) is not offered: it needs privileges; bind
//! to the interface's address instead.

use std::fmt;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};
use std::str::FromStr;
use std::time::Duration;

use tokio::net::UdpSocket;
use tokio::time::Instant;

/// How long a `udpin` peer stays live without sending a valid frame.
///
/// Ground stations send a heartbeat every second; MAVSDK declares a system lost after 3 s.
/// Ten missed heartbeats is long enough to ride out a congested link and short enough that a
/// closed ground station stops receiving telemetry within seconds.
pub const DEFAULT_PEER_TIMEOUT: Duration = Duration::from_secs(10);

/// Upper bound on the number of peers one `udpin` socket tracks.
///
/// Every live peer receives every broadcast, so the table is also a fan-out bound. A handful of
/// ground stations and companion programs is normal; 32 leaves room while keeping a flood of
/// spoofed source addresses from turning each broadcast into thousands of sends. When the table
/// is full a peer that only sends heartbeats goes first ([`PeerTable::heard`]).
pub const MAX_PEERS: usize = 32;

/// The ground-station endpoints a vehicle sends to when none are given, as PX4 SITL does:
/// the GCS port (QGroundControl, MAVProxy) and the offboard API port (MAVSDK).
pub const DEFAULT_GCS: [&str; 2] = ["udpout:127.0.0.1:14550", "udpout:127.0.0.1:14540"];

/// `given`, or [`DEFAULT_GCS`] when it is empty.
pub fn gcs_or_default(given: &[String]) -> Vec<String> {
    if given.is_empty() {
        DEFAULT_GCS.iter().map(ToString::to_string).collect()
    } else {
        given.to_vec()
    }
}

/// The options of a link, given after `?` in its URL.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkOptions {
    /// `signing-setup`: an unsigned SETUP_SIGNING may set the first key on this link.
    pub signing_setup: bool,
    /// `high-latency[=S]`: a satellite-modem link: only HIGH_LATENCY2, one every S seconds
    /// (default [`DEFAULT_HIGH_LATENCY_INTERVAL_S`]), see `super::server`.
    pub high_latency_s: Option<u16>,
}

/// The HIGH_LATENCY2 interval of a `?high-latency` link without `=S`, s: PX4's and
/// ArduPilot's rate for the message (0.2 Hz), a few hundred bytes a minute on an Iridium link.
pub const DEFAULT_HIGH_LATENCY_INTERVAL_S: u16 = 5;
/// The allowed `high-latency=S` interval, s.
pub const HIGH_LATENCY_INTERVAL_RANGE_S: std::ops::RangeInclusive<u16> = 1..=3600;

/// A parsed MAVLink endpoint URL.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// `udpout:HOST:PORT`: send to `HOST:PORT` from an ephemeral local port; accept only what
    /// comes from `HOST:PORT`.
    UdpOut {
        /// Host name or IP address (IPv6 without brackets).
        host: String,
        /// Remote UDP port, 1..=65535.
        port: u16,
        /// `?bind=ADDR`: the local address to send from; `None`: loopback for a loopback
        /// remote, else every interface.
        bind: Option<IpAddr>,
        /// The options after `?`.
        options: LinkOptions,
    },
    /// `udpin:ADDR:PORT`: bind `ADDR:PORT` and serve every peer that sends to it.
    UdpIn {
        /// Local address to bind, host name or IP (IPv6 without brackets).
        host: String,
        /// Local UDP port; 0 lets the OS pick one (see [`MavLink::local_addr`]).
        ///
        /// [`MavLink::local_addr`]: crate::mav::link::MavLink::local_addr
        port: u16,
        /// The options after `?`.
        options: LinkOptions,
    },
    /// `tcpin:ADDR:PORT`: listen on `ADDR:PORT` and serve every client that connects (as
    /// ArduPilot SITL's 5760), up to [`MAX_PEERS`] at once.
    TcpIn {
        /// Local address to listen on.
        host: String,
        /// Local TCP port; 0 lets the OS pick one.
        port: u16,
        /// The options after `?`.
        options: LinkOptions,
    },
    /// `tcpout:HOST:PORT`: connect to `HOST:PORT`, and again (every second) whenever the
    /// connection is lost or refused.
    TcpOut {
        /// Remote host name or IP address.
        host: String,
        /// Remote TCP port, 1..=65535.
        port: u16,
        /// The options after `?`.
        options: LinkOptions,
    },
    /// `serial:DEVICE:BAUD`: a serial device (a telemetry radio, a USB link), raw 8N1 at one
    /// of [`SERIAL_BAUDS`], reopened every second while it is missing.
    Serial {
        /// The device path (`/dev/ttyUSB0`).
        device: String,
        /// Baud rate.
        baud: u32,
        /// The options after `?`.
        options: LinkOptions,
    },
}

/// Why an endpoint URL was rejected. Each variant carries the URL as given.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EndpointParseError {
    /// No `scheme:` prefix at all.
    #[error(
        "endpoint {url:?}: expected `udpin:ADDR:PORT`, `udpout:HOST:PORT`, `tcpin:ADDR:PORT`, \
         `tcpout:HOST:PORT` or `serial:DEVICE:BAUD`"
    )]
    MissingScheme {
        /// The URL as given.
        url: String,
    },
    /// A scheme other than `udpin`, `udpout`, `tcpin`, `tcpout`, `serial`.
    #[error(
        "endpoint {url:?}: unknown scheme {scheme:?}, expected `udpin`, `udpout`, `tcpin`, \
         `tcpout` or `serial`"
    )]
    UnknownScheme {
        /// The URL as given.
        url: String,
        /// The scheme found.
        scheme: String,
    },
    /// `HOST:PORT` has no `:PORT`.
    #[error("endpoint {url:?}: missing `:PORT` after the address")]
    MissingPort {
        /// The URL as given.
        url: String,
    },
    /// The port is not a number in 0..=65535 (1..=65535 for `udpout`).
    #[error("endpoint {url:?}: port {port:?} is not a number in {allowed}")]
    BadPort {
        /// The URL as given.
        url: String,
        /// The port text found.
        port: String,
        /// The allowed range, for the message.
        allowed: &'static str,
    },
    /// The host part is empty.
    #[error("endpoint {url:?}: empty address (use 0.0.0.0 to listen on all interfaces)")]
    EmptyHost {
        /// The URL as given.
        url: String,
    },
    /// A `[` without a matching `]`, or text between `]` and `:PORT`.
    #[error("endpoint {url:?}: malformed bracketed IPv6 address")]
    BadBrackets {
        /// The URL as given.
        url: String,
    },
    /// A `serial:` URL without `:BAUD` after the device.
    #[error("endpoint {url:?}: expected `serial:DEVICE:BAUD`")]
    MissingBaud {
        /// The URL as given.
        url: String,
    },
    /// A baud rate that is not one of [`SERIAL_BAUDS`].
    #[error("endpoint {url:?}: baud rate {baud:?} is not one of {SERIAL_BAUDS:?}")]
    BadBaud {
        /// The URL as given.
        url: String,
        /// The baud text found.
        baud: String,
    },
    /// An option after `?` that is unknown, misspelt, or not for this mode.
    #[error(
        "endpoint {url:?}: option {option:?} not understood (any link: signing-setup, \
         high-latency or high-latency=S with S in 1..=3600; udpout also bind=ADDR)"
    )]
    BadOption {
        /// The URL as given.
        url: String,
        /// The option as given.
        option: String,
    },
}

impl FromStr for Endpoint {
    type Err = EndpointParseError;

    fn from_str(url: &str) -> Result<Self, Self::Err> {
        let owned = || url.to_string();
        let (address, options) = url.split_once('?').unwrap_or((url, ""));
        let (scheme, rest) = address
            .split_once(':')
            .ok_or_else(|| EndpointParseError::MissingScheme { url: owned() })?;
        // MAVSDK writes `udpin://0.0.0.0:14540`, pymavlink `udpin:0.0.0.0:14550`.
        let rest = rest.strip_prefix("//").unwrap_or(rest);
        let kind = match scheme {
            "udpout" | "udpin" | "tcpin" | "tcpout" | "serial" => scheme,
            _ => {
                return Err(EndpointParseError::UnknownScheme {
                    url: owned(),
                    scheme: scheme.to_string(),
                });
            }
        };
        let is_udpout = kind == "udpout";
        let mut bind = None;
        let mut signing_setup = false;
        let mut high_latency_s = None;
        for option in options.split('&').filter(|o| !o.is_empty()) {
            let bad = || EndpointParseError::BadOption {
                url: owned(),
                option: option.to_string(),
            };
            match option.split_once('=') {
                None if option == "signing-setup" => signing_setup = true,
                None if option == "high-latency" => {
                    high_latency_s = Some(DEFAULT_HIGH_LATENCY_INTERVAL_S);
                }
                Some(("high-latency", seconds)) => {
                    let s = seconds
                        .parse::<u16>()
                        .ok()
                        .filter(|s| HIGH_LATENCY_INTERVAL_RANGE_S.contains(s))
                        .ok_or_else(bad)?;
                    high_latency_s = Some(s);
                }
                Some(("bind", addr)) if is_udpout => {
                    let addr = addr.trim_start_matches('[').trim_end_matches(']');
                    bind = Some(addr.parse::<IpAddr>().map_err(|_| bad())?);
                }
                _ => return Err(bad()),
            }
        }
        let options = LinkOptions {
            signing_setup,
            high_latency_s,
        };
        if kind == "serial" {
            let (device, baud_text) = rest
                .rsplit_once(':')
                .ok_or_else(|| EndpointParseError::MissingBaud { url: owned() })?;
            if device.is_empty() {
                return Err(EndpointParseError::EmptyHost { url: owned() });
            }
            let baud = baud_text
                .parse::<u32>()
                .ok()
                .filter(|b| SERIAL_BAUDS.contains(b))
                .ok_or_else(|| EndpointParseError::BadBaud {
                    url: owned(),
                    baud: baud_text.to_string(),
                })?;
            return Ok(Endpoint::Serial {
                device: device.to_string(),
                baud,
                options,
            });
        }
        let (host, port_text) = split_host_port(url, rest)?;
        if host.is_empty() {
            return Err(EndpointParseError::EmptyHost { url: owned() });
        }
        // A remote port 0 cannot be sent to; a local one lets the OS pick.
        let remote = kind == "udpout" || kind == "tcpout";
        let port: u16 = port_text
            .parse()
            .ok()
            .filter(|&p| !remote || p != 0)
            .ok_or_else(|| EndpointParseError::BadPort {
                url: owned(),
                port: port_text.to_string(),
                allowed: if remote { "1..=65535" } else { "0..=65535" },
            })?;
        let host = host.to_string();
        Ok(match kind {
            "udpout" => Endpoint::UdpOut {
                host,
                port,
                bind,
                options,
            },
            "udpin" => Endpoint::UdpIn {
                host,
                port,
                options,
            },
            "tcpin" => Endpoint::TcpIn {
                host,
                port,
                options,
            },
            _ => Endpoint::TcpOut {
                host,
                port,
                options,
            },
        })
    }
}

/// The baud rates a `serial:` endpoint accepts: the standard POSIX / Linux rates from 1200 up
/// (SiK telemetry radios default to 57600, USB links often 115200 or more).
pub const SERIAL_BAUDS: [u32; 21] = [
    1200, 2400, 4800, 9600, 19200, 38400, 57600, 115_200, 230_400, 460_800, 500_000, 576_000,
    921_600, 1_000_000, 1_152_000, 1_500_000, 2_000_000, 2_500_000, 3_000_000, 3_500_000,
    4_000_000,
];

impl Endpoint {
    /// The remote port (`udpout`, `tcpout`) or the local one (`udpin`, `tcpin`); `None` for a
    /// serial device.
    pub fn port_mut(&mut self) -> Option<&mut u16> {
        match self {
            Endpoint::UdpOut { port, .. }
            | Endpoint::UdpIn { port, .. }
            | Endpoint::TcpIn { port, .. }
            | Endpoint::TcpOut { port, .. } => Some(port),
            Endpoint::Serial { .. } => None,
        }
    }

    /// The link options given after `?`.
    pub fn options(&self) -> LinkOptions {
        match self {
            Endpoint::UdpOut { options, .. }
            | Endpoint::UdpIn { options, .. }
            | Endpoint::TcpIn { options, .. }
            | Endpoint::TcpOut { options, .. }
            | Endpoint::Serial { options, .. } => *options,
        }
    }

    /// Whether the operator marked this link `signing-setup`.
    pub fn signing_setup(&self) -> bool {
        self.options().signing_setup
    }

    /// The HIGH_LATENCY2 interval of a link marked `high-latency`, s; `None` for the others.
    pub fn high_latency_s(&self) -> Option<u16> {
        self.options().high_latency_s
    }

    /// `true` for the links whose clients are tracked one by one (`udpin`, `tcpin`): each gets
    /// its own telemetry rates; the others have one remote.
    pub fn serves_many(&self) -> bool {
        matches!(self, Endpoint::UdpIn { .. } | Endpoint::TcpIn { .. })
    }

    /// A `udpout` endpoint to `addr` with no options.
    pub fn udpout(addr: SocketAddr) -> Self {
        Endpoint::UdpOut {
            host: addr.ip().to_string(),
            port: addr.port(),
            bind: None,
            options: LinkOptions::default(),
        }
    }
}

/// Splits `HOST:PORT` or `[V6]:PORT`; an unbracketed IPv6 host takes the last colon as the
/// port separator (`::1:14550`).
fn split_host_port<'a>(url: &str, rest: &'a str) -> Result<(&'a str, &'a str), EndpointParseError> {
    if let Some(inner) = rest.strip_prefix('[') {
        let (host, after) =
            inner
                .split_once(']')
                .ok_or_else(|| EndpointParseError::BadBrackets {
                    url: url.to_string(),
                })?;
        let port = after.strip_prefix(':').ok_or_else(|| {
            if after.is_empty() {
                EndpointParseError::MissingPort {
                    url: url.to_string(),
                }
            } else {
                EndpointParseError::BadBrackets {
                    url: url.to_string(),
                }
            }
        })?;
        return Ok((host, port));
    }
    rest.rsplit_once(':')
        .ok_or_else(|| EndpointParseError::MissingPort {
            url: url.to_string(),
        })
}

impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (scheme, host, port, bind) = match self {
            Endpoint::UdpOut {
                host, port, bind, ..
            } => ("udpout", host, port, *bind),
            Endpoint::UdpIn { host, port, .. } => ("udpin", host, port, None),
            Endpoint::TcpIn { host, port, .. } => ("tcpin", host, port, None),
            Endpoint::TcpOut { host, port, .. } => ("tcpout", host, port, None),
            Endpoint::Serial { device, baud, .. } => {
                write!(f, "serial:{device}:{baud}")?;
                return write_options(f, None, self.options());
            }
        };
        if host.contains(':') {
            write!(f, "{scheme}:[{host}]:{port}")?;
        } else {
            write!(f, "{scheme}:{host}:{port}")?;
        }
        write_options(f, bind, self.options())
    }
}

fn write_options(f: &mut fmt::Formatter<'_>, bind: Option<IpAddr>, o: LinkOptions) -> fmt::Result {
    let mut options = Vec::new();
    if let Some(b) = bind {
        options.push(format!("bind={b}"));
    }
    if o.signing_setup {
        options.push("signing-setup".to_string());
    }
    match o.high_latency_s {
        Some(DEFAULT_HIGH_LATENCY_INTERVAL_S) => options.push("high-latency".to_string()),
        Some(s) => options.push(format!("high-latency={s}")),
        None => {}
    }
    if !options.is_empty() {
        write!(f, "?{}", options.join("&"))?;
    }
    Ok(())
}

/// A bound socket for an endpoint, and the fixed remote of a `udpout` endpoint.
#[derive(Debug)]
pub struct BoundEndpoint {
    /// The socket, unconnected (see the module doc): the link drops what a `udpout` socket
    /// receives from anyone but the remote.
    pub socket: UdpSocket,
    /// `Some(remote)` for `udpout`, `None` for `udpin`.
    pub remote: Option<SocketAddr>,
    /// For the operator: a `udpout` socket bound to every interface (no `bind=` for a remote
    /// that is not a loopback address).
    pub warning: Option<String>,
}

/// The local address a `udpout` socket sends from: `bind` if given, the loopback address of
/// the remote's family for a loopback remote, else the unspecified address. `true` in the
/// second place when that is every interface.
pub fn udpout_local(remote: SocketAddr, bind: Option<IpAddr>) -> (IpAddr, bool) {
    match (bind, remote) {
        (Some(b), _) => (b, b.is_unspecified()),
        (None, SocketAddr::V4(r)) if r.ip().is_loopback() => (Ipv4Addr::LOCALHOST.into(), false),
        (None, SocketAddr::V6(r)) if r.ip().is_loopback() => (Ipv6Addr::LOCALHOST.into(), false),
        (None, SocketAddr::V4(_)) => (Ipv4Addr::UNSPECIFIED.into(), true),
        (None, SocketAddr::V6(_)) => (Ipv6Addr::UNSPECIFIED.into(), true),
    }
}

impl Endpoint {
    /// Resolves the host and binds a UDP socket (an error for the stream endpoints, which
    /// `super::stream` opens).
    ///
    /// `udpout` binds [`udpout_local`] on an ephemeral port; `udpin` binds the given address
    /// and port (port 0 picks a free one).
    pub async fn bind(&self) -> std::io::Result<BoundEndpoint> {
        match self {
            Endpoint::UdpOut {
                host, port, bind, ..
            } => {
                let remote = resolve(host, *port).await?;
                let (local, everywhere) = udpout_local(remote, *bind);
                let socket = UdpSocket::bind(SocketAddr::new(local, 0)).await?;
                let warning = everywhere.then(|| {
                    format!(
                        "{self}: sending from every interface ({local}); add ?bind=ADDR to \
                         send from one address"
                    )
                });
                Ok(BoundEndpoint {
                    socket,
                    remote: Some(remote),
                    warning,
                })
            }
            Endpoint::UdpIn { host, port, .. } => {
                let local = resolve(host, *port).await?;
                let socket = UdpSocket::bind(local).await?;
                Ok(BoundEndpoint {
                    socket,
                    remote: None,
                    warning: None,
                })
            }
            Endpoint::TcpIn { .. } | Endpoint::TcpOut { .. } | Endpoint::Serial { .. } => {
                Err(std::io::Error::new(
                    std::io::ErrorKind::InvalidInput,
                    format!("{self} is not a UDP endpoint"),
                ))
            }
        }
    }
}

pub(crate) async fn resolve(host: &str, port: u16) -> std::io::Result<SocketAddr> {
    if let Ok(ip) = host.parse::<IpAddr>() {
        return Ok(SocketAddr::new(ip, port));
    }
    tokio::net::lookup_host((host, port))
        .await?
        .next()
        .ok_or_else(|| {
            std::io::Error::new(
                std::io::ErrorKind::NotFound,
                format!("host {host:?} resolved to no address"),
            )
        })
}

/// One peer of a socket.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Peer {
    /// The peer's source address.
    pub addr: SocketAddr,
    /// When its last valid frame arrived.
    pub last_heard: Instant,
    /// When it last sent something other than a HEARTBEAT (a command, a parameter or mission
    /// request, a PING...); `None`: heartbeats only so far.
    pub last_talked: Option<Instant>,
    /// Sequence number of the next frame we send to it.
    pub next_sequence: u8,
    /// It has sent a frame with a correct MAVLink 2 signature (signing on) since it joined.
    pub authenticated: bool,
}

impl Peer {
    /// How hard the peer is to evict: authenticated above not, then talking (within
    /// `timeout` of `now`) above heartbeats only.
    fn rank(&self, now: Instant, timeout: Duration) -> u8 {
        let talking = self
            .last_talked
            .is_some_and(|t| now.saturating_duration_since(t) < timeout);
        2 * u8::from(self.authenticated) + u8::from(talking)
    }
}

/// The peers of one socket, each with its last-heard time and its own outgoing sequence.
///
/// Pure: every method takes `now`. Each peer has its own sequence counter because each peer
/// is its own MAVLink link: a reply to peer A must not show up as a gap (a "lost packet") in
/// the sequence peer B sees.
#[derive(Debug, Clone)]
pub struct PeerTable {
    timeout: Duration,
    capacity: usize,
    peers: Vec<Peer>,
}

impl PeerTable {
    /// An empty table whose peers expire after `timeout` of silence, holding at most
    /// `capacity` peers (at least 1).
    pub fn new(timeout: Duration, capacity: usize) -> Self {
        Self {
            timeout,
            capacity: capacity.max(1),
            peers: Vec::new(),
        }
    }

    /// Records valid frames from `addr` at `now`; `talked`: one of them was not a HEARTBEAT;
    /// `authenticated`: one of them carried a correct signature (signing on). Returns `true`
    /// if the peer was added.
    ///
    /// A full table makes room by rank: authenticated peers above the others, and among each,
    /// peers that talked within the timeout above heartbeat-only ones. The victim is the
    /// lowest-ranked peer, the one heard least recently among equals:
    /// 1. A heartbeat-only, unauthenticated peer goes for any newcomer.
    /// 2. Any other victim goes only for a newcomer of at least its rank: a talking newcomer
    ///    replaces a talker, a heartbeat-only newcomer is not added to a table of talkers, and
    ///    an unauthenticated newcomer never replaces an authenticated peer.
    ///
    /// Why: a heartbeat costs nothing to send from many sockets, and eviction by silence
    /// alone let 40 heartbeat senders push out the ground station (which heartbeats once a
    /// second) and cut its telemetry. A ground station that works the vehicle also sends
    /// commands, parameter or mission requests or PINGs (MAVSDK pings every 5 s, within the
    /// 10 s timeout), so it keeps its place. With signing on, only key holders can talk at
    /// all (unsigned frames other than HEARTBEAT and RADIO_STATUS are dropped before they get
    /// here), and a peer that proved it holds the key keeps its place against any stranger.
    /// A listen-only ground station that sends nothing but unsigned heartbeats competes with
    /// strangers under rule 1; give it a `udpout` link.
    pub fn heard(
        &mut self,
        addr: SocketAddr,
        now: Instant,
        talked: bool,
        authenticated: bool,
    ) -> bool {
        self.expire(now);
        let timeout = self.timeout;
        if let Some(peer) = self.peers.iter_mut().find(|p| p.addr == addr) {
            peer.last_heard = peer.last_heard.max(now);
            if talked {
                peer.last_talked = Some(peer.last_talked.map_or(now, |t| t.max(now)));
            }
            peer.authenticated |= authenticated;
            return false;
        }
        let newcomer = Peer {
            addr,
            last_heard: now,
            last_talked: talked.then_some(now),
            next_sequence: 0,
            authenticated,
        };
        if self.peers.len() >= self.capacity {
            let victim = self
                .peers
                .iter()
                .enumerate()
                .min_by_key(|(_, p)| (p.rank(now, timeout), p.last_heard))
                .map(|(i, p)| (i, p.rank(now, timeout)));
            match victim {
                Some((i, 0)) => {
                    self.peers.swap_remove(i);
                }
                Some((i, rank)) if newcomer.rank(now, timeout) >= rank => {
                    self.peers.swap_remove(i);
                }
                _ => return false,
            }
        }
        self.peers.push(newcomer);
        true
    }

    /// Drops peers silent for longer than the timeout; returns their addresses.
    pub fn expire(&mut self, now: Instant) -> Vec<SocketAddr> {
        let timeout = self.timeout;
        let mut gone = Vec::new();
        self.peers.retain(|p| {
            let live = now.saturating_duration_since(p.last_heard) < timeout;
            if !live {
                gone.push(p.addr);
            }
            live
        });
        gone
    }

    /// Addresses of the peers live at `now`, in the order they were first heard.
    pub fn live(&self, now: Instant) -> Vec<SocketAddr> {
        self.peers
            .iter()
            .filter(|p| now.saturating_duration_since(p.last_heard) < self.timeout)
            .map(|p| p.addr)
            .collect()
    }

    /// Takes the next outgoing sequence number for `addr`, if it is in the table.
    pub fn take_sequence(&mut self, addr: SocketAddr) -> Option<u8> {
        let peer = self.peers.iter_mut().find(|p| p.addr == addr)?;
        let seq = peer.next_sequence;
        peer.next_sequence = seq.wrapping_add(1);
        Some(seq)
    }

    /// The table entry for `addr`.
    pub fn get(&self, addr: SocketAddr) -> Option<&Peer> {
        self.peers.iter().find(|p| p.addr == addr)
    }

    /// Number of peers in the table (expired ones included until the next `expire`).
    pub fn len(&self) -> usize {
        self.peers.len()
    }

    /// `true` if no peer is in the table.
    pub fn is_empty(&self) -> bool {
        self.peers.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<Endpoint, EndpointParseError> {
        s.parse()
    }

    #[test]
    fn parses_udpout_and_udpin() {
        assert_eq!(
            parse("udpout:127.0.0.1:14550").unwrap(),
            Endpoint::UdpOut {
                host: "127.0.0.1".into(),
                port: 14550,
                bind: None,
                options: LinkOptions::default(),
            }
        );
        assert_eq!(
            parse("udpin:0.0.0.0:14540").unwrap(),
            Endpoint::UdpIn {
                host: "0.0.0.0".into(),
                port: 14540,
                options: LinkOptions::default(),
            }
        );
        assert_eq!(
            parse("udpout:gcs.local:14550").unwrap(),
            Endpoint::UdpOut {
                host: "gcs.local".into(),
                port: 14550,
                bind: None,
                options: LinkOptions::default(),
            }
        );
    }

    #[test]
    fn accepts_mavsdk_double_slash_spelling() {
        assert_eq!(
            parse("udpin://0.0.0.0:14540").unwrap(),
            parse("udpin:0.0.0.0:14540").unwrap()
        );
    }

    #[test]
    fn udpin_allows_port_zero_udpout_does_not() {
        assert!(matches!(
            parse("udpin:127.0.0.1:0"),
            Ok(Endpoint::UdpIn { port: 0, .. })
        ));
        assert!(matches!(
            parse("udpout:127.0.0.1:0"),
            Err(EndpointParseError::BadPort { .. })
        ));
    }

    #[test]
    fn parses_ipv6_with_and_without_brackets() {
        let want = Endpoint::UdpIn {
            host: "::1".into(),
            port: 14550,
            options: LinkOptions::default(),
        };
        assert_eq!(parse("udpin:[::1]:14550").unwrap(), want);
        assert_eq!(parse("udpin:::1:14550").unwrap(), want);
        assert_eq!(want.to_string(), "udpin:[::1]:14550");
    }

    #[test]
    fn display_round_trips() {
        for s in [
            "udpout:10.1.2.3:14550",
            "udpin:0.0.0.0:0",
            "udpin:[::]:14540",
            "udpout:10.1.2.3:14550?bind=10.1.2.4",
            "udpout:10.1.2.3:14550?bind=10.1.2.4&signing-setup",
            "udpin:127.0.0.1:14550?signing-setup",
        ] {
            assert_eq!(parse(s).unwrap().to_string(), s);
        }
    }

    #[test]
    fn rejects_with_named_reasons() {
        assert!(matches!(
            parse("127.0.0.1"),
            Err(EndpointParseError::MissingScheme { .. })
        ));
        assert!(matches!(
            parse("tcp:127.0.0.1:5760"),
            Err(EndpointParseError::UnknownScheme { ref scheme, .. }) if scheme == "tcp"
        ));
        assert!(matches!(
            parse("udpin:14550"),
            Err(EndpointParseError::MissingPort { .. })
        ));
        assert!(matches!(
            parse("udpin:0.0.0.0:70000"),
            Err(EndpointParseError::BadPort { .. })
        ));
        assert!(matches!(
            parse("udpin:0.0.0.0:x"),
            Err(EndpointParseError::BadPort { .. })
        ));
        assert!(matches!(
            parse("udpout::14550"),
            Err(EndpointParseError::EmptyHost { .. })
        ));
        assert!(matches!(
            parse("udpin:[::1:14550"),
            Err(EndpointParseError::BadBrackets { .. })
        ));
        assert!(matches!(
            parse("udpin:[::1]"),
            Err(EndpointParseError::MissingPort { .. })
        ));
        let msg = parse("udp:1.2.3.4:5").unwrap_err().to_string();
        assert!(
            msg.contains("udp:1.2.3.4:5") && msg.contains("udpin"),
            "{msg}"
        );
    }

    #[test]
    fn parses_tcp_and_serial_endpoints() {
        let plain = LinkOptions::default();
        assert_eq!(
            parse("tcpin:0.0.0.0:5760").unwrap(),
            Endpoint::TcpIn {
                host: "0.0.0.0".into(),
                port: 5760,
                options: plain,
            }
        );
        assert_eq!(
            parse("tcpout://gcs.local:5760").unwrap(),
            Endpoint::TcpOut {
                host: "gcs.local".into(),
                port: 5760,
                options: plain,
            }
        );
        assert_eq!(
            parse("serial:/dev/ttyUSB0:57600?high-latency").unwrap(),
            Endpoint::Serial {
                device: "/dev/ttyUSB0".into(),
                baud: 57600,
                options: LinkOptions {
                    high_latency_s: Some(DEFAULT_HIGH_LATENCY_INTERVAL_S),
                    ..plain
                },
            }
        );
        // MAVSDK's spelling of a serial URL.
        assert_eq!(
            parse("serial:///dev/ttyACM0:115200").unwrap(),
            parse("serial:/dev/ttyACM0:115200").unwrap()
        );
        for s in [
            "tcpin:0.0.0.0:5760",
            "tcpout:10.0.0.1:5760?signing-setup",
            "serial:/dev/ttyUSB0:57600",
            "serial:/dev/pts/3:115200?signing-setup&high-latency",
            "udpout:10.0.0.1:14550?high-latency=60",
        ] {
            assert_eq!(parse(s).unwrap().to_string(), s);
        }
        assert!(parse("tcpin:0.0.0.0:5760").unwrap().serves_many());
        assert!(!parse("tcpout:1.2.3.4:5760").unwrap().serves_many());
        assert!(
            parse("serial:/dev/ttyUSB0:57600")
                .unwrap()
                .port_mut()
                .is_none()
        );
    }

    #[test]
    fn tcp_and_serial_errors_name_the_field_and_the_allowed_values() {
        assert!(matches!(
            parse("tcpout:1.2.3.4:0"),
            Err(EndpointParseError::BadPort { .. })
        ));
        assert!(matches!(
            parse("tcpin:0.0.0.0:0"),
            Ok(Endpoint::TcpIn { port: 0, .. })
        ));
        assert!(matches!(
            parse("serial:/dev/ttyUSB0"),
            Err(EndpointParseError::MissingBaud { .. })
        ));
        assert!(matches!(
            parse("serial:/dev/ttyUSB0:fast"),
            Err(EndpointParseError::BadBaud { .. })
        ));
        assert!(matches!(
            parse("serial:ttyUSB0"),
            Err(EndpointParseError::MissingBaud { .. })
        ));
        let err = parse("serial:/dev/ttyUSB0:56000").unwrap_err();
        assert!(matches!(err, EndpointParseError::BadBaud { .. }));
        assert!(err.to_string().contains("57600"), "{err}");
        assert!(matches!(
            parse("serial::57600"),
            Err(EndpointParseError::EmptyHost { .. })
        ));
        assert!(matches!(
            parse("tcpin:0.0.0.0:5760?bind=127.0.0.1"),
            Err(EndpointParseError::BadOption { .. })
        ));
        for bad in ["high-latency=0", "high-latency=3601", "high-latency=x"] {
            let err = parse(&format!("udpin:0.0.0.0:5?{bad}")).unwrap_err();
            assert!(err.to_string().contains("1..=3600"), "{err}");
        }
    }

    #[test]
    fn options_bind_and_signing_setup_and_unknown_ones_refused_by_name() {
        assert_eq!(
            parse("udpout:10.0.0.1:14550?bind=10.0.0.2").unwrap(),
            Endpoint::UdpOut {
                host: "10.0.0.1".into(),
                port: 14550,
                bind: Some("10.0.0.2".parse().unwrap()),
                options: LinkOptions::default(),
            }
        );
        assert!(
            parse("udpin:127.0.0.1:5?signing-setup")
                .unwrap()
                .signing_setup()
        );
        assert!(!parse("udpin:127.0.0.1:5").unwrap().signing_setup());
        for bad in [
            "udpin:0.0.0.0:5?bind=127.0.0.1",
            "udpout:1.2.3.4:5?bind=eth0",
            "udpout:1.2.3.4:5?signing_setup",
            "udpout:1.2.3.4:5?signing-setup=1",
        ] {
            let err = parse(bad).unwrap_err();
            assert!(
                matches!(err, EndpointParseError::BadOption { .. }),
                "{bad}: {err}"
            );
            assert!(err.to_string().contains("bind=ADDR"), "{err}");
        }
    }

    #[test]
    fn udpout_binds_loopback_for_a_loopback_remote_else_what_it_is_told() {
        let v4: SocketAddr = "127.0.0.1:14550".parse().unwrap();
        let v6: SocketAddr = "[::1]:14550".parse().unwrap();
        let lan: SocketAddr = "192.168.1.20:14550".parse().unwrap();
        assert_eq!(
            udpout_local(v4, None),
            ("127.0.0.1".parse().unwrap(), false)
        );
        assert_eq!(udpout_local(v6, None), ("::1".parse().unwrap(), false));
        assert_eq!(udpout_local(lan, None), ("0.0.0.0".parse().unwrap(), true));
        let wlan: IpAddr = "192.168.1.5".parse().unwrap();
        assert_eq!(udpout_local(lan, Some(wlan)), (wlan, false));
    }

    fn addr(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

    #[test]
    fn peers_expire_after_timeout_of_silence() {
        let t0 = Instant::now();
        let mut table = PeerTable::new(Duration::from_secs(10), MAX_PEERS);
        assert!(table.heard(addr(1), t0, false, false));
        assert!(table.heard(addr(2), t0 + Duration::from_secs(5), false, false));
        assert!(!table.heard(addr(1), t0 + Duration::from_secs(1), true, false));
        assert_eq!(
            table.live(t0 + Duration::from_secs(11)),
            vec![addr(2)],
            "peer 1, last heard at t0+1 s, has been silent for the full timeout at t0+11 s"
        );
        assert_eq!(
            table.expire(t0 + Duration::from_secs(16)),
            vec![addr(1), addr(2)]
        );
        assert!(table.is_empty());
    }

    #[test]
    fn each_peer_has_its_own_sequence() {
        let t0 = Instant::now();
        let mut table = PeerTable::new(DEFAULT_PEER_TIMEOUT, MAX_PEERS);
        table.heard(addr(1), t0, true, false);
        table.heard(addr(2), t0, false, false);
        assert_eq!(table.take_sequence(addr(1)), Some(0));
        assert_eq!(table.take_sequence(addr(1)), Some(1));
        assert_eq!(table.take_sequence(addr(2)), Some(0));
        assert_eq!(table.take_sequence(addr(3)), None);
        for _ in 0..254 {
            table.take_sequence(addr(1));
        }
        assert_eq!(table.take_sequence(addr(1)), Some(0), "wraps at 256");
    }

    #[test]
    fn full_table_drops_least_recently_heard() {
        let t0 = Instant::now();
        let mut table = PeerTable::new(DEFAULT_PEER_TIMEOUT, 2);
        table.heard(addr(1), t0, false, false);
        table.heard(addr(2), t0 + Duration::from_millis(1), false, false);
        table.heard(addr(1), t0 + Duration::from_millis(2), false, false);
        table.heard(addr(3), t0 + Duration::from_millis(3), false, false);
        let mut live = table.live(t0 + Duration::from_millis(3));
        live.sort();
        assert_eq!(live, vec![addr(1), addr(3)]);
    }

    #[test]
    fn heartbeat_strangers_never_push_out_a_ground_station_that_talks() {
        let t0 = Instant::now();
        let ms = |n: u64| t0 + Duration::from_millis(n);
        let gcs = addr(1);
        let mut table = PeerTable::new(DEFAULT_PEER_TIMEOUT, MAX_PEERS);
        assert!(table.heard(gcs, ms(0), true, false));
        // 40 strangers, each a heartbeat every 100 ms for 5 s; the ground station a
        // heartbeat a second (the last thing it sent is long older than the strangers').
        for round in 0..50u64 {
            for s in 0..40u16 {
                table.heard(addr(100 + s), ms(round * 100 + u64::from(s)), false, false);
            }
            if round % 10 == 9 {
                table.heard(gcs, ms(round * 100 + 50), false, false);
            }
            assert!(table.get(gcs).is_some(), "evicted in round {round}");
            assert_eq!(table.len(), MAX_PEERS);
        }
        assert!(table.live(ms(5000)).contains(&gcs));
    }

    #[test]
    fn an_authenticated_peer_is_never_evicted_for_an_unauthenticated_one() {
        let t0 = Instant::now();
        let ms = |n: u64| t0 + Duration::from_millis(n);
        let mut table = PeerTable::new(DEFAULT_PEER_TIMEOUT, 2);
        // The signed ground station last talked long ago and only heartbeats now.
        assert!(table.heard(addr(1), ms(0), true, true));
        let quiet = ms(0) + DEFAULT_PEER_TIMEOUT - Duration::from_millis(1);
        assert!(table.heard(addr(2), ms(1), true, false));
        // Strangers: heartbeats, talking (as far as the table knows), many of them.
        for s in 0..50u16 {
            let at = quiet + Duration::from_millis(u64::from(s));
            table.heard(addr(1), at, false, false);
            table.heard(addr(100 + s), at, s % 2 == 0, false);
            assert!(table.get(addr(1)).is_some(), "evicted by stranger {s}");
        }
        // Another key holder may take the stranger's place, and an authenticated newcomer
        // replaces an authenticated peer only if it ranks as high (talks, like it does).
        let later = quiet + Duration::from_millis(100);
        assert!(table.heard(addr(7), later, true, true));
        let mut live = table.live(later);
        live.sort();
        assert_eq!(live, vec![addr(1), addr(7)]);
        assert!(!table.heard(addr(8), later, false, false));
    }

    #[test]
    fn silent_ones_go_first_and_a_table_of_talkers_refuses_heartbeat_only_newcomers() {
        let t0 = Instant::now();
        let ms = |n: u64| t0 + Duration::from_millis(n);
        let mut table = PeerTable::new(DEFAULT_PEER_TIMEOUT, 3);
        table.heard(addr(1), ms(0), true, false);
        table.heard(addr(2), ms(1), false, false);
        table.heard(addr(3), ms(2), false, false);
        // Full: the heartbeat-only peer heard least recently (2) goes, not the older talker.
        table.heard(addr(3), ms(3), false, false);
        assert!(table.heard(addr(4), ms(4), false, false));
        let mut live = table.live(ms(4));
        live.sort();
        assert_eq!(live, vec![addr(1), addr(3), addr(4)]);
        // Everyone talks: a heartbeat-only newcomer is not added...
        table.heard(addr(3), ms(5), true, false);
        table.heard(addr(4), ms(6), true, false);
        assert!(!table.heard(addr(5), ms(7), false, false));
        assert!(table.get(addr(5)).is_none());
        // ...a talking one replaces the talker heard least recently (1).
        assert!(table.heard(addr(6), ms(8), true, false));
        let mut live = table.live(ms(8));
        live.sort();
        assert_eq!(live, vec![addr(3), addr(4), addr(6)]);
        // Talk older than the timeout no longer protects: 3 talked at 5 ms only.
        let later = ms(5) + DEFAULT_PEER_TIMEOUT;
        table.heard(addr(4), later, true, false);
        table.heard(addr(6), later, true, false);
        table.heard(addr(3), later, false, false);
        assert!(table.heard(addr(7), later, false, false));
        assert!(table.get(addr(3)).is_none());
    }
}
