"""The high-latency link (satellite modems), with pymavlink and MAVProxy: a `--gcs` link
marked `?high-latency=1` carries HIGH_LATENCY2 once a second and nothing else (no HEARTBEAT,
no parameter or mission answers, no STATUSTEXT), while a normal link beside it carries the
usual telemetry and no HIGH_LATENCY2; MAV_CMD_CONTROL_HIGH_LATENCY (MAVProxy `link hl off` /
`link hl on`) stops and restarts it, acknowledged on the high-latency link itself."""

from __future__ import annotations

import time

import pytest

from mavproxy_client import MavProxy
from mission_client import MAV, connect, keepalive, start_sim


def start(spawn, balloon_bin, tmp_path, hl_port, normal_port, sim_port):
    return spawn(
        [
            balloon_bin("balloon-autopilot"),
            "--gcs", f"udpin:127.0.0.1:{hl_port}?high-latency=1",
            "--gcs", f"udpin:127.0.0.1:{normal_port}",
            "--sim", f"udpin:127.0.0.1:{sim_port}",
            "--params", tmp_path / "params.txt",
        ],
        name="autopilot",
    )


def collect(m, seconds: float) -> dict[str, int]:
    """Message types seen from the vehicle in `seconds` (heartbeats sent meanwhile)."""
    seen: dict[str, int] = {}
    end = time.time() + seconds
    while time.time() < end:
        keepalive(m)
        msg = m.recv_match(blocking=True, timeout=0.2)
        if msg is not None and msg.get_srcSystem() == 1:
            seen[msg.get_type()] = seen.get(msg.get_type(), 0) + 1
    return seen


def drain(m) -> None:
    """Discards what the link has already received: a peer that was not read while the mode
    changed still holds the messages sent before the change in its socket."""
    while m.recv_match(blocking=False) is not None:
        pass


def hl_link(port: int, source_system=255):
    """A pymavlink link to a high-latency udpin port: it hears only HIGH_LATENCY2."""
    from pymavlink import mavutil
    import os

    os.environ.setdefault("MAVLINK20", "1")
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=source_system, source_component=190)
    deadline = time.time() + 10
    while time.time() < deadline:
        m.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        if m.recv_match(type="HIGH_LATENCY2", blocking=True, timeout=0.5) is not None:
            m.target_system, m.target_component = 1, 1
            return m
    raise AssertionError("no HIGH_LATENCY2 on the high-latency link")


def ack(m, cmd: int, p1: float, timeout_s=5.0) -> int:
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        m.mav.command_long_send(1, 1, cmd, 0, p1, 0, 0, 0, 0, 0, 0)
        a = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.0)
        if a is not None and a.command == cmd:
            return a.result
    raise AssertionError(f"no COMMAND_ACK for {cmd}")


@pytest.mark.timeout(120)
def test_high_latency_link_carries_only_high_latency2_and_is_switched_by_command(balloon_bin, spawn, free_udp_port, tmp_path):
    hl, normal, sim = free_udp_port(), free_udp_port(), free_udp_port()
    ap = start(spawn, balloon_bin, tmp_path, hl, normal, sim)
    start_sim(spawn, balloon_bin, sim, tmp_path, speed=1)
    m = hl_link(hl)
    n = connect(normal)
    # Parameter and mission requests on the high-latency link go unanswered.
    m.mav.param_request_list_send(1, 1)
    m.mav.mission_request_list_send(1, 1, MAV.MAV_MISSION_TYPE_MISSION)
    seen = collect(m, 4.0)
    assert set(seen) == {"HIGH_LATENCY2"}, seen
    assert 3 <= seen["HIGH_LATENCY2"] <= 6, seen  # once a second
    hl2 = m.recv_match(type="HIGH_LATENCY2", blocking=True, timeout=3)
    assert hl2.type == MAV.MAV_TYPE_FREE_BALLOON and hl2.failure_flags == 0, hl2
    assert abs(hl2.altitude - 10) < 30, hl2  # on the ground at home
    # The normal link: the usual telemetry, no HIGH_LATENCY2 stream.
    seen_normal = collect(n, 2.0)
    assert "HEARTBEAT" in seen_normal and "GLOBAL_POSITION_INT" in seen_normal
    assert "HIGH_LATENCY2" not in seen_normal, seen_normal

    # Off: acknowledged on the high-latency link, then silence there.
    assert ack(m, MAV.MAV_CMD_CONTROL_HIGH_LATENCY, 0) == MAV.MAV_RESULT_ACCEPTED
    time.sleep(0.5)
    assert collect(m, 3.0).get("HIGH_LATENCY2", 0) == 0
    # On again.
    assert ack(m, MAV.MAV_CMD_CONTROL_HIGH_LATENCY, 1) == MAV.MAV_RESULT_ACCEPTED
    assert collect(m, 2.5).get("HIGH_LATENCY2", 0) >= 2
    assert ap.alive()


@pytest.mark.timeout(120)
def test_mavproxy_link_hl_off_and_on(balloon_bin, spawn, free_udp_port, tmp_path):
    hl, normal, sim = free_udp_port(), free_udp_port(), free_udp_port()
    ap = start(spawn, balloon_bin, tmp_path, hl, normal, sim)
    start_sim(spawn, balloon_bin, sim, tmp_path, speed=1)
    mp = MavProxy(spawn, hl, tmp_path, "link,cmdlong")
    observer = hl_link(hl, source_system=254)  # a second peer of the same port

    # MAVProxy takes HIGH_LATENCY2 for a heartbeat and finds the vehicle on it.
    mp.printed("Detected vehicle 1:1")
    mp.send("link hl off")
    mp.printed("High latency mode OFF")
    mp.printed("CONTROL_HIGH_LATENCY: ACCEPTED")
    time.sleep(0.5)
    # The observer was not read meanwhile: its socket still holds the HIGH_LATENCY2s sent
    # before the switch.
    drain(observer)
    assert collect(observer, 3.0).get("HIGH_LATENCY2", 0) == 0
    mp.send("link hl on")
    mp.printed("High latency mode ON")
    assert collect(observer, 3.0).get("HIGH_LATENCY2", 0) >= 2
    assert ap.alive() and mp.alive()
