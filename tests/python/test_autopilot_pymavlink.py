"""balloon-autopilot driven by the real pymavlink client over real UDP sockets.

The autopilot serves a udpin port here (several clients could share it); pymavlink talks to
it with udpout. No simulator runs in these tests: they exercise the vehicle services
(heartbeat, parameters, commands, modes, refusals, bad input).
"""

from __future__ import annotations

import math
import os
import random
import socket
import time

import pytest
from pymavlink import mavutil

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
PX4_AUTO = 4
PX4_AUTO_LOITER = 3
PX4_AUTO_MISSION = 4
PX4_MANUAL = 1


@pytest.fixture
def autopilot(balloon_bin, spawn, free_udp_port, tmp_path):
    gcs_port = free_udp_port()
    sim_port = free_udp_port()
    params = tmp_path / "params.txt"
    proc = spawn(
        [
            balloon_bin("balloon-autopilot"),
            "--gcs",
            f"udpin:127.0.0.1:{gcs_port}",
            "--sim",
            f"udpin:127.0.0.1:{sim_port}",
            "--params",
            params,
        ],
        name="autopilot",
    )
    return {"proc": proc, "port": gcs_port, "params": params}


def connect(port: int):
    os.environ.setdefault("MAVLINK20", "1")
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    deadline = time.time() + 10
    hb = None
    while time.time() < deadline and hb is None:
        m.mav.heartbeat_send(6, 8, 0, 0, 0)  # GCS, invalid autopilot
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
    assert hb is not None, "no heartbeat from the autopilot"
    m.target_system, m.target_component = hb.get_srcSystem(), hb.get_srcComponent()
    return m, hb


STATUSTEXTS: list[str] = []


def command(m, cmd, *params, timeout=2.0):
    """COMMAND_LONG and its COMMAND_ACK result; STATUSTEXTs seen meanwhile go to STATUSTEXTS."""
    p = list(params) + [0.0] * (7 - len(params))
    m.mav.command_long_send(m.target_system, m.target_component, cmd, 0, *p)
    deadline = time.time() + timeout
    while time.time() < deadline:
        msg = m.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=timeout)
        if msg is None:
            continue
        if msg.get_type() == "STATUSTEXT":
            STATUSTEXTS.append(msg.text)
        elif msg.command == cmd:
            # A STATUSTEXT sent right after the ACK: give it a moment.
            extra = m.recv_match(type="STATUSTEXT", blocking=True, timeout=0.2)
            if extra is not None:
                STATUSTEXTS.append(extra.text)
            return msg.result
    raise AssertionError(f"no COMMAND_ACK for {cmd}")


def test_heartbeat_identifies_a_balloon_with_a_generic_autopilot(autopilot):
    m, hb = connect(autopilot["port"])
    assert hb.type == mavutil.mavlink.MAV_TYPE_FREE_BALLOON
    assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_GENERIC
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    assert hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    # Held on the ground: standby, hold mode (PX4 AUTO/LOITER).
    assert hb.system_status == mavutil.mavlink.MAV_STATE_STANDBY
    assert (hb.custom_mode >> 16) & 0xFF == PX4_AUTO
    assert (hb.custom_mode >> 24) & 0xFF == PX4_AUTO_LOITER


def test_parameters_list_read_set_and_persist(autopilot, balloon_bin, spawn):
    m, _ = connect(autopilot["port"])
    m.mav.param_request_list_send(m.target_system, m.target_component)
    seen = {}
    count = None
    deadline = time.time() + 5
    while time.time() < deadline and (count is None or len(seen) < count):
        p = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=1)
        if p is None:
            continue
        assert p.param_type == mavutil.mavlink.MAV_PARAM_TYPE_REAL32
        count = p.param_count
        seen[p.param_index] = (p.param_id, p.param_value)
    assert count is not None and len(seen) == count and sorted(seen) == list(range(count))
    names = {name: value for name, value in seen.values()}
    assert names["ENV_DP_LIMIT"] == 500.0 and names["BLOW_MAX"] == 0.5 and names["CTRL_DELTA"] == 20.0

    # Set: the echo carries the new value; an out-of-range set echoes the old one.
    m.mav.param_set_send(m.target_system, m.target_component, b"CTRL_DELTA", 25.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    echo = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
    assert echo.param_id == "CTRL_DELTA" and echo.param_value == 25.0
    m.mav.param_set_send(m.target_system, m.target_component, b"BLOW_MAX", 99.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    echo = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
    assert echo.param_id == "BLOW_MAX" and echo.param_value == 0.5

    # Read by name.
    m.mav.param_request_read_send(m.target_system, m.target_component, b"CTRL_DELTA", -1)
    read = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
    assert read.param_id == "CTRL_DELTA" and read.param_value == 25.0

    # The set survives a restart of the autopilot.
    assert "CTRL_DELTA 25" in autopilot["params"].read_text()
    autopilot["proc"].kill()
    spawn(
        [balloon_bin("balloon-autopilot"), "--gcs", f"udpin:127.0.0.1:{autopilot['port']}", "--sim", "udpin:127.0.0.1:0", "--params", autopilot["params"]],
        name="autopilot-restarted",
    )
    m2, _ = connect(autopilot["port"])
    m2.mav.param_request_read_send(m2.target_system, m2.target_component, b"CTRL_DELTA", -1)
    read = m2.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
    assert read is not None and read.param_value == 25.0


def test_arm_mode_and_refusals(autopilot):
    m, _ = connect(autopilot["port"])
    assert command(m, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV_RESULT_ACCEPTED
    # Idempotent: the same command again is accepted again.
    assert command(m, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV_RESULT_ACCEPTED
    hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
    assert hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    # Arming alone does not release the vehicle.
    ext = m.recv_match(type="EXTENDED_SYS_STATE", blocking=True, timeout=3)
    assert ext.landed_state == mavutil.mavlink.MAV_LANDED_STATE_ON_GROUND

    # Mode change by PX4 (main, sub) and by full custom_mode.
    assert command(m, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, PX4_MANUAL, 0) == MAV_RESULT_ACCEPTED
    deadline = time.time() + 3
    while time.time() < deadline:
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
        if hb and (hb.custom_mode >> 16) & 0xFF == PX4_MANUAL:
            break
    else:
        raise AssertionError("mode did not change to MANUAL")
    full = (PX4_AUTO << 16) | (PX4_AUTO_LOITER << 24)
    assert command(m, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, full, 0) == MAV_RESULT_ACCEPTED
    # Mission mode without a mission is refused with a reason.
    assert command(m, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, PX4_AUTO, PX4_AUTO_MISSION) == MAV_RESULT_DENIED

    # Out-of-range, NaN altitudes are denied and said so.
    STATUSTEXTS.clear()
    assert command(m, mavutil.mavlink.MAV_CMD_DO_CHANGE_ALTITUDE, 40000, 0) == MAV_RESULT_DENIED
    assert command(m, mavutil.mavlink.MAV_CMD_DO_CHANGE_ALTITUDE, math.nan, 0) == MAV_RESULT_DENIED
    assert any("40000" in t and "out of range" in t for t in STATUSTEXTS), STATUSTEXTS
    assert any("NaN" in t for t in STATUSTEXTS), STATUSTEXTS
    # A valid one is accepted.
    assert command(m, mavutil.mavlink.MAV_CMD_DO_CHANGE_ALTITUDE, 15000, 0) == MAV_RESULT_ACCEPTED
    # Unknown commands, known or not to the dialect, get UNSUPPORTED.
    assert command(m, 31999) == MAV_RESULT_UNSUPPORTED
    assert command(m, mavutil.mavlink.MAV_CMD_DO_SET_SERVO, 1, 1500) == MAV_RESULT_UNSUPPORTED


def test_autopilot_version_and_message_interval(autopilot):
    m, _ = connect(autopilot["port"])
    m.mav.command_long_send(m.target_system, m.target_component, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    got = {}
    deadline = time.time() + 3
    while time.time() < deadline and len(got) < 2:
        msg = m.recv_match(type=["AUTOPILOT_VERSION", "COMMAND_ACK"], blocking=True, timeout=1)
        if msg is not None:
            got[msg.get_type()] = msg
    assert got["COMMAND_ACK"].result == MAV_RESULT_ACCEPTED
    v = got["AUTOPILOT_VERSION"]
    caps = v.capabilities
    for bit in ("MISSION_INT", "COMMAND_INT", "SET_POSITION_TARGET_GLOBAL_INT", "MAVLINK2"):
        assert caps & getattr(mavutil.mavlink, f"MAV_PROTOCOL_CAPABILITY_{bit}"), bit
    # 10 Hz ALTITUDE for a while: count them over 2 s.
    assert command(m, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 141, 100_000) == MAV_RESULT_ACCEPTED
    t0 = time.time()
    n = 0
    while time.time() - t0 < 2.0:
        if m.recv_match(type="ALTITUDE", blocking=True, timeout=0.5):
            n += 1
    assert 12 <= n <= 30, n
    # Disabled.
    assert command(m, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 141, -1) == MAV_RESULT_ACCEPTED
    time.sleep(0.3)
    while m.recv_match(type="ALTITUDE", blocking=False):
        pass
    assert m.recv_match(type="ALTITUDE", blocking=True, timeout=1.5) is None
    # Every stream of the table can be re-rated, even one with nothing to say yet: the
    # NAMED_VALUE_FLOAT group, and SCALED_PRESSURE before any sensor data (no simulator
    # here). Requesting the latter now is TEMPORARILY_REJECTED, an unknown id UNSUPPORTED.
    assert command(m, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 251, 500_000) == MAV_RESULT_ACCEPTED
    assert command(m, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 29, 500_000) == MAV_RESULT_ACCEPTED
    assert command(m, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 29) == mavutil.mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert command(m, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 9999) == MAV_RESULT_UNSUPPORTED


def test_bad_input_leaves_the_autopilot_running_and_answering(autopilot):
    m, _ = connect(autopilot["port"])
    rng = random.Random(1234)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for _ in range(500):
        n = rng.randint(0, 300)
        payload = bytes(rng.getrandbits(8) for _ in range(n))
        if rng.random() < 0.3:
            payload = b"\xfd" + payload  # looks like a MAVLink 2 start
        raw.sendto(payload, ("127.0.0.1", autopilot["port"]))
    # A truncated real frame and a frame with a broken CRC.
    good = m.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(m.mav)
    raw.sendto(good[: len(good) // 2], ("127.0.0.1", autopilot["port"]))
    raw.sendto(good[:-1] + bytes([good[-1] ^ 0xFF]), ("127.0.0.1", autopilot["port"]))
    # NaN setpoints by position target.
    m.mav.set_position_target_global_int_send(0, 1, 1, mavutil.mavlink.MAV_FRAME_GLOBAL_INT, 0b0000111111111000, 0, 0, math.nan, 0, 0, 0, 0, 0, 0, 0, 0)
    time.sleep(0.5)
    assert autopilot["proc"].alive()
    assert command(m, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV_RESULT_ACCEPTED
    hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
    assert hb is not None


def test_one_clients_message_interval_does_not_silence_another_on_the_same_udpin_port(autopilot):
    """Regression: rates were per link, so on a udpin port shared by two ground stations one
    client's SET_MESSAGE_INTERVAL -1 switched the stream off for both. Now per peer."""
    a, _ = connect(autopilot["port"])
    b = mavutil.mavlink_connection(f"udpout:127.0.0.1:{autopilot['port']}", source_system=254, source_component=190)
    b.mav.heartbeat_send(6, 8, 0, 0, 0)
    assert b.recv_match(type="ALTITUDE", blocking=True, timeout=3) is not None
    assert command(a, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 141, -1) == MAV_RESULT_ACCEPTED
    time.sleep(0.3)
    while a.recv_match(type="ALTITUDE", blocking=False):
        pass
    while b.recv_match(type="ALTITUDE", blocking=False):
        pass
    counts = {"a": 0, "b": 0}
    t0 = time.time()
    while time.time() - t0 < 2.0:
        a.mav.heartbeat_send(6, 8, 0, 0, 0)
        b.mav.heartbeat_send(6, 8, 0, 0, 0)
        for name, m in (("a", a), ("b", b)):
            while m.recv_match(type="ALTITUDE", blocking=True, timeout=0.1) is not None:
                counts[name] += 1
    assert counts["a"] == 0, counts
    # ALTITUDE is 2 Hz by default: about 4 in 2 s.
    assert counts["b"] >= 3, counts
    # b's own request changes only b.
    assert command(b, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 141, 100_000) == MAV_RESULT_ACCEPTED
    assert a.recv_match(type="ALTITUDE", blocking=True, timeout=1.0) is None
