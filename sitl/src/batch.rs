//! Dispersed batches: many in-process flights of one mission, each on a seeded variation
//! of the vehicle and its sky ([`vary`]), and what they leave on disk: one row per run in
//! `batch.csv` ([`write_csv`]) and `batch.parquet` ([`table`]), histograms of the maximum
//! dp and of each target's arrival time ([`write_histograms`]) and the batch report
//! ([`report`]). `balloon-sitl --in-process --batch N` is the command; the figures of
//! `docs/control.md` come from it.
//!
//! # Layout
//! - this file: the variation of a run, its row ([`BatchRow`], [`run_one`]), the CSV and
//!   the histograms.
//! - [`run`]: flying a batch on a thread pool (`--jobs`), writing a batch directory, and
//!   merging shard directories (`balloon-sitl merge`).
//! - [`shard`]: `--shard I/C` (0-based), the seed of run `k` ([`shard::seed_of`]), the
//!   manifest `batch.json` and the merge's checks.
//! - [`table`]: `batch.parquet`, the rows as an Apache Parquet table.
//! - [`report`]: `batch_report.json` / `.md`: quantiles per metric, exceedances per limit
//!   with their exact upper bounds ([`stats`]).
//!
//! Each row says, per target, whether it was reached and when, and for a target that was
//! not: whether the autopilot reported it out of reach (with the altitude it held and
//! why), and whether the physics allowed it ([`Physics`], from the equilibrium dp at the
//! target with the superheats the run ended with).
//!
//! Known limitations: the physics classification uses the superheats at the end of the
//! run (the vehicle stalled near the target); a run stopped by `--max-time` while still
//! creeping towards a target below the ceiling shows `not_reached` without a report.

use std::io::Write;
use std::path::{Path, PathBuf};

use balloon_flight::mission::MissionItem;
use balloon_physics::vehicle::VehicleDescription;
use balloon_sim::config::Config;
use rand::{Rng, SeedableRng};

use crate::in_process::{Run, RunOptions, run_in_process_believing};
use crate::report::ReportError;

pub mod report;
pub mod run;
pub mod shard;
pub mod stats;
pub mod table;

/// Targets per row in `batch.csv` (the event profile has three).
pub const MAX_TARGETS: usize = 3;

/// One variation: the simulated truth and what the autopilot is told.
#[derive(Debug, Clone)]
pub struct Dispersion {
    pub truth: Config,
    pub believed: VehicleDescription,
}

/// One seeded variation of `base`. Dispersed (uniform): wind x0.5-1.5 with seeded
/// turbulence; absorptivity and the convection coefficient x0.7-1.3 each (the constant
/// sun's `absorptivity` / `external_coefficient_wm2k`, the radiation balance's
/// `film_solar_absorptivity` / `external_convection_scale`, by the same factors); atmosphere
/// temperature offset +-5 K; dp transducer noise 0.5-1.0 Pa and offset +-2 Pa (within the
/// specification the autopilot's ceiling budget assumes: 1 Pa, 2 Pa); static pressure
/// offset +-20 Pa; blower rate x0.9-1.1 and lag 1-3 s; launch fill (ballonet air)
/// x0.8-1.2. The autopilot is told the nominal blower and launch fill.
///
/// With a weather file (`--weather`) the wind scale and the temperature offset act on the
/// built-in table and day only, which the file replaces; the file's winds get instead a
/// seeded, spatially and temporally correlated forecast error of 2 m/s per component
/// (`balloon_sim::weather::perturbation`, seeded with the run's seed), so that a batch
/// gives a spread of tracks and arrival times.
pub fn vary(base: &Config, seed: u64) -> Dispersion {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let believed = base.vehicle();
    let mut cfg = base.clone();
    let wind_scale: f64 = rng.random_range(0.5..1.5);
    for row in &mut cfg.wind.profile {
        row[1] *= wind_scale;
        row[2] *= wind_scale;
    }
    cfg.wind.turbulence.enabled = true;
    cfg.wind.turbulence.seed = seed;
    // One draw each for both thermal models (each reads only its own keys): the constant
    // sun's rows are what they were before the radiation balance came in.
    let absorptivity_scale: f64 = rng.random_range(0.7..1.3);
    cfg.thermal.absorptivity *= absorptivity_scale;
    cfg.thermal.radiation.film_solar_absorptivity *= absorptivity_scale;
    let convection_scale: f64 = rng.random_range(0.7..1.3);
    cfg.thermal.external_coefficient_wm2k *= convection_scale;
    cfg.thermal.radiation.external_convection_scale *= convection_scale;
    cfg.sensors.seed = seed.wrapping_mul(31).wrapping_add(7);
    cfg.atmosphere =
        balloon_sim::atmosphere::Atmosphere::non_standard(rng.random_range(-5.0..5.0), 1.0);
    // Draws added after the original four keep those four as they were for a seed.
    cfg.sensors.dp_noise_pa = rng.random_range(0.5..1.0);
    cfg.sensors.dp_bias_pa = rng.random_range(-2.0..2.0);
    cfg.sensors.static_pressure_bias_pa = rng.random_range(-20.0..20.0);
    cfg.blower.max_flow_kgs *= rng.random_range(0.9..1.1);
    cfg.blower.time_constant_s = rng.random_range(1.0..3.0);
    cfg.gas.initial_ballonet_air_kg *= rng.random_range(0.8..1.2);
    if cfg.weather.data.is_some() {
        // No draw from `rng`: the runs without a weather file stay as they were.
        cfg.weather.perturbation = balloon_sim::weather::perturbation::PerturbationConfig {
            sigma_mps: balloon_sim::weather::perturbation::BATCH_SIGMA_MPS,
            seed: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(13),
            ..Default::default()
        };
    }
    Dispersion {
        truth: cfg,
        believed,
    }
}

/// Whether the physics allows holding a target: the dp of a full, neutral envelope there
/// with the run's final superheats, against the working ceiling and the envelope limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Physics {
    /// Neutral there below the working ceiling: the cascade can hold it.
    UnderCeiling,
    /// Neutral there between the ceiling and the limit: only a smaller margin would.
    AboveCeiling,
    /// Neutral there only above the envelope limit: no controller can.
    BeyondLimit,
}

impl Physics {
    pub fn name(self) -> &'static str {
        match self {
            Self::UnderCeiling => "under_ceiling",
            Self::AboveCeiling => "above_ceiling",
            Self::BeyondLimit => "beyond_limit",
        }
    }

    /// The class of a [`Physics::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        [Self::UnderCeiling, Self::AboveCeiling, Self::BeyondLimit]
            .into_iter()
            .find(|p| p.name() == name)
    }
}

/// What became of one target.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetOutcome {
    pub altitude_m: f64,
    pub reached_at_s: Option<f64>,
    /// The autopilot's out-of-reach report (the text after "out of reach"), if any.
    pub report: Option<String>,
    /// Closest altitude to the target while it was commanded, m: the lowest on the way
    /// down (the lowest altitude held, for a target out of reach), the highest on the way
    /// up.
    pub closest_m: f64,
    /// Neutral dp at the target with the final superheats, Pa.
    pub neutral_dp_pa: f64,
    pub physics: Physics,
    /// RMS altitude error over the hold window, m (`TargetSummary::hold_error_m`); `None`
    /// if the target was never reached.
    pub hold_error_m: Option<f64>,
}

impl TargetOutcome {
    /// `reached`, `out_of_reach` (reported) or `not_reached` (no report).
    pub fn status(&self) -> &'static str {
        match (self.reached_at_s, &self.report) {
            (Some(_), _) => "reached",
            (None, Some(_)) => "out_of_reach",
            (None, None) => "not_reached",
        }
    }
}

/// One row of `batch.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchRow {
    pub run: usize,
    pub seed: u64,
    pub completed: bool,
    pub burst: bool,
    pub sim_time_s: f64,
    pub max_dp_pa: f64,
    pub max_blower_flow_kgs: f64,
    pub max_vertical_speed_ms: f64,
    pub max_overshoot_m: f64,
    pub dp_bias_pa: f64,
    pub helium_superheat_k: f64,
    /// Smallest truth dp from 600 s after the first target was reached, Pa
    /// (`summary.json` `min_dp_pa`); NaN when no target was reached.
    pub min_dp_pa: f64,
    /// Energy the blower took, kWh; NaN without a power model.
    pub blower_energy_kwh: f64,
    /// Lowest battery state of charge, [0, 1]; NaN without a battery.
    pub min_battery_soc: f64,
    pub targets: Vec<TargetOutcome>,
}

/// The working ceiling at rest of the default cascade for `believed`, Pa.
pub fn working_ceiling_pa(believed: &VehicleDescription) -> f64 {
    let p = balloon_flight::vehicle::VehicleParams::from_description(believed);
    let c = balloon_flight::control::cascade::CascadeConfig::default();
    c.ceiling.static_ceiling_pa(&p, c.air_time_constant_s)
}

/// Flies run `index` (seed `seed`) of a batch and measures its row.
pub fn run_one(
    base: &Config,
    items: &[MissionItem],
    name: &str,
    opts: &RunOptions,
    index: usize,
    seed: u64,
) -> Result<BatchRow, balloon_flight::autopilot::Refusal> {
    let d = vary(base, seed);
    let run = run_in_process_believing(
        &d.truth,
        &d.believed,
        items.to_vec(),
        Vec::new(),
        name,
        opts,
    )?;
    Ok(row_of(index, seed, &d, &run))
}

fn row_of(index: usize, seed: u64, d: &Dispersion, run: &Run) -> BatchRow {
    let m = &run.summary;
    let col = |h: &str| run.series.column(h).unwrap_or(&[]);
    let (time, alt) = (col("time_s"), col("altitude_m"));
    let last = |h: &str| col(h).last().copied().unwrap_or(0.0);
    let (s_he, s_air) = (last("helium_superheat_k"), last("air_superheat_k"));
    let masses = d.truth.masses();
    let ceiling = working_ceiling_pa(&d.believed);
    let limit = d.truth.envelope.design_dp_limit_pa;
    let targets = m
        .targets
        .iter()
        .enumerate()
        .map(|(k, t)| {
            let until = m
                .targets
                .get(k + 1)
                .map_or(f64::INFINITY, |n| n.commanded_at_s);
            let segment: Vec<f64> = time
                .iter()
                .zip(alt)
                .filter(|(ts, _)| **ts >= t.commanded_at_s && **ts < until)
                .map(|(_, a)| *a)
                .collect();
            let climbing = segment.first().is_some_and(|a| *a < t.altitude_m);
            let closest_m = if climbing {
                segment.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            } else {
                segment.iter().copied().fold(f64::INFINITY, f64::min)
            };
            let air = masses.neutral_air_kg(&d.truth.atmosphere, t.altitude_m);
            let neutral_dp_pa = masses.full_dp_with_superheat_pa(
                &d.truth.atmosphere,
                t.altitude_m,
                air,
                s_he,
                s_air,
            );
            let physics = if neutral_dp_pa < ceiling {
                Physics::UnderCeiling
            } else if neutral_dp_pa < limit {
                Physics::AboveCeiling
            } else {
                Physics::BeyondLimit
            };
            let key = format!("Target {:.0} m out of reach", t.altitude_m);
            let report = m.events.iter().find_map(|e| {
                e.find(&key).map(|i| {
                    e[i + key.len()..]
                        .trim_start_matches(" now")
                        .trim_start_matches([' ', ':'])
                        .to_string()
                })
            });
            TargetOutcome {
                altitude_m: t.altitude_m,
                reached_at_s: t.reached_at_s,
                report,
                closest_m,
                neutral_dp_pa,
                physics,
                hold_error_m: t.hold_error_m,
            }
        })
        .collect();
    BatchRow {
        run: index,
        seed,
        completed: m.completed,
        burst: m.burst,
        sim_time_s: m.sim_time_s,
        max_dp_pa: m.max_dp_pa,
        max_blower_flow_kgs: m.max_blower_flow_kgs,
        max_vertical_speed_ms: m.max_vertical_speed_ms,
        max_overshoot_m: m.targets.iter().map(|t| t.overshoot_m).fold(0.0, f64::max),
        dp_bias_pa: d.truth.sensors.dp_bias_pa,
        helium_superheat_k: s_he,
        min_dp_pa: m.min_dp_pa,
        blower_energy_kwh: m.blower_energy_kwh,
        min_battery_soc: m.min_battery_soc,
        targets,
    }
}

/// The header of `batch.csv`.
pub fn csv_header() -> String {
    let mut h = String::from(
        "run,seed,completed,burst,sim_time_s,max_dp_pa,max_blower_flow_kgs,\
max_vertical_speed_ms,max_overshoot_m,dp_bias_pa,final_helium_superheat_k",
    );
    for k in 1..=MAX_TARGETS {
        h.push_str(&format!(
            ",target{k}_m,target{k}_status,target{k}_reached_s,target{k}_closest_m,\
target{k}_neutral_dp_pa,target{k}_physics,target{k}_why"
        ));
    }
    // Added after the target groups, so that the columns before keep their positions.
    h.push_str(",min_dp_pa,blower_energy_kwh,min_battery_soc");
    for k in 1..=MAX_TARGETS {
        h.push_str(&format!(",target{k}_hold_rms_m"));
    }
    h
}

/// One line of `batch.csv` (the `why` text quoted).
pub fn csv_line(r: &BatchRow) -> String {
    let mut l = format!(
        "{},{},{},{},{:.1},{:.2},{:.4},{:.3},{:.1},{:.2},{:.2}",
        r.run,
        r.seed,
        r.completed,
        r.burst,
        r.sim_time_s,
        r.max_dp_pa,
        r.max_blower_flow_kgs,
        r.max_vertical_speed_ms,
        r.max_overshoot_m,
        r.dp_bias_pa,
        r.helium_superheat_k
    );
    for k in 0..MAX_TARGETS {
        match r.targets.get(k) {
            Some(t) => l.push_str(&format!(
                ",{:.0},{},{},{:.0},{:.1},{},\"{}\"",
                t.altitude_m,
                t.status(),
                t.reached_at_s.map_or(String::new(), |s| format!("{s:.0}")),
                t.closest_m,
                t.neutral_dp_pa,
                t.physics.name(),
                t.report.as_deref().unwrap_or("").replace('"', "'")
            )),
            None => l.push_str(",,not_commanded,,,,,\"\""),
        }
    }
    // NaN (no power model, no target reached) as an empty field, like the time series.
    let num = |v: f64, digits: usize| {
        if v.is_finite() {
            format!("{v:.digits$}")
        } else {
            String::new()
        }
    };
    l.push_str(&format!(
        ",{},{},{}",
        num(r.min_dp_pa, 2),
        num(r.blower_energy_kwh, 4),
        num(r.min_battery_soc, 4)
    ));
    for k in 0..MAX_TARGETS {
        let hold = r.targets.get(k).and_then(|t| t.hold_error_m);
        l.push_str(&format!(",{}", hold.map_or(String::new(), |h| num(h, 3))));
    }
    l
}

fn io_err(path: &Path, source: std::io::Error) -> ReportError {
    ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `batch.csv` into `dir`.
pub fn write_csv(dir: &Path, rows: &[BatchRow]) -> Result<PathBuf, ReportError> {
    let path = dir.join("batch.csv");
    let f = std::fs::File::create(&path).map_err(|e| io_err(&path, e))?;
    let mut f = std::io::BufWriter::new(f);
    writeln!(f, "{}", csv_header()).map_err(|e| io_err(&path, e))?;
    for r in rows {
        writeln!(f, "{}", csv_line(r)).map_err(|e| io_err(&path, e))?;
    }
    f.flush().map_err(|e| io_err(&path, e))?;
    Ok(path)
}

/// Writes `hist_max_dp.png` and `hist_arrival_target{k}.png` (k = 1..) into `dir`.
pub fn write_histograms(dir: &Path, rows: &[BatchRow]) -> Result<Vec<PathBuf>, ReportError> {
    let mut out = Vec::new();
    let dp: Vec<f64> = rows.iter().map(|r| r.max_dp_pa).collect();
    let p = dir.join("hist_max_dp.png");
    crate::report::plot::plot_histogram(
        &p,
        &format!("max truth dp, {} runs", rows.len()),
        "max dp [Pa]",
        &dp,
        40,
    )?;
    out.push(p);
    for k in 0..MAX_TARGETS {
        let Some(alt) = rows
            .iter()
            .find_map(|r| r.targets.get(k).map(|t| t.altitude_m))
        else {
            continue;
        };
        let times: Vec<f64> = rows
            .iter()
            .filter_map(|r| r.targets.get(k).and_then(|t| t.reached_at_s))
            .collect();
        let p = dir.join(format!("hist_arrival_target{}.png", k + 1));
        crate::report::plot::plot_histogram(
            &p,
            &format!(
                "target {} ({alt:.0} m): arrival, {} of {} runs",
                k + 1,
                times.len(),
                rows.len()
            ),
            "arrival time [s]",
            &times,
            40,
        )?;
        out.push(p);
    }
    Ok(out)
}
