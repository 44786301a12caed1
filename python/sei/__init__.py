"""Stability enforcement interfaces (SEIs) for inverter-dominated microgrids, from Python.

The same Rust libraries as the command-line tools ``gain-cert``, ``sei-design`` and
``grid-sim``, so a result or a refusal is the same here as there:

* manufacturer: :func:`ibr_model`, :func:`linfnorm`, :func:`ofp_index`, :func:`keygen`,
  :func:`certify`;
* operator: :func:`verify`, :func:`check`, :func:`design`, :func:`network_index`,
  :class:`Scenario` (``eig``, ``run``), :func:`probe_gain`, :func:`validate`.

Errors are the exception classes of the toolkit's exit-code table (``docs/cli.md``), all
subclasses of :class:`SeiError`, with the CLI's message (file and field named); a value
Python cannot make a number of is a :class:`UsageError` too. Input files are read as the
tools read them (regular files only, size-limited, UTF-8). Long computations release the
GIL; :meth:`Scenario.run` stops on Ctrl-C, :func:`linfnorm` and :func:`certify` do not
(they are bounded by ``max_states``).
"""

from __future__ import annotations

import json as _json
import os as _os
import tempfile as _tempfile
from dataclasses import dataclass, field
from pathlib import Path as _Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as _np

from . import _sei
from ._sei import (
    ComputationError,
    InputError,
    LimitError,
    OutputError,
    RejectedError,
    SeiError,
    UsageError,
)

__version__ = _sei.__version__

# The exit status of each exception class, from the one table of docs/cli.md.
SeiError.exit_code = 1
for _cls, _code in (
    (RejectedError, 1),
    (UsageError, 2),
    (InputError, 3),
    (ComputationError, 4),
    (OutputError, 5),
    (LimitError, 6),
):
    _cls.exit_code = _code
del _cls, _code

__all__ = [
    "Gain",
    "Check",
    "Design",
    "Eigen",
    "RunResult",
    "Scenario",
    "Segment",
    "linfnorm",
    "ibr_model",
    "ofp_index",
    "keygen",
    "certify",
    "verify",
    "check",
    "design",
    "network_index",
    "probe_gain",
    "validate",
    "SeiError",
    "RejectedError",
    "UsageError",
    "InputError",
    "ComputationError",
    "OutputError",
    "LimitError",
]

PathLike = Union[str, "_os.PathLike[str]"]

#: Largest model (states) :func:`linfnorm` and :func:`certify` accept, as the CLI's
#: ``--max-states`` default.
DEFAULT_MAX_STATES = 1000
#: Relative margin on both constraints of Lemma 2, as ``sei-design``'s ``--margin``.
DEFAULT_MARGIN = 0.05


def _real(name: str, x) -> float:
    """``x`` as a finite or infinite float, or :class:`UsageError` naming ``name``."""
    try:
        return float(x)
    except (TypeError, ValueError, OverflowError) as e:
        raise UsageError(f"{name}: {x!r} is not a real number ({e})") from None


def _array(name: str, m) -> "_np.ndarray":
    """``m`` as a 2-D float64 array; complex or non-numeric entries are refused (a complex
    matrix's real part is not the model)."""
    try:
        a = _np.asarray(m)
    except (TypeError, ValueError, OverflowError) as e:
        raise UsageError(f"{name}: not an array of numbers ({e})") from None
    if a.dtype.kind not in "biuf":
        raise UsageError(
            f"{name}: entries of type {a.dtype} are refused: a model is real "
            "(for a complex matrix, pass its real form)"
        )
    if a.ndim != 2:
        raise UsageError(f"{name}: a 2-D array is needed, got {a.ndim}-D")
    return a.astype(float)


def _blocks(A, B=None, C=None, D=None):
    """(A, B, C, D) as float64 row-major bytes with shapes; a ``control.StateSpace`` (or
    anything with ``A``, ``B``, ``C``, ``D`` attributes) is accepted for ``A``."""
    if B is None and C is None and all(hasattr(A, k) for k in ("A", "B", "C", "D")):
        A, B, C, D = A.A, A.B, A.C, A.D
    if B is None or C is None:
        raise UsageError("give A, B and C (or a state-space object with A, B, C, D)")
    mats = [_array(name, m) for name, m in (("A", A), ("B", B), ("C", C))]
    if D is None:
        D = _np.zeros((mats[2].shape[0], mats[1].shape[1]))
    mats.append(_array("D", D))
    return [
        (_np.ascontiguousarray(a, dtype="<f8").tobytes(), a.shape[0], a.shape[1]) for a in mats
    ]


def _matrix(block) -> _np.ndarray:
    data, rows, cols = block
    return _np.frombuffer(data, dtype="<f8").reshape(rows, cols).copy()


def _text_of(source, what: str) -> Tuple[str, str, _Path]:
    """A JSON input given as a path or a dict: its text, its name for errors, its base
    directory for relative paths."""
    if isinstance(source, dict):
        return _json.dumps(source), f"<{what} dict>", _Path(".")
    p = _Path(source)
    return _sei.read_input(_os.fspath(p)), str(p), p.parent


@dataclass(frozen=True)
class Gain:
    """A certified bracket of the L2 gain γ = ‖C(sI − A)⁻¹B + D‖∞ (``gain-cert gain``)."""

    #: The certified upper bound (what a certificate states, before rounding up).
    gamma: float
    #: σ_max(G(jω)) at the peak: the norm is at least this.
    gamma_lower: float
    #: Frequency of the peak (rad/s); ``inf`` when it is at ω = ∞.
    peak_rad_s: float
    #: The bounded-real (Riccati) test confirmed ``gamma``.
    confirmed: bool
    #: Level tests made.
    iterations: int
    #: Poles of A: count, spectral abscissa, smallest damping, largest magnitude.
    poles: Dict[str, float] = field(default_factory=dict)


def linfnorm(
    A, B=None, C=None, D=None, tol: float = 1e-9, max_states: int = DEFAULT_MAX_STATES
) -> Gain:
    """The certified H∞ norm of (A, B, C, D), like python-control's ``linfnorm``.

    ``A`` may be a ``control.StateSpace``. ``tol`` is the relative width of the bracket
    (1e-12 to 1e-2). A is required to be Hurwitz; the answer is the certified upper bound
    ``gamma`` with the witnessed ``gamma_lower`` below it. A model of more than
    ``max_states`` states, inputs and outputs is refused (:class:`LimitError`) before any
    work, as ``gain-cert gain --max-states``.
    """
    blocks = _blocks(A, B, C, D)
    size = blocks[0][1] + blocks[1][2] + blocks[2][1]
    if size > int(max_states):
        raise LimitError(
            f"<arrays>: {blocks[0][1]} states + {blocks[1][2]} inputs + {blocks[2][1]} outputs"
            f" = {size}, above max_states = {int(max_states)} (the work grows as the cube)"
        )
    r = _json.loads(_sei.linfnorm(blocks, _real("tol", tol)))
    peak = r["peak_rad_s"]
    return Gain(
        gamma=r["gamma"],
        gamma_lower=r["gamma_lower"],
        peak_rad_s=float("inf") if peak is None else peak,
        confirmed=r["upper_bound_confirmed"],
        iterations=r["iterations"],
        poles=r["poles"],
    )


def ofp_index(A, B=None, C=None, D=None) -> Dict[str, Any]:
    """The output-feedback passivity index of a square system (``gain-cert check-sei``'s
    measure): the largest σ with the system OFP(σ), and how it was bracketed."""
    return _json.loads(_sei.ofp_index(_blocks(A, B, C, D)))


def ibr_model(params) -> Tuple[_np.ndarray, _np.ndarray, _np.ndarray, _np.ndarray]:
    """The small-signal model Δi_odq → Δv_odq of an inverter (``gain-cert model --ibr``),
    from a parameter file's path or its contents as a dict: ``(A, B, C, D)``."""
    text, origin, _ = _text_of(params, "parameter")
    blocks, _names = _sei.ibr_model(text, origin)
    a, b, c, d = (_matrix(m) for m in blocks)
    return a, b, c, d


def ibr_state_names(params) -> List[str]:
    """The state names of :func:`ibr_model`'s A, in order."""
    text, origin, _ = _text_of(params, "parameter")
    return list(_sei.ibr_model(text, origin)[1])


def keygen(directory: PathLike, name: str) -> Dict[str, str]:
    """A manufacturer's Ed25519 key pair, ``NAME.key`` (secret, mode 0600) and ``NAME.pub``
    in ``directory``, as ``gain-cert keygen``; neither file may exist."""
    return _json.loads(_sei.keygen(_os.fspath(directory), name))


def _model_file(model, tmp: str) -> str:
    """A model file path for ``model``: a path as given, or matrices written to a model file
    (``specs/formats/model.md``) in ``tmp``."""
    if isinstance(model, (str, _os.PathLike)):
        return _os.fspath(model)
    if isinstance(model, (tuple, list)):
        blocks = _blocks(*model)
    else:
        blocks = _blocks(model)
    a, b, c, d = (_matrix(m).tolist() for m in blocks)
    p = _os.path.join(tmp, "model.json")
    with open(p, "x", encoding="utf-8") as f:
        _json.dump({"a": a, "b": b, "c": c, "d": d}, f)
    return p


def certify(
    model,
    key: PathLike,
    product: str,
    out: PathLike,
    *,
    opening: Optional[PathLike] = None,
    expires: Optional[str] = None,
    issued_at: Optional[str] = None,
    tol: float = 1e-9,
    max_states: int = DEFAULT_MAX_STATES,
    force: bool = False,
) -> Dict[str, Any]:
    """Computes γ and writes a signed certificate ``out`` and its secret opening, as
    ``gain-cert certify`` (the same bytes format; ``gain-cert verify`` accepts it).

    ``model`` is a model file path, ``(A, B, C, D)`` or a state-space object. Times are
    RFC 3339 (``issued_at`` default now). Returns the paths, γ and the certificate text.
    """
    with _tempfile.TemporaryDirectory(prefix="sei-model-") as tmp:
        path = _model_file(model, tmp)
        r = _json.loads(
            _sei.certify(
                path,
                _os.fspath(key),
                product,
                _os.fspath(out),
                None if opening is None else _os.fspath(opening),
                expires,
                issued_at,
                _real("tol", tol),
                int(max_states),
                bool(force),
            )
        )
    r["text"] = _Path(r["certificate"]).read_text(encoding="utf-8")
    return r


def _trust(trusted) -> Tuple[List[str], Optional[str]]:
    """Trusted keys: a directory of ``.pub`` files, one ``.pub`` file, or a list of them."""
    if trusted is None:
        raise UsageError("trusted: give the trusted public keys (a .pub file, a list, a directory)")
    if isinstance(trusted, (str, _os.PathLike)):
        p = _os.fspath(trusted)
        return ([], p) if _os.path.isdir(p) else ([p], None)
    return [_os.fspath(p) for p in trusted], None


def verify(cert: PathLike, trusted, *, at: Optional[str] = None) -> Dict[str, Any]:
    """Verifies a certificate against the trusted keys (``gain-cert verify``): the signed
    payload, γ and the signer's key id; raises :class:`RejectedError` when it is refused."""
    pubs, d = _trust(trusted)
    return _json.loads(_sei.verify(_os.fspath(cert), pubs, d, at))


@dataclass(frozen=True)
class Check:
    """Lemma 2 at (γ, α, β, κ): β ≥ κγ > 0 and κ > αβ > 0."""

    feasible: bool
    #: σ = ½(1/β + α/κ) when feasible.
    sigma: Optional[float]
    constraints: List[Dict[str, Any]]
    failing: List[str]


def check(gamma: float, alpha: float, beta: float, kappa: float) -> Check:
    """Lemma 2's constraints for an SEI (α, β, κ) on an IBR of gain γ (``sei-design check``)."""
    r = _json.loads(
        _sei.check(
            _real("gamma", gamma),
            _real("alpha", alpha),
            _real("beta", beta),
            _real("kappa", kappa),
        )
    )
    return Check(r["feasible"], r["sigma"], r["constraints"], r["failing"])


@dataclass(frozen=True)
class Design:
    """An SEI design (``sei-design design``): the law Δv'' = (1−κ)Δv − βΔi, Δi'' = −αΔv."""

    alpha: float
    beta: float
    kappa: float
    #: The OFP index Lemma 2 guarantees (S).
    sigma: float
    gamma: float
    effort: float
    objective: str
    margin: float
    constraints: Dict[str, Any]
    #: The whole design (a design file's contents when designed from a certificate).
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)


def design(
    source,
    *,
    sigma: Optional[float] = None,
    objective: str = "paper",
    margin: float = DEFAULT_MARGIN,
    trusted=None,
    at: Optional[str] = None,
    out: Optional[PathLike] = None,
    force: bool = False,
) -> Design:
    """Solves Lemma 2 for α, β, κ.

    ``source`` is a certified γ (a number) or a certificate file, verified against
    ``trusted`` first. ``sigma`` is the target OFP index (default: the least-effort one);
    ``objective`` is ``"paper"`` or ``"min-effort"``. With a certificate and ``out``, the
    design file is written as ``sei-design design --out`` does.
    """
    if isinstance(source, (int, float)) and not isinstance(source, bool):
        if out is not None:
            raise UsageError("out: a design file is written from a certificate only")
        r = _json.loads(
            _sei.design_gamma(
                _real("source", source), sigma, objective, _real("margin", margin)
            )
        )
    else:
        pubs, d = _trust(trusted)
        r = _json.loads(
            _sei.design_certificate(
                _os.fspath(source),
                pubs,
                d,
                at,
                sigma,
                objective,
                _real("margin", margin),
                None if out is None else _os.fspath(out),
                bool(force),
            )
        )
    return Design(
        alpha=r["alpha"],
        beta=r["beta"],
        kappa=r["kappa"],
        sigma=r["sigma"],
        gamma=r["gamma"],
        effort=r["effort"],
        objective=r["objective"],
        margin=r["margin"],
        constraints=r["constraints"],
        raw=r,
    )


def network_index(network) -> Dict[str, Any]:
    """The RL network's passivity index λ_Rmin/λ_Cmax (Theorem 1), from a network file's
    path or its contents as a dict (``sei-design network``)."""
    text, origin, _ = _text_of(network, "network")
    return _json.loads(_sei.network_index(text, origin))


@dataclass(frozen=True)
class Eigen:
    """The small-signal analysis of one topology (``grid-sim eig``)."""

    t: float
    #: Eigenvalues of the Jacobian at the equilibrium (complex, 1/s).
    values: _np.ndarray
    #: Per eigenvalue, the states that participate most: (state, normalised factor) pairs.
    participation: List[List[Tuple[str, float]]]
    #: Per eigenvalue, whether it is an island's angle reference (excluded from ``stable``).
    angle_reference: _np.ndarray
    stable: bool
    max_real_eig: float
    islands: List[Dict[str, Any]]
    equilibrium: Dict[str, float]


@dataclass
class RunResult:
    """A simulation: ``columns`` maps each output column (``t`` first) to a NumPy array;
    ``summary`` is ``summary.json``'s content (stage verdicts, envelopes, energies)."""

    columns: Dict[str, _np.ndarray]
    summary: Dict[str, Any]

    @property
    def t(self) -> _np.ndarray:
        return self.columns["t"]

    def __getitem__(self, name: str) -> _np.ndarray:
        return self.columns[name]

    def to_pandas(self):
        """The columns as a ``pandas.DataFrame`` indexed by ``t`` (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self.columns).set_index("t")


class Segment:
    """ẋ = f(x) of one d-q segment (its topology and SEI references, the ω₀ frame, no
    sensor noise): exactly what ``grid-sim run`` integrates there."""

    def __init__(self, inner: "_sei.Segment"):
        self._inner = inner

    def rhs(self, x: Sequence[float]) -> _np.ndarray:
        """ẋ at state ``x``."""
        xs = _np.ascontiguousarray(x, dtype="<f8")
        return _np.frombuffer(self._inner.rhs(xs.tobytes()), dtype="<f8").copy()

    def jac_sparsity(self) -> Tuple[_np.ndarray, _np.ndarray]:
        """The Jacobian's nonzeros (rows, columns), as the sparse BDF declares them."""
        r, c = self._inner.jac_sparsity()
        return _np.asarray(r, dtype=_np.intp), _np.asarray(c, dtype=_np.intp)

    def zeroed_states(self) -> _np.ndarray:
        """States set to zero when the segment starts (opened lines, disconnected IBRs)."""
        return _np.asarray(self._inner.zeroed_states(), dtype=_np.intp)


class Scenario:
    """A networked-microgrid scenario (``specs/formats/scenario.md``), assembled."""

    def __init__(self, inner: "_sei.Scenario"):
        self._inner = inner

    @classmethod
    def load(cls, path: PathLike) -> "Scenario":
        """Reads a scenario file; its parameter files resolve relative to it."""
        return cls(_sei.Scenario.load(_os.fspath(path)))

    @classmethod
    def from_dict(cls, scenario: Dict[str, Any], base: PathLike = ".") -> "Scenario":
        """Assembles a scenario from its contents; relative paths resolve against ``base``."""
        return cls(_sei.Scenario.from_text(_json.dumps(scenario), _os.fspath(base), "<scenario dict>"))

    @property
    def t_end(self) -> float:
        return self._inner.t_end

    @property
    def state_names(self) -> List[str]:
        return list(self._inner.state_names())

    def segments(self) -> List[float]:
        """The d-q run's segment boundaries: 0, every event and SEI arming time, ``t_end``."""
        return list(self._inner.segments())

    def initial_state(self) -> _np.ndarray:
        """The state a d-q run starts from (the t = 0 equilibrium), in ``state_names`` order."""
        return _np.frombuffer(self._inner.initial_state(), dtype="<f8").copy()

    def segment(self, t: float) -> "Segment":
        """The right-hand side of the d-q segment that starts at ``t`` (for a peer integrator)."""
        return Segment(_sei.Segment(self._inner, _real("t", t)))

    def states(
        self, *, output_step: float = 1e-3, rtol: float = 1e-6, atol: float = 1e-6
    ) -> Tuple[_np.ndarray, _np.ndarray]:
        """The d-q run's raw states: sample times (k,) and states (k, n), as ``run`` integrates."""
        t, x = self._inner.states(
            _real("output_step", output_step), _real("rtol", rtol), _real("atol", atol)
        )
        t = _np.frombuffer(t, dtype="<f8").copy()
        return t, _np.frombuffer(x, dtype="<f8").reshape(len(t), -1).copy()

    def eig(self, t: float = 0.0, *, max_states: int = 20_000) -> Eigen:
        """Eigenvalues and participation factors of the topology in force at ``t``."""
        a = _json.loads(self._inner.eig(_real("t", t), int(max_states)))
        modes = a["eigenvalues"]
        return Eigen(
            t=a["t"],
            values=_np.array([complex(m["re"], m["im"]) for m in modes], dtype=complex),
            participation=[[(p["state"], p["factor"]) for p in m["participation"]] for m in modes],
            angle_reference=_np.array([m["angle_reference"] for m in modes], dtype=bool),
            stable=a["stable"],
            max_real_eig=a["max_real_eig"],
            islands=a["islands"],
            equilibrium={k: v for k, v in a["equilibrium"]},
        )

    def run(
        self,
        mode: str = "dq",
        *,
        converter: str = "switching",
        step: Optional[float] = None,
        output_step: Optional[float] = None,
        rtol: Optional[float] = None,
        atol: Optional[float] = None,
    ) -> RunResult:
        """Simulates the scenario (``grid-sim run``): ``mode`` ``"dq"`` (BDF on the d-q
        model) or ``"emt"`` (three-phase, ``converter`` ``"switching"`` or ``"average"``).

        The work is estimated first and refused above the CLI's default limits
        (:class:`LimitError`). A run that stops early raises :class:`ComputationError`;
        Ctrl-C raises ``KeyboardInterrupt``.
        """
        cols, data, summary = self._inner.run(mode, converter, step, output_step, rtol, atol)
        s = _json.loads(summary)
        table = _np.frombuffer(data, dtype="<f8").reshape(-1, len(cols))
        result = RunResult({c: table[:, k].copy() for k, c in enumerate(cols)}, s)
        if s.get("failure"):
            err = ComputationError(f"the run stopped early: {s['failure']}")
            err.result = result
            raise err
        return result


def probe_gain(
    ibr: PathLike,
    *,
    set: Sequence[str] = (),
    band: Optional[Tuple[float, float]] = None,
    amplitude: Optional[float] = None,
    p_op: Optional[float] = None,
    fmu_timeout: float = 30.0,
) -> Dict[str, Any]:
    """Measures an inverter's gain through its port only (``grid-sim probe-gain``): a
    parameter file (``set``: ``"NAME=VALUE"`` overrides) or an FMU. ``gamma_max`` is an
    empirical lower bound on γ, to hold against a certificate."""
    p = _os.fspath(ibr)
    return _json.loads(
        _sei.probe_gain(p, list(set), band, amplitude, p_op, _real("fmu_timeout", fmu_timeout))
    )


def validate(manifest: PathLike, *, at: Optional[str] = None) -> Dict[str, Any]:
    """Runs a validation manifest (``grid-sim validate``): the report, with ``passed`` and
    every check. A manifest that cannot be run raises."""
    return _json.loads(_sei.validate(_os.fspath(manifest), at))
