//! The vehicle's mission on disk, so that it survives an autopilot restart: the items exactly
//! as the vehicle holds them (MAVLink numbering, no home row) and the current item.
//!
//! Format (text, one record per line, `#` comments and blank lines ignored):
//!
//! ```text
//! balloon-autopilot mission store 1
//! count 1
//! current 0
//! # seq frame command current autocontinue param1 param2 param3 param4 x y z
//! item 0 0 22 0 1 0 0 0 0 0 0 20000
//! ```
//!
//! Why not a `.plan` or `QGC WPL 110` file: both put home in row 0 and WPL stores x/y in
//! degrees, so a round trip through them is not exact; JSON has no NaN, and MAVLink uses NaN
//! for "unset" parameters. Rust's float formatting is the shortest text that parses back to
//! the same value (`NaN`, `inf` included), so this format round-trips every item bit for bit
//! (NaN payloads aside). The `count` line makes a file cut short at a line boundary an error
//! instead of a shorter mission.
//!
//! The geofence is kept the same way, in a store of the same format next to the mission's
//! ([`fence_path`]: the mission store's path with `.fence` appended; `current` is 0): one
//! format, one reader, one atomic writer for both lists.
//!
//! [`save`] is atomic ([`super::write_atomic`]): the text goes to a temporary file in the same
//! directory, is flushed to the disk, and is renamed over the store, so a crash or power loss leaves the old store or
//! the new one, never half of one. [`load`] never panics: a missing store is `Ok(None)`, a
//! damaged one is an error naming the file, the line and the reason; the caller reports it and
//! starts without a mission.

use std::path::{Path, PathBuf};

use thiserror::Error;

use balloon_flight::mission::MissionItem;

/// First line of a store file (format version 1).
pub const HEADER: &str = "balloon-autopilot mission store 1";

/// What the store holds.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StoredMission {
    pub items: Vec<MissionItem>,
    /// The item the mission continues at (`MISSION_CURRENT.seq`).
    pub current: u16,
}

/// Why a store could not be read or written.
#[derive(Debug, Error)]
pub enum StoreError {
    #[error("cannot read mission store {}: {source}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write mission store {}: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("mission store {} is damaged: line {line}: {reason}", path.display())]
    Corrupt {
        path: PathBuf,
        line: usize,
        reason: String,
    },
}

/// Where the geofence store of the mission store at `mission_store` is: `PATH.fence`.
pub fn fence_path(mission_store: &Path) -> PathBuf {
    let mut p = mission_store.as_os_str().to_owned();
    p.push(".fence");
    PathBuf::from(p)
}

/// The store's text for `mission`.
pub fn to_text(mission: &StoredMission) -> String {
    let mut out = format!(
        "{HEADER}\ncount {}\ncurrent {}\n# seq frame command current autocontinue param1 param2 \
         param3 param4 x y z\n",
        mission.items.len(),
        mission.current
    );
    for i in &mission.items {
        out.push_str(&format!(
            "item {} {} {} {} {} {} {} {} {} {} {} {}\n",
            i.seq,
            i.frame,
            i.command,
            u8::from(i.current),
            u8::from(i.autocontinue),
            i.param1,
            i.param2,
            i.param3,
            i.param4,
            i.x,
            i.y,
            i.z
        ));
    }
    out
}

/// Parses store text; `Err((line, reason))` with a 1-based line number.
pub fn parse(text: &str) -> Result<StoredMission, (usize, String)> {
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    match lines.next() {
        Some((_, l)) if l == HEADER => {}
        Some((n, l)) => return Err((n, format!("header {l:?}, expected {HEADER:?}"))),
        None => return Err((1, "empty file".into())),
    }
    let mut mission = StoredMission::default();
    let (mut count, mut current) = (None, None);
    let mut last_line = 1;
    for (n, line) in lines {
        last_line = n;
        record(line, &mut mission, &mut count, &mut current).map_err(|reason| (n, reason))?;
    }
    let end = |reason: String| (last_line, reason);
    let count = count.ok_or_else(|| end("no `count` line".into()))?;
    mission.current = current.ok_or_else(|| end("no `current` line".into()))?;
    let n = mission.items.len();
    if n != count {
        return Err(end(format!(
            "{n} items, but `count` says {count}: the file is cut short"
        )));
    }
    if usize::from(mission.current) >= n.max(1) {
        return Err(end(format!(
            "current item {} beyond the {n} items",
            mission.current
        )));
    }
    Ok(mission)
}

/// One record line into `mission` / `current`.
fn record(
    line: &str,
    mission: &mut StoredMission,
    count: &mut Option<usize>,
    current: &mut Option<u16>,
) -> Result<(), String> {
    let fields: Vec<&str> = line.split_whitespace().collect();
    match fields.as_slice() {
        ["count", n] => {
            if count.is_some() {
                return Err("a second `count` line".into());
            }
            *count = Some(number(n, "count")?);
        }
        ["current", seq] => {
            if current.is_some() {
                return Err("a second `current` line".into());
            }
            *current = Some(number(seq, "current")?);
        }
        ["item", rest @ ..] if rest.len() == 12 => {
            let item = MissionItem {
                seq: number(rest[0], "seq")?,
                frame: number(rest[1], "frame")?,
                command: number(rest[2], "command")?,
                current: flag(rest[3], "current")?,
                autocontinue: flag(rest[4], "autocontinue")?,
                param1: number(rest[5], "param1")?,
                param2: number(rest[6], "param2")?,
                param3: number(rest[7], "param3")?,
                param4: number(rest[8], "param4")?,
                x: number(rest[9], "x")?,
                y: number(rest[10], "y")?,
                z: number(rest[11], "z")?,
            };
            if usize::from(item.seq) != mission.items.len() {
                return Err(format!(
                    "item seq {}, expected {}",
                    item.seq,
                    mission.items.len()
                ));
            }
            mission.items.push(item);
        }
        ["item", rest @ ..] => return Err(format!("{} item fields, expected 12", rest.len())),
        _ => return Err(format!("unknown record {line:?}")),
    }
    Ok(())
}

fn number<T: std::str::FromStr>(text: &str, name: &str) -> Result<T, String> {
    text.parse()
        .map_err(|_| format!("{name} {text:?} is not a valid number here"))
}

fn flag(text: &str, name: &str) -> Result<bool, String> {
    match text {
        "0" => Ok(false),
        "1" => Ok(true),
        _ => Err(format!("{name} {text:?} is not 0 or 1")),
    }
}

/// Reads the store at `path`: `Ok(None)` if there is none.
pub fn load(path: &Path) -> Result<Option<StoredMission>, StoreError> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => {
            return Err(StoreError::Read {
                path: path.to_owned(),
                source,
            });
        }
    };
    parse(&text)
        .map(Some)
        .map_err(|(line, reason)| StoreError::Corrupt {
            path: path.to_owned(),
            line,
            reason,
        })
}

/// Writes `mission` to `path` atomically ([`super::write_atomic`]: temporary file, fsync,
/// rename, directory fsync).
pub fn save(path: &Path, mission: &StoredMission) -> Result<(), StoreError> {
    super::write_atomic(path, to_text(mission).as_bytes()).map_err(|source| StoreError::Write {
        path: path.to_owned(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use balloon_flight::mission::item::{cmd, frame};

    fn mission() -> StoredMission {
        StoredMission {
            items: vec![
                MissionItem {
                    seq: 0,
                    frame: frame::GLOBAL_INT,
                    command: cmd::NAV_TAKEOFF,
                    current: true,
                    autocontinue: true,
                    param1: f32::NAN,
                    param4: f32::INFINITY,
                    x: 473_977_418,
                    y: -85_455_939,
                    z: 20_000.0,
                    ..Default::default()
                },
                MissionItem {
                    seq: 1,
                    frame: frame::MISSION,
                    command: cmd::NAV_DELAY,
                    param1: 0.1,
                    param2: -1.0,
                    param3: -1.0,
                    param4: -1.0,
                    z: f32::NEG_INFINITY,
                    ..Default::default()
                },
            ],
            current: 1,
        }
    }

    /// Equality that treats NaN as equal to NaN (what "round-trips" means for MAVLink floats).
    fn same(a: &StoredMission, b: &StoredMission) -> bool {
        let bits = |i: &MissionItem| {
            (
                i.seq,
                i.frame,
                i.command,
                i.current,
                i.autocontinue,
                [i.param1, i.param2, i.param3, i.param4, i.z]
                    .map(|f| if f.is_nan() { u32::MAX } else { f.to_bits() }),
                i.x,
                i.y,
            )
        };
        a.current == b.current
            && a.items.len() == b.items.len()
            && a.items
                .iter()
                .zip(&b.items)
                .all(|(x, y)| bits(x) == bits(y))
    }

    #[test]
    fn text_round_trips_nan_infinities_and_exact_floats() {
        let m = mission();
        let back = parse(&to_text(&m)).unwrap();
        assert!(same(&m, &back), "{back:?}");
    }

    #[test]
    fn save_is_atomic_and_loads_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("mission.store");
        assert!(load(&path).unwrap().is_none(), "no store yet");
        save(&path, &mission()).unwrap();
        assert!(!dir.path().join("mission.store.tmp").exists());
        assert!(same(&load(&path).unwrap().unwrap(), &mission()));
        let empty = StoredMission::default();
        save(&path, &empty).unwrap();
        assert_eq!(load(&path).unwrap().unwrap(), empty);
    }

    #[test]
    fn damaged_stores_are_errors_with_line_and_reason() {
        let good = to_text(&mission());
        let cases = [
            (String::new(), "empty file"),
            ("hello\n".to_string(), "header"),
            (good.replace("item 1 2 93", "item 1 2 x93"), "command"),
            (good.replace("item 1 ", "item 4 "), "expected 1"),
            (good.replace("current 1", "current 7"), "beyond"),
            (good.replace("current 1\n", ""), "no `current`"),
            (good.replace("count 2\n", ""), "no `count`"),
            (good.replace("count 2", "count 3"), "cut short"),
            (good.replace(" 20000\n", "\n"), "11 item fields"),
            (format!("{good}garbage here\n"), "unknown record"),
            (good[..good.len() / 2].to_string(), ""),
            (
                good[..good.find("item 1").unwrap()].to_string(),
                "cut short",
            ),
        ];
        for (text, why) in cases {
            let err = parse(&text).expect_err(why);
            assert!(err.1.contains(why), "{why}: {err:?}");
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.store");
        std::fs::write(&path, b"\xff\xfe not text").unwrap();
        assert!(matches!(load(&path), Err(StoreError::Read { .. })));
        std::fs::write(
            &path,
            "balloon-autopilot mission store 1\ncount 1\ncurrent 0\nitem 0\n",
        )
        .unwrap();
        let e = load(&path).unwrap_err().to_string();
        assert!(e.contains("m.store") && e.contains("line 4"), "{e}");
    }
}
