//! Designing several IBRs at once: a list of certificates, or a fleet file
//!
//! ```json
//! {"trust": "keys/", "margin": 0.05,
//!  "ibrs": [{"cert": "ibr1.cert.json", "sigma": 0.3, "objective": "paper", "out": "ibr1.design.json"},
//!           {"cert": "ibr2.cert.json", "out": "ibr2.design.json"}]}
//! ```
//!
//! Relative paths are relative to the fleet file. Everything is verified and designed first;
//! files are written only when every entry succeeded.

use crate::design::{default_sigma, design, Objective, DEFAULT_MARGIN};
use crate::design_file::DesignFile;
use crate::error::{Error, Result};
use crate::trust::verify_certificate;
use sei_cert::PublicKey;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use time::OffsetDateTime;

/// One IBR of a fleet file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetEntry {
    /// Certificate path.
    pub cert: PathBuf,
    /// Target σ; default: the least-effort σ.
    #[serde(default)]
    pub sigma: Option<f64>,
    /// Objective; default `paper`.
    #[serde(default)]
    pub objective: Option<Objective>,
    /// Output design file.
    pub out: PathBuf,
}

/// A fleet file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fleet {
    /// Trust directory (relative to the fleet file), unless given on the command line.
    #[serde(default)]
    pub trust: Option<PathBuf>,
    /// Margin for every entry (default 0.05).
    #[serde(default)]
    pub margin: Option<f64>,
    /// The IBRs.
    pub ibrs: Vec<FleetEntry>,
}

/// A request to design one IBR.
pub struct Request {
    pub cert: PathBuf,
    pub sigma: Option<f64>,
    pub objective: Objective,
    pub margin: f64,
    pub out: PathBuf,
}

/// Verifies and designs one IBR (no file written).
pub fn design_one(r: &Request, keys: &[PublicKey], now: OffsetDateTime) -> Result<DesignFile> {
    let t = verify_certificate(&r.cert, keys, now)?;
    let derr = |e: crate::design::DesignError| Error::Design {
        path: r.cert.clone(),
        detail: e.to_string(),
    };
    let target = match r.sigma {
        Some(s) => s,
        None => default_sigma(t.gamma, r.margin).map_err(derr)?,
    };
    let p = design(t.gamma, target, r.objective, r.margin).map_err(derr)?;
    Ok(DesignFile::new(
        &p,
        target,
        t.gamma,
        r.objective,
        r.margin,
        t.provenance,
    ))
}

/// Parses a fleet file into requests (paths resolved against its directory).
pub fn read_fleet(path: &Path) -> Result<(Fleet, Vec<Request>)> {
    let text =
        sei_io::output::read_text(path, sei_io::output::MAX_INPUT_BYTES).map_err(|detail| {
            Error::Input {
                path: path.into(),
                detail: detail.to_string(),
            }
        })?;
    let f: Fleet = sei_io::json::parse(&text).map_err(|e| Error::Input {
        path: path.into(),
        detail: e.to_string(),
    })?;
    if f.ibrs.is_empty() {
        return Err(Error::Input {
            path: path.into(),
            detail: "ibrs: empty".into(),
        });
    }
    let base = path.parent().unwrap_or(Path::new("."));
    let margin = f.margin.unwrap_or(DEFAULT_MARGIN);
    let reqs = f
        .ibrs
        .iter()
        .map(|e| Request {
            cert: base.join(&e.cert),
            sigma: e.sigma,
            objective: e.objective.unwrap_or(Objective::Paper),
            margin,
            out: base.join(&e.out),
        })
        .collect();
    Ok((f, reqs))
}
