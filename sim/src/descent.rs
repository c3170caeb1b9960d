//! After a flight termination (cut-down): the pod falling under its parachute and the freed
//! balloon, each as a point mass in the air ([`PointMass`]), and the landing ([`Landing`]).
//!
//! Forces on a point mass of mass `m`, buoyant volume `V` and drag area `Cd A`, with the
//! air at its altitude (density `rho`, gravity `g`) moving with the wind `w` (the profile
//! of [`crate::wind`] plus the gust of the step):
//! `m a = -m g z + rho V g z - 0.5 rho Cd A |v - w| (v - w)` (`z` up). RK4 with the wind
//! held over a step, as the 8-DOF model holds it.
//!
//! - **The pod** (where the sensors and the autopilot are): `m` = the pod mass, `V` = 0,
//!   `Cd A` = [`balloon_physics::vehicle::PodConfig::descent_drag_area_m2`] (canopy plus
//!   pod; the canopy is taken as open at the cut: no deployment delay, no opening shock). It
//!   starts at the pod's position and with the balloon's velocity (the pod's swing on its
//!   cable is left out: it is below 1 m/s in the flights this models). It lands when its
//!   altitude reaches the ground elevation; its terminal rate is
//!   `sqrt(2 m g / (rho Cd A))`.
//! - **The freed balloon** (a reduced model: the 8-DOF model with its state at the cut is
//!   not stepped any more): `m` = structure, helium and the ballonet air at the cut, plus
//!   the virtual mass; `V` = the gas volume at the cut, growing isothermally as the
//!   ambient pressure falls (`V p = const`) up to the envelope volume; `Cd A` = the
//!   balloon's drag coefficient on the equivalent-sphere area of `V`. 30 kg lighter, it rises
//!   to a new float and drifts with the wind there. Its thermodynamics, its envelope
//!   pressure (a real one may burst as it rises) and its descent once it loses gas are not
//!   modelled; it is reported for the record only.

use nalgebra::Vector3;
use serde::Serialize;

use crate::atmosphere::AmbientState;

/// A body of air-relative drag, buoyancy and weight only (see the module doc). NED frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointMass {
    pub position_ned_m: Vector3<f64>,
    pub velocity_ned_mps: Vector3<f64>,
    /// Mass that gravity acts on, kg.
    pub mass_kg: f64,
    /// Mass that resists acceleration (mass plus virtual mass), kg.
    pub inertial_mass_kg: f64,
    /// Drag coefficient times area, m^2.
    pub drag_area_m2: f64,
    /// Buoyant volume at `reference_pressure_pa`, m^3 (0 for the pod).
    pub volume_m3: f64,
    /// Pressure at which `volume_m3` holds, Pa.
    pub reference_pressure_pa: f64,
    /// Largest volume (the envelope's), m^3.
    pub max_volume_m3: f64,
}

impl PointMass {
    pub fn altitude_m(&self) -> f64 {
        -self.position_ned_m.z
    }

    /// Buoyant volume at ambient pressure `p_pa`, m^3.
    pub fn volume_at(&self, p_pa: f64) -> f64 {
        if self.volume_m3 <= 0.0 {
            return 0.0;
        }
        (self.volume_m3 * self.reference_pressure_pa / p_pa).min(self.max_volume_m3)
    }

    fn acceleration(&self, a: &AmbientState, v: Vector3<f64>, wind: Vector3<f64>) -> Vector3<f64> {
        let rel = v - wind;
        let drag = -0.5 * a.density_kgm3 * self.drag_area_m2 * rel.norm() * rel;
        let lift_n =
            (a.density_kgm3 * self.volume_at(a.pressure_pa) - self.mass_kg) * a.gravity_mps2;
        // NED: up is -z.
        (drag + Vector3::new(0.0, 0.0, -lift_n)) / self.inertial_mass_kg
    }

    /// One RK4 step of `dt_s` with the air `air_at(position)`: the ambient state and the
    /// wind (NED, m/s) at a world-frame position, asked at each stage's position.
    pub fn step(
        &mut self,
        air_at: impl Fn(&Vector3<f64>) -> (AmbientState, Vector3<f64>),
        dt_s: f64,
    ) {
        let f = |p: Vector3<f64>, v: Vector3<f64>| {
            let (a, wind) = air_at(&p);
            (v, self.acceleration(&a, v, wind))
        };
        let (p0, v0) = (self.position_ned_m, self.velocity_ned_mps);
        let (k1p, k1v) = f(p0, v0);
        let (k2p, k2v) = f(p0 + k1p * (0.5 * dt_s), v0 + k1v * (0.5 * dt_s));
        let (k3p, k3v) = f(p0 + k2p * (0.5 * dt_s), v0 + k2v * (0.5 * dt_s));
        let (k4p, k4v) = f(p0 + k3p * dt_s, v0 + k3v * dt_s);
        self.position_ned_m = p0 + (k1p + k2p * 2.0 + k3p * 2.0 + k4p) * (dt_s / 6.0);
        self.velocity_ned_mps = v0 + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt_s / 6.0);
    }

    /// Acceleration now, NED m/s^2, in the air `ambient` moving with `wind`.
    pub fn acceleration_now(&self, ambient: &AmbientState, wind: Vector3<f64>) -> Vector3<f64> {
        self.acceleration(ambient, self.velocity_ned_mps, wind)
    }
}

/// Where and when the pod touched the ground.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Landing {
    /// Sim time of the touchdown, s.
    pub time_s: f64,
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    /// Position in the world frame (NED about the launch point), m.
    pub north_m: f64,
    pub east_m: f64,
    /// Descent rate at touchdown, m/s.
    pub descent_rate_mps: f64,
}

/// The state after a cut-down.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CutDown {
    /// Sim time of the cut, s.
    pub at_s: f64,
    pub pod: PointMass,
    pub balloon: PointMass,
    pub landing: Option<Landing>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::atmosphere::Atmosphere;

    /// The standard atmosphere with a wind of the altitude.
    fn air(
        atm: &Atmosphere,
        wind: impl Fn(f64) -> Vector3<f64>,
    ) -> impl Fn(&Vector3<f64>) -> (AmbientState, Vector3<f64>) {
        move |p| (atm.at(-p.z), wind(-p.z))
    }

    fn pod(altitude_m: f64) -> PointMass {
        let d = balloon_physics::vehicle::PodConfig::default();
        PointMass {
            position_ned_m: Vector3::new(0.0, 0.0, -altitude_m),
            velocity_ned_mps: Vector3::zeros(),
            mass_kg: d.mass_kg,
            inertial_mass_kg: d.mass_kg,
            drag_area_m2: d.descent_drag_area_m2(),
            volume_m3: 0.0,
            reference_pressure_pa: 1.0,
            max_volume_m3: 0.0,
        }
    }

    /// Falls from `from_m` for 30 s of simulated time at 10 Hz in still air: about 20 drag
    /// time constants even in the thin air of 20 km, so the rate is terminal.
    fn fall(from_m: f64) -> PointMass {
        let atm = Atmosphere::standard();
        let mut p = pod(from_m);
        for _ in 0..300 {
            p.step(air(&atm, |_| Vector3::zeros()), 0.1);
        }
        p
    }

    #[test]
    fn the_parachute_falls_at_its_terminal_rate() {
        let atm = Atmosphere::standard();
        let d = balloon_physics::vehicle::PodConfig::default();
        for from_m in [1_000.0, 10_000.0, 20_000.0] {
            let p = fall(from_m + 300.0);
            let a = atm.at(p.altitude_m());
            let v_t = (2.0 * d.mass_kg * a.gravity_mps2
                / (a.density_kgm3 * d.descent_drag_area_m2()))
            .sqrt();
            let v = p.velocity_ned_mps.z;
            // The rate lags the slowly changing terminal rate by a fraction of a percent.
            assert!(
                (v / v_t - 1.0).abs() < 0.01,
                "at {}: {v} vs {v_t}",
                p.altitude_m()
            );
            assert!(p.velocity_ned_mps.xy().norm() < 1e-9);
        }
        // At sea level the defaults land a 30 kg pod at about 5.5 m/s.
        let a = atm.at(0.0);
        let v0 =
            (2.0 * d.mass_kg * a.gravity_mps2 / (a.density_kgm3 * d.descent_drag_area_m2())).sqrt();
        assert!((5.0..6.0).contains(&v0), "{v0}");
    }

    #[test]
    fn the_pod_drifts_with_the_wind() {
        let atm = Atmosphere::standard();
        let mut p = pod(5_000.0);
        let wind = |h: f64| Vector3::new(4.0, -2.0 + h / 5_000.0, 0.0);
        for _ in 0..600 {
            p.step(air(&atm, wind), 0.1);
        }
        let w = wind(p.altitude_m());
        assert!(
            (p.velocity_ned_mps.xy() - w.xy()).norm() < 0.1,
            "{:?} vs {w:?}",
            p.velocity_ned_mps
        );
        assert!(p.position_ned_m.x > 200.0, "{}", p.position_ned_m.x);
    }

    #[test]
    fn a_freed_balloon_lighter_than_its_air_rises() {
        let atm = Atmosphere::standard();
        let a = atm.at(15_000.0);
        let v = 1_280.0;
        let mut b = PointMass {
            position_ned_m: Vector3::new(0.0, 0.0, -15_000.0),
            velocity_ned_mps: Vector3::zeros(),
            // Neutral with 30 kg more: rises.
            mass_kg: a.density_kgm3 * v - 30.0,
            inertial_mass_kg: a.density_kgm3 * v * 1.5 - 30.0,
            drag_area_m2: 0.5 * 1.209 * v.powf(2.0 / 3.0),
            volume_m3: v,
            reference_pressure_pa: a.pressure_pa,
            max_volume_m3: v,
        };
        for _ in 0..6_000 {
            b.step(air(&atm, |_| Vector3::new(10.0, 0.0, 0.0)), 0.1);
        }
        assert!(b.altitude_m() > 15_500.0, "{}", b.altitude_m());
        assert!((b.velocity_ned_mps.x - 10.0).abs() < 0.5);
    }
}
