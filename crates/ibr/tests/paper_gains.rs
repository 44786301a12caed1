//! The seed's L2 gains of its benchmark inverters (Section 5.1.2): γ₁ = 4.43 (K_iv = 390)
//! and γ₂ = 2.9 (K_iv = 78). The paper prints two decimals (γ₂ to one), so the tolerance is
//! half a unit of the last printed digit.

use sei_ibr::{linear_model, parse_ibr};
use sei_numerics::{hinf_norm, HinfOptions};

fn gamma_of(file: &str) -> sei_numerics::HinfNorm {
    let path = format!("{}/../../specs/ibr/{file}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap();
    let p = parse_ibr(&text).unwrap();
    let sys = linear_model(&p).unwrap();
    hinf_norm(&sys, &HinfOptions::default()).unwrap()
}

#[test]
fn pogaku_gfm_gain_is_4_43() {
    let g = gamma_of("gfm-pogaku.json");
    eprintln!("{g:?}");
    assert!(
        (g.gamma_upper - 4.43).abs() < 0.005,
        "gamma = {}",
        g.gamma_upper
    );
    assert!((g.gamma_upper - g.gamma_lower) / g.gamma_lower <= 1e-9 * 1.0001);
}

#[test]
fn kiv78_gfm_gain_is_2_93() {
    let g = gamma_of("gfm-kiv78.json");
    eprintln!("{g:?}");
    assert!(
        (g.gamma_upper - 2.93).abs() < 0.005,
        "gamma = {}",
        g.gamma_upper
    );
    assert!((g.gamma_upper - 2.9).abs() < 0.05);
}

#[test]
fn kiv10_and_gfl_models_are_stable_with_finite_gain() {
    for f in ["gfm-kiv10.json", "gfl-paper.json"] {
        let g = gamma_of(f);
        eprintln!("{f}: {g:?}");
        assert!(g.gamma_upper.is_finite() && g.gamma_upper > 0.0);
        assert!(g.spectral_abscissa < 0.0);
    }
}

/// Lemma 2 on the real models: the SEI designs the seed uses give passivated systems whose
/// OFP index (frequency-domain, ‖I − 2ρG'‖∞ ≤ 1) is at least the σ = ½(1/β + α/κ) claimed.
#[test]
fn paper_sei_designs_passivate_the_paper_inverters() {
    for (file, alpha, beta, kappa, sigma_paper) in [
        ("gfm-pogaku.json", 0.00045, 1.67, 0.36, 0.30),
        ("gfm-kiv78.json", 0.00097, 2.18, 0.72, 0.23),
    ] {
        let path = format!("{}/../../specs/ibr/{file}", env!("CARGO_MANIFEST_DIR"));
        let sys =
            linear_model(&parse_ibr(&std::fs::read_to_string(path).unwrap()).unwrap()).unwrap();
        let gamma = hinf_norm(&sys, &HinfOptions::default())
            .unwrap()
            .gamma_upper;
        assert!(
            beta >= kappa * gamma && kappa > alpha * beta,
            "{file}: constraints"
        );
        let sigma = 0.5 * (1.0 / beta + alpha / kappa);
        assert!((sigma - sigma_paper).abs() < 0.005, "{file}: σ = {sigma}");
        let p = sei_numerics::sei::passivated(&sys, alpha, beta, kappa).unwrap();
        let ofp = sei_numerics::ofp_index(&p, &sei_numerics::OfpOptions::default()).unwrap();
        eprintln!(
            "{file}: claimed σ = {sigma:.6}, OFP index of the passivated model = {:.6}",
            ofp.rho_lower
        );
        assert!(
            ofp.rho_lower >= sigma * (1.0 - 1e-9),
            "{file}: {ofp:?} < {sigma}"
        );
    }
}
