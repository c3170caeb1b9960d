//! The vehicle description: what the balloon *is* (envelope, gas fill, pod, blower, launch
//! site), as the TOML sections `[envelope]`, `[gas]`, `[pod]`, `[blower]`, `[launch]` that the
//! simulator's configuration and the autopilot's `--config` both read.
//!
//! One schema and one set of defaults for both sides: the simulator flies this vehicle as the
//! truth, the autopilot starts its beliefs ([`VehicleParams`] in `balloon-flight`) from it.
//! Every section is strict (`deny_unknown_fields`): a typo in a key is an error, never
//! silently a default. [`VehicleDescription::validate`] checks every field against its
//! physical range and names the field and the range when it refuses one.
//!
//! [`VehicleParams`]: https://docs.rs/balloon-flight (the flight core's `vehicle` module)

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::atmosphere::R_AIR_JKGK;
use crate::utc::Utc;

/// Default launch time: 2026-06-20T22:00:00Z, a mid-latitude summer dawn at the default
/// site (40 N 116 E: 05:44 local mean solar time, about an hour after sunrise), so that a
/// flight climbs into its first day.
pub const DEFAULT_LAUNCH_UTC: Utc = Utc::from_unix_s(1_781_992_800.0);

/// A configuration that could not be loaded or is out of range.
#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("cannot read config {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("invalid config {path}: {message}")]
    Parse { path: String, message: String },
    #[error("config field `{field}` = {value} is out of range: allowed {allowed}")]
    OutOfRange {
        field: &'static str,
        value: f64,
        allowed: String,
    },
    #[error("config field `{field}`: {reason}")]
    Invalid { field: &'static str, reason: String },
}

/// Envelope, structure and aerodynamics of the buoyancy body.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvelopeConfig {
    /// Maximum (design) volume of the envelope, m^3. Paper: 1280 (a 13.5 m sphere).
    pub volume_m3: f64,
    /// Envelope design limit of the pressure difference, Pa.
    pub design_dp_limit_pa: f64,
    /// Pressure difference at which the envelope bursts and the flight ends, Pa.
    pub burst_dp_pa: f64,
    /// Mass of envelope, blower and structure, kg (Table 1: 62.7).
    pub structure_mass_kg: f64,
    /// Structure centre of gravity below the centre of volume, m (Table 1: 4).
    pub structure_cg_below_centre_m: f64,
    /// Suspension point below the centre of volume, m (Table 1 pod at 14.5 m - 7.5 m cable).
    pub suspension_offset_m: f64,
    /// Drag coefficient of the balloon on the equivalent-sphere area (paper: 0.5).
    pub drag_coefficient: f64,
    /// Virtual (added) mass coefficient times displaced air mass (paper: 0.5).
    pub virtual_mass_coefficient: f64,
    /// Moments of inertia about the centre of volume (x, y, z), kg m^2.
    pub inertia_kgm2: [f64; 3],
    /// Aerodynamic rotational damping, N m s/rad (the paper's C_l, C_m, C_n are not given).
    pub rotational_damping_nms: f64,
    /// Relief valve on the ballonet (vents air above its opening pressure).
    pub relief_valve: ReliefValveConfig,
}

impl Default for EnvelopeConfig {
    fn default() -> Self {
        Self {
            volume_m3: 1280.0,
            design_dp_limit_pa: 500.0,
            burst_dp_pa: 800.0,
            structure_mass_kg: 62.7,
            structure_cg_below_centre_m: 4.0,
            suspension_offset_m: 7.0,
            drag_coefficient: 0.5,
            virtual_mass_coefficient: 0.5,
            // Thin shell of structure (2/3 m r^2) plus gas sphere (2/5 m r^2), r = 6.74 m.
            inertia_kgm2: [2300.0, 2300.0, 2300.0],
            rotational_damping_nms: 300.0,
            relief_valve: ReliefValveConfig::default(),
        }
    }
}

/// Optional ballonet relief valve: orifice flow `Cd A sqrt(2 rho_air (dp - open))`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReliefValveConfig {
    pub enabled: bool,
    /// Pressure difference at which the valve opens, Pa.
    pub open_dp_pa: f64,
    /// Discharge coefficient times orifice area, m^2.
    pub discharge_area_m2: f64,
}

impl Default for ReliefValveConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            open_dp_pa: 520.0,
            discharge_area_m2: 0.02,
        }
    }
}

/// Lifting gas and ballonet air.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GasConfig {
    /// Helium mass, kg (Table 1: 15.5).
    pub helium_mass_kg: f64,
    /// Ballonet air at launch, kg (Table 1: 5.546).
    pub initial_ballonet_air_kg: f64,
    /// Specific gas constant of helium, J/(kg K): R / M_He = 8.314462 / 0.0040026.
    pub helium_gas_constant_jkgk: f64,
    /// Specific heat of helium at constant pressure, J/(kg K) (monatomic: 5/2 R_He).
    pub helium_cp_jkgk: f64,
    /// Specific heat of air at constant pressure, J/(kg K) (diatomic: 7/2 R_air).
    pub air_cp_jkgk: f64,
}

impl Default for GasConfig {
    fn default() -> Self {
        Self {
            helium_mass_kg: 15.5,
            initial_ballonet_air_kg: 5.546,
            helium_gas_constant_jkgk: 2077.26,
            helium_cp_jkgk: 5193.1,
            air_cp_jkgk: 1004.7,
        }
    }
}

/// The slung pod.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PodConfig {
    pub mass_kg: f64,
    pub cable_length_m: f64,
    pub drag_coefficient: f64,
    /// Frontal area of the pod, m^2 (not given by the paper).
    pub reference_area_m2: f64,
    /// Drag coefficient of the pod's parachute on its nominal canopy area, opened at a
    /// flight termination (cut-down). 1.5: a round canopy, referred to its nominal area.
    pub parachute_drag_coefficient: f64,
    /// Nominal canopy area of the parachute, m^2. 10.6 m^2 (3.7 m across): with
    /// [`Self::parachute_drag_coefficient`] and the pod's own drag, a 30 kg pod lands at
    /// about 5.5 m/s at sea level (see [`Self::descent_drag_area_m2`]).
    pub parachute_area_m2: f64,
}

impl PodConfig {
    /// Drag area `Cd A` of the pod descending under its parachute, m^2: the canopy plus the
    /// pod's own body. The one number both the simulator's descent and the autopilot's
    /// landing prediction use; the terminal descent rate at density `rho` is
    /// `sqrt(2 m g / (rho Cd A))`.
    pub fn descent_drag_area_m2(&self) -> f64 {
        self.parachute_drag_coefficient * self.parachute_area_m2
            + self.drag_coefficient * self.reference_area_m2
    }
}

impl Default for PodConfig {
    fn default() -> Self {
        Self {
            mass_kg: 30.0,
            cable_length_m: 7.5,
            drag_coefficient: 0.5,
            reference_area_m2: 0.5,
            parachute_drag_coefficient: 1.5,
            parachute_area_m2: 10.6,
        }
    }
}

/// The two-way blower of the ballonet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BlowerConfig {
    /// Maximum mass flow in either direction, kg/s.
    pub max_flow_kgs: f64,
    /// First-order response time constant, s.
    pub time_constant_s: f64,
}

impl Default for BlowerConfig {
    fn default() -> Self {
        Self {
            max_flow_kgs: 0.5,
            time_constant_s: 2.0,
        }
    }
}

/// Launch site.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaunchConfig {
    /// Geometric altitude of the launch point (centre of the envelope), m AMSL (paper: 10).
    pub altitude_m: f64,
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    /// Ground elevation at the launch site, m AMSL (the pod lands here).
    pub ground_altitude_m: f64,
    /// UTC at simulation time 0 (the vehicle held at the site), RFC 3339
    /// `YYYY-MM-DDTHH:MM:SS[.fff]Z`; a mission may release it later.
    pub utc: Utc,
}

impl Default for LaunchConfig {
    fn default() -> Self {
        Self {
            altitude_m: 10.0,
            latitude_deg: 40.0,
            longitude_deg: 116.0,
            ground_altitude_m: 0.0,
            utc: DEFAULT_LAUNCH_UTC,
        }
    }
}

/// The vehicle: the five sections both the simulator and the autopilot read.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleDescription {
    pub envelope: EnvelopeConfig,
    pub gas: GasConfig,
    pub pod: PodConfig,
    pub blower: BlowerConfig,
    pub launch: LaunchConfig,
}

/// `value` in `[lo, hi]` and finite, or an error naming `field` and the range.
pub fn check(field: &'static str, value: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange {
            field,
            value,
            allowed: format!("[{lo}, {hi}]"),
        })
    }
}

/// `value` in `(0, hi]` and finite, or an error naming `field` and the range.
pub fn check_positive(field: &'static str, value: f64, hi: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value > 0.0 && value <= hi {
        Ok(())
    } else {
        Err(ConfigError::OutOfRange {
            field,
            value,
            allowed: format!("(0, {hi}]"),
        })
    }
}

impl VehicleDescription {
    /// Checks every numeric field against its physical range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let e = &self.envelope;
        check_positive("envelope.volume_m3", e.volume_m3, 1.0e6)?;
        check_positive("envelope.design_dp_limit_pa", e.design_dp_limit_pa, 1.0e5)?;
        check(
            "envelope.burst_dp_pa",
            e.burst_dp_pa,
            e.design_dp_limit_pa,
            1.0e5,
        )?;
        check_positive("envelope.structure_mass_kg", e.structure_mass_kg, 1.0e5)?;
        check(
            "envelope.structure_cg_below_centre_m",
            e.structure_cg_below_centre_m,
            0.0,
            1000.0,
        )?;
        check(
            "envelope.suspension_offset_m",
            e.suspension_offset_m,
            0.0,
            1000.0,
        )?;
        check("envelope.drag_coefficient", e.drag_coefficient, 0.0, 10.0)?;
        check(
            "envelope.virtual_mass_coefficient",
            e.virtual_mass_coefficient,
            0.0,
            2.0,
        )?;
        for (i, name) in [
            "envelope.inertia_kgm2[0]",
            "envelope.inertia_kgm2[1]",
            "envelope.inertia_kgm2[2]",
        ]
        .into_iter()
        .enumerate()
        {
            check_positive(name, e.inertia_kgm2[i], 1.0e9)?;
        }
        check(
            "envelope.rotational_damping_nms",
            e.rotational_damping_nms,
            0.0,
            1.0e7,
        )?;
        check(
            "envelope.relief_valve.open_dp_pa",
            e.relief_valve.open_dp_pa,
            0.0,
            1.0e5,
        )?;
        check(
            "envelope.relief_valve.discharge_area_m2",
            e.relief_valve.discharge_area_m2,
            0.0,
            100.0,
        )?;
        let g = &self.gas;
        check_positive("gas.helium_mass_kg", g.helium_mass_kg, 1.0e5)?;
        check(
            "gas.initial_ballonet_air_kg",
            g.initial_ballonet_air_kg,
            0.0,
            1.0e5,
        )?;
        check_positive(
            "gas.helium_gas_constant_jkgk",
            g.helium_gas_constant_jkgk,
            1.0e5,
        )?;
        check(
            "gas.helium_cp_jkgk",
            g.helium_cp_jkgk,
            g.helium_gas_constant_jkgk * 1.0001,
            1.0e5,
        )?;
        check("gas.air_cp_jkgk", g.air_cp_jkgk, R_AIR_JKGK * 1.0001, 1.0e5)?;
        let p = &self.pod;
        check_positive("pod.mass_kg", p.mass_kg, 1.0e5)?;
        check_positive("pod.cable_length_m", p.cable_length_m, 1000.0)?;
        check("pod.drag_coefficient", p.drag_coefficient, 0.0, 10.0)?;
        check("pod.reference_area_m2", p.reference_area_m2, 0.0, 1000.0)?;
        check(
            "pod.parachute_drag_coefficient",
            p.parachute_drag_coefficient,
            0.1,
            5.0,
        )?;
        check("pod.parachute_area_m2", p.parachute_area_m2, 0.1, 10_000.0)?;
        check_positive("blower.max_flow_kgs", self.blower.max_flow_kgs, 100.0)?;
        check_positive(
            "blower.time_constant_s",
            self.blower.time_constant_s,
            1000.0,
        )?;
        let l = &self.launch;
        check("launch.altitude_m", l.altitude_m, -400.0, 9000.0)?;
        check("launch.latitude_deg", l.latitude_deg, -90.0, 90.0)?;
        check("launch.longitude_deg", l.longitude_deg, -180.0, 180.0)?;
        check(
            "launch.ground_altitude_m",
            l.ground_altitude_m,
            -400.0,
            l.altitude_m,
        )?;
        Ok(())
    }
}
