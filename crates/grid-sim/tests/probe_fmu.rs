//! `grid-sim probe-gain` on FMUs as a user runs it: the probe's arithmetic on a black box
//! whose gain is known exactly, and every way an FMU can fail, each a clean exit that names
//! the FMU and the call. Subject: the toolkit's faulty FMU with a d-q port
//! (`sei-fmu-testkit`, `c/faulty.c` with `c/faulty-dq.xml`): v_od = i_oq, v_oq = i_od.

use std::process::Command;

fn probe(fmu: &std::path::Path, extra: &[&str]) -> (i32, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_grid-sim"))
        .arg("probe-gain")
        .arg(fmu)
        .args(extra)
        .output()
        .expect("grid-sim");
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stdout).into(),
        String::from_utf8_lossy(&o.stderr).into(),
    )
}

/// G(jω) = [[0, 1], [1, 0]] (the inputs held over each step and read at its end: a pure
/// delay of h/2), so σ_max = 1 Ω at every frequency: the Fourier measurement over whole
/// periods is exact to rounding.
#[test]
fn a_static_one_ohm_black_box_probes_to_one_ohm() {
    let dir = tempfile::tempdir().expect("tempdir");
    let fmu = sei_fmu_testkit::faulty_dq_fmu(dir.path());
    let (code, out, err) = probe(&fmu, &["--points", "5", "--json"]);
    assert_eq!(code, 0, "{err}");
    let r: serde_json::Value = serde_json::from_str(&out).expect("json");
    let g = r["gamma_max"].as_f64().expect("gamma_max");
    eprintln!("static 1-ohm FMU: gamma_max = {g:.15}");
    assert!((g - 1.0).abs() < 1e-12, "{g}");
    let band: Vec<f64> = r["band"]
        .as_array()
        .expect("band")
        .iter()
        .filter_map(|v| v.as_f64())
        .collect();
    let pi = std::f64::consts::PI;
    assert!(
        (band[0] - 50.0 * pi).abs() < 1e-9 && (band[1] - 8000.0 * pi).abs() < 1e-9,
        "{band:?}"
    );
}

#[test]
fn a_crash_a_hang_and_an_error_status_are_clean_exits_naming_the_fmu_and_the_call() {
    let dir = tempfile::tempdir().expect("tempdir");
    let fmu = sei_fmu_testkit::faulty_dq_fmu(dir.path());
    let (code, _, err) = probe(&fmu, &["--set", "fault=1"]);
    assert_eq!(code, 4, "{err}");
    assert!(
        err.contains("faulty-dq.fmu")
            && err.contains("crashed in fmi2DoStep")
            && err.contains("SIGSEGV"),
        "{err}"
    );
    let (code, _, err) = probe(&fmu, &["--set", "fault=2", "--fmu-timeout", "1"]);
    assert_eq!(code, 4, "{err}");
    assert!(
        err.contains("fmi2DoStep") && err.contains("did not return within 1 s"),
        "{err}"
    );
    let (code, _, err) = probe(&fmu, &["--set", "fault=3"]);
    assert_eq!(code, 4, "{err}");
    assert!(
        err.contains("returned Error") && err.contains("the solver diverged"),
        "{err}"
    );
    // Not a d-q port: the faulty FMU's plain description has no i_od.
    let plain = sei_fmu_testkit::faulty_fmu(dir.path());
    let (code, _, err) = probe(&plain, &[]);
    assert_eq!(code, 3, "{err}");
    assert!(
        err.contains("i_od") && err.contains("no such variable"),
        "{err}"
    );
    // A variable that is not a parameter or an input is not set.
    let (code, _, err) = probe(&fmu, &["--set", "x=2"]);
    assert_eq!(code, 3, "{err}");
    assert!(
        err.contains("x: has causality \"local\": only parameters and inputs are set"),
        "{err}"
    );
    // --band: LOW,HIGH as documented, finite and ordered.
    let (code, out, err) = probe(&fmu, &["--band", "200,2000", "--points", "3", "--json"]);
    assert_eq!(code, 0, "{err}");
    let r: serde_json::Value = serde_json::from_str(&out).expect("json");
    assert_eq!(r["band"], serde_json::json!([200.0, 2000.0]));
    for bad in ["1e3,1e309", "500,100", "0,100", "100"] {
        let (code, _, err) = probe(&fmu, &["--band", bad]);
        assert_eq!(code, 2, "--band {bad}: {err}");
        assert!(err.contains("--band"), "{err}");
    }
    // FMU-only flags on a parameter file, and --p-op on an FMU: usage.
    let spec =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../specs/ibr/gfm-pogaku.json");
    assert_eq!(probe(&spec, &["--operating-point", "i_od=1"]).0, 2);
    assert_eq!(probe(&fmu, &["--p-op", "100"]).0, 2);
}

/// Ctrl-C during a hanging FMU call: the tool exits with 130, the unpacked FMU's temporary
/// directory is removed, and the worker dies with the tool.
#[test]
fn an_interrupt_during_an_fmu_call_leaves_nothing_behind() {
    let dir = tempfile::tempdir().expect("tempdir");
    let fmu = sei_fmu_testkit::faulty_dq_fmu(dir.path());
    let tmp = dir.path().join("tmp");
    std::fs::create_dir(&tmp).expect("tmp");
    let mut child = Command::new(env!("CARGO_BIN_EXE_grid-sim"))
        .arg("probe-gain")
        .arg(&fmu)
        .args(["--set", "fault=2", "--fmu-timeout", "600"])
        .env("TMPDIR", &tmp)
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("grid-sim");
    let unpacked = || {
        std::fs::read_dir(&tmp)
            .map(|r| {
                r.filter_map(|e| e.ok())
                    .filter(|e| e.file_name().to_string_lossy().starts_with("sei-fmu-"))
                    .count()
            })
            .unwrap_or(0)
    };
    let t0 = std::time::Instant::now();
    while unpacked() == 0 && t0.elapsed() < std::time::Duration::from_secs(20) {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert_eq!(unpacked(), 1, "the FMU was not unpacked under TMPDIR");
    // Let the worker reach the hanging fmi2DoStep.
    std::thread::sleep(std::time::Duration::from_millis(500));
    let st = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(st.success());
    let status = child.wait().expect("wait");
    assert_eq!(status.code(), Some(130));
    assert_eq!(unpacked(), 0, "the unpacked FMU was left behind");
}

/// One unpacked copy per FMU while it is in use, and the copies a killed process left
/// behind removed at the next start (a live process's kept).
#[test]
fn stale_unpacked_fmus_of_dead_processes_are_removed_and_live_ones_kept() {
    let dir = tempfile::tempdir().expect("tempdir");
    let fmu = sei_fmu_testkit::faulty_dq_fmu(dir.path());
    let tmp = dir.path().join("tmp");
    // pid_max is at most 2^22: this process id never exists.
    let dead = tmp.join("sei-fmu-99999999-abcdef");
    let live = tmp.join(format!("sei-fmu-{}-abcdef", std::process::id()));
    for d in [&dead, &live] {
        std::fs::create_dir_all(d.join("fmu")).expect("mkdir");
        std::fs::write(d.join("fmu/x"), b"x").expect("write");
        std::fs::write(d.join(".lock"), b"").expect("lock file");
    }
    // A dead process's directory without its lock file is one being made: kept.
    let making = tmp.join("sei-fmu-99999998-abcdef");
    std::fs::create_dir_all(&making).expect("mkdir");
    let o = Command::new(env!("CARGO_BIN_EXE_grid-sim"))
        .arg("probe-gain")
        .arg(&fmu)
        .args(["--points", "3"])
        .env("TMPDIR", &tmp)
        .output()
        .expect("grid-sim");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!dead.exists(), "the dead process's copy is left");
    assert!(
        live.join("fmu/x").exists(),
        "a live process's copy was removed"
    );
    assert!(making.exists(), "a directory without its lock was removed");
    std::fs::remove_dir(&making).expect("rmdir");
    // Its own copy is gone too: only the live one remains.
    let left: Vec<_> = std::fs::read_dir(&tmp)
        .expect("tmp")
        .filter_map(|e| e.ok().map(|e| e.file_name()))
        .collect();
    assert_eq!(left.len(), 1, "{left:?}");
}
