//! Both ends of the contract together: a sensor set and truth, encoded as the simulator
//! sends them (one datagram) and assembled as the vehicle receives them, come back as the
//! same SI values within the wire's precision (f32, 1 mm, 1 cm/s, 1e-7 deg); an answer
//! comes back as the same command.

use balloon_hil::dialect::MavModeFlag;
use balloon_hil::{
    ActuatorCommand, SensorSet, SetAssembler, TruthState, actuator_message, decode_datagram,
    encode_set, parse_actuators, sensor_messages,
};
use proptest::prelude::*;

/// The quaternion (w, x, y, z) of Z-Y-X Euler angles (body FRD to NED), as nalgebra's
/// `UnitQuaternion::from_euler_angles` gives it on the simulator's side.
fn quaternion(roll: f64, pitch: f64, yaw: f64) -> [f64; 4] {
    let (sr, cr) = (roll / 2.0).sin_cos();
    let (sp, cp) = (pitch / 2.0).sin_cos();
    let (sy, cy) = (yaw / 2.0).sin_cos();
    [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
}

/// `a` is `b` within `rel` of its magnitude plus `abs`.
fn near(a: f64, b: f64, rel: f64, abs: f64) -> bool {
    (a - b).abs() <= rel * b.abs() + abs
}

/// f32's relative precision (half an ulp) with a margin.
const F32: f64 = 1e-7;

fn sensor_set() -> impl Strategy<Value = SensorSet> {
    (
        (
            0u64..4_000_000_000_000,
            100.0..110_000.0f64,
            -500.0..1_000.0f64,
            180.0..330.0f64,
            150.0..350.0f64,
            150.0..350.0f64,
            -1.0..1.0f64,
        ),
        (
            0.0..2_000.0f64,
            -1.5..1.5f64,
            -1.5..1.5f64,
            -89.0..89.0f64,
            -180.0..180.0f64,
            -400.0..40_000.0f64,
            prop::array::uniform3(-100.0..100.0f64),
        ),
    )
        .prop_map(
            |((t, p, dp, amb, he, air, flow), (ten, th, ph, lat, lon, alt, v))| SensorSet {
                time_us: t,
                static_pressure_pa: p,
                dp_pa: dp,
                ambient_temperature_k: amb,
                helium_temperature_k: he,
                air_temperature_k: air,
                blower_flow_kgs: flow,
                cable_tension_n: ten,
                pod_theta_rad: th,
                pod_phi_rad: ph,
                latitude_deg: lat,
                longitude_deg: lon,
                gps_altitude_m: alt,
                gps_velocity_ned_mps: v,
                gnss_fix: true,
                imu: None,
                utc_unix_us: Some(t + 1_781_992_800_000_000),
                battery: None,
            },
        )
}

fn truth() -> impl Strategy<Value = ([f64; 3], TruthState)> {
    (
        -3.1..3.1f64,
        -1.4..1.4f64,
        -3.1..3.1f64,
        prop::array::uniform3(-1.0..1.0f64),
        -400.0..40_000.0f64,
        prop::array::uniform3(-100.0..100.0f64),
    )
        .prop_map(|(roll, pitch, yaw, rates, alt, v)| {
            (
                [roll, pitch, yaw],
                TruthState {
                    attitude_quaternion_wxyz: quaternion(roll, pitch, yaw),
                    body_rates_rps: rates,
                    altitude_m: alt,
                    velocity_ned_mps: v,
                    latitude_deg: 40.0,
                    longitude_deg: 116.0,
                },
            )
        })
}

proptest! {
    #[test]
    fn a_sensor_set_comes_back_as_the_same_si_values(s in sensor_set(), (rpy, t) in truth()) {
        let mut sequence = 0;
        let datagram = encode_set(&sensor_messages(&s, &t), &mut sequence);
        let mut a = SetAssembler::new();
        let got: Vec<_> = decode_datagram(&datagram).iter().filter_map(|m| a.push(m)).collect();
        prop_assert_eq!(got.len(), 1);
        let g = got[0];

        prop_assert_eq!(g.time_usec, s.time_us);
        prop_assert_eq!(g.time_s, s.time_us as f64 / 1e6);
        prop_assert!(near(g.static_pressure_pa, s.static_pressure_pa, F32, 0.0));
        prop_assert!(near(g.dp_pa, s.dp_pa, F32, 1e-9));
        // Sent as degC in f32: the error scales with |T - 273.15|, not T.
        prop_assert!(near(g.ambient_temperature_k, s.ambient_temperature_k, 0.0, 1e-5));
        prop_assert!(near(g.helium_temperature_k, s.helium_temperature_k, F32, 0.0));
        prop_assert!(near(g.air_temperature_k, s.air_temperature_k, F32, 0.0));
        prop_assert!(near(g.blower_flow_kgs, s.blower_flow_kgs, F32, 1e-12));
        prop_assert!(near(g.cable_tension_n.unwrap(), s.cable_tension_n, F32, 1e-9));
        prop_assert!(near(g.pod_theta_rad.unwrap(), s.pod_theta_rad, F32, 1e-12));
        prop_assert!(near(g.pod_phi_rad.unwrap(), s.pod_phi_rad, F32, 1e-12));
        // Rounded integers: half a unit.
        prop_assert!(near(g.gps.latitude_deg(), s.latitude_deg, 0.0, 0.5e-7 + 1e-12));
        prop_assert!(near(g.gps.longitude_deg(), s.longitude_deg, 0.0, 0.5e-7 + 1e-12));
        prop_assert!(near(g.gps.altitude_m, s.gps_altitude_m, 0.0, 0.5e-3 + 1e-9));
        let v = g.gps.velocity_ned_mps();
        for (got, sent) in v.iter().zip(s.gps_velocity_ned_mps) {
            prop_assert!(near(*got, sent, 0.0, 0.005 + 1e-9));
        }
        prop_assert_eq!(g.gps.velocity_down_mps, v[2]);
        // The standard altitude of the pressure, within f32.
        let h = balloon_physics::atmosphere::Atmosphere::standard()
            .altitude_for_pressure_m(s.static_pressure_pa);
        prop_assert!(near(g.pressure_altitude_m, h, F32, 1e-3));

        let tr = g.truth.unwrap();
        for i in 0..3 {
            prop_assert!(near(f64::from(tr.attitude_rpy_rad[i]), rpy[i], 0.0, 1e-5),
                "{:?} vs {:?}", tr.attitude_rpy_rad, rpy);
            prop_assert!(near(f64::from(tr.body_rates_rps[i]), t.body_rates_rps[i], F32, 1e-12));
            prop_assert!(near(tr.velocity_ned_mps[i], t.velocity_ned_mps[i], 0.0, 0.005 + 1e-9));
        }
        prop_assert!(near(tr.altitude_m, t.altitude_m, 0.0, 0.5e-3 + 1e-9));
    }

    #[test]
    fn an_answer_comes_back_as_the_same_command(
        time_us in any::<u64>(), blower in -2.0..2.0f64, release in any::<bool>(),
        cut in any::<bool>()
    ) {
        let cmd = ActuatorCommand { time_us, blower_cmd_kgs: blower, release, cut };
        let msg = actuator_message(&cmd, MavModeFlag::MAV_MODE_FLAG_HIL_ENABLED);
        let mut sequence = 0;
        let back = decode_datagram(&encode_set(&[msg], &mut sequence));
        prop_assert_eq!(back.len(), 1);
        let got = parse_actuators(&back[0]).unwrap();
        prop_assert_eq!(got.time_us, time_us);
        prop_assert_eq!(got.release, release);
        prop_assert_eq!(got.cut, cut);
        prop_assert_eq!(got.blower_cmd_kgs, f64::from(blower as f32));
    }
}
