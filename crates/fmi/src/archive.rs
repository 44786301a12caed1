//! An FMU archive: a zip file with `modelDescription.xml`, `binaries/<platform>/<id>.so`
//! and optional `resources/`. It is unpacked into a private temporary directory, with
//! limits against zip bombs and entry names that would escape the directory.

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
    // Dropped first: the registration for removal on interrupt, then the directory.
    _interrupt: sei_io::output::RemovedOnInterrupt,
    dir: tempfile::TempDir,
}

impl Unpacked {
    /// The directory the archive was unpacked to (removed when this value is dropped):
    /// `fmu/` inside a private temporary directory (mode 0700), itself world-readable, so
    /// that a worker confined as `nobody` reads it through a descriptor the tool's user
    /// opened, and no other user reaches it.
    pub fn root(&self) -> PathBuf {
        self.dir.path().join("fmu")
    }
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

/// SHA-256 of a (regular) file's bytes, hex.
pub fn sha256_file(path: &Path) -> std::io::Result<String> {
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

/// The number of entries the archive's end-of-central-directory record declares (the
/// zip64 record's when the classic one says 0xFFFF), or `None` when none is found.
fn declared_entries(f: &mut std::fs::File) -> std::io::Result<Option<u64>> {
    use std::io::{Seek, SeekFrom};
    let len = f.seek(SeekFrom::End(0))?;
    let tail_len = len.min(65_535 + 22);
    f.seek(SeekFrom::Start(len - tail_len))?;
    let mut tail = vec![0u8; tail_len as usize];
    f.read_exact(&mut tail)?;
    let Some(eocd) = (0..tail.len().saturating_sub(21))
        .rev()
        .find(|&i| tail[i..i + 4] == [0x50, 0x4b, 0x05, 0x06])
    else {
        return Ok(None);
    };
    let u16_at = |b: &[u8], i: usize| u16::from_le_bytes([b[i], b[i + 1]]) as u64;
    let total = u16_at(&tail, eocd + 10);
    if total != 0xFFFF {
        return Ok(Some(total));
    }
    // Zip64: the locator (20 bytes before) gives the zip64 record's offset.
    if eocd < 20 || tail[eocd - 20..eocd - 16] != [0x50, 0x4b, 0x06, 0x07] {
        return Ok(None);
    }
    let mut off = [0u8; 8];
    off.copy_from_slice(&tail[eocd - 12..eocd - 4]);
    f.seek(SeekFrom::Start(u64::from_le_bytes(off)))?;
    let mut rec = [0u8; 56];
    f.read_exact(&mut rec)?;
    if rec[..4] != [0x50, 0x4b, 0x06, 0x06] {
        return Ok(None);
    }
    let mut n = [0u8; 8];
    n.copy_from_slice(&rec[32..40]);
    Ok(Some(u64::from_le_bytes(n)))
}

/// Unpack `fmu` into a new temporary directory.
pub fn unpack(fmu: &Path, limits: ArchiveLimits) -> Result<Unpacked> {
    regular(fmu).map_err(|e| archive_error(fmu, e.to_string()))?;
    // One handle for the digest and the unpacking: the bytes hashed are the bytes run.
    let mut file = std::fs::File::open(fmu).map_err(|e| archive_error(fmu, e.to_string()))?;
    let sha256 = sha256_of(&mut file).map_err(|e| archive_error(fmu, e.to_string()))?;
    let declared = declared_entries(&mut file).map_err(|e| archive_error(fmu, e.to_string()))?;
    use std::io::Seek;
    file.rewind()
        .map_err(|e| archive_error(fmu, e.to_string()))?;
    let mut zip = zip::ZipArchive::new(file)
        .map_err(|e| archive_error(fmu, format!("not a zip archive (an FMU is one): {e}")))?;
    // The zip reader keeps the last of two entries of one name: its count of distinct names
    // falls short of the directory's count.
    if let Some(n) = declared {
        if n != zip.len() as u64 {
            return Err(archive_error(
                fmu,
                format!(
                    "the archive's directory lists {n} entries but {} distinct names: two entries share a name (which one an importer runs would be its choice)",
                    zip.len()
                ),
            ));
        }
    }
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
    let dir = tempfile::Builder::new()
        .prefix("sei-fmu-")
        .tempdir()
        .map_err(|e| archive_error(fmu, format!("temporary directory: {e}")))?;
    // Up to 2 GiB: removed on Ctrl-C too, not only on return.
    let interrupt = sei_io::output::RemovedOnInterrupt::new(dir.path());
    let root = dir.path().join("fmu");
    std::fs::create_dir(&root)
        .and_then(|()| readable(&root, true))
        .map_err(|e| archive_error(fmu, format!("temporary directory: {e}")))?;
    let mut total: u64 = 0;
    let mut names = std::collections::BTreeSet::new();
    let mut model_description = None;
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
        let target = root.join(&rel);
        let mkdirs = |d: &Path| -> Result<()> {
            let mut at = root.clone();
            for c in d.strip_prefix(&root).unwrap_or(d).components() {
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
        let budget = limits.max_unpacked_bytes - total;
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
        total += copied;
        if rel == Path::new("modelDescription.xml") {
            model_description = Some(target.clone());
        }
    }
    let md_path = model_description.unwrap_or_else(|| root.join("modelDescription.xml"));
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
        sha256,
        model_description,
        _interrupt: interrupt,
        dir,
    })
}
