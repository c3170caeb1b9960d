//! The command protocol (`COMMAND_LONG` / `COMMAND_INT`, <https://mavlink.io/en/services/command.html>)
//! as a pure function: a command in, its `MAV_RESULT` and effects out. No sockets, no core:
//! [`decide`] reads only the command and a [`State`] snapshot; what needs the flight core is
//! handed back as a [`CoreRequest`] for the caller to apply, and [`settle`] turns the core's
//! answer into the result. Effects are values ([`Effect`]) the event loop carries out before it
//! sends the `COMMAND_ACK`. Handlers are idempotent: MAVSDK resends a command without
//! incrementing `confirmation`.
//!
//! | command | params | result |
//! |---|---|---|
//! | `COMPONENT_ARM_DISARM` | p1 >= 0.5 arm, else disarm; p2 [`FORCE_DISARM_MAGIC`] forces the disarm | core |
//! | `NAV_TAKEOFF` | p7 altitude (NaN: home + `MIS_TAKEOFF_ALT`) | core |
//! | `DO_CHANGE_ALTITUDE` | p1 altitude, p2 its frame | core |
//! | `DO_REPOSITION` | p7 altitude (NaN: nothing to do, ACCEPTED); horizontal ignored, said in a STATUSTEXT | core |
//! | `DO_SET_MODE` | p2/p3 PX4 mode ([`super::modes`]) | DENIED for a mode the vehicle lacks, else core |
//! | `DO_SET_STANDARD_MODE` | p1 standard mode | FAILED for one the vehicle lacks, else core |
//! | `MISSION_START` | | core |
//! | `DO_SET_MISSION_CURRENT` | p1 item, p2 reset | the mission protocol's |
//! | `USER_1` | p1 blower flow kg/s (MANUAL only) | core |
//! | `DO_FLIGHTTERMINATION` | p1 > 0.5 terminates: the pod is cut away ([`Autopilot::terminate`]; again when terminated: ACCEPTED, nothing changes) | ACCEPTED; p1 <= 0.5 or NaN: FAILED, nothing happens (the spec's answer; it is how a ground station probes for support) |
//! | `REQUEST_MESSAGE` | p1 message id (p2 mode index for `AVAILABLE_MODES`) | TEMPORARILY_REJECTED with nothing to report yet, UNSUPPORTED for a message the vehicle does not produce |
//! | `REQUEST_AUTOPILOT_CAPABILITIES`, `GET_HOME_POSITION` | | ACCEPTED and the message |
//! | `SET_MESSAGE_INTERVAL` | p1 message id, p2 interval us (-1 off, 0 default) | DENIED for a non-finite interval, UNSUPPORTED for a message the vehicle does not produce |
//! | `GET_MESSAGE_INTERVAL` | p1 message id | ACCEPTED and `MESSAGE_INTERVAL` from the requester's schedule; DENIED for an id outside 0..65535 |
//! | `REQUEST_PROTOCOL_VERSION` (deprecated) | | ACCEPTED and `PROTOCOL_VERSION` |
//! | `CONTROL_HIGH_LATENCY` | p1 1 on / 0 off | ACCEPTED (HIGH_LATENCY2 on the `high-latency` links starts / stops); DENIED for another p1; UNSUPPORTED without such a link |
//! | anything else, including ids the dialect lacks | | UNSUPPORTED |
//!
//! "core" means: the flight core decides; a refusal is `MAV_RESULT_DENIED` and a STATUSTEXT
//! "command N denied: reason" (the reason gives the allowed range), the previous state stays.
//!
//! Altitude frames: every command altitude goes through
//! [`balloon_flight::mission::frame::to_amsl_m`], the one conversion (AMSL and relative-to-home
//! frames; terrain and local frames refused). `COMMAND_INT` altitudes are in its `frame`;
//! `COMMAND_LONG` has no frame field and its altitudes are AMSL ([`COMMAND_LONG_FRAME`]);
//! `DO_CHANGE_ALTITUDE` carries its frame in p2 in both messages. A refused frame is
//! `MAV_RESULT_DENIED` with a STATUSTEXT naming it. `SET_POSITION_TARGET_GLOBAL_INT` (no ack)
//! goes through [`position_target`]: a refused frame or altitude is said in a STATUSTEXT and the
//! target stays.

use std::fmt::Display;

use num_traits::FromPrimitive;

use super::codec::Identity;
use super::dialect::*;
use super::modes;
use super::statustext::StatusSeverity;
use super::streams::{self, Availability};
use balloon_flight::autopilot::{Autopilot, FlightMode, Refusal, TerminationCause};
use balloon_flight::mission::frame::to_amsl_m;
use balloon_flight::mission::item::frame;
use mavlink::MessageData;

/// `COMPONENT_ARM_DISARM` param2 that forces the disarm even in flight (the blower stops): the
/// magic number of ArduPilot and PX4, which the MAVLink spec adopted ("21196: force
/// arming/disarming"); the dialect has no constant for it.
pub const FORCE_DISARM_MAGIC: f32 = 21196.0;

/// The frame of a `COMMAND_LONG` altitude. The message has no frame field; its altitudes are
/// AMSL (the product's rule for a command without a frame, and PX4's reading of NAV_TAKEOFF's
/// param7).
pub const COMMAND_LONG_FRAME: u8 = frame::GLOBAL;

/// What a command reads besides its own fields.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// Home (the launch point), m AMSL.
    pub home_altitude_m: f64,
    /// `MIS_TAKEOFF_ALT`, m above home ([`super::params::takeoff_altitude_above_home_m`]).
    pub takeoff_altitude_above_home_m: f64,
    /// A sensor set has arrived (some messages have nothing to report before).
    pub have_sensor_data: bool,
    /// A ground link is marked `high-latency` (MAV_CMD_CONTROL_HIGH_LATENCY has one to act on).
    pub has_high_latency_link: bool,
}

/// An effect for the event loop, in order, before the ack.
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// Send this to the requester only.
    Reply(Requested),
    /// Change the interval of a message on the requester's link (`None`: off).
    SetMessageInterval {
        message_id: u32,
        interval_s: Option<f64>,
    },
    /// Send the requester `MESSAGE_INTERVAL` for this message, from its own schedule
    /// ([`streams::message_interval`]).
    ReportInterval { message_id: u32 },
    /// Start (`true`) or stop HIGH_LATENCY2 on the high-latency links.
    SetHighLatency(bool),
    /// Tell the operator (STATUSTEXT to every ground station).
    Notice {
        severity: StatusSeverity,
        text: String,
    },
}

/// A message a command asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Requested {
    /// The messages [`streams::Telemetry::messages`] builds for this id.
    Message(u32),
    /// `AVAILABLE_MODES` for this position of [`modes::MODES`].
    AvailableMode(usize),
}

/// What a command asks of the flight core. All altitudes m AMSL.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CoreRequest {
    Arm,
    Disarm,
    /// Disarm even in flight (never refused).
    ForceDisarm,
    Takeoff {
        altitude_m: f64,
    },
    SetTargetAltitude {
        altitude_m: f64,
    },
    SetMode(FlightMode),
    StartMission,
    ManualBlower {
        flow_kgs: f64,
    },
    /// Flight termination by the operator (never refused; idempotent).
    Terminate,
}

impl CoreRequest {
    /// Asks the core; its refusal, if any.
    pub fn apply(self, ap: &mut Autopilot) -> Result<(), Refusal> {
        match self {
            Self::Arm => ap.arm(true),
            Self::Disarm => ap.arm(false),
            Self::ForceDisarm => {
                ap.force_disarm();
                Ok(())
            }
            Self::Takeoff { altitude_m } => ap.takeoff(altitude_m),
            Self::SetTargetAltitude { altitude_m } => ap.set_target_altitude(altitude_m),
            Self::SetMode(mode) => ap.set_mode(mode),
            Self::StartMission => ap.start_mission(),
            Self::ManualBlower { flow_kgs } => ap.manual_blower(flow_kgs),
            Self::Terminate => {
                ap.terminate(TerminationCause::Command);
                Ok(())
            }
        }
    }
}

/// What [`decide`] says.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// The answer is known.
    Done {
        result: MavResult,
        effects: Vec<Effect>,
    },
    /// The core decides: apply `request`, then [`settle`] its answer (`on_accept` are the
    /// effects if it accepts).
    Core {
        request: CoreRequest,
        on_accept: Vec<Effect>,
    },
    /// `DO_SET_MISSION_CURRENT`: the mission protocol decides
    /// ([`super::mission_protocol::MissionProtocol::set_current_command`]).
    SetMissionCurrent { seq_param: f32, reset_param: f32 },
}

fn done(result: MavResult, effects: Vec<Effect>) -> Decision {
    Decision::Done { result, effects }
}

fn core(request: CoreRequest) -> Decision {
    Decision::Core {
        request,
        on_accept: Vec::new(),
    }
}

/// The refusal of `command` for `reason`: DENIED and the STATUSTEXT saying why.
fn deny(command: u16, reason: impl Display) -> Decision {
    done(MavResult::MAV_RESULT_DENIED, vec![denial(command, reason)])
}

fn denial(command: u16, reason: impl Display) -> Effect {
    Effect::Notice {
        severity: StatusSeverity::Warning,
        text: format!("command {command} denied: {reason}"),
    }
}

/// `DO_CHANGE_ALTITUDE` param2 as a `MAV_FRAME` number: truncated, NaN (the "unused" of
/// MAVSDK) and negative values 0 (GLOBAL, AMSL), above 255 255.
fn frame_param(p: f32) -> u8 {
    p as u8
}

/// The message id a GET_MESSAGE_INTERVAL / REQUEST_MESSAGE(MESSAGE_INTERVAL) asks about: a
/// whole number in 0..=65535 (`MESSAGE_INTERVAL.message_id` is a u16).
fn interval_subject(p: f32) -> Option<u32> {
    (p.is_finite() && p.fract() == 0.0 && (0.0..=f32::from(u16::MAX)).contains(&p))
        .then_some(p as u32)
}

/// The altitude target of a command, or its refusal for the frame.
fn altitude_target(
    command: u16,
    altitude_m: f32,
    frame: u8,
    state: &State,
) -> Result<f64, Decision> {
    to_amsl_m(f64::from(altitude_m), frame, state.home_altitude_m).map_err(|e| deny(command, e))
}

/// Decides command `command` (a `MAV_CMD` id, known to the dialect or not) with params
/// `p` (param1..param7; COMMAND_INT's x/y as numbers, z as param7) and `frame` (COMMAND_INT's;
/// `None` for COMMAND_LONG).
pub fn decide(command: u16, p: [f32; 7], frame: Option<u8>, state: &State) -> Decision {
    let unsupported = || done(MavResult::MAV_RESULT_UNSUPPORTED, Vec::new());
    let Some(cmd) = MavCmd::from_u16(command) else {
        return unsupported();
    };
    let z_frame = frame.unwrap_or(COMMAND_LONG_FRAME);
    match cmd {
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => core(if p[0] >= 0.5 {
            CoreRequest::Arm
        } else if (p[1] - FORCE_DISARM_MAGIC).abs() < 0.5 {
            CoreRequest::ForceDisarm
        } else {
            CoreRequest::Disarm
        }),
        MavCmd::MAV_CMD_NAV_TAKEOFF => {
            let altitude = if p[6].is_nan() {
                Ok(state.takeoff_altitude_above_home_m + state.home_altitude_m)
            } else {
                altitude_target(command, p[6], z_frame, state)
            };
            match altitude {
                Ok(altitude_m) => core(CoreRequest::Takeoff { altitude_m }),
                Err(refusal) => refusal,
            }
        }
        MavCmd::MAV_CMD_DO_CHANGE_ALTITUDE => {
            match altitude_target(command, p[0], frame_param(p[1]), state) {
                Ok(altitude_m) => core(CoreRequest::SetTargetAltitude { altitude_m }),
                Err(refusal) => refusal,
            }
        }
        MavCmd::MAV_CMD_DO_REPOSITION => {
            if p[6].is_nan() {
                // No altitude given: nothing for a balloon to do.
                return done(MavResult::MAV_RESULT_ACCEPTED, Vec::new());
            }
            match altitude_target(command, p[6], z_frame, state) {
                Ok(altitude_m) => Decision::Core {
                    request: CoreRequest::SetTargetAltitude { altitude_m },
                    on_accept: vec![Effect::Notice {
                        severity: StatusSeverity::Info,
                        text: "reposition: altitude honoured, horizontal position ignored (the balloon drifts)".into(),
                    }],
                },
                Err(refusal) => refusal,
            }
        }
        MavCmd::MAV_CMD_DO_SET_MODE => match modes::from_do_set_mode(p[1], p[2]) {
            Some(mode) => core(CoreRequest::SetMode(mode)),
            None => deny(command, format!("unknown mode {} / {}", p[1], p[2])),
        },
        MavCmd::MAV_CMD_DO_SET_STANDARD_MODE => match modes::from_standard_mode(p[0]) {
            Some(mode) => core(CoreRequest::SetMode(mode)),
            // The spec's answer for a standard mode the vehicle does not have.
            None => done(MavResult::MAV_RESULT_FAILED, Vec::new()),
        },
        MavCmd::MAV_CMD_MISSION_START => core(CoreRequest::StartMission),
        // `p[0] > 0.5` is false for NaN: a NaN does not terminate.
        MavCmd::MAV_CMD_DO_FLIGHTTERMINATION if p[0] > 0.5 => core(CoreRequest::Terminate),
        MavCmd::MAV_CMD_DO_FLIGHTTERMINATION => done(MavResult::MAV_RESULT_FAILED, Vec::new()),
        MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT => Decision::SetMissionCurrent {
            seq_param: p[0],
            reset_param: p[1],
        },
        // Manual blower flow, param1 kg/s (+ inflates the ballonet).
        MavCmd::MAV_CMD_USER_1 => core(CoreRequest::ManualBlower {
            flow_kgs: f64::from(p[0]),
        }),
        MavCmd::MAV_CMD_REQUEST_MESSAGE if p[0] as u32 == AVAILABLE_MODES_DATA::ID => {
            match modes::requested_modes(p[1]) {
                Some(wanted) => done(
                    MavResult::MAV_RESULT_ACCEPTED,
                    wanted
                        .into_iter()
                        .map(|i| Effect::Reply(Requested::AvailableMode(i)))
                        .collect(),
                ),
                None => done(MavResult::MAV_RESULT_DENIED, Vec::new()),
            }
        }
        // The replacement of GET_MESSAGE_INTERVAL: p2 is the message asked about.
        MavCmd::MAV_CMD_REQUEST_MESSAGE if p[0] as u32 == MESSAGE_INTERVAL_DATA::ID => {
            match interval_subject(p[1]) {
                Some(message_id) => done(
                    MavResult::MAV_RESULT_ACCEPTED,
                    vec![Effect::ReportInterval { message_id }],
                ),
                None => done(MavResult::MAV_RESULT_DENIED, Vec::new()),
            }
        }
        MavCmd::MAV_CMD_REQUEST_MESSAGE => {
            let id = p[0] as u32;
            match streams::availability(id, state.have_sensor_data) {
                Availability::Now => done(
                    MavResult::MAV_RESULT_ACCEPTED,
                    vec![Effect::Reply(Requested::Message(id))],
                ),
                Availability::NotYet => {
                    done(MavResult::MAV_RESULT_TEMPORARILY_REJECTED, Vec::new())
                }
                Availability::Never => unsupported(),
            }
        }
        // Deprecated for REQUEST_MESSAGE, still sent: MAVSDK falls back to it, MAVProxy polls
        // GET_HOME_POSITION every 2 s.
        #[allow(deprecated)]
        MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => done(
            MavResult::MAV_RESULT_ACCEPTED,
            vec![Effect::Reply(Requested::Message(
                AUTOPILOT_VERSION_DATA::ID,
            ))],
        ),
        #[allow(deprecated)]
        MavCmd::MAV_CMD_GET_HOME_POSITION => done(
            MavResult::MAV_RESULT_ACCEPTED,
            vec![Effect::Reply(Requested::Message(HOME_POSITION_DATA::ID))],
        ),
        #[allow(deprecated)]
        MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION => done(
            MavResult::MAV_RESULT_ACCEPTED,
            vec![Effect::Reply(Requested::Message(
                #[allow(deprecated)]
                PROTOCOL_VERSION_DATA::ID,
            ))],
        ),
        // Answered for any id (the interval says whether the message exists: 0 when the
        // vehicle never builds it); the interval is the requester's, as SET_MESSAGE_INTERVAL's.
        // Deprecated for REQUEST_MESSAGE(MESSAGE_INTERVAL) and still what clients send.
        #[allow(deprecated)]
        MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL => match interval_subject(p[0]) {
            Some(message_id) => done(
                MavResult::MAV_RESULT_ACCEPTED,
                vec![Effect::ReportInterval { message_id }],
            ),
            None => done(MavResult::MAV_RESULT_DENIED, Vec::new()),
        },
        // p1 1 on, 0 off (ArduPilot's and PX4's reading); UNSUPPORTED without such a link.
        MavCmd::MAV_CMD_CONTROL_HIGH_LATENCY => {
            if !state.has_high_latency_link {
                return unsupported();
            }
            match p[0] {
                1.0 => done(
                    MavResult::MAV_RESULT_ACCEPTED,
                    vec![Effect::SetHighLatency(true)],
                ),
                0.0 => done(
                    MavResult::MAV_RESULT_ACCEPTED,
                    vec![Effect::SetHighLatency(false)],
                ),
                _ => done(MavResult::MAV_RESULT_DENIED, Vec::new()),
            }
        }
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
            let (id, us) = (p[0] as u32, p[1]);
            if !us.is_finite() {
                return done(MavResult::MAV_RESULT_DENIED, Vec::new());
            }
            // Every periodic message (some have nothing to say before the first sensor data,
            // NAMED_VALUE_FLOAT is a group) and anything else the vehicle builds.
            if !streams::produces(id) {
                return unsupported();
            }
            let interval_s = if us < 0.0 {
                None
            } else if us == 0.0 {
                streams::default_interval_s(id)
            } else {
                Some(f64::from(us) / 1e6)
            };
            done(
                MavResult::MAV_RESULT_ACCEPTED,
                vec![Effect::SetMessageInterval {
                    message_id: id,
                    interval_s,
                }],
            )
        }
        _ => unsupported(),
    }
}

/// The result of a [`Decision::Core`] once the core has answered.
pub fn settle(
    command: u16,
    answer: Result<(), Refusal>,
    on_accept: Vec<Effect>,
) -> (MavResult, Vec<Effect>) {
    match answer {
        Ok(()) => (MavResult::MAV_RESULT_ACCEPTED, on_accept),
        Err(r) => (MavResult::MAV_RESULT_DENIED, vec![denial(command, r)]),
    }
}

/// `SET_POSITION_TARGET_GLOBAL_INT` (altitude only; latitude/longitude and the type mask are
/// ignored): the core request for `alt_m` in `coordinate_frame`, or the notice refusing the
/// frame (the target stays; the message has no ack).
pub fn position_target(
    alt_m: f32,
    coordinate_frame: u8,
    state: &State,
) -> Result<CoreRequest, Effect> {
    to_amsl_m(f64::from(alt_m), coordinate_frame, state.home_altitude_m)
        .map(|altitude_m| CoreRequest::SetTargetAltitude { altitude_m })
        .map_err(position_target_refused)
}

/// The notice for a position target refused (by its frame or by the core).
pub fn position_target_refused(reason: impl Display) -> Effect {
    Effect::Notice {
        severity: StatusSeverity::Warning,
        text: format!("position target refused: {reason}"),
    }
}

/// The fields both command messages share: (command, param1..7, frame for COMMAND_INT).
/// COMMAND_INT's x/y (degE7) become params 5/6 as numbers; the balloon ignores them.
pub fn fields(m: &MavMessage) -> Option<(MavCmd, [f32; 7], Option<u8>)> {
    match m {
        MavMessage::COMMAND_LONG(d) => Some((
            d.command,
            [
                d.param1, d.param2, d.param3, d.param4, d.param5, d.param6, d.param7,
            ],
            None,
        )),
        MavMessage::COMMAND_INT(d) => Some((
            d.command,
            [
                d.param1, d.param2, d.param3, d.param4, d.x as f32, d.y as f32, d.z,
            ],
            Some(d.frame as u32 as u8),
        )),
        _ => None,
    }
}

/// Whether a command message is for the vehicle `us` ([`Identity::is_addressed_by`]); a
/// command for another system or component is ignored: no effect, no ack. `true` for
/// messages that are not commands.
pub fn for_us(m: &MavMessage, us: Identity) -> bool {
    match m {
        MavMessage::COMMAND_LONG(d) => us.is_addressed_by(d.target_system, d.target_component),
        MavMessage::COMMAND_INT(d) => us.is_addressed_by(d.target_system, d.target_component),
        _ => true,
    }
}

/// The `COMMAND_ACK` of `command`, addressed to the requester's ids.
pub fn ack(command: MavCmd, result: MavResult, requester: &mavlink::MavHeader) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command,
        result,
        target_system: requester.system_id as u8,
        target_component: requester.component_id,
        ..Default::default()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use balloon_flight::autopilot::Settings;
    use balloon_flight::mission::item::cmd as core_cmd;
    use balloon_flight::vehicle::VehicleParams;

    const HOME_M: f64 = 10.0;
    const NAN: f32 = f32::NAN;

    fn state() -> State {
        State {
            home_altitude_m: HOME_M,
            takeoff_altitude_above_home_m: 19_000.0,
            have_sensor_data: false,
            has_high_latency_link: false,
        }
    }

    #[test]
    fn control_high_latency_needs_a_high_latency_link_and_p1_0_or_1() {
        let c = MavCmd::MAV_CMD_CONTROL_HIGH_LATENCY;
        assert_eq!(
            result_of(&decide_long(c, p12(1.0, NAN))),
            Some(MavResult::MAV_RESULT_UNSUPPORTED)
        );
        let s = State {
            has_high_latency_link: true,
            ..state()
        };
        for (p1, want) in [
            (1.0, Some(true)),
            (0.0, Some(false)),
            (0.5, None),
            (NAN, None),
        ] {
            let d = decide(id(c), p12(p1, NAN), None, &s);
            match want {
                Some(on) => assert_eq!(
                    d,
                    done(
                        MavResult::MAV_RESULT_ACCEPTED,
                        vec![Effect::SetHighLatency(on)]
                    )
                ),
                None => assert_eq!(result_of(&d), Some(MavResult::MAV_RESULT_DENIED), "{p1}"),
            }
        }
    }

    fn id(c: MavCmd) -> u16 {
        c as u16
    }

    /// Params with p1 and p2 set, the rest NaN (as MAVSDK sends unused ones).
    fn p12(p1: f32, p2: f32) -> [f32; 7] {
        [p1, p2, NAN, NAN, NAN, NAN, NAN]
    }

    fn p7(z: f32) -> [f32; 7] {
        [NAN, NAN, NAN, NAN, 0.0, 0.0, z]
    }

    fn decide_long(c: MavCmd, p: [f32; 7]) -> Decision {
        decide(id(c), p, None, &state())
    }

    fn result_of(d: &Decision) -> Option<MavResult> {
        match d {
            Decision::Done { result, .. } => Some(*result),
            _ => None,
        }
    }

    fn request_of(d: &Decision) -> Option<CoreRequest> {
        match d {
            Decision::Core { request, .. } => Some(*request),
            _ => None,
        }
    }

    fn notices(effects: &[Effect]) -> Vec<(StatusSeverity, String)> {
        effects
            .iter()
            .filter_map(|e| match e {
                Effect::Notice { severity, text } => Some((*severity, text.clone())),
                _ => None,
            })
            .collect()
    }

    fn autopilot() -> Autopilot {
        Autopilot::new(VehicleParams::default(), Settings::default())
    }

    /// The whole path with a real (pure) core: decide, apply, settle.
    fn run(
        ap: &mut Autopilot,
        c: MavCmd,
        p: [f32; 7],
        frame: Option<u8>,
    ) -> (MavResult, Vec<Effect>) {
        let s = State {
            home_altitude_m: ap.params().home_altitude_m,
            ..state()
        };
        match decide(id(c), p, frame, &s) {
            Decision::Done { result, effects } => (result, effects),
            Decision::Core { request, on_accept } => {
                let answer = request.apply(ap);
                settle(id(c), answer, on_accept)
            }
            Decision::SetMissionCurrent { .. } => panic!("mission protocol"),
        }
    }

    fn amsl(d: &Decision) -> f64 {
        match request_of(d) {
            Some(CoreRequest::SetTargetAltitude { altitude_m })
            | Some(CoreRequest::Takeoff { altitude_m }) => altitude_m,
            other => panic!("{other:?} from {d:?}"),
        }
    }

    fn assert_frame_refused(d: &Decision, command: u16, frame: u8) {
        let Decision::Done { result, effects } = d else {
            panic!("{d:?}")
        };
        assert_eq!(*result, MavResult::MAV_RESULT_DENIED, "frame {frame}");
        let n = notices(effects);
        assert_eq!(n.len(), 1);
        assert_eq!(n[0].0, StatusSeverity::Warning);
        assert!(
            n[0].1
                .starts_with(&format!("command {command} denied: MAV_FRAME {frame} ")),
            "{}",
            n[0].1
        );
    }

    // ---- What ground stations ask for on connection ----

    #[test]
    #[allow(deprecated)] // PROTOCOL_VERSION, GET_MESSAGE_INTERVAL: what QGC / MAVSDK send
    fn protocol_version_is_requestable_both_ways() {
        // Regression: REQUEST_MESSAGE(300) was UNSUPPORTED and QGC capped the link at MAVLink 1.
        for d in [
            decide_long(
                MavCmd::MAV_CMD_REQUEST_MESSAGE,
                p12(PROTOCOL_VERSION_DATA::ID as f32, NAN),
            ),
            decide_long(MavCmd::MAV_CMD_REQUEST_PROTOCOL_VERSION, p12(1.0, NAN)),
        ] {
            assert_eq!(
                d,
                done(
                    MavResult::MAV_RESULT_ACCEPTED,
                    vec![Effect::Reply(Requested::Message(PROTOCOL_VERSION_DATA::ID))]
                )
            );
        }
    }

    #[test]
    #[allow(deprecated)]
    fn get_message_interval_reports_for_any_whole_id_and_denies_the_rest() {
        let want = |message_id| {
            done(
                MavResult::MAV_RESULT_ACCEPTED,
                vec![Effect::ReportInterval { message_id }],
            )
        };
        assert_eq!(
            decide_long(MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL, p12(33.0, NAN)),
            want(33)
        );
        assert_eq!(
            decide_long(
                MavCmd::MAV_CMD_REQUEST_MESSAGE,
                p12(MESSAGE_INTERVAL_DATA::ID as f32, 141.0)
            ),
            want(141)
        );
        for bad in [NAN, -1.0, 65_536.0, 33.5, f32::INFINITY] {
            assert_eq!(
                result_of(&decide_long(
                    MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL,
                    p12(bad, NAN)
                )),
                Some(MavResult::MAV_RESULT_DENIED),
                "{bad}"
            );
        }
    }

    // ---- The ids: the dialect's, and the core's numbers agree with it ----

    #[test]
    fn core_mission_command_ids_are_the_dialects() {
        let pairs = [
            (core_cmd::NAV_WAYPOINT, MavCmd::MAV_CMD_NAV_WAYPOINT),
            (core_cmd::NAV_LOITER_UNLIM, MavCmd::MAV_CMD_NAV_LOITER_UNLIM),
            (core_cmd::NAV_LOITER_TURNS, MavCmd::MAV_CMD_NAV_LOITER_TURNS),
            (core_cmd::NAV_LOITER_TIME, MavCmd::MAV_CMD_NAV_LOITER_TIME),
            (core_cmd::NAV_LAND, MavCmd::MAV_CMD_NAV_LAND),
            (core_cmd::NAV_TAKEOFF, MavCmd::MAV_CMD_NAV_TAKEOFF),
            (core_cmd::NAV_DELAY, MavCmd::MAV_CMD_NAV_DELAY),
            (core_cmd::CONDITION_DELAY, MavCmd::MAV_CMD_CONDITION_DELAY),
            (core_cmd::DO_JUMP, MavCmd::MAV_CMD_DO_JUMP),
            (
                core_cmd::DO_CHANGE_ALTITUDE,
                MavCmd::MAV_CMD_DO_CHANGE_ALTITUDE,
            ),
        ];
        for (core, dialect) in pairs {
            assert_eq!(core, dialect as u16, "{dialect:?}");
        }
    }

    #[test]
    #[allow(deprecated)] // the _INT frames: deprecated synonyms that clients still send
    fn core_frame_ids_are_the_dialects() {
        let pairs = [
            (frame::GLOBAL, MavFrame::MAV_FRAME_GLOBAL),
            (frame::MISSION, MavFrame::MAV_FRAME_MISSION),
            (
                frame::GLOBAL_RELATIVE_ALT,
                MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            ),
            (frame::GLOBAL_INT, MavFrame::MAV_FRAME_GLOBAL_INT),
            (
                frame::GLOBAL_RELATIVE_ALT_INT,
                MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            ),
        ];
        for (core, dialect) in pairs {
            assert_eq!(core, dialect as u8, "{dialect:?}");
        }
    }

    #[test]
    fn the_force_disarm_magic_is_21196() {
        // MAV_CMD_COMPONENT_ARM_DISARM param2 in the MAVLink spec, ArduPilot and PX4.
        assert_eq!(FORCE_DISARM_MAGIC, 21196.0);
    }

    // ---- Unsupported ----

    #[test]
    fn an_id_the_dialect_lacks_is_unsupported() {
        let d = decide(31_999, p12(1.0, 0.0), None, &state());
        assert_eq!(d, done(MavResult::MAV_RESULT_UNSUPPORTED, Vec::new()));
    }

    #[test]
    fn dialect_commands_the_vehicle_does_not_handle_are_unsupported() {
        for c in [
            MavCmd::MAV_CMD_DO_SET_SERVO,
            MavCmd::MAV_CMD_NAV_LAND,
            MavCmd::MAV_CMD_NAV_WAYPOINT,
            MavCmd::MAV_CMD_DO_JUMP,
            MavCmd::MAV_CMD_PREFLIGHT_CALIBRATION,
        ] {
            assert_eq!(
                result_of(&decide_long(c, p12(1.0, 0.0))),
                Some(MavResult::MAV_RESULT_UNSUPPORTED),
                "{c:?}"
            );
        }
    }

    // ---- COMPONENT_ARM_DISARM ----

    #[test]
    fn arm_disarm_and_forced_disarm() {
        let c = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;
        assert_eq!(
            request_of(&decide_long(c, p12(1.0, 0.0))),
            Some(CoreRequest::Arm)
        );
        assert_eq!(
            request_of(&decide_long(c, p12(0.0, 0.0))),
            Some(CoreRequest::Disarm)
        );
        assert_eq!(
            request_of(&decide_long(c, p12(NAN, NAN))),
            Some(CoreRequest::Disarm)
        );
        assert_eq!(
            request_of(&decide_long(c, p12(0.0, FORCE_DISARM_MAGIC))),
            Some(CoreRequest::ForceDisarm)
        );
        // The magic only forces a disarm: with p1 = 1 it is an arm.
        assert_eq!(
            request_of(&decide_long(c, p12(1.0, FORCE_DISARM_MAGIC))),
            Some(CoreRequest::Arm)
        );
    }

    #[test]
    fn disarm_in_flight_is_denied_unless_forced() {
        let mut ap = autopilot();
        let c = MavCmd::MAV_CMD_COMPONENT_ARM_DISARM;
        assert_eq!(
            run(&mut ap, c, p12(1.0, 0.0), None).0,
            MavResult::MAV_RESULT_ACCEPTED
        );
        // Idempotent.
        assert_eq!(
            run(&mut ap, c, p12(1.0, 0.0), None).0,
            MavResult::MAV_RESULT_ACCEPTED
        );
        let takeoff = run(&mut ap, MavCmd::MAV_CMD_NAV_TAKEOFF, p7(15_000.0), None);
        assert_eq!(takeoff.0, MavResult::MAV_RESULT_ACCEPTED);
        let (result, effects) = run(&mut ap, c, p12(0.0, 0.0), None);
        assert_eq!(result, MavResult::MAV_RESULT_DENIED);
        assert_eq!(
            notices(&effects),
            [(
                StatusSeverity::Warning,
                "command 400 denied: refusing to disarm in flight".to_string()
            )]
        );
        assert!(ap.is_armed());
        let forced = run(&mut ap, c, p12(0.0, FORCE_DISARM_MAGIC), None);
        assert_eq!(forced.0, MavResult::MAV_RESULT_ACCEPTED);
        assert!(!ap.is_armed());
    }

    // ---- NAV_TAKEOFF ----

    #[test]
    fn takeoff_without_altitude_climbs_to_home_plus_mis_takeoff_alt() {
        let d = decide_long(MavCmd::MAV_CMD_NAV_TAKEOFF, p7(NAN));
        assert_eq!(amsl(&d), HOME_M + 19_000.0);
    }

    #[test]
    fn takeoff_by_command_long_is_amsl() {
        let d = decide_long(MavCmd::MAV_CMD_NAV_TAKEOFF, p7(15_000.0));
        assert_eq!(amsl(&d), 15_000.0);
    }

    #[test]
    fn takeoff_by_command_int_uses_its_frame() {
        let c = id(MavCmd::MAV_CMD_NAV_TAKEOFF);
        for (f, want) in [(0, 15_000.0), (3, 15_010.0), (5, 15_000.0), (6, 15_010.0)] {
            assert_eq!(
                amsl(&decide(c, p7(15_000.0), Some(f), &state())),
                want,
                "frame {f}"
            );
        }
        for f in [1, 8, 10, 11] {
            assert_frame_refused(&decide(c, p7(15_000.0), Some(f), &state()), c, f);
        }
    }

    #[test]
    fn takeoff_refusals_come_from_the_core() {
        let mut ap = autopilot();
        let c = MavCmd::MAV_CMD_NAV_TAKEOFF;
        let (result, effects) = run(&mut ap, c, p7(15_000.0), None);
        assert_eq!(result, MavResult::MAV_RESULT_DENIED);
        assert_eq!(
            notices(&effects)[0].1,
            "command 22 denied: vehicle is not armed"
        );
        ap.arm(true).unwrap();
        let (result, effects) = run(&mut ap, c, p7(40_000.0), None);
        assert_eq!(result, MavResult::MAV_RESULT_DENIED);
        let text = &notices(&effects)[0].1;
        assert!(
            text.contains("40000") && text.contains("out of range"),
            "{text}"
        );
        assert!(!ap.is_released());
    }

    // ---- DO_CHANGE_ALTITUDE ----

    #[test]
    fn change_altitude_frames_in_param2() {
        let c = MavCmd::MAV_CMD_DO_CHANGE_ALTITUDE;
        for (f, want) in [(0, 12_000.0), (3, 12_010.0), (5, 12_000.0), (6, 12_010.0)] {
            let d = decide_long(c, p12(12_000.0, f as f32));
            assert_eq!(amsl(&d), want, "frame {f}");
        }
        for f in [1u8, 8, 10, 11] {
            let d = decide_long(c, p12(12_000.0, f32::from(f)));
            assert_frame_refused(&d, id(c), f);
        }
    }

    #[test]
    fn change_altitude_nan_frame_is_amsl_and_int_frame_field_is_not_used() {
        let c = MavCmd::MAV_CMD_DO_CHANGE_ALTITUDE;
        assert_eq!(amsl(&decide_long(c, p12(12_000.0, NAN))), 12_000.0);
        // DO_CHANGE_ALTITUDE carries its frame in param2, also in a COMMAND_INT.
        let d = decide(id(c), p12(12_000.0, 3.0), Some(0), &state());
        assert_eq!(amsl(&d), 12_010.0);
    }

    #[test]
    fn change_altitude_out_of_range_and_nan_are_denied_and_said() {
        let mut ap = autopilot();
        let c = MavCmd::MAV_CMD_DO_CHANGE_ALTITUDE;
        let (result, effects) = run(&mut ap, c, p12(40_000.0, 0.0), None);
        assert_eq!(result, MavResult::MAV_RESULT_DENIED);
        assert!(notices(&effects)[0].1.contains("out of range"));
        let (result, effects) = run(&mut ap, c, p12(NAN, 0.0), None);
        assert_eq!(result, MavResult::MAV_RESULT_DENIED);
        assert!(notices(&effects)[0].1.contains("NaN"));
        assert_eq!(
            run(&mut ap, c, p12(15_000.0, 0.0), None).0,
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(ap.target_altitude_m(), Some(15_000.0));
    }

    #[test]
    fn a_refused_frame_leaves_the_target() {
        let mut ap = autopilot();
        let c = MavCmd::MAV_CMD_DO_CHANGE_ALTITUDE;
        run(&mut ap, c, p12(15_000.0, 0.0), None);
        let (result, _) = run(&mut ap, c, p12(100.0, 11.0), None);
        assert_eq!(result, MavResult::MAV_RESULT_DENIED);
        assert_eq!(ap.target_altitude_m(), Some(15_000.0));
    }

    // ---- DO_REPOSITION ----

    #[test]
    fn reposition_frames_and_the_notice_on_accept() {
        let c = id(MavCmd::MAV_CMD_DO_REPOSITION);
        for (f, want) in [(0, 9_000.0), (3, 9_010.0), (5, 9_000.0), (6, 9_010.0)] {
            let d = decide(c, p7(9_000.0), Some(f), &state());
            assert_eq!(amsl(&d), want, "frame {f}");
            let Decision::Core { on_accept, .. } = d else {
                unreachable!()
            };
            assert_eq!(
                notices(&on_accept),
                [(
                    StatusSeverity::Info,
                    "reposition: altitude honoured, horizontal position ignored (the balloon drifts)"
                        .to_string()
                )]
            );
        }
        for f in [1, 8, 10, 11] {
            assert_frame_refused(&decide(c, p7(9_000.0), Some(f), &state()), c, f);
        }
        // COMMAND_LONG: AMSL.
        assert_eq!(amsl(&decide(c, p7(9_000.0), None, &state())), 9_000.0);
    }

    #[test]
    fn reposition_without_altitude_is_accepted_and_does_nothing() {
        let c = id(MavCmd::MAV_CMD_DO_REPOSITION);
        for frame in [None, Some(6), Some(11)] {
            assert_eq!(
                decide(c, p7(NAN), frame, &state()),
                done(MavResult::MAV_RESULT_ACCEPTED, Vec::new())
            );
        }
    }

    #[test]
    fn reposition_refused_by_the_core_has_no_reposition_notice() {
        let mut ap = autopilot();
        let (result, effects) = run(
            &mut ap,
            MavCmd::MAV_CMD_DO_REPOSITION,
            p7(40_000.0),
            Some(0),
        );
        assert_eq!(result, MavResult::MAV_RESULT_DENIED);
        let n = notices(&effects);
        assert_eq!(n.len(), 1);
        assert!(
            n[0].1.starts_with("command 192 denied: altitude"),
            "{}",
            n[0].1
        );
    }

    // ---- SET_POSITION_TARGET_GLOBAL_INT ----

    #[test]
    fn position_target_frames() {
        for (f, want) in [(0, 16_000.0), (3, 16_010.0), (5, 16_000.0), (6, 16_010.0)] {
            assert_eq!(
                position_target(16_000.0, f, &state()),
                Ok(CoreRequest::SetTargetAltitude { altitude_m: want }),
                "frame {f}"
            );
        }
        for f in [1u8, 8, 10, 11] {
            let Err(Effect::Notice { severity, text }) = position_target(16_000.0, f, &state())
            else {
                panic!("frame {f} accepted")
            };
            assert_eq!(severity, StatusSeverity::Warning);
            assert!(
                text.starts_with(&format!("position target refused: MAV_FRAME {f} ")),
                "{text}"
            );
        }
    }

    #[test]
    fn position_target_refused_by_the_core_says_why() {
        let mut ap = autopilot();
        let request = position_target(f32::NAN, 5, &state()).unwrap();
        let e = request.apply(&mut ap).unwrap_err();
        let Effect::Notice { text, .. } = position_target_refused(e) else {
            unreachable!()
        };
        assert!(
            text.starts_with("position target refused: altitude NaN"),
            "{text}"
        );
        assert_eq!(ap.target_altitude_m(), autopilot().target_altitude_m());
    }

    // ---- Modes ----

    #[test]
    fn set_mode_known_unknown_and_refused() {
        let c = MavCmd::MAV_CMD_DO_SET_MODE;
        let manual = f32::from(modes::px4::MAIN_MANUAL);
        assert_eq!(
            request_of(&decide_long(c, p12(1.0, manual))),
            Some(CoreRequest::SetMode(FlightMode::Manual))
        );
        let d = decide_long(c, [1.0, 9.0, 0.0, NAN, NAN, NAN, NAN]);
        assert_eq!(result_of(&d), Some(MavResult::MAV_RESULT_DENIED));
        let Decision::Done { effects, .. } = d else {
            unreachable!()
        };
        assert_eq!(
            notices(&effects)[0].1,
            "command 176 denied: unknown mode 9 / 0"
        );
        // MISSION without a mission: the core refuses.
        let mut ap = autopilot();
        let auto = f32::from(modes::px4::MAIN_AUTO);
        let mission = f32::from(modes::px4::SUB_AUTO_MISSION);
        let (result, effects) = run(&mut ap, c, [1.0, auto, mission, NAN, NAN, NAN, NAN], None);
        assert_eq!(result, MavResult::MAV_RESULT_DENIED);
        assert_eq!(
            notices(&effects)[0].1,
            "command 176 denied: no mission loaded"
        );
    }

    #[test]
    fn set_standard_mode_known_and_unknown() {
        let c = MavCmd::MAV_CMD_DO_SET_STANDARD_MODE;
        let althold = MavStandardMode::MAV_STANDARD_MODE_ALTITUDE_HOLD as u32 as f32;
        assert_eq!(
            request_of(&decide_long(c, p12(althold, NAN))),
            Some(CoreRequest::SetMode(FlightMode::AltitudeHold))
        );
        for other in [
            MavStandardMode::MAV_STANDARD_MODE_LAND,
            MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD,
        ] {
            assert_eq!(
                decide_long(c, p12(other as u32 as f32, NAN)),
                done(MavResult::MAV_RESULT_FAILED, Vec::new()),
                "{other:?}"
            );
        }
    }

    #[test]
    fn available_modes_all_one_and_a_bad_index() {
        let c = MavCmd::MAV_CMD_REQUEST_MESSAGE;
        let modes_id = AVAILABLE_MODES_DATA::ID as f32;
        let all = decide_long(c, p12(modes_id, 0.0));
        assert_eq!(
            all,
            done(
                MavResult::MAV_RESULT_ACCEPTED,
                (0..3)
                    .map(|i| Effect::Reply(Requested::AvailableMode(i)))
                    .collect()
            )
        );
        assert_eq!(
            decide_long(c, p12(modes_id, 2.0)),
            done(
                MavResult::MAV_RESULT_ACCEPTED,
                vec![Effect::Reply(Requested::AvailableMode(1))]
            )
        );
        assert_eq!(
            decide_long(c, p12(modes_id, 4.0)),
            done(MavResult::MAV_RESULT_DENIED, Vec::new())
        );
    }

    // ---- Mission ----

    #[test]
    fn mission_start_asks_the_core_and_is_refused_without_a_mission() {
        let c = MavCmd::MAV_CMD_MISSION_START;
        assert_eq!(
            request_of(&decide_long(c, p12(0.0, 0.0))),
            Some(CoreRequest::StartMission)
        );
        let mut ap = autopilot();
        let (result, effects) = run(&mut ap, c, p12(0.0, 0.0), None);
        assert_eq!(result, MavResult::MAV_RESULT_DENIED);
        assert!(notices(&effects)[0].1.starts_with("command 300 denied: "));
    }

    #[test]
    fn set_mission_current_goes_to_the_mission_protocol() {
        assert_eq!(
            decide_long(MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT, p12(2.0, 1.0)),
            Decision::SetMissionCurrent {
                seq_param: 2.0,
                reset_param: 1.0
            }
        );
    }

    // ---- USER_1: the blower ----

    #[test]
    fn manual_blower_needs_manual_mode() {
        let c = MavCmd::MAV_CMD_USER_1;
        assert_eq!(
            request_of(&decide_long(c, p12(0.25, NAN))),
            Some(CoreRequest::ManualBlower { flow_kgs: 0.25 })
        );
        let mut ap = autopilot();
        let (result, effects) = run(&mut ap, c, p12(0.25, NAN), None);
        assert_eq!(result, MavResult::MAV_RESULT_DENIED);
        assert_eq!(
            notices(&effects)[0].1,
            "command 31010 denied: manual blower command needs MANUAL mode"
        );
        ap.set_mode(FlightMode::Manual).unwrap();
        assert_eq!(
            run(&mut ap, c, p12(0.25, NAN), None).0,
            MavResult::MAV_RESULT_ACCEPTED
        );
        let (result, _) = run(&mut ap, c, p12(99.0, NAN), None);
        assert_eq!(result, MavResult::MAV_RESULT_DENIED);
    }

    // ---- Messages ----

    #[test]
    fn request_message_now_not_yet_and_never() {
        let c = id(MavCmd::MAV_CMD_REQUEST_MESSAGE);
        let ask = |msg: u32, have_sensor_data: bool| {
            let s = State {
                have_sensor_data,
                ..state()
            };
            decide(c, p12(msg as f32, NAN), None, &s)
        };
        for msg in [
            HEARTBEAT_DATA::ID,
            AUTOPILOT_VERSION_DATA::ID,
            HOME_POSITION_DATA::ID,
            CURRENT_MODE_DATA::ID,
            NAMED_VALUE_FLOAT_DATA::ID,
        ] {
            assert_eq!(
                ask(msg, false),
                done(
                    MavResult::MAV_RESULT_ACCEPTED,
                    vec![Effect::Reply(Requested::Message(msg))]
                ),
                "{msg}"
            );
        }
        assert_eq!(
            ask(SCALED_PRESSURE_DATA::ID, false),
            done(MavResult::MAV_RESULT_TEMPORARILY_REJECTED, Vec::new())
        );
        assert_eq!(
            result_of(&ask(SCALED_PRESSURE_DATA::ID, true)),
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
        for msg in [STATUSTEXT_DATA::ID, MISSION_ITEM_REACHED_DATA::ID, 99_999] {
            assert_eq!(
                ask(msg, true),
                done(MavResult::MAV_RESULT_UNSUPPORTED, Vec::new()),
                "{msg}"
            );
        }
    }

    #[test]
    #[allow(deprecated)] // still sent by MAVSDK and MAVProxy
    fn capabilities_and_home_position_are_sent() {
        assert_eq!(
            decide_long(
                MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                p12(1.0, NAN)
            ),
            done(
                MavResult::MAV_RESULT_ACCEPTED,
                vec![Effect::Reply(Requested::Message(
                    AUTOPILOT_VERSION_DATA::ID
                ))]
            )
        );
        assert_eq!(
            decide_long(MavCmd::MAV_CMD_GET_HOME_POSITION, p12(NAN, NAN)),
            done(
                MavResult::MAV_RESULT_ACCEPTED,
                vec![Effect::Reply(Requested::Message(HOME_POSITION_DATA::ID))]
            )
        );
    }

    #[test]
    fn message_interval_set_off_default_and_refusals() {
        let c = MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL;
        let alt = ALTITUDE_DATA::ID;
        let set = |msg: u32, us: f32| decide_long(c, p12(msg as f32, us));
        let interval = |d: Decision| match d {
            Decision::Done {
                result: MavResult::MAV_RESULT_ACCEPTED,
                effects,
            } => match effects.as_slice() {
                [
                    Effect::SetMessageInterval {
                        message_id,
                        interval_s,
                    },
                ] => (*message_id, *interval_s),
                other => panic!("{other:?}"),
            },
            other => panic!("{other:?}"),
        };
        assert_eq!(interval(set(alt, 100_000.0)), (alt, Some(0.1)));
        assert_eq!(interval(set(alt, -1.0)), (alt, None));
        assert_eq!(interval(set(alt, 0.0)), (alt, Some(0.5)));
        // A message outside the table that the vehicle builds: accepted; 0 means its default,
        // which is "not periodic".
        assert_eq!(
            interval(set(AUTOPILOT_VERSION_DATA::ID, 0.0)),
            (AUTOPILOT_VERSION_DATA::ID, None)
        );
        for us in [NAN, f32::INFINITY] {
            assert_eq!(set(alt, us), done(MavResult::MAV_RESULT_DENIED, Vec::new()));
        }
        assert_eq!(
            set(STATUSTEXT_DATA::ID, 1e6),
            done(MavResult::MAV_RESULT_UNSUPPORTED, Vec::new())
        );
    }

    // ---- Message fields ----

    #[test]
    #[allow(deprecated)] // frame 6, as MAVSDK and QGC send it
    fn command_int_carries_its_frame_and_x_y_as_params() {
        let m = MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            command: MavCmd::MAV_CMD_DO_REPOSITION,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            x: 470_000_000,
            y: 80_000_000,
            z: 100.0,
            param1: 1.0,
            ..Default::default()
        });
        let (c, p, f) = fields(&m).unwrap();
        assert_eq!(c, MavCmd::MAV_CMD_DO_REPOSITION);
        assert_eq!(f, Some(frame::GLOBAL_RELATIVE_ALT_INT));
        assert_eq!(
            (p[0], p[4], p[5], p[6]),
            (1.0, 470_000_000.0, 80_000_000.0, 100.0)
        );
        let long = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_NAV_TAKEOFF,
            param7: 15_000.0,
            ..Default::default()
        });
        let (_, p, f) = fields(&long).unwrap();
        assert_eq!((p[6], f), (15_000.0, None));
        assert!(fields(&MavMessage::HEARTBEAT(Default::default())).is_none());
    }

    #[test]
    fn commands_for_another_system_or_component_are_not_for_us() {
        let us = Identity::new(1, 1).unwrap();
        let long = |s: u8, c: u8| {
            MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                target_system: s,
                target_component: c,
                ..Default::default()
            })
        };
        let int = |s: u8, c: u8| {
            MavMessage::COMMAND_INT(COMMAND_INT_DATA {
                command: MavCmd::MAV_CMD_DO_REPOSITION,
                target_system: s,
                target_component: c,
                ..Default::default()
            })
        };
        for m in [long(1, 1), long(0, 0), long(1, 0), int(1, 1), int(0, 1)] {
            assert!(for_us(&m, us), "{m:?}");
        }
        for m in [long(2, 1), long(2, 0), long(1, 2), int(2, 1), int(1, 191)] {
            assert!(!for_us(&m, us), "{m:?}");
        }
        // Not a command: not this room's to filter.
        assert!(for_us(&MavMessage::HEARTBEAT(Default::default()), us));
    }

    // ---- DO_FLIGHTTERMINATION ----
    #[test]
    fn flight_termination_needs_param1_above_one_half_and_then_refuses_to_fly() {
        let c = MavCmd::MAV_CMD_DO_FLIGHTTERMINATION;
        let mut ap = autopilot();
        run(
            &mut ap,
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            p12(1.0, 0.0),
            None,
        );
        for p1 in [0.0, 0.5, -1.0, NAN] {
            let (r, _) = run(&mut ap, c, p12(p1, 0.0), None);
            assert_eq!(r, MavResult::MAV_RESULT_FAILED, "{p1}");
            assert!(!ap.is_terminated());
        }
        let (r, _) = run(&mut ap, c, p12(1.0, 0.0), None);
        assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
        assert!(ap.is_terminated() && ap.command().cut);
        // A resend (MAVSDK resends without confirmation++) is accepted again, no change.
        let (r, _) = run(&mut ap, c, p12(1.0, 0.0), None);
        assert_eq!(r, MavResult::MAV_RESULT_ACCEPTED);
        let (r, notes) = run(&mut ap, MavCmd::MAV_CMD_NAV_TAKEOFF, p7(15_000.0), None);
        assert_eq!(r, MavResult::MAV_RESULT_DENIED);
        assert!(notes_say(&notes, "flight terminated"), "{notes:?}");
        let (r, _) = run(
            &mut ap,
            MavCmd::MAV_CMD_DO_CHANGE_ALTITUDE,
            p12(12_000.0, 0.0),
            None,
        );
        assert_eq!(r, MavResult::MAV_RESULT_DENIED);
    }

    fn notes_say(effects: &[Effect], what: &str) -> bool {
        notices(effects).iter().any(|(_, t)| t.contains(what))
    }
}
