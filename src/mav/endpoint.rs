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
//!   `udpin` sends nothing until it has heard a packet) and accept replies from anyone who
//!   answers; broadcasts go to the fixed remote only.
//! - `udpin` binds and serves any number of peers. A peer is created by the first valid
//!   MAVLink frame it sends and expires after [`DEFAULT_PEER_TIMEOUT`] of silence; broadcasts go
//!   to every live peer and replies go to the peer that asked. The `mavlink` crate's `udpin`
//!   only knows the most recent sender, which breaks parameter and mission transactions as soon
//!   as a second ground station is on the same port.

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

/// A parsed MAVLink endpoint URL.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// `udpout:HOST:PORT`: send to `HOST:PORT` from an ephemeral local port; accept replies
    /// from whoever answers.
    UdpOut {
        /// Host name or IP address (IPv6 without brackets).
        host: String,
        /// Remote UDP port, 1..=65535.
        port: u16,
    },
    /// `udpin:ADDR:PORT`: bind `ADDR:PORT` and serve every peer that sends to it.
    UdpIn {
        /// Local address to bind, host name or IP (IPv6 without brackets).
        host: String,
        /// Local UDP port; 0 lets the OS pick one (see [`MavLink::local_addr`]).
        ///
        /// [`MavLink::local_addr`]: crate::mav::link::MavLink::local_addr
        port: u16,
    },
}

/// Why an endpoint URL was rejected. Each variant carries the URL as given.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EndpointParseError {
    /// No `scheme:` prefix at all.
    #[error("endpoint {url:?}: expected `udpin:ADDR:PORT` or `udpout:HOST:PORT`")]
    MissingScheme {
        /// The URL as given.
        url: String,
    },
    /// A scheme other than `udpin` / `udpout`.
    #[error("endpoint {url:?}: unknown scheme {scheme:?}, expected `udpin` or `udpout`")]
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
}

impl FromStr for Endpoint {
    type Err = EndpointParseError;

    fn from_str(url: &str) -> Result<Self, Self::Err> {
        let owned = || url.to_string();
        let (scheme, rest) = url
            .split_once(':')
            .ok_or_else(|| EndpointParseError::MissingScheme { url: owned() })?;
        // MAVSDK writes `udpin://0.0.0.0:14540`, pymavlink `udpin:0.0.0.0:14550`.
        let rest = rest.strip_prefix("//").unwrap_or(rest);
        let is_out = match scheme {
            "udpout" => true,
            "udpin" => false,
            _ => {
                return Err(EndpointParseError::UnknownScheme {
                    url: owned(),
                    scheme: scheme.to_string(),
                });
            }
        };
        let (host, port_text) = split_host_port(url, rest)?;
        if host.is_empty() {
            return Err(EndpointParseError::EmptyHost { url: owned() });
        }
        let port: u16 = port_text
            .parse()
            .ok()
            .filter(|&p| !is_out || p != 0)
            .ok_or_else(|| EndpointParseError::BadPort {
                url: owned(),
                port: port_text.to_string(),
                allowed: if is_out { "1..=65535" } else { "0..=65535" },
            })?;
        let host = host.to_string();
        Ok(if is_out {
            Endpoint::UdpOut { host, port }
        } else {
            Endpoint::UdpIn { host, port }
        })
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
        let (scheme, host, port) = match self {
            Endpoint::UdpOut { host, port } => ("udpout", host, port),
            Endpoint::UdpIn { host, port } => ("udpin", host, port),
        };
        if host.contains(':') {
            write!(f, "{scheme}:[{host}]:{port}")
        } else {
            write!(f, "{scheme}:{host}:{port}")
        }
    }
}

/// A bound socket for an endpoint, and the fixed remote of a `udpout` endpoint.
#[derive(Debug)]
pub struct BoundEndpoint {
    /// The socket, unconnected: a `udpout` socket still accepts datagrams from any source.
    pub socket: UdpSocket,
    /// `Some(remote)` for `udpout`, `None` for `udpin`.
    pub remote: Option<SocketAddr>,
}

impl Endpoint {
    /// Resolves the host and binds a socket.
    ///
    /// `udpout` binds the unspecified address of the remote's family on an ephemeral port;
    /// `udpin` binds the given address and port (port 0 picks a free one).
    pub async fn bind(&self) -> std::io::Result<BoundEndpoint> {
        match self {
            Endpoint::UdpOut { host, port } => {
                let remote = resolve(host, *port).await?;
                let local: IpAddr = match remote {
                    SocketAddr::V4(_) => Ipv4Addr::UNSPECIFIED.into(),
                    SocketAddr::V6(_) => Ipv6Addr::UNSPECIFIED.into(),
                };
                let socket = UdpSocket::bind(SocketAddr::new(local, 0)).await?;
                Ok(BoundEndpoint {
                    socket,
                    remote: Some(remote),
                })
            }
            Endpoint::UdpIn { host, port } => {
                let local = resolve(host, *port).await?;
                let socket = UdpSocket::bind(local).await?;
                Ok(BoundEndpoint {
                    socket,
                    remote: None,
                })
            }
        }
    }
}

async fn resolve(host: &str, port: u16) -> std::io::Result<SocketAddr> {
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

    /// Records valid frames from `addr` at `now`; `talked`: one of them was not a HEARTBEAT.
    /// Returns `true` if the peer was added.
    ///
    /// A full table makes room by these rules, in order:
    /// 1. A peer that has only sent heartbeats within the timeout goes first, the one heard
    ///    least recently of them.
    /// 2. If every peer has talked within the timeout, a newcomer that talks replaces the one
    ///    of them heard least recently; a heartbeat-only newcomer is not added.
    ///
    /// Why: a heartbeat costs nothing to send from many sockets, and eviction by silence
    /// alone let 40 heartbeat senders push out the ground station (which heartbeats once a
    /// second) and cut its telemetry. A ground station that works the vehicle also sends
    /// commands, parameter or mission requests or PINGs (MAVSDK pings every 5 s, within the
    /// 10 s timeout), so it keeps its place. A listen-only ground station that sends nothing
    /// but heartbeats competes with strangers under rule 1; give it a `udpout` link.
    pub fn heard(&mut self, addr: SocketAddr, now: Instant, talked: bool) -> bool {
        self.expire(now);
        let timeout = self.timeout;
        if let Some(peer) = self.peers.iter_mut().find(|p| p.addr == addr) {
            peer.last_heard = peer.last_heard.max(now);
            if talked {
                peer.last_talked = Some(peer.last_talked.map_or(now, |t| t.max(now)));
            }
            return false;
        }
        if self.peers.len() >= self.capacity {
            let talking = |p: &Peer| {
                p.last_talked
                    .is_some_and(|t| now.saturating_duration_since(t) < timeout)
            };
            let quiet = self
                .peers
                .iter()
                .enumerate()
                .filter(|(_, p)| !talking(p))
                .min_by_key(|(_, p)| p.last_heard)
                .map(|(i, _)| i);
            let victim = match quiet {
                Some(i) => i,
                None if talked => match self
                    .peers
                    .iter()
                    .enumerate()
                    .min_by_key(|(_, p)| p.last_heard)
                    .map(|(i, _)| i)
                {
                    Some(i) => i,
                    None => return false,
                },
                None => return false,
            };
            self.peers.swap_remove(victim);
        }
        self.peers.push(Peer {
            addr,
            last_heard: now,
            last_talked: talked.then_some(now),
            next_sequence: 0,
        });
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
                port: 14550
            }
        );
        assert_eq!(
            parse("udpin:0.0.0.0:14540").unwrap(),
            Endpoint::UdpIn {
                host: "0.0.0.0".into(),
                port: 14540
            }
        );
        assert_eq!(
            parse("udpout:gcs.local:14550").unwrap(),
            Endpoint::UdpOut {
                host: "gcs.local".into(),
                port: 14550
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

    fn addr(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

    #[test]
    fn peers_expire_after_timeout_of_silence() {
        let t0 = Instant::now();
        let mut table = PeerTable::new(Duration::from_secs(10), MAX_PEERS);
        assert!(table.heard(addr(1), t0, false));
        assert!(table.heard(addr(2), t0 + Duration::from_secs(5), false));
        assert!(!table.heard(addr(1), t0 + Duration::from_secs(1), true));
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
        table.heard(addr(1), t0, true);
        table.heard(addr(2), t0, false);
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
        table.heard(addr(1), t0, false);
        table.heard(addr(2), t0 + Duration::from_millis(1), false);
        table.heard(addr(1), t0 + Duration::from_millis(2), false);
        table.heard(addr(3), t0 + Duration::from_millis(3), false);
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
        assert!(table.heard(gcs, ms(0), true));
        // 40 strangers, each a heartbeat every 100 ms for 5 s; the ground station a
        // heartbeat a second (the last thing it sent is long older than the strangers').
        for round in 0..50u64 {
            for s in 0..40u16 {
                table.heard(addr(100 + s), ms(round * 100 + u64::from(s)), false);
            }
            if round % 10 == 9 {
                table.heard(gcs, ms(round * 100 + 50), false);
            }
            assert!(table.get(gcs).is_some(), "evicted in round {round}");
            assert_eq!(table.len(), MAX_PEERS);
        }
        assert!(table.live(ms(5000)).contains(&gcs));
    }

    #[test]
    fn silent_ones_go_first_and_a_table_of_talkers_refuses_heartbeat_only_newcomers() {
        let t0 = Instant::now();
        let ms = |n: u64| t0 + Duration::from_millis(n);
        let mut table = PeerTable::new(DEFAULT_PEER_TIMEOUT, 3);
        table.heard(addr(1), ms(0), true);
        table.heard(addr(2), ms(1), false);
        table.heard(addr(3), ms(2), false);
        // Full: the heartbeat-only peer heard least recently (2) goes, not the older talker.
        table.heard(addr(3), ms(3), false);
        assert!(table.heard(addr(4), ms(4), false));
        let mut live = table.live(ms(4));
        live.sort();
        assert_eq!(live, vec![addr(1), addr(3), addr(4)]);
        // Everyone talks: a heartbeat-only newcomer is not added...
        table.heard(addr(3), ms(5), true);
        table.heard(addr(4), ms(6), true);
        assert!(!table.heard(addr(5), ms(7), false));
        assert!(table.get(addr(5)).is_none());
        // ...a talking one replaces the talker heard least recently (1).
        assert!(table.heard(addr(6), ms(8), true));
        let mut live = table.live(ms(8));
        live.sort();
        assert_eq!(live, vec![addr(3), addr(4), addr(6)]);
        // Talk older than the timeout no longer protects: 3 talked at 5 ms only.
        let later = ms(5) + DEFAULT_PEER_TIMEOUT;
        table.heard(addr(4), later, true);
        table.heard(addr(6), later, true);
        table.heard(addr(3), later, false);
        assert!(table.heard(addr(7), later, false));
        assert!(table.get(addr(3)).is_none());
    }
}
