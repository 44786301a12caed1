//! Scenario files (`docs/scenario.md`): buses with loads, IBRs on buses, RL lines, timed
//! switching events, SEIs. Unknown fields and impossible values are refused with the field
//! named; relative paths are resolved against the scenario file's directory.

use serde::Deserialize;
use std::path::{Path, PathBuf};

fn default_omega() -> f64 {
    2.0 * std::f64::consts::PI * 50.0
}

/// A load at a bus (`buses[].load`), or a load step's new load (`events[].load`, which
/// also names its `bus`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadSpec {
    /// The bus a load step acts on (events only).
    #[serde(default)]
    pub bus: Option<String>,
    /// Constant per-phase resistance (Ω).
    #[serde(default)]
    pub r: Option<f64>,
    /// Inductance in series with `r` (H): an R + L load, a branch with its own current.
    #[serde(default)]
    pub l: Option<f64>,
    /// Constant real power (W, three-phase), drawn as in Simulink's Three-Phase Dynamic Load:
    /// a conductance recomputed from a filtered voltage measurement.
    #[serde(default)]
    pub p: Option<f64>,
    /// Constant reactive power (var, > 0 inductive) of a constant-power load.
    #[serde(default)]
    pub q: Option<f64>,
    /// Below this peak phase voltage (V) the constant-power load becomes a constant
    /// impedance (default 0.7·220√2 V).
    #[serde(default)]
    pub v_min: Option<f64>,
    /// Time constant of the voltage measurement filter (s, default 0.02: one cycle at 50 Hz).
    #[serde(default)]
    pub tau: Option<f64>,
}

/// A bus.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusSpec {
    pub name: String,
    #[serde(default)]
    pub load: Option<LoadSpec>,
    /// Optional virtual node resistor to the neutral (Ω), in parallel with the load.
    #[serde(default)]
    pub r_n: Option<f64>,
}

/// An SEI at an IBR: a design file from `sei-design` or inline parameters.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeiSpec {
    #[serde(default)]
    pub design: Option<PathBuf>,
    #[serde(default)]
    pub alpha: Option<f64>,
    #[serde(default)]
    pub beta: Option<f64>,
    #[serde(default)]
    pub kappa: Option<f64>,
    /// When the SEI starts acting (s); its steady-state references v̂, î are the operating
    /// point of the topology in force then.
    #[serde(default)]
    pub armed_at: f64,
    /// Measurement noise on the SEI's voltage and current sensors.
    #[serde(default)]
    pub noise: Option<NoiseSpec>,
}

/// Sensor noise: white Gaussian noise per phase, sampled at `rate_hz` and linearly
/// interpolated, with the given signal-to-noise ratio against the measured quantity's RMS.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    pub snr_db: f64,
    pub seed: u64,
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
}

fn default_rate() -> f64 {
    10_000.0
}

/// An IBR.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IbrSpec {
    pub name: String,
    /// IBR parameter file (`specs/formats/ibr.md`); or, in its place, `fmu`.
    #[serde(default)]
    pub params: Option<PathBuf>,
    /// The inverter as an FMU on the d-q port (`specs/formats/fmu-port.md`, d-q model only).
    #[serde(default)]
    pub fmu: Option<PathBuf>,
    /// The FMU's variables to set before initialisation, e.g. `{"emt_time_scale": 0}`.
    #[serde(default)]
    pub set: serde_json::Map<String, serde_json::Value>,
    /// An FMU inverter's coupling inductor (its parameter file's `rc`, `lc` otherwise).
    #[serde(default)]
    pub coupling: Option<CouplingSpec>,
    /// The longest an FMU inverter's call may take (s, default
    /// [`crate::fmu_ibr::FMU_CALL_TIMEOUT`]): past it the FMU's process is killed and the
    /// run fails.
    #[serde(default)]
    pub fmu_timeout: Option<f64>,
    /// Per-field overrides of the parameter file, e.g. `{"kiv": 78}`.
    #[serde(default)]
    pub overrides: serde_json::Map<String, serde_json::Value>,
    /// The bus its coupling inductor connects to.
    pub bus: String,
    /// Connected to its bus at t = 0 (default true); see the `connect`/`disconnect` events.
    #[serde(default = "yes")]
    pub connected: bool,
    #[serde(default)]
    pub sei: Option<SeiSpec>,
}

/// A coupling inductor: r (Ω) and l (H).
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingSpec {
    pub r: f64,
    pub l: f64,
}

/// An RL line.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LineSpec {
    pub name: String,
    pub from: String,
    pub to: String,
    pub r: f64,
    pub l: f64,
    /// Closed at t = 0 (default true).
    #[serde(default = "yes")]
    pub closed: bool,
}

fn yes() -> bool {
    true
}

/// A timed event: exactly one of close/open (a line), load (a load step at a bus),
/// connect/disconnect (an IBR's breaker to its bus).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EventSpec {
    pub t: f64,
    #[serde(default)]
    pub close: Option<String>,
    #[serde(default)]
    pub open: Option<String>,
    /// A load step: the named `bus`'s load becomes this one (no `r` and no `p`: removed).
    #[serde(default)]
    pub load: Option<LoadSpec>,
    #[serde(default)]
    pub connect: Option<String>,
    #[serde(default)]
    pub disconnect: Option<String>,
}

/// Which model of the inverters and the network a run uses.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Fidelity {
    /// The full nonlinear model: every inverter state, RL lines and coupling inductors
    /// with their dynamics (the seed's Appendix A).
    #[default]
    Detailed,
    /// Droop controllers only (δ, P, Q per inverter): each inverter an ideal voltage source
    /// V₀ − n_q Q at angle δ behind its coupling impedance, the network in phasors at ω₀
    /// (the seed's "simplified model", Fig. `detailVSsimple`).
    Droop,
}

/// Simulation settings.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSpec {
    pub t_end: f64,
    /// Windows [t_a, t_b] over which SEI energies are reported (default: each stage).
    #[serde(default)]
    pub energy_windows: Vec<[f64; 2]>,
    /// `detailed` (default) or `droop`.
    #[serde(default)]
    pub model: Fidelity,
    /// Relative local-error tolerance of the integrator (default 1e-6).
    #[serde(default)]
    pub rtol: Option<f64>,
    /// Absolute local-error tolerance (default 1e-6).
    #[serde(default)]
    pub atol: Option<f64>,
    /// Output sampling step in s (default 1e-4).
    #[serde(default)]
    pub output_step: Option<f64>,
    /// DC-link voltage of every converter (V, default 800): the bridge voltage is limited
    /// to ±v_dc/2 (d-q: its magnitude; EMT: each phase, and the PWM pole voltages).
    #[serde(default)]
    pub v_dc: Option<f64>,
    /// Centres (s) of the EMT mode's zoom windows (±10 ms, sampled at every step); default:
    /// every event time and the end.
    #[serde(default)]
    pub zoom: Option<Vec<f64>>,
    /// EMT runs from the flat start: the warm-up before t = 0 (s; default
    /// [`crate::emt::DEFAULT_WARM_UP`]).
    pub warm_up: Option<f64>,
    /// How an EMT run starts: `"equilibrium"` (default; the d-q model's) or `"flat"` (every
    /// inverter at no load, warmed up: what an FMU inverter without a d-q model always takes).
    pub start: Option<String>,
    /// Time-series columns to write: names from `docs/scenario.md`, or prefixes ending in
    /// `*` (e.g. `"IBR1.*"`). Default: every column.
    #[serde(default)]
    pub record: Option<Vec<String>>,
}

/// A scenario file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    #[serde(default)]
    pub name: Option<String>,
    #[serde(default)]
    pub description: Option<String>,
    /// Nominal frequency ω₀ (rad/s); default 2π·50.
    #[serde(default = "default_omega")]
    pub omega_0: f64,
    pub buses: Vec<BusSpec>,
    pub ibrs: Vec<IbrSpec>,
    #[serde(default)]
    pub lines: Vec<LineSpec>,
    #[serde(default)]
    pub events: Vec<EventSpec>,
    pub simulation: SimSpec,
}

/// Reads a scenario file's text (schema only; [`crate::model::System::build`] validates).
pub fn parse(text: &str) -> crate::Result<Scenario> {
    sei_io::json::parse(text).map_err(|e| crate::Error::Input(e.to_string()))
}

/// Resolves a path given in a scenario against the scenario's directory.
pub fn resolve(base: &Path, p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}

/// The files a scenario file names, itself first (parameter files and SEI design files,
/// resolved against its directory): what no output of a run may replace or delete. A
/// file that cannot be parsed names only itself (the run refuses it anyway).
pub fn inputs(path: &Path) -> Vec<PathBuf> {
    let mut v = vec![path.to_path_buf()];
    let Ok(text) = sei_io::output::read_text(path, sei_io::output::MAX_INPUT_BYTES) else {
        return v;
    };
    let Ok(sc) = parse(&text) else {
        return v;
    };
    let base = path.parent().unwrap_or(Path::new("."));
    for ibr in &sc.ibrs {
        v.extend(ibr.params.iter().chain(&ibr.fmu).map(|p| resolve(base, p)));
        if let Some(d) = ibr.sei.as_ref().and_then(|z| z.design.as_ref()) {
            v.push(resolve(base, d));
        }
    }
    v
}
