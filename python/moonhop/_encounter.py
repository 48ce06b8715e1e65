"""A lunar encounter where a chain starts (:class:`Encounter`, re-exported by
:mod:`moonhop.chains`): the Moon's solar phase, the incoming v-infinity, the chain's clock and,
for a real date, the kernel. Below both :mod:`moonhop.chains`, which searches from one, and
:mod:`moonhop.ephemeris`, whose first flybys end in one.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace
from typing import Any, Mapping, Optional, Tuple, Union

import numpy as np

from ._checks import real
from ._moonhop import InvalidInputError
from ._transfer import Transfer, arrival_phase_deg, vinf_local
from .dates import _date_text, phase_at

__all__ = ["Encounter"]


@dataclass(frozen=True)
class Encounter:
    """A lunar encounter where a chain starts.

    ``theta_deg``: the Moon's solar phase angle at the encounter (deg). ``vinf_local_kms``: the
    incoming v-infinity in the Moon's (Rhat, Vhat) basis (km/s), whose flyby the first leg must
    satisfy; or, without it, ``vinf_kms`` alone: a departure of that speed in any direction (a
    spacecraft released at the Moon). ``epoch_days``: time of the encounter on the chain's clock.
    ``date``: the real date of epoch 0 (ISO 8601 UTC, set by :meth:`at_date`), and the kernel
    ``ephemeris`` it was read from (None: the default one); a search from an encounter with a
    date flies its candidates in DE421 (see :func:`search`). ``release``: the release whose first
    lunar flyby this encounter is (its TDB seconds, geocentric ICRF state and the days searched
    for the flyby, set by :meth:`moonhop.ephemeris.FirstFlyby.encounter`): the flights then start at the release
    state, with a correction manoeuvre there.
    """

    theta_deg: float
    vinf_kms: Optional[float] = None
    vinf_local_kms: Optional[Tuple[float, float]] = None
    epoch_days: float = 0.0
    date: Optional[str] = None
    ephemeris: Optional[str] = None
    release: Optional[Tuple[float, Tuple[float, ...], float]] = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "theta_deg", real("theta_deg", self.theta_deg))
        object.__setattr__(self, "epoch_days", real("epoch_days", self.epoch_days))
        if self.vinf_kms is not None:
            object.__setattr__(self, "vinf_kms", real("vinf_kms", self.vinf_kms))
        if self.vinf_local_kms is not None:
            vec = tuple(real("vinf_local_kms", x) for x in np.ravel(np.asarray(self.vinf_local_kms, dtype=object)))
            object.__setattr__(self, "vinf_local_kms", vec)
        if not math.isfinite(self.theta_deg):
            raise InvalidInputError(f"invalid theta_deg = {self.theta_deg}: must be finite")
        if not math.isfinite(self.epoch_days):
            raise InvalidInputError(f"invalid epoch_days = {self.epoch_days}: must be finite")
        if self.vinf_local_kms is not None:
            v = np.asarray(self.vinf_local_kms, dtype=np.float64)
            if v.shape != (2,) or not np.all(np.isfinite(v)) or np.hypot(*v) <= 0:
                raise InvalidInputError(f"invalid vinf_local_kms = {self.vinf_local_kms!r}: expected 2 finite numbers, not both 0")
            mag = float(np.hypot(*v))
            if self.vinf_kms is not None and abs(mag - self.vinf_kms) > 1e-9 * max(1.0, mag):
                raise InvalidInputError(f"vinf_kms = {self.vinf_kms} disagrees with |vinf_local_kms| = {mag}")
            object.__setattr__(self, "vinf_kms", mag)
        elif self.vinf_kms is None or not (math.isfinite(self.vinf_kms) and self.vinf_kms > 0):
            raise InvalidInputError(f"invalid vinf_kms = {self.vinf_kms}: an encounter needs a positive v-infinity or a vector")

    @classmethod
    def at_epoch(cls, epoch_days: float, theta_at_zero_deg: float, vinf_kms: Optional[float] = None,
                 vinf_local_kms: Optional[Tuple[float, float]] = None) -> "Encounter":
        """The encounter at ``epoch_days`` (days) on a clock where the Moon's solar phase was
        ``theta_at_zero_deg`` (deg) at epoch 0: ``theta = theta_at_zero + (wM - wS) epoch``."""
        if not (math.isfinite(epoch_days) and math.isfinite(theta_at_zero_deg)):
            raise InvalidInputError(f"invalid epoch_days/theta_at_zero_deg = {epoch_days}/{theta_at_zero_deg}: must be finite")
        theta = float(arrival_phase_deg(theta_at_zero_deg, epoch_days))
        return cls(theta_deg=theta, vinf_kms=vinf_kms, vinf_local_kms=vinf_local_kms, epoch_days=epoch_days)

    @classmethod
    def at_date(cls, date: Any, vinf_kms: Optional[float] = None,
                vinf_local_kms: Optional[Tuple[float, float]] = None, ephemeris: Optional[str] = None) -> "Encounter":
        """The encounter at a real date (ISO 8601 UTC string or datetime, see
        :mod:`moonhop.dates`): its phase is the DE421 solar phase there, its epoch 0."""
        theta = phase_at(date, ephemeris=ephemeris)
        if not isinstance(theta, float):
            raise InvalidInputError(f"invalid date {date!r}: expected one date, not a sequence of them")
        enc = cls.at_epoch(0.0, theta, vinf_kms=vinf_kms, vinf_local_kms=vinf_local_kms)
        return replace(enc, date=_date_text("date", date), ephemeris=None if ephemeris is None else os.fspath(ephemeris))

    @classmethod
    def after(cls, leg: Union[Transfer, Mapping[str, Any]], epoch_days: float = 0.0) -> "Encounter":
        """The arrival encounter of a leg (its arrival phase and v-infinity vector)."""
        t = leg if isinstance(leg, Transfer) else Transfer.from_row(leg)
        v = vinf_local(t.vinf_f_kms, t.lat_f_deg, t.arrival)[0]
        return cls(theta_deg=float(t.theta_f_deg), vinf_local_kms=(float(v[0]), float(v[1])),
                   epoch_days=epoch_days + t.tof_days)


# Its public name in pickles and reprs, where it was defined before.
Encounter.__module__ = "moonhop.chains"
