//! Sensor trust in the closed loop (issue "Trust", item 1): doctored sensor frames between
//! the simulator's own do not derail the flight, and a new simulator whose clock starts at 0
//! is flown at once.
//!
//! Before the sensor check, one frame with a far-future time froze the vehicle (every later
//! sample was "in the past"), and a restarted clock was ignored for as long as the previous
//! flight had run.

use balloon_flight::autopilot::{Autopilot, Settings};
use balloon_flight::estimator::Measurements;
use balloon_flight::sensor_check::{RejectReason, SESSION_SAMPLES};
use balloon_flight::vehicle::VehicleParams;
use balloon_sim::config::Config;
use balloon_sim::model::Actuators;
use balloon_sim::sensors::SensorModel;
use balloon_sim::sim::Simulator;

const START_M: f64 = 18_000.0;
const TARGET_M: f64 = 18_500.0;

/// A simulator at a neutral full float at `altitude_m` (clock at 0), released, and its
/// sensors.
fn simulator(cfg: &Config, altitude_m: f64) -> (Simulator, SensorModel) {
    let mut cfg = cfg.clone();
    cfg.launch.altitude_m = altitude_m;
    let mut sim = Simulator::new(&cfg);
    let air = cfg
        .masses()
        .neutral_air_kg(sim.model.atmosphere(), altitude_m);
    sim.model.place_at(&mut sim.state, altitude_m, air);
    sim.release();
    let sensors = SensorModel::new(&cfg.sensors, &cfg.launch);
    (sim, sensors)
}

/// The autopilot of that float, released and holding `START_M`.
fn autopilot(cfg: &Config) -> Autopilot {
    let mut c = cfg.clone();
    c.launch.altitude_m = START_M;
    let mut params = VehicleParams::from_description(&c.vehicle());
    params.home_altitude_m = START_M;
    params.initial_ballonet_air_kg = c
        .masses()
        .neutral_air_kg(Simulator::new(&c).model.atmosphere(), START_M);
    let mut ap = Autopilot::new(params, Settings::default());
    ap.arm(true).expect("arm");
    ap.takeoff(START_M).expect("takeoff");
    ap.set_target_altitude(TARGET_M).expect("target");
    ap
}

/// Flies `duration_s`; `doctor(t)` may give a frame to feed right after the simulator's
/// frame of time `t` (its answer is the command the simulator applies, as a vehicle in
/// lockstep would answer it). Returns the truth altitude at each step.
fn fly(
    sim: &mut Simulator,
    sensors: &mut SensorModel,
    ap: &mut Autopilot,
    duration_s: f64,
    mut doctor: impl FnMut(&Measurements) -> Option<Measurements>,
) -> Vec<f64> {
    let end_s = sim.time_s() + duration_s;
    let mut altitudes = Vec::new();
    while sim.time_s() < end_s - 1e-9 {
        let out = sim.outputs();
        let m = balloon_sitl::measurements(&sensors.measure(&out));
        let mut cmd = ap.on_measurements(&m);
        if let Some(bad) = doctor(&m) {
            cmd = ap.on_measurements(&bad);
        }
        sim.set_actuators(Actuators {
            blower_cmd_kgs: cmd.blower_cmd_kgs,
        });
        altitudes.push(out.altitude_m);
        sim.step();
    }
    altitudes
}

/// Within 20 m of the target over the last 200 s.
fn holds_target(altitudes: &[f64]) -> bool {
    altitudes[altitudes.len() - 2_000..]
        .iter()
        .all(|a| (a - TARGET_M).abs() < 20.0)
}

#[test]
fn far_future_and_bogus_frames_mid_flight_are_rejected_and_the_flight_reaches_its_target() {
    let cfg = Config::default();
    let doctored = |m: &Measurements| -> Option<Measurements> {
        let t = m.time_s;
        let at = |time_s: f64| Some(Measurements { time_s, ..*m });
        // Once each, during the climb: time_usec = now + 10^12 us, all ones, 0; NaN and
        // absurd readings with a good time.
        match (t * 10.0).round() as u64 {
            3_000 => at(t + 1e6),
            3_001 => at(u64::MAX as f64 / 1e6),
            3_002 => at(0.0),
            3_003 => Some(Measurements {
                static_pressure_pa: f64::NAN,
                ..*m
            }),
            3_004 => Some(Measurements {
                gps_altitude_m: 2.0e6,
                ..*m
            }),
            _ => None,
        }
    };

    let (mut sim, mut sensors) = simulator(&cfg, START_M);
    let mut ap = autopilot(&cfg);
    let with = fly(&mut sim, &mut sensors, &mut ap, 3_000.0, doctored);
    let check = ap.sensor_check();
    for (reason, n) in [
        (RejectReason::TimeJump, 1),
        (RejectReason::TimeImplausible, 1),
        (RejectReason::TimeBackwards, 1),
        (RejectReason::StaticPressureRange, 1),
        (RejectReason::GnssAltitudeRange, 1),
    ] {
        assert_eq!(check.count(reason), n, "{reason:?}");
    }
    assert_eq!(check.total_rejected(), 5);
    assert_eq!(check.session(), 0, "no frame hijacked the clock");
    let behind_s = sim.time_s() - ap.time_s();
    assert!(
        (behind_s - sim.step_s()).abs() < 1e-6,
        "the flight clock follows the simulator: {} s vs {} s",
        ap.time_s(),
        sim.time_s()
    );
    assert!(ap.sensors_healthy());

    // The same flight without the doctored frames: the very same trajectory.
    let (mut sim, mut sensors) = simulator(&cfg, START_M);
    let mut clean = autopilot(&cfg);
    let without = fly(&mut sim, &mut sensors, &mut clean, 3_000.0, |_| None);
    assert_eq!(with, without);
    assert_eq!(clean.sensor_check().total_rejected(), 0);
    assert!(
        holds_target(&with),
        "final altitude {:.1} m",
        with[with.len() - 1]
    );
}

#[test]
fn a_new_simulator_whose_clock_starts_at_0_is_flown_at_once() {
    let cfg = Config::default();
    let (mut sim, mut sensors) = simulator(&cfg, START_M);
    let mut ap = autopilot(&cfg);
    fly(&mut sim, &mut sensors, &mut ap, 1_000.0, |_| None);
    assert_eq!(ap.sensor_check().total_rejected(), 0);

    // A new simulator 1 km lower, its clock at 0.
    let (mut sim, mut sensors) = simulator(&cfg, START_M - 1_000.0);
    let mut adopted_at = None;
    for k in 0..2 * SESSION_SAMPLES {
        let m = balloon_sitl::measurements(&sensors.measure(&sim.outputs()));
        let cmd = ap.on_measurements(&m);
        if adopted_at.is_none() && ap.sensor_check().session() == 1 {
            adopted_at = Some(k + 1);
        }
        sim.set_actuators(Actuators {
            blower_cmd_kgs: cmd.blower_cmd_kgs,
        });
        sim.step();
    }
    assert_eq!(adopted_at, Some(SESSION_SAMPLES), "resumed at once");
    assert!(ap.time_s() < 1.0, "on the new clock: {}", ap.time_s());
    let est = ap.estimate().expect("estimate");
    assert!(
        (est.altitude_m - (START_M - 1_000.0)).abs() < 20.0,
        "the estimate follows the new simulator: {:.0} m",
        est.altitude_m
    );
    assert_eq!(ap.target_altitude_m(), Some(TARGET_M), "the target is kept");

    let altitudes = fly(&mut sim, &mut sensors, &mut ap, 5_000.0, |_| None);
    assert_eq!(ap.sensor_check().session(), 1);
    assert!(
        holds_target(&altitudes),
        "final altitude {:.1} m",
        altitudes[altitudes.len() - 1]
    );
}
