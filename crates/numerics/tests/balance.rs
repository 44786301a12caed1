//! Balancing a matrix before its eigenvalues (`balance::matrix_scales`): the similarity is
//! exact (powers of two), it shrinks the norm of a badly scaled matrix, and the eigenvalues
//! of the balanced matrix are accurate where the unbalanced solve is not.

use faer::Mat;
use sei_numerics::balance::{matrix_scales, similarity};

/// B, well scaled (diagonal 1..n, off-diagonal 0.5/(1 + |r − c|)), and A = T·B·T⁻¹ for
/// T = diag(10^(±6(i + 1)/n)), alternating: the same eigenvalues, a norm about 1e11.
fn pair(n: usize) -> (Mat<f64>, Mat<f64>) {
    let t: Vec<f64> = (0..n)
        .map(|i| 10f64.powf(if i % 2 == 0 { 6.0 } else { -6.0 } * (i as f64 + 1.0) / n as f64))
        .collect();
    let b = Mat::from_fn(n, n, |r, c| match r == c {
        true => (r + 1) as f64,
        false => 0.5 / (1.0 + r.abs_diff(c) as f64),
    });
    let a = Mat::from_fn(n, n, |r, c| t[r] * b[(r, c)] / t[c]);
    (b, a)
}

fn sorted(m: &Mat<f64>) -> Vec<faer::c64> {
    let mut ev = m.eigenvalues().unwrap();
    ev.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
    ev
}

/// The largest relative difference of the eigenvalues of `m` from `reference`'s.
fn worst_error(m: &Mat<f64>, reference: &[faer::c64]) -> f64 {
    sorted(m)
        .iter()
        .zip(reference)
        .map(|(x, y)| (x - y).norm() / y.norm())
        .fold(0.0, f64::max)
}

#[test]
fn balancing_is_exact_and_restores_the_eigenvalues_accuracy() {
    let n = 12;
    let (well, a) = pair(n);
    let reference = sorted(&well);
    let t = matrix_scales(&a);
    assert!(t.iter().all(|s| s.log2().fract() == 0.0), "powers of two");
    let b = similarity(&a, &t);
    // Exact: undoing the similarity gives A back bit for bit.
    let back = similarity(&b, &t.iter().map(|s| 1.0 / s).collect::<Vec<_>>());
    assert!((0..n).all(|r| (0..n).all(|c| back[(r, c)] == a[(r, c)])));
    let norm = |m: &Mat<f64>| {
        (0..n)
            .map(|c| (0..n).map(|r| m[(r, c)].abs()).sum::<f64>())
            .fold(0.0, f64::max)
    };
    assert!(
        norm(&a) > 1e10 && norm(&b) < 1e2,
        "{} {}",
        norm(&a),
        norm(&b)
    );
    // Balanced, the eigenvalues are those of B to a few ε (B is well conditioned);
    // unbalanced, the backward error ε‖A‖ ≈ 1e-5 shows.
    let (e_raw, e_bal) = (worst_error(&a, &reference), worst_error(&b, &reference));
    eprintln!("relative eigenvalue error: unbalanced {e_raw:.1e}, balanced {e_bal:.1e}");
    assert!(e_bal < 1e-12, "{e_bal}");
    assert!(e_raw > 100.0 * e_bal, "{e_raw} {e_bal}");
}
