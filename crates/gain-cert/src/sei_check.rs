//! `gain-cert check-sei`: the manufacturer confirms an operator's SEI design on the private
//! model, without revealing it.
//!
//! For each model, the passivated system Δi' → Δv' the SEI creates ([`sei_numerics::sei`])
//! gets its actual OFP index from the frequency-domain test ‖I − 2ρG'‖∞ ≤ 1; the design is
//! confirmed when that index is at least the σ the design claims. Lemma 2's constraints are
//! re-evaluated with the model's own γ and reported too (they are sufficient, not necessary).

use crate::error::{Error, Result};
use sei_numerics::model_file::NamedModel;
use sei_numerics::{hinf_norm, ofp_index, HinfOptions, NumericsError, OfpOptions};
use sei_protocol::design_file::DesignFile;
use sei_protocol::lemma2::{check, Check};
use serde::Serialize;
use std::path::Path;

/// The outcome for one model.
#[derive(Clone, Debug, Serialize)]
pub struct SeiCheck {
    /// The model's name, if any.
    pub name: Option<String>,
    /// OFP index of the passivated model (`null` when it is not OFP with any positive index).
    pub ofp_index: Option<f64>,
    /// σ the design claims.
    pub claimed_sigma: f64,
    /// ofp_index ≥ claimed_sigma.
    pub ok: bool,
    /// The model's own certified γ (private; printed only to the manufacturer).
    pub gamma: f64,
    /// Lemma 2's constraints at the model's γ.
    pub lemma2: Check,
    /// A one-line verdict.
    pub verdict: String,
}

/// Checks a design against every model of a file.
pub fn check_sei(
    model_path: &Path,
    models: &[NamedModel],
    design_path: &Path,
    design: &DesignFile,
) -> Result<Vec<SeiCheck>> {
    let at = |e: NumericsError| Error::Model {
        path: model_path.into(),
        detail: e.to_string(),
    };
    models
        .iter()
        .map(|m| {
            let gamma = hinf_norm(&m.sys, &HinfOptions::default()).map_err(at)?.gamma_upper;
            let p = sei_numerics::sei::passivated(&m.sys, design.alpha, design.beta, design.kappa)
                .map_err(|e| Error::Input { path: design_path.into(), detail: e.to_string() })?;
            let ofp = match ofp_index(&p, &OfpOptions::default()) {
                Ok(r) => Some(r.rho_lower),
                Err(NumericsError::NotOfp(_)) | Err(NumericsError::NotHurwitz { .. }) => None,
                Err(e) => return Err(at(e)),
            };
            let lemma2 = check(gamma, design.alpha, design.beta, design.kappa);
            let ok = ofp.is_some_and(|x| x >= design.sigma);
            let mut verdict = match ofp {
                Some(x) if ok => format!("confirmed: OFP index {x:.6} S >= claimed sigma {:.6} S", design.sigma),
                Some(x) => format!("NOT confirmed: OFP index {x:.6} S < claimed sigma {:.6} S", design.sigma),
                None => "NOT confirmed: the passivated model is not output-feedback passive (or not stable)".into(),
            };
            if !lemma2.feasible {
                verdict += &format!("; Lemma 2 violated with this model's gamma {gamma:.6}: {}", lemma2.failing.join(", "));
            }
            Ok(SeiCheck { name: m.name.clone(), ofp_index: ofp, claimed_sigma: design.sigma, ok, gamma, lemma2, verdict })
        })
        .collect()
}
