//! A small dispersed batch of the event profile (the CI-sized sample of
//! `balloon-sitl --in-process --batch 1000`, `docs/control.md`): every run keeps the truth
//! dp under the envelope limit, none bursts, and every target is either reached or
//! reported out of reach with the altitude held and why; a target the physics allows
//! under the working ceiling is reached.
//!
//! Under the paper's constant sun (`thermal.model = "constant"`, as
//! `sim/configs/constant_sun.toml`), the sky the batch figures of `docs/control.md` were
//! measured in: the default radiation sky launches at dawn and its event profile needs
//! ~67 000 s, and the batch figures were measured with `--max-time` 40 000 s.

use balloon_sim::config::Config;
use balloon_sitl::batch::{self, Physics};
use balloon_sitl::in_process::RunOptions;
use rayon::prelude::*;

/// Runs in the CI batch, and the first seed (the issue's `--seed 7001`).
const RUNS: usize = 12;
const SEED: u64 = 7001;

/// A target whose neutral dp is this far under the ceiling must be reached; closer to
/// it, the last metres take longer than the run (the heaviness left is a few grams).
const REACHABLE_MARGIN_PA: f64 = 5.0;

/// The default vehicle under the constant sun (see the module doc).
fn constant_sun() -> Config {
    let mut cfg = Config::default();
    cfg.thermal.model = balloon_sim::config::ThermalModel::Constant;
    cfg
}

#[test]
fn a_dispersed_batch_never_exceeds_the_limit_and_accounts_for_every_target() {
    let base = constant_sun();
    let items = balloon_flight::mission::load_file(std::path::Path::new(
        "../mission/profile_event.waypoints",
    ))
    .expect("mission");
    let opts = RunOptions::default();
    let rows: Vec<batch::BatchRow> = (0..RUNS)
        .into_par_iter()
        .map(|i| {
            batch::run_one(&base, &items, "profile_event", &opts, i, SEED + i as u64)
                .expect("mission accepted")
        })
        .collect();
    let ceiling = batch::working_ceiling_pa(&base.vehicle());
    let limit = base.envelope.design_dp_limit_pa;
    let mut reached_10 = 0;
    for r in &rows {
        println!("{}", batch::csv_line(r));
        assert!(!r.burst, "run {} burst", r.run);
        assert!(
            r.max_dp_pa <= limit,
            "run {}: max dp {}",
            r.run,
            r.max_dp_pa
        );
        assert!(!r.targets.is_empty());
        for t in &r.targets {
            match t.status() {
                "reached" => {
                    if t.altitude_m == 10_000.0 {
                        reached_10 += 1;
                    }
                }
                "out_of_reach" => {
                    let why = t.report.as_deref().unwrap_or_default();
                    assert!(
                        why.starts_with("holding") && why.contains("ceiling"),
                        "run {}: {why}",
                        r.run
                    );
                    assert!(t.closest_m.is_finite() && t.closest_m > t.altitude_m);
                    assert!(
                        !(t.physics == Physics::UnderCeiling
                            && t.neutral_dp_pa < ceiling - REACHABLE_MARGIN_PA),
                        "run {}: {t:?} was reachable under the ceiling {ceiling}",
                        r.run
                    );
                }
                other => panic!("run {}: target {t:?} {other} without a report", r.run),
            }
        }
        // A run that did not complete stopped at a target it reported out of reach.
        if !r.completed {
            assert!(
                r.targets.iter().any(|t| t.status() == "out_of_reach"),
                "run {}: {:?}",
                r.run,
                r.targets
            );
        }
    }
    // The dispersion puts roughly three runs in four within reach of 10 km (15 of the
    // first 20 seeds).
    assert!(
        reached_10 >= RUNS / 2,
        "{reached_10} of {RUNS} reached 10 km"
    );

    // The files: one row per run, the histograms.
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = batch::write_csv(dir.path(), &rows).expect("csv");
    let text = std::fs::read_to_string(csv).expect("read csv");
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), RUNS + 1);
    assert_eq!(lines[0], batch::csv_header());
    assert!(lines[0].contains("target2_status") && lines[0].contains("target2_why"));
    for p in batch::write_histograms(dir.path(), &rows).expect("histograms") {
        let bytes = std::fs::read(&p).expect("png");
        assert!(bytes.starts_with(b"\x89PNG"), "{}", p.display());
    }
}

/// Regression (issue 11, the first `--batch 1000 --seed 7001`): these 15 seeds peaked at
/// 500.1-502.1 Pa at the end of the slack climb to 15 km, where the envelope filled while
/// still climbing at 1-2.5 m/s, the gases warmed by up to 0.1 K/s once they stopped
/// expanding, and the blower still delivered the refill. Protection's hold rule now lets
/// the predicted excess out whatever the law asks (`protection.rs`, rule 2).
#[test]
fn regression_the_seeds_that_exceeded_the_limit_at_the_end_of_the_climb() {
    const SEEDS: [u64; 15] = [
        7601, 7336, 7159, 7125, 7155, 7846, 7799, 7316, 7274, 7838, 7744, 7685, 7493, 7393, 7270,
    ];
    let base = constant_sun();
    let items = balloon_flight::mission::load_file(std::path::Path::new(
        "../mission/profile_event.waypoints",
    ))
    .expect("mission");
    let opts = RunOptions::default();
    let limit = base.envelope.design_dp_limit_pa;
    let rows: Vec<batch::BatchRow> = SEEDS
        .par_iter()
        .enumerate()
        .map(|(i, &s)| {
            batch::run_one(&base, &items, "profile_event", &opts, i, s).expect("mission accepted")
        })
        .collect();
    for r in &rows {
        println!("seed {}: max dp {:.2} Pa", r.seed, r.max_dp_pa);
        assert!(!r.burst, "seed {} burst", r.seed);
        assert!(
            r.max_dp_pa <= limit,
            "seed {}: max dp {}",
            r.seed,
            r.max_dp_pa
        );
    }
}
