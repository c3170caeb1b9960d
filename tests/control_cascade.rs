//! Closed-loop tests of the cascade controller through the autopilot core (estimator,
//! controller, envelope protection), starting from a neutral full float.
//!
//! The figures are printed (`--nocapture`) and summarised in `docs/control.md`.

use balloon_autopilot::autopilot::{Autopilot, Settings};
use balloon_autopilot::control::ControllerKind;
use balloon_autopilot::control::bound::minimum_time_s;
use balloon_autopilot::estimator::Measurements;
use balloon_autopilot::vehicle::VehicleParams;
use balloon_sim::atmosphere::{Atmosphere, R_AIR_JKGK};
use balloon_sim::config::Config;
use balloon_sim::model::{Actuators, Phase};
use balloon_sim::sensors::SensorModel;
use balloon_sim::sim::Simulator;
use balloon_sim::statics::VehicleMasses;
use proptest::prelude::*;

/// The working range the cascade commands (`CascadeConfig::default`): dp_min and
/// limit - margin.
const DP_MIN_PA: f64 = 30.0;
const DP_MAX_PA: f64 = 450.0;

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
        let masses = VehicleMasses::from_config(&cfg);
        let air = masses.neutral_air_kg(sim.model.atmosphere(), start_m);
        sim.model.place_at(&mut sim.state, start_m, air);
        sim.release();
        let mut params = VehicleParams::from_sim_config(&cfg);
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
            let cmd = self.ap.on_measurements(&Measurements::from(&r));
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
    /// Mean superheats and ballonet air while travelling (before reach).
    mean_he_superheat_k: f64,
    mean_air_superheat_k: f64,
    mean_air_kg: f64,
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
    let travel = &samples[..=reach_idx];
    let n = travel.len() as f64;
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
        mean_he_superheat_k: travel.iter().map(|s| s.he_superheat).sum::<f64>() / n,
        mean_air_superheat_k: travel.iter().map(|s| s.air_superheat).sum::<f64>() / n,
        mean_air_kg: travel.iter().map(|s| s.air_kg).sum::<f64>() / n,
    }
}

/// `bound::minimum_time_s` with the gas superheats: the equilibrium pressure difference of
/// a full neutral envelope rises by `(m_He R_He dT_He + m_air R_air dT_air) / V`, where
/// the air mass is the neutral one at each altitude. Same integration as bound.rs.
fn minimum_time_superheat_s(
    p: &VehicleParams,
    from_m: f64,
    to_m: f64,
    dp_min_pa: f64,
    dp_max_pa: f64,
    superheat_k: impl Fn(f64) -> (f64, f64),
) -> f64 {
    let atm = Atmosphere::standard();
    let m = p.masses();
    let s = p.full_drag_area_m2();
    let n = ((to_m - from_m).abs() / 5.0).ceil().max(1.0) as usize;
    let dh = (to_m - from_m) / n as f64;
    let descending = to_m < from_m;
    let mut t = 0.0;
    for i in 0..n {
        let h = from_m + (i as f64 + 0.5) * dh;
        let a = atm.at(h);
        let k = p.volume_m3 / (R_AIR_JKGK * a.temperature_k);
        let air_kg = m.neutral_air_kg(&atm, h).max(0.0);
        let (he_superheat_k, air_superheat_k) = superheat_k(h);
        let dp_eq = m.equilibrium_dp_pa(&atm, h)
            + (p.helium_mass_kg * p.helium_gas_constant_jkgk * he_superheat_k
                + air_kg * R_AIR_JKGK * air_superheat_k)
                / p.volume_m3;
        let heaviness_kg = if descending {
            (dp_max_pa - dp_eq) * k
        } else {
            (dp_eq - dp_min_pa) * k
        };
        if heaviness_kg <= 0.0 {
            return f64::INFINITY;
        }
        let w_drag = (2.0 * heaviness_kg * a.gravity_mps2
            / (a.density_kgm3 * p.drag_coefficient * s))
            .sqrt();
        let w_blower = p.blower_max_flow_kgs / (k * a.density_kgm3 * a.gravity_mps2);
        t += dh.abs() / w_drag.min(w_blower);
    }
    t
}

/// The bounds of a run, s.
#[derive(Debug, Clone, Copy)]
struct Bounds {
    plain: f64,
    hot_mean: f64,
    hot_local: f64,
    /// Time the run took to cover 90 % of the step, and the bounds for that part.
    t90: f64,
    plain90: f64,
    hot90: f64,
}

/// Superheats (helium, air) by altitude as measured while travelling, 250 m bins.
fn local_superheat(samples: &[Sample], until_s: f64) -> impl Fn(f64) -> (f64, f64) + use<> {
    let t0 = samples[0].t;
    let mut bins: std::collections::BTreeMap<i64, (f64, f64, f64)> = Default::default();
    for s in samples.iter().filter(|s| s.t - t0 <= until_s) {
        let b = bins.entry((s.alt / 250.0).floor() as i64).or_default();
        b.0 += s.he_superheat;
        b.1 += s.air_superheat;
        b.2 += 1.0;
    }
    move |h: f64| {
        let k = (h / 250.0).floor() as i64;
        let nearest = bins
            .iter()
            .min_by_key(|(b, _)| (*b - k).abs())
            .map(|(_, v)| *v)
            .unwrap_or((0.0, 0.0, 1.0));
        (nearest.0 / nearest.2, nearest.1 / nearest.2)
    }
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
    let plain = minimum_time_s(&f.params, start_m, to_m, DP_MIN_PA, DP_MAX_PA);
    let hot = minimum_time_superheat_s(&f.params, start_m, to_m, DP_MIN_PA, DP_MAX_PA, |_| {
        (seg.mean_he_superheat_k, seg.mean_air_superheat_k)
    });
    let local = local_superheat(&f.samples[r1.clone()], seg.reach_s);
    let hot_local =
        minimum_time_superheat_s(&f.params, start_m, to_m, DP_MIN_PA, DP_MAX_PA, &local);
    let h90 = start_m + 0.9 * (to_m - start_m);
    let plain90 = minimum_time_s(&f.params, start_m, h90, DP_MIN_PA, DP_MAX_PA);
    let hot90 = minimum_time_superheat_s(&f.params, start_m, h90, DP_MIN_PA, DP_MAX_PA, &local);
    let max_w = f.samples[r1.clone()]
        .iter()
        .map(|s| s.w.abs())
        .fold(0.0, f64::max);
    let t90 = time_to_fraction(&f.samples[r1.clone()], start_m, 0.9);
    println!(
        "{start_m:.0}->{to_m:.0}: settle {settle:#?}\nstep {seg:#?}\nbound {plain:.0} s, superheat-aware (segment mean) {hot:.0} s, (local) {hot_local:.0} s, 90 % of the step at {t90:.0} s (bound {plain90:.0} s, superheat-aware {hot90:.0} s), max |w| {max_w:.2} m/s",
    );
    (
        f,
        settle,
        seg,
        Bounds {
            plain,
            hot_mean: hot,
            hot_local,
            t90,
            plain90,
            hot90,
        },
    )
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

/// 20 -> 10 km, perfect sensors. Measured: 100 m of the target at 10 919 s, 90 % of the
/// step (11 km) at 7 878 s; bound.rs gives 3 762 s (2 890 s for 90 %); with the measured
/// superheats (~2.6 K on the way down) the equilibrium dp near 10 km (~440 Pa) is within
/// ~10 Pa of the 450 Pa ceiling, so the superheat-aware bound is infinite for the full
/// step (the last kilometre is crept at a few dm/s) and finite for the first 90 %.
#[test]
fn descent_20_to_10_km_perfect_sensors() {
    let mut cfg = Config::default();
    cfg.sensors.enabled = false;
    let (f, settle, seg, b) = step_run(cfg, 20_000.0, 10_000.0, 3_000.0, 16_000.0);
    common_checks(&f, &seg);
    assert!(settle.hold_err_m < 1.0, "20 km hold {}", settle.hold_err_m);
    assert!(seg.hold_err_m < 1.0, "10 km hold {}", seg.hold_err_m);
    // The bound without superheat is far from attainable.
    assert!(b.plain > 3_000.0 && b.plain < 4_500.0, "{}", b.plain);
    assert!(
        seg.reach_s > 2.5 * b.plain,
        "{} vs {}",
        seg.reach_s,
        b.plain
    );
    assert!(
        seg.reach_s > 9_500.0 && seg.reach_s < 12_500.0,
        "{}",
        seg.reach_s
    );
    // With the superheats measured in the run the last metres cannot be bounded.
    assert!(b.hot_mean.is_infinite() && b.hot_local.is_infinite());
    // The ballonet air carried down (mean ~265 kg) is what makes the superheat costly.
    assert!(seg.mean_air_kg > 150.0, "{}", seg.mean_air_kg);
    assert!(b.hot90.is_finite() && b.hot90 > b.plain90, "{b:?}");
    // ... and the first 90 % rides the superheat-aware bound (measured 7 878 vs 7 880 s).
    assert!((b.t90 / b.hot90 - 1.0).abs() < 0.10, "{b:?}");
    assert!(b.t90 > 2.0 * b.plain90, "{b:?}");
}

/// 10 -> 15 km, perfect sensors. Measured: within 50 m at 2 247 s, overshoot 0.7 m,
/// bound.rs 2 814 s, superheat-aware 2 588 s: the run is 13 % *faster* than the bound,
/// because it climbs slack.
#[test]
fn climb_10_to_15_km_perfect_sensors() {
    let mut cfg = Config::default();
    cfg.sensors.enabled = false;
    let (f, settle, seg, b) = step_run(cfg, 10_000.0, 15_000.0, 3_000.0, 12_000.0);
    common_checks(&f, &seg);
    assert!(settle.hold_err_m < 1.0, "10 km hold {}", settle.hold_err_m);
    assert!(seg.hold_err_m < 1.0, "15 km hold {}", seg.hold_err_m);
    assert!(
        seg.reach_s > 1_800.0 && seg.reach_s < 2_700.0,
        "{}",
        seg.reach_s
    );
    // The cascade vents the ballonet to the neutral air of 15 km and climbs slack (dp = 0),
    // faster than the full-regime-only estimate (the test's own superheat-aware helper).
    // `bound::minimum_time_s` allows the slack climb with the ballonet vented at the blower's
    // rate, so it is a true lower bound: the run is above it, ~15 % above (the bound ignores
    // the acceleration at the start and the braking at the end).
    assert!(seg.min_dp_pa < 1.0, "went slack: min dp {}", seg.min_dp_pa);
    assert!(
        seg.reach_s < 0.95 * b.hot_local,
        "{} vs {}",
        seg.reach_s,
        b.hot_local
    );
    assert!(
        seg.reach_s > b.plain,
        "{} vs lower bound {}",
        seg.reach_s,
        b.plain
    );
    assert!(
        seg.reach_s < 1.4 * b.plain,
        "{} vs lower bound {}",
        seg.reach_s,
        b.plain
    );
}

#[test]
fn descent_and_climb_with_default_noise() {
    let (f, settle, seg, _b) = step_run(Config::default(), 20_000.0, 10_000.0, 3_000.0, 16_000.0);
    common_checks(&f, &seg);
    assert!(settle.hold_err_m < 10.0, "20 km hold {}", settle.hold_err_m);
    assert!(seg.hold_err_m < 10.0, "10 km hold {}", seg.hold_err_m);
    assert!(seg.reach_s < 12_500.0, "{}", seg.reach_s);
    let (f, settle, seg, _b) = step_run(Config::default(), 10_000.0, 15_000.0, 3_000.0, 12_000.0);
    common_checks(&f, &seg);
    assert!(settle.hold_err_m < 10.0, "10 km hold {}", settle.hold_err_m);
    assert!(seg.hold_err_m < 10.0, "15 km hold {}", seg.hold_err_m);
    assert!(seg.reach_s < 2_700.0, "{}", seg.reach_s);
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
        let mut cfg = Config::default();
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
