//! The three-phase EMT mode against the d-q model, and its own numerical facts.

mod common;
use common::load;

use grid_sim::emt::{inv_park, park, simulate, Carrier, Converter, EmtOptions, EmtTrace};
use grid_sim::output::header;

fn emt(sys: &grid_sim::model::System, converter: Converter, step: Option<f64>) -> EmtTrace {
    let tr = simulate(
        sys,
        &EmtOptions {
            converter,
            step,
            ..Default::default()
        },
        &mut grid_sim::sim::quiet,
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

/// The transforms are exact: Park inverts inverse Park to rounding. The carrier is the
/// triangle −1 at t = 0, +1 at T_s/2, continuous at its vertices, slope ±4/T_s.
#[test]
fn park_and_the_carrier() {
    for theta in [0.0, 0.3, 2.0, -5.0, 1e3] {
        let dq = park(theta, &inv_park(theta, [3.0, -7.5]));
        assert!((dq[0] - 3.0).abs() < 1e-12 && (dq[1] + 7.5).abs() < 1e-12);
    }
    // phase a of inv_park at θ is the real part of (d + jq)e^{jθ}
    let a = inv_park(0.7, [2.0, 1.0]);
    assert!((a[0] - (2.0 * 0.7f64.cos() - 0.7f64.sin())).abs() < 1e-12);
    assert!((a[0] + a[1] + a[2]).abs() < 1e-12);
    let c = Carrier {
        period: 1.0 / 8000.0,
    };
    let tp = c.period;
    for k in 0..40 {
        let t = 0.5 * k as f64 * tp;
        let vertex = if k % 2 == 0 { -1.0 } else { 1.0 };
        assert!((c.value(t) - vertex).abs() < 1e-9, "vertex {k}");
        assert!(
            (c.next_vertex(t) - (t + 0.5 * tp)).abs() < 1e-15,
            "after vertex {k}"
        );
        assert_eq!(c.slope(t), -4.0 * vertex / tp, "vertex {k}");
        let mid = t + 0.25 * tp;
        assert!(c.value(mid).abs() < 1e-9, "{k}: {}", c.value(mid));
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
    let dq = grid_sim::sim::simulate(
        &sys,
        &grid_sim::sim::SimOptions::default(),
        &mut grid_sim::sim::quiet,
    )
    .unwrap();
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

/// The phase-a current of IBR 2 in Microgrid 2 (0.1 s run) sampled every 6.25 µs over
/// 0.05–0.1 s, and its amplitude spectrum every 10 Hz from `f_lo` to 30 kHz.
fn mg2_current_spectrum(converter: Converter, step: f64, f_lo: f64) -> Vec<(f64, f64)> {
    let mut sys = load("mg2-alone");
    sys.t_end = 0.1;
    let c = col(&sys, "IBR2.i_a");
    let tr = simulate(
        &sys,
        &EmtOptions {
            converter,
            step: Some(step),
            output_step: H,
            fmu_step: None,
        },
        &mut grid_sim::sim::quiet,
    )
    .unwrap();
    assert!(tr.failure.is_none(), "{:?}", tr.failure);
    let (t, x): (Vec<f64>, Vec<f64>) =
        tr.t.iter()
            .zip(&tr.rows)
            .filter(|(t, _)| **t >= 0.05 - 1e-12)
            .map(|(t, r)| (*t, r[c]))
            .unzip();
    spectrum(&t, &x, 10.0, f_lo, 30000.0)
}

/// The default step at 8 kHz, T_s/20.
const H: f64 = 1.0 / 8000.0 / 20.0;

/// The largest line of a spectrum.
fn top(s: &[(f64, f64)]) -> (f64, f64) {
    s.iter()
        .cloned()
        .fold((0.0, 0.0f64), |m, a| if a.1 > m.1 { a } else { m })
}

/// The switching converter adds ripple in the carrier group: the largest line of the phase
/// current above 1 kHz is within 100 Hz of f_s − 2f₀ = 7.9 kHz or 2f_s ± f₀ (for three-phase
/// sine-triangle PWM the carrier itself is common-mode and cancels; its sidebands remain),
/// small (below 5 % of the 50 Hz amplitude); the averaged run has below 5 % of it there.
#[test]
fn switching_ripple_is_at_the_carrier_frequency() {
    let sw = mg2_current_spectrum(Converter::Switching, H, 50.0);
    let av = mg2_current_spectrum(Converter::Average, H, 50.0);
    let fundamental = sw.iter().find(|l| (l.0 - 50.0).abs() < 1e-9).unwrap().1;
    let above: Vec<(f64, f64)> = sw.iter().filter(|l| l.0 >= 1000.0).cloned().collect();
    let (f_best, a_best) = top(&above);
    eprintln!("largest line above 1 kHz: {f_best} Hz, {a_best} A; 50 Hz: {fundamental} A");
    assert!(
        (f_best - 7900.0).abs() <= 100.0 || (f_best - 16000.0).abs() <= 100.0,
        "ripple peak at {f_best} Hz ({a_best} A)"
    );
    assert!(a_best < 0.05 * fundamental, "{a_best} vs {fundamental}");
    let at = av.iter().find(|l| l.0 == f_best).unwrap().1;
    assert!(
        at < 0.05 * a_best,
        "{f_best} Hz: averaged {at} vs switching {a_best}"
    );
}

/// The result converges as the step halves. Averaged converter (RK4, smooth): the change
/// from h = 6.25 µs to h/2 is below 1e-6 of the current. Switching (the switching instants
/// located, RK4 between them): fourth order, the change from h/2 to h/4 is below 0.15 of
/// the change from h to h/2 (1/16 for fourth order, 1/4 for second; measured 0.053), and the
/// change from h to h/2 below 1e-6 of the current (measured 3.6e-7). Microgrid 2, 50 ms.
#[test]
fn emt_converges_when_the_step_halves() {
    let mut sys = load("mg2-alone");
    sys.t_end = 0.05;
    let h = H;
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
    eprintln!(
        "switching: h → h/2 {d12:.2e} A, h/2 → h/4 {d24:.2e} A of {:.2} A; {} instants, {} catch-ups",
        amp(&s1),
        s1.crossings,
        s1.catch_ups
    );
    assert_eq!(s1.catch_ups, 0, "every switching instant located");
    assert!(d24 < 0.15 * d12, "{d12} then {d24}");
    assert!(d12 < 1e-6 * amp(&s1), "{d12}");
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
    // Option values: an output step below the integration step, and a negative value in
    // exponent notation (which must reach the positivity check, not be taken for a flag),
    // are usage errors that leave nothing behind.
    let scenario = common::scenario("two-ibr-sei");
    for (flag, value, says) in [
        (
            "--output-step",
            "5e-6",
            "shorter than the EMT integration step",
        ),
        ("--fmu-step", "-1e-5", "must be a positive number"),
        ("--step", "-1e-5", "must be a positive number"),
    ] {
        let out = dir.path().join("refused");
        let mut args = vec![
            "run",
            scenario.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--mode",
            "emt",
            "--step",
            "1e-5",
        ];
        if flag == "--step" {
            args.truncate(args.len() - 2);
        }
        args.extend([flag, value]);
        let o = common::cli(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{flag} {value}: {err}");
        assert!(err.contains(says), "{flag} {value}: {err}");
        assert!(!out.exists(), "{flag} {value} left {}", out.display());
    }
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
        &mut grid_sim::sim::quiet,
    )
    .unwrap_err();
    assert!(e.to_string().contains("stability bound"), "{e}");
}

/// The grid-following inverter in the EMT mode (averaged) tracks the d-q model through the
/// load step of `gfm-gfl`: recovered currents within 1e-4 of the largest current.
#[test]
fn emt_tracks_the_dq_model_with_a_gfl_inverter() {
    let sys = load("gfm-gfl");
    let dq = grid_sim::sim::simulate(
        &sys,
        &grid_sim::sim::SimOptions::default(),
        &mut grid_sim::sim::quiet,
    )
    .unwrap();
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

/// Amplitude spectrum (Hann window, amplitude-normalised) of uniformly spaced samples `x`
/// at times `t`, at the multiples of `df` from `f_lo` to `f_hi`.
fn spectrum(t: &[f64], x: &[f64], df: f64, f_lo: f64, f_hi: f64) -> Vec<(f64, f64)> {
    let n = t.len();
    let pi2 = 2.0 * std::f64::consts::PI;
    let hann: Vec<f64> = (0..n)
        .map(|i| 0.5 - 0.5 * (pi2 * i as f64 / (n - 1) as f64).cos())
        .collect();
    let wsum: f64 = hann.iter().sum();
    let mut out = Vec::new();
    let mut f = f_lo;
    while f <= f_hi + 1e-9 {
        let (mut re, mut im) = (0.0, 0.0);
        for ((ti, d), w) in t.iter().zip(x).zip(&hann) {
            let a = pi2 * f * ti;
            re += w * d * a.cos();
            im += w * d * a.sin();
        }
        out.push((f, 2.0 * (re * re + im * im).sqrt() / wsum));
        f += df;
    }
    out
}

/// The switching mode converges in the step for its spectrum: the lines of
/// [`mg2_current_spectrum`] above 1 kHz change by less than 1e-3 (relative 2-norm of the
/// difference; measured 1e-4) when the step halves. (With the reference held over each step,
/// before the switching instants were located, they changed by 51 %.)
#[test]
fn switching_spectrum_converges_when_the_step_halves() {
    let s1 = mg2_current_spectrum(Converter::Switching, H, 1000.0);
    let s2 = mg2_current_spectrum(Converter::Switching, H / 2.0, 1000.0);
    let norm = |v: &mut dyn Iterator<Item = f64>| v.map(|a| a * a).sum::<f64>().sqrt();
    let rel =
        norm(&mut s1.iter().zip(&s2).map(|(a, b)| a.1 - b.1)) / norm(&mut s2.iter().map(|a| a.1));
    eprintln!(
        "spectrum above 1 kHz: relative change {rel:.2e} as the step halves; largest line {:?}",
        top(&s2)
    );
    assert!(
        rel < 1e-3,
        "spectrum above 1 kHz changes by {rel} as the step halves"
    );
}
