//! The estimator against the simulator's truth (moved from the flight core's unit tests:
//! the core does not link the simulator).

use balloon_flight::estimator::Estimator;
use balloon_flight::vehicle::VehicleParams;
use balloon_sim::config::Config;
use balloon_sim::sensors::SensorModel;
use balloon_sim::sim::Simulator;

fn fly(cfg: &Config, seconds: f64, blower: f64) -> (Simulator, Estimator, Vec<(f64, f64)>) {
    let mut sim = Simulator::new(cfg);
    let mut sensors = SensorModel::new(&cfg.sensors, &cfg.launch);
    let mut est = Estimator::new(VehicleParams::from_description(&cfg.vehicle()));
    sim.release();
    let mut errors = Vec::new();
    sim.set_actuators(balloon_sim::model::Actuators {
        blower_cmd_kgs: blower,
    });
    for _ in 0..(seconds as usize) {
        sim.advance(1.0);
        let out = sim.outputs();
        let e = est
            .update(&balloon_sitl::measurements(&sensors.measure(&out)))
            .unwrap();
        errors.push((
            e.altitude_m - out.altitude_m,
            e.ballonet_air_kg - out.ballonet_air_kg,
        ));
    }
    (sim, est, errors)
}

#[test]
fn perfect_sensors_track_altitude_and_air_exactly_enough() {
    let mut cfg = Config::default();
    cfg.sensors.enabled = false;
    let (sim, est, errors) = fly(&cfg, 3000.0, 0.1);
    let out = sim.outputs();
    let e = est.estimate().unwrap();
    assert!(
        (e.altitude_m - out.altitude_m).abs() < 0.5,
        "{:?}",
        errors.last()
    );
    assert!((e.ballonet_air_kg - out.ballonet_air_kg).abs() < 0.05);
    assert!((e.vertical_speed_mps + out.velocity_ned_mps[2]).abs() < 0.05);
}

#[test]
fn noisy_gps_is_filtered() {
    let cfg = Config::default();
    let (_, _, errors) = fly(&cfg, 2000.0, 0.0);
    let tail = &errors[1000..];
    let rms = (tail.iter().map(|e| e.0 * e.0).sum::<f64>() / tail.len() as f64).sqrt();
    // Raw GNSS noise is 3 m; the filter must do clearly better.
    assert!(rms < 1.5, "altitude rms error {rms}");
}

#[test]
fn heaviness_matches_truth_when_full() {
    let mut cfg = Config::default();
    cfg.sensors.enabled = false;
    let mut sim = Simulator::new(&cfg);
    let m = VehicleParams::from_description(&cfg.vehicle()).masses();
    let atm = balloon_physics::atmosphere::Atmosphere::standard();
    sim.model.place_at(
        &mut sim.state,
        15_000.0,
        m.neutral_air_kg(&atm, 15_000.0) + 2.0,
    );
    let out = sim.outputs();
    let mut params = VehicleParams::from_description(&cfg.vehicle());
    // The flow meter integrates from the launch fill: start it at the placed fill.
    params.initial_ballonet_air_kg = out.ballonet_air_kg;
    let mut est = Estimator::new(params);
    let mut sensors = SensorModel::new(&cfg.sensors, &cfg.launch);
    let e = est
        .update(&balloon_sitl::measurements(&sensors.measure(&out)))
        .unwrap();
    assert!(e.full);
    let truth = (out.weight_n - out.buoyancy_n) / out.ambient.gravity_mps2;
    assert!(
        (e.heaviness_kg - truth).abs() < 0.05,
        "{} vs {truth}",
        e.heaviness_kg
    );
    assert!((e.heaviness_kg - 2.0).abs() < 0.1);
}
