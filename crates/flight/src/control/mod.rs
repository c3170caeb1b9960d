//! Altitude control: the paper's law, a cascade of our design, and the envelope
//! protection stage that every command passes through last.
//!
//! ## Layout
//! - [`paper`]: Eqs 39-45 of the paper, with its readings and the minimal corrections.
//! - [`cascade`]: altitude -> vertical speed -> heaviness -> ballonet air -> blower flow.
//! - [`protection`]: the last stage; near the envelope limit it holds or deflates.
//! - [`ceiling`]: the working ceiling and protection's margins, from the uncertainty.
//! - [`bound`]: the minimum-time bound for an altitude change under the pressure limit.
//! - [`reach`]: says when the vehicle has stalled short of a target it cannot reach now.
//! - [`sun`]: the gases' warming or cooling rate expected from the sun's elevation.
//!
//! Controllers are plain structs: `step(&mut self, estimate, target, dt) -> command`.
//! No clocks, no I/O.

pub mod bound;
pub mod cascade;
pub mod ceiling;
pub mod paper;
pub mod protection;
pub mod reach;
pub mod sun;

use serde::{Deserialize, Serialize};

use crate::estimator::Estimate;
use crate::vehicle::VehicleParams;

/// Which altitude controller flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// The paper's Eqs 39-45 as written (reading of Eqs 43-44 at the current altitude).
    Paper,
    /// The paper's law with the minimal corrections that make it usable.
    PaperCorrected,
    /// The cascade controller (default).
    Cascade,
}

impl ControllerKind {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "paper" => Some(Self::Paper),
            "paper-corrected" | "paper_corrected" => Some(Self::PaperCorrected),
            "cascade" => Some(Self::Cascade),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::PaperCorrected => "paper-corrected",
            Self::Cascade => "cascade",
        }
    }

    /// Numeric code used for the CTRL_KIND parameter.
    pub fn code(self) -> u8 {
        match self {
            Self::Paper => 0,
            Self::PaperCorrected => 1,
            Self::Cascade => 2,
        }
    }

    pub fn from_code(c: u8) -> Option<Self> {
        match c {
            0 => Some(Self::Paper),
            1 => Some(Self::PaperCorrected),
            2 => Some(Self::Cascade),
            _ => None,
        }
    }
}

/// What a controller asks for, with its reasoning for the logs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct ControlOutput {
    /// Requested blower mass flow, kg/s (+ inflates).
    pub blower_cmd_kgs: f64,
    /// The pressure difference the law is steering to, Pa (NaN if none).
    pub commanded_dp_pa: f64,
    /// The vertical speed the law wants, m/s up (NaN if none).
    pub commanded_vertical_speed_mps: f64,
    /// The heaviness the law wants, kg (NaN if none).
    pub commanded_heaviness_kg: f64,
    /// The ballonet air mass the law wants, kg (NaN if none).
    pub commanded_air_kg: f64,
}

/// Either controller behind one interface.
#[derive(Debug, Clone)]
pub enum Controller {
    Paper(paper::PaperController),
    Cascade(cascade::CascadeController),
}

impl Controller {
    pub fn new(kind: ControllerKind, params: VehicleParams) -> Self {
        match kind {
            ControllerKind::Paper => Self::Paper(paper::PaperController::new(
                params,
                paper::PaperConfig::literal(),
            )),
            ControllerKind::PaperCorrected => Self::Paper(paper::PaperController::new(
                params,
                paper::PaperConfig::corrected(),
            )),
            ControllerKind::Cascade => Self::Cascade(cascade::CascadeController::new(
                params,
                cascade::CascadeConfig::default(),
            )),
        }
    }

    /// One control period.
    pub fn step(&mut self, est: &Estimate, target_altitude_m: f64, dt_s: f64) -> ControlOutput {
        match self {
            Self::Paper(c) => c.step(est, target_altitude_m, dt_s),
            Self::Cascade(c) => c.step(est, target_altitude_m, dt_s),
        }
    }

    /// The gases' heating rate the sun feed-forward predicts for this period, K/s
    /// ([`sun`]); the paper's law does not use it.
    pub fn set_sun_heating_rate_kps(&mut self, rate_kps: f64) {
        if let Self::Cascade(c) = self {
            c.sun_heating_rate_kps = if rate_kps.is_finite() { rate_kps } else { 0.0 };
        }
    }

    pub fn set_params(&mut self, params: VehicleParams) {
        match self {
            Self::Paper(c) => c.params = params,
            Self::Cascade(c) => c.params = params,
        }
    }
}
