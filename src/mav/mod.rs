//! MAVLink boundary. (being written)
