//! The MAVLink signing key file (`--signing-key FILE`) and its timestamp file
//! (`FILE.timestamp`).
//!
//! - The key file is 64 hexadecimal characters (the 32-byte key) and an optional newline,
//!   written owner-only (mode 0600) with [`super::write_atomic_private`]. A missing file means
//!   "no key yet" (SETUP_SIGNING may set one, see `crate::mav::signing`); the all-zero key
//!   means "signing off" (what SETUP_SIGNING with a zero key leaves). A file in another format
//!   is an error naming the file and the expected format, never echoing its content.
//! - The timestamp file holds one decimal number: a signing timestamp (10 µs units since
//!   2015) above every one the vehicle has sent. It is rewritten about every 30 s while
//!   signing and at shutdown ([`crate::mav::signing::Signing::persist_due`]); a missing or
//!   damaged one counts as 0 (the wall clock then decides), with a warning if damaged.
//!
//! Nothing here logs the key: errors carry the path and the reason only.

use std::path::{Path, PathBuf};

use crate::mav::signing::{KeyFormatError, SigningKey};

/// `FILE.timestamp` beside the key file `FILE`.
pub fn timestamp_path(key_path: &Path) -> PathBuf {
    let mut name = key_path.file_name().unwrap_or_default().to_os_string();
    name.push(".timestamp");
    key_path.with_file_name(name)
}

/// Why the key file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum KeyFileError {
    /// It exists but cannot be read.
    #[error("signing key file {path}: cannot read it")]
    Read {
        /// The key file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// It is not a key.
    #[error("signing key file {path}: {reason}")]
    Format {
        /// The key file.
        path: PathBuf,
        /// What is wrong (never the content).
        reason: KeyFormatError,
    },
}

/// What the files say at start.
#[derive(Debug)]
pub struct Loaded {
    /// The key, `None` if the file does not exist (the all-zero key if signing was turned off).
    pub key: Option<SigningKey>,
    /// The persisted timestamp, 0 if there is none.
    pub timestamp: u64,
    /// Problems that do not stop the vehicle (a damaged timestamp file, a key file others can
    /// read), one line each.
    pub warnings: Vec<String>,
}

/// Reads the key file at `path` and its timestamp file.
pub fn load(path: &Path) -> Result<Loaded, KeyFileError> {
    let mut warnings = Vec::new();
    let key = match std::fs::read_to_string(path) {
        Ok(text) => Some(
            SigningKey::from_hex(&text).map_err(|reason| KeyFileError::Format {
                path: path.to_owned(),
                reason,
            })?,
        ),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(source) => {
            return Err(KeyFileError::Read {
                path: path.to_owned(),
                source,
            });
        }
    };
    #[cfg(unix)]
    if key.is_some()
        && let Ok(meta) = std::fs::metadata(path)
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = meta.permissions().mode() & 0o777;
        if mode & 0o077 != 0 {
            warnings.push(format!(
                "signing key file {} is readable by others (mode {mode:o}): chmod 600 it",
                path.display()
            ));
        }
    }
    let ts_path = timestamp_path(path);
    let timestamp = match std::fs::read_to_string(&ts_path) {
        Ok(text) => text.trim().parse::<u64>().unwrap_or_else(|_| {
            warnings.push(format!(
                "signing timestamp file {} is not a number: ignored (the clock decides)",
                ts_path.display()
            ));
            0
        }),
        Err(_) => 0,
    };
    Ok(Loaded {
        key,
        timestamp,
        warnings,
    })
}

/// Writes `key` to the key file, owner-only, atomically.
pub fn save_key(path: &Path, key: &SigningKey) -> std::io::Result<()> {
    super::write_atomic_private(path, key.to_hex_line().as_bytes())
}

/// Writes the timestamp file of the key file `key_path`, atomically.
pub fn save_timestamp(key_path: &Path, timestamp: u64) -> std::io::Result<()> {
    super::write_atomic_private(
        &timestamp_path(key_path),
        format!("{timestamp}\n").as_bytes(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_key_file_is_no_key_and_a_saved_one_loads_back_owner_only() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("signing.key");
        let loaded = load(&path).unwrap();
        assert!(loaded.key.is_none() && loaded.timestamp == 0 && loaded.warnings.is_empty());
        let key = SigningKey::new([0xA5; 32]);
        save_key(&path, &key).unwrap();
        save_timestamp(&path, 123_456).unwrap();
        let loaded = load(&path).unwrap();
        assert_eq!(loaded.key, Some(key));
        assert_eq!(loaded.timestamp, 123_456);
        assert!(loaded.warnings.is_empty(), "{:?}", loaded.warnings);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            for p in [path.clone(), timestamp_path(&path)] {
                let mode = std::fs::metadata(&p).unwrap().permissions().mode() & 0o777;
                assert_eq!(mode, 0o600, "{}", p.display());
            }
        }
    }

    #[test]
    fn a_bad_key_file_names_the_file_and_the_format_but_not_the_content() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("signing.key");
        std::fs::write(&path, "hunter2-secret-passphrase\n").unwrap();
        let text = load(&path).unwrap_err().to_string();
        assert!(
            text.contains("signing.key") && text.contains("64 hexadecimal"),
            "{text}"
        );
        assert!(!text.contains("hunter2"), "{text}");
    }

    #[cfg(unix)]
    #[test]
    fn a_readable_key_file_and_a_damaged_timestamp_are_warnings() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("k");
        std::fs::write(&path, SigningKey::new([1; 32]).to_hex_line()).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        std::fs::write(timestamp_path(&path), "not a number").unwrap();
        let loaded = load(&path).unwrap();
        assert!(loaded.key.is_some());
        assert_eq!(loaded.timestamp, 0);
        assert_eq!(loaded.warnings.len(), 2, "{:?}", loaded.warnings);
    }
}
