//! Reading a GFS-style GRIB2 file into a [`ForecastField`], with the `grib` crate (pure
//! Rust; simple packing 5.0 and complex packing with spatial differencing 5.3, which GFS
//! uses, among others).
//!
//! What is read: discipline 0 messages on isobaric surfaces (type 100) of temperature
//! (category 0, number 0, K), u and v wind (2/2 and 2/3, m/s) and geopotential height
//! (3/5, gpm), on one regular latitude/longitude grid, at one reference time and any
//! number of forecast times. Other messages are skipped. Every (forecast time, level)
//! must carry all four variables: a missing one is an error naming it, never a default.
//! A truncated or corrupt file, a missing value (a bitmap hole) and a grid that changes
//! between messages are errors too.

use std::collections::{BTreeMap, BTreeSet};

use grib::{Code, Grib2SubmessageDecoder, LatLons, codetables::grib2::Table4_4};

use super::field::{ForecastField, Plane};

/// Latitudes and longitudes are keyed in micro-degrees (the crate gives f32 degrees).
fn micro_deg(x: f32) -> i64 {
    (f64::from(x) * 1e6).round() as i64
}

/// Which of the four variables a message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Var {
    T,
    U,
    V,
    Gh,
}

impl Var {
    fn of(discipline: u8, category: u8, number: u8) -> Option<Self> {
        match (discipline, category, number) {
            (0, 0, 0) => Some(Var::T),
            (0, 2, 2) => Some(Var::U),
            (0, 2, 3) => Some(Var::V),
            (0, 3, 5) => Some(Var::Gh),
            _ => None,
        }
    }
    fn name(self) -> &'static str {
        match self {
            Var::T => "TMP",
            Var::U => "UGRD",
            Var::V => "VGRD",
            Var::Gh => "HGT",
        }
    }
}

/// Seconds in one forecast-time unit (Code Table 4.4), or None for units that are not a
/// fixed length.
fn unit_s(unit: &Code<Table4_4, u8>) -> Option<f64> {
    match unit {
        Code::Name(Table4_4::Second) => Some(1.0),
        Code::Name(Table4_4::Minute) => Some(60.0),
        Code::Name(Table4_4::Hour) => Some(3600.0),
        Code::Name(Table4_4::ThreeHours) => Some(3.0 * 3600.0),
        Code::Name(Table4_4::SixHours) => Some(6.0 * 3600.0),
        Code::Name(Table4_4::TwelveHours) => Some(12.0 * 3600.0),
        Code::Name(Table4_4::Day) => Some(86_400.0),
        _ => None,
    }
}

/// Checks the message framing: each message starts with `GRIB` edition 2, its length
/// (section 0) stays inside the file and it ends with `7777`, and the messages fill the
/// file. (The crate stops quietly at a cut-off last message; a truncated download must be
/// an error, not a shorter forecast.)
pub fn check_framing(bytes: &[u8]) -> Result<usize, String> {
    let mut at = 0;
    let mut n = 0;
    while at < bytes.len() {
        n += 1;
        let head = bytes
            .get(at..at + 16)
            .ok_or_else(|| format!("message {n} at byte {at}: truncated inside its header"))?;
        if &head[..4] != b"GRIB" || head[7] != 2 {
            return Err(format!(
                "message {n} at byte {at}: not a GRIB edition 2 message (corrupt, or bytes between messages)"
            ));
        }
        let len = u64::from_be_bytes([
            head[8], head[9], head[10], head[11], head[12], head[13], head[14], head[15],
        ]);
        let end = usize::try_from(len).ok().and_then(|l| at.checked_add(l));
        match end {
            Some(end) if len >= 20 && end <= bytes.len() => {
                if &bytes[end - 4..end] != b"7777" {
                    return Err(format!(
                        "message {n} at byte {at}: does not end with `7777` where its length says (corrupt)"
                    ));
                }
                at = end;
            }
            _ => {
                return Err(format!(
                    "message {n} at byte {at}: length {len} runs past the end of the file ({} bytes): truncated",
                    bytes.len()
                ));
            }
        }
    }
    Ok(n)
}

/// Reads the field; errors are sentences for [`super::WeatherError::Grib`].
pub fn read_field(bytes: &[u8]) -> Result<ForecastField, String> {
    check_framing(bytes)?;
    let grib2 = grib::from_bytes(bytes)
        .map_err(|e| format!("cannot be read (truncated or corrupt?): {e}"))?;
    // (time s key, level Pa key, var) -> values on the grid order.
    let mut values: BTreeMap<(i64, i64, Var), Vec<f64>> = BTreeMap::new();
    let mut grid: Option<Vec<(i64, i64)>> = None;
    let mut reference: Option<String> = None;
    for (index, sub) in grib2.iter() {
        let at = format!("message {}", index.0 + 1);
        let discipline = sub.indicator().discipline;
        let prod = sub.prod_def();
        let (Some(cat), Some(num)) = (prod.parameter_category(), prod.parameter_number()) else {
            continue;
        };
        let Some(var) = Var::of(discipline, cat, num) else {
            continue;
        };
        let Some((surface, _)) = prod.fixed_surfaces() else {
            continue;
        };
        if surface.surface_type != 100 {
            continue;
        }
        let level_pa = surface.value();
        if !level_pa.is_finite() || level_pa <= 0.0 {
            return Err(format!(
                "{at}: isobaric level {level_pa} Pa is not a pressure"
            ));
        }
        let ft = prod
            .forecast_time()
            .ok_or_else(|| format!("{at}: no forecast time"))?;
        let time_s = unit_s(&ft.unit)
            .ok_or_else(|| format!("{at}: forecast-time unit {:?} is not supported", ft.unit))?
            * f64::from(ft.value);
        let r = sub.identification().ref_time_unchecked();
        let ref_time = format!(
            "{:04}-{:02}-{:02}T{:02}:{:02}:{:02}Z",
            r.year, r.month, r.day, r.hour, r.minute, r.second
        );
        match &reference {
            None => reference = Some(ref_time),
            Some(first) if *first != ref_time => {
                return Err(format!(
                    "{at}: reference time {ref_time} differs from the first message's {first} (one forecast run per file)"
                ));
            }
            _ => {}
        }
        let points: Vec<(i64, i64)> = sub
            .latlons()
            .map_err(|e| format!("{at}: grid not supported (a regular lat/lon grid is): {e}"))?
            .map(|(la, lo)| (micro_deg(la), micro_deg(lo)))
            .collect();
        match &grid {
            None => grid = Some(points),
            Some(g) if *g != points => {
                return Err(format!("{at}: its grid differs from the first message's"));
            }
            _ => {}
        }
        let decoded: Vec<f64> = Grib2SubmessageDecoder::from(sub)
            .and_then(|d| d.dispatch().map(|it| it.map(f64::from).collect()))
            .map_err(|e| {
                format!(
                    "{at} ({} at {} hPa): cannot be decoded: {e}",
                    var.name(),
                    level_pa / 100.0
                )
            })?;
        let key = (
            (time_s * 1000.0).round() as i64,
            (level_pa * 1000.0).round() as i64,
            var,
        );
        if values.insert(key, decoded).is_some() {
            return Err(format!(
                "{at}: a second {} at {} hPa, +{} h",
                var.name(),
                level_pa / 100.0,
                time_s / 3600.0
            ));
        }
    }
    let grid = grid.ok_or(
        "no temperature, wind or geopotential height on isobaric levels (TMP, UGRD, VGRD, HGT)",
    )?;
    // Axes and the position of every message value on the lat-major grid.
    let lats: BTreeSet<i64> = grid.iter().map(|p| p.0).collect();
    let lons: BTreeSet<i64> = grid.iter().map(|p| p.1).collect();
    let (lats, lons): (Vec<i64>, Vec<i64>) =
        (lats.into_iter().collect(), lons.into_iter().collect());
    if lats.len() * lons.len() != grid.len() {
        return Err("the grid is not a regular latitude/longitude grid".into());
    }
    let slot: Vec<usize> = grid
        .iter()
        .map(|(la, lo)| {
            let i = lats.binary_search(la).unwrap_or(0);
            let j = lons.binary_search(lo).unwrap_or(0);
            i * lons.len() + j
        })
        .collect();
    let times: BTreeSet<i64> = values.keys().map(|k| k.0).collect();
    let levels: BTreeSet<i64> = values.keys().map(|k| k.1).collect();
    let mut planes = Vec::new();
    for &t in &times {
        for &l in levels.iter().rev() {
            let mut get = |var: Var| -> Result<Vec<f64>, String> {
                let v = values.remove(&(t, l, var)).ok_or_else(|| {
                    format!(
                        "missing {} at {} hPa, +{} h (every level and time needs TMP, UGRD, VGRD and HGT)",
                        var.name(),
                        l as f64 / 1e5,
                        t as f64 / 3.6e6
                    )
                })?;
                if v.len() != slot.len() {
                    return Err(format!(
                        "{} at {} hPa: {} values for {} grid points",
                        var.name(),
                        l as f64 / 1e5,
                        v.len(),
                        slot.len()
                    ));
                }
                let mut out = vec![f64::NAN; v.len()];
                for (x, &s) in v.iter().zip(&slot) {
                    out[s] = *x;
                }
                Ok(out)
            };
            planes.push(Plane {
                t_k: get(Var::T)?,
                u_mps: get(Var::U)?,
                v_mps: get(Var::V)?,
                gh_m: get(Var::Gh)?,
            });
        }
    }
    let field = ForecastField {
        reference_time: reference.unwrap_or_default(),
        lats_deg: lats.iter().map(|x| *x as f64 * 1e-6).collect(),
        lons_deg: lons.iter().map(|x| *x as f64 * 1e-6).collect(),
        levels_pa: levels.iter().rev().map(|x| *x as f64 * 1e-3).collect(),
        times_s: times.iter().map(|x| *x as f64 * 1e-3).collect(),
        planes,
    };
    field.validate()?;
    Ok(field)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn not_grib_is_an_error() {
        let err = read_field(b"GRIB\0\0\0\x02garbage").unwrap_err();
        assert!(err.contains("truncated"), "{err}");
        let mut m = b"GRIB\0\0\0\x02".to_vec();
        m.extend_from_slice(&24u64.to_be_bytes());
        m.extend_from_slice(b"xxxx7776");
        let err = read_field(&m).unwrap_err();
        assert!(err.contains("7777"), "{err}");
    }
}
