//! A geofence breach ending in a flight termination, in the in-process closed loop: the
//! balloon climbs towards 20 km drifting east with the wind, leaves its 30 km inclusion
//! circle, the autopilot (GF_ACTION = 4) cuts the pod away, the simulator flies the pod down
//! under its parachute, and the run ends at the landing with both landing points.

use balloon_flight::autopilot::FenceAction;
use balloon_flight::fence::{LatLon, cmd as fence_cmd, distance_m};
use balloon_flight::mission::MissionItem;
use balloon_flight::mission::item::{cmd, frame};
use balloon_sim::config::Config;
use balloon_sitl::in_process::{RunOptions, run_in_process_fenced};

/// How far the predicted landing may be from the simulator's: the prediction integrates
/// the standard atmosphere and the winds the balloon saw on its way up (250 m bands, the
/// balloon's lag behind the air included), the simulator the configured profile plus its
/// gusts. On this seeded flight they agree within about 50 m over an 11 km drift (cut at
/// 6 km); 500 m leaves room for another seed or wind profile without hiding a broken
/// prediction (the drift itself is 20 times that).
const LANDING_BOUND_M: f64 = 500.0;

#[test]
fn a_fence_breach_with_gf_action_4_ends_in_a_parachute_landing_near_the_prediction() {
    let cfg = Config::default();
    let launch = LatLon {
        latitude_deg: cfg.launch.latitude_deg,
        longitude_deg: cfg.launch.longitude_deg,
    };
    let mission = vec![
        MissionItem {
            frame: frame::GLOBAL,
            command: cmd::NAV_TAKEOFF,
            autocontinue: true,
            z: 20_000.0,
            ..Default::default()
        },
        MissionItem {
            seq: 1,
            frame: frame::GLOBAL,
            command: cmd::NAV_LOITER_UNLIM,
            autocontinue: true,
            z: 20_000.0,
            ..Default::default()
        },
    ];
    let fence = vec![MissionItem {
        frame: frame::GLOBAL,
        command: fence_cmd::CIRCLE_INCLUSION,
        param1: 30_000.0,
        x: (launch.latitude_deg * 1e7).round() as i32,
        y: (launch.longitude_deg * 1e7).round() as i32,
        ..Default::default()
    }];
    let opts = RunOptions {
        max_time_s: 30_000.0,
        fence_action: FenceAction::Terminate,
        ..RunOptions::default()
    };
    let run = run_in_process_fenced(&cfg, mission, fence, "fence", &opts).unwrap();
    let s = &run.summary;
    let t = &s.extra["termination"];
    eprintln!("{}", serde_json::to_string_pretty(t).unwrap());
    assert!(
        t["cause"].as_str().unwrap().starts_with("geofence breach"),
        "{t}"
    );
    let ll = |v: &serde_json::Value| LatLon {
        latitude_deg: v["latitude_deg"].as_f64().unwrap(),
        longitude_deg: v["longitude_deg"].as_f64().unwrap(),
    };
    // The cut came as the balloon crossed the circle (10 s of drift at most beyond it).
    let cut = ll(&t["position"]);
    let out_by_m = distance_m(launch, cut) - 30_000.0;
    assert!((0.0..300.0).contains(&out_by_m), "{out_by_m}");
    let predicted = ll(&t["predicted_landing"]);
    let actual = ll(&t["actual_landing"]);
    let error_m = distance_m(predicted, actual);
    assert_eq!(t["prediction_error_m"].as_f64(), Some(error_m));
    assert!(
        error_m < LANDING_BOUND_M,
        "landing {error_m:.0} m from the prediction"
    );
    // The pod drifted downwind (east) from the cut, on the ground at a parachute's rate.
    assert!(actual.longitude_deg > cut.longitude_deg);
    let rate = t["actual_landing"]["descent_rate_mps"].as_f64().unwrap();
    assert!((4.5..6.5).contains(&rate), "{rate}");
    // The run ended at the landing, with the events the operator saw.
    let landed_at = t["actual_landing"]["time_s"].as_f64().unwrap();
    assert!(
        (s.sim_time_s - landed_at).abs() < 0.2,
        "{} vs {landed_at}",
        s.sim_time_s
    );
    assert!(
        s.events
            .iter()
            .any(|e| e.contains("Flight termination (geofence breach"))
    );
    assert!(s.events.iter().any(|e| e.contains("Predicted landing")));
    assert!(s.events.iter().any(|e| e.contains("pod landed at")));
    // The time series: the termination flag and the predicted point from the cut on; the
    // truth is the pod's after the cut and ends on the ground.
    let flag = run.series.column("terminated_bool").unwrap();
    let lat = run.series.column("predicted_landing_lat_deg").unwrap();
    let alt = run.series.column("altitude_m").unwrap();
    let first = flag.iter().position(|&f| f == 1.0).unwrap();
    assert!(flag[first..].iter().all(|&f| f == 1.0) && flag[..first].iter().all(|&f| f == 0.0));
    assert!(lat[..first].iter().all(|v| v.is_nan()));
    assert_eq!(lat[lat.len() - 1], predicted.latitude_deg);
    assert!(alt[alt.len() - 1].abs() < 1.0, "{}", alt[alt.len() - 1]);
    eprintln!(
        "cut {:.0} m out at {:.0} m, landed {error_m:.0} m from the prediction after {:.0} s",
        out_by_m,
        t["altitude_m"].as_f64().unwrap(),
        t["actual_landing"]["descent_time_s"].as_f64().unwrap()
    );
}
