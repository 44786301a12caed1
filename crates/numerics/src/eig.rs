//! Eigenvalues of real matrices and the Hurwitz test of Lemma 3 (`lemma: Khalil`).

use crate::error::{NumericsError, Result};
use faer::{c64, Mat};

/// Frobenius norm.
pub fn fro(m: &Mat<f64>) -> f64 {
    let mut s = 0.0;
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            s += m[(i, j)] * m[(i, j)];
        }
    }
    s.sqrt()
}

/// Eigenvalues of a real square matrix (complex pairs included).
pub fn eigenvalues(a: &Mat<f64>) -> Result<Vec<c64>> {
    crate::schur::eigenvalues(a)
}

/// The margin below which a real part counts as "not strictly negative":
/// a few hundred roundoffs of ‖A‖, so an integrator computed as 1e-17 is refused.
pub fn hurwitz_margin(a: &Mat<f64>) -> f64 {
    256.0 * f64::EPSILON * fro(a)
}

/// Checks that every eigenvalue of `A` has real part < −margin and returns the eigenvalues.
/// The error carries the eigenvalue with the largest real part.
pub fn require_hurwitz(a: &Mat<f64>) -> Result<Vec<c64>> {
    let ev = eigenvalues(a)?;
    check_hurwitz(a, &ev)?;
    Ok(ev)
}

/// The Hurwitz test on eigenvalues `ev` already computed for `a`.
pub fn check_hurwitz(a: &Mat<f64>, ev: &[c64]) -> Result<()> {
    let margin = hurwitz_margin(a);
    if let Some(worst) = ev.iter().copied().max_by(|x, y| x.re.total_cmp(&y.re)) {
        if worst.re >= -margin {
            return Err(NumericsError::NotHurwitz {
                re: worst.re,
                im: worst.im,
                margin,
            });
        }
    }
    Ok(())
}

/// Spectral abscissa: max Re λ.
pub fn spectral_abscissa(ev: &[c64]) -> f64 {
    ev.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max)
}
