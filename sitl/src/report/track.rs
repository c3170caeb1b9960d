//! The ground track of a run: `track.geojson` (RFC 7946), `track.kml` (OGC KML 2.2) and a
//! PNG map, with the start, each target reached and the end marked.
//!
//! The track is the simulator's truth position (the series' `north_m`, `east_m` and
//! `altitude_m` columns about the launch point) converted to latitude and longitude with
//! the sensor model's local tangent plane ([`balloon_sim::sensors::lat_lon_deg`]), one
//! point per sample. GeoJSON coordinates are `[longitude, latitude, altitude_m]`; KML's are
//! `longitude,latitude,altitude` with `altitudeMode absolute` (metres above sea level).
//!
//! Pure apart from the three writers, which only write their file.

use std::fmt::Write as _;
use std::path::Path;

use plotters::prelude::*;

use super::font::{FAMILY, ensure_registered};
use super::{ReportError, Summary, TimeSeries};

/// One point of the track.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    pub time_s: f64,
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    /// Geometric altitude, m AMSL.
    pub altitude_m: f64,
}

/// A marked point: start, a target reached, the end.
#[derive(Debug, Clone, PartialEq)]
pub struct Mark {
    pub label: String,
    pub kind: MarkKind,
    pub at: TrackPoint,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkKind {
    Start,
    Target,
    End,
}

impl MarkKind {
    fn name(self) -> &'static str {
        match self {
            MarkKind::Start => "start",
            MarkKind::Target => "target",
            MarkKind::End => "end",
        }
    }
}

/// The track from the series, about the launch point `origin_deg` (lat, lon). Rows with
/// a non-finite position are left out. `None` if the series has no position columns.
pub fn track_from_series(series: &TimeSeries, origin_deg: (f64, f64)) -> Option<Vec<TrackPoint>> {
    let t = series.column("time_s")?;
    let n = series.column("north_m")?;
    let e = series.column("east_m")?;
    let h = series.column("altitude_m")?;
    Some(
        t.iter()
            .zip(n)
            .zip(e)
            .zip(h)
            .filter(|(((t, n), e), h)| {
                t.is_finite() && n.is_finite() && e.is_finite() && h.is_finite()
            })
            .map(|(((t, n), e), h)| {
                let (latitude_deg, longitude_deg) =
                    balloon_sim::sensors::lat_lon_deg(origin_deg.0, origin_deg.1, *n, *e);
                TrackPoint {
                    time_s: *t,
                    latitude_deg,
                    longitude_deg,
                    altitude_m: *h,
                }
            })
            .collect(),
    )
}

/// The start, every target reached (at the sample where it was reached) and the end.
pub fn marks(track: &[TrackPoint], summary: &Summary) -> Vec<Mark> {
    let (Some(first), Some(last)) = (track.first(), track.last()) else {
        return Vec::new();
    };
    let mut out = vec![Mark {
        label: "start".into(),
        kind: MarkKind::Start,
        at: *first,
    }];
    for t in &summary.targets {
        if let Some(r) = t.reached_at_s {
            let i = track.partition_point(|p| p.time_s < r).min(track.len() - 1);
            out.push(Mark {
                label: format!("{:.0} m reached at {r:.0} s", t.altitude_m),
                kind: MarkKind::Target,
                at: track[i],
            });
        }
    }
    out.push(Mark {
        label: format!("end at {:.0} s", last.time_s),
        kind: MarkKind::End,
        at: *last,
    });
    out
}

fn escape_xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The GeoJSON FeatureCollection: one LineString, one Point per mark.
pub fn geojson(track: &[TrackPoint], marks: &[Mark]) -> String {
    let coords: Vec<serde_json::Value> = track
        .iter()
        .map(|p| serde_json::json!([p.longitude_deg, p.latitude_deg, p.altitude_m]))
        .collect();
    let mut features = vec![serde_json::json!({
        "type": "Feature",
        "properties": {"name": "track", "start_s": track.first().map(|p| p.time_s), "end_s": track.last().map(|p| p.time_s)},
        "geometry": {"type": "LineString", "coordinates": coords},
    })];
    for m in marks {
        features.push(serde_json::json!({
            "type": "Feature",
            "properties": {"name": m.label, "kind": m.kind.name(), "time_s": m.at.time_s, "altitude_m": m.at.altitude_m},
            "geometry": {"type": "Point", "coordinates": [m.at.longitude_deg, m.at.latitude_deg, m.at.altitude_m]},
        }));
    }
    let doc = serde_json::json!({"type": "FeatureCollection", "features": features});
    // A Value always serialises.
    serde_json::to_string_pretty(&doc).unwrap_or_default() + "\n"
}

/// The KML document: one LineString placemark, one Point placemark per mark.
pub fn kml(track: &[TrackPoint], marks: &[Mark], name: &str) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<kml xmlns=\"http://www.opengis.net/kml/2.2\">\n<Document>\n<name>{}</name>\n\
         <Style id=\"track\"><LineStyle><color>ff0000ff</color><width>2</width></LineStyle></Style>\n\
         <Placemark><name>track</name><styleUrl>#track</styleUrl><LineString><altitudeMode>absolute</altitudeMode><coordinates>\n",
        escape_xml(name)
    );
    for p in track {
        let _ = writeln!(
            s,
            "{:.7},{:.7},{:.1}",
            p.longitude_deg, p.latitude_deg, p.altitude_m
        );
    }
    s.push_str("</coordinates></LineString></Placemark>\n");
    for m in marks {
        let _ = writeln!(
            s,
            "<Placemark><name>{}</name><Point><altitudeMode>absolute</altitudeMode><coordinates>{:.7},{:.7},{:.1}</coordinates></Point></Placemark>",
            escape_xml(&m.label),
            m.at.longitude_deg,
            m.at.latitude_deg,
            m.at.altitude_m
        );
    }
    s.push_str("</Document>\n</kml>\n");
    s
}

fn write(path: &Path, text: &str) -> Result<(), ReportError> {
    std::fs::write(path, text).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes `track.geojson` and `track.kml` into `dir`; returns their paths.
pub fn write_track_files(
    dir: &Path,
    track: &[TrackPoint],
    marks: &[Mark],
    name: &str,
) -> Result<Vec<std::path::PathBuf>, ReportError> {
    let g = dir.join("track.geojson");
    write(&g, &geojson(track, marks))?;
    let k = dir.join("track.kml");
    write(&k, &kml(track, marks, name))?;
    Ok(vec![g, k])
}

/// Map width and height, px.
const MAP_PX: (u32, u32) = (900, 800);

/// Draws the track as a map PNG: longitude across, latitude up, the degrees of longitude
/// shortened by cos(latitude) so that distances look right; start (green), targets reached
/// (blue) and end (red) marked and listed in the legend.
pub fn plot_track(
    path: &Path,
    title: &str,
    track: &[TrackPoint],
    marks: &[Mark],
) -> Result<(), ReportError> {
    ensure_registered()?;
    draw_track(path, title, track, marks).map_err(|message| ReportError::Plot {
        path: path.to_path_buf(),
        message,
    })
}

fn draw_track(
    path: &Path,
    title: &str,
    track: &[TrackPoint],
    marks: &[Mark],
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<_>| e.to_string();
    let root = BitMapBackend::new(path, MAP_PX).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let lat = |p: &TrackPoint| p.latitude_deg;
    let lon = |p: &TrackPoint| p.longitude_deg;
    let range = |f: &dyn Fn(&TrackPoint) -> f64| {
        track
            .iter()
            .map(f)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            })
    };
    let (mut lat_lo, mut lat_hi) = range(&lat);
    let (mut lon_lo, mut lon_hi) = range(&lon);
    if !lat_lo.is_finite() {
        (lat_lo, lat_hi, lon_lo, lon_hi) = (-1.0, 1.0, -1.0, 1.0);
    }
    // Equal ground scale on both axes, with a 5 % margin and at least ~1 km of extent.
    let cos_lat = (0.5 * (lat_lo + lat_hi)).to_radians().cos().max(0.05);
    let (c_lat, c_lon) = (0.5 * (lat_lo + lat_hi), 0.5 * (lon_lo + lon_hi));
    let half = (0.5 * (lat_hi - lat_lo))
        .max(0.5 * (lon_hi - lon_lo) * cos_lat)
        .max(0.005)
        * 1.08;
    let (w, h) = (f64::from(MAP_PX.0 - 110), f64::from(MAP_PX.1 - 150));
    let (half_lat, half_lon) = if w / h > 1.0 {
        (half, half * (w / h) / cos_lat)
    } else {
        (half * (h / w), half / cos_lat)
    };
    let mut chart = ChartBuilder::on(&root.margin(10, 20, 10, 10))
        .caption(title, (FAMILY, 24).into_font().color(&BLACK))
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(
            c_lon - half_lon..c_lon + half_lon,
            c_lat - half_lat..c_lat + half_lat,
        )
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("longitude, deg E")
        .y_desc("latitude, deg N")
        .x_label_formatter(&|v| format!("{v:.2}"))
        .y_label_formatter(&|v| format!("{v:.2}"))
        .label_style((FAMILY, 15).into_font().color(&BLACK))
        .axis_desc_style((FAMILY, 17).into_font().color(&BLACK))
        .draw()
        .map_err(err)?;
    chart
        .draw_series(LineSeries::new(
            track.iter().map(|p| (lon(p), lat(p))),
            BLACK.stroke_width(2),
        ))
        .map_err(err)?
        .label("track")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    for kind in [MarkKind::Start, MarkKind::Target, MarkKind::End] {
        let colour = match kind {
            MarkKind::Start => RGBColor(0, 150, 0),
            MarkKind::Target => RGBColor(0, 70, 200),
            MarkKind::End => RGBColor(210, 0, 0),
        };
        let of_kind: Vec<&Mark> = marks.iter().filter(|m| m.kind == kind).collect();
        if of_kind.is_empty() {
            continue;
        }
        let label = match kind {
            MarkKind::Target => format!("targets reached ({})", of_kind.len()),
            _ => of_kind[0].label.clone(),
        };
        chart
            .draw_series(
                of_kind
                    .iter()
                    .map(|m| Circle::new((lon(&m.at), lat(&m.at)), 7, colour.filled())),
            )
            .map_err(err)?
            .label(label)
            .legend(move |(x, y)| Circle::new((x + 10, y), 6, colour.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FAMILY, 15).into_font().color(&BLACK))
        .draw()
        .map_err(err)?;
    root.present().map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track() -> Vec<TrackPoint> {
        (0..5)
            .map(|i| TrackPoint {
                time_s: i as f64 * 10.0,
                latitude_deg: 40.0,
                longitude_deg: 116.0 + i as f64 * 0.01,
                altitude_m: 100.0 * i as f64,
            })
            .collect()
    }

    #[test]
    fn geojson_is_a_feature_collection_of_the_track_and_marks() {
        let t = track();
        let m = vec![
            Mark {
                label: "start".into(),
                kind: MarkKind::Start,
                at: t[0],
            },
            Mark {
                label: "end <x>".into(),
                kind: MarkKind::End,
                at: t[4],
            },
        ];
        let v: serde_json::Value = serde_json::from_str(&geojson(&t, &m)).unwrap();
        assert_eq!(v["type"], "FeatureCollection");
        let line = &v["features"][0]["geometry"];
        assert_eq!(line["type"], "LineString");
        assert_eq!(line["coordinates"].as_array().unwrap().len(), 5);
        // [lon, lat, alt]
        assert_eq!(line["coordinates"][4][0], 116.04);
        assert_eq!(line["coordinates"][4][1], 40.0);
        assert_eq!(v["features"][2]["properties"]["kind"], "end");
        let k = kml(&t, &m, "a&b");
        assert!(
            k.contains("<name>a&amp;b</name>") && k.contains("end &lt;x&gt;"),
            "{k}"
        );
        assert!(k.contains("116.0400000,40.0000000,400.0"), "{k}");
    }
}
