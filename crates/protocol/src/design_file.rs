//! The design file (`sei-design/1`) that `sei-design` writes and `grid-sim` and
//! `gain-cert check-sei` read.

use crate::lemma2::Check;
use sei_io::json::JsonError;
use serde::{Deserialize, Serialize};

/// How α, β, κ were chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Objective {
    /// The seed's rule (β ≈ 1/(2σ), κ at the 5%-margin limit).
    Paper,
    /// The least SEI effort that meets σ.
    MinEffort,
}

impl Objective {
    /// Name as written in files.
    pub fn as_str(self) -> &'static str {
        match self {
            Objective::Paper => "paper",
            Objective::MinEffort => "min-effort",
        }
    }
}

/// A design's numbers.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct Params {
    /// SEI shunt gain α (S).
    pub alpha: f64,
    /// SEI series gain β (Ω).
    pub beta: f64,
    /// SEI voltage gain κ.
    pub kappa: f64,
    /// σ = ½(1/β + α/κ).
    pub sigma: f64,
    /// The SEI effort (`sei-design`'s `effort` module).
    pub effort: f64,
}

/// Where a design came from: enough to find and re-verify the certificate.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// The certificate's file name as given.
    pub file: String,
    /// SHA-256 of the certificate file's bytes, hex.
    pub sha256: String,
    /// Issuer (manufacturer) name.
    pub issuer: String,
    /// Key id of the signing key.
    pub key_id: String,
    /// Product label.
    pub product: String,
    /// γ exactly as certified (decimal string, ohms).
    pub gamma: String,
}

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
            constraints: crate::lemma2::check(gamma, p.alpha, p.beta, p.kappa),
            certificate,
        }
    }

    /// Parses a design file's text, checking the format tag and that α, β, κ are finite.
    pub fn parse(text: &str) -> Result<Self, JsonError> {
        let v = sei_io::json::value(text)?;
        sei_io::json::require_objects(&v, "", &["constraints", "certificate"])?;
        let d: DesignFile = sei_io::json::parse(text)?;
        if d.format != FORMAT {
            return Err(JsonError::field(
                "format",
                format!("is \"{}\", expected \"{FORMAT}\"", d.format),
            ));
        }
        d.check_finite()?;
        Ok(d)
    }

    /// Every number of the file is finite (and α, β, κ, σ, γ positive): what is written
    /// and what is read obey the same rule.
    pub fn check_finite(&self) -> Result<(), JsonError> {
        for (f, x) in [
            ("alpha", self.alpha),
            ("beta", self.beta),
            ("kappa", self.kappa),
            ("sigma", self.sigma),
            ("sigma_target", self.sigma_target),
            ("gamma", self.gamma),
        ] {
            if !(x.is_finite() && (1e-100..=1e100).contains(&x)) {
                return Err(JsonError::field(
                    f,
                    format!("{x:e} must be a positive number in [1e-100, 1e100]"),
                ));
            }
        }
        for (f, x) in [("effort", self.effort), ("margin", self.margin)] {
            if !x.is_finite() {
                return Err(JsonError::field(f, format!("{x} must be a finite number")));
            }
        }
        Ok(())
    }
}
