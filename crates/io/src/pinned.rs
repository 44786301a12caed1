//! Inputs pinned in memory: a command that must judge exactly the bytes it read first
//! (`grid-sim validate`, which runs black boxes between its checks) reads each of its
//! input files once, pins it, and from then on every read of that file in the process
//! ([`crate::output::read_text`], [`read_bytes`], the FMU archive reader) gets the pinned
//! bytes, whatever happens to the file on disk.
//!
//! A pin is found by the path's absolute form with `.` and `..` removed by name, and by its
//! canonical path (symbolic links resolved), so a file named two ways is found either way.
//! Pins live while their [`Pins`] does; two sessions pinning one file share the first
//! pinned bytes.

use std::collections::HashMap;
use std::path::{Component, Path, PathBuf};
use std::sync::{Arc, Mutex};

struct Pin {
    bytes: Arc<[u8]>,
    holders: usize,
}

static PINS: Mutex<Option<HashMap<PathBuf, Pin>>> = Mutex::new(None);

/// `p` absolute, with `.` and `..` removed by name.
fn lexical(p: &Path) -> PathBuf {
    let abs = std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            c => out.push(c),
        }
    }
    out
}

/// The keys a path is found by.
fn keys(p: &Path) -> Vec<PathBuf> {
    let mut k = vec![lexical(p)];
    if let Ok(c) = std::fs::canonicalize(p) {
        if c != k[0] {
            k.push(c);
        }
    }
    k
}

/// The pinned bytes of `path`, if a session pinned it.
pub fn get(path: &Path) -> Option<Arc<[u8]>> {
    let pins = PINS.lock().ok()?;
    let map = pins.as_ref()?;
    let hit = |k: &PathBuf| map.get(k).map(|p| p.bytes.clone());
    hit(&lexical(path)).or_else(|| std::fs::canonicalize(path).ok().as_ref().and_then(hit))
}

/// A session's pins, released when it is dropped.
#[derive(Default)]
pub struct Pins {
    keys: Vec<PathBuf>,
}

impl Pins {
    /// No pins yet.
    pub fn new() -> Pins {
        Pins::default()
    }

    /// Whether this session pinned `path`.
    pub fn holds(&self, path: &Path) -> bool {
        self.keys.contains(&lexical(path))
    }

    /// Reads the regular file `path` (at most `limit` bytes) once and pins it; its bytes
    /// (the first pinned, if another session holds the file). Pinning a file twice in one
    /// session returns the bytes of the first time.
    pub fn pin(&mut self, path: &Path, limit: u64) -> Result<Arc<[u8]>, crate::output::ReadError> {
        if self.holds(path) {
            if let Some(b) = get(path) {
                return Ok(b);
            }
        }
        if let Some(b) = get(path) {
            self.hold(path, b.clone());
            return Ok(b);
        }
        let bytes: Arc<[u8]> = read_disk(path, limit)?.into();
        self.hold(path, bytes.clone());
        Ok(get(path).unwrap_or(bytes))
    }

    fn hold(&mut self, path: &Path, bytes: Arc<[u8]>) {
        let Ok(mut pins) = PINS.lock() else {
            return;
        };
        let map = pins.get_or_insert_with(HashMap::new);
        for k in keys(path) {
            if self.keys.contains(&k) {
                continue;
            }
            map.entry(k.clone())
                .and_modify(|p| p.holders += 1)
                .or_insert(Pin {
                    bytes: bytes.clone(),
                    holders: 1,
                });
            self.keys.push(k);
        }
    }
}

impl Drop for Pins {
    fn drop(&mut self) {
        let Ok(mut pins) = PINS.lock() else {
            return;
        };
        let Some(map) = pins.as_mut() else {
            return;
        };
        for k in &self.keys {
            if let Some(p) = map.get_mut(k) {
                p.holders -= 1;
                if p.holders == 0 {
                    map.remove(k);
                }
            }
        }
    }
}

/// A regular file's bytes from disk, at most `limit` (checked before reading: a FIFO would
/// block, a device read without end).
fn read_disk(path: &Path, limit: u64) -> Result<Vec<u8>, crate::output::ReadError> {
    use crate::output::ReadError;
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
    Ok(std::fs::read(path)?)
}

/// A file's bytes: pinned, else from disk (a regular file of at most `limit` bytes).
pub fn read_bytes(path: &Path, limit: u64) -> Result<Arc<[u8]>, crate::output::ReadError> {
    match get(path) {
        Some(b) if b.len() as u64 > limit => Err(crate::output::ReadError::TooLarge {
            len: b.len() as u64,
            limit,
        }),
        Some(b) => Ok(b),
        None => Ok(read_disk(path, limit)?.into()),
    }
}
