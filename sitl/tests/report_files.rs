//! The report writers end to end: a synthetic 20,000 s run at 1 Hz with every standard
//! column is written to a temporary directory, and each file is read back the way a
//! person's tools would read it (CSV text, JSON, PNG chunks).

use std::path::Path;
use std::time::Instant;

use balloon_sitl::report::{
    ReportError, Summary, TargetCriteria, TimeSeries, standard_plots, target_summaries_of,
};

const ROWS: usize = 20_000;

/// Every column `standard_plots` knows, as `(name, unit)`.
const COLUMNS: &[(&str, &str)] = &[
    ("time", "s"),
    ("altitude", "m"),
    ("target_altitude", "m"),
    ("north", "m"),
    ("east", "m"),
    ("vn", "mps"),
    ("ve", "mps"),
    ("vd", "mps"),
    ("buoyancy", "n"),
    ("weight", "n"),
    ("drag", "n"),
    ("net_lift", "n"),
    ("accel_down", "mps2"),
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
    ("dp_limit", "pa"),
    ("dp_estimate", "pa"),
    ("helium_superheat", "k"),
    ("air_superheat", "k"),
    ("ambient_temp", "k"),
    ("blower_cmd", "kgs"),
    ("blower_flow", "kgs"),
];

/// Targets: 18 km, then 19 km from t = 5,000 s, then an unreachable 30 km from
/// t = 12,000 s. The altitude follows at most 2 m/s and cannot exceed 20 km.
fn target_at(t: f64) -> f64 {
    match t {
        t if t < 5_000.0 => 18_000.0,
        t if t < 12_000.0 => 19_000.0,
        _ => 30_000.0,
    }
}

fn synthetic_run() -> TimeSeries {
    let mut ts = TimeSeries::new();
    for (name, unit) in COLUMNS {
        ts.add_column(name, unit).expect("valid column");
    }
    ts.reserve(ROWS);
    let mut altitude = 17_500.0_f64;
    let mut row = vec![0.0; COLUMNS.len()];
    for i in 0..ROWS {
        let t = i as f64;
        let target = target_at(t);
        let climb = ((target - altitude) * 0.01).clamp(-2.0, 2.0);
        altitude = (altitude + climb).min(20_000.0);
        let w = t / 600.0;
        let dp = 150.0 + 60.0 * (t / 3_000.0).sin() + if i == 15_432 { 250.0 } else { 0.0 };
        let values = [
            t,
            altitude,
            target,
            3.0 * t,
            -1.5 * t + 200.0 * w.sin(),
            3.0 + 0.2 * w.sin(),
            -1.5 + 0.3 * w.cos(),
            -climb,
            10_000.0 + 20.0 * w.sin(),
            10_000.0,
            -5.0 * climb,
            20.0 * w.sin(),
            0.01 * w.cos(),
            4.0 * (t / 30.0).sin(),
            2.0 * (t / 45.0).cos(),
            0.5 * (t / 30.0).sin(),
            0.3 * (t / 45.0).cos(),
            -50.0,
            2_000.0 + 30.0 * (t / 30.0).cos(),
            9_000.0 + 100.0 * w.sin(),
            1_500.0 - 100.0 * w.sin(),
            300.0 - 10.0 * w.sin(),
            dp,
            400.0,
            // The estimator has not converged during the first 100 s: NaN.
            if t < 100.0 { f64::NAN } else { dp + 5.0 },
            8.0 * (std::f64::consts::TAU * t / 86_400.0).sin().max(0.0),
            3.0 * (std::f64::consts::TAU * t / 86_400.0).sin().max(0.0),
            216.65,
            if climb < 0.0 { 0.05 } else { 0.0 },
            if climb < 0.0 { 0.048 } else { 0.0 },
        ];
        row.copy_from_slice(&values);
        ts.push_row(&row).expect("row of full width");
    }
    ts
}

/// CRC-32 (IEEE, as in PNG), bitwise: a few hundred chunks need no table.
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0_u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// Checks the PNG structure (signature, IHDR first, every chunk's CRC, IDAT present, IEND
/// last) and returns the IHDR width and height.
fn png_dimensions(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).expect("PNG readable");
    assert!(
        bytes.len() > 10_000,
        "{}: only {} bytes, an empty figure?",
        path.display(),
        bytes.len()
    );
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
    let be32 = |at: usize| u32::from_be_bytes(bytes[at..at + 4].try_into().expect("4 bytes"));
    let mut at = 8;
    let mut chunks = Vec::new();
    while at < bytes.len() {
        let len = be32(at) as usize;
        let kind = &bytes[at + 4..at + 8];
        let data_end = at + 8 + len;
        assert_eq!(
            crc32(&bytes[at + 4..data_end]),
            be32(data_end),
            "{}: bad CRC of chunk {}",
            path.display(),
            String::from_utf8_lossy(kind)
        );
        chunks.push(kind.to_vec());
        at = data_end + 4;
    }
    assert_eq!(chunks.first().map(Vec::as_slice), Some(&b"IHDR"[..]));
    assert_eq!(chunks.last().map(Vec::as_slice), Some(&b"IEND"[..]));
    assert!(chunks.iter().any(|c| c == b"IDAT"));
    assert_eq!(be32(8), 13, "IHDR length");
    (be32(16), be32(20))
}

#[test]
fn report_csv_has_name_unit_header_every_row_and_empty_nan() {
    let dir = tempfile::tempdir().expect("tempdir");
    let ts = synthetic_run();
    let path = dir.path().join("run.csv");
    let started = Instant::now();
    ts.write_csv(&path).expect("CSV written");
    eprintln!("CSV {ROWS} x {}: {:?}", COLUMNS.len(), started.elapsed());

    let text = std::fs::read_to_string(&path).expect("CSV readable");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    assert_eq!(header.len(), COLUMNS.len());
    assert_eq!(
        &header[..4],
        &["time_s", "altitude_m", "target_altitude_m", "north_m"]
    );
    assert!(header.contains(&"accel_down_mps2"));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), ROWS);
    assert!(rows.iter().all(|r| r.len() == COLUMNS.len()));

    let estimate = header
        .iter()
        .position(|&h| h == "dp_estimate_pa")
        .expect("dp_estimate_pa column");
    assert_eq!(rows[0][estimate], "", "NaN is written as an empty field");
    assert_eq!(rows[99][estimate], "");
    let value: f64 = rows[100][estimate].parse().expect("a number after 100 s");
    assert_eq!(value, ts.column("dp_estimate_pa").expect("column")[100]);
    assert_eq!(rows[ROWS - 1][0], "19999.0");
}

#[test]
fn report_summary_json_parses_back_with_targets_and_null_for_never_reached() {
    let dir = tempfile::tempdir().expect("tempdir");
    let ts = synthetic_run();
    let mut summary = Summary {
        completed: true,
        sim_time_s: ROWS as f64,
        wall_time_s: 1.25,
        controller: "ballonet-pid".into(),
        mission: "three-steps".into(),
        targets: target_summaries_of(&ts, &TargetCriteria::default()).expect("targets"),
        events: vec!["t=12000 s: target 30000 m".into()],
        ..Summary::default()
    };
    summary.record_maxima(&ts);
    summary
        .extra
        .insert("final_helium_kg".into(), serde_json::json!(1_234.5));
    let path = dir.path().join("summary.json");
    summary.write_json(&path).expect("summary written");

    let text = std::fs::read_to_string(&path).expect("readable");
    assert!(text.contains("\n  \"completed\": true"), "pretty:\n{text}");
    let json: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
    for field in [
        "completed",
        "burst",
        "sim_time_s",
        "wall_time_s",
        "max_dp_pa",
        "max_blower_flow_kgs",
        "max_vertical_speed_ms",
        "max_cable_tension_n",
        "max_pod_angle_deg",
        "controller",
        "mission",
        "targets",
        "events",
        "extra",
    ] {
        assert!(json.get(field).is_some(), "missing {field} in\n{text}");
    }
    assert_eq!(json["burst"], false);
    assert_eq!(json["controller"], "ballonet-pid");
    assert_eq!(
        json["max_dp_pa"],
        serde_json::json!(150.0 + 60.0 * (15_432.0_f64 / 3_000.0).sin() + 250.0)
    );
    assert_eq!(json["max_vertical_speed_ms"], 2.0);
    assert_eq!(json["extra"]["final_helium_kg"], 1_234.5);

    let targets = json["targets"].as_array().expect("targets array");
    assert_eq!(targets.len(), 3);
    let altitudes: Vec<f64> = targets
        .iter()
        .map(|t| t["altitude_m"].as_f64().expect("altitude_m"))
        .collect();
    assert_eq!(altitudes, [18_000.0, 19_000.0, 30_000.0]);
    assert_eq!(targets[1]["commanded_at_s"], 5_000.0);
    assert!(targets[0]["reached_at_s"].as_f64().expect("18 km reached") > 0.0);
    assert!(targets[1]["reached_at_s"].as_f64().expect("19 km reached") > 5_000.0);
    assert!(
        targets[2]["reached_at_s"].is_null(),
        "30 km is never reached"
    );
    assert!(targets[2]["hold_error_m"].is_null());
    for t in targets {
        assert!(t["overshoot_m"].as_f64().expect("overshoot_m") >= 0.0);
    }

    // serde_json's default float parser may be 1 ulp off: compare with a tolerance.
    let back: Summary = serde_json::from_str(&text).expect("parses into Summary");
    assert_eq!(back.targets.len(), summary.targets.len());
    for (a, b) in back.targets.iter().zip(&summary.targets) {
        let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * y.abs().max(1.0);
        assert!(close(a.altitude_m, b.altitude_m) && close(a.overshoot_m, b.overshoot_m));
        assert_eq!(a.reached_at_s.is_some(), b.reached_at_s.is_some());
        if let (Some(x), Some(y)) = (a.reached_at_s, b.reached_at_s) {
            assert!(close(x, y), "{x} vs {y}");
        }
    }
    assert_eq!(back.mission, "three-steps");
}

#[test]
fn report_standard_plots_writes_every_figure_as_a_valid_png() {
    let dir = tempfile::tempdir().expect("tempdir");
    let ts = synthetic_run();
    let started = Instant::now();
    let files = standard_plots(dir.path(), &ts).expect("plots written");
    eprintln!(
        "{} figures from {ROWS} rows: {:?}",
        files.len(),
        started.elapsed()
    );

    let names: Vec<String> = files
        .iter()
        .map(|p| {
            p.file_name()
                .expect("file name")
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    assert_eq!(
        names,
        [
            "fig05_motion.png",
            "fig06_vertical_forces.png",
            "fig07_pod.png",
            "fig10_volumes.png",
            "fig11_pressure.png",
            "fig12_temperatures.png",
            "sky.png",
            "blower.png",
        ]
    );
    for path in &files {
        assert!(path.starts_with(dir.path()));
        let (width, height) = png_dimensions(path);
        assert!(
            width >= 800 && height >= 400,
            "{}: {width}x{height}",
            path.display()
        );
    }
    // Four panels in a 2 x 2 grid; one panel alone.
    assert_eq!(png_dimensions(&files[0]), (1_600, 890));
    assert_eq!(png_dimensions(&files[4]), (800, 470));

    if let Ok(keep) = std::env::var("REPORT_KEEP_PNG") {
        for path in &files {
            let to = Path::new(&keep).join(path.file_name().expect("name"));
            std::fs::copy(path, to).expect("copy for viewing");
        }
    }
}

#[test]
fn report_missing_columns_are_skipped_and_missing_time_is_an_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut ts = TimeSeries::new();
    let t = ts.add_column("time", "s").expect("time");
    let dp = ts.add_column("dp", "pa").expect("dp");
    for i in 0..100 {
        ts.row()
            .set(t, f64::from(i))
            .set(dp, 100.0 + f64::from(i % 7));
    }
    let files = standard_plots(dir.path(), &ts).expect("plots");
    // dp alone: the pressure figure and the day-and-night figure's dp panel.
    assert_eq!(
        files,
        [
            dir.path().join("fig11_pressure.png"),
            dir.path().join("sky.png")
        ]
    );
    png_dimensions(&files[0]);

    let mut no_time = TimeSeries::new();
    no_time.add_column("dp", "pa").expect("dp");
    no_time.push_row(&[1.0]).expect("row");
    assert!(matches!(
        standard_plots(dir.path(), &no_time),
        Err(ReportError::MissingColumn { header }) if header == "time_s"
    ));
}
