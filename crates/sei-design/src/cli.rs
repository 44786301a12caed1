//! The command line of `sei-design`: its arguments (clap) and one function per subcommand,
//! each returning what the command prints on stdout. The binary parses, calls [`run`],
//! prints, and maps an error to its exit code.

use crate::design::{default_sigma, Objective, DEFAULT_MARGIN};
use crate::error::{Error, Result};
use crate::fleet::{design_one, read_fleet, Request};
use crate::{constraints, network, plot, trust};
use clap::{Args, Parser, Subcommand};
use sei_io::output::{Kind, Plan};
use sei_io::text::{path as safe_path, safe};
use std::path::{Path, PathBuf};
use time::OffsetDateTime;

#[derive(Parser)]
#[command(
    name = "sei-design",
    version,
    about = "SEI parameters from signed L2-gain certificates",
    after_help = sei_io::exit::HELP
)]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Cmd,
}

/// The trust arguments of the commands that read certificates.
#[derive(clap::Args)]
pub struct Trust {
    /// A directory of trusted *.pub key files.
    #[arg(long)]
    pub trust: Option<PathBuf>,
    /// A trusted public key file (repeatable).
    #[arg(long = "pub")]
    pub pubs: Vec<PathBuf>,
    /// Verify as of this time instead of now (YYYY-MM-DD or RFC 3339).
    #[arg(long)]
    pub at: Option<String>,
}

impl Trust {
    /// Declares the key files and every file of the trust directory `dir` (the command
    /// line's, or a fleet file's) as inputs no output may replace.
    fn inputs(&self, mut plan: Plan, dir: Option<&Path>) -> Plan {
        for p in &self.pubs {
            plan = plan.input(p);
        }
        if let Some(d) = dir {
            plan = plan.input_dir(d);
        }
        plan
    }
}

#[derive(Subcommand)]
pub enum Cmd {
    /// Lemma 2 for given γ, α, β, κ: feasibility, slack of each constraint, σ (exit 1 if infeasible).
    Check(CheckArgs),
    /// Verify certificate(s) and write SEI design file(s).
    Design(DesignArgs),
    /// The σ–effort trade-off for a certificate: a table, optionally an SVG plot.
    Tradeoff(TradeoffArgs),
    /// Theorem 1's network passivity index λ_Rmin/λ_Cmax of an RL network.
    Network(NetworkArgs),
}

/// The arguments of `sei-design check`.
#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct CheckArgs {
    /// The IBR's L2 gain γ (Ω).
    #[arg(allow_hyphen_values = true, long)]
    pub gamma: f64,
    /// SEI shunt gain α (S).
    #[arg(allow_hyphen_values = true, long)]
    pub alpha: f64,
    /// SEI series gain β (Ω).
    #[arg(allow_hyphen_values = true, long)]
    pub beta: f64,
    /// SEI voltage gain κ.
    #[arg(allow_hyphen_values = true, long)]
    pub kappa: f64,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `sei-design design`.
#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct DesignArgs {
    /// Certificate file(s).
    #[arg(long = "cert")]
    pub certs: Vec<PathBuf>,
    /// A fleet file instead of --cert (see docs/sei-design.md).
    #[arg(long, conflicts_with = "certs")]
    pub fleet: Option<PathBuf>,
    #[command(flatten)]
    pub trust: Trust,
    /// Target OFP index σ (S); default: the σ of the least-effort design.
    #[arg(allow_hyphen_values = true, long)]
    pub sigma: Option<f64>,
    #[arg(long, value_enum, default_value_t = Objective::Paper)]
    pub objective: Objective,
    /// Relative margin on both constraints of Lemma 2.
    #[arg(allow_hyphen_values = true, long, default_value_t = DEFAULT_MARGIN)]
    pub margin: f64,
    /// Output design file (one certificate).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Output directory (several certificates): DIR/<certificate stem>.design.json.
    #[arg(long)]
    pub out_dir: Option<PathBuf>,
    /// Replace existing design files (never a secret, never an input).
    #[arg(long)]
    pub force: bool,
    /// Print the designs as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `sei-design tradeoff`.
#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct TradeoffArgs {
    /// The certificate file.
    #[arg(long)]
    pub cert: PathBuf,
    #[command(flatten)]
    pub trust: Trust,
    /// Relative margin on both constraints of Lemma 2.
    #[arg(allow_hyphen_values = true, long, default_value_t = DEFAULT_MARGIN)]
    pub margin: f64,
    /// Points of the table, in [2, 10000].
    #[arg(long, default_value_t = 21)]
    pub points: usize,
    /// Write the plot here.
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Replace an existing --svg file (never a secret, never an input).
    #[arg(long)]
    pub force: bool,
    /// Print the table as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `sei-design network`.
#[derive(Args)]
pub struct NetworkArgs {
    /// The RL network file (specs/networks/).
    #[arg(long)]
    pub network: PathBuf,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

fn now(at: &Option<String>) -> Result<OffsetDateTime> {
    match at {
        Some(s) => sei_cert::certificate::parse_when("--at", s).map_err(|e| Error::Usage {
            flag: "--at".into(),
            detail: match e {
                sei_cert::CertError::Field { detail, .. } => detail,
                other => other.to_string(),
            },
        }),
        None => Ok(OffsetDateTime::now_utc()),
    }
}

/// Refuses a `--sigma` that is not a finite positive number and a `--margin` outside [0, 1).
fn check_targets(sigma: Option<f64>, margin: f64) -> Result<()> {
    if let Some(s) = sigma {
        if !(s.is_finite() && s > 0.0) {
            return Err(Error::Usage {
                flag: "--sigma".into(),
                detail: format!("{s} is not a finite positive OFP index (S)"),
            });
        }
    }
    if !(margin.is_finite() && (0.0..1.0).contains(&margin)) {
        return Err(Error::Usage {
            flag: "--margin".into(),
            detail: format!("{margin} is not a relative margin in [0, 1)"),
        });
    }
    Ok(())
}

/// Verifies, designs and publishes every request, all or nothing.
fn design_files(
    reqs: &[Request],
    fleet: &Option<PathBuf>,
    trust: &Trust,
    trust_dir: Option<&Path>,
    force: bool,
    when: OffsetDateTime,
) -> Result<Vec<crate::design_file::DesignFile>> {
    // The output policy first: no design may replace an input, a secret, another design of
    // this run, or (without --force) any existing file.
    let mut plan = trust.inputs(Plan::new(force), trust_dir);
    for p in fleet.iter() {
        plan = plan.input(p);
    }
    for r in reqs {
        plan = plan.input(&r.cert);
    }
    for r in reqs {
        plan = plan.output(&r.out, Kind::Public);
    }
    plan.check()?;
    let keys = trust::load_keys(&trust.pubs, trust_dir)?;
    // Verify and design everything before writing anything.
    let designs: Vec<_> = reqs
        .iter()
        .map(|r| design_one(r, &keys, when))
        .collect::<Result<_>>()?;
    let texts: Vec<String> = designs.iter().map(pretty).collect();
    let bytes: Vec<&[u8]> = texts.iter().map(|t| t.as_bytes()).collect();
    plan.publish(&bytes)?;
    Ok(designs)
}

fn pretty<T: serde::Serialize>(v: &T) -> String {
    sei_io::text::json(v) + "\n"
}

/// Lemma 2 for given γ, α, β, κ: feasibility, slack of each constraint, σ (exit 1 if infeasible).
pub fn check(a: CheckArgs, o: &mut dyn std::fmt::Write) -> Result<i32> {
    let CheckArgs {
        gamma,
        alpha,
        beta,
        kappa,
        json,
    } = a;
    for (flag, x) in [
        ("--gamma", gamma),
        ("--alpha", alpha),
        ("--beta", beta),
        ("--kappa", kappa),
    ] {
        if !x.is_finite() {
            return Err(Error::Usage {
                flag: flag.into(),
                detail: format!("{x} is not a finite number"),
            });
        }
    }
    let c = constraints::check(gamma, alpha, beta, kappa);
    if json {
        let _ = o.write_str(&pretty(&c));
    } else {
        sei_io::say!(o, "feasible: {}", c.feasible);
        if let Some(s) = c.sigma {
            sei_io::say!(
                o,
                "sigma = 0.5 (1/beta + alpha/kappa) = {s:.6} S{}",
                if c.feasible {
                    ""
                } else {
                    " (not guaranteed: infeasible)"
                }
            );
        }
        for k in &c.constraints {
            sei_io::say!(
                o,
                "  {:<22} slack {:+.6e} (relative {:+.3e})  {}",
                k.name,
                k.slack,
                k.rel_slack,
                if k.holds { "holds" } else { "FAILS" }
            );
        }
        if !c.failing.is_empty() {
            sei_io::say!(o, "violated: {}", c.failing.join(", "));
        }
    }
    Ok(if c.feasible { 0 } else { 1 })
}

/// Verify certificate(s) and write SEI design file(s).
pub fn design(a: DesignArgs, o: &mut dyn std::fmt::Write) -> Result<i32> {
    let DesignArgs {
        certs,
        fleet,
        trust,
        sigma,
        objective,
        margin,
        out,
        out_dir,
        force,
        json,
    } = a;
    check_targets(sigma, margin)?;
    let when = now(&trust.at)?;
    let (reqs, trust_dir) = if let Some(f) = &fleet {
        if out.is_some() || out_dir.is_some() {
            return Err(Error::Usage {
                flag: "--fleet".into(),
                detail: "the fleet file names the outputs; drop --out/--out-dir".into(),
            });
        }
        let (fl, reqs) = read_fleet(f)?;
        let base = f.parent().unwrap_or(Path::new("."));
        (reqs, trust.trust.clone().or(fl.trust.map(|t| base.join(t))))
    } else {
        if certs.is_empty() {
            return Err(Error::Usage {
                flag: "--cert".into(),
                detail: "give at least one certificate, or --fleet".into(),
            });
        }
        let outs: Vec<PathBuf> = match (&out, &out_dir, certs.len()) {
            (Some(o), None, 1) => vec![o.clone()],
            (None, Some(d), _) => certs
                .iter()
                .map(|c| {
                    let stem = c
                        .file_stem()
                        .map(|s| s.to_string_lossy().trim_end_matches(".cert").to_string())
                        .unwrap_or_default();
                    d.join(format!("{stem}.design.json"))
                })
                .collect(),
            (Some(_), None, _) => {
                return Err(Error::Usage {
                    flag: "--out".into(),
                    detail: "several certificates need --out-dir".into(),
                })
            }
            _ => {
                return Err(Error::Usage {
                    flag: "--out".into(),
                    detail: "give --out FILE (one certificate) or --out-dir DIR".into(),
                })
            }
        };
        let reqs = certs
            .iter()
            .zip(outs)
            .map(|(c, o)| Request {
                cert: c.clone(),
                sigma,
                objective,
                margin,
                out: o,
            })
            .collect();
        (reqs, trust.trust.clone())
    };
    // An --out-dir that does not exist yet is made for the check and removed again
    // if anything fails: a refused command leaves nothing behind.
    let made_dir = match &out_dir {
        Some(d) if !d.exists() => {
            std::fs::create_dir_all(d).map_err(|source| {
                Error::Output(sei_io::output::OutputError::Io {
                    path: d.clone(),
                    source,
                })
            })?;
            Some(d.clone())
        }
        _ => None,
    };
    let r = design_files(&reqs, &fleet, &trust, trust_dir.as_deref(), force, when);
    if r.is_err() {
        if let Some(d) = &made_dir {
            let _ = std::fs::remove_dir(d);
        }
    }
    let designs = r?;
    for (r, d) in reqs.iter().zip(&designs) {
        if json {
            let _ = o.write_str(&pretty(d));
        } else {
            sei_io::say!(
 o,
                "{}: {} ({}): gamma = {} ohm -> alpha = {:.6e}, beta = {:.6}, kappa = {:.6}, sigma = {:.6} S, effort = {:.4} [{}]",
                safe_path(&r.out),
                safe(&d.certificate.product),
                safe(&d.certificate.issuer),
                d.certificate.gamma,
                d.alpha,
                d.beta,
                d.kappa,
                d.sigma,
                d.effort,
                d.objective.as_str()
            );
        }
    }
    Ok(0)
}

/// The σ–effort trade-off for a certificate: a table, optionally an SVG plot.
pub fn tradeoff(a: TradeoffArgs, o: &mut dyn std::fmt::Write) -> Result<i32> {
    let TradeoffArgs {
        cert,
        trust,
        margin,
        points,
        svg,
        force,
        json,
    } = a;
    check_targets(None, margin)?;
    if !(2..=crate::design::MAX_TRADEOFF_POINTS).contains(&points) {
        return Err(Error::Usage {
            flag: "--points".into(),
            detail: format!(
                "{points} is not in [2, {}]",
                crate::design::MAX_TRADEOFF_POINTS
            ),
        });
    }
    let mut plan = trust.inputs(Plan::new(force).input(&cert), trust.trust.as_deref());
    if let Some(p) = &svg {
        plan = plan.output(p, Kind::Public);
    }
    plan.check()?;
    let keys = trust::load_keys(&trust.pubs, trust.trust.as_deref())?;
    let t = trust::verify_certificate(&cert, &keys, now(&trust.at)?)?;
    let derr = |e: crate::design::DesignError| Error::Design {
        path: cert.clone(),
        detail: e.to_string(),
    };
    let rows = crate::design::tradeoff(t.gamma, margin, points).map_err(derr)?;
    let s0 = default_sigma(t.gamma, margin).map_err(derr)?;
    let best = crate::design::design(t.gamma, s0, Objective::MinEffort, margin).map_err(derr)?;
    if let Some(p) = &svg {
        let text = plot::tradeoff_svg(&rows, t.gamma, Some((s0, best.effort))).map_err(|e| {
            Error::Design {
                path: p.clone(),
                detail: format!("plot: {e}"),
            }
        })?;
        plan.publish(&[text.as_bytes()])?;
    }
    if json {
        let _ = o.write_str(&pretty(&rows));
    } else {
        sei_io::say!(
            o,
            "gamma = {} ohm ({}); least-effort sigma = {s0:.6} S (effort {:.4})",
            t.provenance.gamma,
            safe(&t.provenance.product),
            best.effort
        );
        sei_io::say!(
            o,
            "{:>12} | {:>10} {:>10} {:>10} {:>8} | {:>10} {:>10} {:>10} {:>8}",
            "sigma (S)",
            "alpha",
            "beta",
            "kappa",
            "effort",
            "alpha",
            "beta",
            "kappa",
            "effort"
        );
        sei_io::say!(
            o,
            "{:>12} | {:^42} | {:^42}",
            "",
            "min-effort",
            "paper rule"
        );
        for r in &rows {
            let (m, p) = (&r.min_effort, &r.paper);
            sei_io::say!(
 o,
                "{:>12.6} | {:>10.3e} {:>10.5} {:>10.5} {:>8.4} | {:>10.3e} {:>10.5} {:>10.5} {:>8.4}",
                r.sigma, m.alpha, m.beta, m.kappa, m.effort, p.alpha, p.beta, p.kappa, p.effort
            );
        }
    }
    Ok(0)
}

/// Theorem 1's network passivity index λ_Rmin/λ_Cmax of an RL network.
pub fn network(a: NetworkArgs, o: &mut dyn std::fmt::Write) -> Result<i32> {
    let NetworkArgs {
        network: path,
        json,
    } = a;
    let text =
        sei_io::output::read_text(&path, sei_io::output::MAX_INPUT_BYTES).map_err(|detail| {
            Error::Input {
                path: path.clone(),
                detail: detail.to_string(),
            }
        })?;
    let net = network::parse(&text).map_err(|d| Error::Input {
        path: path.clone(),
        detail: d.to_string(),
    })?;
    let idx = network::passivity_index(&net).map_err(|d| Error::Input {
        path: path.clone(),
        detail: d.to_string(),
    })?;
    if json {
        let _ = o.write_str(&pretty(&idx));
    } else {
        sei_io::say!(
 o,
            "network passivity index = lambda_Rmin / lambda_Cmax = {:.6} / {:.6} = {:.6} S ({} nodes, {} branches; smallest r on {})",
            idx.lambda_r_min, idx.lambda_c_max, idx.passivity_index, idx.nodes, idx.branches, safe(&idx.limiting_branch)
        );
    }
    Ok(0)
}

/// Runs a subcommand, writing what it prints to `o` (also when it fails).
pub fn run(cmd: Cmd, o: &mut dyn std::fmt::Write) -> Result<i32> {
    match cmd {
        Cmd::Check(a) => check(a, o),
        Cmd::Design(a) => design(a, o),
        Cmd::Tradeoff(a) => tradeoff(a, o),
        Cmd::Network(a) => network(a, o),
    }
}
