//! Files the vehicle keeps across restarts, and the one rule for writing them.
//!
//! ## Layout
//! - [`write_atomic`]: the only way this crate replaces a file: the bytes go to a temporary
//!   file beside the target, are flushed to the disk (`fsync`), the temporary file is renamed
//!   over the target, and the directory is synced so that the rename itself survives a power
//!   loss. A crash at any point leaves the old file or the new one, never half of one.
//!   [`write_atomic_private`] is the same write for secrets: the temporary file is made
//!   owner-only (mode 0600) before a byte is written, so the renamed file is too.
//! - [`mission`]: the mission store (`--mission-store`): the items exactly as the vehicle
//!   holds them and the current item.
//! - [`params`]: the parameter file (`--params`): `NAME value` lines.
//! - [`signing`]: the MAVLink signing key file (`--signing-key`) and its timestamp file.

pub mod mission;
pub mod params;
pub mod signing;

use std::io::Write;
use std::path::{Path, PathBuf};

/// The temporary file [`write_atomic`] writes before the rename: `NAME.tmp` beside `path`
/// (same directory, so the rename never crosses a file system).
pub fn temporary_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Replaces `path` with `bytes` atomically and durably (temporary file, fsync, rename,
/// directory fsync). The directory sync is best effort: not every platform can open a
/// directory; the file's own data is always synced before the rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_with(path, bytes, false)
}

/// [`write_atomic`] for a secret: the file is readable and writable by its owner only (mode
/// 0600 on Unix), from its creation on, so the secret is never in a file others can read.
pub fn write_atomic_private(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_with(path, bytes, true)
}

fn write_atomic_with(path: &Path, bytes: &[u8], owner_only: bool) -> std::io::Result<()> {
    let tmp = temporary_path(path);
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    if owner_only {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    let mut file = options.open(&tmp)?;
    // `mode` applies only to a file that did not exist: a stale temporary file keeps its own
    // permissions unless they are set here, before the secret is written.
    #[cfg(unix)]
    if owner_only {
        use std::os::unix::fs::PermissionsExt;
        file.set_permissions(std::fs::Permissions::from_mode(0o600))?;
    }
    file.write_all(bytes)?;
    file.sync_all()?;
    drop(file);
    std::fs::rename(&tmp, path)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
        && let Ok(d) = std::fs::File::open(dir)
    {
        let _ = d.sync_all();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_the_file_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("store.txt");
        write_atomic(&path, b"one").unwrap();
        write_atomic(&path, b"two").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"two");
        assert!(!temporary_path(&path).exists());
    }

    #[test]
    fn a_stale_temporary_file_does_not_get_in_the_way() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("params.txt");
        std::fs::write(temporary_path(&path), b"half a file").unwrap();
        write_atomic(&path, b"whole").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"whole");
    }

    #[cfg(unix)]
    #[test]
    fn a_private_write_is_owner_only_even_over_a_readable_stale_temporary() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("signing.key");
        let tmp = temporary_path(&path);
        std::fs::write(&tmp, b"stale").unwrap();
        std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(0o644)).unwrap();
        write_atomic_private(&path, b"secret").unwrap();
        let mode = std::fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        assert_eq!(std::fs::read(&path).unwrap(), b"secret");
    }

    #[test]
    fn an_unwritable_directory_is_an_error_not_a_panic() {
        let path = Path::new("/nonexistent-dir-for-test/params.txt");
        assert!(write_atomic(path, b"x").is_err());
    }
}
