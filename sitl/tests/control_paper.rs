//! Characterisation of the paper's law (Eqs 39-45) in the three variants the code offers,
//! in a closed loop with perfect sensors and the envelope protection stage in the loop as
//! in the autopilot (control every 1 s, protection at every 0.1 s sample).
//!
//! The figures are printed (`--nocapture`) and summarised in `docs/control.md`.

use balloon_flight::control::paper::{PaperConfig, PaperController, Reading};
use balloon_flight::control::protection::{EnvelopeProtection, ProtectionAction};
use balloon_flight::estimator::Estimator;
use balloon_flight::vehicle::VehicleParams;
use balloon_sim::atmosphere::R_AIR_JKGK;
use balloon_sim::config::Config;
use balloon_sim::model::{Actuators, Phase};
use balloon_sim::sensors::SensorModel;
use balloon_sim::sim::Simulator;

/// Today's default vehicle under the paper's constant sun (`thermal.model = "constant"`):
/// the model these controller figures were measured with (docs/control.md); with the
/// radiation balance of the default config see `docs/performance.md` (72 h flights).
fn constant_sun() -> balloon_sim::config::Config {
    let mut cfg = balloon_sim::config::Config::default();
    cfg.thermal.model = balloon_sim::config::ThermalModel::Constant;
    cfg
}

/// What one run of the paper's law did.
#[derive(Debug, Clone, Default)]
struct Stats {
    /// First time (s after the step) within 50 m of the target.
    reached_s: Option<f64>,
    final_alt_m: f64,
    min_alt_m: f64,
    max_alt_m: f64,
    /// Largest commanded pressure difference (what the law asked for), Pa.
    max_dp_cmd_pa: f64,
    min_dp_cmd_pa: f64,
    /// Largest pressure difference the commanded air mass (Eq 44) would make in the
    /// envelope at the current altitude and gas temperatures, Pa.
    max_implied_dp_pa: f64,
    /// Largest truth pressure difference, Pa.
    max_dp_pa: f64,
    /// Samples (0.1 s) by protection action: none, clamped, hold, deflate, empty, invalid.
    protection: [u64; 7],
    samples: u64,
    /// Control periods and sign changes of the controller's blower command.
    periods: u64,
    sign_changes: u64,
    /// Control periods at the blower limit (either sign).
    at_limit: u64,
    burst: bool,
}

fn code(a: ProtectionAction) -> usize {
    match a {
        ProtectionAction::None => 0,
        ProtectionAction::Clamped => 1,
        ProtectionAction::Hold => 2,
        ProtectionAction::Deflate => 3,
        ProtectionAction::Empty => 4,
        ProtectionAction::Invalid => 5,
        ProtectionAction::LowBattery => 6,
    }
}

/// Flies the paper's law from a neutral full float at `start_m` (settled open loop for
/// `settle_s` with the blower off, so that the gases reach their sunlit superheat) to
/// `target_m` for `duration_s`.
fn fly(pc: PaperConfig, start_m: f64, target_m: f64, settle_s: f64, duration_s: f64) -> Stats {
    let mut cfg = constant_sun();
    cfg.sensors.enabled = false;
    fly_cfg(cfg, pc, start_m, target_m, settle_s, duration_s)
}

fn fly_cfg(
    cfg: Config,
    pc: PaperConfig,
    start_m: f64,
    target_m: f64,
    settle_s: f64,
    duration_s: f64,
) -> Stats {
    let mut sim = Simulator::new(&cfg);
    let masses = cfg.masses();
    let air = masses.neutral_air_kg(sim.model.atmosphere(), start_m);
    sim.model.place_at(&mut sim.state, start_m, air);
    sim.release();
    let mut params = VehicleParams::from_description(&cfg.vehicle());
    params.home_altitude_m = start_m;
    params.initial_ballonet_air_kg = air;
    let mut sensors = SensorModel::new(&cfg.sensors, &cfg.launch);
    let mut est = Estimator::new(params);
    let mut ctl = PaperController::new(params, pc);
    let mut prot = EnvelopeProtection::new(params.dp_limit_pa, params.blower_max_flow_kgs);
    prot.blower_time_constant_s = params.blower_time_constant_s;

    let mut s = Stats {
        min_alt_m: f64::INFINITY,
        max_alt_m: f64::NEG_INFINITY,
        max_dp_cmd_pa: f64::NEG_INFINITY,
        min_dp_cmd_pa: f64::INFINITY,
        max_implied_dp_pa: f64::NEG_INFINITY,
        max_dp_pa: f64::NEG_INFINITY,
        ..Stats::default()
    };
    let mut raw = 0.0;
    let mut last_ctl: Option<f64> = None;
    let mut last_sample: Option<f64> = None;
    let mut last_sign = 0.0f64;
    let t_end = settle_s + duration_s;
    loop {
        let out = sim.outputs();
        let r = sensors.measure(&out);
        let m = balloon_sitl::measurements(&r);
        let Some(e) = est.update(&m) else {
            panic!("estimator refused perfect readings")
        };
        let t = out.time_s;
        let active = t >= settle_s;
        let sample_dt = last_sample.map_or(0.0, |l| t - l);
        last_sample = Some(t);
        if active && last_ctl.is_none_or(|l| t - l >= 1.0 - 1e-9) {
            let dt = last_ctl.map_or(1.0, |l| t - l);
            last_ctl = Some(t);
            let o = ctl.step(&e, target_m, dt);
            raw = o.blower_cmd_kgs;
            s.periods += 1;
            if o.commanded_dp_pa.is_finite() {
                s.max_dp_cmd_pa = s.max_dp_cmd_pa.max(o.commanded_dp_pa);
                s.min_dp_cmd_pa = s.min_dp_cmd_pa.min(o.commanded_dp_pa);
            }
            if o.commanded_air_kg.is_finite() {
                let p_in = (params.helium_mass_kg
                    * params.helium_gas_constant_jkgk
                    * e.helium_temperature_k
                    + o.commanded_air_kg * R_AIR_JKGK * e.air_temperature_k)
                    / params.volume_m3;
                s.max_implied_dp_pa = s.max_implied_dp_pa.max(p_in - e.ambient_pressure_pa);
            }
            let sign = if raw.abs() < 1e-9 { 0.0 } else { raw.signum() };
            if sign != 0.0 && last_sign != 0.0 && sign != last_sign {
                s.sign_changes += 1;
            }
            if sign != 0.0 {
                last_sign = sign;
            }
            if raw.abs() >= params.blower_max_flow_kgs - 1e-9 {
                s.at_limit += 1;
            }
        }
        let dp_per_kg = R_AIR_JKGK * e.air_temperature_k / params.volume_m3;
        let (cmd, action) = prot.apply(
            if active { raw } else { 0.0 },
            e.dp_pa,
            e.ballonet_air_kg,
            m.blower_flow_kgs,
            dp_per_kg,
            -e.ambient_density_kgm3
                * balloon_physics::atmosphere::Atmosphere::gravity_mps2(e.altitude_m)
                * e.vertical_speed_mps,
            sample_dt,
        );
        sim.set_actuators(Actuators {
            blower_cmd_kgs: cmd,
        });
        if active {
            s.samples += 1;
            s.protection[code(action)] += 1;
            s.max_dp_pa = s.max_dp_pa.max(out.dp_pa);
            s.min_alt_m = s.min_alt_m.min(out.altitude_m);
            s.max_alt_m = s.max_alt_m.max(out.altitude_m);
            if s.reached_s.is_none() && (out.altitude_m - target_m).abs() < 50.0 {
                s.reached_s = Some(t - settle_s);
            }
        }
        s.final_alt_m = out.altitude_m;
        if t >= t_end {
            break;
        }
        if sim.step() == Phase::Burst {
            s.burst = true;
            break;
        }
    }
    println!(
        "{:?} reading={:?} sun={} {start_m:.0}->{target_m:.0}: {s:#?}",
        if pc.measured_dp {
            "corrected"
        } else {
            "literal"
        },
        pc.reading,
        cfg.thermal.solar_flux_wm2
    );
    s
}

fn literal_target() -> PaperConfig {
    PaperConfig {
        reading: Reading::Target,
        ..PaperConfig::literal()
    }
}

const SETTLE_S: f64 = 3_000.0;

/// Whether protection never acted.
fn untouched(s: &Stats) -> bool {
    s.protection[0] == s.samples
}

/// Literal law, Eqs 43-44 at the current altitude, 20 -> 10 km. Measured (8000 s): 1380
/// sign changes of the blower command in 8000 periods, 2209 periods at a blower limit,
/// only 4.8 km of descent (15.24 km at the end), commanded dp 123-273 Pa, truth dp at
/// most 337 Pa; protection never acted.
#[test]
fn literal_current_reading_chatters_and_barely_leaves_the_float() {
    let s = fly(
        PaperConfig::literal(),
        20_000.0,
        10_000.0,
        SETTLE_S,
        8_000.0,
    );
    assert!(!s.burst);
    assert!(s.sign_changes > 500, "chatter: {}", s.sign_changes);
    assert!(
        s.at_limit > 1_000,
        "periods at a blower limit: {}",
        s.at_limit
    );
    assert!(s.reached_s.is_none());
    assert!(
        s.final_alt_m > 14_000.0 && s.final_alt_m < 17_000.0,
        "{}",
        s.final_alt_m
    );
    assert!(s.max_dp_cmd_pa < 350.0, "{}", s.max_dp_cmd_pa);
    assert!(s.max_dp_pa < 400.0, "{}", s.max_dp_pa);
    assert!(untouched(&s), "{:?}", s.protection);
}

/// Literal law, Eqs 43-44 at the target altitude, 20 -> 10 km. The commanded dp of
/// Eq 42 looks harmless (<= 215 Pa), but the air mass of Eq 44 read at 10 km would make
/// ~20.6 kPa in the envelope at the current altitude: the blower inflates at its limit
/// in (nearly) every period and protection overrides it (holds or deflates) in ~50 % of
/// the samples. The descent is protection-limited: with protection's thresholds at 497 Pa
/// (set by the sensor's uncertainty, `control::ceiling`) it reaches 10 km (at ~7220 s;
/// with the old fixed 470 Pa hold it stalled at 10.41 km), and the truth dp stays under
/// the limit (max ~497 Pa) although the law never stops asking for air.
#[test]
fn literal_target_reading_asks_for_far_more_than_the_envelope_limit() {
    let s = fly(literal_target(), 20_000.0, 10_000.0, SETTLE_S, 8_000.0);
    assert!(!s.burst);
    assert!(s.max_implied_dp_pa > 5_000.0, "{}", s.max_implied_dp_pa);
    assert!(s.max_dp_cmd_pa < 500.0, "{}", s.max_dp_cmd_pa);
    assert!(s.at_limit as f64 > 0.9 * s.periods as f64, "{}", s.at_limit);
    let overridden = (s.protection[2] + s.protection[3]) as f64 / s.samples as f64;
    assert!(overridden > 0.4, "{:?}", s.protection);
    assert!(s.max_dp_pa < 500.0, "{}", s.max_dp_pa);
    assert!(s.reached_s.is_some(), "{s:?}");
}

/// Literal, current reading, 10 -> 15 km: a slow climb (13.92 km after 8000 s), calm
/// (8 sign changes), protection untouched.
#[test]
fn literal_current_reading_climbs_slowly() {
    let s = fly(
        PaperConfig::literal(),
        10_000.0,
        15_000.0,
        SETTLE_S,
        8_000.0,
    );
    assert!(!s.burst);
    assert!(s.reached_s.is_none());
    assert!(
        s.final_alt_m > 13_000.0 && s.final_alt_m < 14_800.0,
        "{}",
        s.final_alt_m
    );
    assert!(s.sign_changes < 50, "{}", s.sign_changes);
    assert!(untouched(&s), "{:?}", s.protection);
}

/// Literal, target reading, 10 -> 15 km: the one case where a literal reading works,
/// within 50 m at ~2470 s, 23 m overshoot, final error < 1 m, protection untouched.
#[test]
fn literal_target_reading_climbs_to_15_km() {
    let s = fly(literal_target(), 10_000.0, 15_000.0, SETTLE_S, 8_000.0);
    assert!(!s.burst);
    let t = s.reached_s.expect("reaches 15 km");
    assert!(t > 1_800.0 && t < 3_500.0, "{t}");
    assert!(s.max_alt_m - 15_000.0 < 100.0, "{}", s.max_alt_m);
    assert!((s.final_alt_m - 15_000.0).abs() < 10.0, "{}", s.final_alt_m);
    assert!(untouched(&s), "{:?}", s.protection);
}

/// Corrected law, 20 -> 10 km in sunlight and without sun: reaches 10 km and holds it
/// (final error ~16 m in sunlight, where the ~440 Pa equilibrium dp leaves little margin
/// below the 450 Pa clamp; ~0.1 m without sun), dp below the limit, no burst. Regression:
/// before the measured gas temperatures entered Eqs 39 and 43-44 it sank through 10 km
/// (Eq 44 with gases at ambient temperature asked for ~720 Pa worth of air in sunlight).
#[test]
fn corrected_law_reaches_and_holds_10_km() {
    for sun in [1367.0, 0.0] {
        let mut cfg = constant_sun();
        cfg.sensors.enabled = false;
        cfg.thermal.solar_flux_wm2 = sun;
        let s = fly_cfg(
            cfg,
            PaperConfig::corrected(),
            20_000.0,
            10_000.0,
            SETTLE_S,
            12_000.0,
        );
        assert!(!s.burst);
        assert!(s.reached_s.is_some(), "sun {sun}: {s:?}");
        assert!(
            (s.final_alt_m - 10_000.0).abs() < 30.0,
            "sun {sun}: {}",
            s.final_alt_m
        );
        assert!(
            10_000.0 - s.min_alt_m < 100.0,
            "sun {sun}: undershoot {}",
            s.min_alt_m
        );
        assert!(s.max_dp_cmd_pa <= 450.0 + 1e-9);
        assert!(s.max_dp_pa < 500.0, "{}", s.max_dp_pa);
    }
}

/// Corrected, 10 -> 15 km in sunlight: climbs and holds (overshoot ~25 m, under 1 % of
/// the step; final error < 1 m), dp below the limit.
#[test]
fn corrected_law_climbs_to_15_km() {
    let s = fly(
        PaperConfig::corrected(),
        10_000.0,
        15_000.0,
        SETTLE_S,
        8_000.0,
    );
    assert!(!s.burst);
    assert!(s.reached_s.is_some(), "{s:?}");
    assert!(s.max_alt_m - 15_000.0 < 50.0, "{}", s.max_alt_m);
    assert!((s.final_alt_m - 15_000.0).abs() < 5.0, "{}", s.final_alt_m);
    assert!(s.max_dp_pa < 500.0, "{}", s.max_dp_pa);
}
