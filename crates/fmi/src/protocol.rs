//! The messages between the importer and its worker process: one JSON object a line on the
//! worker's standard input (requests) and output (replies). Reals travel as the bits of
//! their IEEE 754 doubles, so every value, NaN included, crosses exactly.

use crate::description::{Interface, Version};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// A request to the worker; each is one FMI call (or a short fixed sequence of them).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum Request {
    /// Load the shared library and instantiate it.
    Load {
        /// The shared library, relative to the unpacked FMU's directory.
        library: PathBuf,
        /// The `resources/` directory, relative to the unpacked FMU's directory.
        resources: PathBuf,
        /// FMI version.
        version: Version,
        /// Interface to instantiate.
        interface: Interface,
        /// The model description's guid / instantiation token.
        token: String,
        /// Instance name.
        instance: String,
    },
    /// Start time, stop time and tolerance of the experiment (2.0: `fmi2SetupExperiment`;
    /// 3.0: kept for `fmi3EnterInitializationMode`).
    Setup {
        /// Start time.
        start: f64,
        /// Stop time, if defined.
        stop: Option<f64>,
        /// Tolerance, if defined.
        tolerance: Option<f64>,
    },
    /// `fmi3EnterConfigurationMode` (3.0: structural parameters are set in it).
    EnterConfiguration,
    /// `fmi3ExitConfigurationMode`.
    ExitConfiguration,
    /// `fmiXEnterInitializationMode`.
    EnterInitialization,
    /// `fmiXExitInitializationMode`.
    ExitInitialization,
    /// `fmi2SetReal` / `fmi3SetFloat64`.
    SetReal {
        /// Value references.
        vrs: Vec<u32>,
        /// Values as bits (array variables contribute all their elements).
        values: Vec<u64>,
    },
    /// `fmi2GetReal` / `fmi3GetFloat64`.
    GetReal {
        /// Value references.
        vrs: Vec<u32>,
        /// Number of values (larger than `vrs` for array variables).
        count: usize,
    },
    /// `fmi3GetFloat32` (3.0 only), values widened to doubles.
    GetFloat32 {
        /// Value references.
        vrs: Vec<u32>,
        /// Number of values.
        count: usize,
    },
    /// `fmi3SetFloat32` (3.0 only), values rounded to single precision.
    SetFloat32 {
        /// Value references.
        vrs: Vec<u32>,
        /// Values as bits of doubles.
        values: Vec<u64>,
    },
    /// `fmi2SetInteger` / `fmi3Set<type>` for one integer type.
    SetInteger {
        /// The FMI 3.0 type name (`UInt64`, `Int32`, …); `Integer` for 2.0.
        type_name: String,
        /// Value references.
        vrs: Vec<u32>,
        /// Values.
        values: Vec<i128>,
    },
    /// `fmi2GetInteger` / `fmi3Get<type>` for one integer type.
    GetInteger {
        /// The FMI 3.0 type name; `Integer` for 2.0.
        type_name: String,
        /// Value references.
        vrs: Vec<u32>,
        /// Number of values.
        count: usize,
    },
    /// `fmi2SetBoolean` / `fmi3SetBoolean`.
    SetBoolean {
        /// Value references.
        vrs: Vec<u32>,
        /// Values.
        values: Vec<bool>,
    },
    /// `fmiXDoStep`.
    DoStep {
        /// Current communication point.
        t: f64,
        /// Communication step.
        h: f64,
    },
    /// A co-simulation run in one request: for each step k, set the reals `inputs` to row k
    /// of `u`, `fmiXDoStep(t0 + k·h, h)`, and from step `record_from` on read `outputs`.
    Run {
        /// Input value references (scalar variables).
        inputs: Vec<u32>,
        /// One row of input values (bits) a step, rows concatenated.
        u: Vec<u64>,
        /// Start time.
        t0: f64,
        /// Communication step.
        h: f64,
        /// Output value references (scalar variables).
        outputs: Vec<u32>,
        /// First step whose outputs are returned.
        record_from: usize,
    },
    /// `fmiXSetTime`.
    SetTime {
        /// Time.
        t: f64,
    },
    /// `fmiXSetContinuousStates`.
    SetStates {
        /// States, as bits.
        x: Vec<u64>,
    },
    /// `fmiXGetContinuousStates`.
    GetStates {
        /// Number of states.
        n: usize,
    },
    /// `fmi2GetDerivatives` / `fmi3GetContinuousStateDerivatives`.
    GetDerivatives {
        /// Number of states.
        n: usize,
    },
    /// `fmiXGetEventIndicators`.
    GetEventIndicators {
        /// Number of indicators.
        n: usize,
    },
    /// `fmi3GetNumberOfContinuousStates` (3.0 only).
    NumberOfStates,
    /// `fmiXEnterEventMode`.
    EnterEventMode,
    /// `fmi2NewDiscreteStates` / `fmi3UpdateDiscreteStates`.
    UpdateDiscreteStates,
    /// `fmiXEnterContinuousTimeMode`.
    EnterContinuousTimeMode,
    /// `fmiXCompletedIntegratorStep`.
    CompletedIntegratorStep,
    /// Several calls in one exchange (no `Load` among them): the worker makes them in
    /// order, stops at the first that fails ([`Reply::BatchFailed`]) and otherwise replies
    /// with the reals of every call that returned some, concatenated. One pipe round trip
    /// for what a simulator does at each evaluation (set the states, read the outputs).
    Batch(Vec<Request>),
    /// `fmiXGetDirectionalDerivative`.
    DirectionalDerivative {
        /// Unknowns (derivatives or outputs).
        unknowns: Vec<u32>,
        /// Knowns (states or inputs).
        knowns: Vec<u32>,
        /// The seed, as bits.
        seed: Vec<u64>,
    },
    /// `fmiXTerminate`.
    Terminate,
    /// `fmiXFreeInstance`, then the worker exits.
    Free,
}

impl Request {
    /// The FMI call (or calls) a request makes, as errors name it.
    pub fn call(&self, version: Version) -> String {
        let p = match version {
            Version::Fmi2 => "fmi2",
            Version::Fmi3 => "fmi3",
        };
        let v3 = version == Version::Fmi3;
        let name = match self {
            Request::Load { interface, .. } => match (v3, interface) {
                (false, _) => "Instantiate",
                (true, Interface::ModelExchange) => "InstantiateModelExchange",
                (true, Interface::CoSimulation) => "InstantiateCoSimulation",
            },
            Request::Setup { .. } => {
                if v3 {
                    "(setup)"
                } else {
                    "SetupExperiment"
                }
            }
            Request::EnterConfiguration => "EnterConfigurationMode",
            Request::ExitConfiguration => "ExitConfigurationMode",
            Request::EnterInitialization => "EnterInitializationMode",
            Request::ExitInitialization => "ExitInitializationMode",
            Request::SetReal { .. } => {
                if v3 {
                    "SetFloat64"
                } else {
                    "SetReal"
                }
            }
            Request::GetReal { .. } => {
                if v3 {
                    "GetFloat64"
                } else {
                    "GetReal"
                }
            }
            Request::GetFloat32 { .. } => "GetFloat32",
            Request::SetFloat32 { .. } => "SetFloat32",
            Request::SetInteger { type_name, .. } => {
                return format!("{p}Set{type_name}");
            }
            Request::GetInteger { type_name, .. } => {
                return format!("{p}Get{type_name}");
            }
            Request::SetBoolean { .. } => "SetBoolean",
            Request::DoStep { t, h } => return format!("{p}DoStep(t = {t}, h = {h})"),
            Request::Run {
                t0, h, u, inputs, ..
            } => {
                let steps = u.len() / inputs.len().max(1);
                return format!("{p}DoStep (a run of {steps} steps of {h} s from t = {t0})");
            }
            Request::SetTime { .. } => "SetTime",
            Request::SetStates { .. } => "SetContinuousStates",
            Request::GetStates { .. } => "GetContinuousStates",
            Request::GetDerivatives { .. } => {
                if v3 {
                    "GetContinuousStateDerivatives"
                } else {
                    "GetDerivatives"
                }
            }
            Request::GetEventIndicators { .. } => "GetEventIndicators",
            Request::NumberOfStates => "GetNumberOfContinuousStates",
            Request::EnterEventMode => "EnterEventMode",
            Request::UpdateDiscreteStates => {
                if v3 {
                    "UpdateDiscreteStates"
                } else {
                    "NewDiscreteStates"
                }
            }
            Request::EnterContinuousTimeMode => "EnterContinuousTimeMode",
            Request::CompletedIntegratorStep => "CompletedIntegratorStep",
            Request::DirectionalDerivative { .. } => "GetDirectionalDerivative",
            Request::Batch(calls) => {
                // Each distinct call once, in order, with its count when repeated.
                let mut names: Vec<(String, usize)> = Vec::new();
                for c in calls {
                    let n = c.call(version);
                    match names.iter_mut().find(|(m, _)| *m == n) {
                        Some((_, k)) => *k += 1,
                        None => names.push((n, 1)),
                    }
                }
                let parts: Vec<String> = names
                    .into_iter()
                    .map(|(n, k)| if k > 1 { format!("{n} ×{k}") } else { n })
                    .collect();
                return parts.join(" + ");
            }
            Request::Terminate => "Terminate",
            Request::Free => "FreeInstance",
        };
        format!("{p}{name}")
    }
}

/// The worker's reply to one request.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum Reply {
    /// The call returned OK (or Warning).
    Done,
    /// Reals, as bits.
    Reals(Vec<u64>),
    /// Integers.
    Integers(Vec<i128>),
    /// A count.
    Count(usize),
    /// `fmiXDoStep` returned OK and the FMU asks to stop (`terminateSimulation`).
    Step {
        /// The FMU asked the simulation to end.
        terminate: bool,
    },
    /// `fmi2NewDiscreteStates` / `fmi3UpdateDiscreteStates`.
    Discrete {
        /// Another event iteration is needed.
        again: bool,
        /// The FMU asked the simulation to end.
        terminate: bool,
        /// The continuous states changed (re-read them).
        states_changed: bool,
        /// The next time event.
        next_time: Option<f64>,
    },
    /// `fmiXCompletedIntegratorStep`.
    Completed {
        /// An event is to be handled now.
        enter_event: bool,
        /// The FMU asked the simulation to end.
        terminate: bool,
    },
    /// The call returned Discard, Error or Fatal (or an unknown status).
    Failed {
        /// The status, by its FMI name.
        status: String,
    },
    /// The worker could not make the call (missing symbol, bad library, request out of
    /// order).
    Refused {
        /// Why.
        detail: String,
    },
    /// The FMU is loaded and instantiated, in this confinement.
    Loaded {
        /// The confinement's layers.
        confinement: crate::confine::Confinement,
    },
    /// `Load` refused: a layer of the confinement is missing and the worker was not
    /// allowed to run unconfined.
    Unconfined {
        /// The confinement's layers, those missing among them.
        confinement: crate::confine::Confinement,
    },
    /// Call `index` of a [`Request::Batch`] failed with `reply` (`Failed` or `Refused`);
    /// the calls after it were not made.
    BatchFailed {
        /// Which call.
        index: usize,
        /// Its reply.
        reply: Box<Reply>,
    },
}

/// Reals to bits.
pub fn to_bits(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

/// Bits to reals.
pub fn from_bits(x: &[u64]) -> Vec<f64> {
    x.iter().map(|v| f64::from_bits(*v)).collect()
}
