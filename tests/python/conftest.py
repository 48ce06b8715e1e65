"""Shared fixtures of the moonhop Python tests.

`spec` re-implements, from SPEC §1-2 alone, the few formulas the tests compare against (the
Moon's ephemeris, the departure state and its latitude derivative, the Jacobi integral), so
that the expected values do not come from the code under test.
"""

from __future__ import annotations

import math
from typing import Dict, Union

import numpy as np
import pytest

# SPEC §1 constants (km, s).
MU_EARTH = 398600.4418
MU_MOON = 4902.800066
MU_SUN = 1.32712440018e11
A_SUN = 149597870.7
A_MOON = 384400.0
DAY_S = 86400.0
W_SUN = math.sqrt((MU_SUN + MU_EARTH) / A_SUN**3)
W_MOON = math.sqrt((MU_EARTH + MU_MOON) / A_MOON**3)

Transfer = Dict[str, Union[float, str]]

#: Transfers solved independently with heyoka (Taylor integrator, tol 1e-15): propagating
#: their (lat, TOF) lands on the Moon. (a): 0 revolutions, apogee ~1.6 million km;
#: (b): three perigee passes near 10,600 km.
TRANSFERS: Dict[str, Transfer] = {
    "a": dict(vinf_kms=1.2, theta0_deg=60.0, departure="o",
              lat_deg=-18.971629169184, tof_days=81.058874902232),
    "b": dict(vinf_kms=1.2, theta0_deg=60.0, departure="i",
              lat_deg=-33.085975799239, tof_days=78.923854927461),
}


class Spec:
    """Formulas of SPEC §1-2, written out independently of moonhop."""

    mu_earth = MU_EARTH
    mu_sun = MU_SUN
    a_sun = A_SUN
    a_moon = A_MOON
    day_s = DAY_S
    w_sun = W_SUN
    w_moon = W_MOON

    @staticmethod
    def moon_eci(theta0_deg: float, t_days: np.ndarray) -> np.ndarray:
        """The Moon's eci state (km, km/s), shape (n, 4)."""
        ang = math.radians(theta0_deg) + W_MOON * np.asarray(t_days, dtype=float) * DAY_S
        return np.stack([A_MOON * np.cos(ang), A_MOON * np.sin(ang),
                         -W_MOON * A_MOON * np.sin(ang), W_MOON * A_MOON * np.cos(ang)], axis=-1)

    @staticmethod
    def _basis(theta0_deg: float):
        th = math.radians(theta0_deg)
        rhat = np.array([math.cos(th), math.sin(th)])
        vhat = np.array([-math.sin(th), math.cos(th)])
        return rhat, vhat

    @staticmethod
    def departure_eci(vinf_kms: float, theta0_deg: float, departure: str, lat_deg: float) -> np.ndarray:
        """r0 = rM(0), v0 = vM(0) + vinf [cos(lat) sin(lon) Rhat + sin(lat) Vhat]."""
        rhat, vhat = Spec._basis(theta0_deg)
        sin_lon = 1.0 if departure == "o" else -1.0
        lat = math.radians(lat_deg)
        m = Spec.moon_eci(theta0_deg, np.array(0.0))
        v = m[2:] + vinf_kms * (math.cos(lat) * sin_lon * rhat + math.sin(lat) * vhat)
        return np.concatenate([m[:2], v])

    @staticmethod
    def ddeparture_dlat_deg(vinf_kms: float, theta0_deg: float, departure: str, lat_deg: float) -> np.ndarray:
        """d(departure eci state)/d(lat_deg), per degree."""
        rhat, vhat = Spec._basis(theta0_deg)
        sin_lon = 1.0 if departure == "o" else -1.0
        lat = math.radians(lat_deg)
        dv = vinf_kms * (-math.sin(lat) * sin_lon * rhat + math.cos(lat) * vhat) * math.pi / 180.0
        return np.concatenate([[0.0, 0.0], dv])

    @staticmethod
    def jacobi_se_rot(s: np.ndarray) -> np.ndarray:
        """C = wS^2 (x^2+y^2) + 2 muE/r + 2 muS/|r - rS| + 2 muS x/aS^2 - (x'^2+y'^2), se-rot."""
        s = np.atleast_2d(s)
        x, y, vx, vy = s[:, 0], s[:, 1], s[:, 2], s[:, 3]
        r = np.hypot(x, y)
        d = np.hypot(x + A_SUN, y)
        return (W_SUN**2 * r * r + 2.0 * MU_EARTH / r + 2.0 * MU_SUN / d
                + 2.0 * MU_SUN * x / A_SUN**2 - (vx * vx + vy * vy))


@pytest.fixture(scope="session")
def spec() -> type:
    return Spec


@pytest.fixture(params=sorted(TRANSFERS), ids=lambda k: f"transfer_{k}")
def transfer(request: pytest.FixtureRequest) -> Transfer:
    return dict(TRANSFERS[request.param])


@pytest.fixture
def transfer_a() -> Transfer:
    return dict(TRANSFERS["a"])
