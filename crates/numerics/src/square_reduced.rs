//! Van Loan's square-reduced method for the eigenvalues of a Hamiltonian matrix
//! (Van Loan 1984, "A symplectic method for approximating all the eigenvalues of a
//! Hamiltonian matrix"), on $n\times n$ blocks.
//!
//! For $H = \begin{bmatrix} F & G\\ -Q & -F^\top\end{bmatrix}$ ($G$, $Q$ symmetric) the
//! square is skew-Hamiltonian,
//!
//! $$N = H^2 = \begin{bmatrix} W_0 & X_0\\ Y_0 & W_0^\top\end{bmatrix},\quad
//!   W_0 = F^2 - GQ,\; X_0 = FG - (FG)^\top,\; Y_0 = (QF)^\top - QF,$$
//!
//! with $X_0$, $Y_0$ skew-symmetric. A symplectic orthogonal
//! $\mathcal Q = \begin{bmatrix} Q_1 & Q_2\\ -Q_2 & Q_1\end{bmatrix}$ (in Van Loan's
//! algorithm a product of Householder reflectors $\operatorname{diag}(P, P)$ and Givens
//! rotations in the planes $(k, n+k)$; here one complex reflector per column, below) brings
//! $N$ to the Paige–Van Loan form
//!
//! $$\mathcal Q^\top N \mathcal Q = \begin{bmatrix} W & X\\ 0 & W^\top\end{bmatrix},
//!   \quad W \text{ upper Hessenberg},$$
//!
//! so the $2n$ eigenvalues of $H$ are $\pm\sqrt{\mu}$ for the $n$ eigenvalues $\mu$ of $W$.
//! The work is an $n\times n$ eigenproblem instead of a $2n\times 2n$ one, and the
//! $\pm\lambda$ pairing is exact by construction. The price: $\mu$ carries an error of order
//! $\varepsilon\lVert N\rVert$, so $\lambda = \sqrt\mu$ is accurate only to about
//! $\varepsilon\lVert H\rVert^2/|\lambda|$ — eigenvalues much smaller than $\lVert H\rVert$
//! lose digits. The level test ([`crate::hamiltonian`]) accounts for that loss and hands
//! the cases it makes ambiguous to the general solver.
//!
//! The first $n$ columns $S = [Q_1; -Q_2]$ of $\mathcal Q$ span an $N$-invariant subspace,
//! $NS = SW$. For an eigenpair $Wb = \mu b$ and $\lambda = \pm\sqrt\mu$,
//! $H(\lambda S b + HSb) = \lambda(\lambda Sb + HSb)$: the stable invariant subspace of $H$
//! (for the Riccati confirmation, [`crate::riccati`]) follows from the eigenvectors of $W$.
//!
//! ## The reduction in complex arithmetic
//!
//! With $z = x + iy$ for $r = [x; y]$, an orthogonal symplectic $\mathcal Q$ acts as the
//! unitary $U = Q_1 - iQ_2$ ($z \mapsto Uz$), and $N$ as
//! $z \mapsto Az + B\bar z$ with
//!
//! $$A = \tfrac12(W_0 + W_0^\top) + \tfrac i2(Y_0 - X_0)\ \text{(Hermitian)},\qquad
//!   B = \tfrac12(W_0 - W_0^\top) + \tfrac i2(Y_0 + X_0)\ \text{(complex skew-symmetric)},$$
//!
//! so $\mathcal Q^\top N\mathcal Q$ is $(U^*AU,\ U^*B\bar U)$, and column $j$ of $N$ is
//! $(A+B)e_j = W_0e_j + iY_0e_j$. One complex Householder reflector $P = I - \tau vv^*$ on
//! indices $j+1..n$ with $P^*(A+B)e_j = \beta e_{j+1}$, $\beta$ real, does what the real
//! algorithm's two reflectors and rotation do (Van Loan's step), at one rank-2 update of
//! each of $A$ and $B$ ($P^*AP = A - wv^* - vw^*$, $P^*B\bar P = B - qv^\top + vq^\top$).
//! Since the step acts on indices $> j$ only, the reduction keeps just the trailing blocks
//! $A_{j:n,j:n}$, $B_{j:n,j:n}$; $U$ is accumulated afterwards from the stored reflectors
//! in blocks (compact WY, $I - VTV^*$, LAPACK `zlarft`), and $W = S^\top N_0 S$ from
//! $S = [Q_1; -Q_2]$ by four $n\times n$ matrix products ($X_0$, $Y_0$ enter through their
//! low-rank factors, `Skew`), entries below the subdiagonal set to zero.
//!
//! Each step reads the trailing blocks for its product $Av$, $B\bar v$. Unblocked, it also
//! writes them (the rank-2 updates, fused with the next product); from [`BLOCKED_MIN`]
//! states, where they outgrow the cache and the steps are bound by memory traffic, panels
//! of [`PANEL`] steps correct their columns and products for the panel's pending updates
//! through thin matrices and apply them at the panel's end by matrix products
//! ([`Steps`]).

use crate::dense::Square;
use crate::hamiltonian::HamiltonianBlocks;
use crate::parallel::PARALLEL_MIN;
use crate::scalar::{cdiv, norm2};
use faer::linalg::matmul::matmul;
use faer::{c64, Accum, Mat, Par};

/// The square-reduced form of $H$.
pub struct SquareReduced {
    /// $W$, upper Hessenberg: its eigenvalues are the squares of $H$'s, one per $\pm$ pair.
    pub w: Mat<f64>,
    /// $\lVert N\rVert_F = \lVert H^2\rVert_F$: the scale of the error in $W$'s eigenvalues.
    pub norm_n: f64,
    /// The largest entry of $S^\top N_0 S$ below $W$'s subdiagonal (set to zero in `w`),
    /// relative to `norm_n`: rounding level ($\sim n\varepsilon$) for a sound reduction.
    pub below: f64,
    /// $(Q_1, Q_2)$ of $\mathcal Q$, when asked for (always computed: $W$ is formed from it).
    pub q: Option<(Mat<f64>, Mat<f64>)>,
}

/// Reflectors per block of the accumulation of $U$.
const BLOCK: usize = 32;

/// A complex Householder reflector $P = I - \tau vv^*$ on indices `r0..n`, $v_0 = 1$, with
/// $v$ in split real and imaginary parts.
struct Reflector {
    r0: usize,
    vr: Vec<f64>,
    vi: Vec<f64>,
    tau: c64,
}

impl Reflector {
    /// LAPACK `zlarfg`: $P^* c = \beta e_1$ with $\beta$ real, for $c$ = `cr` + i`ci` placed at
    /// index `r0`; `None` if $c$ already has that form.
    fn new(r0: usize, cr: &[f64], ci: &[f64]) -> Option<Self> {
        let (ar, ai) = (cr[0], ci[0]);
        let xnorm = norm2(&[norm2(&cr[1..]), norm2(&ci[1..])]);
        if xnorm == 0.0 && ai == 0.0 {
            return None;
        }
        let norm = norm2(&[ar, ai, xnorm]);
        let beta = if ar >= 0.0 { -norm } else { norm };
        let tau = c64::new((beta - ar) / beta, -ai / beta);
        let scale = cdiv(c64::new(1.0, 0.0), c64::new(ar - beta, ai));
        let mut vr = Vec::with_capacity(cr.len());
        let mut vi = Vec::with_capacity(cr.len());
        vr.push(1.0);
        vi.push(0.0);
        for (&xr, &xi) in cr[1..].iter().zip(&ci[1..]) {
            vr.push(xr * scale.re - xi * scale.im);
            vi.push(xr * scale.im + xi * scale.re);
        }
        Some(Self { r0, vr, vi, tau })
    }
}

/// A skew-symmetric matrix of low rank by its factors: $X = LR^\top - RL^\top$ ($L$, $R$ of
/// $n\times k$). $X_0$ and $Y_0$ have this form with $k = m$ and $k = p$, so neither is
/// stored ($2\times 32$ MB at 2000 states) nor multiplied as a dense matrix.
struct Skew {
    l: Mat<f64>,
    r: Mat<f64>,
}

impl Skew {
    /// $X_{ij}$.
    fn at(&self, i: usize, j: usize) -> f64 {
        (0..self.l.ncols())
            .map(|k| self.l[(i, k)] * self.r[(j, k)] - self.r[(i, k)] * self.l[(j, k)])
            .sum()
    }

    /// $\lVert X\rVert_F$, entry by entry ($O(n^2k)$; no cancellation of a Gram formula).
    fn fro(&self) -> f64 {
        let n = self.l.nrows();
        let mut s = 0.0;
        for j in 0..n {
            for i in 0..j {
                s += 2.0 * self.at(i, j).powi(2);
            }
        }
        s.sqrt()
    }

    /// $\text{acc} \mathrel{+}= \alpha XM = \alpha\big(L(R^\top M) - R(L^\top M)\big)$.
    fn times_into(&self, acc: &mut Mat<f64>, m: &Mat<f64>, alpha: f64, par: Par) {
        let (k, n) = (self.l.ncols(), m.ncols());
        let mut t = crate::dense::zeros::<f64>(k, n);
        matmul(&mut t, Accum::Replace, self.r.transpose(), m, 1.0, par);
        matmul(&mut *acc, Accum::Add, &self.l, &t, alpha, par);
        matmul(&mut t, Accum::Replace, self.l.transpose(), m, 1.0, par);
        matmul(&mut *acc, Accum::Add, &self.r, &t, -alpha, par);
    }
}

/// $N = H^2$ in blocks $(W_0, X_0, Y_0)$: one $n\times n$ product ($F^2$), the rest through
/// the low-rank factors of $G$ and $Q$ ($GQ = G_l(G_rQ_l)Q_r$;
/// $X_0 = (FG_l)G_r - G_r^\top(FG_l)^\top$ and $Y_0 = (Q_rF)^\top Q_l^\top - Q_l(Q_rF)$ as
/// [`Skew`] factors).
fn square(hb: &HamiltonianBlocks, par: Par) -> (Mat<f64>, Skew, Skew) {
    let f: &Mat<f64> = &hb.f;
    let (gl, gr) = &hb.g_factors;
    let (ql, qr) = &hb.q_factors;
    let n = f.nrows();
    let mut w0 = crate::dense::zeros::<f64>(n, n);
    matmul(&mut w0, Accum::Replace, f, f, 1.0, par);
    // (The thin products at `par` too: the rounding must not follow faer's global setting.)
    let mut gq = crate::dense::zeros::<f64>(gr.nrows(), ql.ncols());
    matmul(&mut gq, Accum::Replace, gr, ql, 1.0, par);
    let mut glgq = crate::dense::zeros::<f64>(n, ql.ncols());
    matmul(&mut glgq, Accum::Replace, gl, &gq, 1.0, par);
    matmul(&mut w0, Accum::Add, &glgq, qr, -1.0, par);
    let mut fgl = crate::dense::zeros::<f64>(n, gl.ncols());
    matmul(&mut fgl, Accum::Replace, f, gl, 1.0, par);
    let x0 = Skew {
        l: fgl,
        r: crate::dense::copy_of(gr.transpose()),
    };
    let mut qrf_t = crate::dense::zeros::<f64>(n, qr.nrows());
    matmul(
        &mut qrf_t,
        Accum::Replace,
        f.transpose(),
        qr.transpose(),
        1.0,
        par,
    );
    let y0 = Skew {
        l: qrf_t,
        r: crate::dense::copy(ql),
    };
    (w0, x0, y0)
}

/// The Paige–Van Loan reduction of $N = H(\gamma)^2$; `accumulate` returns $(Q_1, Q_2)$ too.
///
/// Step $j$: the reflector of column $j$ of $A + B$ on indices $j+1..n$ (module docs), so
/// that $W$'s column $j$ is zero below $j+1$ and $Y$'s column $j$ zero — later steps act on
/// indices $> j+1$ and cannot refill it.
pub fn square_reduce(hb: &HamiltonianBlocks, accumulate: bool) -> SquareReduced {
    square_reduce_with(hb, accumulate, Steps::for_order(hb.f.nrows()))
}

/// How the reduction's steps are organised; both give the same reflectors to rounding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Steps {
    /// Each step updates the stored blocks by its reflector, fused with the next step's
    /// product: one pass over them per step, reading and writing.
    Unblocked,
    /// Panels of [`PANEL`] steps that only read the stored blocks, whose updates are applied
    /// by matrix products at each panel's end (LAPACK `zlatrd`'s scheme): half the memory
    /// traffic, for blocks larger than the cache.
    Blocked,
}

/// Order from which [`Steps::Blocked`] is used. The certified norm on random models
/// (`scripts/make_big_model.py`, `hinf_bench`, both forms in one build, 2026-12-21): at 400
/// states the blocked form took 5–17 % longer, at 596 as long, at 796 3 % less, and the
/// reduction of a 1996-state model took 4.8–5.1 s against 5.6 s (`hinf_stages`).
pub const BLOCKED_MIN: usize = 600;

impl Steps {
    /// The faster form at order `n` ([`BLOCKED_MIN`]).
    pub fn for_order(n: usize) -> Self {
        if n >= BLOCKED_MIN {
            Self::Blocked
        } else {
            Self::Unblocked
        }
    }
}

/// [`square_reduce`] with the steps organised as `steps`.
pub fn square_reduce_with(hb: &HamiltonianBlocks, accumulate: bool, steps: Steps) -> SquareReduced {
    let n = hb.f.nrows();
    let par = crate::parallel::products(n);
    let (w0, x0, y0) = square(hb, par);
    let norm_n = (2.0 * crate::eig::fro(&w0).powi(2) + x0.fro().powi(2) + y0.fro().powi(2)).sqrt();
    let mut a = Half::new(n, false, |i, j| {
        (
            0.5 * (w0[(i, j)] + w0[(j, i)]),
            0.5 * (y0.at(i, j) - x0.at(i, j)),
        )
    });
    let mut b = Half::new(n, true, |i, j| {
        (
            0.5 * (w0[(i, j)] - w0[(j, i)]),
            0.5 * (y0.at(i, j) + x0.at(i, j)),
        )
    });
    // On a pool thread (inline when called from `hinf_norm`, which already is on one), so
    // each step's join forks to the one other worker instead of parking this thread while
    // two workers spin.
    let reflectors = crate::parallel::on_pool(n, || match steps {
        Steps::Blocked => reduce(&mut a, &mut b),
        Steps::Unblocked => reduce_unblocked(&mut a, &mut b),
    });
    drop((a, b));
    let u = unitary(n, &reflectors, par);
    drop(reflectors);
    let q1 = crate::dense::from_fn(n, n, |i, j| u[(i, j)].re);
    let q2 = crate::dense::from_fn(n, n, |i, j| -u[(i, j)].im);
    drop(u);
    let (w, below) = hessenberg((w0, x0, y0), &q1, &q2, par);
    SquareReduced {
        w,
        norm_n,
        below: below / norm_n.max(f64::MIN_POSITIVE),
        q: accumulate.then_some((q1, q2)),
    }
}

/// $W = S^\top N_0 S = Q_1^\top(W_0Q_1 - X_0Q_2) - Q_2^\top(Y_0Q_1 - W_0^\top Q_2)$, with exact
/// zeros below the subdiagonal (where it holds rounding residue of order $\varepsilon\lVert N\rVert$);
/// four $n\times n$ products ($X_0Q_2$ and $Y_0Q_1$ through their factors) and one
/// $n\times n$ temporary, $W_0$ dropped once used. Also returns the largest $|W_{ij}|$ set to
/// zero.
fn hessenberg(
    (w0, x0, y0): (Mat<f64>, Skew, Skew),
    q1: &Mat<f64>,
    q2: &Mat<f64>,
    par: Par,
) -> (Mat<f64>, f64) {
    let n = w0.nrows();
    let mut t = crate::dense::zeros::<f64>(n, n);
    matmul(&mut t, Accum::Replace, &w0, q1, 1.0, par);
    x0.times_into(&mut t, q2, -1.0, par);
    let mut w = crate::dense::zeros::<f64>(n, n);
    matmul(&mut w, Accum::Replace, q1.transpose(), &t, 1.0, par);
    t.fill(0.0);
    y0.times_into(&mut t, q1, 1.0, par);
    matmul(&mut t, Accum::Add, w0.transpose(), q2, -1.0, par);
    drop(w0);
    matmul(&mut w, Accum::Add, q2.transpose(), &t, -1.0, par);
    let mut below = 0.0f64;
    for j in 0..n {
        for i in j + 2..n {
            // (NaN kept: `max` would drop it.)
            let x = w[(i, j)].abs();
            if !(x <= below) {
                below = x;
            }
            w[(i, j)] = 0.0;
        }
    }
    (w, below)
}

/// $U = P_0P_1\cdots P_{n-2}$ from the reflectors, accumulated backwards in blocks of
/// [`BLOCK`]: $P_s\cdots P_e = I - VTV^*$ (LAPACK `zlarft`, forward, columnwise), applied to
/// the trailing block of $U$ by three matrix products.
fn unitary(n: usize, reflectors: &[Option<Reflector>], par: Par) -> Mat<c64> {
    let mut u = crate::dense::from_fn(n, n, |i, j| c64::new(if i == j { 1.0 } else { 0.0 }, 0.0));
    let mut end = reflectors.len();
    while end > 0 {
        let start = end.saturating_sub(BLOCK);
        let (k0, b) = (start + 1, end - start);
        let m = n - k0;
        let mut v = crate::dense::zeros::<c64>(m, b);
        let mut t = crate::dense::zeros::<c64>(b, b);
        for (c, p) in reflectors[start..end].iter().enumerate() {
            let Some(p) = p else { continue };
            for (l, (&re, &im)) in p.vr.iter().zip(&p.vi).enumerate() {
                v[(c + l, c)] = c64::new(re, im);
            }
            // T[0..c, c] = −τ T[0..c, 0..c] (V[:, 0..c]ᴴ v_c); v_c is zero above row c.
            let z: Vec<c64> = (0..c)
                .map(|r| (c..m).map(|i| v[(i, r)].conj() * v[(i, c)]).sum())
                .collect();
            for r in 0..c {
                let s: c64 = (r..c).map(|q| t[(r, q)] * z[q]).sum();
                t[(r, c)] = -p.tau * s;
            }
            t[(c, c)] = p.tau;
        }
        let mut sub = u.as_mut().submatrix_mut(k0, k0, m, m);
        let mut w1 = crate::dense::zeros::<c64>(b, m);
        matmul(
            &mut w1,
            Accum::Replace,
            v.adjoint(),
            sub.as_ref(),
            c64::new(1.0, 0.0),
            par,
        );
        let mut w2 = crate::dense::zeros::<c64>(b, m);
        matmul(&mut w2, Accum::Replace, &t, &w1, c64::new(1.0, 0.0), par);
        matmul(&mut sub, Accum::Add, &v, &w2, c64::new(-1.0, 0.0), par);
        end = start;
    }
    u
}

/// Reflectors per panel of the blocked reduction ([`Steps::Blocked`]). At 1996 states 16,
/// 32 and 64 all took 4.8–5.7 s for the reduction in alternated runs (`hinf_stages`,
/// 2026-12-21): within the machine's variation.
pub const PANEL: usize = 32;

/// $n_r\times$ [`PANEL`] complex vectors in split parts, column-major: a panel's reflector
/// vectors $V$ (shared by $A$ and $B$) or one half's update vectors $U$. Row $r$ is the
/// global index `start + r`; column $c$ is zero above row $c$.
struct Thin {
    rows: usize,
    re: Vec<f64>,
    im: Vec<f64>,
}

impl Thin {
    fn new(rows: usize) -> Self {
        Self {
            rows,
            re: vec![0.0; rows * PANEL],
            im: vec![0.0; rows * PANEL],
        }
    }

    /// Column `c` from row `from` on.
    fn col(&self, c: usize, from: usize) -> (&[f64], &[f64]) {
        let r = c * self.rows;
        (
            &self.re[r + from..r + self.rows],
            &self.im[r + from..r + self.rows],
        )
    }

    /// Column `c` := 0 above row `from`, (`re`, `im`) from it on.
    fn set(&mut self, c: usize, from: usize, re: &[f64], im: &[f64]) {
        let r = c * self.rows;
        self.re[r..r + from].fill(0.0);
        self.im[r..r + from].fill(0.0);
        self.re[r + from..r + self.rows].copy_from_slice(re);
        self.im[r + from..r + self.rows].copy_from_slice(im);
    }

    /// Row `r` of the first `count` columns.
    fn row(&self, r: usize, count: usize) -> Vec<c64> {
        (0..count)
            .map(|c| c64::new(self.re[c * self.rows + r], self.im[c * self.rows + r]))
            .collect()
    }

    /// $T^*x$ over the first `count` columns, rows `from..` ($x$ = `xr` + i`xi`).
    fn adjoint_times(&self, count: usize, from: usize, xr: &[f64], xi: &[f64]) -> Vec<c64> {
        (0..count)
            .map(|c| {
                let (tr, ti) = self.col(c, from);
                let (mut re, mut im) = (0.0, 0.0);
                for i in 0..xr.len() {
                    re += tr[i] * xr[i] + ti[i] * xi[i];
                    im += tr[i] * xi[i] - ti[i] * xr[i];
                }
                c64::new(re, im)
            })
            .collect()
    }

    /// $y \mathrel{-}= Tk$ over rows `from..` ($y$ = `yr` + i`yi`, $k$ one coefficient per
    /// column).
    fn subtract(&self, k: &[c64], from: usize, yr: &mut [f64], yi: &mut [f64]) {
        for (c, k) in k.iter().enumerate() {
            let (tr, ti) = self.col(c, from);
            for i in 0..yr.len() {
                yr[i] -= tr[i] * k.re - ti[i] * k.im;
                yi[i] -= tr[i] * k.im + ti[i] * k.re;
            }
        }
    }
}

/// One of the two matrices the reduction transforms, in split parts `re` + i`im`, only on
/// and below the diagonal (the rest follows from the symmetry): the Hermitian $A$
/// ($P^*AP = A - wv^* - vw^*$) or the complex skew-symmetric $B$
/// ($P^*B\bar P = B - qv^\top + vq^\top$), with the update vectors $U$ ($w$ or $q$) of the
/// current panel, not yet applied to the stored matrix.
struct Half {
    re: Square,
    im: Square,
    skew: bool,
    /// The product $Av$ (or $B\bar v$) of the current reflector, then its update vector.
    w: (Vec<f64>, Vec<f64>),
    /// Unblocked: the product of the next reflector, accumulated during the sweep.
    y: (Vec<f64>, Vec<f64>),
    /// Blocked: the update vectors of the current panel.
    u: Thin,
}

impl Half {
    fn new(n: usize, skew: bool, f: impl Fn(usize, usize) -> (f64, f64)) -> Self {
        let (mut re, mut im) = (Square::zeros(n), Square::zeros(n));
        for j in 0..n {
            for i in j..n {
                let (a, b) = f(i, j);
                re.set(i, j, a);
                im.set(i, j, b);
            }
        }
        Self {
            re,
            im,
            skew,
            w: (Vec::new(), Vec::new()),
            y: (Vec::new(), Vec::new()),
            u: Thin::new(0),
        }
    }

    /// The current matrix's column $j$ on global rows `from..` ($j$ the panel's step `c`,
    /// `from` $= j + 1$): the stored column less the panel's pending updates,
    /// $-(Ua + Vb)$ with $a = \bar V_{j,:}$, $b = \bar U_{j,:}$ for $A$ and
    /// $a = V_{j,:}$, $b = -U_{j,:}$ for $B$ (`start` the panel's first global row).
    fn column(&self, v: &Thin, c: usize, start: usize) -> (Vec<f64>, Vec<f64>) {
        let j = start + c - 1;
        let mut yr = self.re.col(j)[j + 1..].to_vec();
        let mut yi = self.im.col(j)[j + 1..].to_vec();
        if c > 0 {
            let (mut a, mut b) = (v.row(c - 1, c), self.u.row(c - 1, c));
            if self.skew {
                b.iter_mut().for_each(|x| *x = -*x);
            } else {
                a.iter_mut().for_each(|x| *x = x.conj());
                b.iter_mut().for_each(|x| *x = x.conj());
            }
            self.u.subtract(&a, c, &mut yr, &mut yi);
            v.subtract(&b, c, &mut yr, &mut yi);
        }
        (yr, yi)
    }

    /// Step `c` of the panel: `w` ← the current matrix times $v$ ($Av$, or $B\bar v$) — the
    /// stored block's product less the pending updates' $Ua + Vb$ with $a = V^*v$,
    /// $b = U^*v$ for $A$ and $a = \overline{V^*v}$, $b = -\overline{U^*v}$ for $B$ — then the
    /// update vector from it, kept as column `c` of $U$.
    fn step(&mut self, p: &Reflector, v: &Thin, c: usize) {
        product(self, p);
        if c > 0 {
            let mut a = v.adjoint_times(c, c, &p.vr, &p.vi);
            let mut b = self.u.adjoint_times(c, c, &p.vr, &p.vi);
            if self.skew {
                a.iter_mut().for_each(|x| *x = x.conj());
                b.iter_mut().for_each(|x| *x = -x.conj());
            }
            let (yr, yi) = (&mut self.w.0, &mut self.w.1);
            self.u.subtract(&a, c, yr, yi);
            v.subtract(&b, c, yr, yi);
        }
        self.coefficients(p);
        self.u.set(c, c, &self.w.0, &self.w.1);
    }

    /// The panel's `count` updates applied to the stored trailing block from global index
    /// `e` on ($U$, $V$ from their row `r` on): re $-= L_{\mathrm{re}}R^\top$,
    /// im $-= L_{\mathrm{im}}R^\top$ with $R = [V_r, V_i, U_r, U_i]$ and, from the two update
    /// formulas in split parts, $L_{\mathrm{re}} = [U_r, U_i, V_r, V_i]$,
    /// $L_{\mathrm{im}} = [U_i, -U_r, V_i, -V_r]$ for $A$, and
    /// $L_{\mathrm{re}} = [U_r, -U_i, -V_r, V_i]$, $L_{\mathrm{im}} = [U_i, U_r, -V_i, -V_r]$
    /// for $B$: two products with a lower triangular result.
    fn apply(&mut self, v: &Thin, count: usize, r: usize, e: usize) {
        use faer::linalg::matmul::triangular::{matmul, BlockStructure};
        let n = self.re.n;
        let m = n - e;
        let u = &self.u;
        // Columns of V_r, V_i, U_r, U_i by number, each with a sign.
        let parts = [&v.re, &v.im, &u.re, &u.im];
        let thin = |order: [(usize, f64); 4]| {
            crate::dense::from_fn(m, 4 * count, |i, k| {
                let (which, sign) = order[k / count];
                sign * parts[which][(k % count) * v.rows + r + i]
            })
        };
        let rhs = thin([(0, 1.0), (1, 1.0), (2, 1.0), (3, 1.0)]);
        let (l_re, l_im) = if self.skew {
            (
                thin([(2, 1.0), (3, -1.0), (0, -1.0), (1, 1.0)]),
                thin([(3, 1.0), (2, 1.0), (1, -1.0), (0, -1.0)]),
            )
        } else {
            (
                thin([(2, 1.0), (3, 1.0), (0, 1.0), (1, 1.0)]),
                thin([(3, 1.0), (2, -1.0), (1, 1.0), (0, -1.0)]),
            )
        };
        for (dst, lhs) in [(&mut self.re, &l_re), (&mut self.im, &l_im)] {
            let block = faer::MatMut::from_column_major_slice_with_stride_mut(
                &mut dst.data[e * n + e..],
                m,
                m,
                n,
            );
            matmul(
                block,
                BlockStructure::TriangularLower,
                Accum::Add,
                lhs,
                BlockStructure::Rectangular,
                rhs.transpose(),
                BlockStructure::Rectangular,
                -1.0,
                Par::Seq,
            );
        }
    }

    /// The rank-2 update of block column `l` (global column `p.r0 + l`) on and below the
    /// diagonal, the only part stored (the upper part follows from the symmetry):
    /// re −= w_r a₀ + w_i a₁ + v_r a₂ + v_i a₃, im −= w_r b₀ + w_i b₁ + v_r b₂ + v_i b₃.
    #[inline(always)]
    fn update(&mut self, p: &Reflector, l: usize) {
        let k = p.r0;
        let (wr, wi) = (&self.w.0, &self.w.1);
        let (vr, vi) = (&p.vr, &p.vi);
        let (xr, xi, zr, zi) = (vr[l], vi[l], wr[l], wi[l]);
        let (a, b) = if self.skew {
            ([xr, -xi, -zr, zi], [xi, xr, -zi, -zr])
        } else {
            ([xr, xi, zr, zi], [-xi, xr, -zi, zr])
        };
        let m = vr.len();
        let (wr, wi, vr, vi) = (&wr[l..m], &wi[l..m], &vr[l..m], &vi[l..m]);
        let re = &mut self.re.col_mut(k + l)[k + l..k + m];
        for (i, r) in re.iter_mut().enumerate() {
            *r -= wr[i] * a[0] + wi[i] * a[1] + vr[i] * a[2] + vi[i] * a[3];
        }
        let im = &mut self.im.col_mut(k + l)[k + l..k + m];
        for (i, r) in im.iter_mut().enumerate() {
            *r -= wr[i] * b[0] + wi[i] * b[1] + vr[i] * b[2] + vi[i] * b[3];
        }
    }

    /// The update vector from the product $y$ in `w`: $w = \tau y - \tfrac12
    /// \operatorname{Re}(\bar\tau v^*\tau y)\,v$ for $A$ (so $P^*AP = A - wv^* - vw^*$, LAPACK
    /// `zhetd2`), $q = \bar\tau y$ for $B$ (so $P^*B\bar P = B - qv^\top + vq^\top$, as
    /// $v^*B\bar v = 0$).
    fn coefficients(&mut self, p: &Reflector) {
        let (tr, ti) = (p.tau.re, p.tau.im);
        let (yr, yi) = (&mut self.w.0, &mut self.w.1);
        if self.skew {
            for (a, b) in yr.iter_mut().zip(yi.iter_mut()) {
                (*a, *b) = (tr * *a + ti * *b, tr * *b - ti * *a);
            }
            return;
        }
        let (mut sr, mut si) = (0.0, 0.0);
        for ((a, b), (&vr, &vi)) in yr.iter_mut().zip(yi.iter_mut()).zip(p.vr.iter().zip(&p.vi)) {
            (*a, *b) = (tr * *a - ti * *b, tr * *b + ti * *a);
            sr += vr * *a + vi * *b;
            si += vr * *b - vi * *a;
        }
        let c = 0.5 * (tr * sr + ti * si);
        for ((a, b), (&vr, &vi)) in yr.iter_mut().zip(yi.iter_mut()).zip(p.vr.iter().zip(&p.vi)) {
            *a -= c * vr;
            *b -= c * vi;
        }
    }
}

/// $y \mathrel{+}= Mx$ for one stored column $l$ of $M$ (`cr` + i`ci`, rows $l..$, the
/// diagonal first): its part below the diagonal times $x_l$, and — through the symmetry —
/// the row $l$ above it, $\bar c^\top x$ for Hermitian $M$ (whose diagonal is real),
/// $-c^\top x$ for skew-symmetric $M$ (whose diagonal is zero). $x$ is $v$ = `vr` + i`vi`
/// for $A$, $\bar v$ for $B$.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn product_column(
    skew: bool,
    yr: &mut [f64],
    yi: &mut [f64],
    cr: &[f64],
    ci: &[f64],
    vr: &[f64],
    vi: &[f64],
    l: usize,
) {
    let len = cr.len() - 1;
    let (xr, xi) = (vr[l], if skew { -vi[l] } else { vi[l] });
    let (cd, ct, cit) = (cr[0], &cr[1..=len], &ci[1..=len]);
    let (vrt, vit) = (&vr[l + 1..l + 1 + len], &vi[l + 1..l + 1 + len]);
    let (yrl, yrt) = yr.split_at_mut(l + 1);
    let (yil, yit) = yi.split_at_mut(l + 1);
    let (yrt, yit) = (&mut yrt[..len], &mut yit[..len]);
    for t in 0..len {
        yrt[t] += ct[t] * xr - cit[t] * xi;
        yit[t] += ct[t] * xi + cit[t] * xr;
    }
    // c̄ᵀv = s₁ + i·s₂ in eight partial sums (so the loop vectorises).
    let (mut s1, mut s2) = ([0.0f64; 8], [0.0f64; 8]);
    let chunks = ct
        .chunks_exact(8)
        .zip(cit.chunks_exact(8))
        .zip(vrt.chunks_exact(8).zip(vit.chunks_exact(8)));
    for ((c, ci), (vr, vi)) in chunks {
        for u in 0..8 {
            s1[u] += c[u] * vr[u] + ci[u] * vi[u];
            s2[u] += c[u] * vi[u] - ci[u] * vr[u];
        }
    }
    for t in len / 8 * 8..len {
        s1[0] += ct[t] * vrt[t] + cit[t] * vit[t];
        s2[0] += ct[t] * vit[t] - cit[t] * vrt[t];
    }
    let (s1, s2): (f64, f64) = (s1.iter().sum(), s2.iter().sum());
    // Row l: c̄ᵀv = s₁ + i s₂ for A; −cᵀv̄ = −s₁ + i s₂ for B.
    if skew {
        yrl[l] -= s1;
        yil[l] += s2;
    } else {
        yrl[l] += s1 + cd * xr;
        yil[l] += s2 + cd * xi;
    }
}

/// The product of reflector `p` with the stored block (`w` ← $Av$ or $B\bar v$): one pass
/// over its stored half, read only.
#[multiversion::multiversion(targets("x86_64+avx512f+avx2+fma", "x86_64+avx2+fma"))]
fn product(h: &mut Half, p: &Reflector) {
    let (k, m) = (p.r0, p.vr.len());
    let (yr, yi) = (&mut h.w.0, &mut h.w.1);
    yr.clear();
    yr.resize(m, 0.0);
    yi.clear();
    yi.resize(m, 0.0);
    for l in 0..m {
        let c = k + l;
        let (cr, ci) = (&h.re.col(c)[c..k + m], &h.im.col(c)[c..k + m]);
        product_column(h.skew, yr, yi, cr, ci, &p.vr, &p.vi, l);
    }
}

/// The update of block columns `1..` by `p` (column 0 is done before, to build `next`),
/// fused with the product of `next`, whose block starts one row and column further in:
/// one pass over the stored half of the block per step.
#[multiversion::multiversion(targets("x86_64+avx512f+avx2+fma", "x86_64+avx2+fma"))]
fn sweep(h: &mut Half, p: &Reflector, next: Option<&Reflector>) {
    let (k, m) = (p.r0, p.vr.len());
    let mut y = std::mem::take(&mut h.y);
    y.0.clear();
    y.0.resize(m.saturating_sub(1), 0.0);
    y.1.clear();
    y.1.resize(m.saturating_sub(1), 0.0);
    for l in 1..m {
        h.update(p, l);
        if let Some(q) = next {
            let c = k + l;
            let (cr, ci) = (&h.re.col(c)[c..k + m], &h.im.col(c)[c..k + m]);
            product_column(h.skew, &mut y.0, &mut y.1, cr, ci, &q.vr, &q.vi, l - 1);
        }
    }
    // The next step's product becomes its update vector's input.
    h.y = std::mem::replace(&mut h.w, y);
}

/// `f` on both halves, side by side from [`PARALLEL_MIN`] states (order `n`).
fn both(n: usize, a: &mut Half, b: &mut Half, f: &(dyn Fn(&mut Half) + Sync)) {
    if n >= PARALLEL_MIN {
        rayon::join(|| f(a), || f(b));
    } else {
        f(a);
        f(b);
    }
}

/// The reduction's steps unblocked ([`Steps::Unblocked`]): each step updates the
/// stored trailing blocks of $A$ and $B$ by its reflector, fused with the next step's
/// product. Returns the reflectors, one per column $0..n-1$.
fn reduce_unblocked(a: &mut Half, b: &mut Half) -> Vec<Option<Reflector>> {
    let n = a.re.n;
    let mut out = Vec::with_capacity(n.saturating_sub(1));
    if n < 2 {
        return out;
    }
    let both = |a: &mut Half, b: &mut Half, f: &(dyn Fn(&mut Half) + Sync)| both(n, a, b, f);
    // The reflector of column j of A + B, rows j+1..n.
    let column = |a: &Half, b: &Half, j: usize| {
        let k = j + 1;
        let cr: Vec<f64> = a.re.col(j)[k..]
            .iter()
            .zip(&b.re.col(j)[k..])
            .map(|(x, y)| x + y)
            .collect();
        let ci: Vec<f64> = a.im.col(j)[k..]
            .iter()
            .zip(&b.im.col(j)[k..])
            .map(|(x, y)| x + y)
            .collect();
        Reflector::new(k, &cr, &ci)
    };
    let mut p = column(a, b, 0);
    let mut have_product = false;
    for j in 0..n - 1 {
        let k = j + 1;
        let next = match &p {
            None => {
                have_product = false;
                (k + 1 < n).then(|| column(a, b, k)).flatten()
            }
            Some(pj) => {
                if !have_product {
                    both(a, b, &|h| product(h, pj));
                }
                a.coefficients(pj);
                b.coefficients(pj);
                a.update(pj, 0);
                b.update(pj, 0);
                let next = (k + 1 < n).then(|| column(a, b, k)).flatten();
                both(a, b, &|h| sweep(h, pj, next.as_ref()));
                have_product = next.is_some();
                next
            }
        };
        out.push(std::mem::replace(&mut p, next));
    }
    out
}

/// The reduction's steps blocked ([`Steps::Blocked`]), as LAPACK's `zhetrd`/`zlatrd` block the
/// Hermitian tridiagonal reduction: within a panel of [`PANEL`] steps the stored matrices
/// stay as they were at its start and each step corrects its column and its product for
/// the panel's pending updates through the thin $V$ and $U$ ([`Half::column`],
/// [`Half::step`]); at the panel's end the updates are applied to the trailing blocks at
/// once by matrix products ([`Half::apply`]). Each step thus reads the stored halves once
/// and writes nothing (the unblocked form read and wrote them: twice the memory traffic,
/// the bound at 2000 states). Returns the reflectors, one per column $0..n-1$.
fn reduce(a: &mut Half, b: &mut Half) -> Vec<Option<Reflector>> {
    let n = a.re.n;
    let mut out = Vec::with_capacity(n.saturating_sub(1));
    let both = |a: &mut Half, b: &mut Half, f: &(dyn Fn(&mut Half) + Sync)| both(n, a, b, f);
    let mut s = 0;
    while s + 1 < n {
        let count = PANEL.min(n - 1 - s);
        let start = s + 1;
        let mut v = Thin::new(n - start);
        a.u = Thin::new(n - start);
        b.u = Thin::new(n - start);
        for c in 0..count {
            // The reflector of column j = s + c of A + B, rows j+1..n.
            let (mut cr, mut ci) = a.column(&v, c, start);
            let (br, bi) = b.column(&v, c, start);
            cr.iter_mut().zip(&br).for_each(|(x, y)| *x += y);
            ci.iter_mut().zip(&bi).for_each(|(x, y)| *x += y);
            let p = Reflector::new(start + c, &cr, &ci);
            if let Some(p) = &p {
                v.set(c, c, &p.vr, &p.vi);
                let v = &v;
                both(a, b, &|h| h.step(p, v, c));
            }
            out.push(p);
        }
        let e = s + count;
        if e + 1 < n {
            let v = &v;
            both(a, b, &|h| h.apply(v, count, count - 1, e));
        }
        s = e;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::Skew;
    use faer::{Mat, Par};

    /// [`Skew`]'s entries, norm and product are those of the dense $LR^\top - RL^\top$, to
    /// rounding (a few ε relative; entries O(1), inner dimension 3).
    #[test]
    fn skew_factors_match_the_dense_matrix() {
        let (n, k) = (9, 3);
        let l = Mat::from_fn(n, k, |i, j| {
            ((i * 7 + j * 3) % 5) as f64 - 2.0 + 0.1 * i as f64
        });
        let r = Mat::from_fn(n, k, |i, j| ((i * 2 + j * 5) % 7) as f64 * 0.3 - 1.0);
        let dense = &l * r.transpose() - &r * l.transpose();
        let x = Skew { l, r };
        let tol = 1e-14 * dense.norm_l2();
        for j in 0..n {
            for i in 0..n {
                assert!((x.at(i, j) - dense[(i, j)]).abs() <= tol);
            }
        }
        assert!((x.fro() - dense.norm_l2()).abs() <= tol);
        let m = Mat::from_fn(n, 4, |i, j| (i as f64 - j as f64).sin());
        let mut acc = Mat::from_fn(n, 4, |i, j| (i + j) as f64);
        let expected = &acc - 2.0 * &dense * &m;
        x.times_into(&mut acc, &m, -2.0, Par::Seq);
        assert!((&acc - &expected).norm_l2() <= 1e-13 * expected.norm_l2());
    }
}
