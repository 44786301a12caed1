//! Time-domain simulation: diffsol's variable-order BDF (stiff, error-controlled), restarted
//! exactly at every switching event and SEI arming time, with the exact Jacobian–vector
//! products of forward-mode AD ([`crate::dual`]) — no finite differences.
//!
//! The run starts at the equilibrium of the t = 0 topology (so there is no transient at
//! t = 0) and integrates in the common frame rotating at ω₀, where an island's steady state
//! rotates slowly at ω_isl − ω₀; the quantities reported in each IBR's own frame are constant
//! in steady state.

use crate::analysis::sei_refs;
use crate::dual::Dual;
use crate::dynamics::Frames;
use crate::equilibrium::solve;
use crate::model::System;
use diffsol::{NalgebraLU, NalgebraMat, OdeBuilder, OdeSolverMethod, OdeSolverStopReason, Vector};

/// The most integrator steps a run may take (a step-size collapse stops it there).
pub const MAX_STEPS: usize = 2_000_000;

/// A run whose mean step over the last [`COLLAPSE_WINDOW`] steps falls below this (s) is
/// stopped as a step-size collapse (a blow-up, or a discontinuity the integrator cannot pass).
pub const MIN_MEAN_STEP: f64 = 1e-7;
/// Steps over which the mean step is measured.
pub const COLLAPSE_WINDOW: usize = 20_000;

type M = NalgebraMat<f64>;
type LS = NalgebraLU<f64>;

/// Integration settings.
#[derive(Clone, Copy, Debug)]
pub struct SimOptions {
    /// Relative tolerance of the local error.
    pub rtol: f64,
    /// Absolute tolerance of the local error (same for every state).
    pub atol: f64,
    /// Output sampling step (s).
    pub output_step: f64,
    /// States from which the BDF runs on the sparse Jacobian with faer's sparse LU
    /// ([`crate::sparse_ode`]) instead of the dense Jacobian and LU (detailed model).
    pub sparse_min: usize,
}

/// The default of [`SimOptions::sparse_min`]. The sparse path is faster from 150 states
/// on (`docs/performance.md`, "Sparse BDF"); 200 keeps the seed's embedded cases (at most
/// 150 states), whose figures the golden tests pin, on the dense path they were pinned with.
pub const SPARSE_BDF_MIN: usize = 200;

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            rtol: 1e-6,
            atol: 1e-6,
            output_step: 1e-4,
            sparse_min: SPARSE_BDF_MIN,
        }
    }
}

impl SimOptions {
    /// The scenario's `simulation.rtol`, `atol`, `output_step`, the defaults where it is silent.
    pub fn for_system(sys: &System) -> Self {
        let d = Self::default();
        Self {
            rtol: sys.rtol.unwrap_or(d.rtol),
            atol: sys.atol.unwrap_or(d.atol),
            output_step: sys.output_step.unwrap_or(d.output_step),
            sparse_min: d.sparse_min,
        }
    }
}

/// Sampled states.
#[derive(Clone, Debug, Default)]
pub struct Trace {
    pub t: Vec<f64>,
    pub x: Vec<Vec<f64>>,
    /// Integrator steps taken.
    pub steps: usize,
    /// Why the run stopped early, if it did (what was computed is kept).
    pub failure: Option<String>,
}

/// Segment boundaries: 0, every event time, every SEI arming time, t_end.
pub fn boundaries(sys: &System) -> Vec<f64> {
    let mut b = vec![0.0, sys.t_end];
    b.extend(sys.events.iter().map(|e| e.t));
    b.extend(
        sys.ibrs
            .iter()
            .filter_map(|i| i.sei.as_ref().map(|s| s.armed_at)),
    );
    b.retain(|t| *t >= 0.0 && *t <= sys.t_end);
    b.sort_by(f64::total_cmp);
    b.dedup();
    b
}

/// The progress callback of a simulation: called with the simulated time after each step
/// (or every few steps); `Break` stops the run there, as a run that stopped early
/// ([`Trace::failure`] says "interrupted"). The Python package uses it for Ctrl-C.
pub type Progress<'a> = dyn FnMut(f64) -> std::ops::ControlFlow<()> + 'a;

/// A progress callback that reports nothing and never stops the run.
pub fn quiet(_t: f64) -> std::ops::ControlFlow<()> {
    std::ops::ControlFlow::Continue(())
}

/// The failure text of a run that its progress callback stopped at `t`.
pub fn interrupted_at(t: f64) -> String {
    format!("interrupted at t = {t:.6} s")
}

/// Runs the scenario from its t = 0 equilibrium to `t_end`.
pub fn simulate(sys: &System, opts: &SimOptions, progress: &mut Progress) -> crate::Result<Trace> {
    if sys.start_flat {
        return Err(crate::Error::Usage(
            "simulation.start: \"flat\" is the EMT mode's start; the d-q mode starts at its equilibrium (run with --mode emt)".into(),
        ));
    }
    let mut trace = simulate_stages(sys, opts, progress)?;
    // A failed FMU call stops the run with NaN: its error is the reason to report.
    if let Some(why) = sys.fmu_failure() {
        trace.failure = Some(match trace.failure {
            Some(f) => format!("{f}; an FMU call failed: {why}"),
            None => why,
        });
    }
    Ok(trace)
}

fn simulate_stages(
    sys: &System,
    opts: &SimOptions,
    progress: &mut Progress,
) -> crate::Result<Trace> {
    if !(opts.output_step > 0.0 && opts.rtol > 0.0 && opts.atol > 0.0) {
        return Err(crate::Error::Computation(
            "simulation: rtol, atol and output_step must be positive".into(),
        ));
    }
    let n = sys.nstates();
    let mut x = initial_state(sys)?;
    let nout = (sys.t_end / opts.output_step).round() as usize;
    let mut out_times: Vec<f64> = Vec::new();
    out_times
        .try_reserve_exact(nout.saturating_add(1))
        .map_err(|_| crate::Error::Computation(format!("cannot allocate {nout} output samples")))?;
    out_times.extend((0..=nout).map(|k| (k as f64 * opts.output_step).min(sys.t_end)));
    let mut next = 0;
    let mut trace = Trace::default();
    let all: Vec<usize> = (0..n).collect();
    let sei = crate::analysis::SeiRefs::of(sys)?;
    let wf: Frames<f64> = Frames::uniform(sys, sys.omega_0);
    let wfd: Frames<Dual> = Frames::uniform(sys, sys.omega_0);
    let bounds = boundaries(sys);
    let noise = crate::noise::SensorNoise::of(sys)?;
    let noisy =
        |refs: &[Option<crate::model::SeiRef>], t: f64| -> Vec<Option<crate::model::SeiRef>> {
            refs.iter()
                .enumerate()
                .map(|(k, r)| noise.at(k, *r, t))
                .collect()
        };
    for seg in bounds.windows(2) {
        let (ta, tb) = (seg[0], seg[1]);
        let topo = sys.topology_at(ta);
        let refs = sei.at(sys, ta);
        // Lines that open and IBRs that disconnect here drop their current to zero; those
        // that close or connect start from zero.
        for i in sys.zeroed_states(&topo) {
            x[i] = 0.0;
        }
        let x_start = x.clone();
        let f = |xs: &[f64], t: f64, y: &mut [f64]| {
            let d = sys.rhs(&topo, &wf, &noisy(&refs, t), xs);
            y.copy_from_slice(&d);
        };
        // The noise only shifts the SEI references, which enter the right-hand side
        // additively: the Jacobian does not depend on it.
        let jv = |xs: &[f64], _t: f64, v: &[f64], y: &mut [f64]| {
            let xd: Vec<Dual> = xs
                .iter()
                .zip(v)
                .map(|(&a, &b)| Dual { v: a, d: b })
                .collect();
            let d = sys.rhs(&topo, &wfd, &refs, &xd);
            for (yi, di) in y.iter_mut().zip(d) {
                *yi = di.d;
            }
        };
        let setup = |what: &str, e: diffsol::DiffsolError| {
            crate::Error::Computation(format!("{what} at t = {ta}: {e}"))
        };
        let pattern = (n >= opts.sparse_min)
            .then(|| crate::sparsity::pattern(sys, &topo, &all, &all, 0, true))
            .flatten();
        let end = match pattern {
            Some(pattern) => {
                let eqn = crate::sparse_ode::SegmentEqn::new(f, jv, x_start, &pattern)?;
                let problem = OdeBuilder::<crate::sparse_ode::SparseMat>::new()
                    .t0(ta)
                    .rtol(opts.rtol)
                    .atol([opts.atol])
                    .build_from_eqn(eqn)
                    .map_err(|e| setup("simulation setup", e))?;
                let mut solver = problem
                    .bdf::<diffsol::FaerSparseLU<f64>>()
                    .map_err(|e| setup("BDF setup", e))?;
                solver.config_mut().maximum_number_timesteps = MAX_STEPS;
                drive(
                    &mut solver,
                    ta,
                    tb,
                    &out_times,
                    &mut next,
                    &mut trace,
                    progress,
                )?
            }
            None => {
                let problem = OdeBuilder::<M>::new()
                    .t0(ta)
                    .rtol(opts.rtol)
                    .atol([opts.atol])
                    .rhs_implicit(
                        |xs: &[f64], _p: &[f64], t: f64, y: &mut [f64]| f(xs, t, y),
                        |xs: &[f64], _p: &[f64], t: f64, v: &[f64], y: &mut [f64]| jv(xs, t, v, y),
                    )
                    .init(
                        move |_p: &[f64], _t: f64, y: &mut [f64]| y.copy_from_slice(&x_start),
                        n,
                    )
                    .build()
                    .map_err(|e| setup("simulation setup", e))?;
                let mut solver = problem.bdf::<LS>().map_err(|e| setup("BDF setup", e))?;
                // diffsol's default cap is 5000 steps per solver; noisy runs need more. Ours
                // is a generous bound on the whole run instead.
                solver.config_mut().maximum_number_timesteps = MAX_STEPS;
                drive(
                    &mut solver,
                    ta,
                    tb,
                    &out_times,
                    &mut next,
                    &mut trace,
                    progress,
                )?
            }
        };
        let Some(y) = end else {
            return Ok(trace);
        };
        x = y;
        if x.iter().any(|z| !z.is_finite()) {
            trace.failure = Some(format!("non-finite state at t = {tb}"));
            return Ok(trace);
        }
    }
    Ok(trace)
}

/// Steps one segment's solver to `tb`, sampling every output time it passes into `trace`;
/// the state at `tb`, or `None` when the run stopped there (`trace.failure` says why).
fn drive<'a, Eqn, S>(
    solver: &mut S,
    ta: f64,
    tb: f64,
    out_times: &[f64],
    next: &mut usize,
    trace: &mut Trace,
    progress: &mut Progress,
) -> crate::Result<Option<Vec<f64>>>
where
    Eqn: diffsol::OdeEquations<T = f64> + 'a,
    S: OdeSolverMethod<'a, Eqn>,
{
    solver
        .set_stop_time(tb)
        .map_err(|e| crate::Error::Computation(format!("stop time {tb}: {e}")))?;
    let n = solver.state().y.len();
    let mut window_start = (trace.steps, ta);
    let mut sample = solver.state().y.clone();
    loop {
        let r = solver.step();
        let t_now = solver.state().t;
        // Sample every output time the step has passed.
        while *next < out_times.len() && out_times[*next] <= t_now && out_times[*next] >= ta {
            match solver.interpolate_inplace(out_times[*next], &mut sample) {
                Ok(()) => {
                    let v: Vec<f64> = (0..n).map(|i| sample.get_index(i)).collect();
                    if v.iter().any(|z| !z.is_finite()) {
                        trace.failure =
                            Some(format!("non-finite state at t = {}", out_times[*next]));
                        return Ok(None);
                    }
                    trace.t.push(out_times[*next]);
                    trace.x.push(v);
                }
                Err(e) => {
                    trace.failure = Some(format!("interpolation at t = {}: {e}", out_times[*next]));
                    return Ok(None);
                }
            }
            *next += 1;
        }
        match r {
            Ok(OdeSolverStopReason::TstopReached) => break,
            Ok(_) => {
                trace.steps += 1;
                if progress(t_now).is_break() {
                    trace.failure = Some(interrupted_at(t_now));
                    return Ok(None);
                }
                if trace.steps - window_start.0 >= COLLAPSE_WINDOW {
                    let mean = (t_now - window_start.1) / (trace.steps - window_start.0) as f64;
                    if mean < MIN_MEAN_STEP {
                        trace.failure = Some(format!(
                            "step size collapsed at t = {t_now:.6} s (mean step {mean:.2e} s over the last {COLLAPSE_WINDOW} steps)"
                        ));
                        return Ok(None);
                    }
                    window_start = (trace.steps, t_now);
                }
            }
            Err(e) => {
                trace.failure = Some(format!("integration failed at t = {t_now:.6} s: {e}"));
                return Ok(None);
            }
        }
    }
    let y = &solver.state().y;
    Ok(Some((0..n).map(|i| y.get_index(i)).collect()))
}

/// The right-hand side a d-q run integrates over the segment that starts at `t` (the
/// topology and SEI references in force then, the common frame at ω₀, without sensor
/// noise), for a peer integrator or a binding: [`simulate`] integrates exactly this.
#[derive(Clone, Debug)]
pub struct Segment {
    topo: crate::model::Topology,
    refs: Vec<Option<crate::model::SeiRef>>,
    wf: Frames<f64>,
}

impl Segment {
    /// The segment of `sys` starting at `t`.
    pub fn at(sys: &System, t: f64) -> crate::Result<Segment> {
        Ok(Segment {
            topo: sys.topology_at(t),
            refs: sei_refs(sys, t)?,
            wf: Frames::uniform(sys, sys.omega_0),
        })
    }

    /// ẋ = f(x); `x` must hold [`System::nstates`] values.
    pub fn eval(&self, sys: &System, x: &[f64]) -> crate::Result<Vec<f64>> {
        if x.len() != sys.nstates() {
            return Err(crate::Error::Usage(format!(
                "x: {} values, the system has {} states",
                x.len(),
                sys.nstates()
            )));
        }
        Ok(sys.rhs(&self.topo, &self.wf, &self.refs, x))
    }

    /// The Jacobian's pattern (`[row] = columns`, diagonal included) the sparse BDF uses;
    /// `None` for the droop-only model.
    pub fn pattern(&self, sys: &System) -> Option<Vec<Vec<usize>>> {
        let all: Vec<usize> = (0..sys.nstates()).collect();
        crate::sparsity::pattern(sys, &self.topo, &all, &all, 0, true)
    }

    /// States set to zero when the segment starts (lines that open, inverters that
    /// disconnect), as [`simulate`] does.
    pub fn zeroed(&self, sys: &System) -> Vec<usize> {
        sys.zeroed_states(&self.topo)
    }
}

/// The state [`simulate`] starts from: the equilibrium of the t = 0 topology.
pub fn initial_state(sys: &System) -> crate::Result<Vec<f64>> {
    Ok(solve(sys, &sys.topology_at(0.0), &sei_refs(sys, 0.0)?)
        .map_err(|e| e.context("initial equilibrium"))?
        .x)
}
