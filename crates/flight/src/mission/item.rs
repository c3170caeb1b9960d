//! The raw mission item, as it travels in MAVLink `MISSION_ITEM_INT`, and the MAVLink ids
//! (`MAV_CMD`, `MAV_FRAME`) this autopilot understands.
//!
//! Nothing here is checked: a [`MissionItem`] is whatever a ground station or a file said.
//! [`crate::mission::validate::validate`] turns a list of them into a typed, checked plan.
//!
//! Parameter meanings follow MAVLink `common.xml`:
//! - `NAV_WAYPOINT` 16: param1 hold time s, param2 acceptance radius, param3 pass radius,
//!   param4 yaw, x/y lat/lon, z altitude.
//! - `NAV_LOITER_UNLIM` 17: param3 radius, param4 yaw, x/y/z position.
//! - `NAV_LOITER_TIME` 19: param1 time s, param2 heading required, param3 radius,
//!   param4 exit xtrack, x/y/z position.
//! - `NAV_LAND` 21: param1 abort altitude, param2 land mode, param4 yaw, x/y position,
//!   z ground altitude.
//! - `NAV_TAKEOFF` 22: param1 pitch, param4 yaw, x/y position, z altitude.
//! - `NAV_DELAY` 93: param1 delay s (-1 enables the time-of-day fields), param2..4
//!   hour/minute/second UTC (-1 to ignore).
//! - `CONDITION_DELAY` 112: param1 delay s.
//! - `DO_JUMP` 177: param1 target sequence number, param2 repeat count (-1 repeats
//!   forever, the ArduPilot convention `AP_MISSION_JUMP_REPEAT_FOREVER`).
//! - `DO_CHANGE_ALTITUDE` 186: param1 altitude m, param2 `MAV_FRAME` of that altitude.

use serde::{Deserialize, Serialize};

/// One mission item in the wire form of MAVLink `MISSION_ITEM_INT`.
///
/// `x`/`y` are latitude/longitude in degrees * 1e7 for commands with a position
/// ([`has_location`]); for other commands they are the raw integer param5/param6.
/// `z` is param7, an altitude in metres for the navigation commands.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionItem {
    pub seq: u16,
    pub frame: u8,
    pub command: u16,
    pub current: bool,
    pub autocontinue: bool,
    pub param1: f32,
    pub param2: f32,
    pub param3: f32,
    pub param4: f32,
    pub x: i32,
    pub y: i32,
    pub z: f32,
}

/// `MAV_CMD` ids used by the mission code.
pub mod cmd {
    pub const NAV_WAYPOINT: u16 = 16;
    pub const NAV_LOITER_UNLIM: u16 = 17;
    /// Not supported (a balloon cannot fly turns); named so files that carry it round-trip
    /// their positions correctly.
    pub const NAV_LOITER_TURNS: u16 = 18;
    pub const NAV_LOITER_TIME: u16 = 19;
    pub const NAV_LAND: u16 = 21;
    pub const NAV_TAKEOFF: u16 = 22;
    pub const NAV_DELAY: u16 = 93;
    pub const CONDITION_DELAY: u16 = 112;
    pub const DO_JUMP: u16 = 177;
    pub const DO_CHANGE_ALTITUDE: u16 = 186;
}

/// `MAV_FRAME` ids used by the mission code.
pub mod frame {
    /// Altitude above mean sea level (WGS84 lat/lon).
    pub const GLOBAL: u8 = 0;
    /// Not a coordinate frame: marks items without a position (QGC writes it for DO items).
    pub const MISSION: u8 = 2;
    /// Altitude relative to home.
    pub const GLOBAL_RELATIVE_ALT: u8 = 3;
    /// Same as [`GLOBAL`]; the `_INT` name is a leftover of `MISSION_ITEM_INT`'s history.
    pub const GLOBAL_INT: u8 = 5;
    /// Same as [`GLOBAL_RELATIVE_ALT`].
    pub const GLOBAL_RELATIVE_ALT_INT: u8 = 6;
}

/// The MAVLink name of a command this module knows, without the `MAV_CMD_` prefix.
pub fn command_name(command: u16) -> Option<&'static str> {
    Some(match command {
        cmd::NAV_WAYPOINT => "NAV_WAYPOINT",
        cmd::NAV_LOITER_UNLIM => "NAV_LOITER_UNLIM",
        cmd::NAV_LOITER_TURNS => "NAV_LOITER_TURNS",
        cmd::NAV_LOITER_TIME => "NAV_LOITER_TIME",
        cmd::NAV_LAND => "NAV_LAND",
        cmd::NAV_TAKEOFF => "NAV_TAKEOFF",
        cmd::NAV_DELAY => "NAV_DELAY",
        cmd::CONDITION_DELAY => "CONDITION_DELAY",
        cmd::DO_JUMP => "DO_JUMP",
        cmd::DO_CHANGE_ALTITUDE => "DO_CHANGE_ALTITUDE",
        _ => return None,
    })
}

/// The MAVLink name of a frame, without the `MAV_FRAME_` prefix, for error messages.
pub fn frame_name(frame: u8) -> Option<&'static str> {
    Some(match frame {
        frame::GLOBAL => "GLOBAL",
        1 => "LOCAL_NED",
        frame::MISSION => "MISSION",
        frame::GLOBAL_RELATIVE_ALT => "GLOBAL_RELATIVE_ALT",
        4 => "LOCAL_ENU",
        frame::GLOBAL_INT => "GLOBAL_INT",
        frame::GLOBAL_RELATIVE_ALT_INT => "GLOBAL_RELATIVE_ALT_INT",
        7 => "LOCAL_OFFSET_NED",
        8 => "BODY_NED",
        9 => "BODY_OFFSET_NED",
        10 => "GLOBAL_TERRAIN_ALT",
        11 => "GLOBAL_TERRAIN_ALT_INT",
        12 => "BODY_FRD",
        20 => "LOCAL_FRD",
        21 => "LOCAL_FLU",
        _ => return None,
    })
}

/// Whether x/y of this command are a latitude/longitude (scaled by 1e7 on the wire,
/// degrees in files). Files keep x/y of every other command as raw numbers, as MAVProxy
/// does when it converts `MISSION_ITEM` to `MISSION_ITEM_INT`.
pub fn has_location(command: u16) -> bool {
    matches!(
        command,
        cmd::NAV_WAYPOINT
            | cmd::NAV_LOITER_UNLIM
            | cmd::NAV_LOITER_TURNS
            | cmd::NAV_LOITER_TIME
            | cmd::NAV_LAND
            | cmd::NAV_TAKEOFF
            // The geofence items (`crate::fence`): return point, vertices, circle centres.
            | 5000..=5004
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_match_common_xml() {
        assert_eq!(
            [
                cmd::NAV_WAYPOINT,
                cmd::NAV_LOITER_UNLIM,
                cmd::NAV_LOITER_TIME,
                cmd::NAV_LAND,
                cmd::NAV_TAKEOFF,
                cmd::NAV_DELAY,
                cmd::CONDITION_DELAY,
                cmd::DO_JUMP,
                cmd::DO_CHANGE_ALTITUDE
            ],
            [16, 17, 19, 21, 22, 93, 112, 177, 186]
        );
        assert_eq!(
            [
                frame::GLOBAL,
                frame::MISSION,
                frame::GLOBAL_RELATIVE_ALT,
                frame::GLOBAL_INT,
                frame::GLOBAL_RELATIVE_ALT_INT
            ],
            [0, 2, 3, 5, 6]
        );
    }

    #[test]
    fn serde_round_trip_rejects_unknown_fields() {
        let item = MissionItem {
            seq: 3,
            command: cmd::NAV_TAKEOFF,
            z: 20_000.0,
            ..Default::default()
        };
        let text = serde_json::to_string(&item).unwrap();
        assert_eq!(serde_json::from_str::<MissionItem>(&text).unwrap(), item);
        let typo = text.replace("\"seq\"", "\"sequence\"");
        assert!(serde_json::from_str::<MissionItem>(&typo).is_err());
    }
}
