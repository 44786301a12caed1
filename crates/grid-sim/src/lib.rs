//! `grid-sim`: networked microgrids with and without SEIs.
//!
//! | module | concept |
//! |---|---|
//! | [`scenario`] | the scenario file format |
//! | [`build`] | scenario → system: every field validated, files read, stages checked |
//! | [`model`] | the system a scenario describes: inverters, buses, lines, loads, SEIs, events, state layout |
//! | [`dynamics`] | the model equations ẋ = f(x): GFM, GFL and droop-only inverters, network, SEI law |
//! | [`dual`] | forward-mode automatic differentiation for exact Jacobians |
//! | [`equilibrium`] | the operating point of a topology (Newton, one frequency per island) |
//! | [`budget`] | a run's memory and steps, estimated before it starts, and its limits |
//! | [`layout`] | the named states of every block, declared once |
//! | [`analysis`] | eigenvalues, damping, participation factors at an equilibrium |
//! | [`sim`] | time-domain simulation (diffsol BDF, restarted at every event) |
//! | [`emt`] | the three-phase EMT mode: abc circuit, switching or averaged converters, RK4 |
//! | [`noise`] | seeded sensor noise on the SEI measurements |
//! | [`output`] | time series, stage verdicts, envelopes, SEI energies |
//! | [`plots`] | the figures |
//! | [`probe`] | the black-box gain probe: terminal injections → empirical L2 gain |
//! | [`run`] | a whole run written to a directory |
//! | [`paper`] | the seed's embedded case studies |
//! | [`error`] | the errors, by kind, and the exit code of each kind |
//! | [`validate`] | `grid-sim validate`: certificates, gain probes, designs, scenarios → reports |
//! | [`partition`] | `--partition K/N` shards and `merge` of their reports |
//! | [`generate`] | `grid-sim generate`: synthetic networked microgrids, seeded |
//! | [`sweep`] | `grid-sim sweep`: a base scenario's family of topologies, a verdict per stage |
//! | [`sparsity`] | the Jacobian's pattern from the block structure, colouring, compression |
//! | [`intrusive`] | the angle-droop condition of the seed's intrusive comparison |
//! | [`step_response`] | overshoot, undershoot and settling times as `stepinfo` defines them |
//! | [`probe_fmu`] | the gain probe of an inverter FMU |
//! | [`fmu_ibr`] | an inverter FMU as a block of a scenario's d-q model |

pub mod analysis;
pub mod budget;
pub mod build;
pub mod cli;
pub mod dual;
pub mod dynamics;
pub mod emt;
pub mod equilibrium;
pub mod error;
pub mod fmu_ibr;
pub mod generate;
pub mod host_pll;
pub mod intrusive;
pub mod layout;
pub mod model;
pub mod noise;
pub mod output;
pub mod paper;
pub mod partition;
pub mod plots;
pub mod probe;
pub mod probe_fmu;
pub mod run;
pub mod scenario;
pub mod sim;
pub mod sparse_ode;
pub mod sparsity;
pub mod step_response;
pub mod sweep;
pub mod validate;

pub use error::{Error, Result};

/// Reads and assembles a scenario file.
pub fn load(path: &std::path::Path) -> Result<model::System> {
    let at = sei_io::text::path(path);
    let text = sei_io::output::read_text(path, sei_io::output::MAX_INPUT_BYTES)
        .map_err(|e| Error::Input(format!("{at}: {e}")))?;
    let sc = scenario::parse(&text).map_err(|e| e.context(&at))?;
    let base = path.parent().unwrap_or(std::path::Path::new("."));
    model::System::build(&sc, base).map_err(|e| e.context(&at))
}
