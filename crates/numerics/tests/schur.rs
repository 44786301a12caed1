//! The small-matrix Francis QR eigensolver (`sei_numerics::schur`): backward error of every
//! eigenpair, agreement of the eigenvalues with faer's solver, and the hard cases of the QR
//! iteration (zero, triangular, Jordan, repeated, exceptional-shift and Hessenberg inputs).

use faer::{c64, Mat};
use sei_numerics::schur::{eigen, eigen_hessenberg, eigenvalues, eigenvalues_hessenberg};

fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
}

fn random(n: usize, seed: u64) -> Mat<f64> {
    let mut s = seed;
    Mat::from_fn(n, n, |_, _| lcg(&mut s))
}

fn fro(a: &Mat<f64>) -> f64 {
    sei_numerics::eig::fro(a)
}

/// max_k ‖A v_k − λ_k v_k‖ / ‖A‖_F for unit v_k: a backward-stable solver gives a small
/// multiple of n·ε.
fn residual(a: &Mat<f64>, values: &[c64], v: &Mat<c64>) -> f64 {
    let n = a.nrows();
    let mut worst = 0.0f64;
    for k in 0..n {
        let mut r = 0.0;
        for i in 0..n {
            let mut s = -values[k] * v[(i, k)];
            for j in 0..n {
                s += a[(i, j)] * v[(j, k)];
            }
            r += s.norm_sqr();
        }
        let vn: f64 = (0..n).map(|i| v[(i, k)].norm_sqr()).sum::<f64>();
        assert!((vn.sqrt() - 1.0).abs() < 1e-12, "column {k} not unit");
        worst = worst.max(r.sqrt());
    }
    worst / fro(a).max(f64::MIN_POSITIVE)
}

/// Greedy matching distance between two eigenvalue lists.
fn match_distance(a: &[c64], b: &[c64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let mut used = vec![false; b.len()];
    let mut worst = 0.0f64;
    for x in a {
        let (k, d) = b
            .iter()
            .enumerate()
            .filter(|(k, _)| !used[*k])
            .map(|(k, y)| (k, (x - y).norm()))
            .min_by(|p, q| p.1.total_cmp(&q.1))
            .unwrap();
        used[k] = true;
        worst = worst.max(d);
    }
    worst
}

fn conjugate_pairs(values: &[c64]) {
    for x in values.iter().filter(|z| z.im != 0.0) {
        assert!(
            values.iter().any(|y| y.re == x.re && y.im == -x.im),
            "{x} has no exact conjugate in {values:?}"
        );
    }
}

#[test]
fn random_matrices_backward_stable_and_agree_with_faer() {
    for (n, seed) in [
        (1, 1),
        (2, 2),
        (3, 3),
        (4, 4),
        (7, 5),
        (8, 6),
        (17, 7),
        (40, 8),
        (100, 9),
    ] {
        let a = random(n, seed);
        let e = eigen(&a).unwrap();
        let r = residual(&a, &e.values, &e.vectors);
        assert!(
            r < 20.0 * n as f64 * f64::EPSILON,
            "n = {n}: residual {r:e}"
        );
        conjugate_pairs(&e.values);
        let only = eigenvalues(&a).unwrap();
        conjugate_pairs(&only);
        let reference: Vec<c64> = a.eigenvalues().unwrap();
        // Random matrices' eigenvalues have condition numbers ≲ 1e3 at these sizes.
        let d1 = match_distance(&e.values, &reference);
        let d2 = match_distance(&only, &reference);
        assert!(d1.max(d2) < 1e-11 * fro(&a), "n = {n}: {d1:e} {d2:e}");
    }
}

#[test]
fn hessenberg_inputs_skip_the_reduction() {
    for (n, seed) in [(5, 11), (30, 12)] {
        let mut h = random(n, seed);
        for j in 0..n {
            for i in j + 2..n {
                h[(i, j)] = 0.0;
            }
        }
        let e = eigen_hessenberg(&h).unwrap();
        assert!(residual(&h, &e.values, &e.vectors) < 20.0 * n as f64 * f64::EPSILON);
        let only = eigenvalues_hessenberg(&h).unwrap();
        let reference: Vec<c64> = h.eigenvalues().unwrap();
        assert!(match_distance(&only, &reference) < 1e-11 * fro(&h));
    }
}

#[test]
fn structured_hard_cases() {
    let n = 6;
    // Zero matrix: all eigenvalues 0, any basis.
    let z = Mat::<f64>::zeros(n, n);
    let e = eigenvalues(&z).unwrap();
    assert!(e.iter().all(|x| x.norm() == 0.0));
    // Upper triangular: eigenvalues exactly the diagonal.
    let t = Mat::from_fn(n, n, |i, j| if i <= j { (1 + i + j) as f64 } else { 0.0 });
    let mut e: Vec<f64> = eigenvalues(&t).unwrap().iter().map(|x| x.re).collect();
    e.sort_by(f64::total_cmp);
    let diag: Vec<f64> = (0..n).map(|i| (1 + 2 * i) as f64).collect();
    assert_eq!(e, diag);
    // A cyclic shift (all eigenvalues on the unit circle; the QR iteration's classic stall,
    // broken by the exceptional shifts).
    let p = Mat::from_fn(n, n, |i, j| if (j + 1) % n == i { 1.0 } else { 0.0 });
    let ev = eigen(&p).unwrap();
    assert!(residual(&p, &ev.values, &ev.vectors) < 100.0 * f64::EPSILON);
    for x in &ev.values {
        assert!((x.norm() - 1.0).abs() < 1e-13, "{x}");
    }
    // A Jordan block: eigenvalue 2 of multiplicity 6, computed to ~ε^(1/6).
    let j = Mat::from_fn(n, n, |i, k| {
        if i == k {
            2.0
        } else if k == i + 1 {
            1.0
        } else {
            0.0
        }
    });
    for x in eigenvalues(&j).unwrap() {
        assert!((x - 2.0).norm() < 1e-2, "{x}");
    }
    // Rotation blocks with widely different scales and an exact double real eigenvalue.
    let mut b = Mat::<f64>::zeros(n, n);
    b[(0, 0)] = -1e-6;
    b[(0, 1)] = 1e6;
    b[(1, 0)] = -1e6;
    b[(1, 1)] = -1e-6;
    b[(2, 2)] = -3.0;
    b[(3, 3)] = -3.0;
    b[(4, 4)] = 1e-8;
    b[(4, 5)] = -1.0;
    b[(5, 4)] = 1.0;
    b[(5, 5)] = 1e-8;
    let q = {
        // A seeded orthogonal similarity (QR of a random matrix) mixes the blocks.
        let r = random(n, 21);
        r.qr().compute_Q()
    };
    let a = &q * &b * q.transpose();
    let e = eigen(&a).unwrap();
    assert!(residual(&a, &e.values, &e.vectors) < 100.0 * n as f64 * f64::EPSILON);
    let want = [
        c64::new(-1e-6, 1e6),
        c64::new(-1e-6, -1e6),
        c64::new(-3.0, 0.0),
        c64::new(-3.0, 0.0),
        c64::new(1e-8, 1.0),
        c64::new(1e-8, -1.0),
    ];
    // Absolute accuracy ε‖A‖ ≈ 2e-10 (the double eigenvalue −3 is semisimple: no √ε loss).
    assert!(match_distance(&e.values, &want) < 1e-8, "{:?}", e.values);
}

/// Eigenvalues scale with the matrix far beyond where squares of entries overflow (1e160)
/// or underflow (1e-170): the reflector norms and the 2×2 blocks are computed scaled.
#[test]
fn extreme_scales_keep_their_eigenvalues() {
    let a = random(7, 31);
    let reference = eigenvalues(&a).unwrap();
    for s in [1e160, 1e-170] {
        let scaled = Mat::from_fn(7, 7, |i, j| a[(i, j)] * s);
        let ev: Vec<c64> = eigenvalues(&scaled)
            .unwrap()
            .iter()
            .map(|z| z / s)
            .collect();
        let d = match_distance(&ev, &reference);
        assert!(d < 1e-12 * fro(&a), "scale {s:e}: {d:e}");
        // (Scaled back: the residual's own squares would overflow or underflow.)
        let e = eigen(&scaled).unwrap();
        let values: Vec<c64> = e.values.iter().map(|z| z / s).collect();
        assert!(residual(&a, &values, &e.vectors) < 200.0 * f64::EPSILON);
    }
}

#[test]
fn non_finite_and_non_square_inputs_are_errors() {
    let mut a = random(4, 3);
    a[(1, 2)] = f64::NAN;
    assert!(eigenvalues(&a).is_err());
    assert!(eigen(&a).is_err());
    assert!(eigenvalues(&Mat::<f64>::zeros(2, 3)).is_err());
}
