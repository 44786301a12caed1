//! When this crate uses the second core: the orders from which a computation is split over
//! threads (rayon, faer's `Par::rayon`). The binaries run faer sequentially
//! ([`crate::prefer_sequential`]); these thresholds opt large problems back in, measured on
//! the 2-core reference machine (`docs/performance.md`).

use faer::Par;

/// Order from which the square-reduced reduction runs its two halves on two threads and its
/// matrix products in parallel ([`crate::square_reduced`]): below it a fork per step costs
/// more than it saves (at 200 states a threshold of 128 made the certified norm slower, at
/// 400 states 256 made the reduction ~1.3× faster; `scripts/bench_peer.py`).
pub const PARALLEL_MIN: usize = 256;

/// Order from which faer's dense eigendecomposition ([`crate::schur`] above its own range)
/// and the refinement's two factorisations ([`crate::refine`]) use two threads:
/// in `examples/eig_bench.rs` ("ours vectors" against faer's sequential solver, this
/// threshold set to 0 for the smaller sizes) two threads took 1.3–2.2× longer at 300 and 600
/// states, about as long at 1000, and 8–14 % less at 2000 (`docs/performance.md`).
pub const DENSE_PARALLEL_MIN: usize = 1500;

/// faer's parallelism for a dense factorisation of order `n`.
pub fn dense(n: usize) -> Par {
    if n >= DENSE_PARALLEL_MIN {
        Par::rayon(0)
    } else {
        Par::Seq
    }
}
