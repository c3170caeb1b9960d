//! The parameter protocol (<https://mavlink.io/en/services/parameter.html>): `PARAM_REQUEST_LIST`,
//! `PARAM_REQUEST_READ` and `PARAM_SET` handled purely on the [`ParamStore`] ([`handle`]), the
//! `PARAM_VALUE` built from it ([`param_value`]), and the parameter file written through
//! [`crate::storage::params::save`] ([`save`]).
//!
//! - `PARAM_REQUEST_LIST`: every parameter to the requester, in index order, with
//!   `param_count` and `param_index` (QGroundControl checks both).
//! - `PARAM_REQUEST_READ`: by index when `param_index` >= 0, else by name; an unknown one is
//!   not answered (the client times out, as the protocol says).
//! - `PARAM_SET`: a value in range is taken, the core reconfigured, the file saved
//!   ([`Output::Changed`]) and the new value broadcast to every ground station; a refused one
//!   (unknown name, out of range) is said in a STATUSTEXT and the unchanged value echoed to
//!   the requester, so it sees the refusal.
//!
//! Requests addressed to another system or component are ignored (no answer), as PX4 does.
//!
//! All values are REAL32 on the wire (see `balloon_flight::params`). Known limitation: no
//! `PARAM_EXT_*`, no parameter cache hash (`_HASH_CHECK`).

use std::path::Path;

use super::codec::{Identity, name_of};
use super::dialect::{MavMessage, MavParamType, PARAM_VALUE_DATA};
use super::statustext::StatusSeverity;
use balloon_flight::params::{PARAMS, ParamStore};

/// The name of the takeoff-altitude parameter (PX4's).
pub const TAKEOFF_ALT: &str = "MIS_TAKEOFF_ALT";

/// What the caller must do, in order.
#[derive(Debug, Clone, PartialEq)]
// A handful per request and consumed at once (the same choice as the mission protocol's).
#[allow(clippy::large_enum_variant)]
pub enum Output {
    /// Send to the requester only.
    Reply(MavMessage),
    /// Send to every ground station.
    Broadcast(MavMessage),
    /// The store changed: reconfigure the core from it and [`save`] it.
    Changed,
    /// Tell the operator.
    Notice {
        severity: StatusSeverity,
        text: String,
    },
}

/// `PARAM_VALUE` for parameter `index`; `None` if there is no such parameter.
pub fn param_value(store: &ParamStore, index: usize) -> Option<MavMessage> {
    let (def, v) = store.get(index)?;
    Some(MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
        param_value: v as f32,
        param_count: PARAMS.len() as u16,
        param_index: index as u16,
        param_id: super::codec::char_array(def.name),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    }))
}

/// Handles a parameter message for the vehicle `us`; `None` if `m` is not one. A request
/// addressed to another system or component ([`Identity::is_addressed_by`]) is ignored:
/// nothing changes and nothing is answered (no outputs).
pub fn handle(m: &MavMessage, store: &mut ParamStore, us: Identity) -> Option<Vec<Output>> {
    let (target_system, target_component) = match m {
        MavMessage::PARAM_REQUEST_LIST(d) => (d.target_system, d.target_component),
        MavMessage::PARAM_REQUEST_READ(d) => (d.target_system, d.target_component),
        MavMessage::PARAM_SET(d) => (d.target_system, d.target_component),
        _ => return None,
    };
    if !us.is_addressed_by(target_system, target_component) {
        return Some(Vec::new());
    }
    Some(match m {
        MavMessage::PARAM_REQUEST_LIST(_) => (0..store.len())
            .filter_map(|i| param_value(store, i))
            .map(Output::Reply)
            .collect(),
        MavMessage::PARAM_REQUEST_READ(d) => {
            let index = if d.param_index >= 0 {
                Some(d.param_index as usize)
            } else {
                ParamStore::index_of(&name_of(&d.param_id))
            };
            index
                .and_then(|i| param_value(store, i))
                .map(Output::Reply)
                .into_iter()
                .collect()
        }
        MavMessage::PARAM_SET(d) => {
            let name = name_of(&d.param_id);
            match store.set(&name, f64::from(d.param_value)) {
                Ok(i) => std::iter::once(Output::Changed)
                    .chain(param_value(store, i).map(Output::Broadcast))
                    .collect(),
                Err(e) => std::iter::once(Output::Notice {
                    severity: StatusSeverity::Warning,
                    text: e.to_string(),
                })
                // Echo the unchanged value so the client sees it was refused.
                .chain(
                    ParamStore::index_of(&name)
                        .and_then(|i| param_value(store, i))
                        .map(Output::Reply),
                )
                .collect(),
            }
        }
        _ => return None,
    })
}

/// Writes the parameter file, if there is one; the notice to send if that failed.
pub fn save(store: &ParamStore, path: Option<&Path>) -> Option<(StatusSeverity, String)> {
    let path = path?;
    crate::storage::params::save(store, path)
        .err()
        .map(|e| (StatusSeverity::Error, format!("param save failed: {e}")))
}

/// `MIS_TAKEOFF_ALT`, m above home: the altitude of a `NAV_TAKEOFF` that gives none. NaN if the
/// table lacked it (it does not: a test says so), which the core refuses as out of range
/// rather than climbing to a made-up altitude.
pub fn takeoff_altitude_above_home_m(store: &ParamStore) -> f64 {
    ParamStore::index_of(TAKEOFF_ALT)
        .and_then(|i| store.get(i))
        .map_or(f64::NAN, |(_, v)| v)
}

#[cfg(test)]
mod tests {
    use super::super::codec::char_array;
    use super::super::dialect::{PARAM_REQUEST_LIST_DATA, PARAM_REQUEST_READ_DATA, PARAM_SET_DATA};
    use super::*;
    use balloon_flight::autopilot::Settings;
    use balloon_flight::vehicle::VehicleParams;

    const US: Identity = Identity::DEFAULT;

    fn store() -> ParamStore {
        let v = VehicleParams::from_description(
            &balloon_physics::vehicle::VehicleDescription::default(),
        );
        ParamStore::from_settings(&v, &Settings::default())
    }

    fn value(o: &Output) -> (String, f32, u16, u16) {
        let m = match o {
            Output::Reply(m) | Output::Broadcast(m) => m,
            other => panic!("{other:?}"),
        };
        match m {
            MavMessage::PARAM_VALUE(d) => (
                name_of(&d.param_id),
                d.param_value,
                d.param_index,
                d.param_count,
            ),
            other => panic!("{other:?}"),
        }
    }

    fn set(name: &str, v: f32) -> MavMessage {
        MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: v,
            target_system: 1,
            target_component: 1,
            param_id: char_array(name),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        })
    }

    fn read(name: &str, index: i16) -> MavMessage {
        MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: index,
            target_system: 1,
            target_component: 1,
            param_id: char_array(name),
        })
    }

    #[test]
    fn the_list_is_every_parameter_in_index_order() {
        let mut s = store();
        let out = handle(
            &MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA::default()),
            &mut s,
            US,
        )
        .unwrap();
        assert_eq!(out.len(), PARAMS.len());
        for (i, o) in out.iter().enumerate() {
            assert!(matches!(o, Output::Reply(_)));
            let (name, _, index, count) = value(o);
            assert_eq!(
                (name.as_str(), usize::from(index), usize::from(count)),
                (PARAMS[i].name, i, PARAMS.len())
            );
        }
    }

    #[test]
    fn read_by_name_by_index_and_unknown() {
        let mut s = store();
        let by_name = handle(&read("BLOW_MAX", -1), &mut s, US).unwrap();
        assert_eq!(value(&by_name[0]).0, "BLOW_MAX");
        let by_index = handle(&read("", 0), &mut s, US).unwrap();
        assert_eq!(value(&by_index[0]).0, PARAMS[0].name);
        assert!(handle(&read("NO_SUCH", -1), &mut s, US).unwrap().is_empty());
        assert!(handle(&read("", 999), &mut s, US).unwrap().is_empty());
    }

    #[test]
    fn a_good_set_changes_the_store_then_broadcasts_the_value() {
        let mut s = store();
        let out = handle(&set("BLOW_MAX", 0.5), &mut s, US).unwrap();
        assert_eq!(out[0], Output::Changed);
        assert!(matches!(out[1], Output::Broadcast(_)));
        assert_eq!(value(&out[1]).1, 0.5);
        assert_eq!(out.len(), 2);
    }

    #[test]
    fn an_out_of_range_set_is_said_and_the_old_value_echoed() {
        let mut s = store();
        let before = value(&handle(&read("BLOW_MAX", -1), &mut s, US).unwrap()[0]).1;
        let out = handle(&set("BLOW_MAX", 99.0), &mut s, US).unwrap();
        match &out[0] {
            Output::Notice { severity, text } => {
                assert_eq!(*severity, StatusSeverity::Warning);
                assert!(text.contains("out of range"), "{text}");
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(out[1], Output::Reply(_)));
        assert_eq!(value(&out[1]).1, before);
    }

    #[test]
    fn an_unknown_set_is_said_and_nothing_echoed() {
        let mut s = store();
        let out = handle(&set("NO_SUCH", 1.0), &mut s, US).unwrap();
        assert_eq!(out.len(), 1);
        assert!(matches!(&out[0], Output::Notice { text, .. } if text.contains("NO_SUCH")));
    }

    #[test]
    fn requests_for_another_system_or_component_are_ignored() {
        let mut s = store();
        let before = value(&handle(&read("BLOW_MAX", -1), &mut s, US).unwrap()[0]).1;
        let other = |m: MavMessage, sys: u8, comp: u8| match m {
            MavMessage::PARAM_SET(mut d) => {
                (d.target_system, d.target_component) = (sys, comp);
                MavMessage::PARAM_SET(d)
            }
            MavMessage::PARAM_REQUEST_READ(mut d) => {
                (d.target_system, d.target_component) = (sys, comp);
                MavMessage::PARAM_REQUEST_READ(d)
            }
            m => m,
        };
        for (sys, comp) in [(2, 1), (2, 0), (1, 2), (1, 190)] {
            let out = handle(&other(set("BLOW_MAX", 0.5), sys, comp), &mut s, US).unwrap();
            assert!(out.is_empty(), "set for {sys}/{comp}: {out:?}");
            let out = handle(&other(read("BLOW_MAX", -1), sys, comp), &mut s, US).unwrap();
            assert!(out.is_empty(), "read for {sys}/{comp}: {out:?}");
            let list = MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
                target_system: sys,
                target_component: comp,
            });
            assert!(handle(&list, &mut s, US).unwrap().is_empty());
        }
        let after = value(&handle(&read("BLOW_MAX", -1), &mut s, US).unwrap()[0]).1;
        assert_eq!(before, after);
        // Broadcast ids (pymavlink / MAVProxy before a heartbeat) are ours.
        let out = handle(&other(set("BLOW_MAX", 0.5), 0, 0), &mut s, US).unwrap();
        assert_eq!(out[0], Output::Changed);
    }

    #[test]
    fn other_messages_are_not_parameter_messages() {
        let hb = MavMessage::HEARTBEAT(Default::default());
        assert!(handle(&hb, &mut store(), US).is_none());
    }

    #[test]
    fn the_takeoff_altitude_comes_from_the_table() {
        let mut s = store();
        assert!(ParamStore::index_of(TAKEOFF_ALT).is_some());
        assert!(takeoff_altitude_above_home_m(&s).is_finite());
        s.set(TAKEOFF_ALT, 1234.0).unwrap();
        assert_eq!(takeoff_altitude_above_home_m(&s), 1234.0);
    }

    #[test]
    fn save_without_a_file_is_nothing_and_a_bad_path_is_an_error_notice() {
        let s = store();
        assert_eq!(save(&s, None), None);
        let dir = tempfile::tempdir().unwrap();
        let bad = dir.path().join("no/such/dir/params.txt");
        let (severity, text) = save(&s, Some(&bad)).unwrap();
        assert_eq!(severity, StatusSeverity::Error);
        assert!(text.starts_with("param save failed: "), "{text}");
    }
}
