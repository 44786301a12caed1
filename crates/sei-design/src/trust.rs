//! From a certificate file to a trusted γ: signature, trust store, validity window.

use crate::error::{Error, Result};
use sei_cert::certificate::Verified;
use sei_cert::PublicKey;
use std::path::Path;
use time::OffsetDateTime;

pub use sei_protocol::design_file::Provenance;

/// A verified certificate and its provenance.
pub struct Trusted {
    /// γ as a number.
    pub gamma: f64,
    /// Provenance record.
    pub provenance: Provenance,
    /// The verified payload.
    pub verified: Verified,
}

/// Loads the trusted keys: `--pub` files and/or a `--trust` directory
/// ([`sei_cert::store::trust_set`]: no key, or two keys of one name, is refused).
pub fn load_keys(pubs: &[std::path::PathBuf], dir: Option<&Path>) -> Result<Vec<PublicKey>> {
    sei_cert::store::trust_set(pubs, dir).map_err(|e| Error::Input {
        path: e.path,
        detail: e.detail,
    })
}

/// Verifies a certificate file against `keys` at `now`.
pub fn verify_certificate(path: &Path, keys: &[PublicKey], now: OffsetDateTime) -> Result<Trusted> {
    let f = sei_cert::certificate::verify_file(path, keys, now).map_err(|e| match e {
        sei_cert::certificate::FileError::Read { path, detail } => Error::Input { path, detail },
        sei_cert::certificate::FileError::Refused { path, refusal } => {
            Error::Refused { path, refusal }
        }
    })?;
    let verified = f.verified;
    let p = &verified.payload;
    let provenance = Provenance {
        file: path.display().to_string(),
        sha256: f.sha256,
        issuer: p.issuer.clone(),
        key_id: p.key_id.clone(),
        product: p.product.clone(),
        gamma: p.gamma.clone(),
    };
    Ok(Trusted {
        gamma: verified.gamma,
        provenance,
        verified,
    })
}
