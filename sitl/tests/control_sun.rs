//! The sun feed-forward (`CTL_SUN_FF`, `balloon_flight::control::sun`) through a sunrise
//! and a sunset under the default sky (radiation balance, 40 N 116 E, summer), flown with
//! the feed-forward off and on from the same start; figures printed (`--nocapture`) and
//! summarised in `docs/control.md` section 7.

use balloon_flight::autopilot::{Autopilot, Settings};
use balloon_flight::control::ControllerKind;
use balloon_flight::control::cascade::CascadeConfig;
use balloon_flight::vehicle::VehicleParams;
use balloon_physics::utc::Utc;
use balloon_sim::config::Config;
use balloon_sim::model::{Actuators, Phase};
use balloon_sim::sensors::SensorModel;
use balloon_sim::sim::Simulator;

/// What one run looked like over its window (truth, every 0.1 s step).
#[derive(Debug, Clone, Copy)]
struct Figures {
    max_dp_pa: f64,
    min_dp_pa: f64,
    /// Largest truth dp above the static working ceiling, Pa (negative: never reached it).
    max_over_ceiling_pa: f64,
    hold_rms_m: f64,
    hold_max_m: f64,
    /// Time the feed-forward predicted a non-zero rate, s.
    ff_active_s: f64,
    /// In the sun's horizon band (where `CTL_SUN_FF` acts, whatever its value here): the
    /// mean truth dp, the mean distance of the truth dp from the taut floor `dp_min`, the
    /// altitude error rms, and the helium superheat's change over the band's time, K/s,
    /// next to the rate the feed-forward predicts with the gain 1 K/deg.
    band_s: f64,
    band_mean_dp_pa: f64,
    band_mean_over_floor_pa: f64,
    band_hold_rms_m: f64,
    /// Mean altitude error in the band, m (negative: below the target).
    band_mean_err_m: f64,
    band_superheat_rate_kps: f64,
    band_predicted_per_gain_kps: f64,
    burst: bool,
}

/// A neutral full float at `altitude_m` placed at `start_utc`, holding `target_m` for
/// `duration_s` with the gain `sun_ff`; figures from `window_from_s` on.
fn fly(
    start_utc: &str,
    altitude_m: f64,
    target_m: f64,
    duration_s: f64,
    window_from_s: f64,
    sun_ff: f64,
    noise: bool,
) -> Figures {
    let mut cfg = Config::default();
    cfg.launch.utc = Utc::parse(start_utc).expect("utc");
    cfg.launch.altitude_m = altitude_m;
    cfg.sensors.enabled = noise;
    let mut sim = Simulator::new(&cfg);
    let air = cfg
        .masses()
        .neutral_air_kg(sim.model.atmosphere(), altitude_m);
    sim.model.place_at(&mut sim.state, altitude_m, air);
    sim.release();
    let mut params = VehicleParams::from_description(&cfg.vehicle());
    params.home_altitude_m = altitude_m;
    params.initial_ballonet_air_kg = air;
    let mut sensors = SensorModel::new(&cfg.sensors, &cfg.launch);
    let mut ap = Autopilot::new(
        params,
        Settings {
            controller: ControllerKind::Cascade,
            sun_ff_k_per_deg: sun_ff,
            ..Settings::default()
        },
    );
    ap.arm(true).expect("arm");
    ap.takeoff(altitude_m).expect("takeoff");
    ap.set_target_altitude(target_m).expect("target");
    let c = CascadeConfig::default();
    let ceiling = c.ceiling.static_ceiling_pa(&params, c.air_time_constant_s);
    let mut f = Figures {
        max_dp_pa: f64::NEG_INFINITY,
        min_dp_pa: f64::INFINITY,
        max_over_ceiling_pa: f64::NEG_INFINITY,
        hold_rms_m: 0.0,
        hold_max_m: 0.0,
        ff_active_s: 0.0,
        band_s: 0.0,
        band_mean_dp_pa: 0.0,
        band_mean_over_floor_pa: 0.0,
        band_hold_rms_m: 0.0,
        band_mean_err_m: 0.0,
        band_superheat_rate_kps: 0.0,
        band_predicted_per_gain_kps: 0.0,
        burst: false,
    };
    let (mut sq, mut n) = (0.0, 0usize);
    let (mut band_sq, mut band_first, mut band_last) = (0.0, None, None);
    let dt = sim.step_s();
    while sim.time_s() < duration_s {
        let out = sim.outputs();
        let r = sensors.measure(&out);
        ap.set_battery_soc(Some(out.battery_soc));
        ap.set_utc(Some(out.utc_unix_s));
        let cmd = ap.on_measurements(&balloon_sitl::measurements(&r));
        sim.set_actuators(Actuators {
            blower_cmd_kgs: cmd.blower_cmd_kgs,
        });
        if out.time_s >= window_from_s {
            f.max_dp_pa = f.max_dp_pa.max(out.dp_pa);
            f.min_dp_pa = f.min_dp_pa.min(out.dp_pa);
            f.max_over_ceiling_pa = f.max_over_ceiling_pa.max(out.dp_pa - ceiling);
            let e = out.altitude_m - target_m;
            sq += e * e;
            n += 1;
            f.hold_max_m = f.hold_max_m.max(e.abs());
            if ap.sun_heating_rate_kps() != 0.0 {
                f.ff_active_s += dt;
            }
            // The GNSS position (truth with perfect sensors), as the autopilot sees it.
            let (lat, lon) = ap
                .estimate()
                .and_then(|e| e.horizontal)
                .map_or((cfg.launch.latitude_deg, cfg.launch.longitude_deg), |h| {
                    (h.latitude_deg, h.longitude_deg)
                });
            let per_gain = balloon_flight::control::sun::heating_rate_kps(
                1.0,
                Utc::from_unix_s(out.utc_unix_s),
                lat,
                lon,
                out.altitude_m,
            );
            if per_gain != 0.0 {
                let sh = out.helium_temperature_k - out.ambient.temperature_k;
                band_first.get_or_insert((out.time_s, sh));
                band_last = Some((out.time_s, sh));
                f.band_s += dt;
                f.band_mean_dp_pa += out.dp_pa * dt;
                f.band_mean_over_floor_pa += (out.dp_pa - c.dp_min_pa) * dt;
                band_sq += e * e * dt;
                f.band_mean_err_m += e * dt;
                f.band_predicted_per_gain_kps += per_gain * dt;
            }
        }
        if sim.step() == Phase::Burst {
            f.burst = true;
            break;
        }
    }
    f.hold_rms_m = (sq / n.max(1) as f64).sqrt();
    if f.band_s > 0.0 {
        f.band_mean_dp_pa /= f.band_s;
        f.band_mean_over_floor_pa /= f.band_s;
        f.band_hold_rms_m = (band_sq / f.band_s).sqrt();
        f.band_mean_err_m /= f.band_s;
        f.band_predicted_per_gain_kps /= f.band_s;
    }
    if let (Some((t0, s0)), Some((t1, s1))) = (band_first, band_last)
        && t1 > t0
    {
        f.band_superheat_rate_kps = (s1 - s0) / (t1 - t0);
    }
    f
}

/// Where no envelope limit binds through the transition (the 20 km and 12 km sunsets:
/// dp 148-251 Pa and 329-488 Pa) the feed-forward must change nothing: a full envelope's
/// buoyancy does not depend on the gases' temperature, so there is nothing to anticipate,
/// and the flight with `CTL_SUN_FF` = 0.3 is the flight without it, figure for figure.
/// The same runs measure the slope the gain stands for: the helium superheat's fall over
/// the band per degree of elevation (docs/control.md section 7).
#[test]
fn away_from_the_limits_the_sun_feed_forward_changes_nothing() {
    // The sun's centre sets below the horizon seen from 20 km (dip 4.5 deg) at ~11:57 UTC.
    for (alt, slope_lo, slope_hi) in [(20_000.0, 0.2, 0.35), (12_000.0, 0.08, 0.2)] {
        let off = fly(
            "2026-06-21T10:45:00Z",
            alt,
            alt,
            2.5 * 3600.0,
            1800.0,
            0.0,
            false,
        );
        let on = fly(
            "2026-06-21T10:45:00Z",
            alt,
            alt,
            2.5 * 3600.0,
            1800.0,
            0.3,
            false,
        );
        println!("sunset {alt} m\n  off {off:?}\n  on  {on:?}");
        assert!(on.ff_active_s > 2400.0, "{}", on.ff_active_s);
        assert!(off.band_s > 2400.0, "{}", off.band_s);
        assert!(
            off.min_dp_pa > 100.0 && off.max_over_ceiling_pa < -5.0,
            "{off:?}"
        );
        assert_eq!(off.max_dp_pa, on.max_dp_pa);
        assert_eq!(off.min_dp_pa, on.min_dp_pa);
        assert_eq!(off.hold_rms_m, on.hold_rms_m);
        assert_eq!(off.band_mean_dp_pa, on.band_mean_dp_pa);
        // The measured slope (K/deg): superheat rate over the predicted rate per unit gain.
        let slope = off.band_superheat_rate_kps / off.band_predicted_per_gain_kps;
        println!("  measured slope {slope:.3} K/deg");
        assert!(slope > slope_lo && slope < slope_hi, "{slope}");
    }
}

/// Where a limit binds through the transition the feed-forward acts, and by what it
/// predicts: at 10 km a summer night's gases are too cold for a taut envelope at the
/// target's neutral air, so the law rides the taut floor (dp_min = 30 Pa, sinking below
/// the target) when the sun rises. Warming raises the dp off the floor; the law's air
/// loop follows the measured dp one time constant (4 s) late, the feed-forward vents at
/// the predicted rate at once. With the gain 0.3 K/deg (the 20 km slope, ~10x the slope
/// at this altitude: the superheat barely moves in the band here) the truth dp rides
/// closer to the floor in the band, which helps the climb back by a few metres of
/// ~2.9 km; neither is a gain in safety (the floor is the taut margin, not a hazard).
#[test]
fn at_the_taut_floor_through_sunrise_the_feed_forward_vents_ahead() {
    // The sun's centre rises over the horizon seen from 10 km (dip 3.2 deg) at ~20:05 UTC.
    for noise in [false, true] {
        let run = |g| {
            fly(
                "2026-06-20T19:00:00Z",
                10_000.0,
                10_000.0,
                3.0 * 3600.0,
                1800.0,
                g,
                noise,
            )
        };
        let (off, on) = (run(0.0), run(0.3));
        println!("sunrise 10 km, sensor noise {noise}\n  off {off:?}\n  on  {on:?}");
        assert!(!off.burst && !on.burst);
        assert_eq!(off.ff_active_s, 0.0);
        assert!(on.ff_active_s > 2400.0, "{}", on.ff_active_s);
        // Below the target (heavy: the taut floor needs more air than the neutral mass).
        assert!(off.band_mean_err_m < -1000.0, "{}", off.band_mean_err_m);
        // On the floor through the whole band, both.
        assert!(off.band_mean_over_floor_pa < 5.0 && on.band_mean_over_floor_pa < 5.0);
        // The lag taken out: k P_in / T x rate x 4 s ~ 0.5 Pa at 0.3 K/deg x 0.0028 deg/s.
        let gained = off.band_mean_over_floor_pa - on.band_mean_over_floor_pa;
        assert!(gained > 0.3 && gained < 1.0, "{gained}");
        assert!(on.band_hold_rms_m < off.band_hold_rms_m);
        // The envelope stays taut with it (the truth never under 25 Pa).
        assert!(on.min_dp_pa > 25.0, "{}", on.min_dp_pa);
    }
}
