"""The vehicle's wind estimate on MAVLink, read by pymavlink: WIND_COV (what QGroundControl's
wind display reads) and ArduPilot's WIND, streamed at 1 Hz; unknown (NaN) while the balloon is
held at the launch site, then the wind it drifts with. The simulator flies through a sounding
with a uniform 10 kt wind from 270 deg (tests/fixtures/weather/sounding_east5.txt), so the
truth is known: 5.14 m/s towards the east. GPS_RAW_INT is streamed and answered on request.
Under the constant sun (sim/configs/constant_sun.toml) of the other MAVLink tests: the default
sky's dawn launch climbs slower, and the test reads the wind once the balloon is aloft.
"""

from __future__ import annotations

import math
import time

import pytest

from test_failsafe_pymavlink import ML, command, connect, heartbeat, wait_for
from mission_client import sim_config_args, start_autopilot

EAST_MPS = 10 * 1852 / 3600


@pytest.mark.timeout(180)
def test_wind_cov_and_wind_report_the_drift_wind(balloon_bin, spawn, free_udp_port, tmp_path, fixtures_dir):
    gcs, sim = free_udp_port(), free_udp_port()
    ap = start_autopilot(spawn, balloon_bin, gcs, sim, tmp_path)
    m = connect(gcs)
    keep = lambda: heartbeat(m)
    sm = spawn(
        [balloon_bin("balloon-sim"), "link", "--connect", f"127.0.0.1:{sim}", "--speed", "50", "--out", tmp_path / "sim-truth.csv",
         "--weather", fixtures_dir / "weather" / "sounding_east5.txt", *sim_config_args()],
        name="sim",
    )
    # Held: the wind is unknown.
    w, _ = wait_for(m, lambda w, _: True, ["WIND_COV"], 20, keep)
    assert math.isnan(w.wind_x) and math.isnan(w.wind_y), w
    g, _ = wait_for(m, lambda g, _: g.fix_type == ML.GPS_FIX_TYPE_3D_FIX, ["GPS_RAW_INT"], 20, keep)
    # The simulator's receiver (HIL_GPS: HDOP / VDOP 1.0, 12 satellites) comes through.
    assert (g.eph, g.epv, g.satellites_visible) == (100, 100, 12), g
    # REQUEST_MESSAGE GPS_RAW_INT is answered.
    assert command(m, ML.MAV_CMD_REQUEST_MESSAGE, 24) == ML.MAV_RESULT_ACCEPTED
    # Released: the balloon takes up the wind's speed within a minute of sim time.
    assert command(m, ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ML.MAV_RESULT_ACCEPTED
    assert command(m, ML.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 15_000) == ML.MAV_RESULT_ACCEPTED
    seen = []
    def settled(w, _):
        seen.append((w.wind_x, w.wind_y, w.wind_alt))
        return not math.isnan(w.wind_y) and abs(w.wind_y - EAST_MPS) < 0.3 and abs(w.wind_x) < 0.3
    w, _ = wait_for(m, settled, ["WIND_COV"], 60, keep)
    assert w.wind_alt > 100.0, w
    # Still so a few seconds later (GNSS velocity noise 0.1 m/s).
    time.sleep(2)
    w, _ = wait_for(m, lambda w, _: True, ["WIND_COV"], 5, keep)
    assert abs(w.wind_y - EAST_MPS) < 0.3 and abs(w.wind_x) < 0.3, (w, seen[-5:])
    a, _ = wait_for(m, lambda a, _: not math.isnan(a.speed), ["WIND"], 5, keep)
    assert abs(a.speed - EAST_MPS) < 0.3, a
    # From the west.
    assert abs(a.direction - 270.0) < 5.0, a
    assert ap.alive() and sm.alive()
