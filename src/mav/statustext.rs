//! Operator messages: the one severity scale of the vehicle ([`StatusSeverity`], MAVLink's
//! `MAV_SEVERITY`) and `STATUSTEXT` building ([`StatusTexts`]). Pure.
//!
//! Every notice the vehicle sends is built here: command refusals ([`super::commands`]),
//! parameter errors ([`super::params`]), the mission protocol's notices, the flight core's
//! events and startup notices ([`super::server::Vehicle::notice`]).
//!
//! A text longer than [`CHUNK_CHARS`] is split into chunks that share a non-zero `id`, with
//! `chunk_seq` counting from 0 (MAVLink 2's long STATUSTEXT); a short text goes in one message
//! with id 0. An empty text sends nothing.
//!
//! Not to be confused with [`super::codec::Severity`], which sorts receive errors for a link
//! (silent / transient / fatal).

use super::dialect::{MavMessage, MavSeverity, STATUSTEXT_DATA};

/// Characters per STATUSTEXT: the size of its `text` field.
pub const CHUNK_CHARS: usize = 50;

/// The one severity scale of the vehicle: the flight core's (its events and the vehicle's own
/// notices share it), under the name the MAVLink layer has always used.
pub use balloon_flight::autopilot::Severity as StatusSeverity;

/// `MAV_SEVERITY` of a severity (the boundary's one conversion).
pub fn mav_severity(s: StatusSeverity) -> MavSeverity {
    match s {
        StatusSeverity::Emergency => MavSeverity::MAV_SEVERITY_EMERGENCY,
        StatusSeverity::Alert => MavSeverity::MAV_SEVERITY_ALERT,
        StatusSeverity::Critical => MavSeverity::MAV_SEVERITY_CRITICAL,
        StatusSeverity::Error => MavSeverity::MAV_SEVERITY_ERROR,
        StatusSeverity::Warning => MavSeverity::MAV_SEVERITY_WARNING,
        StatusSeverity::Notice => MavSeverity::MAV_SEVERITY_NOTICE,
        StatusSeverity::Info => MavSeverity::MAV_SEVERITY_INFO,
    }
}

/// Builds STATUSTEXT messages and keeps the id of the last chunked one.
#[derive(Debug, Default, Clone)]
pub struct StatusTexts {
    last_id: u16,
}

impl StatusTexts {
    /// The messages carrying `text`: one, or chunks of [`CHUNK_CHARS`] sharing a fresh id
    /// (never 0, which means "not chunked").
    pub fn messages(&mut self, severity: StatusSeverity, text: &str) -> Vec<MavMessage> {
        let chars: Vec<char> = text.chars().collect();
        let chunks: Vec<String> = chars
            .chunks(CHUNK_CHARS)
            .map(|c| c.iter().collect())
            .collect();
        let id = if chunks.len() > 1 {
            self.last_id = self.last_id.wrapping_add(1).max(1);
            self.last_id
        } else {
            0
        };
        chunks
            .iter()
            .enumerate()
            .map(|(i, chunk)| {
                MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                    severity: mav_severity(severity),
                    text: super::codec::char_array(chunk),
                    id,
                    chunk_seq: i as u8,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parts(m: &MavMessage) -> (MavSeverity, String, u16, u8) {
        match m {
            MavMessage::STATUSTEXT(d) => (
                d.severity,
                super::super::codec::name_of(&d.text),
                d.id,
                d.chunk_seq,
            ),
            other => panic!("not a STATUSTEXT: {other:?}"),
        }
    }

    #[test]
    fn severities_map_to_the_mav_scale_in_order() {
        let all = [
            (
                StatusSeverity::Emergency,
                MavSeverity::MAV_SEVERITY_EMERGENCY,
            ),
            (StatusSeverity::Alert, MavSeverity::MAV_SEVERITY_ALERT),
            (StatusSeverity::Critical, MavSeverity::MAV_SEVERITY_CRITICAL),
            (StatusSeverity::Error, MavSeverity::MAV_SEVERITY_ERROR),
            (StatusSeverity::Warning, MavSeverity::MAV_SEVERITY_WARNING),
            (StatusSeverity::Notice, MavSeverity::MAV_SEVERITY_NOTICE),
            (StatusSeverity::Info, MavSeverity::MAV_SEVERITY_INFO),
        ];
        for (s, mav) in all {
            assert_eq!(mav_severity(s), mav);
        }
        // Most severe first on both scales.
        assert!(
            all.windows(2)
                .all(|w| w[0].0 < w[1].0 && (w[0].1 as u32) < (w[1].1 as u32))
        );
    }

    #[test]
    fn a_short_text_is_one_message_with_id_0() {
        let mut t = StatusTexts::default();
        let msgs = t.messages(StatusSeverity::Warning, "hello");
        assert_eq!(msgs.len(), 1);
        assert_eq!(
            parts(&msgs[0]),
            (MavSeverity::MAV_SEVERITY_WARNING, "hello".into(), 0, 0)
        );
    }

    #[test]
    fn a_long_text_is_chunked_with_a_fresh_nonzero_id() {
        let mut t = StatusTexts::default();
        let long: String = "x".repeat(CHUNK_CHARS) + "yz";
        let first = t.messages(StatusSeverity::Info, &long);
        assert_eq!(first.len(), 2);
        let (_, a, id_a, seq_a) = parts(&first[0]);
        let (_, b, id_b, seq_b) = parts(&first[1]);
        assert_eq!(
            (a.len(), b.as_str(), seq_a, seq_b),
            (CHUNK_CHARS, "yz", 0, 1)
        );
        assert!(id_a != 0 && id_a == id_b);
        let second = t.messages(StatusSeverity::Info, &long);
        assert_eq!(parts(&second[0]).2, id_a + 1);
    }

    #[test]
    fn the_chunk_id_skips_0_when_it_wraps() {
        let mut t = StatusTexts { last_id: u16::MAX };
        let msgs = t.messages(StatusSeverity::Info, &"x".repeat(CHUNK_CHARS + 1));
        assert_eq!(parts(&msgs[0]).2, 1);
    }

    #[test]
    fn an_empty_text_sends_nothing() {
        assert!(
            StatusTexts::default()
                .messages(StatusSeverity::Info, "")
                .is_empty()
        );
    }
}
