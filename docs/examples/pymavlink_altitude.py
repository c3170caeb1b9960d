#!/usr/bin/env python3
"""Fly the balloon to two altitudes with pymavlink: arm, NAV_TAKEOFF (the release from the
launch hold) to the first, DO_CHANGE_ALTITUDE to the second, each waited for until reached.

Start a vehicle first, e.g. (real time, the autopilot sends to UDP 14550):
    target/release/balloon-sitl mission/profile_event.plan --speed 1 --no-start --out out/live
then:
    python docs/examples/pymavlink_altitude.py --takeoff 15000 --then 14000

Altitudes are AMSL, in metres. "Reached" means within 50 m and slower than 0.5 m/s, the
autopilot's own acceptance. Prints the envelope pressure difference as it goes (SCALED_PRESSURE
press_diff, hPa on the wire). Exit code 0 when both are reached, 1 on a refusal or timeout.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

ACCEPT_M = 50.0
ACCEPT_MPS = 0.5
_last_heartbeat = 0.0


def heartbeat(m):
    """Our HEARTBEAT once a second, as a ground station sends it: a vehicle serving a
    `udpin:` port only talks to clients it hears."""
    global _last_heartbeat
    if time.time() - _last_heartbeat >= 1.0:
        m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        _last_heartbeat = time.time()


def wait_vehicle(m, timeout_s):
    """The vehicle's first HEARTBEAT (ground stations' heartbeats are skipped)."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        heartbeat(m)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if hb is not None and hb.autopilot != mavutil.mavlink.MAV_AUTOPILOT_INVALID:
            return hb
    return None


def command(m, cmd, *params, timeout_s=5.0):
    """COMMAND_LONG, resent until its COMMAND_ACK arrives; returns the MAV_RESULT."""
    params = list(params) + [0.0] * (7 - len(params))
    for confirmation in range(5):
        heartbeat(m)
        m.mav.command_long_send(m.target_system, m.target_component, cmd, confirmation, *params)
        deadline = time.time() + timeout_s / 5
        while time.time() < deadline:
            ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
            if ack is not None and ack.command == cmd:
                return ack.result
    raise SystemExit(f"no COMMAND_ACK for command {cmd}")


def wait_reached(m, target_m, timeout_s):
    """Reads telemetry until the altitude is within ACCEPT_M of the target and settled."""
    deadline = time.time() + timeout_s
    last_print = 0.0
    dp_hpa = float("nan")
    while time.time() < deadline:
        heartbeat(m)
        msg = m.recv_match(type=["GLOBAL_POSITION_INT", "SCALED_PRESSURE", "STATUSTEXT"], blocking=True, timeout=1)
        if msg is None:
            continue
        kind = msg.get_type()
        if kind == "STATUSTEXT":
            print(f"  vehicle: {msg.text}")
        elif kind == "SCALED_PRESSURE":
            dp_hpa = msg.press_diff
        else:
            alt_m = msg.alt / 1000.0
            climb_mps = -msg.vz / 100.0
            if time.time() - last_print > 2.0:
                print(f"  t={msg.time_boot_ms / 1000:8.0f} s  altitude {alt_m:8.1f} m  climb {climb_mps:+5.2f} m/s  dp {dp_hpa * 100:6.1f} Pa")
                last_print = time.time()
            if abs(alt_m - target_m) < ACCEPT_M and abs(climb_mps) < ACCEPT_MPS:
                print(f"reached {target_m:.0f} m at t={msg.time_boot_ms / 1000:.0f} s (altitude {alt_m:.1f} m)")
                return
    raise SystemExit(f"{target_m:.0f} m not reached within {timeout_s:.0f} s")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--url", default="udpin:0.0.0.0:14550", help="pymavlink connection (default: listen on 14550)")
    ap.add_argument("--takeoff", type=float, default=15000.0, help="first altitude, m AMSL")
    ap.add_argument("--then", type=float, default=14000.0, help="second altitude, m AMSL")
    ap.add_argument("--timeout", type=float, default=7200.0, help="wall-clock limit per altitude, s")
    args = ap.parse_args()

    m = mavutil.mavlink_connection(args.url, source_system=255, source_component=190)
    hb = wait_vehicle(m, 30)
    if hb is None:
        print("no heartbeat", file=sys.stderr)
        return 1
    m.target_system, m.target_component = hb.get_srcSystem(), hb.get_srcComponent()
    print(f"vehicle {m.target_system}: type {hb.type} (8 = free balloon), autopilot {hb.autopilot}")

    ok = mavutil.mavlink.MAV_RESULT_ACCEPTED
    if command(m, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) != ok:
        print("arming refused", file=sys.stderr)
        return 1
    # NAV_TAKEOFF: param7 = altitude AMSL. It releases the launch hold.
    if command(m, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), 0, 0, args.takeoff) != ok:
        print("takeoff refused", file=sys.stderr)
        return 1
    wait_reached(m, args.takeoff, args.timeout)
    # DO_CHANGE_ALTITUDE: param1 altitude, param2 frame (0 = MAV_FRAME_GLOBAL, AMSL).
    if command(m, mavutil.mavlink.MAV_CMD_DO_CHANGE_ALTITUDE, args.then, 0) != ok:
        print("altitude change refused", file=sys.stderr)
        return 1
    wait_reached(m, args.then, args.timeout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
