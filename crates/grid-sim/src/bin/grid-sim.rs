//! `grid-sim`: thin command-line front end over the `grid_sim` library.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "grid-sim",
    version,
    about = "Networked-microgrid simulation and small-signal analysis with and without SEIs"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Simulate a scenario: DIR/timeseries.csv, DIR/summary.json and SVG and PNG figures.
    Run {
        scenario: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Output sampling step (s); overrides the scenario's `simulation.output_step` (default 1e-4).
        #[arg(long)]
        output_step: Option<f64>,
        /// Relative tolerance; overrides `simulation.rtol` (default 1e-6).
        #[arg(long)]
        rtol: Option<f64>,
        /// Absolute tolerance; overrides `simulation.atol` (default 1e-6).
        #[arg(long)]
        atol: Option<f64>,
        #[command(flatten)]
        emt: EmtArgs,
    },
    /// Run one of the seed's embedded cases (two-ibr, two-ibr-sei, two-ibr-sei2, mg2-alone, two-ibr-cpl, two-ibr-cpl-sei, two-ibr-noise-50db, two-ibr-noise-30db, two-ibr-simplified, ten-ibr, ten-ibr-sei5).
    Reproduce {
        name: String,
        #[arg(long)]
        out: PathBuf,
        /// Output sampling step (s); overrides the case's (default 1e-4).
        #[arg(long)]
        output_step: Option<f64>,
        #[command(flatten)]
        emt: EmtArgs,
    },
    /// Black-box gain probe: an inverter's empirical L2 gain from terminal current injections
    /// and voltage measurements over the EMT band; compared with a certificate when given.
    ProbeGain {
        /// The inverter's parameter file (the black box).
        ibr: PathBuf,
        /// Override a parameter, e.g. `--set kiv=600` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
        /// A certificate to compare with (needs --pub or --trust).
        #[arg(long)]
        cert: Option<PathBuf>,
        /// A trusted public key file (repeatable).
        #[arg(long = "pub")]
        pubs: Vec<PathBuf>,
        /// A directory of trusted public keys.
        #[arg(long)]
        trust: Option<PathBuf>,
        /// Measurement tolerance: the check fails when the probe exceeds the certified γ by
        /// more than this fraction.
        #[arg(long, default_value_t = 0.02)]
        tol: f64,
        /// Injection amplitude (A).
        #[arg(long, default_value_t = 0.5)]
        amplitude: f64,
        /// Real power drawn at the operating point (W).
        #[arg(long, default_value_t = 0.0)]
        p_op: f64,
        /// Points of the logarithmic frequency grid.
        #[arg(long, default_value_t = 28)]
        points: usize,
    },
    /// Validate a manifest before deployment: certificates genuine, black-box gains not
    /// above their certificates, designs valid for them, every scenario stable.
    Validate {
        manifest: PathBuf,
        /// Write DIR/report.json and DIR/junit.xml.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Print the JSON report instead of the summary.
        #[arg(long)]
        json: bool,
        /// Check certificate validity at this time (RFC 3339) instead of now.
        #[arg(long)]
        now: Option<String>,
    },
    /// Eigenvalues of the linearisation at the equilibrium of the topology in force at time T.
    Eig {
        scenario: PathBuf,
        #[arg(long, default_value_t = 0.0)]
        at: f64,
        #[arg(long)]
        json: bool,
    },
}

/// The model a run uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Mode {
    /// The d-q average model, BDF (the seed's equations).
    Dq,
    /// Three-phase EMT: abc circuit, PWM converters, fixed-step RK4.
    Emt,
}

/// The EMT converter model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum ConverterArg {
    /// Sine-triangle PWM at the carrier frequency.
    Switching,
    /// Averaged converter.
    Average,
}

#[derive(clap::Args)]
struct EmtArgs {
    /// `dq` (default) or `emt`.
    #[arg(long, value_enum, default_value_t = Mode::Dq)]
    mode: Mode,
    /// EMT converter: `switching` (default) or `average`.
    #[arg(long, value_enum, default_value_t = ConverterArg::Switching)]
    converter: ConverterArg,
    /// EMT integration step (s); default 1/(20·f_s) = 6.25 µs at 8 kHz, smaller if RK4's
    /// stability bound for the network needs it (a larger step is refused).
    #[arg(long)]
    step: Option<f64>,
}

impl EmtArgs {
    fn options(&self, output_step: f64) -> grid_sim::emt::EmtOptions {
        grid_sim::emt::EmtOptions {
            converter: match self.converter {
                ConverterArg::Switching => grid_sim::emt::Converter::Switching,
                ConverterArg::Average => grid_sim::emt::Converter::Average,
            },
            step: self.step,
            output_step,
        }
    }
}

/// Runs `f` with a progress callback that drives a bar on stderr when it is a terminal
/// (nothing is drawn in CI or through a pipe).
fn with_progress<T>(sys: &grid_sim::model::System, f: impl FnOnce(&mut dyn FnMut(f64)) -> T) -> T {
    use std::io::IsTerminal;
    let pb = std::io::stderr().is_terminal().then(|| {
        let pb = indicatif::ProgressBar::new(1000);
        if let Ok(style) =
            indicatif::ProgressStyle::with_template("{bar:40} {percent:>3}% simulated  {elapsed}")
        {
            pb.set_style(style);
        }
        pb
    });
    let t_end = sys.t_end;
    let mut tick = |t: f64| {
        if let Some(p) = &pb {
            p.set_position((1000.0 * t / t_end) as u64);
        }
    };
    let r = f(&mut tick);
    if let Some(p) = &pb {
        p.finish_and_clear();
    }
    r
}

/// A d-q run given the progress callback.
type DqRun<'a> = dyn FnMut(&mut dyn FnMut(f64)) -> Result<grid_sim::output::Summary, String> + 'a;

/// A run in the mode `emt` asks for, with the progress bar: `dq` is the d-q run (a
/// scenario's or an embedded case's), the EMT mode is the same for both.
fn run_mode(
    sys: &grid_sim::model::System,
    opts: &grid_sim::sim::SimOptions,
    emt: &EmtArgs,
    out: &std::path::Path,
    dq: &mut DqRun,
) -> Result<grid_sim::output::Summary, String> {
    with_progress(sys, |tick| match emt.mode {
        Mode::Dq => dq(tick),
        Mode::Emt => grid_sim::run::run_emt_to_dir(sys, &emt.options(opts.output_step), out, tick),
    })
}

fn report(r: Result<grid_sim::output::Summary, String>, out: &std::path::Path) -> ExitCode {
    match r {
        Ok(s) => {
            for st in &s.stages {
                let g: Vec<String> = st
                    .envelopes
                    .iter()
                    .map(|e| {
                        format!(
                            "{} {}",
                            e.ibr,
                            e.growth_rate.map_or("-".into(), |g| format!("{g:+.3}/s"))
                        )
                    })
                    .collect();
                sei_cert::outln!(
                    "stage [{:.3}, {:.3}] s: {} (max Re λ {:+.4}); envelope growth {}",
                    st.t_start,
                    st.t_end,
                    if st.stable { "stable" } else { "UNSTABLE" },
                    st.max_real_eig,
                    g.join(", ")
                );
            }
            for e in s.energy.iter().filter(|e| e.e_vn != 0.0 || e.e_cn != 0.0) {
                sei_cert::outln!(
                    "energy {} [{:.2}, {:.2}] s: E = {:.1} J, E_c = {:.2} J, E_v = {:.2} J, |E_I/E| = {:.2}%",
                    e.ibr, e.t_start, e.t_end, e.e_n, e.e_cn, e.e_vn, e.ratio_percent
                );
            }
            sei_cert::outln!(
                "{} steps, {} samples -> {}",
                s.steps,
                s.samples,
                out.display()
            );
            if let Some(f) = &s.failure {
                eprintln!(
                    "grid-sim: error: the run stopped early: {f} (what was computed is written)"
                );
                return ExitCode::from(4);
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("grid-sim: error: {e}");
            ExitCode::from(3)
        }
    }
}

fn main() -> ExitCode {
    faer::set_global_parallelism(faer::Par::Seq);
    match Cli::parse().cmd {
        Cmd::Run {
            scenario,
            out,
            output_step,
            rtol,
            atol,
            emt,
        } => {
            let r = grid_sim::load(&scenario).and_then(|sys| {
                let d = grid_sim::sim::SimOptions::for_system(&sys);
                let opts = grid_sim::sim::SimOptions {
                    rtol: rtol.unwrap_or(d.rtol),
                    atol: atol.unwrap_or(d.atol),
                    output_step: output_step.unwrap_or(d.output_step),
                };
                run_mode(&sys, &opts, &emt, &out, &mut |tick| {
                    grid_sim::run::run_to_dir(&sys, &opts, &out, tick)
                })
                .map_err(|e| format!("{}: {e}", scenario.display()))
            });
            report(r, &out)
        }
        Cmd::Reproduce {
            name,
            out,
            output_step,
            emt,
        } => {
            let r = grid_sim::paper::load(&name).and_then(|sys| {
                let d = grid_sim::sim::SimOptions::for_system(&sys);
                let opts = grid_sim::sim::SimOptions {
                    output_step: output_step.unwrap_or(d.output_step),
                    ..d
                };
                run_mode(&sys, &opts, &emt, &out, &mut |tick| {
                    grid_sim::paper::reproduce(&name, &opts, &out, tick)
                })
            });
            report(r, &out)
        }
        Cmd::ProbeGain {
            ibr,
            set,
            json,
            cert,
            pubs,
            trust,
            tol,
            amplitude,
            p_op,
            points,
        } => probe_gain(
            &ibr,
            &set,
            json,
            cert.as_deref(),
            &pubs,
            trust.as_deref(),
            tol,
            grid_sim::probe::ProbeOptions {
                amplitude,
                p_op,
                points,
                ..Default::default()
            },
        ),
        Cmd::Validate {
            manifest,
            out,
            json,
            now,
        } => validate(&manifest, out.as_deref(), json, now.as_deref()),
        Cmd::Eig { scenario, at, json } => {
            let r = grid_sim::load(&scenario).and_then(|sys| {
                if !(at.is_finite() && at >= 0.0 && at <= sys.t_end) {
                    return Err(format!("--at: {at} is outside [0, t_end = {}]", sys.t_end));
                }
                grid_sim::analysis::analyse(&sys, at)
                    .map_err(|e| format!("{}: {e}", scenario.display()))
            });
            match r {
                Ok(a) => {
                    if json {
                        sei_cert::outln!(
                            "{}",
                            serde_json::to_string_pretty(&a).unwrap_or_default()
                        );
                    } else {
                        for isl in &a.islands {
                            sei_cert::outln!("island {:?}: {:.6} Hz", isl.buses, isl.freq_hz);
                        }
                        sei_cert::outln!(
                            "{:>14} {:>14} {:>9} {:>10}  dominant states",
                            "re",
                            "im",
                            "damping",
                            "freq (Hz)"
                        );
                        for m in &a.eigenvalues {
                            let dom: Vec<String> = m
                                .participation
                                .iter()
                                .take(3)
                                .map(|p| format!("{} {:.2}", p.state, p.factor))
                                .collect();
                            sei_cert::outln!(
                                "{:>14.4} {:>14.4} {:>9.4} {:>10.3}  {}{}",
                                m.re,
                                m.im,
                                m.damping,
                                m.freq_hz,
                                dom.join(", "),
                                if m.angle_reference {
                                    "  [angle reference]"
                                } else {
                                    ""
                                }
                            );
                        }
                        sei_cert::outln!(
                            "stable: {} (max real part {:.4} 1/s, angle references excluded)",
                            a.stable,
                            a.max_real_eig
                        );
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("grid-sim: error: {e}");
                    ExitCode::from(3)
                }
            }
        }
    }
}

/// `grid-sim probe-gain`: exit 0 when consistent (or no certificate), 1 when the probe
/// contradicts the certificate, 3 on bad input.
#[allow(clippy::too_many_arguments)]
fn probe_gain(
    ibr: &std::path::Path,
    set: &[String],
    json: bool,
    cert: Option<&std::path::Path>,
    pubs: &[PathBuf],
    trust: Option<&std::path::Path>,
    tol: f64,
    opts: grid_sim::probe::ProbeOptions,
) -> ExitCode {
    let fail = |e: String| {
        eprintln!("grid-sim: error: {e}");
        ExitCode::from(3)
    };
    let overrides = match grid_sim::validate::parse_overrides(set) {
        Ok(o) => o,
        Err(e) => return fail(e),
    };
    if !(tol >= 0.0 && tol.is_finite()) {
        return fail(format!("--tol: {tol} must be a finite fraction >= 0"));
    }
    let certified = match cert {
        None => None,
        Some(c) => match grid_sim::validate::certified_gamma(c, pubs, trust) {
            Ok(g) => Some(g),
            Err(e) => return fail(e),
        },
    };
    let model = match grid_sim::build::ibr_from_file(ibr, &overrides) {
        Ok(m) => m,
        Err(e) => return fail(format!("{}: {e}", ibr.display())),
    };
    let r = match grid_sim::probe::probe(&model, &opts) {
        Ok(r) => r,
        Err(e) => return fail(format!("{}: {e}", ibr.display())),
    };
    let verdict = certified.map(|g| (g, r.gamma_max <= g * (1.0 + tol)));
    if json {
        let mut v = serde_json::to_value(&r).unwrap_or_default();
        if let (Some((g, ok)), Some(obj)) = (verdict, v.as_object_mut()) {
            obj.insert("certified_gamma".into(), g.into());
            obj.insert("tolerance".into(), tol.into());
            obj.insert("consistent".into(), ok.into());
        }
        sei_cert::outln!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
    } else {
        sei_cert::outln!(
            "band {:.1} to {:.1} rad/s, {} frequencies, amplitude {} A, operating power {} W",
            r.band[0],
            r.band[1],
            r.curve.len(),
            r.amplitude,
            r.p_op
        );
        sei_cert::outln!(
            "gamma_max = {:.6} ohm at {:.2} rad/s ({:.1} Hz): an empirical lower bound on the L2 gain",
            r.gamma_max,
            r.peak_rad_s,
            r.peak_rad_s / (2.0 * std::f64::consts::PI)
        );
        sei_cert::outln!(
            "half the amplitude: {:.6} ({:.2e} relative); twice the settling: {:.6} ({:.2e} relative)",
            r.gamma_half_amplitude,
            r.amplitude_effect,
            r.gamma_double_settle,
            r.settle_effect
        );
        if let Some((g, ok)) = verdict {
            sei_cert::outln!(
                "certified gamma = {g}: {}",
                if ok {
                    format!("consistent (probe <= certified x (1 + {tol}))")
                } else {
                    format!(
                        "CONTRADICTED: the probe exceeds it by {:.2}% (tolerance {:.2}%)",
                        100.0 * (r.gamma_max / g - 1.0),
                        100.0 * tol
                    )
                }
            );
        }
    }
    match verdict {
        Some((_, false)) => ExitCode::from(1),
        _ => ExitCode::SUCCESS,
    }
}

/// `grid-sim validate`: exit 0 when every check passes, 1 when one fails, 3 when the
/// manifest cannot be run (unreadable, a missing file, no trusted key).
fn validate(
    manifest: &std::path::Path,
    out: Option<&std::path::Path>,
    json: bool,
    now: Option<&str>,
) -> ExitCode {
    let fail = |e: String| {
        eprintln!("grid-sim: error: {e}");
        ExitCode::from(3)
    };
    let now = match now {
        None => time::OffsetDateTime::now_utc(),
        Some(s) => match sei_cert::certificate::parse_time("--now", s) {
            Ok(t) => t,
            Err(e) => return fail(e.to_string()),
        },
    };
    let mut note = |c: &grid_sim::validate::Check| {
        if !json {
            sei_cert::outln!(
                "{} {:<11} {}: {}",
                if c.passed { "PASS" } else { "FAIL" },
                c.kind,
                c.name,
                c.detail
            );
        }
    };
    let r = match grid_sim::validate::run(
        manifest,
        now,
        &grid_sim::probe::ProbeOptions::default(),
        &mut note,
    ) {
        Ok(r) => r,
        Err(e) => return fail(e),
    };
    let text = serde_json::to_string_pretty(&r).unwrap_or_default() + "\n";
    if let Some(dir) = out {
        for (name, body) in [
            ("report.json", text.clone()),
            ("junit.xml", grid_sim::validate::junit(&r)),
        ] {
            if let Err(e) = grid_sim::run::write_file(dir, name, body.as_bytes()) {
                return fail(e);
            }
        }
    }
    if json {
        sei_cert::outln!("{}", text.trim_end());
    } else {
        let failed: Vec<String> = r
            .checks
            .iter()
            .filter(|c| !c.passed)
            .map(|c| format!("{} {}", c.kind, c.name))
            .collect();
        sei_cert::outln!(
            "{}: {} of {} checks passed{}",
            r.manifest,
            r.checks.len() - failed.len(),
            r.checks.len(),
            if failed.is_empty() {
                String::new()
            } else {
                format!("; failed: {}", failed.join(", "))
            }
        );
    }
    if r.passed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}
