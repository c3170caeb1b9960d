//! # balloon-hil
//!
//! The wire contract of the hardware-in-the-loop (HIL) link: the simulator stands in for
//! the vehicle's sensors and blower, the autopilot flies it over MAVLink 2 on UDP. This
//! crate is the one place that says which messages go each way, in what order, with which
//! names, units, identities and integer clamping, with the code of both ends: the
//! simulator (`balloon-sim`) sends sets and reads answers with it; the vehicle's end is
//! [`SetAssembler`] (sets in) and [`actuator_message`] (answers out), which compute
//! exactly the values the vehicle's own decoder in `src/mav/server.rs` computes today, so
//! that it can switch to them without changing a flight.
//!
//! ## Layout
//! - This file: the contract (below), its constants, and the SI-unit domain types the two
//!   ends exchange: [`SensorSet`] and [`TruthState`] (simulator to autopilot),
//!   [`ActuatorCommand`] (the answer).
//! - [`encode`]: domain types to messages ([`sensor_messages`], [`actuator_message`]) and
//!   messages to MAVLink 2 frames ([`encode_frame`], [`encode_set`]).
//! - [`decode`]: datagrams to messages ([`decode_datagram`]), a byte stream to messages
//!   ([`FrameBuffer`]: the contract over TCP or serial), an answer to a command
//!   ([`parse_actuators`]), and the vehicle's receiver [`SetAssembler`], which yields a
//!   [`ReceivedSet`] on every complete set.
//! - [`wire`]: SI values to the integer wire types (rounding, clamping, the unknown
//!   course), the time conversions, and the quaternion-to-Euler conversion.
//!
//! Pure: no sockets, no clocks. The lockstep loop around it (waiting, resending, pacing)
//! is the simulator's (`balloon_sim::hil::run_link`); the vehicle's receive tasks are its
//! own.
//!
//! # The wire contract
//! The autopilot binds UDP `0.0.0.0:4560` ([`DEFAULT_PORT`]). The simulator (`balloon-sim
//! link --connect HOST:PORT`, default `127.0.0.1:4560`) sends from an ephemeral port and
//! receives the answers there. Every frame the simulator sends is MAVLink 2, ardupilotmega
//! dialect, system id [`SYSTEM_ID`] = 1, component id [`COMPONENT_ID`] = 51
//! (`MAV_COMP_ID_USER27`, one of the user range: the common dialect has no simulator
//! component id), sequence numbers counting up across all frames.
//!
//! Every simulation step (one model step at the configured rate, 10 Hz by default) the
//! simulator sends one *set*, all its frames back to back in ONE datagram (a receiver must
//! parse every frame of a datagram, as MAVLink over UDP allows), in this order
//! ([`sensor_messages`]):
//! 0. `SYSTEM_TIME` (id 2), when the simulator knows the UTC (it always does since the
//!    launch time is configured): `time_unix_usec` = simulated UTC, us since the Unix epoch
//!    (leap seconds not counted), at this set's instant; `time_boot_ms` = sim time in ms
//!    (wrapping at 2^32). Optional for the vehicle: without it the vehicle has no UTC.
//! 0b. `BATTERY_STATUS` (id 147), when the simulator models the battery (it does since its
//!    `[power]` model came in): `id` 0, `battery_function` ALL, `type` LION, `voltages[0]`
//!    = terminal voltage mV (the other cells `UINT16_MAX`: not sent), `current_battery` =
//!    current cA, positive discharging (charging is negative), `battery_remaining` = state
//!    of charge % (0-100), `current_consumed` / `energy_consumed` / `temperature` /
//!    `time_remaining` unknown (-1, -1, `INT16_MAX`, 0), `charge_state` EMERGENCY at 0 %,
//!    CHARGING while charging, OK otherwise ([`battery_status`]).
//!    Optional for the vehicle: without it the vehicle has no battery readings. The battery
//!    monitor reads the simulated battery exactly (no noise).
//! 1. `NAMED_VALUE_FLOAT` (id 251) x6, `time_boot_ms` = sim time in ms (wrapping at 2^32),
//!    `value` f32, in the order of [`NAMED_VALUES`]: `SIM_THE` = helium temperature, K;
//!    `SIM_TAIR` = ballonet air temperature, K; `SIM_FLOW` = blower flow meter, kg/s,
//!    positive into the ballonet; `SIM_TENS` = load cell, cable tension, N; `SIM_PODT` /
//!    `SIM_PODP` = pod inclinometer, the cable angles theta / phi, rad. (What `HIL_SENSOR`
//!    has no field for.)
//! 2. `HIL_GPS` (id 113): `time_usec` = sim time in us (time since boot, which MAVLink
//!    allows; the UTC is `SYSTEM_TIME`'s), `fix_type` 3, `lat`/`lon` degE7, `alt` mm AMSL,
//!    `vel` = ground speed cm/s (at most 65534), `vn`/`ve`/`vd` cm/s, `eph`/`epv` 100, `cog`
//!    cdeg in [0, 36000) (65535 below 0.1 m/s ground speed: unknown), `satellites_visible`
//!    12, `id` 0, `yaw` 0 (not available). A receiver without a fix (an injected GNSS loss)
//!    sends `fix_type` 1 (NO_FIX), `satellites_visible` 0, `eph`/`epv`/`vel`/`cog` 65535,
//!    velocities 0, and the last fix's `lat`/`lon`/`alt`. The vehicle uses the latest
//!    `HIL_GPS` with `fix_type` >= 3 and the age of that fix (`time_usec` of the `HIL_SENSOR`
//!    minus that of the fix); a `fix_type` below 3 means no fix at once.
//! 3. `HIL_STATE_QUATERNION` (id 115): truth, for ground-station display only:
//!    `attitude_quaternion` (w, x, y, z; body FRD to NED), body rates rad/s, `lat`/`lon`
//!    degE7, `alt` mm AMSL, `vx`/`vy`/`vz` cm/s NED; airspeeds and accelerations 0.
//! 4. `HIL_SENSOR` (id 107), LAST: it marks the set complete. `time_usec` = sim time in us
//!    (this drives the autopilot's clock), `abs_pressure` = ambient static pressure hPa,
//!    `diff_pressure` = envelope pressure difference (internal minus ambient) hPa,
//!    `temperature` = ambient temperature degC, `pressure_alt` = US Standard Atmosphere
//!    1976 altitude of the measured static pressure, m; `fields_updated` = ABS_PRESSURE |
//!    DIFF_PRESSURE | PRESSURE_ALT | TEMPERATURE = 0x200 | 0x400 | 0x800 | 0x1000 = 0x1E00
//!    ([`SENSOR_FIELDS`]); `id` 0. With the pod's IMU reporting ([`SensorSet::imu`]) also
//!    `xacc`/`yacc`/`zacc` = specific force, m/s^2, `xgyro`/`ygyro`/`zgyro` = body rates,
//!    rad/s, `xmag`/`ymag`/`zmag` = magnetic field, gauss, all in the body frame FRD, and
//!    `fields_updated` | XACC..ZMAG = 0x1FF ([`IMU_FIELDS`]); without it (an IMU-less or
//!    failed IMU) those fields are 0 and not flagged. A receiver takes a group (accelerometer
//!    0x7, gyro 0x38, magnetometer 0x1C0) only when all three of its bits are set.
//!
//! Integers are rounded to nearest and clamped to their wire type ([`wire`]); a NaN reads
//! as 0 in an integer field. Floats go on the wire as f32.
//!
//! GPS, pressures, temperatures, flow, load cell and inclinometer are readings (the
//! simulator's sensor model, with its noise and bias), never the truth;
//! `HIL_STATE_QUATERNION` is the truth (its lat/lon are the same as the GPS's: the sensor
//! model converts the true position to lat/lon without noise).
//!
//! The autopilot answers each `HIL_SENSOR` with `HIL_ACTUATOR_CONTROLS` (id 93,
//! [`actuator_message`]): `time_usec` = the `time_usec` of the `HIL_SENSOR` it answers;
//! `controls[0]` ([`CONTROL_BLOWER`]) = blower command in **kg/s, SI, not normalised to
//! [-1, 1]** (positive inflates; the model clamps it to the blower's limit; a non-finite
//! value reads as 0); `controls[1]` ([`CONTROL_RELEASE`]) >= [`RELEASE_THRESHOLD`] (0.5)
//! releases the launch hold (the autopilot sends 1.0; the simulator latches the release:
//! once released, the vehicle stays released whatever later answers say); `controls[2]`
//! ([`CONTROL_CUT`]) >= [`CUT_THRESHOLD`] (0.5) cuts the pod away (flight termination;
//! the autopilot sends 1.0 from the termination on; the simulator latches the cut as it
//! latches the release); the other controls are 0; `mode` = the autopilot's base mode (not used by the simulator); `flags`
//! = LOCKSTEP (1; not used by the simulator either). MAVLink 1 answers are accepted too;
//! anything else (other messages, garbage, bad CRCs) is ignored ([`parse_actuators`]).
//!
//! The vehicle's UTC: a `SYSTEM_TIME` followed by a `HIL_SENSOR` fixes the offset
//! `time_unix_usec - HIL_SENSOR.time_usec`; every later set's UTC is its `time_usec` plus
//! the latest offset ([`ReceivedSet::utc_unix_us`]), so a set without `SYSTEM_TIME` keeps
//! the clock.
//!
//! The autopilot acts on a set only when it is complete ([`SetAssembler`]): a
//! `HIL_SENSOR` counts once `SIM_THE`, `SIM_TAIR`, `SIM_FLOW` and a `HIL_GPS` with a 3-D fix
//! have arrived
//! (at any time before it; the latest value of each is kept); the load cell, the
//! inclinometer, the IMU fields and `HIL_STATE_QUATERNION` are optional (the IMU is
//! reported to ground stations, not used by the flight core). A `HIL_SENSOR` before that
//! is not answered.
//!
//! ## Known limitations
//! - Values cross as f32 (about 7 significant digits: 0.006 Pa at sea-level pressure in
//!   hPa, 1e-5 K) or as rounded integers (1 cm/s, 1 mm, 1e-7 deg); velocities beyond
//!   +-327.67 m/s clamp.
//! - `time_boot_ms` wraps after 49.7 days of sim time; `time_usec` does not.
//! - A reading that stops being sent keeps its last value at the vehicle: the set says
//!   nothing about the age of a `NAMED_VALUE_FLOAT`.
//! - No signing or authentication in the contract.
//! - The vehicle (`src/mav/server.rs`) still decodes the set and builds the answer by hand
//!   with its own literals; until it uses this crate, a change here must be made there too.

pub mod decode;
pub mod encode;
pub mod wire;

pub use decode::{
    BatteryReading, FrameBuffer, GpsReading, ImuFields, LatestReadings, ReceivedSet, SetAssembler,
    TruthReading, decode_datagram, parse_actuators,
};
pub use encode::{actuator_message, battery_status, encode_frame, encode_set, sensor_messages};
pub use wire::{battery_fields, euler_rpy_rad, time_usec};

/// The dialect both ends speak (ardupilotmega, a superset of common), re-exported so the
/// message types in this API need no second `mavlink` import.
pub use mavlink::dialects::ardupilotmega as dialect;

/// System id of the simulator's frames (the vehicle's own system id: the simulator is
/// the vehicle's hardware).
pub const SYSTEM_ID: u8 = 1;
/// Component id of the simulator's frames: 51 (`MAV_COMP_ID_USER27`; the common dialect
/// has no simulator component id).
pub const COMPONENT_ID: u8 = 51;
/// The autopilot's HIL port (the number PX4 uses for its simulator link).
pub const DEFAULT_PORT: u16 = 4560;
/// `controls[1]` at or above this releases the launch hold: halfway between "hold" (0)
/// and the 1.0 the autopilot sends, so a normalised or rounded value still reads right.
pub const RELEASE_THRESHOLD: f32 = 0.5;
/// `HIL_SENSOR.fields_updated`: abs_pressure | diff_pressure | pressure_alt | temperature
/// (the only fields the simulator fills).
pub const SENSOR_FIELDS: u32 = 0x200 | 0x400 | 0x800 | 0x1000;
/// `HIL_SENSOR.fields_updated` of the IMU: XACC..ZMAG (bits 0 to 8), set only while the
/// pod's IMU reports.
pub const IMU_FIELDS: u32 = 0x1FF;
/// The accelerometer's bits of `fields_updated` (XACC | YACC | ZACC).
pub const ACCEL_FIELDS: u32 = 0x7;
/// The gyro's bits of `fields_updated` (XGYRO | YGYRO | ZGYRO).
pub const GYRO_FIELDS: u32 = 0x38;
/// The magnetometer's bits of `fields_updated` (XMAG | YMAG | ZMAG).
pub const MAG_FIELDS: u32 = 0x1C0;
/// `HIL_ACTUATOR_CONTROLS.controls` index of the blower command, kg/s.
pub const CONTROL_BLOWER: usize = 0;
/// `HIL_ACTUATOR_CONTROLS.controls` index of the launch release (>= [`RELEASE_THRESHOLD`]).
pub const CONTROL_RELEASE: usize = 1;
/// `HIL_ACTUATOR_CONTROLS.controls` index of the cut-down (flight termination: the pod is
/// cut away under its parachute) (>= [`CUT_THRESHOLD`]).
pub const CONTROL_CUT: usize = 2;
/// `controls[2]` at or above this cuts the pod away: the same halfway rule as
/// [`RELEASE_THRESHOLD`].
pub const CUT_THRESHOLD: f32 = 0.5;

/// `NAMED_VALUE_FLOAT` name of the helium temperature, K.
pub const NAME_HELIUM_TEMPERATURE: &str = "SIM_THE";
/// `NAMED_VALUE_FLOAT` name of the ballonet air temperature, K.
pub const NAME_AIR_TEMPERATURE: &str = "SIM_TAIR";
/// `NAMED_VALUE_FLOAT` name of the blower flow meter, kg/s, positive into the ballonet.
pub const NAME_BLOWER_FLOW: &str = "SIM_FLOW";
/// `NAMED_VALUE_FLOAT` name of the load cell (cable tension), N.
pub const NAME_CABLE_TENSION: &str = "SIM_TENS";
/// `NAMED_VALUE_FLOAT` name of the pod inclinometer's cable angle theta, rad.
pub const NAME_POD_THETA: &str = "SIM_PODT";
/// `NAMED_VALUE_FLOAT` name of the pod inclinometer's cable angle phi, rad.
pub const NAME_POD_PHI: &str = "SIM_PODP";
/// The `NAMED_VALUE_FLOAT` names in the order they are sent.
pub const NAMED_VALUES: [&str; 6] = [
    NAME_HELIUM_TEMPERATURE,
    NAME_AIR_TEMPERATURE,
    NAME_BLOWER_FLOW,
    NAME_CABLE_TENSION,
    NAME_POD_THETA,
    NAME_POD_PHI,
];

/// What the vehicle's sensors read at one instant, SI units: the content of one set
/// (everything but the truth). Frames: NED, altitudes AMSL.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorSet {
    /// Sim time, us ([`time_usec`] of the sim time in s); `HIL_SENSOR.time_usec`.
    pub time_us: u64,
    /// Ambient static pressure, Pa.
    pub static_pressure_pa: f64,
    /// Envelope pressure difference, internal minus ambient, Pa.
    pub dp_pa: f64,
    /// Ambient air temperature, K.
    pub ambient_temperature_k: f64,
    /// Helium (lifting gas) temperature, K.
    pub helium_temperature_k: f64,
    /// Ballonet air temperature, K.
    pub air_temperature_k: f64,
    /// Blower flow meter, kg/s, positive into the ballonet.
    pub blower_flow_kgs: f64,
    /// Load cell: cable tension, N.
    pub cable_tension_n: f64,
    /// Pod inclinometer: cable angle theta, rad.
    pub pod_theta_rad: f64,
    /// Pod inclinometer: cable angle phi, rad.
    pub pod_phi_rad: f64,
    /// GNSS latitude, deg.
    pub latitude_deg: f64,
    /// GNSS longitude, deg.
    pub longitude_deg: f64,
    /// GNSS altitude, m AMSL.
    pub gps_altitude_m: f64,
    /// GNSS velocity, m/s NED.
    pub gps_velocity_ned_mps: [f64; 3],
    /// The GNSS receiver has a 3-D fix. Without one, `HIL_GPS` says `fix_type` 1 (NO_FIX)
    /// and the vehicle ignores its position and velocity.
    pub gnss_fix: bool,
    /// Simulated UTC at this instant, us since the Unix epoch (`SYSTEM_TIME`); `None`
    /// sends no `SYSTEM_TIME`.
    pub utc_unix_us: Option<u64>,
    /// The battery monitor (`BATTERY_STATUS`); `None` sends no `BATTERY_STATUS`.
    pub battery: Option<BatteryReading>,
    /// The pod's IMU, `None` when it does not report (no IMU, or a failed one).
    pub imu: Option<ImuReading>,
}

/// One sample of the pod's inertial and magnetic sensors, body frame FRD.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuReading {
    /// Accelerometer: specific force (acceleration minus gravity), m/s^2, FRD; about
    /// (0, 0, -9.8) at rest.
    pub accel_frd_mps2: [f64; 3],
    /// Gyro: body rates (roll, pitch, yaw), rad/s.
    pub gyro_frd_rps: [f64; 3],
    /// Magnetometer: the magnetic field, gauss, FRD.
    pub mag_frd_gauss: [f64; 3],
}

/// The true state at the instant of a [`SensorSet`], for display (`HIL_STATE_QUATERNION`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthState {
    /// Attitude quaternion (w, x, y, z), rotating body FRD to NED; the simulator computes
    /// it from its Euler angles.
    pub attitude_quaternion_wxyz: [f64; 4],
    /// Body rates (roll, pitch, yaw), rad/s.
    pub body_rates_rps: [f64; 3],
    /// Altitude, m AMSL.
    pub altitude_m: f64,
    /// Velocity, m/s NED.
    pub velocity_ned_mps: [f64; 3],
    /// Latitude, deg.
    pub latitude_deg: f64,
    /// Longitude, deg.
    pub longitude_deg: f64,
}

/// The autopilot's answer to one set (`HIL_ACTUATOR_CONTROLS`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorCommand {
    /// The `HIL_SENSOR.time_usec` answered, us.
    pub time_us: u64,
    /// Blower command, kg/s, positive inflates the ballonet (finite when parsed).
    pub blower_cmd_kgs: f64,
    /// Release the launch hold.
    pub release: bool,
    /// Cut the pod away (flight termination).
    pub cut: bool,
}

/// One instant of the default simulator configuration (released, blower 0.2 kg/s, 12.3 s
/// of flight), its values as the simulator computed them: the inputs of the golden test.
#[cfg(test)]
pub(crate) mod fixture {
    use super::{SensorSet, TruthState};

    pub(crate) fn instant() -> (SensorSet, TruthState) {
        let sensors = SensorSet {
            time_us: 12_300_000,
            static_pressure_pa: 101_064.675_681_553_94,
            dp_pa: -1.383_421_720_008_409_1,
            ambient_temperature_k: 288.069_841_076_090_03,
            helium_temperature_k: 288.286_850_710_146_84,
            air_temperature_k: 288.159_018_015_266_55,
            blower_flow_kgs: 0.204_267_848_629_262_3,
            cable_tension_n: 297.226_295_936_540_2,
            pod_theta_rad: -0.001_902_534_043_644_048_7,
            pod_phi_rad: 0.012_582_190_587_971_538,
            latitude_deg: 40.000_055_108_475_02,
            longitude_deg: 116.000_288_607_022_3,
            gps_altitude_m: 19.613_302_179_561_597,
            gps_velocity_ned_mps: [
                0.651_837_939_654_908_4,
                3.178_284_618_117_655,
                -1.654_616_777_701_553_7,
            ],
            gnss_fix: true,
            imu: None,
            // No SYSTEM_TIME and no BATTERY_STATUS: the set of the golden tests (their
            // indices); the tests of the time and the battery add them.
            utc_unix_us: None,
            battery: None,
        };
        let truth = TruthState {
            attitude_quaternion_wxyz: [
                0.999_980_396_560_969_5,
                -0.006_073_428_162_241_74,
                0.001_523_142_810_990_462,
                3.184_753_372_700_495_6e-7,
            ],
            body_rates_rps: [
                0.000_456_385_521_575_344_45,
                -0.000_111_601_124_180_265_54,
                -4.332_831_695_072_565e-21,
            ],
            altitude_m: 21.563_261_544_587_796,
            velocity_ned_mps: [
                0.764_765_876_293_687_6,
                3.070_079_853_607_350_4,
                -1.627_640_882_061_263_8,
            ],
            latitude_deg: sensors.latitude_deg,
            longitude_deg: sensors.longitude_deg,
        };
        (sensors, truth)
    }
}
