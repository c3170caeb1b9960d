//! Simulator configuration: TOML, strict (`deny_unknown_fields`), validated once.
//!
//! Built-in defaults are the paper's Table 1 where it is consistent, with thermal
//! coefficients chosen so that the helium superheat at float is near the ~2 K the paper
//! reports (see `docs/model.md`). `sim/configs/paper.toml` holds the paper's literal values.
//! A typo in a key is an error, never silently a default: a misspelt `helium_mas_kg`
//! would otherwise fly the default fill.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::atmosphere::Atmosphere;
use crate::statics::VehicleMasses;
pub use balloon_physics::vehicle::{
    BlowerConfig, ConfigError, EnvelopeConfig, GasConfig, LaunchConfig, PodConfig,
    ReliefValveConfig, VehicleDescription, check, check_positive,
};

/// Which heat input the gases get from outside.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ThermalModel {
    /// The paper's Eq 23: `K1 A (T_amb - T_gas) + I a A`, a constant sun, no time of day
    /// (`solar_flux_wm2`, `absorptivity`, `external_coefficient_wm2k`).
    Constant,
    /// The envelope film's radiation balance ([`crate::radiation`], `[thermal.radiation]`):
    /// the sun of the simulated UTC and place, albedo, Earth and sky infrared, emission,
    /// free and forced convection outside, natural convection to the gases inside.
    Radiation,
}

/// The film's radiation balance (`[thermal.radiation]`, [`crate::radiation`]; each term with
/// its source in docs/model.md 5c).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RadiationConfig {
    /// Film absorptivity for sunlight (direct and albedo), [0, 1].
    pub film_solar_absorptivity: f64,
    /// Film infrared emissivity = infrared absorptivity (gray, Kirchhoff), [0, 1].
    pub film_ir_emissivity: f64,
    /// Film areal mass, kg/m^2 (its heat capacity with the design sphere's area).
    pub film_areal_mass_kgm2: f64,
    /// Film specific heat, J/(kg K).
    pub film_specific_heat_jkgk: f64,
    /// Ground albedo (no cloud), [0, 1].
    pub ground_albedo: f64,
    /// Cloud cover fraction below the balloon, [0, 1].
    pub cloud_fraction: f64,
    /// Cloud albedo, [0, 1].
    pub cloud_albedo: f64,
    /// Cloud deck altitude, m (the clouds emit at the ambient temperature there).
    pub cloud_altitude_m: f64,
    /// Ground temperature, K.
    pub ground_temperature_k: f64,
    /// Ground infrared emissivity, [0, 1].
    pub ground_emissivity: f64,
    /// Floor of the downwelling sky infrared `max(300 - 0.03 h, floor)`, W/m^2.
    pub sky_ir_floor_wm2: f64,
    /// Multiplies the external (film-air) convection coefficient; 0 turns it off.
    pub external_convection_scale: f64,
    /// Multiplies the internal (film-gas) convection coefficient, > 0.
    pub internal_convection_scale: f64,
}

impl Default for RadiationConfig {
    fn default() -> Self {
        Self {
            film_solar_absorptivity: 0.03,
            film_ir_emissivity: 0.8,
            film_areal_mass_kgm2: 0.05,
            film_specific_heat_jkgk: 1900.0,
            ground_albedo: 0.2,
            cloud_fraction: 0.5,
            cloud_albedo: 0.65,
            cloud_altitude_m: 3000.0,
            ground_temperature_k: 288.15,
            ground_emissivity: 0.95,
            sky_ir_floor_wm2: 20.0,
            external_convection_scale: 1.0,
            internal_convection_scale: 1.0,
        }
    }
}

/// Heat transfer (Eq 23 with corrected signs). Areas: A1 = A2 = V_gas^(2/3), A3 = V_air^(2/3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ThermalConfig {
    /// `constant` (the paper's Eq 23) or `radiation` (the film's radiation balance).
    pub model: ThermalModel,
    /// Solar irradiance, W/m^2 (paper: 1367). 0 turns the sun off.
    pub solar_flux_wm2: f64,
    /// Fraction of the irradiance on A1 absorbed by the gas (paper: 0.4; default 0.045,
    /// which gives ~2 K helium superheat with K1 = 30).
    pub absorptivity: f64,
    /// Heat transfer coefficient gas <-> ambient through the film, W/(m^2 K) (paper K1 = 30).
    pub external_coefficient_wm2k: f64,
    /// Heat transfer coefficient helium <-> ballonet air, W/(m^2 K) (paper K2 = 10); both
    /// models.
    pub internal_coefficient_wm2k: f64,
    /// The radiation model's coefficients (used when `model = "radiation"`).
    pub radiation: RadiationConfig,
}

impl Default for ThermalConfig {
    fn default() -> Self {
        Self {
            model: ThermalModel::Radiation,
            solar_flux_wm2: 1367.0,
            absorptivity: 0.045,
            external_coefficient_wm2k: 30.0,
            internal_coefficient_wm2k: 10.0,
            radiation: RadiationConfig::default(),
        }
    }
}

/// Horizontal wind: a table of (altitude m, north m/s, east m/s), linearly interpolated,
/// held constant beyond its ends; plus optional seeded turbulence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindConfig {
    pub profile: Vec<[f64; 3]>,
    pub turbulence: TurbulenceConfig,
}

impl Default for WindConfig {
    fn default() -> Self {
        // Mid-latitude (40 N) annual-mean shape: westerlies growing to a ~28 m/s jet near
        // 11-12 km, falling to a ~4 m/s minimum near 20 km (the "low wind zone" the paper
        // cites), easterly drift above. Rounded from CIRA-86 zonal means, with a weak
        // meridional component so that both pod angles are exercised.
        Self {
            profile: vec![
                [0.0, 1.0, 4.0],
                [1_000.0, 1.5, 7.0],
                [3_000.0, 2.0, 12.0],
                [6_000.0, 2.5, 19.0],
                [9_000.0, 3.0, 25.0],
                [11_500.0, 3.0, 28.0],
                [14_000.0, 2.0, 18.0],
                [17_000.0, 1.0, 9.0],
                [20_000.0, 0.5, 4.0],
                [23_000.0, 0.0, 1.0],
                [26_000.0, 0.0, -3.0],
                [32_000.0, 0.0, -8.0],
            ],
            turbulence: TurbulenceConfig::default(),
        }
    }
}

/// First-order Gauss-Markov gusts added to the profile wind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TurbulenceConfig {
    pub enabled: bool,
    /// Standard deviation of each horizontal gust component, m/s.
    pub horizontal_sigma_mps: f64,
    /// Standard deviation of the vertical gust, m/s.
    pub vertical_sigma_mps: f64,
    /// Correlation time, s.
    pub time_constant_s: f64,
    pub seed: u64,
}

impl Default for TurbulenceConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            horizontal_sigma_mps: 1.0,
            vertical_sigma_mps: 0.2,
            time_constant_s: 60.0,
            seed: 1,
        }
    }
}

/// Which equations of motion to integrate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fidelity {
    /// Balloon rigid body (6 DOF) plus pod on the cable (2 DOF): the paper's Eq 31.
    Full8Dof,
    /// Balloon as a level point mass plus the pod (the paper's Eq 33).
    PointMass,
}

/// Numerical integration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntegrationConfig {
    /// Fixed RK4 step rate, Hz.
    pub rate_hz: f64,
    pub fidelity: Fidelity,
}

impl Default for IntegrationConfig {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            fidelity: Fidelity::Full8Dof,
        }
    }
}

/// Sensor noise and bias (1-sigma white noise unless named bias). Defaults are typical of
/// flight hardware: a MEMS barometer, a differential pressure transducer, thermistors,
/// a GNSS receiver and a thermal mass-flow meter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    pub enabled: bool,
    pub seed: u64,
    pub static_pressure_noise_pa: f64,
    pub static_pressure_bias_pa: f64,
    pub dp_noise_pa: f64,
    pub dp_bias_pa: f64,
    pub temperature_noise_k: f64,
    pub gps_altitude_noise_m: f64,
    pub gps_velocity_noise_mps: f64,
    pub flow_noise_kgs: f64,
    /// Load cell between cable and balloon (cable tension), N.
    pub load_cell_noise_n: f64,
    /// Pod inclinometer (the cable angles theta and phi), deg.
    pub pod_angle_noise_deg: f64,
    /// Pod IMU accelerometer, white noise per axis, m/s^2.
    pub accel_noise_mps2: f64,
    /// Pod IMU gyro, white noise per axis, rad/s.
    pub gyro_noise_rps: f64,
    /// Pod IMU magnetometer, white noise per axis, gauss.
    pub mag_noise_gauss: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            seed: 7,
            static_pressure_noise_pa: 2.0,
            static_pressure_bias_pa: 0.0,
            dp_noise_pa: 1.0,
            dp_bias_pa: 0.0,
            temperature_noise_k: 0.2,
            gps_altitude_noise_m: 3.0,
            gps_velocity_noise_mps: 0.1,
            flow_noise_kgs: 0.003,
            load_cell_noise_n: 1.0,
            pod_angle_noise_deg: 0.1,
            // A consumer MEMS IMU at 10 Hz (MPU-9250 class): about 0.02 m/s^2, 0.001 rad/s
            // and 0.003 gauss per sample.
            accel_noise_mps2: 0.02,
            gyro_noise_rps: 0.001,
            mag_noise_gauss: 0.003,
        }
    }
}

/// Everything the simulator needs.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub envelope: EnvelopeConfig,
    pub gas: GasConfig,
    pub pod: PodConfig,
    pub blower: BlowerConfig,
    pub thermal: ThermalConfig,
    pub launch: LaunchConfig,
    pub atmosphere: Atmosphere,
    pub wind: WindConfig,
    /// A weather file instead of `[atmosphere]` and `[wind]` ([`crate::weather`]).
    pub weather: crate::weather::WeatherConfig,
    pub integration: IntegrationConfig,
    pub sensors: SensorConfig,
    /// Panels, battery, loads, blower efficiency ([`crate::power`]).
    pub power: crate::power::PowerConfig,
    /// Staged hardware faults (`[[faults]]`, [`crate::faults`]); none by default.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<crate::faults::Fault>,
}

impl Config {
    /// Parses TOML text and validates it. `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let mut cfg: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.to_string(),
            message: e.to_string(),
        })?;
        cfg.atmosphere = cfg.atmosphere.rebuilt();
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads and validates a TOML file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        let mut cfg = Self::from_toml_str(&text, &path.display().to_string())?;
        cfg.load_weather(path.parent())?;
        Ok(cfg)
    }

    /// Uses the weather file `path` (`--weather FILE`) instead of the configured one.
    pub fn set_weather_file(&mut self, path: &Path) -> Result<(), ConfigError> {
        self.weather.file = Some(path.to_path_buf());
        self.load_weather(None)
    }

    /// Before a flight: checks that the weather file (if any) covers the launch point and
    /// start time (an error if not) and returns warnings for what its fallback will answer
    /// (altitudes up to the vehicle's ceiling with an empty ballonet beyond its levels).
    pub fn check_weather(&self) -> Result<Vec<String>, ConfigError> {
        let Some(w) = &self.weather.data else {
            return Ok(Vec::new());
        };
        let origin = self
            .weather
            .file
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_default();
        let l = &self.launch;
        let launch = crate::weather::AirPoint {
            latitude_deg: l.latitude_deg,
            longitude_deg: l.longitude_deg,
            altitude_m: l.altitude_m,
            time_s: self.weather.start_offset_s,
        };
        let max_altitude_m = self.masses().max_altitude_m(&self.atmosphere);
        let mut warnings =
            w.check(&launch, max_altitude_m, &origin)
                .map_err(|e| ConfigError::Invalid {
                    field: "weather.file",
                    reason: e.to_string(),
                })?;
        warnings.extend(self.forecast_clock_warning(w, &origin));
        Ok(warnings)
    }

    /// A forecast's clock (its reference time + `weather.start_offset_s` at t = 0) and the
    /// sky's (`launch.utc` at t = 0) are separate settings; a warning when they disagree by
    /// more than a minute, so that a flight under a December forecast and a June sun is
    /// never silent.
    fn forecast_clock_warning(
        &self,
        w: &crate::weather::WeatherData,
        origin: &str,
    ) -> Option<String> {
        let crate::weather::WeatherData::Field(f) = w else {
            return None;
        };
        let reference = balloon_physics::utc::Utc::parse(&f.reference_time).ok()?;
        let forecast_t0 = reference.plus_s(self.weather.start_offset_s);
        let gap_s = self.launch.utc.unix_s() - forecast_t0.unix_s();
        (gap_s.abs() > 60.0).then(|| {
            format!(
                "{origin}: the forecast's t = 0 ({reference} + weather.start_offset_s {:.0} s = {forecast_t0}) is not launch.utc ({}), {:.2} h apart: the weather follows the forecast's clock, the sun and the UTC outputs follow launch.utc (set weather.start_offset_s = {:.0} or launch.utc = \"{forecast_t0}\" to fly them together)",
                self.weather.start_offset_s,
                self.launch.utc,
                gap_s / 3600.0,
                self.weather.start_offset_s + gap_s
            )
        })
    }

    /// Reads `weather.file` (if set); `base` is the directory of the config file.
    fn load_weather(&mut self, base: Option<&Path>) -> Result<(), ConfigError> {
        self.weather.load(base).map_err(|e| ConfigError::Invalid {
            field: "weather.file",
            reason: e.to_string(),
        })
    }

    /// Loads `path` if given, else the built-in defaults.
    pub fn load_or_default(path: Option<&Path>) -> Result<Self, ConfigError> {
        match path {
            Some(p) => Self::load(p),
            None => Ok(Self::default()),
        }
    }

    /// The vehicle sections (what the autopilot reads from the same file).
    pub fn vehicle(&self) -> VehicleDescription {
        VehicleDescription {
            envelope: self.envelope.clone(),
            gas: self.gas.clone(),
            pod: self.pod.clone(),
            blower: self.blower.clone(),
            launch: self.launch.clone(),
        }
    }

    /// What the statics need to know about this vehicle.
    pub fn masses(&self) -> VehicleMasses {
        VehicleMasses::from_description(&self.vehicle())
    }

    /// Integration step, s.
    pub fn step_s(&self) -> f64 {
        1.0 / self.integration.rate_hz
    }

    /// Checks every numeric field against its physical range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.vehicle().validate()?;
        self.power.validate()?;
        let t = &self.thermal;
        check("thermal.solar_flux_wm2", t.solar_flux_wm2, 0.0, 2000.0)?;
        check("thermal.absorptivity", t.absorptivity, 0.0, 1.0)?;
        check(
            "thermal.external_coefficient_wm2k",
            t.external_coefficient_wm2k,
            0.0,
            1000.0,
        )?;
        check(
            "thermal.internal_coefficient_wm2k",
            t.internal_coefficient_wm2k,
            0.0,
            1000.0,
        )?;
        let r = &t.radiation;
        for (name, v) in [
            (
                "thermal.radiation.film_solar_absorptivity",
                r.film_solar_absorptivity,
            ),
            ("thermal.radiation.film_ir_emissivity", r.film_ir_emissivity),
            ("thermal.radiation.ground_albedo", r.ground_albedo),
            ("thermal.radiation.cloud_fraction", r.cloud_fraction),
            ("thermal.radiation.cloud_albedo", r.cloud_albedo),
            ("thermal.radiation.ground_emissivity", r.ground_emissivity),
        ] {
            check(name, v, 0.0, 1.0)?;
        }
        check_positive(
            "thermal.radiation.film_areal_mass_kgm2",
            r.film_areal_mass_kgm2,
            10.0,
        )?;
        check_positive(
            "thermal.radiation.film_specific_heat_jkgk",
            r.film_specific_heat_jkgk,
            10_000.0,
        )?;
        check(
            "thermal.radiation.cloud_altitude_m",
            r.cloud_altitude_m,
            0.0,
            20_000.0,
        )?;
        check(
            "thermal.radiation.ground_temperature_k",
            r.ground_temperature_k,
            180.0,
            350.0,
        )?;
        check(
            "thermal.radiation.sky_ir_floor_wm2",
            r.sky_ir_floor_wm2,
            0.0,
            500.0,
        )?;
        check(
            "thermal.radiation.external_convection_scale",
            r.external_convection_scale,
            0.0,
            100.0,
        )?;
        check_positive(
            "thermal.radiation.internal_convection_scale",
            r.internal_convection_scale,
            100.0,
        )?;
        check(
            "atmosphere.temperature_offset_k",
            self.atmosphere.temperature_offset_k,
            -50.0,
            50.0,
        )?;
        check(
            "atmosphere.pressure_scale",
            self.atmosphere.pressure_scale,
            0.8,
            1.2,
        )?;
        let w = &self.wind;
        if w.profile.is_empty() {
            return Err(ConfigError::Invalid {
                field: "wind.profile",
                reason: "needs at least one [altitude_m, north_mps, east_mps] row".into(),
            });
        }
        for row in &w.profile {
            check("wind.profile altitude", row[0], -500.0, 100_000.0)?;
            check("wind.profile north_mps", row[1], -200.0, 200.0)?;
            check("wind.profile east_mps", row[2], -200.0, 200.0)?;
        }
        if w.profile.windows(2).any(|r| r[1][0] <= r[0][0]) {
            return Err(ConfigError::Invalid {
                field: "wind.profile",
                reason: "altitudes must be strictly increasing".into(),
            });
        }
        let tu = &w.turbulence;
        check(
            "wind.turbulence.horizontal_sigma_mps",
            tu.horizontal_sigma_mps,
            0.0,
            50.0,
        )?;
        check(
            "wind.turbulence.vertical_sigma_mps",
            tu.vertical_sigma_mps,
            0.0,
            20.0,
        )?;
        check_positive("wind.turbulence.time_constant_s", tu.time_constant_s, 1.0e5)?;
        let p = &self.weather.perturbation;
        check("weather.perturbation.sigma_mps", p.sigma_mps, 0.0, 20.0)?;
        check_positive(
            "weather.perturbation.horizontal_length_m",
            p.horizontal_length_m,
            1.0e7,
        )?;
        check_positive(
            "weather.perturbation.vertical_length_m",
            p.vertical_length_m,
            1.0e5,
        )?;
        check_positive("weather.perturbation.time_scale_s", p.time_scale_s, 1.0e7)?;
        check(
            "weather.start_offset_s",
            self.weather.start_offset_s,
            -1.0e8,
            1.0e8,
        )?;
        check(
            "integration.rate_hz",
            self.integration.rate_hz,
            1.0,
            10_000.0,
        )?;
        let s = &self.sensors;
        for (name, v, hi) in [
            (
                "sensors.static_pressure_noise_pa",
                s.static_pressure_noise_pa,
                1.0e3,
            ),
            ("sensors.dp_noise_pa", s.dp_noise_pa, 1.0e3),
            ("sensors.temperature_noise_k", s.temperature_noise_k, 50.0),
            (
                "sensors.gps_altitude_noise_m",
                s.gps_altitude_noise_m,
                1.0e3,
            ),
            (
                "sensors.gps_velocity_noise_mps",
                s.gps_velocity_noise_mps,
                100.0,
            ),
            ("sensors.flow_noise_kgs", s.flow_noise_kgs, 10.0),
            ("sensors.load_cell_noise_n", s.load_cell_noise_n, 1.0e3),
            ("sensors.pod_angle_noise_deg", s.pod_angle_noise_deg, 90.0),
            ("sensors.accel_noise_mps2", s.accel_noise_mps2, 10.0),
            ("sensors.gyro_noise_rps", s.gyro_noise_rps, 1.0),
            ("sensors.mag_noise_gauss", s.mag_noise_gauss, 0.5),
        ] {
            check(name, v, 0.0, hi)?;
        }
        check(
            "sensors.static_pressure_bias_pa",
            s.static_pressure_bias_pa,
            -1.0e3,
            1.0e3,
        )?;
        check("sensors.dp_bias_pa", s.dp_bias_pa, -1.0e3, 1.0e3)?;
        for f in &self.faults {
            f.validate()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        Config::default().validate().unwrap();
    }

    #[test]
    fn unknown_key_is_rejected_with_its_name() {
        let err = Config::from_toml_str("[gas]\nhelium_mas_kg = 3.0\n", "t").unwrap_err();
        assert!(err.to_string().contains("helium_mas_kg"), "{err}");
    }

    #[test]
    fn negative_mass_names_field_and_range() {
        let err = Config::from_toml_str("[pod]\nmass_kg = -1.0\n", "t").unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("pod.mass_kg") && msg.contains("(0, "), "{msg}");
    }

    #[test]
    fn nan_is_rejected() {
        let err = Config::from_toml_str("[gas]\nhelium_mass_kg = nan\n", "t").unwrap_err();
        assert!(err.to_string().contains("gas.helium_mass_kg"), "{err}");
    }

    #[test]
    fn a_launch_time_that_is_not_utc_is_refused_with_its_key() {
        let err = Config::from_toml_str("[launch]\nutc = \"2026-06-21T12:00:00+02:00\"\n", "t")
            .unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("utc") && msg.contains("must end in Z"),
            "{msg}"
        );
        let cfg = Config::from_toml_str("[launch]\nutc = \"2026-12-21T06:30:00Z\"\n", "t").unwrap();
        assert_eq!(cfg.launch.utc.to_string(), "2026-12-21T06:30:00Z");
    }

    #[test]
    fn partial_file_keeps_other_defaults() {
        let cfg = Config::from_toml_str("[blower]\nmax_flow_kgs = 0.3\n", "t").unwrap();
        assert_eq!(cfg.blower.max_flow_kgs, 0.3);
        assert_eq!(cfg.gas, GasConfig::default());
    }
}
