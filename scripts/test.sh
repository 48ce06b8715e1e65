#!/usr/bin/env bash
# Runs every test of moonhop (Rust and Python) on a fresh machine: creates .venv, installs the
# Python test dependencies, builds the extension module and runs both suites.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/moonhop-target}"
PY="${PYTHON:-python3}"

if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --disable-pip-version-check \
  "maturin>=1.9,<2" "numpy>=2" "scipy>=1.13" "polars>=1.0" "pytest>=8" "mypy>=1.10"

echo "== Rust tests =="
cargo test --release --workspace --exclude moonhop-py

echo "== Python extension =="
.venv/bin/maturin develop --release -q

echo "== Python tests =="
.venv/bin/python -m pytest -q "$@"
