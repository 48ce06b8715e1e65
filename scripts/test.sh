#!/usr/bin/env bash
# Runs every test of moonhop (Rust and Python) on a fresh machine: creates .venv, installs the
# Python test dependencies, builds the extension module and runs both suites, then builds the
# wheel, installs it into a throwaway venv and uses it from outside the source tree
# (MOONHOP_WHEEL_CHECK=0 skips that last step).
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/moonhop-target}"
PY="${PYTHON:-python3}"

if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --disable-pip-version-check \
  "maturin>=1.9,<2" "numpy>=2" "scipy>=1.13" "polars>=1.0" "pytest>=8" "mypy>=1.10" \
  "distributed>=2026.8" "matplotlib>=3.11" "hypothesis>=6" "skyfield-data>=7" "jplephem>=2.20" \
  "oem>=0.4,<0.5"
# oem (python-oem): the third-party OEM parser that reads moonhop's OEM files back in the tests.
# The DE421 kernel for the ephemeris tests (Rust and Python): the one skyfield-data ships.
MOONHOP_EPHEMERIS="${MOONHOP_EPHEMERIS:-$(.venv/bin/python -c 'import os, skyfield_data; print(os.path.join(os.path.dirname(skyfield_data.__file__), "data", "de421.bsp"))')}"
export MOONHOP_EPHEMERIS

echo "== One build of the dependencies =="
bash scripts/check-features.sh

echo "== Rust tests =="
cargo test --release --workspace --exclude moonhop-py

echo "== Python extension =="
.venv/bin/maturin develop --release -q

echo "== Python tests =="
.venv/bin/python -m pytest -q "$@"

if [ "${MOONHOP_WHEEL_CHECK:-1}" != "0" ]; then
  echo "== Wheel =="
  # The wheel of `pip install .` (same maturin backend, reusing the extension just built in
  # $CARGO_TARGET_DIR), installed with its dependencies into a fresh venv and used from a
  # temporary directory, so that nothing of the source tree is on the path: the abi3 tag, the
  # extension, the shipped database and a tiny build.
  WHEEL_TMP="$(mktemp -d)"
  trap 'rm -rf "$WHEEL_TMP"' EXIT
  .venv/bin/maturin build --release -q -o "$WHEEL_TMP/dist"
  WHEEL="$(ls "$WHEEL_TMP"/dist/moonhop-*.whl)"
  case "$(basename "$WHEEL")" in
    *-abi3-*) ;;
    *) echo "not an abi3 wheel: $WHEEL" >&2; exit 1 ;;
  esac
  "$PY" -m venv "$WHEEL_TMP/venv"
  "$WHEEL_TMP/venv/bin/python" -m pip install -q --disable-pip-version-check "$WHEEL"
  (cd "$WHEEL_TMP" && "$WHEEL_TMP/venv/bin/python" - "$WHEEL_TMP/venv" <<'PYEOF'
import os
import sys
import tempfile

import polars as pl

import moonhop
from moonhop import _data

venv = os.path.realpath(sys.argv[1])
assert os.path.realpath(moonhop.__file__).startswith(venv), moonhop.__file__
path = _data.default_database_path()
assert str(path).startswith(venv), path
meta = dict(pl.read_parquet_metadata(path))
assert "schema_version" in meta and "config_hash" in meta, sorted(meta)
rows = pl.scan_parquet(path).select(pl.len()).collect().item()
assert rows > 0
traj = moonhop.propagate(1.2, 60.0, "o", -18.971629169184, 81.058874902232, n_points=5)
assert traj.height == 5
with tempfile.TemporaryDirectory() as d:
    s = moonhop.build(
        dict(vinf_kms=[1.2], departures=["o"], max_tof_days=30.0, seed_theta0_deg=[0.0],
             lat_step_deg=2.0, reseed_scans=0, mirror_seeds=False),
        os.path.join(d, "tiny.parquet"), progress=False,
    )
    assert s.rows > 0
print(f"installed moonhop {moonhop.__version__}: default database {path.name} "
      f"({rows} rows), propagate and a build of {s.rows} rows from outside the source tree")
PYEOF
  )
  echo "wheel $(basename "$WHEEL") ($(du -h "$WHEEL" | cut -f1)): ok"
fi
