"""MAVLink 2 signing with the real pymavlink client (its own signing code: HMAC, timestamps,
stream table), against balloon-autopilot started with a pre-provisioned `--signing-key` file.

Shown here, each through what the vehicle does (COMMAND_ACK, the armed bit of its heartbeat)
and not through its logs:
- a client signing with the key is answered, and pymavlink verifies every frame the vehicle
  sends (with a key set and no allow-unsigned callback, pymavlink drops anything unsigned or
  badly signed, so a heartbeat received at all is a verified one);
- an unsigned client's command and a wrong-key client's command have no effect and no answer;
- a captured signed frame sent again (a replay) has no effect and no answer;
- an unsigned HEARTBEAT is still accepted: the unsigned client becomes a peer and receives
  telemetry;
- the refusals are reported, counted per reason, in STATUSTEXT.
"""

from __future__ import annotations

import os
import time

from pymavlink import mavutil

MAV = mavutil.mavlink
ARM = MAV.MAV_CMD_COMPONENT_ARM_DISARM


def start(spawn, balloon_bin, free_udp_port, tmp_path, key: bytes | None, gcs_options: str = ""):
    port = free_udp_port()
    key_file = tmp_path / "signing.key"
    if key is not None:
        key_file.write_text(key.hex() + "\n")
        key_file.chmod(0o600)
    proc = spawn(
        [
            balloon_bin("balloon-autopilot"),
            "--gcs",
            f"udpin:127.0.0.1:{port}{gcs_options}",
            "--sim",
            f"udpin:127.0.0.1:{free_udp_port()}",
            "--signing-key",
            key_file,
        ],
        name="autopilot",
    )
    return proc, port, key_file


def client(port: int, key: bytes | None, system: int, unsigned_ok=None):
    """A pymavlink link, signing with `key` if given; waits for the vehicle's heartbeat."""
    # MAVLink 2 from the start: a pymavlink link that starts on MAVLink 1 replaces its MAVLink
    # object (and so forgets the signing set up on it) when the first MAVLink 2 frame arrives.
    if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":
        os.environ["MAVLINK20"] = "1"
        mavutil.set_dialect(mavutil.current_dialect)
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=system, source_component=190)
    if key is not None:
        m.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=unsigned_ok)
    m.target_system, m.target_component = 1, 1
    return m


def heartbeat(m):
    m.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, 0)


def vehicle_heartbeat(m, timeout_s=10.0):
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        heartbeat(m)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if hb is not None and hb.get_srcSystem() == 1:
            return hb
    return None


def ack_for(m, command, timeout_s, texts: list[str] | None = None):
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        msg = m.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.2)
        if msg is None:
            continue
        if msg.get_type() == "STATUSTEXT":
            if texts is not None:
                texts.append(msg.text)
        elif msg.command == command:
            return msg.result
    return None


def armed(m) -> bool:
    hb = vehicle_heartbeat(m, 3)
    assert hb is not None, "no verified heartbeat"
    return bool(hb.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)


def test_pymavlink_signed_accepted_unsigned_wrong_key_and_replay_refused(spawn, balloon_bin, free_udp_port, tmp_path):
    key = os.urandom(32)
    proc, port, key_file = start(spawn, balloon_bin, free_udp_port, tmp_path, key)
    texts: list[str] = []

    good = client(port, key, 255)
    assert vehicle_heartbeat(good) is not None, "no heartbeat verified by pymavlink"
    s = good.mav.signing
    assert s.goodsig_count > 0 and s.badsig_count == 0, (s.sig_count, s.goodsig_count, s.badsig_count)

    # Unsigned HEARTBEAT is accepted: the unsigned client becomes a peer and gets telemetry.
    plain = client(port, None, 254)
    hb = vehicle_heartbeat(plain)
    assert hb is not None, "an unsigned heartbeat did not make a peer"
    # ...but its command does nothing and gets no answer.
    plain.mav.command_long_send(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert ack_for(plain, ARM, 2.0) is None, "an unsigned command was answered"
    assert not armed(good), "an unsigned command armed the vehicle"

    # Another key: our frames fail its check (it sees bad signatures), its command does nothing.
    wrong = client(port, os.urandom(32), 253)
    for _ in range(5):
        heartbeat(wrong)
        wrong.recv_match(blocking=True, timeout=0.3)
    assert wrong.mav.signing.badsig_count > 0, "the wrong-key client heard nothing"
    wrong.mav.command_long_send(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
    time.sleep(1.0)
    assert not armed(good), "a wrong-key command armed the vehicle"

    # Signed with the key: accepted. Captured, so that it can be replayed.
    arm = good.mav.command_long_encode(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
    captured = arm.pack(good.mav)
    good.write(captured)
    assert ack_for(good, ARM, 3.0, texts) == MAV.MAV_RESULT_ACCEPTED
    assert armed(good)
    good.mav.command_long_send(1, 1, ARM, 0, 0, 0, 0, 0, 0, 0, 0)
    assert ack_for(good, ARM, 3.0, texts) == MAV.MAV_RESULT_ACCEPTED
    assert not armed(good)
    # The replay of the arm command: no effect, no answer.
    good.write(captured)
    assert ack_for(good, ARM, 2.0, texts) is None, "a replayed frame was answered"
    assert not armed(good), "a replayed arm command armed the vehicle"

    # The refusals are reported per reason (first report within a second of the first one).
    deadline = time.time() + 5
    while time.time() < deadline:
        heartbeat(good)
        msg = good.recv_match(type="STATUSTEXT", blocking=True, timeout=0.3)
        if msg is not None:
            texts.append(msg.text)
        joined = "".join(texts)
        if all(r in joined for r in ("(unsigned)", "(bad signature)", "(replayed timestamp)")):
            break
    joined = "".join(texts)
    for reason in ("(unsigned)", "(bad signature)", "(replayed timestamp)"):
        assert reason in joined, (reason, texts)
    assert proc.alive()
    # The key is never in the process's output.
    assert key.hex() not in proc.log()


def test_pymavlink_setup_signing_on_a_marked_link_then_only_signed_commands(spawn, balloon_bin, free_udp_port, tmp_path):
    proc, port, key_file = start(spawn, balloon_bin, free_udp_port, tmp_path, None, "?signing-setup")
    m = client(port, None, 255)
    assert vehicle_heartbeat(m) is not None
    assert not key_file.exists()
    key = os.urandom(32)
    m.mav.setup_signing_send(1, 1, list(key), 0)
    m.setup_signing(key, sign_outgoing=True)
    deadline = time.time() + 5
    while time.time() < deadline and not key_file.exists():
        heartbeat(m)
        m.recv_match(blocking=True, timeout=0.2)
    assert key_file.read_text().strip() == key.hex()
    assert key_file.stat().st_mode & 0o777 == 0o600
    m.mav.command_long_send(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert ack_for(m, ARM, 3.0) == MAV.MAV_RESULT_ACCEPTED
    assert m.mav.signing.goodsig_count > 0 and m.mav.signing.badsig_count == 0
    # Unsigned now: refused.
    plain = client(port, None, 254)
    assert vehicle_heartbeat(plain) is not None
    plain.mav.command_long_send(1, 1, ARM, 0, 0, 0, 0, 0, 0, 0, 0)
    assert ack_for(plain, ARM, 2.0) is None
    assert armed(m), "an unsigned disarm took effect"
    assert key.hex() not in proc.log()
