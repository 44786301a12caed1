//! Errors of the operator's tool; [`Error::exit_code`] maps them to `docs/sei-design.md`.

use std::path::PathBuf;

/// An error of a `sei-design` operation.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A certificate was refused (altered, unknown key, expired, ...).
    #[error("{}: refused: {refusal}", path.display())]
    Refused {
        path: PathBuf,
        refusal: sei_cert::Refusal,
    },
    /// A command-line value is invalid.
    #[error("{flag}: {detail}")]
    Usage { flag: String, detail: String },
    /// An input file is unreadable or invalid; `detail` names the field.
    #[error("{}: {detail}", path.display())]
    Input { path: PathBuf, detail: String },
    /// No design meets the request.
    #[error("{}: {detail}", path.display())]
    Design { path: PathBuf, detail: String },
    /// An output could not be written (nothing was left behind).
    #[error("{}: cannot write: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
}

impl Error {
    /// Process exit code.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Refused { .. } => 1,
            Error::Usage { .. } => 2,
            Error::Input { .. } => 3,
            Error::Design { .. } => 4,
            Error::Write { .. } => 5,
        }
    }
}

/// Result alias.
pub type Result<T> = std::result::Result<T, Error>;
