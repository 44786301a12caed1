//! The droop-only model (case 6), grid-following inverters in a network, load steps and
//! IBR breakers: facts the model must reproduce, computed by `grid_sim`.

mod common;
use common::load;

use grid_sim::analysis::analyse;
use grid_sim::output::{header, signals, summary};
use grid_sim::sim::{simulate, SimOptions};
use std::path::PathBuf;

/// The value of column `col` at the last sample at or before t.
fn at(sys: &grid_sim::model::System, tr: &grid_sim::sim::Trace, t: f64, col: &str) -> f64 {
    let c = header(sys).iter().position(|h| h == col).unwrap();
    let i = tr.t.iter().rposition(|&s| s <= t + 1e-12).unwrap();
    signals(sys, tr.t[i], &tr.x[i])[c]
}

/// Case 6, the seed's Fig. `detailVSsimple`: with only the droop states modelled, the
/// networked two-IBR system is stable after 0.4 s; the detailed model of the same system is
/// not. Both share the same steady state (the droop law fixes the island frequency from the
/// power balance; the fast states only change the small losses in the LC filter), so the
/// networked frequency agrees to 1e-4 Hz. The simulated envelope of the simplified model
/// decays at its dominant eigenvalue's rate: the fit over 50 ms windows is within 5%.
#[test]
fn simplified_model_looks_stable_where_the_detailed_model_is_not() {
    let simple = load("two-ibr-simplified");
    let detailed = load("two-ibr");
    let a_s = analyse(&simple, 0.5).unwrap();
    let a_d = analyse(&detailed, 0.5).unwrap();
    assert!(
        a_s.stable && a_s.max_real_eig < -5.0,
        "{}",
        a_s.max_real_eig
    );
    assert!(
        !a_d.stable && a_d.max_real_eig > 0.5,
        "{}",
        a_d.max_real_eig
    );
    assert_eq!(simple.nstates(), 6, "delta, P, Q per inverter");
    let df = (a_s.islands[0].freq_hz - a_d.islands[0].freq_hz).abs();
    assert!(df < 1e-4, "steady states differ by {df} Hz");

    let tr = simulate(&simple, &SimOptions::default(), &mut grid_sim::sim::quiet).unwrap();
    assert!(tr.failure.is_none(), "{:?}", tr.failure);
    let s = summary(&simple, &tr).unwrap();
    assert!(s.stages.iter().all(|st| st.stable));
    let g = s.stages[1].envelopes[0].growth_rate.unwrap();
    assert!(
        (g - a_s.max_real_eig).abs() < 0.05 * a_s.max_real_eig.abs(),
        "envelope {g} vs eigenvalue {}",
        a_s.max_real_eig
    );
}

/// A GFL inverter beside a GFM: at steady state its PLL is locked (v_oq = 0), its PLL
/// integrator holds the island's frequency offset (η = ω_isl − ω₀), and it delivers its
/// set-point P* = 2500 W exactly (i_ld = ⅔P*/v_od, and with v_oq = 0 the capacitor carries
/// no d-axis current). After the load step at bus 2 the GFM alone takes the extra load:
/// the GFL still delivers P* and the GFM's P settles to the new equilibrium within 0.5%.
#[test]
fn grid_following_ibr_holds_its_set_point_through_a_load_step() {
    let sys = load("gfm-gfl");
    let names = sys.state_names();
    assert!(names.contains(&"GFL.eta".to_string()));
    for t in [0.0, 0.6] {
        let a = analyse(&sys, t).unwrap();
        assert!(a.stable, "t = {t}: {}", a.max_real_eig);
        assert!(a.state("GFL.v_oq").unwrap().abs() < 1e-6);
        let eta = a.state("GFL.eta").unwrap();
        assert!((eta - (a.islands[0].omega - sys.omega_0)).abs() < 1e-9);
    }
    let tr = simulate(&sys, &SimOptions::default(), &mut grid_sim::sim::quiet).unwrap();
    assert!(tr.failure.is_none(), "{:?}", tr.failure);
    let p_gfl0 = at(&sys, &tr, 0.0, "GFL.P");
    assert!((p_gfl0 - 2500.0).abs() < 1e-6 * 2500.0, "{p_gfl0}");
    let p_gfm0 = at(&sys, &tr, 0.0, "GFM.P");
    let a1 = analyse(&sys, 0.6).unwrap();
    let p_gfm1 = a1.state("GFM.P").unwrap();
    assert!(p_gfm1 > p_gfm0 + 3000.0, "{p_gfm0} -> {p_gfm1}");
    let p_end = at(&sys, &tr, sys.t_end, "GFM.P");
    assert!(
        (p_end - p_gfm1).abs() < 5e-3 * p_gfm1,
        "{p_end} vs {p_gfm1}"
    );
    let p_gfl_end = at(&sys, &tr, sys.t_end, "GFL.P");
    assert!((p_gfl_end - 2500.0).abs() < 0.01 * 2500.0, "{p_gfl_end}");
}

/// An IBR breaker: while IBR2 is disconnected it runs unloaded at ω₀ (P = 0) and IBR1 carries
/// both loads; the simulation reaches that stage's equilibrium (IBR2's P below 1 W, IBR1's
/// P within 0.5%). Reconnecting at a phase difference swings power violently, and the two
/// inverters resynchronise to the original operating point (stable eigenvalues, the run
/// completes, and the last samples are within 10% of the shared load).
#[test]
fn an_ibr_breaker_opens_and_recloses() {
    let sys = load("two-gfm-breaker");
    let a = analyse(&sys, 0.5).unwrap();
    assert!(a.stable);
    let eq = |n: &str| a.state(n).unwrap();
    assert!(eq("IBR2.P").abs() < 1e-6);
    assert!(a.state("IBR2.i_gD").is_none());
    let tr = simulate(&sys, &SimOptions::default(), &mut grid_sim::sim::quiet).unwrap();
    assert!(tr.failure.is_none(), "{:?}", tr.failure);
    let p2 = at(&sys, &tr, 0.7999, "IBR2.P");
    let w2 = at(&sys, &tr, 0.7999, "IBR2.omega");
    let p1 = at(&sys, &tr, 0.7999, "IBR1.P");
    assert!(p2.abs() < 1.0, "{p2}");
    assert!((w2 - sys.omega_0).abs() < 1e-3, "{w2}");
    assert!(
        (p1 - eq("IBR1.P")).abs() < 5e-3 * p1,
        "{p1} vs {}",
        eq("IBR1.P")
    );
    assert_eq!(at(&sys, &tr, 0.6, "IBR2.i_od"), 0.0);
    let s = summary(&sys, &tr).unwrap();
    assert_eq!(s.stages.len(), 3);
    assert!(s.stages.iter().all(|st| st.stable));
    let share = analyse(&sys, 0.0).unwrap();
    let p_share = share.state("IBR1.P").unwrap();
    for col in ["IBR1.P", "IBR2.P"] {
        let p = at(&sys, &tr, sys.t_end, col);
        assert!(
            (p - p_share).abs() < 0.1 * p_share,
            "{col} = {p} vs {p_share}"
        );
    }
}

/// `simulation.record` selects the written columns.
#[test]
fn record_selects_columns() {
    let mut sys = load("two-gfm-breaker");
    sys.t_end = 0.01;
    sys.events.clear();
    sys.record = Some(vec!["IBR1.*".into(), "line tie.i_D".into()]);
    let tr = simulate(&sys, &SimOptions::default(), &mut grid_sim::sim::quiet).unwrap();
    let text = grid_sim::output::csv(&sys, &tr).unwrap();
    let head = text.lines().next().unwrap();
    assert_eq!(
        head,
        "t,IBR1.i_od,IBR1.i_oq,IBR1.v_od,IBR1.v_oq,IBR1.P,IBR1.Q,IBR1.omega,line tie.i_D,IBR1.P_out"
    );
}

fn build(json: &str) -> grid_sim::model::System {
    let sc = grid_sim::scenario::parse(json).unwrap();
    let base = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../specs/scenarios");
    grid_sim::model::System::build(&sc, &base).unwrap()
}

/// An R + L load is a branch to the neutral with its own current: at steady state, in the
/// island's frame, its current is v_b/(r + jω_isl L) (to 1e-9), and the reactive power it
/// absorbs, 3/2·ω L|i|², is what the inverter delivers less the reactive power of its
/// coupling inductor, within 1% (the rest is r_N and the capacitor's share).
/// A reactive constant-power load draws P + jQ at its bus: the inverter's Q covers the
/// load's Q plus the coupling inductor's, within 1%.
#[test]
fn rl_and_reactive_constant_power_loads() {
    let rl = build(
        r#"{"buses": [{"name": "1", "load": {"r": 20.0, "l": 0.02}, "r_n": 1000.0}],
            "ibrs": [{"name": "G", "params": "../ibr/gfm-kiv78.json", "bus": "1"}],
            "simulation": {"t_end": 0.1}}"#,
    );
    let a = analyse(&rl, 0.0).unwrap();
    assert!(a.stable);
    let w = a.islands[0].omega;
    let (i_d, i_q) = (
        a.state("bus 1.load_i_D").unwrap(),
        a.state("bus 1.load_i_Q").unwrap(),
    );
    let x: Vec<f64> = {
        let eq = grid_sim::equilibrium::solve(&rl, &rl.topology_at(0.0), &[None]).unwrap();
        eq.x
    };
    let net = rl.network(&rl.topology_at(0.0), &x);
    let v = net.v_bus[0];
    // i = v / (r + jωL)
    let (zr, zi) = (20.0, w * 0.02);
    let d = zr * zr + zi * zi;
    let i_exp = [(v[0] * zr + v[1] * zi) / d, (v[1] * zr - v[0] * zi) / d];
    assert!((i_d - i_exp[0]).hypot(i_q - i_exp[1]) < 1e-9 * i_exp[0].hypot(i_exp[1]));
    let i2 = i_d * i_d + i_q * i_q;
    let q_load = 1.5 * w * 0.02 * i2;
    let ig = net.i_g[0];
    let q_lc = 1.5 * w * 0.00035 * (ig[0] * ig[0] + ig[1] * ig[1]);
    let q_gfm = a.state("G.Q").unwrap();
    assert!(
        (q_gfm - q_lc - q_load).abs() < 0.01 * q_load,
        "{q_gfm} vs {q_load} + {q_lc}"
    );

    let cpl = build(
        r#"{"buses": [{"name": "1", "load": {"p": 5000.0, "q": 2000.0}}],
            "ibrs": [{"name": "G", "params": "../ibr/gfm-kiv78.json", "bus": "1"}],
            "simulation": {"t_end": 0.1}}"#,
    );
    let a = analyse(&cpl, 0.0).unwrap();
    assert!(a.stable);
    let eq = grid_sim::equilibrium::solve(&cpl, &cpl.topology_at(0.0), &[None]).unwrap();
    let net = cpl.network(&cpl.topology_at(0.0), &eq.x);
    let ig = net.i_g[0];
    let w = a.islands[0].omega;
    let q_lc = 1.5 * w * 0.00035 * (ig[0] * ig[0] + ig[1] * ig[1]);
    let p_rc = 1.5 * 0.03 * (ig[0] * ig[0] + ig[1] * ig[1]);
    let (p, q) = (a.state("G.P").unwrap(), a.state("G.Q").unwrap());
    assert!((p - p_rc - 5000.0).abs() < 0.01 * 5000.0, "P {p}");
    assert!((q - q_lc - 2000.0).abs() < 0.01 * 2000.0, "Q {q}");
}
