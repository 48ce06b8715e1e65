"""Low-thrust captures designed by ``moonhop.lowthrust.capture``, checked by an independent flight.

A small capture solved here: a spacecraft on a selenocentric ellipse (e = 0.9, periapsis
300 km up, written in ICRF axes about jplephem's Moon) 1.5 days before its periapsis, whose
flight in DE421 comes down to ~465 km; the design must bring that periapsis to 420 km with the
engine (0.65 mN, Isp 1,200 s, 14 kg, not solar-electric: no shadows). The design's arc table
is flown again by scipy's DOP853 with jplephem's Moon and Sun (``thrust_reference``), and the
end's altitude, along-track position and eccentricity are recomputed from that flight.
"""

from __future__ import annotations

import datetime as dt
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import moonhop
from moonhop import lowthrust as lt

from thrust_reference import DAY_S, GM_MOON, R_MOON_KM, Sky, elements, flight, lit_margin

pytest.importorskip("jplephem")
pytest.importorskip("scipy.integrate")

ROOT = Path(__file__).resolve().parents[2]
EPOCH = "2022-11-20T00:00:00 TDB"
#: The small case's ellipse about the Moon and how long before its periapsis it starts.
ECC, PERI_ALT_KM, BEFORE_DAYS = 0.9, 300.0, 1.5
#: The periapsis asked of the design, km, and the largest eccentricity.
TARGET_ALT_KM, MAX_ECC = 420.0, 0.95
#: The issue's bounds on an independent re-flight's end state.
END_POS_KM, END_MASS_KG = 1.0, 1e-6
HORYU_EPOCH = "2017-12-15T14:56:42.2 TDB"
HORYU_ELEMENTS = (206_076.92, 0.9667, 28.61, 65.96, 47.92, 148.41)


def tdb_s(d: dt.datetime) -> float:
    """A TDB calendar date in TDB seconds past J2000 (2000-01-01 12:00 TDB)."""
    x = d - dt.datetime(2000, 1, 1, 12, 0, 0)
    return x.days * DAY_S + x.seconds + x.microseconds * 1e-6


def ellipse_state(ecc: float, rp_km: float, before_s: float) -> np.ndarray:
    """Position and velocity on a Keplerian ellipse about the Moon `before_s` before periapsis
    (periapsis on +x, the orbit in the x-y plane), by Kepler's equation."""
    a = rp_km / (1.0 - ecc)
    m = -math.sqrt(GM_MOON / a**3) * before_s
    e_anom = m
    for _ in range(60):
        e_anom -= (e_anom - ecc * math.sin(e_anom) - m) / (1.0 - ecc * math.cos(e_anom))
    nu = 2.0 * math.atan2(math.sqrt(1.0 + ecc) * math.sin(e_anom / 2.0), math.sqrt(1.0 - ecc) * math.cos(e_anom / 2.0))
    p = a * (1.0 - ecc * ecc)
    r = p / (1.0 + ecc * math.cos(nu))
    rho = [r * math.cos(nu), r * math.sin(nu), 0.0]
    w = [math.sqrt(GM_MOON / p) * x for x in (-math.sin(nu), ecc + math.cos(nu), 0.0)]
    return np.array(rho + w)


@pytest.fixture(scope="module")
def small() -> Any:
    t0 = tdb_s(dt.datetime(2022, 11, 20))
    sky = Sky(t0)
    rm, vm = sky.moon(0.0)
    rel_state = ellipse_state(ECC, R_MOON_KM + PERI_ALT_KM, BEFORE_DAYS * DAY_S)
    y0 = np.concatenate([rm + rel_state[:3], vm + rel_state[3:]])
    sc = lt.Spacecraft(14.0, 0.65e-3, 1200.0, 1.5, False)
    rel = lt.Release.from_state(EPOCH, y0)
    guess = lt.ArcTable.from_rows([(BEFORE_DAYS / 3.0, 90.0, 0.0, 0.2)] * 3)
    d = lt.capture(sc, rel, guess, periapsis_alt_km=TARGET_ALT_KM, max_eccentricity=MAX_ECC, segment_days=1.0,
                   max_iterations=600, progress=False)
    yield sc, rel, y0, d, sky
    sky.close()


def test_val_small_capture_converges_and_reflies(small: Any) -> None:
    """The design converges; its table flown by scipy ends within 1 km and 1e-6 kg of the design's
    last node and of moonhop's own flight of the table, at a periapsis (along-track position
    within 1 km, as the design's tolerance lets it) 420 km up (1 km) with e <= 0.95,
    recomputed from scipy's end state about jplephem's Moon."""
    sc, rel, y0, d, sky = small
    assert d.status == "converged", d.summary()
    assert d.max_defect_km < 1e-3
    yf, _ = flight(sky, np.concatenate([y0, [sc.wet_mass_kg]]), d.table.rows(), sc.thrust_n, sc.isp_s)
    last = d.nodes.row(-1)
    assert d.nodes["tdb_s"][-1] == pytest.approx(rel.tdb_s + d.tof_days * DAY_S, abs=1e-3)
    for end in (np.array(last[1:]), d.flight.end_state):
        dr = float(np.linalg.norm(end[:3] - yf[:3]))
        dm = abs(float(end[6] - yf[6]))
        print(f"end vs scipy: {dr:.3e} km, {dm:.3e} kg")
        assert dr < END_POS_KM and dm < END_MASS_KG
    rm, vm = sky.moon(d.tof_days * DAY_S)
    rho, w = yf[:3] - rm, yf[3:6] - vm
    r, vr, e = elements(rho, w)
    along = float(rho @ w) / float(np.linalg.norm(w))
    print(f"scipy end: altitude {r - R_MOON_KM:.4f} km, along {along:.4f} km, radial {vr * 1e3:.4f} m/s, e {e:.6f}")
    assert abs(r - R_MOON_KM - TARGET_ALT_KM) < 1.0 and abs(along) < 1.0 and e <= MAX_ECC + 1e-6
    assert d.end["eccentricity"] == pytest.approx(e, abs=1e-4)
    # Thrust was needed: the engine's own periapsis is lower than the unpowered one.
    coast = lt.fly(sc, rel, lt.ArcTable.from_rows([(BEFORE_DAYS + 0.3, 0.0, 0.0, 0.0)]))
    free = coast.approaches.row(0, named=True)
    assert free["alt_km"] > TARGET_ALT_KM + 20.0 and 0.0 < d.propellant_kg < sc.propellant_kg


def test_small_capture_history_and_warm_start(small: Any) -> None:
    """The history has one row per iteration, its last largest row the design's; a warm start
    from the design's own nodes and table converges again at once, to the same propellant."""
    sc, rel, _, d, _ = small
    assert d.history.height == d.iterations
    assert d.history["max_defect_km"][0] > 1.0
    again = lt.capture(sc, rel, d.table, periapsis_alt_km=TARGET_ALT_KM, max_eccentricity=MAX_ECC,
                       segment_days=1.0, nodes=d.warm_nodes(), duration_bounds=(0.9, 1.1), progress=False)
    assert again.status == "converged" and again.iterations < d.iterations / 4, again.summary()
    assert again.propellant_kg == pytest.approx(d.propellant_kg, rel=1e-3)


def one_line(excinfo: Any, needle: str) -> None:
    msg = str(excinfo.value)
    assert isinstance(excinfo.value, moonhop.InvalidInputError) and needle in msg and "\n" not in msg, msg


@pytest.mark.parametrize("kw,needle", [
    ({"periapsis_alt_km": -10.0}, "periapsis_alt_km"),
    ({"periapsis_alt_km": 1e6}, "sphere of influence"),
    ({"max_eccentricity": 1.0}, "max_eccentricity"),
    ({"incl_band_deg": (40.0, 30.0)}, "incl_band_deg"),
    ({"segment_days": 0.0}, "max_piece_s"),
    ({"objective": "fuel"}, "objective"),
    ({"duration_bounds": (1.5, 2.0)}, "duration bounds"),
    ({"nodes": [[1e5] * 7] * 2}, "nodes"),
    ({"nodes": [[float("nan")] * 7]}, "nodes"),
])
def test_bad_capture_input(kw: Any, needle: str) -> None:
    sc = lt.Spacecraft.horyu_vi()
    rel = lt.Release.from_elements(HORYU_EPOCH, HORYU_ELEMENTS, lt.MU_EARTH_HORYU_KM3S2)
    with pytest.raises(moonhop.InvalidInputError) as e:
        lt.capture(sc, rel, lt.ArcTable.from_rows([(2.0, 0.0, 0.0)]), progress=False, **kw)
    one_line(e, needle)
    with pytest.raises(moonhop.InvalidInputError) as e:
        lt.capture(sc, rel, "1 2 3", progress=False)  # type: ignore[arg-type]
    one_line(e, "guess")
