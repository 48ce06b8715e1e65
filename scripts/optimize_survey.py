"""Costed chains as the search returns them: how many does ``Chain.optimize`` converge on?

From encounters at solar phases 0, 45, ..., 315 deg and v-infinity 0.9 and 1.2 km/s (free
direction), the 2 best chains of exactly 2 and of exactly 3 legs for the search objectives
``max_vinf`` and ``min_vinf`` on the shipped database are each optimised with
``objective="min_dv"`` and with ``objective="capture"`` (the default 100 x 10,000 km orbit).
One line per optimisation (start, chain, objective, status, iterations, total impulse, the
lost leg and its corrector status), then the shares by status.

    python scripts/optimize_survey.py [--objectives min_dv capture] [--json OUT]

Every converged result is checked independently by ``tests/python/test_optimize_survey.py``
on chains drawn from the same searches.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from typing import Any, Dict, List

import moonhop
from moonhop.chains import Encounter

THETAS_DEG = [0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0]
VINFS_KMS = [0.9, 1.2]
LEGS = [2, 3]
SEARCH_OBJECTIVES = ["max_vinf", "min_vinf"]
TOP = 2


def survey_chains(db: moonhop.Database) -> List[Dict[str, Any]]:
    """The chains of the survey: one dict per chain (start, search objective, rank, chain)."""
    out = []
    for vinf in VINFS_KMS:
        for th in THETAS_DEG:
            for n in LEGS:
                for sobj in SEARCH_OBJECTIVES:
                    found = db.chains(Encounter(theta_deg=th, vinf_kms=vinf), max_legs=n, min_legs=n,
                                      objective=sobj, top=TOP)
                    for rank, c in enumerate(found):
                        out.append(dict(theta_deg=th, vinf_kms=vinf, legs=n, search=sobj, rank=rank, chain=c))
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--objectives", nargs="+", default=["min_dv", "capture"])
    ap.add_argument("--json", help="write every line as JSON to this file")
    args = ap.parse_args()
    db = moonhop.Database.default()
    cases = survey_chains(db)
    print(f"{len(cases)} chains from {len(THETAS_DEG) * len(VINFS_KMS)} starts")
    print(f"{'theta':>5} {'vinf':>4} {'search':8} {'#':>1} {'objective':9} {'status':22} {'it':>3} "
          f"{'total m/s':>9} {'s':>6}  chain / lost leg")
    rows = []
    for case in cases:
        c = case["chain"]
        for obj in args.objectives:
            t0 = time.perf_counter()
            o = c.optimize(objective=obj)
            dt = time.perf_counter() - t0
            info = o.optimization or {}
            row = {k: v for k, v in case.items() if k != "chain"}
            row.update(objective=obj, names=list(c.names), status=info.get("status"),
                       iterations=info.get("iterations"), total_dv_kms=info.get("total_dv_kms"),
                       lost_leg=info.get("lost_leg"), lost_status=info.get("lost_status"), lost_reason=info.get("lost_reason"),
                       edge_leg=info.get("edge_leg"), seconds=dt)
            rows.append(row)
            lost = f"  (lost {row['lost_reason']})" if row["status"] == "leg_lost" else ""
            if row["edge_leg"] is not None and row["edge_leg"] >= 0:
                lost += f"  (stopped where leg {row['edge_leg']} could not follow)"
            print(f"{case['theta_deg']:5.0f} {case['vinf_kms']:4.1f} {case['search']:8} {case['rank']:1d} {obj:9} "
                  f"{str(row['status']):22} {row['iterations']:3d} {1000 * (row['total_dv_kms'] or float('nan')):9.1f} "
                  f"{dt:6.2f}  {' > '.join(c.names)}{lost}", flush=True)
    print()
    for obj in args.objectives:
        for n in LEGS:
            for sobj in SEARCH_OBJECTIVES:
                sel = [r for r in rows if r["objective"] == obj and r["legs"] == n and r["search"] == sobj]
                counts = collections.Counter(r["status"] for r in sel)
                conv = counts.get("converged", 0)
                detail = ", ".join(f"{k} {v}" for k, v in sorted(counts.items()) if k != "converged")
                print(f"{obj:8} {n} legs {sobj:8}: {conv} of {len(sel)} converged" + (f" ({detail})" if detail else ""))
        sel = [r for r in rows if r["objective"] == obj]
        conv = sum(r["status"] == "converged" for r in sel)
        lost = sum(r["status"] == "leg_lost" for r in sel)
        share = conv / len(sel) if sel else 0.0
        edge = sum(r["status"] == "converged" and (r["edge_leg"] or -1) >= 0 for r in sel)
        print(f"{obj:8} all: {conv} of {len(sel)} converged ({100 * share:.1f} %; {edge} of them stopped where a "
              f"leg could not follow a step promising < 0.1 m/s), {lost} leg_lost")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
