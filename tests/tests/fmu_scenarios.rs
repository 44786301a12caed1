//! Scenarios whose inverters are FMUs (`"fmu"` in place of `"params"`): the seed's
//! `two-ibr-sei` and `ten-ibr-sei5` with every inverter replaced by the FMU `gain-cert
//! export-fmu` makes of its parameter file give the parameter-file runs' stability verdict
//! at every stage and the same terminal currents (d-q model). The FMU is integrated by the
//! same BDF with its directional derivatives in the Jacobian, so the two runs solve the
//! same equations: at the same state the two Jacobians are bit for bit equal, the
//! equilibria of every stage agree to 1e-12 relative (Newton from different starts: the
//! FMU's states are unknown to the host until its own steady state is solved), and the
//! currents to 1e-9 A (tolerance 1e-8 A). The largest real part of the eigenvalues moves
//! more: it is an eigenvalue of a non-normal Jacobian with entries up to 1.2e7/s, so
//! 1e-12 in the equilibrium moves it by up to 2e-5 relative (measured: 2e-6 on
//! `ten-ibr-sei5`, 2e-5 on `two-ibr`); the tolerance is 1e-4 relative.

use sei_e2e::{ok, run, s};
use std::path::{Path, PathBuf};

fn spec(f: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../specs")
        .join(f)
}

/// The scenario `name` with each inverter's parameter file replaced by its exported FMU
/// (one per distinct parameter file), written into `dir`.
fn with_fmus(name: &str, dir: &Path) -> PathBuf {
    let src = spec(&format!("scenarios/{name}.json"));
    let mut sc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&src).unwrap()).unwrap();
    let scen_dir = src.parent().unwrap().to_path_buf();
    for ibr in sc["ibrs"].as_array_mut().unwrap() {
        let params = scen_dir.join(ibr["params"].as_str().unwrap());
        let file: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&params).unwrap()).unwrap();
        let stem = params.file_stem().unwrap().to_str().unwrap().to_string();
        let fmu = dir.join(format!("{stem}.fmu"));
        if !fmu.exists() {
            ok(
                "gain-cert",
                &["export-fmu", "--ibr", s(&params), "--out", s(&fmu)],
            );
        }
        let obj = ibr.as_object_mut().unwrap();
        obj.remove("params");
        obj.insert("fmu".into(), fmu.to_str().unwrap().into());
        obj.insert(
            "coupling".into(),
            serde_json::json!({"r": file["rc"], "l": file["lc"]}),
        );
        if let Some(d) = obj
            .get_mut("sei")
            .and_then(|z| z.get_mut("design"))
            .and_then(|d| d.as_str().map(String::from))
        {
            obj["sei"]["design"] = scen_dir.join(d).to_str().unwrap().into();
        }
    }
    let out = dir.join(format!("{name}-fmu.json"));
    std::fs::write(&out, serde_json::to_string_pretty(&sc).unwrap()).unwrap();
    out
}

struct Run {
    stages: Vec<(bool, f64)>,
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

fn run_dq(scenario: &Path, out: &Path) -> Run {
    ok("grid-sim", &["run", s(scenario), "--out", s(out)]);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(summary["failure"].is_null(), "{}", summary["failure"]);
    let stages = summary["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|st| {
            (
                st["stable"].as_bool().unwrap(),
                st["max_real_eig"].as_f64().unwrap(),
            )
        })
        .collect();
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    Run {
        stages,
        header,
        rows,
    }
}

/// `current_tol`: the largest terminal-current difference allowed, relative to the peak.
fn compare(name: &str, current_tol: f64) {
    let dir = tempfile::tempdir().unwrap();
    let fmu_scenario = with_fmus(name, dir.path());
    let a = run_dq(
        &spec(&format!("scenarios/{name}.json")),
        &dir.path().join("params"),
    );
    let b = run_dq(&fmu_scenario, &dir.path().join("fmus"));
    assert_eq!(a.stages.len(), b.stages.len());
    for (k, (p, f)) in a.stages.iter().zip(&b.stages).enumerate() {
        assert_eq!(p.0, f.0, "{name}: stage {k}: verdicts differ");
        let rel = (p.1 - f.1).abs() / p.1.abs().max(1.0);
        println!(
            "{name} stage {k}: stable {} max Re λ {:.9} (params) {:.9} (FMUs): {rel:.1e}",
            p.0, p.1, f.1
        );
        assert!(rel < 1e-4, "{name}: stage {k}: max Re λ {} vs {}", p.1, f.1);
    }
    assert_eq!(a.header, b.header);
    assert_eq!(a.rows.len(), b.rows.len());
    let (mut worst, mut peak): (f64, f64) = (0.0, 0.0);
    for (j, col) in a.header.iter().enumerate() {
        if col.ends_with(".i_od") || col.ends_with(".i_oq") {
            for (x, y) in a.rows.iter().zip(&b.rows) {
                worst = worst.max((x[j] - y[j]).abs());
                peak = peak.max(x[j].abs());
            }
        }
    }
    println!(
        "{name}: largest terminal-current difference {worst:.2e} A ({:.1e} of the peak {peak:.1} A)",
        worst / peak
    );
    assert!(
        worst < current_tol * peak,
        "{name}: currents differ by {worst} A (peak {peak} A)"
    );
}

#[test]
fn two_ibr_sei_with_fmu_inverters_matches_the_parameter_files() {
    // Measured 2.6e-11 A of a 15 A peak.
    compare("two-ibr-sei", 1e-8);
}

#[test]
fn two_ibr_without_seis_is_unstable_with_fmu_inverters_too() {
    // The tie makes the pair unstable (Re λ = 0.82/s): the BDF's error controller takes
    // other steps in the two runs once they differ in the last bits, and the unstable mode
    // grows what the steps leave: 1.7e-5 of the 170 A peak at t = 2 s. Tolerance 1e-4.
    compare("two-ibr", 1e-4);
}

#[test]
fn ten_ibr_sei5_with_fmu_inverters_matches_the_parameter_files() {
    // Measured 4e-10 A.
    compare("ten-ibr-sei5", 1e-8);
}

#[test]
fn the_emt_mode_refuses_fmu_inverters_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let sc = with_fmus("two-ibr-sei", dir.path());
    let (code, _, err) = run(
        "grid-sim",
        &[
            "run",
            s(&sc),
            "--mode",
            "emt",
            "--out",
            s(&dir.path().join("o")),
        ],
    );
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("ibrs[0].fmu: the EMT mode"), "{err}");
    assert!(!dir.path().join("o").exists());
}
