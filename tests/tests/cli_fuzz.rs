//! Random command lines for the three tools, from a seeded generator: every one ends with
//! a code of the documented table (0–6) within a deadline, never a signal, a panic
//! message or a hang. Outputs go to a scratch directory; the key, the model and the
//! opening there must survive every command.

use rand::{Rng, SeedableRng};
use std::path::Path;
use std::time::Duration;

const CASES_PER_TOOL: usize = 300;

fn words(dir: &Path, root: &Path) -> Vec<String> {
    let r = |p: &str| root.join(p).display().to_string();
    let d = |p: &str| dir.join(p).display().to_string();
    vec![
        d("keys/acme.key"),
        d("keys/acme.pub"),
        d("keys"),
        d("m.json"),
        d("c.json"),
        d("c.opening.json"),
        d("d.json"),
        d("new.json"),
        d("out"),
        d("nowhere/x.json"),
        r("specs/ibr/gfm-pogaku.json"),
        r("specs/ibr/gfl-paper.json"),
        r("specs/scenarios/two-ibr.json"),
        r("specs/validate/two-ibr.json"),
        r("specs/networks/two-ibr.json"),
        r("tests/data/fuzz/small.model.json"),
        r("specs/validate/two-ibr/ibr1.cert.json"),
        r("specs/validate/two-ibr/ibr1.design.json"),
        "-1".into(),
        "0".into(),
        "1e-12".into(),
        "1e308".into(),
        "NaN".into(),
        "inf".into(),
        "-0.5".into(),
        "0.3".into(),
        "2030-01-01".into(),
        "x\n\u{1b}[2J".into(),
        "".into(),
        "--force".into(),
        "--json".into(),
        "kiv=600".into(),
        "min-effort".into(),
        "emt".into(),
    ]
}

/// Each tool's subcommands and the flags each takes (a wrong flag now and then as well).
/// A subcommand and its flags.
type Sub = (&'static str, &'static [&'static str]);

const FLAGS: &[(&str, &[Sub])] = &[
    (
        "gain-cert",
        &[
            ("keygen", &["--out", "--name"]),
            ("model", &["--ibr", "--out"]),
            ("gain", &["--model", "--tol", "--max-states", "--json"]),
            (
                "certify",
                &[
                    "--model",
                    "--key",
                    "--product",
                    "--out",
                    "--opening",
                    "--expires",
                    "--issued-at",
                    "--tol",
                    "--force",
                ],
            ),
            ("verify", &["--cert", "--pub", "--trust", "--at", "--json"]),
            ("inspect", &["--cert"]),
            ("check-sei", &["--model", "--design", "--json"]),
            ("audit", &["--cert", "--opening", "--model", "--pub"]),
        ],
    ),
    (
        "sei-design",
        &[
            (
                "check",
                &["--gamma", "--alpha", "--beta", "--kappa", "--json"],
            ),
            (
                "design",
                &[
                    "--cert",
                    "--pub",
                    "--trust",
                    "--sigma",
                    "--objective",
                    "--margin",
                    "--out",
                    "--out-dir",
                    "--force",
                    "--fleet",
                    "--at",
                ],
            ),
            (
                "tradeoff",
                &[
                    "--cert", "--pub", "--margin", "--points", "--svg", "--force", "--at",
                ],
            ),
            ("network", &["--network", "--json"]),
        ],
    ),
    (
        "grid-sim",
        &[
            ("eig", &["--at", "--json"]),
            (
                "run",
                &[
                    "--out",
                    "--output-step",
                    "--rtol",
                    "--atol",
                    "--mode",
                    "--step",
                    "--force",
                    "--max-memory",
                ],
            ),
            ("validate", &["--out", "--at", "--json", "--force"]),
            (
                "reproduce",
                &["--out", "--output-step", "--mode", "--force"],
            ),
        ],
    ),
];

const SWITCHES: &[&str] = &["--json", "--force"];

#[test]
fn random_command_lines_end_with_a_documented_code() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    sei_e2e::ok(
        "gain-cert",
        &["keygen", "--out", &p("keys"), "--name", "acme"],
    );
    sei_e2e::ok(
        "gain-cert",
        &[
            "model",
            "--ibr",
            &root.join("specs/ibr/gfm-pogaku.json").display().to_string(),
            "--out",
            &p("m.json"),
        ],
    );
    sei_e2e::ok(
        "gain-cert",
        &[
            "certify",
            "--model",
            &p("m.json"),
            "--key",
            &p("keys/acme.key"),
            "--product",
            "P",
            "--out",
            &p("c.json"),
        ],
    );
    let secrets: Vec<(String, Vec<u8>)> = ["keys/acme.key", "m.json", "c.opening.json"]
        .iter()
        .map(|n| (p(n), std::fs::read(p(n)).unwrap()))
        .collect();
    let vocab = words(dir.path(), &root);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0xc11);
    let mut counts = [0usize; 7];
    for (tool, subs) in FLAGS {
        for _ in 0..CASES_PER_TOOL {
            let (sub, flags) = subs[rng.random_range(0..subs.len())];
            let mut args: Vec<String> = vec![sub.to_string()];
            if *tool == "grid-sim" && args[0] == "reproduce" {
                args.push(["two-ibr", "nope", "ten-ibr"][rng.random_range(0..3)].into());
            }
            if *tool == "grid-sim"
                && ["eig", "run", "validate"].contains(&sub)
                && rng.random_range(0..8) != 0
            {
                args.push(vocab[rng.random_range(0..vocab.len())].clone());
            }
            // Most flags of the subcommand, in random order, with random values.
            for f in flags.iter() {
                if rng.random_range(0..5) == 0 {
                    continue;
                }
                args.push(f.to_string());
                if SWITCHES.contains(f) {
                    continue;
                }
                let pick = |v: &[&str], rng: &mut rand_chacha::ChaCha8Rng| {
                    v[rng.random_range(0..v.len())].to_string()
                };
                let numeric = [
                    "--tol",
                    "--max-states",
                    "--sigma",
                    "--alpha",
                    "--beta",
                    "--kappa",
                    "--gamma",
                    "--margin",
                    "--points",
                    "--output-step",
                    "--rtol",
                    "--atol",
                    "--step",
                    "--max-memory",
                ];
                let v = if rng.random_range(0..10) == 0 {
                    vocab[rng.random_range(0..vocab.len())].clone()
                } else if numeric.contains(f) || (*f == "--at" && sub == "eig") {
                    pick(
                        &[
                            "-1", "0", "1e-12", "1e-9", "1e308", "NaN", "inf", "-0.5", "0.3", "3",
                            "21", "1.67", "0.36", "0.00045", "4.43", "1000000",
                        ],
                        &mut rng,
                    )
                } else if ["--at", "--expires", "--issued-at", "--now"].contains(f) {
                    pick(
                        &[
                            "2030-01-01",
                            "2020-01-01",
                            "2026-06-01T00:00:00Z",
                            "yesterday",
                            "9999-12-31",
                        ],
                        &mut rng,
                    )
                } else if *f == "--mode" {
                    pick(&["dq", "emt", "spice"], &mut rng)
                } else if *f == "--objective" {
                    pick(&["paper", "min-effort", "max"], &mut rng)
                } else if *f == "--name" {
                    pick(
                        &["acme", "acme2", ".hidden", "a/b", "x\n\u{1b}[2J"],
                        &mut rng,
                    )
                } else if *f == "--product" {
                    pick(&["ACME GFM-10", "", "x\n\u{1b}[2J"], &mut rng)
                } else {
                    vocab[rng.random_range(0..vocab.len())].clone()
                };
                args.push(v);
            }
            if *tool == "grid-sim" && ["run", "reproduce"].contains(&args[0].as_str()) {
                // Keep every run cheap: refused by the step limit if nothing else refuses it.
                args.extend(["--max-steps".into(), "1".into()]);
            }
            let argv: Vec<&str> = args.iter().map(String::as_str).collect();
            let (code, err) =
                sei_e2e::run_within(tool, &argv, Some(dir.path()), Duration::from_secs(60));
            let code = code.unwrap_or_else(|| panic!("{tool} {args:?}: killed by a signal: {err}"));
            assert!(
                (0..=6).contains(&code),
                "{tool} {args:?}: exit {code}: {err}"
            );
            assert!(!err.contains("panicked"), "{tool} {args:?}: {err}");
            assert!(
                !err.contains('\u{1b}'),
                "{tool} {args:?}: raw escape in: {err}"
            );
            counts[code as usize] += 1;
            for (path, bytes) in &secrets {
                assert_eq!(
                    &std::fs::read(path).unwrap(),
                    bytes,
                    "{tool} {args:?} changed {path}"
                );
            }
        }
    }
    println!(
        "cli fuzz: {} command lines, by exit code {counts:?}",
        3 * CASES_PER_TOOL
    );
}
