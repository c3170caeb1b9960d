//! The hardware-in-the-loop link, the simulator's end: the simulator stands in for the
//! vehicle's sensors and blower, the autopilot flies it over MAVLink 2 in lockstep, on UDP
//! ([`UdpTransport`], one datagram per set) or a byte stream (`tcpin`, `tcpout`, `serial`:
//! [`StreamTransport`], the autopilot's own transports from `balloon-link`).
//!
//! The wire contract (messages, order, names, units, identities, clamping) is the
//! `balloon-hil` crate's (`crates/hil/src/lib.rs`, written for both ends). This module
//! converts the model's outputs and the sensor model's readings to the contract's types
//! ([`contract_set`]) and runs the socket loop ([`run_link`]) around it.
//!
//! # Lockstep
//! Every step the simulator sends one set ([`balloon_hil::sensor_messages`], one datagram)
//! and waits for the `HIL_ACTUATOR_CONTROLS` whose `time_usec` equals that set's
//! `HIL_SENSOR.time_usec`; answers with any other time (late answers to a resent set, say)
//! are ignored. It then applies the command (held until the next answer; a release is
//! latched, and so is a cut-down, `controls[2]`: the pod separates, [`Simulator::cut`]) and
//! advances one step. With no answer within [`RESEND_AFTER`] (0.5 s) of wall
//! time it resends the same set (same readings, same time; fresh sequence numbers) and
//! keeps waiting, forever (the autopilot may not be up yet). A line goes to stderr once
//! when waiting begins and once when the answer arrives again. Because the sensor noise is
//! drawn once per set and nothing depends on wall time, a link run is deterministic: the
//! same configuration and the same answers give the same flight, however slow the peer.
//!
//! With a speed factor X (1 = real time), sim time never runs ahead of X times the wall
//! time since the first set; without one the link runs as fast as the autopilot answers.
//!
//! GPS, pressures, temperatures, flow, load cell, inclinometer and IMU in a set come from
//! [`SensorModel::measure`] (noise and bias as configured), never the truth; only
//! `HIL_STATE_QUATERNION` carries the truth ([`contract_set`]).
//!
//! The conversion [`contract_set`] is pure and separate from the socket loop
//! [`run_link`] (UDP, its socket from the caller) / [`run_link_over`] (any [`Transport`]).

use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use balloon_hil::dialect::MavMessage;
use balloon_hil::{SensorSet, TruthState};
use nalgebra::UnitQuaternion;

use crate::model::{Actuators, Outputs, Phase};
use crate::sensors::{SensorModel, SensorReadings};
use crate::sim::Simulator;

pub use balloon_hil::{COMPONENT_ID, DEFAULT_PORT, SYSTEM_ID};

/// Wall time after which an unanswered set is sent again.
pub const RESEND_AFTER: Duration = Duration::from_millis(500);

/// The contract's view of one instant: the readings as the [`SensorSet`] (the sensor
/// model's, with noise), the truth as the [`TruthState`] (attitude as a quaternion from the
/// model's roll, pitch, yaw; position as the sensor model's noise-free lat/lon).
pub fn contract_set(out: &Outputs, readings: &SensorReadings) -> (SensorSet, TruthState) {
    let r = readings;
    let sensors = SensorSet {
        time_us: balloon_hil::time_usec(out.time_s),
        static_pressure_pa: r.static_pressure_pa,
        dp_pa: r.dp_pa,
        ambient_temperature_k: r.ambient_temperature_k,
        helium_temperature_k: r.helium_temperature_k,
        air_temperature_k: r.air_temperature_k,
        blower_flow_kgs: r.blower_flow_kgs,
        cable_tension_n: r.cable_tension_n,
        pod_theta_rad: r.pod_theta_rad,
        pod_phi_rad: r.pod_phi_rad,
        latitude_deg: r.latitude_deg,
        longitude_deg: r.longitude_deg,
        gps_altitude_m: r.gps_altitude_m,
        gps_velocity_ned_mps: r.gps_velocity_ned_mps,
        gnss_fix: r.gnss_fix,
        imu: r.imu.map(|i| balloon_hil::ImuReading {
            accel_frd_mps2: i.accel_frd_mps2,
            gyro_frd_rps: i.gyro_frd_rps,
            mag_frd_gauss: i.mag_frd_gauss,
        }),
        utc_unix_us: Some(balloon_physics::utc::Utc::from_unix_s(out.utc_unix_s).unix_us()),
        battery: Some(balloon_hil::BatteryReading {
            voltage_v: out.battery_voltage_v,
            current_a: out.battery_current_a,
            remaining: out.battery_soc,
        }),
    };
    let [roll, pitch, yaw] = out.attitude_rpy_rad;
    let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
    let truth = TruthState {
        attitude_quaternion_wxyz: [q.w, q.i, q.j, q.k],
        body_rates_rps: out.body_rates_rps,
        altitude_m: out.altitude_m,
        velocity_ned_mps: out.velocity_ned_mps,
        latitude_deg: r.latitude_deg,
        longitude_deg: r.longitude_deg,
    };
    (sensors, truth)
}

/// The answer to the set of `time_us` among `msgs`, as the model's actuators, the release
/// flag and the cut-down flag; `None` if they hold no such answer.
fn answer_in(msgs: &[MavMessage], time_us: u64) -> Option<(Actuators, bool, bool)> {
    msgs.iter()
        .filter_map(balloon_hil::parse_actuators)
        .find(|c| c.time_us == time_us)
        .map(|c| {
            let actuators = Actuators {
                blower_cmd_kgs: c.blower_cmd_kgs,
            };
            (actuators, c.release, c.cut)
        })
}

/// How the link runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkOptions {
    /// The autopilot's address on UDP ([`run_link`]); a [`Transport`] knows its own peer.
    pub peer: SocketAddr,
    /// Pacing: `Some(x)` keeps sim time at most `x` times the wall time since the first
    /// set (1 = real time); `None` runs as fast as the autopilot answers.
    pub speed: Option<f64>,
    /// Sim time to run for, s (rounded to whole steps); `None` runs until a burst or the
    /// pod's landing after a cut-down.
    pub duration_s: Option<f64>,
    /// Wall time after which an unanswered set is sent again ([`RESEND_AFTER`]).
    pub resend_after: Duration,
}

impl LinkOptions {
    pub fn new(peer: SocketAddr) -> Self {
        Self {
            peer,
            speed: None,
            duration_s: None,
            resend_after: RESEND_AFTER,
        }
    }
}

/// Why a link run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkEnd {
    /// The configured duration was reached.
    Duration,
    /// The envelope burst.
    Burst,
    /// The pod landed after a cut-down.
    Landed,
}

/// What a link run did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkSummary {
    pub end: LinkEnd,
    /// Sets answered (one per simulated instant, the initial one included).
    pub sets: u64,
    /// Model steps taken.
    pub steps: u64,
    /// Sets sent again for want of an answer.
    pub resends: u64,
    /// Datagrams received that were not the awaited answer (other messages, stale
    /// answers, garbage).
    pub ignored: u64,
    /// Sim time at which the launch hold was released, s.
    pub released_at_s: Option<f64>,
    /// Sim time of the cut-down, s.
    pub cut_at_s: Option<f64>,
    /// Where the pod landed after a cut-down.
    pub landing: Option<crate::descent::Landing>,
}

/// Failures of the link (socket errors; bad input from the peer is ignored, not an error).
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("sending to the autopilot at {peer}: {source}")]
    Send { peer: String, source: io::Error },
    #[error("opening the link {endpoint}: {source}")]
    Open { endpoint: String, source: io::Error },
    #[error("receiving from the autopilot: {0}")]
    Receive(io::Error),
    #[error("{0}")]
    Callback(io::Error),
}

/// How long a wait for the answer polls before it blocks. An answer usually comes within
/// tens of microseconds; polling keeps this core out of its idle states, whose wake-up
/// latency otherwise halves the lockstep rate on an idle machine (docs/performance.md).
pub const SPIN_BEFORE_BLOCKING: Duration = Duration::from_micros(500);

/// One datagram from `socket`, which the link keeps non-blocking: polled for up to `spin`,
/// then a blocking read with the socket's read timeout (the only time the mode changes).
fn recv_spinning(socket: &UdpSocket, buf: &mut [u8], spin: Duration) -> io::Result<usize> {
    let until = Instant::now() + spin;
    loop {
        match socket.recv_from(buf) {
            Ok((n, _)) => return Ok(n),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock && Instant::now() < until => {
                std::hint::spin_loop();
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
            Err(e) => return Err(e),
        }
    }
    socket.set_nonblocking(false)?;
    let r = socket.recv_from(buf).map(|(n, _)| n);
    socket.set_nonblocking(true)?;
    r
}

/// Puts the caller's socket back into blocking mode when the link ends, however it ends.
struct BlockingOnDrop<'a>(&'a UdpSocket);

impl Drop for BlockingOnDrop<'_> {
    fn drop(&mut self) {
        let _ = self.0.set_nonblocking(false);
    }
}

fn is_transient(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::ConnectionRefused
            | io::ErrorKind::ConnectionReset
            | io::ErrorKind::WouldBlock
            | io::ErrorKind::TimedOut
            | io::ErrorKind::Interrupted
    )
}

/// What the lockstep loop sends on and receives from: UDP ([`UdpTransport`]) or a byte
/// stream (`tcpin`, `tcpout`, `serial`: [`StreamTransport`]).
pub trait Transport {
    /// Sends one set's frames (one datagram on UDP). A peer that is not there yet is not an
    /// error: the set is resent.
    fn send(&mut self, bytes: &[u8]) -> Result<(), LinkError>;
    /// Waits until `until` at most for something from the autopilot: `None` if nothing came,
    /// else the messages it completed (possibly none: garbage, a frame cut in two).
    fn recv(&mut self, until: Instant) -> Result<Option<Vec<MavMessage>>, LinkError>;
    /// The autopilot's address, for the operator.
    fn peer(&self) -> String;
}

/// The UDP transport: one datagram per set to `peer`, answers from anywhere on `socket`
/// (non-blocking while the link runs, polled for [`SPIN_BEFORE_BLOCKING`] before blocking).
pub struct UdpTransport<'a> {
    socket: &'a UdpSocket,
    peer: SocketAddr,
    buf: [u8; 2048],
}

impl<'a> UdpTransport<'a> {
    /// `socket` in non-blocking mode with a read timeout of a fifth of `resend_after` (one
    /// system call for the run, not one per step); the caller puts it back in blocking mode
    /// ([`run_link`] does).
    pub fn new(
        socket: &'a UdpSocket,
        peer: SocketAddr,
        resend_after: Duration,
    ) -> io::Result<Self> {
        socket.set_read_timeout(Some((resend_after / 5).max(Duration::from_millis(1))))?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            peer,
            buf: [0; 2048],
        })
    }
}

impl Transport for UdpTransport<'_> {
    fn send(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        match self.socket.send_to(bytes, self.peer) {
            Ok(_) => Ok(()),
            // An ICMP "port unreachable" from an earlier datagram (the autopilot is not up
            // yet) may surface here: not fatal, the set is resent.
            Err(e) if is_transient(&e) => Ok(()),
            Err(source) => Err(LinkError::Send {
                peer: self.peer.to_string(),
                source,
            }),
        }
    }

    fn recv(&mut self, _until: Instant) -> Result<Option<Vec<MavMessage>>, LinkError> {
        // The read timeout bounds the wait (the caller checks its deadline after it).
        match recv_spinning(self.socket, &mut self.buf, SPIN_BEFORE_BLOCKING) {
            Ok(n) => Ok(Some(balloon_hil::decode_datagram(&self.buf[..n]))),
            Err(e) if is_transient(&e) => Ok(None),
            Err(e) => Err(LinkError::Receive(e)),
        }
    }

    fn peer(&self) -> String {
        self.peer.to_string()
    }
}

/// A byte-stream transport (`tcpin:ADDR:PORT`, `tcpout:HOST:PORT`, `serial:DEVICE:BAUD`):
/// the autopilot's own transports ([`balloon_link::stream::StreamIo`]: reconnects, a vanished
/// peer or device reported on stderr, not fatal) on a one-thread tokio runtime, frames found
/// in the stream by [`balloon_hil::FrameBuffer`]. A set goes to every connected peer (one
/// autopilot, normally); with none connected it is dropped and resent as on UDP.
pub struct StreamTransport {
    io: balloon_link::stream::StreamIo,
    frames: balloon_hil::FrameBuffer,
    what: String,
    // Last: dropped after `io`, whose tasks it runs.
    rt: tokio::runtime::Runtime,
}

impl StreamTransport {
    /// Opens `endpoint` (a `tcpin` listener binds now: its error is the only one; `tcpout`
    /// and `serial` connect in the background). UDP endpoints are [`UdpTransport`]'s.
    pub fn open(endpoint: &balloon_link::Endpoint) -> Result<Self, LinkError> {
        use balloon_link::Endpoint as E;
        use balloon_link::stream::StreamIo;
        let what = endpoint.to_string();
        let open_error = |source| LinkError::Open {
            endpoint: what.clone(),
            source,
        };
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .map_err(open_error)?;
        let io = match endpoint {
            E::TcpIn { host, port, .. } => rt
                .block_on(StreamIo::tcp_in(host, *port))
                .map_err(open_error)?,
            E::TcpOut { host, port, .. } => {
                let _in_runtime = rt.enter();
                StreamIo::tcp_out(host, *port)
            }
            E::Serial { device, baud, .. } => {
                let _in_runtime = rt.enter();
                StreamIo::serial(device, *baud)
            }
            E::UdpIn { .. } | E::UdpOut { .. } => {
                return Err(open_error(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    "not a byte stream: UDP is UdpTransport's",
                )));
            }
        };
        let what = match endpoint {
            E::TcpIn { .. } => format!("tcpin:{}", io.local_addr()),
            _ => what,
        };
        Ok(Self {
            io,
            frames: balloon_hil::FrameBuffer::new(),
            what,
            rt,
        })
    }

    /// The listening address of a `tcpin` transport (the real port when 0 was asked).
    pub fn local_addr(&self) -> SocketAddr {
        self.io.local_addr()
    }
}

impl Transport for StreamTransport {
    fn send(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        for peer in self.io.connected() {
            // A full queue or a peer that just went: the set is resent.
            let _ = self.io.send(peer, bytes.to_vec());
        }
        Ok(())
    }

    fn recv(&mut self, until: Instant) -> Result<Option<Vec<MavMessage>>, LinkError> {
        use balloon_link::stream::StreamEvent;
        let deadline = tokio::time::Instant::from_std(until);
        let event = self
            .rt
            .block_on(async { tokio::time::timeout_at(deadline, self.io.next()).await });
        match event {
            Err(_elapsed) => Ok(None),
            Ok(None) => Err(LinkError::Receive(io::Error::other(format!(
                "{}: the transport stopped",
                self.what
            )))),
            Ok(Some(StreamEvent::Data { bytes, .. })) => Ok(Some(self.frames.push(&bytes))),
            Ok(Some(
                StreamEvent::Up { text, .. }
                | StreamEvent::Closed { text, .. }
                | StreamEvent::Down { text, .. },
            )) => {
                eprintln!("balloon-sim: {text}");
                // A new connection starts a new byte stream.
                self.frames = balloon_hil::FrameBuffer::new();
                Ok(None)
            }
        }
    }

    fn peer(&self) -> String {
        self.what.clone()
    }
}

/// Runs the simulator against the autopilot at `opts.peer` over `socket` (bound by the
/// caller; non-blocking while the link runs, blocking again when it returns), in lockstep,
/// until the duration or a burst.
///
/// `on_instant` is called once per simulated instant, after the autopilot's answer for it
/// has been applied and before the step (so `sim.actuators` is the command held over the
/// coming step), and once more after a step that ended in a burst. The caller writes its
/// CSV rows there.
pub fn run_link(
    sim: &mut Simulator,
    sensors: &mut SensorModel,
    socket: &UdpSocket,
    opts: &LinkOptions,
    on_instant: impl FnMut(&Simulator) -> io::Result<()>,
) -> Result<LinkSummary, LinkError> {
    // Blocking again afterwards, however the link ends.
    let _restore = BlockingOnDrop(socket);
    let mut udp =
        UdpTransport::new(socket, opts.peer, opts.resend_after).map_err(LinkError::Receive)?;
    run_link_over(sim, sensors, &mut udp, opts, on_instant)
}

/// [`run_link`] over any [`Transport`] (`opts.peer` is not used: the transport knows its
/// peer).
pub fn run_link_over(
    sim: &mut Simulator,
    sensors: &mut SensorModel,
    transport: &mut impl Transport,
    opts: &LinkOptions,
    mut on_instant: impl FnMut(&Simulator) -> io::Result<()>,
) -> Result<LinkSummary, LinkError> {
    let steps = opts
        .duration_s
        .map(|d| (d / sim.step_s()).round().max(0.0) as u64);
    let mut sequence = 0u8;
    let mut summary = LinkSummary {
        end: LinkEnd::Duration,
        sets: 0,
        steps: 0,
        resends: 0,
        ignored: 0,
        released_at_s: None,
        cut_at_s: None,
        landing: None,
    };
    if sim.state.phase != Phase::Held {
        summary.released_at_s = Some(sim.time_s());
    }
    let mut start: Option<Instant> = None;
    let mut waiting = false;
    loop {
        // Pacing: never let sim time run ahead of speed x wall time.
        if let Some(speed) = opts.speed {
            let t0 = *start.get_or_insert_with(Instant::now);
            let due = Duration::from_secs_f64((sim.time_s() / speed).max(0.0));
            let elapsed = t0.elapsed();
            if due > elapsed {
                std::thread::sleep(due - elapsed);
            }
        }

        let out = sim.outputs();
        let readings = sensors.measure(&out);
        let (sensor_set, truth) = contract_set(&out, &readings);
        let set = balloon_hil::sensor_messages(&sensor_set, &truth);
        let t_us = sensor_set.time_us;
        // Fresh sequence numbers on every send, resends included.
        let send = |transport: &mut dyn Transport, sequence: &mut u8| {
            transport.send(&balloon_hil::encode_set(&set, sequence))
        };
        send(transport, &mut sequence)?;
        let mut deadline = Instant::now() + opts.resend_after;

        let answer = loop {
            let now = Instant::now();
            if now >= deadline {
                if !waiting {
                    eprintln!(
                        "balloon-sim: waiting for the autopilot at {} (HIL_ACTUATOR_CONTROLS \
                         for t = {:.3} s); resending every {:.1} s",
                        transport.peer(),
                        out.time_s,
                        opts.resend_after.as_secs_f64()
                    );
                    waiting = true;
                }
                send(transport, &mut sequence)?;
                summary.resends += 1;
                deadline = Instant::now() + opts.resend_after;
                continue;
            }
            let Some(msgs) = transport.recv(deadline)? else {
                continue;
            };
            match answer_in(&msgs, t_us) {
                Some(a) => break a,
                None => summary.ignored += 1,
            }
        };
        if waiting {
            eprintln!(
                "balloon-sim: the autopilot answered (t = {:.3} s); running",
                out.time_s
            );
            waiting = false;
        }
        summary.sets += 1;
        let (actuators, release, cut) = answer;
        sim.set_actuators(actuators);
        if release && summary.released_at_s.is_none() {
            sim.release();
            summary.released_at_s = Some(sim.time_s());
        }
        if cut && summary.cut_at_s.is_none() && sim.cut() {
            summary.cut_at_s = Some(sim.time_s());
        }
        on_instant(sim).map_err(LinkError::Callback)?;

        if steps.is_some_and(|n| summary.steps >= n) {
            return Ok(summary);
        }
        let phase = sim.step();
        summary.steps += 1;
        if phase == Phase::Burst {
            on_instant(sim).map_err(LinkError::Callback)?;
            summary.end = LinkEnd::Burst;
            return Ok(summary);
        }
        if let Some(landing) = sim.landing() {
            on_instant(sim).map_err(LinkError::Callback)?;
            summary.landing = Some(landing);
            summary.end = LinkEnd::Landed;
            return Ok(summary);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    fn instant() -> (Outputs, SensorReadings) {
        let cfg = Config::default();
        let mut sim = Simulator::new(&cfg);
        sim.release();
        sim.set_actuators(Actuators {
            blower_cmd_kgs: 0.2,
        });
        sim.advance(12.3);
        let out = sim.outputs();
        let r = SensorModel::new(&cfg.sensors, &cfg.launch).measure(&out);
        (out, r)
    }

    #[test]
    fn a_set_carries_the_readings_and_only_the_state_message_the_truth() {
        let (out, r) = instant();
        let (s, truth) = contract_set(&out, &r);
        assert_eq!(s.time_us, 12_300_000);
        assert_eq!(
            (s.static_pressure_pa, s.dp_pa, s.ambient_temperature_k),
            (r.static_pressure_pa, r.dp_pa, r.ambient_temperature_k)
        );
        assert_eq!(
            (
                s.helium_temperature_k,
                s.air_temperature_k,
                s.blower_flow_kgs
            ),
            (
                r.helium_temperature_k,
                r.air_temperature_k,
                r.blower_flow_kgs
            )
        );
        assert_eq!(
            (s.cable_tension_n, s.pod_theta_rad, s.pod_phi_rad),
            (r.cable_tension_n, r.pod_theta_rad, r.pod_phi_rad)
        );
        assert_eq!(
            (s.latitude_deg, s.longitude_deg, s.gps_altitude_m),
            (r.latitude_deg, r.longitude_deg, r.gps_altitude_m)
        );
        assert_eq!(s.gps_velocity_ned_mps, r.gps_velocity_ned_mps);
        let imu = r.imu.expect("the pod's IMU reports");
        let sent = s.imu.expect("and the set carries it");
        assert_eq!(
            (sent.accel_frd_mps2, sent.gyro_frd_rps, sent.mag_frd_gauss),
            (imu.accel_frd_mps2, imu.gyro_frd_rps, imu.mag_frd_gauss)
        );
        assert!(r.blower_flow_kgs > 0.15, "{}", r.blower_flow_kgs);
        // A load cell reads roughly the pod's weight (30 kg) with noise, not the truth.
        assert!(
            (250.0..350.0).contains(&r.cable_tension_n),
            "{}",
            r.cable_tension_n
        );
        assert_ne!(r.cable_tension_n, out.cable_tension_n);
        assert_ne!(s.static_pressure_pa, out.ambient.pressure_pa);
        assert!(r.gps_velocity_ned_mps[2] < -1.0, "rising");

        assert_eq!(truth.altitude_m, out.altitude_m);
        assert_eq!(truth.velocity_ned_mps, out.velocity_ned_mps);
        assert_eq!(truth.body_rates_rps, out.body_rates_rps);
        assert_eq!(
            (truth.latitude_deg, truth.longitude_deg),
            (r.latitude_deg, r.longitude_deg)
        );
        let n: f64 = truth.attitude_quaternion_wxyz.iter().map(|c| c * c).sum();
        assert!((n - 1.0).abs() < 1e-12);
        // The quaternion says the model's attitude, in the contract's Euler convention.
        let rpy = balloon_hil::euler_rpy_rad(truth.attitude_quaternion_wxyz.map(|c| c as f32));
        for (got, want) in rpy.iter().zip(out.attitude_rpy_rad) {
            assert!((f64::from(*got) - want).abs() < 1e-6, "{rpy:?} vs {want}");
        }

        // The standard altitude of the noisy static pressure is near the true altitude.
        let set = balloon_hil::sensor_messages(&s, &truth);
        // The set opens with the simulated UTC (launch time plus sim time).
        let MavMessage::SYSTEM_TIME(st) = &set[0] else {
            panic!("{:?}", set[0])
        };
        assert_eq!(
            st.time_unix_usec,
            balloon_physics::utc::Utc::from_unix_s(out.utc_unix_s).unix_us()
        );
        assert_eq!(
            out.utc_unix_s,
            Config::default().launch.utc.unix_s() + out.time_s
        );
        let Some(MavMessage::HIL_SENSOR(h)) = set.last() else {
            panic!()
        };
        let alt = f64::from(h.pressure_alt);
        assert!(
            (alt - out.altitude_m).abs() < 5.0,
            "{alt} vs {}",
            out.altitude_m
        );
    }

    #[test]
    fn only_the_answer_for_the_awaited_time_counts() {
        use balloon_hil::dialect::MavModeFlag;
        use balloon_hil::{ActuatorCommand, actuator_message, encode_set};
        let answer = |time_us, blower_cmd_kgs, release| {
            actuator_message(
                &ActuatorCommand {
                    time_us,
                    blower_cmd_kgs,
                    release,
                    cut: time_us == 300,
                },
                MavModeFlag::empty(),
            )
        };
        let mut sequence = 0;
        let datagram = encode_set(
            &[
                answer(100, 0.3, false),
                answer(200, -0.1, true),
                answer(300, 0.0, true),
            ],
            &mut sequence,
        );
        let msgs = balloon_hil::decode_datagram(&datagram);
        let (a, release, cut) = answer_in(&msgs, 200).unwrap();
        assert_eq!(
            (a.blower_cmd_kgs, release, cut),
            (f64::from(-0.1f32), true, false)
        );
        assert_eq!(answer_in(&msgs, 100).map(|(_, r, _)| r), Some(false));
        assert_eq!(answer_in(&msgs, 300).map(|(_, _, c)| c), Some(true));
        assert!(answer_in(&msgs, 400).is_none());
        assert!(answer_in(&balloon_hil::decode_datagram(b"garbage"), 200).is_none());
    }
}
