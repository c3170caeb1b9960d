//! `balloon-autopilot --config FILE`: the vehicle the autopilot starts its beliefs from.
//!
//! The file is a simulator configuration (`sim/configs/*.toml`) or any TOML file with the
//! same vehicle sections. The autopilot reads only the sections of the vehicle description
//! (`[envelope]`, `[gas]`, `[pod]`, `[blower]`, `[launch]`), with the strict schema and the
//! defaults of `balloon-physics` (an unknown key inside them is an error naming it), and
//! validates them with the same ranges as the simulator. The other top-level tables
//! (`[thermal]`, `[wind]`, `[sensors]`, ...) describe the simulated world, not the vehicle,
//! and are left to the simulator, which refuses unknown ones.

use std::path::Path;

use balloon_physics::vehicle::{ConfigError, VehicleDescription};
use serde::Deserialize;

/// The vehicle sections of `text`; `origin` names the source in errors.
pub fn parse(text: &str, origin: &str) -> Result<VehicleDescription, ConfigError> {
    let parse_error = |message: String| ConfigError::Parse {
        path: origin.to_string(),
        message,
    };
    let table: toml::Table = toml::from_str(text).map_err(|e| parse_error(e.to_string()))?;
    let mut v = VehicleDescription::default();
    fn section<T: for<'de> Deserialize<'de>>(
        table: &toml::Table,
        name: &str,
        into: &mut T,
    ) -> Result<(), String> {
        if let Some(value) = table.get(name) {
            *into = value
                .clone()
                .try_into()
                .map_err(|e: toml::de::Error| format!("[{name}]: {e}"))?;
        }
        Ok(())
    }
    section(&table, "envelope", &mut v.envelope).map_err(parse_error)?;
    section(&table, "gas", &mut v.gas).map_err(parse_error)?;
    section(&table, "pod", &mut v.pod).map_err(parse_error)?;
    section(&table, "blower", &mut v.blower).map_err(parse_error)?;
    section(&table, "launch", &mut v.launch).map_err(parse_error)?;
    v.validate()?;
    Ok(v)
}

/// Reads `path` if given, else the built-in vehicle.
pub fn load_or_default(path: Option<&Path>) -> Result<VehicleDescription, ConfigError> {
    let Some(path) = path else {
        return Ok(VehicleDescription::default());
    };
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.display().to_string(),
        source,
    })?;
    parse(&text, &path.display().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(name: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("sim/configs")
            .join(name)
    }

    #[test]
    fn the_shipped_configs_give_their_vehicle() {
        let default = load_or_default(Some(&config("default.toml"))).unwrap();
        assert_eq!(default, VehicleDescription::default());
        let paper = load_or_default(Some(&config("paper.toml"))).unwrap();
        assert_ne!(paper, VehicleDescription::default(), "paper.toml differs");
    }

    #[test]
    fn a_typo_in_a_vehicle_section_is_an_error_naming_the_key() {
        let e = parse("[gas]\nhelium_mas_kg = 3.0\n", "t").unwrap_err();
        assert!(e.to_string().contains("helium_mas_kg"), "{e}");
    }

    #[test]
    fn out_of_range_names_the_field_and_the_range() {
        let e = parse("[pod]\nmass_kg = -1.0\n", "t").unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("pod.mass_kg") && msg.contains("(0, "), "{msg}");
    }

    #[test]
    fn the_simulators_sections_are_left_to_the_simulator() {
        let v = parse(
            "[wind]\nprofile = [[0.0, 1.0, 2.0]]\n[blower]\nmax_flow_kgs = 0.3\n",
            "t",
        )
        .unwrap();
        assert_eq!(v.blower.max_flow_kgs, 0.3);
    }
}
