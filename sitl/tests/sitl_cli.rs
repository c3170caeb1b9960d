//! `balloon-sitl --in-process` as a user runs it: real files in, real files out.

mod common;

use common::{run_ok, sitl, summary};

#[test]
fn event_profile_flies_to_completion_and_writes_reports() {
    let dir = tempfile::tempdir().unwrap();
    // The paper's constant sun: the profile's figures below (the default sky's
    // descent from 20 to 10 km waits for the night: docs/performance.md).
    run_ok(
        &[
            "mission/profile_event.waypoints",
            "--in-process",
            "--config",
            "sim/configs/constant_sun.toml",
        ],
        dir.path(),
    );
    let summary = summary(dir.path());
    assert_eq!(summary["completed"], true);
    assert_eq!(summary["burst"], false);
    let max_dp = summary["max_dp_pa"].as_f64().unwrap();
    assert!(max_dp < 500.0, "max dp {max_dp}");
    assert!(summary["max_blower_flow_kgs"].as_f64().unwrap() <= 0.5 + 1e-9);
    let targets = summary["targets"].as_array().unwrap();
    let alts: Vec<f64> = targets
        .iter()
        .map(|t| t["altitude_m"].as_f64().unwrap())
        .collect();
    assert_eq!(alts, vec![20_000.0, 10_000.0, 15_000.0]);
    for t in targets {
        assert!(t["reached_at_s"].is_number(), "{t}");
        let step = 5_000.0;
        assert!(t["overshoot_m"].as_f64().unwrap() < 0.01 * step, "{t}");
        assert!(t["hold_error_m"].as_f64().unwrap() < 10.0, "{t}");
    }
    for key in [
        "sim_time_s",
        "wall_time_s",
        "max_vertical_speed_ms",
        "max_cable_tension_n",
        "max_pod_angle_deg",
    ] {
        assert!(summary[key].is_number(), "{key}");
    }
    let csv = std::fs::read_to_string(dir.path().join("timeseries.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for col in [
        "time_s",
        "altitude_m",
        "est_altitude_m",
        "dp_pa",
        "blower_cmd_kgs",
    ] {
        assert!(
            header.split(',').any(|h| h == col),
            "{col} missing in {header}"
        );
    }
    for png in [
        "fig05_motion.png",
        "fig11_pressure.png",
        "fig12_temperatures.png",
    ] {
        let bytes = std::fs::read(dir.path().join(png)).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{png}");
    }
}

#[test]
fn bad_inputs_exit_2_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.waypoints");
    std::fs::write(&bad, "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t0\t0\t10\t1\n1\t0\t0\t22\t0\t0\t0\t0\t0\t0\t40000\t1\n").unwrap();
    let out = sitl()
        .arg(&bad)
        .args(["--in-process", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("40000") && err.contains("ceiling"), "{err}");

    let out = sitl()
        .args([
            "mission/profile_event.plan",
            "--in-process",
            "--controller",
            "pid",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--controller pid"));

    // The sun feed-forward's gain: range named; two-process, the parameter instead.
    for (args, needle) in [
        (
            vec!["--in-process", "--sun-ff", "5"],
            "allowed [0, 3] K/deg",
        ),
        (vec!["--in-process", "--sun-ff=-0.1"], "--sun-ff -0.1"),
        (vec!["--sun-ff", "0.3"], "CTL_SUN_FF"),
    ] {
        let out = sitl()
            .arg("mission/profile_event.plan")
            .args(&args)
            .arg("--out")
            .arg(dir.path())
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn batch_mode_writes_one_row_per_run() {
    let dir = tempfile::tempdir().unwrap();
    run_ok(
        &[
            "mission/profile_timed.plan",
            "--in-process",
            "--batch",
            "2",
            "--no-plots",
        ],
        dir.path(),
    );
    let csv = std::fs::read_to_string(dir.path().join("batch.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 3, "{csv}");
    for row in &rows[1..] {
        let cols: Vec<&str> = row.split(',').collect();
        assert_eq!(cols[3], "false", "burst in {row}");
        assert!(cols[5].parse::<f64>().unwrap() < 500.0, "{row}");
    }
}

#[test]
fn a_fault_on_the_command_line_is_staged_and_the_vehicle_reports_it() {
    let dir = tempfile::tempdir().unwrap();
    run_ok(
        &[
            "mission/profile_event.waypoints",
            "--in-process",
            "--config",
            "sim/configs/constant_sun.toml",
            "--no-plots",
            "--fault",
            "gnss-loss@3000..3600",
            "--fault",
            "blower-stuck@5000..5030:0.1",
        ],
        dir.path(),
    );
    let summary = summary(dir.path());
    assert_eq!(summary["completed"], true);
    let events: Vec<&str> = summary["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e.as_str().unwrap())
        .collect();
    assert!(
        events
            .iter()
            .any(|e| e.starts_with("t=3000.") && e.contains("GNSS lost")),
        "{events:?}"
    );
    assert!(
        events
            .iter()
            .any(|e| e.starts_with("t=3600.") && e.contains("GNSS fix regained")),
        "{events:?}"
    );
    assert!(
        events
            .iter()
            .any(|e| e.starts_with("t=50") && e.contains("Blower failure")),
        "{events:?}"
    );
}

#[test]
fn a_bad_fault_spec_exits_2_naming_the_allowed_kinds() {
    let dir = tempfile::tempdir().unwrap();
    for spec in ["gps-off@10", "blower-stuck@10", "gnss-loss@5..1"] {
        let out = sitl()
            .args([
                "mission/profile_event.waypoints",
                "--in-process",
                "--fault",
                spec,
                "--out",
            ])
            .arg(dir.path())
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{spec}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("fault"), "{spec}: {err}");
    }
}

/// `--vary SEED` flies the same variation as the batch row of that seed, with the full
/// outputs; without `--in-process` it is refused.
#[test]
fn vary_flies_the_batch_row_of_its_seed() {
    let dir = tempfile::tempdir().unwrap();
    let (batch_dir, one_dir) = (dir.path().join("batch"), dir.path().join("one"));
    let timed = ["mission/profile_timed.plan", "--in-process", "--no-plots"];
    run_ok(
        &[&timed[..], &["--batch", "1", "--seed", "7005"]].concat(),
        &batch_dir,
    );
    run_ok(&[&timed[..], &["--vary", "7005"]].concat(), &one_dir);
    let csv = std::fs::read_to_string(batch_dir.join("batch.csv")).unwrap();
    let row: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
    let summary = summary(&one_dir);
    let max_dp = summary["max_dp_pa"].as_f64().unwrap();
    assert_eq!(row[5], format!("{max_dp:.2}"), "{row:?}");
    assert!(one_dir.join("timeseries.csv").exists());

    let o = sitl()
        .args(["mission/profile_timed.plan", "--vary", "7005", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--vary"));
}
