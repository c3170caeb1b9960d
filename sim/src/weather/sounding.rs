//! A radiosonde sounding in the University of Wyoming TEXT:LIST layout: one vertical
//! profile, constant in time and space.
//!
//! ## The layout
//! ```text
//! 72572 SLC Salt Lake City Observations at 12Z 21 Oct 2018
//! -----------------------------------------------------------------------------
//!    PRES   HGHT   TEMP   DWPT   RELH   MIXR   DRCT   SKNT   THTA   THTE   THTV
//!     hPa     m      C      C      %    g/kg    deg   knot     K      K      K
//! -----------------------------------------------------------------------------
//!  1000.0    146
//!   876.0   1289   11.0    2.0     54   5.07    130      4  295.1  310.2  296.0
//! ```
//! Eleven right-aligned columns of seven characters; a blank cell is missing (the levels
//! below the station have a height only). The table ends at the first line that is not a
//! row (the station information block). Read here: PRES (hPa), HGHT (geopotential metres,
//! converted to geometric altitude), TEMP (deg C), DRCT (deg, where the wind blows from)
//! and SKNT (knots). Humidity is not used: the air is dry air.
//!
//! ## Between and beyond the levels
//! Temperature and the wind components are linear in altitude between levels, the
//! logarithm of pressure too (exact for an isothermal layer, within 0.1 % of the
//! hydrostatic pressure for the layers of a real sounding). Levels with a missing
//! temperature are left out of the thermodynamic profile, levels with a missing wind out of
//! the wind profile. Beyond the lowest or highest level: the end level's temperature and
//! wind are held and the pressure follows the hydrostatic equation of that isothermal
//! layer; such samples are flagged [`Sample::outside`](super::Sample).

use nalgebra::Vector3;

use super::{Sample, ambient_from, wind_from_direction};
use crate::atmosphere::{Atmosphere, EARTH_RADIUS_M, G0_MPS2, R_AIR_JKGK};

/// Metres per second in one knot (exact: 1852 m per hour).
pub const MPS_PER_KNOT: f64 = 1852.0 / 3600.0;
/// Width of one column of the table, characters.
const COLUMN_WIDTH: usize = 7;
/// Columns read: PRES, HGHT, TEMP, DRCT, SKNT (indices into the eleven).
const PRES: usize = 0;
const HGHT: usize = 1;
const TEMP: usize = 2;
const DRCT: usize = 6;
const SKNT: usize = 7;

/// The profile: levels of thermodynamics and of wind, each by increasing altitude.
#[derive(Debug, Clone, PartialEq)]
pub struct Sounding {
    /// Station line (the first non-empty line before the table), for messages.
    pub station: String,
    /// (geometric altitude m, ln(pressure Pa), temperature K).
    thermo: Vec<[f64; 3]>,
    /// (geometric altitude m, north m/s, east m/s).
    wind: Vec<[f64; 3]>,
}

/// True if the text carries the TEXT:LIST column header.
pub fn looks_like_sounding(text: &str) -> bool {
    text.lines().any(is_header)
}

fn is_header(line: &str) -> bool {
    let words: Vec<&str> = line.split_whitespace().collect();
    words.len() >= 8 && words[..3] == ["PRES", "HGHT", "TEMP"] && words[6..8] == ["DRCT", "SKNT"]
}

/// The cell `i` of a row: None if blank or off the end of the line, Err if not a number.
fn cell(line: &str, i: usize) -> Result<Option<f64>, String> {
    let Some(s) = line.get(i * COLUMN_WIDTH..((i + 1) * COLUMN_WIDTH).min(line.len())) else {
        return Ok(None);
    };
    let s = s.trim();
    if s.is_empty() {
        return Ok(None);
    }
    s.parse::<f64>()
        .map(Some)
        .map_err(|_| format!("`{s}` is not a number"))
}

fn in_range(name: &str, line_no: usize, v: f64, lo: f64, hi: f64) -> Result<f64, String> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(format!(
            "line {line_no}: {name} = {v} is out of range: allowed [{lo}, {hi}]"
        ))
    }
}

/// Geometric altitude (m) of a geopotential height (m): the inverse of
/// [`Atmosphere::geopotential_m`].
pub fn geometric_m(geopotential_m: f64) -> f64 {
    EARTH_RADIUS_M * geopotential_m / (EARTH_RADIUS_M - geopotential_m)
}

/// Linear interpolation in a table of rows sorted by column 0; `None` outside.
fn interpolate(rows: &[[f64; 3]], z: f64) -> Option<(f64, f64)> {
    let i = rows.partition_point(|r| r[0] <= z);
    if i == 0 || i == rows.len() {
        return None;
    }
    let (a, b) = (rows[i - 1], rows[i]);
    let f = (z - a[0]) / (b[0] - a[0]);
    Some((a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2])))
}

impl Sounding {
    /// Parses the TEXT:LIST table. Errors name the line and the field.
    pub fn parse(text: &str) -> Result<Self, String> {
        let lines: Vec<&str> = text.lines().collect();
        let header = lines
            .iter()
            .position(|l| is_header(l))
            .ok_or("no `PRES HGHT TEMP ... DRCT SKNT` column header")?;
        let station = lines[..header]
            .iter()
            .map(|l| l.trim())
            .find(|l| !l.is_empty() && !l.starts_with('-'))
            .unwrap_or("")
            .to_string();
        let mut thermo = Vec::new();
        let mut wind = Vec::new();
        let mut started = false;
        for (k, line) in lines.iter().enumerate().skip(header + 1) {
            let line_no = k + 1;
            let t = line.trim();
            if !started && (t.is_empty() || t.starts_with('-') || t.starts_with("hPa")) {
                continue;
            }
            // The table ends at the first line that is not a row of numbers.
            let Ok(Some(pres_hpa)) = cell(line, PRES) else {
                if started {
                    break;
                }
                return Err(format!("line {line_no}: expected a row, found `{t}`"));
            };
            started = true;
            let field = |i: usize, name: &str| {
                cell(line, i).map_err(|e| format!("line {line_no}: {name}: {e}"))
            };
            let pres_hpa = in_range("PRES (hPa)", line_no, pres_hpa, 0.01, 1100.0)?;
            let Some(hght) = field(HGHT, "HGHT")? else {
                continue;
            };
            let hght = in_range("HGHT (m)", line_no, hght, -1000.0, 80_000.0)?;
            let z = geometric_m(hght);
            if let Some(temp_c) = field(TEMP, "TEMP")? {
                let temp_c = in_range("TEMP (C)", line_no, temp_c, -150.0, 80.0)?;
                thermo.push([z, (pres_hpa * 100.0).ln(), temp_c + 273.15]);
            }
            if let (Some(d), Some(s)) = (field(DRCT, "DRCT")?, field(SKNT, "SKNT")?) {
                let d = in_range("DRCT (deg)", line_no, d, 0.0, 360.0)?;
                let s = in_range("SKNT (knot)", line_no, s, 0.0, 400.0)?;
                let w = wind_from_direction(d, s * MPS_PER_KNOT);
                wind.push([z, w.x, w.y]);
            }
        }
        if thermo.len() < 2 {
            return Err(format!(
                "needs at least 2 levels with pressure, height and temperature, found {}",
                thermo.len()
            ));
        }
        if wind.is_empty() {
            return Err("no level with a wind (DRCT and SKNT)".into());
        }
        for rows in [&thermo, &wind] {
            if rows.windows(2).any(|w| w[1][0] <= w[0][0]) {
                return Err("heights (HGHT) must increase strictly from row to row".into());
            }
        }
        if thermo.windows(2).any(|w| w[1][1] >= w[0][1]) {
            return Err("pressures (PRES) must decrease strictly with height".into());
        }
        Ok(Self {
            station,
            thermo,
            wind,
        })
    }

    /// Lowest and highest altitude of the thermodynamic levels, m.
    pub fn altitude_range_m(&self) -> (f64, f64) {
        (self.thermo[0][0], self.thermo[self.thermo.len() - 1][0])
    }

    pub fn describe(&self) -> String {
        let (lo, hi) = self.altitude_range_m();
        format!(
            "sounding `{}`: {} levels, {lo:.0} to {hi:.0} m",
            self.station,
            self.thermo.len()
        )
    }

    /// The air at a geometric altitude (m).
    pub fn sample(&self, altitude_m: f64) -> Sample {
        let (lo, hi) = self.altitude_range_m();
        let (p, t, outside) = match interpolate(&self.thermo, altitude_m) {
            Some((ln_p, t)) => (ln_p.exp(), t, false),
            None if altitude_m == hi => (
                self.thermo[self.thermo.len() - 1][1].exp(),
                self.thermo[self.thermo.len() - 1][2],
                false,
            ),
            None => {
                let end = if altitude_m < lo {
                    self.thermo[0]
                } else {
                    self.thermo[self.thermo.len() - 1]
                };
                // Isothermal hydrostatic layer from the end level (geopotential difference).
                let dh =
                    Atmosphere::geopotential_m(altitude_m) - Atmosphere::geopotential_m(end[0]);
                let p = end[1].exp() * (-G0_MPS2 * dh / (R_AIR_JKGK * end[2])).exp();
                (p, end[2], true)
            }
        };
        let (n, e) = interpolate(&self.wind, altitude_m).unwrap_or_else(|| {
            let end = if altitude_m < self.wind[0][0] {
                self.wind[0]
            } else {
                self.wind[self.wind.len() - 1]
            };
            (end[1], end[2])
        });
        Sample {
            ambient: ambient_from(p, t, altitude_m),
            wind_ned_mps: Vector3::new(n, e, 0.0),
            outside,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows of a real sounding's layout (the Salt Lake City example of the format: levels
    /// below the station with a height only, then full rows), then the station block.
    const SLC: &str = "
72572 SLC Salt Lake City Observations at 12Z 21 Oct 2018

-----------------------------------------------------------------------------
   PRES   HGHT   TEMP   DWPT   RELH   MIXR   DRCT   SKNT   THTA   THTE   THTV
    hPa     m      C      C      %    g/kg    deg   knot     K      K      K 
-----------------------------------------------------------------------------
 1000.0    146                                                               
  925.0    821                                                               
  876.0   1289   11.0    2.0     54   5.07    130      4  295.1  310.2  296.0
  867.0   1375   15.0    1.0     39   4.77    135      6  300.1  314.7  301.0
  850.0   1541   15.4   -0.6     33   4.33    145     10  302.3  315.7  303.1
  828.0   1762   13.4   -0.6     38   4.44    160     13  302.4  316.2  303.2
  700.0   3130    3.0  -15.0     26   1.40    270     20  306.0  310.6  306.2

Station information and sounding indices
                         Station identifier: SLC
";

    #[test]
    fn reads_the_real_layout() {
        let s = Sounding::parse(SLC).unwrap();
        assert!(s.station.starts_with("72572 SLC"), "{}", s.station);
        assert_eq!(s.thermo.len(), 5);
        assert_eq!(s.wind.len(), 5);
        // At the 850 hPa level: its pressure, temperature and a 10 kt wind from 145 deg.
        let z = geometric_m(1541.0);
        let a = s.sample(z);
        assert!((a.ambient.pressure_pa - 85_000.0).abs() < 1e-6, "{a:?}");
        assert!((a.ambient.temperature_k - 288.55).abs() < 1e-9);
        let w = wind_from_direction(145.0, 10.0 * MPS_PER_KNOT);
        assert!((a.wind_ned_mps - w).norm() < 1e-9);
        assert!(!a.outside);
    }

    #[test]
    fn interpolates_between_levels() {
        let s = Sounding::parse(SLC).unwrap();
        let (z1, z2) = (geometric_m(1762.0), geometric_m(3130.0));
        let a = s.sample(0.5 * (z1 + z2));
        assert!((a.ambient.temperature_k - (0.5 * (13.4 + 3.0) + 273.15)).abs() < 1e-9);
        // ln p halfway: the geometric mean of the two pressures.
        let p = (82_800.0f64 * 70_000.0).sqrt();
        assert!(
            (a.ambient.pressure_pa - p).abs() < 1e-6,
            "{}",
            a.ambient.pressure_pa
        );
        let rho = a.ambient.pressure_pa / (R_AIR_JKGK * a.ambient.temperature_k);
        assert!((a.ambient.density_kgm3 - rho).abs() < 1e-12);
    }

    #[test]
    fn above_the_top_is_flagged_isothermal_and_hydrostatic() {
        let s = Sounding::parse(SLC).unwrap();
        let top = geometric_m(3130.0);
        let a = s.sample(top + 1000.0);
        assert!(a.outside);
        assert!((a.ambient.temperature_k - 276.15).abs() < 1e-9);
        assert!(a.ambient.pressure_pa < 70_000.0 && a.ambient.pressure_pa > 60_000.0);
        assert!(!s.sample(top).outside);
    }

    #[test]
    fn bad_cell_names_line_and_column() {
        let bad = SLC.replace("  850.0   1541   15.4", "  850.0   1541   1x.4");
        let err = Sounding::parse(&bad).unwrap_err();
        assert!(err.contains("line 12") && err.contains("TEMP"), "{err}");
    }

    #[test]
    fn truncated_table_is_an_error() {
        let cut: String = SLC.lines().take(9).collect::<Vec<_>>().join("\n");
        let err = Sounding::parse(&cut).unwrap_err();
        assert!(err.contains("at least 2 levels"), "{err}");
    }

    #[test]
    fn heights_out_of_order_are_an_error() {
        let bad = SLC.replace("  700.0   3130", "  700.0   1000");
        assert!(Sounding::parse(&bad).is_err());
    }
}
