//! The seed's case studies, embedded (`grid-sim reproduce NAME`): the scenario files of
//! `specs/scenarios/` and the inverter and design files they reference, compiled in, and
//! the seed's comparison figures.

use crate::model::System;
use plotters::style::colors::{BLUE, GREEN, MAGENTA, RED};
use std::path::Path;

/// Embedded scenarios: (name, scenario text).
pub const CASES: [(&str, &str); 13] = [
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
    (
        "two-ibr-angle-droop",
        include_str!("../../../specs/scenarios/two-ibr-angle-droop.json"),
    ),
    // The seed's Fig. `iodq_compare_network`: the SEI case, drawn against the intrusive
    // angle-droop method and no stabilisation (its overlays below).
    (
        "compare-intrusive",
        include_str!("../../../specs/scenarios/two-ibr-sei.json"),
    ),
    (
        "ten-ibr",
        include_str!("../../../specs/scenarios/ten-ibr.json"),
    ),
    (
        "ten-ibr-sei5",
        include_str!("../../../specs/scenarios/ten-ibr-sei5.json"),
    ),
];

/// A figure overlaying one column of several cases, drawn by `reproduce` of its first case.
pub struct Comparison {
    /// The legend of each case.
    pub labels: &'static [&'static str],
    /// Whether each legend gives the case's settling time after the tie.
    pub settling: bool,
    /// The colours of the cases, in order.
    pub colours: &'static [plotters::style::RGBColor],
    /// The cases, the reproduced one first.
    pub cases: &'static [&'static str],
    pub column: &'static str,
    pub stem: &'static str,
    pub title: &'static str,
}

/// The seed's comparison figures: Fig. `detailVSsimple` (P₁ of the detailed and the
/// droop-only model) and Fig. `SNR` (i_od2 with SEIs, with sensor noise at 50 and 30 dB,
/// and with the SEI at IBR 2 only).
pub const COMPARISONS: [Comparison; 6] = [
    Comparison {
        labels: &["two-ibr-simplified", "two-ibr"],
        settling: false,
        colours: &[BLUE, RED],
        cases: &["two-ibr-simplified", "two-ibr"],
        column: "IBR1.P",
        stem: "IBR1_P_detailed_vs_simplified",
        title: "P of IBR 1: droop-only (simplified) vs detailed model",
    },
    Comparison {
        labels: &[
            "two-ibr-noise-30db",
            "two-ibr-noise-50db",
            "two-ibr-sei",
            "two-ibr-sei2",
        ],
        settling: false,
        colours: &[BLUE, RED, GREEN, MAGENTA],
        cases: &[
            "two-ibr-noise-30db",
            "two-ibr-noise-50db",
            "two-ibr-sei",
            "two-ibr-sei2",
        ],
        column: "IBR2.i_od",
        stem: "IBR2_i_od_noise_study",
        title: "i_od of IBR 2: sensor noise at 30 and 50 dB, noise-free, SEI at IBR 2 only",
    },
    intrusive("IBR1.i_od", "IBR1_i_od_compare_intrusive", "i_od of IBR 1"),
    intrusive("IBR1.i_oq", "IBR1_i_oq_compare_intrusive", "i_oq of IBR 1"),
    intrusive("IBR2.i_od", "IBR2_i_od_compare_intrusive", "i_od of IBR 2"),
    intrusive("IBR2.i_oq", "IBR2_i_oq_compare_intrusive", "i_oq of IBR 2"),
];

/// One panel of the seed's Fig. `iodq_compare_network`: SEIs against the angle droop (the
/// intrusive method), through the tie at 0.4 s. (Without stabilisation the currents grow
/// past 100 A and would flatten both; its figures are `reproduce two-ibr`'s.)
const fn intrusive(column: &'static str, stem: &'static str, title: &'static str) -> Comparison {
    Comparison {
        labels: &["SEIs", "angle droop (intrusive)"],
        settling: true,
        colours: &[BLUE, crate::plots::COMPARED],
        cases: &["compare-intrusive", "two-ibr-angle-droop"],
        column,
        stem,
        title,
    }
}

/// Runs an embedded case into `out` as `grid-sim run` would; a case in [`COMPARISONS`]
/// also runs its other case and draws the overlay.
pub fn reproduce(
    name: &str,
    opts: &crate::sim::SimOptions,
    out: &Path,
    progress: &mut crate::sim::Progress,
) -> crate::Result<crate::output::Summary> {
    let sys = load(name)?;
    let mut overlays = |table: &crate::output::Table| {
        // Each other case is simulated once, whatever the number of its figures.
        let mut others: Vec<(&str, System, crate::output::Table)> = Vec::new();
        let mut figs = Vec::new();
        for c in COMPARISONS.iter().filter(|c| c.cases[0] == name) {
            for other in &c.cases[1..] {
                if !others.iter().any(|o| o.0 == *other) {
                    let s = load(other)?;
                    let t = crate::sim::simulate(&s, opts, &mut crate::sim::quiet)?;
                    let tab = crate::output::table(&s, &t)?;
                    others.push((other, s, tab));
                }
            }
            let mut runs: Vec<(&System, &crate::output::Table)> = vec![(&sys, table)];
            for other in &c.cases[1..] {
                if let Some(o) = others.iter().find(|o| o.0 == *other) {
                    runs.push((&o.1, &o.2));
                }
            }
            let mut labels = Vec::new();
            for ((s, t), l) in runs.iter().zip(c.labels) {
                labels.push(match c.settling {
                    true => settling_label(s, t, c.column, l)?,
                    false => l.to_string(),
                });
            }
            let drawn: Vec<(&crate::output::Table, &str)> = runs
                .iter()
                .zip(&labels)
                .map(|((_, t), l)| (*t, l.as_str()))
                .collect();
            figs.push((
                c.stem.to_string(),
                crate::plots::overlay(c.title, c.column, &drawn, c.colours)?,
            ));
        }
        Ok(figs)
    };
    let (summary, _) = crate::run::run_to_dir_keep(&sys, opts, out, progress, &mut overlays)?;
    Ok(summary)
}

/// A legend with the settling time, after the first event, of the IBR whose `column` is
/// drawn: |i_o| within ±2 % of its final value (the criterion under which the seed's
/// "< 0.7 s" holds, `docs/reproduction.md`).
fn settling_label(
    sys: &System,
    table: &crate::output::Table,
    column: &str,
    label: &str,
) -> crate::Result<String> {
    let summary = crate::output::summary_of(sys, table, 0, None)?;
    let ibr = column.split('.').next().unwrap_or("");
    let t = summary
        .stages
        .get(1)
        .and_then(|st| st.envelopes.iter().find(|e| e.ibr == ibr))
        .and_then(|e| e.step.as_ref())
        .and_then(|r| r.settling_final.pct2);
    Ok(match t {
        Some(t) => format!("{label}: settles (±2 % of final) {t:.2} s after the tie"),
        None => format!("{label}: does not settle"),
    })
}

/// Embedded files the scenarios reference, by the path they use.
const FILES: [(&str, &str); 4] = [
    (
        "../ibr/gfm-pogaku.json",
        include_str!("../../../specs/ibr/gfm-pogaku.json"),
    ),
    (
        "../ibr/gfm-kiv78.json",
        include_str!("../../../specs/ibr/gfm-kiv78.json"),
    ),
    (
        "../ibr/gfm-kiv10.json",
        include_str!("../../../specs/ibr/gfm-kiv10.json"),
    ),
    (
        "ten-ibr-sei5/ibr5.design.json",
        include_str!("../../../specs/scenarios/ten-ibr-sei5/ibr5.design.json"),
    ),
];

/// Names of the embedded cases.
pub fn names() -> Vec<&'static str> {
    CASES.iter().map(|c| c.0).collect()
}

/// Builds an embedded case.
pub fn load(name: &str) -> crate::Result<System> {
    let text = CASES
        .iter()
        .find(|c| c.0 == name)
        .map(|c| c.1)
        .ok_or_else(|| {
            crate::Error::Usage(format!(
                "unknown case \"{name}\"; embedded cases: {}",
                names().join(", ")
            ))
        })?;
    let sc = crate::scenario::parse(text)
        .map_err(|e| crate::Error::Usage(format!("embedded {name}: {e}")))?;
    let read = |p: &Path| -> std::io::Result<String> {
        let key = p.to_string_lossy().replace('\\', "/");
        FILES
            .iter()
            .find(|f| key.ends_with(f.0.trim_start_matches("../")))
            .map(|f| f.1.to_string())
            .ok_or_else(|| std::io::Error::new(std::io::ErrorKind::NotFound, "not embedded"))
    };
    System::build_with(&sc, Path::new("embedded"), &read)
        .map_err(|e| crate::Error::Usage(format!("embedded {name}: {e}")))
}
