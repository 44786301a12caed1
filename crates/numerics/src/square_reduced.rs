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
//! $\mathcal Q = \begin{bmatrix} Q_1 & Q_2\\ -Q_2 & Q_1\end{bmatrix}$, a product of
//! Householder reflectors $\operatorname{diag}(P, P)$ and Givens rotations in the planes
//! $(k, n+k)$, brings $N$ to the Paige–Van Loan form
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

use crate::dense::Square;
use crate::hamiltonian::HamiltonianBlocks;
use faer::Mat;

/// The square-reduced form of $H$.
pub struct SquareReduced {
    /// $W$, upper Hessenberg: its eigenvalues are the squares of $H$'s, one per $\pm$ pair.
    pub w: Mat<f64>,
    /// $\lVert N\rVert_F = \lVert H^2\rVert_F$: the scale of the error in $W$'s eigenvalues.
    pub norm_n: f64,
    /// $(Q_1, Q_2)$ of $\mathcal Q$, when accumulated.
    pub q: Option<(Mat<f64>, Mat<f64>)>,
}

/// Order from which each reflector's updates run on two threads (rayon): below it a fork
/// costs more than it saves.
pub const PARALLEL_MIN: usize = 512;

/// A Householder reflector $P = I - \tau v v^\top$ acting on indices `r0..n`, with
/// $P x = \beta e_1$ for the `x` it was built from.
struct Reflector {
    r0: usize,
    v: Vec<f64>,
    tau: f64,
}

impl Reflector {
    /// The reflector for `x` placed at index `r0` (LAPACK `dlarfg` convention, $v_0 = 1$);
    /// `None` if `x` already has the form $\beta e_1$.
    #[inline(always)]
    fn new(r0: usize, x: &[f64]) -> Option<Self> {
        let alpha = x[0];
        let tail = crate::scalar::norm2(&x[1..]);
        if tail == 0.0 {
            return None;
        }
        let norm = crate::scalar::norm2(&[alpha, tail]);
        let beta = if alpha >= 0.0 { -norm } else { norm };
        let tau = (beta - alpha) / beta;
        let scale = 1.0 / (alpha - beta);
        let mut v = Vec::with_capacity(x.len());
        v.push(1.0);
        v.extend(x[1..].iter().map(|t| t * scale));
        Some(Self { r0, v, tau })
    }

    /// $M \leftarrow P M$ on columns `cols`.
    #[inline(always)]
    fn left(&self, m: &mut Square, cols: std::ops::Range<usize>) {
        let (r0, k) = (self.r0, self.v.len());
        for j in cols {
            let col = &mut m.col_mut(j)[r0..r0 + k];
            let t = self.tau * dot(col, &self.v);
            axpy(col, -t, &self.v);
        }
    }

    /// $M \leftarrow M P$ on rows `rows`; `w` is scratch.
    #[inline(always)]
    fn right(&self, m: &mut Square, rows: std::ops::Range<usize>, w: &mut Vec<f64>) {
        w.clear();
        w.resize(rows.len(), 0.0);
        for (l, &vl) in self.v.iter().enumerate() {
            axpy(w, vl, &m.col(self.r0 + l)[rows.clone()]);
        }
        for (l, &vl) in self.v.iter().enumerate() {
            axpy(&mut m.col_mut(self.r0 + l)[rows.clone()], -self.tau * vl, w);
        }
    }

    /// $M \leftarrow P M P$ for skew-symmetric $M$ whose rows and columns below `lo` are
    /// zero: with $u = \tau M v$, $PMP = M + v u^\top - u v^\top$ (as $v^\top M v = 0$), one
    /// product and a rank-2 update instead of two products and two rank-1 updates.
    #[inline(always)]
    fn skew(&self, m: &mut Square, lo: usize, u: &mut Vec<f64>) {
        let n = m.n;
        u.clear();
        u.resize(n - lo, 0.0);
        for (l, &vl) in self.v.iter().enumerate() {
            axpy(u, self.tau * vl, &m.col(self.r0 + l)[lo..]);
        }
        // Columns l ≥ r0 lose v_l·u; rows r0.. of every column l ≥ lo gain u_l·v.
        for l in lo..n {
            let ul = u[l - lo];
            let col = m.col_mut(l);
            if l >= self.r0 {
                axpy(&mut col[lo..], -self.v[l - self.r0], u);
            }
            axpy(&mut col[self.r0..], ul, &self.v);
        }
    }
}

/// $\sum_i a_i b_i$ with eight independent partial sums (so it vectorises).
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    acc.iter().sum::<f64>() + tail
}

/// $y \leftarrow y + \alpha x$.
#[inline(always)]
fn axpy(y: &mut [f64], alpha: f64, x: &[f64]) {
    for (a, b) in y.iter_mut().zip(x) {
        *a += alpha * b;
    }
}

/// $N = H^2$ in blocks $(W_0, X_0, Y_0)$, four $n\times n$ products.
fn square(hb: &HamiltonianBlocks) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
    let (f, g, q) = (&hb.f, &hb.g, &hb.q);
    let w0 = f * f - g * q;
    let fg = f * g;
    let x0 = &fg - fg.transpose();
    let qf = q * f;
    let y0 = qf.transpose() - &qf;
    (w0, x0, y0)
}

/// The working state of the reduction: the three stored blocks of $N$ (its $(2,2)$ block is
/// $W^\top$ throughout) and, optionally, $(Q_1, Q_2)$.
struct Reduction {
    w: Square,
    x: Square,
    y: Square,
    q: Option<(Square, Square)>,
    scratch: Vec<f64>,
    scratch2: Vec<f64>,
}

impl Reduction {
    /// $N \leftarrow E^\top N E$ with $E = \operatorname{diag}(P, P)$: $W, X, Y \leftarrow
    /// PWP, PXP, PYP$ (restricted to where the earlier steps left nonzeros), $Q_i \leftarrow Q_i P$.
    #[inline(always)]
    fn reflect(&mut self, p: &Reflector, j: usize) {
        let n = self.w.n;
        let Reduction {
            w,
            x,
            y,
            q,
            scratch,
            scratch2,
        } = self;
        let (q1, q2) = match q {
            Some((a, b)) => (Some(a), Some(b)),
            None => (None, None),
        };
        // Two halves of about equal work; on two threads once they outweigh a fork.
        if n >= PARALLEL_MIN {
            rayon::join(
                || reflect_w(p, w, q1, j, scratch),
                || reflect_xy(p, x, y, q2, j, scratch2),
            );
        } else {
            reflect_w(p, w, q1, j, scratch);
            reflect_xy(p, x, y, q2, j, scratch2);
        }
    }

    /// $N \leftarrow G^\top N G$ for the symplectic Givens rotation in the plane $(k, n+k)$,
    /// $G = \begin{bmatrix} C & S\\ -S & C\end{bmatrix}$ with $C = I + (c-1)e_ke_k^\top$,
    /// $S = s\,e_ke_k^\top$. The $(2,2)$ block is $W^\top$ before and after; in between
    /// its row and column $k$ are formed from $W$'s old column and row $k$.
    #[inline(always)]
    fn rotate(&mut self, k: usize, c: f64, s: f64) {
        let n = self.w.n;
        let w_row: Vec<f64> = (0..n).map(|l| self.w.at(k, l)).collect();
        let w_col: Vec<f64> = self.w.col(k).to_vec();
        // Left: [row k; row n+k] ← [c −s; s c]·[row k; row n+k].
        let mut n22_kk = 0.0;
        for l in 0..n {
            let (wk, yk, xk) = (w_row[l], self.y.at(k, l), self.x.at(k, l));
            self.w.set(k, l, c * wk - s * yk);
            self.y.set(k, l, s * wk + c * yk);
            self.x.set(k, l, c * xk - s * w_col[l]);
            if l == k {
                n22_kk = s * xk + c * w_col[l];
            }
        }
        // Right: [col k, col n+k] ← [col k, col n+k]·[c s; −s c].
        for (i, &wr) in w_row.iter().enumerate() {
            let (wi, xi, yi) = (self.w.at(i, k), self.x.at(i, k), self.y.at(i, k));
            let zi = if i == k { n22_kk } else { wr };
            self.w.set(i, k, c * wi - s * xi);
            self.x.set(i, k, s * wi + c * xi);
            self.y.set(i, k, c * yi - s * zi);
        }
        if let Some((q1, q2)) = &mut self.q {
            for i in 0..n {
                let (a, b) = (q1.at(i, k), q2.at(i, k));
                q1.set(i, k, c * a - s * b);
                q2.set(i, k, s * a + c * b);
            }
        }
    }
}

/// The Paige–Van Loan reduction of $N = H(\gamma)^2$; `accumulate` keeps $(Q_1, Q_2)$.
///
/// Step $j$ (the skew-Hamiltonian PVL algorithm): a reflector on indices $j+1..n$ zeroes
/// $Y_{j+2:n,j}$, a rotation in the plane $(j+1, n+j+1)$ zeroes $Y_{j+1,j}$ against
/// $W_{j+1,j}$, and a second reflector zeroes $W_{j+2:n,j}$ — so that later steps, which
/// act on indices $> j+1$, cannot refill column $j$ of $Y$.
pub fn square_reduce(hb: &HamiltonianBlocks, accumulate: bool) -> SquareReduced {
    let (w0, x0, y0) = square(hb);
    let n = w0.nrows();
    let norm_n = (2.0 * crate::eig::fro(&w0).powi(2)
        + crate::eig::fro(&x0).powi(2)
        + crate::eig::fro(&y0).powi(2))
    .sqrt();
    let mut r = Reduction {
        w: Square::from_mat(&w0),
        x: Square::from_mat(&x0),
        y: Square::from_mat(&y0),
        q: accumulate.then(|| (Square::identity(n), Square::zeros(n))),
        scratch: Vec::new(),
        scratch2: Vec::new(),
    };
    if n >= PARALLEL_MIN {
        // On a pool thread, so each reflector's join forks to the one other worker instead
        // of parking this thread while two workers spin.
        rayon::join(|| reduce(&mut r), || ());
    } else {
        reduce(&mut r);
    }
    let mut w = r.w.to_mat();
    // Exact zeros below the subdiagonal (rounding residue of the reflectors).
    for j in 0..n {
        for i in j + 2..n {
            w[(i, j)] = 0.0;
        }
    }
    SquareReduced {
        w,
        norm_n,
        q: r.q.map(|(a, b)| (a.to_mat(), b.to_mat())),
    }
}

/// $W \leftarrow PWP$ (rows `r0..` of columns `j..` — columns below `j` are zero there, W
/// being Hessenberg — and all rows of columns `r0..`), $Q_1 \leftarrow Q_1 P$; compiled for
/// the CPU's vector extensions, chosen at run time.
#[multiversion::multiversion(targets("x86_64+avx512f+avx2+fma", "x86_64+avx2+fma"))]
fn reflect_w(p: &Reflector, w: &mut Square, q1: Option<&mut Square>, j: usize, s: &mut Vec<f64>) {
    let n = w.n;
    p.left(w, j..n);
    p.right(w, 0..n, s);
    if let Some(q1) = q1 {
        p.right(q1, 0..n, s);
    }
}

/// $X \leftarrow PXP$ (skew, full), $Y \leftarrow PYP$ (skew, its rows and columns below `j`
/// are zero), $Q_2 \leftarrow Q_2 P$; compiled like [`reflect_w`].
#[multiversion::multiversion(targets("x86_64+avx512f+avx2+fma", "x86_64+avx2+fma"))]
fn reflect_xy(
    p: &Reflector,
    x: &mut Square,
    y: &mut Square,
    q2: Option<&mut Square>,
    j: usize,
    s: &mut Vec<f64>,
) {
    let n = x.n;
    p.skew(x, 0, s);
    p.skew(y, j, s);
    if let Some(q2) = q2 {
        p.right(q2, 0..n, s);
    }
}

/// The reduction's steps (see [`square_reduce`]), compiled for the CPU's vector extensions
/// (chosen at run time): the kernels are level-2 loops that the compiler vectorises.
#[multiversion::multiversion(targets("x86_64+avx512f+avx2+fma", "x86_64+avx2+fma"))]
fn reduce(r: &mut Reduction) {
    let n = r.w.n;
    for j in 0..n.saturating_sub(1) {
        let k = j + 1;
        if let Some(p) = Reflector::new(k, &r.y.col(j)[k..]) {
            r.reflect(&p, j);
        }
        let (wk, yk) = (r.w.at(k, j), r.y.at(k, j));
        let h = wk.hypot(yk);
        if yk != 0.0 && h > 0.0 {
            r.rotate(k, wk / h, -yk / h);
        }
        if let Some(p) = Reflector::new(k, &r.w.col(j)[k..]) {
            r.reflect(&p, j);
        }
    }
}
