//! Verification of the envelope film's radiation balance (`balloon_sim::radiation`,
//! docs/model.md 5c): the energy balance closes over a day, the constant model knows
//! nothing of the sky, a sunless night drives the gas to the radiative equilibrium the
//! terms predict in closed form, and the day-time superheat at 20 km is a few K.

mod common;

use balloon_physics::utc::Utc;
use balloon_sim::config::{Config, ThermalModel};
use balloon_sim::model::{Model, Outputs, State};
use common::*;

/// A held vehicle at `altitude_m` with `air_kg` of ballonet air, gases and film at ambient.
fn held_at(model: &Model, altitude_m: f64, air_kg: f64) -> State {
    let mut s = model.initial_state();
    model.place_at(&mut s, altitude_m, air_kg);
    s
}

fn at_utc(text: &str, lat_deg: f64, lon_deg: f64) -> Config {
    let mut cfg = Config::default();
    calm(&mut cfg);
    cfg.launch.utc = Utc::parse(text).unwrap();
    cfg.launch.latitude_deg = lat_deg;
    cfg.launch.longitude_deg = lon_deg;
    cfg
}

#[test]
fn the_film_energy_balance_closes_over_a_day() {
    let cfg = at_utc("2026-06-20T16:00:00Z", 40.0, 116.0);
    assert_eq!(cfg.thermal.model, ThermalModel::Radiation);
    let model = Model::new(&cfg);
    let mut s = released_at_float(&model, TABLE1_AIR_KG);
    let t_film0 = s.film_temperature_k();
    let (mut times, mut absorbed_w) = (Vec::new(), Vec::new());
    let mut step = 0usize;
    run(
        &model,
        &mut s,
        864_000,
        |_| 0.0,
        |st, o: &Outputs| {
            step += 1;
            if step.is_multiple_of(10) {
                times.push(st.time_s);
                absorbed_w.push(o.film.absorbed_solar_w + o.film.absorbed_ir_w);
            }
        },
    );
    let [absorbed, emitted, convected] = s.film_accounts_j();
    let [q_he, q_air, ..] = s.energy_accounts_j();
    let stored_film = model.film_heat_capacity_jk() * (s.film_temperature_k() - t_film0);
    let residual = absorbed - (stored_film + emitted + convected + q_he + q_air);
    println!(
        "day energy balance: absorbed {absorbed:.4e} J = film {stored_film:.4e} + emitted \
         {emitted:.4e} + convected {convected:.4e} + into gases {:.4e}; residual {:.2e} of absorbed",
        q_he + q_air,
        residual / absorbed
    );
    assert!(absorbed > 1e9, "a day of sun and infrared: {absorbed}");
    assert!((residual / absorbed).abs() < 1e-6);
    // The account is the integral of the sampled absorbed power (an independent sum).
    let sampled = trapezoid(&times, &absorbed_w);
    assert!(
        (sampled / absorbed - 1.0).abs() < 1e-3,
        "{sampled} vs {absorbed}"
    );
}

#[test]
fn the_constant_model_knows_nothing_of_the_sky() {
    // Two launch times half a day apart: the paper's model flies the same flight.
    let fly = |utc: &str| {
        let mut cfg = at_utc(utc, 40.0, 116.0);
        cfg.thermal.model = ThermalModel::Constant;
        let model = Model::new(&cfg);
        let mut s = released_at_float(&model, TABLE1_AIR_KG);
        run(
            &model,
            &mut s,
            20_000,
            |t| if t < 500.0 { 0.1 } else { 0.0 },
            |_, _| (),
        );
        (
            s.x,
            s.film_accounts_j(),
            model.outputs(&s, &Default::default()),
        )
    };
    let (xa, fa, oa) = fly("2026-06-21T04:00:00Z");
    let (xb, fb, ob) = fly("2026-06-21T16:00:00Z");
    assert_eq!(xa, xb);
    assert_eq!(fa, [0.0; 3]);
    assert_eq!(fb, [0.0; 3]);
    assert!(oa.film_temperature_k.is_nan());
    assert!(oa.sun_elevation_deg > 60.0 && ob.sun_elevation_deg < -20.0);
}

/// The closed form of docs/model.md 5c for a sunless sky without convection: the film
/// emits what it absorbs, eps sigma T^4 = eps (F E_up + (1 - F) E_down), so
/// T = ((F E_up + (1 - F) E_down) / sigma)^(1/4) whatever eps; the gases inside follow it.
fn radiative_equilibrium_k(cfg: &Config, altitude_m: f64) -> f64 {
    let r = &cfg.thermal.radiation;
    let sigma = 5.670_374_419e-8;
    let re = 6_371_000.0;
    let s = re / (re + altitude_m);
    let f = 0.5 * (1.0 - (1.0 - s * s).sqrt());
    let p = cfg.atmosphere.at(altitude_m).pressure_pa / 101_325.0;
    let tau = 1.716 - 0.5 * ((-0.65 * p).exp() + (-0.095 * p).exp());
    let t_cloud = cfg.atmosphere.at(r.cloud_altitude_m).temperature_k;
    let t_emit = r.ground_temperature_k * (1.0 - r.cloud_fraction) + t_cloud * r.cloud_fraction;
    let e_up = tau * r.ground_emissivity * sigma * t_emit.powi(4);
    let e_down = (300.0 - 0.03 * altitude_m).max(r.sky_ir_floor_wm2);
    ((f * e_up + (1.0 - f) * e_down) / sigma).powf(0.25)
}

#[test]
fn a_sunless_night_drives_the_gas_to_the_radiative_equilibrium() {
    // 80 N at the December solstice: the sun stays more than 13 deg below the horizon, also
    // as seen from 20 km (4.5 deg dip).
    let mut cfg = at_utc("2026-12-20T00:00:00Z", 80.0, 15.0);
    cfg.thermal.radiation.external_convection_scale = 0.0;
    let model = Model::new(&cfg);
    let mut s = held_at(&model, 20_000.0, TABLE1_AIR_KG);
    let mut max_sun: f64 = -90.0;
    run(
        &model,
        &mut s,
        1_728_000,
        |_| 0.0,
        |_, o| {
            max_sun = max_sun.max(o.sun_elevation_deg);
            assert_eq!(o.film.absorbed_solar_w, 0.0);
        },
    );
    let want = radiative_equilibrium_k(&cfg, 20_000.0);
    let o = model.outputs(&s, &Default::default());
    println!(
        "polar night at 20 km after 48 h: helium {:.4} K, air {:.4} K, film {:.4} K; \
         closed form {want:.4} K (ambient {:.2} K; sun at most {max_sun:.1} deg)",
        o.helium_temperature_k, o.air_temperature_k, o.film_temperature_k, o.ambient.temperature_k
    );
    assert!(max_sun < -10.0);
    for t in [
        o.helium_temperature_k,
        o.air_temperature_k,
        o.film_temperature_k,
    ] {
        assert!((t - want).abs() < 0.01, "{t} vs {want}");
    }
}

/// Helium superheat (K) held at 20 km over 40 N 116 E through the day starting at `utc`:
/// (maximum over the day, value at the end of the night).
fn superheat_day_k(utc: &str) -> (f64, f64) {
    let cfg = at_utc(utc, 40.0, 116.0);
    let model = Model::new(&cfg);
    let mut s = held_at(&model, 20_000.0, TABLE1_AIR_KG);
    let (mut max_k, mut dawn_k) = (f64::NEG_INFINITY, 0.0);
    run(
        &model,
        &mut s,
        864_000,
        |_| 0.0,
        |st, o| {
            let sh = o.helium_temperature_k - o.ambient.temperature_k;
            // After 4 h of spin-up from ambient.
            if st.time_s > 14_400.0 {
                max_k = max_k.max(sh);
            }
            // The last hour before the sun rises at 20 km.
            if o.sun_elevation_deg < -5.0 {
                dawn_k = sh;
            }
        },
    );
    (max_k, dawn_k)
}

#[test]
fn day_time_superheat_at_20_km_is_a_few_kelvin() {
    // Local midnight (16:00 UTC at 116 E) to the next.
    let (summer_max, summer_night) = superheat_day_k("2026-06-20T16:00:00Z");
    let (winter_max, winter_night) = superheat_day_k("2026-12-20T16:00:00Z");
    println!(
        "helium superheat held at 20 km, 40 N: summer day max {summer_max:.2} K, night \
         {summer_night:.2} K; winter day max {winter_max:.2} K, night {winter_night:.2} K"
    );
    for (day, night) in [(summer_max, summer_night), (winter_max, winter_night)] {
        assert!(day > 2.0 && day < 8.0, "{day}");
        assert!(night > -4.0 && night < 0.0, "{night}");
    }
    assert!(summer_max > winter_max);
}
