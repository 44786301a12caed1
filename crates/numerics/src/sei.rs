//! The system an SEI creates at an IBR terminal (the seed's Figure `fig:passivation`,
//! eqs. `step1`–`step2`): with $\Delta v = G\,\Delta i$,
//!
//! $$\Delta v' = \kappa\,\Delta v + \beta\,\Delta i, \qquad \Delta i' = \alpha\,\Delta v + \Delta i,$$
//!
//! so $G' = (\kappa G + \beta I)(I + \alpha G)^{-1}$. For $G = (A, B, C, D)$ and
//! $M = (I + \alpha D)^{-1}$:
//!
//! $$G' = \big(A - \alpha B M C,\; B M,\; \kappa C - \alpha(\kappa D + \beta I) M C,\; (\kappa D + \beta I) M\big).$$
//!
//! Lemma 2 (Xia et al. 2018, Theorem 4): if $\beta \ge \kappa\gamma > 0$ and $\kappa > \alpha\beta > 0$,
//! $G'$ is OFP with index $\sigma = \tfrac12(1/\beta + \alpha/\kappa)$.

use crate::error::{NumericsError, Result};
use crate::ss::StateSpace;
use faer::linalg::solvers::Solve;
use faer::Mat;

/// The passivated system Δi' → Δv' for SEI parameters (α, β, κ).
pub fn passivated(sys: &StateSpace, alpha: f64, beta: f64, kappa: f64) -> Result<StateSpace> {
    let (m, p) = (sys.ninputs(), sys.noutputs());
    if m != p {
        return Err(NumericsError::NotSquare("an SEI", m, p));
    }
    for (field, x) in [("alpha", alpha), ("beta", beta), ("kappa", kappa)] {
        if !x.is_finite() {
            return Err(NumericsError::Invalid {
                field: field.into(),
                detail: "must be finite".into(),
            });
        }
    }
    let eye = |k: usize| Mat::<f64>::from_fn(k, k, |i, j| if i == j { 1.0 } else { 0.0 });
    let i_ad = eye(m) + faer::Scale(alpha) * sys.d();
    let mm = i_ad.partial_piv_lu().solve(eye(m));
    let kd_b = faer::Scale(kappa) * sys.d() + faer::Scale(beta) * eye(m);
    let a = sys.a() - faer::Scale(alpha) * (sys.b() * &mm * sys.c());
    let b = sys.b() * &mm;
    let c = faer::Scale(kappa) * sys.c() - faer::Scale(alpha) * (&kd_b * &mm * sys.c());
    let d = &kd_b * &mm;
    StateSpace::new(a, b, c, d)
}
