//! A simulator: the model, its state, the gusts and the clock. Steps at the configured
//! rate; actuator commands are held between control instants (zero-order hold).

use crate::config::Config;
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

    /// Releases the vehicle from the launch hold.
    pub fn release(&mut self) {
        self.model.release(&mut self.state);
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

    /// One integration step.
    pub fn step(&mut self) -> Phase {
        self.state.gust_ned_mps = self.turbulence.advance(self.step_s);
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
        self.model.outputs(&self.state, &self.effective_actuators())
    }
}
