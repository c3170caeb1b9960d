//! What the autopilot knows about its vehicle: masses, volume, limits, blower, drag.
//!
//! These are the autopilot's *beliefs* (parameters), kept separate from the simulator's
//! truth; both start from a [`VehicleDescription`] (in SITL, the same one). The standard atmosphere is the
//! autopilot's model of the air (the truth day may differ).

use balloon_physics::atmosphere::Atmosphere;
use balloon_physics::statics::VehicleMasses;
use balloon_physics::vehicle::VehicleDescription;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VehicleParams {
    pub volume_m3: f64,
    pub helium_mass_kg: f64,
    pub helium_gas_constant_jkgk: f64,
    pub structure_mass_kg: f64,
    pub pod_mass_kg: f64,
    /// Ballonet air at launch, kg (the flow meter integrates from here).
    pub initial_ballonet_air_kg: f64,
    /// Envelope design limit of the pressure difference, Pa.
    pub dp_limit_pa: f64,
    pub blower_max_flow_kgs: f64,
    /// Blower response time constant, s.
    pub blower_time_constant_s: f64,
    pub drag_coefficient: f64,
    pub virtual_mass_coefficient: f64,
    /// Launch (home) altitude, m AMSL.
    pub home_altitude_m: f64,
    /// Ground elevation, m AMSL.
    pub ground_altitude_m: f64,
    /// Distance from the centre of volume down to the pod, m (landing clearance).
    pub pod_clearance_m: f64,
    /// Drag area `Cd A` of the pod under its parachute after a cut-down, m^2.
    pub pod_descent_drag_area_m2: f64,
}

impl VehicleParams {
    /// The autopilot's parameters for a described vehicle.
    pub fn from_description(cfg: &VehicleDescription) -> Self {
        Self {
            volume_m3: cfg.envelope.volume_m3,
            helium_mass_kg: cfg.gas.helium_mass_kg,
            helium_gas_constant_jkgk: cfg.gas.helium_gas_constant_jkgk,
            structure_mass_kg: cfg.envelope.structure_mass_kg,
            pod_mass_kg: cfg.pod.mass_kg,
            initial_ballonet_air_kg: cfg.gas.initial_ballonet_air_kg,
            dp_limit_pa: cfg.envelope.design_dp_limit_pa,
            blower_max_flow_kgs: cfg.blower.max_flow_kgs,
            blower_time_constant_s: cfg.blower.time_constant_s,
            drag_coefficient: cfg.envelope.drag_coefficient,
            virtual_mass_coefficient: cfg.envelope.virtual_mass_coefficient,
            home_altitude_m: cfg.launch.altitude_m,
            ground_altitude_m: cfg.launch.ground_altitude_m,
            pod_clearance_m: cfg.envelope.suspension_offset_m + cfg.pod.cable_length_m,
            pod_descent_drag_area_m2: cfg.pod.descent_drag_area_m2(),
        }
    }

    pub fn masses(&self) -> VehicleMasses {
        VehicleMasses {
            volume_m3: self.volume_m3,
            helium_mass_kg: self.helium_mass_kg,
            helium_gas_constant_jkgk: self.helium_gas_constant_jkgk,
            fixed_mass_kg: self.structure_mass_kg + self.pod_mass_kg,
        }
    }

    /// Everything that is not gas, kg.
    pub fn fixed_mass_kg(&self) -> f64 {
        self.structure_mass_kg + self.pod_mass_kg
    }

    /// Highest altitude the vehicle can hold (full and neutral with an empty ballonet),
    /// by the standard atmosphere, m.
    pub fn max_altitude_m(&self) -> f64 {
        self.masses().max_altitude_m(&Atmosphere::standard())
    }

    /// Lowest altitude a target may have: the ground, m AMSL. (The envelope centre
    /// cannot go lower than `landing_altitude_m`; a lower target means "land".)
    pub fn min_altitude_m(&self) -> f64 {
        self.ground_altitude_m
    }

    /// Altitude of the envelope centre with the pod on the ground, m AMSL.
    pub fn landing_altitude_m(&self) -> f64 {
        self.ground_altitude_m + self.pod_clearance_m
    }

    /// Drag area of the full envelope (equivalent sphere), m^2.
    pub fn full_drag_area_m2(&self) -> f64 {
        let r = (3.0 * self.volume_m3 / (4.0 * std::f64::consts::PI)).cbrt();
        std::f64::consts::PI * r * r
    }
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self::from_description(&VehicleDescription::default())
    }
}
