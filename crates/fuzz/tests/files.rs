//! Fuzz targets: the readers of text files that come from outside the vehicle.
//!
//! - `param_file`: `ParamStore::load_text`. Invariants: never panics; every value it sets is
//!   finite and in its range, every other value is unchanged; the store's own text reads back
//!   without a problem and changes nothing.
//! - `mission_store`: `storage::mission::parse` and `load`. Invariants: never panic; a parsed
//!   store's text parses back to the same text (`to_text` is the identity on what it read);
//!   `load` of the same bytes in a file agrees with `parse` (every 64th input).
//! - `mission_files`: `formats::parse`, `parse_plan_json`, `parse_wpl`, then `validate` on
//!   what parsed. Invariants: never panic; one source location per item; a mission that
//!   validates is written as `.plan` and as WPL by our writers and reads back with the same
//!   number of items.
//! - `configs`: `balloon_sim::config::Config::from_toml_str` and
//!   `balloon_autopilot::vehicle_file::parse`. Invariants: never panic; a file the simulator
//!   accepts gives the autopilot a vehicle too (one schema, one validation).
//!
//! Seeds: the shipped missions (`mission/*.plan`, `mission/*.waypoints`), simulator configs
//! (`sim/configs/*.toml`), and the stores and parameter files our writers produce.

use balloon_autopilot::storage::mission::{self as store, StoredMission};
use balloon_flight::autopilot::Settings;
use balloon_flight::mission::formats::{
    self, HomePosition, parse_plan_json, parse_wpl, to_plan_json, to_wpl,
};
use balloon_flight::mission::item::MissionItem;
use balloon_flight::mission::{MissionLimits, validate};
use balloon_flight::params::{PARAMS, ParamStore};
use balloon_flight::vehicle::VehicleParams;
use balloon_fuzz::{Campaign, fnv, mix};

/// Inputs per CI run, per target.
const PARAM_ITERATIONS: u64 = 150_000;
const STORE_ITERATIONS: u64 = 150_000;
const MISSION_FILE_ITERATIONS: u64 = 150_000;
const CONFIG_ITERATIONS: u64 = 40_000;

fn text(bytes: &[u8]) -> std::borrow::Cow<'_, str> {
    String::from_utf8_lossy(bytes)
}

fn default_store() -> ParamStore {
    ParamStore::from_settings(&VehicleParams::default(), &Settings::default())
}

fn param_file(bytes: &[u8]) -> u64 {
    let text = text(bytes);
    let before = default_store();
    let mut store = before.clone();
    let problems = store.load_text(&text);
    assert!(
        problems.len() <= text.lines().count(),
        "more problems than lines"
    );
    for i in 0..store.len() {
        let (def, v) = store.get(i).expect("index in range");
        let (_, old) = before.get(i).expect("index in range");
        if v.to_bits() != old.to_bits() {
            assert!(
                v.is_finite() && v >= def.min && v <= def.max,
                "{} = {v} outside [{}, {}]",
                def.name,
                def.min,
                def.max
            );
        }
    }
    let mut again = store.clone();
    assert_eq!(again.load_text(&store.to_text()), Vec::<String>::new());
    assert_eq!(again, store, "the store's own text changed it");
    mix(
        problems.len() as u64,
        fnv(problems.first().map_or("", |p| p.as_str()).as_bytes()) & 0xFF,
    )
}

fn param_seeds() -> Vec<Vec<u8>> {
    let mut text = default_store().to_text();
    text.push_str("# a comment\n\nCTRL_KIND 1\n");
    vec![text.into_bytes(), b"BLOW_MAX 0.3\nMIS_ACCEPT 50\n".to_vec()]
}

#[test]
fn fuzz_param_file() {
    let names: Vec<&str> = PARAMS.iter().map(|p| p.name).collect();
    Campaign::new("param_file", PARAM_ITERATIONS)
        .seeds(param_seeds())
        .dict(&names)
        .dict(&[" ", "\n", "\t", "#", "\r\n", "1e3", "\u{feff}"])
        .max_len(2048)
        .run(param_file);
}

fn mission_store(bytes: &[u8]) -> u64 {
    let text = text(bytes);
    let parsed = store::parse(&text);
    if let Ok(m) = &parsed {
        let out = store::to_text(m);
        let back = store::parse(&out).unwrap_or_else(|e| panic!("own text refused: {e:?}"));
        assert_eq!(store::to_text(&back), out, "store text does not round-trip");
    }
    // The file reader, on the bytes as they are (not lossily decoded), now and then.
    if fnv(bytes).is_multiple_of(64) {
        let dir = tempfile::tempdir().expect("a temporary directory");
        let path = dir.path().join("mission.store");
        std::fs::write(&path, bytes).expect("writing the store");
        let loaded = store::load(&path);
        match (std::str::from_utf8(bytes), &loaded) {
            // Compared as text: NaN parameters are common and legal.
            (Ok(_), Ok(Some(m))) => assert_eq!(
                Some(store::to_text(m)),
                parsed.as_ref().ok().map(store::to_text),
                "load and parse disagree"
            ),
            (Ok(_), Err(_)) => assert!(parsed.is_err(), "load refused what parse read"),
            (Ok(_), Ok(None)) => panic!("an existing store loaded as none"),
            (Err(_), _) => assert!(loaded.is_err(), "a store that is not UTF-8 loaded"),
        }
    }
    match parsed {
        Ok(m) => m.items.len() as u64,
        Err((line, reason)) => mix(line as u64, fnv(reason.as_bytes()) & 0xF) | 1 << 40,
    }
}

fn store_seeds() -> Vec<Vec<u8>> {
    let mut seeds = vec![store::to_text(&StoredMission::default()).into_bytes()];
    for file in balloon_fuzz::seed_files("mission", &[".plan", ".waypoints"]) {
        if let Ok(f) = formats::parse(&text(&file)) {
            let current = u16::try_from(f.items.len().saturating_sub(1)).unwrap_or(0);
            let mut items: Vec<MissionItem> = f.items;
            if let Some(i) = items.first_mut() {
                i.param4 = f32::NAN;
            }
            seeds.push(store::to_text(&StoredMission { items, current }).into_bytes());
        }
    }
    seeds
}

#[test]
fn fuzz_mission_store() {
    Campaign::new("mission_store", STORE_ITERATIONS)
        .seeds(store_seeds())
        .dict(&["item ", "count ", "current ", "NaN", "inf", " ", "\n", "#"])
        .max_len(4096)
        .run(mission_store);
}

fn home() -> HomePosition {
    HomePosition {
        latitude_deg: 47.397_742,
        longitude_deg: 8.545_594,
        altitude_m: 10.0,
    }
}

fn mission_files(bytes: &[u8]) -> u64 {
    let text = text(bytes);
    let mut sig = 0u64;
    for (k, parsed) in [
        formats::parse(&text),
        parse_plan_json(&text),
        parse_wpl(&text),
    ]
    .into_iter()
    .enumerate()
    {
        let Ok(file) = parsed else {
            sig = mix(sig, k as u64);
            continue;
        };
        assert_eq!(file.items.len(), file.sources.len(), "one source per item");
        let limits = MissionLimits::default();
        match validate(&file.items, &limits) {
            Ok(plan) => {
                let home = file.home.unwrap_or_else(home);
                let json = to_plan_json(&file.items, &home);
                let back = parse_plan_json(&json)
                    .unwrap_or_else(|e| panic!("our .plan does not read back: {e}\n{json}"));
                assert_eq!(back.items.len(), file.items.len(), ".plan round trip");
                let wpl = to_wpl(&file.items, &home);
                let back = parse_wpl(&wpl)
                    .unwrap_or_else(|e| panic!("our WPL does not read back: {e}\n{wpl}"));
                assert_eq!(back.items.len(), file.items.len(), "WPL round trip");
                sig = mix(sig, 100 + plan.len() as u64);
            }
            Err(e) => sig = mix(sig, 1_000 + u64::from(e.to_mav_mission_result())),
        }
    }
    sig
}

#[test]
fn fuzz_mission_files() {
    Campaign::new("mission_files", MISSION_FILE_ITERATIONS)
        .seeds(balloon_fuzz::seed_files(
            "mission",
            &[".plan", ".waypoints"],
        ))
        .dict(&[
            "\t",
            "\n",
            "{",
            "}",
            "[",
            "]",
            ",",
            ":",
            "\"",
            "null",
            "true",
            "false",
            "\"items\"",
            "\"params\"",
            "\"command\"",
            "\"frame\"",
            "\"plannedHomePosition\"",
            "QGC WPL 110",
            "\u{feff}",
            "1e999",
        ])
        .max_len(4096)
        .run(mission_files);
}

fn configs(bytes: &[u8]) -> u64 {
    let text = text(bytes);
    let sim = balloon_sim::config::Config::from_toml_str(&text, "fuzz");
    let vehicle = balloon_autopilot::vehicle_file::parse(&text, "fuzz");
    if sim.is_ok() {
        assert!(
            vehicle.is_ok(),
            "the simulator accepts a file whose vehicle the autopilot refuses: {:?}",
            vehicle.err()
        );
    }
    let e = |r: Result<(), String>| match r {
        Ok(()) => 0,
        Err(s) => fnv(s.split(':').next().unwrap_or("").as_bytes()) & 0xFFFF,
    };
    mix(
        e(sim.map(|_| ()).map_err(|x| x.to_string())),
        e(vehicle.map(|_| ()).map_err(|x| x.to_string())),
    )
}

#[test]
fn fuzz_configs() {
    Campaign::new("configs", CONFIG_ITERATIONS)
        .seeds(balloon_fuzz::seed_files("sim/configs", &[".toml"]))
        .dict(&[
            "[envelope]\n",
            "[gas]\n",
            "[pod]\n",
            "[blower]\n",
            "[launch]\n",
            "[wind]\n",
            " = ",
            "\n",
            "\"",
            "[",
            "]",
            "#",
            "nan",
            "inf",
            "-inf",
            "true",
            "1e400",
        ])
        .max_len(8192)
        .run(configs);
}
