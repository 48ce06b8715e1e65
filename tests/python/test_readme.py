"""Every ```python block of README.md runs as written (from a directory where `data/` is the
repository's), so the documented workflow cannot silently break."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

_REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def blocks() -> list:
    with open(os.path.join(_REPO, "README.md"), encoding="utf-8") as f:
        text = f.read()
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_has_python_blocks() -> None:
    assert len(blocks()) >= 3


@pytest.mark.parametrize("k", range(len(blocks())))
def test_readme_block_runs(k: int, tmp_path) -> None:  # type: ignore[no-untyped-def]
    code = blocks()[k]
    if "moonhop.plot" in code:
        pytest.importorskip("matplotlib")
    if "dask" in code:
        pytest.importorskip("distributed")
    os.symlink(os.path.join(_REPO, "data"), tmp_path / "data")
    script = tmp_path / f"block{k}.py"
    script.write_text(code)
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, env=env,
                       timeout=600)
    assert p.returncode == 0, f"README block {k} failed:\n{code}\n--- stdout\n{p.stdout}\n--- stderr\n{p.stderr}"
