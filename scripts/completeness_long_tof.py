"""Completeness of `moonhop.solve` and of a database's tables against the brute-force reference
at long TOF (`data/reference/bruteforce-tof195/`, made by `scripts/reference/brute_force_scan.py`).

For every reference case (v-infinity, theta0, departure; one CSV each) the transfers clear of the
Earth (perigee >= R_EARTH + 100 km, as the brute force flags them) are matched
- against `moonhop.solve(vinf, theta0, departure, max_tof_days=--max-tof)` (impacts kept, so
  that a transfer dropped by the solve filter is told from one never found), and
- against the database (default: the shipped one) at that theta0, up to its own max TOF: its
  exact transfers there (`Database.solutions`, every family), else the helpers of
  `tests/python/test_completeness_former_default.py` (a segment across a change of name, a
  fold's apex), with the name the moonhop corrector gives the reference transfer.
Same transfer: same departure, lat0 within --lat-tol deg and TOF within --tof-tol d.

Transfers found by the solve and not by the brute force (clear of the Earth, TOF within the
reference's range) are re-flown with scipy (`scripts/reference/model.py`, DOP853 rtol 1e-13):
their miss and perigee are printed.

    .venv/bin/python scripts/completeness_long_tof.py [--db PATH] [--max-tof 195] [--json OUT]
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import math
import os
import re
import sys
import time

import numpy as np
import polars as pl

import moonhop
from moonhop import _moonhop

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, "tests", "python"))
sys.path.insert(0, os.path.join(REPO, "scripts", "reference"))
import model as M  # noqa: E402
from test_completeness_former_default import _across_name_boundary, _at_a_fold  # noqa: E402

REF_DIR = os.path.join(REPO, "data", "reference", "bruteforce-tof195")
IMPACT_KM = M.R_EARTH + 100.0
_CASE = re.compile(r"vinf(?P<v>[0-9.]+)_theta(?P<t>[0-9.]+)_(?P<d>[io])(_lat(?P<lo>-?[0-9.]+)to(?P<hi>-?[0-9.]+))?\.csv$")


def load_cases(ref_dir: str = REF_DIR) -> dict:
    """{(vinf_kms, theta0_deg, departure, lat_min_deg, lat_max_deg): [reference rows]} from the
    case files (a name ending in `_lat{LO}to{HI}` is a scan of those latitudes only)."""
    out = {}
    for fn in sorted(glob.glob(os.path.join(ref_dir, "vinf*_theta*_*.csv"))):
        m = _CASE.search(os.path.basename(fn))
        lo, hi = (float(m["lo"]), float(m["hi"])) if m["lo"] is not None else (-90.0, 90.0)
        key = (float(m["v"]), float(m["t"]), m["d"], lo, hi)
        with open(fn) as f:
            out[key] = [{k: (v if k in ("departure", "arrival") else float(v)) for k, v in r.items()}
                        for r in csv.DictReader(f)]
    return out


def nearest(r: dict, lat, tof) -> tuple:
    """(dlat, dtof) of the listed transfer nearest r (in units of the tolerances)."""
    best = (math.inf, math.inf)
    for a, b in zip(lat, tof):
        d = (abs(a - r["lat0_deg"]), abs(b - r["tof_days"]))
        if max(d[0] / 1e-4, d[1] / 1e-3) < max(best[0] / 1e-4, best[1] / 1e-3):
            best = d
    return best


def _miss_vector(v: float, th: float, dep: str, lat: float, tof: float) -> np.ndarray:
    yf = M.propagate_final(v, th, dep, lat, tof, rtol=1e-13)[0]
    m = M.moon_state(th, tof * M.DAY)
    return np.array([yf[0] - m[0], yf[1] - m[1]])


def refly(v: float, th: float, dep: str, lat: float, tof: float) -> dict:
    """Miss and perigee of a transfer flown with scipy's DOP853 at rtol 1e-13, and the
    correction (lat0 deg, TOF d) that Newton's method in the reference model (central
    differences) needs to bring the miss below 1e-4 km: at long TOF a miss of 1e-2 km is
    1e-9 deg of lat0, below the two models' rounding, so the test of "a transfer" is that this
    correction is tiny (NaN when Newton does not get there in 8 steps)."""
    sol = M.propagate_dense(v, th, dep, lat, tof, rtol=1e-13)
    tt = np.linspace(0.0, tof * M.DAY, 20001)
    y = sol.sol(tt)
    m = M.moon_state(th, tof * M.DAY)
    yf = sol.y[:, -1]
    x = np.array([lat, tof])
    f = _miss_vector(v, th, dep, *x)
    dx = np.array([math.nan, math.nan])
    for _ in range(8):
        if np.hypot(*f) < 1e-4:
            dx = x - np.array([lat, tof])
            break
        h = (1e-8, 1e-7)
        J = np.column_stack([(_miss_vector(v, th, dep, *(x + e)) - _miss_vector(v, th, dep, *(x - e))) / (2 * hk)
                             for e, hk in ((np.array([h[0], 0.0]), h[0]), (np.array([0.0, h[1]]), h[1]))])
        x = x - np.linalg.solve(J, f)
        f = _miss_vector(v, th, dep, *x)
    return {"miss_km": float(math.hypot(yf[0] - m[0], yf[1] - m[1])),
            "perigee_km": float(np.hypot(y[0], y[1])[1:].min()),
            "newton_dlat_deg": float(dx[0]), "newton_dtof_days": float(dx[1])}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--db", default=None, help="database (default: the shipped one)")
    ap.add_argument("--ref-dir", default=REF_DIR)
    ap.add_argument("--max-tof", type=float, default=195.0, help="TOF bound of the comparison, d")
    ap.add_argument("--solve-max-tof", type=float, default=200.0, help="max_tof_days of the solve, d")
    ap.add_argument("--lat-tol", type=float, default=1e-4)
    ap.add_argument("--tof-tol", type=float, default=1e-3)
    ap.add_argument("--no-table", action="store_true")
    ap.add_argument("--no-solve", action="store_true")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--json", default=None, help="write the results here")
    ap.add_argument("--cases", default=None, help="only files whose name contains this")
    args = ap.parse_args(argv)
    cases = load_cases(args.ref_dir)
    if args.cases:
        cases = {k: v for k, v in cases.items() if any(c in "vinf{}_theta{}_{}".format(*k[:3]) for c in args.cases.split(","))}
    db = None if args.no_table else (moonhop.Database.open(args.db) if args.db else moonhop.Database.default())
    db_tof = None if db is None else float(db.transfers["tof_days"].max())

    def hit(r, lat, tof):
        return any(abs(a - r["lat0_deg"]) < args.lat_tol and abs(b - r["tof_days"]) < args.tof_tol
                   for a, b in zip(lat, tof))

    res = {"cases": [], "solve_missed": [], "table_missed": [], "extras": []}
    n_solve = n_solve_hit = n_table = n_table_hit = 0
    for (v, th, dep, lo, hi), rows in cases.items():
        refs = [r for r in rows if r["perigee_km"] >= IMPACT_KM and r["tof_days"] <= args.max_tof]
        case = {"vinf_kms": v, "theta0_deg": th, "departure": dep, "lat_range_deg": [lo, hi],
                "reference": len(rows), "clear": len(refs)}
        if not args.no_solve:
            t0 = time.perf_counter()
            s = moonhop.solve(v, th, dep, max_tof_days=args.solve_max_tof, keep_impacts=True, threads=args.threads)
            case["solve_s"] = time.perf_counter() - t0
            ok = s.filter(pl.col("status") == "converged")
            lat, tof = ok["lat0_deg"].to_list(), ok["tof_days"].to_list()
            case["solve_found"] = ok.filter(pl.col("tof_days") <= args.max_tof).height
            nh = 0
            for r in refs:
                if hit(r, lat, tof):
                    nh += 1
                    continue
                imp = s.filter(pl.col("status") != "converged")
                why = None
                if hit(r, imp["lat0_deg"].to_list(), imp["tof_days"].to_list()):
                    why = "found with status earth_impact (solve filter)"
                d = nearest(r, lat, tof)
                res["solve_missed"].append({"vinf_kms": v, "theta0_deg": th, "departure": dep,
                                            "lat0_deg": r["lat0_deg"], "tof_days": r["tof_days"],
                                            "perigee_km": r["perigee_km"], "arrival": r["arrival"],
                                            "nearest_dlat_deg": d[0], "nearest_dtof_days": d[1], "why": why})
            case["solve_hit"] = nh
            n_solve += len(refs)
            n_solve_hit += nh
            # extras: only well inside the scanned latitudes (a transfer at the range's edge may
            # have had its bracket cut off)
            inside = (pl.col("lat0_deg") > lo + 0.05) & (pl.col("lat0_deg") < hi - 0.05)
            for t in ok.filter((pl.col("tof_days") <= args.max_tof) & (pl.col("tof_days") >= 1.0) & inside).iter_rows(named=True):
                if hit(t, [r["lat0_deg"] for r in rows], [r["tof_days"] for r in rows]):
                    continue
                f = refly(v, th, dep, t["lat0_deg"], t["tof_days"])
                res["extras"].append({"vinf_kms": v, "theta0_deg": th, "departure": dep, "name": t["name"],
                                      "lat0_deg": t["lat0_deg"], "tof_days": t["tof_days"],
                                      "perigee_moonhop_km": t["perigee_km"], "scipy_miss_km": f["miss_km"],
                                      "scipy_perigee_km": f["perigee_km"], "scipy_dlat_deg": f["newton_dlat_deg"],
                                      "scipy_dtof_days": f["newton_dtof_days"]})
        if db is not None and v in db.levels:
            trefs = [r for r in refs if r["tof_days"] <= db_tof]
            sols = db.solutions("*", v, th, departure=dep, threads=args.threads)
            lat, tof = sols["lat0_deg"].to_list(), sols["tof_days"].to_list()
            nh = 0
            for r in trefs:
                how = None
                if hit(r, lat, tof):
                    how = "solutions"
                else:
                    c = pl.DataFrame(_moonhop.correct([v], [th], [dep], [r["lat0_deg"]], [r["tof_days"]],
                                                      **db._corrector_args()))
                    rr = dict(r, vinf_kms=v, theta0_deg=th, departure=dep, name=c["name"][0])
                    if _across_name_boundary(db, rr) <= args.lat_tol / 1e-6:
                        how = "name boundary"
                    elif _at_a_fold(db, rr) <= args.lat_tol / 1e-6:
                        how = "fold apex"
                if how:
                    nh += 1
                    continue
                d = nearest(r, lat, tof)
                fam = db.transfers.filter((pl.col("name") == rr["name"]) & (pl.col("vinf_kms") == v)
                                          & (pl.col("departure") == dep))
                res["table_missed"].append({"vinf_kms": v, "theta0_deg": th, "departure": dep,
                                            "lat0_deg": r["lat0_deg"], "tof_days": r["tof_days"],
                                            "name": rr["name"], "family_rows_at_level": fam.height,
                                            "nearest_dlat_deg": d[0], "nearest_dtof_days": d[1]})
            case["table_clear"] = len(trefs)
            case["table_hit"] = nh
            n_table += len(trefs)
            n_table_hit += nh
        res["cases"].append(case)
        print(case, flush=True)
    if not args.no_solve:
        res["solve_recall"] = n_solve_hit / max(n_solve, 1)
        print(f"solve: {n_solve_hit} of {n_solve} reference transfers found "
              f"({100 * res['solve_recall']:.2f} %), {len(res['extras'])} extras")
        for m in res["solve_missed"]:
            print("  solve missed:", m)
        for e in res["extras"]:
            print("  extra:", e)
    if db is not None:
        res["table_recall"] = n_table_hit / max(n_table, 1)
        print(f"table (TOF <= {db_tof:.1f} d): {n_table_hit} of {n_table} found "
              f"({100 * res['table_recall']:.2f} %)")
        for m in res["table_missed"]:
            print("  table missed:", m)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)
    return res


if __name__ == "__main__":
    main()
