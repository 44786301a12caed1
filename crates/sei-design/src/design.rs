//! Choosing (α, β, κ) for a certified γ and a target σ.
//!
//! Both objectives satisfy Lemma 2 strictly with a relative margin $m$ (default 5%, the
//! seed's practice):
//! $\beta \ge (1+m)\,\kappa\gamma$ and $\kappa \ge (1+m)\,\alpha\beta$, with α, β, κ > 0, and
//! meet $\sigma = \tfrac12(1/\beta + \alpha/\kappa)$ exactly. Writing
//! $\alpha = \kappa(2\sigma - 1/\beta)$, the feasible set for a target σ is
//!
//! $$\frac{1}{2\sigma} < \beta \le \frac{2+m}{(1+m)\,2\sigma}, \qquad 0 < \kappa \le \frac{\beta}{(1+m)\gamma}.$$
//!
//! * **paper** — the rule behind the seed's designs: β just above its lower end,
//!   $\beta = (1+\epsilon)/(2\sigma)$ with $\epsilon = 0.003$ (the seed's two designs have
//!   ε = 0.002 and 0.003), and κ at its upper end $\beta/((1+m)\gamma)$.
//! * **min-effort** — the least [`crate::effort`] on the same feasible set (a grid over
//!   (β, κ) followed by nested golden-section refinement; deterministic).
//!
//! Without a target, σ defaults to the σ of the least-effort design over all σ > 0.

use crate::effort::effort;
use sei_protocol::lemma2::sigma;
use serde::Serialize;

/// The paper rule's relative excess of β over 1/(2σ).
pub const PAPER_BETA_EXCESS: f64 = 0.003;
/// Default relative margin on both constraints.
pub const DEFAULT_MARGIN: f64 = 0.05;

pub use sei_protocol::design_file::{Objective, Params};

/// Why no design could be made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DesignError {
    #[error("gamma must be a finite positive number, got {0}")]
    Gamma(f64),
    #[error("sigma: must be a finite positive number, got {0}")]
    Sigma(f64),
    #[error("margin: must be in [0, 1), got {0}")]
    Margin(f64),
    #[error("internal: the design violates Lemma 2 after rounding ({0})")]
    Internal(String),
    #[error("points: {0} is not in [2, {MAX_TRADEOFF_POINTS}]")]
    Points(usize),
    #[error(
        "{field} = {value:e} is not a normal finite number (zero, subnormal or infinite): sigma {sigma:e} is too extreme for this gamma"
    )]
    NonFinite {
        field: &'static str,
        value: f64,
        sigma: f64,
    },
}

/// Most points of a trade-off table.
pub const MAX_TRADEOFF_POINTS: usize = 10_000;

fn validate(gamma: f64, margin: f64) -> Result<(), DesignError> {
    if !(gamma.is_finite() && gamma > 0.0) {
        return Err(DesignError::Gamma(gamma));
    }
    if !(margin.is_finite() && (0.0..1.0).contains(&margin)) {
        return Err(DesignError::Margin(margin));
    }
    Ok(())
}

fn params(gamma: f64, alpha: f64, beta: f64, kappa: f64) -> Params {
    Params {
        alpha,
        beta,
        kappa,
        sigma: sigma(alpha, beta, kappa),
        effort: effort(gamma, alpha, beta, kappa),
    }
}

/// β range for a target σ: (lower, upper), lower exclusive.
fn beta_range(s: f64, margin: f64) -> (f64, f64) {
    (1.0 / (2.0 * s), (2.0 + margin) / ((1.0 + margin) * 2.0 * s))
}

/// Largest κ allowed for β (with a few ulps of room so rounding cannot break the margin).
fn kappa_max(gamma: f64, beta: f64, margin: f64) -> f64 {
    beta / ((1.0 + margin) * gamma) * (1.0 - 1e-12)
}

/// The paper rule.
pub fn paper(gamma: f64, s: f64, margin: f64) -> Params {
    let beta = (1.0 + PAPER_BETA_EXCESS) / (2.0 * s);
    let kappa = kappa_max(gamma, beta, margin);
    let alpha = kappa * (2.0 * s - 1.0 / beta);
    params(gamma, alpha, beta, kappa)
}

fn golden(f: &dyn Fn(f64) -> f64, mut a: f64, mut b: f64, iters: usize) -> (f64, f64) {
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let mut x1 = b - phi * (b - a);
    let mut x2 = a + phi * (b - a);
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..iters {
        if f1 <= f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - phi * (b - a);
            f1 = f(x1);
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + phi * (b - a);
            f2 = f(x2);
        }
    }
    if f1 <= f2 {
        (x1, f1)
    } else {
        (x2, f2)
    }
}

/// Minimises `f` over [lo, hi]: a 48-point grid, then golden-section around the best cell.
fn minimise(f: &dyn Fn(f64) -> f64, lo: f64, hi: f64) -> (f64, f64) {
    const N: usize = 48;
    let xs: Vec<f64> = (0..=N)
        .map(|k| lo + (hi - lo) * k as f64 / N as f64)
        .collect();
    let (kbest, _) =
        xs.iter()
            .map(|&x| f(x))
            .enumerate()
            .fold(
                (0, f64::INFINITY),
                |(kb, fb), (k, v)| if v < fb { (k, v) } else { (kb, fb) },
            );
    let a = xs[kbest.saturating_sub(1)];
    let b = xs[(kbest + 1).min(N)];
    let (x, v) = golden(f, a, b, 60);
    let (x0, v0) = (xs[kbest], f(xs[kbest]));
    if v0 < v {
        (x0, v0)
    } else {
        (x, v)
    }
}

/// The least-effort design for a target σ.
pub fn min_effort(gamma: f64, s: f64, margin: f64) -> Params {
    let (blo, bhi) = beta_range(s, margin);
    // α > 0 strictly: keep β a relative 1e-9 above its exclusive lower end.
    let blo = blo * (1.0 + 1e-9);
    let bhi = bhi * (1.0 - 1e-12);
    let at = |beta: f64, t: f64| -> Params {
        // t ∈ (0, 1]: κ as a fraction of its maximum.
        let kappa = kappa_max(gamma, beta, margin) * t;
        let alpha = kappa * (2.0 * s - 1.0 / beta);
        params(gamma, alpha, beta, kappa)
    };
    let inner = |beta: f64| minimise(&|t| at(beta, t).effort, 1e-9, 1.0);
    let (beta, _) = minimise(&|b| inner(b).1, blo, bhi);
    let (t, _) = inner(beta);
    at(beta, t)
}

/// Designs for a target σ.
pub fn design(
    gamma: f64,
    s: f64,
    objective: Objective,
    margin: f64,
) -> Result<Params, DesignError> {
    validate(gamma, margin)?;
    if !(s.is_finite() && s > 0.0) {
        return Err(DesignError::Sigma(s));
    }
    let p = match objective {
        Objective::Paper => paper(gamma, s, margin),
        Objective::MinEffort => min_effort(gamma, s, margin),
    };
    for (field, value) in [
        ("alpha", p.alpha),
        ("beta", p.beta),
        ("kappa", p.kappa),
        ("sigma", p.sigma),
        ("effort", p.effort),
    ] {
        if !(value.is_finite() && value.is_normal()) {
            return Err(DesignError::NonFinite {
                field,
                value,
                sigma: s,
            });
        }
    }
    let ok = p.alpha > 0.0
        && p.beta > 0.0
        && p.kappa > 0.0
        && p.beta >= (1.0 + margin) * p.kappa * gamma
        && p.kappa >= (1.0 + margin) * p.alpha * p.beta
        && p.sigma.is_finite();
    if !ok {
        return Err(DesignError::Internal(format!("{p:?}")));
    }
    Ok(p)
}

/// The σ of the least-effort design over all σ (searched over [10⁻³/γ, 10³/γ] in log σ).
pub fn default_sigma(gamma: f64, margin: f64) -> Result<f64, DesignError> {
    validate(gamma, margin)?;
    let f = |ls: f64| min_effort(gamma, ls.exp(), margin).effort;
    let (ls, _) = minimise(&f, (1e-3 / gamma).ln(), (1e3 / gamma).ln());
    Ok(ls.exp())
}

/// One row of the σ–effort trade-off.
#[derive(Clone, Debug, Serialize)]
pub struct TradeoffRow {
    pub sigma: f64,
    pub min_effort: Params,
    pub paper: Params,
}

/// The trade-off over `count` log-spaced σ in [σ*/10, 10σ*] (σ* = [`default_sigma`]).
pub fn tradeoff(gamma: f64, margin: f64, count: usize) -> Result<Vec<TradeoffRow>, DesignError> {
    if !(2..=MAX_TRADEOFF_POINTS).contains(&count) {
        return Err(DesignError::Points(count));
    }
    let s0 = default_sigma(gamma, margin)?;
    (0..count)
        .map(|k| {
            let s = s0 * 10f64.powf(-1.0 + 2.0 * k as f64 / (count - 1) as f64);
            Ok(TradeoffRow {
                sigma: s,
                min_effort: design(gamma, s, Objective::MinEffort, margin)?,
                paper: design(gamma, s, Objective::Paper, margin)?,
            })
        })
        .collect()
}
