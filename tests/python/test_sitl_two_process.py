"""`balloon-sitl` in its default two-process mode: it starts balloon-autopilot and
balloon-sim as separate processes in lockstep, arms and starts the mission as a ground
station would, and writes the same files as the in-process mode plus the autopilot's tlog.

- The event-driven profile flies to completion through the two processes (under the
  constant sun of sim/configs/constant_sun.toml: ~18 400 s of flight; the default dawn
  launch under the radiation sky takes ~67 000 s, beyond the default --max-time), every target is
  reached, the pressure difference stays under the limit, and the figures agree with the
  in-process run of the same mission: same model, same seeded sensor noise, and lockstep
  runs are deterministic, but the wire carries the readings as float32 (static pressure in
  hPa: a 3 mPa step at 270 hPa, 6 mPa at sea level) and the blower command as float32, so the
  two flights drift apart by seconds over six hours (2.2 s at 15 km, measured).
- The tlog is a real tlog: pymavlink reads it back.
- `--speed 1 --no-start` stays up in real time for a ground station, and Ctrl-C (SIGINT)
  ends it with its files written.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import time

from pymavlink import mavutil

from mission_client import sim_config_args

# Wall-clock budgets bound the waits; they do not measure speed (docs/performance.md does).
PROFILE_BUDGET_S = 900


def read_summary(path):
    with open(path) as f:
        return json.load(f)


def header(path):
    with open(path, newline="") as f:
        return next(csv.reader(f))


def test_the_profile_flies_through_two_processes_like_in_process(
    balloon_bin, free_udp_port, repo_root, tmp_path
):
    mission = repo_root / "mission" / "profile_event.waypoints"
    two = tmp_path / "two"
    one = tmp_path / "one"
    sitl = balloon_bin("balloon-sitl")
    run = subprocess.run(
        [
            sitl,
            mission,
            "--out",
            two,
            "--no-plots",
            "--sim-port",
            str(free_udp_port()),
            "--gcs",
            f"udpout:127.0.0.1:{free_udp_port()}",
            *sim_config_args(),
        ],
        capture_output=True,
        text=True,
        timeout=PROFILE_BUDGET_S,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    ref = subprocess.run(
        [sitl, mission, "--in-process", "--out", one, "--no-plots", *sim_config_args()],
        capture_output=True,
        text=True,
        timeout=PROFILE_BUDGET_S,
    )
    assert ref.returncode == 0, ref.stdout + ref.stderr

    s = read_summary(two / "summary.json")
    r = read_summary(one / "summary.json")
    assert s["completed"] is True and s["burst"] is False, s
    assert s["extra"]["mode"] == "two-process"
    assert [t["altitude_m"] for t in s["targets"]] == [20000.0, 10000.0, 15000.0]
    assert all(t["reached_at_s"] is not None for t in s["targets"]), s["targets"]
    assert 0 < s["max_dp_pa"] < 500.0
    assert s["max_blower_flow_kgs"] <= 0.5 + 1e-9
    # Same flight as in one process, to within the float32 drift (see the module doc).
    assert abs(s["sim_time_s"] - r["sim_time_s"]) <= 20.0, (s["sim_time_s"], r["sim_time_s"])
    for a, b in zip(s["targets"], r["targets"]):
        assert abs(a["reached_at_s"] - b["reached_at_s"]) <= 20.0, (a, b)
        assert abs(a["overshoot_m"] - b["overshoot_m"]) <= 1.0, (a, b)
    assert abs(s["max_dp_pa"] - r["max_dp_pa"]) <= 1.0
    # The same columns, and autopilot columns filled in from the flight log.
    assert header(two / "timeseries.csv") == header(one / "timeseries.csv")
    with open(two / "timeseries.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    # One row a second of flight: as many as the in-process run's (the flight is the same).
    assert abs(len(rows) - r["sim_time_s"]) <= 25, (len(rows), r["sim_time_s"])
    late = rows[len(rows) // 2]
    assert late["est_altitude_m"] != "" and late["target_altitude_m"] != ""
    assert abs(float(late["est_altitude_m"]) - float(late["altitude_m"])) < 50.0

    # The autopilot's telemetry log reads back with pymavlink.
    tlog = mavutil.mavlink_connection(str(two / "autopilot.tlog"))
    seen = {}
    named = {}
    while True:
        m = tlog.recv_match()
        if m is None:
            break
        seen[m.get_type()] = seen.get(m.get_type(), 0) + 1
        if m.get_type() == "NAMED_VALUE_FLOAT":
            named.setdefault(m.name, []).append(m.value)
        if m.get_type() == "HEARTBEAT":
            assert m.get_srcSystem() == 1
    for kind in ("HEARTBEAT", "GLOBAL_POSITION_INT", "MISSION_CURRENT", "STATUSTEXT", "COMMAND_ACK"):
        assert seen.get(kind, 0) > 0, (kind, seen)
    assert any("Mission complete" in e for e in s["events"]), s["events"]
    # The event log carries flight times (from the autopilot's own log, not the telemetry
    # rate): the mission's progress events match the in-process run's, in order and time.
    def progress(events):
        out = []
        for e in events:
            time_part, _, text = e.partition(" s: ")
            if "reached" in text or "complete" in text:
                out.append((float(time_part.removeprefix("t=")), text))
        return out

    two_progress, one_progress = progress(s["events"]), progress(r["events"])
    assert [t for _, t in two_progress] == [t for _, t in one_progress], (two_progress, one_progress)
    for (a, _), (b, _) in zip(two_progress, one_progress):
        assert abs(a - b) <= 20.0, (two_progress, one_progress)
    # The balloon's own quantities for stock tools, including the pod sensors: the load
    # cell reads about the pod's weight (30 kg), the inclinometer a few degrees.
    for name in ("AIR_KG", "HEAVY_KG", "DP_PA", "CABLE_N", "POD_TH_DEG", "POD_PH_DEG"):
        assert named.get(name), (name, sorted(named))
    tension = [v for v in named["CABLE_N"] if v == v]
    assert tension and all(200.0 < v < 400.0 for v in tension), tension[:10]
    assert all(abs(v) < 30.0 for v in named["POD_TH_DEG"] if v == v)


def test_real_time_run_stays_up_for_a_ground_station_until_ctrl_c(
    balloon_bin, free_udp_port, repo_root, tmp_path
):
    gcs = free_udp_port()
    out = tmp_path / "rt"
    os.environ.setdefault("MAVLINK20", "1")
    listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs}", source_system=255)
    proc = subprocess.Popen(
        [
            balloon_bin("balloon-sitl"),
            repo_root / "mission" / "profile_event.plan",
            "--out",
            out,
            "--no-plots",
            "--speed",
            "1",
            "--no-start",
            "--sim-port",
            str(free_udp_port()),
            "--gcs",
            f"udpout:127.0.0.1:{gcs}",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        hb = listener.recv_match(type="HEARTBEAT", blocking=True, timeout=30)
        assert hb is not None, "no heartbeat on the ground-station port"
        # Flight time advances in real time (the simulator's clock), and the mission waits.
        first = listener.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=10)
        assert first is not None
        t0 = time.time()
        last = None
        while time.time() < t0 + 4.0:
            m = listener.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=1)
            if m is not None:
                last = (m, time.time())
        assert last is not None
        flight_s = (last[0].time_boot_ms - first.time_boot_ms) / 1000.0
        wall_s = last[1] - t0
        assert 0.5 * wall_s < flight_s < 2.0 * wall_s + 1.0, (flight_s, wall_s)
        mc = listener.recv_match(type="MISSION_CURRENT", blocking=True, timeout=5)
        assert mc is not None and mc.total == 4 and mc.mission_state == 2, mc  # NOT_STARTED
        assert proc.poll() is None, "balloon-sitl exited by itself"
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            output, _ = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            output, _ = proc.communicate()
    assert proc.returncode == 0, output
    s = read_summary(out / "summary.json")
    assert s["completed"] is False and s["extra"]["end"] == "Interrupted", s
    assert s["sim_time_s"] > 1.0
    assert (out / "autopilot.tlog").stat().st_size > 0
