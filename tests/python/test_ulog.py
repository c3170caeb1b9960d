"""The onboard ULog (`--ulog`) read back with pyulog after a lockstep flight: the topic
`balloon_autopilot` with one sample per second of **flight** time (300 s of flight in a few
seconds of wall time), the same values as the `--flight-log` CSV, the parameters, and the
vehicle's events as logged strings."""

from __future__ import annotations

import csv
import math
import time

import pytest
from pyulog import ULog

from mission_client import start_autopilot, start_sim


@pytest.mark.timeout(300)
def test_ulog_reads_back_with_flight_time_stamps(balloon_bin, spawn, free_udp_port, tmp_path, repo_root):
    gcs, sim = free_udp_port(), free_udp_port()
    ulog, flight_csv = tmp_path / "flight.ulg", tmp_path / "flight.csv"
    ap = start_autopilot(
        spawn, balloon_bin, gcs, sim, tmp_path,
        "--ulog", ulog, "--flight-log", flight_csv, "--mission", repo_root / "mission" / "profile_event.plan",
    )
    start = time.time()
    sm = spawn(
        [balloon_bin("balloon-sim"), "link", "--connect", f"127.0.0.1:{sim}", "--speed", "200", "--duration", "300", "--out", tmp_path / "truth.csv"],
        name="sim",
    )
    deadline = time.time() + 240
    while sm.alive() and time.time() < deadline:
        time.sleep(0.2)
    wall_s = time.time() - start
    assert not sm.alive(), "the 300 s flight did not end"
    assert ap.kill() == 0, ap.log()[-2000:]  # SIGTERM: the logs are flushed

    u = ULog(str(ulog))
    topics = {d.name: d for d in u.data_list}
    assert set(topics) == {"balloon_autopilot"}, topics.keys()
    d = topics["balloon_autopilot"].data
    t_s = d["timestamp"] / 1e6
    assert t_s[0] == pytest.approx(0.0, abs=0.11)
    assert t_s[-1] == pytest.approx(300.0, abs=1.1), t_s[-5:]
    assert all(1.0 - 1e-3 <= b - a <= 1.1 for a, b in zip(t_s, t_s[1:])), "one sample per second of flight time"
    assert t_s[-1] > 5 * wall_s, f"stamped with flight time: {t_s[-1]:.0f} s of log in {wall_s:.1f} s of wall time"

    # The same rows as the CSV flight log, column by column.
    with open(flight_csv) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(t_s)
    for field in ("est_altitude_m", "target_altitude_m", "blower_cmd_kgs"):
        if field not in d:
            continue
        for row, value in zip(rows, d[field]):
            want = float(row[field]) if row[field] else math.nan
            assert (math.isnan(want) and math.isnan(value)) or value == pytest.approx(want, rel=1e-6, abs=1e-6), field
    # Held on the ground (nobody armed it): the estimate at the 10 m launch point.
    assert "est_altitude_m" in d and abs(d["est_altitude_m"][-1] - 10.0) < 5.0, d["est_altitude_m"][-5:]

    assert u.initial_parameters["MIS_ACCEPT"] == pytest.approx(50.0)
    assert u.msg_info_dict["sys_name"] == "balloon-autopilot"
    texts = [m.message for m in u.logged_messages]
    assert any("Mission of 4 items accepted" in t for t in texts), texts[:5]


@pytest.mark.timeout(300)
@pytest.mark.parametrize("clock", ["wall", "flight"])
def test_tlog_clock_wall_or_flight(balloon_bin, spawn, free_udp_port, tmp_path, clock):
    """`--tlog-clock flight`: a 300 s lockstep flight is 300 s of tlog (pymavlink reads it);
    the default wall clock gives the few seconds of wall time it took. Paced at 200x: at full
    speed an idle machine flies 300 s in a fraction of one 100 ms telemetry tick, and the tlog
    then holds a single instant whatever its clock."""
    from pymavlink import mavutil

    gcs, sim = free_udp_port(), free_udp_port()
    tlog = tmp_path / "flight.tlog"
    ap = spawn(
        [balloon_bin("balloon-autopilot"), "--gcs", f"udpout:127.0.0.1:{gcs}", "--sim", f"udpin:127.0.0.1:{sim}",
         "--params", tmp_path / "params.txt", "--tlog", tlog, "--tlog-clock", clock],
        name="autopilot",
    )
    sink = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs}")  # the ground station it sends to
    start = time.time()
    sm = spawn(
        [balloon_bin("balloon-sim"), "link", "--connect", f"127.0.0.1:{sim}", "--speed", "200", "--duration", "300", "--out", tmp_path / "truth.csv"],
        name="sim",
    )
    deadline = time.time() + 240
    while sm.alive() and time.time() < deadline:
        sink.recv_match(blocking=True, timeout=0.2)
    wall_s = time.time() - start
    assert ap.kill() == 0
    log = mavutil.mavlink_connection(str(tlog))
    stamps = []
    while (m := log.recv_match()) is not None:
        stamps.append(m._timestamp)
    span = stamps[-1] - stamps[0]
    assert all(b >= a for a, b in zip(stamps, stamps[1:])), "tlog time never goes back"
    if clock == "flight":
        # Frames leave at wall-clock rates (telemetry every 100 ms of wall time, many seconds
        # of flight at full speed), so the last one is within a tick of flight time of the end.
        assert 200.0 < span <= 301.0 and span > 20 * wall_s, (span, wall_s)
    else:
        assert span < wall_s + 2.0, (span, wall_s)
