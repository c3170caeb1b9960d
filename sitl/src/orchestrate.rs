//! The two-process SITL run behind `balloon-sitl` (without `--in-process`): the simulator
//! and the autopilot as separate processes talking MAVLink over UDP in lockstep, exactly as
//! a user runs them by hand, and this process as a ground station that starts the mission
//! and watches it.
//!
//! # What a run does
//! 1. Writes `DIR/params.txt` (the controller choice as `CTRL_KIND`) and starts
//!    `balloon-autopilot` with the simulator link on `udpin:127.0.0.1:SIM_PORT`, this
//!    process's control link, the user's ground-station endpoints (default
//!    `udpout:127.0.0.1:14550` and `:14540`), the mission preloaded, the telemetry log
//!    `DIR/autopilot.tlog` (of the control link) and the flight log `DIR/autopilot.csv`.
//! 2. Waits for the autopilot's HEARTBEAT; unless told not to, arms it and starts the
//!    mission (COMMAND_LONG, retried until acknowledged). Both happen before the simulator
//!    exists, so the flight starts at simulated time 0 as in the in-process run.
//! 3. Starts `balloon-sim link` (truth CSV `DIR/sim.csv`) at the requested speed, with the
//!    staged faults (`--fault`), if any.
//! 4. Watches telemetry (MISSION_CURRENT, GLOBAL_POSITION_INT, STATUSTEXT) until the
//!    mission is complete and the tail has been flown, the time limit, a burst (the
//!    simulator exits), Ctrl-C, or a process dies. With `stay` it ignores completion and
//!    runs until Ctrl-C or the time limit (for a ground station at real-time speed).
//! 5. Stops both processes (SIGINT, then SIGKILL after a grace period), joins the two
//!    records ([`crate::in_process::join_records`]) up to completion + tail, and returns the
//!    time series and summary the in-process run would have produced.
//!
//! Each process's stderr goes to `DIR/autopilot.log` / `DIR/sim.log`.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use tokio::process::{Child, Command};

use crate::in_process::{Run, completion_time_s, join_records, summarise};
use crate::report::CsvTable;
use balloon_autopilot::mav::client::{Command as VehicleCommand, GroundClient};
use balloon_flight::control::ControllerKind;

/// Simulator speed: a factor of real time, or as fast as the autopilot answers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    Factor(f64),
    Max,
}

impl Speed {
    /// `max` or a positive finite factor (1 = real time), at most 1e6.
    pub fn parse(s: &str) -> Option<Self> {
        if s == "max" {
            return Some(Self::Max);
        }
        s.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && *x > 0.0 && *x <= 1e6)
            .map(Self::Factor)
    }

    fn arg(self) -> String {
        match self {
            Self::Max => "max".into(),
            Self::Factor(x) => x.to_string(),
        }
    }
}

/// How a two-process run is set up.
#[derive(Debug, Clone)]
pub struct TwoProcessOptions {
    /// Where `balloon-autopilot` and `balloon-sim` are.
    pub bin_dir: PathBuf,
    pub mission: PathBuf,
    /// Simulator configuration (TOML), given to both processes.
    pub config: Option<PathBuf>,
    pub controller: ControllerKind,
    /// `GF_ACTION` for a mission file with a geofence (`None`: the vehicle's default).
    pub fence_action: Option<balloon_flight::autopilot::FenceAction>,
    pub out: PathBuf,
    pub speed: Speed,
    /// Stop after this much simulated time, s.
    pub max_time_s: f64,
    /// Keep flying this long after the mission completes, s.
    pub tail_s: f64,
    /// Arm and start the mission (otherwise a ground station does it).
    pub start: bool,
    /// Run until Ctrl-C or the time limit, whatever the mission does.
    pub stay: bool,
    /// Ground-station endpoints of the autopilot, besides this process's control link.
    pub gcs: Vec<String>,
    /// UDP port of the simulator link on 127.0.0.1.
    pub sim_port: u16,
    /// Staged hardware faults, `KIND@START_S[..END_S][:FLOW_KGS]`, given to `balloon-sim
    /// link --fault` (`balloon_sim::faults`).
    pub faults: Vec<String>,
    /// Weather file given to `balloon-sim link --weather` (`balloon_sim::weather`).
    pub weather: Option<PathBuf>,
}

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EndReason {
    Completed,
    TimeLimit,
    SimulatorExited,
    Interrupted,
}

/// Wall time to wait for the autopilot's first heartbeat.
const HEARTBEAT_WAIT: Duration = Duration::from_secs(30);
/// Wall time without any message from the autopilot after which the run is abandoned.
const SILENCE_LIMIT: Duration = Duration::from_secs(30);
/// Grace between SIGINT and SIGKILL when stopping a process.
const STOP_GRACE: Duration = Duration::from_secs(5);

fn bin(dir: &Path, name: &str) -> Result<PathBuf> {
    let path = dir.join(name);
    if path.is_file() {
        Ok(path)
    } else {
        bail!(
            "{} not found: build both binaries with `cargo build --release --workspace`",
            path.display()
        )
    }
}

/// Starts `cmd` with no stdin and its stdout and stderr both into `log`; killed if dropped.
fn spawn_logged(cmd: &mut Command, log: &Path) -> Result<Child> {
    let f = std::fs::File::create(log).with_context(|| format!("creating {}", log.display()))?;
    let g = f.try_clone()?;
    cmd.stdin(Stdio::null())
        .stdout(Stdio::from(f))
        .stderr(Stdio::from(g))
        .kill_on_drop(true);
    let program = cmd.as_std().get_program().to_string_lossy().into_owned();
    cmd.spawn().with_context(|| format!("starting {program}"))
}

/// `t=T s: text` for every event line of the autopilot's log.
fn flight_events(log: &Path) -> Vec<String> {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| l.strip_prefix(balloon_autopilot::mav::server::EVENT_PREFIX))
        .map(|rest| format!("t={rest}"))
        .collect()
}

/// The last non-empty line of a child's log (its error message, when it failed).
fn last_line(log: &Path) -> String {
    std::fs::read_to_string(log)
        .ok()
        .and_then(|t| {
            t.lines()
                .rev()
                .find(|l| !l.trim().is_empty())
                .map(str::to_string)
        })
        .unwrap_or_else(|| "no output".into())
}

/// SIGINT, then SIGKILL if the process has not exited after [`STOP_GRACE`].
async fn stop(child: &mut Child) {
    if let Ok(Some(_)) = child.try_wait() {
        return;
    }
    #[cfg(unix)]
    if let Some(pid) = child.id().and_then(|p| i32::try_from(p).ok()) {
        // SAFETY: kill(2) on a child we spawned and have not reaped (try_wait above).
        unsafe {
            libc::kill(pid, libc::SIGINT);
        }
        if tokio::time::timeout(STOP_GRACE, child.wait()).await.is_ok() {
            return;
        }
    }
    let _ = child.kill().await;
}

/// The result of a two-process run: the joined record and summary, and how it ended.
#[derive(Debug, Clone)]
pub struct TwoProcessRun {
    pub run: Run,
    pub end: EndReason,
}

/// Runs the simulator and the autopilot as two processes (see the module doc).
pub async fn run_two_process(opts: &TwoProcessOptions) -> Result<TwoProcessRun> {
    let autopilot_bin = bin(&opts.bin_dir, "balloon-autopilot")?;
    let sim_bin = bin(&opts.bin_dir, "balloon-sim")?;
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("creating {}", opts.out.display()))?;
    let out = |name: &str| opts.out.join(name);
    let mut params = format!("CTRL_KIND {}\n", opts.controller.code());
    if let Some(a) = opts.fence_action {
        params.push_str(&format!("GF_ACTION {}\n", a.code()));
    }
    std::fs::write(out("params.txt"), params).context("writing params.txt")?;
    for stale in ["sim.csv", "autopilot.csv", "autopilot.tlog"] {
        let _ = std::fs::remove_file(out(stale));
    }

    let mut control = GroundClient::open()
        .await
        .context("opening the control link")?;
    let control_port = control.local_port();

    let mut ap_cmd = Command::new(&autopilot_bin);
    ap_cmd
        .arg("--sim")
        .arg(format!("udpin:127.0.0.1:{}", opts.sim_port))
        .arg("--gcs")
        .arg(format!("udpout:127.0.0.1:{control_port}"));
    for g in &opts.gcs {
        ap_cmd.arg("--gcs").arg(g);
    }
    ap_cmd
        .arg("--params")
        .arg(out("params.txt"))
        .arg("--mission")
        .arg(&opts.mission)
        .arg("--tlog")
        .arg(out("autopilot.tlog"))
        .arg("--flight-log")
        .arg(out("autopilot.csv"));
    if let Some(c) = &opts.config {
        ap_cmd.arg("--config").arg(c);
    }
    let mut autopilot = spawn_logged(&mut ap_cmd, &out("autopilot.log"))?;

    let waited = Instant::now();
    while control.vehicle().is_none() {
        if let Ok(Some(status)) = autopilot.try_wait() {
            bail!(
                "balloon-autopilot exited ({status}) before its first heartbeat: {} (log: {})",
                last_line(&out("autopilot.log")),
                out("autopilot.log").display()
            );
        }
        if waited.elapsed() > HEARTBEAT_WAIT {
            stop(&mut autopilot).await;
            bail!("no heartbeat from balloon-autopilot within {HEARTBEAT_WAIT:?}");
        }
        control.pump(Duration::from_millis(100)).await;
    }
    // Finer progress than the default rates (wall clock): completion and time are seen
    // within a few tenths of a second of wall time.
    control
        .command(VehicleCommand::FastProgress { interval_s: 0.1 })
        .await
        .context("asking for progress telemetry")?;
    if opts.start {
        control
            .command(VehicleCommand::Arm)
            .await
            .context("arming")?;
        control
            .command(VehicleCommand::MissionStart)
            .await
            .context("starting the mission")?;
    }

    let mut sim_cmd = Command::new(&sim_bin);
    sim_cmd
        .arg("link")
        .arg("--connect")
        .arg(format!("127.0.0.1:{}", opts.sim_port))
        .arg("--speed")
        .arg(opts.speed.arg())
        .arg("--out")
        .arg(out("sim.csv"));
    if let Some(c) = &opts.config {
        sim_cmd.arg("--config").arg(c);
    }
    for f in &opts.faults {
        sim_cmd.arg("--fault").arg(f);
    }
    if let Some(w) = &opts.weather {
        sim_cmd.arg("--weather").arg(w);
    }
    let started = Instant::now();
    let mut sim = spawn_logged(&mut sim_cmd, &out("sim.log"))?;

    let interrupted = tokio::signal::ctrl_c();
    tokio::pin!(interrupted);
    // Progress on a terminal only (indicatif draws nothing when stderr is not one).
    let bar = indicatif::ProgressBar::new_spinner();
    let end = loop {
        tokio::select! {
            _ = &mut interrupted => break EndReason::Interrupted,
            () = control.pump(Duration::from_millis(200)) => {}
        }
        let w = control.watch();
        bar.set_message(format!(
            "flight t = {:.0} s, altitude {:.0} m, mission item {}/{}, {:.0}x real time",
            w.time_s,
            w.altitude_m,
            w.mission_item.0,
            w.mission_item.1,
            w.time_s / started.elapsed().as_secs_f64().max(1e-3)
        ));
        bar.tick();
        if !opts.stay
            && let Some(t) = w.completed_at_s
            && w.time_s >= t + opts.tail_s
        {
            break EndReason::Completed;
        }
        if w.time_s >= opts.max_time_s {
            break EndReason::TimeLimit;
        }
        if let Ok(Some(_)) = sim.try_wait() {
            break EndReason::SimulatorExited;
        }
        if let Ok(Some(status)) = autopilot.try_wait() {
            stop(&mut sim).await;
            bail!(
                "balloon-autopilot exited ({status}) during the flight: {} (log: {})",
                last_line(&out("autopilot.log")),
                out("autopilot.log").display()
            );
        }
        if w.last_heard.is_some_and(|t| t.elapsed() > SILENCE_LIMIT) {
            stop(&mut sim).await;
            stop(&mut autopilot).await;
            bail!("balloon-autopilot went silent for {SILENCE_LIMIT:?}");
        }
    };
    bar.finish_and_clear();
    let wall_time_s = started.elapsed().as_secs_f64();
    stop(&mut sim).await;
    stop(&mut autopilot).await;

    let sim_table = CsvTable::read(out("sim.csv"))?;
    let ap_table = CsvTable::read(out("autopilot.csv"))?;
    let completed_at = completion_time_s(&ap_table);
    let until = match (opts.stay, completed_at) {
        (false, Some(t)) => (t + opts.tail_s).min(opts.max_time_s),
        _ => opts.max_time_s,
    };
    let series = join_records(&sim_table, &ap_table, until)?;
    let name = opts
        .mission
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut summary = summarise(&series, opts.controller, &name);
    summary.completed = completed_at.is_some();
    summary.burst = sim_table
        .column("phase")
        .and_then(|p| p.last().copied())
        .is_some_and(|p| p == 3.0);
    summary.wall_time_s = wall_time_s;
    // Events with their exact flight time from the autopilot's event log; the STATUSTEXTs
    // seen on the control link (times only to the telemetry rate) if the log has none.
    let logged = flight_events(&out("autopilot.log"));
    let seen = control.take_events();
    summary.events = if logged.is_empty() { seen } else { logged };
    let cfg = balloon_sim::config::Config::load_or_default(opts.config.as_deref())
        .context("reading the simulator configuration")?;
    if let Some(t) =
        crate::in_process::termination_from_records(&sim_table, &ap_table, &cfg, &summary.events)
    {
        summary.extra.insert("termination".into(), t);
    }
    let flown_s = sim_table
        .column("time_s")
        .and_then(|t| t.last().copied())
        .unwrap_or(0.0);
    let extra = &mut summary.extra;
    extra.insert("mode".into(), serde_json::json!("two-process"));
    extra.insert("speed".into(), serde_json::json!(opts.speed.arg()));
    extra.insert(
        "speedup".into(),
        serde_json::json!(flown_s / wall_time_s.max(1e-9)),
    );
    extra.insert("sim_time_flown_s".into(), serde_json::json!(flown_s));
    extra.insert("end".into(), serde_json::json!(format!("{end:?}")));
    extra.insert(
        "tlog".into(),
        serde_json::json!(out("autopilot.tlog").display().to_string()),
    );
    Ok(TwoProcessRun {
        run: Run {
            series,
            summary,
            launch_deg: (cfg.launch.latitude_deg, cfg.launch.longitude_deg),
        },
        end,
    })
}
