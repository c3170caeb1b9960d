//! Failsafes in the closed loop (issue 10, item 4): the simulator stages a fault
//! (`balloon_sim::faults`), the flight core flies the event-driven profile through it, and
//! the vehicle's reaction is checked against the truth.

use balloon_flight::autopilot::{Autopilot, MissionState, Settings};
use balloon_flight::failsafe::BlowerFault;
use balloon_flight::mission::load_file;
use balloon_flight::vehicle::VehicleParams;
use balloon_sim::config::Config;
use balloon_sim::model::{Actuators, Phase};
use balloon_sim::sensors::SensorModel;
use balloon_sim::sim::Simulator;
use balloon_sitl::in_process::{RunOptions, run_in_process};

/// Today's default vehicle under the paper's constant sun (`thermal.model = "constant"`):
/// the model these controller figures were measured with (docs/control.md); with the
/// radiation balance of the default config see `docs/performance.md` (72 h flights).
fn constant_sun() -> balloon_sim::config::Config {
    let mut cfg = balloon_sim::config::Config::default();
    cfg.thermal.model = balloon_sim::config::ThermalModel::Constant;
    cfg
}

fn mission() -> Vec<balloon_flight::mission::MissionItem> {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../mission/profile_event.waypoints");
    load_file(&path).expect("the profile")
}

/// One instant of a flight: truth, what the vehicle believes, what it says.
struct Instant {
    time_s: f64,
    truth_altitude_m: f64,
    est_altitude_m: f64,
    altitude_sigma_m: f64,
    gnss_used: bool,
    blower_fault: Option<BlowerFault>,
}

struct Flight {
    instants: Vec<Instant>,
    /// (time s, text).
    events: Vec<(f64, String)>,
    completed_at_s: Option<f64>,
    burst: bool,
}

/// Flies the event-driven profile on `cfg` (its faults included) until complete or
/// `max_s`, as `run_in_process` does, recording every instant.
fn fly(cfg: &Config, max_s: f64) -> Flight {
    let mut sim = Simulator::new(cfg);
    let mut sensors = SensorModel::for_config(cfg);
    let params = VehicleParams::from_description(&cfg.vehicle());
    let mut ap = Autopilot::new(params, Settings::default());
    ap.set_mission(mission()).unwrap();
    ap.arm(true).unwrap();
    ap.start_mission().unwrap();
    let mut f = Flight {
        instants: Vec::new(),
        events: Vec::new(),
        completed_at_s: None,
        burst: false,
    };
    while sim.time_s() < max_s {
        let out = sim.outputs();
        let cmd = ap.on_measurements(&balloon_sitl::measurements(&sensors.measure(&out)));
        if cmd.release && sim.state.phase == Phase::Held {
            sim.release();
        }
        sim.set_actuators(Actuators {
            blower_cmd_kgs: cmd.blower_cmd_kgs,
        });
        f.events
            .extend(ap.take_events().into_iter().map(|e| (e.time_s, e.text)));
        let e = ap.estimate().expect("an estimate");
        f.instants.push(Instant {
            time_s: out.time_s,
            truth_altitude_m: out.altitude_m,
            est_altitude_m: e.altitude_m,
            altitude_sigma_m: e.altitude_sigma_m,
            gnss_used: e.gnss_used,
            blower_fault: ap.failsafes().blower_fault(),
        });
        if ap.mission_state() == MissionState::Complete {
            f.completed_at_s = Some(sim.time_s());
            break;
        }
        if sim.step() == Phase::Burst {
            f.burst = true;
            break;
        }
    }
    f
}

fn with_faults(toml: &str) -> Config {
    let mut cfg = Config::from_toml_str(toml, "test").expect("a valid config");
    cfg.thermal.model = balloon_sim::config::ThermalModel::Constant;
    cfg
}

fn events_starting(f: &Flight, prefix: &str) -> Vec<(f64, String)> {
    f.events
        .iter()
        .filter(|(_, t)| t.starts_with(prefix))
        .cloned()
        .collect()
}

#[test]
fn the_nominal_profile_raises_no_failsafe() {
    let run = run_in_process(
        &constant_sun(),
        mission(),
        "profile_event",
        &RunOptions::default(),
    )
    .unwrap();
    assert!(run.summary.completed);
    for e in &run.summary.events {
        for word in ["GNSS", "Blower failure", "Ground station"] {
            assert!(!e.contains(word), "false alarm: {e}");
        }
    }
}

#[test]
fn gnss_loss_at_float_and_in_the_descent_is_flown_on_the_barometer_to_completion() {
    // An off-standard day (8 K warm: the barometric altitude is biased by hundreds of
    // metres at 20 km), and the GNSS lost from the float at 20 km into the descent to 10 km.
    let cfg = with_faults(
        r#"
        [atmosphere]
        temperature_offset_k = 8.0
        pressure_scale = 1.03
        [[faults]]
        kind = "gnss-loss"
        start_s = 7300.0
        end_s = 13000.0
        "#,
    );
    let nominal = fly(
        &with_faults("[atmosphere]\ntemperature_offset_k = 8.0\npressure_scale = 1.03\n"),
        40_000.0,
    );
    let f = fly(&cfg, 40_000.0);
    assert!(!f.burst);
    let done = f.completed_at_s.expect("the mission completes");
    let nominal_done = nominal.completed_at_s.unwrap();
    assert!(
        (done - nominal_done).abs() < 0.05 * nominal_done,
        "{done} s vs {nominal_done} s without the fault"
    );
    // Reported at once (the receiver says NO_FIX) and on recovery, once each.
    let lost = events_starting(&f, "GNSS lost");
    assert_eq!(lost.len(), 1, "{:?}", f.events);
    assert!((7300.0..7300.2).contains(&lost[0].0), "{lost:?}");
    assert!(lost[0].1.ends_with("continuing the mission"), "{lost:?}");
    let back = events_starting(&f, "GNSS fix regained");
    assert_eq!(back.len(), 1);
    assert!((13000.0..13000.2).contains(&back[0].0), "{back:?}");
    // While lost: barometric, within 3 sigma of the truth, the sigma reported growing with
    // the altitude flown (the descent) and larger than with GNSS.
    let during: Vec<&Instant> = f
        .instants
        .iter()
        .filter(|i| i.time_s > 7300.5 && i.time_s < 13000.0)
        .collect();
    assert!(during.iter().all(|i| !i.gnss_used));
    let mut worst = 0.0_f64;
    for i in &during {
        let err = (i.est_altitude_m - i.truth_altitude_m).abs();
        worst = worst.max(err);
        assert!(
            err <= 3.0 * i.altitude_sigma_m,
            "t = {}: error {err} m, sigma {} m",
            i.time_s,
            i.altitude_sigma_m
        );
    }
    let (first, last) = (during[0], during[during.len() - 1]);
    assert!(first.altitude_sigma_m >= 5.0 && first.altitude_sigma_m < 10.0);
    let descended = first.truth_altitude_m - last.truth_altitude_m;
    assert!(
        descended > 1_000.0,
        "the descent is under way: {descended} m"
    );
    assert!(
        last.altitude_sigma_m > 0.04 * descended,
        "{} m after {descended} m",
        last.altitude_sigma_m
    );
    // With GNSS before and after: a few metres.
    let with_gnss = f.instants.iter().find(|i| i.time_s > 7000.0).unwrap();
    assert!(with_gnss.gnss_used && with_gnss.altitude_sigma_m < 3.0);
    eprintln!(
        "gnss loss: worst baro error {worst:.0} m, sigma at the end {:.0} m, completed at {done:.0} s ({nominal_done:.0} s nominal)",
        last.altitude_sigma_m
    );
}

#[test]
fn a_blower_stuck_on_at_float_is_detected_within_the_persistence_time_and_clears() {
    // At the 20 km float the blower is hardly commanded; stuck at 0.1 kg/s inflating for
    // 20 s (2 kg of air, ~100 Pa: longer or faster bursts the full envelope), then it works
    // again.
    let cfg = with_faults(
        r#"
        [[faults]]
        kind = "blower-stuck"
        start_s = 7300.0
        end_s = 7320.0
        flow_kgs = 0.1
        "#,
    );
    let f = fly(&cfg, 8_000.0);
    assert!(!f.burst);
    let failed = events_starting(&f, "Blower failure");
    assert_eq!(failed.len(), 1, "{:?}", f.events);
    let (t, text) = &failed[0];
    // FS_BLOW_TIME 5 s after the flow passed the 0.05 kg/s threshold (half of 0.1 kg/s
    // through the 2 s lag: 1.4 s).
    assert!((7305.0..7308.0).contains(t), "{t}: {text}");
    // What the mismatch looks like when it is detected: the controller has already turned
    // to deflating against the unwanted inflation, so a blower stuck inflating reads as
    // running against its command (or without one, had the controller not reacted).
    assert!(
        text.contains("flow reversed") || text.contains("flow without command"),
        "{text}"
    );
    assert!(
        text.contains("measured 0.09 kg/s") || text.contains("measured 0.1"),
        "{text}"
    );
    let at = |s: f64| f.instants.iter().find(|i| i.time_s >= s).unwrap();
    assert!(matches!(
        at(7315.0).blower_fault,
        Some(BlowerFault::Reversed | BlowerFault::StuckOn)
    ));
    let cleared = events_starting(&f, "Blower flow agrees");
    assert_eq!(cleared.len(), 1, "{:?}", f.events);
    assert!(
        cleared[0].0 > 7320.0 && cleared[0].0 < 7340.0,
        "{cleared:?}"
    );
    assert_eq!(at(7450.0).blower_fault, None);
}

#[test]
fn a_blower_that_stops_in_the_climb_is_reported_as_no_flow() {
    // Off from 1000 s of the climb to 20 km, to the end: the controller keeps asking for
    // flow at some point and gets none.
    let cfg = with_faults(
        r#"
        [[faults]]
        kind = "blower-off"
        start_s = 1000.0
        "#,
    );
    let f = fly(&cfg, 9_000.0);
    let failed = events_starting(&f, "Blower failure");
    assert!(!failed.is_empty(), "{:?}", f.events);
    assert!(failed[0].1.contains("no flow"), "{failed:?}");
    assert!(failed[0].0 > 1000.0);
    // Report only (the default): it stays reported while the blower is dead.
    assert!(f.instants.last().unwrap().blower_fault.is_some());
}
