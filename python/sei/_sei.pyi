"""Type stubs of the Rust extension ``sei._sei`` (``python/src/lib.rs``).

Matrices cross as ``(bytes, rows, cols)``: little-endian float64, row-major. Structured
results cross as JSON text, the CLI's ``--json`` forms. Use the package ``sei`` instead.
"""

from typing import List, Optional, Tuple

Block = Tuple[bytes, int, int]

__version__: str

class SeiError(Exception): ...
class RejectedError(SeiError): ...
class UsageError(SeiError): ...
class InputError(SeiError): ...
class ComputationError(SeiError): ...
class OutputError(SeiError): ...
class LimitError(SeiError): ...

def read_input(path: str) -> str: ...
def linfnorm(model: Tuple[Block, Block, Block, Block], tol: float) -> str:
    """``gain-cert gain --json``'s report of (A, B, C, D)."""

def ofp_index(model: Tuple[Block, Block, Block, Block]) -> str:
    """The OFP index bracket of (A, B, C, D) as JSON."""

def ibr_model(text: str, origin: str) -> Tuple[List[Block], List[str]]:
    """(A, B, C, D) and the state names of a parameter file's text."""

def keygen(out: str, name: str) -> str:
    """``gain-cert keygen --json``."""

def certify(
    model: str,
    key: str,
    product: str,
    out: str,
    opening: Optional[str],
    expires: Optional[str],
    issued_at: Optional[str],
    tol: float,
    max_states: int,
    force: bool,
) -> str:
    """``gain-cert certify --json``."""

def verify(cert: str, pubs: List[str], trust_dir: Optional[str], at: Optional[str]) -> str:
    """The verified payload, γ and key id as JSON; raises RejectedError when refused."""

def check(gamma: float, alpha: float, beta: float, kappa: float) -> str:
    """Lemma 2's check as JSON."""

def design_gamma(gamma: float, sigma: Optional[float], objective_name: str, margin: float) -> str:
    """A design for a bare γ as JSON."""

def design_certificate(
    cert: str,
    pubs: List[str],
    trust_dir: Optional[str],
    at: Optional[str],
    sigma: Optional[float],
    objective_name: str,
    margin: float,
    out: Optional[str],
    force: bool,
) -> str:
    """A design file's contents as JSON (written to ``out`` when given)."""

def network_index(text: str, origin: str) -> str:
    """``sei-design network --json``."""

def probe_gain(
    ibr: str,
    set: List[str],
    band: Optional[Tuple[float, float]],
    amplitude: Optional[float],
    p_op: Optional[float],
    fmu_timeout: float,
) -> str:
    """``grid-sim probe-gain --json``."""

def validate(manifest: str, at: Optional[str]) -> str:
    """``grid-sim validate --json``'s report."""

class Scenario:
    @staticmethod
    def load(path: str) -> "Scenario": ...
    @staticmethod
    def from_text(text: str, base: str, origin: str) -> "Scenario": ...
    def state_names(self) -> List[str]: ...
    @property
    def t_end(self) -> float: ...
    def eig(self, t: float, max_states: int) -> str: ...
    def segments(self) -> List[float]: ...
    def initial_state(self) -> bytes: ...
    def states(self, output_step: float, rtol: float, atol: float) -> Tuple[bytes, bytes]: ...
    def run(
        self,
        mode: str,
        converter: str,
        step: Optional[float],
        output_step: Optional[float],
        rtol: Optional[float],
        atol: Optional[float],
    ) -> Tuple[List[str], bytes, str]: ...

class Segment:
    def __init__(self, scenario: Scenario, t: float) -> None: ...
    def rhs(self, x: bytes) -> bytes: ...
    def jac_sparsity(self) -> Tuple[List[int], List[int]]: ...
    def zeroed_states(self) -> List[int]: ...
