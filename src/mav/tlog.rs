//! Telemetry logs (`.tlog`) as pymavlink, MAVProxy, MAVExplorer and QGroundControl read them.
//!
//! Owns the file format and nothing else. A tlog is a plain sequence of records, no file
//! header:
//!
//! ```text
//! u64 big-endian   microseconds since the Unix epoch
//! [u8]             one raw MAVLink frame, marker to checksum (and signature)
//! ```
//!
//! Checked against pymavlink's `mavutil.py`: the writer does
//! `struct.pack('>Q', usec) + msg.get_msgbuf()` with `usec = int(time.time() * 1.0e6) & ~3`,
//! and `mavlogfile.pre_message` reads `struct.unpack('>Q', f.read(8))` before each message and
//! takes `tusec & 0x3` as the link number. So the two low bits of the timestamp are not time:
//! [`timestamp_us`] clears them (link 0), as pymavlink does. There is no length field: a
//! reader finds the frame's end from its header, so only complete, valid frames belong in a
//! tlog (pymavlink skips `BAD_DATA` for the same reason).

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use super::codec::{STX_V1, STX_V2};

/// Why a tlog could not be opened or written.
#[derive(Debug, thiserror::Error)]
pub enum TlogError {
    /// The file could not be created.
    #[error("cannot create tlog {path}")]
    Create {
        /// The path given.
        path: PathBuf,
        /// The OS error.
        source: io::Error,
    },
    /// A record could not be written or flushed.
    #[error("cannot write tlog {path}")]
    Write {
        /// The file's path (empty for a writer over an arbitrary stream).
        path: PathBuf,
        /// The OS error.
        source: io::Error,
    },
}

/// Microseconds since the Unix epoch, with the two low bits (pymavlink's link number)
/// cleared. Times before the epoch give 0.
pub fn timestamp_us(time: SystemTime) -> u64 {
    let us = time
        .duration_since(UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
        .unwrap_or(0);
    us & !3
}

/// Appends records to a tlog.
#[derive(Debug)]
pub struct TlogWriter<W: Write> {
    out: W,
    path: PathBuf,
    records: u64,
}

impl TlogWriter<BufWriter<File>> {
    /// Creates (truncates) the file at `path`.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, TlogError> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(|source| TlogError::Create {
            path: path.clone(),
            source,
        })?;
        Ok(Self {
            out: BufWriter::new(file),
            path,
            records: 0,
        })
    }
}

impl<W: Write> TlogWriter<W> {
    /// A writer over any byte sink (tests write to a `Vec<u8>`).
    pub fn new(out: W) -> Self {
        Self {
            out,
            path: PathBuf::new(),
            records: 0,
        }
    }

    /// Writes one record: the timestamp of `time`, then `frame` (one complete frame).
    pub fn write_frame(&mut self, time: SystemTime, frame: &[u8]) -> Result<(), TlogError> {
        let stamp = timestamp_us(time).to_be_bytes();
        self.out
            .write_all(&stamp)
            .and_then(|()| self.out.write_all(frame))
            .map_err(|source| self.write_error(source))?;
        self.records += 1;
        Ok(())
    }

    /// Pushes buffered records to the OS.
    pub fn flush(&mut self) -> Result<(), TlogError> {
        self.out.flush().map_err(|source| self.write_error(source))
    }

    /// Records written so far.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Flushes and returns the sink.
    pub fn into_inner(mut self) -> Result<W, TlogError> {
        self.flush()?;
        Ok(self.out)
    }

    fn write_error(&self, source: io::Error) -> TlogError {
        TlogError::Write {
            path: self.path.clone(),
            source,
        }
    }
}

/// One record read back from a tlog.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TlogRecord<'a> {
    /// Microseconds since the Unix epoch (low two bits: link number).
    pub timestamp_us: u64,
    /// The raw frame.
    pub frame: &'a [u8],
}

/// Where a tlog stops making sense.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum TlogReadError {
    /// The record at `offset` ends early.
    #[error("tlog truncated at byte {offset}")]
    Truncated {
        /// Byte offset of the record.
        offset: usize,
    },
    /// The byte after the timestamp at `offset` is not a frame marker.
    #[error("no MAVLink frame marker after the timestamp at byte {offset}")]
    NoMarker {
        /// Byte offset of the record.
        offset: usize,
    },
}

/// Reads the records of a tlog held in memory. Stops at the first error (a tlog has no
/// resynchronisation point that does not involve guessing).
pub fn records(bytes: &[u8]) -> TlogRecords<'_> {
    TlogRecords {
        bytes,
        offset: 0,
        failed: false,
    }
}

/// Iterator returned by [`records`].
#[derive(Debug)]
pub struct TlogRecords<'a> {
    bytes: &'a [u8],
    offset: usize,
    failed: bool,
}

impl<'a> Iterator for TlogRecords<'a> {
    type Item = Result<TlogRecord<'a>, TlogReadError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed || self.offset >= self.bytes.len() {
            return None;
        }
        let offset = self.offset;
        let rest = &self.bytes[offset..];
        let result = frame_len(rest.get(8..).unwrap_or(&[]), offset).and_then(|len| {
            let end = 8 + len;
            if rest.len() < end {
                return Err(TlogReadError::Truncated { offset });
            }
            let mut stamp = [0u8; 8];
            stamp.copy_from_slice(&rest[..8]);
            Ok(TlogRecord {
                timestamp_us: u64::from_be_bytes(stamp),
                frame: &rest[8..end],
            })
        });
        match &result {
            Ok(r) => self.offset += 8 + r.frame.len(),
            Err(_) => self.failed = true,
        }
        Some(result)
    }
}

/// Length of the frame at the start of `frame` from its header.
fn frame_len(frame: &[u8], offset: usize) -> Result<usize, TlogReadError> {
    let (Some(&marker), Some(&len)) = (frame.first(), frame.get(1)) else {
        return Err(TlogReadError::Truncated { offset });
    };
    let len = usize::from(len);
    match marker {
        STX_V1 => Ok(6 + len + 2),
        STX_V2 => {
            let flags = *frame.get(2).ok_or(TlogReadError::Truncated { offset })?;
            Ok(10 + len + 2 + if flags & 0x01 != 0 { 13 } else { 0 })
        }
        _ => Err(TlogReadError::NoMarker { offset }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn timestamp_is_unix_microseconds_with_link_bits_cleared() {
        let t = UNIX_EPOCH + Duration::from_micros(1_700_000_000_123_457);
        assert_eq!(timestamp_us(t), 1_700_000_000_123_456);
        assert_eq!(timestamp_us(UNIX_EPOCH - Duration::from_secs(1)), 0);
    }

    #[test]
    fn record_is_big_endian_stamp_then_frame() {
        let t = UNIX_EPOCH + Duration::from_micros(0x0102_0304_0506_0708);
        let frame = [STX_V2, 1, 0, 0, 9, 1, 1, 0, 0, 0, 0x42, 0xAA, 0xBB];
        let mut w = TlogWriter::new(Vec::new());
        w.write_frame(t, &frame).unwrap();
        w.write_frame(t, &frame).unwrap();
        assert_eq!(w.records(), 2);
        let bytes = w.into_inner().unwrap();
        assert_eq!(&bytes[..8], &[1, 2, 3, 4, 5, 6, 7, 8]);
        assert_eq!(&bytes[8..21], &frame);
        let read: Vec<_> = records(&bytes).collect::<Result<_, _>>().unwrap();
        assert_eq!(read.len(), 2);
        assert_eq!(read[1].timestamp_us, 0x0102_0304_0506_0708);
        assert_eq!(read[1].frame, &frame);
    }

    #[test]
    fn reader_reports_truncation_and_garbage() {
        let mut bytes = vec![0u8; 8];
        bytes.extend([STX_V1, 5, 0]);
        assert_eq!(
            records(&bytes).collect::<Vec<_>>(),
            vec![Err(TlogReadError::Truncated { offset: 0 })]
        );
        let bytes = [0u8; 10];
        assert_eq!(
            records(&bytes).collect::<Vec<_>>(),
            vec![Err(TlogReadError::NoMarker { offset: 0 })]
        );
    }

    #[test]
    fn create_error_names_the_path() {
        let err = TlogWriter::create("/nonexistent-dir/x.tlog").unwrap_err();
        assert!(err.to_string().contains("/nonexistent-dir/x.tlog"), "{err}");
    }
}
