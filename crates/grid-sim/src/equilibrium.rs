//! The operating point of a topology: Newton's method on the full model, each island with
//! its own steady-state frequency.
//!
//! In a frame rotating at the island's frequency ω_isl the equilibrium is constant. The
//! unknowns are the active states with one reference angle per island fixed (the δ of its
//! first connected grid-forming IBR, = 0) and ω_isl in its place; the equations are ẋ = 0
//! with the frame frequency ω_f = ω_isl. A disconnected inverter is an island of its own.
//! The Jacobian is exact (forward-mode AD, [`crate::dual`]). Started from it, a simulation
//! in the ω₀ frame has no transient: the same phasors simply rotate at ω_isl − ω₀.

use crate::dual::{newton, newton_with, Dual, NewtonResult, Scalar};
use crate::dynamics::Frames;
use crate::layout::{droop, filter, gfl, gfm};
use crate::model::{IbrModel, Inverter, SeiRef, System, Topology};
use crate::scenario::Fidelity;
use sei_ibr::params::PowerControl;

/// An operating point.
#[derive(Clone, Debug)]
pub struct Equilibrium {
    /// Full state vector (open lines and disconnected IBRs' coupling currents at zero).
    pub x: Vec<f64>,
    /// Islands (bus indices) and their frequencies (rad/s).
    pub islands: Vec<Vec<usize>>,
    pub island_omega: Vec<f64>,
    /// Frame frequencies of the buses and IBRs (their island's ω).
    pub frames: Frames<f64>,
    /// Newton iterations used and the final max-norm residual of ẋ.
    pub iterations: usize,
    pub residual: f64,
}

/// A flat start: rated voltage, each bus's load shared by the grid-forming IBRs connected
/// there, controller integrators consistent with it. Newton takes it from there.
fn initial_guess(sys: &System, topo: &Topology) -> Vec<f64> {
    let mut x = vec![0.0; sys.nstates()];
    for (k, ibr) in sys.ibrs.iter().enumerate() {
        let o = sys.ibr_offset(k);
        let v0 = ibr.model.v0();
        let b = ibr.bus;
        let formers = sys
            .ibrs
            .iter()
            .enumerate()
            .filter(|(j, y)| y.bus == b && topo.connected[*j] && y.model.is_gfm())
            .count()
            .max(1) as f64;
        let g_rl = topo.rl[b].map_or(0.0, |(r, l)| {
            let x = ibr.model.omega_0() * l;
            r / (r * r + x * x)
        });
        let g = topo.g[b] + g_rl + topo.p[b] / (1.5 * v0 * v0);
        let i_d = match (&ibr.model, topo.connected[k]) {
            (_, false) => 0.0,
            (Inverter::Params(IbrModel::Gfl(p)), true) => 2.0 / 3.0 * p.p_ref / v0,
            (_, true) => v0 * g / formers,
        };
        let m = match &ibr.model {
            Inverter::Params(m) => m,
            Inverter::Fmu(f) => {
                // Its own steady state at its share of the load (δ = 0: its frame is
                // the common one), else its initial states; Newton takes it on.
                let xs = f.steady_state([-i_d, 0.0]).unwrap_or_else(|| f.x0.clone());
                x[o + 1..o + 1 + f.n()].copy_from_slice(&xs);
                if let (true, Some(g)) = (topo.connected[k], sys.ig_index(k)) {
                    x[g] = i_d;
                }
                continue;
            }
        };
        match (m, sys.fidelity) {
            (IbrModel::Gfm(_), Fidelity::Droop) => x[o + droop::P] = 1.5 * v0 * i_d,
            (IbrModel::Gfm(p), Fidelity::Detailed) => {
                let ilq = p.omega_0 * p.cf * v0;
                x[o + gfm::P] = 1.5 * v0 * i_d;
                x[o + gfm::PHI_D] = (i_d - p.f * i_d) / p.kiv.max(1e-9);
                x[o + gfm::PHI_Q] = (ilq - p.omega_0 * p.cf * v0) / p.kiv.max(1e-9);
                x[o + gfm::GAMMA_D] = (v0 + p.rf * i_d) / p.kic.max(1e-9);
                x[o + gfm::GAMMA_Q] = p.rf * ilq / p.kic.max(1e-9);
                x[o + gfm::FILTER + filter::I_LD] = i_d;
                x[o + gfm::FILTER + filter::I_LQ] = ilq;
            }
            (IbrModel::Gfl(p), Fidelity::Detailed) => {
                let ilq = -2.0 / 3.0 * p.q_ref / v0;
                x[o + gfl::GAMMA_D] = (v0 + p.rf * i_d) / p.kic.max(1e-9);
                x[o + gfl::GAMMA_Q] = p.rf * ilq / p.kic.max(1e-9);
                x[o + gfl::FILTER + filter::I_LD] = i_d;
                x[o + gfl::FILTER + filter::I_LQ] = ilq;
            }
            (IbrModel::Gfl(_), Fidelity::Droop) => {}
        }
        if let Some(v) = sys.vo_index(k) {
            x[v] = v0;
        }
        if let (true, Some(g)) = (topo.connected[k], sys.ig_index(k)) {
            x[g] = i_d;
        }
    }
    let v0 = sys.ibrs.first().map_or(311.0, |i| i.model.v0());
    for c in 0..sys.cpl_buses().len() {
        x[sys.cpl_offset(c)] = v0 * v0;
    }
    x
}

/// Groups that share a frame frequency: islands of buses with their connected IBRs, and
/// every disconnected IBR on its own. Each has a reference IBR whose δ is fixed at 0.
struct Groups {
    /// Group of each bus and of each IBR.
    of_bus: Vec<usize>,
    of_ibr: Vec<usize>,
    /// Reference IBR of each group.
    reference: Vec<usize>,
    islands: Vec<Vec<usize>>,
}

fn groups(sys: &System, topo: &Topology) -> crate::Result<Groups> {
    let islands = sys.islands(topo);
    let mut of_bus = vec![0; sys.buses.len()];
    let mut reference = Vec::new();
    for (i, isl) in islands.iter().enumerate() {
        for &b in isl {
            of_bus[b] = i;
        }
        let r = sys
            .ibrs
            .iter()
            .enumerate()
            .position(|(k, ibr)| topo.connected[k] && isl.contains(&ibr.bus) && ibr.model.is_gfm())
            // A black box may form the grid: without a parameter-file GFM, the island's
            // first FMU inverter is the reference (Newton fails if it does not set the
            // frequency).
            .or_else(|| {
                sys.ibrs.iter().enumerate().position(|(k, ibr)| {
                    topo.connected[k] && isl.contains(&ibr.bus) && ibr.model.fmu().is_some()
                })
            })
            .ok_or_else(|| {
                crate::Error::Computation(format!(
                    "island {:?} has no connected grid-forming IBR",
                    isl.iter().map(|&b| &sys.buses[b].name).collect::<Vec<_>>()
                ))
            })?;
        reference.push(r);
    }
    let mut of_ibr = vec![0; sys.ibrs.len()];
    for (k, ibr) in sys.ibrs.iter().enumerate() {
        if topo.connected[k] {
            of_ibr[k] = of_bus[ibr.bus];
        } else {
            of_ibr[k] = reference.len();
            reference.push(k);
        }
    }
    Ok(Groups {
        of_bus,
        of_ibr,
        reference,
        islands,
    })
}

/// Unknowns from which the steady-state Newton solves its steps with the sparse Jacobian
/// ([`crate::sparsity`]) and a sparse LU instead of the dense ones (detailed model).
pub const SPARSE_NEWTON_MIN: usize = 400;

/// Solves ẋ = 0 for `topo` with SEI references `sei` (None: SEI inactive).
pub fn solve(sys: &System, topo: &Topology, sei: &[Option<SeiRef>]) -> crate::Result<Equilibrium> {
    solve_with(sys, topo, sei, SPARSE_NEWTON_MIN)
}

/// [`solve`] with the sparse Newton steps from `sparse_min` unknowns on (`usize::MAX`:
/// always dense; the tests compare the two).
pub fn solve_with(
    sys: &System,
    topo: &Topology,
    sei: &[Option<SeiRef>],
    sparse_min: usize,
) -> crate::Result<Equilibrium> {
    if let Some(e) = sys.dq_refusal() {
        return Err(e);
    }
    let gr = groups(sys, topo)?;
    // A group with an angle-droop inverter runs at that inverter's ω₀ (its angle is held
    // against the common reference), so its frequency is known and no angle is fixed; in
    // any other group the reference inverter's angle is 0 and the frequency is unknown.
    let fixed_w: Vec<Option<f64>> = (0..gr.reference.len())
        .map(|g| {
            sys.ibrs
                .iter()
                .enumerate()
                .find_map(|(k, ibr)| match &ibr.model {
                    Inverter::Params(IbrModel::Gfm(p))
                        if gr.of_ibr[k] == g && p.power_control == PowerControl::Angle =>
                    {
                        Some(p.omega_0)
                    }
                    _ => None,
                })
        })
        .collect();
    let free: Vec<usize> = (0..gr.reference.len())
        .filter(|&g| fixed_w[g].is_none())
        .collect();
    let refs: Vec<usize> = free
        .iter()
        .map(|&g| sys.ibr_offset(gr.reference[g]))
        .collect();
    let active = sys.active_states(topo);
    let unknown: Vec<usize> = active
        .iter()
        .copied()
        .filter(|i| !refs.contains(i))
        .collect();
    let mut x = initial_guess(sys, topo);
    let w0: Vec<f64> = free
        .iter()
        .map(|&g| sys.omega_of(gr.reference[g], &x))
        .collect();
    let names = sys.state_names();
    // Every group's frequency: fixed, or the unknown at its place among the free groups
    // (`wu[i]` is the frequency of group `free[i]`).
    let group_w = |wu: &[Dual]| -> Vec<Dual> {
        let mut w: Vec<Dual> = fixed_w.iter().map(|f| Dual::c(f.unwrap_or(0.0))).collect();
        for (&g, &v) in free.iter().zip(wu) {
            w[g] = v;
        }
        w
    };
    let frames_of = |wu: &[Dual]| {
        let w = group_w(wu);
        Frames {
            bus: gr.of_bus.iter().map(|&g| w[g]).collect(),
            ibr: gr.of_ibr.iter().map(|&g| w[g]).collect(),
        }
    };

    let eval = |u: &[Dual]| -> Vec<Dual> {
        let mut xs: Vec<Dual> = x.iter().map(|&v| Dual::c(v)).collect();
        for &r in &refs {
            xs[r] = Dual::c(0.0);
        }
        for (k, &i) in unknown.iter().enumerate() {
            xs[i] = u[k];
        }
        let f = sys.rhs(topo, &frames_of(&u[unknown.len()..]), sei, &xs);
        active.iter().map(|&i| f[i]).collect()
    };
    let u0: Vec<f64> = unknown
        .iter()
        .map(|&i| x[i])
        .chain(w0.iter().copied())
        .collect();
    // A failed FMU call is why Newton failed (its NaN), and what the user needs to read.
    let fmu_first = |e| sys.fmu_failure().map_or(e, crate::Error::Computation);
    let pattern = (u0.len() >= sparse_min)
        .then(|| crate::sparsity::pattern(sys, topo, &active, &unknown, free.len(), false))
        .flatten();
    let NewtonResult {
        u,
        f,
        iterations,
        residual: res,
    } = match &pattern {
        None => newton(u0, &eval, 60, "steady-state solve").map_err(fmu_first)?,
        Some(p) => {
            let sparse_step = |u: &[f64], r: &[f64]| -> crate::Result<Vec<f64>> {
                use faer::linalg::solvers::Solve;
                let j = crate::sparsity::compressed(p, u, &eval, &|i| names[active[i]].clone())?;
                let Ok(lu) = j.matrix.sp_lu() else {
                    return Ok(vec![f64::NAN; u.len()]); // singular: reported by Newton
                };
                let rhs = faer::Mat::from_fn(u.len(), 1, |a, _| -r[a]);
                let s = lu.solve(&rhs);
                Ok((0..u.len()).map(|a| s[(a, 0)]).collect())
            };
            newton_with(u0, &eval, 60, "steady-state solve", &sparse_step).map_err(fmu_first)?
        }
    };
    if let Some(why) = sys.fmu_failure() {
        return Err(crate::Error::Computation(why));
    }
    let tol = 1e-6;
    if !(res <= tol) {
        let (k, v) =
            f.iter().enumerate().fold(
                (0, 0.0),
                |(kb, vb), (k, v)| if v.abs() > vb { (k, v.abs()) } else { (kb, vb) },
            );
        return Err(crate::Error::Computation(format!(
            "steady-state solve did not converge in {iterations} Newton iterations: residual {v:.3e} in d/dt {}",
            names[active[k]]
        )));
    }
    for (k, &i) in unknown.iter().enumerate() {
        x[i] = u[k];
    }
    for &r in &refs {
        x[r] = 0.0;
    }
    let w: Vec<f64> = group_w(
        &u[unknown.len()..]
            .iter()
            .map(|&v| Dual::c(v))
            .collect::<Vec<_>>(),
    )
    .iter()
    .map(|d| d.v())
    .collect();
    let frames = Frames {
        bus: gr.of_bus.iter().map(|&g| w[g]).collect(),
        ibr: gr.of_ibr.iter().map(|&g| w[g]).collect(),
    };
    let island_omega = w[..gr.islands.len()].to_vec();
    Ok(Equilibrium {
        x,
        islands: gr.islands,
        island_omega,
        frames,
        iterations,
        residual: res,
    })
}
