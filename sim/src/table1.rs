//! The paper's Table 1 recomputed from first principles (US Standard Atmosphere 1976 at
//! geometric altitude, ideal gases at ambient temperature, one air gas constant).
//!
//! Each row carries the paper's value, ours, and why they differ where they do. The
//! verification test bounds each difference; `balloon-sim table1` prints the table that
//! `docs/model.md` shows.

use serde::Serialize;

use crate::atmosphere::{Atmosphere, R_AIR_JKGK};
use crate::config::Config;

#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub quantity: &'static str,
    pub unit: &'static str,
    pub paper: f64,
    pub computed: f64,
    /// Whether the value is an input of the model (then computed == configured value).
    pub input: bool,
    pub note: &'static str,
}

impl Row {
    /// Relative difference computed vs paper.
    pub fn relative_difference(&self) -> f64 {
        (self.computed - self.paper) / self.paper
    }
}

/// Table 1 for a configuration (the paper's values are constants of the paper).
pub fn table1(cfg: &Config) -> Vec<Row> {
    let atm = Atmosphere::standard();
    let m = cfg.masses();
    let h0 = cfg.launch.altitude_m;
    let a0 = atm.at(h0);
    let v_he0 = m.slack_helium_volume_m3(&atm, h0);
    let v_air0 = cfg.gas.initial_ballonet_air_kg * R_AIR_JKGK * a0.temperature_k / a0.pressure_pa;
    let rho_he0 = a0.pressure_pa / (m.helium_gas_constant_jkgk * a0.temperature_k);
    let diameter = 2.0 * (3.0 * cfg.envelope.volume_m3 / (4.0 * std::f64::consts::PI)).cbrt();
    vec![
        Row {
            quantity: "Initial altitude",
            unit: "m",
            paper: 10.0,
            computed: h0,
            input: true,
            note: "input",
        },
        Row {
            quantity: "Diameter of the balloon",
            unit: "m",
            paper: 15.0,
            computed: diameter,
            input: false,
            note: "equivalent sphere of V = 1280 m^3 is 13.5 m; a 15 m sphere holds 1767 m^3",
        },
        Row {
            quantity: "Cable length",
            unit: "m",
            paper: 7.5,
            computed: cfg.pod.cable_length_m,
            input: true,
            note: "input",
        },
        Row {
            quantity: "Initial pod position z (d + L)",
            unit: "m",
            paper: 14.5,
            computed: cfg.envelope.suspension_offset_m + cfg.pod.cable_length_m,
            input: true,
            note: "input: suspension offset d = 7 m",
        },
        Row {
            quantity: "Gravity centre z",
            unit: "m",
            paper: 4.0,
            computed: cfg.envelope.structure_cg_below_centre_m,
            input: true,
            note: "input: structure centre of gravity below the centre of volume",
        },
        Row {
            quantity: "Total volume",
            unit: "m^3",
            paper: 1280.0,
            computed: cfg.envelope.volume_m3,
            input: true,
            note: "input",
        },
        Row {
            quantity: "Initial helium mass",
            unit: "kg",
            paper: 15.5,
            computed: cfg.gas.helium_mass_kg,
            input: true,
            note: "input",
        },
        Row {
            quantity: "Initial ballonet mass (neutral, full, at 20 km)",
            unit: "kg",
            paper: 5.546,
            computed: m.neutral_air_kg(&atm, 20_000.0),
            input: false,
            note: "rho(20 km) V - m_He - m_struc - m_p; the paper's value fits a slightly \
                   lower density (geopotential 20 km gives 4.5 kg, so neither base matches \
                   exactly: Table 1 is rounded)",
        },
        Row {
            quantity: "Helium volume at 10 m",
            unit: "m^3",
            paper: 91.82,
            computed: v_he0,
            input: false,
            note: "m_He R_He T / P at 10 m; the paper's R_He = 2078.6 explains 0.06 %, the \
                   other 0.12 % is not reproducible (the paper's gross lift follows from it)",
        },
        Row {
            quantity: "Ballonet volume at 10 m",
            unit: "m^3",
            paper: 4.5317,
            computed: v_air0,
            input: false,
            note: "m_air R_air T / P at 10 m",
        },
        Row {
            quantity: "Residual pressure difference at 20 km",
            unit: "Pa",
            paper: 200.0,
            computed: m.equilibrium_dp_pa(&atm, 20_000.0),
            input: false,
            note: "equilibrium dp of a full neutral envelope, T/V (m_He (R_He - R_air) - \
                   m_fixed R_air): independent of the air mass; a small difference of large \
                   terms: the paper's R_air = 286.7 and R_He = 2078.6 give 202.7 Pa, its 200",
        },
        Row {
            quantity: "Maximum pressure difference",
            unit: "Pa",
            paper: 500.0,
            computed: cfg.envelope.design_dp_limit_pa,
            input: true,
            note: "input",
        },
        Row {
            quantity: "Structural mass",
            unit: "kg",
            paper: 62.7,
            computed: cfg.envelope.structure_mass_kg,
            input: true,
            note: "input (Table 1; the text says 63 kg)",
        },
        Row {
            quantity: "Pod mass",
            unit: "kg",
            paper: 30.0,
            computed: cfg.pod.mass_kg,
            input: true,
            note: "input",
        },
        Row {
            quantity: "Buoyancy at 10 m (helium gross lift)",
            unit: "kg",
            paper: 96.875,
            computed: (a0.density_kgm3 - rho_he0) * v_he0,
            input: false,
            note: "(rho - rho_He) V_He at 10 m: displaced air minus helium mass; the paper's \
                   value is rho(10 m) times its own 91.82 m^3 minus 15.5 kg",
        },
        Row {
            quantity: "Lift at 10 m (free lift)",
            unit: "kg",
            paper: 4.1164,
            computed: m.slack_free_lift_kg(&atm, h0),
            input: false,
            note: "gross lift - m_struc - m_p; ballonet air adds nothing in the slack regime. \
                   A 4 kg difference of ~110 kg terms: the helium volume's -0.18 % is a few \
                   % here. The paper's 4.1164 does not follow from its own 96.875 - 62.7 - 30 = \
                   4.175",
        },
        Row {
            quantity: "Maximum flow rate of the blower",
            unit: "kg/s",
            paper: 0.5,
            computed: cfg.blower.max_flow_kgs,
            input: true,
            note: "input",
        },
    ]
}

/// Markdown rendering of the table.
pub fn to_markdown(rows: &[Row]) -> String {
    let mut s = String::from(
        "| quantity | unit | paper | computed | difference | note |\n|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {:.4} | {:+.2} % | {} |\n",
            r.quantity,
            r.unit,
            r.paper,
            r.computed,
            100.0 * r.relative_difference(),
            r.note
        ));
    }
    s
}
