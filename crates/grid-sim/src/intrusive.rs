//! The intrusive method the seed compares with (Sec. 5.1, reference `tsinghua_condition`:
//! Yang, Liu, Wang, Shen, IEEE Trans. Power Systems 35(3), 2020): angle-droop inverters
//! tuned to a distributed, passivity-like stability condition. The paper's exact inequality
//! was not available to us; this module checks **our reconstruction** of it from the
//! paper's stated framework (each bus's dynamics output-feedback passive with a large enough
//! index against a lossless network), derived in `docs/angle-droop.md`:
//!
//! - the network, Kron-reduced at ω₀ to the inverters' terminal nodes, couples inverters n
//!   and j with weight a_nj = 3/2·V_n·V_j·B_nj (W/rad), B_nj = Im Y_red[n][j] the mutual
//!   susceptance, V the terminal voltages at the stage's equilibrium (peak phase);
//! - an angle droop δ = −m_δ·P_f with the power filter ω_c is output-feedback passive from
//!   −Ṗ to δ̇ with index ρ = 1/m_δ;
//! - the condition, uniform in the angles: ρ_n > 2·Σ_j a_nj for every angle-droop inverter,
//!   i.e. m_δ < 1/(2·Σ_j a_nj); the margin reported is 1 − 2·m_δ·Σ_j a_nj (> 0: it holds).
//!
//! It is a sufficient condition on the slow (power-angle) loop only: it models neither the
//! inner loops nor the network's losses, which the seed itself notes of that method.

use crate::layout::branch;
use crate::model::{IbrModel, System};
use faer::linalg::solvers::Solve;
use faer::{c64, Mat};
use sei_ibr::params::PowerControl;
use serde::Serialize;

/// The condition at one angle-droop inverter.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct AngleDroopCheck {
    pub ibr: String,
    /// Its angle-droop gain m_δ (rad/W) and passivity index ρ = 1/m_δ (W/rad).
    pub m_delta: f64,
    pub index: f64,
    /// Σ_j a_nj over the other connected inverters (W/rad).
    pub coupling: f64,
    /// The largest gain the condition admits, 1/(2·Σ_j a_nj) (rad/W), and the tuning rule's
    /// choice, half of it; `None` for an inverter coupled to no other (any gain holds).
    pub m_delta_max: Option<f64>,
    pub m_delta_tuned: Option<f64>,
    /// 1 − m_δ/m_δ,max; the condition holds when it is positive.
    pub margin: f64,
    pub holds: bool,
}

/// The condition for every connected angle-droop inverter of the topology in force at `t`.
pub fn angle_droop_condition(sys: &System, t: f64) -> crate::Result<Vec<AngleDroopCheck>> {
    let topo = sys.topology_at(t);
    let refs = crate::analysis::sei_refs(sys, t)?;
    let eq = crate::equilibrium::solve(sys, &topo, &refs)?;
    let w0 = sys.omega_0;
    let nb = sys.buses.len();
    let terminals: Vec<usize> = (0..sys.ibrs.len()).filter(|&k| topo.connected[k]).collect();
    let n = nb + terminals.len();
    // Nodal admittance at ω₀: the buses, then the inverters' terminal (filter-capacitor) nodes.
    let mut y = Mat::<c64>::zeros(n, n);
    let mut branch = |a: usize, b: usize, r: f64, l: f64| {
        let yb = c64::new(1.0, 0.0) / c64::new(r, w0 * l);
        y[(a, a)] += yb;
        y[(b, b)] += yb;
        y[(a, b)] -= yb;
        y[(b, a)] -= yb;
    };
    for (j, line) in sys.lines.iter().enumerate() {
        if topo.closed[j] {
            branch(line.from, line.to, line.r, line.l);
        }
    }
    for (i, &k) in terminals.iter().enumerate() {
        let (rc, lc) = sys.ibrs[k].model.coupling();
        branch(nb + i, sys.ibrs[k].bus, rc, lc);
    }
    let v_nom = sys.ibrs.first().map_or(1.0, |i| i.model.v0());
    for b in 0..nb {
        // A constant-power load enters as the impedance it presents at V₀.
        let s = 1.5 * v_nom * v_nom;
        let mut shunt = c64::new(topo.g[b] + topo.p[b] / s, -topo.q[b] / s);
        if let Some((r, l)) = topo.rl[b] {
            shunt += c64::new(1.0, 0.0) / c64::new(r, w0 * l);
        }
        y[(b, b)] += shunt;
    }
    // Kron reduction onto the terminals: Y_TT − Y_TB·Y_BB⁻¹·Y_BT.
    let nt = terminals.len();
    let ybb = Mat::<c64>::from_fn(nb, nb, |r, c| y[(r, c)]);
    let ybt = Mat::<c64>::from_fn(nb, nt, |r, c| y[(r, nb + c)]);
    let x = ybb.partial_piv_lu().solve(&ybt);
    let red = |r: usize, c: usize| {
        let mut v = y[(nb + r, nb + c)];
        for m in 0..nb {
            v -= y[(nb + r, m)] * x[(m, c)];
        }
        v
    };
    let volt = |k: usize| {
        sys.vo_index(k).map_or(sys.ibrs[k].model.v0(), |i| {
            eq.x[i + branch::D].hypot(eq.x[i + branch::Q])
        })
    };
    let mut out = Vec::new();
    for (i, &k) in terminals.iter().enumerate() {
        let Some(IbrModel::Gfm(p)) = sys.ibrs[k].model.params() else {
            continue;
        };
        let (PowerControl::Angle, Some(m_delta)) = (p.power_control, p.m_delta) else {
            continue;
        };
        let coupling: f64 = (0..nt)
            .filter(|&j| j != i)
            .map(|j| 1.5 * volt(k) * volt(terminals[j]) * red(i, j).im.max(0.0))
            .sum();
        if !(coupling.is_finite()) {
            return Err(crate::Error::Computation(format!(
                "{}: the network coupling at t = {t} s is not finite",
                sys.ibrs[k].name
            )));
        }
        let m_delta_max = (coupling > 0.0).then(|| 0.5 / coupling);
        let margin = m_delta_max.map_or(1.0, |m| 1.0 - m_delta / m);
        out.push(AngleDroopCheck {
            ibr: sys.ibrs[k].name.clone(),
            m_delta,
            index: 1.0 / m_delta,
            coupling,
            m_delta_max,
            m_delta_tuned: m_delta_max.map(|m| 0.5 * m),
            margin,
            holds: margin > 0.0,
        });
    }
    Ok(out)
}
