"""Hostile files, crashes and concurrent runs.

- Parquet files truncated at random lengths, with random bytes flipped, with a foreign schema, a
  future schema version or NaN rows: the CLI gives one line and exit 2 (or, for a file that
  still decodes, an answer), Python a MoonhopError; never a panic.
- TOML configs with random keys and types: one line naming the config, exit 2, and an existing
  output left byte for byte as it was.
- SIGKILLs at random moments of a build, each followed by a resume: the same bytes as an
  uninterrupted build. Two builds at once on one output: one builds, the other refuses with a
  one-line message (the output's lock). A full disk (a small tmpfs): a clean failure, and a
  resume once there is space again.

Seeds are fixed (``random.Random(n)``), so every run tries the same files.
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import time
from pathlib import Path
from typing import Dict, List

import polars as pl
import pytest

import moonhop

from hostile_common import (
    TINY_TOML,
    assert_no_crash,
    assert_one_line_error,
    binary,
    build_tiny,
    run,
    time_limit,
)

#: Four work items of a fraction of a second each (for the kill and lock tests).
FOUR_ITEMS_TOML = """vinf_kms = [1.0, 1.2]
departures = ["i", "o"]
max_tof_days = 20.0
seed_theta0_deg = [0.0]
lat_step_deg = 4.0
mirror_seeds = false
reseed_scans = 0
"""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_tiny(tmp_path_factory.mktemp("hostile-files"))


def read_everywhere(path: Path, what: str) -> None:
    """``moonhop info``/``query`` and ``Database.open`` on a hostile file: an answer or a clear
    error, never a panic."""
    for args in (["info", str(path)], ["query", str(path), "--json"]):
        r = run(args)
        assert_no_crash(r, f"{what}: moonhop {args[0]}")
        if r.returncode != 0:
            assert_one_line_error(r, f"{what}: moonhop {args[0]}", [str(path)])
    with time_limit(30, what):
        try:
            moonhop.Database.open(path)
        except moonhop.MoonhopError:
            pass


def test_truncated_parquet(tiny: Path, tmp_path: Path) -> None:
    data = tiny.read_bytes()
    rng = random.Random(1)
    lengths = sorted({0, 1, 4, 8, len(data) - 1, len(data) - 8, *(rng.randrange(len(data)) for _ in range(30))})
    for n in lengths:
        p = tmp_path / f"trunc-{n}.parquet"
        p.write_bytes(data[:n])
        r = run(["info", str(p)])
        assert_one_line_error(r, f"truncated at {n}", [str(p)])
        with pytest.raises(moonhop.InvalidInputError):
            moonhop.Database.open(p)


def test_flipped_bytes(tiny: Path, tmp_path: Path) -> None:
    data = tiny.read_bytes()
    rng = random.Random(2)
    for k in range(40):
        b = bytearray(data)
        for _ in range(rng.choice([1, 2, 8, 64])):
            i = rng.randrange(len(b))
            b[i] ^= 1 << rng.randrange(8)
        p = tmp_path / f"flip-{k}.parquet"
        p.write_bytes(bytes(b))
        read_everywhere(p, f"flipped file {k}")


def test_foreign_schema(tmp_path: Path) -> None:
    p = tmp_path / "foreign.parquet"
    pl.DataFrame({"a": [1, 2], "b": ["x", "y"]}).write_parquet(p)
    assert "not a moonhop database" in assert_one_line_error(run(["info", str(p)]), "foreign", [str(p)])
    with pytest.raises(moonhop.InvalidInputError, match="not a moonhop database"):
        moonhop.Database.open(p)


def _rewrite(src: Path, dst: Path, df: pl.DataFrame, **meta: str) -> None:
    m = dict(pl.read_parquet_metadata(src))
    m.pop("ARROW:schema", None)  # else a reader takes the column types from the original
    m.update(meta)
    df.write_parquet(dst, metadata=m)


def test_future_schema_version(tiny: Path, tmp_path: Path) -> None:
    p = tmp_path / "future.parquet"
    _rewrite(tiny, p, pl.read_parquet(tiny), schema_version="99")
    assert "newer" in assert_one_line_error(run(["info", str(p)]), "future", [str(p)])
    with pytest.raises(moonhop.InvalidInputError, match="99"):
        moonhop.Database.open(p)
    for bad in ("0", "-1", "two", "", "4294967296"):
        q = tmp_path / f"version-{bad or 'empty'}.parquet"
        _rewrite(tiny, q, pl.read_parquet(tiny), schema_version=bad)
        assert_one_line_error(run(["info", str(q)]), f"schema_version {bad!r}", [str(q)])
        with pytest.raises(moonhop.InvalidInputError):
            moonhop.Database.open(q)


def test_foreign_columns_and_metadata(tiny: Path, tmp_path: Path) -> None:
    df = pl.read_parquet(tiny)
    variants = {
        "dropped": df.drop("tof_days"),
        "retyped": df.with_columns(pl.col("revs").cast(pl.Int64)),
        "nulls": df.with_columns(pl.lit(None, dtype=pl.Float64).alias("tof_days")),
        "bad-status": df.with_columns(pl.lit("zzz").alias("status")),
        "bad-subscript": df.with_columns(pl.lit("q").alias("departure")),
    }
    for name, v in variants.items():
        p = tmp_path / f"{name}.parquet"
        _rewrite(tiny, p, v)
        assert_one_line_error(run(["info", str(p)]), name, [str(p)])
    for key, value in {"config": "vinf_kms = 'x'", "items": "[nope", "kind": "table", "config_hash": "",
                       "constants": "{", "tolerances": "[1]"}.items():
        p = tmp_path / f"meta-{key}.parquet"
        _rewrite(tiny, p, df, **{key: value})
        read_everywhere(p, f"metadata {key}={value!r}")


def test_nan_rows(tiny: Path, tmp_path: Path) -> None:
    df = pl.read_parquet(tiny)
    for col in ("vinf_kms", "theta0_deg", "lat0_deg", "tof_days", "vinf_f_kms", "miss_km"):
        p = tmp_path / f"nan-{col}.parquet"
        _rewrite(tiny, p, df.with_columns(pl.when(pl.int_range(pl.len()) == 0).then(float("nan"))
                                          .otherwise(pl.col(col)).alias(col)))
        read_everywhere(p, f"NaN in {col}")
        r = run(["validate", str(p)])
        assert_no_crash(r, f"validate NaN in {col}")
        if r.returncode != 0:
            assert_one_line_error(r, f"validate NaN in {col}", [str(p), "validate"], code=r.returncode)
            assert r.returncode in (1, 2)


# --- configs ----------------------------------------------------------------------------------

KEYS = ["vinf_kms", "departures", "max_tof_days", "max_revs", "seed_theta0_deg", "lat_step_deg", "miss_tol_km", "rtol",
        "scan_rtol", "scan_refine_levels", "impact_alt_km", "mirror_seeds", "reseed_scans", "seed_tof_margin_days", "ds_max",
        "integrator", "warp", "Vinf_kms", "vinf-kms",
        "[table]", "a.b"]
VALUES = ["nan", "inf", "-inf", "-1", "0", "1e308", '""', '"abc"', "400", '"20:10"', '"x"', "[]", "[nan]", '["x"]',
          '["i", "i"]', "[1.2, 1.2]", "true", "{a = 1}", "18446744073709551616", "1979-05-27", "[[1.0]]", "'''\n'''",
          "0.000001", "-6379", "65", "1e-16", '"scalar"', '"batched"', '"Batched"']


def random_toml(rng: random.Random) -> str:
    lines = []
    for _ in range(rng.randint(1, 4)):
        key = rng.choice(KEYS)
        lines.append(key if key.startswith("[") else f"{key} = {rng.choice(VALUES)}")
    if rng.random() < 0.2:
        lines.append(rng.choice(["= 1", "vinf_kms = ", "vinf_kms = [1.2", "\x00", "vinf_kms = 1.2\nvinf_kms = 1.2"]))
    return TINY_TOML + "\n".join(lines) + "\n" if rng.random() < 0.5 else "\n".join(lines) + "\n"


def test_random_configs_leave_the_output_alone(tiny: Path, tmp_path: Path) -> None:
    before = tiny.read_bytes()
    rng = random.Random(3)
    for k in range(120):
        text = random_toml(rng)
        cfg = tmp_path / f"cfg-{k}.toml"
        cfg.write_text(text)
        r = run(["build", "--config", str(cfg), "--out", str(tiny)])
        assert_no_crash(r, f"config {text!r}")
        if r.returncode == 0:
            assert r.stdout.startswith("up to date"), f"config {text!r} rebuilt the output: {r.stdout}"
        else:
            assert_one_line_error(r, f"config {text!r}", ["config"])
        assert tiny.read_bytes() == before, f"config {text!r} changed the output"
        assert not (tiny.parent / (tiny.name + ".parts")).exists()
        # The same through Python.
        try:
            moonhop.build(cfg, tiny, progress=False)
        except moonhop.MoonhopError:
            pass
        assert tiny.read_bytes() == before, f"config {text!r} changed the output (Python)"


# --- crashes and concurrency ------------------------------------------------------------------


def _write_cfg(d: Path, text: str = FOUR_ITEMS_TOML) -> Path:
    cfg = d / "cfg.toml"
    cfg.write_text(text)
    return cfg


def _build_args(cfg: Path, out: Path) -> List[str]:
    return [str(binary()), "build", "--config", str(cfg), "--out", str(out), "--threads", "2"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Dict[str, object]:
    d = tmp_path_factory.mktemp("hostile-reference")
    cfg = _write_cfg(d)
    # The quickest of three builds (the first, cold, can take several times the others; the kills
    # are drawn within this time, so that most land while a build runs).
    walls = []
    for k in range(3):
        t0 = time.perf_counter()
        r = subprocess.run(_build_args(cfg, d / f"ref-{k}.parquet"), capture_output=True, text=True)
        walls.append(time.perf_counter() - t0)
        assert r.returncode == 0, r.stderr
    data = (d / "ref-0.parquet").read_bytes()
    assert all((d / f"ref-{k}.parquet").read_bytes() == data for k in range(3))
    return {"bytes": data, "wall_s": min(walls)}


def _leftovers(d: Path, out: Path) -> List[str]:
    return sorted(p.name for p in d.iterdir() if p.name.startswith(out.name) and p != out)


def test_twenty_kills_then_resume_give_the_same_bytes(reference: Dict[str, object], tmp_path: Path) -> None:
    rng = random.Random(4)
    wall = float(reference["wall_s"])  # type: ignore[arg-type]
    kills = campaigns = 0
    while kills < 20:
        campaigns += 1
        d = tmp_path / f"campaign-{campaigns}"
        d.mkdir()
        cfg = _write_cfg(d)
        out = d / "db.parquet"
        while True:
            p = subprocess.Popen(_build_args(cfg, out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            time.sleep(rng.uniform(0.0, 1.1 * wall))
            if p.poll() is None:
                p.send_signal(signal.SIGKILL)
                p.wait()
                kills += 1
                # Whatever the moment, a reader sees no output or a complete one.
                if out.exists():
                    assert run(["info", str(out)]).returncode == 0
                continue
            assert p.wait() == 0, "a build that was not killed failed"
            break
        assert out.read_bytes() == reference["bytes"], f"campaign {campaigns}: different bytes after kills"
        assert _leftovers(d, out) == [], _leftovers(d, out)
        assert campaigns < 40, "the builds finish before the kills"


def test_two_builds_at_once_do_not_corrupt_the_output(reference: Dict[str, object], tmp_path: Path) -> None:
    for k, delay in enumerate([0.0, 0.05, 0.3]):
        d = tmp_path / f"pair-{k}"
        d.mkdir()
        cfg = _write_cfg(d)
        out = d / "db.parquet"
        a = subprocess.Popen(_build_args(cfg, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        b = subprocess.Popen(_build_args(cfg, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        results = [(p.wait(), *p.communicate()) for p in (a, b)]
        codes = sorted(code for code, _, _ in results)
        assert codes in ([0, 0], [0, 1]), results
        for code, _, err in results:
            if code == 1:
                lines = err.splitlines()
                assert len(lines) == 1 and "another moonhop build is writing it" in lines[0], err
        assert out.read_bytes() == reference["bytes"]
        assert _leftovers(d, out) == []


def test_the_lock_of_a_killed_build_is_released(reference: Dict[str, object], tmp_path: Path) -> None:
    cfg = _write_cfg(tmp_path)
    out = tmp_path / "db.parquet"
    p = subprocess.Popen(_build_args(cfg, out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    lock = tmp_path / "db.parquet.lock"
    t0 = time.perf_counter()
    while not lock.exists():
        assert time.perf_counter() - t0 < 30 and p.poll() is None, "no lock file while building"
        time.sleep(0.005)
    r = run(["build", "--config", str(cfg), "--out", str(out)])
    assert_one_line_error(r, "second build", ["another moonhop build is writing it"], code=1)
    p.send_signal(signal.SIGKILL)
    p.wait()
    r = run(["build", "--config", str(cfg), "--out", str(out)])
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() == reference["bytes"]


def _mount_tmpfs(d: Path, size: str) -> bool:
    d.mkdir(exist_ok=True)
    return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(d)], capture_output=True).returncode == 0


def test_a_full_disk_fails_cleanly_and_resumes(reference: Dict[str, object], tmp_path: Path) -> None:
    if shutil.which("mount") is None or os.geteuid() != 0:
        pytest.skip("needs root and mount(8) for a small tmpfs")
    ref = reference["bytes"]
    assert isinstance(ref, bytes)
    # Room for the parts (each about a third of the output) but not for the output too.
    for size_kb in (4, max(8, (len(ref) * 3 // 2) // 1024)):
        disk = tmp_path / f"disk-{size_kb}"
        if not _mount_tmpfs(disk, f"{size_kb}k"):
            pytest.skip("mount -t tmpfs is not permitted here")
        try:
            cfg = _write_cfg(tmp_path)
            out = disk / "db.parquet"
            r = run(["build", "--config", str(cfg), "--out", str(out), "--threads", "2"])
            assert_one_line_error(r, f"build on a full {size_kb} KiB disk", [str(disk)], code=1)
            assert "No space left on device" in r.stderr, r.stderr
            assert not out.exists()
            assert not [p for p in disk.rglob("*") if ".tmp-" in p.name], "a temporary was left behind"
            subprocess.run(["mount", "-o", "remount,size=16m", str(disk)], check=True)
            r = run(["build", "--config", str(cfg), "--out", str(out), "--threads", "2"])
            assert r.returncode == 0, r.stderr
            assert out.read_bytes() == ref
            assert _leftovers(disk, out) == []
        finally:
            subprocess.run(["umount", str(disk)], capture_output=True)
