//! The Hessenberg-form frequency response against the dense LU one, and its refusal at a pole.

use faer::Mat;
use sei_numerics::freq::{freq_response, HessenbergResponse, Modal};
use sei_numerics::StateSpace;

fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
}

/// A seeded stable system: random A shifted left of its spectral abscissa, random B, C, D.
fn system(n: usize, m: usize, p: usize, seed: u64) -> StateSpace {
    let mut s = seed;
    let mut a = Mat::from_fn(n, n, |_, _| lcg(&mut s));
    let abscissa = sei_numerics::eig::eigenvalues(&a)
        .unwrap()
        .iter()
        .map(|z| z.re)
        .fold(f64::NEG_INFINITY, f64::max);
    for i in 0..n {
        a[(i, i)] -= abscissa + 0.05;
    }
    let b = Mat::from_fn(n, m, |_, _| lcg(&mut s));
    let c = Mat::from_fn(p, n, |_, _| lcg(&mut s));
    let d = Mat::from_fn(p, m, |_, _| lcg(&mut s));
    StateSpace::new(a, b, c, d).unwrap()
}

/// Both solves are backward stable, so they agree to ε times the condition number of
/// jωI − A times ‖G‖; with the abscissa at −0.05 and ‖A‖ ~ n/√12 that stays below ~1e4.
#[test]
fn agrees_with_the_dense_solve() {
    for (n, m, p, seed) in [(1, 1, 1, 1), (2, 2, 2, 2), (9, 2, 3, 3), (40, 3, 2, 4)] {
        let sys = system(n, m, p, seed);
        let r = HessenbergResponse::new(&sys).unwrap();
        for w in [0.0, 1e-3, 0.1, 1.0, 3.7, 100.0, 1e6, f64::INFINITY] {
            let fast = r.response(w).unwrap();
            let dense = freq_response(&sys, w).unwrap();
            let scale = (0..p)
                .flat_map(|i| (0..m).map(move |j| (i, j)))
                .map(|(i, j)| dense[(i, j)].norm())
                .fold(0.0, f64::max);
            for i in 0..p {
                for j in 0..m {
                    let e = (fast[(i, j)] - dense[(i, j)]).norm();
                    assert!(e <= 1e-11 * scale, "n = {n}, ω = {w}: {e:e} vs {scale:e}");
                }
            }
        }
        // The modal form built on the same Hessenberg matrix reproduces it too.
        let modal = Modal::from_hessenberg(&r).unwrap();
        for w in [0.0, 0.5, 20.0] {
            let (a, b) = (modal.sigma_max(w), r.sigma_max(w).unwrap());
            assert!((a - b).abs() <= 1e-9 * b, "n = {n}, ω = {w}: {a} vs {b}");
        }
    }
}

/// The 2-state SISO system with `a` (the entries at (0,1), (1,0), (1,1)), B = [1; 2],
/// C = [1 2], D = 0.
fn two_states(a01: f64, a10: f64, a11: f64) -> StateSpace {
    let a = Mat::from_fn(2, 2, |i, j| match (i, j) {
        (0, 1) => a01,
        (1, 0) => a10,
        (1, 1) => a11,
        _ => 0.0,
    });
    StateSpace::new(
        a,
        Mat::from_fn(2, 1, |i, _| (i + 1) as f64),
        Mat::from_fn(1, 2, |_, j| (j + 1) as f64),
        Mat::zeros(1, 1),
    )
    .unwrap()
}

#[test]
fn a_pole_on_the_axis_is_an_error() {
    // A = [0 1; −1 0]: poles ±j, so G(j·1) does not exist.
    let sys = two_states(1.0, -1.0, 0.0);
    let r = HessenbergResponse::new(&sys).unwrap();
    assert!(r.response(1.0).is_err());
    assert!(r.response(2.0).is_ok());
    assert!(freq_response(&sys, 1.0).is_err());
    // A pole at 0 (A = [0 1; 0 −1]): the real LU of G(0) refuses it too.
    let sys = two_states(1.0, 0.0, -1.0);
    assert!(freq_response(&sys, 0.0).is_err());
    assert!(freq_response(&sys, 0.5).is_ok());
}

/// The modal form from faer's real-form eigendecomposition (`Modal::new`, real and complex
/// poles, p, m ≤ 2 and above) reproduces the dense solve: both are accurate to ε times the
/// eigenvector matrix's condition number (here ≲ 1e3) times ‖G‖.
#[test]
fn modal_form_agrees_with_the_dense_solve() {
    for (n, m, p, seed) in [(9, 2, 2, 5), (120, 2, 2, 6), (101, 3, 4, 7)] {
        let sys = system(n, m, p, seed);
        let modal = Modal::new(&sys).unwrap();
        let poles = modal.poles();
        assert!(poles.iter().any(|z| z.im == 0.0) && poles.iter().any(|z| z.im != 0.0));
        for w in [0.0, 0.05, 0.5, 3.0, 40.0] {
            let a = modal.sigma_max(w);
            let b = sei_numerics::freq::sigma_max_at(&sys, w).unwrap();
            assert!((a - b).abs() <= 1e-10 * b, "n = {n}, ω = {w}: {a} vs {b}");
        }
        // Its solve is backward stable (a few hundred ε on these well-conditioned bases).
        let e = modal.backward_error().unwrap();
        assert!(e <= 1e3 * f64::EPSILON, "n = {n}: backward error {e:e}");
        // Also with an input that only reaches D (a zero column of B, solved by x = 0; it
        // once made the error 0/0 and the modal form untrusted — found in review).
        let mut b = sei_numerics::dense::copy(sys.b());
        b.col_mut(m - 1).fill(0.0);
        let cut = StateSpace::new(
            sei_numerics::dense::copy(sys.a()),
            b,
            sei_numerics::dense::copy(sys.c()),
            sei_numerics::dense::copy(sys.d()),
        )
        .unwrap();
        let e = Modal::new(&cut).unwrap().backward_error().unwrap();
        assert!(
            e <= 1e3 * f64::EPSILON,
            "n = {n}, zero column: backward error {e:e}"
        );
    }
}
