//! The intrusive method the seed compares with (Sec. 5.1, Fig. `iodq_compare_network`):
//! both GFMs' frequency droop replaced by an angle droop δ = −m_δ·P against a common angle
//! reference (`specs/scenarios/two-ibr-angle-droop.json`, m_δ = 1e-6 rad/W).

use grid_sim::output::summary;
use grid_sim::sim::{simulate, SimOptions};

fn run(name: &str) -> grid_sim::output::Summary {
    let sys = grid_sim::paper::load(name).unwrap();
    let tr = simulate(
        &sys,
        &SimOptions::for_system(&sys),
        &mut grid_sim::sim::quiet,
    )
    .unwrap();
    summary(&sys, &tr).unwrap()
}

/// `two-ibr-angle-droop` with both inverters' angle-droop gain set to `m_delta` (rad/W).
fn with_m_delta(m_delta: f64) -> grid_sim::model::System {
    let mut sc = grid_sim::scenario::parse(include_str!(
        "../../../specs/scenarios/two-ibr-angle-droop.json"
    ))
    .unwrap();
    for ibr in &mut sc.ibrs {
        ibr.overrides
            .insert("m_delta".into(), serde_json::json!(m_delta));
    }
    let base = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../specs/scenarios");
    grid_sim::model::System::build(&sc, &base).unwrap()
}

/// Stable at every stage by its eigenvalues (after the tie max Re λ = −11.70/s, an
/// independent Python model of the same equations gave −11.7), every envelope decays after
/// the tie, both islands and the networked system run at exactly ω₀ (the angle reference),
/// and both currents settle within ±2 % of their final value in less than the seed's 0.7 s.
#[test]
fn the_angle_droop_stabilises_the_tie() {
    let s = run("two-ibr-angle-droop");
    for st in &s.stages {
        assert!(
            st.stable && st.max_real_eig.is_some_and(|m| m < 0.0),
            "{st:?}"
        );
        for isl in &st.islands {
            assert!((isl.freq_hz - 50.0).abs() < 1e-9, "{isl:?}");
        }
    }
    let after = &s.stages[1];
    assert!(
        (after.max_real_eig.unwrap_or(f64::NAN) + 11.70).abs() < 0.01,
        "{:?}",
        after.max_real_eig
    );
    for e in &after.envelopes {
        assert!(e.growth_rate.unwrap() < -1.0, "{e:?}");
        let t = e.step.as_ref().unwrap().settling_final.pct2.unwrap();
        assert!(t < 0.7, "{}: {t} s", e.ibr);
    }
}

/// The seed's finding: the SEIs stabilise "with much less overshooting/undershooting". The
/// largest excursion of |i_o| past its final value after the tie, in amperes: SEIs below a
/// fifth of the angle droop's at both IBRs (measured 0.002 A and 0.12 A against 1.26 A and
/// 1.26 A).
#[test]
fn seis_overshoot_much_less_than_the_angle_droop() {
    let excursion = |s: &grid_sim::output::Summary| -> Vec<f64> {
        s.stages[1]
            .envelopes
            .iter()
            .map(|e| {
                let r = e.step.as_ref().unwrap();
                r.overshoot_percent / 100.0 * (r.final_value - r.initial).abs()
            })
            .collect()
    };
    let (sei, angle) = (
        excursion(&run("compare-intrusive")),
        excursion(&run("two-ibr-angle-droop")),
    );
    eprintln!("overshoot past the final value (A): SEIs {sei:?}, angle droop {angle:?}");
    for k in 0..2 {
        assert!(
            sei[k] < 0.2 * angle[k],
            "IBR{}: {} vs {}",
            k + 1,
            sei[k],
            angle[k]
        );
    }
}

/// Too large an angle droop destabilises the networked system: at m_δ = 3e-6 rad/W (the gain
/// that matches the seed's frequency droop, m_p/ω_c) the tie leaves an eigenvalue in the
/// right half-plane.
#[test]
fn too_large_an_angle_droop_is_unstable() {
    let sys = with_m_delta(3e-6);
    let a = grid_sim::analysis::analyse(&sys, 0.5).unwrap();
    assert!(!a.stable && a.max_real_eig > 0.0, "{}", a.max_real_eig);
}

/// An angle droop needs its gain, and a frequency droop takes none: both refused by name;
/// the certified port model is the same for both power controllers.
#[test]
fn angle_droop_parameters_are_checked() {
    let base = include_str!("../../../specs/ibr/gfm-pogaku.json");
    let mut v: serde_json::Value = serde_json::from_str(base).unwrap();
    v["power_control"] = serde_json::json!("angle");
    let e = sei_ibr::parse_ibr(&v.to_string()).unwrap_err().to_string();
    assert!(e.contains("m_delta"), "{e}");
    let mut v: serde_json::Value = serde_json::from_str(base).unwrap();
    v["m_delta"] = serde_json::json!(1e-6);
    let e = sei_ibr::parse_ibr(&v.to_string()).unwrap_err().to_string();
    assert!(e.contains("m_delta") && e.contains("angle"), "{e}");
    v["power_control"] = serde_json::json!("angle");
    let angle = sei_ibr::parse_ibr(&v.to_string()).unwrap();
    // The port model freezes δ, P and Q: the certified model (and so γ) is the frequency
    // droop's, entry by entry.
    let freq = sei_ibr::parse_ibr(base).unwrap();
    let (la, lf) = (
        sei_ibr::linear_model(&angle).unwrap(),
        sei_ibr::linear_model(&freq).unwrap(),
    );
    assert_eq!(format!("{la:?}"), format!("{lf:?}"));
}

/// Our reconstruction of the distributed condition (`docs/angle-droop.md`) on the two-IBR
/// system after the tie: the network weight a_12 = 3/2·V_1·V_2·B_12 with B_12 the mutual
/// susceptance of the network Kron-reduced to the terminals, here recomputed by hand for the
/// chain terminal 1 – z_c – bus 1 (25 Ω) – tie – bus 2 (20 Ω) – z_c – terminal 2:
/// Y_red,12 = −y_1·y_2·y_L/det with det = (y_1 + y_L + g_1)(y_2 + y_L + g_2) − y_L². The
/// tuned m_δ = 1e-6 rad/W holds with margin 1 − m_δ/m_δ,max ≈ 0.5 (it is half the bound);
/// m_δ = 3e-6 fails, and is unstable (`too_large_an_angle_droop_is_unstable`).
#[test]
fn the_condition_holds_for_the_tuned_gain_and_fails_for_a_destabilising_one() {
    use faer::c64;
    let sys = grid_sim::paper::load("two-ibr-angle-droop").unwrap();
    let checks = grid_sim::intrusive::angle_droop_condition(&sys, 0.5).unwrap();
    assert_eq!(checks.len(), 2);
    // The hand reduction.
    let w0 = sys.omega_0;
    let z = |r: f64, l: f64| c64::new(1.0, 0.0) / c64::new(r, w0 * l);
    let (r1, l1) = sys.ibrs[0].model.coupling();
    let (r2, l2) = sys.ibrs[1].model.coupling();
    let (y1, y2) = (z(r1, l1), z(r2, l2));
    let yl = z(sys.lines[0].r, sys.lines[0].l);
    let (g1, g2) = (c64::new(1.0 / 25.0, 0.0), c64::new(1.0 / 20.0, 0.0));
    let det = (y1 + yl + g1) * (y2 + yl + g2) - yl * yl;
    let b12 = (-(y1 * y2 * yl) / det).im;
    for c in &checks {
        // V_1·V_2 from the reported coupling, against V₀²: the terminal voltages sit within
        // 2 % of the set point.
        let v1v2 = c.coupling / (1.5 * b12);
        let v0 = sys.ibrs[0].model.v0();
        assert!(
            (v1v2 / (v0 * v0) - 1.0).abs() < 0.02,
            "{}: V1·V2 = {v1v2}",
            c.ibr
        );
        assert!(c.holds && (c.margin - 0.5).abs() < 0.01, "{c:?}");
        let max = c.m_delta_max.unwrap();
        assert!((max - 0.5 / c.coupling).abs() < 1e-18, "{c:?}");
    }
    // m_δ = 3e-6: the condition fails at both inverters.
    let sys = with_m_delta(3e-6);
    let checks = grid_sim::intrusive::angle_droop_condition(&sys, 0.5).unwrap();
    assert!(
        checks.iter().all(|c| !c.holds && c.margin < -0.4),
        "{checks:?}"
    );
    // Before the tie each inverter is alone: nothing to couple, the condition holds.
    let alone = grid_sim::intrusive::angle_droop_condition(&sys, 0.1).unwrap();
    assert!(alone.iter().all(|c| c.holds && c.m_delta_max.is_none()));
}

/// The angle droop in the three-phase EMT mode (averaged converter, the same controller
/// code): the currents recovered from the waveforms track the d-q run within 1e-3 of the
/// largest current through the tie.
#[test]
fn the_angle_droop_runs_in_the_emt_mode() {
    let sys = grid_sim::paper::load("two-ibr-angle-droop").unwrap();
    let dq = simulate(
        &sys,
        &SimOptions::for_system(&sys),
        &mut grid_sim::sim::quiet,
    )
    .unwrap();
    let opts = grid_sim::emt::EmtOptions {
        converter: grid_sim::emt::Converter::Average,
        ..Default::default()
    };
    let tr = grid_sim::emt::simulate(&sys, &opts, &mut grid_sim::sim::quiet).unwrap();
    assert!(tr.failure.is_none(), "{:?}", tr.failure);
    let cols = grid_sim::emt::EmtModel::new(&sys).unwrap().columns();
    let head = grid_sim::output::header(&sys);
    for name in ["IBR1.i_od", "IBR1.i_oq", "IBR2.i_od", "IBR2.i_oq"] {
        let (a, b) = (
            head.iter().position(|c| c == name).unwrap(),
            cols.iter().position(|c| c == name).unwrap(),
        );
        let (mut worst, mut peak) = (0.0f64, 0.0f64);
        for (k, x) in dq.x.iter().enumerate() {
            let row = grid_sim::output::signals(&sys, dq.t[k], x);
            worst = worst.max((row[a] - tr.rows[k][b]).abs());
            peak = peak.max(row[a].abs());
        }
        assert!(worst < 1e-3 * peak, "{name}: {worst} A of {peak} A");
    }
}
