//! Weather sources against their data: the GRIB2 fixtures written by ecCodes in both
//! packings (tests/fixtures/weather/make_weather.py), their 4-D interpolation at probe
//! points between grid points, levels and times, the errors of broken files, and two
//! flights through soundings: a warm day changes the float altitude by what the statics
//! predict, a uniform 20 m/s west wind carries the balloon east at 20 m/s.

mod common;

use std::path::PathBuf;

use balloon_sim::config::Config;
use balloon_sim::sim::Simulator;
use balloon_sim::weather::{AirPoint, WeatherData, load};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../tests/fixtures/weather")
        .join(name)
}

/// The error of parsing `bytes` (a panic naming `what` if they were accepted).
fn parse_error(bytes: &[u8], origin: &str) -> String {
    match WeatherData::parse(bytes, origin) {
        Ok(w) => panic!("{origin} was accepted: {}", w.describe()),
        Err(e) => e.to_string(),
    }
}

fn field(name: &str) -> balloon_sim::weather::ForecastField {
    match load(&fixture(name)).unwrap() {
        WeatherData::Field(f) => f,
        other => panic!("{name} read as {}", other.kind()),
    }
}

#[test]
fn both_packings_read_to_the_same_field() {
    let simple = field("gfs_simple.grib2");
    let complex = field("gfs_complex.grib2");
    assert_eq!(simple.lats_deg, vec![36.0, 38.0, 40.0, 42.0, 44.0]);
    assert_eq!(simple.lons_deg.len(), 11);
    assert_eq!(simple.levels_pa.len(), 12);
    assert_eq!(simple.levels_pa[0], 100_000.0);
    assert_eq!(simple.times_s, vec![0.0, 10_800.0, 21_600.0, 32_400.0]);
    assert_eq!(simple.reference_time, "2026-12-18T00:00:00Z");
    assert_eq!(simple.lats_deg, complex.lats_deg);
    assert_eq!(simple.levels_pa, complex.levels_pa);
    for (a, b) in simple.planes.iter().zip(&complex.planes) {
        for (x, y) in a.gh_m.iter().zip(&b.gh_m) {
            assert!((x - y).abs() < 0.01, "{x} vs {y}");
        }
        for (x, y) in a.u_mps.iter().zip(&b.u_mps) {
            assert!((x - y).abs() < 1e-3, "{x} vs {y}");
        }
    }
}

#[derive(serde::Deserialize)]
struct Probe {
    latitude_deg: f64,
    longitude_deg: f64,
    time_s: f64,
    altitude_m: f64,
    pressure_pa: f64,
    temperature_k: f64,
    east_mps: f64,
    north_mps: f64,
}

#[test]
fn interpolation_reproduces_the_field_between_grid_points_levels_and_times() {
    let text = std::fs::read_to_string(fixture("gfs_probes.json")).unwrap();
    let probes: Vec<Probe> = serde_json::from_str(&text).unwrap();
    assert_eq!(probes.len(), 9);
    for name in ["gfs_simple.grib2", "gfs_complex.grib2"] {
        let f = field(name);
        for p in &probes {
            let s = f.sample(&AirPoint {
                latitude_deg: p.latitude_deg,
                longitude_deg: p.longitude_deg,
                altitude_m: p.altitude_m,
                time_s: p.time_s,
            });
            let at = format!(
                "{name} at {} {} +{} s {} m",
                p.latitude_deg, p.longitude_deg, p.time_s, p.altitude_m
            );
            assert!(!s.outside, "{at}");
            assert!(
                (s.ambient.pressure_pa / p.pressure_pa - 1.0).abs() < 1e-5,
                "{at}: p {} vs {}",
                s.ambient.pressure_pa,
                p.pressure_pa
            );
            assert!(
                (s.ambient.temperature_k - p.temperature_k).abs() < 1e-3,
                "{at}: T {} vs {}",
                s.ambient.temperature_k,
                p.temperature_k
            );
            assert!(
                (s.wind_ned_mps.y - p.east_mps).abs() < 1e-3,
                "{at}: east {} vs {}",
                s.wind_ned_mps.y,
                p.east_mps
            );
            assert!(
                (s.wind_ned_mps.x - p.north_mps).abs() < 1e-3,
                "{at}: north {} vs {}",
                s.wind_ned_mps.x,
                p.north_mps
            );
        }
    }
}

/// The byte ranges of the GRIB2 messages of a file (section 0 gives each one's length).
fn messages(bytes: &[u8]) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut at = 0;
    while at + 16 <= bytes.len() {
        assert_eq!(&bytes[at..at + 4], b"GRIB");
        let len = u64::from_be_bytes(bytes[at + 8..at + 16].try_into().unwrap()) as usize;
        out.push(at..at + len);
        at += len;
    }
    out
}

#[test]
fn a_truncated_file_is_an_error() {
    let bytes = std::fs::read(fixture("gfs_complex.grib2")).unwrap();
    // Not at a message boundary (a file cut there is a shorter forecast, which the
    // coverage check handles).
    for cut in [bytes.len() - 7, bytes.len() / 2 + 13, 40] {
        let err = parse_error(&bytes[..cut], "cut.grib2");
        assert!(err.contains("cut.grib2"), "{err}");
    }
}

#[test]
fn a_missing_level_is_an_error_naming_it() {
    let bytes = std::fs::read(fixture("gfs_simple.grib2")).unwrap();
    let msgs = messages(&bytes);
    assert_eq!(msgs.len(), 4 * 12 * 4);
    // Drop the 5th message: TMP (the first variable) of the second level at step 0.
    let mut cut = Vec::new();
    for (i, r) in msgs.iter().enumerate() {
        if i != 4 {
            cut.extend_from_slice(&bytes[r.clone()]);
        }
    }
    let err = parse_error(&cut, "gap.grib2");
    assert!(err.contains("missing TMP at 925 hPa, +0 h"), "{err}");
}

#[test]
fn a_corrupt_message_is_an_error() {
    let bytes = std::fs::read(fixture("gfs_simple.grib2")).unwrap();
    let msgs = messages(&bytes);
    // The end marker of a message in the middle.
    let mut bad = bytes.clone();
    bad[msgs[7].end - 1] = b'6';
    let err = parse_error(&bad, "bad.grib2");
    assert!(err.contains("message 8") && err.contains("7777"), "{err}");
    // Its length field.
    let mut bad = bytes.clone();
    bad[msgs[3].start + 15] ^= 0x40;
    let err = parse_error(&bad, "bad.grib2");
    assert!(err.contains("message 4"), "{err}");
}

#[test]
fn a_launch_outside_the_forecast_is_refused_before_the_flight() {
    let mut cfg = Config::default();
    cfg.set_weather_file(&fixture("gfs_simple.grib2")).unwrap();
    // Inside: no error; the launch at 10 m is below the lowest level (1000 hPa, 111 gpm).
    let warnings = cfg.check_weather().unwrap();
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("below the data's lowest level")),
        "{warnings:?}"
    );
    cfg.launch.latitude_deg = 50.0;
    let err = cfg.check_weather().unwrap_err().to_string();
    assert!(err.contains("outside the grid"), "{err}");
    cfg.launch.latitude_deg = 40.0;
    cfg.weather.start_offset_s = 12.0 * 3600.0;
    let err = cfg.check_weather().unwrap_err().to_string();
    assert!(err.contains("start time"), "{err}");
}

#[test]
fn a_forecast_whose_clock_is_not_the_launch_utc_is_warned_about() {
    let clock_warning = |cfg: &Config| {
        cfg.check_weather()
            .unwrap()
            .into_iter()
            .find(|w| w.contains("is not launch.utc"))
    };
    let mut cfg = Config::default();
    cfg.set_weather_file(&fixture("gfs_simple.grib2")).unwrap();
    // The default sky launches on 2026-06-20T22:00Z; the forecast runs from 2026-12-18T00Z.
    cfg.launch.utc = balloon_physics::utc::Utc::parse("2026-06-20T22:00:00Z").unwrap();
    let w = clock_warning(&cfg).expect("a June launch under a December forecast is warned");
    assert!(
        w.contains("2026-12-18T00:00:00Z") && w.contains("2026-06-20T22:00:00Z"),
        "{w}"
    );
    // Two hours into the forecast, launched at that UTC: one clock, no warning.
    cfg.launch.utc = balloon_physics::utc::Utc::parse("2026-12-18T02:00:00Z").unwrap();
    cfg.weather.start_offset_s = 7200.0;
    assert_eq!(clock_warning(&cfg), None);
}

#[test]
fn a_sounding_file_is_recognised_and_read() {
    let w = load(&fixture("sounding_east20.txt")).unwrap();
    assert_eq!(w.kind(), "sounding");
    let s = w.sample(&AirPoint {
        latitude_deg: 0.0,
        longitude_deg: 0.0,
        altitude_m: 20_000.0,
        time_s: 0.0,
    });
    // 39 kt from 270 deg.
    assert!((s.wind_ned_mps.y - 39.0 * 1852.0 / 3600.0).abs() < 1e-9);
    assert!(s.wind_ned_mps.x.abs() < 1e-9);
    // The standard day within the rounding of the table (0.1 hPa, 0.1 C).
    let std = balloon_sim::atmosphere::Atmosphere::standard().at(20_000.0);
    assert!(
        (s.ambient.pressure_pa / std.pressure_pa - 1.0).abs() < 5e-3,
        "{:?}",
        s.ambient
    );
    assert!((s.ambient.temperature_k - std.temperature_k).abs() < 0.3);
}

/// Flies the default vehicle open-loop (no blower) through a sounding for `duration_s`;
/// returns the simulator.
/// An open-loop flight through `sounding` under the paper's constant sun (the gas follows
/// the ambient air by a fixed superheat), so that only the weather's statics move the
/// float. Under the default radiation sky the same 4 h flight shifts by 465.5 m instead of
/// the statics' 493.1 m (measured at the sky merge; the radiation balance's part in that
/// is not separated here).
fn fly(sounding: &str, duration_s: f64) -> Simulator {
    let mut cfg = Config::default();
    cfg.thermal.model = balloon_sim::config::ThermalModel::Constant;
    cfg.sensors.enabled = false;
    cfg.set_weather_file(&fixture(sounding)).unwrap();
    let mut sim = Simulator::new(&cfg);
    sim.release();
    sim.advance(duration_s);
    sim
}

/// Mean altitude over the last `window_s` of a flight continued from `sim`.
fn mean_altitude(sim: &mut Simulator, window_s: f64) -> f64 {
    let n = (window_s / sim.step_s()) as usize;
    let mut sum = 0.0;
    for _ in 0..n {
        sim.step();
        sum += sim.state.altitude_m();
    }
    sum / n as f64
}

#[test]
fn a_warm_sounding_moves_the_float_by_what_the_statics_predict() {
    let mut results = Vec::new();
    for name in ["sounding_standard.txt", "sounding_warm10.txt"] {
        let mut sim = fly(name, 4.0 * 3600.0);
        let flown = mean_altitude(&mut sim, 1800.0);
        let air_kg = sim.state.ballonet_air_kg();
        let w = sim.model.weather().unwrap().clone();
        let density = |h: f64| {
            w.sample(&AirPoint {
                latitude_deg: 0.0,
                longitude_deg: 0.0,
                altitude_m: h,
                time_s: 0.0,
            })
            .ambient
            .density_kgm3
        };
        let predicted = sim.model.cfg.masses().float_altitude_in_m(density, air_kg);
        assert_eq!(sim.weather_outside().steps, 0, "{name}");
        results.push((flown, predicted));
    }
    let (std_flown, std_pred) = results[0];
    let (warm_flown, warm_pred) = results[1];
    let shift_flown = warm_flown - std_flown;
    let shift_pred = warm_pred - std_pred;
    eprintln!(
        "float: standard {std_flown:.1} m (statics {std_pred:.1}), warm {warm_flown:.1} m (statics {warm_pred:.1}); shift {shift_flown:.1} m vs {shift_pred:.1} m"
    );
    // 10 K warmer: the density at a height is lower, the float several hundred m higher.
    assert!(shift_pred > 300.0, "{shift_pred}");
    assert!(
        (shift_flown - shift_pred).abs() < 0.03 * shift_pred,
        "{shift_flown} vs {shift_pred}"
    );
    assert!(
        (std_flown - std_pred).abs() < 20.0,
        "{std_flown} vs {std_pred}"
    );
}

#[test]
fn a_uniform_east_wind_drifts_the_balloon_east_at_its_speed() {
    let spin_up_s = 600.0;
    // Released at its float (a launch into 20 m/s of ground wind drags the pod along the
    // ground: the model lands it), then 10 min to take up the wind's speed.
    let mut cfg = Config::default();
    cfg.sensors.enabled = false;
    cfg.set_weather_file(&fixture("sounding_east20.txt"))
        .unwrap();
    let mut sim = Simulator::new(&cfg);
    sim.state = common::released_at_float(&sim.model, common::TABLE1_AIR_KG);
    sim.advance(spin_up_s);
    assert_eq!(sim.state.phase, balloon_sim::model::Phase::Flying);
    let e0 = sim.state.position_ned_m();
    let t0 = sim.time_s();
    sim.advance(3.0 * 3600.0);
    let d = sim.state.position_ned_m() - e0;
    let dt = sim.time_s() - t0;
    let expected = 20.0 * dt;
    eprintln!(
        "east {:.0} m in {dt:.0} s (20 m/s x t = {expected:.0} m), north {:.1} m",
        d.y, d.x
    );
    assert!((d.y / expected - 1.0).abs() < 0.02, "{} vs {expected}", d.y);
    assert!(d.x.abs() < 0.002 * expected, "{}", d.x);
}
