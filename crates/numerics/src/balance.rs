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
    let n = sys.nstates();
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
            for k in 0..sys.noutputs() {
                col += (c[(k, i)] * t[i]).abs();
            }
            for k in 0..sys.ninputs() {
                row += (b[(i, k)] / t[i]).abs();
            }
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

/// The balanced system.
pub fn balance(sys: &StateSpace) -> StateSpace {
    let t = balancing_scales(sys);
    sys.diagonal_similarity(&t)
}
