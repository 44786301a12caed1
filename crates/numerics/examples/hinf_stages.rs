//! Times the stages of one H∞ level test on a model file, at the level ‖G‖∞·(1 + 1e-9),
//! for `docs/performance.md`: the modal form of A (as `hinf_norm` builds it), one LU evaluation of
//! σ_max, the square-reduced reduction
//! (forced, whatever the size), the eigendecomposition of W, a cluster refinement, and the
//! general 2n×2n eigendecomposition it replaces (skipped with `--no-general`).
//!
//! `cargo build --release -p sei-numerics --example hinf_stages`
//! `target/release/examples/hinf_stages MODEL.json [--no-general]`

use sei_numerics::hamiltonian::{assemble, blocks, norm_from_blocks};
use sei_numerics::model_file::parse_models;
use sei_numerics::refine::refine_cluster;
use sei_numerics::square_reduced::square_reduce;
use std::time::Instant;

// The allocator of the binaries (`gain-cert`), so the bench times what a user runs.
#[global_allocator]
static ALLOCATOR: sei_io::memory::Allocator = sei_io::memory::ALLOCATOR;

fn timed<R>(what: &str, f: impl FnOnce() -> R) -> R {
    let t = Instant::now();
    let r = f();
    println!("{what:<40} {:>10.3} s", t.elapsed().as_secs_f64());
    r
}

fn main() {
    sei_numerics::prefer_sequential();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(path) = args.iter().find(|a| !a.starts_with("--")) else {
        eprintln!("usage: hinf_stages MODEL.json [--no-general]");
        std::process::exit(2);
    };
    let general = !args.iter().any(|a| a == "--no-general");
    let model = std::fs::read_to_string(path)
        .map_err(|e| e.to_string())
        .and_then(|t| parse_models(&t, usize::MAX).map_err(|e| e.to_string()))
        .map(|mut m| m.remove(0));
    let model = match model {
        Ok(m) => m,
        Err(e) => {
            eprintln!("{path}: {e}");
            std::process::exit(3);
        }
    };
    let norm = match timed("hinf_norm (default, certified)", || {
        sei_numerics::hinf_norm(&model.sys, &Default::default())
    }) {
        Ok(h) => h.gamma_upper,
        Err(e) => {
            eprintln!("{path}: {e}");
            std::process::exit(4);
        }
    };
    let sys = sei_numerics::balance::balance(&model.sys);
    println!("n = {}, gamma = {norm:.12e}", sys.nstates());
    // The modal form as hinf_norm builds it: from the Hessenberg form up to
    // schur::VECTORS_MAX states, from faer's eigendecomposition of A above.
    if sys.nstates() <= sei_numerics::schur::VECTORS_MAX {
        let resp = timed("Hessenberg form of A", || {
            sei_numerics::freq::HessenbergResponse::new(&sys)
        });
        if let Ok(resp) = &resp {
            let _ = timed("modal form (complex Schur form of H_A)", || {
                sei_numerics::freq::Modal::from_hessenberg(resp).is_some()
            });
        }
    } else {
        let _ = timed("modal form (eigendecomposition of A)", || {
            sei_numerics::freq::Modal::new(&sys).is_some()
        });
    }
    let _ = timed("LU evaluation of sigma_max at 1 rad/s", || {
        sei_numerics::freq::sigma_max_at(&sys, 1.0).is_ok()
    });
    let hb = blocks(&sys, norm * (1.0 + 1e-9));
    // (W is formed from the orthogonal factor, so the reduction always accumulates it.)
    let sr = timed("square-reduced reduction", || square_reduce(&hb, true));
    let _ = timed("eigenvalues of W", || {
        sei_numerics::schur::eigenvalues_hessenberg(&sr.w).is_ok()
    });
    let _ = timed("eigendecomposition of W", || {
        sei_numerics::schur::eigen_hessenberg(&sr.w).is_ok()
    });
    let nh = norm_from_blocks(&hb);
    let _ = timed("refinement of a pair near j·1 rad/s", || {
        refine_cluster(&hb, nh, 1.0, 1e-6, 0.5, 2).is_some()
    });
    if general {
        let h = assemble(&hb);
        let _ = timed("general 2n×2n eigendecomposition of H", || {
            sei_numerics::schur::eigen(&h).is_ok()
        });
    }
}
