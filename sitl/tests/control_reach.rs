//! A target below the altitudes the envelope can hold in sunlight: the closed loop flies as
//! far down as the pressure ceiling allows, never above the limit, and says once that the
//! target is out of reach (STATUSTEXT in the autopilot process; an event here).

use balloon_flight::mission::MissionItem;
use balloon_flight::mission::item::{cmd, frame};
use balloon_sitl::in_process::{RunOptions, run_in_process};

/// Today's default vehicle under the paper's constant sun (`thermal.model = "constant"`):
/// the model these controller figures were measured with (docs/control.md); with the
/// radiation balance of the default config see `docs/performance.md` (72 h flights).
fn constant_sun() -> balloon_sim::config::Config {
    let mut cfg = balloon_sim::config::Config::default();
    cfg.thermal.model = balloon_sim::config::ThermalModel::Constant;
    cfg
}

fn item(seq: u16, command: u16, z: f32) -> MissionItem {
    MissionItem {
        seq,
        frame: frame::GLOBAL,
        command,
        current: seq == 0,
        autocontinue: true,
        param1: 0.0,
        param2: 0.0,
        param3: 0.0,
        param4: 0.0,
        x: 0,
        y: 0,
        z,
    }
}

#[test]
fn an_unreachable_low_target_is_reported_and_the_envelope_stays_under_the_limit() {
    let cfg = constant_sun();
    // Climb to 12 km, then ask for 3 km: the ballonet cannot make the balloon heavy enough
    // there in daylight (warm ballonet air raises the pressure, not the weight).
    let items = vec![
        item(0, cmd::NAV_TAKEOFF, 12_000.0),
        item(1, cmd::NAV_WAYPOINT, 3_000.0),
        item(2, cmd::NAV_LOITER_UNLIM, 3_000.0),
    ];
    let opts = RunOptions {
        max_time_s: 24_000.0,
        ..RunOptions::default()
    };
    let run = run_in_process(&cfg, items, "low", &opts).unwrap();
    let s = &run.summary;
    let said: Vec<&String> = s
        .events
        .iter()
        .filter(|e| e.contains("3000 m out of reach"))
        .collect();
    assert_eq!(said.len(), 1, "events: {:#?}", s.events);
    let alt = run.series.column("altitude_m").unwrap();
    let lowest = alt[alt.len() / 2..]
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    assert!(lowest > 5_000.0, "went down to {lowest} m");
    assert!(s.max_dp_pa < 500.0, "{}", s.max_dp_pa);
    assert!(!s.burst);
    eprintln!(
        "{}; lowest {lowest:.0} m, max dp {:.1} Pa",
        said[0], s.max_dp_pa
    );
}
