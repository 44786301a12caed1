//! The black-box gain probe against the certified models' H∞ norms (computed here by
//! `sei-numerics` from the same parameter files, not copied).

mod common;
use common::ibr;

use grid_sim::probe::{probe, sigma_max_2x2, ProbeOptions};
use sei_numerics::{hinf_norm, HinfOptions};
use std::path::PathBuf;

fn model_gamma(
    path: &PathBuf,
    overrides: &serde_json::Map<String, serde_json::Value>,
) -> (f64, f64) {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    for (k, x) in overrides {
        v[k] = x.clone();
    }
    let p = sei_ibr::parse_ibr(&v.to_string()).unwrap();
    let h = hinf_norm(&sei_ibr::linear_model(&p).unwrap(), &HinfOptions::default()).unwrap();
    (h.gamma_upper, h.peak_rad_s)
}

/// σ_max of a 2×2 complex matrix in closed form: a diagonal matrix gives its largest
/// modulus; a unitary one gives 1; a rank-one u vᴴ gives |u||v|.
#[test]
fn closed_form_sigma_max() {
    let d = sigma_max_2x2([[(3.0, 4.0), (0.0, 0.0)], [(0.0, 0.0), (1.0, -1.0)]]);
    assert!((d - 5.0).abs() < 1e-12);
    let s = 0.5f64.sqrt();
    let u = sigma_max_2x2([[(s, 0.0), (0.0, s)], [(0.0, s), (s, 0.0)]]);
    assert!((u - 1.0).abs() < 1e-12);
    // u = (1, 2j), v = (3, 1): G = u vᴴ
    let r = sigma_max_2x2([[(3.0, 0.0), (1.0, 0.0)], [(0.0, 6.0), (0.0, 2.0)]]);
    assert!((r - 5f64.sqrt() * 10f64.sqrt()).abs() < 1e-12);
}

/// The probe, using only terminal current injections and voltage measurements on the full
/// nonlinear model (droop included), finds the certified linear model's γ within 2% and at
/// its peak frequency (within 2%), for the K_iv = 390, 78 and 10 inverters. The
/// tolerance covers the droop loop the bench cannot freeze (at 127 Hz, ω_c/ω ≈ 0.04 of it
/// still answers: +0.5% for K_iv = 78, +0.8% for K_iv = 10 at 43 Hz); halving the amplitude changes the result by less
/// than 1e-4 (the response is linear at 0.5 A).
#[test]
fn probe_finds_the_certified_gain_at_its_peak() {
    let none = serde_json::Map::new();
    for name in ["gfm-pogaku", "gfm-kiv78", "gfm-kiv10"] {
        let path = ibr(name);
        let (gamma, w_peak) = model_gamma(&path, &none);
        let model = grid_sim::build::ibr_from_file(&path, &none).unwrap();
        let r = probe(&model, &ProbeOptions::default()).unwrap();
        assert!(
            (r.gamma_max - gamma).abs() < 0.02 * gamma,
            "{name}: probe {} vs model {gamma}",
            r.gamma_max
        );
        assert!(
            (r.peak_rad_s - w_peak).abs() < 0.02 * w_peak,
            "{name}: peak {} vs {w_peak}",
            r.peak_rad_s
        );
        assert!(r.amplitude_effect < 1e-4 && r.settle_effect < 1e-4, "{r:?}");
        assert!(r.curve.len() >= 28);
    }
}

/// An inverter changed after certification (K_iv 390 → 462: its model's γ grows by about
/// 20%): the probe sees the larger gain, well beyond the 2% tolerance above the original γ.
#[test]
fn probe_sees_a_changed_inverter() {
    let path = ibr("gfm-pogaku");
    let none = serde_json::Map::new();
    let (g0, _) = model_gamma(&path, &none);
    let mut changed = serde_json::Map::new();
    changed.insert("kiv".into(), 462.into());
    let (g1, _) = model_gamma(&path, &changed);
    assert!(g1 > 1.18 * g0 && g1 < 1.22 * g0, "{g0} -> {g1}");
    let model = grid_sim::build::ibr_from_file(&path, &changed).unwrap();
    let r = probe(&model, &ProbeOptions::default()).unwrap();
    assert!(r.gamma_max > 1.15 * g0, "{} vs certified {g0}", r.gamma_max);
    assert!((r.gamma_max - g1).abs() < 0.02 * g1);
}

/// `grid-sim probe-gain --json` prints the contract's fields; a grid-following inverter is
/// refused with the reason (exit 3); a certificate it contradicts gives exit 1.
#[test]
fn cli_probe_gain() {
    let o = common::cli(&[
        "probe-gain",
        ibr("gfm-kiv78").to_str().unwrap(),
        "--json",
        "--points",
        "12",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in [
        "gamma_max",
        "peak_rad_s",
        "curve",
        "amplitude",
        "amplitude_effect",
        "band",
    ] {
        assert!(v.get(k).is_some(), "{k} missing: {v}");
    }
    assert!(v["curve"].as_array().unwrap().len() >= 12);
    let o = common::cli(&["probe-gain", ibr("gfl-paper").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&o.stderr).contains("grid-following"));
    for (flag, value, field) in [
        ("--amplitude", "-1", "--amplitude"),
        ("--points", "2", "--points"),
        ("--p-op", "nan", "--p-op"),
    ] {
        let o = common::cli(&[
            "probe-gain",
            ibr("gfm-kiv78").to_str().unwrap(),
            &format!("{flag}={value}"),
        ]);
        assert_eq!(o.status.code(), Some(2), "{flag}={value}: a usage error");
        assert!(String::from_utf8_lossy(&o.stderr).contains(field));
    }
    let dir = common::specs().join("validate/two-ibr");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_grid-sim"))
        .args([
            "probe-gain",
            ibr("gfm-pogaku").to_str().unwrap(),
            "--set",
            "kiv=462",
        ])
        .arg("--cert")
        .arg(dir.join("ibr1.cert.json"))
        .arg("--pub")
        .arg(dir.join("example-manufacturer.pub"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stdout).contains("CONTRADICTED"));
}

/// The probe's work estimate: the default probe of every GFM file of `specs/ibr/` (one band,
/// from 5 ω_c to π f_s) is estimated at 4.649376·10⁶ RK4 steps, 43 times below
/// `MAX_STEPS`, so the limit refuses only bands that reach far lower frequencies
/// (docs/cli.md's limits table).
#[test]
fn the_default_probe_is_far_inside_the_step_limit() {
    let opts = grid_sim::probe::ProbeOptions::default();
    for f in ["gfm-pogaku", "gfm-kiv78", "gfm-kiv10"] {
        let m = grid_sim::build::ibr_from_file(&ibr(f), &Default::default()).unwrap();
        let n = grid_sim::probe::estimate_steps(&m, &opts);
        assert!((n / 4.649376e6 - 1.0).abs() < 1e-6, "{f}: {n:e}");
        assert!(n <= grid_sim::probe::MAX_STEPS / 40.0, "{f}: {n:e}");
    }
}
