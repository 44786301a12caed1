#!/usr/bin/env bash
# The Python package's tests: build and install the wheel into a fresh virtual environment
# (target/py-venv), with the test peers (pytest, python-control with Slycot, matplotlib,
# pandas), and run pytest against the toolkit's CLI binaries (target/debug).
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/py-venv
rm -rf "$venv"
python3 -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet ./python
"$venv/bin/python" -m pip install --quiet "pytest>=7" "control>=0.10" "slycot>=0.6" "matplotlib>=3.5" "pandas>=1.5"
cargo build --quiet -p gain-cert -p sei-design -p grid-sim
SEI_BIN_DIR="$PWD/target/debug" "$venv/bin/python" -m pytest -q python/tests "$@"
