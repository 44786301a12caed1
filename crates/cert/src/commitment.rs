//! Salted commitment to a private model.
//!
//! $$\mathrm{commitment} = \mathrm{SHA256}(\texttt{"sei-model-commitment/1\\n"} \,\|\, \mathrm{salt} \,\|\, \mathrm{enc})$$
//!
//! where `salt` is 32 random bytes kept by the manufacturer and `enc` is the exact binary
//! encoding of the model(s): the count of models as u64 little-endian, then per model
//! n, m, p as u64 LE and every entry of A, B, C, D in row-major order as IEEE-754 f64 LE.
//! Without the salt, the digest cannot be matched against guessed parameter sets; with it,
//! an auditor given the model can check the certificate was issued for that model.

use sha2::{Digest, Sha256};

/// Domain-separation prefix.
pub const DOMAIN: &[u8] = b"sei-model-commitment/1\n";

/// One model as row arrays (A n×n, B n×m, C p×n, D p×m).
pub struct ModelRows<'a> {
    pub a: &'a [Vec<f64>],
    pub b: &'a [Vec<f64>],
    pub c: &'a [Vec<f64>],
    pub d: &'a [Vec<f64>],
}

/// The exact binary encoding of a list of models.
pub fn encode(models: &[ModelRows<'_>]) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(&(models.len() as u64).to_le_bytes());
    for m in models {
        let n = m.a.len() as u64;
        let nu = m.b.first().map_or(0, Vec::len) as u64;
        let ny = m.c.len() as u64;
        for x in [n, nu, ny] {
            out.extend_from_slice(&x.to_le_bytes());
        }
        for mat in [m.a, m.b, m.c, m.d] {
            for row in mat {
                for x in row {
                    out.extend_from_slice(&x.to_le_bytes());
                }
            }
        }
    }
    out
}

/// The commitment digest, lowercase hex.
pub fn commit(salt: &[u8; 32], models: &[ModelRows<'_>]) -> String {
    let mut h = Sha256::new();
    h.update(DOMAIN);
    h.update(salt);
    h.update(encode(models));
    hex::encode(h.finalize())
}
