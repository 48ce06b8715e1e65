"""Stubs of the compiled module ``moonhop._moonhop`` (crates/moonhop-py).

Units: km, km/s, days, degrees. Arrays are 1-D float64 numpy arrays unless stated.
"""

import os
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "__version__",
    "IntegrationError",
    "InvalidInputError",
    "MoonhopError",
    "NotFoundError",
    "FamilyPattern",
    "MAX_VINF_KMS",
    "MISS_TOL_FRACTION",
    "fly_chains",
    "fly_pool",
    "sweep_dates",
    "sweep_window",
    "SWEEP_COLUMNS",
    "FLY_MAX_LEG_REVS",
    "FLY_MAX_CAPTURE_LEGS",
    "FLY_MAX_TRIED",
    "QUERY_ALL_STATUSES",
    "QUERY_STATUS",
    "SCHEMA_VERSION",
    "STATUSES",
    "coverage_deg",
    "schema",
    "build",
    "bend",
    "build_plan",
    "ChainIndex",
    "constants",
    "Ephemeris",
    "family_windows",
    "ephemeris_legs",
    "ephemeris_states",
    "ephemeris_chain",
    "ephemeris_se_rot",
    "first_flyby",
    "gravity_samples",
    "leg_samples",
    "sampling_defaults",
    "write_oem",
    "spacecraft_preset",
    "spacecraft_check",
    "spacecraft_delta_v",
    "horyu_vi_table",
    "arc_table_columns",
    "release_state",
    "fly_arcs",
    "design_capture",
    "thrust_arc_segments",
    "next_date_with_phase",
    "flybys",
    "max_bend",
    "capture_dv",
    "optimize_chain",
    "phase_dates",
    "phase_unix_ns",
    "correct",
    "merge",
    "propagate",
    "propagate_final",
    "search_chains",
    "solve",
]

__version__: str
#: The newest schema version of a database (``moonhop_db::SCHEMA_VERSION``).
SCHEMA_VERSION: int
#: Largest v-infinity level a database holds, km/s (``moonhop_db::config::MAX_VINF_KMS``).
MAX_VINF_KMS: float
#: Every status a row can have, in schema order (``moonhop_db::schema::STATUSES``).
STATUSES: Tuple[str, ...]
#: The status a query keeps by default (``moonhop_db::query::DEFAULT_STATUS``: ``converged``).
QUERY_STATUS: str
#: The status filter that keeps every row (``moonhop_db::query::ALL_STATUSES``: ``all``).
QUERY_ALL_STATUSES: str
#: The corrector's miss tolerance of exact transfers as a fraction of the table's
#: (``moonhop_chains::exact::MISS_TOL_FRACTION``).
MISS_TOL_FRACTION: float
#: The most revolutions of one leg among the candidates that a search flies from a date
#: (``moonhop_ephem::fly::DEFAULT_MAX_LEG_REVS``).
FLY_MAX_LEG_REVS: int
#: The most legs of the candidates of a capture search (``min_vinf``) that a search flies from
#: a date (``moonhop_ephem::fly::DEFAULT_MAX_CAPTURE_LEGS``).
FLY_MAX_CAPTURE_LEGS: int
#: The most candidates a search from a date flies (``moonhop_ephem::fly::Settings::max_tried``).
FLY_MAX_TRIED: int

def coverage_deg(theta0_deg: Sequence[float], max_gap_deg: float) -> float:
    """Degrees of theta0 covered by the angles (neighbours at most ``max_gap_deg`` apart)."""

def schema() -> List[Dict[str, Any]]:
    """The database columns in file order: ``name``, ``type``, ``unit``, ``nullable``, ``description``."""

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
    simd: bool = True,
) -> Dict[str, npt.NDArray[Any]]:
    """Final eci states of one departure per entry, in parallel, in input order (without
    the STM and with ``simd``, through the lane-parallel integrator).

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

# --- database builds (crates/moonhop-py/src/build.rs) ---------------------------------------

class NotFoundError(MoonhopError, FileNotFoundError):
    """A file or directory that moonhop was asked to read (or to write into) does not exist."""

def correct(
    vinf_kms: Sequence[float],
    theta0_deg: Sequence[float],
    departure: Sequence[str],
    lat_deg: Sequence[float],
    tof_days: Sequence[float],
    vinf_to_kms: Sequence[float] | None = None,
    max_step_kms: float = 0.02,
    miss_tol_km: float = 1e-4,
    max_iterations: int = 25,
    rtol: float | None = None,
    impact_alt_km: float = 100.0,
    threads: int | None = None,
) -> dict[str, Any]:
    """Correct guesses (latitude deg, TOF days) at v-infinity km/s and theta0 deg to transfers
    that meet the Moon (miss < ``miss_tol_km``, km); with ``vinf_to_kms``, continue each in
    v-infinity to that speed (steps <= ``max_step_kms``, km/s). Returns the database columns
    per entry plus ``vinf_steps``; a failed entry has its status and NaN elsewhere."""
    ...

# --- flybys and chains (crates/moonhop-py/src/chains.rs) -----------------------------------

def bend(a: npt.NDArray[np.float64], b: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Angles (rad) between the rows of two (n, 2) arrays of v-infinity vectors."""

def capture_dv(vinf_kms: npt.NDArray[np.float64], peri_alt_km: float, apo_alt_km: float) -> npt.NDArray[np.float64]:
    """Periapsis burn (km/s) from each hyperbola into the lunar orbit of those altitudes."""

def max_bend(vinf_kms: npt.NDArray[np.float64], min_alt_km: float) -> npt.NDArray[np.float64]:
    """Largest bend (rad) at each speed (km/s) with periapsis altitude ``min_alt_km`` (km)."""

def flybys(
    vinf_in: npt.NDArray[np.float64], vinf_out: npt.NDArray[np.float64], min_alt_km: float = 100.0,
    vinf_tol_kms: float = 1e-3,
) -> Dict[str, npt.NDArray[Any]]:
    """Flyby columns of each pair of (n, 2) vectors: ``mismatch_kms``, ``bend_rad``,
    ``max_bend_mean_rad``, ``rp_mean_km``, ``ballistic`` (the SPEC §5 test within
    ``vinf_tol_kms``), ``max_bend_rad``, ``rp_km``, ``dv_kms``."""

def optimize_chain(
    theta_start_deg: float,
    start_vinf_kms: float,
    start_vinf_local: Optional[Sequence[float]],
    departure: Sequence[str],
    vinf_kms: Sequence[float],
    theta0_deg: Sequence[float],
    lat0_deg: Sequence[float],
    tof_days: Sequence[float],
    min_alt_km: float = 100.0,
    capture_orbit_km: Optional[tuple[float, float]] = None,
    min_final_vinf_kms: Optional[float] = None,
    epoch_window_days: Optional[tuple[float, float]] = None,
    max_iterations: Optional[int] = None,
    trust_kms: float = 0.05,
    miss_tol_km: float = 1e-5,
    rtol: Optional[float] = None,
    impact_alt_km: float = 100.0,
) -> Dict[str, Any]:
    """Minimum-delta-v chain of a fixed sequence of legs (SCP with Clarabel); see
    ``moonhop.chains.Chain.optimize``."""

@final
class FamilyPattern:
    """A compiled family pattern (``moonhop_families::pattern``): globs and ``re:`` regexes on
    the whole name; a name matches when any of ``patterns`` does."""

    def __new__(cls, patterns: Sequence[str]) -> "FamilyPattern": ...
    def fullmatch(self, name: str) -> Optional[str]: ...
    def select(self, names: Sequence[str]) -> List[str]: ...

@final
class ChainIndex:
    """The branch segments of a table, built once from its columns (``moonhop_chains::segments``)."""

    def __new__(
        cls,
        name: Sequence[str],
        branch_id: npt.NDArray[np.uint64],
        branch_seq: npt.NDArray[np.uint32],
        vinf_kms: npt.NDArray[np.float64],
        theta0_deg: npt.NDArray[np.float64],
        departure: Sequence[str],
        lat0_deg: npt.NDArray[np.float64],
        tof_days: npt.NDArray[np.float64],
        vinf_f_kms: npt.NDArray[np.float64],
        arrival: Sequence[str],
        lat_f_deg: npt.NDArray[np.float64],
        status: Sequence[str],
    ) -> "ChainIndex": ...
    def __len__(self) -> int: ...
    def on_branch(self, vinf_kms: float, departure: str, theta0_deg: float, branch_id: int, lat0_deg: float,
                  tof_days: float) -> Optional[Tuple[float, float, float]]: ...
    def nearest_level(self, vinf_kms: float) -> Optional[float]:
        """The level nearest ``vinf_kms`` (the lower of two equally near); None without rows."""
    def candidates(self, families: FamilyPattern, vinf_kms: float, theta0_deg: float,
                   departure: Optional[str] = None) -> Dict[str, Any]:
        """Interpolated guesses on the level nearest ``vinf_kms`` (``moonhop_chains::exact``)."""
    def solutions(self, families: FamilyPattern, vinf_kms: float, theta0_deg: float, departure: Optional[str] = None,
                  rtol: Optional[float] = None, miss_tol_km: Optional[float] = None,
                  threads: Optional[int] = None) -> Dict[str, Any]:
        """Every corrected solution (database columns plus ``vinf_steps``); the table's tolerances."""
    def transfer(self, families: FamilyPattern, family: str, vinf_kms: float, theta0_deg: float,
                 departure: Optional[str] = None, tof_days: Optional[float] = None, rtol: Optional[float] = None,
                 miss_tol_km: Optional[float] = None) -> Dict[str, Any]:
        """The one transfer (TOF nearest ``tof_days``, else the shortest) as a one-row dict;
        ``InvalidInputError`` listing the covered theta0 arcs when there is none."""
    @property
    def levels_kms(self) -> List[float]:
        """The table's v-infinity levels, km/s, ascending."""

def search_chains(
    index: ChainIndex,
    theta_deg: float,
    epoch_days: float = 0.0,
    vinf_kms: Optional[float] = None,
    vinf_local_kms: Optional[tuple[float, float]] = None,
    max_legs: int = 3,
    min_legs: int = 1,
    min_alt_km: float = 100.0,
    vinf_tol_kms: float = 0.15,
    max_tof_days: Optional[float] = None,
    max_leg_tof_days: Optional[float] = None,
    families: Optional[Sequence[str]] = None,
    objective: str = "max_vinf",
    top: int = 10,
    beam: int = 200,
    monotone: bool = False,
    max_dv_kms: Optional[float] = None,
    max_total_dv_kms: Optional[float] = None,
    min_final_vinf_kms: Optional[float] = None,
    max_final_vinf_kms: Optional[float] = None,
    max_alt_km: Optional[float] = None,
    max_leg_revs: Optional[int] = None,
) -> Dict[str, Any]:
    """Beam search of chains over ``index``; leg columns with a ``chain`` column, and per
    chain ``score``, ``tof_days_total``, ``dv_kms_total``. See ``moonhop.chains.search``."""

@final
class Ephemeris:
    """An opened DE kernel (``moonhop_ephem``): ``path``, else ``$MOONHOP_EPHEMERIS``, else
    ``skyfield_data/data/de421.bsp`` under the first of ``search_dirs`` that has it."""

    def __new__(cls, path: Optional[Union[str, "os.PathLike[str]"]] = None,
                search_dirs: Sequence[Union[str, "os.PathLike[str]"]] = ...) -> "Ephemeris": ...
    @property
    def path(self) -> str:
        """The kernel's path."""
    @property
    def range_utc(self) -> tuple[str, str]:
        """The first and last dates covered, ISO 8601 UTC."""

def phase_unix_ns(eph: Ephemeris, ns: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    """The solar phase (deg) at Unix times in nanoseconds (UTC)."""

def phase_dates(eph: Ephemeris, dates: Sequence[str]) -> npt.NDArray[np.float64]:
    """The solar phase (deg) at ISO 8601 dates."""

def family_windows(eph: Ephemeris, index: ChainIndex, names: Sequence[str], vinf_kms: float,
                   start: str, end: str) -> Dict[str, Any]:
    """The launch windows of the families ``names`` at the level ``vinf_kms``, as columns
    (see ``moonhop.dates.windows``)."""

def ephemeris_legs(eph: Ephemeris, dates: Sequence[str], names: Sequence[str], vinf_kms: Sequence[float],
                   departures: Sequence[str], theta0_deg: Sequence[float], lat0_deg: Sequence[float],
                   tof_days: Sequence[float], vinf_f_kms: Sequence[float],
                   miss_tol_km: Optional[float] = None) -> Dict[str, Any]:
    """Table legs re-converged in DE421 at their dates, as columns (see ``moonhop.ephemeris``)."""

def ephemeris_states(eph: Ephemeris, date: str, r0_km: Sequence[float], v0_kms: Sequence[float],
                     times_s: Sequence[float], moon_gravity: bool = False
                     ) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """States (n, 6) of a trajectory in DE421 and of the Moon at ``times_s`` after ``date``."""

def ephemeris_chain(eph: Ephemeris, start: str, names: Sequence[str], vinf_kms: Sequence[float],
                    departures: Sequence[str], theta0_deg: Sequence[float], lat0_deg: Sequence[float],
                    tof_days: Sequence[float], vinf_f_kms: Sequence[float], min_alt_km: float,
                    index: Optional[ChainIndex] = None, rtol: Optional[float] = None,
                    miss_tol_km: Optional[float] = None, gravity: bool = False,
                    start_alt_km: Optional[float] = None, capture_alt_km: Optional[float] = None,
                    segment_days: Optional[float] = None, samples_per_segment: int = 40) -> Dict[str, Any]:
    """A model chain's legs re-converged one after the other in DE421, patched flybys; with
    ``gravity``, then flown with the Moon's gravity (in "shot")."""

def fly_chains(eph: Ephemeris, start: str, index: ChainIndex, chain: Sequence[int], names: Sequence[str],
               vinf_kms: Sequence[float], departures: Sequence[str], theta0_deg: Sequence[float],
               lat0_deg: Sequence[float], tof_days: Sequence[float], vinf_f_kms: Sequence[float],
               objective: str, want: int, min_alt_km: float, max_tried: Optional[int] = None,
               capture_alt_km: Optional[float] = None, rtol: Optional[float] = None,
               miss_tol_km: Optional[float] = None, samples_per_segment: int = 40,
               release_tdb_s: Optional[float] = None, release_state: Optional[Sequence[float]] = None,
               release_max_days: float = 60.0, screen: bool = True, max_alt_km: Optional[float] = None,
               max_dv_kms: Optional[float] = None) -> Dict[str, Any]:
    """The candidate chains flown from a date, massless then with the Moon's gravity, until
    ``want`` fly; the tried ones with their outcomes, the best indices by real cost. With a
    release (epoch and state) whose first flyby is at ``start``, flown from the release state.
    With ``screen``, the candidates screened in the model first (outcome ``screened``)."""

def fly_pool(max_tried: Optional[int] = None, screen: bool = True) -> int:
    """Candidates the model search should propose for flights of at most ``max_tried``."""

SWEEP_COLUMNS: List[str]

def sweep_dates(start: str, end: str, step_days: float) -> List[float]:
    """The dates (TDB s) of a launch window: ``start`` then every ``step_days`` of UTC to ``end``."""

def sweep_window(eph: Ephemeris, index: ChainIndex, tdb_s: Sequence[float], vinf_kms: float,
                 objectives: Sequence[str], max_legs: Optional[int] = None, want: int = 5, max_tried: Optional[int] = None,
                 min_alt_km: float = 100.0, rtol: Optional[float] = None, miss_tol_km: Optional[float] = None,
                 progress: bool = True) -> Dict[str, Any]:
    """The best chain that flies from each date and objective: the columns of ``SWEEP_COLUMNS``."""

def ephemeris_se_rot(eph: Ephemeris, tdb_s: Sequence[float], r_km: Sequence[Sequence[float]]) -> npt.NDArray[np.float64]:
    """Geocentric ICRF positions (n, 3) at TDB epochs in the real se-rot frame."""

def sampling_defaults() -> Tuple[float, float]:
    """The default dense sampling (``moonhop_ephem::sampling::Sampling``): (step_fraction, max_step_s)."""

def gravity_samples(eph: Ephemeris, kinds: Sequence[str], tdb_s: Sequence[float],
                    y_in: Sequence[Sequence[float]], y_out: Sequence[Sequence[float]],
                    step_fraction: Optional[float] = None, max_step_s: Optional[float] = None
                    ) -> List[Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]]:
    """A chain flown with the Moon's gravity, from its nodes, densely sampled: (tdb_s, states (n, 6)) per leg."""

def leg_samples(eph: Ephemeris, tdb_s: float, y0: Sequence[float], tof_s: float, moon_gravity: bool = False,
                step_fraction: Optional[float] = None, max_step_s: Optional[float] = None
                ) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """A leg flown in DE421 from ``y0`` at ``tdb_s`` for ``tof_s``, densely sampled: (tdb_s, states (n, 6))."""

def write_oem(path: Union[str, "os.PathLike[str]"],
              segments: Sequence[Tuple[Sequence[float], Sequence[Sequence[float]]]],
              object_name: str, object_id: str, center_name: str = ..., ref_frame: str = ...,
              originator: str = ..., comments: Sequence[str] = ...,
              segment_comments: Optional[Sequence[Sequence[str]]] = None,
              interpolation: Optional[str] = ..., interpolation_degree: int = 7,
              creation_date: Optional[str] = None) -> None:
    """Writes a CCSDS OEM 2.0 KVN file: one segment per (tdb_s, states (n, 6)), TDB epochs;
    defaults: centre ``EARTH``, frame ``ICRF``, originator ``moonhop``, ``LAGRANGE``."""

def first_flyby(eph: Ephemeris, epoch: str, state: Optional[Sequence[float]] = None,
                elements: Optional[Sequence[float]] = None, mu_km3_s2: Optional[float] = None,
                max_days: float = 60.0) -> Dict[str, Any]:
    """A release flown in DE421 to its first lunar periapsis (see ``moonhop.ephemeris.first_flyby``)."""

def next_date_with_phase(eph: Ephemeris, after: str, theta0_deg: float) -> str:
    """The first date at or after ``after`` whose solar phase is ``theta0_deg``."""

def build_plan(
    out: Union[str, "os.PathLike[str]"],
    config_path: Optional[Union[str, "os.PathLike[str]"]] = None,
    config_json: Optional[str] = None,
    force: bool = False,
) -> Dict[str, Any]:
    """Parse and validate a build config (a TOML file or a JSON document, exactly one) and check
    ``out``, without building.

    Keys: ``config_hash`` (SHA-256 hex of the canonical config, as stored in the database),
    ``config_json`` (canonical JSON, every key, defaults filled in), ``config_toml``,
    ``work_items`` (list of ``(id, vinf_kms, departure)``: id, km/s, ``"i"``/``"o"``, in build
    order) and ``out_status``: ``"absent"``, ``"up_to_date"`` (``out`` holds this build) or
    ``"replace"`` (it exists and ``force``). Raises for a bad config or an ``out`` of another
    config (unless ``force``).
    """

def build(
    out: Union[str, "os.PathLike[str]"],
    config_path: Optional[Union[str, "os.PathLike[str]"]] = None,
    config_json: Optional[str] = None,
    threads: Optional[int] = None,
    shard: Optional[str] = None,
    force: bool = False,
    progress: bool = True,
    keep_parts: bool = False,
) -> Dict[str, Any]:
    """Build the database of a config, or its shard ``"K/N"``, into ``out`` (``moonhop build``),
    with the GIL released; resumes from ``OUT.parts/``.

    ``threads``: worker threads, in [1, 1024] (default one per core); ``progress``: progress
    bar on stderr when it is a terminal. Keys: ``out``, ``up_to_date`` (bool), ``items_total``,
    ``items_computed``, ``items_reused`` (work items), ``wall_s`` (s), ``config_hash``, ``kind``
    (``"database"`` or ``"shard"``), ``shard`` (``"K/N"`` or None), ``items`` (ids), ``rows``,
    ``converged``, ``families`` (count), ``names`` (sorted family names), ``branches``,
    ``vinf_levels_kms`` (km/s), ``schema_version``, ``moonhop_version``.
    """

def merge(
    out: Union[str, "os.PathLike[str]"],
    shards: Sequence[Union[str, "os.PathLike[str]"]],
) -> Dict[str, Any]:
    """Merge the shard files of one build into the database ``out`` (``moonhop merge``).

    Refuses shards of different configs, overlapping shards, an incomplete set and an ``out`` of
    another config. Keys as :func:`build` without the ``items_*``, ``up_to_date`` and ``wall_s``.
    """

def spacecraft_preset(name: str) -> Tuple[float, float, float, float, bool]:
    """A spacecraft constant of ``moonhop_ephem::thrust::Spacecraft`` (``lunah_map``, ``horyu_vi``):
    (wet_mass_kg, thrust_n, isp_s, propellant_kg, solar_electric)."""

def spacecraft_check(c: Tuple[float, float, float, float, bool]) -> Tuple[float, float, float]:
    """Checks a spacecraft; returns its dry mass (kg), exhaust speed (km/s), mass flow (kg/s)."""

def spacecraft_delta_v(c: Tuple[float, float, float, float, bool], m_kg: float) -> float:
    """The Δv of thrusting from the wet mass down to ``m_kg``, km/s."""

def horyu_vi_table(n: int) -> str:
    """Horyu-VI's arc table ``n`` (1, 2 or 3) as its paper prints it."""

def arc_table_columns(text: Optional[str] = None, rows: Optional[Sequence[Sequence[float]]] = None) -> Dict[str, Any]:
    """An arc table read from ``text`` or ``rows`` (duration_days, alpha_deg, beta_deg, throttle),
    with each arc's unit direction in ICRF."""

def release_state(epoch: str, state: Optional[Sequence[float]] = None, elements: Optional[Sequence[float]] = None,
                  mu_km3_s2: Optional[float] = None) -> Tuple[float, str, List[float]]:
    """A release's (tdb_s, date UTC, state) from a state or elements with ``mu_km3_s2``."""

def fly_arcs(eph: Ephemeris, c: Tuple[float, float, float, float, bool], tdb_s: float, state: Sequence[float],
             rows: Sequence[Sequence[float]], sun_shift_deg: float = 0.0, coast_after_days: float = 0.0,
             step_fraction: Optional[float] = None, max_step_s: Optional[float] = None) -> Dict[str, Any]:
    """An arc table flown from a release in DE421 with the Moon's gravity (see ``moonhop.lowthrust.fly``)."""

def design_capture(eph: Ephemeris, c: Tuple[float, float, float, float, bool], tdb_s: float, state: Sequence[float],
                   rows: Sequence[Sequence[float]], sun_shift_deg: float = 0.0, periapsis_alt_km: float = 200.0,
                   max_eccentricity: float = 0.95, incl_band_deg: Optional[Tuple[float, float]] = None,
                   segment_days: float = 2.0, duration_bounds: Optional[Tuple[float, float]] = None,
                   objective: str = "propellant", max_iterations: Optional[int] = None, max_trust: Optional[float] = None,
                   feas_tol_km: Optional[float] = None, max_arc_days: Optional[float] = None, min_coast_days: Optional[float] = None,
                   nodes: Optional[Sequence[Sequence[float]]] = None, progress: bool = True) -> Dict[str, Any]:
    """A low-thrust capture designed from a guess arc table (see ``moonhop.lowthrust.capture``)."""

def thrust_arc_segments(tdb_s: Sequence[float], states: Sequence[Sequence[float]], segment: Sequence[int]
                        ) -> Tuple[List[Tuple[List[float], List[List[float]]]], List[List[str]]]:
    """A thrust flight's samples cut into OEM segments, one per thrust segment: (segments, comments)."""
