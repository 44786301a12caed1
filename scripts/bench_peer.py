#!/usr/bin/env python3
"""Peer benchmark: SLICOT AB13DD (python-control ``linfnorm``) vs. our H-inf solver.

What it does
------------
1. Generates seeded benchmark systems with n = 8, 60, 200, 400 states,
   m = p = 2 (random stable, moderately damped: n/2 modal 2x2 blocks with
   natural frequencies 0.1 .. 100 rad/s and damping ratios 0.02 .. 0.3, mixed
   by a random similarity transform of condition number 10; D = 0), and
   writes them to ``target/bench-systems/n{N}.json`` in the LTI model format
   ``{"name", "a", "b", "c", "d"}`` (lists of rows).
2. Times ``control.linfnorm(sys, tol=1e-10)`` (which calls slycot's AB13DD
   with EQUIL='S') on each: one untimed warm-up call, then the median of
   21 repeats for n <= 60, 5 for n = 200, 3 for n = 400 (time.perf_counter).
3. Right after each size's AB13DD timing, runs the Rust bench binary
   ``target/release/examples/hinf_bench`` on that size's file (if it exists;
   otherwise prints how to build it), so a change in the shared machine's load
   between sizes hits both sides of a row alike; ``--rounds R`` (default 3)
   pairs per size, the speed-up being the median of the per-round ratios.
   It prints one JSON object per line:
   ``{"file", "n", "gamma", "gamma_lower", "median_s", "repeats"}``.
4. Prints a markdown table (n | AB13DD median (ms) | ours median (ms) |
   speed-up | AB13DD gamma | ours gamma | rel. diff.) with the machine and
   versions, and writes it to ``target/bench-systems/report.md``.

How to run (from anywhere; paths are relative to the repository root)
------------------------------------------------------------------------
    pip install control slycot scipy numpy
    cargo build --release -p sei-numerics --example hinf_bench
    python3 scripts/bench_peer.py
    python3 scripts/bench_peer.py --sizes 8 60      # subset
    python3 scripts/bench_peer.py --no-rust         # AB13DD side only
    python3 scripts/bench_peer.py --sizes 2000 --write-only  # files only
    python3 scripts/bench_peer.py --family shifted  # standard-normal A, shifted

Threads: by default the script runs AB13DD with ONE BLAS thread
(``--blas-threads 1``, applied as OPENBLAS_NUM_THREADS/OMP_NUM_THREADS before
numpy/slycot are loaded), because on the 2-core reference machine slycot's
bundled OpenBLAS is markedly *slower* with 2 threads (n=200: ~90 ms with 1
thread vs ~200 ms with 2; n=400: ~0.87 s vs ~1.6 s), so 1 thread is the
peer's best configuration.  ``--blas-threads 0`` leaves the environment as
is (OpenBLAS then uses all cores).  The thread count in effect is printed and
written to the report.

Versions used when this script was written: Python 3.11.7, numpy 2.4.6,
scipy 1.17.1, slycot 0.7.1, control 0.10.2.
"""

import argparse
import datetime
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time


def _blas_threads_arg(argv):
    """--blas-threads must act before numpy/slycot load OpenBLAS."""
    for i, arg in enumerate(argv):
        if arg.startswith("--blas-threads="):
            return arg.split("=", 1)[1]
        if arg == "--blas-threads" and i + 1 < len(argv):
            return argv[i + 1]
    return "1"


_BLAS_THREADS = _blas_threads_arg(sys.argv[1:])
if _BLAS_THREADS != "0":
    for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[_var] = _BLAS_THREADS

import numpy as np  # noqa: E402
import scipy  # noqa: E402
import scipy.linalg as sla  # noqa: E402
import slycot  # noqa: E402
import control  # noqa: E402

SIZES = (8, 60, 200, 400)
M = P = 2
TOL = 1e-10
SEED = 20240610
ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
OUTDIR = os.path.join(ROOT, "target", "bench-systems")
BIN = os.path.join(ROOT, "target", "release", "examples", "hinf_bench")


def repeats_for(n):
    if n <= 60:
        return 21
    if n <= 200:
        return 5
    return 3


def rand_orth(rng, n):
    q, r = np.linalg.qr(rng.standard_normal((n, n)))
    return q * np.sign(np.diag(r))


def make_system(n, rng):
    """Random stable, moderately damped system of even order n, m = p = 2."""
    assert n % 2 == 0
    k = n // 2
    wn = np.sort(10.0 ** rng.uniform(-1.0, 2.0, k))
    zeta = rng.uniform(0.02, 0.3, k)
    blocks = []
    for w, z in zip(wn, zeta):
        s, wd = -z * w, w * math.sqrt(1.0 - z * z)
        blocks.append(np.array([[s, wd], [-wd, s]]))
    a0 = sla.block_diag(*blocks)
    q1, q2 = rand_orth(rng, n), rand_orth(rng, n)
    sv = np.logspace(0.0, 1.0, n)
    rng.shuffle(sv)
    t = (q1 * sv) @ q2.T
    tinv = (q2 / sv) @ q1.T
    a = t @ a0 @ tinv
    b = t @ rng.standard_normal((n, M))
    c = rng.standard_normal((P, n)) @ tinv
    d = np.zeros((P, M))
    assert np.max(np.linalg.eigvals(a).real) < 0.0
    return a, b, c, d


def make_shifted(n, rng):
    """The issue's family: standard-normal A shifted so its spectral abscissa is -0.5,
    B and C standard normal, D = 0."""
    a = rng.standard_normal((n, n))
    a -= (np.max(np.linalg.eigvals(a).real) + 0.5) * np.eye(n)
    b = rng.standard_normal((n, M))
    c = rng.standard_normal((P, n))
    d = np.zeros((P, M))
    assert np.max(np.linalg.eigvals(a).real) < 0.0
    return a, b, c, d


FAMILIES = {"modal": make_system, "shifted": make_shifted}


def write_system(path, name, a, b, c, d):
    rec = {"name": name, "a": a.tolist(), "b": b.tolist(), "c": c.tolist(),
           "d": d.tolist()}
    with open(path, "w") as f:
        json.dump(rec, f, separators=(",", ":"), allow_nan=False)
        f.write("\n")


def time_ab13dd(a, b, c, d, repeats):
    sys_ = control.ss(a, b, c, d)
    gamma, fpeak = control.linfnorm(sys_, tol=TOL)  # warm-up
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        g, f = control.linfnorm(sys_, tol=TOL)
        ts.append(time.perf_counter() - t0)
        assert g == gamma
    return float(gamma), float(fpeak), statistics.median(ts), ts


def cpu_model():
    proc = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    return "%s (platform.processor()=%r)" % (model, proc)
    except OSError:
        pass
    return proc or platform.machine()


def blas_threads():
    try:
        from threadpoolctl import threadpool_info
        infos = threadpool_info()
        return ", ".join("%s %s: %s threads" % (i.get("internal_api"),
                                                os.path.basename(i.get("filepath", "")),
                                                i.get("num_threads"))
                         for i in infos) or "unknown"
    except Exception:  # threadpoolctl missing or failing
        return "OPENBLAS_NUM_THREADS=%s" % os.environ.get("OPENBLAS_NUM_THREADS",
                                                         "(unset)")


def run_rust(files, binary):
    if not os.path.exists(binary):
        print("\nRust bench binary %s not found: run\n"
              "    cargo build --release -p sei-numerics --example hinf_bench\n"
              "and re-run this script." % os.path.relpath(binary, ROOT))
        return None
    print("\nrunning %s on %d files ..." % (os.path.relpath(binary, ROOT),
                                         len(files)), flush=True)
    proc = subprocess.run([binary] + files, cwd=ROOT, stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True)
    if proc.returncode != 0:
        print("hinf_bench exited with %d\n%s" % (proc.returncode, proc.stderr))
    out = {}
    for line in proc.stdout.splitlines():
        line = line.strip()
        if not line.startswith("{"):
            continue
        try:
            rec = json.loads(line)
        except ValueError:
            continue
        key = os.path.basename(str(rec.get("file", "")))
        out[key] = rec
        out.setdefault("n=%s" % rec.get("n"), rec)
    return out


def combine_rounds(pairs):
    """Our records of one size's rounds, each paired with AB13DD's median of the same round,
    as one: the medians over rounds of our times and of the per-round speed-ups (AB13DD's
    median / ours), with the certified speed-up's range."""
    recs = [r for _, r in pairs]
    out = dict(recs[-1])
    for key in ("median_s", "median_unverified_s"):
        out[key] = statistics.median(r[key] for r in recs)
    out["speedup"] = statistics.median(p / r["median_unverified_s"] for p, r in pairs)
    cert = [p / r["median_s"] for p, r in pairs]
    out["speedup_certified"] = statistics.median(cert)
    out["speedup_certified_range"] = (min(cert), max(cert))
    out["rounds"] = len(pairs)
    return out


def fmt(x, spec):
    return "-" if x is None else format(x, spec)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=list(SIZES))
    ap.add_argument("--bin", default=BIN, help="Rust bench binary")
    ap.add_argument("--blas-threads", default="1",
                    help="BLAS threads for AB13DD (default 1; 0 = leave the "
                    "environment alone)")
    ap.add_argument("--family", choices=sorted(FAMILIES), default="modal",
                    help="modal: damped modes mixed by a similarity (default); "
                    "shifted: standard-normal A shifted to abscissa -0.5")
    ap.add_argument("--rounds", type=int, default=3,
                    help="rounds of (AB13DD, ours) per size, back to back; the table "
                    "gives medians over rounds and the certified speed-up's range "
                    "(default 3)")
    ap.add_argument("--no-rust", action="store_true",
                    help="only generate the systems and time AB13DD")
    ap.add_argument("--write-only", action="store_true",
                    help="only write the systems of --sizes (no timing), e.g. the "
                    "2000-state files for `gain-cert gain`")
    args = ap.parse_args()
    if args.rounds < 1:
        ap.error("--rounds must be at least 1")

    os.makedirs(OUTDIR, exist_ok=True)
    header = [
        "# H-infinity norm: SLICOT AB13DD vs. ours",
        "",
        "- date: %s" % datetime.datetime.now().isoformat(timespec="seconds"),
        "- machine: %s, %s; nproc %s (affinity %s)" % (
            cpu_model(), platform.platform(), os.cpu_count(),
            len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"),
        "- python %s, numpy %s, scipy %s, slycot %s, control %s" % (
            platform.python_version(), np.__version__, scipy.__version__,
            slycot.__version__, control.__version__),
        "- BLAS threads (slycot/numpy): %s (--blas-threads %s)" % (
            blas_threads(), _BLAS_THREADS),
        "- AB13DD via control.linfnorm(sys, tol=%g) (EQUIL='S', JOBE='I'); "
        "median of 21 (n <= 60) / 5 (n = 200) / 3 (n = 400) repeats after "
        "one warm-up; m = p = 2, D = 0, seed %d, family %s" % (TOL, SEED, args.family),
        "- %d rounds of (AB13DD, ours) back to back per size: times are medians over "
        "rounds, speed-ups the median of the per-round ratios (certified: with their "
        "range)" % args.rounds,
    ]
    print("\n".join(header), flush=True)

    make = FAMILIES[args.family]
    suffix = "" if args.family == "modal" else "-" + args.family
    rng = np.random.default_rng(SEED)
    systems = {}
    for n in SIZES:  # always generate all sizes so each file is reproducible
        systems[n] = make(n, rng)
    if args.write_only:
        for n in args.sizes:
            if n not in systems:
                systems[n] = make(n, np.random.default_rng(SEED + n))
            path = os.path.join(OUTDIR, "n%d%s.json" % (n, suffix))
            write_system(path, "bench_n%d_m%d_p%d" % (n, M, P), *systems[n])
            print("wrote", path)
        return
    # Each size's AB13DD timing is followed at once by ours on the same file, so a change in
    # the shared machine's background load hits both sides of a row alike.
    files, results = [], {}
    ours = None if args.no_rust else {}
    for n in args.sizes:
        if n not in systems:
            systems[n] = make(n, np.random.default_rng(SEED + n))
        a, b, c, d = systems[n]
        path = os.path.join(OUTDIR, "n%d%s.json" % (n, suffix))
        write_system(path, "bench_n%d_m%d_p%d" % (n, M, P), a, b, c, d)
        files.append(path)
        reps = repeats_for(n)
        # Rounds of (AB13DD, ours) back to back: the per-round ratio compares the two in
        # the same seconds, and its median over rounds is robust to the shared machine's
        # changes of speed (seen: 2x within a minute).
        peer_meds, pairs = [], []
        for _ in range(args.rounds):
            gamma, fpeak, med, ts = time_ab13dd(a, b, c, d, reps)
            peer_meds.append(med)
            print("AB13DD n=%-4d gamma=%-22r peak=%-12.6g rad/s median %10.3f ms"
                  " (min %.3f, max %.3f, %d repeats)"
                  % (n, gamma, fpeak, med * 1e3, min(ts) * 1e3, max(ts) * 1e3, reps),
                  flush=True)
            if ours is not None:
                mine = run_rust([path], args.bin)
                if mine is None:
                    ours = None
                else:
                    rec = mine.get(os.path.basename(path)) or mine.get("n=%d" % n)
                    if rec is not None:
                        pairs.append((med, rec))
        results[n] = {"file": path, "gamma": gamma, "fpeak": fpeak,
                      "median_s": statistics.median(peer_meds), "repeats": reps,
                      "peer_rounds": peer_meds}
        if ours is not None and pairs:
            ours[os.path.basename(path)] = combine_rounds(pairs)

    # "ours, bracket only" is the like-for-like comparison with AB13DD (both stop at a
    # level with no imaginary-axis eigenvalue); "ours, certified" adds the independent
    # bounded-real (Riccati) confirmation of the upper bound that certificates require.
    rows = ["| n | AB13DD median (ms) | ours, bracket only (ms) | speed-up | "
            "ours, certified (ms) | speed-up | AB13DD gamma | ours gamma | rel. diff. |",
            "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for n in args.sizes:
        r = results[n]
        o = None
        if ours:
            o = ours.get(os.path.basename(r["file"])) or ours.get("n=%d" % n)
        o_cert = o.get("median_s") if o else None
        o_med = o.get("median_unverified_s") if o else None
        o_gam = o.get("gamma") if o else None
        speed = o.get("speedup") if o else None
        speed_c = o.get("speedup_certified") if o else None
        lo_hi = o.get("speedup_certified_range") if o else None
        rel = abs(o_gam - r["gamma"]) / r["gamma"] if o_gam is not None else None
        rows.append("| %d | %s | %s | %s | %s | %s | %s | %s | %s |" % (
            n, fmt(r["median_s"] * 1e3, ".3f"),
            fmt(o_med * 1e3 if o_med is not None else None, ".3f"),
            fmt(speed, ".2f") + ("x" if speed else ""),
            fmt(o_cert * 1e3 if o_cert is not None else None, ".3f"),
            fmt(speed_c, ".2f") + ("x" if speed_c else "")
            + (" (%.2f-%.2f)" % lo_hi if lo_hi and o.get("rounds", 1) > 1 else ""),
            fmt(r["gamma"], ".12g"), fmt(o_gam, ".12g"), fmt(rel, ".2e")))
    if ours is None:
        rows.append("")
        rows.append("(ours: not run -- build with `cargo build --release -p "
                    "sei-numerics --example hinf_bench`)")
    table = "\n".join(rows)
    print("\n" + table)
    report = os.path.join(OUTDIR, "report%s.md" % suffix)
    with open(report, "w") as f:
        f.write("\n".join(header) + "\n\n" + table + "\n")
    print("\nwrote %s" % os.path.relpath(report, ROOT))
    return 0


if __name__ == "__main__":
    sys.exit(main())
