//! Continuous-time state-space systems
//!
//! $$\dot x = A x + B u, \qquad y = C x + D u,$$
//!
//! with transfer matrix $G(s) = C (sI - A)^{-1} B + D$. For an IBR in the seed's
//! eq. `compact_deviation`, $u = \Delta i_{odq}$ (current *into* the IBR),
//! $y = \Delta v_{odq}$ and $D = 0$.

use crate::error::{NumericsError, Result};
use faer::Mat;

/// A validated real state-space model: every entry finite, shapes consistent.
#[derive(Clone, Debug)]
pub struct StateSpace {
    a: Mat<f64>,
    b: Mat<f64>,
    c: Mat<f64>,
    d: Mat<f64>,
}

fn check_finite(field: &str, m: &Mat<f64>) -> Result<()> {
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            if !m[(i, j)].is_finite() {
                return Err(NumericsError::NonFinite {
                    field: field.into(),
                    row: i,
                    col: j,
                });
            }
        }
    }
    Ok(())
}

fn dim(field: &str, detail: String) -> NumericsError {
    NumericsError::Dimension {
        field: field.into(),
        detail,
    }
}

impl StateSpace {
    /// Builds a system, checking that `A` is n×n, `B` n×m, `C` p×n, `D` p×m, n, m, p ≥ 1,
    /// and that every entry is finite.
    pub fn new(a: Mat<f64>, b: Mat<f64>, c: Mat<f64>, d: Mat<f64>) -> Result<Self> {
        let n = a.nrows();
        if n == 0 {
            return Err(NumericsError::Empty("a: the model has no states".into()));
        }
        if a.ncols() != n {
            return Err(dim(
                "a",
                format!("A must be square, it is {}x{}", n, a.ncols()),
            ));
        }
        if b.nrows() != n {
            return Err(dim(
                "b",
                format!("B has {} rows, A has {} states", b.nrows(), n),
            ));
        }
        if b.ncols() == 0 {
            return Err(NumericsError::Empty("b: the model has no inputs".into()));
        }
        if c.ncols() != n {
            return Err(dim(
                "c",
                format!("C has {} columns, A has {} states", c.ncols(), n),
            ));
        }
        if c.nrows() == 0 {
            return Err(NumericsError::Empty("c: the model has no outputs".into()));
        }
        if d.nrows() != c.nrows() || d.ncols() != b.ncols() {
            return Err(dim(
                "d",
                format!(
                    "D is {}x{}, expected {}x{} (outputs x inputs)",
                    d.nrows(),
                    d.ncols(),
                    c.nrows(),
                    b.ncols()
                ),
            ));
        }
        check_finite("a", &a)?;
        check_finite("b", &b)?;
        check_finite("c", &c)?;
        check_finite("d", &d)?;
        let z = crate::dense::copy;
        Ok(Self {
            a: z(&a),
            b: z(&b),
            c: z(&c),
            d: z(&d),
        })
    }

    /// Builds a strictly proper system (D = 0).
    pub fn strictly_proper(a: Mat<f64>, b: Mat<f64>, c: Mat<f64>) -> Result<Self> {
        let d = crate::dense::zeros(c.nrows(), b.ncols());
        Self::new(a, b, c, d)
    }

    /// Number of states n.
    pub fn nstates(&self) -> usize {
        self.a.nrows()
    }
    /// Number of inputs m.
    pub fn ninputs(&self) -> usize {
        self.b.ncols()
    }
    /// Number of outputs p.
    pub fn noutputs(&self) -> usize {
        self.c.nrows()
    }
    /// State matrix A.
    pub fn a(&self) -> &Mat<f64> {
        &self.a
    }
    /// Input matrix B.
    pub fn b(&self) -> &Mat<f64> {
        &self.b
    }
    /// Output matrix C.
    pub fn c(&self) -> &Mat<f64> {
        &self.c
    }
    /// Feed-through matrix D.
    pub fn d(&self) -> &Mat<f64> {
        &self.d
    }
    /// True when D = 0.
    pub fn is_strictly_proper(&self) -> bool {
        (0..self.d.ncols()).all(|j| (0..self.d.nrows()).all(|i| self.d[(i, j)] == 0.0))
    }

    /// Rows of a matrix, for serialisation.
    pub fn rows(m: &Mat<f64>) -> Vec<Vec<f64>> {
        (0..m.nrows())
            .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
            .collect()
    }

    /// `(A, B, C, D)` as row arrays.
    pub fn to_rows(&self) -> [Vec<Vec<f64>>; 4] {
        [
            Self::rows(&self.a),
            Self::rows(&self.b),
            Self::rows(&self.c),
            Self::rows(&self.d),
        ]
    }

    /// The similarity transform $(T^{-1} A T, T^{-1} B, C T, D)$ for a diagonal $T$ given by
    /// its entries. $G(s)$ is unchanged.
    pub fn diagonal_similarity(&self, t: &[f64]) -> Self {
        let n = self.nstates();
        let a = crate::dense::from_fn(n, n, |i, j| self.a[(i, j)] * t[j] / t[i]);
        let b = crate::dense::from_fn(n, self.ninputs(), |i, j| self.b[(i, j)] / t[i]);
        let c = crate::dense::from_fn(self.noutputs(), n, |i, j| self.c[(i, j)] * t[j]);
        Self {
            a,
            b,
            c,
            d: self.d.clone(),
        }
    }

    /// $I - k\,G$ for a square $G$: $(A, B, -kC, I - kD)$. Used by the OFP test
    /// $\lVert I - 2\rho G\rVert_\infty \le 1$.
    pub fn identity_minus_scaled(&self, k: f64) -> Result<Self> {
        let (m, p) = (self.ninputs(), self.noutputs());
        if m != p {
            return Err(NumericsError::NotSquare("I - kG", m, p));
        }
        let c = crate::dense::from_fn(p, self.nstates(), |i, j| -k * self.c[(i, j)]);
        let d = crate::dense::from_fn(
            p,
            m,
            |i, j| if i == j { 1.0 } else { 0.0 } - k * self.d[(i, j)],
        );
        Self::new(self.a.clone(), self.b.clone(), c, d)
    }
}

/// Builds a matrix from row arrays; `field` names it in errors.
pub fn mat_from_rows(field: &str, rows: &[Vec<f64>], ncols_if_empty: usize) -> Result<Mat<f64>> {
    let nrows = rows.len();
    let ncols = rows.first().map_or(ncols_if_empty, Vec::len);
    for (i, r) in rows.iter().enumerate() {
        if r.len() != ncols {
            return Err(dim(
                field,
                format!(
                    "row {i} has {} entries, row 0 has {ncols} (ragged rows)",
                    r.len()
                ),
            ));
        }
    }
    Ok(crate::dense::from_fn(nrows, ncols, |i, j| rows[i][j]))
}
