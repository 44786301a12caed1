//! Ed25519 key files.
//!
//! * secret key `NAME.key` (mode 0600): `{"type": "sei-ed25519-secret-key", "name", "key_id", "secret_key_hex"}`
//! * public key `NAME.pub`: `{"type": "sei-ed25519-public-key", "name", "key_id", "public_key_hex"}`
//!
//! The key id is the lowercase hex SHA-256 of the 32 public-key bytes. The secret never
//! appears in `Debug` output or in any error message.

use crate::CertError;
use ed25519_dalek::{SigningKey, VerifyingKey};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// `type` of a secret key file (declared with the output policy, which never replaces one).
pub const SECRET_TYPE: &str = sei_io::output::SECRET_KEY_TYPE;
/// `type` of a public key file.
pub const PUBLIC_TYPE: &str = "sei-ed25519-public-key";

/// SHA-256 of the public key bytes, lowercase hex.
pub fn key_id(vk: &VerifyingKey) -> String {
    hex::encode(Sha256::digest(vk.as_bytes()))
}

/// A manufacturer's signing key.
pub struct SecretKey {
    /// Key (manufacturer) name.
    pub name: String,
    key: SigningKey,
}

impl std::fmt::Debug for SecretKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SecretKey")
            .field("name", &self.name)
            .field("key_id", &self.key_id())
            .finish_non_exhaustive()
    }
}

/// A public key and its id.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PublicKey {
    /// Key (manufacturer) name.
    pub name: String,
    /// SHA-256 of the key bytes, hex.
    pub key_id: String,
    /// The key.
    pub key: VerifyingKey,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SecretFile {
    #[serde(rename = "type")]
    kind: String,
    name: String,
    key_id: String,
    secret_key_hex: String,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PublicFile {
    #[serde(rename = "type")]
    kind: String,
    name: String,
    key_id: String,
    public_key_hex: String,
}

fn key_err(field: &str, detail: impl Into<String>) -> CertError {
    CertError::Key {
        field: field.into(),
        detail: detail.into(),
    }
}

fn check_type(text: &str, expected: &str) -> Result<(), CertError> {
    let v =
        sei_io::json::value(text).map_err(|e| key_err("", format!("malformed key file: {e}")))?;
    match v.get("type").and_then(|t| t.as_str()) {
        Some(t) if t == expected => Ok(()),
        Some(t) => Err(key_err(
            "type",
            format!(
                "is \"{}\", expected \"{expected}\" (wrong key type)",
                sei_io::text::safe(t)
            ),
        )),
        None => Err(key_err("type", "missing: not a key file")),
    }
}

/// True for a valid key (issuer) name: letters, digits, '.', '_' and '-', not starting
/// with '.', at most 64 characters. A certificate's issuer must equal its key's name.
pub fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c))
        && !name.starts_with('.')
}

fn check_name(name: &str) -> Result<(), CertError> {
    if valid_name(name) {
        Ok(())
    } else {
        Err(key_err(
            "name",
            format!(
                "\"{}\" is not a key name (letters, digits, '.', '_', '-'; at most 64)",
                sei_io::text::safe(name)
            ),
        ))
    }
}

impl SecretKey {
    /// A fresh key from the operating system's random source.
    pub fn generate(name: &str) -> Result<Self, CertError> {
        let mut seed = [0u8; 32];
        getrandom::getrandom(&mut seed).map_err(|e| CertError::Random(e.to_string()))?;
        Ok(Self::from_seed(name, seed))
    }

    /// A key from a 32-byte seed (for test vectors).
    pub fn from_seed(name: &str, seed: [u8; 32]) -> Self {
        Self {
            name: name.into(),
            key: SigningKey::from_bytes(&seed),
        }
    }

    /// The matching public key.
    pub fn public(&self) -> PublicKey {
        let vk = self.key.verifying_key();
        PublicKey {
            name: self.name.clone(),
            key_id: key_id(&vk),
            key: vk,
        }
    }

    /// Key id of the public half.
    pub fn key_id(&self) -> String {
        key_id(&self.key.verifying_key())
    }

    /// Signs bytes.
    pub fn sign(&self, msg: &[u8]) -> ed25519_dalek::Signature {
        use ed25519_dalek::Signer;
        self.key.sign(msg)
    }

    /// The key file's text.
    pub fn to_file_text(&self) -> String {
        let f = SecretFile {
            kind: SECRET_TYPE.into(),
            name: self.name.clone(),
            key_id: self.key_id(),
            secret_key_hex: hex::encode(self.key.to_bytes()),
        };
        serde_json::to_string_pretty(&f).unwrap_or_default() + "\n"
    }

    /// Parses a secret key file's text.
    pub fn from_file_text(text: &str) -> Result<Self, CertError> {
        check_type(text, SECRET_TYPE)?;
        let f: SecretFile =
            sei_io::json::parse_object(text).map_err(|e| key_err("", e.to_string()))?;
        check_name(&f.name)?;
        let bytes =
            hex::decode(&f.secret_key_hex).map_err(|_| key_err("secret_key_hex", "is not hex"))?;
        let seed: [u8; 32] = bytes
            .try_into()
            .map_err(|_| key_err("secret_key_hex", "must be 32 bytes (64 hex digits)"))?;
        let k = Self::from_seed(&f.name, seed);
        if k.key_id() != f.key_id {
            return Err(key_err("key_id", "does not match the key"));
        }
        Ok(k)
    }
}

impl PublicKey {
    /// The key file's text.
    pub fn to_file_text(&self) -> String {
        let f = PublicFile {
            kind: PUBLIC_TYPE.into(),
            name: self.name.clone(),
            key_id: self.key_id.clone(),
            public_key_hex: hex::encode(self.key.as_bytes()),
        };
        serde_json::to_string_pretty(&f).unwrap_or_default() + "\n"
    }

    /// Parses a public key file's text.
    pub fn from_file_text(text: &str) -> Result<Self, CertError> {
        check_type(text, PUBLIC_TYPE)?;
        let f: PublicFile =
            sei_io::json::parse_object(text).map_err(|e| key_err("", e.to_string()))?;
        check_name(&f.name)?;
        let bytes =
            hex::decode(&f.public_key_hex).map_err(|_| key_err("public_key_hex", "is not hex"))?;
        let arr: [u8; 32] = bytes
            .try_into()
            .map_err(|_| key_err("public_key_hex", "must be 32 bytes (64 hex digits)"))?;
        let key = VerifyingKey::from_bytes(&arr)
            .map_err(|_| key_err("public_key_hex", "is not a valid Ed25519 point"))?;
        if key_id(&key) != f.key_id {
            return Err(key_err("key_id", "does not match the key"));
        }
        Ok(Self {
            name: f.name,
            key_id: f.key_id,
            key,
        })
    }
}
