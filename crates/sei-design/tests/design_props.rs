//! Properties of every design the tool emits: for γ over 1e-3…1e3, σ targets over six
//! decades around 1/γ, and both objectives, both constraints of Lemma 2 hold strictly with the
//! requested margin and the reported σ is ½(1/β + α/κ) = the target.

use proptest::prelude::*;
use sei_design::constraints::{check, sigma};
use sei_design::design::{default_sigma, design, Objective};

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]
    #[test]
    fn designs_satisfy_lemma_2_strictly(lg in -3.0f64..3.0, ls in -3.0f64..3.0, margin in 0.0f64..0.5, obj in 0usize..2) {
        let gamma = 10f64.powf(lg);
        let target = 10f64.powf(ls) / gamma;
        let objective = [Objective::Paper, Objective::MinEffort][obj];
        let p = design(gamma, target, objective, margin).unwrap();
        let c = check(gamma, p.alpha, p.beta, p.kappa);
        prop_assert!(c.feasible, "{:?}", c);
        prop_assert!(c.constraints.iter().all(|k| k.holds));
        prop_assert!(p.beta >= (1.0 + margin) * p.kappa * gamma, "margin on beta >= kappa gamma");
        prop_assert!(p.kappa >= (1.0 + margin) * p.alpha * p.beta, "margin on kappa > alpha beta");
        prop_assert!(p.alpha > 0.0 && p.beta > 0.0 && p.kappa > 0.0);
        prop_assert_eq!(p.sigma, sigma(p.alpha, p.beta, p.kappa));
        prop_assert!((p.sigma - target).abs() <= 1e-9 * target, "sigma {} target {}", p.sigma, target);
    }
}

#[test]
fn min_effort_is_never_worse_than_the_paper_rule() {
    for gamma in [1e-3, 0.1, 2.93, 4.43, 131.8, 1e3] {
        let s0 = default_sigma(gamma, 0.05).unwrap();
        for f in [0.2, 0.5, 1.0, 2.0, 5.0] {
            let s = s0 * f;
            let m = design(gamma, s, Objective::MinEffort, 0.05).unwrap();
            let p = design(gamma, s, Objective::Paper, 0.05).unwrap();
            assert!(
                m.effort <= p.effort * (1.0 + 1e-9),
                "γ={gamma} σ={s}: {} > {}",
                m.effort,
                p.effort
            );
        }
    }
}

#[test]
fn paper_rule_reproduces_the_seed_designs() {
    // The seed: γ₁ = 4.43 → (0.00045, 1.67, 0.36), σ = 0.3; γ₂ = 2.9 → (0.00097, 2.18, 0.72), σ = 0.23.
    for (gamma, s, beta, kappa) in [(4.43, 0.3, 1.67, 0.36), (2.9, 0.23, 2.18, 0.72)] {
        let p = design(gamma, s, Objective::Paper, 0.05).unwrap();
        assert!(
            (p.beta - beta).abs() / beta < 0.005,
            "β {} vs {beta}",
            p.beta
        );
        assert!(
            (p.kappa - kappa).abs() / kappa < 0.01,
            "κ {} vs {kappa}",
            p.kappa
        );
        assert!(p.alpha > 0.0 && p.alpha < 1e-3);
    }
}

#[test]
fn bad_requests_are_errors() {
    assert!(design(f64::NAN, 0.3, Objective::Paper, 0.05).is_err());
    assert!(design(-1.0, 0.3, Objective::Paper, 0.05).is_err());
    assert!(design(4.43, 0.0, Objective::Paper, 0.05).is_err());
    assert!(design(4.43, f64::INFINITY, Objective::MinEffort, 0.05).is_err());
    assert!(design(4.43, 0.3, Objective::Paper, 1.5).is_err());
}
