//! Domain types to messages, messages to frames: what the simulator sends
//! ([`sensor_messages`], [`encode_set`]) and what the autopilot answers
//! ([`actuator_message`]).

use balloon_physics::atmosphere::Atmosphere;
use mavlink::{MavHeader, MavlinkVersion};

use crate::dialect::{
    BATTERY_STATUS_DATA, HIL_ACTUATOR_CONTROLS_DATA, HIL_GPS_DATA, HIL_SENSOR_DATA,
    HIL_STATE_QUATERNION_DATA, HilActuatorControlsFlags, HilSensorUpdatedFlags,
    MavBatteryChargeState, MavBatteryFault, MavBatteryFunction, MavBatteryMode, MavBatteryType,
    MavMessage, MavModeFlag, NAMED_VALUE_FLOAT_DATA, SYSTEM_TIME_DATA,
};
use crate::wire::{
    battery_fields, cm_i16, cog_cdeg, deg_e7, ground_speed_cms, mm_i32, time_boot_ms,
};
use crate::{
    ActuatorCommand, BatteryReading, COMPONENT_ID, CONTROL_BLOWER, CONTROL_CUT, CONTROL_RELEASE,
    IMU_FIELDS, NAME_AIR_TEMPERATURE, NAME_BLOWER_FLOW, NAME_CABLE_TENSION,
    NAME_HELIUM_TEMPERATURE, NAME_POD_PHI, NAME_POD_THETA, SENSOR_FIELDS, SYSTEM_ID, SensorSet,
    TruthState,
};

fn named(time_ms: u32, name: &str, value: f64) -> MavMessage {
    MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
        time_boot_ms: time_ms,
        value: value as f32,
        name: name.into(),
    })
}

/// `HIL_GPS.fix_type` of a receiver without a fix (`GPS_FIX_TYPE_NO_FIX`).
pub const GPS_NO_FIX: u8 = 1;

/// One set of messages for one instant, in the order they are sent: `SYSTEM_TIME` (when
/// `sensors.utc_unix_us` is known), `BATTERY_STATUS` (when `sensors.battery` is),
/// `NAMED_VALUE_FLOAT`
/// x6 (in the order of [`crate::NAMED_VALUES`]), `HIL_GPS`, `HIL_STATE_QUATERNION`,
/// `HIL_SENSOR` (last). All times are `sensors.time_us`.
pub fn sensor_messages(sensors: &SensorSet, truth: &TruthState) -> Vec<MavMessage> {
    let t_us = sensors.time_us;
    let t_ms = time_boot_ms(t_us);
    let r = sensors;

    let [vn, ve, vd] = r.gps_velocity_ned_mps;
    let gps = HIL_GPS_DATA {
        time_usec: t_us,
        lat: deg_e7(r.latitude_deg),
        lon: deg_e7(r.longitude_deg),
        alt: mm_i32(r.gps_altitude_m),
        eph: 100,
        epv: 100,
        vel: ground_speed_cms(vn, ve),
        vn: cm_i16(vn),
        ve: cm_i16(ve),
        vd: cm_i16(vd),
        cog: cog_cdeg(vn, ve),
        fix_type: 3,
        satellites_visible: 12,
        id: 0,
        yaw: 0,
    };
    // A receiver without a fix: NO_FIX, no satellites, accuracies and velocity unknown.
    let gps = if r.gnss_fix {
        gps
    } else {
        HIL_GPS_DATA {
            fix_type: GPS_NO_FIX,
            satellites_visible: 0,
            eph: u16::MAX,
            epv: u16::MAX,
            vel: u16::MAX,
            vn: 0,
            ve: 0,
            vd: 0,
            cog: u16::MAX,
            ..gps
        }
    };

    let [qw, qx, qy, qz] = truth.attitude_quaternion_wxyz;
    let [tvn, tve, tvd] = truth.velocity_ned_mps;
    let state = HIL_STATE_QUATERNION_DATA {
        time_usec: t_us,
        attitude_quaternion: [qw as f32, qx as f32, qy as f32, qz as f32],
        rollspeed: truth.body_rates_rps[0] as f32,
        pitchspeed: truth.body_rates_rps[1] as f32,
        yawspeed: truth.body_rates_rps[2] as f32,
        lat: deg_e7(truth.latitude_deg),
        lon: deg_e7(truth.longitude_deg),
        alt: mm_i32(truth.altitude_m),
        vx: cm_i16(tvn),
        vy: cm_i16(tve),
        vz: cm_i16(tvd),
        ind_airspeed: 0,
        true_airspeed: 0,
        xacc: 0,
        yacc: 0,
        zacc: 0,
    };

    let imu = r
        .imu
        .map_or(([0.0f32; 3], [0.0f32; 3], [0.0f32; 3], 0), |i| {
            (
                i.accel_frd_mps2.map(|v| v as f32),
                i.gyro_frd_rps.map(|v| v as f32),
                i.mag_frd_gauss.map(|v| v as f32),
                IMU_FIELDS,
            )
        });
    let ([xacc, yacc, zacc], [xgyro, ygyro, zgyro], [xmag, ymag, zmag], imu_fields) = imu;
    let sensor = HIL_SENSOR_DATA {
        time_usec: t_us,
        xacc,
        yacc,
        zacc,
        xgyro,
        ygyro,
        zgyro,
        xmag,
        ymag,
        zmag,
        abs_pressure: (r.static_pressure_pa / 100.0) as f32,
        diff_pressure: (r.dp_pa / 100.0) as f32,
        pressure_alt: Atmosphere::standard().altitude_for_pressure_m(r.static_pressure_pa) as f32,
        temperature: (r.ambient_temperature_k - 273.15) as f32,
        // Not `Default`: the generated bitflags default to their first flag (XACC).
        fields_updated: HilSensorUpdatedFlags::from_bits_truncate(SENSOR_FIELDS | imu_fields),
        id: 0,
    };

    let time = r.utc_unix_us.map(|utc| {
        MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
            time_unix_usec: utc,
            time_boot_ms: t_ms,
        })
    });
    let battery = r
        .battery
        .map(|b| MavMessage::BATTERY_STATUS(battery_status(&b)));
    time.into_iter()
        .chain(battery)
        .chain([
            named(t_ms, NAME_HELIUM_TEMPERATURE, r.helium_temperature_k),
            named(t_ms, NAME_AIR_TEMPERATURE, r.air_temperature_k),
            named(t_ms, NAME_BLOWER_FLOW, r.blower_flow_kgs),
            named(t_ms, NAME_CABLE_TENSION, r.cable_tension_n),
            named(t_ms, NAME_POD_THETA, r.pod_theta_rad),
            named(t_ms, NAME_POD_PHI, r.pod_phi_rad),
            MavMessage::HIL_GPS(gps),
            MavMessage::HIL_STATE_QUATERNION(state),
            MavMessage::HIL_SENSOR(sensor),
        ])
        .collect()
}

/// `BATTERY_STATUS` of a battery reading, as the contract gives it (the simulator sends
/// it; the vehicle streams the same to its ground stations): `voltages[0]`, current and
/// remaining from [`battery_fields`], the other cells unknown; `charge_state` EMERGENCY at
/// 0 %, CHARGING while the current is negative, OK otherwise.
pub fn battery_status(b: &BatteryReading) -> BATTERY_STATUS_DATA {
    let (mv, ca, pct) = battery_fields(b);
    let mut voltages = [u16::MAX; 10];
    voltages[0] = mv;
    BATTERY_STATUS_DATA {
        current_consumed: -1,
        energy_consumed: -1,
        temperature: i16::MAX,
        voltages,
        current_battery: ca,
        id: 0,
        battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
        mavtype: MavBatteryType::MAV_BATTERY_TYPE_LION,
        battery_remaining: pct,
        time_remaining: 0,
        charge_state: if pct == 0 {
            MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_EMERGENCY
        } else if ca < -1 {
            MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_CHARGING
        } else {
            MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_OK
        },
        voltages_ext: [0; 4],
        mode: MavBatteryMode::MAV_BATTERY_MODE_UNKNOWN,
        fault_bitmask: MavBatteryFault::empty(),
    }
}

/// The autopilot's answer: `HIL_ACTUATOR_CONTROLS` with `time_usec` = `cmd.time_us`,
/// `controls[0]` = the blower command in kg/s (as f32), `controls[1]` = 1.0 to release
/// (0.0 otherwise), the other controls 0, `mode` = `base_mode`, `flags` = LOCKSTEP.
pub fn actuator_message(cmd: &ActuatorCommand, base_mode: MavModeFlag) -> MavMessage {
    let mut controls = [0.0f32; 16];
    controls[CONTROL_BLOWER] = cmd.blower_cmd_kgs as f32;
    controls[CONTROL_RELEASE] = if cmd.release { 1.0 } else { 0.0 };
    controls[CONTROL_CUT] = if cmd.cut { 1.0 } else { 0.0 };
    MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
        time_usec: cmd.time_us,
        controls,
        mode: base_mode,
        // Said explicitly: the generated bitflags' Default is their first flag.
        flags: HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
    })
}

/// One message as a MAVLink 2 frame from the simulator's identity ([`SYSTEM_ID`],
/// [`COMPONENT_ID`]) with this sequence number.
pub fn encode_frame(msg: &MavMessage, sequence: u8) -> Vec<u8> {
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

/// A whole set as one datagram: its frames back to back ([`encode_frame`]), numbered from
/// `*sequence` on; `*sequence` is left at the number of the next frame (wrapping).
pub fn encode_set(set: &[MavMessage], sequence: &mut u8) -> Vec<u8> {
    let mut datagram = Vec::with_capacity(512);
    for msg in set {
        datagram.extend_from_slice(&encode_frame(msg, *sequence));
        *sequence = sequence.wrapping_add(1);
    }
    datagram
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixture;
    use crate::{NAMED_VALUES, decode_datagram};
    use mavlink::Message;

    fn name(m: &MavMessage) -> (String, f32, u32) {
        match m {
            MavMessage::NAMED_VALUE_FLOAT(n) => (
                n.name.to_str().unwrap().to_string(),
                n.value,
                n.time_boot_ms,
            ),
            other => panic!("not a NAMED_VALUE_FLOAT: {other:?}"),
        }
    }

    #[test]
    fn a_known_utc_puts_system_time_first_and_changes_nothing_else() {
        let (r, truth) = fixture::instant();
        let without = sensor_messages(&r, &truth);
        let with_utc = SensorSet {
            utc_unix_us: Some(1_781_992_812_300_000),
            ..r
        };
        let set = sensor_messages(&with_utc, &truth);
        let MavMessage::SYSTEM_TIME(st) = &set[0] else {
            panic!("{:?}", set[0])
        };
        assert_eq!(
            (st.time_unix_usec, st.time_boot_ms),
            (1_781_992_812_300_000, 12_300)
        );
        assert_eq!(&set[1..], &without[..]);
    }

    #[test]
    fn a_battery_puts_battery_status_after_the_time_and_reads_back_in_si() {
        let (r, truth) = fixture::instant();
        let without = sensor_messages(&r, &truth);
        let battery = crate::BatteryReading {
            voltage_v: 27.834,
            current_a: -3.216,
            remaining: 0.8149,
        };
        let with = SensorSet {
            utc_unix_us: Some(1_781_992_812_300_000),
            battery: Some(battery),
            ..r
        };
        let set = sensor_messages(&with, &truth);
        let MavMessage::BATTERY_STATUS(b) = &set[1] else {
            panic!("{:?}", set[1])
        };
        assert_eq!(b.voltages[0], 27_834);
        assert!(b.voltages[1..].iter().all(|v| *v == u16::MAX));
        assert_eq!((b.current_battery, b.battery_remaining), (-322, 81));
        assert_eq!(&set[2..], &without[..]);
        // Through the frames and the vehicle's assembler: the reading in SI units.
        let mut seq = 0;
        let datagram = encode_set(&set, &mut seq);
        let mut a = crate::SetAssembler::new();
        for m in decode_datagram(&datagram) {
            a.push(&m);
        }
        let got = a.latest().battery.unwrap();
        assert_eq!(
            (got.voltage_v, got.current_a, got.remaining),
            (27.834, -3.22, 0.81)
        );
    }

    #[test]
    fn a_set_is_six_named_values_gps_state_and_sensor_last() {
        let (r, truth) = fixture::instant();
        let set = sensor_messages(&r, &truth);
        let ids: Vec<u32> = set.iter().map(Message::message_id).collect();
        assert_eq!(ids, [251, 251, 251, 251, 251, 251, 113, 115, 107]);

        let names: Vec<(String, f32, u32)> = set[..6].iter().map(name).collect();
        let values = [
            r.helium_temperature_k,
            r.air_temperature_k,
            r.blower_flow_kgs,
            r.cable_tension_n,
            r.pod_theta_rad,
            r.pod_phi_rad,
        ];
        for ((got, want_name), want_value) in names.iter().zip(NAMED_VALUES).zip(values) {
            assert_eq!(got, &(want_name.to_string(), want_value as f32, 12_300));
        }
        assert_eq!(
            NAMED_VALUES,
            [
                "SIM_THE", "SIM_TAIR", "SIM_FLOW", "SIM_TENS", "SIM_PODT", "SIM_PODP"
            ]
        );

        let MavMessage::HIL_GPS(g) = &set[6] else {
            panic!()
        };
        assert_eq!(
            (g.time_usec, g.fix_type, g.satellites_visible),
            (12_300_000, 3, 12)
        );
        assert_eq!((g.eph, g.epv, g.id, g.yaw), (100, 100, 0, 0));
        assert_eq!((g.lat, g.lon), (400_000_551, 1_160_002_886));
        assert_eq!(g.alt, 19_613);
        assert_eq!((g.vn, g.ve, g.vd), (65, 318, -165));
        assert_eq!(g.vel, 324); // hypot(0.652, 3.178) m/s
        assert_eq!(g.cog, 7_841); // 78.41 deg: east-north-east

        let MavMessage::HIL_STATE_QUATERNION(q) = &set[7] else {
            panic!()
        };
        assert_eq!(q.time_usec, 12_300_000);
        assert_eq!(
            q.attitude_quaternion[0],
            truth.attitude_quaternion_wxyz[0] as f32
        );
        assert_eq!(q.rollspeed, truth.body_rates_rps[0] as f32);
        assert_eq!((q.lat, q.lon), (g.lat, g.lon));
        assert_eq!(q.alt, 21_563);
        assert_eq!((q.vx, q.vy, q.vz), (76, 307, -163));
        assert_eq!((q.ind_airspeed, q.true_airspeed), (0, 0));
        assert_eq!((q.xacc, q.yacc, q.zacc), (0, 0, 0));

        let MavMessage::HIL_SENSOR(s) = &set[8] else {
            panic!()
        };
        assert_eq!(s.time_usec, 12_300_000);
        assert_eq!(s.abs_pressure, (r.static_pressure_pa / 100.0) as f32);
        assert_eq!(s.diff_pressure, (r.dp_pa / 100.0) as f32);
        assert_eq!(s.temperature, (r.ambient_temperature_k - 273.15) as f32);
        assert_eq!(s.fields_updated.bits(), 0x1E00);
        assert_eq!(s.id, 0);
        // The standard altitude of 1010.6 hPa: about 21.6 m.
        assert!((s.pressure_alt - 21.6).abs() < 1.0, "{}", s.pressure_alt);
        assert_eq!((s.xacc, s.xgyro, s.xmag), (0.0, 0.0, 0.0));
    }

    /// The frames of one instant exactly as the simulator sent them before this crate
    /// existed (`balloon-sim` at 8a52230, `Config::default()`, released, 0.2 kg/s, 12.3 s;
    /// sequence numbers 0..9): the contract moved, the bytes did not.
    #[test]
    fn golden_set_bytes_are_the_simulators_before_the_contract_moved() {
        const GOLDEN: [&str; 9] = [
            "fd0f0000000133fb00000c300000b824904353494d5f544845ec70",
            "fd100000010133fb00000c3000005b14904353494d5f54414952f7fd",
            "fd100000020133fb00000c300000972b513e53494d5f464c4f572916",
            "fd100000030133fb00000c300000f79c944353494d5f54454e53e2b3",
            "fd100000040133fb00000c300000735ef9ba53494d5f504f4454eaa2",
            "fd100000050133fb00000c30000088254e3c53494d5f504f4450432a",
            "fd240000060133710000e0aebb00000000002786d717463d24459d4c000064006400440141003e015bffa11e030c8704",
            "fd360000070133730000e0aebb0000000000b7fe7f3f9c03c7bb31a4c73aebfaaa340747ef39660beab894b0a39d2786d717463d24453b5400004c0033015dff37a6",
            "fd3e00000801336b0000e0aebb000000000000000000000000000000000000000000000000000000000000000000000000000000000064a97c44eaa862bc7b8aad41abb76e41001ef407",
        ];
        let (r, truth) = fixture::instant();
        let set = sensor_messages(&r, &truth);
        let mut sequence = 0;
        let datagram = encode_set(&set, &mut sequence);
        assert_eq!(sequence, 9);
        let hex = |b: &[u8]| b.iter().map(|x| format!("{x:02x}")).collect::<String>();
        for (i, msg) in set.iter().enumerate() {
            assert_eq!(hex(&encode_frame(msg, i as u8)), GOLDEN[i], "frame {i}");
        }
        assert_eq!(hex(&datagram), GOLDEN.concat());
    }

    #[test]
    fn frames_round_trip_as_mavlink2_from_the_sim_identity() {
        let (r, truth) = fixture::instant();
        for (i, msg) in sensor_messages(&r, &truth).iter().enumerate() {
            let bytes = encode_frame(msg, i as u8);
            assert_eq!(bytes[0], 0xFD, "MAVLink 2");
            assert_eq!((bytes[4], bytes[5], bytes[6]), (i as u8, 1, 51));
            assert_eq!(decode_datagram(&bytes), vec![msg.clone()]);
        }
    }

    #[test]
    fn set_sequence_numbers_wrap() {
        let (r, truth) = fixture::instant();
        let set = sensor_messages(&r, &truth);
        let mut sequence = 250;
        let datagram = encode_set(&set, &mut sequence);
        assert_eq!(sequence, 3);
        assert_eq!(decode_datagram(&datagram), set);
    }

    #[test]
    fn extreme_readings_clamp_instead_of_wrapping() {
        let (mut r, mut truth) = fixture::instant();
        r.gps_velocity_ned_mps = [1e6, -1e6, f64::NAN];
        r.latitude_deg = 1e300;
        r.longitude_deg = -1e300;
        r.gps_altitude_m = 1e12;
        truth.velocity_ned_mps = [-1e6, 1e6, 400.0];
        truth.altitude_m = -1e12;
        let set = sensor_messages(&r, &truth);
        let MavMessage::HIL_GPS(g) = &set[6] else {
            panic!()
        };
        assert_eq!((g.vn, g.ve, g.vd), (i16::MAX, i16::MIN, 0));
        assert_eq!((g.lat, g.lon, g.alt), (i32::MAX, i32::MIN, i32::MAX));
        assert_eq!(g.vel, 65_534);
        assert_eq!(g.cog, 31_500);
        let MavMessage::HIL_STATE_QUATERNION(q) = &set[7] else {
            panic!()
        };
        assert_eq!((q.vx, q.vy, q.vz), (i16::MIN, i16::MAX, i16::MAX));
        assert_eq!(q.alt, i32::MIN);
    }

    #[test]
    fn the_answer_echoes_the_time_and_says_lockstep() {
        let cmd = ActuatorCommand {
            time_us: 12_300_000,
            blower_cmd_kgs: -0.25,
            release: true,
            cut: false,
        };
        let mode = MavModeFlag::MAV_MODE_FLAG_HIL_ENABLED | MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        let MavMessage::HIL_ACTUATOR_CONTROLS(c) = actuator_message(&cmd, mode) else {
            panic!()
        };
        assert_eq!(c.time_usec, 12_300_000);
        assert_eq!(c.controls[..2], [-0.25, 1.0]);
        assert!(c.controls[2..].iter().all(|&x| x == 0.0));
        let MavMessage::HIL_ACTUATOR_CONTROLS(c) =
            actuator_message(&ActuatorCommand { cut: true, ..cmd }, mode)
        else {
            panic!()
        };
        assert_eq!(
            c.controls[..3],
            [-0.25, 1.0, 1.0],
            "the cut-down is controls[2]"
        );
        assert!(c.controls[3..].iter().all(|&x| x == 0.0));
        assert_eq!(c.mode, mode);
        assert_eq!(c.flags.bits(), 1);
        let held = actuator_message(
            &ActuatorCommand {
                release: false,
                ..cmd
            },
            mode,
        );
        let MavMessage::HIL_ACTUATOR_CONTROLS(c) = held else {
            panic!()
        };
        assert_eq!(c.controls[1], 0.0);
    }
}
