//! Golden tests: the toolkit's own figures, pinned near the code's own accuracy.
//!
//! For every embedded case (`grid-sim reproduce NAME`) and the other scenarios of
//! `specs/scenarios/` (`gfm-gfl`, `two-gfm-breaker`): the run summary (per stage the
//! equilibrium by state, the islands' frequencies, the largest real part, the envelope
//! trends and step metrics; the SEI energies; the solver's step count) and the ten
//! right-most eigenvalues of every stage. Also the gain probe of the three GFM parameter
//! files, the EMT modes of the ten-IBR case and of the two-IBR case against the d-q
//! model, and the certified
//! γ bracket of every parameter file in `specs/ibr/` (what `gain-cert` certifies, 1e-10).
//! They are in `tests/data/golden/grid-sim.json`; `SEI_BLESS=1 cargo test -p grid-sim --test golden`
//! rewrites them (review the diff before committing it).
//!
//! Tolerances (relative to max(|x|, 1) unless said): eigenvalues, equilibria, island
//! frequencies 1e-8 (Newton converges to 1e-10, the dense eigensolver is backward stable);
//! numbers read off a trajectory (energies, envelope slopes, settling, overshoot) 1e-5,
//! the BDF's tolerance being 1e-6 and its step sequence free to differ across CPUs by a
//! rounding; settling times 0.5 ms (five output samples: a threshold crossing read off a
//! sampled trajectory); step counts 5%; probe gains 1e-7; γ brackets 1e-10; the
//! frequencies of maxima (peaks) 1e-6.

use serde_json::{json, Value};
use std::path::PathBuf;

mod common;

fn golden_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/golden/grid-sim.json")
}

/// The tolerance of a number, from the name of its member.
fn tolerance(key: &str) -> (f64, bool) {
    match key {
        "steps" => (0.05, true),
        // A threshold crossing read off samples 0.1 ms apart: a few samples of play.
        "pct2" | "pct5" => (5e-4, false),
        // Gains of order 1e-6 rad/W: relative, or max(|x|, 1) would hide them.
        "m_delta" | "m_delta_max" | "m_delta_tuned" => (1e-8, true),
        "re" | "im" | "max_real_eig" | "omega" | "freq_hz" | "equilibrium" => (1e-8, false),
        "gamma_max" | "gamma_half_amplitude" | "gamma_double_settle" => (1e-7, false),
        // The argument of a flat maximum moves as the square root of a rounding.
        "peak_rad_s" | "peak" => (1e-6, false),
        "amplitude_effect" | "settle_effect" => (1e-3, false),
        // A difference of two solutions (the d-q one's BDF at rtol 1e-6).
        "deviation_from_dq" => (0.02, true),
        "gamma_upper" | "gamma_lower" => (1e-10, false),
        _ => (1e-5, false),
    }
}

/// Every difference between `got` and `want` beyond its tolerance, with its path.
fn diff(path: &str, key: &str, got: &Value, want: &Value, out: &mut Vec<String>) {
    match (got, want) {
        (Value::Number(a), Value::Number(b)) => {
            let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
            let (tol, relative_only) = tolerance(key);
            let scale = if relative_only {
                b.abs()
            } else {
                b.abs().max(1.0)
            };
            if (a - b).abs() > tol * scale {
                out.push(format!("{path}: {a:e} vs golden {b:e} (tolerance {tol:e})"));
            }
        }
        (Value::Array(a), Value::Array(b)) if a.len() == b.len() => {
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                diff(&format!("{path}[{i}]"), key, x, y, out);
            }
        }
        (Value::Object(a), Value::Object(b)) if a.len() == b.len() => {
            for (k, y) in b {
                match a.get(k) {
                    Some(x) => diff(&format!("{path}.{k}"), k, x, y, out),
                    None => out.push(format!("{path}.{k}: missing")),
                }
            }
        }
        (a, b) if a == b => {}
        (a, b) => out.push(format!("{path}: {a} vs golden {b}")),
    }
}

/// The pinned figures of one embedded case.
fn case(name: &str) -> Value {
    figures_of(&grid_sim::paper::load(name).unwrap())
}

/// The pinned figures of a scenario: its summary and the ten right-most eigenvalues of
/// every stage.
fn figures_of(sys: &grid_sim::model::System) -> Value {
    let sys = sys.clone();
    let opts = grid_sim::sim::SimOptions::for_system(&sys);
    let trace = grid_sim::sim::simulate(&sys, &opts, &mut grid_sim::sim::quiet).unwrap();
    let table = grid_sim::output::table(&sys, &trace).unwrap();
    let summary =
        grid_sim::output::summary_of(&sys, &table, trace.steps, trace.failure.clone()).unwrap();
    let mut eig = Vec::new();
    for st in &summary.stages {
        let a = grid_sim::analysis::analyse(&sys, 0.5 * (st.t_start + st.t_end)).unwrap();
        let mut modes: Vec<&grid_sim::analysis::Mode> = a
            .eigenvalues
            .iter()
            .filter(|m| !m.angle_reference)
            .collect();
        modes.sort_by(|x, y| y.re.total_cmp(&x.re).then(y.im.total_cmp(&x.im)));
        eig.push(
            modes
                .iter()
                .take(10)
                .map(|m| json!({"re": m.re, "im": m.im}))
                .collect::<Vec<_>>(),
        );
    }
    let mut s = serde_json::to_value(&summary).unwrap();
    if let Some(o) = s.as_object_mut() {
        o.remove("files");
    }
    json!({"summary": s, "eigenvalues": eig})
}

fn emt(name: &str, converter: grid_sim::emt::Converter) -> Value {
    let sys = grid_sim::paper::load(name).unwrap();
    let opts = grid_sim::emt::EmtOptions {
        converter,
        output_step: grid_sim::sim::SimOptions::for_system(&sys).output_step,
        ..Default::default()
    };
    let mut tr = grid_sim::emt::simulate(&sys, &opts, &mut grid_sim::sim::quiet).unwrap();
    let (s, _) = grid_sim::emt::summarise(&sys, &mut tr).unwrap();
    let env: Vec<Value> = s
        .stages
        .iter()
        .map(|st| {
            json!(st
                .envelopes
                .iter()
                .map(|e| e.growth_rate)
                .collect::<Vec<_>>())
        })
        .collect();
    json!({"envelope_growth": env, "energy": s.energy, "steps": tr.steps})
}

/// The two-IBR case in both EMT modes against the d-q model: the largest deviation of the
/// recovered terminal currents from the d-q run's per IBR (A), and the growth rates.
fn emt_against_dq(converter: grid_sim::emt::Converter) -> Value {
    let sys = grid_sim::paper::load("two-ibr").unwrap();
    let dq = grid_sim::sim::simulate(&sys, &Default::default(), &mut grid_sim::sim::quiet).unwrap();
    let opts = grid_sim::emt::EmtOptions {
        converter,
        ..Default::default()
    };
    let mut tr = grid_sim::emt::simulate(&sys, &opts, &mut grid_sim::sim::quiet).unwrap();
    let cols = grid_sim::emt::EmtModel::new(&sys).unwrap().columns();
    let head = grid_sim::output::header(&sys);
    let at = |v: &[String], n: &str| v.iter().position(|c| c == n).unwrap();
    let deviation: Vec<f64> = ["IBR1", "IBR2"]
        .iter()
        .map(|ibr| {
            let mut worst = 0.0f64;
            for s in ["i_od", "i_oq"] {
                let name = format!("{ibr}.{s}");
                let (a, b) = (at(&head, &name), at(&cols, &name));
                for (k, x) in dq.x.iter().enumerate() {
                    let row = grid_sim::output::signals(&sys, dq.t[k], x);
                    worst = worst.max((row[a] - tr.rows[k][b]).abs());
                }
            }
            worst
        })
        .collect();
    let (s, _) = grid_sim::emt::summarise(&sys, &mut tr).unwrap();
    let growth: Vec<_> = s.stages[1]
        .envelopes
        .iter()
        .map(|e| e.growth_rate)
        .collect();
    json!({"deviation_from_dq": deviation, "envelope_growth": growth})
}

fn probe(file: &str) -> Value {
    let m = grid_sim::build::ibr_from_file(&common::ibr(file), &Default::default()).unwrap();
    let r = grid_sim::probe::probe(&m, &Default::default()).unwrap();
    json!({
        "gamma_max": r.gamma_max,
        "peak_rad_s": r.peak_rad_s,
        "gamma_half_amplitude": r.gamma_half_amplitude,
        "gamma_double_settle": r.gamma_double_settle,
    })
}

/// The certified γ bracket of a parameter file's linear model (what `gain-cert` signs).
fn gamma(file: &str) -> Value {
    let text = std::fs::read_to_string(common::ibr(file)).unwrap();
    let p = sei_ibr::parse_ibr(&text).unwrap();
    let sys = sei_ibr::linear_model(&p).unwrap();
    let h = sei_numerics::hinf_norm(&sys, &Default::default()).unwrap();
    json!({"gamma_upper": h.gamma_upper, "gamma_lower": h.gamma_lower, "peak": h.peak_rad_s})
}

#[test]
fn the_toolkits_own_figures_are_unchanged() {
    let mut got = serde_json::Map::new();
    for name in grid_sim::paper::names() {
        got.insert(format!("case {name}"), case(name));
    }
    // The scenarios of `specs/scenarios/` that are not embedded cases.
    for f in ["gfm-gfl", "two-gfm-breaker"] {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../specs/scenarios")
            .join(format!("{f}.json"));
        got.insert(
            format!("scenario {f}"),
            figures_of(&grid_sim::load(&path).unwrap()),
        );
    }
    // Our reconstruction of the intrusive method's condition (docs/angle-droop.md).
    let ad = grid_sim::paper::load("two-ibr-angle-droop").unwrap();
    got.insert(
        "angle-droop-check two-ibr-angle-droop".into(),
        serde_json::to_value(grid_sim::intrusive::angle_droop_condition(&ad, 0.5).unwrap())
            .unwrap(),
    );
    got.insert(
        "emt ten-ibr average".into(),
        emt("ten-ibr", grid_sim::emt::Converter::Average),
    );
    got.insert(
        "emt ten-ibr switching".into(),
        emt("ten-ibr", grid_sim::emt::Converter::Switching),
    );
    got.insert(
        "emt two-ibr average".into(),
        emt_against_dq(grid_sim::emt::Converter::Average),
    );
    got.insert(
        "emt two-ibr switching".into(),
        emt_against_dq(grid_sim::emt::Converter::Switching),
    );
    for f in ["gfm-pogaku", "gfm-kiv78", "gfm-kiv10"] {
        got.insert(format!("probe {f}"), probe(f));
    }
    for f in ["gfm-pogaku", "gfm-kiv78", "gfm-kiv10", "gfl-paper"] {
        got.insert(format!("gamma {f}"), gamma(f));
    }
    let got = Value::Object(got);
    if std::env::var_os("SEI_BLESS").is_some() {
        std::fs::write(
            golden_path(),
            serde_json::to_string_pretty(&got).unwrap() + "\n",
        )
        .unwrap();
        return;
    }
    let want: Value =
        serde_json::from_str(&std::fs::read_to_string(golden_path()).unwrap()).unwrap();
    let mut out = Vec::new();
    diff("", "", &got, &want, &mut out);
    // Which entries differ, and how many of their figures.
    let mut entries: Vec<(String, usize)> = Vec::new();
    for d in &out {
        let entry = d
            .trim_start_matches('.')
            .split('.')
            .next()
            .unwrap_or("")
            .to_string();
        match entries.last_mut() {
            Some((e, n)) if *e == entry => *n += 1,
            _ => entries.push((entry, 1)),
        }
    }
    let entries: Vec<String> = entries.iter().map(|(e, n)| format!("{e} ({n})")).collect();
    assert!(
        out.is_empty(),
        "{} figures differ from tests/data/golden/grid-sim.json (SEI_BLESS=1 rewrites it), in {}:\n{}",
        out.len(),
        entries.join(", "),
        out.iter().take(40).cloned().collect::<Vec<_>>().join("\n")
    );
}
