//! What a run writes: named time series (CSV) and a per-stage summary (JSON).

use crate::analysis::{analyse, sei_refs};
use crate::model::{IbrModel, Inverter, SeiRef, System, Topology};
use crate::sim::{boundaries, Trace};
use serde::Serialize;

/// Values of the columns of [`header`] at state x in topology `topo`: per IBR the current at
/// its connection to the bus `i_od, i_oq` (own frame; with an SEI, on the grid side of it,
/// which differs from the IBR's own terminal current by the shunt source's αΔv), terminal voltage
/// `v_od, v_oq`, `P, Q` (the filtered measurements of a GFM; the instantaneous values of a
/// GFL) and `omega`; then every line's current.
pub fn signals_in(sys: &System, topo: &Topology, x: &[f64]) -> Vec<f64> {
    let net = sys.network(topo, x);
    let none = vec![None; sys.ibrs.len()];
    let mut v = Vec::new();
    for (k, ibr) in sys.ibrs.iter().enumerate() {
        let o = sys.ibr_offset(k);
        let term = sys.terminal_at(k, x, &net, &none);
        let (p, q) = match &ibr.model {
            Inverter::Params(IbrModel::Gfm(_)) => {
                (x[o + crate::layout::gfm::P], x[o + crate::layout::gfm::Q])
            }
            _ => (
                1.5 * (term.v[0] * term.i_g[0] + term.v[1] * term.i_g[1]),
                1.5 * (term.v[1] * term.i_g[0] - term.v[0] * term.i_g[1]),
            ),
        };
        v.extend([
            -term.i_g[0],
            -term.i_g[1],
            term.v[0],
            term.v[1],
            p,
            q,
            sys.omega_of(k, x),
        ]);
    }
    for i in &net.i_line {
        v.extend(i.iter().copied());
    }
    v
}

/// [`signals_in`] at time t (the topology in force then).
pub fn signals(sys: &System, t: f64, x: &[f64]) -> Vec<f64> {
    signals_in(sys, &sys.topology_at(t), x)
}

/// The column names matching [`signals`].
pub fn header(sys: &System) -> Vec<String> {
    let mut h = Vec::new();
    for ibr in &sys.ibrs {
        for s in ["i_od", "i_oq", "v_od", "v_oq", "P", "Q", "omega"] {
            h.push(format!("{}.{s}", ibr.name));
        }
    }
    for l in &sys.lines {
        h.push(format!("line {}.i_D", l.name));
        h.push(format!("line {}.i_Q", l.name));
    }
    h
}

/// Every column a run can write, `t` excluded: [`header`], then per IBR `P_out` (produced,
/// 3/2 v·i_out) and, with an SEI, `P_v` (consumed by its series voltage source, 3/2 v''·i_g)
/// and `P_c` (consumed by its shunt current source, −3/2 v·i'').
pub fn all_columns(sys: &System) -> Vec<String> {
    let mut h = header(sys);
    for ibr in &sys.ibrs {
        h.push(format!("{}.P_out", ibr.name));
        if ibr.sei.is_some() {
            h.push(format!("{}.P_v", ibr.name));
            h.push(format!("{}.P_c", ibr.name));
        }
    }
    h
}

/// Whether a `simulation.record` entry selects a column: equal to it, or a prefix of it
/// when it ends in `*`.
pub fn column_matches(pattern: &str, column: &str) -> bool {
    match pattern.strip_suffix('*') {
        Some(prefix) => column.starts_with(prefix),
        None => pattern == column,
    }
}

/// Every column of [`all_columns`] at every sample, computed once per run and shared by
/// the CSV, the summary and the figures.
#[derive(Clone, Debug)]
pub struct Table {
    pub columns: Vec<String>,
    pub t: Vec<f64>,
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// Index of a column.
    pub fn col(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// One column over all samples.
    pub fn series(&self, c: usize) -> Vec<f64> {
        self.rows.iter().map(|r| r[c]).collect()
    }
}

/// Builds the [`Table`] of a trace.
pub fn table(sys: &System, trace: &Trace) -> crate::Result<Table> {
    let timeline = RefTimeline::new(sys)?;
    let stages = sys.stages();
    let mut rows = Vec::with_capacity(trace.t.len());
    // FMU inverters: their outputs at a chunk of samples in one exchange each.
    let fmus: Vec<(usize, &crate::fmu_ibr::FmuIbr)> = (sys.ibrs.iter().enumerate())
        .filter_map(|(k, i)| i.model.fmu().map(|f| (k, f)))
        .collect();
    const CHUNK: usize = 2048;
    for (c, (t, x)) in trace.t.iter().zip(&trace.x).enumerate() {
        if !fmus.is_empty() && c % CHUNK == 0 {
            let end = (c + CHUNK).min(trace.x.len());
            let ahead: Vec<(&crate::fmu_ibr::FmuIbr, Vec<&[f64]>)> = fmus
                .iter()
                .map(|(k, f)| {
                    let o = sys.ibr_offset(*k) + 1;
                    (
                        *f,
                        trace.x[c..end].iter().map(|x| &x[o..o + f.n()]).collect(),
                    )
                })
                .collect();
            let all: Vec<&crate::fmu_ibr::FmuIbr> = fmus.iter().map(|(_, f)| *f).collect();
            crate::fmu_ibr::forget_prefetched(&all);
            crate::fmu_ibr::prefetch_outputs(&ahead);
        }
        let topo = stages
            .iter()
            .rev()
            .find(|(ts, _)| *ts <= *t)
            .map_or(&stages[0].1, |s| &s.1);
        let mut row = signals_in(sys, topo, x);
        let net = sys.network(topo, x);
        let refs = timeline.at(*t);
        for (k, ibr) in sys.ibrs.iter().enumerate() {
            let p = powers(sys, k, x, &net, refs);
            row.push(p[0]);
            if ibr.sei.is_some() {
                row.extend([p[2], p[1]]);
            }
        }
        rows.push(row);
    }
    let all: Vec<&crate::fmu_ibr::FmuIbr> = fmus.iter().map(|(_, f)| *f).collect();
    crate::fmu_ibr::forget_prefetched(&all);
    if let Some(why) = sys.fmu_failure() {
        // The table needs the FMU's outputs at every sample, which a failed FMU cannot give.
        return Err(crate::Error::Computation(match &trace.failure {
            Some(f) => format!(
                "the run stopped early: {f}; nothing is written (the d-q table needs every FMU's outputs at every sample, which a failed FMU cannot give)"
            ),
            None => why,
        }));
    }
    Ok(Table {
        columns: all_columns(sys),
        t: trace.t.clone(),
        rows,
    })
}

/// Writes the time series as CSV: `t`, then the columns of the table that
/// `simulation.record` selects (all by default), in order. Full precision (the shortest
/// decimal that reads back to the same `f64`, integral values as integers).
pub fn write_csv(sys: &System, table: &Table, w: &mut dyn std::io::Write) -> std::io::Result<()> {
    let keep: Vec<usize> = (0..table.columns.len())
        .filter(|&c| {
            sys.record
                .as_ref()
                .is_none_or(|r| r.iter().any(|p| column_matches(p, &table.columns[c])))
        })
        .collect();
    let mut line = String::from("t");
    for &c in &keep {
        line.push(',');
        line.push_str(&sei_io::text::csv_field(&table.columns[c]));
    }
    line.push('\n');
    w.write_all(line.as_bytes())?;
    let mut buf = ryu::Buffer::new();
    let mut num = |s: &mut String, v: f64| {
        if v == v.trunc() && v.abs() < 1e15 {
            // ryu writes "1.0"; integral values are written as integers.
            s.push_str(&format!("{}", v as i64));
        } else {
            s.push_str(buf.format(v));
        }
    };
    for (t, row) in table.t.iter().zip(&table.rows) {
        line.clear();
        num(&mut line, *t);
        for &c in &keep {
            line.push(',');
            num(&mut line, row[c]);
        }
        line.push('\n');
        w.write_all(line.as_bytes())?;
    }
    Ok(())
}

/// [`write_csv`] into a string.
pub fn csv_of(sys: &System, table: &Table) -> String {
    let mut v = Vec::new();
    // Writing to a Vec cannot fail, and the text is ASCII.
    let _ = write_csv(sys, table, &mut v);
    String::from_utf8_lossy(&v).into_owned()
}

/// [`csv_of`] of a trace's [`table`].
pub fn csv(sys: &System, trace: &Trace) -> crate::Result<String> {
    Ok(csv_of(sys, &table(sys, trace)?))
}

/// Envelope trend of one IBR's terminal current magnitude over a stage.
#[derive(Clone, Debug, Serialize)]
pub struct Envelope {
    pub ibr: String,
    /// Least-squares slope of ln(peak-to-peak of |i_o| per 50 ms window) (1/s): > 0 grows;
    /// `null` when the current is constant to 1e-6 of its size.
    pub growth_rate: Option<f64>,
    /// Peak-to-peak of |i_o| (A) in the stage's first and last window.
    pub first_window_p2p: f64,
    pub last_window_p2p: f64,
    /// The step response of |i_o| over the stage ([`crate::step_response`]: overshoot,
    /// undershoot, settling times within ±2 % and ±5 % of the step, of the final value and
    /// of the largest swing); `null` when there is no step.
    pub step: Option<crate::step_response::StepResponse>,
}

/// SEI energies of one IBR over a window (the seed's energy table).
#[derive(Clone, Debug, Serialize)]
pub struct Energy {
    pub ibr: String,
    pub t_start: f64,
    pub t_end: f64,
    /// Energy produced by the IBR (J): ∫ 3/2 v·i_out.
    pub e_n: f64,
    /// Energy consumed by the SEI's shunt current source (J): −∫ 3/2 v·i''.
    pub e_cn: f64,
    /// Energy consumed by the SEI's series voltage source (J): ∫ 3/2 v''·i_g.
    pub e_vn: f64,
    /// |(E_cn + E_vn)/E_n| in percent; `None` (JSON `null`) when the IBR produced no energy
    /// in the window (|E_n| at most [`NO_ENERGY`] of the largest IBR's: disconnected, or
    /// idle), where the ratio would be rounding over rounding.
    pub ratio_percent: Option<f64>,
}

/// Instantaneous powers (W) of IBR k: (P_n produced, P_cn shunt consumed, P_vn series consumed).
fn powers(
    sys: &System,
    k: usize,
    x: &[f64],
    net: &crate::dynamics::Network<f64>,
    refs: &[Option<SeiRef>],
) -> [f64; 3] {
    let t = sys.terminal_at(k, x, net, refs);
    let dot = |a: [f64; 2], b: [f64; 2]| 1.5 * (a[0] * b[0] + a[1] * b[1]);
    [
        dot(t.v, t.i_out),
        -dot(t.v, t.i_shunt),
        dot(t.v_series, t.i_g),
    ]
}

/// The SEI references in force over the run, per segment start.
struct RefTimeline(Vec<(f64, Vec<Option<SeiRef>>)>);

impl RefTimeline {
    fn new(sys: &System) -> crate::Result<Self> {
        boundaries(sys)
            .iter()
            .map(|&t| Ok((t, sei_refs(sys, t)?)))
            .collect::<crate::Result<_>>()
            .map(RefTimeline)
    }
    /// The references of the last segment that started at or before t.
    fn at(&self, t: f64) -> &[Option<SeiRef>] {
        let mut r: &[Option<SeiRef>] = self.0.first().map_or(&[], |x| &x.1);
        for (tb, rr) in &self.0 {
            if *tb <= t {
                r = rr;
            }
        }
        r
    }
}

/// Relative energy below which an IBR counts as having produced none in a window.
pub const NO_ENERGY: f64 = 1e-9;

/// SEI energies over `windows`, trapezoidal rule on the samples of the table's `P_out`,
/// `P_c` and `P_v` columns.
pub fn energies(sys: &System, table: &Table, windows: &[[f64; 2]]) -> Vec<Energy> {
    let mut out = Vec::new();
    for w in windows {
        for ibr in &sys.ibrs {
            let cols: Vec<Option<usize>> = ["P_out", "P_c", "P_v"]
                .iter()
                .map(|c| table.col(&format!("{}.{c}", ibr.name)))
                .collect();
            let mut e = [0.0f64; 3];
            let mut prev: Option<(f64, [f64; 3])> = None;
            for (t, row) in table.t.iter().zip(&table.rows) {
                if *t < w[0] || *t > w[1] {
                    continue;
                }
                let p = [0, 1, 2].map(|j| cols[j].map_or(0.0, |c| row[c]));
                if let Some((tp, pp)) = prev {
                    for j in 0..3 {
                        e[j] += 0.5 * (p[j] + pp[j]) * (t - tp);
                    }
                }
                prev = Some((*t, p));
            }
            out.push(Energy {
                ibr: ibr.name.clone(),
                t_start: w[0],
                t_end: w[1],
                e_n: e[0],
                e_cn: e[1],
                e_vn: e[2],
                ratio_percent: Some(100.0 * ((e[1] + e[2]) / e[0]).abs()),
            });
        }
        // The ratio only where the IBR produced energy (relative to this window's largest).
        let start = out.len() - sys.ibrs.len();
        let window = &mut out[start..];
        let largest = window.iter().map(|e| e.e_n.abs()).fold(0.0, f64::max);
        for e in window {
            if !(e.e_n.abs() > NO_ENERGY * largest) {
                e.ratio_percent = None;
            }
        }
    }
    out
}

/// One topology stage.
#[derive(Clone, Debug, Serialize)]
pub struct Stage {
    pub t_start: f64,
    pub t_end: f64,
    /// The verdict: small-signal at the stage's equilibrium (angle references excluded), or,
    /// in a flat-start EMT run (FMU inverters without a d-q model), from the
    /// waveforms ([`waveform_verdict`]).
    pub stable: bool,
    /// Where the verdict comes from: `"eigenvalues"` or `"waveforms"`.
    pub verdict_from: &'static str,
    /// The rightmost eigenvalue's real part (`null` for a verdict from the waveforms).
    pub max_real_eig: Option<f64>,
    /// The stage's islands and their steady-state frequencies.
    pub islands: Vec<crate::analysis::IslandInfo>,
    /// The stage's equilibrium (the operating point its eigenvalues are taken at), by state.
    pub equilibrium: Vec<(String, f64)>,
    pub envelopes: Vec<Envelope>,
}

impl Stage {
    /// What the verdict rests on, for messages: `max Re λ = …/s`, or the waveforms.
    pub fn basis(&self) -> String {
        match self.max_real_eig {
            Some(m) => format!("max Re λ = {m:+.4}/s"),
            None => "from the waveforms".into(),
        }
    }
}

/// The run summary.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub stages: Vec<Stage>,
    pub steps: usize,
    pub samples: usize,
    /// SEI energies per window (`simulation.energy_windows`, default: each stage).
    pub energy: Vec<Energy>,
    pub failure: Option<String>,
    /// EMT runs: the integrator's statistics.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub emt: Option<EmtStats>,
    /// Every file of the run directory, this one included (what `--force` may replace).
    pub files: Vec<String>,
}

/// The statistics of an EMT run ([`crate::emt`]).
#[derive(Clone, Debug, Serialize)]
pub struct EmtStats {
    /// The integration step (s) and the carrier frequency (Hz).
    pub step: f64,
    pub f_s: f64,
    /// Switching: the switching instants located, and the poles switched at a step's start
    /// (found past their instant there: after an event's jump).
    pub crossings: usize,
    pub catch_ups: usize,
    /// Evaluations of the right-hand side.
    pub evaluations: usize,
}

const WINDOW: f64 = 0.05;

/// |i_o| of IBR `k` at every sample.
fn current_magnitude(sys: &System, table: &Table, k: usize) -> Vec<f64> {
    let name = &sys.ibrs[k].name;
    // An EMT run: the carrier-period mean, free of the switching ripple.
    if let Some(c) = table.col(&format!("{name}.i_o_mean")) {
        return table.series(c);
    }
    match (
        table.col(&format!("{name}.i_od")),
        table.col(&format!("{name}.i_oq")),
    ) {
        (Some(d), Some(q)) => table.rows.iter().map(|r| r[d].hypot(r[q])).collect(),
        _ => vec![0.0; table.rows.len()],
    }
}

fn envelope(sys: &System, table: &Table, k: usize, ta: f64, tb: f64) -> Envelope {
    let mags = current_magnitude(sys, table, k);
    let samples = || table.t.iter().copied().zip(mags.iter().copied());
    let mut windows: Vec<(f64, f64)> = Vec::new();
    // Whole windows in the stage; the 1e-9 guards the quotient against rounding below an
    // integer (0.6 / 0.05 = 11.999999999999998 would drop the last window).
    let nw = ((tb - ta) / WINDOW + 1e-9).floor() as usize;
    for w in 0..nw {
        let (wa, wb) = (ta + w as f64 * WINDOW, ta + (w + 1) as f64 * WINDOW);
        let vals: Vec<f64> = samples()
            .filter(|(t, _)| *t >= wa && *t < wb)
            .map(|(_, m)| m)
            .collect();
        if vals.len() < 2 {
            continue;
        }
        let p2p = vals.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - vals.iter().cloned().fold(f64::INFINITY, f64::min);
        windows.push((0.5 * (wa + wb), p2p));
    }
    // Skip the first window (the switching transient itself) in the fit, and report no trend
    // when the oscillation is below 1e-6 of the current itself (numerically constant).
    let level = mags.iter().copied().fold(0.0, f64::max).max(1e-12);
    let pts: Vec<(f64, f64)> = windows
        .iter()
        .skip(1)
        .filter(|(_, a)| *a > 1e-6 * level)
        .map(|&(t, a)| (t, a.ln()))
        .collect();
    let growth_rate = if pts.len() >= 3 {
        let n = pts.len() as f64;
        let (mt, my) = (
            pts.iter().map(|p| p.0).sum::<f64>() / n,
            pts.iter().map(|p| p.1).sum::<f64>() / n,
        );
        let sxy: f64 = pts.iter().map(|p| (p.0 - mt) * (p.1 - my)).sum();
        let sxx: f64 = pts.iter().map(|p| (p.0 - mt).powi(2)).sum();
        Some(sxy / sxx)
    } else {
        None
    };
    // Step response of |i_o| over the stage.
    let series: Vec<(f64, f64)> = samples().filter(|(t, _)| *t >= ta && *t <= tb).collect();
    let step = crate::step_response::step_response(&series, ta, WINDOW);
    Envelope {
        ibr: sys.ibrs[k].name.clone(),
        growth_rate,
        first_window_p2p: windows.first().map_or(0.0, |w| w.1),
        last_window_p2p: windows.last().map_or(0.0, |w| w.1),
        step,
    }
}

/// A stage's oscillation counts as settled, for a verdict from the waveforms, when its
/// last window's peak-to-peak |i_o| is at most this fraction of the largest |i_o| of the
/// stage.
pub const WAVEFORM_SETTLED: f64 = 0.01;

/// The slowest decay a verdict from the waveforms accepts as stable when the oscillation
/// has not settled (1/s): an envelope fitted to decay more slowly (a time constant above
/// 5 s) is not shown to decay within a stage of a few seconds, and a limit cycle fits near 0.
pub const WAVEFORM_MIN_DECAY: f64 = 0.2;

/// A stage's verdict from the waveforms (a flat-start EMT run, whose co-simulated FMU
/// inverters have no d-q model): stable if, for every inverter, the oscillation of |i_o|
/// has settled by the stage's end (the peak-to-peak in its last 50 ms window at most
/// [`WAVEFORM_SETTLED`] of the largest |i_o| in the stage) or visibly decays (the
/// envelope's fitted growth rate, [`Envelope::growth_rate`], at most
/// −[`WAVEFORM_MIN_DECAY`], and the last window's peak-to-peak at most half the first's). A
/// sustained oscillation, a limit cycle, is neither. A stage shorter than two windows is
/// not judged stable. What a simulation shows, not a proof: a mode slower than the stage,
/// or not excited, escapes it.
pub fn waveform_verdict(
    sys: &System,
    table: &Table,
    ta: f64,
    tb: f64,
    envelopes: &[Envelope],
) -> bool {
    if tb - ta < 2.0 * WINDOW - 1e-9 {
        return false;
    }
    (0..sys.ibrs.len()).zip(envelopes).all(|(k, e)| {
        let level = table
            .t
            .iter()
            .zip(current_magnitude(sys, table, k))
            .filter(|(t, _)| **t >= ta && **t <= tb)
            .map(|(_, m)| m)
            .fold(0.0f64, f64::max);
        e.last_window_p2p <= WAVEFORM_SETTLED * level
            || e.growth_rate.is_some_and(|g| g <= -WAVEFORM_MIN_DECAY)
                && e.last_window_p2p <= 0.5 * e.first_window_p2p
    })
}

/// States from which a run's stage verdicts come from the sparse eigenanalysis (the 20
/// eigenvalues nearest each of [`crate::analysis::SPARSE_SHIFTS`]) instead of the dense
/// one, about 130 inverters: above the crossover of `docs/performance.md` ("Sparse
/// eigenanalysis", near 100), since the dense verdict is complete and the sparse one only
/// inside its shifts' disks.
pub const SPARSE_EIG_MIN: usize = 2000;

/// The analysis of the topology at `t`: dense below [`SPARSE_EIG_MIN`] active states,
/// sparse from there (detailed model).
fn stage_analysis(sys: &System, t: f64) -> crate::Result<crate::analysis::Analysis> {
    let active = sys.active_states(&sys.topology_at(t)).len();
    if active >= SPARSE_EIG_MIN && sys.fidelity == crate::scenario::Fidelity::Detailed {
        Ok(crate::analysis::analyse_sparse(sys, t, 20)?.0)
    } else {
        analyse(sys, t)
    }
}

/// Stage verdicts (eigenvalues) and envelope trends (time series) of a trace's [`table`].
pub fn summary(sys: &System, trace: &Trace) -> crate::Result<Summary> {
    summary_of(sys, &table(sys, trace)?, trace.steps, trace.failure.clone())
}

/// [`summary`] from an already built table (of either mode), the integrator's step count
/// and why the run stopped early, if it did.
pub fn summary_of(
    sys: &System,
    table: &Table,
    steps: usize,
    failure: Option<String>,
) -> crate::Result<Summary> {
    let mut times = sys.stage_times();
    times.push(sys.t_end);
    times.dedup();
    let mut stages = Vec::new();
    for w in times.windows(2) {
        let (ta, tb) = (w[0], w[1]);
        if tb <= ta {
            continue;
        }
        let envelopes: Vec<Envelope> = (0..sys.ibrs.len())
            .map(|k| envelope(sys, table, k, ta, tb))
            .collect();
        let stage = if sys.flat_start() {
            Stage {
                t_start: ta,
                t_end: tb,
                stable: waveform_verdict(sys, table, ta, tb, &envelopes),
                verdict_from: "waveforms",
                max_real_eig: None,
                islands: Vec::new(),
                equilibrium: Vec::new(),
                envelopes,
            }
        } else {
            let a = stage_analysis(sys, ta)?;
            Stage {
                t_start: ta,
                t_end: tb,
                stable: a.stable,
                verdict_from: "eigenvalues",
                max_real_eig: Some(a.max_real_eig),
                islands: a.islands,
                equilibrium: a.equilibrium,
                envelopes,
            }
        };
        stages.push(stage);
    }
    let windows: Vec<[f64; 2]> = if sys.energy_windows.is_empty() {
        stages.iter().map(|s| [s.t_start, s.t_end]).collect()
    } else {
        sys.energy_windows.clone()
    };
    let energy = energies(sys, table, &windows);
    Ok(Summary {
        scenario: sys.name.clone(),
        stages,
        steps,
        samples: table.t.len(),
        energy,
        failure,
        emt: None,
        files: Vec::new(),
    })
}
