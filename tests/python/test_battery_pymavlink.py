"""The simulated battery as a ground station sees it (issue 12, power): balloon-sim's power
model (here launched half charged at dawn, the panels charging it) reaches the vehicle in the
HIL set's BATTERY_STATUS, and the vehicle reports it in SYS_STATUS (voltage_battery,
current_battery, battery_remaining, the BATTERY sensor bit) and BATTERY_STATUS, with the
values of the simulator's own record (truth CSV). Before this MAVSDK showed 65.535 V: the
field said "unknown".
"""

from __future__ import annotations

import csv
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as MAV

from mission_client import connect, keepalive, start_autopilot, start_sim

BATTERY_BIT = MAV.MAV_SYS_STATUS_SENSOR_BATTERY


def first(m, msg_type: str, where, timeout_s: float = 20.0):
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        keepalive(m)
        msg = m.recv_match(type=msg_type, blocking=True, timeout=0.3)
        if msg is not None and where(msg):
            return msg
    raise AssertionError(f"no {msg_type} as expected within {timeout_s} s")


@pytest.mark.timeout(120)
def test_sys_status_and_battery_status_carry_the_simulated_battery(balloon_bin, spawn, free_udp_port, tmp_path):
    config = tmp_path / "half_charged.toml"
    # The default sky and power model (dawn launch: the panels see the sun), half charged.
    config.write_text("[power]\ninitial_soc = 0.5\n")
    gcs, sim = free_udp_port(), free_udp_port()
    start_autopilot(spawn, balloon_bin, gcs, sim, tmp_path)
    start_sim(spawn, balloon_bin, sim, tmp_path, speed=1, config=config)
    m = connect(gcs)

    s = first(m, "SYS_STATUS", lambda d: d.voltage_battery != 65535)
    assert s.onboard_control_sensors_present & BATTERY_BIT
    assert s.onboard_control_sensors_health & BATTERY_BIT
    assert s.battery_remaining == 50, s
    # 7S Li-ion at half charge: 21.0 + 8.4 / 2 = 25.2 V open circuit; charging (negative
    # current) lifts the terminal a little above it.
    assert 25_200 <= s.voltage_battery <= 25_400, s
    assert s.current_battery < -1, s

    b = first(m, "BATTERY_STATUS", lambda d: True)
    assert b.battery_remaining == 50
    assert abs(b.voltages[0] - s.voltage_battery) <= 20
    assert list(b.voltages[1:]) == [65535] * 9
    assert b.current_battery < -1
    assert b.charge_state == MAV.MAV_BATTERY_CHARGE_STATE_CHARGING
    assert b.type == MAV.MAV_BATTERY_TYPE_LION

    # The simulator's record says the same: its battery columns at the last sample.
    deadline = time.time() + 10
    rows = []
    while time.time() < deadline and not rows:
        with open(tmp_path / "sim-truth.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        time.sleep(0.5)
    assert rows, "the simulator wrote no row"
    last = rows[-1]
    assert abs(float(last["battery_voltage_v"]) * 1000 - b.voltages[0]) <= 20, last
    assert round(float(last["battery_soc"]) * 100) == b.battery_remaining
    assert float(last["battery_current_a"]) * 100 == pytest.approx(b.current_battery, abs=5)
