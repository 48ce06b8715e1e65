"""Shared pieces of the hostile-input corpus (``test_hostile_*.py``): the ``moonhop`` binary,
tiny build configs, the hostile values, and the limits of a run.

The corpus is bounded for the test command: a fixed seed (``derandomize=True``) and
``MOONHOP_HYPOTHESIS_EXAMPLES`` examples per Python entry point (default 150). A longer run:

    MOONHOP_HYPOTHESIS_EXAMPLES=5000 .venv/bin/python -m pytest -q tests/python/test_hostile_*.py
"""

from __future__ import annotations

import faulthandler
import os
import signal
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, List, Optional

import pytest

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_DB = ROOT / "data" / "moonhop-default.parquet"

#: Examples per Python entry point (a fixed seed: the same cases on every run).
EXAMPLES = int(os.environ.get("MOONHOP_HYPOTHESIS_EXAMPLES", "150"))
#: Wall-clock limit of one call of the Python API, s (a hang fails the test).
CALL_LIMIT_S = 20

#: The hostile values of every flag: NaN, +-inf, negative, zero, huge, empty, non-numeric,
#: out-of-range angle, reversed range, unknown enum.
HOSTILE = {
    "nan": "nan",
    "inf": "inf",
    "-inf": "-inf",
    "negative": "-1",
    "zero": "0",
    "huge": "1e308",
    "empty": "",
    "non-numeric": "abc",
    "angle": "400",
    "reversed": "20:10",
    "enum": "x",
}

#: One work item of about a second (TOF <= 30 d, one seed scan, a coarse grid).
TINY_TOML = """vinf_kms = [1.2]
departures = ["o"]
max_tof_days = 30.0
seed_theta0_deg = [0.0]
lat_step_deg = 2.0
mirror_seeds = false
reseed_scans = 0
"""

#: Two work items (for shards and merges), about a second each.
TWO_ITEMS_TOML = TINY_TOML.replace('["o"]', '["i", "o"]')


def binary() -> Path:
    """The ``moonhop`` binary that ``cargo test --release`` builds (scripts/test.sh)."""
    candidates: List[Path] = []
    if os.environ.get("CARGO_TARGET_DIR"):
        candidates.append(Path(os.environ["CARGO_TARGET_DIR"]) / "release" / "moonhop")
    candidates.append(Path.home() / ".cache" / "moonhop-target" / "release" / "moonhop")
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return c
    pytest.fail(f"no moonhop binary at {', '.join(map(str, candidates))}: run "
                "`cargo build --release -p moonhop-cli` (scripts/test.sh does)")
    raise AssertionError  # unreachable


def run(args: List[str], cwd: Optional[Path] = None, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([str(binary()), *args], capture_output=True, text=True, cwd=cwd, timeout=timeout)


def assert_no_crash(r: subprocess.CompletedProcess, what: str) -> None:
    assert "panicked" not in r.stderr and r.returncode not in (101, -6, -11), f"{what}: crash: {r.stderr!r}"


def assert_one_line_error(r: subprocess.CompletedProcess, what: str, names: List[str], code: int = 2) -> str:
    """Exit ``code`` and exactly one line ``error: ...`` on stderr that names one of ``names``."""
    assert_no_crash(r, what)
    assert r.returncode == code, f"{what}: exit {r.returncode} (wanted {code}); stderr {r.stderr!r}; stdout {r.stdout[:300]!r}"
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), f"{what}: not one error line: {r.stderr!r}"
    assert any(n in lines[0] for n in names), f"{what}: the error does not name {names}: {lines[0]!r}"
    return lines[0]


def build_tiny(tmp: Path, name: str = "tiny.parquet", toml: str = TINY_TOML, extra: Optional[List[str]] = None) -> Path:
    cfg = tmp / (name + ".toml")
    cfg.write_text(toml)
    out = tmp / name
    r = run(["build", "--config", str(cfg), "--out", str(out), "--threads", "1", *(extra or [])])
    assert r.returncode == 0, r.stderr
    return out


@contextmanager
def time_limit(seconds: int, what: str) -> Iterator[None]:
    """Fails (instead of hanging) when the body runs longer than ``seconds``: SIGALRM raises
    TimeoutError in Python code; a call stuck in compiled code (which the alarm cannot
    interrupt) is ended by faulthandler's watchdog at twice the limit, with every thread's
    traceback, so that the test run fails rather than hangs."""
    if sys.platform == "win32":  # pragma: no cover
        yield
        return

    def on_alarm(signum, frame):  # type: ignore[no-untyped-def]
        raise TimeoutError(f"{what}: no answer within {seconds} s")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(seconds)
    faulthandler.dump_traceback_later(2 * seconds, exit=True)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
