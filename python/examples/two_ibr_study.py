"""The seed's two-IBR study end to end from Python: γ of each inverter, an SEI design that
Lemma 2 accepts, the eigenvalues of the tied microgrid without and with the SEIs, and the
terminal currents i_od of both runs (matplotlib).

    python python/examples/two_ibr_study.py [FIGURE.png]

Run from the repository root (it reads specs/). Prints what it computes; writes the figure.
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import sei  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SPECS = ROOT / "specs"
FIGURE = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("two_ibr_study.png")

# 1. The manufacturer's number: the L2 gain of each inverter's EMT-time-scale model.
gammas = {}
for name, params in (("IBR1", "gfm-pogaku.json"), ("IBR2", "gfm-kiv78.json")):
    A, B, C, D = sei.ibr_model(SPECS / "ibr" / params)
    g = sei.linfnorm(A, B, C, D)
    gammas[name] = g.gamma
    print(f"{name}: gamma = {g.gamma:.6f} ohm at {g.peak_rad_s:.1f} rad/s ({A.shape[0]} states)")

# 2. The operator's SEIs: the seed's (alpha, beta, kappa) checked by Lemma 2, and the
#    toolkit's own design for the same sigma.
seed = {"IBR1": (0.00045, 1.67, 0.36), "IBR2": (0.00097, 2.18, 0.72)}
for name, (alpha, beta, kappa) in seed.items():
    c = sei.check(gammas[name], alpha, beta, kappa)
    d = sei.design(gammas[name], sigma=c.sigma)
    print(
        f"{name}: seed SEI feasible = {c.feasible}, sigma = {c.sigma:.6f} S; "
        f"designed alpha = {d.alpha:.3e}, beta = {d.beta:.4f}, kappa = {d.kappa:.4f}"
    )
net = sei.network_index(SPECS / "networks" / "two-ibr.json")
print(f"network passivity index = {net['passivity_index']:.6f} S")

# 3. Eigenvalues after the tie closes (t = 0.5 s), without and with the SEIs.
cases = {"without SEI": "two-ibr.json", "with SEIs": "two-ibr-sei.json"}
eigs, runs = {}, {}
for label, file in cases.items():
    sc = sei.Scenario.load(SPECS / "scenarios" / file)
    e = sc.eig(0.5)
    eigs[label] = e
    print(f"{label}: stable = {e.stable}, max Re(lambda) = {e.max_real_eig:+.4f} 1/s")
    try:
        runs[label] = sc.run()
    except sei.ComputationError as err:  # an unstable run may stop early: keep what it made
        runs[label] = err.result

# 4. The figure: eigenvalues and the terminal current i_od of IBR1.
fig, (ax_e, ax_i) = plt.subplots(1, 2, figsize=(11, 4.2))
for (label, e), (marker, colour) in zip(eigs.items(), (("x", "C0"), ("o", "C1"))):
    # The slow modes (the fast ones lie far left, beyond -150 1/s).
    z = e.values[~e.angle_reference & (e.values.real > -150)]
    style = {"color": colour} if marker == "x" else {"facecolors": "none", "edgecolors": colour}
    ax_e.scatter(z.real, z.imag, marker=marker, label=label, **style)
ax_e.axvline(0.0, color="k", lw=0.6)
ax_e.set(xlabel="Re λ (1/s)", ylabel="Im λ (rad/s)", title="Eigenvalues after the tie (t = 0.5 s)")
ax_e.legend()
for label, r in runs.items():
    ax_i.plot(r.t, r["IBR1.i_od"], lw=0.8, label=label)
ax_i.axvline(0.4, color="k", lw=0.6, ls="--")
ax_i.set(xlabel="t (s)", ylabel="IBR1 i_od (A)", title="Terminal current, tie closed at 0.4 s")
ax_i.legend()
fig.tight_layout()
fig.savefig(FIGURE, dpi=110)
print(f"figure: {FIGURE}")
