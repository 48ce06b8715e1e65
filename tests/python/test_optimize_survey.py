"""Costed chains as the search returns them (scripts/optimize_survey.py), checked by hand.

The survey's 3-leg ``max_vinf`` chains from 0.9 km/s at theta 0 and 90 deg used to stop
``leg_lost`` at the start point (their refined second leg arrived 100 deg of phase from where
the third leg's family exists) and ``trust_region_collapsed`` (the optimum on the edge of a
family that folds in v-infinity). Each is optimised for ``min_dv`` on the shipped database; the
optimum's legs are flown again by scipy (scripts/reference/model.py), its phases recomputed from
the TOFs and its impulses from the flyby formula of SPEC §5 written in the test.
"""

from __future__ import annotations

import os
import sys

import pytest

import moonhop
from moonhop import Database
from moonhop.chains import Encounter

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, _HERE)
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(_HERE)), "scripts", "reference"))
import model as ref  # noqa: E402
from test_optimize import ALT_KM, PHASE_RATE, R_MOON, local, signed_impulse  # noqa: E402


@pytest.fixture(scope="module")
def db() -> Database:
    return moonhop.Database.default()


@pytest.mark.parametrize("theta_deg,rank", [(0.0, 0), (90.0, 0), (45.0, 1)])
def test_survey_chain_optimises_and_checks_by_hand(db: Database, theta_deg: float, rank: int) -> None:
    found = db.chains(Encounter(theta_deg=theta_deg, vinf_kms=0.9), max_legs=3, min_legs=3, objective="max_vinf", top=2)
    chain = found[rank]
    opt = chain.optimize(objective="min_dv")
    info = opt.optimization
    assert info["status"] == "converged", (chain.names, info)
    assert info["lost_leg"] == -1
    rows = opt.legs.to_dicts()
    assert len(rows) == 3
    for r in rows:
        assert r["status"] == "converged"
        _, miss, _, _ = ref.propagate_final(r["vinf_kms"], r["theta0_deg"], r["departure"], r["lat0_deg"],
                                            r["tof_days"], rtol=1e-13)
        assert miss < 1e-3, (r["name"], miss)
    assert rows[0]["vinf_kms"] == pytest.approx(0.9, abs=1e-12)
    assert rows[0]["theta0_deg"] % 360 == pytest.approx(theta_deg, abs=1e-9)
    for k in range(1, len(rows)):
        assert abs((rows[k - 1]["theta0_deg"] + PHASE_RATE * rows[k - 1]["tof_days"] - rows[k]["theta0_deg"] + 180)
                   % 360 - 180) < 1e-9
    total = 0.0
    for f in opt.flybys.to_dicts():
        a = local(rows[f["leg"] - 1]["vinf_f_kms"], rows[f["leg"] - 1]["lat_f_deg"], rows[f["leg"] - 1]["arrival"])
        b = local(rows[f["leg"]]["vinf_kms"], rows[f["leg"]]["lat0_deg"], rows[f["leg"]]["departure"])
        s, margin = signed_impulse(a, b, R_MOON + ALT_KM)
        assert abs(abs(s) - f["powered_dv_kms"]) < 1e-9
        assert margin >= -1e-9 and f["feasible"]
        total += abs(s)
    assert info["total_dv_kms"] == pytest.approx(total, abs=1e-9)
    # No worse than the chain as the search gave it, each leg at its table level (the start
    # point's impulses recomputed here from the search's interpolated legs).
    legs = chain.legs.to_dicts()
    start = sum(abs(signed_impulse(local(legs[k - 1]["vinf_f_kms"], legs[k - 1]["lat_f_deg"], legs[k - 1]["arrival"]),
                                   local(legs[k]["vinf_kms"], legs[k]["lat0_deg"], legs[k]["departure"]),
                                   R_MOON + ALT_KM)[0]) for k in range(1, len(legs)))
    assert info["total_dv_kms"] <= start + 1e-6
