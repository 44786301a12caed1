#!/usr/bin/env python3
"""Reference H-infinity norms from SLICOT AB13DD for the Rust H-inf solver tests.

What it does
------------
Builds a deterministic battery (numpy ``default_rng`` with fixed seeds) of
continuous-time, Hurwitz-stable state-space systems ``(A, B, C, D)`` and, for
each one, computes the H-infinity norm and the peak frequency with SLICOT
AB13DD (through ``slycot.ab13dd``; this is the same routine that
``control.linfnorm`` calls).  The battery covers

* random dense systems of various n, m, p (n = 1 ... 200, incl. n = 100, 200),
* lightly damped modal systems (damping ratio down to 1e-6), built from real
  2x2 modal blocks and a random well-conditioned similarity transform,
* widely spread time scales (poles from 1e-3 to 1e5 rad/s),
* badly scaled systems (state scaling T = diag(1e-4 .. 1e4):
  T A T^-1, T B, C T^-1),
* non-square systems with nonzero D (m=3,p=2; m=1,p=4; ...),
* SISO n = 1 and n = 2 cases with closed-form norms.

Every reference is cross-checked before the file is written:

* an independent estimate of the norm of the *stored* matrices: a dense
  float64 frequency sweep (balanced complex Schur form; log grid + fine linear
  grids around every lightly damped pole) whose best local maxima are refined
  by golden section -- for n <= 30 the refinement is done with a 30-digit
  mpmath solve, so float64 evaluation error is out of the picture -- must
  satisfy ``crosscheck <= gamma * (1 + 1e-9)``,
* sigma_max(G(j*peak)) (same evaluator) must reproduce gamma to 1e-9,
* where a system was obtained by a similarity transform of a simpler one,
  AB13DD on the simpler one must agree to 1e-6 (loose: the transformed
  matrices are rounded),
* closed-form SISO norms must agree to 1e-6.

Three systems are flagged ill-conditioned in build_battery() (slack 1e-7
instead of 1e-9): their stored float64 matrices make any float64 evaluation
of G(jw) at the peak accurate to ~1e-8 only, and AB13DD is off by 2e-9 .. 3e-8
there.  The script prints a table and exits non-zero if any check fails (the
JSON is then not written).

Output: ``tests/data/hinf_battery.json`` -- a JSON array, one system per line:
``{"name", "a", "b", "c", "d", "reference": {"gamma", "peak_rad_s", "tool",
"tol", "crosscheck_gamma", "crosscheck"}}``; matrices are lists of rows (b is
n x m, c is p x n, d is p x m, always 2-D), floats are written with Python's
shortest round-trip repr.  ``gamma``/``peak_rad_s`` are AB13DD's;
``crosscheck_gamma`` is the independent estimate above and ``crosscheck``
names its method (extra fields; readers that only need the AB13DD value can
ignore them).

About the AB13DD reference value
--------------------------------
AB13DD (Bruinsma-Steinbuch) returns GPEAK = sigma_max(G(j*FPEAK)), i.e. an
attained gain, which is a *lower bound*; it stops when the Hamiltonian for
gamma = (1 + TOL) * GPEAK has no imaginary-axis eigenvalue, so (up to
rounding and its axis-detection threshold) the true norm lies in
[gamma, (1 + tol) * gamma].  FPEAK is in rad/s for continuous time.  We call
it with EQUIL='S' (balancing; what control.linfnorm does), JOBE='I',
JOBD='Z' when D == 0 else 'D', and TOL = 1e-13.

How to run
----------
    pip install control slycot scipy numpy
    python3 scripts/ab13dd_reference.py            # from the repository root
    python3 scripts/ab13dd_reference.py --out other.json

Versions used to produce the committed file: Python 3.11.7, numpy 2.4.6,
scipy 1.17.1, slycot 0.7.1 (bundled scipy-openblas), control 0.10.2.
(The generated matrices depend only on numpy's PCG64 stream and on a few
LAPACK calls (QR, matrix products); a different BLAS may change the last bits
of the matrices, and the references then change accordingly, which is fine
because references are always recomputed for the exact matrices stored.)
"""

import argparse
import json
import math
import os
import sys

import numpy as np
import scipy
import scipy.linalg as sla
from scipy.optimize import minimize_scalar
import slycot
import mpmath

TOL = 1e-13
SWEEP_SLACK = 1e-9  # sweep max must be <= gamma * (1 + SWEEP_SLACK)
ILL_SLACK = 1e-7    # ... for systems flagged ill_conditioned (see build_battery)
MP_MAX_N = 30       # cross-check in extended precision up to this order
MP_DPS = 30
TOOL = "slycot ab13dd %s" % slycot.__version__

# --------------------------------------------------------------------------
# building blocks
# --------------------------------------------------------------------------


def rand_orth(rng, n):
    """Haar-distributed random orthogonal matrix."""
    q, r = np.linalg.qr(rng.standard_normal((n, n)))
    return q * np.sign(np.diag(r))


def well_conditioned_similarity(rng, n, cond=10.0):
    """T = Q1 diag(s) Q2^T with singular values in [1, cond]; returns (T, T^-1)."""
    if n == 1:
        t = np.array([[1.0 + rng.random()]])
        return t, np.array([[1.0 / t[0, 0]]])
    q1 = rand_orth(rng, n)
    q2 = rand_orth(rng, n)
    s = np.logspace(0.0, math.log10(cond), n)
    rng.shuffle(s)
    t = (q1 * s) @ q2.T
    tinv = (q2 / s) @ q1.T
    return t, tinv


def modal_matrix(wn, zeta, real_poles=()):
    """Real block-diagonal A: one 2x2 block per (wn, zeta), then real poles."""
    blocks = []
    for w, z in zip(wn, zeta):
        sig = -z * w
        wd = w * math.sqrt(1.0 - z * z)
        blocks.append(np.array([[sig, wd], [-wd, sig]]))
    for p in real_poles:
        blocks.append(np.array([[p]]))
    return sla.block_diag(*blocks)


def random_dense_stable(rng, n, margin=None):
    """Random dense A shifted so that max Re(eig) = -margin."""
    a = rng.standard_normal((n, n)) / math.sqrt(n)
    if margin is None:
        margin = 0.05 + 0.5 * rng.random()
    shift = np.max(np.linalg.eigvals(a).real) + margin
    return a - shift * np.eye(n)


def rand_bcd(rng, n, m, p, d_scale=0.0):
    b = rng.standard_normal((n, m))
    c = rng.standard_normal((p, n))
    d = d_scale * rng.standard_normal((p, m)) if d_scale else np.zeros((p, m))
    return b, c, d


def apply_similarity(sys, t, tinv):
    a, b, c, d = sys
    return (t @ a @ tinv, t @ b, c @ tinv, d.copy())


# --------------------------------------------------------------------------
# AB13DD and independent evaluation
# --------------------------------------------------------------------------


def ab13dd(sys, tol=TOL):
    a, b, c, d = (np.asarray(x, dtype=float) for x in sys)
    n, m = b.shape
    p = c.shape[0]
    jobd = "Z" if not np.any(d) else "D"
    g, f = slycot.ab13dd("C", "I", "S", jobd, n, m, p,
                         np.asfortranarray(a), np.eye(n),
                         np.asfortranarray(b), np.asfortranarray(c),
                         np.asfortranarray(d), tol)
    return float(g), float(f)


class Evaluator:
    """sigma_max(C (jwI - A)^-1 B + D) via balancing + complex Schur form."""

    def __init__(self, sys):
        a, b, c, d = sys
        ab, tb = sla.matrix_balance(a, permute=True, scale=True)
        tbinv = np.linalg.solve(tb, np.eye(a.shape[0]))  # tb is perm * diag
        bb = tbinv @ b
        cb = c @ tb
        t, z = sla.schur(ab.astype(complex), output="complex")
        self.t = t
        self.zb = z.conj().T @ bb
        self.cz = cb @ z
        self.d = d
        self.n = a.shape[0]
        self.eye = np.eye(self.n)

    def sigma(self, w):
        x = sla.solve_triangular(1j * w * self.eye - self.t, self.zb,
                                 lower=False, check_finite=False)
        g = self.cz @ x + self.d
        return float(np.linalg.svd(g, compute_uv=False)[0])


class MpEvaluator:
    """sigma_max(G(jw)) with the solve done in MP_DPS-digit arithmetic (mpmath).

    The stored float64 matrices are taken as exact; this removes the
    float64 evaluation error that dominates for ill-conditioned systems
    (very light damping after a similarity transform, 1e-3 .. 1e5 spreads).
    """

    def __init__(self, sys):
        a, b, c, d = sys
        self.n = a.shape[0]
        self.mat = [[mpmath.mpf(-float(v)) for v in row] for row in a]
        self.b = [[mpmath.mpf(float(v)) for v in row] for row in b]
        self.c = mpmath.matrix(c.tolist())
        self.d = mpmath.matrix(d.tolist())
        self.m = b.shape[1]

    def sigma(self, w):
        with mpmath.workdps(MP_DPS):
            n = self.n
            mat = mpmath.matrix(n, n)
            for i in range(n):
                row = self.mat[i]
                for j in range(n):
                    mat[i, j] = row[j]
                mat[i, i] += mpmath.mpc(0, w)
            x = mpmath.matrix(n, self.m)
            for k in range(self.m):
                col = mpmath.lu_solve(mat, mpmath.matrix([r[k] for r in self.b]))
                for i in range(n):
                    x[i, k] = col[i]
            g = self.c * x + self.d
            h = g.H * g
            ev = mpmath.eighe(h, eigvals_only=True)
            return float(mpmath.sqrt(max(max(ev), 0)))


def refine(f, lo, hi, rel=1e-15, max_evals=200):
    """Golden-section maximisation of f on [lo, hi] down to a bracket of
    rel * hi (scipy's bounded Brent stops at ~sqrt(eps) relative in x, which
    is too coarse for peaks of relative width 1e-6).  The end points are
    evaluated too.  Returns (max, argmax)."""
    best, arg = f(lo), lo
    if hi <= lo:
        return best, arg
    v = f(hi)
    if v > best:
        best, arg = v, hi
    g = (math.sqrt(5.0) - 1.0) / 2.0
    x1 = hi - g * (hi - lo)
    x2 = lo + g * (hi - lo)
    f1, f2 = f(x1), f(x2)
    for _ in range(max_evals):
        if hi - lo <= rel * hi:
            break
        if f1 >= f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - g * (hi - lo)
            f1 = f(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + g * (hi - lo)
            f2 = f(x2)
    for v, x in ((f1, x1), (f2, x2)):
        if v > best:
            best, arg = v, x
    return best, arg


def frequency_grid(a, fpeak):
    lam = np.linalg.eigvals(a)
    mags = np.abs(lam)
    lo = max(min(mags.min(), 1.0) / 100.0, 1e-8)
    hi = max(mags.max(), 1.0) * 100.0
    grid = [0.0]
    grid.extend(np.logspace(math.log10(lo), math.log10(hi), 2000))
    # fine linear grids around the lightly damped poles (width ~ |Re|)
    for l in lam:
        if l.imag > 0 and abs(l.real) < 0.2 * abs(l):
            half = max(10.0 * abs(l.real), 1e-12 * abs(l.imag))
            grid.extend(np.linspace(max(l.imag - half, 0.0), l.imag + half, 81))
    if fpeak > 0 and math.isfinite(fpeak):
        grid.extend(fpeak * (1.0 + np.linspace(-1e-3, 1e-3, 41)))
    return np.unique(np.asarray(grid))


def crosscheck(sys, fpeak):
    """Independent estimate of the H-inf norm of the stored matrices.

    float64 dense sweep (balanced complex Schur form) -> candidate local
    maxima -> bounded refinement; for n <= MP_MAX_N the refinement (and the
    gain at AB13DD's own peak frequency) is done with MpEvaluator.
    Returns (gamma_check, omega_check, sigma_at_fpeak, method).
    """
    ev = Evaluator(sys)
    grid = frequency_grid(sys[0], fpeak)
    vals = np.array([ev.sigma(w) for w in grid])
    idx = [i for i in range(len(grid))
           if (i == 0 or vals[i] >= vals[i - 1])
           and (i == len(grid) - 1 or vals[i] >= vals[i + 1])]
    idx = sorted(idx, key=lambda i: -vals[i])[:8]
    brackets = [(grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)])
                for i in idx]
    # float64 refinement of all candidates (locates the maxima)
    cands = []
    for lo, hi in brackets:
        v, w = refine(ev.sigma, lo, hi)
        cands.append((v, w))
    cands.sort(key=lambda t: -t[0])
    use_mp = sys[0].shape[0] <= MP_MAX_N
    if use_mp:
        f = MpEvaluator(sys).sigma
        method = "mpmath %d-digit sweep refinement" % MP_DPS
        cands = cands[:2]
        # float64 errors move a peak by far less than 1e-9 relative here
        half = 1e-9
    else:
        f = ev.sigma
        method = "float64 balanced-Schur sweep refinement"
        half = 1e-12
    at_peak = f(fpeak)
    best, best_w = at_peak, fpeak
    centres = [w for _, w in cands] + ([fpeak] if fpeak > 0 else [])
    for w0 in centres:
        v, w = refine(f, max(w0 * (1.0 - half), 0.0), w0 * (1.0 + half) +
                      (1e-300 if w0 == 0 else 0.0))
        if v > best:
            best, best_w = v, w
    for v, w in cands:  # float64 values only count without mp
        if not use_mp and v > best:
            best, best_w = v, w
    return best, best_w, at_peak, method


# --------------------------------------------------------------------------
# the battery
# --------------------------------------------------------------------------


def build_battery():
    """Returns a list of dicts {name, sys, base?, exact?}."""
    out = []

    def add(name, sys, base=None, exact=None, ill=False):
        out.append({"name": name, "sys": tuple(np.array(x, dtype=float)
                                              for x in sys),
                    "base": base, "exact": exact, "ill": ill})

    # ---- SISO closed forms ------------------------------------------------
    # n=1: G = c b / (s - a): peak |c b / a| at w = 0
    add("siso_n1_lowpass",
        ([[-2.0]], [[1.0]], [[3.0]], [[0.0]]), exact=1.5)
    # n=1 with feedthrough: G = 0.5 + 2/(s+4): |G(0)| = 1.0 > |G(inf)| = 0.5
    add("siso_n1_with_d",
        ([[-4.0]], [[2.0]], [[1.0]], [[0.5]]), exact=1.0)
    # n=1 fast pole
    add("siso_n1_fast_pole",
        ([[-1e5]], [[1e3]], [[2e2]], [[0.0]]), exact=2.0)
    # n=2: G = wn^2 / (s^2 + 2 zeta wn s + wn^2); peak 1/(2 zeta sqrt(1-zeta^2))
    for z, wn in ((0.05, 10.0), (1e-3, 1.0), (1e-6, 1.0), (0.3, 2.0)):
        a = [[0.0, 1.0], [-wn * wn, -2.0 * z * wn]]
        exact = 1.0 / (2.0 * z * math.sqrt(1.0 - z * z))
        add("siso_n2_resonant_zeta%g_wn%g" % (z, wn),
            (a, [[0.0], [wn * wn]], [[1.0, 0.0]], [[0.0]]), exact=exact)
    # n=2 two real poles with D
    add("siso_n2_real_poles_d",
        ([[-1.0, 0.0], [0.0, -10.0]], [[1.0], [1.0]], [[1.0, -3.0]],
         [[0.2]]))

    # ---- random dense ----------------------------------------------------
    rng = np.random.default_rng(20240601)
    for n, m, p, ds in ((3, 1, 1, 0.0), (5, 2, 2, 0.0), (8, 2, 3, 0.3),
                        (10, 3, 3, 0.0), (20, 4, 3, 0.5), (30, 2, 2, 0.0),
                        (50, 3, 2, 0.2), (100, 2, 2, 0.0), (150, 3, 3, 0.1),
                        (200, 2, 2, 0.0)):
        a = random_dense_stable(rng, n)
        b, c, d = rand_bcd(rng, n, m, p, ds)
        add("random_dense_n%d_m%d_p%d%s" % (n, m, p, "_d" if ds else ""),
            (a, b, c, d))
    # random dense, very small stability margin (near-imaginary dominant pole)
    a = random_dense_stable(rng, 12, margin=1e-4)
    b, c, d = rand_bcd(rng, 12, 2, 2)
    add("random_dense_n12_margin1e-4", (a, b, c, d))

    # ---- lightly damped modal systems ------------------------------------
    rng = np.random.default_rng(20240602)

    def modal_sys(nmodes, wn, zeta, m, p, ds=0.0, real_poles=(), cond=10.0,
                  name=None, bc_scale=None, ill=False):
        a0 = modal_matrix(wn, zeta, real_poles)
        n = a0.shape[0]
        b0, c0, d0 = rand_bcd(rng, n, m, p, ds)
        if bc_scale is not None:
            b0 = b0 * bc_scale[:, None]
            c0 = c0 * bc_scale[None, :]
        base = (a0, b0, c0, d0)
        t, tinv = well_conditioned_similarity(rng, n, cond)
        add(name, apply_similarity(base, t, tinv), base=base, ill=ill)

    # ill=True: float64 evaluation of G(jw) at the resonance is itself only
    # accurate to ~1e-8 relative for these stored matrices (zeta = 1e-6 modes
    # after a cond-10 similarity, ||A|| >> |Re(lambda)|), so no float64 tool,
    # AB13DD included, can match the norm to 1e-9; the mpmath cross-check
    # (crosscheck_gamma) is the accurate value there.
    modal_sys(1, [1.0], [1e-6], 1, 1, name="modal_n2_zeta1e-6_siso_transformed")
    wn = np.logspace(0, 2, 5)
    modal_sys(5, wn, np.full(5, 1e-6), 2, 2, name="modal_n10_zeta1e-6_mimo",
              ill=True)
    wn = np.sort(rng.uniform(0.5, 50.0, 10))
    modal_sys(10, wn, np.logspace(-6, -2, 10), 2, 3, ds=0.1,
              name="modal_n20_zeta1e-6_to_1e-2_d", ill=True)
    # closely spaced lightly damped modes (peaks nearly equal)
    wn = 10.0 * (1.0 + 1e-4 * np.arange(4))
    modal_sys(4, wn, np.full(4, 1e-5), 2, 2, name="modal_n8_clustered_zeta1e-5")
    # weakly coupled, very lightly damped mode hidden under a broad peak
    wn = np.array([1.0, 3.0, 7.0])
    zeta = np.array([0.2, 1e-6, 0.1])
    scale = np.array([1.0, 1.0, 1e-4, 1e-4, 1.0, 1.0])
    modal_sys(3, wn, zeta, 1, 1, bc_scale=scale,
              name="modal_n6_weakly_coupled_zeta1e-6")
    wn = np.sort(rng.uniform(0.1, 100.0, 25))
    modal_sys(25, wn, np.logspace(-4, -1, 25), 3, 3,
              name="modal_n50_zeta1e-4_to_1e-1")
    wn = np.sort(10 ** rng.uniform(-1, 2, 50))
    modal_sys(50, wn, 10 ** rng.uniform(-3, -0.5, 50), 2, 2, ds=0.05,
              name="modal_n100_zeta1e-3_to_0.3_d")
    wn = np.sort(10 ** rng.uniform(-1, 2, 100))
    modal_sys(100, wn, 10 ** rng.uniform(-3, -0.5, 100), 2, 2,
              name="modal_n200_zeta1e-3_to_0.3")

    # ---- widely spread time scales (1e-3 .. 1e5 rad/s) -------------------
    rng = np.random.default_rng(20240603)
    wn = np.logspace(-3, 5, 9)
    zeta = np.full(9, 0.05)
    real_poles = -np.logspace(-3, 5, 6)
    a0 = modal_matrix(wn, zeta, real_poles)
    n = a0.shape[0]
    b0, c0, d0 = rand_bcd(rng, n, 2, 2)
    add("timescales_1e-3_to_1e5_blockdiag_n24", (a0, b0, c0, d0))
    t, tinv = well_conditioned_similarity(rng, n, 3.0)
    # ill: mixing 1e5 and 1e-3 rad/s modes in a dense A leaves the slow
    # (peak) mode with float64 perturbations ~1e-8 relative.
    add("timescales_1e-3_to_1e5_transformed_n24",
        apply_similarity((a0, b0, c0, d0), t, tinv), base=(a0, b0, c0, d0),
        ill=True)
    # SISO version, peak deliberately at a fast mode
    wn = np.array([1e-3, 1.0, 1e5])
    zeta = np.array([0.3, 0.3, 0.01])
    a0 = modal_matrix(wn, zeta, [-1e-3, -1e5])
    n = a0.shape[0]
    b0, c0, d0 = rand_bcd(rng, n, 1, 1)
    b0[4:6] *= 1e3  # make the fast lightly damped mode dominate
    t, tinv = well_conditioned_similarity(rng, n, 3.0)
    add("timescales_fast_peak_siso_n8",
        apply_similarity((a0, b0, c0, d0), t, tinv), base=(a0, b0, c0, d0))
    # real poles only, 1e-3 .. 1e5, dense mixing
    poles = -np.logspace(-3, 5, 12)
    a0 = np.diag(poles)
    b0, c0, d0 = rand_bcd(rng, 12, 2, 3, 0.1)
    t, tinv = well_conditioned_similarity(rng, 12, 3.0)
    add("timescales_real_poles_1e-3_to_1e5_n12_d",
        apply_similarity((a0, b0, c0, d0), t, tinv), base=(a0, b0, c0, d0))

    # ---- badly scaled (T = diag spanning 1e-4 .. 1e4) --------------------
    rng = np.random.default_rng(20240604)

    def badly_scaled(base, name):
        n = base[0].shape[0]
        s = np.logspace(-4, 4, n)
        rng.shuffle(s)
        t = np.diag(s)
        tinv = np.diag(1.0 / s)
        add(name, apply_similarity(base, t, tinv), base=base)

    a0 = random_dense_stable(rng, 10)
    b0, c0, d0 = rand_bcd(rng, 10, 2, 2)
    badly_scaled((a0, b0, c0, d0), "badly_scaled_dense_n10")
    a0 = random_dense_stable(rng, 30)
    b0, c0, d0 = rand_bcd(rng, 30, 3, 2, 0.3)
    badly_scaled((a0, b0, c0, d0), "badly_scaled_dense_n30_m3_p2_d")
    a0 = modal_matrix([0.5, 2.0, 8.0], [1e-3, 0.02, 1e-4])
    t, tinv = well_conditioned_similarity(rng, 6, 5.0)
    b0, c0, d0 = rand_bcd(rng, 6, 1, 1)
    base = apply_similarity((a0, b0, c0, d0), t, tinv)
    badly_scaled(base, "badly_scaled_lightly_damped_n6")
    wn = np.sort(10 ** rng.uniform(-1, 2, 20))
    a0 = modal_matrix(wn, 10 ** rng.uniform(-3, -1, 20))
    t, tinv = well_conditioned_similarity(rng, 40, 10.0)
    b0, c0, d0 = rand_bcd(rng, 40, 2, 2)
    base = apply_similarity((a0, b0, c0, d0), t, tinv)
    badly_scaled(base, "badly_scaled_modal_n40")

    # ---- non-square with nonzero D --------------------------------------
    rng = np.random.default_rng(20240605)
    for n, m, p in ((7, 3, 2), (9, 1, 4), (6, 4, 1), (15, 5, 3), (4, 2, 6)):
        a = random_dense_stable(rng, n)
        b, c, d = rand_bcd(rng, n, m, p, 0.5)
        add("nonsquare_n%d_m%d_p%d_d" % (n, m, p), (a, b, c, d))
    wn = np.array([2.0, 5.0, 11.0])
    a0 = modal_matrix(wn, [1e-3, 0.05, 0.01], [-0.7])
    b0, c0, d0 = rand_bcd(rng, 7, 3, 2, 1.0)
    t, tinv = well_conditioned_similarity(rng, 7, 10.0)
    add("nonsquare_modal_n7_m3_p2_d",
        apply_similarity((a0, b0, c0, d0), t, tinv), base=(a0, b0, c0, d0))
    a0 = modal_matrix([0.3, 4.0], [0.02, 1e-4], [-2.0, -20.0])
    b0, c0, d0 = rand_bcd(rng, 6, 1, 4, 1.0)
    t, tinv = well_conditioned_similarity(rng, 6, 10.0)
    add("nonsquare_modal_n6_m1_p4_d",
        apply_similarity((a0, b0, c0, d0), t, tinv), base=(a0, b0, c0, d0))
    return out


# --------------------------------------------------------------------------


def to_rows(x):
    x = np.asarray(x, dtype=float)
    assert x.ndim == 2
    return [[float(v) for v in row] for row in x]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument("--out", default=os.path.join(here, "..", "tests", "data",
                                                  "hinf_battery.json"))
    args = ap.parse_args()

    print("numpy %s, scipy %s, slycot %s, tol %g" %
          (np.__version__, scipy.__version__, slycot.__version__, TOL))
    battery = build_battery()
    records = []
    failures = []
    hdr = ("%-42s %4s %2s %2s %22s %14s %10s %10s %10s"
           % ("name", "n", "m", "p", "gamma", "peak rad/s", "sweep-1",
              "sig(pk)-1", "inv/exact"))
    print(hdr)
    print("-" * len(hdr))
    for item in battery:
        name, sys = item["name"], item["sys"]
        a, b, c, d = sys
        n, m = b.shape
        p = c.shape[0]
        assert a.shape == (n, n) and c.shape == (p, n) and d.shape == (p, m)
        maxre = float(np.max(np.linalg.eigvals(a).real))
        assert maxre < 0.0, "%s not Hurwitz (max Re eig %g)" % (name, maxre)

        gamma, peak = ab13dd(sys)
        assert math.isfinite(gamma) and math.isfinite(peak), name
        gchk, _, at_peak, method = crosscheck(sys, peak)
        sweep_rel = gchk / gamma - 1.0
        at_peak_rel = at_peak / gamma - 1.0
        cmp_rel = float("nan")
        if item["base"] is not None:
            g0, _ = ab13dd(item["base"])
            cmp_rel = gamma / g0 - 1.0
        if item["exact"] is not None:
            cmp_rel = gamma / item["exact"] - 1.0

        slack = ILL_SLACK if item["ill"] else SWEEP_SLACK
        # nothing found above gamma by the independent sweep
        ok = gchk <= gamma * (1.0 + slack)
        # the attained gain at the reported frequency reproduces gamma
        ok = ok and abs(at_peak_rel) <= slack
        # invariance / closed form (loose: limited by the conditioning of the
        # transformed matrices, not by AB13DD)
        ok = ok and (math.isnan(cmp_rel) or abs(cmp_rel) < 1e-6)
        if not ok:
            failures.append(name)
        print("%-42s %4d %2d %2d %22r %14.6g %10.2e %10.2e %10.2e%s%s"
              % (name, n, m, p, gamma, peak, sweep_rel, at_peak_rel, cmp_rel,
                 "  (ill)" if item["ill"] else "", "" if ok else "  FAIL"))
        records.append({
            "name": name,
            "a": to_rows(a), "b": to_rows(b), "c": to_rows(c), "d": to_rows(d),
            "reference": {"gamma": gamma, "peak_rad_s": peak, "tool": TOOL,
                          "tol": TOL, "crosscheck_gamma": gchk,
                          "crosscheck": method},
        })

    names = [r["name"] for r in records]
    assert len(set(names)) == len(names), "duplicate names"
    print("-" * len(hdr))
    print("%d systems; sweep-1 = max sweep sigma / gamma - 1 (must be <= %g);"
          " sig(pk)-1 = sigma(G(j peak)) / gamma - 1; inv/exact = gamma vs "
          "AB13DD on the untransformed system or the closed form"
          % (len(records), SWEEP_SLACK))
    if failures:
        print("FAILED checks: %s" % ", ".join(failures))
        print("not writing %s" % args.out)
        return 1

    out = os.path.normpath(args.out)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    with open(out, "w") as f:
        f.write("[\n")
        f.write(",\n".join(json.dumps(r, separators=(",", ":"),
                                      allow_nan=False) for r in records))
        f.write("\n]\n")
    print("wrote %s (%d bytes)" % (out, os.path.getsize(out)))
    # round-trip check of the written floats
    with open(out) as f:
        back = json.load(f)
    for r, item in zip(back, battery):
        for key, mat in zip("abcd", item["sys"]):
            assert np.array_equal(np.array(r[key]), mat), (r["name"], key)
    return 0


if __name__ == "__main__":
    sys.exit(main())
