//! An FMU archive: a zip file with `modelDescription.xml`, `binaries/<platform>/<id>.so`
//! and optional `resources/`. It is unpacked into a private temporary directory, with
//! limits against zip bombs and entry names that would escape the directory. Every entry
//! is checked when the archive is opened; `resources/` (which may be large, and which only
//! a running FMU reads) is written out when an instance is first started
//! ([`Unpacked::resources`]), from the same bytes.

use crate::error::{FmiError, Result};
use sha2::{Digest, Sha256};
use std::io::Read;
use std::path::{Path, PathBuf};

/// Limits on what an FMU may unpack to.
#[derive(Clone, Copy, Debug)]
pub struct ArchiveLimits {
    /// Most entries in the archive.
    pub max_entries: usize,
    /// Most bytes the archive may unpack to, all entries together.
    pub max_unpacked_bytes: u64,
}

impl Default for ArchiveLimits {
    /// 20 000 entries and 2 GiB unpacked: far above any inverter model seen (the Reference
    /// FMUs unpack to under 1 MB), far below what would fill a disk.
    fn default() -> Self {
        ArchiveLimits {
            max_entries: 20_000,
            max_unpacked_bytes: 2 << 30,
        }
    }
}

/// An unpacked FMU.
#[derive(Debug)]
pub struct Unpacked {
    /// The FMU file, as given.
    pub path: PathBuf,
    /// SHA-256 of the FMU file's bytes, hex: what a certificate's model commitment binds.
    pub sha256: String,
    /// The text of `modelDescription.xml`.
    pub model_description: String,
    // Dropped first: the registration for removal on interrupt, the lock, then the
    // directory.
    /// `resources/`, not yet written out: where its bytes are, and the bytes unpacked so
    /// far (against the limit).
    deferred: std::sync::Mutex<Option<Deferred>>,
    _interrupt: sei_io::output::RemovedOnInterrupt,
    _lock: std::fs::File,
    dir: tempfile::TempDir,
}

/// The archive's bytes, for writing out `resources/` later: pinned in memory, or the file
/// (read again then, its SHA-256 checked).
#[derive(Debug)]
struct Deferred {
    bytes: Option<std::sync::Arc<[u8]>>,
    limits: ArchiveLimits,
    total: u64,
}

impl Unpacked {
    /// The directory the archive was unpacked to (removed when this value is dropped):
    /// `fmu/` inside a private temporary directory (mode 0700), itself world-readable, so
    /// that a worker confined as `nobody` reads it through a descriptor the tool's user
    /// opened, and no other user reaches it.
    pub fn root(&self) -> PathBuf {
        self.dir.path().join("fmu")
    }

    /// Writes out `resources/` if it is not yet (the first instance's start): from the
    /// pinned bytes, or from the file if its SHA-256 is still the one opened (else refused:
    /// the FMU changed on disk).
    pub fn resources(&self) -> Result<()> {
        let mut guard = self
            .deferred
            .lock()
            .map_err(|_| archive_error(&self.path, "resources: a previous unpacking panicked"))?;
        let Some(d) = guard.as_ref() else {
            return Ok(());
        };
        let fmu = &self.path;
        let mut total = d.total;
        let bytes: std::sync::Arc<[u8]> = match &d.bytes {
            Some(b) => b.clone(),
            None => {
                let b = regular(fmu)
                    .and_then(|()| std::fs::read(fmu))
                    .map_err(|e| archive_error(fmu, e.to_string()))?;
                let now = hex::encode(Sha256::digest(&b));
                if now != self.sha256 {
                    return Err(archive_error(
                        fmu,
                        format!(
                            "changed on disk since it was opened (SHA-256 {} then, {now} now): its resources/ are not unpacked from another archive",
                            self.sha256
                        ),
                    ));
                }
                b.into()
            }
        };
        let mut zip = zip::ZipArchive::new(std::io::Cursor::new(&*bytes))
            .map_err(|e| archive_error(fmu, format!("not a zip archive: {e}")))?;
        extract(
            fmu,
            &mut zip,
            &self.root(),
            d.limits,
            &mut total,
            Part::Resources,
        )?;
        *guard = None;
        Ok(())
    }
}

/// Which entries [`extract`] writes out (it checks them all).
#[derive(Clone, Copy, PartialEq, Eq)]
enum Part {
    /// Every entry but those under `resources/`.
    AllButResources,
    /// Those under `resources/`.
    Resources,
}

/// Directories 0755, files 0644 (`set_permissions`; the umask does not apply).
fn readable(path: &Path, dir: bool) -> std::io::Result<()> {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(
        path,
        std::fs::Permissions::from_mode(if dir { 0o755 } else { 0o644 }),
    )
}

fn archive_error(fmu: &Path, detail: impl Into<String>) -> FmiError {
    FmiError::Archive {
        fmu: fmu.to_path_buf(),
        detail: detail.into(),
    }
}

/// Largest `modelDescription.xml` read (bytes): it is parsed in the tool's own process.
pub const MAX_MODEL_DESCRIPTION: u64 = 64 << 20;

fn regular(path: &Path) -> std::io::Result<()> {
    // Checked before opening: opening a FIFO blocks, and a device reads without end.
    if std::fs::metadata(path)?.is_file() {
        Ok(())
    } else {
        Err(std::io::Error::other("not a regular file"))
    }
}

/// SHA-256 of a (regular) file's bytes, hex: its pinned bytes' if a session pinned it
/// (`sei_io::pinned`).
pub fn sha256_file(path: &Path) -> std::io::Result<String> {
    if let Some(b) = sei_io::pinned::get(path) {
        return Ok(hex::encode(Sha256::digest(&b)));
    }
    regular(path)?;
    let mut f = std::fs::File::open(path)?;
    sha256_of(&mut f)
}

fn sha256_of(f: &mut std::fs::File) -> std::io::Result<String> {
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let k = f.read(&mut buf)?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
    }
    Ok(hex::encode(h.finalize()))
}

/// Refuse an archive whose central directory holds records the zip reader dropped: it
/// keeps the last of two entries of one name, so the records it read, consecutive from the
/// directory's start, must each be one of the entries it kept.
fn no_dropped_records<R: Read + std::io::Seek>(
    fmu: &Path,
    read_at: &dyn Fn(&mut [u8], u64) -> std::io::Result<()>,
    zip: &mut zip::ZipArchive<R>,
) -> Result<()> {
    let mut starts = Vec::with_capacity(zip.len());
    for i in 0..zip.len() {
        let e = zip
            .by_index_raw(i)
            .map_err(|e| archive_error(fmu, format!("entry {i}: {e}")))?;
        starts.push(e.central_header_start());
    }
    starts.sort_unstable();
    let mut at = zip.central_directory_start();
    for start in starts {
        if start != at {
            return Err(archive_error(
                fmu,
                "the archive's directory lists two entries of one name (which one an importer runs would be its choice)",
            ));
        }
        let mut h = [0u8; 46];
        read_at(&mut h, at).map_err(|e| archive_error(fmu, format!("central directory: {e}")))?;
        let len = |i: usize| u16::from_le_bytes([h[i], h[i + 1]]) as u64;
        at += 46 + len(28) + len(30) + len(32);
    }
    Ok(())
}

/// The prefix of an unpacked FMU's temporary directory, before the process id.
const STAGING_PREFIX: &str = "sei-fmu-";

/// The lock an unpacked FMU's directory holds while its process uses it (`flock`).
const LOCK: &str = ".lock";

/// Take the exclusive lock of `path` without waiting; `None` if another holds it.
fn try_lock(path: &Path) -> Option<std::fs::File> {
    use std::os::fd::AsRawFd;
    let f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .ok()?;
    // SAFETY: flock on a descriptor we own.
    (unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0).then_some(f)
}

/// Once a process: remove the unpacked FMUs of processes that died without removing them
/// (killed, say): directories `sei-fmu-<pid>-*` of the temporary directory, owned by this
/// user, whose process no longer exists here and whose lock no process holds (a process
/// of another PID namespace sharing the directory holds its lock). A directory without
/// its lock file (one being made) is left.
fn remove_stale_once() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        use std::os::unix::fs::MetadataExt;
        let Ok(rd) = std::fs::read_dir(std::env::temp_dir()) else {
            return;
        };
        // SAFETY: geteuid has no preconditions.
        let me = unsafe { libc::geteuid() };
        for e in rd.flatten() {
            let name = e.file_name();
            let Some(pid) = name
                .to_str()
                .and_then(|n| n.strip_prefix(STAGING_PREFIX))
                .and_then(|n| n.split_once('-'))
                .and_then(|(p, _)| p.parse::<libc::pid_t>().ok())
                .filter(|&p| p > 0)
            else {
                continue;
            };
            let Ok(meta) = std::fs::symlink_metadata(e.path()) else {
                continue;
            };
            // SAFETY: a signal-0 probe of a process id.
            let gone = unsafe { libc::kill(pid, 0) } != 0
                && std::io::Error::last_os_error().raw_os_error() == Some(libc::ESRCH);
            let lock = e.path().join(LOCK);
            if gone
                && meta.is_dir()
                && meta.uid() == me
                && lock.is_file()
                && try_lock(&lock).is_some()
            {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    });
}

/// Unpack `fmu` into a new temporary directory: its pinned bytes if a session pinned it
/// (`sei_io::pinned`), else the file's.
pub fn unpack(fmu: &Path, limits: ArchiveLimits) -> Result<Unpacked> {
    if let Some(bytes) = sei_io::pinned::get(fmu) {
        let sha256 = hex::encode(Sha256::digest(&bytes));
        let read_at = |buf: &mut [u8], at: u64| -> std::io::Result<()> {
            let from = usize::try_from(at).map_err(std::io::Error::other)?;
            let src = from
                .checked_add(buf.len())
                .and_then(|end| bytes.get(from..end))
                .ok_or_else(|| std::io::Error::from(std::io::ErrorKind::UnexpectedEof))?;
            buf.copy_from_slice(src);
            Ok(())
        };
        return unpack_from(
            fmu,
            limits,
            sha256,
            std::io::Cursor::new(&*bytes),
            &read_at,
            Some(bytes.clone()),
        );
    }
    regular(fmu).map_err(|e| archive_error(fmu, e.to_string()))?;
    // One handle for the digest and the unpacking: the bytes hashed are the bytes run.
    let mut file = std::fs::File::open(fmu).map_err(|e| archive_error(fmu, e.to_string()))?;
    let sha256 = sha256_of(&mut file).map_err(|e| archive_error(fmu, e.to_string()))?;
    let directory = file
        .try_clone()
        .map_err(|e| archive_error(fmu, e.to_string()))?;
    use std::io::Seek;
    file.rewind()
        .map_err(|e| archive_error(fmu, e.to_string()))?;
    let read_at = |buf: &mut [u8], at: u64| {
        use std::os::unix::fs::FileExt;
        directory.read_exact_at(buf, at)
    };
    unpack_from(fmu, limits, sha256, file, &read_at, None)
}

/// [`unpack`] from the archive's bytes `src` (SHA-256 `sha256`), `read_at` reading them at
/// an offset; `pinned`: the same bytes in memory, if they are (for `resources/` later).
fn unpack_from<R: Read + std::io::Seek>(
    fmu: &Path,
    limits: ArchiveLimits,
    sha256: String,
    src: R,
    read_at: &dyn Fn(&mut [u8], u64) -> std::io::Result<()>,
    pinned: Option<std::sync::Arc<[u8]>>,
) -> Result<Unpacked> {
    let mut zip = zip::ZipArchive::new(src)
        .map_err(|e| archive_error(fmu, format!("not a zip archive (an FMU is one): {e}")))?;
    if zip.len() > limits.max_entries {
        return Err(archive_error(
            fmu,
            format!(
                "{} entries, more than the limit {}",
                zip.len(),
                limits.max_entries
            ),
        ));
    }
    no_dropped_records(fmu, read_at, &mut zip)?;
    remove_stale_once();
    let dir = tempfile::Builder::new()
        .prefix(&format!("{STAGING_PREFIX}{}-", std::process::id()))
        .tempdir()
        .map_err(|e| archive_error(fmu, format!("temporary directory: {e}")))?;
    // Up to 2 GiB: removed on Ctrl-C too, not only on return.
    let interrupt = sei_io::output::RemovedOnInterrupt::new(dir.path());
    let lock = try_lock(&dir.path().join(LOCK))
        .ok_or_else(|| archive_error(fmu, "temporary directory: cannot take its lock"))?;
    let root = dir.path().join("fmu");
    std::fs::create_dir(&root)
        .and_then(|()| readable(&root, true))
        .map_err(|e| archive_error(fmu, format!("temporary directory: {e}")))?;
    let mut total: u64 = 0;
    let has_resources = extract(
        fmu,
        &mut zip,
        &root,
        limits,
        &mut total,
        Part::AllButResources,
    )?;
    let md_path = root.join("modelDescription.xml");
    if std::fs::metadata(&md_path).is_ok_and(|m| m.len() > MAX_MODEL_DESCRIPTION) {
        return Err(archive_error(
            fmu,
            format!("modelDescription.xml is larger than {MAX_MODEL_DESCRIPTION} bytes"),
        ));
    }
    let model_description = std::fs::read_to_string(&md_path).map_err(|e| {
        archive_error(
            fmu,
            format!("modelDescription.xml: {e} (every FMU has one at the archive's root)"),
        )
    })?;
    Ok(Unpacked {
        path: fmu.to_path_buf(),
        deferred: std::sync::Mutex::new(has_resources.then_some(Deferred {
            bytes: pinned,
            limits,
            total,
        })),
        sha256,
        model_description,
        _interrupt: interrupt,
        _lock: lock,
        dir,
    })
}

/// Checks every entry of `zip` (names inside the archive's directory, no symbolic links, no
/// two of one name) and writes out those of `part` under `root`, adding the bytes written to
/// `total` (at most the limit). Whether entries of the other part were passed over.
fn extract<R: Read + std::io::Seek>(
    fmu: &Path,
    zip: &mut zip::ZipArchive<R>,
    root: &Path,
    limits: ArchiveLimits,
    total: &mut u64,
    part: Part,
) -> Result<bool> {
    let mut names = std::collections::BTreeSet::new();
    let mut deferred = false;
    for i in 0..zip.len() {
        let mut entry = zip
            .by_index(i)
            .map_err(|e| archive_error(fmu, format!("entry {i}: {e}")))?;
        let raw_name = sei_io::text::line(entry.name()).into_owned();
        let Some(rel) = entry.enclosed_name() else {
            return Err(archive_error(
                fmu,
                format!("entry {raw_name:?}: its name leaves the archive's directory"),
            ));
        };
        if entry.is_symlink() {
            return Err(archive_error(
                fmu,
                format!("entry {raw_name:?}: symbolic links are not accepted in an FMU"),
            ));
        }
        // Two entries of one name: which one an importer runs would be its choice.
        let key: PathBuf = rel.components().collect();
        if !names.insert(key) {
            return Err(archive_error(
                fmu,
                format!("entry {raw_name:?}: the archive holds two entries of this name"),
            ));
        }
        let in_resources =
            rel.components().next() == Some(std::path::Component::Normal("resources".as_ref()));
        if in_resources != (part == Part::Resources) {
            deferred |= in_resources;
            continue;
        }
        let target = root.join(&rel);
        let mkdirs = |d: &Path| -> Result<()> {
            let mut at = root.to_path_buf();
            for c in d.strip_prefix(root).unwrap_or(d).components() {
                at.push(c);
                if !at.is_dir() {
                    std::fs::create_dir(&at)
                        .and_then(|()| readable(&at, true))
                        .map_err(|e| archive_error(fmu, e.to_string()))?;
                }
            }
            Ok(())
        };
        if entry.is_dir() {
            mkdirs(&target)?;
            continue;
        }
        if let Some(parent) = target.parent() {
            mkdirs(parent)?;
        }
        let budget = limits.max_unpacked_bytes - *total;
        let mut out = std::fs::File::create_new(&target)
            .and_then(|f| readable(&target, false).map(|()| f))
            .map_err(|e| archive_error(fmu, format!("entry {raw_name:?}: {e}")))?;
        // Read one byte past the budget: the declared size of an entry is not trusted.
        let copied = std::io::copy(&mut (&mut entry).take(budget + 1), &mut out)
            .map_err(|e| archive_error(fmu, format!("entry {raw_name:?}: {e}")))?;
        if copied > budget {
            return Err(archive_error(
                fmu,
                format!(
                    "unpacks to more than {} bytes (the limit)",
                    limits.max_unpacked_bytes
                ),
            ));
        }
        *total += copied;
    }
    Ok(deferred)
}
