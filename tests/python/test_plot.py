"""moonhop.plot: the drawn data against values computed here by hand (SPEC §1 ephemeris, interval
arithmetic on hand-made tables), continuity of a real two-leg chain, bad input, saved figures."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Dict, List, Tuple, cast

import numpy as np
import polars as pl
import pytest

mpl = pytest.importorskip("matplotlib", reason="moonhop.plot needs the 'plot' extra")
mpl.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import moonhop  # noqa: E402
import moonhop.plot as mplot  # noqa: E402

DATABASE = Path(__file__).resolve().parents[2] / "data" / "moonhop-default.parquet"

#: Position tolerance for points that sit on the Moon: database rows miss by < 1e-3 km; 1 km
#: leaves room for the rotation round-off at the 4e5 km scale.
POS_TOL_KM = 1.0

LEG_COLUMNS = ["leg", "name", "vinf_kms", "theta0_deg", "departure", "lat0_deg", "tof_days", "epoch_days"]


@pytest.fixture(autouse=True)
def _close_figures() -> Any:
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def db_slice() -> pl.DataFrame:
    """Converged outward departures at 1.2 km/s from the shipped database."""
    df = pl.read_parquet(DATABASE)
    return df.filter((pl.col("vinf_kms") == 1.2) & (pl.col("departure") == "o") & (pl.col("status") == "converged"))


@pytest.fixture(scope="module")
def row(db_slice: pl.DataFrame) -> Dict[str, Any]:
    """One database transfer that misses the Moon by < 1e-3 km."""
    sub = db_slice.filter((pl.col("name") == "AAoo") & (pl.col("miss_km") < 1e-3)).sort("theta0_deg")
    return sub.row(sub.height // 2, named=True)


def xy_of(line: Any) -> np.ndarray:
    """The drawn (x, y) points of a Line2D, shape (n, 2)."""
    return np.asarray(line.get_xydata(), dtype=np.float64)


def legend_texts(ax: Any) -> List[str]:
    legend = ax.get_legend()
    assert legend is not None
    return [t.get_text() for t in legend.get_texts()]


def traj_lines(ax: Any) -> List[Any]:
    return [ln for ln in ax.lines if ln.get_gid() == "moonhop-trajectory"]


def moon_xy(angle_rad: float, spec: Any) -> np.ndarray:
    return spec.a_moon * np.array([math.cos(angle_rad), math.sin(angle_rad)])


def test_import_moonhop_does_not_import_matplotlib() -> None:
    code = "import sys, moonhop, moonhop.plot; assert 'matplotlib' not in sys.modules, 'matplotlib imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_missing_matplotlib_says_how_to_install(monkeypatch: pytest.MonkeyPatch, db_slice: pl.DataFrame) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib.pyplot", None)
    with pytest.raises(ImportError, match=r"pip install 'moonhop\[plot\]'"):
        mplot.coverage(db_slice)


# ---------------------------------------------------------------------------------------------
# coverage


def hand_table() -> pl.DataFrame:
    rows: List[Tuple[str, int, float, str]] = []
    rows += [("Bii", 1, t, "converged") for t in (10.0, 11.0, 12.0, 20.0, 21.0)]   # gap of 8 deg
    rows += [("Aoo", 2, t, "converged") for t in (358.5, 359.5, 0.2, 1.0)]         # wraps at 360
    rows += [("Coo", 3, t, "converged") for t in (100.0, 101.5, 103.0)]            # two branches
    rows += [("Coo", 4, t, "converged") for t in (102.0, 103.5, 105.0, 106.5)]     # that overlap
    rows += [("Coo", 4, 200.0, "max_iterations")]                                  # filtered out
    rows += [("Dii", 5, 50.0, "converged")]                                        # one solution
    return pl.DataFrame(
        {"name": [r[0] for r in rows], "branch_id": [r[1] for r in rows],
         "theta0_deg": [r[2] for r in rows], "status": [r[3] for r in rows],
         "vinf_kms": [0.9] * len(rows)},
        schema_overrides={"branch_id": pl.UInt64},
    )


def bar_spans(coll: Any) -> List[Tuple[float, float]]:
    out = []
    for p in coll.get_paths():
        xs = p.vertices[:, 0]
        out.append((float(xs.min()), float(xs.max())))
    return sorted(out)


def test_coverage_bars_span_hand_computed_intervals() -> None:
    fig, ax = plt.subplots()
    out = mplot.coverage(hand_table(), gap_deg=2.0, order="name", min_width_deg=0.5, ax=ax)
    assert out is ax
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert labels == ["Aoo", "Bii", "Coo", "Dii"]
    assert len(ax.collections) == 4
    expected = [
        [(0.0, 1.0), (358.5, 360.0)],
        [(10.0, 12.0), (20.0, 21.0)],
        [(100.0, 106.5)],
        [(50.0, 50.5)],
    ]
    for coll, exp in zip(ax.collections, expected):
        np.testing.assert_allclose(bar_spans(coll), exp, atol=1e-12)
    # a larger gap threshold joins Bii's two runs
    fig, ax = plt.subplots()
    mplot.coverage(hand_table(), gap_deg=9.0, order="name", ax=ax)
    np.testing.assert_allclose(bar_spans(ax.collections[1]), [(10.0, 21.0)])


def test_coverage_full_circle_and_wrap_threshold() -> None:
    t = np.arange(0.0, 360.0, 1.0)
    extra = {"Bii": [1.0, 2.0, 355.0, 358.0],  # step across 360: 3 deg, joins
             "Cii": [1.0, 2.0, 350.0]}         # step across 360: 11 deg, does not
    names = ["Aii"] * t.size + [n for n, v in extra.items() for _ in v]
    df = pl.DataFrame({"name": names, "branch_id": [{"Aii": 1, "Bii": 2, "Cii": 3}[n] for n in names],
                       "theta0_deg": np.concatenate([t] + [np.array(v) for v in extra.values()])})
    ax = mplot.coverage(df, gap_deg=5.0, order="name", min_width_deg=0.5)
    np.testing.assert_allclose(bar_spans(ax.collections[0]), [(0.0, 360.0)])
    np.testing.assert_allclose(bar_spans(ax.collections[1]), [(0.0, 2.0), (355.0, 360.0)])
    np.testing.assert_allclose(bar_spans(ax.collections[2]), [(1.0, 2.0), (350.0, 350.5)])


def test_coverage_database_one_row_per_family(db_slice: pl.DataFrame) -> None:
    ax = mplot.coverage(db_slice, vinf_kms=1.2, departure="o")
    names = set(db_slice["name"].unique().to_list())
    assert len(ax.collections) == len(names)
    assert {t.get_text() for t in ax.get_yticklabels()} == names
    for coll, name in zip(ax.collections, [t.get_text() for t in ax.get_yticklabels()]):
        spans = bar_spans(coll)
        th = db_slice.filter(pl.col("name") == name)["theta0_deg"]
        assert spans[0][0] >= 0.0 and spans[-1][1] <= 360.0
        assert spans[0][0] <= th.min() + 1e-9  # type: ignore[operator]
        assert spans[-1][1] >= th.max() - 1e-9  # type: ignore[operator]


def test_coverage_several_levels_get_their_own_rows() -> None:
    df = pl.concat([hand_table(), hand_table().with_columns(pl.lit(1.2).alias("vinf_kms"))])
    ax = mplot.coverage(df, order="name")
    assert len(ax.collections) == 8
    assert "Aoo (1.2 km/s)" in [t.get_text() for t in ax.get_yticklabels()]
    ax = mplot.coverage(df, vinf_kms=1.2, order="name")
    assert len(ax.collections) == 4


# ---------------------------------------------------------------------------------------------
# columns against theta0


@pytest.mark.parametrize("y", ["tof_days", "vinf_f_kms"])
@pytest.mark.parametrize("connect", [False, True])
def test_vs_theta0_one_line_per_family_with_the_table_data(db_slice: pl.DataFrame, y: str, connect: bool) -> None:
    fig, ax = plt.subplots()
    fn = mplot.tof_vs_theta0 if y == "tof_days" else mplot.vinf_f_vs_theta0
    out = fn(db_slice, connect=connect, ax=ax)
    assert out is ax
    names = sorted(db_slice["name"].unique().to_list())
    assert len(ax.lines) == len(names)
    assert sorted(legend_texts(ax)) == names
    for line in ax.lines:
        sub = db_slice.filter(pl.col("name") == line.get_label())
        xy = xy_of(line)
        xy = xy[~np.isnan(xy).any(axis=1)]
        got = xy[np.lexsort((xy[:, 1], xy[:, 0]))]
        exp = np.column_stack([sub["theta0_deg"].to_numpy(), sub[y].to_numpy()])
        exp = exp[np.lexsort((exp[:, 1], exp[:, 0]))]
        np.testing.assert_array_equal(got, exp)
    assert ax.get_xlim() == (0.0, 360.0)


def test_vs_theta0_connect_breaks_at_gaps() -> None:
    df = pl.DataFrame({"name": ["Bii"] * 5, "branch_id": [7] * 5,
                       "theta0_deg": [10.0, 11.0, 12.0, 20.0, 21.0], "tof_days": [50.0, 51, 52, 53, 54]})
    ax = mplot.vs_theta0(df, connect=True, gap_deg=2.0)
    x = xy_of(ax.lines[0])[:, 0]
    assert np.isnan(x).sum() == 1 and np.isnan(x[3])


# ---------------------------------------------------------------------------------------------
# trajectories


def test_trajectory_eci_departure_on_x_and_arrival_at_the_moon(row: Dict[str, Any], spec: Any) -> None:
    fig, ax = plt.subplots()
    out = mplot.trajectory(row, frame="eci", km_per_unit=1.0, n_points=400, ax=ax)
    assert out is ax
    (line,) = traj_lines(ax)
    xy = xy_of(line)
    assert xy.shape == (400, 2)
    assert np.hypot(*(xy[0] - [spec.a_moon, 0.0])) < POS_TOL_KM
    # rotated by -theta0, the Moon at arrival is at angle wM * TOF
    end = moon_xy(spec.w_moon * row["tof_days"] * spec.day_s, spec)
    assert np.hypot(*(xy[-1] - end)) < POS_TOL_KM
    dep = xy_of([ln for ln in ax.lines if ln.get_gid() == "moonhop-departure"][0])[0]
    arr = xy_of([ln for ln in ax.lines if ln.get_gid() == "moonhop-arrival"][0])[0]
    np.testing.assert_array_equal(dep, xy[0])
    np.testing.assert_array_equal(arr, xy[-1])
    orbit = xy_of([ln for ln in ax.lines if ln.get_gid() == "moonhop-moon-orbit"][0])
    np.testing.assert_allclose(np.hypot(orbit[:, 0], orbit[:, 1]), spec.a_moon, rtol=1e-12)
    assert ax.get_aspect() == 1.0


def test_trajectory_eci_unrotated_and_scaled(row: Dict[str, Any], spec: Any) -> None:
    ax = mplot.trajectory(row, frame="eci", rotate_departure=False, n_points=50)
    xy = xy_of(traj_lines(ax)[0])
    start = moon_xy(math.radians(row["theta0_deg"]), spec) / 1e6
    assert np.hypot(*(xy[0] - start)) < POS_TOL_KM / 1e6
    assert "10^{6}" in ax.get_xlabel() and "km" in ax.get_xlabel()


def test_trajectory_se_rot_ends_at_the_moon(row: Dict[str, Any], spec: Any) -> None:
    ax = mplot.trajectory(row, frame="se-rot", km_per_unit=1.0, n_points=300)
    xy = xy_of(traj_lines(ax)[0])
    th0 = math.radians(row["theta0_deg"])
    assert np.hypot(*(xy[0] - moon_xy(th0, spec))) < POS_TOL_KM
    thf = th0 + (spec.w_moon - spec.w_sun) * row["tof_days"] * spec.day_s
    assert np.hypot(*(xy[-1] - moon_xy(thf, spec))) < POS_TOL_KM
    assert math.degrees(thf) % 360.0 == pytest.approx(row["theta_f_deg"], abs=1e-6)
    assert any(str(a.get_gid()).startswith("moonhop-sun") for a in ax.texts)


def test_trajectory_accepts_objects_and_overlays(row: Dict[str, Any]) -> None:
    obj = SimpleNamespace(**{k: row[k] for k in ("vinf_kms", "theta0_deg", "departure", "lat0_deg", "tof_days", "name")})
    ax = mplot.trajectory(row, frame="se-rot", n_points=100)
    mplot.trajectory(obj, frame="se-rot", n_points=100, ax=ax)
    mplot.trajectory(pl.DataFrame([row]), frame="se-rot", n_points=100, ax=ax)
    a, b, c = traj_lines(ax)
    np.testing.assert_array_equal(xy_of(a), xy_of(b))
    np.testing.assert_array_equal(xy_of(a), xy_of(c))
    assert len([ln for ln in ax.lines if ln.get_gid() == "moonhop-moon-orbit"]) == 1
    assert len(legend_texts(ax)) == 3


# ---------------------------------------------------------------------------------------------
# chains


def leg_row(k: int, r: Dict[str, Any], epoch_days: float) -> Dict[str, Any]:
    out = {c: r[c] for c in LEG_COLUMNS if c in r}
    out.update(leg=k, epoch_days=epoch_days)
    return out


@pytest.fixture(scope="module")
def two_legs() -> pl.DataFrame:
    """A real chain: leg 1 departs the Moon where and when leg 0 arrives (solved, not faked)."""
    first = moonhop.solve(1.2, 60.0, "o", 60.0).row(1, named=True)
    second = moonhop.solve(first["vinf_f_kms"], first["theta_f_deg"], "i", 70.0).row(0, named=True)
    return pl.DataFrame([leg_row(0, first, 0.0), leg_row(1, second, first["tof_days"])])


def gaps_km(ax: Any) -> List[float]:
    lines = traj_lines(ax)
    return [float(np.hypot(*(xy_of(a)[-1] - xy_of(b)[0]))) for a, b in zip(lines, lines[1:])]


@pytest.mark.parametrize("frame", ["se-rot", "eci", "moon-rot"])
def test_chain_legs_join_at_the_flyby(two_legs: pl.DataFrame, frame: str, spec: Any) -> None:
    fig, ax = plt.subplots()
    out = mplot.chain(two_legs, frame=frame, km_per_unit=1.0, n_points=300, ax=ax)
    assert out is ax
    assert len(traj_lines(ax)) == 2
    assert gaps_km(ax) == [pytest.approx(0.0, abs=POS_TOL_KM)]
    flyby = [ln for ln in ax.lines if ln.get_gid() == "moonhop-flyby"]
    assert len(flyby) == 1
    np.testing.assert_array_equal(xy_of(flyby[0])[0], xy_of(traj_lines(ax)[0])[-1])
    assert [t.get_text() for t in ax.texts if t.get_text().startswith("F")] == ["F1"]
    assert len(legend_texts(ax)) == 2
    c0, c1 = (ln.get_color() for ln in traj_lines(ax))
    assert c0 != c1
    if frame == "eci":
        # the flyby, in the first leg's frame rotated by -theta0: the Moon at wM * epoch
        tof0 = two_legs["tof_days"][0]
        fb = moon_xy(spec.w_moon * tof0 * spec.day_s, spec)
        assert np.hypot(*(xy_of(traj_lines(ax)[1])[0] - fb)) < POS_TOL_KM


def test_chain_eci_needs_the_epoch_rotation(two_legs: pl.DataFrame) -> None:
    """With the epochs zeroed, the legs no longer join in eci (but still do in se-rot)."""
    wrong = two_legs.with_columns(pl.lit(0.0).alias("epoch_days"))
    ax = mplot.chain(wrong, frame="eci", km_per_unit=1.0, n_points=100)
    assert gaps_km(ax)[0] > 1e4
    ax = mplot.chain(wrong, frame="se-rot", km_per_unit=1.0, n_points=100)
    assert gaps_km(ax)[0] < POS_TOL_KM


def test_chain_sorts_legs(two_legs: pl.DataFrame) -> None:
    ax = mplot.chain(two_legs.reverse(), frame="se-rot", km_per_unit=1.0, n_points=100)
    assert gaps_km(ax)[0] < POS_TOL_KM


# ---------------------------------------------------------------------------------------------
# globe


def test_globe_tips(db_slice: pl.DataFrame) -> None:
    sub = db_slice.head(5)
    ax = mplot.globe(sub)
    dep, arr = xy_of(ax.lines[0]), xy_of(ax.lines[1])
    for k, r in enumerate(sub.iter_rows(named=True)):
        s0 = 1.0 if r["departure"] == "o" else -1.0
        sf = 1.0 if r["arrival"] == "o" else -1.0
        la0, laf = math.radians(r["lat0_deg"]), math.radians(r["lat_f_deg"])
        assert dep[k] == pytest.approx([r["vinf_kms"] * math.cos(la0) * s0, r["vinf_kms"] * math.sin(la0)])
        assert arr[k] == pytest.approx([r["vinf_f_kms"] * math.cos(laf) * sf, r["vinf_f_kms"] * math.sin(laf)])


# ---------------------------------------------------------------------------------------------
# bad input


def test_unknown_frame(row: Dict[str, Any], two_legs: pl.DataFrame) -> None:
    with pytest.raises(ValueError, match="frame"):
        mplot.trajectory(row, frame="icrf")
    with pytest.raises(ValueError, match="frame"):
        mplot.chain(two_legs, frame="ECI")


@pytest.mark.parametrize("col", ["epoch_days", "lat0_deg", "leg"])
def test_chain_missing_column(two_legs: pl.DataFrame, col: str) -> None:
    with pytest.raises(ValueError, match=col):
        mplot.chain(two_legs.drop(col))


def test_missing_columns_are_named(db_slice: pl.DataFrame) -> None:
    with pytest.raises(ValueError, match="branch_id"):
        mplot.coverage(db_slice.drop("branch_id"))
    with pytest.raises(ValueError, match="vinf_f_kms"):
        mplot.vinf_f_vs_theta0(db_slice.drop("vinf_f_kms"))
    with pytest.raises(ValueError, match="not_a_column"):
        mplot.vs_theta0(db_slice, y="not_a_column")
    with pytest.raises(ValueError, match="lat_f_deg"):
        mplot.globe(db_slice.drop("lat_f_deg"))
    row = db_slice.row(0, named=True)
    del row["tof_days"]
    with pytest.raises(ValueError, match="tof_days"):
        mplot.trajectory(row)


def test_empty_or_foreign_input(db_slice: pl.DataFrame, two_legs: pl.DataFrame) -> None:
    empty = db_slice.clear()
    for fn in (mplot.coverage, mplot.tof_vs_theta0, mplot.vinf_f_vs_theta0, mplot.globe):
        with pytest.raises(ValueError, match="empty"):
            fn(empty)
    with pytest.raises(ValueError, match="empty"):
        mplot.chain(two_legs.clear())
    with pytest.raises(ValueError, match="no rows"):
        mplot.coverage(db_slice, vinf_kms=0.3)
    with pytest.raises(ValueError, match="departure"):
        mplot.coverage(db_slice, departure="x")
    with pytest.raises(ValueError, match="DataFrame"):
        mplot.coverage(db_slice.to_dict())  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="gap_deg"):
        mplot.coverage(db_slice, gap_deg=0.0)
    with pytest.raises(ValueError, match="one row"):
        mplot.trajectory(db_slice.head(2))
    with pytest.raises(moonhop.InvalidInputError):
        mplot.trajectory({**db_slice.row(0, named=True), "vinf_kms": -1.0})


# ---------------------------------------------------------------------------------------------
# saved figures


def test_every_figure_type_saves(tmp_path: Path, db_slice: pl.DataFrame, row: Dict[str, Any],
                                 two_legs: pl.DataFrame) -> None:
    axes = {
        "coverage": mplot.coverage(db_slice),
        "tof": mplot.tof_vs_theta0(db_slice, connect=True),
        "vinf_f": mplot.vinf_f_vs_theta0(db_slice),
        "trajectory_eci": mplot.trajectory(row, frame="eci"),
        "trajectory_se_rot": mplot.trajectory(row, frame="se-rot"),
        "chain_se_rot": mplot.chain(two_legs),
        "chain_eci": mplot.chain(two_legs, frame="eci"),
        "globe": mplot.globe(db_slice.filter(pl.col("name") == "Aoo")),
    }
    for name, ax in axes.items():
        path = tmp_path / f"{name}.png"
        cast(Any, ax.figure).savefig(path, dpi=80)
        assert path.stat().st_size > 5000, name


def test_flyby_dv_bars_are_the_optimised_impulses() -> None:
    """Bar heights are the chain's impulses in m/s (recomputed by hand from the two v-infinity
    vectors with the SPEC §5 periapsis equation), then the capture burn."""
    from moonhop import Database
    from moonhop.chains import Encounter

    db = Database.default()
    c = db.chains(Encounter(theta_deg=0.0, vinf_kms=0.6), max_legs=2, min_legs=2, objective="max_vinf", top=3)[0]
    opt = c.optimize(objective="capture")
    ax = mplot.flyby_dv(opt)
    heights = [p.get_height() for p in ax.patches]
    mu, rm = 4902.800066, 1737.4
    expected = []
    for f in opt.flybys.iter_rows(named=True):
        if not f["feasible"]:
            expected.append(1000.0 * f["powered_dv_kms"])
            continue
        p, q, d = f["vinf_in_kms"], f["vinf_out_kms"], math.radians(f["bend_deg"])
        lo, hi = math.log(rm + 100.0), math.log(1e15)
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            b = math.asin(1 / (1 + math.exp(mid) * p * p / mu)) + math.asin(1 / (1 + math.exp(mid) * q * q / mu))
            lo, hi = (mid, hi) if b > d else (lo, mid)
        rp = math.exp(0.5 * (lo + hi))
        expected.append(1000.0 * abs(math.sqrt(q * q + 2 * mu / rp) - math.sqrt(p * p + 2 * mu / rp)))
    expected.append(1000.0 * opt.optimization["capture_dv_kms"])
    assert heights == pytest.approx(expected, abs=1e-6)
    assert "total" in ax.get_title()
    plt.close(ax.figure)
