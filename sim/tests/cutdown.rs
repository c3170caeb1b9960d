//! The cut-down (flight termination) in the simulator: the pod under its parachute falls at
//! the drag-limited rate through the configured winds and lands; the sensors, which are on
//! the pod, follow it; the freed balloon rises.

use balloon_sim::config::Config;
use balloon_sim::model::{Actuators, Phase};
use balloon_sim::sensors::SensorModel;
use balloon_sim::sim::Simulator;

/// A simulator floating at about `altitude_m`, released, blower off.
fn floating(cfg: &Config, altitude_m: f64) -> Simulator {
    let mut sim = Simulator::new(cfg);
    let air = cfg.gas.initial_ballonet_air_kg;
    sim.model.place_at(&mut sim.state, altitude_m, air);
    sim.release();
    sim.set_actuators(Actuators::default());
    sim.advance(5.0);
    sim
}

/// `integral wind(h) / v_t(h) dh` from the ground to `h0` (the pod drifts with the wind it
/// falls through), north and east, m; and the descent time `integral dh / v_t(h)`, s.
fn expected_drift(cfg: &Config, h0: f64) -> (f64, f64, f64) {
    let sim = Simulator::new(cfg);
    let atm = sim.model.atmosphere();
    let m = cfg.pod.mass_kg;
    let cda = cfg.pod.descent_drag_area_m2();
    let (mut n, mut e, mut t) = (0.0, 0.0, 0.0);
    let dh = 1.0;
    let mut h = cfg.launch.ground_altitude_m + 0.5 * dh;
    while h < h0 {
        let a = atm.at(h);
        let v = (2.0 * m * a.gravity_mps2 / (a.density_kgm3 * cda)).sqrt();
        let w = sim.model.wind.at(h);
        n += w.x / v * dh;
        e += w.y / v * dh;
        t += dh / v;
        h += dh;
    }
    (n, e, t)
}

#[test]
fn the_pod_lands_under_its_parachute_downwind_at_the_drag_limited_rate() {
    let mut cfg = Config::default();
    cfg.wind.turbulence.enabled = false;
    let mut sim = floating(&cfg, 12_000.0);
    let before = sim.outputs();
    assert!(sim.cut());
    assert!(!sim.cut(), "a second cut changes nothing");
    assert_eq!(sim.state.phase, Phase::Descending);
    let start = sim.outputs();
    let pod_start_m = start.altitude_m;
    assert!(
        pod_start_m < before.altitude_m,
        "the sensors are on the pod, below"
    );
    assert_eq!((start.dp_pa, start.cable_tension_n), (0.0, 0.0));
    let mut sensors = SensorModel::new(&cfg.sensors, &cfg.launch);
    let mut max_rate: f64 = 0.0;
    while sim.landing().is_none() && sim.time_s() < 20_000.0 {
        sim.step();
        let r = sensors.measure(&sim.outputs());
        max_rate = max_rate.max(r.gps_velocity_ned_mps[2]);
        // The freed balloon never comes down in this model.
        assert!(sim.cut_down().unwrap().balloon.altitude_m() > 11_000.0);
    }
    let l = sim.landing().expect("the pod lands");
    assert_eq!(sim.state.phase, Phase::Landed);
    let (n, e, t) = expected_drift(&cfg, pod_start_m);
    let cut_at = sim.cut_down().unwrap().at_s;
    let took = l.time_s - cut_at;
    assert!((took / t - 1.0).abs() < 0.02, "descent {took} s vs {t} s");
    // Relative to where the pod was at the cut.
    let dn = l.north_m - start.position_ned_m[0];
    let de = l.east_m - start.position_ned_m[1];
    assert!((de / e - 1.0).abs() < 0.05, "east drift {de} vs {e}");
    assert!(
        (dn - n).abs() < 0.05 * n.abs() + 50.0,
        "north drift {dn} vs {n}"
    );
    // The touchdown rate is the sea-level terminal rate of the defaults (~5.5 m/s).
    assert!((5.0..6.0).contains(&l.descent_rate_mps), "{l:?}");
    assert!(
        max_rate > 10.0,
        "faster in the thin air up high: {max_rate}"
    );
    // The landing point is the sensor model's position of the landing.
    let (lat, lon) = balloon_sim::sensors::lat_lon_deg(
        cfg.launch.latitude_deg,
        cfg.launch.longitude_deg,
        l.north_m,
        l.east_m,
    );
    assert_eq!((lat, lon), (l.latitude_deg, l.longitude_deg));
    // The freed balloon, 30 kg lighter, rose above where it was cut.
    let b = sim.cut_down().unwrap().balloon;
    assert!(
        b.altitude_m() > before.altitude_m + 300.0,
        "{}",
        b.altitude_m()
    );
    // Nothing releases a landed pod again.
    sim.release();
    sim.step();
    assert_eq!(sim.state.phase, Phase::Landed);
    assert_eq!(sim.landing(), Some(l));
}
