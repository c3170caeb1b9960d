//! `balloon-autopilot mission check FILE` as a user runs it, and the store options of the
//! vehicle command line.

use std::process::{Command, Output};

fn autopilot(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_balloon-autopilot"))
        .args(args)
        .output()
        .unwrap()
}

fn text(out: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn shipped_profiles_check_in_both_formats_and_say_what_is_flown() {
    for file in [
        "mission/profile_event.plan",
        "mission/profile_event.waypoints",
    ] {
        let out = autopilot(&["mission", "check", file]);
        let (stdout, stderr) = text(&out);
        assert!(out.status.success(), "{file}: {stderr}");
        assert!(stdout.contains("4 mission items"), "{stdout}");
        assert!(
            stdout.contains("NAV_TAKEOFF: release, climb to 20000.0 m AMSL"),
            "{stdout}"
        );
        assert!(
            stdout.contains("NAV_LOITER_TIME: reach 10000.0 m AMSL, then hold 600.0 s"),
            "{stdout}"
        );
        assert!(stdout.contains("OK: 4 items"), "{stdout}");
    }
    let out = autopilot(&["mission", "check", "mission/profile_timed.plan"]);
    let (stdout, _) = text(&out);
    assert!(out.status.success());
    assert!(stdout.contains("NAV_DELAY: wait 5000.0 s, keeping the target"));
    assert!(stdout.contains("DO_CHANGE_ALTITUDE: target 15000.0 m AMSL, continue at once"));
}

#[test]
fn relative_altitudes_are_printed_amsl() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rel.waypoints");
    std::fs::write(
        &path,
        "QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t0\t0\t10\t1\n\
         1\t0\t3\t16\t30\t0\t0\t0\t47.1\t8.2\t11990\t1\n",
    )
    .unwrap();
    let out = autopilot(&["mission", "check", path.to_str().unwrap()]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stdout.contains("NAV_WAYPOINT: go to 12000.0 m AMSL, hold 30.0 s once reached"),
        "{stdout}"
    );
}

#[test]
fn bad_files_exit_2_naming_the_item_and_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            "high.waypoints",
            "QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t0\t0\t10\t1\n\
             1\t0\t0\t22\t0\t0\t0\t0\t0\t0\t20000\t1\n\
             2\t0\t0\t16\t0\t0\t0\t0\t0\t0\t30000\t1\n",
            &["line 4 (mission item 1)", "above the vehicle ceiling"][..],
        ),
        (
            "speed.waypoints",
            "QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t0\t0\t10\t1\n\
             1\t0\t2\t178\t1\t5\t-1\t0\t0\t0\t0\t1\n",
            &["mission item 0", "command 178", "not supported"][..],
        ),
        (
            "nan.plan",
            r#"{"fileType":"Plan","version":1,"groundStation":"x","geoFence":{"circles":[],"polygons":[],"version":2},"rallyPoints":{"points":[],"version":2},
              "mission":{"version":2,"firmwareType":0,"vehicleType":7,"cruiseSpeed":10,"hoverSpeed":10,"plannedHomePosition":[0,0,10],
              "items":[{"type":"SimpleItem","command":16,"frame":0,"params":[0,0,0,0,0,0,null],"autoContinue":true,"doJumpId":1}]}}"#,
            &["mission.items[0] (mission item 0)", "not a finite number"][..],
        ),
        ("garbage.txt", "hello\n", &["bad header"][..]),
    ];
    for (name, content, words) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, content).unwrap();
        let out = autopilot(&["mission", "check", path.to_str().unwrap()]);
        let (stdout, stderr) = text(&out);
        assert_eq!(out.status.code(), Some(2), "{name}: {stdout}{stderr}");
        for w in words {
            assert!(stderr.contains(w), "{name}: {w:?} not in {stderr}");
        }
        assert!(stderr.contains(name), "{name}: the file is named: {stderr}");
    }
    let out = autopilot(&["mission", "check", "/nonexistent/m.plan"]);
    let (_, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr.contains("No such file"), "{stderr}");
}

#[test]
fn vehicle_flags_and_the_subcommand_do_not_mix() {
    let out = autopilot(&["--gcs", "udpin:127.0.0.1:0", "mission", "check", "x.plan"]);
    assert_eq!(out.status.code(), Some(2));
    let out = autopilot(&["--help"]);
    let (stdout, _) = text(&out);
    assert!(stdout.contains("--mission-store") && stdout.contains("mission"));
}

#[test]
fn real_tool_files_warn_on_targets_at_the_start_and_list_every_error() {
    // QGroundControl's SITL square: 30 m AMSL targets on a 10 m home, all within 50 m.
    let out = autopilot(&[
        "mission",
        "check",
        "tests/fixtures/missions/qgc_simple_square.plan",
    ]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    let warnings: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("warning: mission.items["))
        .collect();
    assert_eq!(warnings.len(), 5, "{stdout}");
    assert!(
        warnings[0].contains("target 30.0 m AMSL is within the 50 m acceptance band of home"),
        "{}",
        warnings[0]
    );
    // MAVSDK's sample: five commands a balloon cannot fly, all named, exit code 2.
    let out = autopilot(&[
        "mission",
        "check",
        "tests/fixtures/missions/mavsdk_qgroundcontrol_sample.plan",
    ]);
    let (_, stderr) = text(&out);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    for (item, command) in [(0, 178), (2, 205), (3, 2000), (7, 2001), (8, 20)] {
        assert!(
            stderr.contains(&format!(
                "mission.items[{item}] (mission item {item}): command {command} is not supported"
            )),
            "item {item}: {stderr}"
        );
    }
}
