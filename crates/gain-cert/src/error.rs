//! Errors of the manufacturer's tool. Each one names the file (and, through its message,
//! the field) it concerns; [`Error::exit_code`] maps them to the codes of `docs/cli.md`.

use std::path::PathBuf;

/// An error of a `gain-cert` operation.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An input file is unreadable.
    #[error("{}: cannot read: {source}", path.display())]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    /// An output file could not be written (nothing was left behind).
    #[error("{}: cannot write: {source}", path.display())]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    /// An input file's content is invalid; `detail` names the field.
    #[error("{}: {detail}", path.display())]
    Input { path: PathBuf, detail: String },
    /// The model is valid but refused (not Hurwitz, too large, no convergence).
    #[error("{}: {detail}", path.display())]
    Model { path: PathBuf, detail: String },
    /// A certificate was refused.
    #[error("{}: refused: {refusal}", path.display())]
    Refused {
        path: PathBuf,
        refusal: sei_cert::Refusal,
    },
    /// A check on the private model did not confirm a claim (exit 1).
    #[error("{}: {detail}", path.display())]
    NotConfirmed { path: PathBuf, detail: String },
    /// A command-line value is invalid.
    #[error("{flag}: {detail}")]
    Usage { flag: String, detail: String },
}

impl Error {
    /// Process exit code (see `docs/cli.md`).
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Refused { .. } | Error::NotConfirmed { .. } => 1,
            Error::Usage { .. } => 2,
            Error::Input { .. } | Error::Read { .. } => 3,
            Error::Model { .. } => 4,
            Error::Write { .. } => 5,
        }
    }
}

/// Result alias.
pub type Result<T> = std::result::Result<T, Error>;
