//! `grid-sim`: networked microgrids with and without SEIs.
//!
//! | module | concept |
//! |---|---|
//! | [`scenario`] | the scenario file format |
//! | [`model`] | the nonlinear model: GFM inverters, coupling inductors, lines, loads, SEIs |
//! | [`dual`] | forward-mode automatic differentiation for exact Jacobians |
//! | [`equilibrium`] | the operating point of a topology (Newton, one frequency per island) |
//! | [`analysis`] | eigenvalues, damping, participation factors at an equilibrium |
//!
//! Time-domain simulation (`grid-sim run`, `reproduce`) is not implemented yet.

pub mod analysis;
pub mod dual;
pub mod equilibrium;
pub mod model;
pub mod noise;
pub mod output;
pub mod paper;
pub mod plots;
pub mod run;
pub mod scenario;
pub mod sim;

/// Reads and assembles a scenario file.
pub fn load(path: &std::path::Path) -> Result<model::System, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
    let sc = scenario::parse(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let base = path.parent().unwrap_or(std::path::Path::new("."));
    model::System::build(&sc, base).map_err(|e| format!("{}: {e}", path.display()))
}
