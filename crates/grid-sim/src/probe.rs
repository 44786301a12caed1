//! Black-box gain probe (`grid-sim probe-gain`): the empirical L2 gain of an inverter from
//! terminal injections and measurements only.
//!
//! ## The test bench
//! The inverter's full nonlinear model (its parameter file: droop, power filter, voltage and
//! current loops, LC filter, bridge limit) is a black box with one port, its filter
//! capacitor's terminal: the bench imposes the terminal current and reads the terminal
//! voltage, nothing else. At the operating point the bench draws a constant current î (real
//! power `p_op` at unity power factor; default 0, no load) in a synchronous frame locked once
//! to the terminal voltage at steady state (frequency and phase, as a tester's PLL would
//! find them, then held), so the inverter's own angle is never read. The bench then adds a
//! small sinusoidal current Δi_d = A cos ωt (then, separately, Δi_q) in that frame, ramped in
//! with a raised cosine over 10 periods, waits for the transients to decay and takes the
//! Fourier coefficients at ω of Δv_d and Δv_q over whole periods: one column each of the 2×2
//! frequency response G(jω) (current into the inverter → terminal voltage, the certificate's
//! convention), whose σ_max is the gain at ω.
//!
//! ## The band
//! The certificate's γ is the gain of the seed's linearised model with δ, P, Q frozen: the
//! EMT time scale. The probe therefore sweeps ω from 5 ω_c (above the power filter's
//! corner ω_c, where the droop loop, which the bench cannot freeze, is attenuated by
//! ω_c/ω < 0.2) to π f_s (half the switching frequency f_s, the parameter file's `fs` or
//! 8 kHz: the averaged converter the certificate assumes is valid below it), on a
//! logarithmic grid, then refines the largest response by golden-section search in log ω.
//! The largest measured σ_max is a lower bound on γ, up to the measurement error: the
//! nonlinearity (O(A)), the droop loop's residual response (O(ω_c/ω)) and the finite
//! settling. The report gives the effect of halving A and of doubling the settling at the
//! peak, so the error is shown, not assumed.

use crate::dual::{newton, Dual, Scalar};
use crate::dynamics::{detailed, n_control, terminal};
use crate::layout::{filter, gfm};
use crate::model::IbrModel;
use serde::Serialize;

/// Probe settings.
#[derive(Clone, Debug)]
pub struct ProbeOptions {
    /// Injection amplitude (A, peak, d-q).
    pub amplitude: f64,
    /// Real power drawn at the operating point (W).
    pub p_op: f64,
    /// Band (rad/s); `None`: [5 ω_c, π f_s].
    pub band: Option<(f64, f64)>,
    /// Points of the logarithmic grid.
    pub points: usize,
    /// Periods waited before measuring (at least `min_settle` seconds).
    pub settle_periods: f64,
    pub min_settle: f64,
    /// Whole periods measured.
    pub measure_periods: usize,
    /// Golden-section iterations around the largest grid response.
    pub refine: usize,
    /// DC-link voltage of the converter (V): the bridge limit, as in the scenarios.
    pub v_dc: f64,
}

impl Default for ProbeOptions {
    fn default() -> Self {
        Self {
            amplitude: 0.5,
            p_op: 0.0,
            band: None,
            points: 28,
            settle_periods: 30.0,
            min_settle: 0.06,
            measure_periods: 20,
            refine: 10,
            v_dc: crate::model::DEFAULT_V_DC,
        }
    }
}

/// One measured frequency.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ProbePoint {
    pub omega: f64,
    pub sigma_max: f64,
}

/// What the probe found.
#[derive(Clone, Debug, Serialize)]
pub struct ProbeResult {
    /// The largest σ_max measured: an empirical lower bound on γ (Ω).
    pub gamma_max: f64,
    /// Where it was measured (rad/s).
    pub peak_rad_s: f64,
    /// The band swept (rad/s).
    pub band: [f64; 2],
    /// Injection amplitude (A) and operating power (W).
    pub amplitude: f64,
    pub p_op: f64,
    /// Periods waited (at least `min_settle_s` seconds) and periods measured.
    pub settle_periods: f64,
    pub min_settle_s: f64,
    pub measure_periods: usize,
    /// σ_max at the peak with half the amplitude, and its relative change.
    pub gamma_half_amplitude: f64,
    pub amplitude_effect: f64,
    /// σ_max at the peak with twice the settling, and its relative change.
    pub gamma_double_settle: f64,
    pub settle_effect: f64,
    /// Every measured point, by frequency.
    pub curve: Vec<ProbePoint>,
    /// An FMU's: the layers of confinement its native code ran in.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub confinement: Option<sei_fmi::confine::Confinement>,
}

/// The black box at its operating point.
struct Bench<'a> {
    model: &'a IbrModel,
    v_dc: f64,
    /// Equilibrium state (own frame = the bench's frame), frame frequency, bench current.
    x0: Vec<f64>,
    omega: f64,
    i_op: [f64; 2],
}

fn rot<S: Scalar>(c: S, s: S, a: [S; 2]) -> [S; 2] {
    [c * a[0] - s * a[1], s * a[0] + c * a[1]]
}

impl<'a> Bench<'a> {
    /// ẋ of the black box when the bench draws `i_bench` (its frame) out of the terminal.
    fn rhs<S: Scalar>(&self, x: &[S], i_bench: [S; 2], wf: S) -> Vec<S> {
        // The inverter's frame is rotated by δ from the bench's.
        let (c, s) = (x[gfm::DELTA].cos(), x[gfm::DELTA].sin());
        let i_own = rot(c, -s, i_bench);
        let nc = n_control(self.model);
        let vo = [x[nc + filter::V_OD], x[nc + filter::V_OQ]];
        let t = terminal(None, vo, i_own);
        let mut d = vec![S::c(0.0); x.len()];
        detailed(self.model, self.v_dc, x, &t, wf, &mut d);
        d
    }

    /// Terminal voltage in the bench's frame.
    fn voltage(&self, x: &[f64]) -> [f64; 2] {
        let nc = n_control(self.model);
        rot(
            x[gfm::DELTA].cos(),
            x[gfm::DELTA].sin(),
            [x[nc + filter::V_OD], x[nc + filter::V_OQ]],
        )
    }

    /// The operating point: Newton on ẋ = 0 with δ = 0 (the bench's frame locked to the
    /// inverter's) and the frame frequency unknown. The bench current is P/(3/2·V₀) at unity
    /// power factor, iterated once on the solved voltage.
    fn new(model: &'a IbrModel, v_dc: f64, p_op: f64) -> crate::Result<Self> {
        let nc = n_control(model);
        let n = nc + 4;
        let v0 = model.v0();
        let mut x = vec![0.0; n];
        x[nc + filter::V_OD] = v0;
        let mut omega = model.omega_0();
        let mut i_op = [p_op / (1.5 * v0), 0.0];
        for _ in 0..2 {
            let u0: Vec<f64> = x[1..].iter().copied().chain([omega]).collect();
            let f = |u: &[Dual]| {
                let mut xs = vec![Dual::c(0.0)];
                xs.extend_from_slice(&u[..n - 1]);
                let i = [Dual::c(i_op[0]), Dual::c(i_op[1])];
                let b = Bench {
                    model,
                    v_dc,
                    x0: Vec::new(),
                    omega: 0.0,
                    i_op,
                };
                b.rhs(&xs, i, u[n - 1])
            };
            let sol = newton(u0, &f, 50, "the probe's operating point")?;
            if !(sol.residual < 1e-8) {
                return Err(crate::Error::Computation(format!(
                    "the operating point (p_op = {p_op} W) has no steady state: the Newton residual stays at {:.3e}",
                    sol.residual
                )));
            }
            let u = sol.u;
            x[1..].copy_from_slice(&u[..n - 1]);
            omega = u[n - 1];
            let v = x[nc + filter::V_OD].hypot(x[nc + filter::V_OQ]);
            i_op = [p_op / (1.5 * v), 0.0];
        }
        Ok(Bench {
            model,
            v_dc,
            x0: x,
            omega,
            i_op,
        })
    }

    /// The complex Fourier coefficients at ω of Δv_d, Δv_q for an injection along `axis`
    /// (0: d, 1: q) of amplitude `a`: one column of G(jω).
    fn column(
        &self,
        w: f64,
        axis: usize,
        a: f64,
        settle_periods: f64,
        min_settle: f64,
        measure: usize,
    ) -> [(f64, f64); 2] {
        let sampling = Sampling::at(w, settle_periods, min_settle);
        let (steps_per_period, h, settle) = (sampling.per, sampling.h, sampling.settle);
        let total = (settle + measure) * steps_per_period;
        let n = self.x0.len();
        let mut x = self.x0.clone();
        let v_eq = self.voltage(&x);
        let inj = |t: f64| {
            let env = sampling.envelope(t);
            let mut i = self.i_op;
            // Current into the inverter is −i_bench; the sign does not change |G|.
            i[axis] -= a * env * (w * t).cos();
            i
        };
        let wf = self.omega;
        let mut acc = [(0.0, 0.0); 2];
        let mut xs = vec![0.0; n];
        let start = settle * steps_per_period;
        for k in 0..total {
            let t = k as f64 * h;
            if k >= start {
                let v = self.voltage(&x);
                let (c, s) = ((w * t).cos(), (w * t).sin());
                for j in 0..2 {
                    let dv = v[j] - v_eq[j];
                    acc[j].0 += dv * c;
                    acc[j].1 -= dv * s;
                }
            }
            let k1 = self.rhs(&x, inj(t), wf);
            for i in 0..n {
                xs[i] = x[i] + 0.5 * h * k1[i];
            }
            let k2 = self.rhs(&xs, inj(t + 0.5 * h), wf);
            for i in 0..n {
                xs[i] = x[i] + 0.5 * h * k2[i];
            }
            let k3 = self.rhs(&xs, inj(t + 0.5 * h), wf);
            for i in 0..n {
                xs[i] = x[i] + h * k3[i];
            }
            let k4 = self.rhs(&xs, inj(t + h), wf);
            for i in 0..n {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        let m = (measure * steps_per_period) as f64;
        // V = (2/N) Σ Δv e^{−jωt}; divided by the injected amplitude a.
        acc.map(|(re, im)| (2.0 * re / m / a, 2.0 * im / m / a))
    }

    /// σ_max of the measured 2×2 G(jω).
    fn sigma(&self, w: f64, a: f64, settle_periods: f64, min_settle: f64, measure: usize) -> f64 {
        let c0 = self.column(w, 0, a, settle_periods, min_settle, measure);
        let c1 = self.column(w, 1, a, settle_periods, min_settle, measure);
        sigma_max_2x2([[c0[0], c1[0]], [c0[1], c1[1]]])
    }
}

/// Largest singular value of a complex 2×2 matrix (entries (re, im)): the square root of the
/// largest eigenvalue of GᴴG, in closed form.
pub fn sigma_max_2x2(g: [[(f64, f64); 2]; 2]) -> f64 {
    let abs2 = |z: (f64, f64)| z.0 * z.0 + z.1 * z.1;
    // GᴴG = [[a, b], [b̄, d]]
    let a = abs2(g[0][0]) + abs2(g[1][0]);
    let d = abs2(g[0][1]) + abs2(g[1][1]);
    // b = conj(g00) g01 + conj(g10) g11
    let b = (
        g[0][0].0 * g[0][1].0
            + g[0][0].1 * g[0][1].1
            + g[1][0].0 * g[1][1].0
            + g[1][0].1 * g[1][1].1,
        g[0][0].0 * g[0][1].1 - g[0][0].1 * g[0][1].0 + g[1][0].0 * g[1][1].1
            - g[1][0].1 * g[1][1].0,
    );
    let tr = a + d;
    let det = a * d - abs2(b);
    let disc = (0.25 * tr * tr - det).max(0.0).sqrt();
    (0.5 * tr + disc).max(0.0).sqrt()
}

/// The default band of a grid-forming inverter: [5 ω_c, π f_s].
pub fn default_band(model: &IbrModel) -> (f64, f64) {
    match model {
        IbrModel::Gfm(p) => (
            5.0 * p.omega_c,
            std::f64::consts::PI * p.fs.unwrap_or(crate::emt::DEFAULT_FS),
        ),
        // Not probed (see `probe`); a PLL-scale band for completeness.
        IbrModel::Gfl(_) => (50.0, std::f64::consts::PI * crate::emt::DEFAULT_FS),
    }
}

/// Highest frequency a probe sweeps (rad/s): 10⁷, far above any converter's switching.
pub const MAX_BAND: f64 = 1e7;

/// Most points of the frequency grid (each point is a simulation of several periods).
pub const MAX_POINTS: usize = 400;

/// Most RK4 steps a probe may take in all (the default probe of a `specs/ibr/` inverter
/// is estimated at 4.6·10⁶, `tests/probe.rs`; a band reaching very low frequencies takes
/// many more per point).
pub const MAX_STEPS: f64 = 2e8;

/// How one measurement at ω is sampled, by every bench: steps a period (at most 20 µs, at
/// least 200 a period), the step, the whole periods of settling, and the injection's
/// raised-cosine ramp over 10 periods.
#[derive(Clone, Copy, Debug)]
pub struct Sampling {
    /// Steps a period.
    pub per: usize,
    /// The step (s).
    pub h: f64,
    /// Periods waited before measuring.
    pub settle: usize,
    /// Length of the ramp (s).
    pub ramp: f64,
}

impl Sampling {
    /// The sampling at ω for `settle_periods` periods (and at least `min_settle` s).
    pub fn at(w: f64, settle_periods: f64, min_settle: f64) -> Sampling {
        let period = 2.0 * std::f64::consts::PI / w;
        let per = ((period / 2e-5).ceil() as usize).max(200);
        Sampling {
            per,
            h: period / per as f64,
            settle: ((settle_periods * period).max(min_settle) / period).ceil() as usize,
            ramp: 10.0 * period,
        }
    }

    /// The injection's envelope at time t: a raised cosine over the ramp, then 1.
    pub fn envelope(&self, t: f64) -> f64 {
        if t < self.ramp {
            0.5 - 0.5 * (std::f64::consts::PI * t / self.ramp).cos()
        } else {
            1.0
        }
    }
}

/// Steps of one measurement at ω, settling included.
pub fn steps_at(w: f64, settle_periods: f64, min_settle: f64, measure: usize) -> f64 {
    let s = Sampling::at(w, settle_periods, min_settle);
    ((s.settle + measure) * s.per) as f64
}

/// The RK4 steps a probe of `model` with `opts` will take (two columns per frequency, the
/// grid, the refinement and the two checks at the peak; the peak taken at the band's low
/// end, where a measurement costs most).
pub fn estimate_steps(model: &IbrModel, opts: &ProbeOptions) -> f64 {
    let (lo, hi) = opts.band.unwrap_or_else(|| default_band(model));
    let grid: f64 = (0..opts.points)
        .map(|k| {
            let w = lo * (hi / lo).powf(k as f64 / (opts.points.max(2) - 1) as f64);
            steps_at(
                w,
                opts.settle_periods,
                opts.min_settle,
                opts.measure_periods,
            )
        })
        .sum();
    let worst = steps_at(
        lo,
        opts.settle_periods,
        opts.min_settle,
        opts.measure_periods,
    );
    let checks = worst * (opts.refine as f64 + 2.0)
        + steps_at(
            lo,
            2.0 * opts.settle_periods,
            2.0 * opts.min_settle,
            opts.measure_periods,
        );
    2.0 * (grid + checks + worst)
}

/// Largest relative change of the peak response when the amplitude is halved: above it the
/// injection is not small-signal (the bridge saturates, a limiter acts) and the measured
/// gain says nothing about the certified γ.
pub const MAX_AMPLITUDE_EFFECT: f64 = 0.05;

/// Refuses an inverter this bench cannot probe.
pub fn supports(model: &IbrModel) -> crate::Result<()> {
    supported(model)
}

fn supported(model: &IbrModel) -> crate::Result<()> {
    if matches!(model, IbrModel::Gfl(_)) {
        return Err(crate::Error::Input("a grid-following inverter cannot be probed on this bench: it injects its set-point current and follows a voltage, so against a current-source bench its terminal voltage has no operating point; probe it against a grid (not implemented)".into()));
    }
    Ok(())
}

/// Refuses probe options that are invalid or would take unbounded work.
pub fn check_options(opts: &ProbeOptions) -> crate::Result<()> {
    options_ok(opts)
}

fn options_ok(opts: &ProbeOptions) -> crate::Result<()> {
    if !(opts.amplitude > 0.0 && opts.amplitude.is_finite()) {
        return Err(crate::Error::Usage(format!(
            "--amplitude: {} must be a positive number of amperes",
            opts.amplitude
        )));
    }
    if !(3..=MAX_POINTS).contains(&opts.points) {
        return Err(crate::Error::Usage(format!(
            "--points: {} is not in [3, {MAX_POINTS}]",
            opts.points
        )));
    }
    if let Some((lo, hi)) = opts.band {
        if !(lo > 0.0 && hi > lo && hi <= MAX_BAND) {
            return Err(crate::Error::Usage(format!(
                "--band: [{lo}, {hi}] rad/s must satisfy 0 < low < high <= {MAX_BAND:e}"
            )));
        }
    }
    if opts.measure_periods == 0 {
        return Err(crate::Error::Usage(
            "measure_periods: at least 1 period must be measured".into(),
        ));
    }
    if !(opts.p_op.is_finite() && opts.p_op >= 0.0) {
        return Err(crate::Error::Usage(format!(
            "--p-op: {} W must be a finite power drawn, >= 0",
            opts.p_op
        )));
    }
    Ok(())
}

/// Probes an inverter's gain over its band.
pub fn probe(model: &IbrModel, opts: &ProbeOptions) -> crate::Result<ProbeResult> {
    supports(model)?;
    check_options(opts)?;
    sei_io::limit::check(
        "gain probe",
        estimate_steps(model, opts),
        MAX_STEPS,
        "RK4 steps",
        "the band's low end (5 omega_c) sets the cost of a point; use fewer --points or check the parameters",
    )?;
    measure(model, opts)
}

fn measure(model: &IbrModel, opts: &ProbeOptions) -> crate::Result<ProbeResult> {
    let band = opts.band.unwrap_or_else(|| default_band(model));
    let bench = Bench::new(model, opts.v_dc, opts.p_op)?;
    sweep(opts, band, &mut |w, a, settle, min_settle, measure| {
        Ok(bench.sigma(w, a, settle, min_settle, measure))
    })
}

/// σ_max of a black box's measured G(jω): `(ω, amplitude, settle periods, minimum settle
/// (s), periods measured) → σ_max`.
pub type Sigma<'a> = dyn FnMut(f64, f64, f64, f64, usize) -> crate::Result<f64> + 'a;

/// The sweep over `band` shared by the benches: the logarithmic grid, golden-section
/// refinement at the largest response, and the amplitude and settling checks at the peak.
pub fn sweep(
    opts: &ProbeOptions,
    band: (f64, f64),
    sigma: &mut Sigma,
) -> crate::Result<ProbeResult> {
    let (lo, hi) = band;
    if !(lo > 0.0 && hi > lo && hi.is_finite()) {
        return Err(crate::Error::Computation(format!(
            "band [{lo}, {hi}] rad/s must satisfy 0 < low < high"
        )));
    }
    let mut sig = |w: f64| {
        sigma(
            w,
            opts.amplitude,
            opts.settle_periods,
            opts.min_settle,
            opts.measure_periods,
        )
    };
    let mut curve: Vec<ProbePoint> = Vec::with_capacity(opts.points + opts.refine + 2);
    for k in 0..opts.points {
        let w = lo * (hi / lo).powf(k as f64 / (opts.points - 1) as f64);
        curve.push(ProbePoint {
            omega: w,
            sigma_max: sig(w)?,
        });
    }
    let best = curve.iter().enumerate().fold(0, |b, (k, p)| {
        if p.sigma_max > curve[b].sigma_max {
            k
        } else {
            b
        }
    });
    // Golden-section search in log ω on the bracket around the best grid point.
    let (mut a, mut b) = (
        curve[best.saturating_sub(1)].omega.ln(),
        curve[(best + 1).min(curve.len() - 1)].omega.ln(),
    );
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (sig(c.exp())?, sig(d.exp())?);
    curve.push(ProbePoint {
        omega: c.exp(),
        sigma_max: fc,
    });
    curve.push(ProbePoint {
        omega: d.exp(),
        sigma_max: fd,
    });
    for _ in 0..opts.refine {
        if fc > fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = sig(c.exp())?;
            curve.push(ProbePoint {
                omega: c.exp(),
                sigma_max: fc,
            });
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = sig(d.exp())?;
            curve.push(ProbePoint {
                omega: d.exp(),
                sigma_max: fd,
            });
        }
    }
    curve.sort_by(|p, q| p.omega.total_cmp(&q.omega));
    let peak = curve.iter().copied().fold(
        curve[0],
        |b, p| if p.sigma_max > b.sigma_max { p } else { b },
    );
    if curve.iter().any(|p| !p.sigma_max.is_finite()) || !(peak.sigma_max > 0.0) {
        return Err(crate::Error::Computation(
            "the measured response is not a finite positive number at every frequency (the black box diverged or did not respond)"
                .into(),
        ));
    }
    let half = sigma(
        peak.omega,
        0.5 * opts.amplitude,
        opts.settle_periods,
        opts.min_settle,
        opts.measure_periods,
    )?;
    let double = sigma(
        peak.omega,
        opts.amplitude,
        2.0 * opts.settle_periods,
        2.0 * opts.min_settle,
        opts.measure_periods,
    )?;
    let amplitude_effect = (half - peak.sigma_max).abs() / peak.sigma_max;
    if !(amplitude_effect <= MAX_AMPLITUDE_EFFECT) {
        return Err(crate::Error::Computation(format!(
            "the injection of {} A is not small-signal: halving it changes the peak response by {:.1}% (more than {:.0}%), so the measured gain says nothing about the L2 gain; use a smaller --amplitude",
            opts.amplitude,
            100.0 * amplitude_effect,
            100.0 * MAX_AMPLITUDE_EFFECT
        )));
    }
    Ok(ProbeResult {
        gamma_max: peak.sigma_max,
        peak_rad_s: peak.omega,
        band: [lo, hi],
        amplitude: opts.amplitude,
        p_op: opts.p_op,
        settle_periods: opts.settle_periods,
        min_settle_s: opts.min_settle,
        measure_periods: opts.measure_periods,
        gamma_half_amplitude: half,
        amplitude_effect,
        gamma_double_settle: double,
        settle_effect: (double - peak.sigma_max).abs() / peak.sigma_max,
        curve,
        confinement: None,
    })
}
