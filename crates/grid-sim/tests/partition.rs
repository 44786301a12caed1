//! `validate --partition K/N` and `merge`: the shards of a manifest are disjoint and
//! complete for every N, and their merged report is the unsharded one.

use grid_sim::partition::{merge, parse_report, Partition};
use grid_sim::validate::{run, run_partition, Check, Report};
use proptest::prelude::*;
use std::path::{Path, PathBuf};
use time::macros::datetime;

const AT: time::OffsetDateTime = datetime!(2026-12-16 12:00 UTC);

fn specs() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../specs/validate/two-ibr")
}

/// A manifest of `certs` certificates (the two committed ones, repeated under new names),
/// `designs` designs and `scenarios` scenario checks, written into `dir`.
fn manifest(dir: &Path, certs: usize, designs: usize, scenarios: usize) -> PathBuf {
    let s = specs();
    let cert = |k: usize| {
        serde_json::json!({
            "name": format!("C{k}"),
            "file": s.join(format!("ibr{}.cert.json", k % 2 + 1)),
        })
    };
    let design = |k: usize| {
        serde_json::json!({
            "file": s.join(format!("ibr{}.design.json", k % 2 + 1)),
            "certificate": format!("C{}", k % 2),
        })
    };
    let m = serde_json::json!({
        "name": "sharded",
        "trusted_keys": [s.join("example-manufacturer.pub")],
        "certificates": (0..certs).map(cert).collect::<Vec<_>>(),
        "designs": (0..designs).map(design).collect::<Vec<_>>(),
        "scenarios": (0..scenarios).map(|_| serde_json::json!({"file": s.join("two-ibr-sei.json")})).collect::<Vec<_>>(),
    });
    let p = dir.join("manifest.json");
    std::fs::write(&p, m.to_string()).unwrap();
    p
}

/// A report's checks without their wall times.
fn outcome(r: &Report) -> Vec<(usize, String, String, bool, String)> {
    r.checks
        .iter()
        .map(|c: &Check| {
            (
                c.index,
                c.kind.clone(),
                c.name.clone(),
                c.passed,
                c.detail.clone(),
            )
        })
        .collect()
}

#[test]
fn partition_strings() {
    assert_eq!(
        Partition::parse("2/5").unwrap(),
        Partition { index: 2, count: 5 }
    );
    for bad in ["0/3", "4/3", "1/0", "3", "a/b", "1/10001", "-1/2", ""] {
        let e = Partition::parse(bad).unwrap_err();
        assert_eq!(e.exit(), sei_io::Exit::Usage, "{bad}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, ..ProptestConfig::default() })]

    #[test]
    fn shards_are_disjoint_complete_and_merge_to_the_whole(
        n in 1usize..=6, certs in 2usize..=5, designs in 0usize..=3, scenarios in 0usize..=1,
    ) {
        let dir = tempfile::tempdir().unwrap();
        let m = manifest(dir.path(), certs, designs, scenarios);
        let probe = grid_sim::probe::ProbeOptions::default();
        let whole = run(&m, AT, &probe, &mut |_| {}).unwrap();
        prop_assert_eq!(whole.total, certs + designs + scenarios);
        prop_assert_eq!(whole.checks.len(), whole.total);
        prop_assert!(whole.partition.is_none());
        let mut shards = Vec::new();
        let mut seen = vec![0usize; whole.total];
        for k in 1..=n {
            let p = Partition { index: k, count: n };
            let r = run_partition(&m, AT, &probe, Some(p), &mut |_| {}).unwrap();
            prop_assert_eq!(r.total, whole.total);
            for c in &r.checks {
                prop_assert!(p.owns(c.index));
                seen[c.index] += 1;
            }
            // Through the report's JSON text, as CI jobs hand them over.
            shards.push(parse_report(&sei_io::text::json(&r)).unwrap());
        }
        prop_assert!(seen.iter().all(|&s| s == 1), "{:?}", seen);
        let names: Vec<String> = (1..=n).map(|k| format!("shard{k}")).collect();
        // Any order of the shards merges to the same report.
        shards.reverse();
        let merged = merge(&shards, &names, None).unwrap();
        prop_assert_eq!(outcome(&merged), outcome(&whole));
        prop_assert_eq!(merged.passed, whole.passed);
        prop_assert_eq!(merged.total, whole.total);
    }
}

#[test]
fn merge_refuses_missing_duplicate_and_foreign_shards() {
    let dir = tempfile::tempdir().unwrap();
    let m = manifest(dir.path(), 3, 1, 0);
    let probe = grid_sim::probe::ProbeOptions::default();
    let shard = |k, n| {
        run_partition(
            &m,
            AT,
            &probe,
            Some(Partition { index: k, count: n }),
            &mut |_| {},
        )
        .unwrap()
    };
    let names: Vec<String> = (0..3).map(|k| format!("r{k}")).collect();
    let (a, b, c) = (shard(1, 3), shard(2, 3), shard(3, 3));
    let whole = run(&m, AT, &probe, &mut |_| {}).unwrap();
    for (set, needle) in [
        (vec![a.clone(), b.clone()], "is one of 3 shards, 2 given"),
        (vec![a.clone(), a.clone(), c.clone()], "given twice"),
        (
            vec![a.clone(), b.clone(), whole.clone()],
            "not a shard's report",
        ),
    ] {
        let e = merge(&set, &names, None).unwrap_err();
        assert_eq!(e.exit(), sei_io::Exit::Input);
        assert!(e.to_string().contains(needle), "{e}");
    }
    let mut tampered = b.clone();
    tampered.checks[0].index = 0; // shard 1's check, claimed by shard 2
    tampered.seal(None); // re-digested, as a crafty editor would
    let e = merge(&[a.clone(), tampered, c.clone()], &names, None).unwrap_err();
    assert!(e.to_string().contains("is not one of shard 2/3's"), "{e}");
    let mut other = c.clone();
    other.total += 1;
    other.seal(None);
    assert!(merge(&[a.clone(), b.clone(), other], &names, None).is_err());
    // A crafted total cannot make merge allocate it.
    let huge: Vec<_> = [&a, &b, &c]
        .iter()
        .map(|r| {
            let mut h = Report {
                total: usize::MAX,
                ..(*r).clone()
            };
            h.seal(None);
            h
        })
        .collect();
    let e = merge(&huge, &names, None).unwrap_err();
    assert!(e.to_string().contains("hold"), "{e}");
    // A report with an unknown member is not a report.
    assert!(parse_report(r#"{"manifest": "x", "passed": true, "total": 0, "partition": null, "checks": [], "files": [], "extra": 1}"#).is_err());
}

#[test]
fn cli_shards_and_merge() {
    let dir = tempfile::tempdir().unwrap();
    let m = manifest(dir.path(), 2, 2, 1);
    let exe = env!("CARGO_BIN_EXE_grid-sim");
    let key = dir.path().join("ci.key");
    std::fs::write(&key, "0123456789abcdef0123456789abcdef\n").unwrap();
    let mut files = Vec::new();
    for k in 1..=2 {
        let out = dir.path().join(format!("shard{k}"));
        let o = std::process::Command::new(exe)
            .args(["validate"])
            .arg(&m)
            .args([
                "--at",
                "2026-12-16",
                "--partition",
                &format!("{k}/2"),
                "--out",
            ])
            .arg(&out)
            .arg("--hmac-key")
            .arg(&key)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        files.push(out.join("report.json"));
    }
    let merged = dir.path().join("merged");
    let o = std::process::Command::new(exe)
        .arg("merge")
        .args(&files)
        .arg("--out")
        .arg(&merged)
        .arg("--hmac-key")
        .arg(&key)
        .arg("--manifest")
        .arg(&m)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // A shard edited by hand (a failed check made to pass, digest recomputed) is refused.
    let text = std::fs::read_to_string(&files[1]).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["checks"][0]["detail"] = "edited".into();
    let mut edited: Report = serde_json::from_value(v).unwrap();
    edited.digest = edited.body_digest();
    let edited_path = dir.path().join("edited.json");
    std::fs::write(&edited_path, serde_json::to_string(&edited).unwrap()).unwrap();
    let o = std::process::Command::new(exe)
        .arg("merge")
        .arg(&files[0])
        .arg(&edited_path)
        .arg("--hmac-key")
        .arg(&key)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(3));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("hmac: does not verify"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // Files changed since the shards ran: `--manifest` tells.
    std::fs::write(&m, std::fs::read_to_string(&m).unwrap() + " ").unwrap();
    let o = std::process::Command::new(exe)
        .arg("merge")
        .args(&files)
        .arg("--manifest")
        .arg(&m)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(3));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("the shards did not judge these files"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let r = parse_report(&std::fs::read_to_string(merged.join("report.json")).unwrap()).unwrap();
    assert_eq!((r.total, r.checks.len(), r.passed), (5, 5, true));
    assert!(std::fs::read_to_string(merged.join("junit.xml"))
        .unwrap()
        .contains("tests=\"5\""));
    let bad = std::process::Command::new(exe)
        .args(["validate"])
        .arg(&m)
        .args(["--partition", "3/2"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
}

#[test]
fn merge_refuses_an_edited_shard_and_a_shard_of_another_manifest_of_the_same_name() {
    let dir = tempfile::tempdir().unwrap();
    let m = manifest(dir.path(), 2, 2, 0);
    let probe = grid_sim::probe::ProbeOptions::default();
    let key = [7u8; 32];
    let shard = |m: &Path, k| {
        let mut r = run_partition(
            m,
            AT,
            &probe,
            Some(Partition { index: k, count: 2 }),
            &mut |_| {},
        )
        .unwrap();
        r.seal(Some(&key));
        r
    };
    let names: Vec<String> = vec!["s1".into(), "s2".into()];
    let (a, b) = (shard(&m, 1), shard(&m, 2));
    // Each report lists the manifest first, then every file it names, with SHA-256.
    assert!(
        a.inputs[0].file.ends_with("manifest.json"),
        "{:?}",
        a.inputs
    );
    assert!(a.inputs.iter().any(|d| d.file.ends_with("ibr1.cert.json")));
    assert!(a.inputs.iter().all(|d| d.sha256.len() == 64));
    assert_eq!(a.tool, grid_sim::validate::TOOL);
    merge(&[a.clone(), b.clone()], &names, Some(&key)).expect("sound shards merge");
    // A check edited from failed to passed, the digest left alone.
    let mut edited = b.clone();
    edited.checks[0].passed = !edited.checks[0].passed;
    let e = merge(&[a.clone(), edited.clone()], &names, None).unwrap_err();
    assert!(e.to_string().contains("s2: digest: does not match"), "{e}");
    // Re-digested by the editor: only the CI's key tells.
    edited.seal(None);
    merge(&[a.clone(), edited.clone()], &names, None).expect("unkeyed merge cannot tell");
    let e = merge(&[a.clone(), edited.clone()], &names, Some(&key)).unwrap_err();
    assert!(e.to_string().contains("s2: hmac: missing"), "{e}");
    edited.seal(Some(&[8u8; 32]));
    let e = merge(&[a.clone(), edited], &names, Some(&key)).unwrap_err();
    assert!(e.to_string().contains("s2: hmac: does not verify"), "{e}");
    // A shard of another manifest with the same name and the same number of checks.
    let other_dir = dir.path().join("other");
    std::fs::create_dir(&other_dir).unwrap();
    let m2 = manifest(&other_dir, 2, 2, 0);
    let mut text: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&m2).unwrap()).unwrap();
    text["probe_tolerance"] = 0.5.into();
    std::fs::write(&m2, text.to_string()).unwrap();
    let foreign = shard(&m2, 2);
    assert_eq!(foreign.manifest, a.manifest);
    assert_eq!(foreign.total, a.total);
    let e = merge(&[a.clone(), foreign], &names, Some(&key)).unwrap_err();
    assert!(
        e.to_string().contains("s2: inputs: judged") && e.to_string().contains("another SHA-256"),
        "{e}"
    );
}

#[test]
fn a_file_that_changes_while_the_checks_run_fails_the_gate() {
    let dir = tempfile::tempdir().unwrap();
    let m = manifest(dir.path(), 2, 0, 0);
    let probe = grid_sim::probe::ProbeOptions::default();
    // After the first check, the manifest is rewritten (as a black box with the
    // operator's rights once did to a scenario).
    let mut first = true;
    let e = run_partition(&m, AT, &probe, None, &mut |_| {
        if std::mem::take(&mut first) {
            let t = std::fs::read_to_string(&m).unwrap();
            std::fs::write(&m, t.replace("sharded", "rewritten")).unwrap();
        }
    })
    .unwrap_err();
    assert_eq!(e.exit(), sei_io::Exit::Input);
    assert!(
        e.to_string()
            .contains("manifest.json: changed while the checks ran"),
        "{e}"
    );
}
