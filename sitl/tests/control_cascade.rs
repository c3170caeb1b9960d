//! Closed-loop tests of the cascade controller through the autopilot core (estimator,
//! controller, envelope protection), starting from a neutral full float.
//!
//! The figures are printed (`--nocapture`) and summarised in `docs/control.md`.

use balloon_flight::autopilot::{Autopilot, Settings};
use balloon_flight::control::ControllerKind;
use balloon_flight::control::bound::{self, Step, Superheat};
use balloon_flight::control::cascade::CascadeConfig;
use balloon_flight::vehicle::VehicleParams;
use balloon_sim::config::Config;
use balloon_sim::model::{Actuators, Phase};
use balloon_sim::sensors::SensorModel;
use balloon_sim::sim::Simulator;
use proptest::prelude::*;

/// Today's default vehicle under the paper's constant sun (`thermal.model = "constant"`):
/// the model these controller figures were measured with (docs/control.md); with the
/// radiation balance of the default config see `docs/performance.md` (72 h flights).
fn constant_sun() -> Config {
    let mut cfg = Config::default();
    cfg.thermal.model = balloon_sim::config::ThermalModel::Constant;
    cfg
}

/// The cascade's working ceiling at rest (`CascadeConfig::default`: the limit minus the
/// margin the uncertainty budget sets, ~490 Pa), Pa.
fn working_ceiling_pa(p: &VehicleParams) -> f64 {
    let c = CascadeConfig::default();
    c.ceiling.static_ceiling_pa(p, c.air_time_constant_s)
}

/// One sample (every 0.1 s step) of a run.
#[derive(Debug, Clone, Copy)]
struct Sample {
    t: f64,
    target: f64,
    alt: f64,
    dp: f64,
    cmd: f64,
    he_superheat: f64,
    air_superheat: f64,
    air_kg: f64,
    w: f64,
}

struct Flight {
    sim: Simulator,
    sensors: SensorModel,
    ap: Autopilot,
    params: VehicleParams,
    samples: Vec<Sample>,
    burst: bool,
}

impl Flight {
    /// A neutral full float at `start_m` (gases at ambient temperature), released, with
    /// the autopilot's estimator initialised to that state and holding `start_m`.
    fn at_float(mut cfg: Config, start_m: f64) -> Self {
        cfg.launch.altitude_m = start_m;
        let mut sim = Simulator::new(&cfg);
        let masses = cfg.masses();
        let air = masses.neutral_air_kg(sim.model.atmosphere(), start_m);
        sim.model.place_at(&mut sim.state, start_m, air);
        sim.release();
        let mut params = VehicleParams::from_description(&cfg.vehicle());
        params.home_altitude_m = start_m;
        params.initial_ballonet_air_kg = air;
        let sensors = SensorModel::new(&cfg.sensors, &cfg.launch);
        let mut ap = Autopilot::new(
            params,
            Settings {
                controller: ControllerKind::Cascade,
                ..Settings::default()
            },
        );
        ap.arm(true).expect("arm");
        ap.takeoff(start_m).expect("takeoff");
        Self {
            sim,
            sensors,
            ap,
            params,
            samples: Vec::new(),
            burst: false,
        }
    }

    /// Flies to `target_m` for `duration_s`; returns the index range of its samples.
    fn fly(&mut self, target_m: f64, duration_s: f64) -> std::ops::Range<usize> {
        self.ap.set_target_altitude(target_m).expect("target");
        let first = self.samples.len();
        let t_end = self.sim.time_s() + duration_s;
        while self.sim.time_s() < t_end - 1e-9 && !self.burst {
            let out = self.sim.outputs();
            let r = self.sensors.measure(&out);
            let cmd = self.ap.on_measurements(&balloon_sitl::measurements(&r));
            self.sim.set_actuators(Actuators {
                blower_cmd_kgs: cmd.blower_cmd_kgs,
            });
            let t_amb = out.ambient.temperature_k;
            self.samples.push(Sample {
                t: out.time_s,
                target: target_m,
                alt: out.altitude_m,
                dp: out.dp_pa,
                cmd: cmd.blower_cmd_kgs,
                he_superheat: out.helium_temperature_k - t_amb,
                air_superheat: out.air_temperature_k - t_amb,
                air_kg: out.ballonet_air_kg,
                w: -out.velocity_ned_mps[2],
            });
            if self.sim.step() == Phase::Burst {
                self.burst = true;
            }
        }
        first..self.samples.len()
    }
}

/// What a segment (one target) looked like.
#[derive(Debug, Clone, Copy)]
struct Segment {
    from_m: f64,
    to_m: f64,
    /// First time (s after the step) within 1 % of the step of the target.
    reach_s: f64,
    /// Beyond the target in the direction of travel, m.
    overshoot_m: f64,
    /// Largest |error| over the last `hold_window_s`, m.
    hold_err_m: f64,
    max_dp_pa: f64,
    /// Lowest truth dp (0 = slack envelope), Pa.
    min_dp_pa: f64,
    max_abs_cmd_kgs: f64,
    /// Least ballonet air and lowest altitude over the segment.
    min_air_kg: f64,
    min_alt_m: f64,
}

fn segment(samples: &[Sample], from_m: f64, hold_window_s: f64) -> Segment {
    let to_m = samples[0].target;
    let t0 = samples[0].t;
    let step = to_m - from_m;
    let up = step > 0.0;
    let tol = 0.01 * step.abs();
    let reach_idx = samples
        .iter()
        .position(|s| (s.alt - to_m).abs() < tol)
        .unwrap_or(samples.len() - 1);
    let t_last = samples[samples.len() - 1].t;
    let overshoot_m = samples
        .iter()
        .map(|s| if up { s.alt - to_m } else { to_m - s.alt })
        .fold(0.0, f64::max);
    Segment {
        from_m,
        to_m,
        reach_s: samples[reach_idx].t - t0,
        overshoot_m,
        hold_err_m: samples
            .iter()
            .filter(|s| s.t >= t_last - hold_window_s)
            .map(|s| (s.alt - to_m).abs())
            .fold(0.0, f64::max),
        max_dp_pa: samples.iter().map(|s| s.dp).fold(f64::MIN, f64::max),
        min_dp_pa: samples.iter().map(|s| s.dp).fold(f64::MAX, f64::min),
        max_abs_cmd_kgs: samples.iter().map(|s| s.cmd.abs()).fold(0.0, f64::max),
        min_air_kg: samples.iter().map(|s| s.air_kg).fold(f64::MAX, f64::min),
        min_alt_m: samples.iter().map(|s| s.alt).fold(f64::MAX, f64::min),
    }
}

/// Superheats by time since the first sample (climb bounds), from the samples of a run.
fn superheat_by_time(samples: &[Sample]) -> impl Fn(f64) -> Superheat + use<> {
    let t0 = samples[0].t;
    let table: Vec<(f64, Superheat)> = samples
        .iter()
        .map(|s| (s.t - t0, Superheat::new(s.he_superheat, s.air_superheat)))
        .collect();
    move |t: f64| {
        let i = table.partition_point(|(ts, _)| *ts < t);
        table[i.min(table.len() - 1)].1
    }
}

/// Superheats by altitude (descent bounds): the mean over the samples in each 10 m bin,
/// nearest bin elsewhere.
fn superheat_by_altitude(samples: &[Sample]) -> impl Fn(f64) -> Superheat + use<> {
    let mut bins: std::collections::BTreeMap<i64, (f64, f64, f64)> = Default::default();
    for s in samples {
        let b = bins.entry((s.alt / 10.0).floor() as i64).or_default();
        b.0 += s.he_superheat;
        b.1 += s.air_superheat;
        b.2 += 1.0;
    }
    move |h: f64| {
        let k = (h / 10.0).floor() as i64;
        let below = bins.range(..=k).next_back();
        let above = bins.range(k..).next();
        let (_, v) = match (below, above) {
            (Some(b), Some(a)) => {
                if k - b.0 <= a.0 - k {
                    b
                } else {
                    a
                }
            }
            (Some(b), None) => b,
            (None, Some(a)) => a,
            (None, None) => return Superheat::default(),
        };
        Superheat::new(v.0 / v.2, v.1 / v.2)
    }
}

/// The bounds of a run, s.
#[derive(Debug, Clone, Copy)]
struct Bounds {
    /// Gases at ambient temperature, whole step (reached within 1 %), at the envelope
    /// limit.
    ambient: f64,
    /// With the superheats measured in the run, whole step, at the envelope limit (the
    /// goal's bound: no controller that keeps the truth dp under the limit does better).
    measured: f64,
    /// The same at the working ceiling or, if the run went above it, at the highest dp
    /// the run used (the controller against its own ceiling).
    at_ceiling: f64,
    /// Time the run took to cover 90 % of the step, and the bounds for that part (at the
    /// envelope limit).
    t90: f64,
    ambient90: f64,
    measured90: f64,
}

fn time_to_fraction(samples: &[Sample], from_m: f64, frac: f64) -> f64 {
    let to_m = samples[0].target;
    let goal = from_m + frac * (to_m - from_m);
    let up = to_m > from_m;
    samples
        .iter()
        .find(|s| if up { s.alt >= goal } else { s.alt <= goal })
        .map_or(f64::INFINITY, |s| s.t - samples[0].t)
}

/// The bounds of a step flown in `samples` (the superheats measured there).
fn bounds(p: &VehicleParams, samples: &[Sample], from_m: f64, seg: &Segment) -> Bounds {
    let to_m = seg.to_m;
    // The limit of each bound: the working ceiling or, if the run went above it while
    // travelling, the highest dp it used (so that the run is one of the trajectories the
    // bound covers).
    let t90 = time_to_fraction(samples, from_m, 0.9);
    let dp_used = |until_s: f64| {
        samples
            .iter()
            .take_while(|s| s.t - samples[0].t <= until_s)
            .map(|s| s.dp)
            .fold(working_ceiling_pa(p), f64::max)
    };
    let step = Step::one_percent(from_m, to_m, p.dp_limit_pa);
    let h90 = from_m + 0.9 * (to_m - from_m);
    // The 90 % part: reached at h90 exactly, the same overshoot allowance as the step.
    let step90 = Step {
        to_m: h90,
        tolerance_m: 0.0,
        ..step
    };
    let used = Step {
        dp_max_pa: dp_used(seg.reach_s),
        ..step
    };
    let (measured, measured90, at_ceiling) = if to_m < from_m {
        let s = superheat_by_altitude(samples);
        (
            bound::descent_time_s(p, &step, &s),
            bound::descent_time_s(p, &step90, &s),
            bound::descent_time_s(p, &used, &s),
        )
    } else {
        let s = superheat_by_time(samples);
        (
            bound::climb_time_s(p, &step, &s),
            bound::climb_time_s(p, &step90, &s),
            bound::climb_time_s(p, &used, &s),
        )
    };
    Bounds {
        ambient: bound::minimum_time_s(p, &step),
        measured,
        at_ceiling,
        t90,
        ambient90: bound::minimum_time_s(p, &step90),
        measured90,
    }
}

/// Settle at `start_m` for `settle_s`, step to `to_m` and fly `duration_s`.
fn step_run(
    cfg: Config,
    start_m: f64,
    to_m: f64,
    settle_s: f64,
    duration_s: f64,
) -> (Flight, Segment, Segment, Bounds) {
    let mut f = Flight::at_float(cfg, start_m);
    let r0 = f.fly(start_m, settle_s);
    let settle = segment(&f.samples[r0], start_m, 1_000.0);
    let r1 = f.fly(to_m, duration_s);
    let seg = segment(&f.samples[r1.clone()], start_m, 1_000.0);
    let b = bounds(&f.params, &f.samples[r1.clone()], start_m, &seg);
    let max_w = f.samples[r1.clone()]
        .iter()
        .map(|s| s.w.abs())
        .fold(0.0, f64::max);
    let ss = &f.samples[r1.clone()];
    let within_50_s = ss
        .iter()
        .find(|s| (s.alt - to_m).abs() < 50.0)
        .map_or(f64::NAN, |s| s.t - ss[0].t);
    println!(
        "{start_m:.0}->{to_m:.0}: within 50 m at {within_50_s:.0} s\nsettle {settle:#?}\nstep {seg:#?}\nbounds {b:#?}\nrun / bound at the limit {:.3} (90 %: {:.3}), run / bound at the ceiling {:.3}, max |w| {max_w:.2} m/s",
        seg.reach_s / b.measured,
        b.t90 / b.measured90,
        seg.reach_s / b.at_ceiling,
    );
    (f, settle, seg, b)
}

/// Checks shared by every step run: no burst, overshoot < 1 % of the step, truth dp
/// never above the 500 Pa limit, blower command never beyond its limit.
fn common_checks(f: &Flight, seg: &Segment) {
    assert!(!f.burst);
    let step = (seg.to_m - seg.from_m).abs();
    assert!(
        seg.overshoot_m < 0.01 * step,
        "overshoot {}",
        seg.overshoot_m
    );
    assert!(
        seg.max_dp_pa <= f.params.dp_limit_pa,
        "dp {}",
        seg.max_dp_pa
    );
    assert!(
        seg.max_abs_cmd_kgs <= f.params.blower_max_flow_kgs + 1e-12,
        "{}",
        seg.max_abs_cmd_kgs
    );
}

/// The bound ordering: the run is one of the trajectories both bounds cover (its truth dp
/// stayed under the limit, and under the dp the ceiling bound is computed at), and a
/// higher ceiling can only be faster.
fn ordering_checks(seg: &Segment, b: &Bounds) {
    assert!(b.measured.is_finite() && b.measured90.is_finite(), "{b:?}");
    assert!(seg.reach_s >= b.at_ceiling, "{seg:?} {b:?}");
    assert!(b.at_ceiling >= b.measured, "{b:?}");
    assert!(seg.reach_s >= b.measured, "{seg:?} {b:?}");
    assert!(b.t90 >= b.measured90, "{b:?}");
}

/// 20 -> 10 km, perfect sensors (figures in docs/control.md).
#[test]
fn descent_20_to_10_km_perfect_sensors() {
    let mut cfg = constant_sun();
    cfg.sensors.enabled = false;
    let (f, settle, seg, b) = step_run(cfg, 20_000.0, 10_000.0, 3_000.0, 16_000.0);
    common_checks(&f, &seg);
    assert!(settle.hold_err_m < 1.0, "20 km hold {}", settle.hold_err_m);
    assert!(seg.hold_err_m < 1.0, "10 km hold {}", seg.hold_err_m);
    // In sunlight the bound with the gases at ambient temperature is far from attainable:
    // ~2 K of superheat on ~300-420 kg of ballonet air costs much of the heaviness.
    assert!(seg.reach_s > 1.5 * b.ambient, "{seg:?} {b:?}");
    assert!(b.t90 > 1.5 * b.ambient90, "{b:?}");
    // The bound at the 500 Pa limit with the measured superheats is a lower bound for the
    // run and the run is within 10 % of it, over the whole step and over its first 90 %.
    ordering_checks(&seg, &b);
    assert!(seg.reach_s <= 1.10 * b.measured, "{seg:?} {b:?}");
    assert!(b.t90 <= 1.10 * b.measured90, "{b:?}");
}

/// 10 -> 15 km, perfect sensors (figures in docs/control.md).
#[test]
fn climb_10_to_15_km_perfect_sensors() {
    let mut cfg = constant_sun();
    cfg.sensors.enabled = false;
    let (f, settle, seg, b) = step_run(cfg, 10_000.0, 15_000.0, 3_000.0, 12_000.0);
    common_checks(&f, &seg);
    assert!(settle.hold_err_m < 1.0, "10 km hold {}", settle.hold_err_m);
    assert!(seg.hold_err_m < 1.0, "15 km hold {}", seg.hold_err_m);
    // The cascade climbs slack (dp = 0) with the ballonet emptied, then refilled.
    assert!(seg.min_dp_pa < 1.0, "went slack: min dp {}", seg.min_dp_pa);
    assert!(seg.min_air_kg < 1.0, "emptied: min air {}", seg.min_air_kg);
    // The bound's surrogates hold for trajectories that stay above the start minus this.
    assert!(seg.min_alt_m > 10_000.0 - bound::CLIMB_DIP_ALLOWANCE_M);
    ordering_checks(&seg, &b);
    assert!(seg.reach_s <= 1.10 * b.measured, "{seg:?} {b:?}");
    assert!(b.t90 <= 1.10 * b.measured90, "{b:?}");
}

/// Without sun the gases are at most ~1 K from ambient (they cool on the way up and warm
/// on the way down by compression) and the heaviness margin at 10 km is ample: both steps
/// within 10 % of the bound at the limit (measured: climb 2 292 s vs 2 194 s, descent
/// 4 334 s vs 4 231 s).
#[test]
fn steps_without_sun_within_10_percent_of_the_bound() {
    let mut cfg = constant_sun();
    cfg.sensors.enabled = false;
    cfg.thermal.solar_flux_wm2 = 0.0;
    for (from, to) in [(10_000.0, 15_000.0), (20_000.0, 10_000.0)] {
        let (f, settle, seg, b) = step_run(cfg.clone(), from, to, 3_000.0, 12_000.0);
        common_checks(&f, &seg);
        assert!(
            settle.hold_err_m < 1.0 && seg.hold_err_m < 1.0,
            "{settle:?} {seg:?}"
        );
        assert!(seg.min_alt_m > from.min(to) - bound::CLIMB_DIP_ALLOWANCE_M);
        ordering_checks(&seg, &b);
        assert!(seg.reach_s <= 1.10 * b.measured, "{seg:?} {b:?}");
    }
}

/// The same steps with the default sensor noise: holds within 10 m, the descent within
/// 15 % of the bound at the 500 Pa limit (the goal's allowance for noise) and the climb
/// within 10 %. Measured: descent 7 283 s vs 6 741 s (+8.0 %, the same as with perfect
/// sensors: the ceiling's margin is the same whatever the sensors do), climb 1 944 s vs
/// 1 873 s. (With the old 450 Pa ceiling the noisy descent was +10.1 % against a bound
/// computed at its own 455 Pa peak.)
#[test]
fn descent_and_climb_with_default_noise() {
    let (f, settle, seg, b) = step_run(constant_sun(), 20_000.0, 10_000.0, 3_000.0, 16_000.0);
    common_checks(&f, &seg);
    assert!(settle.hold_err_m < 10.0, "20 km hold {}", settle.hold_err_m);
    assert!(seg.hold_err_m < 10.0, "10 km hold {}", seg.hold_err_m);
    ordering_checks(&seg, &b);
    assert!(seg.reach_s <= 1.15 * b.measured, "{seg:?} {b:?}");
    assert!(b.t90 <= 1.15 * b.measured90, "{b:?}");
    let (f, settle, seg, b) = step_run(constant_sun(), 10_000.0, 15_000.0, 3_000.0, 12_000.0);
    common_checks(&f, &seg);
    assert!(settle.hold_err_m < 10.0, "10 km hold {}", settle.hold_err_m);
    assert!(seg.hold_err_m < 10.0, "15 km hold {}", seg.hold_err_m);
    assert!(seg.min_alt_m > 10_000.0 - bound::CLIMB_DIP_ALLOWANCE_M);
    ordering_checks(&seg, &b);
    assert!(seg.reach_s <= 1.10 * b.measured, "{seg:?} {b:?}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 6, ..ProptestConfig::default() })]
    #[test]
    fn random_setpoints_never_overpressure(
        seed in 1u64..1_000_000,
        absorptivity_scale in 0.7f64..1.3,
        wind_scale in 0.0f64..1.5,
        start in 12_000.0f64..20_000.0,
        targets in proptest::collection::vec(12_000.0f64..20_000.0, 2..=3),
    ) {
        let mut cfg = constant_sun();
        cfg.wind.turbulence.enabled = true;
        cfg.wind.turbulence.seed = seed;
        cfg.sensors.seed = seed;
        cfg.thermal.absorptivity *= absorptivity_scale;
        for row in &mut cfg.wind.profile {
            row[1] *= wind_scale;
            row[2] *= wind_scale;
        }
        let limit = cfg.envelope.design_dp_limit_pa;
        let mut f = Flight::at_float(cfg, start);
        f.fly(start, 1_000.0);
        for &t in &targets {
            f.fly(t, 2_500.0);
        }
        let max_dp = f.samples.iter().map(|s| s.dp).fold(f64::MIN, f64::max);
        println!("seed {seed} abs x{absorptivity_scale:.2} wind x{wind_scale:.2} {start:.0} {targets:?}: max dp {max_dp:.1}");
        prop_assert!(!f.burst);
        prop_assert!(max_dp <= limit, "max dp {max_dp}");
    }
}
