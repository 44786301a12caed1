//! The test vector of `docs/certificate.md`, and verification refusals at library level.
//! The same vector is checked by an independent Ed25519/JSON implementation in
//! `scripts/check_test_vector.py` (Python `cryptography`).

use sei_cert::certificate::SIGNING_PREFIX;
use sei_cert::{jcs, sign, test_vector, verify, Refusal};
use time::macros::datetime;

const CANONICAL: &str = r#"{"expires_at":"2031-01-01T00:00:00Z","format":"sei-gain-certificate/1","gamma":"4.42769218","gamma_unit":"ohm","issued_at":"2026-01-01T00:00:00Z","issuer":"test-vector","key_id":"65b60673d6ed884bf01c2c222d82ada0740f29ac3355d6a925c81f17f47a27b8","method":{"algorithm":"bruinsma-steinbuch-level-set/riccati-confirmed-upper-bound","rel_tol":"1e-9"},"model_commitment":{"alg":"sha256-salted/1","digest":"0000000000000000000000000000000000000000000000000000000000000000"},"port":{"dq":"amplitude-invariant","input":"delta_i_odq","output":"delta_v_odq"},"product":"Example GFM inverter, firmware 1.0"}"#;
const SIGNATURE: &str =
    "6aDDHJHTT+XkxEdkm0o5uD8INy6bigiVDINy6yjAmsPsfXbWTGqO5javDD4ZyBz4u99dKOTkvpNHBYc/EUNjCA==";
const PUBLIC_HEX: &str = "79b5562e8fe654f94078b112e8a98ba7901f853ae695bed7e0e3910bad049664";

#[test]
fn documented_vector_reproduces() {
    let key = test_vector::key();
    assert_eq!(hex::encode(key.public().key.as_bytes()), PUBLIC_HEX);
    let v = serde_json::to_value(test_vector::payload()).unwrap();
    assert_eq!(
        String::from_utf8(jcs::canonicalize(&v).unwrap()).unwrap(),
        CANONICAL
    );
    let cert = sign(&test_vector::payload(), &key).unwrap();
    let parsed: serde_json::Value = serde_json::from_str(&cert).unwrap();
    assert_eq!(parsed["signature"]["value"], SIGNATURE);
    let ok = verify(&cert, &[key.public()], datetime!(2027-01-01 0:00 UTC)).unwrap();
    assert_eq!(ok.payload.gamma, "4.42769218");
    assert!(SIGNING_PREFIX.ends_with(b"\n"));
}

#[test]
fn refusals_have_reasons() {
    let key = test_vector::key();
    let cert = sign(&test_vector::payload(), &key).unwrap();
    let trusted = [key.public()];
    let now = datetime!(2027-01-01 0:00 UTC);
    // expired
    assert_eq!(
        verify(&cert, &trusted, datetime!(2031-01-01 0:00 UTC)).unwrap_err(),
        Refusal::Expired("2031-01-01T00:00:00Z".into())
    );
    // not yet valid
    assert!(matches!(
        verify(&cert, &trusted, datetime!(2025-01-01 0:00 UTC)),
        Err(Refusal::NotYetValid(_))
    ));
    // unknown key
    let other = sei_cert::SecretKey::from_seed("other", [9u8; 32]);
    assert!(matches!(
        verify(&cert, &[other.public()], now),
        Err(Refusal::UnknownKey(_))
    ));
    // every field changed → the same refusal
    let v: serde_json::Value = serde_json::from_str(&cert).unwrap();
    for field in [
        "gamma",
        "product",
        "issuer",
        "issued_at",
        "expires_at",
        "format",
        "gamma_unit",
    ] {
        let mut t = v.clone();
        t["payload"][field] = serde_json::Value::String("9".into());
        let r = verify(&t.to_string(), &trusted, now).unwrap_err();
        assert_eq!(r, Refusal::BadSignature, "{field}");
    }
    let mut t = v.clone();
    t["payload"]["extra"] = serde_json::Value::Bool(true);
    assert_eq!(
        verify(&t.to_string(), &trusted, now).unwrap_err(),
        Refusal::BadSignature
    );
    // authentic but unknown format, or a γ that is not a positive number
    for (field, value) in [
        ("format", "sei-gain-certificate/2"),
        ("gamma", "NaN"),
        ("gamma", "-1"),
        ("gamma", "inf"),
    ] {
        let mut p = test_vector::payload();
        if field == "format" {
            p.format = value.into();
        } else {
            p.gamma = value.into();
        }
        let c = sign(&p, &key).unwrap();
        let r = verify(&c, &trusted, now).unwrap_err();
        match field {
            "format" => assert_eq!(r, Refusal::UnsupportedFormat(value.into())),
            _ => assert_eq!(r, Refusal::InvalidGamma(value.into())),
        }
    }
    // structure
    assert!(matches!(
        verify("[]", &trusted, now),
        Err(Refusal::Malformed(_))
    ));
    assert!(matches!(
        verify("{\"payload\": {}}", &trusted, now),
        Err(Refusal::Malformed(_))
    ));
}
