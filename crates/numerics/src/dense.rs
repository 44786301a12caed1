//! Dense storage: faer matrices whose column padding is zero, and [`Square`], the plain
//! column-major slice the crate's own level-2 kernels work on.
//!
//! faer pads each column to a SIMD multiple and its matrix-product kernels compute on the
//! padding rows too (the results are discarded). faer 0.24's `Mat::zeros` writes only the
//! rows `0..nrows` (it is `Mat::from_fn`), so that padding — in `Mat::zeros`,
//! `Mat::from_fn`, `clone` and the results of faer's operator products — is whatever the
//! allocator returned; when it holds subnormal numbers every product pays the CPU's
//! microcode assist and runs many times slower (seen on the 60-state benchmark system while
//! profiling; not a pinned figure). The matrices this crate builds come from [`zeros`],
//! [`from_fn`] and [`copy`] instead, which write the padding too.

use faer::traits::ComplexField;
use faer::Mat;

/// A zero matrix, its column padding included: `Mat::zeros`, then the padding rows written
/// by growing the matrix into its own capacity (no reallocation) and truncating it back.
pub fn zeros<T: ComplexField>(nrows: usize, ncols: usize) -> Mat<T> {
    let mut m = Mat::<T>::zeros(nrows, ncols);
    zero_padding(&mut m);
    m
}

/// Writes zeros into rows `nrows..capacity` of every column of `m`.
fn zero_padding<T: ComplexField>(m: &mut Mat<T>) {
    let (nrows, ncols) = m.shape();
    let capacity = m.col_stride().unsigned_abs();
    if ncols > 0 && capacity > nrows {
        m.resize_with(capacity, ncols, |_, _| T::zero_impl());
        m.truncate(nrows, ncols);
    }
}

/// `Mat::from_fn` with the padding zeroed.
pub fn from_fn<T: ComplexField>(
    nrows: usize,
    ncols: usize,
    mut f: impl FnMut(usize, usize) -> T,
) -> Mat<T> {
    let mut m = zeros::<T>(nrows, ncols);
    for j in 0..ncols {
        for i in 0..nrows {
            m[(i, j)] = f(i, j);
        }
    }
    m
}

/// A copy of `m` with the padding zeroed.
pub fn copy<T: ComplexField>(m: &Mat<T>) -> Mat<T> {
    copy_of(m.as_ref())
}

/// A copy of the view `m` (a transpose, a factor inside a decomposition) with the padding
/// zeroed, without an intermediate owned copy.
pub fn copy_of<T: ComplexField>(m: faer::MatRef<'_, T>) -> Mat<T> {
    let mut out = zeros::<T>(m.nrows(), m.ncols());
    out.copy_from(m);
    out
}

/// A square column-major matrix as one plain slice: the working storage of the level-2
/// kernels that want whole columns as slices (the square-reduced reduction, the QR
/// iteration), where faer's strided views would cost bounds checks per entry.
pub(crate) struct Square {
    pub(crate) n: usize,
    pub(crate) data: Vec<f64>,
}

impl Square {
    pub(crate) fn from_mat(m: &Mat<f64>) -> Self {
        let n = m.nrows();
        let mut data = Vec::with_capacity(n * n);
        for j in 0..n {
            data.extend((0..n).map(|i| m[(i, j)]));
        }
        Self { n, data }
    }

    pub(crate) fn identity(n: usize) -> Self {
        let mut data = vec![0.0; n * n];
        for i in 0..n {
            data[i * n + i] = 1.0;
        }
        Self { n, data }
    }

    pub(crate) fn zeros(n: usize) -> Self {
        Self {
            n,
            data: vec![0.0; n * n],
        }
    }

    pub(crate) fn to_mat(&self) -> Mat<f64> {
        crate::dense::from_fn(self.n, self.n, |i, j| self.data[j * self.n + i])
    }

    #[inline(always)]
    pub(crate) fn at(&self, i: usize, j: usize) -> f64 {
        self.data[j * self.n + i]
    }

    #[inline(always)]
    pub(crate) fn at_mut(&mut self, i: usize, j: usize) -> &mut f64 {
        &mut self.data[j * self.n + i]
    }

    #[inline(always)]
    pub(crate) fn set(&mut self, i: usize, j: usize, x: f64) {
        self.data[j * self.n + i] = x;
    }

    #[inline(always)]
    pub(crate) fn col(&self, j: usize) -> &[f64] {
        &self.data[j * self.n..(j + 1) * self.n]
    }

    #[inline(always)]
    pub(crate) fn col_mut(&mut self, j: usize) -> &mut [f64] {
        &mut self.data[j * self.n..(j + 1) * self.n]
    }
}

/// $M = P^\top LU$ by Gaussian elimination with partial pivoting, the factors in $M$'s own
/// storage ($L$ strictly below the diagonal, unit diagonal implied). faer's `PartialPivLu`
/// copies $M$ and keeps $L$ and $U$ as two separate $n\times n$ matrices: at 2000 states,
/// complex, 192 MB at its peak and 128 MB held, against 64 MB here.
pub struct Lu<T: ComplexField> {
    factors: Mat<T>,
    forward: Vec<usize>,
    inverse: Vec<usize>,
}

impl<T: ComplexField> Lu<T> {
    /// Factors `m` (consumed) at the parallelism `par`.
    pub fn new(mut m: Mat<T>, par: faer::Par) -> Self {
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::linalg::lu::partial_pivoting::factor;
        let n = m.nrows();
        let mut forward = vec![0usize; n];
        let mut inverse = vec![0usize; n];
        let mut mem = MemBuffer::new(factor::lu_in_place_scratch::<usize, T>(
            n,
            n,
            par,
            Default::default(),
        ));
        factor::lu_in_place(
            m.as_mut(),
            &mut forward,
            &mut inverse,
            par,
            MemStack::new(&mut mem),
            Default::default(),
        );
        Self {
            factors: m,
            forward,
            inverse,
        }
    }

    /// `rhs` ← $M^{-1}$`rhs`.
    pub fn solve_in_place(&self, rhs: faer::MatMut<'_, T>, par: faer::Par) {
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::linalg::lu::partial_pivoting::solve;
        let n = self.factors.nrows();
        let perm = faer::perm::PermRef::new_checked(&self.forward, &self.inverse, n);
        let mut mem = MemBuffer::new(solve::solve_in_place_scratch::<usize, T>(
            n,
            rhs.ncols(),
            par,
        ));
        let lu = self.factors.as_ref();
        solve::solve_in_place(lu, lu, perm, rhs, par, MemStack::new(&mut mem));
    }

    /// $M^{-1}R$.
    pub fn solve(&self, rhs: faer::MatRef<'_, T>, par: faer::Par) -> Mat<T> {
        let mut x = copy_of(rhs);
        self.solve_in_place(x.as_mut(), par);
        x
    }
}

#[cfg(test)]
mod tests {
    use super::{from_fn, zero_padding, zeros, Lu};
    use faer::{c64, Par};

    /// The padding rows of a matrix are written by `zero_padding`: a 16×9 matrix of
    /// subnormals truncated to 13 rows keeps them in rows 13..16 (its capacity), and
    /// `zero_padding` replaces them by zeros without touching the 13 rows. `zeros` and
    /// `from_fn` call it on every matrix they return.
    #[test]
    fn padding_is_zero() {
        let mut m =
            faer::Mat::<f64>::from_fn(16, 9, |i, j| if i < 13 { (i + j) as f64 } else { 1e-310 });
        m.truncate(13, 9);
        let stride = m.col_stride().unsigned_abs();
        assert_eq!(stride, 16);
        // SAFETY: rows 13..16 of every column lie inside the allocation (the column stride
        // is the row capacity) and were initialised above.
        let pad =
            |m: &faer::Mat<f64>, i: usize, j: usize| unsafe { *m.as_ptr().add(j * stride + i) };
        assert_eq!(pad(&m, 14, 3), 1e-310);
        zero_padding(&mut m);
        assert_eq!(m.col_stride().unsigned_abs(), 16);
        for j in 0..9 {
            for i in 0..16 {
                let want = if i < 13 { (i + j) as f64 } else { 0.0 };
                let got = if i < 13 { m[(i, j)] } else { pad(&m, i, j) };
                assert_eq!(got, want, "({i}, {j})");
            }
        }
        let z = zeros::<f64>(13, 9);
        assert_eq!(z.col_stride().unsigned_abs(), 16);
        assert!((0..9).all(|j| (13..16).all(|i| pad(&z, i, j) == 0.0)));
        let f = from_fn(13, 9, |i, j| (i * j) as f64);
        assert!((0..9).all(|j| (13..16).all(|i| pad(&f, i, j) == 0.0)));
    }

    /// A seeded uniform stream in [−0.5, 0.5).
    fn stream(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        }
    }

    /// The backward error ‖MX − R‖/(‖M‖‖X‖ + ‖R‖) of the solve is at rounding level
    /// (≤ 10 n ε: Gaussian elimination with partial pivoting on a random matrix, growth
    /// factor O(1)), real and complex, sequential and on two threads, and the factors are
    /// those of `partial_piv_lu` (same pivots: same solution to rounding).
    #[test]
    fn solves_to_rounding_level() {
        let n = 120;
        let mut u = stream(7);
        let m = from_fn(n, n, |_, _| u());
        let r = from_fn(n, 3, |_, _| u());
        let mc = from_fn(n, n, |_, _| c64::new(u(), u()));
        let rc = from_fn(n, 3, |_, _| c64::new(u(), u()));
        let bound = 10.0 * n as f64 * f64::EPSILON;
        for par in [Par::Seq, Par::rayon(2)] {
            let x = Lu::new(m.clone(), par).solve(r.as_ref(), par);
            let res = (&m * &x - &r).norm_l2() / (m.norm_l2() * x.norm_l2() + r.norm_l2());
            assert!(res <= bound, "real: {res:e}");
            use faer::linalg::solvers::Solve;
            let y = m.partial_piv_lu().solve(&r);
            assert!((&x - &y).norm_l2() <= 1e3 * f64::EPSILON * y.norm_l2());
            let x = Lu::new(mc.clone(), par).solve(rc.as_ref(), par);
            let res = (&mc * &x - &rc).norm_l2() / (mc.norm_l2() * x.norm_l2() + rc.norm_l2());
            assert!(res <= bound, "complex: {res:e}");
            let y = mc.partial_piv_lu().solve(&rc);
            assert!((&x - &y).norm_l2() <= 1e3 * f64::EPSILON * y.norm_l2());
        }
    }
}
