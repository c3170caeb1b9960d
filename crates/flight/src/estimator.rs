//! State estimator: from what the hardware measures to what the controllers need.
//!
//! Inputs ([`Measurements`]) are sensor readings only (ambient static pressure, envelope
//! pressure difference, gas and ambient temperatures, GNSS altitude and velocity, the
//! blower flow meter); the estimator never sees the simulator's truth.
//!
//! - Altitude and vertical speed: a two-state Kalman filter (constant-velocity model)
//!   fusing GNSS altitude and GNSS vertical velocity while the GNSS fix is usable (its age at
//!   most [`Estimator::gnss_timeout_s`]). The barometric altitude (standard atmosphere of the
//!   static pressure) is biased on a non-standard day, so while GNSS is usable it is not
//!   fused: its offset from the GNSS altitude is learnt instead (low-passed,
//!   [`BARO_OFFSET_TIME_S`]).
//! - GNSS lost (no usable fix): the filter fuses the barometric altitude plus the learnt
//!   offset ([`BARO_ALTITUDE_SIGMA_M`]) and no velocity; the offset is not known to better
//!   than [`BARO_OFFSET_SIGMA_M`] plus [`BARO_OFFSET_DRIFT`] of the altitude flown since the
//!   loss (off-standard air bends the barometric scale by a few percent), and the reported
//!   vertical uncertainty ([`Estimate::altitude_sigma_m`]) includes it. Without any offset
//!   learnt (GNSS never seen) the offset is taken as 0 with the same uncertainty.
//! - Regime: full when the measured pressure difference exceeds [`FULL_DP_THRESHOLD_PA`].
//! - Ballonet air: the flow meter integrated from the launch fill; while the envelope is
//!   full, the gas law gives the air mass directly (`V_air = V - V_He`) and the integral is
//!   pulled toward it with a time constant, which removes the flow meter's drift.
//! - Heaviness: total mass minus displaced air, kg (positive sinks).

use balloon_physics::atmosphere::R_AIR_JKGK;
use serde::Serialize;

use crate::vehicle::VehicleParams;

/// Above this measured pressure difference the envelope is taken as full, Pa. A slack
/// envelope reads 0 +- sensor noise (1 Pa default); 15 Pa is many sigma away.
pub const FULL_DP_THRESHOLD_PA: f64 = 15.0;
/// Time constant of the pull of the integrated air mass toward the gas-law value, s.
const AIR_MASS_CORRECTION_TIME_S: f64 = 60.0;
/// Time constant of the learnt barometric offset (GNSS minus barometric altitude), s: long
/// next to the 10 Hz noise of both (3 m GNSS, ~2 m barometric at float), short next to the
/// offset's change with altitude during a climb (a few percent of the ~5 m/s climb).
pub const BARO_OFFSET_TIME_S: f64 = 30.0;
/// Noise of the barometric altitude as the filter fuses it without GNSS, m (1 sigma): 2 Pa of
/// barometer noise are 2.3 m at 20 km.
pub const BARO_ALTITUDE_SIGMA_M: f64 = 3.0;
/// Uncertainty of the learnt barometric offset when GNSS is lost, m (1 sigma).
pub const BARO_OFFSET_SIGMA_M: f64 = 5.0;
/// Growth of the barometric offset's uncertainty per metre of altitude flown without GNSS:
/// 5 %, what a 10 K warmer or colder day does to the standard atmosphere's scale height.
pub const BARO_OFFSET_DRIFT: f64 = 0.05;
/// Covariance of the altitude filter before its first measurement: 10 m and 1 m/s (1
/// sigma), loose next to the GNSS noise, so that the first fix pulls the state to it.
const INITIAL_COVARIANCE: [[f64; 2]; 2] = [[100.0, 0.0], [0.0, 1.0]];

/// A GNSS horizontal fix: position and horizontal velocity.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HorizontalFix {
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    /// Velocity north and east, m/s.
    pub velocity_north_mps: f64,
    pub velocity_east_mps: f64,
}

impl HorizontalFix {
    /// Finite, latitude within [-90, 90], longitude within [-180, 180].
    pub fn is_plausible(&self) -> bool {
        (-90.0..=90.0).contains(&self.latitude_deg)
            && (-180.0..=180.0).contains(&self.longitude_deg)
            && self.velocity_north_mps.is_finite()
            && self.velocity_east_mps.is_finite()
    }

    pub fn position(&self) -> crate::fence::LatLon {
        crate::fence::LatLon {
            latitude_deg: self.latitude_deg,
            longitude_deg: self.longitude_deg,
        }
    }
}

/// One set of sensor readings, SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Measurements {
    pub time_s: f64,
    pub static_pressure_pa: f64,
    pub dp_pa: f64,
    pub helium_temperature_k: f64,
    pub air_temperature_k: f64,
    pub ambient_temperature_k: f64,
    pub gps_altitude_m: f64,
    /// GNSS vertical velocity, m/s, positive down (NED).
    pub gps_velocity_down_mps: f64,
    pub blower_flow_kgs: f64,
    /// Age of the GNSS altitude and velocity above (the latest 3-D fix), s: 0 for a fix
    /// taken with this sample, `f64::INFINITY` when the receiver reports no 3-D fix. Not
    /// part of [`Self::is_finite`]: an infinite age is a fact, not a broken reading.
    pub gnss_fix_age_s: f64,
    /// The GNSS horizontal fix, if the receiver gave one. Not part of the sensor check (the
    /// altitude control does not use it): the estimator keeps the last plausible one
    /// ([`HorizontalFix::is_plausible`]) for the geofence and the landing prediction.
    pub gps_horizontal: Option<HorizontalFix>,
}

impl Measurements {
    pub fn is_finite(&self) -> bool {
        [
            self.time_s,
            self.static_pressure_pa,
            self.dp_pa,
            self.helium_temperature_k,
            self.air_temperature_k,
            self.ambient_temperature_k,
            self.gps_altitude_m,
            self.gps_velocity_down_mps,
            self.blower_flow_kgs,
        ]
        .iter()
        .all(|v| v.is_finite())
    }
}

/// What the estimator believes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Estimate {
    pub time_s: f64,
    pub altitude_m: f64,
    /// Positive up, m/s.
    pub vertical_speed_mps: f64,
    pub full: bool,
    pub dp_pa: f64,
    pub ambient_pressure_pa: f64,
    pub ambient_temperature_k: f64,
    pub ambient_density_kgm3: f64,
    pub helium_temperature_k: f64,
    pub air_temperature_k: f64,
    pub helium_volume_m3: f64,
    pub ballonet_volume_m3: f64,
    pub ballonet_air_kg: f64,
    /// Total mass minus displaced air, kg (positive = heavier than air).
    pub heaviness_kg: f64,
    /// Altitude from static pressure by the standard atmosphere, m (biased off-standard).
    pub baro_altitude_m: f64,
    /// The altitude came from GNSS (false: from the barometer, GNSS lost).
    pub gnss_used: bool,
    /// Vertical position uncertainty, m (1 sigma): the filter's, plus the barometric
    /// offset's without GNSS.
    pub altitude_sigma_m: f64,
    /// The last plausible GNSS horizontal fix (passed through, not filtered), if any.
    pub horizontal: Option<HorizontalFix>,
}

/// The estimator. Construct with the vehicle parameters; feed it [`Measurements`].
#[derive(Debug, Clone)]
pub struct Estimator {
    params: VehicleParams,
    /// Kalman state: altitude m, vertical speed up m/s; covariance.
    x: [f64; 2],
    p: [[f64; 2]; 2],
    air_kg: f64,
    last_time_s: Option<f64>,
    last: Option<Estimate>,
    /// The last plausible horizontal fix.
    horizontal: Option<HorizontalFix>,
    /// Set by [`Self::restart_session`]: the next update restarts the filter from its GNSS
    /// readings.
    restart_filter: bool,
    /// Learnt GNSS minus barometric altitude, m (None before the first usable fix).
    baro_offset_m: Option<f64>,
    /// Estimated altitude when GNSS was lost, m (None while GNSS is usable).
    gnss_lost_at_m: Option<f64>,
    /// Oldest GNSS fix the filter uses, s (the `FS_GNSS_TIMEOUT` parameter).
    pub gnss_timeout_s: f64,
    /// GNSS noise assumptions of the filter (1 sigma).
    pub gps_altitude_sigma_m: f64,
    pub gps_velocity_sigma_mps: f64,
    /// Random-walk acceleration density of the process model, m/s^2.
    pub accel_sigma_mps2: f64,
}

impl Estimator {
    pub fn new(params: VehicleParams) -> Self {
        Self {
            params,
            x: [params.home_altitude_m, 0.0],
            p: INITIAL_COVARIANCE,
            air_kg: params.initial_ballonet_air_kg,
            last_time_s: None,
            last: None,
            horizontal: None,
            restart_filter: false,
            baro_offset_m: None,
            gnss_lost_at_m: None,
            gnss_timeout_s: crate::failsafe::FailsafeConfig::default().gnss_timeout_s,
            gps_altitude_sigma_m: 3.0,
            gps_velocity_sigma_mps: 0.1,
            accel_sigma_mps2: 0.02,
        }
    }

    pub fn params(&self) -> &VehicleParams {
        &self.params
    }

    /// Replaces the vehicle parameters (a parameter changed on the ground station).
    pub fn set_params(&mut self, params: VehicleParams) {
        self.params = params;
    }

    /// The latest estimate, if any measurement arrived yet.
    pub fn estimate(&self) -> Option<&Estimate> {
        self.last.as_ref()
    }

    /// A new sensor session (the sensor clock restarted; `sensor_check`): the time base is
    /// forgotten, and the next update restarts the altitude filter at its GNSS altitude and
    /// vertical speed (the old state may belong to another flight, and a converged filter
    /// would take minutes to believe the new fixes). The ballonet air mass is kept: the
    /// vehicle's air does not change when its sensor clock restarts, and while the envelope
    /// is full the gas law corrects it anyway.
    pub fn restart_session(&mut self) {
        self.last_time_s = None;
        self.restart_filter = true;
    }

    /// Updates with one set of readings. Non-finite readings are ignored (the previous
    /// estimate stays) and `None` is returned.
    pub fn update(&mut self, m: &Measurements) -> Option<Estimate> {
        if !m.is_finite() || m.static_pressure_pa <= 0.0 {
            return None;
        }
        let dt = match self.last_time_s {
            Some(t) if m.time_s > t => m.time_s - t,
            Some(_) => return self.last,
            None => 0.0,
        };
        self.last_time_s = Some(m.time_s);
        // NaN ages are not usable either.
        let gnss_used = m.gnss_fix_age_s <= self.gnss_timeout_s;
        let baro_altitude_m = balloon_physics::atmosphere::Atmosphere::standard()
            .altitude_for_pressure_m(m.static_pressure_pa);
        if std::mem::take(&mut self.restart_filter) {
            self.x = if gnss_used {
                [m.gps_altitude_m, -m.gps_velocity_down_mps]
            } else {
                [baro_altitude_m + self.baro_offset_m.unwrap_or(0.0), 0.0]
            };
            self.p = INITIAL_COVARIANCE;
        }
        let offset_sigma_m = if gnss_used {
            self.gnss_lost_at_m = None;
            self.kalman(dt, m);
            if let Some(h) = m.gps_horizontal.filter(HorizontalFix::is_plausible) {
                self.horizontal = Some(h);
            }
            let seen = m.gps_altitude_m - baro_altitude_m;
            let k = (dt / BARO_OFFSET_TIME_S).min(1.0);
            let offset = self.baro_offset_m.get_or_insert(seen);
            *offset += k * (seen - *offset);
            0.0
        } else {
            let lost_at = *self.gnss_lost_at_m.get_or_insert(self.x[0]);
            self.predict(dt);
            let r = BARO_ALTITUDE_SIGMA_M * BARO_ALTITUDE_SIGMA_M;
            self.scalar_update(0, baro_altitude_m + self.baro_offset_m.unwrap_or(0.0), r);
            BARO_OFFSET_SIGMA_M + BARO_OFFSET_DRIFT * (self.x[0] - lost_at).abs()
        };

        let v = &self.params;
        // Flow meter integration (no deflation below empty).
        self.air_kg = (self.air_kg + m.blower_flow_kgs * dt).max(0.0);
        let full = m.dp_pa > FULL_DP_THRESHOLD_PA;
        let p_in = m.static_pressure_pa + m.dp_pa.max(0.0);
        let helium_volume_m3 =
            v.helium_mass_kg * v.helium_gas_constant_jkgk * m.helium_temperature_k / p_in;
        if full && dt > 0.0 {
            let v_air = (v.volume_m3 - helium_volume_m3).max(0.0);
            let gas_law_air_kg = p_in * v_air / (R_AIR_JKGK * m.air_temperature_k);
            let k = (dt / AIR_MASS_CORRECTION_TIME_S).min(1.0);
            self.air_kg += k * (gas_law_air_kg - self.air_kg);
        }
        let ballonet_volume_m3 = if full {
            (v.volume_m3 - helium_volume_m3).max(0.0)
        } else {
            self.air_kg * R_AIR_JKGK * m.air_temperature_k / p_in
        };
        let rho = m.static_pressure_pa / (R_AIR_JKGK * m.ambient_temperature_k);
        let heaviness_kg = v.helium_mass_kg + self.air_kg + v.fixed_mass_kg()
            - rho * (helium_volume_m3 + ballonet_volume_m3);
        let est = Estimate {
            time_s: m.time_s,
            altitude_m: self.x[0],
            vertical_speed_mps: self.x[1],
            full,
            dp_pa: m.dp_pa,
            ambient_pressure_pa: m.static_pressure_pa,
            ambient_temperature_k: m.ambient_temperature_k,
            ambient_density_kgm3: rho,
            helium_temperature_k: m.helium_temperature_k,
            air_temperature_k: m.air_temperature_k,
            helium_volume_m3,
            ballonet_volume_m3,
            ballonet_air_kg: self.air_kg,
            heaviness_kg,
            baro_altitude_m,
            gnss_used,
            altitude_sigma_m: (self.p[0][0].max(0.0) + offset_sigma_m * offset_sigma_m).sqrt(),
            horizontal: self.horizontal,
        };
        self.last = Some(est);
        Some(est)
    }

    fn kalman(&mut self, dt: f64, m: &Measurements) {
        self.predict(dt);
        // Update with altitude, then vertical speed (independent scalar measurements).
        let r_h = self.gps_altitude_sigma_m.powi(2).max(1e-6);
        self.scalar_update(0, m.gps_altitude_m, r_h);
        let r_v = self.gps_velocity_sigma_mps.powi(2).max(1e-8);
        self.scalar_update(1, -m.gps_velocity_down_mps, r_v);
    }

    /// The constant-velocity prediction over `dt` s.
    fn predict(&mut self, dt: f64) {
        if dt > 0.0 {
            let [h, w] = self.x;
            self.x = [h + w * dt, w];
            let p = self.p;
            let q = self.accel_sigma_mps2 * self.accel_sigma_mps2;
            let p00 = p[0][0] + dt * (p[0][1] + p[1][0]) + dt * dt * p[1][1] + q * dt.powi(3) / 3.0;
            let p01 = p[0][1] + dt * p[1][1] + q * dt * dt / 2.0;
            let p11 = p[1][1] + q * dt;
            self.p = [[p00, p01], [p01, p11]];
        }
    }

    fn scalar_update(&mut self, i: usize, z: f64, r: f64) {
        let s = self.p[i][i] + r;
        let k = [self.p[0][i] / s, self.p[1][i] / s];
        let y = z - self.x[i];
        self.x[0] += k[0] * y;
        self.x[1] += k[1] * y;
        let p = self.p;
        let row_i = p[i];
        for (a, row) in self.p.iter_mut().enumerate() {
            for (b, cell) in row.iter_mut().enumerate() {
                *cell = p[a][b] - k[a] * row_i[b];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_readings_are_ignored() {
        let mut est = Estimator::new(VehicleParams::default());
        let m = Measurements {
            time_s: 0.0,
            static_pressure_pa: f64::NAN,
            dp_pa: 0.0,
            helium_temperature_k: 288.0,
            air_temperature_k: 288.0,
            ambient_temperature_k: 288.0,
            gps_altitude_m: 10.0,
            gps_velocity_down_mps: 0.0,
            blower_flow_kgs: 0.0,
            gnss_fix_age_s: 0.0,
            gps_horizontal: None,
        };
        assert!(est.update(&m).is_none());
        assert!(est.estimate().is_none());
    }

    #[test]
    fn a_restarted_session_restarts_the_filter_and_keeps_the_air() {
        let mut est = Estimator::new(VehicleParams::default());
        let at = |time_s: f64, altitude_m: f64| Measurements {
            time_s,
            static_pressure_pa: 90_000.0,
            dp_pa: 0.0,
            helium_temperature_k: 288.0,
            air_temperature_k: 288.0,
            ambient_temperature_k: 288.0,
            gps_altitude_m: altitude_m,
            gps_velocity_down_mps: -2.0,
            blower_flow_kgs: 0.01,
            gnss_fix_age_s: 0.0,
            gps_horizontal: None,
        };
        for k in 0..100 {
            est.update(&at(f64::from(k), 1_000.0));
        }
        let air_kg = est.estimate().unwrap().ballonet_air_kg;
        // The new session's clock is behind the old one: without the restart it is ignored.
        est.restart_session();
        let e = est.update(&at(0.0, 15_000.0)).unwrap();
        assert_eq!(e.time_s, 0.0);
        assert!((e.altitude_m - 15_000.0).abs() < 1.0, "{}", e.altitude_m);
        assert!((e.vertical_speed_mps - 2.0).abs() < 0.1);
        assert_eq!(e.ballonet_air_kg, air_kg, "no time passed, the air is kept");
        let e = est.update(&at(1.0, 15_002.0)).unwrap();
        assert_eq!(e.time_s, 1.0);
    }

    /// A vehicle climbing at 2 m/s from 15 km; its barometer reads the standard atmosphere
    /// 120 m too low (an off-standard day) and its GNSS is lost from t = 600 s on.
    fn climbing(time_s: f64, gnss: bool) -> Measurements {
        let atm = balloon_physics::atmosphere::Atmosphere::standard();
        let h = 15_000.0 + 2.0 * time_s;
        Measurements {
            time_s,
            static_pressure_pa: atm.at(h - 120.0).pressure_pa,
            dp_pa: 100.0,
            helium_temperature_k: 220.0,
            air_temperature_k: 220.0,
            ambient_temperature_k: 220.0,
            // The receiver holds its last fix while it has none.
            gps_altitude_m: if gnss { h } else { 15_000.0 + 2.0 * 600.0 },
            gps_velocity_down_mps: -2.0,
            blower_flow_kgs: 0.0,
            gnss_fix_age_s: if gnss { 0.0 } else { time_s - 600.0 },
            gps_horizontal: None,
        }
    }

    #[test]
    fn without_gnss_the_barometer_with_its_learnt_offset_carries_the_altitude() {
        let mut est = Estimator::new(VehicleParams::default());
        for k in 0..6_000 {
            let e = est.update(&climbing(f64::from(k) * 0.1, true)).unwrap();
            assert!(e.gnss_used);
        }
        let sigma_gnss = est.estimate().unwrap().altitude_sigma_m;
        assert!(sigma_gnss < 3.0, "{sigma_gnss}");
        let mut sigmas = Vec::new();
        for k in 6_000..12_000 {
            let t = f64::from(k) * 0.1;
            let e = est.update(&climbing(t, false)).unwrap();
            // Within the 2 s timeout the held fix is still used.
            assert_eq!(e.gnss_used, t <= 602.0, "t = {t}");
            if !e.gnss_used {
                let truth = 15_000.0 + 2.0 * t;
                assert!(
                    (e.altitude_m - truth).abs() < 10.0,
                    "t = {t}: {} vs {truth}",
                    e.altitude_m
                );
                if t > 660.0 {
                    let w = e.vertical_speed_mps;
                    assert!((w - 2.0).abs() < 0.2, "t = {t}: {w}");
                }
                sigmas.push(e.altitude_sigma_m);
            }
        }
        // 5 m at the loss, plus 5 % of the 1200 m climbed since.
        assert!(
            sigmas[0] > BARO_OFFSET_SIGMA_M && sigmas[0] < 6.0,
            "{}",
            sigmas[0]
        );
        let last = *sigmas.last().unwrap();
        assert!((60.0..70.0).contains(&last), "{last}");
        assert!(
            sigmas.windows(2).all(|w| w[1] >= w[0] - 1e-6),
            "grows with the climb"
        );
        // The fix returns: GNSS again, the uncertainty back to the filter's.
        let e = est.update(&climbing(1_200.0, true)).unwrap();
        assert!(e.gnss_used);
        assert!(e.altitude_sigma_m < 5.0, "{}", e.altitude_sigma_m);
    }

    #[test]
    fn an_infinite_or_nan_fix_age_is_no_gnss() {
        let mut est = Estimator::new(VehicleParams::default());
        let mut m = climbing(0.0, true);
        m.gnss_fix_age_s = f64::INFINITY;
        assert!(!est.update(&m).unwrap().gnss_used);
        m.time_s = 0.1;
        m.gnss_fix_age_s = f64::NAN;
        assert!(!est.update(&m).unwrap().gnss_used);
    }
}
