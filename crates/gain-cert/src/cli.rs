//! The command line of `gain-cert`: its arguments (clap) and one function per subcommand,
//! each writing what the command prints to a sink ([`sei_io::Stdout`] from the
//! binary, a `String` in tests). The binary parses, calls [`run`],
//! prints, and maps an error to its exit code.

use crate::error::{Error, Result};
use crate::{check, gain, io, issue};
use clap::{Args, Parser, Subcommand};
use sei_io::output::{Kind, Plan};
use sei_io::text::{path as safe_path, safe};
use sei_numerics::model_file::{model_to_value, DEFAULT_MAX_STATES};
use std::path::PathBuf;
use time::OffsetDateTime;

#[derive(Parser)]
#[command(
    name = "gain-cert",
    version,
    about = "Certified L2 gain of an IBR model and signed gain certificates",
    after_help = sei_io::exit::HELP
)]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Cmd,
}

#[derive(Subcommand)]
pub enum Cmd {
    /// Generate an Ed25519 key pair: DIR/NAME.key (secret, mode 0600) and DIR/NAME.pub.
    Keygen(KeygenArgs),
    /// Build the small-signal model Δi_odq → Δv_odq of an IBR (parameter file or FMU).
    Model(ModelArgs),
    /// Export an IBR parameter file as an FMI 2.0 FMU (model exchange and co-simulation), its
    /// parameters inside the binary.
    ExportFmu(ExportFmuArgs),
    /// Compute the certified γ bracket of a model file (private analysis).
    Gain(GainArgs),
    /// Compute γ and write a signed certificate (and its secret opening).
    Certify(CertifyArgs),
    /// Verify a certificate against a public key (exit 0) or say why it is refused (exit 1).
    Verify(VerifyArgs),
    /// Print a certificate's payload as JSON (does not verify it).
    Inspect(InspectArgs),
    /// Confirm an SEI design file on the private model: actual OFP index >= claimed sigma (exit 1 if not).
    CheckSei(CheckSeiArgs),
    /// The embedded paper case: the seed's benchmark inverters, their γ next to the paper's.
    Paper(PaperArgs),
    /// Check that a commitment opening and a model match a certificate (for auditors).
    Audit(AuditArgs),
}

/// The arguments of `gain-cert keygen`.
#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct KeygenArgs {
    /// Directory for NAME.key and NAME.pub (created if missing; neither file may exist).
    #[arg(long)]
    pub out: PathBuf,
    /// Manufacturer (issuer) name; letters, digits, '.', '_' and '-'.
    #[arg(long)]
    pub name: String,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `gain-cert model`.
#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct ModelArgs {
    /// The inverter's parameter file (specs/formats/ibr.md).
    #[arg(long, required_unless_present = "fmu", conflicts_with = "fmu")]
    pub ibr: Option<PathBuf>,
    /// The inverter as an FMU with the d-q port, model exchange (specs/formats/fmu-port.md).
    #[arg(long)]
    pub fmu: Option<PathBuf>,
    /// Set an FMU variable before initialisation: name=value, or name="v1 v2 …" for an array
    /// (row-major); repeatable.
    #[arg(long = "set", requires = "fmu", value_name = "NAME=VALUE")]
    pub set: Vec<String>,
    /// A port input's value at the operating point, name=value (repeatable; default: the
    /// input's start value).
    #[arg(long = "operating-point", requires = "fmu", value_name = "NAME=VALUE")]
    pub operating_point: Vec<String>,
    /// The port's input signals, comma-separated (default: i_od,i_oq; array elements as u[1]).
    #[arg(long, requires = "fmu", value_delimiter = ',')]
    pub inputs: Vec<String>,
    /// The port's output signals, comma-separated (default: v_od,v_oq).
    #[arg(long, requires = "fmu", value_delimiter = ',')]
    pub outputs: Vec<String>,
    /// Longest time one FMU call may take, seconds (the FMU is killed past it).
    #[arg(
        allow_hyphen_values = true,
        long,
        default_value_t = 30.0,
        requires = "fmu"
    )]
    pub fmu_timeout: f64,
    /// With --fmu: every call must have returned within this many seconds of the first,
    /// counted across calls (default 3600).
    #[arg(
        allow_hyphen_values = true,
        long,
        requires = "fmu",
        value_name = "SECONDS"
    )]
    pub fmu_deadline: Option<f64>,
    /// With --fmu: run its native code even where a layer of its confinement cannot be
    /// set up (docs/fmi.md, "Confinement").
    #[arg(long, requires = "fmu")]
    pub allow_unconfined_fmu: bool,
    /// With --fmu: the most continuous states it may have, checked before its model is
    /// built (the gain's work grows as their cube).
    #[arg(long, requires = "fmu", default_value_t = DEFAULT_MAX_STATES)]
    pub max_states: usize,
    /// The model file to write (secret, mode 0600; it may not exist).
    #[arg(long)]
    pub out: PathBuf,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `gain-cert export-fmu`.
#[derive(Args)]
pub struct ExportFmuArgs {
    /// The inverter's parameter file (specs/formats/ibr.md).
    #[arg(long)]
    pub ibr: PathBuf,
    /// The FMU to write (it may not exist).
    #[arg(long)]
    pub out: PathBuf,
    /// The template library libsei_ibr_fmu.so (default: beside this program).
    #[arg(long)]
    pub library: Option<PathBuf>,
    /// The FMU's modelName (default: the parameter file's name, which may say more than the
    /// manufacturer wants to ship).
    #[arg(long)]
    pub name: Option<String>,
    /// The port (specs/formats/fmu-port.md): `dq` (i_odq in, v_odq and omega out; model
    /// exchange and co-simulation) or `abc` (i_abc in, v_abc and omega out; co-simulation).
    #[arg(long, value_enum, default_value_t = PortArg::Dq)]
    pub port: PortArg,
    /// Who the FMU is for: `operator` (co-simulation only; no state, derivative or
    /// directional derivative is exposed: what to ship) or `certification` (model exchange
    /// with named states and exact directional derivatives, for `gain-cert model --fmu`:
    /// reveals the model; d-q port only).
    #[arg(long = "for", value_enum, default_value_t = AudienceArg::Operator)]
    pub audience: AudienceArg,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// `--port` of `export-fmu`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PortArg {
    Dq,
    Abc,
}

/// `--for` of `export-fmu`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum AudienceArg {
    Operator,
    Certification,
}

/// The arguments of `gain-cert gain`.
#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct GainArgs {
    /// The private model file (specs/formats/model.md).
    #[arg(long)]
    pub model: PathBuf,
    /// Print JSON (an object, or an array for an array of models).
    #[arg(long)]
    pub json: bool,
    /// Relative width of the γ bracket, in [1e-12, 1e-2].
    #[arg(allow_hyphen_values = true, long, default_value_t = 1e-9)]
    pub tol: f64,
    /// Largest model accepted (states); the work grows as the cube of the states.
    #[arg(long, default_value_t = DEFAULT_MAX_STATES)]
    pub max_states: usize,
}

/// The arguments of `gain-cert certify`.
#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct CertifyArgs {
    /// The private model file.
    #[arg(long)]
    pub model: PathBuf,
    /// Secret key file from `keygen`.
    #[arg(long)]
    pub key: PathBuf,
    /// Product label (printable text, at most 200 characters).
    #[arg(long)]
    pub product: String,
    /// Expiry: YYYY-MM-DD (00:00:00 UTC of that day) or an RFC 3339 time.
    #[arg(long)]
    pub expires: Option<String>,
    /// Issue time (default: now). For reproducible certificates.
    #[arg(long)]
    pub issued_at: Option<String>,
    /// The certificate file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Where to write the commitment opening (secret; default: OUT with extension
    /// .opening.json). It may not exist: an opening is never replaced.
    #[arg(long)]
    pub opening: Option<PathBuf>,
    /// Relative width of the γ bracket, in [1e-12, 1e-2].
    #[arg(allow_hyphen_values = true, long, default_value_t = 1e-9)]
    pub tol: f64,
    /// Largest model accepted (states).
    #[arg(long, default_value_t = DEFAULT_MAX_STATES)]
    pub max_states: usize,
    /// Replace an existing certificate at --out (never a secret, never an input).
    #[arg(long)]
    pub force: bool,
    /// Use a --key file that group or others may read (refused otherwise: a secret key
    /// is mode 0600).
    #[arg(long)]
    pub allow_lax_key: bool,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `gain-cert verify`.
#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct VerifyArgs {
    /// The certificate file.
    #[arg(long)]
    pub cert: PathBuf,
    /// Trusted public key file(s).
    #[arg(long = "pub", required_unless_present = "trust")]
    pub pubs: Vec<PathBuf>,
    /// A directory of trusted *.pub files.
    #[arg(long)]
    pub trust: Option<PathBuf>,
    /// Verify as of this time instead of now (YYYY-MM-DD or RFC 3339).
    #[arg(long)]
    pub at: Option<String>,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `gain-cert inspect`.
#[derive(Args)]
pub struct InspectArgs {
    /// The certificate file.
    #[arg(long)]
    pub cert: PathBuf,
}

/// The arguments of `gain-cert check-sei`.
#[derive(Args)]
pub struct CheckSeiArgs {
    /// The private model file.
    #[arg(long)]
    pub model: PathBuf,
    /// The operator's design file (`sei-design design --out`).
    #[arg(long)]
    pub design: PathBuf,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `gain-cert paper`.
#[derive(Args)]
pub struct PaperArgs {
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `gain-cert audit`.
#[derive(Args)]
pub struct AuditArgs {
    /// The certificate file.
    #[arg(long)]
    pub cert: PathBuf,
    /// The commitment opening that `certify` wrote.
    #[arg(long)]
    pub opening: PathBuf,
    /// The private model file.
    #[arg(long)]
    pub model: PathBuf,
    /// The issuer's public key file.
    #[arg(long = "pub")]
    pub pubkey: PathBuf,
    /// The FMU the model was linearised from: check that it is the one the commitment
    /// binds (its SHA-256 against the model's `fmu.sha256`).
    #[arg(long)]
    pub fmu: Option<PathBuf>,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

fn parse_when(flag: &str, s: &str) -> Result<OffsetDateTime> {
    sei_cert::certificate::parse_when(flag, s).map_err(|e| match e {
        sei_cert::CertError::Field { field, detail } => Error::Usage {
            flag: field,
            detail,
        },
        other => Error::Usage {
            flag: flag.into(),
            detail: other.to_string(),
        },
    })
}

/// On a terminal, says how long the γ of large models will take.
fn announce(models: &[sei_numerics::model_file::NamedModel]) {
    let n: usize = models.iter().map(|m| m.sys.nstates()).max().unwrap_or(0);
    if n >= 300 && std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        let secs: f64 = models
            .iter()
            .map(|m| io::seconds_for(m.sys.nstates()))
            .sum();
        eprintln!(
            "computing gamma of {} model(s), up to {n} states: about {secs:.0} s",
            models.len()
        );
    }
}

/// Appends a JSON value.
fn push_json(o: &mut dyn std::fmt::Write, v: &serde_json::Value) {
    sei_io::say!(o, "{}", sei_io::text::json(v));
}

/// Appends one JSON object for a single model, an array for a product line.
fn push_one_or_many<T: serde::Serialize>(o: &mut dyn std::fmt::Write, items: &[T]) {
    let v = match items {
        [one] => serde_json::json!(one),
        many => serde_json::json!(many),
    };
    sei_io::say!(o, "{}", sei_io::text::json(&v));
}

/// Generate an Ed25519 key pair: DIR/NAME.key (secret, mode 0600) and DIR/NAME.pub.
pub fn keygen(a: KeygenArgs, o: &mut dyn std::fmt::Write) -> Result<()> {
    let KeygenArgs { out, name, json } = a;
    if !sei_cert::keys::valid_name(&name) {
        return Err(Error::Usage {
            flag: "--name".into(),
            detail: "use letters, digits, '.', '_', '-' (at most 64, not starting with '.')".into(),
        });
    }
    let made = !out.exists();
    std::fs::create_dir_all(&out).map_err(|source| {
        Error::Output(sei_io::output::OutputError::Io {
            path: out.clone(),
            source,
        })
    })?;
    let (kp, pp) = (
        out.join(format!("{name}.key")),
        out.join(format!("{name}.pub")),
    );
    let plan = Plan::new(false)
        .output(&kp, Kind::Secret)
        .output(&pp, Kind::Public);
    if let Err(e) = plan.check() {
        if made {
            let _ = std::fs::remove_dir(&out);
        }
        return Err(e.into());
    }
    let key = sei_cert::SecretKey::generate(&name).map_err(|e| Error::Usage {
        flag: "keygen".into(),
        detail: e.to_string(),
    })?;
    plan.publish(&[
        key.to_file_text().as_bytes(),
        key.public().to_file_text().as_bytes(),
    ])?;
    if json {
        push_json(
            o,
            &serde_json::json!({
                "secret_key": kp.display().to_string(),
                "public_key": pp.display().to_string(),
                "key_id": key.key_id(),
            }),
        );
    } else {
        sei_io::say!(
            o,
            "secret key: {} (mode 0600, keep it private)",
            safe_path(&kp)
        );
        sei_io::say!(o, "public key: {}", safe_path(&pp));
        sei_io::say!(o, "key id:     {}", key.key_id());
    }
    Ok(())
}

/// Build the small-signal model Δi_odq → Δv_odq of an IBR, from its parameter file or by
/// linearising its FMU.
pub fn model(a: ModelArgs, o: &mut dyn std::fmt::Write) -> Result<()> {
    let fmu_only = [
        ("--set", a.set.is_empty()),
        ("--operating-point", a.operating_point.is_empty()),
        ("--inputs", a.inputs.is_empty()),
        ("--outputs", a.outputs.is_empty()),
    ];
    if let (Some(_), Some((flag, _))) = (&a.ibr, fmu_only.iter().find(|(_, empty)| !empty)) {
        return Err(Error::Usage {
            flag: (*flag).into(),
            detail: "applies to --fmu only".into(),
        });
    }
    let (input, v) = match (&a.ibr, &a.fmu) {
        (Some(ibr), _) => (ibr.clone(), None),
        (None, Some(fmu)) => (fmu.clone(), Some(())),
        (None, None) => {
            return Err(Error::Usage {
                flag: "--ibr".into(),
                detail: "give --ibr or --fmu".into(),
            })
        }
    };
    let plan = Plan::new(false).input(&input).output(&a.out, Kind::Secret);
    plan.check()?;
    let (value, nstates) = match v {
        None => model_of_params(&input)?,
        Some(()) => model_of_fmu(&input, &a)?,
    };
    plan.publish(&[(sei_io::text::json(&value) + "\n").as_bytes()])?;
    if a.json {
        push_json(
            o,
            &serde_json::json!({
                "model": a.out.display().to_string(),
                "states": nstates,
            }),
        );
    } else {
        sei_io::say!(
            o,
            "wrote {} ({} states, secret: it is the manufacturer's model)",
            safe_path(&a.out),
            nstates
        );
    }
    Ok(())
}

fn model_of_params(ibr: &std::path::Path) -> Result<(serde_json::Value, usize)> {
    let p = io::read_ibr(ibr)?;
    let sys = sei_ibr::linear_model(&p).map_err(|e| Error::Input {
        path: ibr.to_path_buf(),
        detail: e.to_string(),
    })?;
    let mut v = model_to_value(p.name(), &sys);
    if let Some(obj) = v.as_object_mut() {
        obj.insert("states".into(), serde_json::json!(sei_ibr::state_names(&p)));
        obj.insert("inputs".into(), serde_json::json!(["i_od", "i_oq"]));
        obj.insert("outputs".into(), serde_json::json!(["v_od", "v_oq"]));
    }
    Ok((v, sys.nstates()))
}

fn model_of_fmu(fmu: &std::path::Path, a: &ModelArgs) -> Result<(serde_json::Value, usize)> {
    use sei_fmi::port::{linear_port, parse_assignment, PortRequest};
    let usage = |flag: &str, detail: String| Error::Usage {
        flag: flag.into(),
        detail,
    };
    if !(a.fmu_timeout > 0.0 && a.fmu_timeout <= 86_400.0) {
        return Err(usage(
            "--fmu-timeout",
            "must be in (0, 86400] seconds".into(),
        ));
    }
    let set = a
        .set
        .iter()
        .map(|s| parse_assignment(s).map_err(|e| usage("--set", e.to_string())))
        .collect::<Result<Vec<_>>>()?;
    let operating_point = a
        .operating_point
        .iter()
        .map(|s| match parse_assignment(s) {
            Ok((n, v)) if v.len() == 1 => Ok((n, v[0])),
            Ok((n, _)) => Err(usage("--operating-point", format!("{n}: one value"))),
            Err(e) => Err(usage("--operating-point", e.to_string())),
        })
        .collect::<Result<Vec<_>>>()?;
    let req = PortRequest {
        set: set.clone(),
        operating_point,
        inputs: a.inputs.clone(),
        outputs: a.outputs.clone(),
    };
    let policy = sei_fmi::host::Policy::from_flags(a.fmu_deadline, a.allow_unconfined_fmu)
        .map_err(|e| usage("--fmu-deadline", e.to_string()))?;
    let options = sei_fmi::Options {
        timeout: std::time::Duration::from_secs_f64(a.fmu_timeout),
        deadline: policy.deadline,
        allow_unconfined: policy.allow_unconfined,
        max_states: a.max_states,
        ..sei_fmi::Options::default()
    };
    let pm = linear_port(fmu, &req, &sei_fmi::Worker::this_program()?, options)?;
    let l = &pm.lin;
    let to_mat = |rows: &[Vec<f64>], ncols: usize| {
        sei_numerics::ss::mat_from_rows("fmu", rows, ncols).map_err(|e| Error::Model {
            path: fmu.to_path_buf(),
            detail: e.to_string(),
        })
    };
    let nx = l.a.len();
    let sys = sei_numerics::ss::StateSpace::new(
        to_mat(&l.a, nx)?,
        to_mat(&l.b, l.u0.len())?,
        to_mat(&l.c, nx)?,
        to_mat(&l.d, l.u0.len())?,
    )
    .map_err(|e| Error::Model {
        path: fmu.to_path_buf(),
        detail: format!("the linearised port: {e}"),
    })?;
    let names_of = |ix: &[usize]| -> Vec<String> {
        ix.iter()
            .map(|&i| {
                pm.all_states
                    .get(i)
                    .cloned()
                    .unwrap_or_else(|| format!("x{}", i + 1))
            })
            .collect()
    };
    let mut v = model_to_value(Some(&pm.model_name), &sys);
    if let Some(obj) = v.as_object_mut() {
        obj.insert("states".into(), serde_json::json!(pm.states));
        obj.insert("inputs".into(), serde_json::json!(pm.inputs));
        obj.insert("outputs".into(), serde_json::json!(pm.outputs));
        let set: serde_json::Map<String, serde_json::Value> = set
            .into_iter()
            .map(|(n, v)| (n, serde_json::json!(v)))
            .collect();
        obj.insert(
            "fmu".into(),
            serde_json::json!({
                "file": fmu.file_name().map(|f| f.to_string_lossy().into_owned()),
                "sha256": pm.fmu_sha256,
                "fmi_version": pm.fmi_version,
                "set": set,
                "operating_point": {"x0": l.x0, "u0": l.u0, "y0": l.y0, "residual": l.residual},
                "removed_states": {
                    "held": names_of(&l.held),
                    "free_integrators": names_of(&l.free_integrators),
                },
                "linearisation": l.method,
            }),
        );
    }
    Ok((v, nx))
}

/// Export an inverter parameter file as an FMU.
pub fn export_fmu(a: ExportFmuArgs, o: &mut dyn std::fmt::Write) -> Result<()> {
    let library = crate::export::locate_library(a.library.as_deref())?;
    let plan = Plan::new(false)
        .input(&a.ibr)
        .input(&library)
        .output(&a.out, Kind::Public);
    plan.check()?;
    let text = io::read_text(&a.ibr)?;
    let port = match a.port {
        PortArg::Dq => sei_ibr::fmu::Port::Dq,
        PortArg::Abc => sei_ibr::fmu::Port::Abc,
    };
    let audience = match a.audience {
        AudienceArg::Operator => sei_ibr::fmu::Audience::Operator,
        AudienceArg::Certification => sei_ibr::fmu::Audience::Certification,
    };
    let bytes = crate::export::export(&a.ibr, &text, &library, a.name.as_deref(), port, audience)?;
    plan.publish(&[&bytes])?;
    let what = match (port, audience) {
        (sei_ibr::fmu::Port::Dq, sei_ibr::fmu::Audience::Certification) => {
            "d-q port, model exchange and co-simulation, for certification: it reveals the model"
        }
        (sei_ibr::fmu::Port::Dq, _) => "d-q port, co-simulation only, for an operator",
        (sei_ibr::fmu::Port::Abc, _) => "three-phase port, co-simulation only, for an operator",
    };
    if a.json {
        push_json(
            o,
            &serde_json::json!({"fmu": a.out.display().to_string(), "bytes": bytes.len(), "for": audience.name()}),
        );
    } else {
        sei_io::say!(
            o,
            "wrote {} (FMI 2.0, {what}; the parameters are inside its binary)",
            safe_path(&a.out)
        );
    }
    Ok(())
}

/// Compute the certified γ bracket of a model file (private analysis).
pub fn gain(a: GainArgs, o: &mut dyn std::fmt::Write) -> Result<()> {
    let GainArgs {
        model,
        json,
        tol,
        max_states,
    } = a;
    gain::check_tol(tol)?;
    let models = io::read_models(&model, max_states)?;
    announce(&models);
    let reports: Vec<_> = gain::analyse_all(&model, &models, tol)?
        .into_iter()
        .map(|(_, r)| r)
        .collect();
    if json {
        push_one_or_many(o, &reports);
    } else {
        for r in &reports {
            let _ = o.write_str(&gain::render(r));
        }
    }
    Ok(())
}

/// Compute γ and write a signed certificate (and its secret opening).
pub fn certify(a: CertifyArgs, o: &mut dyn std::fmt::Write) -> Result<()> {
    let CertifyArgs {
        model,
        key,
        product,
        expires,
        issued_at,
        out,
        opening,
        tol,
        max_states,
        force,
        allow_lax_key,
        json,
    } = a;
    gain::check_tol(tol)?;
    let opening = opening.unwrap_or_else(|| out.with_extension("opening.json"));
    // Every rule of the output policy is checked before any work is done.
    let plan = Plan::new(force)
        .input(&model)
        .input(&key)
        .output(&out, Kind::Public)
        .output(&opening, Kind::Secret);
    plan.check()?;
    let models = io::read_models(&model, max_states)?;
    announce(&models);
    let sk = io::read_secret_key(&key)?;
    io::check_key_mode(&key, allow_lax_key)?;
    let issued_at = match issued_at {
        Some(s) => parse_when("--issued-at", &s)?,
        None => OffsetDateTime::now_utc(),
    };
    let expires_at = expires.map(|s| parse_when("--expires", &s)).transpose()?;
    let options = issue::CertifyOptions {
        product: &product,
        issued_at,
        expires_at,
        rel_tol: tol,
        salt: None,
    };
    let issued = issue::certify(&model, &models, &sk, &options)?;
    // The certificate and its opening are published together or not at all.
    plan.publish(&[issued.certificate.as_bytes(), issued.opening.as_bytes()])?;
    if json {
        push_json(
            o,
            &serde_json::json!({
                "certificate": out.display().to_string(),
                "opening": opening.display().to_string(),
                "gamma": issued.payload.gamma,
            }),
        );
        return Ok(());
    }
    sei_io::say!(
        o,
        "certificate: {} (gamma = {} ohm)",
        safe_path(&out),
        issued.payload.gamma
    );
    sei_io::say!(
        o,
        "opening:     {} (secret: keep it to open the model commitment to an auditor)",
        safe_path(&opening)
    );
    Ok(())
}

/// Verify a certificate against a public key (exit 0) or say why it is refused (exit 1).
pub fn verify(a: VerifyArgs, o: &mut dyn std::fmt::Write) -> Result<()> {
    let VerifyArgs {
        cert,
        pubs,
        trust,
        at,
        json,
    } = a;
    let keys = io::trust_set(&pubs, trust.as_deref())?;
    let now = match at {
        Some(s) => parse_when("--at", &s)?,
        None => OffsetDateTime::now_utc(),
    };
    let v = check::verify_file(&cert, &keys, now)?;
    if json {
        let p = &v.payload;
        let j = serde_json::json!({
            "valid": true,
            "file": cert.display().to_string(),
            "product": p.product,
            "issuer": p.issuer,
            "gamma": p.gamma,
            "gamma_unit": p.gamma_unit,
            "key_id": v.signer.key_id,
            "issued_at": p.issued_at,
            "expires_at": p.expires_at,
        });
        sei_io::say!(o, "{}", sei_io::text::json(&j));
    } else {
        sei_io::say!(
            o,
            "valid: {} — product \"{}\", issuer \"{}\", gamma = {} ohm, key id {}",
            safe_path(&cert),
            safe(&v.payload.product),
            safe(&v.payload.issuer),
            v.payload.gamma,
            v.signer.key_id
        );
    }
    Ok(())
}

/// Confirm an SEI design file on the private model: actual OFP index >= claimed sigma (exit 1 if not).
pub fn check_sei(a: CheckSeiArgs, o: &mut dyn std::fmt::Write) -> Result<()> {
    let CheckSeiArgs {
        model,
        design,
        json,
    } = a;
    let models = io::read_models(&model, DEFAULT_MAX_STATES)?;
    let text = io::read_text(&design)?;
    let d = sei_protocol::design_file::DesignFile::parse(&text).map_err(|detail| Error::Input {
        path: design.clone(),
        detail: detail.to_string(),
    })?;
    let checks = crate::sei_check::check_sei(&model, &models, &design, &d)?;
    if json {
        push_one_or_many(o, &checks);
    } else {
        for c in &checks {
            sei_io::say!(
                o,
                "{}{}",
                c.name
                    .as_ref()
                    .map(|n| format!("{}: ", safe(n)))
                    .unwrap_or_default(),
                c.verdict
            );
        }
    }
    if checks.iter().any(|c| !c.ok) {
        return Err(Error::NotConfirmed {
            path: design,
            detail: "the design's sigma is not reached on this model".into(),
        });
    }
    Ok(())
}

/// The embedded paper case: the seed's benchmark inverters, their γ next to the paper's.
pub fn paper(a: PaperArgs, o: &mut dyn std::fmt::Write) -> Result<()> {
    let PaperArgs { json } = a;
    let rows = crate::paper::reproduce()?;
    if json {
        sei_io::say!(o, "{}", sei_io::text::json(&rows));
    } else {
        let _ = o.write_str(&crate::paper::render(&rows));
    }
    Ok(())
}

/// Print a certificate's payload as JSON (does not verify it).
pub fn inspect(a: InspectArgs, o: &mut dyn std::fmt::Write) -> Result<()> {
    let InspectArgs { cert } = a;
    eprintln!("note: inspect does not verify the signature; use `gain-cert verify`");
    sei_io::say!(o, "{}", check::inspect_file(&cert)?);
    Ok(())
}

/// Check that a commitment opening and a model match a certificate (for auditors).
pub fn audit(a: AuditArgs, o: &mut dyn std::fmt::Write) -> Result<()> {
    let AuditArgs {
        cert,
        opening,
        model,
        pubkey,
        fmu,
        json,
    } = a;
    let key = io::read_public_key(&pubkey)?;
    let v = check::verify_file(&cert, &[key], OffsetDateTime::now_utc())?;
    let models = io::read_models(&model, usize::MAX)?;
    let text = io::read_text(&opening)?;
    if issue::audit(&opening, &text, &v.payload, &models)? {
        // The commitment binds the model's FMU digest; the FMU given must have it.
        let fmu_sha = match &fmu {
            None => None,
            Some(f) => {
                let sha = sei_fmi::archive::sha256_file(f).map_err(|e| Error::Read {
                    path: f.clone(),
                    detail: e.to_string(),
                })?;
                let recorded: Vec<&str> = models
                    .iter()
                    .filter_map(|m| m.fmu_sha256.as_deref())
                    .collect();
                if !recorded.contains(&sha.as_str()) {
                    return Err(Error::NotConfirmed {
                        path: f.clone(),
                        detail: if recorded.is_empty() {
                            "the certified model records no FMU: it was not linearised from one"
                                .into()
                        } else {
                            format!("not the certified FMU: its SHA-256 is {sha}, the certified model records {}", recorded.join(", "))
                        },
                    });
                }
                Some(sha)
            }
        };
        if json {
            push_json(
                o,
                &serde_json::json!({"matches": true, "fmu_sha256": fmu_sha}),
            );
        } else {
            sei_io::say!(
                o,
                "the opening and the model match the certificate's commitment"
            );
            if let Some(sha) = fmu_sha {
                sei_io::say!(o, "and the FMU is the certified one (SHA-256 {sha})");
            }
        }
    } else {
        return Err(Error::Refused {
            path: cert,
            refusal: sei_cert::Refusal::Malformed(
                "the model and opening do not match the model commitment".into(),
            ),
        });
    }
    Ok(())
}

/// Runs a subcommand, writing what it prints to `o` (also when it fails: a refusal follows
/// its report).
pub fn run(cmd: Cmd, o: &mut dyn std::fmt::Write) -> Result<()> {
    match cmd {
        Cmd::Keygen(a) => keygen(a, o),
        Cmd::Model(a) => model(a, o),
        Cmd::ExportFmu(a) => export_fmu(a, o),
        Cmd::Gain(a) => gain(a, o),
        Cmd::Certify(a) => certify(a, o),
        Cmd::Verify(a) => verify(a, o),
        Cmd::CheckSei(a) => check_sei(a, o),
        Cmd::Paper(a) => paper(a, o),
        Cmd::Inspect(a) => inspect(a, o),
        Cmd::Audit(a) => audit(a, o),
    }
}
