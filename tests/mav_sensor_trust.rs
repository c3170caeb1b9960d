//! Sensor data that cannot derail the flight, over the real HIL link of a running vehicle
//! with a stand-in simulator: a frame with a time far in the future is refused (answered,
//! not adopted), reported once to the ground station, and the flight log goes on; a new
//! simulator whose clock restarts at 0 is flown at once and the log follows its clock.
//!
//! Regressions: one HIL_SENSOR with `time_usec` = now + 10^12 us froze the vehicle and its
//! flight log for the rest of the flight, without a word; a restarted simulator was ignored
//! for as long as the previous one had run.

mod common;

use std::time::Duration;

use balloon_autopilot::mav::dialect::*;
use common::{Running, link_to, open_vehicle, sim_step, wait_for};

/// Flight-log times (first column) of `path`.
fn logged_times_s(path: &std::path::Path) -> Vec<f64> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect()
}

#[tokio::test]
async fn a_far_future_frame_is_refused_reported_and_the_log_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("flight.csv");
    let (v, gcs_addr, sim_addr) = open_vehicle(Duration::from_secs(2), Some(log.clone())).await;
    let running = Running::start(v);
    let gcs = link_to(gcs_addr, 255, 190).await;
    let sim = link_to(sim_addr, 1, 51).await;
    // The ground station says hello so that it is a peer of the udpin link.
    gcs.broadcast(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
        .await
        .unwrap();

    for k in 10..=30 {
        sim_step(&sim, k * 100_000).await; // 1.0 .. 3.0 s
    }
    // One bogus frame: still answered (the simulator waits for it), never adopted.
    sim_step(&sim, 3_000_000 + 1_000_000_000_000).await;
    let text = wait_for(&gcs, |m| match m {
        MavMessage::STATUSTEXT(d) => {
            let t = d
                .text
                .to_str()
                .unwrap_or("")
                .trim_end_matches('\0')
                .to_string();
            t.contains("time jumped ahead").then_some(t)
        }
        _ => None,
    })
    .await;
    assert!(!text.is_empty());
    for k in 31..=52 {
        sim_step(&sim, k * 100_000).await; // 3.1 .. 5.2 s
    }
    running.stop().await.unwrap();
    // One row per second of flight time, before and after the bogus frame.
    assert_eq!(logged_times_s(&log), [1.0, 2.0, 3.0, 4.0, 5.0]);
}

#[tokio::test]
async fn a_restarted_simulator_clock_is_a_new_session_and_the_log_follows_it() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("flight.csv");
    let (v, _gcs, sim_addr) = open_vehicle(Duration::from_secs(2), Some(log.clone())).await;
    let running = Running::start(v);
    let sim = link_to(sim_addr, 1, 51).await;
    for k in 0..=50 {
        sim_step(&sim, 1_000_000 + k * 100_000).await; // 1.0 .. 6.0 s
    }
    // A new simulator: its clock starts at 0 again.
    let new_sim = link_to(sim_addr, 1, 51).await;
    for k in 0..=25 {
        sim_step(&new_sim, k * 100_000).await; // 0.0 .. 2.5 s
    }
    running.stop().await.unwrap();
    let times = logged_times_s(&log);
    let restart = times
        .windows(2)
        .position(|w| w[1] < w[0])
        .expect("the log follows the new clock");
    assert_eq!(&times[..=restart], [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    // The new session is adopted within a few samples of its start (not after 6 s) and
    // logs a row per new second from there.
    let after = &times[restart + 1..];
    assert!(after[0] <= 0.5, "{times:?}");
    assert_eq!(after.last(), Some(&2.0), "{times:?}");
}
