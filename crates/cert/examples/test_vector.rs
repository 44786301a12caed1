//! Prints the test vector of `docs/certificate.md`:
//! `cargo run -p sei-cert --example test_vector`.

use sha2::Digest;

fn main() {
    let key = sei_cert::test_vector::key();
    let payload = sei_cert::test_vector::payload();
    let v = serde_json::to_value(&payload).expect("payload serialises");
    let canon = sei_cert::jcs::canonicalize(&v).expect("canonical");
    println!("public key (hex): {}", key.public().to_file_text());
    println!("canonical payload:\n{}", String::from_utf8_lossy(&canon));
    let mut msg = sei_cert::certificate::SIGNING_PREFIX.to_vec();
    msg.extend_from_slice(&canon);
    println!(
        "sha256(signed bytes): {}",
        hex::encode(sha2::Sha256::digest(&msg))
    );
    println!(
        "certificate:\n{}",
        sei_cert::sign(&payload, &key).expect("signs")
    );
}
