"""Missions changed while one is flying, in lockstep with balloon-sim, from pymavlink: an upload
that stalls half-way leaves the flying mission in force; pause into ALTHOLD holds the target and
resume continues the same item; a complete upload replaces the mission at once and the new one
is flown from item 0.
"""

from __future__ import annotations

import time

import pytest

from mission_client import (
    MAV,
    PX4_AUTO,
    PX4_AUTO_LOITER,
    PX4_AUTO_MISSION,
    Item,
    command,
    connect,
    mission_current,
    recv,
    send_item,
    set_mode,
    start_autopilot,
    start_sim,
    upload,
)

NO_FRAME = MAV.MAV_FRAME_MISSION


def target_altitude(m, timeout_s=10.0) -> float:
    """The autopilot's altitude target, from its TGT_ALT NAMED_VALUE_FLOAT (1 Hz)."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        msg = recv(m, "NAMED_VALUE_FLOAT")
        if msg is not None and msg.name == "TGT_ALT":
            return msg.value
    raise AssertionError("no TGT_ALT")


def wait_target(m, want_m, timeout_s=30.0):
    deadline = time.time() + timeout_s
    last = None
    while time.time() < deadline:
        last = target_altitude(m)
        if abs(last - want_m) < 1.0:
            return
    raise AssertionError(f"target {want_m} m not set (last {last})")


@pytest.mark.timeout(900)
def test_a_flying_mission_stays_until_an_upload_completes_and_pauses_and_resumes(balloon_bin, spawn, free_udp_port, tmp_path):
    gcs, sim = free_udp_port(), free_udp_port()
    ap = start_autopilot(spawn, balloon_bin, gcs, sim, tmp_path)
    sm = start_sim(spawn, balloon_bin, sim, tmp_path)
    m = connect(gcs)
    # 15 km, then a long wait (many wall-clock seconds even at lockstep speed), then 10 km.
    flying = [
        Item(0, MAV.MAV_CMD_DO_CHANGE_ALTITUDE, NO_FRAME, p1=15_000.0, p2=0, current=1),
        Item(1, MAV.MAV_CMD_NAV_DELAY, NO_FRAME, p1=2_000_000.0, p2=-1, p3=-1, p4=-1),
        Item(2, MAV.MAV_CMD_DO_CHANGE_ALTITUDE, NO_FRAME, p1=10_000.0, p2=0),
    ]
    assert upload(m, flying).result == MAV.MAV_MISSION_ACCEPTED
    assert command(m, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV.MAV_RESULT_ACCEPTED
    assert set_mode(m, PX4_AUTO, PX4_AUTO_MISSION) == MAV.MAV_RESULT_ACCEPTED
    mission_current(m, where=lambda c: c.seq == 1 and c.mission_state == MAV.MISSION_STATE_ACTIVE)
    wait_target(m, 15_000.0)

    # An upload that stalls after its first item: the flying mission goes on.
    m.mav.mission_count_send(m.target_system, m.target_component, 2, MAV.MAV_MISSION_TYPE_MISSION)
    req = recv(m, "MISSION_REQUEST_INT", 5)
    assert req is not None and req.seq == 0
    send_item(m, Item(0, MAV.MAV_CMD_DO_CHANGE_ALTITUDE, NO_FRAME, p1=12_000.0, p2=0, current=1))
    ack = None
    deadline = time.time() + 10
    while ack is None and time.time() < deadline:
        msg = recv(m, ["MISSION_ACK", "MISSION_CURRENT"], 0.5)
        if msg is None:
            continue
        if msg.get_type() == "MISSION_ACK":
            ack = msg
        else:
            assert (msg.total, msg.mission_state) == (3, MAV.MISSION_STATE_ACTIVE), "the old mission flies on"
    assert ack is not None and ack.type == MAV.MAV_MISSION_OPERATION_CANCELLED
    cur = mission_current(m)
    assert (cur.seq, cur.total, cur.mission_state) == (1, 3, MAV.MISSION_STATE_ACTIVE)
    assert abs(target_altitude(m) - 15_000.0) < 1.0

    # Pause into ALTHOLD: the target is held; resume: the same item goes on.
    assert set_mode(m, PX4_AUTO, PX4_AUTO_LOITER) == MAV.MAV_RESULT_ACCEPTED
    mission_current(m, where=lambda c: c.mission_state == MAV.MISSION_STATE_PAUSED)
    assert abs(target_altitude(m) - 15_000.0) < 1.0
    assert set_mode(m, PX4_AUTO, PX4_AUTO_MISSION) == MAV.MAV_RESULT_ACCEPTED
    cur = mission_current(m, where=lambda c: c.mission_state == MAV.MISSION_STATE_ACTIVE)
    assert cur.seq == 1

    # A complete upload replaces the mission at once; the new one starts at item 0.
    new = [
        Item(0, MAV.MAV_CMD_DO_CHANGE_ALTITUDE, NO_FRAME, p1=12_000.0, p2=0, current=1),
        Item(1, MAV.MAV_CMD_NAV_LOITER_UNLIM, MAV.MAV_FRAME_GLOBAL_INT, z=12_000.0),
    ]
    assert upload(m, new).result == MAV.MAV_MISSION_ACCEPTED
    mission_current(m, where=lambda c: c.total == 2 and c.mission_state == MAV.MISSION_STATE_ACTIVE)
    wait_target(m, 12_000.0)
    assert ap.alive() and sm.alive()
