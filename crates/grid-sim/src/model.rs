//! The networked-microgrid model as a scenario describes it: inverters (GFM or GFL) on
//! buses, RL lines, loads, SEIs, the timed events, and the layout of the state vector.
//! It is built from a scenario by [`crate::build`]; the equations are in
//! [`crate::dynamics`].
//!
//! ## State vector
//! Per IBR, a block whose first state is its angle `delta` and, in the detailed model,
//! whose last four are `v_od, v_oq` and the coupling-inductor current `i_gD, i_gQ` (common
//! frame, from the IBR to its bus):
//! - GFM, detailed (13): `delta, P, Q, phi_d, phi_q, gamma_d, gamma_q, i_ld, i_lq, v_od,
//!   v_oq, i_gD, i_gQ` (Appendix `app: GFM_IBR`);
//! - GFL, detailed (10): `delta, eta, gamma_d, gamma_q, i_ld, i_lq, v_od, v_oq, i_gD, i_gQ`
//!   (Appendix `app: GFL_IBR`; `delta` is the PLL angle, `eta` its integrator);
//! - GFM, droop-only (3): `delta, P, Q`.
//!
//! Then per line (detailed model only) `i_D, i_Q` (from → to), and per bus that ever has a
//! constant-power load its filtered squared voltage magnitude `V_f`. An open line or a
//! disconnected IBR keeps zero current and is left out of the equilibrium and the
//! linearisation; a line or an IBR connects with zero current.

use crate::fmu_ibr::FmuIbr;
use crate::scenario::Fidelity;
use std::sync::Arc;

/// Default DC-link voltage (V): the benchmark inverters' bridge voltage peaks near 330 V, so
/// the modulation index is about 0.8 and sine-triangle PWM stays linear through 20% transients.
pub const DEFAULT_V_DC: f64 = 800.0;

/// State names of a detailed GFM block.
pub const GFM_STATES: [&str; 13] = crate::layout::gfm::NAMES;
/// State names of a detailed GFL block.
pub const GFL_STATES: [&str; 10] = crate::layout::gfl::NAMES;
/// State names of a droop-only GFM block.
pub const DROOP_STATES: [&str; 3] = crate::layout::droop::NAMES;

/// SEI parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Sei {
    pub alpha: f64,
    pub beta: f64,
    pub kappa: f64,
    pub armed_at: f64,
    pub noise: Option<Noise>,
}

/// Sensor-noise settings of an SEI.
#[derive(Clone, Debug, PartialEq)]
pub struct Noise {
    pub snr_db: f64,
    pub seed: u64,
    pub rate_hz: f64,
}

/// An inverter's model and parameters.
/// An inverter's model: its parameter set, as `sei-ibr` declares it (the type the
/// manufacturer's linear model is built from; the simulator reads the same values).
pub use sei_ibr::IbrParams as IbrModel;

/// The names of an inverter's states under `fidelity` (declared in [`crate::layout`]).
pub fn state_names(model: &IbrModel, fidelity: Fidelity) -> &'static [&'static str] {
    match (model, fidelity) {
        (IbrModel::Gfm(_), Fidelity::Detailed) => &GFM_STATES,
        (IbrModel::Gfl(_), Fidelity::Detailed) => &GFL_STATES,
        (_, Fidelity::Droop) => &DROOP_STATES,
    }
}

/// What an inverter is: the model of a parameter file, or a black box (an FMU on the d-q
/// port, [`crate::fmu_ibr`]; detailed model only).
#[derive(Clone, Debug)]
pub enum Inverter {
    Params(IbrModel),
    Fmu(Arc<FmuIbr>),
}

impl Inverter {
    /// The parameter file's model (`None`: an FMU).
    pub fn params(&self) -> Option<&IbrModel> {
        match self {
            Inverter::Params(m) => Some(m),
            Inverter::Fmu(_) => None,
        }
    }

    /// The FMU (`None`: a parameter file).
    pub fn fmu(&self) -> Option<&FmuIbr> {
        match self {
            Inverter::Params(_) => None,
            Inverter::Fmu(f) => Some(f),
        }
    }

    /// An FMU on the three-phase port (co-simulated only).
    pub fn is_three_phase(&self) -> bool {
        self.fmu()
            .is_some_and(|f| f.port == sei_fmi::port::Port::Abc)
    }

    /// An FMU without a d-q model: three-phase, or co-simulation only (an operator's
    /// export); it runs in the EMT mode only, from the flat start.
    pub fn is_co_simulated_only(&self) -> bool {
        self.fmu().is_some_and(|f| !f.model_exchange)
    }

    /// A grid-forming parameter-file inverter.
    pub fn is_gfm(&self) -> bool {
        matches!(self, Inverter::Params(IbrModel::Gfm(_)))
    }

    /// May set an island's voltage and frequency: a GFM, or a black box (whose control the
    /// tool cannot see; if it does not form the grid, the steady-state solve says so).
    pub fn may_form_grid(&self) -> bool {
        matches!(self, Inverter::Params(IbrModel::Gfm(_)) | Inverter::Fmu(_))
    }

    /// Coupling inductor (r_c Ω, L_c H).
    pub fn coupling(&self) -> (f64, f64) {
        match self {
            Inverter::Params(m) => m.coupling(),
            Inverter::Fmu(f) => f.coupling,
        }
    }

    /// Rated terminal voltage (V, peak phase): an FMU's no-load |v_o|.
    pub fn v0(&self) -> f64 {
        match self {
            Inverter::Params(m) => m.v0(),
            Inverter::Fmu(f) => f.y0[0].hypot(f.y0[1]),
        }
    }

    /// Nominal frequency (rad/s): an FMU's no-load ω.
    pub fn omega_0(&self) -> f64 {
        match self {
            Inverter::Params(m) => m.omega_0(),
            Inverter::Fmu(f) => f.y0[2],
        }
    }

    /// Number of states of the block under `fidelity`.
    pub fn n_states(&self, fidelity: Fidelity) -> usize {
        match self {
            Inverter::Params(m) => state_names(m, fidelity).len(),
            Inverter::Fmu(f) => f.n() + 3,
        }
    }

    /// Names of the block's states under `fidelity` (an FMU's: `delta`, its own, `i_gD`,
    /// `i_gQ`).
    pub fn state_names(&self, fidelity: Fidelity) -> Vec<String> {
        match self {
            Inverter::Params(m) => state_names(m, fidelity)
                .iter()
                .map(|s| s.to_string())
                .collect(),
            Inverter::Fmu(f) => std::iter::once("delta".to_string())
                .chain(f.states.iter().cloned())
                .chain(["i_gD".to_string(), "i_gQ".to_string()])
                .collect(),
        }
    }
}

/// An inverter on a bus.
#[derive(Clone, Debug)]
pub struct Ibr {
    pub name: String,
    pub model: Inverter,
    pub bus: usize,
    /// Connected to its bus at t = 0.
    pub connected0: bool,
    pub sei: Option<Sei>,
}

/// The measurement filter of a constant-power load: conductance P/(3/2·V_f) from the
/// filtered squared voltage magnitude V_f (a state), constant impedance below v_min.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CplFilter {
    pub v_min: f64,
    pub tau: f64,
}

/// A load: a conductance to the neutral (a resistive load, S), an R + L branch (Ω, H),
/// or a constant power P (W) + jQ (var).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Load {
    pub g: f64,
    pub rl: Option<(f64, f64)>,
    pub p: f64,
    pub q: f64,
}

impl Load {
    /// No load.
    pub const NONE: Load = Load {
        g: 0.0,
        rl: None,
        p: 0.0,
        q: 0.0,
    };
}

/// A bus.
#[derive(Clone, Debug)]
pub struct Bus {
    pub name: String,
    /// Conductance of the virtual node resistor r_N (0 without one).
    pub g_n: f64,
    /// The load at t = 0.
    pub load0: Load,
    /// Present when the bus has a constant-power load at some time.
    pub cpl: Option<CplFilter>,
    /// The bus has an R + L load at some time (its branch current is a state).
    pub rl: bool,
}

/// An RL line.
#[derive(Clone, Debug)]
pub struct Line {
    pub name: String,
    pub from: usize,
    pub to: usize,
    pub r: f64,
    pub l: f64,
    pub closed0: bool,
}

/// What an event does.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// Close (true) or open a line.
    Line { line: usize, close: bool },
    /// Replace a bus's load.
    Load { bus: usize, load: Load },
    /// Connect (true) or disconnect an IBR from its bus.
    Ibr { ibr: usize, connect: bool },
}

/// A timed event.
#[derive(Clone, Debug)]
pub struct Event {
    pub t: f64,
    pub action: Action,
}

/// The assembled system.
#[derive(Clone, Debug)]
pub struct System {
    pub name: String,
    pub omega_0: f64,
    pub fidelity: Fidelity,
    pub buses: Vec<Bus>,
    pub ibrs: Vec<Ibr>,
    pub lines: Vec<Line>,
    pub events: Vec<Event>,
    pub t_end: f64,
    /// Windows for the SEI energy report.
    pub energy_windows: Vec<[f64; 2]>,
    /// Integration settings from the scenario (`None`: the tool's default).
    pub rtol: Option<f64>,
    pub atol: Option<f64>,
    pub output_step: Option<f64>,
    /// Time-series columns to write (`None`: all).
    pub record: Option<Vec<String>>,
    /// Centres of the EMT zoom windows (`None`: the events and the end).
    pub zoom: Option<Vec<f64>>,
    /// The EMT mode's warm-up from the flat start (s).
    pub warm_up: f64,
    /// `simulation.start` is `"flat"`: the EMT mode starts flat even without three-phase
    /// FMU inverters (to compare a parameter file's run with theirs).
    pub start_flat: bool,
    /// DC-link voltage of the converters (V).
    pub v_dc: f64,
    /// First state of each IBR's block.
    pub(crate) offsets: Vec<usize>,
    /// Number of IBR states.
    pub(crate) n_ibr_states: usize,
    /// Buses with a constant-power load at some time.
    pub(crate) cpl_buses: Vec<usize>,
    /// Buses with an R + L load at some time.
    pub(crate) rl_buses: Vec<usize>,
}

/// The network in force during a stage: which lines are closed, which IBRs connected, and
/// every bus's conductance to the neutral (resistive load ∥ r_N), R + L load branch and
/// constant power P + jQ.
#[derive(Clone, Debug, PartialEq)]
pub struct Topology {
    pub closed: Vec<bool>,
    pub connected: Vec<bool>,
    pub g: Vec<f64>,
    pub rl: Vec<Option<(f64, f64)>>,
    pub p: Vec<f64>,
    pub q: Vec<f64>,
}

/// SEI references of one IBR (own frame, current into the IBR).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeiRef {
    pub v_hat: [f64; 2],
    pub i_hat: [f64; 2],
}

impl System {
    /// Why the d-q model cannot run `self`: an FMU inverter without a d-q model (the
    /// three-phase port, or co-simulation only; `None`: it can). Every d-q computation
    /// starts with an equilibrium ([`crate::equilibrium::solve`]), which asks this first.
    pub fn dq_refusal(&self) -> Option<crate::Error> {
        let (k, ibr) = self
            .ibrs
            .iter()
            .enumerate()
            .find(|(_, i)| i.model.is_co_simulated_only())?;
        let why = if ibr.model.is_three_phase() {
            "its FMU has the three-phase port, which has no d-q model"
        } else {
            "its FMU is co-simulation only (no model exchange: an operator's export), which has no d-q model"
        };
        Some(crate::Error::Usage(format!(
            "IBR {} (ibrs[{k}].fmu): {why}: run the scenario with --mode emt (its verdicts then come from the waveforms)",
            sei_io::text::line(&ibr.name)
        )))
    }

    /// Whether an EMT run starts from a flat start and a warm-up ([`crate::emt`]) instead
    /// of the d-q equilibrium: `simulation.start` says so, or some inverter is an FMU
    /// without a d-q model.
    pub fn flat_start(&self) -> bool {
        self.start_flat || self.ibrs.iter().any(|i| i.model.is_co_simulated_only())
    }

    /// Number of states.
    pub fn nstates(&self) -> usize {
        self.n_ibr_states + self.n_line_states() + self.n_rl_states() + self.cpl_buses().len()
    }

    fn n_rl_states(&self) -> usize {
        match self.fidelity {
            Fidelity::Detailed => 2 * self.rl_buses.len(),
            Fidelity::Droop => 0,
        }
    }

    /// Index of the `i_D` of bus `b`'s R + L load branch (detailed model, buses that have
    /// one at some time).
    pub fn rl_state(&self, b: usize) -> Option<usize> {
        let c = self.rl_buses.iter().position(|&x| x == b)?;
        (self.fidelity == Fidelity::Detailed)
            .then(|| self.n_ibr_states + self.n_line_states() + 2 * c)
    }

    fn n_line_states(&self) -> usize {
        match self.fidelity {
            Fidelity::Detailed => 2 * self.lines.len(),
            Fidelity::Droop => 0,
        }
    }

    /// First state of IBR `k`'s block (its `delta`).
    pub fn ibr_offset(&self, k: usize) -> usize {
        self.offsets[k]
    }

    /// Number of states of IBR `k`'s block.
    pub fn ibr_len(&self, k: usize) -> usize {
        self.ibrs[k].model.n_states(self.fidelity)
    }

    /// Index of IBR `k`'s `v_od` (detailed model).
    /// (`None` for an FMU, whose v_o is an output, not a state.)
    pub fn vo_index(&self, k: usize) -> Option<usize> {
        let m = self.ibrs[k].model.params()?;
        (self.fidelity == Fidelity::Detailed)
            .then(|| self.offsets[k] + crate::dynamics::n_control(m) + crate::layout::filter::V_OD)
    }

    /// Index of IBR `k`'s `i_gD` (detailed model).
    pub fn ig_index(&self, k: usize) -> Option<usize> {
        (self.fidelity == Fidelity::Detailed).then(|| {
            self.offsets[k]
                + match &self.ibrs[k].model {
                    Inverter::Params(IbrModel::Gfm(_)) => crate::layout::gfm::I_GD,
                    Inverter::Params(IbrModel::Gfl(_)) => crate::layout::gfl::I_GD,
                    Inverter::Fmu(f) => 1 + f.n(),
                }
        })
    }

    /// Index of line `j`'s `i_D` (detailed model).
    pub fn line_state(&self, j: usize) -> Option<usize> {
        (self.fidelity == Fidelity::Detailed).then(|| self.n_ibr_states + 2 * j)
    }

    /// Buses with a constant-power load at some time, in order; their filter states come last.
    pub fn cpl_buses(&self) -> &[usize] {
        &self.cpl_buses
    }

    /// State index of the filtered voltage of the c-th constant-power-load bus.
    pub fn cpl_offset(&self, c: usize) -> usize {
        self.n_ibr_states + self.n_line_states() + self.n_rl_states() + c
    }

    /// State names like `IBR2.phi_d`, `line tie.i_D`, `bus 1.V_f`.
    pub fn state_names(&self) -> Vec<String> {
        let mut v = Vec::new();
        for ibr in &self.ibrs {
            for s in ibr.model.state_names(self.fidelity) {
                v.push(format!("{}.{s}", ibr.name));
            }
        }
        if self.fidelity == Fidelity::Detailed {
            for l in &self.lines {
                v.push(format!("line {}.i_D", l.name));
                v.push(format!("line {}.i_Q", l.name));
            }
            for &b in &self.rl_buses {
                v.push(format!("bus {}.load_i_D", self.buses[b].name));
                v.push(format!("bus {}.load_i_Q", self.buses[b].name));
            }
        }
        for b in self.cpl_buses() {
            v.push(format!("bus {}.V_f", self.buses[*b].name));
        }
        v
    }

    /// The first failed call of an FMU inverter (first in time: the others may have failed
    /// on its NaN), if any: why the equations gave NaN, with the inverter named.
    pub fn fmu_failure(&self) -> Option<String> {
        self.ibrs
            .iter()
            .enumerate()
            .filter_map(|(k, i)| {
                let (order, why) = i.model.fmu()?.failure()?;
                Some((order, k, why))
            })
            .min_by_key(|(order, _, _)| *order)
            .map(|(_, k, why)| {
                format!(
                    "IBR {} (ibrs[{k}].fmu): {why}",
                    sei_io::text::line(&self.ibrs[k].name)
                )
            })
    }

    /// The topology in force at time t (events at exactly t have happened).
    pub fn topology_at(&self, t: f64) -> Topology {
        let mut topo = Topology {
            closed: self.lines.iter().map(|l| l.closed0).collect(),
            connected: self.ibrs.iter().map(|x| x.connected0).collect(),
            g: self.buses.iter().map(|b| b.g_n + b.load0.g).collect(),
            rl: self.buses.iter().map(|b| b.load0.rl).collect(),
            p: self.buses.iter().map(|b| b.load0.p).collect(),
            q: self.buses.iter().map(|b| b.load0.q).collect(),
        };
        for e in self.events.iter().filter(|e| e.t <= t) {
            match e.action {
                Action::Line { line, close } => topo.closed[line] = close,
                Action::Ibr { ibr, connect } => topo.connected[ibr] = connect,
                Action::Load { bus, load } => {
                    topo.g[bus] = self.buses[bus].g_n + load.g;
                    topo.rl[bus] = load.rl;
                    topo.p[bus] = load.p;
                    topo.q[bus] = load.q;
                }
            }
        }
        topo
    }

    /// Topology stages: (start time, topology), one per distinct event time.
    pub fn stages(&self) -> Vec<(f64, Topology)> {
        self.stage_times()
            .iter()
            .map(|&t| (t, self.topology_at(t)))
            .collect()
    }

    /// Start times of the stages: 0 and every distinct event time.
    pub fn stage_times(&self) -> Vec<f64> {
        let mut times = vec![0.0];
        for e in &self.events {
            if times.last().is_none_or(|&t| e.t > t) {
                times.push(e.t);
            }
        }
        times
    }

    /// Islands: sets of buses connected by closed lines.
    pub fn islands(&self, topo: &Topology) -> Vec<Vec<usize>> {
        let nb = self.buses.len();
        let mut comp = vec![usize::MAX; nb];
        let mut out = Vec::new();
        for start in 0..nb {
            if comp[start] != usize::MAX {
                continue;
            }
            let id = out.len();
            let mut stack = vec![start];
            let mut members = Vec::new();
            comp[start] = id;
            while let Some(b) = stack.pop() {
                members.push(b);
                for (j, l) in self.lines.iter().enumerate() {
                    if !topo.closed[j] {
                        continue;
                    }
                    let other = if l.from == b {
                        l.to
                    } else if l.to == b {
                        l.from
                    } else {
                        continue;
                    };
                    if comp[other] == usize::MAX {
                        comp[other] = id;
                        stack.push(other);
                    }
                }
            }
            members.sort_unstable();
            out.push(members);
        }
        out
    }

    /// Indices of the states that evolve in `topo` (open lines and the coupling currents of
    /// disconnected IBRs are frozen at zero).
    pub fn active_states(&self, topo: &Topology) -> Vec<usize> {
        let mut v = Vec::new();
        for k in 0..self.ibrs.len() {
            let o = self.offsets[k];
            let n = self.ibr_len(k);
            let frozen = if topo.connected[k] {
                None
            } else {
                self.ig_index(k)
            };
            v.extend((o..o + n).filter(|&i| frozen.is_none_or(|g| i != g && i != g + 1)));
        }
        for (j, &c) in topo.closed.iter().enumerate() {
            if let (true, Some(o)) = (c, self.line_state(j)) {
                v.extend([o, o + 1]);
            }
        }
        for &b in &self.rl_buses {
            if let (Some(_), Some(o)) = (topo.rl[b], self.rl_state(b)) {
                v.extend([o, o + 1]);
            }
        }
        v.extend((0..self.cpl_buses().len()).map(|c| self.cpl_offset(c)));
        v
    }

    /// The states that a topology change resets to zero: currents of lines that are open,
    /// of IBRs that are disconnected and of R + L loads that are removed in `topo`.
    pub fn zeroed_states(&self, topo: &Topology) -> Vec<usize> {
        let mut v = Vec::new();
        for (j, &c) in topo.closed.iter().enumerate() {
            if let (false, Some(o)) = (c, self.line_state(j)) {
                v.extend([o, o + 1]);
            }
        }
        for (k, &c) in topo.connected.iter().enumerate() {
            if let (false, Some(o)) = (c, self.ig_index(k)) {
                v.extend([o, o + 1]);
            }
        }
        for &b in &self.rl_buses {
            if let (None, Some(o)) = (topo.rl[b], self.rl_state(b)) {
                v.extend([o, o + 1]);
            }
        }
        v
    }
}
