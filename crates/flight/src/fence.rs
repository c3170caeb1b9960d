//! The geofence: the MAVLink fence items (`MISSION_TYPE_FENCE`) validated into zones, and
//! the breach test on the estimated position. Pure: no clock, no I/O.
//!
//! Items (MAVLink `common.xml`; the same raw [`MissionItem`] form as mission items):
//! - `NAV_FENCE_POLYGON_VERTEX_INCLUSION` 5001 / `_EXCLUSION` 5002: one vertex per item,
//!   param1 = the polygon's vertex count (the same on every vertex of it), x/y = lat/lon
//!   degE7. A polygon is its `param1` consecutive items of the same command; it is closed
//!   implicitly (the last vertex joins the first; a repeated first vertex is refused, as a
//!   duplicate vertex). param2 (the inclusion group) is ignored, as PX4 does.
//! - `NAV_FENCE_CIRCLE_INCLUSION` 5003 / `_EXCLUSION` 5004: param1 = radius m, x/y = the
//!   centre.
//! - `NAV_FENCE_RETURN_POINT` 5000 is refused (`MAV_MISSION_UNSUPPORTED`): a balloon cannot
//!   fly back to a point.
//! - Frames: `GLOBAL`, `GLOBAL_INT`, `GLOBAL_RELATIVE_ALT`, `GLOBAL_RELATIVE_ALT_INT` (the
//!   altitude is not used; QGC and MAVProxy write these); others are `UNSUPPORTED_FRAME`.
//!
//! Validation ([`validate_fence`]): vertex counts 3 to [`MAX_VERTICES`], every vertex of a
//! polygon present (the declared count), latitudes within [-90, 90] and longitudes within
//! [-180, 180] (degE7 integers are finite by construction), no two consecutive vertices
//! equal, no self-intersecting polygon, radius finite and > 0. The first problem is returned
//! with its item number and its `MAV_MISSION_RESULT` code.
//!
//! Breach rule ([`Fence::check`], PX4's `Geofence::isInsidePolygonOrCircle`): the vehicle is
//! inside the fence when it is inside at least one inclusion zone (if there is any) and
//! inside no exclusion zone. An empty fence is never breached.
//!
//! Geometry: a local tangent plane (equirectangular east/north metres about the tested
//! point, mean Earth radius [`EARTH_RADIUS_M`]); circles by the haversine great-circle
//! distance. At the size of a balloon's fence (up to a few hundred km) the plane's error is
//! below 0.5 % of the distance; polygons crossing the antimeridian or a pole are not
//! supported (the longitudes are not unwrapped).

use serde::Serialize;
use thiserror::Error;

use crate::mission::item::{MissionItem, frame};
use crate::mission::validate::mav_mission_result as result;

/// Mean Earth radius for the fence geometry, m (the same as the simulator's sensor model).
pub const EARTH_RADIUS_M: f64 = 6_371_008.8;
/// Most vertices of one polygon: PX4's and ArduPilot's ground stations never send more; the
/// bound keeps a corrupt count from describing a polygon of millions of items.
pub const MAX_VERTICES: u16 = 250;

/// `MAV_CMD` ids of the fence items.
pub mod cmd {
    pub const RETURN_POINT: u16 = 5000;
    pub const POLYGON_VERTEX_INCLUSION: u16 = 5001;
    pub const POLYGON_VERTEX_EXCLUSION: u16 = 5002;
    pub const CIRCLE_INCLUSION: u16 = 5003;
    pub const CIRCLE_EXCLUSION: u16 = 5004;
}

/// A point, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LatLon {
    pub latitude_deg: f64,
    pub longitude_deg: f64,
}

/// One zone of the fence, with the number of its first item (for the operator's messages).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum Zone {
    Polygon {
        inclusion: bool,
        first_item: u16,
        vertices: Vec<LatLon>,
    },
    Circle {
        inclusion: bool,
        first_item: u16,
        centre: LatLon,
        radius_m: f64,
    },
}

impl Zone {
    pub fn inclusion(&self) -> bool {
        match self {
            Zone::Polygon { inclusion, .. } | Zone::Circle { inclusion, .. } => *inclusion,
        }
    }

    pub fn first_item(&self) -> u16 {
        match self {
            Zone::Polygon { first_item, .. } | Zone::Circle { first_item, .. } => *first_item,
        }
    }

    /// "inclusion polygon (items 0-3)", "exclusion circle (item 4)".
    pub fn describe(&self) -> String {
        let kind = if self.inclusion() {
            "inclusion"
        } else {
            "exclusion"
        };
        match self {
            Zone::Polygon {
                first_item,
                vertices,
                ..
            } => format!(
                "{kind} polygon (items {first_item}-{})",
                usize::from(*first_item) + vertices.len() - 1
            ),
            Zone::Circle { first_item, .. } => format!("{kind} circle (item {first_item})"),
        }
    }

    /// Whether `p` is inside the zone.
    pub fn contains(&self, p: LatLon) -> bool {
        match self {
            Zone::Circle {
                centre, radius_m, ..
            } => distance_m(*centre, p) <= *radius_m,
            Zone::Polygon { vertices, .. } => {
                let pts: Vec<(f64, f64)> = vertices.iter().map(|v| local_en_m(p, *v)).collect();
                point_in_polygon((0.0, 0.0), &pts)
            }
        }
    }
}

/// Why the vehicle is outside its fence.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum Breach {
    /// Outside every inclusion zone.
    OutsideInclusion,
    /// Inside this exclusion zone.
    InsideExclusion { zone: usize },
}

/// A validated fence.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Fence {
    pub zones: Vec<Zone>,
}

impl Fence {
    pub fn is_empty(&self) -> bool {
        self.zones.is_empty()
    }

    /// The breach rule of the module doc at `p`; `None` when inside the fence.
    pub fn check(&self, p: LatLon) -> Option<Breach> {
        if let Some(zone) = self
            .zones
            .iter()
            .position(|z| !z.inclusion() && z.contains(p))
        {
            return Some(Breach::InsideExclusion { zone });
        }
        let mut inclusions = self.zones.iter().filter(|z| z.inclusion()).peekable();
        if inclusions.peek().is_some() && !inclusions.any(|z| z.contains(p)) {
            return Some(Breach::OutsideInclusion);
        }
        None
    }

    /// Operator text of a breach.
    pub fn describe(&self, b: &Breach) -> String {
        match b {
            Breach::OutsideInclusion => "outside every inclusion zone".to_string(),
            Breach::InsideExclusion { zone } => format!(
                "inside {}",
                self.zones
                    .get(*zone)
                    .map_or("an exclusion zone".into(), Zone::describe)
            ),
        }
    }
}

/// A fence item that cannot be taken.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("fence item {item}: {reason}")]
pub struct FenceError {
    pub item: usize,
    pub reason: String,
    /// The `MAV_MISSION_RESULT` for the `MISSION_ACK` that refuses the upload.
    pub mav_mission_result: u8,
}

fn err(item: usize, code: u8, reason: impl Into<String>) -> FenceError {
    FenceError {
        item,
        reason: reason.into(),
        mav_mission_result: code,
    }
}

/// A point of an item's x/y (degE7), checked.
fn point_of(i: usize, it: &MissionItem) -> Result<LatLon, FenceError> {
    let p = LatLon {
        latitude_deg: f64::from(it.x) * 1e-7,
        longitude_deg: f64::from(it.y) * 1e-7,
    };
    if !(-90.0..=90.0).contains(&p.latitude_deg) {
        return Err(err(
            i,
            result::INVALID_PARAM5_X,
            format!("latitude {} deg out of range [-90, 90]", p.latitude_deg),
        ));
    }
    if !(-180.0..=180.0).contains(&p.longitude_deg) {
        return Err(err(
            i,
            result::INVALID_PARAM6_Y,
            format!("longitude {} deg out of range [-180, 180]", p.longitude_deg),
        ));
    }
    Ok(p)
}

/// Checks one fence item on its own (as it arrives in an upload): command, frame, position,
/// vertex count or radius. [`validate_fence`] checks the whole list.
pub fn validate_fence_item(i: usize, it: &MissionItem) -> Result<(), FenceError> {
    match it.command {
        cmd::POLYGON_VERTEX_INCLUSION | cmd::POLYGON_VERTEX_EXCLUSION => {
            let n = it.param1;
            if !(n.is_finite() && n.fract() == 0.0 && n >= 3.0 && n <= f32::from(MAX_VERTICES)) {
                return Err(err(
                    i,
                    result::INVALID_PARAM1,
                    format!(
                        "vertex count (param1) {n} out of range: a whole number in [3, {MAX_VERTICES}]"
                    ),
                ));
            }
        }
        cmd::CIRCLE_INCLUSION | cmd::CIRCLE_EXCLUSION => {
            let r = it.param1;
            if !(r.is_finite() && r > 0.0) {
                return Err(err(
                    i,
                    result::INVALID_PARAM1,
                    format!("circle radius (param1) {r} m out of range: finite and > 0"),
                ));
            }
        }
        cmd::RETURN_POINT => {
            return Err(err(
                i,
                result::UNSUPPORTED,
                "NAV_FENCE_RETURN_POINT is not supported: a balloon cannot fly back to a point",
            ));
        }
        c => {
            return Err(err(
                i,
                result::UNSUPPORTED,
                format!("command {c} is not a fence item (5001-5004)"),
            ));
        }
    }
    if !matches!(
        it.frame,
        frame::GLOBAL
            | frame::GLOBAL_INT
            | frame::GLOBAL_RELATIVE_ALT
            | frame::GLOBAL_RELATIVE_ALT_INT
    ) {
        return Err(err(
            i,
            result::UNSUPPORTED_FRAME,
            format!("frame {} is not a global frame (0, 3, 5, 6)", it.frame),
        ));
    }
    point_of(i, it).map(|_| ())
}

/// Validates a fence upload (or file) into zones; the first problem names its item.
pub fn validate_fence(items: &[MissionItem]) -> Result<Fence, FenceError> {
    let mut zones = Vec::new();
    let mut i = 0;
    while i < items.len() {
        let it = &items[i];
        validate_fence_item(i, it)?;
        let inclusion = matches!(
            it.command,
            cmd::POLYGON_VERTEX_INCLUSION | cmd::CIRCLE_INCLUSION
        );
        match it.command {
            cmd::CIRCLE_INCLUSION | cmd::CIRCLE_EXCLUSION => {
                zones.push(Zone::Circle {
                    inclusion,
                    first_item: i as u16,
                    centre: point_of(i, it)?,
                    radius_m: f64::from(it.param1),
                });
                i += 1;
            }
            _ => {
                let n = it.param1 as usize;
                let mut vertices = Vec::with_capacity(n);
                for k in i..i + n {
                    let Some(v) = items.get(k) else {
                        return Err(err(
                            k.min(items.len()),
                            result::INVALID_SEQUENCE,
                            format!(
                                "polygon from item {i} declares {n} vertices but the fence ends after {}",
                                items.len() - i
                            ),
                        ));
                    };
                    validate_fence_item(k, v)?;
                    if v.command != it.command || v.param1 != it.param1 {
                        return Err(err(
                            k,
                            result::INVALID_SEQUENCE,
                            format!(
                                "polygon from item {i} declares {n} vertices; item {k} is not one of them (command {}, count {})",
                                v.command, v.param1
                            ),
                        ));
                    }
                    let p = point_of(k, v)?;
                    if vertices.last() == Some(&p)
                        || (k == i + n - 1 && vertices.first() == Some(&p))
                    {
                        return Err(err(
                            k,
                            result::INVALID,
                            format!(
                                "polygon from item {i}: vertex {k} repeats its neighbour (polygons close by themselves)"
                            ),
                        ));
                    }
                    vertices.push(p);
                }
                if self_intersects(&vertices) {
                    return Err(err(
                        i,
                        result::INVALID,
                        format!("polygon from item {i} intersects itself"),
                    ));
                }
                zones.push(Zone::Polygon {
                    inclusion,
                    first_item: i as u16,
                    vertices,
                });
                i += n;
            }
        }
    }
    Ok(Fence { zones })
}

/// `p` relative to `origin` in the local tangent plane, (east, north) m.
pub fn local_en_m(origin: LatLon, p: LatLon) -> (f64, f64) {
    let lat0 = origin.latitude_deg.to_radians();
    let east = (p.longitude_deg - origin.longitude_deg).to_radians() * lat0.cos() * EARTH_RADIUS_M;
    let north = (p.latitude_deg - origin.latitude_deg).to_radians() * EARTH_RADIUS_M;
    (east, north)
}

/// The point `(east, north)` m from `origin` in the local tangent plane.
pub fn offset(origin: LatLon, east_m: f64, north_m: f64) -> LatLon {
    let lat0 = origin.latitude_deg.to_radians();
    LatLon {
        latitude_deg: origin.latitude_deg + (north_m / EARTH_RADIUS_M).to_degrees(),
        longitude_deg: origin.longitude_deg
            + (east_m / (EARTH_RADIUS_M * lat0.cos().max(1e-9))).to_degrees(),
    }
}

/// Great-circle (haversine) distance, m.
pub fn distance_m(a: LatLon, b: LatLon) -> f64 {
    let (la, lb) = (a.latitude_deg.to_radians(), b.latitude_deg.to_radians());
    let dlat = lb - la;
    let dlon = (b.longitude_deg - a.longitude_deg).to_radians();
    let h = (dlat / 2.0).sin().powi(2) + la.cos() * lb.cos() * (dlon / 2.0).sin().powi(2);
    2.0 * EARTH_RADIUS_M * h.sqrt().min(1.0).asin()
}

/// Ray casting (even-odd) in the plane.
fn point_in_polygon(p: (f64, f64), pts: &[(f64, f64)]) -> bool {
    let mut inside = false;
    let mut j = pts.len() - 1;
    for i in 0..pts.len() {
        let (xi, yi) = pts[i];
        let (xj, yj) = pts[j];
        if (yi > p.1) != (yj > p.1) && p.0 < (xj - xi) * (p.1 - yi) / (yj - yi) + xi {
            inside = !inside;
        }
        j = i;
    }
    inside
}

/// Whether two non-adjacent edges of the closed polygon cross (in lat/lon degrees: crossing
/// is invariant under the tangent-plane scaling).
fn self_intersects(v: &[LatLon]) -> bool {
    let n = v.len();
    let p = |k: usize| (v[k % n].longitude_deg, v[k % n].latitude_deg);
    let orient = |a: (f64, f64), b: (f64, f64), c: (f64, f64)| {
        ((b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0)).signum()
    };
    for i in 0..n {
        for j in i + 1..n {
            // Adjacent edges share a vertex.
            if j == i + 1 || (i == 0 && j == n - 1) {
                continue;
            }
            let (a, b, c, d) = (p(i), p(i + 1), p(j), p(j + 1));
            if orient(a, b, c) * orient(a, b, d) < 0.0 && orient(c, d, a) * orient(c, d, b) < 0.0 {
                return true;
            }
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vertex(command: u16, n: f32, lat: f64, lon: f64) -> MissionItem {
        MissionItem {
            frame: frame::GLOBAL_INT,
            command,
            param1: n,
            x: (lat * 1e7).round() as i32,
            y: (lon * 1e7).round() as i32,
            ..Default::default()
        }
    }

    /// A square of +-0.1 deg about (40, 116).
    fn square(command: u16) -> Vec<MissionItem> {
        [(39.9, 115.9), (39.9, 116.1), (40.1, 116.1), (40.1, 115.9)]
            .iter()
            .map(|&(la, lo)| vertex(command, 4.0, la, lo))
            .collect()
    }

    fn at(lat: f64, lon: f64) -> LatLon {
        LatLon {
            latitude_deg: lat,
            longitude_deg: lon,
        }
    }

    #[test]
    fn inside_and_outside_an_inclusion_polygon() {
        let f = validate_fence(&square(cmd::POLYGON_VERTEX_INCLUSION)).unwrap();
        assert_eq!(f.check(at(40.0, 116.0)), None);
        assert_eq!(f.check(at(40.09, 116.09)), None);
        assert_eq!(f.check(at(40.11, 116.0)), Some(Breach::OutsideInclusion));
        assert_eq!(f.check(at(40.0, 115.89)), Some(Breach::OutsideInclusion));
    }

    #[test]
    fn a_circle_is_a_great_circle_radius() {
        // 1 km north of the centre is 1000 m by the haversine; 999 m radius excludes it.
        let c = vertex(cmd::CIRCLE_EXCLUSION, 1_000.0, 40.0, 116.0);
        let f = validate_fence(&[c]).unwrap();
        let north_1km = offset(at(40.0, 116.0), 0.0, 999.0);
        assert!(matches!(
            f.check(north_1km),
            Some(Breach::InsideExclusion { zone: 0 })
        ));
        assert_eq!(f.check(offset(at(40.0, 116.0), 0.0, 1_001.0)), None);
        assert_eq!(f.check(offset(at(40.0, 116.0), 1_001.0, 0.0)), None);
        assert!((distance_m(at(40.0, 116.0), at(41.0, 116.0)) - 111_195.0).abs() < 1.0);
    }

    #[test]
    fn inclusion_and_exclusion_combine_as_in_px4() {
        let mut items = square(cmd::POLYGON_VERTEX_INCLUSION);
        items.push(vertex(cmd::CIRCLE_EXCLUSION, 2_000.0, 40.0, 116.0));
        // A second inclusion zone far away: inside either one is enough.
        items.push(vertex(cmd::CIRCLE_INCLUSION, 5_000.0, 41.0, 116.0));
        let f = validate_fence(&items).unwrap();
        assert_eq!(f.zones.len(), 3);
        assert_eq!(f.check(at(40.05, 116.05)), None);
        assert_eq!(f.check(at(41.0, 116.01)), None);
        assert_eq!(
            f.check(at(40.0, 116.0)),
            Some(Breach::InsideExclusion { zone: 1 })
        );
        assert_eq!(
            f.describe(&f.check(at(40.0, 116.0)).unwrap()),
            "inside exclusion circle (item 4)"
        );
        assert_eq!(f.check(at(40.5, 116.0)), Some(Breach::OutsideInclusion));
        assert_eq!(Fence::default().check(at(0.0, 0.0)), None);
    }

    #[test]
    fn bad_fences_are_refused_with_their_item_and_code() {
        let refuse = |items: &[MissionItem]| validate_fence(items).unwrap_err();
        // Too few vertices.
        let tri: Vec<_> = square(cmd::POLYGON_VERTEX_INCLUSION)[..2]
            .iter()
            .map(|v| MissionItem { param1: 2.0, ..*v })
            .collect();
        assert_eq!(refuse(&tri).mav_mission_result, result::INVALID_PARAM1);
        // A polygon that ends early (declared 4, has 3): not closed.
        let e = refuse(&square(cmd::POLYGON_VERTEX_INCLUSION)[..3]);
        assert_eq!(
            (e.item, e.mav_mission_result),
            (3, result::INVALID_SEQUENCE)
        );
        // The first vertex repeated at the end.
        let mut closed = square(cmd::POLYGON_VERTEX_EXCLUSION);
        closed[3] = MissionItem { ..closed[0] };
        assert_eq!(refuse(&closed).item, 3);
        // A bow tie.
        let mut bow = square(cmd::POLYGON_VERTEX_INCLUSION);
        bow.swap(2, 3);
        assert!(refuse(&bow).reason.contains("intersects itself"));
        // Radius.
        for r in [0.0, -5.0, f32::NAN, f32::INFINITY] {
            let e = refuse(&[vertex(cmd::CIRCLE_INCLUSION, r, 40.0, 116.0)]);
            assert_eq!(e.mav_mission_result, result::INVALID_PARAM1, "{r}");
        }
        // Coordinates.
        let e = refuse(&[vertex(cmd::CIRCLE_INCLUSION, 10.0, 95.0, 116.0)]);
        assert_eq!(e.mav_mission_result, result::INVALID_PARAM5_X);
        let e = refuse(&[vertex(cmd::CIRCLE_INCLUSION, 10.0, 40.0, 190.0)]);
        assert_eq!(e.mav_mission_result, result::INVALID_PARAM6_Y);
        // Return point, mission commands, frames.
        let e = refuse(&[vertex(cmd::RETURN_POINT, 0.0, 40.0, 116.0)]);
        assert_eq!(e.mav_mission_result, result::UNSUPPORTED);
        assert!(e.reason.contains("RETURN_POINT"));
        let e = refuse(&[vertex(16, 0.0, 40.0, 116.0)]);
        assert_eq!(e.mav_mission_result, result::UNSUPPORTED);
        let mut local = vertex(cmd::CIRCLE_INCLUSION, 10.0, 40.0, 116.0);
        local.frame = 1;
        assert_eq!(
            refuse(&[local]).mav_mission_result,
            result::UNSUPPORTED_FRAME
        );
        // Mixed polygon: vertex 2 belongs to another polygon.
        let mut mixed = square(cmd::POLYGON_VERTEX_INCLUSION);
        mixed[2].command = cmd::POLYGON_VERTEX_EXCLUSION;
        assert_eq!(refuse(&mixed).item, 2);
        assert!(validate_fence(&[]).unwrap().is_empty());
    }
}
