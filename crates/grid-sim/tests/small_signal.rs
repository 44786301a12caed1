//! Small-signal facts of the seed's two-IBR case studies, computed by `grid_sim::analysis`.

mod common;
use common::load;

use grid_sim::analysis::analyse;

/// The seed's Microgrid 2 (IBR 2, K_iv = 78, Load 2) fast eigenvalues. Tolerance 1.5% of |λ|:
/// the seed's model freezes δ, P, Q and uses ω₀ in the filter; ours is the full model.
#[test]
fn microgrid_2_eigenvalues_match_the_seed() {
    let a = analyse(&load("mg2-alone"), 0.0).unwrap();
    let seed = [
        (-56100.0, 314.0),
        (-4294.0, 3869.0),
        (-3883.0, 3552.0),
        (-364.0, 695.0),
        (-372.0, 697.0),
    ];
    for (re, im) in seed {
        for sign in [1.0, -1.0] {
            let (re_s, im_s) = (re, sign * im);
            let best = a
                .eigenvalues
                .iter()
                .map(|m| ((m.re - re_s).powi(2) + (m.im - im_s).powi(2)).sqrt())
                .fold(f64::INFINITY, f64::min);
            let mag = (re_s * re_s + im_s * im_s).sqrt();
            assert!(
                best <= 0.015 * mag,
                "seed eigenvalue {re_s}{im_s:+}j: nearest is {best:.1} away ({:.2}%)",
                100.0 * best / mag
            );
        }
    }
    assert!(a.stable);
    // one island, one angle reference
    assert_eq!(
        a.eigenvalues.iter().filter(|m| m.angle_reference).count(),
        1
    );
}

#[test]
fn networking_two_stable_microgrids_is_unstable_without_seis() {
    let sys = load("two-ibr");
    let before = analyse(&sys, 0.0).unwrap();
    assert_eq!(before.islands.len(), 2);
    assert!(
        before.stable,
        "islanded microgrids: max Re {}",
        before.max_real_eig
    );
    assert_eq!(
        before
            .eigenvalues
            .iter()
            .filter(|m| m.angle_reference)
            .count(),
        2
    );
    let after = analyse(&sys, 0.5).unwrap();
    assert_eq!(after.islands.len(), 1);
    assert!(!after.stable);
    let worst = after
        .eigenvalues
        .iter()
        .filter(|m| !m.angle_reference)
        .max_by(|a, b| a.re.total_cmp(&b.re))
        .unwrap();
    // a growing oscillation (complex pair), dominated by the droop angles and powers
    assert!(worst.re > 0.0 && worst.im.abs() > 1.0, "{worst:?}");
    assert!(worst
        .participation
        .iter()
        .any(|p| p.state.ends_with(".delta") || p.state.ends_with(".P")));
}

#[test]
fn seis_stabilise_the_networked_microgrids() {
    for name in ["two-ibr-sei", "two-ibr-sei2"] {
        let sys = load(name);
        for t in [0.0, 0.5, 1.9] {
            let a = analyse(&sys, t).unwrap();
            assert!(a.stable, "{name} at {t}: max Re {}", a.max_real_eig);
        }
    }
}

#[test]
fn equilibrium_balances_power_and_frequency_droop() {
    let sys = load("two-ibr");
    let a = analyse(&sys, 0.0).unwrap();
    let get = |n: &str| a.state(n).unwrap();
    // Islanded IBR 1 feeds its 25 Ω load: P = 3/2 |v_bus|²/R plus the small coupling losses.
    let p1 = get("IBR1.P");
    let ig = (get("IBR1.i_gD").powi(2) + get("IBR1.i_gQ").powi(2)).sqrt();
    let p_load = 1.5 * ig * ig * 25.0;
    let p_loss = 1.5 * ig * ig * 0.03;
    assert!(
        (p1 - (p_load + p_loss)).abs() < 1e-6 * p1,
        "P1 {p1} vs {}",
        p_load + p_loss
    );
    // ω = ω_s − m_p P for each island
    let w1 = a.islands[0].omega;
    assert!((w1 - (2.0 * std::f64::consts::PI * 50.0 - 9.4e-5 * p1)).abs() < 1e-9);
    assert!(a.newton_residual < 1e-6);
}

#[test]
fn analysis_is_deterministic() {
    let sys = load("two-ibr-sei");
    let a = serde_json::to_string(&analyse(&sys, 0.5).unwrap()).unwrap();
    let b = serde_json::to_string(&analyse(&sys, 0.5).unwrap()).unwrap();
    assert_eq!(a, b);
}
