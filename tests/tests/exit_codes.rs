//! `docs/cli.md` holds one exit-code table for the three tools and one example command for
//! each code and tool. This test checks the table against `sei_io::Exit` (the code's one
//! declaration) and runs every example, from the repository root, expecting its code.

use sei_io::Exit;
use std::path::Path;
use std::process::Command;

fn doc() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/cli.md")).unwrap()
}

/// The cells of the Markdown table rows of `section` (up to the next heading).
fn rows(text: &str, section: &str) -> Vec<Vec<String>> {
    let start = text
        .find(section)
        .unwrap_or_else(|| panic!("docs/cli.md has no {section}"));
    text[start..]
        .lines()
        .skip(1)
        .take_while(|l| !l.starts_with('#'))
        .filter(|l| l.starts_with('|') && !l.starts_with("|--") && !l.starts_with("|---"))
        .map(|l| {
            l.trim_matches('|')
                .split(" | ")
                .map(|c| c.trim().to_string())
                .collect()
        })
        .filter(|c: &Vec<String>| c[0].parse::<u8>().is_ok())
        .collect()
}

#[test]
fn the_documented_table_is_the_codes_table() {
    let t = doc();
    let table = rows(&t, "## Exit codes (all three tools)");
    let documented: Vec<(u8, String)> = table
        .iter()
        .map(|r| (r[0].parse().unwrap(), r[1].clone()))
        .collect();
    let declared: Vec<(u8, String)> = Exit::ALL
        .iter()
        .map(|e| (e.code(), e.name().to_string()))
        .collect();
    assert_eq!(documented, declared);
}

#[test]
fn every_documented_example_exits_with_its_code() {
    let t = doc();
    let examples = rows(&t, "### One example of each, per tool");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    std::fs::create_dir_all(root.join("target/exit-codes")).unwrap();
    let mut covered = std::collections::BTreeSet::new();
    for r in &examples {
        let code: i32 = r[0].parse().unwrap();
        let cmd = r[1].trim_matches('`');
        let words: Vec<&str> = cmd.split_whitespace().collect();
        let o = Command::new(sei_e2e::exe(words[0]))
            .args(&words[1..])
            .current_dir(&root)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(code), "`{cmd}`: {err}");
        if code != 0 {
            assert!(
                err.contains("error") || code == 1,
                "`{cmd}` says why: {err}"
            );
        }
        covered.insert((words[0].to_string(), code));
    }
    for tool in ["gain-cert", "sei-design", "grid-sim"] {
        // Every code of the table but `limit`, which sei-design has no work to refuse for.
        for e in Exit::ALL.iter().filter(|e| **e != Exit::Limit) {
            assert!(
                covered.contains(&(tool.to_string(), e.code() as i32)),
                "{tool} has no example of {e:?}"
            );
        }
    }
    // Nothing the refusals named was written.
    for p in [
        "target/exit-codes/run",
        "target/exit-codes/d.json",
        "target/exit-codes/big",
    ] {
        assert!(!root.join(p).exists(), "{p}");
    }
}

/// JUnit XML is well-formed for any text a manifest or a certificate can carry.
#[test]
fn junit_reports_are_well_formed_xml_for_any_name() {
    let nasty = "A,1 <x> & \"q\" 'a' \u{0}\u{1b}[31m\u{7f}\u{202e}\u{ffff}\u{fffe}\n]]>";
    let r = grid_sim::validate::Report {
        manifest: nasty.into(),
        passed: false,
        total: 2,
        partition: None,
        checks: vec![
            grid_sim::validate::Check {
                index: 0,
                kind: "certificate".into(),
                name: nasty.into(),
                passed: false,
                detail: nasty.into(),
                seconds: 0.0,
            },
            grid_sim::validate::Check {
                index: 1,
                kind: "design".into(),
                name: nasty.into(),
                passed: true,
                detail: nasty.into(),
                seconds: 0.0,
            },
        ],
        files: vec![],
        tool: nasty.into(),
        at: nasty.into(),
        inputs: vec![grid_sim::validate::InputDigest {
            file: nasty.into(),
            sha256: nasty.into(),
        }],
        digest: nasty.into(),
        hmac: Some(nasty.into()),
    };
    let xml = grid_sim::validate::junit(&r);
    let doc = roxmltree::Document::parse(&xml).unwrap_or_else(|e| panic!("{e}: {xml}"));
    let cases: Vec<_> = doc
        .descendants()
        .filter(|n| n.has_tag_name("testcase"))
        .collect();
    assert_eq!(cases.len(), 2);
    assert!(cases[0]
        .attribute("name")
        .unwrap()
        .contains("A,1 <x> & \"q\""));
}
