//! Closed-form H∞ norms and OFP indices: D ≠ 0, the peak at ω = ∞ (pencil regime),
//! non-square systems, and the OFP bisection.

use faer::Mat;
use sei_numerics::hamiltonian::LevelMethod;
use sei_numerics::{hinf_norm, ofp_index, HinfOptions, NumericsError, OfpOptions, StateSpace};

fn ss(a: &[&[f64]], b: &[&[f64]], c: &[&[f64]], d: &[&[f64]]) -> StateSpace {
    let m = |r: &[&[f64]]| Mat::from_fn(r.len(), r[0].len(), |i, j| r[i][j]);
    StateSpace::new(m(a), m(b), m(c), m(d)).unwrap()
}

#[test]
fn first_order_with_feedthrough_peaks_at_dc() {
    // G = 1 + 1/(s+1): |G(0)| = 2 is the peak.
    let g = ss(&[&[-1.0]], &[&[1.0]], &[&[1.0]], &[&[1.0]]);
    let h = hinf_norm(&g, &HinfOptions::default()).unwrap();
    assert!(
        (h.gamma_upper - 2.0).abs() <= 2.0 * 1e-9 * (1.0 + 1e-6),
        "{h:?}"
    );
    assert!(h.gamma_lower <= 2.0 * (1.0 + 1e-15) && h.gamma_lower >= 2.0 * (1.0 - 1e-12));
    assert_eq!(h.peak_rad_s, 0.0);
}

#[test]
fn peak_at_infinity_uses_the_pencil() {
    // G = (s + 0.5)/(s + 1) = 1 - 0.5/(s+1): |G| rises from 0.5 to 1 at ω = ∞ = σ(D).
    let g = ss(&[&[-1.0]], &[&[1.0]], &[&[-0.5]], &[&[1.0]]);
    let h = hinf_norm(&g, &HinfOptions::default()).unwrap();
    assert!((h.gamma_upper - 1.0).abs() <= 2e-9, "{h:?}");
    assert!(h.peak_rad_s.is_infinite());
    assert_eq!(h.method, LevelMethod::Pencil);
    assert!(h.upper_check.unwrap().ok);
}

#[test]
fn resonance_norm_matches_closed_form() {
    // G = wn²/(s² + 2ζwn s + wn²): peak 1/(2ζ√(1-ζ²)) at wn√(1-2ζ²).
    for (zeta, wn) in [(0.05, 10.0), (1e-3, 1.0), (1e-5, 1e3), (0.3, 2.0)] {
        let g = ss(
            &[&[0.0, 1.0], &[-wn * wn, -2.0 * zeta * wn]],
            &[&[0.0], &[wn * wn]],
            &[&[1.0, 0.0]],
            &[&[0.0]],
        );
        let exact = 1.0 / (2.0 * zeta * (1.0f64 - zeta * zeta).sqrt());
        let h = hinf_norm(&g, &HinfOptions::default()).unwrap();
        let rel = (h.gamma_upper - exact).abs() / exact;
        assert!(
            rel < 1e-8,
            "ζ={zeta}: {} vs {exact} ({rel:e})",
            h.gamma_upper
        );
        assert!(h.gamma_lower <= exact * (1.0 + 1e-10));
        assert!((h.peak_rad_s - wn * (1.0 - 2.0 * zeta * zeta).sqrt()).abs() < 1e-4 * wn);
    }
}

#[test]
fn non_square_with_d() {
    // Static 2x1 D = [3; 4] plus a fast decaying state: norm ≥ 5 at ∞, and G(0) adds.
    let g = ss(&[&[-1.0]], &[&[1.0]], &[&[1.0], &[0.0]], &[&[3.0], &[4.0]]);
    let h = hinf_norm(&g, &HinfOptions::default()).unwrap();
    // |G(0)| = sqrt(4² + 4²) = √32 > 5
    assert!((h.gamma_upper - 32f64.sqrt()).abs() < 1e-8);
}

#[test]
fn tolerance_is_settable() {
    let g = ss(
        &[&[0.0, 1.0], &[-1.0, -0.2]],
        &[&[0.0], &[1.0]],
        &[&[1.0, 0.0]],
        &[&[0.0]],
    );
    for tol in [1e-3, 1e-6, 1e-12] {
        let h = hinf_norm(
            &g,
            &HinfOptions {
                rel_tol: tol,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(
            (h.gamma_upper - h.gamma_lower) / h.gamma_lower <= tol * (1.0 + 1e-3),
            "{tol}: {h:?}"
        ); // 1e-3: one ulp of γ against a 1e-12 width
    }
    assert!(matches!(
        hinf_norm(
            &g,
            &HinfOptions {
                rel_tol: 0.0,
                ..Default::default()
            }
        ),
        Err(NumericsError::Invalid { .. })
    ));
}

#[test]
fn unstable_and_marginal_are_refused_with_the_eigenvalue() {
    let g = ss(&[&[0.5]], &[&[1.0]], &[&[1.0]], &[&[0.0]]);
    match hinf_norm(&g, &HinfOptions::default()) {
        Err(NumericsError::NotHurwitz { re, .. }) => assert!((re - 0.5).abs() < 1e-12),
        other => panic!("{other:?}"),
    }
    let g = ss(
        &[&[0.0, 2.0], &[-2.0, 0.0]],
        &[&[0.0], &[1.0]],
        &[&[1.0, 0.0]],
        &[&[0.0]],
    );
    match hinf_norm(&g, &HinfOptions::default()) {
        Err(NumericsError::NotHurwitz { im, .. }) => assert!((im.abs() - 2.0).abs() < 1e-9),
        other => panic!("{other:?}"),
    }
}

#[test]
fn ofp_index_of_first_order_with_feedthrough() {
    // G = 1 + 1/(s+1) = (s+2)/(s+1): Re G/|G|² = (ω²+2)/(ω²+4), minimal 1/2 at ω = 0.
    let g = ss(&[&[-1.0]], &[&[1.0]], &[&[1.0]], &[&[1.0]]);
    let r = ofp_index(&g, &OfpOptions::default()).unwrap();
    assert!((r.rho_lower - 0.5).abs() < 1e-8, "{r:?}");
    assert!(r.rho_lower <= 0.5 * (1.0 + 1e-12));
}

#[test]
fn ofp_refuses_non_passive_and_non_square() {
    // G = -1/(s+1) is not passive.
    let g = ss(&[&[-1.0]], &[&[1.0]], &[&[-1.0]], &[&[0.1]]);
    assert!(matches!(
        ofp_index(&g, &OfpOptions::default()),
        Err(NumericsError::NotOfp(_))
    ));
    let g = ss(&[&[-1.0]], &[&[1.0]], &[&[1.0], &[1.0]], &[&[0.0], &[0.0]]);
    assert!(matches!(
        ofp_index(&g, &OfpOptions::default()),
        Err(NumericsError::NotSquare(..))
    ));
}

#[test]
fn passivated_static_gain_matches_the_formula() {
    // G = g (static, via a negligible state): G' = (κg + β)/(1 + αg).
    let (gain, alpha, beta, kappa) = (2.0, 0.1, 1.5, 0.4);
    let g = ss(&[&[-1e6]], &[&[0.0]], &[&[0.0]], &[&[gain]]);
    let p = sei_numerics::sei::passivated(&g, alpha, beta, kappa).unwrap();
    let expect = (kappa * gain + beta) / (1.0 + alpha * gain);
    assert!((p.d()[(0, 0)] - expect).abs() < 1e-14);
}

/// Two band-pass modes k·2ζωₙs/(s² + 2ζωₙs + ωₙ²) at 1 and 1000 rad/s peak at k each (their
/// tails change the other peak by ~1e-10): the higher one must win and be the witness, with
/// the first level test confirming it — whether the two are within the 1e-4 that sends both
/// candidates to a direct evaluation (1e-6 apart) or not (1e-3 apart).
#[test]
fn the_higher_of_two_near_equal_peaks_is_the_witness() {
    let zeta = 0.01;
    for dk in [1e-6, 1e-3] {
        let (w1, w2, k1, k2) = (1.0, 1e3, 1.0, 1.0 + dk);
        let sys = ss(
            &[
                &[0.0, 1.0, 0.0, 0.0],
                &[-w1 * w1, -2.0 * zeta * w1, 0.0, 0.0],
                &[0.0, 0.0, 0.0, 1.0],
                &[0.0, 0.0, -w2 * w2, -2.0 * zeta * w2],
            ],
            &[&[0.0], &[1.0], &[0.0], &[1.0]],
            &[&[0.0, 2.0 * zeta * w1 * k1, 0.0, 2.0 * zeta * w2 * k2]],
            &[&[0.0]],
        );
        let h = hinf_norm(&sys, &HinfOptions::default()).unwrap();
        assert!(
            (h.peak_rad_s / w2 - 1.0).abs() < 1e-6,
            "dk={dk}: peak {}",
            h.peak_rad_s
        );
        assert!(
            (h.gamma_lower - k2).abs() < 1e-9 * k2,
            "dk={dk}: {}",
            h.gamma_lower
        );
        assert!(h.gamma_upper >= h.gamma_lower, "dk={dk}");
        assert_eq!(h.iterations, 1, "dk={dk}");
    }
}
