"""Completeness at long TOF against the independent brute-force search with scipy
(`data/reference/bruteforce-tof195/`: every transfer with TOF <= 195 d of one (v-infinity, theta0,
departure) per file, made by `scripts/reference/brute_force_scan.py`). The matching, and the
helpers that find a transfer in a table at a theta0 between its rows, are those of
`scripts/completeness_long_tof.py` (which reuses `test_completeness_former_default.py`'s).

Same transfer: same departure, lat0 within 1e-4 deg, TOF within 1e-3 d (both sides converge to
1e-3 km: they agree to ~1e-8). Transfers with a perigee below R_EARTH + 100 km are not compared
(the solve and the tables classify them as Earth impacts)."""

from __future__ import annotations

import importlib.util
import os

import pytest

_REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
_spec = importlib.util.spec_from_file_location("completeness_long_tof",
                                               os.path.join(_REPO, "scripts", "completeness_long_tof.py"))
assert _spec is not None and _spec.loader is not None
completeness = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(completeness)


def test_val_scipy_solve_finds_every_brute_force_transfer_up_to_195_days() -> None:
    cases = completeness.load_cases()
    assert len(cases) >= 2
    res = completeness.main(["--no-table", "--max-tof", "195", "--solve-max-tof", "200"])
    n = sum(c["clear"] for c in res["cases"])
    assert n >= 100, f"{n} reference transfers clear of the Earth"
    assert not res["solve_missed"], f"{len(res['solve_missed'])} of {n} missed: {res['solve_missed']}"
    # What the solve finds and the brute force does not must be a transfer of the reference model:
    # flown by scipy it lands near the Moon, and Newton's method there brings it within 1e-4 km
    # for a change of lat0 and TOF below 1e-6 (at long TOF a miss of 1e-2 km is 1e-9 deg of lat0,
    # the two models' rounding).
    bad = [e for e in res["extras"]
           if not (e["scipy_miss_km"] < 1.0 and abs(e["scipy_dlat_deg"]) < 1e-6 and abs(e["scipy_dtof_days"]) < 1e-6)]
    assert not bad, bad


@pytest.mark.slow
def test_val_scipy_the_shipped_database_holds_every_brute_force_transfer_up_to_its_max_tof() -> None:
    """Every reference transfer up to the table's TOF bound (180 d) is in the tables, also those
    on branches inside the table's scope over a few degrees of theta0 only, between seed angles,
    which the seed scans meet beyond the bound (`seed_tof_margin_days`; data/reference/README.md,
    "Result": ADCio at 0.9 km/s, theta0 245 deg, TOF 179.912 d, on a branch inside the range over
    242.8-245.3 deg only, was the one of 652 missing without it)."""
    res = completeness.main(["--no-solve"])
    n = sum(c.get("table_clear", 0) for c in res["cases"])
    assert n >= 500, f"{n} reference transfers at the table's levels and TOF"
    missed = res["table_missed"]
    assert not missed, f"{len(missed)} of {n} missing: {missed}"
