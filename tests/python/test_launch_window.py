"""A launch window (moonhop_ephem::sweep): the best chain that flies from each date of a range.

Each row is the first chain of the dated search of the same date (``db.chains`` with the same
settings, its flights and its ranking by real cost); a run on Dask workers gives the same rows
as the local run; the CLI's rows are the Python rows; the plot draws one line per objective;
bad ranges name the argument.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
from typing import Any, Iterator

import polars as pl
import pytest

import moonhop
from moonhop import InvalidInputError
from moonhop.chains import Encounter

from test_chain_search import moonhop_bin  # noqa: F401  (the binary's fixture)

_REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
START, END = "2022-11-16T06:47:44Z", "2022-11-18T06:47:44Z"
SETTINGS = dict(step_days=2.0, objectives=["max_vinf"], max_legs=2, top=1, max_tried=4)


@pytest.fixture(scope="module")
def db() -> moonhop.Database:
    return moonhop.Database.default()


@pytest.fixture(scope="module")
def window(db: moonhop.Database) -> pl.DataFrame:
    return db.launch_window(START, END, 0.6, progress=False, **SETTINGS)


def test_rows_are_the_dated_searches(db: moonhop.Database, window: pl.DataFrame) -> None:
    assert window.columns == list(moonhop._moonhop.SWEEP_COLUMNS)
    assert window["date"].to_list() == ["2022-11-16T06:47:44.000Z", "2022-11-18T06:47:44.000Z"]
    assert window["tdb_s"][1] - window["tdb_s"][0] == pytest.approx(2 * 86400.0, abs=2e-3)
    # Whole UTC days (the step is of UTC), so each date's text is its epoch.
    for row in window.iter_rows(named=True):
        assert row["theta_deg"] == pytest.approx(moonhop.dates.phase_at(row["date"]), abs=1e-6)
        cs = db.chains(Encounter.at_date(row["date"], vinf_kms=0.6), objective="max_vinf", max_legs=2, top=1, max_tried=4)
        f = cs.flights
        assert (row["candidates"], row["tried"], row["fly"], row["screened"]) == (f["candidates"], f["tried"], f["fly"], f["screened"])
        if len(cs):
            assert row["names"] == " > ".join(cs[0].names) and row["model_rank"] == cs[0].model_rank
            assert row["real_cost"] == pytest.approx(cs[0].real_cost, abs=1e-6)
            end = cs[0].gravity.periapses.filter(pl.col("kind") == "end")
            assert row["final_vinf_kms"] == pytest.approx(float(end["vinf_in_kms"][0]), abs=1e-6)
            assert row["real_cost"] == pytest.approx(-row["final_vinf_kms"], abs=1e-12)
        else:
            assert row["names"] is None and row["real_cost"] is None


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            distributed.Client(cluster) as c:
        yield c


def test_dask_gives_the_local_rows(db: moonhop.Database, window: pl.DataFrame, client: Any) -> None:
    kernel = os.environ.get("MOONHOP_EPHEMERIS")
    far = db.launch_window(START, END, 0.6, client=client, chunk_dates=1, ephemeris=kernel, **SETTINGS)
    assert far.equals(window), (far, window)


def test_cli_rows(window: pl.DataFrame, moonhop_bin: str) -> None:  # noqa: F811
    p = subprocess.run([moonhop_bin, "sweep", os.path.join(_REPO, "data", "moonhop-default.parquet"), "--from", START, "--to", END,
                        "--step-days", "2", "--vinf-kms", "0.6", "--objectives", "max_vinf", "--max-legs", "2", "--top", "1",
                        "--max-tried", "4", "--json"], capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr
    rows = json.loads(p.stdout)
    assert [sorted(r) for r in rows] == [sorted(window.columns)] * window.height
    for r, w in zip(rows, window.iter_rows(named=True)):
        for k, v in w.items():
            if isinstance(v, float):
                assert r[k] == pytest.approx(v, abs=1e-9), k
            else:
                assert r[k] == v, k


def test_plot(window: pl.DataFrame) -> None:
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import moonhop.plot as mp

    ax = mp.launch_window(window)
    lines = [ln for ln in ax.get_lines() if ln.get_gid() == "moonhop-window"]
    assert len(lines) == 1 and len(lines[0].get_xdata()) == window.height
    flies = window["final_vinf_kms"].fill_null(math.nan).to_list()
    assert [y for y in lines[0].get_ydata()] == pytest.approx(flies, nan_ok=True)


def test_bad_ranges(db: moonhop.Database) -> None:
    with pytest.raises(InvalidInputError, match="step_days"):
        db.launch_window(START, END, 0.6, step_days=0.0)
    with pytest.raises(InvalidInputError, match="end"):
        db.launch_window(END, START, 0.6)
    with pytest.raises(InvalidInputError, match="objectives"):
        db.launch_window(START, END, 0.6, objectives=["fastest"])
    with pytest.raises(InvalidInputError, match="top"):
        db.launch_window(START, END, 0.6, top=0)
