#!/usr/bin/env python3
"""Fly the balloon to an altitude with MAVSDK-Python: wait for the autopilot, arm, take off
(the release from the launch hold), then goto_location to the target altitude, and follow
it until reached.

Start a vehicle first, e.g. (real time; the autopilot sends to UDP 14540, MAVSDK's port):
    target/release/balloon-sitl mission/profile_event.plan --speed 1 --no-start --out out/live
then:
    python docs/examples/mavsdk_altitude.py --altitude 15000

goto_location's altitude is AMSL; the balloon honours it and ignores the horizontal part (it
drifts with the wind), so the current position is passed. MAVSDK's takeoff() sends the
value of set_takeoff_altitude() in NAV_TAKEOFF param7 for a non-PX4 autopilot, which this
vehicle reads as AMSL (see docs/mavlink.md): the example sets it to the target too.
"Reached" = within 50 m and slower than 0.5 m/s. Exit code 0 when reached, 1 otherwise.
"""

from __future__ import annotations

import argparse
import sys
import time

from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.telemetry import Telemetry

ACCEPT_M = 50.0
ACCEPT_MPS = 0.5


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--url", default="udpin://0.0.0.0:14540", help="MAVSDK connection URL")
    ap.add_argument("--altitude", type=float, default=15000.0, help="target altitude, m AMSL")
    ap.add_argument("--timeout", type=float, default=7200.0, help="wall-clock limit, s")
    args = ap.parse_args()

    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        if mavsdk.add_any_connection(args.url) != ConnectionResult.SUCCESS:
            print(f"cannot open {args.url}", file=sys.stderr)
            return 1
        system = mavsdk.first_autopilot(30.0)
        if system is None:
            print("no autopilot found", file=sys.stderr)
            return 1
        telemetry, action = Telemetry(system), Action(system)
        print(f"autopilot found; armed={telemetry.armed()} mode={telemetry.flight_mode()}")

        action.arm()
        action.set_takeoff_altitude(args.altitude)
        action.takeoff()
        pos = telemetry.position()
        action.goto_location(pos.latitude_deg, pos.longitude_deg, args.altitude, 0.0)

        deadline = time.time() + args.timeout
        last_print = 0.0
        while time.time() < deadline:
            alt = telemetry.position().absolute_altitude_m
            climb = -telemetry.velocity_ned().down_m_s
            if time.time() - last_print > 2.0:
                print(f"  altitude {alt:8.1f} m  climb {climb:+5.2f} m/s  mode {telemetry.flight_mode()}")
                last_print = time.time()
            if abs(alt - args.altitude) < ACCEPT_M and abs(climb) < ACCEPT_MPS:
                print(f"reached {args.altitude:.0f} m (altitude {alt:.1f} m)")
                return 0
            time.sleep(0.05)
        print(f"{args.altitude:.0f} m not reached within {args.timeout:.0f} s", file=sys.stderr)
        return 1
    finally:
        mavsdk.destroy()


if __name__ == "__main__":
    sys.exit(main())
