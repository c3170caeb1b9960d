//! Validation: raw [`MissionItem`]s in, a typed [`Plan`] of [`Step`]s out, or the first
//! problem found, naming the item.
//!
//! What validation decides, once, so the executor never has to:
//! - Every altitude becomes metres AMSL: relative frames (`GLOBAL_RELATIVE_ALT`,
//!   `GLOBAL_RELATIVE_ALT_INT`) add [`MissionLimits::home_altitude_m`]; absolute frames
//!   (`GLOBAL`, `GLOBAL_INT`) are taken as they are. No other frame carries an altitude a
//!   balloon can use (terrain and local frames need data this vehicle does not have).
//! - Every altitude lies within `[min_altitude_m, max_altitude_m]`.
//! - Horizontal positions (x/y) are ignored, whatever they are, 0/0 included: the balloon
//!   controls only its altitude and drifts with the wind. So are yaw, radii, pitch and the
//!   other horizontal parameters.
//! - Items without an altitude (`NAV_DELAY`, `CONDITION_DELAY`, `DO_JUMP`,
//!   `DO_CHANGE_ALTITUDE`) ignore the item frame; `DO_CHANGE_ALTITUDE` takes its frame from
//!   param2, as `common.xml` says.
//! - `NaN` in z of a loiter means "no altitude: keep the current target" (MAVLink's
//!   "NaN = use the default/current value"); `NaN` anywhere else where a number is needed
//!   is an error. A `NaN` waypoint hold time means 0 s.
//! - `current` and `autocontinue` are not interpreted: the executor starts at item 0
//!   (or where `MISSION_SET_CURRENT` says) and always continues, as ArduPilot does.
//!   MAVProxy's `wp add` writes `autocontinue = 0`, so honouring it would stall such
//!   missions.
//! - An empty mission is valid: a [`Plan`] with no steps.
//! - Every item's `frame` must be a defined `MAV_FRAME` number (0 to [`MAX_MAV_FRAME`]), even
//!   where it is ignored: an undefined number is a corrupt item, and it could not be sent back
//!   in a mission download either.
//!
//! [`validate_item`] checks one item on its own, as it arrives in a MAVLink upload (the
//! protocol refuses a bad item at once instead of after the last one); [`validate`] checks
//! the whole list.
//!
//! Known limitations: `NAV_DELAY`'s time-of-day form (param1 = -1) is rejected, because
//! the executor has mission time, not a UTC clock.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::item::{MissionItem, cmd, command_name, frame_name};

/// The altitudes a mission may use, and the home altitude relative frames refer to.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MissionLimits {
    /// Launch point altitude, m AMSL; relative-frame altitudes are added to it.
    pub home_altitude_m: f64,
    /// Ground: the lowest altitude an item may ask for, m AMSL.
    pub min_altitude_m: f64,
    /// Ceiling of the vehicle: the highest altitude an item may ask for, m AMSL.
    pub max_altitude_m: f64,
}

impl Default for MissionLimits {
    /// Launch at 10 m AMSL (the paper's initial altitude), ground at sea level, ceiling
    /// 20.5 km: the 20 km design float plus room for the overshoot of a controller
    /// settling there.
    fn default() -> Self {
        Self {
            home_altitude_m: 10.0,
            min_altitude_m: 0.0,
            max_altitude_m: 20_500.0,
        }
    }
}

impl MissionLimits {
    fn check(&self) -> Result<(), MissionError> {
        let bad = |field, value, expected| {
            Err(MissionError::InvalidLimits {
                field,
                value,
                expected,
            })
        };
        if !self.min_altitude_m.is_finite() {
            return bad("min_altitude_m", self.min_altitude_m, "a finite altitude");
        }
        if !(self.max_altitude_m.is_finite() && self.max_altitude_m > self.min_altitude_m) {
            return bad(
                "max_altitude_m",
                self.max_altitude_m,
                "a finite altitude above min_altitude_m",
            );
        }
        if !(self.min_altitude_m..=self.max_altitude_m).contains(&self.home_altitude_m) {
            return bad(
                "home_altitude_m",
                self.home_altitude_m,
                "an altitude within [min_altitude_m, max_altitude_m]",
            );
        }
        Ok(())
    }
}

/// How often a `DO_JUMP` jumps before the mission falls through to the next item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Repeat {
    /// Jump this many times (0: never jump).
    Times(u16),
    /// Repeat count -1: always jump.
    Forever,
}

/// One validated mission item. Every altitude is in metres AMSL.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    /// `NAV_TAKEOFF`: release and climb to `altitude_m`; complete when reached.
    Takeoff { altitude_m: f64 },
    /// `NAV_WAYPOINT`: go to `altitude_m`, then hold it for `hold_s` (param1).
    Waypoint { altitude_m: f64, hold_s: f64 },
    /// `DO_CHANGE_ALTITUDE`: set the target and continue at once.
    ChangeAltitude { altitude_m: f64 },
    /// `NAV_LOITER_TIME`: reach `altitude_m` if given, then hold for `time_s`.
    LoiterTime {
        altitude_m: Option<f64>,
        time_s: f64,
    },
    /// `NAV_LOITER_UNLIM`: reach `altitude_m` if given, then hold forever.
    LoiterUnlimited { altitude_m: Option<f64> },
    /// `NAV_DELAY`: wait `time_s`, keeping the current target.
    Delay { time_s: f64 },
    /// `CONDITION_DELAY`: wait `time_s`, keeping the current target.
    ConditionDelay { time_s: f64 },
    /// `DO_JUMP`: continue at `target_seq`, `repeat` times.
    Jump { target_seq: u16, repeat: Repeat },
    /// `NAV_LAND`: controlled descent to `ground_altitude_m` (z), then hold there.
    Land { ground_altitude_m: f64 },
}

impl Step {
    /// What the vehicle does for this step, in words, SI units, altitudes AMSL.
    pub fn describe(&self) -> String {
        let hold = |a: &Option<f64>| match a {
            Some(a) => format!("reach {a:.1} m AMSL, then"),
            None => "keep the current target and".to_string(),
        };
        match self {
            Step::Takeoff { altitude_m } => {
                format!("NAV_TAKEOFF: release, climb to {altitude_m:.1} m AMSL; done when reached")
            }
            Step::Waypoint { altitude_m, hold_s } => format!(
                "NAV_WAYPOINT: go to {altitude_m:.1} m AMSL, hold {hold_s:.1} s once reached"
            ),
            Step::ChangeAltitude { altitude_m } => {
                format!("DO_CHANGE_ALTITUDE: target {altitude_m:.1} m AMSL, continue at once")
            }
            Step::LoiterTime { altitude_m, time_s } => {
                format!("NAV_LOITER_TIME: {} hold {time_s:.1} s", hold(altitude_m))
            }
            Step::LoiterUnlimited { altitude_m } => {
                format!(
                    "NAV_LOITER_UNLIM: {} hold until told otherwise",
                    hold(altitude_m)
                )
            }
            Step::Delay { time_s } => format!("NAV_DELAY: wait {time_s:.1} s, keeping the target"),
            Step::ConditionDelay { time_s } => {
                format!("CONDITION_DELAY: wait {time_s:.1} s, keeping the target")
            }
            Step::Jump { target_seq, repeat } => match repeat {
                Repeat::Times(n) => {
                    format!("DO_JUMP: continue at item {target_seq}, {n} times, then fall through")
                }
                Repeat::Forever => format!("DO_JUMP: continue at item {target_seq}, for ever"),
            },
            Step::Land { ground_altitude_m } => format!(
                "NAV_LAND: controlled descent to the ground at {ground_altitude_m:.1} m AMSL, \
                 then hold there"
            ),
        }
    }
}

/// A validated mission: step `i` is mission item `seq == i`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Plan {
    steps: Vec<Step>,
}

impl Plan {
    pub fn steps(&self) -> &[Step] {
        &self.steps
    }

    pub fn len(&self) -> usize {
        self.steps.len()
    }

    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }
}

/// A field of a mission item, to say which one is wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    Frame,
    Param1,
    Param2,
    Param3,
    Param4,
    X,
    Y,
    Z,
}

impl std::fmt::Display for Field {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Field::Frame => "frame",
            Field::Param1 => "param1",
            Field::Param2 => "param2",
            Field::Param3 => "param3",
            Field::Param4 => "param4",
            Field::X => "x (param5)",
            Field::Y => "y (param6)",
            Field::Z => "z (param7)",
        })
    }
}

/// What is wrong with one item.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ItemError {
    #[error("command {command}{} is not supported (supported: {SUPPORTED_COMMANDS})", known_name(*.command))]
    UnsupportedCommand { command: u16 },
    #[error(
        "{field} {frame}{} is not a supported altitude frame: use GLOBAL 0 / GLOBAL_INT 5 (AMSL) \
         or GLOBAL_RELATIVE_ALT 3 / GLOBAL_RELATIVE_ALT_INT 6 (above home)",
        known_frame(*.frame)
    )]
    UnsupportedFrame { field: Field, frame: u8 },
    #[error("{field}: altitude {value} is not a finite number")]
    NonFiniteAltitude { field: Field, value: f32 },
    #[error(
        "{field}: altitude {altitude_m} m AMSL is above the vehicle ceiling of {limit_m:.0} m AMSL"
    )]
    AboveCeiling {
        field: Field,
        altitude_m: f64,
        limit_m: f64,
    },
    #[error("{field}: altitude {altitude_m} m AMSL is below the ground at {limit_m:.0} m AMSL")]
    BelowGround {
        field: Field,
        altitude_m: f64,
        limit_m: f64,
    },
    #[error("{field} = {value}: expected {expected}")]
    InvalidParam {
        field: Field,
        value: f32,
        expected: &'static str,
    },
    #[error("DO_JUMP target {target} is not an item of this mission (items 0 to {})", .count - 1)]
    JumpTargetMissing { target: f32, count: usize },
    #[error("seq is {found}, expected {expected}: items must be numbered 0, 1, 2, ... in order")]
    BadSequence { expected: usize, found: u16 },
}

const SUPPORTED_COMMANDS: &str = "NAV_WAYPOINT 16, NAV_LOITER_UNLIM 17, NAV_LOITER_TIME 19, \
     NAV_LAND 21, NAV_TAKEOFF 22, NAV_DELAY 93, CONDITION_DELAY 112, DO_JUMP 177, \
     DO_CHANGE_ALTITUDE 186";

fn known_name(command: u16) -> String {
    command_name(command).map_or_else(String::new, |name| format!(" ({name})"))
}

fn known_frame(frame: u8) -> String {
    frame_name(frame).map_or_else(String::new, |name| format!(" ({name})"))
}

/// Why a mission was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MissionError {
    /// Item number `item` (its position in the list, 0-based, which is its seq when valid).
    #[error("mission item {item}: {kind}")]
    Item { item: usize, kind: ItemError },
    #[error("{count} mission items: MAVLink numbers at most {MAX_ITEMS}")]
    TooManyItems { count: usize },
    #[error("mission limits: {field} = {value}: expected {expected}")]
    InvalidLimits {
        field: &'static str,
        value: f64,
        expected: &'static str,
    },
}

/// `MISSION_COUNT.count` is a u16.
pub const MAX_ITEMS: usize = u16::MAX as usize;

/// The highest `MAV_FRAME` number `common.xml` defines (`MAV_FRAME_LOCAL_FLU`).
pub const MAX_MAV_FRAME: u8 = 21;

/// `MAV_MISSION_RESULT` codes (MAVLink `common.xml`), the `type` of a `MISSION_ACK`.
pub mod mav_mission_result {
    pub const ACCEPTED: u8 = 0;
    pub const ERROR: u8 = 1;
    pub const UNSUPPORTED_FRAME: u8 = 2;
    pub const UNSUPPORTED: u8 = 3;
    pub const NO_SPACE: u8 = 4;
    pub const INVALID: u8 = 5;
    pub const INVALID_PARAM1: u8 = 6;
    pub const INVALID_PARAM2: u8 = 7;
    pub const INVALID_PARAM3: u8 = 8;
    pub const INVALID_PARAM4: u8 = 9;
    pub const INVALID_PARAM5_X: u8 = 10;
    pub const INVALID_PARAM6_Y: u8 = 11;
    pub const INVALID_PARAM7: u8 = 12;
    pub const INVALID_SEQUENCE: u8 = 13;
    pub const DENIED: u8 = 14;
    pub const OPERATION_CANCELLED: u8 = 15;
}

impl MissionError {
    /// The item the error is about, if it is about one.
    pub fn item(&self) -> Option<usize> {
        match self {
            MissionError::Item { item, .. } => Some(*item),
            _ => None,
        }
    }

    /// The `MAV_MISSION_RESULT` to put in the `MISSION_ACK` that refuses the upload.
    pub fn to_mav_mission_result(&self) -> u8 {
        use mav_mission_result as r;
        let for_field = |field: &Field| match field {
            Field::Frame => r::UNSUPPORTED_FRAME,
            Field::Param1 => r::INVALID_PARAM1,
            Field::Param2 => r::INVALID_PARAM2,
            Field::Param3 => r::INVALID_PARAM3,
            Field::Param4 => r::INVALID_PARAM4,
            Field::X => r::INVALID_PARAM5_X,
            Field::Y => r::INVALID_PARAM6_Y,
            Field::Z => r::INVALID_PARAM7,
        };
        match self {
            MissionError::Item { kind, .. } => match kind {
                ItemError::UnsupportedCommand { .. } => r::UNSUPPORTED,
                ItemError::UnsupportedFrame { .. } => r::UNSUPPORTED_FRAME,
                ItemError::NonFiniteAltitude { field, .. }
                | ItemError::AboveCeiling { field, .. }
                | ItemError::BelowGround { field, .. }
                | ItemError::InvalidParam { field, .. } => for_field(field),
                ItemError::JumpTargetMissing { .. } => r::INVALID_PARAM1,
                ItemError::BadSequence { .. } => r::INVALID_SEQUENCE,
            },
            MissionError::TooManyItems { .. } => r::NO_SPACE,
            MissionError::InvalidLimits { .. } => r::ERROR,
        }
    }
}

/// Check `items` (a whole mission, seq 0..n-1) against `limits` and convert them to steps.
pub fn validate(items: &[MissionItem], limits: &MissionLimits) -> Result<Plan, MissionError> {
    limits.check()?;
    if items.len() > MAX_ITEMS {
        return Err(MissionError::TooManyItems { count: items.len() });
    }
    let steps = items
        .iter()
        .enumerate()
        .map(|(index, item)| {
            to_step(index, item, items.len(), limits)
                .map_err(|kind| MissionError::Item { item: index, kind })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Plan { steps })
}

/// As [`validate`], but every problem, not only the first: one error per bad item, in item
/// order (a file checked by `mission check` or loaded at start says all that is wrong with
/// it at once).
pub fn validate_all(
    items: &[MissionItem],
    limits: &MissionLimits,
) -> Result<Plan, Vec<MissionError>> {
    limits.check().map_err(|e| vec![e])?;
    if items.len() > MAX_ITEMS {
        return Err(vec![MissionError::TooManyItems { count: items.len() }]);
    }
    let mut steps = Vec::with_capacity(items.len());
    let mut errors = Vec::new();
    for (index, item) in items.iter().enumerate() {
        match to_step(index, item, items.len(), limits) {
            Ok(step) => steps.push(step),
            Err(kind) => errors.push(MissionError::Item { item: index, kind }),
        }
    }
    if errors.is_empty() {
        Ok(Plan { steps })
    } else {
        Err(errors)
    }
}

/// An item whose target the vehicle is already at when the item starts: it completes at once
/// (QGroundControl's `simple_square.plan`, 20 m above a home of 10 m, is all such items).
#[derive(Debug, Clone, PartialEq)]
pub struct NearStart {
    /// The item (its seq).
    pub item: usize,
    /// Its target, m AMSL.
    pub target_m: f64,
    /// Where the vehicle will be when it starts, m AMSL: home for the first target, else the
    /// previous target.
    pub from_m: f64,
    /// `None`: from home; `Some(i)`: from item `i`'s target.
    pub from_item: Option<usize>,
    /// The acceptance band, m.
    pub acceptance_m: f64,
}

impl std::fmt::Display for NearStart {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let from = match self.from_item {
            None => "home".to_string(),
            Some(i) => format!("item {i}'s target"),
        };
        write!(
            f,
            "mission item {}: target {:.1} m AMSL is within the {:.0} m acceptance band of \
             {from} ({:.1} m AMSL), where the vehicle will be: it completes at once",
            self.item, self.target_m, self.acceptance_m, self.from_m
        )
    }
}

/// The items of `plan` that are done on arrival (takeoff, land, a waypoint without a hold
/// time) and whose altitude target lies within `acceptance_m` (MIS_ACCEPT) of where the vehicle
/// will be when they start, taking the steps in order (jumps not followed: the
/// first pass, which is what a mission flown from item 0 does first). A warning, not an
/// error: holding an altitude for a while is a mission too.
pub fn near_start_targets(plan: &Plan, home_m: f64, acceptance_m: f64) -> Vec<NearStart> {
    let mut at_m = home_m;
    let mut at_item = None;
    let mut out = Vec::new();
    for (i, step) in plan.steps().iter().enumerate() {
        let target = match *step {
            Step::Takeoff { altitude_m }
            | Step::Waypoint { altitude_m, .. }
            | Step::ChangeAltitude { altitude_m } => Some(altitude_m),
            Step::LoiterTime { altitude_m, .. } | Step::LoiterUnlimited { altitude_m } => {
                altitude_m
            }
            Step::Land { ground_altitude_m } => Some(ground_altitude_m),
            Step::Delay { .. } | Step::ConditionDelay { .. } | Step::Jump { .. } => None,
        };
        let Some(target_m) = target else { continue };
        // Only items that are done on arrival complete early: a DO_CHANGE_ALTITUDE continues
        // at once by design, a loiter or a waypoint with a hold time still holds.
        let done_on_arrival = matches!(
            step,
            Step::Takeoff { .. } | Step::Land { .. } | Step::Waypoint { hold_s: 0.0, .. }
        );
        if done_on_arrival && (target_m - at_m).abs() <= acceptance_m {
            out.push(NearStart {
                item: i,
                target_m,
                from_m: at_m,
                from_item: at_item,
                acceptance_m,
            });
        }
        at_m = target_m;
        at_item = Some(i);
    }
    out
}

/// Check item `index` of a mission of `count` items on its own: everything [`validate`]
/// checks except what needs the other items (nothing, today: DO_JUMP targets are checked
/// against `count`). The error names the item.
pub fn validate_item(
    index: usize,
    item: &MissionItem,
    count: usize,
    limits: &MissionLimits,
) -> Result<Step, MissionError> {
    limits.check()?;
    to_step(index, item, count, limits).map_err(|kind| MissionError::Item { item: index, kind })
}

fn to_step(
    index: usize,
    item: &MissionItem,
    count: usize,
    limits: &MissionLimits,
) -> Result<Step, ItemError> {
    if usize::from(item.seq) != index {
        return Err(ItemError::BadSequence {
            expected: index,
            found: item.seq,
        });
    }
    if item.frame > MAX_MAV_FRAME {
        return Err(ItemError::UnsupportedFrame {
            field: Field::Frame,
            frame: item.frame,
        });
    }
    let z_altitude = || amsl(item.z, item.frame, Field::Z, limits);
    let optional_z_altitude = || {
        if item.z.is_nan() {
            Ok(None)
        } else {
            z_altitude().map(Some)
        }
    };
    Ok(match item.command {
        cmd::NAV_TAKEOFF => Step::Takeoff {
            altitude_m: z_altitude()?,
        },
        cmd::NAV_WAYPOINT => Step::Waypoint {
            altitude_m: z_altitude()?,
            hold_s: if item.param1.is_nan() {
                0.0
            } else {
                seconds(item.param1, Field::Param1)?
            },
        },
        cmd::DO_CHANGE_ALTITUDE => Step::ChangeAltitude {
            altitude_m: amsl(
                item.param1,
                frame_param(item.param2)?,
                Field::Param1,
                limits,
            )?,
        },
        cmd::NAV_LOITER_TIME => Step::LoiterTime {
            altitude_m: optional_z_altitude()?,
            time_s: seconds(item.param1, Field::Param1)?,
        },
        cmd::NAV_LOITER_UNLIM => Step::LoiterUnlimited {
            altitude_m: optional_z_altitude()?,
        },
        cmd::NAV_DELAY => {
            if item.param1 == -1.0 {
                return Err(ItemError::InvalidParam {
                    field: Field::Param1,
                    value: item.param1,
                    expected: "a delay in seconds: the time-of-day form (-1) needs a UTC \
                               clock, and the executor runs on mission time",
                });
            }
            Step::Delay {
                time_s: seconds(item.param1, Field::Param1)?,
            }
        }
        cmd::CONDITION_DELAY => Step::ConditionDelay {
            time_s: seconds(item.param1, Field::Param1)?,
        },
        cmd::DO_JUMP => Step::Jump {
            target_seq: jump_target(item.param1, count)?,
            repeat: repeat(item.param2)?,
        },
        cmd::NAV_LAND => Step::Land {
            ground_altitude_m: z_altitude()?,
        },
        command => return Err(ItemError::UnsupportedCommand { command }),
    })
}

/// An altitude in `frame` converted to m AMSL and checked against the limits.
fn amsl(value: f32, frame: u8, field: Field, limits: &MissionLimits) -> Result<f64, ItemError> {
    // One conversion for items and commands (`super::frame`); a frame it refuses is
    // reported on the field that carried it: the item frame, or DO_CHANGE_ALTITUDE's param2.
    let base_m = super::frame::to_amsl_m(0.0, frame, limits.home_altitude_m).map_err(|_| {
        let field = if field == Field::Z {
            Field::Frame
        } else {
            Field::Param2
        };
        ItemError::UnsupportedFrame { field, frame }
    })?;
    if !value.is_finite() {
        return Err(ItemError::NonFiniteAltitude { field, value });
    }
    let altitude_m = base_m + f64::from(value);
    if altitude_m > limits.max_altitude_m {
        return Err(ItemError::AboveCeiling {
            field,
            altitude_m,
            limit_m: limits.max_altitude_m,
        });
    }
    if altitude_m < limits.min_altitude_m {
        return Err(ItemError::BelowGround {
            field,
            altitude_m,
            limit_m: limits.min_altitude_m,
        });
    }
    Ok(altitude_m)
}

/// DO_CHANGE_ALTITUDE's param2, a `MAV_FRAME` carried in a float.
fn frame_param(value: f32) -> Result<u8, ItemError> {
    if value.fract() == 0.0 && (0.0..=255.0).contains(&value) {
        Ok(value as u8)
    } else {
        Err(ItemError::InvalidParam {
            field: Field::Param2,
            value,
            expected: "a MAV_FRAME number",
        })
    }
}

fn seconds(value: f32, field: Field) -> Result<f64, ItemError> {
    if value.is_finite() && value >= 0.0 {
        Ok(f64::from(value))
    } else {
        Err(ItemError::InvalidParam {
            field,
            value,
            expected: "a time in seconds, finite and >= 0",
        })
    }
}

fn jump_target(value: f32, count: usize) -> Result<u16, ItemError> {
    if value.fract() == 0.0 && value >= 0.0 && (value as usize) < count {
        Ok(value as u16)
    } else {
        Err(ItemError::JumpTargetMissing {
            target: value,
            count,
        })
    }
}

fn repeat(value: f32) -> Result<Repeat, ItemError> {
    if value == -1.0 {
        Ok(Repeat::Forever)
    } else if value.fract() == 0.0 && (0.0..=f32::from(u16::MAX)).contains(&value) {
        Ok(Repeat::Times(value as u16))
    } else {
        Err(ItemError::InvalidParam {
            field: Field::Param2,
            value,
            expected: "a repeat count: an integer >= 0, or -1 for forever",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::item::frame::{GLOBAL, GLOBAL_RELATIVE_ALT, MISSION};

    fn item(seq: u16, command: u16, frame: u8, z: f32) -> MissionItem {
        MissionItem {
            seq,
            frame,
            command,
            autocontinue: true,
            z,
            ..Default::default()
        }
    }

    fn with_params(mut item: MissionItem, p1: f32, p2: f32) -> MissionItem {
        item.param1 = p1;
        item.param2 = p2;
        item
    }

    fn limits() -> MissionLimits {
        MissionLimits::default()
    }

    fn error_of(items: &[MissionItem]) -> (usize, ItemError) {
        match validate(items, &limits()) {
            Err(MissionError::Item { item, kind }) => (item, kind),
            other => panic!("expected an item error, got {other:?}"),
        }
    }

    #[test]
    fn empty_mission_is_a_plan_without_steps() {
        let plan = validate(&[], &limits()).unwrap();
        assert!(plan.is_empty());
    }

    #[test]
    fn converts_every_supported_command() {
        let items = [
            item(0, cmd::NAV_TAKEOFF, GLOBAL, 20_000.0),
            with_params(item(1, cmd::NAV_WAYPOINT, GLOBAL, 19_000.0), 30.0, 0.0),
            with_params(
                item(2, cmd::DO_CHANGE_ALTITUDE, MISSION, 0.0),
                500.0,
                GLOBAL_RELATIVE_ALT.into(),
            ),
            with_params(item(3, cmd::NAV_LOITER_TIME, GLOBAL, 15_000.0), 600.0, 0.0),
            with_params(item(4, cmd::NAV_LOITER_TIME, MISSION, f32::NAN), 60.0, 0.0),
            item(5, cmd::NAV_LOITER_UNLIM, GLOBAL_RELATIVE_ALT, 90.0),
            with_params(item(6, cmd::NAV_DELAY, MISSION, 0.0), 5000.0, -1.0),
            with_params(item(7, cmd::CONDITION_DELAY, MISSION, 0.0), 12.5, 0.0),
            with_params(item(8, cmd::DO_JUMP, MISSION, 0.0), 1.0, 3.0),
            with_params(item(9, cmd::DO_JUMP, MISSION, 0.0), 0.0, -1.0),
            item(10, cmd::NAV_LAND, GLOBAL_RELATIVE_ALT, 0.0),
        ];
        let plan = validate(&items, &limits()).unwrap();
        assert_eq!(
            plan.steps(),
            &[
                Step::Takeoff {
                    altitude_m: 20_000.0
                },
                Step::Waypoint {
                    altitude_m: 19_000.0,
                    hold_s: 30.0
                },
                Step::ChangeAltitude { altitude_m: 510.0 },
                Step::LoiterTime {
                    altitude_m: Some(15_000.0),
                    time_s: 600.0
                },
                Step::LoiterTime {
                    altitude_m: None,
                    time_s: 60.0
                },
                Step::LoiterUnlimited {
                    altitude_m: Some(100.0)
                },
                Step::Delay { time_s: 5000.0 },
                Step::ConditionDelay { time_s: 12.5 },
                Step::Jump {
                    target_seq: 1,
                    repeat: Repeat::Times(3)
                },
                Step::Jump {
                    target_seq: 0,
                    repeat: Repeat::Forever
                },
                Step::Land {
                    ground_altitude_m: 10.0
                },
            ]
        );
    }

    #[test]
    fn horizontal_position_is_ignored() {
        let mut wp = item(
            0,
            cmd::NAV_WAYPOINT,
            crate::mission::item::frame::GLOBAL_INT,
            1000.0,
        );
        wp.x = 473_977_418;
        wp.y = 85_455_939;
        wp.param2 = 5.0; // acceptance radius
        wp.param4 = f32::NAN; // yaw
        let at_null_island = item(0, cmd::NAV_WAYPOINT, GLOBAL, 1000.0);
        assert_eq!(
            validate(&[wp], &limits()),
            validate(&[at_null_island], &limits())
        );
    }

    #[test]
    fn waypoint_nan_hold_means_no_hold() {
        let wp = with_params(item(0, cmd::NAV_WAYPOINT, GLOBAL, 1000.0), f32::NAN, 0.0);
        assert_eq!(
            validate(&[wp], &limits()).unwrap().steps(),
            &[Step::Waypoint {
                altitude_m: 1000.0,
                hold_s: 0.0
            }]
        );
    }

    #[test]
    fn unsupported_command_names_item_and_id() {
        let items = [
            item(0, cmd::NAV_TAKEOFF, GLOBAL, 100.0),
            item(1, 999, GLOBAL, 100.0),
        ];
        let (index, kind) = error_of(&items);
        assert_eq!(index, 1);
        assert_eq!(kind, ItemError::UnsupportedCommand { command: 999 });
        let text = validate(&items, &limits()).unwrap_err().to_string();
        assert!(
            text.starts_with("mission item 1: command 999 is not supported"),
            "{text}"
        );
        let turns = error_of(&[item(0, cmd::NAV_LOITER_TURNS, GLOBAL, 100.0)]);
        assert!(turns.1.to_string().contains("18 (NAV_LOITER_TURNS)"));
    }

    #[test]
    fn unsupported_frames() {
        let local = item(0, cmd::NAV_WAYPOINT, 1, 100.0);
        assert_eq!(
            error_of(&[local]),
            (
                0,
                ItemError::UnsupportedFrame {
                    field: Field::Frame,
                    frame: 1
                }
            )
        );
        let terrain = with_params(item(0, cmd::DO_CHANGE_ALTITUDE, GLOBAL, 0.0), 100.0, 10.0);
        assert_eq!(
            error_of(&[terrain]).1,
            ItemError::UnsupportedFrame {
                field: Field::Param2,
                frame: 10
            }
        );
        let mission_frame = item(0, cmd::NAV_TAKEOFF, MISSION, 100.0);
        assert!(matches!(
            error_of(&[mission_frame]).1,
            ItemError::UnsupportedFrame { .. }
        ));
    }

    #[test]
    fn undefined_frame_numbers_are_refused_even_where_the_frame_is_ignored() {
        let items = [with_params(item(0, cmd::NAV_DELAY, 22, 0.0), 5.0, -1.0)];
        let (index, kind) = error_of(&items);
        assert_eq!(index, 0);
        assert_eq!(
            kind,
            ItemError::UnsupportedFrame {
                field: Field::Frame,
                frame: 22
            }
        );
        let ok = [with_params(item(0, cmd::NAV_DELAY, 21, 0.0), 5.0, -1.0)];
        assert!(validate(&ok, &limits()).is_ok());
    }

    #[test]
    fn validate_item_checks_one_item_against_the_announced_count() {
        let jump = with_params(item(1, cmd::DO_JUMP, MISSION, 0.0), 4.0, 1.0);
        assert!(validate_item(1, &jump, 5, &limits()).is_ok());
        let err = validate_item(1, &jump, 4, &limits()).unwrap_err();
        assert_eq!(err.item(), Some(1));
        assert_eq!(
            err.to_mav_mission_result(),
            mav_mission_result::INVALID_PARAM1
        );
        let high = item(2, cmd::NAV_TAKEOFF, GLOBAL, 30_000.0);
        let err = validate_item(2, &high, 3, &limits()).unwrap_err();
        assert_eq!(
            err.to_mav_mission_result(),
            mav_mission_result::INVALID_PARAM7
        );
    }

    #[test]
    fn non_finite_altitudes() {
        for z in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            let items = [
                item(0, cmd::NAV_TAKEOFF, GLOBAL, 100.0),
                item(1, cmd::NAV_WAYPOINT, GLOBAL, 100.0),
                item(2, cmd::NAV_WAYPOINT, GLOBAL, z),
            ];
            let (index, kind) = error_of(&items);
            assert_eq!(index, 2);
            assert!(matches!(
                kind,
                ItemError::NonFiniteAltitude {
                    field: Field::Z,
                    ..
                }
            ));
        }
        let change = with_params(
            item(0, cmd::DO_CHANGE_ALTITUDE, MISSION, 0.0),
            f32::NAN,
            0.0,
        );
        assert!(matches!(
            error_of(&[change]).1,
            ItemError::NonFiniteAltitude {
                field: Field::Param1,
                ..
            }
        ));
        // Infinity is never "no altitude", not even for a loiter.
        let loiter = item(0, cmd::NAV_LOITER_UNLIM, GLOBAL, f32::INFINITY);
        assert!(matches!(
            error_of(&[loiter]).1,
            ItemError::NonFiniteAltitude { .. }
        ));
    }

    #[test]
    fn altitude_above_ceiling_says_value_and_limit() {
        let items = [
            item(0, cmd::NAV_TAKEOFF, GLOBAL, 20_000.0),
            item(1, cmd::NAV_WAYPOINT, GLOBAL, 40_000.0),
        ];
        let (index, kind) = error_of(&items);
        assert_eq!(index, 1);
        assert_eq!(
            kind,
            ItemError::AboveCeiling {
                field: Field::Z,
                altitude_m: 40_000.0,
                limit_m: 20_500.0
            }
        );
        let text = kind.to_string();
        assert!(
            text.contains("40000 m") && text.contains("20500 m"),
            "{text}"
        );
        // A relative altitude counts from home: 20 495 m above a 10 m home is too high.
        let relative = item(0, cmd::NAV_TAKEOFF, GLOBAL_RELATIVE_ALT, 20_495.0);
        assert!(matches!(
            error_of(&[relative]).1,
            ItemError::AboveCeiling { altitude_m, .. } if altitude_m == 20_505.0
        ));
    }

    #[test]
    fn altitude_below_ground() {
        let land = item(0, cmd::NAV_LAND, GLOBAL, -5.0);
        assert_eq!(
            error_of(&[land]),
            (
                0,
                ItemError::BelowGround {
                    field: Field::Z,
                    altitude_m: -5.0,
                    limit_m: 0.0
                }
            )
        );
        let relative = item(0, cmd::NAV_WAYPOINT, GLOBAL_RELATIVE_ALT, -11.0);
        assert!(matches!(
            error_of(&[relative]).1,
            ItemError::BelowGround { .. }
        ));
    }

    #[test]
    fn jump_to_missing_item() {
        let items = [
            item(0, cmd::NAV_TAKEOFF, GLOBAL, 100.0),
            with_params(item(1, cmd::DO_JUMP, MISSION, 0.0), 2.0, 1.0),
        ];
        assert_eq!(
            error_of(&items),
            (
                1,
                ItemError::JumpTargetMissing {
                    target: 2.0,
                    count: 2
                }
            )
        );
        for target in [-1.0, 0.5, f32::NAN] {
            let jump = with_params(item(0, cmd::DO_JUMP, MISSION, 0.0), target, 1.0);
            assert!(matches!(
                error_of(&[jump]).1,
                ItemError::JumpTargetMissing { .. }
            ));
        }
    }

    #[test]
    fn jump_repeat_must_be_a_count_or_forever() {
        for bad in [-2.0, 1.5, f32::NAN, 70_000.0] {
            let jump = with_params(item(0, cmd::DO_JUMP, MISSION, 0.0), 0.0, bad);
            assert!(matches!(
                error_of(&[jump]).1,
                ItemError::InvalidParam {
                    field: Field::Param2,
                    ..
                }
            ));
        }
    }

    #[test]
    fn sequence_numbers_must_be_0_to_n_minus_1() {
        let items = [
            item(0, cmd::NAV_TAKEOFF, GLOBAL, 100.0),
            item(2, cmd::NAV_WAYPOINT, GLOBAL, 100.0),
        ];
        assert_eq!(
            error_of(&items),
            (
                1,
                ItemError::BadSequence {
                    expected: 1,
                    found: 2
                }
            )
        );
        let starts_at_one = [item(1, cmd::NAV_TAKEOFF, GLOBAL, 100.0)];
        assert_eq!(error_of(&starts_at_one).0, 0);
    }

    #[test]
    fn bad_times() {
        for (command, value) in [
            (cmd::NAV_DELAY, -1.0),
            (cmd::NAV_DELAY, -3.0),
            (cmd::NAV_DELAY, f32::NAN),
            (cmd::CONDITION_DELAY, f32::INFINITY),
            (cmd::NAV_LOITER_TIME, -1.0),
            (cmd::NAV_WAYPOINT, -0.5),
        ] {
            let bad = with_params(item(0, command, GLOBAL, 100.0), value, 0.0);
            assert!(
                matches!(
                    error_of(&[bad]).1,
                    ItemError::InvalidParam {
                        field: Field::Param1,
                        ..
                    }
                ),
                "command {command} param1 {value}"
            );
        }
        let time_of_day = with_params(item(0, cmd::NAV_DELAY, MISSION, 0.0), -1.0, 12.0);
        assert!(error_of(&[time_of_day]).1.to_string().contains("UTC"));
    }

    #[test]
    fn bad_limits_are_refused() {
        let nan_ceiling = MissionLimits {
            max_altitude_m: f64::NAN,
            ..limits()
        };
        assert!(matches!(
            validate(&[], &nan_ceiling),
            Err(MissionError::InvalidLimits {
                field: "max_altitude_m",
                ..
            })
        ));
        let home_underground = MissionLimits {
            home_altitude_m: -1.0,
            ..limits()
        };
        assert!(matches!(
            validate(&[], &home_underground),
            Err(MissionError::InvalidLimits {
                field: "home_altitude_m",
                ..
            })
        ));
    }

    #[test]
    fn too_many_items() {
        let items = vec![MissionItem::default(); MAX_ITEMS + 1];
        let error = validate(&items, &limits()).unwrap_err();
        assert_eq!(
            error,
            MissionError::TooManyItems {
                count: MAX_ITEMS + 1
            }
        );
        assert_eq!(error.to_mav_mission_result(), mav_mission_result::NO_SPACE);
    }

    #[test]
    fn mav_mission_result_codes() {
        use mav_mission_result as r;
        let code = |items: &[MissionItem]| {
            validate(items, &limits())
                .unwrap_err()
                .to_mav_mission_result()
        };
        assert_eq!(code(&[item(0, 999, GLOBAL, 0.0)]), r::UNSUPPORTED);
        assert_eq!(
            code(&[item(0, cmd::NAV_WAYPOINT, 1, 0.0)]),
            r::UNSUPPORTED_FRAME
        );
        assert_eq!(
            code(&[item(0, cmd::NAV_WAYPOINT, GLOBAL, 1e6)]),
            r::INVALID_PARAM7
        );
        assert_eq!(
            code(&[item(0, cmd::NAV_WAYPOINT, GLOBAL, f32::NAN)]),
            r::INVALID_PARAM7
        );
        assert_eq!(
            code(&[with_params(
                item(0, cmd::NAV_DELAY, MISSION, 0.0),
                -5.0,
                0.0
            )]),
            r::INVALID_PARAM1
        );
        assert_eq!(
            code(&[with_params(item(0, cmd::DO_JUMP, MISSION, 0.0), 0.0, -7.0)]),
            r::INVALID_PARAM2
        );
        assert_eq!(
            code(&[with_params(item(0, cmd::DO_JUMP, MISSION, 0.0), 4.0, 1.0)]),
            r::INVALID_PARAM1
        );
        assert_eq!(
            code(&[with_params(
                item(0, cmd::DO_CHANGE_ALTITUDE, MISSION, 0.0),
                9e4,
                0.0
            )]),
            r::INVALID_PARAM1
        );
        assert_eq!(
            code(&[item(3, cmd::NAV_WAYPOINT, GLOBAL, 0.0)]),
            r::INVALID_SEQUENCE
        );
        let bad_limits = MissionLimits {
            min_altitude_m: f64::INFINITY,
            ..limits()
        };
        assert_eq!(
            validate(&[], &bad_limits)
                .unwrap_err()
                .to_mav_mission_result(),
            r::ERROR
        );
        // The values themselves, as in common.xml.
        assert_eq!(
            [
                r::ACCEPTED,
                r::ERROR,
                r::UNSUPPORTED_FRAME,
                r::UNSUPPORTED,
                r::NO_SPACE,
                r::INVALID
            ],
            [0, 1, 2, 3, 4, 5]
        );
        assert_eq!(
            [
                r::INVALID_PARAM1,
                r::INVALID_PARAM4,
                r::INVALID_PARAM5_X,
                r::INVALID_PARAM6_Y
            ],
            [6, 9, 10, 11]
        );
        assert_eq!(
            [
                r::INVALID_PARAM7,
                r::INVALID_SEQUENCE,
                r::DENIED,
                r::OPERATION_CANCELLED
            ],
            [12, 13, 14, 15]
        );
    }

    #[test]
    fn limits_config_rejects_typos() {
        let parsed: MissionLimits = serde_json::from_str(r#"{"max_altitude_m": 21000}"#).unwrap();
        assert_eq!(parsed.max_altitude_m, 21_000.0);
        assert_eq!(parsed.home_altitude_m, 10.0);
        assert!(serde_json::from_str::<MissionLimits>(r#"{"max_altitude": 21000}"#).is_err());
    }
}
