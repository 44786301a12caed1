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
    OffsetDateTime::parse(s, &Rfc3339).map_err(|e| CertError::Field {
        field: field.into(),
        detail: format!("\"{s}\" is not an RFC 3339 time: {e}"),
    })
}

/// Formats a time as RFC 3339 in UTC, whole seconds.
pub fn format_time(t: OffsetDateTime) -> String {
    let t = t
        .to_offset(time::UtcOffset::UTC)
        .replace_nanosecond(0)
        .unwrap_or(t);
    t.format(&Rfc3339).unwrap_or_default()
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

/// Verifies a certificate's text against trusted keys at time `now`.
///
/// Order of checks: structure, signer known, signature over the canonical payload, then —
/// only on authenticated content — format version, γ, and the validity window. Any change to
/// the payload therefore fails at the signature, whichever field was touched.
pub fn verify(text: &str, trusted: &[PublicKey], now: OffsetDateTime) -> Result<Verified, Refusal> {
    let v: Value =
        serde_json::from_str(text).map_err(|e| Refusal::Malformed(format!("not JSON: {e}")))?;
    let obj = v
        .as_object()
        .ok_or_else(|| Refusal::Malformed("not a JSON object".into()))?;
    if obj.len() != 2 || !obj.contains_key("payload") || !obj.contains_key("signature") {
        return Err(Refusal::Malformed(
            "a certificate has exactly the members \"payload\" and \"signature\"".into(),
        ));
    }
    let block: SignatureBlock = serde_json::from_value(obj["signature"].clone())
        .map_err(|e| Refusal::Malformed(format!("signature: {e}")))?;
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
    let canon = jcs::canonicalize(&obj["payload"]).map_err(|_| Refusal::BadSignature)?;
    let mut msg = SIGNING_PREFIX.to_vec();
    msg.extend_from_slice(&canon);
    signer
        .key
        .verify_strict(&msg, &sig)
        .map_err(|_| Refusal::BadSignature)?;

    // Authenticated from here on.
    let format = obj["payload"]
        .get("format")
        .and_then(Value::as_str)
        .unwrap_or("");
    if format != FORMAT {
        return Err(Refusal::UnsupportedFormat(format.to_string()));
    }
    let payload: Payload = serde_json::from_value(obj["payload"].clone())
        .map_err(|e| Refusal::Malformed(format!("payload: {e}")))?;
    if payload.key_id != signer.key_id {
        return Err(Refusal::Malformed(
            "payload.key_id differs from the signing key".into(),
        ));
    }
    let gamma: f64 = payload
        .gamma
        .parse()
        .map_err(|_| Refusal::InvalidGamma(payload.gamma.clone()))?;
    if !(gamma.is_finite() && gamma > 0.0) {
        return Err(Refusal::InvalidGamma(payload.gamma.clone()));
    }
    let issued = parse_time("payload.issued_at", &payload.issued_at)
        .map_err(|e| Refusal::Malformed(e.to_string()))?;
    if issued > now + time::Duration::minutes(5) {
        return Err(Refusal::NotYetValid(payload.issued_at.clone()));
    }
    if let Some(exp) = &payload.expires_at {
        let t =
            parse_time("payload.expires_at", exp).map_err(|e| Refusal::Malformed(e.to_string()))?;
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
