//! The d-q port of a model-exchange FMU, linearised at an operating point:
//!
//! $$\dot x = f(x, u),\quad y = g(x, u) \quad\Rightarrow\quad
//!   A = \partial f/\partial x,\ B = \partial f/\partial u,\
//!   C = \partial g/\partial x,\ D = \partial g/\partial u$$
//!
//! at $(x_0, u_0)$ with $f(x_0, u_0) = 0$ (the seed's eq. `compact_deviation`, u = Δi_odq,
//! y = Δv_odq). The operating point is found by Newton's method from the FMU's initial
//! states. Derivatives come from the FMU's directional derivatives when it provides them
//! (and then are checked against finite differences), otherwise from central differences
//! with steps $h_j = \varepsilon^{1/3}\max(1, |z_j|)$ and $h_j/2$, Richardson-extrapolated;
//! the relative difference of the two is the reported *agreement*, and a linearisation
//! whose agreement is worse than [`MAX_DISAGREEMENT`] is refused (the model is not smooth at
//! the point, or the FMU's arithmetic is noisy).
//!
//! A state whose derivative is identically zero at the point (its row of [∂f/∂x ∂f/∂u] and
//! f itself exactly 0: a state the FMU holds, such as the slow states of an inverter in its
//! EMT-time-scale mode) keeps its deviation at 0 for every input, so it is removed from the
//! model: the transfer function is unchanged, and A has no spurious zero eigenvalue.
//!
//! A state on which nothing depends (its column of [∂f/∂x; ∂g/∂x] exactly 0: no derivative
//! and no output reads it), such as a frame angle δ the FMU integrates from its frequency,
//! is a *free integrator*: unobservable at the port and without an equilibrium of its own
//! (δ drifts at the droop frequency's offset). It is removed too — from Newton's method
//! (its derivative need not vanish) and from the model — which leaves the transfer function
//! unchanged; the removal is reported, and refused if the state is read at the operating
//! point after all.

use crate::description::{Description, Type, Variable};
use crate::error::{FmiError, Result};
use crate::host::Instance;
use faer::linalg::solvers::Solve;
use faer::Mat;
use std::collections::BTreeMap;

/// Largest accepted relative difference between the h and h/2 difference quotients.
pub const MAX_DISAGREEMENT: f64 = 1e-6;

/// One signal of a port: an element of a real variable.
#[derive(Clone, Debug)]
pub struct Signal {
    /// The name as given (`i_od`, `u[2]`).
    pub name: String,
    /// The variable.
    pub variable: Variable,
    /// The element (0-based) within the variable.
    pub element: usize,
    /// The variable's number of elements.
    pub size: usize,
}

/// Resolve a signal name, `name` or `name[k]` (1-based, as FMI 3.0 writes array elements).
pub fn signal(
    fmu: &std::path::Path,
    d: &Description,
    name: &str,
    extent: &dyn Fn(u32) -> Option<u64>,
) -> Result<Signal> {
    let bad = |detail: String| FmiError::Value {
        fmu: fmu.to_path_buf(),
        name: name.to_string(),
        detail,
    };
    let (base, index) = match name.strip_suffix(']').and_then(|s| s.split_once('[')) {
        Some((b, k)) => (
            b,
            Some(
                k.parse::<usize>()
                    .ok()
                    .filter(|k| *k >= 1)
                    .ok_or_else(|| bad("the element index must be an integer from 1".into()))?,
            ),
        ),
        None => (name, None),
    };
    let v = d
        .variable(base)
        .ok_or_else(|| bad("the FMU has no such variable".into()))?;
    if v.ty != Type::Real {
        return Err(bad(format!(
            "is a {} variable; a port signal is real",
            v.type_name
        )));
    }
    let size = d
        .size_of(v, extent)
        .ok_or_else(|| bad("its array size does not resolve".into()))?;
    let element = match index {
        None if size == 1 => 0,
        None => {
            return Err(bad(format!(
                "is an array of {size}: name an element, {base}[1] … {base}[{size}]"
            )))
        }
        Some(k) if k <= size => k - 1,
        Some(k) => return Err(bad(format!("element {k} of an array of {size}"))),
    };
    Ok(Signal {
        name: name.to_string(),
        variable: v.clone(),
        element,
        size,
    })
}

/// The current values of the port's input variables (whole arrays), set together.
struct Inputs {
    signals: Vec<Signal>,
    arrays: BTreeMap<u32, (Variable, Vec<f64>)>,
}

impl Inputs {
    fn new(inst: &mut Instance, signals: &[Signal]) -> Result<Inputs> {
        let mut arrays = BTreeMap::new();
        for s in signals {
            if let std::collections::btree_map::Entry::Vacant(e) = arrays.entry(s.variable.vr) {
                let v = inst.get_variable(&s.variable, s.size)?;
                e.insert((s.variable.clone(), v));
            }
        }
        Ok(Inputs {
            signals: signals.to_vec(),
            arrays,
        })
    }
    fn set(&mut self, inst: &mut Instance, u: &[f64]) -> Result<()> {
        for (s, x) in self.signals.iter().zip(u) {
            if let Some((_, a)) = self.arrays.get_mut(&s.variable.vr) {
                a[s.element] = *x;
            }
        }
        for (v, a) in self.arrays.values() {
            inst.set_variable(v, a)?;
        }
        Ok(())
    }
}

/// How the Jacobians were obtained.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Method {
    /// `"directional derivatives"` or `"central differences, Richardson-extrapolated"`.
    pub kind: String,
    /// Relative difference of the two estimates (h against h/2, or directional derivatives
    /// against differences).
    pub agreement: f64,
}

/// A linearised port.
#[derive(Clone, Debug)]
pub struct Linearisation {
    /// A (n×n), B (n×m), C (p×n), D (p×m), as rows.
    pub a: Vec<Vec<f64>>,
    /// B.
    pub b: Vec<Vec<f64>>,
    /// C.
    pub c: Vec<Vec<f64>>,
    /// D.
    pub d: Vec<Vec<f64>>,
    /// Operating point: states.
    pub x0: Vec<f64>,
    /// Operating point: inputs.
    pub u0: Vec<f64>,
    /// Operating point: outputs.
    pub y0: Vec<f64>,
    /// ‖f(x₀, u₀)‖∞ at the operating point.
    pub residual: f64,
    /// Indices (into `x0`) of the held states, removed from A, B, C.
    pub held: Vec<usize>,
    /// Indices (into `x0`) of the free integrators (nothing reads them), removed from
    /// A, B, C and from the operating point's equations.
    pub free_integrators: Vec<usize>,
    /// How the Jacobians were obtained.
    pub method: Method,
}

struct Port<'a> {
    inst: &'a mut Instance,
    inputs: Inputs,
    outputs: Vec<Signal>,
    nx: usize,
}

impl Port<'_> {
    fn fmu(&self) -> std::path::PathBuf {
        self.inst.fmu().path().to_path_buf()
    }
    /// (f(x, u), g(x, u)).
    fn eval(&mut self, x: &[f64], u: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
        if let Some(i) = x.iter().chain(u).position(|v| !v.is_finite()) {
            return Err(FmiError::Computation {
                fmu: self.fmu(),
                detail: format!("a state or input ({i}) is not finite (the FMU's initial state or an operating-point value)"),
            });
        }
        self.inputs.set(self.inst, u)?;
        if self.nx > 0 {
            self.inst.set_states(x)?;
        }
        let f = if self.nx > 0 {
            self.inst.get_derivatives(self.nx)?
        } else {
            Vec::new()
        };
        let mut y = Vec::with_capacity(self.outputs.len());
        for s in &self.outputs {
            y.push(self.inst.get_variable(&s.variable, s.size)?[s.element]);
        }
        if let Some(i) = f.iter().chain(&y).position(|v| !v.is_finite()) {
            return Err(FmiError::Computation {
                fmu: self.fmu(),
                detail: format!(
                    "a derivative or output ({i}) is not finite at the point evaluated"
                ),
            });
        }
        Ok((f, y))
    }

    /// Central-difference Jacobian of (f, g) with respect to z = (x, u), step scale `c`.
    fn differences(&mut self, x: &[f64], u: &[f64], c: f64) -> Result<Mat<f64>> {
        let (nx, nu) = (x.len(), u.len());
        let rows = nx + self.outputs.len();
        let mut j = Mat::<f64>::zeros(rows, nx + nu);
        for k in 0..nx + nu {
            let z = if k < nx { x[k] } else { u[k - nx] };
            let h = c * f64::EPSILON.cbrt() * z.abs().max(1.0);
            let mut plus = (x.to_vec(), u.to_vec());
            let mut minus = (x.to_vec(), u.to_vec());
            if k < nx {
                plus.0[k] += h;
                minus.0[k] -= h;
            } else {
                plus.1[k - nx] += h;
                minus.1[k - nx] -= h;
            }
            let (fp, gp) = self.eval(&plus.0, &plus.1)?;
            let (fm, gm) = self.eval(&minus.0, &minus.1)?;
            let h2 = (if k < nx {
                plus.0[k] - minus.0[k]
            } else {
                plus.1[k - nx] - minus.1[k - nx]
            })
            .max(f64::MIN_POSITIVE);
            for (i, (p, m)) in fp.iter().chain(&gp).zip(fm.iter().chain(&gm)).enumerate() {
                j[(i, k)] = (p - m) / h2;
            }
        }
        Ok(j)
    }
}

fn max_abs(m: &Mat<f64>) -> f64 {
    let mut s: f64 = 0.0;
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            s = s.max(m[(i, j)].abs());
        }
    }
    s
}

fn rel_diff(a: &Mat<f64>, b: &Mat<f64>) -> f64 {
    let d = a - b;
    max_abs(&d) / max_abs(a).max(f64::MIN_POSITIVE)
}

/// Linearise the port of an instance in continuous-time mode: inputs `inputs` held at `u0`,
/// outputs `outputs`. `directional` uses the FMU's directional derivatives (it must provide
/// them, with scalar states).
pub fn linearise(
    inst: &mut Instance,
    inputs: &[Signal],
    outputs: &[Signal],
    u0: &[f64],
    directional: bool,
) -> Result<Linearisation> {
    let nx = inst.number_of_states()?;
    let fmu = inst.fmu().path().to_path_buf();
    let inputs_state = Inputs::new(inst, inputs)?;
    let x_init = if nx > 0 {
        inst.get_states(nx)?
    } else {
        Vec::new()
    };
    let mut port = Port {
        inst,
        inputs: inputs_state,
        outputs: outputs.to_vec(),
        nx,
    };
    // Held states: identically zero derivative (see the module documentation).
    // Free integrators: nothing reads them (see the module documentation).
    let (held, free_integrators): (Vec<usize>, Vec<usize>) = if nx == 0 {
        (Vec::new(), Vec::new())
    } else {
        let (f, _) = port.eval(&x_init, u0)?;
        let j = port.differences(&x_init, u0, 1.0)?;
        let held: Vec<usize> = (0..nx)
            .filter(|&i| f[i] == 0.0 && (0..j.ncols()).all(|k| j[(i, k)] == 0.0))
            .collect();
        let unread: Vec<usize> = (0..nx)
            .filter(|&k| !held.contains(&k) && (0..j.nrows()).all(|i| j[(i, k)] == 0.0))
            .collect();
        (held, unread)
    };
    let free: Vec<usize> = (0..nx)
        .filter(|i| !held.contains(i) && !free_integrators.contains(i))
        .collect();
    let nf = free.len();
    // Newton's method on the free states' f(x, u0) = 0.
    let mut x = x_init;
    let mut converged = nf == 0;
    for iteration in 0..50 {
        if nf == 0 {
            break;
        }
        let (f, _) = port.eval(&x, u0)?;
        let j = port.differences(&x, u0, 1.0)?;
        let a = Mat::<f64>::from_fn(nf, nf, |r, c| j[(free[r], free[c])]);
        let rhs = Mat::<f64>::from_fn(nf, 1, |r, _| -f[free[r]]);
        let dx = a.partial_piv_lu().solve(&rhs);
        if (0..nf).any(|i| !dx[(i, 0)].is_finite()) {
            return Err(FmiError::Computation {
                fmu,
                detail: format!(
                    "Newton's method for the operating point met a singular Jacobian at iteration {}: the FMU has no isolated steady state at the inputs {u0:?} (check --operating-point: a current-fed inverter needs the current its grid takes), or it has a free integrator, such as a frame angle, which belongs outside the d-q port",
                    iteration + 1
                ),
            });
        }
        let scale = x.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let step = (0..nf).fold(0.0f64, |m, i| m.max(dx[(i, 0)].abs()));
        for (r, &i) in free.iter().enumerate() {
            x[i] += dx[(r, 0)];
        }
        if step <= 1e-12 * scale {
            converged = true;
            break;
        }
    }
    let (f0, y0) = port.eval(&x, u0)?;
    // A free integrator's derivative need not vanish: the residual is the others'.
    let residual = free
        .iter()
        .chain(&held)
        .fold(0.0f64, |m, &i| m.max(f0[i].abs()));
    if !converged {
        return Err(FmiError::Computation {
            fmu,
            detail: format!("Newton's method found no operating point in 50 iterations (residual {residual:.3e})"),
        });
    }
    let j1 = port.differences(&x, u0, 1.0)?;
    let j2 = port.differences(&x, u0, 0.5)?;
    // Richardson: the central difference's error is O(h²).
    let jr = Mat::<f64>::from_fn(j1.nrows(), j1.ncols(), |i, k| {
        (4.0 * j2[(i, k)] - j1[(i, k)]) / 3.0
    });
    let fd_agreement = rel_diff(&j2, &j1);
    let (j, method) = if directional {
        let jd = directional_jacobian(&mut port, &x, u0)?;
        let agreement = rel_diff(&jd, &jr);
        (
            jd,
            Method {
                kind: "directional derivatives (checked against central differences)".into(),
                agreement,
            },
        )
    } else {
        (
            jr,
            Method {
                kind: "central differences at h and h/2, Richardson-extrapolated".into(),
                agreement: fd_agreement,
            },
        )
    };
    if !(method.agreement <= MAX_DISAGREEMENT) {
        return Err(FmiError::Computation {
            fmu,
            detail: format!(
                "the linearisation is not reliable: {} disagree by {:.2e} (relative), more than {MAX_DISAGREEMENT:.0e}",
                if directional { "directional derivatives and differences" } else { "the h and h/2 differences" },
                method.agreement
            ),
        });
    }
    if let Some(&k) = free_integrators
        .iter()
        .find(|&&k| (0..j.nrows()).any(|i| j[(i, k)] != 0.0))
    {
        return Err(FmiError::Computation {
            fmu,
            detail: format!(
                "continuous state {} looked like a free integrator (nothing read it at the FMU's initial state) but is read at the operating point: the model is not the same everywhere",
                k + 1
            ),
        });
    }
    let nu = u0.len();
    let p = outputs.len();
    // Rows and columns: the free states, then the outputs / inputs.
    let rows_y: Vec<usize> = (nx..nx + p).collect();
    let cols_u: Vec<usize> = (nx..nx + nu).collect();
    let pick = |rows: &[usize], cols: &[usize]| -> Vec<Vec<f64>> {
        rows.iter()
            .map(|&i| cols.iter().map(|&k| j[(i, k)]).collect())
            .collect()
    };
    Ok(Linearisation {
        a: pick(&free, &free),
        b: pick(&free, &cols_u),
        c: pick(&rows_y, &free),
        d: pick(&rows_y, &cols_u),
        held,
        free_integrators,
        x0: x,
        u0: u0.to_vec(),
        y0,
        residual,
        method,
    })
}

/// The Jacobian of (f, g) by the FMU's directional derivatives, one seed per state and
/// input. Needs scalar states, inputs and outputs (value references one-to-one with the
/// vector elements).
fn directional_jacobian(port: &mut Port, x: &[f64], u: &[f64]) -> Result<Mat<f64>> {
    let d = port.inst.fmu().description.clone();
    let fmu = port.fmu();
    let scalar = |what: &str, ok: bool| {
        if ok {
            Ok(())
        } else {
            Err(FmiError::Unsupported {
                fmu: fmu.clone(),
                detail: format!(
                    "directional derivatives need scalar {what}; use finite differences"
                ),
            })
        }
    };
    let der: Vec<u32> = d.derivatives.clone();
    scalar(
        "states",
        der.len() == x.len()
            && der
                .iter()
                .all(|vr| d.derivative(*vr).is_some_and(|v| v.dimensions.is_empty())),
    )?;
    let states: Vec<u32> = der
        .iter()
        .filter_map(|vr| d.derivative(*vr).and_then(|v| v.derivative_of))
        .collect();
    scalar("inputs", port.inputs.signals.iter().all(|s| s.size == 1))?;
    scalar("outputs", port.outputs.iter().all(|s| s.size == 1))?;
    let unknowns: Vec<u32> = der
        .iter()
        .copied()
        .chain(port.outputs.iter().map(|s| s.variable.vr))
        .collect();
    let knowns: Vec<u32> = states
        .iter()
        .copied()
        .chain(port.inputs.signals.iter().map(|s| s.variable.vr))
        .collect();
    port.eval(x, u)?;
    let mut j = Mat::<f64>::zeros(unknowns.len(), knowns.len());
    for k in 0..knowns.len() {
        let col = port
            .inst
            .directional_derivative(&unknowns, &knowns[k..=k], &[1.0])?;
        for (i, v) in col.iter().enumerate() {
            j[(i, k)] = *v;
        }
    }
    Ok(j)
}
