//! Agreement with SLICOT AB13DD on the committed battery `tests/data/hinf_battery.json`
//! (produced by `scripts/ab13dd_reference.py`: python-control + slycot, see its header).
//!
//! Tolerance: relative 1e-8. Our bracket is 1e-9 wide and AB13DD was run at a tighter
//! tolerance, so a correct pair of implementations differs by ~1e-9.
//!
//! The script also refines each peak independently (30-digit mpmath sweep for n ≤ 30,
//! `crosscheck_gamma`). Where that check shows AB13DD itself off by more than 1e-9 (three
//! ill-conditioned members: ζ = 1e-6 modes under a similarity transform and poles spread
//! over 1e-3…1e5 rad/s, where float64 cannot resolve the peak better than ~1e-8), the
//! reference is the 30-digit value instead, with the same 1e-8 tolerance.

use sei_numerics::freq::sigma_max_at;
use sei_numerics::model_file::model_from_value;
use sei_numerics::{hinf_norm, HinfOptions};

fn battery() -> Vec<serde_json::Value> {
    let path = format!(
        "{}/../../tests/data/hinf_battery.json",
        env!("CARGO_MANIFEST_DIR")
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn agrees_with_ab13dd_to_1e_8() {
    let systems = battery();
    assert!(systems.len() >= 25);
    let mut worst = 0.0f64;
    let mut failures = Vec::new();
    for s in &systems {
        let name = s["name"].as_str().unwrap();
        let m = model_from_value(s, usize::MAX).unwrap();
        let ab13dd = s["reference"]["gamma"].as_f64().unwrap();
        let cross = s["reference"]["crosscheck_gamma"]
            .as_f64()
            .unwrap_or(ab13dd);
        let reference = if (ab13dd - cross).abs() > 1e-9 * cross {
            cross
        } else {
            ab13dd
        };
        let h =
            hinf_norm(&m.sys, &HinfOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        let rel = (h.gamma_upper - reference).abs() / reference;
        worst = worst.max(rel);
        eprintln!(
            "{name:45} n={:3} ours {:.15e} ab13dd {:.15e} rel {:.1e}",
            m.sys.nstates(),
            h.gamma_upper,
            reference,
            rel
        );
        if rel > 1e-8 {
            failures.push(format!(
                "{name}: ours {} vs AB13DD {reference} (rel {rel:.2e})",
                h.gamma_upper
            ));
        }
        assert!(
            h.upper_check.as_ref().is_some_and(|c| c.ok),
            "{name}: upper bound not confirmed"
        );
    }
    eprintln!("worst relative difference {worst:.2e}");
    assert!(failures.is_empty(), "{failures:#?}");
}

/// γ_lower ≤ max σ over a dense grid (that includes ω_peak) ≤ γ_upper. The comparison allows
/// 1e-9 relative, except 5e-8 on the ill-conditioned members flagged by the 30-digit
/// cross-check (σ(G(jω)) at a ζ = 1e-6 resonance under a similarity transform is evaluated
/// with a conditioning ~1/ζ·cond(V); the grid uses the unbalanced realisation while the norm
/// routine balances it, and the two float64 evaluations differ by up to ~1.5e-8 there).
#[test]
fn bracket_contains_dense_grid_maximum() {
    for s in battery() {
        let name = s["name"].as_str().unwrap().to_string();
        let m = model_from_value(&s, usize::MAX).unwrap();
        if m.sys.nstates() > 50 {
            continue; // the grid sweep is O(n^3) per point
        }
        let h = hinf_norm(&m.sys, &HinfOptions::default()).unwrap();
        let ab13dd = s["reference"]["gamma"].as_f64().unwrap();
        let cross = s["reference"]["crosscheck_gamma"]
            .as_f64()
            .unwrap_or(ab13dd);
        let tol = if (ab13dd - cross).abs() > 1e-9 * cross {
            5e-8
        } else {
            1e-9
        };
        let mut grid: Vec<f64> = (0..=2000)
            .map(|k| 10f64.powf(-5.0 + 12.0 * k as f64 / 2000.0))
            .collect();
        grid.push(0.0);
        if h.peak_rad_s.is_finite() {
            grid.push(h.peak_rad_s);
        }
        let gmax = grid
            .iter()
            .map(|&w| sigma_max_at(&m.sys, w).unwrap())
            .fold(0.0, f64::max);
        let gmax = gmax.max(sigma_max_at(&m.sys, f64::INFINITY).unwrap());
        assert!(
            h.gamma_lower <= gmax * (1.0 + tol),
            "{name}: lower {} > grid max {gmax}",
            h.gamma_lower
        );
        assert!(
            gmax <= h.gamma_upper * (1.0 + tol),
            "{name}: grid max {gmax} > upper {}",
            h.gamma_upper
        );
        assert!(
            (h.gamma_upper - h.gamma_lower) / h.gamma_lower <= 1e-9 * (1.0 + 1e-6),
            "{name}: bracket too wide"
        );
    }
}
