"""The chain search in Rust (moonhop_chains::search) against the former pure-Python search,
kept here as a reference copy, and the search's budgets and final-speed window.

The reference interpolates branch segments and tests flybys with the SPEC §5 formulas written
out below (numpy only), not with moonhop's code; powered-flyby impulses are recomputed with
scipy's brentq on the periapsis equation.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass
from typing import Any, List, Optional, Tuple

import numpy as np
import polars as pl
import pytest
from scipy.optimize import brentq

from moonhop import Database
from moonhop.chains import Encounter

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(_HERE)), "scripts", "reference"))
import model as ref  # noqa: E402

MU_MOON = 4902.800066
R_MOON = 1737.4
PHASE_RATE = math.degrees(ref.W_MOON - ref.W_SUN) * 86400.0  # deg/day
C_KMS = (ref.W_MOON - ref.W_SUN) * 384400.0  # (wM - wS) aM, km/s
#: Legs of the two searches agree within this (deg, days, km/s).
LEG_TOL = 1e-9
#: SPEC §7: a leg keeps K within ±0.009 km^2/s^2; interpolated legs get a margin.
K_TOL = 0.01


@pytest.fixture(scope="module")
def db() -> Database:
    return Database.default()


# --- reference copy of the former Python search (moonhop 0.1 chains.search, _branches) --------

def wrap180(x: Any) -> Any:
    return (np.asarray(x) + 180.0) % 360.0 - 180.0


def local(v: Any, lat_deg: Any, sub: Any) -> np.ndarray:
    v = np.atleast_1d(np.asarray(v, dtype=float))
    lat = np.radians(np.atleast_1d(np.asarray(lat_deg, dtype=float)))
    s = np.where(np.atleast_1d(np.asarray(sub)) == "o", 1.0, -1.0)
    return np.stack([v * np.cos(lat) * s, v * np.sin(lat)], axis=-1)


def bend(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(np.arctan2(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0], a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]))


def max_bend(v: Any, alt_km: float) -> Any:
    return 2 * np.arcsin(1 / (1 + (R_MOON + alt_km) * np.asarray(v) ** 2 / MU_MOON))


class RefSegments:
    def __init__(self, rows: pl.DataFrame) -> None:
        rows = rows.filter(pl.col("status") == "converged").sort(["branch_id", "branch_seq"], maintain_order=True)
        n = rows.height
        bid, seq = rows["branch_id"].to_numpy(), rows["branch_seq"].to_numpy().astype(np.int64)
        name, arr = rows["name"].to_numpy(), rows["arrival"].to_numpy()
        th, tof = rows["theta0_deg"].to_numpy(), rows["tof_days"].to_numpy()
        a = np.arange(max(n - 1, 0))
        b = a + 1
        dth = wrap180(th[b] - th[a])
        ok = ((bid[a] == bid[b]) & (seq[b] == seq[a] + 1) & (name[a] == name[b]) & (arr[a] == arr[b])
              & (np.abs(dth) <= 5.0) & (np.abs(tof[b] - tof[a]) <= 5.0))
        a, b, dth = a[ok], b[ok], dth[ok]
        starts = np.zeros(max(n, 1), dtype=bool)
        starts[a] = True
        last = ~starts[b]
        th_a = th[a] % 360.0
        order = np.argsort(th_a, kind="stable")
        self.row_a, self.row_b, self.th_a, self.dth, self.last = a[order], b[order], th_a[order], dth[order], last[order]
        self.width = float(np.max(np.abs(self.dth))) if len(self.dth) else 0.0
        self.cols = {c: rows[c].to_numpy() for c in ("lat0_deg", "tof_days", "vinf_f_kms", "lat_f_deg")}
        self.name, self.arrival, self.branch_id = name, arr, bid

    def at(self, theta: float, names: Optional[np.ndarray]) -> Tuple[np.ndarray, ...]:
        w = self.width + 1e-9
        lo, hi = (theta - w) % 360.0, (theta + w) % 360.0
        i0, i1 = int(np.searchsorted(self.th_a, lo, "left")), int(np.searchsorted(self.th_a, hi, "right"))
        idx = np.arange(i0, i1) if lo <= hi else np.concatenate([np.arange(i0, len(self.th_a)), np.arange(0, i1)])
        if names is not None and len(idx):
            idx = idx[names[self.row_a[idx]]]
        rel, d = wrap180(theta - self.th_a[idx]), self.dth[idx]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(d != 0.0, rel / d, np.where(rel == 0.0, 0.0, np.nan))
        keep = (u >= 0.0) & ((u < 1.0) | ((u <= 1.0) & self.last[idx]))
        idx, u = idx[keep], u[keep]
        a, b = self.row_a[idx], self.row_b[idx]
        lerp = {c: v[a] + u * (v[b] - v[a]) for c, v in self.cols.items()}
        return a, lerp["lat0_deg"], lerp["tof_days"], lerp["vinf_f_kms"], lerp["lat_f_deg"]


@dataclass
class RefNode:
    legs: Tuple[Tuple[Any, ...], ...]
    theta: float
    epoch: float
    vin: Optional[np.ndarray]
    vmag: float
    tof: float

    def score(self, objective: str) -> float:
        return {"max_vinf": -self.vmag, "min_vinf": self.vmag}.get(objective, self.tof)


def ref_search(db: Database, enc: Encounter, max_legs: int = 3, min_alt_km: float = 100.0, vinf_tol_kms: float = 0.15,
               max_tof_days: Optional[float] = None, families: Optional[Any] = None, objective: str = "max_vinf",
               top: int = 10, beam: int = 200, min_legs: int = 1, max_leg_tof_days: Optional[float] = None,
               monotone: bool = False, max_alt_km: float = 30_000.0) -> List[RefNode]:
    df = db.transfers
    segs = {(lv, d): RefSegments(df.filter((pl.col("vinf_kms") == lv) & (pl.col("departure") == d)))
            for lv in db.levels for d in "io"}
    allowed = None if families is None else set(db.family_names(families))
    masks = {k: None if allowed is None else np.array([n in allowed for n in s.name], dtype=bool) for k, s in segs.items()}
    frontier = [RefNode((), enc.theta_deg % 360.0, enc.epoch_days,
                        None if enc.vinf_local_kms is None else np.asarray(enc.vinf_local_kms), float(enc.vinf_kms or 0.0), 0.0)]
    done: List[RefNode] = []
    tof_cap = math.inf if max_tof_days is None else max_tof_days
    leg_cap = math.inf if max_leg_tof_days is None else max_leg_tof_days
    for depth in range(max_legs):
        children: List[RefNode] = []
        for node in frontier:
            for level in db.levels:
                if abs(level - node.vmag) > vinf_tol_kms + 1e-12:
                    continue
                for dep in "io":
                    seg = segs[(level, dep)]
                    a, lat0, tof, vf, latf = seg.at(node.theta, masks[(level, dep)])
                    ok = (node.tof + tof <= tof_cap) & (tof <= leg_cap)
                    if monotone and objective == "max_vinf":
                        ok &= vf > level
                    elif monotone and objective == "min_vinf":
                        ok &= vf < level
                    if node.vin is not None:
                        # The flyby's periapsis (the one its bend needs at the mean speed)
                        # between min_alt_km and max_alt_km: its bend between the largest
                        # bends at the two altitudes.
                        b = bend(node.vin[None, :], local(level, lat0, dep))
                        vm = 0.5 * (node.vmag + level)
                        ok &= (b <= max_bend(vm, min_alt_km)) & (b >= max_bend(vm, max_alt_km))
                    for j in np.nonzero(ok)[0]:
                        sub = str(seg.arrival[a[j]])
                        th_f = (node.theta + PHASE_RATE * tof[j]) % 360.0
                        leg = (str(seg.name[a[j]]), level, node.theta, dep, float(lat0[j]), float(tof[j]), float(vf[j]), sub,
                               float(latf[j]), float(th_f), node.epoch, int(seg.branch_id[a[j]]))
                        children.append(RefNode(node.legs + (leg,), float(th_f), node.epoch + float(tof[j]),
                                                local(vf[j], latf[j], sub)[0], float(vf[j]), node.tof + float(tof[j])))
        if not children:
            break
        children.sort(key=lambda n: (n.score(objective), n.tof))
        if depth + 1 >= min_legs:
            done.extend(children)
        frontier = children[:beam]
    done.sort(key=lambda n: (n.score(objective), len(n.legs), n.tof))
    return done[:top]


_COLS = ["name", "vinf_kms", "theta0_deg", "departure", "lat0_deg", "tof_days", "vinf_f_kms", "arrival", "lat_f_deg",
         "theta_f_deg", "epoch_days", "branch_id"]


def assert_same(got: Any, want: List[RefNode]) -> None:
    assert len(got) == len(want)
    for c, n in zip(got, want):
        rows = c.legs.select(_COLS).rows()
        assert len(rows) == len(n.legs)
        for r, leg in zip(rows, n.legs):
            for col, x, y in zip(_COLS, r, leg):
                if isinstance(y, float):
                    d = wrap180(x - y) if col in ("theta0_deg", "theta_f_deg") else x - y
                    assert abs(d) <= LEG_TOL, f"{col}: {x} vs {y}"
                else:
                    assert x == y, f"{col}: {x} vs {y}"


STARTS = [
    (Encounter(theta_deg=0.0, vinf_kms=0.9), dict(max_legs=3, objective="max_vinf")),
    (Encounter(theta_deg=137.0, vinf_kms=1.2), dict(max_legs=3, objective="min_vinf", monotone=True, top=25)),
    (Encounter(theta_deg=250.0, vinf_local_kms=(-0.5, 0.7)), dict(max_legs=3, objective="min_tof", min_legs=2)),
    (Encounter(theta_deg=301.5, vinf_kms=0.6, epoch_days=12.0), dict(max_legs=2, families=["B*", "re:^C+o.$"],
                                                                     max_tof_days=150.0, beam=50, top=40)),
    (Encounter(theta_deg=77.0, vinf_local_kms=(0.85, -0.3)), dict(max_legs=4, min_alt_km=300.0, max_leg_tof_days=70.0,
                                                                  vinf_tol_kms=0.31, objective="max_vinf")),
]


@pytest.mark.parametrize("case", range(len(STARTS)))
def test_rust_search_equals_the_reference_search(db: Database, case: int) -> None:
    enc, kw = STARTS[case]
    want = ref_search(db, enc, **kw)
    got = db.chains(enc, **kw)
    assert len(want) >= 3
    assert_same(got, want)


def test_rust_search_from_a_leg_equals_the_reference(db: Database) -> None:
    start = db.query(name="Bii", vinf_kms=0.9).row(5, named=True)
    enc = Encounter.after(start)
    assert_same(db.chains(start, max_legs=4, objective="min_tof"), ref_search(db, enc, max_legs=4, objective="min_tof"))


# --- budgets, min_dv, the final-speed window -------------------------------------------------

def powered_dv(vin: np.ndarray, vout: np.ndarray, alt_km: float) -> float:
    """SPEC §5 powered flyby, periapsis by brentq on asin(1/e_in) + asin(1/e_out) = bend."""
    p, q, d = float(np.hypot(*vin)), float(np.hypot(*vout)), float(bend(vin, vout))
    half = lambda v, rp: math.asin(1 / (1 + rp * v * v / MU_MOON))  # noqa: E731
    rp_min = R_MOON + alt_km
    if half(p, rp_min) + half(q, rp_min) < d:
        return math.nan
    f = lambda x: half(p, math.exp(x)) + half(q, math.exp(x)) - d  # noqa: E731
    rp = math.inf if f(math.log(1e15)) > 0 else math.exp(brentq(f, math.log(rp_min), math.log(1e15), xtol=1e-14))
    e = 0.0 if math.isinf(rp) else 2 * MU_MOON / rp
    return abs(math.sqrt(q * q + e) - math.sqrt(p * p + e))


def flyby_costs(c: Any, vin0: Optional[np.ndarray], alt_km: float) -> List[float]:
    out, vin = [], vin0
    for leg in c.legs.iter_rows(named=True):
        if vin is not None:
            out.append(powered_dv(vin, local(leg["vinf_kms"], leg["lat0_deg"], leg["departure"])[0], alt_km))
        vin = local(leg["vinf_f_kms"], leg["lat_f_deg"], leg["arrival"])[0]
    return out


def test_powered_flybys_stay_within_the_budgets(db: Database) -> None:
    enc = Encounter(theta_deg=37.0, vinf_local_kms=(0.3, -0.5))  # 0.58 km/s in
    kw = dict(max_legs=3, vinf_tol_kms=0.0, top=50)
    ballistic = db.chains(enc, **kw)
    assert len(ballistic) == 0  # no level within 0 of 0.583 km/s
    got = db.chains(enc, max_dv_kms=0.08, max_total_dv_kms=0.12, objective="min_dv", **kw)
    assert len(got) >= 10
    totals = []
    for c in got:
        dv = flyby_costs(c, np.asarray(enc.vinf_local_kms), 100.0)
        assert all(x <= 0.08 + 1e-9 for x in dv), dv
        assert sum(dv) <= 0.12 + 1e-9
        totals.append(sum(dv))
        # The chain reports the same impulses (moonhop.flyby).
        assert c.summary()["total_dv_kms"] == pytest.approx(sum(dv), abs=1e-9)
    assert totals == sorted(totals)
    # A bigger budget reaches more chains.
    assert len(db.chains(enc, max_dv_kms=0.4, objective="min_dv", **kw)) >= len(got)


def test_a_final_speed_window_keeps_every_chain_that_ends_in_it(db: Database) -> None:
    """Exhaustive searches: pruned by the §7 invariant with the window, or unpruned and then
    filtered, give the same chains; every leg keeps K within K_TOL."""
    enc = Encounter(theta_deg=200.0, vinf_kms=0.9)
    kw = dict(max_legs=3, vinf_tol_kms=0.1, objective="min_tof", top=100_000, beam=100_000, families="[AB]?[io][io]")
    every = db.chains(enc, **kw)
    assert 0 < len(every) < 100_000  # exhaustive: neither the beam nor top cut it
    for lo, hi in ((1.3, None), (None, 0.45), (0.7, 0.8)):
        want = [c for c in every if (lo is None or c.final_vinf_kms >= lo) and (hi is None or c.final_vinf_kms <= hi)]
        got = db.chains(enc, min_final_vinf_kms=lo, max_final_vinf_kms=hi, **kw)
        assert len(want) > 0
        assert [c.legs.select(_COLS).rows() for c in got] == [c.legs.select(_COLS).rows() for c in want]
    legs = every.legs
    k0 = C_KMS * legs["vinf_kms"] * np.sin(np.radians(legs["lat0_deg"])) + 0.5 * legs["vinf_kms"] ** 2
    kf = C_KMS * legs["vinf_f_kms"] * np.sin(np.radians(legs["lat_f_deg"])) + 0.5 * legs["vinf_f_kms"] ** 2
    assert float((kf - k0).abs().max()) <= K_TOL


def test_budget_and_window_arguments_are_checked(db: Database) -> None:
    from moonhop import InvalidInputError

    enc = Encounter(theta_deg=0.0, vinf_kms=0.9)
    for kw in ({"max_dv_kms": -0.1}, {"max_total_dv_kms": float("nan")}, {"min_final_vinf_kms": "fast"},
               {"min_final_vinf_kms": 2.0, "max_final_vinf_kms": 1.0}):
        with pytest.raises(InvalidInputError):
            db.chains(enc, **kw)


# --- the CLI gives the same chains -------------------------------------------------------------

_REPO = os.path.dirname(os.path.dirname(_HERE))


@pytest.fixture(scope="module")
def moonhop_bin() -> str:
    """The `moonhop` binary of this checkout, built (or found up to date) by cargo."""
    import shutil
    import subprocess

    if shutil.which("cargo") is None:
        pytest.skip("cargo is not installed")
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(_REPO, "target"))
    p = subprocess.run(["cargo", "build", "--release", "-q", "-p", "moonhop-cli"], cwd=_REPO, capture_output=True,
                       text=True, timeout=3600)
    assert p.returncode == 0, p.stderr
    return os.path.join(target, "release", "moonhop")


def cli_chains(moonhop_bin: str, *args: str) -> Any:
    import json
    import subprocess

    p = subprocess.run([moonhop_bin, "chain", os.path.join(_REPO, "data", "moonhop-default.parquet"), "--json", *args],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


def assert_cli_same(out: Any, got: Any) -> None:
    assert len(out["chains"]) == len(got) > 0
    for cj, c in zip(out["chains"], got):
        assert cj["names"] == c.names
        for lj, leg in zip(cj["legs"], c.legs.iter_rows(named=True)):
            for col in _COLS:
                if isinstance(leg[col], float):
                    assert abs(lj[col] - leg[col]) <= LEG_TOL, col
                else:
                    assert lj[col] == leg[col], col
        fb = c.flybys
        assert [f["leg"] for f in cj["flybys"]] == fb["leg"].to_list()
        for fj, f in zip(cj["flybys"], fb.iter_rows(named=True)):
            for col in ("theta_deg", "vinf_in_kms", "vinf_out_kms", "mismatch_kms", "bend_deg", "max_bend_deg", "rp_km",
                        "alt_km", "powered_dv_kms"):
                a, b = fj[col], f[col]
                # JSON has no NaN or inf: serde_json writes null.
                assert (a is None and not math.isfinite(b)) or abs(a - b) <= 1e-9 * max(1.0, abs(b)), (col, a, b)
            assert fj["feasible"] == f["feasible"]


def test_cli_and_python_give_the_same_chains(db: Database, moonhop_bin: str) -> None:
    out = cli_chains(moonhop_bin, "--theta-deg", "77", "--vinf-local", "0.85,-0.3", "--max-legs", "3", "--families", "B*",
                     "--min-alt-km", "200", "--vinf-tol-kms", "0.1", "--max-dv-kms", "0.1", "--objective", "min_dv",
                     "--top", "5", "--beam", "100", "--max-leg-tof-days", "90", "--max-tof-days", "200",
                     "--max-alt-km", "inf")
    got = db.chains(Encounter(theta_deg=77.0, vinf_local_kms=(0.85, -0.3)), max_legs=3, families="B*", min_alt_km=200.0,
                    vinf_tol_kms=0.1, max_dv_kms=0.1, objective="min_dv", top=5, beam=100, max_leg_tof_days=90.0,
                    max_tof_days=200.0, max_alt_km=math.inf)
    assert len(got) >= 3
    assert_cli_same(out, got)


def test_cli_starts_after_a_family_leg_as_python_does(db: Database, moonhop_bin: str) -> None:
    from moonhop import Transfer
    from moonhop.database import arrival_phase_deg

    out = cli_chains(moonhop_bin, "--start-family", "Bii", "--start-vinf-kms", "0.9", "--start-theta0-deg", "60",
                     "--max-legs", "2", "--objective", "max_vinf", "--top", "4")
    c = db.candidates("Bii", 0.9, 60.0).filter(pl.col("name") == "Bii").row(0, named=True)
    leg = Transfer(name="Bii", vinf_kms=0.9, theta0_deg=60.0, departure=c["departure"], lat0_deg=c["lat0_deg"],
                   tof_days=c["tof_days"], vinf_f_kms=c["vinf_f_kms"], arrival=c["arrival"], lat_f_deg=c["lat_f_deg"],
                   theta_f_deg=float(arrival_phase_deg(60.0, c["tof_days"])))
    assert abs(out["start"]["tof_days"] - leg.tof_days) <= LEG_TOL
    assert_cli_same(out, db.chains(leg, max_legs=2, objective="max_vinf", top=4))


def test_min_dv_ranks_ballistic_flybys_by_their_powered_impulse(db: Database) -> None:
    """The search refines impulses lazily (in the order of a lower bound): its best five must
    be the five cheapest of every candidate, costed here with scipy."""
    enc = Encounter(theta_deg=123.0, vinf_local_kms=(0.7, 0.55))
    every = db.chains(enc, max_legs=1, objective="max_vinf", top=100_000, beam=100_000)
    costs = sorted((powered_dv(np.asarray(enc.vinf_local_kms), local(c.legs["vinf_kms"][0], c.legs["lat0_deg"][0],
                                                                       c.legs["departure"][0])[0], 100.0),
                    c.legs.select(_COLS).rows()) for c in every)
    costs = [x for x in costs if not math.isnan(x[0])]
    assert len(costs) > 20
    got = db.chains(enc, max_legs=1, objective="min_dv", top=5)
    assert [c.legs.select(_COLS).rows() for c in got] == [x[1] for x in costs[:5]]
