"""Shared fixtures: the repository root and the toolkit's command-line binaries.

The binaries are the peers of the Python API: a certificate made by one side must verify
on the other. ``SEI_BIN_DIR`` names the directory holding ``gain-cert``, ``sei-design``
and ``grid-sim`` (``python/test.sh`` sets it to ``target/debug`` after building them).
"""

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _bin(name: str) -> str:
    d = os.environ.get("SEI_BIN_DIR", str(ROOT / "target" / "debug"))
    p = Path(d) / name
    if not p.is_file():
        pytest.fail(f"{p} is missing: build it (python/test.sh does) or set SEI_BIN_DIR")
    return str(p)


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT


@pytest.fixture(scope="session")
def cli():
    """Runs a toolkit binary: ``cli("gain-cert", "verify", ...)`` -> CompletedProcess."""

    def run(tool: str, *args: str, cwd=None) -> subprocess.CompletedProcess:
        return subprocess.run(
            [_bin(tool), *map(str, args)], capture_output=True, text=True, cwd=cwd or ROOT
        )

    return run
