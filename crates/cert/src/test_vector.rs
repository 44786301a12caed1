//! The documented test vector of `docs/certificate.md`: a fixed payload signed with the
//! secret key whose 32-byte seed is `0x01 0x02 … 0x20`.

use crate::certificate::{Commitment, Method, Payload, Port};
use crate::keys::SecretKey;

/// The test-vector key.
pub fn key() -> SecretKey {
    let mut seed = [0u8; 32];
    for (i, b) in seed.iter_mut().enumerate() {
        *b = i as u8 + 1;
    }
    SecretKey::from_seed("test-vector", seed)
}

/// The test-vector payload.
pub fn payload() -> Payload {
    let k = key();
    Payload {
        format: crate::FORMAT.into(),
        issuer: "test-vector".into(),
        key_id: k.key_id(),
        product: "Example GFM inverter, firmware 1.0".into(),
        gamma: "4.42769218".into(),
        gamma_unit: "ohm".into(),
        port: Port::seed(),
        method: Method {
            algorithm: crate::certificate::ALGORITHM.into(),
            rel_tol: "1e-9".into(),
        },
        issued_at: "2026-01-01T00:00:00Z".into(),
        expires_at: Some("2031-01-01T00:00:00Z".into()),
        model_commitment: Commitment {
            alg: crate::certificate::COMMITMENT_ALG.into(),
            digest: "0000000000000000000000000000000000000000000000000000000000000000".into(),
        },
    }
}
