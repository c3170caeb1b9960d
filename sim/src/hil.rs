//! The hardware-in-the-loop link: the simulator stands in for the vehicle's sensors and
//! blower, the autopilot flies it over MAVLink 2 on UDP, in lockstep.
//!
//! # The wire contract
//! The autopilot binds UDP `0.0.0.0:4560`. The simulator (`balloon-sim link --connect
//! HOST:PORT`, default `127.0.0.1:4560`) sends from an ephemeral port and receives the
//! answers there. Every frame the simulator sends is MAVLink 2, ardupilotmega dialect,
//! system id [`SYSTEM_ID`] = 1, component id [`COMPONENT_ID`] = 51 (`MAV_COMP_ID_USER27`,
//! one of the user range: the common dialect has no simulator component id), sequence
//! numbers counting up across all frames.
//!
//! Every simulation step (one model step at the configured rate, 10 Hz by default) the
//! simulator sends one *set*, all its frames back to back in ONE datagram (a receiver must
//! parse every frame of a datagram, as MAVLink over UDP allows), in this order:
//! 1. `NAMED_VALUE_FLOAT` (id 251) x6, `time_boot_ms` = sim time in ms (wrapping at 2^32):
//!    `SIM_THE` = helium temperature, K; `SIM_TAIR` = ballonet air temperature, K;
//!    `SIM_FLOW` = blower flow meter, kg/s, positive into the ballonet; `SIM_TENS` = load
//!    cell, cable tension, N; `SIM_PODT` / `SIM_PODP` = pod inclinometer, the cable angles
//!    theta / phi, rad. (What `HIL_SENSOR`
//!    has no field for.)
//! 2. `HIL_GPS` (id 113): `time_usec`, `fix_type` 3, `lat`/`lon` degE7, `alt` mm AMSL,
//!    `vel` = ground speed cm/s, `vn`/`ve`/`vd` cm/s, `eph`/`epv` 100, `cog` cdeg in
//!    [0, 36000) (65535 below 0.1 m/s ground speed: unknown), `satellites_visible` 12,
//!    `id` 0, `yaw` 0 (not available).
//! 3. `HIL_STATE_QUATERNION` (id 115): truth, for ground-station display only:
//!    `attitude_quaternion` (w, x, y, z; body FRD to NED), body rates rad/s, `lat`/`lon`
//!    degE7, `alt` mm AMSL, `vx`/`vy`/`vz` cm/s NED; airspeeds and accelerations 0.
//! 4. `HIL_SENSOR` (id 107), LAST: it marks the set complete. `time_usec` = sim time in us
//!    (this drives the autopilot's clock), `abs_pressure` = ambient static pressure hPa,
//!    `diff_pressure` = envelope pressure difference (internal minus ambient) hPa,
//!    `temperature` = ambient temperature degC, `pressure_alt` = US Standard Atmosphere
//!    1976 altitude of the measured static pressure, m; `fields_updated` = ABS_PRESSURE |
//!    DIFF_PRESSURE | PRESSURE_ALT | TEMPERATURE = 0x200 | 0x400 | 0x800 | 0x1000 = 0x1E00;
//!    the accelerometer, gyro and magnetometer fields are 0 and not flagged; `id` 0.
//!
//! GPS, pressures, temperatures and flow come from [`SensorModel::measure`] (noise and bias
//! as configured), never the truth; `HIL_STATE_QUATERNION` is the truth (its lat/lon are
//! the sensor model's noise-free conversion of the true position).
//!
//! The autopilot answers each `HIL_SENSOR` with `HIL_ACTUATOR_CONTROLS` (id 93):
//! `time_usec` = the `time_usec` of the `HIL_SENSOR` it answers; `controls[0]` = blower
//! command in **kg/s, SI, not normalised to [-1, 1]** (positive inflates; the model clamps
//! it to the blower's limit; a non-finite value reads as 0); `controls[1]` >= 0.5 releases
//! the launch hold (the autopilot sends 1.0; the simulator latches the release: once
//! released, the vehicle stays released whatever later answers say); `mode` = the
//! autopilot's base mode (not used by the simulator); `flags` = LOCKSTEP (1; not used by
//! the simulator either). MAVLink 1 answers are accepted too; anything else (other
//! messages, garbage, bad CRCs) is ignored.
//!
//! # Lockstep
//! After sending a set the simulator waits for the `HIL_ACTUATOR_CONTROLS` whose
//! `time_usec` equals that set's `HIL_SENSOR.time_usec`; answers with any other time
//! (late answers to a resent set, say) are ignored. It then applies the command (held until
//! the next answer) and advances one step. With no answer within [`RESEND_AFTER`] (0.5 s)
//! of wall time it resends the same set (same readings, same time; fresh sequence numbers)
//! and keeps waiting, forever (the autopilot may not be up yet). A line goes to stderr once
//! when waiting begins and once when the answer arrives again. Because the sensor noise is
//! drawn once per set and nothing depends on wall time, a link run is deterministic: the
//! same configuration and the same answers give the same flight, however slow the peer.
//!
//! With a speed factor X (1 = real time), sim time never runs ahead of X times the wall
//! time since the first set; without one the link runs as fast as the autopilot answers.
//!
//! The pure parts, [`sensor_messages`] and [`parse_actuators`], are separate from the
//! socket loop [`run_link`], which takes its socket from the caller.

use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::{
    HIL_GPS_DATA, HIL_SENSOR_DATA, HIL_STATE_QUATERNION_DATA, HilSensorUpdatedFlags, MavMessage,
    NAMED_VALUE_FLOAT_DATA,
};
use mavlink::{MavHeader, MavlinkVersion};
use nalgebra::UnitQuaternion;

use crate::atmosphere::Atmosphere;
use crate::model::{Actuators, Outputs, Phase};
use crate::sensors::{SensorModel, SensorReadings};
use crate::sim::Simulator;

/// System id of the simulator's frames.
pub const SYSTEM_ID: u8 = 1;
/// Component id of the simulator's frames: 51 (`MAV_COMP_ID_USER27`).
pub const COMPONENT_ID: u8 = 51;
/// The autopilot's HIL port.
pub const DEFAULT_PORT: u16 = 4560;
/// Wall time after which an unanswered set is sent again.
pub const RESEND_AFTER: Duration = Duration::from_millis(500);
/// `controls[1]` at or above this releases the launch hold.
pub const RELEASE_THRESHOLD: f32 = 0.5;
/// `HIL_SENSOR.fields_updated`: abs_pressure | diff_pressure | pressure_alt | temperature.
pub const SENSOR_FIELDS: u32 = 0x200 | 0x400 | 0x800 | 0x1000;

/// Names of the `NAMED_VALUE_FLOAT`s, in the order sent.
pub const NAME_HELIUM_TEMPERATURE: &str = "SIM_THE";
pub const NAME_AIR_TEMPERATURE: &str = "SIM_TAIR";
pub const NAME_BLOWER_FLOW: &str = "SIM_FLOW";
pub const NAME_CABLE_TENSION: &str = "SIM_TENS";
pub const NAME_POD_THETA: &str = "SIM_PODT";
pub const NAME_POD_PHI: &str = "SIM_PODP";

/// Sim time in microseconds, as `HIL_SENSOR.time_usec` carries it.
pub fn time_usec(time_s: f64) -> u64 {
    (time_s * 1e6).round().max(0.0) as u64
}

fn cm_i16(v_mps: f64) -> i16 {
    (v_mps * 100.0)
        .round()
        .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

fn deg_e7(deg: f64) -> i32 {
    (deg * 1e7)
        .round()
        .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

fn mm_i32(m: f64) -> i32 {
    (m * 1000.0)
        .round()
        .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

fn named(time_ms: u32, name: &str, value: f64) -> MavMessage {
    MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
        time_boot_ms: time_ms,
        value: value as f32,
        name: name.into(),
    })
}

/// One set of messages for the instant of `out` and `readings`, in the order they are
/// sent: `NAMED_VALUE_FLOAT` x6, `HIL_GPS`, `HIL_STATE_QUATERNION`, `HIL_SENSOR` (last).
pub fn sensor_messages(out: &Outputs, readings: &SensorReadings) -> Vec<MavMessage> {
    let t_us = time_usec(out.time_s);
    let t_ms = (t_us / 1000) as u32; // wraps after 49.7 days, as time_boot_ms does
    let r = readings;

    let [vn, ve, vd] = r.gps_velocity_ned_mps;
    let ground_speed = vn.hypot(ve);
    let cog = if ground_speed >= 0.1 {
        let deg = ve.atan2(vn).to_degrees().rem_euclid(360.0);
        ((deg * 100.0).round() as u16) % 36_000
    } else {
        u16::MAX
    };
    let gps = HIL_GPS_DATA {
        time_usec: t_us,
        lat: deg_e7(r.latitude_deg),
        lon: deg_e7(r.longitude_deg),
        alt: mm_i32(r.gps_altitude_m),
        eph: 100,
        epv: 100,
        vel: (ground_speed * 100.0).round().clamp(0.0, 65_534.0) as u16,
        vn: cm_i16(vn),
        ve: cm_i16(ve),
        vd: cm_i16(vd),
        cog,
        fix_type: 3,
        satellites_visible: 12,
        id: 0,
        yaw: 0,
    };

    let [roll, pitch, yaw] = out.attitude_rpy_rad;
    let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
    let [tvn, tve, tvd] = out.velocity_ned_mps;
    let state = HIL_STATE_QUATERNION_DATA {
        time_usec: t_us,
        attitude_quaternion: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
        rollspeed: out.body_rates_rps[0] as f32,
        pitchspeed: out.body_rates_rps[1] as f32,
        yawspeed: out.body_rates_rps[2] as f32,
        lat: deg_e7(r.latitude_deg),
        lon: deg_e7(r.longitude_deg),
        alt: mm_i32(out.altitude_m),
        vx: cm_i16(tvn),
        vy: cm_i16(tve),
        vz: cm_i16(tvd),
        ind_airspeed: 0,
        true_airspeed: 0,
        xacc: 0,
        yacc: 0,
        zacc: 0,
    };

    let sensor = HIL_SENSOR_DATA {
        time_usec: t_us,
        xacc: 0.0,
        yacc: 0.0,
        zacc: 0.0,
        xgyro: 0.0,
        ygyro: 0.0,
        zgyro: 0.0,
        xmag: 0.0,
        ymag: 0.0,
        zmag: 0.0,
        abs_pressure: (r.static_pressure_pa / 100.0) as f32,
        diff_pressure: (r.dp_pa / 100.0) as f32,
        pressure_alt: Atmosphere::standard().altitude_for_pressure_m(r.static_pressure_pa) as f32,
        temperature: (r.ambient_temperature_k - 273.15) as f32,
        // Not `Default`: the generated bitflags default to their first flag (XACC).
        fields_updated: HilSensorUpdatedFlags::from_bits_truncate(SENSOR_FIELDS),
        id: 0,
    };

    vec![
        named(t_ms, NAME_HELIUM_TEMPERATURE, r.helium_temperature_k),
        named(t_ms, NAME_AIR_TEMPERATURE, r.air_temperature_k),
        named(t_ms, NAME_BLOWER_FLOW, r.blower_flow_kgs),
        named(t_ms, NAME_CABLE_TENSION, r.cable_tension_n),
        named(t_ms, NAME_POD_THETA, r.pod_theta_rad),
        named(t_ms, NAME_POD_PHI, r.pod_phi_rad),
        MavMessage::HIL_GPS(gps),
        MavMessage::HIL_STATE_QUATERNION(state),
        MavMessage::HIL_SENSOR(sensor),
    ]
}

/// The command in an autopilot answer: `(time_usec answered, actuators, release)`, or
/// `None` if `msg` is not `HIL_ACTUATOR_CONTROLS`. `controls[0]` is the blower command in
/// kg/s (a non-finite value reads as 0); `release` is `controls[1] >= 0.5`.
pub fn parse_actuators(msg: &MavMessage) -> Option<(u64, Actuators, bool)> {
    match msg {
        MavMessage::HIL_ACTUATOR_CONTROLS(c) => {
            let cmd = f64::from(c.controls[0]);
            let actuators = Actuators {
                blower_cmd_kgs: if cmd.is_finite() { cmd } else { 0.0 },
            };
            Some((c.time_usec, actuators, c.controls[1] >= RELEASE_THRESHOLD))
        }
        _ => None,
    }
}

/// Every message in one datagram, MAVLink 1 or 2 (ardupilotmega), in order. Bytes that do
/// not make a valid frame are skipped; this never panics.
pub fn decode_datagram(bytes: &[u8]) -> Vec<MavMessage> {
    let mut reader = mavlink::MavlinkReader::new(bytes);
    let mut msgs = Vec::new();
    // Each successful read consumes at least one frame; the reader ends with an error
    // (end of input) once no further valid frame starts in the rest.
    while let Ok((_, msg)) = reader.read_any_message::<MavMessage>() {
        msgs.push(msg);
        if msgs.len() > bytes.len() {
            break; // cannot happen; a guard against a reader that does not consume
        }
    }
    msgs
}

/// One message as a MAVLink 2 frame from the simulator's identity.
pub fn encode(msg: &MavMessage, sequence: u8) -> Vec<u8> {
    let header = MavHeader {
        system_id: u32::from(SYSTEM_ID),
        component_id: COMPONENT_ID,
        sequence,
    };
    let mut buf = Vec::with_capacity(300);
    // Writing into a Vec cannot fail.
    mavlink::write_versioned_msg(&mut buf, MavlinkVersion::V2, header, msg)
        .expect("writing a MAVLink frame into a Vec");
    buf
}

/// How the link runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkOptions {
    /// The autopilot's address.
    pub peer: SocketAddr,
    /// Pacing: `Some(x)` keeps sim time at most `x` times the wall time since the first
    /// set (1 = real time); `None` runs as fast as the autopilot answers.
    pub speed: Option<f64>,
    /// Sim time to run for, s (rounded to whole steps); `None` runs until a burst.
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
}

/// Failures of the link (socket errors; bad input from the peer is ignored, not an error).
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("sending to the autopilot at {peer}: {source}")]
    Send { peer: SocketAddr, source: io::Error },
    #[error("receiving from the autopilot: {0}")]
    Receive(io::Error),
    #[error("{0}")]
    Callback(io::Error),
}

struct Sender<'a> {
    socket: &'a UdpSocket,
    peer: SocketAddr,
    sequence: u8,
}

impl Sender<'_> {
    /// Sends the set's frames back to back in one datagram (one system call each way).
    fn send_set(&mut self, set: &[MavMessage]) -> Result<(), LinkError> {
        let mut datagram = Vec::with_capacity(512);
        for msg in set {
            datagram.extend_from_slice(&encode(msg, self.sequence));
            self.sequence = self.sequence.wrapping_add(1);
        }
        match self.socket.send_to(&datagram, self.peer) {
            Ok(_) => Ok(()),
            // An ICMP "port unreachable" from an earlier datagram (the autopilot is not up
            // yet) may surface here: not fatal, the set is resent.
            Err(e) if is_transient(&e) => Ok(()),
            Err(source) => Err(LinkError::Send {
                peer: self.peer,
                source,
            }),
        }
    }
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
    mut on_instant: impl FnMut(&Simulator) -> io::Result<()>,
) -> Result<LinkSummary, LinkError> {
    let steps = opts
        .duration_s
        .map(|d| (d / sim.step_s()).round().max(0.0) as u64);
    let mut sender = Sender {
        socket,
        peer: opts.peer,
        sequence: 0,
    };
    let mut summary = LinkSummary {
        end: LinkEnd::Duration,
        sets: 0,
        steps: 0,
        resends: 0,
        ignored: 0,
        released_at_s: None,
    };
    if sim.state.phase != Phase::Held {
        summary.released_at_s = Some(sim.time_s());
    }
    let mut buf = [0u8; 2048];
    // One read timeout for the whole run (a system call per step otherwise): a wait
    // notices its resend deadline within this much.
    socket
        .set_read_timeout(Some((opts.resend_after / 5).max(Duration::from_millis(1))))
        .map_err(LinkError::Receive)?;
    // Non-blocking while the link runs (see recv_spinning); blocking again afterwards.
    socket.set_nonblocking(true).map_err(LinkError::Receive)?;
    let _restore = BlockingOnDrop(socket);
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
        let set = sensor_messages(&out, &readings);
        let t_us = time_usec(out.time_s);
        sender.send_set(&set)?;
        let mut deadline = Instant::now() + opts.resend_after;

        let answer = loop {
            let now = Instant::now();
            if now >= deadline {
                if !waiting {
                    eprintln!(
                        "balloon-sim: waiting for the autopilot at {} (HIL_ACTUATOR_CONTROLS \
                         for t = {:.3} s); resending every {:.1} s",
                        opts.peer,
                        out.time_s,
                        opts.resend_after.as_secs_f64()
                    );
                    waiting = true;
                }
                sender.send_set(&set)?;
                summary.resends += 1;
                deadline = Instant::now() + opts.resend_after;
                continue;
            }
            let n = match recv_spinning(socket, &mut buf, SPIN_BEFORE_BLOCKING) {
                Ok(n) => n,
                Err(e) if is_transient(&e) => continue,
                Err(e) => return Err(LinkError::Receive(e)),
            };
            let found = decode_datagram(&buf[..n])
                .iter()
                .filter_map(parse_actuators)
                .find(|(t, _, _)| *t == t_us);
            match found {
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
        let (_, actuators, release) = answer;
        sim.set_actuators(actuators);
        if release && summary.released_at_s.is_none() {
            sim.release();
            summary.released_at_s = Some(sim.time_s());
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
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use mavlink::dialects::ardupilotmega::{
        HIL_ACTUATOR_CONTROLS_DATA, HilActuatorControlsFlags, MavModeFlag,
    };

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
    fn a_set_is_three_named_values_gps_state_and_sensor_last() {
        let (out, r) = instant();
        let set = sensor_messages(&out, &r);
        let ids: Vec<u32> = set.iter().map(mavlink::Message::message_id).collect();
        assert_eq!(ids, [251, 251, 251, 251, 251, 251, 113, 115, 107]);
        let t_us = time_usec(out.time_s);
        assert_eq!(t_us, 12_300_000);

        let names: Vec<(String, f32, u32)> = set[..6]
            .iter()
            .map(|m| match m {
                MavMessage::NAMED_VALUE_FLOAT(n) => (
                    n.name.to_str().unwrap().trim_end_matches('\0').to_string(),
                    n.value,
                    n.time_boot_ms,
                ),
                _ => unreachable!(),
            })
            .collect();
        assert_eq!(
            names[0],
            ("SIM_THE".into(), r.helium_temperature_k as f32, 12_300)
        );
        assert_eq!(
            names[1],
            ("SIM_TAIR".into(), r.air_temperature_k as f32, 12_300)
        );
        assert_eq!(
            names[2],
            ("SIM_FLOW".into(), r.blower_flow_kgs as f32, 12_300)
        );
        assert!(r.blower_flow_kgs > 0.15, "{}", r.blower_flow_kgs);
        assert_eq!(
            names[3],
            ("SIM_TENS".into(), r.cable_tension_n as f32, 12_300)
        );
        assert_eq!(names[4].0, "SIM_PODT");
        assert_eq!(names[5], ("SIM_PODP".into(), r.pod_phi_rad as f32, 12_300));
        // A load cell reads roughly the pod's weight (30 kg) with noise, not the truth.
        assert!(
            (250.0..350.0).contains(&r.cable_tension_n),
            "{}",
            r.cable_tension_n
        );
        assert_ne!(r.cable_tension_n, out.cable_tension_n);

        let MavMessage::HIL_SENSOR(s) = &set[8] else {
            panic!()
        };
        assert_eq!(s.time_usec, t_us);
        assert_eq!(s.abs_pressure, (r.static_pressure_pa / 100.0) as f32);
        assert_eq!(s.diff_pressure, (r.dp_pa / 100.0) as f32);
        assert_eq!(s.temperature, (r.ambient_temperature_k - 273.15) as f32);
        assert_eq!(s.fields_updated.bits(), 0x1E00);
        assert_eq!(s.id, 0);
        // Noisy readings, not truth.
        assert_ne!(f64::from(s.abs_pressure), out.ambient.pressure_pa / 100.0);
        let alt = f64::from(s.pressure_alt);
        assert!(
            (alt - out.altitude_m).abs() < 5.0,
            "{alt} vs {}",
            out.altitude_m
        );

        let MavMessage::HIL_GPS(g) = &set[6] else {
            panic!()
        };
        assert_eq!(
            (g.time_usec, g.fix_type, g.satellites_visible),
            (t_us, 3, 12)
        );
        assert_eq!((g.eph, g.epv), (100, 100));
        assert_eq!(g.alt, (r.gps_altitude_m * 1000.0).round() as i32);
        assert_eq!(g.vd, (r.gps_velocity_ned_mps[2] * 100.0).round() as i16);
        assert_eq!(g.lat, (r.latitude_deg * 1e7).round() as i32);
        assert!(g.vd < -100, "rising: {}", g.vd);

        let MavMessage::HIL_STATE_QUATERNION(q) = &set[7] else {
            panic!()
        };
        assert_eq!(q.alt, (out.altitude_m * 1000.0).round() as i32);
        assert_eq!(q.vz, (out.velocity_ned_mps[2] * 100.0).round() as i16);
        let n: f32 = q.attitude_quaternion.iter().map(|c| c * c).sum();
        assert!((n - 1.0).abs() < 1e-5);
    }

    #[test]
    fn frames_round_trip_as_mavlink2_from_the_sim_identity() {
        let (out, r) = instant();
        for (i, msg) in sensor_messages(&out, &r).iter().enumerate() {
            let bytes = encode(msg, i as u8);
            assert_eq!(bytes[0], 0xFD, "MAVLink 2");
            assert_eq!((bytes[4], bytes[5], bytes[6]), (i as u8, 1, 51));
            assert_eq!(decode_datagram(&bytes), vec![msg.clone()]);
        }
    }

    fn controls(t: u64, c0: f32, c1: f32) -> MavMessage {
        let mut controls = [0.0f32; 16];
        controls[0] = c0;
        controls[1] = c1;
        MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
            time_usec: t,
            flags: HilActuatorControlsFlags::empty(),
            controls,
            mode: MavModeFlag::empty(),
        })
    }

    #[test]
    fn actuator_controls_parse_in_si_units() {
        assert_eq!(
            parse_actuators(&controls(5, 0.1, 1.0)),
            Some((
                5,
                Actuators {
                    blower_cmd_kgs: f64::from(0.1f32)
                },
                true
            ))
        );
        assert_eq!(
            parse_actuators(&controls(7, -0.3, 0.0)).map(|(t, a, r)| (t, a.blower_cmd_kgs, r)),
            Some((7, f64::from(-0.3f32), false))
        );
        assert_eq!(
            parse_actuators(&controls(7, f32::NAN, 0.4)).map(|(_, a, r)| (a.blower_cmd_kgs, r)),
            Some((0.0, false))
        );
        let (out, r) = instant();
        assert!(
            sensor_messages(&out, &r)
                .iter()
                .all(|m| parse_actuators(m).is_none())
        );
    }

    #[test]
    fn datagrams_decode_v1_and_v2_and_ignore_garbage() {
        let msg = controls(42, 0.25, 1.0);
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 9,
        };
        let mut v1 = Vec::new();
        mavlink::write_versioned_msg(&mut v1, MavlinkVersion::V1, header, &msg).unwrap();
        assert_eq!(v1[0], 0xFE);
        assert_eq!(decode_datagram(&v1), vec![msg.clone()]);

        let v2 = encode(&msg, 3);
        let mut mixed = b"\xfd\x01garbage".to_vec();
        mixed.extend_from_slice(&v2);
        mixed.extend_from_slice(&[0xFE, 0x00, 0xFF]);
        assert_eq!(decode_datagram(&mixed), vec![msg.clone()]);

        let mut bad_crc = v2.clone();
        let last = bad_crc.len() - 1;
        bad_crc[last] ^= 0xFF;
        assert!(decode_datagram(&bad_crc).is_empty());
        for n in 0..v2.len() {
            assert!(decode_datagram(&v2[..n]).is_empty());
        }
        assert!(decode_datagram(&[]).is_empty());
        assert!(decode_datagram(&[0xFD; 600]).is_empty());
    }
}
