//! Scenarios whose inverters are FMUs (`"fmu"` in place of `"params"`): the seed's
//! `two-ibr-sei` and `ten-ibr-sei5` with every inverter replaced by the FMU `gain-cert
//! export-fmu` makes of its parameter file give the parameter-file runs' stability verdict
//! at every stage and the same terminal currents (d-q model). The FMU is integrated by the
//! same BDF with its directional derivatives in the Jacobian, so the two runs solve the
//! same equations: at the same state the two Jacobians are bit for bit equal, the
//! equilibria of every stage agree to 1e-12 relative (Newton from different starts: the
//! FMU's states are unknown to the host until its own steady state is solved), and the
//! currents to 1e-9 A (tolerance 5e-10 of the peak). The largest real part of the
//! eigenvalues agrees to 1e-11 relative (measured: 1.6e-11 on `ten-ibr-sei5`, 1.5e-12 on
//! `two-ibr-sei`, 4.6e-12 on `two-ibr`; tolerance 1e-9) since the dense eigensolver works on
//! the balanced Jacobian: before, its backward error ε‖J‖ on this Jacobian with entries up
//! to 1.2e7/s moved it by up to 5.6e-5.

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
    with_port_fmus(name, dir, "dq")
}

/// [`with_fmus`] with the FMUs on `port`: `dq` (the certification export: model exchange,
/// which the d-q mode needs), `op` (the operator's export of the d-q port: co-simulation
/// only) or `abc`.
fn with_port_fmus(name: &str, dir: &Path, port: &str) -> PathBuf {
    let src = spec(&format!("scenarios/{name}.json"));
    let mut sc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&src).unwrap()).unwrap();
    let scen_dir = src.parent().unwrap().to_path_buf();
    for ibr in sc["ibrs"].as_array_mut().unwrap() {
        let params = scen_dir.join(ibr["params"].as_str().unwrap());
        let file: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&params).unwrap()).unwrap();
        let stem = params.file_stem().unwrap().to_str().unwrap().to_string();
        let fmu = dir.join(format!("{stem}-{port}.fmu"));
        if !fmu.exists() {
            ok(
                "gain-cert",
                &[
                    "export-fmu",
                    "--ibr",
                    s(&params),
                    "--port",
                    if port == "abc" { "abc" } else { "dq" },
                    // The d-q mode needs model exchange: the certification export.
                    "--for",
                    if port == "dq" {
                        "certification"
                    } else {
                        "operator"
                    },
                    "--out",
                    s(&fmu),
                ],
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
    let out = dir.join(format!("{name}-fmu-{port}.json"));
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
    read_run(out)
}

fn read_run(out: &Path) -> Run {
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
                // null for a verdict from the waveforms (a flat start).
                st["max_real_eig"].as_f64().unwrap_or(f64::NAN),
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
        assert!(rel < 1e-9, "{name}: stage {k}: max Re λ {} vs {}", p.1, f.1);
        // docs/fmi.md quotes the last stage of two-ibr-sei: −1.93288243.
        if name == "two-ibr-sei" && k == 1 {
            assert!((f.1 + 1.93288243).abs() < 1e-8, "{}", f.1);
        }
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
    // Measured 3.5e-11 A of a 15.5 A peak.
    compare("two-ibr-sei", 5e-10);
}

#[test]
fn two_ibr_without_seis_is_unstable_with_fmu_inverters_too() {
    // The tie makes the pair unstable (Re λ = 0.82/s): the BDF's error controller takes
    // other steps in the two runs once they differ in the last bits, and the unstable mode
    // grows what the steps leave: 2.0e-5 of the 170 A peak at t = 2 s. Tolerance 1e-4.
    compare("two-ibr", 1e-4);
}

#[test]
fn ten_ibr_sei5_with_fmu_inverters_matches_the_parameter_files() {
    // Measured 1.0e-9 A of a 16.9 A peak.
    compare("ten-ibr-sei5", 5e-10);
}

/// The largest difference of the d-q terminal currents of two runs, over all samples and
/// over the samples before `t`.
fn current_difference(a: &Run, b: &Run, before: f64) -> (f64, f64) {
    column_difference(a, b, before, &[".i_od", ".i_oq"])
}

/// [`current_difference`] on the phase currents `i_a`, `i_b`, `i_c` (stationary frame:
/// independent of the frame each run follows an inverter in).
fn phase_current_difference(a: &Run, b: &Run, before: f64) -> (f64, f64) {
    column_difference(a, b, before, &[".i_a", ".i_b", ".i_c"])
}

/// The largest difference between `a` and `b` over the columns ending in one of
/// `suffixes`, and over the samples before `before`.
fn column_difference(a: &Run, b: &Run, before: f64, suffixes: &[&str]) -> (f64, f64) {
    assert_eq!(a.header, b.header);
    let (mut all, mut early): (f64, f64) = (0.0, 0.0);
    for (j, col) in a.header.iter().enumerate() {
        if suffixes.iter().any(|s| col.ends_with(s)) {
            for (x, y) in a.rows.iter().zip(&b.rows) {
                let d = (x[j] - y[j]).abs();
                all = all.max(d);
                if x[0] < before {
                    early = early.max(d);
                }
            }
        }
    }
    (all, early)
}

/// The scenario `name` cut at `t_end` (the events after it dropped), as it is (its paths
/// made absolute) and with FMUs.
fn cut_pair(name: &str, t_end: f64, dir: &Path) -> (PathBuf, PathBuf) {
    cut_pair_as(name, t_end, dir, "dq", "equilibrium")
}

/// [`cut_pair`] with the FMUs on `port`, both scenarios' EMT runs starting at `start`.
fn cut_pair_as(name: &str, t_end: f64, dir: &Path, port: &str, start: &str) -> (PathBuf, PathBuf) {
    let cut = |p: &Path, out: &Path, absolute: bool| {
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
        // The parameter files' run starts as asked; the FMUs' as their port makes it (a
        // three-phase FMU's run starts flat by itself).
        v["simulation"] = match absolute {
            true => serde_json::json!({ "t_end": t_end, "start": start }),
            false => serde_json::json!({ "t_end": t_end }),
        };
        if let Some(ev) = v.get_mut("events").and_then(|e| e.as_array_mut()) {
            ev.retain(|e| e["t"].as_f64().unwrap() <= t_end);
        }
        if absolute {
            for ibr in v["ibrs"].as_array_mut().unwrap() {
                let q = spec("scenarios").join(ibr["params"].as_str().unwrap());
                ibr["params"] = q.to_str().unwrap().into();
                if let Some(d) = ibr.get("sei").and_then(|z| z.get("design")).cloned() {
                    let q = spec("scenarios").join(d.as_str().unwrap());
                    ibr["sei"]["design"] = q.to_str().unwrap().into();
                }
            }
        }
        std::fs::write(out, v.to_string()).unwrap();
        out.to_path_buf()
    };
    let params = cut(
        &spec(&format!("scenarios/{name}.json")),
        &dir.join(format!("{name}-cut-{start}.json")),
        true,
    );
    let fmus = cut(
        &with_port_fmus(name, dir, port),
        &dir.join(format!("{name}-fmu-{port}-cut.json")),
        false,
    );
    (params, fmus)
}

/// `two-ibr-sei` cut at 1.0 s with its FMUs on `port` (see [`with_port_fmus`]), run in the
/// EMT mode from the flat start at the default communication step and at 20 µs, against
/// the parameter files' run from the same start: every run's verdicts are the equilibrium
/// run's eigenvalue verdicts (stable, stable). The FMU scenario and the d-q current
/// differences [through the tie at 10 µs, before it at 10 µs, the same at 20 µs], printed.
fn flat_start_against_parameter_files(dir: &Path, port: &str) -> (PathBuf, [f64; 4]) {
    let (params, fmus) = cut_pair_as("two-ibr-sei", 1.0, dir, port, "flat");
    let (at_equilibrium, _) = cut_pair("two-ibr-sei", 1.0, dir);
    let eigen = emt(&at_equilibrium, &dir.join("e"), &[]);
    let reference = emt(&params, &dir.join("p"), &[]);
    let h10 = emt(&fmus, &dir.join(format!("{port}10")), &[]);
    let h20 = emt(
        &fmus,
        &dir.join(format!("{port}20")),
        &["--fmu-step", "20e-6"],
    );
    let verdicts = |r: &Run| r.stages.iter().map(|s| s.0).collect::<Vec<_>>();
    assert_eq!(verdicts(&eigen), vec![true, true]);
    for r in [&reference, &h10, &h20] {
        assert_eq!(verdicts(r), verdicts(&eigen));
    }
    let (e10, early10) = current_difference(&h10, &reference, 0.4);
    let (e20, early20) = current_difference(&h20, &reference, 0.4);
    println!(
        "{port}: before the tie {early10:.3e} / {early20:.3e} A; through it {e20:.4} A at 20 µs, {e10:.4} A at 10 µs (ratio {:.2})",
        e20 / e10
    );
    (fmus, [e10, early10, e20, early20])
}

/// The operator's export of the d-q port (co-simulation only, no d-q model) in the EMT
/// mode, which starts its scenario flat as a three-phase FMU's, against the parameter
/// files' EMT run from the same flat start: `two-ibr-sei` cut at 1.0 s.
///
/// Measured (2-core EPYC, d-q currents): before the tie 7.3e-8 A (10 µs) and 1.1e-7 A (20
/// µs) apart; through the tie 0.0816 A at 10 µs and 0.169 A at 20 µs, of a 21.6 A peak:
/// the Jacobi coupling's error, first order in H, within 3 % of the three-phase port's over
/// the same window (whose input held in the stationary frame shows before the tie, 7.4e-4 A).
/// Asserted: the waveform verdicts are the eigenvalues' (stable, stable), 2e-7 A before the
/// tie, the two errors within 2 % of those figures, the ratio 1.7 to 2.3, and the d-q mode
/// and a sweep refuse the scenario (exit 2) saying why.
#[test]
fn operators_exports_are_co_simulated_from_the_flat_start() {
    let dir = tempfile::tempdir().unwrap();
    let (op, [e10, early10, e20, early20]) = flat_start_against_parameter_files(dir.path(), "op");
    for args in [
        vec!["run", s(&op), "--out", s(&dir.path().join("dq"))],
        vec![
            "sweep",
            s(&op),
            "--members",
            "2",
            "--out",
            s(&dir.path().join("sw")),
        ],
    ] {
        let (code, _, err) = run("grid-sim", &args);
        assert_eq!(code, 2, "{err}");
        assert!(
            err.contains("co-simulation only (no model exchange: an operator's export)")
                && err.contains("--mode emt"),
            "{err}"
        );
    }
    assert!(!dir.path().join("dq").exists() && !dir.path().join("sw").exists());
    assert!(early10 < 2e-7 && early20 < 2e-7, "{early10} {early20}");
    assert!((e10 / 0.0816 - 1.0).abs() < 0.02, "{e10}");
    assert!((e20 / 0.1689 - 1.0).abs() < 0.02, "{e20}");
    assert!((1.7..2.3).contains(&(e20 / e10)), "{e20} / {e10}");
}

/// `fmu` with its `omega` output removed from the model description (the library still
/// answers it, but nothing asks): a three-phase FMU as an EMT tool exports one, v_abc out
/// and nothing about its control frame. Written to `out`.
fn without_omega(fmu: &Path, out: &Path) {
    let u = sei_fmi::archive::unpack(fmu, sei_fmi::archive::ArchiveLimits::default()).unwrap();
    let md: String = u
        .model_description
        .lines()
        .filter(|l| !l.contains("name=\"omega\""))
        .filter(|l| !l.contains("<Unknown index=\"7\"/>"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert!(!md.contains("omega") && md.contains("name=\"v_c\""), "{md}");
    let md_path = out.with_extension("xml");
    std::fs::write(&md_path, md).unwrap();
    sei_fmu_testkit::pack(
        out,
        &[
            ("modelDescription.xml".into(), md_path),
            (
                "binaries/linux64/sei_inverter.so".into(),
                u.root().join("binaries/linux64/sei_inverter.so"),
            ),
        ],
    );
}

/// Three-phase FMUs without `omega` (as many EMT tools export an inverter): the host
/// locks a frame onto each FMU's voltage with its PLL (`grid_sim::host_pll`), from the
/// no-load frequency it measures when it opens the FMU. `two-ibr-sei` cut at 1.0 s from the
/// flat start, against the parameter files' EMT run from the same start.
///
/// Measured (2-core EPYC, phase currents): before the tie 1.75e-3 A from the parameter
/// files' run, as the same FMUs with `omega` (the flat start is the same: the SEIs are not
/// acting yet); through the tie 0.414 A, against 0.0749 A with `omega`, of a 21.6 A peak:
/// the SEI law runs in the frame the PLL locks onto the terminal voltage, not in the
/// inverter's control frame, which moves differently through the transient (the d-q
/// currents, each in its run's frame, 0.353 A apart).
/// Asserted: the waveform verdicts are the parameter files' (stable, stable), and the
/// figures within 2 %.
#[test]
fn three_phase_fmus_without_omega_are_followed_by_the_hosts_pll() {
    let dir = tempfile::tempdir().unwrap();
    let (params, abc) = cut_pair_as("two-ibr-sei", 1.0, dir.path(), "abc", "flat");
    let mut sc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&abc).unwrap()).unwrap();
    for ibr in sc["ibrs"].as_array_mut().unwrap() {
        let with = PathBuf::from(ibr["fmu"].as_str().unwrap());
        let without = with.with_file_name(format!(
            "{}-no-omega.fmu",
            with.file_stem().unwrap().to_str().unwrap()
        ));
        if !without.exists() {
            without_omega(&with, &without);
        }
        ibr["fmu"] = without.to_str().unwrap().into();
    }
    let no_omega = dir.path().join("no-omega.json");
    std::fs::write(&no_omega, sc.to_string()).unwrap();
    let reference = emt(&params, &dir.path().join("p"), &[]);
    let with = emt(&abc, &dir.path().join("a"), &[]);
    let pll = emt(&no_omega, &dir.path().join("pll"), &[]);
    let verdicts = |r: &Run| r.stages.iter().map(|s| s.0).collect::<Vec<_>>();
    assert_eq!(verdicts(&reference), vec![true, true]);
    assert_eq!(verdicts(&with), verdicts(&reference));
    assert_eq!(verdicts(&pll), verdicts(&reference));
    let (w10, wearly10) = phase_current_difference(&with, &reference, 0.4);
    let (e10, early10) = phase_current_difference(&pll, &reference, 0.4);
    let (f10, _) = current_difference(&pll, &reference, 0.4);
    println!("three-phase port, phase currents: with omega before the tie {wearly10:.3e} A, through it {w10:.4} A; without omega (host PLL) {early10:.3e} A, {e10:.4} A; d-q currents in each run's frame {f10:.4} A");
    assert!((wearly10 / 1.747e-3 - 1.0).abs() < 0.02, "{wearly10}");
    assert!((early10 / 1.747e-3 - 1.0).abs() < 0.02, "{early10}");
    assert!((w10 / 0.0749 - 1.0).abs() < 0.02, "{w10}");
    assert!((e10 / 0.4143 - 1.0).abs() < 0.02, "{e10}");
    assert!((f10 / 0.3532 - 1.0).abs() < 0.02, "{f10}");
}

/// An EMT run with the averaged converter, read back.
fn emt(sc: &Path, out: &Path, extra: &[&str]) -> Run {
    let mut args = vec!["run", s(sc), "--mode", "emt", "--converter", "average"];
    args.extend(extra);
    args.extend(["--out", s(out)]);
    ok("grid-sim", &args);
    read_run(out)
}

/// EMT mode: each FMU co-simulated with the network at communication step H (Jacobi
/// coupling, outputs held in the inverter's rotating frame: `crate::emt::CoSim`), against
/// the parameter files' EMT run with the averaged converter (the FMU's own converter is
/// averaged). `two-ibr-sei` cut at 0.6 s: the tie closes at 0.4 s.
///
/// Measured (2-core Xeon): before the tie the runs agree to 3e-8 (10 µs) and 6.5e-8 A (20 µs) (the FMUs' hidden states
/// after the warm-up, against the d-q equilibrium); through the tie's transient the error is
/// first order in H: 0.050 A at 20 µs, 0.024 A at 10 µs (the default), of a 15.7 A peak.
/// Asserted: the verdicts equal, 2e-7 A before the tie, the two errors to 2 % of those figures,
/// and halving H divides the error by 1.7 to 2.3.
#[test]
fn the_emt_mode_co_simulates_fmu_inverters_first_order_in_the_communication_step() {
    let dir = tempfile::tempdir().unwrap();
    let (params, fmus) = cut_pair("two-ibr-sei", 0.6, dir.path());
    let reference = emt(&params, &dir.path().join("p"), &[]);
    let h10 = emt(&fmus, &dir.path().join("f10"), &[]);
    let h20 = emt(&fmus, &dir.path().join("f20"), &["--fmu-step", "20e-6"]);
    for r in [&h10, &h20] {
        assert_eq!(
            r.stages.iter().map(|s| s.0).collect::<Vec<_>>(),
            reference.stages.iter().map(|s| s.0).collect::<Vec<_>>()
        );
    }
    let (e10, early10) = current_difference(&h10, &reference, 0.4);
    let (e20, early20) = current_difference(&h20, &reference, 0.4);
    println!(
        "EMT co-simulation: before the tie {early10:.2e} / {early20:.2e} A; through it {e20:.4} A at 20 µs, {e10:.4} A at 10 µs (ratio {:.2})",
        e20 / e10
    );
    assert!(early10 < 2e-7 && early20 < 2e-7, "{early10} {early20}");
    // The figures docs/fmi.md quotes, to 2 %: the run is deterministic.
    assert!((e10 / 0.0242 - 1.0).abs() < 0.02, "{e10}");
    assert!((e20 / 0.0501 - 1.0).abs() < 0.02, "{e20}");
    assert!((1.7..2.3).contains(&(e20 / e10)), "{e20} / {e10}");
}

/// `ten-ibr-sei5` cut at 1.2 s (its first two ties), every inverter an FMU, EMT at H = 20
/// µs against the parameter files' EMT run. Measured over the whole 3 s run: the same
/// verdicts, 1.2e-7 A apart before the first tie, 0.043 A through the ties (first order in
/// H, as the two-inverter case shows).
#[test]
fn ten_ibr_sei5_with_fmu_inverters_in_the_emt_mode() {
    let dir = tempfile::tempdir().unwrap();
    let (params, fmus) = cut_pair("ten-ibr-sei5", 1.2, dir.path());
    let reference = emt(&params, &dir.path().join("p"), &[]);
    let co = emt(&fmus, &dir.path().join("f"), &["--fmu-step", "20e-6"]);
    assert_eq!(
        co.stages.iter().map(|s| s.0).collect::<Vec<_>>(),
        reference.stages.iter().map(|s| s.0).collect::<Vec<_>>()
    );
    let (all, early) = current_difference(&co, &reference, 0.4);
    println!("ten-ibr-sei5 EMT, FMUs at 20 µs: {early:.2e} A before the first tie, {all:.4} A through the ties");
    assert!(early < 5e-7, "{early}");
    // docs/fmi.md's 0.043 A, to 3 %.
    assert!((all / 0.0425 - 1.0).abs() < 0.03, "{all}");
}

#[test]
fn the_emt_mode_refuses_a_bad_communication_step() {
    let dir = tempfile::tempdir().unwrap();
    let sc = with_fmus("two-ibr-sei", dir.path());
    let (code, _, err) = run(
        "grid-sim",
        &[
            "run",
            s(&sc),
            "--mode",
            "emt",
            "--fmu-step",
            "0.5",
            "--out",
            s(&dir.path().join("o")),
        ],
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--fmu-step"), "{err}");
    assert!(!dir.path().join("o").exists());
}

/// `grid-sim sweep` on a base scenario with FMU inverters: the members are evaluated (each
/// starts its own workers), and a member written as a scenario carries its FMUs beside it,
/// so that it runs from anywhere.
#[test]
fn a_sweep_of_fmu_inverters_writes_members_that_run_anywhere() {
    let dir = tempfile::tempdir().unwrap();
    let base = with_fmus("two-ibr-sei", dir.path());
    let sweep = dir.path().join("sweep");
    ok(
        "grid-sim",
        &["sweep", s(&base), "--members", "2", "--out", s(&sweep)],
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sweep.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(report["summary"]["with_seis"]["stable"], 2, "{report}");
    let member = dir.path().join("elsewhere/deeper");
    ok(
        "grid-sim",
        &[
            "sweep",
            s(&base),
            "--members",
            "2",
            "--member",
            "1",
            "--out",
            s(&member),
        ],
    );
    // The base and its FMUs gone: the member's copies are what it runs.
    for f in std::fs::read_dir(dir.path()).unwrap() {
        let p = f.unwrap().path();
        if p.extension().is_some_and(|e| e == "fmu") {
            std::fs::remove_file(p).unwrap();
        }
    }
    let r = run_dq(&member.join("member-1.json"), &dir.path().join("m1"));
    assert!(r.stages.iter().all(|st| st.0), "{:?}", r.stages);
}

/// An FMU with its slow controls held (the certified EMT-time-scale model) is refused in a
/// scenario, with the held states named: a run integrates the whole dynamics.
#[test]
fn an_fmu_with_held_states_is_refused_with_the_states_named() {
    let dir = tempfile::tempdir().unwrap();
    let sc = with_fmus("two-ibr-sei", dir.path());
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&sc).unwrap()).unwrap();
    v["ibrs"][1]["set"] = serde_json::json!({"emt_time_scale": 1});
    std::fs::write(&sc, v.to_string()).unwrap();
    let (code, _, err) = run("grid-sim", &["eig", s(&sc), "--at", "0.5"]);
    assert_eq!(code, 3, "{err}");
    assert!(
        err.contains("ibrs[1].fmu") && err.contains("x.P, x.Q are held"),
        "{err}"
    );
}

/// The three-phase port (`gain-cert export-fmu --port abc`: i_abc in, v_abc and ω out,
/// co-simulation only) in the EMT mode, which starts such a scenario flat
/// (`crate::emt::simulate`: every inverter at no load at t = −1 s, warmed up, checked
/// settled), against the parameter files' EMT run from the same flat start
/// (`simulation.start: "flat"`). `two-ibr-sei` cut at 1.0 s (a stage of 0.6 s after the
/// tie: long enough for its slowest mode, −1.9/s, to show its decay in the waveforms).
///
/// Measured (2-core Xeon, d-q currents): before the tie 7.4e-4 A (10 µs) and 1.5e-3 A (20
/// µs) apart (the FMU holds i_abc in the stationary frame over a step), through the tie
/// 0.080 A at 10 µs and 0.165 A at 20 µs, of a 21.6 A peak (the coupling's error, first
/// order in H: the d-q port's over the same window is within 3 % of it,
/// `operators_exports_are_co_simulated_from_the_flat_start`).
/// Asserted: the waveform verdicts are the eigenvalue verdicts of the equilibrium run
/// (stable, stable; and on `two-ibr`, stable, unstable), the errors within 2 % of those
/// figures, the ratio 1.7 to 2.3, and the d-q mode refuses the scenario (exit 2).
#[test]
fn three_phase_fmus_are_co_simulated_from_the_flat_start() {
    let dir = tempfile::tempdir().unwrap();
    let (abc, [e10, early10, e20, early20]) = flat_start_against_parameter_files(dir.path(), "abc");
    let verdicts = |r: &Run| r.stages.iter().map(|s| s.0).collect::<Vec<_>>();
    let (code, _, err) = run(
        "grid-sim",
        &["run", s(&abc), "--out", s(&dir.path().join("dq"))],
    );
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("three-phase port"), "{err}");
    assert!(!dir.path().join("dq").exists());
    // So do a sweep (its members are judged by d-q eigenvalues) and the gain probe (the
    // gain is the d-q port's); sensor noise, whose level is the d-q equilibrium's, is refused
    // with its field named.
    let (code, _, err) = run(
        "grid-sim",
        &[
            "sweep",
            s(&abc),
            "--members",
            "2",
            "--out",
            s(&dir.path().join("sw")),
        ],
    );
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("three-phase port") && !dir.path().join("sw").exists(),
        "{err}"
    );
    let fmu = dir.path().join("gfm-pogaku-abc.fmu");
    let (code, _, err) = run("grid-sim", &["probe-gain", s(&fmu)]);
    assert_eq!(code, 3, "{err}");
    assert!(
        err.contains("not a d-q port: it has the three-phase port"),
        "{err}"
    );
    let mut noisy: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&abc).unwrap()).unwrap();
    noisy["ibrs"][0]["sei"]["noise"] = serde_json::json!({"snr_db": 30, "seed": 1});
    let noisy_path = dir.path().join("noisy.json");
    std::fs::write(&noisy_path, noisy.to_string()).unwrap();
    let (code, _, err) = run(
        "grid-sim",
        &[
            "run",
            s(&noisy_path),
            "--mode",
            "emt",
            "--out",
            s(&dir.path().join("n")),
        ],
    );
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("ibrs[0].sei.noise"), "{err}");
    assert!(early10 < 1e-3 && early20 < 2e-3, "{early10} {early20}");
    // `two-ibr` (no SEIs: the tie makes it unstable, +0.82/s, into a limit cycle) cut at
    // 1.2 s: the waveforms say unstable as the eigenvalues do.
    let (params, abc) = cut_pair_as("two-ibr", 1.2, dir.path(), "abc", "flat");
    let (at_equilibrium, _) = cut_pair("two-ibr", 1.2, dir.path());
    let eigen = emt(&at_equilibrium, &dir.path().join("ue"), &[]);
    assert_eq!(verdicts(&eigen), vec![true, false]);
    let abc_run = emt(&abc, &dir.path().join("ua"), &[]);
    assert_eq!(verdicts(&abc_run), verdicts(&eigen));
    assert_eq!(
        verdicts(&emt(&params, &dir.path().join("up"), &[])),
        verdicts(&eigen)
    );
    // The figures docs/fmi.md quotes, to 2 %: the run is deterministic.
    assert!((e10 / 0.0798 - 1.0).abs() < 0.02, "{e10}");
    assert!((e20 / 0.1652 - 1.0).abs() < 0.02, "{e20}");
    assert!((1.7..2.3).contains(&(e20 / e10)), "{e20} / {e10}");
}
