//! Fuzz target: the mission protocol state machine
//! (`balloon_autopilot::mav::mission_protocol::MissionProtocol`) fed random request sequences
//! from three partners, with random time steps and timeouts, on a real `Autopilot`.
//!
//! Each input is a program: one opcode byte per step, then its fields ([`ByteReader`]: past
//! the end every field is 0). Structure-aware steps send the item an upload expects next, so
//! that complete uploads (valid and invalid) are frequent, not a lucky accident.
//!
//! Invariants checked after every step:
//! - it never panics;
//! - the vehicle's mission changes only on a completed upload (the host's `replace_mission`
//!   succeeds, in answer to an item) or a clear (`MISSION_CLEAR_ALL`, or `MISSION_COUNT` 0),
//!   and then becomes exactly the uploaded items (or none), and the step says
//!   `MissionChanged` so the vehicle persists it; timeouts and set-current never change it;
//! - every reply of `handle` goes to the partner that asked.

use balloon_autopilot::mav::mission_protocol::{
    MissionHost, MissionProtocol, Output, Peer, Request, Target,
};
use balloon_flight::autopilot::{Autopilot, Settings};
use balloon_flight::mission::MissionError;
use balloon_flight::mission::item::{MissionItem, cmd, frame};
use balloon_flight::vehicle::VehicleParams;
use balloon_fuzz::{ByteReader, ByteWriter, Campaign, mix};
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

/// Steps that changed the mission (uploads and clears), to show the invariant was exercised.
static CHANGES: AtomicU64 = AtomicU64::new(0);
/// Steps in all.
static STEPS: AtomicU64 = AtomicU64::new(0);

/// Programs per CI run (each up to [`MAX_STEPS`] requests).
const ITERATIONS: u64 = 200_000;
const MAX_STEPS: usize = 200;
const OPCODES: u8 = 14;

/// The autopilot, with a record of what the protocol did to its mission.
struct Host {
    ap: Autopilot,
    /// The items of the last successful `replace_mission` in this step.
    replaced: Option<Vec<MissionItem>>,
    cleared: bool,
}

impl MissionHost for Host {
    fn mission_items(&self) -> &[MissionItem] {
        self.ap.mission_items()
    }
    fn mission_current(&self) -> u16 {
        self.ap.mission_current()
    }
    fn check_item(
        &self,
        index: usize,
        item: &MissionItem,
        count: usize,
    ) -> Result<(), MissionError> {
        MissionHost::check_item(&self.ap, index, item, count)
    }
    fn replace_mission(&mut self, items: Vec<MissionItem>) -> Result<(), MissionError> {
        let result = self.ap.replace_mission(items.clone());
        if result.is_ok() {
            self.replaced = Some(items);
        }
        result
    }
    fn clear_mission(&mut self) {
        self.cleared = true;
        self.ap.clear_mission();
    }
    fn set_mission_current(&mut self, seq: u16) -> Result<(), String> {
        MissionHost::set_mission_current(&mut self.ap, seq)
    }
}

/// Items compared bit for bit (NaN parameters are common and legal).
fn same(a: &[MissionItem], b: &[MissionItem]) -> bool {
    let bits = |i: &MissionItem| {
        (
            i.seq,
            i.frame,
            i.command,
            i.current,
            i.autocontinue,
            [i.param1, i.param2, i.param3, i.param4, i.z].map(f32::to_bits),
            i.x,
            i.y,
        )
    };
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| bits(x) == bits(y))
}

fn peer(r: &mut ByteReader) -> Peer<u8> {
    match r.u8() % 4 {
        0 | 1 => Peer {
            system_id: 255,
            component_id: 190,
            route: 0,
        },
        2 => Peer {
            system_id: 255,
            component_id: 190,
            route: 1,
        },
        _ => Peer {
            system_id: 254,
            component_id: 1,
            route: 2,
        },
    }
}

fn target(r: &mut ByteReader) -> Target {
    match r.u8() % 8 {
        0 => Target {
            system_id: r.u8(),
            component_id: r.u8(),
        },
        1 => Target {
            system_id: 0,
            component_id: 0,
        },
        _ => Target {
            system_id: 1,
            component_id: 1,
        },
    }
}

fn mission_type(r: &mut ByteReader) -> u8 {
    match r.u8() % 8 {
        0 => 1,
        1 => 2,
        2 => 255,
        3 => r.u8(),
        _ => 0,
    }
}

/// A plausible balloon item numbered `seq`: takeoff, loiters, altitude changes, delays.
fn plausible_item(seq: u16, r: &mut ByteReader) -> MissionItem {
    let kind = r.u8();
    let z = 5_000.0 + f32::from(r.u8()) * 60.0;
    let (command, fr) = match kind % 6 {
        0 => (cmd::NAV_TAKEOFF, frame::GLOBAL_INT),
        1 => (cmd::NAV_LOITER_TIME, frame::GLOBAL_RELATIVE_ALT_INT),
        2 => (cmd::NAV_WAYPOINT, frame::GLOBAL_INT),
        3 => (cmd::DO_CHANGE_ALTITUDE, frame::GLOBAL),
        4 => (cmd::NAV_DELAY, frame::MISSION),
        _ => (cmd::DO_JUMP, frame::MISSION),
    };
    MissionItem {
        seq,
        frame: fr,
        command,
        current: false,
        autocontinue: true,
        param1: f32::from(r.u8()) * 10.0,
        param2: if command == cmd::DO_JUMP {
            f32::from(r.u8() % 4)
        } else {
            0.0
        },
        param3: 0.0,
        param4: f32::NAN,
        x: 473_977_418,
        y: 85_455_939,
        z,
    }
}

/// Any item: every field from the input.
fn raw_item(r: &mut ByteReader) -> MissionItem {
    MissionItem {
        seq: r.u16(),
        frame: r.u8(),
        command: r.u16(),
        current: r.u8() & 1 == 1,
        autocontinue: r.u8() & 1 == 1,
        param1: r.f32(),
        param2: r.f32(),
        param3: r.f32(),
        param4: r.f32(),
        x: r.i32(),
        y: r.i32(),
        z: r.f32(),
    }
}

fn run(input: &[u8]) -> u64 {
    let mut r = ByteReader::new(input);
    let mut proto: MissionProtocol<u8> = MissionProtocol::new(1, 1);
    let mut host = Host {
        ap: Autopilot::new(VehicleParams::default(), Settings::default()),
        replaced: None,
        cleared: false,
    };
    let mut now_s = 1_000.0;
    // The harness's guess of the item an upload expects next.
    let mut next_seq: u16 = 0;
    let mut sig = 0u64;
    for _ in 0..MAX_STEPS {
        if r.is_empty() {
            break;
        }
        let op = r.u8() % OPCODES;
        now_s += f64::from(r.u8()) * 0.005;
        let before = host.ap.mission_items().to_vec();
        host.replaced = None;
        host.cleared = false;
        let mut may_change = false;
        let from = peer(&mut r);
        let out: Vec<Output<u8>> = match op {
            0..=10 => {
                let to = target(&mut r);
                let request = match op {
                    0 => {
                        next_seq = 0;
                        let count = match r.u8() % 4 {
                            0 => r.u16(),
                            1 => 0,
                            _ => u16::from(r.u8() % 8) + 1,
                        };
                        Request::Count {
                            count,
                            mission_type: mission_type(&mut r),
                        }
                    }
                    1..=3 => {
                        let item = plausible_item(next_seq, &mut r);
                        next_seq = next_seq.wrapping_add(1);
                        Request::Item {
                            item,
                            mission_type: 0,
                        }
                    }
                    4 => Request::Item {
                        item: raw_item(&mut r),
                        mission_type: mission_type(&mut r),
                    },
                    5 => Request::RequestList {
                        mission_type: mission_type(&mut r),
                    },
                    6 => Request::RequestItem {
                        seq: u16::from(r.u8() % 12),
                        mission_type: mission_type(&mut r),
                    },
                    7 => Request::Ack {
                        result: r.u8() % 16,
                        mission_type: mission_type(&mut r),
                    },
                    8 => Request::ClearAll {
                        mission_type: mission_type(&mut r),
                    },
                    9 => Request::SetCurrent {
                        seq: u16::from(r.u8() % 12),
                    },
                    _ => Request::Partial {
                        mission_type: mission_type(&mut r),
                    },
                };
                may_change = matches!(
                    request,
                    Request::Item { .. } | Request::ClearAll { .. } | Request::Count { .. }
                );
                let out = proto.handle(now_s, from.clone(), to, request, &mut host);
                for o in &out {
                    if let Output::Reply { to, .. } = o {
                        assert_eq!(*to, from, "a reply to someone else than the asker");
                    }
                }
                out
            }
            11 => proto.tick(now_s),
            12 => {
                now_s += f64::from(r.u8()) * 0.1;
                proto.tick(now_s)
            }
            _ => {
                let from = peer(&mut r);
                let seq = match r.u8() % 4 {
                    0 => r.f32(),
                    1 => -1.0,
                    _ => f32::from(r.u8() % 10),
                };
                let (_, out) = proto.set_current_command(&from, seq, 0.0, &mut host);
                out
            }
        };
        let after = host.ap.mission_items();
        let changed = !same(&before, after);
        STEPS.fetch_add(1, Relaxed);
        if changed {
            CHANGES.fetch_add(1, Relaxed);
            assert!(
                may_change,
                "opcode {op} changed the mission ({} -> {} items)",
                before.len(),
                after.len()
            );
            match (&host.replaced, host.cleared) {
                (Some(items), _) if same(items, after) => {}
                (_, true) if after.is_empty() => {}
                _ => panic!(
                    "the mission changed without a completed upload or a clear \
                     ({} -> {} items)",
                    before.len(),
                    after.len()
                ),
            }
            assert!(
                out.iter().any(|o| matches!(o, Output::MissionChanged)),
                "the mission changed and the step does not say so"
            );
        }
        sig = mix(
            sig,
            u64::from(op) << 32 | out.len() as u64 | u64::from(changed) << 16,
        );
    }
    mix(sig, host.ap.mission_items().len() as u64)
}

/// Programs that upload a whole mission, with and without noise.
fn seeds() -> Vec<Vec<u8>> {
    let mut seeds = Vec::new();
    for n in [1u8, 2, 3, 5, 7] {
        let mut w = ByteWriter::default();
        // MISSION_COUNT n from partner 0 to us, mission type 0.
        w.u8(0).u8(1).u8(0).u8(2).u8(2).u8(n - 1).u8(4);
        for i in 0..n {
            // An item (takeoff first, then loiters), 10 ms apart.
            w.u8(1)
                .u8(2)
                .u8(0)
                .u8(2)
                .u8(if i == 0 { 0 } else { 1 })
                .u8(100)
                .u8(6);
        }
        // Download it: request list, items, ack.
        w.u8(5).u8(1).u8(0).u8(2).u8(4);
        for i in 0..n {
            w.u8(6).u8(1).u8(0).u8(2).u8(i).u8(4);
        }
        w.u8(7).u8(1).u8(0).u8(2).u8(0).u8(4);
        // Set current, tick, clear.
        w.u8(9).u8(1).u8(0).u8(2).u8(0);
        w.u8(12).u8(100).u8(0).u8(200);
        w.u8(8).u8(1).u8(0).u8(2).u8(4);
        seeds.push(w.bytes);
    }
    seeds.push(vec![0u8; 64]);
    seeds.push((0..=255u8).collect());
    seeds
}

#[test]
fn fuzz_mission_protocol() {
    Campaign::new("mission_protocol", ITERATIONS)
        .seeds(seeds())
        .max_len(1024)
        .run(run);
    println!(
        "fuzz target mission_protocol: {} requests, {} changed the mission",
        STEPS.load(Relaxed),
        CHANGES.load(Relaxed)
    );
}
