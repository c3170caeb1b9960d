"""The mission protocol of balloon-autopilot driven by a pymavlink ground station over real UDP:
upload and download, a lossy link (20 % of MISSION_ITEM_INT datagrams dropped by a seeded
proxy), malformed uploads refused with the right MAV_MISSION_RESULT while the previous mission
stays, fence/rally, set current, clear, and the mission store across restarts (a damaged store
is reported and ignored). No simulator runs here: these are the vehicle's services.
"""

from __future__ import annotations

import math
import time

import pytest

from mission_client import (
    MAV,
    Item,
    LossyProxy,
    command,
    connect,
    download,
    mission_current,
    start_autopilot,
    send_item,
    upload,
)

# Generous: many request/answer round trips on a possibly loaded CI machine.
pytestmark = pytest.mark.timeout(600)

GLOBAL_INT = MAV.MAV_FRAME_GLOBAL_INT
REL_INT = MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
NO_FRAME = MAV.MAV_FRAME_MISSION


def profile() -> list[Item]:
    """Takeoff to 20 km, then loiters at 20, 10 and 15 km (the event-driven profile)."""
    return [
        Item(0, MAV.MAV_CMD_NAV_TAKEOFF, GLOBAL_INT, z=20_000.0, current=1, x=473_977_418, y=85_455_939),
        Item(1, MAV.MAV_CMD_NAV_LOITER_TIME, GLOBAL_INT, p1=600.0, z=20_000.0),
        Item(2, MAV.MAV_CMD_NAV_LOITER_TIME, REL_INT, p1=600.0, z=9_990.0),
        Item(3, MAV.MAV_CMD_NAV_LOITER_TIME, GLOBAL_INT, p1=600.0, p4=math.nan, z=15_000.0),
    ]


def long_mission(n: int) -> list[Item]:
    """n items of every supported kind, each different, all valid."""
    kinds = [
        lambda s: Item(s, MAV.MAV_CMD_NAV_WAYPOINT, GLOBAL_INT, p1=float(s), z=12_000.0 + s, x=s * 1000, y=-s * 1000),
        lambda s: Item(s, MAV.MAV_CMD_DO_CHANGE_ALTITUDE, NO_FRAME, p1=11_000.0 + s, p2=0.0),
        lambda s: Item(s, MAV.MAV_CMD_NAV_DELAY, NO_FRAME, p1=float(s), p2=-1, p3=-1, p4=-1),
        lambda s: Item(s, MAV.MAV_CMD_NAV_LOITER_TIME, REL_INT, p1=10.0 + s, z=13_000.0 + s),
        lambda s: Item(s, MAV.MAV_CMD_CONDITION_DELAY, NO_FRAME, p1=0.5 * s),
    ]
    items = [kinds[s % len(kinds)](s) for s in range(n)]
    items[0].current = 1
    return items


@pytest.fixture
def vehicle(balloon_bin, spawn, free_udp_port, tmp_path):
    gcs = free_udp_port()
    sim = free_udp_port()
    store = tmp_path / "mission.store"
    proc = start_autopilot(spawn, balloon_bin, gcs, sim, tmp_path, "--mission-store", store)
    return {"proc": proc, "gcs": gcs, "sim": sim, "store": store}


def keys(items):
    return [it.key() for it in items]


def test_upload_then_download_round_trips_and_marks_current(vehicle):
    m = connect(vehicle["gcs"])
    t = upload(m, profile())
    assert t.result == MAV.MAV_MISSION_ACCEPTED, t
    assert t.requests == [0, 1, 2, 3], "every item requested once, in order"
    got = download(m)
    assert keys(got) == keys(profile())
    assert [it.current for it in got] == [1, 0, 0, 0]
    cur = mission_current(m, where=lambda c: c.total == 4)
    assert (cur.seq, cur.mission_state) == (0, MAV.MISSION_STATE_NOT_STARTED)


def test_upload_through_a_lossy_link_completes_with_the_same_mission(vehicle):
    proxy = LossyProxy(vehicle["gcs"], drop_ids={MAV.MAVLINK_MSG_ID_MISSION_ITEM_INT}, drop_fraction=0.2, seed=20240605)
    try:
        m = connect(proxy.port)
        items = long_mission(40)
        t = upload(m, items, timeout_s=120)
        assert t.result == MAV.MAV_MISSION_ACCEPTED, t
        # The proxy really dropped items, and the vehicle re-requested each of them.
        assert proxy.dropped >= 4, (proxy.dropped, proxy.passed)
        assert len(t.requests) >= 40 + proxy.dropped
        assert sorted(set(t.requests)) == list(range(40))
        print(f"lossy upload: {proxy.dropped} of {proxy.dropped + proxy.passed} items dropped, {len(t.requests)} requests")
    finally:
        proxy.close()
    # A direct download shows the same mission on the vehicle.
    m = connect(vehicle["gcs"], source_system=254)
    assert keys(download(m)) == keys(items)


def refused(m, items, count=None):
    t = upload(m, items, count=count, timeout_s=30)
    assert t.result is not None, f"no MISSION_ACK ({t})"
    return t


def test_malformed_uploads_are_refused_and_the_mission_stays(vehicle):
    m = connect(vehicle["gcs"])
    assert upload(m, profile()).result == MAV.MAV_MISSION_ACCEPTED
    first = profile()[0]
    cases = [
        # (name, items, count, expected result, a word of the STATUSTEXT)
        ("unsupported command", [first, Item(1, MAV.MAV_CMD_DO_CHANGE_SPEED, NO_FRAME, p1=1, p2=5)], None, MAV.MAV_MISSION_UNSUPPORTED, "not supported"),
        ("command unknown to the dialect", [first, Item(1, 60_000, GLOBAL_INT, z=100.0)], None, MAV.MAV_MISSION_UNSUPPORTED, "60000"),
        ("unsupported frame", [first, Item(1, MAV.MAV_CMD_NAV_WAYPOINT, MAV.MAV_FRAME_LOCAL_NED, z=100.0)], None, MAV.MAV_MISSION_UNSUPPORTED_FRAME, "frame"),
        ("NaN altitude", [first, Item(1, MAV.MAV_CMD_NAV_WAYPOINT, GLOBAL_INT, z=math.nan)], None, MAV.MAV_MISSION_INVALID_PARAM7, "finite"),
        ("above the ceiling", [first, Item(1, MAV.MAV_CMD_NAV_TAKEOFF, GLOBAL_INT, z=30_000.0)], None, MAV.MAV_MISSION_INVALID_PARAM7, "ceiling"),
        ("jump beyond the mission", [first, Item(1, MAV.MAV_CMD_DO_JUMP, NO_FRAME, p1=9, p2=1)], None, MAV.MAV_MISSION_INVALID_PARAM1, "DO_JUMP"),
        ("too many items", [first], 5000, MAV.MAV_MISSION_NO_SPACE, "at most"),
    ]
    for name, items, count, want, word in cases:
        t = refused(m, items, count)
        assert t.result == want, f"{name}: {t}"
        # STATUSTEXT comes in 50-character chunks: join them.
        assert word in "".join(t.statustexts), f"{name}: {t.statustexts}"
        assert keys(download(m)) == keys(profile()), f"{name}: the previous mission must stay"
    # A wrong count: 2 announced, and the request for item 1 answered with item seq 3.
    m.mav.mission_count_send(m.target_system, m.target_component, 2, MAV.MAV_MISSION_TYPE_MISSION)
    answered, ack = [], None
    deadline = time.time() + 20
    while ack is None and time.time() < deadline:
        msg = m.recv_match(type=["MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True, timeout=0.5)
        if msg is None or (msg.get_type() == "MISSION_REQUEST_INT" and msg.seq in answered):
            continue
        if msg.get_type() == "MISSION_ACK":
            ack = msg
        elif msg.seq == 0:
            send_item(m, first)
            answered.append(0)
        else:
            send_item(m, Item(3, MAV.MAV_CMD_NAV_WAYPOINT, GLOBAL_INT, z=100.0))
            answered.append(msg.seq)
    assert ack is not None and ack.type == MAV.MAV_MISSION_INVALID_SEQUENCE, ack
    assert keys(download(m)) == keys(profile()), "wrong count: the previous mission must stay"


def test_a_stalled_upload_is_cancelled_and_a_second_client_is_denied_meanwhile(vehicle):
    m = connect(vehicle["gcs"])
    assert upload(m, profile()).result == MAV.MAV_MISSION_ACCEPTED
    other = connect(vehicle["gcs"], source_system=254)
    # m announces 3 items and then goes silent: the vehicle re-requests item 0, then gives up.
    m.mav.mission_count_send(m.target_system, m.target_component, 3, MAV.MAV_MISSION_TYPE_MISSION)
    # Meanwhile a second ground station is refused.
    t = upload(other, profile()[:1], timeout_s=5)
    assert t.result == MAV.MAV_MISSION_DENIED, t
    requests, ack = [], None
    deadline = time.time() + 10
    while ack is None and time.time() < deadline:
        msg = m.recv_match(type=["MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True, timeout=0.5)
        if msg is None:
            continue
        if msg.get_type() == "MISSION_ACK":
            ack = msg
        else:
            requests.append(msg.seq)
    assert ack is not None and ack.type == MAV.MAV_MISSION_OPERATION_CANCELLED, ack
    assert requests == [0] * 6, f"the first request and 5 re-requests: {requests}"
    assert keys(download(m)) == keys(profile())
    # Now the second station may upload.
    assert upload(other, profile()[:2]).result == MAV.MAV_MISSION_ACCEPTED
    assert keys(download(m)) == keys(profile()[:2])


def test_legacy_requests_fence_rally_set_current_and_clear(vehicle):
    m = connect(vehicle["gcs"])
    assert upload(m, profile()).result == MAV.MAV_MISSION_ACCEPTED
    # Legacy MISSION_REQUEST is answered with MISSION_ITEM_INT.
    m.mav.mission_request_send(m.target_system, m.target_component, 2, MAV.MAV_MISSION_TYPE_MISSION)
    msg = m.recv_match(type=["MISSION_ITEM_INT", "MISSION_ITEM"], blocking=True, timeout=3)
    assert msg is not None and msg.get_type() == "MISSION_ITEM_INT" and msg.seq == 2, msg
    # Fence: an empty download, then an accepted upload that downloads back (the fence
    # protocol proper is tested in test_fence_termination.py). Rally: refused.
    fence = [Item(0, MAV.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, MAV.MAV_FRAME_GLOBAL, p1=100_000.0, x=400_000_000, y=1_160_000_000)]
    assert download(m, mission_type=MAV.MAV_MISSION_TYPE_FENCE) == []
    assert upload(m, fence, mission_type=MAV.MAV_MISSION_TYPE_FENCE).result == MAV.MAV_MISSION_ACCEPTED
    assert [it.command for it in download(m, mission_type=MAV.MAV_MISSION_TYPE_FENCE)] == [MAV.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION]
    assert download(m, mission_type=MAV.MAV_MISSION_TYPE_RALLY) == []
    assert upload(m, fence, mission_type=MAV.MAV_MISSION_TYPE_RALLY).result == MAV.MAV_MISSION_UNSUPPORTED
    # MISSION_SET_CURRENT is answered by MISSION_CURRENT.
    m.mav.mission_set_current_send(m.target_system, m.target_component, 2)
    assert mission_current(m, where=lambda c: c.seq == 2).total == 4
    # DO_SET_MISSION_CURRENT: accepted in range, FAILED beyond.
    assert command(m, MAV.MAV_CMD_DO_SET_MISSION_CURRENT, 1, 0) == MAV.MAV_RESULT_ACCEPTED
    mission_current(m, where=lambda c: c.seq == 1)
    assert command(m, MAV.MAV_CMD_DO_SET_MISSION_CURRENT, 9, 0) == MAV.MAV_RESULT_FAILED
    assert [it.current for it in download(m)] == [0, 1, 0, 0]
    # Clear.
    m.mav.mission_clear_all_send(m.target_system, m.target_component, MAV.MAV_MISSION_TYPE_MISSION)
    ack = m.recv_match(type="MISSION_ACK", blocking=True, timeout=3)
    assert ack is not None and ack.type == MAV.MAV_MISSION_ACCEPTED
    assert download(m) == []
    mission_current(m, where=lambda c: c.total == 0 and c.mission_state == MAV.MISSION_STATE_NO_MISSION)


def test_mission_and_current_item_survive_a_restart(vehicle, balloon_bin, spawn, tmp_path):
    m = connect(vehicle["gcs"])
    assert upload(m, profile()).result == MAV.MAV_MISSION_ACCEPTED
    m.mav.mission_set_current_send(m.target_system, m.target_component, 2)
    mission_current(m, where=lambda c: c.seq == 2)
    time.sleep(0.5)
    vehicle["proc"].kill()
    m.close()
    again = start_autopilot(spawn, balloon_bin, vehicle["gcs"], vehicle["sim"], tmp_path, "--mission-store", vehicle["store"], name="autopilot-again")
    m = connect(vehicle["gcs"])
    assert keys(download(m)) == keys(profile())
    cur = mission_current(m, where=lambda c: c.total == 4)
    assert cur.seq == 2, cur
    assert again.alive()
    assert "restored" in again.log()


def test_a_damaged_store_is_reported_and_ignored(balloon_bin, spawn, free_udp_port, tmp_path):
    from pymavlink import mavutil

    store = tmp_path / "mission.store"
    store.write_text("balloon-autopilot mission store 1\ncount 2\ncurrent 0\nitem 0 0 22 0 1 0 0 0 0 0 0 20000\n")
    # A ground station that listens before the vehicle starts (udpout from the vehicle), so
    # the startup STATUSTEXT is heard.
    gcs = free_udp_port()
    listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs}", source_system=255, source_component=190)
    proc = spawn(
        [balloon_bin("balloon-autopilot"), "--gcs", f"udpout:127.0.0.1:{gcs}", "--sim", f"udpin:127.0.0.1:{free_udp_port()}", "--mission-store", store],
        name="autopilot",
    )
    texts, total = [], None
    deadline = time.time() + 20
    while time.time() < deadline and (not any("damaged" in t for t in texts) or total is None):
        msg = listener.recv_match(type=["STATUSTEXT", "MISSION_CURRENT"], blocking=True, timeout=0.5)
        if msg is None:
            continue
        if msg.get_type() == "STATUSTEXT":
            texts.append(msg.text)
        else:
            total = msg.total
    assert any("damaged" in t for t in texts), texts
    assert total == 0, "no mission after a damaged store"
    assert proc.alive()
    assert "damaged" in proc.log() and "cut short" in proc.log()
    # The vehicle still works: an upload replaces the damaged store.
    listener.target_system, listener.target_component = 1, 1
    assert upload(listener, profile()).result == MAV.MAV_MISSION_ACCEPTED
    assert store.read_text().count("\nitem ") == 4
