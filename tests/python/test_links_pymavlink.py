"""The stream links with the real pymavlink client: `tcpin` (several clients at once, as
ArduPilot SITL's 5760), `tcpout` (the vehicle connects to a listening ground station and
reconnects after it went) and `serial` over a pseudo-terminal pair (the vehicle opens the
slave through a symlink, as a udev /dev/serial/by-id name; the test is the radio on the
master). A vanished peer or device is reported (stderr, STATUSTEXT) and the vehicle goes on.

No simulator: these tests are about the transport (heartbeats, parameter and command
answers, reconnection).
"""

from __future__ import annotations

import os
import select
import socket
import time
import tty

import pytest
from pymavlink import mavutil

from mission_client import MAV


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(spawn, balloon_bin, tmp_path, gcs: str, name="autopilot"):
    os.environ.setdefault("MAVLINK20", "1")
    return spawn(
        [balloon_bin("balloon-autopilot"), "--gcs", gcs, "--sim", "udpin:127.0.0.1:0", "--params", tmp_path / "params.txt"],
        name=name,
    )


def heartbeat(m, timeout_s=10.0):
    """Heartbeats from us until one from the vehicle arrives; the vehicle's."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        m.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if hb is not None and hb.get_srcSystem() == 1:
            return hb
    raise AssertionError("no heartbeat from the vehicle")


def param(m, name: str, timeout_s=5.0):
    """PARAM_REQUEST_READ answered with its PARAM_VALUE."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        m.mav.param_request_read_send(1, 1, name.encode(), -1)
        end = time.time() + 1.0
        while time.time() < end:
            p = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
            if p is not None and p.param_id == name:
                return p.param_value
    raise AssertionError(f"no PARAM_VALUE {name}")


def log_says(proc, text: str, timeout_s=10.0):
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        if text in proc.log():
            return
        assert proc.alive(), proc.log()[-2000:]
        time.sleep(0.1)
    raise AssertionError(f"autopilot never said {text!r}:\n{proc.log()[-2000:]}")


@pytest.mark.timeout(120)
def test_tcpin_serves_several_clients_and_outlives_them(balloon_bin, spawn, tmp_path):
    port = free_tcp_port()
    ap = start(spawn, balloon_bin, tmp_path, f"tcpin:127.0.0.1:{port}")
    log_says(ap, "system 1")
    a = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190)
    b = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=254, source_component=190)
    assert heartbeat(a).type == MAV.MAV_TYPE_FREE_BALLOON
    assert heartbeat(b).type == MAV.MAV_TYPE_FREE_BALLOON
    # Each gets its own answers.
    assert param(a, "CTRL_DELTA") == pytest.approx(20.0)
    assert param(b, "MIS_ACCEPT") == pytest.approx(50.0)
    # a goes: reported, and b is still served; a comes back.
    a.close()
    log_says(ap, "disconnected")
    text = None
    deadline = time.time() + 5
    while time.time() < deadline and text is None:
        st = b.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5)
        if st is not None and "disconnected" in st.text:
            text = st.text
    assert text is not None, "no STATUSTEXT about the client that left"
    assert param(b, "CTRL_DELTA") == pytest.approx(20.0)
    a = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190)
    heartbeat(a)
    assert ap.alive()
    a.close()
    b.close()


@pytest.mark.timeout(120)
def test_tcpout_connects_when_the_ground_station_listens_and_again_after_it_went(balloon_bin, spawn, tmp_path):
    port = free_tcp_port()
    ap = start(spawn, balloon_bin, tmp_path, f"tcpout:127.0.0.1:{port}")
    # Nobody listens yet: reported once, not fatal.
    log_says(ap, "cannot connect")
    for round_ in range(2):
        gcs = mavutil.mavlink_connection(f"tcpin:127.0.0.1:{port}", source_system=255, source_component=190)
        hb = heartbeat(gcs, timeout_s=15)
        assert hb.type == MAV.MAV_TYPE_FREE_BALLOON, round_
        assert param(gcs, "CTRL_KIND") == pytest.approx(2.0)
        gcs.close()
        if round_ == 0:
            log_says(ap, "connection lost")
    assert ap.alive()


class PtyRadio(mavutil.mavfile):
    """The radio side of a pseudo-terminal pair: pymavlink's mavfile on the master fd."""

    def __init__(self):
        self.master, slave = os.openpty()
        # Raw before the vehicle opens it (no echo of the test's bytes, no line discipline).
        tty.setraw(slave)
        self.slave_name = os.ttyname(slave)
        os.close(slave)
        super().__init__(self.master, self.slave_name, source_system=255, source_component=190)

    def recv(self, n=None):
        ready, _, _ = select.select([self.master], [], [], 0.1)
        if not ready:
            return b""
        try:
            return os.read(self.master, n or 4096)
        except OSError:  # EIO while no one has the slave open
            time.sleep(0.05)
            return b""

    def write(self, buf):
        try:
            return os.write(self.master, buf)
        except OSError:
            return 0

    def close(self):
        os.close(self.master)


@pytest.mark.timeout(120)
def test_serial_over_a_pty_pair_and_the_device_replugged(balloon_bin, spawn, tmp_path):
    link = tmp_path / "radio"  # as /dev/serial/by-id/... points at the current tty
    radio = PtyRadio()
    os.symlink(radio.slave_name, link)
    ap = start(spawn, balloon_bin, tmp_path, f"serial:{link}:57600")
    log_says(ap, "open at 57600 baud")
    assert heartbeat(radio).type == MAV.MAV_TYPE_FREE_BALLOON
    assert param(radio, "CTRL_DELTA") == pytest.approx(20.0)

    # The radio is unplugged: the device goes away; reported, the vehicle runs on.
    radio.close()
    log_says(ap, "device lost")
    os.unlink(link)
    time.sleep(2.5)  # a couple of failed reopen attempts (said once)
    assert ap.alive()
    # Plugged in again, under the same name.
    radio = PtyRadio()
    os.symlink(radio.slave_name, link)
    hb = heartbeat(radio, timeout_s=15)
    assert hb.type == MAV.MAV_TYPE_FREE_BALLOON
    assert param(radio, "MIS_ACCEPT") == pytest.approx(50.0)
    assert ap.log().count("cannot open") <= 1, "a missing device is said once per outage"
    radio.close()
