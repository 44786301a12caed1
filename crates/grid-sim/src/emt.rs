//! Three-phase electromagnetic-transient (EMT) mode (`grid-sim run --mode emt`).
//!
//! ## Circuit
//! Every electrical quantity is a three-phase abc waveform in the stationary frame: each
//! inverter's LC filter (L_f di_l/dt = v_i − v_o − r_f i_l, C_f dv_o/dt = i_l − i_out), its
//! coupling inductor, the RL lines and R + L loads (L di/dt = v_a − v_b − r i), and the bus
//! voltages from KCL against each bus's admittance. The network is three-wire and balanced:
//! no element offers a zero-sequence path, so every current and voltage has zero sum and the
//! converter's common-mode voltage drives nothing; it is removed from the pole voltages
//! (v_k − (v_a + v_b + v_c)/3), which is exact for such a network. A constant-power load's
//! reactive part Q is the susceptance B = Q/(3/2·V_f) acting on the voltage rotated by −90°,
//! for phase a (v_b − v_c)/√3: exact for balanced waveforms.
//!
//! ## Converter
//! A two-level three-phase voltage-source converter on an ideal DC link of
//! `simulation.v_dc` volts (default 800 V, [`crate::model::DEFAULT_V_DC`]), pole voltages
//! ±v_dc/2. With `Converter::Switching`, sine-triangle PWM by natural sampling (`Pwm`):
//! each phase's reference m = v_i/(v_dc/2) is compared with a triangle carrier at f_s (the
//! parameter file's `fs`, default 8 kHz; [`Carrier`], −1 at t = 0); on the carrier's rising
//! half a pole switches down where the carrier meets m, on its falling half up, at most once
//! per half. The integrator lands on every switching instant, so between instants the
//! circuit is smooth and RK4 keeps its fourth order. `Converter::Average` applies the
//! reference itself (the averaged converter model); both clip the reference at ±v_dc/2
//! (saturation).
//!
//! ## Control
//! The controllers are the d-q model's ([`crate::dynamics::control`]), run in each
//! inverter's own frame at θ_n = ω₀t + δ_n through the amplitude-invariant Park transform
//! x_d = ⅔Σ x_k cos(θ − 2πk/3), x_q = −⅔Σ x_k sin(θ − 2πk/3) and its inverse. The SEI law is
//! evaluated in d-q as in the d-q model and its sources act in abc.
//!
//! ## Integration
//! Classical fourth-order Runge–Kutta at a fixed step, shortened to land exactly on events,
//! output times, the carrier's vertices and the switching instants. Default T_s/20 = 6.25 µs at 8 kHz (20 steps per carrier period), or
//! T_s/(20k) with the smallest k that keeps it within RK4's stability bound
//! 2.7/|λ_max| over every stage's eigenvalues ([`stability_bound`]; the ten-IBR system's
//! fastest mode, |λ| ≈ 4·10⁵/s, allows 6.7 µs); a requested step above the bound is refused. The run starts at the d-q model's equilibrium mapped to abc; a line or an
//! inverter connects with zero current. Only the samples at the output step are kept
//! (`simulation.output_step`, default 1e-4 s) plus every step inside the zoom windows
//! (±10 ms around each of `simulation.zoom`, by default each event and the end), so memory
//! does not grow with the step count.

use crate::analysis::sei_refs;
use crate::dynamics::{control, filter, n_control, terminal};
use crate::equilibrium::solve;
use crate::layout::{abc, branch, filter, gfl, gfm};
use crate::model::{IbrModel, SeiRef, System, Topology};
use crate::scenario::Fidelity;

/// Which converter model the EMT mode uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Converter {
    /// Sine-triangle PWM, the pole voltages switching between ±v_dc/2.
    Switching,
    /// The averaged converter: the pole voltages are the (clipped) references.
    Average,
}

/// EMT settings.
#[derive(Clone, Copy, Debug)]
pub struct EmtOptions {
    pub converter: Converter,
    /// Integration step (s); `None`: 1/(20 f_s).
    pub step: Option<f64>,
    /// Output sampling step (s).
    pub output_step: f64,
    /// Communication step of the FMU inverters (s); `None`: [`DEFAULT_FMU_STEP`].
    pub fmu_step: Option<f64>,
}

/// Default communication step of a co-simulated FMU inverter (s).
pub const DEFAULT_FMU_STEP: f64 = 10e-6;

/// How long an FMU inverter is stepped at its operating-point current before t = 0, so that
/// its hidden states reach the d-q equilibrium it starts from (s): 30 time constants of the
/// seed's slowest inverter-internal mode at a fixed current, the power filter's 1/ω_c.
pub const FMU_WARM_UP: f64 = 1.0;

impl Default for EmtOptions {
    fn default() -> Self {
        Self {
            converter: Converter::Switching,
            step: None,
            output_step: 1e-4,
            fmu_step: None,
        }
    }
}

/// Default carrier frequency (Hz) when the parameter files do not give `fs`.
pub const DEFAULT_FS: f64 = 8000.0;

/// A zoom window: its centre, start and end (s) and, at every integration step inside it, the time
/// and the three-phase terminal currents of every IBR (3 per IBR).
#[derive(Clone, Debug, Default)]
pub struct Zoom {
    /// The requested centre (s).
    pub centre: f64,
    pub start: f64,
    pub end: f64,
    pub samples: Vec<(f64, Vec<f64>)>,
}

/// The samples an EMT run keeps.
#[derive(Clone, Debug, Default)]
pub struct EmtTrace {
    /// Sample times (every output step).
    pub t: Vec<f64>,
    /// Per sample, the columns of [`EmtModel::columns`].
    pub rows: Vec<Vec<f64>>,
    /// Zoom windows, sampled at every step.
    pub zooms: Vec<Zoom>,
    /// Integration steps taken.
    pub steps: usize,
    /// The step used (s) and the carrier frequency (Hz).
    pub step: f64,
    pub f_s: f64,
    /// Switching: the switching instants located, and the poles found on the wrong side
    /// of their carrier at a step's start and switched there (after an event's jump).
    pub crossings: usize,
    pub catch_ups: usize,
    /// Evaluations of the right-hand side.
    pub evaluations: usize,
    /// FMU inverters: the communication step used (s) and the exchanges made.
    pub fmu_step: Option<f64>,
    pub exchanges: usize,
    /// Why the run stopped early, if it did.
    pub failure: Option<String>,
}

/// cos θ_k and sin θ_k of the three phase angles θ_k = θ − 2πk/3, from one sin_cos.
#[derive(Clone, Copy, Debug)]
pub struct Angle {
    c: [f64; 3],
    s: [f64; 3],
}

impl Angle {
    pub fn new(theta: f64) -> Self {
        let (s, c) = theta.sin_cos();
        let h = 3f64.sqrt() / 2.0;
        // cos(θ ∓ 2π/3) = −c/2 ± (√3/2)s,  sin(θ ∓ 2π/3) = −s/2 ∓ (√3/2)c
        Angle {
            c: [c, -0.5 * c + h * s, -0.5 * c - h * s],
            s: [s, -0.5 * s - h * c, -0.5 * s + h * c],
        }
    }

    /// Park transform (amplitude-invariant): abc → dq.
    pub fn park(&self, x: &[f64]) -> [f64; 2] {
        let d = x[0] * self.c[0] + x[1] * self.c[1] + x[2] * self.c[2];
        let q = x[0] * self.s[0] + x[1] * self.s[1] + x[2] * self.s[2];
        [2.0 / 3.0 * d, -2.0 / 3.0 * q]
    }

    /// Inverse Park transform: dq → abc.
    pub fn inv_park(&self, dq: [f64; 2]) -> [f64; 3] {
        [0, 1, 2].map(|k| dq[0] * self.c[k] - dq[1] * self.s[k])
    }
}

/// Park transform at θ: abc → dq.
pub fn park(theta: f64, x: &[f64]) -> [f64; 2] {
    Angle::new(theta).park(x)
}

/// Inverse Park transform at θ: dq → abc.
pub fn inv_park(theta: f64, dq: [f64; 2]) -> [f64; 3] {
    Angle::new(theta).inv_park(dq)
}

/// The triangle carrier of sine-triangle PWM, period T_s: −1 at t = 0, +1 at T_s/2, linear
/// between its vertices at the multiples of T_s/2.
#[derive(Clone, Copy, Debug)]
pub struct Carrier {
    pub period: f64,
}

impl Carrier {
    /// Index of the linear piece that runs forward from t (a t within 1e-9 of a half period
    /// before a vertex belongs to the next piece, so a step that lands on a vertex starts the
    /// next piece).
    fn piece(&self, t: f64) -> f64 {
        (2.0 * t / self.period + 1e-9).floor()
    }

    /// c(t) on the piece running forward from t.
    pub fn value(&self, t: f64) -> f64 {
        let k = self.piece(t);
        let u = 4.0 * (t - 0.5 * k * self.period) / self.period;
        if k.rem_euclid(2.0) == 0.0 {
            -1.0 + u
        } else {
            1.0 - u
        }
    }

    /// dc/dt on the piece running forward from t: ±4/T_s.
    pub fn slope(&self, t: f64) -> f64 {
        if self.piece(t).rem_euclid(2.0) == 0.0 {
            4.0 / self.period
        } else {
            -4.0 / self.period
        }
    }

    /// The end of the piece running forward from t (the next vertex).
    pub fn next_vertex(&self, t: f64) -> f64 {
        0.5 * (self.piece(t) + 1.0) * self.period
    }
}

/// The converters' pole voltages in an evaluation of the right-hand side.
#[derive(Clone, Copy)]
enum Poles<'p> {
    /// The averaged converter: each pole applies its (clipped) reference.
    Average,
    /// Switching: per IBR and phase, whether the pole is up (+v_dc/2) or down.
    Switched(&'p [[bool; 3]]),
}

/// The EMT model of a system: its state layout and equations.
pub struct EmtModel<'a> {
    pub sys: &'a System,
    /// Each IBR's parameter-file model (`None`: an FMU inverter, co-simulated: its block is
    /// `delta` and `i_g` (abc), its terminal voltage and frequency held between
    /// communication points, [`Scratch::fmu_y`]).
    params: Vec<Option<&'a IbrModel>>,
    /// First state of each IBR block: controller states, then i_l, v_o, i_g (abc each).
    ibr_off: Vec<usize>,
    line_off: usize,
    rl_off: usize,
    cpl_off: usize,
    n: usize,
    rl_buses: Vec<usize>,
}

/// Per-evaluation scratch, so the right-hand side allocates nothing.
struct Scratch {
    inj: Vec<[f64; 3]>,
    v_bus: Vec<[f64; 3]>,
    /// Per IBR, the modulation references m = v_i/(v_dc/2) of its three poles, clipped to
    /// [−1, 1], at the last evaluation.
    m: Vec<[f64; 3]>,
    refs: Vec<Option<SeiRef>>,
    dctrl: Vec<f64>,
    /// Per FMU inverter, its outputs (v_od, v_oq, ω) at the last communication point, held
    /// until the next.
    fmu_y: Vec<[f64; 3]>,
}

impl<'a> EmtModel<'a> {
    /// Lays out the EMT state of `sys` (the detailed model; the droop-only model has no
    /// EMT form).
    pub fn new(sys: &'a System) -> crate::Result<Self> {
        if sys.fidelity == Fidelity::Droop {
            return Err(crate::Error::Input(
                "simulation.model: the droop-only model has no EMT form; use the detailed model"
                    .into(),
            ));
        }
        let params: Vec<Option<&IbrModel>> = sys.ibrs.iter().map(|i| i.model.params()).collect();
        let mut ibr_off = Vec::new();
        let mut n = 0;
        for m in &params {
            ibr_off.push(n);
            n += match m {
                Some(m) => n_control(m) + abc::LEN,
                None => 1 + 3,
            };
        }
        let line_off = n;
        n += 3 * sys.lines.len();
        let rl_buses: Vec<usize> = (0..sys.buses.len()).filter(|&b| sys.buses[b].rl).collect();
        let rl_off = n;
        n += 3 * rl_buses.len();
        let cpl_off = n;
        n += sys.cpl_buses().len();
        Ok(EmtModel {
            sys,
            params,
            ibr_off,
            line_off,
            rl_off,
            cpl_off,
            n,
            rl_buses,
        })
    }

    /// Number of EMT states.
    pub fn nstates(&self) -> usize {
        self.n
    }

    /// First abc state of IBR k's coupling-inductor current i_g.
    fn ig(&self, k: usize) -> usize {
        self.ibr_off[k]
            + match self.params[k] {
                Some(m) => n_control(m) + abc::I_G,
                None => 1,
            }
    }

    /// The carrier frequency ([`carrier`]).
    pub fn carrier(&self) -> crate::Result<f64> {
        carrier(self.sys)
    }

    /// Columns of a sample: per IBR its three-phase terminal current into the IBR `i_a, i_b,
    /// i_c` (grid side of the SEI), terminal voltage `v_a, v_b, v_c` and instantaneous power
    /// out of it `p` (W); then the d-q model's columns ([`crate::output::all_columns`])
    /// recovered from the waveforms by the Park transform at each inverter's angle (lines:
    /// at ω₀t).
    pub fn columns(&self) -> Vec<String> {
        let mut c = abc_columns(self.sys);
        c.extend(crate::output::all_columns(self.sys));
        c
    }

    fn scratch(&self) -> Scratch {
        let nb = self.sys.buses.len();
        let ni = self.sys.ibrs.len();
        Scratch {
            inj: vec![[0.0; 3]; nb],
            v_bus: vec![[0.0; 3]; nb],
            m: vec![[0.0; 3]; ni],
            refs: vec![None; ni],
            dctrl: vec![0.0; 8],
            fmu_y: vec![[0.0; 3]; ni],
        }
    }

    /// The EMT state at t = 0 from a d-q state (common frame at angle ω₀·0 = 0).
    pub fn from_dq(&self, x: &[f64]) -> Vec<f64> {
        let sys = self.sys;
        let mut e = vec![0.0; self.n];
        let abc = |dq: [f64; 2]| inv_park(0.0, dq);
        for k in 0..sys.ibrs.len() {
            let o = sys.ibr_offset(k);
            let eo = self.ibr_off[k];
            let Some(m) = self.params[k] else {
                e[eo] = x[o + crate::layout::ANGLE];
                if let Some(g) = sys.ig_index(k) {
                    let ig = abc([x[g + branch::D], x[g + branch::Q]]);
                    e[eo + 1..eo + 4].copy_from_slice(&ig);
                }
                continue;
            };
            let nc = n_control(m);
            e[eo..eo + nc].copy_from_slice(&x[o..o + nc]);
            let (c, s) = (x[o + gfm::DELTA].cos(), x[o + gfm::DELTA].sin());
            let rot = |a: f64, b: f64| [c * a - s * b, s * a + c * b];
            let f = o + nc;
            let il = abc(rot(x[f + filter::I_LD], x[f + filter::I_LQ]));
            let vo = abc(rot(x[f + filter::V_OD], x[f + filter::V_OQ]));
            let g = f + filter::LEN;
            let ig = abc([x[g + branch::D], x[g + branch::Q]]);
            let a = eo + nc;
            e[a + abc::I_L..a + abc::I_L + 3].copy_from_slice(&il);
            e[a + abc::V_O..a + abc::V_O + 3].copy_from_slice(&vo);
            e[a + abc::I_G..a + abc::I_G + 3].copy_from_slice(&ig);
        }
        for j in 0..sys.lines.len() {
            if let Some(o) = sys.line_state(j) {
                let v = abc([x[o + branch::D], x[o + branch::Q]]);
                e[self.line_off + 3 * j..self.line_off + 3 * j + 3].copy_from_slice(&v);
            }
        }
        for (c, &b) in self.rl_buses.iter().enumerate() {
            if let Some(o) = sys.rl_state(b) {
                let v = abc([x[o + branch::D], x[o + branch::Q]]);
                e[self.rl_off + 3 * c..self.rl_off + 3 * c + 3].copy_from_slice(&v);
            }
        }
        for c in 0..sys.cpl_buses().len() {
            e[self.cpl_off + c] = x[sys.cpl_offset(c)];
        }
        e
    }

    /// The flat start at host time `t0` ([`simulate`]): every parameter-file inverter at its
    /// own no-load steady state ([`crate::dynamics::block_steady_state`], else its nominal
    /// point), every frame at angle 0 at `t0` (δ = −ω₀t₀ mod 2π), every network current 0,
    /// the constant-power loads' filtered |v|² at the first inverter's V₀².
    fn flat_state(&self, t0: f64) -> Vec<f64> {
        let sys = self.sys;
        let mut e = vec![0.0; self.n];
        let delta = (-sys.omega_0 * t0).rem_euclid(std::f64::consts::TAU);
        for k in 0..sys.ibrs.len() {
            let eo = self.ibr_off[k];
            let Some(m) = self.params[k] else {
                e[eo] = delta;
                continue;
            };
            let xb = crate::dynamics::block_steady_state(m, sys.v_dc, [0.0; 2])
                .unwrap_or_else(|| crate::dynamics::nominal_block(m));
            let nc = n_control(m);
            e[eo..eo + nc].copy_from_slice(&xb[..nc]);
            e[eo] = delta;
            let abc = |dq: [f64; 2]| inv_park(0.0, dq);
            let il = abc([xb[nc + filter::I_LD], xb[nc + filter::I_LQ]]);
            let vo = abc([xb[nc + filter::V_OD], xb[nc + filter::V_OQ]]);
            let a = eo + nc;
            e[a + abc::I_L..a + abc::I_L + 3].copy_from_slice(&il);
            e[a + abc::V_O..a + abc::V_O + 3].copy_from_slice(&vo);
        }
        let v0 = sys.ibrs.first().map_or(1.0, |i| i.model.v0());
        for c in 0..sys.cpl_buses().len() {
            e[self.cpl_off + c] = v0 * v0;
        }
        e
    }

    /// Inverter k's terminal voltage and current into it in its own frame at t, without
    /// the SEI acting: the SEI references measured there (the flat start's, [`simulate`]).
    fn measured_ref(&self, k: usize, t: f64, x: &[f64], sc: &Scratch) -> SeiRef {
        let theta = self.sys.omega_0 * t + x[self.ibr_off[k]];
        let g = self.ig(k);
        let vo = match self.params[k] {
            Some(m) => {
                let a = self.ibr_off[k] + n_control(m) + abc::V_O;
                park(theta, &x[a..a + 3])
            }
            None => [sc.fmu_y[k][0], sc.fmu_y[k][1]],
        };
        let t = terminal(None, vo, park(theta, &x[g..g + 3]));
        SeiRef {
            v_hat: t.v,
            i_hat: [-t.i_out[0], -t.i_out[1]],
        }
    }

    /// The EMT states a topology resets to zero (currents of open lines, disconnected IBRs,
    /// removed R + L loads).
    fn zeroed(&self, topo: &Topology) -> Vec<usize> {
        let mut v = Vec::new();
        for (j, &c) in topo.closed.iter().enumerate() {
            if !c {
                v.extend(self.line_off + 3 * j..self.line_off + 3 * j + 3);
            }
        }
        for k in 0..self.sys.ibrs.len() {
            if !topo.connected[k] {
                let g = self.ig(k);
                v.extend(g..g + 3);
            }
        }
        for (c, &b) in self.rl_buses.iter().enumerate() {
            if topo.rl[b].is_none() {
                v.extend(self.rl_off + 3 * c..self.rl_off + 3 * c + 3);
            }
        }
        v
    }

    /// Bus voltages (abc) from KCL: v = (G·inj − B·T inj)/(G² + B²), T the −90° rotation.
    fn bus_voltages(&self, topo: &Topology, x: &[f64], sc: &mut Scratch) {
        let sys = self.sys;
        for a in sc.inj.iter_mut() {
            *a = [0.0; 3];
        }
        for (k, ibr) in sys.ibrs.iter().enumerate() {
            if topo.connected[k] {
                let g = self.ig(k);
                for p in 0..3 {
                    sc.inj[ibr.bus][p] += x[g + p];
                }
            }
        }
        for (j, l) in sys.lines.iter().enumerate() {
            if topo.closed[j] {
                let o = self.line_off + 3 * j;
                for p in 0..3 {
                    sc.inj[l.to][p] += x[o + p];
                    sc.inj[l.from][p] -= x[o + p];
                }
            }
        }
        for (c, &b) in self.rl_buses.iter().enumerate() {
            if topo.rl[b].is_some() {
                let o = self.rl_off + 3 * c;
                for p in 0..3 {
                    sc.inj[b][p] -= x[o + p];
                }
            }
        }
        let s3 = 3f64.sqrt();
        for b in 0..sys.buses.len() {
            let mut g = topo.g[b];
            let mut bs = 0.0;
            if let (Some(f), true) = (&sys.buses[b].cpl, topo.p[b] > 0.0) {
                let c = sys.cpl_buses().iter().position(|&z| z == b).unwrap_or(0);
                let vf = x[self.cpl_off + c].max(f.v_min * f.v_min);
                g += topo.p[b] / (1.5 * vf);
                bs = topo.q[b] / (1.5 * vf);
            }
            let i = sc.inj[b];
            let t = [(i[1] - i[2]) / s3, (i[2] - i[0]) / s3, (i[0] - i[1]) / s3];
            let d = g * g + bs * bs;
            for p in 0..3 {
                sc.v_bus[b][p] = (g * i[p] - bs * t[p]) / d;
            }
        }
    }

    /// ẋ at time t with the converters' poles `poles`; records the references in `sc.m`.
    fn rhs(
        &self,
        t: f64,
        topo: &Topology,
        poles: Poles<'_>,
        x: &[f64],
        dx: &mut [f64],
        sc: &mut Scratch,
    ) {
        let sys = self.sys;
        let w0 = sys.omega_0;
        for v in dx.iter_mut() {
            *v = 0.0;
        }
        self.bus_voltages(topo, x, sc);
        for (c, &b) in sys.cpl_buses().iter().enumerate() {
            if let Some(f) = &sys.buses[b].cpl {
                let v = sc.v_bus[b];
                let mag2 = 2.0 / 3.0 * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
                dx[self.cpl_off + c] = (mag2 - x[self.cpl_off + c]) / f.tau;
            }
        }
        let half = sys.v_dc / 2.0;
        for (k, ibr) in sys.ibrs.iter().enumerate() {
            let eo = self.ibr_off[k];
            let ang = Angle::new(w0 * t + x[eo]);
            let sei = match (&ibr.sei, &sc.refs[k]) {
                (Some(z), Some(r)) => Some((z, r)),
                _ => None,
            };
            let (rc, lc) = ibr.model.coupling();
            let vb = sc.v_bus[ibr.bus];
            let Some(model) = self.params[k] else {
                // FMU inverter: its voltage and frequency held; δ̇ = ω − ω₀.
                let y = sc.fmu_y[k];
                let ig_abc = &x[eo + 1..eo + 4];
                let term = terminal(sei, [y[0], y[1]], ang.park(ig_abc));
                dx[eo] = y[2] - w0;
                sc.m[k] = [0.0; 3];
                let v_grid = ang.inv_park(term.v_grid);
                if topo.connected[k] {
                    for p in 0..3 {
                        dx[eo + 1 + p] = (v_grid[p] - vb[p] - rc * ig_abc[p]) / lc;
                    }
                }
                continue;
            };
            let nc = n_control(model);
            let a = eo + nc;
            let il_abc = &x[a + abc::I_L..a + abc::I_L + 3];
            let vo_abc = &x[a + abc::V_O..a + abc::V_O + 3];
            let ig_abc = &x[a + abc::I_G..a + abc::I_G + 3];
            let il = ang.park(il_abc);
            let vo = ang.park(vo_abc);
            let ig = ang.park(ig_abc);
            let term = terminal(sei, vo, ig);
            let cmd = control(
                model,
                &x[eo..eo + nc],
                il,
                vo,
                term.i_out,
                w0,
                &mut sc.dctrl[..nc],
            );
            dx[eo..eo + nc].copy_from_slice(&sc.dctrl[..nc]);
            // Converter: pole voltages, common mode removed.
            let vref = ang.inv_park(cmd.v_i);
            sc.m[k] = vref.map(|r| (r / half).clamp(-1.0, 1.0));
            let v = match poles {
                Poles::Average => sc.m[k].map(|m| m * half),
                Poles::Switched(up) => up[k].map(|u| if u { half } else { -half }),
            };
            let cm = (v[0] + v[1] + v[2]) / 3.0;
            let pole = v.map(|z| z - cm);
            let (lf, rf, cf) = filter(model);
            let i_out = ang.inv_park(term.i_out);
            let v_grid = ang.inv_park(term.v_grid);
            for p in 0..3 {
                dx[eo + nc + p] = (pole[p] - vo_abc[p] - rf * il_abc[p]) / lf;
                dx[a + abc::V_O + p] = (il_abc[p] - i_out[p]) / cf;
                if topo.connected[k] {
                    dx[a + abc::I_G + p] = (v_grid[p] - vb[p] - rc * ig_abc[p]) / lc;
                }
            }
        }
        for (j, l) in sys.lines.iter().enumerate() {
            if topo.closed[j] {
                let o = self.line_off + 3 * j;
                let (va, vb) = (sc.v_bus[l.from], sc.v_bus[l.to]);
                for p in 0..3 {
                    dx[o + p] = (va[p] - vb[p] - l.r * x[o + p]) / l.l;
                }
            }
        }
        for (c, &b) in self.rl_buses.iter().enumerate() {
            if let Some((r, l)) = topo.rl[b] {
                let o = self.rl_off + 3 * c;
                let v = sc.v_bus[b];
                for p in 0..3 {
                    dx[o + p] = (v[p] - r * x[o + p]) / l;
                }
            }
        }
    }

    /// One output row (the columns of [`EmtModel::columns`]) at time t.
    fn row(&self, t: f64, topo: &Topology, x: &[f64], sc: &mut Scratch, mean: &[f64]) -> Vec<f64> {
        let sys = self.sys;
        let w0 = sys.omega_0;
        self.bus_voltages(topo, x, sc);
        let mut abc = Vec::new();
        let mut dq = Vec::new();
        let mut pw = Vec::new();
        for (k, ibr) in sys.ibrs.iter().enumerate() {
            let eo = self.ibr_off[k];
            let theta = w0 * t + x[eo];
            let g = self.ig(k);
            let ig_abc = &x[g..g + 3];
            let held = sc.fmu_y[k];
            let vo_abc = match self.params[k] {
                Some(m) => {
                    let a = eo + n_control(m) + abc::V_O;
                    [x[a], x[a + 1], x[a + 2]]
                }
                None => inv_park(theta, [held[0], held[1]]),
            };
            let vo = park(theta, &vo_abc);
            let ig = park(theta, ig_abc);
            let sei = match (&ibr.sei, &sc.refs[k]) {
                (Some(z), Some(r)) => Some((z, r)),
                _ => None,
            };
            let term = terminal(sei, vo, ig);
            let i_out = inv_park(theta, term.i_out);
            let p_inst: f64 = (0..3).map(|p| vo_abc[p] * i_out[p]).sum();
            abc.extend([
                -ig_abc[0], -ig_abc[1], -ig_abc[2], vo_abc[0], vo_abc[1], vo_abc[2], p_inst,
                mean[k],
            ]);
            let instantaneous = (
                1.5 * (vo[0] * ig[0] + vo[1] * ig[1]),
                1.5 * (vo[1] * ig[0] - vo[0] * ig[1]),
            );
            let (p, q, omega) = match self.params[k] {
                Some(IbrModel::Gfm(g)) => (
                    x[eo + gfm::P],
                    x[eo + gfm::Q],
                    g.omega_0 - g.mp * x[eo + gfm::P],
                ),
                Some(IbrModel::Gfl(g)) => (
                    instantaneous.0,
                    instantaneous.1,
                    x[eo + gfl::ETA] + g.kpp * vo[1] + g.omega_0,
                ),
                None => (instantaneous.0, instantaneous.1, held[2]),
            };
            dq.extend([-ig[0], -ig[1], vo[0], vo[1], p, q, omega]);
            let dot = |a: [f64; 2], b: [f64; 2]| 1.5 * (a[0] * b[0] + a[1] * b[1]);
            pw.push(dot(term.v, term.i_out));
            if ibr.sei.is_some() {
                pw.push(dot(term.v_series, term.i_g));
                pw.push(-dot(term.v, term.i_shunt));
            }
        }
        for j in 0..sys.lines.len() {
            let o = self.line_off + 3 * j;
            dq.extend(park(w0 * t, &x[o..o + 3]));
        }
        abc.extend(dq);
        abc.extend(pw);
        abc
    }

    /// The three-phase terminal currents into every IBR (3 per IBR).
    fn currents(&self, x: &[f64]) -> Vec<f64> {
        let mut v = Vec::with_capacity(3 * self.sys.ibrs.len());
        for k in 0..self.sys.ibrs.len() {
            let g = self.ig(k);
            v.extend(x[g..g + 3].iter().map(|i| -i));
        }
        v
    }
}

/// The three-phase columns of an EMT run (per IBR `i_a, i_b, i_c, v_a, v_b, v_c, p`, and
/// `i_o_mean`: |i_o| averaged over the last carrier period, which the summary's envelopes
/// and step responses read, so that the carrier ripple is not read as an oscillation).
pub fn abc_columns(sys: &System) -> Vec<String> {
    let mut c = Vec::new();
    for ibr in &sys.ibrs {
        for s in ["i_a", "i_b", "i_c", "v_a", "v_b", "v_c", "p", "i_o_mean"] {
            c.push(format!("{}.{s}", ibr.name));
        }
    }
    c
}

/// An EMT run's [`crate::output::Table`] (its rows moved out of `tr`, whose zoom windows
/// stay for the figures) and its summary, as the d-q mode's: verdicts from the d-q
/// eigenvalues, envelopes and energies from the waveforms.
pub fn summarise(
    sys: &System,
    tr: &mut EmtTrace,
) -> crate::Result<(crate::output::Summary, crate::output::Table)> {
    let table = crate::output::Table {
        columns: EmtModel::new(sys)?.columns(),
        t: tr.t.clone(),
        rows: std::mem::take(&mut tr.rows),
    };
    let mut s = crate::output::summary_of(sys, &table, tr.steps, tr.failure.clone())?;
    s.emt = Some(crate::output::EmtStats {
        step: tr.step,
        f_s: tr.f_s,
        crossings: tr.crossings,
        catch_ups: tr.catch_ups,
        evaluations: tr.evaluations,
    });
    Ok((s, table))
}

/// Zoom windows of a run: ±10 ms around each of `simulation.zoom`, by default around each
/// distinct event time and the end, clipped to [0, t_end].
pub fn zoom_windows(sys: &System) -> Vec<(f64, f64, f64)> {
    let mut centres = sys.zoom.clone().unwrap_or_else(|| {
        let mut c: Vec<f64> = sys.stage_times().into_iter().skip(1).collect();
        c.push(sys.t_end);
        c
    });
    // One window per centre, named by its millisecond: centres in one millisecond are one.
    centres.sort_by(f64::total_cmp);
    centres.dedup_by(|a, b| (*a * 1e3).round() == (*b * 1e3).round());
    centres
        .iter()
        .map(|&t| (t, (t - 0.01).max(0.0), (t + 0.01).min(sys.t_end)))
        .collect()
}

/// RK4's stability bound for a network: the largest step, 2.7/|λ|, over the eigenvalues of
/// every topology stage's linearisation as the stationary abc frame sees them (|λ| + ω₀: the
/// d-q eigenvalues shifted by ±jω₀). RK4's stability region reaches 2.78 on the negative real
/// axis and 2.83 on the imaginary one; 2.7 stays inside both.
#[derive(Clone, Copy, Debug)]
pub struct StabilityBound {
    pub step: f64,
    /// The fastest |λ| (1/s) and the stage start where it occurs.
    pub lambda: f64,
    pub t: f64,
}

/// The [`StabilityBound`] of a system (one eigenanalysis per topology stage).
pub fn stability_bound(sys: &System) -> crate::Result<StabilityBound> {
    let mut worst = (0.0f64, 0.0);
    for t in sys.stage_times() {
        let a = crate::analysis::analyse(sys, t)?;
        for m in &a.eigenvalues {
            let l = m.re.hypot(m.im) + sys.omega_0;
            if l > worst.0 {
                worst = (l, t);
            }
        }
    }
    Ok(StabilityBound {
        step: 2.7 / worst.0.max(1.0),
        lambda: worst.0,
        t: worst.1,
    })
}

/// The carrier frequency: the first parameter file's `fs` (they must agree), else 8 kHz.
pub fn carrier(sys: &System) -> crate::Result<f64> {
    let mut fs = None;
    for ibr in &sys.ibrs {
        if let Some(IbrModel::Gfm(p)) = ibr.model.params() {
            if let Some(f) = p.fs {
                match fs {
                    Some(g) if g != f => {
                        return Err(crate::Error::Input(format!(
                            "{}: fs = {f} Hz differs from another inverter's {g} Hz; one carrier frequency per run",
                            ibr.name
                        )))
                    }
                    _ => fs = Some(f),
                }
            }
        }
    }
    Ok(fs.unwrap_or(DEFAULT_FS))
}

/// The integration step of an EMT run: `requested`, refused above RK4's stability bound for
/// the network; by default T_s/20, or the largest T_s/(20k) within the bound (a flat-start
/// run: [`flat_step`]).
pub fn step(sys: &System, requested: Option<f64>) -> crate::Result<f64> {
    if sys.flat_start() {
        return flat_step(sys, requested);
    }
    let period = 1.0 / carrier(sys)?;
    let bound = stability_bound(sys)?;
    match requested {
        Some(h) if h > bound.step => Err(crate::Error::Computation(format!(
            "EMT: --step {h} s exceeds RK4's stability bound for this network, {:.3e} s = 2.7/|λ| with |λ| = {:.4e}/s (its fastest mode, at t = {} s, seen in the stationary frame); use a smaller step",
            bound.step, bound.lambda, bound.t
        ))),
        Some(h) => Ok(h),
        None => {
            let k = (period / 20.0 / bound.step).ceil().max(1.0);
            let h = period / (20.0 * k);
            if h.is_finite() && h > 0.0 {
                Ok(h)
            } else {
                Err(crate::Error::Computation(format!(
                    "EMT: no step is within RK4's stability bound ({:.3e} s)",
                    bound.step
                )))
            }
        }
    }
}

/// |i_o| of every inverter averaged over the last carrier period T_s, from the running
/// trapezoidal integral of |i_o| = √(⅔(i_a² + i_b² + i_c²)) (exact for the zero-sum currents
/// of a three-wire network) over the integration steps. A window of one carrier period
/// attenuates the carrier group (f_s ± 2f₀ in abc, near f_s in d-q) about fifty-fold; before
/// t = T_s the window is [0, t].
struct CarrierMean {
    period: f64,
    /// The integral up to `t` and |i_o| at `t`, per IBR.
    t: f64,
    acc: Vec<f64>,
    last: Vec<f64>,
    /// (time, integral) at earlier step ends, covering at least the last period.
    history: std::collections::VecDeque<(f64, Vec<f64>)>,
}

impl CarrierMean {
    fn new(period: f64, currents: &[f64]) -> Self {
        let mut m = Self {
            period,
            t: 0.0,
            acc: vec![0.0; currents.len() / 3],
            last: Vec::new(),
            history: std::collections::VecDeque::new(),
        };
        m.last = Self::magnitudes(currents);
        m.history.push_back((0.0, m.acc.clone()));
        m
    }

    fn magnitudes(currents: &[f64]) -> Vec<f64> {
        currents
            .chunks(3)
            .map(|c| (2.0 / 3.0 * (c[0] * c[0] + c[1] * c[1] + c[2] * c[2])).sqrt())
            .collect()
    }

    /// Extends the integral to the step end t1 with the currents there.
    fn advance(&mut self, t1: f64, currents: &[f64]) {
        let now = Self::magnitudes(currents);
        let dt = t1 - self.t;
        for ((a, l), n) in self.acc.iter_mut().zip(&self.last).zip(&now) {
            *a += 0.5 * dt * (l + n);
        }
        self.t = t1;
        self.last = now;
        self.history.push_back((t1, self.acc.clone()));
        while self.history.len() > 2 && self.history[1].0 <= t1 - self.period {
            self.history.pop_front();
        }
    }

    /// The means over [t − T_s, t] at the current time t.
    fn means(&self) -> Vec<f64> {
        let start = (self.t - self.period).max(0.0);
        let width = self.t - start;
        if width <= 0.0 {
            return self.last.clone();
        }
        // The integral at `start`, interpolated between the history entries around it.
        let i = self.history.iter().rposition(|h| h.0 <= start).unwrap_or(0);
        let (ta, a) = &self.history[i];
        let at_start: Vec<f64> = match self.history.get(i + 1) {
            Some((tb, b)) if *tb > *ta => {
                let w = ((start - ta) / (tb - ta)).clamp(0.0, 1.0);
                a.iter().zip(b).map(|(x, y)| x + w * (y - x)).collect()
            }
            _ => a.clone(),
        };
        self.acc
            .iter()
            .zip(&at_start)
            .map(|(x, y)| (x - y) / width)
            .collect()
    }
}

/// The classical fourth-order Runge–Kutta step's buffers.
struct Rk4 {
    k1: Vec<f64>,
    k2: Vec<f64>,
    k3: Vec<f64>,
    k4: Vec<f64>,
    xs: Vec<f64>,
    /// The state at the step's end.
    x1: Vec<f64>,
    /// ẋ at a probe of the step's end (switching-instant location).
    probe: Vec<f64>,
}

impl Rk4 {
    fn new(n: usize) -> Self {
        let z = vec![0.0; n];
        Self {
            k1: z.clone(),
            k2: z.clone(),
            k3: z.clone(),
            k4: z.clone(),
            xs: z.clone(),
            x1: z.clone(),
            probe: z,
        }
    }
}

/// A switching instant predicted inside a step: its time and the pole.
#[derive(Clone, Copy, Debug)]
struct Crossing {
    t: f64,
    ibr: usize,
    phase: usize,
}

/// Sine-triangle PWM by natural sampling, its switching instants located: a pole is up
/// while its reference m exceeds the carrier c, and switches where g = m − c crosses zero,
/// down on the carrier's rising pieces and up on its falling ones. Between instants the
/// poles are constant and the circuit smooth, so the integrator keeps its order; the step
/// ends at each instant, found from g's linear prediction (m's slope from the previous
/// steps, the carrier's exact) and refined by the secant method on the integrated state to
/// |g| ≤ [`Pwm::TOL`].
struct Pwm {
    /// Which IBRs have a converter here (an FMU inverter's is inside its black box).
    converters: Vec<bool>,
    up: Vec<[bool; 3]>,
    /// g = m − c per pole at the current step's start.
    g: Vec<[f64; 3]>,
    /// dm/dt per pole, from two step starts at least a quarter step apart (0 after an event).
    m_dot: Vec<[f64; 3]>,
    /// m at the current and at an earlier step start, with their times.
    now: Option<(f64, Vec<[f64; 3]>)>,
    before: Option<(f64, Vec<[f64; 3]>)>,
    started: bool,
}

impl Pwm {
    /// |g| at a located switching instant: 1e-9 of the carrier's half range, a timing error
    /// of 1e-9·T_s/4.
    const TOL: f64 = 1e-9;

    fn new(converters: Vec<bool>) -> Self {
        let n_ibr = converters.len();
        Self {
            converters,
            up: vec![[true; 3]; n_ibr],
            g: vec![[0.0; 3]; n_ibr],
            m_dot: vec![[0.0; 3]; n_ibr],
            now: None,
            before: None,
            started: false,
        }
    }

    /// At an event the references may jump: forget their slope.
    fn new_segment(&mut self) {
        self.now = None;
        self.before = None;
    }

    /// Records the references `m` at a step's start t.
    fn observe(&mut self, t: f64, m: &[[f64; 3]], h: f64) {
        if let Some((tn, _)) = &self.now {
            if t - tn >= 0.25 * h {
                self.before = self.now.take();
            }
        }
        self.now = Some((t, m.to_vec()));
        for (k, mk) in m.iter().enumerate() {
            self.m_dot[k] = match &self.before {
                Some((tb, mb)) if t > *tb => [0, 1, 2].map(|p| (mk[p] - mb[k][p]) / (t - tb)),
                _ => [0.0; 3],
            };
        }
    }

    /// Whether a pole may switch on the carrier piece from t: on a rising piece an up pole
    /// (down at g ≤ 0), on a falling piece a down pole (up at g ≥ 0); so each pole switches
    /// at most once per piece, as a comparator with a latched output does, and a reference
    /// steeper than the carrier cannot make it chatter.
    fn may_switch(&self, k: usize, p: usize, rising: bool) -> bool {
        self.converters[k] && self.up[k][p] == rising
    }

    /// How far a switchable pole is from its switching instant: g for an up pole, −g for a
    /// down one (it switches where this reaches zero).
    fn distance(&self, k: usize, p: usize, g: f64) -> f64 {
        if self.up[k][p] {
            g
        } else {
            -g
        }
    }

    /// Sets g at t; at the run's start, every pole to its side of the carrier; after that,
    /// switches a switchable pole found at or past its instant (a jump at an event, or m at a
    /// clip meeting the carrier's vertex). Returns whether any pole switched here.
    fn init_or_catch_up(&mut self, t: f64, c: &Carrier) -> bool {
        let Some((_, m)) = &self.now else {
            return false;
        };
        let (c0, rising) = (c.value(t), c.slope(t) > 0.0);
        let mut any = false;
        for (k, mk) in m.iter().enumerate() {
            for (p, &mp) in mk.iter().enumerate() {
                let g = mp - c0;
                self.g[k][p] = g;
                if !self.started {
                    self.up[k][p] = g > 0.0;
                } else if self.may_switch(k, p, rising) && self.distance(k, p, g) <= 0.0 {
                    self.up[k][p] = !self.up[k][p];
                    any = true;
                }
            }
        }
        self.started = true;
        any
    }

    /// The first switching instant predicted in (t, t1) on the carrier piece from t, from g's
    /// linear prediction.
    fn first_crossing(&self, t: f64, t1: f64, c: &Carrier) -> Option<Crossing> {
        let dc = c.slope(t);
        let mut first: Option<Crossing> = None;
        for (k, gk) in self.g.iter().enumerate() {
            for (p, &g) in gk.iter().enumerate() {
                if !self.may_switch(k, p, dc > 0.0) {
                    continue;
                }
                let d = self.distance(k, p, g);
                let d_dot = self.distance(k, p, self.m_dot[k][p] - dc);
                if d_dot >= 0.0 {
                    continue;
                }
                let tc = t + d.max(0.0) / -d_dot;
                if tc > t && tc < t1 && first.is_none_or(|f| tc < f.t) {
                    first = Some(Crossing {
                        t: tc,
                        ibr: k,
                        phase: p,
                    });
                }
            }
        }
        first
    }
}

/// One topology stage of a run: the model, the topology and the SEI references in time.
struct Stage<'m, 'a> {
    model: &'m EmtModel<'a>,
    topo: &'m Topology,
    set_refs: &'m dyn Fn(&mut Scratch, f64),
    evaluations: std::cell::Cell<usize>,
}

impl Stage<'_, '_> {
    /// ẋ at (t, x).
    fn eval(&self, t: f64, poles: Poles<'_>, x: &[f64], dx: &mut [f64], sc: &mut Scratch) {
        self.evaluations.set(self.evaluations.get() + 1);
        (self.set_refs)(sc, t);
        self.model.rhs(t, self.topo, poles, x, dx, sc);
    }

    /// The RK4 step from (t, x) to t1 into `rk.x1`, with `rk.k1` = ẋ(t, x) given.
    fn step(&self, rk: &mut Rk4, t: f64, t1: f64, poles: Poles<'_>, x: &[f64], sc: &mut Scratch) {
        let dt = t1 - t;
        let tm = t + 0.5 * dt;
        // xs = x + a·k
        let stage = |xs: &mut [f64], a: f64, k: &[f64]| {
            for ((s, xi), ki) in xs.iter_mut().zip(x).zip(k) {
                *s = xi + a * ki;
            }
        };
        stage(&mut rk.xs, 0.5 * dt, &rk.k1);
        self.eval(tm, poles, &rk.xs, &mut rk.k2, sc);
        stage(&mut rk.xs, 0.5 * dt, &rk.k2);
        self.eval(tm, poles, &rk.xs, &mut rk.k3, sc);
        stage(&mut rk.xs, dt, &rk.k3);
        self.eval(t1, poles, &rk.xs, &mut rk.k4, sc);
        for (i, out) in rk.x1.iter_mut().enumerate() {
            *out = x[i] + dt / 6.0 * (rk.k1[i] + 2.0 * rk.k2[i] + 2.0 * rk.k3[i] + rk.k4[i]);
        }
    }

    /// One step of the switching converter from (t, x) towards t1 (at most the carrier's
    /// next vertex), ending at the first switching instant if there is one; the state at its
    /// end in `rk.x1`. `k1_ready`: `rk.k1` already holds ẋ(t, x) for the poles as they are
    /// (the previous step's last evaluation). Returns the step's end.
    #[allow(clippy::too_many_arguments)]
    fn switching_step(
        &self,
        rk: &mut Rk4,
        pwm: &mut Pwm,
        carrier: &Carrier,
        (t, t1, h): (f64, f64, f64),
        x: &[f64],
        sc: &mut Scratch,
        k1_ready: &mut bool,
        tr: &mut EmtTrace,
    ) -> f64 {
        // The references do not depend on the poles: one evaluation gives m(t) and ẋ(t),
        // again only where a pole is switched here.
        if !*k1_ready {
            self.eval(t, Poles::Switched(&pwm.up), x, &mut rk.k1, sc);
        }
        pwm.observe(t, &sc.m, h);
        let started = pwm.started;
        if pwm.init_or_catch_up(t, carrier) || !started {
            tr.catch_ups += usize::from(started);
            self.eval(t, Poles::Switched(&pwm.up), x, &mut rk.k1, sc);
        }
        let (tc, switched) = self.advance(rk, pwm, carrier, t, t1, x, sc);
        match switched {
            Some((k, p)) => {
                pwm.up[k][p] = !pwm.up[k][p];
                tr.crossings += 1;
                *k1_ready = false;
            }
            None => {
                std::mem::swap(&mut rk.k1, &mut rk.probe);
                *k1_ready = true;
            }
        }
        tc
    }

    /// Steps from (t, x) towards t1 and ends the step at the first switching instant in
    /// (t, t1], if there is one. The instant predicted from g's slopes is stepped to; at the
    /// step's end every pole's g is checked; the earliest pole past its crossing (by more than
    /// [`Pwm::TOL`], its time interpolated) becomes the target, and the secant method refines
    /// the target's instant until |g| ≤ [`Pwm::TOL`] with no pole past (at most 16 steps).
    /// Returns the step's end, with its state in `rk.x1` and ẋ there (for the poles
    /// unchanged) in `rk.probe`, and the pole that switches there.
    #[allow(clippy::too_many_arguments)]
    fn advance(
        &self,
        rk: &mut Rk4,
        pwm: &Pwm,
        carrier: &Carrier,
        t: f64,
        t1: f64,
        x: &[f64],
        sc: &mut Scratch,
    ) -> (f64, Option<(usize, usize)>) {
        let poles = Poles::Switched(&pwm.up);
        let (c0, dc) = (carrier.value(t), carrier.slope(t));
        let first = pwm.first_crossing(t, t1, carrier);
        let mut target = first.map(|c| (c.ibr, c.phase));
        let mut tc = first.map_or(t1, |c| c.t);
        for _ in 0..16 {
            self.step(rk, t, tc, poles, x, sc);
            let mut probe = std::mem::take(&mut rk.probe);
            self.eval(tc, poles, &rk.x1, &mut probe, sc);
            rk.probe = probe;
            let c1 = c0 + dc * (tc - t);
            // The earliest switchable pole past its instant at tc, and the target's g.
            let rising = dc > 0.0;
            let mut past: Option<(f64, usize, usize)> = None;
            let mut g_target = 0.0;
            for (k, mk) in sc.m.iter().enumerate() {
                for (p, &mp) in mk.iter().enumerate() {
                    let (g0, g1) = (pwm.g[k][p], mp - c1);
                    if target == Some((k, p)) {
                        g_target = g1;
                    }
                    if pwm.may_switch(k, p, rising) && pwm.distance(k, p, g1) < -Pwm::TOL {
                        let ti = t + (tc - t) * (g0 / (g0 - g1)).clamp(0.0, 1.0);
                        if past.is_none_or(|q| ti < q.0) {
                            past = Some((ti, k, p));
                        }
                    }
                }
            }
            match (past, target) {
                (Some((ti, k, p)), _) => {
                    target = Some((k, p));
                    tc = if ti > t { ti } else { t + 0.5 * (tc - t) };
                }
                (None, None) => return (tc, None),
                (None, Some((k, p))) => {
                    if g_target.abs() <= Pwm::TOL {
                        return (tc, target);
                    }
                    // Not reached yet: the secant from the step's start.
                    let g0 = pwm.g[k][p];
                    let next = t + (tc - t) * g0 / (g0 - g_target);
                    if next.is_nan() || next <= tc {
                        return (tc, target);
                    }
                    if next >= t1 {
                        target = None;
                        tc = t1;
                    } else {
                        tc = next;
                    }
                }
            }
        }
        (tc, target)
    }
}

/// The co-simulated FMU inverters of a run and their communication grid.
///
/// ## Coupling
/// Jacobi (parallel) coupling at communication points t_n = nH (and every event): at t_n
/// each FMU gets its input current u_n = −i_out (into the inverter, in its frame θ = ω₀t +
/// δ, after the SEI law) from the host's state and steps to t_{n+1} with u_n held, while the
/// host integrates the network over the same interval with the FMU's outputs y_n = (v_od,
/// v_oq, ω) at t_n held **in the inverter's rotating frame**: v_o^abc(t) is the inverse Park
/// transform of the held v_odq at θ(t), and δ̇ = ω_n − ω₀, so a steady state is exact for
/// any H and the coupling error is first order in H in transients only. At t_{n+1} the
/// FMU's new outputs take over. The FMUs step in parallel: every request is written
/// before any reply is read, and each FMU runs in its own worker process.
///
/// ## The three-phase port
/// The FMU gets u_n as i_abc = Park⁻¹(θ(t_n), u_n), which it holds in the stationary frame
/// over the step (the host cannot tell it otherwise: an error of order ω₀H in the phase of
/// its input, first order in H like the rest); its v_abc at t_{n+1} is taken into the
/// host's frame there, (v_d, v_q) = Park(θ(t_{n+1}), v_abc), and held as on the d-q port.
/// The host's frame follows the FMU's through its `omega` output (δ̇ = ω − ω₀, both at
/// angle 0 when the FMU starts), so the SEI law and the held voltage are in the inverter's
/// own frame, as on the d-q port.
///
/// ## Start
/// From the d-q equilibrium: each FMU is initialised with its operating-point current and
/// stepped [`FMU_WARM_UP`] seconds with it held (1 ms communication steps), so that the
/// states it hides settle where the d-q model's copy of it is (the host cannot set them);
/// its outputs must then match the d-q equilibrium's to 1e-6 relative, or the run is
/// refused. The FMU's clock is the host's plus [`FMU_WARM_UP`]. From the flat start
/// ([`simulate`]): each FMU is initialised at zero current when the warm-up begins, its
/// clock the host's plus the warm-up.
struct CoSim {
    blocks: Vec<(usize, sei_fmi::block::CoSimBlock)>,
    /// Per block, the host's PLL of a three-phase FMU without `omega` ([`crate::host_pll`]).
    plls: Vec<Option<crate::host_pll::HostPll>>,
    step: f64,
    /// The FMU's time minus the host's (s).
    clock: f64,
    /// The next communication point (s, host time).
    next: f64,
    /// The outputs at `next` (the FMU's own: its port's), from the step in flight.
    pending: Option<Vec<Vec<f64>>>,
}

/// The FMU outputs `y` of inverter k's port at host time `t` as held by the host,
/// (v_d, v_q, ω) in the host's frame at angle `theta` (see [`CoSim`]); ω from the FMU, or
/// from `pll` updated here where the FMU has no `omega`.
fn held_outputs(
    b: &sei_fmi::block::CoSimBlock,
    theta: f64,
    y: &[f64],
    pll: Option<&mut crate::host_pll::HostPll>,
    t: f64,
) -> [f64; 3] {
    match b.port {
        sei_fmi::port::Port::Dq => [y[0], y[1], y[2]],
        sei_fmi::port::Port::Abc => {
            let v = park(theta, &y[..3]);
            let w = match pll {
                Some(p) => p.update(t, v),
                None => y[3],
            };
            [v[0], v[1], w]
        }
    }
}

/// The communication step of a run's FMU inverters: `step`, else [`DEFAULT_FMU_STEP`].
fn fmu_step(step: Option<f64>) -> crate::Result<f64> {
    let step = step.unwrap_or(DEFAULT_FMU_STEP);
    if !(1e-7..=1e-2).contains(&step) {
        return Err(crate::Error::Usage(format!(
            "--fmu-step: {step} s is outside [1e-7, 1e-2] s"
        )));
    }
    Ok(step)
}

/// An FMU error of inverter k, with its exit class kept.
fn fmu_start_error(sys: &System, k: usize, e: sei_fmi::FmiError) -> crate::Error {
    let name = sei_io::text::line(&sys.ibrs[k].name).into_owned();
    let m = format!("IBR {name} (ibrs[{k}].fmu): {e}");
    match e.exit() {
        sei_io::Exit::Input => crate::Error::Input(m),
        _ => crate::Error::Computation(m),
    }
}

/// Where a run's FMU inverters start ([`CoSim::start`]).
#[derive(Clone, Copy)]
enum Start<'a> {
    /// At the d-q equilibrium `x_dq` with the SEI references `refs` (d-q FMUs only).
    Equilibrium {
        x_dq: &'a [f64],
        refs: &'a [Option<SeiRef>],
    },
    /// The flat start at host time `t0` < 0: every FMU initialised at zero current, its
    /// frame at angle 0.
    Flat { t0: f64 },
}

impl CoSim {
    fn fmus(sys: &System) -> Vec<(usize, &crate::fmu_ibr::FmuIbr)> {
        sys.ibrs
            .iter()
            .enumerate()
            .filter_map(|(k, i)| i.model.fmu().map(|f| (k, f)))
            .collect()
    }

    /// The FMU inverters started as `from` says (`None` without FMU inverters).
    fn start(
        sys: &System,
        from: Start<'_>,
        step: Option<f64>,
        sc: &mut Scratch,
    ) -> crate::Result<Option<CoSim>> {
        let fmus = Self::fmus(sys);
        if fmus.is_empty() {
            return Ok(None);
        }
        let step = fmu_step(step)?;
        let mut blocks = Vec::new();
        let mut plls = Vec::new();
        for (k, f) in fmus {
            let fail = |e| fmu_start_error(sys, k, e);
            let (b, pll) = match from {
                Start::Equilibrium { x_dq, refs } => {
                    let (b, y) = Self::warm(sys, k, f, x_dq, refs)?;
                    sc.fmu_y[k] = y;
                    (b, None)
                }
                Start::Flat { t0 } => {
                    let mut b = f.cosim(&vec![0.0; f.port_inputs()]).map_err(fail)?;
                    let y = b.outputs().map_err(fail)?;
                    let mut pll = (!b.has_omega).then(|| crate::host_pll::HostPll::new(f.y0[2]));
                    sc.fmu_y[k] = held_outputs(&b, 0.0, &y, pll.as_mut(), t0);
                    (b, pll)
                }
            };
            blocks.push((k, b));
            plls.push(pll);
        }
        let (clock, next) = match from {
            Start::Equilibrium { .. } => (FMU_WARM_UP, 0.0),
            Start::Flat { t0 } => (-t0, t0),
        };
        Ok(Some(CoSim {
            blocks,
            plls,
            step,
            clock,
            next,
            pending: None,
        }))
    }

    /// FMU k (a d-q port) initialised with its operating-point current from the d-q
    /// equilibrium `x_dq` and stepped [`FMU_WARM_UP`] s with it; refused unless its outputs
    /// then are the equilibrium's.
    fn warm(
        sys: &System,
        k: usize,
        f: &crate::fmu_ibr::FmuIbr,
        x_dq: &[f64],
        refs: &[Option<SeiRef>],
    ) -> crate::Result<(sei_fmi::block::CoSimBlock, [f64; 3])> {
        let fail = |e| fmu_start_error(sys, k, e);
        let name = sei_io::text::line(&sys.ibrs[k].name).into_owned();
        let net = sys.network(&sys.topology_at(0.0), x_dq);
        let o = sys.ibr_offset(k);
        let y_eq = f.outputs(&x_dq[o + 1..o + 1 + f.n()]);
        let term = sys.terminal_at(k, x_dq, &net, refs);
        let u = [-term.i_out[0], -term.i_out[1]];
        let mut b = f.cosim(&u).map_err(fail)?;
        let dt = 1e-3;
        let mut y = b.outputs().map_err(fail)?;
        let steps = (FMU_WARM_UP / dt).round() as usize;
        for i in 0..steps {
            y = b.step(i as f64 * dt, dt, &u).map_err(fail)?;
        }
        let dv = (y[0] - y_eq[0]).hypot(y[1] - y_eq[1]);
        let dw = (y[2] - y_eq[2]).abs();
        if !(dv <= 1e-6 * y_eq[0].hypot(y_eq[1]) && dw <= 1e-6 * y_eq[2].abs()) {
            return Err(crate::Error::Computation(format!(
                "IBR {name} (ibrs[{k}].fmu): co-simulated {FMU_WARM_UP} s at its operating-point current, the FMU does not reach the d-q equilibrium: v_odq off by {dv:.3e} V, ω by {dw:.3e} rad/s (its co-simulation and model-exchange interfaces disagree, or its steady state is not unique)"
            )));
        }
        Ok((b, [y[0], y[1], y[2]]))
    }

    /// At t: whether t is a communication point; if it is, the outputs of the step that ends
    /// here are held from now on (in each inverter's frame at t, from the state `x`).
    fn arrive(&mut self, model: &EmtModel, t: f64, x: &[f64], sc: &mut Scratch) -> bool {
        if t < self.next - 1e-12 {
            return false;
        }
        if let Some(ys) = self.pending.take() {
            for (((k, b), y), pll) in self.blocks.iter().zip(ys).zip(&mut self.plls) {
                let theta = model.sys.omega_0 * t + x[model.ibr_off[*k]];
                sc.fmu_y[*k] = held_outputs(b, theta, &y, pll.as_mut(), t);
            }
        }
        true
    }

    /// At communication point t (before the segment end tb): every FMU steps to the next
    /// point with its current input, in parallel. `h`: the integration step.
    #[allow(clippy::too_many_arguments)]
    fn depart(
        &mut self,
        model: &EmtModel,
        t: f64,
        tb: f64,
        h: f64,
        x: &[f64],
        sc: &mut Scratch,
    ) -> Result<(), String> {
        let sys = model.sys;
        let mut end = ((t / self.step).floor() + 1.0) * self.step;
        if end - t < 1e-3 * h {
            end += self.step;
        }
        if end > tb - 1e-3 * h {
            end = tb;
        }
        let inputs: Vec<Vec<f64>> = self
            .blocks
            .iter()
            .map(|(k, b)| {
                let eo = model.ibr_off[*k];
                let theta = sys.omega_0 * t + x[eo];
                let ig = park(theta, &x[eo + 1..eo + 4]);
                let sei = match (&sys.ibrs[*k].sei, &sc.refs[*k]) {
                    (Some(z), Some(r)) => Some((z, r)),
                    _ => None,
                };
                let y = sc.fmu_y[*k];
                let term = terminal(sei, [y[0], y[1]], ig);
                let u = [-term.i_out[0], -term.i_out[1]];
                match b.port {
                    sei_fmi::port::Port::Dq => u.to_vec(),
                    sei_fmi::port::Port::Abc => inv_park(theta, u).to_vec(),
                }
            })
            .collect();
        let (t_fmu, hc) = (self.clock + t, end - t);
        let name = |k: usize, e: sei_fmi::FmiError| {
            format!(
                "IBR {} (ibrs[{k}].fmu) at t = {t:.6} s: {e}",
                sei_io::text::line(&sys.ibrs[k].name)
            )
        };
        // Every request first, then every reply: the FMUs step at once, each in its worker.
        let mut sent = Vec::with_capacity(self.blocks.len());
        for ((k, b), u) in self.blocks.iter_mut().zip(&inputs) {
            sent.push(b.step_send(t_fmu, hc, u).map_err(|e| name(*k, e))?);
        }
        let ys: Vec<Result<Vec<f64>, String>> = self
            .blocks
            .iter_mut()
            .zip(sent)
            .map(|((k, b), s)| b.step_receive(s, t_fmu + hc).map_err(|e| name(*k, e)))
            .collect();
        self.pending = Some(ys.into_iter().collect::<Result<Vec<_>, _>>()?);
        self.next = end;
        Ok(())
    }
}

/// The span before the warm-up's end over which the flat start must have settled (s; a
/// third of the warm-up if that is shorter).
pub const SETTLE_SPAN: f64 = 0.1;

/// How settled the flat start must be: every inverter's frame-independent terminal
/// quantities (|i_o|, |v_o|, P, Q, ω) change over [`SETTLE_SPAN`] by at most this,
/// relative to the largest of their kind (A, V, W and var together, rad/s to ω₀).
pub const SETTLE_TOL: f64 = 1e-6;

/// Default warm-up of the flat start (s; a scenario's `simulation.warm_up`).
pub const DEFAULT_WARM_UP: f64 = 1.0;

/// The integration step of a flat-start run: `requested`, else T_s/20. RK4's stability bound
/// ([`step`]) needs every stage's d-q eigenvalues, which an FMU without a d-q model does not have; a
/// step beyond it shows as a state that stops being finite, which stops the run.
fn flat_step(sys: &System, requested: Option<f64>) -> crate::Result<f64> {
    Ok(requested.unwrap_or(1.0 / (20.0 * carrier(sys)?)))
}

/// The largest change of every inverter's frame-independent terminal quantities (|i_o|,
/// |v_o|, P, Q, ω) between two rows, relative to the largest of their kind (A, V, W and var
/// together, rad/s to ω₀), and where it is (inverter, quantity).
fn largest_change(sys: &System, before: &[f64], after: &[f64]) -> (f64, usize, &'static str) {
    let n = sys.ibrs.len();
    let off = 8 * n;
    // The d-q columns of a row, per IBR: i_od, i_oq, v_od, v_oq, p, q, ω.
    let quantities = |row: &[f64], k: usize| {
        let c = &row[off + 7 * k..off + 7 * k + 7];
        [c[0].hypot(c[1]), c[2].hypot(c[3]), c[4], c[5], c[6]]
    };
    const NAMES: [&str; 5] = ["|i_o|", "|v_o|", "p", "q", "omega"];
    const KIND: [usize; 5] = [0, 1, 2, 2, 3];
    let mut scale = [1e-9f64, 1e-9, 1e-9, sys.omega_0];
    for k in 0..n {
        for (j, v) in quantities(after, k).iter().enumerate() {
            if KIND[j] < 3 {
                scale[KIND[j]] = scale[KIND[j]].max(v.abs());
            }
        }
    }
    let mut worst = (0.0f64, 0usize, NAMES[0]);
    for k in 0..n {
        let (a, b) = (quantities(before, k), quantities(after, k));
        for j in 0..5 {
            let r = (b[j] - a[j]).abs() / scale[KIND[j]];
            if !(r <= worst.0) {
                worst = (r, k, NAMES[j]);
            }
        }
    }
    worst
}

/// The flat start's settling check on rows at −2Δ, −Δ and 0 ([`SETTLE_SPAN`] = Δ): the
/// last span's change within [`SETTLE_TOL`]; else why not, naming the worst: still
/// settling (raise the warm-up), or not settling at all (the last span's change not 10 %
/// below the one before: the t = 0 topology unstable without its SEIs, or a floor of the
/// co-simulation's own error).
fn settled(sys: &System, rows: &[Vec<f64>; 3], span: f64) -> Result<(), String> {
    let (d1, _, _) = largest_change(sys, &rows[0], &rows[1]);
    let (d2, k, what) = largest_change(sys, &rows[1], &rows[2]);
    if d2 <= SETTLE_TOL {
        return Ok(());
    }
    let name = sei_io::text::line(&sys.ibrs[k].name);
    let head = format!(
        "simulation.warm_up: the flat start has not settled by t = 0: over the last {span} s of the {} s warm-up, {name}'s {what} changed by {d2:.2e} of its kind's largest value (at most {SETTLE_TOL:e})",
        sys.warm_up
    );
    Err(if d2 < 0.9 * d1 {
        format!("{head}, and it is still settling: raise simulation.warm_up")
    } else {
        format!("{head}, no less than over the {span} s before ({d1:.2e}): it does not seem to settle. The t = 0 topology may be unstable without its SEIs (they act from t = 0 only), or the co-simulation's own error lies above the tolerance (a smaller --fmu-step lowers it)")
    })
}

/// Runs the EMT model of `sys` to t_end: from its t = 0 equilibrium, or, when an inverter
/// is an FMU without a d-q model (three-phase, or co-simulation only), from the **flat start**: every inverter at
/// its own no-load steady state with its frame at angle 0 and every network current zero
/// at t = −`simulation.warm_up`, integrated in the t = 0 topology with the SEIs not acting,
/// then checked settled ([`SETTLE_TOL`] over [`SETTLE_SPAN`]) or refused. Each SEI of a
/// flat-start run takes as references the terminal voltage and current it measures when it
/// arms (the d-q equilibrium's, once settled).
pub fn simulate(
    sys: &System,
    opts: &EmtOptions,
    progress: &mut crate::sim::Progress,
) -> crate::Result<EmtTrace> {
    let model = EmtModel::new(sys)?;
    let f_s = model.carrier()?;
    let period = 1.0 / f_s;
    let flat = sys.flat_start();
    let h = step(sys, opts.step)?;
    if !(h > 0.0 && h.is_finite() && opts.output_step > 0.0) {
        return Err(crate::Error::Computation(
            "EMT: the step and the output step must be positive".into(),
        ));
    }
    if opts.output_step < h {
        return Err(crate::Error::Usage(format!(
            "the output step {} s (--output-step, or the scenario's simulation.output_step) is shorter than the EMT integration step {h} s: raise it or lower --step",
            opts.output_step
        )));
    }
    let n = model.nstates();
    let mut sc = model.scratch();
    let t0 = if flat { -sys.warm_up } else { 0.0 };
    let (mut x, sei, mut cosim) = if flat {
        let c = CoSim::start(sys, Start::Flat { t0 }, opts.fmu_step, &mut sc)?;
        (model.flat_state(t0), None, c)
    } else {
        let eq0 = solve(sys, &sys.topology_at(0.0), &sei_refs(sys, 0.0)?)
            .map_err(|e| e.context("initial equilibrium"))?;
        let sei = crate::analysis::SeiRefs::of(sys)?;
        let refs = sei.at(sys, 0.0);
        let from = Start::Equilibrium {
            x_dq: &eq0.x,
            refs: &refs,
        };
        let c = CoSim::start(sys, from, opts.fmu_step, &mut sc)?;
        (model.from_dq(&eq0.x), Some(sei), c)
    };
    if flat && opts.converter == Converter::Switching && model.params.iter().any(|m| m.is_some()) {
        return Err(crate::Error::Usage(
            "--converter: a flat start with parameter-file inverters needs the averaged converter (--converter average): its settling check compares the state over the warm-up's last spans, which the PWM ripple, not periodic at the droop's frequency, never lets agree".into(),
        ));
    }
    // The flat start's SEI references, measured as each SEI arms.
    let mut measured: Vec<Option<SeiRef>> = vec![None; sys.ibrs.len()];
    let span = SETTLE_SPAN.min(sys.warm_up / 3.0);
    let settle_points = [-2.0 * span, -span, 0.0];
    let mut settle_rows: Vec<Vec<f64>> = Vec::new();
    let mut bounds = crate::sim::boundaries(sys);
    if flat {
        bounds.insert(0, t0);
    }
    // Sensor noise as in the d-q model: a seeded, time-varying shift of the references.
    let noise = crate::noise::SensorNoise::of(sys)?;
    let mut tr = EmtTrace {
        step: h,
        f_s,
        fmu_step: cosim.as_ref().map(|c| c.step),
        ..Default::default()
    };
    tr.zooms = zoom_windows(sys)
        .into_iter()
        .map(|(centre, start, end)| Zoom {
            centre,
            start,
            end,
            samples: Vec::new(),
        })
        .collect();
    let nout = (sys.t_end / opts.output_step).round() as usize;
    let out_t = |i: usize| (i as f64 * opts.output_step).min(sys.t_end);
    let carrier = Carrier { period };
    let switching = opts.converter == Converter::Switching;
    let mut pwm = Pwm::new(model.params.iter().map(|m| m.is_some()).collect());
    let mut rk = Rk4::new(n);
    let mut mean = CarrierMean::new(period, &model.currents(&x));
    let mut next_out = 0usize;
    for seg in bounds.windows(2) {
        let (ta, tb) = (seg[0], seg[1]);
        let warm = ta < 0.0;
        let topo = sys.topology_at(ta.max(0.0));
        let refs = match (&sei, warm) {
            (_, true) => vec![None; sys.ibrs.len()],
            (Some(s), false) => s.at(sys, ta),
            (None, false) => {
                for (k, ibr) in sys.ibrs.iter().enumerate() {
                    if ibr.sei.as_ref().is_some_and(|z| z.armed_at <= ta + 1e-12)
                        && measured[k].is_none()
                    {
                        measured[k] = Some(model.measured_ref(k, ta, &x, &sc));
                    }
                }
                measured.clone()
            }
        };
        for i in model.zeroed(&topo) {
            x[i] = 0.0;
        }
        let set_refs = |sc: &mut Scratch, time: f64| {
            for (k, r) in refs.iter().enumerate() {
                sc.refs[k] = noise.at(k, *r, time);
            }
        };
        let stage = Stage {
            model: &model,
            topo: &topo,
            set_refs: &set_refs,
            evaluations: std::cell::Cell::new(0),
        };
        pwm.new_segment();
        let mut k1_ready = false;
        let mut t = ta;
        loop {
            // FMU inverters: their outputs from the step that ends here take over.
            let at_exchange = cosim
                .as_mut()
                .is_some_and(|c| c.arrive(&model, t, &x, &mut sc));
            // The flat start's settling check: rows at −2Δ, −Δ and 0.
            if warm && settle_rows.len() < 3 && t >= settle_points[settle_rows.len()] - 1e-12 {
                set_refs(&mut sc, t);
                settle_rows.push(model.row(t, &topo, &x, &mut sc, &mean.means()));
                if let [a, b, c] = settle_rows.as_slice() {
                    settled(sys, &[a.clone(), b.clone(), c.clone()], span)
                        .map_err(crate::Error::Computation)?;
                }
            }
            if at_exchange {
                k1_ready = false;
            }
            // Record the samples due at t.
            while next_out <= nout && out_t(next_out) <= t + 1e-12 {
                set_refs(&mut sc, t);
                let row = model.row(t, &topo, &x, &mut sc, &mean.means());
                if row.iter().any(|v| !v.is_finite()) {
                    tr.failure = Some(format!("non-finite state at t = {t:.6} s"));
                    return Ok(tr);
                }
                tr.t.push(out_t(next_out));
                tr.rows.push(row);
                next_out += 1;
            }
            for z in tr.zooms.iter_mut() {
                if t >= z.start - 1e-12 && t <= z.end + 1e-12 {
                    z.samples.push((t, model.currents(&x)));
                }
            }
            if t >= tb - 1e-12 {
                tr.evaluations += stage.evaluations.get();
                break;
            }
            if let (true, Some(c)) = (at_exchange, cosim.as_mut()) {
                set_refs(&mut sc, t);
                if let Err(why) = c.depart(&model, t, tb, h, &x, &mut sc) {
                    if warm {
                        return Err(crate::Error::Computation(format!("in the warm-up: {why}")));
                    }
                    tr.failure = Some(why);
                    return Ok(tr);
                }
                tr.exchanges += 1;
            }
            // The step: h, shortened to land on the segment end, the next output time and,
            // switching, the carrier's next vertex and the first switching instant.
            let mut t1 = (t + h).min(tb);
            if next_out <= nout {
                let to = out_t(next_out);
                if to > t + 1e-12 && to < t1 {
                    t1 = to;
                }
            }
            if let Some(c) = &cosim {
                if c.next > t + 1e-12 && c.next < t1 {
                    t1 = c.next;
                }
            }
            if let Some(&p) = settle_points.get(settle_rows.len()) {
                if warm && p > t + 1e-12 && p < t1 {
                    t1 = p;
                }
            }
            if t1 > tb - 1e-3 * h {
                t1 = tb;
            }
            if switching {
                t1 = stage.switching_step(
                    &mut rk,
                    &mut pwm,
                    &carrier,
                    (t, t1.min(carrier.next_vertex(t)), h),
                    &x,
                    &mut sc,
                    &mut k1_ready,
                    &mut tr,
                );
            } else {
                stage.eval(t, Poles::Average, &x, &mut rk.k1, &mut sc);
                stage.step(&mut rk, t, t1, Poles::Average, &x, &mut sc);
            }
            x.copy_from_slice(&rk.x1);
            tr.steps += 1;
            t = t1;
            mean.advance(t, &model.currents(&x));
            if x.iter().any(|v| !v.is_finite()) {
                let why = format!("non-finite state at t = {t:.6} s");
                if warm {
                    return Err(crate::Error::Computation(format!(
                        "in the warm-up: {why} (a step beyond RK4's stability bound? give a smaller --step)"
                    )));
                }
                tr.failure = Some(why);
                return Ok(tr);
            }
            if tr.steps % 2000 == 0 && progress(t).is_break() {
                tr.failure = Some(crate::sim::interrupted_at(t));
                return Ok(tr);
            }
        }
    }
    Ok(tr)
}
