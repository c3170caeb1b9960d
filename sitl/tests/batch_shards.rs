//! A batch flown in shards and merged is the batch flown whole (issue 15 item 2):
//! `balloon-sitl --batch 8 --shard I/4` four times, `balloon-sitl merge` of the four
//! directories, against `--batch 8` in one go: the same `batch.csv`, `batch.parquet`,
//! `batch.json`, report and histograms, byte for byte. And the merges that must be
//! refused: a shard missing, a shard given twice, a shard of another seed.
//!
//! The runs are short (the event profile's climb to 20 km under the constant sun, stopped
//! at 8000 s) so that the 8 + 8 + 2 runs stay cheap.

use std::path::{Path, PathBuf};
use std::process::Output;

mod common;

use common::{run_ok, sitl};

const FLIGHT: [&str; 7] = [
    "mission/profile_event.waypoints",
    "--in-process",
    "--config",
    "sim/configs/constant_sun.toml",
    "--max-time",
    "8000",
    "--batch",
];

fn fly(extra: &[&str], out: &Path) -> Output {
    run_ok(&[&FLIGHT[..], &["8"], extra].concat(), out)
}

fn merge(dirs: &[&PathBuf], out: &Path) -> Output {
    sitl()
        .arg("merge")
        .args(dirs)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn read(p: PathBuf) -> Vec<u8> {
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn four_shards_merged_equal_the_whole_batch_and_bad_merges_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let d = |n: &str| tmp.path().join(n);
    let whole = d("whole");
    fly(&["--seed", "7001", "--jobs", "2"], &whole);
    let shards: Vec<PathBuf> = (0..4).map(|i| d(&format!("shard{i}"))).collect();
    for (i, dir) in shards.iter().enumerate() {
        let spec = format!("{i}/4");
        fly(
            &[
                "--seed",
                "7001",
                "--jobs",
                "1",
                "--shard",
                &spec,
                "--no-plots",
            ],
            dir,
        );
    }

    // Each shard holds its block of the runs, with the seeds of the whole batch.
    let whole_csv = String::from_utf8(read(whole.join("batch.csv"))).unwrap();
    let whole_lines: Vec<&str> = whole_csv.lines().collect();
    assert_eq!(whole_lines.len(), 9);
    for (k, line) in whole_lines[1..].iter().enumerate() {
        assert!(line.starts_with(&format!("{k},{},", 7001 + k)), "{line}");
    }
    for (i, dir) in shards.iter().enumerate() {
        let csv = String::from_utf8(read(dir.join("batch.csv"))).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], whole_lines[0]);
        assert_eq!(&lines[1..], &whole_lines[1 + 2 * i..3 + 2 * i], "shard {i}");
    }

    // Merged in any order: the whole batch's files, byte for byte.
    let merged = d("merged");
    let order = [&shards[2], &shards[0], &shards[3], &shards[1]];
    let o = merge(&order, &merged);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "batch.csv",
        "batch.parquet",
        "batch.json",
        "batch_report.json",
        "batch_report.md",
        "hist_max_dp.png",
        "hist_arrival_target1.png",
    ] {
        assert!(read(whole.join(f)) == read(merged.join(f)), "{f} differs");
    }
    let report: serde_json::Value =
        serde_json::from_slice(&read(merged.join("batch_report.json"))).unwrap();
    assert_eq!(report["flown"], 8);
    assert_eq!(report["metrics"][0]["name"], "max_dp");
    assert_eq!(report["metrics"][0]["count"], 8);

    // A shard missing.
    let o = merge(&[&shards[0], &shards[1], &shards[3]], &d("m1"));
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("2 of 8 runs missing (runs 4..=5)"), "{err}");
    // A shard twice.
    let o = merge(
        &[&shards[0], &shards[1], &shards[1], &shards[2], &shards[3]],
        &d("m2"),
    );
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("run 2 (seed 7003) is in both"), "{err}");
    // A shard of another batch (another first seed).
    let other = d("other");
    fly(&["--seed", "7002", "--shard", "3/4", "--no-plots"], &other);
    let o = merge(&[&shards[0], &shards[1], &shards[2], &other], &d("m3"));
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("is a shard of a different batch"), "{err}");
    assert!(err.contains("first seed (--seed) 7001 vs 7002"), "{err}");
    // Not a batch directory.
    let o = merge(&[&shards[0], &d("nowhere")], &d("m4"));
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("nowhere a batch directory?"), "{err}");
}

#[test]
fn bad_shard_and_jobs_values_exit_2_naming_the_allowed_range() {
    let tmp = tempfile::tempdir().unwrap();
    for (args, needle) in [
        (["--shard", "4/4"], "allowed [0, 3] (0-based)"),
        (["--shard", "0/9"], "allowed [1, 8]"),
        (["--shard", "x"], "expected I/C"),
        (
            ["--jobs", "0"],
            "--jobs 0 is out of range: allowed [1, 1024]",
        ),
    ] {
        let o = sitl()
            .args(FLIGHT)
            .arg("8")
            .args(args)
            .arg("--out")
            .arg(tmp.path())
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    // --shard without --batch is refused by the parser.
    let o = sitl()
        .args([
            "mission/profile_event.waypoints",
            "--in-process",
            "--shard",
            "0/2",
            "--out",
        ])
        .arg(tmp.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
}
