"""Patched-conic lunar flybys (planar), SPEC §5.

v-infinity vectors are given in the Moon's local (Rhat, Vhat) basis, km/s, as arrays of shape
``(2,)`` or ``(n, 2)``; every function is vectorised over the leading axis.

- Max bend for periapsis radius ``rp``: ``delta_max = 2 asin(1 / (1 + rp v^2 / muM))``.
- Required periapsis radius for a bend ``delta``: ``rp = muM / v^2 (1 / sin(delta / 2) - 1)``.
- Powered flyby (impulse at periapsis): ``dv = |sqrt(vout^2 + 2 muM/rp) - sqrt(vin^2 + 2 muM/rp)|``
  with ``rp`` solving ``asin(1/e_in) + asin(1/e_out) = delta``, ``e = 1 + rp v^2 / muM``.

Every formula is computed in Rust (``moonhop_chains::flyby``); this module checks and converts.
"""

from __future__ import annotations

from typing import Union

import numpy as np
import numpy.typing as npt
import polars as pl

from . import _moonhop
from ._checks import real
from ._moonhop import InvalidInputError, constants

__all__ = ["bend_rad", "check", "max_bend_rad", "powered_dv"]

_C = constants()
MU_MOON_KM3_S2: float = _C["mu_moon_km3_s2"]
R_MOON_KM: float = _C["r_moon_km"]

Vectors = Union[npt.ArrayLike, "npt.NDArray[np.float64]"]


def bend_rad(a: "npt.NDArray[np.float64]", b: "npt.NDArray[np.float64]") -> "npt.NDArray[np.float64]":
    """Angle (rad) between v-infinity vectors ``a`` and ``b`` (shape (..., 2), broadcast, not
    checked): ``|atan2(a x b, a . b)|`` in Rust (``moonhop_chains::flyby::bend_rad``)."""
    a2, b2 = np.broadcast_arrays(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    shape = a2.shape[:-1]
    out = _moonhop.bend(np.ascontiguousarray(a2.reshape(-1, 2)), np.ascontiguousarray(b2.reshape(-1, 2)))
    return np.asarray(out).reshape(shape)


def max_bend_rad(vinf_kms: "npt.ArrayLike", min_alt_km: float) -> "npt.NDArray[np.float64]":
    """Largest bend (rad) of a flyby at speed ``vinf_kms`` (km/s) with periapsis altitude
    ``min_alt_km`` (km): ``2 asin(1 / (1 + rp v^2 / muM))`` (not checked)."""
    v = np.asarray(vinf_kms, dtype=np.float64)
    out = np.asarray(_moonhop.max_bend(np.ascontiguousarray(v.reshape(-1)), float(min_alt_km)))
    return out.reshape(v.shape)


def capture_dv(vinf_kms: "npt.ArrayLike", peri_alt_km: float, apo_alt_km: float) -> "npt.NDArray[np.float64]":
    """Burn (km/s) at periapsis from a hyperbola of excess speed ``vinf_kms`` (km/s) into the
    lunar orbit of periapsis and apoapsis altitudes ``peri_alt_km``, ``apo_alt_km`` (km above
    the Moon's mean radius): ``sqrt(v^2 + 2 muM/rp) - sqrt(muM (2/rp - 2/(rp + ra)))`` (SPEC §5)."""
    v = np.asarray(vinf_kms, dtype=np.float64)
    out = np.asarray(_moonhop.capture_dv(np.ascontiguousarray(v.reshape(-1)), float(peri_alt_km), float(apo_alt_km)))
    return out.reshape(v.shape)


def _vectors(name: str, v: Vectors) -> "npt.NDArray[np.float64]":
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InvalidInputError(f"invalid {name}: not numeric ({e})") from None
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 2:
        raise InvalidInputError(f"invalid {name}: expected shape (2,) or (n, 2), got {np.shape(v)}")
    if not np.all(np.isfinite(a)):
        raise InvalidInputError(f"invalid {name}: values must be finite")
    return a


def _pair(vinf_in: Vectors, vinf_out: Vectors, min_alt_km: float, vinf_tol_kms: float = 1e-3):  # type: ignore[no-untyped-def]
    a = _vectors("vinf_in", vinf_in)
    b = _vectors("vinf_out", vinf_out)
    if a.shape[0] != b.shape[0] and 1 not in (a.shape[0], b.shape[0]):
        raise InvalidInputError(f"invalid vinf_out: {b.shape[0]} vectors for {a.shape[0]} vinf_in vectors")
    a, b = np.broadcast_arrays(a, b)
    min_alt_km, vinf_tol_kms = real("min_alt_km", min_alt_km), real("vinf_tol_kms", vinf_tol_kms)
    if not (np.isfinite(min_alt_km) and min_alt_km >= 0.0):
        raise InvalidInputError(f"invalid min_alt_km = {min_alt_km}: must be finite and >= 0")
    if np.any(np.hypot(a[:, 0], a[:, 1]) <= 0.0) or np.any(np.hypot(b[:, 0], b[:, 1]) <= 0.0):
        raise InvalidInputError("invalid v-infinity: magnitudes must be positive")
    if not (np.isfinite(vinf_tol_kms) and vinf_tol_kms >= 0.0):
        raise InvalidInputError(f"invalid vinf_tol_kms = {vinf_tol_kms}: must be finite and >= 0")
    return a, b, _moonhop.flybys(np.ascontiguousarray(a), np.ascontiguousarray(b), float(min_alt_km),
                                 float(vinf_tol_kms))


def check(vinf_in: Vectors, vinf_out: Vectors, min_alt_km: float = 100.0, vinf_tol_kms: float = 1e-3) -> pl.DataFrame:
    """Check ballistic flybys between incoming and outgoing v-infinity vectors (km/s).

    Returns one row per pair: ``mismatch_kms`` (|v_out| - |v_in|, km/s), ``bend_deg`` (angle
    between the vectors), ``max_bend_deg`` (at periapsis altitude ``min_alt_km``, km, for the
    mean speed), ``rp_km`` and ``alt_km`` (periapsis radius and altitude that give the bend at
    the mean speed; inf for no bend) and ``feasible`` (speeds agree within ``vinf_tol_kms`` and
    the bend is reachable without going below ``min_alt_km``).
    """
    _, _, f = _pair(vinf_in, vinf_out, min_alt_km, vinf_tol_kms)
    rp = np.asarray(f["rp_mean_km"])
    return pl.DataFrame(
        {
            "mismatch_kms": f["mismatch_kms"],
            "bend_deg": np.degrees(f["bend_rad"]),
            "max_bend_deg": np.degrees(f["max_bend_mean_rad"]),
            "rp_km": rp,
            "alt_km": rp - R_MOON_KM,
            "feasible": np.asarray(f["ballistic"], dtype=bool),
        }
    )


def powered_dv(vinf_in: Vectors, vinf_out: Vectors, min_alt_km: float = 100.0) -> "npt.NDArray[np.float64]":
    """Impulse at periapsis (km/s) that turns ``vinf_in`` into ``vinf_out`` (km/s vectors).

    The periapsis radius solves ``asin(1/e_in) + asin(1/e_out) = bend`` (Brent on ``ln rp``,
    in Rust); where it would lie below ``min_alt_km`` (km) the flyby cannot bend that far and
    the result is ``nan``. For no bend the periapsis is at infinity and
    ``dv = | |v_out| - |v_in| |``.
    """
    out: "npt.NDArray[np.float64]" = np.asarray(_pair(vinf_in, vinf_out, min_alt_km)[2]["dv_kms"])
    return out
