//! What a run will cost, estimated before it starts, and the limits it is held to.
//!
//! A run holds its whole output table in memory (every column at every output sample)
//! beside the sampled state, so its memory is, to within a small factor,
//!
//! $$ \text{bytes} \approx 8\,N_\text{samples}\,(n_x + n_\text{columns})\cdot c, \qquad
//!    N_\text{samples} = t_\text{end}/\Delta t_\text{out} + 1, $$
//!
//! with $c = 2$ for the d-q mode and $c = 3$ for the EMT mode (its three-phase columns),
//! plus the tables of sensor noise drawn in advance (four channels per SEI at its rate).
//! The EMT mode takes $t_\text{end}/h$ fixed RK4 steps (from a flat start, $(t_\text{end} +
//! t_\text{warm-up})/h$); the d-q BDF adapts its step, and
//! $t_\text{end}\cdot 10^4$ bounds its step count from above on every case of `specs/`
//! (its steps are rarely shorter than 0.1 ms). A run above [`Budget`] is refused with the
//! estimate and the flag that raises the limit (exit 6).

use crate::model::System;
use sei_io::limit::{check, LimitError};

/// The limits of one run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Budget {
    /// Largest estimated memory (bytes); `--max-memory` (GiB).
    pub max_bytes: f64,
    /// Largest estimated step count; `--max-steps`.
    pub max_steps: f64,
    /// Most states of the system; `--max-states`. The equilibrium, the eigenanalysis and the
    /// BDF's Jacobian are dense: their memory grows as n², their time as n³.
    pub max_states: usize,
}

/// Default `--max-states` of a system for the dense analyses (`grid-sim eig`, `sweep`):
/// about 200 detailed inverters, where the dense equilibrium and eigenanalysis take tens of
/// seconds and most of a gigabyte.
pub const DEFAULT_MAX_STATES: usize = 3000;

/// Default `--max-states` where every step is sparse at that size (`grid-sim run` and
/// `reproduce`: the Newton from 400 unknowns, the BDF from 200 states, the stage
/// eigenanalysis from 2000; `grid-sim eig --sparse`): about 1300 detailed inverters. The
/// 1000-inverter run takes 7 s and the sparse eigenanalysis of one stage about a minute
/// (`docs/performance.md`).
pub const SPARSE_MAX_STATES: usize = 20_000;

/// Default `--max-memory`, GiB.
pub const DEFAULT_MAX_MEMORY_GIB: f64 = 4.0;
/// Default `--max-steps`.
pub const DEFAULT_MAX_STEPS: f64 = 5e7;
/// BDF steps per simulated second assumed by the d-q estimate.
pub const DQ_STEPS_PER_SECOND: f64 = 1e4;

impl Default for Budget {
    fn default() -> Self {
        Self {
            max_bytes: sei_io::limit::gib(DEFAULT_MAX_MEMORY_GIB),
            max_steps: DEFAULT_MAX_STEPS,
            max_states: DEFAULT_MAX_STATES,
        }
    }
}

/// The estimate of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// Output samples.
    pub samples: f64,
    /// Bytes held in memory.
    pub bytes: f64,
    /// Integration steps.
    pub steps: f64,
    /// States of the system.
    pub states: usize,
}

/// The estimate of a run of `sys` sampled every `output_step` s; `emt_step` is the EMT
/// integration step (`None`: the d-q mode).
pub fn estimate(sys: &System, output_step: f64, emt_step: Option<f64>) -> Estimate {
    let samples = sys.t_end / output_step + 1.0;
    let width = (sys.nstates() + crate::output::all_columns(sys).len()) as f64;
    // Sensor noise is drawn in advance: a table per SEI channel, at its rate.
    let noise: f64 = sys
        .ibrs
        .iter()
        .filter_map(|i| i.sei.as_ref().and_then(|z| z.noise.as_ref()))
        .map(|n| 8.0 * 4.0 * (sys.t_end * n.rate_hz + 2.0))
        .sum();
    let (factor, steps) = match emt_step {
        // A flat start integrates its warm-up too.
        Some(h) => (
            3.0,
            (sys.t_end + if sys.flat_start() { sys.warm_up } else { 0.0 }) / h,
        ),
        None => (2.0, sys.t_end * DQ_STEPS_PER_SECOND),
    };
    Estimate {
        samples,
        bytes: 8.0 * samples * width * factor + noise,
        steps,
        states: sys.nstates(),
    }
}

impl Budget {
    /// Refuses a system of more states than the dense linear algebra is allowed.
    pub fn check_states(&self, n: usize) -> Result<(), LimitError> {
        check(
            "states of the system",
            n as f64,
            self.max_states as f64,
            "states",
            "raise --max-states (the dense analyses grow as n^3 in time and n^2 in memory; the sparse ones about linearly)",
        )
    }
}

/// This machine's memory (bytes), where the system says (Linux: `MemTotal`).
pub fn machine_memory() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024.0)
}

impl Budget {
    /// Refuses an estimate above the limits, or above this machine's memory whatever the
    /// limit says (a run that cannot fit would be killed, not refused).
    pub fn check(&self, e: &Estimate) -> Result<(), LimitError> {
        self.check_states(e.states)?;
        check(
            "memory of the run (output table and sampled state)",
            e.bytes,
            self.max_bytes,
            "bytes",
            "use a larger --output-step, a shorter t_end, `record` fewer columns, or raise --max-memory (GiB)",
        )?;
        if let Some(m) = machine_memory() {
            check(
                "memory of the run (output table and sampled state)",
                e.bytes,
                m,
                "bytes",
                "this is more than the machine has; use a larger --output-step or a shorter t_end",
            )?;
        }
        check(
            "integration steps",
            e.steps,
            self.max_steps,
            "steps",
            "use a shorter t_end or a larger --step, or raise --max-steps",
        )
    }
}
