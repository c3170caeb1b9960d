//! The shipped mission files (`mission/`) load, validate and agree across formats, and
//! malformed files fail with errors that name the file, the line or item, and the reason.

// In `mod mission`, so the filter of `cargo test mission` selects these tests.
mod mission {
    use std::path::{Path, PathBuf};

    use balloon_flight::mission::item::{cmd, frame};
    use balloon_flight::mission::{
        Executor, ExecutorConfig, FileError, FileFormat, ItemError, Location, MissionError,
        MissionItem, MissionLimits, ParseReason, Step, load_and_validate, load_file, read_file,
        to_plan_json, to_wpl,
    };

    fn mission_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../mission")
    }

    fn limits() -> MissionLimits {
        // Launch at 10 m AMSL, ground at sea level, ceiling 20.5 km.
        MissionLimits::default()
    }

    const PROFILES: [&str; 2] = ["profile_timed", "profile_event"];

    #[test]
    fn shipped_files_load_and_validate_in_both_formats_and_agree() {
        for profile in PROFILES {
            let plan_path = mission_dir().join(format!("{profile}.plan"));
            let wpl_path = mission_dir().join(format!("{profile}.waypoints"));
            let from_plan = read_file(&plan_path).unwrap();
            let from_wpl = read_file(&wpl_path).unwrap();
            assert_eq!(from_plan.format, FileFormat::QgcPlan);
            assert_eq!(from_wpl.format, FileFormat::QgcWpl);
            assert_eq!(from_plan.items, from_wpl.items, "{profile}: items differ");
            assert_eq!(from_plan.home, from_wpl.home, "{profile}: home differs");
            assert_eq!(from_plan.home.unwrap().altitude_m, 10.0);
            let plan_a = load_and_validate(&plan_path, &limits()).unwrap();
            let plan_b = load_and_validate(&wpl_path, &limits()).unwrap();
            assert_eq!(plan_a, plan_b, "{profile}: plans differ");
        }
    }

    /// Golden files: the writers reproduce the shipped files byte for byte.
    #[test]
    fn writers_reproduce_the_shipped_files() {
        for profile in PROFILES {
            let plan_path = mission_dir().join(format!("{profile}.plan"));
            let wpl_path = mission_dir().join(format!("{profile}.waypoints"));
            let file = read_file(&plan_path).unwrap();
            let home = file.home.unwrap();
            assert_eq!(
                to_plan_json(&file.items, &home),
                std::fs::read_to_string(&plan_path).unwrap()
            );
            assert_eq!(
                to_wpl(&file.items, &home),
                std::fs::read_to_string(&wpl_path).unwrap()
            );
        }
    }

    #[test]
    fn timed_profile_is_eq_46() {
        let plan = load_and_validate(mission_dir().join("profile_timed.plan"), &limits()).unwrap();
        assert_eq!(
            plan.steps(),
            &[
                Step::ChangeAltitude {
                    altitude_m: 20_000.0
                },
                Step::Delay { time_s: 5000.0 },
                Step::ChangeAltitude {
                    altitude_m: 10_000.0
                },
                Step::Delay { time_s: 3000.0 },
                Step::ChangeAltitude {
                    altitude_m: 15_000.0
                },
                Step::Delay { time_s: 2000.0 },
            ]
        );
        let mut executor = Executor::new(plan, ExecutorConfig::default()).unwrap();
        for t in 0..12_000 {
            let t = f64::from(t);
            let out = executor.step(t, 10.0, 0.0);
            let expected = match t {
                t if t < 5000.0 => 20_000.0,
                t if t < 8000.0 => 10_000.0,
                _ => 15_000.0,
            };
            assert_eq!(out.target_altitude_m, Some(expected), "t = {t}");
            assert_eq!(out.finished, t >= 10_000.0, "t = {t}");
        }
    }

    #[test]
    fn event_profile_is_reach_hold_next() {
        let plan =
            load_and_validate(mission_dir().join("profile_event.waypoints"), &limits()).unwrap();
        assert_eq!(
            plan.steps(),
            &[
                Step::Takeoff {
                    altitude_m: 20_000.0
                },
                Step::LoiterTime {
                    altitude_m: Some(20_000.0),
                    time_s: 600.0
                },
                Step::LoiterTime {
                    altitude_m: Some(10_000.0),
                    time_s: 600.0
                },
                Step::LoiterTime {
                    altitude_m: Some(15_000.0),
                    time_s: 600.0
                },
            ]
        );
        // Jump from one settled altitude to the next when asked: the executor moves on only
        // after each target was reached and held.
        let mut executor = Executor::new(plan, ExecutorConfig::default()).unwrap();
        let mut altitude_m = 10.0;
        let mut reached = Vec::new();
        for t in 0..20_000 {
            let out = executor.step(f64::from(t), altitude_m, 0.0);
            reached.extend(out.reached.iter().map(|&seq| (seq, t)));
            if out.finished {
                break;
            }
            // Teleport to the target every 1000 s.
            if t % 1000 == 999 {
                altitude_m = out.target_altitude_m.unwrap();
            }
        }
        assert_eq!(reached, vec![(0, 1000), (1, 1600), (2, 2600), (3, 3600)]);
    }

    /// Write `text` to a temporary file named `name` and load it with the default limits.
    fn load_text(name: &str, text: &str) -> (PathBuf, FileError) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let error = load_and_validate(&path, &limits()).unwrap_err();
        // Keep the path for the message check; the directory goes away here.
        (path, error)
    }

    fn wpl_with(row: &str) -> String {
        format!(
            "QGC WPL 110\n\
             0\t0\t0\t16\t0\t0\t0\t0\t0\t0\t10\t1\n\
             1\t0\t0\t22\t0\t0\t0\t0\t0\t0\t20000\t1\n\
             {row}\n"
        )
    }

    fn plan_with(item: &str) -> String {
        let takeoff = r#"{"type": "SimpleItem", "command": 22, "frame": 0, "params": [0, 0, 0, 0, 0, 0, 20000], "autoContinue": true, "doJumpId": 1}"#;
        format!(
            "{{\n  \"fileType\": \"Plan\",\n  \"version\": 1,\n  \"mission\": {{\n    \"version\": 2,\n    \
             \"plannedHomePosition\": [0, 0, 10],\n    \"items\": [\n      {takeoff},\n      {item}\n    ]\n  }}\n}}\n"
        )
    }

    #[test]
    fn truncated_json_names_the_line() {
        let full = plan_with(
            r#"{"type": "SimpleItem", "command": 16, "frame": 0, "params": [0, 0, 0, 0, 0, 0, 100], "autoContinue": true, "doJumpId": 2}"#,
        );
        let truncated = &full[..full.find("\"doJumpId\": 2").unwrap()];
        let (path, error) = load_text("truncated.plan", truncated);
        let FileError::Parse { error: parse, .. } = &error else {
            panic!("expected a parse error, got {error:?}");
        };
        assert!(matches!(parse.reason, ParseReason::Json(_)), "{error}");
        assert_eq!(parse.location, Some(Location::Line(9)));
        let text = error.to_string();
        assert!(
            text.starts_with(&format!("{}: line 9: invalid JSON", path.display())),
            "{text}"
        );
    }

    #[test]
    fn bad_header_names_line_1() {
        let (_, error) = load_text("old.waypoints", "QGC WPL 100\n0 0 0 16 0 0 0 0 0 0 10 1\n");
        let FileError::Parse { error: parse, .. } = &error else {
            panic!("expected a parse error, got {error:?}");
        };
        assert_eq!(parse.location, Some(Location::Line(1)));
        assert_eq!(
            parse.reason,
            ParseReason::BadHeader {
                found: "QGC WPL 100".into()
            }
        );
        assert!(
            error
                .to_string()
                .contains("line 1: bad header \"QGC WPL 100\"")
        );
    }

    #[test]
    fn wrong_column_count_names_the_line() {
        let (_, error) = load_text(
            "short.waypoints",
            &wpl_with("2\t0\t0\t16\t0\t0\t0\t0\t0\t0\t1"),
        );
        let FileError::Parse { error: parse, .. } = &error else {
            panic!("expected a parse error, got {error:?}");
        };
        assert_eq!(parse.location, Some(Location::Line(4)));
        assert_eq!(parse.reason, ParseReason::ColumnCount { found: 11 });
    }

    /// The three validation errors, each from both formats, each naming where in the file.
    #[test]
    fn invalid_items_name_their_line_or_item() {
        // (WPL row 2, .plan item 1, message, expected error)
        type Case = (
            &'static str,
            &'static str,
            &'static str,
            fn(&ItemError) -> bool,
        );
        let cases: [Case; 3] = [
            (
                "2\t0\t0\t16\t0\t0\t0\t0\t0\t0\tnan\t1",
                r#"{"type": "SimpleItem", "command": 16, "frame": 0, "params": [0, 0, 0, 0, 0, 0, null], "autoContinue": true, "doJumpId": 2}"#,
                "is not a finite number",
                |kind| matches!(kind, ItemError::NonFiniteAltitude { .. }),
            ),
            (
                "2\t0\t0\t999\t0\t0\t0\t0\t0\t0\t100\t1",
                r#"{"type": "SimpleItem", "command": 999, "frame": 0, "params": [0, 0, 0, 0, 0, 0, 100], "autoContinue": true, "doJumpId": 2}"#,
                "command 999 is not supported",
                |kind| *kind == ItemError::UnsupportedCommand { command: 999 },
            ),
            (
                "2\t0\t0\t16\t0\t0\t0\t0\t0\t0\t40000\t1",
                r#"{"type": "SimpleItem", "command": 16, "frame": 0, "params": [0, 0, 0, 0, 0, 0, 40000], "autoContinue": true, "doJumpId": 2}"#,
                "altitude 40000 m AMSL is above the vehicle ceiling of 20500 m AMSL",
                |kind| matches!(kind, ItemError::AboveCeiling { altitude_m, limit_m, .. } if *altitude_m == 40_000.0 && *limit_m == 20_500.0),
            ),
        ];
        for (row, item, message, is_expected) in cases {
            for (name, text, location) in [
                ("bad.waypoints", wpl_with(row), Location::Line(4)),
                ("bad.plan", plan_with(item), Location::Item(1)),
            ] {
                let (path, error) = load_text(name, &text);
                let FileError::Invalid {
                    location: found,
                    error: invalid,
                    ..
                } = &error
                else {
                    panic!("{name}: expected a validation error, got {error:?}");
                };
                let MissionError::Item { item, kind } = &**invalid else {
                    panic!("{name}: expected an item error, got {invalid:?}");
                };
                assert_eq!((*found, *item), (Some(location), 1), "{name}: {error}");
                assert!(is_expected(kind), "{name}: {kind:?}");
                let text = error.to_string();
                let expected_start = format!("{}: {location} (mission item 1): ", path.display());
                assert!(text.starts_with(&expected_start), "{text}");
                assert!(text.contains(message), "{text}");
            }
        }
    }

    #[test]
    fn complex_item_is_refused_clearly() {
        let (_, error) = load_text(
            "survey.plan",
            &plan_with(r#"{"type": "ComplexItem", "complexItemType": "survey", "version": 5}"#),
        );
        let text = error.to_string();
        assert!(
            text.contains("mission.items[1]: complex items unsupported"),
            "{text}"
        );
    }

    #[test]
    fn missing_file_is_an_io_error_naming_it() {
        let error = load_file("/nonexistent/mission.plan").unwrap_err();
        assert!(matches!(error, FileError::Io { .. }));
        assert_eq!(error.to_string(), "cannot read /nonexistent/mission.plan");
    }

    /// Files written from items read back as the same items (home row and DO_JUMP numbering
    /// included), in both formats.
    #[test]
    fn round_trip_through_both_formats() {
        let item = |seq, command, frame, p1: f32, p2: f32, z| MissionItem {
            seq,
            frame,
            command,
            autocontinue: true,
            param1: p1,
            param2: p2,
            z,
            ..Default::default()
        };
        let items = vec![
            item(
                0,
                cmd::NAV_TAKEOFF,
                frame::GLOBAL_RELATIVE_ALT,
                0.0,
                0.0,
                1000.0,
            ),
            item(1, cmd::NAV_WAYPOINT, frame::GLOBAL, 60.0, 0.0, 1500.0),
            item(2, cmd::DO_JUMP, frame::MISSION, 1.0, 2.0, 0.0),
            item(3, cmd::NAV_LAND, frame::GLOBAL_RELATIVE_ALT, 0.0, 0.0, 0.0),
        ];
        let home = read_file(mission_dir().join("profile_event.plan"))
            .unwrap()
            .home
            .unwrap();
        let dir = tempfile::tempdir().unwrap();
        for (name, text) in [
            ("m.plan", to_plan_json(&items, &home)),
            ("m.waypoints", to_wpl(&items, &home)),
        ] {
            let path = dir.path().join(name);
            std::fs::write(&path, text).unwrap();
            assert_eq!(load_file(&path).unwrap(), items, "{name}");
        }
        // In the WPL file the jump names row 2 (home is row 0): the waypoint.
        let wpl = to_wpl(&items, &home);
        assert!(
            wpl.lines()
                .nth(4)
                .unwrap()
                .starts_with("3\t0\t2\t177\t2\t2\t"),
            "{wpl}"
        );
    }

    // ---- Real files from QGroundControl's, MAVSDK's and ArduPilot's repositories ----

    fn fixtures_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/missions")
    }

    /// What a file must give on this vehicle (home 10 m AMSL, acceptance 50 m).
    enum Outcome {
        /// Reads and validates: item count, the items completing at once (near-start).
        Valid {
            items: usize,
            near_start: &'static [usize],
        },
        /// Reads; validation refuses exactly these items (every one reported).
        Invalid { items: usize, bad: &'static [usize] },
        /// The reader refuses the file; the message contains this.
        Unreadable(&'static str),
    }

    const FIXTURES: &[(&str, Outcome)] = &[
        // QGC's own SITL square: 20 m above home, so 30 m AMSL here, all within the band.
        (
            "qgc_simple_square.plan",
            Outcome::Valid {
                items: 5,
                near_start: &[0, 1, 2, 3, 4],
            },
        ),
        // The older simple-item form (`coordinate` + four params); DO_MOUNT_CONTROL refused.
        (
            "qgc_SectionTest.plan",
            Outcome::Invalid {
                items: 5,
                bad: &[3],
            },
        ),
        // DO_CHANGE_SPEED, DO_SET_ROI_LOCATION and two waypoints with a null (terrain) altitude.
        (
            "qgc_PX4SITL-PX4-MultiRotor.plan",
            Outcome::Invalid {
                items: 11,
                bad: &[2, 4, 5, 7],
            },
        ),
        // geoFence version 1; DO_CHANGE_SPEED, DO_MOUNT_CONTROL, camera trigger, RTL refused.
        (
            "mavsdk_qgroundcontrol_sample.plan",
            Outcome::Invalid {
                items: 9,
                bad: &[0, 2, 3, 7, 8],
            },
        ),
        // MAVSDK's negative tests: refused as QGroundControl refuses them.
        (
            "mavsdk_qgroundcontrol_sample_without_mission.plan",
            Outcome::Unreadable("missing field `mission`"),
        ),
        (
            "mavsdk_qgroundcontrol_sample_wrong_mission_version.plan",
            Outcome::Unreadable("mission version 7, expected 2"),
        ),
        // ArduPilot autotest missions (relative altitudes above this vehicle's 10 m home).
        (
            "ardupilot_CMAC-height-changes.txt",
            Outcome::Valid {
                items: 9,
                near_start: &[0, 1, 5, 8],
            },
        ),
        (
            "ardupilot_CMAC-toff-loop.txt",
            Outcome::Valid {
                items: 7,
                near_start: &[0, 2, 3, 4, 6],
            },
        ),
    ];

    #[test]
    fn real_files_from_the_tools_repositories() {
        let acceptance_m = ExecutorConfig::default().acceptance_m;
        for (name, outcome) in FIXTURES {
            let path = fixtures_dir().join(name);
            match (read_file(&path), outcome) {
                (Ok(file), Outcome::Valid { items, near_start }) => {
                    assert_eq!(file.items.len(), *items, "{name}");
                    let plan = load_and_validate(&path, &limits())
                        .unwrap_or_else(|e| panic!("{name}: {e}"));
                    let near: Vec<usize> = balloon_flight::mission::near_start_targets(
                        &plan,
                        limits().home_altitude_m,
                        acceptance_m,
                    )
                    .iter()
                    .map(|n| n.item)
                    .collect();
                    assert_eq!(near, *near_start, "{name}");
                }
                (Ok(file), Outcome::Invalid { items, bad }) => {
                    assert_eq!(file.items.len(), *items, "{name}");
                    let err = load_and_validate(&path, &limits()).unwrap_err();
                    let FileError::Invalid { error, more, .. } = &err else {
                        panic!("{name}: {err}")
                    };
                    let refused: Vec<usize> = std::iter::once(&**error)
                        .chain(more.iter().map(|(_, e)| e))
                        .filter_map(MissionError::item)
                        .collect();
                    assert_eq!(refused, *bad, "{name}: {err}");
                    // One line per problem, each naming the item in the file.
                    assert_eq!(err.to_string().lines().count(), bad.len(), "{err}");
                    assert_eq!(err.count(), bad.len());
                }
                (Err(e), Outcome::Unreadable(text)) => {
                    assert!(e.to_string().contains(text), "{name}: {e}");
                }
                (Ok(_), Outcome::Unreadable(text)) => panic!("{name}: read, expected {text:?}"),
                (Err(e), _) => panic!("{name}: {e}"),
            }
        }
        // Every file of the folder has an asserted outcome and a source.
        let sources = std::fs::read_to_string(fixtures_dir().join("SOURCES.md")).unwrap();
        for entry in std::fs::read_dir(fixtures_dir()).unwrap() {
            let name = entry.unwrap().file_name().into_string().unwrap();
            if name == "SOURCES.md" {
                continue;
            }
            assert!(
                FIXTURES.iter().any(|(n, _)| *n == name),
                "{name}: no outcome"
            );
            assert!(
                sources.contains(&format!("`{name}`")),
                "{name}: not in SOURCES.md"
            );
        }
    }

    #[test]
    fn qgc_older_simple_item_form_takes_the_coordinate_as_params_5_to_7() {
        let file = read_file(fixtures_dir().join("qgc_SectionTest.plan")).unwrap();
        let takeoff = &file.items[0];
        assert_eq!(takeoff.command, cmd::NAV_TAKEOFF);
        assert_eq!(takeoff.frame, frame::GLOBAL_RELATIVE_ALT);
        assert_eq!(
            (takeoff.x, takeoff.y, takeoff.z),
            (476_331_200, -1_220_907_630, 20.0)
        );
        assert!(takeoff.param4.is_nan());
    }
}
