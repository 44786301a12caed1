"""Time per call of sei.linfnorm against python-control's linfnorm (SLICOT AB13DD through
Slycot), in the same process, on the seed's 8-state GFM and on seeded random systems.

    target/py-venv/bin/python python/bench/linfnorm.py

Both at the same requested accuracy (relative bracket 1e-9 for sei, tol = 1e-9 for
AB13DD); each figure is the median of 7 repeats of a timed loop (timeit). The answers are
printed side by side. Recorded in docs/performance.md.
"""

import os
import timeit

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import control  # noqa: E402
import numpy as np  # noqa: E402

import sei  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def per_call(f, number):
    return np.median(timeit.repeat(f, number=number, repeat=7)) / number


def row(label, A, B, C, D, number):
    sys_ = control.ss(A, B, C, D)
    ours = sei.linfnorm(A, B, C, D, tol=1e-9).gamma
    theirs = control.linfnorm(sys_, tol=1e-9)[0]
    t_sei = per_call(lambda: sei.linfnorm(A, B, C, D, tol=1e-9), number)
    t_ctl = per_call(lambda: control.linfnorm(sys_, tol=1e-9), number)
    print(
        f"| {label} | {A.shape[0]} | {t_sei * 1e3:.3f} ms | {t_ctl * 1e3:.3f} ms | "
        f"{t_ctl / t_sei:.2f} | {ours:.10g} | {theirs:.10g} |"
    )


print("| model | n | sei.linfnorm | control.linfnorm (AB13DD) | AB13DD / sei | gamma (sei) | gamma (AB13DD) |")
print("|---|---:|---:|---:|---:|---:|---:|")
A, B, C, D = sei.ibr_model(os.path.join(ROOT, "specs/ibr/gfm-pogaku.json"))
row("seed GFM (K_iv = 390)", A, B, C, D, 200)
rng = np.random.default_rng(16)
for n, number in ((8, 200), (60, 10)):
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)
    B, C = rng.standard_normal((n, 2)), rng.standard_normal((2, n))
    row(f"random 2x2, seed 16", A, B, C, np.zeros((2, 2)), number)
