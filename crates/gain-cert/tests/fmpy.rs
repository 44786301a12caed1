//! An exported inverter FMU in FMPy, an independent FMI importer (`scripts/fmpy_check.py`):
//! `fmpy.validation.validate_fmu` reports no problem, and FMPy's simulations of a load step
//! agree with the simulator's own inverter block (`grid_sim::dynamics::detailed`, integrated
//! here in the inverter's frame by RK4 at the FMU's internal step, 5 µs).
//!
//! * Co-simulation: the FMU integrates itself with the same RK4 and step, so the two agree
//!   to rounding: 1e-11 of V₀ (measured 7e-11 V, 2e-13 of V₀).
//! * Model exchange: FMPy integrates with CVode (relative tolerance 1e-8): the difference is
//!   CVode's and RK4's truncation errors; 1e-7 of V₀ (measured 1.5e-6 V, 5e-9 of V₀).
//!
//! * The three-phase export (`--port abc`): validated, and its no-load co-simulation the
//!   balanced set of the inverter's steady state to rounding.
//!
//! Needs python3 with fmpy (`.ci/run` installs it).

use grid_sim::dual::{Dual, Scalar};
use grid_sim::dynamics::{detailed, n_control, terminal};
use grid_sim::layout::filter;
use grid_sim::model::{IbrModel, DEFAULT_V_DC};
use std::path::Path;
use std::process::Command;

/// ẋ of the block in the inverter's own frame (δ ≡ 0, frame frequency 0: d[0] is ω_n).
fn rhs<S: Scalar>(m: &IbrModel, x: &[S], i_in: [S; 2]) -> (Vec<S>, S) {
    let nc = n_control(m);
    let vo = [x[nc + filter::V_OD], x[nc + filter::V_OQ]];
    let i_out = [-i_in[0], -i_in[1]];
    let t = terminal(None, vo, i_out);
    let mut d = vec![S::c(0.0); x.len()];
    detailed(m, DEFAULT_V_DC, x, &t, S::c(0.0), &mut d);
    let w = d[0];
    d[0] = S::c(0.0);
    (d, w)
}

struct Sampled {
    time: Vec<f64>,
    v_od: Vec<f64>,
    omega: Vec<f64>,
}

/// The block from its no-load steady state; at `step_at` the input i_od steps to `i_od`.
fn reference(m: &IbrModel, step_at: f64, i_od: f64, stop: f64, interval: f64) -> Sampled {
    let nc = n_control(m);
    let mut x = vec![0.0; nc + filter::LEN];
    x[nc + filter::V_OD] = m.v0();
    let f = |z: &[Dual]| {
        let mut xs = vec![Dual::c(0.0)];
        xs.extend_from_slice(z);
        rhs(m, &xs, [Dual::c(0.0), Dual::c(0.0)]).0[1..].to_vec()
    };
    let sol =
        grid_sim::dual::newton(x[1..].to_vec(), &f, 50, "steady state").expect("steady state");
    x[1..].copy_from_slice(&sol.u);
    let h = 5e-6;
    let per = (interval / h).round() as usize;
    let n = (stop / interval).round() as usize;
    let mut out = Sampled {
        time: vec![0.0],
        v_od: vec![x[nc + filter::V_OD]],
        omega: vec![rhs(m, &x, [0.0, 0.0]).1],
    };
    let mut k = 0usize;
    for s in 1..=n {
        for _ in 0..per {
            let t = k as f64 * h;
            let u = if t >= step_at - 1e-12 {
                [i_od, 0.0]
            } else {
                [0.0, 0.0]
            };
            let g = |x: &[f64]| rhs(m, x, u).0;
            let add = |a: &[f64], b: &[f64], c: f64| -> Vec<f64> {
                a.iter().zip(b).map(|(p, q)| p + c * q).collect()
            };
            let k1 = g(&x);
            let k2 = g(&add(&x, &k1, h / 2.0));
            let k3 = g(&add(&x, &k2, h / 2.0));
            let k4 = g(&add(&x, &k3, h));
            for i in 0..x.len() {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            k += 1;
        }
        let t = s as f64 * interval;
        let u = if t >= step_at - 1e-12 {
            [i_od, 0.0]
        } else {
            [0.0, 0.0]
        };
        out.time.push(t);
        out.v_od.push(x[nc + filter::V_OD]);
        out.omega.push(rhs(m, &x, u).1);
    }
    out
}

/// `gain-cert export-fmu --port PORT EXPORT…` of the Pogaku GFM, checked by
/// `scripts/fmpy_check.py FMU OUT.json ARGS…`: FMPy's report (its validation asserted
/// clean) and the inverter's model.
fn exported_in_fmpy(port: &str, export: &[&str], args: &[&str]) -> (serde_json::Value, IbrModel) {
    let dir = tempfile::tempdir().expect("tempdir");
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../specs/ibr/gfm-pogaku.json");
    let fmu = dir.path().join("gfm.fmu");
    let st = Command::new(env!("CARGO_BIN_EXE_gain-cert"))
        .args(["export-fmu", "--port", port])
        .args(export)
        .arg("--ibr")
        .arg(&spec)
        .arg("--out")
        .arg(&fmu)
        .status()
        .expect("gain-cert");
    assert!(st.success());
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/fmpy_check.py");
    let json = dir.path().join("fmpy.json");
    let o = Command::new("python3")
        .arg(&script)
        .arg(&fmu)
        .arg(&json)
        .args(args)
        .output()
        .expect("python3 (with fmpy: pip install fmpy)");
    assert!(
        o.status.success(),
        "fmpy_check.py failed (is fmpy installed? `pip install fmpy`): {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("json");
    assert_eq!(
        r["problems"],
        serde_json::json!([]),
        "FMPy's validation: {}",
        r["problems"]
    );
    let params =
        sei_ibr::parse_ibr(&std::fs::read_to_string(&spec).expect("spec")).expect("params");
    let model = match params {
        sei_ibr::IbrParams::Gfm(g) => IbrModel::Gfm(g),
        sei_ibr::IbrParams::Gfl(g) => IbrModel::Gfl(g),
    };
    (r, model)
}

#[test]
fn fmpy_validates_the_exported_fmu_and_its_simulations_agree_with_the_simulators_model() {
    let (r, model) = exported_in_fmpy("dq", &["--for", "certification"], &["--hidden"]);
    // The certification export answers what the operator's refuses (the probe can fail).
    for call in ["model_exchange", "get_state_100", "directional_derivative"] {
        assert_eq!(r["hidden"][call], false, "{call}: {}", r["hidden"]);
    }
    agrees_with_the_block(
        &r,
        &model,
        &[("CoSimulation", 1e-11), ("ModelExchange", 1e-7)],
    );
}

/// The operator's export: FMPy validates it (co-simulation only: it declares no model
/// exchange), and its co-simulation is the block's as the certification export's is.
/// Through FMPy's low-level API, the library refuses what its description does not offer:
/// instantiation for model exchange, the certification export's state and derivative
/// value references, directional derivatives, FMU states.
#[test]
fn fmpy_validates_the_operators_export_and_its_co_simulation_agrees() {
    let (r, model) = exported_in_fmpy("dq", &[], &["--kinds", "CoSimulation", "--hidden"]);
    assert!(r.get("ModelExchange").is_none());
    for call in [
        "model_exchange",
        "get_state_100",
        "get_derivative_200",
        "directional_derivative",
        "get_fmu_state",
    ] {
        assert_eq!(
            r["hidden"][call], true,
            "{call} was not refused: {}",
            r["hidden"]
        );
    }
    agrees_with_the_block(&r, &model, &[("CoSimulation", 1e-11)]);
}

/// FMPy's simulations in `r` (a 10 A load step at 10 ms) against the block's, each kind to
/// its tolerance relative to V₀ and ω₀.
fn agrees_with_the_block(r: &serde_json::Value, model: &IbrModel, kinds: &[(&str, f64)]) {
    let reference = reference(model, 0.01, -10.0, 0.2, 1e-3);
    let v0 = model.v0();
    for &(kind, tol) in kinds {
        let col = |n: &str| -> Vec<f64> {
            r[kind][n]
                .as_array()
                .expect("column")
                .iter()
                .filter_map(|v| v.as_f64())
                .collect()
        };
        let (t, v, w) = (col("time"), col("v_od"), col("omega"));
        let mut worst_v: f64 = 0.0;
        let mut worst_w: f64 = 0.0;
        for (k, tr) in reference.time.iter().enumerate() {
            // The last FMPy row at this time (model exchange prints an event twice).
            let j = t
                .iter()
                .rposition(|s| (s - tr).abs() < 1e-9)
                .unwrap_or_else(|| panic!("{kind}: no sample at {tr}"));
            worst_v = worst_v.max((v[j] - reference.v_od[k]).abs());
            worst_w = worst_w.max((w[j] - reference.omega[k]).abs());
        }
        let swing = reference
            .v_od
            .iter()
            .fold(0.0f64, |m, x| m.max((x - v0).abs()));
        eprintln!("FMPy {} {kind}: largest |Δv_od| {worst_v:.2e} V, |Δω| {worst_w:.2e} rad/s (v_od swings {swing:.2} V)", r["fmpy"]);
        assert!(swing > 1.0, "the load step must move the voltage");
        assert!(worst_v <= tol * v0, "{kind}: {worst_v}");
        assert!(worst_w <= tol * model.omega_0(), "{kind}: {worst_w}");
    }
}

/// The three-phase export (`--port abc`) in FMPy: `validate_fmu` reports no problem, and its
/// co-simulation at no load is the balanced set v_abc = Park⁻¹(ω₀t, v_odq) of the
/// inverter's no-load steady state (`grid_sim::dynamics::block_steady_state`) with ω = ω₀:
/// the angle integrated by the FMU's RK4 at a constant ω is exact, so the two agree to
/// rounding (1e-9 of V₀ over 0.1 s).
#[test]
fn fmpy_validates_the_three_phase_export_and_sees_its_no_load_sinusoid() {
    let (r, model) = exported_in_fmpy("abc", &[], &["--abc", "--stop", "0.1"]);
    let x = grid_sim::dynamics::block_steady_state(&model, DEFAULT_V_DC, [0.0; 2]).expect("x");
    let nc = n_control(&model);
    let vo = [x[nc + filter::V_OD], x[nc + filter::V_OQ]];
    let col = |n: &str| -> Vec<f64> {
        r["CoSimulation"][n]
            .as_array()
            .expect("column")
            .iter()
            .filter_map(|v| v.as_f64())
            .collect()
    };
    let t = col("time");
    let v = [col("v_a"), col("v_b"), col("v_c")];
    let w = col("omega");
    let w0 = model.omega_0();
    let mut worst: f64 = 0.0;
    for (k, tk) in t.iter().enumerate() {
        let want = grid_sim::emt::inv_park(w0 * tk, vo);
        for p in 0..3 {
            worst = worst.max((v[p][k] - want[p]).abs());
        }
        assert!((w[k] - w0).abs() <= 1e-9 * w0, "{}", w[k]);
    }
    eprintln!(
        "FMPy three-phase export: largest |Δv_abc| {worst:.2e} V over {} samples",
        t.len()
    );
    assert!(t.len() > 50);
    assert!(worst <= 1e-9 * model.v0(), "{worst}");
}
