//! Mission files: QGroundControl `.plan` JSON and `QGC WPL 110` text, read into
//! [`MissionItem`]s and written back.
//!
//! # Layout
//! - [`qgc_plan`]: the QGroundControl `.plan` reader and writer. A `.plan` is a JSON
//!   document (`fileType` "Plan") holding the mission as a list of `SimpleItem`s, each with
//!   its `command`, `frame` and seven `params`, next to a geofence and rally points.
//! - [`wpl`]: the `QGC WPL 110` reader and writer. A WPL file (`.waypoints`, as MAVProxy
//!   and ArduPilot's tools write it) is a header line and one 12-column row per item.
//! - This module: the types both share ([`MissionFile`], [`HomePosition`], [`Location`],
//!   [`ParseError`], [`FileError`]) and the entry points that read a file of either format,
//!   told apart by content ([`read_file`], [`load_file`], [`load_and_validate`], [`parse`]).
//!
//! # Home and row 0
//! Both formats number mission items the ArduPilot way, with home in slot 0:
//! - `QGC WPL 110`: row 0 is home (ArduPilot keeps home in mission slot 0; QGroundControl
//!   reads row 0 of a 110 file as the planned home position). MAVProxy's `mavwp.py` loads
//!   every row, home included, and `wp load` uploads them all with their row numbers, so
//!   an ArduPilot vehicle receives home as seq 0 and the mission from seq 1.
//! - `.plan`: `plannedHomePosition` is home; item `i` of `mission.items` is mission slot
//!   `i + 1` (its `doJumpId`), and DO_JUMP param1 names the target's `doJumpId`.
//!
//! This autopilot has no home slot (like PX4, and like QGroundControl's treatment of any
//! non-ArduPilot vehicle): home is the launch point, given to validation, and mission item
//! 0 is the first real item. So the readers drop the home row, number the items from 0, and
//! move every DO_JUMP target down by one, exactly what QGroundControl does before it
//! uploads to such a vehicle. The writers do the reverse. A `.plan` and a `.waypoints` file
//! of the same mission therefore yield the same items.
//!
//! # Shared details
//! - x/y are degrees for commands with a position ([`has_location`]) and raw numbers for
//!   the others, as MAVProxy converts them. NaN (JSON `null`) positions become `INT32_MAX`,
//!   MAVLink's "unset" integer.
//! - Errors name the file, the line (WPL, and JSON syntax errors) or the item
//!   (`mission.items[i]`), and the reason; every problem of a file is reported, one line each
//!   ([`parse_all`], [`FileError`]), not only the first.
//! - What is read but not taken as written (keys ignored, rows renumbered) is said in
//!   [`MissionFile::warnings`].
//!
//! Each format's own rules are in its module doc.
//!
//! [`has_location`]: super::item::has_location

pub mod qgc_plan;
pub mod wpl;

use std::fmt;
use std::path::{Path, PathBuf};

use thiserror::Error;

use super::item::{MissionItem, cmd};
use super::validate::{MissionError, MissionLimits, Plan, validate_all};

pub use qgc_plan::{
    IGNORED_KEYS, PLAN_FIRMWARE_TYPE, PLAN_SPEED_MPS, PLAN_VEHICLE_TYPE, parse_plan_json,
    parse_plan_json_all, to_plan_json, to_plan_json_with_fence,
};
pub use wpl::{WPL_HEADER, parse_wpl, parse_wpl_all, to_wpl};

/// The launch point a file names: WPL row 0 or `.plan` `plannedHomePosition`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HomePosition {
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    /// m AMSL.
    pub altitude_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileFormat {
    QgcPlan,
    QgcWpl,
}

/// A mission as read from a file.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionFile {
    pub format: FileFormat,
    /// `None` for a WPL file without rows or a `.plan` whose home has a `null`.
    pub home: Option<HomePosition>,
    /// The mission, numbered from 0 (no home item).
    pub items: Vec<MissionItem>,
    /// Where each item came from in the file (same length as `items`).
    pub sources: Vec<Location>,
    /// The geofence, as fence items (`MISSION_TYPE_FENCE`, commands 5001-5004, numbered
    /// from 0; [`crate::fence`]): a `.plan`'s `geoFence`; always empty for WPL (MAVProxy
    /// keeps fences in files of their own, loaded with `fence load`).
    pub fence: Vec<MissionItem>,
    /// What was read but not taken as written, for the operator: keys ignored
    /// ([`qgc_plan::IGNORED_KEYS`], once per key), WPL rows renumbered. Each names its place.
    pub warnings: Vec<String>,
}

/// A place in a mission file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Location {
    /// 1-based line number.
    Line(usize),
    /// 0-based index into `.plan` `mission.items`.
    Item(usize),
    /// A `.plan` key.
    Key(&'static str),
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Line(line) => write!(f, "line {line}"),
            Location::Item(index) => write!(f, "mission.items[{index}]"),
            Location::Key(key) => f.write_str(key),
        }
    }
}

/// Why a file's text could not be read as a mission.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParseReason {
    #[error(
        "bad header {found:?}: expected \"{WPL_HEADER}\" (or a QGroundControl .plan JSON file)"
    )]
    BadHeader { found: String },
    #[error(
        "{found} columns, expected 12: index current frame command param1 param2 param3 \
         param4 x y z autocontinue"
    )]
    ColumnCount { found: usize },
    #[error("column {column} ({name}): {text:?} is not {expected}")]
    Number {
        column: usize,
        name: &'static str,
        text: String,
        expected: &'static str,
    },
    #[error("DO_JUMP to row 0, which is home, not a mission item")]
    JumpToHome,
    #[error("{field} = {value} does not fit MISSION_ITEM_INT")]
    OutOfRange { field: &'static str, value: f64 },
    #[error("invalid JSON: {0}")]
    Json(String),
    #[error("not a QGroundControl plan: {0}")]
    NotAPlan(String),
    #[error("complex items unsupported (complexItemType {kind:?}): only SimpleItem can be loaded")]
    ComplexItem { kind: String },
    #[error("DO_JUMP target doJumpId {0} is not the doJumpId of any item")]
    JumpIdMissing(f64),
    #[error("{0} unsupported: the balloon cannot steer horizontally")]
    Horizontal(&'static str),
}

/// [`ParseReason`] and where in the text it applies.
#[derive(Debug, Clone, PartialEq, Error)]
pub struct ParseError {
    pub location: Option<Location>,
    pub reason: ParseReason,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.location {
            Some(location) => write!(f, "{location}: {}", self.reason),
            None => write!(f, "{}", self.reason),
        }
    }
}

fn at(location: Location, reason: ParseReason) -> ParseError {
    ParseError {
        location: Some(location),
        reason,
    }
}

/// A mission file that could not be read, parsed or validated.
#[derive(Debug, Error)]
pub enum FileError {
    #[error("cannot read {}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {error}{}", path.display(), more_lines(path, more))]
    Parse {
        path: PathBuf,
        error: Box<ParseError>,
        /// The other problems of the file, in file order (every one is reported).
        more: Vec<ParseError>,
    },
    #[error("{}: {}{}", path.display(), describe_invalid(location, error), more_invalid(path, more))]
    Invalid {
        path: PathBuf,
        /// Where the offending item is in the file, if the error is about one.
        location: Option<Location>,
        error: Box<MissionError>,
        /// The other invalid items, with where they are in the file.
        more: Vec<(Option<Location>, MissionError)>,
    },
}

impl FileError {
    /// How many problems the error reports.
    pub fn count(&self) -> usize {
        match self {
            FileError::Io { .. } => 1,
            FileError::Parse { more, .. } => 1 + more.len(),
            FileError::Invalid { more, .. } => 1 + more.len(),
        }
    }

    fn parse(path: &Path, mut errors: Vec<ParseError>) -> Self {
        let error = Box::new(errors.remove(0));
        FileError::Parse {
            path: path.to_owned(),
            error,
            more: errors,
        }
    }

    /// The validation errors of `file` (at least one), each with its place in the file.
    pub fn invalid(path: &Path, file: &MissionFile, errors: Vec<MissionError>) -> Self {
        let mut located: Vec<(Option<Location>, MissionError)> = errors
            .into_iter()
            .map(|e| (e.item().and_then(|i| file.sources.get(i).copied()), e))
            .collect();
        let (location, error) = located.remove(0);
        FileError::Invalid {
            path: path.to_owned(),
            location,
            error: Box::new(error),
            more: located,
        }
    }
}

fn more_lines(path: &Path, more: &[ParseError]) -> String {
    more.iter()
        .map(|e| format!("\n{}: {e}", path.display()))
        .collect()
}

fn more_invalid(path: &Path, more: &[(Option<Location>, MissionError)]) -> String {
    more.iter()
        .map(|(l, e)| format!("\n{}: {}", path.display(), describe_invalid(l, e)))
        .collect()
}

fn describe_invalid(location: &Option<Location>, error: &MissionError) -> String {
    match (location, error) {
        (Some(location), MissionError::Item { item, kind }) => {
            format!("{location} (mission item {item}): {kind}")
        }
        _ => error.to_string(),
    }
}

/// Read a mission file of either format (told apart by content, not by name).
pub fn read_file(path: impl AsRef<Path>) -> Result<MissionFile, FileError> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|source| FileError::Io {
        path: path.to_owned(),
        source,
    })?;
    parse_all(&text).map_err(|errors| FileError::parse(path, errors))
}

/// The mission items of a file, numbered from 0.
pub fn load_file(path: impl AsRef<Path>) -> Result<Vec<MissionItem>, FileError> {
    read_file(path).map(|file| file.items)
}

/// Read and validate a mission file; validation errors name the line or item of the file.
pub fn load_and_validate(
    path: impl AsRef<Path>,
    limits: &MissionLimits,
) -> Result<Plan, FileError> {
    let path = path.as_ref();
    let file = read_file(path)?;
    validate_all(&file.items, limits).map_err(|errors| FileError::invalid(path, &file, errors))
}

/// Parse either format: JSON if the text starts with `{`, otherwise `QGC WPL`. The first
/// error only; [`parse_all`] gives every one.
pub fn parse(text: &str) -> Result<MissionFile, ParseError> {
    parse_all(text).map_err(|mut errors| errors.swap_remove(0))
}

/// Parse either format, reporting every problem (at least one on error).
pub fn parse_all(text: &str) -> Result<MissionFile, Vec<ParseError>> {
    if without_bom(text).trim_start().starts_with('{') {
        parse_plan_json_all(text)
    } else {
        parse_wpl_all(text)
    }
}

fn without_bom(text: &str) -> &str {
    text.strip_prefix('\u{feff}').unwrap_or(text)
}

// ---------------------------------------------------------------------------------------
// Numbering and units shared by both formats

/// DO_JUMP param1 as files number items (home = 0), other params as they are.
fn jump_param_out(item: &MissionItem) -> f32 {
    if item.command == cmd::DO_JUMP {
        item.param1 + 1.0
    } else {
        item.param1
    }
}

/// x/y from file units: degrees (times 1e7) for positions, the number itself otherwise
/// (truncated, as Python's `int()` in MAVProxy does). NaN is MAVLink's unset `INT32_MAX`.
fn file_to_int(value: f64, location: bool, field: &'static str) -> Result<i32, ParseReason> {
    if value.is_nan() {
        return Ok(i32::MAX);
    }
    let scaled = if location {
        (value * 1e7).round()
    } else {
        value.trunc()
    };
    if scaled.is_finite() && (f64::from(i32::MIN)..=f64::from(i32::MAX)).contains(&scaled) {
        Ok(scaled as i32)
    } else {
        Err(ParseReason::OutOfRange { field, value })
    }
}

/// Fixtures for the reader/writer tests of both formats.
#[cfg(test)]
mod test_fixtures {
    use super::*;
    use crate::mission::item::frame;

    pub(super) fn home() -> HomePosition {
        HomePosition {
            latitude_deg: 47.397_741_8,
            longitude_deg: 8.545_593_9,
            altitude_m: 488.5,
        }
    }

    pub(super) fn mixed_items() -> Vec<MissionItem> {
        let base = MissionItem {
            autocontinue: true,
            ..Default::default()
        };
        vec![
            MissionItem {
                seq: 0,
                frame: frame::GLOBAL_RELATIVE_ALT,
                command: cmd::NAV_TAKEOFF,
                param4: f32::NAN,
                x: 473_977_418,
                y: 85_455_939,
                z: 1000.0,
                current: true,
                ..base
            },
            MissionItem {
                seq: 1,
                frame: frame::GLOBAL,
                command: cmd::NAV_WAYPOINT,
                param1: 0.1,
                x: -337_000_001,
                y: i32::MAX,
                z: 1234.5,
                ..base
            },
            MissionItem {
                seq: 2,
                frame: frame::MISSION,
                command: cmd::DO_JUMP,
                param1: 0.0,
                param2: -1.0,
                ..base
            },
            MissionItem {
                seq: 3,
                frame: frame::MISSION,
                command: cmd::CONDITION_DELAY,
                param1: 12.0,
                x: 7,
                y: -3,
                autocontinue: false,
                ..base
            },
        ]
    }

    /// Items equal field by field, NaN equal to NaN.
    pub(super) fn same(a: &[MissionItem], b: &[MissionItem]) -> bool {
        let bits = |i: &MissionItem| {
            (
                i.seq,
                i.frame,
                i.command,
                i.autocontinue,
                [i.param1, i.param2, i.param3, i.param4, i.z].map(f32::to_bits),
                i.x,
                i.y,
            )
        };
        a.len() == b.len() && a.iter().zip(b).all(|(a, b)| bits(a) == bits(b))
    }
}
