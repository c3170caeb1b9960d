//! The sun against published reference values: the example of NREL's Solar Position
//! Algorithm report (Reda & Andreas, NREL/TP-560-34302, 2003, rev. 2008, Table A4.1 inputs
//! and its results), within 0.01 deg, and its sunrise / sun transit / sunset times (within 5 s); and
//! `balloon-sim sun` as a user runs it.

use std::process::Command;

use balloon_physics::sun;
use balloon_physics::utc::Utc;

/// The report's example: 2003-10-17 12:30:30 local time at -7 h, Golden (Colorado).
const SPA_UTC: &str = "2003-10-17T19:30:30Z";
const SPA_LAT_DEG: f64 = 39.742476;
const SPA_LON_DEG: f64 = -105.1786;
const SPA_ELEVATION_M: f64 = 1830.14;
const SPA_DELTA_T_S: f64 = 67.0;
const SPA_PRESSURE_MBAR: f64 = 820.0;
const SPA_TEMPERATURE_C: f64 = 11.0;
/// The report's results: topocentric zenith (with its refraction correction) and azimuth
/// (eastward from north), deg; and the elevation before refraction, e0.
const SPA_ZENITH_DEG: f64 = 50.11162;
const SPA_AZIMUTH_DEG: f64 = 194.34024;
const SPA_E0_DEG: f64 = 39.872046;

/// The report's atmospheric refraction correction, Eq 42, deg.
fn spa_refraction_deg(e0_deg: f64) -> f64 {
    (SPA_PRESSURE_MBAR / 1010.0) * (283.0 / (273.0 + SPA_TEMPERATURE_C)) * 1.02
        / (60.0 * (e0_deg + 10.3 / (e0_deg + 5.11)).to_radians().tan())
}

#[test]
fn nrel_spa_report_example_within_a_hundredth_of_a_degree() {
    let t = Utc::parse(SPA_UTC).unwrap();
    let p = sun::position_with_delta_t(t, SPA_LAT_DEG, SPA_LON_DEG, SPA_ELEVATION_M, SPA_DELTA_T_S)
        .unwrap();
    println!(
        "SPA example: elevation {:.6} (report e0 {SPA_E0_DEG}), azimuth {:.6} (report {SPA_AZIMUTH_DEG})",
        p.elevation_deg, p.azimuth_deg
    );
    assert!((p.elevation_deg - SPA_E0_DEG).abs() < 0.01, "{p:?}");
    assert!((p.azimuth_deg - SPA_AZIMUTH_DEG).abs() < 0.01, "{p:?}");
    // The report's zenith is refracted: our unrefracted elevation plus its Eq 42.
    let zenith = 90.0 - (p.elevation_deg + spa_refraction_deg(p.elevation_deg));
    assert!((zenith - SPA_ZENITH_DEG).abs() < 0.01, "{zenith}");
    // The estimated Delta T (~64.5 s for 2003) moves nothing that matters.
    let est = sun::position(t, SPA_LAT_DEG, SPA_LON_DEG, SPA_ELEVATION_M).unwrap();
    assert!((est.elevation_deg - p.elevation_deg).abs() < 1e-3);
}

fn seconds_between(a: Utc, b: Utc) -> f64 {
    (a.unix_s() - b.unix_s()).abs()
}

#[test]
fn nrel_spa_report_sunrise_transit_and_sunset() {
    // The report: sunrise 06:12:43, sun transit 11:46:04, sunset 17:18:51 local (-7 h).
    let local_midnight = Utc::parse("2003-10-17T07:00:00Z").unwrap();
    let e = sun::day_events(local_midnight, SPA_LAT_DEG, SPA_LON_DEG, SPA_DELTA_T_S).unwrap();
    let want = |s: &str| Utc::parse(s).unwrap();
    let (rise, noon, set) = (e.sunrise.unwrap(), e.solar_noon.unwrap(), e.sunset.unwrap());
    println!("SPA example day: sunrise {rise}, transit {noon}, sunset {set}");
    // 0.01 deg of the sun's daily turn is 2.4 s: a few seconds is that tolerance.
    assert!(
        seconds_between(rise, want("2003-10-17T13:12:43Z")) < 5.0,
        "{rise}"
    );
    assert!(
        seconds_between(noon, want("2003-10-17T18:46:04Z")) < 5.0,
        "{noon}"
    );
    assert!(
        seconds_between(set, want("2003-10-18T00:18:51Z")) < 5.0,
        "{set}"
    );
    // At transit the sun is highest: a minute either side it is lower.
    let at = |t: Utc| {
        sun::position_with_delta_t(t, SPA_LAT_DEG, SPA_LON_DEG, 0.0, SPA_DELTA_T_S)
            .unwrap()
            .elevation_deg
    };
    assert!(at(noon) > at(noon.plus_s(-60.0)) && at(noon) > at(noon.plus_s(60.0)));
    // At sunrise the centre is 0.8333 deg below the horizon (refraction and radius).
    assert!((at(rise) + 0.8333).abs() < 0.01, "{}", at(rise));
}

#[test]
fn a_polar_night_has_no_sunrise() {
    let e = sun::day_events(
        Utc::parse("2026-12-21T00:00:00Z").unwrap(),
        80.0,
        15.0,
        69.0,
    )
    .unwrap();
    assert_eq!((e.sunrise, e.sunset), (None, None));
}

fn balloon_sim(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_balloon-sim"))
        .args(args)
        .output()
        .expect("cannot start balloon-sim")
}

#[test]
fn sun_command_prints_one_json_object() {
    let o = balloon_sim(&[
        "sun",
        "--lat",
        "39.742476",
        "--lon",
        "-105.1786",
        "--utc",
        SPA_UTC,
        "--altitude",
        "1830.14",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k}: {v}"));
    assert!((f("elevation_deg") - SPA_E0_DEG).abs() < 0.01);
    assert!((f("azimuth_deg") - SPA_AZIMUTH_DEG).abs() < 0.01);
    assert_eq!(v["above_horizon"], true);
    let flux = f("direct_flux_wm2");
    assert!(flux > 900.0 && flux < 1361.0, "{flux}");
}

#[test]
fn sun_command_sees_below_the_horizon_from_high_up() {
    // Just after sunset at the ground the sun is still up seen from 20 km.
    let args = |alt: &'static str| {
        [
            "sun",
            "--lat",
            "40",
            "--lon",
            "0",
            "--utc",
            "2026-06-21T19:50:00Z",
            "--altitude",
            alt,
        ]
    };
    let ground: serde_json::Value =
        serde_json::from_slice(&balloon_sim(&args("0")).stdout).unwrap();
    let high: serde_json::Value =
        serde_json::from_slice(&balloon_sim(&args("20000")).stdout).unwrap();
    let e = ground["elevation_deg"].as_f64().unwrap();
    assert!(e < 0.0 && e > -4.0, "{ground}");
    assert_eq!(ground["above_horizon"], false);
    assert_eq!(ground["direct_flux_wm2"], 0.0);
    assert_eq!(high["above_horizon"], true);
    assert!(high["horizon_dip_deg"].as_f64().unwrap() > 4.5);
    assert!(high["direct_flux_wm2"].as_f64().unwrap() > 0.0);
}

#[test]
fn sun_command_refuses_bad_input_with_exit_code_2() {
    for (args, needle) in [
        (
            vec![
                "sun",
                "--lat",
                "95",
                "--lon",
                "0",
                "--utc",
                "2026-06-21T12:00:00Z",
            ],
            "--lat",
        ),
        (
            vec![
                "sun",
                "--lat",
                "40",
                "--lon",
                "0",
                "--utc",
                "2026-06-21 12:00",
            ],
            "--utc",
        ),
        (
            vec![
                "sun",
                "--lat",
                "40",
                "--lon",
                "0",
                "--utc",
                "2026-06-21T12:00:00Z",
                "--altitude",
                "nan",
            ],
            "--altitude",
        ),
    ] {
        let o = balloon_sim(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}
