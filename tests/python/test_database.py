"""moonhop.Database: opening, queries, coverage, and exact transfers at any theta0.

Exact transfers are checked against the independent scipy model (scripts/reference/model.py,
DOP853 at rtol 1e-13): propagating the returned departure for the returned TOF must land on
the Moon, and the returned arrival v-infinity must equal scipy's final velocity minus the
Moon's (SPEC §1-2 ephemeris written out in the test).
"""

from __future__ import annotations

import fnmatch
import math
import os
import sys
import tomllib

import numpy as np
import polars as pl
import pytest

import moonhop
from moonhop import Database, InvalidInputError, MoonhopError, NotFoundError, Transfer, _moonhop

from hostile_common import DEFAULT_DB, run

_HERE = os.path.dirname(os.path.abspath(__file__))
_REPO = os.path.dirname(os.path.dirname(_HERE))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(_HERE)), "scripts", "reference"))
import model as ref  # noqa: E402

#: Landing on the Moon in the scipy model: corrector target 1e-4 km plus the two integrators'
#: disagreement (~1e-3 km on long multi-revolution legs).
MISS_KM = 1e-2


@pytest.fixture(scope="module")
def db() -> Database:
    return Database.default()


def scipy_check(t: Transfer) -> None:
    """The transfer lands on the Moon in the scipy model, with the stated arrival v-infinity."""
    sf, miss, _, _ = ref.propagate_final(t.vinf_kms, t.theta0_deg, t.departure, t.lat0_deg, t.tof_days)
    assert miss < MISS_KM, f"{t.name}: scipy misses the Moon by {miss:.3e} km"
    m = ref.moon_state(t.theta0_deg, t.tof_days * 86400.0)
    vinf_f = sf[2:] - m[2:]
    assert abs(math.hypot(*vinf_f) - t.vinf_f_kms) < 1e-6
    # Arrival decomposition (SPEC §2) from scipy's state.
    ang = math.atan2(m[1], m[0])
    rhat = np.array([math.cos(ang), math.sin(ang)])
    vhat = np.array([-math.sin(ang), math.cos(ang)])
    assert t.arrival == ("o" if vinf_f @ rhat > 0 else "i")
    lat_f = math.degrees(math.atan2(vinf_f @ vhat, abs(vinf_f @ rhat)))
    assert abs(lat_f - t.lat_f_deg) < 1e-4
    np.testing.assert_allclose(t.vinf_in_eci_kms, vinf_f, atol=1e-6)


def test_default_database_opens_with_its_metadata(db: Database) -> None:
    assert db.schema_version == 2
    with open(os.path.join(_REPO, "data", "default-build.toml"), "rb") as f:
        config = tomllib.load(f)
    assert db.levels == config["vinf_kms"] == [0.3, 0.6, 0.9, 1.2, 1.5, 1.8, 2.1]
    assert db.transfers.height > 100_000
    assert db.transfers["tof_days"].max() <= config["max_tof_days"] == 180.0
    assert db.tolerances["rtol"] == pytest.approx(config["rtol"])
    assert db.constants["a_moon_km"] == 384400.0
    assert "vinf_kms" in db.config and len(db.config_hash) == 64
    assert "73" in repr(db) or "rows" in repr(db)


def test_query_filters_agree_with_direct_numpy_filtering(db: Database) -> None:
    df = db.transfers
    th = df["theta0_deg"].to_numpy()
    tof = df["tof_days"].to_numpy()
    want = ((df["name"].to_numpy() == "Bii") & (df["vinf_kms"].to_numpy() == 0.9) & (th >= 40) & (th <= 80)
            & (tof >= 50) & (tof <= 70) & (df["status"].to_numpy() == "converged"))
    got = db.query(name="Bii", vinf_kms=0.9, theta0_deg=(40, 80), tof_days=(50, 70))
    assert got.height == int(want.sum()) > 0
    # Wrapping range through 360 deg.
    wrap = db.query(vinf_kms=1.2, theta0_deg=(350, 10), departure="o", arrival="i")
    w = ((df["vinf_kms"].to_numpy() == 1.2) & ((th >= 350) | (th <= 10)) & (df["departure"].to_numpy() == "o")
         & (df["arrival"].to_numpy() == "i") & (df["status"].to_numpy() == "converged"))
    assert wrap.height == int(w.sum()) > 0
    # Globs and regexes on names.
    names = set(db.query(name="B*ii")["name"].unique())
    assert names and all(n.startswith("B") and n.endswith("ii") for n in names)
    assert set(db.query(name="re:^B+ii$")["name"].unique()) <= names
    assert db.query(status=None).height == df.height


def test_cli_and_python_queries_keep_the_same_statuses(db: Database) -> None:
    """``moonhop query`` and ``Database.query`` keep the converged rows by default and every
    row with ``--status all`` / ``status=None``; the rows are counted here independently, from
    the Parquet file read with polars and the pattern matched with fnmatch."""
    raw = pl.read_parquet(DEFAULT_DB, columns=["name", "status"])
    names = [n for n in raw["name"].unique().to_list() if fnmatch.fnmatchcase(n, "B*ii")]
    rows = raw.filter(pl.col("name").is_in(names))
    by_status = dict(rows.group_by("status").len().iter_rows())
    assert set(by_status) <= set(_moonhop.STATUSES)
    assert _moonhop.QUERY_STATUS == "converged" and _moonhop.QUERY_ALL_STATUSES == "all"
    assert by_status["converged"] < rows.height, "B*ii has only converged rows: the test needs another pattern"

    def cli_count(*flags: str) -> int:
        r = run(["query", str(DEFAULT_DB), "--family", "B*ii", *flags])
        assert r.returncode == 0, r.stderr
        return len(r.stdout.splitlines()) - 1  # the table's header, then one line a row

    assert cli_count() == db.query(name="B*ii").height == by_status["converged"]
    assert cli_count("--status", "all") == db.query(name="B*ii", status=None).height == rows.height
    assert db.query(name="B*ii", status="all").height == rows.height
    for st in _moonhop.STATUSES:
        assert cli_count("--status", st) == db.query(name="B*ii", status=st).height == by_status.get(st, 0), st
    # An unknown status: the same valid values from both, exit code 2 from the CLI.
    r = run(["query", str(DEFAULT_DB), "--status", "done"])
    assert r.returncode == 2 and len(r.stderr.splitlines()) == 1 and "--status" in r.stderr, r.stderr
    valid = ", ".join([*_moonhop.STATUSES, "all"])
    assert valid in r.stderr
    with pytest.raises(InvalidInputError, match=valid):
        db.query(status="done")


def test_families_counts_and_coverage(db: Database) -> None:
    fam = db.families()
    conv = db.transfers.filter(pl.col("status") == "converged")
    assert int(fam["rows"].sum()) == conv.height
    assert fam["theta0_coverage_deg"].max() == pytest.approx(360.0)
    assert (fam["theta0_coverage_deg"] >= 0).all() and (fam["theta0_coverage_deg"] <= 360.0 + 1e-9).all()
    # A hand-made table: angles 0..90 every 1 deg covers 90 deg; a lone row covers nothing.
    rows = pl.concat([db.transfers.head(1)] * 92)
    th = list(np.arange(0.0, 91.0)) + [200.0]
    small = Database(rows.with_columns(pl.Series("theta0_deg", th), pl.lit("Xoo").alias("name")), {"schema_version": "2"})
    assert small.families()["theta0_coverage_deg"][0] == pytest.approx(90.0)


def midpoint(db: Database, name: str, vinf: float, k: int = 7) -> float:
    """theta0 halfway between two consecutive members of a branch of `name` (not a node)."""
    rows = db.query(name=name, vinf_kms=vinf).sort(["branch_id", "branch_seq"])
    a, b = rows.row(k, named=True), rows.row(k + 1, named=True)
    assert a["branch_id"] == b["branch_id"] and b["branch_seq"] == a["branch_seq"] + 1
    return float((a["theta0_deg"] + 0.5 * ((b["theta0_deg"] - a["theta0_deg"] + 180) % 360 - 180)) % 360)


@pytest.mark.parametrize("name,vinf", [("Bii", 0.9), ("Doo", 1.2), ("AAii", 0.6), ("Dii", 1.2), ("ABio", 0.9)])
def test_transfer_between_table_nodes_is_an_exact_solution(db: Database, name: str, vinf: float) -> None:
    theta = midpoint(db, name, vinf)
    t = db.transfer(name, vinf, theta)
    assert t.converged and t.name == name and t.vinf_kms == vinf
    assert t.theta0_deg == pytest.approx(theta, abs=1e-12)
    assert abs(t.theta_f_deg - (theta + math.degrees(ref.W_MOON - ref.W_SUN) * t.tof_days * 86400.0) % 360.0) < 1e-9
    scipy_check(t)


def test_transfer_at_a_table_node_reproduces_the_row(db: Database) -> None:
    row = db.query(name="Bii", vinf_kms=0.9).row(10, named=True)
    t = db.transfer("Bii", 0.9, row["theta0_deg"], tof_days=row["tof_days"])
    assert abs(t.lat0_deg - row["lat0_deg"]) < 1e-6
    assert abs(t.tof_days - row["tof_days"]) < 1e-6


def test_transfer_off_the_table_levels_by_continuation_in_vinf(db: Database) -> None:
    t = db.transfer("Bii", 0.97, midpoint(db, "Bii", 0.9))
    assert t.converged and t.vinf_kms == pytest.approx(0.97, abs=1e-12)
    scipy_check(t)


def test_every_solution_at_a_fold_is_returned(db: Database) -> None:
    """Where a branch folds in theta0 (theta0 turns back along branch_seq), both solutions
    of the fold exist at one theta0 inside it; sorting rows by theta0 would miss one."""
    df = db.transfers.filter(pl.col("status") == "converged").sort(["branch_id", "branch_seq"])
    d = df.with_columns(dth=((pl.col("theta0_deg").diff().over("branch_id") + 180) % 360 - 180))
    d = d.with_columns(turn=(pl.col("dth") * pl.col("dth").shift(1).over("branch_id")) < 0)
    turns = d.filter(pl.col("turn") & (pl.col("name") == pl.col("name").shift(1).over("branch_id"))
                     & (pl.col("name") == pl.col("name").shift(2).over("branch_id")))
    assert turns.height > 0, "the default database has folds"
    r = turns.row(0, named=True)
    # Just inside the fold: the side the branch came from.
    prev = d.filter((pl.col("branch_id") == r["branch_id"]) & (pl.col("branch_seq") == r["branch_seq"] - 1)).row(0, named=True)
    theta = prev["theta0_deg"] + 0.25 * ((r["theta0_deg"] - prev["theta0_deg"] + 180) % 360 - 180)
    sols = db.solutions(r["name"], r["vinf_kms"], theta, departure=r["departure"])
    on_branch = sols.filter(pl.col("branch_id") == r["branch_id"])
    assert on_branch.height >= 2, f"{r['name']} at {theta}: {on_branch}"
    for row in on_branch.iter_rows(named=True):
        scipy_check(Transfer.from_row(row))


def test_transfer_vectors_and_propagation_follow_the_spec(db: Database, spec: type) -> None:
    theta = midpoint(db, "Doo", 1.2)
    t = db.transfer("Doo", 1.2, theta)
    v = t.vinf_out_local_kms
    assert np.hypot(*v) == pytest.approx(1.2)
    assert np.sign(v[0]) == 1.0  # outward: lon = +90 deg
    traj = t.propagate(n_points=50, frame="eci")
    s0 = traj.row(0)
    m0 = spec.moon_eci(theta, np.array(0.0))
    np.testing.assert_allclose(np.array(s0[3:5]) - m0[2:], t.vinf_out_eci_kms, atol=1e-9)
    end = traj.row(-1)
    mf = spec.moon_eci(theta, np.array(t.tof_days))
    assert math.hypot(end[1] - mf[0], end[2] - mf[1]) < 1e-2


def test_bad_input_raises_value_errors(db: Database) -> None:
    for call in (
        lambda: db.transfer("Bii", float("nan"), 10.0),
        lambda: db.transfer("Bii", -0.9, 10.0),
        lambda: db.transfer("Bii", 0.9, float("inf")),
        lambda: db.transfer("NoSuchFamily", 0.9, 10.0),
        lambda: db.transfer("", 0.9, 10.0),
        lambda: db.query(departure="x"),
        lambda: db.query(tof_days=(10, 5)),
        lambda: db.query(theta0_deg=(float("nan"), 5)),
        lambda: db.query(vinf_kms=-1.0),
        lambda: db.query(status="done"),
        lambda: db.query(name="re:("),
        lambda: db.candidates("Bii", 0.9, 10.0, departure="q"),
        lambda: db.query(vinf_kms="fast"),
        lambda: db.query(name=5),
        lambda: db.families(max_gap_deg=-1.0),
        lambda: db.transfer("Bii", "x", 10.0),
        lambda: db.transfer("Bii", 0.9, 150.0, tof_days="q"),
    ):
        with pytest.raises(InvalidInputError) as e:
            call()
        assert isinstance(e.value, ValueError) and isinstance(e.value, MoonhopError)


def test_a_family_without_solution_at_theta0_says_where_it_has_some(db: Database) -> None:
    fam = db.families().filter(pl.col("theta0_coverage_deg") < 60).row(0, named=True)
    rows = db.query(name=fam["name"], vinf_kms=fam["vinf_kms"], departure=fam["departure"])
    th = rows["theta0_deg"].to_numpy()
    gaps = [a for a in np.arange(0.0, 360.0, 5.0) if np.min(np.abs((th - a + 180) % 360 - 180)) > 10]
    with pytest.raises(InvalidInputError, match="covers"):
        db.transfer(fam["name"], fam["vinf_kms"], gaps[0], departure=fam["departure"])


def test_open_refuses_missing_corrupt_and_foreign_files(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(NotFoundError) as e:
        Database.open(tmp_path / "absent.parquet")
    assert isinstance(e.value, FileNotFoundError)
    junk = tmp_path / "junk.parquet"
    junk.write_bytes(b"not a parquet file at all" * 10)
    with pytest.raises(InvalidInputError):
        Database.open(junk)
    good = moonhop._data.default_database_path().read_bytes()
    cut = tmp_path / "cut.parquet"
    cut.write_bytes(good[: len(good) // 2])
    with pytest.raises(InvalidInputError):
        Database.open(cut)
    foreign = tmp_path / "foreign.parquet"
    pl.DataFrame({"a": [1, 2]}).write_parquet(foreign)
    with pytest.raises(InvalidInputError, match="schema_version"):
        Database.open(foreign)
    with pytest.raises(InvalidInputError, match="directory"):
        Database.open(tmp_path)


def test_correct_binding_rejects_bad_arrays_without_panicking() -> None:
    c = moonhop._moonhop.correct
    good = dict(vinf_kms=[0.9], theta0_deg=[10.0], departure=["i"], lat_deg=[-10.0], tof_days=[50.0])
    for change in ({"vinf_kms": [0.9, 1.2]}, {"departure": ["i", "o"]}, {"vinf_kms": [float("nan")]},
                   {"vinf_kms": [-0.9]}, {"lat_deg": [91.0]}, {"tof_days": [0.0]}, {"departure": ["x"]},
                   {"theta0_deg": [float("inf")]}, {"vinf_to_kms": [0.9, 1.0]}, {"vinf_to_kms": [-1.0]},
                   {"max_step_kms": 0.0}, {"miss_tol_km": float("nan")}, {"max_iterations": 0}, {"rtol": 2.0},
                   {"impact_alt_km": -1.0}, {"threads": 0}):
        with pytest.raises(InvalidInputError):
            c(**{**good, **change})
    with pytest.raises(TypeError):
        c(**{**good, "lat_deg": ["north"]})
    # A guess that cannot converge is a status, not an exception.
    out = c(**{**good, "max_iterations": 1, "lat_deg": [-80.0]})
    assert out["status"][0] != "converged" and math.isnan(out["vinf_f_kms"][0])
    assert c([], [], [], [], [])["status"] == []


def test_transfer_propagate_rejects_unknown_frames(db: Database) -> None:
    t = db.transfer("Bii", 0.9, midpoint(db, "Bii", 0.9))
    with pytest.raises(InvalidInputError):
        t.propagate(frame="ecliptic")
    with pytest.raises(InvalidInputError):
        t.propagate(n_points=1)
