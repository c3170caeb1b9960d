"""Geofence and flight termination with the real clients, balloon-autopilot flying balloon-sim
in lockstep:

- pymavlink: MAV_CMD_DO_FLIGHTTERMINATION with param1 0 is FAILED (nothing happens), with
  param1 1 ACCEPTED; the HEARTBEAT then says MAV_STATE_FLIGHT_TERMINATION, the STATUSTEXTs say
  the cut and the predicted landing point, a takeoff is DENIED, and the simulator flies the pod
  down under its parachute and reports where it landed: near the prediction.
- MAVProxy 1.8.75: `fence load FILE` (a QGC WPL 110 file of fence items) uploads with
  MISSION_TYPE_FENCE; `fence list` and a pymavlink download give the same items back;
  `param set GF_ACTION 4`; the balloon climbs, drifts east out of its inclusion circle, and the
  breach ends in a termination with a landing point.
"""

from __future__ import annotations

import math
import re
import time
from pathlib import Path

import pytest

from mavproxy_client import MavProxy
from mission_client import MAV, command, connect, download, recv, start_autopilot, start_sim

EARTH_RADIUS_M = 6_371_008.8
# Predicted vs actual landing, m: the prediction uses the standard atmosphere and the winds the
# balloon saw on its way up; the simulator the configured profile and its gusts. The in-process
# test of the same physics sees ~50 m; a cut early in the climb drifts a few km.
LANDING_BOUND_M = 1_000.0


def distance_m(lat1, lon1, lat2, lon2):
    p1, p2 = math.radians(lat1), math.radians(lat2)
    h = math.sin((p2 - p1) / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(math.radians(lon2 - lon1) / 2) ** 2
    return 2 * EARTH_RADIUS_M * math.asin(min(1.0, math.sqrt(h)))


class Texts(list):
    """STATUSTEXTs as the operator reads them: the vehicle splits a text longer than 50
    characters into chunks with a shared `id` (`chunk_seq` 0, 1, ...); a chunk shorter than 50
    characters ends it. Whole texts are appended to the list."""

    def __init__(self):
        super().__init__()
        self.partial: dict[int, str] = {}

    def add(self, msg) -> str | None:
        text = msg.text
        if msg.id == 0:
            self.append(text)
            return text
        whole = self.partial.pop(msg.id, "") + text
        if len(text) < 50:
            self.append(whole)
            return whole
        self.partial[msg.id] = whole
        return None


def statustexts_until(m, pattern, timeout_s, seen):
    """Reads messages (keeping the link alive) until a STATUSTEXT matches `pattern`; every
    whole text goes into `seen` (a Texts). Returns the match."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        msg = recv(m, ["STATUSTEXT"], 1.0)
        if msg is None:
            continue
        text = seen.add(msg)
        found = text is not None and re.search(pattern, text)
        if found:
            return found
    raise AssertionError(f"no STATUSTEXT matching {pattern!r} within {timeout_s} s; seen {seen[-10:]}")


def command_seen(m, cmd, *params, seen, timeout_s=5.0):
    """COMMAND_LONG resent until its ack, like mission_client.command, but every STATUSTEXT
    that arrives meanwhile goes into `seen` (a denial's reason comes before its ack)."""
    p = list(params) + [0.0] * (7 - len(params))
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        m.mav.command_long_send(m.target_system, m.target_component, cmd, 0, *p)
        end = time.time() + 1.0
        while time.time() < end:
            a = m.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.2)
            if a is None:
                continue
            if a.get_type() == "STATUSTEXT":
                seen.add(a)
            elif a.command == cmd:
                return a.result
    raise AssertionError(f"no COMMAND_ACK for {cmd}")


def seen_or_wait(m, pattern, timeout_s, seen):
    """A STATUSTEXT matching `pattern` among those seen so far, or the next one that does."""
    for text in seen:
        found = re.search(pattern, text)
        if found:
            return found
    return statustexts_until(m, pattern, timeout_s, seen)


def heartbeat_status(m, status, timeout_s=10.0):
    deadline = time.time() + timeout_s
    last = None
    while time.time() < deadline:
        hb = recv(m, "HEARTBEAT")
        if hb is not None and hb.get_srcSystem() == 1:
            last = hb.system_status
            if last == status:
                return hb
    raise AssertionError(f"no heartbeat with system_status {status}; last {last}")


def sim_landing(sim_proc, timeout_s):
    """The simulator's landing line: (lat, lon, rate). The link ends at the landing."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        found = re.search(r"pod landed at t = [\d.]+ s at ([-\d.]+), ([-\d.]+) \(([\d.]+) m/s\)", sim_proc.log())
        if found:
            return tuple(float(g) for g in found.groups())
        time.sleep(0.2)
    raise AssertionError(f"the simulator never reported a landing:\n{sim_proc.log()[-2000:]}")


def climb_to(m, altitude_m, timeout_s):
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        pos = recv(m, "GLOBAL_POSITION_INT")
        if pos is not None and pos.alt / 1000.0 > altitude_m:
            return pos
    raise AssertionError(f"never above {altitude_m} m")


@pytest.mark.timeout(600)
def test_pymavlink_flight_termination_cuts_the_pod_and_reports_the_landing(balloon_bin, spawn, free_udp_port, tmp_path):
    gcs, sim = free_udp_port(), free_udp_port()
    start_autopilot(spawn, balloon_bin, gcs, sim, tmp_path)
    sm = start_sim(spawn, balloon_bin, sim, tmp_path, speed=200)
    m = connect(gcs)
    assert command(m, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV.MAV_RESULT_ACCEPTED
    assert command(m, MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 8000) == MAV.MAV_RESULT_ACCEPTED
    climb_to(m, 3000.0, 300)

    # param1 < 0.5: the spec's probe, FAILED and nothing happens.
    seen = Texts()
    assert command_seen(m, MAV.MAV_CMD_DO_FLIGHTTERMINATION, 0, seen=seen) == MAV.MAV_RESULT_FAILED
    heartbeat_status(m, MAV.MAV_STATE_ACTIVE)
    assert command_seen(m, MAV.MAV_CMD_DO_FLIGHTTERMINATION, 1, seen=seen) == MAV.MAV_RESULT_ACCEPTED
    seen_or_wait(m, r"^Flight termination \(operator command\): pod cut away", 10, seen)
    predicted = seen_or_wait(m, r"^Predicted landing ([-\d.]+), ([-\d.]+) in (\d+) s", 10, seen)
    heartbeat_status(m, MAV.MAV_STATE_FLIGHT_TERMINATION)
    # Nothing that would fly is taken any more; a resend of the termination is accepted.
    takeoff = command_seen(m, MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 8000, seen=seen)
    assert takeoff == MAV.MAV_RESULT_DENIED
    seen_or_wait(m, r"command 22 denied: flight terminated", 10, seen)
    assert command_seen(m, MAV.MAV_CMD_DO_FLIGHTTERMINATION, 1, seen=seen) == MAV.MAV_RESULT_ACCEPTED
    # The predicted point is also in telemetry (NAMED_VALUE_FLOAT LAND_LAT / LAND_LON).
    values = {}
    deadline = time.time() + 10
    while len(values) < 2 and time.time() < deadline:
        nv = recv(m, "NAMED_VALUE_FLOAT")
        if nv is not None and nv.name in ("LAND_LAT", "LAND_LON"):
            values[nv.name] = nv.value
    pred_lat, pred_lon = float(predicted.group(1)), float(predicted.group(2))
    assert values["LAND_LAT"] == pytest.approx(pred_lat, abs=1e-4)
    assert values["LAND_LON"] == pytest.approx(pred_lon, abs=1e-4)

    lat, lon, rate = sim_landing(sm, 300)
    err = distance_m(pred_lat, pred_lon, lat, lon)
    print(f"predicted {pred_lat:.5f}, {pred_lon:.5f}; landed {lat:.5f}, {lon:.5f} ({rate} m/s); {err:.0f} m apart")
    assert err < LANDING_BOUND_M
    assert 4.5 < rate < 6.5
    # The pod's sensors went on reporting its descent to the autopilot until the landing.
    # The socket still holds telemetry sent while the pod fell (lockstep: minutes of flight
    # per second of wall time): drain it for 2 s and judge the newest report.
    pos, deadline = None, time.time() + 2.0
    while time.time() < deadline:
        msg = m.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.5)
        if msg is not None:
            pos = msg
    assert pos is not None and pos.alt / 1000.0 < 500.0, pos


@pytest.mark.timeout(900)
def test_mavproxy_fence_load_list_and_a_breach_ending_in_termination(balloon_bin, spawn, free_udp_port, tmp_path, repo_root):
    gcs, sim = free_udp_port(), free_udp_port()
    store = tmp_path / "mission.store"
    start_autopilot(spawn, balloon_bin, gcs, sim, tmp_path, "--mission-store", store)
    mp = MavProxy(spawn, gcs, tmp_path, "log,wp,fence,param,arm,mode,cmdlong,misc", mavlink2=True)
    observer = connect(gcs, source_system=254)
    mp.wait_for(r"Received \d+ parameters", 60)

    # A 3 km inclusion circle about the launch point (40 N, 116 E) and a small exclusion
    # circle inside it, as MAVProxy's fence files are written (QGC WPL 110, all rows fence items).
    fence_file = tmp_path / "fence.txt"
    fence_file.write_text(
        "QGC WPL 110\n"
        "0\t0\t0\t5003\t3000.000000\t0.000000\t0.000000\t0.000000\t40.0000000\t116.0000000\t0.000000\t1\n"
        "1\t0\t0\t5004\t200.000000\t0.000000\t0.000000\t0.000000\t40.0100000\t116.0000000\t0.000000\t1\n"
    )
    mp.send(f"fence load {fence_file}")
    mp.wait_for(r"Loaded 2 fence items")
    mp.wait_for(r"(?i)Sent all 2 fence items|MISSION_ACK: TYPE_FENCE: ACCEPTED|fence.*ACCEPTED", 30)
    on_vehicle = download(observer, mission_type=MAV.MAV_MISSION_TYPE_FENCE)
    assert [(it.seq, it.command, it.frame) for it in on_vehicle] == [(0, 5003, 0), (1, 5004, 0)]
    assert [it.p1 for it in on_vehicle] == [3000.0, 200.0]
    assert [(it.x, it.y) for it in on_vehicle] == [(400_000_000, 1_160_000_000), (400_100_000, 1_160_000_000)]
    mp.send("fence list")
    listed = mp.wait_for(r"(?s)(\n5004 0 [-\d.]+ [-\d.]+ [-\d.]+ p1=200\.0[^\n]*)")
    rows = re.findall(r"^(500[34]) (\d+) ([-\d.]+) ([-\d.]+) [-\d.]+ p1=([-\d.]+)", listed, re.M)
    assert [(int(c), int(f), float(la), float(lo), float(p1)) for c, f, la, lo, p1 in rows] == [
        (5003, 0, 40.0, 116.0, 3000.0),
        (5004, 0, 40.01, 116.0, 200.0),
    ], listed
    assert (Path(str(store) + ".fence")).stat().st_size > 0, "the fence is stored"

    # A refused upload keeps the fence: a radius of 0 is MAV_MISSION_INVALID_PARAM1.
    bad = tmp_path / "bad.txt"
    bad.write_text("QGC WPL 110\n0\t0\t0\t5003\t0\t0\t0\t0\t40.0\t116.0\t0\t1\n")
    mp.send(f"fence load {bad}")
    mp.wait_for(r"AP: fence upload refused: fence item 0: circle radius \(param1\) 0 m out of range")
    assert len(download(observer, mission_type=MAV.MAV_MISSION_TYPE_FENCE)) == 2

    mp.send("param set GF_ACTION 4")
    for _ in range(20):
        time.sleep(0.5)
        mp.send("param show GF_ACTION")
        if re.search(r"GF_ACTION\s+4\.0", mp.wait_for(r"GF_ACTION\s+[\d.]+")):
            break
    else:
        raise AssertionError("GF_ACTION never became 4")
    # GF_ACTION 2 (PX4's hold) is refused by name.
    mp.send("param set GF_ACTION 2")
    mp.wait_for(r"AP: .*GF_ACTION = 2 is not allowed")

    sm = start_sim(spawn, balloon_bin, sim, tmp_path, speed=200)
    mp.send("arm throttle")
    mp.wait_for(r"COMPONENT_ARM_DISARM: ACCEPTED")
    assert command(observer, MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 15000) == MAV.MAV_RESULT_ACCEPTED
    # The wind carries the balloon east out of the 3 km circle.
    mp.wait_for(r"AP: Geofence breach: outside every inclusion zone at [-\d.]+, [-\d.]+: terminating", 600)
    mp.wait_for(r"AP: Flight termination \(geofence breach, outside every inclusion zone\)")
    predicted = re.search(r"AP: Predicted landing ([-\d.]+), ([-\d.]+)", mp.wait_for(r"AP: Predicted landing [-\d.]+, [-\d.]+"))
    heartbeat_status(observer, MAV.MAV_STATE_FLIGHT_TERMINATION)
    lat, lon, rate = sim_landing(sm, 300)
    err = distance_m(float(predicted.group(1)), float(predicted.group(2)), lat, lon)
    print(f"MAVProxy fence: landed {err:.0f} m from the prediction at {rate} m/s")
    assert err < LANDING_BOUND_M
    assert distance_m(40.0, 116.0, lat, lon) > 3000.0, "the pod came down outside the fence, downwind"
