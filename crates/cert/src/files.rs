//! Atomic file output: write to a temporary file in the target's directory, flush it to
//! disk, then rename it into place. A reader never sees half a file, and a failed run
//! leaves nothing behind.

use std::io::Write;
use std::path::Path;

/// How an existing target is treated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Overwrite {
    /// Replace it.
    Replace,
    /// Refuse (error `AlreadyExists`).
    Refuse,
}

/// Writes `bytes` to `path` atomically. `mode` sets Unix permissions (e.g. 0o600 for secrets,
/// 0o644 otherwise); the temporary file is created 0600, so a secret is never readable by others.
pub fn write_atomic(
    path: &Path,
    bytes: &[u8],
    mode: u32,
    overwrite: Overwrite,
) -> std::io::Result<()> {
    write_atomic_with(path, mode, overwrite, &mut |w| w.write_all(bytes))
}

/// As [`write_atomic`], the content written by `fill` through a buffered writer (for large
/// outputs that should not be held in memory whole).
pub fn write_atomic_with(
    path: &Path,
    mode: u32,
    overwrite: Overwrite,
    fill: &mut dyn FnMut(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    if overwrite == Overwrite::Refuse && path.exists() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::AlreadyExists,
            "file exists; refusing to overwrite it",
        ));
    }
    let mut tmp = tempfile::Builder::new()
        .prefix(".sei-tmp-")
        .tempfile_in(&dir)?;
    {
        let mut w = std::io::BufWriter::with_capacity(1 << 16, tmp.as_file_mut());
        fill(&mut w)?;
        w.flush()?;
    }
    tmp.as_file().sync_all()?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(mode))?;
    }
    #[cfg(not(unix))]
    let _ = mode;
    match overwrite {
        Overwrite::Replace => tmp.persist(path).map(|_| ()).map_err(|e| e.error),
        Overwrite::Refuse => tmp.persist_noclobber(path).map(|_| ()).map_err(|e| e.error),
    }
}

/// `println!` for the command-line tools: a line to standard output, and when the reader
/// has gone (a closed pipe, `| head`) the program ends quietly with status 0 instead of
/// panicking.
#[macro_export]
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if writeln!(std::io::stdout(), $($t)*).is_err() {
            std::process::exit(0);
        }
    }};
}
