//! The simulator (HIL) link, vehicle side: the simulator's messages in, the flight core fed,
//! `HIL_ACTUATOR_CONTROLS` out. The event loop calls [`Hil::on_message`] for every message of
//! the simulator link and [`Hil::check_timeout`] on its heartbeat timer; telemetry reads the
//! latest values ([`Hil::extras`], [`Hil::last_readings`]).
//!
//! The wire contract (message set and order, names, units, clamping) is `balloon-hil`
//! (`crates/hil/src/lib.rs`), the same module the simulator encodes with: this room only
//! turns a received set into the core's [`Measurements`] and the core's command into the
//! answer. The core's clock is `HIL_SENSOR.time_usec`, so a lockstep run is deterministic.
//!
//! The pod's IMU (accelerometer, gyro, magnetometer in `HIL_SENSOR`, each group only when
//! flagged) is not flown on: the flight core needs no attitude. Each group is checked for
//! plausibility ([`imu_plausible`]) and its state kept ([`Hil::imu_status`]) for SYS_STATUS
//! (3D_ACCEL / 3D_GYRO / 3D_MAG present once it has reported, healthy while its latest sample
//! is fresh and plausible) and SCALED_IMU.

use std::time::{Duration, Instant};

use balloon_flight::autopilot::Autopilot;
use balloon_flight::estimator::{HorizontalFix, Measurements};
use balloon_hil::{ActuatorCommand, ImuFields, ReceivedSet, SetAssembler};

use super::dialect::MavMessage;

/// The latest simulator values telemetry shows between sets (display only; zeros before the
/// first message, as a ground station expects of an unknown position).
#[derive(Debug, Default, Clone, Copy)]
pub struct HilExtras {
    /// Load cell (N) and pod inclinometer (rad).
    pub cable_tension_n: Option<f64>,
    pub pod_theta_rad: Option<f64>,
    pub pod_phi_rad: Option<f64>,
    /// GNSS position degE7 and horizontal velocity cm/s, as `HIL_GPS` carried them.
    pub lat_e7: i32,
    pub lon_e7: i32,
    pub vn_cms: i16,
    pub ve_cms: i16,
    /// The receiver's quality fields of that fix (`HIL_GPS`: HDOP / VDOP x 100, ground speed
    /// cm/s, course cdeg, satellites), `None` before the first fix.
    pub gps_quality: Option<GpsQuality>,
    /// Roll, pitch, yaw (rad) and body rates (rad/s) of the truth state.
    pub attitude: [f32; 3],
    pub rates: [f32; 3],
}

/// What the GNSS receiver says of its fix, as `HIL_GPS` carried it (wire units, which
/// `GPS_RAW_INT` shares; 65535 / 255 unknown).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GpsQuality {
    pub eph: u16,
    pub epv: u16,
    pub vel_cms: u16,
    pub cog_cdeg: u16,
    pub satellites_visible: u8,
}

/// The pod's three IMU sensors.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImuSensor {
    Accel,
    Gyro,
    Mag,
}

impl ImuSensor {
    pub const ALL: [Self; 3] = [Self::Accel, Self::Gyro, Self::Mag];
}

/// Largest plausible specific force, m/s^2: 16 g, the full scale of the usual MEMS
/// accelerometers (a balloon pod sees about 1 g; more than 16 g is a broken sensor).
pub const ACCEL_MAX_MPS2: f64 = 16.0 * 9.806_65;
/// Largest plausible body rate per axis, rad/s: 2000 deg/s, the usual gyro full scale.
pub const GYRO_MAX_RPS: f64 = 2000.0 * std::f64::consts::PI / 180.0;
/// Plausible magnitude of the Earth's field, gauss: it lies between about 0.22 (South
/// Atlantic) and 0.67 (near the magnetic poles) at the surface and weakens by under 2 %
/// at balloon altitudes; outside 0.15..1.0 the sensor is broken or disturbed.
pub const MAG_MIN_GAUSS: f64 = 0.15;
pub const MAG_MAX_GAUSS: f64 = 1.0;

/// Whether one IMU sample is physically possible for the pod: finite, the specific force
/// within [`ACCEL_MAX_MPS2`] in magnitude, each rate within [`GYRO_MAX_RPS`], the field's
/// magnitude within [`MAG_MIN_GAUSS`]..[`MAG_MAX_GAUSS`].
pub fn imu_plausible(sensor: ImuSensor, v: [f64; 3]) -> bool {
    if !v.iter().all(|x| x.is_finite()) {
        return false;
    }
    let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    match sensor {
        ImuSensor::Accel => norm <= ACCEL_MAX_MPS2,
        ImuSensor::Gyro => v.iter().all(|w| w.abs() <= GYRO_MAX_RPS),
        ImuSensor::Mag => (MAG_MIN_GAUSS..=MAG_MAX_GAUSS).contains(&norm),
    }
}

/// The latest sample of one IMU sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuChannel {
    /// When it arrived (wall clock).
    pub at: Instant,
    /// The sample, as received (body FRD; m/s^2, rad/s or gauss).
    pub value: [f64; 3],
    /// It passed [`imu_plausible`].
    pub plausible: bool,
}

/// What SYS_STATUS says of each IMU sensor: `None` if it has never reported (not present),
/// else whether it is healthy now.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ImuStatus {
    pub accel: Option<bool>,
    pub gyro: Option<bool>,
    pub mag: Option<bool>,
}

/// The vehicle's side of the simulator link.
#[derive(Debug, Default, Clone)]
pub struct Hil {
    assembler: SetAssembler,
    /// The latest sample of each IMU sensor (accel, gyro, mag), `None` before its first.
    pub imu: [Option<ImuChannel>; 3],
    /// When the last complete sensor set arrived (wall clock).
    pub last_sensor: Option<Instant>,
    /// The last complete sensor set.
    pub last_readings: Option<Measurements>,
}

/// One simulator step answered: the reply to send back where the HIL_SENSOR came from, and
/// what the flight log records.
#[derive(Debug, Clone)]
pub struct Step {
    pub reply: MavMessage,
    pub time_usec: u64,
    pub dp_pa: f64,
}

/// What the flight core is given for one received set.
pub fn measurements(set: &ReceivedSet) -> Measurements {
    Measurements {
        time_s: set.time_s,
        static_pressure_pa: set.static_pressure_pa,
        dp_pa: set.dp_pa,
        helium_temperature_k: set.helium_temperature_k,
        air_temperature_k: set.air_temperature_k,
        ambient_temperature_k: set.ambient_temperature_k,
        gps_altitude_m: set.gps.altitude_m,
        gps_velocity_down_mps: set.gps.velocity_down_mps,
        blower_flow_kgs: set.blower_flow_kgs,
        gnss_fix_age_s: set.gnss_fix_age_s,
        gps_horizontal: Some(HorizontalFix {
            latitude_deg: f64::from(set.gps.lat_e7) * 1e-7,
            longitude_deg: f64::from(set.gps.lon_e7) * 1e-7,
            velocity_north_mps: f64::from(set.gps.vn_cms) / 100.0,
            velocity_east_mps: f64::from(set.gps.ve_cms) / 100.0,
        }),
    }
}

impl Hil {
    /// One message of the simulator link at wall-clock `now`. A `HIL_SENSOR` that completes a
    /// sensor set feeds the core and returns the step's answer; other messages only update the
    /// latest values.
    pub fn on_message(&mut self, m: &MavMessage, ap: &mut Autopilot, now: Instant) -> Option<Step> {
        let set = self.assembler.push(m)?;
        self.take_imu(&set.imu, now);
        let m = measurements(&set);
        self.last_sensor = Some(now);
        if ap.link_lost() {
            ap.set_link_lost(false);
        }
        self.last_readings = Some(m);
        // The simulator's battery monitor for protection's low-battery rule (kept as it was
        // when a set carries no BATTERY_STATUS).
        if let Some(b) = self.assembler.latest().battery {
            ap.set_battery_soc(Some(b.remaining));
        }
        // The simulated UTC (SYSTEM_TIME's offset on the sensor clock) for the sun
        // feed-forward; kept as it was when the simulator sends none.
        if let Some(us) = set.utc_unix_us {
            ap.set_utc(Some(us as f64 * 1e-6));
        }
        let cmd = ap.on_measurements(&m);
        let reply = balloon_hil::actuator_message(
            &ActuatorCommand {
                time_us: set.time_usec,
                blower_cmd_kgs: cmd.blower_cmd_kgs,
                release: cmd.release,
                cut: cmd.cut,
            },
            super::modes::base_mode(ap.is_armed(), true),
        );
        Some(Step {
            reply,
            time_usec: set.time_usec,
            dp_pa: m.dp_pa,
        })
    }

    fn take_imu(&mut self, f: &ImuFields, now: Instant) {
        let groups = [f.accel_frd_mps2, f.gyro_frd_rps, f.mag_frd_gauss];
        for ((slot, sensor), group) in self.imu.iter_mut().zip(ImuSensor::ALL).zip(groups) {
            if let Some(value) = group {
                *slot = Some(ImuChannel {
                    at: now,
                    value,
                    plausible: imu_plausible(sensor, value),
                });
            }
        }
    }

    /// Each IMU sensor at `now`: present once it has reported; healthy while its latest
    /// sample is at most `timeout` old and plausible (a sensor that stops reporting, or a
    /// simulator link that stops, turns unhealthy after `timeout`).
    pub fn imu_status(&self, timeout: Duration, now: Instant) -> ImuStatus {
        let health = |c: &Option<ImuChannel>| {
            c.map(|c| c.plausible && now.saturating_duration_since(c.at) <= timeout)
        };
        ImuStatus {
            accel: health(&self.imu[0]),
            gyro: health(&self.imu[1]),
            mag: health(&self.imu[2]),
        }
    }

    /// Simulated UTC minus the vehicle's clock (sim time), us, once the simulator has sent
    /// `SYSTEM_TIME`: the vehicle's UTC is `time_s * 1e6 + offset`.
    pub fn utc_offset_us(&self) -> Option<i64> {
        self.assembler.latest().utc_offset_us
    }

    /// The simulator's latest battery reading (`BATTERY_STATUS`), once it has sent one.
    pub fn battery(&self) -> Option<balloon_hil::BatteryReading> {
        self.assembler.latest().battery
    }

    /// The latest display values.
    pub fn extras(&self) -> HilExtras {
        let x = self.assembler.latest();
        HilExtras {
            cable_tension_n: x.cable_tension_n,
            pod_theta_rad: x.pod_theta_rad,
            pod_phi_rad: x.pod_phi_rad,
            lat_e7: x.gps.map_or(0, |g| g.lat_e7),
            lon_e7: x.gps.map_or(0, |g| g.lon_e7),
            vn_cms: x.gps.map_or(0, |g| g.vn_cms),
            ve_cms: x.gps.map_or(0, |g| g.ve_cms),
            gps_quality: x.gps.map(|g| GpsQuality {
                eph: g.eph,
                epv: g.epv,
                vel_cms: g.vel_cms,
                cog_cdeg: g.cog_cdeg,
                satellites_visible: g.satellites_visible,
            }),
            attitude: x.truth.map_or([0.0; 3], |t| t.attitude_rpy_rad),
            rates: x.truth.map_or([0.0; 3], |t| t.body_rates_rps),
        }
    }

    /// Sensor silence longer than `timeout` at `now`: the core's failsafe (the link-lost state).
    pub fn check_timeout(&self, ap: &mut Autopilot, timeout: Duration, now: Instant) {
        if let Some(t) = self.last_sensor
            && now.saturating_duration_since(t) > timeout
        {
            ap.set_link_lost(true);
        }
    }

    /// Whether the last complete sensor set is at most `timeout` old at `now`.
    pub fn fresh(&self, timeout: Duration, now: Instant) -> bool {
        self.last_sensor
            .is_some_and(|t| now.saturating_duration_since(t) <= timeout)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn imu_plausibility_ranges() {
        use ImuSensor::*;
        assert!(imu_plausible(Accel, [0.1, -0.2, -9.8]));
        assert!(imu_plausible(Accel, [0.0, 0.0, 0.0]), "free fall reads 0");
        assert!(!imu_plausible(Accel, [0.0, 0.0, -200.0]));
        assert!(!imu_plausible(Accel, [f64::NAN, 0.0, -9.8]));
        assert!(imu_plausible(Gyro, [0.01, -0.3, 34.0]));
        assert!(!imu_plausible(Gyro, [0.0, 35.0, 0.0]));
        assert!(!imu_plausible(Gyro, [f64::INFINITY, 0.0, 0.0]));
        assert!(imu_plausible(Mag, [0.23, 0.0, 0.39]));
        assert!(
            !imu_plausible(Mag, [0.0, 0.0, 0.0]),
            "a dead magnetometer reads 0"
        );
        assert!(!imu_plausible(Mag, [1.2, 0.0, 0.0]));
    }

    #[test]
    fn imu_sensors_are_present_once_reported_and_healthy_while_fresh_and_plausible() {
        let mut hil = Hil::default();
        let t0 = Instant::now();
        let timeout = Duration::from_secs(2);
        assert_eq!(hil.imu_status(timeout, t0), ImuStatus::default());
        hil.take_imu(
            &ImuFields {
                accel_frd_mps2: Some([0.0, 0.0, -9.8]),
                gyro_frd_rps: Some([0.0; 3]),
                mag_frd_gauss: Some([0.0; 3]),
            },
            t0,
        );
        let s = hil.imu_status(timeout, t0 + Duration::from_secs(1));
        assert_eq!(
            (s.accel, s.gyro, s.mag),
            (Some(true), Some(true), Some(false))
        );
        // A set without IMU groups keeps the old samples; they go stale.
        hil.take_imu(&ImuFields::default(), t0 + Duration::from_secs(1));
        let s = hil.imu_status(timeout, t0 + Duration::from_millis(2_100));
        assert_eq!(
            (s.accel, s.gyro, s.mag),
            (Some(false), Some(false), Some(false))
        );
    }
}
