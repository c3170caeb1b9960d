"""MAVProxy 1.8.75, headless (commands piped into its stdin), flying balloon-autopilot with
balloon-sim in lockstep: parameters (`param show CTRL_*`), `arm throttle` / `disarm`, mode
changes by name, then the shipped profile: `wp load mission/profile_event.waypoints`, `wp list`
and `wp save` round-trip it, `wp set 1` skips the home row, `mode MISSION`, `arm throttle`, and
the vehicle reaches the first target (20 km); `wp clear` clears the mission.

Mode names for a non-PX4, non-ArduPilot vehicle come from pymavlink's per-MAV_TYPE table, which
has no MAV_TYPE_FREE_BALLOON entry; the shipped MAVProxy module `tools/mavproxy/balloon_modes.py`
fills it from the vehicle's AVAILABLE_MODES (no hand-made `~/.pymavlink/custom_mode_map.json`:
HOME points at an empty directory of the test). MAVProxy's fence module is loaded and must not
say "fence breach" (it did, for a vehicle without a fence, before SYS_STATUS set the geofence
health bit).

A pymavlink observer on the same udpin port checks what the vehicle really does (heartbeat
mode and armed bit, mission items, altitude); MAVProxy's own output is checked too.
"""

from __future__ import annotations

import os
import re
import time

import pytest

from mavproxy_client import MavProxy
from mission_client import MAV, connect, download, read_wpl, recv, start_autopilot, start_sim

MODES = {"MANUAL": 1 << 16, "ALTHOLD": (4 << 16) | (3 << 24), "MISSION": (4 << 16) | (4 << 24)}


def observer_current(m, predicate, timeout_s=10.0):
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        c = recv(m, "MISSION_CURRENT")
        if c is not None and predicate(c):
            return c
    raise AssertionError("no MISSION_CURRENT matching")


def heartbeat_where(m, predicate, timeout_s=10.0):
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        hb = recv(m, "HEARTBEAT")
        if hb is not None and hb.get_srcSystem() == 1 and predicate(hb):
            return hb
    raise AssertionError("no heartbeat matching")


@pytest.mark.timeout(1800)
def test_mavproxy_params_arm_modes_and_the_profile_flown_to_the_first_target(balloon_bin, spawn, free_udp_port, tmp_path, repo_root):
    gcs, sim = free_udp_port(), free_udp_port()
    ap = start_autopilot(spawn, balloon_bin, gcs, sim, tmp_path, "--mission-store", tmp_path / "mission.store")
    # At a bounded speed: the altitude check after MISSION_ITEM_REACHED needs the 600 s loiter
    # at 20 km to outlast a few telemetry periods (wall clock, through MAVProxy); at "max"
    # (~2 700x since issue 15's lockstep work) it is over in 0.2 s of wall time.
    sm = start_sim(spawn, balloon_bin, sim, tmp_path, speed=500)
    # No ftp module: parameters are fetched at once instead of after FTP attempts.
    mp = MavProxy(spawn, gcs, tmp_path, "log,wp,param,arm,mode,cmdlong,misc,fence", load=("balloon_modes",))
    observer = connect(gcs, source_system=254)

    mp.wait_for(r"Received \d+ parameters", 60)
    mp.send("param show CTRL_*")
    shown = mp.wait_for(r"CTRL_PERIOD\s+[\d.]+")
    assert re.search(r"CTRL_DELTA\s+20\.0", shown) and re.search(r"CTRL_KIND\s+2\.0", shown), shown

    # Modes by name, learnt from the vehicle, confirmed by the vehicle's heartbeat.
    mp.printed(r"balloon_modes: 3 modes of system 1: MANUAL, ALTHOLD, MISSION")
    for name in ("MANUAL", "ALTHOLD"):
        mp.send(f"mode {name}")
        mp.wait_for(rf"AP: Mode \w+ -> {name}")
        heartbeat_where(observer, lambda hb, name=name: hb.custom_mode == MODES[name])

    # Arm and disarm on the ground (held: arming does not release).
    mp.send("arm throttle")
    mp.wait_for(r"COMPONENT_ARM_DISARM: ACCEPTED")
    heartbeat_where(observer, lambda hb: hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
    mp.send("disarm")
    mp.wait_for(r"AP: Disarmed")
    heartbeat_where(observer, lambda hb: not hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)

    # The shipped profile as MAVProxy uploads it: every row, home (row 0) included.
    profile = repo_root / "mission" / "profile_event.waypoints"
    rows = read_wpl(profile)
    mp.send(f"wp load {profile}")
    mp.wait_for(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED")
    on_vehicle = download(observer)
    assert len(on_vehicle) == len(rows) == 5
    for it, row in zip(on_vehicle, rows):
        assert (it.seq, it.frame, it.command) == (row[0], row[2], row[3]), (it, row)
        assert (it.p1, it.p2, it.p3, it.p4, it.z, it.autocontinue) == pytest.approx(row[4:8] + [row[10], row[11]]), (it, row)
        assert (it.x, it.y) == (round(row[8] * 1e7), round(row[9] * 1e7))

    # wp list prints what it downloaded; wp save writes it back as a file.
    mp.send("wp list")
    listed = mp.wait_for(r"(?s)Requesting 5 waypoints.*?(\n\d+ \d+ [-\d.]+ [-\d.]+ [-\d.]+ p1=[^\n]*){5}")
    lines = re.findall(r"^(\d+) (\d+) ([-\d.]+) ([-\d.]+) ([-\d.]+) p1=([-\d.]+)", listed, re.M)
    assert [(int(c), int(f), float(z), float(p1)) for c, f, _, _, z, p1 in lines] == [(int(r[3]), int(r[2]), r[10], r[4]) for r in rows]
    saved = tmp_path / "saved.waypoints"
    mp.send(f"wp save {saved}")
    mp.wait_for(r"Saved 5 waypoints to .*saved\.waypoints")
    back = read_wpl(saved)
    # Column 1 ("current") marks the vehicle's current item on download; the rest must match.
    assert [r[:1] + r[2:] for r in back] == [r[:1] + r[2:] for r in rows]
    assert [r[1] for r in back] == [1, 0, 0, 0, 0]

    # Skip the home row (item 0), as docs/missions.md advises: `wp set 1`.
    mp.send("wp set 1")
    cur = observer_current(observer, lambda c: c.seq == 1)
    assert cur.total == 5 and cur.mission_state == MAV.MISSION_STATE_NOT_STARTED

    # Mission mode, then arm: the mission starts at item 1 (the vehicle is released).
    mp.send("mode MISSION")
    mp.wait_for(r"AP: Mode ALTHOLD -> MISSION")
    mp.send("arm throttle")
    mp.wait_for(r"AP: Mission started at item 1", 30)
    start = time.time()
    # Item 1 is the takeoff to 20 km: the first target.
    reached = []
    deadline = time.time() + 1500
    while 1 not in reached and time.time() < deadline:
        msg = recv(observer, ["MISSION_ITEM_REACHED", "GLOBAL_POSITION_INT"])
        if msg is not None and msg.get_type() == "MISSION_ITEM_REACHED" and msg.seq not in reached:
            reached.append(msg.seq)
        assert ap.alive() and sm.alive()
    assert reached[:1] == [1], f"items reached: {reached}"
    pos = recv(observer, "GLOBAL_POSITION_INT", 5)
    assert abs(pos.alt / 1000.0 - 20_000.0) < 60.0, pos
    # At several hundred times real time the 600 s loiter at 20 km may be over already.
    cur = observer_current(observer, lambda c: True)
    assert cur.seq >= 2 and cur.total == 5 and cur.mission_state == MAV.MISSION_STATE_ACTIVE, (cur.seq, cur.total, cur.mission_state)
    mp.wait_for(r"AP: Mission item 1 reached")
    print(f"MAVProxy profile: 20 km reached {time.time() - start:.1f} s wall after arming")

    # wp clear: the mission is gone, the vehicle holds its altitude in ALTHOLD.
    mp.send("wp clear")
    observer_current(observer, lambda c: c.total == 0 and c.mission_state == MAV.MISSION_STATE_NO_MISSION)
    heartbeat_where(observer, lambda hb: hb.custom_mode == MODES["ALTHOLD"])
    assert os.path.getsize(tmp_path / "mission.store") > 0
    assert "fence breach" not in mp.proc.log()
