//! The paper's differential-pressure controller, Eqs 39-45, and its minimal corrections.
//!
//! Per control period:
//! - Eq 39/40: model pressure differences at the target and at the current altitude,
//!   `dP(h) = [(rho - rho_He0) V_He - (m_struc + m_p)] P / (rho_He0 V_He + rho V_Air)` with
//!   P, rho, rho_He0 = P / (R_He T) from the standard atmosphere at h and the *current*
//!   volumes (the paper: "the volume ratio at the current altitude is used").
//! - Eq 41/42: `Delta = dP_h - dP_t`; the commanded difference is the target one if
//!   `|Delta| < delta`, else `dP_h -+ delta` (a threshold switch, delta = 20 Pa per 1 s).
//! - Eq 43/44: commanded helium volume `m_He / (rho_He0 (1 + dP_c / P))`, ballonet volume
//!   `V - V_He,c`, air mass `rho V_Air,c (1 + dP_c / P)`. The paper does not say at which
//!   altitude P, rho, rho_He0 are taken here: [`Reading`] makes it explicit.
//! - Eq 45: `Delta m = m_Air - m_Air,c`, turned into a flow `-Delta m / period` within the
//!   blower limit.
//!
//! The literal law ([`PaperConfig::literal`]) is characterised in the tests and in
//! `docs/control.md`. [`PaperConfig::corrected`] makes the smallest changes that turn it
//! into a usable controller: (1) the current pressure difference is the *measured* one
//! (Eq 40 is a model value that is not the envelope's actual state), (2) the commanded
//! difference is clamped to the envelope's working range, and (3) Eqs 43-44 use the
//! measured ambient pressure and temperature.

use balloon_physics::atmosphere::{Atmosphere, R_AIR_JKGK};
use serde::{Deserialize, Serialize};

use super::ControlOutput;
use crate::estimator::Estimate;
use crate::vehicle::VehicleParams;

/// Where P, rho and rho_He0 of Eqs 43-44 are evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reading {
    /// At the current altitude (standard atmosphere at the estimated altitude).
    Current,
    /// At the target altitude.
    Target,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PaperConfig {
    /// Pressure-difference change threshold per control period, Pa (paper: 20).
    pub threshold_pa: f64,
    pub reading: Reading,
    /// Use the measured pressure difference as dP_h instead of Eq 40.
    pub measured_dp: bool,
    /// Clamp the commanded difference to [min_dp_pa, max_dp_pa].
    pub clamp: bool,
    pub min_dp_pa: f64,
    pub max_dp_pa: f64,
    /// Use measured ambient P and T in Eqs 43-44 instead of the standard atmosphere.
    pub measured_ambient: bool,
}

impl PaperConfig {
    /// Eqs 39-45 as written, Eqs 43-44 read at the current altitude.
    pub fn literal() -> Self {
        Self {
            threshold_pa: 20.0,
            reading: Reading::Current,
            measured_dp: false,
            clamp: false,
            min_dp_pa: 30.0,
            max_dp_pa: 450.0,
            measured_ambient: false,
        }
    }

    /// The minimal corrections (module doc).
    pub fn corrected() -> Self {
        Self {
            measured_dp: true,
            clamp: true,
            measured_ambient: true,
            ..Self::literal()
        }
    }
}

#[derive(Debug, Clone)]
pub struct PaperController {
    pub params: VehicleParams,
    pub cfg: PaperConfig,
    atm: Atmosphere,
}

/// Ambient values the equations use: P (Pa), rho (kg/m^3), rho_He0 (kg/m^3).
#[derive(Debug, Clone, Copy)]
struct Air {
    p: f64,
    /// Ambient (displaced) air density.
    rho: f64,
    /// Helium density at ambient pressure and helium temperature.
    rho_he0: f64,
    /// Ballonet air density at ambient pressure and ballonet temperature.
    rho_air_in: f64,
}

impl PaperController {
    pub fn new(params: VehicleParams, cfg: PaperConfig) -> Self {
        Self {
            params,
            cfg,
            atm: Atmosphere::standard(),
        }
    }

    /// Standard atmosphere at `altitude_m`, gases at ambient temperature plus the given
    /// superheats (0 for the literal law).
    fn air_at(&self, altitude_m: f64, superheat_he_k: f64, superheat_air_k: f64) -> Air {
        let a = self.atm.at(altitude_m);
        Air {
            p: a.pressure_pa,
            rho: a.density_kgm3,
            rho_he0: a.pressure_pa
                / (self.params.helium_gas_constant_jkgk * (a.temperature_k + superheat_he_k)),
            rho_air_in: a.pressure_pa / (R_AIR_JKGK * (a.temperature_k + superheat_air_k)),
        }
    }

    /// Eq 39/40: the model pressure difference at `air` with the current volumes.
    /// With gases at ambient temperature (`rho_air_in = rho`) this is Eq 39 exactly; with
    /// superheated gases it is the same neutrality condition (Eq 28) solved consistently:
    /// `dP = P [rho V - m_fixed - rho_He V_He - rho_air V_air] / (rho_He V_He + rho_air V_air)`.
    fn model_dp(&self, air: Air, v_he: f64, v_air: f64) -> f64 {
        (air.rho * (v_he + v_air)
            - self.params.fixed_mass_kg()
            - air.rho_he0 * v_he
            - air.rho_air_in * v_air)
            * air.p
            / (air.rho_he0 * v_he + air.rho_air_in * v_air)
    }

    /// The commanded pressure difference of Eq 42 for a current and target difference.
    pub fn threshold_switch(dp_h: f64, dp_t: f64, delta: f64) -> f64 {
        let d = dp_h - dp_t;
        if d.abs() < delta {
            dp_t
        } else if d > delta {
            dp_h - delta
        } else {
            dp_h + delta
        }
    }

    pub fn step(&mut self, est: &Estimate, target_altitude_m: f64, dt_s: f64) -> ControlOutput {
        let v = self.params;
        // The "open ascending" phase has no gas exchange: the law acts once full.
        if !est.full {
            return ControlOutput {
                commanded_dp_pa: f64::NAN,
                commanded_vertical_speed_mps: f64::NAN,
                commanded_heaviness_kg: f64::NAN,
                commanded_air_kg: f64::NAN,
                ..ControlOutput::default()
            };
        }
        let v_he = est.helium_volume_m3;
        let v_air = (v.volume_m3 - v_he).max(0.0);
        // The corrected law takes the measured superheats into its gas densities.
        let (sh_he, sh_air) = if self.cfg.measured_ambient {
            (
                est.helium_temperature_k - est.ambient_temperature_k,
                est.air_temperature_k - est.ambient_temperature_k,
            )
        } else {
            (0.0, 0.0)
        };
        let dp_t = self.model_dp(self.air_at(target_altitude_m, sh_he, sh_air), v_he, v_air);
        let dp_h = if self.cfg.measured_dp {
            est.dp_pa
        } else {
            self.model_dp(self.air_at(est.altitude_m, 0.0, 0.0), v_he, v_air)
        };
        let mut dp_c = Self::threshold_switch(dp_h, dp_t, self.cfg.threshold_pa);
        if self.cfg.clamp {
            dp_c = dp_c.clamp(self.cfg.min_dp_pa, self.cfg.max_dp_pa);
        }
        // Eqs 43-44 at the chosen reading.
        let air = if self.cfg.measured_ambient {
            Air {
                p: est.ambient_pressure_pa,
                rho: est.ambient_density_kgm3,
                rho_he0: est.ambient_pressure_pa
                    / (v.helium_gas_constant_jkgk * est.helium_temperature_k),
                rho_air_in: est.ambient_pressure_pa / (R_AIR_JKGK * est.air_temperature_k),
            }
        } else {
            match self.cfg.reading {
                Reading::Current => self.air_at(est.altitude_m, 0.0, 0.0),
                Reading::Target => self.air_at(target_altitude_m, 0.0, 0.0),
            }
        };
        let v_he_c = v.helium_mass_kg / (air.rho_he0 * (1.0 + dp_c / air.p));
        let v_air_c = v.volume_m3 - v_he_c;
        let m_air_c = (air.rho_air_in * v_air_c * (1.0 + dp_c / air.p)).max(0.0);
        // Eq 45 and the flow that achieves it within one period.
        let delta_m = est.ballonet_air_kg - m_air_c;
        let period = dt_s.max(1e-3);
        let flow = (-delta_m / period).clamp(-v.blower_max_flow_kgs, v.blower_max_flow_kgs);
        ControlOutput {
            blower_cmd_kgs: flow,
            commanded_dp_pa: dp_c,
            commanded_vertical_speed_mps: f64::NAN,
            commanded_heaviness_kg: f64::NAN,
            commanded_air_kg: m_air_c,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threshold_switch_is_eq_42() {
        assert_eq!(PaperController::threshold_switch(200.0, 210.0, 20.0), 210.0);
        assert_eq!(PaperController::threshold_switch(200.0, 300.0, 20.0), 220.0);
        assert_eq!(PaperController::threshold_switch(200.0, 100.0, 20.0), 180.0);
    }

    #[test]
    fn model_dp_is_the_neutral_dp_for_consistent_volumes() {
        // With the volumes of a neutral full envelope at 20 km, Eq 40 returns the dp of the
        // gas law (Eq 28 is the neutrality condition).
        let p = VehicleParams::default();
        let c = PaperController::new(p, PaperConfig::literal());
        let atm = Atmosphere::standard();
        let m = p.masses();
        let dp = m.equilibrium_dp_pa(&atm, 20_000.0);
        let a = atm.at(20_000.0);
        let v_he =
            p.helium_mass_kg * p.helium_gas_constant_jkgk * a.temperature_k / (a.pressure_pa + dp);
        let got = c.model_dp(c.air_at(20_000.0, 0.0, 0.0), v_he, p.volume_m3 - v_he);
        assert!((got - dp).abs() < 1e-6 * dp, "{got} vs {dp}");
    }
}
