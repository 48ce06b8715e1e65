"""One departure propagated and sampled (:func:`propagate`), many to their final states
(:func:`propagate_final`), every transfer of one geometry (:func:`solve`): the package's
functions over the compiled propagator, exported by :mod:`moonhop`. Imports no other module of
the package but the compiled one and :mod:`moonhop._checks`, so that the modules that
propagate (``_transfer``, ``chains``, ``plot``) need not import the package itself."""

from __future__ import annotations

from typing import Any, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt
import polars as pl

from . import _moonhop
from ._checks import real, switch, text, whole
from ._moonhop import InvalidInputError

__all__ = ["ArrayLike", "propagate", "propagate_final", "solve"]

#: A latitude or TOF argument of :func:`propagate_final`: one number for every entry, or one per
#: entry (list, tuple or 1-D array).
ArrayLike = Union[float, int, Sequence[float], npt.NDArray[np.floating]]


def propagate(
    vinf_kms: float,
    theta0_deg: float,
    departure: str,
    lat_deg: float,
    tof_days: float,
    n_points: int = 200,
    frame: str = "eci",
    stm: bool = False,
    rtol: Optional[float] = None,
) -> pl.DataFrame:
    """Propagate one departure from the Moon and sample the trajectory.

    Args:
        vinf_kms: hyperbolic excess speed at departure, km/s (> 0).
        theta0_deg: solar phase angle of the Moon at departure, degrees.
        departure: ``"i"`` (inward, lon = -90 deg) or ``"o"`` (outward, lon = +90 deg).
        lat_deg: latitude on the v-infinity globe, degrees, in [-90, 90].
        tof_days: time of flight, days, in (0, 12427.57] (2^30 s, the longest propagation of
            the model, ``moonhop_core::propagate::MAX_TOF_S``).
        n_points: number of samples, equally spaced from 0 to ``tof_days`` inclusive,
            in [2, 1_000_000].
        frame: ``"eci"``, ``"se-rot"`` or ``"moon-rot"``.
        stm: also return the state transition matrix of the ``eci`` state from departure to
            each sample (needs ``frame="eci"``).
        rtol: relative tolerance of the integrator (default 1e-12), in (0, 1).

    Returns:
        One row per sample: ``t_days`` (days), ``x_km``, ``y_km`` (km), ``vx_kms``, ``vy_kms``
        (km/s) in ``frame``; with ``stm=True`` also ``stm_00`` .. ``stm_33``, where ``stm_ij``
        is d(state_i at t)/d(state_j at 0) for the ``eci`` state (x_km, y_km, vx_kms, vy_kms),
        in km/km, km/(km/s), (km/s)/km or (km/s)/(km/s). All columns Float64.

    Raises:
        InvalidInputError: an argument is not finite, out of range or unknown.
        IntegrationError: the integrator gave up (step-size underflow, step budget).
    """
    out = _moonhop.propagate(
        real("vinf_kms", vinf_kms), real("theta0_deg", theta0_deg), text("departure", departure),
        real("lat_deg", lat_deg), real("tof_days", tof_days),
        n_points=whole("n_points", n_points), frame=text("frame", frame), stm=switch("stm", stm),
        rtol=_optional(real, "rtol", rtol),
    )
    return pl.DataFrame({k: v for k, v in out.items() if isinstance(v, np.ndarray)})


def _optional(convert: Any, name: str, value: Any) -> Any:
    """``None``, or ``value`` converted (and checked) by ``convert``."""
    return None if value is None else convert(name, value)


def _column(name: str, value: ArrayLike) -> Union[float, npt.NDArray[np.float64]]:
    """Convert a scalar or a 1-D sequence to a float or a contiguous float64 array."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a number or a 1-D array of numbers: {exc}") from None
    if raw.dtype.kind not in "iuf" and raw.size > 0:
        raise InvalidInputError(f"{name} must be a number or a 1-D array of numbers, got dtype {raw.dtype}")
    arr = raw.astype(np.float64)
    if arr.ndim == 0:
        return float(arr)
    if arr.ndim != 1:
        raise InvalidInputError(f"{name} must be a number or a 1-D array, got shape {arr.shape}")
    return np.ascontiguousarray(arr)


def propagate_final(
    vinf_kms: float,
    theta0_deg: float,
    departure: str,
    lat_deg: ArrayLike,
    tof_days: ArrayLike,
    stm: bool = False,
    threads: Optional[int] = None,
    rtol: Optional[float] = None,
    simd: bool = True,
) -> pl.DataFrame:
    """Propagate many departures (one per entry) to their final state, in parallel.

    Every entry shares ``vinf_kms``, ``theta0_deg`` and ``departure``; entry k departs at
    ``lat_deg[k]`` and stops after ``tof_days[k]``. ``lat_deg`` and ``tof_days`` are numbers,
    lists or 1-D arrays of equal length; a number is used for every entry of the other.

    Args:
        vinf_kms: hyperbolic excess speed at departure, km/s (> 0).
        theta0_deg: solar phase angle of the Moon at departure, degrees.
        departure: ``"i"`` (inward) or ``"o"`` (outward).
        lat_deg: latitudes on the v-infinity globe, degrees, each in [-90, 90].
        tof_days: times of flight, days, each in (0, 12427.57] (as :func:`propagate`).
        stm: also return the state transition matrix of the ``eci`` state from departure to
            ``tof_days``.
        threads: number of worker threads (default: one per core); results do not depend on it.
        rtol: relative tolerance of the integrator (default 1e-12), in (0, 1).
        simd: without ``stm``, run the entries through the lane-parallel (SIMD) DOP853, several
            times faster per core; it agrees with the sequential integrator (``simd=False``,
            bit-for-bit the final sample of :func:`propagate`) to integration accuracy. Either
            way the result does not depend on ``threads``.

    Returns:
        One row per entry, in input order: ``lat_deg`` (degrees), ``tof_days`` (days), the
        final ``eci`` state ``x_km``, ``y_km`` (km), ``vx_kms``, ``vy_kms`` (km/s), ``miss_km``
        (distance to the Moon's centre at ``tof_days``, km), ``steps`` (Int64, accepted
        integrator steps); with ``stm=True`` also ``stm_00`` .. ``stm_33`` (as in
        :func:`propagate`).

    Raises:
        InvalidInputError: an argument is not finite, out of range, unknown, or the lengths
            differ; the message names the first bad entry.
        IntegrationError: the integration of an entry failed; the message names the first one.
    """
    out = _moonhop.propagate_final(
        real("vinf_kms", vinf_kms), real("theta0_deg", theta0_deg), text("departure", departure),
        _column("lat_deg", lat_deg), _column("tof_days", tof_days),
        stm=switch("stm", stm), threads=_optional(whole, "threads", threads),
        rtol=_optional(real, "rtol", rtol), simd=switch("simd", simd),
    )
    return pl.DataFrame(out)


def solve(
    vinf_kms: float,
    theta0_deg: float,
    departure: str,
    max_tof_days: float,
    lat_step_deg: float = 0.05,
    max_revs: Optional[int] = None,
    impact_alt_km: float = 100.0,
    keep_impacts: bool = False,
    threads: Optional[int] = None,
) -> pl.DataFrame:
    """Find every Moon-to-Moon transfer of one geometry (the "Lambert-like" query).

    Scans departure latitudes (grid ``lat_step_deg``, deg) for a departure at ``vinf_kms`` (km/s),
    solar phase ``theta0_deg`` (deg) and subscript ``departure`` ('i' or 'o'), corrects every seed
    with the 2-D differential corrector and returns each converged transfer with
    TOF <= ``max_tof_days`` (days) once, as a polars DataFrame with the database columns
    (``name``, ``revs``, ``rev_days``, ``lat0_deg``, ``tof_days``, ``vinf_f_kms``, ``arrival``,
    ``lat_f_deg``, ``theta_f_deg``, ``miss_km``, ``perigee_km``, ``apogee_km``, ...), sorted by
    TOF. Transfers whose perigee is below ``impact_alt_km`` (km) above the Earth's surface are
    dropped unless ``keep_impacts``; ``max_revs`` drops transfers with more revolutions.
    """
    d = _moonhop.solve(
        real("vinf_kms", vinf_kms),
        real("theta0_deg", theta0_deg),
        text("departure", departure),
        real("max_tof_days", max_tof_days),
        real("lat_step_deg", lat_step_deg),
        _optional(whole, "max_revs", max_revs),
        real("impact_alt_km", impact_alt_km),
        switch("keep_impacts", keep_impacts),
        _optional(whole, "threads", threads),
    )
    return pl.DataFrame(d, schema_overrides={"rev_days": pl.List(pl.Float64)})


for _f in (propagate, propagate_final, solve):
    _f.__module__ = "moonhop"
