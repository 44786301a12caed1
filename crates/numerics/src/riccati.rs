//! Independent confirmation of an H∞ upper bound by the bounded-real lemma.
//!
//! For Hurwitz $A$ and $\gamma > \sigma_{\max}(D)$: $\lVert G\rVert_\infty < \gamma$ iff the
//! Riccati equation $F^\top X + X F + X G_h X + Q_h = 0$ (blocks of $H(\gamma)$, see
//! [`crate::hamiltonian`]) has a stabilising solution $X = X^\top \succeq 0$.
//! We take the stable invariant subspace $[X_1; X_2]$ of $H(\gamma)$ from the decomposition
//! the last level test kept — from the eigenvectors of $W$ in the square-reduced form
//! ([`crate::square_reduced`]: $\lambda_i S b_i + H S b_i$ with $\lambda_i = -\sqrt{\mu_i}$), or
//! from $H$'s own eigenvectors (the general solver, and the fallback when the square-reduced
//! subspace fails a check) — in a real basis (a conjugate pair's vector contributes its real
//! and imaginary parts), form $X = X_2 X_1^{-1}$ and check, with tolerances stated below,
//! that $H$ has exactly $n$ eigenvalues clearly left of the axis, that $X$ is symmetric and
//! positive semidefinite (a Cholesky factor of $X + \mathrm{tol}\lVert X\rVert I$), and that the
//! Riccati residual is small.
//! This is a different computation from the level test that produced the bound,
//! so a crossing missed there is caught here. On the square-reduced path the subspace is
//! built from the same decomposition as the level test (W's eigenvectors, the refined Ritz
//! vectors), so there the check tests X, not the eigenvalues again: a refined tangent pair
//! accepted at its residual bound (1e-10‖H‖) could let an upper bound about 1e-10 too low
//! pass, which `gain-cert`'s 1e-6 certificate margin covers.

use crate::eig::fro;
use crate::error::{NumericsError, Result};
use crate::hamiltonian::{
    assemble, blocks, level_test, AxisTest, Decomposed, HamiltonianBlocks, PENCIL_THRESHOLD,
};
use crate::parallel::PARALLEL_MIN;
use crate::ss::StateSpace;
use faer::linalg::matmul::matmul;
use faer::{c64, Accum, Mat, Par};

/// Smallest relative tolerance of the symmetry, definiteness and residual checks.
pub const RICCATI_TOL: f64 = 1e-6;

/// The outcome of [`verify_upper_bound`].
#[derive(Clone, Debug, serde::Serialize)]
pub struct UpperBoundCheck {
    /// The level checked.
    pub gamma: f64,
    /// Which test was used: `riccati` (the subspace from H's eigenvectors),
    /// `riccati_square_reduced` (from the square-reduced form) or, when γ²I − DᵀD is
    /// ill-conditioned, `pencil`.
    pub method: &'static str,
    /// Whether every check passed.
    pub ok: bool,
    /// ‖X − Xᵀ‖/‖X‖.
    pub symmetry: f64,
    /// Whether (X+Xᵀ)/2 + tol‖X‖I has a Cholesky factor, i.e. λ_min ≥ −tol‖X‖.
    pub semidefinite: bool,
    /// Riccati residual relative to the size of its terms.
    pub residual_rel: f64,
    /// Tolerance used by the checks (adapted to the conditioning of the subspace).
    pub tol: f64,
    /// Why the check failed, if it did.
    pub reason: Option<String>,
}

impl UpperBoundCheck {
    /// A not-yet-passed check at level `gamma`.
    pub fn new(gamma: f64) -> Self {
        Self {
            gamma,
            method: "riccati",
            ok: false,
            symmetry: f64::NAN,
            semidefinite: false,
            residual_rel: f64::NAN,
            tol: RICCATI_TOL,
            reason: None,
        }
    }
}

/// In the pencil regime (γ²I − DᵀD nearly singular) the Riccati form does not exist in
/// floating point; the pencil is re-examined with a looser axis test instead (100× the band),
/// so a crossing the level test only just missed is found.
fn verify_pencil(
    sys: &StateSpace,
    gamma: f64,
    sigma_d: f64,
    mut out: UpperBoundCheck,
) -> Result<UpperBoundCheck> {
    out.method = "pencil";
    let strict = AxisTest {
        rel: 1e-6,
        abs_factor: 1e4,
    };
    let lvl = level_test(sys, gamma, sigma_d, &strict)?;
    out.ok = lvl.omegas.is_empty();
    if !out.ok {
        out.reason = Some(format!(
            "pencil has {} eigenvalue(s) near the imaginary axis",
            lvl.omegas.len()
        ));
    }
    Ok(out)
}

/// Confirms $\lVert G\rVert_\infty < \gamma$ without using the iteration that found γ.
pub fn verify_upper_bound(sys: &StateSpace, gamma: f64, sigma_d: f64) -> Result<UpperBoundCheck> {
    let out = UpperBoundCheck::new(gamma);
    if gamma * gamma - sigma_d * sigma_d < PENCIL_THRESHOLD * gamma * gamma {
        return verify_pencil(sys, gamma, sigma_d, out);
    }
    verify_general(sys, out)
}

/// The Riccati checks with the subspace from the general eigendecomposition of $H$.
fn verify_general(sys: &StateSpace, out: UpperBoundCheck) -> Result<UpperBoundCheck> {
    let hb = blocks(sys, out.gamma);
    let h = assemble(&hb);
    let eigen = crate::schur::eigen(&h)
        .map_err(|_| NumericsError::Decomposition("Hamiltonian eigendecomposition"))?;
    verify_decomposed(
        sys,
        Decomposed::General {
            blocks: hb,
            h,
            eigen,
        },
        out,
    )
}

/// The nearest set closed under conjugation: `z` and its nearest partner `p` (nearest to
/// $\bar z$) become an exact pair when $|p - \bar z| < |\operatorname{Im} z|$ — half the
/// distance from `z` to $\bar z$; a value without such a partner is real (its imaginary part
/// is rounding).
fn conjugate_closed(values: &[c64]) -> Vec<c64> {
    let mut out = values.to_vec();
    let mut done = vec![false; values.len()];
    for i in 0..values.len() {
        if done[i] {
            continue;
        }
        done[i] = true;
        let z = values[i];
        let partner = (0..values.len())
            .filter(|&j| !done[j])
            .min_by(|&a, &b| {
                (values[a] - z.conj())
                    .norm()
                    .total_cmp(&(values[b] - z.conj()).norm())
            })
            .filter(|&j| (values[j] - z.conj()).norm() < z.im.abs());
        match partner {
            Some(j) => {
                done[j] = true;
                let mid = 0.5 * (z + values[j].conj());
                out[i] = mid;
                out[j] = mid.conj();
            }
            None => out[i] = c64::new(z.re, 0.0),
        }
    }
    out
}

/// How column `k` of a real basis is made from complex vectors closed under conjugation.
#[derive(Clone, Copy)]
enum Slot {
    /// A real eigenvalue: the vector with its phase removed.
    Real,
    /// The real part of the vector of a complex eigenvalue whose conjugate's column holds
    /// the imaginary part.
    Re(usize),
    /// The imaginary part of the vector of column `.0`.
    Im(usize),
}

/// Pairs each complex `key[k]` with the column of the same `class` holding its exact
/// conjugate (the solvers return conjugate pairs exactly; a class keeps W's eigenvalues and
/// refined Ritz values apart); a key without one is an error.
fn pair(key: &[c64], class: &[bool]) -> std::result::Result<Vec<Slot>, String> {
    let k = key.len();
    let mut slots: Vec<Option<Slot>> = vec![None; k];
    for j in 0..k {
        if slots[j].is_some() {
            continue;
        }
        if key[j].im == 0.0 {
            slots[j] = Some(Slot::Real);
            continue;
        }
        let partner = (j + 1..k)
            .find(|&p| slots[p].is_none() && class[p] == class[j] && key[p] == key[j].conj())
            .ok_or_else(|| format!("the eigenvalue {} has no exact conjugate", key[j]))?;
        slots[j] = Some(Slot::Re(partner));
        slots[partner] = Some(Slot::Im(j));
    }
    Ok(slots.into_iter().map(|s| s.unwrap_or(Slot::Real)).collect())
}

/// The real basis vector for column `k` (`slots` from [`pair`]) of the complex vectors
/// `col(j)` (rows `0..rows`).
fn real_column(
    slots: &[Slot],
    k: usize,
    rows: usize,
    col: impl Fn(usize, usize) -> c64,
) -> Vec<f64> {
    match slots[k] {
        Slot::Real => {
            // An eigenvector of a real eigenvalue of a real matrix is real up to a phase:
            // divide by the phase of its largest entry.
            let big = (0..rows)
                .map(|i| col(i, k))
                .max_by(|a, b| a.norm_sqr().total_cmp(&b.norm_sqr()))
                .unwrap_or(c64::new(1.0, 0.0));
            let phase = if big.norm() > 0.0 {
                big.conj() / big.norm()
            } else {
                c64::new(1.0, 0.0)
            };
            (0..rows).map(|i| (col(i, k) * phase).re).collect()
        }
        Slot::Re(_) => (0..rows).map(|i| col(i, k).re).collect(),
        Slot::Im(j) => (0..rows).map(|i| col(i, j).im).collect(),
    }
}

/// The Riccati checks on an already decomposed Hamiltonian at level `out.gamma`. A
/// square-reduced decomposition whose subspace fails is re-checked with the general one.
pub fn verify_decomposed(
    sys: &StateSpace,
    dec: Decomposed<'_>,
    mut out: UpperBoundCheck,
) -> Result<UpperBoundCheck> {
    let n = sys.nstates();
    match dec {
        Decomposed::General { blocks, h, eigen } => {
            let s = &eigen.values;
            let stable: Vec<usize> = (0..2 * n).filter(|&k| s[k].re < 0.0).collect();
            // Accuracy of the computed invariant subspace degrades like ε‖H‖/min|Re λ| (the
            // eigenvalues closest to the axis are the worst conditioned). The checks use that
            // as their tolerance, within [1e-6, 1e-2]: a subspace that mixes in an
            // imaginary-axis eigenvalue (a missed crossing) is not Lagrangian and gives an X
            // that is wrong by O(1).
            let min_re = s.iter().map(|z| z.re.abs()).fold(f64::INFINITY, f64::min);
            out.tol = (1e2 * f64::EPSILON * fro(&h) / min_re).clamp(RICCATI_TOL, 1e-2);
            if stable.len() != n {
                out.reason = Some(format!(
                    "H(γ) has {} eigenvalues in the open left half-plane, need {n}",
                    stable.len()
                ));
                return Ok(out);
            }
            let key: Vec<c64> = stable.iter().map(|&k| s[k]).collect();
            let slots = match pair(&key, &vec![false; n]) {
                Ok(slots) => slots,
                Err(reason) => {
                    out.reason = Some(reason);
                    return Ok(out);
                }
            };
            let u = &eigen.vectors;
            let mut x1 = crate::dense::zeros::<f64>(n, n);
            let mut x2 = crate::dense::zeros::<f64>(n, n);
            for k in 0..n {
                let col = real_column(&slots, k, 2 * n, |i, j| u[(i, stable[j])]);
                for i in 0..n {
                    x1[(i, k)] = col[i];
                    x2[(i, k)] = col[n + i];
                }
            }
            drop((h, eigen));
            check_graph(&blocks, x1, x2, out)
        }
        Decomposed::SquareReduced {
            blocks,
            q1,
            q2,
            eigen,
            norm_h,
            norm_n,
            groups,
        } => {
            let gamma = out.gamma;
            // In a closure that owns the decomposition, so W's vectors, (Q₁, Q₂) and the
            // blocks are dropped before a fallback builds the general one.
            let square_reduced = move || -> std::result::Result<UpperBoundCheck, String> {
                let mut out = out;
                out.method = "riccati_square_reduced";
                let mu = &eigen.values;
                let mut grouped = vec![false; n];
                for g in &groups {
                    for &k in &g.members {
                        grouped[k] = true;
                    }
                }
                // λ_i = −√μ_i, the stable member of each pair; a cluster's stable Ritz values.
                let mut lam: Vec<c64> = mu.iter().map(|m| -m.sqrt()).collect();
                // The key the columns are paired by: μ (exact conjugates from the solver), or
                // for a refined column its Ritz value.
                let mut key = mu.clone();
                // A cluster's stable eigenvalues: the refined ones left of the axis near +jω_c and
                // their conjugates near −jω_c, one per member.
                let mut cluster_vectors = Vec::new();
                for g in &groups {
                    let stable: Vec<usize> = (0..g.refined.values.len())
                        .filter(|&c| g.refined.values[c].re < 0.0)
                        .collect();
                    // Near the origin all 2k are refined (k stable); near +jω_c the k there
                    // (k/2 stable, their conjugates the other k/2).
                    let per = if g.at_zero { 1 } else { 2 };
                    if per * stable.len() != g.members.len() {
                        let reason = format!(
                            "a refined cluster of {} has {} stable Ritz values",
                            g.members.len(),
                            stable.len()
                        );
                        return Err(reason);
                    }
                    // Near the origin rounding leaves the refined values of a real H only nearly
                    // closed under conjugation; make them exactly so (the pairing of the real
                    // basis needs it). Near +jω_c the conjugates are added below.
                    let raw: Vec<c64> = stable.iter().map(|&c| g.refined.values[c]).collect();
                    let snapped = if g.at_zero {
                        conjugate_closed(&raw)
                    } else {
                        raw
                    };
                    let mut slots = g.members.iter();
                    for (&c, &z) in stable.iter().zip(&snapped) {
                        for conj in [false, true].into_iter().take(per) {
                            if let Some(&k) = slots.next() {
                                lam[k] = if conj { z.conj() } else { z };
                                key[k] = lam[k];
                                cluster_vectors.push((k, c, conj, g));
                            }
                        }
                    }
                }
                if let Some(z) = lam.iter().find(|z| !(z.re < 0.0)) {
                    // A (numerically) tangent pair left on the axis: the general subspace,
                    // which sees the pair split, decides.
                    let reason = format!("H(γ) has the eigenvalue {z} on the imaginary axis");
                    return Err(reason);
                }
                let slots = pair(&key, &grouped)?;
                drop(key);
                let min_re = lam.iter().map(|z| z.re.abs()).fold(f64::INFINITY, f64::min);
                let min_abs = (0..n)
                    .filter(|&k| !grouped[k])
                    .map(|k| lam[k].norm())
                    .fold(f64::INFINITY, f64::min);
                // The square-root loss ε‖H²‖/|λ| adds to the subspace error (module docs of
                // square_reduced); refined clusters carry the general error.
                let loss = if min_abs.is_finite() {
                    norm_n / (2.0 * min_abs)
                } else {
                    0.0
                };
                out.tol = (1e2 * f64::EPSILON * (norm_h + loss) / min_re).clamp(RICCATI_TOL, 1e-2);
                let v = &eigen.vectors;
                let mut bv = crate::dense::zeros::<f64>(n, n);
                for k in (0..n).filter(|&k| !grouped[k]) {
                    let col = real_column(&slots, k, n, |i, j| v[(i, j)]);
                    for (i, x) in col.into_iter().enumerate() {
                        bv[(i, k)] = x;
                    }
                }
                // S B_v = [P1; −P2] with P_i = Q_i B_v, and HS B_v = [F P1 − G P2; −Q P1 + Fᵀ P2]
                // (G, Q by their low-rank factors): four n×n products, each temporary dropped as
                // soon as it is used (at 2000 states one n×n matrix is 32 MB).
                let (f, gh, qh) = (&*blocks.f, &blocks.g_factors, &blocks.q_factors);
                // (Pairs of independent products, one per core on large problems.)
                let both = |x: &(dyn Fn() -> Mat<f64> + Sync),
                            y: &(dyn Fn() -> Mat<f64> + Sync)| {
                    if n >= PARALLEL_MIN {
                        rayon::join(x, y)
                    } else {
                        (x(), y())
                    }
                };
                // W's eigenvectors and Q's blocks are not needed past these products (at 2000
                // states 128 MB between them).
                drop(eigen);
                let (p1, p2) = both(&|| &q1 * &bv, &|| &q2 * &bv);
                drop((bv, q1, q2));
                let (mut x1, mut x2) = both(
                    &|| {
                        let mut x1 = f * &p1;
                        matmul(&mut x1, Accum::Add, &gh.0, &gh.1 * &p2, -1.0, Par::Seq);
                        x1
                    },
                    &|| {
                        let mut x2 = f.transpose() * &p2;
                        matmul(&mut x2, Accum::Add, &qh.0, &qh.1 * &p1, -1.0, Par::Seq);
                        x2
                    },
                );
                for k in (0..n).filter(|&k| !grouped[k]) {
                    // (the coefficient of S b on this column, of S b on the partner's column)
                    let (own, other, partner) = match slots[k] {
                        Slot::Real => (lam[k].re, 0.0, k),
                        Slot::Re(p) => (lam[k].re, -lam[k].im, p),
                        Slot::Im(j) => (lam[j].re, lam[j].im, j),
                    };
                    for i in 0..n {
                        x1[(i, k)] += own * p1[(i, k)] + other * p1[(i, partner)];
                        x2[(i, k)] -= own * p2[(i, k)] + other * p2[(i, partner)];
                    }
                }
                drop((p1, p2));
                // Refined columns: their Ritz vectors of H (and conjugates), in the same basis.
                let mut refined: Vec<Option<Vec<c64>>> = vec![None; n];
                for &(k, c, conj, g) in &cluster_vectors {
                    let col = (0..2 * n).map(|i| {
                        let z = g.refined.vectors[(i, c)];
                        if conj {
                            z.conj()
                        } else {
                            z
                        }
                    });
                    refined[k] = Some(col.collect());
                }
                for &(k, ..) in &cluster_vectors {
                    let col = real_column(&slots, k, 2 * n, |i, j| {
                        refined[j].as_ref().map_or(c64::new(0.0, 0.0), |v| v[i])
                    });
                    for i in 0..n {
                        x1[(i, k)] = col[i];
                        x2[(i, k)] = col[n + i];
                    }
                }
                match check_graph(&blocks, x1, x2, out) {
                    Ok(checked) if checked.ok => Ok(checked),
                    Ok(checked) => Err(checked.reason.unwrap_or_default()),
                    Err(e) => Err(e.to_string()),
                }
            };
            match square_reduced() {
                Ok(checked) => Ok(checked),
                Err(why) => fallback(sys, gamma, why),
            }
        }
    }
}

/// The general check after the square-reduced one could not confirm (`why`).
fn fallback(sys: &StateSpace, gamma: f64, why: String) -> Result<UpperBoundCheck> {
    if std::env::var_os("SEI_HINF_DEBUG").is_some() {
        eprintln!("riccati: square-reduced subspace refused: {why}");
    }
    let mut general = verify_general(sys, UpperBoundCheck::new(gamma))?;
    if !general.ok {
        general.reason = general
            .reason
            .map(|r| format!("{r} (the square-reduced subspace failed too: {why})"));
    }
    Ok(general)
}

/// The checks on $X = X_2 X_1^{-1}$ from a real basis $[X_1; X_2]$ of the stable subspace.
/// Every step reuses or drops its inputs (three $n\times n$ matrices live at most: at 2000
/// states each is 32 MB).
fn check_graph(
    hb: &HamiltonianBlocks,
    x1: Mat<f64>,
    x2: Mat<f64>,
    mut out: UpperBoundCheck,
) -> Result<UpperBoundCheck> {
    let n = x1.nrows();
    let tol = out.tol;
    // The products and the solve on both cores on large problems (the parallel sums'
    // rounding is fixed by `parallel::THREADS`, not by the machine).
    let par = crate::parallel::products(n);
    // X = X2 X1^{-1}  <=>  X1^T X^T = X2^T: `xt` holds Xᵀ.
    let x1t = crate::dense::copy_of(x1.transpose());
    drop(x1);
    let mut xt = crate::dense::copy_of(x2.transpose());
    drop(x2);
    crate::dense::Lu::new(x1t, par).solve_in_place(xt.as_mut(), par);
    let xnorm = fro(&xt);
    // NaN would pass every `>` test below: refuse a non-finite X first.
    if !xnorm.is_finite() {
        out.reason = Some("the stable invariant subspace has no graph form (X1 singular)".into());
        return Ok(out);
    }
    let xnorm = xnorm.max(f64::MIN_POSITIVE);
    // ‖X − Xᵀ‖_F, then X ← (X + Xᵀ)/2 in place.
    let mut asym = 0.0;
    for j in 0..n {
        for i in 0..j {
            let (a, b) = (xt[(i, j)], xt[(j, i)]);
            asym += 2.0 * (a - b) * (a - b);
            let m = 0.5 * (a + b);
            xt[(i, j)] = m;
            xt[(j, i)] = m;
        }
    }
    out.symmetry = asym.sqrt() / xnorm;
    let mut xs = xt;
    // λ_min(X) ≥ −tol‖X‖ iff X + tol‖X‖I has a Cholesky factor (to rounding).
    let diagonal: Vec<f64> = (0..n).map(|i| xs[(i, i)]).collect();
    for i in 0..n {
        xs[(i, i)] += tol * xnorm;
    }
    out.semidefinite = {
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch};
        let mut l = crate::dense::copy(&xs);
        let mut mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(n, par, Default::default()));
        let stack = MemStack::new(&mut mem);
        cholesky_in_place(
            l.as_mut(),
            Default::default(),
            par,
            stack,
            Default::default(),
        )
        .is_ok()
    };
    for (i, d) in diagonal.into_iter().enumerate() {
        xs[(i, i)] = d;
    }
    // F^T X + X F + X G X + Q = Z + Zᵀ + (X G_l)(G_r X) + Q with Z = X F (X symmetric).
    let (gl, gr) = &hb.g_factors;
    let mut res = crate::dense::zeros::<f64>(n, n);
    matmul(&mut res, Accum::Replace, &xs, &*hb.f, 1.0, par);
    for j in 0..n {
        for i in 0..=j {
            let s = res[(i, j)] + res[(j, i)];
            res[(i, j)] = s;
            res[(j, i)] = s;
        }
    }
    let xg = &xs * gl;
    let gx = gr * &xs;
    matmul(&mut res, Accum::Add, &xg, &gx, 1.0, Par::Seq);
    let (ql, qr) = &hb.q_factors;
    matmul(&mut res, Accum::Add, ql, qr, 1.0, Par::Seq);
    let scale = 2.0 * fro(&hb.f) * xnorm + hb.norm_g() * xnorm * xnorm + hb.norm_q();
    out.residual_rel = fro(&res) / scale.max(f64::MIN_POSITIVE);
    let mut fails = Vec::new();
    if out.symmetry > tol {
        fails.push(format!("X is not symmetric ({:.1e})", out.symmetry));
    }
    if !out.semidefinite {
        fails.push(format!(
            "X is not positive semidefinite (X + {tol:.1e}‖X‖I has no Cholesky factor)"
        ));
    }
    if !(out.residual_rel <= tol) {
        fails.push(format!("Riccati residual {:.1e}", out.residual_rel));
    }
    out.ok = fails.is_empty();
    if !out.ok {
        out.reason = Some(fails.join("; "));
    }
    Ok(out)
}
