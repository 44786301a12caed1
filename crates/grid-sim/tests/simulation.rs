//! Time-domain facts of the seed's two-IBR cases, from `grid_sim::sim` (BDF, AD Jacobians).

mod common;
use common::load;

use grid_sim::layout::branch;
use grid_sim::output::{csv, summary};
use grid_sim::sim::{simulate, SimOptions};

fn run(name: &str) -> (grid_sim::model::System, grid_sim::sim::Trace) {
    let sys = load(name);
    let tr = simulate(&sys, &SimOptions::default(), &mut grid_sim::sim::quiet).unwrap();
    assert!(tr.failure.is_none(), "{:?}", tr.failure);
    (sys, tr)
}

#[test]
fn starts_at_equilibrium_and_grows_after_networking() {
    let (sys, tr) = run("two-ibr");
    let s = summary(&sys, &tr).unwrap();
    assert_eq!(s.stages.len(), 2);
    // Before 0.4 s: no transient at all (the run starts at the equilibrium).
    assert!(s.stages[0].stable);
    assert!(
        s.stages[0]
            .envelopes
            .iter()
            .all(|e| e.growth_rate.is_none()),
        "{:?}",
        s.stages[0].envelopes
    );
    // IBR 1's coupling-inductor current, by name.
    let g = sys.ig_index(0).unwrap();
    let (d, q) = (
        g + grid_sim::layout::branch::D,
        g + grid_sim::layout::branch::Q,
    );
    let i0 = tr.x[0][d];
    for (t, x) in tr.t.iter().zip(&tr.x) {
        if *t < 0.4 {
            assert!(
                (x[d].hypot(x[q]) - i0.hypot(tr.x[0][q])).abs() < 1e-6 * i0.abs(),
                "drift at t = {t}"
            );
        }
    }
    // After: unstable eigenvalue and a growing oscillation at both IBRs.
    assert!(!s.stages[1].stable);
    for e in &s.stages[1].envelopes {
        assert!(e.growth_rate.unwrap() > 0.1, "{e:?}");
        assert!(e.last_window_p2p > e.first_window_p2p);
        assert!(
            e.step.as_ref().and_then(|r| r.settling_step.pct2).is_none(),
            "an unstable stage does not settle: {e:?}"
        );
    }
}

/// With SEIs the oscillation decays, and at the rate of the slowest eigenvalue: the envelope
/// fitted to the time series agrees with max Re λ of the small-signal analysis within 25%
/// (the fit spans 1.6 s of a decay that is only asymptotically single-mode).
#[test]
fn seis_make_the_oscillation_decay_at_the_predicted_rate() {
    for name in ["two-ibr-sei", "two-ibr-sei2"] {
        let (sys, tr) = run(name);
        let s = summary(&sys, &tr).unwrap();
        let st = &s.stages[1];
        assert!(st.stable);
        for e in &st.envelopes {
            let g = e.growth_rate.unwrap();
            assert!(g < 0.0, "{name}: {e:?}");
            let ts = e
                .step
                .as_ref()
                .and_then(|r| r.settling_step.pct2)
                .expect("settles");
            assert!(
                ts > 0.0 && ts < st.t_end - st.t_start - 0.05,
                "{name}: settling {ts}"
            );
            let m = st.max_real_eig.expect("a verdict from the eigenvalues");
            assert!(
                (g - m).abs() <= 0.25 * m.abs(),
                "{name}: envelope {g} vs eigenvalue {m}"
            );
        }
    }
}

/// Every file a run writes (CSV, summary, SVG and PNG figures) is the same, byte for
/// byte, run after run.
#[test]
fn same_scenario_same_bytes() {
    let mut sys = load("two-ibr-sei");
    sys.t_end = 0.6;
    let dir = tempfile::tempdir().unwrap();
    let opts = SimOptions::default();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    grid_sim::run::run_to_dir(&sys, &opts, &a, &mut grid_sim::sim::quiet).unwrap();
    grid_sim::run::run_to_dir(&sys, &opts, &b, &mut grid_sim::sim::quiet).unwrap();
    let mut names: Vec<_> = std::fs::read_dir(&a)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    names.sort();
    assert!(names.len() >= 6, "{names:?}");
    for n in names {
        assert_eq!(
            std::fs::read(a.join(&n)).unwrap(),
            std::fs::read(b.join(&n)).unwrap(),
            "{n:?} differs"
        );
    }
}

/// The seed's energy table (two IBRs with SEIs): steady-state rows 1.5–2 s, E_n within 15%
/// and |E_In/E_n| within one percentage point (the tolerance); the transient rows
/// 0.4–1.5 s are checked with the same tolerances.
#[test]
fn sei_energy_matches_the_seed_table() {
    let (sys, tr) = run("two-ibr-sei");
    let s = summary(&sys, &tr).unwrap();
    // (ibr, t_start, E_n, E_cn, E_vn, ratio %) from the seed's Table "Energy Analysis"
    let seed = [
        ("IBR1", 0.4, 7140.0, 0.7, 170.0, 2.4),
        ("IBR2", 0.4, 7391.0, -1.4, 16.0, 0.2),
        ("IBR1", 1.5, 3304.0, 0.4, 91.0, 2.8),
        ("IBR2", 1.5, 3320.0, -0.7, 12.0, 0.3),
    ];
    for (ibr, t0, e_n, e_cn, _e_vn, ratio) in seed {
        let e = s
            .energy
            .iter()
            .find(|e| e.ibr == ibr && e.t_start == t0)
            .unwrap();
        assert!(
            (e.e_n - e_n).abs() <= 0.15 * e_n,
            "{ibr} from {t0}: E_n {} vs {e_n}",
            e.e_n
        );
        assert!(
            (e.ratio_percent.unwrap() - ratio).abs() <= 1.0,
            "{ibr} from {t0}: ratio {:?} vs {ratio}",
            e.ratio_percent
        );
        assert_eq!(
            e.e_cn.signum(),
            f64::signum(e_cn),
            "{ibr} from {t0}: E_cn sign"
        );
    }
}

#[test]
fn cli_run_writes_csv_and_summary() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let sc = common::scenario("two-ibr-sei2");
    let o = common::cli(&[
        "run",
        sc.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--output-step",
        "1e-3",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2001);
    assert!(csv
        .lines()
        .next()
        .unwrap()
        .starts_with("t,IBR1.i_od,IBR1.i_oq"));
    assert!(csv
        .lines()
        .next()
        .unwrap()
        .ends_with("IBR2.P_out,IBR2.P_v,IBR2.P_c"));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["stages"].as_array().unwrap().len(), 2);
    assert_eq!(s["stages"][1]["stable"], true);
    // a bad value on the command line is refused without writing
    let o = common::cli(&[
        "run",
        sc.to_str().unwrap(),
        "--out",
        dir.path().join("x").to_str().unwrap(),
        "--output-step=-1",
    ]);
    assert!(!o.status.success());
    assert!(!dir.path().join("x").join("summary.json").exists());
}

#[test]
fn reproduce_runs_the_embedded_cases_and_draws_figures() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rep");
    let reproduce = |name: &str, out: &std::path::Path| {
        let o = common::cli(&[
            "reproduce",
            name,
            "--out",
            out.to_str().unwrap(),
            "--output-step",
            "1e-3",
        ]);
        assert!(
            o.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    reproduce("two-ibr-sei", &out);
    for f in [
        "timeseries.csv",
        "summary.json",
        "IBR1_i_odq.svg",
        "IBR2_i_odq.svg",
        "IBR1_power.svg",
        "IBR2_power.svg",
        "IBR1_i_odq.png",
        "IBR1_power.png",
    ] {
        let p = out.join(f);
        assert!(p.exists(), "{f} missing");
        if f.ends_with(".svg") {
            assert!(std::fs::read_to_string(&p).unwrap().starts_with("<svg"));
        }
        if f.ends_with(".png") {
            let b = std::fs::read(&p).unwrap();
            assert!(b.starts_with(b"\x89PNG\r\n\x1a\n"), "{f} is not a PNG");
            // 1200 x 480 px (IHDR width and height, big-endian)
            assert_eq!(&b[16..24], &[0, 0, 4, 176, 0, 0, 1, 224]);
        }
    }
    // Case 6 draws the seed's detailed-vs-simplified figure.
    let simp = dir.path().join("simp");
    reproduce("two-ibr-simplified", &simp);
    for f in [
        "IBR1_P_detailed_vs_simplified.svg",
        "IBR1_P_detailed_vs_simplified.png",
    ] {
        assert!(simp.join(f).exists(), "{f} missing");
    }
    // The seed's comparison with the intrusive method: i_odq of both IBRs, SEIs against the
    // angle droop.
    let cmp = dir.path().join("cmp");
    reproduce("compare-intrusive", &cmp);
    for f in [
        "IBR1_i_od_compare_intrusive.png",
        "IBR1_i_oq_compare_intrusive.png",
        "IBR2_i_od_compare_intrusive.png",
        "IBR2_i_oq_compare_intrusive.svg",
    ] {
        assert!(cmp.join(f).exists(), "{f} missing");
    }
    let svg = std::fs::read_to_string(cmp.join("IBR2_i_od_compare_intrusive.svg")).unwrap();
    assert!(svg.contains("SEIs") && svg.contains("angle droop (intrusive)"));
    assert!(
        svg.contains("settles (±2 % of final) 0.15 s after the tie"),
        "the legend gives the settling time"
    );
    // every embedded case is its committed scenario file (`compare-intrusive` is
    // `two-ibr-sei`'s, drawn against another case)
    for name in grid_sim::paper::names() {
        let embedded = grid_sim::paper::load(name).unwrap();
        let committed = load(if name == "compare-intrusive" {
            "two-ibr-sei"
        } else {
            name
        });
        assert_eq!(embedded.nstates(), committed.nstates(), "{name}");
        assert_eq!(embedded.events.len(), committed.events.len(), "{name}");
        let sei =
            |s: &grid_sim::model::System| s.ibrs.iter().map(|i| i.sei.clone()).collect::<Vec<_>>();
        assert_eq!(sei(&embedded), sei(&committed), "{name}");
    }
    let o = common::cli(&["reproduce", "nope", "--out", out.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown case \"nope\""));
}

/// The seed's constant-power-load study: networking is unstable without SEIs and stable with
/// them, in the eigenvalues and in the time series; at equilibrium each load draws its P.
#[test]
fn constant_power_loads() {
    for (name, stable_after) in [("two-ibr-cpl", false), ("two-ibr-cpl-sei", true)] {
        let (sys, tr) = run(name);
        let s = summary(&sys, &tr).unwrap();
        assert!(s.stages[0].stable, "{name} before");
        assert_eq!(s.stages[1].stable, stable_after, "{name} after");
        for e in &s.stages[1].envelopes {
            assert_eq!(e.growth_rate.unwrap() < 0.0, stable_after, "{name}: {e:?}");
        }
    }
    let sys = load("two-ibr-cpl");
    let a = grid_sim::analysis::analyse(&sys, 0.0).unwrap();
    let get = |n: &str| a.state(n).unwrap();
    for (bus, ibr, p) in [("1", "IBR1", 5784.0), ("2", "IBR2", 7226.0)] {
        // islanded: the IBR's current is the load's; P_load = 3/2 |i|² / G with G = P/(3/2 V_f)
        let vf = get(&format!("bus {bus}.V_f"));
        let g = p / (1.5 * vf);
        let i2 = get(&format!("{ibr}.i_gD")).powi(2) + get(&format!("{ibr}.i_gQ")).powi(2);
        let p_load = 1.5 * i2 / g;
        assert!((p_load - p).abs() < 1e-6 * p, "bus {bus}: {p_load} W");
    }
}

/// Sensor noise at 50 and 30 dB SNR (the seed's noise study): the SEIs still hold the
/// networked system — the current stays within 2% of the noise-free run on average over the
/// last 0.2 s, and its ripple is bounded (peak-to-peak < 20% of the current). Seeded noise is
/// reproducible; another seed gives another run.
#[test]
fn seis_are_robust_to_sensor_noise() {
    let mut clean = load("two-ibr-sei");
    clean.t_end = 0.8;
    let c = simulate(&clean, &SimOptions::default(), &mut grid_sim::sim::quiet).unwrap();
    let mean_tail = |sys: &grid_sim::model::System, tr: &grid_sim::sim::Trace, k: usize| {
        let o = sys.ig_index(k).unwrap();
        let v: Vec<f64> =
            tr.t.iter()
                .zip(&tr.x)
                .filter(|(t, _)| **t >= sys.t_end - 0.2)
                .map(|(_, x)| x[o + branch::D].hypot(x[o + branch::Q]))
                .collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let p2p = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - v.iter().cloned().fold(f64::INFINITY, f64::min);
        (mean, p2p)
    };
    for name in ["two-ibr-noise-50db", "two-ibr-noise-30db"] {
        let mut sys = load(name);
        sys.t_end = 0.8;
        let tr = simulate(&sys, &SimOptions::default(), &mut grid_sim::sim::quiet).unwrap();
        assert!(tr.failure.is_none(), "{name}: {:?}", tr.failure);
        for k in 0..2 {
            let (m0, _) = mean_tail(&clean, &c, k);
            let (m, p2p) = mean_tail(&sys, &tr, k);
            assert!(
                (m - m0).abs() < 0.02 * m0,
                "{name} IBR{}: mean {m} vs {m0}",
                k + 1
            );
            assert!(p2p < 0.2 * m0, "{name} IBR{}: ripple {p2p}", k + 1);
        }
        if name.ends_with("50db") {
            let again = simulate(&sys, &SimOptions::default(), &mut grid_sim::sim::quiet).unwrap();
            assert_eq!(csv(&sys, &tr).unwrap(), csv(&sys, &again).unwrap());
            let mut other = sys.clone();
            if let Some(z) = other.ibrs[0].sei.as_mut() {
                if let Some(n) = z.noise.as_mut() {
                    n.seed += 1;
                }
            }
            let diff = simulate(&other, &SimOptions::default(), &mut grid_sim::sim::quiet).unwrap();
            assert_ne!(csv(&sys, &tr).unwrap(), csv(&other, &diff).unwrap());
        }
    }
}
