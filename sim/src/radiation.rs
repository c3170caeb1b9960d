//! The radiation balance of the envelope film ([`crate::config::ThermalModel::Radiation`]):
//! what the sun, the Earth and the sky give the film, what the film emits, what it loses to
//! the ambient air by free and forced convection, and what it passes to the gases inside by
//! natural convection. Pure functions of the state and the held [`Sky`]; the model
//! integrates the film temperature with the gases (`docs/model.md`, section 5b, has every
//! term with its source).
//!
//! Geometry: the gas is a sphere of the current gas volume V_gas, radius
//! `r = (3 V_gas / 4 pi)^(1/3)`, surface `A_s = 4 pi r^2` (both radiation and convection) and
//! cross-section `A_p = pi r^2` (the direct beam). The film's heat capacity is that of the
//! whole envelope film (`areal mass x specific heat x` the design sphere's area), constant.
//!
//! Terms (W, positive into the film):
//! - direct sun `alpha_s S A_p` (S: [`Sky::direct_flux_wm2`]);
//! - albedo `alpha_s a S_g sin(e) F A_s` (the sunlit ground and clouds below as a diffuse
//!   disc of view factor F, lit by the ground-level beam S_g at elevation e);
//! - Earth infrared `eps E_up F A_s` and sky infrared `eps E_down (1 - F) A_s`;
//! - emission `-eps sigma T_f^4 A_s` (outer face only: the inner faces see one another);
//! - convection to the ambient air `-h_ext A_s (T_f - T_amb)`;
//! - convection to the gases `-h_int A_s (T_f - T_gas)`, shared by helium and air in
//!   proportion to their volumes.
//!
//! Known limitations: one film temperature (no sunlit and shaded halves); no diffuse sky
//! light; the gases are transparent (no gas emission or absorption); the slack balloon is
//! a smaller sphere, not a folded envelope; the albedo and the Earth's infrared are uniform
//! below the balloon.

use serde::Serialize;

use crate::atmosphere::AmbientState;
use crate::config::RadiationConfig;
use crate::sky::Sky;
use balloon_physics::sun::EARTH_MEAN_RADIUS_M;

/// Stefan-Boltzmann constant, W/(m^2 K^4) (CODATA 2018, exact in SI).
pub const STEFAN_BOLTZMANN: f64 = 5.670_374_419e-8;
/// Sea-level pressure of the Kreith-Kreider infrared transmittance, Pa.
const P0_PA: f64 = 101_325.0;

/// The film's heat flows at one instant, W (positive into the film unless named a loss).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct FilmFlows {
    /// Solar power absorbed (direct plus albedo), W.
    pub absorbed_solar_w: f64,
    /// Infrared absorbed from the Earth and the sky, W.
    pub absorbed_ir_w: f64,
    /// Infrared emitted by the outer face, W (a loss, >= 0).
    pub emitted_w: f64,
    /// Convected from the film to the ambient air, W (a loss; negative when the air is warmer).
    pub convected_w: f64,
    /// Convected from the film to the gases inside, W.
    pub to_gas_w: f64,
    /// External convection coefficient, W/(m^2 K).
    pub h_ext_wm2k: f64,
    /// Internal (film-gas) convection coefficient, W/(m^2 K).
    pub h_int_wm2k: f64,
}

impl FilmFlows {
    /// Net heat into the film, W: what raises its temperature.
    pub fn net_w(&self) -> f64 {
        self.absorbed_solar_w + self.absorbed_ir_w
            - self.emitted_w
            - self.convected_w
            - self.to_gas_w
    }
}

/// View factor from a sphere at `altitude_m` to the Earth below: the fraction of the
/// sphere's surface radiation that reaches the Earth's disc, `(1 - cos(theta)) / 2` with
/// `sin(theta) = R / (R + h)` (EarthSHAB `radiation.py`; 0.5 at the ground, 0.46 at 20 km).
pub fn earth_view_factor(altitude_m: f64) -> f64 {
    let s = EARTH_MEAN_RADIUS_M / (EARTH_MEAN_RADIUS_M + altitude_m.max(0.0));
    0.5 * (1.0 - (1.0 - s * s).max(0.0).sqrt())
}

/// Upwelling infrared from the Earth at ambient pressure `pressure_pa`, W/m^2: the ground
/// (and clouds) as a gray body seen through the air below, Kreith & Kreider's transmittance
/// `tau = 1.716 - (exp(-0.65 p / p0) + exp(-0.095 p / p0)) / 2` (EarthSHAB `get_earth_IR`).
/// Above the cloud deck the emitting temperature is the cloud-weighted mean of the ground's
/// and the clouds'.
pub fn earth_ir_wm2(
    cfg: &RadiationConfig,
    altitude_m: f64,
    pressure_pa: f64,
    cloud_top_k: f64,
) -> f64 {
    let x = pressure_pa / P0_PA;
    let tau = 1.716 - 0.5 * ((-0.65 * x).exp() + (-0.095 * x).exp());
    let t_emit = if altitude_m < cfg.cloud_altitude_m {
        cfg.ground_temperature_k
    } else {
        cfg.ground_temperature_k * (1.0 - cfg.cloud_fraction) + cloud_top_k * cfg.cloud_fraction
    };
    tau * cfg.ground_emissivity * STEFAN_BOLTZMANN * t_emit.powi(4)
}

/// Downwelling (sky) infrared at `altitude_m`, W/m^2: EarthSHAB's `get_sky_IR`,
/// `max(300 - 0.03 h, floor)` with h in m and the floor [`RadiationConfig::sky_ir_floor_wm2`].
pub fn sky_ir_wm2(cfg: &RadiationConfig, altitude_m: f64) -> f64 {
    (300.0 - 0.03 * altitude_m).max(cfg.sky_ir_floor_wm2)
}

/// Effective albedo under the balloon: the ground's where it sees no cloud, the clouds'
/// over the cloud fraction (above the cloud deck), as EarthSHAB's `get_reflected_SI`.
pub fn albedo(cfg: &RadiationConfig, altitude_m: f64) -> f64 {
    let f = cfg.cloud_fraction;
    if altitude_m < cfg.cloud_altitude_m {
        (1.0 - f) * cfg.ground_albedo
    } else {
        (1.0 - f) * (1.0 - f) * cfg.ground_albedo + cfg.cloud_albedo * f
    }
}

/// Dynamic viscosity of air, Pa s (Sutherland's law, as EarthSHAB `get_viscocity`).
pub fn air_viscosity_pas(t_k: f64) -> f64 {
    1.458e-6 * t_k.powf(1.5) / (t_k + 110.4)
}

/// Thermal conductivity of air, W/(m K) (EarthSHAB `get_conduction`: 0.0241 (T/273.15)^0.9).
pub fn air_conductivity_wmk(t_k: f64) -> f64 {
    0.0241 * (t_k / 273.15).powf(0.9)
}

/// Dynamic viscosity of helium, Pa s: 1.865e-5 (T / 273.15)^0.7 (a power-law fit to the
/// kinetic-theory values tabulated by Petersen 1970, within 2 % from 150 to 400 K).
pub fn helium_viscosity_pas(t_k: f64) -> f64 {
    1.865e-5 * (t_k / 273.15).powf(0.7)
}

/// Thermal conductivity of helium, W/(m K): 0.1422 (T / 273.15)^0.7 (the same fit).
pub fn helium_conductivity_wmk(t_k: f64) -> f64 {
    0.1422 * (t_k / 273.15).powf(0.7)
}

/// External convection coefficient, W/(m^2 K): free and forced convection from a sphere of
/// diameter `d_m` at `t_film_k` in air `amb` moving at `air_speed_mps` relative to it, the
/// larger Nusselt number of the two (EarthSHAB `get_Nu_ext`):
/// free `Nu = 2 + 0.6 Ra^(1/4)` (Ra < 1.5e8), else `0.1 Ra^0.34`;
/// forced `Nu = 2 + 0.47 Re^(1/2) Pr^(1/3)` (Re < 5e4), else `(0.0262 Re^0.8 - 615) Pr^(1/3)`;
/// `h = Nu k / d`, air properties at the film temperature (free) and ambient (forced).
pub fn external_h_wm2k(
    amb: &AmbientState,
    t_film_k: f64,
    d_m: f64,
    air_speed_mps: f64,
    cp_air: f64,
) -> f64 {
    external_h_with(
        amb,
        &AmbientAirProperties::at(amb.temperature_k, cp_air),
        t_film_k,
        d_m,
        air_speed_mps,
        cp_air,
    )
}

/// The ambient-temperature air properties of the forced-convection term of
/// [`external_h_wm2k`]: functions of the ambient temperature alone, which is the same at
/// every RK4 stage in the isothermal layers where the balloon floats (11-20 km), so the
/// model keeps the last set ([`crate::model::Model`]) instead of three `powf`/`cbrt`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AmbientAirProperties {
    /// The ambient temperature they are for, K.
    pub temperature_k: f64,
    /// Air specific heat they are for, J/(kg K).
    pub cp_air: f64,
    /// Viscosity at that temperature, Pa s.
    pub viscosity_pas: f64,
    /// Cube root of the Prandtl number there.
    pub prandtl_cbrt: f64,
}

impl AmbientAirProperties {
    pub fn at(temperature_k: f64, cp_air: f64) -> Self {
        let mu_a = air_viscosity_pas(temperature_k);
        let pr_a = mu_a * cp_air / air_conductivity_wmk(temperature_k);
        Self {
            temperature_k,
            cp_air,
            viscosity_pas: mu_a,
            prandtl_cbrt: pr_a.cbrt(),
        }
    }

    /// Whether these are the properties at exactly this temperature and specific heat.
    pub fn is_for(&self, temperature_k: f64, cp_air: f64) -> bool {
        self.temperature_k.to_bits() == temperature_k.to_bits()
            && self.cp_air.to_bits() == cp_air.to_bits()
    }
}

/// [`external_h_wm2k`] with the ambient air properties given (`forced.is_for` the
/// ambient temperature and `cp_air`).
fn external_h_with(
    amb: &AmbientState,
    forced: &AmbientAirProperties,
    t_film_k: f64,
    d_m: f64,
    air_speed_mps: f64,
    cp_air: f64,
) -> f64 {
    let t_a = amb.temperature_k;
    let t_avg = 0.5 * (t_a + t_film_k);
    let mu_avg = air_viscosity_pas(t_avg);
    let k_avg = air_conductivity_wmk(t_avg);
    let rho_avg = amb.pressure_pa / (crate::atmosphere::R_AIR_JKGK * t_avg);
    let nu_kin = mu_avg / rho_avg;
    let pr_avg = mu_avg * cp_air / k_avg;
    let ra = pr_avg * amb.gravity_mps2 * (t_film_k - t_a).abs() * d_m.powi(3)
        / (t_avg * nu_kin * nu_kin);
    let nu_free = if ra < 1.5e8 {
        2.0 + 0.6 * ra.powf(0.25)
    } else {
        0.1 * ra.powf(0.34)
    };
    let re = amb.density_kgm3 * air_speed_mps.abs() * d_m / forced.viscosity_pas;
    let nu_forced = if re < 5e4 {
        2.0 + 0.47 * re.sqrt() * forced.prandtl_cbrt
    } else {
        (0.0262 * re.powf(0.8) - 615.0) * forced.prandtl_cbrt
    };
    nu_free.max(nu_forced) * k_avg / d_m
}

/// Internal (film to gas) natural convection coefficient, W/(m^2 K), for turbulent natural
/// convection in a closed sphere, `h = 0.13 k (rho^2 g |dT| Pr / (T mu^2))^(1/3)` (EarthSHAB
/// `get_q_int`), with helium's properties at the mean of film and gas temperatures and its
/// density at the internal pressure.
pub fn internal_h_wm2k(
    p_in_pa: f64,
    t_film_k: f64,
    t_gas_k: f64,
    g: f64,
    r_he: f64,
    cp_he: f64,
) -> f64 {
    let t_avg = 0.5 * (t_film_k + t_gas_k);
    let mu = helium_viscosity_pas(t_avg);
    let k = helium_conductivity_wmk(t_avg);
    let rho = p_in_pa / (r_he * t_avg);
    let pr = mu * cp_he / k;
    let inside = rho * rho * g * (t_film_k - t_gas_k).abs() * pr / (t_gas_k * mu * mu);
    0.13 * k * inside.cbrt()
}

/// Everything [`film_flows`] needs about the instant.
#[derive(Debug, Clone, Copy)]
pub struct FilmInputs<'a> {
    pub altitude_m: f64,
    pub ambient: &'a AmbientState,
    pub sky: &'a Sky,
    /// Ambient temperature at the cloud deck, K (the clouds' emitting temperature).
    pub cloud_top_k: f64,
    pub v_gas_m3: f64,
    pub t_film_k: f64,
    /// Volume-weighted mean gas temperature, K.
    pub t_gas_k: f64,
    pub p_in_pa: f64,
    /// Air speed relative to the balloon, m/s.
    pub air_speed_mps: f64,
    pub cp_air: f64,
    pub r_he: f64,
    pub cp_he: f64,
    /// [`AmbientAirProperties::at`] the ambient temperature and `cp_air` (kept by the
    /// caller across evaluations at the same temperature).
    pub ambient_air: AmbientAirProperties,
}

/// The film's heat flows (module doc).
pub fn film_flows(cfg: &RadiationConfig, i: &FilmInputs) -> FilmFlows {
    let r = (3.0 * i.v_gas_m3 / (4.0 * std::f64::consts::PI)).cbrt();
    let a_p = std::f64::consts::PI * r * r;
    let a_s = 4.0 * a_p;
    let f = earth_view_factor(i.altitude_m);
    let sky = i.sky;
    let sin_e = sky.sun_elevation_deg.to_radians().sin().max(0.0);
    let solar_in = sky.direct_flux_wm2 * a_p
        + albedo(cfg, i.altitude_m) * sky.ground_direct_flux_wm2 * sin_e * f * a_s;
    let ir_in = (earth_ir_wm2(cfg, i.altitude_m, i.ambient.pressure_pa, i.cloud_top_k) * f
        + sky_ir_wm2(cfg, i.altitude_m) * (1.0 - f))
        * a_s;
    let eps = cfg.film_ir_emissivity;
    let h_ext = cfg.external_convection_scale
        * external_h_with(
            i.ambient,
            &i.ambient_air,
            i.t_film_k,
            2.0 * r,
            i.air_speed_mps,
            i.cp_air,
        );
    let h_int = cfg.internal_convection_scale
        * internal_h_wm2k(
            i.p_in_pa,
            i.t_film_k,
            i.t_gas_k,
            i.ambient.gravity_mps2,
            i.r_he,
            i.cp_he,
        );
    FilmFlows {
        absorbed_solar_w: cfg.film_solar_absorptivity * solar_in,
        absorbed_ir_w: eps * ir_in,
        emitted_w: eps * STEFAN_BOLTZMANN * i.t_film_k.powi(4) * a_s,
        convected_w: h_ext * a_s * (i.t_film_k - i.ambient.temperature_k),
        to_gas_w: h_int * a_s * (i.t_film_k - i.t_gas_k),
        h_ext_wm2k: h_ext,
        h_int_wm2k: h_int,
    }
}
