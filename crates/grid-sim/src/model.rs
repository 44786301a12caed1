//! The networked-microgrid model as a scenario describes it: inverters (GFM or GFL) on
//! buses, RL lines, loads, SEIs, the timed events, and the layout of the state vector.
//! The equations themselves are in [`crate::dynamics`].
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

use crate::scenario::{resolve, Fidelity, LoadSpec, Scenario};
use sei_ibr::params::{GflParams, GfmParams};
use std::path::Path;

/// Default DC-link voltage (V): the benchmark inverters' bridge voltage peaks near 330 V, so
/// the modulation index is about 0.8 and sine-triangle PWM stays linear through 20% transients.
pub const DEFAULT_V_DC: f64 = 800.0;

/// State names of a detailed GFM block.
pub const GFM_STATES: [&str; 13] = [
    "delta", "P", "Q", "phi_d", "phi_q", "gamma_d", "gamma_q", "i_ld", "i_lq", "v_od", "v_oq",
    "i_gD", "i_gQ",
];
/// State names of a detailed GFL block.
pub const GFL_STATES: [&str; 10] = [
    "delta", "eta", "gamma_d", "gamma_q", "i_ld", "i_lq", "v_od", "v_oq", "i_gD", "i_gQ",
];
/// State names of a droop-only GFM block.
pub const DROOP_STATES: [&str; 3] = ["delta", "P", "Q"];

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
#[derive(Clone, Debug)]
pub enum IbrModel {
    Gfm(GfmParams),
    Gfl(GflParams),
}

impl IbrModel {
    pub fn omega_0(&self) -> f64 {
        match self {
            IbrModel::Gfm(p) => p.omega_0,
            IbrModel::Gfl(p) => p.omega_0,
        }
    }
    pub fn v0(&self) -> f64 {
        match self {
            IbrModel::Gfm(p) => p.v0,
            IbrModel::Gfl(p) => p.v0,
        }
    }
    /// Coupling inductor (r_c, L_c).
    pub fn coupling(&self) -> (f64, f64) {
        match self {
            IbrModel::Gfm(p) => (p.rc, p.lc),
            IbrModel::Gfl(p) => (p.rc, p.lc),
        }
    }
    /// The names of its states under `fidelity`.
    pub fn state_names(&self, fidelity: Fidelity) -> &'static [&'static str] {
        match (self, fidelity) {
            (IbrModel::Gfm(_), Fidelity::Detailed) => &GFM_STATES,
            (IbrModel::Gfl(_), Fidelity::Detailed) => &GFL_STATES,
            (_, Fidelity::Droop) => &DROOP_STATES,
        }
    }
}

/// An inverter on a bus.
#[derive(Clone, Debug)]
pub struct Ibr {
    pub name: String,
    pub model: IbrModel,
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
    const NONE: Load = Load {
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
    /// DC-link voltage of the converters (V).
    pub v_dc: f64,
    /// First state of each IBR's block.
    offsets: Vec<usize>,
    /// Number of IBR states.
    n_ibr_states: usize,
    /// Buses with a constant-power load at some time.
    cpl_buses: Vec<usize>,
    /// Buses with an R + L load at some time.
    rl_buses: Vec<usize>,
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

fn bad(field: String, detail: impl Into<String>) -> String {
    format!("{field}: {}", detail.into())
}

fn pos(field: String, x: f64) -> Result<(), String> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(bad(
            field,
            format!("must be a finite positive number, got {x}"),
        ))
    }
}

/// Validates a load (`field` names it) into a [`Load`] and, for a constant-power load, its
/// measurement filter.
fn load_from(field: &str, l: &LoadSpec) -> Result<(Load, Option<CplFilter>), String> {
    let cpl_only = l.q.is_some() || l.v_min.is_some() || l.tau.is_some();
    match (l.r, l.p) {
        (Some(r), None) => {
            pos(format!("{field}.r"), r)?;
            if cpl_only {
                return Err(bad(
                    field.into(),
                    "q, v_min and tau belong to a constant-power load (p)",
                ));
            }
            match l.l {
                None => Ok((Load { g: 1.0 / r, ..Load::NONE }, None)),
                Some(ind) => {
                    pos(format!("{field}.l"), ind)?;
                    Ok((
                        Load {
                            rl: Some((r, ind)),
                            ..Load::NONE
                        },
                        None,
                    ))
                }
            }
        }
        (None, Some(pw)) => {
            pos(format!("{field}.p"), pw)?;
            if l.l.is_some() {
                return Err(bad(
                    format!("{field}.l"),
                    "l belongs to a constant-impedance load (r)",
                ));
            }
            let q = l.q.unwrap_or(0.0);
            if !q.is_finite() {
                return Err(bad(format!("{field}.q"), "must be finite"));
            }
            let v_min = l.v_min.unwrap_or(0.7 * 220.0 * 2f64.sqrt());
            pos(format!("{field}.v_min"), v_min)?;
            let tau = l.tau.unwrap_or(0.02);
            pos(format!("{field}.tau"), tau)?;
            Ok((
                Load {
                    p: pw,
                    q,
                    ..Load::NONE
                },
                Some(CplFilter { v_min, tau }),
            ))
        }
        (None, None) if !cpl_only && l.l.is_none() => Ok((Load::NONE, None)),
        _ => Err(bad(
            field.into(),
            "give exactly one of \"r\" (constant impedance, with \"l\" for R + L) or \"p\" (constant power)",
        )),
    }
}

fn opt_pos(field: &str, x: Option<f64>) -> Result<Option<f64>, String> {
    if let Some(v) = x {
        pos(field.into(), v)?;
    }
    Ok(x)
}

impl System {
    /// Validates a scenario and assembles the system; `base` resolves relative paths.
    pub fn build(sc: &Scenario, base: &Path) -> Result<System, String> {
        Self::build_with(sc, base, &|p: &Path| std::fs::read_to_string(p))
    }

    /// As [`System::build`], reading referenced files through `read` (e.g. embedded copies).
    pub fn build_with(
        sc: &Scenario,
        base: &Path,
        read: &dyn Fn(&Path) -> std::io::Result<String>,
    ) -> Result<System, String> {
        pos("omega_0".into(), sc.omega_0)?;
        let sim = &sc.simulation;
        pos("simulation.t_end".into(), sim.t_end)?;
        let fidelity = sim.model;
        let mut buses: Vec<Bus> = Vec::new();
        for (i, b) in sc.buses.iter().enumerate() {
            if buses.iter().any(|x| x.name == b.name) {
                return Err(bad(
                    format!("buses[{i}].name"),
                    format!("duplicate bus \"{}\"", b.name),
                ));
            }
            let (load0, cpl) = match &b.load {
                Some(l) => load_from(&format!("buses[{i}].load"), l)?,
                None => (Load::NONE, None),
            };
            let g_n = match b.r_n {
                Some(rn) => {
                    pos(format!("buses[{i}].r_n"), rn)?;
                    1.0 / rn
                }
                None => 0.0,
            };
            buses.push(Bus {
                name: b.name.clone(),
                g_n,
                load0,
                cpl,
                rl: load0.rl.is_some(),
            });
        }
        let bus_of = |buses: &[Bus], field: String, name: &str| -> Result<usize, String> {
            buses
                .iter()
                .position(|b| b.name == name)
                .ok_or_else(|| bad(field, format!("bus \"{name}\" does not exist")))
        };
        let mut ibrs: Vec<Ibr> = Vec::new();
        for (i, s) in sc.ibrs.iter().enumerate() {
            if ibrs.iter().any(|x| x.name == s.name) {
                return Err(bad(
                    format!("ibrs[{i}].name"),
                    format!("duplicate IBR \"{}\"", s.name),
                ));
            }
            let model = ibr_model(s, i, base, read)?;
            if let (IbrModel::Gfl(_), Fidelity::Droop) = (&model, fidelity) {
                return Err(bad(
                    format!("ibrs[{i}].params"),
                    "the droop-only model (simulation.model = \"droop\") covers grid-forming IBRs only",
                ));
            }
            if let (IbrModel::Gfl(_), false) = (&model, s.connected) {
                return Err(bad(
                    format!("ibrs[{i}].connected"),
                    "a grid-following IBR cannot run without a grid to follow; start it connected",
                ));
            }
            let sei =
                match &s.sei {
                    None => None,
                    Some(_) if fidelity == Fidelity::Droop => return Err(bad(
                        format!("ibrs[{i}].sei"),
                        "an SEI acts in the EMT time scale, which the droop-only model leaves out",
                    )),
                    Some(z) => Some(sei_from(
                        z,
                        base,
                        read,
                        &format!("ibrs[{i}].sei"),
                        sim.t_end,
                    )?),
                };
            ibrs.push(Ibr {
                name: s.name.clone(),
                model,
                bus: bus_of(&buses, format!("ibrs[{i}].bus"), &s.bus)?,
                connected0: s.connected,
                sei,
            });
        }
        if ibrs.is_empty() {
            return Err(bad("ibrs".into(), "a scenario needs at least one IBR"));
        }
        let mut lines: Vec<Line> = Vec::new();
        for (i, l) in sc.lines.iter().enumerate() {
            if lines.iter().any(|x| x.name == l.name) {
                return Err(bad(
                    format!("lines[{i}].name"),
                    format!("duplicate line \"{}\"", l.name),
                ));
            }
            let from = bus_of(&buses, format!("lines[{i}].from"), &l.from)?;
            let to = bus_of(&buses, format!("lines[{i}].to"), &l.to)?;
            if from == to {
                return Err(bad(format!("lines[{i}]"), "from and to are the same bus"));
            }
            pos(format!("lines[{i}].r"), l.r)?;
            pos(format!("lines[{i}].l"), l.l)?;
            lines.push(Line {
                name: l.name.clone(),
                from,
                to,
                r: l.r,
                l: l.l,
                closed0: l.closed,
            });
        }
        let mut events = Vec::new();
        for (i, e) in sc.events.iter().enumerate() {
            let field = format!("events[{i}]");
            if !(e.t.is_finite() && e.t >= 0.0) {
                return Err(bad(format!("{field}.t"), "must be a finite time >= 0"));
            }
            if e.t > sim.t_end {
                return Err(bad(
                    format!("{field}.t"),
                    format!("{} is after simulation.t_end = {}", e.t, sim.t_end),
                ));
            }
            let given = [
                e.close.is_some(),
                e.open.is_some(),
                e.load.is_some(),
                e.connect.is_some(),
                e.disconnect.is_some(),
            ];
            if given.iter().filter(|g| **g).count() != 1 {
                return Err(bad(
                    field,
                    "give exactly one of \"close\", \"open\" (a line), \"load\" (a load step), \"connect\", \"disconnect\" (an IBR)",
                ));
            }
            let line_of = |key: &str, name: &str| {
                lines.iter().position(|l| l.name == name).ok_or_else(|| {
                    bad(
                        format!("{field}.{key}"),
                        format!("line \"{name}\" does not exist"),
                    )
                })
            };
            let ibr_of = |key: &str, name: &str| {
                ibrs.iter().position(|x| x.name == name).ok_or_else(|| {
                    bad(
                        format!("{field}.{key}"),
                        format!("IBR \"{name}\" does not exist"),
                    )
                })
            };
            let action = if let Some(n) = &e.close {
                Action::Line {
                    line: line_of("close", n)?,
                    close: true,
                }
            } else if let Some(n) = &e.open {
                Action::Line {
                    line: line_of("open", n)?,
                    close: false,
                }
            } else if let Some(n) = &e.connect {
                Action::Ibr {
                    ibr: ibr_of("connect", n)?,
                    connect: true,
                }
            } else if let Some(n) = &e.disconnect {
                let k = ibr_of("disconnect", n)?;
                if matches!(ibrs[k].model, IbrModel::Gfl(_)) {
                    return Err(bad(
                        format!("{field}.disconnect"),
                        format!(
                            "\"{n}\" is grid-following: it cannot run without a grid to follow"
                        ),
                    ));
                }
                Action::Ibr {
                    ibr: k,
                    connect: false,
                }
            } else if let Some(ls) = &e.load {
                let b = bus_of(&buses, format!("{field}.load.bus"), &ls.bus)?;
                let (load, filter) = load_from(&format!("{field}.load"), &ls.load())?;
                if let Some(f) = filter {
                    match buses[b].cpl {
                        Some(old) if old != f => {
                            return Err(bad(
                                format!("{field}.load"),
                                format!("bus \"{}\" already has a constant-power load with v_min = {}, tau = {}; a load step keeps them", ls.bus, old.v_min, old.tau),
                            ))
                        }
                        _ => buses[b].cpl = Some(f),
                    }
                }
                buses[b].rl |= load.rl.is_some();
                Action::Load { bus: b, load }
            } else {
                unreachable!("exactly one action was checked above")
            };
            events.push(Event { t: e.t, action });
        }
        events.sort_by(|a, b| a.t.total_cmp(&b.t));
        let mut offsets = Vec::new();
        let mut n_ibr_states = 0;
        for ibr in &ibrs {
            offsets.push(n_ibr_states);
            n_ibr_states += ibr.model.state_names(fidelity).len();
        }
        let mut sys = System {
            name: sc.name.clone().unwrap_or_default(),
            omega_0: sc.omega_0,
            fidelity,
            buses,
            ibrs,
            lines,
            events,
            t_end: sim.t_end,
            energy_windows: Vec::new(),
            rtol: opt_pos("simulation.rtol", sim.rtol)?,
            atol: opt_pos("simulation.atol", sim.atol)?,
            output_step: opt_pos("simulation.output_step", sim.output_step)?,
            record: None,
            zoom: None,
            v_dc: opt_pos("simulation.v_dc", sim.v_dc)?.unwrap_or(DEFAULT_V_DC),
            offsets,
            n_ibr_states,
            cpl_buses: Vec::new(),
            rl_buses: Vec::new(),
        };
        sys.rl_buses = (0..sys.buses.len()).filter(|&b| sys.buses[b].rl).collect();
        sys.cpl_buses = (0..sys.buses.len())
            .filter(|&b| sys.buses[b].cpl.is_some())
            .collect();
        for (i, w) in sim.energy_windows.iter().enumerate() {
            if !(w[0].is_finite()
                && w[1].is_finite()
                && 0.0 <= w[0]
                && w[0] < w[1]
                && w[1] <= sys.t_end)
            {
                return Err(bad(
                    format!("simulation.energy_windows[{i}]"),
                    "must be [t_a, t_b] with 0 <= t_a < t_b <= t_end",
                ));
            }
            sys.energy_windows.push(*w);
        }
        if let Some(z) = &sim.zoom {
            for (i, &c) in z.iter().enumerate() {
                if !(c.is_finite() && (0.0..=sys.t_end).contains(&c)) {
                    return Err(bad(
                        format!("simulation.zoom[{i}]"),
                        format!("{c} is outside [0, t_end = {}]", sys.t_end),
                    ));
                }
            }
            sys.zoom = Some(z.clone());
        }
        if let Some(rec) = &sim.record {
            let mut cols = crate::output::all_columns(&sys);
            cols.extend(crate::emt::abc_columns(&sys));
            for (i, r) in rec.iter().enumerate() {
                if !cols.iter().any(|c| crate::output::column_matches(r, c)) {
                    return Err(bad(
                        format!("simulation.record[{i}]"),
                        format!(
                            "\"{r}\" matches no column; columns are like {}",
                            cols.iter().take(8).cloned().collect::<Vec<_>>().join(", ")
                        ),
                    ));
                }
            }
            sys.record = Some(rec.clone());
        }
        // Every stage: every bus has something to the neutral, and every island a
        // connected grid-forming IBR to form its voltage.
        for (k, (t0, topo)) in sys.stages().iter().enumerate() {
            for (b, bus) in sys.buses.iter().enumerate() {
                if topo.g[b] == 0.0 && topo.p[b] == 0.0 {
                    return Err(bad(
                        format!("buses[{b}]"),
                        format!("bus \"{}\" has no resistive or constant-power load and no r_n in topology stage {k} (from t = {t0}): with inductive branches only its voltage would be undefined", bus.name),
                    ));
                }
            }
            for isl in sys.islands(topo) {
                let formed = sys.ibrs.iter().enumerate().any(|(j, x)| {
                    topo.connected[j] && isl.contains(&x.bus) && matches!(x.model, IbrModel::Gfm(_))
                });
                if !formed {
                    let names: Vec<&str> =
                        isl.iter().map(|&b| sys.buses[b].name.as_str()).collect();
                    return Err(bad(
                        "buses".into(),
                        format!("buses {names:?} have no connected grid-forming IBR in topology stage {k} (from t = {t0}): nothing forms their voltage"),
                    ));
                }
            }
        }
        Ok(sys)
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
        self.ibrs[k].model.state_names(self.fidelity).len()
    }

    /// Index of IBR `k`'s `v_od` (detailed model).
    pub fn vo_index(&self, k: usize) -> Option<usize> {
        (self.fidelity == Fidelity::Detailed).then(|| self.offsets[k] + self.ibr_len(k) - 4)
    }

    /// Index of IBR `k`'s `i_gD` (detailed model).
    pub fn ig_index(&self, k: usize) -> Option<usize> {
        (self.fidelity == Fidelity::Detailed).then(|| self.offsets[k] + self.ibr_len(k) - 2)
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

/// Reads an IBR parameter file with per-field overrides (errors name the file).
pub fn ibr_from_file(
    path: &Path,
    overrides: &serde_json::Map<String, serde_json::Value>,
) -> Result<IbrModel, String> {
    let spec = crate::scenario::IbrSpec {
        name: String::new(),
        params: path.to_path_buf(),
        overrides: overrides.clone(),
        bus: String::new(),
        connected: true,
        sei: None,
    };
    ibr_model(&spec, 0, Path::new("."), &|p: &Path| {
        std::fs::read_to_string(p)
    })
    .map_err(|e| e.replacen("ibrs[0].", "", 1))
}

fn ibr_model(
    s: &crate::scenario::IbrSpec,
    i: usize,
    base: &Path,
    read: &dyn Fn(&Path) -> std::io::Result<String>,
) -> Result<IbrModel, String> {
    let path = resolve(base, &s.params);
    let text = read(&path).map_err(|e| {
        bad(
            format!("ibrs[{i}].params"),
            format!("cannot read {}: {e}", path.display()),
        )
    })?;
    let mut v: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
        bad(
            format!("ibrs[{i}].params"),
            format!("{}: {e}", path.display()),
        )
    })?;
    if let Some(obj) = v.as_object_mut() {
        for (k, val) in &s.overrides {
            if k == "kind" {
                return Err(bad(
                    format!("ibrs[{i}].overrides.kind"),
                    "the kind cannot be overridden",
                ));
            }
            obj.insert(k.clone(), val.clone());
        }
    }
    let p = sei_ibr::parse_ibr(&v.to_string()).map_err(|e| {
        bad(
            format!("ibrs[{i}].params/overrides"),
            format!("{} ({})", e, path.display()),
        )
    })?;
    Ok(match p {
        sei_ibr::IbrParams::Gfm(g) => IbrModel::Gfm(g),
        sei_ibr::IbrParams::Gfl(g) => IbrModel::Gfl(g),
    })
}

fn sei_from(
    z: &crate::scenario::SeiSpec,
    base: &Path,
    read: &dyn Fn(&Path) -> std::io::Result<String>,
    field: &str,
    t_end: f64,
) -> Result<Sei, String> {
    let (alpha, beta, kappa) = match (&z.design, z.alpha, z.beta, z.kappa) {
        (Some(d), None, None, None) => {
            let path = resolve(base, d);
            let text = read(&path).map_err(|e| {
                bad(
                    format!("{field}.design"),
                    format!("cannot read {}: {e}", path.display()),
                )
            })?;
            let df = sei_design::design_file::DesignFile::parse(&text).map_err(|e| {
                bad(
                    format!("{field}.design"),
                    format!("{}: {e}", path.display()),
                )
            })?;
            (df.alpha, df.beta, df.kappa)
        }
        (None, Some(a), Some(b), Some(k)) => (a, b, k),
        _ => return Err(bad(
            field.into(),
            "give either \"design\" (a sei-design file) or all of \"alpha\", \"beta\", \"kappa\"",
        )),
    };
    for (f, v) in [("alpha", alpha), ("beta", beta), ("kappa", kappa)] {
        if !v.is_finite() {
            return Err(bad(format!("{field}.{f}"), "must be finite"));
        }
    }
    if !(z.armed_at.is_finite() && z.armed_at >= 0.0 && z.armed_at <= t_end) {
        return Err(bad(
            format!("{field}.armed_at"),
            format!("must be within [0, t_end = {t_end}]"),
        ));
    }
    let noise = match &z.noise {
        None => None,
        Some(n) => {
            if !n.snr_db.is_finite() {
                return Err(bad(format!("{field}.noise.snr_db"), "must be finite"));
            }
            pos(format!("{field}.noise.rate_hz"), n.rate_hz)?;
            Some(Noise {
                snr_db: n.snr_db,
                seed: n.seed,
                rate_hz: n.rate_hz,
            })
        }
    };
    Ok(Sei {
        alpha,
        beta,
        kappa,
        armed_at: z.armed_at,
        noise,
    })
}
