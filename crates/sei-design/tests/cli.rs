//! `sei-design check` and `network` as a user runs them.

use std::process::Command;

fn run(args: &[&str]) -> (i32, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_sei-design"))
        .args(args)
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

#[test]
fn check_reproduces_the_seed_designs() {
    for (g, a, b, k, sigma) in [
        ("4.43", "0.00045", "1.67", "0.36", 0.300),
        ("2.9", "0.00097", "2.18", "0.72", 0.230),
    ] {
        let (code, out, err) = run(&[
            "check", "--gamma", g, "--alpha", a, "--beta", b, "--kappa", k, "--json",
        ]);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["feasible"], true);
        let s = v["sigma"].as_f64().unwrap();
        assert!((s - sigma).abs() < 0.0005, "σ = {s}");
        assert_eq!(v["constraints"].as_array().unwrap().len(), 4);
        assert!(v["constraints"]
            .as_array()
            .unwrap()
            .iter()
            .all(|c| c["slack"].as_f64().unwrap() > 0.0));
    }
}

#[test]
fn check_names_the_broken_constraint() {
    let (code, out, _) = run(&[
        "check", "--gamma", "4.43", "--alpha", "0.00045", "--beta", "1.0", "--kappa", "0.36",
        "--json",
    ]);
    assert_eq!(code, 1);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["feasible"], false);
    assert_eq!(v["failing"], serde_json::json!(["beta >= kappa*gamma"]));
    let (code, out, _) = run(&[
        "check", "--gamma", "4.43", "--alpha", "1.0", "--beta", "1.67", "--kappa", "0.36",
    ]);
    assert_eq!(code, 1);
    assert!(out.contains("violated: kappa > alpha*beta"), "{out}");
    let (code, _, _) = run(&[
        "check",
        "--gamma",
        "4.43",
        "--alpha=-1",
        "--beta",
        "1.67",
        "--kappa",
        "0.36",
    ]);
    assert_eq!(code, 1);
}

#[test]
fn network_index_and_refusals() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("net.json");
    // Two IBR nodes: loads to ground (25 Ω, 20 Ω) and a tie (0.29 Ω).
    std::fs::write(
        &f,
        r#"{"nodes": ["IBR1", "IBR2"], "branches": [
        {"name": "load1", "from": "IBR1", "to": "ground", "r": 25.03, "l": 0.00035},
        {"name": "load2", "from": "IBR2", "to": "ground", "r": 20.03, "l": 0.00035},
        {"name": "tie", "from": "IBR1", "to": "IBR2", "r": 0.29, "l": 0.001018}]}"#,
    )
    .unwrap();
    let (code, out, err) = run(&["network", "--network", f.to_str().unwrap(), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    // C0 = [[1, 0, 1], [0, 1, -1]]: C0 C0ᵀ = [[2, -1], [-1, 2]], λ_max = 3.
    assert!((v["lambda_c_max"].as_f64().unwrap() - 3.0).abs() < 1e-12);
    assert!((v["passivity_index"].as_f64().unwrap() - 0.29 / 3.0).abs() < 1e-12);
    assert_eq!(v["limiting_branch"], "tie");
    for (body, expect) in [
        (
            r#"{"nodes": ["A"], "branches": []}"#,
            "no positive eigenvalue",
        ),
        (
            r#"{"nodes": ["A"], "branches": [{"from": "A", "to": "B", "r": 1, "l": 1e-3}]}"#,
            "branches[0].to: node \"B\" does not exist",
        ),
        (
            r#"{"nodes": ["A"], "branches": [{"from": "A", "to": "ground", "r": -1, "l": 1e-3}]}"#,
            "branches[0].r: must be a finite positive",
        ),
        (
            r#"{"nodes": ["A", "A"], "branches": []}"#,
            "nodes[1]: duplicate",
        ),
        (
            r#"{"nodes": ["A"], "branches": [], "extra": 1}"#,
            "unknown field `extra`",
        ),
        (r#"{"nodes": "#, "EOF"),
    ] {
        std::fs::write(&f, body).unwrap();
        let (code, _, err) = run(&["network", "--network", f.to_str().unwrap()]);
        assert_eq!(code, 3, "{body}: {err}");
        assert!(
            err.contains(expect) && err.contains("net.json") && !err.contains("panicked"),
            "{body}: {err}"
        );
    }
}
