//! The embedded paper case (`gain-cert paper`): the seed's benchmark inverters
//! (`specs/ibr/*.json`, compiled in) and their L2 gains next to the values the seed reports
//! in Section 5.1.2 (γ₁ = 4.43 for K_iv = 390, γ₂ = 2.9 for K_iv = 78).

use crate::error::{Error, Result};
use sei_numerics::{hinf_norm, HinfOptions};
use serde::Serialize;

/// (file name, text, value the seed reports if any)
const CASES: [(&str, &str, Option<f64>); 4] = [
    (
        "gfm-pogaku.json",
        include_str!("../../../specs/ibr/gfm-pogaku.json"),
        Some(4.43),
    ),
    (
        "gfm-kiv78.json",
        include_str!("../../../specs/ibr/gfm-kiv78.json"),
        Some(2.9),
    ),
    (
        "gfm-kiv10.json",
        include_str!("../../../specs/ibr/gfm-kiv10.json"),
        None,
    ),
    (
        "gfl-paper.json",
        include_str!("../../../specs/ibr/gfl-paper.json"),
        None,
    ),
];

/// One row of the comparison.
#[derive(Debug, Serialize)]
pub struct PaperRow {
    /// Parameter file (embedded copy of `specs/ibr/`).
    pub file: &'static str,
    /// Its label.
    pub name: Option<String>,
    /// Certified upper bound.
    pub gamma: f64,
    /// Witnessed lower bound.
    pub gamma_lower: f64,
    /// Peak frequency (rad/s).
    pub peak_rad_s: Option<f64>,
    /// The seed's value, where it reports one.
    pub paper_gamma: Option<f64>,
}

/// Computes the table.
pub fn reproduce() -> Result<Vec<PaperRow>> {
    CASES
        .iter()
        .map(|&(file, text, paper)| {
            let bad = |d: String| Error::Input {
                path: format!("embedded specs/ibr/{file}").into(),
                detail: d,
            };
            let p = sei_ibr::parse_ibr(text).map_err(|e| bad(e.to_string()))?;
            let sys = sei_ibr::linear_model(&p).map_err(|e| bad(e.to_string()))?;
            let h = hinf_norm(&sys, &HinfOptions::default()).map_err(|e| bad(e.to_string()))?;
            Ok(PaperRow {
                file,
                name: p.name().map(str::to_string),
                gamma: h.gamma_upper,
                gamma_lower: h.gamma_lower,
                peak_rad_s: h.peak_rad_s.is_finite().then_some(h.peak_rad_s),
                paper_gamma: paper,
            })
        })
        .collect()
}

/// Text table.
pub fn render(rows: &[PaperRow]) -> String {
    let mut s = String::from("L2 gain of the seed's inverters (Δi_odq → Δv_odq, ohm)\n\n");
    s += &format!(
        "{:<18} {:>14} {:>14} {:>8}  {}\n",
        "file", "gamma", "peak (rad/s)", "paper", "model"
    );
    for r in rows {
        s += &format!(
            "{:<18} {:>14.9} {:>14.3} {:>8}  {}\n",
            r.file,
            r.gamma,
            r.peak_rad_s.unwrap_or(f64::INFINITY),
            r.paper_gamma.map_or("-".to_string(), |g| format!("{g}")),
            r.name.clone().unwrap_or_default()
        );
    }
    s
}
