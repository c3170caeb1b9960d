//! Missions: items, validation, executor, file loaders. (being written)
