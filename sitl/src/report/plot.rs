//! PNG figures of a run, drawn with `plotters`' bitmap backend and the embedded font.
//!
//! A figure is a grid of [`Panel`]s (two per row), each drawing some columns against
//! `time_s`, with its y label, a time axis and a legend strip above the plot naming each
//! line by its column header. [`standard_plots`] writes the figures of the paper from
//! whichever of their columns the series has.
//!
//! Lines are thinned by [`downsample_min_max`] to at most
//! [`DEFAULT_MAX_POINTS_PER_LINE`] points: a 1 Hz record of 20,000 s has ten times more
//! samples than a 1,000 px wide panel has pixel columns, and keeping each bucket's minimum
//! and maximum (rather than every n-th sample) keeps a one-sample spike of `dp_pa`
//! visible. NaN samples break a line instead of being drawn as zero.
//!
//! # Known limitations
//! - Time is always the x axis, in seconds.
//! - A run of valid samples only one sample long (isolated between NaNs) draws no line.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use rayon::prelude::*;

use super::font::{FAMILY, ensure_registered};
use super::{ReportError, TimeSeries};

/// Points per drawn line at most (plus two per NaN gap): about two per pixel column of a
/// panel, which is what min/max thinning needs to look the same as the full line.
pub const DEFAULT_MAX_POINTS_PER_LINE: usize = 2_000;

/// Size of one panel, px: wide enough for 8 time ticks of five digits, tall enough for
/// 6 y ticks plus the legend strip.
const PANEL_WIDTH_PX: u32 = 800;
const PANEL_HEIGHT_PX: u32 = 420;
/// Height of the figure title band, px.
const TITLE_HEIGHT_PX: u32 = 50;
/// Height of the legend strip above each panel's plot, px.
const LEGEND_HEIGHT_PX: u32 = 30;

const TITLE_FONT_PX: u32 = 28;
const LABEL_FONT_PX: u32 = 16;
const AXIS_DESC_FONT_PX: u32 = 18;
const LEGEND_FONT_PX: u32 = 16;

/// Line colours, in order of the columns of a panel: the Tableau 10 palette, chosen to be
/// distinguishable from each other (also in greyscale print, by lightness) and on white.
const LINE_COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// One plot of a figure: some columns against `time_s`, sharing a y axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Text of the y axis, with its unit (`"altitude [m]"`).
    pub y_label: String,
    /// Headers of the columns to draw (`"altitude_m"`), one line each, in legend order.
    pub columns: Vec<String>,
}

impl Panel {
    /// A panel drawing `columns` under the y label `y_label`.
    pub fn new(y_label: impl Into<String>, columns: &[&str]) -> Self {
        Self {
            y_label: y_label.into(),
            columns: columns.iter().map(|&c| c.to_owned()).collect(),
        }
    }
}

/// Thins `(time, value)` samples for drawing, keeping the extremes.
///
/// Returns the runs of consecutive samples where both are finite, each as a line to draw.
/// With `n` samples and `n > max_points`, samples are grouped into buckets of
/// `ceil(n / (max_points / 2))` consecutive samples (the same size across runs) and each
/// bucket contributes its minimum and its maximum, in time order, so the result has at
/// most `max_points` points plus two per run. With `n <= max_points` every finite sample
/// is kept.
pub fn downsample_min_max(
    time_s: &[f64],
    values: &[f64],
    max_points: usize,
) -> Vec<Vec<(f64, f64)>> {
    let n = time_s.len().min(values.len());
    let buckets = (max_points / 2).max(1);
    let bucket_len = if n <= max_points.max(2) {
        1
    } else {
        n.div_ceil(buckets)
    };
    let valid = |i: usize| time_s[i].is_finite() && values[i].is_finite();

    let mut runs = Vec::new();
    let mut i = 0;
    while i < n {
        if !valid(i) {
            i += 1;
            continue;
        }
        let start = i;
        while i < n && valid(i) {
            i += 1;
        }
        runs.push(thin_run(&time_s[start..i], &values[start..i], bucket_len));
    }
    runs
}

/// Min and max of each bucket of one all-finite run.
fn thin_run(time_s: &[f64], values: &[f64], bucket_len: usize) -> Vec<(f64, f64)> {
    if bucket_len <= 1 {
        return time_s.iter().copied().zip(values.iter().copied()).collect();
    }
    let mut points = Vec::with_capacity(2 * time_s.len().div_ceil(bucket_len));
    for (t, v) in time_s.chunks(bucket_len).zip(values.chunks(bucket_len)) {
        let (mut lo, mut hi) = (0, 0);
        for (k, &x) in v.iter().enumerate() {
            if x < v[lo] {
                lo = k;
            }
            if x > v[hi] {
                hi = k;
            }
        }
        let (first, second) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        points.push((t[first], v[first]));
        if second != first {
            points.push((t[second], v[second]));
        }
    }
    points
}

/// `[min, max]` of the finite values, or `None`.
fn finite_range(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// Widens a data range by 5 % on each side, or to a visible height when it is flat.
fn padded((lo, hi): (f64, f64)) -> (f64, f64) {
    let span = hi - lo;
    let pad = if span > 0.0 {
        0.05 * span
    } else if lo != 0.0 {
        0.05 * lo.abs()
    } else {
        1.0
    };
    (lo - pad, hi + pad)
}

/// Decimals that tell ticks `span / ticks` apart, 0 to 6.
fn tick_decimals(span: f64, ticks: usize) -> usize {
    let step = span / ticks.max(1) as f64;
    if !(step.is_finite() && step > 0.0) {
        return 0;
    }
    (-step.log10().floor()).clamp(0.0, 6.0) as usize
}

fn format_tick(value: f64, decimals: usize) -> String {
    let text = format!("{value:.decimals$}");
    // "-0" and "-0.00" are noise on an axis.
    if text
        .trim_start_matches('-')
        .bytes()
        .all(|b| b == b'0' || b == b'.')
    {
        text.trim_start_matches('-').to_owned()
    } else {
        text
    }
}

/// Draws `panels` of `series` against its `time_s` column into the PNG `path`, two panels
/// per row (one if there is only one), under `title`.
///
/// Every column named by a panel must exist (a missing one is
/// [`ReportError::MissingColumn`]); a column without any finite sample is drawn as an
/// empty line whose legend says "no data".
pub fn plot_panels(
    path: impl AsRef<Path>,
    title: &str,
    series: &TimeSeries,
    panels: &[Panel],
) -> Result<(), ReportError> {
    let path = path.as_ref();
    ensure_registered()?;
    let time_s = series.require("time_s")?;
    let mut lines = Vec::with_capacity(panels.len());
    for panel in panels {
        let columns = panel
            .columns
            .iter()
            .map(|header| Ok((header.as_str(), series.require(header)?)))
            .collect::<Result<Vec<_>, ReportError>>()?;
        lines.push(columns);
    }
    draw_figure(path, title, time_s, panels, &lines).map_err(|message| ReportError::Plot {
        path: path.to_path_buf(),
        message,
    })
}

/// Writes a histogram of `values` (finite ones) in `bins` equal bins as a PNG, with the
/// count of each bin on the y axis; an empty input draws empty axes.
pub fn plot_histogram(
    path: impl AsRef<Path>,
    title: &str,
    x_label: &str,
    values: &[f64],
    bins: usize,
) -> Result<(), ReportError> {
    let path = path.as_ref();
    ensure_registered()?;
    draw_histogram(path, title, x_label, values, bins.max(1)).map_err(|message| ReportError::Plot {
        path: path.to_path_buf(),
        message,
    })
}

fn draw_histogram(
    path: &Path,
    title: &str,
    x_label: &str,
    values: &[f64],
    bins: usize,
) -> Result<(), String> {
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    let (lo, hi) = finite_range(finite.iter().copied())
        .map(|(lo, hi)| if hi > lo { (lo, hi) } else { padded((lo, hi)) })
        .unwrap_or((0.0, 1.0));
    let width = (hi - lo) / bins as f64;
    let mut counts = vec![0u32; bins];
    for v in &finite {
        let i = (((v - lo) / width).floor().max(0.0) as usize).min(bins - 1);
        counts[i] += 1;
    }
    let max_count = counts.iter().copied().max().unwrap_or(0).max(1);
    let top = f64::from(max_count) * 1.1;
    // At most one label per whole run: with six labels over a few runs the mesh would put
    // ticks at halves, and the whole-number format would print "0, 0, 1, 2, 2".
    let y_labels = (max_count as usize + 1).min(6);
    let root = BitMapBackend::new(path, (PANEL_WIDTH_PX, PANEL_HEIGHT_PX + TITLE_HEIGHT_PX))
        .into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let err = |e: DrawingAreaErrorKind<_>| e.to_string();
    let mut chart = ChartBuilder::on(&root.margin(6, 16, 10, 16))
        .caption(title, (FAMILY, LABEL_FONT_PX + 4).into_font().color(&BLACK))
        .x_label_area_size(48)
        .y_label_area_size(64)
        .build_cartesian_2d(lo..hi, 0.0..top)
        .map_err(err)?;
    let x_decimals = tick_decimals(hi - lo, 8);
    let x_fmt = move |v: &f64| format_tick(*v, x_decimals);
    let y_fmt = |v: &f64| format_tick(*v, 0);
    chart
        .configure_mesh()
        .x_labels(8)
        .y_labels(y_labels)
        .x_desc(x_label)
        .y_desc("runs")
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style((FAMILY, LABEL_FONT_PX).into_font().color(&BLACK))
        .axis_desc_style((FAMILY, AXIS_DESC_FONT_PX).into_font().color(&BLACK))
        .draw()
        .map_err(err)?;
    chart
        .draw_series(counts.iter().enumerate().map(|(i, c)| {
            let x0 = lo + i as f64 * width;
            Rectangle::new(
                [(x0, 0.0), (x0 + width, f64::from(*c))],
                LINE_COLOURS[0].filled(),
            )
        }))
        .map_err(err)?;
    root.present().map_err(|e| e.to_string())
}

type Lines<'a> = Vec<(&'a str, &'a [f64])>;

fn draw_figure(
    path: &Path,
    title: &str,
    time_s: &[f64],
    panels: &[Panel],
    lines: &[Lines<'_>],
) -> Result<(), String> {
    let grid_cols = if panels.len() <= 1 { 1 } else { 2 };
    let grid_rows = panels.len().div_ceil(grid_cols).max(1);
    let width = PANEL_WIDTH_PX * grid_cols as u32;
    let height = TITLE_HEIGHT_PX + PANEL_HEIGHT_PX * grid_rows as u32;

    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (title_area, body) = root.split_vertically(TITLE_HEIGHT_PX);
    title_area
        .titled(title, (FAMILY, TITLE_FONT_PX).into_font().color(&BLACK))
        .map_err(|e| e.to_string())?;

    let x_range = finite_range(time_s.iter().copied())
        .map(|(lo, hi)| if hi > lo { (lo, hi) } else { padded((lo, hi)) })
        .unwrap_or((0.0, 1.0));
    let areas = body.split_evenly((grid_rows, grid_cols));
    for ((area, panel), columns) in areas.iter().zip(panels).zip(lines) {
        draw_panel(area, &panel.y_label, time_s, x_range, columns)?;
    }
    root.present().map_err(|e| e.to_string())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    y_label: &str,
    time_s: &[f64],
    x_range: (f64, f64),
    columns: &[(&str, &[f64])],
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let area = area.margin(6, 6, 10, 16);
    let (legend_area, plot_area) = area.split_vertically(LEGEND_HEIGHT_PX);

    let runs: Vec<Vec<Vec<(f64, f64)>>> = columns
        .iter()
        .map(|(_, values)| downsample_min_max(time_s, values, DEFAULT_MAX_POINTS_PER_LINE))
        .collect();
    let y_range = finite_range(runs.iter().flatten().flatten().map(|&(_, y)| y))
        .map(padded)
        .unwrap_or((0.0, 1.0));

    const X_TICKS: usize = 8;
    const Y_TICKS: usize = 6;
    let x_decimals = tick_decimals(x_range.1 - x_range.0, X_TICKS);
    let y_decimals = tick_decimals(y_range.1 - y_range.0, Y_TICKS);
    let x_fmt = move |v: &f64| format_tick(*v, x_decimals);
    let y_fmt = move |v: &f64| format_tick(*v, y_decimals);

    let mut chart = ChartBuilder::on(&plot_area)
        .x_label_area_size(48)
        .y_label_area_size(96)
        .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_labels(X_TICKS)
        .y_labels(Y_TICKS)
        .x_desc("time [s]")
        .y_desc(y_label)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style((FAMILY, LABEL_FONT_PX).into_font().color(&BLACK))
        .axis_desc_style((FAMILY, AXIS_DESC_FONT_PX).into_font().color(&BLACK))
        .bold_line_style(RGBColor(215, 215, 215))
        .light_line_style(RGBColor(240, 240, 240))
        .draw()
        .map_err(err)?;

    // One data pixel, in data units: lines are drawn three times, shifted by a pixel
    // right and up, for a 2 px look. `plotters` draws wider strokes as one mitred
    // polygon per path, which leaves holes in dense zig-zags and shoots spikes far
    // outside the plot at sharp reversals (a one-sample `dp_pa` spike), so every stroke
    // here is 1 px.
    let (plot_w, plot_h) = chart.plotting_area().dim_in_pixel();
    let px_x = (x_range.1 - x_range.0) / f64::from(plot_w.max(1));
    let px_y = (y_range.1 - y_range.0) / f64::from(plot_h.max(1));
    let offsets = [(0.0, 0.0), (px_x, 0.0), (0.0, px_y)];

    let legend_font = (FAMILY, LEGEND_FONT_PX).into_font().color(&BLACK);
    let legend_y = (LEGEND_HEIGHT_PX / 2) as i32;
    // Legend entries start where the plot's y axis is, so they read as the panel's.
    let mut legend_x = 96;
    for (i, ((header, _), runs)) in columns.iter().zip(&runs).enumerate() {
        let colour = LINE_COLOURS[i % LINE_COLOURS.len()];
        chart
            .draw_series(runs.iter().flat_map(|run| {
                offsets.iter().map(move |&(dx, dy)| {
                    PathElement::new(
                        run.iter()
                            .map(|&(x, y)| (x + dx, y + dy))
                            .collect::<Vec<_>>(),
                        colour.stroke_width(1),
                    )
                })
            }))
            .map_err(err)?;

        let label = if runs.is_empty() {
            format!("{header} (no data)")
        } else {
            (*header).to_owned()
        };
        legend_area
            .draw(&PathElement::new(
                vec![(legend_x, legend_y), (legend_x + 28, legend_y)],
                colour.stroke_width(3),
            ))
            .map_err(err)?;
        let text_x = legend_x + 36;
        legend_area
            .draw(&Text::new(
                label.clone(),
                (text_x, legend_y),
                legend_font.pos(Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(err)?;
        let (text_w, _) = legend_area
            .estimate_text_size(&label, &legend_font)
            .map_err(err)?;
        legend_x = text_x + text_w as i32 + 28;
    }
    Ok(())
}

/// One figure of [`standard_plots`]: file name, title, and panels as
/// `(y label, candidate columns)`.
struct FigureSpec {
    file: &'static str,
    title: &'static str,
    panels: &'static [(&'static str, &'static [&'static str])],
}

/// The figures of the paper, by number, and the blower flow.
const STANDARD_FIGURES: &[FigureSpec] = &[
    FigureSpec {
        file: "fig05_motion.png",
        title: "Fig. 5: positions and velocities",
        panels: &[
            ("altitude [m]", &["altitude_m", "target_altitude_m"]),
            ("horizontal position [m]", &["north_m", "east_m"]),
            ("horizontal velocity [m/s]", &["vn_mps", "ve_mps"]),
            ("vertical velocity, down [m/s]", &["vd_mps"]),
        ],
    },
    FigureSpec {
        file: "fig06_vertical_forces.png",
        title: "Fig. 6: vertical forces and acceleration",
        panels: &[
            ("force [N]", &["buoyancy_n", "weight_n"]),
            ("force [N]", &["drag_n", "net_lift_n"]),
            ("acceleration, down [m/s^2]", &["accel_down_mps2"]),
        ],
    },
    FigureSpec {
        file: "fig07_pod.png",
        title: "Fig. 7: pod attitude, position and cable tension",
        panels: &[
            ("pod angle [deg]", &["pod_theta_deg", "pod_phi_deg"]),
            ("pod position [m]", &["pod_x_m", "pod_y_m", "pod_z_m"]),
            ("cable tension [N]", &["cable_tension_n"]),
        ],
    },
    FigureSpec {
        file: "fig10_volumes.png",
        title: "Fig. 10: gas volumes and ballonet air",
        panels: &[
            ("volume [m^3]", &["helium_volume_m3", "ballonet_volume_m3"]),
            ("ballonet air [kg]", &["ballonet_air_kg"]),
        ],
    },
    FigureSpec {
        file: "fig11_pressure.png",
        title: "Fig. 11: envelope pressure difference",
        panels: &[(
            "pressure difference [Pa]",
            &["dp_pa", "dp_limit_pa", "dp_estimate_pa"],
        )],
    },
    FigureSpec {
        file: "fig12_temperatures.png",
        title: "Fig. 12: temperatures",
        panels: &[
            ("superheat [K]", &["helium_superheat_k", "air_superheat_k"]),
            ("ambient temperature [K]", &["ambient_temp_k"]),
        ],
    },
    FigureSpec {
        file: "sky.png",
        title: "Day and night: sun, superheat, pressure difference, battery, altitude",
        panels: &[
            ("sun elevation [deg]", &["sun_elevation_deg"]),
            ("helium superheat [K]", &["helium_superheat_k"]),
            ("pressure difference [Pa]", &["dp_pa"]),
            ("battery state of charge", &["battery_soc"]),
            ("altitude [m]", &["altitude_m", "target_altitude_m"]),
        ],
    },
    FigureSpec {
        file: "blower.png",
        title: "Blower mass flow",
        panels: &[("mass flow [kg/s]", &["blower_cmd_kgs", "blower_flow_kgs"])],
    },
];

/// Writes the standard figures of a run into `dir` (which must exist) and returns the
/// paths written, in this order:
///
/// | file | panels: columns |
/// | --- | --- |
/// | `fig05_motion.png` | `altitude_m`, `target_altitude_m`; `north_m`, `east_m`; `vn_mps`, `ve_mps`; `vd_mps` |
/// | `fig06_vertical_forces.png` | `buoyancy_n`, `weight_n`; `drag_n`, `net_lift_n`; `accel_down_mps2` |
/// | `fig07_pod.png` | `pod_theta_deg`, `pod_phi_deg`; `pod_x_m`, `pod_y_m`, `pod_z_m`; `cable_tension_n` |
/// | `fig10_volumes.png` | `helium_volume_m3`, `ballonet_volume_m3`; `ballonet_air_kg` |
/// | `fig11_pressure.png` | `dp_pa`, `dp_limit_pa`, `dp_estimate_pa` |
/// | `fig12_temperatures.png` | `helium_superheat_k`, `air_superheat_k`; `ambient_temp_k` |
/// | `sky.png` | `sun_elevation_deg`; `helium_superheat_k`; `dp_pa`; `battery_soc`; `altitude_m`, `target_altitude_m` |
/// | `blower.png` | `blower_cmd_kgs`, `blower_flow_kgs` |
///
/// Columns the series lacks are left out, a panel left with none is dropped, and a
/// figure left with no panel is not written. `time_s` is required. Figures are drawn in
/// parallel (rayon).
pub fn standard_plots(
    dir: impl AsRef<Path>,
    series: &TimeSeries,
) -> Result<Vec<PathBuf>, ReportError> {
    let dir = dir.as_ref();
    series.require("time_s")?;
    let figures: Vec<(PathBuf, &str, Vec<Panel>)> = STANDARD_FIGURES
        .iter()
        .filter_map(|spec| {
            let panels: Vec<Panel> = spec
                .panels
                .iter()
                .filter_map(|(y_label, candidates)| {
                    let present: Vec<&str> = candidates
                        .iter()
                        .copied()
                        .filter(|c| series.column(c).is_some())
                        .collect();
                    (!present.is_empty()).then(|| Panel::new(*y_label, &present))
                })
                .collect();
            (!panels.is_empty()).then(|| (dir.join(spec.file), spec.title, panels))
        })
        .collect();
    figures
        .par_iter()
        .map(|(path, title, panels)| {
            plot_panels(path, title, series, panels).map(|()| path.clone())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_lines_are_kept_whole_and_nan_splits_them() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
        let y = [1.0, 2.0, f64::NAN, 4.0, 5.0, f64::INFINITY];
        let runs = downsample_min_max(&t, &y, 100);
        assert_eq!(
            runs,
            vec![vec![(0.0, 1.0), (1.0, 2.0)], vec![(3.0, 4.0), (4.0, 5.0)]]
        );
    }

    #[test]
    fn long_lines_are_thinned_to_the_budget_and_keep_spikes() {
        let n = 20_000;
        let t: Vec<f64> = (0..n).map(f64::from).collect();
        let mut y: Vec<f64> = t.iter().map(|t| (t / 500.0).sin()).collect();
        y[12_345] = 50.0;
        y[777] = -50.0;
        let runs = downsample_min_max(&t, &y, 2_000);
        assert_eq!(runs.len(), 1);
        let run = &runs[0];
        assert!(run.len() <= 2_002, "{}", run.len());
        assert!(run.contains(&(12_345.0, 50.0)));
        assert!(run.contains(&(777.0, -50.0)));
        assert!(run.windows(2).all(|w| w[0].0 < w[1].0), "time order kept");
    }

    #[test]
    fn ticks_get_enough_decimals_and_no_negative_zero() {
        assert_eq!(tick_decimals(20_000.0, 8), 0);
        assert_eq!(tick_decimals(1.0, 6), 1);
        assert_eq!(tick_decimals(0.003, 6), 4);
        assert_eq!(format_tick(-0.0001, 2), "0.00");
        assert_eq!(format_tick(-1.5, 1), "-1.5");
        assert_eq!(padded((5.0, 5.0)), (4.75, 5.25));
        assert_eq!(padded((0.0, 0.0)), (-1.0, 1.0));
    }
}
