//! The privacy boundary with a real black box, end to end. The manufacturer exports its
//! inverter twice (`gain-cert export-fmu`): for certification (model exchange), which it
//! linearises in the EMT time scale and certifies (`model --fmu`, `certify`), and for the
//! operator (co-simulation only, the default), which it ships. The operator designs the SEI
//! from the certificate (`sei-design design`) and `grid-sim validate` passes on a manifest
//! that holds only the operator's FMU, the certificate, the design, the manufacturer's
//! public key and microgrid scenarios whose inverters are that FMU (EMT mode, from the flat
//! start: the operator's export has no d-q model) or its three-phase export: no parameter
//! file on the operator's side. An FMU exported after K_iv changed 390 → 462 fails the gain
//! check against the certificate of the 390 inverter.

use sei_e2e::{ok, run, s};
use std::path::Path;

fn spec(f: &str) -> String {
    format!("{}/../specs/ibr/{f}", env!("CARGO_MANIFEST_DIR"))
}

fn write_json(p: &Path, v: &serde_json::Value) {
    std::fs::write(p, serde_json::to_string_pretty(v).unwrap()).unwrap();
}

#[test]
fn an_fmu_its_certificate_and_its_design_validate_without_a_parameter_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = |f: &str| dir.path().join(f);
    // The manufacturer.
    ok(
        "gain-cert",
        &["keygen", "--out", s(&p("keys")), "--name", "acme"],
    );
    ok(
        "gain-cert",
        &[
            "export-fmu",
            "--for",
            "certification",
            "--ibr",
            &spec("gfm-pogaku.json"),
            "--name",
            "ACME GFM-20",
            "--out",
            s(&p("ibr-cert.fmu")),
        ],
    );
    // What it ships: the operator's export (co-simulation only).
    ok(
        "gain-cert",
        &[
            "export-fmu",
            "--ibr",
            &spec("gfm-pogaku.json"),
            "--name",
            "ACME GFM-20",
            "--out",
            s(&p("ibr.fmu")),
        ],
    );
    // The same inverter as an EMT tool would export it: the three-phase port.
    ok(
        "gain-cert",
        &[
            "export-fmu",
            "--ibr",
            &spec("gfm-pogaku.json"),
            "--port",
            "abc",
            "--name",
            "ACME GFM-20",
            "--out",
            s(&p("ibr-abc.fmu")),
        ],
    );
    ok(
        "gain-cert",
        &[
            "model",
            "--fmu",
            s(&p("ibr-cert.fmu")),
            "--set",
            "emt_time_scale=1",
            "--out",
            s(&p("ibr.model.json")),
        ],
    );
    ok(
        "gain-cert",
        &[
            "certify",
            "--model",
            s(&p("ibr.model.json")),
            "--key",
            s(&p("keys/acme.key")),
            "--product",
            "ACME GFM-20",
            "--out",
            s(&p("ibr.cert.json")),
        ],
    );
    // The same product, its controller retuned (K_iv 390 → 462) after certification.
    let mut retuned: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(spec("gfm-pogaku.json")).unwrap()).unwrap();
    retuned["kiv"] = 462.0.into();
    write_json(&p("retuned.json"), &retuned);
    ok(
        "gain-cert",
        &[
            "export-fmu",
            "--ibr",
            s(&p("retuned.json")),
            "--name",
            "ACME GFM-20",
            "--out",
            s(&p("retuned.fmu")),
        ],
    );

    // The operator: the FMU, the certificate, the public key. Nothing else.
    let op = dir.path().join("operator");
    std::fs::create_dir(&op).unwrap();
    for f in ["ibr.fmu", "ibr-abc.fmu", "ibr.cert.json", "retuned.fmu"] {
        std::fs::copy(p(f), op.join(f)).unwrap();
    }
    std::fs::copy(p("keys/acme.pub"), op.join("acme.pub")).unwrap();
    ok(
        "sei-design",
        &[
            "design",
            "--cert",
            s(&op.join("ibr.cert.json")),
            "--pub",
            s(&op.join("acme.pub")),
            "--sigma",
            "0.3",
            "--out",
            s(&op.join("ibr.design.json")),
        ],
    );
    // A microgrid of two of them, each behind an SEI from the design: the FMU is the
    // inverter (its coupling inductor is the operator's network), no parameter file.
    let ibr = |name: &str, bus: &str| {
        serde_json::json!({"name": name, "fmu": "ibr.fmu", "coupling": {"r": 0.03, "l": 3.5e-4},
                           "bus": bus, "sei": {"design": "ibr.design.json"}})
    };
    write_json(
        &op.join("microgrid.json"),
        &serde_json::json!({
            "name": "two-fmus",
            "buses": [{"name": "1", "load": {"r": 25.0}}, {"name": "2", "load": {"r": 20.0}}],
            "ibrs": [ibr("IBR1", "1"), ibr("IBR2", "2")],
            "lines": [{"name": "tie", "from": "1", "to": "2", "r": 0.23, "l": 3.183e-4, "closed": false}],
            "events": [{"t": 0.4, "close": "tie"}],
            "simulation": {"t_end": 2.0},
        }),
    );
    // The same microgrid with the three-phase FMUs: EMT only, from the flat start, its
    // verdicts from the waveforms.
    let mut abc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(op.join("microgrid.json")).unwrap()).unwrap();
    for i in abc["ibrs"].as_array_mut().unwrap() {
        i["fmu"] = "ibr-abc.fmu".into();
    }
    abc["name"] = "two-fmus-abc".into();
    write_json(&op.join("microgrid-abc.json"), &abc);
    let manifest = |black_box: &str, three_phase: bool| {
        let mut scenarios = serde_json::json!([{"file": "microgrid.json", "mode": "emt"}]);
        if three_phase {
            scenarios
                .as_array_mut()
                .unwrap()
                .push(serde_json::json!({"file": "microgrid-abc.json", "mode": "emt"}));
        }
        serde_json::json!({
            "name": "fmu-only",
            "trusted_keys": ["acme.pub"],
            "certificates": [{"name": "IBR1", "file": "ibr.cert.json", "black_box": black_box}],
            "designs": [{"file": "ibr.design.json", "certificate": "IBR1"}],
            "scenarios": scenarios,
        })
    };
    write_json(&op.join("good.json"), &manifest("ibr.fmu", true));
    let out = ok(
        "grid-sim",
        &["validate", s(&op.join("good.json")), "--json"],
    );
    let r: serde_json::Value = serde_json::from_str(&out).unwrap();
    let checks = r["checks"].as_array().unwrap();
    let probe = checks
        .iter()
        .find(|c| c["kind"] == "gain-probe")
        .expect("a gain-probe check");
    assert_eq!(probe["passed"], true, "{out}");
    assert!(checks.iter().all(|c| c["passed"] == true), "{out}");
    assert!(checks.iter().any(|c| c["kind"] == "design"), "{out}");
    assert_eq!(
        checks.iter().filter(|c| c["kind"] == "scenario").count(),
        2,
        "{out}"
    );
    // The operator's export has no d-q model: the d-q mode refuses it, naming why.
    let (code, _, err) = run("grid-sim", &["eig", s(&op.join("microgrid.json"))]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("co-simulation only") && err.contains("--mode emt"),
        "{err}"
    );
    eprintln!("validate, the certified FMU: {}", probe["detail"]);
    // The figures docs/ci.md and docs/fmi.md quote (README: 4.424856).
    assert!(
        probe["detail"]
            .as_str()
            .unwrap()
            .contains("probe gamma_max = 4.4249 ohm at 3694.8 rad/s"),
        "{out}"
    );

    write_json(
        &op.join("retuned-manifest.json"),
        &manifest("retuned.fmu", false),
    );
    let (code, out, err) = run(
        "grid-sim",
        &["validate", s(&op.join("retuned-manifest.json")), "--json"],
    );
    assert_eq!(code, 1, "{out}{err}");
    let r: serde_json::Value = serde_json::from_str(&out).unwrap();
    let probe = r["checks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["kind"] == "gain-probe")
        .expect("probe");
    assert_eq!(probe["passed"], false, "{out}");
    assert!(
        probe["detail"].as_str().unwrap().contains("CONTRADICTED"),
        "{out}"
    );
    eprintln!("validate, the retuned FMU: {}", probe["detail"]);
    assert!(
        probe["detail"]
            .as_str()
            .unwrap()
            .contains("probe gamma_max = 5.3222 ohm")
            && probe["detail"].as_str().unwrap().contains("20.2% above"),
        "{out}"
    );
    // Every file the operator holds: no parameter file among them.
    for e in std::fs::read_dir(&op).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        assert!(
            !name.ends_with(".model.json") && name != "retuned.json",
            "{name}"
        );
    }
}
