//! Bench binary: times `hinf_norm` on model files, for side-by-side runs with SLICOT AB13DD
//! (`scripts/bench_peer.py` runs both). Prints one JSON object per line:
//! `{"file", "n", "gamma", "gamma_lower", "median_s", "median_unverified_s", "repeats"}`
//! (medians after one untimed warm-up call, as the peer's timing makes). `HINF_TOL` sets the
//! tolerance (default 1e-10), `HINF_REPEATS` the repeats per model.
//!
//! `cargo build --release -p sei-numerics --example hinf_bench`
//! `target/release/examples/hinf_bench FILE...`

use sei_numerics::model_file::parse_models;
use sei_numerics::{hinf_norm, HinfOptions};
use std::time::Instant;

// The allocator of the binaries (`gain-cert`), so the bench times what a user runs.
#[global_allocator]
static ALLOCATOR: sei_io::memory::Allocator = sei_io::memory::ALLOCATOR;

/// The environment variable `name` parsed, `None` when unset; a value that does not parse or
/// fails `ok` ends the program with exit 2 (usage), never a silent default.
fn env_or_exit<T: std::str::FromStr>(name: &str, ok: impl Fn(&T) -> bool) -> Option<T> {
    let s = std::env::var(name).ok()?;
    match s.parse::<T>() {
        Ok(v) if ok(&v) => Some(v),
        _ => {
            eprintln!("hinf_bench: {name}={s:?} is not a valid value");
            std::process::exit(2);
        }
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    sei_numerics::prefer_sequential();
    let tol: f64 = env_or_exit("HINF_TOL", |t: &f64| *t > 0.0 && *t < 1.0).unwrap_or(1e-10);
    // Repeats per model (default 21 up to 60 states, 5 up to 200, 3 above): more make the
    // median robust to the shared machine's changes of speed in A/B runs of two builds.
    let repeats: Option<usize> = env_or_exit("HINF_REPEATS", |r: &usize| *r > 0);
    for path in std::env::args().skip(1) {
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("{path}: {e}");
                std::process::exit(3);
            }
        };
        let models = match parse_models(&text, usize::MAX) {
            Ok(m) => m,
            Err(e) => {
                eprintln!("{path}: {e}");
                std::process::exit(3);
            }
        };
        for m in models {
            let n = m.sys.nstates();
            let repeats = repeats.unwrap_or(if n <= 60 {
                21
            } else if n <= 200 {
                5
            } else {
                3
            });
            // One untimed warm-up call, as the peer's timing makes (first-touch page faults,
            // the CPU's frequency ramp).
            let _ = hinf_norm(
                &m.sys,
                &HinfOptions {
                    rel_tol: tol,
                    ..HinfOptions::default()
                },
            );
            let mut times = Vec::new();
            let mut times_unverified = Vec::new();
            let mut last = None;
            for _ in 0..repeats {
                let opts = HinfOptions {
                    rel_tol: tol,
                    ..HinfOptions::default()
                };
                let t = Instant::now();
                let r = hinf_norm(&m.sys, &opts);
                times.push(t.elapsed().as_secs_f64());
                let opts = HinfOptions {
                    rel_tol: tol,
                    verify_upper: false,
                    ..HinfOptions::default()
                };
                let t = Instant::now();
                let _ = hinf_norm(&m.sys, &opts);
                times_unverified.push(t.elapsed().as_secs_f64());
                last = Some(r);
            }
            match last {
                Some(Ok(h)) => println!(
                    "{}",
                    serde_json::json!({
                        "file": path, "n": n, "gamma": h.gamma_upper, "gamma_lower": h.gamma_lower,
                        "median_s": median(times), "median_unverified_s": median(times_unverified), "repeats": repeats, "iterations": h.iterations
                    })
                ),
                Some(Err(e)) => {
                    eprintln!("{path}: {e}");
                    std::process::exit(4);
                }
                None => {}
            }
        }
    }
}
