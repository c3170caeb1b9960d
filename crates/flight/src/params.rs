//! The autopilot's parameters: names (at most 16 characters, MAVLink `param_id`), SI
//! values, allowed ranges, conversion to and from [`VehicleParams`] and [`Settings`], and
//! the `NAME value` text of a parameter file ([`ParamStore::to_text`] /
//! [`ParamStore::load_text`]). Writing the file is the vehicle's job
//! (`balloon_autopilot::storage::params`, atomic).
//!
//! All parameters are REAL32 on the wire: integer-like ones (the controller choice) are
//! whole numbers in a float, which avoids the INT32 encoding clash between MAVSDK
//! (bytewise) and pymavlink/MAVProxy (C cast).

use crate::autopilot::{FenceAction, Settings};
use crate::control::ControllerKind;
use crate::failsafe::{BlowerAction, FailsafeAction};
use crate::vehicle::VehicleParams;

/// One parameter's definition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamDef {
    pub name: &'static str,
    pub min: f64,
    pub max: f64,
    pub unit: &'static str,
    pub description: &'static str,
}

/// The table, in index order (PARAM_VALUE.param_index).
pub const PARAMS: &[ParamDef] = &[
    ParamDef {
        name: "CTRL_KIND",
        min: 0.0,
        max: 2.0,
        unit: "",
        description: "altitude controller: 0 paper (literal), 1 paper corrected, 2 cascade",
    },
    ParamDef {
        name: "CTRL_PERIOD",
        min: 0.1,
        max: 10.0,
        unit: "s",
        description: "control period",
    },
    ParamDef {
        name: "CTRL_DELTA",
        min: 1.0,
        max: 200.0,
        unit: "Pa",
        description: "paper controller: pressure-difference change threshold per period",
    },
    ParamDef {
        name: "ENV_DP_LIMIT",
        min: 50.0,
        max: 2000.0,
        unit: "Pa",
        description: "envelope design limit of the pressure difference",
    },
    ParamDef {
        name: "ENV_VOLUME",
        min: 10.0,
        max: 100000.0,
        unit: "m^3",
        description: "envelope volume",
    },
    ParamDef {
        name: "BLOW_MAX",
        min: 0.01,
        max: 10.0,
        unit: "kg/s",
        description: "blower flow limit",
    },
    ParamDef {
        name: "BLOW_TAU",
        min: 0.0,
        max: 60.0,
        unit: "s",
        description: "blower response time constant",
    },
    ParamDef {
        name: "MASS_STRUCT",
        min: 1.0,
        max: 10000.0,
        unit: "kg",
        description: "structure mass",
    },
    ParamDef {
        name: "MASS_POD",
        min: 0.0,
        max: 10000.0,
        unit: "kg",
        description: "pod mass",
    },
    ParamDef {
        name: "MASS_HELIUM",
        min: 0.1,
        max: 10000.0,
        unit: "kg",
        description: "helium mass",
    },
    ParamDef {
        name: "MIS_ACCEPT",
        min: 1.0,
        max: 1000.0,
        unit: "m",
        description: "mission: altitude acceptance band",
    },
    ParamDef {
        name: "MIS_TAKEOFF_ALT",
        min: 0.0,
        max: 25000.0,
        unit: "m",
        description: "takeoff altitude above home when NAV_TAKEOFF gives none (PX4's name)",
    },
    ParamDef {
        name: "FS_GCS_ACT",
        min: 0.0,
        max: FailsafeAction::MAX_CODE as f64,
        unit: "",
        description: "ground-station link lost: 0 continue, 1 hold altitude, 2 descend to FS_SAFE_ALT, 3 terminate the flight",
    },
    ParamDef {
        name: "FS_GCS_TIMEOUT",
        min: 1.0,
        max: 86400.0,
        unit: "s",
        description: "ground-station heartbeat silence that is a lost link, wall time (ArduPilot's name)",
    },
    ParamDef {
        name: "FS_SAFE_ALT",
        min: 0.0,
        max: 30000.0,
        unit: "m",
        description: "failsafe descend action: altitude AMSL (within the vehicle's limits)",
    },
    ParamDef {
        name: "FS_GNSS_ACT",
        min: 0.0,
        max: FailsafeAction::MAX_GNSS_CODE as f64,
        unit: "",
        description: "GNSS lost (flown on the barometer): 0 continue, 1 hold altitude, 2 descend to FS_SAFE_ALT",
    },
    ParamDef {
        name: "FS_GNSS_TIMEOUT",
        min: 0.2,
        max: 60.0,
        unit: "s",
        description: "age of the latest GNSS fix beyond which GNSS is lost",
    },
    ParamDef {
        name: "FS_BLOW_ACT",
        min: 0.0,
        max: BlowerAction::MAX_CODE as f64,
        unit: "",
        description: "blower failure: 0 report only, 1 stop the blower (latched until set to 0)",
    },
    ParamDef {
        name: "FS_BLOW_THR",
        min: 0.005,
        max: 10.0,
        unit: "kg/s",
        description: "blower failure: largest measured-minus-expected flow that is not a failure",
    },
    ParamDef {
        name: "FS_BLOW_TIME",
        min: 0.5,
        max: 600.0,
        unit: "s",
        description: "blower failure: how long a mismatch must last (and agreement to clear it)",
    },
    ParamDef {
        name: "GF_ACTION",
        min: 0.0,
        max: 4.0,
        unit: "",
        description: "geofence breach action (PX4's numbers): 0 none, 1 warning, 4 flight \
                      termination; 2 hold, 3 return are refused (a balloon cannot steer)",
    },
    ParamDef {
        name: "BAT_LOW_SOC",
        min: 0.0,
        max: 0.9,
        unit: "",
        description: "battery state of charge below which inflation is refused (released 0.05 \
                      above it); 0 off",
    },
    ParamDef {
        name: "CTL_SUN_FF",
        min: 0.0,
        max: crate::control::sun::MAX_GAIN_K_PER_DEG,
        unit: "K/deg",
        description: "sun feed-forward: gas superheat gained per degree of sun elevation \
                      through the horizon band (needs UTC and a GNSS fix); 0 off",
    },
];

/// Parameters whose values are codes (whole numbers): a PARAM_SET is rounded.
const CODES: &[&str] = &[
    "CTRL_KIND",
    "FS_GCS_ACT",
    "FS_GNSS_ACT",
    "FS_BLOW_ACT",
    "GF_ACTION",
];

/// A PARAM_SET that cannot be taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("unknown parameter {0}")]
    Unknown(String),
    #[error("parameter {name} = {value} is out of range: allowed [{min}, {max}] {unit}")]
    OutOfRange {
        name: &'static str,
        value: f64,
        min: f64,
        max: f64,
        unit: &'static str,
    },
    #[error("parameter {name} = {value} is not allowed: {allowed}")]
    NotAllowed {
        name: &'static str,
        value: f64,
        allowed: &'static str,
    },
}

/// Parameter values (SI), read from and written to the autopilot's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamStore {
    values: Vec<f64>,
}

impl ParamStore {
    pub fn from_settings(v: &VehicleParams, s: &Settings) -> Self {
        let values = PARAMS
            .iter()
            .map(|p| match p.name {
                "CTRL_KIND" => f64::from(s.controller.code()),
                "CTRL_PERIOD" => s.control_period_s,
                "CTRL_DELTA" => s.paper_threshold_pa,
                "ENV_DP_LIMIT" => v.dp_limit_pa,
                "ENV_VOLUME" => v.volume_m3,
                "BLOW_MAX" => v.blower_max_flow_kgs,
                "BLOW_TAU" => v.blower_time_constant_s,
                "MASS_STRUCT" => v.structure_mass_kg,
                "MASS_POD" => v.pod_mass_kg,
                "MASS_HELIUM" => v.helium_mass_kg,
                "MIS_ACCEPT" => s.executor.acceptance_m,
                "MIS_TAKEOFF_ALT" => 19_990.0,
                "FS_GCS_ACT" => f64::from(s.failsafe.gcs_action.code()),
                "FS_GCS_TIMEOUT" => s.failsafe.gcs_timeout_s,
                "FS_SAFE_ALT" => s.failsafe.safe_altitude_m,
                "FS_GNSS_ACT" => f64::from(s.failsafe.gnss_action.code()),
                "FS_GNSS_TIMEOUT" => s.failsafe.gnss_timeout_s,
                "FS_BLOW_ACT" => f64::from(s.failsafe.blower_action.code()),
                "FS_BLOW_THR" => s.failsafe.blower_threshold_kgs,
                "FS_BLOW_TIME" => s.failsafe.blower_time_s,
                "GF_ACTION" => f64::from(s.fence_action.code()),
                "BAT_LOW_SOC" => s.battery_low_soc,
                "CTL_SUN_FF" => s.sun_ff_k_per_deg,
                _ => f64::NAN,
            })
            .collect();
        Self { values }
    }

    /// Applies the values to copies of the settings.
    pub fn apply(&self, v: &VehicleParams, s: &Settings) -> (VehicleParams, Settings) {
        let (mut v, mut s) = (*v, *s);
        for (p, &x) in PARAMS.iter().zip(&self.values) {
            match p.name {
                "CTRL_KIND" => {
                    s.controller =
                        ControllerKind::from_code(x.round() as u8).unwrap_or(s.controller)
                }
                "CTRL_PERIOD" => s.control_period_s = x,
                "CTRL_DELTA" => s.paper_threshold_pa = x,
                "ENV_DP_LIMIT" => v.dp_limit_pa = x,
                "ENV_VOLUME" => v.volume_m3 = x,
                "BLOW_MAX" => v.blower_max_flow_kgs = x,
                "BLOW_TAU" => v.blower_time_constant_s = x,
                "MASS_STRUCT" => v.structure_mass_kg = x,
                "MASS_POD" => v.pod_mass_kg = x,
                "MASS_HELIUM" => v.helium_mass_kg = x,
                "MIS_ACCEPT" => s.executor.acceptance_m = x,
                "FS_GCS_ACT" => {
                    let f = &mut s.failsafe;
                    f.gcs_action = FailsafeAction::from_code(x as u8).unwrap_or(f.gcs_action)
                }
                "FS_GCS_TIMEOUT" => s.failsafe.gcs_timeout_s = x,
                "FS_SAFE_ALT" => s.failsafe.safe_altitude_m = x,
                "FS_GNSS_ACT" => {
                    let f = &mut s.failsafe;
                    f.gnss_action = FailsafeAction::from_code(x as u8)
                        .filter(|a| a.code() <= FailsafeAction::MAX_GNSS_CODE)
                        .unwrap_or(f.gnss_action)
                }
                "FS_GNSS_TIMEOUT" => s.failsafe.gnss_timeout_s = x,
                "FS_BLOW_ACT" => {
                    let f = &mut s.failsafe;
                    f.blower_action = BlowerAction::from_code(x as u8).unwrap_or(f.blower_action)
                }
                "FS_BLOW_THR" => s.failsafe.blower_threshold_kgs = x,
                "FS_BLOW_TIME" => s.failsafe.blower_time_s = x,
                "GF_ACTION" => {
                    s.fence_action =
                        FenceAction::from_code(x.round() as u8).unwrap_or(s.fence_action)
                }
                "BAT_LOW_SOC" => s.battery_low_soc = x,
                "CTL_SUN_FF" => s.sun_ff_k_per_deg = x,
                _ => {}
            }
        }
        (v, s)
    }

    pub fn len(&self) -> usize {
        self.values.len()
    }

    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    pub fn index_of(name: &str) -> Option<usize> {
        PARAMS.iter().position(|p| p.name == name)
    }

    pub fn get(&self, index: usize) -> Option<(&'static ParamDef, f64)> {
        Some((PARAMS.get(index)?, *self.values.get(index)?))
    }

    /// Sets a value after checking its range; returns its index.
    pub fn set(&mut self, name: &str, value: f64) -> Result<usize, ParamError> {
        let i = Self::index_of(name).ok_or_else(|| ParamError::Unknown(name.to_string()))?;
        let p = &PARAMS[i];
        let value = if CODES.contains(&p.name) {
            value.round()
        } else {
            value
        };
        if !(value.is_finite() && value >= p.min && value <= p.max) {
            return Err(ParamError::OutOfRange {
                name: p.name,
                value,
                min: p.min,
                max: p.max,
                unit: p.unit,
            });
        }
        if p.name == "GF_ACTION" && FenceAction::from_code(value as u8).is_none() {
            return Err(ParamError::NotAllowed {
                name: p.name,
                value,
                allowed: "0 (none), 1 (warning) or 4 (terminate); 2 hold and 3 return are \
                          not available on a balloon",
            });
        }
        self.values[i] = value;
        Ok(i)
    }

    /// `NAME value` lines.
    pub fn to_text(&self) -> String {
        PARAMS
            .iter()
            .zip(&self.values)
            .map(|(p, v)| format!("{} {}\n", p.name, v))
            .collect()
    }

    /// Reads `NAME value` lines over the current values. Unknown names and out-of-range
    /// values are reported (returned) and skipped; the rest is applied.
    pub fn load_text(&mut self, text: &str) -> Vec<String> {
        let mut problems = Vec::new();
        for (n, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let mut parts = line.split_whitespace();
            let (Some(name), Some(value), None) = (parts.next(), parts.next(), parts.next()) else {
                problems.push(format!("line {}: expected `NAME value`", n + 1));
                continue;
            };
            match value.parse::<f64>() {
                Ok(v) => {
                    if let Err(e) = self.set(name, v) {
                        problems.push(format!("line {}: {e}", n + 1));
                    }
                }
                Err(_) => problems.push(format!("line {}: `{value}` is not a number", n + 1)),
            }
        }
        problems
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_fit_mavlink_param_id() {
        for p in PARAMS {
            assert!(p.name.len() <= 16, "{}", p.name);
        }
    }

    #[test]
    fn round_trip_through_settings_and_text() {
        let v = VehicleParams::default();
        let s = Settings::default();
        let mut store = ParamStore::from_settings(&v, &s);
        store.set("CTRL_DELTA", 25.0).unwrap();
        store.set("CTRL_KIND", 1.0).unwrap();
        let (v2, s2) = store.apply(&v, &s);
        assert_eq!(s2.paper_threshold_pa, 25.0);
        assert_eq!(s2.controller, ControllerKind::PaperCorrected);
        assert_eq!(v2, v);
        let mut other = ParamStore::from_settings(&v, &s);
        assert!(other.load_text(&store.to_text()).is_empty());
        assert_eq!(other, store);
    }

    #[test]
    fn out_of_range_and_unknown_are_refused_and_keep_the_value() {
        let mut store = ParamStore::from_settings(&VehicleParams::default(), &Settings::default());
        let before = store.clone();
        assert!(matches!(
            store.set("ENV_DP_LIMIT", f64::NAN),
            Err(ParamError::OutOfRange { .. })
        ));
        assert!(matches!(
            store.set("BLOW_MAX", 50.0),
            Err(ParamError::OutOfRange { .. })
        ));
        assert!(matches!(
            store.set("NOPE", 1.0),
            Err(ParamError::Unknown(_))
        ));
        assert_eq!(store, before);
        let problems = store.load_text("BLOW_MAX 99\nGARBAGE\nFOO 1\n");
        assert_eq!(problems.len(), 3, "{problems:?}");
        assert_eq!(store, before);
    }

    #[test]
    fn failsafe_parameters_round_trip_and_refuse_what_is_not_an_action() {
        let v = VehicleParams::default();
        let s = Settings::default();
        let mut store = ParamStore::from_settings(&v, &s);
        assert_eq!(
            store
                .get(ParamStore::index_of("FS_GCS_ACT").unwrap())
                .unwrap()
                .1,
            0.0
        );
        store.set("FS_GCS_ACT", 1.2).unwrap();
        store.set("FS_GNSS_ACT", 2.0).unwrap();
        store.set("FS_BLOW_ACT", 1.0).unwrap();
        store.set("FS_GCS_TIMEOUT", 3.0).unwrap();
        store.set("FS_SAFE_ALT", 12_000.0).unwrap();
        store.set("FS_BLOW_THR", 0.1).unwrap();
        let (_, s2) = store.apply(&v, &s);
        assert_eq!(
            s2.failsafe.gcs_action,
            FailsafeAction::Hold,
            "1.2 rounds to 1"
        );
        assert_eq!(s2.failsafe.gnss_action, FailsafeAction::Descend);
        assert_eq!(s2.failsafe.blower_action, BlowerAction::Stop);
        assert_eq!(s2.failsafe.gcs_timeout_s, 3.0);
        assert_eq!(s2.failsafe.safe_altitude_m, 12_000.0);
        assert_eq!(s2.failsafe.blower_threshold_kgs, 0.1);
        // Terminate (3) is a link action, not a GNSS one; the message names the range.
        let e = store.set("FS_GCS_ACT", 4.0).unwrap_err();
        assert!(
            e.to_string()
                .contains("FS_GCS_ACT = 4 is out of range: allowed [0, 3]"),
            "{e}"
        );
        let e = store.set("FS_GNSS_ACT", 3.0).unwrap_err();
        assert!(
            e.to_string()
                .contains("FS_GNSS_ACT = 3 is out of range: allowed [0, 2]"),
            "{e}"
        );
        assert!(store.set("FS_GNSS_TIMEOUT", 0.0).is_err());
        assert!(store.set("FS_BLOW_TIME", f64::NAN).is_err());
        let (_, s3) = store.apply(&v, &s);
        assert_eq!(s3, s2, "refused values changed nothing");
    }

    #[test]
    fn gf_action_takes_px4_s_none_warning_terminate_and_refuses_the_rest() {
        let (v, s) = (VehicleParams::default(), Settings::default());
        let mut store = ParamStore::from_settings(&v, &s);
        assert_eq!(s.fence_action, FenceAction::Warning);
        for (code, action) in [
            (0.0, FenceAction::None),
            (4.0, FenceAction::Terminate),
            (1.0, FenceAction::Warning),
        ] {
            store.set("GF_ACTION", code).unwrap();
            assert_eq!(store.apply(&v, &s).1.fence_action, action);
        }
        for bad in [2.0, 3.0, 5.0, -1.0, f64::NAN] {
            let before = store.clone();
            let e = store.set("GF_ACTION", bad).unwrap_err();
            assert!(e.to_string().contains("GF_ACTION"), "{e}");
            assert_eq!(store, before);
        }
    }
}
