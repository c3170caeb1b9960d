//! `sim/configs/paper.toml` flies exactly as it did before the sky (UTC, sun, radiation)
//! came in: cells of its event-profile time series, as the build before the sky wrote them
//! (commit 41dc254, `balloon-sitl mission/profile_event.plan --in-process --config
//! sim/configs/paper.toml`), compared as text (the CSV writes the shortest exact `f64`).

use std::process::Command;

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
            "20316.631092376938",
            "-0.008003045676872076",
            "656.5092369847771",
            "18.226320846940922",
            "16.73967697708835",
            "0.0",
            "-2.090007432958262e-6",
            "-0.5",
            "656.5952165276277",
        ],
    ),
    (
        20000,
        [
            "20315.28289544772",
            "-0.004651341706763913",
            "655.3716987099087",
            "18.226580125506274",
            "16.741016597592818",
            "0.0",
            "-2.1303867122535606e-6",
            "-0.5",
            "656.1350387694921",
        ],
    ),
    (
        39999,
        [
            "20315.14960725787",
            "-0.0026227673202132073",
            "655.2597059827567",
            "18.226624909116822",
            "16.74114903791346",
            "0.0",
            "1.4428643238913544e-6",
            "-0.5",
            "656.0476895571131",
        ],
    ),
];

#[test]
fn paper_config_time_series_is_unchanged_by_the_sky() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_balloon-sitl"))
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .args([
            "mission/profile_event.plan",
            "--in-process",
            "--config",
            "sim/configs/paper.toml",
            "--no-plots",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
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
