"""γ from NumPy matrices: the seed's inverters, python-control's AB13DD, the error paths."""

import json
import os

import numpy as np
import pytest

import sei

# `gain-cert gain` on the seed's benchmark GFM (K_iv = 390), pinned by the Rust golden
# tests: the same library call, so the same bits.
GAMMA_GFM = 4.427687742065238
GAMMA_KIV78 = 2.9310096326141934


def test_seed_gfm_gamma(root):
    A, B, C, D = sei.ibr_model(root / "specs/ibr/gfm-pogaku.json")
    assert A.shape == (8, 8) and B.shape == (8, 2) and C.shape == (2, 8)
    g = sei.linfnorm(A, B, C)
    # The paper prints 4.43 (loose tier) ...
    assert abs(g.gamma - 4.43) < 5e-3
    # ... and the toolkit's own figure is pinned to its bracket (tight tier).
    assert g.gamma == pytest.approx(GAMMA_GFM, rel=1e-12)
    assert g.confirmed
    assert g.gamma_lower <= g.gamma <= g.gamma_lower * (1 + 1e-9)
    assert 3000 < g.peak_rad_s < 4500


def test_kiv78_from_dict_equals_file(root):
    path = root / "specs/ibr/gfm-kiv78.json"
    from_file = sei.ibr_model(path)
    from_dict = sei.ibr_model(json.loads(path.read_text()))
    for a, b in zip(from_file, from_dict):
        assert np.array_equal(a, b)
    assert sei.linfnorm(*from_file).gamma == pytest.approx(GAMMA_KIV78, rel=1e-12)
    assert len(sei.ibr_state_names(path)) == 8


def test_matches_cli_gain(root, cli, tmp_path):
    A, B, C, D = sei.ibr_model(root / "specs/ibr/gfm-pogaku.json")
    f = tmp_path / "m.json"
    f.write_text(json.dumps({"a": A.tolist(), "b": B.tolist(), "c": C.tolist(), "d": D.tolist()}))
    r = cli("gain-cert", "gain", "--model", f, "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["gamma"] == sei.linfnorm(A, B, C, D).gamma


def _random_stable(rng, n, m, p):
    A = rng.standard_normal((n, n))
    shift = np.max(np.linalg.eigvals(A).real) + 0.1 + rng.random()
    A -= shift * np.eye(n)
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m))


def test_against_python_control_ab13dd():
    control = pytest.importorskip("control")
    pytest.importorskip("slycot")
    rng = np.random.default_rng(20261216)
    worst = 0.0
    for k in range(30):
        n = int(rng.integers(1, 25))
        m, p = int(rng.integers(1, 4)), int(rng.integers(1, 4))
        A, B, C, D = _random_stable(rng, n, m, p)
        if k % 3 == 0:
            D = np.zeros_like(D)
        sys = control.ss(A, B, C, D)
        ref, _ = control.linfnorm(sys, tol=1e-10)
        g = sei.linfnorm(sys)  # a control.StateSpace is accepted as is
        # AB13DD's bracket is 1e-10 relative, ours 1e-9 and an upper bound.
        worst = max(worst, abs(g.gamma - ref) / ref)
        assert g.gamma >= ref * (1 - 1e-10)
        assert g.gamma_lower <= ref * (1 + 1e-10)
    assert worst < 2e-9, worst


def test_ofp_index_of_passive_system():
    # G(s) = 1/(s + 1) + 0.5. Its OFP index is the largest rho with Re G >= rho |G|^2 on
    # the axis: Re G/|G|^2 = (1.5 + 0.5 w^2)/(2.25 + 0.25 w^2), increasing in w, so its
    # minimum is at w = 0: 1.5/2.25 = 2/3.
    r = sei.ofp_index([[-1.0]], [[1.0]], [[1.0]], [[0.5]])
    assert r["rho_lower"] <= r["rho_upper"]
    assert r["rho_lower"] == pytest.approx(2.0 / 3.0, rel=1e-6)


@pytest.mark.parametrize(
    "args, exc, needle",
    [
        (([[1.0, 2.0]], [[1.0]], [[1.0]]), sei.InputError, "square"),
        ((np.zeros((2, 2, 2)), [[1.0]], [[1.0]]), sei.UsageError, "2-D"),
        (([[0.5]], [[1.0]], [[1.0]]), sei.SeiError, None),
        (([[float("nan")]], [[1.0]], [[1.0]]), sei.SeiError, None),
        (([[-1.0]], [[1.0, 2.0]], [[1.0]], [[0.0]]), sei.SeiError, "D"),
    ],
)
def test_errors_are_typed(args, exc, needle):
    with pytest.raises(exc) as e:
        sei.linfnorm(*args)
    assert isinstance(e.value, sei.SeiError)
    if needle:
        assert needle in str(e.value)


def test_exit_codes_match_cli(cli, tmp_path):
    """An unstable model is the same refusal from Python as from `gain-cert gain`."""
    f = tmp_path / "unstable.json"
    f.write_text(json.dumps({"a": [[0.5]], "b": [[1.0]], "c": [[1.0]]}))
    r = cli("gain-cert", "gain", "--model", f)
    with pytest.raises(sei.SeiError) as e:
        sei.linfnorm([[0.5]], [[1.0]], [[1.0]])
    assert type(e.value).exit_code == r.returncode != 0


def test_bad_parameter_file_names_the_field(root, tmp_path):
    with pytest.raises(sei.InputError, match="lf"):
        sei.ibr_model({"kind": "gfm"})
    with pytest.raises(sei.InputError, match="nope.json"):
        sei.ibr_model(tmp_path / "nope.json")


def test_complex_and_non_numeric_matrices_are_refused():
    # Their real part would be certified in their place.
    A = np.array([[-1.0 + 5j]])
    with pytest.raises(sei.UsageError, match="complex128 are refused"):
        sei.linfnorm(A, [[1.0]], [[1.0]])
    with pytest.raises(sei.UsageError, match="A: entries of type"):
        sei.linfnorm([["a"]], [[1.0]], [[1.0]])
    with pytest.raises(sei.UsageError, match="tol: "):
        sei.linfnorm([[-1.0]], [[1.0]], [[1.0]], tol=10**400)


def test_a_model_above_max_states_is_refused_before_any_work():
    n = 30
    A = -np.eye(n)
    with pytest.raises(sei.LimitError, match="above max_states = 20"):
        sei.linfnorm(A, np.ones((n, 1)), np.ones((1, n)), max_states=20)
    g = sei.linfnorm(A, np.ones((n, 1)), np.ones((1, n)), max_states=40)
    assert abs(g.gamma - n) <= 1e-8 * n


def test_input_files_are_read_as_the_tools_read_them(tmp_path):
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    for bad, needle in [
        (fifo, "not a regular file"),
        ("/dev/zero", "not a regular file"),
    ]:
        with pytest.raises(sei.InputError, match=needle):
            sei.ibr_model(bad)
    latin = tmp_path / "latin1.json"
    latin.write_bytes(b'{"name": "caf\xe9"}')
    with pytest.raises(sei.InputError, match="latin1.json"):
        sei.ibr_model(latin)
