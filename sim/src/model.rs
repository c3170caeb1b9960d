//! The vehicle model: coupled thermodynamics of the helium cell and the air ballonet, the
//! blower, and the 8-DOF motion of the balloon rigid body with the pod on its cable.
//!
//! Frames (fixed once for the whole project): the world frame is local NED (x north,
//! y east, z down) with its origin at sea level below the launch point, so that
//! `altitude_m = -position_ned_m.z`. The body frame is FRD with its origin at the centre of
//! volume of the envelope; the suspension point is `s = [0, 0, d]` in body axes. Pod angles
//! follow the paper's Eq 1: the pod sits at `s + l` with
//! `l = [-L sin(theta_L), L cos(theta_L) sin(phi_L), L cos(theta_L) cos(phi_L)]` (body axes).
//!
//! Thermodynamics: both cells share one internal pressure `P_in` (the ballonet membrane
//! carries no load). The envelope is *slack* when the gases at ambient pressure would fill
//! less than the envelope volume V (then `P_in = P_amb`), and *full* otherwise (then
//! `V_He + V_air = V` and `P_in = (m_He R_He T_He + m_air R_air T_air) / V`). The regime is a
//! function of the state, `P_in = max(P_amb, P_full)`, so switching is exact and cannot
//! chatter. Gas temperatures follow the first law in enthalpy form,
//! `m c_p dT/dt = Q + V dP_in/dt + mdot_in c_p (T_in - T)`; in the full regime `dP_in/dt`
//! follows from the two energy equations and the gas law (a coupled 2x2 system, solved in
//! closed form below).
//!
//! Motion: Newton-Euler for the balloon (about its centre of volume, with the structure's
//! centre of gravity below it) and for the pod as a point mass, coupled by the cable
//! tension T along the cable; the inextensible cable is the constraint that makes the pod's
//! two angles the only extra degrees of freedom. The accelerations and T solve one linear
//! system (9x9 for the 8-DOF model, 6x6 for the point-mass reduction). See `docs/model.md`.

use std::cell::Cell;
use std::sync::Arc;

use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector2, Vector3, Vector4};
use serde::Serialize;

use crate::atmosphere::{AmbientState, Atmosphere, R_AIR_JKGK};
use crate::config::ThermalModel;
use crate::config::{Config, Fidelity};
use crate::power::{self, Battery, PowerInputs};
use crate::radiation::{AmbientAirProperties, FilmFlows, FilmInputs};
use crate::sky::Sky;
use crate::weather::perturbation::WindPerturbation;
use crate::weather::{AirPoint, Sample, WeatherData};
use crate::wind::WindProfile;
use balloon_physics::utc::Utc;

/// Below this ballonet air mass (kg) the air temperature equation uses this mass as its
/// heat capacity, so that an almost empty ballonet does not make the step stiff.
const MIN_AIR_HEAT_CAPACITY_MASS_KG: f64 = 0.5;

/// Cross-section of the sphere of volume V over V^(2/3): pi (3 / (4 pi))^(2/3) = 1.20899.
const EQUIVALENT_SPHERE_AREA_PER_V23: f64 = 1.208_993_965_512_352_3;

/// Number of integrated state variables.
pub const N: usize = 32;

/// Indices of the integrated state vector.
mod ix {
    pub const POS: usize = 0; // 0..3 position NED, m
    pub const VEL: usize = 3; // 3..6 velocity of the centre of volume, NED, m/s
    pub const QUAT: usize = 6; // 6..10 attitude body->NED, (w, x, y, z)
    pub const OMEGA: usize = 10; // 10..13 body rates FRD, rad/s
    pub const POD_ANG: usize = 13; // theta_L, phi_L, rad
    pub const POD_RATE: usize = 15; // theta_L dot, phi_L dot, rad/s
    pub const T_HE: usize = 17; // K
    pub const T_AIR: usize = 18; // K
    pub const M_AIR: usize = 19; // kg
    pub const FLOW: usize = 20; // actual blower mass flow, kg/s (+ inflates)
    pub const BLOWN: usize = 21; // integrated blower flow, kg
    pub const VENTED: usize = 22; // integrated relief-valve flow, kg (>= 0)
    pub const Q_HE: usize = 23; // integrated heat into helium, J
    pub const Q_AIR: usize = 24; // integrated heat into ballonet air, J
    pub const W_HE: usize = 25; // integrated work done by helium, integral of P dV, J
    pub const W_AIR: usize = 26; // integrated work done by ballonet air, J
    pub const H_AIR: usize = 27; // integrated enthalpy carried in (+) / out (-) with air, J
    pub const T_FILM: usize = 28; // envelope film temperature, K (radiation model)
    pub const E_ABSORBED: usize = 29; // integrated solar + infrared absorbed by the film, J
    pub const E_EMITTED: usize = 30; // integrated infrared emitted by the film, J
    pub const E_CONVECTED: usize = 31; // integrated film -> ambient air convection, J
}

pub type StateVector = SVector<f64, N>;

/// Commands the model accepts, held constant over a step (zero-order hold).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Actuators {
    /// Commanded blower mass flow, kg/s; positive inflates the ballonet. Clamped to the
    /// blower's limit by the model.
    pub blower_cmd_kgs: f64,
}

/// Envelope regime.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Regime {
    Slack,
    Full,
}

/// How the flight is going.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Held at the launch site until released.
    Held,
    Flying,
    /// Back on the ground (pod at ground level).
    Landed,
    /// The envelope burst: the flight is over, the state is frozen.
    Burst,
    /// Flight terminated: the pod falls under its parachute (`crate::descent`); the
    /// 8-DOF state is frozen at the cut. Ends in [`Phase::Landed`] when the pod lands.
    Descending,
}

/// The full simulated state.
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    pub time_s: f64,
    pub x: StateVector,
    /// Helium mass, kg: constant (no valve on the helium cell).
    pub helium_mass_kg: f64,
    pub phase: Phase,
    /// Gust velocity added to the profile wind, NED m/s (held over a step).
    pub gust_ned_mps: Vector3<f64>,
    /// The sun seen from the balloon, held between updates ([`crate::sky`]).
    pub sky: Sky,
    /// The battery and the power accounts ([`crate::power`]), stepped after each model step.
    pub power: Battery,
}

impl State {
    pub fn altitude_m(&self) -> f64 {
        -self.x[ix::POS + 2]
    }
    pub fn position_ned_m(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(ix::POS).into()
    }
    pub fn velocity_ned_mps(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(ix::VEL).into()
    }
    pub fn attitude(&self) -> UnitQuaternion<f64> {
        quat_of(&self.x)
    }
    pub fn body_rates_rps(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(ix::OMEGA).into()
    }
    pub fn pod_angles_rad(&self) -> (f64, f64) {
        (self.x[ix::POD_ANG], self.x[ix::POD_ANG + 1])
    }
    pub fn helium_temperature_k(&self) -> f64 {
        self.x[ix::T_HE]
    }
    pub fn air_temperature_k(&self) -> f64 {
        self.x[ix::T_AIR]
    }
    pub fn ballonet_air_kg(&self) -> f64 {
        self.x[ix::M_AIR]
    }
    pub fn blower_flow_kgs(&self) -> f64 {
        self.x[ix::FLOW]
    }
    /// Integrated blower flow since launch, kg.
    pub fn blown_air_kg(&self) -> f64 {
        self.x[ix::BLOWN]
    }
    /// Integrated relief-valve outflow since launch, kg.
    pub fn vented_air_kg(&self) -> f64 {
        self.x[ix::VENTED]
    }
    /// Envelope film temperature, K (radiation model; stays at its launch value otherwise).
    pub fn film_temperature_k(&self) -> f64 {
        self.x[ix::T_FILM]
    }
    /// The film's energy accounts (J, radiation model; 0 otherwise): absorbed (solar and
    /// infrared), emitted, convected to the ambient air.
    pub fn film_accounts_j(&self) -> [f64; 3] {
        [
            self.x[ix::E_ABSORBED],
            self.x[ix::E_EMITTED],
            self.x[ix::E_CONVECTED],
        ]
    }
    /// Energy accounts (J): heat into helium, heat into air, work by helium, work by air,
    /// enthalpy carried into the ballonet with the air flows.
    pub fn energy_accounts_j(&self) -> [f64; 5] {
        [
            self.x[ix::Q_HE],
            self.x[ix::Q_AIR],
            self.x[ix::W_HE],
            self.x[ix::W_AIR],
            self.x[ix::H_AIR],
        ]
    }
}

fn quat_of(x: &StateVector) -> UnitQuaternion<f64> {
    UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
        x[ix::QUAT],
        x[ix::QUAT + 1],
        x[ix::QUAT + 2],
        x[ix::QUAT + 3],
    ))
}

/// Everything observable about the vehicle at one instant (derived from the state).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Outputs {
    pub time_s: f64,
    pub phase: Phase,
    pub regime: Regime,
    pub altitude_m: f64,
    pub position_ned_m: [f64; 3],
    pub velocity_ned_mps: [f64; 3],
    pub acceleration_ned_mps2: [f64; 3],
    /// Euler angles roll, pitch, yaw, rad.
    pub attitude_rpy_rad: [f64; 3],
    pub body_rates_rps: [f64; 3],
    pub ambient: AmbientState,
    pub wind_ned_mps: [f64; 3],
    pub internal_pressure_pa: f64,
    /// Internal minus ambient pressure, Pa (both cells).
    pub dp_pa: f64,
    pub helium_volume_m3: f64,
    pub ballonet_volume_m3: f64,
    pub helium_temperature_k: f64,
    pub air_temperature_k: f64,
    pub helium_mass_kg: f64,
    pub ballonet_air_kg: f64,
    pub blower_flow_kgs: f64,
    pub relief_flow_kgs: f64,
    /// Buoyancy rho V_gas g, N.
    pub buoyancy_n: f64,
    /// Weight of balloon, gases and pod, N.
    pub weight_n: f64,
    /// Vertical aerodynamic force on balloon and pod, N, positive up.
    pub drag_up_n: f64,
    /// Buoyancy minus weight, N (positive = lighter than air).
    pub net_lift_n: f64,
    pub cable_tension_n: f64,
    pub pod_theta_rad: f64,
    pub pod_phi_rad: f64,
    /// Pod position relative to the centre of volume, body axes, m.
    pub pod_body_m: [f64; 3],
    /// Pod position in the world frame, m.
    pub pod_ned_m: [f64; 3],
    /// Specific force on the pod (cable pull plus drag, per pod mass), body axes FRD,
    /// m/s^2: what an accelerometer in the pod reads (about (0, 0, -g) hanging still).
    pub pod_specific_force_frd_mps2: [f64; 3],
    /// Simulated UTC, s since the Unix epoch (launch UTC + `time_s`).
    pub utc_unix_s: f64,
    /// Topocentric sun elevation at the balloon, deg (no refraction; held for up to
    /// [`crate::sky::SKY_UPDATE_PERIOD_S`]).
    pub sun_elevation_deg: f64,
    /// Sun azimuth, deg clockwise from north.
    pub sun_azimuth_deg: f64,
    /// Direct solar flux normal to the beam at the balloon, W/m^2.
    pub direct_flux_wm2: f64,
    /// Envelope film temperature, K (NaN with the constant thermal model).
    pub film_temperature_k: f64,
    /// The film's heat flows (all 0 with the constant thermal model).
    pub film: FilmFlows,
    /// Battery state of charge, [0, 1].
    pub battery_soc: f64,
    /// Battery terminal voltage, V.
    pub battery_voltage_v: f64,
    /// Battery current of the last step, A, positive discharging.
    pub battery_current_a: f64,
    /// Panel output of the last step, W.
    pub solar_power_w: f64,
    /// Avionics load of the last step, W.
    pub avionics_power_w: f64,
    /// Blower electrical power of the last step, W.
    pub blower_power_w: f64,
    /// Blower electrical energy since launch, J.
    pub blower_energy_j: f64,
    /// The empty battery has disconnected the blower.
    pub blower_unpowered: bool,
}

/// Rates and algebraic quantities from one evaluation of the equations.
#[derive(Debug, Clone, Copy)]
struct Evaluation {
    dx: StateVector,
    regime: Regime,
    ambient: AmbientState,
    wind_ned: Vector3<f64>,
    p_in: f64,
    v_he: f64,
    v_air: f64,
    relief_kgs: f64,
    buoyancy_n: f64,
    weight_n: f64,
    drag_up_n: f64,
    tension_n: f64,
    pod_body: Vector3<f64>,
    pod_specific_force_body: Vector3<f64>,
    film: FilmFlows,
}

/// The thermodynamic part of one evaluation ([`Model::thermodynamics`]): the state of the
/// gases (regime, internal pressure, volumes, the clamped air mass) and the rates of the
/// thermal, air-mass, blower and energy-account states. Units are in the names.
#[derive(Debug, Clone, Copy)]
struct Thermo {
    regime: Regime,
    /// Internal pressure of both cells, Pa.
    p_in_pa: f64,
    /// Helium volume, m^3.
    v_he_m3: f64,
    /// Ballonet air volume, m^3.
    v_air_m3: f64,
    /// Gas volume `v_he_m3 + v_air_m3`, m^3.
    v_gas_m3: f64,
    /// Ballonet air mass clamped at zero, kg.
    air_mass_kg: f64,
    /// `V_gas^(2/3)`, m^2: the area scale of the heat flows (Eq 23) and of the drag.
    area_m2: f64,
    /// Helium temperature rate, K/s.
    dt_he_k_per_s: f64,
    /// Ballonet air temperature rate, K/s.
    dt_air_k_per_s: f64,
    /// Ballonet air mass rate (blower plus relief valve), kg/s.
    mdot_air_kgs: f64,
    /// Rate of the blower's flow state (first-order lag to the command), kg/s^2.
    d_flow_kgs2: f64,
    /// Actual blower flow, kg/s (+ inflates; zero when deflating an empty ballonet).
    blower_kgs: f64,
    /// Relief-valve flow, kg/s (<= 0).
    relief_kgs: f64,
    /// Heat flow into the helium, W.
    q_he_w: f64,
    /// Heat flow into the ballonet air, W.
    q_air_w: f64,
    /// Work rate of the helium, `P dV/dt`, W.
    work_he_w: f64,
    /// Work rate of the ballonet air, `P dV/dt`, W.
    work_air_w: f64,
    /// Enthalpy carried into (+) / out of (-) the ballonet with the air flows, W.
    enthalpy_air_w: f64,
    /// The film's heat flows and its temperature rate, K/s (radiation model; zero else).
    film: FilmFlows,
    dt_film_k_per_s: f64,
}

impl Thermo {
    /// Writes the rates of the thermodynamic states (temperatures, air mass, blower flow,
    /// flow and energy accounts) into `dx`.
    fn write_rates(&self, dx: &mut StateVector) {
        dx[ix::T_HE] = self.dt_he_k_per_s;
        dx[ix::T_AIR] = self.dt_air_k_per_s;
        dx[ix::M_AIR] = self.mdot_air_kgs;
        dx[ix::FLOW] = self.d_flow_kgs2;
        dx[ix::BLOWN] = self.blower_kgs;
        dx[ix::VENTED] = -self.relief_kgs;
        dx[ix::Q_HE] = self.q_he_w;
        dx[ix::Q_AIR] = self.q_air_w;
        dx[ix::W_HE] = self.work_he_w;
        dx[ix::W_AIR] = self.work_air_w;
        dx[ix::H_AIR] = self.enthalpy_air_w;
        dx[ix::T_FILM] = self.dt_film_k_per_s;
        dx[ix::E_ABSORBED] = self.film.absorbed_solar_w + self.film.absorbed_ir_w;
        dx[ix::E_EMITTED] = self.film.emitted_w;
        dx[ix::E_CONVECTED] = self.film.convected_w;
    }
}

/// The motion part of one evaluation ([`Model::motion`]): the forces reported in the
/// outputs and the rates of the 8-DOF motion states (all zero except the cable tension
/// unless flying). Units are in the names.
#[derive(Debug, Clone, Copy)]
struct Motion {
    /// Rate of the position, NED, m/s (the velocity of the centre of volume).
    position_rate_ned_mps: Vector3<f64>,
    /// Acceleration of the centre of volume, NED, m/s^2.
    accel_ned_mps2: Vector3<f64>,
    /// Rate of the attitude quaternion (w, x, y, z), 1/s.
    quat_rate_wxyz_per_s: Vector4<f64>,
    /// Angular acceleration, body FRD, rad/s^2.
    alpha_body_rps2: Vector3<f64>,
    /// Pod angle rates (theta_L, phi_L), rad/s.
    pod_angle_rate_rps: Vector2<f64>,
    /// Pod angle accelerations (theta_L, phi_L), rad/s^2.
    pod_angle_accel_rps2: Vector2<f64>,
    /// Wind at the centre of volume (profile plus gust), NED, m/s.
    wind_ned_mps: Vector3<f64>,
    /// Buoyancy `rho V_gas g`, N.
    buoyancy_n: f64,
    /// Weight of balloon, gases and pod, N.
    weight_n: f64,
    /// Vertical aerodynamic force on balloon and pod, N, positive up.
    drag_up_n: f64,
    /// Cable tension, N.
    tension_n: f64,
    /// Pod position relative to the centre of volume, body axes, m.
    pod_body_m: Vector3<f64>,
    /// Specific force on the pod (non-gravitational force per pod mass: cable pull plus
    /// aerodynamic drag), body axes FRD, m/s^2: what an accelerometer in the pod reads.
    pod_specific_force_body_mps2: Vector3<f64>,
}

impl Motion {
    /// Writes the rates of the motion states (position, velocity, attitude, body rates,
    /// pod angles and their rates) into `dx`.
    fn write_rates(&self, dx: &mut StateVector) {
        dx.fixed_rows_mut::<3>(ix::POS)
            .copy_from(&self.position_rate_ned_mps);
        dx.fixed_rows_mut::<3>(ix::VEL)
            .copy_from(&self.accel_ned_mps2);
        dx.fixed_rows_mut::<4>(ix::QUAT)
            .copy_from(&self.quat_rate_wxyz_per_s);
        dx.fixed_rows_mut::<3>(ix::OMEGA)
            .copy_from(&self.alpha_body_rps2);
        dx.fixed_rows_mut::<2>(ix::POD_ANG)
            .copy_from(&self.pod_angle_rate_rps);
        dx.fixed_rows_mut::<2>(ix::POD_RATE)
            .copy_from(&self.pod_angle_accel_rps2);
    }
}

/// The vehicle model: parameters plus the equations. Stateless (but for two memos, of
/// [`Model::outputs`] for the next step and of the ambient air properties, which change
/// no result); see [`State`].
#[derive(Debug, Clone)]
pub struct Model {
    pub cfg: Config,
    pub wind: WindProfile,
    atm: Atmosphere,
    /// A weather file's data (`[weather]`), replacing `atm` and `wind` as the truth.
    weather: Option<Arc<WeatherData>>,
    /// Time of t = 0 in the weather's time, s (`weather.start_offset_s`).
    weather_start_s: f64,
    /// Forecast error added to the weather file's winds (`[weather.perturbation]`).
    perturbation: Option<WindPerturbation>,
    r_he: f64,
    cp_he: f64,
    cp_air: f64,
    /// Structure centre of gravity in body axes, m.
    structure_cg_body: Vector3<f64>,
    suspension_body: Vector3<f64>,
    inertia: Matrix3<f64>,
    /// Captive balloon: see [`Model::with_captive_balloon`].
    captive_balloon: bool,
    /// Ambient temperature at the cloud deck, K (the clouds' infrared).
    cloud_top_k: f64,
    /// Heat capacity of the envelope film, J/K (radiation model).
    film_capacity_jk: f64,
    /// The evaluation made by the last [`Model::outputs`], kept for the next
    /// [`Model::step`]: a closed loop asks for the outputs at the state that the step then
    /// starts from, and when nothing that the equations read has changed in between (the
    /// same [`EvaluationInputs`], bit for bit: no new command, no sky update) the step's
    /// first RK4 stage is that evaluation. Taken (cleared) by every step. It cannot change
    /// a result: a hit is the same pure function of the same inputs. (Changing the public
    /// `cfg` between `outputs` and `step` is not detected: build a new model instead. The
    /// `Cell`s make a model `Send` but not `Sync`: each run, batch runs too, has its own.)
    last_outputs_evaluation: Cell<Option<(EvaluationInputs, StateVector)>>,
    /// The last [`AmbientAirProperties`] computed ([`Model::ambient_air_properties`]): a
    /// memo of a pure function of the ambient temperature, which changes no result.
    last_ambient_air: Cell<Option<AmbientAirProperties>>,
}

/// What [`Model::evaluate`] reads besides the model itself, for the memo of
/// [`Model::outputs`] → [`Model::step`]; compared bit for bit (NaN equals NaN, 0 is not -0).
#[derive(Debug, Clone, Copy)]
struct EvaluationInputs {
    time_s: f64,
    x: StateVector,
    helium_mass_kg: f64,
    phase: Phase,
    gust_ned_mps: Vector3<f64>,
    sky: Sky,
    blower_cmd_kgs: f64,
}

impl EvaluationInputs {
    fn of(state: &State, x: &StateVector, act: &Actuators) -> Self {
        Self {
            time_s: state.time_s,
            x: *x,
            helium_mass_kg: state.helium_mass_kg,
            phase: state.phase,
            gust_ned_mps: state.gust_ned_mps,
            sky: state.sky,
            blower_cmd_kgs: act.blower_cmd_kgs,
        }
    }

    fn same_bits(&self, other: &Self) -> bool {
        fn eq(a: &[f64], b: &[f64]) -> bool {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
        }
        let (s, o) = (&self.sky, &other.sky);
        self.phase == other.phase
            && s.above_horizon == o.above_horizon
            && eq(
                &[
                    self.time_s,
                    self.helium_mass_kg,
                    self.blower_cmd_kgs,
                    s.computed_at_s,
                    s.sun_elevation_deg,
                    s.sun_azimuth_deg,
                    s.direct_flux_wm2,
                    s.ground_direct_flux_wm2,
                ],
                &[
                    other.time_s,
                    other.helium_mass_kg,
                    other.blower_cmd_kgs,
                    o.computed_at_s,
                    o.sun_elevation_deg,
                    o.sun_azimuth_deg,
                    o.direct_flux_wm2,
                    o.ground_direct_flux_wm2,
                ],
            )
            && eq(self.x.as_slice(), other.x.as_slice())
            && eq(self.gust_ned_mps.as_slice(), other.gust_ned_mps.as_slice())
    }
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

impl Model {
    pub fn new(cfg: &Config) -> Self {
        let e = &cfg.envelope;
        Self {
            cfg: cfg.clone(),
            wind: WindProfile::new(&cfg.wind.profile),
            atm: cfg.atmosphere,
            weather: cfg.weather.data.clone(),
            weather_start_s: cfg.weather.start_offset_s,
            perturbation: cfg
                .weather
                .data
                .as_ref()
                .and_then(|_| WindPerturbation::new(&cfg.weather.perturbation)),
            r_he: cfg.gas.helium_gas_constant_jkgk,
            cp_he: cfg.gas.helium_cp_jkgk,
            cp_air: cfg.gas.air_cp_jkgk,
            structure_cg_body: Vector3::new(0.0, 0.0, e.structure_cg_below_centre_m),
            suspension_body: Vector3::new(0.0, 0.0, e.suspension_offset_m),
            inertia: Matrix3::from_diagonal(&Vector3::from(e.inertia_kgm2)),
            captive_balloon: false,
            cloud_top_k: cfg
                .atmosphere
                .at(cfg.thermal.radiation.cloud_altitude_m)
                .temperature_k,
            film_capacity_jk: {
                let r = &cfg.thermal.radiation;
                let radius = (3.0 * e.volume_m3 / (4.0 * std::f64::consts::PI)).cbrt();
                4.0 * std::f64::consts::PI
                    * radius
                    * radius
                    * r.film_areal_mass_kgm2
                    * r.film_specific_heat_jkgk
            },
            last_outputs_evaluation: Cell::new(None),
            last_ambient_air: Cell::new(None),
        }
    }

    /// Heat capacity of the envelope film, J/K: areal mass x specific heat x the area of
    /// the design sphere.
    pub fn film_heat_capacity_jk(&self) -> f64 {
        self.film_capacity_jk
    }

    /// A captive balloon (as on a tether or a test rig): its translational and angular
    /// accelerations are held at zero, so it keeps its velocity, rates and attitude, while
    /// the pod swings freely on its cable under gravity, drag and the cable tension. Used to
    /// put the pod in a steady relative wind (the static cable angles of Eq 38, corrected).
    pub fn with_captive_balloon(mut self, captive: bool) -> Self {
        self.captive_balloon = captive;
        self
    }

    /// The standard-day atmosphere of the configuration (`[atmosphere]`). With a weather
    /// file the truth is [`Model::air_at`]; this stays the configured day (what statics
    /// and tests that know no weather use).
    pub fn atmosphere(&self) -> &Atmosphere {
        &self.atm
    }

    /// The weather file's data, if the run has one.
    pub fn weather(&self) -> Option<&WeatherData> {
        self.weather.as_deref()
    }

    /// The air at a world-frame position (NED about the launch point, m) and sim time
    /// (s): the weather file's, or the configured atmosphere and wind table (evaluated at
    /// the altitude only, as before weather files existed). Gusts are not included.
    pub fn air_at(&self, time_s: f64, position_ned_m: &Vector3<f64>) -> Sample {
        let altitude_m = -position_ned_m.z;
        match &self.weather {
            None => Sample {
                ambient: self.atm.at(altitude_m),
                wind_ned_mps: self.wind.at(altitude_m),
                outside: false,
            },
            Some(w) => {
                let mut s = w.sample(&self.air_point(time_s, position_ned_m));
                if let Some(p) = &self.perturbation {
                    s.wind_ned_mps += p.at(position_ned_m, time_s);
                }
                s
            }
        }
    }

    /// The wind alone at a position and time (cheaper than [`Model::air_at`] for the
    /// built-in table), NED m/s.
    pub fn wind_at(&self, time_s: f64, position_ned_m: &Vector3<f64>) -> Vector3<f64> {
        match &self.weather {
            None => self.wind.at(-position_ned_m.z),
            Some(_) => self.air_at(time_s, position_ned_m).wind_ned_mps,
        }
    }

    /// Latitude, longitude, altitude and weather time of a world-frame point.
    pub fn air_point(&self, time_s: f64, position_ned_m: &Vector3<f64>) -> AirPoint {
        let l = &self.cfg.launch;
        let (latitude_deg, longitude_deg) = crate::sensors::lat_lon_deg(
            l.latitude_deg,
            l.longitude_deg,
            position_ned_m.x,
            position_ned_m.y,
        );
        AirPoint {
            latitude_deg,
            longitude_deg,
            altitude_m: -position_ned_m.z,
            time_s: self.weather_start_s + time_s,
        }
    }

    /// The vehicle at the launch site, held, gases at ambient temperature, pod hanging.
    pub fn initial_state(&self) -> State {
        let h0 = self.cfg.launch.altitude_m;
        let amb = self.air_at(0.0, &Vector3::new(0.0, 0.0, -h0)).ambient;
        let mut x = StateVector::zeros();
        x[ix::POS + 2] = -h0;
        x[ix::QUAT] = 1.0;
        x[ix::T_HE] = amb.temperature_k;
        x[ix::T_AIR] = amb.temperature_k;
        x[ix::T_FILM] = amb.temperature_k;
        x[ix::M_AIR] = self.cfg.gas.initial_ballonet_air_kg;
        let mut state = State {
            time_s: 0.0,
            x,
            helium_mass_kg: self.cfg.gas.helium_mass_kg,
            phase: Phase::Held,
            gust_ned_mps: Vector3::zeros(),
            sky: Sky::night(0.0),
            power: Battery::new(&self.cfg.power),
        };
        state.sky = self.sky_of(&state);
        state
    }

    /// UTC at simulation time `time_s`.
    pub fn utc_at(&self, time_s: f64) -> Utc {
        self.cfg.launch.utc.plus_s(time_s)
    }

    /// The sky seen from the balloon's current position and time (computed now, not held).
    pub fn sky_of(&self, state: &State) -> Sky {
        let l = &self.cfg.launch;
        let pos = state.position_ned_m();
        let (lat, lon) = crate::sensors::lat_lon_deg(l.latitude_deg, l.longitude_deg, pos.x, pos.y);
        let h = state.altitude_m();
        Sky::at(
            state.time_s,
            self.utc_at(state.time_s),
            lat,
            lon,
            h,
            self.atm.at(h).pressure_pa,
            self.atm.at(l.ground_altitude_m).pressure_pa,
        )
    }

    /// The air properties of the forced-convection term at the ambient temperature
    /// `t_amb_k`: the last ones computed if they are for the same temperature (bit for
    /// bit), else computed now and kept.
    fn ambient_air_properties(&self, t_amb_k: f64) -> AmbientAirProperties {
        match self.last_ambient_air.get() {
            Some(p) if p.is_for(t_amb_k, self.cp_air) => p,
            _ => {
                let p = AmbientAirProperties::at(t_amb_k, self.cp_air);
                self.last_ambient_air.set(Some(p));
                p
            }
        }
    }

    /// Gas state from temperatures and masses: (regime, P_in, V_He, V_air).
    fn gas_state(&self, state: &State, x: &StateVector, p_amb: f64) -> (Regime, f64, f64, f64) {
        let m_air = x[ix::M_AIR].max(0.0);
        let nrt_he = state.helium_mass_kg * self.r_he * x[ix::T_HE];
        let nrt_air = m_air * R_AIR_JKGK * x[ix::T_AIR];
        let p_full = (nrt_he + nrt_air) / self.cfg.envelope.volume_m3;
        let (regime, p_in) = if p_full > p_amb {
            (Regime::Full, p_full)
        } else {
            (Regime::Slack, p_amb)
        };
        (regime, p_in, nrt_he / p_in, nrt_air / p_in)
    }

    /// The right-hand side of the model equations: the thermodynamics, then the motion
    /// (which needs the gas masses and volumes), assembled into one state derivative.
    fn evaluate(&self, state: &State, x: &StateVector, act: &Actuators) -> Evaluation {
        let altitude_m = -x[ix::POS + 2];
        let air = self.air_at(state.time_s, &x.fixed_rows::<3>(ix::POS).into());
        let amb = air.ambient;
        let thermo = self.thermodynamics(state, x, act, &amb);
        let motion = self.motion(state, x, altitude_m, &air, &thermo);
        let mut dx = StateVector::zeros();
        thermo.write_rates(&mut dx);
        motion.write_rates(&mut dx);
        Evaluation {
            dx,
            regime: thermo.regime,
            ambient: amb,
            wind_ned: motion.wind_ned_mps,
            p_in: thermo.p_in_pa,
            v_he: thermo.v_he_m3,
            v_air: thermo.v_air_m3,
            relief_kgs: thermo.relief_kgs,
            buoyancy_n: motion.buoyancy_n,
            weight_n: motion.weight_n,
            drag_up_n: motion.drag_up_n,
            tension_n: motion.tension_n,
            pod_body: motion.pod_body_m,
            pod_specific_force_body: motion.pod_specific_force_body_mps2,
            film: thermo.film,
        }
    }

    /// The thermodynamics of the two cells at one instant (see [`Thermo`]): the gas regime
    /// and internal pressure, the blower lag and relief valve, the heat flows of Eq 23, the
    /// gas temperature rates (the coupled energy equations) and the energy-account rates.
    /// Reads the gas states, the blower flow state and, for the slack regime's `dP/dt`,
    /// the vertical velocity; `amb` is the atmosphere at the centre of volume.
    fn thermodynamics(
        &self,
        state: &State,
        x: &StateVector,
        act: &Actuators,
        amb: &AmbientState,
    ) -> Thermo {
        let cfg = &self.cfg;
        let (rho, g, p_amb, t_amb) = (
            amb.density_kgm3,
            amb.gravity_mps2,
            amb.pressure_pa,
            amb.temperature_k,
        );
        let moving = state.phase == Phase::Flying;

        // ---- Gases ----
        let m_he = state.helium_mass_kg;
        let m_air = x[ix::M_AIR].max(0.0);
        let (t_he, t_air) = (x[ix::T_HE], x[ix::T_AIR]);
        let (regime, p_in, v_he, v_air) = self.gas_state(state, x, p_amb);
        let v_gas = v_he + v_air;
        let dp = p_in - p_amb;

        // ---- Blower and relief valve ----
        let max_flow = cfg.blower.max_flow_kgs;
        let cmd = act.blower_cmd_kgs.clamp(-max_flow, max_flow);
        let cmd = if cmd.is_finite() { cmd } else { 0.0 };
        let flow_state = x[ix::FLOW];
        let d_flow = (cmd - flow_state) / cfg.blower.time_constant_s;
        // No deflation below empty.
        let blower_kgs = if m_air <= 0.0 && flow_state < 0.0 {
            0.0
        } else {
            flow_state
        };
        let rv = &cfg.envelope.relief_valve;
        let relief_kgs = if rv.enabled && dp > rv.open_dp_pa && m_air > 0.0 {
            let rho_air_in = p_in / (R_AIR_JKGK * t_air);
            -rv.discharge_area_m2 * (2.0 * rho_air_in * (dp - rv.open_dp_pa)).sqrt()
        } else {
            0.0
        };
        let mdot_air = blower_kgs + relief_kgs;
        // Inflow brings ambient air's enthalpy; outflow carries the ballonet air's own.
        // The streams are kept apart: the blower inflating while the valve vents is ambient
        // air in *and* ballonet air out, not a net inflow of ambient air.
        let inflow_kgs = blower_kgs.max(0.0);
        let outflow_kgs = blower_kgs.min(0.0) + relief_kgs;

        // ---- Heat (Eq 23, areas from the current gas volume) ----
        let th = &cfg.thermal;
        // V^(2/3) as the square of a cube root: cheaper than powf, used three times (twice
        // here, once more for the drag reference area in `motion`).
        let cbrt_v_gas = v_gas.cbrt();
        let area = cbrt_v_gas * cbrt_v_gas;
        let t_mean = (t_he * v_he + t_air * v_air) / v_gas;
        let (q_ext, film, dt_film) = match th.model {
            ThermalModel::Constant => (
                th.external_coefficient_wm2k * area * (t_amb - t_mean)
                    + th.solar_flux_wm2 * th.absorptivity * area,
                FilmFlows::default(),
                0.0,
            ),
            ThermalModel::Radiation => {
                let altitude_m = -x[ix::POS + 2];
                let v: Vector3<f64> = if moving {
                    x.fixed_rows::<3>(ix::VEL).into()
                } else {
                    Vector3::zeros()
                };
                let air = self.wind.at(altitude_m) + state.gust_ned_mps - v;
                let film = crate::radiation::film_flows(
                    &th.radiation,
                    &FilmInputs {
                        altitude_m,
                        ambient: amb,
                        sky: &state.sky,
                        cloud_top_k: self.cloud_top_k,
                        v_gas_m3: v_gas,
                        t_film_k: x[ix::T_FILM],
                        t_gas_k: t_mean,
                        p_in_pa: p_in,
                        air_speed_mps: air.norm(),
                        cp_air: self.cp_air,
                        r_he: self.r_he,
                        cp_he: self.cp_he,
                        ambient_air: self.ambient_air_properties(t_amb),
                    },
                );
                (film.to_gas_w, film, film.net_w() / self.film_capacity_jk)
            }
        };
        let cbrt_v_air = v_air.cbrt();
        let q_int = th.internal_coefficient_wm2k * cbrt_v_air * cbrt_v_air * (t_air - t_he);
        let q_he = q_ext * v_he / v_gas + q_int;
        let q_air = q_ext * v_air / v_gas - q_int;

        // ---- Vertical velocity (the slack regime's pressure rate) ----
        let vz_down = if moving { x[ix::VEL + 2] } else { 0.0 };

        // ---- Temperatures and internal pressure ----
        let c_he = m_he * self.cp_he;
        let c_air = m_air.max(MIN_AIR_HEAT_CAPACITY_MASS_KG) * self.cp_air;
        let a_he = q_he / c_he;
        let b_he = v_he / c_he;
        let a_air = (q_air + inflow_kgs * self.cp_air * (t_amb - t_air)) / c_air;
        let b_air = v_air / c_air;
        let dp_in_dt = match regime {
            // Slack: the internal pressure is the ambient one at the moving balloon.
            Regime::Slack => rho * g * vz_down,
            // Full: V dP/dt = R_He m_He dT_He/dt + R_air (m_air dT_air/dt + mdot T_air).
            Regime::Full => {
                let v = cfg.envelope.volume_m3;
                (self.r_he * m_he * a_he + R_AIR_JKGK * (m_air * a_air + mdot_air * t_air))
                    / (v - self.r_he * m_he * b_he - R_AIR_JKGK * m_air * b_air)
            }
        };
        let dt_he = a_he + b_he * dp_in_dt;
        let dt_air = a_air + b_air * dp_in_dt;
        // Volume rates for the work accounts: V = m R T / P. (Also at an empty ballonet:
        // air blown into it makes volume at R T / P per kg.)
        let dv_he = v_he * (dt_he / t_he - dp_in_dt / p_in);
        let dv_air =
            R_AIR_JKGK * (mdot_air * t_air + m_air * dt_air) / p_in - v_air * dp_in_dt / p_in;

        Thermo {
            regime,
            p_in_pa: p_in,
            v_he_m3: v_he,
            v_air_m3: v_air,
            v_gas_m3: v_gas,
            air_mass_kg: m_air,
            area_m2: area,
            dt_he_k_per_s: dt_he,
            dt_air_k_per_s: dt_air,
            mdot_air_kgs: mdot_air,
            d_flow_kgs2: d_flow,
            blower_kgs,
            relief_kgs,
            q_he_w: q_he,
            q_air_w: q_air,
            work_he_w: p_in * dv_he,
            film,
            dt_film_k_per_s: dt_film,
            work_air_w: p_in * dv_air,
            enthalpy_air_w: self.cp_air * (inflow_kgs * t_amb + outflow_kgs * t_air),
        }
    }

    /// The 8-DOF motion at one instant (see [`Motion`]): the forces on the balloon
    /// (weight, buoyancy, drag) and on the pod, and the Newton-Euler system with the cable
    /// constraint solved for the accelerations and the cable tension (captive, 8-DOF or
    /// point-mass form; nothing moves unless flying). Takes the gas masses and volumes from
    /// `thermo`; `air` is the air at the centre of volume, at `altitude_m`.
    fn motion(
        &self,
        state: &State,
        x: &StateVector,
        altitude_m: f64,
        air: &Sample,
        thermo: &Thermo,
    ) -> Motion {
        let cfg = &self.cfg;
        let (rho, g) = (air.ambient.density_kgm3, air.ambient.gravity_mps2);
        let moving = state.phase == Phase::Flying;
        let m_he = state.helium_mass_kg;
        let m_air = thermo.air_mass_kg;
        let v_gas = thermo.v_gas_m3;

        // ---- Velocities ----
        let vel: Vector3<f64> = x.fixed_rows::<3>(ix::VEL).into();

        // ---- Forces ----
        let wind = air.wind_ned_mps + state.gust_ned_mps;
        // Equivalent-sphere area pi r^2 with r = (3 V / 4 pi)^(1/3): pi^(1/3) (3/4)^(2/3) V^(2/3).
        let s_ref = EQUIVALENT_SPHERE_AREA_PER_V23 * thermo.area_m2;
        let e = &cfg.envelope;
        let m_body = e.structure_mass_kg + m_he + m_air;
        let m_added = e.virtual_mass_coefficient * rho * v_gas;
        let m_pod = cfg.pod.mass_kg;
        let down = Vector3::new(0.0, 0.0, 1.0);
        let buoyancy = rho * v_gas * g;
        let v_rel = wind - vel;
        let f_drag_b = 0.5 * rho * e.drag_coefficient * s_ref * v_rel.norm() * v_rel;
        let f_balloon = m_body * g * down - buoyancy * down + f_drag_b;

        let q = quat_of(x);
        let rot = q.to_rotation_matrix().into_inner(); // body -> NED
        let rot_t = rot.transpose();
        let omega: Vector3<f64> = if cfg.integration.fidelity == Fidelity::Full8Dof {
            x.fixed_rows::<3>(ix::OMEGA).into()
        } else {
            Vector3::zeros()
        };
        let (th_l, ph_l) = (x[ix::POD_ANG], x[ix::POD_ANG + 1]);
        let (thd, phd) = (x[ix::POD_RATE], x[ix::POD_RATE + 1]);
        let len = cfg.pod.cable_length_m;
        let (st, ct, sp, cp) = (th_l.sin(), th_l.cos(), ph_l.sin(), ph_l.cos());
        let l_vec = Vector3::new(-len * st, len * ct * sp, len * ct * cp);
        let a_l = SMatrix::<f64, 3, 2>::new(
            -len * ct,
            0.0,
            -len * st * sp,
            len * ct * cp,
            -len * st * cp,
            -len * ct * sp,
        );
        // Second-derivative terms of l (Eq 3 with its typo corrected: theta_dot phi_dot).
        let b_l = Vector3::new(
            len * st * thd * thd,
            -len * ct * sp * thd * thd
                - 2.0 * len * st * cp * thd * phd
                - len * ct * sp * phd * phd,
            -len * ct * cp * thd * thd + 2.0 * len * st * sp * thd * phd
                - len * ct * cp * phd * phd,
        );
        let p_body = self.suspension_body + l_vec;
        let pdot_body = a_l * Vector2::new(thd, phd);
        let e_body = l_vec / len; // unit vector suspension -> pod
        let e_world = rot * e_body;
        let v_pod = vel + rot * (pdot_body + omega.cross(&p_body));
        let pos: Vector3<f64> = x.fixed_rows::<3>(ix::POS).into();
        let pod_ned = Vector3::new(pos.x, pos.y, -altitude_m) + rot * p_body;
        let wind_pod = self.wind_at(state.time_s, &pod_ned) + state.gust_ned_mps;
        let v_rel_p = wind_pod - v_pod;
        let f_drag_p = 0.5
            * rho
            * cfg.pod.drag_coefficient
            * cfg.pod.reference_area_m2
            * v_rel_p.norm()
            * v_rel_p;
        let f_pod = m_pod * g * down + f_drag_p;

        // Attitude quaternion rate (w, x, y, z) at the body rates.
        let quat_rate = || {
            let qd = q.quaternion() * nalgebra::Quaternion::from_imag(omega) * 0.5;
            Vector4::new(qd.w, qd.i, qd.j, qd.k)
        };
        let tension;
        let accel;
        let alpha;
        let pod_accel;
        let quat_dot;
        if !moving {
            // Held or landed: no motion; the cable carries the pod's weight.
            tension = m_pod * g;
            accel = Vector3::zeros();
            alpha = Vector3::zeros();
            pod_accel = Vector2::zeros();
            quat_dot = Vector4::zeros();
        } else if self.captive_balloon {
            // The pod rows of the systems below with a_O = 0 and alpha = 0.
            // Unknowns [theta_dd, phi_dd, T].
            let mut a = Matrix3::<f64>::zeros();
            a.fixed_view_mut::<3, 2>(0, 0).copy_from(&(m_pod * a_l));
            a.set_column(2, &e_body);
            let b = rot_t * f_pod
                - m_pod
                    * (omega.cross(&omega.cross(&p_body)) + 2.0 * omega.cross(&pdot_body) + b_l);
            let z = a.lu().solve(&b).unwrap_or_else(Vector3::zeros);
            accel = Vector3::zeros();
            tension = z[2];
            alpha = Vector3::zeros();
            pod_accel = Vector2::new(z[0], z[1]);
            quat_dot = quat_rate();
        } else if cfg.integration.fidelity == Fidelity::Full8Dof {
            // The 9x9 system in the unknowns [a_O (NED, 3), alpha (body, 3), theta_dd,
            // phi_dd, T], in three block rows (docs/model.md, "Equations of motion"):
            //   [ M I   U ] [a_O]   [b_a]
            //   [ L     D ] [ z ] = [b_z],   z = [alpha, theta_dd, phi_dd, T],
            // with M = m_b + m_a. The balloon's translational block is M times the identity,
            // so a_O is eliminated first (Schur complement): (D - L U / M) z = b_z - L b_a / M,
            // then a_O = (b_a - U z) / M. Same solution as the full LU, a 6x6 instead of 9x9.
            let rg = self.structure_cg_body;
            let ms = e.structure_mass_kg; // only the structure is off-centre
            let mut u = SMatrix::<f64, 3, 6>::zeros();
            let mut l = SMatrix::<f64, 6, 3>::zeros();
            let mut d = SMatrix::<f64, 6, 6>::zeros();
            let mut b_z = SVector::<f64, 6>::zeros();
            // Balloon translation (NED): (m_b + m_a) a_O + m_s R (alpha x r_g) - T e = F - m_s R w x (w x r_g)
            u.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&(-ms * rot * skew(&rg)));
            u.set_column(5, &(-e_world));
            let b_a = f_balloon - ms * rot * omega.cross(&omega.cross(&rg));
            // Balloon rotation about O (body): I alpha + m_s r_g x (R^T a_O) - s x (T e_b) = M - w x I w
            l.fixed_view_mut::<3, 3>(0, 0)
                .copy_from(&(ms * skew(&rg) * rot_t));
            d.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.inertia);
            d.fixed_view_mut::<3, 1>(0, 5)
                .copy_from(&(-self.suspension_body.cross(&e_body)));
            let gravity_moment = rg.cross(&(rot_t * (ms * g * down)));
            let drag_moment = -e.rotational_damping_nms * omega;
            b_z.fixed_rows_mut::<3>(0)
                .copy_from(&(gravity_moment + drag_moment - omega.cross(&(self.inertia * omega))));
            // Pod (body axes): m_p (R^T a_O - p x alpha + A_L qdd) + T e_b = R^T F_p - m_p (w x (w x p) + 2 w x pdot + B_L)
            l.fixed_view_mut::<3, 3>(3, 0).copy_from(&(m_pod * rot_t));
            d.fixed_view_mut::<3, 3>(3, 0)
                .copy_from(&(-m_pod * skew(&p_body)));
            d.fixed_view_mut::<3, 2>(3, 3).copy_from(&(m_pod * a_l));
            d.fixed_view_mut::<3, 1>(3, 5).copy_from(&e_body);
            b_z.fixed_rows_mut::<3>(3).copy_from(
                &(rot_t * f_pod
                    - m_pod
                        * (omega.cross(&omega.cross(&p_body))
                            + 2.0 * omega.cross(&pdot_body)
                            + b_l)),
            );
            let inv_m = 1.0 / (m_body + m_added);
            let z = (d - l * u * inv_m)
                .lu()
                .solve(&(b_z - l * b_a * inv_m))
                .unwrap_or_else(SVector::zeros);
            accel = (b_a - u * z) * inv_m;
            tension = z[5];
            alpha = Vector3::new(z[0], z[1], z[2]);
            pod_accel = Vector2::new(z[3], z[4]);
            quat_dot = quat_rate();
        } else {
            // Point mass (level balloon, no rotation): the 6x6 system in [a_O (3), theta_dd,
            // phi_dd, T]
            //   (m_b + m_a) a_O - T e = F_b                       (balloon, NED)
            //   m_p (R^T a_O + A_L qdd) + T e_b = R^T F_p - m_p B_L (pod, body axes)
            // reduced the same way: a_O = (F_b + T e) / M leaves 3x3 in [theta_dd, phi_dd, T].
            let inv_m = 1.0 / (m_body + m_added);
            let mut k = Matrix3::<f64>::zeros();
            k.fixed_view_mut::<3, 2>(0, 0).copy_from(&(m_pod * a_l));
            k.set_column(2, &(e_body + m_pod * inv_m * (rot_t * e_world)));
            let rhs = rot_t * f_pod - m_pod * b_l - m_pod * inv_m * (rot_t * f_balloon);
            let z = k.lu().solve(&rhs).unwrap_or_else(Vector3::zeros);
            tension = z[2];
            accel = (f_balloon + tension * e_world) * inv_m;
            alpha = Vector3::zeros();
            pod_accel = Vector2::new(z[0], z[1]);
            quat_dot = Vector4::zeros();
        }
        // The pod's non-gravitational forces per its mass, body axes: the cable pulls it
        // towards the suspension point (-T e), the air drags it (held or landed: no drag,
        // the cable carries the weight).
        let pod_specific_force = if moving {
            (rot_t * f_drag_p - tension * e_body) / m_pod
        } else {
            -tension * e_body / m_pod
        };
        let (position_rate, pod_angle_rate) = if moving {
            (vel, Vector2::new(thd, phd))
        } else {
            (Vector3::zeros(), Vector2::zeros())
        };

        Motion {
            position_rate_ned_mps: position_rate,
            accel_ned_mps2: accel,
            quat_rate_wxyz_per_s: quat_dot,
            alpha_body_rps2: alpha,
            pod_angle_rate_rps: pod_angle_rate,
            pod_angle_accel_rps2: pod_accel,
            wind_ned_mps: wind,
            buoyancy_n: buoyancy,
            weight_n: (m_body + m_pod) * g,
            drag_up_n: -(f_drag_b.z + f_drag_p.z),
            tension_n: tension,
            pod_body_m: p_body,
            pod_specific_force_body_mps2: pod_specific_force,
        }
    }

    /// Advances the state by one RK4 step of `dt_s` with the actuators held.
    /// Returns the phase after the step (a burst ends integration for good).
    pub fn step(&self, state: &mut State, act: &Actuators, dt_s: f64) -> Phase {
        let outputs_evaluation = self.last_outputs_evaluation.take();
        if state.sky.is_due(state.time_s) {
            state.sky = self.sky_of(state);
        }
        if state.phase == Phase::Burst {
            state.time_s += dt_s;
            return Phase::Burst;
        }
        // An empty battery has disconnected the blower: it neither blows nor lets air out,
        // and stops at once (an unpowered fan does not keep the flow going).
        let unpowered;
        let act = if power::blower_powered(&state.power) {
            act
        } else {
            state.x[ix::FLOW] = 0.0;
            unpowered = Actuators {
                blower_cmd_kgs: 0.0,
            };
            &unpowered
        };
        let x0 = state.x;
        let k1 = match outputs_evaluation {
            Some((inputs, dx)) if inputs.same_bits(&EvaluationInputs::of(state, &x0, act)) => dx,
            _ => self.evaluate(state, &x0, act).dx,
        };
        let k2 = self.evaluate(state, &(x0 + k1 * (0.5 * dt_s)), act).dx;
        let k3 = self.evaluate(state, &(x0 + k2 * (0.5 * dt_s)), act).dx;
        let k4 = self.evaluate(state, &(x0 + k3 * dt_s), act).dx;
        state.x = x0 + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt_s / 6.0);
        state.time_s += dt_s;
        self.stop_outflow_at_empty(&x0, &mut state.x);
        let q = quat_of(&state.x);
        state.x[ix::QUAT] = q.w;
        state.x[ix::QUAT + 1] = q.i;
        state.x[ix::QUAT + 2] = q.j;
        state.x[ix::QUAT + 3] = q.k;

        let amb = self.air_at(state.time_s, &state.position_ned_m()).ambient;
        let (_, p_in, _, _) = self.gas_state(state, &state.x, amb.pressure_pa);
        power::step(
            &self.cfg.power,
            &mut state.power,
            &PowerInputs {
                dt_s,
                blown_kg: state.x[ix::BLOWN] - x0[ix::BLOWN],
                ambient_pressure_pa: amb.pressure_pa,
                ambient_temperature_k: amb.temperature_k,
                internal_pressure_pa: p_in,
                direct_flux_wm2: state.sky.direct_flux_wm2,
                sun_elevation_deg: state.sky.sun_elevation_deg,
                above_horizon: state.sky.above_horizon,
            },
        );
        if p_in - amb.pressure_pa > self.cfg.envelope.burst_dp_pa {
            state.phase = Phase::Burst;
        } else if state.phase == Phase::Flying {
            // Ground contact: the pod hangs d + L below the centre of volume.
            let pod_clearance = self.cfg.envelope.suspension_offset_m + self.cfg.pod.cable_length_m;
            let ground = self.cfg.launch.ground_altitude_m;
            if state.altitude_m() - pod_clearance < ground && state.x[ix::VEL + 2] > 0.0 {
                state.phase = Phase::Landed;
                state.x[ix::POS + 2] = -(ground + pod_clearance);
                state.x.fixed_rows_mut::<3>(ix::VEL).fill(0.0);
                state.x.fixed_rows_mut::<3>(ix::OMEGA).fill(0.0);
                state.x.fixed_rows_mut::<4>(ix::POD_ANG).fill(0.0);
            }
        }
        state.phase
    }

    /// No deflation below empty, across a whole step. The rate rule in `thermodynamics`
    /// stops the outflow once the ballonet is empty, but an RK4 step that starts just above
    /// empty still removes up to `|flow| dt` (its stages average rates taken on both sides
    /// of empty), which left a negative air mass behind. The air that the step removed beyond
    /// empty is put back, and taken off the flow accounts that removed it (blower and relief
    /// valve, in proportion), so that air = initial + blown - vented stays exact; the work
    /// and enthalpy accounts are corrected by the same mass (`R T` and `c_p T` per kg), so
    /// the first law still closes.
    fn stop_outflow_at_empty(&self, x0: &StateVector, x: &mut StateVector) {
        let deficit = -x[ix::M_AIR];
        let by_blower = (x0[ix::BLOWN] - x[ix::BLOWN]).max(0.0);
        let by_valve = (x[ix::VENTED] - x0[ix::VENTED]).max(0.0);
        let removed = by_blower + by_valve;
        if deficit <= 0.0 || removed <= 0.0 {
            return;
        }
        let t_air = x[ix::T_AIR];
        x[ix::M_AIR] = 0.0;
        x[ix::BLOWN] += deficit * by_blower / removed;
        x[ix::VENTED] -= deficit * by_valve / removed;
        x[ix::W_AIR] += deficit * R_AIR_JKGK * t_air;
        x[ix::H_AIR] += deficit * self.cp_air * t_air;
    }

    /// Releases a held (or landed) vehicle: from now on it moves.
    pub fn release(&self, state: &mut State) {
        if matches!(state.phase, Phase::Held | Phase::Landed) {
            state.phase = Phase::Flying;
        }
    }

    /// All observable quantities at the current state.
    pub fn outputs(&self, state: &State, act: &Actuators) -> Outputs {
        let ev = self.evaluate(state, &state.x, act);
        self.last_outputs_evaluation
            .set(Some((EvaluationInputs::of(state, &state.x, act), ev.dx)));
        let q = state.attitude();
        let (roll, pitch, yaw) = q.euler_angles();
        let pos = state.position_ned_m();
        let pod_ned = pos + q * ev.pod_body;
        let acc: Vector3<f64> = ev.dx.fixed_rows::<3>(ix::VEL).into();
        Outputs {
            time_s: state.time_s,
            phase: state.phase,
            regime: ev.regime,
            altitude_m: state.altitude_m(),
            position_ned_m: pos.into(),
            velocity_ned_mps: state.velocity_ned_mps().into(),
            acceleration_ned_mps2: acc.into(),
            attitude_rpy_rad: [roll, pitch, yaw],
            body_rates_rps: state.body_rates_rps().into(),
            ambient: ev.ambient,
            wind_ned_mps: ev.wind_ned.into(),
            internal_pressure_pa: ev.p_in,
            dp_pa: ev.p_in - ev.ambient.pressure_pa,
            helium_volume_m3: ev.v_he,
            ballonet_volume_m3: ev.v_air,
            helium_temperature_k: state.helium_temperature_k(),
            air_temperature_k: state.air_temperature_k(),
            helium_mass_kg: state.helium_mass_kg,
            ballonet_air_kg: state.ballonet_air_kg(),
            blower_flow_kgs: ev.dx[ix::BLOWN],
            relief_flow_kgs: ev.relief_kgs,
            buoyancy_n: ev.buoyancy_n,
            weight_n: ev.weight_n,
            drag_up_n: ev.drag_up_n,
            net_lift_n: ev.buoyancy_n - ev.weight_n,
            cable_tension_n: ev.tension_n,
            pod_theta_rad: state.x[ix::POD_ANG],
            pod_phi_rad: state.x[ix::POD_ANG + 1],
            pod_body_m: ev.pod_body.into(),
            pod_ned_m: pod_ned.into(),
            pod_specific_force_frd_mps2: ev.pod_specific_force_body.into(),
            utc_unix_s: self.utc_at(state.time_s).unix_s(),
            sun_elevation_deg: state.sky.sun_elevation_deg,
            sun_azimuth_deg: state.sky.sun_azimuth_deg,
            direct_flux_wm2: state.sky.direct_flux_wm2,
            film_temperature_k: match self.cfg.thermal.model {
                ThermalModel::Constant => f64::NAN,
                ThermalModel::Radiation => state.film_temperature_k(),
            },
            film: ev.film,
            battery_soc: state.power.soc(&self.cfg.power),
            battery_voltage_v: state.power.voltage_v(&self.cfg.power),
            battery_current_a: state.power.current_a,
            solar_power_w: state.power.solar_w,
            avionics_power_w: state.power.avionics_w,
            blower_power_w: state.power.blower_w,
            blower_energy_j: state.power.accounts.blower_j,
            blower_unpowered: !power::blower_powered(&state.power),
        }
    }

    /// Internal energy of the gases, J: m c_v T for helium and for ballonet air.
    pub fn internal_energy_j(&self, state: &State) -> (f64, f64) {
        (
            state.helium_mass_kg * (self.cp_he - self.r_he) * state.helium_temperature_k(),
            state.ballonet_air_kg() * (self.cp_air - R_AIR_JKGK) * state.air_temperature_k(),
        )
    }

    /// Sets the pod angles and rates (for tests and studies).
    pub fn set_pod(&self, state: &mut State, theta_rad: f64, phi_rad: f64, rates_rps: [f64; 2]) {
        state.x[ix::POD_ANG] = theta_rad;
        state.x[ix::POD_ANG + 1] = phi_rad;
        state.x[ix::POD_RATE] = rates_rps[0];
        state.x[ix::POD_RATE + 1] = rates_rps[1];
    }

    /// Places the vehicle at an altitude with gases at ambient temperature (studies, tests).
    pub fn place_at(&self, state: &mut State, altitude_m: f64, air_kg: f64) {
        state.x[ix::POS + 2] = -altitude_m;
        let amb = self.air_at(state.time_s, &state.position_ned_m()).ambient;
        state.x[ix::T_HE] = amb.temperature_k;
        state.x[ix::T_AIR] = amb.temperature_k;
        state.x[ix::T_FILM] = amb.temperature_k;
        state.x[ix::M_AIR] = air_kg;
        state.sky = self.sky_of(state);
    }

    /// Sets gas temperatures (studies, tests).
    pub fn set_gas_temperatures(&self, state: &mut State, helium_k: f64, air_k: f64) {
        state.x[ix::T_HE] = helium_k;
        state.x[ix::T_AIR] = air_k;
    }

    /// Sets the velocity of the centre of volume (studies, tests).
    pub fn set_velocity(&self, state: &mut State, velocity_ned_mps: Vector3<f64>) {
        state
            .x
            .fixed_rows_mut::<3>(ix::VEL)
            .copy_from(&velocity_ned_mps);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equivalent_sphere_area_constant() {
        let v = 1280.0f64;
        let r = (3.0 * v / (4.0 * std::f64::consts::PI)).cbrt();
        let area = std::f64::consts::PI * r * r;
        assert!((EQUIVALENT_SPHERE_AREA_PER_V23 * v.powf(2.0 / 3.0) / area - 1.0).abs() < 1e-15);
    }
}
