"""An independent solar phase (SPEC §8) from JPL's DE421 read with `jplephem`, and UTC -> TDB
written out here from the IERS leap-second list, for the ephemeris tests.

Nothing here calls moonhop: the expected values come from jplephem on the same `de421.bsp`.
"""

from __future__ import annotations

import datetime as dt
import os
from typing import Tuple

import numpy as np
import numpy.typing as npt

#: TAI - UTC from IERS Bulletin C (the leap seconds since 1972), as (first UTC day, seconds).
#: Before 1972-01-01 there are none; moonhop (hifitime) then reads UTC as TAI, and so does this.
LEAP_SECONDS = [
    ("1972-01-01", 10), ("1972-07-01", 11), ("1973-01-01", 12), ("1974-01-01", 13), ("1975-01-01", 14),
    ("1976-01-01", 15), ("1977-01-01", 16), ("1978-01-01", 17), ("1979-01-01", 18), ("1980-01-01", 19),
    ("1981-07-01", 20), ("1982-07-01", 21), ("1983-07-01", 22), ("1985-07-01", 23), ("1988-01-01", 24),
    ("1990-01-01", 25), ("1991-01-01", 26), ("1992-07-01", 27), ("1993-07-01", 28), ("1994-07-01", 29),
    ("1996-01-01", 30), ("1997-07-01", 31), ("1999-01-01", 32), ("2006-01-01", 33), ("2009-01-01", 34),
    ("2012-07-01", 35), ("2015-07-01", 36), ("2017-01-01", 37),
]
_LEAP_UNIX = np.array([(dt.date.fromisoformat(d) - dt.date(1970, 1, 1)).days * 86400 for d, _ in LEAP_SECONDS], dtype=np.int64)
_LEAP_VALUE = np.array([v for _, v in LEAP_SECONDS], dtype=np.float64)
J2000_JD = 2451545.0
UNIX_JD = 2440587.5


def kernel_path() -> str:
    """de421.bsp as scripts/test.sh provides it (MOONHOP_EPHEMERIS), else skyfield-data's."""
    p = os.environ.get("MOONHOP_EPHEMERIS")
    if p:
        return p
    import skyfield_data

    return os.path.join(os.path.dirname(skyfield_data.__file__), "data", "de421.bsp")


def tdb_jd(unix_s: npt.NDArray[np.float64]) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """TDB Julian dates (two parts) of Unix times (UTC): TT = UTC + (TAI - UTC) + 32.184 s,
    TDB - TT = 0.001657 sin g + 0.000014 sin 2g (Explanatory Supplement, 1992, eq. 2.222-1)."""
    k = np.searchsorted(_LEAP_UNIX, np.floor(unix_s).astype(np.int64), side="right") - 1
    leap = np.where(k >= 0, _LEAP_VALUE[np.maximum(k, 0)], 0.0)
    tt_s = unix_s + leap + 32.184
    day = np.floor(tt_s / 86400.0)
    frac = (tt_s - day * 86400.0) / 86400.0
    g = np.radians(357.53 + 0.98560028 * (UNIX_JD + day + frac - J2000_JD))
    frac = frac + (0.001657 * np.sin(g) + 0.000014 * np.sin(2 * g)) / 86400.0
    return UNIX_JD + day, frac


def phase_deg(unix_s: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """The solar phase of SPEC §8 at Unix times (UTC), from jplephem."""
    from jplephem.spk import SPK

    jd, frac = tdb_jd(np.asarray(unix_s, dtype=np.float64))
    k = SPK.open(kernel_path())
    try:
        rm, vm = k[3, 301].compute_and_differentiate(jd, frac)
        re, ve = k[3, 399].compute_and_differentiate(jd, frac)
        sun = k[0, 10].compute(jd, frac) - k[0, 3].compute(jd, frac) - re
    finally:
        k.close()
    r, v = rm - re, vm - ve  # km, km/day (only its direction is used)
    h = np.cross(r, v, axis=0)
    h /= np.linalg.norm(h, axis=0)
    rhat = r / np.linalg.norm(r, axis=0)
    a = -sun + np.sum(sun * h, axis=0) * h
    b = np.cross(h, a, axis=0)
    return np.degrees(np.arctan2(np.sum(rhat * b, axis=0), np.sum(rhat * a, axis=0))) % 360.0


def wrap180(x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    return (np.asarray(x) + 180.0) % 360.0 - 180.0
