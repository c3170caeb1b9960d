//! UTC instants: the launch time of the configuration and the simulated clock.
//!
//! A [`Utc`] is seconds since the Unix epoch (1970-01-01T00:00:00Z) as an `f64` (0.24 us
//! resolution in this century), written and read as RFC 3339 in UTC,
//! `YYYY-MM-DDTHH:MM:SS[.fraction]Z` (the only form accepted: an offset other than `Z` is
//! refused rather than guessed). Leap seconds are not counted (Unix time), as in GNSS-derived
//! UTC on MAVLink (`SYSTEM_TIME.time_unix_usec`).
//!
//! The calendar conversion is the proleptic Gregorian one (Howard Hinnant's
//! `days_from_civil` / `civil_from_days`), valid for years 1970..=9999 here.

use serde::{Deserialize, Serialize};

const SECONDS_PER_DAY: f64 = 86_400.0;
/// Julian date of the Unix epoch (1970-01-01T00:00:00Z).
pub const UNIX_EPOCH_JULIAN_DATE: f64 = 2_440_587.5;

/// A UTC instant, seconds since the Unix epoch (leap seconds not counted).
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Utc {
    unix_s: f64,
}

/// Why a UTC text was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "`{text}` is not a UTC time of the form YYYY-MM-DDTHH:MM:SS[.fff]Z (years 1970-9999): {reason}"
)]
pub struct UtcParseError {
    pub text: String,
    pub reason: &'static str,
}

/// Days since 1970-01-01 of a proleptic Gregorian date.
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// (year, month, day) of a day count since 1970-01-01.
fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (if m <= 2 { y + 1 } else { y }, m, d)
}

fn days_in_month(y: i64, m: i64) -> i64 {
    match m {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        _ if (y % 4 == 0 && y % 100 != 0) || y % 400 == 0 => 29,
        _ => 28,
    }
}

impl Utc {
    /// The instant `unix_s` seconds after the Unix epoch.
    pub const fn from_unix_s(unix_s: f64) -> Self {
        Self { unix_s }
    }

    /// Seconds since the Unix epoch.
    pub const fn unix_s(self) -> f64 {
        self.unix_s
    }

    /// Microseconds since the Unix epoch (rounded; 0 before the epoch), as
    /// `SYSTEM_TIME.time_unix_usec` carries it.
    pub fn unix_us(self) -> u64 {
        (self.unix_s * 1e6).round().max(0.0) as u64
    }

    /// This instant plus `seconds`.
    pub fn plus_s(self, seconds: f64) -> Self {
        Self {
            unix_s: self.unix_s + seconds,
        }
    }

    /// Julian date (UT).
    pub fn julian_date(self) -> f64 {
        self.unix_s / SECONDS_PER_DAY + UNIX_EPOCH_JULIAN_DATE
    }

    /// Calendar date and time: (year, month, day, hour, minute, second with fraction).
    pub fn civil(self) -> (i64, i64, i64, i64, i64, f64) {
        let days = (self.unix_s / SECONDS_PER_DAY).floor();
        let secs = self.unix_s - days * SECONDS_PER_DAY;
        let (y, m, d) = civil_from_days(days as i64);
        let hour = (secs / 3600.0).floor();
        let minute = ((secs - hour * 3600.0) / 60.0).floor();
        let second = secs - hour * 3600.0 - minute * 60.0;
        (y, m, d, hour as i64, minute as i64, second)
    }

    /// Year with its fraction (for Delta T estimates).
    pub fn decimal_year(self) -> f64 {
        let (y, ..) = self.civil();
        let start = days_from_civil(y, 1, 1) as f64 * SECONDS_PER_DAY;
        let end = days_from_civil(y + 1, 1, 1) as f64 * SECONDS_PER_DAY;
        y as f64 + (self.unix_s - start) / (end - start)
    }

    /// Day of the year, 1 on January 1st.
    pub fn day_of_year(self) -> u32 {
        let (y, ..) = self.civil();
        let start = days_from_civil(y, 1, 1) as f64 * SECONDS_PER_DAY;
        ((self.unix_s - start) / SECONDS_PER_DAY).floor() as u32 + 1
    }

    /// Midnight UTC that starts this instant's day.
    pub fn start_of_day(self) -> Self {
        Self {
            unix_s: (self.unix_s / SECONDS_PER_DAY).floor() * SECONDS_PER_DAY,
        }
    }

    /// Parses `YYYY-MM-DDTHH:MM:SS[.fraction]Z` (also with a lower-case `t`/`z` or a space
    /// for the `T`).
    pub fn parse(text: &str) -> Result<Self, UtcParseError> {
        let err = |reason| UtcParseError {
            text: text.to_string(),
            reason,
        };
        let b = text.as_bytes();
        if b.len() < 20 {
            return Err(err("too short"));
        }
        if !matches!(b[b.len() - 1], b'Z' | b'z') {
            return Err(err("must end in Z (UTC)"));
        }
        let sep_ok = b[4] == b'-'
            && b[7] == b'-'
            && matches!(b[10], b'T' | b't' | b' ')
            && b[13] == b':'
            && b[16] == b':';
        if !sep_ok {
            return Err(err("separators must be YYYY-MM-DDTHH:MM:SS"));
        }
        let num = |range: std::ops::Range<usize>| -> Result<i64, UtcParseError> {
            let s = &text[range];
            if s.bytes().all(|c| c.is_ascii_digit()) {
                s.parse::<i64>().map_err(|_| err("not a number"))
            } else {
                Err(err("date and time fields must be digits"))
            }
        };
        let (y, mo, d) = (num(0..4)?, num(5..7)?, num(8..10)?);
        let (h, mi) = (num(11..13)?, num(14..16)?);
        let sec_text = &text[17..text.len() - 1];
        let (whole, frac) = match sec_text.split_once('.') {
            Some((w, f)) => (w, Some(f)),
            None => (sec_text, None),
        };
        if whole.len() != 2 || !whole.bytes().all(|c| c.is_ascii_digit()) {
            return Err(err("seconds must be two digits"));
        }
        if frac.is_some_and(|f| f.is_empty() || !f.bytes().all(|c| c.is_ascii_digit())) {
            return Err(err("the fraction of a second must be digits"));
        }
        let s: f64 = sec_text
            .parse()
            .map_err(|_| err("seconds must be a number"))?;
        if !(1970..=9999).contains(&y) {
            return Err(err("year out of range"));
        }
        if !(1..=12).contains(&mo) {
            return Err(err("month out of range"));
        }
        if d < 1 || d > days_in_month(y, mo) {
            return Err(err("day out of range for the month"));
        }
        if h > 23 || mi > 59 || s >= 60.0 {
            return Err(err("time of day out of range"));
        }
        let days = days_from_civil(y, mo, d) as f64;
        Ok(Self {
            unix_s: days * SECONDS_PER_DAY + (h * 3600 + mi * 60) as f64 + s,
        })
    }
}

impl std::fmt::Display for Utc {
    /// RFC 3339 with milliseconds when the instant has a fraction of a second.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Round to the millisecond first so that 59.9996 s never prints as "60".
        let ms = (self.unix_s * 1000.0).round() / 1000.0;
        let (y, mo, d, h, mi, s) = Utc::from_unix_s(ms).civil();
        let whole = s.floor();
        let frac_ms = ((s - whole) * 1000.0).round() as i64;
        if frac_ms == 0 {
            write!(
                f,
                "{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{:02}Z",
                whole as i64
            )
        } else {
            write!(
                f,
                "{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{:02}.{frac_ms:03}Z",
                whole as i64
            )
        }
    }
}

impl TryFrom<String> for Utc {
    type Error = UtcParseError;
    fn try_from(text: String) -> Result<Self, Self::Error> {
        Utc::parse(&text)
    }
}

impl From<Utc> for String {
    fn from(t: Utc) -> String {
        t.to_string()
    }
}

impl std::str::FromStr for Utc {
    type Err = UtcParseError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Utc::parse(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_instants_parse_to_their_unix_time() {
        assert_eq!(Utc::parse("1970-01-01T00:00:00Z").unwrap().unix_s(), 0.0);
        // 2000-01-01T12:00:00Z is J2000.0, JD 2451545.0.
        let j2000 = Utc::parse("2000-01-01T12:00:00Z").unwrap();
        assert_eq!(j2000.unix_s(), 946_728_000.0);
        assert_eq!(j2000.julian_date(), 2_451_545.0);
        assert_eq!(
            Utc::parse("2026-06-21T12:00:00.5Z").unwrap().unix_s(),
            1_782_043_200.5
        );
        // A leap day.
        assert_eq!(
            Utc::parse("2024-02-29T00:00:00Z").unwrap().unix_s(),
            1_709_164_800.0
        );
    }

    #[test]
    fn display_round_trips() {
        for text in [
            "2026-06-21T00:00:00Z",
            "2003-10-17T19:30:30Z",
            "2026-12-31T23:59:59.250Z",
            "2024-02-29T06:07:08Z",
        ] {
            let t = Utc::parse(text).unwrap();
            assert_eq!(t.to_string(), text);
            assert_eq!(Utc::parse(&t.to_string()).unwrap(), t);
        }
    }

    #[test]
    fn bad_texts_are_refused_with_a_reason() {
        for (text, reason) in [
            ("2026-06-21T00:00:00", "too short"),
            ("2026-06-21T00:00:00+01:00", "must end in Z"),
            ("2026-13-01T00:00:00Z", "month"),
            ("2026-02-29T00:00:00Z", "day out of range"),
            ("2026-06-21T24:00:00Z", "time of day"),
            ("2026-06-21T12:60:00Z", "time of day"),
            ("1969-12-31T23:59:59Z", "year"),
            ("2026/06/21T00:00:00Z", "separators"),
            ("2026-06-21T00:00:0xZ", "seconds"),
            ("2026-06-21T00:00:00.Z", "fraction"),
            ("2026-06-2aT00:00:00Z", "digits"),
        ] {
            let e = Utc::parse(text).unwrap_err();
            assert!(e.to_string().contains(reason), "{text}: {e}");
        }
    }

    #[test]
    fn calendar_helpers() {
        let t = Utc::parse("2026-03-01T06:00:00Z").unwrap();
        assert_eq!(t.day_of_year(), 60);
        assert_eq!(t.start_of_day().to_string(), "2026-03-01T00:00:00Z");
        assert!((t.decimal_year() - (2026.0 + (59.25 / 365.0))).abs() < 1e-12);
        assert_eq!(t.plus_s(3600.0).to_string(), "2026-03-01T07:00:00Z");
        assert_eq!(t.unix_us(), 1_772_344_800_000_000);
    }
}
