//! The model equations ẋ = f(x), written once over [`Scalar`] so that the same code runs on
//! `f64` (simulation) and on dual numbers (exact Jacobians).
//!
//! ## Frames
//! Network quantities live in a common D-Q frame rotating at a frame frequency ω_f: ω₀ in
//! a simulation, an island's own steady-state frequency when solving for its equilibrium
//! and linearising ([`Frames`]). IBR n's own d-q frame is rotated by δ_n (eq. `dq2DQ`),
//! δ̇_n = ω_n − ω_f. Inverter-internal equations use ω_n in the LC-filter physics and the
//! nominal ω₀ in the controllers' decoupling terms.
//!
//! ## SEI
//! The law Δv'' = (1−κ)Δv − βΔi, Δi'' = −αΔv (eq. `source_control_law`) multiplies d-q
//! vectors by scalars, so it commutes with any rotation: it is evaluated in the IBR's own
//! frame, where the references v̂, î (the operating point when the SEI is armed) are
//! constant even when the island runs off ω₀. The shunt source feeds the IBR-side node, the
//! series source sits between it and the coupling inductor: i_into_IBR = −i_g + i'',
//! v' = v − v''.
//!
//! ## Network
//! Detailed model: every coupling inductor and line is an RL branch in the common frame,
//! L di/dt = v_a − v_b − r i + ω_f L J i, and the bus voltages follow from KCL against the
//! bus's conductance to the neutral, v_b = (Σ currents into b)/G_b. Droop-only model: the
//! same branches as phasors at ω₀ (admittance 1/(r + jω₀L)), solved for the bus voltages
//! with each inverter an ideal source V₀ − n_q Q at angle δ.
//!
//! A constant-power load at bus b adds the admittance (P − jQ)/(3/2·max(V_f, v_min²)), V_f
//! the filtered squared voltage magnitude (Simulink's Three-Phase Dynamic Load); the bus
//! voltage is then v_b = (Σ currents into b)/(G_b − jB_b). An R + L load is an RL branch to
//! the neutral with its own current (detailed model) or the admittance 1/(r + jω₀L) (droop).

use crate::dual::Scalar;
use crate::fmu_ibr::FmuIbr;
use crate::layout::{branch, droop, filter, gfl, gfm, ANGLE};
use crate::model::{IbrModel, Inverter, Sei, SeiRef, System, Topology};
use crate::scenario::Fidelity;
use sei_ibr::params::{GflParams, GfmParams, PowerControl};

/// Frame frequencies (rad/s): `bus[b]` for the island of bus b, `ibr[k]` for IBR k's δ
/// (equal to its bus's when it is connected).
#[derive(Clone, Debug)]
pub struct Frames<S> {
    pub bus: Vec<S>,
    pub ibr: Vec<S>,
}

impl<S: Scalar> Frames<S> {
    /// Every frame at ω.
    pub fn uniform(sys: &System, w: f64) -> Self {
        Frames {
            bus: vec![S::c(w); sys.buses.len()],
            ibr: vec![S::c(w); sys.ibrs.len()],
        }
    }
}

/// Network quantities in the common frame.
#[derive(Clone, Debug)]
pub struct Network<S> {
    /// Bus voltages.
    pub v_bus: Vec<[S; 2]>,
    /// Coupling current of each IBR into its bus (zero when disconnected).
    pub i_g: Vec<[S; 2]>,
    /// Line currents, from → to (zero when open).
    pub i_line: Vec<[S; 2]>,
}

/// Terminal quantities of an IBR in its own frame.
#[derive(Clone, Copy, Debug)]
pub struct Terminal<S> {
    /// Capacitor (terminal) voltage v_o.
    pub v: [S; 2],
    /// Current out of the IBR (−i_o of the seed).
    pub i_out: [S; 2],
    /// Grid-side voltage v' = v − v''.
    pub v_grid: [S; 2],
    /// SEI series source voltage v''.
    pub v_series: [S; 2],
    /// SEI shunt source current i'' (into the IBR side).
    pub i_shunt: [S; 2],
    /// Grid-side current (towards the bus).
    pub i_g: [S; 2],
}

/// The SEI at a terminal (eq. `source_control_law`), or none: from the IBR-side voltage v
/// and the grid-side current i_g, everything else at the terminal.
pub fn terminal<S: Scalar>(sei: Option<(&Sei, &SeiRef)>, v: [S; 2], i_g: [S; 2]) -> Terminal<S> {
    match sei {
        Some((z, r)) => {
            let dv = [v[0] - r.v_hat[0], v[1] - r.v_hat[1]];
            let i_shunt = [dv[0] * -z.alpha, dv[1] * -z.alpha];
            let i_in = [-i_g[0] + i_shunt[0], -i_g[1] + i_shunt[1]];
            let di = [i_in[0] - r.i_hat[0], i_in[1] - r.i_hat[1]];
            let v_series = [
                dv[0] * (1.0 - z.kappa) - di[0] * z.beta,
                dv[1] * (1.0 - z.kappa) - di[1] * z.beta,
            ];
            Terminal {
                v,
                i_out: [-i_in[0], -i_in[1]],
                v_grid: [v[0] - v_series[0], v[1] - v_series[1]],
                v_series,
                i_shunt,
                i_g,
            }
        }
        None => Terminal {
            v,
            i_out: i_g,
            v_grid: v,
            v_series: [S::c(0.0); 2],
            i_shunt: [S::c(0.0); 2],
            i_g,
        },
    }
}

/// Rotation by δ: own frame → common frame.
fn to_common<S: Scalar>(c: S, s: S, a: [S; 2]) -> [S; 2] {
    [c * a[0] - s * a[1], s * a[0] + c * a[1]]
}

/// Rotation by −δ: common frame → own frame.
fn to_own<S: Scalar>(c: S, s: S, a: [S; 2]) -> [S; 2] {
    [c * a[0] + s * a[1], -s * a[0] + c * a[1]]
}

/// Solves the dense real system M y = b by Gaussian elimination with partial pivoting on
/// the values (the derivative parts follow along).
fn solve_dense<S: Scalar>(mut m: Vec<Vec<S>>, mut b: Vec<S>) -> Vec<S> {
    let n = b.len();
    for col in 0..n {
        let piv = (col..n)
            .max_by(|&i, &j| m[i][col].v().abs().total_cmp(&m[j][col].v().abs()))
            .unwrap_or(col);
        m.swap(col, piv);
        b.swap(col, piv);
        let (top, rest) = m.split_at_mut(col + 1);
        let pivot_row = &top[col];
        for (r, row) in rest.iter_mut().enumerate() {
            let f = row[col] / pivot_row[col];
            for (a, p) in row[col..].iter_mut().zip(&pivot_row[col..]) {
                *a = *a - f * *p;
            }
            b[col + 1 + r] = b[col + 1 + r] - f * b[col];
        }
    }
    let mut y = vec![S::c(0.0); n];
    for r in (0..n).rev() {
        let mut acc = b[r];
        for c in r + 1..n {
            acc = acc - m[r][c] * y[c];
        }
        y[r] = acc / m[r][r];
    }
    y
}

impl System {
    /// SEI parameters and references of IBR k when its SEI is active.
    fn sei_of<'a>(&'a self, k: usize, sei: &'a [Option<SeiRef>]) -> Option<(&'a Sei, &'a SeiRef)> {
        match (&self.ibrs[k].sei, &sei[k]) {
            (Some(z), Some(r)) => Some((z, r)),
            _ => None,
        }
    }

    /// Admittance G − jB to the neutral at each bus (the algebraic part: resistive load,
    /// r_N, constant-power load P/(3/2·V_f) − jQ/(3/2·V_f)), as (G, B).
    fn bus_admittance<S: Scalar>(&self, topo: &Topology, x: &[S]) -> (Vec<S>, Vec<S>) {
        let mut g: Vec<S> = topo.g.iter().map(|&v| S::c(v)).collect();
        let mut bb: Vec<S> = vec![S::c(0.0); g.len()];
        for (c, &b) in self.cpl_buses().iter().enumerate() {
            if let (Some(f), true) = (&self.buses[b].cpl, topo.p[b] > 0.0) {
                let vf = x[self.cpl_offset(c)];
                let vmin2 = f.v_min * f.v_min;
                let vf = if vf.v() < vmin2 { S::c(vmin2) } else { vf };
                g[b] = g[b] + S::c(topo.p[b] / 1.5) / vf;
                bb[b] = bb[b] + S::c(topo.q[b] / 1.5) / vf;
            }
        }
        (g, bb)
    }

    /// Voltage behind the coupling impedance of droop-only IBR k, own frame.
    fn droop_source<S: Scalar>(&self, k: usize, x: &[S]) -> [S; 2] {
        let o = self.ibr_offset(k);
        match &self.ibrs[k].model {
            Inverter::Params(IbrModel::Gfm(p)) => [-(x[o + droop::Q] * p.nq) + p.v0, S::c(0.0)],
            _ => [S::c(0.0); 2], // refused at build
        }
    }

    /// Bus voltages and branch currents at state x.
    pub fn network<S: Scalar>(&self, topo: &Topology, x: &[S]) -> Network<S> {
        let nb = self.buses.len();
        let (g, bsus) = self.bus_admittance(topo, x);
        match self.fidelity {
            Fidelity::Detailed => {
                let zero = [S::c(0.0); 2];
                let i_g: Vec<[S; 2]> = (0..self.ibrs.len())
                    .map(|k| match (topo.connected[k], self.ig_index(k)) {
                        (true, Some(o)) => [x[o + branch::D], x[o + branch::Q]],
                        _ => zero,
                    })
                    .collect();
                let i_line: Vec<[S; 2]> = (0..self.lines.len())
                    .map(|j| match (topo.closed[j], self.line_state(j)) {
                        (true, Some(o)) => [x[o + branch::D], x[o + branch::Q]],
                        _ => zero,
                    })
                    .collect();
                let mut inj = vec![zero; nb];
                for (k, ibr) in self.ibrs.iter().enumerate() {
                    inj[ibr.bus][0] = inj[ibr.bus][0] + i_g[k][0];
                    inj[ibr.bus][1] = inj[ibr.bus][1] + i_g[k][1];
                }
                for (l, i) in self.lines.iter().zip(&i_line) {
                    inj[l.to][0] = inj[l.to][0] + i[0];
                    inj[l.to][1] = inj[l.to][1] + i[1];
                    inj[l.from][0] = inj[l.from][0] - i[0];
                    inj[l.from][1] = inj[l.from][1] - i[1];
                }
                for (b, rl) in topo.rl.iter().enumerate() {
                    if let (Some(_), Some(o)) = (rl, self.rl_state(b)) {
                        inj[b][0] = inj[b][0] - x[o + branch::D];
                        inj[b][1] = inj[b][1] - x[o + branch::Q];
                    }
                }
                // v = inj / (G − jB) = inj (G + jB) / (G² + B²).
                let v_bus = (0..nb)
                    .map(|b| {
                        let (gg, bv) = (g[b], bsus[b]);
                        let d = gg * gg + bv * bv;
                        [
                            (gg * inj[b][0] - bv * inj[b][1]) / d,
                            (bv * inj[b][0] + gg * inj[b][1]) / d,
                        ]
                    })
                    .collect();
                Network { v_bus, i_g, i_line }
            }
            Fidelity::Droop => {
                // Y V = J in real form [[Yr, −Yi], [Yi, Yr]] [Vr; Vi] = [Jr; Ji].
                let w = self.omega_0;
                let adm = |r: f64, l: f64| {
                    let d = r * r + w * w * l * l;
                    (r / d, -w * l / d)
                };
                let mut yr = vec![vec![S::c(0.0); nb]; nb];
                let mut yi = vec![vec![S::c(0.0); nb]; nb];
                let mut jr = vec![S::c(0.0); nb];
                let mut ji = vec![S::c(0.0); nb];
                for b in 0..nb {
                    yr[b][b] = g[b];
                    yi[b][b] = -bsus[b];
                    if let Some((r, l)) = topo.rl[b] {
                        let (a, bb) = adm(r, l);
                        yr[b][b] = yr[b][b] + a;
                        yi[b][b] = yi[b][b] + bb;
                    }
                }
                let mut e_common = Vec::new();
                for (k, ibr) in self.ibrs.iter().enumerate() {
                    let o = self.ibr_offset(k);
                    let (c, s) = (x[o + ANGLE].cos(), x[o + ANGLE].sin());
                    let e = to_common(c, s, self.droop_source(k, x));
                    e_common.push(e);
                    if !topo.connected[k] {
                        continue;
                    }
                    let (rc, lc) = ibr.model.coupling();
                    let (a, bb) = adm(rc, lc);
                    let b = ibr.bus;
                    yr[b][b] = yr[b][b] + a;
                    yi[b][b] = yi[b][b] + bb;
                    jr[b] = jr[b] + e[0] * a - e[1] * bb;
                    ji[b] = ji[b] + e[0] * bb + e[1] * a;
                }
                for (j, l) in self.lines.iter().enumerate() {
                    if !topo.closed[j] {
                        continue;
                    }
                    let (a, bb) = adm(l.r, l.l);
                    for (p, q) in [(l.from, l.to), (l.to, l.from)] {
                        yr[p][p] = yr[p][p] + a;
                        yi[p][p] = yi[p][p] + bb;
                        yr[p][q] = yr[p][q] - a;
                        yi[p][q] = yi[p][q] - bb;
                    }
                }
                let m: Vec<Vec<S>> = (0..2 * nb)
                    .map(|r| {
                        (0..2 * nb)
                            .map(|c| match (r < nb, c < nb) {
                                (true, true) => yr[r][c],
                                (true, false) => -yi[r][c - nb],
                                (false, true) => yi[r - nb][c],
                                (false, false) => yr[r - nb][c - nb],
                            })
                            .collect()
                    })
                    .collect();
                let rhs: Vec<S> = jr.into_iter().chain(ji).collect();
                let v = solve_dense(m, rhs);
                let v_bus: Vec<[S; 2]> = (0..nb).map(|b| [v[b], v[nb + b]]).collect();
                let cmul =
                    |y: (f64, f64), d: [S; 2]| [d[0] * y.0 - d[1] * y.1, d[0] * y.1 + d[1] * y.0];
                let i_g = self
                    .ibrs
                    .iter()
                    .enumerate()
                    .map(|(k, ibr)| {
                        if !topo.connected[k] {
                            return [S::c(0.0); 2];
                        }
                        let (rc, lc) = ibr.model.coupling();
                        let vb = v_bus[ibr.bus];
                        cmul(
                            adm(rc, lc),
                            [e_common[k][0] - vb[0], e_common[k][1] - vb[1]],
                        )
                    })
                    .collect();
                let i_line = self
                    .lines
                    .iter()
                    .enumerate()
                    .map(|(j, l)| {
                        if !topo.closed[j] {
                            return [S::c(0.0); 2];
                        }
                        let (a, b) = (v_bus[l.from], v_bus[l.to]);
                        cmul(adm(l.r, l.l), [a[0] - b[0], a[1] - b[1]])
                    })
                    .collect();
                Network { v_bus, i_g, i_line }
            }
        }
    }

    /// The terminal of IBR k at state x (own frame), given the network solution.
    pub fn terminal_at<S: Scalar>(
        &self,
        k: usize,
        x: &[S],
        net: &Network<S>,
        sei: &[Option<SeiRef>],
    ) -> Terminal<S> {
        let o = self.ibr_offset(k);
        let (c, s) = (x[o + ANGLE].cos(), x[o + ANGLE].sin());
        let i_g = to_own(c, s, net.i_g[k]);
        let v = match (self.vo_index(k), &self.ibrs[k].model) {
            (Some(i), _) => [x[i + branch::D], x[i + branch::Q]],
            (None, Inverter::Fmu(f)) => {
                let y = f.outputs(&x[o + 1..o + 1 + f.n()]);
                [y[0], y[1]]
            }
            (None, Inverter::Params(_)) => self.droop_source(k, x),
        };
        terminal(self.sei_of(k, sei), v, i_g)
    }

    /// The right-hand side ẋ = f(x) in topology `topo`, frame frequencies `frames`, SEI
    /// references `sei[k]` for the SEIs that are armed.
    pub fn rhs<S: Scalar>(
        &self,
        topo: &Topology,
        frames: &Frames<S>,
        sei: &[Option<SeiRef>],
        x: &[S],
    ) -> Vec<S> {
        let mut dx = vec![S::c(0.0); x.len()];
        let net = self.network(topo, x);
        for (c, &b) in self.cpl_buses().iter().enumerate() {
            if let Some(f) = &self.buses[b].cpl {
                let o = self.cpl_offset(c);
                let v = net.v_bus[b];
                dx[o] = (v[0] * v[0] + v[1] * v[1] - x[o]) / f.tau;
            }
        }
        for (k, ibr) in self.ibrs.iter().enumerate() {
            let o = self.ibr_offset(k);
            let t = self.terminal_at(k, x, &net, sei);
            let wf = frames.ibr[k];
            let n = self.ibr_len(k);
            let d = &mut dx[o..o + n];
            let xs = &x[o..o + n];
            match (&ibr.model, self.fidelity) {
                (Inverter::Params(m), Fidelity::Detailed) => detailed(m, self.v_dc, xs, &t, wf, d),
                (Inverter::Params(IbrModel::Gfm(p)), Fidelity::Droop) => droop(p, xs, &t, wf, d),
                (Inverter::Fmu(f), Fidelity::Detailed) => fmu_block(f, xs, &t, wf, d),
                _ => {} // refused at build: a GFL or an FMU in the droop-only model
            }
            // Coupling inductor, common frame: L di/dt = v' − v_bus − r i + ω_f L J i.
            if let (true, Some(g)) = (topo.connected[k], self.ig_index(k)) {
                let (c, s) = (x[o + ANGLE].cos(), x[o + ANGLE].sin());
                let vp = to_common(c, s, t.v_grid);
                let vb = net.v_bus[ibr.bus];
                let wb = frames.bus[ibr.bus];
                let (rc, lc) = ibr.model.coupling();
                let (d, q) = (g + branch::D, g + branch::Q);
                let i = [x[d], x[q]];
                dx[d] = (vp[0] - vb[0] - i[0] * rc) / lc + i[1] * wb;
                dx[q] = (vp[1] - vb[1] - i[1] * rc) / lc - i[0] * wb;
            }
        }
        for (j, l) in self.lines.iter().enumerate() {
            if let (true, Some(o)) = (topo.closed[j], self.line_state(j)) {
                let (va, vb) = (net.v_bus[l.from], net.v_bus[l.to]);
                let w = frames.bus[l.from];
                let (d, q) = (o + branch::D, o + branch::Q);
                dx[d] = (va[0] - vb[0] - x[d] * l.r) / l.l + x[q] * w;
                dx[q] = (va[1] - vb[1] - x[q] * l.r) / l.l - x[d] * w;
            }
        }
        // R + L loads: the same branch to the neutral.
        for (b, rl) in topo.rl.iter().enumerate() {
            if let (Some((r, l)), Some(o)) = (rl, self.rl_state(b)) {
                let v = net.v_bus[b];
                let w = frames.bus[b];
                let (d, q) = (o + branch::D, o + branch::Q);
                dx[d] = (v[0] - x[d] * *r) / *l + x[q] * w;
                dx[q] = (v[1] - x[q] * *r) / *l - x[d] * w;
            }
        }
        dx
    }

    /// The frequency ω_n of IBR k at state x (rad/s).
    pub fn omega_of<S: Scalar>(&self, k: usize, x: &[S]) -> S {
        let o = self.ibr_offset(k);
        match &self.ibrs[k].model {
            Inverter::Params(IbrModel::Gfm(p)) => -(x[o + gfm::P] * p.mp) + p.omega_0,
            Inverter::Params(IbrModel::Gfl(p)) => {
                x[o + gfl::ETA] + x[o + gfl::FILTER + filter::V_OQ] * p.kpp + p.omega_0
            }
            Inverter::Fmu(f) => f.outputs(&x[o + 1..o + 1 + f.n()])[2],
        }
    }
}

/// Instantaneous real and reactive power out of the IBR (eq. `inst_pq`, 3/2 factor).
fn pq<S: Scalar>(t: &Terminal<S>) -> (S, S) {
    let (v, i) = (t.v, t.i_out);
    (
        (v[0] * i[0] + v[1] * i[1]) * 1.5,
        (v[1] * i[0] - v[0] * i[1]) * 1.5,
    )
}

/// LC filter (eq. `LC_filter`) in the inverter's frame at ω_n: writes d/dt of
/// `i_ld, i_lq, v_od, v_oq` (at `d[0..4]`) from the inverter voltage v_i.
#[allow(clippy::too_many_arguments)]
fn lc_filter<S: Scalar>(
    lf: f64,
    rf: f64,
    cf: f64,
    wn: S,
    il: [S; 2],
    vo: [S; 2],
    vi: [S; 2],
    i_out: [S; 2],
    d: &mut [S],
) {
    d[filter::I_LD] = (-(il[0] * rf) + wn * il[1] * lf + vi[0] - vo[0]) / lf;
    d[filter::I_LQ] = (-(il[1] * rf) - wn * il[0] * lf + vi[1] - vo[1]) / lf;
    d[filter::V_OD] = wn * vo[1] + (il[0] - i_out[0]) / cf;
    d[filter::V_OQ] = -(wn * vo[0]) + (il[1] - i_out[1]) / cf;
}

/// What an inverter's controllers command, in its own frame.
#[derive(Clone, Copy, Debug)]
pub struct Command<S> {
    /// Its frequency ω_n (rad/s).
    pub omega: S,
    /// The inverter (bridge) voltage reference v_i.
    pub v_i: [S; 2],
}

/// Number of controller states of an inverter (its block minus the filter and coupling
/// states `i_ldq, v_odq, i_gDQ`).
pub fn n_control(model: &IbrModel) -> usize {
    match model {
        IbrModel::Gfm(_) => gfm::FILTER,
        IbrModel::Gfl(_) => gfl::FILTER,
    }
}

/// The controllers of an inverter (Appendices `app: GFM_IBR`, `app: GFL_IBR`): from its
/// controller states `c` (first of them δ), filter current i_l, terminal voltage v_o and
/// output current i_out (own frame) and the frame frequency, writes d/dt of the controller
/// states into `d` and returns ω_n and v_i. Shared by the d-q model and the EMT model.
pub fn control<S: Scalar>(
    model: &IbrModel,
    c: &[S],
    il: [S; 2],
    vo: [S; 2],
    io: [S; 2],
    wf: S,
    d: &mut [S],
) -> Command<S> {
    match model {
        IbrModel::Gfm(p) => gfm_control(p, c, il, vo, io, wf, d),
        IbrModel::Gfl(p) => gfl_control(p, c, il, vo, wf, d),
    }
}

/// GFM: power calculation and filter (eq. `inst_pq`), droop (eq. `droop`), voltage and
/// current PI controllers with feed-forward (eqs. `v_controller`, `I_controller`).
/// States `delta, P, Q, phi_d, phi_q, gamma_d, gamma_q`.
fn gfm_control<S: Scalar>(
    p: &GfmParams,
    c: &[S],
    il: [S; 2],
    vo: [S; 2],
    io: [S; 2],
    wf: S,
    d: &mut [S],
) -> Command<S> {
    use crate::layout::gfm::*;
    let (pf, qf) = (c[P], c[Q]);
    let (phid, phiq, gamd, gamq) = (c[PHI_D], c[PHI_Q], c[GAMMA_D], c[GAMMA_Q]);
    let (ild, ilq, vod, voq) = (il[0], il[1], vo[0], vo[1]);
    let p_inst = (vod * io[0] + voq * io[1]) * 1.5;
    let q_inst = (voq * io[0] - vod * io[1]) * 1.5;
    // The power controller: frequency droop (eq. `droop`), or angle droop δ = −m_δ·P_f
    // against the common reference at ω₀ (written as δ = LPF(−m_δ·p), the power filter
    // moved onto the angle, so that δ stays a state; `wf` is the frame's frequency).
    let (wn, d_delta) = match (p.power_control, p.m_delta) {
        (PowerControl::Angle, Some(md)) => {
            let d_gps = (-(p_inst * md) - c[DELTA]) * p.omega_c;
            (d_gps + p.omega_0, d_gps - wf + p.omega_0)
        }
        _ => {
            let wn = -(pf * p.mp) + p.omega_0;
            (wn, wn - wf)
        }
    };
    let vref_d = -(qf * p.nq) + p.v0;
    let ild_ref = (vref_d - vod) * p.kpv + io[0] * p.f - voq * (p.omega_0 * p.cf) + phid * p.kiv;
    let ilq_ref = -(voq * p.kpv) + io[1] * p.f + vod * (p.omega_0 * p.cf) + phiq * p.kiv;
    let v_i = current_pi(
        (p.kpc, p.kic, p.omega_0 * p.lf),
        [ild_ref, ilq_ref],
        il,
        [gamd, gamq],
    );
    d[DELTA] = d_delta;
    d[P] = (p_inst - pf) * p.omega_c;
    d[Q] = (q_inst - qf) * p.omega_c;
    d[PHI_D] = vref_d - vod;
    d[PHI_Q] = -voq;
    d[GAMMA_D] = ild_ref - ild;
    d[GAMMA_Q] = ilq_ref - ilq;
    Command { omega: wn, v_i }
}

/// GFL: PLL (eq. `PLL`), set-point block (eq. `set_point_gen` with the physically
/// consistent sign, see `sei_ibr::gfl`), current PI (eq. `I_controller`). The set-point
/// block divides by v_od; below 0.1·V₀ it holds the current at its 0.1·V₀ value (a current
/// limit), so a collapsing voltage is simulated, not divided by zero.
/// States `delta, eta, gamma_d, gamma_q`.
fn gfl_control<S: Scalar>(
    p: &GflParams,
    c: &[S],
    il: [S; 2],
    vo: [S; 2],
    wf: S,
    d: &mut [S],
) -> Command<S> {
    use crate::layout::gfl::*;
    let eta = c[ETA];
    let (gamd, gamq) = (c[GAMMA_D], c[GAMMA_Q]);
    let (ild, ilq, vod, voq) = (il[0], il[1], vo[0], vo[1]);
    let wn = eta + voq * p.kpp + p.omega_0;
    let v_floor = 0.1 * p.v0;
    let vd = if vod.v() < v_floor {
        S::c(v_floor)
    } else {
        vod
    };
    let ild_ref = S::c(2.0 / 3.0 * p.p_ref) / vd;
    let ilq_ref = S::c(-2.0 / 3.0 * p.q_ref) / vd;
    let v_i = current_pi(
        (p.kpc, p.kic, p.omega_0 * p.lf),
        [ild_ref, ilq_ref],
        il,
        [gamd, gamq],
    );
    d[DELTA] = wn - wf;
    d[ETA] = voq * p.kip;
    d[GAMMA_D] = ild_ref - ild;
    d[GAMMA_Q] = ilq_ref - ilq;
    Command { omega: wn, v_i }
}

/// The current PI with decoupling (eq. `I_controller`): v*_i = K_pc (i*_l − i_l)
/// ∓ ω₀L_f J i_l + K_ic γ; `k` = (K_pc, K_ic, ω₀L_f).
fn current_pi<S: Scalar>(k: (f64, f64, f64), il_ref: [S; 2], il: [S; 2], gam: [S; 2]) -> [S; 2] {
    let (kpc, kic, w_lf) = k;
    [
        (il_ref[0] - il[0]) * kpc - il[1] * w_lf + gam[0] * kic,
        (il_ref[1] - il[1]) * kpc + il[0] * w_lf + gam[1] * kic,
    ]
}

/// LC filter parameters (L_f, r_f, C_f) of an inverter.
pub fn filter(model: &IbrModel) -> (f64, f64, f64) {
    match model {
        IbrModel::Gfm(p) => (p.lf, p.rf, p.cf),
        IbrModel::Gfl(p) => (p.lf, p.rf, p.cf),
    }
}

/// The bridge voltage of a converter on a DC link of `v_dc` volts in its linear PWM range:
/// a sinusoidal phase voltage peaks at |v_i|, so |v_i| is limited to v_dc/2 (the EMT
/// mode clips each phase at ±v_dc/2 instead; the two agree below the limit).
pub fn bridge_limit<S: Scalar>(v_i: [S; 2], v_dc: f64) -> [S; 2] {
    let m2 = v_i[0] * v_i[0] + v_i[1] * v_i[1];
    let vmax = 0.5 * v_dc;
    if m2.v() > vmax * vmax {
        let k = S::c(vmax) / m2.sqrt();
        [v_i[0] * k, v_i[1] * k]
    } else {
        v_i
    }
}

/// A detailed inverter block of the d-q model (controllers, bridge limit, LC filter) for
/// terminal current `t.i_out` and frame frequency `wf`: writes ẋ of the block into `d`.
pub fn detailed<S: Scalar>(
    model: &IbrModel,
    v_dc: f64,
    x: &[S],
    t: &Terminal<S>,
    wf: S,
    d: &mut [S],
) {
    block(model, v_dc, x, t.i_out, wf, None, d);
}

/// The inverter block in the EMT time scale, as the seed's small-signal port model sees it
/// (Appendices `app: GFM_IBR`, `app: GFL_IBR`): [`detailed`] with the slow controller states
/// (δ and the power filters of a GFM, the PLL of a GFL) frozen at their values in `x` and
/// the frequency of the controllers and the filter held at `omega`. The slow states'
/// derivatives are written as 0. Linearised by forward-mode AD, it gives the model that
/// `gain-cert` certifies (`sei_ibr::linear_model`); `tests/linearisation.rs` checks the two
/// agree entry by entry.
pub fn fast_block<S: Scalar>(
    model: &IbrModel,
    v_dc: f64,
    x: &[S],
    i_out: [S; 2],
    omega: f64,
    d: &mut [S],
) {
    block(model, v_dc, x, i_out, S::c(omega), Some(omega), d);
}

/// The one inverter block behind [`detailed`] and [`fast_block`]: controllers, bridge
/// limit, LC filter. `frozen`: the slow states are held and the filter runs at that
/// frequency instead of the controllers' ω_n.
fn block<S: Scalar>(
    model: &IbrModel,
    v_dc: f64,
    x: &[S],
    i_out: [S; 2],
    wf: S,
    frozen: Option<f64>,
    d: &mut [S],
) {
    let nc = n_control(model);
    let il = [x[nc + filter::I_LD], x[nc + filter::I_LQ]];
    let vo = [x[nc + filter::V_OD], x[nc + filter::V_OQ]];
    let mut cmd = control(model, &x[..nc], il, vo, i_out, wf, &mut d[..nc]);
    if let Some(w) = frozen {
        for di in d.iter_mut().take(slow_states(model)) {
            *di = S::c(0.0);
        }
        cmd.omega = S::c(w);
    }
    cmd.v_i = bridge_limit(cmd.v_i, v_dc);
    let (lf, rf, cf) = filter(model);
    lc_filter(
        lf,
        rf,
        cf,
        cmd.omega,
        il,
        vo,
        cmd.v_i,
        i_out,
        &mut d[nc..nc + 4],
    );
}

/// Number of leading controller states that the EMT-time-scale model freezes: δ, P, Q of a
/// GFM; δ, η (the PLL) of a GFL.
pub fn slow_states(model: &IbrModel) -> usize {
    match model {
        IbrModel::Gfm(_) => gfm::SLOW,
        IbrModel::Gfl(_) => gfl::SLOW,
    }
}

/// An FMU inverter's block ([`crate::fmu_ibr`]): δ̇ = ω − ω_f, ẋ = f(x, −i_out) from the FMU;
/// `d` and `x` span δ and the FMU's states (the coupling inductor is the network's).
fn fmu_block<S: Scalar>(f: &FmuIbr, x: &[S], t: &Terminal<S>, wf: S, d: &mut [S]) {
    let n = f.n();
    let omega = f.outputs(&x[1..1 + n])[2];
    d[ANGLE] = omega - wf;
    // The port's input is the current into the inverter.
    let u = [-t.i_out[0], -t.i_out[1]];
    f.derivatives(&x[1..1 + n], u, &mut d[1..1 + n]);
}

/// Droop-only grid-forming inverter: δ, P, Q with every faster state at steady state.
fn droop<S: Scalar>(p: &GfmParams, x: &[S], t: &Terminal<S>, wf: S, d: &mut [S]) {
    let (p_inst, q_inst) = pq(t);
    use crate::layout::droop::*;
    d[DELTA] = -(x[P] * p.mp) + p.omega_0 - wf;
    d[P] = (p_inst - x[P]) * p.omega_c;
    d[Q] = (q_inst - x[Q]) * p.omega_c;
}

/// The nominal starting point of a parameter-file inverter's block (δ first, 0): v_o =
/// (V₀, 0), a GFL's filter current at its power references, the rest 0.
pub fn nominal_block(model: &IbrModel) -> Vec<f64> {
    let nc = n_control(model);
    let mut x = vec![0.0; nc + filter::LEN];
    let v0 = model.v0();
    x[nc + filter::V_OD] = v0;
    if let IbrModel::Gfl(p) = model {
        x[nc + filter::I_LD] = 2.0 / 3.0 * p.p_ref / v0;
        x[nc + filter::I_LQ] = -2.0 / 3.0 * p.q_ref / v0;
    }
    x
}

/// The steady state of a parameter-file inverter's block in its own frame (δ first, held
/// at 0) at the constant terminal current `i_out` (out of the inverter): Newton's method
/// from [`nominal_block`] on [`detailed`] with the frame frequency 0 (so that δ's own
/// derivative is ω_n, which is not asked to vanish); `None` if it does not converge to
/// 1e-8. The exported FMUs initialise with this; the EMT mode's flat start with i_out = 0.
pub fn block_steady_state(model: &IbrModel, v_dc: f64, i_out: [f64; 2]) -> Option<Vec<f64>> {
    use crate::dual::Dual;
    let nc = n_control(model);
    let f = |z: &[Dual]| -> Vec<Dual> {
        let mut x = vec![Dual::c(0.0)];
        x.extend_from_slice(z);
        let vo = [x[nc + filter::V_OD], x[nc + filter::V_OQ]];
        let i = [Dual::c(i_out[0]), Dual::c(i_out[1])];
        let t = terminal(None, vo, i);
        let mut d = vec![Dual::c(0.0); x.len()];
        detailed(model, v_dc, &x, &t, Dual::c(0.0), &mut d);
        d[1..].to_vec()
    };
    let x0 = nominal_block(model);
    match crate::dual::newton(x0[1..].to_vec(), &f, 50, "the inverter's steady state") {
        Ok(sol) if sol.residual < 1e-8 => {
            let mut x = vec![0.0];
            x.extend(sol.u);
            Some(x)
        }
        _ => None,
    }
}
