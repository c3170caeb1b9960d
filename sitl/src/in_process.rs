//! In-process closed loop: model, sensors, estimator, controller, protection and mission
//! executor in one process, as fast as the machine allows.
//!
//! The simulator integrates at its rate (10 Hz default); sensors are sampled and fed to
//! the autopilot core at every step; the core runs its controller every control period
//! (1 s) and the blower command is held in between. One row per `sample_period_s` goes
//! into the time series.
//!
//! The time series has the same columns in both closed loops ([`columns`]): the
//! simulator's truth ([`TRUTH_COLUMNS`]) and the autopilot's estimates and commands
//! ([`balloon_flight::flight_record::AUTOPILOT_COLUMNS`]). A two-process run records them in two
//! files, which [`join_records`] puts together; [`summarise`] measures either.
//!
//! A flight may carry a geofence ([`run_in_process_fenced`]) with its `GF_ACTION`
//! ([`RunOptions::fence_action`]). When the autopilot terminates the flight its cut-down
//! reaches the simulator at once ([`Simulator::cut`]); the run then ends when the pod lands,
//! and the summary's `extra.termination` ([`termination_summary`]) holds the cause, the cut,
//! the landing point predicted at the cut and the simulator's actual landing point, with the
//! distance between them.

use std::path::Path;
use std::time::Instant;

use balloon_sim::config::Config;
use balloon_sim::model::{Actuators, Outputs, Phase, Regime};
use balloon_sim::sensors::SensorModel;
use balloon_sim::sim::Simulator;
use serde::Serialize;

use crate::report::{
    CsvTable, ReportError, Summary, TargetCriteria, TimeSeries, target_summaries_of,
};
use balloon_flight::autopilot::{Autopilot, FenceAction, MissionState, Settings};
use balloon_flight::control::ControllerKind;
use balloon_flight::flight_record::{AUTOPILOT_COLUMNS, autopilot_values};
use balloon_flight::mission::MissionItem;
use balloon_flight::vehicle::VehicleParams;

/// `summary.min_dp_pa` is measured from this long after the first target is reached, s: a
/// balloon arriving at its float fills its envelope on the way in, and dp rises from 0 over
/// the first minutes (about 30 s to 200 Pa at 20 km), which is the arrival, not the float.
pub const MIN_DP_SETTLE_S: f64 = 600.0;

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
    /// What a geofence breach does (`GF_ACTION`).
    pub fence_action: FenceAction,
    /// The sun feed-forward's gain (`CTL_SUN_FF`), K/deg; 0 (the vehicle's default) is off.
    pub sun_ff_k_per_deg: f64,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            controller: ControllerKind::Cascade,
            max_time_s: 100_000.0,
            tail_s: 0.0,
            sample_period_s: 1.0,
            fence_action: FenceAction::default(),
            sun_ff_k_per_deg: 0.0,
        }
    }
}

/// The result of a run.
#[derive(Debug, Clone)]
pub struct Run {
    pub series: TimeSeries,
    pub summary: Summary,
    /// Launch point (latitude, longitude, deg): the origin of the series' north/east.
    pub launch_deg: (f64, f64),
}

/// The simulator's truth columns (name, unit), in order, after `time`.
pub const TRUTH_COLUMNS: &[(&str, &str)] = &[
    ("altitude", "m"),
    ("north", "m"),
    ("east", "m"),
    ("vn", "mps"),
    ("ve", "mps"),
    ("vd", "mps"),
    ("accel_down", "mps2"),
    ("buoyancy", "n"),
    ("weight", "n"),
    ("drag", "n"),
    ("net_lift", "n"),
    ("heaviness", "kg"),
    ("pod_theta", "deg"),
    ("pod_phi", "deg"),
    ("pod_x", "m"),
    ("pod_y", "m"),
    ("pod_z", "m"),
    ("cable_tension", "n"),
    ("helium_volume", "m3"),
    ("ballonet_volume", "m3"),
    ("ballonet_air", "kg"),
    ("dp", "pa"),
    ("regime_full", "bool"),
    ("helium_superheat", "k"),
    ("air_superheat", "k"),
    ("ambient_temp", "k"),
    ("blower_flow", "kgs"),
    ("utc", "unix_s"),
    ("sun_elevation", "deg"),
    ("battery", "soc"),
    ("battery_voltage", "v"),
    ("battery_current", "a"),
    ("solar_power", "w"),
    ("blower_power", "w"),
    ("blower_energy", "kwh"),
];

const TRUTH_COLUMN_COUNT: usize = 35;
const _: () = assert!(TRUTH_COLUMNS.len() == TRUTH_COLUMN_COUNT);

/// Where each of [`TRUTH_COLUMNS`] is in `balloon-sim`'s CSV (`run` and `link`), in the
/// same order; `heaviness` is not there and is derived from `net_lift_n` and gravity.
const SIM_CSV_TRUTH: [&str; TRUTH_COLUMN_COUNT] = [
    "altitude_m",
    "north_m",
    "east_m",
    "vn_mps",
    "ve_mps",
    "vd_mps",
    "accel_down_mps2",
    "buoyancy_n",
    "weight_n",
    "drag_up_n",
    "net_lift_n",
    "",
    "pod_theta_deg",
    "pod_phi_deg",
    "pod_x_m",
    "pod_y_m",
    "pod_z_m",
    "cable_tension_n",
    "helium_volume_m3",
    "ballonet_volume_m3",
    "ballonet_air_kg",
    "dp_pa",
    "regime",
    "helium_superheat_k",
    "air_superheat_k",
    "ambient_temp_k",
    "blower_flow_kgs",
    "utc_unix_s",
    "sun_elevation_deg",
    "battery_soc",
    "battery_voltage_v",
    "battery_current_a",
    "solar_power_w",
    "blower_power_w",
    "blower_energy_kwh",
];

/// All columns of a run's time series: `time`, the truth, then the autopilot's.
pub fn columns() -> Vec<(&'static str, &'static str)> {
    let mut c = vec![("time", "s")];
    c.extend_from_slice(TRUTH_COLUMNS);
    c.extend_from_slice(AUTOPILOT_COLUMNS);
    c
}

fn new_series() -> TimeSeries {
    let mut series = TimeSeries::new();
    for (name, unit) in columns() {
        // Column names are static and unique: this cannot fail.
        let _ = series.add_column(name, unit);
    }
    series
}

/// The truth row of [`TRUTH_COLUMNS`] from the simulator's outputs.
pub fn truth_values(out: &Outputs) -> [f64; TRUTH_COLUMN_COUNT] {
    let t_amb = out.ambient.temperature_k;
    [
        out.altitude_m,
        out.position_ned_m[0],
        out.position_ned_m[1],
        out.velocity_ned_mps[0],
        out.velocity_ned_mps[1],
        out.velocity_ned_mps[2],
        out.acceleration_ned_mps2[2],
        out.buoyancy_n,
        out.weight_n,
        out.drag_up_n,
        out.net_lift_n,
        -out.net_lift_n / out.ambient.gravity_mps2,
        out.pod_theta_rad.to_degrees(),
        out.pod_phi_rad.to_degrees(),
        out.pod_body_m[0],
        out.pod_body_m[1],
        out.pod_body_m[2],
        out.cable_tension_n,
        out.helium_volume_m3,
        out.ballonet_volume_m3,
        out.ballonet_air_kg,
        out.dp_pa,
        if out.regime == Regime::Full { 1.0 } else { 0.0 },
        out.helium_temperature_k - t_amb,
        out.air_temperature_k - t_amb,
        t_amb,
        out.blower_flow_kgs,
        out.utc_unix_s,
        out.sun_elevation_deg,
        out.battery_soc,
        out.battery_voltage_v,
        out.battery_current_a,
        out.solar_power_w,
        out.blower_power_w,
        out.blower_energy_j / 3.6e6,
    ]
}

/// Joins a two-process run's records into the in-process time series: the simulator's
/// truth CSV (`balloon-sim link --out`) and the autopilot's flight log
/// (`balloon-autopilot --flight-log`), row by row on the whole second of flight time. A
/// simulator row without an autopilot row of the same second keeps NaN in the autopilot's
/// columns. Rows after `until_s` are left out. Errors name a missing column.
pub fn join_records(
    sim: &CsvTable,
    autopilot: &CsvTable,
    until_s: f64,
) -> Result<TimeSeries, ReportError> {
    let sim_time = sim.require("time_s")?;
    let truth: Vec<Option<&[f64]>> = SIM_CSV_TRUTH
        .iter()
        .map(|h| {
            if h.is_empty() {
                Ok(None)
            } else {
                sim.require(h).map(Some)
            }
        })
        .collect::<Result<_, _>>()?;
    let ap_time = autopilot.require("time_s")?;
    let ap_columns: Vec<&[f64]> = AUTOPILOT_COLUMNS
        .iter()
        .map(|(n, u)| autopilot.require(&format!("{n}_{u}")))
        .collect::<Result<_, _>>()?;
    let by_second: std::collections::HashMap<i64, usize> = ap_time
        .iter()
        .enumerate()
        .filter(|(_, t)| t.is_finite())
        .map(|(i, t)| (t.round() as i64, i))
        .collect();
    let heaviness = TRUTH_COLUMNS
        .iter()
        .position(|(n, _)| *n == "heaviness")
        .unwrap_or(usize::MAX);
    let (altitude, net_lift) = (sim.require("altitude_m")?, sim.require("net_lift_n")?);

    let mut series = new_series();
    series.reserve(sim.len());
    let mut row = Vec::with_capacity(series.column_count());
    for (i, &t) in sim_time.iter().enumerate() {
        if t > until_s {
            break;
        }
        row.clear();
        row.push(t);
        for (k, col) in truth.iter().enumerate() {
            row.push(match col {
                Some(c) => c[i],
                None if k == heaviness => {
                    -net_lift[i] / balloon_sim::atmosphere::Atmosphere::gravity_mps2(altitude[i])
                }
                None => f64::NAN,
            });
        }
        let ap_row = by_second.get(&(t.round() as i64));
        for c in &ap_columns {
            row.push(ap_row.map_or(f64::NAN, |&j| c[j]));
        }
        series.push_row(&row)?;
    }
    Ok(series)
}

/// Flight time of the first flight-log row in which the mission is complete.
pub fn completion_time_s(autopilot: &CsvTable) -> Option<f64> {
    let time = autopilot.column("time_s")?;
    let state = autopilot.column("mission_state_code")?;
    let complete = balloon_flight::flight_record::mission_state_code(MissionState::Complete);
    time.iter()
        .zip(state)
        .find(|(_, s)| **s == complete)
        .map(|(t, _)| *t)
}

/// The summary of a recorded run: maxima and per-target figures from the series; the
/// caller fills in what only it knows (completion, burst, wall time, events).
pub fn summarise(series: &TimeSeries, controller: ControllerKind, mission_name: &str) -> Summary {
    let mut summary = Summary {
        sim_time_s: series
            .column("time_s")
            .and_then(|t| t.last().copied())
            .unwrap_or(0.0),
        controller: controller.name().to_string(),
        mission: mission_name.to_string(),
        ..Summary::default()
    };
    summary.record_maxima(series);
    summary.targets = target_summaries_of(series, &TargetCriteria::default()).unwrap_or_default();
    if let Some(t) = summary.targets.iter().find_map(|t| t.reached_at_s) {
        summary.record_min_dp_from(series, t + MIN_DP_SETTLE_S);
    }
    summary
}

/// Flies `items` on a simulator built from `cfg` with the autopilot core in the loop.
pub fn run_in_process(
    cfg: &Config,
    items: Vec<MissionItem>,
    mission_name: &str,
    opts: &RunOptions,
) -> Result<Run, balloon_flight::autopilot::Refusal> {
    run_in_process_fenced(cfg, items, Vec::new(), mission_name, opts)
}

/// `extra.termination` of a summary: the autopilot's termination (cause, cut, predicted
/// landing) and the simulator's landing, with the prediction's error, m.
pub fn termination_summary(
    termination: &balloon_flight::autopilot::Termination,
    landing: Option<&balloon_sim::descent::Landing>,
) -> serde_json::Value {
    let predicted = termination.predicted_landing.map(|l| {
        serde_json::json!({
            "latitude_deg": l.point.latitude_deg,
            "longitude_deg": l.point.longitude_deg,
            "descent_time_s": l.descent_time_s,
            "drift_m": l.drift_m,
            "ground_rate_mps": l.ground_rate_mps,
        })
    });
    let actual = landing.map(|l| {
        serde_json::json!({
            "latitude_deg": l.latitude_deg,
            "longitude_deg": l.longitude_deg,
            "time_s": l.time_s,
            "descent_time_s": l.time_s - termination.time_s,
            "descent_rate_mps": l.descent_rate_mps,
        })
    });
    let error_m = match (termination.predicted_landing, landing) {
        (Some(p), Some(l)) => Some(balloon_flight::fence::distance_m(
            p.point,
            balloon_flight::fence::LatLon {
                latitude_deg: l.latitude_deg,
                longitude_deg: l.longitude_deg,
            },
        )),
        _ => None,
    };
    serde_json::json!({
        "cause": termination.cause.to_string(),
        "time_s": termination.time_s,
        "altitude_m": termination.altitude_m,
        "position": termination.position.map(|p| serde_json::json!({
            "latitude_deg": p.latitude_deg,
            "longitude_deg": p.longitude_deg,
        })),
        "predicted_landing": predicted,
        "actual_landing": actual,
        "prediction_error_m": error_m,
    })
}

/// `extra.termination` of a two-process run, from its records: the autopilot's flight log
/// (`terminated_bool`, the predicted landing columns: the cut to the second of the log) and
/// the simulator's CSV (the first row in phase `Landed` (2) after `Descending` (4): the
/// landing, its position converted as the sensor model converts it, the descent rate of
/// the row before). `None` if the flight was not terminated.
pub fn termination_from_records(
    sim: &CsvTable,
    autopilot: &CsvTable,
    cfg: &Config,
    events: &[String],
) -> Option<serde_json::Value> {
    let ap_time = autopilot.column("time_s")?;
    let flag = autopilot.column("terminated_bool")?;
    let cut = flag.iter().position(|&f| f == 1.0)?;
    let lat = autopilot.column("predicted_landing_lat_deg")?;
    let lon = autopilot.column("predicted_landing_lon_deg")?;
    let last = flag.len() - 1;
    let predicted =
        (lat[last].is_finite() && lon[last].is_finite()).then(|| balloon_flight::fence::LatLon {
            latitude_deg: lat[last],
            longitude_deg: lon[last],
        });
    let landing = (|| {
        let (time, phase) = (sim.column("time_s")?, sim.column("phase")?);
        let (north, east, vd) = (
            sim.column("north_m")?,
            sim.column("east_m")?,
            sim.column("vd_mps")?,
        );
        let descending = phase.iter().position(|&p| p == 4.0)?;
        let i = descending + phase[descending..].iter().position(|&p| p == 2.0)?;
        let (latitude_deg, longitude_deg) = balloon_sim::sensors::lat_lon_deg(
            cfg.launch.latitude_deg,
            cfg.launch.longitude_deg,
            north[i],
            east[i],
        );
        Some(balloon_sim::descent::Landing {
            time_s: time[i],
            latitude_deg,
            longitude_deg,
            north_m: north[i],
            east_m: east[i],
            descent_rate_mps: vd[i.saturating_sub(1)],
        })
    })();
    let cause = events
        .iter()
        .find_map(|e| {
            let rest = e.split_once("Flight termination (")?.1;
            rest.rsplit_once("): pod cut away")
                .map(|(c, _)| c.to_string())
        })
        .unwrap_or_default();
    let error_m = match (predicted, landing) {
        (Some(p), Some(l)) => Some(balloon_flight::fence::distance_m(
            p,
            balloon_flight::fence::LatLon {
                latitude_deg: l.latitude_deg,
                longitude_deg: l.longitude_deg,
            },
        )),
        _ => None,
    };
    Some(serde_json::json!({
        "cause": cause,
        "time_s": ap_time[cut],
        "predicted_landing": predicted.map(|p| serde_json::json!({
            "latitude_deg": p.latitude_deg,
            "longitude_deg": p.longitude_deg,
        })),
        "actual_landing": landing.map(|l| serde_json::json!({
            "latitude_deg": l.latitude_deg,
            "longitude_deg": l.longitude_deg,
            "time_s": l.time_s,
            "descent_rate_mps": l.descent_rate_mps,
        })),
        "prediction_error_m": error_m,
    }))
}

/// [`run_in_process`] with a geofence (fence items, [`balloon_flight::fence`]) installed
/// before the start; its breach action is [`RunOptions::fence_action`].
pub fn run_in_process_fenced(
    cfg: &Config,
    items: Vec<MissionItem>,
    fence: Vec<MissionItem>,
    mission_name: &str,
    opts: &RunOptions,
) -> Result<Run, balloon_flight::autopilot::Refusal> {
    run_in_process_believing(cfg, &cfg.vehicle(), items, fence, mission_name, opts)
}

/// The same, with the autopilot's parameters taken from `believed` instead of the
/// simulated vehicle (a dispersed batch: the truth's blower and launch fill differ from
/// what the autopilot was told).
pub fn run_in_process_believing(
    cfg: &Config,
    believed: &balloon_physics::vehicle::VehicleDescription,
    items: Vec<MissionItem>,
    fence: Vec<MissionItem>,
    mission_name: &str,
    opts: &RunOptions,
) -> Result<Run, balloon_flight::autopilot::Refusal> {
    let started = Instant::now();
    let mut sim = Simulator::new(cfg);
    let mut sensors = SensorModel::for_config(cfg);
    let params = VehicleParams::from_description(believed);
    let settings = Settings {
        controller: opts.controller,
        fence_action: opts.fence_action,
        sun_ff_k_per_deg: opts.sun_ff_k_per_deg,
        ..Settings::default()
    };
    let mut ap = Autopilot::new(params, settings);
    ap.replace_fence(fence)
        .map_err(|e| balloon_flight::autopilot::Refusal::Mission(e.to_string()))?;
    ap.set_mission(items)?;
    ap.arm(true)?;
    ap.start_mission()?;

    let mut series = new_series();
    let sample_every = (opts.sample_period_s / sim.step_s()).round().max(1.0) as u64;
    let mut events = Vec::new();
    let mut step: u64 = 0;
    let mut completed_at: Option<f64> = None;
    let mut row = Vec::with_capacity(series.column_count());
    // The truth dp's maximum over every model step (0.1 s), not only the 1 s samples of
    // the series: the figure that is held against the envelope limit.
    let mut max_dp_every_step_pa = f64::NEG_INFINITY;
    loop {
        let out = sim.outputs();
        max_dp_every_step_pa = max_dp_every_step_pa.max(out.dp_pa);
        let readings = sensors.measure(&out);
        // The battery monitor, as the HIL link's BATTERY_STATUS carries it to the vehicle.
        ap.set_battery_soc(Some(out.battery_soc));
        // The simulated UTC, as SYSTEM_TIME carries it (the sun feed-forward's clock).
        ap.set_utc(Some(out.utc_unix_s));
        let cmd = ap.on_measurements(&crate::measurements(&readings));
        if cmd.release && sim.state.phase == Phase::Held {
            sim.release();
        }
        if cmd.cut && sim.cut_down().is_none() {
            sim.cut();
        }
        sim.set_actuators(Actuators {
            blower_cmd_kgs: cmd.blower_cmd_kgs,
        });
        for e in ap.take_events() {
            events.push(format!("t={:.1} s: {}", e.time_s, e.text));
        }
        if step.is_multiple_of(sample_every) {
            row.clear();
            row.push(out.time_s);
            row.extend_from_slice(&truth_values(&out));
            row.extend_from_slice(&autopilot_values(&ap, readings.dp_pa));
            let _ = series.push_row(&row);
        }
        if ap.mission_state() == MissionState::Complete && completed_at.is_none() {
            completed_at = Some(sim.time_s());
        }
        let done = completed_at.is_some_and(|t| sim.time_s() >= t + opts.tail_s);
        if done || sim.time_s() >= opts.max_time_s {
            break;
        }
        if let Some(l) = sim.landing() {
            events.push(format!(
                "t={:.1} s: pod landed at {:.6}, {:.6} ({:.1} m/s)",
                l.time_s, l.latitude_deg, l.longitude_deg, l.descent_rate_mps
            ));
            if !step.is_multiple_of(sample_every) {
                row.clear();
                row.push(out.time_s);
                row.extend_from_slice(&truth_values(&out));
                row.extend_from_slice(&autopilot_values(&ap, readings.dp_pa));
                let _ = series.push_row(&row);
            }
            break;
        }
        if sim.step() == Phase::Burst {
            events.push(format!(
                "t={:.1} s: envelope burst (dp above {} Pa)",
                sim.time_s(),
                cfg.envelope.burst_dp_pa
            ));
            break;
        }
        step += 1;
    }

    let mut summary = summarise(&series, opts.controller, mission_name);
    if max_dp_every_step_pa.is_finite() {
        summary.max_dp_pa = max_dp_every_step_pa;
    }
    summary.completed = completed_at.is_some();
    summary.burst = sim.state.phase == Phase::Burst;
    summary.sim_time_s = sim.time_s();
    summary.events = events;
    summary.wall_time_s = started.elapsed().as_secs_f64();
    if let Some(t) = ap.termination() {
        summary.extra.insert(
            "termination".into(),
            termination_summary(t, sim.landing().as_ref()),
        );
    }
    summary.extra.insert(
        "speedup".into(),
        serde_json::json!(summary.sim_time_s / summary.wall_time_s.max(1e-9)),
    );
    if let Some(w) = sim.model.weather() {
        // Only with a weather file: the default run's summary stays as it was.
        let outside = sim.weather_outside();
        summary.extra.insert(
            "weather".into(),
            serde_json::json!({
                "kind": w.kind(),
                "file": cfg.weather.file.as_ref().map(|p| p.display().to_string()),
                "data": w.describe(),
                "start_offset_s": cfg.weather.start_offset_s,
                "outside_data_s": outside.steps as f64 * sim.step_s(),
                "first_outside_s": outside.first_s,
            }),
        );
        if let Some(first) = outside.first_s {
            summary.events.push(format!(
                "warning: {:.0} s of the flight (from t = {first:.0} s) were outside the weather data; the documented fallback answered there",
                outside.steps as f64 * sim.step_s()
            ));
        }
    }
    Ok(Run {
        series,
        summary,
        launch_deg: (cfg.launch.latitude_deg, cfg.launch.longitude_deg),
    })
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
    if let Some(track) = crate::report::track::track_from_series(&run.series, run.launch_deg) {
        use crate::report::track;
        let marks = track::marks(&track, &run.summary);
        for p in track::write_track_files(dir, &track, &marks, &run.summary.mission)? {
            written.push(p.display().to_string());
        }
        if plots {
            let png = dir.join("track.png");
            track::plot_track(
                &png,
                &format!("{}: ground track", run.summary.mission),
                &track,
                &marks,
            )?;
            written.push(png.display().to_string());
        }
    }
    if plots {
        for p in crate::report::standard_plots(dir, &run.series)? {
            written.push(p.display().to_string());
        }
    }
    Ok(written)
}
