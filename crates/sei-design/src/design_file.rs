//! The design file (`sei-design/1`) that `grid-sim` and `gain-cert check-sei` read.

use crate::constraints::Check;
use crate::design::{Objective, Params};
use crate::trust::Provenance;
use serde::{Deserialize, Serialize};

/// The format tag.
pub const FORMAT: &str = "sei-design/1";

/// A design file.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignFile {
    /// Always [`FORMAT`].
    pub format: String,
    /// SEI shunt gain α (S).
    pub alpha: f64,
    /// SEI series gain β (Ω).
    pub beta: f64,
    /// SEI voltage gain κ (dimensionless).
    pub kappa: f64,
    /// σ = ½(1/β + α/κ) (S), the OFP index Lemma 2 guarantees.
    pub sigma: f64,
    /// The σ that was asked for.
    pub sigma_target: f64,
    /// The certified γ the design is for (Ω).
    pub gamma: f64,
    /// The SEI effort (see `docs/sei-design.md`).
    pub effort: f64,
    /// How α, β, κ were chosen.
    pub objective: Objective,
    /// Relative margin on both constraints.
    pub margin: f64,
    /// Lemma 2's constraints evaluated at the design.
    pub constraints: Check,
    /// The certificate the design came from.
    pub certificate: Provenance,
}

impl DesignFile {
    /// Assembles a design file.
    pub fn new(
        p: &Params,
        sigma_target: f64,
        gamma: f64,
        objective: Objective,
        margin: f64,
        certificate: Provenance,
    ) -> Self {
        Self {
            format: FORMAT.into(),
            alpha: p.alpha,
            beta: p.beta,
            kappa: p.kappa,
            sigma: p.sigma,
            sigma_target,
            gamma,
            effort: p.effort,
            objective,
            margin,
            constraints: crate::constraints::check(gamma, p.alpha, p.beta, p.kappa),
            certificate,
        }
    }

    /// Parses a design file's text, checking the format tag and that α, β, κ are finite.
    pub fn parse(text: &str) -> Result<Self, String> {
        let d: DesignFile = sei_io::json::parse(text).map_err(|e| e.to_string())?;
        if d.format != FORMAT {
            return Err(format!(
                "format: is \"{}\", expected \"{FORMAT}\"",
                d.format
            ));
        }
        d.check_finite()?;
        Ok(d)
    }

    /// Every number of the file is finite (and α, β, κ, σ, γ positive): what is written
    /// and what is read obey the same rule.
    pub fn check_finite(&self) -> Result<(), String> {
        for (f, x) in [
            ("alpha", self.alpha),
            ("beta", self.beta),
            ("kappa", self.kappa),
            ("sigma", self.sigma),
            ("sigma_target", self.sigma_target),
            ("gamma", self.gamma),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return Err(format!("{f}: {x} must be a finite positive number"));
            }
        }
        for (f, x) in [("effort", self.effort), ("margin", self.margin)] {
            if !x.is_finite() {
                return Err(format!("{f}: {x} must be a finite number"));
            }
        }
        Ok(())
    }
}
