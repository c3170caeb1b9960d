//! [`Summary`]: the figures of one run that fit on a line of a results table, written as
//! pretty `summary.json`, and [`target_summaries`], the pure measurement of how each
//! commanded altitude was reached and held.
//!
//! NaN means "not measured" here as in the time series: serde_json writes it as `null`,
//! and reading a `null` back into an `f64` field gives NaN again, so a summary of a run
//! without, say, a pod model still parses.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use serde::{Deserialize, Deserializer, Serialize};

use super::{ReportError, TimeSeries};

/// Reads `null` (how serde_json writes a non-finite `f64`) back as NaN.
fn nan_if_null<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(deserializer)?.unwrap_or(f64::NAN))
}

/// The end-of-run summary, `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The mission ran to its end (as opposed to a timeout, an abort or a burst).
    pub completed: bool,
    /// The envelope burst (superpressure above the structural limit).
    pub burst: bool,
    /// Simulated time covered by the run, s.
    #[serde(deserialize_with = "nan_if_null")]
    pub sim_time_s: f64,
    /// Wall-clock time the run took, s.
    #[serde(deserialize_with = "nan_if_null")]
    pub wall_time_s: f64,
    /// Largest envelope pressure difference (inside minus ambient), Pa: in process, over
    /// every model step; otherwise over the recorded samples.
    #[serde(deserialize_with = "nan_if_null")]
    pub max_dp_pa: f64,
    /// Smallest envelope pressure difference from 600 s after the first target was reached
    /// on (the flight at float; `in_process::MIN_DP_SETTLE_S`), Pa; NaN when no target was
    /// reached. (`#[serde(default)]`: summaries
    /// written before it read as NaN.)
    #[serde(deserialize_with = "nan_if_null", default = "nan")]
    pub min_dp_pa: f64,
    /// Largest blower mass flow into the ballonet, kg/s.
    #[serde(deserialize_with = "nan_if_null")]
    pub max_blower_flow_kgs: f64,
    /// Electrical energy the blower took over the run, kWh (the last `blower_energy_kwh`);
    /// NaN without a power model. (`default`: older summaries read as NaN.)
    #[serde(deserialize_with = "nan_if_null", default = "nan")]
    pub blower_energy_kwh: f64,
    /// Lowest battery state of charge of the run, [0, 1] (`battery_soc`); NaN without one.
    #[serde(deserialize_with = "nan_if_null", default = "nan")]
    pub min_battery_soc: f64,
    /// Largest vertical speed magnitude, up or down, m/s.
    #[serde(deserialize_with = "nan_if_null")]
    pub max_vertical_speed_ms: f64,
    /// Largest tension of the cable between balloon and pod, N.
    #[serde(deserialize_with = "nan_if_null")]
    pub max_cable_tension_n: f64,
    /// Largest tilt of the pod from the vertical, deg (see [`Summary::record_maxima`]).
    #[serde(deserialize_with = "nan_if_null")]
    pub max_pod_angle_deg: f64,
    /// Name of the altitude controller that flew the run.
    pub controller: String,
    /// Name of the mission (file stem or title).
    pub mission: String,
    /// One entry per constant-target segment, in time order.
    pub targets: Vec<TargetSummary>,
    /// Notable events in time order, as text (`"t=1234 s: burst"`).
    pub events: Vec<String>,
    /// Further figures a particular experiment wants in the table.
    pub extra: serde_json::Map<String, serde_json::Value>,
}

impl Default for Summary {
    /// Not completed, no burst, every figure NaN (not measured), everything else empty.
    fn default() -> Self {
        Self {
            completed: false,
            burst: false,
            sim_time_s: f64::NAN,
            wall_time_s: f64::NAN,
            max_dp_pa: f64::NAN,
            min_dp_pa: f64::NAN,
            max_blower_flow_kgs: f64::NAN,
            blower_energy_kwh: f64::NAN,
            min_battery_soc: f64::NAN,
            max_vertical_speed_ms: f64::NAN,
            max_cable_tension_n: f64::NAN,
            max_pod_angle_deg: f64::NAN,
            controller: String::new(),
            mission: String::new(),
            targets: Vec::new(),
            events: Vec::new(),
            extra: serde_json::Map::new(),
        }
    }
}

/// Largest finite value, NaN if there is none.
fn nan() -> f64 {
    f64::NAN
}

fn finite_max(values: impl IntoIterator<Item = f64>) -> f64 {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(f64::NAN, f64::max)
}

impl Summary {
    /// Sets `min_dp_pa`: the smallest finite `dp_pa` at or after `from_s` (`time_s`).
    pub fn record_min_dp_from(&mut self, series: &TimeSeries, from_s: f64) {
        if let (Some(t), Some(dp)) = (series.column("time_s"), series.column("dp_pa")) {
            self.min_dp_pa = t
                .iter()
                .zip(dp)
                .filter(|(t, d)| **t >= from_s && d.is_finite())
                .map(|(_, d)| *d)
                .fold(f64::NAN, f64::min);
        }
    }

    /// Sets the `max_*` figures from the columns of `series` that exist; a figure whose
    /// column is missing (or all NaN) is left as it is.
    ///
    /// | figure | from |
    /// | --- | --- |
    /// | `max_dp_pa` | max of `dp_pa` (signed: the superpressure that matters for burst) |
    /// | `max_blower_flow_kgs` | max of `blower_flow_kgs` |
    /// | `max_vertical_speed_ms` | max of \|`vd_mps`\| |
    /// | `max_cable_tension_n` | max of `cable_tension_n` |
    /// | `max_pod_angle_deg` | max tilt from vertical, `acos(cos θ cos φ)` of `pod_theta_deg` and `pod_phi_deg` (one of them alone: its magnitude) |
    /// | `blower_energy_kwh` | the last finite `blower_energy_kwh` (a running total) |
    /// | `min_battery_soc` | min of `battery_soc` |
    pub fn record_maxima(&mut self, series: &TimeSeries) {
        let set = |field: &mut f64, value: f64| {
            if !value.is_nan() {
                *field = value;
            }
        };
        if let Some(dp) = series.column("dp_pa") {
            set(&mut self.max_dp_pa, finite_max(dp.iter().copied()));
        }
        if let Some(flow) = series.column("blower_flow_kgs") {
            set(
                &mut self.max_blower_flow_kgs,
                finite_max(flow.iter().copied()),
            );
        }
        if let Some(vd) = series.column("vd_mps") {
            set(
                &mut self.max_vertical_speed_ms,
                finite_max(vd.iter().map(|v| v.abs())),
            );
        }
        if let Some(tension) = series.column("cable_tension_n") {
            set(
                &mut self.max_cable_tension_n,
                finite_max(tension.iter().copied()),
            );
        }
        let tilt = match (series.column("pod_theta_deg"), series.column("pod_phi_deg")) {
            (Some(theta), Some(phi)) => finite_max(theta.iter().zip(phi).map(|(t, p)| {
                let cos_tilt = t.to_radians().cos() * p.to_radians().cos();
                cos_tilt.clamp(-1.0, 1.0).acos().to_degrees()
            })),
            (Some(one), None) | (None, Some(one)) => finite_max(one.iter().map(|v| v.abs())),
            (None, None) => f64::NAN,
        };
        set(&mut self.max_pod_angle_deg, tilt);
        if let Some(e) = series.column("blower_energy_kwh") {
            let last = e.iter().rev().find(|v| v.is_finite()).copied();
            set(&mut self.blower_energy_kwh, last.unwrap_or(f64::NAN));
        }
        if let Some(soc) = series.column("battery_soc") {
            let min = soc
                .iter()
                .filter(|v| v.is_finite())
                .fold(f64::NAN, |a, b| a.min(*b));
            set(&mut self.min_battery_soc, min);
        }
    }

    /// Writes the summary as pretty JSON (two-space indent, trailing newline) to `path`.
    pub fn write_json(&self, path: impl AsRef<Path>) -> Result<(), ReportError> {
        let path = path.as_ref();
        let io_err = |source| ReportError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = File::create(path).map_err(io_err)?;
        let mut out = BufWriter::new(file);
        serde_json::to_writer_pretty(&mut out, self).map_err(|source| ReportError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        out.write_all(b"\n").map_err(io_err)?;
        out.flush().map_err(io_err)
    }
}

/// How one commanded altitude was reached and held: one segment of constant target.
///
/// Measured by [`target_summaries`]; see there for the exact definitions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetSummary {
    /// The commanded altitude, m.
    #[serde(deserialize_with = "nan_if_null")]
    pub altitude_m: f64,
    /// Time of the first sample with this target, s.
    #[serde(deserialize_with = "nan_if_null")]
    pub commanded_at_s: f64,
    /// Time the altitude first came within the acceptance band, s; `None` (`null`) if it
    /// never did before the target changed or the run ended.
    pub reached_at_s: Option<f64>,
    /// Largest excursion beyond the target in the direction of travel, m, >= 0.
    #[serde(deserialize_with = "nan_if_null")]
    pub overshoot_m: f64,
    /// Root-mean-square altitude error over the hold window (the last
    /// [`TargetCriteria::hold_fraction`] of the time between reaching and the segment's
    /// last sample), m; `None` (`null`) if the target was never reached.
    pub hold_error_m: Option<f64>,
}

/// Parameters of [`target_summaries`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetCriteria {
    /// Half-width of the band around the target that counts as reached, m, >= 0.
    pub acceptance_band_m: f64,
    /// Fraction of the time from reaching to the end of the segment, counted back from
    /// the end, over which the hold error is taken; in (0, 1].
    pub hold_fraction: f64,
}

impl Default for TargetCriteria {
    /// 50 m band: well above altimeter noise (metres) and well below the steps of an
    /// altitude mission (hundreds of metres and more). Hold fraction 0.5: the second half
    /// of the time on target, so the settling after an overshoot does not count as hold
    /// error.
    fn default() -> Self {
        Self {
            acceptance_band_m: 50.0,
            hold_fraction: 0.5,
        }
    }
}

impl TargetCriteria {
    fn validate(&self) -> Result<(), ReportError> {
        if !(self.acceptance_band_m.is_finite() && self.acceptance_band_m >= 0.0) {
            return Err(ReportError::InvalidParameter {
                field: "acceptance_band_m",
                value: self.acceptance_band_m,
                allowed: "[0, inf)",
            });
        }
        if !(self.hold_fraction > 0.0 && self.hold_fraction <= 1.0) {
            return Err(ReportError::InvalidParameter {
                field: "hold_fraction",
                value: self.hold_fraction,
                allowed: "(0, 1]",
            });
        }
        Ok(())
    }
}

/// Measures each segment of constant target altitude.
///
/// Inputs are three columns of equal length: sample time `time_s`, commanded altitude
/// `target_m` and flown altitude `altitude_m`. Definitions, with error
/// `e = altitude - target`:
///
/// - **Segment**: a maximal run of consecutive samples whose target is finite and equal
///   (exactly: targets are commanded values, not measurements). Samples with a NaN target
///   (no altitude command) belong to no segment. Samples with a NaN time or altitude are
///   skipped inside a segment.
/// - **commanded_at_s**: time of the segment's first sample with a finite time.
/// - **Direction of travel**: the sign of `-e` at the segment's first valid sample (up if
///   it started below the target); none if it started exactly on it.
/// - **reached_at_s**: the first time `|e| <= acceptance_band_m`, with `e` interpolated
///   linearly between samples, so that a 1 Hz record does not round the time up to the
///   next sample, and so that a fast crossing that jumps over the band between two
///   samples still counts as reached (at the interpolated entry into the band). If the
///   first sample is already in the band, it is that sample's time.
/// - **overshoot_m**: `max(0, max(direction * e))` over the segment: how far the altitude
///   went beyond the target on the far side from where it started (only possible after
///   crossing it). 0 without a direction of travel.
/// - **hold_error_m** (RMS): `sqrt(mean(e^2))` over the samples at or after
///   `reached + (1 - hold_fraction) * (last - reached)`, `last` being the segment's last
///   valid sample time; `None` if never reached.
///
/// A segment that ends when the record ends is summarised like any other.
pub fn target_summaries(
    time_s: &[f64],
    target_m: &[f64],
    altitude_m: &[f64],
    criteria: &TargetCriteria,
) -> Result<Vec<TargetSummary>, ReportError> {
    criteria.validate()?;
    if time_s.len() != target_m.len() || time_s.len() != altitude_m.len() {
        return Err(ReportError::LengthMismatch {
            what: format!(
                "time {}, target {}, altitude {}",
                time_s.len(),
                target_m.len(),
                altitude_m.len()
            ),
        });
    }
    let mut summaries = Vec::new();
    let mut start = 0;
    while start < target_m.len() {
        let target = target_m[start];
        if !target.is_finite() {
            start += 1;
            continue;
        }
        let end = target_m[start..]
            .iter()
            .position(|&t| t != target)
            .map_or(target_m.len(), |n| start + n);
        summaries.push(summarise_segment(
            target,
            &time_s[start..end],
            &altitude_m[start..end],
            criteria,
        ));
        start = end;
    }
    Ok(summaries)
}

/// [`target_summaries`] over the `time_s`, `target_altitude_m` and `altitude_m` columns of
/// a series.
pub fn target_summaries_of(
    series: &TimeSeries,
    criteria: &TargetCriteria,
) -> Result<Vec<TargetSummary>, ReportError> {
    target_summaries(
        series.require("time_s")?,
        series.require("target_altitude_m")?,
        series.require("altitude_m")?,
        criteria,
    )
}

fn summarise_segment(
    target: f64,
    time_s: &[f64],
    altitude_m: &[f64],
    criteria: &TargetCriteria,
) -> TargetSummary {
    let band = criteria.acceptance_band_m;
    let commanded_at_s = time_s
        .iter()
        .copied()
        .find(|t| t.is_finite())
        .unwrap_or(f64::NAN);
    // (time, error) of the usable samples.
    let samples: Vec<(f64, f64)> = time_s
        .iter()
        .zip(altitude_m)
        .filter(|(t, h)| t.is_finite() && h.is_finite())
        .map(|(&t, &h)| (t, h - target))
        .collect();

    let direction = samples
        .first()
        .map_or(0.0, |&(_, e)| if e == 0.0 { 0.0 } else { -e.signum() });
    let overshoot_m = if direction == 0.0 {
        0.0
    } else {
        samples
            .iter()
            .map(|&(_, e)| direction * e)
            .fold(0.0, f64::max)
    };

    let reached_at_s = match samples.first() {
        None => None,
        Some(&(t0, e0)) if e0.abs() <= band => Some(t0),
        Some(_) => samples.windows(2).find_map(|pair| {
            let ((tp, ep), (tk, ek)) = (pair[0], pair[1]);
            // `ep` is outside the band here: every earlier pair was checked.
            let entered = ek.abs() <= band || ek.signum() != ep.signum();
            entered.then(|| {
                let edge = band.copysign(ep);
                tp + (ep - edge) / (ep - ek) * (tk - tp)
            })
        }),
    };

    let hold_error_m = reached_at_s.and_then(|reached| {
        let last = samples.last().map_or(reached, |&(t, _)| t);
        let from = reached + (1.0 - criteria.hold_fraction) * (last - reached);
        let (sum_sq, n) = samples
            .iter()
            .filter(|&&(t, _)| t >= from)
            .fold((0.0, 0_usize), |(s, n), &(_, e)| (s + e * e, n + 1));
        (n > 0).then(|| (sum_sq / n as f64).sqrt())
    });

    TargetSummary {
        altitude_m: target,
        commanded_at_s,
        reached_at_s,
        overshoot_m,
        hold_error_m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TOL: f64 = 1e-9;

    fn times(n: usize) -> Vec<f64> {
        (0..n).map(|i| i as f64).collect()
    }

    /// Climbs 18,000 -> 19,000 m at 10 m/s from t = 0, overshoots to 19,030 m at t = 103,
    /// comes back to 19,000 m at t = 106 and holds it +-5 m (alternating) until t = 299.
    fn step_with_overshoot() -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let t = times(300);
        let target = vec![19_000.0; 300];
        let altitude = t
            .iter()
            .map(|&t| match t {
                t if t <= 100.0 => 18_000.0 + 10.0 * t,
                t if t <= 103.0 => 19_000.0 + 10.0 * (t - 100.0),
                t if t <= 106.0 => 19_030.0 - 10.0 * (t - 103.0),
                t => 19_000.0 + if (t as i64) % 2 == 0 { 5.0 } else { -5.0 },
            })
            .collect();
        (t, target, altitude)
    }

    #[test]
    fn step_with_known_overshoot() {
        let (t, target, altitude) = step_with_overshoot();
        let s = target_summaries(&t, &target, &altitude, &TargetCriteria::default()).unwrap();
        assert_eq!(s.len(), 1);
        let s = &s[0];
        assert_eq!(s.altitude_m, 19_000.0);
        assert_eq!(s.commanded_at_s, 0.0);
        // 18,950 m (band edge) is reached exactly at the sample t = 95.
        assert!((s.reached_at_s.unwrap() - 95.0).abs() < TOL, "{s:?}");
        assert!((s.overshoot_m - 30.0).abs() < TOL, "{s:?}");
        // Hold window: t >= 95 + 0.5 * (299 - 95) = 197, all +-5 m.
        assert!((s.hold_error_m.unwrap() - 5.0).abs() < TOL, "{s:?}");
    }

    #[test]
    fn reached_time_is_interpolated_between_samples() {
        // 10 m/s climb, band 55 m: the band edge 18,945 m is passed at t = 94.5.
        let (t, target, altitude) = step_with_overshoot();
        let criteria = TargetCriteria {
            acceptance_band_m: 55.0,
            ..TargetCriteria::default()
        };
        let s = target_summaries(&t, &target, &altitude, &criteria).unwrap();
        assert!((s[0].reached_at_s.unwrap() - 94.5).abs() < TOL, "{s:?}");
    }

    #[test]
    fn never_reached_has_null_reach_and_hold_and_no_overshoot() {
        let t = times(100);
        let target = vec![20_000.0; 100];
        let altitude: Vec<f64> = t.iter().map(|&t| 19_000.0 + (5.0 * t).min(400.0)).collect();
        let s = target_summaries(&t, &target, &altitude, &TargetCriteria::default()).unwrap();
        assert_eq!(s.len(), 1);
        assert_eq!(s[0].reached_at_s, None);
        assert_eq!(s[0].hold_error_m, None);
        assert_eq!(s[0].overshoot_m, 0.0);
        let json = serde_json::to_value(&s[0]).unwrap();
        assert!(json["reached_at_s"].is_null());
        assert!(json["hold_error_m"].is_null());
    }

    #[test]
    fn descent_overshoot_is_below_the_target_and_segments_split_on_change() {
        // Up to 1,000 m (no overshoot), then down to 500 m undershooting to 480 m.
        let t = times(200);
        let target: Vec<f64> = t
            .iter()
            .map(|&t| if t < 100.0 { 1_000.0 } else { 500.0 })
            .collect();
        let altitude: Vec<f64> = t
            .iter()
            .map(|&t| match t {
                t if t < 50.0 => 20.0 * t,
                t if t < 100.0 => 1_000.0,
                t if t < 120.0 => 1_000.0 - 26.0 * (t - 100.0),
                _ => 500.0,
            })
            .collect();
        let s = target_summaries(&t, &target, &altitude, &TargetCriteria::default()).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].overshoot_m, 0.0);
        assert!((s[0].reached_at_s.unwrap() - 47.5).abs() < TOL, "{s:?}");
        assert_eq!(s[0].hold_error_m, Some(0.0));
        assert_eq!(s[1].altitude_m, 500.0);
        assert_eq!(s[1].commanded_at_s, 100.0);
        // Lowest point: 1,000 - 26 * 19 = 506 at t = 119, then 500: no undershoot yet.
        assert_eq!(s[1].overshoot_m, 0.0);

        let mut altitude = altitude;
        altitude[125] = 480.0;
        let s = target_summaries(&t, &target, &altitude, &TargetCriteria::default()).unwrap();
        assert!((s[1].overshoot_m - 20.0).abs() < TOL, "{s:?}");
    }

    #[test]
    fn a_crossing_that_jumps_over_the_band_counts_as_reached() {
        let t = times(10);
        let target = vec![100.0; 10];
        let altitude: Vec<f64> = t
            .iter()
            .map(|&t| if t <= 5.0 { 90.0 } else { 110.0 })
            .collect();
        let criteria = TargetCriteria {
            acceptance_band_m: 1.0,
            hold_fraction: 1.0,
        };
        let s = target_summaries(&t, &target, &altitude, &criteria).unwrap();
        // e goes -10 -> +10 between t = 5 and 6; it enters the band (e = -1) at 5.45.
        assert!((s[0].reached_at_s.unwrap() - 5.45).abs() < TOL, "{s:?}");
        assert_eq!(s[0].overshoot_m, 10.0);
        assert_eq!(s[0].hold_error_m, Some(10.0));
    }

    #[test]
    fn starting_in_the_band_is_reached_at_once_and_nan_is_skipped() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
        let target = [f64::NAN, 300.0, 300.0, 300.0, f64::NAN, 300.0];
        let altitude = [0.0, 310.0, f64::NAN, 290.0, 0.0, 300.0];
        let s = target_summaries(&t, &target, &altitude, &TargetCriteria::default()).unwrap();
        // NaN targets split the record into two segments of target 300.
        assert_eq!(s.len(), 2);
        assert_eq!(s[0].commanded_at_s, 1.0);
        assert_eq!(s[0].reached_at_s, Some(1.0));
        // Started above: direction down, 290 is 10 m beyond.
        assert_eq!(s[0].overshoot_m, 10.0);
        // Window from 1 + 0.5 * (3 - 1) = 2: only the sample at t = 3 (t = 2 is NaN).
        assert_eq!(s[0].hold_error_m, Some(10.0));
        assert_eq!(s[1].commanded_at_s, 5.0);
        assert_eq!(s[1].overshoot_m, 0.0);
        assert_eq!(s[1].hold_error_m, Some(0.0));
    }

    #[test]
    fn bad_inputs_are_rejected_with_their_name() {
        let ok = TargetCriteria::default();
        assert!(matches!(
            target_summaries(&[0.0], &[1.0, 2.0], &[0.0], &ok),
            Err(ReportError::LengthMismatch { .. })
        ));
        for (band, fraction, field) in [
            (-1.0, 0.5, "acceptance_band_m"),
            (f64::NAN, 0.5, "acceptance_band_m"),
            (1.0, 0.0, "hold_fraction"),
            (1.0, 1.5, "hold_fraction"),
        ] {
            let criteria = TargetCriteria {
                acceptance_band_m: band,
                hold_fraction: fraction,
            };
            match target_summaries(&[], &[], &[], &criteria) {
                Err(ReportError::InvalidParameter { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{other:?}"),
            }
        }
    }

    #[test]
    fn summary_round_trips_with_nan_as_null() {
        let mut summary = Summary {
            completed: true,
            controller: "pid".into(),
            ..Summary::default()
        };
        summary.extra.insert("seed".into(), 7.into());
        let text = serde_json::to_string_pretty(&summary).unwrap();
        assert!(text.contains("\"max_dp_pa\": null"), "{text}");
        let back: Summary = serde_json::from_str(&text).unwrap();
        assert!(back.max_dp_pa.is_nan());
        assert!(back.completed);
        assert_eq!(back.extra["seed"], 7);
    }

    #[test]
    fn maxima_come_from_the_columns_that_exist() {
        let mut ts = TimeSeries::new();
        ts.add_column("dp", "pa").unwrap();
        ts.add_column("vd", "mps").unwrap();
        ts.add_column("pod_theta", "deg").unwrap();
        ts.add_column("pod_phi", "deg").unwrap();
        ts.push_row(&[100.0, -3.0, 30.0, 0.0]).unwrap();
        ts.push_row(&[f64::NAN, 2.0, 20.0, 20.0]).unwrap();
        ts.push_row(&[250.0, f64::NAN, 0.0, 10.0]).unwrap();
        let mut summary = Summary::default();
        summary.record_maxima(&ts);
        assert_eq!(summary.max_dp_pa, 250.0);
        assert_eq!(summary.max_vertical_speed_ms, 3.0);
        // acos(cos 20 cos 20) = 28.024..., less than 30 from the first row.
        assert!((summary.max_pod_angle_deg - 30.0).abs() < 1e-9);
        assert!(summary.max_cable_tension_n.is_nan());
        assert!(summary.max_blower_flow_kgs.is_nan());
    }

    #[test]
    fn min_dp_counts_only_the_rows_from_the_given_time_on() {
        let mut ts = TimeSeries::new();
        ts.add_column("time", "s").unwrap();
        ts.add_column("dp", "pa").unwrap();
        for (t, dp) in [
            (0.0, 0.0),
            (10.0, 5.0),
            (20.0, 180.0),
            (30.0, f64::NAN),
            (40.0, 150.0),
        ] {
            ts.push_row(&[t, dp]).unwrap();
        }
        let mut summary = Summary::default();
        assert!(summary.min_dp_pa.is_nan());
        summary.record_min_dp_from(&ts, 20.0);
        assert_eq!(summary.min_dp_pa, 150.0);
        summary.record_min_dp_from(&ts, 0.0);
        assert_eq!(summary.min_dp_pa, 0.0);
        summary.record_min_dp_from(&ts, 50.0);
        assert!(summary.min_dp_pa.is_nan());
    }

    #[test]
    fn blower_energy_is_the_last_running_total_and_the_battery_its_lowest_charge() {
        let mut ts = TimeSeries::new();
        ts.add_column("time", "s").unwrap();
        ts.add_column("battery", "soc").unwrap();
        ts.add_column("blower_energy", "kwh").unwrap();
        for row in [
            [0.0, 1.0, 0.0],
            [1.0, 0.7, 0.2],
            [2.0, 0.4, 0.5],
            [3.0, 0.6, 0.6],
            [4.0, f64::NAN, f64::NAN],
        ] {
            ts.push_row(&row).unwrap();
        }
        let mut summary = Summary::default();
        summary.record_maxima(&ts);
        assert_eq!(summary.min_battery_soc, 0.4);
        assert_eq!(summary.blower_energy_kwh, 0.6);
        // Without the columns: not measured.
        let mut bare = TimeSeries::new();
        bare.add_column("time", "s").unwrap();
        let mut summary = Summary::default();
        summary.record_maxima(&bare);
        assert!(summary.min_battery_soc.is_nan() && summary.blower_energy_kwh.is_nan());
    }
}
