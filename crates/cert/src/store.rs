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
    let text = sei_io::output::read_text(path, 64 << 10).map_err(|e| err(e.to_string()))?;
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
    let keys: Vec<PublicKey> = paths
        .iter()
        .map(|p| read_public_key(p))
        .collect::<Result<_, _>>()?;
    for (p, k) in paths.iter().zip(&keys) {
        if p.file_stem().is_some_and(|s| s != k.name.as_str()) {
            return Err(StoreError {
                path: p.clone(),
                detail: format!(
                    "name: the key is named \"{}\"; in a trust directory NAME.pub holds the key of NAME",
                    k.name
                ),
            });
        }
    }
    Ok(keys)
}

/// The trusted keys of a command: key files and/or a trust directory. Refused: no key at
/// all, and two different keys of one name (a certificate's issuer is the name of the key
/// that signed it, so two keys of one name would let either issue for the other).
pub fn trust_set(files: &[PathBuf], dir: Option<&Path>) -> Result<Vec<PublicKey>, StoreError> {
    let mut keys = Vec::new();
    let mut origin = Vec::new();
    for p in files {
        keys.push(read_public_key(p)?);
        origin.push(p.clone());
    }
    if let Some(d) = dir {
        let more = read_trust_dir(d)?;
        origin.extend(std::iter::repeat_n(d.to_path_buf(), more.len()));
        keys.extend(more);
    }
    if keys.is_empty() {
        return Err(StoreError {
            path: PathBuf::from("--pub/--trust"),
            detail: "no trusted key given".into(),
        });
    }
    for (i, k) in keys.iter().enumerate() {
        if let Some(j) = keys[..i]
            .iter()
            .position(|o| o.name == k.name && o.key_id != k.key_id)
        {
            return Err(StoreError {
                path: origin[i].clone(),
                detail: format!(
                    "two different trusted keys are named \"{}\" (the other is in {}); an issuer has one key in a trust set",
                    k.name,
                    sei_io::text::path(&origin[j])
                ),
            });
        }
    }
    Ok(keys)
}
