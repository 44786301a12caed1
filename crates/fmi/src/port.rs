//! The d-q port convention (`specs/formats/fmu-port.md`) and the manufacturer's operation
//! on it: an FMU's variables set, the port linearised at its operating point.
//!
//! The d-q port: real inputs Δi_odq (default names `i_od`, `i_oq`; current **into** the
//! IBR, in the IBR's own d-q frame, amplitude-invariant, A), real outputs v_odq (`v_od`,
//! `v_oq`, V), model exchange. Other names may be mapped with `--inputs`/`--outputs`.

use crate::description::{Description, Interface, Type};
use crate::error::{FmiError, Result};
use crate::host::{Fmu, Options, Worker};
use crate::linearise::{linearise, signal, Linearisation};
use std::collections::HashMap;
use std::path::Path;

/// The default d-q port: inputs and outputs.
pub const DQ_INPUTS: [&str; 2] = ["i_od", "i_oq"];
/// The default d-q port outputs.
pub const DQ_OUTPUTS: [&str; 2] = ["v_od", "v_oq"];

/// The three-phase port's inputs: the terminal currents into the inverter (A).
pub const ABC_INPUTS: [&str; 3] = ["i_a", "i_b", "i_c"];
/// The three-phase port's outputs: the terminal voltages (V).
pub const ABC_OUTPUTS: [&str; 3] = ["v_a", "v_b", "v_c"];

/// The port an inverter FMU offers to a simulator (`specs/formats/fmu-port.md`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Port {
    /// [`DQ_INPUTS`] in, [`DQ_OUTPUTS`] and `omega` out.
    Dq,
    /// [`ABC_INPUTS`] in, [`ABC_OUTPUTS`] out (and `omega`, if declared).
    Abc,
}

impl Port {
    /// The port `d` declares: three-phase if it has an `i_a` and no `i_od`.
    pub fn of(d: &Description) -> Port {
        if d.variable("i_a").is_some() && d.variable("i_od").is_none() {
            Port::Abc
        } else {
            Port::Dq
        }
    }
    /// The input names.
    pub fn inputs(self) -> &'static [&'static str] {
        match self {
            Port::Dq => &DQ_INPUTS,
            Port::Abc => &ABC_INPUTS,
        }
    }
    /// The output names, `omega` aside.
    pub fn outputs(self) -> &'static [&'static str] {
        match self {
            Port::Dq => &DQ_OUTPUTS,
            Port::Abc => &ABC_OUTPUTS,
        }
    }
    /// How messages name it.
    pub fn name(self) -> &'static str {
        match self {
            Port::Dq => "d-q",
            Port::Abc => "three-phase",
        }
    }
}

/// A command-line assignment `name=value` that does not parse.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum AssignmentError {
    /// No `=`.
    #[error("{0:?}: expected name=value")]
    NoEquals(String),
    /// Nothing before `=`.
    #[error("{0:?}: the name is empty")]
    EmptyName(String),
    /// A value that is not a finite number.
    #[error("{name}: {value:?} is not a finite number")]
    NotANumber { name: String, value: String },
    /// Nothing after `=`.
    #[error("{0}: no value")]
    NoValue(String),
}

/// An assignment `name=value` or `name=v1 v2 …` (commas or spaces; arrays row-major).
pub fn parse_assignment(s: &str) -> std::result::Result<(String, Vec<f64>), AssignmentError> {
    let shown = |t: &str| sei_io::text::line(t).to_string();
    let (name, vals) = s
        .split_once('=')
        .ok_or_else(|| AssignmentError::NoEquals(shown(s)))?;
    let name = name.trim();
    if name.is_empty() {
        return Err(AssignmentError::EmptyName(shown(s)));
    }
    let values = vals
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|t| !t.is_empty())
        .map(|t| {
            t.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| AssignmentError::NotANumber {
                    name: name.to_string(),
                    value: shown(t),
                })
        })
        .collect::<std::result::Result<Vec<_>, _>>()?;
    if values.is_empty() {
        return Err(AssignmentError::NoValue(name.to_string()));
    }
    Ok((name.to_string(), values))
}

/// What the manufacturer asks of `gain-cert model --fmu`.
#[derive(Clone, Debug, Default)]
pub struct PortRequest {
    /// Variables to set before initialisation (`--set`).
    pub set: Vec<(String, Vec<f64>)>,
    /// Input values at the operating point (`--operating-point`); others keep their start.
    pub operating_point: Vec<(String, f64)>,
    /// Input signals (default [`DQ_INPUTS`]).
    pub inputs: Vec<String>,
    /// Output signals (default [`DQ_OUTPUTS`]).
    pub outputs: Vec<String>,
}

/// The linearised port of an FMU, with what identifies it.
#[derive(Clone, Debug)]
pub struct PortModel {
    /// The linearisation.
    pub lin: Linearisation,
    /// State names (the variables the derivatives are of; array elements `x[k]`) of the
    /// model: without the held states and free integrators.
    pub states: Vec<String>,
    /// The names of all the FMU's continuous states, in its order (`lin.held` and
    /// `lin.free_integrators` index them).
    pub all_states: Vec<String>,
    /// Input names.
    pub inputs: Vec<String>,
    /// Output names.
    pub outputs: Vec<String>,
    /// SHA-256 of the FMU file (hex).
    pub fmu_sha256: String,
    /// `modelName`.
    pub model_name: String,
    /// `"2.0"` or `"3.0"`.
    pub fmi_version: &'static str,
}

fn starts(d: &Description) -> HashMap<u32, u64> {
    d.variables
        .iter()
        .filter(|v| v.ty == Type::Integer)
        .filter_map(|v| Some((v.vr, v.start.as_deref()?.trim().parse::<u64>().ok()?)))
        .collect()
}

/// What `fmu` lacks for the d-q port with these signal names (empty: nothing).
pub fn check_dq_port(
    d: &Description,
    inputs: &[String],
    outputs: &[String],
    extents: &HashMap<u32, u64>,
) -> Vec<String> {
    let mut lacks = Vec::new();
    if Port::of(d) == Port::Abc {
        lacks.push("it has the three-phase port (i_a, i_b, i_c in; v_a, v_b, v_c out), which a scenario co-simulates in the EMT mode; the gain is defined on the d-q port, in the inverter's own frame, which a three-phase port does not expose".to_string());
    }
    if d.model_exchange.is_none() {
        lacks.push("no <ModelExchange> interface: linearisation integrates nothing but needs the derivatives, which only model exchange exposes".to_string());
    }
    let ext = |vr: u32| extents.get(&vr).copied();
    for (names, causality, role) in [(inputs, "input", "input"), (outputs, "output", "output")] {
        for n in names {
            let base = n.split('[').next().unwrap_or(n);
            match d.variable(base) {
                None => lacks.push(format!(
                    "no variable {:?} (the port's {role})",
                    sei_io::text::line(n)
                )),
                Some(v) => {
                    if v.ty != Type::Real {
                        lacks.push(format!(
                            "{:?} is {}, not a real",
                            sei_io::text::line(n),
                            v.type_name
                        ));
                    }
                    if v.causality != causality {
                        lacks.push(format!(
                            "{:?} has causality {:?}, not {causality:?}",
                            sei_io::text::line(n),
                            sei_io::text::line(&v.causality)
                        ));
                    }
                    if d.size_of(v, &ext).is_none() {
                        lacks.push(format!(
                            "{:?}: array size does not resolve",
                            sei_io::text::line(n)
                        ));
                    }
                }
            }
        }
    }
    lacks
}

/// Variables to set before initialisation (`--set`, a manifest's `black_box_overrides`),
/// checked against the model description: the variable exists, is a parameter or an
/// input, and gets one value per element; integer values size the arrays after them.
#[derive(Clone, Debug)]
pub struct Assignments {
    /// The variables and their values, in the order given.
    pub list: Vec<(crate::description::Variable, Vec<f64>)>,
    /// Integer parameters' values (starts, then the assignments) by value reference.
    pub extents: HashMap<u32, u64>,
}

impl Assignments {
    /// Check `set` against `d` (the FMU `path` names errors).
    pub fn check(path: &Path, d: &Description, set: &[(String, Vec<f64>)]) -> Result<Assignments> {
        let value_err = |name: &str, detail: String| FmiError::Value {
            fmu: path.to_path_buf(),
            name: name.to_string(),
            detail,
        };
        let mut extents = starts(d);
        let mut list = Vec::new();
        for (name, values) in set {
            let v = d
                .variable(name)
                .ok_or_else(|| value_err(name, "the FMU has no such variable".into()))?;
            if !matches!(
                v.causality.as_str(),
                "parameter" | "structuralParameter" | "input"
            ) {
                return Err(value_err(
                    name,
                    format!(
                        "has causality {:?}: only parameters and inputs are set",
                        sei_io::text::line(&v.causality)
                    ),
                ));
            }
            if v.ty == Type::Integer
                && values.len() == 1
                && values[0] >= 0.0
                && values[0].fract() == 0.0
            {
                extents.insert(v.vr, values[0] as u64);
            }
            list.push((v.clone(), values.clone()));
        }
        let ext = |vr: u32| extents.get(&vr).copied();
        for (v, values) in &list {
            let n = d
                .size_of(v, &ext)
                .ok_or_else(|| value_err(&v.name, "its array size does not resolve".into()))?;
            if n != values.len() {
                return Err(value_err(
                    &v.name,
                    format!("has {n} elements, {} values given", values.len()),
                ));
            }
        }
        Ok(Assignments { list, extents })
    }

    /// Set them on an instantiated FMU: structural parameters first (FMI 3.0: in
    /// configuration mode), since they size the arrays set after them.
    pub fn apply(&self, inst: &mut crate::host::Instance) -> Result<()> {
        let (structural, rest): (Vec<_>, Vec<_>) = self
            .list
            .iter()
            .partition(|(v, _)| v.causality == "structuralParameter");
        if !structural.is_empty() {
            inst.configuration(true)?;
            for (v, values) in &structural {
                inst.set_variable(v, values)?;
            }
            inst.configuration(false)?;
        }
        for (v, values) in rest {
            inst.set_variable(v, values)?;
        }
        Ok(())
    }
}

/// Open an FMU, set its variables, initialise it, and linearise its port at the operating
/// point.
pub fn linear_port(
    path: &Path,
    req: &PortRequest,
    worker: &Worker,
    options: Options,
) -> Result<PortModel> {
    let fmu = Fmu::open(path)?;
    let d = &fmu.description;
    // FMI 2.0 declares its states: refused before a worker starts (3.0's count is the
    // FMU's answer, checked as it comes).
    options.check_states(path, d.derivatives.len(), "modelDescription.xml declares")?;
    let value_err = |name: &str, detail: String| FmiError::Value {
        fmu: path.to_path_buf(),
        name: name.to_string(),
        detail,
    };
    let inputs: Vec<String> = if req.inputs.is_empty() {
        DQ_INPUTS.iter().map(|s| s.to_string()).collect()
    } else {
        req.inputs.clone()
    };
    let outputs: Vec<String> = if req.outputs.is_empty() {
        DQ_OUTPUTS.iter().map(|s| s.to_string()).collect()
    } else {
        req.outputs.clone()
    };
    // Structural parameters (array sizes) from their starts, then from --set.
    let set = Assignments::check(path, d, &req.set)?;
    let lacks = check_dq_port(d, &inputs, &outputs, &set.extents);
    if !lacks.is_empty() {
        return Err(FmiError::Port {
            fmu: path.to_path_buf(),
            port: "d-q".into(),
            lacks,
        });
    }
    let ext = |vr: u32| set.extents.get(&vr).copied();
    let in_sig = inputs
        .iter()
        .map(|n| signal(path, d, n, &ext))
        .collect::<Result<Vec<_>>>()?;
    let out_sig = outputs
        .iter()
        .map(|n| signal(path, d, n, &ext))
        .collect::<Result<Vec<_>>>()?;
    let mut u0 = Vec::with_capacity(in_sig.len());
    for s in &in_sig {
        let start = s
            .variable
            .start
            .as_deref()
            .and_then(|t| t.split_whitespace().nth(s.element))
            .and_then(|t| t.parse::<f64>().ok())
            .filter(|x| x.is_finite())
            .unwrap_or(0.0);
        u0.push(start);
    }
    for (name, value) in &req.operating_point {
        let k = inputs.iter().position(|n| n == name).ok_or_else(|| {
            value_err(name, format!("is not a port input ({})", inputs.join(", ")))
        })?;
        u0[k] = *value;
    }
    let scalar_u: Vec<(&crate::description::Variable, f64)> = in_sig
        .iter()
        .zip(&u0)
        .filter(|(s, _)| s.size == 1)
        .map(|(s, u)| (&s.variable, *u))
        .collect();
    let mut inst = start_model_exchange(&fmu, &set, &scalar_u, worker, options)?;
    let lin = linearise(
        &mut inst,
        &in_sig,
        &out_sig,
        &u0,
        d.model_exchange
            .as_ref()
            .is_some_and(|m| m.provides_directional_derivatives),
    )?;
    inst.finish()?;
    let all_states = state_names(d, &ext, lin.x0.len());
    let states: Vec<String> = all_states
        .clone()
        .into_iter()
        .enumerate()
        .filter(|(i, _)| !lin.held.contains(i) && !lin.free_integrators.contains(i))
        .map(|(_, n)| n)
        .collect();
    Ok(PortModel {
        lin,
        states,
        all_states,
        inputs,
        outputs,
        fmu_sha256: fmu.sha256().to_string(),
        model_name: d.model_name.clone(),
        fmi_version: match d.version {
            crate::Version::Fmi2 => "2.0",
            crate::Version::Fmi3 => "3.0",
        },
    })
}

/// Names of the `n` continuous states: the variables the listed derivatives are of,
/// array elements as `x[k]`; `x1`… where the description does not resolve to `n`.
pub fn state_names(d: &Description, ext: &dyn Fn(u32) -> Option<u64>, n: usize) -> Vec<String> {
    // The sizes first: names are made only if they add up to the FMU's own count.
    let total: usize = d
        .derivatives
        .iter()
        .filter_map(|vr| d.derivative(*vr).and_then(|v| v.derivative_of))
        .filter_map(|s| d.by_vr(s, Type::Real))
        .filter_map(|s| d.size_of(s, ext))
        .fold(0usize, |a, k| a.saturating_add(k));
    if total != n {
        return (1..=n).map(|i| format!("x{i}")).collect();
    }
    let mut names = Vec::new();
    for vr in &d.derivatives {
        let Some(s) = d
            .derivative(*vr)
            .and_then(|v| v.derivative_of)
            .and_then(|s| d.by_vr(s, Type::Real))
        else {
            continue;
        };
        match d.size_of(s, ext) {
            Some(1) if s.dimensions.is_empty() => names.push(s.name.clone()),
            Some(k) => names.extend((1..=k).map(|i| format!("{}[{i}]", s.name))),
            None => {}
        }
    }
    if names.len() == n {
        names
    } else {
        (1..=n).map(|i| format!("x{i}")).collect()
    }
}

/// Instantiate `fmu` for model exchange in a worker, set `set` and the scalar `inputs`
/// (before initialisation, so that an FMU that initialises at its steady state does so at
/// them), initialise it, settle its event iteration and enter continuous-time mode.
pub fn start_model_exchange(
    fmu: &std::sync::Arc<Fmu>,
    set: &Assignments,
    inputs: &[(&crate::description::Variable, f64)],
    worker: &Worker,
    options: Options,
) -> Result<crate::host::Instance> {
    let path = fmu.path();
    let d = &fmu.description;
    let mut inst = fmu.instantiate(Interface::ModelExchange, worker, options)?;
    set.apply(&mut inst)?;
    for (v, u) in inputs {
        inst.set_variable(v, &[*u])?;
    }
    let start = d.default_experiment.start.unwrap_or(0.0);
    inst.setup(start, None, None)?;
    inst.enter_initialization()?;
    inst.exit_initialization()?;
    for _ in 0..1000 {
        let u = inst.update_discrete_states()?;
        if u.terminate {
            return Err(FmiError::Computation {
                fmu: path.to_path_buf(),
                detail: "the FMU asked to terminate at initialisation: no operating point".into(),
            });
        }
        if !u.again {
            inst.enter_continuous_time_mode()?;
            return Ok(inst);
        }
    }
    Err(FmiError::Computation {
        fmu: path.to_path_buf(),
        detail: "the event iteration at initialisation did not settle in 1000 updates".into(),
    })
}
