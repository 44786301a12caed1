//! File input and output with errors that name the file and the field.

use crate::error::{Error, Result};
use sei_cert::{PublicKey, SecretKey};
use sei_numerics::model_file::{parse_models, NamedModel};
use std::path::Path;

/// Reads a whole file.
pub fn read_text(path: &Path) -> Result<String> {
    sei_io::output::read_text(path, sei_io::output::MAX_INPUT_BYTES).map_err(|detail| Error::Read {
        path: path.into(),
        detail: detail.to_string(),
    })
}

/// Reads an LTI model file (one model or an array of models).
pub fn read_models(path: &Path, max_states: usize) -> Result<Vec<NamedModel>> {
    let text = read_text(path)?;
    let models = parse_models(&text, max_states);
    // The text and the document tree of a large model leave glibc's heap fragmented once
    // freed; the `gain-cert` binary allocates through mimalloc, which returns the pages
    // itself, so there the trim only touches what C code left in glibc's heap.
    drop(text);
    sei_io::memory::trim();
    let models = models.map_err(|e| match e {
        sei_numerics::NumericsError::TooLarge { n, limit } => Error::Limit {
            path: path.into(),
            source: sei_io::limit::LimitError {
                what: "a: model size".into(),
                estimate: format!("{n} states, inputs and outputs (about {:.0} s of work)", seconds_for(n)),
                limit: format!("{limit}"),
                hint: "the work grows as the cube of states + inputs + outputs; --max-states raises the limit"
                    .into(),
            },
        },
        _ => Error::Input {
            path: path.into(),
            detail: e.to_string(),
        },
    })?;
    // A product line is held to the work of one model of --max-states states.
    let work: f64 = models.iter().map(|m| seconds_for(m.sys.nstates())).sum();
    let limit = seconds_for(max_states);
    if work > limit {
        return Err(Error::Limit {
            path: path.into(),
            source: sei_io::limit::LimitError {
                what: "product line".into(),
                estimate: format!("about {work:.0} s of work for {} models", models.len()),
                limit: format!("{limit:.0} s (one model of {max_states} states)"),
                hint: "--max-states raises the limit".into(),
            },
        });
    }
    Ok(models)
}

/// Rough wall time of the certified γ of an `n`-state model on the project's 2-core
/// machine (12.8–14.5 s measured at 1996 states on 2026-12-21, more in the machine's slow
/// phases, `docs/performance.md`; cubic).
pub fn seconds_for(n: usize) -> f64 {
    15.0 * (n as f64 / 2000.0).powi(3)
}

/// Reads an IBR parameter file.
pub fn read_ibr(path: &Path) -> Result<sei_ibr::IbrParams> {
    let text = read_text(path)?;
    sei_ibr::parse_ibr(&text).map_err(|e| Error::Input {
        path: path.into(),
        detail: e.to_string(),
    })
}

/// Refuses a secret key file that group or others may read (any of the mode bits 077),
/// unless `allow_lax` (`--allow-lax-key`): exit 3, the message names the file and its mode.
/// Called once the file has been read as a secret key (a file of another type gets that
/// error first).
pub fn check_key_mode(path: &Path, allow_lax: bool) -> Result<()> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let meta = std::fs::metadata(path).map_err(|e| Error::Read {
            path: path.into(),
            detail: format!("cannot read: {e}"),
        })?;
        let mode = meta.permissions().mode() & 0o7777;
        if mode & 0o077 != 0 && !allow_lax {
            return Err(Error::Input {
                path: path.into(),
                detail: format!(
                    "a secret key readable by group or others (mode {mode:04o}); make it readable by its owner only (chmod 600), or pass --allow-lax-key"
                ),
            });
        }
    }
    #[cfg(not(unix))]
    let _ = (path, allow_lax);
    Ok(())
}

/// Reads a secret key file.
pub fn read_secret_key(path: &Path) -> Result<SecretKey> {
    let text = read_text(path)?;
    SecretKey::from_file_text(&text).map_err(|e| Error::Input {
        path: path.into(),
        detail: e.to_string(),
    })
}

/// Reads a public key file.
pub fn read_public_key(path: &Path) -> Result<PublicKey> {
    sei_cert::store::read_public_key(path).map_err(|e| Error::Input {
        path: e.path,
        detail: e.detail,
    })
}

/// The trusted keys of `--pub` files and a `--trust` directory
/// ([`sei_cert::store::trust_set`]).
pub fn trust_set(files: &[std::path::PathBuf], dir: Option<&Path>) -> Result<Vec<PublicKey>> {
    sei_cert::store::trust_set(files, dir).map_err(|e| Error::Input {
        path: e.path,
        detail: e.detail,
    })
}
