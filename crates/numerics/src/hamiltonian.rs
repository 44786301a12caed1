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

use crate::eig::fro;
use crate::error::{NumericsError, Result};
use crate::ss::StateSpace;
use faer::linalg::solvers::Solve;
use faer::{c64, Mat};

/// How the level test was evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LevelMethod {
    /// Eigenvalues of the 2n×2n Hamiltonian matrix.
    Hamiltonian,
    /// Generalised eigenvalues of the (2n+m+p) extended pencil.
    Pencil,
}

/// `R` is considered ill-conditioned when λ_min(R)/γ² falls below this.
pub const PENCIL_THRESHOLD: f64 = 1e-8;

/// The Hamiltonian blocks $(F, G_h, Q_h)$ with $H = [F, G_h; -Q_h, -F^\top]$.
pub struct HamiltonianBlocks {
    pub f: Mat<f64>,
    pub g: Mat<f64>,
    pub q: Mat<f64>,
}

/// Builds the blocks of $H(\gamma)$. Requires $\gamma > \sigma_{\max}(D)$.
pub fn blocks(sys: &StateSpace, gamma: f64) -> HamiltonianBlocks {
    let (a, b, c, d) = (sys.a(), sys.b(), sys.c(), sys.d());
    let m = sys.ninputs();
    let p = sys.noutputs();
    if sys.is_strictly_proper() {
        let g = faer::Scale(1.0 / gamma) * (b * b.transpose());
        let q = faer::Scale(1.0 / gamma) * (c.transpose() * c);
        return HamiltonianBlocks {
            f: crate::dense::copy(a),
            g,
            q,
        };
    }
    let r = crate::dense::from_fn(m, m, |i, j| if i == j { gamma * gamma } else { 0.0 })
        - d.transpose() * d;
    let lu = r.partial_piv_lu();
    let rinv_dtc = lu.solve(d.transpose() * c); // m×n
    let rinv_bt = lu.solve(b.transpose()); // m×n
    let f = a + b * &rinv_dtc;
    let g = faer::Scale(gamma) * (b * &rinv_bt);
    let rinv_dt = lu.solve(d.transpose()); // m×p
    let w = crate::dense::from_fn(p, p, |i, j| if i == j { 1.0 } else { 0.0 }) + d * &rinv_dt;
    let q = faer::Scale(1.0 / gamma) * (c.transpose() * &w * c);
    HamiltonianBlocks { f, g, q }
}

/// Assembles $H = [F, G; -Q, -F^\top]$.
pub fn assemble(hb: &HamiltonianBlocks) -> Mat<f64> {
    let n = hb.f.nrows();
    crate::dense::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
        (true, true) => hb.f[(i, j)],
        (true, false) => hb.g[(i, j - n)],
        (false, true) => -hb.q[(i - n, j)],
        (false, false) => -hb.f[(j - n, i - n)],
    })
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
    level_test_keep(sys, gamma, sigma_d, t, false).map(|(l, _)| l)
}

/// The Hamiltonian, its blocks and its eigendecomposition, kept from a level test so the
/// upper-bound confirmation at the same level does not decompose it again.
pub struct Decomposed {
    pub blocks: HamiltonianBlocks,
    pub h: Mat<f64>,
    pub eigen: faer::linalg::solvers::Eigen<f64>,
}

/// [`level_test`], optionally computing eigenvectors too (`keep`) and returning them.
/// Nothing is kept in the pencil regime.
pub fn level_test_keep(
    sys: &StateSpace,
    gamma: f64,
    sigma_d: f64,
    t: &AxisTest,
    keep: bool,
) -> Result<(Level, Option<Decomposed>)> {
    if !(gamma > sigma_d) {
        return Err(NumericsError::Hinf(format!(
            "level {gamma} is not above sigma_max(D) = {sigma_d}"
        )));
    }
    let ill = gamma * gamma - sigma_d * sigma_d < PENCIL_THRESHOLD * gamma * gamma;
    if !ill {
        let hb = blocks(sys, gamma);
        let h = assemble(&hb);
        let scale = fro(&h);
        if keep {
            let eigen = h
                .eigen()
                .map_err(|_| NumericsError::Decomposition("Hamiltonian eigendecomposition"))?;
            let ev: Vec<c64> = eigen.S().column_vector().iter().copied().collect();
            let level = Level {
                omegas: axis_omegas(ev.into_iter(), scale, t),
                method: LevelMethod::Hamiltonian,
            };
            return Ok((
                level,
                Some(Decomposed {
                    blocks: hb,
                    h,
                    eigen,
                }),
            ));
        }
        let ev = h
            .eigenvalues()
            .map_err(|_| NumericsError::Decomposition("Hamiltonian eigenvalue iteration"))?;
        Ok((
            Level {
                omegas: axis_omegas(ev.into_iter(), scale, t),
                method: LevelMethod::Hamiltonian,
            },
            None,
        ))
    } else {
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
        Ok((
            Level {
                omegas: axis_omegas(finite.into_iter(), scale, t),
                method: LevelMethod::Pencil,
            },
            None,
        ))
    }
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
