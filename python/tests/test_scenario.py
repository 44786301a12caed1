"""Scenarios from Python against `grid-sim`: eigenvalues, runs, limits, Ctrl-C, the GIL."""

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import sei


def test_eig_equals_cli(root, cli):
    path = root / "specs/scenarios/two-ibr.json"
    r = cli("grid-sim", "eig", path, "--at", "0.5", "--json")
    assert r.returncode == 0, r.stderr
    ref = json.loads(r.stdout)
    e = sei.Scenario.load(path).eig(0.5)
    assert np.array_equal(e.values, np.array([complex(m["re"], m["im"]) for m in ref["eigenvalues"]]))
    assert e.stable == ref["stable"] is False
    # The seed's two-IBR case: the tie makes a growing mode near 8 Hz.
    k = int(np.argmax(e.values.real))
    assert e.values[k].real > 0.5 and 45 < abs(e.values[k].imag) < 55
    assert e.participation[k][0][0].startswith("IBR")


def test_sei_stabilises_every_stage(root):
    s = sei.Scenario.load(root / "specs/scenarios/two-ibr-sei.json")
    assert s.eig(0.0).stable and s.eig(0.5).stable
    assert s.eig(0.5).max_real_eig < -1.0
    with pytest.raises(sei.UsageError, match="outside"):
        s.eig(s.t_end + 1)


def test_run_equals_cli_csv(root, cli, tmp_path):
    path = root / "specs/scenarios/two-ibr-sei.json"
    out = tmp_path / "run"
    r = cli("grid-sim", "run", path, "--out", out, "--json")
    assert r.returncode == 0, r.stderr
    res = sei.Scenario.load(path).run()
    with open(out / "timeseries.csv", newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    assert len(res.t) == body.shape[0] == 20001
    for k, name in enumerate(header):
        # The CSV holds each float's shortest round-trip text: the same bits.
        assert np.array_equal(res[name], body[:, k]), name
    summary = json.loads((out / "summary.json").read_text())
    assert [s["stable"] for s in res.summary["stages"]] == [s["stable"] for s in summary["stages"]]
    df = res.to_pandas()
    assert df.index.name == "t" and "IBR1.i_od" in df.columns


def test_emt_average_run(root):
    sc = json.loads((root / "specs/scenarios/two-ibr-sei.json").read_text())
    sc["simulation"] = {"t_end": 0.05}
    sc["events"] = []
    s = sei.Scenario.from_dict(sc, base=root / "specs/scenarios")
    r = s.run("emt", converter="average")
    assert "IBR1.i_a" in r.columns
    assert r.t[-1] == pytest.approx(0.05)
    # Balanced three-wire network: the phase currents sum to zero.
    total = r["IBR1.i_a"] + r["IBR1.i_b"] + r["IBR1.i_c"]
    assert np.max(np.abs(total)) < 1e-9 * np.max(np.abs(r["IBR1.i_a"]))


def test_bad_requests(root):
    s = sei.Scenario.load(root / "specs/scenarios/two-ibr.json")
    with pytest.raises(sei.UsageError, match="mode"):
        s.run("phasor")
    with pytest.raises(sei.UsageError, match="output_step"):
        s.run(output_step=-1.0)
    with pytest.raises(sei.InputError, match="scenario dict"):
        sei.Scenario.from_dict({"name": "x"})
    with pytest.raises(sei.InputError, match="missing.json"):
        sei.Scenario.load(root / "missing.json")
    sc = json.loads((root / "specs/scenarios/two-ibr.json").read_text())
    sc["simulation"]["t_end"] = 1e5
    with pytest.raises(sei.LimitError):
        sei.Scenario.from_dict(sc, base=root / "specs/scenarios").run()


# The child installs Python's own Ctrl-C handler: a process started with SIGINT ignored
# (any background job of a non-interactive shell, as CI scripts often are) inherits that,
# and Python then installs none.
LONG = """
import json, signal, sys, sei
signal.signal(signal.SIGINT, signal.default_int_handler)
sc = json.load(open(sys.argv[1]))
sc["simulation"] = {"t_end": 60.0, "output_step": 0.01}
s = sei.Scenario.from_dict(sc, base=sys.argv[2])
print("started", flush=True)
s.run("emt")  # about 20 s of switching EMT on the project's machine
print("finished", flush=True)
"""


def test_ctrl_c_interrupts_a_run(root, tmp_path):
    p = subprocess.Popen(
        [sys.executable, "-c", LONG, str(root / "specs/scenarios/two-ibr-sei.json"),
         str(root / "specs/scenarios")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    assert p.stdout.readline().strip() == "started"
    time.sleep(1.0)
    sent = time.monotonic()
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=30)
    waited = time.monotonic() - sent
    assert "finished" not in out
    assert "KeyboardInterrupt" in err, err
    assert waited < 5.0, waited  # the run checks for a signal every 0.1 s


def test_gil_is_released_during_a_run(root):
    s = sei.Scenario.load(root / "specs/scenarios/ten-ibr-sei5.json")
    done = threading.Event()
    ticks = 0

    def work():
        s.run()
        done.set()

    t = threading.Thread(target=work)
    t.start()
    while not done.is_set():
        ticks += 1
        time.sleep(0.001)
    t.join()
    # With the GIL held for the whole run this thread could not have ticked at all.
    assert ticks > 50, ticks


def test_segments_give_a_peer_integrator_the_same_model(root):
    """`Segment.rhs` is what a d-q run integrates: SciPy's BDF on it, from the run's
    initial state, restarted at the same boundaries with the declared Jacobian pattern,
    follows `Scenario.states` to integration accuracy (both
    rtol = atol = 1e-6: 1e-4 of each state's peak, at least 1 in its unit, through the tie's
    transient; python/bench/grid_scipy.py measures 1.5e-5 on 50 inverters)."""
    scipy = pytest.importorskip("scipy")
    from scipy.integrate import solve_ivp

    s = sei.Scenario.load(root / "specs/scenarios/two-ibr-sei.json")
    s_end = sei.Scenario.from_dict(
        {**json.loads((root / "specs/scenarios/two-ibr-sei.json").read_text()),
         "simulation": {"t_end": 0.6}},
        base=root / "specs/scenarios",
    )
    x0 = s_end.initial_state()
    assert len(x0) == len(s_end.state_names)
    # In the ω₀ frame the equilibrium rotates slowly (δ̇ = ω_isl − ω₀), so ẋ is small but
    # not zero there.
    f0 = s_end.segment(0.0).rhs(x0)
    assert f0.shape == x0.shape and np.isfinite(f0).all()
    assert s_end.segments() == [0.0, 0.4, 0.6]
    t, x = s_end.states(output_step=1e-3)
    assert np.allclose(x[0], x0, rtol=1e-12, atol=1e-12)  # open lines zeroed at the start
    n = len(x0)
    xs, y = [], x0.copy()
    segs = s_end.segments()
    for k, (ta, tb) in enumerate(zip(segs, segs[1:])):
        seg = s_end.segment(ta)
        y[seg.zeroed_states()] = 0.0
        r, c = seg.jac_sparsity()
        assert set(zip(range(n), range(n))) <= set(zip(r.tolist(), c.tolist()))
        pattern = scipy.sparse.csc_matrix((np.ones(len(r)), (r, c)), shape=(n, n))
        want = t[((t >= ta) if k == 0 else (t > ta)) & (t <= tb)]
        sol = solve_ivp(lambda _t, v: seg.rhs(v), (ta, tb), y, method="BDF", rtol=1e-6,
                        atol=1e-6, jac_sparsity=pattern, t_eval=want)
        assert sol.status == 0
        xs.append(sol.y.T)
        y = sol.y[:, -1].copy()
    xs = np.vstack(xs)
    scale = np.maximum(np.abs(x).max(axis=0), 1.0)
    assert (np.abs(xs - x) / scale).max() < 1e-4
    with pytest.raises(sei.UsageError, match="states"):
        s.segment(0.0).rhs([1.0, 2.0])
    with pytest.raises(sei.UsageError, match="outside"):
        s.segment(-1.0)


def test_a_scenario_with_fmu_inverters(root, cli, tmp_path):
    # The FMUs run in worker processes: the extension finds the toolkit's worker on PATH
    # (here grid-sim, served with its worker flag). In a child interpreter, so that PATH is
    # the one the module sees at import.
    fmus = {}
    for f in ["gfm-pogaku", "gfm-kiv78"]:
        fmus[f] = tmp_path / f"{f}.fmu"
        r = cli(
            "gain-cert", "export-fmu", "--for", "certification",
            "--ibr", root / f"specs/ibr/{f}.json", "--out", fmus[f],
        )
        assert r.returncode == 0, r.stderr
    sc = json.loads((root / "specs/scenarios/two-ibr-sei-fmu.json").read_text())
    for ibr, f in zip(sc["ibrs"], ["gfm-pogaku", "gfm-kiv78"]):
        ibr["fmu"] = str(fmus[f])
    path = tmp_path / "fmu.json"
    path.write_text(json.dumps(sc))
    bin_dir = os.environ.get("SEI_BIN_DIR", str(root / "target" / "debug"))
    code = (
        "import sys, sei, numpy as np\n"
        "f = sei.Scenario.load(sys.argv[1]).run()\n"
        "p = sei.Scenario.load(sys.argv[2]).run()\n"
        "print(max(float(np.max(np.abs(f[c] - p[c]))) for c in ['IBR1.i_od', 'IBR2.i_oq']))\n"
        "print([s['stable'] for s in f.summary['stages']] == [s['stable'] for s in p.summary['stages']])\n"
    )
    env = dict(os.environ, PATH=bin_dir + os.pathsep + os.environ.get("PATH", ""))
    env.pop("SEI_FMU_WORKER", None)
    r = subprocess.run(
        [sys.executable, "-c", code, str(path), str(root / "specs/scenarios/two-ibr-sei.json")],
        capture_output=True, text=True, env=env, timeout=600,
    )
    assert r.returncode == 0, r.stderr
    diff, same = r.stdout.split()
    # The same equations through the port (tests/tests/fmu_scenarios.rs: 2.6e-11 A).
    assert float(diff) < 1e-8 and same == "True"
