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
//!
//! Concurrency: the checks are made when the command starts and the renames at its end,
//! so another process (a second run of the same command, a user) may create or replace a
//! target in between. Publication holds the policy anyway:
//!
//! - A target that was absent when it was checked, and every secret ([`Kind::Secret`])
//!   whatever `--force` says, is placed with `renameat2(RENAME_NOREPLACE)` (on a file
//!   system that does not support it, `link(2)` and `unlink(2)` for a file, and for a
//!   directory an exclusive `mkdir(2)` that the staged directory then replaces only while it
//!   is empty). If anything appeared at the target, the command fails with
//!   [`OutputError::Exists`] (exit 5) and the other file or directory is left as it is.
//!   Of two commands racing for one output, exactly one succeeds.
//! - With `--force` (and for a run directory that was empty when it was checked, which
//!   needs no `--force`), only the file or directory that was checked (its device and
//!   inode, recorded by the first check) is replaced: the identity is verified again just
//!   before the swap, which is one `renameat2(RENAME_EXCHANGE)`, and verified once more on
//!   what the swap took out; anything else at the target is swapped back and the command
//!   fails with [`OutputError::Exists`]. A replaced run directory is deleted file by
//!   file, only the files its check accepted; a file that appeared in it since is kept.
//! - Undoing a partial publication removes or restores only what this process placed
//!   (device and inode checked before each removal).
//! - Staging files and directories are named `.sei-` and 8 random characters, in the
//!   target's directory, so any target name the file system accepts can be published.
//!
//! What this does not cover: between the last identity check and the removal in an undo
//! there is a window of a few system calls, and a process that holds a directory open may
//! still write into a replaced run directory before it is deleted (the file it writes is
//! then kept, the directory with it). On a file system without `RENAME_EXCHANGE`,
//! `--force` moves the checked target aside and then places the new one: for that moment
//! the target is absent, and if something is created there in it, the command fails and
//! the moved file or directory is left under its `.sei-` name.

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

/// What a check saw at a target: nothing, or the file or directory (device and inode)
/// that `--force` may replace.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Seen {
    Absent,
    Node(Node),
}

/// The identity of a file or directory: device and inode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Node {
    dev: u64,
    ino: u64,
}

impl Node {
    fn of(meta: &std::fs::Metadata) -> Node {
        #[cfg(unix)]
        {
            use std::os::unix::fs::MetadataExt;
            Node {
                dev: meta.dev(),
                ino: meta.ino(),
            }
        }
        #[cfg(not(unix))]
        {
            let _ = meta;
            Node { dev: 0, ino: 0 }
        }
    }

    /// The identity of what is at `p` (not following a symbolic link), if anything.
    fn at(p: &Path) -> Option<Node> {
        std::fs::symlink_metadata(p).ok().map(|m| Node::of(&m))
    }
}

/// The outputs a command will write, checked against the policy before any work is done
/// and published together at the end.
#[derive(Clone, Debug)]
pub struct Plan {
    force: bool,
    inputs: Vec<PathBuf>,
    outputs: Vec<(PathBuf, Kind)>,
    /// What the first [`Plan::check`] saw at each output: `--force` replaces only that.
    seen: std::sync::OnceLock<Vec<Seen>>,
}

impl Plan {
    /// A plan; `force` allows replacing existing non-secret files.
    pub fn new(force: bool) -> Self {
        Self {
            force,
            inputs: Vec::new(),
            outputs: Vec::new(),
            seen: std::sync::OnceLock::new(),
        }
    }

    /// Declares an input of the command.
    pub fn input(mut self, p: &Path) -> Self {
        self.inputs.push(p.to_path_buf());
        self.seen = std::sync::OnceLock::new();
        self
    }

    /// Declares every file of a directory as an input (a trust directory).
    pub fn input_dir(mut self, d: &Path) -> Self {
        self.inputs.push(d.to_path_buf());
        if let Ok(rd) = std::fs::read_dir(d) {
            self.inputs
                .extend(rd.filter_map(|e| e.ok().map(|e| e.path())));
        }
        self.seen = std::sync::OnceLock::new();
        self
    }

    /// Declares an output of the command.
    pub fn output(mut self, p: &Path, kind: Kind) -> Self {
        self.outputs.push((p.to_path_buf(), kind));
        self.seen = std::sync::OnceLock::new();
        self
    }

    /// The declared outputs, in order.
    pub fn outputs(&self) -> impl Iterator<Item = &Path> {
        self.outputs.iter().map(|(p, _)| p.as_path())
    }

    /// Checks every rule of the policy; writes nothing. The first check records what is
    /// at each output (nothing, or the file `--force` will replace); a later check (the
    /// one [`Plan::publish`] makes) refuses with [`OutputError::Exists`] an output where
    /// something else has appeared since.
    pub fn check(&self) -> Result<(), OutputError> {
        self.checked().map(|_| ())
    }

    /// [`Plan::check`], returning what each output may replace when it is placed.
    fn checked(&self) -> Result<Vec<Seen>, OutputError> {
        let inputs: Vec<(PathBuf, &PathBuf)> = self
            .inputs
            .iter()
            .filter_map(|p| identity(p).map(|c| (c, p)))
            .collect();
        let mut seen: Vec<PathBuf> = Vec::new();
        let mut now = Vec::with_capacity(self.outputs.len());
        let first = self.seen.get();
        for (i, (p, kind)) in self.outputs.iter().enumerate() {
            // Something appeared where the first check saw nothing: another process's
            // output (or a user's file), whatever it is.
            if first.is_some_and(|f| f.get(i) == Some(&Seen::Absent))
                && std::fs::symlink_metadata(p).is_ok()
            {
                return Err(OutputError::Exists(p.clone()));
            }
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
            now.push(check_target(p, *kind, self.force)?);
        }
        let first = self.seen.get_or_init(|| now.clone());
        now.iter()
            .zip(first)
            .zip(&self.outputs)
            .map(|((now, first), (p, _))| match (now, first) {
                // Gone since the first check: placed as a new file.
                (Seen::Absent, _) => Ok(Seen::Absent),
                (now, first) if now == first => Ok(*now),
                // Appeared or replaced since the first check: not the file checked.
                _ => Err(OutputError::Exists(p.clone())),
            })
            .collect()
    }

    /// Checks the plan again and publishes `contents[i]` at the i-th output, all or none.
    pub fn publish(&self, contents: &[&[u8]]) -> Result<(), OutputError> {
        let seen = self.checked()?;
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
        for (((p, kind), bytes), seen) in self.outputs.iter().zip(contents).zip(seen) {
            // A secret never replaces anything, whatever the check saw.
            let seen = if *kind == Kind::Secret {
                Seen::Absent
            } else {
                seen
            };
            staged.push(stage_file(p, *kind, bytes, seen)?);
        }
        commit(staged)
    }
}

/// The checks on one file target; what it may replace.
fn check_target(p: &Path, kind: Kind, force: bool) -> Result<Seen, OutputError> {
    let Ok(meta) = std::fs::symlink_metadata(p) else {
        return Ok(Seen::Absent);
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
    Ok(Seen::Node(Node::of(&meta)))
}

/// A path this process created; removed (a file, or an empty directory) when dropped
/// unless it was disarmed.
struct Temp(Option<PathBuf>);

impl Temp {
    fn path(&self) -> &Path {
        self.0.as_deref().unwrap_or(Path::new(""))
    }

    fn disarm(mut self) {
        self.0 = None;
    }
}

impl Drop for Temp {
    fn drop(&mut self) {
        if let Some(p) = self.0.take() {
            if std::fs::symlink_metadata(&p).is_ok_and(|m| m.is_dir()) {
                let _ = std::fs::remove_dir(&p);
            } else {
                let _ = std::fs::remove_file(&p);
            }
        }
    }
}

/// The prefix of every staging name: `.sei-` and 8 random characters, short enough that
/// any target name the file system accepts can be staged beside.
const STAGING_PREFIX: &str = ".sei-";
const STAGING_RANDOM: usize = 8;

/// A fresh name beside `target`, reserved by an empty file (`dir`: an empty directory)
/// that a rename onto it replaces: something moved aside lands on nobody else's file.
fn aside_name(target: &Path, dir: bool) -> std::io::Result<Temp> {
    let parent = parent_dir(target);
    let mut b = tempfile::Builder::new();
    b.prefix(STAGING_PREFIX).rand_bytes(STAGING_RANDOM);
    let p = if dir {
        b.tempdir_in(&parent)?.keep()
    } else {
        b.tempfile_in(&parent)?
            .into_temp_path()
            .keep()
            .map_err(|e| e.error)?
    };
    Ok(Temp(Some(p)))
}

/// A file written beside its target, not yet in place.
struct Staged {
    target: PathBuf,
    tmp: Temp,
    /// The staged file's identity (a rename keeps it).
    node: Node,
    /// What the target may hold when the file is placed.
    seen: Seen,
}

fn stage_file(p: &Path, kind: Kind, bytes: &[u8], seen: Seen) -> Result<Staged, OutputError> {
    let dir = parent_dir(p);
    let mut tmp = tempfile::Builder::new()
        .prefix(STAGING_PREFIX)
        .rand_bytes(STAGING_RANDOM)
        .tempfile_in(&dir)
        .map_err(io_err(p))?;
    tmp.write_all(bytes).map_err(io_err(p))?;
    tmp.as_file().sync_all().map_err(io_err(p))?;
    set_mode(tmp.as_file(), kind.mode()).map_err(io_err(p))?;
    let node = Node::of(&tmp.as_file().metadata().map_err(io_err(p))?);
    let path = tmp.into_temp_path().keep().map_err(|e| OutputError::Io {
        path: p.into(),
        source: e.error,
    })?;
    Ok(Staged {
        target: p.into(),
        tmp: Temp(Some(path)),
        node,
        seen,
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

/// The renames publication is made of.
mod rename {
    use std::path::Path;

    #[cfg(test)]
    thread_local! {
        /// Tests: behave as on a file system without `renameat2` flags.
        pub static UNSUPPORTED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    }

    fn unsupported() -> std::io::Error {
        std::io::Error::from(std::io::ErrorKind::Unsupported)
    }

    /// `renameat2` with `flags`; `Unsupported` when the file system or the kernel does
    /// not support them.
    #[cfg(target_os = "linux")]
    fn renameat2(from: &Path, to: &Path, flags: libc::c_uint) -> std::io::Result<()> {
        use std::os::unix::ffi::OsStrExt;
        #[cfg(test)]
        {
            if UNSUPPORTED.with(|u| u.get()) {
                return Err(unsupported());
            }
        }
        let cstr = |p: &Path| {
            std::ffi::CString::new(p.as_os_str().as_bytes())
                .map_err(|_| std::io::Error::from(std::io::ErrorKind::InvalidInput))
        };
        let (f, t) = (cstr(from)?, cstr(to)?);
        // SAFETY: two valid NUL-terminated paths, relative to the working directory.
        let r = unsafe {
            libc::renameat2(
                libc::AT_FDCWD,
                f.as_ptr(),
                libc::AT_FDCWD,
                t.as_ptr(),
                flags,
            )
        };
        if r == 0 {
            return Ok(());
        }
        let e = std::io::Error::last_os_error();
        match e.raw_os_error() {
            Some(libc::EINVAL) | Some(libc::ENOSYS) => Err(unsupported()),
            _ => Err(e),
        }
    }

    #[cfg(not(target_os = "linux"))]
    fn renameat2(_: &Path, _: &Path, _: u32) -> std::io::Result<()> {
        Err(unsupported())
    }

    #[cfg(target_os = "linux")]
    const NOREPLACE: libc::c_uint = libc::RENAME_NOREPLACE;
    #[cfg(target_os = "linux")]
    const EXCHANGE: libc::c_uint = libc::RENAME_EXCHANGE;
    #[cfg(not(target_os = "linux"))]
    const NOREPLACE: u32 = 1;
    #[cfg(not(target_os = "linux"))]
    const EXCHANGE: u32 = 2;

    /// Renames the file `from` to `to`, which must not exist (`AlreadyExists` otherwise).
    pub fn file_noreplace(from: &Path, to: &Path) -> std::io::Result<()> {
        match renameat2(from, to, NOREPLACE) {
            Err(e) if e.kind() == std::io::ErrorKind::Unsupported => {
                // link(2) fails if `to` exists: also no-replace.
                std::fs::hard_link(from, to)?;
                std::fs::remove_file(from)
            }
            r => r,
        }
    }

    /// Renames the directory `from` to `to`, which must not exist (`AlreadyExists`
    /// otherwise; on a file system without `renameat2` flags, an empty directory created
    /// at `to` in the meantime may be replaced, never one that holds anything).
    pub fn dir_noreplace(from: &Path, to: &Path) -> std::io::Result<()> {
        match renameat2(from, to, NOREPLACE) {
            Err(e) if e.kind() == std::io::ErrorKind::Unsupported => {
                // mkdir(2) is exclusive; a rename replaces that directory only while it is
                // empty (ENOTEMPTY or EEXIST otherwise).
                std::fs::create_dir(to)?;
                std::fs::rename(from, to).map_err(|e| {
                    let _ = std::fs::remove_dir(to);
                    if e.kind() == std::io::ErrorKind::DirectoryNotEmpty {
                        std::io::Error::from(std::io::ErrorKind::AlreadyExists)
                    } else {
                        e
                    }
                })
            }
            r => r,
        }
    }

    /// Swaps `a` and `b` atomically (`Unsupported` where the file system cannot).
    pub fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
        renameat2(a, b, EXCHANGE)
    }
}

/// Places a staged file at its target, replacing nothing: `Exists` if anything is there.
fn place_new(tmp: &Path, target: &Path) -> Result<(), OutputError> {
    rename::file_noreplace(tmp, target).map_err(|e| {
        if e.kind() == std::io::ErrorKind::AlreadyExists {
            OutputError::Exists(target.into())
        } else {
            OutputError::Io {
                path: target.into(),
                source: e,
            }
        }
    })
}

/// One placed file, to undo it: the target holds `node` (the staged file); `backup`, if
/// any, holds the file it replaced.
struct Placed {
    target: PathBuf,
    node: Node,
    backup: Option<Temp>,
}

/// Places `s`, replacing at most the file its check saw.
fn place(s: Staged) -> Result<Placed, OutputError> {
    let Staged {
        target,
        tmp,
        node,
        seen,
    } = s;
    let Seen::Node(checked) = seen else {
        place_new(tmp.path(), &target)?;
        tmp.disarm();
        return Ok(Placed {
            target,
            node,
            backup: None,
        });
    };
    // --force: verify the identity again right before the swap.
    match Node::at(&target) {
        None => {
            place_new(tmp.path(), &target)?;
            tmp.disarm();
            return Ok(Placed {
                target,
                node,
                backup: None,
            });
        }
        Some(n) if n != checked => return Err(OutputError::Exists(target)),
        Some(_) => {}
    }
    match rename::exchange(tmp.path(), &target) {
        Ok(()) => {
            // `tmp` holds what the swap took out: the checked file, or it goes back.
            if Node::at(tmp.path()) != Some(checked) {
                let _ = rename::exchange(tmp.path(), &target);
                if Node::at(tmp.path()) != Some(node) {
                    // Not ours any more either: leave it where it is.
                    tmp.disarm();
                }
                return Err(OutputError::Exists(target));
            }
            Ok(Placed {
                target,
                node,
                backup: Some(tmp),
            })
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound && Node::at(&target).is_none() => {
            place_new(tmp.path(), &target)?;
            tmp.disarm();
            Ok(Placed {
                target,
                node,
                backup: None,
            })
        }
        Err(e) if e.kind() == std::io::ErrorKind::Unsupported => {
            // Move whatever is at the target aside (nothing is lost), keep it only if it is
            // the checked file, then place the new one.
            let aside = aside_name(&target, false).map_err(io_err(&target))?;
            std::fs::rename(&target, aside.path()).map_err(io_err(&target))?;
            if Node::at(aside.path()) != Some(checked) {
                if rename::file_noreplace(aside.path(), &target).is_err() {
                    aside.disarm();
                }
                return Err(OutputError::Exists(target));
            }
            if let Err(e) = place_new(tmp.path(), &target) {
                if rename::file_noreplace(aside.path(), &target).is_err() {
                    aside.disarm();
                }
                return Err(e);
            }
            tmp.disarm();
            Ok(Placed {
                target,
                node,
                backup: Some(aside),
            })
        }
        Err(e) => Err(OutputError::Io {
            path: target,
            source: e,
        }),
    }
}

/// Undoes placed files, newest first, touching only a target that still holds the file
/// this process placed there.
fn undo(placed: Vec<Placed>) {
    for p in placed.into_iter().rev() {
        if Node::at(&p.target) != Some(p.node) {
            // Someone else's file now: left alone (and the replaced file with it).
            if let Some(b) = p.backup {
                b.disarm();
            }
            continue;
        }
        match p.backup {
            Some(b) => {
                // Put the replaced file back; `b` then holds ours, removed on drop.
                if rename::exchange(b.path(), &p.target).is_err() {
                    // Without the swap: a plain rename over our own file, and the replaced
                    // file is kept where it is if even that fails.
                    let _ = std::fs::rename(b.path(), &p.target);
                    b.disarm();
                }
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
        match place(s) {
            Ok(p) => placed.push(p),
            Err(e) => {
                // The staged files not yet placed are removed when the iterator is dropped.
                undo(placed);
                return Err(e);
            }
        }
    }
    // Success: the backups (the replaced files) are removed when dropped.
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
    /// The staging directory's identity.
    node: Node,
    /// What [`StagedDir::new`] saw at the target: nothing, or the directory it may replace.
    seen: Seen,
    /// The names of the files of that directory its check accepted as the tool's own.
    accepted: Vec<String>,
}

impl StagedDir {
    /// Checks `target` against the policy and creates the staging directory.
    ///
    /// `manifest` names the file in which the tool lists what it wrote (`summary.json`);
    /// with `force`, an existing non-empty target must hold only that manifest and the
    /// files it lists, each of a name `owned` accepts (the tool's own kinds of output:
    /// a crafted list cannot make it delete anything else). `inputs` may not lie inside
    /// the target. The target must be named (not `.` or `..`) and not a symbolic link.
    /// The directory found here (its device and inode) is the only one
    /// [`StagedDir::publish`] may replace.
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
        let mut seen = Seen::Absent;
        let mut accepted = Vec::new();
        if let Ok(meta) = std::fs::symlink_metadata(target) {
            if !meta.is_dir() {
                return Err(OutputError::WrongKind {
                    path: target.into(),
                    detail: "exists and is not a directory".into(),
                });
            }
            seen = Seen::Node(Node::of(&meta));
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
                    accepted.extend(name);
                }
            }
        }
        let parent = parent_dir(target);
        std::fs::create_dir_all(&parent).map_err(io_err(target))?;
        let tmp = tempfile::Builder::new()
            .prefix(STAGING_PREFIX)
            .rand_bytes(STAGING_RANDOM)
            .tempdir_in(&parent)
            .map_err(io_err(target))?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let _ = std::fs::set_permissions(tmp.path(), std::fs::Permissions::from_mode(0o755));
        }
        let node = Node::at(tmp.path()).ok_or_else(|| OutputError::Io {
            path: target.into(),
            source: std::io::Error::new(
                std::io::ErrorKind::NotFound,
                "the staging directory vanished",
            ),
        })?;
        live::add(tmp.path());
        Ok(Self {
            target: target.into(),
            tmp: Some(tmp),
            node,
            seen,
            accepted,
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

    /// The files of `old` (the directory taken out of the target) to delete: each one
    /// [`StagedDir::new`] accepted, still a plain file and not a secret. Anything else
    /// there is [`OutputError::Foreign`].
    fn still_own(&self, old: &Path) -> Result<Vec<PathBuf>, OutputError> {
        let mut files = Vec::new();
        for e in std::fs::read_dir(old).map_err(io_err(&self.target))? {
            let e = e.map_err(io_err(&self.target))?;
            let name = e.file_name().to_string_lossy().into_owned();
            let foreign = || OutputError::Foreign {
                dir: self.target.clone(),
                foreign: self.target.join(e.file_name()),
            };
            if !self.accepted.contains(&name) {
                return Err(foreign());
            }
            if !std::fs::symlink_metadata(e.path()).is_ok_and(|m| m.is_file()) {
                return Err(foreign());
            }
            if let Some(why) = secret_reason(&e.path()) {
                return Err(OutputError::Secret {
                    path: self.target.join(e.file_name()),
                    why,
                });
            }
            files.push(e.path());
        }
        Ok(files)
    }

    /// Removes the staging directory `staged` after a failed publication, if it is still
    /// this process's directory.
    fn discard(&self, staged: &Path) {
        if Node::at(staged) == Some(self.node) {
            let _ = std::fs::remove_dir_all(staged);
        }
    }

    /// Renames the staging directory into place. Without a directory at the target when
    /// [`StagedDir::new`] checked it, nothing is replaced: a directory (or anything) that
    /// appeared since makes it fail with [`OutputError::Exists`] and is left as it is.
    /// Otherwise only the directory that was checked is replaced (swapped out in one
    /// step, its identity verified before and after), and of it only the files the check
    /// accepted are deleted.
    pub fn publish(mut self) -> Result<(), OutputError> {
        let Some(tmp) = self.tmp.take() else {
            return Ok(());
        };
        live::remove(tmp.path());
        let staged = tmp.keep();
        let target = self.target.clone();
        let exists = |e: std::io::Error| {
            if e.kind() == std::io::ErrorKind::AlreadyExists {
                OutputError::Exists(target.clone())
            } else {
                OutputError::Io {
                    path: target.clone(),
                    source: e,
                }
            }
        };
        let place_new = |this: &Self| match rename::dir_noreplace(&staged, &target) {
            Ok(()) => Ok(()),
            Err(e) => {
                this.discard(&staged);
                Err(exists(e))
            }
        };
        let Seen::Node(checked) = self.seen else {
            return place_new(&self);
        };
        // Verify the identity again right before the swap.
        match Node::at(&target) {
            None => return place_new(&self),
            Some(n) if n != checked => {
                self.discard(&staged);
                return Err(OutputError::Exists(target.clone()));
            }
            Some(_) => {}
        }
        match rename::exchange(&staged, &target) {
            Ok(()) => {
                // `staged` holds what the swap took out: the checked directory, holding
                // only what the check accepted, or it goes back.
                let verdict = if Node::at(&staged) == Some(checked) {
                    self.still_own(&staged)
                } else {
                    Err(OutputError::Exists(target.clone()))
                };
                match verdict {
                    Ok(files) => {
                        remove_old(&staged, &files);
                        Ok(())
                    }
                    Err(e) => {
                        let _ = rename::exchange(&staged, &target);
                        self.discard(&staged);
                        Err(e)
                    }
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound && Node::at(&target).is_none() => {
                place_new(&self)
            }
            Err(e) if e.kind() == std::io::ErrorKind::Unsupported => {
                // Move the target aside (onto a reserved empty directory), keep it only if
                // it is the checked directory, then place the new one.
                let aside = match aside_name(&target, true) {
                    Ok(a) => a,
                    Err(e) => {
                        self.discard(&staged);
                        return Err(io_err(&target)(e));
                    }
                };
                if let Err(e) = std::fs::rename(&target, aside.path()) {
                    self.discard(&staged);
                    return Err(io_err(&target)(e));
                }
                let verdict = if Node::at(aside.path()) == Some(checked) {
                    self.still_own(aside.path())
                } else {
                    Err(OutputError::Exists(target.clone()))
                };
                let files = match verdict {
                    Ok(files) => files,
                    Err(e) => {
                        if rename::dir_noreplace(aside.path(), &target).is_err() {
                            aside.disarm();
                        }
                        self.discard(&staged);
                        return Err(e);
                    }
                };
                if let Err(e) = rename::dir_noreplace(&staged, &target) {
                    if rename::dir_noreplace(aside.path(), &target).is_err() {
                        aside.disarm();
                    }
                    self.discard(&staged);
                    return Err(exists(e));
                }
                remove_old(aside.path(), &files);
                // `aside` is removed on drop if it is empty now.
                Ok(())
            }
            Err(e) => {
                self.discard(&staged);
                Err(io_err(&target)(e))
            }
        }
    }
}

/// Deletes a replaced run directory: `files` (what its check accepted), then the
/// directory if that left it empty. A file that appeared in it since is kept, and the
/// directory with it.
fn remove_old(dir: &Path, files: &[PathBuf]) {
    for f in files {
        let _ = std::fs::remove_file(f);
    }
    let _ = std::fs::remove_dir(dir);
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

/// Reads a text file (its pinned bytes if a session pinned it, [`crate::pinned`]), refusing
/// files above `limit` bytes and text that is not UTF-8.
pub fn read_text(path: &Path, limit: u64) -> Result<String, ReadError> {
    let bytes = crate::pinned::read_bytes(path, limit)?;
    String::from_utf8(bytes.to_vec()).map_err(|e| ReadError::NotUtf8 {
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
