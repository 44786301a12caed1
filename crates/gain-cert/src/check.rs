//! Verifying and inspecting certificates.

use crate::error::{Error, Result};
use crate::io::read_text;
use sei_cert::certificate::Verified;
use sei_cert::PublicKey;
use std::path::Path;
use time::OffsetDateTime;

/// Verifies a certificate file against trusted keys at `now`.
pub fn verify_file(path: &Path, trusted: &[PublicKey], now: OffsetDateTime) -> Result<Verified> {
    Ok(sei_cert::certificate::verify_file(path, trusted, now)?.verified)
}

/// The payload of a certificate file, pretty-printed, without verifying it.
pub fn inspect_file(path: &Path) -> Result<String> {
    let text = read_text(path)?;
    let v = sei_io::json::value(&text).map_err(|e| Error::Input {
        path: path.into(),
        detail: e.to_string(),
    })?;
    let p = v.get("payload").ok_or_else(|| Error::Input {
        path: path.into(),
        detail: "payload: missing".into(),
    })?;
    Ok(sei_io::text::json(p))
}
