//! The networked-microgrid model: GFM droop inverters (the seed's Appendix `app: GFM_IBR`,
//! full nonlinear, 11 states), their coupling inductors and the RL lines in a common frame,
//! resistive loads, and SEIs (eq. `source_control_law`).
//!
//! ## Frames
//! Network quantities live in a common D-Q frame rotating at a constant frame frequency
//! ω_f (ω₀ in a simulation; an island's own steady-state frequency when solving for its
//! equilibrium and linearising). IBR n's own d-q frame is rotated by δ_n (eq. `dq2DQ`),
//! δ̇_n = ω_n − ω_f. Inverter-internal equations use ω_n in the LC-filter physics and the
//! nominal ω₀ in the controllers' decoupling terms.
//!
//! ## SEI
//! The law Δv'' = (1−κ)Δv − βΔi, Δi'' = −αΔv multiplies d-q vectors by scalars, so it
//! commutes with any rotation: it is evaluated in the IBR's own frame, where the references
//! v̂, î (the operating point when the SEI is armed) are constant even when the island runs
//! off ω₀. The shunt source feeds the IBR-side node, the series source sits between it and
//! the coupling inductor: i_into_IBR = −i_g + i'', v' = v − v''.
//!
//! ## State vector
//! Per IBR (13): `delta, P, Q, phi_d, phi_q, gamma_d, gamma_q, i_ld, i_lq, v_od, v_oq` and
//! the coupling-inductor current `i_gD, i_gQ` (common frame, from the IBR to its bus). Per
//! line (2): `i_D, i_Q` (from → to). An open line keeps zero current and is left out of the
//! equilibrium and the linearisation; a line closes with zero current.

use crate::dual::Scalar;
use crate::scenario::{resolve, Scenario};
use sei_ibr::params::GfmParams;
use std::path::Path;

/// Names of an IBR's states, in order.
pub const IBR_STATES: [&str; 13] = [
    "delta", "P", "Q", "phi_d", "phi_q", "gamma_d", "gamma_q", "i_ld", "i_lq", "v_od", "v_oq",
    "i_gD", "i_gQ",
];
/// Number of states per IBR.
pub const NI: usize = 13;

/// SEI parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Sei {
    pub alpha: f64,
    pub beta: f64,
    pub kappa: f64,
    pub armed_at: f64,
    pub noise: Option<Noise>,
}

/// Sensor-noise settings of an SEI.
#[derive(Clone, Debug, PartialEq)]
pub struct Noise {
    pub snr_db: f64,
    pub seed: u64,
    pub rate_hz: f64,
}

/// An inverter on a bus.
#[derive(Clone, Debug)]
pub struct Ibr {
    pub name: String,
    pub p: GfmParams,
    pub bus: usize,
    pub sei: Option<Sei>,
}

/// A constant-power load: conductance P/(3/2·V_f) from the filtered squared voltage
/// magnitude V_f (a state), constant impedance below v_min.
#[derive(Clone, Debug)]
pub struct Cpl {
    pub p: f64,
    pub v_min: f64,
    pub tau: f64,
}

/// A bus: the fixed conductance to the neutral seen there (resistive load ∥ r_N) and an
/// optional constant-power load.
#[derive(Clone, Debug)]
pub struct Bus {
    pub name: String,
    pub g: f64,
    pub cpl: Option<Cpl>,
}

/// An RL line.
#[derive(Clone, Debug)]
pub struct Line {
    pub name: String,
    pub from: usize,
    pub to: usize,
    pub r: f64,
    pub l: f64,
    pub closed0: bool,
}

/// A switching event.
#[derive(Clone, Debug)]
pub struct Event {
    pub t: f64,
    pub line: usize,
    pub close: bool,
}

/// The assembled system.
#[derive(Clone, Debug)]
pub struct System {
    pub name: String,
    pub omega_0: f64,
    pub buses: Vec<Bus>,
    pub ibrs: Vec<Ibr>,
    pub lines: Vec<Line>,
    pub events: Vec<Event>,
    pub t_end: f64,
    /// Windows for the SEI energy report.
    pub energy_windows: Vec<[f64; 2]>,
}

/// Which lines are closed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Topology {
    pub closed: Vec<bool>,
}

/// SEI references of one IBR (own frame, current into the IBR).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeiRef {
    pub v_hat: [f64; 2],
    pub i_hat: [f64; 2],
}

fn bad(field: String, detail: impl Into<String>) -> String {
    format!("{field}: {}", detail.into())
}

fn pos(field: String, x: f64) -> Result<(), String> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(bad(
            field,
            format!("must be a finite positive number, got {x}"),
        ))
    }
}

impl System {
    /// Validates a scenario and assembles the system; `base` resolves relative paths.
    pub fn build(sc: &Scenario, base: &Path) -> Result<System, String> {
        Self::build_with(sc, base, &|p: &Path| std::fs::read_to_string(p))
    }

    /// As [`System::build`], reading referenced files through `read` (e.g. embedded copies).
    pub fn build_with(
        sc: &Scenario,
        base: &Path,
        read: &dyn Fn(&Path) -> std::io::Result<String>,
    ) -> Result<System, String> {
        pos("omega_0".into(), sc.omega_0)?;
        pos("simulation.t_end".into(), sc.simulation.t_end)?;
        let mut buses = Vec::new();
        for (i, b) in sc.buses.iter().enumerate() {
            if buses.iter().any(|x: &Bus| x.name == b.name) {
                return Err(bad(
                    format!("buses[{i}].name"),
                    format!("duplicate bus \"{}\"", b.name),
                ));
            }
            let mut g = 0.0;
            let mut cpl = None;
            if let Some(l) = &b.load {
                match (l.r, l.p) {
                    (Some(r), None) => {
                        pos(format!("buses[{i}].load.r"), r)?;
                        g += 1.0 / r;
                        if l.q.is_some() || l.v_min.is_some() || l.tau.is_some() {
                            return Err(bad(
                                format!("buses[{i}].load"),
                                "q, v_min and tau belong to a constant-power load (p)",
                            ));
                        }
                    }
                    (None, Some(pw)) => {
                        pos(format!("buses[{i}].load.p"), pw)?;
                        if l.q.is_some_and(|q| q != 0.0) {
                            return Err(bad(
                                format!("buses[{i}].load.q"),
                                "reactive constant-power loads are not supported yet",
                            ));
                        }
                        let v_min = l.v_min.unwrap_or(0.7 * 220.0 * 2f64.sqrt());
                        pos(format!("buses[{i}].load.v_min"), v_min)?;
                        let tau = l.tau.unwrap_or(0.02);
                        pos(format!("buses[{i}].load.tau"), tau)?;
                        cpl = Some(Cpl { p: pw, v_min, tau });
                    }
                    _ => return Err(bad(
                        format!("buses[{i}].load"),
                        "give exactly one of \"r\" (constant impedance) or \"p\" (constant power)",
                    )),
                }
            }
            if let Some(rn) = b.r_n {
                pos(format!("buses[{i}].r_n"), rn)?;
                g += 1.0 / rn;
            }
            if g == 0.0 && cpl.is_none() {
                return Err(bad(
                    format!("buses[{i}]"),
                    format!("bus \"{}\" has no load and no r_n: its voltage would be undefined (inductors only)", b.name),
                ));
            }
            buses.push(Bus {
                name: b.name.clone(),
                g,
                cpl,
            });
        }
        let bus_of = |field: String, name: &str| -> Result<usize, String> {
            buses
                .iter()
                .position(|b| b.name == name)
                .ok_or_else(|| bad(field, format!("bus \"{name}\" does not exist")))
        };
        let mut ibrs = Vec::new();
        for (i, s) in sc.ibrs.iter().enumerate() {
            if ibrs.iter().any(|x: &Ibr| x.name == s.name) {
                return Err(bad(
                    format!("ibrs[{i}].name"),
                    format!("duplicate IBR \"{}\"", s.name),
                ));
            }
            let path = resolve(base, &s.params);
            let text = read(&path).map_err(|e| {
                bad(
                    format!("ibrs[{i}].params"),
                    format!("cannot read {}: {e}", path.display()),
                )
            })?;
            let mut v: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
                bad(
                    format!("ibrs[{i}].params"),
                    format!("{}: {e}", path.display()),
                )
            })?;
            if let Some(obj) = v.as_object_mut() {
                for (k, val) in &s.overrides {
                    if k == "kind" {
                        return Err(bad(
                            format!("ibrs[{i}].overrides.kind"),
                            "the kind cannot be overridden",
                        ));
                    }
                    obj.insert(k.clone(), val.clone());
                }
            }
            let p = sei_ibr::parse_ibr(&v.to_string()).map_err(|e| {
                bad(
                    format!("ibrs[{i}].params/overrides"),
                    format!("{} ({})", e, path.display()),
                )
            })?;
            let p = match p {
                sei_ibr::IbrParams::Gfm(g) => g,
                sei_ibr::IbrParams::Gfl(_) => {
                    return Err(bad(
                        format!("ibrs[{i}].params"),
                        "grid-following IBRs are not simulated by grid-sim yet",
                    ))
                }
            };
            let sei = match &s.sei {
                None => None,
                Some(z) => Some(sei_from(
                    z,
                    base,
                    read,
                    &format!("ibrs[{i}].sei"),
                    sc.simulation.t_end,
                )?),
            };
            ibrs.push(Ibr {
                name: s.name.clone(),
                p,
                bus: bus_of(format!("ibrs[{i}].bus"), &s.bus)?,
                sei,
            });
        }
        if ibrs.is_empty() {
            return Err(bad("ibrs".into(), "a scenario needs at least one IBR"));
        }
        let mut lines = Vec::new();
        for (i, l) in sc.lines.iter().enumerate() {
            if lines.iter().any(|x: &Line| x.name == l.name) {
                return Err(bad(
                    format!("lines[{i}].name"),
                    format!("duplicate line \"{}\"", l.name),
                ));
            }
            let from = bus_of(format!("lines[{i}].from"), &l.from)?;
            let to = bus_of(format!("lines[{i}].to"), &l.to)?;
            if from == to {
                return Err(bad(format!("lines[{i}]"), "from and to are the same bus"));
            }
            pos(format!("lines[{i}].r"), l.r)?;
            pos(format!("lines[{i}].l"), l.l)?;
            lines.push(Line {
                name: l.name.clone(),
                from,
                to,
                r: l.r,
                l: l.l,
                closed0: l.closed,
            });
        }
        let mut events = Vec::new();
        for (i, e) in sc.events.iter().enumerate() {
            if !(e.t.is_finite() && e.t >= 0.0) {
                return Err(bad(format!("events[{i}].t"), "must be a finite time >= 0"));
            }
            if e.t > sc.simulation.t_end {
                return Err(bad(
                    format!("events[{i}].t"),
                    format!(
                        "{} is after simulation.t_end = {}",
                        e.t, sc.simulation.t_end
                    ),
                ));
            }
            let (name, close) = match (&e.close, &e.open) {
                (Some(n), None) => (n, true),
                (None, Some(n)) => (n, false),
                _ => {
                    return Err(bad(
                        format!("events[{i}]"),
                        "give exactly one of \"close\" or \"open\" (a line name)",
                    ))
                }
            };
            let line = lines.iter().position(|l| &l.name == name).ok_or_else(|| {
                bad(
                    format!("events[{i}].{}", if close { "close" } else { "open" }),
                    format!("line \"{name}\" does not exist"),
                )
            })?;
            events.push(Event {
                t: e.t,
                line,
                close,
            });
        }
        events.sort_by(|a, b| a.t.total_cmp(&b.t));
        let sys = System {
            name: sc.name.clone().unwrap_or_default(),
            omega_0: sc.omega_0,
            buses,
            ibrs,
            lines,
            events,
            t_end: sc.simulation.t_end,
            energy_windows: Vec::new(),
        };
        let mut sys = sys;
        for (i, w) in sc.simulation.energy_windows.iter().enumerate() {
            if !(w[0].is_finite()
                && w[1].is_finite()
                && 0.0 <= w[0]
                && w[0] < w[1]
                && w[1] <= sys.t_end)
            {
                return Err(bad(
                    format!("simulation.energy_windows[{i}]"),
                    "must be [t_a, t_b] with 0 <= t_a < t_b <= t_end",
                ));
            }
            sys.energy_windows.push(*w);
        }
        // Every bus must reach an IBR in every topology the scenario goes through.
        for (k, (t0, topo)) in sys.stages().iter().enumerate() {
            for isl in sys.islands(topo) {
                if !sys.ibrs.iter().any(|x| isl.contains(&x.bus)) {
                    let names: Vec<&str> =
                        isl.iter().map(|&b| sys.buses[b].name.as_str()).collect();
                    return Err(bad(
                        "buses".into(),
                        format!("buses {names:?} have no IBR in topology stage {k} (from t = {t0}): nothing forms their voltage"),
                    ));
                }
            }
        }
        Ok(sys)
    }

    /// Number of states.
    pub fn nstates(&self) -> usize {
        NI * self.ibrs.len() + 2 * self.lines.len() + self.cpl_buses().len()
    }

    /// Buses with a constant-power load, in order; their filter states follow the lines'.
    pub fn cpl_buses(&self) -> Vec<usize> {
        (0..self.buses.len())
            .filter(|&b| self.buses[b].cpl.is_some())
            .collect()
    }

    /// State index of the filtered voltage of the c-th constant-power load.
    pub fn cpl_offset(&self, c: usize) -> usize {
        NI * self.ibrs.len() + 2 * self.lines.len() + c
    }

    /// Index of line `j`'s first state.
    pub fn line_offset(&self, j: usize) -> usize {
        NI * self.ibrs.len() + 2 * j
    }

    /// State names like `IBR2.phi_d`, `line tie.i_D`.
    pub fn state_names(&self) -> Vec<String> {
        let mut v = Vec::new();
        for ibr in &self.ibrs {
            for s in IBR_STATES {
                v.push(format!("{}.{s}", ibr.name));
            }
        }
        for l in &self.lines {
            v.push(format!("line {}.i_D", l.name));
            v.push(format!("line {}.i_Q", l.name));
        }
        for b in self.cpl_buses() {
            v.push(format!("bus {}.V_f", self.buses[b].name));
        }
        v
    }

    /// The topology in force at time t (events at exactly t have happened).
    pub fn topology_at(&self, t: f64) -> Topology {
        let mut closed: Vec<bool> = self.lines.iter().map(|l| l.closed0).collect();
        for e in self.events.iter().filter(|e| e.t <= t) {
            closed[e.line] = e.close;
        }
        Topology { closed }
    }

    /// Topology stages: (start time, topology), one per distinct event time.
    pub fn stages(&self) -> Vec<(f64, Topology)> {
        let mut times = vec![0.0];
        for e in &self.events {
            if times.last().is_none_or(|&t| e.t > t) {
                times.push(e.t);
            }
        }
        times.iter().map(|&t| (t, self.topology_at(t))).collect()
    }

    /// Islands: sets of buses connected by closed lines.
    pub fn islands(&self, topo: &Topology) -> Vec<Vec<usize>> {
        let nb = self.buses.len();
        let mut comp = vec![usize::MAX; nb];
        let mut out = Vec::new();
        for start in 0..nb {
            if comp[start] != usize::MAX {
                continue;
            }
            let id = out.len();
            let mut stack = vec![start];
            let mut members = Vec::new();
            comp[start] = id;
            while let Some(b) = stack.pop() {
                members.push(b);
                for (j, l) in self.lines.iter().enumerate() {
                    if !topo.closed[j] {
                        continue;
                    }
                    let other = if l.from == b {
                        l.to
                    } else if l.to == b {
                        l.from
                    } else {
                        continue;
                    };
                    if comp[other] == usize::MAX {
                        comp[other] = id;
                        stack.push(other);
                    }
                }
            }
            members.sort_unstable();
            out.push(members);
        }
        out
    }

    /// Indices of the states that evolve in `topo` (open lines are frozen at zero).
    pub fn active_states(&self, topo: &Topology) -> Vec<usize> {
        let mut v: Vec<usize> = (0..NI * self.ibrs.len()).collect();
        for (j, &c) in topo.closed.iter().enumerate() {
            if c {
                v.extend([self.line_offset(j), self.line_offset(j) + 1]);
            }
        }
        v.extend((0..self.cpl_buses().len()).map(|c| self.cpl_offset(c)));
        v
    }

    /// The right-hand side ẋ = f(x). `omega_f[b]` is the frame frequency used for bus b's
    /// island; `sei[k]` the references of IBR k's SEI when it is active.
    pub fn rhs<S: Scalar>(
        &self,
        topo: &Topology,
        omega_f: &[S],
        sei: &[Option<SeiRef>],
        x: &[S],
    ) -> Vec<S> {
        let mut dx = vec![S::c(0.0); x.len()];
        // Bus voltages from KCL: v_b = R_b · (currents into b).
        let nb = self.buses.len();
        let mut inj = vec![[S::c(0.0), S::c(0.0)]; nb];
        for (k, ibr) in self.ibrs.iter().enumerate() {
            let o = NI * k;
            inj[ibr.bus][0] = inj[ibr.bus][0] + x[o + 11];
            inj[ibr.bus][1] = inj[ibr.bus][1] + x[o + 12];
        }
        for (j, l) in self.lines.iter().enumerate() {
            if !topo.closed[j] {
                continue;
            }
            let o = self.line_offset(j);
            inj[l.to][0] = inj[l.to][0] + x[o];
            inj[l.to][1] = inj[l.to][1] + x[o + 1];
            inj[l.from][0] = inj[l.from][0] - x[o];
            inj[l.from][1] = inj[l.from][1] - x[o + 1];
        }
        // Conductance at each bus: fixed part plus the constant-power load's P/(3/2·V_f),
        // V_f floored at v_min² (constant impedance below v_min).
        let cpl = self.cpl_buses();
        let mut gb: Vec<S> = self.buses.iter().map(|b| S::c(b.g)).collect();
        for (c, &b) in cpl.iter().enumerate() {
            if let Some(l) = &self.buses[b].cpl {
                let vf = x[self.cpl_offset(c)];
                let vf = if vf.v() < l.v_min * l.v_min {
                    S::c(l.v_min * l.v_min)
                } else {
                    vf
                };
                gb[b] = gb[b] + S::c(l.p / 1.5) / vf;
            }
        }
        let vb: Vec<[S; 2]> = (0..nb)
            .map(|b| [inj[b][0] / gb[b], inj[b][1] / gb[b]])
            .collect();
        for (c, &b) in cpl.iter().enumerate() {
            if let Some(l) = &self.buses[b].cpl {
                let o = self.cpl_offset(c);
                dx[o] = (vb[b][0] * vb[b][0] + vb[b][1] * vb[b][1] - x[o]) / l.tau;
            }
        }

        for (k, ibr) in self.ibrs.iter().enumerate() {
            let p = &ibr.p;
            let o = NI * k;
            let (delta, pf, qf) = (x[o], x[o + 1], x[o + 2]);
            let (phid, phiq, gamd, gamq) = (x[o + 3], x[o + 4], x[o + 5], x[o + 6]);
            let (ild, ilq, vod, voq) = (x[o + 7], x[o + 8], x[o + 9], x[o + 10]);
            let (igd_c, igq_c) = (x[o + 11], x[o + 12]);
            let wf = omega_f[ibr.bus];
            let (c, s) = (delta.cos(), delta.sin());
            // Coupling current in the IBR's own frame: T(δ)^{-1} i_gDQ.
            let ig_d = c * igd_c + s * igq_c;
            let ig_q = -s * igd_c + c * igq_c;
            // SEI: current into the IBR and grid-side voltage, own frame.
            let (i_out_d, i_out_q, vp_d, vp_q) = match (&ibr.sei, sei[k]) {
                (Some(z), Some(r)) => {
                    let dv_d = vod - r.v_hat[0];
                    let dv_q = voq - r.v_hat[1];
                    // i_into = −i_g + i'',  i'' = −αΔv
                    let i_in_d = -ig_d - dv_d * z.alpha;
                    let i_in_q = -ig_q - dv_q * z.alpha;
                    let di_d = i_in_d - r.i_hat[0];
                    let di_q = i_in_q - r.i_hat[1];
                    let vpp_d = dv_d * (1.0 - z.kappa) - di_d * z.beta;
                    let vpp_q = dv_q * (1.0 - z.kappa) - di_q * z.beta;
                    (-i_in_d, -i_in_q, vod - vpp_d, voq - vpp_q)
                }
                _ => (ig_d, ig_q, vod, voq),
            };
            // Power calculation (eq. inst_pq), with i_o into the IBR = −i_out.
            let p_inst = (vod * i_out_d + voq * i_out_q) * 1.5;
            let q_inst = (voq * i_out_d - vod * i_out_q) * 1.5;
            let wn = -(pf * p.mp) + p.omega_0;
            let vref_d = -(qf * p.nq) + p.v0;
            // Voltage and current controllers (eqs. v_controller, I_controller).
            let ild_ref =
                (vref_d - vod) * p.kpv + i_out_d * p.f - voq * (p.omega_0 * p.cf) + phid * p.kiv;
            let ilq_ref = -(voq * p.kpv) + i_out_q * p.f + vod * (p.omega_0 * p.cf) + phiq * p.kiv;
            let vid = (ild_ref - ild) * p.kpc - ilq * (p.omega_0 * p.lf) + gamd * p.kic;
            let viq = (ilq_ref - ilq) * p.kpc + ild * (p.omega_0 * p.lf) + gamq * p.kic;
            dx[o] = wn - wf;
            dx[o + 1] = (p_inst - pf) * p.omega_c;
            dx[o + 2] = (q_inst - qf) * p.omega_c;
            dx[o + 3] = vref_d - vod;
            dx[o + 4] = -voq;
            dx[o + 5] = ild_ref - ild;
            dx[o + 6] = ilq_ref - ilq;
            dx[o + 7] = (-(ild * p.rf) + wn * ilq * p.lf + vid - vod) / p.lf;
            dx[o + 8] = (-(ilq * p.rf) - wn * ild * p.lf + viq - voq) / p.lf;
            dx[o + 9] = wn * voq + (ild - i_out_d) / p.cf;
            dx[o + 10] = -(wn * vod) + (ilq - i_out_q) / p.cf;
            // Coupling inductor, common frame: L di/dt = v' − v_bus − r i + ω_f L J i.
            let vpd_c = c * vp_d - s * vp_q;
            let vpq_c = s * vp_d + c * vp_q;
            let b = ibr.bus;
            dx[o + 11] = (vpd_c - vb[b][0] - igd_c * p.rc) / p.lc + igq_c * wf;
            dx[o + 12] = (vpq_c - vb[b][1] - igq_c * p.rc) / p.lc - igd_c * wf;
        }
        for (j, l) in self.lines.iter().enumerate() {
            if !topo.closed[j] {
                continue;
            }
            let o = self.line_offset(j);
            let wf = omega_f[l.from];
            dx[o] = (vb[l.from][0] - vb[l.to][0] - x[o] * l.r) / l.l + x[o + 1] * wf;
            dx[o + 1] = (vb[l.from][1] - vb[l.to][1] - x[o + 1] * l.r) / l.l - x[o] * wf;
        }
        dx
    }
}

/// Terminal quantities of IBR k at state x, own frame: (v_o, i_out of the IBR, SEI series
/// source voltage v'', SEI shunt source current i'' into the IBR side, grid-side current i_g).
pub struct Terminal {
    pub v: [f64; 2],
    pub i_out: [f64; 2],
    pub v_series: [f64; 2],
    pub i_shunt: [f64; 2],
    pub i_g: [f64; 2],
}

impl System {
    /// The terminal quantities of IBR `k` (SEI sources zero when `sei` is None).
    pub fn terminal(&self, k: usize, x: &[f64], sei: Option<SeiRef>) -> Terminal {
        let o = NI * k;
        let (c, s) = (x[o].cos(), x[o].sin());
        let i_g = [
            c * x[o + 11] + s * x[o + 12],
            -s * x[o + 11] + c * x[o + 12],
        ];
        let v = [x[o + 9], x[o + 10]];
        match (&self.ibrs[k].sei, sei) {
            (Some(z), Some(r)) => {
                let dv = [v[0] - r.v_hat[0], v[1] - r.v_hat[1]];
                let i_shunt = [-z.alpha * dv[0], -z.alpha * dv[1]];
                let i_in = [-i_g[0] + i_shunt[0], -i_g[1] + i_shunt[1]];
                let di = [i_in[0] - r.i_hat[0], i_in[1] - r.i_hat[1]];
                let v_series = [
                    (1.0 - z.kappa) * dv[0] - z.beta * di[0],
                    (1.0 - z.kappa) * dv[1] - z.beta * di[1],
                ];
                Terminal {
                    v,
                    i_out: [-i_in[0], -i_in[1]],
                    v_series,
                    i_shunt,
                    i_g,
                }
            }
            _ => Terminal {
                v,
                i_out: i_g,
                v_series: [0.0; 2],
                i_shunt: [0.0; 2],
                i_g,
            },
        }
    }
}

fn sei_from(
    z: &crate::scenario::SeiSpec,
    base: &Path,
    read: &dyn Fn(&Path) -> std::io::Result<String>,
    field: &str,
    t_end: f64,
) -> Result<Sei, String> {
    let (alpha, beta, kappa) = match (&z.design, z.alpha, z.beta, z.kappa) {
        (Some(d), None, None, None) => {
            let path = resolve(base, d);
            let text = read(&path).map_err(|e| {
                bad(
                    format!("{field}.design"),
                    format!("cannot read {}: {e}", path.display()),
                )
            })?;
            let df = sei_design::design_file::DesignFile::parse(&text).map_err(|e| {
                bad(
                    format!("{field}.design"),
                    format!("{}: {e}", path.display()),
                )
            })?;
            (df.alpha, df.beta, df.kappa)
        }
        (None, Some(a), Some(b), Some(k)) => (a, b, k),
        _ => return Err(bad(
            field.into(),
            "give either \"design\" (a sei-design file) or all of \"alpha\", \"beta\", \"kappa\"",
        )),
    };
    for (f, v) in [("alpha", alpha), ("beta", beta), ("kappa", kappa)] {
        if !v.is_finite() {
            return Err(bad(format!("{field}.{f}"), "must be finite"));
        }
    }
    if !(z.armed_at.is_finite() && z.armed_at >= 0.0 && z.armed_at <= t_end) {
        return Err(bad(
            format!("{field}.armed_at"),
            format!("must be within [0, t_end = {t_end}]"),
        ));
    }
    let noise = match &z.noise {
        None => None,
        Some(n) => {
            if !n.snr_db.is_finite() {
                return Err(bad(format!("{field}.noise.snr_db"), "must be finite"));
            }
            pos(format!("{field}.noise.rate_hz"), n.rate_hz)?;
            Some(Noise {
                snr_db: n.snr_db,
                seed: n.seed,
                rate_hz: n.rate_hz,
            })
        }
    };
    Ok(Sei {
        alpha,
        beta,
        kappa,
        armed_at: z.armed_at,
        noise,
    })
}
