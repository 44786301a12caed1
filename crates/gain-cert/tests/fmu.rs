//! `gain-cert model --fmu`: the manufacturer's black box linearised through its port, then
//! certified unchanged. Subject: the Reference FMU `StateSpace` (FMI 3.0) with matrices set
//! on the command line; its γ must be that of the same matrices given as a model file, to
//! 1e-9 (the bracket's relative width; the linearisation is exact for a linear FMU, see
//! `sei-fmi`'s tests).

use std::path::Path;
use std::process::Command;

fn run(args: &[&str]) -> (i32, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_gain-cert"))
        .args(args)
        .output()
        .expect("run");
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

const A: &str = "A=-1 2 0 -3 -4 1.5 0.5 0 -2";
const B: &str = "B=1 0 7 0.5 -1 7 0 2 7";
const C: &str = "C=1 0 -1 0 3 0.5 9 9 9";

fn gamma(model: &Path) -> f64 {
    let (code, out, err) = run(&["gain", "--model", s(model), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).expect("json");
    v["gamma"].as_f64().expect("gamma")
}

#[test]
fn the_gain_of_a_state_space_fmu_is_the_gain_of_its_matrices() {
    let dir = tempfile::tempdir().expect("tempdir");
    let Some(fmu) = sei_fmu_testkit::reference_fmu("StateSpace", 3, dir.path()) else {
        eprintln!("SKIPPED: the Reference FMUs' sources are absent");
        return;
    };
    let model = dir.path().join("model.json");
    let (code, out, err) = run(&[
        "model",
        "--fmu",
        s(&fmu),
        "--set",
        A,
        "--set",
        B,
        "--set",
        C,
        "--set",
        "D=0 0 0 0 0 0 0 0 0",
        "--set",
        "u=0 0 0",
        "--inputs",
        "u[1],u[2]",
        "--outputs",
        "y[1],y[2]",
        "--out",
        s(&model),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("3 states"), "{out}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&model).expect("model")).expect("json");
    assert_eq!(m["fmu"]["sha256"].as_str().map(str::len), Some(64));
    assert_eq!(m["inputs"], serde_json::json!(["u[1]", "u[2]"]));
    // The same matrices, written by hand (the port's part of B and C).
    let direct = dir.path().join("direct.json");
    std::fs::write(
        &direct,
        r#"{"a": [[-1, 2, 0], [-3, -4, 1.5], [0.5, 0, -2]], "b": [[1, 0], [0.5, -1], [0, 2]], "c": [[1, 0, -1], [0, 3, 0.5]]}"#,
    )
    .expect("write");
    let (g_fmu, g_direct) = (gamma(&model), gamma(&direct));
    eprintln!("gamma: FMU {g_fmu}, matrices {g_direct}");
    assert!(
        (g_fmu - g_direct).abs() <= 1e-9 * g_direct,
        "{g_fmu} vs {g_direct}"
    );

    // Certify: the commitment binds the FMU's digest, and the audit opens it.
    let keys = dir.path().join("keys");
    assert_eq!(run(&["keygen", "--out", s(&keys), "--name", "acme"]).0, 0);
    let cert = dir.path().join("fmu.cert");
    let (code, _, err) = run(&[
        "certify",
        "--model",
        s(&model),
        "--key",
        s(&keys.join("acme.key")),
        "--product",
        "StateSpace",
        "--out",
        s(&cert),
    ]);
    assert_eq!(code, 0, "{err}");
    let opening = dir.path().join("fmu.opening.json");
    let audit = |model: &Path, fmu: Option<&Path>| {
        let mut a = vec![
            "audit",
            "--cert",
            s(&cert),
            "--opening",
            s(&opening),
            "--model",
            s(model),
        ];
        let key = keys.join("acme.pub");
        a.extend(["--pub", s(&key)]);
        if let Some(f) = fmu {
            a.extend(["--fmu", s(f)]);
        }
        run(&a)
    };
    let (code, _, err) = audit(&model, None);
    assert_eq!(code, 0, "{err}");
    // The auditor checks the FMU too: this one is the certified one, another is not.
    let (code, out, err) = audit(&model, Some(&fmu));
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("the FMU is the certified one"), "{out}");
    let faulty = sei_fmu_testkit::faulty_fmu(dir.path());
    let (code, _, err) = audit(&model, Some(&faulty));
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("not the certified FMU"), "{err}");
    // The same model with another FMU digest does not open the commitment.
    let other = dir.path().join("other.json");
    let text = std::fs::read_to_string(&model).expect("model");
    let sha = m["fmu"]["sha256"].as_str().expect("sha");
    let flipped: String = sha.chars().rev().collect();
    std::fs::write(&other, text.replace(sha, &flipped)).expect("write");
    let (code, _, err) = audit(&other, None);
    assert_eq!(code, 1, "{err}");
}

#[test]
fn fmu_errors_name_the_fmu_and_exit_with_the_documented_codes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let Some(fmu) = sei_fmu_testkit::reference_fmu("StateSpace", 3, dir.path()) else {
        eprintln!("SKIPPED: the Reference FMUs' sources are absent");
        return;
    };
    let model = dir.path().join("model.json");
    // No d-q port under the default names: input error (3), nothing written.
    let (code, _, err) = run(&["model", "--fmu", s(&fmu), "--out", s(&model)]);
    assert_eq!(code, 3, "{err}");
    assert!(
        err.contains("StateSpace-fmi3.fmu")
            && err.contains("not a d-q port")
            && err.contains("no variable \"i_od\""),
        "{err}"
    );
    assert!(!model.exists());
    // A malformed assignment: usage (2).
    let (code, _, err) = run(&["model", "--fmu", s(&fmu), "--set", "A", "--out", s(&model)]);
    assert_eq!(code, 2, "{err}");
    // --set without --fmu: usage.
    let (code, _, _) = run(&[
        "model",
        "--ibr",
        "x.json",
        "--set",
        "A=1",
        "--out",
        s(&model),
    ]);
    assert_eq!(code, 2);
    // The faulty FMU is co-simulation only: refused, with the reason.
    let faulty = sei_fmu_testkit::faulty_fmu(dir.path());
    let (code, _, err) = run(&["model", "--fmu", s(&faulty), "--out", s(&model)]);
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("no <ModelExchange> interface"), "{err}");
}

/// A three-phase export (`--port abc`) is no d-q port: `model --fmu` refuses it with the
/// reason (exit 3, nothing written).
#[test]
fn a_three_phase_fmu_is_refused_with_the_reason() {
    let dir = tempfile::tempdir().expect("tempdir");
    let fmu = dir.path().join("abc.fmu");
    let (code, out, err) = run(&[
        "export-fmu",
        "--ibr",
        &spec("gfm-pogaku.json"),
        "--port",
        "abc",
        "--out",
        s(&fmu),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("three-phase port, co-simulation only"),
        "{out}"
    );
    let model = dir.path().join("model.json");
    let (code, _, err) = run(&["model", "--fmu", s(&fmu), "--out", s(&model)]);
    assert_eq!(code, 3, "{err}");
    assert!(
        err.contains("three-phase port") && err.contains("no <ModelExchange> interface"),
        "{err}"
    );
    assert!(!model.exists());
}

/// The operator's export (the default, `--for operator`): co-simulation only, nothing in
/// its model description but the port and `emt_time_scale`, so `model --fmu` refuses it
/// (exit 3, no model exchange); a description forged to declare model exchange does not
/// help, since the library itself refuses to instantiate for model exchange; the
/// three-phase port has no certification export (exit 2).
#[test]
fn the_operators_export_is_co_simulation_only_and_model_refuses_it() {
    let dir = tempfile::tempdir().expect("tempdir");
    let fmu = dir.path().join("op.fmu");
    let (code, out, err) = run(&[
        "export-fmu",
        "--ibr",
        &spec("gfm-pogaku.json"),
        "--out",
        s(&fmu),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("co-simulation only, for an operator"), "{out}");
    let unpacked =
        sei_fmi::archive::unpack(&fmu, sei_fmi::archive::ArchiveLimits::default()).expect("unpack");
    let md = unpacked.model_description.clone();
    for absent in [
        "<ModelExchange",
        "providesDirectionalDerivative",
        "canGetAndSetFMUstate",
        "canSerializeFMUstate",
        "<Derivatives>",
        "name=\"x.",
        "der(",
        "causality=\"local\"",
    ] {
        assert!(
            !md.contains(absent),
            "{absent} in the operator's description:\n{md}"
        );
    }
    for present in [
        "<CoSimulation",
        "name=\"i_od\"",
        "name=\"v_oq\"",
        "name=\"omega\"",
        "emt_time_scale",
    ] {
        assert!(md.contains(present), "{present}:\n{md}");
    }
    let d = sei_fmi::description::parse(&fmu, &md).expect("description");
    assert!(d.model_exchange.is_none() && d.derivatives.is_empty());
    let model = dir.path().join("model.json");
    let (code, _, err) = run(&["model", "--fmu", s(&fmu), "--out", s(&model)]);
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("no <ModelExchange> interface"), "{err}");
    assert!(!model.exists());
    // The description forged to declare model exchange (same guid, so the library's token
    // check passes): the library refuses model exchange itself.
    let forged = md.replace(
        "  <CoSimulation",
        "  <ModelExchange modelIdentifier=\"sei_inverter\" providesDirectionalDerivative=\"true\"/>\n  <CoSimulation",
    );
    let md_path = dir.path().join("modelDescription.xml");
    std::fs::write(&md_path, forged).expect("write");
    let other = dir.path().join("forged.fmu");
    sei_fmu_testkit::pack(
        &other,
        &[
            ("modelDescription.xml".into(), md_path),
            (
                "binaries/linux64/sei_inverter.so".into(),
                unpacked.root().join("binaries/linux64/sei_inverter.so"),
            ),
        ],
    );
    let (code, _, err) = run(&["model", "--fmu", s(&other), "--out", s(&model)]);
    assert_eq!(code, 3, "{err}");
    assert!(
        err.contains("instantiation returned NULL")
            && err.contains("operator's export: co-simulation only"),
        "{err}"
    );
    assert!(!model.exists());
    // Nothing is certified on the three-phase port.
    let (code, _, err) = run(&[
        "export-fmu",
        "--port",
        "abc",
        "--for",
        "certification",
        "--ibr",
        &spec("gfm-pogaku.json"),
        "--out",
        s(&dir.path().join("abc.fmu")),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("--for") && err.contains("co-simulation only"),
        "{err}"
    );
    assert!(!dir.path().join("abc.fmu").exists());
}

fn spec(rel: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../specs/ibr")
        .join(rel)
        .display()
        .to_string()
}

fn model_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("model")).expect("json")
}

/// `gain-cert export-fmu`, then `model --fmu` in the EMT-time-scale mode: the same γ as
/// `model --ibr` on the parameter file. The FMU's directional derivatives are exact (AD of
/// the simulator's block, whose AD linearisation equals `sei_ibr::linear_model` to 1e-9,
/// `grid-sim/tests/linearisation.rs`), so the γ agree to the bracket's width (1e-9); the
/// test allows 1e-6, the issue's bound.
#[test]
fn exported_inverter_fmus_certify_to_the_gamma_of_their_parameter_files() {
    let dir = tempfile::tempdir().expect("tempdir");
    for (file, expect) in [
        ("gfm-pogaku.json", 4.4277),
        ("gfm-kiv78.json", 2.9310),
        ("gfl-paper.json", f64::NAN),
    ] {
        let fmu = dir.path().join(file.replace(".json", ".fmu"));
        let (code, out, err) = run(&[
            "export-fmu",
            "--for",
            "certification",
            "--ibr",
            &spec(file),
            "--out",
            s(&fmu),
        ]);
        assert_eq!(code, 0, "{err}");
        assert!(
            out.contains("FMI 2.0") && out.contains("reveals the model"),
            "{out}"
        );
        let from_fmu = dir.path().join(file.replace(".json", ".fmu-model.json"));
        // The operating point: no load for a GFM; for the current-fed GFL, the current its grid
        // takes at v_o = (V₀, 0): i_od = −(2/3) p_ref/V₀, i_oq = ω₀ C_f V₀ (the capacitor's).
        let p: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(spec(file)).expect("params"))
                .expect("json");
        let mut args: Vec<String> = [
            "model",
            "--fmu",
            s(&fmu),
            "--set",
            "emt_time_scale=1",
            "--out",
            s(&from_fmu),
        ]
        .iter()
        .map(|a| a.to_string())
        .collect();
        if p["kind"] == "gfl" {
            let (pr, v0, w0, cf) = (
                p["p_ref"].as_f64().unwrap_or(0.0),
                p["v0"].as_f64().unwrap_or(1.0),
                p["omega_0"].as_f64().unwrap_or(0.0),
                p["cf"].as_f64().unwrap_or(0.0),
            );
            args.extend([
                "--operating-point".into(),
                format!("i_od={}", -2.0 / 3.0 * pr / v0),
            ]);
            args.extend(["--operating-point".into(), format!("i_oq={}", w0 * cf * v0)]);
        }
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (code, _, err) = run(&args);
        assert_eq!(code, 0, "{file}: {err}");
        let m = model_json(&from_fmu);
        assert!(
            m["fmu"]["linearisation"]["kind"]
                .as_str()
                .is_some_and(|k| k.starts_with("directional derivatives")),
            "{m}"
        );
        let from_ibr = dir.path().join(file.replace(".json", ".ibr-model.json"));
        assert_eq!(
            run(&["model", "--ibr", &spec(file), "--out", s(&from_ibr)]).0,
            0
        );
        let (g_fmu, g_ibr) = (gamma(&from_fmu), gamma(&from_ibr));
        eprintln!(
            "{file}: gamma from the FMU {g_fmu}, from the parameter file {g_ibr}; {} states; agreement of AD and differences {:.1e}",
            m["a"].as_array().map_or(0, Vec::len),
            m["fmu"]["linearisation"]["agreement"].as_f64().unwrap_or(f64::NAN)
        );
        assert!(
            (g_fmu - g_ibr).abs() <= 1e-6 * g_ibr,
            "{file}: {g_fmu} vs {g_ibr}"
        );
        if expect.is_finite() {
            assert!(
                (g_ibr - expect).abs() < 5e-5,
                "{file}: {g_ibr} vs the paper's {expect}"
            );
        }
    }
}

#[test]
fn the_exported_fmu_keeps_its_parameters_out_of_sight_and_its_parts_together() {
    let dir = tempfile::tempdir().expect("tempdir");
    let fmu = dir.path().join("gfm.fmu");
    assert_eq!(
        run(&[
            "export-fmu",
            "--for",
            "certification",
            "--ibr",
            &spec("gfm-pogaku.json"),
            "--name",
            "ACME GFM-20",
            "--out",
            s(&fmu)
        ])
        .0,
        0
    );
    // Unpack it with the importer's own unpacker.
    let unpacked =
        sei_fmi::archive::unpack(&fmu, sei_fmi::archive::ArchiveLimits::default()).expect("unpack");
    assert!(unpacked
        .model_description
        .contains("modelName=\"ACME GFM-20\""));
    assert!(
        !unpacked.model_description.contains("kiv") && !unpacked.model_description.contains("390")
    );
    let lib =
        std::fs::read(unpacked.root().join("binaries/linux64/sei_inverter.so")).expect("library");
    let text = String::from_utf8_lossy(&lib);
    assert!(
        !text.contains("\"kiv\"") && !text.contains("Pogaku"),
        "the parameters are in plain sight"
    );
    // The library refuses a model description of another export (its guid).
    let other = dir.path().join("other.fmu");
    let md = unpacked.model_description.clone();
    let guid_at = md.find("guid=\"{").expect("guid") + 7;
    let mut forged = md.clone();
    forged.replace_range(guid_at..guid_at + 8, "00000000");
    let md_path = dir.path().join("modelDescription.xml");
    std::fs::write(&md_path, forged).expect("write");
    sei_fmu_testkit::pack(
        &other,
        &[
            ("modelDescription.xml".into(), md_path),
            (
                "binaries/linux64/sei_inverter.so".into(),
                unpacked.root().join("binaries/linux64/sei_inverter.so"),
            ),
        ],
    );
    let out = dir.path().join("m.json");
    let (code, _, err) = run(&["model", "--fmu", s(&other), "--out", s(&out)]);
    assert_eq!(code, 3, "{err}");
    assert!(
        err.contains("instantiation returned NULL") && err.contains("different exports"),
        "{err}"
    );
    // An exported library is not a template; an existing output is not replaced.
    let (code, _, err) = run(&[
        "export-fmu",
        "--ibr",
        &spec("gfm-pogaku.json"),
        "--out",
        s(&dir.path().join("again.fmu")),
        "--library",
        s(&unpacked.root().join("binaries/linux64/sei_inverter.so")),
    ]);
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("already an exported FMU"), "{err}");
    let (code, _, err) = run(&[
        "export-fmu",
        "--ibr",
        &spec("gfm-pogaku.json"),
        "--out",
        s(&fmu),
    ]);
    assert_eq!(code, 5, "{err}");
}
