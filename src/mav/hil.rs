//! The simulator (HIL) link, vehicle side: the simulator's messages in, the flight core fed,
//! `HIL_ACTUATOR_CONTROLS` out. The event loop calls [`Hil::on_message`] for every message of
//! the simulator link and [`Hil::check_timeout`] on its heartbeat timer; telemetry reads the
//! latest values ([`Hil::extras`], [`Hil::last_readings`]).
//!
//! Contract (see `docs/mavlink.md`): per step the simulator sends `NAMED_VALUE_FLOAT`
//! SIM_THE / SIM_TAIR / SIM_FLOW (helium K, air K, blower flow kg/s) and SIM_TENS / SIM_PODT /
//! SIM_PODP (load cell N, pod inclinometer rad), `HIL_GPS`, `HIL_STATE_QUATERNION`, and last
//! `HIL_SENSOR` (pressures in hPa, ambient temperature in degC); the autopilot answers each
//! `HIL_SENSOR` with `HIL_ACTUATOR_CONTROLS` echoing its `time_usec`, `controls[0]` = blower
//! command in kg/s, `controls[1]` = 1 to release the launch hold. The core's clock is
//! `HIL_SENSOR.time_usec`, so a lockstep run is deterministic.
//!
//! This room is self-contained on purpose: a shared HIL contract crate is to replace the
//! message handling here, so the code was moved from the event loop as it was.

use std::time::{Duration, Instant};

use super::codec::name_of;
use super::dialect::*;
use balloon_flight::autopilot::Autopilot;
use balloon_flight::estimator::Measurements;

/// Latest HIL values that HIL_SENSOR does not carry.
#[derive(Debug, Default, Clone, Copy)]
pub struct HilExtras {
    pub helium_k: Option<f64>,
    pub air_k: Option<f64>,
    pub flow_kgs: Option<f64>,
    /// Load cell (N) and pod inclinometer (rad); display only.
    pub cable_tension_n: Option<f64>,
    pub pod_theta_rad: Option<f64>,
    pub pod_phi_rad: Option<f64>,
    pub gps_alt_m: Option<f64>,
    pub gps_vd_mps: Option<f64>,
    pub lat_e7: i32,
    pub lon_e7: i32,
    pub vn_cms: i16,
    pub ve_cms: i16,
    pub attitude: [f32; 3],
    pub rates: [f32; 3],
}

/// The vehicle's side of the simulator link.
#[derive(Debug, Default, Clone)]
pub struct Hil {
    pub extras: HilExtras,
    /// When the last complete sensor set arrived (wall clock).
    pub last_sensor: Option<Instant>,
    /// The last complete sensor set.
    pub last_readings: Option<Measurements>,
}

/// One simulator step answered: the reply to send back where the HIL_SENSOR came from, and
/// what the flight log records.
#[derive(Debug, Clone)]
pub struct Step {
    pub reply: MavMessage,
    pub time_usec: u64,
    pub dp_pa: f64,
}

impl Hil {
    /// One message of the simulator link at wall-clock `now`. A `HIL_SENSOR` that completes a
    /// sensor set feeds the core and returns the step's answer; other messages only update the
    /// latest values.
    pub fn on_message(&mut self, m: &MavMessage, ap: &mut Autopilot, now: Instant) -> Option<Step> {
        match m {
            MavMessage::NAMED_VALUE_FLOAT(d) => {
                let name = name_of(&d.name);
                let v = f64::from(d.value);
                match name.as_str() {
                    "SIM_THE" => self.extras.helium_k = Some(v),
                    "SIM_TAIR" => self.extras.air_k = Some(v),
                    "SIM_FLOW" => self.extras.flow_kgs = Some(v),
                    "SIM_TENS" => self.extras.cable_tension_n = Some(v),
                    "SIM_PODT" => self.extras.pod_theta_rad = Some(v),
                    "SIM_PODP" => self.extras.pod_phi_rad = Some(v),
                    _ => {}
                }
                None
            }
            MavMessage::HIL_GPS(d) => {
                self.extras.gps_alt_m = Some(f64::from(d.alt) / 1000.0);
                self.extras.gps_vd_mps = Some(f64::from(d.vd) / 100.0);
                self.extras.lat_e7 = d.lat;
                self.extras.lon_e7 = d.lon;
                self.extras.vn_cms = d.vn;
                self.extras.ve_cms = d.ve;
                None
            }
            MavMessage::HIL_STATE_QUATERNION(d) => {
                let q = nalgebra_free_euler(d.attitude_quaternion);
                self.extras.attitude = q;
                self.extras.rates = [d.rollspeed, d.pitchspeed, d.yawspeed];
                None
            }
            MavMessage::HIL_SENSOR(d) => {
                let e = self.extras;
                let (Some(he), Some(air), Some(flow), Some(alt), Some(vd)) =
                    (e.helium_k, e.air_k, e.flow_kgs, e.gps_alt_m, e.gps_vd_mps)
                else {
                    return None; // an incomplete set: wait for the next
                };
                let m = Measurements {
                    time_s: d.time_usec as f64 / 1e6,
                    static_pressure_pa: f64::from(d.abs_pressure) * 100.0,
                    dp_pa: f64::from(d.diff_pressure) * 100.0,
                    helium_temperature_k: he,
                    air_temperature_k: air,
                    ambient_temperature_k: f64::from(d.temperature) + 273.15,
                    gps_altitude_m: alt,
                    gps_velocity_down_mps: vd,
                    blower_flow_kgs: flow,
                };
                self.last_sensor = Some(now);
                if ap.link_lost() {
                    ap.set_link_lost(false);
                }
                self.last_readings = Some(m);
                let cmd = ap.on_measurements(&m);
                let mut controls = [0.0f32; 16];
                controls[0] = cmd.blower_cmd_kgs as f32;
                controls[1] = if cmd.release { 1.0 } else { 0.0 };
                let reply = MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
                    time_usec: d.time_usec,
                    controls,
                    mode: super::modes::base_mode(ap.is_armed(), true),
                    // Said explicitly: the generated bitflags' Default is their first flag.
                    flags: HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
                });
                Some(Step {
                    reply,
                    time_usec: d.time_usec,
                    dp_pa: m.dp_pa,
                })
            }
            _ => None,
        }
    }

    /// Sensor silence longer than `timeout` at `now`: the core's failsafe (the link-lost state).
    pub fn check_timeout(&self, ap: &mut Autopilot, timeout: Duration, now: Instant) {
        if let Some(t) = self.last_sensor
            && now.saturating_duration_since(t) > timeout
        {
            ap.set_link_lost(true);
        }
    }

    /// Whether the last complete sensor set is at most `timeout` old at `now`.
    pub fn fresh(&self, timeout: Duration, now: Instant) -> bool {
        self.last_sensor
            .is_some_and(|t| now.saturating_duration_since(t) <= timeout)
    }
}

/// Roll, pitch, yaw from a (w, x, y, z) quaternion.
fn nalgebra_free_euler(q: [f32; 4]) -> [f32; 3] {
    let [w, x, y, z] = q.map(f64::from);
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    [roll as f32, pitch as f32, yaw as f32]
}
