//! Typed errors of the numerics crate. Binaries format them; the library never panics on user data.

use thiserror::Error;

/// Everything that can go wrong in this crate.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum NumericsError {
    /// A matrix has the wrong shape. `field` names the matrix (`a`, `b`, `c`, `d`).
    #[error("{field}: {detail}")]
    Dimension { field: String, detail: String },
    /// A matrix entry is NaN or infinite.
    #[error("{field}[{row}][{col}]: entry is not a finite number")]
    NonFinite {
        field: String,
        row: usize,
        col: usize,
    },
    /// The model has no states (or no inputs/outputs).
    #[error("{0}")]
    Empty(String),
    /// `A` has an eigenvalue with non-negative real part: the L2 gain is infinite (Lemma 3's premise fails).
    #[error("a: A is not Hurwitz to working precision: eigenvalue {re:+.6e} {im:+.6e}j has real part >= -{margin:.3e} (the margin of double precision at this matrix's scale); the L2 gain is infinite or cannot be certified")]
    NotHurwitz { re: f64, im: f64, margin: f64 },
    /// The model is larger than the configured limit.
    #[error("a: {n} states, inputs and outputs exceed the limit of {limit}")]
    TooLarge { n: usize, limit: usize },
    /// A dense decomposition failed to converge.
    #[error("{0} did not converge")]
    Decomposition(&'static str),
    /// The H-infinity iteration could not confirm an upper bound.
    #[error("H-infinity norm: {0}")]
    Hinf(String),
    /// An operation needs a square transfer matrix (as many inputs as outputs).
    #[error(
        "the system must be square (inputs = outputs) for {0}, it has {1} inputs and {2} outputs"
    )]
    NotSquare(&'static str, usize, usize),
    /// The system is not output-feedback passive with any positive index.
    #[error("not output-feedback passive with a positive index: {0}")]
    NotOfp(String),
    /// A work space could not be allocated.
    #[error("not enough memory for the {0}")]
    OutOfMemory(&'static str),
    /// A parameter given by the caller is invalid.
    #[error("{field}: {detail}")]
    Invalid { field: String, detail: String },
}

/// Result alias.
pub type Result<T> = std::result::Result<T, NumericsError>;
