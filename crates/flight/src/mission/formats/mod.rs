//! Mission files: QGroundControl `.plan` JSON and `QGC WPL 110` text, read into
//! [`MissionItem`]s and written back.
//!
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
//! Other details:
//! - WPL: tab- or space-separated, 12 columns `index current frame command p1 p2 p3 p4 x y
//!   z autocontinue`; x/y in degrees. Blank lines and lines starting with `#` are skipped
//!   (mavwp keeps `#` lines as comments). Unlike mavwp, which renumbers rows silently, the
//!   index column must count 0, 1, 2, ...: a row deleted by hand would otherwise shift every
//!   DO_JUMP target without a word.
//! - x/y are degrees for commands with a position ([`has_location`]) and raw numbers for
//!   the others, as MAVProxy converts them. NaN (JSON `null`) positions become `INT32_MAX`,
//!   MAVLink's "unset" integer.
//! - `.plan`: NaN params are written `null` (JSON has no NaN; infinities are written `null`
//!   too). Complex items (surveys, corridor scans) are refused, and so are geofences and
//!   rally points: a balloon cannot steer horizontally to honour them.
//! - Errors name the file, the line (WPL, and JSON syntax errors) or the item
//!   (`mission.items[i]`), and the reason.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde::de::IgnoredAny;
use serde_json::{Value, json};
use thiserror::Error;

use super::item::{MissionItem, cmd, frame, has_location};
use super::validate::{MissionError, MissionLimits, Plan, validate};

/// First line of the text format.
pub const WPL_HEADER: &str = "QGC WPL 110";

/// `.plan` `firmwareType` written: `MAV_AUTOPILOT_GENERIC`, which also tells QGroundControl
/// not to upload a home item.
pub const PLAN_FIRMWARE_TYPE: u32 = 0;
/// `.plan` `vehicleType` written: `MAV_TYPE_AIRSHIP` ("controlled"); MAVLink's
/// `MAV_TYPE_FREE_BALLOON` is the uncontrolled kind.
pub const PLAN_VEHICLE_TYPE: u32 = 7;
/// `.plan` `cruiseSpeed`/`hoverSpeed` written, m/s. QGroundControl uses them only for its
/// time estimates; a balloon moves with the wind, 10 m/s being a typical stratospheric wind.
pub const PLAN_SPEED_MPS: f64 = 10.0;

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
    #[error(
        "row index {found}, expected {expected}: rows are numbered 0 (home), 1, 2, ... in order"
    )]
    RowIndex { expected: usize, found: u16 },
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
    #[error("{}: {error}", path.display())]
    Parse { path: PathBuf, error: ParseError },
    #[error("{}: {}", path.display(), describe_invalid(location, error))]
    Invalid {
        path: PathBuf,
        /// Where the offending item is in the file, if the error is about one.
        location: Option<Location>,
        error: MissionError,
    },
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
    parse(&text).map_err(|error| FileError::Parse {
        path: path.to_owned(),
        error,
    })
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
    validate(&file.items, limits).map_err(|error| FileError::Invalid {
        path: path.to_owned(),
        location: error
            .item()
            .and_then(|item| file.sources.get(item).copied()),
        error,
    })
}

/// Parse either format: JSON if the text starts with `{`, otherwise `QGC WPL`.
pub fn parse(text: &str) -> Result<MissionFile, ParseError> {
    if without_bom(text).trim_start().starts_with('{') {
        parse_plan_json(text)
    } else {
        parse_wpl(text)
    }
}

fn without_bom(text: &str) -> &str {
    text.strip_prefix('\u{feff}').unwrap_or(text)
}

// ---------------------------------------------------------------------------------------
// QGC WPL 110

/// Parse `QGC WPL 110` text. Row 0 is home; the other rows are the mission.
pub fn parse_wpl(text: &str) -> Result<MissionFile, ParseError> {
    let mut lines = without_bom(text)
        .lines()
        .enumerate()
        .map(|(i, line)| (i + 1, line));
    let header = lines.next().map_or("", |(_, line)| line.trim());
    if header != WPL_HEADER {
        return Err(at(
            Location::Line(1),
            ParseReason::BadHeader {
                found: header.to_owned(),
            },
        ));
    }
    let mut file = MissionFile {
        format: FileFormat::QgcWpl,
        home: None,
        items: Vec::new(),
        sources: Vec::new(),
    };
    let mut rows = 0usize;
    for (number, line) in lines {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let location = Location::Line(number);
        let row = parse_row(line, rows).map_err(|reason| at(location, reason))?;
        if rows == 0 {
            file.home = Some(HomePosition {
                latitude_deg: row.x,
                longitude_deg: row.y,
                altitude_m: f64::from(row.item.z),
            });
        } else {
            file.items
                .push(row.into_item().map_err(|reason| at(location, reason))?);
            file.sources.push(location);
        }
        rows += 1;
    }
    Ok(file)
}

/// One WPL row: the item with x/y still in file units.
struct Row {
    item: MissionItem,
    x: f64,
    y: f64,
}

fn parse_row(line: &str, expected_index: usize) -> Result<Row, ParseReason> {
    let columns: Vec<&str> = line.split_whitespace().collect();
    if columns.len() != 12 {
        return Err(ParseReason::ColumnCount {
            found: columns.len(),
        });
    }
    let text = |column: usize| columns[column];
    let number = |column: usize, name, expected| ParseReason::Number {
        column,
        name,
        text: text(column).to_owned(),
        expected,
    };
    let integer = |column, name| {
        text(column)
            .parse::<u16>()
            .map_err(|_| number(column, name, "an integer 0..=65535"))
    };
    let flag = |column, name| match text(column) {
        "0" => Ok(false),
        "1" => Ok(true),
        _ => Err(number(column, name, "0 or 1")),
    };
    let float = |column, name| {
        text(column)
            .parse::<f32>()
            .map_err(|_| number(column, name, "a number"))
    };
    let double = |column, name| {
        text(column)
            .parse::<f64>()
            .map_err(|_| number(column, name, "a number"))
    };
    let index = integer(0, "index")?;
    if usize::from(index) != expected_index {
        return Err(ParseReason::RowIndex {
            expected: expected_index,
            found: index,
        });
    }
    let frame = text(2)
        .parse::<u8>()
        .map_err(|_| number(2, "frame", "an integer 0..=255"))?;
    Ok(Row {
        item: MissionItem {
            seq: index.saturating_sub(1),
            current: flag(1, "current")?,
            frame,
            command: integer(3, "command")?,
            param1: float(4, "param1")?,
            param2: float(5, "param2")?,
            param3: float(6, "param3")?,
            param4: float(7, "param4")?,
            x: 0,
            y: 0,
            z: float(10, "z")?,
            autocontinue: flag(11, "autocontinue")?,
        },
        x: double(8, "x")?,
        y: double(9, "y")?,
    })
}

impl Row {
    /// The mission item of a row after home: x/y to `MISSION_ITEM_INT` units, DO_JUMP
    /// target from row number to item number.
    fn into_item(self) -> Result<MissionItem, ParseReason> {
        let mut item = self.item;
        let location = has_location(item.command);
        item.x = file_to_int(self.x, location, "x")?;
        item.y = file_to_int(self.y, location, "y")?;
        if item.command == cmd::DO_JUMP {
            if item.param1 == 0.0 {
                return Err(ParseReason::JumpToHome);
            }
            item.param1 -= 1.0;
        }
        Ok(item)
    }
}

/// Render `items` (a mission numbered from 0) as `QGC WPL 110`, with `home` as row 0.
pub fn to_wpl(items: &[MissionItem], home: &HomePosition) -> String {
    let mut text = format!("{WPL_HEADER}\n");
    text += &format!(
        "0\t0\t{}\t{}\t0\t0\t0\t0\t{:.7}\t{:.7}\t{}\t1\n",
        frame::GLOBAL,
        cmd::NAV_WAYPOINT,
        home.latitude_deg,
        home.longitude_deg,
        home.altitude_m
    );
    for (index, item) in items.iter().enumerate() {
        let location = has_location(item.command);
        let param1 = jump_param_out(item);
        text += &format!(
            "{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\t{}\n",
            index + 1,
            u8::from(item.current),
            item.frame,
            item.command,
            param1,
            item.param2,
            item.param3,
            item.param4,
            int_to_wpl(item.x, location),
            int_to_wpl(item.y, location),
            item.z,
            u8::from(item.autocontinue)
        );
    }
    text
}

fn int_to_wpl(value: i32, location: bool) -> String {
    match (location, value) {
        (true, i32::MAX) => "NaN".to_owned(),
        (true, value) => format!("{:.7}", f64::from(value) / 1e7),
        (false, value) => value.to_string(),
    }
}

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

// ---------------------------------------------------------------------------------------
// QGroundControl .plan

#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename_all = "camelCase")]
struct PlanIn {
    file_type: String,
    version: i64,
    #[serde(rename = "groundStation")]
    _ground_station: Option<IgnoredAny>,
    mission: MissionIn,
    geo_fence: Option<Value>,
    rally_points: Option<Value>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename_all = "camelCase")]
struct MissionIn {
    version: i64,
    #[serde(rename = "firmwareType")]
    _firmware_type: Option<IgnoredAny>,
    #[serde(rename = "vehicleType")]
    _vehicle_type: Option<IgnoredAny>,
    #[serde(rename = "cruiseSpeed")]
    _cruise_speed: Option<IgnoredAny>,
    #[serde(rename = "hoverSpeed")]
    _hover_speed: Option<IgnoredAny>,
    #[serde(rename = "globalPlanAltitudeMode")]
    _global_plan_altitude_mode: Option<IgnoredAny>,
    planned_home_position: Option<Vec<Option<f64>>>,
    items: Vec<Value>,
}

/// A `SimpleItem`. `Altitude`, `AltitudeMode` and `AMSLAltAboveTerrain` are QGroundControl's
/// editing aids; `frame` and `params` are what is flown.
#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename_all = "camelCase")]
struct SimpleItemIn {
    #[serde(rename = "type")]
    _kind: IgnoredAny,
    command: u16,
    frame: u8,
    params: [Option<f64>; 7],
    auto_continue: bool,
    do_jump_id: Option<i64>,
    #[serde(rename = "Altitude")]
    _altitude: Option<IgnoredAny>,
    #[serde(rename = "AltitudeMode")]
    _altitude_mode: Option<IgnoredAny>,
    #[serde(rename = "AMSLAltAboveTerrain")]
    _amsl_alt_above_terrain: Option<IgnoredAny>,
}

/// Parse a QGroundControl `.plan` (JSON, `fileType` "Plan", version 1, mission version 2).
pub fn parse_plan_json(text: &str) -> Result<MissionFile, ParseError> {
    let plan: PlanIn = serde_json::from_str(without_bom(text)).map_err(json_error)?;
    let not_a_plan = |key, message: String| at(Location::Key(key), ParseReason::NotAPlan(message));
    if plan.file_type != "Plan" {
        return Err(not_a_plan(
            "fileType",
            format!("fileType {:?}, expected \"Plan\"", plan.file_type),
        ));
    }
    if plan.version != 1 {
        return Err(not_a_plan(
            "version",
            format!("version {}, expected 1", plan.version),
        ));
    }
    if plan.mission.version != 2 {
        return Err(not_a_plan(
            "mission.version",
            format!("mission version {}, expected 2", plan.mission.version),
        ));
    }
    if has_entries(&plan.geo_fence, &["circles", "polygons"]) {
        return Err(at(
            Location::Key("geoFence"),
            ParseReason::Horizontal("a geofence"),
        ));
    }
    if has_entries(&plan.rally_points, &["points"]) {
        return Err(at(
            Location::Key("rallyPoints"),
            ParseReason::Horizontal("rally points"),
        ));
    }
    let home = match plan.mission.planned_home_position.as_deref() {
        None => None,
        Some(&[latitude, longitude, altitude]) => match (latitude, longitude, altitude) {
            (Some(latitude_deg), Some(longitude_deg), Some(altitude_m)) => Some(HomePosition {
                latitude_deg,
                longitude_deg,
                altitude_m,
            }),
            _ => None,
        },
        Some(_) => {
            return Err(not_a_plan(
                "mission.plannedHomePosition",
                "expected [latitude, longitude, altitude]".to_owned(),
            ));
        }
    };

    let mut items = Vec::with_capacity(plan.mission.items.len());
    let mut jump_ids = Vec::with_capacity(plan.mission.items.len());
    for (index, value) in plan.mission.items.into_iter().enumerate() {
        let location = Location::Item(index);
        match value.get("type").and_then(Value::as_str) {
            Some("SimpleItem") => {}
            Some("ComplexItem") => {
                let kind = value.get("complexItemType").and_then(Value::as_str);
                return Err(at(
                    location,
                    ParseReason::ComplexItem {
                        kind: kind.unwrap_or("unknown").to_owned(),
                    },
                ));
            }
            other => {
                return Err(at(
                    location,
                    ParseReason::NotAPlan(format!("item type {other:?}, expected \"SimpleItem\"")),
                ));
            }
        }
        let simple: SimpleItemIn = serde_json::from_value(value)
            .map_err(|e| at(location, ParseReason::NotAPlan(e.to_string())))?;
        let [p1, p2, p3, p4, x, y, z] = simple.params;
        let has_position = has_location(simple.command);
        let seq = u16::try_from(index).map_err(|_| {
            at(
                location,
                ParseReason::OutOfRange {
                    field: "item index",
                    value: index as f64,
                },
            )
        })?;
        let int_param = |value: Option<f64>, field| {
            file_to_int(value.unwrap_or(f64::NAN), has_position, field)
                .map_err(|reason| at(location, reason))
        };
        items.push(MissionItem {
            seq,
            frame: simple.frame,
            command: simple.command,
            current: false,
            autocontinue: simple.auto_continue,
            param1: json_to_f32(p1),
            param2: json_to_f32(p2),
            param3: json_to_f32(p3),
            param4: json_to_f32(p4),
            x: int_param(x, "params[4]")?,
            y: int_param(y, "params[5]")?,
            z: json_to_f32(z),
        });
        jump_ids.push(simple.do_jump_id);
    }
    // DO_JUMP param1 names the target's doJumpId; make it the target's item number.
    for (index, item) in items.iter_mut().enumerate() {
        if item.command != cmd::DO_JUMP {
            continue;
        }
        let id = f64::from(item.param1);
        let target = jump_ids
            .iter()
            .position(|&jump_id| jump_id.is_some_and(|j| j as f64 == id));
        match target {
            Some(target) => item.param1 = target as f32,
            None => return Err(at(Location::Item(index), ParseReason::JumpIdMissing(id))),
        }
    }
    let sources = (0..items.len()).map(Location::Item).collect();
    Ok(MissionFile {
        format: FileFormat::QgcPlan,
        home,
        items,
        sources,
    })
}

/// serde_json's message without its position, which goes into the location instead.
fn json_error(error: serde_json::Error) -> ParseError {
    let message = error.to_string();
    let suffix = format!(" at line {} column {}", error.line(), error.column());
    let message = message.strip_suffix(&suffix).unwrap_or(&message).to_owned();
    let reason = if error.is_data() {
        ParseReason::NotAPlan(message)
    } else {
        ParseReason::Json(message)
    };
    ParseError {
        location: (error.line() > 0).then_some(Location::Line(error.line())),
        reason,
    }
}

fn has_entries(section: &Option<Value>, keys: &[&str]) -> bool {
    section.as_ref().is_some_and(|section| {
        keys.iter().any(|key| {
            section
                .get(key)
                .and_then(Value::as_array)
                .is_some_and(|entries| !entries.is_empty())
        })
    })
}

fn json_to_f32(value: Option<f64>) -> f32 {
    value.map_or(f32::NAN, |value| value as f32)
}

/// Render `items` (a mission numbered from 0) as a QGroundControl `.plan`.
pub fn to_plan_json(items: &[MissionItem], home: &HomePosition) -> String {
    let items: Vec<Value> = items
        .iter()
        .enumerate()
        .map(|(index, item)| {
            let location = has_location(item.command);
            json!({
                "autoContinue": item.autocontinue,
                "command": item.command,
                "doJumpId": index + 1,
                "frame": item.frame,
                "params": [
                    f32_json(jump_param_out(item)),
                    f32_json(item.param2),
                    f32_json(item.param3),
                    f32_json(item.param4),
                    int_json(item.x, location),
                    int_json(item.y, location),
                    f32_json(item.z),
                ],
                "type": "SimpleItem",
            })
        })
        .collect();
    let plan = json!({
        "fileType": "Plan",
        "geoFence": { "circles": [], "polygons": [], "version": 2 },
        "groundStation": "balloon-autopilot",
        "mission": {
            "cruiseSpeed": f64_json(PLAN_SPEED_MPS),
            "firmwareType": PLAN_FIRMWARE_TYPE,
            "hoverSpeed": f64_json(PLAN_SPEED_MPS),
            "items": items,
            "plannedHomePosition": [
                f64_json(home.latitude_deg),
                f64_json(home.longitude_deg),
                f64_json(home.altitude_m),
            ],
            "vehicleType": PLAN_VEHICLE_TYPE,
            "version": 2,
        },
        "rallyPoints": { "points": [], "version": 2 },
        "version": 1,
    });
    // Serialising a `Value` cannot fail (its map keys are strings).
    let mut text = serde_json::to_string_pretty(&plan).unwrap_or_default();
    text.push('\n');
    text
}

/// A number as JSON: integers without a fraction, non-finite values as `null`.
fn f64_json(value: f64) -> Value {
    if !value.is_finite() {
        Value::Null
    } else if value.fract() == 0.0 && value.abs() < 9.0e15 {
        json!(value as i64)
    } else {
        json!(value)
    }
}

/// An f32 by its shortest decimal form, so 0.1f32 is written 0.1, not 0.10000000149.
fn f32_json(value: f32) -> Value {
    f64_json(value.to_string().parse().unwrap_or(f64::NAN))
}

fn int_json(value: i32, location: bool) -> Value {
    match (location, value) {
        (true, i32::MAX) => Value::Null,
        (true, value) => f64_json(f64::from(value) / 1e7),
        (false, value) => json!(value),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn home() -> HomePosition {
        HomePosition {
            latitude_deg: 47.397_741_8,
            longitude_deg: 8.545_593_9,
            altitude_m: 488.5,
        }
    }

    fn mixed_items() -> Vec<MissionItem> {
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
    fn same(a: &[MissionItem], b: &[MissionItem]) -> bool {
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

    #[test]
    fn wpl_round_trip() {
        let items = mixed_items();
        let text = to_wpl(&items, &home());
        let file = parse(&text).unwrap();
        assert_eq!(file.format, FileFormat::QgcWpl);
        assert!(same(&file.items, &items), "{text}");
        assert!(file.items[0].current);
        assert_eq!(file.home, Some(home()));
        assert_eq!(
            file.sources,
            vec![
                Location::Line(3),
                Location::Line(4),
                Location::Line(5),
                Location::Line(6)
            ]
        );
    }

    #[test]
    fn plan_round_trip() {
        let items = mixed_items();
        let text = to_plan_json(&items, &home());
        let file = parse(&text).unwrap();
        assert_eq!(file.format, FileFormat::QgcPlan);
        assert!(same(&file.items, &items), "{text}");
        assert_eq!(file.home, Some(home()));
        assert!(text.contains("\"params\": [\n          0.1,"), "{text}");
    }

    #[test]
    fn wpl_home_row_and_jump_numbering() {
        // As ArduPilot files have it: home in row 0, DO_JUMP to row 1 = mission item 0.
        let text = "QGC WPL 110\n\
            0\t1\t0\t16\t0\t0\t0\t0\t-35.363262\t149.165237\t584.090000\t1\n\
            1\t0\t3\t22\t0\t0\t0\t0\t-35.3632\t149.1652\t20.0\t1\n\
            2 0 3 16 5 0 0 0 -35.3640 149.1660 30.0 1\n\
            \n\
            # back to the takeoff, 3 times\n\
            3\t0\t0\t177\t1\t3\t0\t0\t0\t0\t0\t1\n";
        let file = parse_wpl(text).unwrap();
        let home = file.home.unwrap();
        assert_eq!(home.altitude_m, f64::from(584.09f32));
        assert_eq!(file.items.len(), 3);
        assert_eq!(
            file.items.iter().map(|i| i.seq).collect::<Vec<_>>(),
            vec![0, 1, 2]
        );
        assert_eq!(file.items[0].x, -353_632_000);
        assert_eq!(file.items[2].param1, 0.0);
        assert_eq!(file.items[2].param2, 3.0);
        assert_eq!(file.sources[2], Location::Line(7));
    }

    #[test]
    fn wpl_errors_name_the_line() {
        let header_only = parse_wpl("QGC WPL 100\n").unwrap_err();
        assert_eq!(header_only.location, Some(Location::Line(1)));
        assert!(matches!(header_only.reason, ParseReason::BadHeader { .. }));

        let home = "0\t0\t0\t16\t0\t0\t0\t0\t0\t0\t10\t1\n";
        let short = format!("QGC WPL 110\n{home}1\t0\t0\t16\t0\t0\t0\t0\t0\t0\t1\n");
        let error = parse_wpl(&short).unwrap_err();
        assert_eq!(error.location, Some(Location::Line(3)));
        assert_eq!(error.reason, ParseReason::ColumnCount { found: 11 });

        let bad_number = format!("QGC WPL 110\n{home}1\t0\t0\t16\t0\t0\t0\t0\t0\t0\t1O0\t1\n");
        let error = parse_wpl(&bad_number).unwrap_err();
        assert_eq!(error.location, Some(Location::Line(3)));
        assert!(matches!(
            error.reason,
            ParseReason::Number { column: 10, .. }
        ));
        assert!(
            error
                .to_string()
                .starts_with("line 3: column 10 (z): \"1O0\""),
            "{error}"
        );

        let skipped = format!("QGC WPL 110\n{home}2\t0\t0\t16\t0\t0\t0\t0\t0\t0\t100\t1\n");
        let error = parse_wpl(&skipped).unwrap_err();
        assert_eq!(
            error.reason,
            ParseReason::RowIndex {
                expected: 1,
                found: 2
            }
        );

        let jump_home = format!("QGC WPL 110\n{home}1\t0\t0\t177\t0\t1\t0\t0\t0\t0\t0\t1\n");
        assert_eq!(
            parse_wpl(&jump_home).unwrap_err().reason,
            ParseReason::JumpToHome
        );

        let flag = format!("QGC WPL 110\n{home}1\t2\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1\n");
        assert!(matches!(
            parse_wpl(&flag).unwrap_err().reason,
            ParseReason::Number { column: 1, .. }
        ));

        let far = format!("QGC WPL 110\n{home}1\t0\t0\t16\t0\t0\t0\t0\t500\t0\t0\t1\n");
        assert!(matches!(
            parse_wpl(&far).unwrap_err().reason,
            ParseReason::OutOfRange { field: "x", .. }
        ));
    }

    #[test]
    fn wpl_with_only_a_header_is_an_empty_mission() {
        let file = parse_wpl("QGC WPL 110\n").unwrap();
        assert!(file.items.is_empty() && file.home.is_none());
    }

    #[test]
    fn plan_errors() {
        let truncated = "{\n  \"fileType\": \"Plan\",\n  \"mission\": {\n";
        let error = parse(truncated).unwrap_err();
        assert!(matches!(error.reason, ParseReason::Json(_)));
        assert_eq!(error.location, Some(Location::Line(4)));

        let minimal = |items: &str| {
            format!(
                r#"{{"fileType": "Plan", "version": 1, "mission": {{"version": 2, "items": [{items}]}}}}"#
            )
        };
        let complex = minimal(
            r#"{"type": "SimpleItem", "command": 16, "frame": 0, "params": [0,0,0,0,0,0,100], "autoContinue": true, "doJumpId": 1}, {"type": "ComplexItem", "complexItemType": "survey"}"#,
        );
        let error = parse(&complex).unwrap_err();
        assert_eq!(error.location, Some(Location::Item(1)));
        assert_eq!(
            error.reason,
            ParseReason::ComplexItem {
                kind: "survey".into()
            }
        );
        assert!(error.to_string().contains("complex items unsupported"));

        let typo = minimal(
            r#"{"type": "SimpleItem", "comand": 16, "frame": 0, "params": [0,0,0,0,0,0,100], "autoContinue": true}"#,
        );
        let error = parse(&typo).unwrap_err();
        assert_eq!(error.location, Some(Location::Item(0)));
        assert!(error.to_string().contains("comand"), "{error}");

        let six_params = minimal(
            r#"{"type": "SimpleItem", "command": 16, "frame": 0, "params": [0,0,0,0,0,0], "autoContinue": true}"#,
        );
        assert_eq!(
            parse(&six_params).unwrap_err().location,
            Some(Location::Item(0))
        );

        let bad_jump = minimal(
            r#"{"type": "SimpleItem", "command": 177, "frame": 2, "params": [5,1,0,0,0,0,0], "autoContinue": true, "doJumpId": 1}"#,
        );
        let error = parse(&bad_jump).unwrap_err();
        assert_eq!(
            (error.location, error.reason),
            (Some(Location::Item(0)), ParseReason::JumpIdMissing(5.0))
        );

        let wrong_type = minimal("").replace("\"Plan\"", "\"GeoFence\"");
        assert_eq!(
            parse(&wrong_type).unwrap_err().location,
            Some(Location::Key("fileType"))
        );

        let fenced = minimal("").replace(
            "\"version\": 1,",
            r#""version": 1, "geoFence": {"circles": [{"circle": {"center": [0, 0], "radius": 10}, "inclusion": true}], "polygons": [], "version": 2},"#,
        );
        assert_eq!(
            parse(&fenced).unwrap_err().reason,
            ParseReason::Horizontal("a geofence")
        );
    }

    #[test]
    fn plan_null_params_are_nan_and_jump_ids_map_to_items() {
        let text = r#"{
          "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
          "geoFence": {"circles": [], "polygons": [], "version": 2},
          "rallyPoints": {"points": [], "version": 2},
          "mission": {
            "version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 15, "hoverSpeed": 5,
            "globalPlanAltitudeMode": 1, "plannedHomePosition": [47.3977418, 8.5455939, null],
            "items": [
              {"AMSLAltAboveTerrain": null, "Altitude": 50, "AltitudeMode": 1, "autoContinue": true,
               "command": 22, "doJumpId": 7, "frame": 3, "params": [0, 0, 0, null, 47.3977418, 8.5455939, 50],
               "type": "SimpleItem"},
              {"autoContinue": true, "command": 177, "doJumpId": 8, "frame": 2,
               "params": [7, 2, 0, 0, 0, 0, 0], "type": "SimpleItem"}
            ]
          }
        }"#;
        let file = parse(text).unwrap();
        assert_eq!(file.home, None);
        assert!(file.items[0].param4.is_nan());
        assert_eq!(
            (file.items[0].x, file.items[0].y),
            (473_977_418, 85_455_939)
        );
        assert_eq!(file.items[1].param1, 0.0);
        assert_eq!(file.items[1].seq, 1);
    }
}
