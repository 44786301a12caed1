//! The whole chain as its users run it: a manufacturer makes a key, its inverters' private
//! models and their certificates; an operator designs SEIs from the certificates, keeps
//! scenarios, certificates and designs in a repository, and `grid-sim validate` decides
//! whether they may be deployed. It passes for the SEI-equipped system and fails, naming
//! why, for the system without SEIs, a tampered certificate, an expired one, an inverter
//! whose parameters changed after certification, and a manifest with a missing file.

use sei_e2e::{ok, run, s};
use std::path::{Path, PathBuf};

fn spec(f: &str) -> String {
    format!("{}/../specs/{f}", env!("CARGO_MANIFEST_DIR"))
}

struct Repo {
    dir: tempfile::TempDir,
}

impl Repo {
    fn p(&self, f: &str) -> PathBuf {
        self.dir.path().join(f)
    }
    fn write(&self, f: &str, v: &serde_json::Value) -> PathBuf {
        let p = self.p(f);
        std::fs::write(&p, serde_json::to_string_pretty(v).unwrap()).unwrap();
        p
    }
}

/// Manufacturer then operator: certificates (one expiring 2027-01-01) and designs.
fn setup() -> Repo {
    let r = Repo {
        dir: tempfile::tempdir().unwrap(),
    };
    let maker = r.p("maker");
    ok(
        "gain-cert",
        &["keygen", "--out", s(&maker), "--name", "acme"],
    );
    for (n, ibr, sigma) in [("ibr1", "gfm-pogaku", "0.3"), ("ibr2", "gfm-kiv78", "0.23")] {
        let model = maker.join(format!("{n}.model.json"));
        ok(
            "gain-cert",
            &[
                "model",
                "--ibr",
                &spec(&format!("ibr/{ibr}.json")),
                "--out",
                s(&model),
            ],
        );
        for (suffix, expires) in [("", "2036-01-01"), (".short", "2027-01-01")] {
            ok(
                "gain-cert",
                &[
                    "certify",
                    "--model",
                    s(&model),
                    "--key",
                    s(&maker.join("acme.key")),
                    "--product",
                    "ACME GFM",
                    "--issued-at",
                    "2026-12-01T00:00:00Z",
                    "--expires",
                    expires,
                    "--out",
                    s(&r.p(&format!("{n}{suffix}.cert.json"))),
                ],
            );
        }
        ok(
            "sei-design",
            &[
                "design",
                "--cert",
                s(&r.p(&format!("{n}.cert.json"))),
                "--pub",
                s(&maker.join("acme.pub")),
                "--sigma",
                sigma,
                "--out",
                s(&r.p(&format!("{n}.design.json"))),
            ],
        );
    }
    std::fs::copy(maker.join("acme.pub"), r.p("acme.pub")).unwrap();
    // The operator's scenarios: the seed's two-IBR system with and without the SEIs.
    let mut sc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(spec("scenarios/two-ibr.json")).unwrap())
            .unwrap();
    for (k, f) in ["gfm-pogaku", "gfm-kiv78"].iter().enumerate() {
        sc["ibrs"][k]["params"] = spec(&format!("ibr/{f}.json")).into();
    }
    r.write("two-ibr.json", &sc);
    for k in 0..2 {
        sc["ibrs"][k]["sei"] = serde_json::json!({"design": format!("ibr{}.design.json", k + 1)});
    }
    r.write("two-ibr-sei.json", &sc);
    r
}

fn manifest(scenario: &str, cert1: &str, overrides: serde_json::Value) -> serde_json::Value {
    serde_json::json!({
        "name": "acme two-ibr",
        "trusted_keys": ["acme.pub"],
        "certificates": [
            {"name": "IBR1", "file": cert1, "black_box": spec("ibr/gfm-pogaku.json"),
             "black_box_overrides": overrides},
            {"name": "IBR2", "file": "ibr2.cert.json", "black_box": spec("ibr/gfm-kiv78.json")}
        ],
        "designs": [
            {"file": "ibr1.design.json", "certificate": "IBR1"},
            {"file": "ibr2.design.json", "certificate": "IBR2"}
        ],
        "scenarios": [{"file": scenario}]
    })
}

fn validate(m: &Path, extra: &[&str]) -> (i32, String, String) {
    let mut a = vec!["validate", s(m)];
    a.extend_from_slice(extra);
    run("grid-sim", &a)
}

fn failed_checks(out: &str) -> Vec<String> {
    out.lines()
        .filter(|l| l.starts_with("FAIL"))
        .map(String::from)
        .collect()
}

#[test]
fn validate_passes_the_sei_system_and_names_every_failure() {
    let r = setup();
    let good = r.write(
        "good.json",
        &manifest("two-ibr-sei.json", "ibr1.cert.json", serde_json::json!({})),
    );
    let rep = r.p("report");
    let (code, out, err) = validate(&good, &["--out", s(&rep)]);
    assert_eq!(code, 0, "{out}\n{err}");
    assert!(out.contains("7 of 7 checks passed"), "{out}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rep.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["passed"], true);
    assert_eq!(report["checks"].as_array().unwrap().len(), 7);
    let junit = std::fs::read_to_string(rep.join("junit.xml")).unwrap();
    assert!(junit.contains("tests=\"7\" failures=\"0\""), "{junit}");
    assert_eq!(junit.matches("<testcase ").count(), 7);

    // Without SEIs the networked system is unstable.
    let no_sei = r.write(
        "no-sei.json",
        &manifest("two-ibr.json", "ibr1.cert.json", serde_json::json!({})),
    );
    let (code, out, _) = validate(&no_sei, &["--out", s(&r.p("report-no-sei"))]);
    assert_eq!(code, 1);
    let f = failed_checks(&out);
    assert_eq!(f.len(), 1, "{out}");
    assert!(
        f[0].contains("scenario") && f[0].contains("small-signal unstable"),
        "{out}"
    );
    let junit = std::fs::read_to_string(r.p("report-no-sei/junit.xml")).unwrap();
    assert!(junit.contains("failures=\"1\"") && junit.contains("<failure message="));

    // A tampered certificate: its γ lowered by hand.
    let text = std::fs::read_to_string(r.p("ibr1.cert.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let g = v["payload"]["gamma"].as_str().unwrap().to_string();
    std::fs::write(r.p("ibr1.tampered.cert.json"), text.replace(&g, "3.1")).unwrap();
    let tampered = r.write(
        "tampered.json",
        &manifest(
            "two-ibr-sei.json",
            "ibr1.tampered.cert.json",
            serde_json::json!({}),
        ),
    );
    let (code, out, _) = validate(&tampered, &[]);
    assert_eq!(code, 1);
    let f = failed_checks(&out);
    assert!(
        f.iter()
            .any(|l| l.contains("certificate IBR1") && l.contains("refused")),
        "{out}"
    );
    assert!(
        f.iter()
            .any(|l| l.contains("gain-probe") && l.contains("not probed")),
        "{out}"
    );

    // An expired certificate (valid until 2027-01-01, checked in 2030).
    let expired = r.write(
        "expired.json",
        &manifest(
            "two-ibr-sei.json",
            "ibr1.short.cert.json",
            serde_json::json!({}),
        ),
    );
    let (code, out, _) = validate(&expired, &["--at", "2026-12-14T00:00:00Z"]);
    assert_eq!(code, 1, "{out}"); // the design was made from the long-lived certificate
    assert!(
        failed_checks(&out).iter().all(|l| l.contains("design")),
        "{out}"
    );
    let (code, out, _) = validate(&expired, &["--at", "2030-01-01"]);
    assert_eq!(code, 1);
    assert!(
        failed_checks(&out)
            .iter()
            .any(|l| l.contains("certificate IBR1") && l.contains("expired")),
        "{out}"
    );

    // The inverter changed after certification (K_iv 390 -> 462: gamma +20%).
    let changed = r.write(
        "changed.json",
        &manifest(
            "two-ibr-sei.json",
            "ibr1.cert.json",
            serde_json::json!({"kiv": 462}),
        ),
    );
    let (code, out, _) = validate(&changed, &[]);
    assert_eq!(code, 1);
    let f = failed_checks(&out);
    assert_eq!(f.len(), 1, "{out}");
    assert!(
        f[0].contains("gain-probe IBR1") || f[0].contains("gain-probe  IBR1"),
        "{out}"
    );
    assert!(f[0].contains("CONTRADICTED"), "{out}");

    // A manifest naming a missing file is refused before anything runs.
    let mut m = manifest("two-ibr-sei.json", "ibr1.cert.json", serde_json::json!({}));
    m["scenarios"][0]["file"] = "nowhere.json".into();
    let missing = r.write("missing.json", &m);
    let (code, out, err) = validate(&missing, &[]);
    assert_eq!(code, 3);
    assert!(out.is_empty(), "{out}");
    assert!(
        err.contains("scenarios[0].file") && err.contains("does not exist"),
        "{err}"
    );
}

/// The committed manifests: the SEI systems pass, the system without SEIs does not.
#[test]
fn committed_manifests() {
    for (m, expect) in [
        ("validate/two-ibr.json", 0),
        ("validate/ten-ibr.json", 0),
        ("validate/two-ibr-no-sei.json", 1),
    ] {
        let (code, out, err) = run("grid-sim", &["validate", &spec(m)]);
        assert_eq!(code, expect, "{m}: {out}\n{err}");
    }
}
