//! The three-phase EMT mode against the d-q model, and its own numerical facts.

mod common;
use common::load;

use grid_sim::emt::{duty, inv_park, park, simulate, Converter, EmtOptions, EmtTrace};
use grid_sim::output::header;

fn emt(sys: &grid_sim::model::System, converter: Converter, step: Option<f64>) -> EmtTrace {
    let tr = simulate(
        sys,
        &EmtOptions {
            converter,
            step,
            ..Default::default()
        },
        &mut |_| {},
    )
    .unwrap();
    assert!(tr.failure.is_none(), "{:?}", tr.failure);
    tr
}

fn col(sys: &grid_sim::model::System, name: &str) -> usize {
    grid_sim::emt::EmtModel::new(sys)
        .unwrap()
        .columns()
        .iter()
        .position(|c| c == name)
        .unwrap()
}

/// The transforms and the PWM duty are exact: Park inverts inverse Park to rounding; over a
/// whole carrier period the duty is (m + 1)/2; over any window it is the measure of
/// {carrier < m}, checked against a fine numerical count (10⁶ points: ±2e-6).
#[test]
fn park_and_pwm_duty() {
    for theta in [0.0, 0.3, 2.0, -5.0, 1e3] {
        let dq = park(theta, &inv_park(theta, [3.0, -7.5]));
        assert!((dq[0] - 3.0).abs() < 1e-12 && (dq[1] + 7.5).abs() < 1e-12);
    }
    // phase a of inv_park at θ is the real part of (d + jq)e^{jθ}
    let a = inv_park(0.7, [2.0, 1.0]);
    assert!((a[0] - (2.0 * 0.7f64.cos() - 0.7f64.sin())).abs() < 1e-12);
    assert!((a[0] + a[1] + a[2]).abs() < 1e-12);
    let period = 1.0 / 8000.0;
    for m in [-1.0, -0.4, 0.0, 0.83, 1.0] {
        let d = duty(3.0 * period, 4.0 * period, m, period);
        assert!((d - (m + 1.0) / 2.0).abs() < 1e-9, "m = {m}: {d}");
        let (t0, t1) = (0.37 * period, 0.91 * period);
        let n = 1_000_000;
        let below = (0..n)
            .filter(|i| {
                let t = t0 + (t1 - t0) * (*i as f64 + 0.5) / n as f64;
                let phi = (t / period).fract();
                let c = if phi < 0.5 {
                    -1.0 + 4.0 * phi
                } else {
                    3.0 - 4.0 * phi
                };
                c < m
            })
            .count() as f64
            / n as f64;
        assert!((duty(t0, t1, m, period) - below).abs() < 2e-6, "m = {m}");
    }
}

/// Cross-validation on the two-IBR case: with the averaged converter the d-q currents
/// recovered from the EMT waveforms (Park at each inverter's angle) track the d-q model
/// (BDF, rtol 1e-6) within 1e-3 of the largest current over the whole run, through the
/// instability, and the envelope growth rates after 0.4 s agree within 1%. With switching,
/// the same verdict and growth rate within 3%, and the recovered currents within 1% of the
/// largest current (the difference is the carrier ripple at the sample instants). "The
/// largest current" is the largest |i_o| of that IBR over the run.
#[test]
fn emt_tracks_the_dq_model_on_two_ibr() {
    let sys = load("two-ibr");
    let dq =
        grid_sim::sim::simulate(&sys, &grid_sim::sim::SimOptions::default(), &mut |_| {}).unwrap();
    let dq_summary = grid_sim::output::summary(&sys, &dq).unwrap();
    let h = header(&sys);
    for (converter, tol_i, tol_g) in [
        (Converter::Average, 1e-3, 0.01),
        (Converter::Switching, 1e-2, 0.03),
    ] {
        let tr = emt(&sys, converter, None);
        assert_eq!(tr.t.len(), dq.t.len());
        for name in ["IBR1.i_od", "IBR1.i_oq", "IBR2.i_od", "IBR2.i_oq"] {
            let (c_dq, c_emt) = (h.iter().position(|x| x == name).unwrap(), col(&sys, name));
            let ibr = &name[..4];
            let (cd, cq) = (
                h.iter().position(|x| *x == format!("{ibr}.i_od")).unwrap(),
                h.iter().position(|x| *x == format!("{ibr}.i_oq")).unwrap(),
            );
            let mut worst = 0.0f64;
            let mut peak = 0.0f64;
            for (k, x) in dq.x.iter().enumerate() {
                let row = grid_sim::output::signals(&sys, dq.t[k], x);
                worst = worst.max((row[c_dq] - tr.rows[k][c_emt]).abs());
                peak = peak.max(row[cd].hypot(row[cq]));
            }
            assert!(
                worst < tol_i * peak,
                "{converter:?} {name}: {worst} vs peak {peak}"
            );
        }
        let mut tr = tr;
        let (s, _) = grid_sim::emt::summarise(&sys, &mut tr).unwrap();
        for k in 0..2 {
            let g_dq = dq_summary.stages[1].envelopes[k].growth_rate.unwrap();
            let g = s.stages[1].envelopes[k].growth_rate.unwrap();
            assert!(g > 0.3, "{converter:?}: IBR{} grows at {g}", k + 1);
            assert!(
                (g - g_dq).abs() < tol_g * g_dq,
                "{converter:?}: {g} vs d-q {g_dq}"
            );
        }
    }
}

/// The switching converter adds ripple at the carrier frequency: the phase-a current of the
/// switching run, sampled at every step over 20 ms, has its largest DFT amplitude
/// above 1 kHz (50 Hz bins up to 20 kHz, Hann window) in the carrier group f_s ± 100 Hz or
/// 2 f_s ± 100 Hz (for three-phase sine-triangle PWM the carrier itself is common-mode and
/// cancels; its sidebands f_s ± 2f₀ remain), small (below 5% of the 50 Hz amplitude); the
/// averaged run has none of it there (below 5% of the switching ripple).
#[test]
fn switching_ripple_is_at_the_carrier_frequency() {
    let mut sys = load("mg2-alone");
    sys.t_end = 0.1;
    sys.zoom = Some(vec![0.08]); // 20 ms at every step: 0.07 to 0.09 s
    let sw = emt(&sys, Converter::Switching, None);
    let av = emt(&sys, Converter::Average, None);
    let (zs, za) = (sw.zooms.last().unwrap(), av.zooms.last().unwrap());
    assert_eq!(zs.samples.len(), za.samples.len());
    let t: Vec<f64> = zs.samples.iter().map(|s| s.0).collect();
    // Hann-windowed DFT (amplitude-normalised), so the 50 Hz fundamental does not leak
    // into the kHz bins.
    let n = t.len();
    let hann: Vec<f64> = (0..n)
        .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / (n - 1) as f64).cos())
        .collect();
    let wsum: f64 = hann.iter().sum();
    let dft = |x: &[f64], f: f64| {
        let (mut re, mut im) = (0.0, 0.0);
        for ((ti, d), w) in t.iter().zip(x).zip(&hann) {
            let a = 2.0 * std::f64::consts::PI * f * ti;
            re += w * d * a.cos();
            im += w * d * a.sin();
        }
        2.0 * (re * re + im * im).sqrt() / wsum
    };
    let i_sw: Vec<f64> = zs.samples.iter().map(|s| s.1[0]).collect();
    let i_av: Vec<f64> = za.samples.iter().map(|s| s.1[0]).collect();
    let fundamental = dft(&i_sw, 50.0);
    let (mut f_best, mut a_best) = (0.0, 0.0);
    for i in 20..=400 {
        let f = 50.0 * i as f64;
        let a = dft(&i_sw, f);
        if a > a_best {
            (f_best, a_best) = (f, a);
        }
    }
    let fs = sw.f_s;
    assert!(
        (f_best - fs).abs() <= 100.0 || (f_best - 2.0 * fs).abs() <= 100.0,
        "ripple peak at {f_best} Hz ({a_best} A)"
    );
    assert!(a_best < 0.05 * fundamental, "{a_best} vs {fundamental}");
    assert!(
        dft(&i_av, f_best) < 0.05 * a_best,
        "{f_best} Hz: averaged {} vs switching {a_best}, fundamental {fundamental}",
        dft(&i_av, f_best)
    );
}

/// The result converges as the step halves. Averaged converter (RK4, smooth): the change
/// from h = 6.25 µs to h/2 is below 1e-6 of the current. Switching (the reference is held
/// over each step, first order): the change from h/2 to h/4 is less than 0.7 of the change
/// from h to h/2, and both are below 2% of the current. Measured on Microgrid 2, 50 ms.
#[test]
fn emt_converges_when_the_step_halves() {
    let mut sys = load("mg2-alone");
    sys.t_end = 0.05;
    let h = 1.0 / 8000.0 / 20.0;
    let c = col(&sys, "IBR2.i_a");
    let diff = |a: &EmtTrace, b: &EmtTrace| {
        a.rows
            .iter()
            .zip(&b.rows)
            .map(|(x, y)| (x[c] - y[c]).abs())
            .fold(0.0, f64::max)
    };
    let amp = |a: &EmtTrace| a.rows.iter().map(|x| x[c].abs()).fold(0.0, f64::max);
    let a1 = emt(&sys, Converter::Average, Some(h));
    let a2 = emt(&sys, Converter::Average, Some(h / 2.0));
    assert!(diff(&a1, &a2) < 1e-6 * amp(&a1), "{}", diff(&a1, &a2));
    let s1 = emt(&sys, Converter::Switching, Some(h));
    let s2 = emt(&sys, Converter::Switching, Some(h / 2.0));
    let s4 = emt(&sys, Converter::Switching, Some(h / 4.0));
    let (d12, d24) = (diff(&s1, &s2), diff(&s2, &s4));
    assert!(d24 < 0.7 * d12, "{d12} then {d24}");
    assert!(d12 < 0.02 * amp(&s1), "{d12}");
}

/// `grid-sim run --mode emt` writes the three-phase figures, the zoom windows and the CSV
/// with both the abc and the recovered d-q columns; the droop-only model is refused.
#[test]
fn cli_emt_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("emt");
    let o = common::cli(&[
        "run",
        common::scenario("two-ibr-sei").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--mode",
        "emt",
        "--converter",
        "average",
        "--output-step",
        "1e-3",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "summary.json",
        "IBR1_iabc.png",
        "IBR2_vabc.svg",
        "IBR1_p.png",
        "IBR1_iabc_zoom_400ms.png",
        "IBR1_iabc_zoom_2000ms.svg",
        "IBR1_i_odq.png",
        "IBR1_power.png",
        "all_iabc.png",
        "all_vabc.svg",
        "all_p.png",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let head = csv.lines().next().unwrap();
    assert!(
        head.starts_with("t,IBR1.i_a,IBR1.i_b,IBR1.i_c,IBR1.v_a"),
        "{head}"
    );
    assert!(head.contains("IBR1.i_od") && head.contains("IBR2.P_v"));
    assert_eq!(csv.lines().count(), 2002);
    let o = common::cli(&[
        "run",
        common::scenario("two-ibr-simplified").to_str().unwrap(),
        "--out",
        dir.path().join("x").to_str().unwrap(),
        "--mode",
        "emt",
    ]);
    assert_eq!(o.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&o.stderr).contains("droop-only model has no EMT form"));
}

/// The step is checked against RK4's stability bound over every stage's eigenvalues: the
/// ten-IBR system's fastest mode (|λ| + ω₀ ≈ 4.06·10⁵/s after the third tie closes) allows
/// 6.66 µs, so the default 6.25 µs stands and 10 µs is refused with the bound named.
#[test]
fn the_step_respects_rk4s_stability_bound() {
    let sys = load("ten-ibr-sei5");
    let b = grid_sim::emt::stability_bound(&sys).unwrap();
    assert!(b.step > 6.25e-6 && b.step < 7e-6, "{b:?}");
    assert_eq!(b.t, 1.5);
    let mut short = sys.clone();
    short.t_end = 0.01;
    let e = simulate(
        &short,
        &EmtOptions {
            step: Some(1e-5),
            ..Default::default()
        },
        &mut |_| {},
    )
    .unwrap_err();
    assert!(e.to_string().contains("stability bound"), "{e}");
}

/// The grid-following inverter in the EMT mode (averaged) tracks the d-q model through the
/// load step of `gfm-gfl`: recovered currents within 1e-4 of the largest current.
#[test]
fn emt_tracks_the_dq_model_with_a_gfl_inverter() {
    let sys = load("gfm-gfl");
    let dq =
        grid_sim::sim::simulate(&sys, &grid_sim::sim::SimOptions::default(), &mut |_| {}).unwrap();
    let tr = emt(&sys, Converter::Average, None);
    let h = header(&sys);
    for name in ["GFL.i_od", "GFL.i_oq", "GFM.i_od"] {
        let (c_dq, c_emt) = (h.iter().position(|x| x == name).unwrap(), col(&sys, name));
        let mut worst = 0.0f64;
        let mut peak = 0.0f64;
        for (k, x) in dq.x.iter().enumerate() {
            let a = grid_sim::output::signals(&sys, dq.t[k], x)[c_dq];
            worst = worst.max((a - tr.rows[k][c_emt]).abs());
            peak = peak.max(a.abs());
        }
        assert!(worst < 1e-4 * peak.max(1.0), "{name}: {worst} vs {peak}");
    }
}
