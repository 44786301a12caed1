//! Errors of FMU import. Each names the FMU and, where one is involved, the FMI call or the
//! model-description field.

use std::path::PathBuf;

/// An error of opening, checking or running an FMU.
#[derive(Debug, thiserror::Error)]
pub enum FmiError {
    /// The file is not a readable FMU archive (not a zip, an unsafe entry name, too large).
    #[error("{}: {detail}", sei_io::text::path(fmu))]
    Archive { fmu: PathBuf, detail: String },
    /// `modelDescription.xml` is missing, malformed, or lacks what the FMI standard requires.
    #[error("{}: modelDescription.xml: {field}: {detail}", sei_io::text::path(fmu))]
    Description {
        fmu: PathBuf,
        field: String,
        detail: String,
    },
    /// The FMU has no binary for this platform (or not the interface asked for).
    #[error("{}: {detail}", sei_io::text::path(fmu))]
    Unsupported { fmu: PathBuf, detail: String },
    /// The FMU lacks what a port convention requires (`specs/formats/fmu-port.md`).
    #[error("{}: not a {port} port: {}", sei_io::text::path(fmu), lacks.join("; "))]
    Port {
        fmu: PathBuf,
        port: String,
        lacks: Vec<String>,
    },
    /// A value given for a variable (`--set`, an input) is invalid.
    #[error("{}: {name}: {detail}", sei_io::text::path(fmu))]
    Value {
        fmu: PathBuf,
        name: String,
        detail: String,
    },
    /// An FMI call returned Error, Fatal or Discard (or a status the standard does not define).
    #[error(
        "{}: {call} returned {status}{}",
        sei_io::text::path(fmu),
        log_tail(log)
    )]
    Call {
        fmu: PathBuf,
        call: String,
        status: String,
        log: String,
    },
    /// The FMU's process died during a call (a crash in the FMU's native code).
    #[error(
        "{}: the FMU crashed in {call} ({how}){}",
        sei_io::text::path(fmu),
        log_tail(log)
    )]
    Crashed {
        fmu: PathBuf,
        call: String,
        how: String,
        log: String,
    },
    /// A call did not return within the time limit; the FMU's process was killed.
    #[error(
        "{}: {call} did not return within {seconds} s (the FMU's process was killed)",
        sei_io::text::path(fmu)
    )]
    Timeout {
        fmu: PathBuf,
        call: String,
        seconds: f64,
    },
    /// The FMU is larger than the command's limit (`--max-states`); nothing of its size was
    /// allocated.
    #[error("{}: {detail}", sei_io::text::path(fmu))]
    Limit { fmu: PathBuf, detail: String },
    /// The command's deadline for its FMUs (`--fmu-deadline`) passed during a call; the
    /// FMU's process was killed.
    #[error(
        "{}: {call} was still running at the command's FMU deadline (--fmu-deadline; the FMU's process was killed)",
        sei_io::text::path(fmu)
    )]
    Deadline { fmu: PathBuf, call: String },
    /// A layer of the worker's confinement could not be set up, and running unconfined was
    /// not allowed: the FMU's code was not loaded.
    #[error(
        "{}: refusing to run the FMU's native code without its confinement: {} (--allow-unconfined-fmu runs it with the layers that could be set up)",
        sei_io::text::path(fmu),
        sei_io::text::line(&missing.join("; "))
    )]
    Unconfined { fmu: PathBuf, missing: Vec<String> },
    /// The worker process could not be started or spoke out of protocol.
    #[error("FMU worker: {detail}")]
    Worker { detail: String },
    /// A numerical step on the FMU's values failed (no operating point, a non-finite value).
    #[error("{}: {detail}", sei_io::text::path(fmu))]
    Computation { fmu: PathBuf, detail: String },
}

pub(crate) fn log_tail(log: &str) -> String {
    let t = log.trim();
    if t.is_empty() {
        String::new()
    } else {
        let tail: String = t
            .lines()
            .rev()
            .take(3)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect::<Vec<_>>()
            .join(" | ");
        format!("; the FMU logged: {}", sei_io::text::line(&tail))
    }
}

impl FmiError {
    /// Process exit status (the table of `docs/cli.md`): a broken or unsuitable FMU is bad
    /// input (3); an FMU that fails, crashes or hangs while running is a failed computation (4).
    pub fn exit(&self) -> sei_io::Exit {
        use sei_io::Exit;
        match self {
            FmiError::Archive { .. }
            | FmiError::Description { .. }
            | FmiError::Unsupported { .. }
            | FmiError::Port { .. }
            | FmiError::Value { .. } => Exit::Input,
            FmiError::Limit { .. } => Exit::Limit,
            FmiError::Call { .. }
            | FmiError::Crashed { .. }
            | FmiError::Timeout { .. }
            | FmiError::Deadline { .. }
            | FmiError::Unconfined { .. }
            | FmiError::Worker { .. }
            | FmiError::Computation { .. } => Exit::Computation,
        }
    }
}

/// Result alias.
pub type Result<T> = std::result::Result<T, FmiError>;
