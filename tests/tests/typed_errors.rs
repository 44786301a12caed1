//! Library code returns typed errors: no public function of a library crate returns
//! `Result<_, String>`. Each crate has its error enum (`grid_sim::Error`,
//! `gain_cert::Error`, …) whose kind decides the exit code; a helper that only knows a reason
//! returns a small typed error (`sei_io::json::JsonError`, `sei_io::output::ReadError`, …).
//!
//! Exempt: `crates/fuzz`, a test harness whose targets report a refusal as text.

use std::path::{Path, PathBuf};

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// `pub fn` signatures (from `pub fn` to the opening brace or `;`) that return a
/// `Result` whose error type is `String`.
fn string_errors(text: &str) -> Vec<String> {
    let mut found = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("pub fn ") {
        let sig_start = &rest[i..];
        let end = sig_start.find(['{', ';']).unwrap_or(sig_start.len());
        let sig: String = sig_start[..end]
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ");
        if let Some(ret) = sig.split("->").nth(1) {
            let ret = ret.replace(' ', "");
            if ret.contains("Result<") && ret.trim_end().ends_with(",String>") {
                found.push(sig.clone());
            }
        }
        rest = &sig_start[7..];
    }
    found
}

#[test]
fn the_scan_finds_a_string_error() {
    assert_eq!(
        string_errors("pub fn parse(\n  text: &str,\n) -> Result<Network, String> {").len(),
        1
    );
    assert!(string_errors("pub fn parse(text: &str) -> Result<Network, JsonError> {").is_empty());
    assert!(string_errors("pub fn read(path: &Path) -> Result<String, ReadError> {").is_empty());
}

#[test]
fn no_public_function_returns_a_string_error() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut files = Vec::new();
    for dir in std::fs::read_dir(root.join("crates"))
        .expect("crates/")
        .flatten()
    {
        if dir.file_name() != "fuzz" {
            sources(&dir.path().join("src"), &mut files);
        }
    }
    sources(&root.join("python/src"), &mut files);
    assert!(files.len() > 50, "found only {} source files", files.len());
    let mut bad = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).expect("source");
        for s in string_errors(&text) {
            bad.push(format!("{}: {s}", f.display()));
        }
    }
    assert!(
        bad.is_empty(),
        "public functions returning Result<_, String>:\n{}",
        bad.join("\n")
    );
}
