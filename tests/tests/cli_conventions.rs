//! One command-line convention for the three tools: help text on every argument, `--json`
//! on every command that reports something, `--force` wherever an existing output may be
//! replaced, `--at` for a time, negative numbers taken as values.

use sei_e2e::run;

const TOOLS: &[(&str, &[&str])] = &[
    (
        "gain-cert",
        &[
            "keygen",
            "model",
            "gain",
            "certify",
            "verify",
            "inspect",
            "check-sei",
            "paper",
            "audit",
        ],
    ),
    ("sei-design", &["check", "design", "tradeoff", "network"]),
    (
        "grid-sim",
        &[
            "run",
            "reproduce",
            "probe-gain",
            "validate",
            "eig",
            "generate",
            "merge",
            "sweep",
            "angle-droop-check",
        ],
    ),
];

/// The entries of the `Arguments:` and `Options:` sections of a help text, each with the
/// text that follows its name (empty when it has no help).
fn entries(help: &str) -> Vec<(String, String)> {
    let lines: Vec<&str> = help.lines().collect();
    let mut out = Vec::new();
    let mut in_list = false;
    for (i, l) in lines.iter().enumerate() {
        if l.ends_with(':') && !l.starts_with(' ') {
            in_list = *l == "Arguments:" || *l == "Options:";
            continue;
        }
        if !in_list || !l.starts_with("  ") || l.starts_with("        ") {
            continue;
        }
        let t = l.trim_start();
        let (name, rest) = match t.find("  ") {
            Some(k) => (t[..k].to_string(), t[k..].trim().to_string()),
            None => (t.to_string(), String::new()),
        };
        let rest = if rest.is_empty() {
            lines
                .get(i + 1)
                .filter(|n| n.starts_with("        "))
                .map_or(String::new(), |n| n.trim().to_string())
        } else {
            rest
        };
        out.push((name, rest));
    }
    out
}

#[test]
fn every_argument_has_help_and_the_flags_follow_one_convention() {
    for (tool, subs) in TOOLS {
        for sub in *subs {
            let (code, help, err) = run(tool, &[sub, "--help"]);
            assert_eq!(code, 0, "{tool} {sub} --help: {err}");
            let e = entries(&help);
            assert!(!e.is_empty(), "{tool} {sub}: no options in\n{help}");
            for (name, text) in &e {
                assert!(!text.is_empty(), "{tool} {sub}: {name} has no help text");
            }
            let has = |f: &str| e.iter().any(|(n, _)| n.split([' ', ',']).any(|w| w == f));
            if *sub != "inspect" {
                assert!(has("--json"), "{tool} {sub} has no --json");
            }
            let writes = has("--out") || has("--svg") || has("--out-dir");
            let secret_only = ["keygen", "model"].contains(sub);
            if writes && !secret_only {
                assert!(
                    has("--force"),
                    "{tool} {sub} writes files but has no --force"
                );
            }
            assert!(!has("--now"), "{tool} {sub}: a time is --at");
        }
    }
}

#[test]
fn negative_numbers_are_values() {
    let (code, out, err) = run(
        "sei-design",
        &[
            "check", "--gamma", "-4.43", "--alpha", "-0.1", "--beta", "1.67", "--kappa", "0.36",
        ],
    );
    assert_eq!(code, 1, "{err}");
    assert!(out.contains("FAILS"), "{out}");
    let (code, _, err) = run(
        "grid-sim",
        &["eig", "../specs/scenarios/two-ibr.json", "--at", "-1"],
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--at: -1 is outside"), "{err}");
}
