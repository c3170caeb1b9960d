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
//! `--batch N` runs N seeded variations (wind, thermal, sensors, atmosphere, blower,
//! launch fill: `balloon_sitl::batch`) on every core (`--jobs J` to limit the threads) and
//! writes one row per run to `DIR/batch.csv` and `DIR/batch.parquet` (each target reached,
//! or out of reach with the altitude held and why), `DIR/batch.json` (what batch this is),
//! the report `DIR/batch_report.{json,md}` (quantiles, exceedances with their upper
//! bounds; also printed) and histograms of the maximum dp and the arrival times.
//! `--shard I/C` (0-based) flies only the I-th of C shares of the runs, with the seeds they
//! have in the whole batch; `balloon-sitl merge DIR... --out DIR` joins the shards'
//! directories into the whole batch's files (`docs/performance.md`, "Batches on a
//! cluster"). `--vary SEED` flies one of those variations alone and writes its full
//! outputs.
//!
//! Exit codes: 0 flown (completed or not, see summary.json), 2 bad input, 1 failure.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use balloon_cli::{exit_with, usage, usage_of};
use balloon_flight::autopilot::FenceAction;
use balloon_flight::control::ControllerKind;
use balloon_flight::mission::read_file;
use balloon_sim::config::Config;
use balloon_sitl::in_process::{Run, RunOptions, run_in_process_fenced, write_outputs};
use balloon_sitl::orchestrate::{Speed, TwoProcessOptions, run_two_process};
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};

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
    #[arg(long, default_value_t = 100_000.0)]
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
    /// In-process: the sun feed-forward's gain `CTL_SUN_FF`, K/deg (0 off, the vehicle's
    /// default; docs/control.md section 7). Two-process: set the parameter instead.
    #[arg(long)]
    sun_ff: Option<f64>,
    /// Run this many seeded variations in parallel and write DIR/batch.csv, batch.parquet,
    /// batch.json and batch_report.{json,md}.
    #[arg(long)]
    batch: Option<usize>,
    /// With --batch: fly only shard I of C (0-based, I in [0, C)), the same seeds as in the
    /// whole batch; join the shards with `balloon-sitl merge`.
    #[arg(long, requires = "batch")]
    shard: Option<String>,
    /// With --batch: threads to fly the runs on, [1, 1024]. Default: every core.
    #[arg(long, requires = "batch")]
    jobs: Option<usize>,
    /// Seed of the batch variations.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Stage a hardware fault in the simulator, `KIND@START_S[..END_S][:FLOW_KGS]`
    /// (repeatable; gnss-loss, blower-stuck, blower-off, blower-reversed, imu-loss): for testing the
    /// failsafes, in-process and two-process alike.
    #[arg(long = "fault")]
    faults: Vec<String>,
    /// Fly the one batch variation of this seed (row `seed - first seed` of a batch) and
    /// write its full outputs, to look into a row of batch.csv.
    #[arg(long, conflicts_with = "batch")]
    vary: Option<u64>,
    /// Weather file for the simulator: a University of Wyoming TEXT:LIST sounding or a
    /// GRIB2 forecast (u, v, t, gh on isobaric levels), recognised by content; replaces the
    /// config's `[weather] file`. Default: the standard atmosphere and the `[wind]` table.
    #[arg(long)]
    weather: Option<PathBuf>,
}

/// `balloon-sitl merge DIR... --out DIR`.
#[derive(Parser)]
#[command(
    name = "balloon-sitl merge",
    about = "Joins the directories of a batch's shards (--batch N --shard I/C) into the whole batch's batch.csv, batch.parquet, batch.json, report and histograms"
)]
struct MergeCli {
    /// The shards' output directories (each with batch.json and batch.parquet).
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Skip the PNG histograms.
    #[arg(long)]
    no_plots: bool,
}

fn main() {
    // A command-line tool: when the reader of stdout goes away (`balloon-sitl ... | head`),
    // end quietly as other Unix tools do instead of panicking in `println!`. The files are
    // written before the summary is printed. (Rust ignores SIGPIPE by default; the
    // children of a two-process run get the default back from `Command` and set their own.)
    // SAFETY: called first in main, before any thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let args: Vec<std::ffi::OsString> = std::env::args_os().collect();
    // `merge` as the first argument is the subcommand (a mission file is a path with an
    // extension, `merge.plan`, never the bare word).
    let result = if args.get(1).is_some_and(|a| a == "merge") {
        let mut merge_args = vec![std::ffi::OsString::from("balloon-sitl merge")];
        merge_args.extend(args[2..].iter().cloned());
        merge(&MergeCli::parse_from(merge_args))
    } else {
        run(&Cli::parse())
    };
    if let Err(e) = result {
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
    if let Some(w) = &cli.weather {
        cfg.set_weather_file(w).map_err(|e| usage_of(&e))?;
    }
    for warning in cfg.check_weather().map_err(|e| usage_of(&e))? {
        eprintln!("balloon-sitl: warning: {warning}");
    }
    if let Some(w) = &cfg.weather.data {
        eprintln!("balloon-sitl: weather: {}", w.describe());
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
    let max_ff = balloon_flight::control::sun::MAX_GAIN_K_PER_DEG;
    if let Some(g) = cli.sun_ff
        && !(g.is_finite() && (0.0..=max_ff).contains(&g))
    {
        return Err(usage(format!(
            "--sun-ff {g} is out of range: allowed [0, {max_ff}] K/deg"
        )));
    }
    let file = read_file(&cli.mission).map_err(|e| usage_of(&e))?;
    let (items, fence) = (file.items, file.fence);
    if !cli.in_process {
        if cli.batch.is_some() || cli.vary.is_some() {
            return Err(usage("--batch and --vary run in-process: add --in-process"));
        }
        if cli.sun_ff.is_some() {
            return Err(usage(
                "--sun-ff runs in-process: two-process, set the vehicle's CTL_SUN_FF parameter",
            ));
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
        sun_ff_k_per_deg: cli.sun_ff.unwrap_or(0.0),
        ..RunOptions::default()
    };
    if let Some(n) = cli.batch {
        if n == 0 || n > balloon_sitl::batch::run::MAX_RUNS {
            return Err(usage(format!(
                "--batch {n} is out of range: allowed [1, {}]",
                balloon_sitl::batch::run::MAX_RUNS
            )));
        }
        let shard = cli
            .shard
            .as_deref()
            .map(|s| balloon_sitl::batch::shard::Shard::parse(s, n))
            .transpose()
            .map_err(|e| usage_of(&e))?;
        let jobs = match cli.jobs {
            Some(j) => balloon_sitl::batch::run::check_jobs(j).map_err(|e| usage_of(&e))?,
            None => std::thread::available_parallelism().map_or(1, |n| n.get()),
        };
        let spec = balloon_sitl::batch::run::BatchSpec {
            base: &cfg,
            items: &items,
            name: &name,
            opts: &opts,
            runs: n,
            seed: cli.seed,
            shard,
        };
        return batch(&spec, jobs, &cli.out, !cli.no_plots);
    }
    if let Some(seed) = cli.vary {
        let d = balloon_sitl::batch::vary(&cfg, seed);
        let run = balloon_sitl::in_process::run_in_process_believing(
            &d.truth,
            &d.believed,
            items,
            fence,
            &name,
            &opts,
        )
        .map_err(|e| usage_of(&e))?;
        return report(&name, &run, &cli.out, !cli.no_plots);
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
        weather: cli.weather.clone(),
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

/// `--batch N [--shard I/C]`: the runs of the spec on `jobs` threads; writes the batch
/// directory and prints the tally and the report.
fn batch(
    spec: &balloon_sitl::batch::run::BatchSpec<'_>,
    jobs: usize,
    out: &Path,
    plots: bool,
) -> Result<()> {
    use std::io::IsTerminal;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let runs = spec.run_range();
    // A bar with an ETA on a terminal only: a log file (stderr not a tty) stays clean.
    let bar = if std::io::stderr().is_terminal() {
        let bar = ProgressBar::new(runs.len() as u64);
        bar.set_style(
            ProgressStyle::with_template(
                "{bar:40} {pos}/{len} runs, {elapsed_precise} elapsed, eta {eta}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        bar
    } else {
        ProgressBar::hidden()
    };
    let started = std::time::Instant::now();
    let (manifest, rows, times) =
        balloon_sitl::batch::run::fly(spec, jobs, &|| bar.inc(1)).map_err(|e| usage_of(&e))?;
    let wall_s = started.elapsed().as_secs_f64();
    bar.finish_and_clear();
    for f in &manifest.failed {
        eprintln!("balloon-sitl: run {}: {}", f.run, f.error);
    }
    let files = balloon_sitl::batch::run::write_batch(out, &manifest, &rows, plots)?;
    let sim_s: f64 = rows.iter().map(|r| r.sim_time_s).sum();
    println!(
        "{} runs {}..{} of {} (shard {}) on {jobs} threads in {wall_s:.1} s wall ({:.0} s simulated, {:.0}x)",
        runs.len(),
        runs.start,
        runs.end,
        spec.runs,
        manifest.shard_name(),
        sim_s,
        sim_s / wall_s.max(1e-9)
    );
    let cpu_s: f64 = times.run_cpu_s.iter().sum();
    let per_thread: Vec<String> = times
        .thread_cpu_s
        .iter()
        .map(|t| format!("{t:.1}"))
        .collect();
    println!(
        "  CPU in runs {cpu_s:.1} s ({:.2} s a run; per thread {} s): balance {:.1} %, wall efficiency {:.1} % (CPU / (threads x wall); below the balance when the threads waited for a core)",
        cpu_s / times.run_cpu_s.len().max(1) as f64,
        per_thread.join(" / "),
        100.0 * times.balance(),
        100.0 * cpu_s / (jobs as f64 * wall_s.max(1e-9))
    );
    print_batch(&files, &rows, manifest.failed.len())
}

/// The tally, the report and the files of a written batch directory.
fn print_batch(
    files: &balloon_sitl::batch::run::BatchFiles,
    rows: &[balloon_sitl::batch::BatchRow],
    failures: usize,
) -> Result<()> {
    use balloon_sitl::batch;
    let over = rows
        .iter()
        .filter(|r| r.max_dp_pa > files.report.dp_limit_pa)
        .count();
    let max_dp = rows.iter().map(|r| r.max_dp_pa).fold(f64::MIN, f64::max);
    println!(
        "wrote {} ({} runs, {failures} failed): max truth dp {max_dp:.1} Pa, {over} runs above {:.0} Pa, {} burst, {} completed",
        files.csv.display(),
        rows.len(),
        files.report.dp_limit_pa,
        rows.iter().filter(|r| r.burst).count(),
        rows.iter().filter(|r| r.completed).count()
    );
    for k in 0..batch::MAX_TARGETS {
        let ts: Vec<&batch::TargetOutcome> = rows.iter().filter_map(|r| r.targets.get(k)).collect();
        if let Some(t0) = ts.first() {
            let count = |s: &str| ts.iter().filter(|t| t.status() == s).count();
            println!(
                "  target {} ({:.0} m): commanded {}, reached {}, out of reach (reported) {}, not reached without a report {}",
                k + 1,
                t0.altitude_m,
                ts.len(),
                count("reached"),
                count("out_of_reach"),
                count("not_reached")
            );
        }
    }
    println!("\n{}", files.report.markdown());
    for p in [
        &files.parquet,
        &files.manifest,
        &files.report_json,
        &files.report_md,
    ]
    .into_iter()
    .chain(&files.histograms)
    {
        println!("  wrote {}", p.display());
    }
    Ok(())
}

/// `balloon-sitl merge DIR... --out DIR`.
fn merge(cli: &MergeCli) -> Result<()> {
    let (manifest, rows) = balloon_sitl::batch::run::merge(&cli.dirs).map_err(|e| usage_of(&e))?;
    let files = balloon_sitl::batch::run::write_batch(&cli.out, &manifest, &rows, !cli.no_plots)?;
    println!(
        "merged {} shard directories: {} runs of {} from seed {}",
        cli.dirs.len(),
        rows.len(),
        manifest.runs,
        manifest.seed
    );
    print_batch(&files, &rows, manifest.failed.len())
}
