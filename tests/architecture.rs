//! The crate arrows are the architecture (docs/architecture.md): these tests ask cargo for
//! each package's normal (non-dev) dependency tree and fail when an arrow appears that the
//! layout forbids, e.g. the flight code linking the simulator or the plots.

use std::process::Command;

/// Every package in the normal dependency tree of `package` (names only, deduplicated).
fn normal_dependencies(package: &str) -> Vec<String> {
    let out = Command::new(env!("CARGO"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args([
            "tree", "-e", "normal", "--prefix", "none", "--format", "{p}", "-p", package,
        ])
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree -p {package}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut names: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_owned))
        .collect();
    names.sort();
    names.dedup();
    names
}

fn assert_none_of(package: &str, forbidden: &[&str]) {
    let deps = normal_dependencies(package);
    assert!(
        deps.iter().any(|d| d == package),
        "{package} not in its own tree: {deps:?}"
    );
    let found: Vec<&&str> = forbidden
        .iter()
        .filter(|f| deps.iter().any(|d| d == **f))
        .collect();
    assert!(found.is_empty(), "{package} depends on {found:?}");
}

#[test]
fn the_vehicle_links_neither_the_simulator_nor_the_plots() {
    assert_none_of(
        "balloon-autopilot",
        &[
            "balloon-sim",
            "balloon-sitl",
            "plotters",
            "rayon",
            "nalgebra",
            "rand",
        ],
    );
}

#[test]
fn the_flight_core_is_pure() {
    assert_none_of(
        "balloon-flight",
        &[
            "balloon-sim",
            "balloon-autopilot",
            "tokio",
            "mavlink",
            "plotters",
            "rayon",
            "rand",
            "toml",
        ],
    );
}

#[test]
fn the_simulator_does_not_depend_on_the_flight_code() {
    assert_none_of(
        "balloon-sim",
        &[
            "balloon-flight",
            "balloon-autopilot",
            "balloon-sitl",
            "plotters",
            "rayon",
        ],
    );
}

#[test]
fn the_shared_physics_depends_on_neither_side() {
    assert_none_of(
        "balloon-physics",
        &[
            "balloon-sim",
            "balloon-flight",
            "balloon-autopilot",
            "mavlink",
            "nalgebra",
        ],
    );
}

#[test]
fn the_shared_link_transports_know_no_mavlink_and_neither_side() {
    assert_none_of(
        "balloon-link",
        &[
            "mavlink",
            "balloon-sim",
            "balloon-flight",
            "balloon-autopilot",
            "balloon-hil",
        ],
    );
}
