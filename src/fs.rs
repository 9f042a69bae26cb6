//! File-system helpers shared by every writer.

/// Crash test: when this environment variable names a file (its name, without the
/// folder), [`write_atomic`] aborts the process after that file's content is written and
/// synced to its temporary file and before the rename, the window in which a plain writer
/// would have left a half-written file. Unset in normal use.
pub const ABORT_BEFORE_RENAME_ENV: &str = "BLOCKSCAN_TEST_ABORT_BEFORE_RENAME";

use std::io::{self, BufWriter, Write};
use std::path::Path;

/// Writes a file atomically: the content goes to a temporary file beside `path`,
/// which is flushed, synced and then renamed over `path`. A crash or an error
/// in `write` leaves any previous file untouched.
pub fn write_atomic<F>(path: &Path, write: F) -> io::Result<()>
where
    F: FnOnce(&mut BufWriter<&mut std::fs::File>) -> io::Result<()>,
{
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let mut tmp = tempfile::Builder::new()
        .prefix(".blockscan-")
        .suffix(".tmp")
        .tempfile_in(dir)?;
    {
        let mut w = BufWriter::with_capacity(1 << 20, tmp.as_file_mut());
        write(&mut w)?;
        w.flush()?;
    }
    if let Some(name) = std::env::var_os(ABORT_BEFORE_RENAME_ENV)
        && path.file_name() == Some(name.as_os_str())
    {
        tmp.as_file().sync_all()?;
        std::process::abort();
    }
    persist(tmp, path)
}

/// Syncs a finished temporary file, gives it the usual permissions (0644 on
/// Unix; temporary files start private) and renames it over `path`.
pub fn persist(tmp: tempfile::NamedTempFile, path: &Path) -> io::Result<()> {
    tmp.as_file().sync_all()?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file().set_permissions(std::fs::Permissions::from_mode(0o644))?;
    }
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

/// Writes bytes atomically (see [`write_atomic`]).
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_atomic(path, |w| w.write_all(bytes))
}
