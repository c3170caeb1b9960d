//! Weather sources: the air the simulated vehicle flies through — ambient pressure,
//! temperature, density and the horizontal wind at (latitude, longitude, altitude, time).
//!
//! ## Sources
//! - **Standard** (the default, no file): the US Standard Atmosphere 1976 with the
//!   configured non-standard day (`[atmosphere]`) and the built-in altitude wind table
//!   (`[wind]`). The model evaluates these exactly as it did before weather files existed.
//! - **Sounding** ([`sounding`]): one radiosonde profile in the University of Wyoming
//!   TEXT:LIST layout, constant in time and space.
//! - **Forecast field** ([`field`], read from GRIB2 by [`grib`]): u, v, temperature and
//!   geopotential height on isobaric levels, a latitude/longitude grid and several forecast
//!   times, interpolated in 4-D.
//!
//! A file's winds can carry a seeded, correlated forecast error ([`perturbation`],
//! `[weather.perturbation]`; what `--batch` draws per run).
//!
//! The kind of a file is recognised by its content ([`WeatherData::parse`]): GRIB2 starts
//! with the four bytes `GRIB`; a sounding has the `PRES HGHT TEMP` column header.
//!
//! ## Outside the data
//! Every source answers everywhere (the model's right-hand side cannot fail); what it does
//! outside its data is documented per source and reported by [`WeatherData::check`], which
//! the binaries call before the flight, and by [`Sample::outside`] during it, which the
//! simulator counts so that the run can warn ([`crate::sim::Simulator::weather_outside`]).
//!
//! Pure apart from [`load`], which reads the file.

pub mod field;
pub mod grib;
pub mod perturbation;
pub mod sounding;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::atmosphere::{AmbientState, Atmosphere, R_AIR_JKGK};

pub use field::ForecastField;
pub use sounding::Sounding;

/// Where the air is asked for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AirPoint {
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    /// Geometric altitude, m AMSL.
    pub altitude_m: f64,
    /// Seconds after the weather's time origin (see [`WeatherConfig::start_offset_s`]).
    pub time_s: f64,
}

/// The air at one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub ambient: AmbientState,
    /// Horizontal wind, NED m/s (the air moves this way; z = 0).
    pub wind_ned_mps: Vector3<f64>,
    /// The point was outside the data and the documented fallback answered.
    pub outside: bool,
}

/// Ambient state from pressure and temperature at an altitude (dry air, the project's one
/// gas constant; gravity by the inverse square law of [`Atmosphere::gravity_mps2`]).
pub fn ambient_from(pressure_pa: f64, temperature_k: f64, altitude_m: f64) -> AmbientState {
    AmbientState {
        temperature_k,
        pressure_pa,
        density_kgm3: pressure_pa / (R_AIR_JKGK * temperature_k),
        gravity_mps2: Atmosphere::gravity_mps2(altitude_m),
    }
}

/// Unit vector NED of a wind from meteorological direction (deg, where it blows *from*,
/// clockwise from north) and speed (m/s).
pub fn wind_from_direction(direction_from_deg: f64, speed_mps: f64) -> Vector3<f64> {
    let d = direction_from_deg.to_radians();
    Vector3::new(-speed_mps * d.cos(), -speed_mps * d.sin(), 0.0)
}

/// Errors of reading a weather file: each names the file and what is wrong.
#[derive(Debug, Error)]
pub enum WeatherError {
    #[error("cannot read weather file {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error(
        "weather file {path}: not a recognised kind (expected GRIB2, starting with `GRIB`, or a University of Wyoming TEXT:LIST sounding with the `PRES HGHT TEMP ...` header)"
    )]
    UnknownKind { path: String },
    #[error("sounding {path}: {reason}")]
    Sounding { path: String, reason: String },
    #[error("GRIB2 file {path}: {reason}")]
    Grib { path: String, reason: String },
    #[error("weather file {path} does not cover the flight: {reason}")]
    Coverage { path: String, reason: String },
}

/// Data of a weather file, once read.
#[derive(Debug, Clone, PartialEq)]
pub enum WeatherData {
    Sounding(Sounding),
    Field(ForecastField),
}

impl WeatherData {
    /// Parses a weather file's bytes, recognising the kind by content. `origin` names
    /// the file in errors.
    pub fn parse(bytes: &[u8], origin: &str) -> Result<Self, WeatherError> {
        if bytes.starts_with(b"GRIB") {
            return grib::read_field(bytes)
                .map(WeatherData::Field)
                .map_err(|reason| WeatherError::Grib {
                    path: origin.into(),
                    reason,
                });
        }
        let text = String::from_utf8_lossy(bytes);
        if sounding::looks_like_sounding(&text) {
            return Sounding::parse(&text)
                .map(WeatherData::Sounding)
                .map_err(|reason| WeatherError::Sounding {
                    path: origin.into(),
                    reason,
                });
        }
        Err(WeatherError::UnknownKind {
            path: origin.into(),
        })
    }

    /// The air at a point.
    pub fn sample(&self, p: &AirPoint) -> Sample {
        match self {
            WeatherData::Sounding(s) => s.sample(p.altitude_m),
            WeatherData::Field(f) => f.sample(p),
        }
    }

    /// What kind of source this is, for messages and the summary.
    pub fn kind(&self) -> &'static str {
        match self {
            WeatherData::Sounding(_) => "sounding",
            WeatherData::Field(_) => "grib2 forecast field",
        }
    }

    /// One line describing the data's extent.
    pub fn describe(&self) -> String {
        match self {
            WeatherData::Sounding(s) => s.describe(),
            WeatherData::Field(f) => f.describe(),
        }
    }

    /// Checks before the flight that the data covers the launch point at the start time
    /// and the altitudes up to `max_altitude_m`. A field that misses the launch point or
    /// time is an error; altitudes beyond the data are warnings (the fallback of the
    /// source answers there), returned for the caller to print.
    pub fn check(
        &self,
        launch: &AirPoint,
        max_altitude_m: f64,
        origin: &str,
    ) -> Result<Vec<String>, WeatherError> {
        let coverage = |reason: String| WeatherError::Coverage {
            path: origin.into(),
            reason,
        };
        let mut warnings = Vec::new();
        let (bottom_m, top_m) = match self {
            WeatherData::Sounding(s) => s.altitude_range_m(),
            WeatherData::Field(f) => {
                f.check_point(launch).map_err(coverage)?;
                f.altitude_range_m(launch)
            }
        };
        if launch.altitude_m < bottom_m {
            warnings.push(format!(
                "{origin}: the launch altitude {:.0} m is below the data's lowest level {bottom_m:.0} m; below it the lowest level's temperature and wind are held and the pressure is hydrostatic",
                launch.altitude_m
            ));
        }
        if max_altitude_m > top_m {
            warnings.push(format!(
                "{origin}: the vehicle can reach {max_altitude_m:.0} m, above the data's top level {top_m:.0} m; above it the top level's temperature and wind are held and the pressure is hydrostatic"
            ));
        }
        Ok(warnings)
    }
}

/// The `[weather]` section: which file, and where the flight starts in the file's time.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WeatherConfig {
    /// Weather file (a sounding or GRIB2); relative paths are relative to the config file.
    /// None: the standard atmosphere with the `[wind]` table.
    pub file: Option<PathBuf>,
    /// Time of the simulator's t = 0 in the forecast, s after the field's reference
    /// (analysis) time. Ignored by soundings (constant in time).
    pub start_offset_s: f64,
    /// Forecast error added to the file's winds (off by default).
    pub perturbation: perturbation::PerturbationConfig,
    /// The file's data, once loaded ([`WeatherConfig::load`]); not part of the TOML.
    #[serde(skip)]
    pub data: Option<Arc<WeatherData>>,
}

impl PartialEq for WeatherConfig {
    fn eq(&self, other: &Self) -> bool {
        self.file == other.file
            && self.start_offset_s == other.start_offset_s
            && self.perturbation == other.perturbation
            && match (&self.data, &other.data) {
                (None, None) => true,
                (Some(a), Some(b)) => Arc::ptr_eq(a, b) || a == b,
                _ => false,
            }
    }
}

impl WeatherConfig {
    /// Reads `file` (if set) into `data`; `base` is the directory relative paths start from.
    pub fn load(&mut self, base: Option<&Path>) -> Result<(), WeatherError> {
        let Some(file) = &self.file else {
            self.data = None;
            return Ok(());
        };
        let path = match base {
            Some(b) if file.is_relative() => b.join(file),
            _ => file.clone(),
        };
        self.data = Some(Arc::new(load(&path)?));
        self.file = Some(path);
        Ok(())
    }
}

/// Reads and parses a weather file.
pub fn load(path: &Path) -> Result<WeatherData, WeatherError> {
    let bytes = std::fs::read(path).map_err(|source| WeatherError::Read {
        path: path.display().to_string(),
        source,
    })?;
    WeatherData::parse(&bytes, &path.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wind_direction_is_where_it_blows_from() {
        // A west wind (from 270 deg) blows east.
        let w = wind_from_direction(270.0, 20.0);
        assert!(w.x.abs() < 1e-12 && (w.y - 20.0).abs() < 1e-12, "{w}");
        // A north wind blows south.
        let w = wind_from_direction(0.0, 5.0);
        assert!((w.x + 5.0).abs() < 1e-12 && w.y.abs() < 1e-12, "{w}");
    }

    #[test]
    fn unknown_content_is_an_error_naming_the_kinds() {
        let err = WeatherData::parse(b"hello", "x.txt")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("x.txt") && err.contains("GRIB2") && err.contains("PRES"),
            "{err}"
        );
    }
}
