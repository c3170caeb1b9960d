//! The parameter file (`--params FILE`): the flight core's `NAME value` text
//! ([`ParamStore::to_text`]), read at start and rewritten atomically on every accepted
//! `PARAM_SET`, so a crash during a flood of sets leaves a file that parses.

use std::path::Path;

use balloon_flight::params::ParamStore;

/// Writes every parameter of `store` to `path` ([`super::write_atomic`]).
pub fn save(store: &ParamStore, path: &Path) -> std::io::Result<()> {
    super::write_atomic(path, store.to_text().as_bytes())
}

/// Reads `path` into `store`: `Ok(problems)` with one line per refused entry (the entry is
/// ignored, the rest applies); a missing file is no problem (`Ok(vec![])`, the defaults
/// stand); any other read error is `Err`.
pub fn load(store: &mut ParamStore, path: &Path) -> std::io::Result<Vec<String>> {
    match std::fs::read_to_string(path) {
        Ok(text) => Ok(store.load_text(&text)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Vec::new()),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use balloon_flight::autopilot::Settings;
    use balloon_flight::vehicle::VehicleParams;

    #[test]
    fn save_is_atomic_and_loads_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("params.txt");
        let mut store = ParamStore::from_settings(&VehicleParams::default(), &Settings::default());
        store.set("MIS_ACCEPT", 40.0).unwrap();
        save(&store, &path).unwrap();
        assert!(!super::super::temporary_path(&path).exists());
        let mut loaded = ParamStore::from_settings(&VehicleParams::default(), &Settings::default());
        assert!(load(&mut loaded, &path).unwrap().is_empty());
        assert_eq!(loaded, store);
    }

    #[test]
    fn a_missing_file_keeps_the_defaults_and_a_bad_line_is_reported() {
        let dir = tempfile::tempdir().unwrap();
        let defaults = ParamStore::from_settings(&VehicleParams::default(), &Settings::default());
        let mut store = defaults.clone();
        assert!(
            load(&mut store, &dir.path().join("none.txt"))
                .unwrap()
                .is_empty()
        );
        assert_eq!(store, defaults);
        let path = dir.path().join("bad.txt");
        std::fs::write(&path, "MIS_ACCEPT 40\nBLOW_MAX 99\n").unwrap();
        let problems = load(&mut store, &path).unwrap();
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert!(problems[0].contains("line 2"), "{problems:?}");
    }
}
