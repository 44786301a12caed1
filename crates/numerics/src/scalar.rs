//! Scalar kernels that stay finite where the textbook formulas overflow or underflow
//! (squares of entries beyond 1e154 or below 1e-154): used by the eigensolver's reflectors
//! and back substitution ([`crate::schur`]) and the Hessenberg solve ([`crate::freq`]).

use faer::c64;

/// Euclidean norm of `x`, safe from overflow and underflow: the plain sum of squares when it
/// is comfortably inside double precision, else rescaled by the largest entry (as `dnrm2`).
pub fn norm2(x: &[f64]) -> f64 {
    let s: f64 = x.iter().map(|t| t * t).sum();
    if s.is_finite() && s > 1e-280 {
        return s.sqrt();
    }
    let big = x.iter().fold(0.0f64, |m, t| m.max(t.abs()));
    if !(big > 0.0 && big.is_finite()) {
        return if big.is_nan() { f64::NAN } else { big };
    }
    big * x.iter().map(|t| (t / big) * (t / big)).sum::<f64>().sqrt()
}

/// $a / b$ by Smith's algorithm (Smith 1962, ACM Algorithm 116): the ratio of $b$'s parts
/// instead of $|b|^2$, so it neither overflows nor underflows for representable quotients.
pub fn cdiv(a: c64, b: c64) -> c64 {
    if b.re.abs() >= b.im.abs() {
        let r = b.im / b.re;
        let den = b.re + b.im * r;
        c64::new((a.re + a.im * r) / den, (a.im - a.re * r) / den)
    } else {
        let r = b.re / b.im;
        let den = b.im + b.re * r;
        c64::new((a.re * r + a.im) / den, (a.im * r - a.re) / den)
    }
}
