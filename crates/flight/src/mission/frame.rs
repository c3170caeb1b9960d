//! Altitude frames: the one conversion from an altitude given in a `MAV_FRAME` to m AMSL,
//! used by mission items (the item frame and `DO_CHANGE_ALTITUDE`'s param2) and by the
//! vehicle's commands (`COMMAND_INT`, `SET_POSITION_TARGET_GLOBAL_INT`).
//!
//! | frame | id | altitude means | here |
//! |---|---|---|---|
//! | `GLOBAL`, `GLOBAL_INT` | 0, 5 | above mean sea level | AMSL as given |
//! | `GLOBAL_RELATIVE_ALT`, `GLOBAL_RELATIVE_ALT_INT` | 3, 6 | above home | home + value |
//! | `GLOBAL_TERRAIN_ALT`, `GLOBAL_TERRAIN_ALT_INT` | 10, 11 | above the terrain under the vehicle | refused |
//! | `LOCAL_*`, `BODY_*`, `MISSION`, others | | not a global altitude | refused |
//!
//! Terrain frames are refused because the vehicle has no terrain model: it knows the ground
//! elevation of the launch site only, and a balloon drifts tens of kilometres from it, so
//! "above terrain" would silently be "above the launch site's ground". Local frames are
//! refused because a balloon that controls only its altitude has no local position origin
//! a ground station could rely on. A refused frame is an error the caller reports
//! (`MAV_RESULT_DENIED` / `MAV_MISSION_UNSUPPORTED_FRAME` with a STATUSTEXT); it is never
//! read as another frame.

use super::item::{frame, frame_name};

/// How a supported frame's altitude relates to mean sea level.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AltitudeReference {
    /// The value is m AMSL.
    MeanSeaLevel,
    /// The value is m above home (the launch point).
    Home,
}

/// A frame whose altitude this vehicle cannot honour.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("MAV_FRAME {frame} ({}) is not supported for altitudes: use GLOBAL (0/5, AMSL) or GLOBAL_RELATIVE_ALT (3/6, above home)", frame_name(*frame).unwrap_or("unknown"))]
pub struct UnsupportedFrame {
    pub frame: u8,
}

/// The reference of `frame`'s altitudes, or why it has none this vehicle can use.
pub fn altitude_reference(f: u8) -> Result<AltitudeReference, UnsupportedFrame> {
    match f {
        frame::GLOBAL | frame::GLOBAL_INT => Ok(AltitudeReference::MeanSeaLevel),
        frame::GLOBAL_RELATIVE_ALT | frame::GLOBAL_RELATIVE_ALT_INT => Ok(AltitudeReference::Home),
        frame => Err(UnsupportedFrame { frame }),
    }
}

/// `value_m` in `frame` as m AMSL, with home at `home_altitude_m` (m AMSL). The value is not
/// range-checked here (the caller checks the result against the vehicle's limits).
pub fn to_amsl_m(value_m: f64, frame: u8, home_altitude_m: f64) -> Result<f64, UnsupportedFrame> {
    Ok(match altitude_reference(frame)? {
        AltitudeReference::MeanSeaLevel => value_m,
        AltitudeReference::Home => home_altitude_m + value_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const HOME_M: f64 = 10.0;

    #[test]
    fn global_frames_are_amsl() {
        for f in [0, 5] {
            assert_eq!(to_amsl_m(20_000.0, f, HOME_M), Ok(20_000.0), "frame {f}");
        }
    }

    #[test]
    fn relative_frames_add_home() {
        for f in [3, 6] {
            assert_eq!(to_amsl_m(100.0, f, HOME_M), Ok(110.0), "frame {f}");
        }
    }

    #[test]
    fn terrain_frames_are_refused_both_of_them() {
        // Before: commands read 11 as relative to home and 10 as AMSL.
        for f in [10, 11] {
            assert_eq!(
                to_amsl_m(100.0, f, HOME_M),
                Err(UnsupportedFrame { frame: f })
            );
        }
    }

    #[test]
    fn local_body_and_mission_frames_are_refused() {
        // Before: LOCAL_NED's down-positive z was read as an AMSL altitude.
        for f in [1, 2, 4, 7, 8, 9, 12, 20, 21, 99] {
            assert!(to_amsl_m(100.0, f, HOME_M).is_err(), "frame {f}");
        }
    }

    #[test]
    fn the_error_names_the_frame_and_the_usable_ones() {
        let e = to_amsl_m(1.0, 11, HOME_M).unwrap_err().to_string();
        assert!(
            e.contains("11 (GLOBAL_TERRAIN_ALT_INT)") && e.contains("GLOBAL_RELATIVE_ALT"),
            "{e}"
        );
    }
}
