//! Electrical power (`[power]`): solar panels, the battery and its state of charge, the
//! avionics loads by day and by night, and the blower's electrical power from its flow and
//! the pressure ratio it works against. Pure: the model calls [`step`] once per
//! integration step with what happened in that step ([`PowerInputs`]) and asks
//! [`blower_powered`] before the step whether the blower has power at all.
//!
//! Bookkeeping (docs/model.md 5d): over a step of `dt` the panels deliver `P_solar dt`, the
//! loads ask `(P_avionics + P_blower) dt`. A surplus charges the battery with
//! `charge_efficiency` (what does not fit in a full battery is spilled: the panels are
//! curtailed); a deficit is drawn from the battery (what an empty battery cannot give is
//! unserved). So, exactly, per step and over a flight:
//! `E - E0 = stored - drawn`, `loads = used_directly + drawn + unserved` and
//! `solar = used_directly + stored / charge_efficiency + spilled` (the [`PowerAccounts`]).
//!
//! The blower cannot run on an empty battery: the battery's protection disconnects it when
//! the state of charge reaches 0 and reconnects it only above
//! `blower_reconnect_soc` (hysteresis, so that a battery kept near empty by the panels
//! does not switch the blower at the step rate). The avionics stay connected.
//!
//! ## Known limitations
//! - Only the direct beam reaches the panels (no albedo, no diffuse light); the panel
//!   temperature does not change its efficiency.
//! - The battery is an energy store with a linear open-circuit voltage and one series
//!   resistance: no capacity fade with cold, no self-discharge.
//! - After a cut-down the battery is not stepped (the pod's avionics are not modelled
//!   under the parachute).

use serde::{Deserialize, Serialize};

use crate::config::ConfigError;
use balloon_physics::vehicle::{check, check_positive};

/// How the panels face the sun.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PanelOrientation {
    /// Flat on top of the pod: the beam at incidence `90 deg - elevation`, factor
    /// `sin(elevation)`.
    Horizontal,
    /// Hung vertically all around the pod (a ring, as on long-duration balloon gondolas
    /// that turn slowly): the lit half of a vertical cylinder presents `1/pi` of its side
    /// area to a horizontal beam, factor `cos(elevation) / pi` of `panel_area_m2`.
    Vertical,
    /// Pointed at the sun: factor 1.
    SunTracking,
}

/// `[power]`: panels, battery, loads, blower efficiency. Defaults: a 4 m^2 ring of 22 %
/// panels around the pod, a 3 kWh Li-ion pack (7S: 21.0-29.4 V), 25 W of avionics by day
/// and 40 W by night (heaters), a 50 % blower (fan, motor and controller). See
/// docs/model.md 5d for the sizing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PowerConfig {
    /// Panel area, m^2 (0: no panels).
    pub panel_area_m2: f64,
    /// Panel efficiency, electrical out / direct beam in on the panel, [0, 1].
    pub panel_efficiency: f64,
    pub panel_orientation: PanelOrientation,
    /// Battery capacity, Wh.
    pub battery_capacity_wh: f64,
    /// State of charge at launch, [0, 1].
    pub initial_soc: f64,
    /// Energy into the battery per energy of panel surplus, (0, 1].
    pub charge_efficiency: f64,
    /// Open-circuit voltage of the empty battery, V.
    pub battery_voltage_empty_v: f64,
    /// Open-circuit voltage of the full battery, V.
    pub battery_voltage_full_v: f64,
    /// Series resistance of the pack, ohm.
    pub battery_resistance_ohm: f64,
    /// Avionics load while the sun is above the balloon's horizon, W.
    pub avionics_day_w: f64,
    /// Avionics load at night (with the heaters), W.
    pub avionics_night_w: f64,
    /// Blower efficiency: isentropic compression power / electrical power, (0, 1].
    pub blower_efficiency: f64,
    /// After an empty battery disconnected the blower, it is reconnected above this state of
    /// charge, (0, 1].
    pub blower_reconnect_soc: f64,
}

impl Default for PowerConfig {
    fn default() -> Self {
        Self {
            panel_area_m2: 4.0,
            panel_efficiency: 0.22,
            panel_orientation: PanelOrientation::Vertical,
            battery_capacity_wh: 3000.0,
            initial_soc: 1.0,
            charge_efficiency: 0.95,
            battery_voltage_empty_v: 21.0,
            battery_voltage_full_v: 29.4,
            battery_resistance_ohm: 0.05,
            avionics_day_w: 25.0,
            avionics_night_w: 40.0,
            blower_efficiency: 0.5,
            blower_reconnect_soc: 0.05,
        }
    }
}

impl PowerConfig {
    /// Checks every field against its range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check("power.panel_area_m2", self.panel_area_m2, 0.0, 100.0)?;
        check("power.panel_efficiency", self.panel_efficiency, 0.0, 1.0)?;
        check_positive("power.battery_capacity_wh", self.battery_capacity_wh, 1.0e6)?;
        check("power.initial_soc", self.initial_soc, 0.0, 1.0)?;
        check_positive("power.charge_efficiency", self.charge_efficiency, 1.0)?;
        check_positive(
            "power.battery_voltage_empty_v",
            self.battery_voltage_empty_v,
            1000.0,
        )?;
        check(
            "power.battery_voltage_full_v",
            self.battery_voltage_full_v,
            self.battery_voltage_empty_v,
            1000.0,
        )?;
        check(
            "power.battery_resistance_ohm",
            self.battery_resistance_ohm,
            0.0,
            10.0,
        )?;
        check("power.avionics_day_w", self.avionics_day_w, 0.0, 10_000.0)?;
        check(
            "power.avionics_night_w",
            self.avionics_night_w,
            0.0,
            10_000.0,
        )?;
        check_positive("power.blower_efficiency", self.blower_efficiency, 1.0)?;
        check_positive("power.blower_reconnect_soc", self.blower_reconnect_soc, 1.0)?;
        Ok(())
    }

    /// Battery capacity, J.
    pub fn capacity_j(&self) -> f64 {
        self.battery_capacity_wh * 3600.0
    }

    /// Panel output, W, for a direct beam of `direct_flux_wm2` (normal to the beam) at sun
    /// elevation `elevation_deg`; 0 when the sun is below the balloon's horizon.
    pub fn solar_power_w(
        &self,
        direct_flux_wm2: f64,
        elevation_deg: f64,
        above_horizon: bool,
    ) -> f64 {
        if !above_horizon || direct_flux_wm2.is_nan() || direct_flux_wm2 <= 0.0 {
            return 0.0;
        }
        let el = elevation_deg.to_radians();
        let factor = match self.panel_orientation {
            PanelOrientation::Horizontal => el.sin(),
            PanelOrientation::Vertical => el.cos() / std::f64::consts::PI,
            PanelOrientation::SunTracking => 1.0,
        };
        direct_flux_wm2 * self.panel_area_m2 * self.panel_efficiency * factor.max(0.0)
    }

    /// The open-circuit voltage at `soc`, V (linear between empty and full).
    pub fn open_circuit_voltage_v(&self, soc: f64) -> f64 {
        self.battery_voltage_empty_v
            + (self.battery_voltage_full_v - self.battery_voltage_empty_v) * soc.clamp(0.0, 1.0)
    }
}

/// Isentropic compression work, J per kg of air, from `ambient_pa` (at `ambient_k`) to
/// `internal_pa`: `c_p T ((P_in / P_amb)^((gamma - 1) / gamma) - 1)`; 0 when the envelope is
/// not above ambient (the air then flows in without being compressed). For a small
/// pressure difference this is `dp / rho`, the volume flow times the pressure rise.
pub fn compression_work_jkg(ambient_pa: f64, ambient_k: f64, internal_pa: f64) -> f64 {
    const CP_AIR_JKGK: f64 = 1004.685;
    const KAPPA: f64 = 0.4 / 1.4;
    let valid = internal_pa.is_finite() && ambient_pa.is_finite() && ambient_pa > 0.0;
    if !valid || internal_pa <= ambient_pa {
        return 0.0;
    }
    CP_AIR_JKGK * ambient_k * ((internal_pa / ambient_pa).powf(KAPPA) - 1.0)
}

/// What one integration step did, for the power budget.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PowerInputs {
    pub dt_s: f64,
    /// Air the blower put into the ballonet in the step, kg (negative: let out).
    pub blown_kg: f64,
    pub ambient_pressure_pa: f64,
    pub ambient_temperature_k: f64,
    pub internal_pressure_pa: f64,
    /// Direct solar flux normal to the beam at the balloon, W/m^2.
    pub direct_flux_wm2: f64,
    pub sun_elevation_deg: f64,
    /// The sun is above the balloon's horizon (day for the avionics loads).
    pub above_horizon: bool,
}

/// Energy accounts since launch, J (see the module doc for the identities).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PowerAccounts {
    /// Panel output.
    pub solar_j: f64,
    /// Loads asked: avionics.
    pub avionics_j: f64,
    /// Loads asked: blower (electrical).
    pub blower_j: f64,
    /// Loads met by the panels directly.
    pub used_directly_j: f64,
    /// Into the battery (after the charge efficiency).
    pub stored_j: f64,
    /// Out of the battery.
    pub drawn_j: f64,
    /// Panel output not taken (battery full).
    pub spilled_j: f64,
    /// Loads an empty battery could not meet.
    pub unserved_j: f64,
}

/// The battery and its accounts: part of the simulated state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Battery {
    /// Stored energy, J, in [0, capacity].
    pub energy_j: f64,
    /// The battery's protection has disconnected the blower (empty battery).
    pub blower_disconnected: bool,
    pub accounts: PowerAccounts,
    /// The power of the last step, W: panels, avionics, blower.
    pub solar_w: f64,
    pub avionics_w: f64,
    pub blower_w: f64,
    /// Battery current of the last step, A, positive discharging.
    pub current_a: f64,
}

impl Battery {
    /// A battery at the configured launch charge.
    pub fn new(cfg: &PowerConfig) -> Self {
        Self {
            energy_j: cfg.initial_soc * cfg.capacity_j(),
            blower_disconnected: false,
            accounts: PowerAccounts::default(),
            solar_w: 0.0,
            avionics_w: 0.0,
            blower_w: 0.0,
            current_a: 0.0,
        }
    }

    /// State of charge, [0, 1].
    pub fn soc(&self, cfg: &PowerConfig) -> f64 {
        (self.energy_j / cfg.capacity_j()).clamp(0.0, 1.0)
    }

    /// Terminal voltage, V: open-circuit voltage minus the drop over the series resistance
    /// at the last step's current.
    pub fn voltage_v(&self, cfg: &PowerConfig) -> f64 {
        cfg.open_circuit_voltage_v(self.soc(cfg)) - self.current_a * cfg.battery_resistance_ohm
    }
}

/// Whether the blower has power for the next step.
pub fn blower_powered(battery: &Battery) -> bool {
    !battery.blower_disconnected
}

/// The blower's electrical power, W, for `blown_kg` in `dt_s` against the pressures of
/// `inputs`: compression work over the blower efficiency while inflating; letting air out
/// (the envelope above ambient pushes it) costs nothing.
pub fn blower_power_w(cfg: &PowerConfig, inputs: &PowerInputs) -> f64 {
    if inputs.blown_kg.is_nan()
        || inputs.blown_kg <= 0.0
        || inputs.dt_s.is_nan()
        || inputs.dt_s <= 0.0
    {
        return 0.0;
    }
    let w = compression_work_jkg(
        inputs.ambient_pressure_pa,
        inputs.ambient_temperature_k,
        inputs.internal_pressure_pa,
    );
    inputs.blown_kg / inputs.dt_s * w / cfg.blower_efficiency
}

/// Advances the battery over one step (see the module doc).
pub fn step(cfg: &PowerConfig, battery: &mut Battery, inputs: &PowerInputs) {
    let dt = inputs.dt_s.max(0.0);
    let solar_w = cfg.solar_power_w(
        inputs.direct_flux_wm2,
        inputs.sun_elevation_deg,
        inputs.above_horizon,
    );
    let avionics_w = if inputs.above_horizon {
        cfg.avionics_day_w
    } else {
        cfg.avionics_night_w
    };
    let blower_w = blower_power_w(cfg, inputs);
    let capacity = cfg.capacity_j();
    let (solar, load) = (solar_w * dt, (avionics_w + blower_w) * dt);
    let a = &mut battery.accounts;
    a.solar_j += solar;
    a.avionics_j += avionics_w * dt;
    a.blower_j += blower_w * dt;
    let net_battery_w = if solar >= load {
        a.used_directly_j += load;
        let room = (capacity - battery.energy_j).max(0.0);
        let stored = ((solar - load) * cfg.charge_efficiency).min(room);
        battery.energy_j += stored;
        a.stored_j += stored;
        a.spilled_j += (solar - load) - stored / cfg.charge_efficiency;
        if dt > 0.0 { -stored / dt } else { 0.0 }
    } else {
        a.used_directly_j += solar;
        let want = load - solar;
        let drawn = want.min(battery.energy_j.max(0.0));
        battery.energy_j -= drawn;
        a.drawn_j += drawn;
        a.unserved_j += want - drawn;
        if dt > 0.0 { drawn / dt } else { 0.0 }
    };
    battery.energy_j = battery.energy_j.clamp(0.0, capacity);
    let soc = battery.soc(cfg);
    if soc <= 0.0 {
        battery.blower_disconnected = true;
    } else if battery.blower_disconnected && soc > cfg.blower_reconnect_soc {
        battery.blower_disconnected = false;
    }
    battery.solar_w = solar_w;
    battery.avionics_w = avionics_w;
    battery.blower_w = blower_w;
    battery.current_a = net_battery_w / cfg.open_circuit_voltage_v(soc);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn night(dt_s: f64, blown_kg: f64) -> PowerInputs {
        PowerInputs {
            dt_s,
            blown_kg,
            ambient_pressure_pa: 5_475.0,
            ambient_temperature_k: 216.65,
            internal_pressure_pa: 5_475.0 + 300.0,
            direct_flux_wm2: 0.0,
            sun_elevation_deg: -20.0,
            above_horizon: false,
        }
    }

    #[test]
    fn compression_work_is_the_volume_flow_times_the_pressure_rise_for_small_dp() {
        let (p, t, dp) = (5_475.0, 216.65, 10.0);
        let rho = p / (287.053 * t);
        let w = compression_work_jkg(p, t, p + dp);
        assert!(
            (w - dp / rho).abs() < 1e-3 * dp / rho,
            "{w} vs {}",
            dp / rho
        );
        assert_eq!(compression_work_jkg(p, t, p - 1.0), 0.0);
        assert_eq!(compression_work_jkg(f64::NAN, t, p), 0.0);
    }

    #[test]
    fn the_panels_see_the_sun_by_their_orientation_and_nothing_below_the_horizon() {
        let mut cfg = PowerConfig::default();
        let (area_eff, flux) = (cfg.panel_area_m2 * cfg.panel_efficiency, 1_300.0);
        let v = cfg.solar_power_w(flux, 30.0, true);
        assert!(
            (v - flux * area_eff * 30f64.to_radians().cos() / std::f64::consts::PI).abs() < 1e-9
        );
        cfg.panel_orientation = PanelOrientation::Horizontal;
        assert!((cfg.solar_power_w(flux, 30.0, true) - flux * area_eff * 0.5).abs() < 1e-9);
        cfg.panel_orientation = PanelOrientation::SunTracking;
        assert!((cfg.solar_power_w(flux, 30.0, true) - flux * area_eff).abs() < 1e-9);
        assert_eq!(cfg.solar_power_w(flux, 30.0, false), 0.0);
        assert_eq!(cfg.solar_power_w(f64::NAN, 30.0, true), 0.0);
    }

    /// Energy bookkeeping: charge in minus loads out is the change of the stored energy,
    /// over a day of sun, loads, blower bursts, a full battery (spill) and an empty one
    /// (unserved), to rounding.
    #[test]
    fn charge_in_minus_loads_is_the_change_of_charge() {
        let cfg = PowerConfig {
            battery_capacity_wh: 50.0,
            initial_soc: 0.5,
            ..PowerConfig::default()
        };
        let mut b = Battery::new(&cfg);
        let e0 = b.energy_j;
        let (mut spilled_seen, mut unserved_seen) = (false, false);
        let dt = 0.1;
        for i in 0..864_000 {
            let t = i as f64 * dt;
            let el = 60.0 * (std::f64::consts::TAU * t / 86_400.0).sin();
            let inputs = PowerInputs {
                direct_flux_wm2: 1_330.0,
                sun_elevation_deg: el,
                above_horizon: el > 0.0,
                ..night(dt, if (i / 3000) % 7 == 0 { 0.02 } else { -0.01 })
            };
            step(&cfg, &mut b, &inputs);
            spilled_seen |= b.accounts.spilled_j > 0.0;
            unserved_seen |= b.accounts.unserved_j > 0.0;
        }
        let a = b.accounts;
        assert!(spilled_seen && unserved_seen, "{a:?}");
        let scale = a.solar_j + a.avionics_j + a.blower_j;
        assert!(
            (b.energy_j - e0 - (a.stored_j - a.drawn_j)).abs() < 1e-9 * scale,
            "{a:?}"
        );
        let loads = a.avionics_j + a.blower_j;
        assert!((loads - (a.used_directly_j + a.drawn_j + a.unserved_j)).abs() < 1e-9 * scale);
        let solar = a.used_directly_j + a.stored_j / cfg.charge_efficiency + a.spilled_j;
        assert!((a.solar_j - solar).abs() < 1e-9 * scale);
        assert!(a.blower_j > 0.0);
    }

    #[test]
    fn an_empty_battery_disconnects_the_blower_until_it_is_recharged_past_the_threshold() {
        let cfg = PowerConfig {
            battery_capacity_wh: 1.0,
            initial_soc: 0.01,
            ..PowerConfig::default()
        };
        let mut b = Battery::new(&cfg);
        assert!(blower_powered(&b));
        // Blowing at night empties it: 36 J at 40 W of avionics plus the blower.
        let mut steps = 0;
        while blower_powered(&b) {
            step(&cfg, &mut b, &night(0.1, 0.05));
            steps += 1;
            assert!(steps < 1000);
        }
        assert_eq!(b.energy_j, 0.0);
        // Sun: charging; still off up to the reconnect threshold, then on.
        let day = PowerInputs {
            direct_flux_wm2: 1_330.0,
            sun_elevation_deg: 20.0,
            above_horizon: true,
            ..night(0.1, 0.0)
        };
        while b.soc(&cfg) <= cfg.blower_reconnect_soc {
            assert!(!blower_powered(&b), "soc {}", b.soc(&cfg));
            step(&cfg, &mut b, &day);
        }
        assert!(blower_powered(&b));
    }

    #[test]
    fn voltage_current_follow_the_charge_and_the_load() {
        let cfg = PowerConfig::default();
        let mut b = Battery::new(&cfg);
        assert_eq!(b.voltage_v(&cfg), cfg.battery_voltage_full_v);
        step(&cfg, &mut b, &night(1.0, 0.0));
        // 40 W at ~29.4 V: ~1.36 A out, the terminal a little below open circuit.
        assert!((b.current_a - 40.0 / 29.4).abs() < 0.01, "{}", b.current_a);
        assert!(b.voltage_v(&cfg) < cfg.battery_voltage_full_v);
    }

    #[test]
    fn bad_values_are_refused_by_name() {
        let cfg = PowerConfig {
            panel_efficiency: 1.5,
            ..PowerConfig::default()
        };
        let e = cfg.validate().unwrap_err().to_string();
        assert!(e.contains("power.panel_efficiency"), "{e}");
        let cfg = PowerConfig {
            battery_voltage_full_v: 10.0,
            ..PowerConfig::default()
        };
        assert!(
            cfg.validate()
                .unwrap_err()
                .to_string()
                .contains("battery_voltage_full_v")
        );
    }
}
