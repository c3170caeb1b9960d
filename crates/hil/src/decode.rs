//! Frames to messages, messages to domain types: the simulator's reading of an answer
//! ([`parse_actuators`]) and the vehicle's receiver ([`SetAssembler`]).
//!
//! The vehicle-side values are computed exactly as the vehicle computed them before this
//! crate existed (`f64::from(abs_pressure) * 100.0`, `f64::from(temperature) + 273.15`,
//! `time_usec as f64 / 1e6`, ...), so moving the vehicle onto the assembler changes no
//! flight.

use crate::dialect::{HIL_GPS_DATA, HIL_SENSOR_DATA, HIL_STATE_QUATERNION_DATA, MavMessage};
use crate::wire::euler_rpy_rad;
use crate::{
    ACCEL_FIELDS, ActuatorCommand, CONTROL_BLOWER, CONTROL_CUT, CONTROL_RELEASE, CUT_THRESHOLD,
    GYRO_FIELDS, MAG_FIELDS, NAME_AIR_TEMPERATURE, NAME_BLOWER_FLOW, NAME_CABLE_TENSION,
    NAME_HELIUM_TEMPERATURE, NAME_POD_PHI, NAME_POD_THETA, RELEASE_THRESHOLD,
};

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

/// Frames out of a byte stream (the contract over `tcpin` / `tcpout` / `serial`): bytes go
/// in as they arrive, in chunks of any size ([`push`](Self::push)); every complete frame
/// comes out as its message, MAVLink 1 or 2 (signed or not). A frame cut across chunks waits
/// for the rest; bytes that start no valid frame (garbage, a bad CRC) are skipped one at a
/// time, as MAVLink's own framing allows. Never panics; holds at most one frame's worth of an
/// unfinished frame (the buffer is cut when it holds only garbage).
#[derive(Debug, Clone, Default)]
pub struct FrameBuffer {
    pending: Vec<u8>,
}

/// MAVLink 1 and 2 start bytes.
const MAGIC_V1: u8 = 0xFE;
const MAGIC_V2: u8 = 0xFD;
/// A MAVLink 2 frame's signature (13 bytes) follows when bit 0 of `incompat_flags` is set.
const SIGNED: u8 = 0x01;

impl FrameBuffer {
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes `bytes` and returns the messages of the frames they complete, in order.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<MavMessage> {
        self.pending.extend_from_slice(bytes);
        let mut out = Vec::new();
        let mut start = 0;
        while start < self.pending.len() {
            let rest = &self.pending[start..];
            let len = match rest[0] {
                MAGIC_V2 if rest.len() >= 3 => {
                    let signed = rest[2] & SIGNED != 0;
                    10 + usize::from(rest[1]) + 2 + if signed { 13 } else { 0 }
                }
                MAGIC_V1 if rest.len() >= 2 => 6 + usize::from(rest[1]) + 2,
                MAGIC_V1 | MAGIC_V2 => break, // the length is not here yet
                _ => {
                    start += 1;
                    continue;
                }
            };
            if rest.len() < len {
                break; // the rest of the frame is not here yet
            }
            match decode_datagram(&rest[..len]).into_iter().next() {
                Some(m) => {
                    out.push(m);
                    start += len;
                }
                // Not a frame after all (garbage that looked like a start, a bad CRC).
                None => start += 1,
            }
        }
        self.pending.drain(..start);
        out
    }
}

/// The command in an autopilot answer, or `None` if `msg` is not `HIL_ACTUATOR_CONTROLS`.
/// `controls[0]` is the blower command in kg/s (a non-finite value reads as 0);
/// `release` is `controls[1] >= RELEASE_THRESHOLD` (a NaN does not release).
pub fn parse_actuators(msg: &MavMessage) -> Option<ActuatorCommand> {
    match msg {
        MavMessage::HIL_ACTUATOR_CONTROLS(c) => {
            let cmd = f64::from(c.controls[CONTROL_BLOWER]);
            Some(ActuatorCommand {
                time_us: c.time_usec,
                blower_cmd_kgs: if cmd.is_finite() { cmd } else { 0.0 },
                release: c.controls[CONTROL_RELEASE] >= RELEASE_THRESHOLD,
                cut: c.controls[CONTROL_CUT] >= CUT_THRESHOLD,
            })
        }
        _ => None,
    }
}

/// A `HIL_GPS`, as received.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsReading {
    /// `time_usec`: when the fix was taken, us of sim time.
    pub time_usec: u64,
    /// `fix_type` (3 and above: a 3-D fix).
    pub fix_type: u8,
    /// `alt` / 1000: m AMSL.
    pub altitude_m: f64,
    /// `vd` / 100: m/s, positive down.
    pub velocity_down_mps: f64,
    /// Latitude, degE7, as on the wire.
    pub lat_e7: i32,
    /// Longitude, degE7, as on the wire.
    pub lon_e7: i32,
    /// North velocity, cm/s, as on the wire.
    pub vn_cms: i16,
    /// East velocity, cm/s, as on the wire.
    pub ve_cms: i16,
    /// Down velocity, cm/s, as on the wire.
    pub vd_cms: i16,
    /// The receiver's quality fields, as on the wire (`HIL_GPS` and `GPS_RAW_INT` share
    /// their units): `eph` / `epv` HDOP / VDOP x 100, `vel` ground speed cm/s, `cog`
    /// course over ground cdeg; 65535 unknown.
    pub eph: u16,
    pub epv: u16,
    pub vel_cms: u16,
    pub cog_cdeg: u16,
    /// Satellites visible (255 unknown).
    pub satellites_visible: u8,
}

impl GpsReading {
    fn from_wire(d: &HIL_GPS_DATA) -> Self {
        Self {
            time_usec: d.time_usec,
            fix_type: d.fix_type,
            altitude_m: f64::from(d.alt) / 1000.0,
            velocity_down_mps: f64::from(d.vd) / 100.0,
            lat_e7: d.lat,
            lon_e7: d.lon,
            vn_cms: d.vn,
            ve_cms: d.ve,
            vd_cms: d.vd,
            eph: d.eph,
            epv: d.epv,
            vel_cms: d.vel,
            cog_cdeg: d.cog,
            satellites_visible: d.satellites_visible,
        }
    }

    /// Latitude, deg.
    pub fn latitude_deg(&self) -> f64 {
        f64::from(self.lat_e7) / 1e7
    }

    /// Longitude, deg.
    pub fn longitude_deg(&self) -> f64 {
        f64::from(self.lon_e7) / 1e7
    }

    /// Velocity, m/s NED.
    pub fn velocity_ned_mps(&self) -> [f64; 3] {
        [self.vn_cms, self.ve_cms, self.vd_cms].map(|v| f64::from(v) / 100.0)
    }
}

/// The latest `HIL_STATE_QUATERNION` (truth, display only), as received.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthReading {
    /// Attitude quaternion (w, x, y, z), body FRD to NED, as on the wire.
    pub attitude_quaternion_wxyz: [f32; 4],
    /// Roll, pitch, yaw of that quaternion, rad ([`euler_rpy_rad`]).
    pub attitude_rpy_rad: [f32; 3],
    /// Body rates (roll, pitch, yaw), rad/s, as on the wire.
    pub body_rates_rps: [f32; 3],
    /// `alt` / 1000: m AMSL.
    pub altitude_m: f64,
    /// `vx`/`vy`/`vz` / 100: m/s NED.
    pub velocity_ned_mps: [f64; 3],
}

impl TruthReading {
    fn from_wire(d: &HIL_STATE_QUATERNION_DATA) -> Self {
        Self {
            attitude_quaternion_wxyz: d.attitude_quaternion,
            attitude_rpy_rad: euler_rpy_rad(d.attitude_quaternion),
            body_rates_rps: [d.rollspeed, d.pitchspeed, d.yawspeed],
            altitude_m: f64::from(d.alt) / 1000.0,
            velocity_ned_mps: [d.vx, d.vy, d.vz].map(|v| f64::from(v) / 100.0),
        }
    }
}

/// The IMU groups of one `HIL_SENSOR`, as received: each `Some` only when all three of its
/// bits are set in `fields_updated` (a group the sender does not flag is not a reading).
/// Body frame FRD; values as on the wire (f32 widened).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ImuFields {
    /// `xacc`/`yacc`/`zacc`: specific force, m/s^2.
    pub accel_frd_mps2: Option<[f64; 3]>,
    /// `xgyro`/`ygyro`/`zgyro`: body rates, rad/s.
    pub gyro_frd_rps: Option<[f64; 3]>,
    /// `xmag`/`ymag`/`zmag`: magnetic field, gauss.
    pub mag_frd_gauss: Option<[f64; 3]>,
}

impl ImuFields {
    /// The flagged IMU groups of `d`.
    pub fn from_wire(d: &HIL_SENSOR_DATA) -> Self {
        let bits = d.fields_updated.bits();
        let group = |mask: u32, v: [f32; 3]| (bits & mask == mask).then(|| v.map(f64::from));
        Self {
            accel_frd_mps2: group(ACCEL_FIELDS, [d.xacc, d.yacc, d.zacc]),
            gyro_frd_rps: group(GYRO_FIELDS, [d.xgyro, d.ygyro, d.zgyro]),
            mag_frd_gauss: group(MAG_FIELDS, [d.xmag, d.ymag, d.zmag]),
        }
    }
}

/// The battery monitor's reading (`BATTERY_STATUS`), SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatteryReading {
    /// Terminal voltage, V (`voltages[0]` mV).
    pub voltage_v: f64,
    /// Current, A, positive discharging (`current_battery` cA).
    pub current_a: f64,
    /// State of charge, [0, 1] (`battery_remaining` %).
    pub remaining: f64,
}

impl BatteryReading {
    /// From the wire; `None` when the message says the voltage or the charge is unknown.
    pub fn from_wire(d: &crate::dialect::BATTERY_STATUS_DATA) -> Option<Self> {
        if d.voltages[0] == u16::MAX || d.battery_remaining < 0 {
            return None;
        }
        Some(Self {
            voltage_v: f64::from(d.voltages[0]) / 1000.0,
            current_a: if d.current_battery == -1 {
                f64::NAN
            } else {
                f64::from(d.current_battery) / 100.0
            },
            remaining: f64::from(d.battery_remaining) / 100.0,
        })
    }
}

/// The latest value of every message of a set that is not `HIL_SENSOR`, `None` until the
/// first one arrives. Values are kept until a newer one replaces them (never cleared).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LatestReadings {
    /// `SIM_THE`, K.
    pub helium_temperature_k: Option<f64>,
    /// `SIM_TAIR`, K.
    pub air_temperature_k: Option<f64>,
    /// `SIM_FLOW`, kg/s, positive into the ballonet.
    pub blower_flow_kgs: Option<f64>,
    /// `SIM_TENS`, N.
    pub cable_tension_n: Option<f64>,
    /// `SIM_PODT`, rad.
    pub pod_theta_rad: Option<f64>,
    /// `SIM_PODP`, rad.
    pub pod_phi_rad: Option<f64>,
    /// The latest `HIL_GPS` with a 3-D fix (`fix_type` >= 3).
    pub gps: Option<GpsReading>,
    /// `fix_type` of the latest `HIL_GPS` of any kind.
    pub gps_fix_type: Option<u8>,
    /// `HIL_STATE_QUATERNION`.
    pub truth: Option<TruthReading>,
    /// `SYSTEM_TIME.time_unix_usec` minus the `HIL_SENSOR.time_usec` that followed it, us:
    /// add it to a sim time in us for the simulated UTC.
    pub utc_offset_us: Option<i64>,
    /// The latest `BATTERY_STATUS` with a known voltage and charge.
    pub battery: Option<BatteryReading>,
}

/// One complete set as the vehicle uses it: the `HIL_SENSOR` that completed it, in SI
/// units, with the latest of the other messages.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReceivedSet {
    /// `HIL_SENSOR.time_usec`, us: echo it in the answer.
    pub time_usec: u64,
    /// `time_usec as f64 / 1e6`: sim time, s (the vehicle's clock).
    pub time_s: f64,
    /// `abs_pressure * 100`: ambient static pressure, Pa.
    pub static_pressure_pa: f64,
    /// `diff_pressure * 100`: envelope internal minus ambient pressure, Pa.
    pub dp_pa: f64,
    /// `temperature + 273.15`: ambient temperature, K.
    pub ambient_temperature_k: f64,
    /// `pressure_alt`: standard-atmosphere altitude of the static pressure, m.
    pub pressure_altitude_m: f64,
    /// `SIM_THE`, K.
    pub helium_temperature_k: f64,
    /// `SIM_TAIR`, K.
    pub air_temperature_k: f64,
    /// `SIM_FLOW`, kg/s, positive into the ballonet.
    pub blower_flow_kgs: f64,
    /// `SIM_TENS`, N (optional: display only).
    pub cable_tension_n: Option<f64>,
    /// `SIM_PODT`, rad (optional: display only).
    pub pod_theta_rad: Option<f64>,
    /// `SIM_PODP`, rad (optional: display only).
    pub pod_phi_rad: Option<f64>,
    /// The latest `HIL_GPS` with a 3-D fix (required): `gps.altitude_m` and
    /// `gps.velocity_down_mps` are the GNSS altitude and vertical speed the estimator takes.
    pub gps: GpsReading,
    /// Age of that fix, s: `HIL_SENSOR.time_usec` minus the fix's `time_usec` (0 if the fix
    /// is newer); `f64::INFINITY` when the latest `HIL_GPS` has no 3-D fix.
    pub gnss_fix_age_s: f64,
    /// The latest `HIL_STATE_QUATERNION` (optional: display only).
    pub truth: Option<TruthReading>,
    /// The IMU groups of this `HIL_SENSOR` (optional: reported, not flown on).
    pub imu: ImuFields,
    /// Simulated UTC at this set, us since the Unix epoch: `time_usec` plus the latest
    /// `SYSTEM_TIME` offset; `None` before any `SYSTEM_TIME`.
    pub utc_unix_us: Option<u64>,
}

/// The vehicle's receiver of sets: feed it every message from the simulator link in
/// arrival order ([`push`](Self::push)); it keeps the latest `NAMED_VALUE_FLOAT`s,
/// `HIL_GPS` and `HIL_STATE_QUATERNION`, and yields a [`ReceivedSet`] on each `HIL_SENSOR`
/// once `SIM_THE`, `SIM_TAIR`, `SIM_FLOW` and a `HIL_GPS` have arrived. Before that a
/// `HIL_SENSOR` yields `None` (an incomplete set: wait for the next).
///
/// Unknown `NAMED_VALUE_FLOAT` names and other messages are ignored.
#[derive(Debug, Clone, Default)]
pub struct SetAssembler {
    latest: LatestReadings,
    /// `SYSTEM_TIME.time_unix_usec` waiting for the `HIL_SENSOR` of its set.
    pending_utc_us: Option<u64>,
}

impl SetAssembler {
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes one message; `Some` when it is a `HIL_SENSOR` that completes a set.
    pub fn push(&mut self, msg: &MavMessage) -> Option<ReceivedSet> {
        let x = &mut self.latest;
        match msg {
            MavMessage::NAMED_VALUE_FLOAT(d) => {
                // A name that is not UTF-8 reads as "" (ignored).
                let name = d.name.to_str().unwrap_or("").trim_end_matches('\0');
                let slot = match name {
                    NAME_HELIUM_TEMPERATURE => &mut x.helium_temperature_k,
                    NAME_AIR_TEMPERATURE => &mut x.air_temperature_k,
                    NAME_BLOWER_FLOW => &mut x.blower_flow_kgs,
                    NAME_CABLE_TENSION => &mut x.cable_tension_n,
                    NAME_POD_THETA => &mut x.pod_theta_rad,
                    NAME_POD_PHI => &mut x.pod_phi_rad,
                    _ => return None,
                };
                *slot = Some(f64::from(d.value));
                None
            }
            MavMessage::HIL_GPS(d) => {
                x.gps_fix_type = Some(d.fix_type);
                if d.fix_type >= 3 {
                    x.gps = Some(GpsReading::from_wire(d));
                }
                None
            }
            MavMessage::HIL_STATE_QUATERNION(d) => {
                x.truth = Some(TruthReading::from_wire(d));
                None
            }
            MavMessage::SYSTEM_TIME(d) => {
                self.pending_utc_us = Some(d.time_unix_usec);
                None
            }
            MavMessage::BATTERY_STATUS(d) => {
                if let Some(b) = BatteryReading::from_wire(d) {
                    x.battery = Some(b);
                }
                None
            }
            MavMessage::HIL_SENSOR(d) => {
                if let Some(utc) = self.pending_utc_us.take() {
                    self.latest.utc_offset_us = Some(utc as i64 - d.time_usec as i64);
                }
                self.complete(d)
            }
            _ => None,
        }
    }

    fn complete(&self, d: &HIL_SENSOR_DATA) -> Option<ReceivedSet> {
        let x = &self.latest;
        let (Some(he), Some(air), Some(flow), Some(gps)) = (
            x.helium_temperature_k,
            x.air_temperature_k,
            x.blower_flow_kgs,
            x.gps,
        ) else {
            return None;
        };
        Some(ReceivedSet {
            time_usec: d.time_usec,
            time_s: d.time_usec as f64 / 1e6,
            static_pressure_pa: f64::from(d.abs_pressure) * 100.0,
            dp_pa: f64::from(d.diff_pressure) * 100.0,
            ambient_temperature_k: f64::from(d.temperature) + 273.15,
            pressure_altitude_m: f64::from(d.pressure_alt),
            helium_temperature_k: he,
            air_temperature_k: air,
            blower_flow_kgs: flow,
            cable_tension_n: x.cable_tension_n,
            pod_theta_rad: x.pod_theta_rad,
            pod_phi_rad: x.pod_phi_rad,
            gps,
            gnss_fix_age_s: if x.gps_fix_type.is_some_and(|f| f < 3) {
                f64::INFINITY
            } else {
                d.time_usec.saturating_sub(gps.time_usec) as f64 / 1e6
            },
            truth: x.truth,
            imu: ImuFields::from_wire(d),
            utc_unix_us: x
                .utc_offset_us
                .map(|o| (d.time_usec as i64).saturating_add(o).max(0) as u64),
        })
    }

    /// The latest value of every other message so far (for telemetry between sets).
    pub fn latest(&self) -> &LatestReadings {
        &self.latest
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dialect::{
        HIL_ACTUATOR_CONTROLS_DATA, HilActuatorControlsFlags, MavModeFlag, NAMED_VALUE_FLOAT_DATA,
    };
    use crate::{SensorSet, encode_frame, fixture, sensor_messages};
    use mavlink::{MavHeader, MavlinkVersion};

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

    fn command(time_us: u64, blower_cmd_kgs: f64, release: bool) -> Option<ActuatorCommand> {
        Some(ActuatorCommand {
            time_us,
            blower_cmd_kgs,
            release,
            cut: false,
        })
    }

    #[test]
    fn the_cut_down_is_controls_2_at_or_above_one_half() {
        let with_cut = |c2: f32| {
            let MavMessage::HIL_ACTUATOR_CONTROLS(mut d) = controls(9, 0.0, 1.0) else {
                unreachable!()
            };
            d.controls[2] = c2;
            parse_actuators(&MavMessage::HIL_ACTUATOR_CONTROLS(d)).map(|c| c.cut)
        };
        assert_eq!(with_cut(1.0), Some(true));
        assert_eq!(with_cut(0.5), Some(true));
        assert_eq!(with_cut(0.49), Some(false));
        assert_eq!(with_cut(f32::NAN), Some(false), "a NaN does not cut");
        assert_eq!(with_cut(0.0), Some(false));
    }

    #[test]
    fn actuator_controls_parse_in_si_units() {
        assert_eq!(
            parse_actuators(&controls(5, 0.1, 1.0)),
            command(5, f64::from(0.1f32), true)
        );
        assert_eq!(
            parse_actuators(&controls(7, -0.3, 0.0)),
            command(7, f64::from(-0.3f32), false)
        );
        let (r, truth) = fixture::instant();
        assert!(
            sensor_messages(&r, &truth)
                .iter()
                .all(|m| parse_actuators(m).is_none())
        );
    }

    #[test]
    fn a_non_finite_blower_command_reads_as_zero() {
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            assert_eq!(
                parse_actuators(&controls(9, bad, 1.0)),
                command(9, 0.0, true),
                "{bad}"
            );
        }
        // Large but finite commands pass: the model clamps them to the blower's limit.
        assert_eq!(
            parse_actuators(&controls(9, f32::MAX, 0.0)),
            command(9, f64::from(f32::MAX), false)
        );
    }

    #[test]
    fn release_is_at_or_above_one_half() {
        let release = |c1: f32| parse_actuators(&controls(1, 0.0, c1)).unwrap().release;
        assert!(release(RELEASE_THRESHOLD));
        assert!(release(0.5));
        assert!(release(1.0));
        assert!(release(f32::INFINITY));
        assert!(!release(0.499_999_97));
        assert!(!release(0.0));
        assert!(!release(-1.0));
        assert!(!release(f32::NAN));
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

        let v2 = encode_frame(&msg, 3);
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

    #[test]
    fn a_datagram_of_several_frames_with_garbage_between_decodes_every_good_frame() {
        let (r, truth) = fixture::instant();
        let set = sensor_messages(&r, &truth);
        let answer = controls(12_300_000, 0.2, 1.0);
        let mut bytes = b"junk\xfd\xfe".to_vec();
        for (i, msg) in set.iter().enumerate() {
            bytes.extend_from_slice(&encode_frame(msg, i as u8));
            bytes.extend_from_slice(&[0x00, 0xFD, 0x03]); // a frame start that is not one
        }
        let mut corrupt = encode_frame(&answer, 20);
        corrupt[12] ^= 0x55; // payload byte: bad CRC, skipped
        bytes.extend_from_slice(&corrupt);
        bytes.extend_from_slice(&encode_frame(&answer, 21));
        bytes.extend_from_slice(b"\xfd\xff\xff trailing");
        let mut want = set.clone();
        want.push(answer);
        assert_eq!(decode_datagram(&bytes), want);
    }

    fn feed(a: &mut SetAssembler, msgs: &[MavMessage]) -> Vec<ReceivedSet> {
        msgs.iter().filter_map(|m| a.push(m)).collect()
    }

    #[test]
    fn a_complete_set_yields_on_hil_sensor_only() {
        let (r, truth) = fixture::instant();
        let set = sensor_messages(&r, &truth);
        let mut a = SetAssembler::new();
        for m in &set[..8] {
            assert_eq!(a.push(m), None);
        }
        let got = a.push(&set[8]).expect("complete set");
        assert_eq!(got.time_usec, 12_300_000);
        assert_eq!(got.time_s, 12.3);
        assert_eq!(
            got.cable_tension_n,
            Some(f64::from(r.cable_tension_n as f32))
        );
        assert!(got.truth.is_some());
    }

    #[test]
    fn system_time_gives_every_later_set_its_utc() {
        let (r, truth) = fixture::instant();
        let mut a = SetAssembler::new();
        // Before any SYSTEM_TIME: no UTC.
        let got = feed(&mut a, &sensor_messages(&r, &truth));
        assert_eq!(got[0].utc_unix_us, None);
        let utc0 = 1_781_992_812_300_000;
        let with_utc = SensorSet {
            utc_unix_us: Some(utc0),
            ..r
        };
        let got = feed(&mut a, &sensor_messages(&with_utc, &truth));
        assert_eq!(got[0].utc_unix_us, Some(utc0));
        assert_eq!(
            a.latest().utc_offset_us,
            Some(utc0 as i64 - r.time_us as i64)
        );
        // A later set without SYSTEM_TIME keeps the clock running from the offset.
        let later = SensorSet {
            time_us: r.time_us + 2_500_000,
            ..r
        };
        let got = feed(&mut a, &sensor_messages(&later, &truth));
        assert_eq!(got[0].utc_unix_us, Some(utc0 + 2_500_000));
    }

    #[test]
    fn an_incomplete_set_yields_nothing() {
        let (r, truth) = fixture::instant();
        let set = sensor_messages(&r, &truth);
        // Each required message missing in turn: SIM_THE, SIM_TAIR, SIM_FLOW, HIL_GPS.
        for missing in [0, 1, 2, 6] {
            let msgs: Vec<MavMessage> = set
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != missing)
                .map(|(_, m)| m.clone())
                .collect();
            let mut a = SetAssembler::new();
            assert!(feed(&mut a, &msgs).is_empty(), "without message {missing}");
            // The next set completes it.
            assert_eq!(feed(&mut a, &set).len(), 1);
        }
        // A HIL_SENSOR alone, or first, is not a set.
        let mut a = SetAssembler::new();
        assert_eq!(a.push(&set[8]), None);
        assert_eq!(a.latest(), &LatestReadings::default());
    }

    #[test]
    fn load_cell_inclinometer_and_truth_are_optional() {
        let (r, truth) = fixture::instant();
        let set = sensor_messages(&r, &truth);
        let required: Vec<MavMessage> = [0, 1, 2, 6, 8].map(|i| set[i].clone()).to_vec();
        let mut a = SetAssembler::new();
        let got = feed(&mut a, &required);
        assert_eq!(got.len(), 1);
        let s = got[0];
        assert_eq!(
            (s.cable_tension_n, s.pod_theta_rad, s.pod_phi_rad, s.truth),
            (None, None, None, None)
        );
    }

    #[test]
    fn the_latest_values_are_kept_across_sets() {
        let (r, truth) = fixture::instant();
        let set = sensor_messages(&r, &truth);
        let mut a = SetAssembler::new();
        assert_eq!(feed(&mut a, &set).len(), 1);
        // Only a newer SIM_THE and a HIL_SENSOR: the rest is the previous set's.
        let newer = MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
            time_boot_ms: 12_400,
            value: 290.5,
            name: "SIM_THE".into(),
        });
        let unknown = MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
            time_boot_ms: 12_400,
            value: 1.0,
            name: "SIM_XYZ".into(),
        });
        let got = feed(
            &mut a,
            &[newer, unknown, controls(1, 0.0, 0.0), set[8].clone()],
        );
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].helium_temperature_k, 290.5);
        assert_eq!(
            got[0].air_temperature_k,
            f64::from(r.air_temperature_k as f32)
        );
        assert_eq!(a.latest().helium_temperature_k, Some(290.5));
        assert_eq!(a.latest().gps, Some(got[0].gps));
    }

    #[test]
    fn the_gnss_fix_age_is_the_age_of_the_latest_3d_fix_and_no_fix_is_infinite() {
        let (r, truth) = fixture::instant();
        let mut a = SetAssembler::new();
        let got = feed(&mut a, &sensor_messages(&r, &truth))[0];
        assert_eq!(got.gnss_fix_age_s, 0.0, "a fix with the set");
        // A set 1.5 s later without HIL_GPS (the receiver silent): the old fix, 1.5 s old.
        let later = SensorSet {
            time_us: r.time_us + 1_500_000,
            ..r
        };
        let mut set = sensor_messages(&later, &truth);
        set.remove(6);
        let got = feed(&mut a, &set)[0];
        assert_eq!(got.gnss_fix_age_s, 1.5);
        assert_eq!(got.gps.time_usec, r.time_us);
        // The receiver says NO_FIX: no fix at once; its fields are not taken.
        let lost = SensorSet {
            time_us: r.time_us + 1_600_000,
            gnss_fix: false,
            gps_altitude_m: 0.0,
            ..r
        };
        let set = sensor_messages(&lost, &truth);
        let MavMessage::HIL_GPS(g) = &set[6] else {
            panic!()
        };
        assert_eq!(
            (g.fix_type, g.satellites_visible),
            (crate::encode::GPS_NO_FIX, 0)
        );
        let got = feed(&mut a, &set)[0];
        assert_eq!(got.gnss_fix_age_s, f64::INFINITY);
        assert_eq!(
            got.gps.altitude_m,
            f64::from(mm_alt(r.gps_altitude_m)) / 1000.0
        );
        // A vehicle that never had a fix has no set.
        let mut fresh = SetAssembler::new();
        assert!(feed(&mut fresh, &sensor_messages(&lost, &truth)).is_empty());
    }

    fn mm_alt(m: f64) -> i32 {
        crate::wire::mm_i32(m)
    }

    /// The decoded values are the vehicle's own formulas (`src/mav/server.rs` before the
    /// contract moved), bit for bit.
    #[test]
    fn decoded_values_are_the_vehicles_formulas_bit_for_bit() {
        let (r, truth) = fixture::instant();
        let set = sensor_messages(&r, &truth);
        let mut a = SetAssembler::new();
        let got = feed(&mut a, &set)[0];
        let (
            MavMessage::HIL_GPS(g),
            MavMessage::HIL_STATE_QUATERNION(q),
            MavMessage::HIL_SENSOR(d),
        ) = (&set[6], &set[7], &set[8])
        else {
            panic!()
        };
        assert_eq!(got.time_s, d.time_usec as f64 / 1e6);
        assert_eq!(got.static_pressure_pa, f64::from(d.abs_pressure) * 100.0);
        assert_eq!(got.dp_pa, f64::from(d.diff_pressure) * 100.0);
        assert_eq!(got.ambient_temperature_k, f64::from(d.temperature) + 273.15);
        assert_eq!(got.gps.altitude_m, f64::from(g.alt) / 1000.0);
        assert_eq!(got.gps.velocity_down_mps, f64::from(g.vd) / 100.0);
        assert_eq!(
            (
                got.gps.lat_e7,
                got.gps.lon_e7,
                got.gps.vn_cms,
                got.gps.ve_cms
            ),
            (g.lat, g.lon, g.vn, g.ve)
        );
        let t = got.truth.unwrap();
        assert_eq!(t.body_rates_rps, [q.rollspeed, q.pitchspeed, q.yawspeed]);
        let [w, x, y, z] = q.attitude_quaternion.map(f64::from);
        let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
        let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
        let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
        assert_eq!(t.attitude_rpy_rad, [roll as f32, pitch as f32, yaw as f32]);
    }

    #[test]
    fn imu_groups_round_trip_and_are_absent_when_not_flagged() {
        let (mut r, truth) = fixture::instant();
        // Without an IMU: no group, and the sensor fields are 0.
        let set = sensor_messages(&r, &truth);
        let got = feed(&mut SetAssembler::new(), &set)[0];
        assert_eq!(got.imu, ImuFields::default());

        let imu = crate::ImuReading {
            accel_frd_mps2: [0.12, -0.05, -9.79],
            gyro_frd_rps: [0.001, -0.002, 0.0],
            mag_frd_gauss: [0.23, -0.01, 0.39],
        };
        r.imu = Some(imu);
        let set = sensor_messages(&r, &truth);
        let MavMessage::HIL_SENSOR(h) = &set[8] else {
            panic!()
        };
        assert_eq!(h.fields_updated.bits(), 0x1E00 | crate::IMU_FIELDS);
        let got = feed(&mut SetAssembler::new(), &set)[0];
        let wide = |v: [f64; 3]| Some(v.map(|x| f64::from(x as f32)));
        assert_eq!(got.imu.accel_frd_mps2, wide(imu.accel_frd_mps2));
        assert_eq!(got.imu.gyro_frd_rps, wide(imu.gyro_frd_rps));
        assert_eq!(got.imu.mag_frd_gauss, wide(imu.mag_frd_gauss));

        // A group with one of its bits missing is not a reading; the others still are.
        let mut partial = h.clone();
        partial.fields_updated =
            crate::dialect::HilSensorUpdatedFlags::from_bits_truncate(0x1E00 | 0x1FF & !0x2);
        let f = ImuFields::from_wire(&partial);
        assert_eq!(f.accel_frd_mps2, None);
        assert!(f.gyro_frd_rps.is_some() && f.mag_frd_gauss.is_some());
    }

    #[test]
    fn a_byte_stream_yields_every_frame_whatever_the_chunking() {
        let (r, truth) = fixture::instant();
        let set = sensor_messages(&r, &truth);
        let mut sequence = 0;
        let mut bytes = b"noise".to_vec();
        bytes.extend(crate::encode_set(&set, &mut sequence));
        bytes.extend([0xFD, 0x03, 0x00]); // a start byte and a bad frame
        bytes.extend(crate::encode_set(&set[..2], &mut sequence));
        for chunk in [1, 2, 7, 64, bytes.len()] {
            let mut f = FrameBuffer::new();
            let got: Vec<MavMessage> = bytes.chunks(chunk).flat_map(|c| f.push(c)).collect();
            assert_eq!(got.len(), set.len() + 2, "chunks of {chunk}");
            assert_eq!(got[..set.len()], set[..]);
            assert_eq!(got[set.len()..], set[..2]);
        }
        // MAVLink 1 too.
        let v1 = {
            let mut b = Vec::new();
            let h = MavHeader {
                system_id: 1,
                component_id: 1,
                sequence: 0,
            };
            mavlink::write_versioned_msg(&mut b, MavlinkVersion::V1, h, &controls(5, 0.1, 0.0))
                .unwrap();
            b
        };
        let mut f = FrameBuffer::new();
        let (a, b) = v1.split_at(4);
        assert!(f.push(a).is_empty());
        assert_eq!(f.push(b).len(), 1);
    }
}
