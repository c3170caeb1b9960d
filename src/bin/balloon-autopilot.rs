//! `balloon-autopilot`: the autopilot process. MAVLink 2 over UDP to ground stations and
//! API clients, and the simulator (HIL) link.
//!
//! Defaults follow PX4 SITL: `udpout:127.0.0.1:14550` (GCS), `udpout:127.0.0.1:14540`
//! (offboard API), simulator on `udpin:0.0.0.0:4560`. `--instance N` adds N to every port and
//! to the system id. Exit codes: 0 clean shutdown (SIGINT/SIGTERM), 2 bad arguments or
//! files, 1 other failures.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use balloon_autopilot::autopilot::{Autopilot, Settings};
use balloon_autopilot::mav::Endpoint;
use balloon_autopilot::mav::server::{ServerConfig, Vehicle};
use balloon_autopilot::params::ParamStore;
use balloon_autopilot::vehicle::VehicleParams;
use clap::Parser;

#[derive(Parser)]
#[command(
    name = "balloon-autopilot",
    version,
    about = "Balloon autopilot (MAVLink 2 over UDP)"
)]
struct Cli {
    /// Ground-station / API endpoint (repeatable): udpout:HOST:PORT or udpin:ADDR:PORT.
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
    /// Simulator configuration whose vehicle the autopilot starts from (TOML).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Telemetry log (.tlog) of the first ground-station link.
    #[arg(long)]
    tlog: Option<PathBuf>,
    /// Mission file (.plan or .waypoints) to preload.
    #[arg(long)]
    mission: Option<PathBuf>,
    /// Flight log: CSV of the autopilot's estimates and commands, one row per second of
    /// flight time (the simulator's clock in lockstep).
    #[arg(long)]
    flight_log: Option<PathBuf>,
}

#[derive(Debug)]
struct UsageError;
impl std::fmt::Display for UsageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("invalid input")
    }
}
impl std::error::Error for UsageError {}

fn usage(msg: String) -> anyhow::Error {
    anyhow::Error::new(UsageError).context(msg)
}

fn offset(e: &str, n: u16) -> Result<Endpoint> {
    let mut ep: Endpoint = e.parse().map_err(|err| usage(format!("{e}: {err}")))?;
    match &mut ep {
        Endpoint::UdpOut { port, .. } | Endpoint::UdpIn { port, .. } => {
            if *port != 0 {
                *port = port
                    .checked_add(n)
                    .ok_or_else(|| usage(format!("{e}: port + instance > 65535")))?;
            }
        }
    }
    Ok(ep)
}

#[tokio::main]
async fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
        .with_writer(std::io::stderr)
        .init();
    if let Err(e) = run(Cli::parse()).await {
        eprintln!("balloon-autopilot: error: {e:#}");
        let code = if e.downcast_ref::<UsageError>().is_some() {
            2
        } else {
            1
        };
        std::process::exit(code);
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

    let sim_cfg = balloon_sim::config::Config::load_or_default(cli.config.as_deref())
        .map_err(|e| usage(e.to_string()))?;
    let vehicle = VehicleParams::from_sim_config(&sim_cfg);
    let settings = Settings::default();
    let mut params = ParamStore::from_settings(&vehicle, &settings);
    if let Some(path) = &cli.params {
        match std::fs::read_to_string(path) {
            Ok(text) => {
                for p in params.load_text(&text) {
                    eprintln!("balloon-autopilot: {}: {p} (ignored)", path.display());
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(usage(format!("cannot read {}: {e}", path.display()))),
        }
    }
    let (vehicle, settings) = params.apply(&vehicle, &settings);
    let mut ap = Autopilot::new(vehicle, settings);
    if let Some(m) = &cli.mission {
        let items = balloon_autopilot::mission::load_file(m).map_err(|e| usage(e.to_string()))?;
        ap.set_mission(items)
            .map_err(|e| usage(format!("{}: {e}", m.display())))?;
    }
    let cfg = ServerConfig {
        system_id,
        gcs,
        sim: Some(sim),
        param_file: cli.params.clone(),
        tlog: cli.tlog.clone(),
        sim_timeout: Duration::from_secs(2),
        home_lat_deg: sim_cfg.launch.latitude_deg,
        home_lon_deg: sim_cfg.launch.longitude_deg,
        flight_log: cli.flight_log.clone(),
    };
    let v = Vehicle::open(cfg, ap, params)
        .await
        .context("starting the vehicle")?;
    eprintln!("balloon-autopilot: system {system_id}, GCS {gcs_text}, simulator {sim_url}");
    v.run(shutdown_signal()).await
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
