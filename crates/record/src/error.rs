//! The one error type of the report writers. Every variant names what it was about (a
//! path or a column) so that a binary can print the chain without adding context.

use std::path::PathBuf;

/// Why a report file could not be built or written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Creating, writing or flushing a file failed.
    #[error("cannot write {path}")]
    Io {
        /// The file or directory being written.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// Serialising `summary.json` failed.
    #[error("cannot serialise {path}")]
    Json {
        /// The file being written.
        path: PathBuf,
        /// The underlying serde error.
        #[source]
        source: serde_json::Error,
    },
    /// `plotters` failed to draw or encode a figure.
    #[error("cannot draw {path}: {message}")]
    Plot {
        /// The PNG being drawn.
        path: PathBuf,
        /// The plotters error, rendered to text (its error type is generic over the
        /// backend and not `Send + Sync`).
        message: String,
    },
    /// The embedded font could not be parsed (a packaging bug, not an input error).
    #[error("the embedded report font is not a valid TrueType font")]
    InvalidFont,
    /// A column name or unit contains a character that is not `[A-Za-z0-9_]`, or the name
    /// is empty.
    #[error("invalid column name {name:?} (unit {unit:?}): use [A-Za-z0-9_], name non-empty")]
    InvalidColumnName {
        /// The name as given.
        name: String,
        /// The unit as given.
        unit: String,
    },
    /// A column with this header already exists.
    #[error("duplicate column {header}")]
    DuplicateColumn {
        /// The header, `name_unit`.
        header: String,
    },
    /// A column is required but the series has none by that header.
    #[error("no column {header}")]
    MissingColumn {
        /// The header, `name_unit`.
        header: String,
    },
    /// `push_row` was given a row whose length is not the number of columns.
    #[error("row has {got} values, the series has {expected} columns")]
    RowLength {
        /// Number of columns.
        expected: usize,
        /// Number of values given.
        got: usize,
    },
    /// Two columns handed to a computation have different lengths.
    #[error("columns have different lengths: {what}")]
    LengthMismatch {
        /// Which columns, and their lengths.
        what: String,
    },
    /// A parameter of a computation is outside its allowed range.
    #[error("{field} = {value} is outside the allowed range {allowed}")]
    InvalidParameter {
        /// The parameter, as named in its struct.
        field: &'static str,
        /// The value given.
        value: f64,
        /// The allowed range, as text.
        allowed: &'static str,
    },
}
