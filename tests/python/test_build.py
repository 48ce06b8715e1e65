"""moonhop.build: single-process and Dask builds of one tiny config give the same database;
every bad config, path or argument raises a moonhop exception of the right class."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Dict, Iterator

import polars as pl
import pytest

import moonhop
from moonhop.build import shards_dir

#: Two v-infinity levels and both departures (4 work items), TOF <= 30 d, one coarse seed scan:
#: about 2 s on one core.
TINY: Dict[str, Any] = dict(
    vinf_kms=[0.9, 1.2],
    departures=["i", "o"],
    max_tof_days=30.0,
    seed_theta0_deg=[0.0],
    lat_step_deg=1.0,
    reseed_scans=0,
    mirror_seeds=False,
)

TINY_TOML = """\
vinf_kms = [0.9, 1.2]
departures = ["i", "o"]
max_tof_days = 30.0
seed_theta0_deg = [0.0]
lat_step_deg = 1.0
reseed_scans = 0
mirror_seeds = false
"""


def metadata(path: Path) -> Dict[str, str]:
    return dict(pl.read_parquet_metadata(path))


@pytest.fixture(scope="module")
def single(tmp_path_factory: pytest.TempPathFactory) -> moonhop.BuildSummary:
    out = tmp_path_factory.mktemp("single") / "tiny.parquet"
    return moonhop.build(TINY, out, threads=2, progress=False)


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as c:
        yield c


def test_single_process_build(single: moonhop.BuildSummary) -> None:
    assert single.path.is_file()
    assert single.items == 4 and single.items_computed == 4 and not single.up_to_date
    assert single.shards == 0
    df = pl.read_parquet(single.path)
    assert df.height == single.rows > 0
    assert single.converged == (df["status"] == "converged").sum()
    assert single.names == tuple(sorted(df["name"].unique().to_list()))
    assert single.vinf_levels_kms == (0.9, 1.2)
    assert set(df["departure"].unique()) == {"i", "o"}
    assert (df["tof_days"] <= 30.0).all()
    meta = metadata(single.path)
    assert meta["config_hash"] == single.config_hash
    assert meta["kind"] == "database"
    # The parts directory is gone once the output is written.
    assert not single.path.with_name(single.path.name + ".parts").exists()


def test_rebuild_is_up_to_date(single: moonhop.BuildSummary) -> None:
    before = single.path.read_bytes()
    again = moonhop.build(TINY, single.path, progress=False)
    assert again.up_to_date and again.items_computed == 0
    assert again.rows == single.rows and again.config_hash == single.config_hash
    assert single.path.read_bytes() == before


def test_toml_path_and_dict_are_the_same_config(single: moonhop.BuildSummary, tmp_path: Path) -> None:
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY_TOML)
    out = tmp_path / "from-toml.parquet"
    s = moonhop.build(cfg, out, progress=False)  # os.PathLike
    assert s.config_hash == single.config_hash
    assert out.read_bytes() == single.path.read_bytes()
    s2 = moonhop.build(str(cfg), out, progress=False)  # str: a path
    assert s2.up_to_date


def test_dask_build_equals_single_process_build(
    single: moonhop.BuildSummary, client: Any, tmp_path: Path
) -> None:
    out = tmp_path / "dask.parquet"
    s = moonhop.build(TINY, out, client=client)
    assert s.shards == 2  # one task per worker
    assert s.items == 4 and s.items_computed == 4
    assert s.rows == single.rows and s.names == single.names
    a = pl.read_parquet(single.path)
    b = pl.read_parquet(out)
    assert a.equals(b)
    ma, mb = metadata(single.path), metadata(out)
    assert mb["config_hash"] == ma["config_hash"] == single.config_hash
    assert mb["kind"] == "database"
    assert mb["items"] == ma["items"]
    assert "shard" not in mb
    # Same rows, same metadata, no wall-clock value: the same bytes.
    assert out.read_bytes() == single.path.read_bytes()
    # The shard files are removed after the merge.
    assert not shards_dir(out).exists()
    # Built again: nothing to do.
    again = moonhop.build(TINY, out, client=client)
    assert again.up_to_date and again.items_computed == 0


def test_dask_build_more_shards_than_workers(
    single: moonhop.BuildSummary, client: Any, tmp_path: Path
) -> None:
    out = tmp_path / "dask4.parquet"
    s = moonhop.build(TINY, out, client=client, shards=10)  # capped at the 4 work items
    assert s.shards == 4
    assert out.read_bytes() == single.path.read_bytes()


def test_dask_build_refuses_bad_config_before_submitting(client: Any, tmp_path: Path) -> None:
    with pytest.raises(moonhop.InvalidInputError, match="nope"):
        moonhop.build(dict(TINY, nope=1), tmp_path / "x.parquet", client=client)
    assert not (tmp_path / "x.parquet.shards").exists()
    with pytest.raises(moonhop.InvalidInputError, match="shards"):
        moonhop.build(TINY, tmp_path / "x.parquet", client=client, shards=0)


def test_dask_task_error_reaches_the_client(
    single: moonhop.BuildSummary, client: Any, tmp_path: Path
) -> None:
    out = tmp_path / "y.parquet"
    sdir = shards_dir(out)
    sdir.mkdir()
    (sdir / "shard-2-of-2.parquet").write_bytes(b"junk")  # what a worker cannot overwrite
    with pytest.raises(moonhop.InvalidInputError, match="not a moonhop database"):
        moonhop.build(TINY, out, client=client)
    assert not out.exists()
    # The other shard was waited for and stays: once the junk is gone, a re-run reuses it.
    assert (sdir / "shard-1-of-2.parquet").is_file()
    (sdir / "shard-2-of-2.parquet").unlink()
    s = moonhop.build(TINY, out, client=client)
    assert s.items_computed == 2  # shard 1 (items 0 and 2) was reused
    assert out.read_bytes() == single.path.read_bytes() and not sdir.exists()
    # force=True rebuilds everything, as `moonhop build --force` does, and replaces junk.
    sdir.mkdir()
    (sdir / "shard-2-of-2.parquet").write_bytes(b"junk")
    s = moonhop.build(TINY, out, client=client, force=True)
    assert s.items_computed == 4 and not s.up_to_date
    assert out.read_bytes() == single.path.read_bytes() and not sdir.exists()


# --- errors -------------------------------------------------------------------------------


def test_missing_config_file(tmp_path: Path) -> None:
    missing = tmp_path / "no-such-config.toml"
    with pytest.raises(FileNotFoundError) as info:
        moonhop.build(missing, tmp_path / "x.parquet")
    assert isinstance(info.value, moonhop.MoonhopError)
    assert isinstance(info.value, moonhop.NotFoundError)
    assert info.value.filename == str(missing)


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(TINY, unknown_key=1.0), "unknown_key"),
        (dict(TINY, vinf_kms=[-0.5]), "vinf_kms"),
        (dict(TINY, vinf_kms=[float("nan")]), "JSON"),
        (dict(TINY, departures=["x"]), "departures"),
        (dict(TINY, max_tof_days="long"), "max_tof_days|string"),
        (dict(TINY, vinf_kms=[]), "vinf_kms"),
        (dict(TINY, lat_step_deg=0.0), "lat_step_deg"),
    ],
    ids=["unknown-key", "negative-vinf", "nan-vinf", "bad-departure", "wrong-type", "no-level", "zero-step"],
)
def test_bad_config_dict(bad: Dict[str, Any], match: str, tmp_path: Path) -> None:
    with pytest.raises(moonhop.InvalidInputError, match=match) as info:
        moonhop.build(bad, tmp_path / "x.parquet")
    assert isinstance(info.value, ValueError)
    assert isinstance(info.value, moonhop.MoonhopError)
    assert not (tmp_path / "x.parquet").exists()


def test_bad_config_file(tmp_path: Path) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text("vinf_kms = [1.2]\nvinf = 3\n")
    with pytest.raises(moonhop.InvalidInputError, match="vinf"):
        moonhop.build(cfg, tmp_path / "x.parquet")
    cfg.write_text("vinf_kms = [1.2\n")
    with pytest.raises(moonhop.InvalidInputError, match="line"):
        moonhop.build(cfg, tmp_path / "x.parquet")


def test_config_of_wrong_type(tmp_path: Path) -> None:
    with pytest.raises(TypeError, match="config must be"):
        moonhop.build(42, tmp_path / "x.parquet")  # type: ignore[arg-type]


def test_bad_threads(tmp_path: Path) -> None:
    for threads in (0, -1, 10**6):
        with pytest.raises(moonhop.InvalidInputError, match="threads"):
            moonhop.build(TINY, tmp_path / "x.parquet", threads=threads)
    with pytest.raises(moonhop.InvalidInputError, match="threads"):
        moonhop.build(TINY, tmp_path / "x.parquet", threads=1.5)  # type: ignore[arg-type]
    with pytest.raises(moonhop.InvalidInputError, match="client"):
        moonhop.build(TINY, tmp_path / "x.parquet", shards=2)


def test_out_in_missing_directory(tmp_path: Path) -> None:
    out = tmp_path / "no-such-dir" / "x.parquet"
    with pytest.raises(moonhop.NotFoundError) as info:
        moonhop.build(TINY, out)
    assert isinstance(info.value, FileNotFoundError)


def test_out_under_a_regular_file(tmp_path: Path) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(moonhop.MoonhopError):
        moonhop.build(TINY, f / "x.parquet")


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs /proc (Linux)")
def test_unwritable_out(tmp_path: Path) -> None:
    # /proc refuses new files even for root.
    with pytest.raises(moonhop.MoonhopError, match="/proc"):
        moonhop.build(TINY, "/proc/moonhop-test.parquet")


def test_out_of_another_config(single: moonhop.BuildSummary, tmp_path: Path) -> None:
    out = tmp_path / "other.parquet"
    out.write_bytes(single.path.read_bytes())
    other = dict(TINY, vinf_kms=[1.2], departures=["o"])
    with pytest.raises(moonhop.InvalidInputError, match="different build config"):
        moonhop.build(other, out)
    s = moonhop.build(other, out, force=True, progress=False)
    assert s.vinf_levels_kms == (1.2,) and not s.up_to_date
    assert metadata(out)["config_hash"] == s.config_hash != single.config_hash


def test_out_not_a_database(tmp_path: Path) -> None:
    out = tmp_path / "junk.parquet"
    out.write_bytes(b"not parquet")
    with pytest.raises(moonhop.InvalidInputError, match="not a moonhop database"):
        moonhop.build(TINY, out)
    with pytest.raises(moonhop.InvalidInputError):
        moonhop.build(TINY, tmp_path)  # a directory


def test_compiled_functions_need_one_config(tmp_path: Path) -> None:
    from moonhop import _moonhop

    with pytest.raises(moonhop.InvalidInputError, match="config_path or config_json"):
        _moonhop.build(os.fspath(tmp_path / "x.parquet"))
    with pytest.raises(moonhop.InvalidInputError, match="not both"):
        _moonhop.build_plan(os.fspath(tmp_path / "x.parquet"), config_path="a.toml", config_json="{}")
    with pytest.raises(moonhop.InvalidInputError, match="shard"):
        _moonhop.build(os.fspath(tmp_path / "x.parquet"), config_json="{}", shard="3/2")
    with pytest.raises(moonhop.InvalidInputError, match="merge"):
        _moonhop.merge(os.fspath(tmp_path / "x.parquet"), [])
