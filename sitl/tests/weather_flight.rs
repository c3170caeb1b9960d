//! `balloon-sitl mission/profile_event.waypoints --in-process --config
//! sim/configs/constant_sun.toml --weather FILE --out DIR` as the README shows it, through the GRIB2 forecast fixture and a sounding fixture
//! (tests/fixtures/weather, written by ecCodes / make_weather.py): the flight completes,
//! the summary names the weather, and the track files and the map are written and agree
//! with the series.

use std::path::Path;
mod common;

use common::{sitl, summary};

fn fly(weather: Option<&str>, dir: &Path) -> (serde_json::Value, String) {
    let mut c = sitl();
    // The constant sun (18 365 s of event profile): the fixture forecast covers 9 h, and the
    // default sky's dawn launch flies 67 320 s, most of it past the forecast.
    c.args([
        "mission/profile_event.waypoints",
        "--in-process",
        "--config",
        "sim/configs/constant_sun.toml",
        "--out",
    ])
    .arg(dir);
    if let Some(w) = weather {
        c.arg("--weather").arg(w);
    }
    let out = c.output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stderr}");
    (summary(dir), stderr)
}

/// The last position of the series (north, east, m).
fn last_north_east(dir: &Path) -> (f64, f64) {
    let csv = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let last: Vec<&str> = csv.lines().last().unwrap().split(',').collect();
    (
        last[col("north_m")].parse().unwrap(),
        last[col("east_m")].parse().unwrap(),
    )
}

#[test]
fn a_flight_through_the_grib2_forecast_writes_the_track_and_map() {
    let dir = tempfile::tempdir().unwrap();
    let (summary, stderr) = fly(Some("tests/fixtures/weather/gfs_complex.grib2"), dir.path());
    assert_eq!(summary["completed"], true, "{summary}");
    let w = &summary["extra"]["weather"];
    assert_eq!(w["kind"], "grib2 forecast field", "{summary}");
    // Only the first metres above the launch (10 m, below the 1000 hPa level at 111 m)
    // are outside the field; the warning says so before the flight.
    assert!(stderr.contains("below the data's lowest level"), "{stderr}");
    let outside = w["outside_data_s"].as_f64().unwrap();
    assert!(outside > 0.0 && outside < 120.0, "{outside}");

    let g: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("track.geojson")).unwrap()).unwrap();
    let features = g["features"].as_array().unwrap();
    let coords = features[0]["geometry"]["coordinates"].as_array().unwrap();
    assert_eq!(coords[0][0], 116.0);
    assert_eq!(coords[0][1], 40.0);
    let kinds: Vec<&str> = features[1..]
        .iter()
        .map(|f| f["properties"]["kind"].as_str().unwrap())
        .collect();
    assert_eq!(kinds, vec!["start", "target", "target", "target", "end"]);
    // The end of the track is where the series ends: east by the field's westerlies.
    let (north_m, east_m) = last_north_east(dir.path());
    let end = coords.last().unwrap();
    let (lat, lon) = (end[1].as_f64().unwrap(), end[0].as_f64().unwrap());
    let r = 6_371_008.8;
    assert!((lat - 40.0 - (north_m / r).to_degrees()).abs() < 1e-9);
    assert!((lon - 116.0 - (east_m / (r * 40f64.to_radians().cos())).to_degrees()).abs() < 1e-9);
    assert!(east_m > 100_000.0, "{east_m}");
    eprintln!("GRIB2 flight: end {north_m:.0} m north, {east_m:.0} m east ({lat:.4} N {lon:.4} E)");

    let kml = std::fs::read_to_string(dir.path().join("track.kml")).unwrap();
    assert!(
        kml.contains("<LineString>") && kml.contains("end at"),
        "{kml:.300}"
    );
    assert_eq!(kml.matches("<Placemark>").count(), 6);
    let png = std::fs::read(dir.path().join("track.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn a_warm_sounding_flies_and_the_default_summary_has_no_weather() {
    let dir = tempfile::tempdir().unwrap();
    // The warm day (calm): the launch in 20 m/s of ground wind of sounding_east20 would
    // drag the pod along the ground, which the model lands at once (see docs/model.md).
    let (summary, _) = fly(
        Some("tests/fixtures/weather/sounding_warm10.txt"),
        dir.path(),
    );
    assert_eq!(summary["completed"], true, "{summary}");
    assert_eq!(summary["extra"]["weather"]["kind"], "sounding");
    assert_eq!(summary["extra"]["weather"]["outside_data_s"], 0.0);
    let (north_m, east_m) = last_north_east(dir.path());
    assert!(
        north_m.abs() < 1.0 && east_m.abs() < 1.0,
        "calm: {north_m} {east_m}"
    );

    let dir = tempfile::tempdir().unwrap();
    let (summary, stderr) = fly(None, dir.path());
    assert!(summary["extra"].get("weather").is_none(), "{summary}");
    assert!(!stderr.contains("weather"), "{stderr}");
    assert!(dir.path().join("track.geojson").exists());
}

#[test]
fn a_launch_outside_the_forecast_exits_2_before_flying() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("far.toml");
    std::fs::write(&cfg, "[launch]\nlatitude_deg = 50.0\n").unwrap();
    let out = sitl()
        .args([
            "mission/profile_event.waypoints",
            "--in-process",
            "--weather",
        ])
        .arg("tests/fixtures/weather/gfs_simple.grib2")
        .arg("--config")
        .arg(&cfg)
        .arg("--out")
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("outside the grid") && stderr.contains("weather.file"),
        "{stderr}"
    );
    assert!(!dir.path().join("out/summary.json").exists());
}

#[test]
fn a_batch_through_a_forecast_spreads_the_tracks_by_its_seeded_wind_error() {
    use balloon_sim::config::Config;
    use balloon_sitl::batch::vary;
    use balloon_sitl::in_process::{RunOptions, run_in_process_believing};
    let mut base = Config::default();
    base.set_weather_file(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/weather/gfs_complex.grib2"),
    )
    .unwrap();
    let items = balloon_flight::mission::formats::read_file(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../mission/profile_event.waypoints"),
    )
    .unwrap()
    .items;
    let end = |seed: u64| {
        let d = vary(&base, seed);
        assert!(d.truth.weather.perturbation.sigma_mps > 0.0);
        let run = run_in_process_believing(
            &d.truth,
            &d.believed,
            items.clone(),
            vec![],
            "b",
            &RunOptions::default(),
        )
        .unwrap();
        let n = run.series.column("north_m").unwrap();
        let e = run.series.column("east_m").unwrap();
        (n[n.len() - 1], e[e.len() - 1], run.summary.sim_time_s)
    };
    let a = end(11);
    let b = end(12);
    assert_eq!(a, end(11), "the same seed flies the same track");
    let apart_m = (a.0 - b.0).hypot(a.1 - b.1);
    eprintln!(
        "seed 11 ends {:.0} m N {:.0} m E at {:.0} s; seed 12 {:.0} m N {:.0} m E at {:.0} s; {apart_m:.0} m apart",
        a.0, a.1, a.2, b.0, b.1, b.2
    );
    // 2 m/s of correlated error over ~5 h: kilometres, not metres, and not the whole drift.
    assert!(apart_m > 2_000.0 && apart_m < 200_000.0, "{apart_m}");
}
