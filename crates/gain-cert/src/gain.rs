//! The private analysis behind a certificate: the γ bracket of each model.

use crate::error::{Error, Result};
use sei_numerics::model_file::NamedModel;
use sei_numerics::{hinf_norm, HinfNorm, HinfOptions};
use serde::Serialize;
use std::path::Path;

/// Summary of the poles of A.
#[derive(Clone, Debug, Serialize)]
pub struct PoleSummary {
    /// Number of poles (states).
    pub count: usize,
    /// Largest real part (< 0).
    pub spectral_abscissa: f64,
    /// Smallest damping ratio −Re λ/|λ| over the poles.
    pub min_damping: f64,
    /// Largest pole magnitude (rad/s).
    pub max_magnitude: f64,
}

/// `gain-cert gain --json` output for one model.
#[derive(Clone, Debug, Serialize)]
pub struct GainReport {
    /// The model's `name`, if any.
    pub name: Option<String>,
    /// Certified upper bound γ_upper.
    pub gamma: f64,
    /// Witnessed lower bound.
    pub gamma_lower: f64,
    /// Relative bracket width.
    pub rel_width: f64,
    /// Frequency of the witness (rad/s); `null` when the peak is at ω = ∞.
    pub peak_rad_s: Option<f64>,
    /// Number of level tests.
    pub iterations: usize,
    /// Whether the bounded-real (Riccati) confirmation of γ_upper passed.
    pub upper_bound_confirmed: bool,
    /// Poles of A.
    pub poles: PoleSummary,
}

/// The norm of one model with its pole summary.
pub fn analyse(
    path: &Path,
    index: Option<usize>,
    m: &NamedModel,
    rel_tol: f64,
) -> Result<(HinfNorm, GainReport)> {
    let at = |e: sei_numerics::NumericsError| Error::Model {
        path: path.into(),
        detail: match index {
            Some(i) => format!("[{i}].{e}"),
            None => e.to_string(),
        },
    };
    check_tol(rel_tol)?;
    let opts = HinfOptions {
        rel_tol,
        ..HinfOptions::default()
    };
    let h = hinf_norm(&m.sys, &opts).map_err(at)?;
    reportable(&h).map_err(|d| Error::Model {
        path: path.into(),
        detail: match index {
            Some(i) => format!("[{i}]: {d}"),
            None => d.to_string(),
        },
    })?;
    let ev = &h.poles;
    let min_damping = ev
        .iter()
        .map(|z| -z.re / z.norm())
        .fold(f64::INFINITY, f64::min);
    let max_magnitude = ev.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let report = GainReport {
        name: m.name.clone(),
        gamma: h.gamma_upper,
        gamma_lower: h.gamma_lower,
        rel_width: (h.gamma_upper - h.gamma_lower) / h.gamma_lower,
        peak_rad_s: h.peak_rad_s.is_finite().then_some(h.peak_rad_s),
        iterations: h.iterations,
        upper_bound_confirmed: h.upper_check.as_ref().is_some_and(|c| c.ok),
        poles: PoleSummary {
            count: ev.len(),
            spectral_abscissa: h.spectral_abscissa,
            min_damping,
            max_magnitude,
        },
    };
    Ok((h, report))
}

/// The relative bracket tolerance a certificate may state: in [1e-12, 1e-2].
pub fn check_tol(rel_tol: f64) -> Result<()> {
    if (1e-12..=1e-2).contains(&rel_tol) {
        Ok(())
    } else {
        Err(Error::Usage {
            flag: "--tol".into(),
            detail: format!("{rel_tol} is not a relative tolerance in [1e-12, 1e-2]"),
        })
    }
}

/// Why a computed norm cannot be reported as a certified number.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum Unreportable {
    /// γ = 0: B or C is zero.
    #[error(
        "gamma is 0: the output does not respond to the input (B or C is zero); \
         a certificate of gamma = 0 would claim an ideal voltage source"
    )]
    Zero,
    /// γ or its lower bound is not finite.
    #[error("gamma overflows ({0:e}): the model's entries are too large for double precision")]
    Overflow(f64),
    /// γ or its lower bound is subnormal.
    #[error(
        "gamma {0:e} is below the normal range of double precision (subnormal): \
         the model's scale cannot be certified"
    )]
    Subnormal(f64),
}

/// Refuses a norm that cannot be reported as a certified number: γ must be a finite,
/// normal, positive number and its bracket finite.
pub fn reportable(h: &HinfNorm) -> std::result::Result<(), Unreportable> {
    let g = h.gamma_upper;
    if g == 0.0 {
        return Err(Unreportable::Zero);
    }
    if !g.is_finite() || !h.gamma_lower.is_finite() {
        return Err(Unreportable::Overflow(g));
    }
    if !(g.is_normal() && g > 0.0 && h.gamma_lower.is_normal()) {
        return Err(Unreportable::Subnormal(g));
    }
    Ok(())
}

/// Analyses every model of a file.
pub fn analyse_all(
    path: &Path,
    models: &[NamedModel],
    rel_tol: f64,
) -> Result<Vec<(HinfNorm, GainReport)>> {
    let many = models.len() > 1;
    models
        .iter()
        .enumerate()
        .map(|(i, m)| analyse(path, many.then_some(i), m, rel_tol))
        .collect()
}

/// Human-readable text for one report.
pub fn render(r: &GainReport) -> String {
    let peak = match r.peak_rad_s {
        Some(w) => format!("{w:.6} rad/s ({:.4} Hz)", w / (2.0 * std::f64::consts::PI)),
        None => "ω = ∞ (feed-through)".into(),
    };
    format!(
        "{}gamma = {:.9} ohm  (bracket [{:.12}, {:.12}], rel. width {:.1e}, upper bound {} )\n  peak at {}\n  poles: {}, spectral abscissa {:.4e} rad/s, min damping {:.3e}, max |λ| {:.4e} rad/s, {} level tests\n",
        r.name
            .as_ref()
            .map(|n| format!("{}\n  ", sei_io::text::safe(n)))
            .unwrap_or_default(),
        r.gamma,
        r.gamma_lower,
        r.gamma,
        r.rel_width,
        if r.upper_bound_confirmed { "confirmed by the bounded-real Riccati test" } else { "NOT independently confirmed" },
        peak,
        r.poles.count,
        r.poles.spectral_abscissa,
        r.poles.min_damping,
        r.poles.max_magnitude,
        r.iterations,
    )
}
