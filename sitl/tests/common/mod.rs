//! What the command-line tests of `balloon-sitl` share: the binary started in the workspace
//! root (where the mission and config paths of the tests are), a run that must succeed
//! (its stderr in the failure message) and a run's `summary.json`.

// Each test binary uses its own part of this module.
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

/// `balloon-sitl` in the workspace root.
pub fn sitl() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_balloon-sitl"));
    c.current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    c
}

/// Runs `balloon-sitl ARGS... --out OUT` and asserts that it succeeded.
pub fn run_ok(args: &[&str], out: &Path) -> Output {
    let o = sitl().args(args).arg("--out").arg(out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

/// The `summary.json` a run wrote into `dir`.
pub fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap()
}
