"""An independent check of the family statuses of docs/ephemeris-legs.md: for every leg of the
validation sample that re-converges with the table's arrival subscript but another flown name,
the number of perigee passages of the table leg (the model, ``Transfer.propagate``) and of the
DE421 leg (``moonhop.ephemeris.states``), each counted on 40,000 evenly spaced samples: a loop
count that does not depend on the Moon's distance, nor on moonhop's event detector or naming.

    .venv/bin/python scripts/ephemeris_family_check.py [--n 240] [--seed 2025] [--min-revs 0]

A leg the rule keeps (``converged`` with another flown name) should have as many perigees as the
table's; a ``family_changed`` leg another number, or a TOF moved by more than 5 d.
"""

from __future__ import annotations

import argparse
import importlib.util
import os

import numpy as np
import polars as pl

import moonhop
from moonhop import ephemeris as me

_HERE = os.path.dirname(os.path.abspath(__file__))
N_SAMPLES = 40_000


def _validation():
    spec = importlib.util.spec_from_file_location("ephemeris_validation", os.path.join(_HERE, "ephemeris_validation.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def perigees(r_km: np.ndarray) -> int:
    d = np.diff(r_km)
    return int(np.count_nonzero((d[:-1] < 0.0) & (d[1:] >= 0.0)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=240)
    ap.add_argument("--seed", type=int, default=2025)
    ap.add_argument("--min-revs", type=int, default=0)
    a = ap.parse_args()
    rows, dates = _validation().sample(moonhop.Database.default(), a.n, a.seed, a.min_revs)
    out = me.reconverge_many(rows, dates)
    rec = []
    for row, r in zip(rows.iter_rows(named=True), out.iter_rows(named=True)):
        if r["status"] not in ("converged", "family_changed") or r["flown_name"] == row["name"] or r["arrival"] != row["arrival"]:
            continue
        m = moonhop.Transfer.from_row(row).propagate(n_points=N_SAMPLES)
        s = me.states(r["date"], r["r0_km"], r["v0_kms"], np.linspace(0.0, r["tof_days"], N_SAMPLES))
        rec.append({
            "table": row["name"], "flown": r["flown_name"], "status": r["status"], "d_tof_days": round(r["d_tof_days"], 3),
            "d_letters": len(r["flown_name"]) - len(row["name"]),
            "d_perigees": perigees(np.hypot(s["x_km"], np.hypot(s["y_km"], s["z_km"])).to_numpy())
            - perigees(np.hypot(m["x_km"], m["y_km"]).to_numpy()),
        })
    df = pl.DataFrame(rec)
    with pl.Config(tbl_rows=-1, fmt_str_lengths=40):
        print(df.sort("status", "d_tof_days"))
        print(df.group_by("status", (pl.col("d_perigees") == 0).alias("same perigees"), (pl.col("d_tof_days").abs() > 5.0).alias("moved > 5 d")).len().sort("status"))


if __name__ == "__main__":
    main()
