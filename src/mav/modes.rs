//! Flight modes on MAVLink: the PX4 custom-mode encoding ([`px4`]), the table of modes the
//! vehicle offers ([`MODES`]), the HEARTBEAT's base and custom mode, the standard-modes
//! service (`AVAILABLE_MODES`, `CURRENT_MODE`), and the decoding of the two mode commands
//! (`DO_SET_MODE`, `DO_SET_STANDARD_MODE`). Pure.
//!
//! Ground stations name a GENERIC autopilot's modes by the PX4 encoding (MAVSDK: "hold" is
//! AUTO/LOITER, "mission" AUTO/MISSION; MAVProxy through `tools/mavproxy/balloon_modes.py`,
//! which learns [`MODES`] from `AVAILABLE_MODES`; QGroundControl from `AVAILABLE_MODES`), so the
//! vehicle's three modes are sent that way:
//!
//! | flight mode | custom mode (PX4 main / sub) | standard mode | AVAILABLE_MODES index |
//! |---|---|---|---|
//! | MANUAL (the operator drives the blower) | MANUAL / 0 | NON_STANDARD | 1 |
//! | ALTHOLD | AUTO / LOITER | ALTITUDE_HOLD | 2 |
//! | MISSION | AUTO / MISSION | MISSION | 3 |
//!
//! `DO_SET_MODE` also takes PX4's ALTCTL main mode as ALTHOLD, and param2 either as a full
//! `custom_mode` (>= 65536) or as the main mode with the sub mode in param3. Known limitation:
//! no TAKEOFF or LAND mode (a takeoff is the `NAV_TAKEOFF` command; a balloon does not land
//! under control).

use super::dialect::{
    AVAILABLE_MODES_DATA, CURRENT_MODE_DATA, MavMessage, MavModeFlag, MavModeProperty,
    MavStandardMode,
};
use balloon_flight::autopilot::FlightMode;

/// PX4 custom-mode encoding (main mode bits 16-23, sub mode bits 24-31).
pub mod px4 {
    pub const MAIN_MANUAL: u8 = 1;
    pub const MAIN_ALTCTL: u8 = 2;
    pub const MAIN_AUTO: u8 = 4;
    pub const SUB_AUTO_TAKEOFF: u8 = 2;
    pub const SUB_AUTO_LOITER: u8 = 3;
    pub const SUB_AUTO_MISSION: u8 = 4;

    pub fn encode(main: u8, sub: u8) -> u32 {
        (u32::from(main) << 16) | (u32::from(sub) << 24)
    }

    pub fn decode(custom_mode: u32) -> (u8, u8) {
        (
            ((custom_mode >> 16) & 0xff) as u8,
            ((custom_mode >> 24) & 0xff) as u8,
        )
    }
}

/// One mode the vehicle offers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeEntry {
    pub mode: FlightMode,
    /// The MAVLink standard mode it is (NON_STANDARD if none).
    pub standard: MavStandardMode,
    pub properties: MavModeProperty,
    /// The name ground stations show.
    pub name: &'static str,
}

/// The modes the vehicle offers, in AVAILABLE_MODES order (index = position + 1).
pub const MODES: [ModeEntry; 3] = [
    ModeEntry {
        mode: FlightMode::Manual,
        standard: MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD,
        // The operator drives the blower.
        properties: MavModeProperty::MAV_MODE_PROPERTY_ADVANCED,
        name: "MANUAL",
    },
    ModeEntry {
        mode: FlightMode::AltitudeHold,
        standard: MavStandardMode::MAV_STANDARD_MODE_ALTITUDE_HOLD,
        properties: MavModeProperty::empty(),
        name: "ALTHOLD",
    },
    ModeEntry {
        mode: FlightMode::Mission,
        standard: MavStandardMode::MAV_STANDARD_MODE_MISSION,
        properties: MavModeProperty::MAV_MODE_PROPERTY_AUTO_MODE,
        name: "MISSION",
    },
];

/// The PX4 custom mode of `mode` (HEARTBEAT, CURRENT_MODE, AVAILABLE_MODES).
pub fn custom_mode(mode: FlightMode) -> u32 {
    match mode {
        FlightMode::Manual => px4::encode(px4::MAIN_MANUAL, 0),
        FlightMode::AltitudeHold => px4::encode(px4::MAIN_AUTO, px4::SUB_AUTO_LOITER),
        FlightMode::Mission => px4::encode(px4::MAIN_AUTO, px4::SUB_AUTO_MISSION),
    }
}

/// The standard mode of `mode` (NON_STANDARD if it is none).
pub fn standard_mode(mode: FlightMode) -> MavStandardMode {
    MODES
        .iter()
        .find(|e| e.mode == mode)
        .map_or(MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD, |e| {
            e.standard
        })
}

/// HEARTBEAT.base_mode (also HIL_ACTUATOR_CONTROLS.mode): custom modes always; SAFETY_ARMED
/// when armed (MAVSDK reads the armed state from it); HIL_ENABLED when the sensors come from a
/// simulator link.
pub fn base_mode(armed: bool, hil_enabled: bool) -> MavModeFlag {
    let mut m = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if armed {
        m |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    if hil_enabled {
        m |= MavModeFlag::MAV_MODE_FLAG_HIL_ENABLED;
    }
    m
}

/// `CURRENT_MODE` for the vehicle in `mode` (no mode change is ever pending, so the intended
/// mode is the current one).
pub fn current_mode(mode: FlightMode) -> MavMessage {
    MavMessage::CURRENT_MODE(CURRENT_MODE_DATA {
        standard_mode: standard_mode(mode),
        custom_mode: custom_mode(mode),
        intended_custom_mode: custom_mode(mode),
    })
}

/// `AVAILABLE_MODES` for `MODES[i]`; `None` past the table.
pub fn available_mode(i: usize) -> Option<MavMessage> {
    let e = MODES.get(i)?;
    Some(MavMessage::AVAILABLE_MODES(AVAILABLE_MODES_DATA {
        number_modes: MODES.len() as u8,
        mode_index: i as u8 + 1,
        standard_mode: e.standard,
        custom_mode: custom_mode(e.mode),
        properties: e.properties,
        mode_name: super::codec::char_array(e.name),
    }))
}

/// The table positions a `REQUEST_MESSAGE(AVAILABLE_MODES)` asks for: param2 0 = every mode,
/// else the 1-based index of one; `None` for an index that is not a mode's.
pub fn requested_modes(index_param: f32) -> Option<Vec<usize>> {
    if index_param == 0.0 {
        Some((0..MODES.len()).collect())
    } else if index_param >= 1.0 && index_param <= MODES.len() as f32 && index_param.fract() == 0.0
    {
        Some(vec![index_param as usize - 1])
    } else {
        None
    }
}

/// `DO_SET_MODE`: param2 either a full PX4 custom_mode (>= 65536) or the PX4 main mode with
/// param3 the sub mode (NaN: 0). `None`: not a mode of this vehicle.
pub fn from_do_set_mode(param2: f32, param3: f32) -> Option<FlightMode> {
    let (main, sub) = if param2 >= 65_536.0 {
        px4::decode(param2 as u32)
    } else {
        (
            param2 as u8,
            if param3.is_finite() { param3 as u8 } else { 0 },
        )
    };
    match (main, sub) {
        (px4::MAIN_MANUAL, _) => Some(FlightMode::Manual),
        (px4::MAIN_ALTCTL, _) => Some(FlightMode::AltitudeHold),
        (px4::MAIN_AUTO, px4::SUB_AUTO_LOITER) => Some(FlightMode::AltitudeHold),
        (px4::MAIN_AUTO, px4::SUB_AUTO_MISSION) => Some(FlightMode::Mission),
        _ => None,
    }
}

/// `DO_SET_STANDARD_MODE`: param1 a `MAV_STANDARD_MODE`. `None`: not one the vehicle has
/// (NON_STANDARD is never a match: it names no mode).
pub fn from_standard_mode(param1: f32) -> Option<FlightMode> {
    MODES
        .iter()
        .find(|e| {
            e.standard != MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD
                && e.standard as u32 as f32 == param1
        })
        .map(|e| e.mode)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn px4_encoding_round_trips_and_matches_mavsdk_numbers() {
        assert_eq!(px4::encode(px4::MAIN_MANUAL, 0), 65_536);
        assert_eq!(
            px4::encode(px4::MAIN_AUTO, px4::SUB_AUTO_LOITER),
            50_593_792
        );
        assert_eq!(
            px4::encode(px4::MAIN_AUTO, px4::SUB_AUTO_MISSION),
            67_371_008
        );
        for (main, sub) in [(1, 0), (4, 3), (4, 4), (255, 255)] {
            assert_eq!(px4::decode(px4::encode(main, sub)), (main, sub));
        }
    }

    #[test]
    fn every_mode_has_one_custom_mode_and_its_standard_mode() {
        for e in MODES {
            assert_eq!(standard_mode(e.mode), e.standard);
            assert_eq!(
                from_do_set_mode(custom_mode(e.mode) as f32, f32::NAN),
                Some(e.mode)
            );
        }
    }

    #[test]
    fn do_set_mode_takes_main_and_sub_or_the_full_custom_mode() {
        let auto = f32::from(px4::MAIN_AUTO);
        assert_eq!(
            from_do_set_mode(f32::from(px4::MAIN_MANUAL), 0.0),
            Some(FlightMode::Manual)
        );
        assert_eq!(
            from_do_set_mode(f32::from(px4::MAIN_ALTCTL), f32::NAN),
            Some(FlightMode::AltitudeHold)
        );
        assert_eq!(
            from_do_set_mode(auto, f32::from(px4::SUB_AUTO_LOITER)),
            Some(FlightMode::AltitudeHold)
        );
        assert_eq!(
            from_do_set_mode(auto, f32::from(px4::SUB_AUTO_MISSION)),
            Some(FlightMode::Mission)
        );
        // AUTO/TAKEOFF, AUTO without a sub mode and unknown main modes are not modes here.
        assert_eq!(
            from_do_set_mode(auto, f32::from(px4::SUB_AUTO_TAKEOFF)),
            None
        );
        assert_eq!(from_do_set_mode(auto, f32::NAN), None);
        assert_eq!(from_do_set_mode(9.0, 0.0), None);
    }

    #[test]
    fn standard_modes_decode_except_non_standard() {
        let althold = MavStandardMode::MAV_STANDARD_MODE_ALTITUDE_HOLD as u32 as f32;
        let mission = MavStandardMode::MAV_STANDARD_MODE_MISSION as u32 as f32;
        assert_eq!(from_standard_mode(althold), Some(FlightMode::AltitudeHold));
        assert_eq!(from_standard_mode(mission), Some(FlightMode::Mission));
        let non_standard = MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD as u32 as f32;
        assert_eq!(from_standard_mode(non_standard), None);
        let land = MavStandardMode::MAV_STANDARD_MODE_LAND as u32 as f32;
        assert_eq!(from_standard_mode(land), None);
    }

    #[test]
    fn base_mode_says_armed_and_hil() {
        let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        assert_eq!(base_mode(false, false), custom);
        assert_eq!(
            base_mode(true, true),
            custom
                | MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
                | MavModeFlag::MAV_MODE_FLAG_HIL_ENABLED
        );
    }

    #[test]
    fn requested_modes_all_one_or_none() {
        assert_eq!(requested_modes(0.0), Some(vec![0, 1, 2]));
        assert_eq!(requested_modes(2.0), Some(vec![1]));
        for bad in [4.0, -1.0, 1.5, f32::NAN] {
            assert_eq!(requested_modes(bad), None, "{bad}");
        }
    }

    #[test]
    fn available_modes_are_numbered_from_1_with_their_names() {
        let MavMessage::AVAILABLE_MODES(d) = available_mode(2).unwrap() else {
            panic!()
        };
        assert_eq!((d.number_modes, d.mode_index), (3, 3));
        assert_eq!(super::super::codec::name_of(&d.mode_name), "MISSION");
        assert_eq!(d.custom_mode, custom_mode(FlightMode::Mission));
        assert!(available_mode(3).is_none());
    }
}
