//! Refused inbound frames told to the operator, rate-limited: a count per reason, at most one
//! STATUSTEXT line per reason per [`REPORT_PERIOD`] ("Refused 1234 frames (bad CRC) in the
//! last 10 s"). Pure: the caller passes the time and the links' cumulative counters
//! ([`super::LinkStats`]) and sends the lines it gets back.
//!
//! Why a limiter: a fuzzer, a misconfigured radio or a wrong baud rate can deliver thousands of
//! bad frames a second; one line per frame would bury every other notice on the ground
//! station and load the link it arrives on. The count keeps the information (how bad, which
//! kind) in one line.
//!
//! Rules, per reason:
//! 1. The first refusal after a quiet spell is reported at the next poll (the caller polls
//!    once a second), with the count since the previous poll.
//! 2. After a report, further refusals of that reason are counted, not reported, for
//!    [`REPORT_PERIOD`]; the next poll after it reports the whole count and its window.
//! 3. Messages of other dialects (`unknown_message`) are not reported: ground stations and
//!    companions send them in normal operation (they are silent in [`super::codec::classify`]
//!    too); they stay counted in the link statistics. Nor are datagrams from a foreign source
//!    on a `udpout` link (`foreign_source`): counted only.
//! 4. With signing on ([`super::signing`]), frames refused for no signature, a wrong one, a
//!    replayed timestamp or a full stream table are reported the same way, one line per
//!    reason ("Refused 12 frames (unsigned) in the last 10 s").

use std::time::{Duration, Instant};

use super::link::LinkStats;

/// At most one line per reason this often (wall clock).
pub const REPORT_PERIOD: Duration = Duration::from_secs(10);

/// How many reasons are reported.
pub const COUNT: usize = 9;

/// A reason a frame was refused that the operator is told about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    BadCrc,
    Malformed,
    Truncated,
    UnsupportedFlags,
    NoFrame,
    Unsigned,
    BadSignature,
    Replay,
    SigningStreamsFull,
}

impl Reason {
    /// Every reported reason, in the order lines are produced.
    pub const ALL: [Reason; COUNT] = [
        Reason::BadCrc,
        Reason::Malformed,
        Reason::Truncated,
        Reason::UnsupportedFlags,
        Reason::NoFrame,
        Reason::Unsigned,
        Reason::BadSignature,
        Reason::Replay,
        Reason::SigningStreamsFull,
    ];

    /// The words in the operator's line.
    pub fn label(self) -> &'static str {
        match self {
            Reason::BadCrc => "bad CRC",
            Reason::Malformed => "malformed payload",
            Reason::Truncated => "truncated",
            Reason::UnsupportedFlags => "unsupported flags",
            Reason::NoFrame => "no MAVLink frame",
            Reason::Unsigned => "unsigned",
            Reason::BadSignature => "bad signature",
            Reason::Replay => "replayed timestamp",
            Reason::SigningStreamsFull => "signing stream table full",
        }
    }

    /// This reason's cumulative counter in a link's statistics.
    pub fn count(self, stats: &LinkStats) -> u64 {
        match self {
            Reason::BadCrc => stats.bad_crc,
            Reason::Malformed => stats.malformed,
            Reason::Truncated => stats.truncated,
            Reason::UnsupportedFlags => stats.unsupported_flags,
            Reason::NoFrame => stats.no_frame,
            Reason::Unsigned => stats.unsigned,
            Reason::BadSignature => stats.bad_signature,
            Reason::Replay => stats.replay,
            Reason::SigningStreamsFull => stats.signing_streams_full,
        }
    }
}

/// Cumulative refusal counts per reason, in [`Reason::ALL`] order, summed over `links`.
pub fn totals<'a>(links: impl IntoIterator<Item = &'a LinkStats>) -> [u64; COUNT] {
    let mut t = [0u64; COUNT];
    for s in links {
        for (i, r) in Reason::ALL.iter().enumerate() {
            t[i] = t[i].saturating_add(r.count(s));
        }
    }
    t
}

#[derive(Debug, Clone, Copy)]
struct Slot {
    /// The cumulative count already reported (or known when counting began).
    reported_total: u64,
    /// Start of the window the next report covers.
    since: Instant,
    /// When this reason was last reported.
    last_report: Option<Instant>,
}

/// The limiter: what was reported, and when, per reason.
#[derive(Debug, Clone)]
pub struct RefusalReports {
    period: Duration,
    slots: [Slot; COUNT],
}

impl RefusalReports {
    /// Counting starts at `now` from zero totals.
    pub fn new(now: Instant, period: Duration) -> Self {
        Self {
            period,
            slots: [Slot {
                reported_total: 0,
                since: now,
                last_report: None,
            }; COUNT],
        }
    }

    /// The lines to send now, given the cumulative `totals` ([`totals`]; they never decrease).
    pub fn poll(&mut self, now: Instant, totals: [u64; COUNT]) -> Vec<String> {
        let mut lines = Vec::new();
        for (i, reason) in Reason::ALL.iter().enumerate() {
            let slot = &mut self.slots[i];
            let new = totals[i].saturating_sub(slot.reported_total);
            let held_back = slot
                .last_report
                .is_some_and(|t| now.saturating_duration_since(t) < self.period);
            if held_back {
                continue; // counted: the next report after the period says it
            }
            if new == 0 {
                slot.since = now; // quiet: the next window starts here
                continue;
            }
            let window_s = now.saturating_duration_since(slot.since).as_secs_f64();
            lines.push(format!(
                "Refused {new} frame{} ({}) in the last {} s",
                if new == 1 { "" } else { "s" },
                reason.label(),
                (window_s.round() as u64).max(1),
            ));
            slot.reported_total = totals[i];
            slot.since = now;
            slot.last_report = Some(now);
        }
        lines
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bad_crc(n: u64) -> [u64; COUNT] {
        let mut t = [0; COUNT];
        t[0] = n;
        t
    }

    fn totals_of(first: [u64; 5]) -> [u64; COUNT] {
        let mut t = [0; COUNT];
        t[..5].copy_from_slice(&first);
        t
    }

    fn s(t0: Instant, secs: f64) -> Instant {
        t0 + Duration::from_secs_f64(secs)
    }

    #[test]
    fn nothing_refused_nothing_said() {
        let t0 = Instant::now();
        let mut r = RefusalReports::new(t0, REPORT_PERIOD);
        for i in 1..30 {
            assert!(r.poll(s(t0, f64::from(i)), [0; COUNT]).is_empty());
        }
    }

    #[test]
    fn a_flood_is_one_line_per_period_with_its_count() {
        let t0 = Instant::now();
        let mut r = RefusalReports::new(t0, REPORT_PERIOD);
        // 1330 bad frames a second, polled once a second, for 25 s.
        let mut lines = Vec::new();
        for i in 1..=25u32 {
            lines.extend(r.poll(s(t0, f64::from(i)), bad_crc(1330 * u64::from(i))));
        }
        assert_eq!(
            lines,
            [
                "Refused 1330 frames (bad CRC) in the last 1 s",
                "Refused 13300 frames (bad CRC) in the last 10 s",
                "Refused 13300 frames (bad CRC) in the last 10 s",
            ]
        );
    }

    #[test]
    fn a_burst_is_reported_at_once_and_the_rest_after_the_period() {
        let t0 = Instant::now();
        let mut r = RefusalReports::new(t0, REPORT_PERIOD);
        assert_eq!(
            r.poll(s(t0, 1.0), bad_crc(1000)),
            ["Refused 1000 frames (bad CRC) in the last 1 s"]
        );
        // One more within the period: held back, then reported with its window.
        assert!(r.poll(s(t0, 2.0), bad_crc(1001)).is_empty());
        assert!(r.poll(s(t0, 10.9), bad_crc(1001)).is_empty());
        assert_eq!(
            r.poll(s(t0, 11.0), bad_crc(1001)),
            ["Refused 1 frame (bad CRC) in the last 10 s"]
        );
        // Quiet for a minute, then one: reported at once, its window the last poll interval.
        for i in 12..70 {
            assert!(r.poll(s(t0, f64::from(i)), bad_crc(1001)).is_empty());
        }
        assert_eq!(
            r.poll(s(t0, 70.0), bad_crc(1002)),
            ["Refused 1 frame (bad CRC) in the last 1 s"]
        );
    }

    #[test]
    fn each_reason_has_its_own_line_and_period() {
        let t0 = Instant::now();
        let mut r = RefusalReports::new(t0, REPORT_PERIOD);
        assert_eq!(
            r.poll(s(t0, 1.0), totals_of([3, 0, 0, 0, 0])),
            ["Refused 3 frames (bad CRC) in the last 1 s"]
        );
        // Another reason is not held back by the first one's report.
        assert_eq!(
            r.poll(s(t0, 2.0), totals_of([4, 2, 0, 0, 7])),
            [
                "Refused 2 frames (malformed payload) in the last 1 s",
                "Refused 7 frames (no MAVLink frame) in the last 1 s",
            ]
        );
    }

    #[test]
    fn totals_sum_the_links_and_leave_unknown_messages_out() {
        let a = LinkStats {
            bad_crc: 2,
            no_frame: 1,
            unknown_message: 50,
            ..LinkStats::default()
        };
        let b = LinkStats {
            bad_crc: 3,
            truncated: 4,
            malformed: 5,
            unsupported_flags: 6,
            ..LinkStats::default()
        };
        assert_eq!(totals([&a, &b]), totals_of([5, 5, 4, 6, 1]));
    }

    #[test]
    fn signing_refusals_are_reported_per_reason_and_foreign_sources_are_not() {
        let stats = LinkStats {
            unsigned: 12,
            bad_signature: 3,
            replay: 1,
            foreign_source: 99,
            ..LinkStats::default()
        };
        let t0 = Instant::now();
        let mut r = RefusalReports::new(t0, REPORT_PERIOD);
        assert_eq!(
            r.poll(s(t0, 1.0), totals([&stats])),
            [
                "Refused 12 frames (unsigned) in the last 1 s",
                "Refused 3 frames (bad signature) in the last 1 s",
                "Refused 1 frame (replayed timestamp) in the last 1 s",
            ]
        );
    }
}
