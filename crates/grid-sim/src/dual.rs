//! Forward-mode automatic differentiation: the model equations are written once, generic
//! over [`Scalar`], and evaluated on `f64` (simulation) or on [`Dual`] numbers (exact
//! Jacobian columns for Newton and the small-signal analysis — no finite differences).

use std::ops::{Add, Div, Mul, Neg, Sub};

/// The arithmetic the model needs.
pub trait Scalar:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
{
    /// A constant.
    fn c(x: f64) -> Self;
    /// The value part.
    fn v(self) -> f64;
    fn sin(self) -> Self;
    fn cos(self) -> Self;
    fn sqrt(self) -> Self;
    /// The tangent part (0 for `f64`).
    fn tangent(self) -> f64;
    /// A number with value `v` and tangent `d` (`f64` drops the tangent): how a block
    /// evaluated outside the AD (an FMU, [`crate::fmu_ibr`]) returns its derivatives.
    fn with_tangent(v: f64, d: f64) -> Self;
}

impl Scalar for f64 {
    fn c(x: f64) -> Self {
        x
    }
    fn v(self) -> f64 {
        self
    }
    fn sin(self) -> Self {
        f64::sin(self)
    }
    fn cos(self) -> Self {
        f64::cos(self)
    }
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    fn tangent(self) -> f64 {
        0.0
    }
    fn with_tangent(v: f64, _d: f64) -> Self {
        v
    }
}

/// A dual number v + d·ε with ε² = 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dual {
    pub v: f64,
    pub d: f64,
}

impl Add for Dual {
    type Output = Dual;
    fn add(self, o: Dual) -> Dual {
        Dual {
            v: self.v + o.v,
            d: self.d + o.d,
        }
    }
}
impl Sub for Dual {
    type Output = Dual;
    fn sub(self, o: Dual) -> Dual {
        Dual {
            v: self.v - o.v,
            d: self.d - o.d,
        }
    }
}
impl Mul for Dual {
    type Output = Dual;
    fn mul(self, o: Dual) -> Dual {
        Dual {
            v: self.v * o.v,
            d: self.d * o.v + self.v * o.d,
        }
    }
}
impl Div for Dual {
    type Output = Dual;
    fn div(self, o: Dual) -> Dual {
        Dual {
            v: self.v / o.v,
            d: (self.d * o.v - self.v * o.d) / (o.v * o.v),
        }
    }
}
impl Neg for Dual {
    type Output = Dual;
    fn neg(self) -> Dual {
        Dual {
            v: -self.v,
            d: -self.d,
        }
    }
}
impl Add<f64> for Dual {
    type Output = Dual;
    fn add(self, o: f64) -> Dual {
        Dual {
            v: self.v + o,
            d: self.d,
        }
    }
}
impl Sub<f64> for Dual {
    type Output = Dual;
    fn sub(self, o: f64) -> Dual {
        Dual {
            v: self.v - o,
            d: self.d,
        }
    }
}
impl Mul<f64> for Dual {
    type Output = Dual;
    fn mul(self, o: f64) -> Dual {
        Dual {
            v: self.v * o,
            d: self.d * o,
        }
    }
}
impl Div<f64> for Dual {
    type Output = Dual;
    fn div(self, o: f64) -> Dual {
        Dual {
            v: self.v / o,
            d: self.d / o,
        }
    }
}

impl Scalar for Dual {
    fn c(x: f64) -> Self {
        Dual { v: x, d: 0.0 }
    }
    fn v(self) -> f64 {
        self.v
    }
    fn sin(self) -> Self {
        Dual {
            v: self.v.sin(),
            d: self.d * self.v.cos(),
        }
    }
    fn cos(self) -> Self {
        Dual {
            v: self.v.cos(),
            d: -self.d * self.v.sin(),
        }
    }
    fn sqrt(self) -> Self {
        let r = self.v.sqrt();
        Dual {
            v: r,
            d: if r > 0.0 { self.d / (2.0 * r) } else { 0.0 },
        }
    }
    fn tangent(self) -> f64 {
        self.d
    }
    fn with_tangent(v: f64, d: f64) -> Self {
        Dual { v, d }
    }
}

/// The Jacobian of `f: ℝⁿ → ℝᵐ` at `x`, one forward pass per column.
pub fn jacobian(n_out: usize, x: &[f64], f: &dyn Fn(&[Dual]) -> Vec<Dual>) -> Vec<Vec<f64>> {
    let n = x.len();
    let mut jac = vec![vec![0.0; n]; n_out];
    let mut xd: Vec<Dual> = x.iter().map(|&v| Dual { v, d: 0.0 }).collect();
    for j in 0..n {
        xd[j].d = 1.0;
        let y = f(&xd);
        for (i, yi) in y.iter().enumerate().take(n_out) {
            jac[i][j] = yi.d;
        }
        xd[j].d = 0.0;
    }
    jac
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_are_exact() {
        let f = |x: &[Dual]| vec![x[0] * x[1] + x[0].sin(), x[1] / x[0] - x[1].cos() * 2.0];
        let j = jacobian(2, &[0.7, -1.3], &f);
        let (a, b) = (0.7f64, -1.3f64);
        assert!((j[0][0] - (b + a.cos())).abs() < 1e-15);
        assert!((j[0][1] - a).abs() < 1e-15);
        assert!((j[1][0] - (-b / (a * a))).abs() < 1e-15);
        assert!((j[1][1] - (1.0 / a + 2.0 * b.sin())).abs() < 1e-15);
    }
}

/// What a [`newton`] solve ended with.
#[derive(Clone, Debug)]
pub struct NewtonResult {
    /// The last iterate and its residual f(u).
    pub u: Vec<f64>,
    pub f: Vec<f64>,
    /// Iterations taken and the max-norm of the final residual.
    pub iterations: usize,
    pub residual: f64,
}

/// Damped Newton's method on f(u) = 0 with the exact Jacobian of forward-mode AD: each step
/// is halved (up to 30 times) until the max-norm residual decreases; it stops when no step
/// decreases it, when the relative step falls below 1e-13, or after `max_iter`
/// iterations. The caller judges convergence from `residual`. Errors: a non-finite
/// residual or a singular Jacobian, named with `what`.
pub fn newton(
    u0: Vec<f64>,
    f: &dyn Fn(&[Dual]) -> Vec<Dual>,
    max_iter: usize,
    what: &str,
) -> crate::Result<NewtonResult> {
    use faer::linalg::solvers::Solve;
    let dense = |u: &[f64], r: &[f64]| -> crate::Result<Vec<f64>> {
        let n = u.len();
        let j = jacobian(n, u, f);
        let jm = faer::Mat::from_fn(n, n, |a, b| j[a][b]);
        let rhs = faer::Mat::from_fn(n, 1, |a, _| -r[a]);
        let step = jm.partial_piv_lu().solve(&rhs);
        Ok((0..n).map(|a| step[(a, 0)]).collect())
    };
    newton_with(u0, f, max_iter, what, &dense)
}

/// A Newton step: the solution of J(u) s = −r.
pub type StepSolver<'a> = dyn Fn(&[f64], &[f64]) -> crate::Result<Vec<f64>> + 'a;

/// [`newton`] with the linear solve of each step given (a sparse one, say).
pub fn newton_with(
    u0: Vec<f64>,
    f: &dyn Fn(&[Dual]) -> Vec<Dual>,
    max_iter: usize,
    what: &str,
    solve_step: &StepSolver,
) -> crate::Result<NewtonResult> {
    let resid = |u: &[f64]| -> Vec<f64> {
        let ud: Vec<Dual> = u.iter().map(|&v| Dual::c(v)).collect();
        f(&ud).iter().map(|d| d.v).collect()
    };
    let norm = |r: &[f64]| r.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let mut u = u0;
    let mut r = resid(&u);
    let mut iterations = 0;
    loop {
        if r.iter().any(|v| !v.is_finite()) {
            return Err(crate::Error::Computation(format!(
                "{what}: the residual is not finite (the operating point diverged)"
            )));
        }
        let step = solve_step(&u, &r)?;
        if step.iter().any(|v| !v.is_finite()) {
            return Err(crate::Error::Computation(format!(
                "{what}: no operating point: the equations are singular at iteration {iterations} \
                 (an impossible operating point, e.g. a load no inverter can supply, a bus cut off \
                 from every grid-forming inverter, or set-points that contradict each other)"
            )));
        }
        let r0 = norm(&r);
        let mut t = 1.0;
        let mut accepted = false;
        for _ in 0..30 {
            let trial: Vec<f64> = u.iter().zip(&step).map(|(a, b)| a + t * b).collect();
            let rt = resid(&trial);
            if rt.iter().all(|v| v.is_finite()) && norm(&rt) < r0.max(1e-300) * (1.0 - 1e-4 * t) {
                u = trial;
                r = rt;
                accepted = true;
                break;
            }
            t *= 0.5;
        }
        iterations += 1;
        let rel_step = step
            .iter()
            .zip(&u)
            .map(|(d, v)| (t * d).abs() / v.abs().max(1.0))
            .fold(0.0, f64::max);
        if !accepted || rel_step < 1e-13 || iterations >= max_iter {
            break;
        }
    }
    let residual = norm(&r);
    Ok(NewtonResult {
        u,
        f: r,
        iterations,
        residual,
    })
}
