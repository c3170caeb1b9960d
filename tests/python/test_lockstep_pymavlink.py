"""Two processes in lockstep: balloon-sim drives balloon-autopilot over the HIL link at full
speed, and a pymavlink script flies the vehicle: takeoff, an altitude by
SET_POSITION_TARGET_GLOBAL_INT, another by DO_CHANGE_ALTITUDE, the pressure difference read
back (SCALED_PRESSURE) and under the envelope limit throughout.

Known issue (open): some runs fall into a slow lockstep mode (~26x instead of ~1000x real
time; cause not found yet), so the wall-clock budgets below are generous; they bound the
wait, not the performance (docs/performance.md holds the speed figures).
"""

from __future__ import annotations

import os
import time

import pytest

from pymavlink import mavutil

from mission_client import keepalive, start_autopilot, start_sim

MAV_RESULT_ACCEPTED = 0
# Position target with only the altitude used: ignore vx..yaw_rate; lat/lon are ignored by
# the balloon anyway (it drifts).
ALT_ONLY_MASK = 0b0000_1101_1111_1000


def start(balloon_bin, spawn, free_udp_port, tmp_path):
    gcs = free_udp_port()
    sim = free_udp_port()
    ap = start_autopilot(spawn, balloon_bin, gcs, sim, tmp_path)
    sm = start_sim(spawn, balloon_bin, sim, tmp_path)
    os.environ.setdefault("MAVLINK20", "1")
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{gcs}", source_system=255, source_component=190)
    deadline = time.time() + 10
    hb = None
    while hb is None and time.time() < deadline:
        m.mav.heartbeat_send(6, 8, 0, 0, 0)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
    assert hb is not None
    m.target_system, m.target_component = 1, 1
    return m, ap, sm


def ack(m, cmd, timeout=3.0):
    deadline = time.time() + timeout
    while time.time() < deadline:
        a = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=timeout)
        if a is not None and a.command == cmd:
            return a.result
    raise AssertionError(f"no ack for {cmd}")


def fly_until(m, target_m, max_wall_s, max_dp_seen, stream=None):
    """Reads telemetry until the altitude is within 50 m of the target and settled.
    `stream`, if given, is called once a second: position targets carry no acknowledgement,
    so an offboard client streams them (as MAVSDK offboard and PX4 expect), which also
    survives a lost datagram."""
    deadline = time.time() + max_wall_s
    last = None
    next_stream = 0.0
    while time.time() < deadline:
        # A GCS heartbeat a second: the vehicle forgets a udpin peer silent for 10 s and
        # stops its telemetry (a slow climb, e.g. on a loaded machine, outlasted that).
        keepalive(m)
        if stream is not None and time.time() >= next_stream:
            stream()
            next_stream = time.time() + 1.0
        msg = m.recv_match(type=["GLOBAL_POSITION_INT", "SCALED_PRESSURE"], blocking=True, timeout=1)
        if msg is None:
            continue
        if msg.get_type() == "SCALED_PRESSURE":
            max_dp_seen.append(msg.press_diff * 100.0)
        else:
            last = msg
            if abs(msg.alt / 1000.0 - target_m) < 50.0 and abs(msg.vz) < 50:
                return msg
    raise AssertionError(f"target {target_m} m not reached; last {last}")


@pytest.mark.timeout(2000)
def test_setpoints_by_position_target_and_change_altitude_are_reached(balloon_bin, spawn, free_udp_port, tmp_path):
    m, ap, sm = start(balloon_bin, spawn, free_udp_port, tmp_path)
    dps: list[float] = []
    m.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert ack(m, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == MAV_RESULT_ACCEPTED
    # Takeoff (the release) to 18 km AMSL.
    m.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 18_000)
    assert ack(m, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF) == MAV_RESULT_ACCEPTED
    fly_until(m, 18_000, 600, dps)
    # 16 km by SET_POSITION_TARGET_GLOBAL_INT (AMSL frame, altitude only).
    def target_16km():
        m.mav.set_position_target_global_int_send(0, 1, 1, mavutil.mavlink.MAV_FRAME_GLOBAL_INT, ALT_ONLY_MASK, 0, 0, 16_000.0, 0, 0, 0, 0, 0, 0, 0, 0)

    fly_until(m, 16_000, 600, dps, stream=target_16km)
    # 17 km by DO_CHANGE_ALTITUDE (frame 0 = AMSL).
    m.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_DO_CHANGE_ALTITUDE, 0, 17_000, 0, 0, 0, 0, 0, 0)
    assert ack(m, mavutil.mavlink.MAV_CMD_DO_CHANGE_ALTITUDE) == MAV_RESULT_ACCEPTED
    fly_until(m, 17_000, 600, dps)
    assert dps, "no SCALED_PRESSURE received"
    assert max(dps) < 500.0, max(dps)
    assert max(dps) > 100.0, "the envelope was never full?"
    assert ap.alive() and sm.alive()


def test_link_loss_failsafe(balloon_bin, spawn, free_udp_port, tmp_path):
    m, ap, sm = start(balloon_bin, spawn, free_udp_port, tmp_path)
    # The link runs: heartbeats report a healthy standby vehicle.
    time.sleep(1.0)
    sm.kill()  # the simulator goes away
    texts = []
    deadline = time.time() + 8
    while time.time() < deadline and not any("lost" in t for t in texts):
        st = m.recv_match(type="STATUSTEXT", blocking=True, timeout=1)
        if st is not None:
            texts.append(st.text)
    assert any("lost" in t for t in texts), texts
    hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
    assert hb.system_status == mavutil.mavlink.MAV_STATE_CRITICAL
    assert ap.alive()
