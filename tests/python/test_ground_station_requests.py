"""What ground stations ask for on connection, asked by the real clients.

- QGroundControl's initial connection (src/Vehicle/InitialConnectStateMachine.cc): REQUEST_MESSAGE
  AUTOPILOT_VERSION, PROTOCOL_VERSION (without an answer QGC caps the link at MAVLink 1),
  AVAILABLE_MODES, COMPONENT_METADATA (UNSUPPORTED: QGC then goes on without it), the parameter
  list, the mission, fence and rally lists. Replayed here with pymavlink, message by message.
- TIMESYNC answered as PX4 / ArduPilot do; GET_MESSAGE_INTERVAL per client; LOCAL_POSITION_NED.
- MAVSDK's health after start with a simulator: global / local / home position ok and armable
  (SYS_STATUS PREARM_CHECK) once the vehicle can really be released.
"""

from __future__ import annotations

import struct
import time

import pytest
from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
from mavsdk.plugins.telemetry import Telemetry
from pymavlink.dialects.v20 import ardupilotmega as MAV

from mission_client import connect, keepalive, start_autopilot, start_sim, wait_for

ACCEPTED, UNSUPPORTED = MAV.MAV_RESULT_ACCEPTED, MAV.MAV_RESULT_UNSUPPORTED
PROTOCOL_VERSION, COMPONENT_METADATA, AVAILABLE_MODES = 300, 397, 435


def ask(m, cmd: int, params: list[float], reply: str | None, timeout_s: float = 5.0):
    """COMMAND_LONG resent each second until its ACK (and the reply message, if one is
    expected) came; (ack result, reply or None)."""
    p = params + [0.0] * (7 - len(params))
    deadline = time.time() + timeout_s
    result, msg = None, None
    while time.time() < deadline and (result is None or (reply and msg is None and result == ACCEPTED)):
        m.mav.command_long_send(m.target_system, m.target_component, cmd, 0, *p)
        end = time.time() + 1.0
        while time.time() < end:
            keepalive(m)
            got = m.recv_match(type=["COMMAND_ACK", reply or "COMMAND_ACK"], blocking=True, timeout=0.2)
            if got is None:
                continue
            if got.get_type() == "COMMAND_ACK" and got.command == cmd:
                result = got.result
            elif reply and got.get_type() == reply:
                msg = got
            if result is not None and (not reply or msg is not None or result != ACCEPTED):
                break
    assert result is not None, f"no COMMAND_ACK for {cmd}"
    return result, msg


def protocol_version(unknown) -> tuple[int, int, int]:
    """(version, min_version, max_version) of a PROTOCOL_VERSION frame pymavlink could not
    decode: its data is the whole MAVLink 2 frame (10 header bytes, then the payload, whose
    trailing zeros MAVLink 2 trims; the uint16 fields come first)."""
    frame = bytes(unknown.data)
    assert frame[0] == 0xFD, frame
    payload = frame[10 : 10 + frame[1]].ljust(22, b"\0")
    return struct.unpack_from("<HHH", payload)


def first(m, msg_type: str, timeout_s: float = 5.0, where=lambda msg: True):
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        keepalive(m)
        msg = m.recv_match(type=msg_type, blocking=True, timeout=0.3)
        if msg is not None and where(msg):
            return msg
    raise AssertionError(f"no {msg_type} within {timeout_s} s")


@pytest.fixture
def vehicle(balloon_bin, spawn, free_udp_port, tmp_path):
    gcs, sim = free_udp_port(), free_udp_port()
    ap = start_autopilot(spawn, balloon_bin, gcs, sim, tmp_path)
    sm = start_sim(spawn, balloon_bin, sim, tmp_path, speed=1)
    return gcs, ap, sm


@pytest.mark.timeout(120)
def test_qgc_initial_connection_is_answered_in_full(vehicle):
    gcs, ap, _ = vehicle
    m = connect(gcs)
    rm = MAV.MAV_CMD_REQUEST_MESSAGE

    result, v = ask(m, rm, [MAV.MAVLINK_MSG_ID_AUTOPILOT_VERSION], "AUTOPILOT_VERSION")
    assert result == ACCEPTED and v.capabilities & MAV.MAV_PROTOCOL_CAPABILITY_MAVLINK2

    # Regression: was UNSUPPORTED, and QGC then capped the vehicle at MAVLink 1. pymavlink
    # 2.4.50 no longer knows the (deprecated) message: it arrives as UNKNOWN_300.
    result, pv = ask(m, rm, [PROTOCOL_VERSION], "UNKNOWN_300")
    assert result == ACCEPTED
    assert protocol_version(pv) == (200, 100, 200)
    # The deprecated command older QGC versions send.
    result, pv = ask(m, MAV.MAV_CMD_REQUEST_PROTOCOL_VERSION, [1], "UNKNOWN_300")
    assert result == ACCEPTED and protocol_version(pv) == (200, 100, 200)

    result, modes = ask(m, rm, [AVAILABLE_MODES, 0], "AVAILABLE_MODES")
    assert result == ACCEPTED and modes.number_modes == 3

    # Component metadata is not offered: the answer QGC goes on from.
    result, _ = ask(m, rm, [COMPONENT_METADATA], None)
    assert result == UNSUPPORTED

    m.mav.param_request_list_send(m.target_system, m.target_component)
    p = first(m, "PARAM_VALUE")
    names = {p.param_id}
    deadline = time.time() + 10
    while len(names) < p.param_count and time.time() < deadline:
        msg = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if msg is not None:
            names.add(msg.param_id)
    assert len(names) == p.param_count, f"{len(names)} of {p.param_count} parameters"

    for mission_type in (MAV.MAV_MISSION_TYPE_MISSION, MAV.MAV_MISSION_TYPE_FENCE, MAV.MAV_MISSION_TYPE_RALLY):
        m.mav.mission_request_list_send(m.target_system, m.target_component, mission_type)
        c = first(m, "MISSION_COUNT", where=lambda c: c.mission_type == mission_type)
        assert c.count == 0
    assert ap.alive()


@pytest.mark.timeout(120)
def test_timesync_message_interval_and_local_position(vehicle):
    gcs, ap, _ = vehicle
    m = connect(gcs)
    other = connect(gcs, source_system=254)

    # TIMESYNC: tc1 = the vehicle's clock (ns, > 0), ts1 echoed (pymavlink 2.4.50's TIMESYNC
    # has no target fields: a request for everyone).
    ts1 = time.monotonic_ns()
    m.mav.timesync_send(0, ts1)
    reply = first(m, "TIMESYNC", where=lambda t: t.ts1 == ts1)
    assert reply.tc1 > 0

    # GET_MESSAGE_INTERVAL: the default, then what this client set; the other client keeps
    # its own.
    gmi = MAV.MAV_CMD_GET_MESSAGE_INTERVAL
    gpi = MAV.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
    result, mi = ask(m, gmi, [gpi], "MESSAGE_INTERVAL")
    assert result == ACCEPTED and (mi.message_id, mi.interval_us) == (gpi, 500_000)
    assert ask(m, MAV.MAV_CMD_SET_MESSAGE_INTERVAL, [gpi, 1_000_000], None)[0] == ACCEPTED
    assert ask(m, gmi, [gpi], "MESSAGE_INTERVAL")[1].interval_us == 1_000_000
    assert ask(other, gmi, [gpi], "MESSAGE_INTERVAL")[1].interval_us == 500_000
    # A message the vehicle never sends: 0, "not available".
    assert ask(m, gmi, [MAV.MAVLINK_MSG_ID_RAW_IMU], "MESSAGE_INTERVAL")[1].interval_us == 0

    # LOCAL_POSITION_NED at 1 Hz: at home on the ground (held), z = -(altitude above home).
    lp = first(m, "LOCAL_POSITION_NED", timeout_s=5)
    gp = first(m, "GLOBAL_POSITION_INT", timeout_s=5)
    assert abs(lp.z + gp.relative_alt / 1000.0) < 5.0, (lp, gp)
    assert abs(lp.x) < 100 and abs(lp.y) < 100, lp
    assert ap.alive()


@pytest.mark.timeout(120)
def test_mavsdk_health_position_home_and_armable_turn_ok_after_start(vehicle):
    gcs, ap, _ = vehicle
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        assert mavsdk.add_any_connection(f"udpout://127.0.0.1:{gcs}") == ConnectionResult.SUCCESS
        system = mavsdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK found no autopilot"
        telemetry = Telemetry(system)

        def ready():
            h = telemetry.health()
            return h.is_global_position_ok and h.is_local_position_ok and h.is_home_position_ok and h.is_armable and h

        h = wait_for("MAVSDK health: position, home, armable", ready, 20)
        # MAVSDK's health_all_ok also needs gyro, accelerometer and magnetometer calibration,
        # which it reads only from SYS_STATUS sensors that are present: the vehicle has none
        # (docs/mavlink.md, "Known issues"), so those stay false and so does health_all_ok.
        assert not (h.is_gyrometer_calibration_ok or h.is_accelerometer_calibration_ok or h.is_magnetometer_calibration_ok)
        print(f"MAVSDK health after start: {h}, health_all_ok={telemetry.health_all_ok()}")
    finally:
        mavsdk.destroy()
    assert ap.alive()
