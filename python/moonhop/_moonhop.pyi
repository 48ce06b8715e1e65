"""Stubs of the compiled module ``moonhop._moonhop`` (crates/moonhop-py).

Units: km, km/s, days, degrees. Arrays are 1-D float64 numpy arrays unless stated.
"""

from typing import Any, Dict, Optional, Union

import numpy as np
import numpy.typing as npt

__all__ = [
    "__version__",
    "IntegrationError",
    "InvalidInputError",
    "MoonhopError",
    "constants",
    "propagate",
    "propagate_final",
]

__version__: str

class MoonhopError(Exception):
    """Base class of every error raised by moonhop."""

class InvalidInputError(MoonhopError, ValueError):
    """An argument is not finite, out of range, of the wrong length or not a known name."""

class IntegrationError(MoonhopError):
    """The integrator gave up: step-size underflow, exhausted step budget or a non-finite state."""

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
) -> Dict[str, Union[npt.NDArray[np.float64], float, int]]:
    """Sample one departure at ``n_points`` times from 0 to ``tof_days`` inclusive.

    Keys: ``t_days``, ``x_km``, ``y_km``, ``vx_kms``, ``vy_kms`` (arrays, in ``frame``);
    ``stm_00`` .. ``stm_33`` (arrays, eci STM) when ``stm``; ``jacobi`` (float, km^2/s^2, of the
    departure state) and ``steps`` (int, accepted integrator steps).
    """

def propagate_final(
    vinf_kms: float,
    theta0_deg: float,
    departure: str,
    lat_deg: Union[float, npt.NDArray[np.float64]],
    tof_days: Union[float, npt.NDArray[np.float64]],
    stm: bool = False,
    threads: Optional[int] = None,
    rtol: Optional[float] = None,
) -> Dict[str, npt.NDArray[Any]]:
    """Final eci states of one departure per entry, in parallel, in input order.

    Keys: ``lat_deg``, ``tof_days``, ``x_km``, ``y_km``, ``vx_kms``, ``vy_kms``, ``miss_km``
    (float64 arrays), ``steps`` (int64 array); ``stm_00`` .. ``stm_33`` when ``stm``.
    """

def constants() -> Dict[str, float]:
    """The model constants by name, units in the names."""

def solve(
    vinf_kms: float,
    theta0_deg: float,
    departure: str,
    max_tof_days: float,
    lat_step_deg: float = 0.05,
    max_revs: int | None = None,
    impact_alt_km: float = 100.0,
    keep_impacts: bool = False,
    threads: int | None = None,
) -> dict[str, Any]: ...
