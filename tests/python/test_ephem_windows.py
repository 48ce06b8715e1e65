"""Launch windows (Database.windows): every window end's phase is a boundary of the family's
theta0 coverage, recomputed here from the table rows; dates just inside a window have the
family, dates just outside do not."""

from __future__ import annotations

import datetime as dt
from typing import List, Tuple

import numpy as np
import polars as pl
import pytest

import moonhop
from moonhop import InvalidInputError

import ephem_reference as ref

#: The segment rule of ARCHITECTURE.md ("Branches"): consecutive converged members of one
#: branch, same name and arrival, at most 5 deg and 5 days apart.
MAX_SEGMENT_DEG = 5.0
MAX_SEGMENT_TOF_DAYS = 5.0
#: A window end lies within 0.01 s of the coverage boundary: 1.4e-6 deg of phase; margin.
BOUNDARY_TOL_DEG = 1e-4
#: Offset of the "just inside / just outside" probes, s (~7e-5 deg of phase: gaps between
#: segments of the shipped table can be much narrower than a degree).
PROBE_S = 0.5
START, END = "2026-01-01T00:00:00Z", "2026-07-01T00:00:00Z"


@pytest.fixture(scope="module")
def db() -> moonhop.Database:
    return moonhop.Database.default()


def coverage(df: pl.DataFrame, name: str, vinf_kms: float) -> List[Tuple[float, float]]:
    """The family's theta0 intervals (start, end) in deg, end > start, unwrapped from the
    start angle in [0, 360): one per segment, not merged."""
    rows = (df.filter((pl.col("name") == name) & (pl.col("vinf_kms") == vinf_kms) & (pl.col("status") == "converged"))
            .sort(["branch_id", "branch_seq"]).to_dicts())
    out = []
    for a, b in zip(rows, rows[1:]):
        d = (b["theta0_deg"] - a["theta0_deg"] + 180.0) % 360.0 - 180.0
        if (a["branch_id"] == b["branch_id"] and b["branch_seq"] == a["branch_seq"] + 1 and a["arrival"] == b["arrival"]
                and abs(d) <= MAX_SEGMENT_DEG and abs(b["tof_days"] - a["tof_days"]) <= MAX_SEGMENT_TOF_DAYS and d != 0):
            lo = min(a["theta0_deg"], a["theta0_deg"] + d) % 360.0
            out.append((lo, lo + abs(d)))
    return out


def covered(intervals: List[Tuple[float, float]], theta: float) -> bool:
    return any((theta - lo) % 360.0 <= hi - lo for lo, hi in intervals)


def boundaries(intervals: List[Tuple[float, float]]) -> np.ndarray:
    """Ends of the union: interval ends not strictly inside another interval."""
    ends = [x % 360.0 for lo, hi in intervals for x in (lo, hi)]
    eps = 1e-9
    return np.array([e for e in ends if not any(covered([(lo + eps, hi - eps)], e) for lo, hi in intervals if hi - lo > 2 * eps)])


def unix_s(utc: str) -> float:
    return (dt.datetime.fromisoformat(utc.replace("Z", "")) - dt.datetime(1970, 1, 1)).total_seconds()


# Dii at 0.6 km/s covers every phase (one window, cut by the range); ACBio has a window per
# synodic month, Coo several, some minutes long.
@pytest.mark.parametrize("name,vinf", [("Dii", 0.6), ("ACBio", 0.9), ("Coo", 0.9)])
def test_window_ends_are_coverage_boundaries(db: moonhop.Database, name: str, vinf: float) -> None:
    if name not in db.family_names(name):
        pytest.skip(f"{name} is not in this table")
    cov = coverage(db.transfers, name, vinf)
    assert cov, f"{name} has no segments at {vinf}"
    w = db.windows(name, vinf, START, END)
    assert w.height > 0
    bounds = boundaries(cov)
    rows = w.to_dicts()
    for r in rows:
        assert r["name"] == name and r["end_tdb_s"] > r["start_tdb_s"]
        for side in ("start", "end"):
            t = unix_s(r[f"{side}_utc"])
            # The phase there (jplephem, independent of moonhop) is in the coverage.
            th = float(ref.phase_deg(np.array([t]))[0])
            assert covered(cov, th) or np.min(np.abs(ref.wrap180(bounds - th))) < BOUNDARY_TOL_DEG
            if not r[f"{side}_at_boundary"]:
                assert r[f"{side}_utc"].startswith(START[:10] if side == "start" else END[:10])
                continue
            assert np.min(np.abs(ref.wrap180(bounds - th))) < BOUNDARY_TOL_DEG, (side, r)
            out = t - PROBE_S if side == "start" else t + PROBE_S
            inside = t + PROBE_S if side == "start" else t - PROBE_S
            th_out, th_in = ref.phase_deg(np.array([out, inside]))
            assert covered(cov, float(th_in)), (side, r)
            if covered(cov, float(th_out)):
                # Only where the gap to the neighbouring window is narrower than the probe.
                other = "end" if side == "start" else "start"
                assert any(abs(unix_s(q[f"{other}_utc"]) - t) < PROBE_S for q in rows if q is not r), (side, r)
            # The branch values at a boundary are those of the table member there.
            assert np.isfinite(r[f"{side}_lat0_deg"]) and np.isfinite(r[f"{side}_tof_days"])
        # Inside a window the family exists; the midpoint's phase is covered.
        mid = 0.5 * (unix_s(r["start_utc"]) + unix_s(r["end_utc"]))
        assert covered(cov, float(ref.phase_deg(np.array([mid]))[0]))
    # Between two consecutive windows of one departure the family does not exist.
    for a, b in zip(rows, rows[1:]):
        if a["departure"] == b["departure"] and b["start_tdb_s"] > a["end_tdb_s"] + 2 * PROBE_S:
            gap = 0.5 * (unix_s(a["end_utc"]) + unix_s(b["start_utc"]))
            assert not covered(cov, float(ref.phase_deg(np.array([gap]))[0]))


def test_window_end_values_match_the_table_member(db: moonhop.Database) -> None:
    name, vinf = "ACBio", 0.9
    df = db.transfers.filter((pl.col("name") == name) & (pl.col("vinf_kms") == vinf) & (pl.col("status") == "converged"))
    w = db.windows(name, vinf, START, END).filter(pl.col("start_at_boundary"))
    assert w.height > 0
    for r in w.to_dicts():
        # The member nearest the boundary phase on that branch: the segment's end node.
        m = df.filter(pl.col("branch_id") == r["start_branch_id"]).with_columns(
            d=((pl.col("theta0_deg") - r["start_theta0_deg"] + 180.0) % 360.0 - 180.0).abs()).sort("d").row(0, named=True)
        assert m["d"] < 1e-3
        assert abs(m["lat0_deg"] - r["start_lat0_deg"]) < 1e-2 and abs(m["tof_days"] - r["start_tof_days"]) < 1e-2


def test_windows_bad_input(db: moonhop.Database) -> None:
    with pytest.raises(InvalidInputError, match="not a level"):
        db.windows("Dii", 0.75, START, END)
    with pytest.raises(InvalidInputError, match="no family"):
        db.windows("Zzz", 0.6, START, END)
    with pytest.raises(InvalidInputError, match="after"):
        db.windows("Dii", 0.6, END, START)
    with pytest.raises(InvalidInputError, match="outside the ephemeris"):
        db.windows("Dii", 0.6, "1890-01-01", END)
    with pytest.raises(InvalidInputError, match="invalid date"):
        db.windows("Dii", 0.6, "2026-02-31", END)
    with pytest.raises(InvalidInputError, match="finite"):
        db.windows("Dii", float("nan"), START, END)
