"""Missions from the real MAVSDK client (MAVSDK-Python 4.x, native binding, blocking API) to
balloon-autopilot, with balloon-sim in lockstep at full speed:

- MissionRaw: upload of a hand-made mission and download (every field back), then
  `import_qgroundcontrol_mission` of the shipped `mission/profile_timed.plan`, upload, download
  matches, `start_mission`, and progress (MISSION_CURRENT / MISSION_ITEM_REACHED) until the
  mission is finished (the timed profile: 10 000 s of mission time).
- Mission (the high-level plugin, which only round-trips NAV_WAYPOINT / NAV_DELAY): a
  waypoint-only mission uploaded, downloaded, started and flown until finished.
"""

from __future__ import annotations

import math
import time

import pytest
from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan
from mavsdk.plugins.mission_raw import MissionRaw
from mavsdk.plugins.mission_raw import MissionItem as RawItem
from mavsdk.plugins.telemetry import FlightMode, Telemetry

from mission_client import MAV, start_autopilot, start_sim, wait_for

HOME_AMSL_M = 10.0


def _vehicle(balloon_bin, spawn, free_udp_port, tmp_path, speed):
    gcs, sim = free_udp_port(), free_udp_port()
    ap = start_autopilot(spawn, balloon_bin, gcs, sim, tmp_path, "--mission-store", tmp_path / "mission.store")
    sm = start_sim(spawn, balloon_bin, sim, tmp_path, speed=speed)
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        assert mavsdk.add_any_connection(f"udpout://127.0.0.1:{gcs}") == ConnectionResult.SUCCESS
        system = mavsdk.first_autopilot(15.0)
        assert system is not None, "MAVSDK found no autopilot"
        yield system, ap, sm
    finally:
        mavsdk.destroy()


@pytest.fixture
def vehicle(balloon_bin, spawn, free_udp_port, tmp_path):
    yield from _vehicle(balloon_bin, spawn, free_udp_port, tmp_path, "max")


# The timed plan's items last ~1 s of wall time at full lockstep speed (10 000 s of mission
# in ~6 s), so a 0.1 s poll of MAVSDK's mission_progress could miss one (it did, once in
# CI). At 400x real time every item lasts several seconds; the flight is the same (lockstep).
PACED_SPEED = 400


@pytest.fixture
def paced_vehicle(balloon_bin, spawn, free_udp_port, tmp_path):
    yield from _vehicle(balloon_bin, spawn, free_udp_port, tmp_path, PACED_SPEED)


def raw_key(it):
    nan = lambda v: "nan" if math.isnan(v) else round(v, 3)  # noqa: E731
    return (it.seq, it.frame, it.command, it.autocontinue, nan(it.param1), nan(it.param2), nan(it.param3), nan(it.param4), it.x, it.y, nan(it.z), it.mission_type)


def hand_made():
    """Every supported kind of item, with NaNs where MAVLink allows them."""
    g, rel, none = MAV.MAV_FRAME_GLOBAL_INT, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV.MAV_FRAME_MISSION
    items = [
        RawItem(0, g, MAV.MAV_CMD_NAV_TAKEOFF, 1, 1, 0.0, 0.0, 0.0, math.nan, 473_977_418, 85_455_939, 15_000.0, 0),
        RawItem(1, rel, MAV.MAV_CMD_NAV_WAYPOINT, 0, 1, 30.0, 1.0, 0.0, math.nan, 473_977_000, 85_455_000, 13_990.0, 0),
        RawItem(2, none, MAV.MAV_CMD_DO_CHANGE_ALTITUDE, 0, 1, 12_000.0, 0.0, 0.0, 0.0, 0, 0, math.nan, 0),
        RawItem(3, g, MAV.MAV_CMD_NAV_LOITER_TIME, 0, 1, 60.0, 0.0, 0.0, 0.0, 0, 0, math.nan, 0),
        RawItem(4, none, MAV.MAV_CMD_NAV_DELAY, 0, 1, 5.0, -1.0, -1.0, -1.0, 0, 0, 0.0, 0),
        RawItem(5, none, MAV.MAV_CMD_DO_JUMP, 0, 1, 3.0, 1.0, 0.0, 0.0, 0, 0, 0.0, 0),
        RawItem(6, g, MAV.MAV_CMD_NAV_LOITER_UNLIM, 0, 1, 0.0, 0.0, 0.0, 0.0, 0, 0, 12_000.0, 0),
    ]
    return items


@pytest.mark.timeout(1800)
def test_mission_raw_upload_download_and_the_timed_plan_flown_to_completion(paced_vehicle, repo_root):
    system, ap, sm = paced_vehicle
    raw, action, telemetry = MissionRaw(system), Action(system), Telemetry(system)

    items = hand_made()
    raw.upload_mission(items)
    got = raw.download_mission()
    assert [raw_key(i) for i in got] == [raw_key(i) for i in items]
    assert [i.current for i in got] == [1, 0, 0, 0, 0, 0, 0]

    # The shipped QGroundControl plan, imported by MAVSDK itself.
    imported = raw.import_qgroundcontrol_mission(str(repo_root / "mission" / "profile_timed.plan"))
    plan_items = imported.mission_items
    assert [i.command for i in plan_items] == [186, 93, 186, 93, 186, 93]
    raw.upload_mission(plan_items)
    got = raw.download_mission()
    assert [raw_key(i) for i in got] == [raw_key(i) for i in plan_items]

    wait_for("first position", lambda: abs(telemetry.position().absolute_altitude_m - HOME_AMSL_M) < 20, 15)
    action.arm()
    wait_for("armed", telemetry.armed, 10)
    start = time.time()
    raw.start_mission()
    wait_for("flight mode MISSION", lambda: telemetry.flight_mode() == FlightMode.MISSION, 10)

    seen = set()

    def finished():
        p = raw.mission_progress()
        seen.add((p.current, p.total))
        assert ap.alive() and sm.alive()
        return p.current == p.total == 6

    wait_for("timed plan finished", finished, 1500)
    assert raw.is_mission_finished()
    # Progress was reported item by item, not only at the end.
    assert {c for c, t in seen if t == 6} >= {2, 4, 6}, seen
    # The last target (15 km) is being held.
    alt = telemetry.position().absolute_altitude_m
    assert abs(alt - 15_000.0) < 1_000.0, alt
    print(f"timed plan over MAVSDK: finished {time.time() - start:.1f} s wall after start, progress {sorted(seen)}")


@pytest.mark.timeout(1800)
def test_mission_plugin_waypoints_upload_download_and_flight(vehicle):
    system, ap, sm = vehicle
    mission, action, telemetry = Mission(system), Action(system), Telemetry(system)
    # Relative altitudes above the 10 m home: 15 km and 12 km AMSL. Latitude/longitude are
    # carried but not flown (the balloon drifts).
    waypoints = [
        MissionItem(latitude_deg=47.397742, longitude_deg=8.545594, relative_altitude_m=14_990.0, is_fly_through=False),
        MissionItem(latitude_deg=47.398, longitude_deg=8.546, relative_altitude_m=11_990.0, is_fly_through=False, acceptance_radius_m=5.0),
    ]
    mission.upload_mission(MissionPlan(waypoints))
    back = mission.download_mission().mission_items
    assert len(back) == 2
    for a, b in zip(back, waypoints):
        assert a.latitude_deg == pytest.approx(b.latitude_deg, abs=1e-7)
        assert a.longitude_deg == pytest.approx(b.longitude_deg, abs=1e-7)
        assert a.relative_altitude_m == pytest.approx(b.relative_altitude_m)
        assert a.is_fly_through is False
    assert back[1].acceptance_radius_m == pytest.approx(5.0)

    wait_for("first position", lambda: abs(telemetry.position().absolute_altitude_m - HOME_AMSL_M) < 20, 15)
    action.arm()
    wait_for("armed", telemetry.armed, 10)
    start = time.time()
    mission.start_mission()

    def done():
        assert ap.alive() and sm.alive()
        return mission.is_mission_finished()

    wait_for("waypoint mission finished", done, 1500)
    progress = mission.mission_progress()
    assert (progress.current, progress.total) == (2, 2), progress
    # The last target is held. (Telemetry comes at 2 Hz of wall time, several hundred seconds
    # of simulated time apart at this speed, so the first sample after "finished" may be old.)
    wait_for("holding 12 km", lambda: abs(telemetry.position().absolute_altitude_m - 12_000.0) < 60.0, 300)
    print(f"waypoint mission over MAVSDK: finished {time.time() - start:.1f} s wall after start")
