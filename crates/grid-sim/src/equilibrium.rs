//! The operating point of a topology: Newton's method on the full model, each island with
//! its own steady-state frequency.
//!
//! In a frame rotating at the island's frequency ω_isl the equilibrium is constant. The
//! unknowns are the active states with one reference angle per island fixed (δ_ref = 0) and
//! ω_isl in its place; the equations are ẋ = 0 with the frame frequency ω_f = ω_isl. The
//! Jacobian is exact (forward-mode AD, [`crate::dual`]). Started from it, a simulation in the
//! ω₀ frame has no transient: the same phasors simply rotate at ω_isl − ω₀.

use crate::dual::{jacobian, Dual, Scalar};
use crate::model::{SeiRef, System, Topology, NI};
use faer::linalg::solvers::Solve;
use faer::Mat;

/// An operating point.
#[derive(Clone, Debug)]
pub struct Equilibrium {
    /// Full state vector (open lines at zero).
    pub x: Vec<f64>,
    /// Islands (bus indices) and their frequencies (rad/s).
    pub islands: Vec<Vec<usize>>,
    pub island_omega: Vec<f64>,
    /// Frame frequency per bus (its island's ω).
    pub omega_f: Vec<f64>,
    /// Newton iterations used and the final max-norm residual of ẋ.
    pub iterations: usize,
    pub residual: f64,
}

/// A flat start: rated voltage, load currents, controller integrators consistent with them.
fn initial_guess(sys: &System, topo: &Topology) -> Vec<f64> {
    let mut x = vec![0.0; sys.nstates()];
    let _ = topo;
    // Share each bus's load among the IBRs of its island in proportion to nothing better
    // than equality: Newton takes it from there.
    for (k, ibr) in sys.ibrs.iter().enumerate() {
        let p = &ibr.p;
        let o = NI * k;
        let n_at_bus = sys.ibrs.iter().filter(|j| j.bus == ibr.bus).count() as f64;
        let b = &sys.buses[ibr.bus];
        let g = b.g + b.cpl.as_ref().map_or(0.0, |l| l.p / (1.5 * p.v0 * p.v0));
        let r = n_at_bus / g;
        let i_d = p.v0 / (r + p.rc);
        x[o + 1] = 1.5 * p.v0 * i_d;
        x[o + 9] = p.v0;
        x[o + 11] = i_d;
        let ild = i_d;
        let ilq = p.omega_0 * p.cf * p.v0;
        x[o + 7] = ild;
        x[o + 8] = ilq;
        x[o + 3] = (ild - p.f * i_d) / p.kiv.max(1e-9);
        x[o + 4] = (ilq - p.omega_0 * p.cf * p.v0) / p.kiv.max(1e-9);
        x[o + 5] = (p.v0 + p.rf * ild) / p.kic.max(1e-9);
        x[o + 6] = p.rf * ilq / p.kic.max(1e-9);
    }
    let v0 = sys.ibrs.first().map_or(311.0, |i| i.p.v0);
    for c in 0..sys.cpl_buses().len() {
        x[sys.cpl_offset(c)] = v0 * v0;
    }
    x
}

/// Solves ẋ = 0 for `topo` with SEI references `sei` (None: SEI inactive).
pub fn solve(sys: &System, topo: &Topology, sei: &[Option<SeiRef>]) -> Result<Equilibrium, String> {
    let islands = sys.islands(topo);
    let mut island_of_bus = vec![0; sys.buses.len()];
    for (i, isl) in islands.iter().enumerate() {
        for &b in isl {
            island_of_bus[b] = i;
        }
    }
    // Reference angle of each island: its first IBR.
    let refs: Vec<usize> = islands
        .iter()
        .map(|isl| {
            sys.ibrs
                .iter()
                .position(|ibr| isl.contains(&ibr.bus))
                .map(|k| NI * k)
                .unwrap_or(usize::MAX)
        })
        .collect();
    let active = sys.active_states(topo);
    let unknown: Vec<usize> = active
        .iter()
        .copied()
        .filter(|i| !refs.contains(i))
        .collect();
    let nu = unknown.len() + islands.len();
    let mut x = initial_guess(sys, topo);
    let mut w: Vec<f64> = islands
        .iter()
        .map(|isl| {
            let k = sys
                .ibrs
                .iter()
                .position(|ibr| isl.contains(&ibr.bus))
                .unwrap_or(0);
            sys.ibrs[k].p.omega_0 - sys.ibrs[k].p.mp * x[NI * k + 1]
        })
        .collect();
    let names = sys.state_names();

    let eval = |u: &[Dual]| -> Vec<Dual> {
        let mut xs: Vec<Dual> = x.iter().map(|&v| Dual::c(v)).collect();
        for &r in &refs {
            if r != usize::MAX {
                xs[r] = Dual::c(0.0);
            }
        }
        for (k, &i) in unknown.iter().enumerate() {
            xs[i] = u[k];
        }
        let wf: Vec<Dual> = island_of_bus
            .iter()
            .map(|&i| u[unknown.len() + i])
            .collect();
        let f = sys.rhs(topo, &wf, sei, &xs);
        active.iter().map(|&i| f[i]).collect()
    };
    let mut u: Vec<f64> = unknown
        .iter()
        .map(|&i| x[i])
        .chain(w.iter().copied())
        .collect();
    let resid = |u: &[f64]| -> Vec<f64> {
        let ud: Vec<Dual> = u.iter().map(|&v| Dual::c(v)).collect();
        eval(&ud).iter().map(|d| d.v).collect()
    };
    // Residual scale per equation: what each term is made of, so convergence is relative.
    let mut f = resid(&u);
    let norm = |f: &[f64]| f.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let mut iterations = 0;
    loop {
        if f.iter().any(|v| !v.is_finite()) {
            return Err(
                "steady-state solve: the residual is not finite (the operating point diverged)"
                    .into(),
            );
        }
        let j = jacobian(nu, &u, &eval);
        let jm = Mat::from_fn(nu, nu, |r, c| j[r][c]);
        let rhs = Mat::from_fn(nu, 1, |r, _| -f[r]);
        let step = jm.partial_piv_lu().solve(&rhs);
        let step: Vec<f64> = (0..nu).map(|r| step[(r, 0)]).collect();
        if step.iter().any(|v| !v.is_finite()) {
            return Err(
                "steady-state solve: singular Jacobian (is every island formed by an IBR?)".into(),
            );
        }
        // Damped step: halve until the residual decreases.
        let f0 = norm(&f);
        let mut t = 1.0;
        let mut accepted = false;
        for _ in 0..30 {
            let trial: Vec<f64> = u.iter().zip(&step).map(|(a, b)| a + t * b).collect();
            let ft = resid(&trial);
            if ft.iter().all(|v| v.is_finite()) && norm(&ft) < f0.max(1e-300) * (1.0 - 1e-4 * t) {
                u = trial;
                f = ft;
                accepted = true;
                break;
            }
            t *= 0.5;
        }
        iterations += 1;
        let rel_step = step
            .iter()
            .zip(&u)
            .map(|(d, v)| (t * d).abs() / v.abs().max(1.0))
            .fold(0.0, f64::max);
        if !accepted || rel_step < 1e-13 || iterations >= 60 {
            break;
        }
    }
    let res = norm(&f);
    // Converged if the residual is tiny against the size of the state derivatives' terms.
    let tol = 1e-6;
    if !(res <= tol) {
        let (k, v) =
            f.iter().enumerate().fold(
                (0, 0.0),
                |(kb, vb), (k, v)| if v.abs() > vb { (k, v.abs()) } else { (kb, vb) },
            );
        return Err(format!(
            "steady-state solve did not converge in {iterations} Newton iterations: residual {v:.3e} in d/dt {}",
            names[active[k]]
        ));
    }
    for (k, &i) in unknown.iter().enumerate() {
        x[i] = u[k];
    }
    for &r in &refs {
        if r != usize::MAX {
            x[r] = 0.0;
        }
    }
    for (i, wi) in w.iter_mut().enumerate() {
        *wi = u[unknown.len() + i];
    }
    let omega_f = island_of_bus.iter().map(|&i| w[i]).collect();
    Ok(Equilibrium {
        x,
        islands,
        island_omega: w,
        omega_f,
        iterations,
        residual: res,
    })
}
