#!/usr/bin/env python3
"""An exported inverter FMU checked by FMPy, an independent FMI importer.

Usage: fmpy_check.py FMU OUT.json [--step-at T --i-od A --stop T --interval T]
                     [--kinds CoSimulation,ModelExchange] [--abc]

Validates the FMU (fmpy.validation.validate_fmu) and simulates it for each of --kinds, as
co-simulation (the FMU's own RK4) and as model exchange (FMPy's CVode; an operator's export
has co-simulation only), from its steady state at no load;
at --step-at the grid starts drawing --i-od amperes (the input i_od, current into the
inverter, steps to that value). Writes the problems and the sampled v_od, v_oq, omega to
OUT.json for the toolkit's test (crates/gain-cert/tests/fmpy.rs) to compare with the
simulator's own model of the same inverter.

With --hidden: also tries, through FMPy's low-level API, what an operator's export must
refuse (instantiation for model exchange; on a co-simulation instance, fmi2GetReal of the
certification export's first state value reference, fmi2GetDirectionalDerivative and
fmi2GetFMUstate), and writes for each call whether it was refused.

With --abc (an FMU on the three-phase port, `gain-cert export-fmu --port abc`): validates
it and simulates it as co-simulation at no load (its inputs i_a, i_b, i_c left at 0),
writing v_a, v_b, v_c, omega.
"""
import argparse
import json

import numpy as np
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu


def hidden_calls(fmu):
    """Each call an operator's export must refuse: True if it was refused."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model, FMU2Slave

    md = read_model_description(fmu)
    unzipped = extract(fmu)
    out = {}
    args = dict(
        guid=md.guid,
        unzipDirectory=unzipped,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="probe",
    )
    try:
        m = FMU2Model(**args)
        m.instantiate()
        out["model_exchange"] = False
        m.freeInstance()
    except Exception:
        out["model_exchange"] = True
    s = FMU2Slave(**args)
    s.instantiate()
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    for name, call in [
        ("get_state_100", lambda: s.getReal([100])),
        ("get_derivative_200", lambda: s.getReal([200])),
        ("directional_derivative", lambda: s.getDirectionalDerivative([3], [1], [1.0])),
        ("get_fmu_state", lambda: s.getFMUstate()),
    ]:
        try:
            call()
            out[name] = False
        except Exception:
            out[name] = True
    s.terminate()
    s.freeInstance()
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("fmu")
    ap.add_argument("out")
    ap.add_argument("--step-at", type=float, default=0.01)
    ap.add_argument("--i-od", type=float, default=-10.0)
    ap.add_argument("--stop", type=float, default=0.2)
    ap.add_argument("--interval", type=float, default=1e-3)
    ap.add_argument("--kinds", default="CoSimulation,ModelExchange")
    ap.add_argument("--abc", action="store_true")
    ap.add_argument("--hidden", action="store_true")
    a = ap.parse_args()
    problems = validate_fmu(a.fmu)
    hidden = hidden_calls(a.fmu) if a.hidden else None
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
    if hidden is not None:
        out["hidden"] = hidden
    for kind in a.kinds.split(","):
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
