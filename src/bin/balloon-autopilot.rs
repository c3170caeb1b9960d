//! `balloon-autopilot`: the autopilot process. MAVLink 2 over UDP to ground stations and
//! API clients, and the simulator (HIL) link.
//!
//! Defaults follow PX4 SITL: `udpout:127.0.0.1:14550` (GCS), `udpout:127.0.0.1:14540`
//! (offboard API), simulator on `udpin:0.0.0.0:4560`. `--instance N` adds N to every port and
//! to the system id. Exit codes: 0 clean shutdown (SIGINT/SIGTERM), 2 bad arguments or
//! files, 1 other failures.
//!
//! `balloon-autopilot mission check FILE` validates a mission file offline and prints what
//! the vehicle would fly (exit 0), or names the item and the reason (exit 2).
//!
//! Missions at start: `--mission FILE` loads FILE (and, with `--mission-store`, writes it to
//! the store); otherwise the store's mission, if any, is restored with its current item. A
//! damaged or invalid store is reported (stderr and STATUSTEXT) and ignored: the vehicle
//! starts without a mission.
//!
//! Signing: `--signing-key FILE` keeps the MAVLink 2 signing key (64 hex characters, mode
//! 0600) and `FILE.timestamp`. A missing file is no key yet (SETUP_SIGNING on a link marked
//! `?signing-setup` may set one); a file that is not a key stops the start (exit 2, naming the
//! file and the format, never its content). The key is never printed.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use balloon_autopilot::mav::Endpoint;
use balloon_autopilot::mav::StatusSeverity;
use balloon_autopilot::mav::server::{ServerConfig, SigningFiles, Vehicle};
use balloon_autopilot::storage::mission::{self as store, StoredMission};
use balloon_autopilot::{storage, vehicle_file};
use balloon_cli::{exit_with, usage, usage_of};
use balloon_flight::autopilot::{Autopilot, Settings};
use balloon_flight::mission::formats::{FileError, FileFormat, read_file};
use balloon_flight::mission::{near_start_targets, validate_all};
use balloon_flight::params::ParamStore;
use balloon_flight::vehicle::VehicleParams;
use balloon_physics::vehicle::VehicleDescription;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "balloon-autopilot",
    version,
    about = "Balloon autopilot (MAVLink 2 over UDP)",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    /// Without a subcommand the autopilot runs.
    #[command(subcommand)]
    command: Option<Command>,
    /// Ground-station / API endpoint (repeatable): udpout:HOST:PORT, udpin:ADDR:PORT,
    /// tcpin:ADDR:PORT, tcpout:HOST:PORT or serial:DEVICE:BAUD (options after `?`:
    /// signing-setup, high-latency; udpout also bind=ADDR).
    /// Default: udpout:127.0.0.1:14550 and udpout:127.0.0.1:14540.
    #[arg(long = "gcs")]
    gcs: Vec<String>,
    /// Simulator link endpoint (where HIL_SENSOR arrives).
    #[arg(long, default_value = "udpin:0.0.0.0:4560")]
    sim: String,
    /// Offsets ports and system id for several vehicles on one machine.
    #[arg(long, default_value_t = 0)]
    instance: u16,
    /// Parameter file (NAME value lines), read at start and rewritten atomically on set.
    #[arg(long)]
    params: Option<PathBuf>,
    /// Configuration whose vehicle sections ([envelope], [gas], [pod], [blower], [launch])
    /// the autopilot starts from (TOML; a simulator configuration works as it is).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Telemetry log (.tlog) of the first ground-station link.
    #[arg(long)]
    tlog: Option<PathBuf>,
    /// The tlog's clock: `wall` (default: when each frame was sent or received) or `flight`
    /// (the opening time plus the flight time of the sensor clock: a lockstep run at 1000x
    /// gives a tlog as long as the flight). See docs/mavlink.md.
    #[arg(long, value_enum, default_value_t = TlogClockArg::Wall)]
    tlog_clock: TlogClockArg,
    /// Mission file (.plan or .waypoints) to preload; takes precedence over the store.
    #[arg(long)]
    mission: Option<PathBuf>,
    /// Flight log: CSV of the autopilot's estimates and commands, one row per second of
    /// flight time (the simulator's clock in lockstep).
    #[arg(long)]
    flight_log: Option<PathBuf>,
    /// Flight log as PX4 ULog (pyulog, PlotJuggler, Flight Review): the same rows stamped
    /// with flight time, and the vehicle's events.
    #[arg(long)]
    ulog: Option<PathBuf>,
    /// Mission store: the mission and its current item, restored at start and rewritten
    /// atomically whenever an upload, a clear or the current item changes them.
    #[arg(long)]
    mission_store: Option<PathBuf>,
    /// MAVLink 2 signing key file: 64 hexadecimal characters (32 bytes), written with mode
    /// 0600 by SETUP_SIGNING; its timestamp is kept in FILE.timestamp. With a key, every
    /// ground-link frame is signed and unsigned or badly signed input is dropped (HEARTBEAT and
    /// RADIO_STATUS excepted). A missing file: no key until SETUP_SIGNING sets one on a link
    /// marked `?signing-setup`.
    #[arg(long)]
    signing_key: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Command {
    /// Mission files.
    #[command(subcommand)]
    Mission(MissionCommand),
}

#[derive(Subcommand)]
enum MissionCommand {
    /// Validate a .plan or QGC WPL 110 file offline and print what the vehicle would fly.
    Check {
        /// The mission file.
        file: PathBuf,
        /// Configuration whose vehicle sets home, ground and ceiling (TOML vehicle sections).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Parameter file (NAME value lines), e.g. MIS_ACCEPT.
        #[arg(long)]
        params: Option<PathBuf>,
    },
}

/// `--tlog-clock`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum TlogClockArg {
    Wall,
    Flight,
}

fn offset(e: &str, n: u16) -> Result<Endpoint> {
    let mut ep: Endpoint = e.parse().map_err(|err| usage(format!("{e}: {err}")))?;
    // A serial device has no port: it is the same device whatever the instance.
    if let Some(port) = ep.port_mut()
        && *port != 0
    {
        *port = port
            .checked_add(n)
            .ok_or_else(|| usage(format!("{e}: port + instance > 65535")))?;
    }
    Ok(ep)
}

#[tokio::main]
async fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match &cli.command {
        Some(Command::Mission(MissionCommand::Check {
            file,
            config,
            params,
        })) => check(file, config.as_deref(), params.as_deref()),
        None => run(cli).await,
    };
    if let Err(e) = result {
        exit_with("balloon-autopilot", &e);
    }
}

async fn run(cli: Cli) -> Result<()> {
    let gcs_urls = balloon_autopilot::mav::endpoint::gcs_or_default(&cli.gcs);
    let gcs = gcs_urls
        .iter()
        .map(|u| offset(u, cli.instance))
        .collect::<Result<Vec<_>>>()?;
    let sim = offset(&cli.sim, cli.instance)?;
    let sim_url = sim.to_string();
    let gcs_text = gcs
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(" ");
    let system_id = u8::try_from(1 + cli.instance)
        .ok()
        .filter(|id| *id < 255)
        .ok_or_else(|| usage(format!("--instance {}: allowed [0, 253]", cli.instance)))?;

    let (vehicle, params, mut ap) = autopilot(cli.config.as_deref(), cli.params.as_deref())?;
    let mut warnings = Vec::new();
    if let Some(m) = &cli.mission {
        let file = balloon_flight::mission::read_file(m).map_err(|e| usage_of(&e))?;
        for w in &file.warnings {
            warnings.push(format!("{}: {w}", m.display()));
        }
        // Every invalid item at once, with its place in the file.
        validate_all(&file.items, &ap.limits())
            .map_err(|errors| usage(FileError::invalid(m, &file, errors).to_string()))?;
        ap.set_mission(file.items)
            .map_err(|e| usage(format!("{}: {e}", m.display())))?;
        // A `.plan`'s geoFence; a WPL file has none (and then the stored fence, if any, stays).
        if !file.fence.is_empty() {
            ap.replace_fence(file.fence)
                .map_err(|e| usage(format!("{}: geoFence: {e}", m.display())))?;
        }
        if let Some(path) = &cli.mission_store {
            let mission = StoredMission {
                items: ap.mission_items().to_vec(),
                current: 0,
            };
            if let Err(e) = store::save(path, &mission) {
                warnings.push(format!("{e}: uploads will not survive a restart"));
            }
        }
    } else if let Some(path) = &cli.mission_store {
        match store::load(path) {
            Ok(None) => {}
            Ok(Some(stored)) if stored.items.is_empty() => {}
            Ok(Some(stored)) => {
                let n = stored.items.len();
                match ap.set_mission(stored.items) {
                    Ok(()) => {
                        if stored.current > 0 {
                            let _ = ap.set_mission_current(stored.current);
                        }
                        eprintln!(
                            "balloon-autopilot: mission of {n} items restored from {}, current \
                             item {}",
                            path.display(),
                            ap.mission_current()
                        );
                    }
                    Err(e) => warnings.push(format!(
                        "mission store {}: {e}: ignored, no mission",
                        path.display()
                    )),
                }
            }
            Err(e) => warnings.push(format!("{e}: ignored, no mission")),
        }
    }
    let signing = match &cli.signing_key {
        Some(path) => {
            let loaded = storage::signing::load(path).map_err(|e| usage(with_sources(&e)))?;
            warnings.extend(loaded.warnings);
            let state = match &loaded.key {
                None => "no key yet (SETUP_SIGNING on a signing-setup link sets one)",
                Some(k) if k.is_disabled() => "off (all-zero key)",
                Some(_) => "on",
            };
            eprintln!(
                "balloon-autopilot: signing {state}, key file {}",
                path.display()
            );
            Some(SigningFiles {
                key_file: path.clone(),
                key: loaded.key,
                persisted_timestamp: loaded.timestamp,
            })
        }
        None => None,
    };
    if let Some(path) = cli.mission_store.as_deref().map(store::fence_path) {
        if ap.fence_items().is_empty() {
            match store::load(&path) {
                Ok(Some(stored)) if !stored.items.is_empty() => {
                    let n = stored.items.len();
                    match ap.replace_fence(stored.items) {
                        Ok(()) => eprintln!(
                            "balloon-autopilot: geofence of {n} items restored from {}",
                            path.display()
                        ),
                        Err(e) => warnings.push(format!(
                            "geofence store {}: {e}: ignored, no geofence",
                            path.display()
                        )),
                    }
                }
                Ok(_) => {}
                Err(e) => warnings.push(format!("{e}: ignored, no geofence")),
            }
        } else {
            let fence = StoredMission {
                items: ap.fence_items().to_vec(),
                current: 0,
            };
            if let Err(e) = store::save(&path, &fence) {
                warnings.push(format!("{e}: the geofence will not survive a restart"));
            }
        }
    }
    let cfg = ServerConfig {
        system_id,
        gcs,
        sim: Some(sim),
        param_file: cli.params.clone(),
        tlog: cli.tlog.clone(),
        tlog_flight_time: cli.tlog_clock == TlogClockArg::Flight,
        sim_timeout: Duration::from_secs(2),
        home_lat_deg: vehicle.launch.latitude_deg,
        home_lon_deg: vehicle.launch.longitude_deg,
        flight_log: cli.flight_log.clone(),
        ulog: cli.ulog.clone(),
        mission_store: cli.mission_store.clone(),
        signing,
    };
    let mut v = Vehicle::open(cfg, ap, params)
        .await
        .context("starting the vehicle")?;
    for w in warnings {
        eprintln!("balloon-autopilot: warning: {w}");
        v.notice(StatusSeverity::Warning, w);
    }
    eprintln!("balloon-autopilot: system {system_id}, GCS {gcs_text}, simulator {sim_url}");
    // On a worker thread, not in `block_on` on the main thread: the worker that sees the
    // simulator's datagram in epoll then runs the loop itself, instead of waking the main
    // thread for every lockstep exchange (a thread hand-off each way; docs/performance.md
    // "Lockstep").
    tokio::spawn(v.run(shutdown_signal()))
        .await
        .context("the vehicle's event loop panicked")?
}

/// The vehicle description, the parameters and the autopilot they make.
fn autopilot(
    config: Option<&std::path::Path>,
    params_file: Option<&std::path::Path>,
) -> Result<(VehicleDescription, ParamStore, Autopilot)> {
    let description = vehicle_file::load_or_default(config).map_err(|e| usage_of(&e))?;
    let vehicle = VehicleParams::from_description(&description);
    let settings = Settings::default();
    let mut params = ParamStore::from_settings(&vehicle, &settings);
    if let Some(path) = params_file {
        let problems = storage::params::load(&mut params, path)
            .map_err(|e| usage(format!("cannot read {}: {e}", path.display())))?;
        for p in problems {
            eprintln!("balloon-autopilot: {}: {p} (ignored)", path.display());
        }
    }
    let (vehicle, settings) = params.apply(&vehicle, &settings);
    Ok((description, params, Autopilot::new(vehicle, settings)))
}

/// `mission check FILE`: what the vehicle would fly, item by item, or the first error.
fn check(
    path: &std::path::Path,
    config: Option<&std::path::Path>,
    params: Option<&std::path::Path>,
) -> Result<()> {
    let (_, _, ap) = autopilot(config, params)?;
    let file = read_file(path).map_err(|e| usage(with_sources(&e)))?;
    for w in &file.warnings {
        println!("warning: {w}");
    }
    let limits = ap.limits();
    // Every invalid item, one line each.
    let plan = validate_all(&file.items, &limits)
        .map_err(|errors| usage(FileError::invalid(path, &file, errors).to_string()))?;
    let format = match file.format {
        FileFormat::QgcPlan => "QGroundControl .plan",
        FileFormat::QgcWpl => "QGC WPL 110",
    };
    println!(
        "{}: {format}, {} mission items",
        path.display(),
        file.items.len()
    );
    let exec = ap.settings().executor;
    println!(
        "vehicle: home {:.1} m AMSL, ground {:.1} m AMSL, ceiling {:.1} m AMSL; an altitude is \
         reached within {} m at under {} m/s vertical speed",
        limits.home_altitude_m,
        limits.min_altitude_m,
        limits.max_altitude_m,
        exec.acceptance_m,
        exec.settled_speed_mps
    );
    if let Some(home) = file.home
        && (home.altitude_m - limits.home_altitude_m).abs() > 0.5
    {
        println!(
            "note: the file's home is at {:.1} m AMSL, the vehicle's at {:.1} m AMSL: relative \
             altitudes are flown above the vehicle's home",
            home.altitude_m, limits.home_altitude_m
        );
    }
    if file.format == FileFormat::QgcWpl {
        println!(
            "note: row 0 (home) is not a mission item; MAVProxy `wp load` uploads it as item 0, \
             a NAV_WAYPOINT to the home altitude (docs/missions.md)"
        );
    }
    for (seq, (step, source)) in plan.steps().iter().zip(&file.sources).enumerate() {
        println!("{seq:>4}  {:<18} {}", source.to_string(), step.describe());
    }
    // Targets the vehicle is already at when the item starts (the same check the vehicle
    // makes on upload, where it is a STATUSTEXT).
    for near in near_start_targets(&plan, limits.home_altitude_m, exec.acceptance_m) {
        let at = file
            .sources
            .get(near.item)
            .map_or(String::new(), |s| format!("{s}: "));
        println!("warning: {at}{near}");
    }
    if plan.is_empty() {
        println!("(empty: uploading it clears the vehicle's mission)");
    }
    println!(
        "OK: {} items, valid for this vehicle; latitude/longitude are not flown (the balloon \
         drifts with the wind)",
        plan.len()
    );
    Ok(())
}

/// An error and its sources, `: `-separated (the file errors keep the OS reason as source).
fn with_sources(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}

/// Resolves on SIGINT or SIGTERM, so that logs are flushed either way.
async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        if let Ok(mut term) = signal(SignalKind::terminate()) {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
            }
            return;
        }
    }
    let _ = tokio::signal::ctrl_c().await;
}
