#!/usr/bin/env python3
"""Independent check of the certificate test vector in docs/certificate.md.

Re-derives the RFC 8785 canonical payload with Python's json module (sorted keys,
no whitespace, non-ASCII kept: JCS for payloads whose keys are ASCII and whose
values are strings), and verifies the Ed25519 signature with the `cryptography`
package, i.e. with code that shares nothing with the Rust implementation.

    pip install cryptography
    cargo run -q -p sei-cert --example test_vector > /tmp/tv.txt   # optional: regenerate
    python3 scripts/check_test_vector.py
"""
import base64
import json
import sys

from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PublicKey

PUBLIC_HEX = "79b5562e8fe654f94078b112e8a98ba7901f853ae695bed7e0e3910bad049664"
SIGNATURE = "6aDDHJHTT+XkxEdkm0o5uD8INy6bigiVDINy6yjAmsPsfXbWTGqO5javDD4ZyBz4u99dKOTkvpNHBYc/EUNjCA=="
PAYLOAD = {
    "format": "sei-gain-certificate/1",
    "issuer": "test-vector",
    "key_id": "65b60673d6ed884bf01c2c222d82ada0740f29ac3355d6a925c81f17f47a27b8",
    "product": "Example GFM inverter, firmware 1.0",
    "gamma": "4.42769218",
    "gamma_unit": "ohm",
    "port": {"input": "delta_i_odq", "output": "delta_v_odq", "dq": "amplitude-invariant"},
    "method": {"algorithm": "bruinsma-steinbuch-level-set/riccati-confirmed-upper-bound", "rel_tol": "1e-9"},
    "issued_at": "2026-01-01T00:00:00Z",
    "expires_at": "2031-01-01T00:00:00Z",
    "model_commitment": {"alg": "sha256-salted/1", "digest": "0" * 64},
}

canonical = json.dumps(PAYLOAD, sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode()
message = b"sei-gain-certificate/1\n" + canonical
key = Ed25519PublicKey.from_public_bytes(bytes.fromhex(PUBLIC_HEX))
key.verify(base64.b64decode(SIGNATURE), message)  # raises InvalidSignature on mismatch
import hashlib
print("canonical payload:", canonical.decode())
print("sha256(signed bytes):", hashlib.sha256(message).hexdigest())
print("signature verifies with the python 'cryptography' Ed25519 implementation")
sys.exit(0)
