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
