//! Verification of the vehicle model against first principles (issue items 9a-9i), with
//! the paper's constant thermal model (`constant_sun_defaults`); the radiation balance is
//! verified in `tests/radiation.rs`.
//!
//! Every expected value here is computed independently of the code under test (its own
//! formulas, published tables, or a hand derivation written out in `docs/model.md`), and
//! every tolerance is as tight as the physics and the numerics allow, so that each test
//! can fail. Figures quoted in `docs/model.md` are printed with `--nocapture`.

mod common;

use balloon_sim::atmosphere::{Atmosphere, R_AIR_JKGK};
use balloon_sim::config::{Config, Fidelity};
use balloon_sim::model::{Actuators, Model, Phase, Regime};
use balloon_sim::sim::Simulator;
use balloon_sim::table1::table1;
use common::*;

// ---------------------------------------------------------------------------------------
// Table 1
// ---------------------------------------------------------------------------------------

/// US Standard Atmosphere 1976 below 20 km geopotential, written out here independently of
/// `balloon_sim::atmosphere`: (T K, P Pa, rho kg/m^3) at a geometric altitude.
fn us76_below_20km(z_m: f64) -> (f64, f64, f64) {
    const R_STAR: f64 = 8.314_32; // J/(mol K), the 1976 standard's value
    const M0: f64 = 0.028_964_4; // kg/mol
    const G0: f64 = 9.806_65;
    const R0: f64 = 6_356_766.0;
    let r = R_STAR / M0;
    let h = R0 * z_m / (R0 + z_m);
    assert!(h < 20_000.0);
    let (t, p) = if h <= 11_000.0 {
        let t = 288.15 - 0.0065 * h;
        (t, 101_325.0 * (t / 288.15).powf(G0 / (r * 0.0065)))
    } else {
        let p11 = 101_325.0 * (216.65f64 / 288.15).powf(G0 / (r * 0.0065));
        (216.65, p11 * (-G0 * (h - 11_000.0) / (r * 216.65)).exp())
    };
    (t, p, p / (r * t))
}

/// Allowed |computed - paper| per row of Table 1, in the row's unit. Inputs are exact; every
/// other bound is the explained discrepancy rounded up in its last digit (the reasons are
/// in `docs/model.md`, "Table 1"), so a change of the physics of any row fails the test.
fn table1_tolerance(quantity: &str) -> f64 {
    match quantity {
        // 15 m is "about 15 m" in the text; a sphere of 1280 m^3 is 13.47 m across.
        "Diameter of the balloon" => 1.53,
        // Table 1's 5.546 kg needs rho(20 km) 0.05 % below the standard's 0.088910.
        "Initial ballonet mass (neutral, full, at 20 km)" => 0.059,
        // R_He 2078.6 (0.065 %) plus an unexplained 0.12 % in the paper.
        "Helium volume at 10 m" => 0.17,
        // Half a unit of the paper's last digit.
        "Ballonet volume at 10 m" => 5e-5,
        // 200 Pa is the rounded value from the paper's R_air = 286.7 (202.7 Pa).
        "Residual pressure difference at 20 km" => 7.4,
        // Follows the helium volume: the paper's own 91.82 m^3 gives its 96.875 kg.
        "Buoyancy at 10 m (helium gross lift)" => 0.21,
        // Free lift is a 4 kg difference of ~110 kg terms: the helium volume's 0.18 %.
        "Lift at 10 m (free lift)" => 0.151,
        other => panic!("no tolerance for Table 1 row `{other}`"),
    }
}

#[test]
fn table1_matches_first_principles_and_the_paper_within_explained_bounds() {
    let cfg = constant_sun_defaults();
    let (t10, p10, rho10) = us76_below_20km(cfg.launch.altitude_m);
    let (t20, _, rho20) = us76_below_20km(20_000.0);
    let (m_he, m_air) = (cfg.gas.helium_mass_kg, cfg.gas.initial_ballonet_air_kg);
    let r_he = cfg.gas.helium_gas_constant_jkgk;
    let m_fixed = cfg.envelope.structure_mass_kg + cfg.pod.mass_kg;
    let v = cfg.envelope.volume_m3;
    let v_he10 = m_he * r_he * t10 / p10;
    let gross10 = rho10 * v_he10 - m_he;
    let independent = |q: &str| -> Option<f64> {
        Some(match q {
            "Diameter of the balloon" => (6.0 * v / std::f64::consts::PI).cbrt(),
            "Initial ballonet mass (neutral, full, at 20 km)" => rho20 * v - m_he - m_fixed,
            "Helium volume at 10 m" => v_he10,
            "Ballonet volume at 10 m" => m_air * R_AIR_JKGK * t10 / p10,
            "Residual pressure difference at 20 km" => {
                t20 / v * (m_he * (r_he - R_AIR_JKGK) - m_fixed * R_AIR_JKGK)
            }
            "Buoyancy at 10 m (helium gross lift)" => gross10,
            "Lift at 10 m (free lift)" => gross10 - m_fixed,
            _ => return None,
        })
    };
    let rows = table1(&cfg);
    assert_eq!(rows.len(), 17);
    for r in &rows {
        let d = r.computed - r.paper;
        if r.input {
            // The defaults hold Table 1's inputs exactly.
            assert_eq!(r.computed, r.paper, "input row {}", r.quantity);
            assert!(independent(r.quantity).is_none(), "{}", r.quantity);
            continue;
        }
        let ind = independent(r.quantity).unwrap_or_else(|| panic!("{}", r.quantity));
        assert!(
            ((r.computed - ind) / ind).abs() < 1e-9,
            "{}: table1 {} vs first principles {ind}",
            r.quantity,
            r.computed
        );
        let tol = table1_tolerance(r.quantity);
        println!(
            "table1 | {} | paper {} | computed {:.5} | diff {:+.5} | tol {}",
            r.quantity, r.paper, r.computed, d, tol
        );
        assert!(d.abs() <= tol, "{}: |{d}| > {tol}", r.quantity);
    }

    // The explanations, checked.
    // A 15 m sphere would hold 1767 m^3, not 1280.
    let v15 = std::f64::consts::PI / 6.0 * 15f64.powi(3);
    assert!((v15 - 1767.1).abs() < 0.1, "{v15}");
    // The paper's gas constants (R_air 286.7, R_He 2078.6) give ~203 Pa: the 200 Pa figure.
    let dp_paper_r = t20 / v * (m_he * (2078.6 - 286.7) - m_fixed * 286.7);
    println!("equilibrium dp at 20 km with the paper's gas constants: {dp_paper_r:.2} Pa");
    assert!((dp_paper_r - 200.0).abs() < 3.0, "{dp_paper_r}");
    // The paper's gross lift follows from its own helium volume at rho(10 m).
    let gross_from_paper_volume = rho10 * 91.82 - m_he;
    assert!((gross_from_paper_volume - 96.875).abs() < 0.01);
    // ... and its helium volume is 0.12 % above m R_He T / P even with R_He = 2078.6.
    let v_he_paper_r = m_he * 2078.6 * t10 / p10;
    assert!(
        (91.82 / v_he_paper_r - 1.0 - 0.0012).abs() < 0.0001,
        "{v_he_paper_r}"
    );
    // Table 1's ballonet mass implies a 20 km density 0.05 % below the standard's (geometric
    // altitude), while the geopotential-20 km density is 1 % off: neither base fits exactly.
    let rho_implied = (5.546 + m_he + m_fixed) / v;
    assert!((rho_implied / rho20 - 1.0).abs() < 6e-4, "{rho_implied}");
    let rho20_geopotential = Atmosphere::standard()
        .at(6_356_766.0 * 20_000.0 / (6_356_766.0 - 20_000.0))
        .density_kgm3;
    assert!((rho20_geopotential / rho20 - 1.0).abs() > 9e-3);
    // The paper's free lift is not its own gross lift minus the fixed masses.
    assert!((96.875 - 62.7 - 30.0 - 4.1164f64).abs() > 0.05);
}

// ---------------------------------------------------------------------------------------
// Atmosphere
// ---------------------------------------------------------------------------------------

/// US Standard Atmosphere 1976 (NOAA-S/T 76-1562), Table I, geometric altitude: z m, T K,
/// P Pa, rho kg/m^3, as published (5 significant figures for P and rho).
const US76_TABLE: [(f64, f64, f64, f64); 18] = [
    (0.0, 288.150, 1.01325e5, 1.2250),
    (1_000.0, 281.651, 8.9876e4, 1.1117),
    (2_000.0, 275.154, 7.9501e4, 1.0066),
    (3_000.0, 268.659, 7.0121e4, 9.0925e-1),
    (5_000.0, 255.676, 5.4048e4, 7.3643e-1),
    (8_000.0, 236.215, 3.5651e4, 5.2579e-1),
    (10_000.0, 223.252, 2.6500e4, 4.1351e-1),
    (11_000.0, 216.774, 2.2700e4, 3.6480e-1),
    (12_000.0, 216.650, 1.9399e4, 3.1194e-1),
    (15_000.0, 216.650, 1.2111e4, 1.9476e-1),
    (18_000.0, 216.650, 7.5652e3, 1.2165e-1),
    (20_000.0, 216.650, 5.5293e3, 8.8910e-2),
    (22_000.0, 218.574, 4.0475e3, 6.4510e-2),
    (25_000.0, 221.552, 2.5492e3, 4.0084e-2),
    (30_000.0, 226.509, 1.1970e3, 1.8410e-2),
    (32_000.0, 228.490, 8.8906e2, 1.3555e-2),
    (35_000.0, 236.513, 5.7459e2, 8.4634e-3),
    (40_000.0, 250.350, 2.8714e2, 3.9957e-3),
];

#[test]
fn atmosphere_matches_the_published_us76_table() {
    let atm = Atmosphere::standard();
    let mut worst = (0.0f64, 0.0f64);
    for (z, t, p, rho) in US76_TABLE {
        let a = atm.at(z);
        // T is published to 1 mK; P and rho to 5 figures (half a unit: <= 5e-5 relative;
        // 1e-4 allows the table's own rounding of intermediate values).
        assert!(
            (a.temperature_k - t).abs() <= 1.5e-3,
            "T({z}) = {}",
            a.temperature_k
        );
        let ep = (a.pressure_pa / p - 1.0).abs();
        let er = (a.density_kgm3 / rho - 1.0).abs();
        worst = (worst.0.max(ep), worst.1.max(er));
        assert!(ep < 1e-4, "P({z}) = {} vs {p}", a.pressure_pa);
        assert!(er < 1e-4, "rho({z}) = {} vs {rho}", a.density_kgm3);
    }
    println!(
        "atmosphere: worst relative error P {:.1e}, rho {:.1e}",
        worst.0, worst.1
    );
    // Layer-base pressures of the standard (defined on geopotential altitude H; converted
    // here to geometric z = r0 H / (r0 - H)).
    for (h, p) in [
        (11_000.0, 22_632.06),
        (20_000.0, 5_474.889),
        (32_000.0, 868.0187),
    ] {
        let z = 6_356_766.0 * h / (6_356_766.0 - h);
        let a = atm.at(z);
        assert!(
            (a.pressure_pa / p - 1.0).abs() < 2e-6,
            "P(H={h}) = {}",
            a.pressure_pa
        );
    }
    // Gravity: inverse square with the standard's r0.
    let g = Atmosphere::gravity_mps2(20_000.0);
    assert!((g - 9.806_65 * (6_356_766.0f64 / 6_376_766.0).powi(2)).abs() < 1e-12);
}

// ---------------------------------------------------------------------------------------
// Adiabats of a slack ascent
// ---------------------------------------------------------------------------------------

#[test]
fn slack_ascent_without_heat_transfer_follows_both_adiabats() {
    // Without heat the helium cools at its own adiabatic lapse (13.7 K/km, against the
    // troposphere's 6.5): the Table 1 vehicle, with its 4 kg of free lift, stalls near
    // 1.4 km and bobs there, still slack. A lighter structure and pod carry the second
    // vehicle through the tropopause into the 20-32 km layer (it stalls near 21.2 km, still
    // slack, its helium ~134 K below ambient), so that the test spans three layers.
    for (name, structure_kg, pod_kg, top_range) in [
        ("Table 1 vehicle", 62.7, 30.0, 1_000.0..2_000.0),
        ("light vehicle", 20.0, 5.0, 20_000.0..25_000.0),
    ] {
        let mut cfg = constant_sun_defaults();
        no_heat(&mut cfg);
        cfg.envelope.structure_mass_kg = structure_kg;
        cfg.pod.mass_kg = pod_kg;
        let model = Model::new(&cfg);
        let atm = *model.atmosphere();
        let mut s = model.initial_state();
        model.release(&mut s);
        let a0 = atm.at(cfg.launch.altitude_m);
        let (p0, t0) = (a0.pressure_pa, a0.temperature_k);
        let k_he = cfg.gas.helium_gas_constant_jkgk / cfg.gas.helium_cp_jkgk;
        let k_air = R_AIR_JKGK / cfg.gas.air_cp_jkgk;
        let (mut worst_he, mut worst_air, mut top) = (0.0f64, 0.0f64, 0.0f64);
        let (mut coldest_he, mut slack_steps) = (0.0f64, 0);
        let act = Actuators::default();
        for _ in 0..100_000 {
            model.step(&mut s, &act, cfg.step_s());
            let o = model.outputs(&s, &act);
            if o.regime != Regime::Slack {
                break;
            }
            slack_steps += 1;
            assert_eq!(o.internal_pressure_pa, o.ambient.pressure_pa);
            let ratio = o.internal_pressure_pa / p0;
            let e_he = (o.helium_temperature_k / (t0 * ratio.powf(k_he)) - 1.0).abs();
            let e_air = (o.air_temperature_k / (t0 * ratio.powf(k_air)) - 1.0).abs();
            worst_he = worst_he.max(e_he);
            worst_air = worst_air.max(e_air);
            top = top.max(o.altitude_m);
            coldest_he = coldest_he.min(o.helium_temperature_k - o.ambient.temperature_k);
        }
        println!(
            "adiabats, {name}: {:.0} s slack, highest {top:.0} m; worst relative error T_He \
             {worst_he:.2e}, T_air {worst_air:.2e}; helium down to {coldest_he:.1} K below \
             ambient",
            slack_steps as f64 * cfg.step_s()
        );
        assert!(top_range.contains(&top), "{name}: highest point {top} m");
        assert!(slack_steps > 10_000, "{name}: {slack_steps}");
        assert!(worst_he < 1e-6 && worst_air < 1e-6);
        // Errata: without sun the helium of a slack ascent is colder than the ambient air.
        assert!(coldest_he < -5.0, "{coldest_he}");
    }
}

// ---------------------------------------------------------------------------------------
// Mass
// ---------------------------------------------------------------------------------------

/// Blower schedule of the mass test: inflate into the relief valve, deflate to empty and
/// beyond, refill, and wander.
fn wandering_blower(t: f64) -> f64 {
    match t {
        t if t < 40.0 => 0.5,
        t if t < 200.0 => -0.5,
        t if t < 260.0 => 0.2,
        t if t < 300.0 => -0.1,
        t => 0.3 * (0.05 * t).sin(),
    }
}

#[test]
fn helium_is_conserved_and_air_is_initial_plus_blown_minus_vented() {
    let mut cfg = constant_sun_defaults();
    calm(&mut cfg);
    cfg.envelope.relief_valve.enabled = true;
    cfg.envelope.relief_valve.open_dp_pa = 300.0;
    cfg.envelope.relief_valve.discharge_area_m2 = 0.2;
    let model = Model::new(&cfg);
    let mut s = released_at_float(&model, TABLE1_AIR_KG);
    let air0 = s.ballonet_air_kg();
    let (mut worst, mut min_air, mut empty_steps) = (0.0f64, f64::INFINITY, 0);
    run(&model, &mut s, 6_000, wandering_blower, |st, o| {
        assert_eq!(st.helium_mass_kg, cfg.gas.helium_mass_kg);
        assert_eq!(o.helium_mass_kg, cfg.gas.helium_mass_kg);
        assert_eq!(st.phase, Phase::Flying);
        let balance = air0 + st.blown_air_kg() - st.vented_air_kg();
        worst = worst.max((st.ballonet_air_kg() - balance).abs());
        min_air = min_air.min(st.ballonet_air_kg());
        if st.ballonet_air_kg() == 0.0 {
            empty_steps += 1;
        }
    });
    println!(
        "mass: worst |air - (initial + blown - vented)| = {worst:.1e} kg; vented {:.3} kg; \
         {empty_steps} steps at empty; min air {min_air}",
        s.vented_air_kg()
    );
    assert!(worst < 1e-9);
    assert!(s.vented_air_kg() > 0.1, "the relief valve never opened");
    assert!(
        empty_steps > 100,
        "the schedule never held the ballonet empty"
    );
    assert!(min_air >= 0.0, "negative ballonet air {min_air}");
}

/// Regression: an RK4 step starting just above empty while deflating left a negative
/// ballonet air mass (down to -0.022 kg at 10 Hz and 0.5 kg/s) that then stayed there.
#[test]
fn deflating_to_empty_never_leaves_negative_air() {
    let mut cfg = constant_sun_defaults();
    calm(&mut cfg);
    for rate_hz in [1.0, 10.0, 40.0] {
        cfg.integration.rate_hz = rate_hz;
        let model = Model::new(&cfg);
        let mut s = released_at_float(&model, TABLE1_AIR_KG);
        let n = (60.0 * rate_hz) as usize;
        let mut min_air = f64::INFINITY;
        run(
            &model,
            &mut s,
            n,
            |_| -0.5,
            |st, _| {
                min_air = min_air.min(st.ballonet_air_kg());
                let balance = TABLE1_AIR_KG + st.blown_air_kg() - st.vented_air_kg();
                assert!((st.ballonet_air_kg() - balance).abs() < 1e-12);
            },
        );
        assert_eq!(min_air, 0.0, "{rate_hz} Hz");
        assert!((s.blown_air_kg() + TABLE1_AIR_KG).abs() < 1e-12);
    }
}

// ---------------------------------------------------------------------------------------
// Energy
// ---------------------------------------------------------------------------------------

/// Independent first-law bookkeeping from sampled outputs: heat from Eq 23 (corrected),
/// work as the trapezoid sum of P dV over the gas-law volumes, enthalpy of the separate
/// air streams (blower inflow at ambient temperature, outflows at the ballonet's).
#[derive(Default)]
struct Ledger {
    t: Vec<f64>,
    q_he: Vec<f64>,
    q_air: Vec<f64>,
    h_air: Vec<f64>,
    /// Enthalpy carried by the streams in and out, each counted positive.
    h_gross: Vec<f64>,
    w_he: f64,
    w_air: f64,
    last: Option<(f64, f64, f64)>, // P, V_He, V_air
}

impl Ledger {
    fn sample(&mut self, cfg: &Config, o: &balloon_sim::model::Outputs) {
        let th = &cfg.thermal;
        let (v_he, v_air) = (o.helium_volume_m3, o.ballonet_volume_m3);
        let (t_he, t_air, t_amb) = (
            o.helium_temperature_k,
            o.air_temperature_k,
            o.ambient.temperature_k,
        );
        let v_gas = v_he + v_air;
        let area = v_gas.powf(2.0 / 3.0);
        let t_mean = (t_he * v_he + t_air * v_air) / v_gas;
        let q_ext = th.external_coefficient_wm2k * area * (t_amb - t_mean)
            + th.solar_flux_wm2 * th.absorptivity * area;
        let q_int = th.internal_coefficient_wm2k * v_air.powf(2.0 / 3.0) * (t_air - t_he);
        self.t.push(o.time_s);
        self.q_he.push(q_ext * v_he / v_gas + q_int);
        self.q_air.push(q_ext * v_air / v_gas - q_int);
        let cp = cfg.gas.air_cp_jkgk;
        let inflow = o.blower_flow_kgs.max(0.0);
        let outflow = o.blower_flow_kgs.min(0.0) + o.relief_flow_kgs;
        self.h_air.push(cp * (inflow * t_amb + outflow * t_air));
        self.h_gross.push(cp * (inflow * t_amb - outflow * t_air));
        let p = o.internal_pressure_pa;
        if let Some((p0, vh0, va0)) = self.last {
            self.w_he += 0.5 * (p + p0) * (v_he - vh0);
            self.w_air += 0.5 * (p + p0) * (v_air - va0);
        }
        self.last = Some((p, v_he, v_air));
    }
    fn q_he(&self) -> f64 {
        trapezoid(&self.t, &self.q_he)
    }
    fn q_air(&self) -> f64 {
        trapezoid(&self.t, &self.q_air)
    }
    fn h_air(&self) -> f64 {
        trapezoid(&self.t, &self.h_air)
    }
    fn h_gross(&self) -> f64 {
        trapezoid(&self.t, &self.h_gross)
    }
}

#[test]
fn first_law_closes_for_both_gases_across_the_slack_to_full_switch() {
    let cfg = {
        let mut c = constant_sun_defaults();
        calm(&mut c);
        c
    };
    let model = Model::new(&cfg);
    let mut s = model.initial_state();
    // Slack, 800 m below the ceiling of the Table 1 fill.
    model.place_at(&mut s, 19_000.0, TABLE1_AIR_KG);
    model.release(&mut s);
    let schedule = |t: f64| match t {
        t if t < 40.0 => 0.25,
        t if (300.0..340.0).contains(&t) => -0.2,
        t if (600.0..630.0).contains(&t) => 0.3,
        t if (900.0..950.0).contains(&t) => -0.15,
        _ => 0.0,
    };
    let (u_he0, u_air0) = model.internal_energy_j(&s);
    let mut ledger = Ledger::default();
    ledger.sample(&cfg, &model.outputs(&s, &Actuators::default()));
    let (mut slack, mut full, mut switches, mut last) = (0, 0, 0, Regime::Slack);
    let mut min_air = f64::INFINITY;
    let mut worst = (0.0f64, 0.0f64);
    run(&model, &mut s, 15_000, schedule, |st, o| {
        ledger.sample(&cfg, o);
        match o.regime {
            Regime::Slack => slack += 1,
            Regime::Full => full += 1,
        }
        if o.regime != last {
            switches += 1;
            last = o.regime;
        }
        min_air = min_air.min(st.ballonet_air_kg());
        let [q_he, q_air, w_he, w_air, h_air] = st.energy_accounts_j();
        let (u_he, u_air) = model.internal_energy_j(st);
        let gross_he = q_he.abs() + w_he.abs();
        let gross_air = q_air.abs() + w_air.abs() + h_air.abs();
        worst.0 = worst.0.max((u_he - u_he0 - (q_he - w_he)).abs() / gross_he);
        worst.1 = worst
            .1
            .max((u_air - u_air0 - (q_air - w_air + h_air)).abs() / gross_air);
    });
    let [q_he, q_air, w_he, w_air, h_air] = s.energy_accounts_j();
    let (u_he, u_air) = model.internal_energy_j(&s);
    println!(
        "energy: {slack} slack + {full} full steps, {switches} regime switches, min air \
         {min_air:.2} kg; worst first-law residual / gross: helium {:.1e}, air {:.1e}",
        worst.0, worst.1
    );
    println!(
        "energy: helium dU {:.4e} J = Q {:.4e} - W {:.4e}; air dU {:.4e} = Q {:.4e} - W {:.4e} \
         + H {:.4e}",
        u_he - u_he0,
        q_he,
        w_he,
        u_air - u_air0,
        q_air,
        w_air,
        h_air
    );
    assert!(
        slack > 100 && full > 100 && switches >= 1,
        "{slack} {full} {switches}"
    );
    assert!(min_air > 0.5, "air {min_air} below the heat-capacity floor");
    assert!(worst.0 < 1e-10 && worst.1 < 1e-8, "{worst:?}");

    // Independent: the accounts equal the integrals of the sampled physics (trapezoid sums
    // at the step rate, accurate to ~1e-5 of the gross flows), and the first law closes
    // with the independent integrals alone.
    let rel = |a: f64, b: f64, gross: f64| (a - b).abs() / gross;
    let gross_he = q_he.abs() + w_he.abs();
    let gross_air = q_air.abs() + w_air.abs() + h_air.abs();
    let checks = [
        ("Q_He", rel(q_he, ledger.q_he(), gross_he)),
        ("W_He", rel(w_he, ledger.w_he, gross_he)),
        ("Q_air", rel(q_air, ledger.q_air(), gross_air)),
        ("W_air", rel(w_air, ledger.w_air, gross_air)),
        ("H_air", rel(h_air, ledger.h_air(), gross_air)),
        (
            "dU_He",
            rel(u_he - u_he0, ledger.q_he() - ledger.w_he, gross_he),
        ),
        (
            "dU_air",
            rel(
                u_air - u_air0,
                ledger.q_air() - ledger.w_air + ledger.h_air(),
                gross_air,
            ),
        ),
    ];
    for (name, r) in checks {
        println!("energy: independent {name} residual / gross {r:.1e}");
        assert!(r < 1e-4, "{name}: {r}");
    }
}

/// Regression: with the blower inflating while the relief valve vented, the model treated
/// the net flow as ambient air coming in, so the vented air left with the ambient air's
/// enthalpy instead of the ballonet's own.
#[test]
fn inflating_while_venting_keeps_the_air_streams_apart() {
    let mut cfg = constant_sun_defaults();
    calm(&mut cfg);
    cfg.envelope.relief_valve.enabled = true;
    cfg.envelope.relief_valve.open_dp_pa = 250.0;
    cfg.envelope.relief_valve.discharge_area_m2 = 0.2;
    let model = Model::new(&cfg);
    let mut s = released_at_float(&model, TABLE1_AIR_KG);
    let t_amb = model.atmosphere().at(s.altitude_m()).temperature_k;
    model.set_gas_temperatures(&mut s, t_amb, t_amb + 30.0);
    let (_, u_air0) = model.internal_energy_j(&s);
    let mut ledger = Ledger::default();
    ledger.sample(&cfg, &model.outputs(&s, &Actuators::default()));
    let mut both = 0;
    run(
        &model,
        &mut s,
        1_200,
        |_| 0.5,
        |_, o| {
            ledger.sample(&cfg, o);
            if o.blower_flow_kgs > 0.1 && o.relief_flow_kgs < -0.1 {
                both += 1;
            }
        },
    );
    assert!(both > 100, "blower and valve never ran together ({both})");
    let [_, q_air, _, w_air, h_air] = s.energy_accounts_j();
    // In and out nearly balance: measure against the gross stream enthalpy, not the net.
    let gross = q_air.abs() + w_air.abs() + ledger.h_gross();
    let (_, u_air) = model.internal_energy_j(&s);
    let e_h = (h_air - ledger.h_air()).abs() / ledger.h_gross();
    let e_u = (u_air - u_air0 - (ledger.q_air() - ledger.w_air + ledger.h_air())).abs() / gross;
    println!("streams: {both} steps with both; H residual {e_h:.1e}, dU residual {e_u:.1e}");
    assert!(e_h < 1e-4 && e_u < 1e-4, "{e_h} {e_u}");
}

// ---------------------------------------------------------------------------------------
// Pod oscillation
// ---------------------------------------------------------------------------------------

/// Calm air, no sun, full envelope: the configuration of the small-oscillation tests.
fn quiet(fidelity: Fidelity) -> Config {
    let mut cfg = with_fidelity(constant_sun_defaults(), fidelity);
    calm(&mut cfg);
    no_heat(&mut cfg);
    cfg
}

/// Translational inertia of the balloon (kg) at float: structure, gases and virtual mass.
fn balloon_inertia_kg(cfg: &Config, altitude_m: f64, air_kg: f64) -> f64 {
    let rho = Atmosphere::standard().at(altitude_m).density_kgm3;
    cfg.envelope.structure_mass_kg
        + cfg.gas.helium_mass_kg
        + air_kg
        + cfg.envelope.virtual_mass_coefficient * rho * cfg.envelope.volume_m3
}

#[test]
fn point_mass_pod_period_matches_the_two_body_pendulum() {
    let cfg = quiet(Fidelity::PointMass);
    let model = Model::new(&cfg);
    let h = float_altitude_m(&cfg, TABLE1_AIR_KG);
    let m_balloon = balloon_inertia_kg(&cfg, h, TABLE1_AIR_KG);
    let g = Atmosphere::gravity_mps2(h);
    let (l, m_p) = (cfg.pod.cable_length_m, cfg.pod.mass_kg);
    let analytic = 2.0 * std::f64::consts::PI / ((g / l) * (1.0 + m_p / m_balloon)).sqrt();
    let simple = 2.0 * std::f64::consts::PI * (l / g).sqrt();
    for (name, theta, phi) in [("lateral", 0.0, 0.01), ("forward", 0.01, 0.0)] {
        let mut s = released_at_float(&model, TABLE1_AIR_KG);
        model.set_pod(&mut s, theta, phi, [0.0, 0.0]);
        let (mut t, mut y) = (Vec::new(), Vec::new());
        run(
            &model,
            &mut s,
            600,
            |_| 0.0,
            |st, o| {
                assert_eq!(o.regime, Regime::Full);
                t.push(st.time_s);
                y.push(if phi != 0.0 {
                    o.pod_phi_rad
                } else {
                    o.pod_theta_rad
                });
            },
        );
        let measured = zero_crossing_period_s(&t, &y);
        println!(
            "point-mass {name} pod period: measured {measured:.4} s, two-body analytic \
             {analytic:.4} s (M = {m_balloon:.1} kg, m_p/M = {:.3}), fixed-pivot \
             pendulum {simple:.4} s",
            m_p / m_balloon
        );
        assert!((measured / analytic - 1.0).abs() < 0.02);
        // Sharper than the 2 % asked: the linear two-body mode, to 1e-3.
        assert!(
            (measured / analytic - 1.0).abs() < 1e-3,
            "{measured} {analytic}"
        );
        // ... and distinguishable from a fixed-pivot pendulum.
        assert!((measured / simple - 1.0).abs() > 0.05);
    }
}

/// Small-oscillation modes (periods, s) of the 8-DOF model in one vertical plane, from the
/// linearised Lagrangian in `docs/model.md`: coordinates (x, beta, psi) = balloon
/// translation, balloon tilt, absolute pod angle; x is eliminated (no horizontal force).
fn eight_dof_modes_s(cfg: &Config, altitude_m: f64, air_kg: f64) -> (f64, f64) {
    let g = Atmosphere::gravity_mps2(altitude_m);
    let m0 = balloon_inertia_kg(cfg, altitude_m, air_kg);
    let (ms, rg) = (
        cfg.envelope.structure_mass_kg,
        cfg.envelope.structure_cg_below_centre_m,
    );
    let (mp, l, d) = (
        cfg.pod.mass_kg,
        cfg.pod.cable_length_m,
        cfg.envelope.suspension_offset_m,
    );
    let i_o = cfg.envelope.inertia_kgm2[1];
    let m11 = m0 + mp;
    let (m12, m13) = (ms * rg + mp * d, mp * l);
    let (m22, m23, m33) = (i_o + mp * d * d, mp * d * l, mp * l * l);
    // Reduced mass matrix after eliminating x.
    let a = m22 - m12 * m12 / m11;
    let b = m23 - m12 * m13 / m11;
    let c = m33 - m13 * m13 / m11;
    let (k2, k3) = (g * (ms * rg + mp * d), g * mp * l);
    // det(K - lambda M) = 0: (ac - b^2) lambda^2 - (k2 c + k3 a) lambda + k2 k3 = 0.
    let qa = a * c - b * b;
    let qb = -(k2 * c + k3 * a);
    let qc = k2 * k3;
    let disc = (qb * qb - 4.0 * qa * qc).sqrt();
    let (l1, l2) = ((-qb + disc) / (2.0 * qa), (-qb - disc) / (2.0 * qa));
    let period = |lam: f64| 2.0 * std::f64::consts::PI / lam.sqrt();
    (period(l1), period(l2))
}

#[test]
fn eight_dof_pod_modes_match_the_linearised_three_body_analysis() {
    for damping in [0.0, constant_sun_defaults().envelope.rotational_damping_nms] {
        let mut cfg = quiet(Fidelity::Full8Dof);
        cfg.envelope.rotational_damping_nms = damping;
        let model = Model::new(&cfg);
        let h = float_altitude_m(&cfg, TABLE1_AIR_KG);
        let (fast, slow) = eight_dof_modes_s(&cfg, h, TABLE1_AIR_KG);
        for (name, theta, phi) in [("lateral", 0.0, 0.01), ("forward", 0.01, 0.0)] {
            let mut s = released_at_float(&model, TABLE1_AIR_KG);
            model.set_pod(&mut s, theta, phi, [0.0, 0.0]);
            let mut y = Vec::new();
            run(
                &model,
                &mut s,
                6_000,
                |_| 0.0,
                |_, o| {
                    // Pod offset from the centre of volume, world frame, in the swing plane.
                    let axis = if phi != 0.0 { 1 } else { 0 };
                    y.push(o.pod_ned_m[axis] - o.position_ned_m[axis]);
                },
            );
            let peaks = spectral_peaks(&y, cfg.step_s(), 0.03, 1.0, 0.02);
            let periods: Vec<f64> = peaks.iter().map(|p| 1.0 / p.0).collect();
            println!(
                "8-DOF {name} (rotational damping {damping} N m s): spectral peaks {:?} s; \
                 analytic modes {fast:.3} s and {slow:.3} s",
                periods
                    .iter()
                    .map(|p| (p * 1000.0).round() / 1000.0)
                    .collect::<Vec<_>>()
            );
            if damping == 0.0 {
                // Undamped: both modes, each within 2 % (in practice far closer).
                assert_eq!(periods.len(), 2, "{periods:?}");
                let (mut p_fast, mut p_slow) = (periods[0], periods[1]);
                if p_fast > p_slow {
                    std::mem::swap(&mut p_fast, &mut p_slow);
                }
                assert!((p_fast / fast - 1.0).abs() < 0.02, "{p_fast} vs {fast}");
                assert!((p_slow / slow - 1.0).abs() < 0.02, "{p_slow} vs {slow}");
                assert!((p_fast / fast - 1.0).abs() < 2e-3 && (p_slow / slow - 1.0).abs() < 2e-3);
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Static cable angles (Eq 38, corrected)
// ---------------------------------------------------------------------------------------

#[test]
fn static_cable_angles_match_corrected_eq38_in_a_steady_relative_wind() {
    let (north, east) = (6.0, -4.0);
    for fidelity in [Fidelity::Full8Dof, Fidelity::PointMass] {
        let mut cfg = with_fidelity(constant_sun_defaults(), fidelity);
        cfg.wind.profile = vec![[0.0, north, east]];
        // A draggy pod so that the angles are large (tens of degrees) at 1 km.
        cfg.pod.drag_coefficient = 1.0;
        cfg.pod.reference_area_m2 = 4.0;
        let model = Model::new(&cfg).with_captive_balloon(true);
        let mut s = model.initial_state();
        let h = 1_000.0;
        model.place_at(&mut s, h, TABLE1_AIR_KG);
        model.release(&mut s);
        // 300 s for the swing to damp (the pod's drag damps it within a few periods).
        run(&model, &mut s, 3_000, |_| 0.0, |_, _| {});
        // Settled: the pod no longer moves relative to the (captive, level) balloon.
        let (th0, ph0) = s.pod_angles_rad();
        let mut drift = 0.0f64;
        run(
            &model,
            &mut s,
            10,
            |_| 0.0,
            |st, _| {
                let (th, ph) = st.pod_angles_rad();
                drift = drift.max((th - th0).abs()).max((ph - ph0).abs());
            },
        );
        assert!(drift < 1e-9, "the pod is still swinging: {drift} rad");
        let o = model.outputs(&s, &Actuators::default());
        assert_eq!(o.position_ned_m[2], -h, "the captive balloon moved");
        // Corrected Eq 38: the pod hangs along the external force on it.
        let a = model.atmosphere().at(h);
        let k = 0.5 * a.density_kgm3 * cfg.pod.drag_coefficient * cfg.pod.reference_area_m2;
        let speed = f64::hypot(north, east);
        let f = [
            k * speed * north,
            k * speed * east,
            cfg.pod.mass_kg * a.gravity_mps2,
        ];
        let theta = (-f[0]).atan2(f[1].hypot(f[2]));
        let phi = f[1].atan2(f[2]);
        let tension = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt();
        // The paper's alternative theta form, atan(-X_pL / sqrt(Y_pL^2 + Z_pL^2)) with the
        // cable force X_pL of Eq 12, has the opposite sign (errata).
        let x_pl = -f[0];
        let theta_paper_alt = (-x_pl / f[1].hypot(f[2])).atan();
        println!(
            "static angles ({fidelity:?}, wind N {north} E {east} m/s at {h} m): theta_L \
             {:.5} deg (Eq 38 corrected {:.5}, paper's alternative form {:.5}), phi_L {:.5} \
             deg (Eq 38 {:.5}), tension {:.4} N ({tension:.4})",
            o.pod_theta_rad.to_degrees(),
            theta.to_degrees(),
            theta_paper_alt.to_degrees(),
            o.pod_phi_rad.to_degrees(),
            phi.to_degrees(),
            o.cable_tension_n
        );
        assert!(
            theta < -0.2 && phi < -0.1,
            "angles too small to test: {theta} {phi}"
        );
        assert!(
            (o.pod_theta_rad - theta).abs() < 1e-6,
            "{}",
            o.pod_theta_rad
        );
        assert!((o.pod_phi_rad - phi).abs() < 1e-6, "{}", o.pod_phi_rad);
        assert!((o.cable_tension_n / tension - 1.0).abs() < 1e-6);
        assert!((theta_paper_alt + theta).abs() < 1e-12);
    }
}

// ---------------------------------------------------------------------------------------
// Float
// ---------------------------------------------------------------------------------------

#[test]
fn floats_for_24_hours_just_above_its_ceiling_without_wind_or_blower() {
    let mut cfg = constant_sun_defaults();
    calm(&mut cfg);
    let model = Model::new(&cfg);
    let m = cfg.masses();
    let ceiling = m.ceiling_altitude_m(&cfg.atmosphere, TABLE1_AIR_KG);
    let h = m.float_altitude_m(&cfg.atmosphere, TABLE1_AIR_KG);
    let mut s = released_at_float(&model, TABLE1_AIR_KG);
    let (mut lo, mut hi, mut max_dp) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
    let steps = (24.0 * 3600.0 / cfg.step_s()) as usize;
    run(
        &model,
        &mut s,
        steps,
        |_| 0.0,
        |st, o| {
            assert_eq!(st.phase, Phase::Flying);
            assert_eq!(o.regime, Regime::Full);
            lo = lo.min(o.altitude_m);
            hi = hi.max(o.altitude_m);
            max_dp = max_dp.max(o.dp_pa);
        },
    );
    let o = model.outputs(&s, &Actuators::default());
    println!(
        "float 24 h: ceiling {ceiling:.1} m, float {h:.3} m; altitude in [{:+.2e}, {:+.2e}] m \
         of float; dp max {max_dp:.1} Pa, final {:.1} Pa; superheat {:.3} K",
        lo - h,
        hi - h,
        o.dp_pa,
        o.helium_temperature_k - o.ambient.temperature_k
    );
    assert!(h > ceiling && h - ceiling < 500.0);
    assert!(
        hi - h < 0.01 && h - lo < 0.01,
        "band [{lo}, {hi}] around {h}"
    );
    assert!(max_dp < cfg.envelope.design_dp_limit_pa);
    assert_eq!(s.phase, Phase::Flying);
}

// ---------------------------------------------------------------------------------------
// Step-size convergence
// ---------------------------------------------------------------------------------------

#[test]
fn open_loop_ascent_converges_in_the_step_size() {
    let ascend = |rate_hz: f64| {
        let mut cfg = constant_sun_defaults();
        cfg.integration.rate_hz = rate_hz;
        let mut sim = Simulator::new(&cfg);
        sim.release();
        assert_eq!(sim.advance(10_000.0), Phase::Flying);
        (sim.time_s(), sim.outputs())
    };
    let (t10, a) = ascend(10.0);
    let (t40, b) = ascend(40.0);
    assert!((t10 - 10_000.0).abs() < 1e-6 && (t40 - 10_000.0).abs() < 1e-6);
    let cfg = constant_sun_defaults();
    let m = cfg.masses();
    let float = m.float_altitude_m(&cfg.atmosphere, TABLE1_AIR_KG);
    let dz = a.altitude_m - b.altitude_m;
    println!(
        "step convergence: altitude at 10,000 s {:.4} m (10 Hz) vs {:.4} m (40 Hz): \
         difference {dz:+.2e} m; float altitude {float:.2} m; north {:.1} m",
        a.altitude_m, b.altitude_m, a.position_ned_m[0]
    );
    assert!(dz.abs() < 0.1);
    // The open-loop ascent ends at the float altitude (buoyancy oscillation almost damped).
    assert!((a.altitude_m - float).abs() < 5.0, "{}", a.altitude_m);
}

// ---------------------------------------------------------------------------------------
// Burst
// ---------------------------------------------------------------------------------------

#[test]
fn inflating_past_the_burst_pressure_ends_the_flight_without_panicking() {
    let mut cfg = constant_sun_defaults();
    calm(&mut cfg);
    let model = Model::new(&cfg);
    let mut s = released_at_float(&model, TABLE1_AIR_KG);
    let act = Actuators {
        blower_cmd_kgs: 0.5,
    };
    let mut burst_at = None;
    for _ in 0..6_000 {
        if model.step(&mut s, &act, cfg.step_s()) == Phase::Burst {
            burst_at = Some(s.time_s);
            break;
        }
    }
    let t = burst_at.expect("never burst");
    let o = model.outputs(&s, &act);
    println!("burst: after {t:.1} s of inflation at dp {:.1} Pa", o.dp_pa);
    assert!(o.dp_pa > cfg.envelope.burst_dp_pa && o.dp_pa < cfg.envelope.burst_dp_pa + 10.0);
    let frozen = s.x;
    for _ in 0..100 {
        assert_eq!(model.step(&mut s, &act, cfg.step_s()), Phase::Burst);
    }
    assert_eq!(s.x, frozen);
    assert!((s.time_s - t - 10.0).abs() < 1e-9);
    let o = model.outputs(&s, &act);
    assert_eq!(o.phase, Phase::Burst);
    assert!(o.altitude_m.is_finite() && o.dp_pa.is_finite());
}

// ---------------------------------------------------------------------------------------
// Launch acceleration and virtual mass
// ---------------------------------------------------------------------------------------

/// At release the vertical acceleration is the free lift over the total inertia, the
/// virtual mass included: a = L_free g / (m_s + m_He + m_air + m_p + C_vm rho V_gas).
/// (Errata: the paper's reported 0.28 m/s^2 corresponds to C_vm near 0.25, not its 0.5.)
#[test]
fn launch_acceleration_is_free_lift_over_total_inertia_with_virtual_mass() {
    for c_vm in [0.5, 0.25] {
        let mut cfg = constant_sun_defaults();
        calm(&mut cfg);
        cfg.envelope.virtual_mass_coefficient = c_vm;
        let model = Model::new(&cfg);
        let mut s = model.initial_state();
        model.release(&mut s);
        let o = model.outputs(&s, &Actuators::default());
        let h = cfg.launch.altitude_m;
        let a = Atmosphere::standard().at(h);
        let m = cfg.masses();
        let free_lift_n = m.slack_free_lift_kg(&Atmosphere::standard(), h) * a.gravity_mps2;
        let v_gas = o.helium_volume_m3 + o.ballonet_volume_m3;
        let inertia = cfg.envelope.structure_mass_kg
            + cfg.gas.helium_mass_kg
            + cfg.gas.initial_ballonet_air_kg
            + cfg.pod.mass_kg
            + c_vm * a.density_kgm3 * v_gas;
        let expected_up = free_lift_n / inertia;
        let up = -o.acceleration_ned_mps2[2];
        println!(
            "launch acceleration with C_vm = {c_vm}: {up:.4} m/s^2 up (free lift {:.3} kg, \
             inertia {inertia:.1} kg; paper: 0.28)",
            free_lift_n / a.gravity_mps2
        );
        assert!(
            (up / expected_up - 1.0).abs() < 1e-9,
            "{up} vs {expected_up}"
        );
        assert!(
            o.acceleration_ned_mps2[0].abs() < 1e-12 && o.acceleration_ned_mps2[1].abs() < 1e-12
        );
    }
}

/// Regression: the work account skipped P dV whenever the ballonet was exactly empty, so
/// the first air blown back into an empty ballonet did no work on the account (an RK4
/// stage taken at zero mass with the flow already positive).
#[test]
fn work_account_counts_air_blown_into_an_empty_ballonet() {
    let mut cfg = constant_sun_defaults();
    calm(&mut cfg);
    cfg.integration.rate_hz = 1.0;
    let model = Model::new(&cfg);
    let mut s = released_at_float(&model, TABLE1_AIR_KG);
    run(&model, &mut s, 40, |_| -0.5, |_, _| {});
    assert_eq!(s.ballonet_air_kg(), 0.0);
    let w0 = s.energy_accounts_j()[3];
    let o = model.outputs(&s, &Actuators::default());
    let (mut p_prev, mut v_prev, mut pdv) = (o.internal_pressure_pa, o.ballonet_volume_m3, 0.0);
    run(
        &model,
        &mut s,
        6,
        |_| 0.5,
        |_, o| {
            pdv += 0.5 * (o.internal_pressure_pa + p_prev) * (o.ballonet_volume_m3 - v_prev);
            p_prev = o.internal_pressure_pa;
            v_prev = o.ballonet_volume_m3;
        },
    );
    let w = s.energy_accounts_j()[3] - w0;
    println!("refill from empty: W_air account {w:.1} J, trapezoid P dV {pdv:.1} J");
    assert!(s.ballonet_air_kg() > 0.5);
    assert!((w / pdv - 1.0).abs() < 1e-3, "{w} vs {pdv}");
}
