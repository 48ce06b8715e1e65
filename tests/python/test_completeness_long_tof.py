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
    # What the solve finds and the brute force does not must land on the Moon when flown by scipy.
    bad = [e for e in res["extras"] if e["scipy_miss_km"] > 1e-2]
    assert not bad, bad


@pytest.mark.slow
def test_val_scipy_the_shipped_database_holds_every_brute_force_transfer_up_to_its_max_tof() -> None:
    res = completeness.main(["--no-solve"])
    n = sum(c.get("table_clear", 0) for c in res["cases"])
    assert n >= 80, f"{n} reference transfers at the table's levels and TOF"
    assert not res["table_missed"], f"{len(res['table_missed'])} of {n} missing: {res['table_missed']}"
