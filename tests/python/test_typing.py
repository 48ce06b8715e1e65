"""The hand-written stubs of the compiled module match it (mypy.stubtest), and the pure-Python
package type-checks strictly against them."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

_REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

pytest.importorskip("mypy")


def run(*args: str) -> subprocess.CompletedProcess:  # type: ignore[type-arg]
    return subprocess.run([sys.executable, "-m", *args], cwd=_REPO, capture_output=True, text=True, timeout=600)


def test_stubs_match_the_compiled_module() -> None:
    p = run("mypy.stubtest", "moonhop._moonhop")
    assert p.returncode == 0, p.stdout + p.stderr


def test_package_type_checks_strictly() -> None:
    files = [os.path.join("python", "moonhop", f) for f in
             ("__init__.py", "database.py", "chains.py", "_encounter.py", "_table.py", "dates.py", "ephemeris.py", "_checks.py",
              "_propagate.py", "_transfer.py", "flyby.py", "build.py", "_data.py", "plot.py", "lowthrust.py")]
    p = run("mypy", "--strict", "--no-incremental", *files)
    assert p.returncode == 0, p.stdout + p.stderr
