//! Timed open-loop runs (issue item 10). Wall-clock figures are machine-dependent, so the
//! test is ignored by default and asserts nothing about time; run it with
//!
//! `cargo test -p balloon-sim --release --test performance -- --ignored --nocapture`
//!
//! and copy the printed figures into `docs/performance.md`. Besides the wall time it prints
//! the CPU time of the running thread (Linux `/proc/thread-self/schedstat`), which is what
//! "one core" means when the machine is shared: on a loaded host the wall time also counts
//! the time the thread waited for a core.

use std::time::Instant;

use balloon_sim::config::{Config, Fidelity};
use balloon_sim::model::Phase;
use balloon_sim::sim::Simulator;

const SIMULATED_S: f64 = 10_000.0;
const REPEATS: usize = 5;

/// CPU time of this thread so far, s (None where the kernel does not provide it).
fn thread_cpu_s() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
#[ignore = "wall-clock measurement: run with --ignored --nocapture"]
fn open_loop_10000_s_speed_up() {
    for fidelity in [Fidelity::Full8Dof, Fidelity::PointMass] {
        let mut cfg = Config::default();
        cfg.integration.fidelity = fidelity;
        let (mut walls, mut cpus) = (Vec::new(), Vec::new());
        let mut altitude = 0.0;
        for _ in 0..REPEATS {
            let mut sim = Simulator::new(&cfg);
            sim.release();
            let (t0, c0) = (Instant::now(), thread_cpu_s());
            let phase = sim.advance(SIMULATED_S);
            walls.push(t0.elapsed().as_secs_f64());
            if let (Some(c0), Some(c1)) = (c0, thread_cpu_s()) {
                cpus.push(c1 - c0);
            }
            assert_eq!(phase, Phase::Flying);
            altitude = sim.outputs().altitude_m;
        }
        let steps = SIMULATED_S * cfg.integration.rate_hz;
        let (best, wall) = (
            walls.iter().copied().fold(f64::INFINITY, f64::min),
            median(walls),
        );
        println!(
            "{fidelity:?} at {} Hz, {SIMULATED_S} s simulated ({REPEATS} runs, final altitude \
             {altitude:.1} m):\n  wall: median {wall:.3} s = {:.0}x real time ({:.2} us/step); \
             best {best:.3} s = {:.0}x",
            cfg.integration.rate_hz,
            SIMULATED_S / wall,
            1e6 * wall / steps,
            SIMULATED_S / best,
        );
        if !cpus.is_empty() {
            let cpu = median(cpus);
            println!(
                "  thread CPU: median {cpu:.3} s = {:.0}x real time ({:.2} us/step)",
                SIMULATED_S / cpu,
                1e6 * cpu / steps
            );
        }
    }
}
