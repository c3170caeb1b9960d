"""MAVSDK's health with the real simulator: `health_all_ok` turns true after start because the
pod's IMU reports over the HIL link (SYS_STATUS 3D_GYRO / 3D_ACCEL / 3D_MAG present and healthy:
MAVSDK's gyrometer / accelerometer / magnetometer "calibration ok"), and stays or turns false
when the IMU sends nothing (`balloon-sim --fault imu-loss@...`), everything else being ok.

MAVSDK-Python 4.x, the native binding, blocking API (as test_autopilot_mavsdk.py).
"""

from __future__ import annotations

import time

import pytest
from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
from mavsdk.plugins.telemetry import Telemetry

from mission_client import start_autopilot, start_sim, wait_for


def imu_flags(h):
    return (h.is_gyrometer_calibration_ok, h.is_accelerometer_calibration_ok, h.is_magnetometer_calibration_ok)


def others_ok(h):
    """Everything health_all_ok needs besides the IMU, and MAVSDK's is_armable."""
    return h.is_global_position_ok and h.is_local_position_ok and h.is_home_position_ok and h.is_armable


@pytest.fixture
def fly(balloon_bin, spawn, free_udp_port, tmp_path):
    """Starts the autopilot and balloon-sim (with `sim_args`) and returns MAVSDK's Telemetry."""
    mavsdks = []

    def start(*sim_args, speed="max"):
        gcs, sim = free_udp_port(), free_udp_port()
        ap = start_autopilot(spawn, balloon_bin, gcs, sim, tmp_path)
        sm = start_sim(spawn, balloon_bin, sim, tmp_path, *sim_args, speed=speed)
        mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        mavsdks.append(mavsdk)
        assert mavsdk.add_any_connection(f"udpout://127.0.0.1:{gcs}") == ConnectionResult.SUCCESS
        system = mavsdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK found no autopilot"
        return Telemetry(system), ap, sm

    yield start
    for m in mavsdks:
        m.destroy()


@pytest.mark.timeout(120)
def test_health_all_ok_turns_true_after_start_with_the_simulated_imu(fly):
    telemetry, ap, sm = fly()
    wait_for("health_all_ok", telemetry.health_all_ok, 30)
    h = telemetry.health()
    assert imu_flags(h) == (True, True, True)
    assert others_ok(h)
    assert ap.alive() and sm.alive()


@pytest.mark.timeout(120)
def test_health_all_ok_stays_false_without_imu_data(fly):
    telemetry, ap, sm = fly("--fault", "imu-loss@0")
    # Everything else turns ok: the IMU is the only thing missing.
    wait_for("position, home and armable ok", lambda: others_ok(telemetry.health()), 30)
    # Several SYS_STATUS (1 Hz) later it is still false.
    deadline = time.time() + 5
    while time.time() < deadline:
        assert imu_flags(telemetry.health()) == (False, False, False)
        assert telemetry.health_all_ok() is False
        time.sleep(0.5)
    assert ap.alive() and sm.alive()


@pytest.mark.timeout(120)
def test_health_all_ok_turns_false_when_the_imu_stops(fly):
    # At 5x real time the IMU stops after 100 s of sim time (20 s of wall time).
    telemetry, ap, sm = fly("--fault", "imu-loss@100", speed=5)
    wait_for("health_all_ok", telemetry.health_all_ok, 15)
    # The vehicle marks it unhealthy 2 s (its sensor timeout) after the last sample.
    wait_for("IMU unhealthy", lambda: imu_flags(telemetry.health()) == (False, False, False), 30)
    assert telemetry.health_all_ok() is False
    assert others_ok(telemetry.health()), "only the IMU went"
    assert ap.alive() and sm.alive()
