//! Seeded mutation fuzzing of every parser at the trust boundary.
//!
//! Each [`Target`] is one file format with the code that reads it (and, where cheap, the
//! computation its content feeds: the H∞ norm of a small model, the assembly of a
//! scenario). Its seeds are the committed files of `specs/` and `tests/data/` that are of
//! that format. [`run`] derives `cases` inputs per target from the seeds by random edits
//! (bytes flipped, inserted, deleted, duplicated; numbers replaced by extreme values; a
//! member duplicated; the text truncated), feeds each to the target, and checks the
//! invariant: the target returns (an acceptance or a refusal), it does not panic, and it
//! does not take longer than [`Config::deadline`]. The generator is ChaCha8 from a fixed
//! seed, so a failure is reproduced by the same command.
//!
//! cargo-fuzz would be the natural harness, but it needs a nightly toolchain, which the
//! project's CI does not have; this harness runs on stable in `cargo test`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// One file format and the code that reads it. `check` returns `Ok` on acceptance and
/// `Err` with the refusal; either is fine, a panic or a hang is not.
pub struct Target {
    /// Name of the format.
    pub name: &'static str,
    /// Seed files, relative to the repository root.
    pub seeds: &'static [&'static str],
    /// Reads one input.
    pub check: fn(&str, &Path) -> Result<(), String>,
}

/// How many inputs and how long each may take.
#[derive(Clone, Copy, Debug)]
pub struct Config {
    /// Inputs per target.
    pub cases: usize,
    /// Seed of the generator.
    pub seed: u64,
    /// Longest time one input may take.
    pub deadline: Duration,
}

/// What one target's pass found.
#[derive(Debug)]
pub struct Outcome {
    /// The target's name.
    pub name: &'static str,
    /// Inputs run.
    pub inputs: usize,
    /// Inputs accepted (the rest were refused).
    pub accepted: usize,
    /// Inputs that panicked, with the input.
    pub panics: Vec<String>,
    /// The slowest input's time.
    pub slowest: Duration,
}

const EXTREMES: &[&str] = &[
    "1e308",
    "-1e308",
    "1e-320",
    "0",
    "-0",
    "1e400",
    "NaN",
    "Infinity",
    "18446744073709551616",
    "-1",
    "1e100",
    "1e-100",
    "\"1\"",
    "null",
    "[]",
    "{}",
    "true",
];

/// A random JSON value: extreme numbers, hostile strings, empty or nested containers.
fn random_value(rng: &mut ChaCha8Rng, depth: u32) -> serde_json::Value {
    use serde_json::Value;
    const STRINGS: &[&str] = &[
        "",
        "A,1",
        "x\nvalid: forged",
        "\u{1b}[31m",
        "../../etc/passwd",
        "kohm",
        "1e5",
        "NaN",
        "gfl",
        "gfm",
        "\u{202e}evil",
    ];
    match rng.random_range(0..8) {
        0 => Value::Null,
        1 => Value::Bool(rng.random()),
        2 => serde_json::Number::from_f64(
            [
                0.0, -0.0, 1e308, -1e308, 5e-324, 1e-100, 1e100, 1.0, -1.0, 1e9,
            ][rng.random_range(0..10)],
        )
        .map_or(Value::Null, Value::Number),
        3 => Value::from(rng.random::<i64>()),
        4 => Value::String(STRINGS[rng.random_range(0..STRINGS.len())].into()),
        5 if depth < 3 => Value::Array(
            (0..rng.random_range(0..4))
                .map(|_| random_value(rng, depth + 1))
                .collect(),
        ),
        6 if depth < 3 => Value::Object(
            (0..rng.random_range(0..3))
                .map(|k| (format!("k{k}"), random_value(rng, depth + 1)))
                .collect(),
        ),
        _ => Value::Array(Vec::new()),
    }
}

/// Replaces (or removes) one random node of a JSON document, keeping the rest valid.
fn mutate_structure(v: &mut serde_json::Value, rng: &mut ChaCha8Rng) {
    use serde_json::Value;
    let descend = rng.random_range(0..4) != 0;
    match v {
        Value::Object(m) if !m.is_empty() && descend => {
            let keys: Vec<String> = m.keys().cloned().collect();
            let k = &keys[rng.random_range(0..keys.len())];
            if rng.random_range(0..6) == 0 {
                m.remove(k);
            } else if let Some(c) = m.get_mut(k) {
                mutate_structure(c, rng);
            }
        }
        Value::Array(a) if !a.is_empty() && descend => {
            let i = rng.random_range(0..a.len());
            match rng.random_range(0..6) {
                0 => {
                    a.remove(i);
                }
                1 => {
                    let c = a[i].clone();
                    a.push(c);
                }
                _ => mutate_structure(&mut a[i], rng),
            }
        }
        _ => *v = random_value(rng, 0),
    }
}

/// One random edit of `text`.
pub fn mutate(text: &str, rng: &mut ChaCha8Rng) -> String {
    let mut b = text.as_bytes().to_vec();
    let n = b.len().max(1);
    if rng.random_range(0..2) == 0 {
        if let Ok(mut v) = serde_json::from_str::<serde_json::Value>(text) {
            mutate_structure(&mut v, rng);
            return v.to_string();
        }
    }
    match rng.random_range(0..8) {
        0 => {
            let i = rng.random_range(0..n);
            if i < b.len() {
                b[i] ^= 1 << rng.random_range(0..8);
            }
        }
        1 => {
            let i = rng.random_range(0..=b.len());
            let c = *b"{}[],:\"\\0123456789.eE-\n \x00\xff"
                .get(rng.random_range(0..26))
                .unwrap_or(&b'x');
            b.insert(i, c);
        }
        2 => {
            let i = rng.random_range(0..n).min(b.len());
            let j = (i + rng.random_range(1..16)).min(b.len());
            b.drain(i..j);
        }
        3 => {
            let i = rng.random_range(0..n).min(b.len());
            let j = (i + rng.random_range(1..64)).min(b.len());
            let piece = b[i..j].to_vec();
            let k = rng.random_range(0..=b.len());
            b.splice(k..k, piece);
        }
        4 => {
            // Replace a number with an extreme value.
            let s = String::from_utf8_lossy(&b).into_owned();
            let starts: Vec<usize> = s
                .char_indices()
                .filter(|(i, c)| {
                    (c.is_ascii_digit() || *c == '-')
                        && !s[..*i].ends_with(|p: char| p.is_ascii_alphanumeric() || p == '.')
                })
                .map(|(i, _)| i)
                .collect();
            if let Some(&i) = starts.get(rng.random_range(0..starts.len().max(1))) {
                let end = s[i + 1..]
                    .find(|c: char| {
                        !(c.is_ascii_alphanumeric() || c == '.' || c == '-' || c == '+')
                    })
                    .map_or(s.len(), |e| i + 1 + e);
                let x = EXTREMES[rng.random_range(0..EXTREMES.len())];
                return format!("{}{x}{}", &s[..i], &s[end..]);
            }
        }
        5 => {
            // Duplicate a member: copy `"name": value` right after an opening brace.
            let s = String::from_utf8_lossy(&b).into_owned();
            if let (Some(i), Some(q)) = (s.find('{'), s.find("\":")) {
                let k0 = s[..q].rfind('"').unwrap_or(0);
                let v_end = s[q..].find([',', '}']).map_or(s.len(), |e| q + e);
                let member = &s[k0..v_end];
                if !member.is_empty() && i < k0 {
                    return format!("{}{member},{}", &s[..=i], &s[i + 1..]);
                }
            }
        }
        6 => {
            let k = rng.random_range(0..=b.len());
            b.truncate(k);
        }
        _ => {
            // Deep nesting.
            let d = rng.random_range(1..300);
            let i = rng.random_range(0..=b.len());
            let open = vec![b'['; d];
            b.splice(i..i, open);
        }
    }
    String::from_utf8_lossy(&b).into_owned()
}

/// Runs `cfg.cases` inputs through `t`, each on a worker thread watched by a deadline.
pub fn run(t: &Target, root: &Path, cfg: &Config) -> Result<Outcome, String> {
    let seeds: Vec<(String, PathBuf)> = t
        .seeds
        .iter()
        .map(|p| {
            let path = root.join(p);
            std::fs::read_to_string(&path)
                .map(|s| (s, path.clone()))
                .map_err(|e| format!("seed {}: {e}", path.display()))
        })
        .collect::<Result<_, _>>()?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ t.name.len() as u64);
    let mut out = Outcome {
        name: t.name,
        inputs: 0,
        accepted: 0,
        panics: Vec::new(),
        slowest: Duration::ZERO,
    };
    let (tx_in, rx_in) = mpsc::channel::<(String, PathBuf)>();
    let (tx_out, rx_out) = mpsc::channel::<(Result<(), String>, Duration)>();
    let check = t.check;
    std::thread::spawn(move || {
        std::panic::set_hook(Box::new(|_| {}));
        for (input, base) in rx_in {
            let t0 = Instant::now();
            let r = std::panic::catch_unwind(|| check(&input, &base))
                .unwrap_or_else(|_| Err("\u{0}panic".into()));
            if tx_out.send((r, t0.elapsed())).is_err() {
                return;
            }
        }
    });
    for k in 0..cfg.cases {
        let (seed, base) = &seeds[k % seeds.len()];
        let mut input = seed.clone();
        for _ in 0..rng.random_range(1..4) {
            input = mutate(&input, &mut rng);
        }
        tx_in
            .send((input.clone(), base.clone()))
            .map_err(|_| "the worker thread ended".to_string())?;
        match rx_out.recv_timeout(cfg.deadline) {
            Ok((r, dt)) => {
                out.inputs += 1;
                out.slowest = out.slowest.max(dt);
                match r {
                    Ok(()) => out.accepted += 1,
                    Err(e) if e == "\u{0}panic" => out.panics.push(input),
                    Err(_) => {}
                }
            }
            Err(_) => {
                return Err(format!(
                    "{}: an input took longer than {:?} (a hang); it is:\n{input}",
                    t.name, cfg.deadline
                ))
            }
        }
    }
    Ok(out)
}

fn trusted() -> Vec<sei_cert::PublicKey> {
    let text = include_str!("../../../specs/validate/two-ibr/example-manufacturer.pub");
    sei_cert::PublicKey::from_file_text(text)
        .into_iter()
        .collect()
}

fn now() -> time::OffsetDateTime {
    time::macros::datetime!(2027-01-01 00:00 UTC)
}

fn certificate(text: &str, _: &Path) -> Result<(), String> {
    sei_cert::verify(text, &trusted(), now())
        .map(|_| ())
        .map_err(|e| e.to_string())
}

fn public_key(text: &str, _: &Path) -> Result<(), String> {
    sei_cert::PublicKey::from_file_text(text)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

fn secret_key(text: &str, _: &Path) -> Result<(), String> {
    sei_cert::SecretKey::from_file_text(text)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

fn design(text: &str, _: &Path) -> Result<(), String> {
    sei_design::design_file::DesignFile::parse(text)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

fn model(text: &str, _: &Path) -> Result<(), String> {
    let models = sei_numerics::model_file::parse_models(text, 16).map_err(|e| e.to_string())?;
    for m in &models {
        sei_numerics::hinf_norm(&m.sys, &Default::default()).map_err(|e| e.to_string())?;
    }
    Ok(())
}

fn ibr(text: &str, _: &Path) -> Result<(), String> {
    let p = sei_ibr::parse_ibr(text).map_err(|e| e.to_string())?;
    sei_ibr::linear_model(&p)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

fn scenario(text: &str, base: &Path) -> Result<(), String> {
    let sc = grid_sim::scenario::parse(text).map_err(|e| e.to_string())?;
    grid_sim::model::System::build(&sc, base.parent().unwrap_or(Path::new(".")))
        .map(|_| ())
        .map_err(|e| e.to_string())
}

fn network(text: &str, _: &Path) -> Result<(), String> {
    let n = sei_design::network::parse(text).map_err(|e| e.to_string())?;
    sei_design::network::passivity_index(&n)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

fn manifest(text: &str, base: &Path) -> Result<(), String> {
    // The manifest is read from a file beside the seed, so its relative paths resolve.
    let dir = base.parent().unwrap_or(Path::new("."));
    let tmp = tempfile_in(dir, text)?;
    let r = grid_sim::validate::load(&tmp)
        .map(|_| ())
        .map_err(|e| e.to_string());
    let _ = std::fs::remove_file(&tmp);
    r
}

fn fmu_description(text: &str, _: &Path) -> Result<(), String> {
    sei_fmi::description::parse(Path::new("fuzz.fmu"), text)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

fn opening(text: &str, _: &Path) -> Result<(), String> {
    let payload: sei_cert::Payload = serde_json::from_value(
        serde_json::from_str::<serde_json::Value>(include_str!(
            "../../../specs/validate/two-ibr/ibr1.cert.json"
        ))
        .map_err(|e| e.to_string())?["payload"]
            .clone(),
    )
    .map_err(|e| e.to_string())?;
    gain_cert::issue::audit(Path::new("opening.json"), text, &payload, &[])
        .map(|_| ())
        .map_err(|e| e.to_string())
}

fn tempfile_in(dir: &Path, text: &str) -> Result<PathBuf, String> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static N: AtomicU64 = AtomicU64::new(0);
    let p = dir.join(format!(
        ".sei-fuzz-{}-{}.json",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::write(&p, text).map_err(|e| e.to_string())?;
    Ok(p)
}

/// Every parser at the trust boundary, with its seeds.
pub const TARGETS: &[Target] = &[
    Target {
        name: "certificate",
        seeds: &[
            "specs/validate/two-ibr/ibr1.cert.json",
            "specs/validate/two-ibr/ibr2.cert.json",
        ],
        check: certificate,
    },
    Target {
        name: "public key",
        seeds: &["specs/validate/two-ibr/example-manufacturer.pub"],
        check: public_key,
    },
    Target {
        name: "secret key",
        seeds: &["tests/data/fuzz/example.key.json"],
        check: secret_key,
    },
    Target {
        name: "opening",
        seeds: &["tests/data/fuzz/example.opening.json"],
        check: opening,
    },
    Target {
        name: "design",
        seeds: &["specs/validate/two-ibr/ibr1.design.json"],
        check: design,
    },
    Target {
        name: "model",
        seeds: &["tests/data/fuzz/small.model.json"],
        check: model,
    },
    Target {
        name: "IBR parameters",
        seeds: &["specs/ibr/gfm-pogaku.json", "specs/ibr/gfl-paper.json"],
        check: ibr,
    },
    Target {
        name: "scenario",
        seeds: &[
            "specs/scenarios/two-ibr.json",
            "specs/scenarios/gfm-gfl.json",
        ],
        check: scenario,
    },
    Target {
        name: "network",
        seeds: &["specs/networks/two-ibr.json"],
        check: network,
    },
    Target {
        name: "FMU model description",
        seeds: &[
            "tests/data/fuzz/dq-port.fmi3.xml",
            "crates/fmu-testkit/c/faulty.xml",
        ],
        check: fmu_description,
    },
    Target {
        name: "manifest",
        seeds: &["specs/validate/two-ibr.json"],
        check: manifest,
    },
];
