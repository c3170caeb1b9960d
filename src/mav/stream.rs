//! The byte-stream transports of a link: a TCP server (`tcpin`), a TCP client (`tcpout`) and a
//! serial device (`serial`). Owns their connections and nothing else: bytes in and out, each
//! connection's open and close. Framing is the link's ([`super::codec::StreamDecoder`]).
//!
//! Every connection is a peer, keyed by its remote address (a serial device by
//! [`SERIAL_PEER`]). Each has a reader and a writer in one task; what it reads goes into one
//! channel as [`StreamEvent::Data`], what the link sends goes through a bounded queue per
//! connection ([`WRITE_QUEUE`]), so a slow or stalled client (a radio at 57600 baud, a TCP peer
//! that stopped reading) loses its own frames and never holds up the vehicle's loop or the
//! other clients.
//!
//! Nothing here is fatal after start: a `tcpout` peer that refuses or drops the connection,
//! and a serial device that is missing or vanishes (a USB radio unplugged), are reported as
//! [`StreamEvent::Down`] once and retried every [`RETRY_PERIOD`]; a `tcpin` client that goes is
//! [`StreamEvent::Closed`]. Only binding the `tcpin` listener can fail at start.
//!
//! Serial: raw 8N1 at the URL's baud rate, no flow control (what SiK radios and USB telemetry
//! links use); MAVLink's own framing and CRC find the frames in the byte stream.
//!
//! Known limitations: no hardware flow control (RTS/CTS) option; a `tcpin` server accepts at
//! most [`super::endpoint::MAX_PEERS`] clients (more are closed at once, and reported).

use std::collections::BTreeMap;
use std::io;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;

use super::endpoint::{MAX_PEERS, resolve};

/// The peer address of a serial device (it has no network address; one device is one peer).
pub const SERIAL_PEER: SocketAddr = SocketAddr::V4(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, 0));

/// How long a `tcpout` link waits before connecting again, and a serial link before reopening
/// its device: often enough to be back within a heartbeat or two, rarely enough not to spin.
pub const RETRY_PERIOD: Duration = Duration::from_secs(1);

/// Frames queued for one connection before new ones are dropped: about ten seconds of default
/// telemetry, so a radio link that is merely slow does not lose frames, one that is stalled
/// does not grow without bound.
pub const WRITE_QUEUE: usize = 256;

/// Received chunks and connection events waiting for the link.
const EVENT_QUEUE: usize = 1024;

/// Bytes read at once from a connection.
const READ_CHUNK: usize = 4096;

/// What happened on a stream transport.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StreamEvent {
    /// A connection is up: a `tcpin` client connected, `tcpout` connected, the serial device
    /// opened.
    Up {
        /// The peer.
        peer: SocketAddr,
        /// For the operator ("client 10.0.0.2:51234 connected").
        text: String,
    },
    /// Bytes from a peer.
    Data {
        /// The peer.
        peer: SocketAddr,
        /// The bytes, in arrival order.
        bytes: Vec<u8>,
    },
    /// A `tcpin` client went (or was refused).
    Closed {
        /// The peer.
        peer: SocketAddr,
        /// For the operator.
        text: String,
    },
    /// A `tcpout` or serial connection is down (lost, refused, device missing): retried every
    /// [`RETRY_PERIOD`]; said once per outage.
    Down {
        /// The peer it had (or [`SERIAL_PEER`]).
        peer: SocketAddr,
        /// For the operator.
        text: String,
    },
}

/// The open connections: their write queues, in the order they connected.
type Writers = Arc<Mutex<BTreeMap<SocketAddr, mpsc::Sender<Vec<u8>>>>>;

/// One stream transport with its background tasks (stopped when it is dropped).
#[derive(Debug)]
pub struct StreamIo {
    events: tokio::sync::Mutex<mpsc::Receiver<StreamEvent>>,
    writers: Writers,
    /// The listener's address (`tcpin`); unspecified otherwise.
    local: SocketAddr,
    task: JoinHandle<()>,
}

impl Drop for StreamIo {
    fn drop(&mut self) {
        // The connection tasks are children of this one through their channels: when the
        // accept / connect loop goes, the writers go with it, and each connection ends at
        // its next send or read.
        self.task.abort();
        if let Ok(mut w) = self.writers.lock() {
            w.clear();
        }
    }
}

impl StreamIo {
    /// `tcpin:ADDR:PORT`: binds the listener now (the only error), accepts clients from then on.
    pub async fn tcp_in(host: &str, port: u16) -> io::Result<Self> {
        let listener = TcpListener::bind(resolve(host, port).await?).await?;
        let local = listener.local_addr()?;
        let (tx, rx) = mpsc::channel(EVENT_QUEUE);
        let writers = Writers::default();
        let task = tokio::spawn(accept_loop(listener, tx, writers.clone()));
        Ok(Self::new(rx, writers, local, task))
    }

    /// `tcpout:HOST:PORT`: connects in the background, again after every loss.
    pub fn tcp_out(host: &str, port: u16) -> Self {
        let (tx, rx) = mpsc::channel(EVENT_QUEUE);
        let writers = Writers::default();
        let task = tokio::spawn(connect_loop(host.to_string(), port, tx, writers.clone()));
        Self::new(rx, writers, unspecified(), task)
    }

    /// `serial:DEVICE:BAUD`: opens the device in the background, again after every loss.
    pub fn serial(device: &str, baud: u32) -> Self {
        let (tx, rx) = mpsc::channel(EVENT_QUEUE);
        let writers = Writers::default();
        let task = tokio::spawn(serial_loop(device.to_string(), baud, tx, writers.clone()));
        Self::new(rx, writers, unspecified(), task)
    }

    fn new(
        rx: mpsc::Receiver<StreamEvent>,
        writers: Writers,
        local: SocketAddr,
        task: JoinHandle<()>,
    ) -> Self {
        Self {
            events: tokio::sync::Mutex::new(rx),
            writers,
            local,
            task,
        }
    }

    /// The listening address (`tcpin`, the real port when 0 was asked), else `0.0.0.0:0`.
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// The next event. Cancel-safe (an event is taken from the channel only when returned).
    pub async fn next(&self) -> Option<StreamEvent> {
        self.events.lock().await.recv().await
    }

    /// The peers connected now, in address order.
    pub fn connected(&self) -> Vec<SocketAddr> {
        lock(&self.writers).keys().copied().collect()
    }

    /// Queues `bytes` (one frame) for `peer`. Fails if the peer is not connected or its queue
    /// is full (the frame is dropped: see the module docs).
    pub fn send(&self, peer: SocketAddr, bytes: Vec<u8>) -> io::Result<()> {
        let writers = lock(&self.writers);
        let Some(w) = writers.get(&peer) else {
            return Err(io::Error::new(
                io::ErrorKind::NotConnected,
                format!("{peer} is not connected"),
            ));
        };
        w.try_send(bytes).map_err(|e| match e {
            mpsc::error::TrySendError::Full(_) => io::Error::new(
                io::ErrorKind::WouldBlock,
                format!("{peer}: {WRITE_QUEUE} frames queued, frame dropped"),
            ),
            mpsc::error::TrySendError::Closed(_) => {
                io::Error::new(io::ErrorKind::NotConnected, format!("{peer} disconnected"))
            }
        })
    }
}

fn unspecified() -> SocketAddr {
    SERIAL_PEER
}

fn lock(w: &Writers) -> std::sync::MutexGuard<'_, BTreeMap<SocketAddr, mpsc::Sender<Vec<u8>>>> {
    w.lock().unwrap_or_else(|e| e.into_inner())
}

async fn accept_loop(listener: TcpListener, events: mpsc::Sender<StreamEvent>, writers: Writers) {
    loop {
        let (socket, peer) = match listener.accept().await {
            Ok(x) => x,
            Err(e) => {
                // Out of descriptors and the like: pass, try again shortly.
                tracing::warn!("tcpin accept failed: {e}");
                tokio::time::sleep(RETRY_PERIOD).await;
                continue;
            }
        };
        if lock(&writers).len() >= MAX_PEERS {
            drop(socket);
            let text = format!("TCP client {peer} refused: {MAX_PEERS} clients connected");
            let _ = events.send(StreamEvent::Closed { peer, text }).await;
            continue;
        }
        let _ = socket.set_nodelay(true);
        let (tx, rx) = mpsc::channel(WRITE_QUEUE);
        lock(&writers).insert(peer, tx);
        let text = format!("TCP client {peer} connected");
        if events.send(StreamEvent::Up { peer, text }).await.is_err() {
            return;
        }
        let (events, writers) = (events.clone(), writers.clone());
        tokio::spawn(async move {
            let why = serve(socket, peer, rx, &events).await;
            lock(&writers).remove(&peer);
            let text = format!("TCP client {peer} disconnected: {why}");
            let _ = events.send(StreamEvent::Closed { peer, text }).await;
        });
    }
}

async fn connect_loop(
    host: String,
    port: u16,
    events: mpsc::Sender<StreamEvent>,
    writers: Writers,
) {
    // Said once per outage, not every second.
    let mut down_said = false;
    let mut last_peer = unspecified();
    loop {
        let attempt = async {
            let addr = resolve(&host, port).await?;
            TcpStream::connect(addr).await.map(|s| (s, addr))
        };
        match attempt.await {
            Ok((socket, peer)) => {
                let _ = socket.set_nodelay(true);
                last_peer = peer;
                let up = format!("tcpout:{host}:{port}: connected to {peer}");
                let lost = |why: String| {
                    format!(
                        "tcpout:{host}:{port}: connection lost ({why}); reconnecting every {} s",
                        RETRY_PERIOD.as_secs()
                    )
                };
                if !serve_connection(socket, peer, up, lost, &events, &writers).await {
                    return;
                }
                down_said = true;
            }
            Err(e) if !down_said => {
                down_said = true;
                let text = format!(
                    "tcpout:{host}:{port}: cannot connect ({e}); retrying every {} s",
                    RETRY_PERIOD.as_secs()
                );
                let peer = last_peer;
                if events.send(StreamEvent::Down { peer, text }).await.is_err() {
                    return;
                }
            }
            Err(_) => {}
        }
        if events.is_closed() {
            return;
        }
        tokio::time::sleep(RETRY_PERIOD).await;
    }
}

async fn serial_loop(
    device: String,
    baud: u32,
    events: mpsc::Sender<StreamEvent>,
    writers: Writers,
) {
    use tokio_serial::SerialPortBuilderExt;
    let peer = SERIAL_PEER;
    let mut down_said = false;
    loop {
        let opened = tokio_serial::new(&device, baud)
            .data_bits(tokio_serial::DataBits::Eight)
            .parity(tokio_serial::Parity::None)
            .stop_bits(tokio_serial::StopBits::One)
            .flow_control(tokio_serial::FlowControl::None)
            .open_native_async();
        match opened {
            Ok(port) => {
                let up = format!("serial {device} open at {baud} baud");
                let lost = |why: String| {
                    format!(
                        "serial {device}: device lost ({why}); reopening every {} s",
                        RETRY_PERIOD.as_secs()
                    )
                };
                if !serve_connection(port, peer, up, lost, &events, &writers).await {
                    return;
                }
                down_said = true;
            }
            Err(e) if !down_said => {
                down_said = true;
                let text = format!(
                    "serial {device}: cannot open ({e}); retrying every {} s",
                    RETRY_PERIOD.as_secs()
                );
                if events.send(StreamEvent::Down { peer, text }).await.is_err() {
                    return;
                }
            }
            Err(_) => {}
        }
        if events.is_closed() {
            return;
        }
        tokio::time::sleep(RETRY_PERIOD).await;
    }
}

/// Moves bytes both ways on one connection until it ends; the reason it ended.
/// One connection of an outgoing link (tcpout, serial) from up to down: its writer
/// registered while it lasts, `up` said when it opens and `lost(why)` when it ends. Returns
/// `false` when nobody listens to the events any more (the link is shutting down).
async fn serve_connection<S: AsyncRead + AsyncWrite + Unpin>(
    stream: S,
    peer: SocketAddr,
    up: String,
    lost: impl FnOnce(String) -> String,
    events: &mpsc::Sender<StreamEvent>,
    writers: &Writers,
) -> bool {
    let (tx, rx) = mpsc::channel(WRITE_QUEUE);
    lock(writers).insert(peer, tx);
    if events
        .send(StreamEvent::Up { peer, text: up })
        .await
        .is_err()
    {
        lock(writers).remove(&peer);
        return false;
    }
    let why = serve(stream, peer, rx, events).await;
    lock(writers).remove(&peer);
    let _ = events
        .send(StreamEvent::Down {
            peer,
            text: lost(why),
        })
        .await;
    true
}

async fn serve<S: AsyncRead + AsyncWrite + Unpin>(
    mut stream: S,
    peer: SocketAddr,
    mut out: mpsc::Receiver<Vec<u8>>,
    events: &mpsc::Sender<StreamEvent>,
) -> String {
    let mut buf = vec![0u8; READ_CHUNK];
    loop {
        tokio::select! {
            read = stream.read(&mut buf) => match read {
                Ok(0) => return "closed by the peer".into(),
                Ok(n) => {
                    let bytes = buf[..n].to_vec();
                    if events.send(StreamEvent::Data { peer, bytes }).await.is_err() {
                        return "link closed".into();
                    }
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return e.to_string(),
            },
            frame = out.recv() => match frame {
                Some(bytes) => {
                    if let Err(e) = stream.write_all(&bytes).await {
                        return e.to_string();
                    }
                }
                None => return "link closed".into(),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn tcpin_serves_several_clients_and_reports_each_one_leaving() {
        let io = StreamIo::tcp_in("127.0.0.1", 0).await.unwrap();
        let addr = io.local_addr();
        let mut a = TcpStream::connect(addr).await.unwrap();
        let b = TcpStream::connect(addr).await.unwrap();
        let mut ups = Vec::new();
        while ups.len() < 2 {
            if let Some(StreamEvent::Up { peer, .. }) = io.next().await {
                ups.push(peer);
            }
        }
        assert_eq!(io.connected().len(), 2);
        a.write_all(b"abc").await.unwrap();
        let Some(StreamEvent::Data { peer, bytes }) = io.next().await else {
            panic!()
        };
        assert_eq!(bytes, b"abc");
        io.send(peer, b"xyz".to_vec()).unwrap();
        let mut got = [0u8; 3];
        a.read_exact(&mut got).await.unwrap();
        assert_eq!(&got, b"xyz");
        drop(b);
        let Some(StreamEvent::Closed { peer: gone, text }) = io.next().await else {
            panic!()
        };
        assert_ne!(gone, peer);
        assert!(text.contains("disconnected"), "{text}");
        assert_eq!(io.connected(), vec![peer]);
        assert!(
            io.send(gone, vec![1]).is_err(),
            "a gone client is not sent to"
        );
    }

    #[tokio::test]
    async fn tcpout_reports_a_missing_peer_once_and_connects_when_it_appears() {
        // A port that was free a moment ago: nothing listens yet.
        let probe = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let port = probe.local_addr().unwrap().port();
        drop(probe);
        let io = StreamIo::tcp_out("127.0.0.1", port);
        let Some(StreamEvent::Down { text, .. }) = io.next().await else {
            panic!()
        };
        assert!(text.contains("cannot connect"), "{text}");
        let listener = TcpListener::bind(("127.0.0.1", port)).await.unwrap();
        let (mut server_side, _) = listener.accept().await.unwrap();
        let Some(StreamEvent::Up { peer, .. }) = io.next().await else {
            panic!("no Up after the listener appeared")
        };
        io.send(peer, b"hb".to_vec()).unwrap();
        let mut got = [0u8; 2];
        server_side.read_exact(&mut got).await.unwrap();
        assert_eq!(&got, b"hb");
        // The peer goes: Down, then back when it listens again.
        drop(server_side);
        let Some(StreamEvent::Down { text, .. }) = io.next().await else {
            panic!()
        };
        assert!(text.contains("connection lost"), "{text}");
        let (_again, _) = listener.accept().await.unwrap();
        assert!(matches!(io.next().await, Some(StreamEvent::Up { .. })));
    }
}
