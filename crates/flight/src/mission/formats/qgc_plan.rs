//! QGroundControl `.plan` JSON: the reader ([`parse_plan_json`]) and the writer
//! ([`to_plan_json`]).
//!
//! A `.plan` is a JSON document with `fileType` "Plan", version 1, whose `mission`
//! (version 2) holds `plannedHomePosition` (home, see the [module doc](super)) and
//! `items`. Only what is flown is kept.
//!
//! - Items must be `SimpleItem`s; complex items (surveys, corridor scans) are refused, and
//!   so are rally points: a balloon cannot steer horizontally to reach them.
//! - `geoFence` (version 2, as QGroundControl's `GeoFenceController` writes it) is read into
//!   fence items ([`MissionFile::fence`], [`crate::fence`]): each of `polygons`
//!   (`{"inclusion": bool, "polygon": [[lat, lon], ...], "version": 1}`) becomes its
//!   vertices as `NAV_FENCE_POLYGON_VERTEX_INCLUSION` / `_EXCLUSION` items (param1 = the
//!   vertex count), each of `circles` (`{"circle": {"center": [lat, lon], "radius": m},
//!   "inclusion": bool, "version": 1}`) one `NAV_FENCE_CIRCLE_INCLUSION` / `_EXCLUSION`
//!   item, polygons first, in frame `GLOBAL` with z = 0, as QGroundControl uploads them.
//!   Newer QGroundControl's per-zone `fenceAction` and `maxAltitude` are read and ignored
//!   (the breach action is the vehicle's `GF_ACTION`); a `breachReturn` point is refused (a
//!   balloon cannot fly back). The items are checked by [`crate::fence::validate_fence`]
//!   when they are installed; a malformed section is an error naming `geoFence`.
//! - Unknown keys are refused (`deny_unknown_fields`), so a misspelt key is an error, not
//!   a default. QGroundControl's editing aids (`Altitude`, `AltitudeMode`, ...) are read
//!   and ignored; the keys other tools write and QGroundControl and MAVSDK ignore
//!   ([`IGNORED_KEYS`]: `UUID`, `MISSION_ITEM_ID`, `groupTag`, lower-case `altitude`, ...) are
//!   ignored with one warning per key ([`MissionFile::warnings`]).
//! - QGroundControl's older forms are read as QGroundControl reads them: a simple item with
//!   `coordinate` [lat, lon, alt] and four `params` (its `SectionTest.plan`), a `geoFence` of
//!   version 1 (`polygon`: one inclusion polygon).
//! - Every bad item is reported, not only the first ([`parse_plan_json_all`]).
//! - NaN params are written `null` (JSON has no NaN; infinities are written `null` too),
//!   and `null` params are read as NaN.
//! - The writer sets `firmwareType` to [`PLAN_FIRMWARE_TYPE`] (generic, so QGroundControl
//!   uploads no home item) and `vehicleType` to [`PLAN_VEHICLE_TYPE`].
//! - Errors name the item (`mission.items[i]`), the key, or the line serde_json reports
//!   (JSON syntax errors).

use serde::Deserialize;
use serde::de::IgnoredAny;
use serde_json::{Value, json};

use super::{
    FileFormat, HomePosition, Location, MissionFile, ParseError, ParseReason, at, file_to_int,
    jump_param_out, without_bom,
};
use crate::fence::cmd as fence_cmd;
use crate::mission::item::{MissionItem, cmd, frame, has_location};

/// `.plan` `firmwareType` written: `MAV_AUTOPILOT_GENERIC`, which also tells QGroundControl
/// not to upload a home item.
pub const PLAN_FIRMWARE_TYPE: u32 = 0;
/// `.plan` `vehicleType` written: `MAV_TYPE_AIRSHIP` ("controlled"); MAVLink's
/// `MAV_TYPE_FREE_BALLOON` is the uncontrolled kind.
pub const PLAN_VEHICLE_TYPE: u32 = 7;
/// `.plan` `cruiseSpeed`/`hoverSpeed` written, m/s. QGroundControl uses them only for its
/// time estimates; a balloon moves with the wind, 10 m/s being a typical stratospheric wind.
pub const PLAN_SPEED_MPS: f64 = 10.0;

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

#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename_all = "camelCase")]
struct GeoFenceIn {
    version: i64,
    #[serde(default)]
    polygons: Vec<FencePolygonIn>,
    #[serde(default)]
    circles: Vec<FenceCircleIn>,
    breach_return: Option<Value>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename_all = "camelCase")]
struct FencePolygonIn {
    inclusion: bool,
    polygon: Vec<[f64; 2]>,
    #[serde(rename = "version")]
    _version: Option<IgnoredAny>,
    #[serde(rename = "fenceAction")]
    _fence_action: Option<IgnoredAny>,
    #[serde(rename = "maxAltitude")]
    _max_altitude: Option<IgnoredAny>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CircleIn {
    center: [f64; 2],
    radius: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields, rename_all = "camelCase")]
struct FenceCircleIn {
    circle: CircleIn,
    inclusion: bool,
    #[serde(rename = "version")]
    _version: Option<IgnoredAny>,
    #[serde(rename = "fenceAction")]
    _fence_action: Option<IgnoredAny>,
    #[serde(rename = "maxAltitude")]
    _max_altitude: Option<IgnoredAny>,
}

/// A fence point: degrees to degE7 (range checks are the fence validation's).
fn fence_item(command: u16, param1: f64, [lat, lon]: [f64; 2]) -> Result<MissionItem, ParseError> {
    let deg_e7 = |v: f64, what| {
        let e7 = (v * 1e7).round();
        if e7.is_finite() && e7.abs() <= f64::from(i32::MAX) {
            Ok(e7 as i32)
        } else {
            Err(at(
                Location::Key("geoFence"),
                ParseReason::OutOfRange {
                    field: what,
                    value: v,
                },
            ))
        }
    };
    Ok(MissionItem {
        seq: 0,
        frame: frame::GLOBAL,
        command,
        current: false,
        autocontinue: true,
        param1: param1 as f32,
        x: deg_e7(lat, "geoFence latitude")?,
        y: deg_e7(lon, "geoFence longitude")?,
        ..Default::default()
    })
}

/// The `geoFence` section as fence items (see the module doc).
fn parse_geofence(section: Option<Value>) -> Result<Vec<MissionItem>, ParseError> {
    let Some(section) = section else {
        return Ok(Vec::new());
    };
    let bad = |m: String| at(Location::Key("geoFence"), ParseReason::NotAPlan(m));
    let fence: GeoFenceIn =
        serde_json::from_value(section).map_err(|e| bad(format!("geoFence: {e}")))?;
    if fence.version != 2 {
        return Err(bad(format!(
            "geoFence version {}, expected 2",
            fence.version
        )));
    }
    if fence.breach_return.as_ref().is_some_and(|v| !v.is_null()) {
        return Err(at(
            Location::Key("geoFence"),
            ParseReason::Horizontal("a geofence breach return point"),
        ));
    }
    let mut items = Vec::new();
    for p in &fence.polygons {
        let command = if p.inclusion {
            fence_cmd::POLYGON_VERTEX_INCLUSION
        } else {
            fence_cmd::POLYGON_VERTEX_EXCLUSION
        };
        for v in &p.polygon {
            items.push(fence_item(command, p.polygon.len() as f64, *v)?);
        }
    }
    for c in &fence.circles {
        let command = if c.inclusion {
            fence_cmd::CIRCLE_INCLUSION
        } else {
            fence_cmd::CIRCLE_EXCLUSION
        };
        items.push(fence_item(command, c.circle.radius, c.circle.center)?);
    }
    for (seq, it) in items.iter_mut().enumerate() {
        it.seq = u16::try_from(seq).map_err(|_| bad("more than 65535 fence items".into()))?;
    }
    Ok(items)
}

/// The `geoFence` section of fence items (the reverse of [`parse_geofence`]).
fn geofence_json(fence: &[MissionItem]) -> Value {
    let point = |it: &MissionItem| json!([f64::from(it.x) / 1e7, f64::from(it.y) / 1e7]);
    let mut polygons = Vec::new();
    let mut circles = Vec::new();
    let mut i = 0;
    while i < fence.len() {
        let it = &fence[i];
        match it.command {
            fence_cmd::POLYGON_VERTEX_INCLUSION | fence_cmd::POLYGON_VERTEX_EXCLUSION => {
                let n = (it.param1.max(1.0) as usize).min(fence.len() - i);
                polygons.push(json!({
                    "inclusion": it.command == fence_cmd::POLYGON_VERTEX_INCLUSION,
                    "polygon": fence[i..i + n].iter().map(point).collect::<Vec<_>>(),
                    "version": 1,
                }));
                i += n;
            }
            _ => {
                circles.push(json!({
                    "circle": { "center": point(it), "radius": f32_json(it.param1) },
                    "inclusion": it.command == fence_cmd::CIRCLE_INCLUSION,
                    "version": 1,
                }));
                i += 1;
            }
        }
    }
    json!({ "circles": circles, "polygons": polygons, "version": 2 })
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

/// Keys that tools write and QGroundControl and MAVSDK do not read (they read only the keys
/// they know): ignored here too, with one warning per key and file. Anything else unknown is
/// still an error, so a misspelt key that matters is not silently dropped.
/// (key, the levels it is ignored at, who writes it)
pub const IGNORED_KEYS: &[(&str, &[&str], &str)] = &[
    (
        "UUID",
        &["plan", "mission", "item"],
        "mission planners that tag files and items",
    ),
    (
        "MISSION_ITEM_ID",
        &["item"],
        "QGroundControl-style generators",
    ),
    ("groupTag", &["item"], "QGroundControl-style generators"),
    (
        "altitude",
        &["item"],
        "older QGroundControl and hand-written plans, which MAVSDK imports",
    ),
    ("altitudeMode", &["item"], "older QGroundControl"),
];

/// Parse a QGroundControl `.plan` (JSON, `fileType` "Plan", version 1, mission version 2).
/// The first error only; [`parse_plan_json_all`] gives every one.
pub fn parse_plan_json(text: &str) -> Result<MissionFile, ParseError> {
    parse_plan_json_all(text).map_err(|mut errors| errors.swap_remove(0))
}

/// Removes the [`IGNORED_KEYS`] of `level` from `object`, noting each key once in `seen`.
fn strip_ignored(object: &mut Value, level: &str, seen: &mut Vec<String>) {
    let Some(map) = object.as_object_mut() else {
        return;
    };
    for (key, levels, who) in IGNORED_KEYS {
        if levels.contains(&level) && map.remove(*key).is_some() {
            let text = format!(
                "key {key:?} ignored (written by {who}; QGroundControl and MAVSDK ignore it too)"
            );
            if !seen.contains(&text) {
                seen.push(text);
            }
        }
    }
}

/// QGroundControl's older simple-item form (its own `SectionTest.plan`): `coordinate`
/// [lat, lon, alt] beside four `params`; made the seven-param form QGroundControl reads it as.
fn upgrade_v1_item(item: &mut Value) {
    let Some(map) = item.as_object_mut() else {
        return;
    };
    let four = map
        .get("params")
        .and_then(Value::as_array)
        .is_some_and(|p| p.len() == 4);
    let coordinate = map
        .get("coordinate")
        .and_then(Value::as_array)
        .filter(|c| c.len() == 3)
        .cloned();
    if let (true, Some(c)) = (four, coordinate) {
        map.remove("coordinate");
        if let Some(Value::Array(p)) = map.get_mut("params") {
            p.extend(c);
        }
    }
}

/// `geoFence` version 1 (`{"polygon": [[lat, lon], ...], "version": 1}`, as QGroundControl
/// wrote it before circles): an inclusion polygon, made the version-2 form.
fn upgrade_v1_geofence(section: &mut Value) {
    let is_v1 = section.get("version").and_then(Value::as_i64) == Some(1);
    let Some(map) = section.as_object_mut().filter(|_| is_v1) else {
        return;
    };
    let polygon = map.remove("polygon").unwrap_or(Value::Array(Vec::new()));
    let polygons = match polygon.as_array() {
        Some(points) if !points.is_empty() => {
            json!([{ "inclusion": true, "polygon": polygon, "version": 1 }])
        }
        _ => json!([]),
    };
    map.insert("polygons".into(), polygons);
    map.insert("version".into(), json!(2));
}

/// Parse a `.plan`, reporting every problem: the file-level one that stops the reading, or one
/// per bad item (all of them). Warnings (ignored keys) are in [`MissionFile::warnings`].
pub fn parse_plan_json_all(text: &str) -> Result<MissionFile, Vec<ParseError>> {
    let one = |e: ParseError| vec![e];
    let mut root: Value =
        serde_json::from_str(without_bom(text)).map_err(|e| one(json_error(e)))?;
    let mut warnings = Vec::new();
    strip_ignored(&mut root, "plan", &mut warnings);
    if let Some(mission) = root.get_mut("mission") {
        strip_ignored(mission, "mission", &mut warnings);
        if let Some(Value::Array(items)) = mission.get_mut("items") {
            for item in items.iter_mut() {
                strip_ignored(item, "item", &mut warnings);
                upgrade_v1_item(item);
            }
        }
    }
    if let Some(fence) = root.get_mut("geoFence") {
        upgrade_v1_geofence(fence);
    }
    let plan: PlanIn = serde_json::from_value(root).map_err(|e| {
        one(at(
            Location::Key("plan"),
            ParseReason::NotAPlan(e.to_string()),
        ))
    })?;
    let not_a_plan = |key, message: String| at(Location::Key(key), ParseReason::NotAPlan(message));
    if plan.file_type != "Plan" {
        return Err(one(not_a_plan(
            "fileType",
            format!("fileType {:?}, expected \"Plan\"", plan.file_type),
        )));
    }
    if plan.version != 1 {
        return Err(one(not_a_plan(
            "version",
            format!("version {}, expected 1", plan.version),
        )));
    }
    if plan.mission.version != 2 {
        return Err(one(not_a_plan(
            "mission.version",
            format!("mission version {}, expected 2", plan.mission.version),
        )));
    }
    let mut errors = Vec::new();
    let fence = parse_geofence(plan.geo_fence).unwrap_or_else(|e| {
        errors.push(e);
        Vec::new()
    });
    if has_entries(&plan.rally_points, &["points"]) {
        errors.push(at(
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
            errors.push(not_a_plan(
                "mission.plannedHomePosition",
                "expected [latitude, longitude, altitude]".to_owned(),
            ));
            None
        }
    };

    let mut items = Vec::with_capacity(plan.mission.items.len());
    let mut jump_ids = Vec::with_capacity(plan.mission.items.len());
    let mut sources = Vec::with_capacity(plan.mission.items.len());
    for (index, value) in plan.mission.items.into_iter().enumerate() {
        match parse_item(index, value) {
            Ok((item, jump_id)) => {
                // Numbered by position among the good items; a file with bad items is refused
                // anyway, so the numbers only matter when there are none.
                items.push(item);
                jump_ids.push(jump_id);
                sources.push(Location::Item(index));
            }
            Err(e) => errors.push(e),
        }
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
            None => errors.push(at(sources[index], ParseReason::JumpIdMissing(id))),
        }
    }
    if !errors.is_empty() {
        return Err(errors);
    }
    Ok(MissionFile {
        format: FileFormat::QgcPlan,
        home,
        items,
        sources,
        fence,
        warnings,
    })
}

/// One entry of `mission.items`: the item (seq = its index) and its `doJumpId`.
fn parse_item(index: usize, value: Value) -> Result<(MissionItem, Option<i64>), ParseError> {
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
    Ok((
        MissionItem {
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
        },
        simple.do_jump_id,
    ))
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
    to_plan_json_with_fence(items, &[], home)
}

/// Render a mission and its geofence (fence items, [`MissionFile::fence`]) as a `.plan`.
pub fn to_plan_json_with_fence(
    items: &[MissionItem],
    fence: &[MissionItem],
    home: &HomePosition,
) -> String {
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
        "geoFence": geofence_json(fence),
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
    use super::super::parse;
    use super::super::test_fixtures::{home, mixed_items, same};
    use super::*;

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

        let returning = minimal("").replace(
            "\"version\": 1,",
            r#""version": 1, "geoFence": {"breachReturn": [40, 116, 100], "circles": [], "polygons": [], "version": 2},"#,
        );
        assert_eq!(
            parse(&returning).unwrap_err().reason,
            ParseReason::Horizontal("a geofence breach return point")
        );
        let typo = minimal("").replace(
            "\"version\": 1,",
            r#""version": 1, "geoFence": {"circles": [{"circle": {"centre": [0, 0], "radius": 10}, "inclusion": true}], "version": 2},"#,
        );
        let error = parse(&typo).unwrap_err();
        assert_eq!(error.location, Some(Location::Key("geoFence")));
        assert!(error.to_string().contains("centre"), "{error}");
    }

    #[test]
    fn plan_ignores_the_keys_tools_write_once_each_and_reports_every_bad_item() {
        let item = |extra: &str| {
            format!(
                r#"{{"type": "SimpleItem", "command": 16, "frame": 0, "params": [0,0,0,0,0,0,100], "autoContinue": true{extra}}}"#
            )
        };
        let text = format!(
            r#"{{"fileType": "Plan", "version": 1, "UUID": "f00",
                "mission": {{"version": 2, "UUID": "ba5", "items": [{}, {}, {}]}}}}"#,
            item(r#", "UUID": "1", "MISSION_ITEM_ID": "1", "groupTag": "a", "altitude": 100"#),
            item(r#", "UUID": "2", "MISSION_ITEM_ID": "2", "altitudeMode": 1"#),
            item(""),
        );
        let file = parse_plan_json(&text).unwrap();
        assert_eq!(file.items.len(), 3);
        // One warning per key, not per item.
        let keys: Vec<&str> = file
            .warnings
            .iter()
            .map(|w| w.split('"').nth(1).unwrap())
            .collect();
        assert_eq!(
            keys,
            [
                "UUID",
                "MISSION_ITEM_ID",
                "groupTag",
                "altitude",
                "altitudeMode"
            ],
            "{:?}",
            file.warnings
        );
        // A key not on the list is still an error (a typo must not be dropped silently).
        let typo = text.replace("\"groupTag\"", "\"groupTgg\"");
        assert!(parse_plan_json(&typo).is_err());
        // Every bad item, not only the first.
        let bad = format!(
            r#"{{"fileType": "Plan", "version": 1, "mission": {{"version": 2, "items": [{}, {}, {}]}}}}"#,
            r#"{"type": "ComplexItem", "complexItemType": "survey"}"#,
            item(""),
            r#"{"type": "SimpleItem", "comand": 16}"#,
        );
        let errors = parse_plan_json_all(&bad).unwrap_err();
        assert_eq!(
            errors.iter().map(|e| e.location).collect::<Vec<_>>(),
            vec![Some(Location::Item(0)), Some(Location::Item(2))]
        );
    }

    #[test]
    fn plan_geofence_version_1_is_one_inclusion_polygon() {
        let text = r#"{"fileType": "Plan", "version": 1,
            "geoFence": {"polygon": [[47.0, 8.0], [47.0, 8.1], [47.1, 8.1]], "version": 1},
            "mission": {"version": 2, "items": []}}"#;
        let file = parse_plan_json(text).unwrap();
        assert_eq!(file.fence.len(), 3);
        assert!(
            file.fence
                .iter()
                .all(|f| f.command == fence_cmd::POLYGON_VERTEX_INCLUSION && f.param1 == 3.0)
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

    /// A `geoFence` as QGroundControl writes it (an inclusion polygon, an exclusion circle,
    /// with the newer per-zone keys) becomes fence items and comes back the same.
    #[test]
    fn plan_geofence_becomes_fence_items_and_round_trips() {
        let text = r#"{
          "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
          "geoFence": {
            "circles": [
              {"circle": {"center": [40.05, 116.05], "radius": 2500.5}, "inclusion": false,
               "version": 1, "fenceAction": 2, "maxAltitude": 0}
            ],
            "polygons": [
              {"inclusion": true, "version": 1,
               "polygon": [[39.9, 115.9], [39.9, 116.1], [40.1, 116.1], [40.1, 115.9]]}
            ],
            "version": 2
          },
          "rallyPoints": {"points": [], "version": 2},
          "mission": {"version": 2, "items": []}
        }"#;
        let file = parse(text).unwrap();
        let f = &file.fence;
        assert_eq!(f.len(), 5);
        assert!(
            f[..4]
                .iter()
                .all(|v| v.command == fence_cmd::POLYGON_VERTEX_INCLUSION
                    && v.param1 == 4.0
                    && v.frame == frame::GLOBAL)
        );
        assert_eq!((f[1].x, f[1].y), (399_000_000, 1_161_000_000));
        assert_eq!(
            (f[4].command, f[4].param1, f[4].x, f[4].y, f[4].seq),
            (
                fence_cmd::CIRCLE_EXCLUSION,
                2500.5,
                400_500_000,
                1_160_500_000,
                4
            )
        );
        let fence = crate::fence::validate_fence(f).unwrap();
        assert_eq!(fence.zones.len(), 2);
        let again = parse(&to_plan_json_with_fence(&[], f, &home())).unwrap();
        assert_eq!(&again.fence, f);
    }
}
