//! SYS_STATUS of a running vehicle over real UDP, with a stand-in simulator on its HIL link:
//! the sensors the simulator delivers are present and enabled, healthy only while fresh
//! sensor sets arrive, and no extended sensor (recovery system, leak detector, ...) is
//! reported.
//!
//! Regression: the extended fields were the generated bitflags' `Default`, their first flag,
//! so MAVSDK and QGroundControl were told of a recovery system present, enabled and healthy.

mod common;

use std::time::Duration;

use balloon_autopilot::mav::dialect::*;
use common::{link_to, sim_step, sys_status};

/// Sensor silence after which the vehicle's failsafe engages (short, for the test).
const SIM_TIMEOUT: Duration = Duration::from_millis(400);

/// The blower is MOTOR_OUTPUTS (healthy unless its failsafe is engaged).
const SENSORS: MavSysStatusSensor = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    .union(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE)
    .union(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS)
    .union(MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS);
/// With the sensors the pre-arm check is present: healthy while the vehicle can be released.
const PRESENT: MavSysStatusSensor = SENSORS.union(MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK);
/// The geofence health bit: set while not breached, with or without a fence (MAVProxy reads a
/// clear bit as a breach).
const FENCE_OK: MavSysStatusSensor = MavSysStatusSensor::MAV_SYS_STATUS_GEOFENCE;

fn assert_no_extended_sensor(d: &SYS_STATUS_DATA) {
    let none = MavSysStatusSensorExtended::empty();
    assert_eq!(
        (
            d.onboard_control_sensors_present_extended,
            d.onboard_control_sensors_enabled_extended,
            d.onboard_control_sensors_health_extended
        ),
        (none, none, none),
        "{d:?}"
    );
}

#[tokio::test]
async fn sys_status_reports_the_real_sensors_healthy_only_while_fresh() {
    let (gcs_addr, sim_addr) = common::vehicle(SIM_TIMEOUT).await;
    let gcs = link_to(gcs_addr, 255, 190).await;
    let sim = link_to(sim_addr, 1, 51).await;

    // Before any sensor data: present and enabled, not healthy; no recovery system.
    let d = sys_status(&gcs).await;
    assert_no_extended_sensor(&d);
    assert_eq!(d.onboard_control_sensors_present, PRESENT);
    assert_eq!(d.onboard_control_sensors_enabled, PRESENT);
    assert_eq!(d.onboard_control_sensors_health, FENCE_OK);

    // Fresh data: healthy.
    sim_step(&sim, 1_000_000).await;
    let d = sys_status(&gcs).await;
    assert_no_extended_sensor(&d);
    assert_eq!(d.onboard_control_sensors_health, PRESENT | FENCE_OK);

    // Silence longer than the timeout: not healthy any more.
    tokio::time::sleep(SIM_TIMEOUT + Duration::from_millis(200)).await;
    let d = sys_status(&gcs).await;
    assert_eq!(d.onboard_control_sensors_health, FENCE_OK);
    assert_eq!(d.onboard_control_sensors_present, PRESENT);

    // The link back: healthy again.
    sim_step(&sim, 1_100_000).await;
    assert_eq!(
        sys_status(&gcs).await.onboard_control_sensors_health,
        PRESENT | FENCE_OK
    );
}
