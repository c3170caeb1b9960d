//! `balloon-sim`: the simulator process.
//!
//! - `inspect --altitude H`: atmosphere and statics of the configured vehicle, as JSON.
//! - `run --duration T --out FILE.csv [--blower CSV]`: open-loop model study (no autopilot).
//! - `--fault KIND@START_S[..END_S][:FLOW_KGS]` (repeatable, on `run` and `link`): stage a
//!   hardware fault (`balloon_sim::faults`).
//! - `table1`: the paper's Table 1 recomputed (markdown).
//! - `sun --lat DEG --lon DEG --utc TIME [--altitude M]`: the sun seen from a point, as one
//!   JSON object (`balloon_physics::sun`; standard atmosphere for the air mass above).
//! - `link [--connect HOST:PORT|URL] [--speed X|max] [--duration T] [--out FILE.csv]`: the
//!   vehicle for a real autopilot, over the MAVLink 2 HIL link in lockstep (see
//!   `balloon_hil` for the wire contract, `balloon_sim::hil` for the lockstep). `--connect`
//!   takes a UDP `HOST:PORT` (or `udpout:HOST:PORT`) or the autopilot's stream endpoint
//!   forms, `tcpin:ADDR:PORT`, `tcpout:HOST:PORT`, `serial:DEVICE:BAUD` (`balloon_link`).
//!
//! Exit codes: 0 success, 2 invalid configuration or arguments, 1 other failures.

use std::io::Write;
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use balloon_cli::{exit_with, usage, usage_of};
use balloon_sim::atmosphere::Atmosphere;
use balloon_sim::config::Config;
use balloon_sim::hil::{LinkEnd, LinkOptions};
use balloon_sim::model::{Actuators, Phase};
use balloon_sim::sensors::SensorModel;
use balloon_sim::sim::Simulator;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

#[derive(Parser)]
#[command(
    name = "balloon-sim",
    version,
    about = "Balloon-plus-pod vehicle simulator"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print the atmosphere and the statics of the configured vehicle at an altitude.
    Inspect {
        #[arg(long)]
        config: Option<PathBuf>,
        /// Geometric altitude, m AMSL.
        #[arg(long, allow_negative_numbers = true)]
        altitude: f64,
    },
    /// Open-loop run of the model (released at t = 0) writing a CSV time series.
    Run {
        #[arg(long)]
        config: Option<PathBuf>,
        /// Blower schedule CSV: `time_s,blower_cmd_kgs` rows, each held until the next.
        #[arg(long)]
        blower: Option<PathBuf>,
        /// Simulated duration, s.
        #[arg(long)]
        duration: f64,
        /// Output CSV file.
        #[arg(long)]
        out: PathBuf,
        /// Output sample rate, Hz.
        #[arg(long, default_value_t = 1.0)]
        sample_hz: f64,
        /// Stage a hardware fault, `KIND@START_S[..END_S][:FLOW_KGS]` (repeatable; kinds
        /// gnss-loss, blower-stuck, blower-off, blower-reversed, imu-loss; added to the config's
        /// `[[faults]]`).
        #[arg(long = "fault")]
        faults: Vec<String>,
        /// Weather file (a University of Wyoming TEXT:LIST sounding or a GRIB2 forecast),
        /// replacing the config's `[weather] file`; default: the standard atmosphere and
        /// the `[wind]` table.
        #[arg(long)]
        weather: Option<PathBuf>,
    },
    /// Print the sun seen from a point at a UTC instant as one JSON object: topocentric
    /// elevation (no refraction) and azimuth (clockwise from north), the direct flux after
    /// the air mass above (standard atmosphere), the horizon's dip and whether the sun is
    /// above that horizon.
    Sun {
        /// Latitude, deg north, [-90, 90].
        #[arg(long, allow_negative_numbers = true)]
        lat: f64,
        /// Longitude, deg east, [-180, 180].
        #[arg(long, allow_negative_numbers = true)]
        lon: f64,
        /// UTC, RFC 3339 with Z, e.g. 2026-06-21T12:00:00Z.
        #[arg(long)]
        utc: String,
        /// Altitude above sea level, m, [-400, 100000].
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        altitude: f64,
    },
    /// Print the paper's Table 1 next to the values recomputed from first principles.
    Table1 {
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Fly the vehicle for an autopilot over the MAVLink 2 HIL link, in lockstep: sensor
    /// sets out (HIL_SENSOR last), HIL_ACTUATOR_CONTROLS back (controls[0] = blower kg/s,
    /// controls[1] = 1 releases the launch hold).
    Link {
        #[arg(long)]
        config: Option<PathBuf>,
        /// The autopilot's HIL address: UDP `HOST:PORT` or `udpout:HOST:PORT`, or
        /// `tcpout:HOST:PORT` (connect to an autopilot's `tcpin`), `tcpin:ADDR:PORT` (listen for
        /// an autopilot's `tcpout`), `serial:DEVICE:BAUD`.
        #[arg(long, default_value = "127.0.0.1:4560")]
        connect: String,
        /// Pacing: X > 0 keeps sim time at most X times wall time (1 = real time);
        /// `max` runs as fast as the autopilot answers.
        #[arg(long, default_value = "max", value_parser = parse_speed)]
        speed: Speed,
        /// Simulated duration, s (default: until burst or interrupted).
        #[arg(long)]
        duration: Option<f64>,
        /// Output CSV file (the columns of `run`, at 1 Hz of sim time).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Stage a hardware fault, `KIND@START_S[..END_S][:FLOW_KGS]` (repeatable; kinds
        /// gnss-loss, blower-stuck, blower-off, blower-reversed, imu-loss; added to the config's
        /// `[[faults]]`).
        #[arg(long = "fault")]
        faults: Vec<String>,
        /// Weather file (a University of Wyoming TEXT:LIST sounding or a GRIB2 forecast),
        /// replacing the config's `[weather] file`.
        #[arg(long)]
        weather: Option<PathBuf>,
    },
}

/// `--speed`: a factor over real time, or unpaced.
#[derive(Debug, Clone, Copy)]
struct Speed(Option<f64>);

fn parse_speed(s: &str) -> std::result::Result<Speed, String> {
    if s.eq_ignore_ascii_case("max") {
        return Ok(Speed(None));
    }
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(Speed(Some(x))),
        _ => Err(format!(
            "`{s}` is not a speed: expected a number > 0 (1 = real time) or `max`"
        )),
    }
}

fn load_config(path: Option<&Path>) -> Result<Config> {
    Config::load_or_default(path).map_err(|e| usage_of(&e))
}

/// The configuration with the `--fault` specs added to its faults and the `--weather`
/// file (if any) in place of its own; the weather checked against the launch (warnings
/// printed, a launch outside the forecast an error).
fn load_config_with_faults(
    path: Option<&Path>,
    faults: &[String],
    weather: Option<&Path>,
) -> Result<Config> {
    let mut cfg = load_config(path)?;
    for spec in faults {
        cfg.faults
            .push(balloon_sim::faults::Fault::parse(spec).map_err(|e| usage_of(&e))?);
    }
    if let Some(w) = weather {
        cfg.set_weather_file(w).map_err(|e| usage_of(&e))?;
    }
    for warning in cfg.check_weather().map_err(|e| usage_of(&e))? {
        eprintln!("balloon-sim: warning: {warning}");
    }
    if let Some(w) = &cfg.weather.data {
        eprintln!("balloon-sim: weather: {}", w.describe());
    }
    Ok(cfg)
}

/// After a flight: a warning if it flew outside the weather data.
fn warn_weather_outside(sim: &Simulator) {
    let o = sim.weather_outside();
    if let Some(first) = o.first_s {
        eprintln!(
            "balloon-sim: warning: {:.0} s of the flight (from t = {first:.0} s) were outside the weather data; the documented fallback answered there",
            o.steps as f64 * sim.step_s()
        );
    }
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Inspect { config, altitude } => inspect(config.as_deref(), altitude),
        Command::Run {
            config,
            blower,
            duration,
            out,
            sample_hz,
            faults,
            weather,
        } => run(
            config.as_deref(),
            &faults,
            weather.as_deref(),
            blower.as_deref(),
            duration,
            &out,
            sample_hz,
        ),
        Command::Link {
            config,
            connect,
            speed,
            duration,
            out,
            faults,
            weather,
        } => link(
            config.as_deref(),
            &faults,
            weather.as_deref(),
            &connect,
            speed,
            duration,
            out.as_deref(),
        ),
        Command::Sun {
            lat,
            lon,
            utc,
            altitude,
        } => sun(lat, lon, &utc, altitude),
        Command::Table1 { config } => load_config(config.as_deref()).map(|cfg| {
            print!(
                "{}",
                balloon_sim::table1::to_markdown(&balloon_sim::table1::table1(&cfg))
            );
        }),
    };
    if let Err(e) = result {
        exit_with("balloon-sim", &e);
    }
}

fn sun(lat_deg: f64, lon_deg: f64, utc: &str, altitude_m: f64) -> Result<()> {
    use balloon_physics::sun;
    use balloon_physics::utc::Utc;
    for (name, v, lo, hi) in [
        ("--lat", lat_deg, -90.0, 90.0),
        ("--lon", lon_deg, -180.0, 180.0),
        ("--altitude", altitude_m, -400.0, 100_000.0),
    ] {
        if !v.is_finite() || !(lo..=hi).contains(&v) {
            return Err(usage(format!(
                "{name} {v} is out of range: allowed [{lo}, {hi}]"
            )));
        }
    }
    let t = Utc::parse(utc).map_err(|e| usage(format!("--utc: {e}")))?;
    let p = sun::position(t, lat_deg, lon_deg, altitude_m).map_err(|e| usage(e.to_string()))?;
    let pressure_pa = Atmosphere::standard().at(altitude_m).pressure_pa;
    let json = serde_json::json!({
        "utc": t.to_string(),
        "latitude_deg": lat_deg,
        "longitude_deg": lon_deg,
        "altitude_m": altitude_m,
        "elevation_deg": p.elevation_deg,
        "zenith_deg": 90.0 - p.elevation_deg,
        "azimuth_deg": p.azimuth_deg,
        "distance_au": p.distance_au,
        "horizon_dip_deg": sun::horizon_dip_deg(altitude_m),
        "above_horizon": sun::above_horizon(p.elevation_deg, altitude_m),
        "air_mass": sun::air_mass(p.elevation_deg, pressure_pa),
        "direct_flux_wm2": sun::direct_flux_wm2(&p, altitude_m, pressure_pa),
        "delta_t_s": sun::delta_t_s(t),
    });
    println!("{}", serde_json::to_string_pretty(&json)?);
    Ok(())
}

fn inspect(config: Option<&Path>, altitude_m: f64) -> Result<()> {
    let cfg = load_config(config)?;
    if !altitude_m.is_finite() || !(-400.0..=40_000.0).contains(&altitude_m) {
        return Err(usage(format!(
            "--altitude {altitude_m} is out of range: allowed [-400, 40000] m"
        )));
    }
    let atm = cfg.atmosphere;
    let amb = atm.at(altitude_m);
    let m = cfg.masses();
    let air = cfg.gas.initial_ballonet_air_kg;
    let json = serde_json::json!({
        "altitude_m": altitude_m,
        "temperature_k": amb.temperature_k,
        "pressure_pa": amb.pressure_pa,
        "density_kgm3": amb.density_kgm3,
        "gravity_mps2": amb.gravity_mps2,
        "geopotential_altitude_m": Atmosphere::geopotential_m(altitude_m),
        "helium_volume_m3": m.slack_helium_volume_m3(&atm, altitude_m),
        "ballonet_volume_m3": air * balloon_sim::atmosphere::R_AIR_JKGK * amb.temperature_k / amb.pressure_pa,
        "free_lift_kg": m.slack_free_lift_kg(&atm, altitude_m),
        "configured_fill_dp_pa": m.full_dp_pa(&atm, altitude_m, air),
        "neutral_ballonet_air_kg": m.neutral_air_kg(&atm, altitude_m),
        "equilibrium_dp_pa": m.equilibrium_dp_pa(&atm, altitude_m),
        "heaviness_kg_per_pa": m.heaviness_kg_per_pa(&atm, altitude_m),
        "ceiling_altitude_m": m.ceiling_altitude_m(&atm, air),
        "float_altitude_m": m.float_altitude_m(&atm, air),
        "max_altitude_m": m.max_altitude_m(&atm),
    });
    println!("{}", serde_json::to_string_pretty(&json)?);
    Ok(())
}

/// A piecewise-constant blower schedule.
fn load_blower(path: &Path) -> Result<Vec<(f64, f64)>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read blower schedule {}", path.display()))?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || (i == 0 && line.starts_with("time")) {
            continue;
        }
        let parts: Vec<&str> = line.split(',').map(str::trim).collect();
        let parse = |s: &str| s.parse::<f64>().ok().filter(|v| v.is_finite());
        match parts.as_slice() {
            [t, f] => match (parse(t), parse(f)) {
                (Some(t), Some(f)) => rows.push((t, f)),
                _ => {
                    return Err(usage(format!(
                        "{}:{}: expected two numbers `time_s,blower_cmd_kgs`, got `{line}`",
                        path.display(),
                        i + 1
                    )));
                }
            },
            _ => {
                return Err(usage(format!(
                    "{}:{}: expected 2 columns `time_s,blower_cmd_kgs`, got {}",
                    path.display(),
                    i + 1,
                    parts.len()
                )));
            }
        }
    }
    if rows.windows(2).any(|w| w[1].0 < w[0].0) {
        return Err(usage(format!(
            "{}: times must be non-decreasing",
            path.display()
        )));
    }
    Ok(rows)
}

const CSV_HEADER: &str = "time_s,phase,regime,altitude_m,north_m,east_m,vn_mps,ve_mps,vd_mps,\
accel_down_mps2,roll_deg,pitch_deg,yaw_deg,ambient_pressure_pa,ambient_temp_k,density_kgm3,\
wind_n_mps,wind_e_mps,internal_pressure_pa,dp_pa,helium_volume_m3,ballonet_volume_m3,\
helium_temp_k,air_temp_k,helium_superheat_k,air_superheat_k,ballonet_air_kg,blower_cmd_kgs,\
blower_flow_kgs,relief_flow_kgs,buoyancy_n,weight_n,drag_up_n,net_lift_n,cable_tension_n,\
pod_theta_deg,pod_phi_deg,pod_x_m,pod_y_m,pod_z_m,utc_unix_s,sun_elevation_deg,battery_soc,\
battery_voltage_v,battery_current_a,solar_power_w,blower_power_w,blower_energy_kwh";

fn run(
    config: Option<&Path>,
    faults: &[String],
    weather: Option<&Path>,
    blower: Option<&Path>,
    duration_s: f64,
    out: &Path,
    sample_hz: f64,
) -> Result<()> {
    let cfg = load_config_with_faults(config, faults, weather)?;
    if !duration_s.is_finite() || !(0.0..=1.0e7).contains(&duration_s) {
        return Err(usage(format!(
            "--duration {duration_s} is out of range: allowed [0, 1e7] s"
        )));
    }
    if !sample_hz.is_finite() || sample_hz <= 0.0 || sample_hz > cfg.integration.rate_hz {
        return Err(usage(format!(
            "--sample-hz {sample_hz} is out of range: allowed (0, {}] Hz",
            cfg.integration.rate_hz
        )));
    }
    let schedule = match blower {
        Some(p) => load_blower(p)?,
        None => Vec::new(),
    };
    let mut csv = CsvOut::create(out, 0)?;

    let mut sim = Simulator::new(&cfg);
    sim.release();
    let steps = (duration_s / sim.step_s()).round() as u64;
    let sample_every = ((1.0 / sample_hz) / sim.step_s()).round().max(1.0) as u64;
    let bar = if steps > 200_000 {
        let b = ProgressBar::new(steps);
        b.set_style(
            ProgressStyle::with_template("{bar:40} {percent}% sim {msg} eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b
    } else {
        ProgressBar::hidden()
    };
    let mut next = 0usize;
    for i in 0..=steps {
        let t = sim.time_s();
        while next < schedule.len() && schedule[next].0 <= t + 1e-9 {
            sim.set_actuators(Actuators {
                blower_cmd_kgs: schedule[next].1,
            });
            next += 1;
        }
        if i.is_multiple_of(sample_every) {
            csv.row(&sim)?;
        }
        if i == steps {
            break;
        }
        if sim.step() == Phase::Burst {
            csv.row(&sim)?;
            eprintln!(
                "balloon-sim: envelope burst at t = {:.1} s (dp > {} Pa)",
                sim.time_s(),
                cfg.envelope.burst_dp_pa
            );
            break;
        }
        if i.is_multiple_of(10_000) {
            bar.set_position(i);
            bar.set_message(format!("{:.0} s", sim.time_s()));
        }
    }
    bar.finish_and_clear();
    csv.flush()?;
    warn_weather_outside(&sim);
    if sim.state.phase == Phase::Burst {
        bail!("flight ended by an envelope burst; the CSV holds the run up to it");
    }
    Ok(())
}

/// A CSV time series in the columns of [`CSV_HEADER`], shared by `run` and `link`.
struct CsvOut {
    w: std::io::BufWriter<std::fs::File>,
    rows: u64,
    /// Flush after every this many rows (0: only on [`CsvOut::flush`] and drop).
    flush_every: u64,
}

impl CsvOut {
    fn create(path: &Path, flush_every: u64) -> Result<Self> {
        let file = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        let mut w = std::io::BufWriter::new(file);
        writeln!(w, "{CSV_HEADER}")?;
        if flush_every > 0 {
            w.flush()?;
        }
        Ok(Self {
            w,
            rows: 0,
            flush_every,
        })
    }

    fn row(&mut self, sim: &Simulator) -> Result<()> {
        write_row(&mut self.w, sim)?;
        self.rows += 1;
        if self.flush_every > 0 && self.rows.is_multiple_of(self.flush_every) {
            self.w.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<()> {
        self.w.flush()?;
        Ok(())
    }
}

/// Where `--connect` points.
enum LinkTarget {
    /// UDP to this address.
    Udp(SocketAddr),
    /// A byte stream: `tcpin`, `tcpout` or `serial`.
    Stream(balloon_sim::link::Endpoint),
}

/// `--connect`: a UDP `HOST:PORT` as ever, or an endpoint URL of the autopilot's forms
/// (`udpout:`, `tcpin:`, `tcpout:`, `serial:`); `udpin:` is refused (the simulator sends
/// first: it needs the autopilot's address).
fn link_target(connect: &str) -> Result<LinkTarget> {
    use balloon_sim::link::Endpoint;
    let schemes = ["udpin:", "udpout:", "tcpin:", "tcpout:", "serial:"];
    let udp = |host_port: &str| -> Result<LinkTarget> {
        let peer = host_port
            .to_socket_addrs()
            .ok()
            .and_then(|mut a| a.next())
            .ok_or_else(|| {
                usage(format!(
                    "--connect `{connect}` is not a HOST:PORT address or an endpoint URL \
                     (udpout:HOST:PORT, tcpout:HOST:PORT, tcpin:ADDR:PORT, serial:DEVICE:BAUD)"
                ))
            })?;
        Ok(LinkTarget::Udp(peer))
    };
    if !schemes.iter().any(|s| connect.starts_with(s)) {
        return udp(connect);
    }
    let endpoint: Endpoint = connect
        .parse()
        .map_err(|e| usage(format!("--connect: {e}")))?;
    match endpoint {
        Endpoint::UdpOut { host, port, .. } => udp(&format!("{host}:{port}")),
        Endpoint::UdpIn { .. } => Err(usage(format!(
            "--connect `{connect}`: udpin is not a simulator link (the simulator sends the \
             first set and needs the autopilot's address): use udpout:HOST:PORT"
        ))),
        stream => Ok(LinkTarget::Stream(stream)),
    }
}

fn link(
    config: Option<&Path>,
    faults: &[String],
    weather: Option<&Path>,
    connect: &str,
    speed: Speed,
    duration_s: Option<f64>,
    out: Option<&Path>,
) -> Result<()> {
    let cfg = load_config_with_faults(config, faults, weather)?;
    if let Some(d) = duration_s
        && (!d.is_finite() || !(0.0..=1.0e7).contains(&d))
    {
        return Err(usage(format!(
            "--duration {d} is out of range: allowed [0, 1e7] s"
        )));
    }
    let target = link_target(connect)?;
    // 1 Hz of sim time; flushed on every row so that an interrupted link loses nothing.
    let sample_every = cfg.integration.rate_hz.round().max(1.0) as u64;
    let mut csv = out.map(|p| CsvOut::create(p, 1)).transpose()?;

    let mut sim = Simulator::new(&cfg);
    let mut sensors = SensorModel::for_config(&cfg);
    let unspecified = SocketAddr::from(([0, 0, 0, 0], 0));
    let opts = LinkOptions {
        speed: speed.0,
        duration_s,
        ..LinkOptions::new(match &target {
            LinkTarget::Udp(peer) => *peer,
            LinkTarget::Stream(_) => unspecified,
        })
    };
    let mut instant = 0u64;
    let on_instant = |sim: &Simulator| {
        let end = sim.state.phase == Phase::Burst || sim.landing().is_some();
        if let Some(csv) = csv.as_mut()
            && (end || instant.is_multiple_of(sample_every))
        {
            csv.row(sim).map_err(std::io::Error::other)?;
        }
        instant += 1;
        Ok(())
    };
    let summary = match &target {
        LinkTarget::Udp(peer) => {
            let local: SocketAddr = if peer.is_ipv4() {
                "0.0.0.0:0"
            } else {
                "[::]:0"
            }
            .parse()?;
            let socket = UdpSocket::bind(local).context("cannot bind a UDP socket")?;
            eprintln!(
                "balloon-sim: HIL link from {} to {peer}",
                socket.local_addr()?
            );
            balloon_sim::hil::run_link(&mut sim, &mut sensors, &socket, &opts, on_instant)?
        }
        LinkTarget::Stream(endpoint) => {
            let mut transport = balloon_sim::hil::StreamTransport::open(endpoint)?;
            eprintln!(
                "balloon-sim: HIL link on {}",
                balloon_sim::hil::Transport::peer(&transport)
            );
            balloon_sim::hil::run_link_over(
                &mut sim,
                &mut sensors,
                &mut transport,
                &opts,
                on_instant,
            )?
        }
    };
    if let Some(csv) = csv.as_mut() {
        csv.flush()?;
    }
    warn_weather_outside(&sim);
    eprintln!(
        "balloon-sim: link ended at t = {:.1} s after {} steps ({} resends)",
        sim.time_s(),
        summary.steps,
        summary.resends
    );
    if let Some(l) = summary.landing {
        eprintln!(
            "balloon-sim: pod landed at t = {:.1} s at {:.6}, {:.6} ({:.1} m/s)",
            l.time_s, l.latitude_deg, l.longitude_deg, l.descent_rate_mps
        );
    }
    if summary.end == LinkEnd::Burst {
        eprintln!(
            "balloon-sim: envelope burst at t = {:.1} s (dp > {} Pa)",
            sim.time_s(),
            cfg.envelope.burst_dp_pa
        );
        bail!("flight ended by an envelope burst; the CSV holds the run up to it");
    }
    Ok(())
}

fn write_row(w: &mut impl Write, sim: &Simulator) -> Result<()> {
    let o = sim.outputs();
    let d = f64::to_degrees;
    let phase = match o.phase {
        Phase::Held => 0,
        Phase::Flying => 1,
        Phase::Landed => 2,
        Phase::Burst => 3,
        Phase::Descending => 4,
    };
    let regime = match o.regime {
        balloon_sim::model::Regime::Slack => 0,
        balloon_sim::model::Regime::Full => 1,
    };
    let t_amb = o.ambient.temperature_k;
    let v = [
        o.time_s,
        phase as f64,
        regime as f64,
        o.altitude_m,
        o.position_ned_m[0],
        o.position_ned_m[1],
        o.velocity_ned_mps[0],
        o.velocity_ned_mps[1],
        o.velocity_ned_mps[2],
        o.acceleration_ned_mps2[2],
        d(o.attitude_rpy_rad[0]),
        d(o.attitude_rpy_rad[1]),
        d(o.attitude_rpy_rad[2]),
        o.ambient.pressure_pa,
        t_amb,
        o.ambient.density_kgm3,
        o.wind_ned_mps[0],
        o.wind_ned_mps[1],
        o.internal_pressure_pa,
        o.dp_pa,
        o.helium_volume_m3,
        o.ballonet_volume_m3,
        o.helium_temperature_k,
        o.air_temperature_k,
        o.helium_temperature_k - t_amb,
        o.air_temperature_k - t_amb,
        o.ballonet_air_kg,
        sim.actuators.blower_cmd_kgs,
        o.blower_flow_kgs,
        o.relief_flow_kgs,
        o.buoyancy_n,
        o.weight_n,
        o.drag_up_n,
        o.net_lift_n,
        o.cable_tension_n,
        d(o.pod_theta_rad),
        d(o.pod_phi_rad),
        o.pod_body_m[0],
        o.pod_body_m[1],
        o.pod_body_m[2],
        o.utc_unix_s,
        o.sun_elevation_deg,
        o.battery_soc,
        o.battery_voltage_v,
        o.battery_current_a,
        o.solar_power_w,
        o.blower_power_w,
        o.blower_energy_j / 3.6e6,
    ];
    let line: Vec<String> = v.iter().map(|x| format!("{x:.6}")).collect();
    writeln!(w, "{}", line.join(","))?;
    Ok(())
}
