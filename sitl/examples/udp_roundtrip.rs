//! The floor of a lockstep exchange on this machine: a bare UDP loopback round trip between
//! two processes, with datagrams of the HIL link's sizes (a sensor set of
//! [`SET_BYTES`] out, one `HIL_ACTUATOR_CONTROLS` of [`ANSWER_BYTES`] back), and nothing
//! else: no MAVLink, no model, no controller (docs/performance.md, "Lockstep").
//!
//! ```sh
//! cargo run --release -p balloon-sitl --example udp_roundtrip            # every mode
//! cargo run --release -p balloon-sitl --example udp_roundtrip -- 200000  # round trips a mode
//! ```
//!
//! The process re-executes itself as the responder (the autopilot's place); each mode is a
//! pair (how the pinger waits, how the responder waits):
//! - `block`: `recv_from` on a blocking socket (the kernel puts the thread to sleep).
//! - `spin`: a non-blocking socket polled in a loop (the thread never sleeps).
//! - `sim`: the simulator's wait today (`hil::SPIN_BEFORE_BLOCKING`: polled 0.5 ms, then
//!   blocking).
//! - `tokio-main`: the autopilot's wait today: `#[tokio::main]` (multi-thread runtime, one
//!   worker a core), the socket awaited in the future that `block_on` runs on the main
//!   thread, so the worker that polls epoll wakes the main thread.
//! - `tokio-spawned`: the same future spawned onto a worker (the thread that saw the
//!   readiness runs it).
//! - `tokio-current`: a current-thread runtime (one thread polls epoll and runs it).
//!
//! Prints the median, p99 and mean round trip, and the CPU time of each side per round trip
//! (user + system; a spinning side spends its whole wall time). Wall-clock figures for the
//! document, asserted by no test.

use std::net::{SocketAddr, UdpSocket};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Bytes of a sensor set (11 MAVLink 2 frames, the size `balloon-sim link` sends; strace).
const SET_BYTES: usize = 429;
/// Bytes of the answer (one `HIL_ACTUATOR_CONTROLS` frame).
const ANSWER_BYTES: usize = 93;
/// Round trips before the timed ones (caches, frequency, the peer's start).
const WARMUP: usize = 2_000;
/// How long the `sim` mode polls before it blocks (`balloon_sim::hil::SPIN_BEFORE_BLOCKING`).
const SIM_SPIN: Duration = balloon_sim::hil::SPIN_BEFORE_BLOCKING;

#[derive(Clone, Copy, PartialEq, Debug)]
enum Wait {
    Block,
    Spin,
    Sim,
    TokioMain,
    TokioSpawned,
    TokioCurrent,
}

impl Wait {
    fn name(self) -> &'static str {
        match self {
            Wait::Block => "block",
            Wait::Spin => "spin",
            Wait::Sim => "sim",
            Wait::TokioMain => "tokio-main",
            Wait::TokioSpawned => "tokio-spawned",
            Wait::TokioCurrent => "tokio-current",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        [
            Wait::Block,
            Wait::Spin,
            Wait::Sim,
            Wait::TokioMain,
            Wait::TokioSpawned,
            Wait::TokioCurrent,
        ]
        .into_iter()
        .find(|w| w.name() == s)
    }
}

/// One datagram on a std socket, waiting as `wait` says (`Block`, `Spin` or `Sim`).
fn recv_std(socket: &UdpSocket, buf: &mut [u8], wait: Wait) -> std::io::Result<usize> {
    match wait {
        Wait::Block => socket.recv(buf),
        Wait::Spin | Wait::Sim => {
            let until = Instant::now() + SIM_SPIN;
            loop {
                match socket.recv(buf) {
                    Ok(n) => return Ok(n),
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                        if wait == Wait::Sim && Instant::now() >= until {
                            socket.set_nonblocking(false)?;
                            let r = socket.recv(buf);
                            socket.set_nonblocking(true)?;
                            return r;
                        }
                        std::hint::spin_loop();
                    }
                    Err(e) => return Err(e),
                }
            }
        }
        _ => unreachable!("tokio modes have their own loop"),
    }
}

/// The process's user + system CPU so far, s.
fn cpu_s() -> f64 {
    // SAFETY: getrusage fills the struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(u.ru_utime) + t(u.ru_stime)
}

/// The responder: answers every datagram with `ANSWER_BYTES`, `total` times, then prints
/// its CPU time on stdout.
fn respond(socket: UdpSocket, wait: Wait, total: usize) {
    let answer = [0x5au8; ANSWER_BYTES];
    let t0 = cpu_s();
    match wait {
        Wait::Block | Wait::Spin | Wait::Sim => {
            socket.set_nonblocking(wait != Wait::Block).unwrap();
            let mut buf = [0u8; 2048];
            for _ in 0..total {
                recv_std(&socket, &mut buf, wait).unwrap();
                socket.send(&answer).unwrap();
            }
        }
        Wait::TokioMain | Wait::TokioSpawned | Wait::TokioCurrent => {
            let rt = if wait == Wait::TokioCurrent {
                tokio::runtime::Builder::new_current_thread()
            } else {
                tokio::runtime::Builder::new_multi_thread()
            }
            .enable_all()
            .build()
            .unwrap();
            socket.set_nonblocking(true).unwrap();
            let serve = async move {
                let socket = tokio::net::UdpSocket::from_std(socket).unwrap();
                let mut buf = vec![0u8; 65536];
                for _ in 0..total {
                    socket.recv(&mut buf).await.unwrap();
                    socket.send(&answer).await.unwrap();
                }
            };
            if wait == Wait::TokioSpawned {
                rt.block_on(async { tokio::spawn(serve).await.unwrap() });
            } else {
                rt.block_on(serve);
            }
        }
    }
    println!("{}", cpu_s() - t0);
}

fn percentile_us(sorted: &[Duration], p: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i].as_secs_f64() * 1e6
}

/// One mode: starts the responder process, times `n` round trips after the warm-up.
fn ping(pinger: Wait, responder: Wait, n: usize) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let local = socket.local_addr().unwrap();
    let peer_socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let peer: SocketAddr = peer_socket.local_addr().unwrap();
    drop(peer_socket); // the child binds the same port (free again; loopback only)
    let child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--respond",
            responder.name(),
            &peer.port().to_string(),
            &local.port().to_string(),
            &(WARMUP + n).to_string(),
        ])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    socket.connect(peer).unwrap();
    socket.set_nonblocking(pinger != Wait::Block).unwrap();
    let set = [0xa5u8; SET_BYTES];
    let mut buf = [0u8; 2048];
    // The child may not be bound yet: ping until the first answer.
    socket
        .set_read_timeout(Some(Duration::from_millis(20)))
        .unwrap();
    socket.set_nonblocking(false).unwrap();
    loop {
        let _ = socket.send(&set);
        if socket.recv(&mut buf).is_ok() {
            break;
        }
    }
    socket.set_read_timeout(None).unwrap();
    socket.set_nonblocking(pinger != Wait::Block).unwrap();
    let mut times = Vec::with_capacity(n);
    let mut cpu0 = 0.0;
    let mut wall0 = Instant::now();
    for i in 1..WARMUP + n {
        if i == WARMUP {
            cpu0 = cpu_s();
            wall0 = Instant::now();
        }
        let t = Instant::now();
        socket.send(&set).unwrap();
        recv_std(&socket, &mut buf, pinger).unwrap();
        if i >= WARMUP {
            times.push(t.elapsed());
        }
    }
    let wall = wall0.elapsed().as_secs_f64();
    let cpu = cpu_s() - cpu0;
    let out = child.wait_with_output().unwrap();
    let child_cpu: f64 = String::from_utf8_lossy(&out.stdout)
        .trim()
        .parse()
        .unwrap_or(f64::NAN);
    times.sort();
    let k = times.len() as f64;
    println!(
        "{:>6} <-> {:<14} median {:6.1} us  p99 {:6.1} us  mean {:6.1} us  \
         CPU/round trip: pinger {:5.1} us, responder {:5.1} us",
        pinger.name(),
        responder.name(),
        percentile_us(&times, 0.5),
        percentile_us(&times, 0.99),
        wall / k * 1e6,
        cpu / k * 1e6,
        child_cpu / (WARMUP + n) as f64 * 1e6,
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--respond") {
        let wait = Wait::parse(&args[2]).expect("responder mode");
        let port: u16 = args[3].parse().expect("port");
        let back: u16 = args[4].parse().expect("pinger port");
        let total: usize = args[5].parse().expect("count");
        let socket = UdpSocket::bind(("127.0.0.1", port)).unwrap();
        socket.connect(("127.0.0.1", back)).unwrap();
        // The first ping (the start handshake) is answered as well.
        respond(socket, wait, total);
        return;
    }
    let n: usize = match args.get(1) {
        None => 100_000,
        Some(s) => match s.parse() {
            Ok(n) if n > 0 => n,
            _ => {
                eprintln!("udp_roundtrip: round trips must be a positive integer, got {s:?}");
                std::process::exit(2);
            }
        },
    };
    println!(
        "UDP loopback round trip, {SET_BYTES} B out / {ANSWER_BYTES} B back, {n} round trips a mode \
         after {WARMUP}, two processes"
    );
    for (p, r) in [
        (Wait::Block, Wait::Block),
        (Wait::Spin, Wait::Spin),
        (Wait::Sim, Wait::Block),
        (Wait::Sim, Wait::TokioMain),
        (Wait::Sim, Wait::TokioSpawned),
        (Wait::Sim, Wait::TokioCurrent),
        (Wait::Sim, Wait::Spin),
        (Wait::Block, Wait::TokioMain),
    ] {
        ping(p, r, n);
    }
}
