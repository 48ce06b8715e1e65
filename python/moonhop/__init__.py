"""moonhop: solar-perturbed Moon-to-Moon transfers.

The model is the planar Sun-Earth circular restricted three-body problem in Earth-centred form,
with the Moon massless on a circular orbit (SPEC §1). A transfer leaves the Moon's centre with
hyperbolic excess speed ``vinf_kms`` in the direction given by ``departure`` (``"i"`` inward or
``"o"`` outward) and ``lat_deg`` on the v-infinity globe, with the Moon at solar phase
``theta0_deg`` (its angle from the anti-Sun direction; 0 is full Moon).

Units: km, km/s, days and degrees, always named in the argument or column (``tof_days``,
``x_km``, ``vx_kms``). Frames (``frame=``): ``"eci"`` (inertial, Sun on -x at departure),
``"se-rot"`` (rotating with the Sun direction, Sun on -x) and ``"moon-rot"`` (rotating with the
Moon, Moon on +x), all Earth-centred.

Errors: every error is a :class:`MoonhopError`; bad arguments raise :class:`InvalidInputError`
(also a :class:`ValueError`), arguments of the wrong type its subclass :class:`InvalidTypeError`
(also a :class:`TypeError`), integrator failures :class:`IntegrationError`.

The compiled functions behind :func:`propagate` and :func:`propagate_final` are
``moonhop._moonhop.propagate`` and ``moonhop._moonhop.propagate_final``; they return dicts of
numpy arrays, and the former also the scalars ``jacobi`` and ``steps`` that the DataFrame of
:func:`propagate` leaves out.
"""

from __future__ import annotations

from . import _moonhop, flyby
from ._moonhop import (
    IntegrationError,
    InvalidInputError,
    MoonhopError,
    NotFoundError,
    __version__,
    constants,
)
from .build import BuildSummary, build
from ._checks import InvalidTypeError, real, switch, text, whole
from ._propagate import ArrayLike, propagate, propagate_final, solve
from ._transfer import Transfer
from .database import Database
from .dates import phase_at

__all__ = [
    "BuildSummary",
    "Database",
    "IntegrationError",
    "InvalidInputError",
    "InvalidTypeError",
    "MoonhopError",
    "NotFoundError",
    "build",
    "__version__",
    "constants",
    "flyby",
    "phase_at",
    "propagate",
    "propagate_final",
    "solve",
    "Transfer",
]
