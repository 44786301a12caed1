//! Eigenvalues and eigenvectors of small dense real matrices by the Francis double-shift QR
//! iteration (Francis 1961; the small-matrix algorithm of LAPACK's `dlahqr`, with the
//! Ahues–Tisseur deflation criterion), written for the sizes this crate meets most often.
//!
//! faer's general eigensolver is built for large matrices (blocked Hessenberg reduction,
//! multishift QR with aggressive early deflation); on the 8- to 100-state models of inverter
//! controllers its set-up costs dominate (8×8 eigenvalues 12 µs against 4 µs here, `examples/eig_bench.rs`), and it
//! cannot start from a matrix that is already Hessenberg — which $W$ of the square-reduced
//! method is ([`crate::square_reduced`]). Here:
//!
//! 1. $A = Z_0 H Z_0^\top$, $H$ upper Hessenberg (Householder reflectors), skipped when the
//!    input is Hessenberg;
//! 2. the implicit double-shift QR sweeps (Wilkinson shifts from the trailing $2\times2$
//!    block, exceptional shifts every 10 sweeps without deflation) drive $H$ to the real
//!    Schur form $T = Z^\top A Z$, quasi upper triangular; a subdiagonal entry is set to zero
//!    when $|h_{k,k-1}| \le \varepsilon(|h_{k-1,k-1}| + |h_{kk}|)$ and the Ahues–Tisseur
//!    test confirms that this perturbs the eigenvalues by $O(\varepsilon\lVert H\rVert)$;
//! 3. for eigenvectors each $2\times2$ block is triangularised by a unitary rotation (the
//!    complex Schur form $T_c = Z_c^{H} A Z_c$), the eigenvectors $x_k$ of $T_c$ follow by
//!    back substitution, $(T_c - \lambda_k I)x_k = 0$, and $v_k = Z_c x_k / \lVert Z_c x_k\rVert$.
//!
//! The eigenvalues are backward stable (those of $A + E$, $\lVert E\rVert = O(\varepsilon
//! \lVert A\rVert)$), complex ones come in exact conjugate pairs. Above [`VALUES_MAX`] ([`VECTORS_MAX`]
//! for eigenvectors) the functions hand over to faer, whose blocked algorithms win there.

use crate::dense::Square;
use crate::error::{NumericsError, Result};
use faer::{c64, Mat};

/// Largest order whose eigenvalues are computed here; faer's blocked solver above.
/// Measured crossover (`examples/eig_bench.rs`, docs/performance.md): ours is 2× faster at
/// 8–60 states and still faster at 200.
pub const VALUES_MAX: usize = 200;

/// Largest order whose eigenvectors are computed here (the full Schur form costs about
/// twice the eigenvalues alone): measured before the hand-over, ours took 4.3 ms at 100
/// states against faer's 3.9 ms and 0.9 ms at 60 against 1.4 ms.
pub const VECTORS_MAX: usize = 80;

/// Sweeps without deflation after which an exceptional shift is used (LAPACK's `KEXSH`).
const EXCEPTIONAL_EVERY: usize = 10;

/// Eigenvalues $\lambda_k$ and unit right eigenvectors $v_k$ (columns): $A v_k = \lambda_k v_k$.
pub struct Eigen {
    /// $\lambda_k$, complex ones in conjugate pairs.
    pub values: Vec<c64>,
    /// $v_k$ in column $k$.
    pub vectors: Mat<c64>,
}

fn not_converged() -> NumericsError {
    NumericsError::Decomposition("nonsymmetric eigenvalue iteration")
}

fn check_square(a: &Mat<f64>) -> Result<()> {
    if a.nrows() != a.ncols() {
        return Err(NumericsError::Dimension {
            field: "matrix".into(),
            detail: format!("{}×{} is not square", a.nrows(), a.ncols()),
        });
    }
    if a.col_iter().any(|c| c.iter().any(|x| !x.is_finite())) {
        return Err(not_converged());
    }
    Ok(())
}

/// The eigenvalues of `a`.
pub fn eigenvalues(a: &Mat<f64>) -> Result<Vec<c64>> {
    check_square(a)?;
    if a.nrows() > VALUES_MAX {
        return a.eigenvalues().map_err(|_| not_converged());
    }
    let mut h = Square::from_mat(a);
    hessenberg(&mut h, None);
    francis(&mut h, None, false)
}

/// The eigenvalues of `h`, which must be upper Hessenberg (entries below the subdiagonal
/// are ignored).
pub fn eigenvalues_hessenberg(h: &Mat<f64>) -> Result<Vec<c64>> {
    check_square(h)?;
    if h.nrows() > VALUES_MAX {
        return hessenberg_part(h)
            .eigenvalues()
            .map_err(|_| not_converged());
    }
    let mut w = Square::from_mat(h);
    zero_below_subdiagonal(&mut w);
    francis(&mut w, None, false)
}

/// The orthogonal Hessenberg form $A = U H U^\top$: returns $(H, U)$ (Householder
/// reflectors, backward stable).
pub fn hessenberg_form(a: &Mat<f64>) -> Result<(Mat<f64>, Mat<f64>)> {
    check_square(a)?;
    let n = a.nrows();
    let mut h = Square::from_mat(a);
    let mut u = Square::identity(n);
    hessenberg(&mut h, Some(&mut u));
    Ok((h.to_mat(), u.to_mat()))
}

/// Eigenvalues and eigenvectors of `a`.
pub fn eigen(a: &Mat<f64>) -> Result<Eigen> {
    check_square(a)?;
    if a.nrows() > VECTORS_MAX {
        return faer_eigen(a);
    }
    let mut h = Square::from_mat(a);
    let mut z = Square::identity(a.nrows());
    hessenberg(&mut h, Some(&mut z));
    triangular(h, z)?.eigen()
}

/// Eigenvalues and eigenvectors of the upper Hessenberg `h`.
pub fn eigen_hessenberg(h: &Mat<f64>) -> Result<Eigen> {
    check_square(h)?;
    if h.nrows() > VECTORS_MAX {
        return faer_eigen(&hessenberg_part(h));
    }
    let mut w = Square::from_mat(h);
    zero_below_subdiagonal(&mut w);
    triangular(w, Square::identity(h.nrows()))?.eigen()
}

/// `h` with the entries below its subdiagonal zeroed (what the `_hessenberg` functions
/// promise to ignore), for faer.
fn hessenberg_part(h: &Mat<f64>) -> Mat<f64> {
    crate::dense::from_fn(h.nrows(), h.ncols(), |i, j| {
        if i <= j + 1 {
            h[(i, j)]
        } else {
            0.0
        }
    })
}

/// Eigenvalues and right eigenvectors in LAPACK's real form, by faer's blocked solver at any
/// order: column $k$ of `vectors` is $v_k$ for a real $\lambda_k$; a pair
/// $\lambda_{k,k+1} = a \pm ib$ ($b > 0$ first) has $v_{k,k+1} = u_k \pm iu_{k+1}$. Half the
/// memory of the complex vectors, and a real matrix to factor ([`crate::freq::Modal`]).
pub struct RealEigen {
    pub values: Vec<c64>,
    pub vectors: Mat<f64>,
}

/// [`RealEigen`] of `a` (faer; meant for orders above [`VECTORS_MAX`]).
pub fn eigen_real(a: &Mat<f64>) -> Result<RealEigen> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::evd::{evd_real, evd_scratch, ComputeEigenvectors};
    check_square(a)?;
    let n = a.nrows();
    let par = crate::parallel::dense(n);
    let (mut re, mut im) = (
        faer::diag::Diag::<f64>::zeros(n),
        faer::diag::Diag::<f64>::zeros(n),
    );
    let mut u = crate::dense::zeros::<f64>(n, n);
    {
        // faer's work space (three n×n matrices), released before the caller builds on the
        // vectors.
        let req = evd_scratch::<f64>(
            n,
            ComputeEigenvectors::No,
            ComputeEigenvectors::Yes,
            par,
            Default::default(),
        );
        let mut mem = MemBuffer::try_new(req)
            .map_err(|_| NumericsError::OutOfMemory("eigendecomposition work space"))?;
        evd_real(
            a.as_ref(),
            re.as_mut(),
            im.as_mut(),
            None,
            Some(u.as_mut()),
            par,
            MemStack::new(&mut mem),
            Default::default(),
        )
        .map_err(|_| not_converged())?;
    }
    let (re, im) = (re.column_vector(), im.column_vector());
    let mut values = Vec::with_capacity(n);
    let mut k = 0;
    while k < n {
        if im[k] == 0.0 {
            values.push(c64::new(re[k], 0.0));
            k += 1;
        } else {
            // A complex value must start a conjugate pair (b > 0, then a − ib): anything else
            // is a malformed decomposition, not something to pass on.
            if !(k + 1 < n && im[k] > 0.0 && re[k + 1] == re[k] && im[k + 1] == -im[k]) {
                return Err(not_converged());
            }
            values.push(c64::new(re[k], im[k]));
            values.push(c64::new(re[k], -im[k]));
            k += 2;
        }
    }
    if !u.as_ref().is_all_finite() {
        return Err(not_converged());
    }
    Ok(RealEigen { values, vectors: u })
}

fn faer_eigen(a: &Mat<f64>) -> Result<Eigen> {
    let RealEigen { values, vectors: u } = eigen_real(a)?;
    let n = a.nrows();
    let mut vectors = crate::dense::zeros::<c64>(n, n);
    let mut k = 0;
    while k < n {
        if values[k].im == 0.0 {
            for i in 0..n {
                vectors[(i, k)] = c64::new(u[(i, k)], 0.0);
            }
            k += 1;
        } else {
            for i in 0..n {
                let (x, y) = (u[(i, k)], u[(i, k + 1)]);
                vectors[(i, k)] = c64::new(x, y);
                vectors[(i, k + 1)] = c64::new(x, -y);
            }
            k += 2;
        }
    }
    drop(u);
    normalise_columns(&mut vectors)?;
    Ok(Eigen { values, vectors })
}

/// Scales every column to unit 2-norm; a zero or non-finite column is a failure.
fn normalise_columns(v: &mut Mat<c64>) -> Result<()> {
    for k in 0..v.ncols() {
        let norm: f64 = (0..v.nrows())
            .map(|i| v[(i, k)].norm_sqr())
            .sum::<f64>()
            .sqrt();
        if !(norm > 0.0 && norm.is_finite()) {
            return Err(not_converged());
        }
        for i in 0..v.nrows() {
            v[(i, k)] *= 1.0 / norm;
        }
    }
    Ok(())
}

fn zero_below_subdiagonal(h: &mut Square) {
    let n = h.n;
    for j in 0..n {
        for i in j + 2..n {
            *h.at_mut(i, j) = 0.0;
        }
    }
}

/// A Householder reflector $I - \tau v v^\top$ ($v_0 = 1$) with $(I - \tau vv^\top)x = \beta e_1$:
/// returns $(\tau, \beta)$ and leaves $v_{1..}$ in `x[1..]` (`x[0]` is not touched).
#[inline(always)]
fn householder(x: &mut [f64]) -> (f64, f64) {
    let alpha = x[0];
    let tail = crate::scalar::norm2(&x[1..]);
    if tail == 0.0 {
        return (0.0, alpha);
    }
    // ‖x‖ without a libm `hypot` call per bulge step, scaled like `tail`.
    let beta = -alpha.signum() * crate::scalar::norm2(&[alpha, tail]);
    let scale = 1.0 / (alpha - beta);
    for t in &mut x[1..] {
        *t *= scale;
    }
    ((beta - alpha) / beta, beta)
}

/// $H \leftarrow Z_0^\top H Z_0$ upper Hessenberg; $Z \leftarrow Z Z_0$.
fn hessenberg(h: &mut Square, mut z: Option<&mut Square>) {
    let n = h.n;
    let mut v = vec![0.0; n];
    let mut w = vec![0.0; n];
    for k in 0..n.saturating_sub(2) {
        let len = n - k - 1;
        let v = &mut v[..len];
        for (i, vi) in v.iter_mut().enumerate() {
            *vi = h.at(k + 1 + i, k);
        }
        let (tau, beta) = householder(v);
        if tau == 0.0 {
            continue;
        }
        v[0] = 1.0;
        // Left: rows k+1.. of columns k+1.. (column k becomes β e₁).
        for j in k + 1..n {
            let col = &mut h.data[j * n + k + 1..(j + 1) * n];
            let s = tau * col.iter().zip(v.iter()).map(|(a, b)| a * b).sum::<f64>();
            for (a, b) in col.iter_mut().zip(v.iter()) {
                *a -= s * b;
            }
        }
        *h.at_mut(k + 1, k) = beta;
        for i in k + 2..n {
            *h.at_mut(i, k) = 0.0;
        }
        // Right: all rows of columns k+1..
        for m in [Some(&mut *h), z.as_deref_mut()].into_iter().flatten() {
            let w = &mut w[..n];
            w.fill(0.0);
            for (l, &vl) in v.iter().enumerate() {
                let col = &m.data[(k + 1 + l) * n..(k + 2 + l) * n];
                for (a, b) in w.iter_mut().zip(col) {
                    *a += vl * b;
                }
            }
            for (l, &vl) in v.iter().enumerate() {
                let col = &mut m.data[(k + 1 + l) * n..(k + 2 + l) * n];
                for (a, b) in col.iter_mut().zip(w.iter()) {
                    *a -= tau * vl * b;
                }
            }
        }
    }
}

/// The eigenvalues of the $2\times2$ block $\begin{bmatrix}a & b\\ c & d\end{bmatrix}$,
/// conjugate pairs exact.
fn block_eigenvalues(a: f64, b: f64, c: f64, d: f64) -> (c64, c64) {
    // Scaled by the largest entry, so the squares below cannot overflow or underflow.
    let scale = a.abs().max(b.abs()).max(c.abs()).max(d.abs());
    if !(scale > 0.0) || !scale.is_finite() {
        let z = c64::new(if scale == 0.0 { 0.0 } else { f64::NAN }, 0.0);
        return (z, z);
    }
    let (l1, l2) = unit_block_eigenvalues(a / scale, b / scale, c / scale, d / scale);
    (l1 * scale, l2 * scale)
}

/// [`block_eigenvalues`] of a block with entries of magnitude at most 1.
fn unit_block_eigenvalues(a: f64, b: f64, c: f64, d: f64) -> (c64, c64) {
    let p = 0.5 * (a - d);
    let bc = b * c;
    let disc = p * p + bc;
    if disc >= 0.0 {
        // Real: the root of larger magnitude by the stable formula, the other from the
        // product (λ₁λ₂ = ad − bc, computed as d·λ₁ − bc relative to d).
        let z = p + p.signum() * disc.sqrt();
        let z = if z == 0.0 { disc.sqrt() } else { z };
        let l1 = d + z;
        let l2 = if z != 0.0 { d - bc / z } else { d };
        (c64::new(l1, 0.0), c64::new(l2, 0.0))
    } else {
        let re = 0.5 * (a + d);
        let im = (-disc).sqrt();
        (c64::new(re, im), c64::new(re, -im))
    }
}

/// The double-shift QR iteration on the Hessenberg `h`. With `want_t` the whole
/// quasi-triangular $T$ is formed (for eigenvectors); `z`, if given, accumulates the
/// transformations. Returns the eigenvalues in the order of $T$'s diagonal.
fn francis(h: &mut Square, mut z: Option<&mut Square>, want_t: bool) -> Result<Vec<c64>> {
    let n = h.n;
    let mut values = vec![c64::new(0.0, 0.0); n];
    if n == 0 {
        return Ok(values);
    }
    let ulp = f64::EPSILON;
    let smlnum = f64::MIN_POSITIVE * (n as f64 / ulp);
    let itmax = 30 * n.max(10);
    let mut kdefl = 0usize;
    // The active block is rows/columns l..=i.
    let mut i = n - 1;
    loop {
        let mut l = 0;
        let mut converged = false;
        for _ in 0..=itmax {
            // The lowest negligible subdiagonal entry in l..=i.
            let mut k = i;
            while k > l {
                let sub = h.at(k, k - 1).abs();
                if sub <= smlnum {
                    break;
                }
                let (hkk, hpp) = (h.at(k, k), h.at(k - 1, k - 1));
                let mut tst = hpp.abs() + hkk.abs();
                if tst == 0.0 {
                    if k >= l + 2 {
                        tst += h.at(k - 1, k - 2).abs();
                    }
                    if k < i {
                        tst += h.at(k + 1, k).abs();
                    }
                }
                if sub <= ulp * tst {
                    // Ahues–Tisseur: the perturbation this deflation makes is also small
                    // relative to the eigenvalues' sensitivity.
                    let sup = h.at(k - 1, k).abs();
                    let (ab, ba) = (sub.max(sup), sub.min(sup));
                    let diff = (hpp - hkk).abs();
                    let (aa, bb) = (hkk.abs().max(diff), hkk.abs().min(diff));
                    let s = aa + ab;
                    if ba * (ab / s) <= smlnum.max(ulp * (bb * (aa / s))) {
                        break;
                    }
                }
                k -= 1;
            }
            l = k;
            if l > 0 {
                *h.at_mut(l, l - 1) = 0.0;
            }
            if l + 1 >= i {
                converged = true;
                break;
            }
            kdefl += 1;
            sweep(h, z.as_deref_mut(), want_t, l, i, kdefl);
        }
        if !converged {
            return Err(not_converged());
        }
        if l == i {
            values[i] = c64::new(h.at(i, i), 0.0);
        } else {
            let (l1, l2) = block_eigenvalues(
                h.at(i - 1, i - 1),
                h.at(i - 1, i),
                h.at(i, i - 1),
                h.at(i, i),
            );
            values[i - 1] = l1;
            values[i] = l2;
        }
        let finite = |z: c64| z.re.is_finite() && z.im.is_finite();
        if !(finite(values[i]) && finite(values[l])) {
            return Err(not_converged());
        }
        kdefl = 0;
        if l == 0 {
            break;
        }
        i = l - 1;
    }
    Ok(values)
}

/// One implicit double-shift QR sweep on the active block `l..=i` (`i ≥ l + 2`).
fn sweep(
    h: &mut Square,
    mut z: Option<&mut Square>,
    want_t: bool,
    l: usize,
    i: usize,
    kdefl: usize,
) {
    let n = h.n;
    let ulp = f64::EPSILON;
    // Shifts: the eigenvalues of the trailing 2×2 block, or exceptional ones.
    let (h11, h12, h21, h22) = if kdefl % (2 * EXCEPTIONAL_EVERY) == 0 {
        let s = h.at(i, i - 1).abs() + h.at(i - 1, i - 2).abs();
        (0.75 * s + h.at(i, i), -0.4375 * s, s, 0.75 * s + h.at(i, i))
    } else if kdefl % EXCEPTIONAL_EVERY == 0 {
        let s = h.at(l + 1, l).abs() + h.at(l + 2, l + 1).abs();
        (0.75 * s + h.at(l, l), -0.4375 * s, s, 0.75 * s + h.at(l, l))
    } else {
        (
            h.at(i - 1, i - 1),
            h.at(i - 1, i),
            h.at(i, i - 1),
            h.at(i, i),
        )
    };
    let s = h11.abs() + h12.abs() + h21.abs() + h22.abs();
    let (rt1r, rt1i, rt2r, rt2i) = if s == 0.0 {
        (0.0, 0.0, 0.0, 0.0)
    } else {
        let (a, b, c, d) = (h11 / s, h12 / s, h21 / s, h22 / s);
        let tr = 0.5 * (a + d);
        let det = (a - tr) * (d - tr) - b * c;
        let rtdisc = det.abs().sqrt();
        if det >= 0.0 {
            (tr * s, rtdisc * s, tr * s, -rtdisc * s)
        } else {
            // Two real shifts: use the one nearer h22 twice.
            let (r1, r2) = (tr + rtdisc, tr - rtdisc);
            let r = if (r1 - d).abs() <= (r2 - d).abs() {
                r1
            } else {
                r2
            };
            (r * s, 0.0, r * s, 0.0)
        }
    };
    // The first column of (H − σ₁)(H − σ₂), started as low as two consecutive small
    // subdiagonal entries allow.
    let mut v = [0.0f64; 3];
    let mut m = i - 2;
    loop {
        let h21s = h.at(m + 1, m);
        let s = (h.at(m, m) - rt2r).abs() + rt2i.abs() + h21s.abs();
        let h21s = h21s / s;
        v[0] = h21s * h.at(m, m + 1) + (h.at(m, m) - rt1r) * ((h.at(m, m) - rt2r) / s)
            - rt1i * (rt2i / s);
        v[1] = h21s * (h.at(m, m) + h.at(m + 1, m + 1) - rt1r - rt2r);
        v[2] = h21s * h.at(m + 2, m + 1);
        let s = v[0].abs() + v[1].abs() + v[2].abs();
        for x in &mut v {
            *x /= s;
        }
        if m == l {
            break;
        }
        let h00 = h.at(m, m - 1).abs() * (v[1].abs() + v[2].abs());
        let h01 =
            v[0].abs() * (h.at(m - 1, m - 1).abs() + h.at(m, m).abs() + h.at(m + 1, m + 1).abs());
        if h00 <= ulp * h01 {
            break;
        }
        m -= 1;
    }
    let (i1, i2) = if want_t { (0, n - 1) } else { (l, i) };
    for k in m..i {
        let nr = 3.min(i - k + 1);
        if k > m {
            for (r, x) in v.iter_mut().enumerate().take(nr) {
                *x = h.at(k + r, k - 1);
            }
        }
        let (t1, beta) = householder(&mut v[..nr]);
        if k > m {
            *h.at_mut(k, k - 1) = beta;
            *h.at_mut(k + 1, k - 1) = 0.0;
            if k + 2 < i + 1 {
                *h.at_mut(k + 2, k - 1) = 0.0;
            }
        } else if m > l {
            // (1 − τ)·h instead of −h: correct even when v₁, v₂ underflow (LAPACK's note).
            *h.at_mut(k, k - 1) *= 1.0 - t1;
        }
        let v2 = v[1];
        let t2 = t1 * v2;
        if nr == 3 {
            let v3 = v[2];
            let t3 = t1 * v3;
            for j in k..=i2 {
                let col = &mut h.data[j * n + k..j * n + k + 3];
                let sum = col[0] + v2 * col[1] + v3 * col[2];
                col[0] -= sum * t1;
                col[1] -= sum * t2;
                col[2] -= sum * t3;
            }
            let top = (k + 3).min(i);
            apply_right3(&mut h.data, n, k, i1..top + 1, [t1, t2, t3], [v2, v3]);
            if let Some(z) = z.as_deref_mut() {
                apply_right3(&mut z.data, n, k, 0..n, [t1, t2, t3], [v2, v3]);
            }
        } else {
            for j in k..=i2 {
                let col = &mut h.data[j * n + k..j * n + k + 2];
                let sum = col[0] + v2 * col[1];
                col[0] -= sum * t1;
                col[1] -= sum * t2;
            }
            apply_right2(&mut h.data, n, k, i1..i + 1, [t1, t2], v2);
            if let Some(z) = z.as_deref_mut() {
                apply_right2(&mut z.data, n, k, 0..n, [t1, t2], v2);
            }
        }
    }
}

/// Columns k, k+1, k+2 of the column-major `d` (order n), rows `rows`, times the reflector.
#[inline(always)]
fn apply_right3(
    d: &mut [f64],
    n: usize,
    k: usize,
    rows: std::ops::Range<usize>,
    t: [f64; 3],
    v: [f64; 2],
) {
    let (c0, rest) = d[k * n..(k + 3) * n].split_at_mut(n);
    let (c1, c2) = rest.split_at_mut(n);
    for r in rows {
        let sum = c0[r] + v[0] * c1[r] + v[1] * c2[r];
        c0[r] -= sum * t[0];
        c1[r] -= sum * t[1];
        c2[r] -= sum * t[2];
    }
}

/// Columns k, k+1 of `d`, rows `rows`, times the two-element reflector.
#[inline(always)]
fn apply_right2(
    d: &mut [f64],
    n: usize,
    k: usize,
    rows: std::ops::Range<usize>,
    t: [f64; 2],
    v: f64,
) {
    let (c0, c1) = d[k * n..(k + 2) * n].split_at_mut(n);
    for r in rows {
        let sum = c0[r] + v * c1[r];
        c0[r] -= sum * t[0];
        c1[r] -= sum * t[1];
    }
}

/// The complex Schur form with the eigenvectors of its triangular factor: $A = Z_c T_c Z_c^H$,
/// $T_c X = X\Lambda$ with $X$ upper triangular, so the eigenvectors are $V = Z_c X$.
/// Kept apart because a caller that needs $CV$ and $V^{-1}B$ (the modal form) gets them as
/// $(CZ_c)X$ and $X^{-1}(Z_c^H B)$ in $O(n^2)$ each, without forming $V$ or factoring it.
pub struct Triangular {
    /// $\lambda_k$, in the order of $T_c$'s diagonal.
    pub values: Vec<c64>,
    /// $Z_c$, unitary.
    pub z: Mat<c64>,
    /// $X$, upper triangular (unit diagonal unless a column was rescaled against overflow).
    pub x: Mat<c64>,
}

impl Triangular {
    /// $V = Z_c X$ with unit columns.
    pub fn eigen(self) -> Result<Eigen> {
        let mut vectors = &self.z * &self.x;
        normalise_columns(&mut vectors)?;
        Ok(Eigen {
            values: self.values,
            vectors,
        })
    }

    /// $X^{-1} Y$ for `y` with $n$ rows (back substitution).
    pub fn solve_x(&self, y: &Mat<c64>) -> Mat<c64> {
        let n = self.x.nrows();
        let mut out = crate::dense::copy(y);
        for c in 0..y.ncols() {
            for i in (0..n).rev() {
                let mut s = out[(i, c)];
                for j in i + 1..n {
                    s -= self.x[(i, j)] * out[(j, c)];
                }
                out[(i, c)] = s / self.x[(i, i)];
            }
        }
        out
    }
}

/// The triangular eigendecomposition ([`Triangular`]) of the upper Hessenberg `h`, whatever
/// its size (the unblocked QR iteration: meant for orders up to about [`VECTORS_MAX`]).
pub fn triangular_hessenberg(h: &Mat<f64>) -> Result<Triangular> {
    check_square(h)?;
    let mut w = Square::from_mat(h);
    zero_below_subdiagonal(&mut w);
    triangular(w, Square::identity(h.nrows()))
}

/// Step 3 of the module docs from the Hessenberg `h` and the accumulated `z`.
fn triangular(mut h: Square, mut z: Square) -> Result<Triangular> {
    let n = h.n;
    let values = francis(&mut h, Some(&mut z), true)?;
    let zero = c64::new(0.0, 0.0);
    let mut t = crate::dense::from_fn(n, n, |i, j| {
        if i <= j + 1 {
            c64::new(h.at(i, j), 0.0)
        } else {
            zero
        }
    });
    let mut zc = crate::dense::from_fn(n, n, |i, j| c64::new(z.at(i, j), 0.0));
    // Triangularise each 2×2 block by the rotation whose first column is its eigenvector
    // for values[k]: Gᴴ [a b; c d] G = [λ₁ *; 0 λ₂].
    let mut k = 0;
    while k + 1 < n {
        if t[(k + 1, k)] == zero {
            k += 1;
            continue;
        }
        let (a, b, c, d) = (t[(k, k)], t[(k, k + 1)], t[(k + 1, k)], t[(k + 1, k + 1)]);
        let lam = values[k];
        let (x0, x1) = {
            let (p, q) = ((b, lam - a), (lam - d, c));
            if p.0.norm_sqr() + p.1.norm_sqr() >= q.0.norm_sqr() + q.1.norm_sqr() {
                p
            } else {
                q
            }
        };
        let nx = crate::scalar::norm2(&[x0.re, x0.im, x1.re, x1.im]);
        if !(nx > 0.0 && nx.is_finite()) {
            return Err(not_converged());
        }
        let (g0, g1) = (x0 / nx, x1 / nx);
        // G = [g0, −conj(g1); g1, conj(g0)].
        for j in k..n {
            let (r0, r1) = (t[(k, j)], t[(k + 1, j)]);
            t[(k, j)] = g0.conj() * r0 + g1.conj() * r1;
            t[(k + 1, j)] = -g1 * r0 + g0 * r1;
        }
        for i in 0..k + 2 {
            let (c0, c1) = (t[(i, k)], t[(i, k + 1)]);
            t[(i, k)] = c0 * g0 + c1 * g1;
            t[(i, k + 1)] = -c0 * g1.conj() + c1 * g0.conj();
        }
        for i in 0..n {
            let (c0, c1) = (zc[(i, k)], zc[(i, k + 1)]);
            zc[(i, k)] = c0 * g0 + c1 * g1;
            zc[(i, k + 1)] = -c0 * g1.conj() + c1 * g0.conj();
        }
        t[(k + 1, k)] = zero;
        k += 2;
    }
    // Back substitution: (T − λ_k I) x = 0 with x_k = 1, column by column of T (contiguous);
    // a tiny pivot is replaced by ε|λ_k| (a nearly repeated eigenvalue), as LAPACK's ztrevc
    // does.
    let smlnum = f64::MIN_POSITIVE * (n as f64 / f64::EPSILON);
    let tcols: Vec<Vec<c64>> = (0..n)
        .map(|j| (0..=j).map(|i| t[(i, j)]).collect())
        .collect();
    let mut x = crate::dense::zeros::<c64>(n, n);
    let mut rhs = vec![zero; n];
    for k in 0..n {
        let lam = values[k];
        let smin = (f64::EPSILON * lam.norm()).max(smlnum);
        let rhs = &mut rhs[..k + 1];
        for (r, c) in rhs.iter_mut().zip(&tcols[k]) {
            *r = -c;
        }
        rhs[k] = c64::new(1.0, 0.0);
        for j in (0..k).rev() {
            let mut piv = tcols[j][j] - lam;
            // (Squared moduli: `norm` is a libm `hypot` call, O(n²) of them here.)
            if piv.norm_sqr() < smin * smin {
                piv = c64::new(smin, 0.0);
            }
            let mut xj = crate::scalar::cdiv(rhs[j], piv);
            if xj.norm_sqr() > 1e300 {
                // Rescale all of x (solved and pending) before it can overflow; it is
                // normalised below, and `solve_x` divides by the diagonal it leaves.
                for r in rhs.iter_mut() {
                    *r *= 1e-150;
                }
                xj *= 1e-150;
            }
            rhs[j] = xj;
            for (r, c) in rhs[..j].iter_mut().zip(&tcols[j][..j]) {
                *r -= c * xj;
            }
        }
        for (i, r) in rhs.iter().enumerate() {
            x[(i, k)] = *r;
        }
    }
    Ok(Triangular { values, z: zc, x })
}
