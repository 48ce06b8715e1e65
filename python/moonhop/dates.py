"""Real dates and the DE421 ephemeris (SPEC §8): the solar phase of a date and launch windows.

The kernel is JPL's DE421 (``de421.bsp``). It is found, in this order: the ``ephemeris=``
argument (a path), the ``MOONHOP_EPHEMERIS`` environment variable, then
``skyfield_data/data/de421.bsp`` in the active Python environment (``pip install
skyfield-data`` puts it there). Nothing is downloaded.

Dates: ISO 8601 strings (UTC unless they carry an offset: ``"2022-11-08T10:59:00Z"``,
``"2022-11-08"``), :class:`datetime.datetime` (naive ones are UTC), :class:`datetime.date`
(midnight UTC), ``numpy.datetime64`` scalars or arrays (read as UTC), or a sequence of any of
these. UTC is converted to TDB with the IERS leap seconds (hifitime; before 1972 with
TAI - UTC = 0). Vectorised inputs are fastest as ``datetime64`` arrays.
"""

from __future__ import annotations

import datetime as _dt
import importlib.util
import math
import os
import sys
from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt
import polars as pl

from . import _moonhop
from ._checks import real
from ._moonhop import InvalidInputError
from ._table import Table

__all__ = ["ephemeris", "phase_at", "next_date_with_phase", "windows", "DateLike"]

#: One date, or many (see the module's docstring).
DateLike = Union[str, _dt.datetime, _dt.date, np.datetime64, Any]

_EPHEMERIDES: Dict[Tuple[Optional[str], str], _moonhop.Ephemeris] = {}
_UNIX = _dt.datetime(1970, 1, 1)


def _search_dirs() -> List[str]:
    """Where ``skyfield_data`` may live: its own install location, then ``sys.path``."""
    dirs: List[str] = []
    try:
        spec = importlib.util.find_spec("skyfield_data")
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:
        dirs.append(os.path.dirname(os.path.dirname(spec.origin)))
    dirs.extend(p for p in sys.path if p and os.path.isdir(p))
    return dirs


def ephemeris(path: Optional[Union[str, "os.PathLike[str]"]] = None) -> _moonhop.Ephemeris:
    """The opened DE kernel: ``path``, else ``$MOONHOP_EPHEMERIS``, else skyfield-data's
    ``de421.bsp`` (kept open per path). Raises :class:`moonhop.NotFoundError` when there is
    none (``pip install skyfield-data``), :class:`moonhop.InvalidInputError` for a file that is
    not a DE kernel."""
    if path is not None and not isinstance(path, (str, os.PathLike)):
        raise InvalidInputError(f"invalid ephemeris = {path!r}: expected a path")
    p = None if path is None else os.fspath(path)
    key = (p, os.environ.get("MOONHOP_EPHEMERIS", ""))
    if key not in _EPHEMERIDES:
        _EPHEMERIDES[key] = _moonhop.Ephemeris(p, _search_dirs())
    return _EPHEMERIDES[key]


_open_ephemeris = ephemeris


def _unix_ns(d: Any) -> int:
    """Unix nanoseconds (UTC) of one non-string date."""
    if isinstance(d, _dt.datetime):
        t: _dt.datetime = d
        if t.tzinfo is not None:
            off = t.utcoffset()
            t = t.replace(tzinfo=None) - (off if off is not None else _dt.timedelta(0))
        delta = t - _UNIX
        return (delta.days * 86_400 + delta.seconds) * 1_000_000_000 + delta.microseconds * 1_000
    if isinstance(d, _dt.date):
        return (d - _UNIX.date()).days * 86_400 * 1_000_000_000
    if isinstance(d, np.datetime64):
        if np.isnat(d):
            raise InvalidInputError("invalid date NaT: not a time")
        ns: int = np.array([d], dtype="datetime64[ns]").astype(np.int64).tolist()[0]
        return ns
    raise InvalidInputError(
        f"invalid date {d!r}: expected an ISO 8601 string, a datetime, a date or a numpy datetime64")


def _datetime64_ns(a: npt.NDArray[Any]) -> npt.NDArray[np.int64]:
    ns = a.astype("datetime64[ns]")
    if np.any(np.isnat(ns)):
        raise InvalidInputError(f"invalid date NaT at index {int(np.flatnonzero(np.isnat(ns))[0])}: not a time")
    return ns.astype(np.int64)


def _phases(eph: _moonhop.Ephemeris, flat: List[Any]) -> npt.NDArray[np.float64]:
    """Phases of a flat list of dates, strings and others mixed."""
    out = np.empty(len(flat), dtype=np.float64)
    is_str = np.array([isinstance(x, str) for x in flat], dtype=bool)
    if is_str.any():
        out[is_str] = _moonhop.phase_dates(eph, [x for x in flat if isinstance(x, str)])
    if (~is_str).any():
        ns = np.array([_unix_ns(x) for x, s in zip(flat, is_str) if not s], dtype=np.int64)
        out[~is_str] = _moonhop.phase_unix_ns(eph, ns)
    return out


def phase_at(date: DateLike, ephemeris: Optional[Union[str, "os.PathLike[str]"]] = None) -> Union[float, npt.NDArray[np.float64]]:
    """The Moon's solar phase ``theta0`` (deg, in [0, 360)) at ``date`` in DE421 (SPEC §8):
    the angle from the anti-Sun direction, projected on the Moon's orbital plane, to the Moon,
    counter-clockwise about the orbit normal; 0 is full Moon, 180 new Moon.

    One date gives a float, an array or sequence of dates an ndarray of the same shape.
    Raises :class:`moonhop.InvalidInputError` for a date that does not parse or lies outside
    the kernel (DE421: 1899-07-29 to 2053-10-09), :class:`moonhop.NotFoundError` without a
    kernel."""
    eph = _open_ephemeris(ephemeris)
    if isinstance(date, str):
        return float(_moonhop.phase_dates(eph, [date])[0])
    if isinstance(date, (_dt.date, np.datetime64)):
        return float(_moonhop.phase_unix_ns(eph, np.array([_unix_ns(date)], dtype=np.int64))[0])
    if isinstance(date, pl.Series):
        date = date.to_numpy()
    if isinstance(date, np.ndarray):
        if date.dtype.kind == "M":
            return _moonhop.phase_unix_ns(eph, _datetime64_ns(date).ravel()).reshape(date.shape)
        if date.dtype.kind in "US":
            return _moonhop.phase_dates(eph, [str(x) for x in date.ravel()]).reshape(date.shape)
        if date.dtype.kind == "O":
            return _phases(eph, list(date.ravel())).reshape(date.shape)
        raise InvalidInputError(f"invalid date array of dtype {date.dtype}: expected datetime64, str or objects")
    if isinstance(date, (list, tuple)):
        return _phases(eph, list(date))
    if isinstance(date, float) and math.isnan(date):
        raise InvalidInputError("invalid date nan: expected an ISO 8601 string, a datetime or a datetime64")
    raise InvalidInputError(
        f"invalid date {date!r}: expected an ISO 8601 string, a datetime, a date, a numpy datetime64 or a sequence of them")


def next_date_with_phase(theta0_deg: float, after: DateLike, ephemeris: Optional[Union[str, "os.PathLike[str]"]] = None) -> str:
    """The first date (ISO 8601 UTC) at or after ``after`` whose solar phase is
    ``theta0_deg`` (deg, to 0.01 s of date): when a table leg at that phase flies as tabled."""
    th = real("theta0_deg", theta0_deg)
    return str(_moonhop.next_date_with_phase(_open_ephemeris(ephemeris), _date_text("after", after), th))


def _date_text(name: str, d: Any) -> str:
    """One date as an ISO 8601 UTC string (for the window search)."""
    if isinstance(d, str):
        return d
    ns = _unix_ns(d)
    s, rem = divmod(ns, 1_000_000_000)
    return (_UNIX + _dt.timedelta(seconds=s, microseconds=rem // 1000)).isoformat() + "Z"


def windows(db: Table, family: Any, vinf_kms: float, start: DateLike, end: DateLike,
            ephemeris: Optional[Union[str, "os.PathLike[str]"]] = None) -> pl.DataFrame:
    """The date intervals between ``start`` and ``end`` in which the families matching
    ``family`` (:func:`moonhop.database.name_pattern`) exist at the table level ``vinf_kms``:
    the date's solar phase lies in the family's theta0 coverage (its branch segments).

    One row per window, by name then start: ``name``, ``departure``, and for each end
    (``start_*``, ``end_*``): ``utc`` (ISO 8601), ``tdb_s`` (TDB seconds past J2000),
    ``theta0_deg`` (the phase there), ``at_boundary`` (true: the phase is an end of the
    coverage, located to 0.01 s on the inside; false: the window is cut by ``start``/``end``),
    ``lat0_deg``, ``tof_days``, ``vinf_f_kms``, ``lat_f_deg`` (interpolated along the branch
    segment that ends there) and ``branch_id``; then ``duration_days``."""

    v = real("vinf_kms", vinf_kms)
    if not math.isfinite(v):
        raise InvalidInputError(f"invalid vinf_kms = {vinf_kms}: must be finite")
    names = db.family_names(family)
    if not names:
        raise InvalidInputError(f"invalid family {family!r}: no family of the table matches it")
    eph = _open_ephemeris(ephemeris)
    cols = _moonhop.family_windows(eph, db.chain_index, names, v, _date_text("start", start), _date_text("end", end))
    df = pl.DataFrame(cols)
    return df.with_columns(((pl.col("end_tdb_s") - pl.col("start_tdb_s")) / 86_400.0).alias("duration_days"))
