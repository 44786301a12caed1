//! A few eigenvalues of a large sparse real matrix near given shifts: shift-invert Arnoldi.
//!
//! For a shift σ, the eigenvalues θ of (A − σI)⁻¹ are 1/(λ − σ): those of A nearest σ
//! become the largest in magnitude, which Arnoldi's method finds first. One sparse LU of
//! A − σI (faer, complex) serves every step. After m steps with the orthonormal basis V_m
//! (classical Gram–Schmidt, applied twice) and the Hessenberg H_m, each eigenpair (θ, y) of
//! H_m gives λ = σ + 1/θ and x = V_m y; nearest σ first, pairs are accepted while their Ritz
//! estimate |h_{m+1,m} y_m| is at most `tol`·|θ| (so every pair nearer σ than an accepted
//! one is accepted too), and each reports its true residual ‖A x − λ x‖ / (‖A‖₁ ‖x‖),
//! computed with A itself. If fewer than `count` pairs converge, the factorisation is
//! restarted thick (Wu–Simon, Stewart's Krylov–Schur in effect): the `keep` Ritz vectors
//! nearest σ span an invariant subspace of H_m, so with Q_k an orthonormal basis of their
//! coefficients (QR) and T_k = Q_kᴴ H_m Q_k, (A − σI)⁻¹ V_m Q_k = V_m Q_k T_k + h_{m+1,m}
//! v_{m+1} e_mᴴ Q_k is again a Krylov decomposition of k steps, which Arnoldi extends. The
//! basis never grows beyond [`basis_size`] vectors, so each step's Gram–Schmidt costs
//! O(n·p), not O(n·steps); at most `max_steps` solves per shift. (If the kept Ritz vectors
//! are too close to dependent for Q_k to span an invariant subspace, to 1e-10 of ‖H_m‖,
//! the basis grows instead.) The shifts run in parallel (rayon), each with its own LU and
//! basis.
//!
//! A real A has conjugate pairs: the shifts are taken in the closed upper half-plane and each
//! accepted λ with Im λ ≠ 0 brings its conjugate.
//!
//! What a run proves: every reported pair has the stated residual. That no eigenvalue of A
//! lies nearer σ than the farthest one reported for σ (the radius ρ of [`ShiftReport`]) is
//! Arnoldi's extremal convergence from a start vector with components along every
//! eigenvector (a fixed pseudo-random vector: true with probability one), not a proof.

use crate::error::{NumericsError, Result};
use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, SparseColMatRef, Triplet};
use faer::{c64, Mat};

/// Options of [`shift_invert`].
#[derive(Clone, Copy, Debug)]
pub struct EigsOptions {
    /// Eigenvalues wanted per shift.
    pub count: usize,
    /// Largest relative Ritz estimate accepted in the inverted operator,
    /// ‖(A − σI)⁻¹x − θx‖ ≤ tol·|θ| (ARPACK's criterion): λ − σ is then accurate to about
    /// tol relative, times the eigenvalue's condition number.
    pub tol: f64,
    /// Most Arnoldi steps (solves with A − σI) per shift.
    pub max_steps: usize,
}

impl Default for EigsOptions {
    fn default() -> Self {
        Self {
            count: 20,
            tol: 1e-10,
            max_steps: 400,
        }
    }
}

/// One eigenpair found.
#[derive(Clone, Debug)]
pub struct EigPair {
    pub lambda: c64,
    /// The right eigenvector, unit 2-norm.
    pub vector: Vec<c64>,
    /// ‖A x − λ x‖ / (‖A‖₁ ‖x‖).
    pub residual: f64,
}

/// What one shift found.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ShiftReport {
    pub shift_re: f64,
    pub shift_im: f64,
    /// Eigenvalues accepted at this shift (conjugates not counted).
    pub found: usize,
    /// Distance from the shift to the farthest accepted eigenvalue.
    pub radius: f64,
    /// Arnoldi steps (solves) taken, restarts included.
    pub steps: usize,
    pub max_residual: f64,
}

/// The largest basis a shift keeps: room for twice the wanted pairs and 20 more (at least
/// 60), at most n.
pub fn basis_size(count: usize, n: usize) -> usize {
    (2 * count + 20).max(60).min(n)
}

/// ‖A‖₁ of a sparse matrix.
fn norm1(a: SparseColMatRef<'_, usize, f64>) -> f64 {
    (0..a.ncols())
        .map(|j| a.val_of_col(j).iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// y = A x for real sparse A, complex x.
fn matvec(a: SparseColMatRef<'_, usize, f64>, x: &[c64]) -> Vec<c64> {
    let mut y = vec![c64::new(0.0, 0.0); a.nrows()];
    for (j, xj) in x.iter().enumerate() {
        for (i, v) in a.row_idx_of_col(j).zip(a.val_of_col(j)) {
            y[i] += *xj * *v;
        }
    }
    y
}

fn norm(a: &[c64]) -> f64 {
    a.iter().map(|z| z.norm_sqr()).sum::<f64>().sqrt()
}

/// A − σI as a complex sparse matrix (the diagonal made explicit).
fn shifted(a: SparseColMatRef<'_, usize, f64>, s: c64) -> Result<SparseColMat<usize, c64>> {
    let n = a.nrows();
    let mut t = Vec::with_capacity(a.compute_nnz() + n);
    for j in 0..n {
        for (i, v) in a.row_idx_of_col(j).zip(a.val_of_col(j)) {
            t.push(Triplet::new(i, j, c64::new(*v, 0.0)));
        }
        t.push(Triplet::new(j, j, -s));
    }
    SparseColMat::try_new_from_triplets(n, n, &t)
        .map_err(|_| NumericsError::Decomposition("sparse matrix assembly"))
}

/// A fixed pseudo-random unit start vector (xorshift64*, seeded).
fn start(n: usize) -> Vec<c64> {
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = || {
        s ^= s >> 12;
        s ^= s << 25;
        s ^= s >> 27;
        (s.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let v: Vec<c64> = (0..n).map(|_| c64::new(next(), next())).collect();
    let r = norm(&v);
    v.into_iter().map(|z| z / r).collect()
}

/// The eigenvalues of the square sparse `a` nearest each shift (at most `opts.count` per
/// shift, each with its conjugate), merged, with what each shift found.
pub fn shift_invert(
    a: SparseColMatRef<'_, usize, f64>,
    shifts: &[c64],
    opts: &EigsOptions,
) -> Result<(Vec<EigPair>, Vec<ShiftReport>)> {
    let n = a.nrows();
    if a.ncols() != n || n == 0 {
        return Err(NumericsError::Decomposition(
            "shift-invert: a square nonempty matrix",
        ));
    }
    let anorm = norm1(a).max(f64::MIN_POSITIVE);
    let mmax = opts.max_steps.max(1).min(n);
    // The shifts are independent: one sparse LU and one Krylov basis each, on every core.
    use rayon::prelude::*;
    let per_shift: Vec<Result<(Vec<EigPair>, ShiftReport)>> = shifts
        .par_iter()
        .map(|&s| {
            let lu = shifted(a, s)?
                .sp_lu()
                .map_err(|_| NumericsError::Decomposition("sparse LU of A - sigma I"))?;
            let mut p = basis_size(opts.count, n).min(mmax);
            let keep = (opts.count + opts.count / 2)
                .min(p.saturating_sub(2))
                .max(1);
            let mut krylov = Krylov::new(n, mmax);
            let pairs = loop {
                krylov.extend(&lu, p)?;
                let pairs = krylov.ritz(a, anorm, s, opts.tol)?;
                if pairs.len() >= opts.count.min(n) || krylov.done() || krylov.solves >= mmax {
                    break pairs;
                }
                // Thick restart to `keep` steps; the basis grows instead when the kept Ritz
                // vectors do not span an invariant subspace to working accuracy.
                if krylov.steps < p || !krylov.restart(keep)? {
                    p = (2 * p).min(mmax).min(n);
                }
            };
            let take: Vec<EigPair> = pairs.into_iter().take(opts.count).collect();
            let report = ShiftReport {
                shift_re: s.re,
                shift_im: s.im,
                found: take.len(),
                radius: take
                    .iter()
                    .map(|p| (p.lambda - s).norm())
                    .fold(0.0, f64::max),
                steps: krylov.solves,
                max_residual: take.iter().map(|p| p.residual).fold(0.0, f64::max),
            };
            Ok((take, report))
        })
        .collect();
    let mut found: Vec<Vec<EigPair>> = Vec::new();
    let mut reports = Vec::new();
    for r in per_shift {
        let (take, report) = r?;
        found.push(take);
        reports.push(report);
    }
    // An eigenvalue found from several shifts is kept from the nearest shift that found it:
    // a pair of shift j is dropped when a nearer shift i has it within its radius (shift i
    // then found it too). Repeated eigenvalues from one shift stay repeated.
    let mut all: Vec<EigPair> = Vec::new();
    for (j, pairs) in found.into_iter().enumerate() {
        for p in pairs {
            let d = (p.lambda - shifts[j]).norm();
            let elsewhere = (0..shifts.len()).any(|i| {
                let di = (p.lambda - shifts[i]).norm();
                i != j && (di < d || (di == d && i < j)) && di <= reports[i].radius
            });
            if elsewhere {
                continue;
            }
            all.push(p);
        }
    }
    // The conjugates (A is real) of the complex ones, unless already found. An eigenvalue
    // with |Im λ| ≤ 1e-6 |λ| counts as real: a real one computed in complex arithmetic
    // carries an imaginary part of rounding size (ill-conditioned ones up to ~1e-8 |λ|).
    let mut conjugates = Vec::new();
    for p in &all {
        let scale = p.lambda.norm().max(1.0);
        let c = p.lambda.conj();
        if p.lambda.im.abs() > 1e-6 * scale
            && !all
                .iter()
                .chain(&conjugates)
                .any(|q: &EigPair| (q.lambda - c).norm() <= 1e-6 * scale)
        {
            conjugates.push(EigPair {
                lambda: c,
                vector: p.vector.iter().map(|z| z.conj()).collect(),
                residual: p.residual,
            });
        }
    }
    all.extend(conjugates);
    all.sort_by(|x, y| {
        y.lambda
            .re
            .total_cmp(&x.lambda.re)
            .then(y.lambda.im.total_cmp(&x.lambda.im))
    });
    Ok((all, reports))
}

/// An Arnoldi factorisation of (A − σI)⁻¹, extended step by step: (A − σI)⁻¹ V_m =
/// V_{m+1} H̄_m, V orthonormal (classical Gram–Schmidt applied twice, CGS2, as matrix–
/// vector products: as stable as modified Gram–Schmidt twice, and BLAS-2 fast).
struct Krylov {
    /// The basis, n × (mmax + 1); columns 0 ..= steps are set.
    v: Mat<c64>,
    h: Mat<c64>,
    /// Steps of the current decomposition.
    steps: usize,
    /// Solves with A − σI, restarts included.
    solves: usize,
    /// An invariant subspace was found: every Ritz pair is exact.
    invariant: bool,
}

impl Krylov {
    fn new(n: usize, mmax: usize) -> Krylov {
        let s = start(n);
        let mut v = crate::dense::zeros::<c64>(n, mmax + 1);
        for (i, z) in s.into_iter().enumerate() {
            v[(i, 0)] = z;
        }
        Krylov {
            v,
            h: crate::dense::zeros::<c64>(mmax + 1, mmax),
            steps: 0,
            solves: 0,
            invariant: false,
        }
    }

    /// No further step can add anything.
    fn done(&self) -> bool {
        self.invariant || self.steps >= self.v.nrows()
    }

    /// Continues the factorisation to `m` steps (the steps already taken are kept).
    fn extend(
        &mut self,
        lu: &faer::sparse::linalg::solvers::Lu<usize, c64>,
        m: usize,
    ) -> Result<()> {
        while self.steps < m.min(self.h.ncols()) && !self.invariant {
            let j = self.steps;
            let mut w = lu.solve(self.v.as_ref().subcols(j, 1));
            for _ in 0..2 {
                let basis = self.v.as_ref().subcols(0, j + 1);
                let c = basis.adjoint() * w.as_ref();
                w -= basis * c.as_ref();
                for i in 0..=j {
                    self.h[(i, j)] += c[(i, 0)];
                }
            }
            let beta = w.norm_l2();
            if !beta.is_finite() {
                return Err(NumericsError::Decomposition(
                    "shift-invert: A - sigma I is singular",
                ));
            }
            self.h[(j + 1, j)] = c64::new(beta, 0.0);
            self.steps = j + 1;
            self.solves += 1;
            if beta <= 1e-14 * self.h[(0, 0)].norm().max(f64::MIN_POSITIVE) {
                self.invariant = true;
                break;
            }
            let inv = c64::new(1.0 / beta, 0.0);
            for i in 0..w.nrows() {
                self.v[(i, j + 1)] = w[(i, 0)] * inv;
            }
        }
        Ok(())
    }

    /// Thick restart ([module docs](self)) to the `keep` Ritz vectors nearest σ; `false`
    /// (and nothing changed) if their coefficients do not span an invariant subspace of
    /// H_m to 1e-10 of its norm.
    fn restart(&mut self, keep: usize) -> Result<bool> {
        let m = self.steps;
        if self.invariant || keep == 0 || keep >= m {
            return Ok(false);
        }
        let hm = Mat::<c64>::from_fn(m, m, |i, j| self.h[(i, j)]);
        let e = hm
            .eigen()
            .map_err(|_| NumericsError::Decomposition("eigenvalues of the Arnoldi matrix"))?;
        let (u, theta) = (e.U(), e.S().column_vector());
        let mut order: Vec<usize> = (0..m).collect();
        order.sort_by(|&x, &y| theta[y].norm().total_cmp(&theta[x].norm()));
        let y = Mat::<c64>::from_fn(m, keep, |i, j| u[(i, order[j])]);
        let q = y.qr().compute_thin_Q();
        let t = q.adjoint() * &hm * &q;
        let defect = (&hm * &q - &q * &t).norm_l2();
        if !(defect <= 1e-10 * hm.norm_l2()) {
            return Ok(false);
        }
        let beta = self.h[(m, m - 1)];
        let vk = self.v.as_ref().subcols(0, m) * &q;
        let next = self.v.as_ref().subcols(m, 1).to_owned();
        for j in 0..keep {
            for i in 0..self.v.nrows() {
                self.v[(i, j)] = vk[(i, j)];
            }
        }
        for i in 0..self.v.nrows() {
            self.v[(i, keep)] = next[(i, 0)];
        }
        self.h.fill(c64::new(0.0, 0.0));
        for i in 0..keep {
            for j in 0..keep {
                self.h[(i, j)] = t[(i, j)];
            }
            self.h[(keep, i)] = beta * q[(m - 1, i)];
        }
        self.steps = keep;
        Ok(true)
    }

    /// The accepted Ritz pairs of the current factorisation, nearest σ first.
    fn ritz(
        &self,
        a: SparseColMatRef<'_, usize, f64>,
        anorm: f64,
        s: c64,
        tol: f64,
    ) -> Result<Vec<EigPair>> {
        let n = a.nrows();
        let steps = self.steps;
        if steps == 0 {
            return Ok(Vec::new());
        }
        let beta_last = if self.invariant {
            0.0
        } else {
            self.h[(steps, steps - 1)].norm()
        };
        let hm = Mat::<c64>::from_fn(steps, steps, |i, j| self.h[(i, j)]);
        let e = hm
            .eigen()
            .map_err(|_| NumericsError::Decomposition("eigenvalues of the Arnoldi matrix"))?;
        let (u, theta) = (e.U(), e.S().column_vector());
        // Nearest σ first; accepted while they converge, so that every Ritz value nearer σ
        // than an accepted one is accepted too.
        let mut order: Vec<usize> = (0..steps).filter(|&k| theta[k].norm() > 0.0).collect();
        order.sort_by(|&x, &y| theta[y].norm().total_cmp(&theta[x].norm()));
        let basis = self.v.as_ref().subcols(0, steps);
        let mut pairs = Vec::new();
        for k in order {
            let ynorm = (0..steps).map(|i| u[(i, k)].norm_sqr()).sum::<f64>().sqrt();
            if !(beta_last * u[(steps - 1, k)].norm() <= tol * theta[k].norm() * ynorm) {
                break;
            }
            let lambda = s + c64::new(1.0, 0.0) / theta[k];
            let xm = basis * u.subcols(k, 1);
            let xn = xm.norm_l2();
            if !(xn > 0.0) {
                break;
            }
            let x: Vec<c64> = (0..n).map(|i| xm[(i, 0)] / xn).collect();
            let ax = matvec(a, &x);
            let r: f64 = ax
                .iter()
                .zip(&x)
                .map(|(p, q)| (*p - lambda * *q).norm_sqr())
                .sum::<f64>()
                .sqrt()
                / anorm;
            pairs.push(EigPair {
                lambda,
                vector: x,
                residual: r,
            });
        }
        Ok(pairs)
    }
}

/// A left eigenvector w (wᵀA = λwᵀ, unit norm) for an eigenvalue λ of the sparse `a`: two
/// steps of inverse iteration with (A − λ̃I)ᵀ, λ̃ = λ moved off it by 1e-10 relative.
pub fn left_vector(a: SparseColMatRef<'_, usize, f64>, lambda: c64) -> Result<Vec<c64>> {
    let n = a.nrows();
    let bump = 1e-10 * lambda.norm().max(1.0);
    let at = a
        .transpose()
        .to_col_major()
        .map_err(|_| NumericsError::Decomposition("transpose"))?;
    let lu = shifted(at.as_ref(), lambda + c64::new(bump, bump))?
        .sp_lu()
        .map_err(|_| NumericsError::Decomposition("sparse LU of (A - lambda I)^T"))?;
    let mut w = start(n);
    for _ in 0..2 {
        let rhs = Mat::<c64>::from_fn(n, 1, |i, _| w[i]);
        let sol = lu.solve(&rhs);
        let r = (0..n).map(|i| sol[(i, 0)].norm_sqr()).sum::<f64>().sqrt();
        if !(r.is_finite() && r > 0.0) {
            return Err(NumericsError::Decomposition(
                "inverse iteration for a left eigenvector",
            ));
        }
        w = (0..n).map(|i| sol[(i, 0)] / r).collect();
    }
    Ok(w)
}
