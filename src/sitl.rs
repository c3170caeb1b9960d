//! In-process closed loop: model, sensors, estimator, controller, protection and mission
//! executor in one process, as fast as the machine allows.
//!
//! The simulator integrates at its rate (10 Hz default); sensors are sampled and fed to
//! the autopilot core at every step; the core runs its controller every control period
//! (1 s) and the blower command is held in between. One row per `sample_period_s` goes
//! into the time series.

use std::path::Path;
use std::time::Instant;

use balloon_sim::config::Config;
use balloon_sim::model::{Actuators, Phase, Regime};
use balloon_sim::sensors::SensorModel;
use balloon_sim::sim::Simulator;
use serde::Serialize;

use crate::autopilot::{Autopilot, MissionState, Settings};
use crate::control::ControllerKind;
use crate::control::protection::ProtectionAction;
use crate::estimator::Measurements;
use crate::mission::MissionItem;
use crate::report::{ReportError, Summary, TargetCriteria, TimeSeries, target_summaries_of};
use crate::vehicle::VehicleParams;

/// Options of one in-process run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RunOptions {
    pub controller: ControllerKind,
    /// Give up after this much simulated time, s.
    pub max_time_s: f64,
    /// Keep flying this long after the mission completes, s.
    pub tail_s: f64,
    /// Time-series sample period, s.
    pub sample_period_s: f64,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            controller: ControllerKind::Cascade,
            max_time_s: 40_000.0,
            tail_s: 0.0,
            sample_period_s: 1.0,
        }
    }
}

/// The result of a run.
#[derive(Debug, Clone)]
pub struct Run {
    pub series: TimeSeries,
    pub summary: Summary,
}

/// Column (name, unit) pairs of the time series, in order.
const COLUMNS: &[(&str, &str)] = &[
    ("time", "s"),
    ("target_altitude", "m"),
    ("altitude", "m"),
    ("est_altitude", "m"),
    ("north", "m"),
    ("east", "m"),
    ("vn", "mps"),
    ("ve", "mps"),
    ("vd", "mps"),
    ("est_vertical_speed", "mps"),
    ("cmd_vertical_speed", "mps"),
    ("accel_down", "mps2"),
    ("buoyancy", "n"),
    ("weight", "n"),
    ("drag", "n"),
    ("net_lift", "n"),
    ("heaviness", "kg"),
    ("est_heaviness", "kg"),
    ("cmd_heaviness", "kg"),
    ("pod_theta", "deg"),
    ("pod_phi", "deg"),
    ("pod_x", "m"),
    ("pod_y", "m"),
    ("pod_z", "m"),
    ("cable_tension", "n"),
    ("helium_volume", "m3"),
    ("ballonet_volume", "m3"),
    ("ballonet_air", "kg"),
    ("est_ballonet_air", "kg"),
    ("cmd_ballonet_air", "kg"),
    ("dp", "pa"),
    ("dp_estimate", "pa"),
    ("dp_cmd", "pa"),
    ("dp_limit", "pa"),
    ("regime_full", "bool"),
    ("helium_superheat", "k"),
    ("air_superheat", "k"),
    ("ambient_temp", "k"),
    ("blower_cmd", "kgs"),
    ("blower_flow", "kgs"),
    ("protection", "code"),
    ("mission_seq", "n"),
];

fn protection_code(a: ProtectionAction) -> f64 {
    match a {
        ProtectionAction::None => 0.0,
        ProtectionAction::Clamped => 1.0,
        ProtectionAction::Hold => 2.0,
        ProtectionAction::Deflate => 3.0,
        ProtectionAction::Empty => 4.0,
        ProtectionAction::Invalid => 5.0,
    }
}

/// Flies `items` on a simulator built from `cfg` with the autopilot core in the loop.
pub fn run_in_process(
    cfg: &Config,
    items: Vec<MissionItem>,
    mission_name: &str,
    opts: &RunOptions,
) -> Result<Run, crate::autopilot::Refusal> {
    let started = Instant::now();
    let mut sim = Simulator::new(cfg);
    let mut sensors = SensorModel::new(&cfg.sensors, &cfg.launch);
    let params = VehicleParams::from_sim_config(cfg);
    let settings = Settings {
        controller: opts.controller,
        ..Settings::default()
    };
    let mut ap = Autopilot::new(params, settings);
    ap.set_mission(items)?;
    ap.arm(true)?;
    ap.start_mission()?;

    let mut series = TimeSeries::new();
    for (name, unit) in COLUMNS {
        // Column names are static and unique: this cannot fail.
        let _ = series.add_column(name, unit);
    }
    let sample_every = (opts.sample_period_s / sim.step_s()).round().max(1.0) as u64;
    let mut events = Vec::new();
    let mut step: u64 = 0;
    let mut completed_at: Option<f64> = None;
    let mut row = vec![0.0; COLUMNS.len()];
    loop {
        let out = sim.outputs();
        let readings = sensors.measure(&out);
        let cmd = ap.on_measurements(&Measurements::from(&readings));
        if cmd.release && sim.state.phase == Phase::Held {
            sim.release();
        }
        sim.set_actuators(Actuators {
            blower_cmd_kgs: cmd.blower_cmd_kgs,
        });
        for e in ap.take_events() {
            events.push(format!("t={:.0} s: {}", e.time_s, e.text));
        }
        if step.is_multiple_of(sample_every) {
            let est = ap.estimate().copied();
            let c = ap.control_output();
            let e = |f: fn(&crate::estimator::Estimate) -> f64| est.as_ref().map_or(f64::NAN, f);
            let g = out.ambient.gravity_mps2;
            let t_amb = out.ambient.temperature_k;
            let values = [
                out.time_s,
                ap.target_altitude_m().unwrap_or(f64::NAN),
                out.altitude_m,
                e(|x| x.altitude_m),
                out.position_ned_m[0],
                out.position_ned_m[1],
                out.velocity_ned_mps[0],
                out.velocity_ned_mps[1],
                out.velocity_ned_mps[2],
                e(|x| x.vertical_speed_mps),
                c.commanded_vertical_speed_mps,
                out.acceleration_ned_mps2[2],
                out.buoyancy_n,
                out.weight_n,
                out.drag_up_n,
                out.net_lift_n,
                -out.net_lift_n / g,
                e(|x| x.heaviness_kg),
                c.commanded_heaviness_kg,
                out.pod_theta_rad.to_degrees(),
                out.pod_phi_rad.to_degrees(),
                out.pod_body_m[0],
                out.pod_body_m[1],
                out.pod_body_m[2],
                out.cable_tension_n,
                out.helium_volume_m3,
                out.ballonet_volume_m3,
                out.ballonet_air_kg,
                e(|x| x.ballonet_air_kg),
                c.commanded_air_kg,
                out.dp_pa,
                readings.dp_pa,
                c.commanded_dp_pa,
                params.dp_limit_pa,
                if out.regime == Regime::Full { 1.0 } else { 0.0 },
                out.helium_temperature_k - t_amb,
                out.air_temperature_k - t_amb,
                t_amb,
                cmd.blower_cmd_kgs,
                out.blower_flow_kgs,
                protection_code(ap.protection_action()),
                f64::from(ap.mission_current()),
            ];
            row.copy_from_slice(&values);
            let _ = series.push_row(&row);
        }
        if ap.mission_state() == MissionState::Complete && completed_at.is_none() {
            completed_at = Some(sim.time_s());
        }
        let done = completed_at.is_some_and(|t| sim.time_s() >= t + opts.tail_s);
        if done || sim.time_s() >= opts.max_time_s {
            break;
        }
        if sim.step() == Phase::Burst {
            events.push(format!(
                "t={:.0} s: envelope burst (dp above {} Pa)",
                sim.time_s(),
                cfg.envelope.burst_dp_pa
            ));
            break;
        }
        step += 1;
    }

    let mut summary = Summary {
        completed: completed_at.is_some(),
        burst: sim.state.phase == Phase::Burst,
        sim_time_s: sim.time_s(),
        controller: opts.controller.name().to_string(),
        mission: mission_name.to_string(),
        events,
        ..Summary::default()
    };
    summary.record_maxima(&series);
    summary.targets = target_summaries_of(&series, &TargetCriteria::default()).unwrap_or_default();
    summary.wall_time_s = started.elapsed().as_secs_f64();
    summary.extra.insert(
        "speedup".into(),
        serde_json::json!(summary.sim_time_s / summary.wall_time_s.max(1e-9)),
    );
    Ok(Run { series, summary })
}

/// Writes `timeseries.csv`, `summary.json` and (optionally) the PNG plots into `dir`.
pub fn write_outputs(dir: &Path, run: &Run, plots: bool) -> Result<Vec<String>, ReportError> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut written = vec![];
    let csv = dir.join("timeseries.csv");
    run.series.write_csv(&csv)?;
    written.push(csv.display().to_string());
    let json = dir.join("summary.json");
    run.summary.write_json(&json)?;
    written.push(json.display().to_string());
    if plots {
        for p in crate::report::standard_plots(dir, &run.series)? {
            written.push(p.display().to_string());
        }
    }
    Ok(written)
}
