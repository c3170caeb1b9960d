"""MAVProxy module: flight-mode names from the vehicle's MAVLink standard-modes service.

MAVProxy 1.8.75 (with pymavlink 2.4.50) names the modes of a vehicle that is neither PX4 nor
ArduPilot from a table keyed by MAV_TYPE (`pymavlink.mavutil.AP_MAV_TYPE_MODE_MAP`), which has
no entry for MAV_TYPE_FREE_BALLOON; the only other source is a hand-made
`~/.pymavlink/custom_mode_map.json`. This module fills that table from the vehicle itself: on
the first HEARTBEAT of an autopilot it asks for AVAILABLE_MODES (MAV_CMD_REQUEST_MESSAGE 435,
param2 0: all modes), and when every mode has arrived it installs {custom_mode: mode_name} for
the vehicle's MAV_TYPE. `mode NAME`, the mode shown on each HEARTBEAT and tab completion then
use the vehicle's own names (balloon-autopilot: MANUAL, ALTHOLD, MISSION). Nothing is written
to disk; the table is the vehicle's, so it cannot drift from it.

pymavlink 2.4.50 knows AVAILABLE_MODES only in its `development` dialect: frames MAVProxy
cannot decode (`UNKNOWN_435`) are decoded with that dialect here.

Use (from the repository root):

    PYTHONPATH=tools/mavproxy mavproxy.py --master=udpout:127.0.0.1:14550 --load-module=balloon_modes

or `module load balloon_modes` at the MAVProxy prompt. `modes` lists what was learnt.

Known limitations: one mode table per MAV_TYPE (two vehicles of the same type with different
modes would share the last one learnt); the request is repeated every 2 s until the set is
complete, so a vehicle without the service gets a REQUEST_MESSAGE every 2 s (it answers
UNSUPPORTED and the module stops asking).
"""

from __future__ import annotations

import time

from MAVProxy.modules.lib import mp_module
from pymavlink import mavutil
from pymavlink.dialects.v20 import development

AVAILABLE_MODES_ID = 435
MAV_CMD_REQUEST_MESSAGE = 512
MAV_TYPE_GCS = 6
# How often the request is repeated until every mode has arrived, s.
REQUEST_PERIOD_S = 2.0


class BalloonModes(mp_module.MPModule):
    def __init__(self, mpstate):
        super().__init__(mpstate, "balloon_modes", "mode names from AVAILABLE_MODES")
        # system id -> {"type": MAV_TYPE, "count": number_modes, "modes": {index: (custom_mode, name)}}
        self.vehicles: dict[int, dict] = {}
        self.last_request: dict[int, float] = {}
        self.unsupported: set[int] = set()
        self.decoder = development.MAVLink(None)
        self.decoder.robust_parsing = True
        self.add_command("modes", self.cmd_modes, "the modes learnt from AVAILABLE_MODES")

    def cmd_modes(self, args):
        for sysid, v in sorted(self.vehicles.items()):
            names = [f"{name} ({custom})" for _, (custom, name) in sorted(v["modes"].items())]
            print(f"system {sysid} (MAV_TYPE {v['type']}): {len(v['modes'])}/{v['count']} modes: {', '.join(names)}")

    def mavlink_packet(self, m):
        kind = m.get_type()
        if kind == "HEARTBEAT":
            self._heartbeat(m)
        elif kind == "AVAILABLE_MODES":
            self._mode(m.get_srcSystem(), m)
        elif kind == f"UNKNOWN_{AVAILABLE_MODES_ID}":
            decoded = self._decode(m)
            if decoded is not None:
                self._mode(m.get_srcSystem(), decoded)
        elif kind == "COMMAND_ACK" and m.command == MAV_CMD_REQUEST_MESSAGE and m.result == mavutil.mavlink.MAV_RESULT_UNSUPPORTED:
            # Only our request asks for 435 from here; a vehicle without the service.
            self.unsupported.add(m.get_srcSystem())

    def _heartbeat(self, m):
        if m.get_srcComponent() != 1 or m.type == MAV_TYPE_GCS:
            return
        sysid = m.get_srcSystem()
        v = self.vehicles.setdefault(sysid, {"type": m.type, "count": None, "modes": {}})
        v["type"] = m.type
        if sysid in self.unsupported or (v["count"] is not None and len(v["modes"]) >= v["count"]):
            return
        now = time.time()
        if now - self.last_request.get(sysid, 0.0) >= REQUEST_PERIOD_S:
            self.last_request[sysid] = now
            self.master.mav.command_long_send(sysid, 1, MAV_CMD_REQUEST_MESSAGE, 0, AVAILABLE_MODES_ID, 0, 0, 0, 0, 0, 0)

    def _decode(self, unknown):
        try:
            return self.decoder.decode(bytearray(unknown.get_msgbuf()))
        except Exception as e:  # a frame the development dialect rejects: ignore it
            if self.mpstate.settings.moddebug > 0:
                print(f"balloon_modes: AVAILABLE_MODES not decoded: {e}")
            return None

    def _mode(self, sysid: int, d):
        v = self.vehicles.setdefault(sysid, {"type": None, "count": None, "modes": {}})
        name = d.mode_name
        if isinstance(name, bytes):
            name = name.decode("ascii", "replace")
        name = name.split("\0", 1)[0].strip().upper()
        if not name or d.number_modes == 0:
            return
        v["count"] = d.number_modes
        v["modes"][d.mode_index] = (d.custom_mode, name)
        if len(v["modes"]) >= v["count"] and v["type"] is not None:
            table = {custom: n for custom, n in v["modes"].values()}
            if mavutil.AP_MAV_TYPE_MODE_MAP.get(v["type"]) != table:
                mavutil.AP_MAV_TYPE_MODE_MAP[v["type"]] = table
                print(f"balloon_modes: {len(table)} modes of system {sysid}: {', '.join(table.values())}")


def init(mpstate):
    return BalloonModes(mpstate)
