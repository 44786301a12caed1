//! Small-signal analysis at the equilibrium of the topology in force at a time T:
//! eigenvalues, damping ratios, frequencies and participation factors naming the states.
//!
//! Each island has one eigenvalue at 0 from the angle reference (rotating every δ of an
//! island and its network currents together is a symmetry). It is identified — |λ| tiny
//! and the mode made of δ states — and excluded from the stability verdict.

use crate::dual::{jacobian, Dual, Scalar};
use crate::equilibrium::{solve, Equilibrium};
use crate::model::{SeiRef, System};
use faer::linalg::solvers::Solve;
use faer::{c64, Mat};
use serde::Serialize;

/// A state's share of a mode.
#[derive(Clone, Debug, Serialize)]
pub struct Participation {
    pub state: String,
    pub factor: f64,
}

/// One eigenvalue.
#[derive(Clone, Debug, Serialize)]
pub struct Mode {
    pub re: f64,
    pub im: f64,
    /// −Re λ/|λ| (1 for a real negative eigenvalue).
    pub damping: f64,
    /// |Im λ|/2π.
    pub freq_hz: f64,
    /// The island angle-reference eigenvalue (excluded from the verdict).
    pub angle_reference: bool,
    /// The states that participate most (normalised participation factors, largest first).
    pub participation: Vec<Participation>,
}

/// The analysis of one topology.
#[derive(Clone, Debug, Serialize)]
pub struct Analysis {
    pub t: f64,
    /// Islands as bus names, with their steady-state frequency (rad/s).
    pub islands: Vec<IslandInfo>,
    pub eigenvalues: Vec<Mode>,
    /// Every eigenvalue but the angle references has Re λ < 0.
    pub stable: bool,
    /// Largest real part over the eigenvalues but the angle references.
    pub max_real_eig: f64,
    /// Newton iterations and residual of the equilibrium.
    pub newton_iterations: usize,
    pub newton_residual: f64,
    /// The equilibrium's states, by name.
    pub equilibrium: Vec<(String, f64)>,
}

impl Analysis {
    /// The equilibrium value of a state by name (e.g. `IBR2.P`); `None` for a state that
    /// is not active in this topology (an open line's current).
    pub fn state(&self, name: &str) -> Option<f64> {
        self.equilibrium
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| *v)
    }
}

/// An island.
#[derive(Clone, Debug, Serialize)]
pub struct IslandInfo {
    pub buses: Vec<String>,
    pub omega: f64,
    pub freq_hz: f64,
}

/// SEI references in force at time t: the operating point of the topology at each SEI's
/// arming time (without SEIs acting); `None` for SEIs not armed yet.
pub fn sei_refs(sys: &System, t: f64) -> crate::Result<Vec<Option<SeiRef>>> {
    if let Some(e) = sys.dq_refusal() {
        return Err(e);
    }
    let none = vec![None; sys.ibrs.len()];
    let mut cache: Vec<(f64, Equilibrium)> = Vec::new();
    let mut out = none.clone();
    for (k, ibr) in sys.ibrs.iter().enumerate() {
        let Some(z) = &ibr.sei else { continue };
        if z.armed_at > t {
            continue;
        }
        let topo = sys.topology_at(z.armed_at);
        let eq = match cache.iter().find(|(ta, _)| *ta == z.armed_at) {
            Some((_, e)) => e.clone(),
            None => {
                let e = solve(sys, &topo, &none).map_err(|e| {
                    crate::Error::Computation(format!("at SEI arming time {}: {e}", z.armed_at))
                })?;
                cache.push((z.armed_at, e.clone()));
                e
            }
        };
        let net = sys.network(&topo, &eq.x);
        let t = sys.terminal_at(k, &eq.x, &net, &none);
        out[k] = Some(SeiRef {
            v_hat: t.v,
            i_hat: [-t.i_out[0], -t.i_out[1]],
        });
    }
    Ok(out)
}

/// Every SEI's references, solved once (one equilibrium per distinct arming time): a run
/// or a sweep takes those in force at each of its times from here instead of solving the
/// same equilibria again for each segment or stage.
#[derive(Clone, Debug)]
pub struct SeiRefs(Vec<Option<SeiRef>>);

impl SeiRefs {
    /// The references of every SEI of `sys` that arms by its `t_end`.
    pub fn of(sys: &System) -> crate::Result<SeiRefs> {
        Ok(SeiRefs(sei_refs(sys, sys.t_end)?))
    }

    /// Those in force at `t` (the SEIs armed by then): [`sei_refs`]`(sys, t)`.
    pub fn at(&self, sys: &System, t: f64) -> Vec<Option<SeiRef>> {
        self.0
            .iter()
            .zip(&sys.ibrs)
            .map(|(r, ibr)| r.filter(|_| ibr.sei.as_ref().is_some_and(|z| z.armed_at <= t)))
            .collect()
    }
}

/// Linearises at the equilibrium of the topology in force at `t` and analyses the modes.
pub fn analyse(sys: &System, t: f64) -> crate::Result<Analysis> {
    let a = analyse_unchecked(sys, t);
    fmu_calls_ok(sys)?;
    let a = a?;
    let finite = a.max_real_eig.is_finite()
        && a.eigenvalues.iter().all(|m| {
            m.re.is_finite()
                && m.im.is_finite()
                && m.participation.iter().all(|p| p.factor.is_finite())
        });
    if !finite {
        return Err(crate::Error::Computation(format!(
            "the eigenvalues at t = {t} s are not finite: the linearisation overflows (extreme parameters)"
        )));
    }
    Ok(a)
}

/// The stability verdict of one topology without its modes: what a sweep needs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Verdict {
    /// Largest real part over the eigenvalues but the angle references.
    pub max_real_eig: f64,
    /// Damping ratio −Re λ/|λ| of that eigenvalue.
    pub damping: f64,
    /// Angle-reference eigenvalues excluded (one per island whose frequency is free).
    pub angle_references: usize,
}

/// [`analyse`]'s verdict from the eigenvalues alone (no eigenvectors, no participation
/// factors), with the Jacobian compressed by colouring where the model allows
/// ([`crate::sparsity`]): about 3× cheaper, for sweeps. Without eigenvectors an angle
/// reference is told by its modulus: of the eigenvalues with |λ| < 10⁻⁷·max|λ|, the
/// smallest, at most one per frequency group (island or disconnected inverter), are
/// excluded. `analysis::tests` and `tests/sweep.rs` check it equals [`analyse`].
pub fn verdict(sys: &System, t: f64) -> crate::Result<Verdict> {
    verdict_with(sys, t, &sei_refs(sys, t)?)
}

/// [`verdict`] with the SEI references in force at `t` given ([`sei_refs`]): a sweep
/// solves them once for all stages.
pub fn verdict_with(sys: &System, t: f64, refs: &[Option<SeiRef>]) -> crate::Result<Verdict> {
    let v = verdict_unchecked(sys, t, refs);
    fmu_calls_ok(sys)?;
    v
}

/// A failed FMU call turns the Jacobian to NaN: its error is what to report.
fn fmu_calls_ok(sys: &System) -> crate::Result<()> {
    match sys.fmu_failure() {
        Some(why) => Err(crate::Error::Computation(why)),
        None => Ok(()),
    }
}

/// The eigenvalues of `a` after balancing ([`sei_numerics::balance::matrix_scales`]).
fn balanced_eigenvalues(a: &Mat<f64>) -> Result<Vec<c64>, faer::linalg::evd::EvdError> {
    let t = sei_numerics::balance::matrix_scales(a);
    sei_numerics::balance::similarity(a, &t).eigenvalues()
}

fn verdict_unchecked(sys: &System, t: f64, refs: &[Option<SeiRef>]) -> crate::Result<Verdict> {
    let l = linearise_with(sys, t, refs.to_vec())?;
    let n = l.active.len();
    let f = rhs_active(sys, &l);
    let no_convergence =
        || crate::Error::Computation("eigenvalues of the Jacobian did not converge".to_string());
    let lam: Vec<c64> = match crate::sparsity::jacobian(sys, &l.topo, &l.active, &l.xa, &f)? {
        // Block diagonal by islands (and disconnected inverters): the eigenvalues of
        // each block, cubic in the block's size, not the whole system's.
        Some(j) => {
            let mut lam = Vec::with_capacity(n);
            let d = j.matrix.to_dense();
            for block in crate::sparsity::components(&j.matrix) {
                let b = Mat::from_fn(block.len(), block.len(), |r, c| d[(block[r], block[c])]);
                lam.extend(balanced_eigenvalues(&b).map_err(|_| no_convergence())?);
            }
            lam
        }
        None => {
            let j = jacobian(n, &l.xa, &f);
            balanced_eigenvalues(&Mat::from_fn(n, n, |r, c| j[r][c]))
                .map_err(|_| no_convergence())?
        }
    };
    let scale = lam.iter().map(|z| z.norm()).fold(0.0, f64::max).max(1.0);
    let groups = l.eq.islands.len() + l.topo.connected.iter().filter(|c| !**c).count();
    let mut by_modulus: Vec<usize> = (0..lam.len()).collect();
    by_modulus.sort_by(|&a, &b| lam[a].norm().total_cmp(&lam[b].norm()));
    let excluded: Vec<usize> = by_modulus
        .into_iter()
        .take(groups)
        .take_while(|&k| lam[k].norm() < 1e-7 * scale)
        .collect();
    let worst = (0..lam.len())
        .filter(|k| !excluded.contains(k))
        .max_by(|&a, &b| lam[a].re.total_cmp(&lam[b].re));
    let (max_real_eig, damping) = match worst {
        Some(k) if lam[k].re.is_finite() && lam[k].im.is_finite() => {
            let z = lam[k];
            (z.re, if z.norm() > 0.0 { -z.re / z.norm() } else { 0.0 })
        }
        Some(_) => {
            return Err(crate::Error::Computation(format!(
                "the eigenvalues at t = {t} s are not finite: the linearisation overflows (extreme parameters)"
            )))
        }
        None => (f64::NEG_INFINITY, 1.0),
    };
    Ok(Verdict {
        max_real_eig,
        damping,
        angle_references: excluded.len(),
    })
}

/// How the eigenvalues were computed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Method {
    /// Every eigenvalue, dense (the default).
    Dense,
    /// The `count` rightmost found by shift-invert Arnoldi on the sparse Jacobian
    /// ([`sei_numerics::eigs`]), at the shifts [`SPARSE_SHIFTS`].
    Sparse { count: usize },
}

/// Shifts of the sparse eigenanalysis, 1 + jω: ω from 0 to beyond the inverters' fastest
/// controllers (rad/s). The real part 1 keeps the shift off the angle references' exact 0.
pub const SPARSE_SHIFTS: [f64; 6] = [0.0, 60.0, 400.0, 2000.0, 8000.0, 30000.0];

/// What the sparse eigenanalysis did and found.
#[derive(Clone, Debug, Serialize)]
pub struct SparseInfo {
    pub states: usize,
    pub nonzeros: usize,
    /// Right-hand-side evaluations of the compressed Jacobian.
    pub colours: usize,
    pub shifts: Vec<sei_numerics::eigs::ShiftReport>,
    /// Eigenvalues found over all shifts (conjugates included), before keeping `count`.
    pub found: usize,
    pub max_residual: f64,
}

/// The linearisation at the equilibrium of the topology in force at `t`, and what names it.
struct Linearised {
    eq: Equilibrium,
    active: Vec<usize>,
    names: Vec<String>,
    xa: Vec<f64>,
    topo: crate::model::Topology,
    refs: Vec<Option<SeiRef>>,
}

fn linearise(sys: &System, t: f64) -> crate::Result<Linearised> {
    linearise_with(sys, t, sei_refs(sys, t)?)
}

fn linearise_with(sys: &System, t: f64, refs: Vec<Option<SeiRef>>) -> crate::Result<Linearised> {
    let topo = sys.topology_at(t);
    let eq = solve(sys, &topo, &refs)?;
    let active = sys.active_states(&topo);
    let xa: Vec<f64> = active.iter().map(|&i| eq.x[i]).collect();
    Ok(Linearised {
        eq,
        active,
        names: sys.state_names(),
        xa,
        topo,
        refs,
    })
}

/// The right-hand side on the active states, over dual numbers.
fn rhs_active<'a>(sys: &'a System, l: &'a Linearised) -> impl Fn(&[Dual]) -> Vec<Dual> + 'a {
    let wf = crate::dynamics::Frames {
        bus: l.eq.frames.bus.iter().map(|&w| Dual::c(w)).collect(),
        ibr: l.eq.frames.ibr.iter().map(|&w| Dual::c(w)).collect(),
    };
    move |u: &[Dual]| -> Vec<Dual> {
        let mut xs: Vec<Dual> = l.eq.x.iter().map(|&v| Dual::c(v)).collect();
        for (k, &i) in l.active.iter().enumerate() {
            xs[i] = u[k];
        }
        let d = sys.rhs(&l.topo, &wf, &l.refs, &xs);
        l.active.iter().map(|&i| d[i]).collect()
    }
}

/// A mode from its eigenvalue and right and left eigenvectors (any scaling).
fn mode_of(l: &Linearised, z: c64, v: &[c64], w: &[c64], scale: f64) -> Mode {
    let n = v.len();
    let mut part: Vec<(usize, f64)> = (0..n).map(|k| (k, (v[k] * w[k]).norm())).collect();
    let total: f64 = part.iter().map(|p| p.1).sum::<f64>().max(f64::MIN_POSITIVE);
    for p in &mut part {
        p.1 /= total;
    }
    let delta_share: f64 = part
        .iter()
        .filter(|p| l.names[l.active[p.0]].ends_with(".delta"))
        .map(|p| p.1)
        .sum();
    part.sort_by(|a, b| b.1.total_cmp(&a.1));
    Mode {
        re: z.re,
        im: z.im,
        damping: if z.norm() > 0.0 {
            -z.re / z.norm()
        } else {
            0.0
        },
        freq_hz: z.im.abs() / (2.0 * std::f64::consts::PI),
        angle_reference: z.norm() < 1e-7 * scale && delta_share > 0.5,
        participation: part
            .iter()
            .take(4)
            .map(|&(k, fct)| Participation {
                state: l.names[l.active[k]].clone(),
                factor: fct,
            })
            .collect(),
    }
}

/// The analysis from the modes.
fn assemble(sys: &System, t: f64, l: &Linearised, mut modes: Vec<Mode>) -> Analysis {
    modes.sort_by(|a, b| b.re.total_cmp(&a.re).then(b.im.total_cmp(&a.im)));
    let max_real_eig = modes
        .iter()
        .filter(|m| !m.angle_reference)
        .map(|m| m.re)
        .fold(f64::NEG_INFINITY, f64::max);
    let islands =
        l.eq.islands
            .iter()
            .zip(&l.eq.island_omega)
            .map(|(isl, &w)| IslandInfo {
                buses: isl.iter().map(|&b| sys.buses[b].name.clone()).collect(),
                omega: w,
                freq_hz: w / (2.0 * std::f64::consts::PI),
            })
            .collect();
    Analysis {
        t,
        islands,
        stable: max_real_eig < 0.0,
        max_real_eig,
        eigenvalues: modes,
        newton_iterations: l.eq.iterations,
        newton_residual: l.eq.residual,
        equilibrium: l
            .active
            .iter()
            .map(|&i| (l.names[i].clone(), l.eq.x[i]))
            .collect(),
    }
}

fn analyse_unchecked(sys: &System, t: f64) -> crate::Result<Analysis> {
    let l = linearise(sys, t)?;
    let n = l.active.len();
    let f = rhs_active(sys, &l);
    let j = jacobian(n, &l.xa, &f);
    let jm = Mat::from_fn(n, n, |r, c| j[r][c]);
    // Balanced first (faer's eigensolver does not): its backward error is then ε‖T⁻¹JT‖,
    // orders of magnitude below ε‖J‖ for these Jacobians (entries from 1e-3 to 1e7).
    let t_bal = sei_numerics::balance::matrix_scales(&jm);
    let eig = sei_numerics::balance::similarity(&jm, &t_bal)
        .eigen()
        .map_err(|_| {
            crate::Error::Computation(
                "eigendecomposition of the Jacobian did not converge".to_string(),
            )
        })?;
    let v: Mat<c64> = Mat::from_fn(n, n, |r, c| eig.U()[(r, c)] * t_bal[r]);
    let lam: Vec<c64> = eig.S().column_vector().iter().copied().collect();
    let eye = Mat::<c64>::from_fn(n, n, |r, c| {
        if r == c {
            c64::new(1.0, 0.0)
        } else {
            c64::new(0.0, 0.0)
        }
    });
    let w = v.partial_piv_lu().solve(&eye); // rows: left eigenvectors
    let scale = lam.iter().map(|z| z.norm()).fold(0.0, f64::max).max(1.0);
    let modes = (0..n)
        .map(|m| {
            let vm: Vec<c64> = (0..n).map(|k| v[(k, m)]).collect();
            let wm: Vec<c64> = (0..n).map(|k| w[(m, k)]).collect();
            mode_of(&l, lam[m], &vm, &wm, scale)
        })
        .collect();
    Ok(assemble(sys, t, &l, modes))
}

/// The eigenvalues nearest each of [`SPARSE_SHIFTS`] (`count` per shift) by shift-invert
/// Arnoldi on the sparse Jacobian, with participation factors from left eigenvectors
/// (inverse iteration on the transpose), and what the sparse path did. Complete inside each
/// shift's disk ([`SparseInfo::shifts`]); the verdict is over the eigenvalues found. The
/// droop-only model is refused (its Jacobian is dense).
pub fn analyse_sparse(sys: &System, t: f64, count: usize) -> crate::Result<(Analysis, SparseInfo)> {
    let a = analyse_sparse_unchecked(sys, t, count);
    fmu_calls_ok(sys)?;
    a
}

fn analyse_sparse_unchecked(
    sys: &System,
    t: f64,
    count: usize,
) -> crate::Result<(Analysis, SparseInfo)> {
    if count == 0 {
        return Err(crate::Error::Usage("--count: at least 1".into()));
    }
    let l = linearise(sys, t)?;
    let n = l.active.len();
    let f = rhs_active(sys, &l);
    let jac = crate::sparsity::jacobian(sys, &l.topo, &l.active, &l.xa, &f)?.ok_or_else(|| {
        crate::Error::Usage(
            "--sparse: the droop-only model's Jacobian is dense; drop --sparse".into(),
        )
    })?;
    let a = jac.matrix.as_ref();
    let shifts: Vec<c64> = SPARSE_SHIFTS.iter().map(|&w| c64::new(1.0, w)).collect();
    let opts = sei_numerics::eigs::EigsOptions {
        count: count.min(n),
        ..Default::default()
    };
    let num = |e: sei_numerics::NumericsError| {
        crate::Error::Computation(format!("sparse eigenanalysis: {e}"))
    };
    let (pairs, reports) = sei_numerics::eigs::shift_invert(a, &shifts, &opts).map_err(num)?;
    let scale = pairs
        .iter()
        .map(|p| p.lambda.norm())
        .fold(0.0, f64::max)
        .max(1.0);
    // One sparse LU per left eigenvector: on every core.
    use rayon::prelude::*;
    let modes = pairs
        .par_iter()
        .map(|p| {
            let w = sei_numerics::eigs::left_vector(a, p.lambda).map_err(num)?;
            Ok(mode_of(&l, p.lambda, &p.vector, &w, scale))
        })
        .collect::<crate::Result<Vec<Mode>>>()?;
    let info = SparseInfo {
        states: n,
        nonzeros: jac.nnz,
        colours: jac.colours,
        max_residual: pairs.iter().map(|p| p.residual).fold(0.0, f64::max),
        found: pairs.len(),
        shifts: reports,
    };
    Ok((assemble(sys, t, &l, modes), info))
}
