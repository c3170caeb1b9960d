//! # balloon-record
//!
//! The one format of a flight record in this workspace: named `f64` columns with units, one
//! row per sample, written as CSV with the header `name_unit` and NaN as an empty field. The
//! vehicle's onboard flight log (`balloon-autopilot --flight-log`) and the SITL reports
//! (`timeseries.csv`) both write it, so `balloon-sitl` can join the autopilot's record with
//! the simulator's after a two-process run. Files are the only I/O.
//!
//! ## Layout
//! - [`series`]: [`TimeSeries`] (in memory, columns addressed by [`ColumnId`]), the
//!   streaming writer [`CsvStream`] and the reader [`CsvTable`].
//! - [`error`]: [`ReportError`], one error type with the offending path or column.
//!
//! ## Column naming
//! A column is added as `(name, unit)` and known everywhere else by its header
//! `name_unit`, e.g. `("altitude", "m")` is `altitude_m`. Units are header-safe tokens
//! (`m`, `mps`, `pa`, `kgs`, `deg`), not typeset symbols, so that a header is also a
//! valid identifier in pandas, MATLAB and Julia.

pub mod error;
pub mod series;

pub use error::ReportError;
pub use series::{ColumnId, CsvStream, CsvTable, RowMut, TimeSeries};
