//! Sharded validation: `grid-sim validate --partition K/N` runs the K-th of N disjoint
//! shares of a manifest's checks, and `grid-sim merge` joins the shards' reports into the
//! report of the whole manifest (`docs/ci.md`).
//!
//! The convention is cargo-nextest's `count:K/N`: the checks of a manifest, in the order
//! `validate` makes them (certificates, gain probes, designs, scenarios), are numbered
//! 0, 1, …, and check i belongs to shard (i mod N) + 1. The numbering depends on the
//! manifest alone, so the N shards are disjoint and together complete, on any machines.
//! Every shard still verifies every certificate and design (milliseconds), because the
//! probes and scenarios it owns depend on them; it reports and runs only its own checks.

use crate::validate::{Check, Report};

/// Most shards of one manifest.
pub const MAX_SHARDS: usize = 10_000;

/// Shard `index` (1-based) of `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Partition {
    pub index: usize,
    pub count: usize,
}

impl Partition {
    /// The whole manifest.
    pub const ALL: Partition = Partition { index: 1, count: 1 };

    /// Parses `K/N` with 1 ≤ K ≤ N ≤ [`MAX_SHARDS`].
    pub fn parse(s: &str) -> crate::Result<Partition> {
        let bad = || {
            crate::Error::Usage(format!(
                "--partition: \"{}\" is not K/N with 1 <= K <= N <= {MAX_SHARDS}",
                sei_io::text::safe(s)
            ))
        };
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (k, n): (usize, usize) = (
            k.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if !(1 <= k && k <= n && n <= MAX_SHARDS) {
            return Err(bad());
        }
        Ok(Partition { index: k, count: n })
    }

    /// Whether check number `i` (0-based, in the manifest's order) is this shard's.
    pub fn owns(&self, i: usize) -> bool {
        i % self.count + 1 == self.index
    }

    /// `K/N`.
    pub fn label(&self) -> String {
        format!("{}/{}", self.index, self.count)
    }
}

/// A shard report's text, parsed strictly (the format `validate --json` writes).
pub fn parse_report(text: &str) -> Result<Report, sei_io::json::JsonError> {
    sei_io::json::parse_object(text)
}

/// The shards of N reports from their `partition` labels: each one of N shards, each
/// shard exactly once (`names[i]` names report i in errors).
pub fn shards(labels: &[Option<&str>], names: &[String]) -> crate::Result<Vec<Partition>> {
    let bad = |i: usize, m: String| crate::Error::Input(format!("{}: {m}", names[i]));
    let n = labels.len();
    let mut seen = vec![false; n];
    let mut parts = Vec::with_capacity(n);
    for (i, label) in labels.iter().enumerate() {
        let p = label
            .ok_or_else(|| bad(i, "partition: not a shard's report".into()))
            .and_then(|s| Partition::parse(s).map_err(|e| bad(i, e.to_string())))?;
        if p.count != n {
            return Err(bad(
                i,
                format!(
                    "partition: {} is one of {} shards, {n} given",
                    p.label(),
                    p.count
                ),
            ));
        }
        if std::mem::replace(&mut seen[p.index - 1], true) {
            return Err(bad(
                i,
                format!("partition: shard {} given twice", p.label()),
            ));
        }
        parts.push(p);
    }
    Ok(parts)
}

/// The report of the whole manifest from the reports of its N shards: they must name the
/// same manifest and total, be shards 1/N … N/N exactly once, and hold every check number
/// 0 … total − 1 exactly once. `names[i]` names report i in errors.
///
/// Every shard must carry its own digest (a report edited without re-digesting is refused)
/// and, with `key`, an HMAC under it (a report edited by anyone without the key is
/// refused); all must come from one program and one set of inputs (the same files with the
/// same SHA-256). The merged report is sealed again, with `key` when given.
pub fn merge(reports: &[Report], names: &[String], key: Option<&[u8]>) -> crate::Result<Report> {
    let bad = |i: usize, m: String| crate::Error::Input(format!("{}: {m}", names[i]));
    let first = reports
        .first()
        .ok_or_else(|| crate::Error::Usage("merge: give the shards' report files".into()))?;
    let n = reports.len();
    for (i, r) in reports.iter().enumerate() {
        if r.digest != r.body_digest() {
            return Err(bad(
                i,
                "digest: does not match the report's content (the report was edited after it was written)".into(),
            ));
        }
        if let Some(k) = key {
            match &r.hmac {
                None => {
                    return Err(bad(
                        i,
                        "hmac: missing (the shard was not sealed with --hmac-key)".into(),
                    ))
                }
                Some(_) if !r.hmac_verifies(k) => {
                    return Err(bad(
                        i,
                        "hmac: does not verify under the key (the report was edited, or sealed with another key)".into(),
                    ))
                }
                Some(_) => {}
            }
        }
        if r.tool != first.tool {
            return Err(bad(
                i,
                format!(
                    "tool: {} made it, but {} made {}",
                    sei_io::text::safe(&r.tool),
                    sei_io::text::safe(&first.tool),
                    names[0]
                ),
            ));
        }
        if r.inputs != first.inputs {
            let what = r
                .inputs
                .iter()
                .zip(&first.inputs)
                .find(|(a, b)| a != b)
                .map_or_else(
                    || "a different set of files".to_string(),
                    |(a, _)| format!("{} with another SHA-256", sei_io::text::safe(&a.file)),
                );
            return Err(bad(
                i,
                format!(
                    "inputs: judged {what} than {} (a shard of another manifest or of changed files)",
                    names[0]
                ),
            ));
        }
    }
    for (i, r) in reports.iter().enumerate() {
        if r.manifest != first.manifest || r.total != first.total {
            return Err(bad(
                i,
                format!(
                    "manifest \"{}\" with {} checks, but {} is \"{}\" with {}",
                    sei_io::text::safe(&r.manifest),
                    r.total,
                    names[0],
                    sei_io::text::safe(&first.manifest),
                    first.total
                ),
            ));
        }
    }
    let parts = shards(
        &reports
            .iter()
            .map(|r| r.partition.as_deref())
            .collect::<Vec<_>>(),
        names,
    )?;
    // Complete and disjoint shards hold exactly `total` checks between them: checked before
    // anything is sized by `total`, which a crafted report could make huge.
    let held: usize = reports.iter().map(|r| r.checks.len()).sum();
    if let Some(i) = reports.iter().position(|r| r.total != held) {
        return Err(bad(
            i,
            format!(
                "total: {} checks, but the {n} reports hold {held} between them (a shard is missing, repeated or from another run)",
                reports[i].total
            ),
        ));
    }
    let mut checks: Vec<Option<Check>> = vec![None; first.total];
    for (i, (r, p)) in reports.iter().zip(&parts).enumerate() {
        for c in &r.checks {
            if c.index >= first.total || !p.owns(c.index) {
                return Err(bad(
                    i,
                    format!("check {} is not one of shard {}'s", c.index, p.label()),
                ));
            }
            if checks[c.index].replace(c.clone()).is_some() {
                return Err(bad(i, format!("check {} appears twice", c.index)));
            }
        }
    }
    let checks = checks
        .into_iter()
        .enumerate()
        .map(|(k, c)| {
            c.ok_or_else(|| {
                crate::Error::Input(format!(
                    "check {k} is in no shard's report (shard {} of {n})",
                    k % n + 1
                ))
            })
        })
        .collect::<crate::Result<Vec<_>>>()?;
    let mut r = Report {
        manifest: first.manifest.clone(),
        passed: checks.iter().all(|c| c.passed),
        total: first.total,
        partition: None,
        checks,
        files: Vec::new(),
        tool: first.tool.clone(),
        // The shards' times, earliest first: each judged certificates at its own (`--at`
        // pins one for all).
        at: {
            let mut at: Vec<&str> = reports.iter().map(|r| r.at.as_str()).collect();
            at.sort_unstable();
            at.dedup();
            at.join(", ")
        },
        inputs: first.inputs.clone(),
        digest: String::new(),
        hmac: None,
    };
    r.seal(key);
    Ok(r)
}
