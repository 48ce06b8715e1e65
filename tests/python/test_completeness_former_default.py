"""Completeness does not drop from one default database to the next: every transfer of a sample
of a former shipped database (2,400 converged rows drawn by `scripts/reference/sample_database.py`,
in `data/reference/`) is a transfer of the shipped one. The samples: commit e5953b8's file (the
last default of v-infinity 0.6-1.2 km/s and TOF <= 120 d, before the paper's scope became the
default) and commit a6efab8's (an earlier build of the same scope).

Same transfer: same family, v-infinity and departure, lat0 within 1e-6 deg and TOF within 1e-6 d,
found in the shipped database as
- a row at the same theta0 (within 1e-6 deg), or else
- its exact transfer at that theta0 (`Database.solutions`: a segment of the family's branch
  interpolated and re-corrected), or else, where the family's name changes between two members
  of a shipped branch that bracket that theta0 (the name boundary lies between them, so neither
  family has a segment there), that segment interpolated at theta0 and re-corrected, and its
  name checked too, or else
- at a fold of theta0 (the shipped branch turns back in theta0 at a member within 1e-6 deg of
  the row's theta0), that member within 1e-5 deg and 1e-5 d: at a fold's apex lat0 and TOF move
  as the square root of the theta0 offset, so two converged points 1e-6 deg of theta0 apart
  differ by up to ~1e-5 there, and a fixed-theta0 re-correction is singular."""

from __future__ import annotations

import csv
import os

import polars as pl
import pytest

import moonhop
from moonhop import _moonhop

_REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
SAMPLES = [os.path.join(_REPO, "data", "reference", f"former-default-{c}-sample.csv") for c in ("e5953b8", "a6efab8")]
LAT_TOL_DEG = 1e-6
TOF_TOL_DAYS = 1e-6
THETA_SAME_DEG = 1e-6
FOLD_TOL = 10.0  # in units of the tolerances above: 1e-5 deg, 1e-5 d


def _former(sample: str) -> list[dict]:
    with open(sample) as f:
        return [{k: (v if k in ("name", "departure") else float(v)) for k, v in r.items()} for r in csv.DictReader(f)]


def _err(r: dict, lat: list, tof: list) -> float:
    return min((max(abs(a - r["lat0_deg"]) / LAT_TOL_DEG, abs(b - r["tof_days"]) / TOF_TOL_DAYS)
                for a, b in zip(lat, tof)), default=float("inf"))


def _across_name_boundary(db: moonhop.Database, r: dict) -> float:
    """Error of the re-corrected interpolations of shipped segments whose two members bracket
    the row's theta0 and one of which has its name (inf when none converges to that name)."""
    t = db.transfers.filter((pl.col("vinf_kms") == r["vinf_kms"]) & (pl.col("departure") == r["departure"])
                            & (pl.col("status") == "converged")).sort("branch_id", "branch_seq")
    nxt = t.shift(-1)
    seg = t.with_columns(n_name=nxt["name"], n_id=nxt["branch_id"], n_seq=nxt["branch_seq"], n_th=nxt["theta0_deg"],
                         n_lat=nxt["lat0_deg"], n_tof=nxt["tof_days"])
    lo, hi = pl.min_horizontal("theta0_deg", "n_th"), pl.max_horizontal("theta0_deg", "n_th")
    seg = seg.filter((pl.col("n_id") == pl.col("branch_id")) & (pl.col("n_seq") == pl.col("branch_seq") + 1)
                     & ((pl.col("name") == r["name"]) | (pl.col("n_name") == r["name"])) & (hi - lo <= 5.0)
                     & (lo <= r["theta0_deg"]) & (r["theta0_deg"] <= hi))
    if seg.height == 0:
        return float("inf")
    u = (r["theta0_deg"] - seg["theta0_deg"]) / (seg["n_th"] - seg["theta0_deg"])
    lat = seg["lat0_deg"] + u * (seg["n_lat"] - seg["lat0_deg"])
    tof = seg["tof_days"] + u * (seg["n_tof"] - seg["tof_days"])
    n = seg.height
    out = pl.DataFrame(_moonhop.correct([r["vinf_kms"]] * n, [r["theta0_deg"]] * n, [r["departure"]] * n,
                                        lat.to_list(), tof.to_list(), **db._corrector_args()))
    out = out.filter((pl.col("status") == "converged") & (pl.col("name") == r["name"]))
    return _err(r, out["lat0_deg"].to_list(), out["tof_days"].to_list())


def _at_a_fold(db: moonhop.Database, r: dict) -> float:
    """Error of the shipped members within THETA_SAME_DEG of the row's theta0 at which their
    branch turns back in theta0 (both neighbours on the same side), inf when there is none."""
    t = db.transfers.filter((pl.col("name") == r["name"]) & (pl.col("vinf_kms") == r["vinf_kms"])
                            & (pl.col("departure") == r["departure"])).sort("branch_id", "branch_seq")
    t = t.with_columns(prev=pl.col("theta0_deg").shift(1).over("branch_id"),
                       next=pl.col("theta0_deg").shift(-1).over("branch_id"))
    apex = t.filter(((pl.col("theta0_deg") - r["theta0_deg"]).abs() < THETA_SAME_DEG)
                    & ((pl.col("prev") - pl.col("theta0_deg")) * (pl.col("next") - pl.col("theta0_deg")) > 0))
    return _err(r, apex["lat0_deg"].to_list(), apex["tof_days"].to_list())


@pytest.mark.slow
@pytest.mark.parametrize("sample", SAMPLES, ids=lambda p: os.path.basename(p).split("-")[2])
def test_the_shipped_database_holds_every_sampled_transfer_of_the_former_one(sample: str) -> None:
    db = moonhop.Database.default()
    former = [r for r in _former(sample) if r["vinf_kms"] in db.levels]
    assert len(former) >= 2000, f"{len(former)} sampled rows at the shipped levels"
    missing, how = [], {"row": 0, "solutions": 0, "name boundary": 0, "fold apex": 0}
    for r in former:
        rows = db.transfers.filter((pl.col("name") == r["name"]) & (pl.col("vinf_kms") == r["vinf_kms"])
                                   & (pl.col("departure") == r["departure"])
                                   & ((pl.col("theta0_deg") - r["theta0_deg"]).abs() < THETA_SAME_DEG))
        if _err(r, rows["lat0_deg"].to_list(), rows["tof_days"].to_list()) <= 1.0:
            how["row"] += 1
            continue
        sols = db.solutions(r["name"], r["vinf_kms"], r["theta0_deg"], departure=r["departure"])
        if _err(r, sols["lat0_deg"].to_list(), sols["tof_days"].to_list()) <= 1.0:
            how["solutions"] += 1
            continue
        if _across_name_boundary(db, r) <= 1.0:
            how["name boundary"] += 1
            continue
        if _at_a_fold(db, r) <= FOLD_TOL:
            how["fold apex"] += 1
            continue
        missing.append(r)
    print(how)
    assert not missing, f"{len(missing)} of {len(former)} former transfers missing, e.g. {missing[:5]}"
