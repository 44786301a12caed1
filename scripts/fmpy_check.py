#!/usr/bin/env python3
"""An exported inverter FMU checked by FMPy, an independent FMI importer.

Usage: fmpy_check.py FMU OUT.json [--step-at T --i-od A --stop T --interval T] [--abc]

Validates the FMU (fmpy.validation.validate_fmu) and simulates it twice, as co-simulation
(the FMU's own RK4) and as model exchange (FMPy's CVode), from its steady state at no load;
at --step-at the grid starts drawing --i-od amperes (the input i_od, current into the
inverter, steps to that value). Writes the problems and the sampled v_od, v_oq, omega to
OUT.json for the toolkit's test (crates/gain-cert/tests/fmpy.rs) to compare with the
simulator's own model of the same inverter.

With --abc (an FMU on the three-phase port, `gain-cert export-fmu --port abc`): validates
it and simulates it as co-simulation at no load (its inputs i_a, i_b, i_c left at 0),
writing v_a, v_b, v_c, omega.
"""
import argparse
import json

import numpy as np
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("fmu")
    ap.add_argument("out")
    ap.add_argument("--step-at", type=float, default=0.01)
    ap.add_argument("--i-od", type=float, default=-10.0)
    ap.add_argument("--stop", type=float, default=0.2)
    ap.add_argument("--interval", type=float, default=1e-3)
    ap.add_argument("--abc", action="store_true")
    a = ap.parse_args()
    problems = validate_fmu(a.fmu)
    if a.abc:
        names = ["v_a", "v_b", "v_c", "omega"]
        r = simulate_fmu(
            a.fmu, fmi_type="CoSimulation", stop_time=a.stop, output_interval=a.interval, output=names
        )
        out = {"fmpy": __import__("fmpy").__version__, "problems": problems}
        out["CoSimulation"] = {n: r[n].tolist() for n in ["time"] + names}
        with open(a.out, "w") as f:
            json.dump(out, f)
        return
    signal = np.array(
        [(0.0, 0.0, 0.0), (a.step_at, 0.0, 0.0), (a.step_at, a.i_od, 0.0), (a.stop, a.i_od, 0.0)],
        dtype=[("time", np.float64), ("i_od", np.float64), ("i_oq", np.float64)],
    )
    out = {"fmpy": __import__("fmpy").__version__, "problems": problems}
    for kind in ["CoSimulation", "ModelExchange"]:
        r = simulate_fmu(
            a.fmu,
            fmi_type=kind,
            stop_time=a.stop,
            output_interval=a.interval,
            input=signal,
            output=["v_od", "v_oq", "omega"],
            relative_tolerance=1e-8,
        )
        out[kind] = {n: r[n].tolist() for n in ["time", "v_od", "v_oq", "omega"]}
    with open(a.out, "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
