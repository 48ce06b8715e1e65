"""The validation table of ephemeris legs: random legs of the shipped database at
random dates 2025-2035, re-converged in DE421 (massless Moon), summarised by family letter.

    .venv/bin/python scripts/ephemeris_validation.py [--n 240] [--seed 2025] [--out docs/ephemeris-legs.md] [--legs legs.parquet]

Each leg: a random converged row of ``data/moonhop-default.parquet`` (as many for each first
letter of the family name), departing at the first
date on or after a uniformly random day of 2025-01-01 .. 2035-01-01 whose solar phase is the
row's theta0 (``moonhop.dates.next_date_with_phase``), re-converged by
``moonhop.ephemeris.reconverge_many``. The letter is the first letter of the table's family
name (its first revolution). Changes are over the legs that re-converge in their own family.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import subprocess
import time

import numpy as np
import polars as pl

import moonhop
from moonhop import ephemeris as me

_REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def sample(db: moonhop.Database, n: int, seed: int, min_revs: int = 0) -> tuple[pl.DataFrame, list[str]]:
    df = db.transfers.filter((pl.col("status") == "converged") & (pl.col("revs") >= min_revs))
    df = df.with_columns(pl.col("name").str.slice(0, 1).alias("_letter"))
    rng = np.random.default_rng(seed)
    letters = sorted(df["_letter"].unique().to_list())
    # The same number of legs for every letter (A rows outnumber D rows 30 to 1).
    parts = []
    for k, letter in enumerate(letters):
        sub = df.filter(pl.col("_letter") == letter)
        m = n // len(letters) + (1 if k < n % len(letters) else 0)
        parts.append(sub[rng.choice(sub.height, min(m, sub.height), replace=False)])
    rows = pl.concat(parts).drop("_letter")
    n = rows.height
    dates = []
    for r, d in zip(rows.iter_rows(named=True), rng.uniform(0.0, 3652.0, n)):
        after = (dt.datetime(2025, 1, 1) + dt.timedelta(days=float(d))).isoformat() + "Z"
        dates.append(moonhop.dates.next_date_with_phase(r["theta0_deg"], after))
    return rows, dates


def summary(df: pl.DataFrame) -> pl.DataFrame:
    frac = lambda s: (pl.col("status") == s).mean() * 100.0  # noqa: E731
    same = pl.col("status") == "converged"
    q = lambda c, p: pl.col(c).abs().filter(same).quantile(p)  # noqa: E731
    return df.group_by("letter").agg(
        pl.len().alias("legs"),
        frac("converged").round(0).alias("converged %"),
        (((pl.col("status") == "converged") & (pl.col("flown_name") != pl.col("name"))).mean() * 100.0).round(0).alias("kept, flown name differs %"),
        frac("family_changed").round(0).alias("family changed %"),
        frac("impact").round(0).alias("impact %"),
        frac("failed").round(0).alias("failed %"),
        ((pl.col("method") == "homotopy").mean() * 100.0).round(0).alias("by homotopy %"),
        q("d_tof_days", 0.5).round(3).alias("dTOF median d"),
        q("d_tof_days", 0.9).round(3).alias("dTOF q90 d"),
        (q("d_vinf_f_kms", 0.5) * 1e3).round(1).alias("dvinf_f median m/s"),
        (q("d_vinf_f_kms", 0.9) * 1e3).round(1).alias("dvinf_f q90 m/s"),
        q("beta_deg", 0.5).round(2).alias("beta median deg"),
    ).sort("letter")


def markdown(df: pl.DataFrame) -> str:
    cols = df.columns
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in df.iter_rows():
        lines.append("| " + " | ".join("" if v is None else str(v) for v in r) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=240)
    ap.add_argument("--seed", type=int, default=2025)
    ap.add_argument("--min-revs", type=int, default=0, help="only legs with at least this many revolution breaks (the tables' revs column: letters - 1)")
    ap.add_argument("--out", default=os.path.join(_REPO, "docs", "ephemeris-legs.md"))
    ap.add_argument("--legs", help="also write every leg's row (the table leg's name as table_name) to this Parquet file")
    a = ap.parse_args()
    db = moonhop.Database.default()
    rows, dates = sample(db, a.n, a.seed, a.min_revs)
    t0 = time.perf_counter()
    out = me.reconverge_many(rows, dates)
    wall = time.perf_counter() - t0
    out = out.with_columns(pl.Series("letter", [n[0] for n in rows["name"].to_list()]))
    if a.legs:
        out.with_columns(pl.Series("table_name", rows["name"].to_list())).write_parquet(a.legs)
    table = pl.concat([summary(out), summary(out.with_columns(pl.lit("all").alias("letter")))])
    print(table)
    print(f"{a.n} legs re-converged in {wall:.1f} s wall")
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=_REPO, capture_output=True, text=True).stdout.strip()
    except OSError:
        commit = "?"
    with open(os.path.join(_REPO, "docs", "ephemeris-legs.template.md")) as f:
        text = f.read()
    text = text.replace("{TABLE}", markdown(table)).replace("{N}", str(a.n)).replace("{SEED}", str(a.seed)).replace("{COMMIT}", commit)
    with open(a.out, "w") as f:
        f.write(text)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
