//! The gain probe of [`crate::probe`] on an FMU: the black box as a manufacturer ships it,
//! reached through its d-q port only (`specs/formats/fmu-port.md`), co-simulated in a worker
//! process (`sei-fmi`).
//!
//! The bench is the one of the parameter-file probe, with the FMU's own frame as the bench's
//! frame (the port is in the inverter's frame): the FMU initialises at its steady state for
//! the operating-point inputs, each measurement starts a fresh instance, adds
//! A·env(t)·cos ωt to one input (the raised-cosine ramp over 10 periods), and takes the
//! Fourier coefficients at ω of the outputs' deviations over whole periods after the
//! settling. The inputs are held over each communication step h ≤ 2·10⁻⁵ s (at least 200 a
//! period) at their mid-step value: a delay of h/2, which leaves |G| unchanged, and a
//! hold attenuation sinc(ωh/2) ≥ 1 − 4·10⁻⁵.
//!
//! The band: an FMU does not say where its power controller's corner is, so the default is
//! the seed's inverters' [5 ω_c, π f_s] = [157, 25 133] rad/s (ω_c = 31.4 rad/s, f_s =
//! 8 kHz); `--band` gives another.

use crate::probe::{steps_at, sweep, ProbeOptions, ProbeResult, Sampling};
use sei_fmi::description::Interface;
use sei_fmi::linearise::{signal, Signal};
use sei_fmi::port::{PortRequest, DQ_INPUTS, DQ_OUTPUTS};
use sei_fmi::{Fmu, Options, Worker};
use std::path::Path;

/// The default band of an FMU probe (rad/s): the seed's inverters' [5 ω_c, π f_s].
pub const DEFAULT_BAND: (f64, f64) = (
    5.0 * 10.0 * std::f64::consts::PI,
    8000.0 * std::f64::consts::PI,
);

/// Whether a file is an FMU (a regular file that is a zip archive: it starts with
/// `PK\x03\x04`). Anything else (a pipe, a device) is not opened here.
pub fn is_fmu(path: &Path) -> bool {
    use std::io::Read;
    if let Some(b) = sei_io::pinned::get(path) {
        return b.starts_with(b"PK\x03\x04");
    }
    if !std::fs::metadata(path).is_ok_and(|m| m.is_file()) {
        return false;
    }
    let mut head = [0u8; 4];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .map(|()| head == *b"PK\x03\x04")
        .unwrap_or(false)
}

struct Bench<'f> {
    fmu: &'f std::sync::Arc<Fmu>,
    worker: Worker,
    options: Options,
    set: sei_fmi::port::Assignments,
    inputs: Vec<Signal>,
    outputs: Vec<Signal>,
    u0: Vec<f64>,
    /// The confinement of the first instance started.
    confinement: std::cell::RefCell<Option<sei_fmi::confine::Confinement>>,
}

fn fmi(e: sei_fmi::FmiError) -> crate::Error {
    match e.exit() {
        sei_io::Exit::Input => crate::Error::Input(e.to_string()),
        _ => crate::Error::Computation(e.to_string()),
    }
}

impl Bench<'_> {
    /// A fresh instance at its steady state; returns it and the outputs there.
    fn start(&self) -> crate::Result<(sei_fmi::Instance, Vec<f64>)> {
        let mut inst = self
            .fmu
            .instantiate(Interface::CoSimulation, &self.worker, self.options)
            .map_err(fmi)?;
        self.confinement
            .borrow_mut()
            .get_or_insert_with(|| inst.confinement().clone());
        self.set.apply(&mut inst).map_err(fmi)?;
        for (s, u) in self.inputs.iter().zip(&self.u0) {
            inst.set_variable(&s.variable, &[*u]).map_err(fmi)?;
        }
        inst.setup(0.0, None, None).map_err(fmi)?;
        inst.enter_initialization().map_err(fmi)?;
        inst.exit_initialization().map_err(fmi)?;
        let vrs: Vec<u32> = self.outputs.iter().map(|s| s.variable.vr).collect();
        let y = inst.get_real(&vrs, vrs.len()).map_err(fmi)?;
        Ok((inst, y))
    }

    /// One column of G(jω): the response of the outputs to input `axis`.
    fn column(
        &self,
        w: f64,
        axis: usize,
        a: f64,
        settle_periods: f64,
        min_settle: f64,
        measure: usize,
    ) -> crate::Result<[(f64, f64); 2]> {
        let sampling = Sampling::at(w, settle_periods, min_settle);
        let (per, h, settle) = (sampling.per, sampling.h, sampling.settle);
        let total = (settle + measure) * per;
        let m = self.inputs.len();
        let mut u = Vec::with_capacity(total * m);
        for k in 0..total {
            let t = (k as f64 + 0.5) * h;
            let env = sampling.envelope(t);
            for (j, u0) in self.u0.iter().enumerate() {
                u.push(if j == axis {
                    u0 + a * env * (w * t).cos()
                } else {
                    *u0
                });
            }
        }
        let (mut inst, y_eq) = self.start()?;
        let ins: Vec<u32> = self.inputs.iter().map(|s| s.variable.vr).collect();
        let outs: Vec<u32> = self.outputs.iter().map(|s| s.variable.vr).collect();
        let start = settle * per;
        let y = inst.run(&ins, &u, 0.0, h, &outs, start).map_err(fmi)?;
        inst.finish().map_err(fmi)?;
        let mut acc = [(0.0, 0.0); 2];
        for (r, row) in y.chunks(outs.len()).enumerate() {
            let t = (start + r + 1) as f64 * h;
            let (c, s) = ((w * t).cos(), (w * t).sin());
            for j in 0..2 {
                let dv = row[j] - y_eq[j];
                acc[j].0 += dv * c;
                acc[j].1 -= dv * s;
            }
        }
        let n = (measure * per) as f64;
        Ok(acc.map(|(re, im)| (2.0 * re / n / a, 2.0 * im / n / a)))
    }
}

/// Probe the gain of an FMU's d-q port (co-simulation) over `opts.band` (default
/// [`DEFAULT_BAND`]). `req` sets variables, the operating point and the port's names as
/// for `gain-cert model --fmu`.
pub fn probe_fmu(
    path: &Path,
    req: &PortRequest,
    opts: &ProbeOptions,
    worker: Worker,
    options: Options,
) -> crate::Result<ProbeResult> {
    crate::probe::check_options(opts)?;
    if opts.p_op != 0.0 {
        return Err(crate::Error::Usage(
            "--p-op: an FMU's operating point is its inputs' values (--operating-point i_od=…)"
                .into(),
        ));
    }
    let fmu = Fmu::open(path).map_err(fmi)?;
    let d = &fmu.description;
    let names = |given: &[String], default: [&str; 2]| -> Vec<String> {
        if given.is_empty() {
            default.iter().map(|s| s.to_string()).collect()
        } else {
            given.to_vec()
        }
    };
    let (in_names, out_names) = (
        names(&req.inputs, DQ_INPUTS),
        names(&req.outputs, DQ_OUTPUTS),
    );
    if req.inputs.is_empty() && sei_fmi::port::Port::of(d) == sei_fmi::port::Port::Abc {
        return Err(crate::Error::Input(format!(
            "{}: not a d-q port: it has the three-phase port (i_a, i_b, i_c in; v_a, v_b, v_c out), which a scenario co-simulates in the EMT mode; the gain is defined on the d-q port, in the inverter's own frame, which a three-phase port does not expose",
            sei_io::text::path(path)
        )));
    }
    if in_names.len() != 2 || out_names.len() != 2 {
        return Err(crate::Error::Usage(
            "the probe's port has two inputs and two outputs (d and q)".into(),
        ));
    }
    let extent = |_: u32| None;
    let sig = |n: &String, causality: &str| -> crate::Result<Signal> {
        let s = signal(path, d, n, &extent).map_err(fmi)?;
        if s.size != 1 || s.variable.causality != causality {
            return Err(crate::Error::Input(format!(
                "{}: {n}: the probe needs a scalar real {causality} (found causality {:?}, {} elements)",
                sei_io::text::path(path),
                s.variable.causality,
                s.size
            )));
        }
        Ok(s)
    };
    let inputs = in_names
        .iter()
        .map(|n| sig(n, "input"))
        .collect::<crate::Result<Vec<_>>>()?;
    let outputs = out_names
        .iter()
        .map(|n| sig(n, "output"))
        .collect::<crate::Result<Vec<_>>>()?;
    let set = sei_fmi::port::Assignments::check(path, d, &req.set).map_err(fmi)?;
    let mut u0 = vec![0.0; 2];
    for (k, s) in inputs.iter().enumerate() {
        if let Some(x) = s
            .variable
            .start
            .as_deref()
            .and_then(|t| t.trim().parse::<f64>().ok())
        {
            u0[k] = x;
        }
    }
    for (n, x) in &req.operating_point {
        let k = in_names.iter().position(|m| m == n).ok_or_else(|| {
            crate::Error::Usage(format!("--operating-point: {n} is not a port input"))
        })?;
        u0[k] = *x;
    }
    let band = opts.band.unwrap_or(DEFAULT_BAND);
    sei_io::limit::check(
        "gain probe",
        // A measurement costs most at one end of the band: the low end's long periods, or the
        // high end's minimum settling time at ≥ 200 steps a period.
        2.0 * (opts.points + opts.refine + 4) as f64
            * steps_at(
                band.0,
                opts.settle_periods,
                opts.min_settle,
                opts.measure_periods,
            )
            .max(steps_at(
                band.1,
                opts.settle_periods,
                opts.min_settle,
                opts.measure_periods,
            )),
        crate::probe::MAX_STEPS,
        "communication steps",
        "the band's low end sets the cost of a point; raise --band's low end or use fewer --points",
    )?;
    let bench = Bench {
        fmu: &fmu,
        worker,
        options,
        set,
        inputs,
        outputs,
        u0,
        confinement: Default::default(),
    };
    let mut r = sweep(opts, band, &mut |w, a, settle, min_settle, measure| {
        let c0 = bench.column(w, 0, a, settle, min_settle, measure)?;
        let c1 = bench.column(w, 1, a, settle, min_settle, measure)?;
        Ok(crate::probe::sigma_max_2x2([
            [c0[0], c1[0]],
            [c0[1], c1[1]],
        ]))
    })?;
    r.confinement = bench.confinement.take();
    Ok(r)
}

/// The FMU-only options of `probe-gain`.
pub struct FmuPort {
    pub operating_point: Vec<String>,
    pub inputs: Vec<String>,
    pub outputs: Vec<String>,
    /// Per-call deadline of the FMU (s).
    pub timeout: f64,
}

/// The gain probe of an FMU's port, from the CLI's strings.
fn probe_port(
    ibr: &Path,
    set: &[String],
    port: &FmuPort,
    opts: &crate::probe::ProbeOptions,
) -> crate::Result<crate::probe::ProbeResult> {
    use sei_fmi::port::parse_assignment;
    if !(port.timeout > 0.0 && port.timeout <= 86_400.0) {
        return Err(crate::Error::Usage(
            "--fmu-timeout: must be in (0, 86400] seconds".into(),
        ));
    }
    let set = set
        .iter()
        .map(|s| parse_assignment(s).map_err(|e| crate::Error::Usage(format!("--set: {e}"))))
        .collect::<crate::Result<Vec<_>>>()?;
    let operating_point = port
        .operating_point
        .iter()
        .map(|s| match parse_assignment(s) {
            Ok((n, v)) if v.len() == 1 => Ok((n, v[0])),
            Ok((n, _)) => Err(crate::Error::Usage(format!(
                "--operating-point: {n}: one value"
            ))),
            Err(e) => Err(crate::Error::Usage(format!("--operating-point: {e}"))),
        })
        .collect::<crate::Result<Vec<_>>>()?;
    let req = sei_fmi::port::PortRequest {
        set,
        operating_point,
        inputs: port.inputs.clone(),
        outputs: port.outputs.clone(),
    };
    let worker =
        sei_fmi::Worker::this_program().map_err(|e| crate::Error::Computation(e.to_string()))?;
    let options = sei_fmi::Options {
        timeout: std::time::Duration::from_secs_f64(port.timeout),
        ..sei_fmi::Options::default()
    };
    probe_fmu(ibr, &req, opts, worker, options)
}

/// `grid-sim probe-gain`'s probe of `ibr`: an FMU through its port (`port`), or an inverter
/// parameter file with the `set` overrides.
pub fn probe_file(
    ibr: &Path,
    set: &[String],
    port: &FmuPort,
    opts: &crate::probe::ProbeOptions,
) -> crate::Result<crate::probe::ProbeResult> {
    let at = sei_io::text::path(ibr);
    if is_fmu(ibr) {
        return probe_port(ibr, set, port, opts);
    }
    if !(port.operating_point.is_empty() && port.inputs.is_empty() && port.outputs.is_empty()) {
        return Err(crate::Error::Usage(
            "--operating-point, --inputs and --outputs apply to an FMU only".into(),
        ));
    }
    let overrides = crate::validate::parse_overrides(set)?;
    let model = crate::build::ibr_from_file(ibr, &overrides)
        .and_then(|m| crate::probe::supports(&m).map(|()| m))
        .map_err(|e| e.context(&at))?;
    crate::probe::probe(&model, opts).map_err(|e| e.context(&at))
}
