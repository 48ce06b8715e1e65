"""The shipped database re-propagated with scipy's DOP853 on the independent inertial-form model
(`scripts/reference/model.py`): a random sample of its converged rows meets the Moon, and the
stored arrival v-infinity matches."""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import polars as pl

_REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
sys.path.insert(0, os.path.join(_REPO, "scripts", "reference"))
import model as ref  # noqa: E402

DB = os.path.join(_REPO, "data", "moonhop-default.parquet")
#: scipy's own error at rtol 1e-13 on <= 200-day transfers is below 1e-3 km (SPEC §7); the
#: database's tolerance is 1e-3 km: allow both.
MISS_TOL_KM = 2e-3
VINF_TOL_KMS = 1e-6
SAMPLE = 24


def test_val_scipy_database_sample_meets_the_moon() -> None:
    df = pl.read_parquet(DB).filter(pl.col("status") == "converged")
    rows = df.sample(SAMPLE, seed=20261214, shuffle=True).to_dicts()
    misses = []
    for r in rows:
        state, miss, _, _ = ref.propagate_final(r["vinf_kms"], r["theta0_deg"], r["departure"], r["lat0_deg"], r["tof_days"])
        misses.append(miss)
        m = ref.moon_state(r["theta0_deg"], r["tof_days"] * 86400.0)
        vinf_f = math.hypot(state[2] - m[2], state[3] - m[3])
        assert abs(vinf_f - r["vinf_f_kms"]) < VINF_TOL_KMS, r
    q = np.quantile(misses, [0.5, 0.99])
    assert max(misses) < MISS_TOL_KM, f"median {q[0]:.2e}, q99 {q[1]:.2e}, max {max(misses):.2e} km"
