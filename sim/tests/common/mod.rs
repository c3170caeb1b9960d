//! Helpers shared by the integration tests of `balloon-sim`: configurations, runs and the
//! signal analysis (zero crossings, spectral peaks) the verification tests measure with.
#![allow(dead_code)] // each test crate uses a different subset

use balloon_sim::config::{Config, Fidelity, ThermalModel};
use balloon_sim::model::{Actuators, Model, Outputs, State};

/// The paper's Table 1 ballonet air, kg (also the default fill).
pub const TABLE1_AIR_KG: f64 = 5.546;

/// No wind at any altitude.
pub fn calm(cfg: &mut Config) {
    cfg.wind.profile = vec![[0.0, 0.0, 0.0]];
    cfg.wind.turbulence.enabled = false;
}

/// The built-in defaults with the paper's constant thermal model (Eq 23) instead of the
/// radiation balance: the model the verification of sections 3-13 of docs/model.md is about.
pub fn constant_sun_defaults() -> Config {
    let mut cfg = Config::default();
    cfg.thermal.model = ThermalModel::Constant;
    cfg
}

/// No heat transfer at all: no sun, no film, no helium <-> air exchange (constant model).
pub fn no_heat(cfg: &mut Config) {
    cfg.thermal.model = ThermalModel::Constant;
    cfg.thermal.solar_flux_wm2 = 0.0;
    cfg.thermal.absorptivity = 0.0;
    cfg.thermal.external_coefficient_wm2k = 0.0;
    cfg.thermal.internal_coefficient_wm2k = 0.0;
}

pub fn with_fidelity(mut cfg: Config, fidelity: Fidelity) -> Config {
    cfg.integration.fidelity = fidelity;
    cfg
}

/// Altitude (m) where a full envelope holding `air_kg` is neutral, for this config.
pub fn float_altitude_m(cfg: &Config, air_kg: f64) -> f64 {
    cfg.masses().float_altitude_m(&cfg.atmosphere, air_kg)
}

/// The vehicle released at its float altitude with `air_kg` of ballonet air, gases at
/// ambient temperature, pod hanging.
pub fn released_at_float(model: &Model, air_kg: f64) -> State {
    let mut s = model.initial_state();
    model.place_at(&mut s, float_altitude_m(&model.cfg, air_kg), air_kg);
    model.release(&mut s);
    s
}

/// Steps `n` times with commands from `cmd(t)`, calling `each(state, outputs)` after every
/// step (outputs with the command of the step just taken).
pub fn run(
    model: &Model,
    state: &mut State,
    n: usize,
    mut cmd: impl FnMut(f64) -> f64,
    mut each: impl FnMut(&State, &Outputs),
) {
    let dt = model.cfg.step_s();
    for _ in 0..n {
        let act = Actuators {
            blower_cmd_kgs: cmd(state.time_s),
        };
        model.step(state, &act, dt);
        let out = model.outputs(state, &act);
        each(state, &out);
    }
}

/// Times (s) of the upward zero crossings of a sampled signal, linearly interpolated.
pub fn upward_zero_crossings(t: &[f64], y: &[f64]) -> Vec<f64> {
    let mut out = Vec::new();
    for i in 1..y.len() {
        if y[i - 1] < 0.0 && y[i] >= 0.0 {
            let f = -y[i - 1] / (y[i] - y[i - 1]);
            out.push(t[i - 1] + f * (t[i] - t[i - 1]));
        }
    }
    out
}

/// Mean period (s) between the first and last upward zero crossings.
pub fn zero_crossing_period_s(t: &[f64], y: &[f64]) -> f64 {
    let c = upward_zero_crossings(t, y);
    assert!(c.len() >= 3, "too few zero crossings: {}", c.len());
    (c[c.len() - 1] - c[0]) / (c.len() - 1) as f64
}

/// Magnitude of the Hann-windowed discrete-time Fourier transform at `f_hz`.
fn dtft_magnitude(y: &[f64], dt: f64, f_hz: f64) -> f64 {
    let n = y.len() as f64;
    let w = 2.0 * std::f64::consts::PI * f_hz * dt;
    let (mut re, mut im) = (0.0, 0.0);
    for (k, v) in y.iter().enumerate() {
        let hann = 0.5 - 0.5 * (2.0 * std::f64::consts::PI * k as f64 / (n - 1.0)).cos();
        let (s, c) = (w * k as f64).sin_cos();
        re += hann * v * c;
        im -= hann * v * s;
    }
    (re * re + im * im).sqrt()
}

/// Spectral peaks of a uniformly sampled signal between `f_lo` and `f_hi` (Hz): local
/// maxima of the windowed spectrum, refined to 1e-6 Hz, as (frequency Hz, magnitude),
/// largest first. Peaks below `min_rel` of the largest are dropped.
pub fn spectral_peaks(y: &[f64], dt: f64, f_lo: f64, f_hi: f64, min_rel: f64) -> Vec<(f64, f64)> {
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    let y: Vec<f64> = y.iter().map(|v| v - mean).collect();
    let df = 2e-4;
    let n = ((f_hi - f_lo) / df) as usize;
    let mags: Vec<f64> = (0..=n)
        .map(|i| dtft_magnitude(&y, dt, f_lo + i as f64 * df))
        .collect();
    let mut peaks = Vec::new();
    for i in 1..n {
        if mags[i] > mags[i - 1] && mags[i] >= mags[i + 1] {
            // Refine by golden-section search on the bracket.
            let (mut a, mut b) = (f_lo + (i - 1) as f64 * df, f_lo + (i + 1) as f64 * df);
            let g = 0.5 * (5f64.sqrt() - 1.0);
            while b - a > 1e-6 {
                let c = b - g * (b - a);
                let d = a + g * (b - a);
                if dtft_magnitude(&y, dt, c) > dtft_magnitude(&y, dt, d) {
                    b = d;
                } else {
                    a = c;
                }
            }
            let f = 0.5 * (a + b);
            peaks.push((f, dtft_magnitude(&y, dt, f)));
        }
    }
    peaks.sort_by(|p, q| q.1.total_cmp(&p.1));
    let top = peaks.first().map_or(0.0, |p| p.1);
    // Drop the window's side lobes: anything within 4 bins of a larger peak.
    let bin = 1.0 / (y.len() as f64 * dt);
    let mut kept: Vec<(f64, f64)> = Vec::new();
    for p in peaks {
        if p.1 >= min_rel * top && kept.iter().all(|k| (k.0 - p.0).abs() > 4.0 * bin) {
            kept.push(p);
        }
    }
    kept
}

/// Trapezoid integral of sampled `y` over sampled `t`.
pub fn trapezoid(t: &[f64], y: &[f64]) -> f64 {
    (1..t.len())
        .map(|i| 0.5 * (y[i] + y[i - 1]) * (t[i] - t[i - 1]))
        .sum()
}
