//! Golden files shared with pymavlink (see `tests/python/test_codec_interop.py`).
//!
//! - `tests/fixtures/mav_pymavlink_stream.bin` was encoded by pymavlink 2.4.50 (the Python test
//!   checks it still is). Decoding it here is the captured-real-byte-stream test of the codec:
//!   MAVLink 1 and 2, unknown command ids, a signed frame, garbage, a bad CRC, an unknown
//!   message id and a truncated frame, all in one buffer.
//! - `tests/fixtures/mav_rust_encoded.bin` / `mav_rust_tlog.bin` are what our encoder and tlog
//!   writer produce; pymavlink and mavlogdump.py read them in the Python test. After an
//!   intended change to the encoder, regenerate with
//!   `BALLOON_UPDATE_FIXTURES=1 cargo test --test mav_codec_fixture`.

use std::path::PathBuf;
use std::time::{Duration, UNIX_EPOCH};

use balloon_autopilot::mav::codec::{self, CodecError, Identity, Inbound, RawCommandKind};
use balloon_autopilot::mav::dialect::{
    COMMAND_ACK_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavParamType,
    MavResult, MavState, MavType, PARAM_VALUE_DATA, TIMESYNC_DATA,
};
use balloon_autopilot::mav::tlog::{self, TlogWriter};
use balloon_autopilot::mav::{MavlinkVersion, RawCommandAck};

/// Must match RUST_TLOG_T0_US / RUST_TLOG_STEP_US in test_codec_interop.py.
const TLOG_T0_US: u64 = 1_767_225_600_000_000; // 2026-01-01T00:00:00Z
const TLOG_STEP_US: u64 = 100_000;
const UNKNOWN_COMMAND: u16 = 31999;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn is_gcs_heartbeat(item: &Result<codec::Frame, CodecError>) -> bool {
    matches!(
        item,
        Ok(codec::Frame {
            message: Inbound::Message(MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                mavtype: MavType::MAV_TYPE_GCS,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                ..
            })),
            ..
        })
    )
}

#[test]
fn decodes_the_pymavlink_stream() {
    let bytes = std::fs::read(fixture("mav_pymavlink_stream.bin")).unwrap();
    let items: Vec<_> = codec::frames(&bytes).collect();
    assert_eq!(items.len(), 13, "{items:#?}");

    let ok = |i: usize| {
        items[i]
            .as_ref()
            .unwrap_or_else(|e| panic!("item {i}: {e}"))
    };
    let seq_ver = |i: usize| (ok(i).header.sequence, ok(i).version);

    // 1: MAVLink 1 heartbeat from MAVProxy's default ids.
    assert!(is_gcs_heartbeat(&items[0]));
    assert_eq!(seq_ver(0), (0, MavlinkVersion::V1));
    assert_eq!(
        (ok(0).header.system_id, ok(0).header.component_id),
        (255, 190)
    );
    // 2: the garbage run (its first candidate is the v1 marker that swallows frame 3).
    assert!(items[1].is_err());
    // 3: MAVLink 2 heartbeat.
    assert!(is_gcs_heartbeat(&items[2]));
    assert_eq!(seq_ver(2), (0, MavlinkVersion::V2));
    // 4: COMMAND_LONG with the unknown command id, decoded raw.
    let Inbound::Command(long) = &ok(3).message else {
        panic!("{:?}", ok(3).message)
    };
    assert_eq!(long.command, UNKNOWN_COMMAND);
    assert_eq!(long.rejected.enum_type, "MavCmd");
    assert_eq!((long.target_system, long.target_component), (1, 1));
    assert_eq!(
        long.kind,
        RawCommandKind::Long {
            params: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0],
            confirmation: 0
        }
    );
    assert_eq!(seq_ver(3), (1, MavlinkVersion::V2));
    // 5: COMMAND_INT with the unknown command id.
    let Inbound::Command(int) = &ok(4).message else {
        panic!("{:?}", ok(4).message)
    };
    assert_eq!(int.command, UNKNOWN_COMMAND);
    let RawCommandKind::Int {
        params,
        x,
        y,
        z,
        frame,
        ..
    } = int.kind
    else {
        panic!("{:?}", int.kind)
    };
    assert_eq!(
        (params[0], x, y, z, frame),
        (1.5, 473977420, 85455940, 20000.0, 6)
    );
    assert!(params[1].is_nan());
    // 6: MAVLink 1 COMMAND_LONG REQUEST_MESSAGE(AUTOPILOT_VERSION), parsed by the dialect.
    let Inbound::Message(MavMessage::COMMAND_LONG(req)) = &ok(5).message else {
        panic!("{:?}", ok(5).message)
    };
    assert_eq!(req.command, MavCmd::MAV_CMD_REQUEST_MESSAGE);
    assert_eq!(req.param1, 148.0);
    assert!(req.param2.is_nan() && req.param7.is_nan());
    assert_eq!(seq_ver(5), (1, MavlinkVersion::V1));
    // 7: PARAM_REQUEST_READ by name.
    let Inbound::Message(MavMessage::PARAM_REQUEST_READ(p)) = &ok(6).message else {
        panic!("{:?}", ok(6).message)
    };
    assert_eq!(p.param_id.to_str().unwrap(), "ALT_TARGET_M");
    assert_eq!(p.param_index, -1);
    // 8: signed heartbeat, accepted unverified.
    assert!(is_gcs_heartbeat(&items[7]));
    assert!(ok(7).signed);
    assert_eq!(ok(7).bytes.len(), 10 + 9 + 2 + 13);
    // 9-13: each damaged frame is its own error between good heartbeats.
    assert!(
        matches!(items[8], Err(CodecError::BadCrc { id: 0, .. })),
        "{:?}",
        items[8]
    );
    assert!(is_gcs_heartbeat(&items[9]));
    assert_eq!(items[10], Err(CodecError::UnknownMessage { id: 42424 }));
    assert!(is_gcs_heartbeat(&items[11]));
    assert!(
        matches!(items[12], Err(CodecError::Truncated { available: 8, .. })),
        "{:?}",
        items[12]
    );
}

/// What the vehicle sends, in the order the Python test expects.
fn rust_frames() -> Vec<Vec<u8>> {
    let me = Identity::DEFAULT;
    let heartbeat = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_FREE_BALLOON,
        autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let unsupported = RawCommandAck {
        command: UNKNOWN_COMMAND,
        result: MavResult::MAV_RESULT_UNSUPPORTED,
        progress: 0,
        result_param2: 0,
        target_system: 255,
        target_component: 190,
    };
    let accepted = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
        result: MavResult::MAV_RESULT_ACCEPTED,
        target_system: 255,
        target_component: 190,
        ..Default::default()
    });
    let param = MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
        param_value: 20_000.0,
        param_count: 1,
        param_index: 0,
        param_id: "ALT_TARGET_M".into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    });
    let timesync = MavMessage::TIMESYNC(TIMESYNC_DATA {
        tc1: 0,
        ts1: 123_456_789,
        target_system: 0,
        target_component: 0,
    });
    vec![
        codec::encode(me, 0, &heartbeat),
        codec::encode_command_ack(me, 1, &unsupported),
        codec::encode(me, 2, &accepted),
        codec::encode(me, 3, &param),
        codec::encode(me, 4, &timesync),
    ]
}

fn rust_tlog(frames: &[Vec<u8>]) -> Vec<u8> {
    let mut w = TlogWriter::new(Vec::new());
    for (i, f) in frames.iter().enumerate() {
        let t = UNIX_EPOCH + Duration::from_micros(TLOG_T0_US + i as u64 * TLOG_STEP_US);
        w.write_frame(t, f).unwrap();
    }
    w.into_inner().unwrap()
}

/// Compares `bytes` with the committed golden file, or rewrites it when asked to.
fn golden(name: &str, bytes: &[u8]) {
    let path = fixture(name);
    if std::env::var_os("BALLOON_UPDATE_FIXTURES").is_some() {
        std::fs::write(&path, bytes).unwrap();
        return;
    }
    let committed = std::fs::read(&path)
        .unwrap_or_else(|e| panic!("{}: {e}; set BALLOON_UPDATE_FIXTURES=1", path.display()));
    assert!(
        committed == bytes,
        "{} differs from what the encoder writes now; if intended, regenerate with \
         BALLOON_UPDATE_FIXTURES=1 and rerun the Python interop tests",
        path.display()
    );
}

#[test]
fn rust_encoded_frames_match_the_golden_file() {
    let frames = rust_frames();
    golden("mav_rust_encoded.bin", &frames.concat());
    // And our own decoder reads them back (except the raw ack: the dialect cannot represent
    // COMMAND_ACK with command 31999, which is the point of RawCommandAck).
    let items: Vec<_> = codec::frames(&frames.concat()).collect();
    assert_eq!(items.len(), 5);
    assert!(matches!(
        items[1],
        Err(CodecError::Malformed { id: 77, .. })
    ));
    for i in [0, 2, 3, 4] {
        let f = items[i].as_ref().unwrap();
        assert_eq!(f.header, Identity::DEFAULT.header(i as u8));
        assert_eq!(f.version, MavlinkVersion::V2);
    }
}

#[test]
fn rust_tlog_matches_the_golden_file() {
    let frames = rust_frames();
    let bytes = rust_tlog(&frames);
    golden("mav_rust_tlog.bin", &bytes);
    let records: Vec<_> = tlog::records(&bytes).collect::<Result<_, _>>().unwrap();
    assert_eq!(records.len(), frames.len());
    for (i, (r, f)) in records.iter().zip(&frames).enumerate() {
        assert_eq!(r.frame, &f[..]);
        assert_eq!(r.timestamp_us, TLOG_T0_US + i as u64 * TLOG_STEP_US);
    }
}
