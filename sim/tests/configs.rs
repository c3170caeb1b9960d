//! The shipped configurations: `configs/default.toml` is the built-in defaults in full,
//! `configs/paper.toml` the paper's literal values; and the thermal consequence of each
//! (steady superheat I a / K1).

mod common;

use std::collections::BTreeSet;
use std::path::PathBuf;

use balloon_sim::config::{Config, Fidelity, ThermalModel};
use balloon_sim::model::{Model, Regime};
use common::*;

fn shipped(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("configs")
        .join(name)
}

fn load(name: &str) -> Config {
    Config::load(&shipped(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Dotted key paths of every leaf of a TOML document.
fn leaf_keys(v: &toml::Value, prefix: &str, out: &mut BTreeSet<String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                leaf_keys(v, &p, out);
            }
        }
        _ => {
            out.insert(prefix.to_string());
        }
    }
}

fn keys_of_file(name: &str) -> BTreeSet<String> {
    let text = std::fs::read_to_string(shipped(name)).unwrap();
    let v: toml::Value = toml::from_str(&text).unwrap();
    let mut k = BTreeSet::new();
    leaf_keys(&v, "", &mut k);
    k
}

fn keys_of_defaults() -> BTreeSet<String> {
    let v = toml::Value::try_from(Config::default()).unwrap();
    let mut k = BTreeSet::new();
    leaf_keys(&v, "", &mut k);
    k
}

#[test]
fn default_toml_is_the_built_in_defaults_written_out_in_full() {
    assert_eq!(load("default.toml"), Config::default());
    assert_eq!(keys_of_file("default.toml"), keys_of_defaults());
}

#[test]
fn paper_toml_holds_the_papers_literal_values_in_full() {
    assert_eq!(keys_of_file("paper.toml"), keys_of_defaults());
    let p = load("paper.toml");
    let d = Config::default();
    assert_eq!(p.gas.helium_gas_constant_jkgk, 2078.6);
    assert_eq!(p.gas.helium_cp_jkgk, 2.5 * 2078.6);
    assert_eq!(p.gas.helium_mass_kg, 15.5);
    assert_eq!(p.gas.initial_ballonet_air_kg, 5.546);
    assert_eq!(p.thermal.model, ThermalModel::Constant);
    assert_eq!(p.thermal.radiation, d.thermal.radiation);
    assert_eq!(p.thermal.solar_flux_wm2, 1367.0);
    assert_eq!(p.thermal.absorptivity, 0.4);
    assert_eq!(p.thermal.external_coefficient_wm2k, 30.0);
    assert_eq!(p.thermal.internal_coefficient_wm2k, 10.0);
    assert_eq!(p.envelope.volume_m3, 1280.0);
    assert_eq!(p.envelope.design_dp_limit_pa, 500.0);
    assert_eq!(p.envelope.structure_mass_kg, 62.7);
    assert_eq!(p.envelope.structure_cg_below_centre_m, 4.0);
    assert_eq!(p.envelope.suspension_offset_m + p.pod.cable_length_m, 14.5);
    assert_eq!(p.envelope.drag_coefficient, 0.5);
    assert_eq!(p.envelope.virtual_mass_coefficient, 0.5);
    assert_eq!(p.pod.mass_kg, 30.0);
    assert_eq!(p.pod.cable_length_m, 7.5);
    assert_eq!(p.pod.drag_coefficient, 0.5);
    assert_eq!(p.blower.max_flow_kgs, 0.5);
    assert_eq!(p.launch.altitude_m, 10.0);
    assert_eq!(p.integration.fidelity, Fidelity::PointMass);
    // Everything else is the defaults (no silent second set of "not given" values).
    assert_eq!(p.wind, d.wind);
    assert_eq!(p.sensors, d.sensors);
    assert_eq!(p.power, d.power);
    assert_eq!(p.atmosphere, d.atmosphere);
    assert_eq!(p.envelope.inertia_kgm2, d.envelope.inertia_kgm2);
}

/// Steady superheat at float with the constant thermal model (the paper's; the default
/// config's four constant-model coefficients): the film and sun terms of Eq 23 balance when
/// K1 A (T - T_mean) + I a A = 0, so T_mean - T = I a / K1 whatever the area; the internal
/// exchange then equalises helium and air.
#[test]
fn steady_superheat_is_i_a_over_k1_paper_18_k_default_2_k() {
    for (name, expected_k) in [("paper.toml", 18.227), ("default.toml", 2.0505)] {
        let mut cfg = load(name);
        calm(&mut cfg);
        cfg.thermal.model = ThermalModel::Constant;
        let th = &cfg.thermal;
        let i_a_k1 = th.solar_flux_wm2 * th.absorptivity / th.external_coefficient_wm2k;
        assert!((i_a_k1 - expected_k).abs() < 1e-3, "{name}: {i_a_k1}");
        let model = Model::new(&cfg);
        let mut s = released_at_float(&model, TABLE1_AIR_KG);
        let mut last = None;
        run(
            &model,
            &mut s,
            30_000,
            |_| 0.0,
            |_, o| {
                assert_eq!(o.regime, Regime::Full);
                last = Some(*o);
            },
        );
        let o = last.unwrap();
        let sh_he = o.helium_temperature_k - o.ambient.temperature_k;
        let sh_air = o.air_temperature_k - o.ambient.temperature_k;
        println!(
            "superheat {name}: helium {sh_he:.3} K, air {sh_air:.3} K (I a / K1 = \
             {i_a_k1:.3} K); dp at float {:.1} Pa (limit {} Pa)",
            o.dp_pa, cfg.envelope.design_dp_limit_pa
        );
        assert!((sh_he / i_a_k1 - 1.0).abs() < 1e-3 && (sh_air / i_a_k1 - 1.0).abs() < 1e-3);
        // Errata: the paper's literal thermal values break the 500 Pa limit at float.
        if name == "paper.toml" {
            assert!(o.dp_pa > cfg.envelope.design_dp_limit_pa);
        } else {
            assert!(o.dp_pa < cfg.envelope.design_dp_limit_pa);
        }
    }
}
