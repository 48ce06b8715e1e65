"""An independent low-thrust flight for the tests: the SPEC §8 force (Earth, Moon and Sun point
masses, the Moon with gravity, the Sun's and the Moon's indirect terms) at jplephem's DE421
positions, the Sun optionally moved along its apparent orbit by a time shift, the thrust
``1e-3 F u / m`` (km/s^2) and the mass flow ``-F |u| / (Isp g0)``, integrated by scipy's DOP853
arc after arc. Nothing of moonhop enters it but the arcs' numbers."""

from __future__ import annotations

import math
from typing import Any, List, Sequence, Tuple

import numpy as np
import numpy.typing as npt

from ephem_reference import J2000_JD, kernel_path

F = npt.NDArray[np.float64]

#: DE421 GM values, km^3/s^2 (Folkner, Williams & Boggs 2009; GM_sun = k^2 AU^3 / d^2).
GM_EARTH = 398_600.436233
GM_MOON = 4_902.800076
GM_SUN = 0.01720209895**2 * 149_597_870.699626**3 / 86_400.0**2
G0_M_S2 = 9.80665
R_SUN_KM, R_EARTH_KM, R_MOON_KM = 695_700.0, 6378.137, 1737.4
DAY_S = 86_400.0


class Sky:
    """Geocentric Moon (state) and Sun (position, moved by ``tau`` s along its orbit) at ``t`` s
    after ``t0`` (TDB s past J2000), from jplephem."""

    def __init__(self, t0: float, tau: float = 0.0) -> None:
        from jplephem.spk import SPK

        self.k = SPK.open(kernel_path())
        self.t0, self.tau = t0, tau

    def _at(self, seg: Any, tdb_s: float, rate: bool = False) -> Any:
        d, f = divmod(tdb_s, DAY_S)
        if rate:
            p, v = seg.compute_and_differentiate(J2000_JD + d, f / DAY_S)
            return np.asarray(p), np.asarray(v) / DAY_S
        return np.asarray(seg.compute(J2000_JD + d, f / DAY_S))

    def moon(self, t: float) -> Tuple[F, F]:
        pm, vm = self._at(self.k[3, 301], self.t0 + t, True)
        pe, ve = self._at(self.k[3, 399], self.t0 + t, True)
        return pm - pe, vm - ve

    def sun(self, t: float) -> F:
        s: F = self._at(self.k[0, 10], self.t0 + self.tau + t) - self._at(self.k[0, 3], self.t0 + self.tau + t)
        return s - self._at(self.k[3, 399], self.t0 + t)

    def close(self) -> None:
        self.k.close()


def lit_margin(r: F, sun: F, moon: F) -> float:
    """The smaller angle by which the Sun's disc clears the Earth's and the Moon's, rad."""
    s = sun - r
    a = math.asin(R_SUN_KM / np.linalg.norm(s))
    out = []
    for body, radius in ((np.zeros(3), R_EARTH_KM), (moon, R_MOON_KM)):
        d = body - r
        b = math.asin(radius / np.linalg.norm(d))
        c = math.atan2(np.linalg.norm(np.cross(s, d)), s @ d)
        out.append(c - a - b)
    return min(out)


def direction(alpha_deg: float, beta_deg: float) -> F:
    """The arc table's unit direction ``(cos a cos b, sin a cos b, sin b)``."""
    a, b = math.radians(alpha_deg), math.radians(beta_deg)
    return np.array([math.cos(a) * math.cos(b), math.sin(a) * math.cos(b), math.sin(b)])


def flight(sky: Sky, y0: Sequence[float], rows: Sequence[Sequence[float]], thrust_n: float, isp_s: float,
           rtol: float = 1e-12) -> Tuple[F, List[Any]]:
    """The arcs ``rows`` (duration_days, alpha_deg, beta_deg, throttle) flown from ``y0`` (r km,
    v km/s, m kg) at ``t = 0``; returns the end state and one dense solution per arc."""
    from scipy import integrate

    c_m_s = isp_s * G0_M_S2
    t, y = 0.0, np.array(y0, dtype=float)
    sols = []
    for dur_d, al, be, thr in rows:
        u = thr * direction(al, be)

        def rhs(s: float, x: F, u: F = u, thr: float = thr) -> F:
            r, v, m = x[:3], x[3:6], x[6]
            acc = -GM_EARTH * r / np.linalg.norm(r) ** 3
            for mu, p in ((GM_SUN, sky.sun(s)), (GM_MOON, sky.moon(s)[0])):
                d = r - p
                acc = acc - mu * (d / np.linalg.norm(d) ** 3 + p / np.linalg.norm(p) ** 3)
            acc = acc + 1e-3 * thrust_n / m * u
            return np.concatenate([v, acc, [-thrust_n * thr / c_m_s]])

        sol = integrate.solve_ivp(rhs, (t, t + dur_d * DAY_S), y, method="DOP853", rtol=rtol,
                                  atol=[1e-6] * 3 + [1e-12] * 3 + [1e-12], dense_output=True)
        assert sol.success, sol.message
        sols.append(sol)
        t, y = t + dur_d * DAY_S, sol.y[:, -1]
    return y, sols


def elements(rho: F, w: F, mu: float = GM_MOON) -> Tuple[float, float, float]:
    """Distance, radial speed and osculating eccentricity of a relative state (two-body)."""
    r = float(np.linalg.norm(rho))
    e = np.cross(w, np.cross(rho, w)) / mu - rho / r
    return r, float(rho @ w) / r, float(np.linalg.norm(e))
