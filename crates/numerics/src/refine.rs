//! Refinement of a cluster of Hamiltonian eigenvalues on $H$ itself, for the clusters the
//! square-reduced method ([`crate::square_reduced`]) cannot decide: subspace iteration with
//! $(H - \sigma I)^{-1}$ and Rayleigh–Ritz.
//!
//! $H - \sigma I = \operatorname{diag}(F - \sigma I, -F^\top - \sigma I) + UV^\top$ with
//! $U = \operatorname{diag}(G_l, -Q_l)$, $V^\top = [0, G_r; Q_r, 0]$ (rank $m+p$), so each solve
//! is two $n\times n$ LU factorisations and the Woodbury identity — a quarter of the work and
//! memory of a $2n\times 2n$ factorisation, the two on two threads from [`PARALLEL_MIN`]
//! states. At $\omega_c = 0$ the shift is real and the whole
//! iteration runs in real arithmetic (a real LU costs a quarter of a complex one).

use crate::dense::Lu;
use crate::hamiltonian::HamiltonianBlocks;
use crate::parallel::PARALLEL_MIN;
use faer::traits::ComplexField;
use faer::{c64, Mat, MatRef};
use std::ops::{Add, AddAssign, Mul, MulAssign, Neg, Sub, SubAssign};

/// Most subspace-iteration sweeps of a refinement (each a solve with the factored
/// $H - \sigma I$: $O(n^2 k)$).
pub const REFINE_SWEEPS: usize = 30;

/// Largest accepted residual $\lVert HB - BR\rVert_F/\lVert H\rVert_F$ of a refinement: a
/// backward error of $10^{-10}$, as large as a general solver's on a hard cluster.
pub const REFINE_RESIDUAL: f64 = 1e-10;

/// A cluster of $H$'s eigenvalues near $+j\omega_c$, refined on $H$ itself: the Ritz pairs on
/// the $k$-dimensional subspace that inverse iteration with $H - \sigma I$ converges to. Their
/// error is that of a $2n\times 2n$ solver, $\varepsilon\lVert H\rVert$ times their
/// conditioning, without the square-root loss of the square-reduced eigenvalues.
pub struct Refined {
    /// The $k$ Ritz values near $+j\omega_c$ (their conjugates are eigenvalues too).
    pub values: Vec<c64>,
    /// Their eigenvectors in $\mathbb C^{2n}$ (columns).
    pub vectors: Mat<c64>,
    /// $\lVert HB - BR\rVert_F$ of the orthonormal basis $B$ and $R = B^* H B$.
    pub residual: f64,
}

/// The two scalar fields of the iteration: `f64` at $\omega_c = 0$, `c64` otherwise.
trait Field:
    ComplexField
    + Send
    + Sync
    + Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
{
    /// `re + j·im` (the imaginary part is dropped in `f64`, where it is always zero).
    fn of(re: f64, im: f64) -> Self;
    fn to_c64(self) -> c64;
    fn abs2(self) -> f64;
    fn conjugate(self) -> Self;
    /// The Ritz values and vectors of the small projected matrix `r` ($k\times k$).
    fn ritz(r: &Mat<Self>) -> Option<(Vec<c64>, Mat<c64>)>;
    /// $Mv$ for a real $M$ (no copy of $M$ in the field: a complex $v$ by its real and
    /// imaginary parts).
    fn real_times(m: MatRef<'_, f64>, v: MatRef<'_, Self>) -> Mat<Self>;
}

impl Field for f64 {
    fn of(re: f64, _: f64) -> Self {
        re
    }
    fn to_c64(self) -> c64 {
        c64::new(self, 0.0)
    }
    fn abs2(self) -> f64 {
        self * self
    }
    fn conjugate(self) -> Self {
        self
    }
    fn ritz(r: &Mat<f64>) -> Option<(Vec<c64>, Mat<c64>)> {
        let e = crate::schur::eigen(r).ok()?;
        Some((e.values, e.vectors))
    }
    fn real_times(m: MatRef<'_, f64>, v: MatRef<'_, f64>) -> Mat<f64> {
        m * v
    }
}

impl Field for c64 {
    fn of(re: f64, im: f64) -> Self {
        c64::new(re, im)
    }
    fn to_c64(self) -> c64 {
        self
    }
    fn abs2(self) -> f64 {
        self.norm_sqr()
    }
    fn conjugate(self) -> Self {
        self.conj()
    }
    fn ritz(r: &Mat<c64>) -> Option<(Vec<c64>, Mat<c64>)> {
        let e = r.eigen().ok()?;
        let values = e.S().column_vector().iter().copied().collect();
        Some((values, crate::dense::copy_of(e.U())))
    }
    fn real_times(m: MatRef<'_, f64>, v: MatRef<'_, c64>) -> Mat<c64> {
        let (rows, cols) = (v.nrows(), v.ncols());
        let re = crate::dense::from_fn(rows, cols, |i, j| v[(i, j)].re);
        let im = crate::dense::from_fn(rows, cols, |i, j| v[(i, j)].im);
        let (a, b) = (m * &re, m * &im);
        crate::dense::from_fn(m.nrows(), cols, |i, j| c64::new(a[(i, j)], b[(i, j)]))
    }
}

fn lift<T: Field>(m: &Mat<f64>) -> Mat<T> {
    crate::dense::from_fn(m.nrows(), m.ncols(), |i, j| T::of(m[(i, j)], 0.0))
}

/// Orthonormalises the columns of `m` in place (Gram–Schmidt, twice); `None` if they are
/// numerically dependent (a column keeps less than 1e-8 of its norm).
fn orthonormalise<T: Field>(m: &mut Mat<T>) -> Option<()> {
    let (rows, cols) = (m.nrows(), m.ncols());
    for j in 0..cols {
        let before: f64 = (0..rows).map(|i| m[(i, j)].abs2()).sum::<f64>().sqrt();
        for _ in 0..2 {
            for l in 0..j {
                let mut d = T::of(0.0, 0.0);
                for i in 0..rows {
                    d += m[(i, l)].conjugate() * m[(i, j)];
                }
                for i in 0..rows {
                    let x = m[(i, l)];
                    m[(i, j)] -= d * x;
                }
            }
        }
        let after: f64 = (0..rows).map(|i| m[(i, j)].abs2()).sum::<f64>().sqrt();
        if !(after > 1e-8 * before) {
            return None;
        }
        for i in 0..rows {
            m[(i, j)] *= T::of(1.0 / after, 0.0);
        }
    }
    Some(())
}

/// Stacks $[t; b]$.
fn stack<T: Field>(t: &Mat<T>, b: &Mat<T>) -> Mat<T> {
    let n = t.nrows();
    crate::dense::from_fn(n + b.nrows(), t.ncols(), |i, j| {
        if i < n {
            t[(i, j)]
        } else {
            b[(i - n, j)]
        }
    })
}

/// $H v$ for $v = [v_1; v_2]$ (columns of `v`), from $F$ and the low-rank factors of $G$
/// and $Q$ ($O(n^2)$ per column for $F$ and $F^\top$, $O(n(m+p))$ for the rest).
fn apply_h<T: Field>(hb: &HamiltonianBlocks, v: &Mat<T>) -> Mat<T> {
    let n = hb.f.nrows();
    let (v1, v2) = (v.subrows(0, n), v.subrows(n, n));
    let times = |m: &Mat<f64>, x: MatRef<'_, T>| T::real_times(m.as_ref(), x);
    let (gl, gr) = &hb.g_factors;
    let (ql, qr) = &hb.q_factors;
    let top = times(&hb.f, v1) + times(gl, times(gr, v2).as_ref());
    let bot = -times(ql, times(qr, v1).as_ref()) - T::real_times(hb.f.transpose(), v2);
    stack(&top, &bot)
}

/// $(H - \sigma I)^{-1}$ by the Woodbury identity (module docs).
struct ShiftedSolve<T: Field> {
    top: Lu<T>,
    bot: Lu<T>,
    /// $D_\sigma^{-1}U$: its two nonzero blocks.
    zt: Mat<T>,
    zb: Mat<T>,
    cap: Lu<T>,
    gr: Mat<T>,
    qr: Mat<T>,
}

impl<T: Field> ShiftedSolve<T> {
    fn new(hb: &HamiltonianBlocks, sigma: T) -> Option<Self> {
        let n = hb.f.nrows();
        let (gl, gr) = (lift::<T>(&hb.g_factors.0), lift::<T>(&hb.g_factors.1));
        let (ql, qr) = (lift::<T>(&hb.q_factors.0), lift::<T>(&hb.q_factors.1));
        let (m, p) = (gl.ncols(), ql.ncols());
        let zero = T::of(0.0, 0.0);
        let diag = |i: usize, j: usize| if i == j { sigma } else { zero };
        let par = faer::get_global_parallelism();
        let top = || {
            let m = crate::dense::from_fn(n, n, |i, j| T::of(hb.f[(i, j)], 0.0) - diag(i, j));
            Lu::new(m, par)
        };
        let bot = || {
            let m = crate::dense::from_fn(n, n, |i, j| T::of(-hb.f[(j, i)], 0.0) - diag(i, j));
            Lu::new(m, par)
        };
        // The two factorisations are independent: one per core on large problems (each is
        // factored in its own storage, so side by side they hold no more than the two
        // factors kept).
        let (top, bot) = if n >= PARALLEL_MIN {
            rayon::join(top, bot)
        } else {
            (top(), bot())
        };
        let zt = top.solve(gl.as_ref(), par);
        let zb = bot.solve((-&ql).as_ref(), par);
        // I + VᵀZ = [I, G_r Z_b; Q_r Z_t, I].
        let (gz, qz) = (&gr * &zb, &qr * &zt);
        let cap = crate::dense::from_fn(m + p, m + p, |i, j| match (i < m, j < m) {
            (true, false) => gz[(i, j - m)],
            (false, true) => qz[(i - m, j)],
            _ => T::of(if i == j { 1.0 } else { 0.0 }, 0.0),
        });
        let cap = Lu::new(cap, par);
        let ok = zt.as_ref().is_all_finite() && zb.as_ref().is_all_finite();
        ok.then_some(Self {
            top,
            bot,
            zt,
            zb,
            cap,
            gr,
            qr,
        })
    }

    /// $(H - \sigma I)^{-1} B$.
    fn solve(&self, b: &Mat<T>) -> Mat<T> {
        let n = self.zt.nrows();
        let m = self.zt.ncols();
        let par = faer::get_global_parallelism();
        let yt = || self.top.solve(b.subrows(0, n), par);
        let yb = || self.bot.solve(b.subrows(n, n), par);
        let (yt, yb) = if n >= PARALLEL_MIN {
            rayon::join(yt, yb)
        } else {
            (yt(), yb())
        };
        // Vᵀy = [G_r y_b; Q_r y_t]; x = y − Z (I + VᵀZ)⁻¹ Vᵀy.
        let vy = stack(&(&self.gr * &yb), &(&self.qr * &yt));
        let w = self.cap.solve(vy.as_ref(), par);
        let xt = &yt - &self.zt * w.subrows(0, m);
        let xb = &yb - &self.zb * w.subrows(m, w.nrows() - m);
        stack(&xt, &xb)
    }
}

/// Refines the `k` eigenvalues of $H$ near $+j\omega_c$ (a cluster of `k` eigenvalues of $W$
/// near $-\omega_c^2$ whose imaginary-axis status the square-reduced accuracy cannot decide):
/// subspace iteration with $(H - \sigma I)^{-1}$ ([`ShiftedSolve`]), $\sigma = j\omega_c + d$, the
/// offset $d$ between the cluster's `spread` and the `gap` to the rest of the spectrum (a shift
/// inside a near-Jordan pair would magnify one direction until the other is lost to rounding),
/// at most [`REFINE_SWEEPS`] sweeps until the subspace is invariant to
/// $10^2\varepsilon\lVert H\rVert_F$ — the axis test's own floor, so a Ritz value's distance
/// from the axis is not left at the size of the band that judges it — (or stops improving
/// below [`REFINE_RESIDUAL`]), then
/// Rayleigh–Ritz. `None` when it does not converge; the caller then uses the general solver.
pub fn refine_cluster(
    hb: &HamiltonianBlocks,
    norm_h: f64,
    omega_c: f64,
    spread: f64,
    gap: f64,
    k: usize,
) -> Option<Refined> {
    let n = hb.f.nrows();
    if k == 0 || k > 2 * n {
        return None;
    }
    // Between the cluster and the rest of the spectrum (geometric mean of ten spreads and
    // the gap): far enough from a near-Jordan pair, near enough to converge fast. A cluster
    // not separated from the rest by forty spreads is left to the general solver.
    if !(40.0 * spread < gap) {
        return None;
    }
    let d = (10.0 * spread * gap)
        .sqrt()
        .max(10.0 * spread)
        .max(1e-8 * omega_c)
        .max(1e3 * f64::EPSILON * norm_h)
        .min(0.25 * gap);
    if omega_c == 0.0 {
        iterate::<f64>(hb, norm_h, omega_c, d, gap, k)
    } else {
        iterate::<c64>(hb, norm_h, omega_c, d, gap, k)
    }
}

/// The subspace iteration of [`refine_cluster`] in the field `T`.
fn iterate<T: Field>(
    hb: &HamiltonianBlocks,
    norm_h: f64,
    omega_c: f64,
    d: f64,
    gap: f64,
    k: usize,
) -> Option<Refined> {
    let n = hb.f.nrows();
    let solver = ShiftedSolve::new(hb, T::of(d, omega_c))?;
    let mut seed = 0x9e37_79b9_7f4a_7c15u64 ^ (n as u64);
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let mut b = crate::dense::from_fn(2 * n, k, |_, _| {
        let re = rnd();
        T::of(re, rnd())
    });
    orthonormalise(&mut b)?;
    let mut last = f64::INFINITY;
    for _ in 0..REFINE_SWEEPS {
        b = solver.solve(&b);
        if !b.as_ref().is_all_finite() || orthonormalise(&mut b).is_none() {
            if std::env::var_os("SEI_HINF_DEBUG").is_some() {
                eprintln!("refine: the basis collapsed (shift offset {d:e})");
            }
            return None;
        }
        let hbm = apply_h(hb, &b);
        let r = b.adjoint() * &hbm;
        let res = &hbm - &b * &r;
        let residual = (0..k)
            .map(|j| (0..2 * n).map(|i| res[(i, j)].abs2()).sum::<f64>())
            .sum::<f64>()
            .sqrt();
        // Converged at the rounding floor, or stagnated below the acceptance bound.
        if std::env::var_os("SEI_HINF_DEBUG").is_some() {
            eprintln!(
                "refine: residual {:e} (offset {d:e}, gap {gap:e})",
                residual / norm_h
            );
        }
        let done = residual <= 1e2 * f64::EPSILON * norm_h
            || (residual > 0.9 * last && residual <= REFINE_RESIDUAL * norm_h);
        last = residual;
        if done {
            let (values, u) = T::ritz(&r)?;
            // The subspace must be the cluster's: every Ritz value nearer jω_c than the rest
            // of the spectrum.
            let centre = c64::new(0.0, omega_c);
            if values.iter().any(|z| !((z - centre).norm() < 0.5 * gap)) {
                return None;
            }
            let bc = crate::dense::from_fn(2 * n, k, |i, j| b[(i, j)].to_c64());
            let vectors = &bc * &u;
            return Some(Refined {
                values,
                vectors,
                residual,
            });
        }
    }
    None
}
