//! The onboard flight log in PX4's ULog format (`--ulog FILE`), which pyulog, PlotJuggler and
//! Flight Review read. Pure over a `Write`: the caller passes the flight time in.
//!
//! What is written (<https://docs.px4.io/main/en/dev_log/ulog_file_format.html>):
//! - The 16-byte header: magic `ULog`, version 1, the start time (µs of flight time).
//! - Definitions: `I` information `char[N] sys_name` = "balloon-autopilot" and
//!   `char[N] ver_sw` = the package version; `F` formats, one per topic; `P` parameters (the
//!   vehicle's parameter table as `float NAME`, their values at start).
//! - Data: `A` subscriptions, then `D` samples and `L` log strings (the vehicle's events, with
//!   their MAVLink severity as the ULog log level: both use the syslog numbers).
//!
//! One topic, `balloon_autopilot`: `uint64_t timestamp` (µs of **flight time**: the sensor
//! clock, the simulator's in lockstep, so a 22 000 s flight is 22 000 s of log whatever the
//! speed) then one `double` per column of the flight record
//! ([`balloon_flight::flight_record::AUTOPILOT_COLUMNS`], named `name_unit` as in the CSV), the
//! same values as the `--flight-log` CSV row, one sample per second of flight time.
//!
//! Known limitations: no `B` flag-bits message (optional in version 1; pyulog and PlotJuggler
//! read files without it); no PX4 topic names (`vehicle_global_position`, ...): Flight Review
//! opens the file and plots what it knows, the balloon's own topic is for pyulog and
//! PlotJuggler.

use std::io::{self, Write};

/// ULog magic and version (header bytes 0..8).
const MAGIC: [u8; 8] = [b'U', b'L', b'o', b'g', 0x01, 0x12, 0x35, 0x01];
/// The one topic's message id in `A` / `D` messages.
const TOPIC_ID: u16 = 0;
/// The topic name.
pub const TOPIC: &str = "balloon_autopilot";

/// A ULog file being written.
#[derive(Debug)]
pub struct ULogWriter<W: Write> {
    out: W,
    fields: usize,
    /// Last timestamp written, µs: ULog readers expect time to go forward.
    last_us: u64,
}

impl<W: Write> ULogWriter<W> {
    /// Writes the header and the definitions: `fields` are the topic's `double` field names
    /// after the timestamp, `params` the parameters at start, `start_us` the flight time.
    pub fn new(
        mut out: W,
        start_us: u64,
        fields: &[String],
        params: &[(String, f32)],
    ) -> io::Result<Self> {
        out.write_all(&MAGIC)?;
        out.write_all(&start_us.to_le_bytes())?;
        info(&mut out, "sys_name", "balloon-autopilot")?;
        info(&mut out, "ver_sw", env!("CARGO_PKG_VERSION"))?;
        let mut format = format!("{TOPIC}:uint64_t timestamp;");
        for f in fields {
            format.push_str(&format!("double {f};"));
        }
        message(&mut out, b'F', format.as_bytes())?;
        for (name, value) in params {
            let key = format!("float {name}");
            let mut payload = vec![u8::try_from(key.len()).unwrap_or(u8::MAX)];
            payload.extend_from_slice(key.as_bytes());
            payload.extend_from_slice(&value.to_le_bytes());
            message(&mut out, b'P', &payload)?;
        }
        // The subscription: multi_id 0, msg_id, name.
        let mut add = vec![0u8];
        add.extend_from_slice(&TOPIC_ID.to_le_bytes());
        add.extend_from_slice(TOPIC.as_bytes());
        message(&mut out, b'A', &add)?;
        Ok(Self {
            out,
            fields: fields.len(),
            last_us: start_us,
        })
    }

    /// One sample at `timestamp_us` (flight time; a timestamp behind the last one is written
    /// as the last one: ULog time never goes back). `values` must have one entry per field.
    pub fn sample(&mut self, timestamp_us: u64, values: &[f64]) -> io::Result<()> {
        if values.len() != self.fields {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("{} values for {} fields", values.len(), self.fields),
            ));
        }
        let t = timestamp_us.max(self.last_us);
        self.last_us = t;
        let mut payload = Vec::with_capacity(2 + 8 + 8 * values.len());
        payload.extend_from_slice(&TOPIC_ID.to_le_bytes());
        payload.extend_from_slice(&t.to_le_bytes());
        for v in values {
            payload.extend_from_slice(&v.to_le_bytes());
        }
        message(&mut self.out, b'D', &payload)
    }

    /// A logged string (`L`): `level` the syslog number (MAVLink's MAV_SEVERITY uses the same:
    /// 0 emergency .. 7 debug), at `timestamp_us` of flight time.
    pub fn log(&mut self, level: u8, timestamp_us: u64, text: &str) -> io::Result<()> {
        let t = timestamp_us.max(self.last_us);
        self.last_us = t;
        let mut payload = vec![b'0' + level.min(7)];
        payload.extend_from_slice(&t.to_le_bytes());
        payload.extend_from_slice(text.as_bytes());
        message(&mut self.out, b'L', &payload)
    }

    /// Flushes what was written to the file.
    pub fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

/// An `I` information message with a `char[N]` value.
fn info(out: &mut impl Write, key: &str, value: &str) -> io::Result<()> {
    let key = format!("char[{}] {key}", value.len());
    let mut payload = vec![u8::try_from(key.len()).unwrap_or(u8::MAX)];
    payload.extend_from_slice(key.as_bytes());
    payload.extend_from_slice(value.as_bytes());
    message(out, b'I', &payload)
}

/// One message: `msg_size` (payload bytes, u16), `msg_type`, payload. A payload longer than a
/// u16 is cut (no message written here comes near it).
fn message(out: &mut impl Write, kind: u8, payload: &[u8]) -> io::Result<()> {
    let payload = &payload[..payload.len().min(usize::from(u16::MAX))];
    out.write_all(&(payload.len() as u16).to_le_bytes())?;
    out.write_all(&[kind])?;
    out.write_all(payload)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Splits the bytes after the header into (type, payload) messages.
    fn messages(bytes: &[u8]) -> Vec<(u8, Vec<u8>)> {
        let mut out = Vec::new();
        let mut at = 16;
        while at + 3 <= bytes.len() {
            let n = usize::from(u16::from_le_bytes([bytes[at], bytes[at + 1]]));
            out.push((bytes[at + 2], bytes[at + 3..at + 3 + n].to_vec()));
            at += 3 + n;
        }
        assert_eq!(at, bytes.len(), "messages end at the end of the file");
        out
    }

    #[test]
    fn header_definitions_samples_and_strings_are_laid_out_as_ulog_says() {
        let fields = vec!["est_altitude_m".to_string(), "dp_pa".to_string()];
        let mut w = ULogWriter::new(
            Vec::new(),
            5_000_000,
            &fields,
            &[("MIS_ACCEPT".into(), 50.0)],
        )
        .unwrap();
        w.sample(6_000_000, &[1234.5, -3.0]).unwrap();
        w.log(4, 6_500_000, "Takeoff").unwrap();
        // Time never goes back in the file.
        w.sample(5_500_000, &[1.0, 2.0]).unwrap();
        assert!(w.sample(7_000_000, &[1.0]).is_err(), "one value per field");
        let buf = w.out;
        assert_eq!(&buf[..8], &MAGIC);
        assert_eq!(
            u64::from_le_bytes(buf[8..16].try_into().unwrap()),
            5_000_000
        );
        let m = messages(&buf);
        let kinds: Vec<u8> = m.iter().map(|(k, _)| *k).collect();
        assert_eq!(kinds, b"IIFPADLD".to_vec());
        assert_eq!(
            String::from_utf8(m[2].1.clone()).unwrap(),
            "balloon_autopilot:uint64_t timestamp;double est_altitude_m;double dp_pa;"
        );
        let d = &m[5].1;
        assert_eq!(u16::from_le_bytes([d[0], d[1]]), TOPIC_ID);
        assert_eq!(u64::from_le_bytes(d[2..10].try_into().unwrap()), 6_000_000);
        assert_eq!(f64::from_le_bytes(d[10..18].try_into().unwrap()), 1234.5);
        let l = &m[6].1;
        assert_eq!(l[0], b'4');
        assert_eq!(&l[9..], b"Takeoff");
        let late = &m[7].1;
        assert_eq!(
            u64::from_le_bytes(late[2..10].try_into().unwrap()),
            6_500_000
        );
    }
}
