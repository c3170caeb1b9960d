//! The power model in the vehicle model (`balloon_sim::power`, docs/model.md 5d): over a
//! flight with the sun rising and the blower working, the battery's energy changes by
//! exactly what went in minus what came out, and the blower's electrical energy is the
//! compression work of the air it blew (an independent integral of the outputs); an empty
//! battery stops the blower, in both directions, until the panels have recharged it.

mod common;

use balloon_physics::utc::Utc;
use balloon_sim::config::Config;
use balloon_sim::model::Model;
use balloon_sim::power::compression_work_jkg;
use common::*;

fn at_utc(text: &str) -> Config {
    let mut cfg = Config::default();
    calm(&mut cfg);
    cfg.launch.utc = Utc::parse(text).unwrap();
    cfg
}

#[test]
fn battery_energy_changes_by_charge_in_minus_loads_through_a_sunrise_with_the_blower() {
    // 19:30 UTC at 116 E is 03:14 local mean solar time: night, then the sunrise at float
    // within the 3 h.
    let mut cfg = at_utc("2026-06-20T19:30:00Z");
    cfg.power.battery_capacity_wh = 200.0;
    cfg.power.initial_soc = 0.5;
    let model = Model::new(&cfg);
    let mut s = released_at_float(&model, TABLE1_AIR_KG);
    let e0 = s.power.energy_j;
    let (mut blower_independent_j, mut saw_night, mut saw_day) = (0.0, false, false);
    let mut blown_before = s.blown_air_kg();
    run(
        &model,
        &mut s,
        108_000,
        // Inflate and let out in turns, 10 min each.
        |t| {
            if (t / 600.0) as i64 % 2 == 0 {
                0.05
            } else {
                -0.05
            }
        },
        |st, o| {
            let blown = st.blown_air_kg() - blown_before;
            blown_before = st.blown_air_kg();
            if blown > 0.0 {
                let w = compression_work_jkg(
                    o.ambient.pressure_pa,
                    o.ambient.temperature_k,
                    o.internal_pressure_pa,
                );
                blower_independent_j += blown * w / cfg.power.blower_efficiency;
            }
            saw_night |= o.solar_power_w == 0.0;
            saw_day |= o.solar_power_w > 50.0;
            assert!((0.0..=1.0).contains(&o.battery_soc));
        },
    );
    assert!(saw_night && saw_day);
    let a = s.power.accounts;
    let scale = a.solar_j + a.avionics_j + a.blower_j;
    let closure = s.power.energy_j - e0 - (a.stored_j - a.drawn_j);
    assert!(
        closure.abs() < 1e-9 * scale,
        "closure {closure} J of {scale} J"
    );
    let loads = a.avionics_j + a.blower_j;
    assert!((loads - (a.used_directly_j + a.drawn_j + a.unserved_j)).abs() < 1e-9 * scale);
    // The blower's energy is the compression work of the air it blew, step by step.
    assert!(a.blower_j > 1_000.0, "{a:?}");
    assert!(
        (a.blower_j - blower_independent_j).abs() < 1e-6 * a.blower_j,
        "{} vs {blower_independent_j}",
        a.blower_j
    );
}

#[test]
fn an_empty_battery_stops_the_blower_until_the_sun_recharges_it() {
    // Midnight local (16:00 UTC at 116 E): hours of night ahead.
    let mut cfg = at_utc("2026-06-20T16:00:00Z");
    cfg.power.battery_capacity_wh = 2.0;
    cfg.power.initial_soc = 1.0;
    let model = Model::new(&cfg);
    let mut s = released_at_float(&model, TABLE1_AIR_KG);
    let mut empty_at = None;
    let mut blown_at_empty = 0.0;
    run(
        &model,
        &mut s,
        6_000,
        |_| 0.1,
        |st, o| {
            if empty_at.is_none() && o.blower_unpowered {
                empty_at = Some(st.time_s);
                blown_at_empty = st.blown_air_kg();
            }
        },
    );
    let t_empty = empty_at.expect("the blower emptied a 2 Wh battery within 10 min");
    assert!(t_empty < 600.0, "{t_empty}");
    assert_eq!(s.power.energy_j, 0.0);
    // From then on nothing moves: no flow, the air mass blown stays, and letting air out is
    // refused too.
    let out = model.outputs(
        &s,
        &balloon_sim::model::Actuators {
            blower_cmd_kgs: -0.1,
        },
    );
    assert_eq!(out.blower_flow_kgs, 0.0);
    run(
        &model,
        &mut s,
        3_000,
        |_| -0.1,
        |_, o| assert!(o.blower_unpowered),
    );
    assert!((s.blown_air_kg() - blown_at_empty).abs() < 1e-12);
    assert!(
        s.power.accounts.unserved_j > 0.0,
        "the avionics went unserved at night"
    );
}
