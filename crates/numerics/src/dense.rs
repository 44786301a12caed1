//! faer matrices whose column padding is zero.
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
    let mut out = Mat::<T>::zeros(m.nrows(), m.ncols());
    out.copy_from(m);
    out
}
