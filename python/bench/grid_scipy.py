#!/usr/bin/env python3
"""grid-sim's d-q BDF against SciPy's on the same generated network.

For each N, ``grid-sim generate --ibrs N --microgrids 2 --sei all`` (two microgrids tied at
0.4 s, 1 s simulated). Ours: ``sei.Scenario.states`` (diffsol's BDF; the sparse Jacobian
and LU from 200 states, the dense ones below). The peer: ``scipy.integrate.solve_ivp``
with ``method="BDF"``, the same rtol = atol (``--tol``, default 1e-6), restarted at the same segment
boundaries from the same initial state, its Jacobian by finite differences grouped with
``jac_sparsity`` (the pattern ``Segment.jac_sparsity`` declares), on the same right-hand
side (``Segment.rhs``: the model's Rust code, called from Python). Both sample every 1 ms;
the report gives each one's wall time (median of ``--repeats``), the ratio, and the largest
difference of a state between the two over the run, relative to that state's largest
magnitude (at least 1 in its unit).

Run from the repository root after ``pip install ./python`` (and ``cargo build --release
-p grid-sim``, or ``grid-sim`` on PATH):

    python3 python/bench/grid_scipy.py 50 200
"""
import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import scipy
import scipy.sparse
from scipy.integrate import solve_ivp

import sei

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def grid_sim():
    exe = shutil.which("grid-sim") or os.path.join(ROOT, "target", "release", "grid-sim")
    if not os.path.exists(exe):
        sys.exit("grid-sim not found: cargo build --release -p grid-sim, or put it on PATH")
    return exe


def scipy_run(sc, t_samples, rtol, atol):
    """SciPy's BDF over the run's segments; states at t_samples (k, n)."""
    x = sc.initial_state()
    n = len(x)
    segs = sc.segments()
    out = []
    for k, (ta, tb) in enumerate(zip(segs, segs[1:])):
        seg = sc.segment(ta)
        x[seg.zeroed_states()] = 0.0
        r, c = seg.jac_sparsity()
        pattern = scipy.sparse.csc_matrix((np.ones(len(r)), (r, c)), shape=(n, n))
        # Ours samples a boundary time in the segment that ends there.
        lo = (t_samples >= ta) if k == 0 else (t_samples > ta)
        want = t_samples[lo & (t_samples <= tb)]
        t_eval = want if want.size and want[-1] == tb else np.append(want, tb)
        sol = solve_ivp(
            lambda t, y: seg.rhs(y),
            (ta, tb),
            x,
            method="BDF",
            rtol=rtol,
            atol=atol,
            jac_sparsity=pattern,
            t_eval=t_eval,
        )
        if sol.status != 0:
            raise RuntimeError(f"solve_ivp failed on [{ta}, {tb}]: {sol.message}")
        out.append(sol.y.T[: want.size])
        x = sol.y[:, -1].copy()
    return np.vstack(out)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("n", nargs="*", type=int, default=[50, 200])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--tol", type=float, default=1e-6, help="rtol = atol of both (default 1e-6)")
    a = p.parse_args()
    rtol = atol = a.tol
    print(f"scipy {scipy.__version__}, numpy {np.__version__}, sei {sei.__version__}, rtol = atol = {rtol:g}")
    print("| N | states | grid-sim BDF | SciPy BDF | SciPy / grid-sim | largest relative difference |")
    print("|---:|---:|---:|---:|---:|---:|")
    for n_ibr in a.n:
        with tempfile.TemporaryDirectory() as d:
            subprocess.run(
                [grid_sim(), "generate", "--ibrs", str(n_ibr), "--microgrids", "2",
                 "--sei", "all", "--out", d],
                check=True, stdout=subprocess.DEVNULL,
            )
            sc = sei.Scenario.load(os.path.join(d, "scenario.json"))
            ours, theirs = [], []
            for _ in range(a.repeats):
                t0 = time.perf_counter()
                t, x_ours = sc.states(output_step=1e-3, rtol=rtol, atol=atol)
                ours.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                x_scipy = scipy_run(sc, t, rtol, atol)
                theirs.append(time.perf_counter() - t0)
            # Each state's difference relative to its largest magnitude over the run, at
            # least 1 in its unit (V, A, W, rad, s·V): a q-axis voltage near 0 V is measured
            # against 1 V, not against its own millivolts.
            scale = np.maximum(np.abs(x_ours).max(axis=0), 1.0)
            diff = (np.abs(x_scipy - x_ours) / scale).max()
            mo, ms = statistics.median(ours), statistics.median(theirs)
            print(f"| {n_ibr} | {x_ours.shape[1]} | {mo:.2f} s | {ms:.2f} s | {ms / mo:.1f}× | {diff:.1e} |")


if __name__ == "__main__":
    main()
