"""Chain search and refinement (moonhop.chains, SPEC §5).

Every property is re-derived here from SPEC formulas written out in the test (phase rate,
globe vectors, maximum bend) or from the independent scipy model (scripts/reference/model.py),
not taken from the code under test.
"""

from __future__ import annotations

import itertools
import math
import os
import sys

import numpy as np
import polars as pl
import pytest

import moonhop
from moonhop import Database, InvalidInputError, Transfer
from moonhop.chains import Encounter, escapes

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(_HERE)), "scripts", "reference"))
import model as ref  # noqa: E402

MU_MOON = 4902.800066
R_MOON = 1737.4
PHASE_RATE = math.degrees(ref.W_MOON - ref.W_SUN) * 86400.0  # deg/day


@pytest.fixture(scope="module")
def db() -> Database:
    return Database.default()


def local(v: float, lat_deg: float, sub: str) -> np.ndarray:
    s = 1.0 if sub == "o" else -1.0
    lat = math.radians(lat_deg)
    return np.array([v * math.cos(lat) * s, v * math.sin(lat)])


def bend_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(a @ b) / (np.linalg.norm(a) * np.linalg.norm(b))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def max_bend_deg(v: float, alt_km: float) -> float:
    return math.degrees(2 * math.asin(1 / (1 + (R_MOON + alt_km) * v * v / MU_MOON)))


def check_links(chain: "moonhop.chains.Chain", start_v: np.ndarray | None, min_alt_km: float, tol: float) -> None:
    """Phases chain up, epochs add up, flybys are feasible by the SPEC formulas."""
    legs = chain.legs.to_dicts()
    v_in = start_v
    for k, leg in enumerate(legs):
        if k:
            prev = legs[k - 1]
            assert abs((prev["theta0_deg"] + PHASE_RATE * prev["tof_days"] - leg["theta0_deg"] + 180) % 360 - 180) < 1e-9
            assert leg["epoch_days"] == pytest.approx(prev["epoch_days"] + prev["tof_days"], abs=1e-9)
        v_out = local(leg["vinf_kms"], leg["lat0_deg"], leg["departure"])
        if v_in is not None:
            vi, vo = float(np.linalg.norm(v_in)), leg["vinf_kms"]
            assert abs(vi - vo) <= tol + 1e-12
            assert bend_deg(v_in, v_out) <= max_bend_deg(0.5 * (vi + vo), min_alt_km) + 1e-9
        v_in = local(leg["vinf_f_kms"], leg["lat_f_deg"], leg["arrival"])


def test_four_leg_search_from_a_leg_links_every_flyby(db: Database) -> None:
    start = db.query(name="Bii", vinf_kms=0.9).row(0, named=True)
    chains = db.chains(start, max_legs=4, min_alt_km=200.0, vinf_tol_kms=0.15, objective="max_vinf", top=5)
    assert len(chains) == 5
    first = start["theta0_deg"] + PHASE_RATE * start["tof_days"]
    for c in chains:
        leg0 = c.legs.row(0, named=True)
        assert abs((first - leg0["theta0_deg"] + 180) % 360 - 180) < 1e-9
        check_links(c, local(start["vinf_f_kms"], start["lat_f_deg"], start["arrival"]), 200.0, 0.15)
    finals = [c.final_vinf_kms for c in chains]
    assert finals == sorted(finals, reverse=True)
    # Stacked tables.
    assert chains.legs["chain"].n_unique() == 5
    assert chains.summary().height == 5


def test_interpolated_legs_are_close_to_exact_solutions(db: Database) -> None:
    """The search matches continuous theta0 by interpolating along branches: each leg is a
    good guess (re-corrected at the same theta0 and speed it moves little)."""
    chains = db.chains(Encounter(theta_deg=37.0, vinf_kms=0.9), max_legs=2, objective="min_tof", top=8)
    rows = chains.legs.to_dicts()
    out = moonhop._moonhop.correct([r["vinf_kms"] for r in rows], [r["theta0_deg"] for r in rows],
                                   [r["departure"] for r in rows], [r["lat0_deg"] for r in rows],
                                   [r["tof_days"] for r in rows], rtol=1e-13)
    for k, r in enumerate(rows):
        assert out["status"][k] == "converged"
        assert abs(out["lat0_deg"][k] - r["lat0_deg"]) < 0.05
        assert abs(out["tof_days"][k] - r["tof_days"]) < 0.05


def test_beam_search_equals_exhaustive_enumeration_on_a_small_problem(db: Database) -> None:
    """Two legs from a free-direction encounter: enumerate every pair by hand with
    Database.candidates (the flyby test written out here) and compare the best chains."""
    enc_theta, v0, tol, alt = 123.0, 0.9, 0.15, 100.0
    fams = ["A*ii", "B*ii", "B*io", "A*io"]
    got = db.chains(Encounter(theta_deg=enc_theta, vinf_kms=v0), max_legs=2, min_legs=2, vinf_tol_kms=tol,
                    min_alt_km=alt, families=fams, objective="max_vinf", top=100_000, beam=100_000)
    best = []
    first = db.candidates(fams, v0, enc_theta)
    for a in first.iter_rows(named=True):
        th = (enc_theta + PHASE_RATE * a["tof_days"]) % 360
        vin = local(a["vinf_f_kms"], a["lat_f_deg"], a["arrival"])
        for level in db.levels:
            if abs(level - a["vinf_f_kms"]) > tol:
                continue
            for b in db.candidates(fams, level, th).iter_rows(named=True):
                vout = local(level, b["lat0_deg"], b["departure"])
                # The bend between those at the lowest and the highest periapsis (the search's
                # default band, 100 ... 30,000 km up).
                mean = 0.5 * (a["vinf_f_kms"] + level)
                if max_bend_deg(mean, 30_000.0) <= bend_deg(vin, vout) <= max_bend_deg(mean, alt):
                    best.append((b["vinf_f_kms"], a["name"], b["name"]))
    best.sort(reverse=True)
    assert len(best) >= 10
    # Every feasible pair, no other, in the same order.
    assert [round(c.final_vinf_kms, 9) for c in got] == [round(x[0], 9) for x in best]
    assert [tuple(c.names) for c in got[:20]] == [(x[1], x[2]) for x in best[:20]]


def test_refine_makes_flybys_exact_and_legs_land_on_the_moon(db: Database) -> None:
    chains = db.chains(Encounter(theta_deg=0.0, vinf_kms=1.2), max_legs=3, objective="min_vinf", monotone=True, top=30)
    ok = chains.refine(only_ok=True)
    assert len(ok) >= 1
    c = ok[0]
    assert c.refined and (c.legs["status"] == "converged").all()
    assert c.legs["vinf_kms"][0] == pytest.approx(1.2, abs=1e-12)
    # Speeds match exactly at every flyby; phases chain up; bends feasible (SPEC formulas).
    fb = c.flybys
    assert fb["mismatch_kms"].abs().max() < 1e-9  # type: ignore[operator]
    check_links(c, None, c.min_alt_km, 1e-9)
    # Each refined leg lands on the Moon in the independent scipy model.
    for leg in c.legs.iter_rows(named=True):
        _, miss, _, _ = ref.propagate_final(leg["vinf_kms"], leg["theta0_deg"], leg["departure"], leg["lat0_deg"],
                                            leg["tof_days"])
        assert miss < 1e-2, f"{leg['name']}: scipy misses by {miss:.2e} km"
    # Lowering v-infinity leg by leg, as asked.
    v = [c.legs["vinf_kms"][0]] + list(c.legs["vinf_f_kms"])
    assert all(b < a for a, b in itertools.pairwise(v))


def test_refine_reports_a_leg_that_stops_existing(db: Database) -> None:
    """A leg refined at a speed where its family does not exist is reported, not hidden."""
    chains = db.chains(Encounter(theta_deg=0.0, vinf_kms=1.2), max_legs=3, objective="min_vinf", monotone=True, top=30)
    refined = chains.refine()
    statuses = set(itertools.chain.from_iterable(c.legs["status"].to_list() for c in refined))
    assert statuses <= {"converged", "singular", "max_iterations", "integration_failed", "out_of_range", "earth_impact"}
    for c in refined:
        bad = [k for k, s in enumerate(c.legs["status"]) if s != "converged"]
        if bad:
            assert all(s != "converged" for s in c.legs["status"][bad[0]:])
            assert not c.ok


def test_escape_departures_leave_the_earth_moon_system(db: Database) -> None:
    enc = Encounter(theta_deg=204.0, vinf_local_kms=(-1.2, -0.6))
    out = escapes(enc, lat_step_deg=3.0, within_days=200.0)
    assert out.height > 0
    e = out.row(0, named=True)
    assert e["bend_deg"] <= max_bend_deg(enc.vinf_kms or 0.0, 100.0) + 1e-9
    sol = ref.propagate_dense(enc.vinf_kms, enc.theta_deg, e["departure"], e["lat_deg"], 200.0)
    t = np.linspace(0, 200 * 86400.0, 2001)
    r = np.hypot(*sol.sol(t)[:2])
    assert r.max() > 3e6


def test_bad_arguments_raise_value_errors(db: Database) -> None:
    enc = Encounter(theta_deg=0.0, vinf_kms=0.9)
    for kw in ({"objective": "fastest"}, {"max_legs": 0}, {"top": 0}, {"vinf_tol_kms": -1.0},
               {"min_alt_km": float("nan")}, {"max_tof_days": -5.0}, {"families": "re:("}, {"min_legs": 5},
               {"beam": True}):
        with pytest.raises(InvalidInputError):
            db.chains(enc, **kw)
    for bad in ("Bii", 42, db.transfers.head(2)):
        with pytest.raises(InvalidInputError):
            db.chains(bad)
    for bad_enc in (dict(theta_deg=float("nan"), vinf_kms=0.9), dict(theta_deg="north", vinf_kms=0.9),
                    dict(theta_deg=0.0, vinf_local_kms=("a", "b")), dict(theta_deg=0.0, vinf_local_kms=(1.0,)),
                    dict(theta_deg=0.0)):
        with pytest.raises(InvalidInputError):
            Encounter(**bad_enc)
    for kw in ({"max_tof_days": "long"}, {"vinf_tol_kms": "small"}):
        with pytest.raises(InvalidInputError):
            db.chains(enc, **kw)
    for kw in ({"lat_step_deg": 0.0}, {"min_alt_km": -5.0}, {"within_days": -1.0}, {"distance_km": "far"}):
        with pytest.raises(InvalidInputError):
            escapes(enc, **kw)
    with pytest.raises(InvalidInputError):
        Encounter(theta_deg=0.0, vinf_kms=-0.9)
    with pytest.raises(InvalidInputError):
        Encounter(theta_deg=0.0, vinf_local_kms=(0.0, 0.0))
    with pytest.raises(InvalidInputError):
        Encounter(theta_deg=0.0, vinf_kms=0.5, vinf_local_kms=(0.9, 0.0))
    # A leg without an arrival cannot start a chain.
    with pytest.raises(InvalidInputError):
        db.chains(Transfer(name="Bii", vinf_kms=0.9, theta0_deg=0.0, departure="i", lat0_deg=0.0, tof_days=50.0,
                           vinf_f_kms=float("nan"), arrival="i", lat_f_deg=0.0, theta_f_deg=0.0))


def test_no_chain_is_an_empty_result_not_an_error(db: Database) -> None:
    # No table level within 1e-3 km/s of 0.45 km/s (the levels are 0.3 km/s apart).
    out = db.chains(Encounter(theta_deg=10.0, vinf_kms=0.45), vinf_tol_kms=1e-3)
    assert len(out) == 0 and out.summary().height == 0 and out.legs.height == 0


def test_chain_plot_draws_every_leg(db: Database) -> None:
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    c = db.chains(Encounter(theta_deg=0.0, vinf_kms=0.6), max_legs=2, min_legs=2, top=1)[0]
    ax = c.plot(frame="se-rot")
    drawn = [ln for ln in ax.lines if ln.get_gid() == "moonhop-trajectory"]
    assert len(drawn) == len(c) == 2


def test_encounter_at_an_epoch_uses_the_synodic_phase_rate() -> None:
    synodic_days = 2 * math.pi / (ref.W_MOON - ref.W_SUN) / 86400.0  # 29.487 d in this model
    e = Encounter.at_epoch(synodic_days, 10.0, vinf_kms=0.9)  # one synodic month later: same phase
    assert abs((e.theta_deg - 10.0 + 180) % 360 - 180) < 1e-9
    assert e.epoch_days == synodic_days
    e = Encounter.at_epoch(10.0, 0.0, vinf_kms=0.9)
    assert e.theta_deg == pytest.approx(PHASE_RATE * 10.0)
    with pytest.raises(InvalidInputError):
        Encounter.at_epoch(float("nan"), 0.0, vinf_kms=0.9)
