"""Ephemeris legs (SPEC §8): the 3-D DE421 propagator against scipy with
jplephem positions, and re-converged table legs flown again, independently, in scipy.

The reference force model is written out here (Earth, Sun and optionally Moon point masses,
geocentric with the indirect terms; DE421's GM values from Folkner et al. 2009), the bodies
come from jplephem on the same kernel and UTC -> TDB from ephem_reference.py: nothing of
moonhop enters the reference trajectories.
"""

from __future__ import annotations

import datetime as dt
from typing import Callable, Tuple

import numpy as np
import numpy.typing as npt
import polars as pl
import pytest

import moonhop
from moonhop import ephemeris as me

from ephem_reference import kernel_path, tdb_jd

pytest.importorskip("jplephem")
scipy_integrate = pytest.importorskip("scipy.integrate")

#: DE421 GM values, km^3/s^2 (Folkner, Williams & Boggs, IPN PR 42-178, 2009; GM_sun = k^2 AU^3/d^2).
GM_EARTH = 398_600.436233
GM_MOON = 4_902.800076
GM_SUN = 0.01720209895**2 * 149_597_870.699626**3 / 86_400.0**2

F = npt.NDArray[np.float64]


def unix_s(utc: str) -> float:
    return dt.datetime.fromisoformat(utc.replace("Z", "+00:00")).timestamp()


_KERNEL: list = []


@pytest.fixture(scope="module", autouse=True)
def _close_kernel():  # type: ignore[no-untyped-def]
    yield
    while _KERNEL:
        _KERNEL.pop().close()


def bodies(utc: str) -> Callable[[float], Tuple[F, F, F]]:
    """Geocentric Moon position, Moon velocity (km/s) and Sun position at t s after `utc`."""
    from jplephem.spk import SPK

    if not _KERNEL:
        _KERNEL.append(SPK.open(kernel_path()))
    k = _KERNEL[0]
    jd, frac = tdb_jd(np.array([unix_s(utc)]))
    jd0, f0 = float(jd[0]), float(frac[0])

    def at(t: float) -> Tuple[F, F, F]:
        fr = f0 + t / 86_400.0
        rm, vm = k[3, 301].compute_and_differentiate(jd0, fr)
        re, ve = k[3, 399].compute_and_differentiate(jd0, fr)
        sun = k[0, 10].compute(jd0, fr) - k[0, 3].compute(jd0, fr) - re
        return rm - re, (vm - ve) / 86_400.0, sun

    return at


def fly_scipy(utc: str, y0: F, t_end_s: float, moon_gravity: bool) -> Tuple[F, Callable[[float], Tuple[F, F, F]]]:
    at = bodies(utc)

    def third(mu: float, r: F, p: F) -> F:
        d = r - p
        return -mu * (d / np.linalg.norm(d) ** 3 + p / np.linalg.norm(p) ** 3)

    def rhs(t: float, y: F) -> F:
        r = y[:3]
        rm, _, rs = at(t)
        a = -GM_EARTH * r / np.linalg.norm(r) ** 3 + third(GM_SUN, r, rs)
        if moon_gravity:
            a = a + third(GM_MOON, r, rm)
        return np.concatenate([y[3:], a])

    sol = scipy_integrate.solve_ivp(rhs, (0.0, t_end_s), y0, method="DOP853", rtol=1e-12, atol=1e-9)
    assert sol.success
    return sol.y[:, -1], at


@pytest.mark.parametrize("moon_gravity", [False, True])
def test_val_propagator_matches_scipy_jplephem_over_100_days(moon_gravity: bool) -> None:
    utc = "2024-05-01T00:00:00Z"
    rm, vm, _ = bodies(utc)(0.0)
    # A cislunar state 50,000 km behind the Moon, 0.7 km/s off its velocity, out of plane.
    r0 = rm - 5e4 * vm / np.linalg.norm(vm)
    v0 = vm + np.array([0.3, -0.5, 0.4])
    days = 100.0
    ours = me.states(utc, r0, v0, [0.0, 50.0, days], moon_gravity=moon_gravity)
    ref, _ = fly_scipy(utc, np.concatenate([r0, v0]), days * 86_400.0, moon_gravity)
    got = ours.row(2, named=True)
    pos = np.array([got["x_km"], got["y_km"], got["z_km"]])
    vel = np.array([got["vx_kms"], got["vy_kms"], got["vz_kms"]])
    assert np.linalg.norm(pos - ref[:3]) < 1e-3, np.linalg.norm(pos - ref[:3])
    assert np.linalg.norm(vel - ref[3:]) < 1e-8
    # The Moon it reports is jplephem's Moon.
    rm100, _, _ = bodies(utc)(days * 86_400.0)
    assert np.linalg.norm(np.array([got["moon_x_km"], got["moon_y_km"], got["moon_z_km"]]) - rm100) < 1e-6


@pytest.fixture(scope="module")
def db() -> moonhop.Database:
    return moonhop.Database.default()


def sample_legs(db: moonhop.Database, n: int, seed: int, max_tof_days: float = 100.0) -> Tuple[pl.DataFrame, list]:
    """``n`` random converged rows, each at the first date on or after a random day of
    2025-2035 whose solar phase is the row's theta0 (also benches/ephemeris_leg.py's sample)."""
    df = db.transfers.filter((pl.col("status") == "converged") & (pl.col("tof_days") <= max_tof_days))
    rng = np.random.default_rng(seed)
    rows = df[rng.choice(df.height, n, replace=False)]
    dates = []
    for r, d in zip(rows.iter_rows(named=True), rng.uniform(0.0, 3650.0, n)):
        after = (dt.datetime(2025, 1, 1) + dt.timedelta(days=float(d))).isoformat() + "Z"
        dates.append(moonhop.dates.next_date_with_phase(r["theta0_deg"], after))
    return rows, dates


def test_val_reconverged_legs_meet_the_moon_in_scipy(db: moonhop.Database) -> None:
    rows, dates = sample_legs(db, 6, seed=3)
    out = me.reconverge_many(rows, dates)
    assert out.height == 6
    assert (out["status"] != "failed").sum() >= 4, out
    for table, r in zip(rows.iter_rows(named=True), out.iter_rows(named=True)):
        if r["status"] == "failed":
            continue
        at = bodies(r["date"])
        rm, vm, _ = at(0.0)
        r0, v0 = np.array(r["r0_km"]), np.array(r["v0_kms"])
        # It departs from the Moon's centre, at the table's v-infinity.
        assert np.linalg.norm(r0 - rm) < 1e-6
        assert abs(np.linalg.norm(v0 - vm) - table["vinf_kms"]) < 1e-9
        y, _ = fly_scipy(r["date"], np.concatenate([r0, v0]), r["tof_days"] * 86_400.0, False)
        rmf, vmf, _ = at(r["tof_days"] * 86_400.0)
        assert np.linalg.norm(y[:3] - rmf) < 1e-2, (r["name"], np.linalg.norm(y[:3] - rmf))
        assert abs(np.linalg.norm(y[3:] - vmf) - r["vinf_f_kms"]) < 1e-6
        # beta_f as SPEC §8 defines it, from the reference state.
        h = np.cross(rmf, vmf)
        vf = y[3:] - vmf
        assert abs(np.degrees(np.arcsin(vf @ h / np.linalg.norm(h) / np.linalg.norm(vf))) - r["beta_f_deg"]) < 1e-5


def test_model_date_gives_back_the_table_leg_nearly(db: moonhop.Database) -> None:
    """A table leg at the date of its phase moves by the real Moon's eccentricity and
    inclination only: same name for a short leg, TOF within days (the model-built exact case is
    a Rust test: crates/moonhop-ephem/src/leg.rs)."""
    t = db.transfer("Bii", 0.6, 0.0)
    date = moonhop.dates.next_date_with_phase(t.theta0_deg, "2030-01-01")
    leg = me.reconverge(t, date)
    assert leg.converged and leg.name == "Bii", leg
    assert abs(leg.d_tof_days) < 3.0 and abs(leg.beta_deg) < 10.0
    assert abs(moonhop.phase_at(leg.date) - t.theta0_deg) < 1e-4
    tr = leg.states(50)
    last = tr.row(-1, named=True)
    miss = np.hypot(np.hypot(last["x_km"] - last["moon_x_km"], last["y_km"] - last["moon_y_km"]), last["z_km"] - last["moon_z_km"])
    assert miss < 1e-2


def _perigees(r_km: F) -> int:
    d = np.diff(r_km)
    return int(np.count_nonzero((d[:-1] < 0.0) & (d[1:] >= 0.0)))


# Legs of docs/ephemeris-legs.md's samples that change name in DE421 but not family: a
# 12-revolution leg whose apogees hover within 1 % of the Moon's distance (the first falls
# 0.1 % inside it right after departure, which the tables' rule with |rM(t)| counts as a
# revolution), and a 2-revolution leg whose second revolution, 60.9 d, shrinks below 60 d.
@pytest.mark.parametrize("name, vinf_kms, theta0_deg, date, flown_name", [
    ("AAAAAAAAAAAAoo", 0.6, 314.24103486873304, "2034-03-30T17:28:06.939Z", "AAAAAAAAAAAAAoo"),
    ("CCoo", 0.9, 154.28990717829245, "2030-01-31T15:33:51.029Z", "CBoo"),
])
def test_leg_that_moves_a_little_keeps_its_family(db: moonhop.Database, name: str, vinf_kms: float, theta0_deg: float,
                                                  date: str, flown_name: str) -> None:
    row = db.transfers.filter((pl.col("name") == name) & (pl.col("vinf_kms") == vinf_kms)
                              & ((pl.col("theta0_deg") - theta0_deg).abs() < 1e-9)).row(0, named=True)
    leg = me.reconverge(row, date)
    assert (leg.status, leg.name, leg.flown_name) == ("converged", name, flown_name), leg
    assert abs(leg.d_tof_days) < 0.5
    # As many loops as the table leg: perigee passages, which do not depend on the Moon's
    # distance, counted on the DE421 flight and on the model's.
    n = 40_000
    s = leg.states(n)
    m = moonhop.Transfer.from_row(row).propagate(n_points=n)
    assert _perigees(np.hypot(s["x_km"], np.hypot(s["y_km"], s["z_km"])).to_numpy()) == _perigees(np.hypot(m["x_km"], m["y_km"]).to_numpy())


def test_next_date_with_phase_against_jplephem() -> None:
    from ephem_reference import phase_deg, wrap180

    for th in (0.0, 123.4, 359.0):
        d = moonhop.dates.next_date_with_phase(th, "2027-03-05T12:00:00Z")
        s = unix_s(d)
        assert 0.0 <= s - unix_s("2027-03-05T12:00:00Z") < 31 * 86_400.0
        assert abs(wrap180(phase_deg(np.array([s]))[0] - th)) < 1e-5


@pytest.mark.parametrize("date", ["2060-01-01", "not a date", "2025-13-01", float("nan"), None])
def test_ephemeris_leg_bad_dates(db: moonhop.Database, date: object) -> None:
    t = db.transfer("Bii", 0.6, 0.0)
    with pytest.raises(moonhop.InvalidInputError):
        me.reconverge(t, date)


def test_ephemeris_leg_bad_input(db: moonhop.Database) -> None:
    t = db.transfer("Bii", 0.6, 0.0)
    date = moonhop.dates.next_date_with_phase(t.theta0_deg, "2030-01-01")
    far = moonhop.dates.next_date_with_phase(t.theta0_deg + 90.0, "2030-01-01")
    with pytest.raises(moonhop.InvalidInputError, match="solar phase"):
        me.reconverge(t, far)
    row = t.to_dict()
    for key, bad in [("lat0_deg", float("nan")), ("tof_days", -1.0), ("vinf_kms", 0.0), ("departure", "x"), ("tof_days", 1e9)]:
        with pytest.raises(moonhop.InvalidInputError):
            me.reconverge({**row, key: bad}, date)
    with pytest.raises(moonhop.InvalidInputError):
        me.reconverge({"name": "Bii"}, date)
    with pytest.raises(moonhop.InvalidInputError, match="one per leg"):
        me.reconverge_many([t, t], [date])
    with pytest.raises(moonhop.InvalidInputError):
        me.states(date, [1.0, 2.0], [0.0, 0.0, 1.0], [1.0])
    with pytest.raises(moonhop.InvalidInputError):
        me.states(date, [4e5, 0.0, 0.0], [0.0, 1.0, 0.0], [2.0, 1.0])
    with pytest.raises(moonhop.InvalidInputError):
        me.states(date, [4e5, 0.0, float("nan")], [0.0, 1.0, 0.0], [1.0])
    with pytest.raises(moonhop.InvalidInputError):
        moonhop.dates.next_date_with_phase(float("nan"), date)


def test_ephemeris_leg_without_kernel(db: moonhop.Database, tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    t = db.transfer("Bii", 0.6, 0.0)
    with pytest.raises(moonhop.NotFoundError):
        me.reconverge(t, "2030-01-01", ephemeris=tmp_path / "none.bsp")
