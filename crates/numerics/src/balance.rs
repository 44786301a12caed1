//! Diagonal state balancing (the idea of LAPACK's `gebal` and SLICOT's `TB01ID`).
//!
//! Finds powers of two $t_i$ so that, in $(T^{-1}AT, T^{-1}B, CT)$, the off-diagonal
//! row and column 1-norms of the system matrix $\begin{bmatrix}A & B\\ C & 0\end{bmatrix}$
//! are balanced state by state. Powers of two make the transform exact, and $G(s)$
//! is unchanged, so the H∞ norm of the balanced system is that of the original.

use crate::ss::StateSpace;

/// The scaling vector $t$ (powers of two).
pub fn balancing_scales(sys: &StateSpace) -> Vec<f64> {
    let (a, b, c) = (sys.a(), sys.b(), sys.c());
    scales(a, |i, t| {
        let col: f64 = (0..sys.noutputs()).map(|k| (c[(k, i)] * t).abs()).sum();
        let row: f64 = (0..sys.ninputs()).map(|k| (b[(i, k)] / t).abs()).sum();
        (col, row)
    })
}

/// The scaling vector $t$ (powers of two) of a square matrix alone: $T^{-1}AT$ has its
/// off-diagonal row and column 1-norms balanced, so its norm is near the smallest a
/// diagonal similarity gives, and an eigensolver's backward error $\varepsilon\lVert
/// T^{-1}AT\rVert$ is that much smaller (the eigenvalues are those of $A$; an eigenvector
/// $y$ of $T^{-1}AT$ is $x = Ty$ of $A$). What LAPACK's `geev` does by default and faer's
/// eigensolver does not.
pub fn matrix_scales(a: &faer::Mat<f64>) -> Vec<f64> {
    scales(a, |_, _| (0.0, 0.0))
}

/// $T^{-1}AT$ for the scales $t$ of [`matrix_scales`].
pub fn similarity(a: &faer::Mat<f64>, t: &[f64]) -> faer::Mat<f64> {
    crate::dense::from_fn(a.nrows(), a.ncols(), |r, c| a[(r, c)] * t[c] / t[r])
}

/// The balancing sweeps (Parlett–Reinsch, radix 2): `extra(i, t_i)` adds the column and
/// row norms from outside A (a system's C column and B row of state i).
fn scales(a: &faer::Mat<f64>, extra: impl Fn(usize, f64) -> (f64, f64)) -> Vec<f64> {
    let n = a.nrows();
    let mut t = vec![1.0f64; n];
    let radix = 2.0f64;
    for _sweep in 0..64 {
        let mut changed = false;
        for i in 0..n {
            let mut col = 0.0;
            let mut row = 0.0;
            for j in 0..n {
                if j != i {
                    col += (a[(j, i)] * t[i] / t[j]).abs();
                    row += (a[(i, j)] * t[j] / t[i]).abs();
                }
            }
            let (ec, er) = extra(i, t[i]);
            col += ec;
            row += er;
            if col == 0.0 || row == 0.0 || !col.is_finite() || !row.is_finite() {
                continue;
            }
            let s = col + row;
            let mut f = 1.0;
            let (mut cc, mut rr) = (col, row);
            // Each loop moves the exponent of f by one; 2200 steps span every finite
            // double, so the loops are bounded whatever the data.
            for _ in 0..2200 {
                if !(cc < rr / radix) {
                    break;
                }
                cc *= radix;
                rr /= radix;
                f *= radix;
            }
            for _ in 0..2200 {
                if !(cc >= rr * radix) {
                    break;
                }
                cc /= radix;
                rr *= radix;
                f /= radix;
            }
            if !(f.is_finite() && f > 0.0 && (t[i] * f).is_normal()) {
                continue;
            }
            if cc + rr < 0.95 * s {
                t[i] *= f;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    t
}

/// The balanced system: `sys` itself when every scale is 1 (no copy of a large $A$).
pub fn balance(sys: &StateSpace) -> std::borrow::Cow<'_, StateSpace> {
    let t = balancing_scales(sys);
    if t.iter().all(|&s| s == 1.0) {
        std::borrow::Cow::Borrowed(sys)
    } else {
        std::borrow::Cow::Owned(sys.diagonal_similarity(&t))
    }
}
