//! The command line of `grid-sim`: its arguments (clap) and one function per subcommand,
//! each writing what the command prints to a sink ([`sei_io::Stdout`] from the binary, a
//! `String` in tests). The binary parses, calls [`execute`], and maps an error to its exit
//! code by its kind ([`crate::Error::exit`]).

use clap::{Parser, Subcommand};
use sei_io::output::{Kind, Plan, StagedDir};
use sei_io::text::{path as safe_path, safe};
use sei_io::Exit;
use std::fmt::Write;
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(
    name = "grid-sim",
    version,
    about = "Networked-microgrid simulation and small-signal analysis with and without SEIs",
    after_help = sei_io::exit::HELP
)]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Cmd,
    #[command(flatten)]
    pub fmu: FmuPolicyArgs,
}

/// How every FMU of the command runs (docs/fmi.md, "Confinement").
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct FmuPolicyArgs {
    /// Every FMU call of this command must have returned within this many seconds of the
    /// first FMU's start, counted across calls (default 3600).
    #[arg(long, global = true, value_name = "SECONDS")]
    pub fmu_deadline: Option<f64>,
    /// Run an FMU's native code even where a layer of its confinement cannot be set up
    /// (the layers missing are printed by `probe-gain --verbose`).
    #[arg(long, global = true)]
    pub allow_unconfined_fmu: bool,
    /// The most continuous states one FMU may have, checked before anything of that size
    /// is allocated.
    #[arg(long, global = true, default_value_t = sei_fmi::host::DEFAULT_MAX_STATES)]
    pub fmu_max_states: usize,
}

impl FmuPolicyArgs {
    /// Set the command's FMU policy ([`sei_fmi::host::set_policy`]).
    pub fn apply(&self) -> crate::Result<()> {
        sei_fmi::host::Policy::from_flags(self.fmu_deadline, self.allow_unconfined_fmu)
            .map(|p| {
                sei_fmi::host::set_policy(sei_fmi::host::Policy {
                    max_states: self.fmu_max_states,
                    ..p
                })
            })
            .map_err(|e| crate::Error::Usage(e.to_string()))
    }
}

#[derive(Subcommand)]
pub enum Cmd {
    /// Simulate a scenario: DIR/timeseries.csv, DIR/summary.json and SVG and PNG figures.
    #[command(allow_negative_numbers = true)]
    Run {
        /// The scenario file (docs/scenario.md).
        scenario: PathBuf,
        /// Relative tolerance; overrides `simulation.rtol` (default 1e-6).
        #[arg(allow_hyphen_values = true, long)]
        rtol: Option<f64>,
        /// Absolute tolerance; overrides `simulation.atol` (default 1e-6).
        #[arg(allow_hyphen_values = true, long)]
        atol: Option<f64>,
        #[command(flatten)]
        run: RunArgs,
    },
    /// Run one of the seed's embedded cases (two-ibr, two-ibr-sei, two-ibr-sei2, mg2-alone, two-ibr-cpl, two-ibr-cpl-sei, two-ibr-noise-50db, two-ibr-noise-30db, two-ibr-simplified, two-ibr-angle-droop, compare-intrusive, ten-ibr, ten-ibr-sei5).
    #[command(allow_negative_numbers = true)]
    Reproduce {
        /// The case's name.
        name: String,
        #[command(flatten)]
        run: RunArgs,
    },
    /// Black-box gain probe: an inverter's empirical L2 gain from terminal current injections
    /// and voltage measurements over the EMT band; compared with a certificate when given.
    #[command(allow_negative_numbers = true)]
    ProbeGain {
        /// The black box: an inverter FMU with the d-q port (specs/formats/fmu-port.md,
        /// co-simulation), or an inverter parameter file.
        ibr: PathBuf,
        /// Override a parameter (`--set kiv=600`), or set an FMU variable before
        /// initialisation (`--set name=value`); repeatable.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// FMU: a port input's value at the operating point, name=value (repeatable).
        #[arg(long = "operating-point", value_name = "NAME=VALUE")]
        operating_point: Vec<String>,
        /// FMU: the port's input signals (default i_od,i_oq).
        #[arg(long, value_delimiter = ',')]
        inputs: Vec<String>,
        /// FMU: the port's output signals (default v_od,v_oq).
        #[arg(long, value_delimiter = ',')]
        outputs: Vec<String>,
        /// The band swept, low,high in rad/s (default: parameter file [5 ω_c, π f_s]; FMU
        /// [157, 25133], the seed's inverters').
        #[arg(allow_hyphen_values = true, long, value_delimiter = ',')]
        band: Vec<f64>,
        /// FMU: longest time one FMU call may take, seconds.
        #[arg(allow_hyphen_values = true, long, default_value_t = 300.0)]
        fmu_timeout: f64,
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
        #[arg(allow_hyphen_values = true, long, default_value_t = 0.02)]
        tol: f64,
        /// Injection amplitude (A).
        #[arg(allow_hyphen_values = true, long, default_value_t = 0.5)]
        amplitude: f64,
        /// Real power drawn at the operating point (W).
        #[arg(allow_hyphen_values = true, long, default_value_t = 0.0)]
        p_op: f64,
        /// Points of the logarithmic frequency grid, in [3, 400].
        #[arg(long, default_value_t = 28)]
        points: usize,
        /// Also print the layers of confinement the FMU's native code ran in.
        #[arg(long)]
        verbose: bool,
    },
    /// Validate a manifest before deployment: certificates genuine, black-box gains not
    /// above their certificates, designs valid for them, every scenario stable.
    #[command(allow_negative_numbers = true)]
    Validate {
        /// The validation manifest (docs/ci.md).
        manifest: PathBuf,
        /// Write DIR/report.json and DIR/junit.xml (a new directory, or with --force a
        /// previous report's).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace a previous report directory at --out.
        #[arg(long)]
        force: bool,
        /// Print the JSON report instead of the summary.
        #[arg(long)]
        json: bool,
        /// Check certificate validity at this time instead of now (YYYY-MM-DD or RFC 3339).
        #[arg(long, alias = "now")]
        at: Option<String>,
        /// Run shard K of N of the checks (K/N, cargo-nextest's count convention; join the
        /// shards' reports with `grid-sim merge`).
        #[arg(long, value_name = "K/N")]
        partition: Option<String>,
        /// Seal the report with an HMAC-SHA256 under the CI's secret key in this file (at
        /// least 32 bytes): `merge --hmac-key` then refuses any shard edited without it.
        #[arg(long, value_name = "FILE")]
        hmac_key: Option<PathBuf>,
    },
    /// Join the JSON reports of `validate --partition K/N` (every shard exactly once) into
    /// the report of the whole manifest, exit 1 if a check failed; or the sweep.json files
    /// of `sweep --partition K/N` into the whole sweep's.
    Merge {
        /// The shards' report.json (validate) or sweep.json (sweep) files.
        #[arg(required = true)]
        reports: Vec<PathBuf>,
        /// Write the whole report's directory: DIR/report.json and DIR/junit.xml, or for
        /// sweeps DIR/sweep.json, members.csv and the histogram (a new directory, or with
        /// --force a previous one of the same kind).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace a previous report directory at --out.
        #[arg(long)]
        force: bool,
        /// Print the JSON report instead of the summary.
        #[arg(long)]
        json: bool,
        /// Require every shard's HMAC under the CI's secret key in this file, and seal the
        /// merged report with it.
        #[arg(long, value_name = "FILE")]
        hmac_key: Option<PathBuf>,
        /// The manifest the shards validated: its inputs' SHA-256 now must be those the
        /// shards judged.
        #[arg(long)]
        manifest: Option<PathBuf>,
    },
    /// Generate a synthetic networked microgrid (docs/scenario.md, "Generated networks"):
    /// DIR/scenario.json and the parameter files it names, seeded and deterministic.
    Generate {
        #[command(flatten)]
        spec: crate::generate::Spec,
        /// The directory to write (created; its files may not exist unless --force).
        #[arg(long)]
        out: PathBuf,
        /// Replace existing files of the same names in --out.
        #[arg(long)]
        force: bool,
        /// Print what was written as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Draw M members of a base scenario's family of topologies and switching sequences
    /// (docs/sweep.md) and give every stage of each an eigenvalue verdict, with the base's
    /// SEIs and without any: the stable fractions, the worst member, DIR/sweep.json,
    /// DIR/members.csv, DIR/histogram.svg and .png, and the worst members as scenario files.
    Sweep {
        /// The base scenario (docs/scenario.md).
        scenario: PathBuf,
        /// Members of the sweep, at most 1 000 000.
        #[arg(long, default_value_t = crate::sweep::DEFAULT_MEMBERS)]
        members: usize,
        /// Seed of the draws (member i is the i-th stream of it).
        #[arg(long, default_value_t = crate::sweep::DEFAULT_SEED)]
        seed: u64,
        /// Evaluate shard K of N of the members (K/N, cargo-nextest's count convention;
        /// join the shards' sweep.json with `grid-sim merge`).
        #[arg(long, value_name = "K/N")]
        partition: Option<String>,
        /// Write member I's scenario file and the files it names into --out instead of
        /// sweeping (rerun it with `grid-sim run` or `grid-sim eig`).
        #[arg(long, value_name = "I")]
        member: Option<usize>,
        /// Write the sweep's files to this directory (new, or with --force a previous
        /// sweep's).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Replace a previous sweep's directory at --out.
        #[arg(long)]
        force: bool,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
        /// Exit 1 unless every member with SEIs (or, if the base has none, every member) is
        /// stable at every stage.
        #[arg(long)]
        require_stable: bool,
        /// Simulate the worst member (with SEIs when the base has them) in the d-q model
        /// and check that no current envelope grows; fails like --require-stable.
        #[arg(long)]
        simulate_worst: bool,
        /// Most states of the base system (exit 6 above it).
        #[arg(long, default_value_t = crate::budget::DEFAULT_MAX_STATES)]
        max_states: usize,
    },
    /// Our reconstruction of the distributed condition the seed's intrusive method tunes
    /// its angle droops to (docs/angle-droop.md): per angle-droop IBR, m_delta against
    /// 1/(2·Σ a_nj) at the topology in force at time T; exit 1 if it fails anywhere.
    #[command(allow_negative_numbers = true)]
    AngleDroopCheck {
        /// The scenario file.
        scenario: PathBuf,
        /// Time (s) whose topology is checked, in [0, t_end].
        #[arg(allow_hyphen_values = true, long, default_value_t = 0.0)]
        at: f64,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Eigenvalues of the linearisation at the equilibrium of the topology in force at time T.
    #[command(allow_negative_numbers = true)]
    Eig {
        /// The scenario file.
        scenario: PathBuf,
        /// Time (s) whose topology is linearised, in [0, t_end].
        #[arg(allow_hyphen_values = true, long, default_value_t = 0.0)]
        at: f64,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
        /// Most states of the system (exit 6 above it); default 3000, with --sparse 20000.
        #[arg(long)]
        max_states: Option<usize>,
        /// The eigenvalues nearest six shifts along the imaginary axis by shift-invert
        /// Arnoldi on the sparse Jacobian, instead of every eigenvalue dense
        /// (docs/scenario.md: complete inside each shift's disk only).
        #[arg(long)]
        sparse: bool,
        /// With --sparse: eigenvalues wanted per shift.
        #[arg(long, default_value_t = 20)]
        count: usize,
    },
}

/// The model a run uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// The d-q average model, BDF (the seed's equations).
    Dq,
    /// Three-phase EMT: abc circuit, PWM converters, fixed-step RK4.
    Emt,
}

/// The d-q BDF's linear algebra.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Jacobian {
    /// Sparse from [`crate::sim::SPARSE_BDF_MIN`] states.
    Auto,
    Dense,
    Sparse,
}

impl Jacobian {
    fn sparse_min(self) -> usize {
        match self {
            Jacobian::Auto => crate::sim::SPARSE_BDF_MIN,
            Jacobian::Dense => usize::MAX,
            Jacobian::Sparse => 0,
        }
    }
}

/// The EMT converter model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ConverterArg {
    /// Sine-triangle PWM at the carrier frequency.
    Switching,
    /// Averaged converter.
    Average,
}

/// What `run` and `reproduce` share: the run directory, the output step, the mode and the
/// limits.
#[derive(clap::Args)]
pub struct RunArgs {
    /// The run directory: new, or (with --force) a previous run's, which it replaces.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace a previous run's directory at --out (only the files its summary lists).
    #[arg(long)]
    pub force: bool,
    /// Output sampling step (s); overrides the scenario's `simulation.output_step` (default 1e-4).
    #[arg(allow_hyphen_values = true, long)]
    pub output_step: Option<f64>,
    #[command(flatten)]
    pub emt: EmtArgs,
    /// d-q mode: the BDF's Jacobian and LU, `dense`, `sparse` (faer's sparse LU on the
    /// declared pattern) or `auto` (sparse from 200 states, docs/performance.md).
    #[arg(long, value_enum, default_value_t = Jacobian::Auto)]
    pub jacobian: Jacobian,
    #[command(flatten)]
    pub limits: LimitArgs,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args)]
pub struct EmtArgs {
    /// `dq` (default) or `emt`.
    #[arg(long, value_enum, default_value_t = Mode::Dq)]
    pub mode: Mode,
    /// EMT converter: `switching` (default) or `average`.
    #[arg(long, value_enum, default_value_t = ConverterArg::Switching)]
    pub converter: ConverterArg,
    /// EMT integration step (s); default 1/(20·f_s) = 6.25 µs at 8 kHz, smaller if RK4's
    /// stability bound for the network needs it (a larger step is refused).
    #[arg(allow_hyphen_values = true, long)]
    pub step: Option<f64>,
    /// EMT: communication step of the co-simulated FMU inverters (s); default 10 µs
    /// (docs/fmi.md shows the convergence in it).
    #[arg(allow_hyphen_values = true, long)]
    pub fmu_step: Option<f64>,
}

#[derive(clap::Args)]
pub struct LimitArgs {
    /// Largest estimated memory of a run (GiB); a run above it is refused (exit 6).
    #[arg(allow_hyphen_values = true, long, default_value_t = crate::budget::DEFAULT_MAX_MEMORY_GIB)]
    pub max_memory: f64,
    /// Largest estimated number of integration steps (exit 6 above it).
    #[arg(allow_hyphen_values = true, long, default_value_t = crate::budget::DEFAULT_MAX_STEPS)]
    pub max_steps: f64,
    /// Most states of the system (exit 6 above it).
    #[arg(long, default_value_t = crate::budget::SPARSE_MAX_STATES)]
    pub max_states: usize,
}

impl LimitArgs {
    fn budget(&self) -> crate::Result<crate::budget::Budget> {
        for (flag, x) in [
            ("--max-memory", self.max_memory),
            ("--max-steps", self.max_steps),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return Err(crate::Error::Usage(format!(
                    "{flag}: {x} must be a positive number"
                )));
            }
        }
        Ok(crate::budget::Budget {
            max_bytes: sei_io::limit::gib(self.max_memory),
            max_steps: self.max_steps,
            max_states: self.max_states,
        })
    }
}

/// A run's directory, staged under the output policy; `inputs` may not lie inside it.
fn stage_run(out: &Path, force: bool, inputs: &[PathBuf]) -> crate::Result<StagedDir> {
    let inputs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
    StagedDir::new(out, force, "summary.json", &run_file, &inputs).map_err(crate::Error::Output)
}

/// The kinds of file a run directory holds: what `--force` may replace.
fn run_file(name: &str) -> bool {
    name == "timeseries.csv" || name.ends_with(".svg") || name.ends_with(".png")
}

/// A positive, finite time step given on the command line.
fn positive(flag: &str, x: Option<f64>) -> crate::Result<()> {
    match x {
        Some(v) if !(v.is_finite() && v > 0.0) => Err(crate::Error::Usage(format!(
            "{flag}: {v} must be a positive number"
        ))),
        _ => Ok(()),
    }
}

impl EmtArgs {
    fn options(&self, output_step: f64) -> crate::emt::EmtOptions {
        crate::emt::EmtOptions {
            converter: match self.converter {
                ConverterArg::Switching => crate::emt::Converter::Switching,
                ConverterArg::Average => crate::emt::Converter::Average,
            },
            step: self.step,
            output_step,
            fmu_step: self.fmu_step,
        }
    }
}

/// Runs `f` with a progress callback that drives a bar on stderr when it is a terminal
/// (nothing is drawn in CI or through a pipe).
fn with_progress<T>(
    sys: &crate::model::System,
    f: impl FnOnce(&mut crate::sim::Progress) -> T,
) -> T {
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
        std::ops::ControlFlow::Continue(())
    };
    let r = f(&mut tick);
    if let Some(p) = &pb {
        p.finish_and_clear();
    }
    r
}

/// A d-q run given the progress callback.
type DqRun<'a> = dyn FnMut(&mut crate::sim::Progress) -> crate::Result<crate::output::Summary> + 'a;

/// A run in the mode `emt` asks for, with the progress bar: `dq` is the d-q run (a
/// scenario's or an embedded case's), the EMT mode is the same for both.
fn run_mode(
    sys: &crate::model::System,
    opts: &crate::sim::SimOptions,
    emt: &EmtArgs,
    out: &std::path::Path,
    dq: &mut DqRun,
) -> crate::Result<crate::output::Summary> {
    with_progress(sys, |tick| match emt.mode {
        Mode::Dq => dq(tick),
        Mode::Emt => crate::run::run_emt_to_dir(sys, &emt.options(opts.output_step), out, tick),
    })
}

/// Prints a run's summary; exit 4 when it stopped early (what was computed is written).
fn report(
    o: &mut dyn Write,
    s: &crate::output::Summary,
    out: &Path,
    json: bool,
) -> crate::Result<Exit> {
    if json {
        sei_io::say!(o, "{}", sei_io::text::json(s));
    } else {
        for st in &s.stages {
            let g: Vec<String> = st
                .envelopes
                .iter()
                .map(|e| {
                    format!(
                        "{} {}",
                        safe(&e.ibr),
                        e.growth_rate.map_or("-".into(), |g| format!("{g:+.3}/s"))
                    )
                })
                .collect();
            sei_io::say!(
                o,
                "stage [{:.3}, {:.3}] s: {} ({}); envelope growth {}",
                st.t_start,
                st.t_end,
                if st.stable { "stable" } else { "UNSTABLE" },
                st.basis(),
                g.join(", ")
            );
        }
        for e in s.energy.iter().filter(|e| e.e_vn != 0.0 || e.e_cn != 0.0) {
            sei_io::say!(
 o,
                "energy {} [{:.2}, {:.2}] s: E = {:.1} J, E_c = {:.2} J, E_v = {:.2} J, |E_I/E| = {}",
                safe(&e.ibr), e.t_start, e.t_end, e.e_n, e.e_cn, e.e_vn,
                e.ratio_percent.map_or("n/a (no energy produced)".into(), |r| format!("{r:.2}%"))
            );
        }
        sei_io::say!(
            o,
            "{} steps, {} samples -> {} ({} files)",
            s.steps,
            s.samples,
            safe_path(out),
            s.files.len()
        );
    }
    match &s.failure {
        Some(f) => Err(crate::Error::Computation(format!(
            "the run stopped early: {f} (what was computed is written)"
        ))),
        None => Ok(Exit::Success),
    }
}

/// What `run` and `reproduce` share: the output directory staged before any work, the
/// estimate checked against the budget, the run, the directory published.
fn simulate_into(
    o: &mut dyn Write,
    sys: &crate::model::System,
    opts: &crate::sim::SimOptions,
    run: &RunArgs,
    staged: sei_io::output::StagedDir,
    dq: &mut DqRun,
) -> crate::Result<Exit> {
    let (emt, limits, json) = (&run.emt, &run.limits, run.json);
    if emt.mode == Mode::Emt && run.jacobian != Jacobian::Auto {
        return Err(crate::Error::Usage(
            "--jacobian: chooses the d-q BDF's linear algebra; the EMT mode is explicit RK4".into(),
        ));
    }
    positive("--output-step", Some(opts.output_step))?;
    positive("--step", emt.step)?;
    positive("--fmu-step", emt.fmu_step)?;
    let budget = limits.budget()?;
    // The size first: the EMT step below already solves every stage's eigenvalues.
    budget
        .check_states(sys.nstates())
        .map_err(crate::Error::Limit)?;
    if emt.mode == Mode::Emt {
        // A scenario the EMT mode cannot represent is a bad input, not a failed run.
        crate::emt::EmtModel::new(sys)?;
    }
    let emt_step = match emt.mode {
        Mode::Dq => None,
        Mode::Emt => Some(crate::emt::step(sys, emt.step)?),
    };
    let est = crate::budget::estimate(sys, opts.output_step, emt_step);
    budget.check(&est).map_err(crate::Error::Limit)?;
    let summary = run_mode(sys, opts, emt, staged.path(), dq)?;
    let out = staged.target().to_path_buf();
    staged.publish().map_err(crate::Error::Output)?;
    report(o, &summary, &out, json)
}

fn run_scenario(
    o: &mut dyn Write,
    scenario: &Path,
    rtol: Option<f64>,
    atol: Option<f64>,
    run: &RunArgs,
) -> crate::Result<Exit> {
    positive("--rtol", rtol)?;
    positive("--atol", atol)?;
    positive("--output-step", run.output_step)?;
    let staged = stage_run(&run.out, run.force, &crate::scenario::inputs(scenario))?;
    let sys = crate::load(scenario)?;
    let d = crate::sim::SimOptions::for_system(&sys);
    let opts = crate::sim::SimOptions {
        rtol: rtol.unwrap_or(d.rtol),
        atol: atol.unwrap_or(d.atol),
        output_step: run.output_step.unwrap_or(d.output_step),
        sparse_min: run.jacobian.sparse_min(),
    };
    let path = staged.path().to_path_buf();
    simulate_into(o, &sys, &opts, run, staged, &mut |tick| {
        crate::run::run_to_dir(&sys, &opts, &path, tick).map_err(|e| e.context(safe_path(scenario)))
    })
}

fn reproduce(o: &mut dyn Write, name: &str, run: &RunArgs) -> crate::Result<Exit> {
    positive("--output-step", run.output_step)?;
    let sys = crate::paper::load(name)?;
    let staged = stage_run(&run.out, run.force, &[])?;
    let d = crate::sim::SimOptions::for_system(&sys);
    let opts = crate::sim::SimOptions {
        output_step: run.output_step.unwrap_or(d.output_step),
        sparse_min: run.jacobian.sparse_min(),
        ..d
    };
    let path = staged.path().to_path_buf();
    simulate_into(o, &sys, &opts, run, staged, &mut |tick| {
        crate::paper::reproduce(name, &opts, &path, tick)
    })
}

fn eig(
    o: &mut dyn Write,
    scenario: &Path,
    at: f64,
    json: bool,
    max_states: usize,
    sparse: Option<usize>,
) -> crate::Result<Exit> {
    let sys = crate::load(scenario)?;
    crate::budget::Budget {
        max_states,
        ..Default::default()
    }
    .check_states(sys.nstates())
    .map_err(crate::Error::Limit)?;
    if !(at.is_finite() && at >= 0.0 && at <= sys.t_end) {
        return Err(crate::Error::Usage(format!(
            "--at: {at} is outside [0, t_end = {}]",
            sys.t_end
        )));
    }
    // A spinner with the elapsed time on a terminal: the analysis has no steps to count.
    let spinner = {
        use std::io::IsTerminal;
        (std::io::stderr().is_terminal() && sys.nstates() >= 1000).then(|| {
            let pb = indicatif::ProgressBar::new_spinner();
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{spinner} eigenanalysis of {msg}  {elapsed}",
            ) {
                pb.set_style(style);
            }
            pb.set_message(format!("{} states", sys.nstates()));
            pb.enable_steady_tick(std::time::Duration::from_millis(200));
            pb
        })
    };
    let (a, info) = match sparse {
        None => (crate::analysis::analyse(&sys, at), None),
        Some(count) => match crate::analysis::analyse_sparse(&sys, at, count) {
            Ok((a, i)) => (Ok(a), Some(i)),
            Err(e) => (Err(e), None),
        },
    };
    if let Some(pb) = &spinner {
        pb.finish_and_clear();
    }
    let a = a.map_err(|e| e.context(safe_path(scenario)))?;
    if json {
        let mut v = serde_json::to_value(&a)
            .map_err(|e| crate::Error::Computation(format!("analysis: {e}")))?;
        if let (Some(i), Some(obj)) = (&info, v.as_object_mut()) {
            let iv = serde_json::to_value(i)
                .map_err(|e| crate::Error::Computation(format!("analysis: {e}")))?;
            obj.insert("sparse".into(), iv);
        }
        sei_io::say!(o, "{}", sei_io::text::json(&v));
        return Ok(Exit::Success);
    }
    if let Some(i) = &info {
        sei_io::say!(
            o,
            "sparse: {} states, {} nonzeros, {} colours; {} eigenvalues found (largest residual {:.1e}), the {} rightmost shown",
            i.states,
            i.nonzeros,
            i.colours,
            i.found,
            i.max_residual,
            a.eigenvalues.len()
        );
        for r in &i.shifts {
            sei_io::say!(
                o,
                "  shift {:.0}{:+.0}j: {} nearest within {:.4e} of it ({} Arnoldi steps)",
                r.shift_re,
                r.shift_im,
                r.found,
                r.radius,
                r.steps
            );
        }
    }
    for isl in &a.islands {
        sei_io::say!(o, "island {:?}: {:.6} Hz", isl.buses, isl.freq_hz);
    }
    sei_io::say!(
        o,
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
            .map(|p| format!("{} {:.2}", safe(&p.state), p.factor))
            .collect();
        sei_io::say!(
            o,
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
    sei_io::say!(
        o,
        "stable: {} (max real part {:.4} 1/s, angle references excluded)",
        a.stable,
        a.max_real_eig
    );
    Ok(Exit::Success)
}

/// `grid-sim probe-gain`: exit 0 when consistent (or no certificate), 1 when the probe
/// contradicts the certificate.
#[allow(clippy::too_many_arguments)]
fn probe_gain(
    o: &mut dyn Write,
    ibr: &Path,
    set: &[String],
    verbose: bool,
    port: &crate::probe_fmu::FmuPort,
    json: bool,
    cert: Option<&Path>,
    pubs: &[PathBuf],
    trust: Option<&Path>,
    tol: f64,
    opts: crate::probe::ProbeOptions,
) -> crate::Result<Exit> {
    if !(tol >= 0.0 && tol.is_finite()) {
        return Err(crate::Error::Usage(format!(
            "--tol: {tol} must be a finite fraction >= 0"
        )));
    }
    crate::probe::check_options(&opts)?;
    let certified = match cert {
        None => None,
        Some(c) => Some(crate::validate::certified_gamma(c, pubs, trust)?),
    };
    let r = crate::probe_fmu::probe_file(ibr, set, port, &opts)?;
    let verdict = certified.map(|g| (g, r.gamma_max <= g * (1.0 + tol)));
    if json {
        let mut v = serde_json::to_value(&r)
            .map_err(|e| crate::Error::Computation(format!("probe result: {e}")))?;
        if let (Some((g, ok)), Some(obj)) = (verdict, v.as_object_mut()) {
            obj.insert("certified_gamma".into(), g.into());
            obj.insert("tolerance".into(), tol.into());
            obj.insert("consistent".into(), ok.into());
        }
        sei_io::say!(o, "{}", sei_io::text::json(&v));
    } else {
        sei_io::say!(
            o,
            "band {:.1} to {:.1} rad/s, {} frequencies, amplitude {} A, operating power {} W",
            r.band[0],
            r.band[1],
            r.curve.len(),
            r.amplitude,
            r.p_op
        );
        sei_io::say!(
 o,
            "gamma_max = {:.6} ohm at {:.2} rad/s ({:.1} Hz): an empirical lower bound on the L2 gain",
            r.gamma_max,
            r.peak_rad_s,
            r.peak_rad_s / (2.0 * std::f64::consts::PI)
        );
        sei_io::say!(
 o,
            "half the amplitude: {:.6} ({:.2e} relative); twice the settling: {:.6} ({:.2e} relative)",
            r.gamma_half_amplitude,
            r.amplitude_effect,
            r.gamma_double_settle,
            r.settle_effect
        );
        if let (true, Some(c)) = (verbose, &r.confinement) {
            sei_io::say!(o, "the FMU ran confined:");
            for l in &c.layers {
                sei_io::say!(o, "  {}", safe(l));
            }
            for l in &c.missing {
                sei_io::say!(o, "  MISSING {}", safe(l));
            }
        }
        if let Some((g, ok)) = verdict {
            sei_io::say!(
                o,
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
    Ok(match verdict {
        Some((_, false)) => Exit::Rejected,
        _ => Exit::Success,
    })
}

/// `grid-sim validate`: exit 0 when every check passes, 1 when one fails, 3 when the
/// manifest cannot be run (unreadable, a missing file, no trusted key, no check).
#[allow(clippy::too_many_arguments)]
fn validate(
    o: &mut dyn Write,
    manifest: &Path,
    out: Option<&Path>,
    force: bool,
    json: bool,
    now: Option<&str>,
    part: Option<crate::partition::Partition>,
    key: Option<&[u8]>,
) -> crate::Result<Exit> {
    let now = match now {
        None => time::OffsetDateTime::now_utc(),
        Some(s) => sei_cert::certificate::parse_when("--at", s)
            .map_err(|e| crate::Error::Usage(e.to_string()))?,
    };
    let staged = out
        .map(|d| {
            let inputs = crate::validate::inputs(manifest);
            let inputs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
            StagedDir::new(d, force, "report.json", &|n| n == "junit.xml", &inputs)
                .map_err(crate::Error::Output)
        })
        .transpose()?;
    let mut note = |c: &crate::validate::Check| {
        if !json {
            sei_io::say!(
                o,
                "{} {:<11} {}: {}",
                if c.passed { "PASS" } else { "FAIL" },
                c.kind,
                safe(&c.name),
                safe(&c.detail)
            );
        }
    };
    let mut r = crate::validate::run_partition(
        manifest,
        now,
        &crate::probe::ProbeOptions::default(),
        part,
        &mut note,
    )?;
    r.seal(key);
    publish_report(o, r, staged, json)
}

/// `grid-sim merge` of `sweep --partition` reports: the whole sweep's sweep.json,
/// members.csv and histogram (the worst members are rewritten by `sweep --member`).
fn merge_sweeps(
    o: &mut dyn Write,
    reports: &[PathBuf],
    texts: &[String],
    names: &[String],
    out: Option<&Path>,
    force: bool,
    json: bool,
) -> crate::Result<Exit> {
    let staged = out
        .map(|d| {
            let inputs: Vec<&Path> = reports.iter().map(PathBuf::as_path).collect();
            StagedDir::new(d, force, "sweep.json", &sweep_owned, &inputs)
                .map_err(crate::Error::Output)
        })
        .transpose()?;
    let parsed = texts
        .iter()
        .zip(names)
        .map(|(t, n)| {
            crate::sweep::parse_report(t).map_err(|e| crate::Error::Input(format!("{n}: {e}")))
        })
        .collect::<crate::Result<Vec<_>>>()?;
    let r = crate::sweep::merge(&parsed, names)?;
    if !json && parsed.iter().any(|p| p.time_domain.is_some()) {
        sei_io::say!(
            o,
            "note: the shards' --simulate-worst checks are of each shard's worst member and are not merged; simulate the merged worst with `sweep --member I` and `grid-sim run`"
        );
    }
    publish_sweep(o, r, None, staged, json, false)
}

/// `grid-sim merge`: the shards' reports joined; exit 1 if a check failed.
fn merge(
    o: &mut dyn Write,
    reports: &[PathBuf],
    out: Option<&Path>,
    force: bool,
    json: bool,
    key: Option<&[u8]>,
    manifest: Option<&Path>,
) -> crate::Result<Exit> {
    let staged = out
        .map(|d| {
            let inputs: Vec<&Path> = reports.iter().map(PathBuf::as_path).collect();
            StagedDir::new(d, force, "report.json", &|n| n == "junit.xml", &inputs)
                .map_err(crate::Error::Output)
        })
        .transpose()?;
    let names: Vec<String> = reports.iter().map(|p| safe_path(p)).collect();
    let texts = reports
        .iter()
        .zip(&names)
        .map(|(p, n)| {
            sei_io::output::read_text(p, sei_io::output::MAX_INPUT_BYTES)
                .map_err(|e| crate::Error::Input(format!("{n}: {e}")))
        })
        .collect::<crate::Result<Vec<_>>>()?;
    let is_sweep = |t: &str| {
        sei_io::json::value(t)
            .is_ok_and(|v| v.get("format").and_then(|f| f.as_str()) == Some(crate::sweep::FORMAT))
    };
    if texts.iter().any(|t| is_sweep(t)) {
        return merge_sweeps(o, reports, &texts, &names, out, force, json);
    }
    let parsed = texts
        .iter()
        .zip(&names)
        .map(|(t, n)| {
            crate::partition::parse_report(t).map_err(|e| crate::Error::Input(format!("{n}: {e}")))
        })
        .collect::<crate::Result<Vec<_>>>()?;
    let r = crate::partition::merge(&parsed, &names, key)?;
    if let Some(m) = manifest {
        let now = crate::validate::input_digests(m)?;
        if now != r.inputs {
            let what = now.iter().zip(&r.inputs).find(|(a, b)| a != b).map_or_else(
                || "another set of files".to_string(),
                |(a, _)| format!("{} has another SHA-256", safe(&a.file)),
            );
            return Err(crate::Error::Input(format!(
                "{}: the shards did not judge these files: {what} now",
                safe_path(m)
            )));
        }
    }
    if !json {
        for c in &r.checks {
            sei_io::say!(
                o,
                "{} {:<11} {}: {}",
                if c.passed { "PASS" } else { "FAIL" },
                c.kind,
                safe(&c.name),
                safe(&c.detail)
            );
        }
    }
    publish_report(o, r, staged, json)
}

/// Writes a report into its staged directory (if any) and prints it; exit 1 if a check
/// failed.
fn publish_report(
    o: &mut dyn Write,
    mut r: crate::validate::Report,
    staged: Option<StagedDir>,
    json: bool,
) -> crate::Result<Exit> {
    if let Some(st) = staged {
        r.files = vec!["report.json".into(), "junit.xml".into()];
        let text = sei_io::text::json(&r) + "\n";
        for (name, body) in [
            ("report.json", text),
            ("junit.xml", crate::validate::junit(&r)),
        ] {
            crate::run::write_file(st.path(), name, body.as_bytes())?;
        }
        st.publish().map_err(crate::Error::Output)?;
    }
    if json {
        sei_io::say!(o, "{}", sei_io::text::json(&r));
    } else {
        let failed: Vec<String> = r
            .checks
            .iter()
            .filter(|c| !c.passed)
            .map(|c| format!("{} {}", c.kind, safe(&c.name)))
            .collect();
        sei_io::say!(
            o,
            "{}{}: {} of {} checks passed{}",
            safe(&r.manifest),
            r.partition.as_ref().map_or(String::new(), |p| format!(
                " (shard {p}, {} checks in all)",
                r.total
            )),
            r.checks.len() - failed.len(),
            r.checks.len(),
            if failed.is_empty() {
                String::new()
            } else {
                format!("; failed: {}", failed.join(", "))
            }
        );
    }
    Ok(if r.passed {
        Exit::Success
    } else {
        Exit::Rejected
    })
}

/// `grid-sim generate`: the scenario and its parameter files, published together.
fn generate(
    o: &mut dyn Write,
    spec: &crate::generate::Spec,
    out: &Path,
    force: bool,
    json: bool,
) -> crate::Result<Exit> {
    let sc = crate::generate::scenario(spec)?;
    let text = sei_io::text::json(&sc) + "\n";
    let made = !out.exists();
    std::fs::create_dir_all(out).map_err(|source| {
        crate::Error::Output(sei_io::output::OutputError::Io {
            path: out.to_path_buf(),
            source,
        })
    })?;
    let files = ["scenario.json", "gfm.json", "gfl.json"].map(|f| out.join(f));
    let plan = files
        .iter()
        .fold(Plan::new(force), |p, f| p.output(f, Kind::Public));
    let r = plan.check().and_then(|()| {
        plan.publish(&[
            text.as_bytes(),
            crate::generate::GFM_PARAMS.as_bytes(),
            crate::generate::GFL_PARAMS.as_bytes(),
        ])
    });
    if let Err(e) = r {
        if made {
            let _ = std::fs::remove_dir(out);
        }
        return Err(crate::Error::Output(e));
    }
    let lines = sc["lines"].as_array().map_or(0, |l| l.len());
    if json {
        let v = serde_json::json!({
            "scenario": files[0].display().to_string(),
            "files": files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
            "ibrs": spec.ibrs,
            "buses": spec.ibrs,
            "lines": lines,
            "ties": spec.microgrids - 1,
        });
        sei_io::say!(o, "{}", sei_io::text::json(&v));
    } else {
        sei_io::say!(
            o,
            "{}: {} inverters, {} buses, {} lines, {} ties closing at {} s",
            safe_path(&files[0]),
            spec.ibrs,
            spec.ibrs,
            lines,
            spec.microgrids - 1,
            spec.tie_at
        );
    }
    Ok(Exit::Success)
}

/// Runs a subcommand, writing what it prints to `o`; its exit status when it completes
/// (a run that stopped early, a probe or a validation that found a contradiction).
pub fn execute(cmd: Cmd, o: &mut dyn Write) -> crate::Result<Exit> {
    match cmd {
        Cmd::Run {
            scenario,
            rtol,
            atol,
            run,
        } => run_scenario(o, &scenario, rtol, atol, &run),
        Cmd::Reproduce { name, run } => reproduce(o, &name, &run),
        Cmd::ProbeGain {
            ibr,
            set,
            operating_point,
            inputs,
            outputs,
            band,
            fmu_timeout,
            json,
            cert,
            pubs,
            trust,
            tol,
            amplitude,
            p_op,
            points,
            verbose,
        } => probe_gain(
            o,
            &ibr,
            &set,
            verbose,
            &crate::probe_fmu::FmuPort {
                operating_point,
                inputs,
                outputs,
                timeout: fmu_timeout,
            },
            json,
            cert.as_deref(),
            &pubs,
            trust.as_deref(),
            tol,
            crate::probe::ProbeOptions {
                amplitude,
                p_op,
                points,
                band: match band.as_slice() {
                    [] => None,
                    [lo, hi] => Some((*lo, *hi)),
                    _ => {
                        return Err(crate::Error::Usage(
                            "--band: two values, LOW,HIGH in rad/s".into(),
                        ))
                    }
                },
                ..Default::default()
            },
        ),
        Cmd::Validate {
            manifest,
            out,
            force,
            json,
            at,
            partition,
            hmac_key,
        } => {
            let part = partition
                .as_deref()
                .map(crate::partition::Partition::parse)
                .transpose()?;
            let key = hmac_key
                .as_deref()
                .map(crate::validate::read_hmac_key)
                .transpose()?;
            validate(
                o,
                &manifest,
                out.as_deref(),
                force,
                json,
                at.as_deref(),
                part,
                key.as_deref(),
            )
        }
        Cmd::Merge {
            reports,
            out,
            force,
            json,
            hmac_key,
            manifest,
        } => {
            let key = hmac_key
                .as_deref()
                .map(crate::validate::read_hmac_key)
                .transpose()?;
            merge(
                o,
                &reports,
                out.as_deref(),
                force,
                json,
                key.as_deref(),
                manifest.as_deref(),
            )
        }
        Cmd::Eig {
            scenario,
            at,
            json,
            max_states,
            sparse,
            count,
        } => eig(
            o,
            &scenario,
            at,
            json,
            max_states.unwrap_or(if sparse {
                crate::budget::SPARSE_MAX_STATES
            } else {
                crate::budget::DEFAULT_MAX_STATES
            }),
            sparse.then_some(count),
        ),
        Cmd::AngleDroopCheck { scenario, at, json } => angle_droop_check(o, &scenario, at, json),
        Cmd::Generate {
            spec,
            out,
            force,
            json,
        } => generate(o, &spec, &out, force, json),
        Cmd::Sweep {
            scenario,
            members,
            seed,
            partition,
            member,
            out,
            force,
            json,
            require_stable,
            simulate_worst,
            max_states,
        } => {
            let part = partition
                .as_deref()
                .map(crate::partition::Partition::parse)
                .transpose()?;
            let run = SweepRun {
                members,
                seed,
                part,
                out: out.as_deref(),
                force,
                json,
                require_stable,
                simulate_worst,
                max_states,
            };
            match member {
                Some(i) => sweep_member(o, &scenario, &run, i),
                None => sweep(o, &scenario, &run),
            }
        }
    }
}

/// What `grid-sim sweep` was asked.
struct SweepRun<'a> {
    members: usize,
    seed: u64,
    part: Option<crate::partition::Partition>,
    out: Option<&'a Path>,
    force: bool,
    json: bool,
    require_stable: bool,
    simulate_worst: bool,
    max_states: usize,
}

/// The family of a sweep's base scenario, its size checked.
fn sweep_family(scenario: &Path, max_states: usize) -> crate::Result<crate::sweep::Family> {
    let family = crate::sweep::Family::load(scenario)?;
    crate::budget::Budget {
        max_states,
        ..Default::default()
    }
    .check_states(family.states)
    .map_err(crate::Error::Limit)?;
    Ok(family)
}

/// The file of a `sweep --member` directory that lists what it holds.
const MEMBER_MANIFEST: &str = "member.json";

/// `grid-sim sweep --member I --out DIR`: member I's scenario and its files, in a new
/// directory (or, with --force, a previous `--member` directory).
fn sweep_member(o: &mut dyn Write, scenario: &Path, a: &SweepRun, i: usize) -> crate::Result<Exit> {
    let out = a
        .out
        .ok_or_else(|| crate::Error::Usage("--member: give --out DIR to write it to".into()))?;
    if i >= a.members {
        return Err(crate::Error::Usage(format!(
            "--member: {i} is not below --members {}",
            a.members
        )));
    }
    if a.part.is_some() {
        return Err(crate::Error::Usage(
            "--member: writes one member; drop --partition".into(),
        ));
    }
    let inputs = crate::scenario::inputs(scenario);
    let input_refs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
    let st = StagedDir::new(out, a.force, MEMBER_MANIFEST, &sweep_owned, &input_refs)
        .map_err(crate::Error::Output)?;
    let family = sweep_family(scenario, a.max_states)?;
    let files = family.member_files(a.seed, i)?;
    let listed: Vec<String> = files.iter().map(|f| f.0.clone()).collect();
    let manifest = serde_json::json!({ "member": i, "seed": a.seed, "files": listed });
    for (name, bytes, mode) in &files {
        crate::run::write_file_mode(st.path(), name, bytes, *mode)?;
    }
    crate::run::write_file(
        st.path(),
        MEMBER_MANIFEST,
        (sei_io::text::json(&manifest) + "\n").as_bytes(),
    )?;
    st.publish().map_err(crate::Error::Output)?;
    let main = out.join(&files[0].0);
    if a.json {
        let v = serde_json::json!({
            "scenario": main.display().to_string(),
            "files": files.iter().map(|f| f.0.clone()).collect::<Vec<_>>(),
        });
        sei_io::say!(o, "{}", sei_io::text::json(&v));
    } else {
        sei_io::say!(
            o,
            "{}: member {i} of {} (seed {})",
            safe_path(&main),
            safe_path(scenario),
            a.seed
        );
    }
    Ok(Exit::Success)
}

/// `grid-sim sweep`: exit 0, or 1 with --require-stable when a member is not stable.
fn sweep(o: &mut dyn Write, scenario: &Path, a: &SweepRun) -> crate::Result<Exit> {
    if a.members == 0 {
        return Err(crate::Error::Usage("--members: at least 1".into()));
    }
    let inputs = crate::scenario::inputs(scenario);
    let input_refs: Vec<&Path> = inputs.iter().map(PathBuf::as_path).collect();
    let staged = a
        .out
        .map(|d| {
            StagedDir::new(d, a.force, "sweep.json", &sweep_owned, &input_refs)
                .map_err(crate::Error::Output)
        })
        .transpose()?;
    let family = sweep_family(scenario, a.max_states)?;
    let todo = crate::sweep::owned(a.members, a.part).len();
    let pb = {
        use std::io::IsTerminal;
        std::io::stderr().is_terminal().then(|| {
            let pb = indicatif::ProgressBar::new(todo as u64);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} members  {elapsed} (about {eta} left)",
            ) {
                pb.set_style(style);
            }
            pb
        })
    };
    let tick = || {
        if let Some(p) = &pb {
            p.inc(1);
        }
    };
    let r = crate::sweep::run(
        &family,
        &scenario.display().to_string(),
        a.seed,
        a.members,
        a.part,
        &tick,
    );
    if let Some(p) = &pb {
        p.finish_and_clear();
    }
    let mut r = r?;
    if a.simulate_worst {
        let with = r.summary.with_seis.is_some();
        let judged = r
            .summary
            .with_seis
            .as_ref()
            .unwrap_or(&r.summary.without_seis);
        if let Some(i) = judged.worst_member {
            r.time_domain = Some(family.simulate(a.seed, i, with)?);
        }
    }
    publish_sweep(o, r, Some(&family), staged, a.json, a.require_stable)
}

/// `s` as one POSIX shell word: as it is when it holds only safe characters, else in single
/// quotes (a printed command must paste as the command it says, whatever a path holds).
fn shell_word(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars().all(|c| {
            c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '/' | ',' | '+' | ':' | '=')
        });
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// The files a sweep directory may hold.
fn sweep_owned(n: &str) -> bool {
    matches!(n, "members.csv" | "histogram.svg" | "histogram.png")
        || (n.starts_with("member-") || n.starts_with("input-")) && n.ends_with(".json")
}

/// Writes a sweep's directory (when staged) and prints its summary.
fn publish_sweep(
    o: &mut dyn Write,
    mut r: crate::sweep::Report,
    family: Option<&crate::sweep::Family>,
    staged: Option<StagedDir>,
    json: bool,
    require_stable: bool,
) -> crate::Result<Exit> {
    let mut worst: Vec<usize> = [r.summary.with_seis.as_ref(), Some(&r.summary.without_seis)]
        .into_iter()
        .flatten()
        .filter_map(|t| t.worst_member)
        .collect();
    worst.dedup();
    if let Some(st) = staged {
        let svg = crate::sweep::histogram_svg(&r)?;
        let mut files: Vec<(String, Vec<u8>, u32)> = vec![
            (
                "members.csv".into(),
                crate::sweep::csv(&r).into_bytes(),
                0o644,
            ),
            ("histogram.png".into(), crate::plots::png(&svg)?, 0o644),
            ("histogram.svg".into(), svg.into_bytes(), 0o644),
        ];
        if let Some(f) = family {
            for &i in &worst {
                for (name, bytes, mode) in f.member_files(r.seed, i)? {
                    if !files.iter().any(|(n, _, _)| *n == name) {
                        files.push((name, bytes, mode));
                    }
                }
            }
        }
        r.files = std::iter::once("sweep.json".to_string())
            .chain(files.iter().map(|f| f.0.clone()))
            .collect();
        files.push((
            "sweep.json".into(),
            (sei_io::text::json(&r) + "\n").into_bytes(),
            0o644,
        ));
        for (name, bytes, mode) in &files {
            crate::run::write_file_mode(st.path(), name, bytes, *mode)?;
        }
        st.publish().map_err(crate::Error::Output)?;
    }
    if json {
        sei_io::say!(o, "{}", sei_io::text::json(&r));
    } else {
        sei_io::say!(
            o,
            "{}: {} members (seed {}{}), {} states",
            safe(&r.base),
            r.results.len(),
            r.seed,
            r.partition.as_ref().map_or(String::new(), |p| format!(
                ", shard {p} of {} members",
                r.members
            )),
            r.states
        );
        for (label, t) in [
            ("with SEIs", r.summary.with_seis.as_ref()),
            ("without SEIs", Some(&r.summary.without_seis)),
        ] {
            let Some(t) = t else { continue };
            sei_io::say!(
                o,
                "  {label:<13} {} stable ({:.2} %), {} unstable, {} failed; worst max Re λ {}{}",
                t.stable,
                100.0 * t.stable_fraction,
                t.unstable,
                t.failed,
                t.worst_max_real_eig
                    .map_or("-".into(), |m| format!("{m:+.4}/s")),
                t.worst_member
                    .map_or(String::new(), |i| format!(" (member {i})")),
            );
        }
        if let Some(td) = &r.time_domain {
            sei_io::say!(
                o,
                "  member {} simulated ({} SEIs, d-q): {}; largest envelope growth {}",
                td.member,
                if td.with_seis { "with" } else { "without" },
                if td.stable {
                    "no envelope grows"
                } else {
                    "GROWS or stopped"
                },
                td.max_growth_rate
                    .map_or("not fitted (stages too short)".into(), |g| format!(
                        "{g:+.3}/s"
                    ))
            );
        }
        for i in &worst {
            sei_io::say!(
                o,
                "  member {i} as a scenario file: grid-sim sweep {} --seed {} --members {} --member {i} --out member-{i}",
                safe(&shell_word(&r.base)),
                r.seed,
                r.members
            );
        }
    }
    let judged = r
        .summary
        .with_seis
        .as_ref()
        .unwrap_or(&r.summary.without_seis);
    Ok(if require_stable && judged.stable < judged.evaluated {
        Exit::Rejected
    } else {
        Exit::Success
    })
}

/// `grid-sim angle-droop-check`: exit 0 when the condition holds at every angle-droop IBR,
/// 1 when it fails at one, 3 when the scenario has none.
fn angle_droop_check(
    o: &mut dyn Write,
    scenario: &Path,
    at: f64,
    json: bool,
) -> crate::Result<Exit> {
    let sys = crate::load(scenario)?;
    if !(at.is_finite() && at >= 0.0 && at <= sys.t_end) {
        return Err(crate::Error::Usage(format!(
            "--at: {at} is outside [0, t_end = {}]",
            sys.t_end
        )));
    }
    let checks = crate::intrusive::angle_droop_condition(&sys, at)
        .map_err(|e| e.context(safe_path(scenario)))?;
    if checks.is_empty() {
        return Err(crate::Error::Input(format!(
            "{}: no connected angle-droop IBR (power_control = \"angle\") at t = {at} s",
            safe_path(scenario)
        )));
    }
    if json {
        sei_io::say!(o, "{}", sei_io::text::json(&checks));
    } else {
        for c in &checks {
            match (c.m_delta_max, c.m_delta_tuned) {
                (Some(max), Some(tuned)) => sei_io::say!(
                    o,
                    "{}: m_delta = {:.4e} rad/W against the bound {max:.4e} (2·Σa = {:.4e} W/rad): {} (margin {:+.3}); tuned m_delta = {tuned:.4e}",
                    safe(&c.ibr),
                    c.m_delta,
                    2.0 * c.coupling,
                    if c.holds { "holds" } else { "FAILS" },
                    c.margin,
                ),
                _ => sei_io::say!(
                    o,
                    "{}: m_delta = {:.4e} rad/W, coupled to no other inverter: holds for any gain",
                    safe(&c.ibr),
                    c.m_delta
                ),
            }
        }
    }
    Ok(if checks.iter().all(|c| c.holds) {
        Exit::Success
    } else {
        Exit::Rejected
    })
}
