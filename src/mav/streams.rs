//! Telemetry: the table of periodic messages ([`STREAMS`], keyed by the dialect's message ids),
//! the scheduler of one client ([`Schedule`]) and of one link ([`LinkSchedules`]), and the
//! builders of every message the vehicle reports about itself ([`Telemetry`]), periodic or on
//! request. Pure: the caller passes the time in and sends what comes out.
//!
//! Rates are wall-clock, whatever the simulation speed; `SET_MESSAGE_INTERVAL` changes them for
//! the client that sent it: per peer on a `udpin` link (several ground stations share the
//! port, and one switching a stream off must not silence it for the others), per link on a
//! `udpout` link (one remote). A peer's rates are forgotten when it times out; it comes back
//! with the defaults. The event loop ticks every [`super::server::TELEMETRY_PERIOD`] (100 ms),
//! so no stream is faster than 10 Hz.
//!
//! What the messages say (docs/mavlink.md has the table):
//! - `SYS_STATUS`: the sensors the simulator link delivers (absolute and differential pressure,
//!   GPS) are present and enabled when there is such a link, and healthy only while it
//!   delivers fresh sensor sets and the core has an estimate; the extended sensor fields are
//!   empty (the generated bitflags' `Default` would be their first flag, a recovery system);
//!   the battery (BATTERY bit, `voltage_battery` mV, `current_battery` cA, `battery_remaining`
//!   %) as the simulator's `BATTERY_STATUS` says it, present once it has, healthy while not
//!   empty; before that no battery (65535, -1, -1); `BATTERY_STATUS` (0.5 Hz) repeats it
//!   with the cell fields unknown. PREARM_CHECK is present with
//!   a sensor link and healthy while the vehicle can really be released
//!   ([`Telemetry::ready_to_release`]; MAVSDK's `is_armable`). The geofence health bit is "not
//!   breached", set with or without a fence, as ArduPilot sends it. The pod's IMU: 3D_ACCEL,
//!   3D_GYRO and 3D_MAG present and enabled once that sensor has reported over the simulator
//!   link, healthy while its latest sample is fresh and plausible ([`super::hil::ImuStatus`];
//!   MAVSDK's accelerometer / gyrometer / magnetometer "calibration ok" are these bits).
//! - `SCALED_IMU`: the latest IMU samples in mG, mrad/s, mgauss (none before the first).
//! - `LOCAL_POSITION_NED`: north/east of home from the GNSS fix, down from the estimate.
//! - On request: `PROTOCOL_VERSION` ([`protocol_version`]), `MESSAGE_INTERVAL` of one client's
//!   schedule ([`message_interval`]); `TIMESYNC` answers ([`timesync_reply`]).
//! - Position, altitude, speeds: the core's estimate (the home altitude before the first
//!   one); latitude/longitude and horizontal velocity from the simulator's `HIL_GPS` (home
//!   before the first fix); attitude from `HIL_STATE_QUATERNION`.
//! - Failsafes ([`balloon_flight::failsafe`]): `HEARTBEAT.system_status` CRITICAL while one of
//!   the vehicle's own is engaged (sensor link or data, GNSS, blower; not the ground-station
//!   link, which only STATUSTEXT and the action report); the blower is
//!   `SYS_STATUS` MOTOR_OUTPUTS (present and enabled with a simulator link, unhealthy while
//!   its failsafe is engaged), the GPS bit is unhealthy while GNSS is lost;
//!   `GPS_RAW_INT.fix_type` is 3D_FIX, NO_FIX while GNSS is lost, NO_GPS before any data;
//!   `ESTIMATOR_STATUS.pos_vert_accuracy` is the estimate's vertical uncertainty (1 sigma, m;
//!   it grows while the altitude is barometric).
//! - Wind ([`Autopilot::wind_estimate`]: the GNSS horizontal velocity of the released
//!   balloon, which drifts with the air): `WIND_COV` (what QGroundControl's wind display
//!   reads; NaN wind before the release or without a fix, as the spec says for unknown;
//!   vertical wind, variabilities unknown: NaN; accuracy the GNSS velocity's, unknown: 0)
//!   and ArduPilot's `WIND` (direction it blows from, speed; NaN while unknown, vertical
//!   speed unknown: NaN).
//! - Time: `SYSTEM_TIME.time_unix_usec` and `GPS_RAW_INT.time_usec` are the simulated UTC
//!   (the simulator's `SYSTEM_TIME`, [`Hil::utc_offset_us`], added to the vehicle's clock);
//!   before the simulator has sent it, `time_unix_usec` is 0 (unknown) and `GPS_RAW_INT`
//!   carries the time since boot, as MAVLink allows.
//! - The balloon's own quantities as a group of `NAMED_VALUE_FLOAT`
//!   ([`Telemetry::named_values`]), requested and scheduled under that message's id.
//!
//! Known limitations: controllers (`Z_ALTITUDE_CONTROL`) and the logs are not reported in
//! `SYS_STATUS`; `GPS_RAW_INT` carries the receiver's HDOP / VDOP, speed, course and satellites from `HIL_GPS` while the vehicle flies on its fix (unknown otherwise); `VFR_HUD.heading` and `GLOBAL_POSITION_INT.hdg` are unknown.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::time::Instant;

use mavlink::MessageData;

use super::codec::Identity;
use super::dialect::*;
use super::hil::{Hil, ImuStatus};
use super::mission_protocol;
use super::modes;
use balloon_flight::autopilot::{Autopilot, MissionState as CoreMissionState};
use balloon_flight::fence::{LatLon, local_en_m};
use balloon_flight::sensor_check::Sensor;

/// A periodic message and its default rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stream {
    pub message_id: u32,
    pub default_rate_hz: f64,
}

/// The periodic messages. HEARTBEAT has its own 1 Hz timer; `NAMED_VALUE_FLOAT` stands for the
/// whole group of the balloon's quantities.
pub const STREAMS: &[Stream] = &[
    stream(SYS_STATUS_DATA::ID, 1.0),
    stream(GLOBAL_POSITION_INT_DATA::ID, 2.0),
    stream(ALTITUDE_DATA::ID, 2.0),
    stream(VFR_HUD_DATA::ID, 2.0),
    stream(ATTITUDE_DATA::ID, 2.0),
    stream(SCALED_PRESSURE_DATA::ID, 2.0),
    stream(SCALED_IMU_DATA::ID, 2.0),
    stream(EXTENDED_SYS_STATE_DATA::ID, 1.0),
    stream(MISSION_CURRENT_DATA::ID, 1.0),
    stream(NAMED_VALUE_FLOAT_DATA::ID, 1.0),
    stream(HOME_POSITION_DATA::ID, 0.2),
    stream(CURRENT_MODE_DATA::ID, 0.5),
    stream(GPS_RAW_INT_DATA::ID, 1.0),
    stream(ESTIMATOR_STATUS_DATA::ID, 1.0),
    stream(LOCAL_POSITION_NED_DATA::ID, 1.0),
    stream(WIND_COV_DATA::ID, 1.0),
    stream(WIND_DATA::ID, 1.0),
    stream(SYSTEM_TIME_DATA::ID, 1.0),
    stream(BATTERY_STATUS_DATA::ID, 0.5),
];

const fn stream(message_id: u32, default_rate_hz: f64) -> Stream {
    Stream {
        message_id,
        default_rate_hz,
    }
}

/// A message is sent this much before its interval is over, s: the scheduler ticks every
/// 100 ms with some jitter, and without the allowance a 2 Hz stream that comes due just
/// after a tick would wait for the next one and slip towards 1.7 Hz.
pub const EARLY_S: f64 = 0.05;

/// Standard gravity, m/s^2: SCALED_IMU's milli-g.
const STANDARD_GRAVITY_MPS2: f64 = 9.806_65;

/// `HEARTBEAT.mavlink_version`: the dialect's minor MAVLink version (the field's fixed value).
const HEARTBEAT_MAVLINK_VERSION: u8 = MINOR_MAVLINK_VERSION;
/// `AUTOPILOT_VERSION.flight_sw_version` (the value every release so far has sent).
const FLIGHT_SW_VERSION: u32 = 0x0001_0000;
/// `AUTOPILOT_VERSION.uid`: this base plus the system id, so vehicles on one network differ.
const UID_BASE: u64 = 0xBA11_0000;
/// `PROTOCOL_VERSION.version` / `max_version`: MAVLink 2 (the spec's 200), the version the
/// vehicle sends; `min_version` 100: MAVLink 1 frames are accepted too.
const MAVLINK_VERSION_2: u16 = 200;
const MAVLINK_VERSION_1: u16 = 100;

/// `PROTOCOL_VERSION`: MAVLink 2 sent, 1 and 2 accepted. The hashes are unknown (zero, as the
/// spec allows): the vehicle is built from the `mavlink` crate's generated dialect, not from a
/// C library with a git hash. QGroundControl caps a vehicle that does not answer at MAVLink 1.
/// The message is deprecated in the dialect (2025-11) and still requested by QGroundControl's
/// initial connection, hence the `allow`.
#[allow(deprecated)]
pub fn protocol_version() -> MavMessage {
    MavMessage::PROTOCOL_VERSION(PROTOCOL_VERSION_DATA {
        version: MAVLINK_VERSION_2,
        min_version: MAVLINK_VERSION_1,
        max_version: MAVLINK_VERSION_2,
        spec_version_hash: [0; 8],
        library_version_hash: [0; 8],
    })
}

/// The answer to a `TIMESYNC` request (`tc1` 0), as PX4 and ArduPilot give it: `tc1` = the
/// vehicle's clock in ns, `ts1` echoed, addressed to the requester. `None` for a reply (`tc1`
/// non-zero: the vehicle does not synchronise to anyone) or a request for another system or
/// component.
///
/// The clock is the one of the vehicle's own timestamps (`time_boot_ms`, `time_usec`): flight
/// time, the simulator's clock in lockstep (`now_ns`). It is at least 1 ns, because a `tc1` of 0
/// would make the answer a request.
pub fn timesync_reply(
    request: &TIMESYNC_DATA,
    requester: &mavlink::MavHeader,
    us: Identity,
    now_ns: i64,
) -> Option<MavMessage> {
    if request.tc1 != 0 || !us.is_addressed_by(request.target_system, request.target_component) {
        return None;
    }
    Some(MavMessage::TIMESYNC(TIMESYNC_DATA {
        tc1: now_ns.max(1),
        ts1: request.ts1,
        target_system: requester.system_id as u8,
        target_component: requester.component_id,
    }))
}

/// `MESSAGE_INTERVAL` for `message_id` as one client's schedule has it: the interval in us,
/// -1 when the vehicle builds the message but does not stream it to this client (switched off,
/// or only sent on request), 0 when it never builds it (the spec's "not available").
pub fn message_interval(message_id: u32, schedule: &Schedule) -> MavMessage {
    let interval_us = match schedule.interval_s(message_id) {
        Some(s) => (s * 1e6).round().clamp(1.0, f64::from(i32::MAX)) as i32,
        None if produces(message_id) => -1,
        None => 0,
    };
    MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
        interval_us,
        message_id: u16::try_from(message_id).unwrap_or(u16::MAX),
    })
}

/// The default interval of a periodic message, s; `None` if it is not one.
pub fn default_interval_s(message_id: u32) -> Option<f64> {
    STREAMS
        .iter()
        .find(|s| s.message_id == message_id)
        .map(|s| 1.0 / s.default_rate_hz)
}

/// Whether a message can be sent now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Availability {
    /// [`Telemetry::messages`] builds it now (the `NAMED_VALUE_FLOAT` group may be empty
    /// before the first estimate).
    Now,
    /// A message the vehicle produces, with nothing to report yet (`SCALED_PRESSURE` before
    /// the first sensor data).
    NotYet,
    /// Not a message the vehicle produces on request or by interval.
    Never,
}

/// Whether message `message_id` is available, given whether sensor data and IMU data have
/// arrived.
#[allow(deprecated)] // PROTOCOL_VERSION, see `protocol_version`
pub fn availability(message_id: u32, have_sensor_data: bool, have_imu_data: bool) -> Availability {
    match message_id {
        SCALED_IMU_DATA::ID if !have_imu_data => Availability::NotYet,
        // BATTERY_STATUS needs the simulator's battery, which comes with its sensor sets.
        SCALED_PRESSURE_DATA::ID | ESTIMATOR_STATUS_DATA::ID | BATTERY_STATUS_DATA::ID
            if !have_sensor_data =>
        {
            Availability::NotYet
        }
        HEARTBEAT_DATA::ID
        | AUTOPILOT_VERSION_DATA::ID
        | PROTOCOL_VERSION_DATA::ID
        | HIGH_LATENCY2_DATA::ID => Availability::Now,
        id if default_interval_s(id).is_some() => Availability::Now,
        _ => Availability::Never,
    }
}

/// Whether the vehicle builds message `message_id` at all (on request or by interval), with
/// or without something to report yet.
pub fn produces(message_id: u32) -> bool {
    availability(message_id, true, true) != Availability::Never
}

/// One link's message intervals and when each message was last sent.
#[derive(Debug, Clone)]
pub struct Schedule {
    /// Per message id: interval s (`None` = disabled) and last send.
    entries: BTreeMap<u32, (Option<f64>, Option<Instant>)>,
}

impl Default for Schedule {
    fn default() -> Self {
        Self::new()
    }
}

impl Schedule {
    /// Every stream of [`STREAMS`] at its default rate, none sent yet.
    pub fn new() -> Self {
        Self {
            entries: STREAMS
                .iter()
                .map(|s| (s.message_id, (Some(1.0 / s.default_rate_hz), None)))
                .collect(),
        }
    }

    /// Sets a message's interval (`None`: off); when it was last sent is kept.
    pub fn set_interval(&mut self, message_id: u32, interval_s: Option<f64>) {
        self.entries.entry(message_id).or_insert((None, None)).0 = interval_s;
    }

    /// The interval of a message, s (`None`: not sent periodically).
    pub fn interval_s(&self, message_id: u32) -> Option<f64> {
        self.entries.get(&message_id).and_then(|e| e.0)
    }

    /// The messages due at `now`, in message-id order, marked as sent.
    pub fn due(&mut self, now: Instant) -> Vec<u32> {
        let mut due = Vec::new();
        for (id, (interval_s, last)) in &mut self.entries {
            let Some(iv) = *interval_s else { continue };
            if last.is_none_or(|t| now.duration_since(t).as_secs_f64() >= iv - EARLY_S) {
                *last = Some(now);
                due.push(*id);
            }
        }
        due
    }
}

/// The schedules of one link: one for the link (`udpout`: its one remote), or one per peer
/// (`udpin`), made when the peer is first a target and dropped when it no longer is.
#[derive(Debug, Clone)]
pub struct LinkSchedules {
    per_peer: bool,
    link: Schedule,
    peers: BTreeMap<SocketAddr, Schedule>,
}

impl LinkSchedules {
    /// One schedule for every target of the link.
    pub fn per_link() -> Self {
        Self {
            per_peer: false,
            link: Schedule::new(),
            peers: BTreeMap::new(),
        }
    }

    /// One schedule per peer.
    pub fn per_peer() -> Self {
        Self {
            per_peer: true,
            ..Self::per_link()
        }
    }

    /// The schedule `SET_MESSAGE_INTERVAL` from `peer` changes.
    pub fn for_peer(&mut self, peer: SocketAddr) -> &mut Schedule {
        if self.per_peer {
            self.peers.entry(peer).or_default()
        } else {
            &mut self.link
        }
    }

    /// The messages due at `now` for each of `targets` (the link's broadcast targets), marked
    /// as sent; schedules of peers that are no longer targets are dropped.
    pub fn due(&mut self, now: Instant, targets: &[SocketAddr]) -> Vec<(SocketAddr, Vec<u32>)> {
        if !self.per_peer {
            let ids = self.link.due(now);
            return targets.iter().map(|t| (*t, ids.clone())).collect();
        }
        self.peers.retain(|p, _| targets.contains(p));
        targets
            .iter()
            .map(|t| (*t, self.peers.entry(*t).or_default().due(now)))
            .collect()
    }
}

/// What the vehicle reports about itself, read from the core and the simulator link.
pub struct Telemetry<'a> {
    pub ap: &'a Autopilot,
    pub hil: &'a Hil,
    pub system_id: u8,
    pub home_lat_deg: f64,
    pub home_lon_deg: f64,
    /// The sensors come over a simulator link (HIL_ENABLED; the sensors are present).
    pub hil_enabled: bool,
    /// The simulator link delivered a sensor set recently (within the failsafe timeout).
    pub sensors_fresh: bool,
    /// The pod's IMU sensors: present once reported, healthy while fresh and plausible.
    pub imu: ImuStatus,
}

impl Telemetry<'_> {
    /// The messages for `message_id`: the `NAMED_VALUE_FLOAT` group for its id, else the one
    /// message [`Telemetry::message`] builds (none if it builds none).
    pub fn messages(&self, message_id: u32) -> Vec<MavMessage> {
        if message_id == NAMED_VALUE_FLOAT_DATA::ID {
            self.named_values()
        } else {
            self.message(message_id).into_iter().collect()
        }
    }

    fn time_boot_ms(&self) -> u32 {
        (self.ap.time_s() * 1000.0) as u32
    }

    /// The vehicle's UTC, us since the Unix epoch, once the simulator has sent it.
    fn utc_unix_us(&self) -> Option<u64> {
        let offset = self.hil.utc_offset_us()?;
        let now_us = (self.ap.time_s() * 1e6).round() as i64;
        Some(now_us.saturating_add(offset).max(0) as u64)
    }

    /// The message with this id, built now (None if the vehicle does not produce it, or has
    /// nothing to report yet).
    #[allow(deprecated)] // PROTOCOL_VERSION, see `protocol_version`
    pub fn message(&self, message_id: u32) -> Option<MavMessage> {
        let ap = self.ap;
        let est = ap.estimate();
        let home = ap.params().home_altitude_m;
        let alt = est.map_or(home, |e| e.altitude_m);
        let vs = est.map_or(0.0, |e| e.vertical_speed_mps);
        let x = &self.hil.extras();
        let lat = if x.lat_e7 != 0 {
            x.lat_e7
        } else {
            (self.home_lat_deg * 1e7) as i32
        };
        let lon = if x.lon_e7 != 0 {
            x.lon_e7
        } else {
            (self.home_lon_deg * 1e7) as i32
        };
        Some(match message_id {
            HEARTBEAT_DATA::ID => self.heartbeat(),
            SYS_STATUS_DATA::ID => self.sys_status(),
            GLOBAL_POSITION_INT_DATA::ID => {
                MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: self.time_boot_ms(),
                    lat,
                    lon,
                    alt: (alt * 1000.0) as i32,
                    relative_alt: ((alt - home) * 1000.0) as i32,
                    vx: x.vn_cms,
                    vy: x.ve_cms,
                    vz: (-vs * 100.0) as i16,
                    hdg: u16::MAX,
                })
            }
            ALTITUDE_DATA::ID => MavMessage::ALTITUDE(ALTITUDE_DATA {
                time_usec: (ap.time_s() * 1e6) as u64,
                altitude_monotonic: est.map_or(f32::NAN, |e| e.baro_altitude_m as f32),
                altitude_amsl: alt as f32,
                altitude_local: (alt - home) as f32,
                altitude_relative: (alt - home) as f32,
                altitude_terrain: f32::NAN,
                bottom_clearance: f32::NAN,
            }),
            VFR_HUD_DATA::ID => MavMessage::VFR_HUD(VFR_HUD_DATA {
                airspeed: 0.0,
                groundspeed: (f32::from(x.vn_cms).hypot(f32::from(x.ve_cms))) / 100.0,
                alt: alt as f32,
                climb: vs as f32,
                heading: 0,
                throttle: (ap.command().blower_cmd_kgs.abs() / ap.params().blower_max_flow_kgs
                    * 100.0) as u16,
            }),
            ATTITUDE_DATA::ID => MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: self.time_boot_ms(),
                roll: x.attitude[0],
                pitch: x.attitude[1],
                yaw: x.attitude[2],
                rollspeed: x.rates[0],
                pitchspeed: x.rates[1],
                yawspeed: x.rates[2],
            }),
            SCALED_PRESSURE_DATA::ID => {
                let r = self.hil.last_readings?;
                MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA {
                    time_boot_ms: self.time_boot_ms(),
                    press_abs: (r.static_pressure_pa / 100.0) as f32,
                    press_diff: (r.dp_pa / 100.0) as f32,
                    temperature: ((r.ambient_temperature_k - 273.15) * 100.0) as i16,
                    temperature_press_diff: 0,
                })
            }
            SCALED_IMU_DATA::ID => {
                let [a, g, m] = self.hil.imu.map(|c| c.map(|c| c.value));
                if a.is_none() && g.is_none() && m.is_none() {
                    return None;
                }
                // SI to the message's units, saturating at the i16 range.
                let scaled = |v: Option<[f64; 3]>, per_unit: f64| {
                    v.unwrap_or([0.0; 3]).map(|x| {
                        (x * per_unit)
                            .round()
                            .clamp(f64::from(i16::MIN), f64::from(i16::MAX))
                            as i16
                    })
                };
                let [xacc, yacc, zacc] = scaled(a, 1000.0 / STANDARD_GRAVITY_MPS2);
                let [xgyro, ygyro, zgyro] = scaled(g, 1000.0);
                let [xmag, ymag, zmag] = scaled(m, 1000.0);
                MavMessage::SCALED_IMU(SCALED_IMU_DATA {
                    time_boot_ms: self.time_boot_ms(),
                    xacc,
                    yacc,
                    zacc,
                    xgyro,
                    ygyro,
                    zgyro,
                    xmag,
                    ymag,
                    zmag,
                    // 0: the IMU reports no temperature (the message's convention).
                    temperature: 0,
                })
            }
            EXTENDED_SYS_STATE_DATA::ID => {
                MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                    vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                    landed_state: if ap.is_released() {
                        MavLandedState::MAV_LANDED_STATE_IN_AIR
                    } else {
                        MavLandedState::MAV_LANDED_STATE_ON_GROUND
                    },
                })
            }
            CURRENT_MODE_DATA::ID => modes::current_mode(ap.mode()),
            MISSION_CURRENT_DATA::ID => MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
                seq: ap.mission_current(),
                total: ap.mission_items().len() as u16,
                mission_state: match ap.mission_state() {
                    CoreMissionState::NoMission => MissionState::MISSION_STATE_NO_MISSION,
                    CoreMissionState::NotStarted => MissionState::MISSION_STATE_NOT_STARTED,
                    CoreMissionState::Active => MissionState::MISSION_STATE_ACTIVE,
                    CoreMissionState::Paused => MissionState::MISSION_STATE_PAUSED,
                    CoreMissionState::Complete => MissionState::MISSION_STATE_COMPLETE,
                },
                mission_id: mission_protocol::mission_id(ap.mission_items()),
                ..Default::default()
            }),
            HOME_POSITION_DATA::ID => MavMessage::HOME_POSITION(HOME_POSITION_DATA {
                latitude: (self.home_lat_deg * 1e7) as i32,
                longitude: (self.home_lon_deg * 1e7) as i32,
                altitude: (home * 1000.0) as i32,
                q: [1.0, 0.0, 0.0, 0.0],
                approach_x: f32::NAN,
                approach_y: f32::NAN,
                approach_z: f32::NAN,
                ..Default::default()
            }),
            AUTOPILOT_VERSION_DATA::ID => self.autopilot_version(),
            HIGH_LATENCY2_DATA::ID => self.high_latency2(),
            PROTOCOL_VERSION_DATA::ID => protocol_version(),
            LOCAL_POSITION_NED_DATA::ID => {
                // North/east of home from the GNSS fix (there is no horizontal estimate), down
                // from the altitude estimate; velocities likewise.
                let (east_m, north_m) = local_en_m(
                    LatLon {
                        latitude_deg: self.home_lat_deg,
                        longitude_deg: self.home_lon_deg,
                    },
                    LatLon {
                        latitude_deg: f64::from(lat) * 1e-7,
                        longitude_deg: f64::from(lon) * 1e-7,
                    },
                );
                MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    time_boot_ms: self.time_boot_ms(),
                    x: north_m as f32,
                    y: east_m as f32,
                    z: -(alt - home) as f32,
                    vx: f32::from(x.vn_cms) / 100.0,
                    vy: f32::from(x.ve_cms) / 100.0,
                    vz: -vs as f32,
                })
            }
            GPS_RAW_INT_DATA::ID => {
                let r = self.hil.last_readings;
                let fix_type = match est {
                    None => GpsFixType::GPS_FIX_TYPE_NO_GPS,
                    Some(e) if !e.gnss_used => GpsFixType::GPS_FIX_TYPE_NO_FIX,
                    Some(_) => GpsFixType::GPS_FIX_TYPE_3D_FIX,
                };
                // The receiver's accuracies, speed, course and satellites of its last fix,
                // while the vehicle flies on that fix (unknown otherwise).
                let quality = x
                    .gps_quality
                    .filter(|_| fix_type == GpsFixType::GPS_FIX_TYPE_3D_FIX);
                MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                    time_usec: self.utc_unix_us().unwrap_or((ap.time_s() * 1e6) as u64),
                    lat,
                    lon,
                    alt: r.map_or((home * 1000.0) as i32, |r| {
                        (r.gps_altitude_m * 1000.0) as i32
                    }),
                    fix_type,
                    eph: quality.map_or(u16::MAX, |q| q.eph),
                    epv: quality.map_or(u16::MAX, |q| q.epv),
                    vel: quality.map_or(u16::MAX, |q| q.vel_cms),
                    cog: quality.map_or(u16::MAX, |q| q.cog_cdeg),
                    satellites_visible: match fix_type {
                        GpsFixType::GPS_FIX_TYPE_NO_GPS => u8::MAX,
                        GpsFixType::GPS_FIX_TYPE_NO_FIX => 0,
                        _ => quality.map_or(u8::MAX, |q| q.satellites_visible),
                    },
                    ..Default::default()
                })
            }
            WIND_COV_DATA::ID => {
                let w = ap.wind_estimate();
                MavMessage::WIND_COV(WIND_COV_DATA {
                    time_usec: (ap.time_s() * 1e6) as u64,
                    wind_x: w.map_or(f32::NAN, |w| w.north_mps as f32),
                    wind_y: w.map_or(f32::NAN, |w| w.east_mps as f32),
                    wind_z: f32::NAN,
                    var_horiz: f32::NAN,
                    var_vert: f32::NAN,
                    wind_alt: w.map_or(f32::NAN, |w| w.altitude_m as f32),
                    horiz_accuracy: 0.0,
                    vert_accuracy: 0.0,
                })
            }
            WIND_DATA::ID => {
                let w = ap.wind_estimate();
                MavMessage::WIND(WIND_DATA {
                    direction: w.map_or(f32::NAN, |w| w.from_direction_deg() as f32),
                    speed: w.map_or(f32::NAN, |w| w.speed_mps() as f32),
                    speed_z: f32::NAN,
                })
            }
            ESTIMATOR_STATUS_DATA::ID => {
                let e = est?;
                MavMessage::ESTIMATOR_STATUS(ESTIMATOR_STATUS_DATA {
                    time_usec: (e.time_s * 1e6) as u64,
                    pos_vert_accuracy: e.altitude_sigma_m as f32,
                    pos_horiz_accuracy: f32::NAN,
                    flags: EstimatorStatusFlags::ESTIMATOR_VELOCITY_VERT
                        | EstimatorStatusFlags::ESTIMATOR_POS_VERT_ABS,
                    ..Default::default()
                })
            }
            SYSTEM_TIME_DATA::ID => MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
                time_unix_usec: self.utc_unix_us().unwrap_or(0),
                time_boot_ms: self.time_boot_ms(),
            }),
            BATTERY_STATUS_DATA::ID => {
                MavMessage::BATTERY_STATUS(balloon_hil::battery_status(&self.hil.battery()?))
            }
            _ => return None,
        })
    }

    pub fn heartbeat(&self) -> MavMessage {
        let ap = self.ap;
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: modes::custom_mode(ap.mode()),
            mavtype: MavType::MAV_TYPE_FREE_BALLOON,
            autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
            base_mode: modes::base_mode(ap.is_armed(), self.hil_enabled),
            system_status: if ap.is_terminated() {
                MavState::MAV_STATE_FLIGHT_TERMINATION
            } else if ap.in_failsafe() {
                MavState::MAV_STATE_CRITICAL
            } else if ap.is_released() {
                MavState::MAV_STATE_ACTIVE
            } else {
                MavState::MAV_STATE_STANDBY
            },
            mavlink_version: HEARTBEAT_MAVLINK_VERSION,
        })
    }

    /// Whether a release now would be a controlled flight: a sensor link delivering fresh,
    /// accepted sets, an estimate flown on a GNSS fix, no failsafe engaged, no flight
    /// termination, inside the geofence. SYS_STATUS's PREARM_CHECK health bit; arming and
    /// NAV_TAKEOFF do not refuse on it (the core's rules stay as they are).
    pub fn ready_to_release(&self) -> bool {
        let ap = self.ap;
        self.hil_enabled
            && self.sensors_fresh
            && !ap.link_lost()
            && ap.estimate().is_some_and(|e| e.gnss_used)
            && !ap.in_failsafe()
            && !ap.is_terminated()
            && ap.breach().is_none()
    }

    /// HIGH_LATENCY2, the one message of a high-latency link (and requestable on any link):
    /// the vehicle's state in 42 bytes. Units as the message defines them: altitudes m AMSL,
    /// climb dm/s, groundspeed m/s * 5, eph/epv dm (unknown: 255 here, GNSS accuracies are not
    /// reported), battery -1 (none). `custom_mode` is the PX4 custom mode shifted down 16 bits
    /// (main mode in the low byte, sub mode in the high byte: the field is 16 bits wide).
    /// `failure_flags` say each present sensor that is not healthy in SYS_STATUS (GPS,
    /// absolute / differential pressure, the blower as ENGINE), a geofence breach, and no
    /// estimate (ESTIMATOR) with a sensor link.
    pub fn high_latency2(&self) -> MavMessage {
        let ap = self.ap;
        let est = ap.estimate();
        let home = ap.params().home_altitude_m;
        let alt = est.map_or(home, |e| e.altitude_m);
        let x = self.hil.extras();
        let (lat, lon) = if x.lat_e7 != 0 || x.lon_e7 != 0 {
            (x.lat_e7, x.lon_e7)
        } else {
            (
                (self.home_lat_deg * 1e7) as i32,
                (self.home_lon_deg * 1e7) as i32,
            )
        };
        let MavMessage::SYS_STATUS(status) = self.sys_status() else {
            unreachable!("sys_status builds SYS_STATUS")
        };
        let sick = status.onboard_control_sensors_present & !status.onboard_control_sensors_health;
        let mut failure = HlFailureFlag::empty();
        for (bit, flag) in [
            (
                MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS,
                HlFailureFlag::HL_FAILURE_FLAG_GPS,
            ),
            (
                MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
                HlFailureFlag::HL_FAILURE_FLAG_ABSOLUTE_PRESSURE,
            ),
            (
                MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE,
                HlFailureFlag::HL_FAILURE_FLAG_DIFFERENTIAL_PRESSURE,
            ),
            (
                MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS,
                HlFailureFlag::HL_FAILURE_FLAG_ENGINE,
            ),
            (
                MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL,
                HlFailureFlag::HL_FAILURE_FLAG_3D_ACCEL,
            ),
            (
                MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO,
                HlFailureFlag::HL_FAILURE_FLAG_3D_GYRO,
            ),
            (
                MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG,
                HlFailureFlag::HL_FAILURE_FLAG_3D_MAG,
            ),
        ] {
            if sick.contains(bit) {
                failure |= flag;
            }
        }
        if ap.breach().is_some() {
            failure |= HlFailureFlag::HL_FAILURE_FLAG_GEOFENCE;
        }
        if self.hil_enabled && est.is_none() {
            failure |= HlFailureFlag::HL_FAILURE_FLAG_ESTIMATOR;
        }
        let clamp_i16 = |v: f64| v.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
        let groundspeed_mps = f64::from(f32::from(x.vn_cms).hypot(f32::from(x.ve_cms))) / 100.0;
        let temperature_c = self
            .hil
            .last_readings
            .map_or(0.0, |r| r.ambient_temperature_k - 273.15);
        MavMessage::HIGH_LATENCY2(HIGH_LATENCY2_DATA {
            timestamp: self.time_boot_ms(),
            latitude: lat,
            longitude: lon,
            custom_mode: (modes::custom_mode(ap.mode()) >> 16) as u16,
            altitude: clamp_i16(alt),
            target_altitude: clamp_i16(ap.target_altitude_m().unwrap_or(alt)),
            target_distance: 0,
            wp_num: ap.mission_current(),
            failure_flags: failure,
            mavtype: MavType::MAV_TYPE_FREE_BALLOON,
            autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
            heading: 0,
            target_heading: 0,
            throttle: (ap.command().blower_cmd_kgs.abs() / ap.params().blower_max_flow_kgs * 100.0)
                .clamp(0.0, 100.0) as u8,
            airspeed: 0,
            airspeed_sp: 0,
            groundspeed: (groundspeed_mps * 5.0).clamp(0.0, 255.0) as u8,
            windspeed: (groundspeed_mps * 5.0).clamp(0.0, 255.0) as u8,
            wind_heading: 0,
            eph: u8::MAX,
            epv: u8::MAX,
            temperature_air: temperature_c.round().clamp(-128.0, 127.0) as i8,
            climb_rate: (est.map_or(0.0, |e| e.vertical_speed_mps) * 10.0)
                .round()
                .clamp(-128.0, 127.0) as i8,
            battery: self
                .hil
                .battery()
                .map_or(-1, |b| balloon_hil::battery_fields(&b).2),
            custom0: 0,
            custom1: 0,
            custom2: 0,
        })
    }

    /// SYS_STATUS: the sensors as they are (see the module docs).
    pub fn sys_status(&self) -> MavMessage {
        let mut sensors = if self.hil_enabled {
            MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        } else {
            MavSysStatusSensor::empty()
        };
        // The geofence: present and enabled while one is installed, healthy unless breached.
        if !self.ap.fence().is_empty() {
            sensors |= MavSysStatusSensor::MAV_SYS_STATUS_GEOFENCE;
        }
        // A sensor is healthy while fresh sets arrive, the core has an estimate, and the
        // core's sensor check has not rejected its readings (or the clock) lately.
        let link_ok = self.sensors_fresh && !self.ap.link_lost() && self.ap.estimate().is_some();
        let check = self.ap.sensor_check();
        let mut health = MavSysStatusSensor::empty();
        if self.ap.breach().is_none() {
            health |= MavSysStatusSensor::MAV_SYS_STATUS_GEOFENCE;
        }
        if link_ok {
            for (bit, sensor) in [
                (
                    MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
                    Sensor::StaticPressure,
                ),
                (
                    MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE,
                    Sensor::DiffPressure,
                ),
                (MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS, Sensor::Gnss),
            ] {
                if check.healthy(sensor) {
                    health |= bit;
                }
            }
            // The failsafes' view on top of the sensor check's.
            let fs = self.ap.failsafes();
            if fs.gnss_lost() {
                health.remove(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS);
            }
            if fs.blower_fault().is_none() {
                health |= MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
            }
        }
        // The pod's IMU: each sensor present (and enabled) once it has reported, healthy while
        // its latest sample is fresh and plausible. Not flown on, so not part of `link_ok`.
        for (bit, status) in [
            (
                MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL,
                self.imu.accel,
            ),
            (
                MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO,
                self.imu.gyro,
            ),
            (
                MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG,
                self.imu.mag,
            ),
        ] {
            if let Some(healthy) = status {
                sensors |= bit;
                if healthy {
                    health |= bit;
                }
            }
        }
        // Pre-arm check: present with a sensor link, healthy while the vehicle can really be
        // released (see `ready_to_release`). MAVSDK's `is_armable` is this bit.
        if self.hil_enabled {
            sensors |= MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
            if self.ready_to_release() {
                health |= MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
            }
        }
        // The geofence's health bit is "not breached" whether or not a fence is installed, as
        // ArduPilot sends it: MAVProxy says "fence breach" when the bit goes from set to clear
        // and read the masked bit of a vehicle without a fence as a breach on connect.
        let fence_bit = MavSysStatusSensor::MAV_SYS_STATUS_GEOFENCE;
        // The battery: present and enabled once the simulator reports it, healthy while it
        // is not empty.
        let battery = self.hil.battery();
        let (voltage_battery, current_battery, battery_remaining) = match battery {
            Some(b) => {
                sensors |= MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_BATTERY;
                if b.remaining > 0.0 {
                    health |= MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_BATTERY;
                }
                balloon_hil::battery_fields(&b)
            }
            None => (u16::MAX, -1, -1),
        };
        MavMessage::SYS_STATUS(SYS_STATUS_DATA {
            onboard_control_sensors_present: sensors,
            onboard_control_sensors_enabled: sensors,
            onboard_control_sensors_health: health & (sensors | fence_bit),
            voltage_battery,
            current_battery,
            battery_remaining,
            // Said explicitly: the generated bitflags' Default is their first flag
            // (MAV_SYS_STATUS_RECOVERY_SYSTEM), which MAVSDK and QGC would read as present.
            onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
            onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
            onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
            ..Default::default()
        })
    }

    pub fn autopilot_version(&self) -> MavMessage {
        let caps = MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2;
        MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
            capabilities: caps,
            flight_sw_version: FLIGHT_SW_VERSION,
            uid: UID_BASE + u64::from(self.system_id),
            ..Default::default()
        })
    }

    /// The balloon's own quantities as NAMED_VALUE_FLOAT (none before the first estimate).
    pub fn named_values(&self) -> Vec<MavMessage> {
        let ap = self.ap;
        let Some(e) = ap.estimate() else {
            return Vec::new();
        };
        let c = ap.control_output();
        let x = &self.hil.extras();
        // After a termination: the landing point predicted at the cut, deg (f32: ~1 m).
        let landing = ap.termination().and_then(|t| t.predicted_landing).map(|l| {
            [
                ("LAND_LAT", l.point.latitude_deg),
                ("LAND_LON", l.point.longitude_deg),
            ]
        });
        [
            ("AIR_KG", e.ballonet_air_kg),
            ("BLOW_CMD", ap.command().blower_cmd_kgs),
            (
                "BLOW_FLOW",
                self.hil
                    .last_readings
                    .map_or(f64::NAN, |r| r.blower_flow_kgs),
            ),
            ("T_HE", e.helium_temperature_k),
            ("T_AIR", e.air_temperature_k),
            ("HEAVY_KG", e.heaviness_kg),
            ("DP_PA", e.dp_pa),
            ("DP_CMD", c.commanded_dp_pa),
            ("TGT_ALT", ap.target_altitude_m().unwrap_or(f64::NAN)),
            ("CABLE_N", x.cable_tension_n.unwrap_or(f64::NAN)),
            (
                "POD_TH_DEG",
                x.pod_theta_rad.map_or(f64::NAN, f64::to_degrees),
            ),
            (
                "POD_PH_DEG",
                x.pod_phi_rad.map_or(f64::NAN, f64::to_degrees),
            ),
        ]
        .iter()
        .chain(landing.iter().flatten())
        .map(|(n, v)| {
            MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
                time_boot_ms: self.time_boot_ms(),
                value: *v as f32,
                name: super::codec::char_array(n),
            })
        })
        .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use balloon_flight::autopilot::Settings;
    use balloon_flight::estimator::Measurements;
    use balloon_flight::vehicle::VehicleParams;
    use std::time::Duration;

    fn autopilot() -> Autopilot {
        let v = VehicleParams::from_description(
            &balloon_physics::vehicle::VehicleDescription::default(),
        );
        Autopilot::new(v, Settings::default())
    }

    fn view<'a>(ap: &'a Autopilot, hil: &'a Hil, hil_enabled: bool, fresh: bool) -> Telemetry<'a> {
        Telemetry {
            ap,
            hil,
            system_id: 1,
            home_lat_deg: 47.0,
            home_lon_deg: 8.0,
            hil_enabled,
            sensors_fresh: fresh,
            imu: ImuStatus::default(),
        }
    }

    /// A plausible sensor set at the ground, fed to the core.
    /// A simulator sensor set at the launch site, held still, with no IMU, UTC or battery:
    /// each test sets what it checks.
    fn launch_site_set(time_us: u64) -> balloon_hil::SensorSet {
        balloon_hil::SensorSet {
            time_us,
            static_pressure_pa: 101_000.0,
            dp_pa: 50.0,
            ambient_temperature_k: 288.0,
            helium_temperature_k: 288.0,
            air_temperature_k: 288.0,
            blower_flow_kgs: 0.0,
            cable_tension_n: 297.0,
            pod_theta_rad: 0.0,
            pod_phi_rad: 0.0,
            latitude_deg: 40.0,
            longitude_deg: 116.0,
            gps_altitude_m: 10.0,
            gps_velocity_ned_mps: [0.0; 3],
            gnss_fix: true,
            imu: None,
            utc_unix_us: None,
            battery: None,
        }
    }

    /// The truth state that goes with `s`: level, at its place, moving with its GNSS velocity.
    fn truth_of(s: &balloon_hil::SensorSet) -> balloon_hil::TruthState {
        balloon_hil::TruthState {
            attitude_quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
            body_rates_rps: [0.0; 3],
            altitude_m: s.gps_altitude_m,
            velocity_ned_mps: s.gps_velocity_ned_mps,
            latitude_deg: s.latitude_deg,
            longitude_deg: s.longitude_deg,
        }
    }

    fn fly_one_sample(ap: &mut Autopilot, hil: &mut Hil) {
        let m = Measurements {
            time_s: 1.0,
            static_pressure_pa: 101_000.0,
            dp_pa: 50.0,
            helium_temperature_k: 288.0,
            air_temperature_k: 288.0,
            ambient_temperature_k: 288.0,
            gps_altitude_m: 10.0,
            gps_velocity_down_mps: 0.0,
            blower_flow_kgs: 0.0,
            gnss_fix_age_s: 0.0,
            gps_horizontal: None,
        };
        ap.on_measurements(&m);
        hil.last_readings = Some(m);
        assert!(ap.estimate().is_some());
    }

    #[test]
    fn wind_is_unknown_until_the_balloon_is_released() {
        let (mut ap, mut hil) = (autopilot(), Hil::default());
        fly_one_sample(&mut ap, &mut hil);
        let t = view(&ap, &hil, true, true);
        let MavMessage::WIND_COV(w) = t.message(WIND_COV_DATA::ID).unwrap() else {
            panic!()
        };
        assert!(
            w.wind_x.is_nan() && w.wind_y.is_nan() && w.wind_alt.is_nan(),
            "{w:?}"
        );
        // Held at the launch site, the vehicle's GNSS velocity is not the wind.
        let MavMessage::WIND(w) = t.message(WIND_DATA::ID).unwrap() else {
            panic!()
        };
        assert!(w.direction.is_nan() && w.speed.is_nan(), "{w:?}");
        assert_eq!(
            availability(WIND_COV_DATA::ID, true, false),
            Availability::Now
        );
    }

    #[test]
    fn gnss_loss_shows_in_sys_status_gps_raw_int_estimator_status_and_heartbeat() {
        let (mut ap, mut hil) = (autopilot(), Hil::default());
        fly_one_sample(&mut ap, &mut hil);
        let t = view(&ap, &hil, true, true);
        let MavMessage::GPS_RAW_INT(g) = t.message(GPS_RAW_INT_DATA::ID).unwrap() else {
            panic!()
        };
        assert_eq!(g.fix_type, GpsFixType::GPS_FIX_TYPE_3D_FIX);
        let MavMessage::HEARTBEAT(h) = t.heartbeat() else {
            panic!()
        };
        assert_ne!(h.system_status, MavState::MAV_STATE_CRITICAL);
        // The receiver says no fix.
        let mut m = hil.last_readings.unwrap();
        m.time_s = 1.1;
        m.gnss_fix_age_s = f64::INFINITY;
        ap.on_measurements(&m);
        hil.last_readings = Some(m);
        let t = view(&ap, &hil, true, true);
        let d = sys_status(&t);
        assert!(
            !d.onboard_control_sensors_health
                .contains(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS)
        );
        assert!(
            d.onboard_control_sensors_health
                .contains(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE)
        );
        let MavMessage::GPS_RAW_INT(g) = t.message(GPS_RAW_INT_DATA::ID).unwrap() else {
            panic!()
        };
        assert_eq!(g.fix_type, GpsFixType::GPS_FIX_TYPE_NO_FIX);
        let MavMessage::ESTIMATOR_STATUS(e) = t.message(ESTIMATOR_STATUS_DATA::ID).unwrap() else {
            panic!()
        };
        assert!(
            e.pos_vert_accuracy >= balloon_flight::estimator::BARO_OFFSET_SIGMA_M as f32,
            "{}",
            e.pos_vert_accuracy
        );
        let MavMessage::HEARTBEAT(h) = t.heartbeat() else {
            panic!()
        };
        assert_eq!(h.system_status, MavState::MAV_STATE_CRITICAL);
    }

    fn sys_status(t: &Telemetry) -> SYS_STATUS_DATA {
        match t.sys_status() {
            MavMessage::SYS_STATUS(d) => d,
            other => panic!("{other:?}"),
        }
    }

    const SENSORS: MavSysStatusSensor = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        .union(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE)
        .union(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS)
        .union(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS);
    /// The sensors and the pre-arm check, present with a sensor link.
    const PRESENT: MavSysStatusSensor =
        SENSORS.union(MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK);
    /// The geofence's health bit: not breached (set with or without a fence).
    const FENCE_OK: MavSysStatusSensor = MavSysStatusSensor::MAV_SYS_STATUS_GEOFENCE;

    #[test]
    fn sys_status_reports_no_recovery_system_or_other_extended_sensor() {
        // Regression: the extended fields came from the bitflags' Default, their first flag
        // (MAV_SYS_STATUS_RECOVERY_SYSTEM): a recovery system present, enabled and healthy.
        let (mut ap, mut hil) = (autopilot(), Hil::default());
        fly_one_sample(&mut ap, &mut hil);
        let d = sys_status(&view(&ap, &hil, true, true));
        assert_eq!(
            d.onboard_control_sensors_present_extended,
            MavSysStatusSensorExtended::empty()
        );
        assert_eq!(
            d.onboard_control_sensors_enabled_extended,
            MavSysStatusSensorExtended::empty()
        );
        assert_eq!(
            d.onboard_control_sensors_health_extended,
            MavSysStatusSensorExtended::empty()
        );
        assert!(
            !d.onboard_control_sensors_present
                .contains(MavSysStatusSensor::MAV_SYS_STATUS_EXTENSION_USED)
        );
    }

    #[test]
    fn imu_sensors_are_in_sys_status_only_once_reported_and_healthy_only_while_ok() {
        use super::super::hil::ImuChannel;
        let (mut ap, mut hil) = (autopilot(), Hil::default());
        fly_one_sample(&mut ap, &mut hil);
        const IMU: MavSysStatusSensor = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
            .union(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO)
            .union(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG);
        // No IMU data: not present, no SCALED_IMU.
        let t = view(&ap, &hil, true, true);
        let d = sys_status(&t);
        assert!(!d.onboard_control_sensors_present.intersects(IMU), "{d:?}");
        assert!(t.message(SCALED_IMU_DATA::ID).is_none());

        let at = Instant::now();
        hil.imu = [
            Some(ImuChannel {
                at,
                value: [0.0, 0.0, -9.806_65],
                plausible: true,
            }),
            Some(ImuChannel {
                at,
                value: [0.001, 0.0, -0.002],
                plausible: true,
            }),
            Some(ImuChannel {
                at,
                value: [0.23, 0.0, 0.39],
                plausible: true,
            }),
        ];
        let mut t = view(&ap, &hil, true, true);
        t.imu = ImuStatus {
            accel: Some(true),
            gyro: Some(true),
            mag: Some(true),
        };
        let d = sys_status(&t);
        assert!(d.onboard_control_sensors_present.contains(IMU));
        assert!(d.onboard_control_sensors_enabled.contains(IMU));
        assert!(d.onboard_control_sensors_health.contains(IMU));
        let Some(MavMessage::SCALED_IMU(i)) = t.message(SCALED_IMU_DATA::ID) else {
            panic!()
        };
        assert_eq!((i.xacc, i.zacc), (0, -1000), "milli-g");
        assert_eq!((i.xgyro, i.zgyro), (1, -2), "mrad/s");
        assert_eq!((i.xmag, i.zmag), (230, 390), "mgauss");

        // The magnetometer unhealthy (stale or implausible): present, not healthy, and a
        // HIGH_LATENCY2 failure.
        t.imu.mag = Some(false);
        let d = sys_status(&t);
        assert!(d.onboard_control_sensors_present.contains(IMU));
        assert!(
            !d.onboard_control_sensors_health
                .contains(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG)
        );
        assert!(
            d.onboard_control_sensors_health
                .contains(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL)
        );
        let MavMessage::HIGH_LATENCY2(h) = t.high_latency2() else {
            panic!()
        };
        assert_eq!(
            h.failure_flags
                & (HlFailureFlag::HL_FAILURE_FLAG_3D_MAG | HlFailureFlag::HL_FAILURE_FLAG_3D_ACCEL),
            HlFailureFlag::HL_FAILURE_FLAG_3D_MAG
        );
    }

    #[test]
    fn sys_status_sensors_are_healthy_only_while_fresh_data_arrives() {
        let (mut ap, mut hil) = (autopilot(), Hil::default());
        // Before any data: present and enabled, not healthy (the fence bit: not breached).
        let d = sys_status(&view(&ap, &hil, true, false));
        assert_eq!(
            (
                d.onboard_control_sensors_present,
                d.onboard_control_sensors_enabled,
                d.onboard_control_sensors_health
            ),
            (PRESENT, PRESENT, FENCE_OK)
        );
        fly_one_sample(&mut ap, &mut hil);
        let d = sys_status(&view(&ap, &hil, true, true));
        assert_eq!(d.onboard_control_sensors_health, PRESENT | FENCE_OK);
        // Stale data: not healthy, even before the failsafe has engaged.
        let d = sys_status(&view(&ap, &hil, true, false));
        assert_eq!(d.onboard_control_sensors_health, FENCE_OK);
        // The failsafe engaged: not healthy.
        ap.set_link_lost(true);
        let d = sys_status(&view(&ap, &hil, true, true));
        assert_eq!(d.onboard_control_sensors_health, FENCE_OK);
        // No battery.
        assert_eq!(
            (d.voltage_battery, d.current_battery, d.battery_remaining),
            (u16::MAX, -1, -1)
        );
    }

    #[test]
    fn sys_status_without_a_sensor_link_has_no_sensors() {
        let (ap, hil) = (autopilot(), Hil::default());
        let d = sys_status(&view(&ap, &hil, false, false));
        assert_eq!(
            d.onboard_control_sensors_present,
            MavSysStatusSensor::empty()
        );
        assert_eq!(d.onboard_control_sensors_health, FENCE_OK);
    }

    #[test]
    fn timesync_answers_requests_with_our_clock_and_echoes_ts1() {
        let us = Identity::new(1, 1).unwrap();
        let gcs = mavlink::MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        };
        let request = TIMESYNC_DATA {
            tc1: 0,
            ts1: 123_456_789,
            ..Default::default()
        };
        let Some(MavMessage::TIMESYNC(r)) = timesync_reply(&request, &gcs, us, 5_000_000_000)
        else {
            panic!()
        };
        assert_eq!((r.tc1, r.ts1), (5_000_000_000, 123_456_789));
        assert_eq!((r.target_system, r.target_component), (255, 190));
        // Before the first sensor sample the clock is 0: still a reply, not a request.
        let Some(MavMessage::TIMESYNC(r)) = timesync_reply(&request, &gcs, us, 0) else {
            panic!()
        };
        assert_eq!(r.tc1, 1);
        // A reply (tc1 set) and a request for another system get nothing.
        let reply = TIMESYNC_DATA { tc1: 7, ..request };
        assert!(timesync_reply(&reply, &gcs, us, 1).is_none());
        let other = TIMESYNC_DATA {
            target_system: 2,
            ..request
        };
        assert!(timesync_reply(&other, &gcs, us, 1).is_none());
    }

    #[test]
    fn message_interval_is_the_clients_own() {
        let mut s = Schedule::new();
        let interval = |id, s: &Schedule| match message_interval(id, s) {
            MavMessage::MESSAGE_INTERVAL(d) => (d.message_id, d.interval_us),
            other => panic!("{other:?}"),
        };
        assert_eq!(interval(SYS_STATUS_DATA::ID, &s), (1, 1_000_000));
        assert_eq!(interval(HOME_POSITION_DATA::ID, &s), (242, 5_000_000));
        s.set_interval(ALTITUDE_DATA::ID, Some(0.1));
        assert_eq!(interval(ALTITUDE_DATA::ID, &s), (141, 100_000));
        s.set_interval(ALTITUDE_DATA::ID, None);
        assert_eq!(interval(ALTITUDE_DATA::ID, &s), (141, -1), "switched off");
        // Built on request only: -1; never built: 0 (not available).
        assert_eq!(interval(AUTOPILOT_VERSION_DATA::ID, &s), (148, -1));
        assert_eq!(interval(STATUSTEXT_DATA::ID, &s), (253, 0));
    }

    #[test]
    #[allow(deprecated)]
    fn protocol_version_says_mavlink_2_sent_1_and_2_accepted() {
        let MavMessage::PROTOCOL_VERSION(p) = protocol_version() else {
            panic!()
        };
        assert_eq!((p.version, p.min_version, p.max_version), (200, 100, 200));
        assert_eq!(
            availability(PROTOCOL_VERSION_DATA::ID, false, false),
            Availability::Now
        );
    }

    #[test]
    fn sys_status_battery_status_and_high_latency2_carry_the_simulated_battery() {
        let (mut ap, mut hil) = (autopilot(), Hil::default());
        // Before the simulator has reported a battery: unknown, no BATTERY_STATUS.
        let t = view(&ap, &hil, true, false);
        assert!(t.message(BATTERY_STATUS_DATA::ID).is_none());
        let d = sys_status(&t);
        assert_eq!(
            (d.voltage_battery, d.current_battery, d.battery_remaining),
            (u16::MAX, -1, -1)
        );
        let battery = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_BATTERY;
        assert!(!d.onboard_control_sensors_present.contains(battery));
        let sensors = balloon_hil::SensorSet {
            battery: Some(balloon_hil::BatteryReading {
                voltage_v: 26.5,
                current_a: 1.37,
                remaining: 0.62,
            }),
            ..launch_site_set(12_300_000)
        };
        let truth = truth_of(&sensors);
        let now = Instant::now();
        let answered = balloon_hil::sensor_messages(&sensors, &truth)
            .iter()
            .filter_map(|m| hil.on_message(m, &mut ap, now))
            .count();
        assert_eq!(answered, 1);
        let t = view(&ap, &hil, true, true);
        let d = sys_status(&t);
        assert_eq!(
            (d.voltage_battery, d.current_battery, d.battery_remaining),
            (26_500, 137, 62)
        );
        assert!(d.onboard_control_sensors_present.contains(battery));
        assert!(d.onboard_control_sensors_health.contains(battery));
        let Some(MavMessage::BATTERY_STATUS(b)) = t.message(BATTERY_STATUS_DATA::ID) else {
            panic!()
        };
        assert_eq!(
            (
                b.voltages[0],
                b.voltages[1],
                b.current_battery,
                b.battery_remaining
            ),
            (26_500, u16::MAX, 137, 62)
        );
        let MavMessage::HIGH_LATENCY2(h) = t.high_latency2() else {
            panic!()
        };
        assert_eq!(h.battery, 62);
    }

    #[test]
    fn gps_raw_int_carries_the_receivers_accuracy_speed_course_and_satellites() {
        let (mut ap, mut hil) = (autopilot(), Hil::default());
        let gps_raw = |t: &Telemetry| match t.message(GPS_RAW_INT_DATA::ID) {
            Some(MavMessage::GPS_RAW_INT(g)) => g,
            other => panic!("{other:?}"),
        };
        // Before any data: no GPS, everything unknown.
        let g = gps_raw(&view(&ap, &hil, true, false));
        assert_eq!(g.fix_type, GpsFixType::GPS_FIX_TYPE_NO_GPS);
        assert_eq!(
            (g.eph, g.epv, g.vel, g.cog),
            (u16::MAX, u16::MAX, u16::MAX, u16::MAX)
        );
        assert_eq!(g.satellites_visible, u8::MAX);
        let sensors = balloon_hil::SensorSet {
            // 3 m/s north, 4 m/s east: 5 m/s over ground, course 53.13 deg.
            gps_velocity_ned_mps: [3.0, 4.0, 0.0],
            ..launch_site_set(1_000_000)
        };
        let truth = truth_of(&sensors);
        let sent = balloon_hil::sensor_messages(&sensors, &truth);
        let Some(MavMessage::HIL_GPS(wire)) =
            sent.iter().find(|m| matches!(m, MavMessage::HIL_GPS(_)))
        else {
            panic!("no HIL_GPS in the set")
        };
        let now = Instant::now();
        let answered = sent
            .iter()
            .filter_map(|m| hil.on_message(m, &mut ap, now))
            .count();
        assert_eq!(answered, 1);
        let g = gps_raw(&view(&ap, &hil, true, true));
        assert_eq!(g.fix_type, GpsFixType::GPS_FIX_TYPE_3D_FIX);
        // What the receiver said, field for field (the same units on both messages).
        assert_eq!(
            (g.eph, g.epv, g.vel, g.cog, g.satellites_visible),
            (
                wire.eph,
                wire.epv,
                wire.vel,
                wire.cog,
                wire.satellites_visible
            )
        );
        assert_eq!(g.vel, 500);
        assert_eq!(g.cog, 5313);
        assert!(g.satellites_visible > 0 && g.satellites_visible != u8::MAX);
        assert!(g.eph != u16::MAX && g.epv != u16::MAX);
    }

    #[test]
    fn system_time_and_gps_raw_int_carry_the_simulated_utc() {
        let (mut ap, mut hil) = (autopilot(), Hil::default());
        let system_time = |t: &Telemetry| match t.message(SYSTEM_TIME_DATA::ID) {
            Some(MavMessage::SYSTEM_TIME(d)) => d,
            other => panic!("{other:?}"),
        };
        // Before the simulator has said the time: unknown (0).
        assert_eq!(system_time(&view(&ap, &hil, true, false)).time_unix_usec, 0);
        let utc_us = 1_781_992_812_300_000;
        let sensors = balloon_hil::SensorSet {
            utc_unix_us: Some(utc_us),
            ..launch_site_set(12_300_000)
        };
        let truth = truth_of(&sensors);
        let now = Instant::now();
        let answered = balloon_hil::sensor_messages(&sensors, &truth)
            .iter()
            .filter_map(|m| hil.on_message(m, &mut ap, now))
            .count();
        assert_eq!(answered, 1);
        let t = view(&ap, &hil, true, true);
        let st = system_time(&t);
        assert_eq!((st.time_unix_usec, st.time_boot_ms), (utc_us, 12_300));
        let Some(MavMessage::GPS_RAW_INT(g)) = t.message(GPS_RAW_INT_DATA::ID) else {
            panic!()
        };
        assert_eq!(g.time_usec, utc_us);
    }

    #[test]
    fn local_position_ned_is_relative_to_home_down_positive() {
        let (mut ap, mut hil) = (autopilot(), Hil::default());
        fly_one_sample(&mut ap, &mut hil);
        let t = view(&ap, &hil, true, true);
        let MavMessage::LOCAL_POSITION_NED(l) = t.message(LOCAL_POSITION_NED_DATA::ID).unwrap()
        else {
            panic!()
        };
        // No GNSS fix yet in the extras: at home; the estimate at the home altitude.
        assert_eq!((l.x, l.y), (0.0, 0.0));
        let est = ap.estimate().unwrap();
        let home = ap.params().home_altitude_m;
        assert!(
            (f64::from(l.z) + (est.altitude_m - home)).abs() < 1e-3,
            "{} vs {}",
            l.z,
            est.altitude_m - home
        );
        assert!((f64::from(l.vz) + est.vertical_speed_mps).abs() < 1e-3);
    }

    #[test]
    fn prearm_check_is_healthy_only_when_the_vehicle_can_be_released() {
        let bit = MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
        let (mut ap, mut hil) = (autopilot(), Hil::default());
        let d = sys_status(&view(&ap, &hil, true, false));
        assert!(d.onboard_control_sensors_present.contains(bit));
        assert!(!d.onboard_control_sensors_health.contains(bit), "no data");
        fly_one_sample(&mut ap, &mut hil);
        assert!(
            sys_status(&view(&ap, &hil, true, true))
                .onboard_control_sensors_health
                .contains(bit)
        );
        assert!(
            !sys_status(&view(&ap, &hil, true, false))
                .onboard_control_sensors_health
                .contains(bit),
            "stale data"
        );
        ap.set_link_lost(true);
        assert!(
            !sys_status(&view(&ap, &hil, true, true))
                .onboard_control_sensors_health
                .contains(bit),
            "failsafe"
        );
        // Without a sensor link there is no pre-arm check to pass.
        let (ap, hil) = (autopilot(), Hil::default());
        let d = sys_status(&view(&ap, &hil, false, false));
        assert!(!d.onboard_control_sensors_present.contains(bit));
    }

    #[test]
    fn high_latency2_says_the_state_and_the_sick_sensors() {
        let (mut ap, mut hil) = (autopilot(), Hil::default());
        // No data yet with a sensor link: every present sensor failed, no estimate.
        let MavMessage::HIGH_LATENCY2(h) = view(&ap, &hil, true, false).high_latency2() else {
            panic!()
        };
        assert!(h.failure_flags.contains(
            HlFailureFlag::HL_FAILURE_FLAG_GPS
                | HlFailureFlag::HL_FAILURE_FLAG_ABSOLUTE_PRESSURE
                | HlFailureFlag::HL_FAILURE_FLAG_ESTIMATOR
        ));
        fly_one_sample(&mut ap, &mut hil);
        let MavMessage::HIGH_LATENCY2(h) = view(&ap, &hil, true, true).high_latency2() else {
            panic!()
        };
        assert_eq!(h.failure_flags, HlFailureFlag::empty());
        assert_eq!(h.mavtype, MavType::MAV_TYPE_FREE_BALLOON);
        assert_eq!(
            i32::from(h.altitude),
            ap.estimate().unwrap().altitude_m.round() as i32
        );
        // ALTHOLD is PX4 AUTO (4) / LOITER (3): low byte main, high byte sub.
        assert_eq!(h.custom_mode, 4 | (3 << 8));
        assert_eq!(h.battery, -1);
    }

    #[test]
    fn geofence_health_bit_is_set_without_a_fence() {
        // Regression: MAVProxy said "fence breach" on connect because the bit was masked off
        // by presence for a vehicle without a fence.
        let (mut ap, mut hil) = (autopilot(), Hil::default());
        fly_one_sample(&mut ap, &mut hil);
        let d = sys_status(&view(&ap, &hil, true, true));
        let fence = MavSysStatusSensor::MAV_SYS_STATUS_GEOFENCE;
        assert!(!d.onboard_control_sensors_present.contains(fence));
        assert!(d.onboard_control_sensors_health.contains(fence));
    }

    #[test]
    fn streams_are_keyed_by_the_dialect_ids() {
        let ids: Vec<u32> = STREAMS.iter().map(|s| s.message_id).collect();
        // The numbers the table had before it was keyed by the dialect (nothing moved), and
        // SCALED_IMU (26) since the pod's IMU.
        assert_eq!(
            ids,
            [
                1, 33, 141, 74, 30, 29, 26, 245, 42, 251, 242, 436, 24, 230, 32, 231, 168, 2, 147
            ]
        );
        assert_eq!(default_interval_s(HOME_POSITION_DATA::ID), Some(5.0));
        assert_eq!(default_interval_s(HEARTBEAT_DATA::ID), None);
    }

    #[test]
    fn availability_agrees_with_what_the_builders_build() {
        let (mut ap, mut hil) = (autopilot(), Hil::default());
        for with_data in [false, true] {
            if with_data {
                fly_one_sample(&mut ap, &mut hil);
                // The simulator's battery monitor, which comes with its sets.
                let b = balloon_hil::BatteryReading {
                    voltage_v: 28.0,
                    current_a: 1.0,
                    remaining: 0.9,
                };
                let m = MavMessage::BATTERY_STATUS(balloon_hil::battery_status(&b));
                assert!(hil.on_message(&m, &mut ap, Instant::now()).is_none());
            }
            let t = view(&ap, &hil, true, with_data);
            for id in 0..=u32::from(u16::MAX) {
                let built = !t.messages(id).is_empty();
                let group = id == NAMED_VALUE_FLOAT_DATA::ID;
                match availability(id, hil.last_readings.is_some(), false) {
                    // The group is empty before the first estimate and still answered.
                    Availability::Now => assert!(built || (group && !with_data), "{id}"),
                    Availability::NotYet => {
                        assert!(!built && default_interval_s(id).is_some(), "{id}")
                    }
                    Availability::Never => assert!(!built, "{id}"),
                }
            }
        }
        assert_eq!(
            availability(SCALED_PRESSURE_DATA::ID, false, false),
            Availability::NotYet
        );
        assert_eq!(
            availability(AUTOPILOT_VERSION_DATA::ID, false, false),
            Availability::Now
        );
        assert_eq!(
            availability(STATUSTEXT_DATA::ID, true, true),
            Availability::Never
        );
    }

    #[test]
    fn schedule_sends_each_stream_at_its_interval() {
        let t0 = Instant::now();
        let mut s = Schedule::new();
        let all = s.due(t0);
        assert_eq!(all.len(), STREAMS.len());
        assert!(all.windows(2).all(|w| w[0] < w[1]), "id order");
        assert!(s.due(t0 + Duration::from_millis(100)).is_empty());
        // 0.5 s later the 2 Hz streams are due (within the early allowance), the 1 Hz not.
        let half = s.due(t0 + Duration::from_millis(460));
        assert!(half.contains(&GLOBAL_POSITION_INT_DATA::ID), "{half:?}");
        assert!(!half.contains(&SYS_STATUS_DATA::ID), "{half:?}");
        assert!(
            s.due(t0 + Duration::from_millis(960))
                .contains(&SYS_STATUS_DATA::ID)
        );
    }

    #[test]
    fn schedule_intervals_change_and_switch_off() {
        let t0 = Instant::now();
        let mut s = Schedule::new();
        s.due(t0);
        s.set_interval(ALTITUDE_DATA::ID, Some(0.1));
        assert!(
            s.due(t0 + Duration::from_millis(100))
                .contains(&ALTITUDE_DATA::ID)
        );
        s.set_interval(ALTITUDE_DATA::ID, None);
        assert_eq!(s.interval_s(ALTITUDE_DATA::ID), None);
        assert!(
            !s.due(t0 + Duration::from_secs(10))
                .contains(&ALTITUDE_DATA::ID)
        );
        // A message outside the table can be scheduled too.
        s.set_interval(HEARTBEAT_DATA::ID, Some(1.0));
        assert!(
            s.due(t0 + Duration::from_secs(11))
                .contains(&HEARTBEAT_DATA::ID)
        );
    }

    #[test]
    fn one_peer_switching_a_stream_off_does_not_silence_it_for_another() {
        let t0 = Instant::now();
        let a: SocketAddr = "127.0.0.1:1000".parse().unwrap();
        let b: SocketAddr = "127.0.0.1:2000".parse().unwrap();
        let mut link = LinkSchedules::per_peer();
        link.due(t0, &[a, b]);
        link.for_peer(a).set_interval(ALTITUDE_DATA::ID, None);
        let due = link.due(t0 + Duration::from_secs(2), &[a, b]);
        assert_eq!(due.len(), 2);
        assert!(!due[0].1.contains(&ALTITUDE_DATA::ID), "a switched it off");
        assert!(due[1].1.contains(&ALTITUDE_DATA::ID), "b still gets it");
        // a times out and comes back: the defaults again.
        link.due(t0 + Duration::from_secs(3), &[b]);
        let back = link.due(t0 + Duration::from_secs(4), &[a, b]);
        assert!(back[0].1.contains(&ALTITUDE_DATA::ID));
        // On a per-link schedule the one remote's request is the link's.
        let mut out = LinkSchedules::per_link();
        out.due(t0, &[a]);
        out.for_peer(a).set_interval(ALTITUDE_DATA::ID, None);
        let due = out.due(t0 + Duration::from_secs(2), &[a]);
        assert!(!due[0].1.contains(&ALTITUDE_DATA::ID));
    }

    #[test]
    fn named_values_wait_for_the_first_estimate() {
        let (mut ap, mut hil) = (autopilot(), Hil::default());
        assert!(view(&ap, &hil, true, false).named_values().is_empty());
        fly_one_sample(&mut ap, &mut hil);
        let names: Vec<String> = view(&ap, &hil, true, true)
            .named_values()
            .iter()
            .map(|m| match m {
                MavMessage::NAMED_VALUE_FLOAT(d) => super::super::codec::name_of(&d.name),
                _ => unreachable!(),
            })
            .collect();
        assert_eq!(names.len(), 12);
        assert_eq!(names[0], "AIR_KG");
    }
}
