//! `gain-cert`: thin command-line front end over the `gain_cert` library.

use clap::{Parser, Subcommand};
use gain_cert::error::{Error, Result};
use gain_cert::{check, gain, io, issue};
use sei_io::output::{Kind, Plan};
use sei_io::text::{path as safe_path, safe};
use sei_numerics::model_file::{model_to_value, DEFAULT_MAX_STATES};
use std::path::PathBuf;
use std::process::ExitCode;
use time::OffsetDateTime;

#[derive(Parser)]
#[command(
    name = "gain-cert",
    version,
    about = "Certified L2 gain of an IBR model and signed gain certificates",
    after_help = "Exit codes: 0 success, 1 rejected, 2 usage, 3 input, 4 computation, 5 output, 6 limit (docs/cli.md)."
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Generate an Ed25519 key pair: DIR/NAME.key (secret, mode 0600) and DIR/NAME.pub.
    #[command(allow_negative_numbers = true)]
    Keygen {
        /// Directory for NAME.key and NAME.pub (created if missing; neither file may exist).
        #[arg(long)]
        out: PathBuf,
        /// Manufacturer (issuer) name; letters, digits, '.', '_' and '-'.
        #[arg(long)]
        name: String,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Build the small-signal model Δi_odq → Δv_odq of an IBR parameter file.
    #[command(allow_negative_numbers = true)]
    Model {
        /// The inverter's parameter file (specs/formats/ibr.md).
        #[arg(long)]
        ibr: PathBuf,
        /// The model file to write (secret, mode 0600; it may not exist).
        #[arg(long)]
        out: PathBuf,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Compute the certified γ bracket of a model file (private analysis).
    #[command(allow_negative_numbers = true)]
    Gain {
        /// The private model file (specs/formats/model.md).
        #[arg(long)]
        model: PathBuf,
        /// Print JSON (an object, or an array for an array of models).
        #[arg(long)]
        json: bool,
        /// Relative width of the γ bracket, in [1e-12, 1e-2].
        #[arg(long, default_value_t = 1e-9)]
        tol: f64,
        /// Largest model accepted (states); the work grows as the cube of the states.
        #[arg(long, default_value_t = DEFAULT_MAX_STATES)]
        max_states: usize,
    },
    /// Compute γ and write a signed certificate (and its secret opening).
    #[command(allow_negative_numbers = true)]
    Certify {
        /// The private model file.
        #[arg(long)]
        model: PathBuf,
        /// Secret key file from `keygen`.
        #[arg(long)]
        key: PathBuf,
        /// Product label (printable text, at most 200 characters).
        #[arg(long)]
        product: String,
        /// Expiry: YYYY-MM-DD (00:00:00 UTC of that day) or an RFC 3339 time.
        #[arg(long)]
        expires: Option<String>,
        /// Issue time (default: now). For reproducible certificates.
        #[arg(long)]
        issued_at: Option<String>,
        /// The certificate file to write.
        #[arg(long)]
        out: PathBuf,
        /// Where to write the commitment opening (secret; default: OUT with extension
        /// .opening.json). It may not exist: an opening is never replaced.
        #[arg(long)]
        opening: Option<PathBuf>,
        /// Relative width of the γ bracket, in [1e-12, 1e-2].
        #[arg(long, default_value_t = 1e-9)]
        tol: f64,
        /// Largest model accepted (states).
        #[arg(long, default_value_t = DEFAULT_MAX_STATES)]
        max_states: usize,
        /// Replace an existing certificate at --out (never a secret, never an input).
        #[arg(long)]
        force: bool,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Verify a certificate against a public key (exit 0) or say why it is refused (exit 1).
    #[command(allow_negative_numbers = true)]
    Verify {
        /// The certificate file.
        #[arg(long)]
        cert: PathBuf,
        /// Trusted public key file(s).
        #[arg(long = "pub", required_unless_present = "trust")]
        pubs: Vec<PathBuf>,
        /// A directory of trusted *.pub files.
        #[arg(long)]
        trust: Option<PathBuf>,
        /// Verify as of this time instead of now (YYYY-MM-DD or RFC 3339).
        #[arg(long)]
        at: Option<String>,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Print a certificate's payload as JSON (does not verify it).
    Inspect {
        /// The certificate file.
        #[arg(long)]
        cert: PathBuf,
    },
    /// Confirm an SEI design file on the private model: actual OFP index >= claimed sigma (exit 1 if not).
    CheckSei {
        /// The private model file.
        #[arg(long)]
        model: PathBuf,
        /// The operator's design file (`sei-design design --out`).
        #[arg(long)]
        design: PathBuf,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
    /// The embedded paper case: the seed's benchmark inverters, their γ next to the paper's.
    Paper {
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Check that a commitment opening and a model match a certificate (for auditors).
    Audit {
        /// The certificate file.
        #[arg(long)]
        cert: PathBuf,
        /// The commitment opening that `certify` wrote.
        #[arg(long)]
        opening: PathBuf,
        /// The private model file.
        #[arg(long)]
        model: PathBuf,
        /// The issuer's public key file.
        #[arg(long = "pub")]
        pubkey: PathBuf,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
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

/// Prints a JSON value.
fn print_json(v: &serde_json::Value) {
    sei_io::outln!("{}", sei_io::text::json(v));
}

/// Prints one JSON object for a single model, an array for a product line.
fn print_one_or_many<T: serde::Serialize>(items: &[T]) {
    let v = match items {
        [one] => serde_json::json!(one),
        many => serde_json::json!(many),
    };
    sei_io::outln!("{}", sei_io::text::json(&v));
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Keygen { out, name, json } => {
            if !sei_cert::keys::valid_name(&name) {
                return Err(Error::Usage {
                    flag: "--name".into(),
                    detail:
                        "use letters, digits, '.', '_', '-' (at most 64, not starting with '.')"
                            .into(),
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
                print_json(&serde_json::json!({
                    "secret_key": kp.display().to_string(),
                    "public_key": pp.display().to_string(),
                    "key_id": key.key_id(),
                }));
            } else {
                sei_io::outln!(
                    "secret key: {} (mode 0600, keep it private)",
                    safe_path(&kp)
                );
                sei_io::outln!("public key: {}", safe_path(&pp));
                sei_io::outln!("key id:     {}", key.key_id());
            }
        }
        Cmd::Model { ibr, out, json } => {
            let plan = Plan::new(false).input(&ibr).output(&out, Kind::Secret);
            plan.check()?;
            let p = io::read_ibr(&ibr)?;
            let sys = sei_ibr::linear_model(&p).map_err(|e| Error::Input {
                path: ibr.clone(),
                detail: e.to_string(),
            })?;
            let mut v = model_to_value(p.name(), &sys);
            if let Some(o) = v.as_object_mut() {
                o.insert("states".into(), serde_json::json!(sei_ibr::state_names(&p)));
                o.insert("inputs".into(), serde_json::json!(["i_od", "i_oq"]));
                o.insert("outputs".into(), serde_json::json!(["v_od", "v_oq"]));
            }
            plan.publish(&[(sei_io::text::json(&v) + "\n").as_bytes()])?;
            if json {
                print_json(&serde_json::json!({
                    "model": out.display().to_string(),
                    "states": sys.nstates(),
                }));
            } else {
                sei_io::outln!(
                    "wrote {} ({} states, secret: it is the manufacturer's model)",
                    safe_path(&out),
                    sys.nstates()
                );
            }
        }
        Cmd::Gain {
            model,
            json,
            tol,
            max_states,
        } => {
            gain::check_tol(tol)?;
            let models = io::read_models(&model, max_states)?;
            announce(&models);
            let reports: Vec<_> = gain::analyse_all(&model, &models, tol)?
                .into_iter()
                .map(|(_, r)| r)
                .collect();
            if json {
                print_one_or_many(&reports);
            } else {
                for r in &reports {
                    print!("{}", gain::render(r));
                }
            }
        }
        Cmd::Certify {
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
            json,
        } => {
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
            let issued_at = match issued_at {
                Some(s) => parse_when("--issued-at", &s)?,
                None => OffsetDateTime::now_utc(),
            };
            let expires_at = expires.map(|s| parse_when("--expires", &s)).transpose()?;
            let o = issue::CertifyOptions {
                product: &product,
                issued_at,
                expires_at,
                rel_tol: tol,
                salt: None,
            };
            let issued = issue::certify(&model, &models, &sk, &o)?;
            // The certificate and its opening are published together or not at all.
            plan.publish(&[issued.certificate.as_bytes(), issued.opening.as_bytes()])?;
            if json {
                print_json(&serde_json::json!({
                    "certificate": out.display().to_string(),
                    "opening": opening.display().to_string(),
                    "gamma": issued.payload.gamma,
                }));
                return Ok(());
            }
            sei_io::outln!(
                "certificate: {} (gamma = {} ohm)",
                safe_path(&out),
                issued.payload.gamma
            );
            sei_io::outln!(
                "opening:     {} (secret: keep it to open the model commitment to an auditor)",
                safe_path(&opening)
            );
        }
        Cmd::Verify {
            cert,
            pubs,
            trust,
            at,
            json,
        } => {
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
                sei_io::outln!("{}", sei_io::text::json(&j));
            } else {
                sei_io::outln!(
                    "valid: {} — product \"{}\", issuer \"{}\", gamma = {} ohm, key id {}",
                    safe_path(&cert),
                    safe(&v.payload.product),
                    safe(&v.payload.issuer),
                    v.payload.gamma,
                    v.signer.key_id
                );
            }
        }
        Cmd::CheckSei {
            model,
            design,
            json,
        } => {
            let models = io::read_models(&model, DEFAULT_MAX_STATES)?;
            let text = io::read_text(&design)?;
            let d = sei_protocol::design_file::DesignFile::parse(&text).map_err(|detail| {
                Error::Input {
                    path: design.clone(),
                    detail,
                }
            })?;
            let checks = gain_cert::sei_check::check_sei(&model, &models, &design, &d)?;
            if json {
                print_one_or_many(&checks);
            } else {
                for c in &checks {
                    sei_io::outln!(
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
        }
        Cmd::Paper { json } => {
            let rows = gain_cert::paper::reproduce()?;
            if json {
                sei_io::outln!("{}", sei_io::text::json(&rows));
            } else {
                print!("{}", gain_cert::paper::render(&rows));
            }
        }
        Cmd::Inspect { cert } => {
            eprintln!("note: inspect does not verify the signature; use `gain-cert verify`");
            sei_io::outln!("{}", check::inspect_file(&cert)?);
        }
        Cmd::Audit {
            cert,
            opening,
            model,
            pubkey,
            json,
        } => {
            let key = io::read_public_key(&pubkey)?;
            let v = check::verify_file(&cert, &[key], OffsetDateTime::now_utc())?;
            let models = io::read_models(&model, usize::MAX)?;
            let text = io::read_text(&opening)?;
            if issue::audit(&opening, &text, &v.payload, &models)? {
                if json {
                    print_json(&serde_json::json!({"matches": true}));
                } else {
                    sei_io::outln!("the opening and the model match the certificate's commitment");
                }
            } else {
                return Err(Error::Refused {
                    path: cert,
                    refusal: sei_cert::Refusal::Malformed(
                        "the model and opening do not match the model commitment".into(),
                    ),
                });
            }
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    sei_io::output::clean_up_on_interrupt();
    if let Err(e) = sei_io::text::check_args(std::env::args_os()) {
        eprintln!("gain-cert: error: {e}");
        return sei_io::Exit::Usage.into();
    }
    sei_numerics::prefer_sequential();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gain-cert: error: {}", sei_io::text::line(&e.to_string()));
            e.exit().into()
        }
    }
}
