//! The batch report: `batch_report.json` and `batch_report.md`, from the rows and the
//! manifest alone (so a merged batch reports what the unsharded one does).
//!
//! Per metric the min / median / p95 / p99 / max over the runs that have it (quantiles
//! are order statistics, [`stats::quantile_sorted`]): the maximum truth dp, the smallest
//! dp from 600 s after the first arrival on (`summary.json` `min_dp_pa`: the climbs and
//! descents between targets are in it, and a climb that lets air out may go slack, dp 0,
//! by design), each target's arrival time and hold error, the blower energy and the
//! lowest battery state of charge. Per limit the number of runs that crossed it and the
//! exact upper 95 % bound on the per-run probability ([`stats::clopper_pearson_upper`]):
//! max dp above the working ceiling, above the design limit, burst, dp at or below 0 (as
//! the metric), each target reported out of reach and not reached.
//!
//! The bound assumes independent runs of the sampled dispersion; it says nothing about
//! what the dispersion does not sample (`docs/control.md` section 5).

use serde::Serialize;

use super::shard::Manifest;
use super::stats;
use super::{BatchRow, MAX_TARGETS};

/// The confidence of the reported upper bounds.
pub const CONFIDENCE: f64 = 0.95;

/// The spread of one metric over the runs that have it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metric {
    pub name: String,
    pub unit: &'static str,
    /// Runs with a value (e.g. an arrival time only where the target was reached).
    pub count: usize,
    pub min: f64,
    pub median: f64,
    pub p95: f64,
    pub p99: f64,
    pub max: f64,
}

/// How often one limit was crossed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Limit {
    pub name: String,
    /// What was counted, in words.
    pub description: String,
    pub exceedances: usize,
    /// Runs it was counted over.
    pub of: usize,
    /// Exact (Clopper-Pearson) one-sided upper bound at [`CONFIDENCE`] on the per-run
    /// probability; `None` when counted over no run.
    pub upper_bound_95: Option<f64>,
}

/// `batch_report.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BatchReport {
    pub mission: String,
    pub first_seed: u64,
    pub runs: usize,
    pub flown: usize,
    pub failed: usize,
    pub completed: usize,
    pub working_ceiling_pa: f64,
    pub dp_limit_pa: f64,
    pub burst_dp_pa: f64,
    pub confidence: f64,
    pub metrics: Vec<Metric>,
    pub limits: Vec<Limit>,
}

fn metric(name: String, unit: &'static str, values: impl Iterator<Item = f64>) -> Option<Metric> {
    let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    let q = |p: f64| stats::quantile_sorted(&v, p);
    Some(Metric {
        name,
        unit,
        count: v.len(),
        min: q(0.0)?,
        median: q(0.5)?,
        p95: q(0.95)?,
        p99: q(0.99)?,
        max: q(1.0)?,
    })
}

fn limit(name: String, description: String, exceedances: usize, of: usize) -> Limit {
    Limit {
        name,
        description,
        exceedances,
        of,
        upper_bound_95: stats::clopper_pearson_upper(exceedances as u64, of as u64, CONFIDENCE),
    }
}

/// The report of a whole batch: `rows` are its flown runs, `m` its manifest.
pub fn batch_report(m: &Manifest, rows: &[BatchRow]) -> BatchReport {
    let mut metrics = Vec::new();
    let mut push = |x: Option<Metric>| metrics.extend(x);
    push(metric(
        "max_dp".into(),
        "Pa",
        rows.iter().map(|r| r.max_dp_pa),
    ));
    push(metric(
        "min_dp_after_first_arrival".into(),
        "Pa",
        rows.iter().map(|r| r.min_dp_pa),
    ));
    for k in 0..MAX_TARGETS {
        let Some(alt) = rows
            .iter()
            .find_map(|r| r.targets.get(k))
            .map(|t| t.altitude_m)
        else {
            continue;
        };
        let ts = || rows.iter().filter_map(move |r| r.targets.get(k));
        push(metric(
            format!("target{} ({alt:.0} m) arrival", k + 1),
            "s",
            ts().filter_map(|t| t.reached_at_s),
        ));
        push(metric(
            format!("target{} ({alt:.0} m) hold error rms", k + 1),
            "m",
            ts().filter_map(|t| t.hold_error_m),
        ));
    }
    push(metric(
        "blower_energy".into(),
        "kWh",
        rows.iter().map(|r| r.blower_energy_kwh),
    ));
    push(metric(
        "min_battery_soc".into(),
        "1",
        rows.iter().map(|r| r.min_battery_soc),
    ));

    let n = rows.len();
    let count = |f: &dyn Fn(&BatchRow) -> bool| rows.iter().filter(|r| f(r)).count();
    let mut limits = vec![
        limit(
            "max_dp_above_working_ceiling".into(),
            format!(
                "max truth dp above the working ceiling ({:.1} Pa)",
                m.working_ceiling_pa
            ),
            count(&|r| r.max_dp_pa > m.working_ceiling_pa),
            n,
        ),
        limit(
            "max_dp_above_design_limit".into(),
            format!(
                "max truth dp above the design limit ({:.1} Pa)",
                m.dp_limit_pa
            ),
            count(&|r| r.max_dp_pa > m.dp_limit_pa),
            n,
        ),
        limit(
            "burst".into(),
            format!("envelope burst (dp above {:.1} Pa)", m.burst_dp_pa),
            count(&|r| r.burst),
            n,
        ),
        limit(
            "dp_at_or_below_zero".into(),
            "min truth dp <= 0 Pa (slack envelope) from 600 s after the first arrival on, transitions between targets included (runs that reached a target)".into(),
            count(&|r| r.min_dp_pa <= 0.0),
            count(&|r| r.min_dp_pa.is_finite()),
        ),
    ];
    for k in 0..MAX_TARGETS {
        let ts: Vec<_> = rows.iter().filter_map(|r| r.targets.get(k)).collect();
        let Some(t0) = ts.first() else {
            continue;
        };
        let of = ts.len();
        let is = |s: &str| ts.iter().filter(|t| t.status() == s).count();
        limits.push(limit(
            format!("target{}_out_of_reach", k + 1),
            format!(
                "target {} ({:.0} m) reported out of reach (of the runs commanding it)",
                k + 1,
                t0.altitude_m
            ),
            is("out_of_reach"),
            of,
        ));
        limits.push(limit(
            format!("target{}_not_reached", k + 1),
            format!(
                "target {} ({:.0} m) not reached, reported or not",
                k + 1,
                t0.altitude_m
            ),
            of - is("reached"),
            of,
        ));
    }
    BatchReport {
        mission: m.mission.clone(),
        first_seed: m.seed,
        runs: m.runs,
        flown: n,
        failed: m.failed.len(),
        completed: count(&|r| r.completed),
        working_ceiling_pa: m.working_ceiling_pa,
        dp_limit_pa: m.dp_limit_pa,
        burst_dp_pa: m.burst_dp_pa,
        confidence: CONFIDENCE,
        metrics,
        limits,
    }
}

/// Four significant figures, at most three decimals.
fn num(x: f64) -> String {
    let digits = if x.abs() >= 1000.0 {
        0
    } else if x.abs() >= 100.0 {
        1
    } else if x.abs() >= 10.0 {
        2
    } else {
        3
    };
    format!("{x:.digits$}")
}

impl BatchReport {
    /// `batch_report.md` (also printed at the end of a batch).
    pub fn markdown(&self) -> String {
        let mut s = format!(
            "# Batch report: {}, {} runs from seed {}\n\n{} flown, {} failed, {} completed the mission. \
Working ceiling {:.1} Pa, design limit {:.1} Pa, burst {:.1} Pa.\n\n",
            self.mission,
            self.runs,
            self.first_seed,
            self.flown,
            self.failed,
            self.completed,
            self.working_ceiling_pa,
            self.dp_limit_pa,
            self.burst_dp_pa
        );
        s.push_str("| metric | unit | runs | min | median | p95 | p99 | max |\n");
        s.push_str("| --- | --- | --- | --- | --- | --- | --- | --- |\n");
        for m in &self.metrics {
            s.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {} |\n",
                m.name,
                m.unit,
                m.count,
                num(m.min),
                num(m.median),
                num(m.p95),
                num(m.p99),
                num(m.max)
            ));
        }
        s.push_str(&format!(
            "\n| limit | runs over it | of | per-run probability, upper bound at {:.0} % |\n",
            self.confidence * 100.0
        ));
        s.push_str("| --- | --- | --- | --- |\n");
        for l in &self.limits {
            s.push_str(&format!(
                "| {} | {} | {} | {} |\n",
                l.description,
                l.exceedances,
                l.of,
                l.upper_bound_95
                    .map_or("-".to_string(), |p| format!("{:.3} %", p * 100.0))
            ));
        }
        s.push_str(
            "\nQuantiles are order statistics (nearest rank); the bounds are exact one-sided \
Clopper-Pearson bounds for independent runs of this dispersion (0 of n: 1 - 0.05^(1/n)).\n",
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Physics, TargetOutcome};
    use super::*;

    fn manifest(runs: usize) -> Manifest {
        Manifest {
            format: super::super::shard::MANIFEST_FORMAT,
            mission: "m".into(),
            identity: "x".into(),
            seed: 1,
            runs,
            controller: "cascade".into(),
            max_time_s: 1.0,
            working_ceiling_pa: 490.0,
            dp_limit_pa: 500.0,
            burst_dp_pa: 600.0,
            shard: None,
            first_run: 0,
            end_run: runs,
            failed: vec![],
        }
    }

    fn row(run: usize, max_dp_pa: f64, reached: bool) -> BatchRow {
        BatchRow {
            run,
            seed: run as u64,
            completed: reached,
            burst: false,
            sim_time_s: 1.0,
            max_dp_pa,
            max_blower_flow_kgs: 0.5,
            max_vertical_speed_ms: 3.0,
            max_overshoot_m: 0.0,
            dp_bias_pa: 0.0,
            helium_superheat_k: 0.0,
            min_dp_pa: if reached {
                100.0 - run as f64
            } else {
                f64::NAN
            },
            blower_energy_kwh: f64::NAN,
            min_battery_soc: f64::NAN,
            targets: vec![TargetOutcome {
                altitude_m: 20_000.0,
                reached_at_s: reached.then_some(7_000.0 + run as f64),
                report: (!reached).then(|| "holding".into()),
                closest_m: 20_000.0,
                neutral_dp_pa: 250.0,
                physics: Physics::UnderCeiling,
                hold_error_m: reached.then_some(1.0),
            }],
        }
    }

    #[test]
    fn metrics_and_limits_count_what_they_say() {
        // 100 runs, max dp 401..500 Pa; runs 91..99 above the 490 Pa ceiling (491-500),
        // none above 500; the last 3 runs out of reach; min dp 100 - run, <= 0 from run 100
        // on: never.
        let rows: Vec<BatchRow> = (0..100).map(|i| row(i, 401.0 + i as f64, i < 97)).collect();
        let r = batch_report(&manifest(100), &rows);
        let max_dp = &r.metrics[0];
        assert_eq!(
            (
                max_dp.min,
                max_dp.median,
                max_dp.p95,
                max_dp.p99,
                max_dp.max
            ),
            (401.0, 450.0, 495.0, 499.0, 500.0)
        );
        let arrival = r
            .metrics
            .iter()
            .find(|m| m.name == "target1 (20000 m) arrival")
            .unwrap();
        assert_eq!(
            (arrival.count, arrival.min, arrival.max),
            (97, 7_000.0, 7_096.0)
        );
        assert!(
            !r.metrics.iter().any(|m| m.name == "blower_energy"),
            "no finite value: no row"
        );
        let by = |n: &str| r.limits.iter().find(|l| l.name == n).unwrap();
        assert_eq!(
            (
                by("max_dp_above_working_ceiling").exceedances,
                by("max_dp_above_working_ceiling").of
            ),
            (10, 100)
        );
        let design = by("max_dp_above_design_limit");
        assert_eq!(design.exceedances, 0);
        assert!((design.upper_bound_95.unwrap() - (1.0 - 0.05f64.powf(0.01))).abs() < 1e-12);
        assert_eq!(
            (
                by("dp_at_or_below_zero").exceedances,
                by("dp_at_or_below_zero").of
            ),
            (0, 97)
        );
        assert_eq!(by("target1_out_of_reach").exceedances, 3);
        assert_eq!(by("target1_not_reached").exceedances, 3);
        let md = r.markdown();
        assert!(
            md.contains("| max_dp | Pa | 100 | 401.0 | 450.0 | 495.0 | 499.0 | 500.0 |"),
            "{md}"
        );
        assert!(md.contains("| 0 | 100 | 2.951 % |"), "{md}");
    }

    #[test]
    fn an_empty_batch_reports_no_metric_and_no_bound() {
        let r = batch_report(&manifest(3), &[]);
        assert!(r.metrics.is_empty());
        assert!(
            r.limits
                .iter()
                .all(|l| l.of == 0 && l.upper_bound_95.is_none())
        );
        let _ = r.markdown();
    }
}
