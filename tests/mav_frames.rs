//! Altitude frames of commands over real UDP: one conversion for commands and mission items
//! (`balloon_flight::mission::frame`), and frames the vehicle cannot honour are refused with
//! `MAV_RESULT_DENIED` and a STATUSTEXT naming the frame, the target unchanged.
//!
//! Regression: the vehicle read `GLOBAL_TERRAIN_ALT_INT` (11) as relative to home but
//! `GLOBAL_TERRAIN_ALT` (10) as AMSL, and `LOCAL_NED`'s down-positive z as an AMSL altitude:
//! all three were ACCEPTED and flown.

mod common;

use std::time::Duration;

use balloon_autopilot::mav::dialect::*;
use common::{link_to, wait_for};

/// `DO_CHANGE_ALTITUDE`'s frame is its param2; `DO_REPOSITION` by `COMMAND_INT` carries it in
/// the message.
fn reposition(frame: MavFrame, altitude_m: f32) -> MavMessage {
    MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        param1: -1.0,
        param4: f32::NAN,
        x: 400_000_000,
        y: 1_160_000_000,
        z: altitude_m,
        command: MavCmd::MAV_CMD_DO_REPOSITION,
        target_system: 1,
        target_component: 1,
        frame,
        ..Default::default()
    })
}

fn change_altitude(frame: u8, altitude_m: f32) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: altitude_m,
        param2: f32::from(frame),
        command: MavCmd::MAV_CMD_DO_CHANGE_ALTITUDE,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

/// The ack of `command`, and the STATUSTEXTs that came before it.
async fn send(
    gcs: &balloon_autopilot::mav::MavLink,
    msg: &MavMessage,
    command: MavCmd,
) -> (MavResult, Vec<String>) {
    gcs.broadcast(msg).await.unwrap();
    let mut texts = Vec::new();
    let result = wait_for(gcs, |m| match m {
        MavMessage::STATUSTEXT(d) => {
            texts.push(
                d.text
                    .to_str()
                    .unwrap_or("")
                    .trim_end_matches('\0')
                    .to_string(),
            );
            None
        }
        MavMessage::COMMAND_ACK(a) if a.command == command => Some(a.result),
        _ => None,
    })
    .await;
    (result, texts)
}

// Frame 11 (GLOBAL_TERRAIN_ALT_INT) is deprecated in the dialect but ground stations still
// send it; the vehicle must refuse it like 10.
#[allow(deprecated)]
#[tokio::test]
async fn terrain_and_local_frames_are_denied_and_said_global_ones_flown() {
    let (gcs_addr, _sim) = common::vehicle(Duration::from_secs(2)).await;
    let gcs = link_to(gcs_addr, 255, 190).await;

    for frame in [
        MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
        MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT,
        MavFrame::MAV_FRAME_LOCAL_NED,
    ] {
        let (result, texts) = send(
            &gcs,
            &reposition(frame, 1000.0),
            MavCmd::MAV_CMD_DO_REPOSITION,
        )
        .await;
        assert_eq!(result, MavResult::MAV_RESULT_DENIED, "{frame:?}");
        let number = (frame as u32).to_string();
        assert!(
            texts
                .iter()
                .any(|t| t.contains(&number) && t.contains("MAV_FRAME")),
            "{frame:?}: {texts:?}"
        );
    }
    for frame in [10u8, 11, 1] {
        let (result, _) = send(
            &gcs,
            &change_altitude(frame, 1000.0),
            MavCmd::MAV_CMD_DO_CHANGE_ALTITUDE,
        )
        .await;
        assert_eq!(result, MavResult::MAV_RESULT_DENIED, "param2 frame {frame}");
    }
    // The frames it honours are accepted.
    let (result, _) = send(
        &gcs,
        &reposition(MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT, 1000.0),
        MavCmd::MAV_CMD_DO_REPOSITION,
    )
    .await;
    assert_eq!(result, MavResult::MAV_RESULT_ACCEPTED);
    let (result, _) = send(
        &gcs,
        &change_altitude(0, 1000.0),
        MavCmd::MAV_CMD_DO_CHANGE_ALTITUDE,
    )
    .await;
    assert_eq!(result, MavResult::MAV_RESULT_ACCEPTED);
}
