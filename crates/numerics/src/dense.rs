//! Dense storage: faer matrices whose column padding is zero, and [`Square`], the plain
//! column-major slice the crate's own level-2 kernels work on.
//!
//! faer pads each column to a SIMD multiple and its matrix-product kernels compute on the
//! padding rows too (the results are discarded). `Mat::from_fn` and `clone` leave that
//! padding as whatever the allocator returned; when it holds subnormal numbers every
//! product pays the CPU's microcode assist and runs many times slower (seen on the 60-state
//! benchmark system while profiling; not a pinned figure). Every matrix this crate
//! multiplies is built here instead.

use faer::traits::ComplexField;
use faer::Mat;

/// `Mat::from_fn` with the padding zeroed.
pub fn from_fn<T: ComplexField>(
    nrows: usize,
    ncols: usize,
    mut f: impl FnMut(usize, usize) -> T,
) -> Mat<T> {
    let mut m = Mat::<T>::zeros(nrows, ncols);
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
    let mut out = Mat::<T>::zeros(m.nrows(), m.ncols());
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

/// Solves $MX = R$ in place (`rhs` ← $X$) by Gaussian elimination with partial pivoting,
/// factoring `m` in its own storage: `Mat::partial_piv_lu` copies $M$ first, one more
/// $n\times n$ matrix at the peak (64 MB complex at 2000 states).
pub fn lu_solve<T: ComplexField>(mut m: Mat<T>, rhs: faer::MatMut<'_, T>, par: faer::Par) {
    use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
    use faer::linalg::lu::partial_pivoting::{factor, solve};
    let n = m.nrows();
    let mut perm = vec![0usize; n];
    let mut perm_inv = vec![0usize; n];
    let mut mem = MemBuffer::new(StackReq::any_of(&[
        factor::lu_in_place_scratch::<usize, T>(n, n, par, Default::default()),
        solve::solve_in_place_scratch::<usize, T>(n, rhs.ncols(), par),
    ]));
    let stack = MemStack::new(&mut mem);
    let (_, p) = factor::lu_in_place(
        m.as_mut(),
        &mut perm,
        &mut perm_inv,
        par,
        stack,
        Default::default(),
    );
    solve::solve_in_place(m.as_ref(), m.as_ref(), p, rhs, par, stack);
}
