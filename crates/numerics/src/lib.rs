//! Shared numerics of the SEI toolkit.
//!
//! | module | what it computes |
//! |---|---|
//! | [`ss`] | validated state-space systems $(A, B, C, D)$ |
//! | [`model_file`] | the JSON LTI model file format |
//! | [`eig`] | eigenvalues, the Hurwitz test of Lemma 3 |
//! | [`schur`] | small dense eigenproblems by the Francis double-shift QR iteration |
//! | [`scalar`] | overflow-safe scalar kernels (norm, complex division) |
//! | [`freq`] | $G(j\omega)$ and $\sigma_{\max}$ |
//! | [`balance`] | exact diagonal state balancing |
//! | [`dense`] | faer matrices with zeroed column padding (fast products) |
//! | [`hamiltonian`] | the level test $H(\gamma)$ and its pencil fallback |
//! | [`square_reduced`] | Van Loan's square-reduced Hamiltonian eigenvalues on $n\times n$ blocks |
//! | [`parallel`] | the orders from which computations use two threads |
//! | [`refine`] | refinement of undecided Hamiltonian eigenvalue clusters on $H$ itself |
//! | [`hinf`] | $\lVert G\rVert_\infty$ by Bruinsma–Steinbuch, with a certified bracket |
//! | [`riccati`] | independent bounded-real confirmation of an upper bound |
//! | [`sei`] | the passivated system an SEI creates (Lemma 2) |
//! | [`ofp`] | the output-feedback passivity index via $\lVert I - 2\rho G\rVert_\infty \le 1$ |
//!
//! Dense linear algebra is faer's.

pub mod balance;
pub mod dense;
pub mod eig;
pub mod eigs;
pub mod error;
pub mod freq;
pub mod hamiltonian;
pub mod hinf;
pub mod model_file;
pub mod ofp;
pub mod parallel;
pub mod refine;
pub mod riccati;
pub mod scalar;
pub mod schur;
pub mod sei;
pub mod square_reduced;
pub mod ss;

pub use error::{NumericsError, Result};

/// Makes faer run its dense kernels on the calling thread.
///
/// Measured on the 2-core reference machine (`docs/performance.md`): the nonsymmetric
/// eigenvalue solver is 3× faster sequentially than with faer's default thread pool at
/// 120×120 and still 1.4× faster at 800×800, which are the Hamiltonian sizes this crate
/// works with. The binaries call this at start-up; library users choose for themselves.
pub fn prefer_sequential() {
    faer::set_global_parallelism(faer::Par::Seq);
}
pub use hinf::{hinf_norm, HinfNorm, HinfOptions};
pub use ofp::{ofp_index, OfpIndex, OfpOptions};
pub use ss::StateSpace;
