//! A simulator: the model, its state, the gusts and the clock. Steps at the configured
//! rate; actuator commands are held between control instants (zero-order hold).
//!
//! A cut-down ([`Simulator::cut`], the flight termination) separates the pod: from then on
//! the pod and the freed balloon are stepped as the point masses of [`crate::descent`], the
//! 8-DOF state stays as it was at the cut, and [`Simulator::outputs`] describes the pod (the
//! sensors and the autopilot are in it): its position, velocity and ambient air; no
//! envelope (pressure difference, volumes, gas masses, flows and the cable read 0; the gas
//! temperature probes, left hanging on the pod, read the ambient temperature). The flight
//! ends when the pod lands ([`Simulator::landing`]).

use nalgebra::Vector3;

use crate::config::Config;
use crate::descent::{CutDown, Landing, PointMass};
use crate::faults::{self, Fault};
use crate::model::{Actuators, Model, Outputs, Phase, State};
use crate::wind::Turbulence;

#[derive(Debug, Clone)]
pub struct Simulator {
    pub model: Model,
    pub state: State,
    pub actuators: Actuators,
    turbulence: Turbulence,
    step_s: f64,
    /// Staged blower faults act on what the blower is made to do ([`crate::faults`]).
    faults: Vec<Fault>,
    cut: Option<CutDown>,
    weather_outside: WeatherOutside,
}

/// How long the vehicle flew outside its weather file's data (where the documented
/// fallback answered: [`crate::weather`]). All zero without a weather file.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct WeatherOutside {
    /// Steps that ended outside the data.
    pub steps: u64,
    /// Sim time of the first of them, s.
    pub first_s: Option<f64>,
}

impl Simulator {
    pub fn new(cfg: &Config) -> Self {
        let model = Model::new(cfg);
        let state = model.initial_state();
        Self {
            turbulence: Turbulence::new(&cfg.wind.turbulence),
            step_s: cfg.step_s(),
            faults: cfg.faults.clone(),
            model,
            state,
            actuators: Actuators::default(),
            cut: None,
            weather_outside: WeatherOutside::default(),
        }
    }

    /// Integration step, s.
    pub fn step_s(&self) -> f64 {
        self.step_s
    }

    pub fn time_s(&self) -> f64 {
        self.state.time_s
    }

    /// Sets the commands held from now on.
    pub fn set_actuators(&mut self, actuators: Actuators) {
        self.actuators = actuators;
    }

    /// Releases the vehicle from the launch hold (nothing after a cut-down).
    pub fn release(&mut self) {
        if self.cut.is_none() {
            self.model.release(&mut self.state);
        }
    }

    /// Cuts the pod away (flight termination): see the module doc. Returns false (and
    /// changes nothing) if it was cut already or the envelope burst.
    pub fn cut(&mut self) -> bool {
        if self.cut.is_some() || self.state.phase == Phase::Burst {
            return false;
        }
        let out = self.outputs();
        let cfg = &self.model.cfg;
        let v_gas = out.helium_volume_m3 + out.ballonet_volume_m3;
        let balloon_mass =
            cfg.envelope.structure_mass_kg + out.helium_mass_kg + out.ballonet_air_kg;
        let sphere_area =
            std::f64::consts::PI * (3.0 * v_gas / (4.0 * std::f64::consts::PI)).cbrt().powi(2);
        let velocity = Vector3::from(out.velocity_ned_mps);
        let held = self.state.phase == Phase::Held;
        let pod = PointMass {
            position_ned_m: Vector3::from(out.pod_ned_m),
            velocity_ned_mps: if held { Vector3::zeros() } else { velocity },
            mass_kg: cfg.pod.mass_kg,
            inertial_mass_kg: cfg.pod.mass_kg,
            drag_area_m2: cfg.pod.descent_drag_area_m2(),
            volume_m3: 0.0,
            reference_pressure_pa: out.ambient.pressure_pa,
            max_volume_m3: 0.0,
        };
        let balloon = PointMass {
            position_ned_m: Vector3::from(out.position_ned_m),
            velocity_ned_mps: velocity,
            mass_kg: balloon_mass,
            inertial_mass_kg: balloon_mass
                + cfg.envelope.virtual_mass_coefficient * out.ambient.density_kgm3 * v_gas,
            drag_area_m2: cfg.envelope.drag_coefficient * sphere_area,
            volume_m3: v_gas,
            reference_pressure_pa: out.ambient.pressure_pa,
            max_volume_m3: cfg.envelope.volume_m3,
        };
        self.cut = Some(CutDown {
            at_s: self.state.time_s,
            pod,
            balloon,
            landing: None,
        });
        self.state.phase = Phase::Descending;
        // A pod cut at (or below) the ground lands at once.
        self.check_touchdown();
        true
    }

    /// The cut-down, once it happened: the pod, the freed balloon, the landing.
    pub fn cut_down(&self) -> Option<&CutDown> {
        self.cut.as_ref()
    }

    /// Where and when the pod landed after a cut-down.
    pub fn landing(&self) -> Option<Landing> {
        self.cut.and_then(|c| c.landing)
    }

    fn check_touchdown(&mut self) {
        let ground = self.model.cfg.launch.ground_altitude_m;
        let (lat0, lon0) = (
            self.model.cfg.launch.latitude_deg,
            self.model.cfg.launch.longitude_deg,
        );
        let time_s = self.state.time_s;
        let Some(c) = &mut self.cut else {
            return;
        };
        if c.landing.is_some() || c.pod.altitude_m() > ground {
            return;
        }
        let p = &mut c.pod;
        let descent_rate_mps = p.velocity_ned_mps.z.max(0.0);
        p.position_ned_m.z = -ground;
        p.velocity_ned_mps = Vector3::zeros();
        let (north_m, east_m) = (p.position_ned_m.x, p.position_ned_m.y);
        let (latitude_deg, longitude_deg) =
            crate::sensors::lat_lon_deg(lat0, lon0, north_m, east_m);
        c.landing = Some(Landing {
            time_s,
            latitude_deg,
            longitude_deg,
            north_m,
            east_m,
            descent_rate_mps,
        });
        self.state.phase = Phase::Landed;
    }

    /// What the blower is made to do now: the held command, unless a staged blower fault
    /// is active.
    pub fn effective_actuators(&self) -> Actuators {
        if self.faults.is_empty() {
            return self.actuators;
        }
        // Field by field: the fault acts on the blower only, whatever else is commanded.
        let mut act = self.actuators;
        act.blower_cmd_kgs =
            faults::blower_command(&self.faults, self.state.time_s, act.blower_cmd_kgs);
        act
    }

    /// Time flown outside the weather file's data so far.
    pub fn weather_outside(&self) -> WeatherOutside {
        self.weather_outside
    }

    /// Counts the step if it ended outside the weather data.
    fn note_weather(&mut self) {
        if self.model.weather().is_none() {
            return;
        }
        let position = match &self.cut {
            Some(c) => c.pod.position_ned_m,
            None => self.state.position_ned_m(),
        };
        if self.model.air_at(self.state.time_s, &position).outside {
            self.weather_outside.steps += 1;
            self.weather_outside
                .first_s
                .get_or_insert(self.state.time_s);
        }
    }

    /// One integration step.
    pub fn step(&mut self) -> Phase {
        let phase = self.step_model();
        self.note_weather();
        phase
    }

    fn step_model(&mut self) -> Phase {
        self.state.gust_ned_mps = self.turbulence.advance(self.step_s);
        if let Some(c) = &mut self.cut {
            let (model, gust, dt) = (&self.model, self.state.gust_ned_mps, self.step_s);
            let t = self.state.time_s;
            let air = |p: &Vector3<f64>| {
                let s = model.air_at(t, p);
                (s.ambient, s.wind_ned_mps + gust)
            };
            if c.landing.is_none() {
                c.pod.step(air, dt);
            }
            c.balloon.step(air, dt);
            self.state.time_s += dt;
            self.check_touchdown();
            return self.state.phase;
        }
        let act = self.effective_actuators();
        self.model.step(&mut self.state, &act, self.step_s)
    }

    /// Steps for `duration_s` (rounded to whole steps). Stops early on a burst.
    pub fn advance(&mut self, duration_s: f64) -> Phase {
        let n = (duration_s / self.step_s).round().max(0.0) as u64;
        let mut phase = self.state.phase;
        for _ in 0..n {
            phase = self.step();
            if phase == Phase::Burst {
                break;
            }
        }
        phase
    }

    pub fn outputs(&self) -> Outputs {
        match &self.cut {
            None => self.model.outputs(&self.state, &self.effective_actuators()),
            Some(c) => self.pod_outputs(c),
        }
    }

    /// What the pod's sensors see after a cut-down (see the module doc).
    fn pod_outputs(&self, c: &CutDown) -> Outputs {
        let mut o = self.model.outputs(&self.state, &Actuators::default());
        let p = &c.pod;
        let h = p.altitude_m();
        let air = self.model.air_at(self.state.time_s, &p.position_ned_m);
        let amb = air.ambient;
        let wind = air.wind_ned_mps + self.state.gust_ned_mps;
        let acc = if c.landing.is_some() {
            Vector3::zeros()
        } else {
            p.acceleration_now(&amb, wind)
        };
        let weight_n = p.mass_kg * amb.gravity_mps2;
        o.time_s = self.state.time_s;
        o.phase = self.state.phase;
        o.altitude_m = h;
        o.position_ned_m = p.position_ned_m.into();
        o.velocity_ned_mps = p.velocity_ned_mps.into();
        o.acceleration_ned_mps2 = acc.into();
        o.attitude_rpy_rad = [0.0; 3];
        o.body_rates_rps = [0.0; 3];
        o.ambient = amb;
        o.wind_ned_mps = wind.into();
        o.internal_pressure_pa = amb.pressure_pa;
        o.dp_pa = 0.0;
        o.helium_volume_m3 = 0.0;
        o.ballonet_volume_m3 = 0.0;
        o.helium_temperature_k = amb.temperature_k;
        o.air_temperature_k = amb.temperature_k;
        o.helium_mass_kg = 0.0;
        o.ballonet_air_kg = 0.0;
        o.blower_flow_kgs = 0.0;
        o.relief_flow_kgs = 0.0;
        o.buoyancy_n = 0.0;
        o.weight_n = weight_n;
        // m a_up = drag_up - weight.
        o.drag_up_n = weight_n - p.mass_kg * acc.z;
        o.net_lift_n = -weight_n;
        o.cable_tension_n = 0.0;
        o.pod_theta_rad = 0.0;
        o.pod_phi_rad = 0.0;
        o.pod_body_m = [0.0; 3];
        o.pod_ned_m = p.position_ned_m.into();
        // Level under its parachute (attitude 0: body = NED): acceleration minus gravity.
        let g = amb.gravity_mps2;
        o.pod_specific_force_frd_mps2 = [acc.x, acc.y, acc.z - g];
        o
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Flies `steps` steps, changing the blower command every 7th; asks for the outputs
    /// before each step when `with_outputs` (as a closed loop does).
    fn fly(cfg: &Config, steps: usize, with_outputs: bool) -> State {
        let mut sim = Simulator::new(cfg);
        sim.release();
        for i in 0..steps {
            if with_outputs {
                let _ = sim.outputs();
            }
            if i % 7 == 0 {
                let cmd = 0.02 * ((i / 7) % 3) as f64 - 0.02;
                sim.set_actuators(Actuators {
                    blower_cmd_kgs: cmd,
                });
            }
            sim.step();
        }
        sim.state
    }

    /// Regression test of the memo that lets a step reuse the evaluation made by
    /// `outputs` (model.rs, `last_outputs_evaluation`): asking for the outputs changes no
    /// bit of the flight, with the command changing between outputs and step, sky updates,
    /// gusts and both thermal models.
    #[test]
    fn outputs_before_a_step_change_no_bit_of_the_flight() {
        let mut gusty = Config::default();
        gusty.wind.turbulence.enabled = true;
        let mut constant_sun = Config::default();
        constant_sun.thermal.model = crate::config::ThermalModel::Constant;
        for cfg in [Config::default(), gusty, constant_sun] {
            let plain = fly(&cfg, 300, false);
            let observed = fly(&cfg, 300, true);
            assert!(plain.time_s > 29.0);
            let bits = |s: &State| s.x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&plain), bits(&observed));
            assert_eq!(plain, observed);
        }
    }
}
