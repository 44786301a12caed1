//! The fourteen findings of issue 10, one test each: every test failed on 4d04c7c (the
//! commit the findings were reproduced on) and states what the tools must do instead.

use sei_e2e::{ok, run, s};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// The repository root.
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn spec(p: &str) -> String {
    root().join("specs").join(p).display().to_string()
}

/// A manufacturer's directory: a key pair, a private model and a certificate.
struct Maker {
    dir: tempfile::TempDir,
}

impl Maker {
    fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let m = Self { dir };
        ok(
            "gain-cert",
            &["keygen", "--out", s(&m.p("keys")), "--name", "acme"],
        );
        ok(
            "gain-cert",
            &[
                "model",
                "--ibr",
                &spec("ibr/gfm-pogaku.json"),
                "--out",
                s(&m.p("m.json")),
            ],
        );
        ok(
            "gain-cert",
            &[
                "certify",
                "--model",
                s(&m.p("m.json")),
                "--key",
                s(&m.key()),
                "--product",
                "ACME GFM-10",
                "--issued-at",
                "2026-01-01",
                "--out",
                s(&m.p("c.json")),
            ],
        );
        m
    }
    fn p(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
    fn key(&self) -> PathBuf {
        self.p("keys/acme.key")
    }
    fn pubkey(&self) -> PathBuf {
        self.p("keys/acme.pub")
    }
    /// `gain-cert certify` of this maker's model with its key, product `product`, to `out`,
    /// with `extra` flags: (exit code, stdout, stderr).
    fn certify(&self, product: &str, out: &Path, extra: &[&str]) -> (i32, String, String) {
        let (model, key) = (self.p("m.json"), self.key());
        let mut args = vec![
            "certify",
            "--model",
            s(&model),
            "--key",
            s(&key),
            "--product",
            product,
            "--out",
            s(out),
        ];
        args.extend_from_slice(extra);
        run("gain-cert", &args)
    }

    fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.p(name);
        std::fs::write(&p, text).unwrap();
        p
    }
}

fn bytes(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap()
}

/// Runs a binary with a deadline; a hang fails the test instead of hanging it.
fn run_within(bin: &str, args: &[&str], limit: Duration) -> (i32, String) {
    let (code, err) = sei_e2e::run_within(bin, args, None, limit);
    (code.unwrap_or(-1), err)
}

// 1. A secret can be silently destroyed.
#[test]
fn f01_the_signing_key_survives_every_output_flag_with_and_without_force() {
    let m = Maker::new();
    let key = m.key();
    let before = bytes(&key);
    let (model, cert, pubk) = (m.p("m.json"), m.p("c.json"), m.pubkey());
    let k = s(&key);
    let ibr = spec("ibr/gfm-pogaku.json");
    let two = spec("scenarios/two-ibr.json");
    for force in [false, true] {
        let f: &[&str] = if force { &["--force"] } else { &[] };
        let cases: Vec<(&str, Vec<&str>)> = vec![
            (
                "gain-cert",
                vec![
                    "certify",
                    "--model",
                    s(&model),
                    "--key",
                    k,
                    "--product",
                    "P",
                    "--out",
                    k,
                ],
            ),
            (
                "gain-cert",
                vec![
                    "certify",
                    "--model",
                    s(&model),
                    "--key",
                    k,
                    "--product",
                    "P",
                    "--out",
                    s(&cert),
                    "--opening",
                    k,
                ],
            ),
            (
                "sei-design",
                vec!["design", "--cert", s(&cert), "--pub", s(&pubk), "--out", k],
            ),
            (
                "sei-design",
                vec![
                    "tradeoff",
                    "--cert",
                    s(&cert),
                    "--pub",
                    s(&pubk),
                    "--svg",
                    k,
                ],
            ),
            ("grid-sim", vec!["run", &two, "--out", k]),
            ("grid-sim", vec!["reproduce", "two-ibr", "--out", k]),
        ];
        for (bin, mut args) in cases {
            if bin != "grid-sim" || force {
                args.extend_from_slice(f);
            }
            let (code, _, err) = run(bin, &args);
            assert_eq!(code, 5, "{bin} {args:?}: {err}");
            assert_eq!(bytes(&key), before, "{bin} {args:?} changed the key");
        }
        // `model` writes a secret: it never replaces anything, so it has no --force.
        let (code, _, err) = run("gain-cert", &["model", "--ibr", &ibr, "--out", k]);
        assert_eq!(code, 5, "{err}");
        assert!(err.contains("secret"), "{err}");
    }
    // keygen refuses a name whose key exists.
    let (code, _, _) = run(
        "gain-cert",
        &["keygen", "--out", s(&m.p("keys")), "--name", "acme"],
    );
    assert_eq!(code, 5);
    assert_eq!(bytes(&key), before);
}

#[test]
fn f01_an_output_may_not_be_an_input_or_collide_and_a_failed_certify_touches_nothing() {
    let m = Maker::new();
    let (model, cert, pubk) = (m.p("m.json"), m.p("c.json"), m.pubkey());
    let cert0 = bytes(&cert);
    let opening0 = bytes(&m.p("c.opening.json"));
    // design --out its own certificate, with --force.
    let (code, _, err) = run(
        "sei-design",
        &[
            "design",
            "--cert",
            s(&cert),
            "--pub",
            s(&pubk),
            "--out",
            s(&cert),
            "--force",
        ],
    );
    assert_eq!(code, 5, "{err}");
    assert!(err.contains("input"), "{err}");
    // certify --out the private model.
    let (code, _, _) = run(
        "gain-cert",
        &[
            "certify",
            "--model",
            s(&model),
            "--key",
            s(&m.key()),
            "--product",
            "P",
            "--out",
            s(&model),
            "--force",
        ],
    );
    assert_eq!(code, 5);
    // two certificates with one file stem into one --out-dir.
    std::fs::create_dir(m.p("other")).unwrap();
    std::fs::copy(&cert, m.p("other/c.json")).unwrap();
    let (code, _, err) = run(
        "sei-design",
        &[
            "design",
            "--cert",
            s(&cert),
            "--cert",
            s(&m.p("other/c.json")),
            "--pub",
            s(&pubk),
            "--out-dir",
            s(&m.p("designs")),
        ],
    );
    assert_eq!(code, 5, "{err}");
    assert!(err.contains("same file"), "{err}");
    // certify with --force onto the existing certificate fails (its opening exists and is
    // a secret; and an opening in a path that cannot be written): both files untouched.
    for extra in [
        vec!["--force"],
        vec!["--force", "--opening", "/dev/null/x.json"],
    ] {
        let (code, _, err) = m.certify("Q", &cert, &extra);
        assert_eq!(code, 5, "{err}");
        assert_eq!(bytes(&cert), cert0);
        assert_eq!(bytes(&m.p("c.opening.json")), opening0);
    }
    // An existing certificate needs --force; with it (and a new opening) it is replaced.
    let o2 = m.p("o2.json");
    let (code, _, _) = m.certify("Q", &cert, &["--opening", s(&o2)]);
    assert_eq!(code, 5);
    let (code, _, err) = m.certify("Q", &cert, &["--opening", s(&o2), "--force"]);
    assert_eq!(code, 0, "{err}");
    assert_ne!(bytes(&cert), cert0);
}

// 2. Infinite loop in the balancing.
#[test]
fn f02_overflowing_models_are_refused_promptly() {
    let m = Maker::new();
    let bad = m.write(
        "big.json",
        r#"{"a":[[-1.0]],"b":[[1e308,1e308]],"c":[[1.0]]}"#,
    );
    for args in [
        vec!["gain", "--model", s(&bad)],
        vec![
            "certify",
            "--model",
            s(&bad),
            "--key",
            s(&m.key()),
            "--product",
            "P",
            "--out",
            s(&m.p("x.json")),
        ],
    ] {
        let (code, err) = run_within("gain-cert", &args, Duration::from_secs(20));
        assert_eq!(code, 3, "{err}");
        assert!(err.contains("b: row 1, column 1"), "{err}");
    }
    // Large entries that are allowed still terminate.
    let big = m.write(
        "big2.json",
        r#"{"a":[[-1.0, 1e99],[0, -1e-99]],"b":[[1e99],[1]],"c":[[1.0, 1e-99]]}"#,
    );
    let (code, err) = run_within(
        "gain-cert",
        &["gain", "--model", s(&big)],
        Duration::from_secs(20),
    );
    assert!(code == 0 || code == 4, "{err}");
}

// 3. Abort on a 16 TB allocation.
#[test]
fn f03_a_run_too_large_for_memory_is_refused_before_it_starts() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("x");
    let (code, _, err) = run(
        "grid-sim",
        &[
            "run",
            &spec("scenarios/two-ibr.json"),
            "--out",
            s(&out),
            "--output-step",
            "1e-12",
        ],
    );
    assert_eq!(code, 6, "{err}");
    assert!(err.contains("--max-memory"), "{err}");
    assert!(!out.exists());
    let mut sc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(spec("scenarios/two-ibr.json")).unwrap())
            .unwrap();
    sc["simulation"]["t_end"] = 1e9.into();
    let f = d.path().join("long.json");
    std::fs::write(
        &f,
        sc.to_string()
            .replace("\"../", &format!("\"{}/", root().join("specs").display())),
    )
    .unwrap();
    let (code, _, err) = run("grid-sim", &["run", s(&f), "--out", s(&out)]);
    assert_eq!(code, 6, "{err}");
    assert_eq!(
        std::fs::read_dir(d.path()).unwrap().count(),
        1,
        "nothing left behind"
    );
}

/// The genuine certificate's text with `insert` placed right after its opening brace.
fn with_prefix(cert: &Path, insert: &str) -> String {
    let t = std::fs::read_to_string(cert).unwrap();
    format!("{{{insert},{}", &t.trim_start()[1..])
}

// 4. Ambiguous certificates accepted.
#[test]
fn f04_duplicate_member_names_are_refused() {
    let m = Maker::new();
    let fake =
        r#""payload": {"format": "sei-gain-certificate/1", "gamma": "0.5", "product": "FAKE"}"#;
    let t = std::fs::read_to_string(m.p("c.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&t).unwrap();
    let sig = v["signature"].to_string();
    for (name, text) in [
        ("fake-payload", with_prefix(&m.p("c.json"), fake)),
        (
            "dup-signature",
            with_prefix(&m.p("c.json"), &format!("\"signature\": {sig}")),
        ),
        (
            "dup-gamma",
            t.replacen("\"gamma\":", "\"gamma\": \"0.5\", \"gamma\":", 1),
        ),
    ] {
        let f = m.write(&format!("{name}.json"), &text);
        let (code, _, err) = run(
            "gain-cert",
            &["verify", "--cert", s(&f), "--pub", s(&m.pubkey())],
        );
        assert_eq!(code, 1, "{name}: {err}");
        assert!(err.contains("duplicate member name"), "{name}: {err}");
        let (code, _, _) = run(
            "sei-design",
            &[
                "design",
                "--cert",
                s(&f),
                "--pub",
                s(&m.pubkey()),
                "--out",
                s(&m.p(&format!("{name}.d.json"))),
            ],
        );
        assert_eq!(code, 1, "{name}");
        assert!(!m.p(&format!("{name}.d.json")).exists());
    }
}

// 5. A CI gate that checks nothing passes.
#[test]
fn f05_an_empty_gate_fails_unless_it_says_so() {
    let m = Maker::new();
    let man = m.write(
        "v.json",
        r#"{"trusted_keys":["keys/acme.pub"],"certificates":[]}"#,
    );
    let (code, _, err) = run("grid-sim", &["validate", s(&man)]);
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("checks nothing"), "{err}");
    let man = m.write(
        "v2.json",
        r#"{"trusted_keys":["keys/acme.pub"],"certificates":[],"allow_empty":true}"#,
    );
    ok("grid-sim", &["validate", s(&man)]);
    // A scenario whose SEIs are inline (not from a checked design) fails the gate.
    let man = m.write(
        "v3.json",
        &format!(
            r#"{{"trusted_keys":["keys/acme.pub"],"certificates":[],"scenarios":[{{"file":"{}"}}]}}"#,
            spec("scenarios/two-ibr-sei.json")
        ),
    );
    let (code, out, _) = run("grid-sim", &["validate", s(&man)]);
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("not made from a design this manifest checks"),
        "{out}"
    );
}

// 6. Non-finite results reported as success.
#[test]
fn f06_gamma_of_zero_subnormal_or_overflowing_models_is_refused_and_designs_are_finite() {
    let m = Maker::new();
    for (text, code, what) in [
        (
            r#"{"a":[[-1.0]],"b":[[1.0]],"c":[[1e300]]}"#,
            3,
            "outside the magnitudes",
        ),
        (
            r#"{"a":[[-1.0]],"b":[[1.0]],"c":[[1e-300]]}"#,
            3,
            "outside the magnitudes",
        ),
        (r#"{"a":[[-1.0]],"b":[[0.0]],"c":[[1.0]]}"#, 4, "gamma is 0"),
    ] {
        let f = m.write("g.json", text);
        for json in [false, true] {
            let mut args = vec!["gain", "--model", s(&f)];
            if json {
                args.push("--json");
            }
            let (c, out, err) = run("gain-cert", &args);
            assert_eq!(c, code, "{text}: {err}");
            assert!(err.contains(what), "{text}: {err}");
            assert!(out.is_empty());
        }
    }
    let out = m.p("d.json");
    let (code, _, err) = run(
        "sei-design",
        &[
            "design",
            "--cert",
            s(&m.p("c.json")),
            "--pub",
            s(&m.pubkey()),
            "--sigma",
            "1e-100",
            "--out",
            s(&out),
        ],
    );
    assert_eq!(code, 4, "{err}");
    assert!(!out.exists());
}

// 7. The probe can be blinded by a huge injection.
#[test]
fn f07_a_probe_that_is_not_small_signal_is_refused() {
    let (code, _, err) = run(
        "grid-sim",
        &[
            "probe-gain",
            &spec("ibr/gfm-pogaku.json"),
            "--set",
            "kiv=462",
            "--amplitude",
            "1e9",
            "--points",
            "5",
        ],
    );
    assert_eq!(code, 4, "{err}");
    assert!(
        err.contains("not small-signal") || err.contains("not a finite positive"),
        "{err}"
    );
}

// 8. Untrusted text reaches the terminal raw.
#[test]
fn f08_untrusted_text_is_escaped_before_it_is_printed() {
    let m = Maker::new();
    let t = std::fs::read_to_string(m.p("c.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&t).unwrap();
    v["signature"]["key_id"] = "x\nvalid: forged \u{1b}[32m".into();
    let f = m.write("forged.json", &v.to_string());
    let (code, out, err) = run(
        "gain-cert",
        &["verify", "--cert", s(&f), "--pub", s(&m.pubkey())],
    );
    assert_eq!(code, 1);
    assert!(out.is_empty());
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(!err.contains('\u{1b}'), "{err}");
    assert!(err.contains("\\u{a}valid: forged"), "{err}");
    // A product label with control characters is refused at certify...
    let (code, _, _) = m.certify("A\u{1b}[2J", &m.p("z.json"), &[]);
    assert_eq!(code, 2);
    // ...and one signed by another tool is printed escaped.
    let key =
        sei_cert::SecretKey::from_file_text(&std::fs::read_to_string(m.key()).unwrap()).unwrap();
    let mut p: sei_cert::Payload = serde_json::from_value(v["payload"].clone()).unwrap();
    p.product = "evil\n\u{1b}[31m".into();
    let f = m.write("evil.json", &sei_cert::sign(&p, &key).unwrap());
    let out = ok(
        "gain-cert",
        &[
            "verify",
            "--cert",
            s(&f),
            "--pub",
            s(&m.pubkey()),
            "--at",
            "2026-06-01",
        ],
    );
    assert_eq!(out.lines().count(), 1, "{out}");
    assert!(!out.contains('\u{1b}'), "{out}");
    let d = m.p("evil.design.json");
    let out = ok(
        "sei-design",
        &[
            "design",
            "--cert",
            s(&f),
            "--pub",
            s(&m.pubkey()),
            "--at",
            "2026-06-01T00:00:00Z",
            "--out",
            s(&d),
        ],
    );
    assert!(!out.contains('\u{1b}') && out.lines().count() == 1, "{out}");
}

// 9. Signed fields that are never checked.
#[test]
fn f09_every_signed_field_is_checked_and_the_issuer_is_bound_to_its_key() {
    let m = Maker::new();
    let key =
        sei_cert::SecretKey::from_file_text(&std::fs::read_to_string(m.key()).unwrap()).unwrap();
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(m.p("c.json")).unwrap()).unwrap();
    let genuine: sei_cert::Payload = serde_json::from_value(v["payload"].clone()).unwrap();
    let mut cases: Vec<(&str, sei_cert::Payload)> = Vec::new();
    let mut p = genuine.clone();
    p.gamma_unit = "kohm".into();
    cases.push(("gamma_unit", p));
    let mut p = genuine.clone();
    p.port.dq = "power-invariant".into();
    cases.push(("port.dq", p));
    let mut p = genuine.clone();
    p.method.algorithm = "guess".into();
    cases.push(("method.algorithm", p));
    let mut p = genuine.clone();
    p.model_commitment.alg = "md5".into();
    cases.push(("model_commitment.alg", p));
    let mut p = genuine.clone();
    p.gamma = "1e-3".into();
    cases.push(("gamma", p));
    for (field, p) in cases {
        let f = m.write("s.json", &sei_cert::sign(&p, &key).unwrap());
        let (code, _, err) = run(
            "gain-cert",
            &[
                "verify",
                "--cert",
                s(&f),
                "--pub",
                s(&m.pubkey()),
                "--at",
                "2026-06-01",
            ],
        );
        assert_eq!(code, 1, "{field}: {err}");
        assert!(err.contains(field), "{field}: {err}");
    }
    // A second trusted key ("other") signs a certificate that says it is acme's.
    ok(
        "gain-cert",
        &["keygen", "--out", s(&m.p("keys")), "--name", "other"],
    );
    let other = sei_cert::SecretKey::from_file_text(
        &std::fs::read_to_string(m.p("keys/other.key")).unwrap(),
    )
    .unwrap();
    let mut p = genuine.clone();
    p.key_id = other.key_id();
    let f = m.write("o.json", &sei_cert::sign(&p, &other).unwrap());
    let (code, _, err) = run(
        "gain-cert",
        &[
            "verify",
            "--cert",
            s(&f),
            "--trust",
            s(&m.p("keys")),
            "--at",
            "2026-06-01",
        ],
    );
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("payload.issuer"), "{err}");
}

// 10. Leftovers and stale files.
#[test]
fn f10_a_failed_certify_leaves_nothing_and_a_run_directory_is_never_a_mix() {
    let m = Maker::new();
    let bad = m.write("unstable.json", r#"{"a":[[1.0]],"b":[[1.0]],"c":[[1.0]]}"#);
    let (code, _, _) = run(
        "gain-cert",
        &[
            "certify",
            "--model",
            s(&bad),
            "--key",
            s(&m.key()),
            "--product",
            "P",
            "--out",
            s(&m.p("u.json")),
        ],
    );
    assert_eq!(code, 4);
    assert!(!m.p("u.json").exists() && !m.p("u.opening.json").exists());

    let out = m.p("run");
    let sc = spec("scenarios/two-ibr.json");
    ok(
        "grid-sim",
        &["run", &sc, "--out", s(&out), "--output-step", "1e-3"],
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let files: Vec<String> = summary["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap().to_string())
        .collect();
    let mut on_disk: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    on_disk.sort();
    let mut listed = files.clone();
    listed.sort();
    assert_eq!(
        on_disk, listed,
        "the summary lists every file it wrote, and only those"
    );
    // A reused directory: refused without --force; with it, a stale figure is gone.
    let (code, _, _) = run(
        "grid-sim",
        &["run", &sc, "--out", s(&out), "--output-step", "1e-3"],
    );
    assert_eq!(code, 5);
    std::fs::write(out.join("old.svg"), "stale").unwrap();
    let (code, _, err) = run(
        "grid-sim",
        &[
            "run",
            &sc,
            "--out",
            s(&out),
            "--output-step",
            "1e-3",
            "--force",
        ],
    );
    assert_eq!(
        code, 5,
        "a file the tool did not write is never deleted: {err}"
    );
    std::fs::remove_file(out.join("old.svg")).unwrap();
    ok(
        "grid-sim",
        &[
            "run",
            &sc,
            "--out",
            s(&out),
            "--output-step",
            "1e-3",
            "--force",
        ],
    );
}

// 11. Malformed reports.
#[test]
fn f11_csv_headers_are_quoted() {
    let d = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(spec("scenarios/two-ibr.json")).unwrap();
    let text = text
        .replace("\"IBR1\"", "\"A,1\"")
        .replace("\"../", &format!("\"{}/", root().join("specs").display()));
    let f = d.path().join("sc.json");
    std::fs::write(&f, text).unwrap();
    let out = d.path().join("o");
    ok(
        "grid-sim",
        &["run", s(&f), "--out", s(&out), "--output-step", "1e-2"],
    );
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.contains("\"A,1.i_od\""), "{header}");
    let first = csv.lines().nth(1).unwrap();
    // RFC 4180: the quoted header has as many fields as each row.
    let fields = |l: &str| {
        let mut n = 1;
        let mut quoted = false;
        for c in l.chars() {
            match c {
                '"' => quoted = !quoted,
                ',' if !quoted => n += 1,
                _ => {}
            }
        }
        n
    };
    assert_eq!(fields(header), fields(first));
}

// 12. Unbounded work.
#[test]
fn f12_unbounded_work_is_refused_with_the_limit_and_its_flag() {
    let m = Maker::new();
    let (code, _, err) = run(
        "grid-sim",
        &[
            "probe-gain",
            &spec("ibr/gfm-pogaku.json"),
            "--points",
            "100000",
        ],
    );
    assert_eq!(code, 2, "{err}");
    let (code, _, err) = run(
        "sei-design",
        &[
            "tradeoff",
            "--cert",
            s(&m.p("c.json")),
            "--pub",
            s(&m.pubkey()),
            "--points",
            "1000000",
        ],
    );
    assert_eq!(code, 2, "{err}");
    let out = m.p("o");
    let (code, _, err) = run(
        "grid-sim",
        &[
            "run",
            &spec("scenarios/two-ibr.json"),
            "--out",
            s(&out),
            "--mode",
            "emt",
            "--step",
            "1e-9",
        ],
    );
    assert_eq!(code, 6, "{err}");
    assert!(err.contains("--max-steps"), "{err}");
    // 100 000 events.
    let mut sc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(spec("scenarios/two-ibr.json")).unwrap())
            .unwrap();
    let ev = sc["events"][0].clone();
    sc["events"] = serde_json::Value::Array(vec![ev; 100_000]);
    let f = m.write(
        "many.json",
        &sc.to_string()
            .replace("\"../", &format!("\"{}/", root().join("specs").display())),
    );
    let (code, _, err) = run("grid-sim", &["run", s(&f), "--out", s(&out)]);
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("events"), "{err}");
    // A 1001-state model is above the default --max-states.
    let n = 1001;
    let row = |i: usize| {
        let mut r = vec!["0"; n];
        r[i] = "-1";
        format!("[{}]", r.join(","))
    };
    let a: Vec<String> = (0..n).map(row).collect();
    let b = vec!["[1]"; n].join(",");
    let c = format!("[[{}]]", vec!["1"; n].join(","));
    let f = m.write(
        "huge.json",
        &format!("{{\"a\":[{}],\"b\":[{b}],\"c\":{c}}}", a.join(",")),
    );
    let (code, _, err) = run("gain-cert", &["gain", "--model", s(&f)]);
    assert_eq!(code, 6, "{err}");
    assert!(err.contains("--max-states"), "{err}");
    assert!(!out.exists());
}

// 13. Inconsistent and unclear refusals.
#[test]
fn f13_refusals_are_consistent_and_name_the_field() {
    let m = Maker::new();
    let cert = m.p("c.json");
    // A string where a number is due: the field, line and column are named.
    let ibr = std::fs::read_to_string(spec("ibr/gfm-pogaku.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&ibr).unwrap();
    v["kiv"] = "390".into();
    let f = m.write("ibr.json", &serde_json::to_string_pretty(&v).unwrap());
    let (code, _, err) = run(
        "gain-cert",
        &["model", "--ibr", s(&f), "--out", s(&m.p("x.json"))],
    );
    assert_eq!(code, 3);
    assert!(err.contains("kiv: invalid type: string \"390\""), "{err}");
    // A bad --tol is a usage error that names --tol.
    let (code, _, err) = run(
        "gain-cert",
        &["gain", "--model", s(&m.p("m.json")), "--tol", "5"],
    );
    assert_eq!(code, 2);
    assert!(err.contains("--tol"), "{err}");
    // A non-UTF-8 certificate is refused (1) by both tools.
    let mut b = bytes(&cert);
    b.insert(10, 0xff);
    let f = m.p("latin.json");
    std::fs::write(&f, b).unwrap();
    let (c1, _, _) = run(
        "gain-cert",
        &["verify", "--cert", s(&f), "--pub", s(&m.pubkey())],
    );
    let (c2, _, _) = run(
        "sei-design",
        &[
            "design",
            "--cert",
            s(&f),
            "--pub",
            s(&m.pubkey()),
            "--out",
            s(&m.p("d.json")),
        ],
    );
    assert_eq!((c1, c2), (1, 1));
    // Negative values are values, not flags.
    let (code, out, err) = run(
        "sei-design",
        &[
            "check", "--gamma", "4.43", "--alpha", "-0.1", "--beta", "1.67", "--kappa", "0.36",
        ],
    );
    assert_eq!(code, 1, "{err}");
    assert!(out.contains("FAILS"), "{out}");
    // Two points at least in a trade-off.
    let (code, _, _) = run(
        "sei-design",
        &[
            "tradeoff",
            "--cert",
            s(&cert),
            "--pub",
            s(&m.pubkey()),
            "--points",
            "0",
        ],
    );
    assert_eq!(code, 2);
    // Opening and closing one line at one instant.
    let mut sc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(spec("scenarios/two-ibr.json")).unwrap())
            .unwrap();
    let mut ev = sc["events"][0].clone();
    let line = ev["close"].clone();
    ev.as_object_mut().unwrap().remove("close");
    ev["open"] = line;
    sc["events"].as_array_mut().unwrap().push(ev);
    let f = m.write(
        "race.json",
        &sc.to_string()
            .replace("\"../", &format!("\"{}/", root().join("specs").display())),
    );
    let (code, _, err) = run("grid-sim", &["eig", s(&f)]);
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("same instant"), "{err}");
    // Duplicate names in a manifest.
    let man = m.write(
        "dup.json",
        r#"{"trusted_keys":["keys/acme.pub"],"certificates":[{"name":"A","file":"c.json"},{"name":"A","file":"c.json"}]}"#,
    );
    let (code, _, err) = run("grid-sim", &["validate", s(&man)]);
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("certificates[1].name"), "{err}");
    // A write failure is exit 5 in every tool.
    let blocked = m.write("afile", "x");
    let inside = blocked.join("o");
    let (c1, _, _) = run(
        "grid-sim",
        &["run", &spec("scenarios/two-ibr.json"), "--out", s(&inside)],
    );
    let (c2, _, _) = run(
        "sei-design",
        &[
            "design",
            "--cert",
            s(&cert),
            "--pub",
            s(&m.pubkey()),
            "--out",
            s(&inside),
        ],
    );
    let (c3, _, _) = m.certify("P", &inside, &[]);
    assert_eq!((c1, c2, c3), (5, 5, 5));
}

// 14. README: the files the manufacturer's walk-through creates are ignored by git.
#[test]
fn f14_the_secret_files_of_the_readme_are_git_ignored() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    for secret in [
        "keys/acme.key",
        "acme-gfm.model.json",
        "acme-gfm.cert.opening.json",
    ] {
        assert!(
            readme.contains(secret.split('/').next_back().unwrap()),
            "{secret} is named in the README"
        );
        let o = Command::new("git")
            .args(["check-ignore", "-q", secret])
            .current_dir(root())
            .status();
        if let Ok(st) = o {
            // Outside a git checkout (a source tarball) there is nothing to check.
            if st.code() != Some(128) {
                assert!(st.success(), "{secret} is not ignored by .gitignore");
            }
        }
    }
    // The binaries are on PATH before the first walk-through command uses them.
    let path = readme
        .find("export PATH=\"$PWD/target/release:$PATH\"")
        .expect("the README puts the binaries on PATH");
    assert!(path < readme.find("gain-cert keygen").unwrap());
}

// Found by an adversarial review after the fixes above; each failed before its fix.

#[test]
fn r01_names_cannot_write_outside_the_run_directory() {
    let d = tempfile::tempdir().unwrap();
    for name in ["../../evil", "/tmp/pwn", "a\u{202e}b", ".hidden"] {
        let text = std::fs::read_to_string(spec("scenarios/two-ibr.json"))
            .unwrap()
            .replace("\"IBR1\"", &serde_json::to_string(name).unwrap())
            .replace("\"../", &format!("\"{}/", root().join("specs").display()));
        let f = d.path().join("sc.json");
        std::fs::write(&f, text).unwrap();
        let (code, _, err) = run("grid-sim", &["run", s(&f), "--out", s(&d.path().join("o"))]);
        assert_eq!(code, 3, "{name}: {err}");
        assert!(err.contains("ibrs[0].name"), "{err}");
    }
    assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
}

#[test]
fn r02_outputs_cannot_replace_trusted_keys_or_delete_inputs() {
    let m = Maker::new();
    let pubk = bytes(&m.pubkey());
    let (code, _, err) = run(
        "sei-design",
        &[
            "design",
            "--cert",
            s(&m.p("c.json")),
            "--trust",
            s(&m.p("keys")),
            "--out",
            s(&m.pubkey()),
            "--force",
        ],
    );
    assert_eq!(code, 5, "{err}");
    assert_eq!(bytes(&m.pubkey()), pubk);
    // A crafted report.json listing the manifest's own inputs.
    let dir = m.p("gate");
    std::fs::create_dir(&dir).unwrap();
    std::fs::copy(m.p("c.json"), dir.join("c.json")).unwrap();
    std::fs::copy(m.pubkey(), dir.join("acme.pub")).unwrap();
    std::fs::write(
        dir.join("v.json"),
        r#"{"trusted_keys":["acme.pub"],"certificates":[{"name":"A","file":"c.json"}]}"#,
    )
    .unwrap();
    std::fs::write(
        dir.join("report.json"),
        r#"{"files":["c.json","acme.pub","v.json"]}"#,
    )
    .unwrap();
    let (code, _, err) = run(
        "grid-sim",
        &[
            "validate",
            s(&dir.join("v.json")),
            "--out",
            s(&dir),
            "--force",
            "--at",
            "2026-06-01",
        ],
    );
    assert_eq!(code, 5, "{err}");
    assert!(
        dir.join("c.json").exists() && dir.join("acme.pub").exists() && dir.join("v.json").exists()
    );
    // A refused --out-dir leaves no directory behind.
    let od = m.p("designs");
    let (code, _, _) = run(
        "sei-design",
        &[
            "design",
            "--cert",
            s(&m.p("c.json")),
            "--cert",
            s(&m.p("c.json")),
            "--pub",
            s(&m.pubkey()),
            "--out-dir",
            s(&od),
        ],
    );
    assert_eq!(code, 5);
    assert!(!od.exists());
    // `--out .` is refused before any work.
    let (code, _, err) = run(
        "grid-sim",
        &[
            "run",
            &spec("scenarios/two-ibr.json"),
            "--out",
            ".",
            "--force",
        ],
    );
    assert_eq!(code, 5, "{err}");
}

#[test]
fn r03_two_trusted_keys_of_one_name_are_refused() {
    let m = Maker::new();
    ok(
        "gain-cert",
        &["keygen", "--out", s(&m.p("evil")), "--name", "acme"],
    );
    std::fs::create_dir(m.p("trust")).unwrap();
    std::fs::copy(m.pubkey(), m.p("trust/acme.pub")).unwrap();
    std::fs::copy(m.p("evil/acme.pub"), m.p("trust/evil.pub")).unwrap();
    let (code, _, err) = run(
        "gain-cert",
        &[
            "verify",
            "--cert",
            s(&m.p("c.json")),
            "--trust",
            s(&m.p("trust")),
        ],
    );
    assert_eq!(code, 3, "{err}");
    let (code, _, err) = run(
        "gain-cert",
        &[
            "verify",
            "--cert",
            s(&m.p("c.json")),
            "--pub",
            s(&m.pubkey()),
            "--pub",
            s(&m.p("evil/acme.pub")),
        ],
    );
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("two different trusted keys"), "{err}");
}

#[test]
fn r04_extreme_times_rates_and_special_files_end_cleanly() {
    let m = Maker::new();
    let (code, _, err) = run(
        "gain-cert",
        &[
            "verify",
            "--cert",
            s(&m.p("c.json")),
            "--pub",
            s(&m.pubkey()),
            "--at",
            "9999-12-31T23:59:59Z",
        ],
    );
    assert_eq!(code, 2, "a time outside 1970-9998 is a usage error: {err}");
    assert!(!err.contains("panicked"), "{err}");
    let (code, err) = run_within(
        "gain-cert",
        &["verify", "--cert", "/dev/zero", "--pub", s(&m.pubkey())],
        Duration::from_secs(20),
    );
    assert_eq!(code, 3, "{err}");
    let (code, err) = run_within(
        "grid-sim",
        &[
            "probe-gain",
            &spec("ibr/gfm-pogaku.json"),
            "--set",
            "omega_c=1e-6",
            "--points",
            "3",
        ],
        Duration::from_secs(20),
    );
    assert_eq!(
        code, 6,
        "a tiny omega_c starts the probe's band near 0 Hz: {err}"
    );
    let (code, err) = run_within(
        "grid-sim",
        &[
            "probe-gain",
            &spec("ibr/gfm-pogaku.json"),
            "--set",
            "omega_c=1e-300",
        ],
        Duration::from_secs(20),
    );
    assert_eq!(code, 3, "outside the physical range: {err}");
    let mut sc: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(spec("scenarios/two-ibr-noise-30db.json")).unwrap(),
    )
    .unwrap();
    let text = sc.to_string();
    assert!(text.contains("rate_hz"), "the noise scenario has a rate");
    for ibr in sc["ibrs"].as_array_mut().unwrap() {
        if let Some(n) = ibr.pointer_mut("/sei/noise/rate_hz") {
            *n = 1e300.into();
        }
    }
    let f = m.write(
        "noise.json",
        &sc.to_string()
            .replace("\"../", &format!("\"{}/", root().join("specs").display())),
    );
    let (code, err) = run_within(
        "grid-sim",
        &["run", s(&f), "--out", s(&m.p("n"))],
        Duration::from_secs(20),
    );
    assert_eq!(code, 3, "{err}");
}

#[test]
fn r05_signed_fields_have_one_spelling() {
    let m = Maker::new();
    let key =
        sei_cert::SecretKey::from_file_text(&std::fs::read_to_string(m.key()).unwrap()).unwrap();
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(m.p("c.json")).unwrap()).unwrap();
    let mut cases: Vec<(&str, serde_json::Value)> = Vec::new();
    let mut p = v["payload"].clone();
    p["expires_at"] = serde_json::Value::Null;
    cases.push(("expires_at", p));
    let mut p = v["payload"].clone();
    p["gamma"] = "0004.5".into();
    cases.push(("gamma", p));
    let mut p = v["payload"].clone();
    p["method"]["rel_tol"] = "+1e-3".into();
    cases.push(("rel_tol", p));
    let mut p = v["payload"].clone();
    p["issued_at"] = "2026-01-01t00:00:00z".into();
    cases.push(("issued_at", p));
    let mut p = v["payload"].clone();
    p["product"] = "\u{200b}".into();
    cases.push(("product", p));
    for (field, payload) in cases {
        // Sign the raw payload as given (the library's Payload type cannot hold some of them).
        let canon = sei_cert::jcs::canonicalize(&payload).unwrap();
        let mut msg = sei_cert::certificate::SIGNING_PREFIX.to_vec();
        msg.extend_from_slice(&canon);
        let sig = key.sign(&msg);
        use base64::Engine;
        let file = serde_json::json!({"payload": payload, "signature": {"alg": "ed25519", "key_id": key.key_id(), "value": base64::engine::general_purpose::STANDARD.encode(sig.to_bytes())}});
        let f = m.write("x.json", &file.to_string());
        let (code, _, err) = run(
            "gain-cert",
            &[
                "verify",
                "--cert",
                s(&f),
                "--pub",
                s(&m.pubkey()),
                "--at",
                "2026-06-01",
            ],
        );
        assert_eq!(code, 1, "{field}: {err}");
        assert!(
            err.contains(field) || err.contains("gamma"),
            "{field}: {err}"
        );
    }
}

#[test]
fn r06_values_from_the_command_line_are_usage_errors() {
    let m = Maker::new();
    for sigma in ["nan", "inf", "-0", "0"] {
        let (code, _, err) = run(
            "sei-design",
            &[
                "design",
                "--cert",
                s(&m.p("c.json")),
                "--pub",
                s(&m.pubkey()),
                "--sigma",
                sigma,
                "--out",
                s(&m.p("d.json")),
            ],
        );
        assert_eq!(code, 2, "{sigma}: {err}");
    }
    let (code, _, err) = run(
        "grid-sim",
        &[
            "probe-gain",
            &spec("ibr/gfm-pogaku.json"),
            "--set",
            "kiv=400",
            "--set",
            "kiv=500",
        ],
    );
    assert_eq!(code, 2, "{err}");
    // Names from a model file are escaped when printed.
    let f = m.write(
        "pl.json",
        r#"[{"name":"evil\u001b[2J\u202e\nfake","a":[[-1.0]],"b":[[1.0]],"c":[[1.0]]}]"#,
    );
    let out = ok("gain-cert", &["gain", "--model", s(&f)]);
    assert!(
        !out.contains('\u{1b}') && !out.contains('\u{202e}'),
        "{out}"
    );
    let out = ok("gain-cert", &["gain", "--model", s(&f), "--json"]);
    assert!(!out.contains('\u{202e}'), "{out}");
}

// Found by the second review round; each failed before its fix.

#[test]
fn r07_fleet_trust_dirs_special_files_and_run_inputs_are_protected() {
    let m = Maker::new();
    let pubk = bytes(&m.pubkey());
    let fleet = m.write(
        "fleet.json",
        r#"{"trust":"keys","ibrs":[{"cert":"c.json","out":"keys/acme.pub"}]}"#,
    );
    let (code, _, err) = run("sei-design", &["design", "--fleet", s(&fleet), "--force"]);
    assert_eq!(code, 5, "{err}");
    assert_eq!(bytes(&m.pubkey()), pubk);
    // A public key file is never replaced, even by a command that does not read it.
    let (code, _, err) = m.certify(
        "P",
        &m.pubkey(),
        &["--opening", s(&m.p("o9.json")), "--force"],
    );
    assert_eq!(code, 5, "{err}");
    assert_eq!(bytes(&m.pubkey()), pubk);
    // A FIFO as an output (with --force) is never replaced, and as an input is refused.
    let fifo = m.p("fifo");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let (code, _, err) = run(
        "sei-design",
        &[
            "design",
            "--cert",
            s(&m.p("c.json")),
            "--pub",
            s(&m.pubkey()),
            "--out",
            s(&fifo),
            "--force",
        ],
    );
    assert_eq!(code, 5, "{err}");
    let (code, err) = run_within(
        "grid-sim",
        &["probe-gain", s(&fifo)],
        Duration::from_secs(20),
    );
    assert_eq!(code, 3, "{err}");
    // A scenario whose parameter file lies in the run directory: --force refuses.
    let d = m.p("run");
    std::fs::create_dir(&d).unwrap();
    std::fs::copy(spec("ibr/gfm-pogaku.json"), d.join("summary.json")).unwrap();
    let text = std::fs::read_to_string(spec("scenarios/two-ibr.json"))
        .unwrap()
        .replace(
            "\"../ibr/gfm-pogaku.json\"",
            &serde_json::to_string(&d.join("summary.json").display().to_string()).unwrap(),
        )
        .replace("\"../", &format!("\"{}/", root().join("specs").display()));
    let f = m.write("s2.json", &text);
    let (code, _, err) = run("grid-sim", &["run", s(&f), "--out", s(&d), "--force"]);
    assert_eq!(code, 5, "{err}");
    assert!(d.join("summary.json").exists());
}

#[test]
fn r08_far_times_product_lines_and_messages_are_bounded() {
    let m = Maker::new();
    let key =
        sei_cert::SecretKey::from_file_text(&std::fs::read_to_string(m.key()).unwrap()).unwrap();
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(m.p("c.json")).unwrap()).unwrap();
    let mut p: sei_cert::Payload = serde_json::from_value(v["payload"].clone()).unwrap();
    p.expires_at = Some("9999-12-31T23:59:59-23:59".into());
    let f = m.write("far.json", &sei_cert::sign(&p, &key).unwrap());
    let (code, _, err) = run(
        "gain-cert",
        &["verify", "--cert", s(&f), "--pub", s(&m.pubkey())],
    );
    assert_eq!(code, 1, "{err}");
    for at in ["9999-12-31T23:59:59-23:59", "0000-01-01T00:00:00+23:59"] {
        let (code, _, err) = m.certify("P", &m.p("t.json"), &["--issued-at", at]);
        assert_eq!(code, 2, "{at}: {err}");
    }
    // 2000 one-state models: above the work of one --max-states model.
    let one = r#"{"a":[[-1.0]],"b":[[1.0]],"c":[[1.0]]}"#;
    let f = m.write("line.json", &format!("[{}]", vec![one; 2000].join(",")));
    let (code, _, err) = run("gain-cert", &["gain", "--model", s(&f)]);
    assert_eq!(code, 3, "{err}");
    // An unknown field with an escape sequence in its name is escaped in the message.
    let f = m.write("u.json", "{\"ibrs\": [], \"x\\u001b[2J\": 1}");
    let (code, _, err) = run("grid-sim", &["eig", s(&f)]);
    assert_eq!(code, 3);
    assert!(!err.contains('\u{1b}'), "{err}");
    let (code, _, err) = run(
        "sei-design",
        &[
            "check", "--gamma", "nan", "--alpha", "1", "--beta", "1", "--kappa", "1",
        ],
    );
    assert_eq!(code, 2, "{err}");
}

// Found by the third review round; each failed before its fix.

#[test]
fn r09_array_forms_wide_models_loose_gates_and_huge_parameters_are_refused() {
    let m = Maker::new();
    // An opening (or a certificate) written as a JSON array is not accepted, and such a
    // file is still never replaced.
    let o: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(m.p("c.opening.json")).unwrap()).unwrap();
    let arr: Vec<serde_json::Value> = ["type", "product", "salt_hex", "commitment"]
        .iter()
        .map(|k| o[*k].clone())
        .collect();
    let f = m.write("op.json", &serde_json::to_string(&arr).unwrap());
    let (code, _, err) = run(
        "gain-cert",
        &[
            "audit",
            "--cert",
            s(&m.p("c.json")),
            "--opening",
            s(&f),
            "--model",
            s(&m.p("m.json")),
            "--pub",
            s(&m.pubkey()),
        ],
    );
    assert_eq!(code, 3, "{err}");
    let before = bytes(&f);
    let (code, _, err) = m.certify("P", &f, &["--opening", s(&m.p("n.json")), "--force"]);
    assert_eq!(code, 5, "{err}");
    assert_eq!(bytes(&f), before);
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(m.p("c.json")).unwrap()).unwrap();
    let f = m.write(
        "carr.json",
        &serde_json::to_string(&vec![c["payload"].clone(), c["signature"].clone()]).unwrap(),
    );
    let (code, _, _) = run(
        "gain-cert",
        &["verify", "--cert", s(&f), "--pub", s(&m.pubkey())],
    );
    assert_eq!(code, 1);
    // A one-state model with 1000 inputs and outputs is above the size limit.
    let n = 1000;
    let b = format!("[[{}]]", vec!["1"; n].join(","));
    let c = format!("[{}]", vec!["[1]"; n].join(","));
    let f = m.write(
        "wide.json",
        &format!("{{\"a\":[[-1]],\"b\":{b},\"c\":{c}}}"),
    );
    let (code, _, err) = run("gain-cert", &["gain", "--model", s(&f)]);
    assert_eq!(code, 6, "{err}");
    // A gate whose probe tolerance checks nothing.
    let man = m.write(
        "v.json",
        r#"{"trusted_keys":["keys/acme.pub"],"certificates":[{"name":"A","file":"c.json"}],"probe_tolerance":1e300}"#,
    );
    let (code, _, err) = run("grid-sim", &["validate", s(&man)]);
    assert_eq!(code, 3, "{err}");
    // A parameter far outside physics is refused naming it, before any model is written.
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(spec("ibr/gfm-pogaku.json")).unwrap())
            .unwrap();
    v["kic"] = 1.7e308.into();
    let f = m.write("ibr.json", &v.to_string());
    let (code, _, err) = run(
        "gain-cert",
        &["model", "--ibr", s(&f), "--out", s(&m.p("x.json"))],
    );
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("kic"), "{err}");
    assert!(!m.p("x.json").exists());
    // A system above --max-states is refused before any equilibrium is solved.
    let (code, _, err) = run(
        "grid-sim",
        &["eig", &spec("scenarios/ten-ibr.json"), "--max-states", "10"],
    );
    assert_eq!(code, 6, "{err}");
}
