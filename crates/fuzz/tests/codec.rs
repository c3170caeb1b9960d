//! Fuzz target: the vehicle's MAVLink frame scanner (`balloon_autopilot::mav::codec::frames`),
//! datagram in, frames and rejections out.
//!
//! Invariants checked on every input:
//! - it never panics and ends;
//! - every byte is accounted for: the frames appear in the datagram in order, without
//!   overlapping, and each run of bytes between them (and before the first, after the last)
//!   yields exactly one rejection, no more, no fewer; a `NoFrame` rejection counts exactly
//!   the bytes of its run, which hold no frame marker;
//! - a frame's bytes alone decode to the same frame again.
//!
//! Seeds: the captured fixtures (`tests/fixtures/*.bin`, pymavlink's and ours) and one frame
//! of every message of the dialect as our encoder writes it (default field values).

use balloon_autopilot::mav::codec::{self, CodecError, Frame, Identity, STX_V1, STX_V2};
use balloon_autopilot::mav::dialect::MavMessage;
use balloon_fuzz::{Campaign, mix};
use mavlink::Message;

/// Inputs per CI run (the scanner is the cheapest target and the most exposed one).
const ITERATIONS: u64 = 400_000;

fn seeds() -> Vec<Vec<u8>> {
    let mut seeds = balloon_fuzz::seed_files("tests/fixtures", &[".bin"]);
    let identity = Identity::new(1, 1).expect("1/1 is a valid identity");
    let mut all = Vec::new();
    for id in 0..=u16::MAX {
        if let Some(msg) = MavMessage::default_message_from_id(u32::from(id)) {
            let frame = codec::encode(identity, id as u8, &msg);
            all.extend_from_slice(&frame);
            seeds.push(frame);
        }
    }
    // Every message back to back, in datagram-sized pieces.
    seeds.extend(all.chunks(1400).map(<[u8]>::to_vec));
    seeds
}

fn check(datagram: &[u8]) -> u64 {
    let mut sig = 0u64;
    // Where the next frame may start, and how many rejections came since the last frame.
    let mut cursor = 0usize;
    let mut rejections = 0usize;
    let mut no_frame_bytes: Option<usize> = None;
    let gap_check = |cursor: usize, end: usize, rejections: usize, nf: Option<usize>| {
        let gap = end - cursor;
        assert_eq!(
            rejections,
            usize::from(gap > 0),
            "a run of {gap} rejected bytes at {cursor} yielded {rejections} rejections"
        );
        if let Some(n) = nf {
            assert_eq!(n, gap, "NoFrame counts {n} bytes of a {gap}-byte run");
            assert!(
                !datagram[cursor..end]
                    .iter()
                    .any(|&b| b == STX_V1 || b == STX_V2),
                "NoFrame over a run with a frame marker"
            );
        }
    };
    let mut items = 0usize;
    for item in codec::frames(datagram) {
        items += 1;
        assert!(items <= datagram.len() + 1, "the scanner does not end");
        match item {
            Ok(frame) => {
                let len = frame.bytes.len();
                let at = find(&datagram[cursor..], &frame.bytes)
                    .map(|p| cursor + p)
                    .expect("a frame's bytes are in the datagram after the previous frame");
                gap_check(cursor, at, rejections, no_frame_bytes);
                check_frame_alone(&frame);
                cursor = at + len;
                rejections = 0;
                no_frame_bytes = None;
                sig = mix(sig, u64::from(frame.message.message_id()) << 8 | 1);
            }
            Err(e) => {
                rejections += 1;
                if let CodecError::NoFrame { bytes } = e {
                    no_frame_bytes = Some(bytes);
                }
                sig = mix(sig, error_kind(&e));
            }
        }
    }
    gap_check(cursor, datagram.len(), rejections, no_frame_bytes);
    sig
}

fn check_frame_alone(frame: &Frame) {
    let again: Vec<_> = codec::frames(&frame.bytes).collect();
    assert_eq!(again.len(), 1, "a frame's bytes alone: {again:?}");
    // Compared as Debug text: NaN parameters are common and legal.
    let again = again[0].as_ref().map(|f| format!("{f:?}"));
    assert_eq!(again, Ok(format!("{frame:?}")), "a frame's bytes alone");
}

fn error_kind(e: &CodecError) -> u64 {
    match e {
        CodecError::NoFrame { .. } => 2,
        CodecError::Truncated { .. } => 3,
        CodecError::UnsupportedFlags { flags } => 4 | u64::from(*flags) << 8,
        CodecError::UnknownMessage { .. } => 5,
        CodecError::BadCrc { id, .. } => 6 | u64::from(*id) << 8,
        CodecError::Malformed { id, .. } => 7 | u64::from(*id) << 8,
    }
}

fn find(haystack: &[u8], needle: &[u8]) -> Option<usize> {
    haystack.windows(needle.len()).position(|w| w == needle)
}

#[test]
fn fuzz_codec_frames() {
    let report = Campaign::new("codec", ITERATIONS)
        .seeds(seeds())
        .max_len(2048)
        .run(check);
    assert!(report.inputs >= ITERATIONS.min(balloon_fuzz::iterations(ITERATIONS)));
}
