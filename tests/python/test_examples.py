"""The example scripts of docs/usage.md (docs/examples/), run as a user runs them: against
`balloon-sitl --no-start` (two processes in lockstep, here at full speed), each script
in its own process with its connection URL. Each must reach its altitudes and exit 0, and
the run's record (summary.json of balloon-sitl after Ctrl-C) must show the targets the script
set, reached, with the pressure difference under the limit.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

from mission_client import sim_config_args

pytestmark = pytest.mark.timeout(900)

SCRIPT_BUDGET_S = 600


def start_sitl(balloon_bin, free_udp_port, repo_root, tmp_path, gcs_urls):
    """balloon-sitl --no-start at full speed with these ground-station endpoints."""
    out = tmp_path / "run"
    log = open(tmp_path / "sitl.log", "w")
    args = [
        balloon_bin("balloon-sitl"),
        repo_root / "mission" / "profile_event.plan",
        "--no-start",
        "--speed",
        "max",
        "--max-time",
        "1e6",
        "--no-plots",
        "--out",
        out,
        "--sim-port",
        str(free_udp_port()),
        *sim_config_args(),
    ]
    for url in gcs_urls:
        args += ["--gcs", url]
    proc = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT)
    return {"proc": proc, "out": out, "log": log}


def stop_sitl(state):
    proc = state["proc"]
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
    state["log"].close()


@pytest.fixture
def sitl(balloon_bin, free_udp_port, repo_root, tmp_path):
    """balloon-sitl --no-start sending to two fresh ground-station ports (udpout)."""
    gcs, api = free_udp_port(), free_udp_port()
    state = start_sitl(
        balloon_bin, free_udp_port, repo_root, tmp_path, [f"udpout:127.0.0.1:{gcs}", f"udpout:127.0.0.1:{api}"]
    )
    state.update(gcs=gcs, api=api)
    try:
        yield state
    finally:
        stop_sitl(state)


@pytest.fixture
def sitl_serving(balloon_bin, free_udp_port, repo_root, tmp_path):
    """balloon-sitl --no-start whose autopilot serves a udpin port clients connect to."""
    port = free_udp_port()
    state = start_sitl(balloon_bin, free_udp_port, repo_root, tmp_path, [f"udpin:127.0.0.1:{port}"])
    state.update(port=port)
    try:
        yield state
    finally:
        stop_sitl(state)


def stop_and_summarise(sitl):
    proc = sitl["proc"]
    assert proc.poll() is None, "balloon-sitl ended before the script was done"
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=60) == 0
    with open(sitl["out"] / "summary.json") as f:
        return json.load(f)


def run_example(repo_root, name, *args):
    start = time.time()
    r = subprocess.run(
        [sys.executable, repo_root / "docs" / "examples" / name, *args],
        capture_output=True,
        text=True,
        timeout=SCRIPT_BUDGET_S,
    )
    print(r.stdout[-3000:], r.stderr[-3000:], f"({time.time() - start:.1f} s wall)")
    return r


def reached(summary, altitude_m):
    for t in summary["targets"]:
        if t["altitude_m"] == altitude_m:
            return t["reached_at_s"] is not None
    raise AssertionError(f"no target {altitude_m} in {summary['targets']}")


def test_pymavlink_example_takes_off_and_changes_altitude(sitl, repo_root):
    r = run_example(
        repo_root,
        "pymavlink_altitude.py",
        "--url",
        f"udpin:127.0.0.1:{sitl['gcs']}",
        "--takeoff",
        "15000",
        "--then",
        "14000",
        "--timeout",
        "300",
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "reached 15000 m" in r.stdout and "reached 14000 m" in r.stdout
    s = stop_and_summarise(sitl)
    assert reached(s, 15000.0) and reached(s, 14000.0), s["targets"]
    assert s["max_dp_pa"] < 500.0


def test_mavsdk_example_reaches_its_altitude(sitl, repo_root):
    r = run_example(
        repo_root,
        "mavsdk_altitude.py",
        "--url",
        f"udpin://127.0.0.1:{sitl['api']}",
        "--altitude",
        "15000",
        "--timeout",
        "300",
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "reached 15000 m" in r.stdout
    s = stop_and_summarise(sitl)
    assert reached(s, 15000.0), s["targets"]
    assert s["max_dp_pa"] < 500.0


def test_pymavlink_example_connects_to_a_serving_vehicle(sitl_serving, repo_root):
    """The other direction: the script sends first (udpout) and keeps the vehicle's
    attention with its heartbeats."""
    r = run_example(
        repo_root,
        "pymavlink_altitude.py",
        "--url",
        f"udpout:127.0.0.1:{sitl_serving['port']}",
        "--takeoff",
        "15000",
        "--then",
        "14500",
        "--timeout",
        "300",
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "reached 15000 m" in r.stdout and "reached 14500 m" in r.stdout
    s = stop_and_summarise(sitl_serving)
    assert reached(s, 15000.0) and reached(s, 14500.0), s["targets"]
