//! `grid-sim sweep`: the empirical test of Theorem 1 at scale. A base scenario defines a
//! family of networks; M members are drawn from it (topologies and switching sequences,
//! seeded), and each member's every stage gets an eigenvalue verdict, with the SEIs the
//! scenario gives and with none.
//!
//! ## The family of a base scenario
//! The microgrids are the base's islands at t = 0 (buses joined by lines closed at t = 0);
//! the ties are the lines open at t = 0 between two microgrids; the switching sequence is
//! the base's events that close a tie. Member i draws, from a ChaCha8 generator seeded with
//! `seed` on stream i (so a member does not depend on M or on the shard that evaluates it):
//! - in each microgrid, its internal lines rewired: a random recursive tree over the
//!   microgrid's buses in a random order (bus k joins a uniformly drawn earlier bus), the
//!   lines beyond n − 1 as chords between unconnected pairs; each internal line's r drawn
//!   in [`crate::generate::LINE_R`] Ω and X/R in [`crate::generate::LINE_XR`] at ω₀ (the
//!   span of the seed's two line types);
//! - each tie's two ends: a uniformly drawn bus of each microgrid it joins (its impedance
//!   is kept: the breaker's line);
//! - the switching sequence: the tie-closing events keep their times, and which tie each
//!   closes is a random permutation.
//!
//! Inverters, loads, SEIs and every other event are the base's.
//!
//! ## Verdict
//! Per stage (t = 0 and each event time), [`crate::analysis::verdict`]: the equilibrium of
//! that stage's topology and the largest real part of its eigenvalues, angle references
//! excluded. A member is stable when every stage is; a member whose equilibrium or
//! eigenvalues fail is counted as failed (with the reason), never as stable.

use crate::analysis::Verdict;
use crate::partition::Partition;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The format tag of a sweep report.
pub const FORMAT: &str = "sei-sweep/1";
/// Default number of members.
pub const DEFAULT_MEMBERS: usize = 1000;
/// Default seed.
pub const DEFAULT_SEED: u64 = 1;
/// Most members of one sweep (a report holds about 200 bytes per member).
pub const MAX_MEMBERS: usize = 1_000_000;

/// A family of networks drawn from a base scenario.
pub struct Family {
    /// The base scenario, its relative paths made absolute.
    base: Value,
    /// Bus indices of each microgrid, and the indices of its internal lines.
    microgrids: Vec<(Vec<usize>, Vec<usize>)>,
    /// Tie lines: (line index, microgrid of `from`, microgrid of `to`).
    ties: Vec<(usize, usize, usize)>,
    /// Events that close a tie.
    tie_events: Vec<usize>,
    /// Every file the base refers to, read once.
    files: BTreeMap<PathBuf, String>,
    /// The base's ω₀ (for X/R).
    omega_0: f64,
    /// The base has at least one SEI.
    has_seis: bool,
    /// States of the base system (all members have the same).
    pub states: usize,
    /// Stages of every member.
    pub stages: usize,
    /// SHA-256 of the base scenario's bytes (hex).
    pub sha256: String,
}

fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    hex::encode(sha2::Sha256::digest(bytes))
}

fn input(m: impl Into<String>) -> crate::Error {
    crate::Error::Input(m.into())
}

fn str_of<'a>(v: &'a Value, field: &str) -> crate::Result<&'a str> {
    v.get(field)
        .and_then(Value::as_str)
        .ok_or_else(|| input(format!("{field}: missing")))
}

impl Family {
    /// Reads a base scenario (validated as `grid-sim run` would) and finds its microgrids,
    /// ties and tie events.
    pub fn load(path: &Path) -> crate::Result<Family> {
        let sys = crate::load(path)?;
        let at = sei_io::text::path(path);
        // Members are judged by their d-q eigenvalues (and `--simulate-worst` runs the d-q
        // mode): refused up front, before any member runs.
        if let Some(e) = sys.dq_refusal() {
            return Err(e.context(&at));
        }
        if sys.start_flat {
            return Err(crate::Error::Usage(format!(
                "{at}: simulation.start: \"flat\" is the EMT mode's start; a sweep judges its members by their d-q eigenvalues"
            )));
        }
        let text = sei_io::output::read_text(path, sei_io::output::MAX_INPUT_BYTES)
            .map_err(|e| input(format!("{at}: {e}")))?;
        let mut base = sei_io::json::value(&text).map_err(|e| input(format!("{at}: {e}")))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut files = BTreeMap::new();
        absolutise(&mut base, dir, &mut files)?;
        let bus_names: Vec<String> = sys.buses.iter().map(|b| b.name.clone()).collect();
        let topo0 = sys.topology_at(0.0);
        let islands = sys.islands(&topo0);
        let mut mg_of = vec![0; bus_names.len()];
        for (m, isl) in islands.iter().enumerate() {
            for &b in isl {
                mg_of[b] = m;
            }
        }
        let mut microgrids: Vec<(Vec<usize>, Vec<usize>)> = islands
            .iter()
            .map(|isl| (isl.clone(), Vec::new()))
            .collect();
        let mut ties = Vec::new();
        for (j, l) in sys.lines.iter().enumerate() {
            let (a, b) = (mg_of[l.from], mg_of[l.to]);
            if l.closed0 {
                microgrids[a].1.push(j);
            } else if a != b {
                ties.push((j, a, b));
            }
        }
        let tie_names: Vec<&str> = ties
            .iter()
            .map(|&(j, _, _)| sys.lines[j].name.as_str())
            .collect();
        let events = base
            .get("events")
            .and_then(Value::as_array)
            .cloned()
            .unwrap_or_default();
        let tie_events = events
            .iter()
            .enumerate()
            .filter(|(_, e)| {
                e.get("close")
                    .and_then(Value::as_str)
                    .is_some_and(|n| tie_names.contains(&n))
            })
            .map(|(k, _)| k)
            .collect();
        Ok(Family {
            base,
            microgrids,
            ties,
            tie_events,
            files,
            omega_0: sys.omega_0,
            has_seis: sys.ibrs.iter().any(|i| i.sei.is_some()),
            states: sys.nstates(),
            stages: sys.stage_times().len(),
            sha256: sha256_hex(text.as_bytes()),
        })
    }

    /// Member `index` of the family drawn with `seed` (a scenario, paths absolute).
    pub fn member(&self, seed: u64, index: usize) -> crate::Result<Value> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(index as u64);
        let mut v = self.base.clone();
        let bus_names: Vec<String> = v["buses"]
            .as_array()
            .map(|b| {
                b.iter()
                    .map(|x| str_of(x, "name").map(str::to_string))
                    .collect::<crate::Result<Vec<_>>>()
            })
            .transpose()?
            .unwrap_or_default();
        let lines = v["lines"]
            .as_array_mut()
            .ok_or_else(|| input("lines: missing"))?;
        for (buses, internal) in &self.microgrids {
            let mut order = buses.clone();
            order.shuffle(&mut rng);
            let mut edges: Vec<(usize, usize)> = (1..order.len())
                .map(|k| (order[k], order[rng.random_range(0..k)]))
                .collect();
            while edges.len() < internal.len() {
                let free: Vec<(usize, usize)> = buses
                    .iter()
                    .flat_map(|&a| buses.iter().map(move |&b| (a, b)))
                    .filter(|&(a, b)| a < b && !edges.iter().any(|&e| e == (a, b) || e == (b, a)))
                    .collect();
                match free.as_slice() {
                    [] => {
                        let e = edges[rng.random_range(0..edges.len())];
                        edges.push(e); // a complete microgrid: a parallel line
                    }
                    f => edges.push(f[rng.random_range(0..f.len())]),
                }
            }
            for (&j, &(a, b)) in internal.iter().zip(&edges) {
                let (lo, hi) = crate::generate::LINE_R;
                let r = rng.random_range(lo..hi);
                let (lo, hi) = crate::generate::LINE_XR;
                let xr = rng.random_range(lo..hi);
                let l = &mut lines[j];
                l["from"] = Value::from(bus_names[a].clone());
                l["to"] = Value::from(bus_names[b].clone());
                l["r"] = Value::from(r);
                l["l"] = Value::from(r * xr / self.omega_0);
            }
        }
        for &(j, a, b) in &self.ties {
            let ends = [a, b].map(|m| {
                let buses = &self.microgrids[m].0;
                buses[rng.random_range(0..buses.len())]
            });
            lines[j]["from"] = Value::from(bus_names[ends[0]].clone());
            lines[j]["to"] = Value::from(bus_names[ends[1]].clone());
        }
        let events = v["events"].as_array_mut();
        if let Some(events) = events {
            let mut closes: Vec<Value> = self
                .tie_events
                .iter()
                .map(|&k| events[k]["close"].clone())
                .collect();
            closes.shuffle(&mut rng);
            for (&k, c) in self.tie_events.iter().zip(closes) {
                events[k]["close"] = c;
            }
        }
        let name = v
            .get("name")
            .and_then(Value::as_str)
            .unwrap_or("scenario")
            .to_string();
        v["name"] = Value::from(format!("{name} member {index}"));
        v["description"] = Value::from(format!(
            "Member {index} of `grid-sim sweep` on {name} with seed {seed} \
             (topology and switching sequence drawn as docs/sweep.md says)."
        ));
        Ok(v)
    }

    /// The system of a scenario value of this family, its files read from memory.
    fn system(&self, v: &Value) -> crate::Result<crate::model::System> {
        let text = serde_json::to_string(v)
            .map_err(|e| crate::Error::Computation(format!("member: {e}")))?;
        let sc = crate::scenario::parse(&text)?;
        let read = |p: &Path| {
            self.files
                .get(p)
                .cloned()
                .ok_or_else(|| std::io::Error::other("not a file of the base scenario"))
        };
        crate::model::System::build_with(&sc, Path::new("/"), &read)
    }

    /// Evaluates member `index`: its verdicts with the base's SEIs (when it has any) and
    /// without any.
    pub fn evaluate(&self, seed: u64, index: usize) -> Member {
        let outcome = |v: crate::Result<Value>| -> Outcome {
            match v
                .and_then(|v| self.system(&v))
                .and_then(|s| stage_verdicts(&s))
            {
                Ok(stages) => Outcome::of(stages),
                Err(e) => Outcome::failed(e.to_string()),
            }
        };
        let (with_seis, without_seis) = match self.member(seed, index) {
            Ok(v) => {
                let mut bare = v.clone();
                strip_seis(&mut bare);
                (self.has_seis.then(|| outcome(Ok(v))), outcome(Ok(bare)))
            }
            Err(e) => {
                let o = Outcome::failed(e.to_string());
                (self.has_seis.then(|| o.clone()), o)
            }
        };
        Member {
            index,
            with_seis,
            without_seis,
        }
    }

    /// Member `index` as a scenario file (`member-I.json`) and the files it names, to be
    /// written side by side (`input-HASH-NAME`, HASH the first 8 hex digits of the file's
    /// SHA-256), so that it runs anywhere: (file name, bytes, Unix mode) of each. A copy is
    /// mode 0600 when its source is readable by its owner only (no group or other bits),
    /// 0644 otherwise: a copy never exposes a protected file.
    pub fn member_files(
        &self,
        seed: u64,
        index: usize,
    ) -> crate::Result<Vec<(String, Vec<u8>, u32)>> {
        let mut v = self.member(seed, index)?;
        let mut out = Vec::new();
        let mut names: BTreeMap<PathBuf, String> = BTreeMap::new();
        let mut relink = |p: &mut Value| -> crate::Result<()> {
            let Some(abs) = p.as_str().map(PathBuf::from) else {
                return Ok(());
            };
            let name = match names.get(&abs) {
                Some(n) => n.clone(),
                None => {
                    let stem = abs
                        .file_name()
                        .map_or("file.json".into(), |n| n.to_string_lossy().into_owned());
                    let text = self.files.get(&abs).ok_or_else(|| {
                        crate::Error::Computation(format!("{}: not read", abs.display()))
                    })?;
                    let n = format!("input-{}-{stem}", &sha256_hex(text.as_bytes())[..8]);
                    out.push((n.clone(), text.clone().into_bytes(), copy_mode(&abs)));
                    names.insert(abs, n.clone());
                    n
                }
            };
            *p = Value::from(name);
            Ok(())
        };
        let mut fmus: BTreeMap<PathBuf, String> = BTreeMap::new();
        let mut copies = Vec::new();
        for ibr in v["ibrs"].as_array_mut().into_iter().flatten() {
            relink(&mut ibr["params"])?;
            if let Some(d) = ibr.get_mut("sei").and_then(|s| s.get_mut("design")) {
                relink(d)?;
            }
            // An FMU is copied beside the member as it is.
            if let Some(abs) = ibr.get("fmu").and_then(|f| f.as_str()).map(PathBuf::from) {
                let name = match fmus.get(&abs) {
                    Some(n) => n.clone(),
                    None => {
                        let at = sei_io::text::path(&abs);
                        let len = std::fs::metadata(&abs)
                            .map_err(|e| input(format!("{at}: {e}")))?
                            .len();
                        if len > MAX_FMU_COPY {
                            return Err(input(format!(
                                "{at}: {len} bytes, more than the {MAX_FMU_COPY} a member's files copy"
                            )));
                        }
                        let bytes = std::fs::read(&abs).map_err(|e| input(format!("{at}: {e}")))?;
                        let stem = abs
                            .file_name()
                            .map_or("inverter.fmu".into(), |n| n.to_string_lossy().into_owned());
                        let n = format!("input-{}-{stem}", &sha256_hex(&bytes)[..8]);
                        copies.push((n.clone(), bytes, copy_mode(&abs)));
                        fmus.insert(abs, n.clone());
                        n
                    }
                };
                ibr["fmu"] = Value::from(name);
            }
        }
        out.extend(copies);
        let text = sei_io::text::json(&v) + "\n";
        out.insert(
            0,
            (format!("member-{index}.json"), text.into_bytes(), 0o644),
        );
        Ok(out)
    }
}

/// The mode of a copy of `source`: 0600 when the source has no group or other permission
/// bits (or its mode cannot be read now), 0644 otherwise.
fn copy_mode(source: &Path) -> u32 {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        match std::fs::metadata(source) {
            Ok(m) if m.permissions().mode() & 0o077 != 0 => 0o644,
            _ => 0o600,
        }
    }
    #[cfg(not(unix))]
    {
        let _ = source;
        0o644
    }
}

/// Makes the scenario's file references absolute (against `dir`) and reads each file once.
fn absolutise(
    v: &mut Value,
    dir: &Path,
    files: &mut BTreeMap<PathBuf, String>,
) -> crate::Result<()> {
    let mut fix = |p: &mut Value| -> crate::Result<()> {
        let Some(s) = p.as_str() else { return Ok(()) };
        let abs = std::path::absolute(crate::scenario::resolve(dir, Path::new(s)))
            .map_err(|e| input(format!("{s}: {e}")))?;
        if !files.contains_key(&abs) {
            let text = sei_io::output::read_text(&abs, sei_io::output::MAX_INPUT_BYTES)
                .map_err(|e| input(format!("{}: {e}", sei_io::text::path(&abs))))?;
            files.insert(abs.clone(), text);
        }
        *p = Value::from(abs.to_string_lossy().into_owned());
        Ok(())
    };
    for ibr in v["ibrs"].as_array_mut().into_iter().flatten() {
        fix(&mut ibr["params"])?;
        if let Some(d) = ibr.get_mut("sei").and_then(|s| s.get_mut("design")) {
            fix(d)?;
        }
        // An FMU is opened by path (each member starts its own workers): made absolute only.
        if let Some(s) = ibr.get("fmu").and_then(|f| f.as_str()).map(String::from) {
            let abs = std::path::absolute(crate::scenario::resolve(dir, Path::new(&s)))
                .map_err(|e| input(format!("{s}: {e}")))?;
            ibr["fmu"] = Value::from(abs.to_string_lossy().into_owned());
        }
    }
    Ok(())
}

/// Largest FMU a member's files copy (bytes).
const MAX_FMU_COPY: u64 = 1 << 30;

/// Removes every SEI of a scenario value.
pub fn strip_seis(v: &mut Value) {
    for ibr in v["ibrs"].as_array_mut().into_iter().flatten() {
        if let Some(o) = ibr.as_object_mut() {
            o.remove("sei");
        }
    }
}

/// The verdict of every stage of a system: (stage start time, verdict). The SEI
/// references are solved once (at each SEI's arming time) for all stages.
pub fn stage_verdicts(sys: &crate::model::System) -> crate::Result<Vec<(f64, Verdict)>> {
    let refs = crate::analysis::SeiRefs::of(sys)?;
    sys.stage_times()
        .into_iter()
        .map(|t| {
            crate::analysis::verdict_with(sys, t, &refs.at(sys, t))
                .map(|v| (t, v))
                .map_err(|e| e.context(format!("stage at t = {t} s")))
        })
        .collect()
}

/// One variant of a member: its stages' largest real parts, or why it failed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Outcome {
    /// Every stage's largest real part is negative (`None`: the analysis failed).
    pub stable: Option<bool>,
    /// Largest real part over the stages (1/s).
    pub max_real_eig: Option<f64>,
    /// Damping ratio of the rightmost eigenvalue of the worst stage.
    pub damping: Option<f64>,
    /// Largest real part per stage, in stage order.
    pub stages: Vec<f64>,
    /// Why the analysis failed.
    pub error: Option<String>,
}

impl Outcome {
    /// Whether a (read) outcome is one the sweep could have written: an analysed one's
    /// verdict, worst real part and damping follow from its `stages` (`n_stages` of them),
    /// a failed one has only its reason.
    fn consistent(&self, n_stages: usize) -> Result<(), String> {
        match (&self.error, self.stable) {
            (Some(_), None) => {
                if self.max_real_eig.is_some() || self.damping.is_some() || !self.stages.is_empty()
                {
                    return Err("a failed outcome carries a verdict".into());
                }
                Ok(())
            }
            (None, Some(stable)) => {
                if self.stages.len() != n_stages {
                    return Err(format!(
                        "{} stages, the family's members have {n_stages}",
                        self.stages.len()
                    ));
                }
                let worst = self
                    .stages
                    .iter()
                    .copied()
                    .fold(f64::NEG_INFINITY, f64::max);
                if self.max_real_eig != Some(worst) {
                    return Err("max_real_eig is not the largest of its stages".into());
                }
                if stable != self.stages.iter().all(|&m| m < 0.0) {
                    return Err("stable does not follow from its stages".into());
                }
                if !self.damping.is_some_and(|d| (-1.0..=1.0).contains(&d)) {
                    return Err("damping must be a ratio in [-1, 1]".into());
                }
                Ok(())
            }
            _ => Err("an outcome is either stable/unstable or failed with its error".into()),
        }
    }

    fn of(stages: Vec<(f64, Verdict)>) -> Outcome {
        let worst = stages
            .iter()
            .map(|(_, v)| v)
            .max_by(|a, b| a.max_real_eig.total_cmp(&b.max_real_eig));
        Outcome {
            stable: Some(stages.iter().all(|(_, v)| v.max_real_eig < 0.0)),
            max_real_eig: worst.map(|v| v.max_real_eig),
            damping: worst.map(|v| v.damping),
            stages: stages.iter().map(|(_, v)| v.max_real_eig).collect(),
            error: None,
        }
    }

    fn failed(e: String) -> Outcome {
        Outcome {
            stable: None,
            max_real_eig: None,
            damping: None,
            stages: Vec::new(),
            error: Some(e),
        }
    }
}

/// One member's verdicts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Member {
    pub index: usize,
    /// With the base's SEIs (`None` when it has none).
    pub with_seis: Option<Outcome>,
    /// With every SEI removed.
    pub without_seis: Outcome,
}

/// The count of one variant over the members.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tally {
    pub evaluated: usize,
    pub stable: usize,
    pub unstable: usize,
    pub failed: usize,
    /// stable / evaluated.
    pub stable_fraction: f64,
    /// The largest real part over all members and stages, and its member.
    pub worst_max_real_eig: Option<f64>,
    pub worst_member: Option<usize>,
    /// The smallest damping ratio of a member's dominant eigenvalue.
    pub least_damping: Option<f64>,
}

impl Tally {
    fn of<'a>(outcomes: impl Iterator<Item = (usize, &'a Outcome)>) -> Tally {
        let mut t = Tally {
            evaluated: 0,
            stable: 0,
            unstable: 0,
            failed: 0,
            stable_fraction: 0.0,
            worst_max_real_eig: None,
            worst_member: None,
            least_damping: None,
        };
        for (i, o) in outcomes {
            t.evaluated += 1;
            match o.stable {
                Some(true) => t.stable += 1,
                Some(false) => t.unstable += 1,
                None => t.failed += 1,
            }
            if let Some(m) = o.max_real_eig {
                if t.worst_max_real_eig.is_none_or(|w| m > w) {
                    t.worst_max_real_eig = Some(m);
                    t.worst_member = Some(i);
                }
            }
            if let Some(d) = o.damping {
                t.least_damping = Some(t.least_damping.map_or(d, |l: f64| l.min(d)));
            }
        }
        t.stable_fraction = if t.evaluated > 0 {
            t.stable as f64 / t.evaluated as f64
        } else {
            0.0
        };
        t
    }
}

/// Both variants' counts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Summary {
    pub with_seis: Option<Tally>,
    pub without_seis: Tally,
}

impl Summary {
    /// The counts over `members`.
    pub fn of(members: &[Member]) -> Summary {
        let with: Vec<(usize, &Outcome)> = members
            .iter()
            .filter_map(|m| m.with_seis.as_ref().map(|o| (m.index, o)))
            .collect();
        Summary {
            with_seis: (!with.is_empty()).then(|| Tally::of(with.into_iter())),
            without_seis: Tally::of(members.iter().map(|m| (m.index, &m.without_seis))),
        }
    }
}

/// A sweep's report (`DIR/sweep.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Report {
    pub format: String,
    /// The base scenario as given, and the SHA-256 of its bytes.
    pub base: String,
    pub base_sha256: String,
    pub seed: u64,
    /// Members of the whole sweep (a shard evaluates those it owns).
    pub members: usize,
    /// `K/N` for a shard's report.
    pub partition: Option<String>,
    pub states: usize,
    /// Stages of every member (t = 0 and each distinct event time).
    pub stages: usize,
    pub summary: Summary,
    pub results: Vec<Member>,
    /// The time-domain check of the worst member (`--simulate-worst`).
    pub time_domain: Option<TimeDomain>,
    /// The files written beside the report (the output policy's list).
    pub files: Vec<String>,
}

/// Envelope growth above which a simulated stage counts as growing (1/s): `validate`'s
/// default `max_growth_rate`.
pub const MAX_GROWTH_RATE: f64 = 0.05;

/// A member simulated in the d-q model over the base's `t_end`: its current envelopes per
/// stage (`docs/scenario.md`, "Time-domain simulation").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeDomain {
    pub member: usize,
    pub with_seis: bool,
    /// Largest envelope growth rate over the stages and inverters (1/s); `None` when no
    /// stage is long enough to fit one.
    pub max_growth_rate: Option<f64>,
    /// No envelope grows faster than [`MAX_GROWTH_RATE`] and the run completed.
    pub stable: bool,
    /// Why the run stopped early, if it did.
    pub failure: Option<String>,
}

impl Family {
    /// Simulates member `index` (with the base's SEIs or without any) in the d-q model.
    pub fn simulate(&self, seed: u64, index: usize, with_seis: bool) -> crate::Result<TimeDomain> {
        let mut v = self.member(seed, index)?;
        if !with_seis {
            strip_seis(&mut v);
        }
        let sys = self.system(&v)?;
        let opts = crate::sim::SimOptions::for_system(&sys);
        crate::budget::Budget::default()
            .check(&crate::budget::estimate(&sys, opts.output_step, None))
            .map_err(crate::Error::Limit)?;
        let tr = crate::sim::simulate(&sys, &opts, &mut crate::sim::quiet)?;
        let summary = crate::output::summary(&sys, &tr)?;
        let max_growth_rate = summary
            .stages
            .iter()
            .flat_map(|st| st.envelopes.iter().filter_map(|e| e.growth_rate))
            .reduce(f64::max);
        Ok(TimeDomain {
            member: index,
            with_seis,
            max_growth_rate,
            stable: tr.failure.is_none() && max_growth_rate.is_none_or(|g| g <= MAX_GROWTH_RATE),
            failure: tr.failure,
        })
    }
}

/// The members a sweep (or its shard) evaluates.
pub fn owned(members: usize, part: Option<Partition>) -> Vec<usize> {
    (0..members)
        .filter(|&i| part.is_none_or(|p| p.owns(i)))
        .collect()
}

/// Evaluates `indices` on every core (rayon), calling `tick` after each member; a panic in
/// one member is that member's failure ("internal error"), not the sweep's.
pub fn evaluate_all(
    family: &Family,
    seed: u64,
    indices: &[usize],
    tick: &(dyn Fn() + Sync),
) -> Vec<Member> {
    use rayon::prelude::*;
    indices
        .par_iter()
        .map(|&i| {
            let m =
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| family.evaluate(seed, i)))
                    .unwrap_or_else(|_| Member {
                        index: i,
                        with_seis: family
                            .has_seis
                            .then(|| Outcome::failed("internal error".into())),
                        without_seis: Outcome::failed("internal error".into()),
                    });
            tick();
            m
        })
        .collect()
}

/// The sweep of `members` members (or the shard `part` of it) of `family` drawn with
/// `seed`; `base` is how the report names the base scenario.
pub fn run(
    family: &Family,
    base: &str,
    seed: u64,
    members: usize,
    part: Option<Partition>,
    tick: &(dyn Fn() + Sync),
) -> crate::Result<Report> {
    sei_io::limit::check(
        "sweep members",
        members as f64,
        MAX_MEMBERS as f64,
        "members",
        "sweep fewer members, or shard the sweep with --partition K/N on several machines",
    )?;
    let results = evaluate_all(family, seed, &owned(members, part), tick);
    Ok(Report {
        format: FORMAT.into(),
        base: base.into(),
        base_sha256: family.sha256.clone(),
        seed,
        members,
        partition: part.map(|p| p.label()),
        states: family.states,
        stages: family.stages,
        summary: Summary::of(&results),
        results,
        time_domain: None,
        files: Vec::new(),
    })
}

/// Parses a sweep report strictly.
pub fn parse_report(text: &str) -> Result<Report, sei_io::json::JsonError> {
    let r: Report = sei_io::json::parse_object(text)?;
    if r.members > MAX_MEMBERS {
        return Err(sei_io::json::JsonError::field(
            "members",
            format!("{} is above the limit of {MAX_MEMBERS} members", r.members),
        ));
    }
    if r.format != FORMAT {
        return Err(sei_io::json::JsonError::field(
            "format",
            format!(
                "is \"{}\", expected \"{FORMAT}\"",
                sei_io::text::safe(&r.format)
            ),
        ));
    }
    Ok(r)
}

/// The whole sweep's report from its shards' (each shard 1/N … N/N exactly once, the
/// same base, seed and size, every member exactly once). `names[i]` names report i.
pub fn merge(reports: &[Report], names: &[String]) -> crate::Result<Report> {
    let bad = |i: usize, m: String| crate::Error::Input(format!("{}: {m}", names[i]));
    let first = reports
        .first()
        .ok_or_else(|| crate::Error::Usage("merge: give the shards' report files".into()))?;
    let n = reports.len();
    let parts = crate::partition::shards(
        &reports
            .iter()
            .map(|r| r.partition.as_deref())
            .collect::<Vec<_>>(),
        names,
    )?;
    // With SEIs or not: the same for every member of every shard.
    let want_with = reports
        .iter()
        .find_map(|r| r.results.first())
        .map(|m| m.with_seis.is_some());
    for (i, (r, &p)) in reports.iter().zip(&parts).enumerate() {
        if (&r.base_sha256, r.seed, r.members, r.states, r.stages)
            != (
                &first.base_sha256,
                first.seed,
                first.members,
                first.states,
                first.stages,
            )
        {
            return Err(bad(
                i,
                format!(
                    "a sweep of another base, seed or size than {}: base SHA-256 {}, seed {}, {} members, {} states, {} stages against {}, {}, {}, {}, {}",
                    names[0], sei_io::text::safe(&r.base_sha256), r.seed, r.members, r.states,
                    r.stages, sei_io::text::safe(&first.base_sha256), first.seed, first.members,
                    first.states, first.stages
                ),
            ));
        }
        let want = owned(r.members, Some(p));
        let got: Vec<usize> = r.results.iter().map(|m| m.index).collect();
        if got != want {
            return Err(bad(
                i,
                format!(
                    "results: shard {} must hold members {} in order, it holds {} members",
                    p.label(),
                    match want.as_slice() {
                        [] => "none".to_string(),
                        [a] => a.to_string(),
                        [a, .., b] => format!("{a}, … {b} (every {n}th)"),
                    },
                    got.len()
                ),
            ));
        }
        if r.summary != Summary::of(&r.results) {
            return Err(bad(i, "summary: does not count its results".into()));
        }
        for m in &r.results {
            if want_with.is_some_and(|w| w != m.with_seis.is_some()) {
                return Err(bad(
                    i,
                    format!(
                        "results: member {} has other variants than the rest",
                        m.index
                    ),
                ));
            }
            let variants = [m.with_seis.as_ref(), Some(&m.without_seis)];
            for o in variants.into_iter().flatten() {
                o.consistent(r.stages)
                    .map_err(|e| bad(i, format!("results: member {}: {e}", m.index)))?;
            }
        }
        if let Some(t) = &r.time_domain {
            if t.member >= r.members {
                return Err(bad(
                    i,
                    format!("time_domain.member: {} is not a member", t.member),
                ));
            }
        }
    }
    let mut results: Vec<Member> = reports.iter().flat_map(|r| r.results.clone()).collect();
    results.sort_by_key(|m| m.index);
    Ok(Report {
        partition: None,
        summary: Summary::of(&results),
        results,
        time_domain: None,
        ..first.clone()
    })
}

/// `members.csv`: one row per member.
pub fn csv(r: &Report) -> String {
    let mut out = String::from(
        "member,stable_with_seis,max_real_eig_with_seis,stable_without_seis,max_real_eig_without_seis,error\n",
    );
    let cell = |o: Option<&Outcome>| match o {
        None => ",".to_string(),
        Some(o) => format!(
            "{},{}",
            o.stable.map_or(String::new(), |s| s.to_string()),
            o.max_real_eig.map_or(String::new(), |m| format!("{m:.9e}"))
        ),
    };
    for m in &r.results {
        let err = m
            .with_seis
            .as_ref()
            .and_then(|o| o.error.clone())
            .or_else(|| m.without_seis.error.clone())
            .unwrap_or_default();
        out.push_str(&format!(
            "{},{},{},{}\n",
            m.index,
            cell(m.with_seis.as_ref()),
            cell(Some(&m.without_seis)),
            sei_io::text::csv_field(&err)
        ));
    }
    out
}

/// The histogram figure (SVG): members by their largest real part, with SEIs (blue) and
/// without (orange, dashed outline), the stability boundary at 0.
pub fn histogram_svg(r: &Report) -> crate::Result<String> {
    use plotters::prelude::*;
    let with: Vec<f64> = r
        .results
        .iter()
        .filter_map(|m| m.with_seis.as_ref().and_then(|o| o.max_real_eig))
        .collect();
    let without: Vec<f64> = r
        .results
        .iter()
        .filter_map(|m| m.without_seis.max_real_eig)
        .collect();
    let all = with.iter().chain(&without);
    let (lo, hi) = all.fold((0.0f64, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
    let pad = ((hi - lo) * 0.05).max(0.1);
    let (lo, hi) = (lo - pad, hi + pad);
    const BINS: usize = 60;
    let w = (hi - lo) / BINS as f64;
    let count = |xs: &[f64]| {
        let mut c = vec![0usize; BINS];
        for &x in xs {
            c[(((x - lo) / w) as usize).min(BINS - 1)] += 1;
        }
        c
    };
    let (cw, cwo) = (count(&with), count(&without));
    let ymax = cw.iter().chain(&cwo).copied().max().unwrap_or(1).max(1) as f64 * 1.1;
    let err = |e: &dyn std::fmt::Display| crate::Error::Computation(format!("histogram: {e}"));
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (900, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let mut c = ChartBuilder::on(&root)
            .caption(
                format!(
                    "{}: {} members, largest Re λ over the stages",
                    sei_io::text::safe(&r.base),
                    r.results.len()
                ),
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(lo..hi, 0.0..ymax)
            .map_err(|e| err(&e))?;
        c.configure_mesh()
            .x_desc("largest Re λ (1/s)")
            .y_desc("members")
            .draw()
            .map_err(|e| err(&e))?;
        let bars = |counts: &[usize], colour: RGBColor, filled: bool| {
            counts
                .iter()
                .enumerate()
                .filter(|(_, &n)| n > 0)
                .map(|(k, &n)| {
                    let x0 = lo + k as f64 * w;
                    let style = if filled {
                        colour.mix(0.5).filled()
                    } else {
                        colour.stroke_width(2)
                    };
                    Rectangle::new([(x0, 0.0), (x0 + w, n as f64)], style)
                })
                .collect::<Vec<_>>()
        };
        if !with.is_empty() {
            c.draw_series(bars(&cw, BLUE, true))
                .map_err(|e| err(&e))?
                .label("with SEIs")
                .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 16, y + 5)], BLUE.filled()));
        }
        c.draw_series(bars(&cwo, crate::plots::COMPARED, false))
            .map_err(|e| err(&e))?
            .label("without SEIs")
            .legend(|(x, y)| {
                Rectangle::new(
                    [(x, y - 5), (x + 16, y + 5)],
                    crate::plots::COMPARED.stroke_width(2),
                )
            });
        c.draw_series(std::iter::once(PathElement::new(
            vec![(0.0, 0.0), (0.0, ymax)],
            BLACK.stroke_width(1),
        )))
        .map_err(|e| err(&e))?;
        c.configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE)
            .draw()
            .map_err(|e| err(&e))?;
        root.present().map_err(|e| err(&e))?;
    }
    Ok(out)
}
