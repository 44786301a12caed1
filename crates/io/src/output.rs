//! The output policy of the three tools, in one place.
//!
//! 1. An output that exists is refused unless the user passed `--force`.
//! 2. A secret is never replaced, not even with `--force`. A file is a secret when it is
//!    readable by its owner only (mode 0600, as the tools write keys, models and
//!    openings), when it is named `*.key`, or when its content is a secret key, a
//!    commitment opening or a private model (`a`, `b`, `c` matrices).
//! 3. An output may not be one of the command's inputs (canonical paths compared, so
//!    symbolic links and `./` do not hide it), and two outputs may not be the same file.
//! 4. The files of one command are published together or not at all ([`Plan::publish`]):
//!    each is written to a temporary file beside its target, flushed, and only then are
//!    the targets renamed into place; if one rename fails, the ones before it are undone
//!    and the files they replaced restored.
//! 5. A run directory ([`StagedDir`]) is built in a temporary sibling and renamed into
//!    place when the run is done: the result is either a new directory or, with
//!    `--force`, one that replaced a previous run's directory, never a mix of both. With
//!    `--force` the old directory must hold only the files its manifest (`summary.json`,
//!    `report.json`) lists as the tool's own.

use std::io::Write as _;
use std::path::{Path, PathBuf};

/// `type` of a secret key file.
pub const SECRET_KEY_TYPE: &str = "sei-ed25519-secret-key";
/// `type` of a commitment opening file.
pub const OPENING_TYPE: &str = "sei-model-opening";
/// `type` of a public key file (never replaced either: it is what an operator trusts).
pub const PUBLIC_KEY_TYPE: &str = "sei-ed25519-public-key";

/// How an output is written.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Mode 0644.
    Public,
    /// Mode 0600; an existing file at the target is never replaced.
    Secret,
}

impl Kind {
    fn mode(self) -> u32 {
        match self {
            Kind::Public => 0o644,
            Kind::Secret => 0o600,
        }
    }
}

/// Why an output was refused or not written. Nothing was written in any case.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The target exists and `--force` was not given.
    #[error("{}: exists; refusing to replace it (--force replaces it)", crate::text::path(.0))]
    Exists(PathBuf),
    /// The target is a secret.
    #[error(
        "{}: is a secret ({why}); it is never replaced, not even with --force",
        crate::text::path(path)
    )]
    Secret { path: PathBuf, why: String },
    /// The target is one of the command's inputs.
    #[error(
        "{}: is an input of this command ({}); an output may not replace an input",
        crate::text::path(path),
        crate::text::path(input)
    )]
    IsInput { path: PathBuf, input: PathBuf },
    /// Two outputs of one command are the same file.
    #[error("{}: two outputs of this command are the same file", crate::text::path(.0))]
    Collision(PathBuf),
    /// A directory holds files the tool did not write; `--force` will not delete them.
    #[error(
        "{}: holds {}, which this tool did not write; refusing to replace the directory",
        crate::text::path(dir),
        crate::text::path(foreign)
    )]
    Foreign { dir: PathBuf, foreign: PathBuf },
    /// The target is of the wrong kind (a directory where a file is wanted, or the reverse).
    #[error("{}: {detail}", crate::text::path(path))]
    WrongKind { path: PathBuf, detail: String },
    /// An I/O error.
    #[error("{}: cannot write: {source}", crate::text::path(path))]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

impl OutputError {
    /// The path the error is about.
    pub fn path(&self) -> &Path {
        match self {
            OutputError::Exists(p) | OutputError::Collision(p) => p,
            OutputError::Secret { path, .. }
            | OutputError::IsInput { path, .. }
            | OutputError::WrongKind { path, .. }
            | OutputError::Io { path, .. } => path,
            OutputError::Foreign { dir, .. } => dir,
        }
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io {
        path: path.into(),
        source,
    }
}

/// The directory a file target lives in (`.` for a bare file name).
fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// The canonical identity of a path that may not exist yet: the canonical parent joined
/// with the file name (or the canonical path itself when it exists).
pub fn identity(path: &Path) -> Option<PathBuf> {
    if let Ok(c) = std::fs::canonicalize(path) {
        return Some(c);
    }
    let name = path.file_name()?;
    let parent = std::fs::canonicalize(parent_dir(path)).ok()?;
    Some(parent.join(name))
}

/// Why an existing file is a secret, if it is one.
pub fn secret_reason(path: &Path) -> Option<String> {
    let meta = std::fs::metadata(path).ok()?;
    if !meta.is_file() {
        return None;
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = meta.permissions().mode();
        if mode & 0o077 == 0 {
            return Some(format!(
                "readable by its owner only, mode {:04o}",
                mode & 0o7777
            ));
        }
    }
    if path.extension().is_some_and(|e| e == "key") {
        return Some("a *.key file".into());
    }
    // Content: read at most 64 MiB (a larger file is judged by its mode and name only).
    if meta.len() > 64 << 20 {
        return None;
    }
    let text = std::fs::read(path).ok()?;
    let v: serde_json::Value = serde_json::from_slice(&text).ok()?;
    secret_content(&v)
}

/// Why a JSON document is secret material, if it is.
fn secret_content(v: &serde_json::Value) -> Option<String> {
    match v {
        serde_json::Value::Object(o) => {
            match o.get("type").and_then(|t| t.as_str()) {
                Some(SECRET_KEY_TYPE) => return Some("a secret signing key".into()),
                Some(OPENING_TYPE) => return Some("a commitment opening".into()),
                Some(PUBLIC_KEY_TYPE) => {
                    return Some("a key file (trusted keys are never replaced)".into())
                }
                _ => {}
            }
            if ["a", "b", "c"].iter().all(|k| o.contains_key(*k)) {
                return Some("a private model (a, b, c matrices)".into());
            }
            None
        }
        serde_json::Value::Array(items) => match items.first() {
            Some(serde_json::Value::String(t))
                if t == SECRET_KEY_TYPE || t == OPENING_TYPE || t == PUBLIC_KEY_TYPE =>
            {
                Some("key or opening material (in array form)".into())
            }
            first => first.and_then(secret_content),
        },
        _ => None,
    }
}

/// The outputs a command will write, checked against the policy before any work is done
/// and published together at the end.
#[derive(Clone, Debug)]
pub struct Plan {
    force: bool,
    inputs: Vec<PathBuf>,
    outputs: Vec<(PathBuf, Kind)>,
}

impl Plan {
    /// A plan; `force` allows replacing existing non-secret files.
    pub fn new(force: bool) -> Self {
        Self {
            force,
            inputs: Vec::new(),
            outputs: Vec::new(),
        }
    }

    /// Declares an input of the command.
    pub fn input(mut self, p: &Path) -> Self {
        self.inputs.push(p.to_path_buf());
        self
    }

    /// Declares every file of a directory as an input (a trust directory).
    pub fn input_dir(mut self, d: &Path) -> Self {
        self.inputs.push(d.to_path_buf());
        if let Ok(rd) = std::fs::read_dir(d) {
            self.inputs
                .extend(rd.filter_map(|e| e.ok().map(|e| e.path())));
        }
        self
    }

    /// Declares an output of the command.
    pub fn output(mut self, p: &Path, kind: Kind) -> Self {
        self.outputs.push((p.to_path_buf(), kind));
        self
    }

    /// The declared outputs, in order.
    pub fn outputs(&self) -> impl Iterator<Item = &Path> {
        self.outputs.iter().map(|(p, _)| p.as_path())
    }

    /// Checks every rule of the policy; writes nothing.
    pub fn check(&self) -> Result<(), OutputError> {
        let inputs: Vec<(PathBuf, &PathBuf)> = self
            .inputs
            .iter()
            .filter_map(|p| identity(p).map(|c| (c, p)))
            .collect();
        let mut seen: Vec<PathBuf> = Vec::new();
        for (p, kind) in &self.outputs {
            let id = identity(p).ok_or_else(|| OutputError::Io {
                path: p.clone(),
                source: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    "its directory does not exist",
                ),
            })?;
            if let Some((_, input)) = inputs.iter().find(|(c, _)| *c == id) {
                return Err(OutputError::IsInput {
                    path: p.clone(),
                    input: (*input).clone(),
                });
            }
            if seen.contains(&id) {
                return Err(OutputError::Collision(p.clone()));
            }
            seen.push(id);
            check_target(p, *kind, self.force)?;
        }
        Ok(())
    }

    /// Checks the plan again and publishes `contents[i]` at the i-th output, all or none.
    pub fn publish(&self, contents: &[&[u8]]) -> Result<(), OutputError> {
        self.check()?;
        if contents.len() != self.outputs.len() {
            return Err(OutputError::Io {
                path: self
                    .outputs
                    .first()
                    .map_or_else(PathBuf::new, |(p, _)| p.clone()),
                source: std::io::Error::new(
                    std::io::ErrorKind::InvalidInput,
                    format!(
                        "{} contents for {} outputs",
                        contents.len(),
                        self.outputs.len()
                    ),
                ),
            });
        }
        let mut staged = Vec::with_capacity(contents.len());
        for ((p, kind), bytes) in self.outputs.iter().zip(contents) {
            staged.push(stage_file(p, *kind, bytes)?);
        }
        commit(staged)
    }
}

/// The checks on one file target.
fn check_target(p: &Path, kind: Kind, force: bool) -> Result<(), OutputError> {
    let Ok(meta) = std::fs::symlink_metadata(p) else {
        return Ok(());
    };
    if std::fs::metadata(p).is_ok_and(|m| m.is_dir()) || meta.is_dir() {
        return Err(OutputError::WrongKind {
            path: p.into(),
            detail: "is a directory, not a file".into(),
        });
    }
    if !std::fs::metadata(p).is_ok_and(|m| m.is_file()) {
        return Err(OutputError::WrongKind {
            path: p.into(),
            detail: "is not a regular file (a device, a pipe, a socket or a dangling link); it is never replaced".into(),
        });
    }
    if let Some(why) = secret_reason(p) {
        return Err(OutputError::Secret {
            path: p.into(),
            why,
        });
    }
    if kind == Kind::Secret {
        return Err(OutputError::Secret {
            path: p.into(),
            why: "the output is secret material, which never replaces a file".into(),
        });
    }
    if !force {
        return Err(OutputError::Exists(p.into()));
    }
    Ok(())
}

/// A file written beside its target, not yet in place.
struct Staged {
    target: PathBuf,
    tmp: tempfile::NamedTempFile,
}

fn stage_file(p: &Path, kind: Kind, bytes: &[u8]) -> Result<Staged, OutputError> {
    let dir = parent_dir(p);
    let mut tmp = tempfile::Builder::new()
        .prefix(".sei-tmp-")
        .tempfile_in(&dir)
        .map_err(io_err(p))?;
    tmp.write_all(bytes).map_err(io_err(p))?;
    tmp.as_file().sync_all().map_err(io_err(p))?;
    set_mode(tmp.as_file(), kind.mode()).map_err(io_err(p))?;
    Ok(Staged {
        target: p.into(),
        tmp,
    })
}

fn set_mode(f: &std::fs::File, mode: u32) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        f.set_permissions(std::fs::Permissions::from_mode(mode))
    }
    #[cfg(not(unix))]
    {
        let _ = (f, mode);
        Ok(())
    }
}

/// What one rename replaced, to undo it.
struct Placed {
    target: PathBuf,
    backup: Option<tempfile::TempPath>,
}

fn undo(placed: Vec<Placed>) {
    for p in placed.into_iter().rev() {
        match p.backup {
            Some(b) => {
                let _ = std::fs::rename(&b, &p.target);
                // The backup path is gone now; dropping it is a no-op.
            }
            None => {
                let _ = std::fs::remove_file(&p.target);
            }
        }
    }
}

fn commit(staged: Vec<Staged>) -> Result<(), OutputError> {
    let mut placed: Vec<Placed> = Vec::with_capacity(staged.len());
    for s in staged {
        let backup = if std::fs::symlink_metadata(&s.target).is_ok() {
            let moved = tempfile::Builder::new()
                .prefix(".sei-old-")
                .tempfile_in(parent_dir(&s.target))
                .map(|f| f.into_temp_path())
                .and_then(|b| std::fs::rename(&s.target, &b).map(|()| b));
            match moved {
                Ok(b) => Some(b),
                Err(e) => {
                    undo(placed);
                    return Err(OutputError::Io {
                        path: s.target,
                        source: e,
                    });
                }
            }
        } else {
            None
        };
        let target = s.target.clone();
        let r = match backup {
            Some(_) => s.tmp.persist(&target).map(|_| ()).map_err(|e| e.error),
            None => s
                .tmp
                .persist_noclobber(&target)
                .map(|_| ())
                .map_err(|e| e.error),
        };
        if let Err(e) = r {
            if let Some(b) = backup {
                let _ = std::fs::rename(&b, &target);
            }
            undo(placed);
            return Err(OutputError::Io {
                path: target,
                source: e,
            });
        }
        placed.push(Placed { target, backup });
    }
    // Success: the backups (the replaced files) are deleted when dropped.
    drop(placed);
    Ok(())
}

/// The files a previous run listed as its own, from the `files` array of its manifest.
fn listed_files(dir: &Path, manifest: &str) -> Option<Vec<String>> {
    let text = read_text(&dir.join(manifest), 16 << 20).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    let files = v.get("files")?.as_array()?;
    files
        .iter()
        .map(|f| {
            f.as_str()
                .filter(|s| !s.contains(['/', '\\']) && *s != ".." && *s != ".")
                .map(String::from)
        })
        .collect()
}

/// A run directory under construction: files go into [`StagedDir::path`], a temporary
/// sibling of the target, and [`StagedDir::publish`] renames it into place. Dropped
/// unpublished, it removes itself: a failed command leaves nothing behind.
pub struct StagedDir {
    target: PathBuf,
    tmp: Option<tempfile::TempDir>,
}

impl StagedDir {
    /// Checks `target` against the policy and creates the staging directory.
    ///
    /// `manifest` names the file in which the tool lists what it wrote (`summary.json`);
    /// with `force`, an existing non-empty target must hold only that manifest and the
    /// files it lists, each of a name `owned` accepts (the tool's own kinds of output:
    /// a crafted list cannot make it delete anything else). `inputs` may not lie inside
    /// the target. The target must be named (not `.` or `..`) and not a symbolic link.
    pub fn new(
        target: &Path,
        force: bool,
        manifest: &str,
        owned: &dyn Fn(&str) -> bool,
        inputs: &[&Path],
    ) -> Result<Self, OutputError> {
        let named = target.file_name().is_some_and(|n| n != "." && n != "..") && {
            let t = target.as_os_str().to_string_lossy();
            !(t.ends_with('/') || t.ends_with("/.") || t.ends_with("/..") || t == ".")
        };
        if !named {
            return Err(OutputError::WrongKind {
                path: target.into(),
                detail: "name the run directory itself (not '.', '..' or a path ending in '/')"
                    .into(),
            });
        }
        if std::fs::symlink_metadata(target).is_ok_and(|m| m.file_type().is_symlink()) {
            return Err(OutputError::WrongKind {
                path: target.into(),
                detail: "is a symbolic link; name the directory itself".into(),
            });
        }
        if let Ok(meta) = std::fs::metadata(target) {
            if !meta.is_dir() {
                return Err(OutputError::WrongKind {
                    path: target.into(),
                    detail: "exists and is not a directory".into(),
                });
            }
            let tid = identity(target);
            for i in inputs {
                if let (Some(t), Some(c)) = (&tid, identity(i)) {
                    if c.starts_with(t) {
                        return Err(OutputError::IsInput {
                            path: target.into(),
                            input: i.to_path_buf(),
                        });
                    }
                }
            }
            let entries: Vec<PathBuf> = std::fs::read_dir(target)
                .map_err(io_err(target))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .collect();
            if !entries.is_empty() {
                if !force {
                    return Err(OutputError::WrongKind {
                        path: target.into(),
                        detail: "exists and is not empty; refusing to mix two runs' files (--force replaces a previous run's directory)".into(),
                    });
                }
                let listed = listed_files(target, manifest).unwrap_or_default();
                for e in &entries {
                    let name = e.file_name().map(|n| n.to_string_lossy().into_owned());
                    let own = name.as_deref().is_some_and(|n| {
                        n == manifest || (owned(n) && listed.iter().any(|l| l == n))
                    });
                    let plain = std::fs::symlink_metadata(e).is_ok_and(|m| m.is_file());
                    if !own || !plain {
                        return Err(OutputError::Foreign {
                            dir: target.into(),
                            foreign: e.clone(),
                        });
                    }
                    if let Some(why) = secret_reason(e) {
                        return Err(OutputError::Secret {
                            path: e.clone(),
                            why,
                        });
                    }
                }
            }
        }
        let parent = parent_dir(target);
        std::fs::create_dir_all(&parent).map_err(io_err(target))?;
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "out".into());
        let tmp = tempfile::Builder::new()
            .prefix(&format!(".{name}.sei-tmp-"))
            .tempdir_in(&parent)
            .map_err(io_err(target))?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(tmp.path(), std::fs::Permissions::from_mode(0o755));
        }
        live::add(tmp.path());
        Ok(Self {
            target: target.into(),
            tmp: Some(tmp),
        })
    }

    /// Where the files go while the run is under way.
    pub fn path(&self) -> &Path {
        self.tmp.as_ref().map(|t| t.path()).unwrap_or(&self.target)
    }

    /// The directory the files will be published in.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Renames the staging directory into place (replacing the previous run's directory,
    /// which [`StagedDir::new`] checked).
    pub fn publish(mut self) -> Result<(), OutputError> {
        let Some(tmp) = self.tmp.take() else {
            return Ok(());
        };
        live::remove(tmp.path());
        let staged = tmp.keep();
        let target = self.target.clone();
        let old = if std::fs::symlink_metadata(&target).is_ok() {
            let b = tempfile::Builder::new()
                .prefix(".sei-old-")
                .tempdir_in(parent_dir(&target))
                .map_err(io_err(&target))?
                .keep();
            // Renaming a directory over an empty one replaces it.
            if let Err(e) = std::fs::rename(&target, &b) {
                let _ = std::fs::remove_dir_all(&staged);
                let _ = std::fs::remove_dir(&b);
                return Err(OutputError::Io {
                    path: target,
                    source: e,
                });
            }
            Some(b)
        } else {
            None
        };
        if let Err(e) = std::fs::rename(&staged, &target) {
            if let Some(b) = &old {
                let _ = std::fs::rename(b, &target);
            }
            let _ = std::fs::remove_dir_all(&staged);
            return Err(OutputError::Io {
                path: target,
                source: e,
            });
        }
        if let Some(b) = old {
            let _ = std::fs::remove_dir_all(b);
        }
        Ok(())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if let Some(t) = &self.tmp {
            live::remove(t.path());
        }
    }
}

/// A temporary directory that is also removed if the process is interrupted (Ctrl-C,
/// SIGTERM) before this guard is dropped: the unpacked FMUs of `sei-fmi` hold one.
#[derive(Debug)]
pub struct RemovedOnInterrupt(std::path::PathBuf);

impl RemovedOnInterrupt {
    /// Register `dir` (an existing directory this process owns).
    pub fn new(dir: &Path) -> RemovedOnInterrupt {
        live::add(dir);
        RemovedOnInterrupt(dir.to_path_buf())
    }
}

impl Drop for RemovedOnInterrupt {
    fn drop(&mut self) {
        live::remove(&self.0);
    }
}

/// The staging directories of this process, removed when it is interrupted.
mod live {
    use std::path::{Path, PathBuf};
    use std::sync::Mutex;

    static DIRS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

    pub fn add(p: &Path) {
        if let Ok(mut d) = DIRS.lock() {
            d.push(p.to_path_buf());
        }
    }

    pub fn remove(p: &Path) {
        if let Ok(mut d) = DIRS.lock() {
            d.retain(|x| x != p);
        }
    }

    pub fn clean() {
        if let Ok(d) = DIRS.lock() {
            for p in d.iter() {
                let _ = std::fs::remove_dir_all(p);
            }
        }
    }
}

/// Installs the handler that, on Ctrl-C or SIGTERM (`timeout`, a CI cancel), removes the
/// staging directories of unfinished runs and ends the process with status 130: an
/// interrupted command leaves nothing behind either.
pub fn clean_up_on_interrupt() {
    let _ = ctrlc::set_handler(|| {
        live::clean();
        std::process::exit(130);
    });
}

/// Why an input file could not be read as text.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file system refused (missing, no permission).
    #[error("cannot read: {0}")]
    Io(#[from] std::io::Error),
    /// A directory, a device or a pipe.
    #[error("cannot read: not a regular file (a directory, a device or a pipe)")]
    NotAFile,
    /// Larger than the limit.
    #[error("is {len} bytes, above the limit of {limit} bytes for an input file")]
    TooLarge { len: u64, limit: u64 },
    /// Not UTF-8.
    #[error("is not UTF-8 text (invalid byte at offset {offset})")]
    NotUtf8 { offset: usize },
}

/// Reads a text file, refusing files above `limit` bytes and text that is not UTF-8.
pub fn read_text(path: &Path, limit: u64) -> Result<String, ReadError> {
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(ReadError::NotAFile);
    }
    if meta.len() > limit {
        return Err(ReadError::TooLarge {
            len: meta.len(),
            limit,
        });
    }
    let bytes = std::fs::read(path)?;
    String::from_utf8(bytes).map_err(|e| ReadError::NotUtf8 {
        offset: e.utf8_error().valid_up_to(),
    })
}

/// Largest input file read (bytes): 256 MiB, far above any model or scenario.
pub const MAX_INPUT_BYTES: u64 = 256 << 20;

#[cfg(test)]
mod tests;

/// Writes a new file (it must not exist) through a buffered writer, flushed to disk, with
/// Unix `mode`: for the files of a [`StagedDir`], which nobody sees until it is published.
pub fn write_new(
    path: &Path,
    mode: u32,
    fill: &mut dyn FnMut(&mut dyn std::io::Write) -> std::io::Result<()>,
) -> Result<(), OutputError> {
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
        .map_err(io_err(path))?;
    {
        let mut w = std::io::BufWriter::with_capacity(1 << 16, &mut f);
        fill(&mut w).map_err(io_err(path))?;
        w.flush().map_err(io_err(path))?;
    }
    f.sync_all().map_err(io_err(path))?;
    set_mode(&f, mode).map_err(io_err(path))
}
