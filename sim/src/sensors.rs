//! What the hardware measures: ambient static pressure, envelope pressure difference, gas
//! and ambient temperatures, GNSS position and velocity, attitude, the blower's
//! flow meter and the pod's IMU; each with seeded white noise and, where a sensor drifts, a
//! bias.
//!
//! The autopilot's estimator sees only these readings, never the model's truth state.
//!
//! # The pod's IMU
//! An accelerometer, a gyro and a magnetometer in the pod, axes aligned with the balloon's
//! body frame FRD (the model's pod is a point mass on its cable: it has no attitude of its
//! own, so the pod's axes are taken as the balloon's):
//! - accelerometer: the pod's specific force (cable pull plus drag per pod mass,
//!   [`Outputs::pod_specific_force_frd_mps2`]), about (0, 0, -g) hanging still;
//! - gyro: the balloon's body rates;
//! - magnetometer: the Earth's field as a centred axial dipole ([`dipole_field_ned_gauss`]:
//!   no declination, no crustal or external fields, scaled by (R / (R + h))^3 with
//!   altitude), rotated into the body frame.
//!
//! Each with white noise per axis (`sensors.accel_noise_mps2`, `gyro_noise_rps`,
//! `mag_noise_gauss`), drawn from its own seeded stream so that adding the IMU left the
//! other readings' noise (and every seeded flight) unchanged. A staged `imu-loss` fault
//! ([`crate::faults`]) makes it send nothing (its noise is still drawn, so that the
//! readings after the fault are those of a run without it).

use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

use crate::config::{Config, LaunchConfig, SensorConfig};
use crate::faults::{self, Fault};
use crate::model::Outputs;

/// Mean Earth radius for the local tangent-plane to latitude/longitude conversion, m.
const EARTH_MEAN_RADIUS_M: f64 = 6_371_008.8;

/// Latitude and longitude, deg, of the world-frame point `north_m`, `east_m` from the
/// launch point `origin_lat_deg`, `origin_lon_deg` (local tangent plane, mean Earth radius;
/// the longitude wrapped to [-180, 180)). The sensor model's GNSS position and the landing
/// point of a cut-down both use it.
pub fn lat_lon_deg(
    origin_lat_deg: f64,
    origin_lon_deg: f64,
    north_m: f64,
    east_m: f64,
) -> (f64, f64) {
    let lat = origin_lat_deg + (north_m / EARTH_MEAN_RADIUS_M).to_degrees();
    // Wrapped to [-180, 180): a long drift east must not run off the end of degE7.
    let lon = (origin_lon_deg
        + (east_m / (EARTH_MEAN_RADIUS_M * origin_lat_deg.to_radians().cos())).to_degrees()
        + 180.0)
        .rem_euclid(360.0)
        - 180.0;
    (lat, lon)
}

/// Equatorial surface field of the centred axial dipole, gauss: the first Gauss coefficient
/// g(1,0) of IGRF-13 (epoch 2020: -29 405 nT), rounded.
pub const DIPOLE_EQUATORIAL_FIELD_GAUSS: f64 = 0.294;

/// The Earth's magnetic field at `latitude_deg`, `altitude_m` AMSL, gauss NED, as a centred
/// axial dipole: north `B0 cos(lat)`, east 0, down `2 B0 sin(lat)`, times `(R / (R + h))^3`
/// (about 0.23 north and 0.38 down at 40 deg N, at sea level; the real field there differs
/// by some 0.05 gauss and some degrees of declination: good enough for a magnetometer that
/// must read a plausible Earth field, not for navigation).
pub fn dipole_field_ned_gauss(latitude_deg: f64, altitude_m: f64) -> [f64; 3] {
    let lat = latitude_deg.to_radians();
    let scale = (EARTH_MEAN_RADIUS_M / (EARTH_MEAN_RADIUS_M + altitude_m.max(0.0))).powi(3);
    let b0 = DIPOLE_EQUATORIAL_FIELD_GAUSS * scale;
    [b0 * lat.cos(), 0.0, 2.0 * b0 * lat.sin()]
}

/// One sample of the pod's IMU, body frame FRD (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ImuSample {
    /// Specific force, m/s^2.
    pub accel_frd_mps2: [f64; 3],
    /// Body rates, rad/s.
    pub gyro_frd_rps: [f64; 3],
    /// Magnetic field, gauss.
    pub mag_frd_gauss: [f64; 3],
}

/// One set of sensor readings, in SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SensorReadings {
    pub time_s: f64,
    pub static_pressure_pa: f64,
    /// Envelope internal minus ambient pressure, Pa.
    pub dp_pa: f64,
    pub helium_temperature_k: f64,
    pub air_temperature_k: f64,
    pub ambient_temperature_k: f64,
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    /// GNSS altitude, m AMSL.
    pub gps_altitude_m: f64,
    pub gps_velocity_ned_mps: [f64; 3],
    pub attitude_rpy_rad: [f64; 3],
    pub body_rates_rps: [f64; 3],
    /// Blower flow meter, kg/s (positive into the ballonet).
    pub blower_flow_kgs: f64,
    /// The GNSS receiver has a 3-D fix. Without one (a staged `gnss-loss`) the latitude,
    /// longitude, GNSS altitude and velocity hold the last fix.
    pub gnss_fix: bool,
    /// Load cell: cable tension, N.
    pub cable_tension_n: f64,
    /// Pod inclinometer: the cable angles theta and phi (see the model), rad.
    pub pod_theta_rad: f64,
    pub pod_phi_rad: f64,
    /// The pod's IMU; `None` while it sends nothing (a staged `imu-loss`).
    pub imu: Option<ImuSample>,
}

/// Turns truth outputs into readings.
#[derive(Debug, Clone)]
pub struct SensorModel {
    cfg: SensorConfig,
    origin_lat_deg: f64,
    origin_lon_deg: f64,
    rng: ChaCha8Rng,
    /// The pod sensors' own stream, so that adding them left the other readings' noise
    /// sequence (and every seeded flight) unchanged.
    pod_rng: ChaCha8Rng,
    /// The IMU's own stream, for the same reason.
    imu_rng: ChaCha8Rng,
    /// Staged GNSS losses ([`crate::faults`]).
    faults: Vec<Fault>,
    /// The last fix: latitude, longitude, GNSS altitude, GNSS velocity NED.
    last_fix: Option<(f64, f64, f64, [f64; 3])>,
}

/// Zero-mean white noise of standard deviation `sigma` from `rng`; 0 (and no draw) when the
/// sensors are disabled or `sigma` is 0.
fn gauss(enabled: bool, rng: &mut ChaCha8Rng, sigma: f64) -> f64 {
    if enabled && sigma > 0.0 {
        let n: f64 = StandardNormal.sample(rng);
        sigma * n
    } else {
        0.0
    }
}

impl SensorModel {
    pub fn new(cfg: &SensorConfig, launch: &LaunchConfig) -> Self {
        Self {
            cfg: cfg.clone(),
            origin_lat_deg: launch.latitude_deg,
            origin_lon_deg: launch.longitude_deg,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            pod_rng: ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x9E37_79B9_7F4A_7C15),
            imu_rng: ChaCha8Rng::seed_from_u64(cfg.seed ^ 0xD1B5_4A32_D192_ED03),
            faults: Vec::new(),
            last_fix: None,
        }
    }

    /// The sensors of a configuration, its staged faults included.
    pub fn for_config(cfg: &Config) -> Self {
        Self {
            faults: cfg.faults.clone(),
            ..Self::new(&cfg.sensors, &cfg.launch)
        }
    }

    fn noise(&mut self, sigma: f64) -> f64 {
        gauss(self.cfg.enabled, &mut self.rng, sigma)
    }

    fn pod_noise(&mut self, sigma: f64) -> f64 {
        gauss(self.cfg.enabled, &mut self.pod_rng, sigma)
    }

    fn imu_noise(&mut self, sigma: f64) -> [f64; 3] {
        [(); 3].map(|_| gauss(self.cfg.enabled, &mut self.imu_rng, sigma))
    }

    /// The IMU's sample of `out` (noise drawn whether or not it is sent).
    fn imu(&mut self, out: &Outputs, latitude_deg: f64) -> Option<ImuSample> {
        let c = &self.cfg;
        let (sa, sg, sm) = (c.accel_noise_mps2, c.gyro_noise_rps, c.mag_noise_gauss);
        let [roll, pitch, yaw] = out.attitude_rpy_rad;
        let body_to_ned = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
        let field_ned = Vector3::from(dipole_field_ned_gauss(latitude_deg, out.altitude_m));
        let field_body: [f64; 3] = body_to_ned.inverse_transform_vector(&field_ned).into();
        let add = |a: [f64; 3], n: [f64; 3]| [a[0] + n[0], a[1] + n[1], a[2] + n[2]];
        let sample = ImuSample {
            accel_frd_mps2: add(out.pod_specific_force_frd_mps2, self.imu_noise(sa)),
            gyro_frd_rps: add(out.body_rates_rps, self.imu_noise(sg)),
            mag_frd_gauss: add(field_body, self.imu_noise(sm)),
        };
        (!faults::imu_lost(&self.faults, out.time_s)).then_some(sample)
    }

    fn bias(&self, b: f64) -> f64 {
        if self.cfg.enabled { b } else { 0.0 }
    }

    /// Readings of the vehicle described by `out`.
    pub fn measure(&mut self, out: &Outputs) -> SensorReadings {
        let c = self.cfg.clone();
        let [north, east, _] = out.position_ned_m;
        let (lat, lon) = lat_lon_deg(self.origin_lat_deg, self.origin_lon_deg, north, east);
        let v = out.velocity_ned_mps;
        let mut r = SensorReadings {
            time_s: out.time_s,
            static_pressure_pa: out.ambient.pressure_pa
                + self.bias(c.static_pressure_bias_pa)
                + self.noise(c.static_pressure_noise_pa),
            dp_pa: out.dp_pa + self.bias(c.dp_bias_pa) + self.noise(c.dp_noise_pa),
            helium_temperature_k: out.helium_temperature_k + self.noise(c.temperature_noise_k),
            air_temperature_k: out.air_temperature_k + self.noise(c.temperature_noise_k),
            ambient_temperature_k: out.ambient.temperature_k + self.noise(c.temperature_noise_k),
            latitude_deg: lat,
            longitude_deg: lon,
            gps_altitude_m: out.altitude_m + self.noise(c.gps_altitude_noise_m),
            gps_velocity_ned_mps: [
                v[0] + self.noise(c.gps_velocity_noise_mps),
                v[1] + self.noise(c.gps_velocity_noise_mps),
                v[2] + self.noise(c.gps_velocity_noise_mps),
            ],
            attitude_rpy_rad: out.attitude_rpy_rad,
            body_rates_rps: out.body_rates_rps,
            blower_flow_kgs: out.blower_flow_kgs + self.noise(c.flow_noise_kgs),
            cable_tension_n: out.cable_tension_n + self.pod_noise(c.load_cell_noise_n),
            pod_theta_rad: out.pod_theta_rad + self.pod_noise(c.pod_angle_noise_deg).to_radians(),
            pod_phi_rad: out.pod_phi_rad + self.pod_noise(c.pod_angle_noise_deg).to_radians(),
            gnss_fix: true,
            imu: None,
        };
        r.imu = self.imu(out, lat);
        // A GNSS loss changes no noise draw: the receiver's readings are made and replaced
        // by the held fix.
        match self.last_fix {
            Some((lat, lon, alt, vel)) if faults::gnss_lost(&self.faults, out.time_s) => {
                r.latitude_deg = lat;
                r.longitude_deg = lon;
                r.gps_altitude_m = alt;
                r.gps_velocity_ned_mps = vel;
                r.gnss_fix = false;
            }
            _ => {
                self.last_fix = Some((
                    r.latitude_deg,
                    r.longitude_deg,
                    r.gps_altitude_m,
                    r.gps_velocity_ned_mps,
                ));
            }
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::sim::Simulator;

    #[test]
    fn longitude_wraps_after_a_long_drift_east() {
        let mut cfg = Config::default();
        cfg.sensors.enabled = false;
        let mut out = Simulator::new(&cfg).outputs();
        let per_deg_m =
            EARTH_MEAN_RADIUS_M * cfg.launch.latitude_deg.to_radians().cos() * std::f64::consts::PI
                / 180.0;
        // 200 degrees east of the launch longitude.
        out.position_ned_m[1] = 200.0 * per_deg_m;
        let r = SensorModel::new(&cfg.sensors, &cfg.launch).measure(&out);
        let want = (cfg.launch.longitude_deg + 200.0 + 180.0).rem_euclid(360.0) - 180.0;
        assert!(
            (-180.0..180.0).contains(&r.longitude_deg),
            "{}",
            r.longitude_deg
        );
        assert!(
            (r.longitude_deg - want).abs() < 1e-9,
            "{} vs {want}",
            r.longitude_deg
        );
    }

    #[test]
    fn disabled_sensors_read_the_truth() {
        let mut cfg = Config::default();
        cfg.sensors.enabled = false;
        let sim = Simulator::new(&cfg);
        let out = sim.outputs();
        let r = SensorModel::new(&cfg.sensors, &cfg.launch).measure(&out);
        assert_eq!(r.static_pressure_pa, out.ambient.pressure_pa);
        assert_eq!(r.gps_altitude_m, out.altitude_m);
        assert_eq!(r.latitude_deg, cfg.launch.latitude_deg);
    }

    #[test]
    fn the_imu_reads_gravity_hanging_still_and_a_dipole_field() {
        let mut cfg = Config::default();
        cfg.sensors.enabled = false;
        let out = Simulator::new(&cfg).outputs();
        let imu = SensorModel::new(&cfg.sensors, &cfg.launch)
            .measure(&out)
            .imu
            .expect("an IMU");
        let g = out.ambient.gravity_mps2;
        let [ax, ay, az] = imu.accel_frd_mps2;
        assert!(ax.abs() < 1e-9 && ay.abs() < 1e-9, "{ax} {ay}");
        assert!(
            (az + g).abs() < 1e-9,
            "held: the cable carries the weight: {az}"
        );
        assert_eq!(imu.gyro_frd_rps, out.body_rates_rps);
        // Level, north: the NED field itself; 40 deg N: inclination atan(2 tan(lat)) = 59 deg.
        let [bn, be, bd] = imu.mag_frd_gauss;
        assert!(be.abs() < 1e-9, "{be}");
        let inclination = bd.atan2(bn).to_degrees();
        assert!((inclination - 59.2).abs() < 0.2, "{inclination}");
        let total = (bn * bn + bd * bd).sqrt();
        assert!((0.40..0.50).contains(&total), "{total}");
        // Above the atmosphere it weakens with the cube of the distance.
        let [n0, _, _] = dipole_field_ned_gauss(40.0, 0.0);
        let [n30, _, _] = dipole_field_ned_gauss(40.0, 30_000.0);
        let r = EARTH_MEAN_RADIUS_M;
        assert!((n30 / n0 - (r / (r + 30_000.0)).powi(3)).abs() < 1e-12);
    }

    #[test]
    fn the_imu_stream_leaves_the_other_readings_unchanged_and_imu_loss_silences_it() {
        let cfg = Config::default();
        let out = Simulator::new(&cfg).outputs();
        let mut quiet = cfg.sensors.clone();
        (
            quiet.accel_noise_mps2,
            quiet.gyro_noise_rps,
            quiet.mag_noise_gauss,
        ) = (0.0, 0.0, 0.0);
        let mut a = SensorModel::new(&cfg.sensors, &cfg.launch);
        let mut b = SensorModel::new(&quiet, &cfg.launch);
        for _ in 0..3 {
            let (ra, rb) = (a.measure(&out), b.measure(&out));
            assert_eq!(
                SensorReadings { imu: None, ..ra },
                SensorReadings { imu: None, ..rb }
            );
            assert_ne!(ra.imu, rb.imu, "the IMU has noise of its own");
        }
        let mut lost = cfg.clone();
        lost.faults = vec![crate::faults::Fault::parse("imu-loss@0..10").unwrap()];
        let mut m = SensorModel::for_config(&lost);
        assert_eq!(m.measure(&out).imu, None);
        let mut later = out;
        later.time_s = 10.0;
        assert!(m.measure(&later).imu.is_some(), "back after the fault");
    }

    #[test]
    fn noise_is_seeded() {
        let cfg = Config::default();
        let out = Simulator::new(&cfg).outputs();
        let a = SensorModel::new(&cfg.sensors, &cfg.launch).measure(&out);
        let b = SensorModel::new(&cfg.sensors, &cfg.launch).measure(&out);
        assert_eq!(a, b);
        assert_ne!(a.gps_altitude_m, out.altitude_m);
    }
}
