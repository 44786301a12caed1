//! The gain certificate (`docs/certificate.md`).
//!
//! A certificate file is a JSON object with exactly two members:
//!
//! ```json
//! {"payload": {...}, "signature": {"alg": "ed25519", "key_id": "<hex>", "value": "<base64>"}}
//! ```
//!
//! The signature is Ed25519 over `SIGNING_PREFIX || JCS(payload)`, where JCS is the RFC 8785
//! canonical form ([`crate::jcs`]). Verification re-canonicalises the payload *as parsed*, so
//! whitespace and member order in the file do not matter but any change of content does.
//! The payload holds only what [`Payload`] lists: no matrices, no state dimension, no peak
//! frequency.

use crate::keys::{PublicKey, SecretKey};
use crate::{jcs, CertError, Refusal};
use base64::Engine;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use time::format_description::well_known::Rfc3339;
use time::OffsetDateTime;

/// The payload format this crate writes and accepts.
pub const FORMAT: &str = "sei-gain-certificate/1";
/// Bytes signed before the canonical payload (domain separation).
pub const SIGNING_PREFIX: &[u8] = b"sei-gain-certificate/1\n";

/// The port a gain refers to.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Port {
    /// `"delta_i_odq"`: terminal current deviation, d-q, pointing into the IBR (A).
    pub input: String,
    /// `"delta_v_odq"`: terminal voltage deviation, d-q (V).
    pub output: String,
    /// `"amplitude-invariant"` d-q transform (V_0 is the peak phase voltage).
    pub dq: String,
}

impl Port {
    /// The seed's convention (eq. `compact_deviation`).
    pub fn seed() -> Self {
        Self {
            input: "delta_i_odq".into(),
            output: "delta_v_odq".into(),
            dq: "amplitude-invariant".into(),
        }
    }
}

/// How γ was computed.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Method {
    /// Algorithm name.
    pub algorithm: String,
    /// Relative bracket tolerance, decimal string.
    pub rel_tol: String,
}

/// The salted model commitment.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Commitment {
    /// `"sha256-salted/1"` (see [`crate::commitment`]).
    pub alg: String,
    /// Hex digest.
    pub digest: String,
}

/// What a certificate asserts.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Payload {
    /// Always [`FORMAT`].
    pub format: String,
    /// Manufacturer name (the signing key's name).
    pub issuer: String,
    /// SHA-256 of the issuer's public key, hex.
    pub key_id: String,
    /// Product label.
    pub product: String,
    /// Upper bound on the L2 gain, decimal string, ohms; rounded up.
    pub gamma: String,
    /// Unit of γ: `"ohm"`.
    pub gamma_unit: String,
    /// Port convention.
    pub port: Port,
    /// Method and tolerance.
    pub method: Method,
    /// RFC 3339 issue time (UTC).
    pub issued_at: String,
    /// RFC 3339 expiry time (UTC), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub expires_at: Option<String>,
    /// Salted commitment to the model.
    pub model_commitment: Commitment,
}

/// Signature block.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SignatureBlock {
    /// `"ed25519"`.
    pub alg: String,
    /// Key id of the signer.
    pub key_id: String,
    /// Base64 (standard, padded) signature.
    pub value: String,
}

/// A verified certificate.
#[derive(Clone, Debug)]
pub struct Verified {
    /// The payload.
    pub payload: Payload,
    /// γ as a number.
    pub gamma: f64,
    /// The key that signed it.
    pub signer: PublicKey,
}

/// Formats `x > 0` as a plain decimal string with `sig` significant digits, rounded **up**,
/// so that the value the string denotes is ≥ `x`.
pub fn decimal_round_up(x: f64, sig: u32) -> Option<String> {
    if !(x.is_finite() && x > 0.0) || sig == 0 {
        return None;
    }
    let e = x.log10().floor() as i32;
    let shift = sig as i32 - 1 - e; // digits after the decimal point
    let mant0 = (x * 10f64.powi(shift)).ceil() as u128;
    let render = |m: u128| -> String {
        let digits = m.to_string();
        if shift <= 0 {
            format!("{}{}", digits, "0".repeat((-shift) as usize))
        } else {
            let sh = shift as usize;
            let padded = if digits.len() <= sh {
                format!("{}{}", "0".repeat(sh + 1 - digits.len()), digits)
            } else {
                digits
            };
            let (int, frac) = padded.split_at(padded.len() - sh);
            let frac = frac.trim_end_matches('0');
            if frac.is_empty() {
                int.to_string()
            } else {
                format!("{int}.{frac}")
            }
        }
    };
    // Guard against the float multiply having rounded down.
    (mant0..mant0 + 4)
        .map(render)
        .find(|s| s.parse::<f64>().is_ok_and(|v| v >= x))
}

/// Parses an RFC 3339 time.
pub fn parse_time(field: &str, s: &str) -> Result<OffsetDateTime, CertError> {
    let t = OffsetDateTime::parse(s, &Rfc3339).map_err(|e| CertError::Field {
        field: field.into(),
        detail: format!("\"{}\" is not an RFC 3339 time: {e}", sei_io::text::safe(s)),
    })?;
    in_range(field, s, t)
}

/// The UTC time of `t`, refused outside the years 1970 to 9998 (a certificate's times,
/// and the clock it is checked against, are in that range; the arithmetic of the validity
/// window stays representable).
fn in_range(field: &str, s: &str, t: OffsetDateTime) -> Result<OffsetDateTime, CertError> {
    let utc = OffsetDateTime::from_unix_timestamp(t.unix_timestamp())
        .ok()
        .filter(|u| (1970..=9998).contains(&u.year()));
    utc.ok_or_else(|| CertError::Field {
        field: field.into(),
        detail: format!(
            "\"{}\" is outside the years 1970 to 9998 (UTC)",
            sei_io::text::safe(s)
        ),
    })
}

/// Parses a time given on a command line: `YYYY-MM-DD` (00:00:00 UTC of that day) or
/// RFC 3339. The one convention of every `--at`, `--expires` and `--issued-at` flag.
pub fn parse_when(flag: &str, s: &str) -> Result<OffsetDateTime, CertError> {
    if let Ok(t) = OffsetDateTime::parse(s, &Rfc3339) {
        return in_range(flag, s, t);
    }
    let fmt = time::macros::format_description!("[year]-[month]-[day]");
    time::Date::parse(s, &fmt)
        .map_err(|_| ())
        .and_then(|d| in_range(flag, s, d.midnight().assume_utc()).map_err(|_| ()))
        .map_err(|_| CertError::Field {
            field: flag.into(),
            detail: format!(
                "\"{}\" is neither YYYY-MM-DD nor an RFC 3339 time (2030-01-01T12:00:00Z) of the years 1970 to 9998",
                sei_io::text::safe(s)
            ),
        })
}

/// Formats a time as RFC 3339 in UTC, whole seconds.
/// Empty when `t` has no UTC representation (never for a time from [`parse_time`] or
/// [`parse_when`]); a certificate check compares the result with the text it read, so an
/// empty string is a refusal, never a panic.
pub fn format_time(t: OffsetDateTime) -> String {
    match OffsetDateTime::from_unix_timestamp(t.unix_timestamp()) {
        Ok(u) => u.format(&Rfc3339).unwrap_or_default(),
        Err(_) => String::new(),
    }
}

/// Signs a payload and returns the certificate file's text (pretty JSON).
pub fn sign(payload: &Payload, key: &SecretKey) -> Result<String, CertError> {
    let v = serde_json::to_value(payload).map_err(|e| CertError::Field {
        field: "payload".into(),
        detail: e.to_string(),
    })?;
    let canon = jcs::canonicalize(&v).map_err(|e| CertError::Field {
        field: "payload".into(),
        detail: e.0,
    })?;
    let mut msg = SIGNING_PREFIX.to_vec();
    msg.extend_from_slice(&canon);
    let sig = key.sign(&msg);
    let block = SignatureBlock {
        alg: "ed25519".into(),
        key_id: key.key_id(),
        value: base64::engine::general_purpose::STANDARD.encode(sig.to_bytes()),
    };
    let file = serde_json::json!({"payload": v, "signature": block});
    Ok(serde_json::to_string_pretty(&file).unwrap_or_default() + "\n")
}

/// The algorithm name written into `method.algorithm`, the only one a verifier accepts.
pub const ALGORITHM: &str = "bruinsma-steinbuch-level-set/riccati-confirmed-upper-bound";
/// The commitment scheme (see [`crate::commitment`]).
pub const COMMITMENT_ALG: &str = "sha256-salted/1";
/// The unit of γ.
pub const GAMMA_UNIT: &str = "ohm";

/// The certificate file: exactly these two members.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    payload: Value,
    signature: SignatureBlock,
}

/// Verifies a certificate's text against trusted keys at time `now`.
///
/// Order of checks: structure (strict: a repeated member name anywhere, a missing or an
/// unknown member is refused), signer known, signature over the canonical payload, then —
/// only on authenticated content — every signed field: format version, issuer bound to the
/// signing key's name, γ and its unit, the port convention, the method, the commitment
/// scheme, the validity window. Any change to the payload therefore fails at the
/// signature, whichever field was touched, and a field this verifier does not understand
/// is refused rather than ignored.
pub fn verify(text: &str, trusted: &[PublicKey], now: OffsetDateTime) -> Result<Verified, Refusal> {
    let file: File =
        sei_io::json::parse_object(text).map_err(|e| Refusal::Malformed(e.to_string()))?;
    sei_io::json::require_objects(
        &file.payload,
        "payload",
        &["port", "method", "model_commitment"],
    )
    .map_err(|e| Refusal::Malformed(e.to_string()))?;
    let block = file.signature;
    if block.alg != "ed25519" {
        return Err(Refusal::Malformed(format!(
            "signature.alg: unsupported algorithm \"{}\"",
            block.alg
        )));
    }
    let signer = trusted
        .iter()
        .find(|k| k.key_id == block.key_id)
        .ok_or_else(|| Refusal::UnknownKey(block.key_id.clone()))?;
    let sig_bytes = base64::engine::general_purpose::STANDARD
        .decode(&block.value)
        .map_err(|_| Refusal::BadSignature)?;
    let sig =
        ed25519_dalek::Signature::from_slice(&sig_bytes).map_err(|_| Refusal::BadSignature)?;
    let canon = jcs::canonicalize(&file.payload).map_err(|_| Refusal::BadSignature)?;
    let mut msg = SIGNING_PREFIX.to_vec();
    msg.extend_from_slice(&canon);
    signer
        .key
        .verify_strict(&msg, &sig)
        .map_err(|_| Refusal::BadSignature)?;

    // Authenticated from here on.
    let format = file
        .payload
        .get("format")
        .and_then(Value::as_str)
        .unwrap_or("");
    if format != FORMAT {
        return Err(Refusal::UnsupportedFormat(format.to_string()));
    }
    if file.payload.get("expires_at").is_some_and(Value::is_null) {
        return Err(Refusal::Malformed(
            "payload.expires_at: null; a certificate without expiry omits the member".into(),
        ));
    }
    let payload: Payload = serde_json::from_value(file.payload)
        .map_err(|e| Refusal::Malformed(format!("payload: {e}")))?;
    check_signed_fields(&payload, signer)?;
    let gamma: f64 = parse_gamma(&payload.gamma)?;
    let issued = parse_time("payload.issued_at", &payload.issued_at)
        .map_err(|e| Refusal::Malformed(e.to_string()))?;
    let skew = now.checked_add(time::Duration::minutes(5)).unwrap_or(now);
    if issued > skew {
        return Err(Refusal::NotYetValid(payload.issued_at.clone()));
    }
    if let Some(exp) = &payload.expires_at {
        let t =
            parse_time("payload.expires_at", exp).map_err(|e| Refusal::Malformed(e.to_string()))?;
        if t <= issued {
            return Err(Refusal::Malformed(
                "payload.expires_at: is not after payload.issued_at".into(),
            ));
        }
        if now >= t {
            return Err(Refusal::Expired(exp.clone()));
        }
    }
    Ok(Verified {
        payload,
        gamma,
        signer: signer.clone(),
    })
}

/// γ from its signed decimal string: plain digits with an optional fraction (no sign, no
/// exponent, no `inf`), a normal positive number.
fn parse_gamma(s: &str) -> Result<f64, Refusal> {
    let plain = !s.is_empty()
        && s.chars().all(|c| c.is_ascii_digit() || c == '.')
        && s.matches('.').count() <= 1
        && !s.starts_with('.')
        && !s.ends_with('.')
        && !(s.starts_with('0') && !s.starts_with("0.") && s != "0");
    let g: f64 = s
        .parse()
        .ok()
        .filter(|_| plain)
        .ok_or_else(|| Refusal::InvalidGamma(s.into()))?;
    if !(g.is_finite() && g.is_normal() && g > 0.0) {
        return Err(Refusal::InvalidGamma(s.into()));
    }
    Ok(g)
}

/// Every signed field other than γ and the times, against what this verifier supports.
fn check_signed_fields(p: &Payload, signer: &PublicKey) -> Result<(), Refusal> {
    let unsupported = |field: &'static str, value: &str, expected: &str| Refusal::Unsupported {
        field,
        value: value.into(),
        expected: expected.into(),
    };
    if p.key_id != signer.key_id {
        return Err(Refusal::Malformed(
            "payload.key_id differs from the signing key".into(),
        ));
    }
    if p.issuer != signer.name {
        return Err(Refusal::IssuerMismatch {
            issuer: p.issuer.clone(),
            key_name: signer.name.clone(),
        });
    }
    if !p.product.chars().any(char::is_alphanumeric) {
        return Err(Refusal::Malformed(
            "payload.product: holds no letter or digit".into(),
        ));
    }
    for (field, t) in [
        ("issued_at", Some(&p.issued_at)),
        ("expires_at", p.expires_at.as_ref()),
    ] {
        if let Some(t) = t {
            let canonical = OffsetDateTime::parse(t, &Rfc3339)
                .map(format_time)
                .map_err(|_| ())
                .and_then(|c| if c.is_empty() { Err(()) } else { Ok(c) });
            if canonical.as_deref() != Ok(t.as_str()) {
                return Err(Refusal::Malformed(format!(
                    "payload.{field}: \"{}\" is not a UTC time in the form YYYY-MM-DDTHH:MM:SSZ",
                    sei_io::text::safe(t)
                )));
            }
        }
    }
    if p.gamma_unit != GAMMA_UNIT {
        return Err(unsupported("gamma_unit", &p.gamma_unit, "\"ohm\""));
    }
    let seed = Port::seed();
    for (field, got, want) in [
        ("port.input", &p.port.input, &seed.input),
        ("port.output", &p.port.output, &seed.output),
        ("port.dq", &p.port.dq, &seed.dq),
    ] {
        if got != want {
            return Err(unsupported(
                field,
                got,
                &format!("\"{want}\" (the seed's port)"),
            ));
        }
    }
    if p.method.algorithm != ALGORITHM {
        return Err(unsupported(
            "method.algorithm",
            &p.method.algorithm,
            &format!("\"{ALGORITHM}\""),
        ));
    }
    let tol_ok = p.method.rel_tol.parse::<f64>().is_ok_and(|t| {
        t.is_finite() && t > 0.0 && t <= 1e-2 && format!("{t:e}") == p.method.rel_tol
    });
    if !tol_ok {
        return Err(unsupported(
            "method.rel_tol",
            &p.method.rel_tol,
            "a relative tolerance in (0, 1e-2]",
        ));
    }
    if p.model_commitment.alg != COMMITMENT_ALG {
        return Err(unsupported(
            "model_commitment.alg",
            &p.model_commitment.alg,
            &format!("\"{COMMITMENT_ALG}\""),
        ));
    }
    let d = &p.model_commitment.digest;
    if !(d.len() == 64
        && d.chars()
            .all(|c| c.is_ascii_hexdigit() && !c.is_ascii_uppercase()))
    {
        return Err(Refusal::Malformed(
            "payload.model_commitment.digest: is not 64 lowercase hex digits".into(),
        ));
    }
    Ok(())
}

/// A certificate file verified: its γ and payload, and the SHA-256 of its bytes.
pub struct VerifiedFile {
    /// The verification result.
    pub verified: Verified,
    /// SHA-256 of the file's bytes, lowercase hex.
    pub sha256: String,
}

/// Why a certificate file could not be accepted.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// The file cannot be read (missing, a directory, too large).
    #[error("{}: {detail}", sei_io::text::path(path))]
    Read {
        path: std::path::PathBuf,
        detail: String,
    },
    /// The file was read and the certificate refused (non-UTF-8 text included).
    #[error("{}: refused: {refusal}", sei_io::text::path(path))]
    Refused {
        path: std::path::PathBuf,
        refusal: Refusal,
    },
}

/// Reads and verifies a certificate file: the one entry point of all three tools.
pub fn verify_file(
    path: &std::path::Path,
    trusted: &[PublicKey],
    now: OffsetDateTime,
) -> Result<VerifiedFile, FileError> {
    use sei_io::output::ReadError;
    use sha2::Digest;
    let bytes = sei_io::pinned::read_bytes(path, MAX_CERTIFICATE_BYTES).map_err(|e| FileError::Read {
        path: path.into(),
        detail: match e {
            ReadError::NotAFile | ReadError::TooLarge { .. } => format!(
                "is not a certificate file (not a regular file, or above {MAX_CERTIFICATE_BYTES} bytes)"
            ),
            e => e.to_string(),
        },
    })?;
    let refused = |refusal| FileError::Refused {
        path: path.into(),
        refusal,
    };
    let text = std::str::from_utf8(&bytes)
        .map_err(|_| refused(Refusal::Malformed("not UTF-8 text".into())))?;
    let verified = verify(text, trusted, now).map_err(refused)?;
    Ok(VerifiedFile {
        verified,
        sha256: hex::encode(sha2::Sha256::digest(&bytes)),
    })
}

/// Largest certificate file read (a real one is under 1 KiB).
pub const MAX_CERTIFICATE_BYTES: u64 = 64 << 10;

#[cfg(test)]
mod tests {
    use super::decimal_round_up;

    #[test]
    fn rounding_is_up_and_plain() {
        assert_eq!(
            decimal_round_up(4.427687746026645, 9).unwrap(),
            "4.42768775"
        );
        assert_eq!(decimal_round_up(2.0, 9).unwrap(), "2");
        assert_eq!(decimal_round_up(1234.5678901, 6).unwrap(), "1234.57");
        assert_eq!(decimal_round_up(0.00123456789, 3).unwrap(), "0.00124");
        assert_eq!(decimal_round_up(98765.4, 2).unwrap(), "99000");
        for x in [1e-3, 0.1 + 0.2, 7.0 / 3.0, 999.9999999999, 1e3] {
            let s = decimal_round_up(x, 9).unwrap();
            assert!(s.parse::<f64>().unwrap() >= x, "{x} -> {s}");
        }
        assert!(decimal_round_up(f64::NAN, 9).is_none());
        assert!(decimal_round_up(-1.0, 9).is_none());
    }
}
