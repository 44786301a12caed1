#!/usr/bin/env python3
"""Peer benchmark for `grid-sim run two-ibr`: the same two-IBR model in SciPy.

What it does
------------
1. Takes the t = 0 equilibrium from `grid-sim eig specs/scenarios/two-ibr.json --at 0 --json`
   (so both start from the same state).
2. Integrates the same equations as crates/grid-sim/src/model.rs (GFM inverters with
   coupling inductors, resistive loads, the tie line closing at 0.4 s, common frame at ω0)
   with scipy.integrate.solve_ivp(method="BDF", rtol=1e-6, atol=1e-6) from 0 to 0.4 s and
   from 0.4 to 2 s (restart at the event), finite-difference Jacobian (SciPy's default).
3. Times that integration (median of 3), times the whole `grid-sim run` (equilibrium,
   integration, eigenanalysis per stage, CSV, summary, figures: an upper bound on our
   integration time) in the same run, and compares the terminal currents at t = 0.5, 1, 2 s
   with our CSV.

Run from the repository root:
    cargo build --release -p grid-sim --bin grid-sim --example sim_bench
    pip install numpy scipy
    python3 scripts/bench_grid_scipy.py
"""
import json, math, os, subprocess, sys, time, statistics
import numpy as np
from scipy.integrate import solve_ivp

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release", "grid-sim")
SCEN = os.path.join(ROOT, "specs", "scenarios", "two-ibr.json")


def load_params(f):
    return json.load(open(os.path.join(ROOT, "specs", "ibr", f)))


P = [load_params("gfm-pogaku.json"), load_params("gfm-kiv78.json")]
R_BUS = [25.0, 20.0]
LINE_R, LINE_L = 0.23, 0.1 / (2 * math.pi * 50)
W0 = 2 * math.pi * 50
NI = 13


def rhs(t, x, closed):
    dx = np.zeros_like(x)
    inj = [[x[11], x[12]], [x[NI + 11], x[NI + 12]]]
    if closed:
        iD, iQ = x[2 * NI], x[2 * NI + 1]
        inj[1][0] += iD; inj[1][1] += iQ
        inj[0][0] -= iD; inj[0][1] -= iQ
    vb = [[inj[b][0] * R_BUS[b], inj[b][1] * R_BUS[b]] for b in range(2)]
    for k in range(2):
        p = P[k]; o = NI * k
        delta, Pf, Qf, phid, phiq, gamd, gamq, ild, ilq, vod, voq, igD, igQ = x[o:o + NI]
        c, s = math.cos(delta), math.sin(delta)
        igd = c * igD + s * igQ
        igq = -s * igD + c * igQ
        p_inst = 1.5 * (vod * igd + voq * igq)
        q_inst = 1.5 * (voq * igd - vod * igq)
        wn = p["omega_0"] - p["mp"] * Pf
        vref = p["v0"] - p["nq"] * Qf
        ildr = (vref - vod) * p["kpv"] + igd * p["f"] - voq * p["omega_0"] * p["cf"] + phid * p["kiv"]
        ilqr = -voq * p["kpv"] + igq * p["f"] + vod * p["omega_0"] * p["cf"] + phiq * p["kiv"]
        vid = (ildr - ild) * p["kpc"] - ilq * p["omega_0"] * p["lf"] + gamd * p["kic"]
        viq = (ilqr - ilq) * p["kpc"] + ild * p["omega_0"] * p["lf"] + gamq * p["kic"]
        dx[o] = wn - W0
        dx[o + 1] = (p_inst - Pf) * p["omega_c"]
        dx[o + 2] = (q_inst - Qf) * p["omega_c"]
        dx[o + 3] = vref - vod
        dx[o + 4] = -voq
        dx[o + 5] = ildr - ild
        dx[o + 6] = ilqr - ilq
        dx[o + 7] = (-ild * p["rf"] + wn * ilq * p["lf"] + vid - vod) / p["lf"]
        dx[o + 8] = (-ilq * p["rf"] - wn * ild * p["lf"] + viq - voq) / p["lf"]
        dx[o + 9] = wn * voq + (ild - igd) / p["cf"]
        dx[o + 10] = -wn * vod + (ilq - igq) / p["cf"]
        vpD = c * vod - s * voq
        vpQ = s * vod + c * voq
        dx[o + 11] = (vpD - vb[k][0] - igD * p["rc"]) / p["lc"] + igQ * W0
        dx[o + 12] = (vpQ - vb[k][1] - igQ * p["rc"]) / p["lc"] - igD * W0
    if closed:
        o = 2 * NI
        dx[o] = (vb[0][0] - vb[1][0] - x[o] * LINE_R) / LINE_L + x[o + 1] * W0
        dx[o + 1] = (vb[0][1] - vb[1][1] - x[o + 1] * LINE_R) / LINE_L - x[o] * W0
    return dx


def integrate(x0):
    a = solve_ivp(rhs, (0.0, 0.4), x0, method="BDF", rtol=1e-6, atol=1e-6, args=(False,), dense_output=True)
    b = solve_ivp(rhs, (0.4, 2.0), a.y[:, -1], method="BDF", rtol=1e-6, atol=1e-6, args=(True,), dense_output=True)
    return a, b


def main():
    eq = json.loads(subprocess.run([BIN, "eig", SCEN, "--at", "0", "--json"], check=True, capture_output=True, text=True).stdout)
    vals = dict(eq["equilibrium"])
    names = [f"IBR{k + 1}.{s}" for k in range(2) for s in
             ["delta", "P", "Q", "phi_d", "phi_q", "gamma_d", "gamma_q", "i_ld", "i_lq", "v_od", "v_oq", "i_gD", "i_gQ"]]
    x0 = np.array([vals[n] for n in names] + [0.0, 0.0])
    ts = []
    for _ in range(3):
        t = time.perf_counter(); a, b = integrate(x0); ts.append(time.perf_counter() - t)
    scipy_s = statistics.median(ts)
    ours = []
    for _ in range(5):
        t = time.perf_counter()
        subprocess.run([BIN, "run", SCEN, "--out", os.path.join(ROOT, "target", "bench-grid")], check=True, capture_output=True)
        ours.append(time.perf_counter() - t)
    ours_s = statistics.median(ours)
    bench = os.path.join(ROOT, "target", "release", "examples", "sim_bench")
    integ = json.loads(subprocess.run([bench, SCEN, "11"], check=True, capture_output=True, text=True).stdout)["median_s"]
    # Cross-check: terminal current i_od of both IBRs at a few times.
    csv = np.genfromtxt(os.path.join(ROOT, "target", "bench-grid", "timeseries.csv"), delimiter=",", names=True)
    print("| t (s) | IBR1 i_od ours | IBR1 i_od SciPy | IBR2 i_od ours | IBR2 i_od SciPy |")
    print("|---:|---:|---:|---:|---:|")
    worst = 0.0
    for tq in (0.2, 0.5, 1.0, 2.0):
        y = (a if tq <= 0.4 else b).sol(tq)
        row = [tq]
        for k in range(2):
            o = NI * k
            c, s = math.cos(y[o]), math.sin(y[o])
            iod = -(c * y[o + 11] + s * y[o + 12])
            i = int(round(tq / 1e-4))
            ours_v = csv[f"IBR{k + 1}i_od"][i]
            worst = max(worst, abs(ours_v - iod) / max(abs(iod), 1.0))
            row += [ours_v, iod]
        print("| %.1f | %.4f | %.4f | %.4f | %.4f |" % tuple(row))
    print()
    print(f"SciPy solve_ivp BDF, integration only (median of 3): {scipy_s * 1e3:.1f} ms")
    print(f"ours, integration only (sim_bench, median of 11):     {integ * 1e3:.1f} ms  -> {scipy_s / integ:.1f}x faster")
    print(f"ours, whole `grid-sim run` incl. CSV/plots (median 5): {ours_s * 1e3:.1f} ms")
    print(f"worst relative difference of i_od at the probe times: {worst:.2e}")


if __name__ == "__main__":
    sys.exit(main())
