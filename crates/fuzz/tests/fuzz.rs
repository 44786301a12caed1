//! The fuzz pass: `SEI_FUZZ_CASES` inputs per parser (default 1000; CI runs 10 000).

use std::path::Path;
use std::time::Duration;

#[test]
fn every_parser_refuses_cleanly_and_never_panics_or_hangs() {
    let cases = std::env::var("SEI_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1000);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let cfg = sei_fuzz::Config {
        cases,
        seed: 0x5e1_f022,
        deadline: Duration::from_secs(20),
    };
    let mut total = 0;
    let mut panics = 0;
    for t in sei_fuzz::TARGETS {
        let o = sei_fuzz::run(t, &root, &cfg).unwrap_or_else(|e| panic!("{e}"));
        println!(
            "fuzz {:<15} {:>6} inputs, {:>6} accepted, {:>6} refused, {} panics, slowest {:.1} ms",
            o.name,
            o.inputs,
            o.accepted,
            o.inputs - o.accepted,
            o.panics.len(),
            o.slowest.as_secs_f64() * 1e3
        );
        for p in &o.panics {
            println!("--- panic on input:\n{p}\n---");
        }
        assert_eq!(o.inputs, cases);
        total += o.inputs;
        panics += o.panics.len();
    }
    println!(
        "fuzz: {total} inputs over {} parsers, {panics} panics, no hang",
        sei_fuzz::TARGETS.len()
    );
    assert_eq!(panics, 0);
}
