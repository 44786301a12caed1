//! Signed L2-gain certificates shared by `gain-cert` (issuer) and `sei-design` (verifier).
//!
//! | module | concept |
//! |---|---|
//! | [`jcs`] | RFC 8785 canonical JSON: the exact bytes that are signed |
//! | [`keys`] | Ed25519 key files and key ids |
//! | [`commitment`] | salted SHA-256 commitment to the private model |
//! | [`certificate`] | payload, signing, verification with reasons |
//! | [`files`] | atomic writes with Unix modes |
//! | [`store`] | public key files and trust directories on disk |

pub mod certificate;
pub mod commitment;
pub mod jcs;
pub mod keys;
pub mod store;
pub mod test_vector;

pub use certificate::{sign, verify, Payload, Verified, FORMAT};
pub use keys::{PublicKey, SecretKey};

/// Errors of building or reading certificate material.
#[derive(Debug, thiserror::Error)]
pub enum CertError {
    /// A key file is malformed or of the wrong type.
    #[error("{}{detail}", if field.is_empty() { String::new() } else { format!("{field}: ") })]
    Key { field: String, detail: String },
    /// A certificate field is invalid.
    #[error("{field}: {detail}")]
    Field { field: String, detail: String },
    /// The OS random source failed.
    #[error("random source: {0}")]
    Random(String),
}

/// Why a certificate is refused. Every refusal has a reason a user can act on; text taken
/// from the certificate is shown with control characters escaped ([`sei_io::text::safe`]).
#[derive(Debug, thiserror::Error, Clone, PartialEq, Eq)]
pub enum Refusal {
    /// Not a certificate at all (bad JSON or structure).
    #[error("malformed certificate: {}", safe(.0))]
    Malformed(String),
    /// Signed by a key that is not trusted.
    #[error("signed by an unknown key (key id {}); it is not in the trusted keys", safe(.0))]
    UnknownKey(String),
    /// The signature does not match the content: the certificate was altered.
    #[error("signature does not match the content: the certificate was altered or corrupted")]
    BadSignature,
    /// Authentic but of a format version this tool does not know.
    #[error("unsupported certificate format \"{}\" (this tool reads {FORMAT})", safe(.0))]
    UnsupportedFormat(String),
    /// Authentic, but a signed field holds a value this verifier does not support.
    #[error(
        "payload.{field}: \"{}\" is not supported (this tool accepts {expected})",
        safe(value)
    )]
    Unsupported {
        field: &'static str,
        value: String,
        expected: String,
    },
    /// The payload names another issuer than the trusted key that signed it.
    #[error("payload.issuer: \"{}\" is not the name of the key that signed it (\"{}\"); a key may only sign for its own issuer", safe(issuer), safe(key_name))]
    IssuerMismatch { issuer: String, key_name: String },
    /// γ is not a finite positive number.
    #[error("gamma \"{}\" is not a finite positive number", safe(.0))]
    InvalidGamma(String),
    /// Past its expiry time.
    #[error("expired at {}", safe(.0))]
    Expired(String),
    /// Issued in the future (beyond 5 minutes of clock skew).
    #[error("issued in the future ({})", safe(.0))]
    NotYetValid(String),
}

use sei_io::text::safe;
