//! A whole run as the CLI does it: simulate, summarise, write CSV, JSON and figures to a
//! directory. The directory is a staging one ([`sei_io::output::StagedDir`]) that the CLI
//! publishes when the run is done, so each file here is simply a new file.

use crate::model::System;
use crate::output::{summary_of, table, Summary};
use crate::sim::{simulate, SimOptions, Trace};
use std::path::Path;

/// Simulates `sys` and writes `timeseries.csv`, `summary.json` and the figures (SVG and PNG) into
/// `out`. A run that stopped early still writes what it computed; its summary says why.
pub fn run_to_dir(
    sys: &System,
    opts: &SimOptions,
    out: &Path,
    progress: &mut crate::sim::Progress,
) -> crate::Result<Summary> {
    run_to_dir_keep(sys, opts, out, progress, &mut |_| Ok(Vec::new())).map(|(s, _)| s)
}

/// Writes a run's `timeseries.csv` into `out` (a new file), streamed: the text is never
/// held whole.
pub fn write_csv_file(out: &Path, sys: &System, table: &crate::output::Table) -> crate::Result<()> {
    let p = out.join("timeseries.csv");
    Ok(sei_io::output::write_new(&p, 0o644, &mut |w| {
        crate::output::write_csv(sys, table, w)
    })?)
}

/// Writes each figure as `STEM.svg` and `STEM.png`, rendering the PNGs on every core (the
/// bytes of a file do not depend on the thread that made it).
pub fn write_figures(out: &Path, figs: &[(String, String)]) -> crate::Result<()> {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, figs.len().max(1));
    let chunk = figs.len().div_ceil(threads).max(1);
    std::thread::scope(|scope| {
        let handles: Vec<_> = figs
            .chunks(chunk)
            .map(|part| {
                scope.spawn(move || -> crate::Result<()> {
                    for (stem, svg) in part {
                        write_file(out, &format!("{stem}.svg"), svg.as_bytes())?;
                        write_file(out, &format!("{stem}.png"), &crate::plots::png(svg)?)?;
                    }
                    Ok(())
                })
            })
            .collect();
        handles.into_iter().try_for_each(|h| {
            h.join().map_err(|_| {
                crate::Error::Computation("a figure-rendering thread panicked".into())
            })?
        })
    })
}

/// Writes one new file of a run's directory (mode 0644).
pub fn write_file(out: &Path, name: &str, bytes: &[u8]) -> crate::Result<()> {
    write_file_mode(out, name, bytes, 0o644)
}

/// Writes one new file of a run's directory with Unix `mode`.
pub fn write_file_mode(out: &Path, name: &str, bytes: &[u8], mode: u32) -> crate::Result<()> {
    if name.is_empty() || name.starts_with('.') || name.contains(['/', '\\']) {
        return Err(crate::Error::Input(format!(
            "\"{}\" is not a file name of a run directory",
            sei_io::text::safe(name)
        )));
    }
    let p = out.join(name);
    Ok(sei_io::output::write_new(&p, mode, &mut |w| {
        w.write_all(bytes)
    })?)
}

/// The files of a run directory, in the order they are listed in `summary.json`.
fn file_list(figs: &[(String, String)]) -> Vec<String> {
    let mut files = vec!["timeseries.csv".to_string(), "summary.json".to_string()];
    for (stem, _) in figs {
        files.push(format!("{stem}.svg"));
        files.push(format!("{stem}.png"));
    }
    files
}

/// Writes a whole run into `out` (a fresh directory, see [`sei_io::output::StagedDir`]):
/// the CSV, the summary listing every file written, the figures.
pub fn write_run(
    out: &Path,
    sys: &System,
    table: &crate::output::Table,
    summary: &mut Summary,
    figs: &[(String, String)],
) -> crate::Result<()> {
    summary.files = file_list(figs);
    std::fs::create_dir_all(out).map_err(|source| sei_io::output::OutputError::Io {
        path: out.into(),
        source,
    })?;
    write_csv_file(out, sys, table)?;
    write_file(
        out,
        "summary.json",
        (serde_json::to_string_pretty(summary)
            .map_err(|e| crate::Error::Computation(e.to_string()))?
            + "\n")
            .as_bytes(),
    )?;
    write_figures(out, figs)
}

/// Extra figures of a run, computed from its output table (the embedded cases' overlays).
pub type ExtraFigures<'a> =
    dyn FnMut(&crate::output::Table) -> crate::Result<Vec<(String, String)>> + 'a;

/// As [`run_to_dir`], also returning the sampled trace; `extra` adds figures.
pub fn run_to_dir_keep(
    sys: &System,
    opts: &SimOptions,
    out: &Path,
    progress: &mut crate::sim::Progress,
    extra: &mut ExtraFigures,
) -> crate::Result<(Summary, Trace)> {
    let trace = simulate(sys, opts, progress)?;
    let table = table(sys, &trace)?;
    let mut s = summary_of(sys, &table, trace.steps, trace.failure.clone())?;
    let mut figs = Vec::new();
    if !trace.t.is_empty() {
        figs = crate::plots::figures(sys, &table)?;
        figs.extend(extra(&table)?);
    }
    write_run(out, sys, &table, &mut s, &figs)?;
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
    progress: &mut crate::sim::Progress,
) -> crate::Result<Summary> {
    let mut tr = crate::emt::simulate(sys, opts, progress)?;
    let (mut s, table) = crate::emt::summarise(sys, &mut tr)?;
    let mut figs = Vec::new();
    if !table.t.is_empty() {
        figs = crate::plots::figures(sys, &table)?;
        figs.extend(crate::plots::emt_figures(sys, &table, &tr)?);
    }
    write_run(out, sys, &table, &mut s, &figs)?;
    Ok(s)
}
