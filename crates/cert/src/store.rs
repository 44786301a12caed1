//! Reading public keys and trust stores from disk, with errors that name the file.

use crate::keys::PublicKey;
use std::path::{Path, PathBuf};

/// A key file that could not be read or parsed.
#[derive(Debug, thiserror::Error)]
#[error("{}: {detail}", sei_io::text::path(path))]
pub struct StoreError {
    /// The file or directory.
    pub path: PathBuf,
    /// What is wrong (names the field for parse errors).
    pub detail: String,
}

/// Reads one public key file.
pub fn read_public_key(path: &Path) -> Result<PublicKey, StoreError> {
    let err = |detail: String| StoreError {
        path: path.into(),
        detail,
    };
    let text = sei_io::output::read_text(path, 64 << 10).map_err(err)?;
    PublicKey::from_file_text(&text).map_err(|e| err(e.to_string()))
}

/// Reads every `*.pub` file of a directory (a trust store), sorted by file name. An empty
/// store is an error: it could verify nothing.
pub fn read_trust_dir(dir: &Path) -> Result<Vec<PublicKey>, StoreError> {
    let err = |detail: String| StoreError {
        path: dir.into(),
        detail,
    };
    let rd =
        std::fs::read_dir(dir).map_err(|e| err(format!("cannot read trust directory: {e}")))?;
    let mut paths: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "pub"))
        .collect();
    paths.sort();
    if paths.is_empty() {
        return Err(err("the trust directory holds no *.pub key file".into()));
    }
    paths.iter().map(|p| read_public_key(p)).collect()
}
