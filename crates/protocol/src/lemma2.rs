//! Lemma 2 (Xia et al. 2018, Theorem 4; the seed's eq. `constraints`): the IBR behind its SEI
//! is output-feedback passive with index
//!
//! $$\sigma = \tfrac12\left(\frac1\beta + \frac\alpha\kappa\right)$$
//!
//! if $\beta \ge \kappa\gamma > 0$ and $\kappa > \alpha\beta > 0$.

use serde::{Deserialize, Serialize};

/// One inequality of Lemma 2 and how far it is from failing.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Constraint {
    /// The inequality, e.g. `"beta >= kappa*gamma"`.
    pub name: String,
    /// Left minus right side (≥ 0, or > 0 for strict ones, when it holds).
    pub slack: f64,
    /// Slack relative to the right side's magnitude (or the left's when the right is 0).
    pub rel_slack: f64,
    /// Whether it holds.
    pub holds: bool,
}

/// The outcome of [`check`].
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Check {
    /// All constraints hold.
    pub feasible: bool,
    /// σ = ½(1/β + α/κ) (reported even when infeasible, if finite).
    pub sigma: Option<f64>,
    /// The four inequalities: β ≥ κγ, κγ > 0, κ > αβ, αβ > 0.
    pub constraints: Vec<Constraint>,
    /// Names of the failing ones.
    pub failing: Vec<String>,
}

fn c(name: &'static str, lhs: f64, rhs: f64, strict: bool) -> Constraint {
    let slack = lhs - rhs;
    let scale = if rhs != 0.0 {
        rhs.abs()
    } else {
        lhs.abs().max(f64::MIN_POSITIVE)
    };
    let holds = slack.is_finite() && if strict { slack > 0.0 } else { slack >= 0.0 };
    Constraint {
        name: name.into(),
        slack,
        rel_slack: slack / scale,
        holds,
    }
}

/// σ of Lemma 2.
pub fn sigma(alpha: f64, beta: f64, kappa: f64) -> f64 {
    0.5 * (1.0 / beta + alpha / kappa)
}

/// Evaluates Lemma 2's constraints for (γ, α, β, κ).
pub fn check(gamma: f64, alpha: f64, beta: f64, kappa: f64) -> Check {
    let constraints = vec![
        c("beta >= kappa*gamma", beta, kappa * gamma, false),
        c("kappa*gamma > 0", kappa * gamma, 0.0, true),
        c("kappa > alpha*beta", kappa, alpha * beta, true),
        c("alpha*beta > 0", alpha * beta, 0.0, true),
    ];
    // Lemma 2 needs each factor positive, not only the products.
    let signs_ok = gamma > 0.0 && alpha > 0.0 && beta > 0.0 && kappa > 0.0;
    let mut failing: Vec<String> = constraints
        .iter()
        .filter(|k| !k.holds)
        .map(|k| k.name.clone())
        .collect();
    if !signs_ok && failing.is_empty() {
        failing.push("alpha, beta, kappa, gamma > 0".into());
    }
    let s = sigma(alpha, beta, kappa);
    Check {
        feasible: failing.is_empty(),
        sigma: s.is_finite().then_some(s),
        constraints,
        failing,
    }
}
