//! Functional Mock-up Units (FMI 2.0 and 3.0) as isolated black boxes.
//!
//! A manufacturer ships its inverter as an FMU: a zip with `modelDescription.xml` and a
//! shared library of native code. This crate opens one ([`archive`], [`description`]) and
//! runs it in a worker process ([`worker`], [`host`]): the FMU's code never runs in the
//! tool's own process, so its crash, hang or memory blow-up is a reported failure naming the
//! FMU and the call ([`FmiError`]).
//!
//! The FMI C interface is bound by hand in [`ffi`] (about thirty functions), not through the
//! `fmi` crate: see `docs/fmi.md` for the comparison.

pub mod archive;
pub mod block;
pub mod confine;
pub mod description;
pub mod error;
mod ffi;
pub mod host;
pub mod linearise;
pub mod port;
pub mod protocol;
pub mod simulate;
pub mod worker;

pub use description::{Description, Interface, Version};
pub use error::{FmiError, Result};
pub use host::{Fmu, Instance, Options, Worker};
