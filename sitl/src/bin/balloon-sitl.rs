//! `balloon-sitl MISSION --out DIR`: flies a mission file with the simulator
//! (`balloon-sim link`) and the autopilot (`balloon-autopilot`) as two processes over
//! MAVLink in lockstep, this process arming the vehicle and starting the mission as a
//! ground station would (see `balloon_sitl::orchestrate`); `--speed 1` runs in real
//! time and stays up for a ground station on UDP 14550 until Ctrl-C.
//!
//! `--in-process` flies the same mission in one process (model, sensors, estimator,
//! controller, protection, executor) as fast as the machine allows.
//!
//! Both write `DIR/timeseries.csv` (truth, estimate, commands), `DIR/summary.json` and PNG
//! plots; the two-process run adds `DIR/autopilot.tlog`, the two processes' records
//! (`sim.csv`, `autopilot.csv`) and logs.
//!
//! `--batch N` runs N seeded variations (wind, thermal, sensors, atmosphere) in parallel
//! and writes one summary row per run to `DIR/batch.csv`.
//!
//! Exit codes: 0 flown (completed or not, see summary.json), 2 bad input, 1 failure.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use balloon_cli::{exit_with, usage, usage_of};
use balloon_flight::autopilot::FenceAction;
use balloon_flight::control::ControllerKind;
use balloon_flight::mission::read_file;
use balloon_sim::config::Config;
use balloon_sitl::in_process::{
    Run, RunOptions, run_in_process, run_in_process_fenced, write_outputs,
};
use balloon_sitl::orchestrate::{Speed, TwoProcessOptions, run_two_process};
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

#[derive(Parser)]
#[command(
    name = "balloon-sitl",
    version,
    about = "Software-in-the-loop runs of the balloon"
)]
struct Cli {
    /// Mission file (.plan or QGC WPL 110 .waypoints).
    mission: PathBuf,
    /// Run model and autopilot in one process instead of two.
    #[arg(long)]
    in_process: bool,
    /// Two-process speed: a factor of real time (1 = wall clock) or `max` (lockstep as fast
    /// as the autopilot answers).
    #[arg(long, default_value = "max")]
    speed: String,
    /// Two-process: keep running after the mission until Ctrl-C or --max-time (the default
    /// at --speed 1, for a ground station).
    #[arg(long)]
    stay: bool,
    /// Two-process: do not arm and start the mission; a ground station does (implies --stay).
    #[arg(long)]
    no_start: bool,
    /// Two-process: the autopilot's ground-station endpoints (repeatable).
    /// Default: udpout:127.0.0.1:14550 and udpout:127.0.0.1:14540.
    #[arg(long = "gcs")]
    gcs: Vec<String>,
    /// Two-process: UDP port of the simulator link on 127.0.0.1.
    #[arg(long, default_value_t = 4560)]
    sim_port: u16,
    /// Controller: cascade (default), paper, paper-corrected.
    #[arg(long, default_value = "cascade")]
    controller: String,
    /// Simulator configuration (TOML); built-in defaults if absent.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Give up after this much simulated time, s.
    #[arg(long, default_value_t = 40_000.0)]
    max_time: f64,
    /// Keep flying this long after the mission completes, s.
    #[arg(long, default_value_t = 0.0)]
    tail: f64,
    /// Skip the PNG plots.
    #[arg(long)]
    no_plots: bool,
    /// GF_ACTION for a mission file with a geofence (a `.plan` geoFence): 0 none, 1 warning
    /// (the vehicle's default), 4 flight termination.
    #[arg(long)]
    fence_action: Option<u8>,
    /// Run this many seeded variations in parallel and write DIR/batch.csv.
    #[arg(long)]
    batch: Option<usize>,
    /// Seed of the batch variations.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Stage a hardware fault in the simulator, `KIND@START_S[..END_S][:FLOW_KGS]`
    /// (repeatable; gnss-loss, blower-stuck, blower-off, blower-reversed): for testing the
    /// failsafes, in-process and two-process alike.
    #[arg(long = "fault")]
    faults: Vec<String>,
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(&cli) {
        exit_with("balloon-sitl", &e);
    }
}

fn run(cli: &Cli) -> Result<()> {
    let controller = ControllerKind::parse(&cli.controller).ok_or_else(|| {
        usage(format!(
            "--controller {}: allowed cascade, paper, paper-corrected",
            cli.controller
        ))
    })?;
    if !cli.max_time.is_finite() || cli.max_time <= 0.0 || cli.max_time > 1.0e7 {
        return Err(usage(format!(
            "--max-time {} is out of range: allowed (0, 1e7] s",
            cli.max_time
        )));
    }
    let mut cfg = Config::load_or_default(cli.config.as_deref()).map_err(|e| usage_of(&e))?;
    for spec in &cli.faults {
        cfg.faults
            .push(balloon_sim::faults::Fault::parse(spec).map_err(|e| usage_of(&e))?);
    }
    let fence_action = cli
        .fence_action
        .map(|code| {
            FenceAction::from_code(code).ok_or_else(|| {
                usage(format!(
                    "--fence-action {code}: allowed 0 (none), 1 (warning), 4 (terminate)"
                ))
            })
        })
        .transpose()?;
    let file = read_file(&cli.mission).map_err(|e| usage_of(&e))?;
    let (items, fence) = (file.items, file.fence);
    if !cli.in_process {
        if cli.batch.is_some() {
            return Err(usage("--batch runs in-process: add --in-process"));
        }
        return two_process(cli, controller, fence_action);
    }
    let name = cli
        .mission
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let opts = RunOptions {
        controller,
        max_time_s: cli.max_time,
        tail_s: cli.tail.max(0.0),
        fence_action: fence_action.unwrap_or_default(),
        ..RunOptions::default()
    };
    if let Some(n) = cli.batch {
        return batch(&cfg, &items, &name, &opts, n, cli.seed, &cli.out);
    }
    let run = run_in_process_fenced(&cfg, items, fence, &name, &opts).map_err(|e| usage_of(&e))?;
    report(&name, &run, &cli.out, !cli.no_plots)
}

/// Prints the run's figures and writes its files.
fn report(name: &str, run: &Run, out: &Path, plots: bool) -> Result<()> {
    let files = write_outputs(out, run, plots)?;
    let s = &run.summary;
    println!(
        "{}: completed={} burst={} sim {:.0} s in {:.2} s wall ({:.0}x), max dp {:.1} Pa",
        name,
        s.completed,
        s.burst,
        s.sim_time_s,
        s.wall_time_s,
        s.sim_time_s / s.wall_time_s.max(1e-9),
        s.max_dp_pa
    );
    for t in &s.targets {
        println!(
            "  target {:>7.0} m: reached {}  overshoot {:.1} m  hold rms {}",
            t.altitude_m,
            t.reached_at_s
                .map_or("never".to_string(), |r| format!("at {r:.0} s")),
            t.overshoot_m,
            t.hold_error_m
                .map_or("-".to_string(), |h| format!("{h:.2} m"))
        );
    }
    for f in files {
        println!("  wrote {f}");
    }
    Ok(())
}

fn two_process(
    cli: &Cli,
    controller: ControllerKind,
    fence_action: Option<FenceAction>,
) -> Result<()> {
    let speed = Speed::parse(&cli.speed).ok_or_else(|| {
        usage(format!(
            "--speed {}: allowed `max` or a factor in (0, 1e6]",
            cli.speed
        ))
    })?;
    let bin_dir = std::env::current_exe()
        .context("locating balloon-sitl")?
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let gcs = balloon_autopilot::mav::endpoint::gcs_or_default(&cli.gcs);
    let opts = TwoProcessOptions {
        bin_dir,
        mission: cli.mission.clone(),
        config: cli.config.clone(),
        controller,
        fence_action,
        out: cli.out.clone(),
        speed,
        max_time_s: cli.max_time,
        tail_s: cli.tail.max(0.0),
        start: !cli.no_start,
        stay: cli.stay || cli.no_start || speed == Speed::Factor(1.0),
        gcs,
        sim_port: cli.sim_port,
        faults: cli.faults.clone(),
    };
    if opts.stay {
        eprintln!(
            "balloon-sitl: running until Ctrl-C (or --max-time {} s of flight); ground stations: {}",
            opts.max_time_s,
            opts.gcs.join(" ")
        );
    }
    let runtime = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    let result = runtime.block_on(run_two_process(&opts))?;
    let name = cli
        .mission
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    println!("{name}: two processes, ended: {:?}", result.end);
    report(&name, &result.run, &cli.out, !cli.no_plots)?;
    println!("  wrote {}", cli.out.join("autopilot.tlog").display());
    Ok(())
}

/// One seeded variation of the configuration.
fn vary(base: &Config, seed: u64) -> Config {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut cfg = base.clone();
    let wind_scale: f64 = rng.random_range(0.5..1.5);
    for row in &mut cfg.wind.profile {
        row[1] *= wind_scale;
        row[2] *= wind_scale;
    }
    cfg.wind.turbulence.enabled = true;
    cfg.wind.turbulence.seed = seed;
    cfg.thermal.absorptivity *= rng.random_range(0.7..1.3);
    cfg.thermal.external_coefficient_wm2k *= rng.random_range(0.7..1.3);
    cfg.sensors.seed = seed.wrapping_mul(31).wrapping_add(7);
    cfg.atmosphere =
        balloon_sim::atmosphere::Atmosphere::non_standard(rng.random_range(-5.0..5.0), 1.0);
    cfg
}

fn batch(
    base: &Config,
    items: &[balloon_flight::mission::MissionItem],
    name: &str,
    opts: &RunOptions,
    n: usize,
    seed: u64,
    out: &Path,
) -> Result<()> {
    if n == 0 || n > 10_000 {
        return Err(usage(format!(
            "--batch {n} is out of range: allowed [1, 10000]"
        )));
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let bar = ProgressBar::new(n as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} runs, eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let rows: Vec<Result<String>> = (0..n)
        .into_par_iter()
        .map(|i| {
            let s = seed.wrapping_add(i as u64);
            let cfg = vary(base, s);
            let run = run_in_process(&cfg, items.to_vec(), name, opts)
                .map_err(|e| anyhow::anyhow!("run {i}: {e}"))?;
            bar.inc(1);
            let m = &run.summary;
            let reached = m
                .targets
                .iter()
                .filter(|t| t.reached_at_s.is_some())
                .count();
            let max_over = m.targets.iter().map(|t| t.overshoot_m).fold(0.0, f64::max);
            Ok(format!(
                "{i},{s},{},{},{:.1},{:.2},{:.4},{:.3},{:.1},{:.2},{},{},{:.1}",
                m.completed,
                m.burst,
                m.sim_time_s,
                m.max_dp_pa,
                m.max_blower_flow_kgs,
                m.max_vertical_speed_ms,
                m.max_cable_tension_n,
                m.max_pod_angle_deg,
                reached,
                m.targets.len(),
                max_over
            ))
        })
        .collect();
    bar.finish_and_clear();
    let path = out.join("batch.csv");
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&path)
            .with_context(|| format!("cannot create {}", path.display()))?,
    );
    writeln!(
        f,
        "run,seed,completed,burst,sim_time_s,max_dp_pa,max_blower_flow_kgs,max_vertical_speed_ms,\
max_cable_tension_n,max_pod_angle_deg,targets_reached,targets,max_overshoot_m"
    )?;
    let mut failures = 0;
    for r in rows {
        match r {
            Ok(line) => writeln!(f, "{line}")?,
            Err(e) => {
                failures += 1;
                eprintln!("balloon-sitl: {e:#}");
            }
        }
    }
    f.flush()?;
    println!("wrote {} ({} runs, {failures} failed)", path.display(), n);
    Ok(())
}
