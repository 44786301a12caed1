//! What the grid-sim test files share: the committed specs, by name.
#![allow(dead_code)] // each test file uses part of it

use std::path::PathBuf;

/// `specs/` of the repository.
pub fn specs() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../specs")
}

/// `specs/scenarios/NAME.json`.
pub fn scenario(name: &str) -> PathBuf {
    specs().join("scenarios").join(format!("{name}.json"))
}

/// `specs/ibr/NAME.json`.
pub fn ibr(name: &str) -> PathBuf {
    specs().join("ibr").join(format!("{name}.json"))
}

/// The committed scenario NAME, built.
pub fn load(name: &str) -> grid_sim::model::System {
    grid_sim::load(&scenario(name)).unwrap()
}

/// Runs the `grid-sim` binary with `args`.
pub fn cli<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_grid-sim"))
        .args(args)
        .output()
        .unwrap()
}

/// A generated network (`grid-sim generate`) written into `dir` with its parameter files,
/// and loaded.
pub fn generated(
    spec: &grid_sim::generate::Spec,
    dir: &std::path::Path,
) -> grid_sim::model::System {
    use grid_sim::generate::{scenario, GFL_PARAMS, GFM_PARAMS};
    let sc = scenario(spec).unwrap();
    std::fs::write(dir.join("scenario.json"), sei_io::text::json(&sc)).unwrap();
    std::fs::write(dir.join("gfm.json"), GFM_PARAMS).unwrap();
    std::fs::write(dir.join("gfl.json"), GFL_PARAMS).unwrap();
    grid_sim::load(&dir.join("scenario.json")).unwrap()
}
