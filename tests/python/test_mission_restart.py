"""The event-driven 20/10/15 km profile survives an autopilot restart mid-mission, in lockstep
with balloon-sim: uploaded by pymavlink, flown past the 20 km takeoff, the autopilot killed
(SIGTERM, then SIGKILL if it lingers) and started again on the same mission store; the
restarted vehicle has the same mission at the same current item, and arming in MISSION mode
resumes it there and flies it to completion.

While the autopilot is down the simulator waits (lockstep: it resends its sensor set until an
answer comes), so no simulated time passes unanswered.
"""

from __future__ import annotations

import time

import pytest

from mission_client import (
    MAV,
    PX4_AUTO,
    PX4_AUTO_MISSION,
    Item,
    command,
    connect,
    download,
    mission_current,
    recv,
    set_mode,
    start_autopilot,
    start_sim,
    upload,
)

GLOBAL_INT = MAV.MAV_FRAME_GLOBAL_INT


def event_profile() -> list[Item]:
    """mission/profile_event.plan as the vehicle holds it (no home item)."""
    return [
        Item(0, MAV.MAV_CMD_NAV_TAKEOFF, MAV.MAV_FRAME_GLOBAL, z=20_000.0, current=1),
        Item(1, MAV.MAV_CMD_NAV_LOITER_TIME, MAV.MAV_FRAME_GLOBAL, p1=600.0, z=20_000.0),
        Item(2, MAV.MAV_CMD_NAV_LOITER_TIME, MAV.MAV_FRAME_GLOBAL, p1=600.0, z=10_000.0),
        Item(3, MAV.MAV_CMD_NAV_LOITER_TIME, MAV.MAV_FRAME_GLOBAL, p1=600.0, z=15_000.0),
    ]


def stored_current(store) -> int:
    for line in store.read_text().splitlines():
        if line.startswith("current "):
            return int(line.split()[1])
    raise AssertionError(f"no current line in {store.read_text()!r}")


def reached_items(m, until_seq: int, timeout_s: float, alive) -> list[int]:
    reached = []
    deadline = time.time() + timeout_s
    while until_seq not in reached and time.time() < deadline:
        msg = recv(m, "MISSION_ITEM_REACHED")
        if msg is not None and msg.seq not in reached:
            reached.append(msg.seq)
        assert alive(), "a process died"
    assert until_seq in reached, f"item {until_seq} not reached within {timeout_s} s: {reached}"
    return reached


@pytest.mark.timeout(3000)
def test_the_profile_survives_an_autopilot_restart_mid_mission(balloon_bin, spawn, free_udp_port, tmp_path):
    gcs, sim = free_udp_port(), free_udp_port()
    store = tmp_path / "mission.store"
    ap = start_autopilot(spawn, balloon_bin, gcs, sim, tmp_path, "--mission-store", store)
    sm = start_sim(spawn, balloon_bin, sim, tmp_path)
    m = connect(gcs)
    assert upload(m, event_profile()).result == MAV.MAV_MISSION_ACCEPTED
    assert command(m, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV.MAV_RESULT_ACCEPTED
    assert set_mode(m, PX4_AUTO, PX4_AUTO_MISSION) == MAV.MAV_RESULT_ACCEPTED
    # Fly past the takeoff (20 km reached), then kill the autopilot mid-mission.
    reached_items(m, 0, 1500, lambda: ap.alive() and sm.alive())
    mission_current(m, timeout_s=30, where=lambda c: c.seq >= 1)
    time.sleep(0.3)  # the store is rewritten when the current item changes
    ap.kill()
    m.close()
    resume_at = stored_current(store)
    assert resume_at >= 1, "the store holds the current item"
    assert sm.alive(), "the simulator waits for the autopilot"

    ap2 = start_autopilot(spawn, balloon_bin, gcs, sim, tmp_path, "--mission-store", store, name="autopilot-restarted")
    m = connect(gcs)
    assert [it.key() for it in download(m)] == [it.key() for it in event_profile()]
    cur = mission_current(m, where=lambda c: c.total == 4)
    assert (cur.seq, cur.mission_state) == (resume_at, MAV.MISSION_STATE_NOT_STARTED), (cur.seq, cur.mission_state)
    assert f"current item {resume_at}" in ap2.log()
    # The operator resumes: MISSION mode, arm. The mission goes on from the stored item.
    assert set_mode(m, PX4_AUTO, PX4_AUTO_MISSION) == MAV.MAV_RESULT_ACCEPTED
    assert command(m, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV.MAV_RESULT_ACCEPTED
    start = time.time()
    reached = reached_items(m, 3, 2000, lambda: ap2.alive() and sm.alive())
    assert min(reached) >= resume_at, f"items before {resume_at} must not be flown again: {reached}"
    done = mission_current(m, timeout_s=30, where=lambda c: c.mission_state == MAV.MISSION_STATE_COMPLETE)
    assert done.seq == 3
    pos = recv(m, "GLOBAL_POSITION_INT", 5)
    assert abs(pos.alt / 1000.0 - 15_000.0) < 1_000.0, pos
    print(f"restart at item {resume_at}; the rest of the profile flown in {time.time() - start:.1f} s wall")
