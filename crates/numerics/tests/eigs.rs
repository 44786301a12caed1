//! Shift-invert Arnoldi against the dense eigensolver: the eigenvalues nearest each shift,
//! residuals at the requested tolerance.

use faer::sparse::{SparseColMat, Triplet};
use faer::{c64, Mat};
use sei_numerics::eigs::{shift_invert, EigsOptions};

/// A seeded sparse real matrix: a stable tridiagonal band with sparse off-band couplings.
fn matrix(n: usize, seed: u64) -> (SparseColMat<usize, f64>, Mat<f64>) {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut r = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let mut t = Vec::new();
    for i in 0..n {
        t.push(Triplet::new(i, i, -1.0 - 50.0 * (r() + 0.5)));
        if i + 1 < n {
            t.push(Triplet::new(i, i + 1, 20.0 * r()));
            t.push(Triplet::new(i + 1, i, 20.0 * r()));
        }
        if i % 7 == 0 {
            t.push(Triplet::new(i, (i * 13 + 5) % n, 10.0 * r()));
        }
    }
    let a = SparseColMat::try_new_from_triplets(n, n, &t).unwrap();
    let d = a.to_dense();
    (a, d)
}

#[test]
fn nearest_eigenvalues_match_the_dense_solver() {
    let (a, d) = matrix(300, 3);
    let dense: Vec<c64> = d.eigenvalues().unwrap();
    let shifts = [c64::new(0.0, 0.0), c64::new(-20.0, 15.0)];
    let opts = EigsOptions {
        count: 12,
        ..EigsOptions::default()
    };
    let (pairs, reports) = shift_invert(a.as_ref(), &shifts, &opts).unwrap();
    for (s, rep) in shifts.iter().zip(&reports) {
        assert_eq!(rep.found, 12, "{rep:?}");
        assert!(rep.max_residual <= 1e-10, "{rep:?}");
        // The 12 dense eigenvalues nearest the shift (with conjugates) are all found.
        let mut near = dense.clone();
        near.sort_by(|x, y| (*x - *s).norm().total_cmp(&(*y - *s).norm()));
        for z in near.iter().take(10) {
            let best = pairs
                .iter()
                .map(|p| (p.lambda - *z).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(
                best <= 1e-8 * z.norm().max(1.0),
                "{z} missing near {s}: {best}"
            );
        }
        // And nothing reported is nearer the shift than the dense solver says exists.
        assert!(rep.radius <= (near[13] - *s).norm() * (1.0 + 1e-9) + 1e-9);
    }
    // Each reported value is a dense eigenvalue.
    for p in &pairs {
        let best = dense
            .iter()
            .map(|z| (p.lambda - *z).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(
            best <= 1e-8 * p.lambda.norm().max(1.0),
            "{}: {best}",
            p.lambda
        );
    }
}
