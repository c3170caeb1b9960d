"""Helpers shared by the tests (the mission tests and the MAVSDK tests): a pymavlink mission client written from the MAVLink
mission protocol (upload, download, clear, with their own retries), the lockstep start of
balloon-sim + balloon-autopilot, a lossy UDP proxy, and a QGC WPL 110 reader.

The client is deliberately independent of the autopilot's code: it is the ground station.
"""

from __future__ import annotations

import math
import os
import random
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink import mavutil

MAV = mavutil.mavlink
MISSION = MAV.MAV_MISSION_TYPE_MISSION
HOME_AMSL_M = 10.0  # the simulator's launch point
# Wall-clock budget of one client step (a request, an ack): the vehicle answers in
# milliseconds, the CI machine may be loaded.
STEP_S = 1.0


_last_heartbeat: dict[int, float] = {}


def wait_for(what, predicate, timeout_s, poll_s=0.1):
    """Polls predicate() until it returns a truthy value; fails with the last value seen."""
    deadline = time.time() + timeout_s
    last = None
    while time.time() < deadline:
        last = predicate()
        if last:
            return last
        time.sleep(poll_s)
    raise AssertionError(f"{what}: not within {timeout_s} s (last {last!r})")


def keepalive(m):
    """A GCS heartbeat at most once a second: the vehicle forgets a udpin peer silent for 10 s
    (and stops sending it telemetry), so every long wait must call this."""
    now = time.time()
    if now - _last_heartbeat.get(id(m), 0.0) >= 1.0:
        m.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        _last_heartbeat[id(m)] = now


def recv(m, types, timeout: float = 1.0):
    """recv_match that keeps the link alive."""
    keepalive(m)
    return m.recv_match(type=types, blocking=True, timeout=timeout)


def connect(port: int, source_system: int = 255, source_component: int = 190):
    """A pymavlink link to the autopilot's udpin port, after its first heartbeat."""
    os.environ.setdefault("MAVLINK20", "1")
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=source_system, source_component=source_component)
    deadline = time.time() + 15
    hb = None
    while time.time() < deadline and hb is None:
        m.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
    assert hb is not None, "no heartbeat from the autopilot"
    m.target_system, m.target_component = hb.get_srcSystem(), hb.get_srcComponent()
    return m


@dataclass
class Item:
    """One mission item in MISSION_ITEM_INT form."""

    seq: int
    command: int
    frame: int = MAV.MAV_FRAME_GLOBAL_INT
    p1: float = 0.0
    p2: float = 0.0
    p3: float = 0.0
    p4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    current: int = 0
    autocontinue: int = 1

    def key(self):
        """Comparable form (NaN-safe); `current` is left out: on download it marks the
        vehicle's current item."""
        f = lambda v: "nan" if isinstance(v, float) and math.isnan(v) else round(float(v), 3)  # noqa: E731
        return (self.seq, self.command, self.frame, f(self.p1), f(self.p2), f(self.p3), f(self.p4), self.x, self.y, f(self.z), self.autocontinue)

    @staticmethod
    def from_msg(msg) -> "Item":
        return Item(msg.seq, msg.command, msg.frame, msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z, msg.current, msg.autocontinue)


@dataclass
class Transfer:
    """What an upload saw."""

    result: int | None = None
    requests: list[int] = field(default_factory=list)
    statustexts: list[str] = field(default_factory=list)


def send_item(m, it: Item, mission_type: int = MISSION):
    m.mav.mission_item_int_send(
        m.target_system, m.target_component, it.seq, it.frame, it.command, it.current, it.autocontinue,
        it.p1, it.p2, it.p3, it.p4, it.x, it.y, it.z, mission_type,
    )


def upload(m, items: list[Item], mission_type: int = MISSION, count: int | None = None, timeout_s: float = 60.0) -> Transfer:
    """Uploads `items` (MISSION_COUNT `count`, default len(items)); answers every request with
    the item asked for, resends MISSION_COUNT until the first request comes. Returns the ack's
    result (None if none came) and what was requested."""
    t = Transfer()
    n = len(items) if count is None else count
    by_seq = {it.seq: it for it in items}
    m.mav.mission_count_send(m.target_system, m.target_component, n, mission_type)
    deadline = time.time() + timeout_s
    last_heard = time.time()
    while time.time() < deadline:
        msg = m.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "STATUSTEXT"], blocking=True, timeout=0.2)
        if msg is None:
            if not t.requests and time.time() - last_heard > STEP_S:
                m.mav.mission_count_send(m.target_system, m.target_component, n, mission_type)
                last_heard = time.time()
            continue
        kind = msg.get_type()
        if kind == "STATUSTEXT":
            t.statustexts.append(msg.text)
            continue
        if (msg.target_system, msg.target_component) != (m.source_system, m.source_component):
            continue
        last_heard = time.time()
        if kind == "MISSION_ACK":
            t.result = msg.type
            # A STATUSTEXT explaining a refusal follows the ack.
            extra = m.recv_match(type="STATUSTEXT", blocking=True, timeout=0.3)
            while extra is not None:
                t.statustexts.append(extra.text)
                extra = m.recv_match(type="STATUSTEXT", blocking=True, timeout=0.1)
            return t
        assert kind == "MISSION_REQUEST_INT", f"the vehicle must request with MISSION_REQUEST_INT, got {kind}"
        t.requests.append(msg.seq)
        if msg.seq in by_seq:
            send_item(m, by_seq[msg.seq], mission_type)
    return t


def download(m, mission_type: int = MISSION, timeout_s: float = 60.0) -> list[Item]:
    """Downloads the vehicle's list (MISSION_REQUEST_LIST, a MISSION_REQUEST_INT per item with
    re-requests, the final MISSION_ACK)."""
    deadline = time.time() + timeout_s
    count = None
    while count is None and time.time() < deadline:
        m.mav.mission_request_list_send(m.target_system, m.target_component, mission_type)
        msg = m.recv_match(type="MISSION_COUNT", blocking=True, timeout=STEP_S)
        if msg is not None and msg.mission_type == mission_type:
            count = msg.count
    assert count is not None, "no MISSION_COUNT"
    items: list[Item] = []
    while len(items) < count and time.time() < deadline:
        seq = len(items)
        m.mav.mission_request_int_send(m.target_system, m.target_component, seq, mission_type)
        end = time.time() + STEP_S
        while time.time() < end:
            msg = m.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=0.2)
            if msg is not None and msg.seq == seq:
                assert msg.mission_type == mission_type
                items.append(Item.from_msg(msg))
                break
    assert len(items) == count, f"download incomplete: {len(items)} of {count}"
    m.mav.mission_ack_send(m.target_system, m.target_component, MAV.MAV_MISSION_ACCEPTED, mission_type)
    return items


def mission_current(m, timeout_s: float = 5.0, where=lambda msg: True):
    """The next MISSION_CURRENT satisfying `where`."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        msg = recv(m, "MISSION_CURRENT", 0.5)
        if msg is not None and where(msg):
            return msg
    raise AssertionError("no matching MISSION_CURRENT")


def command(m, cmd: int, *params: float, timeout_s: float = 5.0) -> int:
    """COMMAND_LONG, resent until its COMMAND_ACK comes; the result."""
    p = list(params) + [0.0] * (7 - len(params))
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        m.mav.command_long_send(m.target_system, m.target_component, cmd, 0, *p)
        end = time.time() + STEP_S
        while time.time() < end:
            a = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
            if a is not None and a.command == cmd:
                return a.result
    raise AssertionError(f"no COMMAND_ACK for {cmd}")


def set_mode(m, main: int, sub: int) -> int:
    """DO_SET_MODE in the PX4 (main, sub) encoding."""
    return command(m, MAV.MAV_CMD_DO_SET_MODE, MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)


PX4_AUTO, PX4_AUTO_LOITER, PX4_AUTO_MISSION = 4, 3, 4


def start_autopilot(spawn, balloon_bin, gcs_port: int, sim_port: int, tmp_path, *extra, name="autopilot"):
    return spawn(
        [balloon_bin("balloon-autopilot"), "--gcs", f"udpin:127.0.0.1:{gcs_port}", "--sim", f"udpin:127.0.0.1:{sim_port}", "--params", tmp_path / "params.txt", *extra],
        name=name,
    )


# The default vehicle under the paper's constant sun (sim/configs/constant_sun.toml): the sky
# these MAVLink and control tests were written against. The default radiation sky launches
# at dawn and its flights are several times longer in simulated time (the event profile
# 67 000 s instead of 18 400 s), which would triple the lockstep part of CI for nothing
# these tests look at; the tests of the sky itself pass `config=None`.
CONSTANT_SUN = Path(__file__).resolve().parents[2] / "sim" / "configs" / "constant_sun.toml"


def sim_config_args(config=CONSTANT_SUN) -> list:
    """`--config FILE` for balloon-sim / balloon-sitl, nothing for the built-in default (None)."""
    return [] if config is None else ["--config", config]


def start_sim(spawn, balloon_bin, sim_port: int, tmp_path, *extra, name="sim", speed="max", config=CONSTANT_SUN):
    """balloon-sim link in lockstep, at most `speed` times real time ("max": as fast as the
    autopilot answers), with `config` (constant sun by default, None: the built-in sky);
    `extra` arguments are passed on (`--fault imu-loss@0`, say)."""
    return spawn(
        [
            balloon_bin("balloon-sim"), "link", "--connect", f"127.0.0.1:{sim_port}", "--speed", str(speed),
            "--out", tmp_path / f"{name}-truth.csv", *sim_config_args(config), *extra,
        ],
        name=name,
    )


def altitude_settles(m, target_m: float, timeout_s: float, band_m: float = 50.0):
    """Waits for GLOBAL_POSITION_INT within band_m of target_m and slower than 0.5 m/s; returns
    the altitudes seen (m AMSL)."""
    seen = []
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        msg = recv(m, "GLOBAL_POSITION_INT")
        if msg is None:
            continue
        alt = msg.alt / 1000.0
        seen.append(alt)
        if abs(alt - target_m) < band_m and abs(msg.vz) < 50:
            return seen
    raise AssertionError(f"{target_m} m not reached within {timeout_s} s; last {seen[-5:]}, max {max(seen, default=None)}")


class LossyProxy:
    """A UDP proxy between one client and the autopilot that drops a fraction of the client's
    datagrams carrying the given message ids (seeded, so a run is repeatable). The client
    talks to `port`; the proxy forwards to 127.0.0.1:`upstream_port` from its own socket and
    relays the answers back."""

    def __init__(self, upstream_port: int, drop_ids: set[int], drop_fraction: float, seed: int):
        self.upstream = ("127.0.0.1", upstream_port)
        self.drop_ids = drop_ids
        self.drop_fraction = drop_fraction
        self.rng = random.Random(seed)
        self.client_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.client_side.bind(("127.0.0.1", 0))
        self.port = self.client_side.getsockname()[1]
        self.vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle_side.bind(("127.0.0.1", 0))
        for s in (self.client_side, self.vehicle_side):
            s.settimeout(0.2)
        self.client_addr = None
        self.dropped = 0
        self.passed = 0
        self.stop = threading.Event()
        self.threads = [threading.Thread(target=self._up, daemon=True), threading.Thread(target=self._down, daemon=True)]
        for t in self.threads:
            t.start()

    @staticmethod
    def message_id(datagram: bytes) -> int | None:
        if len(datagram) >= 10 and datagram[0] == 0xFD:
            return datagram[7] | datagram[8] << 8 | datagram[9] << 16
        if len(datagram) >= 6 and datagram[0] == 0xFE:
            return datagram[5]
        return None

    def _up(self):
        while not self.stop.is_set():
            try:
                data, addr = self.client_side.recvfrom(65536)
            except socket.timeout:
                continue
            self.client_addr = addr
            if self.message_id(data) in self.drop_ids:
                if self.rng.random() < self.drop_fraction:
                    self.dropped += 1
                    continue
                self.passed += 1
            self.vehicle_side.sendto(data, self.upstream)

    def _down(self):
        while not self.stop.is_set():
            try:
                data, _ = self.vehicle_side.recvfrom(65536)
            except socket.timeout:
                continue
            if self.client_addr is not None:
                self.client_side.sendto(data, self.client_addr)

    def close(self):
        self.stop.set()
        for t in self.threads:
            t.join(timeout=2)
        self.client_side.close()
        self.vehicle_side.close()


def read_wpl(path) -> list[list[float]]:
    """Rows of a QGC WPL 110 file as lists of 12 numbers (header checked)."""
    lines = [ln.strip() for ln in open(path).read().splitlines() if ln.strip() and not ln.startswith("#")]
    assert lines[0].startswith("QGC WPL 110"), lines[0]
    return [[float(v) for v in ln.split()] for ln in lines[1:]]
