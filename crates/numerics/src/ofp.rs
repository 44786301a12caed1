//! Output-feedback passivity (OFP) index of a stable square system (the seed's
//! Definition `def:OFP`): the largest $\rho$ with
//! $\int u^\top y - \rho \int y^\top y \ge 0$.
//!
//! In the frequency domain this is $\tfrac12 (G + G^*) \succeq \rho\, G^* G$ on the
//! imaginary axis, which for $\rho > 0$ is equivalent to
//! $\lVert I - 2\rho G\rVert_\infty \le 1$, since
//! $(I - 2\rho G)^*(I - 2\rho G) = I - 2\rho (G + G^*) + 4\rho^2 G^* G$.
//! The feasible set is an interval $(0, \rho^\star]$ (if $\rho$ works, so does any
//! smaller one), so $\rho^\star$ is found by bisection over the level test of
//! [`crate::hamiltonian`] at level 1. Every $\rho$ satisfies
//! $\rho \le 1/\sigma_{\max}(G(j\omega))$ for all $\omega$, which gives the initial bracket.

use crate::error::{NumericsError, Result};
use crate::freq::{sigma_max_at, sigma_max_real};
use crate::hamiltonian::{level_test, AxisTest};
use crate::hinf::{hinf_norm, HinfOptions};
use crate::ss::StateSpace;

/// Options of [`ofp_index`].
#[derive(Clone, Copy, Debug)]
pub struct OfpOptions {
    /// Relative width of the final bracket on ρ. Default 1e-9.
    pub rel_tol: f64,
    /// When D = 0 the value of ‖I − 2ρG‖ at ω = ∞ is exactly 1; the test is then made at
    /// level 1 + `strictly_proper_slack`. Default 1e-9.
    pub strictly_proper_slack: f64,
}

impl Default for OfpOptions {
    fn default() -> Self {
        Self {
            rel_tol: 1e-9,
            strictly_proper_slack: 1e-9,
        }
    }
}

/// A bracket of the OFP index: `rho_lower` passes the test, `rho_upper` fails it.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct OfpIndex {
    /// Largest ρ found to satisfy ‖I − 2ρG‖∞ ≤ 1 (the index reported).
    pub rho_lower: f64,
    /// Smallest ρ found to violate it.
    pub rho_upper: f64,
    /// Number of level tests.
    pub tests: usize,
}

/// Is ‖I − 2ρG‖∞ ≤ level? (D of I − 2ρG must have σ_max < level.)
fn feasible(sys: &StateSpace, rho: f64, slack: f64) -> Result<bool> {
    let t = sys.identity_minus_scaled(2.0 * rho)?;
    let sd = sigma_max_real(t.d())?;
    let level = if sys.is_strictly_proper() {
        1.0 + slack
    } else {
        1.0
    };
    if sd >= level {
        return Ok(false);
    }
    if sigma_max_at(&t, 0.0)? > level {
        return Ok(false);
    }
    let lvl = level_test(&t, level, sd, &AxisTest::default())?;
    if lvl.omegas.is_empty() {
        return Ok(true);
    }
    let w = &lvl.omegas;
    let mut probes: Vec<f64> = w.windows(2).map(|p| 0.5 * (p[0] + p[1])).collect();
    probes.extend_from_slice(w);
    for x in probes {
        if sigma_max_at(&t, x)? > level {
            return Ok(false);
        }
    }
    Ok(true)
}

/// The OFP index of a stable square system, as a bracket. From
/// [`crate::parallel::PARALLEL_MIN`] states on a thread of rayon's pool
/// ([`crate::parallel::on_pool`]).
pub fn ofp_index(sys: &StateSpace, opts: &OfpOptions) -> Result<OfpIndex> {
    crate::parallel::on_pool(sys.nstates(), || index(sys, opts))
}

/// [`ofp_index`] on the calling thread.
fn index(sys: &StateSpace, opts: &OfpOptions) -> Result<OfpIndex> {
    let (m, p) = (sys.ninputs(), sys.noutputs());
    if m != p {
        return Err(NumericsError::NotSquare("the OFP index", m, p));
    }
    let g = hinf_norm(
        sys,
        &HinfOptions {
            rel_tol: 1e-6,
            verify_upper: false,
            ..HinfOptions::default()
        },
    )?;
    if !(g.gamma_lower > 0.0) {
        return Err(NumericsError::NotOfp("G is identically zero".into()));
    }
    let mut hi = 1.0 / g.gamma_lower;
    let mut lo = 0.0;
    let mut tests = 0;
    // The index cannot exceed 1/σ_max at any frequency, so `hi` fails unless it is exact.
    tests += 1;
    if feasible(sys, hi, opts.strictly_proper_slack)? {
        return Ok(OfpIndex {
            rho_lower: hi,
            rho_upper: hi,
            tests,
        });
    }
    let probe = hi * 1e-9;
    tests += 1;
    if !feasible(sys, probe, opts.strictly_proper_slack)? {
        return Err(NumericsError::NotOfp(format!(
            "‖I − 2ρG‖∞ > 1 already at ρ = {probe:.3e}: G is not passive (Re G(jω) is indefinite somewhere)"
        )));
    }
    lo = f64::max(lo, probe);
    while (hi - lo) > opts.rel_tol * hi {
        let mid = if lo > 0.0 && hi / lo > 4.0 {
            (lo * hi).sqrt()
        } else {
            0.5 * (lo + hi)
        };
        tests += 1;
        if feasible(sys, mid, opts.strictly_proper_slack)? {
            lo = mid;
        } else {
            hi = mid;
        }
        if tests > 400 {
            break;
        }
    }
    Ok(OfpIndex {
        rho_lower: lo,
        rho_upper: hi,
        tests,
    })
}
