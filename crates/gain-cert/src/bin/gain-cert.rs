//! `gain-cert`: thin command-line front end over the `gain_cert` library.

use clap::{Parser, Subcommand};
use gain_cert::error::{Error, Result};
use gain_cert::{check, gain, io, issue};
use sei_numerics::model_file::{model_to_value, DEFAULT_MAX_STATES};
use std::path::PathBuf;
use std::process::ExitCode;
use time::OffsetDateTime;

#[derive(Parser)]
#[command(
    name = "gain-cert",
    version,
    about = "Certified L2 gain of an IBR model and signed gain certificates"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Generate an Ed25519 key pair: DIR/NAME.key (secret, mode 0600) and DIR/NAME.pub.
    Keygen {
        #[arg(long)]
        out: PathBuf,
        /// Manufacturer (issuer) name; letters, digits, '.', '_' and '-'.
        #[arg(long)]
        name: String,
    },
    /// Build the small-signal model Δi_odq → Δv_odq of an IBR parameter file.
    Model {
        #[arg(long)]
        ibr: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
    /// Compute the certified γ bracket of a model file (private analysis).
    Gain {
        #[arg(long)]
        model: PathBuf,
        /// Print JSON (an object, or an array for an array of models).
        #[arg(long)]
        json: bool,
        /// Relative width of the γ bracket.
        #[arg(long, default_value_t = 1e-9)]
        tol: f64,
        /// Largest model accepted (states).
        #[arg(long, default_value_t = DEFAULT_MAX_STATES)]
        max_states: usize,
    },
    /// Compute γ and write a signed certificate (and its secret opening).
    Certify {
        #[arg(long)]
        model: PathBuf,
        /// Secret key file from `keygen`.
        #[arg(long)]
        key: PathBuf,
        #[arg(long)]
        product: String,
        /// Expiry: YYYY-MM-DD (00:00:00 UTC of that day) or an RFC 3339 time.
        #[arg(long)]
        expires: Option<String>,
        /// Issue time (default: now). For reproducible certificates.
        #[arg(long)]
        issued_at: Option<String>,
        #[arg(long)]
        out: PathBuf,
        /// Where to write the commitment opening (default: OUT with extension .opening.json).
        #[arg(long)]
        opening: Option<PathBuf>,
        #[arg(long, default_value_t = 1e-9)]
        tol: f64,
        #[arg(long, default_value_t = DEFAULT_MAX_STATES)]
        max_states: usize,
    },
    /// Verify a certificate against a public key (exit 0) or say why it is refused (exit 1).
    Verify {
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
    },
    /// Print a certificate's payload (does not verify it).
    Inspect {
        #[arg(long)]
        cert: PathBuf,
    },
    /// Confirm an SEI design file on the private model: actual OFP index >= claimed sigma (exit 1 if not).
    CheckSei {
        #[arg(long)]
        model: PathBuf,
        #[arg(long)]
        design: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// The embedded paper case: the seed's benchmark inverters, their γ next to the paper's.
    Paper {
        #[arg(long)]
        json: bool,
    },
    /// Check that a commitment opening and a model match a certificate (for auditors).
    Audit {
        #[arg(long)]
        cert: PathBuf,
        #[arg(long)]
        opening: PathBuf,
        #[arg(long)]
        model: PathBuf,
        #[arg(long = "pub")]
        pubkey: PathBuf,
    },
}

fn parse_when(flag: &str, s: &str) -> Result<OffsetDateTime> {
    let usage = |d: String| Error::Usage {
        flag: flag.into(),
        detail: d,
    };
    if let Ok(t) = sei_cert::certificate::parse_time(flag, s) {
        return Ok(t);
    }
    let fmt = time::macros::format_description!("[year]-[month]-[day]");
    let d = time::Date::parse(s, &fmt).map_err(|_| {
        usage(format!(
            "\"{s}\" is neither YYYY-MM-DD nor an RFC 3339 time"
        ))
    })?;
    Ok(d.midnight().assume_utc())
}

/// Prints one JSON object for a single model, an array for a product line.
fn print_one_or_many<T: serde::Serialize>(items: &[T]) {
    let v = match items {
        [one] => serde_json::json!(one),
        many => serde_json::json!(many),
    };
    sei_cert::outln!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
}

fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "._-".contains(c))
        && !name.starts_with('.')
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Keygen { out, name } => {
            if !valid_name(&name) {
                return Err(Error::Usage {
                    flag: "--name".into(),
                    detail: "use letters, digits, '.', '_', '-'".into(),
                });
            }
            std::fs::create_dir_all(&out).map_err(|source| Error::Write {
                path: out.clone(),
                source,
            })?;
            let (kp, pp) = (
                out.join(format!("{name}.key")),
                out.join(format!("{name}.pub")),
            );
            for p in [&kp, &pp] {
                if p.exists() {
                    return Err(Error::Write {
                        path: p.clone(),
                        source: std::io::Error::new(
                            std::io::ErrorKind::AlreadyExists,
                            "exists; refusing to overwrite a key",
                        ),
                    });
                }
            }
            let key = sei_cert::SecretKey::generate(&name).map_err(|e| Error::Usage {
                flag: "keygen".into(),
                detail: e.to_string(),
            })?;
            io::write_secret(&kp, &key.to_file_text())?;
            if let Err(e) = io::write_secret(&pp, &key.public().to_file_text()) {
                let _ = std::fs::remove_file(&kp);
                return Err(e);
            }
            #[cfg(unix)]
            {
                use std::os::unix::fs::PermissionsExt;
                let _ = std::fs::set_permissions(&pp, std::fs::Permissions::from_mode(0o644));
            }
            sei_cert::outln!("secret key: {} (mode 0600, keep it private)", kp.display());
            sei_cert::outln!("public key: {}", pp.display());
            sei_cert::outln!("key id:     {}", key.key_id());
        }
        Cmd::Model { ibr, out } => {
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
            io::write_private(
                &out,
                &(serde_json::to_string_pretty(&v).unwrap_or_default() + "\n"),
            )?;
            sei_cert::outln!(
                "wrote {} ({} states, private: it is the manufacturer's model)",
                out.display(),
                sys.nstates()
            );
        }
        Cmd::Gain {
            model,
            json,
            tol,
            max_states,
        } => {
            let models = io::read_models(&model, max_states)?;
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
        } => {
            let models = io::read_models(&model, max_states)?;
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
            let opening = opening.unwrap_or_else(|| out.with_extension("opening.json"));
            io::write_private(&opening, &issued.opening)?;
            io::write_public(&out, &issued.certificate)?;
            sei_cert::outln!(
                "certificate: {} (gamma = {} ohm)",
                out.display(),
                issued.payload.gamma
            );
            sei_cert::outln!(
                "opening:     {} (secret: keep it to open the model commitment to an auditor)",
                opening.display()
            );
        }
        Cmd::Verify {
            cert,
            pubs,
            trust,
            at,
        } => {
            let mut keys = Vec::new();
            for p in &pubs {
                keys.push(io::read_public_key(p)?);
            }
            if let Some(d) = &trust {
                keys.extend(io::read_trust_dir(d)?);
            }
            let now = match at {
                Some(s) => parse_when("--at", &s)?,
                None => OffsetDateTime::now_utc(),
            };
            let v = check::verify_file(&cert, &keys, now)?;
            sei_cert::outln!(
                "valid: {} — product \"{}\", issuer \"{}\", gamma = {} ohm, key id {}",
                cert.display(),
                v.payload.product,
                v.payload.issuer,
                v.payload.gamma,
                v.signer.key_id
            );
        }
        Cmd::CheckSei {
            model,
            design,
            json,
        } => {
            let models = io::read_models(&model, DEFAULT_MAX_STATES)?;
            let text = io::read_text(&design)?;
            let d = sei_design::design_file::DesignFile::parse(&text).map_err(|detail| {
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
                    sei_cert::outln!(
                        "{}{}",
                        c.name
                            .as_ref()
                            .map(|n| format!("{n}: "))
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
                sei_cert::outln!(
                    "{}",
                    serde_json::to_string_pretty(&rows).unwrap_or_default()
                );
            } else {
                print!("{}", gain_cert::paper::render(&rows));
            }
        }
        Cmd::Inspect { cert } => {
            eprintln!("note: inspect does not verify the signature; use `gain-cert verify`");
            sei_cert::outln!("{}", check::inspect_file(&cert)?);
        }
        Cmd::Audit {
            cert,
            opening,
            model,
            pubkey,
        } => {
            let key = io::read_public_key(&pubkey)?;
            let v = check::verify_file(&cert, &[key], OffsetDateTime::now_utc())?;
            let models = io::read_models(&model, usize::MAX)?;
            let text = io::read_text(&opening)?;
            if issue::audit(&opening, &text, &v.payload, &models)? {
                sei_cert::outln!("the opening and the model match the certificate's commitment");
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
    sei_numerics::prefer_sequential();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gain-cert: error: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}
