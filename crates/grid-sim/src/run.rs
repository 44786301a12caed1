//! A whole run as the CLI does it: simulate, summarise, write CSV, JSON and figures to a
//! directory (each file atomically).

use crate::model::System;
use crate::output::{csv, summary, Summary};
use crate::sim::{simulate, SimOptions};
use sei_cert::files::{write_atomic, Overwrite};
use std::path::Path;

/// Simulates `sys` and writes `timeseries.csv`, `summary.json` and the SVG figures into
/// `out`. A run that stopped early still writes what it computed; its summary says why.
pub fn run_to_dir(
    sys: &System,
    opts: &SimOptions,
    out: &Path,
    progress: &mut dyn FnMut(f64),
) -> Result<Summary, String> {
    let trace = simulate(sys, opts, progress)?;
    let s = summary(sys, &trace)?;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let w = |name: &str, text: &str| {
        let p = out.join(name);
        write_atomic(&p, text.as_bytes(), 0o644, Overwrite::Replace)
            .map_err(|e| format!("{}: cannot write: {e}", p.display()))
    };
    w("timeseries.csv", &csv(sys, &trace)?)?;
    w(
        "summary.json",
        &(serde_json::to_string_pretty(&s).map_err(|e| e.to_string())? + "\n"),
    )?;
    if !trace.t.is_empty() {
        for (name, svg) in crate::plots::figures(sys, &trace)? {
            w(&name, &svg)?;
        }
    }
    Ok(s)
}
