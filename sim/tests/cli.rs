//! The `balloon-sim` binary as a user runs it: exit codes, error messages naming the field,
//! `inspect` JSON, a burst ending `run` with a non-zero code, and the shipped configs.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_balloon-sim");

fn balloon_sim(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .output()
        .expect("cannot start balloon-sim")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn shipped(name: &str) -> String {
    format!("{}/configs/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn inspect_prints_json_with_the_required_keys() {
    let o = balloon_sim(&["inspect", "--altitude", "20000"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("inspect prints JSON");
    for key in [
        "temperature_k",
        "pressure_pa",
        "density_kgm3",
        "helium_volume_m3",
        "free_lift_kg",
        "neutral_ballonet_air_kg",
        "equilibrium_dp_pa",
        "ceiling_altitude_m",
    ] {
        assert!(
            v[key].as_f64().is_some_and(f64::is_finite),
            "missing {key}: {v}"
        );
    }
    let f = |k: &str| v[k].as_f64().unwrap();
    assert!((f("temperature_k") - 216.65).abs() < 1e-9);
    assert!((f("pressure_pa") / 5529.3 - 1.0).abs() < 1e-4);
    assert!((f("density_kgm3") / 0.088910 - 1.0).abs() < 1e-4);
    let v_he = 15.5 * 2077.26 * f("temperature_k") / f("pressure_pa");
    assert!((f("helium_volume_m3") / v_he - 1.0).abs() < 1e-12);
    assert!((f("neutral_ballonet_air_kg") - 5.6047).abs() < 1e-3);
    assert!((f("equilibrium_dp_pa") - 192.68).abs() < 0.01);
    let ceiling = f("ceiling_altitude_m");
    assert!(ceiling > 19_700.0 && ceiling < 19_900.0, "{ceiling}");
}

/// Each bad config is rejected with exit code 2 and a message naming the field.
#[test]
fn bad_configs_exit_2_and_name_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "unknown key",
            "[gas]\nhelium_mas_kg = 3.0\n",
            vec!["helium_mas_kg"],
        ),
        (
            "negative mass",
            "[pod]\nmass_kg = -1.0\n",
            vec!["pod.mass_kg", "(0, "],
        ),
        (
            "nan",
            "[gas]\nhelium_mass_kg = nan\n",
            vec!["gas.helium_mass_kg"],
        ),
        (
            "out of range",
            "[thermal]\nabsorptivity = 1.5\n",
            vec!["thermal.absorptivity", "[0, 1]"],
        ),
        (
            "unknown section",
            "[blowr]\nmax_flow_kgs = 0.3\n",
            vec!["blowr"],
        ),
        (
            "wrong type",
            "[pod]\nmass_kg = \"heavy\"\n",
            vec!["mass_kg"],
        ),
    ];
    for (what, text, needles) in cases {
        let cfg = write(dir.path(), "bad.toml", text);
        let cfg = cfg.to_str().unwrap();
        let out_csv = dir.path().join("o.csv");
        for args in [
            vec!["inspect", "--config", cfg, "--altitude", "1000"],
            vec![
                "run",
                "--config",
                cfg,
                "--duration",
                "10",
                "--out",
                out_csv.to_str().unwrap(),
            ],
            vec!["table1", "--config", cfg],
        ] {
            let o = balloon_sim(&args);
            let err = stderr(&o);
            assert_eq!(o.status.code(), Some(2), "{what} {args:?}: {err}");
            for n in &needles {
                assert!(err.contains(n), "{what}: `{n}` not in: {err}");
            }
        }
    }
    // A missing file is a usage error too, naming the path.
    let o = balloon_sim(&[
        "inspect",
        "--config",
        "/nonexistent/x.toml",
        "--altitude",
        "0",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/x.toml"));
}

#[test]
fn a_burst_ends_run_with_a_non_zero_exit_and_a_message() {
    let dir = tempfile::tempdir().unwrap();
    // A ballonet filled almost to the envelope at launch (slack air is neutral, so it still
    // lifts off), then the blower at full inflation: the envelope fills and bursts.
    let cfg = write(
        dir.path(),
        "c.toml",
        "[gas]\ninitial_ballonet_air_kg = 1400.0\n",
    );
    let blower = write(dir.path(), "b.csv", "time_s,blower_cmd_kgs\n0,0.5\n");
    let out = dir.path().join("o.csv");
    let o = balloon_sim(&[
        "run",
        "--config",
        cfg.to_str().unwrap(),
        "--blower",
        blower.to_str().unwrap(),
        "--duration",
        "2000",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("burst"), "{err}");
    let csv = std::fs::read_to_string(&out).unwrap();
    let last: Vec<f64> = csv
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(last[1], 3.0, "last row is not phase 3 = burst");
    assert!(last[19] > 800.0, "dp at the burst {}", last[19]);
    assert!(last[0] < 2000.0);
}

#[test]
fn shipped_configs_run_and_table1_prints() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["default.toml", "paper.toml"] {
        let out = dir.path().join(format!("{name}.csv"));
        let o = balloon_sim(&[
            "run",
            "--config",
            &shipped(name),
            "--duration",
            "60",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let rows = std::fs::read_to_string(&out).unwrap().lines().count();
        assert_eq!(rows, 62, "{name}: header + 61 samples at 1 Hz");
    }
    let o = balloon_sim(&["table1"]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(text.lines().count(), 2 + 17);
    assert!(text.contains("| Residual pressure difference at 20 km | Pa | 200 | 192.68"));
}
