//! The seed's two-IBR case studies, embedded (`grid-sim reproduce NAME`): the scenario files
//! of `specs/scenarios/` and the inverter files they reference, compiled in.

use crate::model::System;
use std::path::Path;

/// Embedded scenarios: (name, scenario text).
pub const CASES: [(&str, &str); 9] = [
    (
        "two-ibr",
        include_str!("../../../specs/scenarios/two-ibr.json"),
    ),
    (
        "two-ibr-sei",
        include_str!("../../../specs/scenarios/two-ibr-sei.json"),
    ),
    (
        "two-ibr-sei2",
        include_str!("../../../specs/scenarios/two-ibr-sei2.json"),
    ),
    (
        "mg2-alone",
        include_str!("../../../specs/scenarios/mg2-alone.json"),
    ),
    (
        "two-ibr-cpl",
        include_str!("../../../specs/scenarios/two-ibr-cpl.json"),
    ),
    (
        "two-ibr-cpl-sei",
        include_str!("../../../specs/scenarios/two-ibr-cpl-sei.json"),
    ),
    (
        "two-ibr-noise-50db",
        include_str!("../../../specs/scenarios/two-ibr-noise-50db.json"),
    ),
    (
        "two-ibr-noise-30db",
        include_str!("../../../specs/scenarios/two-ibr-noise-30db.json"),
    ),
    (
        "two-ibr-simplified",
        include_str!("../../../specs/scenarios/two-ibr-simplified.json"),
    ),
];

/// Cases whose figure overlays another case (the seed's Fig. `detailVSsimple`):
/// (case, the other case, column, figure stem).
pub const COMPARISONS: [(&str, &str, &str, &str); 1] = [(
    "two-ibr-simplified",
    "two-ibr",
    "IBR1.P",
    "IBR1_P_detailed_vs_simplified",
)];

/// Runs an embedded case into `out` as `grid-sim run` would; a case in [`COMPARISONS`]
/// also runs its other case and draws the overlay.
pub fn reproduce(
    name: &str,
    opts: &crate::sim::SimOptions,
    out: &Path,
    progress: &mut dyn FnMut(f64),
) -> Result<crate::output::Summary, String> {
    let sys = load(name)?;
    let (summary, trace) = crate::run::run_to_dir_keep(&sys, opts, out, progress)?;
    for (case, other, column, stem) in COMPARISONS.iter().filter(|c| c.0 == name) {
        let sys_b = load(other)?;
        let trace_b = crate::sim::simulate(&sys_b, opts, &mut |_| {})?;
        let svg = crate::plots::overlay(
            &format!("{column}: {case} vs {other}"),
            column,
            [(&sys, &trace, *case), (&sys_b, &trace_b, *other)],
        )?;
        crate::run::write_file(out, &format!("{stem}.svg"), svg.as_bytes())?;
        crate::run::write_file(out, &format!("{stem}.png"), &crate::plots::png(&svg)?)?;
    }
    Ok(summary)
}

/// Embedded files the scenarios reference, by the path they use.
const FILES: [(&str, &str); 2] = [
    (
        "../ibr/gfm-pogaku.json",
        include_str!("../../../specs/ibr/gfm-pogaku.json"),
    ),
    (
        "../ibr/gfm-kiv78.json",
        include_str!("../../../specs/ibr/gfm-kiv78.json"),
    ),
];

/// Names of the embedded cases.
pub fn names() -> Vec<&'static str> {
    CASES.iter().map(|c| c.0).collect()
}

/// Builds an embedded case.
pub fn load(name: &str) -> Result<System, String> {
    let text = CASES
        .iter()
        .find(|c| c.0 == name)
        .map(|c| c.1)
        .ok_or_else(|| {
            format!(
                "unknown case \"{name}\"; embedded cases: {}",
                names().join(", ")
            )
        })?;
    let sc = crate::scenario::parse(text).map_err(|e| format!("embedded {name}: {e}"))?;
    let read = |p: &Path| -> std::io::Result<String> {
        let key = p.to_string_lossy().replace('\\', "/");
        FILES
            .iter()
            .find(|f| key.ends_with(f.0.trim_start_matches("../")))
            .map(|f| f.1.to_string())
            .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::NotFound, "not embedded"))
    };
    System::build_with(&sc, Path::new("embedded"), &read)
        .map_err(|e| format!("embedded {name}: {e}"))
}
