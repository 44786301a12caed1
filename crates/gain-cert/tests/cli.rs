//! `gain-cert` as a user runs it: round trips, refusals and bad input.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_gain-cert"))
}

fn spec(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../specs")
        .join(rel)
}

struct Out {
    code: i32,
    stdout: String,
    stderr: String,
}

fn run(args: &[&str]) -> Out {
    let o = bin().args(args).output().unwrap();
    Out {
        code: o.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&o.stdout).into(),
        stderr: String::from_utf8_lossy(&o.stderr).into(),
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// keygen + model for the Pogaku inverter in a fresh directory.
fn setup() -> (tempfile::TempDir, PathBuf, PathBuf, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let keys = dir.path().join("keys");
    let r = run(&["keygen", "--out", s(&keys), "--name", "acme"]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let model = dir.path().join("model.json");
    let r = run(&[
        "model",
        "--ibr",
        s(&spec("ibr/gfm-pogaku.json")),
        "--out",
        s(&model),
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    (dir, keys.join("acme.key"), keys.join("acme.pub"), model)
}

fn certify(dir: &Path, model: &Path, key: &Path, extra: &[&str]) -> PathBuf {
    let cert = dir.join("cert.json");
    let mut args = vec![
        "certify",
        "--model",
        s(model),
        "--key",
        s(key),
        "--product",
        "ACME GFM-10",
        "--out",
        s(&cert),
    ];
    args.extend_from_slice(extra);
    let r = run(&args);
    assert_eq!(r.code, 0, "{}", r.stderr);
    cert
}

#[test]
fn paper_gains_from_the_cli() {
    for (file, expected) in [("ibr/gfm-pogaku.json", 4.43), ("ibr/gfm-kiv78.json", 2.93)] {
        let dir = tempfile::tempdir().unwrap();
        let model = dir.path().join("m.json");
        assert_eq!(
            run(&["model", "--ibr", s(&spec(file)), "--out", s(&model)]).code,
            0
        );
        let r = run(&["gain", "--model", s(&model), "--json"]);
        assert_eq!(r.code, 0, "{}", r.stderr);
        let v: serde_json::Value = serde_json::from_str(&r.stdout).unwrap();
        let g = v["gamma"].as_f64().unwrap();
        assert!((g - expected).abs() < 0.005, "{file}: {g}");
        assert!(v["gamma_lower"].as_f64().unwrap() <= g);
        assert!(v["peak_rad_s"].as_f64().unwrap() > 0.0);
        assert_eq!(v["upper_bound_confirmed"], true);
    }
}

#[test]
fn product_line_array_gives_array_and_certificate_covers_the_worst() {
    let dir = tempfile::tempdir().unwrap();
    let mut models = Vec::new();
    for f in ["ibr/gfm-pogaku.json", "ibr/gfm-kiv78.json"] {
        let m = dir
            .path()
            .join(format!("m-{}", f.trim_start_matches("ibr/")));
        assert_eq!(
            run(&["model", "--ibr", s(&spec(f)), "--out", s(&m)]).code,
            0
        );
        models.push(
            serde_json::from_str::<serde_json::Value>(&std::fs::read_to_string(&m).unwrap())
                .unwrap(),
        );
    }
    let line = dir.path().join("line.json");
    std::fs::write(&line, serde_json::to_string(&models).unwrap()).unwrap();
    let r = run(&["gain", "--model", s(&line), "--json"]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let v: serde_json::Value = serde_json::from_str(&r.stdout).unwrap();
    let arr = v.as_array().unwrap();
    assert_eq!(arr.len(), 2);
    let worst = arr
        .iter()
        .map(|x| x["gamma"].as_f64().unwrap())
        .fold(0.0, f64::max);
    let keys = dir.path().join("k");
    assert_eq!(
        run(&["keygen", "--out", s(&keys), "--name", "acme"]).code,
        0
    );
    let cert = certify(dir.path(), &line, &keys.join("acme.key"), &[]);
    let c: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cert).unwrap()).unwrap();
    let g: f64 = c["payload"]["gamma"].as_str().unwrap().parse().unwrap();
    assert!(g >= worst && g <= worst * (1.0 + 2e-6), "{g} vs {worst}");
}

#[test]
fn round_trip_and_certificate_reveals_nothing_of_the_model() {
    let (dir, key, public, model) = setup();
    let cert = certify(dir.path(), &model, &key, &["--expires", "2099-01-01"]);
    let r = run(&["verify", "--cert", s(&cert), "--pub", s(&public)]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    assert!(r.stdout.contains("valid"));
    let text = std::fs::read_to_string(&cert).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let g: f64 = v["payload"]["gamma"].as_str().unwrap().parse().unwrap();
    assert!((4.4276877..4.4277).contains(&g), "{g}");
    // None of the model's numbers, no dimension, no peak frequency. The key id, the
    // commitment digest and the signature are random-looking hex/base64 of fixed length
    // (checked here), which can contain a short digit run like "2e4" by chance; the search
    // for model numbers runs on the rest of the certificate.
    let hex = |x: &serde_json::Value, len: usize| {
        let t = x.as_str().unwrap();
        assert!(
            t.len() == len && t.chars().all(|c| c.is_ascii_hexdigit()),
            "{t}"
        );
    };
    hex(&v["payload"]["key_id"], 64);
    hex(&v["payload"]["model_commitment"]["digest"], 64);
    hex(&v["signature"]["key_id"], 64);
    let sig = v["signature"]["value"].as_str().unwrap();
    assert_eq!(sig.len(), 88, "base64 of a 64-byte Ed25519 signature");
    let mut scrubbed = v.clone();
    scrubbed["payload"]["key_id"] = "".into();
    scrubbed["payload"]["model_commitment"]["digest"] = "".into();
    scrubbed["signature"] = serde_json::Value::Null;
    let text = scrubbed.to_string();
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&model).unwrap()).unwrap();
    for key in ["a", "b", "c"] {
        for row in m[key].as_array().unwrap() {
            for x in row.as_array().unwrap() {
                let x = x.as_f64().unwrap();
                if x == 0.0 || x.abs() == 1.0 {
                    continue;
                }
                for repr in [format!("{x}"), format!("{x:e}"), format!("{}", x.abs())] {
                    if repr.trim_start_matches('-').len() >= 3 {
                        assert!(
                            !text.contains(&repr),
                            "certificate contains model entry {repr}"
                        );
                    }
                }
            }
        }
    }
    for leak in [
        "states", "\"n\"", "3693", "587.9", "peak", "phi_d", "matrix",
    ] {
        assert!(!text.contains(leak), "certificate contains {leak}");
    }
    let payload = v["payload"].as_object().unwrap();
    let mut keys: Vec<&str> = payload.keys().map(String::as_str).collect();
    keys.sort();
    assert_eq!(
        keys,
        [
            "expires_at",
            "format",
            "gamma",
            "gamma_unit",
            "issued_at",
            "issuer",
            "key_id",
            "method",
            "model_commitment",
            "port",
            "product"
        ]
    );
    // inspect prints the payload
    let r = run(&["inspect", "--cert", s(&cert)]);
    assert_eq!(r.code, 0);
    assert!(r.stdout.contains("\"gamma\""));
    // audit: the opening and the model open the commitment; another model does not
    let opening = cert.with_extension("opening.json");
    let r = run(&[
        "audit",
        "--cert",
        s(&cert),
        "--opening",
        s(&opening),
        "--model",
        s(&model),
        "--pub",
        s(&public),
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let other = dir.path().join("other.json");
    assert_eq!(
        run(&[
            "model",
            "--ibr",
            s(&spec("ibr/gfm-kiv78.json")),
            "--out",
            s(&other)
        ])
        .code,
        0
    );
    let r = run(&[
        "audit",
        "--cert",
        s(&cert),
        "--opening",
        s(&opening),
        "--model",
        s(&other),
        "--pub",
        s(&public),
    ]);
    assert_eq!(r.code, 1);
}

#[test]
fn keys_are_private_and_never_printed() {
    let (_dir, key, public, _model) = setup();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        assert_eq!(
            std::fs::metadata(&key).unwrap().permissions().mode() & 0o777,
            0o600
        );
        assert_eq!(
            std::fs::metadata(&public).unwrap().permissions().mode() & 0o777,
            0o644
        );
    }
    let original = std::fs::read_to_string(&key).unwrap();
    let secret: serde_json::Value = serde_json::from_str(&original).unwrap();
    let hex = secret["secret_key_hex"].as_str().unwrap().to_string();
    let dir = key.parent().unwrap();
    // refuses to overwrite
    let r = run(&["keygen", "--out", s(dir), "--name", "acme"]);
    assert_ne!(r.code, 0);
    assert!(r.stderr.contains("acme.key"));
    assert_eq!(std::fs::read_to_string(&key).unwrap(), original);
    // a fresh keygen does not print the secret
    let r = run(&["keygen", "--out", s(dir), "--name", "other"]);
    assert_eq!(r.code, 0);
    let other: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("other.key")).unwrap()).unwrap();
    let other_hex = other["secret_key_hex"].as_str().unwrap();
    assert!(!r.stdout.contains(other_hex) && !r.stderr.contains(other_hex));
    assert!(!r.stdout.contains(&hex));
}

#[test]
fn tampered_certificates_are_refused_whichever_byte() {
    let (dir, key, public, model) = setup();
    let cert = certify(dir.path(), &model, &key, &[]);
    let text = std::fs::read_to_string(&cert).unwrap();
    // Reformatting is not tampering: the payload is canonicalised before verification.
    let reformatted = dir.path().join("reformatted.json");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    std::fs::write(&reformatted, serde_json::to_string(&v).unwrap()).unwrap();
    assert_eq!(
        run(&["verify", "--cert", s(&reformatted), "--pub", s(&public)]).code,
        0
    );
    // Change one byte inside each payload value: every such change is refused.
    let start = text.find("\"payload\"").unwrap();
    let end = text.find("\"signature\"").unwrap();
    let bytes = text.as_bytes();
    let mut tried = 0;
    for i in start..end {
        let c = bytes[i];
        if !c.is_ascii_alphanumeric() {
            continue;
        }
        // only bytes inside string values (skip member names by requiring a ':' earlier on the line)
        let line_start = text[..i].rfind('\n').unwrap_or(0);
        let colon = text[line_start..i].find(": ");
        if colon.is_none() {
            continue;
        }
        let mut t = bytes.to_vec();
        t[i] = if c == b'1' {
            b'2'
        } else if c.is_ascii_digit() {
            b'1'
        } else if c == b'a' {
            b'b'
        } else {
            b'a'
        };
        let tampered = dir.path().join("t.json");
        std::fs::write(&tampered, &t).unwrap();
        let r = run(&["verify", "--cert", s(&tampered), "--pub", s(&public)]);
        assert_eq!(r.code, 1, "byte {i} ({}) change accepted", c as char);
        assert!(!r.stderr.contains("panicked"));
        tried += 1;
    }
    assert!(tried > 50, "only {tried} bytes tried");
    // the signature itself
    let sig_at = text.find("\"value\": \"").unwrap() + 10;
    let mut t = text.clone().into_bytes();
    t[sig_at] = if t[sig_at] == b'A' { b'B' } else { b'A' };
    let tampered = dir.path().join("t.json");
    std::fs::write(&tampered, &t).unwrap();
    let r = run(&["verify", "--cert", s(&tampered), "--pub", s(&public)]);
    assert_eq!(r.code, 1);
    assert!(r.stderr.contains("altered"), "{}", r.stderr);
}

#[test]
fn wrong_key_and_expired_certificates_are_refused() {
    let (dir, key, _public, model) = setup();
    let cert = certify(dir.path(), &model, &key, &[]);
    let other = dir.path().join("other");
    assert_eq!(
        run(&["keygen", "--out", s(&other), "--name", "rival"]).code,
        0
    );
    let r = run(&[
        "verify",
        "--cert",
        s(&cert),
        "--pub",
        s(&other.join("rival.pub")),
    ]);
    assert_eq!(r.code, 1);
    assert!(r.stderr.contains("unknown key"), "{}", r.stderr);

    let old = dir.path().join("old.json");
    let r = run(&[
        "certify",
        "--model",
        s(&model),
        "--key",
        s(&key),
        "--product",
        "x",
        "--issued-at",
        "2020-01-01T00:00:00Z",
        "--expires",
        "2021-01-01",
        "--out",
        s(&old),
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let r = run(&["verify", "--cert", s(&old), "--pub", s(&_public)]);
    assert_eq!(r.code, 1);
    assert!(
        r.stderr.contains("expired at 2021-01-01T00:00:00Z"),
        "{}",
        r.stderr
    );
    // valid as of a time inside its window
    assert_eq!(
        run(&[
            "verify",
            "--cert",
            s(&old),
            "--pub",
            s(&_public),
            "--at",
            "2020-06-01"
        ])
        .code,
        0
    );
}

/// Each bad model file: one-line error naming the file and the field, non-zero exit,
/// no panic, nothing written.
#[test]
fn bad_model_files_are_refused_cleanly() {
    let (dir, key, _public, _model) = setup();
    let ok_b = "[[0],[1]]";
    let cases: Vec<(&str, String, &str)> = vec![
        ("malformed", "{\"a\": [[1,2]".into(), "malformed JSON"),
        ("missing", "{\"a\": [[-1]], \"b\": [[1]]}".into(), "c: missing"),
        ("extra-dim", "{\"a\": [[[-1]]], \"b\": [[1]], \"c\": [[1]]}".into(), "a: row 1, column 1: must be a number"),
        ("ragged", format!("{{\"a\": [[-1,0],[0]], \"b\": {ok_b}, \"c\": [[1,0]]}}"), "a: row 1 has 1 entries"),
        ("nan", "{\"a\": [[NaN]], \"b\": [[1]], \"c\": [[1]]}".into(), "malformed JSON"),
        ("inf", "{\"a\": [[-1e999]], \"b\": [[1]], \"c\": [[1]]}".into(), "malformed JSON"),
        ("string", "{\"a\": [[\"x\"]], \"b\": [[1]], \"c\": [[1]]}".into(), "a: row 1, column 1: must be a number"),
        ("empty", "{\"a\": [], \"b\": [], \"c\": []}".into(), "a: the model has no states"),
        ("empty-array", "[]".into(), "empty array"),
        ("nonsquare", "{\"a\": [[-1,0]], \"b\": [[1]], \"c\": [[1,0]]}".into(), "a: A must be square"),
        ("b-mismatch", "{\"a\": [[-1,0],[0,-2]], \"b\": [[1]], \"c\": [[1,0]]}".into(), "b: B has 1 rows, A has 2 states"),
        ("c-mismatch", format!("{{\"a\": [[-1,0],[0,-2]], \"b\": {ok_b}, \"c\": [[1]]}}"), "c: C has 1 columns"),
        ("d-mismatch", format!("{{\"a\": [[-1,0],[0,-2]], \"b\": {ok_b}, \"c\": [[1,0]], \"d\": [[1,2]]}}"), "d: D is 1x2, expected 1x1"),
        ("second-of-array", "[{\"a\": [[-1]], \"b\": [[1]], \"c\": [[1]]}, {\"a\": [[-1]], \"b\": [[1,2]], \"c\": [[1]], \"d\": [[0]]}]".into(), "[1].d: D is 1x1, expected 1x2"),
        ("unstable", format!("{{\"a\": [[1,0],[0,-2]], \"b\": {ok_b}, \"c\": [[1,0]]}}"), "a: A is not Hurwitz to working precision: eigenvalue +1.000000e0"),
        ("marginal", format!("{{\"a\": [[0,1],[-1,0]], \"b\": {ok_b}, \"c\": [[1,0]]}}"), "a: A is not Hurwitz"),
        ("integrator", format!("{{\"a\": [[0,0],[0,-2]], \"b\": {ok_b}, \"c\": [[1,0]]}}"), "a: A is not Hurwitz"),
    ];
    for (label, body, expect) in &cases {
        let f = dir.path().join(format!("{label}.json"));
        std::fs::write(&f, body).unwrap();
        for cmd in ["gain", "certify"] {
            let out = dir.path().join(format!("{label}.cert.json"));
            let r = if cmd == "gain" {
                run(&["gain", "--model", s(&f)])
            } else {
                run(&[
                    "certify",
                    "--model",
                    s(&f),
                    "--key",
                    s(&key),
                    "--product",
                    "p",
                    "--out",
                    s(&out),
                ])
            };
            assert_ne!(r.code, 0, "{label}/{cmd} accepted");
            assert!(
                !r.stderr.contains("panicked"),
                "{label}/{cmd}: {}",
                r.stderr
            );
            assert_eq!(
                r.stderr.trim().lines().count(),
                1,
                "{label}/{cmd}: {}",
                r.stderr
            );
            assert!(
                r.stderr.contains(s(&f)),
                "{label}/{cmd} does not name the file: {}",
                r.stderr
            );
            assert!(
                r.stderr.contains(expect),
                "{label}/{cmd}: expected `{expect}` in: {}",
                r.stderr
            );
            assert!(
                !out.exists() && !out.with_extension("opening.json").exists(),
                "{label}: wrote output"
            );
        }
    }
}

#[test]
fn size_limit_and_wrong_key_type_are_refused() {
    let (dir, key, public, model) = setup();
    let r = run(&["gain", "--model", s(&model), "--max-states", "4"]);
    assert_eq!(r.code, 6, "work above a limit is exit 6");
    assert!(
        r.stderr
            .contains("8 states, inputs and outputs (about 0 s of work), above the limit of 4"),
        "{}",
        r.stderr
    );
    let out = dir.path().join("c.json");
    let r = run(&[
        "certify",
        "--model",
        s(&model),
        "--key",
        s(&public),
        "--product",
        "p",
        "--out",
        s(&out),
    ]);
    assert_eq!(r.code, 3);
    assert!(
        r.stderr.contains("wrong key type") && r.stderr.contains("acme.pub"),
        "{}",
        r.stderr
    );
    assert!(!out.exists());
    let cert = certify(dir.path(), &model, &key, &[]);
    let r = run(&["verify", "--cert", s(&cert), "--pub", s(&key)]);
    assert_eq!(r.code, 3);
    assert!(r.stderr.contains("wrong key type"));
    // bad IBR parameter file: negative inductance, unknown field
    for (body, expect) in [
        (
            r#"{"kind":"gfl","lf":-1,"rf":0.1,"cf":5e-5,"lc":3.5e-4,"rc":0.03,"kpc":10.5,"kic":16000,"kpp":0.37,"kip":2.14,"p_ref":2500,"q_ref":0,"omega_0":314.16,"v0":311.1}"#,
            "lf: must be a positive number in [1e-12, 1e12]",
        ),
        (
            r#"{"kind":"gfl","lf":1e-3,"rf":0.1,"cf":5e-5,"lc":3.5e-4,"rc":0.03,"kpc":10.5,"kic":16000,"kpp":0.37,"kip":2.14,"p_ref":2500,"q_ref":0,"omega_0":314.16,"v0":311.1,"kxx":1}"#,
            "unknown field `kxx`",
        ),
        (r#"{"kind":"pv"}"#, "kind: \"pv\" is not \"gfm\" or \"gfl\""),
    ] {
        let f = dir.path().join("ibr.json");
        std::fs::write(&f, body).unwrap();
        let o = dir.path().join("m2.json");
        let r = run(&["model", "--ibr", s(&f), "--out", s(&o)]);
        assert_eq!(r.code, 3, "{}", r.stderr);
        assert!(
            r.stderr.contains(expect) && r.stderr.contains("ibr.json"),
            "{}",
            r.stderr
        );
        assert!(!o.exists());
    }
}

/// The names in `dir`, sorted.
fn names_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Starts two runs of `args` at once; their exit codes.
fn race(args: &[&str]) -> [Out; 2] {
    let children: Vec<_> = (0..2)
        .map(|_| {
            bin()
                .args(args)
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let mut outs = children.into_iter().map(|c| {
        let o = c.wait_with_output().unwrap();
        Out {
            code: o.status.code().unwrap_or(-1),
            stdout: String::from_utf8_lossy(&o.stdout).into(),
            stderr: String::from_utf8_lossy(&o.stderr).into(),
        }
    });
    [outs.next().unwrap(), outs.next().unwrap()]
}

/// Of two `certify` runs to one --out, and of two `keygen` runs of one name, exactly one
/// succeeds; the other exits 5 (output refused) and leaves nothing behind; the survivor's
/// certificate verifies and its opening opens it, and the key pair is one pair.
#[test]
fn of_two_concurrent_runs_to_one_output_exactly_one_succeeds() {
    let (dir, key, public, model) = setup();
    for round in 0..30 {
        let d = dir.path().join(format!("c{round}"));
        std::fs::create_dir(&d).unwrap();
        let cert = d.join("cert.json");
        let opening = d.join("cert.opening.json");
        let rs = race(&[
            "certify",
            "--model",
            s(&model),
            "--key",
            s(&key),
            "--product",
            "ACME GFM-10",
            "--out",
            s(&cert),
        ]);
        let mut codes = [rs[0].code, rs[1].code];
        codes.sort();
        assert_eq!(
            codes,
            [0, 5],
            "round {round}: {} / {}",
            rs[0].stderr,
            rs[1].stderr
        );
        let loser = rs.iter().find(|r| r.code == 5).unwrap();
        assert!(
            loser.stderr.contains("cert"),
            "round {round}: {}",
            loser.stderr
        );
        assert_eq!(
            names_in(&d),
            ["cert.json", "cert.opening.json"],
            "round {round}"
        );
        let r = run(&["verify", "--cert", s(&cert), "--pub", s(&public)]);
        assert_eq!(r.code, 0, "round {round}: {}", r.stderr);
        let r = run(&[
            "audit",
            "--cert",
            s(&cert),
            "--opening",
            s(&opening),
            "--model",
            s(&model),
            "--pub",
            s(&public),
        ]);
        assert_eq!(
            r.code, 0,
            "round {round}: the opening does not open the certificate: {}",
            r.stderr
        );
    }
    let key_id = |p: &Path| -> String {
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
        v["key_id"].as_str().unwrap().to_string()
    };
    for round in 0..30 {
        let k = dir.path().join(format!("k{round}"));
        let rs = race(&["keygen", "--out", s(&k), "--name", "acme"]);
        let mut codes = [rs[0].code, rs[1].code];
        codes.sort();
        assert_eq!(
            codes,
            [0, 5],
            "round {round}: {} / {}",
            rs[0].stderr,
            rs[1].stderr
        );
        assert_eq!(names_in(&k), ["acme.key", "acme.pub"], "round {round}");
        assert_eq!(
            key_id(&k.join("acme.key")),
            key_id(&k.join("acme.pub")),
            "round {round}: the public key is not the secret key's"
        );
        let winner = rs.iter().find(|r| r.code == 0).unwrap();
        assert!(
            winner.stdout.contains(&key_id(&k.join("acme.key"))),
            "round {round}: the key in place is not the one the successful run reported: {}",
            winner.stdout
        );
    }
    // The last pair signs and verifies.
    let k = dir.path().join("k29");
    let cert = certify(&k, &model, &k.join("acme.key"), &[]);
    let r = run(&[
        "verify",
        "--cert",
        s(&cert),
        "--pub",
        s(&k.join("acme.pub")),
    ]);
    assert_eq!(r.code, 0, "{}", r.stderr);
}

/// A secret key that group or others may read is refused (exit 3, naming the file and
/// its mode) unless --allow-lax-key is given.
#[cfg(unix)]
#[test]
fn a_key_readable_by_others_is_refused_unless_allowed() {
    use std::os::unix::fs::PermissionsExt;
    let (dir, key, public, model) = setup();
    std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o666)).unwrap();
    let out = dir.path().join("c.json");
    let args = [
        "certify",
        "--model",
        s(&model),
        "--key",
        s(&key),
        "--product",
        "p",
        "--out",
        s(&out),
    ];
    let r = run(&args);
    assert_eq!(r.code, 3, "{}", r.stderr);
    assert!(
        r.stderr.contains("acme.key") && r.stderr.contains("mode 0666"),
        "{}",
        r.stderr
    );
    assert!(r.stderr.contains("--allow-lax-key"), "{}", r.stderr);
    assert!(!out.exists() && !out.with_extension("opening.json").exists());
    let mut lax = args.to_vec();
    lax.push("--allow-lax-key");
    let r = run(&lax);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let r = run(&["verify", "--cert", s(&out), "--pub", s(&public)]);
    assert_eq!(r.code, 0, "{}", r.stderr);
}
