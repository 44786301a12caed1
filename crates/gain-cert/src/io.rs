//! File input and output with errors that name the file and the field.

use crate::error::{Error, Result};
use sei_cert::files::{write_atomic, Overwrite};
use sei_cert::{PublicKey, SecretKey};
use sei_numerics::model_file::{parse_models, NamedModel};
use std::path::Path;

/// Reads a whole file.
pub fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| Error::Read {
        path: path.into(),
        source,
    })
}

/// Reads an LTI model file (one model or an array of models).
pub fn read_models(path: &Path, max_states: usize) -> Result<Vec<NamedModel>> {
    let text = read_text(path)?;
    parse_models(&text, max_states).map_err(|e| match e {
        sei_numerics::NumericsError::TooLarge { .. } => Error::Model {
            path: path.into(),
            detail: e.to_string(),
        },
        _ => Error::Input {
            path: path.into(),
            detail: e.to_string(),
        },
    })
}

/// Reads an IBR parameter file.
pub fn read_ibr(path: &Path) -> Result<sei_ibr::IbrParams> {
    let text = read_text(path)?;
    sei_ibr::parse_ibr(&text).map_err(|e| Error::Input {
        path: path.into(),
        detail: e.to_string(),
    })
}

/// Reads a secret key file.
pub fn read_secret_key(path: &Path) -> Result<SecretKey> {
    let text = read_text(path)?;
    SecretKey::from_file_text(&text).map_err(|e| Error::Input {
        path: path.into(),
        detail: e.to_string(),
    })
}

/// Reads a public key file.
pub fn read_public_key(path: &Path) -> Result<PublicKey> {
    sei_cert::store::read_public_key(path).map_err(|e| Error::Input {
        path: e.path,
        detail: e.detail,
    })
}

/// Reads every `*.pub` file of a directory (a trust store).
pub fn read_trust_dir(dir: &Path) -> Result<Vec<PublicKey>> {
    sei_cert::store::read_trust_dir(dir).map_err(|e| Error::Input {
        path: e.path,
        detail: e.detail,
    })
}

/// Writes a file atomically (mode 0644), replacing any previous one.
pub fn write_public(path: &Path, text: &str) -> Result<()> {
    write_atomic(path, text.as_bytes(), 0o644, Overwrite::Replace).map_err(|source| Error::Write {
        path: path.into(),
        source,
    })
}

/// Writes a secret file atomically with mode 0600, refusing to overwrite.
pub fn write_secret(path: &Path, text: &str) -> Result<()> {
    write_atomic(path, text.as_bytes(), 0o600, Overwrite::Refuse).map_err(|source| Error::Write {
        path: path.into(),
        source,
    })
}

/// Writes a private (0600) file atomically, replacing any previous one.
pub fn write_private(path: &Path, text: &str) -> Result<()> {
    write_atomic(path, text.as_bytes(), 0o600, Overwrite::Replace).map_err(|source| Error::Write {
        path: path.into(),
        source,
    })
}
