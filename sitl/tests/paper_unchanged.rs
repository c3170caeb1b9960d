//! `sim/configs/paper.toml` flies exactly as it did before the sky (UTC, sun, radiation)
//! came in: cells of its event-profile time series, as the build before the sky wrote them
//! (`balloon-sitl mission/profile_event.plan --in-process --config sim/configs/paper.toml`),
//! compared as text (the CSV writes the shortest exact `f64`). The reference is main at
//! 170bf31 (the rebuilt cascade, ceiling and protection; every one of its 40 001 rows equals
//! the merged build's, checked when the sky branch was merged); the first reference, 41dc254,
//! predates that controller, which changed the series.

mod common;

use common::run_ok;

const COLUMNS: [&str; 9] = [
    "altitude_m",
    "vd_mps",
    "dp_pa",
    "helium_superheat_k",
    "air_superheat_k",
    "ballonet_air_kg",
    "pod_theta_deg",
    "blower_cmd_kgs",
    "dp_estimate_pa",
];

/// (row, the cells of [`COLUMNS`]) from the build before the sky.
const BEFORE: [(usize, [&str; 9]); 5] = [
    (
        600,
        [
            "1996.1907092944384",
            "-3.650255069328487",
            "0.0",
            "14.874192910959437",
            "13.975825527640893",
            "0.0",
            "0.005116100826319669",
            "-0.5",
            "0.4614471240129922",
        ],
    ),
    (
        1000,
        [
            "3486.8913551480064",
            "-3.8035939680933177",
            "0.0",
            "15.130841615530755",
            "23.65702745578818",
            "0.0",
            "0.0035527283858005636",
            "-0.5",
            "-1.0643602293608105",
        ],
    ),
    (
        7000,
        [
            "20316.42278346749",
            "-0.026445572783515458",
            "656.3280090753251",
            "18.226143054265748",
            "16.970401580260813",
            "0.0",
            "1.8712969961364967e-6",
            "-0.5",
            "656.4139886181757",
        ],
    ),
    (
        20000,
        [
            "20315.213400078832",
            "-0.006837311218352231",
            "655.3123773358384",
            "18.226566544075013",
            "16.971603270326",
            "0.0",
            "2.4146921170429637e-6",
            "-0.5",
            "656.0757173954217",
        ],
    ),
    (
        39999,
        [
            "20315.11361143655",
            "-0.003327632339413064",
            "655.2291019392133",
            "18.226622745772204",
            "16.971702424197133",
            "0.0",
            "-3.5296817862371147e-7",
            "-0.5",
            "656.0170855135697",
        ],
    ),
];

#[test]
fn paper_config_time_series_is_unchanged_by_the_sky() {
    let dir = tempfile::tempdir().unwrap();
    run_ok(
        &[
            "mission/profile_event.plan",
            "--in-process",
            "--config",
            "sim/configs/paper.toml",
            // The reference was flown with the then default 40 000 s.
            "--max-time",
            "40000",
            "--no-plots",
        ],
        dir.path(),
    );
    let text = std::fs::read_to_string(dir.path().join("timeseries.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 40_001);
    for (row, cells) in BEFORE {
        for (col, want) in COLUMNS.iter().zip(cells) {
            let k = header.iter().position(|h| h == col).unwrap();
            assert_eq!(rows[row][k], want, "row {row} {col}");
        }
    }
}
