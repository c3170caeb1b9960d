//! The simulator (HIL) link, vehicle side: the simulator's messages in, the flight core fed,
//! `HIL_ACTUATOR_CONTROLS` out. The event loop calls [`Hil::on_message`] for every message of
//! the simulator link and [`Hil::check_timeout`] on its heartbeat timer; telemetry reads the
//! latest values ([`Hil::extras`], [`Hil::last_readings`]).
//!
//! The wire contract (message set and order, names, units, clamping) is `balloon-hil`
//! (`crates/hil/src/lib.rs`), the same module the simulator encodes with: this room only
//! turns a received set into the core's [`Measurements`] and the core's command into the
//! answer. The core's clock is `HIL_SENSOR.time_usec`, so a lockstep run is deterministic.

use std::time::{Duration, Instant};

use balloon_flight::autopilot::Autopilot;
use balloon_flight::estimator::{HorizontalFix, Measurements};
use balloon_hil::{ActuatorCommand, ReceivedSet, SetAssembler};

use super::dialect::MavMessage;

/// The latest simulator values telemetry shows between sets (display only; zeros before the
/// first message, as a ground station expects of an unknown position).
#[derive(Debug, Default, Clone, Copy)]
pub struct HilExtras {
    /// Load cell (N) and pod inclinometer (rad).
    pub cable_tension_n: Option<f64>,
    pub pod_theta_rad: Option<f64>,
    pub pod_phi_rad: Option<f64>,
    /// GNSS position degE7 and horizontal velocity cm/s, as `HIL_GPS` carried them.
    pub lat_e7: i32,
    pub lon_e7: i32,
    pub vn_cms: i16,
    pub ve_cms: i16,
    /// Roll, pitch, yaw (rad) and body rates (rad/s) of the truth state.
    pub attitude: [f32; 3],
    pub rates: [f32; 3],
}

/// The vehicle's side of the simulator link.
#[derive(Debug, Default, Clone)]
pub struct Hil {
    assembler: SetAssembler,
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

/// What the flight core is given for one received set.
pub fn measurements(set: &ReceivedSet) -> Measurements {
    Measurements {
        time_s: set.time_s,
        static_pressure_pa: set.static_pressure_pa,
        dp_pa: set.dp_pa,
        helium_temperature_k: set.helium_temperature_k,
        air_temperature_k: set.air_temperature_k,
        ambient_temperature_k: set.ambient_temperature_k,
        gps_altitude_m: set.gps.altitude_m,
        gps_velocity_down_mps: set.gps.velocity_down_mps,
        blower_flow_kgs: set.blower_flow_kgs,
        gnss_fix_age_s: set.gnss_fix_age_s,
        gps_horizontal: Some(HorizontalFix {
            latitude_deg: f64::from(set.gps.lat_e7) * 1e-7,
            longitude_deg: f64::from(set.gps.lon_e7) * 1e-7,
            velocity_north_mps: f64::from(set.gps.vn_cms) / 100.0,
            velocity_east_mps: f64::from(set.gps.ve_cms) / 100.0,
        }),
    }
}

impl Hil {
    /// One message of the simulator link at wall-clock `now`. A `HIL_SENSOR` that completes a
    /// sensor set feeds the core and returns the step's answer; other messages only update the
    /// latest values.
    pub fn on_message(&mut self, m: &MavMessage, ap: &mut Autopilot, now: Instant) -> Option<Step> {
        let set = self.assembler.push(m)?;
        let m = measurements(&set);
        self.last_sensor = Some(now);
        if ap.link_lost() {
            ap.set_link_lost(false);
        }
        self.last_readings = Some(m);
        // The simulator's battery monitor for protection's low-battery rule (kept as it was
        // when a set carries no BATTERY_STATUS).
        if let Some(b) = self.assembler.latest().battery {
            ap.set_battery_soc(Some(b.remaining));
        }
        let cmd = ap.on_measurements(&m);
        let reply = balloon_hil::actuator_message(
            &ActuatorCommand {
                time_us: set.time_usec,
                blower_cmd_kgs: cmd.blower_cmd_kgs,
                release: cmd.release,
                cut: cmd.cut,
            },
            super::modes::base_mode(ap.is_armed(), true),
        );
        Some(Step {
            reply,
            time_usec: set.time_usec,
            dp_pa: m.dp_pa,
        })
    }

    /// Simulated UTC minus the vehicle's clock (sim time), us, once the simulator has sent
    /// `SYSTEM_TIME`: the vehicle's UTC is `time_s * 1e6 + offset`.
    pub fn utc_offset_us(&self) -> Option<i64> {
        self.assembler.latest().utc_offset_us
    }

    /// The simulator's latest battery reading (`BATTERY_STATUS`), once it has sent one.
    pub fn battery(&self) -> Option<balloon_hil::BatteryReading> {
        self.assembler.latest().battery
    }

    /// The latest display values.
    pub fn extras(&self) -> HilExtras {
        let x = self.assembler.latest();
        HilExtras {
            cable_tension_n: x.cable_tension_n,
            pod_theta_rad: x.pod_theta_rad,
            pod_phi_rad: x.pod_phi_rad,
            lat_e7: x.gps.map_or(0, |g| g.lat_e7),
            lon_e7: x.gps.map_or(0, |g| g.lon_e7),
            vn_cms: x.gps.map_or(0, |g| g.vn_cms),
            ve_cms: x.gps.map_or(0, |g| g.ve_cms),
            attitude: x.truth.map_or([0.0; 3], |t| t.attitude_rpy_rad),
            rates: x.truth.map_or([0.0; 3], |t| t.body_rates_rps),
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
