//! The parameter slot of an exported inverter FMU (`gain-cert export-fmu`): the shared
//! library `sei-ibr-fmu` reserves [`SLOT_LEN`] bytes that start with [`MARKER`]; the export
//! writes the parameter file there, so the parameters travel inside the FMU's binary and not
//! in its `modelDescription.xml`.
//!
//! Layout after the marker: a 32-byte key, the payload length as u32 little-endian, then
//! the payload XOR-ed with a keystream: byte k is byte k mod 32 of SHA-256(key ‖ ⌊k/32⌋ as
//! u64 LE). The key is SHA-256(`"sei-ibr-fmu/key/2"` ‖ payload), so two exports of
//! different parameters share no keystream. This keeps the parameters out of plain sight
//! (`strings` shows nothing, and the toolkit's API has no function that reads a slot back:
//! only the FMU's own library does, privately); it is not encryption. Compiled code can
//! always be read by someone determined, as with any FMU a manufacturer ships; the seed's
//! privacy argument rests on the certificate revealing only γ, not on the binary being
//! unreadable.

use sha2::{Digest, Sha256};

/// The slot's first bytes.
pub const MARKER: [u8; 32] = *b"SEI-IBR-FMU-PARAMETER-SLOT/2\0\0\0\0";

/// The slot's length, marker included: the largest payload it holds is
/// `SLOT_LEN - HEADER_LEN` bytes.
pub const SLOT_LEN: usize = 8192;

/// Marker, key and length.
pub const HEADER_LEN: usize = MARKER.len() + 32 + 4;

/// The keystream of `key` over `n` bytes (the layout above). The FMU's library has the
/// same function, privately (`sei-ibr-fmu`); `crates/gain-cert/tests/fmu.rs` runs exports.
fn keystream(key: &[u8; 32], n: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(n + 32);
    let mut block: u64 = 0;
    while out.len() < n {
        let mut h = Sha256::new();
        h.update(key);
        h.update(block.to_le_bytes());
        out.extend_from_slice(&h.finalize());
        block += 1;
    }
    out.truncate(n);
    out
}

/// The slot's content for `payload` (marker, key, length, masked payload, zeros), or
/// `None` if the payload does not fit.
pub fn encode(payload: &[u8]) -> Option<Vec<u8>> {
    if payload.is_empty() || payload.len() > SLOT_LEN - HEADER_LEN {
        return None;
    }
    let key: [u8; 32] = Sha256::new()
        .chain_update(b"sei-ibr-fmu/key/2")
        .chain_update(payload)
        .finalize()
        .into();
    let mut out = MARKER.to_vec();
    out.extend_from_slice(&key);
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    out.extend(
        payload
            .iter()
            .zip(keystream(&key, payload.len()))
            .map(|(a, b)| a ^ b),
    );
    out.resize(SLOT_LEN, 0);
    Some(out)
}

/// Whether `slot` is the template's: the marker, then zeros (not an export's).
pub fn is_template(slot: &[u8]) -> bool {
    slot.len() == SLOT_LEN
        && slot[..MARKER.len()] == MARKER
        && slot[MARKER.len()..].iter().all(|&b| b == 0)
}

/// The empty slot, as the library is built: the marker and zeros.
pub const fn empty_slot() -> [u8; SLOT_LEN] {
    let mut s = [0u8; SLOT_LEN];
    let mut i = 0;
    while i < MARKER.len() {
        s[i] = MARKER[i];
        i += 1;
    }
    s
}

/// The FMU's instantiation token for a payload: its SHA-256, as FMI writes a GUID. The
/// library refuses to instantiate under another token, so a model description and a
/// library of different exports do not run together.
pub fn token(payload: &[u8]) -> String {
    let h = Sha256::digest(payload);
    let x: String = h.iter().take(16).map(|b| format!("{b:02x}")).collect();
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &x[..8],
        &x[8..12],
        &x[12..16],
        &x[16..20],
        &x[20..32]
    )
}

/// The offset of the (only) slot in a library's bytes.
pub fn find(library: &[u8]) -> Option<usize> {
    let mut hits = library
        .windows(MARKER.len())
        .enumerate()
        .filter(|(_, w)| *w == MARKER)
        .map(|(i, _)| i);
    let first = hits.next()?;
    hits.next().is_none().then_some(first)
}
