//! Bad scenario files are refused with the file and the field named.

use std::process::Command;

fn refuse(body: &str, expect: &str) {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("bad.json");
    let ibr = format!(
        "{}/../../specs/ibr/gfm-pogaku.json",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::write(&f, body.replace("IBR_FILE", &ibr)).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_grid-sim"))
        .args(["eig", f.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_ne!(o.status.code(), Some(0), "accepted: {body}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.contains("bad.json") && err.contains(expect),
        "expected `{expect}` in: {err}"
    );
}

const BUSES: &str =
    r#""buses": [{"name": "1", "load": {"r": 25}}, {"name": "2", "load": {"r": 20}}]"#;
const IBRS: &str = r#""ibrs": [{"name": "A", "params": "IBR_FILE", "bus": "1"}, {"name": "B", "params": "IBR_FILE", "bus": "2"}]"#;

#[test]
fn refusals() {
    let sim = r#""simulation": {"t_end": 1.0}"#;
    // An FMU inverter: its coupling inductor is the scenario's, the file must exist, and
    // it is one of params and fmu.
    refuse(
        &format!(r#"{{{BUSES}, "ibrs": [{{"name": "A", "fmu": "a.fmu", "bus": "1"}}], {sim}}}"#),
        "ibrs[0].coupling: an FMU inverter needs its coupling inductor",
    );
    refuse(
        &format!(
            r#"{{{BUSES}, "ibrs": [{{"name": "A", "fmu": "a.fmu", "coupling": {{"r": 0.03, "l": 3.5e-4}}, "bus": "1"}}], {sim}}}"#
        ),
        "ibrs[0].fmu: ",
    );
    refuse(
        &format!(
            r#"{{{BUSES}, "ibrs": [{{"name": "A", "fmu": "a.fmu", "params": "IBR_FILE", "bus": "1"}}], {sim}}}"#
        ),
        "ibrs[0]: give \"params\" or \"fmu\", not both",
    );
    refuse(
        &format!(
            r#"{{{BUSES}, "ibrs": [{{"name": "A", "fmu": "a.fmu", "coupling": {{"r": 0.03, "l": 3.5e-4}}, "set": {{"i_od": 1}}, "bus": "1"}}], {sim}}}"#
        ),
        "ibrs[0].set.i_od: the port's input: the network drives it",
    );
    refuse(
        &format!(r#"{{{BUSES}, "ibrs": [{{"name": "A", "bus": "1"}}], {sim}}}"#),
        "ibrs[0]: give the inverter's parameter file as \"params\" (or its FMU as \"fmu\")",
    );
    refuse(
        &format!(
            r#"{{{BUSES}, "ibrs": [{{"name": "A", "params": "IBR_FILE", "set": {{"k": 1}}, "bus": "1"}}], {sim}}}"#
        ),
        "ibrs[0].set: only an FMU inverter",
    );
    let line = r#""lines": [{"name": "tie", "from": "1", "to": "2", "r": 0.23, "l": 3e-4, "closed": false}]"#;
    refuse(
        &format!(r#"{{"buses": [{{"name": "1", "load": {{"r": -25}}}}], {IBRS}, {sim}}}"#),
        "buses[0].load.r: must be a finite positive",
    );
    refuse(
        &format!(
            r#"{{{BUSES}, {IBRS}, "lines": [{{"name": "t", "from": "1", "to": "9", "r": 0.2, "l": 1e-3}}], {sim}}}"#
        ),
        "lines[0].to: bus \"9\" does not exist",
    );
    refuse(
        &format!(r#"{{{BUSES}, {IBRS}, {line}, "events": [{{"t": 3.0, "close": "tie"}}], {sim}}}"#),
        "events[0].t: 3 is after simulation.t_end",
    );
    refuse(
        &format!(
            r#"{{{BUSES}, {IBRS}, {line}, "events": [{{"t": 0.5, "close": "nope"}}], {sim}}}"#
        ),
        "events[0].close: line \"nope\" does not exist",
    );
    refuse(
        &format!(
            r#"{{"buses": [{{"name": "1", "load": {{"r": 25}}}}, {{"name": "2"}}], {IBRS}, {sim}}}"#
        ),
        "buses[1]: bus \"2\" has no resistive or constant-power load and no r_n",
    );
    refuse(
        &format!(
            r#"{{"buses": [{{"name": "1", "load": {{"r": 25}}}}, {{"name": "2", "load": {{"r": 20}}}}], "ibrs": [{{"name": "A", "params": "IBR_FILE", "bus": "1"}}], {sim}}}"#
        ),
        "have no connected grid-forming IBR in topology stage 0",
    );
    refuse(
        &format!(r#"{{{BUSES}, {IBRS}, {sim}, "colour": "red"}}"#),
        "unknown field `colour`",
    );
    refuse(
        &format!(
            r#"{{{BUSES}, "ibrs": [{{"name": "A", "params": "IBR_FILE", "bus": "1", "overrides": {{"lf": -1}}}}], {sim}}}"#
        ),
        "lf: must be a positive number in [1e-12, 1e12]",
    );
    refuse(
        &format!(
            r#"{{{BUSES}, "ibrs": [{{"name": "A", "params": "missing.json", "bus": "1"}}], {sim}}}"#
        ),
        "ibrs[0].params: cannot read",
    );
    refuse(
        &format!(
            r#"{{{BUSES}, "ibrs": [{{"name": "A", "params": "IBR_FILE", "bus": "1", "sei": {{"alpha": 0.1}}}}], {sim}}}"#
        ),
        "ibrs[0].sei: give either",
    );
    refuse(
        &format!(r#"{{{BUSES}, {IBRS}, "simulation": {{"t_end": -1}}}}"#),
        "simulation.t_end: must be a finite positive",
    );
    refuse("{ not json", "key must be a string");
    refuse(
        &format!(
            r#"{{"buses": [{{"name": "1", "load": {{"r": 25, "p": 100}}}}], "ibrs": [{{"name": "A", "params": "IBR_FILE", "bus": "1"}}], {sim}}}"#
        ),
        "buses[0].load: give exactly one of",
    );
    refuse(
        &format!(
            r#"{{"buses": [{{"name": "1", "load": {{"p": 100, "l": 0.01}}}}], "ibrs": [{{"name": "A", "params": "IBR_FILE", "bus": "1"}}], {sim}}}"#
        ),
        "buses[0].load.l: l belongs to a constant-impedance load",
    );
    refuse(
        &format!(
            r#"{{"buses": [{{"name": "1", "load": {{"p": -100}}}}], "ibrs": [{{"name": "A", "params": "IBR_FILE", "bus": "1"}}], {sim}}}"#
        ),
        "buses[0].load.p: must be a finite positive",
    );
    refuse(
        &format!(
            r#"{{"buses": [{{"name": "1", "load": {{"r": 10, "l": -0.01}}}}], "ibrs": [{{"name": "A", "params": "IBR_FILE", "bus": "1"}}], {sim}}}"#
        ),
        "buses[0].load.l: must be a finite positive",
    );
    refuse(
        &format!(
            r#"{{"buses": [{{"name": "1", "load": {{"r": 10, "l": 0.01}}}}], "ibrs": [{{"name": "A", "params": "IBR_FILE", "bus": "1"}}], {sim}}}"#
        ),
        "with inductive branches only its voltage would be undefined",
    );
    refuse(
        &format!(
            r#"{{"buses": [{{"name": "1", "load": {{"r": 25}}}}, {{"name": "1", "load": {{"r": 20}}}}], {IBRS}, {sim}}}"#
        ),
        "buses[1].name: duplicate bus \"1\"",
    );
    // Events beyond lines: load steps and IBR breakers.
    refuse(
        &format!(
            r#"{{{BUSES}, {IBRS}, "events": [{{"t": 0.5, "load": {{"bus": "7", "r": 10}}}}], {sim}}}"#
        ),
        "events[0].load.bus: bus \"7\" does not exist",
    );
    refuse(
        &format!(
            r#"{{{BUSES}, {IBRS}, "events": [{{"t": 0.5, "load": {{"bus": "1", "r": 0}}}}], {sim}}}"#
        ),
        "events[0].load.r: must be a finite positive",
    );
    refuse(
        &format!(r#"{{{BUSES}, {IBRS}, "events": [{{"t": 0.5, "load": {{"bus": "1"}}}}], {sim}}}"#),
        "bus \"1\" has no resistive or constant-power load and no r_n in topology stage 1 (from t = 0.5)",
    );
    refuse(
        &format!(r#"{{{BUSES}, {IBRS}, "events": [{{"t": 0.5, "load": {{"r": 10}}}}], {sim}}}"#),
        "events[0].load.bus: a load step names its bus",
    );
    refuse(
        &format!(
            r#"{{"buses": [{{"name": "1", "load": {{"bus": "1", "r": 25}}}}], "ibrs": [{{"name": "A", "params": "IBR_FILE", "bus": "1"}}], {sim}}}"#
        ),
        "buses[0].load.bus: a bus's own load names no bus",
    );
    refuse(
        &format!(r#"{{{BUSES}, {IBRS}, "events": [{{"t": 0.5, "connect": "Z"}}], {sim}}}"#),
        "events[0].connect: IBR \"Z\" does not exist",
    );
    refuse(
        &format!(r#"{{{BUSES}, {IBRS}, "events": [{{"t": 0.5, "disconnect": "B"}}], {sim}}}"#),
        "buses [\"2\"] have no connected grid-forming IBR in topology stage 1",
    );
    refuse(
        &format!(
            r#"{{{BUSES}, {IBRS}, {line}, "events": [{{"t": 0.5, "close": "tie", "disconnect": "B"}}], {sim}}}"#
        ),
        "events[0]: give exactly one of",
    );
    refuse(
        &format!(
            r#"{{{BUSES}, {IBRS}, "simulation": {{"t_end": 1, "record": ["A.i_od", "Z.*"]}}}}"#
        ),
        "simulation.record[1]: \"Z.*\" matches no column",
    );
    refuse(
        &format!(r#"{{{BUSES}, {IBRS}, "simulation": {{"t_end": 1, "rtol": 0}}}}"#),
        "simulation.rtol: must be a finite positive",
    );
    refuse(
        &format!(
            r#"{{{BUSES}, "ibrs": [{{"name": "A", "params": "IBR_FILE", "bus": "1", "sei": {{"alpha": 0.1, "beta": 1, "kappa": 0.3}}}}, {{"name": "B", "params": "IBR_FILE", "bus": "2"}}], "simulation": {{"t_end": 1, "model": "droop"}}}}"#
        ),
        "ibrs[0].sei: an SEI acts in the EMT time scale",
    );
    refuse(
        &format!(r#"{{{BUSES}, {IBRS}, "simulation": {{"t_end": 1, "model": "phasor"}}}}"#),
        "unknown variant `phasor`",
    );
}

/// `grid-sim ARGS… SCENARIO --out DIR` on `body`: its exit code, its stderr then stdout,
/// and whether DIR was left behind.
fn run_on(body: &str, args: &[&str]) -> (Option<i32>, String, bool) {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("flat.json");
    let ibr = format!(
        "{}/../../specs/ibr/gfm-pogaku.json",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::write(&f, body.replace("IBR_FILE", &ibr)).unwrap();
    let out = dir.path().join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_grid-sim"))
        .args(args)
        .arg(&f)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    // stderr, then stdout (a `--json` report).
    let err = String::from_utf8_lossy(&o.stderr).into_owned() + &String::from_utf8_lossy(&o.stdout);
    assert!(!err.contains("panicked"), "{err}");
    (o.status.code(), err, out.exists())
}

/// The flat start (`simulation.start`, `warm_up`): bad values named, the d-q mode and the
/// PWM converter refused (exit 2), a warm-up too short to settle refused (exit 4) with the
/// field named; nothing written.
#[test]
fn flat_start_refusals() {
    let sim =
        |extra: &str| format!(r#"{{{BUSES}, {IBRS}, "simulation": {{"t_end": 0.3{extra}}}}}"#);
    refuse(&sim(r#", "start": "cold""#), "simulation.start: \"cold\"");
    refuse(
        &sim(r#", "warm_up": 0"#),
        "simulation.warm_up: 0 s is outside [0.01, 60] s",
    );
    let flat = sim(r#", "start": "flat""#);
    let (code, err, left) = run_on(&flat, &["run"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("simulation.start") && !left, "{err}");
    let (code, err, left) = run_on(&flat, &["run", "--mode", "emt"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("--converter average") && !left, "{err}");
    let (code, err, left) = run_on(&flat, &["sweep", "--members", "2"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("simulation.start") && !left, "{err}");
    // 50 ms of warm-up cannot settle the droop (its slowest mode is −31/s).
    let short = sim(r#", "start": "flat", "warm_up": 0.05"#);
    let (code, err, left) = run_on(&short, &["run", "--mode", "emt", "--converter", "average"]);
    assert_eq!(code, Some(4), "{err}");
    assert!(
        err.contains("simulation.warm_up: the flat start has not settled") && !left,
        "{err}"
    );
    // The step budget counts the warm-up: 60 s of it at 1 µs is 6e7 steps for a 0.3 s run.
    let long = sim(r#", "start": "flat", "warm_up": 60"#);
    let (code, err, left) = run_on(
        &long,
        &[
            "run",
            "--mode",
            "emt",
            "--converter",
            "average",
            "--step",
            "1e-6",
        ],
    );
    assert_eq!(code, Some(6), "{err}");
    assert!(err.contains("integration steps") && !left, "{err}");
    // Settled at the default 1 s: runs, its verdicts from the waveforms.
    let (code, err, left) = run_on(
        &flat,
        &["run", "--mode", "emt", "--converter", "average", "--json"],
    );
    assert_eq!(code, Some(0), "{err}");
    assert!(left);
    assert!(err.contains("\"verdict_from\": \"waveforms\""), "{err}");
}
