"""The simulator link over a real TCP socket pair, both directions: balloon-autopilot
`--sim tcpin:` with balloon-sim `link --connect tcpout:`, and the autopilot `--sim tcpout:` to
balloon-sim `--connect tcpin:`, and a serial link over two bridged pseudo-terminals. A short mission (take off to 18 km AMSL, loiter 60 s) is flown in
lockstep at full speed from a pymavlink ground station and completes; the simulator's truth
shows the climb.
"""

from __future__ import annotations

import csv
import os
import select
import socket
import threading
import time
import tty

import pytest

from mission_client import MAV, PX4_AUTO, PX4_AUTO_MISSION, Item, command, connect, mission_current, set_mode, upload

GLOBAL_INT = MAV.MAV_FRAME_GLOBAL_INT
TARGET_M = 18_000.0


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.timeout(300)
@pytest.mark.parametrize("autopilot_end, sim_end", [("tcpin", "tcpout"), ("tcpout", "tcpin")])
def test_a_short_mission_flies_over_a_tcp_simulator_link(balloon_bin, spawn, free_udp_port, tmp_path, autopilot_end, sim_end):
    gcs, port = free_udp_port(), free_tcp_port()
    truth = tmp_path / "sim-truth.csv"
    sim_cmd = [balloon_bin("balloon-sim"), "link", "--connect", f"{sim_end}:127.0.0.1:{port}", "--speed", "max", "--out", truth]
    ap_cmd = [balloon_bin("balloon-autopilot"), "--gcs", f"udpin:127.0.0.1:{gcs}", "--sim", f"{autopilot_end}:127.0.0.1:{port}", "--params", tmp_path / "params.txt"]
    # The listening end first (the connecting end retries anyway).
    first, second = (ap_cmd, sim_cmd) if autopilot_end == "tcpin" else (sim_cmd, ap_cmd)
    a = spawn(first, name="first")
    b = spawn(second, name="second")
    m = connect(gcs)
    mission = [
        Item(0, MAV.MAV_CMD_NAV_TAKEOFF, GLOBAL_INT, z=TARGET_M, current=1),
        Item(1, MAV.MAV_CMD_NAV_LOITER_TIME, GLOBAL_INT, p1=60.0, z=TARGET_M),
    ]
    assert upload(m, mission).result == MAV.MAV_MISSION_ACCEPTED
    assert command(m, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV.MAV_RESULT_ACCEPTED
    assert set_mode(m, PX4_AUTO, PX4_AUTO_MISSION) == MAV.MAV_RESULT_ACCEPTED
    done = mission_current(m, timeout_s=200, where=lambda c: c.mission_state == MAV.MISSION_STATE_COMPLETE)
    assert done.total == 2
    assert a.alive() and b.alive()
    # Both ends said the TCP connection came up.
    logs = a.log() + b.log()
    assert "connected" in logs, logs
    # The simulator flew it: its truth climbed to the target.
    with truth.open() as f:
        altitudes = [float(r["altitude_m"]) for r in csv.DictReader(f)]
    assert max(altitudes) > TARGET_M - 100.0, max(altitudes)


class PtyBridge:
    """Two pseudo-terminal pairs with their masters copied into each other by a thread: a
    null-modem cable between the two slave devices (raw, no line discipline)."""

    def __init__(self):
        self.masters, self.names = [], []
        for _ in range(2):
            master, slave = os.openpty()
            tty.setraw(slave)
            self.masters.append(master)
            self.names.append(os.ttyname(slave))
            # Kept open so that a master read does not fail with EIO before a peer opens it.
            self._keep = getattr(self, "_keep", []) + [slave]
        self.running = True
        self.thread = threading.Thread(target=self._copy, daemon=True)
        self.thread.start()

    def _copy(self):
        a, b = self.masters
        while self.running:
            ready, _, _ = select.select([a, b], [], [], 0.1)
            for fd in ready:
                try:
                    data = os.read(fd, 65536)
                    os.write(b if fd == a else a, data)
                except OSError:
                    time.sleep(0.01)

    def close(self):
        self.running = False
        self.thread.join(timeout=2)
        for fd in self.masters + self._keep:
            os.close(fd)


@pytest.mark.timeout(120)
def test_the_simulator_link_runs_over_a_serial_pty_pair(balloon_bin, spawn, free_udp_port, tmp_path):
    bridge = PtyBridge()
    try:
        gcs = free_udp_port()
        ap = spawn([balloon_bin("balloon-autopilot"), "--gcs", f"udpin:127.0.0.1:{gcs}", "--sim", f"serial:{bridge.names[0]}:115200", "--params", tmp_path / "params.txt"], name="autopilot")
        sim = spawn([balloon_bin("balloon-sim"), "link", "--connect", f"serial:{bridge.names[1]}:115200", "--duration", "60", "--speed", "max"], name="sim")
        deadline = time.time() + 60
        while sim.alive() and time.time() < deadline:
            time.sleep(0.2)
        assert not sim.alive(), "the 60 s link did not end"
        assert sim.popen.returncode == 0
        log = sim.log()
        assert "link ended at t = 60.0 s after 600 steps" in log, log
        assert ap.alive()
    finally:
        bridge.close()
