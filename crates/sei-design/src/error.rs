//! Errors of the operator's tool; [`Error::exit_code`] maps them to `docs/sei-design.md`.

use std::path::PathBuf;

/// An error of a `sei-design` operation.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A certificate was refused (altered, unknown key, expired, ...).
    #[error("{}: refused: {refusal}", sei_io::text::path(path))]
    Refused {
        path: PathBuf,
        refusal: sei_cert::Refusal,
    },
    /// A command-line value is invalid.
    #[error("{flag}: {detail}")]
    Usage { flag: String, detail: String },
    /// An input file is unreadable or invalid; `detail` names the field.
    #[error("{}: {detail}", sei_io::text::path(path))]
    Input { path: PathBuf, detail: String },
    /// No design meets the request.
    #[error("{}: {detail}", sei_io::text::path(path))]
    Design { path: PathBuf, detail: String },
    /// An output was refused by the output policy or could not be written (nothing was
    /// written).
    #[error("{0}")]
    Output(#[from] sei_io::output::OutputError),
}

impl Error {
    /// Process exit status (the table of `docs/cli.md`).
    pub fn exit(&self) -> sei_io::Exit {
        use sei_io::Exit;
        match self {
            Error::Refused { .. } => Exit::Rejected,
            Error::Usage { .. } => Exit::Usage,
            Error::Input { .. } => Exit::Input,
            Error::Design { .. } => Exit::Computation,
            Error::Output(_) => Exit::Output,
        }
    }
}

/// Result alias.
pub type Result<T> = std::result::Result<T, Error>;
