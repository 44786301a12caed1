//! `sei._sei`: the Rust half of the Python package `sei`.
//!
//! Each function here is a thin call into the toolkit's libraries, the same calls the
//! command-line tools make, so that a result or a refusal is the same from Python as from
//! the CLI. Structured results cross as JSON text (the CLI's `--json` forms) and matrices as
//! little-endian `float64` bytes with their shape; the pure-Python layer (`sei/__init__.py`)
//! turns them into NumPy arrays and dataclasses. Every error becomes one of the exception
//! classes of the exit-code table (`docs/cli.md`), carrying the CLI's message; a panic is
//! caught here and raised as `ComputationError`, never unwound into Python. Long
//! computations run with the GIL released.

use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use serde::Serialize;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

create_exception!(
    sei,
    SeiError,
    PyException,
    "Base class of the toolkit's errors."
);
create_exception!(
    sei,
    RejectedError,
    SeiError,
    "The answer is no (exit 1): a certificate refused, a check failed."
);
create_exception!(
    sei,
    UsageError,
    SeiError,
    "An argument is invalid (exit 2)."
);
create_exception!(
    sei,
    InputError,
    SeiError,
    "An input file or value is unreadable or invalid (exit 3); the message names the file and the field."
);
create_exception!(
    sei,
    ComputationError,
    SeiError,
    "The input is valid but its computation failed or was refused (exit 4)."
);
create_exception!(
    sei,
    OutputError,
    SeiError,
    "An output was refused or could not be written (exit 5); nothing was written."
);
create_exception!(
    sei,
    LimitError,
    SeiError,
    "The estimated work exceeds a limit (exit 6)."
);

/// The exception of an exit status, with `message`.
fn raise(exit: sei_io::Exit, message: String) -> PyErr {
    use sei_io::Exit;
    match exit {
        Exit::Success | Exit::Rejected => RejectedError::new_err(message),
        Exit::Usage => UsageError::new_err(message),
        Exit::Input => InputError::new_err(message),
        Exit::Computation => ComputationError::new_err(message),
        Exit::Output => OutputError::new_err(message),
        Exit::Limit => LimitError::new_err(message),
    }
}

/// An error of one of the toolkit's crates, with its place in the exit-code table.
trait Classified: std::fmt::Display {
    fn exit(&self) -> sei_io::Exit;
}

macro_rules! classified {
    ($($t:ty),*) => {$(
        impl Classified for $t {
            fn exit(&self) -> sei_io::Exit {
                <$t>::exit(self)
            }
        }
    )*};
}
classified!(gain_cert::Error, sei_design::Error, grid_sim::Error);

fn py_err(e: impl Classified) -> PyErr {
    raise(e.exit(), e.to_string())
}

/// Runs `f`, turning a panic into `ComputationError`: none unwinds into Python.
fn guarded<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|p| {
        let what = p
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default();
        Err(ComputationError::new_err(format!(
            "internal error (please report it): {what}"
        )))
    })
}

/// Runs `f` with the GIL released, [`guarded`].
fn detached<T: Send>(py: Python<'_>, f: impl FnOnce() -> PyResult<T> + Send) -> PyResult<T> {
    py.detach(|| guarded(f))
}

/// JSON text of a result.
fn json<T: Serialize>(v: &T) -> PyResult<String> {
    serde_json::to_string(v).map_err(|e| ComputationError::new_err(format!("result: {e}")))
}

/// A matrix from little-endian float64 bytes in row-major order.
fn matrix(name: &str, bytes: &[u8], rows: usize, cols: usize) -> PyResult<faer::Mat<f64>> {
    let want = rows.checked_mul(cols).and_then(|n| n.checked_mul(8));
    if want != Some(bytes.len()) {
        return Err(UsageError::new_err(format!(
            "{name}: {} bytes for a {rows}x{cols} float64 matrix",
            bytes.len()
        )));
    }
    let v: Vec<f64> = bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
        .collect();
    Ok(faer::Mat::from_fn(rows, cols, |i, j| v[i * cols + j]))
}

/// A matrix as (row-major float64 bytes, rows, cols).
type Block = (Vec<u8>, usize, usize);

/// A state-space model (A, B, C, D).
type Blocks = [Block; 4];

fn state_space(m: &Blocks) -> PyResult<sei_numerics::StateSpace> {
    let [a, b, c, d] = ["A", "B", "C", "D"]
        .iter()
        .zip(m)
        .map(|(n, (bytes, r, c))| matrix(n, bytes, *r, *c))
        .collect::<PyResult<Vec<_>>>()?
        .try_into()
        .map_err(|_| UsageError::new_err("four matrices A, B, C, D"))?;
    sei_numerics::StateSpace::new(a, b, c, d).map_err(|e| InputError::new_err(e.to_string()))
}

/// Row-major float64 bytes of a matrix.
fn matrix_bytes(m: &faer::Mat<f64>) -> Block {
    let mut out = Vec::with_capacity(m.nrows() * m.ncols() * 8);
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            out.extend_from_slice(&m[(i, j)].to_le_bytes());
        }
    }
    (out, m.nrows(), m.ncols())
}

/// The text of an input file, read as the tools read one: a regular file only (not a pipe
/// or a device), at most the tools' input size, UTF-8; otherwise `InputError` naming it.
#[pyfunction]
fn read_input(path: PathBuf) -> PyResult<String> {
    guarded(|| {
        sei_io::output::read_text(&path, sei_io::output::MAX_INPUT_BYTES)
            .map_err(|e| InputError::new_err(format!("{}: {e}", sei_io::text::path(&path))))
    })
}

/// The certified H∞ norm bracket of (A, B, C, D): `gain-cert gain --json`'s report.
#[pyfunction]
fn linfnorm(py: Python<'_>, model: Blocks, tol: f64) -> PyResult<String> {
    let sys = state_space(&model)?;
    detached(py, || {
        let m = sei_numerics::model_file::NamedModel {
            name: None,
            sys,
            fmu_sha256: None,
        };
        let (_, report) =
            gain_cert::gain::analyse(Path::new("<arrays>"), None, &m, tol).map_err(py_err)?;
        json(&report)
    })
}

/// The output-feedback passivity index of (A, B, C, D).
#[pyfunction]
fn ofp_index(py: Python<'_>, model: Blocks) -> PyResult<String> {
    let sys = state_space(&model)?;
    detached(py, || {
        let r = sei_numerics::ofp_index(&sys, &sei_numerics::OfpOptions::default())
            .map_err(|e| ComputationError::new_err(e.to_string()))?;
        json(&r)
    })
}

/// The linear model Δi_odq → Δv_odq of an IBR parameter file's text; `origin` names it in
/// errors. Returns (A, B, C, D) as (bytes, rows, cols) and the state names.
#[pyfunction]
fn ibr_model(text: &str, origin: &str) -> PyResult<(Vec<Block>, Vec<String>)> {
    guarded(|| {
        let bad = |e: String| InputError::new_err(format!("{}: {e}", sei_io::text::safe(origin)));
        let p = sei_ibr::parse_ibr(text).map_err(|e| bad(e.to_string()))?;
        let sys = sei_ibr::linear_model(&p).map_err(|e| bad(e.to_string()))?;
        let m = [sys.a(), sys.b(), sys.c(), sys.d()]
            .iter()
            .map(|m| matrix_bytes(m))
            .collect();
        let names = sei_ibr::state_names(&p)
            .iter()
            .map(|s| s.to_string())
            .collect();
        Ok((m, names))
    })
}

/// `gain-cert keygen --json`: NAME.key (secret) and NAME.pub in `out`.
#[pyfunction]
fn keygen(out: PathBuf, name: String) -> PyResult<String> {
    guarded(|| {
        let mut o = String::new();
        gain_cert::cli::keygen(
            gain_cert::cli::KeygenArgs {
                out,
                name,
                json: true,
            },
            &mut o,
        )
        .map_err(py_err)?;
        Ok(o)
    })
}

/// `gain-cert certify --json`.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (model, key, product, out, opening, expires, issued_at, tol, max_states, force))]
fn certify(
    py: Python<'_>,
    model: PathBuf,
    key: PathBuf,
    product: String,
    out: PathBuf,
    opening: Option<PathBuf>,
    expires: Option<String>,
    issued_at: Option<String>,
    tol: f64,
    max_states: usize,
    force: bool,
) -> PyResult<String> {
    detached(py, || {
        let mut o = String::new();
        gain_cert::cli::certify(
            gain_cert::cli::CertifyArgs {
                model,
                key,
                product,
                expires,
                issued_at,
                out,
                opening,
                tol,
                max_states,
                force,
                json: true,
                // The key's mode is checked as on the command line (no flag to relax it).
                allow_lax_key: false,
            },
            &mut o,
        )
        .map_err(py_err)?;
        Ok(o)
    })
}

/// The trusted keys: `.pub` files and a directory of them.
fn trusted(pubs: &[PathBuf], dir: Option<&Path>) -> PyResult<Vec<sei_cert::PublicKey>> {
    sei_design::trust::load_keys(pubs, dir).map_err(py_err)
}

/// The time `at` (RFC 3339), or now.
fn when(at: Option<&str>) -> PyResult<time::OffsetDateTime> {
    match at {
        None => Ok(time::OffsetDateTime::now_utc()),
        Some(s) => sei_cert::certificate::parse_when("at", s)
            .map_err(|e| UsageError::new_err(e.to_string())),
    }
}

/// Verifies a certificate file (`gain-cert verify`): its payload, γ and the signer's key id.
#[pyfunction]
#[pyo3(signature = (cert, pubs, trust_dir, at))]
fn verify(
    cert: PathBuf,
    pubs: Vec<PathBuf>,
    trust_dir: Option<PathBuf>,
    at: Option<String>,
) -> PyResult<String> {
    guarded(|| {
        let keys = trusted(&pubs, trust_dir.as_deref())?;
        let now = when(at.as_deref())?;
        let v = gain_cert::check::verify_file(&cert, &keys, now).map_err(py_err)?;
        json(&serde_json::json!({
            "payload": v.payload,
            "gamma": v.gamma,
            "key_id": v.signer.key_id,
        }))
    })
}

/// Lemma 2 at (γ, α, β, κ): `sei-design check --json` (non-finite values refused as there).
#[pyfunction]
fn check(gamma: f64, alpha: f64, beta: f64, kappa: f64) -> PyResult<String> {
    guarded(|| {
        let mut o = String::new();
        sei_design::cli::check(
            sei_design::cli::CheckArgs {
                gamma,
                alpha,
                beta,
                kappa,
                json: true,
            },
            &mut o,
        )
        .map_err(py_err)?;
        Ok(o)
    })
}

fn objective(name: &str) -> PyResult<sei_design::design_file::Objective> {
    use sei_design::design_file::Objective;
    match name {
        "paper" => Ok(Objective::Paper),
        "min-effort" => Ok(Objective::MinEffort),
        other => Err(UsageError::new_err(format!(
            "objective: \"{}\" is not \"paper\" or \"min-effort\"",
            sei_io::text::safe(other)
        ))),
    }
}

/// An SEI design for a bare γ (no certificate): α, β, κ, σ, effort and Lemma 2's check.
#[pyfunction]
#[pyo3(signature = (gamma, sigma, objective_name, margin))]
fn design_gamma(
    gamma: f64,
    sigma: Option<f64>,
    objective_name: &str,
    margin: f64,
) -> PyResult<String> {
    guarded(|| {
        let obj = objective(objective_name)?;
        let bad = |e: sei_design::design::DesignError| UsageError::new_err(e.to_string());
        let target = match sigma {
            Some(s) => s,
            None => sei_design::design::default_sigma(gamma, margin).map_err(bad)?,
        };
        let p = sei_design::design::design(gamma, target, obj, margin).map_err(bad)?;
        json(&serde_json::json!({
            "alpha": p.alpha,
            "beta": p.beta,
            "kappa": p.kappa,
            "sigma": p.sigma,
            "sigma_target": target,
            "gamma": gamma,
            "effort": p.effort,
            "objective": objective_name,
            "margin": margin,
            "constraints": sei_protocol::lemma2::check(gamma, p.alpha, p.beta, p.kappa),
        }))
    })
}

/// `sei-design design --json` for one certificate; with `out`, the design file is written
/// under the output policy, without it nothing is written.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (cert, pubs, trust_dir, at, sigma, objective_name, margin, out, force))]
fn design_certificate(
    cert: PathBuf,
    pubs: Vec<PathBuf>,
    trust_dir: Option<PathBuf>,
    at: Option<String>,
    sigma: Option<f64>,
    objective_name: &str,
    margin: f64,
    out: Option<PathBuf>,
    force: bool,
) -> PyResult<String> {
    guarded(|| {
        let obj = objective(objective_name)?;
        match out {
            Some(out) => {
                let mut o = String::new();
                sei_design::cli::design(
                    sei_design::cli::DesignArgs {
                        certs: vec![cert],
                        fleet: None,
                        trust: sei_design::cli::Trust {
                            trust: trust_dir,
                            pubs,
                            at,
                        },
                        sigma,
                        objective: obj,
                        margin,
                        out: Some(out),
                        out_dir: None,
                        force,
                        json: true,
                    },
                    &mut o,
                )
                .map_err(py_err)?;
                Ok(o)
            }
            None => {
                let keys = trusted(&pubs, trust_dir.as_deref())?;
                let now = when(at.as_deref())?;
                let req = sei_design::fleet::Request {
                    cert,
                    sigma,
                    objective: obj,
                    margin,
                    out: PathBuf::new(),
                };
                let d = sei_design::fleet::design_one(&req, &keys, now).map_err(py_err)?;
                json(&d)
            }
        }
    })
}

/// The network's passivity index λ_Rmin/λ_Cmax (Theorem 1) from a network file's text.
#[pyfunction]
fn network_index(text: &str, origin: &str) -> PyResult<String> {
    guarded(|| {
        let at = |d: sei_io::json::JsonError| {
            InputError::new_err(format!("{}: {d}", sei_io::text::safe(origin)))
        };
        let net = sei_design::network::parse(text).map_err(at)?;
        json(&sei_design::network::passivity_index(&net).map_err(at)?)
    })
}

/// A progress callback that looks for a pending signal (Ctrl-C) every 0.1 s of wall time
/// and stops the run when Python has one; the exception is kept in `pending`.
fn interruptible(pending: &mut Option<PyErr>) -> impl FnMut(f64) -> std::ops::ControlFlow<()> + '_ {
    let mut last = std::time::Instant::now();
    move |_t| {
        if last.elapsed() < std::time::Duration::from_millis(100) {
            return std::ops::ControlFlow::Continue(());
        }
        last = std::time::Instant::now();
        match Python::attach(|py| py.check_signals()) {
            Ok(()) => std::ops::ControlFlow::Continue(()),
            Err(e) => {
                *pending = Some(e);
                std::ops::ControlFlow::Break(())
            }
        }
    }
}

/// A networked-microgrid scenario, assembled (`grid-sim`'s model).
/// The right-hand side of one d-q segment (`grid_sim::sim::Segment`): what `run`
/// integrates, for a peer integrator.
#[pyclass(frozen, module = "sei._sei")]
struct Segment {
    scenario: Py<Scenario>,
    segment: grid_sim::sim::Segment,
}

#[pymethods]
impl Segment {
    /// The segment of `scenario` that starts at `t`.
    #[new]
    fn new(py: Python<'_>, scenario: Py<Scenario>, t: f64) -> PyResult<Segment> {
        let segment = {
            let sys = &scenario.get().sys;
            if !(t.is_finite() && t >= 0.0 && t <= sys.t_end) {
                return Err(UsageError::new_err(format!(
                    "t: {t} is outside [0, t_end = {}]",
                    sys.t_end
                )));
            }
            detached(py, || grid_sim::sim::Segment::at(sys, t).map_err(py_err))?
        };
        Ok(Segment { scenario, segment })
    }

    /// ẋ = f(x), float64 bytes in and out.
    fn rhs(&self, x: &[u8]) -> PyResult<Vec<u8>> {
        if x.len() % 8 != 0 {
            return Err(UsageError::new_err("x: float64 bytes"));
        }
        let xs: Vec<f64> = x
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
            .collect();
        let d = self
            .segment
            .eval(&self.scenario.get().sys, &xs)
            .map_err(py_err)?;
        Ok(d.iter().flat_map(|v| v.to_le_bytes()).collect())
    }

    /// The Jacobian's nonzeros (rows, columns) the sparse BDF uses.
    fn jac_sparsity(&self) -> PyResult<(Vec<usize>, Vec<usize>)> {
        let p = self
            .segment
            .pattern(&self.scenario.get().sys)
            .ok_or_else(|| UsageError::new_err("the droop-only model has no sparse pattern"))?;
        let rows = p
            .iter()
            .enumerate()
            .flat_map(|(r, c)| std::iter::repeat_n(r, c.len()))
            .collect();
        let cols = p.into_iter().flatten().collect();
        Ok((rows, cols))
    }

    /// States set to zero when the segment starts.
    fn zeroed_states(&self) -> Vec<usize> {
        self.segment.zeroed(&self.scenario.get().sys)
    }
}

#[pyclass(frozen, module = "sei._sei")]
struct Scenario {
    sys: grid_sim::model::System,
}

#[pymethods]
impl Scenario {
    /// Reads and assembles a scenario file (its parameter files relative to it).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Scenario> {
        guarded(|| {
            Ok(Scenario {
                sys: grid_sim::load(&path).map_err(py_err)?,
            })
        })
    }

    /// Assembles a scenario from its JSON text; relative paths resolve against `base`.
    #[staticmethod]
    fn from_text(text: &str, base: PathBuf, origin: &str) -> PyResult<Scenario> {
        guarded(|| {
            let at = sei_io::text::safe(origin);
            let sc = grid_sim::scenario::parse(text).map_err(|e| py_err(e.context(&at)))?;
            let sys =
                grid_sim::model::System::build(&sc, &base).map_err(|e| py_err(e.context(&at)))?;
            Ok(Scenario { sys })
        })
    }

    /// The state names, in order.
    fn state_names(&self) -> Vec<String> {
        self.sys.state_names()
    }

    /// Simulated time (s).
    #[getter]
    fn t_end(&self) -> f64 {
        self.sys.t_end
    }

    /// The segment boundaries of a d-q run: 0, every event and SEI arming time, t_end.
    fn segments(&self) -> Vec<f64> {
        grid_sim::sim::boundaries(&self.sys)
    }

    /// The d-q run's raw states (`grid_sim::sim::simulate`, BDF; dense or sparse by its
    /// size, as `run --jacobian auto`): the sample times and the samples × states, float64
    /// bytes. The work is estimated first and refused above the default limits.
    fn states(
        &self,
        py: Python<'_>,
        output_step: f64,
        rtol: f64,
        atol: f64,
    ) -> PyResult<(Vec<u8>, Vec<u8>)> {
        let sys = &self.sys;
        detached(py, || {
            let opts = grid_sim::sim::SimOptions {
                rtol,
                atol,
                output_step,
                ..grid_sim::sim::SimOptions::for_system(sys)
            };
            grid_sim::budget::Budget::default()
                .check(&grid_sim::budget::estimate(sys, output_step, None))
                .map_err(|e| py_err(grid_sim::Error::Limit(e)))?;
            let tr =
                grid_sim::sim::simulate(sys, &opts, &mut grid_sim::sim::quiet).map_err(py_err)?;
            if let Some(f) = tr.failure {
                return Err(ComputationError::new_err(f));
            }
            let t = tr.t.iter().flat_map(|v| v.to_le_bytes()).collect();
            let x =
                tr.x.iter()
                    .flatten()
                    .flat_map(|v| v.to_le_bytes())
                    .collect();
            Ok((t, x))
        })
    }

    /// The state a d-q run starts from (float64 bytes): the t = 0 equilibrium.
    fn initial_state(&self, py: Python<'_>) -> PyResult<Vec<u8>> {
        let sys = &self.sys;
        detached(py, || {
            let x = grid_sim::sim::initial_state(sys).map_err(py_err)?;
            Ok(x.iter().flat_map(|v| v.to_le_bytes()).collect())
        })
    }
    /// Small-signal analysis of the topology at time `t`: `grid-sim eig --json`.
    fn eig(&self, py: Python<'_>, t: f64, max_states: usize) -> PyResult<String> {
        let sys = &self.sys;
        detached(py, || {
            grid_sim::budget::Budget {
                max_states,
                ..Default::default()
            }
            .check_states(sys.nstates())
            .map_err(|e| py_err(grid_sim::Error::Limit(e)))?;
            if !(t.is_finite() && t >= 0.0 && t <= sys.t_end) {
                return Err(UsageError::new_err(format!(
                    "t: {t} is outside [0, t_end = {}]",
                    sys.t_end
                )));
            }
            json(&grid_sim::analysis::analyse(sys, t).map_err(py_err)?)
        })
    }

    /// Simulates the scenario (`mode` "dq" or "emt", `converter` "switching" or
    /// "average"): the column names, the samples (float64 bytes, samples × columns, time
    /// first) and the summary as JSON. The work is estimated first and refused above the
    /// CLI's default limits. Ctrl-C stops the run and raises KeyboardInterrupt.
    #[pyo3(signature = (mode, converter, step, output_step, rtol, atol))]
    #[allow(clippy::too_many_arguments)]
    fn run(
        &self,
        py: Python<'_>,
        mode: &str,
        converter: &str,
        step: Option<f64>,
        output_step: Option<f64>,
        rtol: Option<f64>,
        atol: Option<f64>,
    ) -> PyResult<(Vec<String>, Vec<u8>, String)> {
        let sys = &self.sys;
        let emt = match (mode, converter) {
            ("dq", _) => None,
            ("emt", "switching") => Some(grid_sim::emt::Converter::Switching),
            ("emt", "average") => Some(grid_sim::emt::Converter::Average),
            ("emt", c) => {
                return Err(UsageError::new_err(format!(
                    "converter: \"{}\" is not \"switching\" or \"average\"",
                    sei_io::text::safe(c)
                )))
            }
            (m, _) => {
                return Err(UsageError::new_err(format!(
                    "mode: \"{}\" is not \"dq\" or \"emt\"",
                    sei_io::text::safe(m)
                )))
            }
        };
        for (name, v) in [
            ("step", step),
            ("output_step", output_step),
            ("rtol", rtol),
            ("atol", atol),
        ] {
            if let Some(x) = v {
                if !(x.is_finite() && x > 0.0) {
                    return Err(UsageError::new_err(format!(
                        "{name}: {x} must be a positive number"
                    )));
                }
            }
        }
        let d = grid_sim::sim::SimOptions::for_system(sys);
        let opts = grid_sim::sim::SimOptions {
            rtol: rtol.unwrap_or(d.rtol),
            atol: atol.unwrap_or(d.atol),
            output_step: output_step.unwrap_or(d.output_step),
            ..d
        };
        let mut pending = None;
        let r = detached(py, || {
            let budget = grid_sim::budget::Budget::default();
            let limit = |e| py_err(grid_sim::Error::Limit(e));
            budget.check_states(sys.nstates()).map_err(limit)?;
            let emt_step = match emt {
                None => None,
                Some(_) => {
                    grid_sim::emt::EmtModel::new(sys).map_err(py_err)?;
                    Some(grid_sim::emt::step(sys, step).map_err(py_err)?)
                }
            };
            let est = grid_sim::budget::estimate(sys, opts.output_step, emt_step);
            budget.check(&est).map_err(limit)?;
            let mut tick = interruptible(&mut pending);
            let (summary, table) = match emt {
                None => {
                    let trace = grid_sim::sim::simulate(sys, &opts, &mut tick).map_err(py_err)?;
                    let table = grid_sim::output::table(sys, &trace).map_err(py_err)?;
                    let s = grid_sim::output::summary_of(sys, &table, trace.steps, trace.failure)
                        .map_err(py_err)?;
                    (s, table)
                }
                Some(converter) => {
                    let o = grid_sim::emt::EmtOptions {
                        converter,
                        step,
                        output_step: opts.output_step,
                        fmu_step: None,
                    };
                    let mut tr = grid_sim::emt::simulate(sys, &o, &mut tick).map_err(py_err)?;
                    grid_sim::emt::summarise(sys, &mut tr).map_err(py_err)?
                }
            };
            let mut data = Vec::with_capacity(table.t.len() * (table.columns.len() + 1) * 8);
            for (t, row) in table.t.iter().zip(&table.rows) {
                data.extend_from_slice(&t.to_le_bytes());
                for v in row {
                    data.extend_from_slice(&v.to_le_bytes());
                }
            }
            let mut columns = vec!["t".to_string()];
            columns.extend(table.columns.iter().cloned());
            Ok((columns, data, json(&summary)?))
        });
        match pending {
            Some(e) => Err(e),
            None => r,
        }
    }
}

/// `grid-sim probe-gain --json` on an inverter parameter file or an FMU (`set`: the
/// `--set NAME=VALUE` overrides), with the probe's default settings but the band.
#[pyfunction]
#[pyo3(signature = (ibr, set, band, amplitude, p_op, fmu_timeout))]
fn probe_gain(
    py: Python<'_>,
    ibr: PathBuf,
    set: Vec<String>,
    band: Option<(f64, f64)>,
    amplitude: Option<f64>,
    p_op: Option<f64>,
    fmu_timeout: f64,
) -> PyResult<String> {
    detached(py, || {
        let d = grid_sim::probe::ProbeOptions::default();
        let opts = grid_sim::probe::ProbeOptions {
            band,
            amplitude: amplitude.unwrap_or(d.amplitude),
            p_op: p_op.unwrap_or(d.p_op),
            ..d
        };
        let port = grid_sim::probe_fmu::FmuPort {
            operating_point: Vec::new(),
            inputs: Vec::new(),
            outputs: Vec::new(),
            timeout: fmu_timeout,
        };
        let r = grid_sim::probe_fmu::probe_file(&ibr, &set, &port, &opts).map_err(py_err)?;
        json(&r)
    })
}

/// `grid-sim validate --json` on a manifest: the report (passed or not; a manifest that
/// cannot be run raises).
#[pyfunction]
#[pyo3(signature = (manifest, at))]
fn validate(py: Python<'_>, manifest: PathBuf, at: Option<String>) -> PyResult<String> {
    let now = when(at.as_deref())?;
    detached(py, || {
        let r = grid_sim::validate::run(
            &manifest,
            now,
            &grid_sim::probe::ProbeOptions::default(),
            &mut |_| {},
        )
        .map_err(py_err)?;
        json(&r)
    })
}

/// The extension module.
#[pymodule]
fn _sei(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // faer's dense kernels on the calling thread, as the CLI tools run them (measured
    // faster at the sizes this toolkit works with, `docs/performance.md`).
    sei_numerics::prefer_sequential();
    // FMU inverters run in a worker process, which the interpreter cannot be: the toolkit's
    // worker from PATH (`SEI_FMU_WORKER` still overrides), else the bare name, so that a
    // scenario with an FMU fails with "cannot start sei-fmu-worker" (docs/python.md).
    sei_fmi::Worker::set_default(
        sei_fmi::Worker::on_path()
            .unwrap_or_else(|| sei_fmi::Worker::program("sei-fmu-worker".into())),
    );
    let py = m.py();
    for (name, ty) in [
        ("SeiError", py.get_type::<SeiError>()),
        ("RejectedError", py.get_type::<RejectedError>()),
        ("UsageError", py.get_type::<UsageError>()),
        ("InputError", py.get_type::<InputError>()),
        ("ComputationError", py.get_type::<ComputationError>()),
        ("OutputError", py.get_type::<OutputError>()),
        ("LimitError", py.get_type::<LimitError>()),
    ] {
        m.add(name, ty)?;
    }
    m.add_class::<Scenario>()?;
    m.add_class::<Segment>()?;
    m.add_function(wrap_pyfunction!(read_input, m)?)?;
    m.add_function(wrap_pyfunction!(linfnorm, m)?)?;
    m.add_function(wrap_pyfunction!(ofp_index, m)?)?;
    m.add_function(wrap_pyfunction!(ibr_model, m)?)?;
    m.add_function(wrap_pyfunction!(keygen, m)?)?;
    m.add_function(wrap_pyfunction!(certify, m)?)?;
    m.add_function(wrap_pyfunction!(verify, m)?)?;
    m.add_function(wrap_pyfunction!(check, m)?)?;
    m.add_function(wrap_pyfunction!(design_gamma, m)?)?;
    m.add_function(wrap_pyfunction!(design_certificate, m)?)?;
    m.add_function(wrap_pyfunction!(network_index, m)?)?;
    m.add_function(wrap_pyfunction!(probe_gain, m)?)?;
    m.add_function(wrap_pyfunction!(validate, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
