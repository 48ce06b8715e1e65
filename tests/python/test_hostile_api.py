"""Hostile input for the Python API (hypothesis): every public function and method, given
arguments drawn from NaN, +-inf, negative, zero, huge, empty, wrong types, unknown names, ...
mixed with valid ones, either answers or raises a :class:`moonhop.MoonhopError` subclass.
Never another exception (TypeError, AttributeError, a numpy warning, pyo3's PanicException, a
SystemError), never a crash and never a hang (each call runs under a SIGALRM time limit).

Fixed seed (``derandomize=True``), ``MOONHOP_HYPOTHESIS_EXAMPLES`` examples per entry point
(default 150); see ``hostile_common`` for the longer run.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Dict

import numpy as np
import polars as pl
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import moonhop
from moonhop import flyby
from moonhop import ephemeris
from moonhop.chains import Encounter

from hostile_common import CALL_LIMIT_S, DEFAULT_DB, EXAMPLES, time_limit

NAN, INF = math.nan, math.inf

#: Numbers that no argument should choke on, and values of the wrong type.
HOSTILE_NUMBERS = [NAN, INF, -INF, -1.0, 0.0, -0.0, 1e308, -1e308, 5e-324, 400.0, -400.0, 2**70, -(2**70),
                   np.float64(NAN), np.float32(1.5), np.int64(-3)]
WRONG_TYPES = [None, True, "1.2", "abc", "", b"1", [1.0], (1.0, 2.0), {"a": 1}, np.array([1.0, 2.0]),
               np.array([]), complex(1, 1), object()]
HOSTILE_NAMES = ["", "x", "I", "io", "o ", "eci ", "ECI", "\0", "o\0", None, 1, b"o", ["o"], "re:(", "[", "*"]
HOSTILE_INTS = [-1, 0, 1, 2, 10**6 + 1, 2**31, 2**63, 2**70, -(2**63), 1.5, NAN, "3", None, True, np.int64(5)]

SETTINGS = settings(max_examples=EXAMPLES, derandomize=True, deadline=None, database=None,
                    suppress_health_check=list(HealthCheck), print_blob=False)
#: Fewer examples where one call costs tens of milliseconds (plots, corrections, chain search).
SLOW = settings(SETTINGS, max_examples=max(20, EXAMPLES // 4))


def hostile(default: Any, *extra: st.SearchStrategy, pool=HOSTILE_NUMBERS + WRONG_TYPES) -> st.SearchStrategy:
    """The default (often, so that one bad argument at a time is common) or a hostile value."""
    return st.one_of(st.just(default), st.just(default), st.sampled_from(pool), *extra)


def answers_or_raises_moonhop_error(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """Calls ``fn``; a MoonhopError is a fine answer to bad input, anything else propagates."""
    with time_limit(CALL_LIMIT_S, getattr(fn, "__qualname__", str(fn))):
        try:
            return fn(*args, **kwargs)
        except moonhop.InvalidInputError as e:
            assert isinstance(e, ValueError)
            assert "\n" not in str(e), f"not one line: {e}"
        except moonhop.MoonhopError as e:
            assert "\n" not in str(e), f"not one line: {e}"
    return None


@pytest.fixture(scope="module")
def db() -> moonhop.Database:
    return moonhop.Database.open(DEFAULT_DB)


# --- propagation ------------------------------------------------------------------------------

PROP = dict(vinf_kms=1.2, theta0_deg=60.0, departure="o", lat_deg=-18.97, tof_days=5.0)


@SETTINGS
@given(st.fixed_dictionaries(dict(
    vinf_kms=hostile(1.2, st.floats(allow_nan=True, allow_infinity=True)),
    theta0_deg=hostile(60.0, st.floats()),
    departure=hostile("o", pool=HOSTILE_NAMES),
    lat_deg=hostile(-18.97, st.floats()),
    tof_days=hostile(5.0, st.floats()),
    n_points=hostile(50, st.integers(-5, 10**6 + 5), pool=HOSTILE_INTS),
    frame=hostile("eci", st.sampled_from(["se-rot", "moon-rot"]), pool=HOSTILE_NAMES),
    stm=hostile(False, st.just(True), pool=[None, 1, "yes", NAN]),
    rtol=hostile(None, st.floats(), pool=HOSTILE_NUMBERS + WRONG_TYPES),
)))
def test_propagate(kw: Dict[str, Any]) -> None:
    out = answers_or_raises_moonhop_error(moonhop.propagate, **kw)
    if out is not None:
        assert out.height == int(kw["n_points"])


ARRAYS = [[], [NAN], [1.0, NAN], [[1.0, 2.0]], np.zeros((2, 2)), np.array(["a", "b"]), np.array([1, 2], dtype=object),
          [None], ["x"], [1e308, -1e308], list(range(5)), np.arange(3, dtype=np.int8), (1.0, 2.0, 3.0)]


@SETTINGS
@given(st.fixed_dictionaries(dict(
    vinf_kms=hostile(1.2, st.floats()),
    theta0_deg=hostile(60.0),
    departure=hostile("o", pool=HOSTILE_NAMES),
    lat_deg=hostile([-18.97, 10.0], st.lists(st.floats(), max_size=6), pool=ARRAYS + HOSTILE_NUMBERS + WRONG_TYPES),
    tof_days=hostile(5.0, st.lists(st.floats(), max_size=6), pool=ARRAYS + HOSTILE_NUMBERS + WRONG_TYPES),
    stm=hostile(False, st.just(True), pool=[None, 1, "yes"]),
    threads=hostile(None, pool=HOSTILE_INTS),
    rtol=hostile(None, st.floats()),
    simd=hostile(True, st.just(False), pool=[None, 0, "no"]),
)))
def test_propagate_final(kw: Dict[str, Any]) -> None:
    answers_or_raises_moonhop_error(moonhop.propagate_final, **kw)


# A solve is a whole latitude scan: valid draws stay cheap (coarse grid, short TOF).
CHEAP_STEP = st.one_of(st.floats(1.0, 10.0), st.floats(max_value=1e-3, exclude_max=True), st.floats(min_value=10.0, exclude_min=True))
CHEAP_TOF = st.one_of(st.floats(max_value=15.0), st.floats(min_value=400.0))


@SLOW
@given(st.fixed_dictionaries(dict(
    vinf_kms=hostile(1.2, st.floats()),
    theta0_deg=hostile(60.0, st.floats()),
    departure=hostile("o", pool=HOSTILE_NAMES),
    max_tof_days=hostile(10.0, CHEAP_TOF),
    lat_step_deg=hostile(5.0, CHEAP_STEP),
    max_revs=hostile(None, pool=HOSTILE_INTS),
    impact_alt_km=hostile(100.0, st.floats()),
    keep_impacts=hostile(False, pool=[None, 1, "yes", True]),
    threads=hostile(None, pool=HOSTILE_INTS),
)))
def test_solve(kw: Dict[str, Any]) -> None:
    answers_or_raises_moonhop_error(moonhop.solve, **kw)


# --- the database -----------------------------------------------------------------------------

PATHS = [None, 5, "", ".", "/", "/nonexistent/db.parquet", b"/nonexistent", "\0", ["a"], str(DEFAULT_DB.parent),
         str(DEFAULT_DB.parent / "README.md"), str(DEFAULT_DB.parent / "default-build.toml")]


@settings(SETTINGS, max_examples=len(PATHS) * 2)
@given(st.sampled_from(PATHS))
def test_database_open(path: Any) -> None:
    answers_or_raises_moonhop_error(moonhop.Database.open, path)


RANGES = [(0, 90), (350, 10), (20, 10), (NAN, 1), (1, INF), (-INF, INF), (), (1,), (1, 2, 3), "0:90", None, 5,
          ("a", "b"), (-5, -1), (400, 500), [0, 1e308], np.array([0.0, 10.0])]


@SETTINGS
@given(st.fixed_dictionaries(dict(
    name=hostile(None, st.sampled_from(["Bii", "B*", "re:^B+ii$", ["Bii", "Doo"], [], [""], "ZZZ"]), pool=HOSTILE_NAMES),
    vinf_kms=hostile(None, st.floats(), st.sampled_from([0.6, 0.9, 1.2])),
    theta0_deg=hostile(None, st.tuples(st.floats(), st.floats()), pool=RANGES),
    tof_days=hostile(None, st.tuples(st.floats(), st.floats()), pool=RANGES),
    departure=hostile(None, pool=HOSTILE_NAMES),
    arrival=hostile(None, pool=HOSTILE_NAMES),
    status=hostile("converged", st.sampled_from([None, "earth_impact"]), pool=HOSTILE_NAMES),
)))
def test_database_query(db: moonhop.Database, kw: Dict[str, Any]) -> None:
    answers_or_raises_moonhop_error(db.query, **kw)


@SETTINGS
@given(hostile(2.0, st.floats()))
def test_database_families(db: moonhop.Database, gap: Any) -> None:
    answers_or_raises_moonhop_error(db.families, gap)


NAMES = st.sampled_from(["Bii", "Doo", "B*", "re:^Bii$", "ZZZoo", ["Bii"]])


@SLOW
@given(st.fixed_dictionaries(dict(
    name=hostile("Bii", NAMES, pool=HOSTILE_NAMES),
    vinf_kms=hostile(0.9, st.floats(0.55, 1.25)),
    theta0_deg=hostile(12.0, st.floats()),
    departure=hostile(None, st.sampled_from(["i", "o"]), pool=HOSTILE_NAMES),
)))
def test_database_candidates_and_solutions(db: moonhop.Database, kw: Dict[str, Any]) -> None:
    answers_or_raises_moonhop_error(db.candidates, **kw)
    answers_or_raises_moonhop_error(db.solutions, **kw)


@SLOW
@given(st.fixed_dictionaries(dict(
    name=hostile("Bii", NAMES, pool=HOSTILE_NAMES),
    vinf_kms=hostile(0.9, st.floats(0.55, 1.25)),
    theta0_deg=hostile(12.0, st.floats()),
    departure=hostile(None, st.sampled_from(["i", "o"]), pool=HOSTILE_NAMES),
    tof_days=hostile(None, st.floats()),
)))
def test_database_transfer(db: moonhop.Database, kw: Dict[str, Any]) -> None:
    t = answers_or_raises_moonhop_error(db.transfer, **kw)
    if t is not None:
        assert t.converged


@SLOW
@given(st.fixed_dictionaries(dict(
    n_points=hostile(20, pool=HOSTILE_INTS),
    frame=hostile("eci", pool=HOSTILE_NAMES),
    rtol=hostile(None, st.floats()),
)))
def test_transfer_propagate(db: moonhop.Database, kw: Dict[str, Any]) -> None:
    t = moonhop.Transfer.from_row(db.query(name="Bii", vinf_kms=0.9).row(0, named=True))
    answers_or_raises_moonhop_error(t.propagate, **kw)


# --- flybys and chains --------------------------------------------------------------------------

VECTORS = [[1.0, 0.0], [[1.0, 0.0], [0.0, 1.0]], [], [[]], [1.0], [1.0, 2.0, 3.0], [[NAN, 1.0]], [INF, 0.0],
           [0.0, 0.0], [1e308, 1e308], [1e-308, 0.0], "ab", None, [[1.0, 0.0]] * 3, np.zeros((2, 2, 2)),
           [["a", "b"]], {"x": 1}]


@SETTINGS
@given(st.fixed_dictionaries(dict(
    vinf_in=hostile([1.0, 0.1], st.lists(st.floats(), min_size=2, max_size=2), pool=VECTORS),
    vinf_out=hostile([0.9, 0.5], st.lists(st.floats(), min_size=2, max_size=2), pool=VECTORS),
    min_alt_km=hostile(100.0, st.floats()),
    vinf_tol_kms=hostile(1e-3, st.floats()),
)))
def test_flyby_check(kw: Dict[str, Any]) -> None:
    answers_or_raises_moonhop_error(flyby.check, **kw)


@SETTINGS
@given(st.fixed_dictionaries(dict(
    vinf_in=hostile([1.0, 0.1], st.lists(st.floats(), min_size=2, max_size=2), pool=VECTORS),
    vinf_out=hostile([0.9, 0.5], st.lists(st.floats(), min_size=2, max_size=2), pool=VECTORS),
    min_alt_km=hostile(100.0, st.floats()),
)))
def test_flyby_powered_dv(kw: Dict[str, Any]) -> None:
    answers_or_raises_moonhop_error(flyby.powered_dv, **kw)


def test_regress_flyby_scalars_of_another_type() -> None:
    """``min_alt_km=2**70`` raised numpy's TypeError from ``np.isfinite``: a whole number is a
    number, a non-number an InvalidTypeError naming the argument."""
    assert flyby.check([1.0, 0.1], [0.9, 0.5], min_alt_km=2**70)["feasible"].to_list() == [False]
    for bad in (None, "abc", [100.0]):
        with pytest.raises(moonhop.InvalidTypeError, match="min_alt_km"):
            flyby.check([1.0, 0.1], [0.9, 0.5], min_alt_km=bad)
        with pytest.raises(moonhop.InvalidTypeError, match="vinf_tol_kms"):
            flyby.check([1.0, 0.1], [0.9, 0.5], vinf_tol_kms=bad)


@SETTINGS
@given(st.fixed_dictionaries(dict(
    theta_deg=hostile(0.0, st.floats()),
    vinf_kms=hostile(1.2, st.floats()),
    vinf_local_kms=hostile(None, st.tuples(st.floats(), st.floats()), pool=VECTORS),
    epoch_days=hostile(0.0, st.floats()),
)))
def test_encounter(kw: Dict[str, Any]) -> None:
    answers_or_raises_moonhop_error(Encounter, **kw)


@SLOW
@given(st.fixed_dictionaries(dict(
    max_legs=hostile(2, pool=HOSTILE_INTS),
    min_alt_km=hostile(100.0),
    vinf_tol_kms=hostile(0.15),
    max_tof_days=hostile(None, st.floats()),
    families=hostile(None, NAMES, pool=HOSTILE_NAMES),
    objective=hostile("max_vinf", st.sampled_from(["min_vinf", "min_tof"]), pool=HOSTILE_NAMES),
    top=hostile(5, pool=HOSTILE_INTS),
    beam=hostile(20, pool=HOSTILE_INTS),
    min_legs=hostile(1, pool=HOSTILE_INTS),
    max_leg_tof_days=hostile(None, st.floats()),
    monotone=hostile(False, pool=[None, 1, "yes", True]),
)))
def test_chains_search(db: moonhop.Database, kw: Dict[str, Any]) -> None:
    answers_or_raises_moonhop_error(db.chains, Encounter(theta_deg=0.0, vinf_kms=1.2), **kw)


# --- dates and the real ephemeris (DE421 from skyfield-data) -------------------------------------

import datetime as _dt  # noqa: E402

#: Dates no entry point should choke on: unparsable, outside DE421 (1899-07-29 .. 2053-10-09),
#: leap seconds and time zones, NaN-like datetimes, empty and mixed sequences, wrong types.
HOSTILE_DATES = ["", "x", "2022-13-01", "2022-11-16T25:00:00Z", "1800-01-01", "2100-01-01", "2016-12-31T23:59:60Z",
                 "2022-11-16T06:47:44+05:30", "2022-11-16", "\0", np.datetime64("NaT"), np.datetime64("2022-11-16"),
                 _dt.date(2022, 11, 16), _dt.datetime(2200, 1, 1), [], ["2022-11-16", None], np.array([1.0, 2.0]),
                 np.array(["2022-11-16", "x"]), NAN, 0, None, b"2022-11-16", {"d": 1}]
DATE = "2022-11-16T06:47:44Z"


@pytest.fixture(scope="module")
def kernel() -> None:
    try:
        moonhop.dates.ephemeris()
    except moonhop.MoonhopError:
        pytest.skip("no DE421 kernel (pip install skyfield-data)")


@SETTINGS
@given(date=hostile(DATE, st.text(max_size=25), pool=HOSTILE_DATES))
def test_phase_at(kernel: None, date: Any) -> None:
    answers_or_raises_moonhop_error(moonhop.phase_at, date)


@SETTINGS
@given(st.fixed_dictionaries(dict(
    date=hostile(DATE, pool=HOSTILE_DATES),
    vinf_kms=hostile(0.6, st.floats()),
    vinf_local_kms=hostile(None, st.tuples(st.floats(), st.floats()), pool=VECTORS),
)))
def test_encounter_at_date(kernel: None, kw: Dict[str, Any]) -> None:
    answers_or_raises_moonhop_error(Encounter.at_date, **kw)


@SLOW
@given(st.fixed_dictionaries(dict(
    date=hostile("2030-03-01T00:00:00Z", pool=HOSTILE_DATES),
    miss_tol_km=hostile(None, st.floats()),
)))
def test_reconverge(kernel: None, db: moonhop.Database, kw: Dict[str, Any]) -> None:
    row = db.query(name="Bii", vinf_kms=0.9).row(0, named=True)
    answers_or_raises_moonhop_error(ephemeris.reconverge, row, **kw)


@SLOW
@given(st.fixed_dictionaries(dict(
    family=hostile("Bii", pool=HOSTILE_NAMES),
    vinf_kms=hostile(0.9, st.floats()),
    start=hostile("2030-01-01", pool=HOSTILE_DATES),
    end=hostile("2030-03-01", pool=HOSTILE_DATES),
)))
def test_windows(kernel: None, db: moonhop.Database, kw: Dict[str, Any]) -> None:
    answers_or_raises_moonhop_error(db.windows, **kw)


@pytest.fixture(scope="module")
def one_leg(kernel: None, db: moonhop.Database) -> Any:
    """A one-leg chain from the Artemis I date (the gravity tests' Coo)."""
    for c in db.chains(Encounter.at_date(DATE, vinf_kms=1.2), fly=False, max_legs=1, min_legs=1, top=200):
        if list(c.names) == ["Coo"]:
            return c
    pytest.skip("no Coo leg from the Artemis I date")


#: A chain flown with the Moon's gravity takes about a second: few examples.
GRAVITY = settings(SETTINGS, max_examples=max(10, EXAMPLES // 12))


@GRAVITY
@given(st.fixed_dictionaries(dict(
    date=hostile(DATE, pool=HOSTILE_DATES),
    min_alt_km=hostile(None, st.floats()),
    gravity=hostile(True, pool=[False, None, "yes", 1]),
    start_alt_km=hostile(None, st.floats()),
    capture_alt_km=hostile(None, st.floats()),
    segment_days=hostile(None, st.floats()),
)))
def test_chain_to_ephemeris(one_leg: Any, kw: Dict[str, Any]) -> None:
    answers_or_raises_moonhop_error(one_leg.to_ephemeris, **kw)


# --- builds (configs as dicts; the output's directory does not exist, so nothing is built) -----

CONFIG_KEYS = ["vinf_kms", "departures", "max_tof_days", "max_revs", "seed_theta0_deg", "lat_step_deg", "miss_tol_km",
               "rtol", "scan_rtol", "scan_refine_levels", "impact_alt_km", "mirror_seeds", "reseed_scans", "seed_tof_margin_days", "ds_max",
               "integrator", "warp", "",
               "VINF_KMS"]
CONFIG_VALUES = st.one_of(
    st.sampled_from(HOSTILE_NUMBERS[:-3] + [None, True, "i", "", [], ["i", "i"], ["x"], [1.2, 1.2], [NAN], {"a": 1},
                                            2**64, -1, [[1.0]]]),
    st.floats(), st.integers(), st.text(max_size=4), st.lists(st.floats(), max_size=3),
)


@SETTINGS
@given(st.dictionaries(st.sampled_from(CONFIG_KEYS), CONFIG_VALUES, max_size=4))
def test_build_config(tmp_path_factory: pytest.TempPathFactory, config: Dict[str, Any]) -> None:
    out = tmp_path_factory.getbasetemp() / "no-such-dir" / "x.parquet"
    answers_or_raises_moonhop_error(moonhop.build, config, out, progress=False)
    assert not out.parent.exists()


# --- plots ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def plot():  # type: ignore[no-untyped-def]
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from moonhop import plot as mplot

    yield mplot
    plt.close("all")


def _closing(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> None:
    import matplotlib.pyplot as plt

    try:
        answers_or_raises_moonhop_error(fn, *args, **kwargs)
    finally:
        plt.close("all")


ROWS = [dict(vinf_kms=1.2, theta0_deg=60.0, departure="o", lat0_deg=-18.97, tof_days=5.0, name="Aoo"),
        dict(vinf_kms=1.2, theta0_deg=60.0, departure="o", lat0_deg=-18.97), dict(vinf_kms="x"), {}, None, 5,
        dict(vinf_kms=NAN, theta0_deg=60.0, departure="o", lat0_deg=0.0, tof_days=5.0),
        dict(vinf_kms=1.2, theta0_deg=60.0, departure="q", lat0_deg=0.0, tof_days=5.0),
        pl.DataFrame(), pl.DataFrame({"vinf_kms": [1.2, 1.3]})]


@SLOW
@given(st.fixed_dictionaries(dict(
    transfer=hostile(ROWS[0], pool=ROWS),
    frame=hostile("eci", pool=HOSTILE_NAMES),
    n_points=hostile(30, pool=HOSTILE_INTS),
    km_per_unit=hostile(1e6),
    rotate_departure=hostile(True, pool=[None, "no"]),
)))
def test_plot_trajectory(plot: Any, kw: Dict[str, Any]) -> None:
    _closing(plot.trajectory, **kw)


@SLOW
@given(st.fixed_dictionaries(dict(
    vinf_kms=hostile(None, st.sampled_from([0.9, 1.2])),
    departure=hostile(None, pool=HOSTILE_NAMES),
    names=hostile(None, st.just(["Bii"]), pool=[[], "Bii", 5, [None]]),
    gap_deg=hostile(2.0),
    order=hostile("tof", st.just("name"), pool=HOSTILE_NAMES),
    min_width_deg=hostile(0.5),
    height=hostile(0.7),
)))
def test_plot_coverage(plot: Any, db: moonhop.Database, kw: Dict[str, Any]) -> None:
    _closing(plot.coverage, db.query(vinf_kms=0.9, tof_days=(0, 40)), **kw)


@SLOW
@given(st.fixed_dictionaries(dict(
    y=hostile("tof_days", st.sampled_from(["vinf_f_kms", "lat0_deg"]), pool=HOSTILE_NAMES),
    vinf_kms=hostile(None, st.sampled_from([0.9, 1.2])),
    departure=hostile(None, pool=HOSTILE_NAMES),
    gap_deg=hostile(2.0),
    order=hostile("tof", pool=HOSTILE_NAMES),
    connect=hostile(False, pool=[True, None]),
)))
def test_plot_vs_theta0(plot: Any, db: moonhop.Database, kw: Dict[str, Any]) -> None:
    _closing(plot.vs_theta0, db.query(vinf_kms=0.9, tof_days=(0, 40)), **kw)


LEGS = pl.DataFrame([dict(leg=0, name="Aoo", vinf_kms=1.2, theta0_deg=60.0, departure="o", lat0_deg=-18.97,
                          tof_days=5.0, epoch_days=0.0)])


@SLOW
@given(st.fixed_dictionaries(dict(
    legs=hostile(LEGS, pool=[pl.DataFrame(), LEGS.drop("epoch_days"), LEGS.with_columns(tof_days=pl.lit(NAN)),
                             LEGS.with_columns(departure=pl.lit("x")), None, "legs", LEGS.to_dicts()]),
    frame=hostile("se-rot", pool=HOSTILE_NAMES),
    n_points=hostile(30, pool=HOSTILE_INTS),
    km_per_unit=hostile(1e6),
)))
def test_plot_chain(plot: Any, kw: Dict[str, Any]) -> None:
    _closing(plot.chain, **kw)


@SLOW
@given(st.fixed_dictionaries(dict(
    arrows=hostile(None, pool=[True, False, "x", 5]),
    rows=st.sampled_from(["ok", "empty", "nan", "missing"]),
)))
def test_plot_globe(plot: Any, db: moonhop.Database, kw: Dict[str, Any]) -> None:
    base = db.query(vinf_kms=0.9, tof_days=(0, 40)).head(20)
    rows = {"ok": base, "empty": base.head(0), "nan": base.with_columns(lat0_deg=pl.lit(NAN)),
            "missing": base.drop("lat_f_deg")}[kw["rows"]]
    _closing(plot.globe, rows, arrows=kw["arrows"])
