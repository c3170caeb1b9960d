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

use balloon_sim::atmosphere::{Atmosphere, R_AIR_JKGK};

use crate::vehicle::VehicleParams;

/// Lower bound of the time (s) to go from `from_m` to `to_m` with the pressure difference
/// kept in `[dp_min_pa, dp_max_pa]`.
pub fn minimum_time_s(
    params: &VehicleParams,
    from_m: f64,
    to_m: f64,
    dp_min_pa: f64,
    dp_max_pa: f64,
) -> f64 {
    let atm = Atmosphere::standard();
    let m = params.masses();
    let s = params.full_drag_area_m2();
    let n = ((to_m - from_m).abs() / 5.0).ceil().max(1.0) as usize;
    let dh = (to_m - from_m) / n as f64;
    let descending = to_m < from_m;
    let mut t = 0.0;
    for i in 0..n {
        let h = from_m + (i as f64 + 0.5) * dh;
        let a = atm.at(h);
        let k = params.volume_m3 / (R_AIR_JKGK * a.temperature_k);
        let dp_eq = m.equilibrium_dp_pa(&atm, h);
        let heaviness_kg = if descending {
            (dp_max_pa - dp_eq) * k
        } else {
            (dp_eq - dp_min_pa) * k
        };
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
    }
}
