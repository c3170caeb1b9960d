"""Failsafes seen by a real client (pymavlink): the simulator stages a fault
(`balloon-sim link --fault`), the autopilot reports it (STATUSTEXT, SYS_STATUS health,
GPS_RAW_INT, ESTIMATOR_STATUS, HEARTBEAT) and acts as its parameter says; the ground-station
link loss is staged by this client stopping its own heartbeat.
"""

from __future__ import annotations

import os
import threading
import time

import pytest

from pymavlink import mavutil

from mission_client import sim_config_args, start_autopilot

ML = mavutil.mavlink
GPS = ML.MAV_SYS_STATUS_SENSOR_GPS
MOTORS = ML.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
BARO = ML.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
# PX4 custom modes (main mode in bits 16-23, sub mode in bits 24-31): AUTO/LOITER is ALTHOLD,
# AUTO/MISSION is MISSION.
ALTHOLD = (4 << 16) | (3 << 24)
MISSION = (4 << 16) | (4 << 24)


def start_sim(spawn, balloon_bin, sim_port, tmp_path, speed, *faults):
    args = [balloon_bin("balloon-sim"), "link", "--connect", f"127.0.0.1:{sim_port}", "--speed", str(speed), "--out", tmp_path / "sim-truth.csv"]
    args += sim_config_args()
    for f in faults:
        args += ["--fault", f]
    return spawn(args, name="sim")


def connect(gcs_port):
    os.environ.setdefault("MAVLINK20", "1")
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{gcs_port}", source_system=255, source_component=190)
    deadline = time.time() + 10
    hb = None
    while hb is None and time.time() < deadline:
        m.mav.heartbeat_send(ML.MAV_TYPE_GCS, ML.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
    assert hb is not None, "no heartbeat from the autopilot"
    m.target_system, m.target_component = 1, 1
    return m


def command(m, cmd, *params, timeout=5.0):
    p = list(params) + [0.0] * (7 - len(params))
    deadline = time.time() + timeout
    while time.time() < deadline:
        m.mav.command_long_send(1, 1, cmd, 0, *p)
        a = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
        if a is not None and a.command == cmd:
            return a.result
    raise AssertionError(f"no COMMAND_ACK for {cmd}")


def param_set(m, name, value, timeout=5.0):
    """PARAM_SET; returns the PARAM_VALUE echo and the STATUSTEXTs seen meanwhile."""
    texts = []
    deadline = time.time() + timeout
    while time.time() < deadline:
        m.mav.param_set_send(1, 1, name.encode(), float(value), ML.MAV_PARAM_TYPE_REAL32)
        end = time.time() + 0.5
        while time.time() < end:
            msg = m.recv_match(type=["PARAM_VALUE", "STATUSTEXT"], blocking=True, timeout=0.2)
            if msg is None:
                continue
            if msg.get_type() == "STATUSTEXT":
                texts.append(msg.text)
            elif msg.param_id == name:
                more = m.recv_match(type="STATUSTEXT", blocking=True, timeout=0.3)
                if more is not None:
                    texts.append(more.text)
                return msg.param_value, texts
    raise AssertionError(f"no PARAM_VALUE for {name}")


def wait_for(m, pred, types, timeout, keep_alive=None):
    """Reads messages of `types` until `pred(msg)` holds; returns it (with every STATUSTEXT seen)."""
    texts = []
    deadline = time.time() + timeout
    next_hb = 0.0
    while time.time() < deadline:
        if keep_alive is not None and time.time() >= next_hb:
            keep_alive()
            next_hb = time.time() + 0.5
        msg = m.recv_match(type=types + ["STATUSTEXT"], blocking=True, timeout=0.5)
        if msg is None:
            continue
        if msg.get_type() == "STATUSTEXT":
            texts.append(msg.text)
        if msg.get_type() in types and pred(msg, texts):
            return msg, texts
    raise AssertionError(f"condition on {types} not met within {timeout} s; STATUSTEXT seen: {texts}")


def heartbeat(m):
    m.mav.heartbeat_send(ML.MAV_TYPE_GCS, ML.MAV_AUTOPILOT_INVALID, 0, 0, 0)


def fly(balloon_bin, spawn, free_udp_port, tmp_path, speed, *faults, extra=()):
    gcs, sim = free_udp_port(), free_udp_port()
    ap = start_autopilot(spawn, balloon_bin, gcs, sim, tmp_path, *extra)
    m = connect(gcs)
    return m, ap, (lambda: start_sim(spawn, balloon_bin, sim, tmp_path, speed, *faults))


@pytest.mark.timeout(300)
def test_gnss_loss_is_reported_and_flown_on_the_barometer(balloon_bin, spawn, free_udp_port, tmp_path):
    m, ap, sim = fly(balloon_bin, spawn, free_udp_port, tmp_path, 100, "gnss-loss@120")
    assert command(m, ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ML.MAV_RESULT_ACCEPTED
    assert command(m, ML.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 18_000) == ML.MAV_RESULT_ACCEPTED
    sm = sim()
    keep = lambda: heartbeat(m)
    # Before the fault: GPS healthy, a 3-D fix.
    wait_for(m, lambda s, _: s.onboard_control_sensors_health & GPS, ["SYS_STATUS"], 30, keep)
    raw, _ = wait_for(m, lambda g, _: g.fix_type == ML.GPS_FIX_TYPE_3D_FIX, ["GPS_RAW_INT"], 10, keep)
    # The fault at 120 s of sim time (about 1.2 s of wall time at 100x).
    _, texts = wait_for(m, lambda _, t: any(x.startswith("GNSS lost") for x in t), ["HEARTBEAT"], 60, keep)
    lost = next(x for x in texts if x.startswith("GNSS lost"))
    assert "barometric" in lost, lost
    s, _ = wait_for(m, lambda s, _: True, ["SYS_STATUS"], 5, keep)
    assert s.onboard_control_sensors_present & GPS
    assert not s.onboard_control_sensors_health & GPS, "GPS unhealthy while lost"
    assert s.onboard_control_sensors_health & BARO, "the barometer is fine"
    g, _ = wait_for(m, lambda g, _: True, ["GPS_RAW_INT"], 5, keep)
    assert g.fix_type == ML.GPS_FIX_TYPE_NO_FIX
    e, _ = wait_for(m, lambda e, _: True, ["ESTIMATOR_STATUS"], 5, keep)
    assert e.pos_vert_accuracy >= 5.0, e
    hb, _ = wait_for(m, lambda h, _: h.get_srcComponent() == 1, ["HEARTBEAT"], 5, keep)
    assert hb.system_status == ML.MAV_STATE_CRITICAL
    # Still flying on the barometer: the altitude keeps climbing towards 18 km, and the
    # uncertainty grows with the altitude flown.
    p1, _ = wait_for(m, lambda p, _: True, ["GLOBAL_POSITION_INT"], 5, keep)
    time.sleep(3)
    p2, _ = wait_for(m, lambda p, _: p.alt > p1.alt + 100_000, ["GLOBAL_POSITION_INT"], 60, keep)
    e2, _ = wait_for(m, lambda e, _: True, ["ESTIMATOR_STATUS"], 5, keep)
    assert e2.pos_vert_accuracy > e.pos_vert_accuracy
    assert ap.alive() and sm.alive()


@pytest.mark.timeout(300)
def test_blower_failure_is_reported_and_stop_stops_the_blower(balloon_bin, spawn, free_udp_port, tmp_path):
    m, ap, sim = fly(balloon_bin, spawn, free_udp_port, tmp_path, 50, "blower-stuck@200:0.1")
    # Out of range (terminate, 3, is a link action only): refused, naming the range.
    value, texts = param_set(m, "FS_GNSS_ACT", 3)
    assert value == 0.0
    # STATUSTEXT comes in 50-character chunks: join them.
    joined = "".join(texts)
    assert "FS_GNSS_ACT = 3 is out of range: allowed [0, 2]" in joined, texts
    value, _ = param_set(m, "FS_BLOW_ACT", 1)
    assert value == 1.0
    assert command(m, ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ML.MAV_RESULT_ACCEPTED
    assert command(m, ML.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 18_000) == ML.MAV_RESULT_ACCEPTED
    sm = sim()
    keep = lambda: heartbeat(m)
    s, _ = wait_for(m, lambda s, _: s.onboard_control_sensors_health & MOTORS, ["SYS_STATUS"], 30, keep)
    assert s.onboard_control_sensors_present & MOTORS and s.onboard_control_sensors_enabled & MOTORS
    _, texts = wait_for(m, lambda _, t: any(x.startswith("Blower failure") for x in t), ["HEARTBEAT"], 60, keep)
    failure = next(x for x in texts if x.startswith("Blower failure"))
    # STATUSTEXT carries 50 characters per chunk: the action is in the chunk after it.
    s, _ = wait_for(m, lambda s, _: True, ["SYS_STATUS"], 5, keep)
    assert not s.onboard_control_sensors_health & MOTORS, "blower unhealthy"
    assert s.onboard_control_sensors_health & GPS
    # Stopped: the blower command the vehicle reports is 0 from now on.
    cmd, _ = wait_for(m, lambda v, _: v.name == "BLOW_CMD", ["NAMED_VALUE_FLOAT"], 5, keep)
    assert cmd.value == 0.0, (failure, cmd)
    hb, _ = wait_for(m, lambda h, _: h.get_srcComponent() == 1, ["HEARTBEAT"], 5, keep)
    assert hb.system_status == ML.MAV_STATE_CRITICAL
    # Acknowledged by setting FS_BLOW_ACT back to report: commanded again.
    _, texts = param_set(m, "FS_BLOW_ACT", 0)
    _, texts2 = wait_for(m, lambda _, t: any("acknowledged" in x for x in t + texts), ["HEARTBEAT"], 10, keep)
    assert ap.alive() and sm.alive()


@pytest.mark.timeout(300)
@pytest.mark.parametrize("action,mode_after", [(0, MISSION), (1, ALTHOLD)])
def test_gcs_link_loss_follows_fs_gcs_act(balloon_bin, spawn, free_udp_port, tmp_path, repo_root, action, mode_after):
    mission = repo_root / "mission" / "profile_event.waypoints"
    m, ap, sim = fly(balloon_bin, spawn, free_udp_port, tmp_path, 200, extra=("--mission", mission))
    keep = lambda: heartbeat(m)
    keep()
    assert param_set(m, "FS_GCS_TIMEOUT", 2)[0] == 2.0
    assert param_set(m, "FS_GCS_ACT", action)[0] == float(action)
    assert command(m, ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ML.MAV_RESULT_ACCEPTED
    assert command(m, ML.MAV_CMD_MISSION_START, 0, 0) == ML.MAV_RESULT_ACCEPTED
    sm = sim()
    hb, _ = wait_for(m, lambda h, _: h.get_srcComponent() == 1 and h.custom_mode == MISSION, ["HEARTBEAT"], 20, keep)
    # Heartbeats stop (the rest of the link stays up: this client still listens).
    silent_from = time.time()
    _, texts = wait_for(m, lambda _, t: any(x.startswith("Ground station link lost") for x in t), ["HEARTBEAT"], 20)
    waited = time.time() - silent_from
    # The last heartbeat went out up to 0.5 s before `silent_from`; the link is checked at
    # 1 Hz: lost between 1.5 and 3 s after, plus scheduling slack.
    assert 1.4 <= waited <= 6.0, waited
    lost = "".join(texts[texts.index(next(x for x in texts if x.startswith("Ground station link lost"))):])
    if action == 0:
        assert "continuing the mission" in lost, texts
    else:
        assert "holding" in lost, texts
    hb, _ = wait_for(m, lambda h, _: h.get_srcComponent() == 1, ["HEARTBEAT"], 5)
    assert hb.custom_mode == mode_after, hb
    # GCS link loss alone does not make the vehicle critical.
    assert hb.system_status == ML.MAV_STATE_ACTIVE
    # Heartbeats again: regained, and the vehicle stays where the action put it.
    _, texts = wait_for(m, lambda _, t: any("link regained" in x for x in t), ["HEARTBEAT"], 10, keep)
    hb, _ = wait_for(m, lambda h, _: h.get_srcComponent() == 1, ["HEARTBEAT"], 5, keep)
    assert hb.custom_mode == mode_after
    assert ap.alive() and sm.alive()


@pytest.mark.timeout(300)
def test_gcs_link_loss_with_fs_gcs_act_3_terminates_the_flight(balloon_bin, spawn, free_udp_port, tmp_path, repo_root):
    mission = repo_root / "mission" / "profile_event.waypoints"
    m, ap, sim = fly(balloon_bin, spawn, free_udp_port, tmp_path, 200, extra=("--mission", mission))
    keep = lambda: heartbeat(m)
    keep()
    assert param_set(m, "FS_GCS_TIMEOUT", 2)[0] == 2.0
    assert param_set(m, "FS_GCS_ACT", 3)[0] == 3.0
    assert command(m, ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ML.MAV_RESULT_ACCEPTED
    assert command(m, ML.MAV_CMD_MISSION_START, 0, 0) == ML.MAV_RESULT_ACCEPTED
    sm = sim()
    wait_for(m, lambda h, _: h.get_srcComponent() == 1 and h.custom_mode == MISSION, ["HEARTBEAT"], 20, keep)
    # Heartbeats stop: after FS_GCS_TIMEOUT the pod is cut away.
    _, texts = wait_for(m, lambda _, t: any(x.startswith("Flight termination") for x in t), ["HEARTBEAT"], 20)
    joined = "".join(texts)
    assert "link lost" in joined and "terminating" in joined, texts
    assert "Flight termination (failsafe: ground-station link lost)" in joined, texts
    hb, _ = wait_for(m, lambda h, _: h.get_srcComponent() == 1, ["HEARTBEAT"], 5)
    assert hb.system_status == ML.MAV_STATE_FLIGHT_TERMINATION, hb
    # Heartbeats again: a termination is not undone.
    _, texts = wait_for(m, lambda _, t: any("link regained" in x for x in t), ["HEARTBEAT"], 10, keep)
    hb, _ = wait_for(m, lambda h, _: h.get_srcComponent() == 1, ["HEARTBEAT"], 5, keep)
    assert hb.system_status == ML.MAV_STATE_FLIGHT_TERMINATION, hb
    assert ap.alive()


@pytest.mark.timeout(120)
def test_no_gcs_heartbeat_ever_means_no_gcs_failsafe(balloon_bin, spawn, free_udp_port, tmp_path):
    """A client that never sends a heartbeat (a script, or SITL's own control link) is not a
    ground station the vehicle can lose."""
    gcs, simp = free_udp_port(), free_udp_port()
    ap = start_autopilot(spawn, balloon_bin, gcs, simp, tmp_path)
    os.environ.setdefault("MAVLINK20", "1")
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{gcs}", source_system=255, source_component=190)
    m.mav.ping_send(0, 0, 0, 0)  # any message makes the vehicle send to us; not a heartbeat
    m.target_system, m.target_component = 1, 1
    assert param_set(m, "FS_GCS_TIMEOUT", 1)[0] == 1.0
    texts = []
    deadline = time.time() + 5
    while time.time() < deadline:
        st = m.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5)
        if st is not None:
            texts.append(st.text)
    assert not any("Ground station" in t for t in texts), texts
    assert ap.alive()
