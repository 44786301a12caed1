//! A few eigenvalues of a large sparse real matrix near given shifts: shift-invert Arnoldi.
//!
//! For a shift σ, the eigenvalues θ of (A − σI)⁻¹ are 1/(λ − σ): those of A nearest σ
//! become the largest in magnitude, which Arnoldi's method finds first. One sparse LU of
//! A − σI (faer, complex) serves every step. After m steps with the orthonormal basis V_m
//! (modified Gram–Schmidt, applied twice) and the Hessenberg H_m, each eigenpair (θ, y) of
//! H_m gives λ = σ + 1/θ and x = V_m y; nearest σ first, pairs are accepted while their Ritz
//! estimate |h_{m+1,m} y_m| is at most `tol`·|θ| (so every pair nearer σ than an accepted
//! one is accepted too), and each reports its true residual ‖A x − λ x‖ / (‖A‖₁ ‖x‖),
//! computed with A itself. If fewer than `count` pairs converge, the basis is rebuilt with
//! twice the steps (up to `max_steps` or n).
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
    /// Most Arnoldi steps per shift.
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
    /// Arnoldi steps of the last basis.
    pub steps: usize,
    pub max_residual: f64,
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

fn dot(a: &[c64], b: &[c64]) -> c64 {
    a.iter().zip(b).map(|(x, y)| x.conj() * *y).sum()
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
    let mut found: Vec<Vec<EigPair>> = Vec::new();
    let mut reports = Vec::new();
    for &s in shifts {
        let lu = shifted(a, s)?
            .sp_lu()
            .map_err(|_| NumericsError::Decomposition("sparse LU of A - sigma I"))?;
        let mut m = (2 * opts.count + 20).min(n).min(opts.max_steps.max(1));
        let (pairs, steps) = loop {
            let pairs = arnoldi(a, anorm, &lu, s, m, opts.tol)?;
            if pairs.len() >= opts.count.min(n) || m >= n || m >= opts.max_steps {
                break (pairs, m);
            }
            m = (2 * m).min(n).min(opts.max_steps);
        };
        let take: Vec<EigPair> = pairs.into_iter().take(opts.count).collect();
        reports.push(ShiftReport {
            shift_re: s.re,
            shift_im: s.im,
            found: take.len(),
            radius: take
                .iter()
                .map(|p| (p.lambda - s).norm())
                .fold(0.0, f64::max),
            steps,
            max_residual: take.iter().map(|p| p.residual).fold(0.0, f64::max),
        });
        found.push(take);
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

/// m Arnoldi steps on (A − σI)⁻¹; the accepted pairs, nearest σ first.
fn arnoldi(
    a: SparseColMatRef<'_, usize, f64>,
    anorm: f64,
    lu: &faer::sparse::linalg::solvers::Lu<usize, c64>,
    s: c64,
    m: usize,
    tol: f64,
) -> Result<Vec<EigPair>> {
    let n = a.nrows();
    let mut v: Vec<Vec<c64>> = vec![start(n)];
    let mut h = Mat::<c64>::zeros(m + 1, m);
    let mut steps = m;
    for j in 0..m {
        let rhs = Mat::<c64>::from_fn(n, 1, |i, _| v[j][i]);
        let sol = lu.solve(&rhs);
        let mut w: Vec<c64> = (0..n).map(|i| sol[(i, 0)]).collect();
        for _ in 0..2 {
            for (i, vi) in v.iter().enumerate() {
                let c = dot(vi, &w);
                h[(i, j)] += c;
                for (wk, vk) in w.iter_mut().zip(vi) {
                    *wk -= c * *vk;
                }
            }
        }
        let beta = norm(&w);
        if !beta.is_finite() {
            return Err(NumericsError::Decomposition(
                "shift-invert: A - sigma I is singular",
            ));
        }
        h[(j + 1, j)] = c64::new(beta, 0.0);
        if beta <= 1e-14 * h[(0, 0)].norm().max(f64::MIN_POSITIVE) {
            steps = j + 1; // an invariant subspace: every Ritz pair is exact
            break;
        }
        v.push(w.into_iter().map(|z| z / beta).collect());
    }
    let beta_last = if steps == m {
        h[(m, m - 1)].norm()
    } else {
        0.0
    };
    let hm = Mat::<c64>::from_fn(steps, steps, |i, j| h[(i, j)]);
    let e = hm
        .eigen()
        .map_err(|_| NumericsError::Decomposition("eigenvalues of the Arnoldi matrix"))?;
    let (u, theta) = (e.U(), e.S().column_vector());
    // Nearest σ first; accepted while they converge, so that every Ritz value nearer σ than
    // an accepted one is accepted too.
    let mut order: Vec<usize> = (0..steps).filter(|&k| theta[k].norm() > 0.0).collect();
    order.sort_by(|&x, &y| theta[y].norm().total_cmp(&theta[x].norm()));
    let mut pairs = Vec::new();
    for k in order {
        let ynorm = (0..steps).map(|i| u[(i, k)].norm_sqr()).sum::<f64>().sqrt();
        if !(beta_last * u[(steps - 1, k)].norm() <= tol * theta[k].norm() * ynorm) {
            break;
        }
        let lambda = s + c64::new(1.0, 0.0) / theta[k];
        let mut x = vec![c64::new(0.0, 0.0); n];
        for (i, vi) in v.iter().take(steps).enumerate() {
            let c = u[(i, k)];
            for (xk, vk) in x.iter_mut().zip(vi) {
                *xk += c * *vk;
            }
        }
        let xn = norm(&x);
        if !(xn > 0.0) {
            break;
        }
        for z in &mut x {
            *z /= xn;
        }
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
