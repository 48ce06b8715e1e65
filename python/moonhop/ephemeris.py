"""Table legs flown in the real ephemeris: DE421, 3-D, Earth, Moon and Sun point masses (SPEC §8).

A leg of the tables lives in the idealised model (circular coplanar Moon and Sun). At a date
whose solar phase is the leg's ``theta0_deg``, :func:`reconverge` starts from the table's
``(lat0, TOF)`` with ``beta = 0`` and corrects ``(lat0, beta, TOF)`` until the leg, flown in
DE421 with a massless Moon, meets the real Moon (miss below ``miss_tol_km``, 1e-4 km by
default). The corrector is a trust-region Newton; where it fails or lands on another family it
continues the leg from the model (laid on the real Moon's orbital plane at the date) to DE421
in a homotopy parameter. All of it runs in Rust (``moonhop-ephem``); this module converts.

Each re-converged leg is a row: ``date`` (departure, ISO 8601 UTC), ``status``
(``converged``; ``family_changed``: converged but named differently, e.g. another arrival
subscript or revolution count; ``impact``: its perigee is inside the Earth; ``failed``),
``method`` (``direct`` or ``homotopy``) and ``homotopy_steps``, ``name`` (of the solution),
``lat0_deg``, ``beta_deg`` (out of the Moon's orbital plane), ``tof_days``, ``miss_km``, the
departure state ``r0_km``, ``v0_kms`` (geocentric ICRF), the arrival excess velocity
``vinf_f_icrf_kms`` (ICRF), ``vinf_f_kms``, ``lat_f_deg``, ``beta_f_deg``, ``arrival``,
``min_perigee_km``, ``iterations``, and the changes from the table ``d_lat0_deg``,
``d_tof_days``, ``d_vinf_f_kms``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, List, Mapping, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt
import polars as pl

from . import _moonhop
from ._moonhop import InvalidInputError
from .dates import DateLike, _date_text, _open_ephemeris

__all__ = ["EphemerisLeg", "reconverge", "reconverge_many", "states", "LEG_FIELDS"]

PathLike = Union[str, "os.PathLike[str]"]

#: The table columns a leg is read from.
LEG_FIELDS = ("name", "vinf_kms", "departure", "theta0_deg", "lat0_deg", "tof_days", "vinf_f_kms")

_VECTORS = ("r0_km", "v0_kms", "vinf_f_icrf_kms")


def _field(leg: Any, key: str) -> Any:
    if isinstance(leg, Mapping):
        if key not in leg:
            raise InvalidInputError(f"invalid leg: no {key!r} (expected a Transfer or a table row with {', '.join(LEG_FIELDS)})")
        return leg[key]
    if not hasattr(leg, key):
        raise InvalidInputError(f"invalid leg {leg!r}: expected a Transfer or a table row with {', '.join(LEG_FIELDS)}")
    return getattr(leg, key)


@dataclass(frozen=True)
class EphemerisLeg:
    """One table leg re-converged in DE421 (see the module's docstring for the fields)."""

    date: str
    status: str
    method: str
    homotopy_steps: int
    name: str
    lat0_deg: float
    beta_deg: float
    tof_days: float
    miss_km: float
    r0_km: npt.NDArray[np.float64]
    v0_kms: npt.NDArray[np.float64]
    vinf_f_icrf_kms: npt.NDArray[np.float64]
    vinf_f_kms: float
    lat_f_deg: float
    beta_f_deg: float
    arrival: str
    min_perigee_km: float
    iterations: int
    d_lat0_deg: float
    d_tof_days: float
    d_vinf_f_kms: float
    ephemeris: Optional[str] = None

    @property
    def converged(self) -> bool:
        """True when it met the real Moon in the same family, above the Earth's surface."""
        return self.status == "converged"

    def states(self, n_points: int = 500) -> pl.DataFrame:
        """The trajectory in DE421 (massless Moon) at ``n_points`` evenly spaced times:
        ``t_days`` from departure, the geocentric ICRF state (``x_km`` ... ``vz_kms``) and the
        Moon's (``moon_x_km`` ...)."""
        return states(self.date, self.r0_km, self.v0_kms, np.linspace(0.0, self.tof_days, n_points), ephemeris=self.ephemeris)


def _columns(legs: Sequence[Any]) -> List[List[Any]]:
    return [[_field(leg, k) for leg in legs] for k in LEG_FIELDS]


def reconverge_many(legs: Union[pl.DataFrame, Sequence[Any]], dates: Union[DateLike, Sequence[DateLike]],
                    ephemeris: Optional[PathLike] = None, miss_tol_km: Optional[float] = None) -> pl.DataFrame:
    """Table legs (a DataFrame of table rows, or a sequence of Transfers / rows) re-converged
    in DE421, leg ``k`` departing at ``dates[k]`` (or all at one date), in parallel: one row
    per leg (see the module's docstring); ``r0_km``, ``v0_kms``, ``vinf_f_icrf_kms`` are
    3-element lists. Raises :class:`moonhop.InvalidInputError` for bad input, including a date
    whose solar phase is more than 2 deg from its leg's ``theta0_deg`` (take the family's leg
    at the date's phase: ``db.transfer(name, vinf, moonhop.phase_at(date))``)."""
    rows = legs.to_dicts() if isinstance(legs, pl.DataFrame) else list(legs)
    if isinstance(dates, (list, tuple, np.ndarray, pl.Series)):
        texts = [_date_text("date", d) for d in dates]
        if len(texts) != len(rows):
            raise InvalidInputError(f"dates has {len(texts)} entries, expected {len(rows)} (one per leg)")
    else:
        texts = [_date_text("date", dates)] * len(rows)
    eph = _open_ephemeris(ephemeris)
    name, vinf, dep, th, lat, tof, vf = _columns(rows)
    try:
        cols = _moonhop.ephemeris_legs(eph, texts, [str(n) for n in name], [float(v) for v in vinf], [str(d) for d in dep],
                                       [float(x) for x in th], [float(x) for x in lat], [float(x) for x in tof], [float(x) for x in vf],
                                       miss_tol_km=miss_tol_km)
    except (TypeError, ValueError) as e:
        raise InvalidInputError(f"invalid leg: {e}") from None
    out = {k: (v.tolist() if k in _VECTORS else v) for k, v in cols.items()}
    return pl.DataFrame(out)


def reconverge(leg: Any, date: DateLike, ephemeris: Optional[PathLike] = None, miss_tol_km: Optional[float] = None) -> EphemerisLeg:
    """One table leg (a :class:`moonhop.Transfer` or a table row) re-converged in DE421 at
    ``date`` (its solar phase must be within 2 deg of the leg's ``theta0_deg``); see
    :func:`reconverge_many`."""
    row = reconverge_many([leg], [date], ephemeris=ephemeris, miss_tol_km=miss_tol_km).row(0, named=True)
    for k in _VECTORS:
        row[k] = np.asarray(row[k], dtype=np.float64)
    p = None if ephemeris is None else os.fspath(ephemeris)
    return EphemerisLeg(ephemeris=p, **row)


def states(date: DateLike, r0_km: Any, v0_kms: Any, t_days: Any, moon_gravity: bool = False,
           ephemeris: Optional[PathLike] = None) -> pl.DataFrame:
    """The trajectory from ``r0_km``, ``v0_kms`` (geocentric ICRF, at ``date``) in the DE421
    force model of SPEC §8 (Earth, Sun and, with ``moon_gravity``, the Moon as point masses),
    at the times ``t_days`` (days from ``date``, ascending, >= 0): ``t_days``, ``x_km``,
    ``y_km``, ``z_km``, ``vx_kms``, ``vy_kms``, ``vz_kms`` and the Moon's state (``moon_x_km`` ...)."""
    t = np.asarray(t_days, dtype=np.float64).ravel()
    r0, v0 = (np.asarray(x, dtype=np.float64).ravel() for x in (r0_km, v0_kms))
    if r0.shape != (3,) or v0.shape != (3,):
        raise InvalidInputError(f"invalid r0_km/v0_kms of shapes {r0.shape}/{v0.shape}: expected 3 components each")
    eph = _open_ephemeris(ephemeris)
    y, m = _moonhop.ephemeris_states(eph, _date_text("date", date), r0.tolist(), v0.tolist(), (t * 86_400.0).tolist(), moon_gravity)
    keys = ("x_km", "y_km", "z_km", "vx_kms", "vy_kms", "vz_kms")
    cols = {"t_days": t} | {k: y[:, i] for i, k in enumerate(keys)} | {"moon_" + k: m[:, i] for i, k in enumerate(keys)}
    return pl.DataFrame(cols)
