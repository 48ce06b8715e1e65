"""One exact transfer (:class:`Transfer`) and the v-infinity vectors and phases of legs:
the Moon's local basis (SPEC §2) and the arrival phase (SPEC §5).

Below :mod:`moonhop.database` and :mod:`moonhop.chains`, which both use it: it imports no other
module of the package but the compiled one and :mod:`moonhop._propagate`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, Mapping, Optional, Tuple

import numpy as np
import numpy.typing as npt
import polars as pl

from . import _moonhop
from ._moonhop import InvalidInputError
from ._propagate import propagate

__all__ = ["PHASE_RATE_DEG_DAY", "Transfer", "arrival_phase_deg", "vinf_local"]

_C = _moonhop.constants()
#: Rate of the Moon's solar phase angle, deg/day (wM - wS).
PHASE_RATE_DEG_DAY: float = math.degrees(_C["w_moon_rad_s"] - _C["w_sun_rad_s"]) * _C["seconds_per_day"]



def vinf_local(vinf_kms: Any, lat_deg: Any, subscript: Any) -> npt.NDArray[np.float64]:
    """v-infinity vectors in the Moon's local (Rhat, Vhat) basis, km/s, shape (n, 2) (SPEC §2):
    ``v [cos(lat) sin(lon), sin(lat)]`` with lon = +90 deg for ``o`` and -90 deg for ``i``."""
    v = np.atleast_1d(np.asarray(vinf_kms, dtype=np.float64))
    lat = np.radians(np.atleast_1d(np.asarray(lat_deg, dtype=np.float64)))
    sub = np.atleast_1d(np.asarray(subscript))
    s = np.where(sub == "o", 1.0, -1.0)
    out: npt.NDArray[np.float64] = np.stack([v * np.cos(lat) * s, v * np.sin(lat)], axis=-1)
    return out


def arrival_phase_deg(theta0_deg: Any, tof_days: Any) -> Any:
    """Solar phase angle of the Moon after ``tof_days`` (SPEC §5), deg in [0, 360)."""
    return (np.asarray(theta0_deg) + PHASE_RATE_DEG_DAY * np.asarray(tof_days)) % 360.0


def _local_to_eci(phase_rad: float, v: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """(Rhat, Vhat) components to ``eci`` at a Moon angle ``phase_rad`` in that frame."""
    c, s = math.cos(phase_rad), math.sin(phase_rad)
    return np.array([v[0] * c - v[1] * s, v[0] * s + v[1] * c])


@dataclass(frozen=True)
class Transfer:
    """One exact Moon-to-Moon transfer (a database row, or re-corrected at any theta0).

    Angles in degrees, v-infinity in km/s, times in days, distances in km. ``status`` is the
    corrector's outcome (``converged`` for a solution). The v-infinity vectors are in the Moon's
    local (Rhat, Vhat) basis at departure and arrival (:attr:`vinf_out_local_kms`,
    :attr:`vinf_in_local_kms`) and in the leg's ``eci`` frame (:attr:`vinf_out_eci_kms`,
    :attr:`vinf_in_eci_kms`).
    """

    name: str
    vinf_kms: float
    theta0_deg: float
    departure: str
    lat0_deg: float
    tof_days: float
    vinf_f_kms: float
    arrival: str
    lat_f_deg: float
    theta_f_deg: float
    miss_km: float = float("nan")
    perigee_km: float = float("nan")
    apogee_km: float = float("nan")
    jacobi: float = float("nan")
    revs: int = 0
    rev_days: Tuple[float, ...] = ()
    status: str = "converged"
    iterations: int = 0
    branch_id: int = 0
    extra: Dict[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> "Transfer":
        """A transfer from a row (dict of database columns)."""
        known = {k: row[k] for k in cls.__dataclass_fields__ if k in row and k != "extra"}
        if "rev_days" in known:
            known["rev_days"] = tuple(known["rev_days"] or ())
        missing = [k for k in ("name", "vinf_kms", "theta0_deg", "departure", "lat0_deg", "tof_days") if k not in row]
        if missing:
            raise InvalidInputError(f"invalid transfer row: missing {', '.join(missing)}")
        for k in ("vinf_f_kms", "lat_f_deg", "theta_f_deg"):
            known.setdefault(k, float("nan"))
        known.setdefault("arrival", "")
        for k in ("revs", "iterations", "branch_id"):
            if k in known:
                known[k] = int(known[k])
        return cls(**known, extra={k: v for k, v in row.items() if k not in cls.__dataclass_fields__})

    @property
    def converged(self) -> bool:
        """True for a solution (status ``converged``)."""
        return self.status == "converged"

    @property
    def vinf_out_local_kms(self) -> npt.NDArray[np.float64]:
        """Departure v-infinity in the Moon's (Rhat, Vhat) basis, km/s, shape (2,)."""
        out: npt.NDArray[np.float64] = vinf_local(self.vinf_kms, self.lat0_deg, self.departure)[0]
        return out

    @property
    def vinf_in_local_kms(self) -> npt.NDArray[np.float64]:
        """Arrival v-infinity in the Moon's (Rhat, Vhat) basis at arrival, km/s, shape (2,)."""
        out: npt.NDArray[np.float64] = vinf_local(self.vinf_f_kms, self.lat_f_deg, self.arrival)[0]
        return out

    @property
    def vinf_out_eci_kms(self) -> npt.NDArray[np.float64]:
        """Departure v-infinity in the leg's ``eci`` frame (Sun on -x at departure), km/s."""
        return _local_to_eci(math.radians(self.theta0_deg), self.vinf_out_local_kms)

    @property
    def vinf_in_eci_kms(self) -> npt.NDArray[np.float64]:
        """Arrival v-infinity in the leg's ``eci`` frame, km/s."""
        phase = math.radians(self.theta0_deg) + _C["w_moon_rad_s"] * self.tof_days * _C["seconds_per_day"]
        return _local_to_eci(phase, self.vinf_in_local_kms)

    def propagate(self, n_points: int = 500, frame: str = "eci", rtol: Optional[float] = None) -> pl.DataFrame:
        """Sample the trajectory: ``n_points`` from departure to arrival in ``frame`` (``eci``,
        ``se-rot`` or ``moon-rot``); columns ``t_days``, ``x_km``, ``y_km``, ``vx_kms``,
        ``vy_kms`` (see :func:`moonhop.propagate`)."""
        return propagate(self.vinf_kms, self.theta0_deg, self.departure, self.lat0_deg, self.tof_days,
                         n_points=n_points, frame=frame, rtol=rtol)

    def to_dict(self) -> Dict[str, Any]:
        """The transfer as a dict of database columns."""
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "extra"}
        d["rev_days"] = list(self.rev_days)
        return d


# Its public name in pickles and reprs (moonhop.database.Transfer, its former one, still resolves).
Transfer.__module__ = "moonhop"
