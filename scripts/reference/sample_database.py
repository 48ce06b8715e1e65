"""A reproducible sample of the converged rows of a moonhop database, as CSV: the reference that
a later database must still hold (test `test_completeness_former_default.py`).

    git show a6efab8:data/moonhop-default.parquet > /tmp/former.parquet
    .venv/bin/python scripts/reference/sample_database.py /tmp/former.parquet \
        data/reference/former-default-a6efab8-sample.csv --rows 2400 --seed 20261216

Rows are drawn uniformly without replacement (numpy's default generator with the given seed)
from the `converged` rows, then sorted by v-infinity, departure, name and theta0; the columns
are the identity of a transfer (family name, v-infinity, departure subscript, theta0) and the
two numbers the corrector solves for (lat0, TOF), written with 17 significant digits.
"""

from __future__ import annotations

import argparse

import numpy as np
import polars as pl

COLUMNS = ["name", "vinf_kms", "departure", "theta0_deg", "lat0_deg", "tof_days"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("database")
    ap.add_argument("out")
    ap.add_argument("--rows", type=int, default=2400)
    ap.add_argument("--seed", type=int, default=20261216)
    a = ap.parse_args()
    df = pl.read_parquet(a.database).filter(pl.col("status") == "converged").select(COLUMNS)
    pick = np.random.default_rng(a.seed).choice(df.height, size=a.rows, replace=False)
    out = df[np.sort(pick)].sort(["vinf_kms", "departure", "name", "theta0_deg"])
    with open(a.out, "w") as f:
        f.write(",".join(COLUMNS) + "\n")
        for r in out.iter_rows():
            f.write(",".join([r[0], repr(r[1]), r[2]] + [f"{v:.17g}" for v in r[3:]]) + "\n")
    print(f"{a.out}: {out.height} rows of {df.height} converged")


if __name__ == "__main__":
    main()
