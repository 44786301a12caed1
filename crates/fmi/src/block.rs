//! An inverter FMU as a block of a simulator's d-q model: the d-q port
//! (`specs/formats/fmu-port.md`) of a model-exchange instance kept alive in its worker,
//! evaluated where the simulator asks:
//!
//! $$\dot x = f(x, u),\quad y = (v_{od}, v_{oq}, \omega) = g(x),\quad u = i_{odq}$$
//!
//! The outputs may not depend on the inputs directly (the seed's Δv_odq = CΔx: no
//! feedthrough), which is checked at the start. Tangents (for a simulator's forward-mode
//! Jacobians) come from the block's [`LocalJacobian`] at the point, fetched in one
//! exchange: the FMU's directional derivatives when it provides them, otherwise central
//! differences (relative accuracy about ε^{2/3} ≈ 4e-11).
//!
//! Every evaluation is one exchange with the worker ([`crate::protocol::Request::Batch`]).
//!
//! [`CoSimBlock`] is the same port stepped by co-simulation, for a simulator that couples
//! the FMU at communication points (the EMT mode): inputs held over a step, outputs read at
//! its end, one exchange per step.

use crate::description::{Type, Variable};
use crate::host::{Fmu, Instance, Options, Worker};
use crate::port::{check_dq_port, start_model_exchange, state_names, Assignments, Port};
use crate::protocol::{to_bits, Request};
use crate::{FmiError, Result};
use std::path::Path;

/// The block's outputs, in this order.
pub const BLOCK_OUTPUTS: [&str; 3] = ["v_od", "v_oq", "omega"];

/// The scalar real variable `name` of `d`, if it has one.
fn scalar_real<'d>(d: &'d crate::Description, name: &str) -> Option<&'d Variable> {
    d.variable(name)
        .filter(|v| v.dimensions.is_empty() && v.ty == Type::Real)
}

/// A live d-q port block.
pub struct DqBlock {
    inst: Instance,
    /// Names of the FMU's continuous states.
    pub states: Vec<String>,
    /// Its states after initialisation at zero input current.
    pub x0: Vec<f64>,
    /// Whether tangents come from the FMU's directional derivatives.
    pub directional: bool,
    state_vrs: Vec<u32>,
    derivative_vrs: Vec<u32>,
    input_vrs: [u32; 2],
    output_vrs: [u32; 3],
}

impl DqBlock {
    /// Open the FMU at `path`, set `set`, initialise it at zero input current.
    pub fn open(
        path: &Path,
        set: &[(String, Vec<f64>)],
        worker: &Worker,
        options: Options,
    ) -> Result<DqBlock> {
        let fmu = Fmu::open(path)?;
        let d = &fmu.description;
        let set = Assignments::check(path, d, set)?;
        let inputs: Vec<String> = crate::port::DQ_INPUTS.map(String::from).to_vec();
        let outputs: Vec<String> = BLOCK_OUTPUTS.map(String::from).to_vec();
        let mut lacks = check_dq_port(d, &inputs, &outputs, &set.extents);
        let scalar = |name: &str| scalar_real(d, name);
        for n in inputs.iter().chain(&outputs) {
            if d.variable(n).is_some() && scalar(n).is_none() {
                lacks.push(format!("{n:?} is not a scalar real"));
            }
        }
        options.check_states(path, d.derivatives.len(), "modelDescription.xml declares")?;
        let states: Vec<u32> = d
            .derivatives
            .iter()
            .filter_map(|vr| d.derivative(*vr).and_then(|v| v.derivative_of))
            .collect();
        if states.len() != d.derivatives.len()
            || d.derivatives
                .iter()
                .any(|vr| d.derivative(*vr).is_none_or(|v| !v.dimensions.is_empty()))
        {
            lacks.push("its continuous states are not all scalar reals with a declared derivative (a block needs them one to one)".into());
        }
        if !lacks.is_empty() {
            return Err(FmiError::Port {
                fmu: path.to_path_buf(),
                port: "d-q block (i_od, i_oq in; v_od, v_oq, omega out)".into(),
                lacks,
            });
        }
        let vr = |n: &str| scalar(n).map_or(0, |v| v.vr);
        let input_vars: Vec<(&Variable, f64)> = inputs
            .iter()
            .filter_map(|n| scalar(n))
            .map(|v| (v, 0.0))
            .collect();
        let inst = start_model_exchange(&fmu, &set, &input_vars, worker, options)?;
        let directional = d
            .model_exchange
            .as_ref()
            .is_some_and(|m| m.provides_directional_derivatives);
        let n = d.derivatives.len();
        let mut block = DqBlock {
            inst,
            states: state_names(d, &|vr| set.extents.get(&vr).copied(), n),
            x0: Vec::new(),
            directional,
            state_vrs: states,
            derivative_vrs: d.derivatives.clone(),
            input_vrs: [vr("i_od"), vr("i_oq")],
            output_vrs: [vr("v_od"), vr("v_oq"), vr("omega")],
        };
        block.x0 = block.inst.get_states(n)?;
        block.check_no_feedthrough()?;
        Ok(block)
    }

    /// The FMU file.
    pub fn path(&self) -> &Path {
        self.inst.fmu().path()
    }

    /// SHA-256 of the FMU's bytes.
    pub fn sha256(&self) -> String {
        self.inst.fmu().sha256().to_string()
    }

    /// Number of continuous states.
    pub fn n(&self) -> usize {
        self.state_vrs.len()
    }

    fn set_point(&self, x: &[f64], u: Option<[f64; 2]>) -> Vec<Request> {
        let mut calls = Vec::new();
        if !x.is_empty() {
            calls.push(Request::SetStates { x: to_bits(x) });
        }
        if let Some(u) = u {
            calls.push(Request::SetReal {
                vrs: self.input_vrs.to_vec(),
                values: to_bits(&u),
            });
        }
        calls
    }

    fn finite(&self, what: &str, v: &[f64]) -> Result<()> {
        match v.iter().position(|y| !y.is_finite()) {
            None => Ok(()),
            Some(i) => Err(FmiError::Computation {
                fmu: self.path().to_path_buf(),
                detail: format!("{what} {i} is not finite"),
            }),
        }
    }

    /// y = g(x): v_od, v_oq, ω.
    pub fn outputs(&mut self, x: &[f64]) -> Result<[f64; 3]> {
        self.finite("state", x)?;
        let mut calls = self.set_point(x, None);
        calls.push(Request::GetReal {
            vrs: self.output_vrs.to_vec(),
            count: 3,
        });
        let y = self.inst.batch(calls, 3)?;
        self.finite("output", &y)?;
        Ok([y[0], y[1], y[2]])
    }

    /// [`DqBlock::outputs`] at many states in one exchange: the request, written (the
    /// FMU works while the caller goes on), and [`DqBlock::outputs_receive`] its outputs.
    pub fn outputs_send(&mut self, xs: &[&[f64]]) -> Result<crate::host::Sent> {
        let mut calls = Vec::with_capacity(2 * xs.len());
        for x in xs {
            self.finite("state", x)?;
            calls.extend(self.set_point(x, None));
            calls.push(Request::GetReal {
                vrs: self.output_vrs.to_vec(),
                count: 3,
            });
        }
        self.inst.batch_send(calls, 3 * xs.len())
    }

    /// The outputs of an [`DqBlock::outputs_send`], in its order.
    pub fn outputs_receive(&mut self, sent: crate::host::Sent) -> Result<Vec<[f64; 3]>> {
        let y = self.inst.batch_receive(sent)?;
        self.finite("output", &y)?;
        Ok(y.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
    }

    /// ẋ = f(x, u).
    pub fn derivatives(&mut self, x: &[f64], u: [f64; 2]) -> Result<Vec<f64>> {
        self.finite("state", x)?;
        self.finite("input", &u)?;
        let n = self.n();
        let mut calls = self.set_point(x, Some(u));
        if n > 0 {
            calls.push(Request::GetDerivatives { n });
        }
        let f = self.inst.batch(calls, n)?;
        self.finite("derivative", &f)?;
        Ok(f)
    }

    /// The port's Jacobian at (x, u) in one exchange: the FMU's directional derivatives
    /// along each state and input (one call each, batched), or central differences with
    /// steps h_j = ε^{1/3} max(1, |z_j|) (every perturbed evaluation batched).
    pub fn jacobian(&mut self, x: &[f64], u: [f64; 2]) -> Result<LocalJacobian> {
        self.finite("state", x)?;
        self.finite("input", &u)?;
        let n = self.n();
        let (rows, cols) = (n + 3, n + 2);
        let mut j = vec![0.0; rows * cols];
        if self.directional {
            let unknowns: Vec<u32> = self
                .derivative_vrs
                .iter()
                .chain(&self.output_vrs)
                .copied()
                .collect();
            let knowns: Vec<u32> = self
                .state_vrs
                .iter()
                .chain(&self.input_vrs)
                .copied()
                .collect();
            let mut calls = self.set_point(x, Some(u));
            for k in &knowns {
                calls.push(Request::DirectionalDerivative {
                    unknowns: unknowns.clone(),
                    knowns: vec![*k],
                    seed: to_bits(&[1.0]),
                });
            }
            let t = self.inst.batch(calls, rows * cols)?;
            self.finite("directional derivative", &t)?;
            for c in 0..cols {
                for r in 0..rows {
                    j[r * cols + c] = t[c * rows + r];
                }
            }
        } else {
            let z: Vec<f64> = x.iter().chain(&u).copied().collect();
            let hs: Vec<f64> = z
                .iter()
                .map(|v| f64::EPSILON.cbrt() * v.abs().max(1.0))
                .collect();
            let mut calls = Vec::new();
            for c in 0..cols {
                for sign in [1.0, -1.0] {
                    let mut zp = z.clone();
                    zp[c] += sign * hs[c];
                    calls.extend(self.set_point(&zp[..n], Some([zp[n], zp[n + 1]])));
                    if n > 0 {
                        calls.push(Request::GetDerivatives { n });
                    }
                    calls.push(Request::GetReal {
                        vrs: self.output_vrs.to_vec(),
                        count: 3,
                    });
                }
            }
            let v = self.inst.batch(calls, 2 * cols * rows)?;
            self.finite("derivative or output", &v)?;
            for c in 0..cols {
                let (plus, minus) = (&v[2 * c * rows..], &v[(2 * c + 1) * rows..]);
                for r in 0..rows {
                    j[r * cols + c] = (plus[r] - minus[r]) / (2.0 * hs[c]);
                }
            }
        }
        Ok(LocalJacobian { n, j })
    }

    /// The outputs must not move with the inputs (no feedthrough): ∂g/∂u at x0 below 1e-9
    /// of the outputs' scale per ampere. And no state may be held (its derivative's row of
    /// the Jacobian zero: an FMU in its EMT-time-scale mode): a simulator integrates the
    /// whole dynamics, and a held state makes its steady state singular.
    fn check_no_feedthrough(&mut self) -> Result<()> {
        let x = self.x0.clone();
        let y = self.outputs(&x)?;
        let scale = y.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let jac = self.jacobian(&x, [0.0; 2])?;
        for k in 0..2 {
            for (i, name) in BLOCK_OUTPUTS.iter().enumerate() {
                let d = jac.output_by_input(i, k);
                if !(d.abs() <= 1e-9 * scale) {
                    return Err(FmiError::Port {
                        fmu: self.path().to_path_buf(),
                        port: "d-q block".into(),
                        lacks: vec![format!(
                            "{name} moves with {} directly (∂ = {d:.3e}): the port's voltage must be a state's, v_odq = C x, with no feedthrough",
                            crate::port::DQ_INPUTS[k],
                        )],
                    });
                }
            }
        }
        let n = self.n();
        let held: Vec<String> = (0..n)
            .filter(|&r| (0..n + 2).all(|c| jac.at(r, c) == 0.0))
            .map(|r| {
                sei_io::text::line(self.states.get(r).map_or("?", |s| s.as_str())).into_owned()
            })
            .collect();
        if !held.is_empty() {
            return Err(FmiError::Port {
                fmu: self.path().to_path_buf(),
                port: "d-q block".into(),
                lacks: vec![format!(
                    "its states {} are held (their derivatives move with no state and no input): a scenario integrates the inverter's whole dynamics; release the hold (the exported FMUs: emt_time_scale = 0)",
                    held.join(", ")
                )],
            });
        }
        Ok(())
    }
}

/// The Jacobian of a d-q block at a point: rows ẋ (n) then the outputs (3), columns the
/// states (n) then the inputs (2), row-major. The default is that of a block without
/// states.
#[derive(Clone, Debug, Default)]
pub struct LocalJacobian {
    n: usize,
    j: Vec<f64>,
}

impl LocalJacobian {
    fn at(&self, r: usize, c: usize) -> f64 {
        self.j[r * (self.n + 2) + c]
    }

    /// ∂g_i/∂u_k.
    fn output_by_input(&self, i: usize, k: usize) -> f64 {
        self.at(self.n + i, self.n + k)
    }

    /// dy = (∂g/∂x) dx (the outputs do not depend on the inputs).
    pub fn outputs_tangent(&self, dx: &[f64]) -> [f64; 3] {
        [0, 1, 2].map(|i| (0..self.n).map(|c| self.at(self.n + i, c) * dx[c]).sum())
    }

    /// df = (∂f/∂x) dx + (∂f/∂u) du.
    pub fn derivatives_tangent(&self, dx: &[f64], du: [f64; 2]) -> Vec<f64> {
        (0..self.n)
            .map(|r| {
                (0..self.n).map(|c| self.at(r, c) * dx[c]).sum::<f64>()
                    + self.at(r, self.n) * du[0]
                    + self.at(r, self.n + 1) * du[1]
            })
            .collect()
    }
}

/// An inverter FMU's port in co-simulation ([`Port::Dq`] or [`Port::Abc`]): `step` holds
/// the inputs over [t, t + h] and returns the outputs at its end: (v_od, v_oq, ω) on the
/// d-q port, (v_a, v_b, v_c, ω) on the three-phase port, or (v_a, v_b, v_c) where a
/// three-phase FMU has no `omega` (as many EMT tools' exports: the host estimates the
/// frequency from v_abc).
pub struct CoSimBlock {
    inst: Instance,
    /// The port.
    pub port: Port,
    /// Whether the outputs end with `omega` (always on the d-q port).
    pub has_omega: bool,
    input_vrs: Vec<u32>,
    output_vrs: Vec<u32>,
    output_names: Vec<&'static str>,
}

impl CoSimBlock {
    /// Open the FMU at `path` for co-simulation on its port ([`Port::of`]), set `set`,
    /// initialise it at t = `start` with the inputs `u` (the port's inputs, in order).
    pub fn open(
        path: &Path,
        set: &[(String, Vec<f64>)],
        u: &[f64],
        start: f64,
        worker: &Worker,
        options: Options,
    ) -> Result<CoSimBlock> {
        let fmu = Fmu::open(path)?;
        let d = &fmu.description;
        let port = Port::of(d);
        let set = Assignments::check(path, d, set)?;
        let scalar = |name: &str| scalar_real(d, name);
        let mut lacks = Vec::new();
        if d.co_simulation.is_none() {
            lacks.push("no <CoSimulation> interface: the EMT mode steps the FMU".to_string());
        }
        // The d-q port's frame is the FMU's own: only it can say how fast it turns.
        let has_omega = port == Port::Dq || scalar("omega").is_some();
        let omega: &[&str] = if has_omega { &["omega"] } else { &[] };
        let required = port.inputs().iter().chain(port.outputs()).chain(omega);
        for n in required {
            if scalar(n).is_none() {
                lacks.push(format!("no scalar real {n:?}"));
            }
        }
        if u.len() != port.inputs().len() {
            lacks.push(format!(
                "{} input values for {} inputs",
                u.len(),
                port.inputs().len()
            ));
        }
        if !lacks.is_empty() {
            return Err(FmiError::Port {
                fmu: path.to_path_buf(),
                port: format!("{} port, co-simulation", port.name()),
                lacks,
            });
        }
        let vr = |n: &str| scalar(n).map_or(0, |v| v.vr);
        let mut inst = fmu.instantiate(crate::Interface::CoSimulation, worker, options)?;
        set.apply(&mut inst)?;
        let input_vrs: Vec<u32> = port.inputs().iter().map(|n| vr(n)).collect();
        inst.set_real(&input_vrs, u)?;
        inst.setup(start, None, None)?;
        inst.enter_initialization()?;
        inst.exit_initialization()?;
        let mut output_names: Vec<&'static str> = port.outputs().to_vec();
        if has_omega {
            output_names.push("omega");
        }
        Ok(CoSimBlock {
            inst,
            port,
            has_omega,
            input_vrs,
            output_vrs: output_names.iter().map(|n| vr(n)).collect(),
            output_names,
        })
    }

    /// The FMU file.
    pub fn path(&self) -> &Path {
        self.inst.fmu().path()
    }

    /// The outputs now.
    pub fn outputs(&mut self) -> Result<Vec<f64>> {
        self.inst.get_real(&self.output_vrs, self.output_vrs.len())
    }

    /// One communication step from t to t + h with the inputs `u` held; the outputs at
    /// t + h.
    pub fn step(&mut self, t: f64, h: f64, u: &[f64]) -> Result<Vec<f64>> {
        let sent = self.step_send(t, h, u)?;
        self.step_receive(sent, t + h)
    }

    /// [`CoSimBlock::step`]'s request, written: the FMU steps while the caller goes on
    /// (to other FMUs' requests), and [`CoSimBlock::step_receive`] reads the outputs.
    pub fn step_send(&mut self, t: f64, h: f64, u: &[f64]) -> Result<crate::host::Sent> {
        if let Some(i) = u.iter().position(|v| !v.is_finite()) {
            return Err(FmiError::Computation {
                fmu: self.path().to_path_buf(),
                detail: format!(
                    "input {} is not finite at t = {t}",
                    self.port.inputs().get(i).unwrap_or(&"?")
                ),
            });
        }
        let calls = vec![
            Request::SetReal {
                vrs: self.input_vrs.clone(),
                values: to_bits(u),
            },
            Request::DoStep { t, h },
            Request::GetReal {
                vrs: self.output_vrs.clone(),
                count: self.output_vrs.len(),
            },
        ];
        let n = self.output_vrs.len();
        self.inst.batch_send(calls, n)
    }

    /// The outputs at `t_end` of the step `sent` requested.
    pub fn step_receive(&mut self, sent: crate::host::Sent, t_end: f64) -> Result<Vec<f64>> {
        let y = self.inst.batch_receive(sent)?;
        if let Some(i) = y.iter().position(|v| !v.is_finite()) {
            return Err(FmiError::Computation {
                fmu: self.path().to_path_buf(),
                detail: format!(
                    "output {} is not finite at t = {t_end}",
                    self.output_names.get(i).unwrap_or(&"?")
                ),
            });
        }
        Ok(y)
    }
}
