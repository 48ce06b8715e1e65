"""A moonhop database in Python: query the transfer tables, get exact transfers at any theta0.

>>> db = Database.default()                                   # doctest: +SKIP
>>> db.query(name="Bii", vinf_kms=0.9, theta0_deg=(40, 80))   # doctest: +SKIP
>>> t = db.transfer("Bii", 0.9, 61.3)                         # doctest: +SKIP
>>> t.propagate(n_points=500, frame="se-rot")                 # doctest: +SKIP

The file format is ``crates/moonhop-db/SCHEMA.md``. Tables are polars DataFrames with the
database columns (units in the names: km, km/s, days, degrees).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt
import polars as pl

from . import _moonhop
from ._branches import Segments
from ._moonhop import InvalidInputError, NotFoundError

__all__ = ["Database", "InvalidTypeError", "Transfer", "SCHEMA_VERSION"]

#: The newest schema version this package reads (``moonhop_db::SCHEMA_VERSION``).
SCHEMA_VERSION: int = _moonhop.SCHEMA_VERSION
#: Largest v-infinity level a database holds, km/s (the build's limit,
#: ``moonhop_db::config::MAX_VINF_KMS``); queries and exact transfers above it are refused.
MAX_VINF_KMS: float = _moonhop.MAX_VINF_KMS

_C = _moonhop.constants()
#: Rate of the Moon's solar phase angle, deg/day (wM - wS).
PHASE_RATE_DEG_DAY: float = math.degrees(_C["w_moon_rad_s"] - _C["w_sun_rad_s"]) * _C["seconds_per_day"]

#: Polars type of each column type of the schema (``_moonhop.schema()``).
_DTYPES: Dict[str, Any] = {"str": pl.String, "u64": pl.UInt64, "u32": pl.UInt32, "f64": pl.Float64,
                           "bool": pl.Boolean, "list[f64]": pl.List(pl.Float64)}
#: The database columns and their polars types, in file order (``moonhop_db::schema::COLUMNS``).
_COLUMNS: Dict[str, Any] = {c["name"]: _DTYPES[c["type"]] for c in _moonhop.schema()}

Range = Tuple[float, float]
PathLike = Union[str, "os.PathLike[str]"]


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
        from . import propagate

        return propagate(self.vinf_kms, self.theta0_deg, self.departure, self.lat0_deg, self.tof_days,
                         n_points=n_points, frame=frame, rtol=rtol)

    def to_dict(self) -> Dict[str, Any]:
        """The transfer as a dict of database columns."""
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "extra"}
        d["rev_days"] = list(self.rev_days)
        return d


#: What reading a damaged Parquet file can raise: polars' errors, and its Rust panics
#: (``PanicException``, a ``BaseException``), which a bad file must not turn into a crash.
_READ_ERRORS = (Exception, getattr(pl.exceptions, "PanicException", Exception))


def _json_object(metadata: Mapping[str, str], key: str) -> Dict[str, Any]:
    """The JSON object stored under ``key`` of a file's metadata (empty when absent)."""
    try:
        value = json.loads(metadata.get(key) or "{}")
    except ValueError as e:
        raise InvalidInputError(f"invalid database metadata '{key}': {e}") from None
    if not isinstance(value, dict):
        raise InvalidInputError(f"invalid database metadata '{key}': not a JSON object")
    return value


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split())


class InvalidTypeError(InvalidInputError, TypeError):
    """An argument of the wrong type: an :class:`InvalidInputError` (so a ``MoonhopError`` and a
    ``ValueError``) that is also a ``TypeError``, as Python's own wrong-type errors are."""


InvalidTypeError.__module__ = "moonhop"


def real(name: str, x: Any) -> float:
    """``x`` as a float, or :class:`InvalidTypeError` naming the argument."""
    if isinstance(x, (bool, np.bool_)) or (isinstance(x, np.ndarray) and x.ndim > 0):
        raise InvalidTypeError(f"invalid {name} = {x!r}: expected a number")
    try:
        return float(x)
    except (TypeError, ValueError, OverflowError):
        raise InvalidTypeError(f"invalid {name} = {x!r}: expected a number") from None


#: Whole-number arguments travel as 64-bit integers.
_I64 = 2**63


def whole(name: str, x: Any) -> int:
    """``x`` as an int (not a bool, not a float), or :class:`InvalidTypeError` naming the
    argument (:class:`moonhop.InvalidInputError` beyond 64 bits)."""
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, np.integer)):
        raise InvalidTypeError(f"invalid {name} = {x!r}: expected a whole number")
    if not -_I64 <= int(x) < _I64:
        raise InvalidInputError(f"invalid {name} = {x!r}: out of range")
    return int(x)


def text(name: str, x: Any) -> str:
    """``x`` if it is a string, else :class:`InvalidTypeError` naming the argument."""
    if not isinstance(x, str):
        raise InvalidTypeError(f"invalid {name} = {x!r}: expected a string")
    return x


def switch(name: str, x: Any) -> bool:
    """``x`` if it is a bool (Python or numpy), else :class:`InvalidTypeError`."""
    if not isinstance(x, (bool, np.bool_)):
        raise InvalidTypeError(f"invalid {name} = {x!r}: expected True or False")
    return bool(x)


def _check_range(name: str, r: Optional[Range]) -> Optional[Range]:
    if r is None:
        return None
    try:
        lo, hi = (float(x) for x in r)
    except (TypeError, ValueError):
        raise InvalidInputError(f"invalid {name} = {r!r}: expected a (low, high) pair of numbers") from None
    if math.isnan(lo) or math.isnan(hi) or lo > hi:
        raise InvalidInputError(f"invalid {name} = {r!r}: expected low <= high, not NaN")
    return lo, hi


def _check_sub(name: str, s: Optional[str]) -> Optional[str]:
    if s is None or s in ("i", "o"):
        return s
    raise InvalidInputError(f"invalid {name} = {s!r}: expected 'i' or 'o'")


def name_pattern(pattern: Union[str, Sequence[str]]) -> "_moonhop.FamilyPattern":
    """A family-name pattern, compiled by the Rust pattern language (``moonhop_families::pattern``,
    the same as ``moonhop query --family``): a glob (``B*ii``, ``?Dio``, ``[BC]Doo``), a regex
    (``re:B+ii``, or any pattern holding one of ``^$.+()|{}\\``), or a list of either (any of
    them), always matched against the whole name. ``fullmatch(name)`` returns the name or None,
    ``select(names)`` the matching names, sorted."""
    if not isinstance(pattern, (str, list, tuple)):
        raise InvalidInputError(f"invalid family pattern {pattern!r}: expected a string or a list of strings")
    pats = [pattern] if isinstance(pattern, str) else list(pattern)
    if not all(isinstance(p, str) for p in pats):
        raise InvalidInputError(f"invalid family pattern {pattern!r}: expected non-empty strings")
    return _moonhop.FamilyPattern(pats)


class Database:
    """A moonhop transfer database (one Parquet file, SCHEMA.md), in memory.

    Open one with :meth:`open` or :meth:`default`. :attr:`transfers` is the whole table;
    :meth:`query` filters it, :meth:`families` summarises it, :meth:`transfer` returns an exact
    transfer at any theta0 (interpolated along the family's branch, then re-corrected), and
    :meth:`chains` searches chains of legs linked by lunar flybys.
    """

    def __init__(self, transfers: pl.DataFrame, metadata: Mapping[str, str], path: Optional[str] = None) -> None:
        self._df = transfers
        self.path = path
        self.metadata: Dict[str, Any] = dict(metadata)
        self.schema_version = int(self.metadata.get("schema_version", SCHEMA_VERSION))
        self.constants: Dict[str, float] = _json_object(self.metadata, "constants")
        self.tolerances: Dict[str, float] = _json_object(self.metadata, "tolerances")
        self.config: str = self.metadata.get("config", "")
        self.config_hash: str = self.metadata.get("config_hash", "")
        self._segments: Dict[Tuple[float, str], Segments] = {}
        self._chain_index: Optional[_moonhop.ChainIndex] = None
        self.levels: List[float] = sorted(set(self._df["vinf_kms"].to_list()))

    # -- opening -----------------------------------------------------------------------------

    @classmethod
    def open(cls, path: PathLike) -> "Database":
        """Read a database file. Raises :class:`moonhop.NotFoundError` (a ``FileNotFoundError``) for a missing file and
        :class:`moonhop.InvalidInputError` for a file that is not a moonhop database of a
        schema this package reads (wrong or missing columns, corrupt Parquet)."""
        if not isinstance(path, (str, os.PathLike)):
            raise InvalidTypeError(f"invalid path = {path!r}: expected a str or os.PathLike")
        p = os.fspath(path)
        if not isinstance(p, str) or not p or "\0" in p:
            raise InvalidInputError(f"invalid path = {p!r}: expected a file name")
        if not os.path.exists(p):
            raise NotFoundError(2, "No such file or directory", p)
        if os.path.isdir(p):
            raise InvalidInputError(f"{p} is a directory, not a moonhop database file")
        try:
            meta = pl.read_parquet_metadata(p)
            df = pl.read_parquet(p)
        except _READ_ERRORS as e:  # polars raises several classes for a non-Parquet/truncated file
            raise InvalidInputError(f"{p} is not a readable Parquet file: {_one_line(e)}") from None
        if "schema_version" not in meta:
            raise InvalidInputError(f"{p} is not a moonhop database (no schema_version in its metadata)")
        try:
            version = int(meta["schema_version"])
        except ValueError:
            raise InvalidInputError(f"{p}: bad schema_version {meta['schema_version']!r}") from None
        if version > SCHEMA_VERSION:
            raise InvalidInputError(f"{p} has schema version {version}; this moonhop reads up to {SCHEMA_VERSION}")
        if version < SCHEMA_VERSION:
            raise InvalidInputError(f"{p} has schema version {version} (no branch_seq); rebuild it with this moonhop")
        for col, dtype in _COLUMNS.items():
            if col not in df.columns:
                raise InvalidInputError(f"{p}: missing column '{col}'")
            if df.schema[col] != dtype:
                raise InvalidInputError(f"{p}: column '{col}' has type {df.schema[col]}, expected {dtype}")
        return cls(df, meta, p)

    @classmethod
    def default(cls) -> "Database":
        """The database shipped with moonhop (``data/moonhop-default.parquet``: v-infinity
        0.6, 0.9 and 1.2 km/s, both departures, TOF <= 120 days)."""
        from ._data import default_database_path

        return cls.open(default_database_path())

    def __repr__(self) -> str:
        return (f"Database({self.path!r}: {self._df.height} rows, {self._df['name'].n_unique()} families, "
                f"v-infinity {self.levels} km/s)")

    # -- tables ------------------------------------------------------------------------------

    @property
    def transfers(self) -> pl.DataFrame:
        """Every row (the database columns, SCHEMA.md)."""
        return self._df

    def families(self, max_gap_deg: float = 2.0) -> pl.DataFrame:
        """Coverage summary: one row per (name, vinf_kms, departure) with ``rows``,
        ``branches``, ``theta0_coverage_deg`` (degrees of theta0 where the family has solutions:
        consecutive solutions closer than ``max_gap_deg`` cover the angle between them),
        ``tof_min_days``/``tof_max_days`` and ``vinf_f_min_kms``/``vinf_f_max_kms``."""
        gap = real("max_gap_deg", max_gap_deg)
        if not (math.isfinite(gap) and gap > 0):
            raise InvalidInputError(f"invalid max_gap_deg = {max_gap_deg}: must be positive")
        conv = self._df.filter(pl.col("status") == "converged")
        out = conv.group_by(["name", "vinf_kms", "departure"]).agg(
            pl.len().alias("rows"),
            pl.col("branch_id").n_unique().alias("branches"),
            pl.col("theta0_deg").sort().alias("_th"),
            pl.col("tof_days").min().alias("tof_min_days"),
            pl.col("tof_days").max().alias("tof_max_days"),
            pl.col("vinf_f_kms").min().alias("vinf_f_min_kms"),
            pl.col("vinf_f_kms").max().alias("vinf_f_max_kms"),
        )
        cov = [_moonhop.coverage_deg(t, gap) for t in out["_th"].to_list()]
        return (out.drop("_th").with_columns(pl.Series("theta0_coverage_deg", cov))
                .sort(["vinf_kms", "departure", "name"]))

    def query(
        self,
        name: Optional[Union[str, Sequence[str]]] = None,
        vinf_kms: Optional[float] = None,
        theta0_deg: Optional[Range] = None,
        tof_days: Optional[Range] = None,
        departure: Optional[str] = None,
        arrival: Optional[str] = None,
        status: Optional[str] = "converged",
    ) -> pl.DataFrame:
        """Rows matching every filter given: ``name`` a glob/regex pattern or list
        (:func:`name_pattern`), ``vinf_kms`` a table level (km/s, matched to 1e-9),
        ``theta0_deg`` a (low, high) range in degrees (low > high wraps through 360, e.g.
        (350, 10)), ``tof_days`` a (low, high) range, ``departure``/``arrival`` ``'i'`` or
        ``'o'``, ``status`` (default ``converged``; None for every row)."""
        df = self._df
        if name is not None:
            df = df.filter(pl.col("name").is_in(self.family_names(name)))
        if vinf_kms is not None:
            v = _check_vinf("vinf_kms", vinf_kms)
            df = df.filter((pl.col("vinf_kms") - v).abs() < 1e-9)
        if theta0_deg is not None:
            lo, hi = _check_range_wrapping("theta0_deg", theta0_deg)
            th = pl.col("theta0_deg")
            df = df.filter((th >= lo) & (th <= hi)) if lo <= hi else df.filter((th >= lo) | (th <= hi))
        r = _check_range("tof_days", tof_days)
        if r is not None and (r[1] < 0 or r[0] < 0 and math.isfinite(r[0])):
            raise InvalidInputError(f"invalid tof_days = {tof_days!r}: times of flight are positive, bounds must be >= 0")
        if r is not None:
            df = df.filter(pl.col("tof_days").is_between(r[0], r[1]))
        if _check_sub("departure", departure) is not None:
            df = df.filter(pl.col("departure") == departure)
        if _check_sub("arrival", arrival) is not None:
            df = df.filter(pl.col("arrival") == arrival)
        if status is not None:
            if status not in ("converged", "earth_impact", "max_iterations", "singular", "integration_failed", "out_of_range"):
                raise InvalidInputError(f"invalid status = {status!r}")
            df = df.filter(pl.col("status") == status)
        return df

    def family_names(self, pattern: Union[str, Sequence[str]]) -> List[str]:
        """The family names of the table that match ``pattern`` (:func:`name_pattern`), sorted."""
        return name_pattern(pattern).select(self._df["name"].unique().to_list())

    # -- exact transfers ---------------------------------------------------------------------

    def segments(self, vinf_kms: float, departure: str) -> Segments:
        """The branch segments of one level (cached)."""
        key = (float(vinf_kms), departure)
        if key not in self._segments:
            rows = self._df.filter((pl.col("vinf_kms") == key[0]) & (pl.col("departure") == departure))
            self._segments[key] = Segments(rows)
        return self._segments[key]

    @property
    def chain_index(self) -> "_moonhop.ChainIndex":
        """The branch segments of every level and departure, in Rust, for :meth:`chains`
        (built on first use, then kept)."""
        if self._chain_index is None:
            df = self._df
            self._chain_index = _moonhop.ChainIndex(
                df["name"].to_list(), df["branch_id"].to_numpy(), df["branch_seq"].to_numpy(),
                df["vinf_kms"].to_numpy(), df["theta0_deg"].to_numpy(), df["departure"].to_list(),
                df["lat0_deg"].to_numpy(), df["tof_days"].to_numpy(), df["vinf_f_kms"].to_numpy(),
                df["arrival"].to_list(), df["lat_f_deg"].to_numpy(), df["status"].to_list())
        return self._chain_index

    def nearest_level(self, vinf_kms: float) -> float:
        """The table level closest to ``vinf_kms`` (km/s)."""
        return min(self.levels, key=lambda v: (abs(v - vinf_kms), v))

    def _corrector_args(self) -> Dict[str, Any]:
        rtol = self.tolerances.get("rtol")
        miss = self.tolerances.get("miss_tol_km", 1e-3)
        return {"rtol": rtol, "miss_tol_km": 0.1 * miss}

    def candidates(self, name: Union[str, Sequence[str]], vinf_kms: float, theta0_deg: float,
                   departure: Optional[str] = None) -> pl.DataFrame:
        """Interpolated guesses at ``theta0_deg`` for every branch segment of the families
        matching ``name`` at the table level nearest ``vinf_kms``: columns ``name``,
        ``branch_id``, ``departure``, ``vinf_kms`` (the level), ``theta0_deg``, ``lat0_deg``,
        ``tof_days``, ``vinf_f_kms``, ``lat_f_deg``, ``arrival``. Not corrected."""
        v, th = _check_vinf_theta(vinf_kms, theta0_deg)
        _check_sub("departure", departure)
        rx = name_pattern(name)
        level = self.nearest_level(v)
        schema = {"name": pl.String, "branch_id": pl.UInt64, "departure": pl.String, "vinf_kms": pl.Float64,
                  "theta0_deg": pl.Float64, "lat0_deg": pl.Float64, "tof_days": pl.Float64,
                  "vinf_f_kms": pl.Float64, "lat_f_deg": pl.Float64, "arrival": pl.String}
        frames = []
        for dep in ("i", "o") if departure is None else (departure,):
            seg = self.segments(level, dep)
            if not len(seg):
                continue
            names = seg.name.astype(str)
            h = seg.at(th, np.isin(names, rx.select(np.unique(names).tolist())))
            a = seg.row_a[h.seg]
            frames.append(pl.DataFrame({
                "name": seg.name[a].astype(str), "branch_id": seg.branch_id[a].astype(np.uint64),
                "departure": [dep] * len(a), "vinf_kms": np.full(len(a), level),
                "theta0_deg": np.full(len(a), th % 360.0), "lat0_deg": h.lat0_deg, "tof_days": h.tof_days,
                "vinf_f_kms": h.vinf_f_kms, "lat_f_deg": h.lat_f_deg,
                "arrival": seg.rows["arrival"].to_numpy()[a].astype(str),
            }, schema=schema))
        if not frames:
            return pl.DataFrame(schema=schema)
        return pl.concat(frames).sort(["tof_days", "branch_id"])

    def solutions(self, name: Union[str, Sequence[str]], vinf_kms: float, theta0_deg: float,
                  departure: Optional[str] = None, threads: Optional[int] = None) -> pl.DataFrame:
        """Every transfer of the families matching ``name`` at exactly ``vinf_kms`` (km/s) and
        ``theta0_deg`` (deg): the branch guesses of :meth:`candidates`, re-corrected by the
        Rust corrector (continued in v-infinity from the nearest table level when ``vinf_kms``
        is not a level). Database columns plus ``vinf_steps``; only converged solutions whose
        name still matches, duplicates (two segments converging to one solution) dropped."""
        c = self.candidates(name, vinf_kms, theta0_deg, departure)
        rx = name_pattern(name)
        th = float(theta0_deg)
        if c.height == 0:
            return pl.DataFrame(_moonhop.correct([], [], [], [], []))
        out = _moonhop.correct(
            c["vinf_kms"].to_list(), c["theta0_deg"].to_list(), c["departure"].to_list(),
            c["lat0_deg"].to_list(), c["tof_days"].to_list(),
            vinf_to_kms=[float(vinf_kms)] * c.height, threads=threads, **self._corrector_args(),
        )
        # The corrector works in radians; report the theta0 asked for, not its round trip.
        df = pl.DataFrame(out).with_columns(pl.Series("branch_id", c["branch_id"].to_numpy()),
                                            pl.lit(th % 360.0).alias("theta0_deg"))
        df = df.filter((pl.col("status") == "converged")
                       & pl.col("name").is_in(rx.select(df["name"].unique().to_list())))
        df = df.with_columns(_key=(pl.col("lat0_deg") * 1e5).round(0), _kt=(pl.col("tof_days") * 1e4).round(0))
        return df.unique(subset=["departure", "_key", "_kt"], keep="first", maintain_order=True).drop("_key", "_kt")

    def transfer(self, name: str, vinf_kms: float, theta0_deg: float, departure: Optional[str] = None,
                 tof_days: Optional[float] = None) -> Transfer:
        """The exact transfer of family ``name`` at v-infinity ``vinf_kms`` (km/s) and solar
        phase ``theta0_deg`` (deg): interpolated along the family's branch and re-corrected
        (see :meth:`solutions`). Where several solutions exist (several branches, folds), the
        one with TOF closest to ``tof_days`` (days) if given, else the shortest.

        Raises :class:`moonhop.InvalidInputError` when the family has no solution there (the
        message lists the theta0 ranges where it has)."""
        if not isinstance(name, str) or not name:
            raise InvalidInputError(f"invalid name = {name!r}: expected a family name such as 'Bii'")
        if not self._df["name"].is_in([name]).any() and not any(c in name for c in "*?[") and not name.startswith("re:"):
            raise InvalidInputError(f"unknown family {name!r} (not in this database; see Database.families())")
        sols = self.solutions(name, vinf_kms, theta0_deg, departure)
        if sols.height == 0:
            level = self.nearest_level(float(vinf_kms))
            rows = self.query(name=name, vinf_kms=level, departure=departure)
            spans = _intervals(np.sort(rows["theta0_deg"].to_numpy()), 2.0)
            have = ", ".join(f"[{a:.1f}, {b:.1f}]" for a, b in spans[:8]) + (" ..." if len(spans) > 8 else "")
            raise InvalidInputError(
                f"family {name!r} has no solution at vinf_kms = {vinf_kms}, theta0_deg = {theta0_deg}"
                f" (at {level} km/s it covers theta0 in: {have or 'nothing'})")
        if tof_days is not None:
            tof = real("tof_days", tof_days)
            sols = sols.with_columns(_d=(pl.col("tof_days") - tof).abs()).sort("_d").drop("_d")
        else:
            sols = sols.sort("tof_days")
        return Transfer.from_row(sols.row(0, named=True))

    # -- chains ------------------------------------------------------------------------------

    def chains(self, start: Any, max_legs: int = 3, max_dv_kms: Optional[float] = None, **kw: Any) -> Any:
        """Search chains of legs linked by lunar flybys, ballistic or, with ``max_dv_kms``
        (km/s per flyby), powered; see :func:`moonhop.chains.search`."""
        from .chains import search

        return search(self, start, max_legs=max_legs, max_dv_kms=max_dv_kms, **kw)

    def windows(self, family: Union[str, Sequence[str]], vinf_kms: float, start: Any, end: Any,
                ephemeris: Optional[str] = None) -> pl.DataFrame:
        """The date intervals in which the families matching ``family`` exist at the level
        ``vinf_kms`` between the dates ``start`` and ``end``; see :func:`moonhop.dates.windows`."""
        from .dates import windows

        return windows(self, family, vinf_kms, start, end, ephemeris=ephemeris)


def _check_vinf(name: str, vinf_kms: Any) -> float:
    v = real(name, vinf_kms)
    if not (math.isfinite(v) and 0 < v <= MAX_VINF_KMS):
        raise InvalidInputError(f"invalid {name} = {vinf_kms}: must lie in (0, {MAX_VINF_KMS}] km/s")
    return v


def _check_vinf_theta(vinf_kms: float, theta0_deg: float) -> Tuple[float, float]:
    v, th = _check_vinf("vinf_kms", vinf_kms), real("theta0_deg", theta0_deg)
    if not math.isfinite(th):
        raise InvalidInputError(f"invalid theta0_deg = {theta0_deg}: must be finite")
    return v, th


def _check_range_wrapping(name: str, r: Range) -> Range:
    try:
        lo, hi = (float(x) for x in r)
    except (TypeError, ValueError):
        raise InvalidInputError(f"invalid {name} = {r!r}: expected a (low, high) pair of numbers") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise InvalidInputError(f"invalid {name} = {r!r}: must be finite")
    if hi - lo >= 360.0:
        return 0.0, 360.0
    return lo % 360.0, hi % 360.0


def _intervals(theta_sorted: np.ndarray, max_gap: float) -> List[Tuple[float, float]]:
    """Intervals (deg) covered by sorted angles whose neighbours lie within max_gap (an
    interval through 360 deg is given as (a, b) with a > b)."""
    if len(theta_sorted) == 0:
        return []
    cuts = np.nonzero(np.diff(theta_sorted) > max_gap)[0]
    starts = np.concatenate([[0], cuts + 1])
    ends = np.concatenate([cuts, [len(theta_sorted) - 1]])
    spans = [(float(theta_sorted[a]), float(theta_sorted[b])) for a, b in zip(starts, ends)]
    if len(spans) > 1 and theta_sorted[0] + 360.0 - theta_sorted[-1] <= max_gap:
        spans = [(spans[-1][0], spans[0][1])] + spans[1:-1]
    return spans
