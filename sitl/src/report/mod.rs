//! Run reports: what a closed-loop run leaves on disk for a person to read.
//!
//! A simulation (or a flight log replay) records one row per sample into a
//! [`TimeSeries`], fills a [`Summary`] at the end, and calls the writers here. Files are
//! the only I/O: nothing in this module prints, reads a clock or touches a socket, so a
//! test can write a report into a temporary directory and read it back.
//!
//! # Layout
//! - [`series`]: [`TimeSeries`], named `f64` columns with units (`altitude_m`), and its
//!   streaming CSV writer (header `name_unit`, NaN written as an empty field).
//! - [`summary`]: [`Summary`] (`summary.json`), [`TargetSummary`] per commanded altitude
//!   and [`target_summaries`], the pure function that measures them from two columns.
//! - [`plot`]: PNG figures with `plotters`: [`plot_panels`] draws a grid of [`Panel`]s
//!   against `time_s`, [`standard_plots`] writes the figures of the paper from whichever
//!   columns exist, and [`downsample_min_max`] keeps 20,000-sample lines cheap to draw
//!   without hiding spikes.
//! - [`track`]: the ground track as `track.geojson`, `track.kml` and a PNG map with the
//!   start, the targets reached and the end marked.
//! - [`font`]: the font embedded in the binary (Noto Sans Regular, from the
//!   `ttf-noto-sans` crate) and its one-time registration with `plotters`, so text renders
//!   on a machine without any system fonts.
//! - [`error`]: [`ReportError`], one error type with the offending path or column.
//!
//! # Column naming
//! A column is added as `(name, unit)` and known everywhere else by its header
//! `name_unit`, e.g. `("altitude", "m")` is `altitude_m`. Units are header-safe tokens
//! (`m`, `mps`, `pa`, `kgs`, `deg`), not typeset symbols, so that a header is also a
//! valid identifier in pandas, MATLAB and Julia.

pub mod font;
pub mod plot;
pub mod summary;
pub mod track;

/// The record format and its error type live in `balloon-record` (the vehicle's flight log
/// writes the same format); re-exported so that a report names one path.
pub use balloon_record::{ReportError, error, series};
pub use plot::{
    DEFAULT_MAX_POINTS_PER_LINE, Panel, downsample_min_max, plot_panels, standard_plots,
};
pub use series::{ColumnId, CsvStream, CsvTable, RowMut, TimeSeries};
pub use summary::{Summary, TargetCriteria, TargetSummary, target_summaries, target_summaries_of};
