//! The Hamiltonian level test of the Bruinsma–Steinbuch algorithm.
//!
//! For $\gamma > \sigma_{\max}(D)$ let $R = \gamma^2 I - D^\top D$ and
//! $F = A + B R^{-1} D^\top C$. Then $\gamma$ is a singular value of $G(j\omega)$
//! iff $j\omega$ is an eigenvalue of
//!
//! $$H(\gamma) = \begin{bmatrix} F & \gamma B R^{-1} B^\top \\
//!   -\gamma^{-1} C^\top (I + D R^{-1} D^\top) C & -F^\top \end{bmatrix}$$
//!
//! (the co-state is scaled by $1/\gamma$ so both off-diagonal blocks scale alike).
//! When $R$ is ill-conditioned ($\gamma$ close to $\sigma_{\max}(D)$) the same
//! eigenvalues are taken from the regular pencil $\lambda E - M$ that never inverts $R$:
//!
//! $$M = \begin{bmatrix} A & 0 & B & 0\\ 0 & -A^\top & 0 & -C^\top\\
//!   0 & B^\top & -\gamma I & D^\top\\ C & 0 & D & -\gamma I\end{bmatrix},\quad
//!   E = \operatorname{diag}(I_n, I_n, 0, 0).$$
//!
//! The eigenvalues of $H$ come from Van Loan's square-reduced method by default
//! ([`crate::square_reduced`]: an $n\times n$ eigenproblem, the $\pm\lambda$ pairing exact, a
//! simple imaginary-axis eigenvalue kept exactly on the axis). Its eigenvalues carry an
//! error $\delta\mu = c\,\varepsilon\lVert H^2\rVert$ in $\mu = \lambda^2$; wherever that error
//! could change the answer of the imaginary-axis test ([`AxisTest`]) — eigenvalues near 0,
//! nearly equal real $\mu$ that could be a split complex pair, a real part within the error of
//! the test's band — the level is recomputed with the general $2n\times 2n$ solver, which is
//! also available on its own ([`LevelSolver::General`]) as the cross-check.

use crate::eig::fro;
use crate::error::{NumericsError, Result};
use crate::refine::{refine_cluster, Refined};
use crate::square_reduced::square_reduce;
use crate::ss::StateSpace;
use faer::linalg::solvers::Solve;
use faer::{c64, Mat};
use std::borrow::Cow;

/// How the level test was evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LevelMethod {
    /// Eigenvalues of the 2n×2n Hamiltonian matrix by the general (QR) eigensolver.
    Hamiltonian,
    /// Van Loan's square-reduced method on n×n blocks ([`crate::square_reduced`]).
    SquareReduced,
    /// Generalised eigenvalues of the (2n+m+p) extended pencil.
    Pencil,
}

/// `R` is considered ill-conditioned when λ_min(R)/γ² falls below this.
pub const PENCIL_THRESHOLD: f64 = 1e-8;

/// The Hamiltonian blocks $(F, G, Q)$ with $H = [F, G; -Q, -F^\top]$, $G$ and $Q$ (symmetric,
/// of rank $m$ and $p$) by their low-rank factors only: at 2000 states two full $n\times n$
/// matrices would be 64 MB that no structured computation needs.
pub struct HamiltonianBlocks<'a> {
    /// $F$: borrowed from the system when $D = 0$ ($F = A$), so no copy of $A$ is held.
    pub f: Cow<'a, Mat<f64>>,
    /// Low-rank factors $G = G_l G_r$ ($n\times m$, $m\times n$) and $Q = Q_l Q_r$
    /// ($n\times p$, $p\times n$): $H$ is block-diagonal plus rank $m+p$.
    pub g_factors: (Mat<f64>, Mat<f64>),
    pub q_factors: (Mat<f64>, Mat<f64>),
}

impl HamiltonianBlocks<'_> {
    /// $G = G_lG_r$, formed.
    pub fn g(&self) -> Mat<f64> {
        &self.g_factors.0 * &self.g_factors.1
    }

    /// $Q = Q_lQ_r$, formed.
    pub fn q(&self) -> Mat<f64> {
        &self.q_factors.0 * &self.q_factors.1
    }

    /// $\lVert G\rVert_F$ from the factors: $\lVert G_lG_r\rVert_F^2 =
    /// \operatorname{tr}\big((G_l^\top G_l)(G_rG_r^\top)\big)$, two small Gram matrices.
    pub fn norm_g(&self) -> f64 {
        factored_norm(&self.g_factors)
    }

    /// $\lVert Q\rVert_F$ from the factors (as [`Self::norm_g`]).
    pub fn norm_q(&self) -> f64 {
        factored_norm(&self.q_factors)
    }
}

fn factored_norm((l, r): &(Mat<f64>, Mat<f64>)) -> f64 {
    let (gl, gr) = (l.transpose() * l, r * r.transpose());
    let k = gl.nrows();
    let mut t = 0.0;
    for i in 0..k {
        for j in 0..k {
            t += gl[(i, j)] * gr[(j, i)];
        }
    }
    t.max(0.0).sqrt()
}

/// Builds the blocks of $H(\gamma)$. Requires $\gamma > \sigma_{\max}(D)$.
pub fn blocks(sys: &StateSpace, gamma: f64) -> HamiltonianBlocks<'_> {
    let (a, b, c, d) = (sys.a(), sys.b(), sys.c(), sys.d());
    let m = sys.ninputs();
    let p = sys.noutputs();
    if sys.is_strictly_proper() {
        let gl = faer::Scale(1.0 / gamma) * b;
        let ql = faer::Scale(1.0 / gamma) * c.transpose();
        return HamiltonianBlocks {
            f: Cow::Borrowed(a),
            g_factors: (gl, b.transpose().to_owned()),
            q_factors: (ql, crate::dense::copy(c)),
        };
    }
    let r = crate::dense::from_fn(m, m, |i, j| if i == j { gamma * gamma } else { 0.0 })
        - d.transpose() * d;
    let lu = r.partial_piv_lu();
    let rinv_dtc = lu.solve(d.transpose() * c); // m×n
    let rinv_bt = lu.solve(b.transpose()); // m×n
    let f = a + b * &rinv_dtc;
    let gl = faer::Scale(gamma) * b;
    let rinv_dt = lu.solve(d.transpose()); // m×p
    let w = crate::dense::from_fn(p, p, |i, j| if i == j { 1.0 } else { 0.0 }) + d * &rinv_dt;
    let ql = faer::Scale(1.0 / gamma) * c.transpose();
    let qr = &w * c;
    HamiltonianBlocks {
        f: Cow::Owned(f),
        g_factors: (gl, rinv_bt),
        q_factors: (ql, qr),
    }
}

/// Assembles $H = [F, G; -Q, -F^\top]$.
pub fn assemble(hb: &HamiltonianBlocks) -> Mat<f64> {
    let n = hb.f.nrows();
    let (g, q) = (hb.g(), hb.q());
    crate::dense::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
        (true, true) => hb.f[(i, j)],
        (true, false) => g[(i, j - n)],
        (false, true) => -q[(i - n, j)],
        (false, false) => -hb.f[(j - n, i - n)],
    })
}

/// Largest entry below the subdiagonal of the square-reduced $W$ (relative to
/// $\lVert H^2\rVert_F$) the level test accepts before handing the level to the general
/// solver: $10^4$ times the rounding level of a 2000-state reduction.
pub const BELOW_SUBDIAGONAL_MAX: f64 = 1e-8;

/// Which eigensolver the level test uses outside the pencil regime.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LevelSolver {
    /// The square-reduced method (at every order: at 1996 states it takes about half the
    /// general solver's time, `docs/performance.md`), falling back to the
    /// general solver where its accuracy could change the answer.
    #[default]
    Structured,
    /// The general 2n×2n eigensolver only (the cross-check).
    General,
}

/// Options of the imaginary-axis test.
#[derive(Clone, Copy, Debug)]
pub struct AxisTest {
    /// An eigenvalue λ is on the imaginary axis when |Re λ| ≤ `rel`·|λ| + `abs_factor`·ε·‖H‖_F.
    /// The first term is scale-free (invariant under s → c·s).
    pub rel: f64,
    /// Multiplier of the absolute floor, for eigenvalues near the origin.
    pub abs_factor: f64,
}

impl Default for AxisTest {
    fn default() -> Self {
        Self {
            rel: 1e-8,
            abs_factor: 100.0,
        }
    }
}

/// Result of one level test.
pub struct Level {
    /// Frequencies ω ≥ 0 (sorted) where σ(G(jω)) = γ, as detected.
    pub omegas: Vec<f64>,
    /// How the eigenvalues were computed.
    pub method: LevelMethod,
}

fn axis_omegas(ev: impl Iterator<Item = c64>, scale: f64, t: &AxisTest) -> Vec<f64> {
    let floor = t.abs_factor * f64::EPSILON * scale;
    let mut w: Vec<f64> = ev
        .filter(|z| z.re.is_finite() && z.im.is_finite())
        .filter(|z| z.re.abs() <= t.rel * z.norm() + floor)
        .filter(|z| z.im >= 0.0)
        .map(|z| z.im)
        .collect();
    w.sort_by(f64::total_cmp);
    w
}

/// Detects the frequencies where $\gamma$ is a singular value of $G(j\omega)$.
/// `sigma_d` is $\sigma_{\max}(D)$; requires `gamma > sigma_d`.
pub fn level_test(sys: &StateSpace, gamma: f64, sigma_d: f64, t: &AxisTest) -> Result<Level> {
    level_test_keep(sys, gamma, sigma_d, t, false, LevelSolver::Structured).map(|(l, _)| l)
}

/// What a level test keeps for the upper-bound confirmation at the same level
/// ([`crate::riccati`]), so it does not decompose $H$ again.
pub enum Decomposed<'a> {
    /// The general eigendecomposition of the assembled $H$.
    General {
        blocks: HamiltonianBlocks<'a>,
        h: Mat<f64>,
        eigen: crate::schur::Eigen,
    },
    /// The square-reduced form: $(Q_1, Q_2)$ and the eigendecomposition of $W$.
    SquareReduced {
        blocks: HamiltonianBlocks<'a>,
        q1: Mat<f64>,
        q2: Mat<f64>,
        eigen: crate::schur::Eigen,
        /// $\lVert H\rVert_F$ and $\lVert H^2\rVert_F$.
        norm_h: f64,
        norm_n: f64,
        /// Clusters of $W$'s eigenvalues refined on $H$ (their Ritz vectors replace the
        /// formula's).
        groups: Vec<Group>,
    },
}

/// $\lVert H\rVert_F$ from its blocks.
pub fn norm_from_blocks(hb: &HamiltonianBlocks) -> f64 {
    (2.0 * fro(&hb.f).powi(2) + hb.norm_g().powi(2) + hb.norm_q().powi(2)).sqrt()
}

/// A cluster of $W$'s eigenvalues (indices into its eigenvalue list) replaced by their
/// refinement on $H$.
pub struct Group {
    pub members: Vec<usize>,
    /// The Ritz pairs: the members' eigenvalues near $+j\omega_c$, or, `at_zero`, all $2k$
    /// of $\pm\sqrt{\mu}$ near the origin.
    pub refined: Refined,
    pub at_zero: bool,
}

/// $\mu$ this many times its error $\delta\mu$ from 0 is refined with the origin's cluster.
pub const ZERO_CLUSTER: f64 = 4.0;

/// Largest cluster the refinement handles; a bigger one goes to the general solver.
pub const MAX_GROUP: usize = 8;

/// With `SEI_HINF_DEBUG` set, prints a refined cluster: its W-eigenvalues, the relative
/// residual and the Ritz values (or that the refinement gave up).
fn debug_cluster(
    where_: &str,
    mu: &[c64],
    members: &[usize],
    refined: Option<&Refined>,
    norm_h: f64,
) {
    if std::env::var_os("SEI_HINF_DEBUG").is_some() {
        let m: Vec<c64> = members.iter().map(|&k| mu[k]).collect();
        let r = refined.map(|r| (r.residual / norm_h, &r.values));
        eprintln!("structured: cluster {where_} {m:?} refined {r:?}");
    }
}

/// Distance from $j\omega_c$ to the nearest eigenvalue of $H$ outside the cluster: the
/// $\pm\sqrt{\mu}$ of the other $\mu$, and the cluster's own mirror image near $-j\omega_c$.
fn gap_to(mu: &[c64], members: &[usize], omega_c: f64) -> f64 {
    let c = c64::new(0.0, omega_c);
    let mirror = if omega_c > 0.0 {
        2.0 * omega_c
    } else {
        f64::INFINITY
    };
    mu.iter()
        .enumerate()
        .filter(|(k, _)| !members.contains(k))
        .map(|(_, m)| {
            let l = m.sqrt();
            (l - c).norm().min((-l - c).norm())
        })
        .fold(mirror, f64::min)
}

/// The imaginary-axis crossings from the eigenvalues $\mu$ of $W$ (square-reduced form), with
/// the clusters that needed refinement, or `None` when the general solver must decide.
///
/// A simple real $\mu < 0$ of the real matrix $W$ stays real under perturbation, so its pair
/// $\pm j\sqrt{-\mu}$ is exactly on the axis: a crossing. Eigenvalues near the negative real
/// axis that lie close together (a tangent pair, a complex pair whose distance from the
/// axis is within the error $\delta\mu/(2|\lambda|)$) are refined on $H$
/// ([`refine_cluster`]) and judged by the general test on their Ritz values. The rest are far
/// from the axis.
fn structured_omegas(
    mu: &[c64],
    norm_h: f64,
    norm_n: f64,
    t: &AxisTest,
    refine: &dyn Fn(f64, f64, f64, usize) -> Option<Refined>,
) -> Option<(Vec<f64>, Vec<Group>)> {
    let dmu = t.abs_factor * f64::EPSILON * norm_n;
    let floor = t.abs_factor * f64::EPSILON * norm_h;
    let band = |lam: c64| t.rel * lam.norm() + floor;
    let mut w = Vec::new();
    let mut groups = Vec::new();
    let mut near = Vec::new();
    let mut zero = Vec::new();
    for (i, &m) in mu.iter().enumerate() {
        if !(m.re.is_finite() && m.im.is_finite()) {
            return None;
        }
        if m.norm() <= ZERO_CLUSTER * dmu {
            zero.push(i);
            continue;
        }
        if m.re < 0.0 && m.im.abs() <= 1e-2 * m.norm() {
            near.push(i);
            continue;
        }
        // Far from the negative real axis: λ = √μ is far from the imaginary axis unless the
        // error could bring it there.
        if m.im < 0.0 {
            continue;
        }
        let lam = m.sqrt();
        let err = dmu / (2.0 * lam.norm());
        if lam.re.abs() - err <= band(lam) {
            if std::env::var_os("SEI_HINF_DEBUG").is_some() {
                eprintln!("structured: far eigenvalue {m} ambiguous (err {err:e})");
            }
            return None;
        }
    }
    if !zero.is_empty() {
        // μ within its error of 0: H's 2k eigenvalues ±√μ near the origin, refined together
        // (a peak at or near ω = 0).
        if zero.len() > MAX_GROUP {
            return None;
        }
        let radius = zero
            .iter()
            .map(|&k| mu[k].norm().sqrt())
            .fold(0.0, f64::max);
        let gap = gap_to(mu, &zero, 0.0);
        let refined = refine(0.0, radius, gap, 2 * zero.len());
        debug_cluster("at 0", mu, &zero, refined.as_ref(), norm_h);
        let refined = refined?;
        for &z in &refined.values {
            if z.im >= 0.0 && z.re.abs() <= band(z) {
                w.push(z.im);
            }
        }
        groups.push(Group {
            members: zero,
            refined,
            at_zero: true,
        });
    }
    near.sort_by(|&a, &b| mu[a].re.total_cmp(&mu[b].re));
    let mut start = 0;
    while start < near.len() {
        let mut end = start + 1;
        while end < near.len() {
            let (a, b) = (mu[near[end - 1]], mu[near[end]]);
            if (b.re - a.re).abs() > 1e-3 * a.norm().max(b.norm()) + dmu {
                break;
            }
            end += 1;
        }
        let members: Vec<usize> = near[start..end].to_vec();
        start = end;
        let first = mu[members[0]];
        if members.len() == 1 && first.im == 0.0 {
            w.push((-first.re).sqrt());
            continue;
        }
        if members.len() == 2 && first.im != 0.0 && mu[members[1]] == first.conj() {
            // One complex pair on its own: decided if the error cannot move it across.
            let lam = first.sqrt();
            let err = dmu / (2.0 * lam.norm());
            let re = lam.re.abs();
            if re + err <= band(lam) {
                w.push(lam.im.abs());
                continue;
            }
            if re - err > band(lam) {
                continue;
            }
        }
        if members.len() > MAX_GROUP {
            if std::env::var_os("SEI_HINF_DEBUG").is_some() {
                eprintln!(
                    "structured: a cluster of {} eigenvalues near the axis",
                    members.len()
                );
            }
            return None;
        }
        // Refined on H near +jω_c, ω_c from the cluster's centre.
        let (lo, hi) = members
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &k| {
                (l.min(mu[k].re), h.max(mu[k].re))
            });
        let omega_c = (-(lo + hi) / 2.0).sqrt();
        let spread_mu = (hi - lo).max(members.iter().map(|&k| mu[k].im.abs()).fold(0.0, f64::max));
        let gap = gap_to(mu, &members, omega_c);
        let refined = refine(omega_c, spread_mu / (2.0 * omega_c), gap, members.len());
        debug_cluster("near the axis", mu, &members, refined.as_ref(), norm_h);
        let refined = refined?;
        for &z in &refined.values {
            if z.re.abs() <= band(z) {
                w.push(z.im.abs());
            }
        }
        groups.push(Group {
            members,
            refined,
            at_zero: false,
        });
    }
    w.sort_by(f64::total_cmp);
    Some((w, groups))
}

/// [`level_test`], optionally computing eigenvectors too (`keep`) and returning them.
/// Nothing is kept in the pencil regime.
pub fn level_test_keep<'a>(
    sys: &'a StateSpace,
    gamma: f64,
    sigma_d: f64,
    t: &AxisTest,
    keep: bool,
    solver: LevelSolver,
) -> Result<(Level, Option<Decomposed<'a>>)> {
    if !(gamma > sigma_d) {
        return Err(NumericsError::Hinf(format!(
            "level {gamma} is not above sigma_max(D) = {sigma_d}"
        )));
    }
    let ill = gamma * gamma - sigma_d * sigma_d < PENCIL_THRESHOLD * gamma * gamma;
    if ill {
        return pencil_level(sys, gamma, t).map(|l| (l, None));
    }
    let hb = blocks(sys, gamma);
    if solver == LevelSolver::Structured {
        let norm_h = norm_from_blocks(&hb);
        let sr = square_reduce(&hb, keep);
        // A reduction that left more than rounding below W's subdiagonal (it never should)
        // would give wrong eigenvalues: the general solver decides.
        if !(sr.below <= BELOW_SUBDIAGONAL_MAX) {
            return general_level(hb, t, keep);
        }
        // W's eigenproblem can fail where H's would not (H² overflows for ‖H‖ ≳ 1e154):
        // the general solver then decides.
        let decomposed = if keep {
            crate::schur::eigen_hessenberg(&sr.w)
                .ok()
                .map(|e| (e.values.clone(), Some(e)))
        } else {
            crate::schur::eigenvalues_hessenberg(&sr.w)
                .ok()
                .map(|mu| (mu, None))
        };
        let Some((mu, eigen)) = decomposed else {
            return general_level(hb, t, keep);
        };
        let refine = |omega_c: f64, spread: f64, gap: f64, k: usize| {
            refine_cluster(&hb, norm_h, omega_c, spread, gap, k)
        };
        if let Some((omegas, groups)) = structured_omegas(&mu, norm_h, sr.norm_n, t, &refine) {
            let level = Level {
                omegas,
                method: LevelMethod::SquareReduced,
            };
            let kept = match (eigen, sr.q) {
                (Some(eigen), Some((q1, q2))) => Some(Decomposed::SquareReduced {
                    blocks: hb,
                    q1,
                    q2,
                    eigen,
                    norm_h,
                    norm_n: sr.norm_n,
                    groups,
                }),
                _ => None,
            };
            return Ok((level, kept));
        }
    }
    general_level(hb, t, keep)
}

/// The level test by the general eigensolver on the assembled $H$.
fn general_level<'a>(
    hb: HamiltonianBlocks<'a>,
    t: &AxisTest,
    keep: bool,
) -> Result<(Level, Option<Decomposed<'a>>)> {
    let h = assemble(&hb);
    let scale = fro(&h);
    if keep {
        let eigen = crate::schur::eigen(&h)
            .map_err(|_| NumericsError::Decomposition("Hamiltonian eigendecomposition"))?;
        let ev = eigen.values.clone();
        let level = Level {
            omegas: axis_omegas(ev.into_iter(), scale, t),
            method: LevelMethod::Hamiltonian,
        };
        return Ok((
            level,
            Some(Decomposed::General {
                blocks: hb,
                h,
                eigen,
            }),
        ));
    }
    let ev = crate::schur::eigenvalues(&h)
        .map_err(|_| NumericsError::Decomposition("Hamiltonian eigenvalue iteration"))?;
    Ok((
        Level {
            omegas: axis_omegas(ev.into_iter(), scale, t),
            method: LevelMethod::Hamiltonian,
        },
        None,
    ))
}

/// The level test on the extended pencil (γ²I − DᵀD nearly singular).
fn pencil_level(sys: &StateSpace, gamma: f64, t: &AxisTest) -> Result<Level> {
    let (m_mat, e_mat) = pencil(sys, gamma);
    let ge = m_mat
        .generalized_eigen(&e_mat)
        .map_err(|_| NumericsError::Decomposition("QZ iteration of the extended pencil"))?;
    let (sa, sb) = (ge.S_a(), ge.S_b());
    let scale = fro(&m_mat);
    let mut finite = Vec::new();
    for k in 0..sa.dim() {
        let (al, be) = (sa[k], sb[k]);
        if be.norm() > 1e-10 * al.norm().max(f64::MIN_POSITIVE) {
            finite.push(al / be);
        }
    }
    Ok(Level {
        omegas: axis_omegas(finite.into_iter(), scale, t),
        method: LevelMethod::Pencil,
    })
}

/// The extended pencil $(M, E)$ at level $\gamma$.
pub fn pencil(sys: &StateSpace, gamma: f64) -> (Mat<f64>, Mat<f64>) {
    let (a, b, c, d) = (sys.a(), sys.b(), sys.c(), sys.d());
    let (n, m, p) = (sys.nstates(), sys.ninputs(), sys.noutputs());
    let size = 2 * n + m + p;
    let (o1, o2, o3) = (n, 2 * n, 2 * n + m);
    let mm = crate::dense::from_fn(size, size, |i, j| {
        if i < o1 {
            if j < o1 {
                a[(i, j)]
            } else if (o2..o3).contains(&j) {
                b[(i, j - o2)]
            } else {
                0.0
            }
        } else if i < o2 {
            let r = i - o1;
            if (o1..o2).contains(&j) {
                -a[(j - o1, r)]
            } else if j >= o3 {
                -c[(j - o3, r)]
            } else {
                0.0
            }
        } else if i < o3 {
            let r = i - o2;
            if (o1..o2).contains(&j) {
                b[(j - o1, r)]
            } else if (o2..o3).contains(&j) {
                if j - o2 == r {
                    -gamma
                } else {
                    0.0
                }
            } else if j >= o3 {
                d[(j - o3, r)]
            } else {
                0.0
            }
        } else {
            let r = i - o3;
            if j < o1 {
                c[(r, j)]
            } else if (o2..o3).contains(&j) {
                d[(r, j - o2)]
            } else if j >= o3 {
                if j - o3 == r {
                    -gamma
                } else {
                    0.0
                }
            } else {
                0.0
            }
        }
    });
    let e = crate::dense::from_fn(size, size, |i, j| if i == j && i < o2 { 1.0 } else { 0.0 });
    (mm, e)
}
