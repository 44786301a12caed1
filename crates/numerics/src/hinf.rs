//! The H∞ norm $\lVert G\rVert_\infty = \sup_\omega \sigma_{\max}(G(j\omega))$ by the
//! Bruinsma–Steinbuch level-set iteration (Bruinsma & Steinbuch 1990, the seed's
//! `bruinsma1990fast`), made robust in the way of SLICOT's AB13DD:
//!
//! 1. the state is balanced by exact powers of two ([`crate::balance`]);
//! 2. $A$ must be Hurwitz (Lemma 3, `lemma: Khalil`), else the gain is infinite and we refuse;
//! 3. the lower bound starts from $\sigma_{\max}$ at $\omega = 0$, $\omega = \infty$
//!    ($\sigma_{\max}(D)$) and each mode's peak estimate ($|\lambda|$ and $\operatorname{Im}\lambda$
//!    of every pole), ranked in modal coordinates; the best three are refined by Brent's
//!    search over the mode's half-power band, those within 1e-4 of the best refined modal
//!    value evaluated directly and the largest kept, so the first level test usually
//!    already confirms the bound. Where a direct evaluation is an LU solve (above 80
//!    states) the best goes first and the others only if its value and the modal form's
//!    largest error seen leave them a chance ([`MODAL_ERROR_MARGIN`]);
//! 4. at the level $\gamma = (1 + \epsilon)\gamma_{lb}$ the imaginary-axis eigenvalues
//!    $j\omega_i$ of $H(\gamma)$ ([`crate::hamiltonian`], a scale-free test, pencil fallback) give
//!    the intervals where $\sigma_{\max} > \gamma$; $\sigma_{\max}$ at their geometric midpoints
//!    raises $\gamma_{lb}$; when there are none, $\gamma$ is an upper bound;
//! 5. the upper bound is confirmed independently ([`crate::riccati`]), and raised slightly if
//!    the confirmation fails.
//!
//! Frequencies are ranked in modal form (or, when its eigenvectors are ill-conditioned, and
//! to choose among the best three, from the orthogonal Hessenberg form of $A$,
//! [`crate::freq::HessenbergResponse`], one $O(n^2)$ solve per frequency, on small systems;
//! on larger ones without a trusted modal form, $\omega = 0$ and the few best candidates by
//! direct LU evaluations, [`RANK_DIRECT_MAX`]);
//! every value that enters $\gamma_{lb}$ is a direct LU
//! evaluation of $\sigma_{\max}(G(j\omega))$ ([`crate::freq::sigma_max_at`]), the most
//! accurate on graded systems, so $\gamma_{lb}$ is witnessed by `peak_rad_s`.

use crate::balance::balance;
use crate::eig::{check_hurwitz, require_hurwitz, spectral_abscissa};
use crate::error::{NumericsError, Result};
use crate::freq::{sigma_max_at, sigma_max_real, HessenbergResponse, Modal};
use crate::hamiltonian::{level_test_keep, AxisTest, LevelMethod, LevelSolver};
use crate::riccati::{verify_decomposed, verify_upper_bound, UpperBoundCheck};
use crate::ss::StateSpace;

/// Options of [`hinf_norm`].
#[derive(Clone, Copy, Debug)]
pub struct HinfOptions {
    /// Target relative width of the bracket, (γ_upper − γ_lower)/γ_lower. Default 1e-9.
    pub rel_tol: f64,
    /// Maximum number of level tests. Default 100.
    pub max_iter: usize,
    /// Confirm the upper bound with the bounded-real Riccati test. Default true.
    pub verify_upper: bool,
    /// Imaginary-axis test of the Hamiltonian eigenvalues.
    pub axis: AxisTest,
    /// Eigensolver of the level test (default: square-reduced, general where it must).
    pub solver: LevelSolver,
}

impl Default for HinfOptions {
    fn default() -> Self {
        Self {
            rel_tol: 1e-9,
            max_iter: 100,
            verify_upper: true,
            axis: AxisTest::default(),
            solver: LevelSolver::default(),
        }
    }
}

/// A certified bracket of the H∞ norm.
#[derive(Clone, Debug, serde::Serialize)]
pub struct HinfNorm {
    /// σ_max(G(j·peak_rad_s)): a value the norm is at least.
    pub gamma_lower: f64,
    /// A level at which H(γ) has no imaginary-axis eigenvalue: the norm is below it.
    pub gamma_upper: f64,
    /// Frequency (rad/s) of the witness; `f64::INFINITY` when the peak is at ω = ∞.
    pub peak_rad_s: f64,
    /// Number of level tests.
    pub iterations: usize,
    /// How the last level test was computed.
    pub method: LevelMethod,
    /// The independent confirmation of `gamma_upper`, if requested.
    pub upper_check: Option<UpperBoundCheck>,
    /// Spectral abscissa of A (max real part of its eigenvalues, < 0).
    pub spectral_abscissa: f64,
    /// The poles (eigenvalues of A, computed on the balanced A), for summaries without a
    /// second eigenvalue computation.
    #[serde(skip)]
    pub poles: Vec<faer::c64>,
}

/// Geometric midpoint of a frequency interval (arithmetic when it touches 0).
fn midpoint(lo: f64, hi: f64) -> f64 {
    if lo > 0.0 && hi > 0.0 {
        (lo * hi).sqrt()
    } else {
        0.5 * (lo + hi)
    }
}

/// The fraction of [`refine_peak`]'s band to which the bracket shrinks against an end of
/// the band before that end is tried as the maximum.
const EDGE_FRACTION: f64 = 1e-2;

/// A local maximum of `f` on `[lo, hi]`, searched in log-frequency by Brent's method
/// (parabolic interpolation safeguarded by golden sections; Brent 1973, *Algorithms for
/// Minimization without Derivatives*, ch. 5). Near a peak σ_max is flat to second order, so
/// locating it to 1e-8 of the search band puts the value within ~1e-15 of the maximum: the
/// stopping tolerance. The result only seeds the lower bound; the level tests certify it.
///
/// When $f$ keeps rising towards an end of the band (the peak lies beyond it), the search
/// would creep to that end by golden sections, about 35 evaluations to reach the
/// tolerance. Instead, once the bracket still touches the band's end and has shrunk to
/// [`EDGE_FRACTION`] of the band, $f$ is evaluated at the end and one search tolerance
/// inside it: if the end is at least the best value found and $f$ falls away from it, the
/// maximum of the bracket is at the end (under the unimodality the search itself assumes)
/// and the end is returned; otherwise the search goes on (a peak just inside the end).
fn refine_peak(f: &dyn Fn(f64) -> f64, lo: f64, hi: f64) -> f64 {
    let g = |x: f64| -f(x.exp());
    let golden = 0.5 * (3.0 - 5f64.sqrt());
    let (lo_log, hi_log) = (lo.ln(), hi.ln());
    let (mut a, mut b) = (lo_log, hi_log);
    let mut edge_checked = false;
    let mut x = a + golden * (b - a);
    let (mut w, mut v) = (x, x);
    let mut fx = g(x);
    let (mut fw, mut fv) = (fx, fx);
    let (mut d, mut e) = (0.0f64, 0.0f64);
    // Relative to the search band (about 8ζ wide in log ω for a mode of damping ζ), so a sharp peak is
    // located as finely, relative to its width, as a broad one.
    let width = b - a;
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        let tol = 1e-8 * width + 4.0 * f64::EPSILON * x.abs();
        if (x - m).abs() <= 2.0 * tol - 0.5 * (b - a) {
            break;
        }
        if !edge_checked && b - a <= EDGE_FRACTION * width {
            let end = if a == lo_log {
                Some(lo_log)
            } else if b == hi_log {
                Some(hi_log)
            } else {
                None
            };
            if let Some(end) = end {
                edge_checked = true;
                let inside = if end == lo_log {
                    end + 2.0 * tol
                } else {
                    end - 2.0 * tol
                };
                let f_end = g(end);
                if f_end <= fx && f_end <= g(inside) {
                    return end.exp();
                }
            }
        }
        let mut parabolic = false;
        if e.abs() > tol {
            let r = (x - w) * (fx - fv);
            let mut q = (x - v) * (fx - fw);
            let mut p = (x - v) * q - (x - w) * r;
            q = 2.0 * (q - r);
            if q > 0.0 {
                p = -p;
            } else {
                q = -q;
            }
            let e_prev = e;
            e = d;
            if p.abs() < (0.5 * q * e_prev).abs() && p > q * (a - x) && p < q * (b - x) {
                d = p / q;
                let u = x + d;
                if u - a < 2.0 * tol || b - u < 2.0 * tol {
                    d = if x < m { tol } else { -tol };
                }
                parabolic = true;
            }
        }
        if !parabolic {
            e = if x < m { b - x } else { a - x };
            d = golden * e;
        }
        let u = if d.abs() >= tol {
            x + d
        } else if d > 0.0 {
            x + tol
        } else {
            x - tol
        };
        let fu = g(u);
        if fu <= fx {
            if u < x {
                b = x;
            } else {
                a = x;
            }
            (v, fv, w, fw, x, fx) = (w, fw, x, fx, u, fu);
        } else {
            if u < x {
                a = u;
            } else {
                b = u;
            }
            if fu <= fw || w == x {
                (v, fv, w, fw) = (w, fw, u, fu);
            } else if fu <= fv || v == x || v == w {
                (v, fv) = (u, fu);
            }
        }
    }
    x.exp()
}

/// Largest normwise backward error of [`crate::freq::Modal::new`]'s solve at which the modal
/// form ranks the candidates (about ε times the condition number of the eigenvector matrix).
/// Measured 2e-16 to 2e-15 on the peer benchmark's systems at 200 and 400 states (both
/// families) and on 996- and 1996-state random models, 0.03 to 0.05 on chains of three
/// identical lags at 400 and 1000 states (2026-12-21). It replaced a comparison with two
/// direct LU evaluations (0.7 s at 2000 states).
pub const MODAL_BACKWARD_MAX: f64 = 1e-8;

/// A contender of the ranking is evaluated by LU after the best one only if its modal value
/// is within this many times the modal form's largest error seen (its backward error, the
/// best contender's relative error) of the best one's direct value. Each such evaluation
/// is an $O(n^3)$ solve (0.65 s at 2000 states); a wrong skip costs a level test, never the
/// bracket.
pub const MODAL_ERROR_MARGIN: f64 = 10.0;

/// Most LU evaluations of the ranking when neither a trusted modal form nor the Hessenberg
/// form is at hand (above [`crate::schur::VECTORS_MAX`] states, when the eigenvectors of $A$
/// fail the modal check: a defective or nearly defective $A$, such as cascaded identical
/// lags), beside the one at $\omega = 0$. Each is an $O(n^3)$ solve; evaluating all $2n + 1$
/// candidates took 75 s at 1000 states (chains of three identical poles) where the work
/// estimate said 3 s.
pub const RANK_DIRECT_MAX: usize = 8;

/// The ranking by direct LU evaluations ([`RANK_DIRECT_MAX`]): $\omega = 0$ (the first
/// candidate) and the candidates the untrusted modal estimate ranks first — finite estimates
/// before the others, then the lightest damping; repeated frequencies (repeated poles) once.
/// A worse start than the modal ranking's costs level tests, never the bracket.
fn direct_ranking(
    sys: &StateSpace,
    cands: &[(f64, f64)],
    modal: Option<&Modal>,
) -> Result<Vec<(f64, f64, f64)>> {
    let estimate = |w: f64| modal.map_or(f64::NAN, |m| m.sigma_max(w));
    let key = |v: f64| if v.is_finite() { v } else { f64::NEG_INFINITY };
    let mut order: Vec<(f64, f64, f64)> = cands
        .iter()
        .skip(1)
        .map(|&(w, z)| (key(estimate(w)), w, z))
        .collect();
    order.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.2.total_cmp(&y.2)));
    let mut points: Vec<(f64, f64)> = cands.first().copied().into_iter().collect();
    for &(_, w, z) in &order {
        if points.len() > RANK_DIRECT_MAX {
            break;
        }
        if !points.iter().any(|p| p.0 == w) {
            points.push((w, z));
        }
    }
    let ws: Vec<f64> = points.iter().map(|p| p.0).collect();
    let values = crate::parallel::map(sys.nstates(), &ws, |w| sigma_max_at(sys, w));
    points
        .iter()
        .zip(values)
        .map(|(&(w, z), v)| Ok((v?, w, z)))
        .collect()
}

/// Computes $\lVert G\rVert_\infty$ with a certified bracket (see the module docs).
///
/// From [`crate::parallel::PARALLEL_MIN`] states the computation runs on a thread of rayon's pool, so the
/// calling thread does not hold one more copy of the matrix-product kernel's per-thread
/// packing buffer (67 MB on the reference machine) beside those of the pool's workers.
pub fn hinf_norm(sys: &StateSpace, opts: &HinfOptions) -> Result<HinfNorm> {
    crate::parallel::on_pool(sys.nstates(), || norm(sys, opts))
}

/// [`hinf_norm`] on the calling thread.
fn norm(sys: &StateSpace, opts: &HinfOptions) -> Result<HinfNorm> {
    if !(opts.rel_tol > 0.0 && opts.rel_tol < 1.0) {
        return Err(NumericsError::Invalid {
            field: "rel_tol".into(),
            detail: "must be in (0, 1)".into(),
        });
    }
    let started = std::time::Instant::now();
    // With `SEI_HINF_DEBUG` set, the time since the start at the end of each stage.
    let stage = |what: &str| {
        if std::env::var_os("SEI_HINF_DEBUG").is_some() {
            eprintln!(
                "hinf: {what} done at {:.3} s",
                started.elapsed().as_secs_f64()
            );
        }
    };
    let sys = balance(sys);
    let sigma_d = sigma_max_real(sys.d())?;
    // Up to `schur::VECTORS_MAX` states one Hessenberg form of A serves the modal form (the
    // QR iteration starts from it) and O(n²) ranking evaluations. Above, faer's blocked
    // eigensolver on A is faster than the unblocked reduction, and an LU evaluation is
    // cheap beside it (measured: docs/performance.md, `hinf_stages`).
    let resp = if sys.nstates() <= crate::schur::VECTORS_MAX {
        Some(HessenbergResponse::new(&sys)?)
    } else {
        None
    };
    let modal = match &resp {
        Some(r) => Modal::from_hessenberg(r),
        None => Modal::new(&sys),
    };
    // σ_max(G(jω)) without the modal form: for ranking, not for the lower bound.
    let rank = |w: f64| match &resp {
        Some(r) => r.sigma_max(w),
        None => sigma_max_at(&sys, w),
    };
    let poles = match &modal {
        Some(m) => {
            let p = m.poles().to_vec();
            check_hurwitz(sys.a(), &p)?;
            p
        }
        None => require_hurwitz(sys.a())?,
    };
    let abscissa = spectral_abscissa(&poles);
    stage("modal form");

    // Starting frequencies: 0, ∞ and each mode's peak estimate; ranked cheaply in modal
    // form, then the best are refined locally and evaluated directly.
    let mut cands: Vec<(f64, f64)> = vec![(0.0, 0.0)]; // (ω, damping ζ of the mode)
    for z in &poles {
        let zeta = -z.re / z.norm();
        if z.im > 0.0 {
            cands.push((z.im, zeta));
            cands.push((z.norm(), zeta));
        } else if z.im == 0.0 {
            cands.push((z.norm(), 1.0));
        }
    }
    // The modal form is trusted for ranking only if its solve is backward stable at the
    // slowest and fastest pole's frequency ([`MODAL_BACKWARD_MAX`]; `Modal::new`, O(n²)), or
    // — built from the Hessenberg form — reproduces that form's evaluation at the first and
    // last candidate frequency to 1e-6; an ill-conditioned eigenvector matrix does neither.
    // Otherwise candidates are evaluated directly (Hessenberg form or LU). (With the
    // largest error seen: backward, or relative.)
    let checked = modal.as_ref().and_then(|m| {
        if let Some(e) = m.backward_error() {
            return (e <= MODAL_BACKWARD_MAX).then_some((m, e));
        }
        let ws = [
            cands.get(1).map_or(1.0, |c| c.0),
            cands.last().map_or(1.0, |c| c.0),
        ];
        let direct = crate::parallel::map(sys.nstates(), &ws, rank);
        let mut worst = 0.0f64;
        for (&w, d) in ws.iter().zip(direct) {
            let d = d.ok()?;
            let e = (m.sigma_max(w) - d).abs() / d.max(f64::MIN_POSITIVE);
            if !(e <= 1e-6) {
                return None;
            }
            worst = worst.max(e);
        }
        Some((m, worst))
    });
    let modal_ok = checked.map(|(m, _)| m);
    let eval = |w: f64| -> f64 {
        match modal_ok {
            Some(m) => m.sigma_max(w),
            None => rank(w).unwrap_or(0.0),
        }
    };
    // Without a trusted modal form or the Hessenberg form every ranking value is an LU
    // evaluation: only a few are made ([`direct_ranking`]), and they are final.
    let direct = modal_ok.is_none() && resp.is_none();
    let mut ranked: Vec<(f64, f64, f64)> = if direct {
        direct_ranking(&sys, &cands, modal.as_ref())?
    } else {
        cands.iter().map(|&(w, z)| (eval(w), w, z)).collect()
    };
    ranked.sort_by(|x, y| y.0.total_cmp(&x.0));
    // The best three, refined, are compared by the ranking evaluator — only those whose
    // trusted modal value is within 1e-4 of the best one (the modal form matched direct
    // evaluations to 1e-6 at two test frequencies; should it be off by more elsewhere, a
    // worse start costs a level test, never the bracket); the winner's value comes from a
    // direct LU solve, the witness of the lower bound (module docs).
    let refined: Vec<(f64, f64)> = ranked
        .iter()
        .take(3)
        .map(|&(v, w, zeta)| {
            if w > 0.0 && modal_ok.is_some() {
                let r = (4.0 * zeta).clamp(1e-9, 0.5);
                let w = refine_peak(&eval, w / (1.0 + r), w * (1.0 + r));
                (eval(w), w)
            } else {
                (v, w)
            }
        })
        .collect();
    let top = refined.iter().fold(f64::NEG_INFINITY, |m, r| m.max(r.0));
    // (A non-finite modal value is never a reason to skip: it is evaluated directly.)
    let mut contenders: Vec<(f64, f64)> = refined
        .iter()
        .filter(|&&(v, _)| {
            !(direct
                || modal_ok.is_some() && v.is_finite() && top.is_finite() && v < top * (1.0 - 1e-4))
        })
        .copied()
        .collect();
    // (σ_max, ω); the direct ranking's values are LU evaluations already.
    let mut best: Option<(f64, f64)> = if direct {
        refined.first().copied()
    } else {
        None
    };
    // When the direct evaluations are LU solves, the best contender goes first; the others
    // only if the modal form's errors seen so far leave them a chance (module docs).
    if let (Some((_, checked_error)), None) = (checked, &resp) {
        let first = contenders
            .iter()
            .copied()
            .filter(|c| c.0.is_finite())
            .max_by(|x, y| x.0.total_cmp(&y.0));
        if let Some((v, w)) = first {
            let s = sigma_max_at(&sys, w)?;
            let error = checked_error.max((s - v).abs() / s.max(f64::MIN_POSITIVE));
            contenders.retain(|&(u, x)| x != w && !(u < s * (1.0 - MODAL_ERROR_MARGIN * error)));
            best = Some((s, w));
        }
    }
    let contenders: Vec<f64> = contenders.iter().map(|c| c.1).collect();
    for (&w, s) in contenders
        .iter()
        .zip(crate::parallel::map(sys.nstates(), &contenders, rank))
    {
        let s = s?;
        if best.is_none_or(|(b, _)| s > b) {
            best = Some((s, w));
        }
    }
    let (mut lb, mut peak) = (sigma_d, f64::INFINITY);
    if let Some((ranked_value, w)) = best {
        // Without the Hessenberg form the ranking evaluator is this LU evaluation already.
        let s = if resp.is_some() {
            sigma_max_at(&sys, w)?
        } else {
            ranked_value
        };
        if s > lb {
            lb = s;
            peak = w;
        }
    }
    stage("ranking");
    if !(lb > 0.0) {
        // G ≡ 0 to working precision.
        return Ok(HinfNorm {
            gamma_lower: 0.0,
            gamma_upper: 0.0,
            peak_rad_s: 0.0,
            iterations: 0,
            method: LevelMethod::Hamiltonian,
            upper_check: None,
            spectral_abscissa: abscissa,
            poles,
        });
    }

    let mut iterations = 0;
    let mut method: Option<LevelMethod>;
    let mut upper_check = None;
    // Each attempt runs the level-set iteration from the current lower bound; if the
    // independent check refuses its upper bound, the next attempt uses a looser
    // imaginary-axis test (catching crossings the previous one missed) and a wider margin.
    let mut attempt = 0;
    let ub = loop {
        let widen = 10f64.powi(attempt);
        let axis = AxisTest {
            rel: opts.axis.rel * widen * widen,
            abs_factor: opts.axis.abs_factor * widen,
        };
        let margin = opts.rel_tol * widen;
        let (level, kept) = loop {
            if iterations >= opts.max_iter {
                return Err(NumericsError::Hinf(format!(
                    "no convergence in {} level tests",
                    opts.max_iter
                )));
            }
            iterations += 1;
            let level = lb + lb * margin;
            // Keep the eigenvectors when they will be needed for the confirmation.
            let (lvl, kept) =
                level_test_keep(&sys, level, sigma_d, &axis, opts.verify_upper, opts.solver)?;
            method = Some(lvl.method);
            stage("level test");
            if std::env::var_os("SEI_HINF_DEBUG").is_some() {
                eprintln!(
                    "hinf: level {level:.15e} {:?} crossings {:?}",
                    lvl.method, lvl.omegas
                );
            }
            if lvl.omegas.is_empty() {
                break (level, kept);
            }
            let w = &lvl.omegas;
            let mut probes: Vec<f64> = w.windows(2).map(|p| midpoint(p[0], p[1])).collect();
            probes.extend_from_slice(w);
            let mut improved = false;
            for &x in &probes {
                let s = sigma_max_at(&sys, x)?;
                if s > lb {
                    improved |= s > level;
                    lb = s;
                    peak = x;
                }
            }
            if !improved {
                // The detected crossings do not lift σ_max above the level: they are the
                // (numerically) tangent pair at the peak, so the level bounds the norm to
                // within the tolerance; the independent check below decides.
                break (level, kept);
            }
        };
        if !opts.verify_upper {
            break level;
        }
        let check = match kept {
            Some(dec) => verify_decomposed(&sys, dec, UpperBoundCheck::new(level))?,
            None => verify_upper_bound(&sys, level, sigma_d)?,
        };
        stage("upper-bound check");
        if std::env::var_os("SEI_HINF_DEBUG").is_some() {
            eprintln!(
                "hinf: check {} ok {} tol {:e} sym {:e} res {:e} {:?}",
                check.method, check.ok, check.tol, check.symmetry, check.residual_rel, check.reason
            );
        }
        if check.ok {
            upper_check = Some(check);
            break level;
        }
        if std::env::var_os("SEI_HINF_DEBUG").is_some() {
            eprintln!(
                "hinf: attempt {attempt}: upper bound {level:e} refused: {:?}",
                check.reason
            );
        }
        attempt += 1;
        if attempt > 4 {
            return Err(NumericsError::Hinf(format!(
                "could not confirm an upper bound near {level:.12e} (lower bound {lb:.12e}): {}",
                check.reason.unwrap_or_default()
            )));
        }
    };
    Ok(HinfNorm {
        gamma_lower: lb,
        gamma_upper: ub,
        peak_rad_s: peak,
        iterations,
        method: method.unwrap_or(LevelMethod::Hamiltonian),
        upper_check,
        spectral_abscissa: abscissa,
        poles,
    })
}

#[cfg(test)]
mod tests {
    use super::{direct_ranking, refine_peak, RANK_DIRECT_MAX};
    use crate::freq::{sigma_max_at, Modal};
    use crate::ss::StateSpace;
    use faer::Mat;
    use std::cell::Cell;

    /// Chains of three identical lags, `n` states, 2 inputs and outputs (seeded entries):
    /// a defective $A$ whose eigenvectors fail the modal check.
    fn chains(n: usize) -> StateSpace {
        let a = Mat::from_fn(n, n, |i, j| {
            if i == j {
                -1.0 - 0.01 * (i / 3) as f64
            } else if j + 1 == i && i % 3 != 0 {
                1.0
            } else {
                0.0
            }
        });
        let b = Mat::from_fn(n, 2, |i, j| ((i * 7 + j * 3) % 11) as f64 / 5.0 - 1.0);
        let c = Mat::from_fn(2, n, |i, j| ((i * 5 + j * 2) % 13) as f64 / 6.0 - 1.0);
        StateSpace::new(a, b, c, Mat::zeros(2, 2)).unwrap()
    }

    /// Above `VECTORS_MAX` states with an untrusted modal form, the ranking evaluates ω = 0
    /// and at most [`RANK_DIRECT_MAX`] distinct candidates, each by the direct LU solve
    /// (the same value), not all 2n + 1; and the norm is still certified, the same as the
    /// general solver's to the bracket.
    #[test]
    fn untrusted_modal_form_ranks_a_few_candidates_directly() {
        let n = 3 * (crate::schur::VECTORS_MAX / 3 + 10);
        let sys = chains(n);
        let sys = crate::balance::balance(&sys);
        let modal = Modal::new(&sys);
        // The model exercises the path: the modal form misses a direct value by > 1e-6,
        // and its solve's backward error is far above the trusted level.
        let m = modal.as_ref().unwrap();
        let w = 1.0;
        let d = sigma_max_at(&sys, w).unwrap();
        assert!((m.sigma_max(w) - d).abs() > 1e-6 * d);
        assert!(m.backward_error().unwrap() > 1e3 * super::MODAL_BACKWARD_MAX);
        let mut cands = vec![(0.0, 0.0)];
        for z in m.poles() {
            cands.push((z.norm(), 1.0));
        }
        assert!(cands.len() > 2 * RANK_DIRECT_MAX);
        let ranked = direct_ranking(&sys, &cands, modal.as_ref()).unwrap();
        assert!(ranked.len() <= RANK_DIRECT_MAX + 1);
        assert_eq!(ranked[0].1, 0.0);
        for (i, r) in ranked.iter().enumerate() {
            assert_eq!(r.0, sigma_max_at(&sys, r.1).unwrap());
            assert!(ranked[..i].iter().all(|q| q.1 != r.1));
        }
        let g = crate::hinf_norm(&sys, &Default::default()).unwrap();
        let general = crate::hinf_norm(
            &sys,
            &crate::HinfOptions {
                solver: crate::hamiltonian::LevelSolver::General,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(g.upper_check.as_ref().is_some_and(|c| c.ok));
        assert!(g.gamma_lower <= general.gamma_upper && general.gamma_lower <= g.gamma_upper);
    }

    /// `f` with a counter of its evaluations.
    fn counted(f: impl Fn(f64) -> f64) -> (impl Fn(f64) -> f64, std::rc::Rc<Cell<usize>>) {
        let n = std::rc::Rc::new(Cell::new(0));
        let m = n.clone();
        (
            move |w| {
                m.set(m.get() + 1);
                f(w)
            },
            n,
        )
    }

    /// An interior peak (a second-order resonance at 2 rad/s, ζ = 0.1, |G| = 1/(2ζ) there)
    /// is located to 1e-7 relative, the value to 1e-13: the edge rule does not fire.
    #[test]
    fn interior_peak_is_located() {
        let zeta = 0.1;
        let g = |w: f64| {
            let u = w / 2.0;
            1.0 / ((1.0 - u * u).powi(2) + (2.0 * zeta * u).powi(2)).sqrt()
        };
        let peak = 2.0 * (1.0 - 2.0 * zeta * zeta).sqrt();
        let (f, evals) = counted(g);
        let w = refine_peak(&f, 1.3, 3.0);
        assert!((w - peak).abs() <= 1e-7 * peak, "{w} vs {peak}");
        assert!((g(w) - g(peak)).abs() <= 1e-13 * g(peak));
        assert!(evals.get() < 30, "{} evaluations", evals.get());
    }

    /// A response that rises towards the band's lower end (the peak is below the band)
    /// returns that end exactly after a few golden sections and two evaluations there (the
    /// end and one tolerance inside) — not the ~36 of creeping to it at the tolerance.
    #[test]
    fn rising_towards_an_end_returns_the_end() {
        for (lo, hi) in [(0.5, 1.125), (3.0, 9.0)] {
            let (f, evals) = counted(|w: f64| 1.0 / (1.0 + w * w).sqrt());
            let w = refine_peak(&f, lo, hi);
            assert!((w - lo).abs() <= 1e-14 * lo, "{w} vs {lo}");
            assert!(evals.get() <= 15, "{} evaluations", evals.get());
            let (f, evals) = counted(|w: f64| w / (1.0 + w));
            let w = refine_peak(&f, lo, hi);
            assert!((w - hi).abs() <= 1e-14 * hi, "{w} vs {hi}");
            assert!(evals.get() <= 15, "{} evaluations", evals.get());
        }
    }

    /// A peak inside the last hundredth of the band, higher than the end, is still found —
    /// also when the end beats every point the search has seen when the rule is tried (a
    /// peak 0.3 % of the band from the end, falling off linearly: the end is within 0.003 of
    /// the peak, a point 0.007 away is not).
    #[test]
    fn a_peak_next_to_the_end_beats_the_end() {
        let band = 2f64.ln();
        for (d, smooth) in [(0.006, true), (0.003, false), (0.001, false)] {
            let p = (d * band).exp();
            let f = |w: f64| {
                let x = (w.ln() - p.ln()).abs();
                if smooth {
                    1.0 - x * x
                } else {
                    1.0 - x
                }
            };
            let w = refine_peak(&f, 1.0, 2.0);
            assert!((w - p).abs() <= 1e-6 * p, "d = {d}: {w} vs {p}");
            let w = refine_peak(&|w: f64| f(2.0 / w), 1.0, 2.0);
            assert!(
                (w - 2.0 / p).abs() <= 1e-6 * p,
                "upper, d = {d}: {w} vs {}",
                2.0 / p
            );
        }
    }
}
