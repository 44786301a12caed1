"""Black-box probe and the pre-deployment validation, from Python."""

import json

import pytest

import sei


def test_probe_gain_below_certified(root):
    r = sei.probe_gain(root / "specs/ibr/gfm-pogaku.json")
    # A lower bound on gamma = 4.4277 ohm, within 2 % of it (the CLI's documented figure).
    assert 0.98 * 4.4277 < r["gamma_max"] <= 4.42769217 * 1.001
    raised = sei.probe_gain(root / "specs/ibr/gfm-pogaku.json", set=["kiv=462"])
    assert raised["gamma_max"] > 1.1 * r["gamma_max"]
    with pytest.raises(sei.UsageError):
        sei.probe_gain(root / "specs/ibr/gfm-pogaku.json", set=["kiv"])


def test_probe_gain_equals_cli(root, cli):
    path = root / "specs/ibr/gfm-kiv78.json"
    r = cli("grid-sim", "probe-gain", path, "--json")
    assert r.returncode == 0, r.stderr
    assert sei.probe_gain(path)["gamma_max"] == json.loads(r.stdout)["gamma_max"]


def test_validate_report(root, cli):
    m = root / "specs/validate/two-ibr.json"
    at = "2026-12-16T12:00:00Z"
    r = sei.validate(m, at=at)
    ref = cli("grid-sim", "validate", m, "--at", at, "--json")
    assert ref.returncode == 0, ref.stderr
    assert r["passed"] is True
    assert [(c["kind"], c["name"], c["passed"]) for c in r["checks"]] == [
        (c["kind"], c["name"], c["passed"]) for c in json.loads(ref.stdout)["checks"]
    ]
    bad = root / "specs/validate/two-ibr-no-sei.json"
    assert sei.validate(bad, at=at)["passed"] is False
    with pytest.raises(sei.InputError):
        sei.validate(root / "specs/validate/missing.json")
