//! An inverter given as an FMU in a scenario (`"fmu"` in place of `"params"`): a
//! model-exchange FMU on the d-q port (`specs/formats/fmu-port.md`), alive in its worker
//! process ([`sei_fmi::block::DqBlock`]), as a block of the d-q model.
//!
//! ## Block
//! States: δ (the host's: the FMU runs in its own frame and reports ω), the FMU's
//! continuous states x, then the coupling inductor's current i_g in the common frame, as
//! for a parameter-file inverter. With u = i_odq the terminal current into the inverter in
//! its frame (after the SEI, eq. `source_control_law`) and (v_od, v_oq, ω) = g(x):
//!
//! $$\dot\delta = \omega - \omega_f,\qquad \dot x = f(x, u)$$
//!
//! and the coupling inductor L_c di_g/dt = v' − v_bus − r_c i_g + ω_f L_c J i_g, with
//! (r_c, L_c) from the scenario (`coupling`): the network's element, not the black box's.
//!
//! ## Derivatives
//! Evaluated on [`Dual`](crate::dual::Dual) numbers, the block returns the FMU's
//! directional derivatives along the tangents (or forward differences), so the Newton
//! steps, the BDF's Jacobians and the stage eigenanalyses see the FMU as they see the
//! hand-written blocks. The last value evaluation and the block's Jacobian at the last
//! point are cached (bit-exact keys), so a whole Jacobian of the network costs each FMU one
//! value exchange and one Jacobian exchange ([`sei_fmi::block::DqBlock::jacobian`]).
//!
//! ## Failures
//! The model equations cannot fail, an FMU call can: a failed call returns NaN (which
//! stops Newton and the integrator) and keeps the FMU's error, which the command then
//! reports ([`crate::model::System::fmu_failure`]).

use crate::dual::{newton, Dual, Scalar};
use sei_fmi::block::{CoSimBlock, DqBlock, LocalJacobian};
use sei_fmi::port::Port;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Default per-call timeout of an FMU inverter's worker (s; a scenario's
/// `ibrs[].fmu_timeout`).
pub const FMU_CALL_TIMEOUT: f64 = 30.0;

/// An FMU inverter of a scenario.
pub struct FmuIbr {
    /// The FMU file.
    pub path: PathBuf,
    /// SHA-256 of its bytes.
    pub sha256: String,
    /// Names of its continuous states.
    pub states: Vec<String>,
    /// Coupling inductor (r_c Ω, L_c H).
    pub coupling: (f64, f64),
    /// States after initialisation at zero current, and the outputs (v_od, v_oq, ω) there.
    pub x0: Vec<f64>,
    pub y0: [f64; 3],
    /// Tangents from the FMU's directional derivatives (else differences).
    pub directional: bool,
    /// The variables set before initialisation (the co-simulated instance of the EMT mode
    /// gets them too).
    pub set: Vec<(String, Vec<f64>)>,
    /// Per-call timeout (s).
    pub timeout: f64,
    /// The port: d-q (model exchange for the d-q model, co-simulation for the EMT mode) or
    /// three-phase (co-simulation only: no states are seen, `states` is empty).
    pub port: Port,
    /// Whether the FMU has a d-q model (model exchange on the d-q port); without one
    /// (three-phase, or co-simulation only, as an operator's export) it is co-simulated in
    /// the EMT mode only, from the flat start.
    pub model_exchange: bool,
    /// A three-phase FMU without `omega`: its frequency is the host's estimate
    /// ([`crate::host_pll`]), `y0`'s ω measured from its no-load voltage.
    pub omega_estimated: bool,
    live: Mutex<Live>,
}

struct Live {
    /// The model-exchange block (`None`: an FMU without one, co-simulated only).
    block: Option<DqBlock>,
    outputs: Option<(Vec<u64>, [f64; 3])>,
    derivatives: Option<(Vec<u64>, Vec<f64>)>,
    /// The block's Jacobian at (x, u) (keys: their bits).
    jacobian: Option<(Vec<u64>, Vec<u64>, LocalJacobian)>,
    /// Outputs fetched ahead for many states ([`prefetch_outputs`]).
    ahead: std::collections::HashMap<Vec<u64>, [f64; 3]>,
    /// The first failed call: its order among every FMU's failures, and the error.
    failure: Option<(u64, String)>,
    path: PathBuf,
}

/// The order in which FMU calls failed, across every FMU inverter of the process: a crash
/// in one FMU turns the state to NaN, and the other FMUs then fail on it; the first in time
/// is the cause.
static FAILURES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

impl Live {
    /// The model-exchange block; an FMU co-simulated only (three-phase, or without model
    /// exchange) has none.
    fn block(&mut self) -> sei_fmi::Result<&mut DqBlock> {
        let path = self.path.clone();
        self.block.as_mut().ok_or(sei_fmi::FmiError::Computation {
            fmu: path,
            detail: "this FMU has no d-q model (three-phase, or co-simulation only): it is co-simulated in the EMT mode only"
                .into(),
        })
    }

    /// The block's Jacobian at x and, if `u` is given, at exactly u (the outputs' rows do
    /// not depend on u: any cached at x serves them).
    fn jacobian_at(&mut self, x: &[f64], u: Option<[f64; 2]>) -> sei_fmi::Result<&LocalJacobian> {
        let (kx, ku) = (key(x), u.map(|u| key(&u)));
        let hit = matches!(&self.jacobian, Some((jx, ju, _)) if *jx == kx && ku.as_ref().is_none_or(|k| k == ju));
        if !hit {
            let u = u.unwrap_or([0.0; 2]);
            let j = self.block()?.jacobian(x, u)?;
            self.jacobian = Some((kx, key(&u), j));
        }
        let (_, _, j) = self
            .jacobian
            .get_or_insert_with(|| (Vec::new(), Vec::new(), LocalJacobian::default()));
        Ok(j)
    }
}

impl std::fmt::Debug for FmuIbr {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FmuIbr")
            .field("path", &self.path)
            .field("states", &self.states.len())
            .finish()
    }
}

fn options(timeout: f64) -> sei_fmi::Options {
    sei_fmi::Options {
        timeout: std::time::Duration::from_secs_f64(timeout),
        ..Default::default()
    }
}

fn key(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

/// The no-load frequency of a three-phase FMU without `omega` ([`crate::host_pll`]): its
/// co-simulation at zero current stepped [`MEASURE_SPAN`] at [`MEASURE_STEP`] from its
/// outputs `y0` at t = 0, the angle advance of v_abc over that time.
fn no_load_frequency(b: &mut CoSimBlock, y0: &[f64]) -> sei_fmi::Result<f64> {
    use crate::host_pll::{frequency, MEASURE_SPAN, MEASURE_STEP};
    let n = (MEASURE_SPAN / MEASURE_STEP).round() as usize;
    let abc = |y: &[f64]| [y[0], y[1], y[2]];
    let mut samples = Vec::with_capacity(n + 1);
    samples.push((0.0, abc(y0)));
    for k in 0..n {
        let t = k as f64 * MEASURE_STEP;
        let y = b.step(t, MEASURE_STEP, &[0.0; 3])?;
        samples.push((t + MEASURE_STEP, abc(&y)));
    }
    frequency(&samples)
        .filter(|w| *w > 0.0)
        .ok_or_else(|| sei_fmi::FmiError::Computation {
            fmu: b.path().to_path_buf(),
            detail: format!(
                "it has no omega output, and its voltage at no load does not turn forward over {MEASURE_SPAN} s (zero, or a negative sequence): the host cannot estimate its frequency"
            ),
        })
}

impl FmuIbr {
    /// Start the FMU at `path` with `set` applied.
    pub fn open(
        path: &Path,
        set: &[(String, Vec<f64>)],
        coupling: (f64, f64),
        timeout: f64,
    ) -> sei_fmi::Result<FmuIbr> {
        let worker = sei_fmi::Worker::this_program()?;
        let d = &sei_fmi::Fmu::open(path)?.description;
        if Port::of(d) == Port::Abc || d.model_exchange.is_none() {
            return Self::open_cosim(path, set, coupling, timeout, &worker);
        }
        let mut block = DqBlock::open(path, set, &worker, options(timeout))?;
        let x0 = block.x0.clone();
        let y0 = block.outputs(&x0)?;
        Ok(FmuIbr {
            path: path.to_path_buf(),
            sha256: block.sha256(),
            states: block.states.clone(),
            coupling,
            x0,
            y0,
            directional: block.directional,
            set: set.to_vec(),
            timeout,
            port: Port::Dq,
            model_exchange: true,
            omega_estimated: false,
            live: Mutex::new(Live {
                path: path.to_path_buf(),
                block: Some(block),
                outputs: None,
                derivatives: None,
                jacobian: None,
                ahead: Default::default(),
                failure: None,
            }),
        })
    }

    /// An FMU without a d-q model (three-phase, or d-q co-simulation only): its no-load
    /// outputs from a co-simulation instance initialised at zero current; on the three-phase
    /// port (v_d, v_q) = Park(0, v_abc) (its frame at angle 0 when it starts) and ω its
    /// `omega` output.
    fn open_cosim(
        path: &Path,
        set: &[(String, Vec<f64>)],
        coupling: (f64, f64),
        timeout: f64,
        worker: &sei_fmi::Worker,
    ) -> sei_fmi::Result<FmuIbr> {
        let port = Port::of(&sei_fmi::Fmu::open(path)?.description);
        let zero = vec![0.0; port.inputs().len()];
        let mut b = CoSimBlock::open(path, set, &zero, 0.0, worker, options(timeout))?;
        let y = b.outputs()?;
        let (v, omega) = match (port, b.has_omega) {
            (Port::Abc, true) => (crate::emt::park(0.0, &y[..3]), y[3]),
            (Port::Abc, false) => (
                crate::emt::park(0.0, &y[..3]),
                no_load_frequency(&mut b, &y)?,
            ),
            (Port::Dq, _) => ([y[0], y[1]], y[2]),
        };
        let sha256 = sei_fmi::Fmu::open(path)?.sha256().to_string();
        Ok(FmuIbr {
            path: path.to_path_buf(),
            sha256,
            states: Vec::new(),
            coupling,
            x0: Vec::new(),
            y0: [v[0], v[1], omega],
            directional: false,
            set: set.to_vec(),
            timeout,
            port,
            model_exchange: false,
            omega_estimated: !b.has_omega,
            live: Mutex::new(Live {
                path: path.to_path_buf(),
                block: None,
                outputs: None,
                derivatives: None,
                jacobian: None,
                ahead: Default::default(),
                failure: None,
            }),
        })
    }

    /// A co-simulation instance of the same FMU with the same variables set, initialised
    /// with the inputs `u` (its port's: i_odq or i_abc) at FMU time 0 (the EMT mode,
    /// [`crate::emt`]).
    pub fn cosim(&self, u: &[f64]) -> sei_fmi::Result<CoSimBlock> {
        CoSimBlock::open(
            &self.path,
            &self.set,
            u,
            0.0,
            &sei_fmi::Worker::this_program()?,
            options(self.timeout),
        )
    }

    /// Number of its port's inputs (2 on the d-q port, 3 on the three-phase one).
    pub fn port_inputs(&self) -> usize {
        self.port.inputs().len()
    }

    /// Number of the FMU's continuous states.
    pub fn n(&self) -> usize {
        self.x0.len()
    }

    /// The first failed FMU call of this inverter, if any, with its order among every
    /// FMU's failures ([`crate::model::System::fmu_failure`] reports the earliest).
    pub fn failure(&self) -> Option<(u64, String)> {
        match self.live.lock() {
            Ok(l) => l.failure.clone(),
            Err(_) => Some((
                0,
                format!("{}: an evaluation panicked", sei_io::text::path(&self.path)),
            )),
        }
    }

    /// Run `f` on the live block; a failure is kept and gives `None`.
    fn with<T>(&self, f: impl FnOnce(&mut Live) -> sei_fmi::Result<T>) -> Option<T> {
        let mut l = self.live.lock().ok()?;
        if l.failure.is_some() {
            return None;
        }
        match f(&mut l) {
            Ok(v) => Some(v),
            Err(e) => {
                let order = FAILURES.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                l.failure = Some((order, e.to_string()));
                None
            }
        }
    }

    /// (v_od, v_oq, ω) = g(x), with tangents along x's.
    pub fn outputs<S: Scalar>(&self, x: &[S]) -> [S; 3] {
        let xv: Vec<f64> = x.iter().map(|s| s.v()).collect();
        let dx: Vec<f64> = x.iter().map(|s| s.tangent()).collect();
        let moving = dx.iter().any(|d| *d != 0.0);
        let r = self.with(|l| {
            let k = key(&xv);
            let y = match (&l.outputs, l.ahead.get(&k)) {
                (_, Some(y)) => *y,
                (Some((kk, y)), _) if *kk == k => *y,
                _ => {
                    let y = l.block()?.outputs(&xv)?;
                    l.outputs = Some((k, y));
                    y
                }
            };
            let t = if moving {
                l.jacobian_at(&xv, None)?.outputs_tangent(&dx)
            } else {
                [0.0; 3]
            };
            Ok((y, t))
        });
        match r {
            Some((y, t)) => [0, 1, 2].map(|i| S::with_tangent(y[i], t[i])),
            None => [S::c(f64::NAN); 3],
        }
    }

    /// The FMU's own steady state at a constant input current `u` (into the inverter, its
    /// frame), by pseudo-transient continuation: implicit Euler steps
    /// y − x − h f(y, u) = 0 (each solved by Newton), h doubled after each success from
    /// 10 µs and quartered after a failure, until f vanishes. Plain Newton on f = 0 is not
    /// enough: from the no-load states a step overshoots into the bridge's saturation,
    /// where the Jacobian loses rank; the time steps follow the inverter's own controls
    /// there. The network's Newton starts its FMU inverters at this point, as it starts a
    /// parameter-file inverter with its integrators consistent with its share of the load;
    /// `None` if it is not reached in 400 steps.
    pub fn steady_state(&self, u: [f64; 2]) -> Option<Vec<f64>> {
        let n = self.n();
        let ud = [Dual::c(u[0]), Dual::c(u[1])];
        let rate = |x: &[f64]| -> f64 {
            let mut d = vec![0.0; n];
            self.derivatives(x, u, &mut d);
            d.iter().fold(0.0f64, |m, v| m.max(v.abs()))
        };
        let mut x = self.x0.clone();
        let mut h = 1e-5;
        for _ in 0..400 {
            let scale = x.iter().fold(1.0f64, |m, v| m.max(v.abs()));
            let r = rate(&x);
            if !r.is_finite() {
                return None;
            }
            if r <= 1e-9 * scale {
                return Some(x);
            }
            let prev = x.clone();
            let g = |y: &[Dual]| -> Vec<Dual> {
                let mut d = vec![Dual::c(0.0); n];
                self.derivatives(y, ud, &mut d);
                (0..n).map(|i| y[i] - prev[i] - d[i] * h).collect()
            };
            match newton(prev.clone(), &g, 12, "FMU steady state") {
                Ok(s) if s.residual <= 1e-9 * scale => {
                    x = s.u;
                    h = (2.0 * h).min(1e3);
                }
                _ => h /= 4.0,
            }
            if h < 1e-12 {
                return None;
            }
        }
        None
    }

    /// Writes ẋ = f(x, u) into `d`, with tangents along x's and u's.
    pub fn derivatives<S: Scalar>(&self, x: &[S], u: [S; 2], d: &mut [S]) {
        let xv: Vec<f64> = x.iter().map(|s| s.v()).collect();
        let dx: Vec<f64> = x.iter().map(|s| s.tangent()).collect();
        let (uv, du) = (u.map(|s| s.v()), u.map(|s| s.tangent()));
        let moving = dx.iter().chain(&du).any(|d| *d != 0.0);
        let r = self.with(|l| {
            let k = key(&[xv.as_slice(), &uv].concat());
            let f = match &l.derivatives {
                Some((kk, f)) if *kk == k => f.clone(),
                _ => {
                    let f = l.block()?.derivatives(&xv, uv)?;
                    l.derivatives = Some((k, f.clone()));
                    f
                }
            };
            let t = if moving {
                l.jacobian_at(&xv, Some(uv))?.derivatives_tangent(&dx, du)
            } else {
                vec![0.0; f.len()]
            };
            Ok((f, t))
        });
        match r {
            Some((f, t)) => {
                for (di, (fv, tv)) in d.iter_mut().zip(f.iter().zip(&t)) {
                    *di = S::with_tangent(*fv, *tv);
                }
            }
            None => d.iter_mut().for_each(|di| *di = S::c(f64::NAN)),
        }
    }
}

/// Fetches the outputs of each FMU `fmus[i].0` at the states `fmus[i].1` ahead (every FMU's
/// request written before any reply is read), for [`FmuIbr::outputs`] to find: the output
/// table of a run evaluates them at every sample. A failure is kept as in an evaluation.
pub fn prefetch_outputs(fmus: &[(&FmuIbr, Vec<&[f64]>)]) {
    let mut sent = Vec::with_capacity(fmus.len());
    for (f, xs) in fmus {
        sent.push(f.with(|l| l.block()?.outputs_send(xs)));
    }
    for ((f, xs), s) in fmus.iter().zip(sent) {
        let Some(s) = s else { continue };
        if let Some(ys) = f.with(|l| l.block()?.outputs_receive(s)) {
            if let Ok(mut l) = f.live.lock() {
                l.ahead.extend(xs.iter().map(|x| key(x)).zip(ys));
            }
        }
    }
}

/// Forgets the outputs [`prefetch_outputs`] fetched.
pub fn forget_prefetched(fmus: &[&FmuIbr]) {
    for f in fmus {
        if let Ok(mut l) = f.live.lock() {
            l.ahead.clear();
        }
    }
}
