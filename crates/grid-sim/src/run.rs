//! A whole run as the CLI does it: simulate, summarise, write CSV, JSON and figures to a
//! directory (each file atomically).

use crate::model::System;
use crate::output::{summary_of, table, Summary};
use crate::sim::{simulate, SimOptions, Trace};
use sei_cert::files::{write_atomic, Overwrite};
use std::path::Path;

/// Simulates `sys` and writes `timeseries.csv`, `summary.json` and the figures (SVG and PNG) into
/// `out`. A run that stopped early still writes what it computed; its summary says why.
pub fn run_to_dir(
    sys: &System,
    opts: &SimOptions,
    out: &Path,
    progress: &mut dyn FnMut(f64),
) -> Result<Summary, String> {
    run_to_dir_keep(sys, opts, out, progress).map(|(s, _)| s)
}

/// Writes a run's `timeseries.csv` atomically, streamed (the text is never held whole).
pub fn write_csv_file(
    out: &Path,
    sys: &System,
    table: &crate::output::Table,
) -> Result<(), String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let p = out.join("timeseries.csv");
    sei_cert::files::write_atomic_with(&p, 0o644, Overwrite::Replace, &mut |w| {
        crate::output::write_csv(sys, table, w)
    })
    .map_err(|e| format!("{}: cannot write: {e}", p.display()))
}

/// Writes each figure as `STEM.svg` and `STEM.png`, rendering the PNGs on every core (each
/// file is still written atomically, and its bytes do not depend on the thread that made it).
pub fn write_figures(out: &Path, figs: &[(String, String)]) -> Result<(), String> {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, figs.len().max(1));
    let chunk = figs.len().div_ceil(threads).max(1);
    std::thread::scope(|scope| {
        let handles: Vec<_> = figs
            .chunks(chunk)
            .map(|part| {
                scope.spawn(move || -> Result<(), String> {
                    for (stem, svg) in part {
                        write_file(out, &format!("{stem}.svg"), svg.as_bytes())?;
                        write_file(out, &format!("{stem}.png"), &crate::plots::png(svg)?)?;
                    }
                    Ok(())
                })
            })
            .collect();
        handles.into_iter().try_for_each(|h| {
            h.join()
                .map_err(|_| "a figure-rendering thread panicked".to_string())?
        })
    })
}

/// Writes one file of a run's directory atomically.
pub fn write_file(out: &Path, name: &str, bytes: &[u8]) -> Result<(), String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let p = out.join(name);
    write_atomic(&p, bytes, 0o644, Overwrite::Replace)
        .map_err(|e| format!("{}: cannot write: {e}", p.display()))
}

/// As [`run_to_dir`], also returning the sampled trace.
pub fn run_to_dir_keep(
    sys: &System,
    opts: &SimOptions,
    out: &Path,
    progress: &mut dyn FnMut(f64),
) -> Result<(Summary, Trace), String> {
    let trace = simulate(sys, opts, progress)?;
    let table = table(sys, &trace)?;
    let s = summary_of(sys, &table, trace.steps, trace.failure.clone())?;
    let w = |name: &str, bytes: &[u8]| write_file(out, name, bytes);
    write_csv_file(out, sys, &table)?;
    w(
        "summary.json",
        (serde_json::to_string_pretty(&s).map_err(|e| e.to_string())? + "\n").as_bytes(),
    )?;
    if !trace.t.is_empty() {
        write_figures(out, &crate::plots::figures(sys, &table)?)?;
    }
    Ok((s, trace))
}

/// An EMT run written to `out` like [`run_to_dir`]: `timeseries.csv` (the three-phase
/// columns and the d-q columns recovered from them, at the output step), `summary.json`
/// (stage verdicts from the d-q eigenvalues, envelopes and energies from the EMT
/// waveforms) and the figures, plus the three-phase figures of [`crate::plots::emt_figures`].
pub fn run_emt_to_dir(
    sys: &System,
    opts: &crate::emt::EmtOptions,
    out: &Path,
    progress: &mut dyn FnMut(f64),
) -> Result<Summary, String> {
    let mut tr = crate::emt::simulate(sys, opts, progress)?;
    let (s, table) = crate::emt::summarise(sys, &mut tr)?;
    let w = |name: &str, bytes: &[u8]| write_file(out, name, bytes);
    write_csv_file(out, sys, &table)?;
    w(
        "summary.json",
        (serde_json::to_string_pretty(&s).map_err(|e| e.to_string())? + "\n").as_bytes(),
    )?;
    if !table.t.is_empty() {
        let mut figs = crate::plots::figures(sys, &table)?;
        figs.extend(crate::plots::emt_figures(sys, &table, &tr)?);
        write_figures(out, &figs)?;
    }
    Ok(s)
}
