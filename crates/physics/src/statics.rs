//! Static (equilibrium) relations of the buoyancy body: the quantities behind Table 1,
//! `balloon-sim inspect`, the ceiling, and the model the autopilot's controllers use.
//!
//! All functions assume gases at ambient temperature (no superheat) unless a superheat is
//! passed, and ideal gases sharing one internal pressure.

use serde::Serialize;

use crate::atmosphere::{Atmosphere, R_AIR_JKGK};

/// What the statics need to know about the vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VehicleMasses {
    pub volume_m3: f64,
    pub helium_mass_kg: f64,
    pub helium_gas_constant_jkgk: f64,
    /// Structure plus pod (everything that is not gas), kg.
    pub fixed_mass_kg: f64,
}

impl VehicleMasses {
    /// The masses of a described vehicle.
    pub fn from_description(v: &crate::vehicle::VehicleDescription) -> Self {
        Self {
            volume_m3: v.envelope.volume_m3,
            helium_mass_kg: v.gas.helium_mass_kg,
            helium_gas_constant_jkgk: v.gas.helium_gas_constant_jkgk,
            fixed_mass_kg: v.envelope.structure_mass_kg + v.pod.mass_kg,
        }
    }

    /// Helium volume in the slack regime (internal = ambient pressure), m^3.
    pub fn slack_helium_volume_m3(&self, atm: &Atmosphere, altitude_m: f64) -> f64 {
        let a = atm.at(altitude_m);
        self.helium_mass_kg * self.helium_gas_constant_jkgk * a.temperature_k / a.pressure_pa
    }

    /// Free lift in the slack regime, kg: displaced air minus all masses. Ballonet air at
    /// ambient temperature displaces its own weight and so does not enter (errata).
    pub fn slack_free_lift_kg(&self, atm: &Atmosphere, altitude_m: f64) -> f64 {
        let rho = atm.at(altitude_m).density_kgm3;
        rho * self.slack_helium_volume_m3(atm, altitude_m)
            - self.helium_mass_kg
            - self.fixed_mass_kg
    }

    /// Pressure difference (Pa) of a full envelope holding `air_kg` of ballonet air, gases
    /// at ambient temperature plus the given superheats. Negative means not full (slack).
    pub fn full_dp_pa(&self, atm: &Atmosphere, altitude_m: f64, air_kg: f64) -> f64 {
        self.full_dp_with_superheat_pa(atm, altitude_m, air_kg, 0.0, 0.0)
    }

    pub fn full_dp_with_superheat_pa(
        &self,
        atm: &Atmosphere,
        altitude_m: f64,
        air_kg: f64,
        helium_superheat_k: f64,
        air_superheat_k: f64,
    ) -> f64 {
        let a = atm.at(altitude_m);
        let p_in = (self.helium_mass_kg
            * self.helium_gas_constant_jkgk
            * (a.temperature_k + helium_superheat_k)
            + air_kg * R_AIR_JKGK * (a.temperature_k + air_superheat_k))
            / self.volume_m3;
        p_in - a.pressure_pa
    }

    /// Ballonet air (kg) that makes a full envelope neutrally buoyant at `altitude_m`:
    /// displaced air rho V equals the total mass.
    pub fn neutral_air_kg(&self, atm: &Atmosphere, altitude_m: f64) -> f64 {
        atm.at(altitude_m).density_kgm3 * self.volume_m3 - self.helium_mass_kg - self.fixed_mass_kg
    }

    /// Equilibrium pressure difference of a full, neutral envelope, Pa:
    /// `dp = T/V (m_He (R_He - R_air) - m_fixed R_air)`, independent of the air mass (errata).
    pub fn equilibrium_dp_pa(&self, atm: &Atmosphere, altitude_m: f64) -> f64 {
        let t = atm.at(altitude_m).temperature_k;
        t / self.volume_m3
            * (self.helium_mass_kg * (self.helium_gas_constant_jkgk - R_AIR_JKGK)
                - self.fixed_mass_kg * R_AIR_JKGK)
    }

    /// Heaviness (kg of net weight) of a full envelope per pascal of pressure difference at
    /// `altitude_m`: extra air `dm` raises the internal pressure by `dm R T / V`.
    pub fn heaviness_kg_per_pa(&self, atm: &Atmosphere, altitude_m: f64) -> f64 {
        self.volume_m3 / (R_AIR_JKGK * atm.at(altitude_m).temperature_k)
    }

    /// Net heaviness (kg, positive = sinks) of a full envelope from its pressure difference.
    pub fn heaviness_from_dp_kg(&self, atm: &Atmosphere, altitude_m: f64, dp_pa: f64) -> f64 {
        (dp_pa - self.equilibrium_dp_pa(atm, altitude_m))
            * self.heaviness_kg_per_pa(atm, altitude_m)
    }

    /// Lowest altitude (m) at which a fill with `air_kg` of ballonet air fills the envelope
    /// (gases at ambient temperature), by bisection on [-400 m, 40 km]; 40 km if never.
    pub fn ceiling_altitude_m(&self, atm: &Atmosphere, air_kg: f64) -> f64 {
        let full = |h: f64| self.full_dp_pa(atm, h, air_kg) >= 0.0;
        let (mut lo, mut hi) = (-400.0, 40_000.0);
        if full(lo) {
            return lo;
        }
        if !full(hi) {
            return hi;
        }
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if full(mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        0.5 * (lo + hi)
    }

    /// Altitude (m) where a full envelope holding `air_kg` is neutral (rho V = total mass).
    pub fn float_altitude_m(&self, atm: &Atmosphere, air_kg: f64) -> f64 {
        self.float_altitude_in_m(|h| atm.at(h).density_kgm3, air_kg)
    }

    /// The same in any atmosphere: `density_kgm3_at(altitude_m)` must fall with altitude
    /// (a sounding or a forecast column, `balloon_sim::weather`).
    pub fn float_altitude_in_m(&self, density_kgm3_at: impl Fn(f64) -> f64, air_kg: f64) -> f64 {
        let target = (self.helium_mass_kg + self.fixed_mass_kg + air_kg) / self.volume_m3;
        let (mut lo, mut hi) = (-400.0, 40_000.0);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if density_kgm3_at(mid) > target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }

    /// Highest altitude the vehicle can hold: neutral and full with an empty ballonet.
    pub fn max_altitude_m(&self, atm: &Atmosphere) -> f64 {
        self.float_altitude_m(atm, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::VehicleDescription;

    #[test]
    fn equilibrium_dp_does_not_depend_on_air_mass() {
        let m = VehicleMasses::from_description(&VehicleDescription::default());
        let atm = Atmosphere::standard();
        for h in [10_000.0, 15_000.0, 20_000.0] {
            let air = m.neutral_air_kg(&atm, h);
            let dp = m.full_dp_pa(&atm, h, air);
            assert!(
                (dp - m.equilibrium_dp_pa(&atm, h)).abs() < 1e-6,
                "{h}: {dp}"
            );
        }
    }

    #[test]
    fn heaviness_is_about_0_02_kg_per_pa() {
        let m = VehicleMasses::from_description(&VehicleDescription::default());
        let k = m.heaviness_kg_per_pa(&Atmosphere::standard(), 20_000.0);
        assert!((k - 0.0206).abs() < 0.001, "{k}");
    }

    #[test]
    fn ceiling_is_where_the_fill_becomes_full() {
        let m = VehicleMasses::from_description(&VehicleDescription::default());
        let atm = Atmosphere::standard();
        let h = m.ceiling_altitude_m(&atm, 5.546);
        assert!(m.full_dp_pa(&atm, h, 5.546).abs() < 1e-3);
        assert!(h > 19_000.0 && h < 20_000.0, "{h}");
    }
}
