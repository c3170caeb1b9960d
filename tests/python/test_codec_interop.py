"""Byte-level interoperability between pymavlink 2.4.50 and the Rust codec (src/mav/codec.rs).

Both directions go through committed golden files, so no Rust binary is needed:

- ``tests/fixtures/mav_pymavlink_stream.bin``: frames encoded here by pymavlink (MAVLink 1
  and 2, COMMAND_LONG / COMMAND_INT with the unknown command id 31999, a signed frame, and
  damaged frames between good ones). ``tests/mav_codec_fixture.rs`` decodes it. The first
  test below re-encodes it and checks the committed file is exactly what pymavlink produces.
- ``tests/fixtures/mav_rust_encoded.bin`` and ``mav_rust_tlog.bin``: written by
  ``tests/mav_codec_fixture.rs`` from the Rust encoder and tlog writer (golden-checked there);
  pymavlink and mavlogdump.py must read them.

Regenerate the pymavlink fixture after an intended change with
``.venv/bin/python tests/python/test_codec_interop.py --write``.
"""

from __future__ import annotations

import hashlib
import io
import os
import shutil
import struct
import subprocess
import sys
from pathlib import Path

from pymavlink.dialects.v10 import ardupilotmega as mav1
from pymavlink.dialects.v20 import ardupilotmega as mav2
from pymavlink.generator.mavcrc import x25crc

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
PYMAVLINK_STREAM = FIXTURES / "mav_pymavlink_stream.bin"
RUST_ENCODED = FIXTURES / "mav_rust_encoded.bin"
RUST_TLOG = FIXTURES / "mav_rust_tlog.bin"

UNKNOWN_COMMAND = 31999
GCS_SYSTEM, GCS_COMPONENT = 255, 190  # MAVProxy's / pymavlink's defaults
NAN = float("nan")
# Timestamps mav_codec_fixture.rs writes into mav_rust_tlog.bin (µs since the epoch).
RUST_TLOG_T0_US = 1_767_225_600_000_000  # 2026-01-01T00:00:00Z
RUST_TLOG_STEP_US = 100_000


def _link(module, **kw):
    out = io.BytesIO()
    link = module.MAVLink(out, srcSystem=GCS_SYSTEM, srcComponent=GCS_COMPONENT, **kw)
    return link, out


def _take(out: io.BytesIO) -> bytes:
    data = out.getvalue()
    out.seek(0)
    out.truncate()
    return data


def _raw_v2(seq: int, msgid: int, payload: bytes, crc_extra: int) -> bytes:
    """A MAVLink 2 frame built by hand (for a message id no dialect has)."""
    header = bytes([len(payload), 0, 0, seq, GCS_SYSTEM, GCS_COMPONENT]) + msgid.to_bytes(3, "little")
    crc = x25crc(header + payload)
    crc.accumulate(bytes([crc_extra]))
    return b"\xfd" + header + payload + struct.pack("<H", crc.crc)


def pymavlink_stream() -> bytes:
    """The golden byte stream, one frame per line below. Deterministic: fixed ids, sequences,
    signing key and signing timestamp."""
    v1, out1 = _link(mav1)
    v2, out2 = _link(mav2)
    signer, out_signed = _link(mav2)
    signer.signing.secret_key = hashlib.sha256(b"balloon-fixture").digest()
    signer.signing.link_id = 1
    signer.signing.timestamp = 0x0000_1234_5678
    signer.signing.sign_outgoing = True

    gcs_heartbeat = dict(type=mav2.MAV_TYPE_GCS, autopilot=mav2.MAV_AUTOPILOT_INVALID,
                         base_mode=0, custom_mode=0, system_status=mav2.MAV_STATE_ACTIVE)
    parts = []
    # 1. MAVLink 1 HEARTBEAT, as pymavlink sends before it has seen a v2 frame.
    v1.send(mav1.MAVLink_heartbeat_message(mavlink_version=3, **gcs_heartbeat))
    parts.append(_take(out1))
    # 2. Garbage, ending in a v1 marker whose announced length swallows the next frame.
    parts.append(b"\x00garbage\xfe\x05")
    # 3. MAVLink 2 HEARTBEAT.
    v2.send(mav2.MAVLink_heartbeat_message(mavlink_version=3, **gcs_heartbeat))
    # 4. COMMAND_LONG with an unknown command id: the vehicle must still answer it.
    v2.send(mav2.MAVLink_command_long_message(1, 1, UNKNOWN_COMMAND, 0, 1, 2, 3, 4, 5, 6, 7))
    # 5. COMMAND_INT with the same unknown id, frame GLOBAL_RELATIVE_ALT_INT.
    v2.send(mav2.MAVLink_command_int_message(1, 1, mav2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                             UNKNOWN_COMMAND, 0, 0, 1.5, NAN, 0, 0,
                                             473977420, 85455940, 20000.0))
    parts.append(_take(out2))
    # 6. MAVLink 1 COMMAND_LONG REQUEST_MESSAGE(AUTOPILOT_VERSION), NaN for unused params.
    v1.send(mav1.MAVLink_command_long_message(1, 1, mav1.MAV_CMD_REQUEST_MESSAGE, 0,
                                              mav1.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                              NAN, NAN, NAN, NAN, NAN, NAN))
    parts.append(_take(out1))
    # 7. MAVLink 2 PARAM_REQUEST_READ by name.
    v2.send(mav2.MAVLink_param_request_read_message(1, 1, b"ALT_TARGET_M", -1))
    parts.append(_take(out2))
    # 8. Signed MAVLink 2 HEARTBEAT (the vehicle accepts it without verifying: no signing yet).
    signer.send(mav2.MAVLink_heartbeat_message(mavlink_version=3, **gcs_heartbeat))
    parts.append(_take(out_signed))
    # 9. A HEARTBEAT with its CRC broken, then a good one.
    v2.send(mav2.MAVLink_heartbeat_message(mavlink_version=3, **gcs_heartbeat))
    bad = bytearray(_take(out2))
    bad[-1] ^= 0xFF
    parts.append(bytes(bad))
    v2.send(mav2.MAVLink_heartbeat_message(mavlink_version=3, **gcs_heartbeat))
    parts.append(_take(out2))
    # 10. A message id no dialect defines (42424), then a good HEARTBEAT.
    parts.append(_raw_v2(v2.seq, 42424, b"\x01\x02\x03", crc_extra=0))
    v2.seq += 1
    v2.send(mav2.MAVLink_heartbeat_message(mavlink_version=3, **gcs_heartbeat))
    parts.append(_take(out2))
    # 11. A truncated frame at the very end: the first 8 bytes of a HEARTBEAT.
    v2.send(mav2.MAVLink_heartbeat_message(mavlink_version=3, **gcs_heartbeat))
    parts.append(_take(out2)[:8])
    return b"".join(parts)


def test_pymavlink_fixture_is_what_pymavlink_encodes(tmp_path):
    data = pymavlink_stream()
    written = tmp_path / "stream.bin"
    written.write_bytes(data)
    assert PYMAVLINK_STREAM.read_bytes() == written.read_bytes(), (
        "tests/fixtures/mav_pymavlink_stream.bin differs from what pymavlink 2.4.50 encodes; "
        "regenerate with `.venv/bin/python tests/python/test_codec_interop.py --write`"
    )


def test_pymavlink_decodes_its_own_fixture_as_expected():
    """Sanity check of the fixture itself, and a documented difference: pymavlink's robust
    parser does not rescan the bytes of a rejected candidate, so the `fe 05` at the end of the
    garbage swallows the MAVLink 2 HEARTBEAT after it. The Rust codec resumes one byte after a
    rejected marker and finds that frame (tests/mav_codec_fixture.rs)."""
    parser = mav2.MAVLink(None)
    parser.robust_parsing = True
    msgs = parser.parse_buffer(PYMAVLINK_STREAM.read_bytes()) or []
    good = [m.get_type() for m in msgs if m.get_type() != "BAD_DATA"]
    assert good == ["HEARTBEAT", "COMMAND_LONG", "COMMAND_INT", "COMMAND_LONG",
                    "PARAM_REQUEST_READ", "HEARTBEAT", "HEARTBEAT", "UNKNOWN_42424", "HEARTBEAT"]
    unknown = [m for m in msgs if m.get_type() == "COMMAND_LONG" and m.command == UNKNOWN_COMMAND]
    assert len(unknown) == 1 and unknown[0].param7 == 7.0
    signed = [m for m in msgs if m.get_msgbuf()[0] == 0xFD and m.get_msgbuf()[2] & 0x01]
    assert len(signed) == 1


def _rust_frames():
    parser = mav2.MAVLink(None)
    parser.robust_parsing = False  # raise on a bad CRC or unknown id instead of BAD_DATA
    return parser.parse_buffer(RUST_ENCODED.read_bytes()) or []


def test_pymavlink_decodes_rust_encoded_frames():
    msgs = _rust_frames()
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "COMMAND_ACK", "COMMAND_ACK",
                                            "PARAM_VALUE", "TIMESYNC"]
    for i, m in enumerate(msgs):
        # MAVLink 2 from the vehicle's own ids (1/1), never the crate default 255/0.
        assert (m.get_srcSystem(), m.get_srcComponent()) == (1, 1)
        assert m.get_seq() == i
        assert m.get_msgbuf()[0] == 0xFD
    hb, unsupported, accepted, param, timesync = msgs
    assert hb.type == mav2.MAV_TYPE_FREE_BALLOON
    assert hb.autopilot == mav2.MAV_AUTOPILOT_GENERIC
    assert unsupported.command == UNKNOWN_COMMAND
    assert unsupported.result == mav2.MAV_RESULT_UNSUPPORTED
    assert (unsupported.target_system, unsupported.target_component) == (GCS_SYSTEM, GCS_COMPONENT)
    assert accepted.command == mav2.MAV_CMD_REQUEST_MESSAGE
    assert accepted.result == mav2.MAV_RESULT_ACCEPTED
    assert param.param_id == "ALT_TARGET_M"
    assert param.param_value == 20000.0
    assert param.param_type == mav2.MAV_PARAM_TYPE_REAL32
    assert (param.param_count, param.param_index) == (1, 0)
    assert (timesync.tc1, timesync.ts1) == (0, 123456789)


def test_mavutil_and_mavlogdump_read_the_rust_tlog(tmp_path):
    # mavutil picks the reader by file extension: .tlog means timestamped MAVLink.
    tlog = tmp_path / "vehicle.tlog"
    shutil.copyfile(RUST_TLOG, tlog)

    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog))
    seen = []
    while (m := log.recv_msg()) is not None:
        seen.append((m.get_type(), round(m._timestamp * 1e6), m.get_srcSystem()))
    log.close()
    expected_types = [m.get_type() for m in _rust_frames()]
    assert [s[0] for s in seen] == expected_types
    assert [s[1] for s in seen] == [RUST_TLOG_T0_US + i * RUST_TLOG_STEP_US
                                    for i in range(len(seen))]
    assert {s[2] for s in seen} == {1}

    mavlogdump = Path(sys.executable).with_name("mavlogdump.py")
    # mavlogdump prints local time; pin the zone so the date check holds anywhere.
    env = dict(os.environ, TZ="UTC")
    out = subprocess.run([sys.executable, str(mavlogdump), str(tlog)], capture_output=True,
                         text=True, timeout=60, check=True, env=env).stdout
    assert out.count("HEARTBEAT") == 1 and out.count("COMMAND_ACK") == 2, out
    assert "2026-01-01" in out, out


if __name__ == "__main__":
    if sys.argv[1:] == ["--write"]:
        PYMAVLINK_STREAM.write_bytes(pymavlink_stream())
        print(f"wrote {PYMAVLINK_STREAM} ({PYMAVLINK_STREAM.stat().st_size} bytes)")
    else:
        sys.exit("usage: test_codec_interop.py --write   (regenerates the pymavlink fixture)")
