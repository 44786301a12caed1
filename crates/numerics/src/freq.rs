//! Frequency response $G(j\omega) = C (j\omega I - A)^{-1} B + D$ and its largest singular value.

use crate::error::{NumericsError, Result};
use crate::ss::StateSpace;
use faer::{c64, Mat};

/// Converts a real matrix to complex.
pub fn to_complex(m: &Mat<f64>) -> Mat<c64> {
    crate::dense::from_fn(m.nrows(), m.ncols(), |i, j| c64::new(m[(i, j)], 0.0))
}

/// Largest singular value of a complex matrix. Closed form when one dimension is 1 or 2
/// (the d-q port case), SVD otherwise.
pub fn sigma_max(m: &Mat<c64>) -> Result<f64> {
    let (p, q) = (m.nrows(), m.ncols());
    if p.min(q) <= 2 {
        // λ_max of the Gram matrix of the thin side.
        let col = |i: usize, j: usize| if q <= p { m[(i, j)] } else { m[(j, i)] };
        let (k, len) = if q <= p { (q, p) } else { (p, q) };
        let (mut g00, mut g11, mut g01) = (0.0, 0.0, c64::new(0.0, 0.0));
        for i in 0..len {
            let a = col(i, 0);
            g00 += a.norm_sqr();
            if k == 2 {
                let b = col(i, 1);
                g11 += b.norm_sqr();
                g01 += a.conj() * b;
            }
        }
        let lam = if k == 1 {
            g00
        } else {
            0.5 * (g00 + g11) + (0.25 * (g00 - g11) * (g00 - g11) + g01.norm_sqr()).sqrt()
        };
        return Ok(lam.max(0.0).sqrt());
    }
    let s = m
        .singular_values()
        .map_err(|_| NumericsError::Decomposition("SVD"))?;
    Ok(s.first().copied().unwrap_or(0.0))
}

/// Largest singular value of a real matrix.
pub fn sigma_max_real(m: &Mat<f64>) -> Result<f64> {
    let s = m
        .singular_values()
        .map_err(|_| NumericsError::Decomposition("SVD"))?;
    Ok(s.first().copied().unwrap_or(0.0))
}

/// $G(j\omega)$ by a dense complex LU solve of $(j\omega I - A) X = B$ (a real one at
/// $\omega = 0$).
/// `omega = f64::INFINITY` gives $D$.
pub fn freq_response(sys: &StateSpace, omega: f64) -> Result<Mat<c64>> {
    let (n, m, p) = (sys.nstates(), sys.ninputs(), sys.noutputs());
    let d = to_complex(sys.d());
    if omega.is_infinite() {
        return Ok(d);
    }
    let a = sys.a();
    let par = faer::get_global_parallelism();
    let g = if omega == 0.0 {
        // G(0) = D − CA⁻¹B in real arithmetic: a quarter of the complex LU's work (its
        // imaginary parts would stay zero).
        let mut x = crate::dense::copy(sys.b());
        crate::dense::Lu::new(crate::dense::from_fn(n, n, |i, j| -a[(i, j)]), par)
            .solve_in_place(x.as_mut(), par);
        to_complex(&(sys.c() * &x)) + &d
    } else {
        let lhs = crate::dense::from_fn(n, n, |i, j| {
            c64::new(-a[(i, j)], if i == j { omega } else { 0.0 })
        });
        let mut x = to_complex(sys.b());
        crate::dense::Lu::new(lhs, par).solve_in_place(x.as_mut(), par);
        &to_complex(sys.c()) * &x + &d
    };
    for j in 0..m {
        for i in 0..p {
            if !(g[(i, j)].re.is_finite() && g[(i, j)].im.is_finite()) {
                return Err(NumericsError::Hinf(format!(
                    "G(j{omega}) is not finite: jω is (numerically) a pole"
                )));
            }
        }
    }
    Ok(g)
}

/// $\sigma_{\max}(G(j\omega))$; `omega = ∞` gives $\sigma_{\max}(D)$.
pub fn sigma_max_at(sys: &StateSpace, omega: f64) -> Result<f64> {
    sigma_max(&freq_response(sys, omega)?)
}

/// $G(j\omega)$ from the orthogonal Hessenberg form $A = U H U^\top$ (computed once):
/// $G(j\omega) = (CU)(j\omega I - H)^{-1}(U^\top B) + D$. Each frequency costs one
/// $O(n^2)$ Hessenberg solve (Gaussian elimination with partial pivoting between adjacent
/// rows) instead of the $O(n^3)$ LU of [`freq_response`]. It is backward stable, but only
/// normwise: on a graded $A$ (time scales 1e-3 to 1e5 s) the slow modes lose digits that a
/// direct LU of $j\omega I - A$ keeps (seen while developing: 2.5e-9 against 7e-10 relative on the battery's
/// `timescales_fast_peak_siso_n8`), so the H∞ iteration ranks frequencies with it and
/// takes the values that enter its lower bound from [`freq_response`].
pub struct HessenbergResponse {
    /// $H$, row-major (the solve works along rows).
    rows: Vec<f64>,
    h: Mat<f64>,
    ub: Mat<f64>,
    cu: Mat<f64>,
    d: Mat<f64>,
}

impl HessenbergResponse {
    /// Reduces $A$ to Hessenberg form.
    pub fn new(sys: &StateSpace) -> Result<Self> {
        let (h, u) = crate::schur::hessenberg_form(sys.a())?;
        let n = h.nrows();
        let rows = (0..n * n).map(|k| h[(k / n, k % n)]).collect();
        Ok(Self {
            rows,
            ub: u.transpose() * sys.b(),
            cu: sys.c() * &u,
            d: crate::dense::copy(sys.d()),
            h,
        })
    }

    /// The Hessenberg matrix $H$.
    pub fn hessenberg(&self) -> &Mat<f64> {
        &self.h
    }

    /// Solves $(j\omega I - H) Y = X$ for the $n\times m$ row-major `x`, in place.
    fn solve(&self, omega: f64, x: &mut [c64]) -> Result<()> {
        let (n, m) = (self.h.nrows(), self.ub.ncols());
        // M = jωI − H, row-major.
        let mut a: Vec<c64> = self
            .rows
            .iter()
            .enumerate()
            .map(|(k, &v)| c64::new(-v, if k / n == k % n { omega } else { 0.0 }))
            .collect();
        for k in 0..n.saturating_sub(1) {
            let (top, rest) = a.split_at_mut((k + 1) * n);
            let (rk, rk1) = (&mut top[k * n..], &mut rest[..n]);
            // |re| + |im| (squares underflow for tiny entries).
            let size = |z: c64| z.re.abs() + z.im.abs();
            if size(rk1[k]) > size(rk[k]) {
                rk[k..].swap_with_slice(&mut rk1[k..]);
                let (xt, xr) = x.split_at_mut((k + 1) * m);
                xt[k * m..].swap_with_slice(&mut xr[..m]);
            }
            if size(rk[k]) == 0.0 {
                continue;
            }
            let l = crate::scalar::cdiv(rk1[k], rk[k]);
            for (b, t) in rk1[k + 1..].iter_mut().zip(&rk[k + 1..]) {
                *b -= l * t;
            }
            for c in 0..m {
                let xk = x[k * m + c];
                x[(k + 1) * m + c] -= l * xk;
            }
        }
        for i in (0..n).rev() {
            let row = &a[i * n..(i + 1) * n];
            if row[i].re == 0.0 && row[i].im == 0.0 {
                return Err(self.pole(omega));
            }
            for c in 0..m {
                let mut s = x[i * m + c];
                for j in i + 1..n {
                    s -= row[j] * x[j * m + c];
                }
                x[i * m + c] = crate::scalar::cdiv(s, row[i]);
            }
        }
        Ok(())
    }

    fn pole(&self, omega: f64) -> NumericsError {
        NumericsError::Hinf(format!(
            "G(j{omega}) is not finite: jω is (numerically) a pole"
        ))
    }

    /// $G(j\omega)$; `omega = f64::INFINITY` gives $D$.
    pub fn response(&self, omega: f64) -> Result<Mat<c64>> {
        let d = to_complex(&self.d);
        if omega.is_infinite() {
            return Ok(d);
        }
        let (n, m) = (self.h.nrows(), self.ub.ncols());
        let mut y: Vec<c64> = (0..n * m)
            .map(|k| c64::new(self.ub[(k / m, k % m)], 0.0))
            .collect();
        self.solve(omega, &mut y)?;
        let mut g = d;
        for j in 0..m {
            for i in 0..g.nrows() {
                let mut s = g[(i, j)];
                for k in 0..n {
                    s += y[k * m + j] * self.cu[(i, k)];
                }
                if !(s.re.is_finite() && s.im.is_finite()) {
                    return Err(self.pole(omega));
                }
                g[(i, j)] = s;
            }
        }
        Ok(g)
    }

    /// $\sigma_{\max}(G(j\omega))$; `omega = ∞` gives $\sigma_{\max}(D)$.
    pub fn sigma_max(&self, omega: f64) -> Result<f64> {
        sigma_max(&self.response(omega)?)
    }
}

/// Cheap evaluation of $G(j\omega)$ in modal coordinates $A = V \Lambda V^{-1}$:
/// $G(j\omega) = \sum_k \tilde C_{:k} \tilde B_{k:} / (j\omega - \lambda_k) + D$.
/// Used only to *rank* candidate frequencies; values that enter a bound are
/// recomputed with [`sigma_max_at`].
pub struct Modal {
    poles: Vec<c64>,
    ct: Mat<c64>,
    bt: Mat<c64>,
    d: Mat<c64>,
    /// From [`Modal::new`]: the largest normwise backward error of the modal solve
    /// $x = V(j\omega I - \Lambda)^{-1}V^{-1}B$ of $(j\omega I - A)x = B$ at the slowest and
    /// the fastest pole's natural frequency ([`Modal::backward_error`]).
    backward_error: Option<f64>,
}

impl Modal {
    /// The eigendecomposition $A = V \Lambda V^{-1}$ by faer's blocked solver (the form
    /// `hinf_norm` uses above [`crate::schur::VECTORS_MAX`] states; below,
    /// [`Modal::from_hessenberg`]), in the real form $V = UP$ of
    /// [`crate::schur::RealEigen`]: $P$ is the identity on a real pole and
    /// $\begin{bmatrix}1 & 1\\ i & -i\end{bmatrix}$ on a pair, so
    /// $\tilde C = (CU)P$ and $\tilde B = P^{-1}(U^{-1}B)$ with
    /// $P^{-1} = \tfrac12\begin{bmatrix}1 & -i\\ 1 & i\end{bmatrix}$ — one real LU of $U$
    /// (a quarter of the complex one's work), $V$ never formed. `None` if it fails.
    pub fn new(sys: &StateSpace) -> Option<Self> {
        let crate::schur::RealEigen {
            values: poles,
            vectors: u,
        } = crate::schur::eigen_real(sys.a()).ok()?;
        let par = faer::get_global_parallelism();
        let cu = sys.c() * &u;
        // (U is kept for the backward-error check below: 32 MB at 2000 states.)
        let y = crate::dense::Lu::new(crate::dense::copy(&u), par).solve(sys.b().as_ref(), par);
        let (n, m, p) = (sys.nstates(), sys.ninputs(), sys.noutputs());
        let mut ct = crate::dense::zeros::<c64>(p, n);
        let mut bt = crate::dense::zeros::<c64>(n, m);
        let mut k = 0;
        while k < n {
            if poles[k].im == 0.0 {
                for i in 0..p {
                    ct[(i, k)] = c64::new(cu[(i, k)], 0.0);
                }
                for j in 0..m {
                    bt[(k, j)] = c64::new(y[(k, j)], 0.0);
                }
                k += 1;
            } else {
                for i in 0..p {
                    let (x, z) = (cu[(i, k)], cu[(i, k + 1)]);
                    ct[(i, k)] = c64::new(x, z);
                    ct[(i, k + 1)] = c64::new(x, -z);
                }
                for j in 0..m {
                    let (x, z) = (0.5 * y[(k, j)], 0.5 * y[(k + 1, j)]);
                    bt[(k, j)] = c64::new(x, -z);
                    bt[(k + 1, j)] = c64::new(x, z);
                }
                k += 2;
            }
        }
        // A singular U (a defective A to rounding) leaves non-finite residues.
        if !(ct.as_ref().is_all_finite() && bt.as_ref().is_all_finite()) {
            return None;
        }
        let mut modal = Self {
            poles,
            ct,
            bt,
            d: to_complex(sys.d()),
            backward_error: None,
        };
        let natural = modal.poles.iter().map(|z| z.norm());
        let (slow, fast) = natural.fold((f64::INFINITY, 0.0f64), |(s, f), w| (s.min(w), f.max(w)));
        let worst = [slow, fast]
            .iter()
            .map(|&w| modal.solve_backward_error(sys, &u, w))
            .fold(0.0f64, |e, x| if x <= e { e } else { x });
        modal.backward_error = Some(worst);
        Some(modal)
    }

    /// The normwise backward error (Rigal–Gaches) of the modal solve of $(j\omega I - A)x = B$,
    /// $x = UP(j\omega I - \Lambda)^{-1}\tilde B$, largest over $B$'s columns:
    /// $\lVert b - (j\omega I - A)x\rVert / (\lVert j\omega I - A\rVert_F\lVert x\rVert + \lVert b\rVert)$
    /// with $\lVert j\omega I - A\rVert_F^2 = \lVert A\rVert_F^2 + n\omega^2$: $O(n^2 m)$, where a
    /// direct LU evaluation to compare with costs $O(n^3)$. NaN if anything is not finite.
    fn solve_backward_error(&self, sys: &StateSpace, u: &Mat<f64>, omega: f64) -> f64 {
        let (n, m) = (sys.nstates(), sys.ninputs());
        let a = sys.a();
        let norm_m = (crate::eig::fro(a).powi(2) + n as f64 * omega * omega).sqrt();
        let mut worst = 0.0f64;
        for j in 0..m {
            // w = P z, z = (jω − Λ)⁻¹ b̃ in modal coordinates (P of `Modal::new`).
            let z: Vec<c64> = (0..n)
                .map(|k| self.bt[(k, j)] / c64::new(-self.poles[k].re, omega - self.poles[k].im))
                .collect();
            let (mut wr, mut wi) = (vec![0.0; n], vec![0.0; n]);
            let mut k = 0;
            while k < n {
                if self.poles[k].im == 0.0 {
                    (wr[k], wi[k]) = (z[k].re, z[k].im);
                    k += 1;
                } else {
                    let (s, d) = (z[k] + z[k + 1], z[k] - z[k + 1]);
                    (wr[k], wi[k]) = (s.re, s.im);
                    (wr[k + 1], wi[k + 1]) = (-d.im, d.re);
                    k += 2;
                }
            }
            let w = crate::dense::from_fn(n, 2, |i, c| if c == 0 { wr[i] } else { wi[i] });
            let x = u * &w;
            let ax = a * &x;
            let (mut r2, mut x2, mut b2) = (0.0, 0.0, 0.0);
            for i in 0..n {
                let b = sys.b()[(i, j)];
                // r = b − (jω x − A x), real and imaginary parts.
                let rr = b + omega * x[(i, 1)] + ax[(i, 0)];
                let ri = -omega * x[(i, 0)] + ax[(i, 1)];
                r2 += rr * rr + ri * ri;
                x2 += x[(i, 0)].powi(2) + x[(i, 1)].powi(2);
                b2 += b * b;
            }
            // (A zero column of B, an input that only reaches D, is solved exactly by x = 0.)
            if b2 == 0.0 {
                continue;
            }
            let e = r2.sqrt() / (norm_m * x2.sqrt() + b2.sqrt());
            if !(e <= worst) {
                worst = e;
            }
        }
        worst
    }

    /// [`Modal::new`]'s backward error of the modal solve at the slowest and fastest pole's
    /// natural frequency (`None` for [`Modal::from_hessenberg`], which `hinf_norm` checks
    /// against that Hessenberg form's own evaluations).
    pub fn backward_error(&self) -> Option<f64> {
        self.backward_error
    }

    /// The eigendecomposition $H = V_H \Lambda V_H^{-1}$ of the Hessenberg form
    /// ($A = (UV_H)\Lambda(UV_H)^{-1}$), with $V_H = Z_c X$ from the complex Schur form
    /// ([`crate::schur::Triangular`]): $\tilde C = (CU Z_c)X$, $\tilde B = X^{-1}(Z_c^H U^\top B)$,
    /// neither $V_H$ formed nor factored. `None` if it fails.
    pub fn from_hessenberg(r: &HessenbergResponse) -> Option<Self> {
        let t = crate::schur::triangular_hessenberg(&r.h).ok()?;
        let ct = &(&to_complex(&r.cu) * &t.z) * &t.x;
        let bt = t.solve_x(&(t.z.adjoint() * to_complex(&r.ub)));
        let finite = |m: &Mat<c64>| m.as_ref().is_all_finite();
        if !(finite(&ct) && finite(&bt)) {
            return None;
        }
        Some(Self {
            poles: t.values,
            ct,
            bt,
            d: to_complex(&r.d),
            backward_error: None,
        })
    }

    /// The poles (eigenvalues of A).
    pub fn poles(&self) -> &[c64] {
        &self.poles
    }

    /// $\sigma_{\max}(G(j\omega))$ evaluated in modal form.
    pub fn sigma_max(&self, omega: f64) -> f64 {
        let (p, m) = (self.d.nrows(), self.d.ncols());
        if p <= 2 && m <= 2 && omega.is_finite() {
            return self.sigma_max_small(omega);
        }
        let mut g = self.d.clone();
        if !omega.is_finite() {
            return sigma_max(&g).unwrap_or(f64::NAN);
        }
        for (k, &lam) in self.poles.iter().enumerate() {
            let w = c64::new(1.0, 0.0) / (c64::new(-lam.re, omega - lam.im));
            for j in 0..m {
                let bw = self.bt[(k, j)] * w;
                for i in 0..p {
                    g[(i, j)] += self.ct[(i, k)] * bw;
                }
            }
        }
        sigma_max(&g).unwrap_or(f64::NAN)
    }

    /// [`Modal::sigma_max`] for p, m ≤ 2 (the d-q port) on the stack: no allocation per
    /// evaluation, σ_max in closed form (λ_max of the 2×2 Gram matrix).
    fn sigma_max_small(&self, omega: f64) -> f64 {
        let (p, m) = (self.d.nrows(), self.d.ncols());
        let mut g = [[c64::new(0.0, 0.0); 2]; 2];
        for (i, row) in g.iter_mut().enumerate().take(p) {
            for (j, x) in row.iter_mut().enumerate().take(m) {
                *x = self.d[(i, j)];
            }
        }
        for (k, &lam) in self.poles.iter().enumerate() {
            let w = c64::new(1.0, 0.0) / (c64::new(-lam.re, omega - lam.im));
            for j in 0..m {
                let bw = self.bt[(k, j)] * w;
                for (i, row) in g.iter_mut().enumerate().take(p) {
                    row[j] += self.ct[(i, k)] * bw;
                }
            }
        }
        // Gram matrix of the columns: [g00 g01; conj(g01) g11].
        let (mut g00, mut g11, mut g01) = (0.0, 0.0, c64::new(0.0, 0.0));
        for row in g.iter().take(p) {
            g00 += row[0].norm_sqr();
            g11 += row[1].norm_sqr();
            g01 += row[0].conj() * row[1];
        }
        let lam = 0.5 * (g00 + g11) + (0.25 * (g00 - g11) * (g00 - g11) + g01.norm_sqr()).sqrt();
        if lam.is_nan() {
            return f64::NAN;
        }
        lam.max(0.0).sqrt()
    }
}
