//! Verifying and inspecting certificates.

use crate::error::{Error, Result};
use crate::io::read_text;
use sei_cert::certificate::Verified;
use sei_cert::PublicKey;
use std::path::Path;
use time::OffsetDateTime;

/// Verifies a certificate file against trusted keys at `now`.
pub fn verify_file(path: &Path, trusted: &[PublicKey], now: OffsetDateTime) -> Result<Verified> {
    let text = read_text(path)?;
    sei_cert::verify(&text, trusted, now).map_err(|refusal| Error::Refused {
        path: path.into(),
        refusal,
    })
}

/// The payload of a certificate file, pretty-printed, without verifying it.
pub fn inspect_file(path: &Path) -> Result<String> {
    let text = read_text(path)?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| Error::Input {
        path: path.into(),
        detail: format!("malformed JSON: {e}"),
    })?;
    let p = v.get("payload").ok_or_else(|| Error::Input {
        path: path.into(),
        detail: "payload: missing".into(),
    })?;
    Ok(serde_json::to_string_pretty(p).unwrap_or_default())
}
