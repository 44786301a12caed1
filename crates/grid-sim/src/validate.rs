//! `grid-sim validate`: the operator's pre-deployment check of certificates, black-box
//! inverters, SEI designs and scenarios, with machine-readable reports (`docs/ci.md`).

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use time::OffsetDateTime;

/// `KEY=VALUE` parameter overrides (VALUE as JSON, e.g. `kiv=600`).
pub fn parse_overrides(
    set: &[String],
) -> crate::Result<serde_json::Map<String, serde_json::Value>> {
    let mut m = serde_json::Map::new();
    for s in set {
        let (k, v) = s
            .split_once('=')
            .filter(|(k, _)| !k.trim().is_empty())
            .ok_or_else(|| crate::Error::Usage(format!("--set {s}: expected KEY=VALUE")))?;
        if m.contains_key(k.trim()) {
            return Err(crate::Error::Usage(format!(
                "--set {s}: {} is set twice",
                k.trim()
            )));
        }
        let val: serde_json::Value = serde_json::from_str(v).map_err(|e| {
            crate::Error::Usage(format!(
                "--set {s}: the value is not a JSON number or string: {e}"
            ))
        })?;
        m.insert(k.trim().to_string(), val);
    }
    Ok(m)
}

/// The γ of a certificate verified against the given keys, now.
pub fn certified_gamma(
    cert: &Path,
    pubs: &[PathBuf],
    trust: Option<&Path>,
) -> Result<f64, sei_design::error::Error> {
    let keys = sei_design::trust::load_keys(pubs, trust)?;
    let t = sei_design::trust::verify_certificate(cert, &keys, OffsetDateTime::now_utc())?;
    Ok(t.gamma)
}

/// A validation manifest (`specs/validate/*.json`); relative paths are relative to it.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    #[serde(default)]
    pub name: Option<String>,
    /// Trusted public key files.
    #[serde(default)]
    pub trusted_keys: Vec<PathBuf>,
    /// A directory of trusted public keys.
    #[serde(default)]
    pub trust_dir: Option<PathBuf>,
    pub certificates: Vec<CertEntry>,
    #[serde(default)]
    pub designs: Vec<DesignEntry>,
    #[serde(default)]
    pub scenarios: Vec<ScenarioEntry>,
    /// Gain-probe measurement tolerance (fraction, default 0.02).
    #[serde(default)]
    pub probe_tolerance: Option<f64>,
    /// Largest envelope growth rate (1/s) a stable stage may show in the time series
    /// (default 0.05: a settled envelope fits a slope near 0).
    #[serde(default)]
    pub max_growth_rate: Option<f64>,
    /// A manifest without any check is refused unless this says it is meant (default false).
    #[serde(default)]
    pub allow_empty: bool,
    /// A scenario whose SEI is not made from a design this manifest checks (inline α, β, κ,
    /// or a design file not listed under `designs`) fails unless this is true (default false).
    #[serde(default)]
    pub allow_unchecked_seis: bool,
}

/// A received certificate and, optionally, the manufacturer's black-box simulation model.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CertEntry {
    pub name: String,
    pub file: PathBuf,
    /// The inverter's black box for the gain probe: its FMU (specs/formats/fmu-port.md),
    /// or its parameter file.
    #[serde(default)]
    pub black_box: Option<PathBuf>,
    /// Overrides of the black box's parameters (a parameter file), or values of its
    /// variables (an FMU).
    #[serde(default)]
    pub black_box_overrides: serde_json::Map<String, serde_json::Value>,
}

/// A design to check against the certificate it names.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignEntry {
    pub file: PathBuf,
    /// The `name` of a certificate entry.
    pub certificate: String,
}

/// A scenario that must be stable at every topology stage.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioEntry {
    pub file: PathBuf,
    /// How to simulate it: `dq` (default), `emt` (switching converters) or `emt-average`.
    #[serde(default)]
    pub mode: SimMode,
}

/// The simulation a scenario check runs.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum SimMode {
    #[default]
    Dq,
    Emt,
    EmtAverage,
}

/// One check's outcome.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Check {
    /// Its number in the manifest's order of checks (the partition's key).
    pub index: usize,
    /// `certificate`, `gain-probe`, `design`, `scenario`.
    pub kind: String,
    pub name: String,
    pub passed: bool,
    /// Why it passed or failed, in one line.
    pub detail: String,
    /// Wall time (s).
    pub seconds: f64,
}

/// The report.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Report {
    pub manifest: String,
    pub passed: bool,
    /// Number of checks of the whole manifest (this report's shard holds some of them).
    pub total: usize,
    /// `K/N` for a shard's report (`--partition`), `null` for the whole manifest.
    pub partition: Option<String>,
    pub checks: Vec<Check>,
    /// The files of the report directory (`--out`), this one included.
    pub files: Vec<String>,
    /// The program that made the report (`grid-sim 0.1.0`).
    pub tool: String,
    /// The time certificates were judged valid at (`--at`, or the run's start), RFC 3339;
    /// of a merged report, its shards' times, comma-separated, earliest first.
    pub at: String,
    /// Every file the manifest names (itself first) with its SHA-256, taken before the
    /// first check ran and confirmed unchanged after the last.
    pub inputs: Vec<InputDigest>,
    /// SHA-256 of the report without `files`, `digest` and `hmac` ([`Report::body_digest`]):
    /// a shard edited by hand and not re-digested is refused by `merge`.
    pub digest: String,
    /// HMAC-SHA256 of the same body under the CI's secret key (`--hmac-key`), when one was
    /// given: a shard edited by anyone without the key is refused by `merge --hmac-key`.
    pub hmac: Option<String>,
}

/// One input of a validation and the SHA-256 of its bytes.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Eq)]
#[serde(deny_unknown_fields)]
pub struct InputDigest {
    /// As the manifest's directory and the current directory name it.
    pub file: String,
    pub sha256: String,
}

/// The program, as reports name it.
pub const TOOL: &str = concat!("grid-sim ", env!("CARGO_PKG_VERSION"));

impl Report {
    /// The report's body: without `files`, `digest` and `hmac`, serialised.
    fn body(&self) -> String {
        let mut r = self.clone();
        r.files.clear();
        r.digest.clear();
        r.hmac = None;
        serde_json::to_string(&r).unwrap_or_default()
    }

    /// SHA-256 of [`Report::body`], hex.
    pub fn body_digest(&self) -> String {
        use sha2::Digest;
        hex::encode(sha2::Sha256::digest(self.body().as_bytes()))
    }

    /// Whether `hmac` is the HMAC-SHA256 of [`Report::body`] under `key` (compared in
    /// constant time).
    pub fn hmac_verifies(&self, key: &[u8]) -> bool {
        use hmac::Mac;
        let Some(given) = self.hmac.as_deref().and_then(|h| hex::decode(h).ok()) else {
            return false;
        };
        hmac::Hmac::<sha2::Sha256>::new_from_slice(key).is_ok_and(|mut m| {
            m.update(self.body().as_bytes());
            m.verify_slice(&given).is_ok()
        })
    }

    /// HMAC-SHA256 of [`Report::body`] under `key`, hex.
    pub fn body_hmac(&self, key: &[u8]) -> String {
        use hmac::Mac;
        let mut m = hmac::Hmac::<sha2::Sha256>::new_from_slice(key)
            .unwrap_or_else(|_| unreachable!("HMAC accepts keys of any length"));
        m.update(self.body().as_bytes());
        hex::encode(m.finalize().into_bytes())
    }

    /// Set `digest`, and `hmac` under `key` when given.
    pub fn seal(&mut self, key: Option<&[u8]>) {
        self.digest = self.body_digest();
        self.hmac = key.map(|k| self.body_hmac(k));
    }
}

/// The shortest CI key accepted by `--hmac-key` (bytes).
pub const MIN_HMAC_KEY: usize = 32;

/// The CI's secret key for report HMACs: the bytes of `path` (at least [`MIN_HMAC_KEY`],
/// trailing white space removed).
pub fn read_hmac_key(path: &Path) -> crate::Result<Vec<u8>> {
    let text = sei_io::output::read_text(path, 1 << 16).map_err(|e| {
        crate::Error::Input(format!("--hmac-key {}: {e}", sei_io::text::path(path)))
    })?;
    let key = text.trim_end().as_bytes().to_vec();
    if key.len() < MIN_HMAC_KEY {
        return Err(crate::Error::Input(format!(
            "--hmac-key {}: {} bytes; a key has at least {MIN_HMAC_KEY} (e.g. `openssl rand -hex 32`)",
            sei_io::text::path(path),
            key.len()
        )));
    }
    Ok(key)
}

/// `p` as the manifest's directory `base` names it: relative to it when inside it or
/// reached from it, `..` resolved by name (`two-ibr/../ibr/x.json` is `ibr/x.json`), so
/// that shards run in different checkouts name their inputs alike.
fn as_named(base: &Path, p: &Path) -> String {
    use std::path::Component;
    let rel = p.strip_prefix(base).unwrap_or(p);
    let mut out: Vec<Component> = Vec::new();
    for c in rel.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir if matches!(out.last(), Some(Component::Normal(_))) => {
                out.pop();
            }
            c => out.push(c),
        }
    }
    out.iter().collect::<PathBuf>().display().to_string()
}

/// The SHA-256 of every regular file among the manifest's inputs ([`inputs`]), in order,
/// each once (by canonical path), named relative to the manifest's directory.
pub fn input_digests(path: &Path) -> crate::Result<Vec<InputDigest>> {
    let base = path.parent().unwrap_or(Path::new("")).to_path_buf();
    let mut out: Vec<InputDigest> = Vec::new();
    let mut seen: Vec<PathBuf> = Vec::new();
    for p in inputs(path) {
        if p.is_dir() {
            continue;
        }
        let canonical = std::fs::canonicalize(&p).unwrap_or_else(|_| p.clone());
        if seen.contains(&canonical) {
            continue;
        }
        seen.push(canonical);
        let file = as_named(&base, &p);
        let sha256 = sei_fmi::archive::sha256_file(&p)
            .map_err(|e| crate::Error::Input(format!("{}: {e}", sei_io::text::path(&p))))?;
        out.push(InputDigest { file, sha256 });
    }
    Ok(out)
}

/// Every input of the manifest at `path` read once and pinned in memory
/// (`sei_io::pinned`) before anything runs: the manifest, then each file it and its
/// scenarios name, until the set closes (a scenario's own references are read from its
/// pinned bytes). Every check then reads the pinned bytes, whatever happens to the files
/// while black boxes run. With the pins, their digests as [`input_digests`] names them. A
/// named file that does not exist is not pinned: the check that needs it fails on it, and
/// if it appears while the checks run, the digests taken after them differ.
fn pin_inputs(path: &Path) -> crate::Result<(sei_io::pinned::Pins, Vec<InputDigest>)> {
    let base = path.parent().unwrap_or(Path::new("")).to_path_buf();
    let mut pins = sei_io::pinned::Pins::new();
    let limit = sei_io::output::MAX_INPUT_BYTES;
    let err = |p: &Path, e: sei_io::output::ReadError| {
        crate::Error::Input(format!("{}: {e}", sei_io::text::path(p)))
    };
    pins.pin(path, limit).map_err(|e| err(path, e))?;
    loop {
        let mut grew = false;
        for p in inputs(path) {
            if pins.holds(&p) || p.is_dir() || !p.exists() {
                continue;
            }
            pins.pin(&p, limit).map_err(|e| err(&p, e))?;
            grew = true;
        }
        if !grew {
            break;
        }
    }
    let mut digests: Vec<InputDigest> = Vec::new();
    let mut seen: Vec<PathBuf> = Vec::new();
    for p in inputs(path) {
        let Some(bytes) = pins.holds(&p).then(|| sei_io::pinned::get(&p)).flatten() else {
            continue;
        };
        let canonical = std::fs::canonicalize(&p).unwrap_or_else(|_| p.clone());
        if seen.contains(&canonical) {
            continue;
        }
        seen.push(canonical);
        digests.push(InputDigest {
            file: as_named(&base, &p),
            sha256: hex::encode(<sha2::Sha256 as sha2::Digest>::digest(&bytes)),
        });
    }
    Ok((pins, digests))
}

/// The files a manifest names, itself first, with the files its scenarios name: what no
/// output of `validate` may replace or delete.
pub fn inputs(path: &Path) -> Vec<PathBuf> {
    let mut v = vec![path.to_path_buf()];
    let Ok((m, base)) = read_manifest(path) else {
        return v;
    };
    let at = |p: &Path| crate::scenario::resolve(&base, p);
    v.extend(m.trusted_keys.iter().map(|k| at(k)));
    if let Some(d) = &m.trust_dir {
        v.push(at(d));
        if let Ok(rd) = std::fs::read_dir(at(d)) {
            // By name: the file system's order differs between machines.
            let mut files: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
            files.sort();
            v.extend(files);
        }
    }
    for c in &m.certificates {
        v.push(at(&c.file));
        v.extend(c.black_box.iter().map(|b| at(b)));
    }
    v.extend(m.designs.iter().map(|d| at(&d.file)));
    for s in &m.scenarios {
        v.extend(crate::scenario::inputs(&at(&s.file)));
    }
    v
}

/// Reads a manifest and checks that every file it names exists, before anything runs.
pub fn load(path: &Path) -> crate::Result<(Manifest, PathBuf)> {
    read_manifest(path)
}

fn read_manifest(path: &Path) -> crate::Result<(Manifest, PathBuf)> {
    let text = sei_io::output::read_text(path, sei_io::output::MAX_INPUT_BYTES)
        .map_err(|e| crate::Error::Input(format!("{}: {e}", sei_io::text::path(path))))?;
    let m: Manifest = sei_io::json::parse(&text)
        .map_err(|e| crate::Error::Input(format!("{}: {e}", path.display())))?;
    let base = path.parent().unwrap_or(Path::new(".")).to_path_buf();
    let mut missing = Vec::new();
    let mut need = |field: String, p: &Path| {
        if !base.join(p).exists() {
            missing.push(format!(
                "{field}: {} does not exist",
                base.join(p).display()
            ));
        }
    };
    for (i, k) in m.trusted_keys.iter().enumerate() {
        need(format!("trusted_keys[{i}]"), k);
    }
    if let Some(d) = &m.trust_dir {
        need("trust_dir".into(), d);
    }
    if m.trusted_keys.is_empty() && m.trust_dir.is_none() {
        return Err(crate::Error::Input(format!(
            "{}: trusted_keys/trust_dir: no trusted key: no certificate could be accepted",
            path.display()
        )));
    }
    for (i, c) in m.certificates.iter().enumerate() {
        need(format!("certificates[{i}].file"), &c.file);
        if let Some(b) = &c.black_box {
            need(format!("certificates[{i}].black_box"), b);
        }
    }
    for (i, d) in m.designs.iter().enumerate() {
        need(format!("designs[{i}].file"), &d.file);
    }
    for (i, s) in m.scenarios.iter().enumerate() {
        need(format!("scenarios[{i}].file"), &s.file);
    }
    for (i, d) in m.designs.iter().enumerate() {
        if !m.certificates.iter().any(|c| c.name == d.certificate) {
            missing.push(format!(
                "designs[{i}].certificate: no certificate entry is named \"{}\"",
                d.certificate
            ));
        }
    }
    for (i, c) in m.certificates.iter().enumerate() {
        if let Some(j) = m.certificates[..i].iter().position(|o| o.name == c.name) {
            missing.push(format!(
                "certificates[{i}].name: \"{}\" is already the name of certificates[{j}]",
                sei_io::text::safe(&c.name)
            ));
        }
    }
    if m.certificates.is_empty() && m.designs.is_empty() && m.scenarios.is_empty() && !m.allow_empty
    {
        missing.push(
            "certificates/designs/scenarios: the manifest checks nothing; a gate that checks nothing \
             would pass anything (set \"allow_empty\": true if that is meant)"
                .into(),
        );
    }
    if !missing.is_empty() {
        return Err(crate::Error::Input(format!(
            "{}: {}",
            sei_io::text::path(path),
            missing.join("; ")
        )));
    }
    for (field, v, max) in [
        ("probe_tolerance", m.probe_tolerance, 1.0),
        ("max_growth_rate", m.max_growth_rate, 10.0),
    ] {
        if let Some(x) = v {
            if !(x.is_finite() && x >= 0.0 && x <= max) {
                return Err(crate::Error::Input(format!(
                    "{}: {field}: {x:e} must be in [0, {max}] (a gate that tolerates more checks nothing)",
                    sei_io::text::path(path)
                )));
            }
        }
    }
    Ok((m, base))
}

/// Runs every check of a manifest at time `now` (certificate validity), reporting progress
/// through `note`.
pub fn run(
    path: &Path,
    now: OffsetDateTime,
    probe: &crate::probe::ProbeOptions,
    note: &mut dyn FnMut(&Check),
) -> crate::Result<Report> {
    run_partition(path, now, probe, None, note)
}

/// As [`run`], for shard `part` of the manifest's checks ([`crate::partition`]); `None`:
/// the whole manifest (a report without a `partition`).
pub fn run_partition(
    path: &Path,
    now: OffsetDateTime,
    probe: &crate::probe::ProbeOptions,
    shard: Option<crate::partition::Partition>,
    note: &mut dyn FnMut(&Check),
) -> crate::Result<Report> {
    // What the gate judges, read into memory before anything runs (an FMU among the black
    // boxes, say), and the files compared with it after.
    let (pins, before) = pin_inputs(path)?;
    let (m, base) = load(path)?;
    let at = |p: &Path| base.join(p);
    let pubs: Vec<PathBuf> = m.trusted_keys.iter().map(|p| at(p)).collect();
    let dir = m.trust_dir.as_ref().map(|d| at(d));
    let keys = sei_design::trust::load_keys(&pubs, dir.as_deref())
        .map_err(|e| crate::Error::Input(e.to_string()))?;
    let part = shard.unwrap_or(crate::partition::Partition::ALL);
    let mut out = Checks {
        list: Vec::new(),
        note,
        next: 0,
        part,
    };
    let gammas = certificate_checks(&m, &base, &keys, now, &mut out);
    probe_checks(&m, &base, &gammas, probe, &mut out);
    let checked_designs = design_checks(&m, &base, &gammas, &mut out);
    scenario_checks(&m, &base, &checked_designs, &mut out);
    let total = out.next;
    let checks = out.list;
    drop(pins);
    let after = input_digests(path)?;
    if before != after {
        let detail = match before.iter().zip(&after).find(|(b, a)| b != a) {
            Some((b, a)) if a.file == b.file => format!(
                "{}: changed while the checks ran (SHA-256 {} before, {} after)",
                sei_io::text::safe(&b.file),
                b.sha256,
                a.sha256
            ),
            _ => format!(
                "{}: the files it names changed while the checks ran ({} before, {} after)",
                sei_io::text::path(path),
                before.len(),
                after.len()
            ),
        };
        return Err(crate::Error::Input(format!(
            "{detail}: the checks judged files other than the manifest names; no report is written"
        )));
    }
    let mut r = Report {
        manifest: m.name.clone().unwrap_or_else(|| path.display().to_string()),
        passed: checks.iter().all(|c| c.passed),
        total,
        partition: shard.map(|p| p.label()),
        checks,
        files: Vec::new(),
        tool: TOOL.into(),
        at: now
            .format(&time::format_description::well_known::Rfc3339)
            .unwrap_or_default(),
        inputs: before,
        digest: String::new(),
        hmac: None,
    };
    r.seal(None);
    Ok(r)
}

/// The checks of a run so far, each announced to `note` as it is made. Every check of the
/// manifest passes through here in order, numbered by `next`; only the shard's own are kept.
struct Checks<'n> {
    list: Vec<Check>,
    note: &'n mut dyn FnMut(&Check),
    next: usize,
    part: crate::partition::Partition,
}

impl Checks<'_> {
    /// Numbers the next check and keeps it if it is this shard's.
    fn push(&mut self, mut c: Check) {
        c.index = self.next;
        self.next += 1;
        if self.part.owns(c.index) {
            (self.note)(&c);
            self.list.push(c);
        }
    }

    /// Numbers the next check without making it (another shard's).
    fn skip(&mut self) {
        self.next += 1;
    }
}

/// Per certificate, its γ and SHA-256 if it verified.
type Gammas = Vec<(String, Option<(f64, String)>)>;

fn gamma_of(gammas: &Gammas, name: &str) -> Option<(f64, String)> {
    gammas
        .iter()
        .find(|g| g.0 == name)
        .and_then(|g| g.1.clone())
}

/// 1. Every certificate against the trusted keys.
fn certificate_checks(
    m: &Manifest,
    base: &Path,
    keys: &[sei_cert::PublicKey],
    now: OffsetDateTime,
    out: &mut Checks<'_>,
) -> Gammas {
    let at = |p: &Path| base.join(p);
    let mut gammas: Gammas = Vec::new();
    for c in &m.certificates {
        let t0 = std::time::Instant::now();
        let r = sei_design::trust::verify_certificate(&at(&c.file), keys, now);
        let (passed, detail, g) = match r {
            Ok(t) => (
                true,
                format!(
                    "genuine: issuer {}, product \"{}\", gamma = {} ohm, key {}",
                    t.provenance.issuer,
                    t.provenance.product,
                    t.provenance.gamma,
                    t.provenance.key_id
                ),
                Some((t.gamma, t.provenance.sha256.clone())),
            ),
            Err(e) => (false, format!("refused: {e}"), None),
        };
        gammas.push((c.name.clone(), g));
        out.push(Check {
            index: 0,
            kind: "certificate".into(),
            name: c.name.clone(),
            passed,
            detail,
            seconds: t0.elapsed().as_secs_f64(),
        });
    }
    gammas
}

/// The gain probe of a black box: an FMU through its d-q port (the overrides set its
/// variables), or a parameter file (the overrides change its parameters).
fn probe_black_box(
    bb: &Path,
    overrides: &serde_json::Map<String, serde_json::Value>,
    probe: &crate::probe::ProbeOptions,
) -> crate::Result<crate::probe::ProbeResult> {
    if !crate::probe_fmu::is_fmu(bb) {
        return crate::build::ibr_from_file(bb, overrides)
            .and_then(|model| crate::probe::probe(&model, probe));
    }
    let set = overrides
        .iter()
        .map(|(k, v)| match v {
            serde_json::Value::Number(x) => {
                x.as_f64().map(|x| (k.clone(), vec![x])).ok_or_else(|| {
                    crate::Error::Input(format!("black_box_overrides.{k}: not a finite number"))
                })
            }
            serde_json::Value::Bool(b) => Ok((k.clone(), vec![if *b { 1.0 } else { 0.0 }])),
            _ => Err(crate::Error::Input(format!(
                "black_box_overrides.{k}: an FMU variable takes a number or a boolean"
            ))),
        })
        .collect::<crate::Result<Vec<_>>>()?;
    let req = sei_fmi::port::PortRequest {
        set,
        ..Default::default()
    };
    let worker =
        sei_fmi::Worker::this_program().map_err(|e| crate::Error::Computation(e.to_string()))?;
    let options = sei_fmi::Options {
        timeout: std::time::Duration::from_secs(300),
        ..sei_fmi::Options::default()
    };
    crate::probe_fmu::probe_fmu(bb, &req, probe, worker, options)
}

/// 2. The black-box gain probes against their certificates' γ.
///
/// This shard's run on every core and are reported in order.
fn probe_checks(
    m: &Manifest,
    base: &Path,
    gammas: &Gammas,
    probe: &crate::probe::ProbeOptions,
    out: &mut Checks<'_>,
) {
    let tol = m.probe_tolerance.unwrap_or(0.02);
    let first = out.next;
    let boxed: Vec<(&CertEntry, &PathBuf)> = m
        .certificates
        .iter()
        .filter_map(|c| c.black_box.as_ref().map(|bb| (c, bb)))
        .collect();
    let owned: Vec<&(&CertEntry, &PathBuf)> = boxed
        .iter()
        .enumerate()
        .filter(|(i, _)| out.part.owns(first + i))
        .map(|(_, e)| e)
        .collect();
    let mut results = parallel_map(&owned, &|&&(c, bb)| {
        probe_entry(base, gammas, probe, tol, c, bb)
    })
    .into_iter();
    for (i, (c, _)) in boxed.iter().enumerate() {
        if !out.part.owns(first + i) {
            out.skip();
            continue;
        }
        let check = results.next().flatten().unwrap_or_else(|| Check {
            index: 0,
            kind: "gain-probe".into(),
            name: c.name.clone(),
            passed: false,
            detail: "internal error: the check's thread panicked (please report it)".into(),
            seconds: 0.0,
        });
        out.push(check);
    }
}

/// One gain-probe check.
fn probe_entry(
    base: &Path,
    gammas: &Gammas,
    probe: &crate::probe::ProbeOptions,
    tol: f64,
    c: &CertEntry,
    bb: &Path,
) -> Check {
    let at = base.join(bb);
    let t0 = std::time::Instant::now();
    let (passed, detail) = match gamma_of(gammas, &c.name) {
        None => (
            false,
            "not probed: its certificate was refused, so there is no γ to compare with".into(),
        ),
        Some((g, _)) => {
            match probe_black_box(&at, &c.black_box_overrides, probe).map_err(|e| e.to_string()) {
                Err(e) => (false, format!("probe failed: {}: {e}", at.display())),
                Ok(r) => {
                    let ok = r.gamma_max <= g * (1.0 + tol);
                    (
                    ok,
                    format!(
                        "probe gamma_max = {:.4} ohm at {:.1} rad/s vs certified {g} ohm: {} (tolerance {:.1}%, amplitude effect {:.1e})",
                        r.gamma_max,
                        r.peak_rad_s,
                        if ok {
                            "consistent".to_string()
                        } else {
                            format!("CONTRADICTED, {:.1}% above", 100.0 * (r.gamma_max / g - 1.0))
                        },
                        100.0 * tol,
                        r.amplitude_effect
                    ),
                )
                }
            }
        }
    };
    Check {
        index: 0,
        kind: "gain-probe".into(),
        name: c.name.clone(),
        passed,
        detail,
        seconds: t0.elapsed().as_secs_f64(),
    }
}

/// 3. The designs against their certificates; the canonical paths of those that pass.
fn design_checks(m: &Manifest, base: &Path, gammas: &Gammas, out: &mut Checks<'_>) -> Vec<PathBuf> {
    let at = |p: &Path| base.join(p);
    let mut checked_designs: Vec<PathBuf> = Vec::new();
    for d in &m.designs {
        let t0 = std::time::Instant::now();
        let name = d.file.display().to_string();
        let (passed, detail) = match (
            sei_io::output::read_text(&at(&d.file), sei_io::output::MAX_INPUT_BYTES)
                .map_err(|e| e.to_string())
                .and_then(|t| {
                    sei_design::design_file::DesignFile::parse(&t).map_err(|e| e.to_string())
                }),
            gamma_of(gammas, &d.certificate),
        ) {
            (Err(e), _) => (false, format!("unreadable design: {e}")),
            (_, None) => (
                false,
                format!("its certificate \"{}\" was refused", d.certificate),
            ),
            (Ok(df), Some((g, sha))) => design_check(&df, g, &sha),
        };
        if passed {
            if let Ok(c) = std::fs::canonicalize(at(&d.file)) {
                checked_designs.push(c);
            }
        }
        out.push(Check {
            index: 0,
            kind: "design".into(),
            name,
            passed,
            detail,
            seconds: t0.elapsed().as_secs_f64(),
        });
    }
    checked_designs
}

/// 4. The scenarios, simulated: this shard's on every core, reported in order.
fn scenario_checks(m: &Manifest, base: &Path, checked_designs: &[PathBuf], out: &mut Checks<'_>) {
    let first = out.next;
    let owned: Vec<&ScenarioEntry> = (m.scenarios.iter().enumerate())
        .filter(|(i, _)| out.part.owns(first + i))
        .map(|(_, s)| s)
        .collect();
    let mut results =
        parallel_map(&owned, &|s| scenario_entry(m, base, checked_designs, s)).into_iter();
    for (i, s) in m.scenarios.iter().enumerate() {
        if !out.part.owns(first + i) {
            out.skip();
            continue;
        }
        let c = results.next().flatten().unwrap_or_else(|| Check {
            index: 0,
            kind: "scenario".into(),
            name: s.file.display().to_string(),
            passed: false,
            detail: "internal error: the check's thread panicked (please report it)".into(),
            seconds: 0.0,
        });
        out.push(c);
    }
}

/// `f` of every item on every core (rayon), in the items' order; `None` where `f`
/// panicked (that item alone).
fn parallel_map<T: Sync, R: Send>(items: &[T], f: &(dyn Fn(&T) -> R + Sync)) -> Vec<Option<R>> {
    use rayon::prelude::*;
    items
        .par_iter()
        .map(|item| std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| f(item))).ok())
        .collect()
}

/// One scenario check.
fn scenario_entry(
    m: &Manifest,
    base: &Path,
    checked_designs: &[PathBuf],
    s: &ScenarioEntry,
) -> Check {
    let at = |p: &Path| base.join(p);
    let max_growth = m.max_growth_rate.unwrap_or(0.05);
    let t0 = std::time::Instant::now();
    let name = match s.mode {
        SimMode::Dq => s.file.display().to_string(),
        SimMode::Emt => format!("{} (EMT, switching)", s.file.display()),
        SimMode::EmtAverage => format!("{} (EMT, averaged)", s.file.display()),
    };
    let unchecked = if m.allow_unchecked_seis {
        Vec::new()
    } else {
        unchecked_seis(&at(&s.file), checked_designs)
    };
    let (passed, detail) = if !unchecked.is_empty() {
        (
            false,
            format!(
                "SEIs not made from a design this manifest checks: {} (list their design files under \"designs\", or set \"allow_unchecked_seis\": true)",
                unchecked.join(", ")
            ),
        )
    } else {
        match scenario_check(&at(&s.file), s.mode, max_growth) {
            Ok(x) => x,
            Err(crate::Error::Limit(e)) => (false, format!("refused before it ran: {e}")),
            Err(e) => (false, e.to_string()),
        }
    };
    Check {
        index: 0,
        kind: "scenario".into(),
        name,
        passed,
        detail,
        seconds: t0.elapsed().as_secs_f64(),
    }
}

/// The SEIs of a scenario that are not made from one of `checked` (canonical paths of the
/// designs that passed): inline parameters, or another design file.
fn unchecked_seis(path: &Path, checked: &[PathBuf]) -> Vec<String> {
    let Ok(text) = sei_io::output::read_text(path, sei_io::output::MAX_INPUT_BYTES) else {
        return Vec::new(); // the scenario check reports the unreadable file
    };
    let Ok(sc) = crate::scenario::parse(&text) else {
        return Vec::new();
    };
    let base = path.parent().unwrap_or(Path::new("."));
    sc.ibrs
        .iter()
        .filter_map(|ibr| {
            let z = ibr.sei.as_ref()?;
            let tied = z.design.as_ref().is_some_and(|d| {
                std::fs::canonicalize(crate::scenario::resolve(base, d))
                    .is_ok_and(|c| checked.contains(&c))
            });
            (!tied).then(|| sei_io::text::safe(&ibr.name).into_owned())
        })
        .collect()
}

/// A design holds for a certificate: it was made from that very certificate (its SHA-256),
/// for its γ, and α, β, κ satisfy Lemma 2 at that γ with the σ the design claims.
fn design_check(df: &sei_design::design_file::DesignFile, gamma: f64, sha: &str) -> (bool, String) {
    if df.certificate.sha256 != sha {
        return (
            false,
            format!(
                "made from another certificate (sha256 {} ≠ {sha})",
                df.certificate.sha256
            ),
        );
    }
    let c = sei_design::constraints::check(gamma, df.alpha, df.beta, df.kappa);
    if !c.feasible {
        return (
            false,
            format!(
                "violates Lemma 2 at gamma = {gamma}: {}",
                c.failing.join(", ")
            ),
        );
    }
    let sigma = c.sigma.unwrap_or(0.0);
    if sigma < df.sigma * (1.0 - 1e-9) {
        return (
            false,
            format!("claims sigma = {} but Lemma 2 gives {sigma}", df.sigma),
        );
    }
    (
        true,
        format!(
            "Lemma 2 holds at gamma = {gamma}: alpha = {}, beta = {}, kappa = {}, sigma = {sigma:.6} S",
            df.alpha, df.beta, df.kappa
        ),
    )
}

/// A scenario is stable at every stage: every eigenvalue (but the angle references) in the
/// open left half-plane, and no envelope growing faster than `max_growth` in the simulated
/// run (d-q or EMT).
fn scenario_check(
    path: &Path,
    mode: SimMode,
    max_growth: f64,
) -> Result<(bool, String), crate::Error> {
    let sys = crate::load(path)?;
    crate::budget::Budget::default()
        .check_states(sys.nstates())
        .map_err(crate::Error::Limit)?;
    let output_step = crate::sim::SimOptions::for_system(&sys).output_step;
    let emt_step = match mode {
        SimMode::Dq => None,
        _ => Some(crate::emt::step(&sys, None)?),
    };
    crate::budget::Budget::default()
        .check(&crate::budget::estimate(&sys, output_step, emt_step))
        .map_err(crate::Error::Limit)?;
    let (s, failure) = match mode {
        SimMode::Dq => {
            let tr = crate::sim::simulate(
                &sys,
                &crate::sim::SimOptions::for_system(&sys),
                &mut crate::sim::quiet,
            )?;
            (crate::output::summary(&sys, &tr)?, tr.failure)
        }
        SimMode::Emt | SimMode::EmtAverage => {
            let opts = crate::emt::EmtOptions {
                converter: if mode == SimMode::Emt {
                    crate::emt::Converter::Switching
                } else {
                    crate::emt::Converter::Average
                },
                output_step: crate::sim::SimOptions::for_system(&sys).output_step,
                ..Default::default()
            };
            let mut tr = crate::emt::simulate(&sys, &opts, &mut crate::sim::quiet)?;
            (crate::emt::summarise(&sys, &mut tr)?.0, tr.failure)
        }
    };
    if let Some(f) = &failure {
        return Ok((false, format!("the simulation stopped early: {f}")));
    }
    let mut bad = Vec::new();
    for st in &s.stages {
        if !st.stable {
            bad.push(format!(
                "stage [{}, {}] s {} ({})",
                st.t_start,
                st.t_end,
                match st.max_real_eig {
                    Some(_) => "small-signal unstable",
                    None => "unstable",
                },
                st.basis()
            ));
        }
        for e in &st.envelopes {
            if let Some(g) = e.growth_rate {
                if g > max_growth {
                    bad.push(format!(
                        "stage [{}, {}] s: {} current envelope grows at {g:+.3}/s",
                        st.t_start, st.t_end, e.ibr
                    ));
                }
            }
        }
    }
    let worst = s
        .stages
        .iter()
        .filter_map(|st| st.max_real_eig)
        .fold(f64::NEG_INFINITY, f64::max);
    let basis = match worst.is_finite() {
        true => format!("max Re λ = {worst:+.4}/s"),
        false => "verdicts from the waveforms".into(),
    };
    Ok(if bad.is_empty() {
        (
            true,
            format!(
                "stable at all {} stages ({basis}, no envelope growth above {max_growth}/s)",
                s.stages.len()
            ),
        )
    } else {
        (false, bad.join("; "))
    })
}

/// The report as JUnit XML: one test suite, one test case per check, failures with their
/// reason.
pub fn junit(r: &Report) -> String {
    let failures = r.checks.iter().filter(|c| !c.passed).count();
    let total: f64 = r.checks.iter().map(|c| c.seconds).sum();
    let mut s = format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<testsuites>\n  <testsuite name=\"{}\" tests=\"{}\" failures=\"{failures}\" errors=\"0\" time=\"{total:.3}\">\n",
        sei_io::text::xml(&r.manifest),
        r.checks.len()
    );
    s.push_str("    <properties>\n");
    let mut prop = |name: &str, value: &str| {
        s.push_str(&format!(
            "      <property name=\"{}\" value=\"{}\"/>\n",
            sei_io::text::xml(name),
            sei_io::text::xml(value)
        ))
    };
    prop("tool", &r.tool);
    prop("at", &r.at);
    prop("digest", &r.digest);
    if let Some(h) = &r.hmac {
        prop("hmac", h);
    }
    for d in &r.inputs {
        prop(&format!("sha256:{}", d.file), &d.sha256);
    }
    s.push_str("    </properties>\n");
    for c in &r.checks {
        s.push_str(&format!(
            "    <testcase classname=\"{}\" name=\"{}\" time=\"{:.3}\">",
            sei_io::text::xml(&c.kind),
            sei_io::text::xml(&c.name),
            c.seconds
        ));
        if c.passed {
            s.push_str(&format!(
                "<system-out>{}</system-out>",
                sei_io::text::xml(&c.detail)
            ));
        } else {
            s.push_str(&format!(
                "<failure message=\"{}\"/>",
                sei_io::text::xml(&c.detail)
            ));
        }
        s.push_str("</testcase>\n");
    }
    s.push_str("  </testsuite>\n</testsuites>\n");
    s
}
