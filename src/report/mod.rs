//! Run reports: CSV, summary.json, plots. (being written)
