//! The minimum-time bound for an altitude change under the envelope's pressure limits.
//!
//! While full, the balloon's heaviness is set by its pressure difference:
//! `H(dp) = (dp - dp_eq(h)) V / (R_air T)`, so a working range `[dp_min, dp_max]` bounds
//! heaviness to `[-(dp_eq - dp_min) k, (dp_max - dp_eq) k]` with `k = V / (R_air T)`.
//! The fastest steady vertical speed at altitude h is the terminal speed of that bound,
//! `w_drag(h) = sqrt(2 H g / (rho C_D S))`. Holding the pressure difference while moving
//! needs a blower flow `k rho g |w|`, so the blower caps the speed at
//! `w_blower(h) = F_max / (k rho g)`. The time of a change from h0 to h1 is at least
//! `T_min = integral dh / min(w_drag, w_blower)`; the acceleration and braking transients
//! only add to it, so this is a lower bound. See `docs/control.md`.
//!
//! Two refinements make it a bound for the physics as simulated:
//! - **Superheat.** Warm gases raise the equilibrium difference of a full envelope by
//!   `(m_He R_He dT_He + m_air R_air dT_air) / V` (with `m_air` the neutral air at h), which
//!   eats into the heaviness available below `dp_max`.
//! - **Climbs** may let the envelope go slack. The lightness of the gases at ambient
//!   pressure, `rho (V_He + V_air) - m_He - m_air - m_fixed`, bounds the lightness in either
//!   regime, and the drag area is that of the gas volume (at most V). The ballonet air can
//!   only be vented at the blower's rate, from the neutral fill at the start altitude, so the
//!   climb bound is a time-marching integration: at each instant the faster of "all air
//!   still aboard" and "vented at full rate since the start" (the speed is monotonic in the
//!   air mass, so the best feasible air mass is one of the two).

use balloon_sim::atmosphere::{Atmosphere, R_AIR_JKGK};

use crate::vehicle::VehicleParams;

/// Lower bound of the time (s) to go from `from_m` to `to_m` with the pressure difference
/// kept at or below `dp_max_pa` (and, for a full climb, at or above `dp_min_pa`), gases at
/// ambient temperature.
pub fn minimum_time_s(
    params: &VehicleParams,
    from_m: f64,
    to_m: f64,
    dp_min_pa: f64,
    dp_max_pa: f64,
) -> f64 {
    minimum_time_with_superheat_s(params, from_m, to_m, dp_min_pa, dp_max_pa, 0.0, 0.0)
}

/// As [`minimum_time_s`] with helium and ballonet air warmer than ambient by the given
/// superheats (K). Infinite if the superheat leaves no heaviness below `dp_max_pa`.
pub fn minimum_time_with_superheat_s(
    params: &VehicleParams,
    from_m: f64,
    to_m: f64,
    dp_min_pa: f64,
    dp_max_pa: f64,
    superheat_helium_k: f64,
    superheat_air_k: f64,
) -> f64 {
    let atm = Atmosphere::standard();
    let m = params.masses();
    if to_m > from_m {
        return climb_time_s(params, from_m, to_m, superheat_helium_k, superheat_air_k);
    }
    let _ = dp_min_pa; // a descent is bounded by dp_max only
    let s = params.full_drag_area_m2();
    let n = ((to_m - from_m).abs() / 5.0).ceil().max(1.0) as usize;
    let dh = (to_m - from_m) / n as f64;
    let mut t = 0.0;
    for i in 0..n {
        let h = from_m + (i as f64 + 0.5) * dh;
        let a = atm.at(h);
        let k = params.volume_m3 / (R_AIR_JKGK * a.temperature_k);
        let air_kg = m.neutral_air_kg(&atm, h).max(0.0);
        let dp_eq = m.equilibrium_dp_pa(&atm, h)
            + (params.helium_mass_kg * params.helium_gas_constant_jkgk * superheat_helium_k
                + air_kg * R_AIR_JKGK * superheat_air_k)
                / params.volume_m3;
        let heaviness_kg = (dp_max_pa - dp_eq) * k;
        if heaviness_kg <= 0.0 {
            return f64::INFINITY;
        }
        let w_drag = (2.0 * heaviness_kg * a.gravity_mps2
            / (a.density_kgm3 * params.drag_coefficient * s))
            .sqrt();
        let w_blower = params.blower_max_flow_kgs / (k * a.density_kgm3 * a.gravity_mps2);
        t += dh.abs() / w_drag.min(w_blower);
    }
    t
}

/// Time-marching climb bound (module doc), 0.5 s steps of terminal speed.
fn climb_time_s(
    params: &VehicleParams,
    from_m: f64,
    to_m: f64,
    superheat_helium_k: f64,
    superheat_air_k: f64,
) -> f64 {
    let atm = Atmosphere::standard();
    let m = params.masses();
    let air0_kg = m.neutral_air_kg(&atm, from_m).max(0.0);
    let speed = |h: f64, air_kg: f64| {
        let a = atm.at(h);
        let v_he = params.helium_mass_kg
            * params.helium_gas_constant_jkgk
            * (a.temperature_k + superheat_helium_k)
            / a.pressure_pa;
        let v_air = air_kg * R_AIR_JKGK * (a.temperature_k + superheat_air_k) / a.pressure_pa;
        let v_gas = (v_he + v_air).min(params.volume_m3);
        let lightness_kg = a.density_kgm3 * (v_he + v_air)
            - params.helium_mass_kg
            - air_kg
            - params.fixed_mass_kg();
        let r = (3.0 * v_gas / (4.0 * std::f64::consts::PI)).cbrt();
        let area = std::f64::consts::PI * r * r;
        (2.0 * lightness_kg.max(0.0) * a.gravity_mps2
            / (a.density_kgm3 * params.drag_coefficient * area))
            .sqrt()
    };
    let dt = 0.5;
    let (mut h, mut t) = (from_m, 0.0);
    while h < to_m {
        let vented = (air0_kg - params.blower_max_flow_kgs * t).max(0.0);
        let w = speed(h, air0_kg).max(speed(h, vented));
        if w <= 1e-9 && t > 0.0 && vented == 0.0 {
            return f64::INFINITY;
        }
        h += w * dt;
        t += dt;
        if t > 1.0e7 {
            return f64::INFINITY;
        }
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descent_and_climb_bounds_are_finite_and_ordered() {
        let p = VehicleParams::default();
        let down = minimum_time_s(&p, 20_000.0, 10_000.0, 30.0, 450.0);
        let up = minimum_time_s(&p, 10_000.0, 15_000.0, 30.0, 450.0);
        // Descent at ~2-4 m/s over 10 km; climb with less lightness than heaviness.
        assert!(down > 2_000.0 && down < 6_000.0, "{down}");
        assert!(up > 1_500.0 && up < 6_000.0, "{up}");
        // A wider working range can only be faster.
        assert!(minimum_time_s(&p, 20_000.0, 10_000.0, 30.0, 500.0) < down);
        // Superheat costs heaviness on the way down and adds free lift on the way up.
        let hot_down = minimum_time_with_superheat_s(&p, 20_000.0, 11_000.0, 30.0, 450.0, 2.0, 2.0);
        assert!(hot_down > minimum_time_s(&p, 20_000.0, 11_000.0, 30.0, 450.0));
        let hot_up = minimum_time_with_superheat_s(&p, 10_000.0, 15_000.0, 30.0, 450.0, 2.0, 2.0);
        assert!(hot_up < up);
    }
}
