//! When this crate uses more than one thread: the orders from which a computation is split
//! (rayon, faer's `Par::rayon`). The binaries run faer sequentially
//! ([`crate::prefer_sequential`]); these thresholds opt large problems back in, measured on
//! the 2-core reference machine (`docs/performance.md`).
//!
//! faer's parallel products split some sums into one partial sum per task, so the rounding
//! of a result depends on the number of tasks: it is fixed at [`THREADS`] (not the machine's
//! core count), and results are the same on every machine whatever its cores.

use faer::Par;

/// Tasks of every parallel faer call (the reference machine's cores).
pub const THREADS: usize = 2;

/// Order from which the square-reduced reduction runs its two halves side by side and its
/// matrix products in parallel ([`crate::square_reduced`]), `hinf_norm` runs on a pool thread,
/// the ranking's independent LU evaluations run side by side ([`map`]), the refinement's
/// factorisations and the Riccati check's product pairs are forked (`rayon::join`) and its
/// solve for X and residual product run on [`THREADS`] tasks: below it a fork per step costs more than it saves (at 200 states a
/// threshold of 128 made the certified norm slower, at 400 states 256 made the reduction
/// ~1.3× faster; `scripts/bench_peer.py`).
pub const PARALLEL_MIN: usize = 256;

/// Matrix order from which faer's dense eigendecomposition ([`crate::schur`] above its own
/// range) uses [`THREADS`] tasks — A's from 1500 states, the general solver's $2n\times 2n$
/// $H$ from 750: in `examples/eig_bench.rs` ("ours vectors" against faer's sequential
/// solver, this threshold set to 0 for the smaller sizes) two threads took 1.3–2.2× longer
/// at 300 and 600, about as long at 1000, and 8–14 % less at 2000 (`docs/performance.md`).
pub const DENSE_PARALLEL_MIN: usize = 1500;

/// faer's parallelism for products on a problem of order `n` ([`PARALLEL_MIN`]).
pub fn products(n: usize) -> Par {
    if n >= PARALLEL_MIN {
        Par::rayon(THREADS)
    } else {
        Par::Seq
    }
}

/// faer's parallelism for a dense eigendecomposition of order `n` ([`DENSE_PARALLEL_MIN`]).
pub fn dense(n: usize) -> Par {
    if n >= DENSE_PARALLEL_MIN {
        Par::rayon(THREADS)
    } else {
        Par::Seq
    }
}

/// Runs `f` on a thread of rayon's pool from [`PARALLEL_MIN`] states (`n`), inline below
/// (and inline when already on one). The calling thread then holds no copy of the
/// matrix-product kernel's per-thread packing buffer (2 × L3, 67 MB on the reference
/// machine) beside those of the pool's workers: `hinf_norm`, `ofp_index`.
pub fn on_pool<T: Send>(n: usize, f: impl FnOnce() -> T + Send) -> T {
    if n >= PARALLEL_MIN {
        rayon::join(f, || ()).0
    } else {
        f()
    }
}

/// `f` at each of `points`, in at most [`THREADS`] tasks side by side on rayon's pool from
/// [`PARALLEL_MIN`] states (`n`), in order below; the results in the order of `points`
/// either way. For independent $O(n^3)$ evaluations (an LU each) that would otherwise leave
/// the second core idle; the task count, not the machine's cores, bounds how many n×n
/// matrices are alive at once.
pub fn map<T: Send>(n: usize, points: &[f64], f: impl Fn(f64) -> T + Sync) -> Vec<T> {
    if n >= PARALLEL_MIN {
        use rayon::prelude::*;
        points
            .par_iter()
            .with_min_len(points.len().div_ceil(THREADS))
            .map(|&x| f(x))
            .collect()
    } else {
        points.iter().map(|&x| f(x)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::{map, PARALLEL_MIN};

    /// Side by side or in order, the results keep the points' order, and `?` over them
    /// returns the first error in that order.
    #[test]
    fn map_keeps_the_order() {
        let points: Vec<f64> = (0..7).map(f64::from).collect();
        for n in [1, PARALLEL_MIN] {
            let r = map(n, &points, |x| x * x);
            assert_eq!(r, points.iter().map(|x| x * x).collect::<Vec<_>>());
            let r: Result<Vec<f64>, f64> =
                map(n, &points, |x| if x >= 3.0 { Err(x) } else { Ok(x) })
                    .into_iter()
                    .collect();
            assert_eq!(r, Err(3.0));
        }
    }
}
