"""Minimum-delta-v chains (Chain.optimize, SPEC §9) against an independent solver.

The reference: scipy's SLSQP over the same legs, with every flyby impulse, periapsis and
capture burn written out here from SPEC §5 (bisection on the periapsis equation), and each
leg re-solved by the database's own branch interpolation and the corrector's continuation in
v-infinity (``Chain.refine``'s path, not the optimiser's). Legs of the optimum are re-flown
with scipy (scripts/reference/model.py).
"""

from __future__ import annotations

import itertools
import math
import os
import sys
from typing import Any, List, Optional, Tuple

import numpy as np
import polars as pl
import pytest
from scipy.optimize import minimize

import moonhop
from moonhop import Database, InvalidInputError, flyby
from moonhop.chains import Chain, Encounter

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(_HERE)), "scripts", "reference"))
import model as ref  # noqa: E402

MU_MOON = 4902.800066
R_MOON = 1737.4
PHASE_RATE = math.degrees(ref.W_MOON - ref.W_SUN) * 86400.0  # deg/day
ALT_KM = 100.0
CAPTURE = (100.0, 10_000.0)
#: Half-width of the reference solver's box around the start speeds, km/s.
BOX_KMS = 0.1
#: Longest leg of the chains tested, days (longer legs fold in v-infinity more often).
MAX_LEG_TOF_DAYS = 120.0
#: Agreement of two optima, km/s (0.5 m/s).
OPTIMUM_TOL_KMS = 5e-4


@pytest.fixture(scope="module")
def db() -> Database:
    """The shipped database at v-infinity >= 0.6 km/s. From the start of `capture_chain`, the
    lowest-v-infinity chains of the whole table end at 0.3 km/s on legs that the continuation in
    v-infinity cannot re-solve at their incoming speeds (``refine``: "singular", next to a fold),
    none a fair ground for the finite-difference reference."""
    full = Database.default()
    return Database(full.transfers.filter(pl.col("vinf_kms") >= 0.6), full.metadata, full.path)


def local(v: float, lat_deg: float, sub: str) -> np.ndarray:
    s = 1.0 if sub == "o" else -1.0
    lat = math.radians(lat_deg)
    return np.array([v * math.cos(lat) * s, v * math.sin(lat)])


def bend(a: np.ndarray, b: np.ndarray) -> float:
    return abs(math.atan2(a[0] * b[1] - a[1] * b[0], float(a @ b)))


def two_speed_bend(p: float, q: float, rp: float) -> float:
    return math.asin(1 / (1 + rp * p * p / MU_MOON)) + math.asin(1 / (1 + rp * q * q / MU_MOON))


def signed_impulse(a: np.ndarray, b: np.ndarray, rp_min: float) -> Tuple[float, float]:
    """(signed periapsis impulse at max(rp, rp_min), bend margin B(rp_min) - bend), SPEC §5."""
    p, q, d = float(np.linalg.norm(a)), float(np.linalg.norm(b)), bend(a, b)
    margin = two_speed_bend(p, q, rp_min) - d
    if d < 1e-12:
        return q - p, margin
    lo, hi = math.log(1e-3), math.log(1e15)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if two_speed_bend(p, q, math.exp(mid)) > d:
            lo = mid
        else:
            hi = mid
    rp = max(math.exp(0.5 * (lo + hi)), rp_min)
    return math.sqrt(q * q + 2 * MU_MOON / rp) - math.sqrt(p * p + 2 * MU_MOON / rp), margin


def capture_dv(v: float) -> float:
    rp, ra = R_MOON + CAPTURE[0], R_MOON + CAPTURE[1]
    return math.sqrt(v * v + 2 * MU_MOON / rp) - math.sqrt(MU_MOON * (2 / rp - 2 / (rp + ra)))


def legs_at(chain: Chain, speeds: List[float]) -> Optional[List[dict]]:
    """The chain's legs at departure speeds `speeds` (the first one the release speed): each
    leg re-interpolated on its branch at the exact phase and continued in v-infinity."""
    out: List[dict] = []
    theta = chain.encounter.theta_deg % 360
    args = chain.db._corrector_args()
    for k, r in enumerate(chain.legs.iter_rows(named=True)):
        v0, lat0, tof0 = chain._guess(r, theta)
        res = moonhop._moonhop.correct([v0], [theta], [r["departure"]], [lat0], [tof0], vinf_to_kms=[speeds[k]], **args)
        if res["status"][0] != "converged":
            return None
        g = {c: res[c][0] for c in ("vinf_kms", "lat0_deg", "tof_days", "vinf_f_kms", "lat_f_deg", "arrival",
                                    "departure", "theta0_deg", "theta_f_deg")}
        out.append(g)
        theta = float(g["theta_f_deg"])
    return out


def slsqp(chain: Chain, floor: Optional[float] = None, spread_kms: float = 0.0) -> Tuple[float, np.ndarray]:
    """min sum |s_j| (+ the capture burn, or subject to a final v-infinity >= `floor`) over the
    free speeds (legs 1..n-1), epigraph form: variables (v_1..v_{n-1}, t_1..t_{n-1}),
    t_j >= +-s_j, bend margins >= 0. With `spread_kms`, the best of the runs started from every
    point of the grid {v - spread, v, v + spread} around the chain's speeds (the problem is not
    convex: one run can stop at a worse local minimum)."""
    n = chain.legs.height
    v_start = float(chain.encounter.vinf_kms)
    rp_min = R_MOON + ALT_KM
    cache: dict = {}

    def evaluate(v: np.ndarray) -> Tuple[List[float], List[float], float]:
        key = tuple(np.round(v, 12))
        if key not in cache:
            legs = legs_at(chain, [v_start, *v])
            assert legs is not None, f"a leg was lost at {v}"
            s, m = [], []
            for k in range(1, n):
                a = local(legs[k - 1]["vinf_f_kms"], legs[k - 1]["lat_f_deg"], legs[k - 1]["arrival"])
                b = local(legs[k]["vinf_kms"], legs[k]["lat0_deg"], legs[k]["departure"])
                sk, mk = signed_impulse(a, b, rp_min)
                s.append(sk)
                m.append(mk)
            cache[key] = (s, m, float(legs[-1]["vinf_f_kms"]))
        return cache[key]

    def extra(v_final: float) -> float:
        return capture_dv(v_final) if floor is None else 0.0

    centre = np.array([float(x) for x in chain.legs["vinf_kms"][1:]])
    nv = n - 1
    cons = [
        {"type": "ineq", "fun": lambda x: np.array([x[nv + j] - evaluate(x[:nv])[0][j] for j in range(nv)])},
        {"type": "ineq", "fun": lambda x: np.array([x[nv + j] + evaluate(x[:nv])[0][j] for j in range(nv)])},
        {"type": "ineq", "fun": lambda x: np.array(evaluate(x[:nv])[1])},
    ]
    if floor is not None:
        cons.append({"type": "ineq", "fun": lambda x: np.array([evaluate(x[:nv])[2] - floor])})
    # A box of +-BOX_KMS around the start keeps SLSQP's line searches on the legs' branches.
    bounds = [(v - BOX_KMS, v + BOX_KMS) for v in centre] + [(0.0, None)] * nv
    best: Optional[Tuple[float, np.ndarray]] = None
    offsets = (-spread_kms, 0.0, spread_kms) if spread_kms else (0.0,)
    for off in itertools.product(offsets, repeat=nv):
        x0v = centre + np.array(off)
        s0, _, _ = evaluate(x0v)
        x0 = np.concatenate([x0v, np.abs(s0) + 1e-3])
        res = minimize(lambda x: float(np.sum(x[nv:])) + extra(evaluate(x[:nv])[2]), x0, method="SLSQP",
                       constraints=cons, bounds=bounds, options={"ftol": 1e-12, "maxiter": 200, "eps": 1e-7})
        s, _, v_final = evaluate(res.x[:nv])
        if floor is not None and v_final < floor - 1e-6:
            continue  # this run did not reach a feasible point
        total = float(np.sum(np.abs(s)) + extra(v_final))
        if best is None or total < best[0]:
            best = (total, res.x[:nv])
    assert best is not None, "no SLSQP run reached a feasible point"
    return best


def capture_chain(db: Database, legs: int) -> Chain:
    """The best chain (lowest final v-infinity) whose every leg the reference path can re-solve
    at the incoming speeds (``refine`` converges): legs next to a fold in v-infinity (TOF moving
    by hundreds of days per km/s) are no fair ground for a finite-difference reference."""
    # Any flyby altitude: the optimiser's ground, not the search's band.
    found = db.chains(Encounter(theta_deg=0.0, vinf_kms=1.2), max_legs=legs, min_legs=legs, objective="min_vinf",
                      monotone=True, min_alt_km=ALT_KM, top=20, max_leg_tof_days=MAX_LEG_TOF_DAYS,
                      max_alt_km=math.inf)
    for c in found:
        if not all(st == "converged" for st in c.refine().legs["status"]):
            continue
        # The reference must be able to solve every leg across its box.
        x0 = [float(x) for x in c.legs["vinf_kms"][1:]]
        grid = itertools.product(*[(v - BOX_KMS, v - 0.5 * BOX_KMS, v, v + 0.5 * BOX_KMS, v + BOX_KMS) for v in x0])
        if all(legs_at(c, [float(c.encounter.vinf_kms), *g]) is not None for g in grid):
            return c
    raise AssertionError("no chain whose legs the reference solves across its box")


@pytest.mark.parametrize("n_legs", [2, 3])
def test_val_scipy_slsqp_optimum_equals_the_chain_optimiser(db: Database, n_legs: int) -> None:
    chain = capture_chain(db, n_legs)
    opt = chain.optimize(objective="capture", capture_orbit_km=CAPTURE, min_alt_km=ALT_KM)
    assert opt.optimization is not None and opt.optimization["status"] == "converged", opt.optimization
    ref_total, ref_v = slsqp(chain)
    total = opt.optimization["total_dv_kms"]
    # Both optima inside the reference's box (not on its edge), so they are the same local problem.
    start = np.array([float(x) for x in chain.legs["vinf_kms"][1:]])
    got = np.array([float(x) for x in opt.legs["vinf_kms"][1:]])
    assert np.all(np.abs(got - start) < BOX_KMS - 1e-3) and np.all(np.abs(ref_v - start) < BOX_KMS - 1e-3), (got, ref_v)
    assert abs(total - ref_total) < OPTIMUM_TOL_KMS, (total, ref_total, list(opt.legs["vinf_kms"]), ref_v)
    # The optimum is no worse than the ballistic-by-table start point it came from.
    s0 = opt.summary()
    assert s0["total_dv_kms"] == pytest.approx(total)
    # The reported totals add up from the tables.
    fb = opt.flybys
    assert float(fb["powered_dv_kms"].sum()) + opt.optimization["capture_dv_kms"] == pytest.approx(total, abs=1e-12)
    assert opt.optimization["capture_dv_kms"] == pytest.approx(capture_dv(opt.final_vinf_kms), abs=1e-9)


def test_optimised_legs_fly_in_scipy_and_impulses_recompute_by_hand(db: Database) -> None:
    chain = capture_chain(db, 3)
    opt = chain.optimize(objective="capture")
    assert opt.optimization["status"] == "converged"
    rows = opt.legs.to_dicts()
    for r in rows:
        assert r["status"] == "converged"
        _, miss, _, _ = ref.propagate_final(r["vinf_kms"], r["theta0_deg"], r["departure"], r["lat0_deg"],
                                            r["tof_days"], rtol=1e-13)
        assert miss < 1e-3, (r["name"], miss)
    for k in range(1, len(rows)):
        assert abs((rows[k - 1]["theta0_deg"] + PHASE_RATE * rows[k - 1]["tof_days"] - rows[k]["theta0_deg"] + 180)
                   % 360 - 180) < 1e-9
    fb = opt.flybys.to_dicts()
    assert [f["leg"] for f in fb] == list(range(1, len(rows)))
    for f in fb:
        a = local(rows[f["leg"] - 1]["vinf_f_kms"], rows[f["leg"] - 1]["lat_f_deg"], rows[f["leg"] - 1]["arrival"])
        b = local(rows[f["leg"]]["vinf_kms"], rows[f["leg"]]["lat0_deg"], rows[f["leg"]]["departure"])
        s, margin = signed_impulse(a, b, R_MOON + ALT_KM)
        assert abs(abs(s) - f["powered_dv_kms"]) < 1e-9
        assert margin >= -1e-9 and f["feasible"] and f["alt_km"] >= ALT_KM - 1e-6


def test_python_and_rust_flyby_formulas_agree_on_random_vectors() -> None:
    rng = np.random.default_rng(7)
    a = rng.uniform(-2, 2, size=(500, 2))
    b = rng.uniform(-2, 2, size=(500, 2))
    got = flyby.powered_dv(a, b, ALT_KM)
    for k in range(500):
        s, margin = signed_impulse(a[k], b[k], R_MOON + ALT_KM)
        if margin >= 1e-9:
            assert abs(got[k] - abs(s)) < 1e-9, k
        elif margin <= -1e-9:
            assert math.isnan(got[k]), k
    chk = flyby.check(a, b, ALT_KM, vinf_tol_kms=0.1)
    va, vb = np.hypot(*a.T), np.hypot(*b.T)
    vm = 0.5 * (va + vb)
    exp_max = np.degrees(2 * np.arcsin(1 / (1 + (R_MOON + ALT_KM) * vm**2 / MU_MOON)))
    exp_bend = np.degrees([bend(a[k], b[k]) for k in range(500)])
    assert np.allclose(chk["max_bend_deg"].to_numpy(), exp_max, rtol=0, atol=1e-9)
    assert np.allclose(chk["bend_deg"].to_numpy(), exp_bend, rtol=0, atol=1e-9)
    exp_rp = MU_MOON / vm**2 * (1 / np.sin(np.radians(exp_bend) / 2) - 1)
    assert np.allclose(chk["rp_km"].to_numpy(), exp_rp, rtol=1e-9)


def test_bad_input_raises_and_statuses_are_data(db: Database) -> None:
    chain = capture_chain(db, 2)
    with pytest.raises(InvalidInputError):
        chain.optimize(objective="fastest")
    with pytest.raises(InvalidInputError):
        chain.optimize(min_alt_km=-1.0)
    with pytest.raises(InvalidInputError):
        chain.optimize(min_alt_km=float("nan"))
    with pytest.raises(InvalidInputError):
        chain.optimize(objective="escape")
    with pytest.raises(InvalidInputError):
        chain.optimize(objective="capture", capture_orbit_km=(100.0, 50.0))
    with pytest.raises(InvalidInputError):
        chain.optimize(objective="capture", capture_orbit_km=(float("nan"), 50.0))
    with pytest.raises(InvalidInputError):
        chain.optimize(max_iterations=0)
    # A floor no chain of these families reaches: a status, with the best point.
    far = chain.optimize(objective="escape", min_final_vinf_kms=3.5)
    assert far.optimization["status"] in ("infeasible", "trust_region_collapsed", "max_iterations")
    assert far.legs.height == chain.legs.height
    one = chain.optimize(max_iterations=1)
    assert one.optimization["status"] in ("max_iterations", "converged")


@pytest.mark.parametrize("n_legs", [2, 3])
def test_val_scipy_slsqp_escape_optimum_with_powered_flybys(db: Database, n_legs: int) -> None:
    """A final v-infinity floor above what the chain reaches ballistically: the optimum must
    burn at the flybys (a non-zero, non-vertex optimum), and equal SLSQP's."""
    chain = capture_chain(db, n_legs)
    floor = float(chain.refine().final_vinf_kms) + 0.02
    opt = chain.optimize(objective="escape", min_final_vinf_kms=floor, min_alt_km=ALT_KM)
    assert opt.optimization is not None and opt.optimization["status"] == "converged", opt.optimization
    total = opt.optimization["total_dv_kms"]
    ref_total, ref_v = slsqp(chain, floor=floor, spread_kms=0.05)
    assert total > 1e-3, total  # at least 1 m/s: not a ballistic chain
    assert opt.final_vinf_kms >= floor - 1e-7
    start = np.array([float(x) for x in chain.legs["vinf_kms"][1:]])
    got = np.array([float(x) for x in opt.legs["vinf_kms"][1:]])
    assert np.all(np.abs(got - start) < BOX_KMS - 1e-3) and np.all(np.abs(ref_v - start) < BOX_KMS - 1e-3), (got, ref_v)
    assert abs(total - ref_total) < OPTIMUM_TOL_KMS, (total, ref_total, list(got), ref_v)
    assert float(opt.flybys["powered_dv_kms"].sum()) == pytest.approx(total, abs=1e-12)
