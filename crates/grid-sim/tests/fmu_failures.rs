//! A scenario's FMU inverter runs in a worker process: its crash, its hang or its error
//! status is a reported failure naming the FMU, its inverter and the call, with exit 4, never
//! a crash of the tool. In the middle of an EMT run what was computed is written with the
//! failure in `summary.json` (docs/cli.md, exit 4); a d-q run writes nothing (its table
//! needs the FMU's outputs at every sample). An evaluation is one exchange of several FMI calls (set the states and inputs, get
//! the derivatives), which a crash does not tell apart: the error names the sequence. The subject is the testkit's
//! minimal block FMU (`crates/fmu-testkit/c/block.c`: a stiff 311 V source on the d-q port,
//! no directional derivatives, a fault from its `fault_after`-th evaluation on).

use std::path::{Path, PathBuf};
use std::process::Command;

fn scenario(dir: &Path, fmu: &Path, set: &str, extra: &str) -> PathBuf {
    let sc = format!(
        r#"{{"name": "block",
  "buses": [{{"name": "1", "load": {{"r": 25}}}}],
  "ibrs": [{{"name": "B", "fmu": "{}", "set": {{{set}}}, "coupling": {{"r": 0.03, "l": 3.5e-4}}, "bus": "1"{extra}}}],
  "events": [{{"t": 0.02, "load": {{"bus": "1", "r": 20}}}}],
  "simulation": {{"t_end": 0.04}}}}"#,
        fmu.display()
    );
    let p = dir.join("block.json");
    std::fs::write(&p, sc).unwrap();
    p
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// `grid-sim run SCENARIO --mode MODE --out OUT`: its exit code and stderr.
fn run(sc: &Path, mode: &str, out: &Path) -> (i32, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_grid-sim"))
        .arg("run")
        .arg(sc)
        .args(["--mode", mode, "--out"])
        .arg(out)
        .output()
        .unwrap();
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn a_well_behaved_block_fmu_runs_in_both_modes() {
    let dir = tempfile::tempdir().unwrap();
    let fmu = sei_fmu_testkit::block_fmu(dir.path());
    let sc = scenario(dir.path(), &fmu, "", "");
    for mode in ["dq", "emt"] {
        let out = dir.path().join(mode);
        let (code, err) = run(&sc, mode, &out);
        assert_eq!(code, 0, "{mode}: {err}");
        let summary = summary(&out);
        assert!(
            summary["failure"].is_null(),
            "{mode}: {}",
            summary["failure"]
        );
        // The source sags by i_d/(kC) = 0.1 V per ampere: v_d = 311 − i_d/10, i_d the d part
        // of v_d/(25.03 + jω₀L_c) (the block's frame is the network's: ω = ω₀).
        let v = summary["stages"][0]["equilibrium"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s[0] == "B.v_d")
            .map(|s| s[1].as_f64().unwrap())
            .unwrap();
        let (r, x) = (25.03, 100.0 * std::f64::consts::PI * 3.5e-4);
        let i_d = v * r / (r * r + x * x);
        assert!((v - (311.0 - i_d / 10.0)).abs() < 1e-6, "{mode}: v_d = {v}");
    }
}

/// Runs the block FMU with `fault` from evaluation `after` on; returns stderr.
fn failing(mode: &str, fault: i32, after: i32, timeout: Option<f64>) -> String {
    let dir = tempfile::tempdir().unwrap();
    let fmu = sei_fmu_testkit::block_fmu(dir.path());
    let extra = timeout.map_or(String::new(), |t| format!(r#", "fmu_timeout": {t}"#));
    let sc = scenario(
        dir.path(),
        &fmu,
        &format!(r#""fault": {fault}, "fault_after": {after}"#),
        &extra,
    );
    let out = dir.path().join("out");
    let t0 = std::time::Instant::now();
    let (code, err) = run(&sc, mode, &out);
    assert!(
        t0.elapsed().as_secs() < 60,
        "{mode}: took {:?}",
        t0.elapsed()
    );
    assert_eq!(code, 4, "{mode} fault {fault}: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.contains("block.fmu") && err.contains("IBR B (ibrs[0].fmu)"),
        "{err}"
    );
    if out.exists() {
        // Stopped in the middle: the failure is in the summary too.
        let summary = summary(&out);
        let f = summary["failure"].as_str().unwrap_or_default().to_string();
        assert!(f.contains("block.fmu"), "{mode}: failure {f}");
        return format!("{err}\n{f}");
    }
    err
}

#[test]
fn a_crash_in_the_middle_of_a_run_names_the_fmu_and_the_call() {
    // In the d-q mode: in the equilibrium's Newton (the 20th evaluation).
    let e = failing("dq", 1, 20, None);
    assert!(
        e.contains("crashed in") && e.contains("fmi2GetDerivatives") && e.contains("SIGSEGV"),
        "{e}"
    );
    // In the middle of the EMT run (the 1000 steps of the warm-up, then 500 of the run).
    let e = failing("emt", 1, 1500, None);
    assert!(
        e.contains("crashed in") && e.contains("fmi2DoStep") && e.contains("SIGSEGV"),
        "{e}"
    );
}

#[test]
fn an_error_status_is_reported_with_what_the_fmu_logged() {
    let e = failing("dq", 3, 20, None);
    assert!(
        e.contains("fmi2GetDerivatives") && e.contains("the model diverged"),
        "{e}"
    );
    let e = failing("emt", 3, 1500, None);
    assert!(
        e.contains("fmi2DoStep") && e.contains("the model diverged"),
        "{e}"
    );
}

#[test]
fn a_hang_is_killed_at_the_scenario_s_timeout() {
    let e = failing("dq", 2, 20, Some(2.0));
    assert!(
        e.contains("fmi2GetDerivatives") && e.contains("did not return within 2 s"),
        "{e}"
    );
}
