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
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import polars as pl

from . import _moonhop
from ._moonhop import InvalidInputError, NotFoundError

# Defined in modules below this one (which moonhop.chains and the others import instead of this
# one), re-exported under their former names.
from ._checks import InvalidTypeError as InvalidTypeError
from ._checks import real as real
from ._checks import switch as switch
from ._checks import text as text
from ._checks import whole as whole
from ._transfer import PHASE_RATE_DEG_DAY as PHASE_RATE_DEG_DAY
from ._transfer import Transfer as Transfer
from ._transfer import arrival_phase_deg as arrival_phase_deg
from ._transfer import vinf_local as vinf_local

__all__ = ["Database", "InvalidTypeError", "Transfer", "SCHEMA_VERSION"]

#: The newest schema version this package reads (``moonhop_db::SCHEMA_VERSION``).
SCHEMA_VERSION: int = _moonhop.SCHEMA_VERSION
#: Largest v-infinity level a database holds, km/s (the build's limit,
#: ``moonhop_db::config::MAX_VINF_KMS``); queries and exact transfers above it are refused.
MAX_VINF_KMS: float = _moonhop.MAX_VINF_KMS

#: Polars type of each column type of the schema (``_moonhop.schema()``).
_DTYPES: Dict[str, Any] = {"str": pl.String, "u64": pl.UInt64, "u32": pl.UInt32, "f64": pl.Float64,
                           "bool": pl.Boolean, "list[f64]": pl.List(pl.Float64)}
#: The database columns and their polars types, in file order (``moonhop_db::schema::COLUMNS``).
_COLUMNS: Dict[str, Any] = {c["name"]: _DTYPES[c["type"]] for c in _moonhop.schema()}

#: The columns of :meth:`Database.candidates` and their polars types.
_CANDIDATES: Dict[str, Any] = {
    "name": pl.String, "branch_id": pl.UInt64, "departure": pl.String, "vinf_kms": pl.Float64,
    "theta0_deg": pl.Float64, "lat0_deg": pl.Float64, "tof_days": pl.Float64, "vinf_f_kms": pl.Float64,
    "lat_f_deg": pl.Float64, "arrival": pl.String}

Range = Tuple[float, float]
PathLike = Union[str, "os.PathLike[str]"]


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
        """The database shipped with moonhop (``data/moonhop-default.parquet``, the paper's
        scope: v-infinity 0.3 to 2.1 km/s in 0.3 steps, both departures, TOF <= 180 days)."""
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
        status: Optional[str] = _moonhop.QUERY_STATUS,
    ) -> pl.DataFrame:
        """Rows matching every filter given: ``name`` a glob/regex pattern or list
        (:func:`name_pattern`), ``vinf_kms`` a table level (km/s, matched to 1e-9),
        ``theta0_deg`` a (low, high) range in degrees (low > high wraps through 360, e.g.
        (350, 10)), ``tof_days`` a (low, high) range, ``departure``/``arrival`` ``'i'`` or
        ``'o'``, ``status`` one of ``_moonhop.STATUSES`` (default ``converged``, as
        ``moonhop query``; ``'all'`` or None for every row)."""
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
        if status is not None and text("status", status) != _moonhop.QUERY_ALL_STATUSES:
            if status not in _moonhop.STATUSES:
                valid = ", ".join([*_moonhop.STATUSES, _moonhop.QUERY_ALL_STATUSES])
                raise InvalidInputError(f"invalid status = {status!r}: expected one of {valid} (or None)")
            df = df.filter(pl.col("status") == status)
        return df

    def family_names(self, pattern: Union[str, Sequence[str]]) -> List[str]:
        """The family names of the table that match ``pattern`` (:func:`name_pattern`), sorted."""
        return name_pattern(pattern).select(self._df["name"].unique().to_list())

    # -- exact transfers ---------------------------------------------------------------------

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
        """The table level closest to ``vinf_kms`` (km/s; the lower of two equally near), the
        level whose branches :meth:`candidates` interpolates (``moonhop_chains::exact``)."""
        level = self.chain_index.nearest_level(real("vinf_kms", vinf_kms))
        if level is None:
            raise InvalidInputError("this database has no rows, so no v-infinity level")
        return level

    def _table_tolerances(self) -> Dict[str, Any]:
        """The table's ``rtol`` and ``miss_tol_km`` (None where its metadata does not say)."""
        return {"rtol": self.tolerances.get("rtol"), "miss_tol_km": self.tolerances.get("miss_tol_km")}

    def _corrector_args(self) -> Dict[str, Any]:
        """The corrector's ``rtol`` and ``miss_tol_km`` for re-corrections of this table's
        transfers (``_moonhop.correct``): the table's rtol and a fraction of its miss
        tolerance (``moonhop_chains::exact::MISS_TOL_FRACTION``)."""
        rtol = self.tolerances.get("rtol")
        miss = self.tolerances.get("miss_tol_km", 1e-3)
        return {"rtol": rtol, "miss_tol_km": _moonhop.MISS_TOL_FRACTION * miss}

    def candidates(self, name: Union[str, Sequence[str]], vinf_kms: float, theta0_deg: float,
                   departure: Optional[str] = None) -> pl.DataFrame:
        """Interpolated guesses at ``theta0_deg`` for every branch segment of the families
        matching ``name`` at the table level nearest ``vinf_kms``: columns ``name``,
        ``branch_id``, ``departure``, ``vinf_kms`` (the level), ``theta0_deg``, ``lat0_deg``,
        ``tof_days``, ``vinf_f_kms``, ``lat_f_deg``, ``arrival``, sorted by TOF then branch.
        Not corrected (``moonhop_chains::exact``)."""
        v, th = _check_vinf_theta(vinf_kms, theta0_deg)
        _check_sub("departure", departure)
        return pl.DataFrame(self.chain_index.candidates(name_pattern(name), v, th, departure), schema=_CANDIDATES)

    def solutions(self, name: Union[str, Sequence[str]], vinf_kms: float, theta0_deg: float,
                  departure: Optional[str] = None, threads: Optional[int] = None) -> pl.DataFrame:
        """Every transfer of the families matching ``name`` at exactly ``vinf_kms`` (km/s) and
        ``theta0_deg`` (deg): the branch guesses of :meth:`candidates`, re-corrected by the
        Rust corrector (continued in v-infinity from the nearest table level when ``vinf_kms``
        is not a level). Database columns plus ``vinf_steps``; only converged solutions whose
        name still matches, duplicates (two segments converging to one solution) dropped
        (``moonhop_chains::exact``)."""
        v, th = _check_vinf_theta(vinf_kms, theta0_deg)
        _check_sub("departure", departure)
        return pl.DataFrame(self.chain_index.solutions(name_pattern(name), v, th, departure, threads=threads,
                                                       **self._table_tolerances()))

    def transfer(self, name: str, vinf_kms: float, theta0_deg: float, departure: Optional[str] = None,
                 tof_days: Optional[float] = None) -> Transfer:
        """The exact transfer of family ``name`` at v-infinity ``vinf_kms`` (km/s) and solar
        phase ``theta0_deg`` (deg): interpolated along the family's branch and re-corrected
        (see :meth:`solutions`). Where several solutions exist (several branches, folds), the
        one with TOF closest to ``tof_days`` (days) if given, else the shortest.

        Raises :class:`moonhop.InvalidInputError` when the family has no solution there (the
        message lists the theta0 ranges where its branches reach at the nearest level)."""
        if not isinstance(name, str) or not name:
            raise InvalidInputError(f"invalid name = {name!r}: expected a family name such as 'Bii'")
        if not self._df["name"].is_in([name]).any() and not any(c in name for c in "*?[") and not name.startswith("re:"):
            raise InvalidInputError(f"unknown family {name!r} (not in this database; see Database.families())")
        v, th = _check_vinf_theta(vinf_kms, theta0_deg)
        _check_sub("departure", departure)
        rx = name_pattern(name)
        tof = None if tof_days is None else real("tof_days", tof_days)
        row = self.chain_index.transfer(rx, name, v, th, departure, tof, **self._table_tolerances())
        return Transfer.from_row(pl.DataFrame(row).row(0, named=True))

    # -- chains ------------------------------------------------------------------------------

    def chains(self, start: Any, max_legs: Optional[int] = None, max_dv_kms: Optional[float] = None, **kw: Any) -> Any:
        """Search chains of legs linked by lunar flybys, ballistic or, with ``max_dv_kms``
        (km/s per flyby), powered; see :func:`moonhop.chains.search`."""
        from .chains import search

        return search(self, start, max_legs=max_legs, max_dv_kms=max_dv_kms, **kw)

    def launch_window(self, start: Any, end: Any, vinf_kms: float, **kw: Any) -> pl.DataFrame:
        """For each date from ``start`` to ``end`` and each objective, the best chain that flies
        from the date; see :func:`moonhop.chains.launch_window`."""
        from .chains import launch_window

        return launch_window(self, start, end, vinf_kms, **kw)

    @staticmethod
    def _sweep_chunk(db_path: str, ephemeris: Optional[str], dates: List[float], kw: Dict[str, Any]) -> Dict[str, Any]:
        """One chunk of a distributed :func:`moonhop.chains.launch_window`, on a Dask worker:
        the database opened from its path, the binding's columns."""
        from .dates import _open_ephemeris

        db = Database.open(db_path)
        return dict(_moonhop.sweep_window(_open_ephemeris(ephemeris), db.chain_index, dates, progress=False, **kw))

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
