//! The privacy boundary end to end: manufacturer (`gain-cert`) → operator (`sei-design`) →
//! manufacturer again (`gain-cert check-sei`), for the seed's two inverters, and every way an
//! operator must refuse a certificate.

use sei_e2e::{ok, run, s};
use std::path::{Path, PathBuf};

fn spec(f: &str) -> String {
    format!("{}/../specs/ibr/{f}", env!("CARGO_MANIFEST_DIR"))
}

struct Maker {
    dir: tempfile::TempDir,
}

impl Maker {
    fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        ok(
            "gain-cert",
            &[
                "keygen",
                "--out",
                s(&dir.path().join("keys")),
                "--name",
                "acme",
            ],
        );
        Self { dir }
    }
    fn p(&self, f: &str) -> PathBuf {
        self.dir.path().join(f)
    }
    fn model(&self, ibr: &str, out: &str) -> PathBuf {
        ok(
            "gain-cert",
            &["model", "--ibr", &spec(ibr), "--out", s(&self.p(out))],
        );
        self.p(out)
    }
    fn certify(&self, model: &Path, out: &str, extra: &[&str]) -> PathBuf {
        let key = self.p("keys/acme.key");
        let mut a = vec![
            "certify",
            "--model",
            s(model),
            "--key",
            s(&key),
            "--product",
            "ACME GFM",
            "--out",
        ];
        let o = self.p(out);
        a.push(s(&o));
        a.extend_from_slice(extra);
        ok("gain-cert", &a);
        o
    }
}

#[test]
fn paper_inverters_through_the_whole_pipeline() {
    let m = Maker::new();
    for (ibr, sigma, gamma_paper) in [
        ("gfm-pogaku.json", "0.3", 4.43),
        ("gfm-kiv78.json", "0.23", 2.93),
    ] {
        let model = m.model(ibr, &format!("{ibr}.model"));
        let cert = m.certify(&model, &format!("{ibr}.cert.json"), &[]);
        for objective in ["paper", "min-effort"] {
            let design = m.p(&format!("{ibr}.{objective}.design.json"));
            ok(
                "sei-design",
                &[
                    "design",
                    "--cert",
                    s(&cert),
                    "--pub",
                    s(&m.p("keys/acme.pub")),
                    "--sigma",
                    sigma,
                    "--objective",
                    objective,
                    "--out",
                    s(&design),
                ],
            );
            let d: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&design).unwrap()).unwrap();
            assert!((d["gamma"].as_f64().unwrap() - gamma_paper).abs() < 0.005);
            assert_eq!(d["constraints"]["feasible"], true);
            assert_eq!(d["certificate"]["product"], "ACME GFM");
            assert_eq!(d["certificate"]["sha256"].as_str().unwrap().len(), 64);
            let out = ok(
                "gain-cert",
                &[
                    "check-sei",
                    "--model",
                    s(&model),
                    "--design",
                    s(&design),
                    "--json",
                ],
            );
            let c: serde_json::Value = serde_json::from_str(&out).unwrap();
            assert_eq!(c["ok"], true, "{out}");
            let claimed: f64 = sigma.parse().unwrap();
            assert!(
                c["ofp_index"].as_f64().unwrap() >= claimed * (1.0 - 1e-9),
                "{out}"
            );
            assert!((c["claimed_sigma"].as_f64().unwrap() - claimed).abs() < 1e-9);
        }
    }
}

#[test]
fn check_sei_says_when_a_design_breaks_lemma_2() {
    let m = Maker::new();
    let model = m.model("gfm-pogaku.json", "m.json");
    let cert = m.certify(&model, "c.json", &[]);
    let design = m.p("d.json");
    ok(
        "sei-design",
        &[
            "design",
            "--cert",
            s(&cert),
            "--pub",
            s(&m.p("keys/acme.pub")),
            "--sigma",
            "0.3",
            "--out",
            s(&design),
        ],
    );
    let mut d: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&design).unwrap()).unwrap();
    // β = 1.0 < κγ ≈ 1.59: claimed σ = ½(1/β + α/κ) ≈ 0.5
    let (alpha, kappa) = (d["alpha"].as_f64().unwrap(), d["kappa"].as_f64().unwrap());
    d["beta"] = serde_json::json!(1.0);
    d["sigma"] = serde_json::json!(0.5 * (1.0 + alpha / kappa));
    let bad = m.p("bad.json");
    std::fs::write(&bad, serde_json::to_string(&d).unwrap()).unwrap();
    let (code, out, _) = run(
        "gain-cert",
        &[
            "check-sei",
            "--model",
            s(&model),
            "--design",
            s(&bad),
            "--json",
        ],
    );
    assert_eq!(code, 1);
    let c: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(c["ok"], false);
    assert_eq!(
        c["lemma2"]["failing"],
        serde_json::json!(["beta >= kappa*gamma"])
    );
    assert!(c["verdict"].as_str().unwrap().contains("Lemma 2 violated"));
}

#[test]
fn operator_refuses_bad_certificates_and_writes_nothing() {
    let m = Maker::new();
    let model = m.model("gfm-kiv78.json", "m.json");
    let good = m.certify(&model, "good.json", &[]);
    let expired = m.certify(
        &model,
        "old.json",
        &[
            "--issued-at",
            "2020-01-01T00:00:00Z",
            "--expires",
            "2021-01-01",
        ],
    );
    ok(
        "gain-cert",
        &["keygen", "--out", s(&m.p("rival")), "--name", "rival"],
    );
    let text = std::fs::read_to_string(&good).unwrap();
    let tampered = m.p("tampered.json");
    std::fs::write(
        &tampered,
        text.replacen("\"gamma\": \"2.", "\"gamma\": \"1.", 1),
    )
    .unwrap();
    assert_ne!(std::fs::read_to_string(&tampered).unwrap(), text);
    // Authentic (signed with the trusted key) but unsupported: crafted with the library.
    let key = sei_cert::SecretKey::from_file_text(
        &std::fs::read_to_string(m.p("keys/acme.key")).unwrap(),
    )
    .unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let payload: sei_cert::Payload = serde_json::from_value(v["payload"].clone()).unwrap();
    let craft = |name: &str, f: &dyn Fn(&mut sei_cert::Payload)| {
        let mut p = payload.clone();
        f(&mut p);
        let path = m.p(name);
        std::fs::write(&path, sei_cert::sign(&p, &key).unwrap()).unwrap();
        path
    };
    let v2 = craft("v2.json", &|p| p.format = "sei-gain-certificate/2".into());
    let nan = craft("nan.json", &|p| p.gamma = "NaN".into());
    let neg = craft("neg.json", &|p| p.gamma = "-4.4".into());
    let cases: Vec<(PathBuf, &str, String)> = vec![
        (
            tampered,
            "acme",
            "signature does not match the content".into(),
        ),
        (good.clone(), "rival", "signed by an unknown key".into()),
        (expired, "acme", "expired at 2021-01-01T00:00:00Z".into()),
        (
            v2,
            "acme",
            "unsupported certificate format \"sei-gain-certificate/2\"".into(),
        ),
        (
            nan,
            "acme",
            "gamma \"NaN\" is not a finite positive number".into(),
        ),
        (
            neg,
            "acme",
            "gamma \"-4.4\" is not a finite positive number".into(),
        ),
    ];
    for (cert, signer, reason) in &cases {
        let pubkey = if *signer == "acme" {
            m.p("keys/acme.pub")
        } else {
            m.p("rival/rival.pub")
        };
        let out = m.p("design.json");
        let (code, _, err) = run(
            "sei-design",
            &[
                "design",
                "--cert",
                s(cert),
                "--pub",
                s(&pubkey),
                "--sigma",
                "0.23",
                "--out",
                s(&out),
            ],
        );
        assert_eq!(code, 1, "{}: {err}", cert.display());
        assert!(
            err.contains(reason.as_str()) && err.contains(s(cert)),
            "{}: {err}",
            cert.display()
        );
        assert!(!err.contains("panicked"));
        assert!(!out.exists(), "{}: a design was written", cert.display());
    }
    // A trust directory with the trusted key works; one with only the rival's does not.
    let out = m.p("design.json");
    ok(
        "sei-design",
        &[
            "design",
            "--cert",
            s(&good),
            "--trust",
            s(&m.p("keys")),
            "--out",
            s(&out),
        ],
    );
    assert!(out.exists());
    let (code, _, _) = run(
        "sei-design",
        &[
            "design",
            "--cert",
            s(&good),
            "--trust",
            s(&m.p("rival")),
            "--out",
            s(&m.p("x.json")),
        ],
    );
    assert_eq!(code, 1);
    assert!(!m.p("x.json").exists());
}

#[test]
fn fleet_out_dir_and_tradeoff() {
    let m = Maker::new();
    let c1 = m.certify(
        &m.model("gfm-pogaku.json", "m1.json"),
        "ibr1.cert.json",
        &[],
    );
    let c2 = m.certify(&m.model("gfm-kiv78.json", "m2.json"), "ibr2.cert.json", &[]);
    // several certificates → one design each
    ok(
        "sei-design",
        &[
            "design",
            "--cert",
            s(&c1),
            "--cert",
            s(&c2),
            "--pub",
            s(&m.p("keys/acme.pub")),
            "--out-dir",
            s(&m.p("out")),
        ],
    );
    assert!(m.p("out/ibr1.design.json").exists() && m.p("out/ibr2.design.json").exists());
    // a fleet file with per-IBR targets
    std::fs::write(
        m.p("fleet.json"),
        r#"{"trust": "keys", "ibrs": [
            {"cert": "ibr1.cert.json", "sigma": 0.3, "objective": "paper", "out": "f1.json"},
            {"cert": "ibr2.cert.json", "sigma": 0.23, "objective": "min-effort", "out": "f2.json"}]}"#,
    )
    .unwrap();
    ok("sei-design", &["design", "--fleet", s(&m.p("fleet.json"))]);
    for (f, sigma, obj) in [("f1.json", 0.3, "paper"), ("f2.json", 0.23, "min-effort")] {
        let d: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(m.p(f)).unwrap()).unwrap();
        assert!((d["sigma"].as_f64().unwrap() - sigma).abs() < 1e-9);
        assert_eq!(d["objective"], obj);
    }
    // a fleet with one bad entry writes nothing
    std::fs::write(
        m.p("tampered.json"),
        std::fs::read_to_string(&c2)
            .unwrap()
            .replacen("ACME", "ACNE", 1),
    )
    .unwrap();
    std::fs::write(
        m.p("fleet2.json"),
        r#"{"trust": "keys", "ibrs": [{"cert": "ibr1.cert.json", "out": "g1.json"}, {"cert": "tampered.json", "out": "g2.json"}]}"#,
    )
    .unwrap();
    let (code, _, _) = run("sei-design", &["design", "--fleet", s(&m.p("fleet2.json"))]);
    assert_eq!(code, 1);
    assert!(!m.p("g1.json").exists() && !m.p("g2.json").exists());
    // trade-off table and plot
    let out = ok(
        "sei-design",
        &[
            "tradeoff",
            "--cert",
            s(&c1),
            "--pub",
            s(&m.p("keys/acme.pub")),
            "--svg",
            s(&m.p("t.svg")),
            "--json",
        ],
    );
    let rows: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(rows.as_array().unwrap().len(), 21);
    let svg = std::fs::read_to_string(m.p("t.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("min-effort") && svg.contains("paper rule"));
}

/// Certificates → designs → a scenario that reads the design files → `grid-sim eig` says the
/// networked microgrids are small-signal stable after the tie closes (and unstable without).
#[test]
fn designs_from_the_pipeline_stabilise_the_two_ibr_system() {
    let m = Maker::new();
    let mut designs = Vec::new();
    for (ibr, sigma) in [("gfm-pogaku.json", "0.3"), ("gfm-kiv78.json", "0.23")] {
        let cert = m.certify(
            &m.model(ibr, &format!("{ibr}.model")),
            &format!("{ibr}.cert.json"),
            &[],
        );
        let d = m.p(&format!("{ibr}.design.json"));
        ok(
            "sei-design",
            &[
                "design",
                "--cert",
                s(&cert),
                "--pub",
                s(&m.p("keys/acme.pub")),
                "--sigma",
                sigma,
                "--out",
                s(&d),
            ],
        );
        designs.push(d);
    }
    let scenario = |with_sei: bool| {
        let sei = |d: &Path| {
            if with_sei {
                format!(r#", "sei": {{"design": "{}"}}"#, s(d))
            } else {
                String::new()
            }
        };
        format!(
            r#"{{"buses": [{{"name": "1", "load": {{"r": 25}}}}, {{"name": "2", "load": {{"r": 20}}}}],
               "ibrs": [{{"name": "IBR1", "params": "{}", "bus": "1"{}}}, {{"name": "IBR2", "params": "{}", "bus": "2"{}}}],
               "lines": [{{"name": "tie", "from": "1", "to": "2", "r": 0.23, "l": 3.183e-4, "closed": false}}],
               "events": [{{"t": 0.4, "close": "tie"}}], "simulation": {{"t_end": 2.0}}}}"#,
            spec("gfm-pogaku.json"),
            sei(&designs[0]),
            spec("gfm-kiv78.json"),
            sei(&designs[1])
        )
    };
    for (with_sei, expect) in [(true, true), (false, false)] {
        let f = m.p(&format!("scenario-{with_sei}.json"));
        std::fs::write(&f, scenario(with_sei)).unwrap();
        let out = ok("grid-sim", &["eig", s(&f), "--at", "0.5", "--json"]);
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(
            v["stable"], expect,
            "with SEI = {with_sei}: max Re {}",
            v["max_real_eig"]
        );
    }
}
