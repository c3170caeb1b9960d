"""MAVLink 2 signing set up with the real MAVProxy 1.8.75 (`signing setup PASSPHRASE`: its
signing module sends SETUP_SIGNING with the key sha256(passphrase), then signs on its own
link), against balloon-autopilot started with `--signing-key FILE` (no file yet) and a ground
link marked `?signing-setup`.

Shown: the vehicle writes the key file (mode 0600, the key MAVProxy derived) and says so;
MAVProxy's commands are accepted after the switch (its `arm throttle` is acknowledged and the
vehicle arms); an unsigned pymavlink client's command is refused (no ack, no effect) while a
pymavlink client with the key sees every effect.
"""

from __future__ import annotations

import hashlib
import os
import time

from pymavlink import mavutil

from mavproxy_client import MavProxy

MAV = mavutil.mavlink
ARM = MAV.MAV_CMD_COMPONENT_ARM_DISARM
PASSPHRASE = "balloon-ground-secret"


def mavlink2():
    if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":
        os.environ["MAVLINK20"] = "1"
        mavutil.set_dialect(mavutil.current_dialect)


def client(port: int, system: int, key: bytes | None):
    mavlink2()
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=system, source_component=190)
    if key is not None:
        m.setup_signing(key, sign_outgoing=True)
    return m


def heartbeat_where(m, predicate, timeout_s=10.0):
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        m.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if hb is not None and hb.get_srcSystem() == 1 and predicate(hb):
            return hb
    raise AssertionError("no heartbeat matching")


def test_mavproxy_signing_setup_then_signed_commands_only(balloon_bin, spawn, free_udp_port, tmp_path, repo_root):
    mavlink2()  # MAVProxy inherits MAVLINK20=1: its `signing setup` needs MAVLink 2
    gcs = free_udp_port()
    key_file = tmp_path / "signing.key"
    ap = spawn(
        [
            balloon_bin("balloon-autopilot"),
            "--gcs",
            f"udpin:127.0.0.1:{gcs}?signing-setup",
            "--sim",
            f"udpin:127.0.0.1:{free_udp_port()}",
            "--signing-key",
            key_file,
        ],
        name="autopilot",
    )
    mp = MavProxy(spawn, gcs, tmp_path, "log,wp,param,arm,mode,cmdlong,misc,fence", load=("balloon_modes",))
    mp.wait_for(r"Received \d+ parameters", 60)
    mp.send("module load signing")
    mp.wait_for(r"Loaded module signing")
    mp.send(f"signing setup {PASSPHRASE}")
    mp.wait_for(r"Sent secret_key")
    mp.wait_for(r"Setup signing key")
    mp.wait_for(r"AP: Signing key set by SETUP_SIGNING", 15)

    key = hashlib.sha256(PASSPHRASE.encode("ascii")).digest()
    assert key_file.read_text() == key.hex() + "\n"
    assert key_file.stat().st_mode & 0o777 == 0o600
    assert key.hex() not in ap.log()

    # MAVProxy's command, now signed: accepted, and the vehicle arms.
    observer = client(gcs, 250, key)
    heartbeat_where(observer, lambda hb: True)
    mp.send("arm throttle")
    mp.wait_for(r"COMPONENT_ARM_DISARM: ACCEPTED")
    heartbeat_where(observer, lambda hb: hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
    assert observer.mav.signing.goodsig_count > 0 and observer.mav.signing.badsig_count == 0

    # An unsigned client's disarm: no ack, and the vehicle stays armed.
    plain = client(gcs, 251, None)
    heartbeat_where(plain, lambda hb: True)  # an unsigned heartbeat is still accepted
    plain.mav.command_long_send(1, 1, ARM, 0, 0, 0, 0, 0, 0, 0, 0)
    deadline = time.time() + 2
    while time.time() < deadline:
        ack = plain.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.3)
        assert ack is None or ack.command != ARM, "an unsigned command was answered"
    heartbeat_where(observer, lambda hb: hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED, 3)

    # MAVProxy disarms (signed): accepted.
    mp.send("disarm")
    mp.wait_for(r"COMPONENT_ARM_DISARM: ACCEPTED")
    heartbeat_where(observer, lambda hb: not hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
    assert ap.alive()
