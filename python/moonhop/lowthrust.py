"""Low thrust (SPEC §10): a spacecraft's electric engine, thrust arcs typed as a table, and
their flight from a release in DE421 with the Moon's gravity.

A :class:`Spacecraft` holds the wet mass, the thrust, the specific impulse, the propellant
that may be used and whether the engine is solar-electric (then it is off wherever any part of
the solar disc is hidden by the Earth or the Moon). A :class:`Release` is a geocentric ICRF
state at an epoch, given as a state or as Keplerian elements with the ``mu`` they were written
with. An :class:`ArcTable` lists arcs as Horyu-VI's trajectory paper prints them (its Tables
1–3): a duration, two angles of an inertial direction (``alpha_deg`` in the ICRF x-y plane
from +x towards +y, ``beta_deg`` above it) and a throttle (0: a coast).

:func:`fly` flies the arcs from the release (Earth, Moon and Sun point masses at DE421's
positions, the Sun optionally moved along its apparent orbit as Horyu-VI's configurations
move it) and returns a :class:`LowThrustFlight`: the sampled trajectory with the mass, the
arcs as flown (split at the shadow switches), the close approaches to the Moon, the
propellant used. :func:`capture` designs a loose lunar capture from a guess table: multiple
shooting over the table cut into segments, solved by sequential convex programming with
Clarabel, and returns a :class:`LowThrustDesign` (the status, the design as a table and its
flight, the end's elements about the Moon, the solve's history). All of it runs in Rust
(``moonhop_ephem::thrust_track``, ``moonhop_ephem::shoot::lowthrust``); this module converts
and draws.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt
import polars as pl

from . import _moonhop
from ._checks import real, switch, text, whole
from ._moonhop import InvalidInputError
from .dates import DateLike, _date_text, _open_ephemeris
from .ephemeris import MU_EARTH_HORYU_KM3S2, FirstFlyby, _six, first_flyby

__all__ = ["ArcTable", "LowThrustDesign", "LowThrustFlight", "MU_EARTH_HORYU_KM3S2", "Release", "Spacecraft", "capture", "fly"]

PathLike = Union[str, "os.PathLike[str]"]

#: Columns of a geocentric ICRF state, km and km/s.
_STATE_COLUMNS = ("x_km", "y_km", "z_km", "vx_kms", "vy_kms", "vz_kms")


@dataclass(frozen=True)
class Spacecraft:
    """A spacecraft with one engine (SPEC §10): ``wet_mass_kg`` at release, ``thrust_n`` at full
    throttle, ``isp_s``, ``propellant_kg`` that may be used (the dry mass is the rest) and
    ``solar_electric`` (no thrust in the shadows of the Earth and the Moon, penumbra included).

    Raises :class:`moonhop.InvalidInputError` (one line, from ``Spacecraft::validate``) for a
    number that is not finite, a wet mass, thrust or Isp that is not > 0, a negative propellant
    or one that is not below the wet mass."""

    wet_mass_kg: float
    thrust_n: float
    isp_s: float
    propellant_kg: float
    solar_electric: bool = True

    def __post_init__(self) -> None:
        for name in ("wet_mass_kg", "thrust_n", "isp_s", "propellant_kg"):
            object.__setattr__(self, name, real(name, getattr(self, name)))
        object.__setattr__(self, "solar_electric", switch("solar_electric", self.solar_electric))
        _moonhop.spacecraft_check(self._tuple())

    @classmethod
    def lunah_map(cls) -> "Spacecraft":
        """LunaH-Map: 14 kg wet with 1.5 kg of propellant, 0.65 mN at 1,200 s, solar-electric
        (``Spacecraft::LUNAH_MAP``)."""
        return cls(*_moonhop.spacecraft_preset("lunah_map"))

    @classmethod
    def horyu_vi(cls) -> "Spacecraft":
        """Horyu-VI: 20 kg, 600 µN at 1,000 s, the 3 kg tank, solar-electric
        (``Spacecraft::HORYU_VI``)."""
        return cls(*_moonhop.spacecraft_preset("horyu_vi"))

    def _tuple(self) -> tuple[float, float, float, float, bool]:
        return (self.wet_mass_kg, self.thrust_n, self.isp_s, self.propellant_kg, self.solar_electric)

    @property
    def dry_mass_kg(self) -> float:
        """The mass without propellant, kg."""
        return float(_moonhop.spacecraft_check(self._tuple())[0])

    @property
    def exhaust_speed_kms(self) -> float:
        """The exhaust speed ``Isp g0`` (g0 = 9.80665 m/s^2), km/s."""
        return float(_moonhop.spacecraft_check(self._tuple())[1])

    @property
    def mass_flow_kg_s(self) -> float:
        """The mass flow at full throttle ``F / (Isp g0)``, kg/s."""
        return float(_moonhop.spacecraft_check(self._tuple())[2])

    def delta_v_kms(self, mass_kg: float) -> float:
        """The velocity change of thrusting from the wet mass down to ``mass_kg``,
        ``c ln(m0 / m)``, km/s."""
        return float(_moonhop.spacecraft_delta_v(self._tuple(), real("mass_kg", mass_kg)))


@dataclass(frozen=True)
class Release:
    """A release ("bus stop"): the geocentric ICRF ``state`` (km, km/s) at ``tdb_s`` (TDB
    seconds past J2000; ``date`` the same in ISO 8601 UTC). Build it with
    :meth:`from_state` or :meth:`from_elements`; :func:`fly` checks it against the kernel (a
    release inside the Earth or the Moon, or outside the kernel's dates, is an
    :class:`moonhop.InvalidInputError`)."""

    date: str
    tdb_s: float
    state: npt.NDArray[np.float64]
    #: The epoch as it was given (ISO 8601 text), for :meth:`first_flyby`.
    epoch: str = ""

    @classmethod
    def from_state(cls, epoch: DateLike, state: Any) -> "Release":
        """The release of a geocentric ICRF state ``(x, y, z, vx, vy, vz)`` (km, km/s) at
        ``epoch`` (an ISO 8601 string, UTC unless it names a time scale such as ``... TDB``, a
        datetime, a date or a numpy datetime64)."""
        e = _date_text("epoch", epoch)
        t, d, y = _moonhop.release_state(e, state=_six("state", state))
        return cls(date=d, tdb_s=float(t), state=np.asarray(y, dtype=np.float64), epoch=e)

    @classmethod
    def from_elements(cls, epoch: DateLike, elements: Any, mu_km3s2: float) -> "Release":
        """The release of Keplerian elements ``(a_km, e, i_deg, raan_deg, argp_deg, nu_deg)``
        about the Earth in EME2000 (taken as ICRF) written with ``mu_km3s2`` (Horyu-VI's Eq. (1):
        :data:`MU_EARTH_HORYU_KM3S2`), at ``epoch`` (as :meth:`from_state`)."""
        mu = real("mu_km3s2", mu_km3s2)
        e = _date_text("epoch", epoch)
        t, d, y = _moonhop.release_state(e, elements=_six("elements", elements), mu_km3_s2=mu)
        return cls(date=d, tdb_s=float(t), state=np.asarray(y, dtype=np.float64), epoch=e)

    def first_flyby(self, max_days: float = 60.0, ephemeris: Optional[PathLike] = None) -> FirstFlyby:
        """The release's ballistic first lunar flyby in DE421 (:func:`moonhop.ephemeris.first_flyby`)."""
        return first_flyby(self.epoch or self.date, state=self.state, max_days=max_days, ephemeris=ephemeris)


@dataclass(frozen=True)
class ArcTable:
    """Thrust arcs typed as a table (``moonhop_ephem::arc_table``): ``arcs`` has one row per arc,
    ``duration_days``, ``alpha_deg``, ``beta_deg``, ``throttle`` (0 a coast), the unit direction
    in ICRF ``dir_x``, ``dir_y``, ``dir_z`` (``(cos a cos b, sin a cos b, sin b)``) and ``frame``
    (``icrf``). Build it with :meth:`parse`, :meth:`from_rows` or :meth:`horyu_vi`."""

    arcs: pl.DataFrame

    @classmethod
    def parse(cls, table: str) -> "ArcTable":
        """Reads a table: one arc per line, ``duration_days alpha_deg beta_deg [throttle]``
        separated by white space or commas, ``#`` comments, an optional header line. Raises
        :class:`moonhop.InvalidInputError` (one line, naming the line) for a malformed one."""
        return cls._of(_moonhop.arc_table_columns(text=text("table", table)))

    @classmethod
    def from_rows(cls, rows: Sequence[Sequence[float]]) -> "ArcTable":
        """The table of ``rows`` of ``(duration_days, alpha_deg, beta_deg)`` or
        ``(duration_days, alpha_deg, beta_deg, throttle)`` (throttle 1 when left out)."""
        out: List[List[float]] = []
        for k, r in enumerate(rows):
            vals = [real(f"rows[{k}]", x) for x in r]
            if len(vals) not in (3, 4):
                raise InvalidInputError(f"invalid arc table row {k} = {list(r)!r}: expected duration_days, alpha_deg, beta_deg [, throttle]")
            out.append(vals + [1.0] if len(vals) == 3 else vals)
        return cls._of(_moonhop.arc_table_columns(rows=out))

    @classmethod
    def horyu_vi(cls, table: int) -> "ArcTable":
        """Horyu-VI's Table 1, 2 or 3 as its trajectory paper prints it (Table 1: the
        ``theta_sm0 = -5.78 deg`` case, the Sun moved by -30 deg)."""
        return cls.parse(_moonhop.horyu_vi_table(whole("table", table)))

    @classmethod
    def _of(cls, cols: Dict[str, Any]) -> "ArcTable":
        df = pl.DataFrame(cols, schema={k: pl.Float64 for k in cols})
        return cls(arcs=df.with_columns(pl.lit("icrf").alias("frame")))

    def rows(self) -> List[List[float]]:
        """The arcs as ``[duration_days, alpha_deg, beta_deg, throttle]`` rows."""
        return [[float(x) for x in r] for r in self.arcs.select("duration_days", "alpha_deg", "beta_deg", "throttle").rows()]

    @property
    def duration_days(self) -> float:
        """The table's length, days."""
        return float(self.arcs["duration_days"].sum())

    def __len__(self) -> int:
        return self.arcs.height


@dataclass(frozen=True)
class LowThrustFlight:
    """An arc table flown from a release (:func:`fly`).

    ``trajectory``: one row per sample, ``tdb_s``, ``date`` (UTC), the geocentric ICRF state
    ``x_km`` ... ``vz_kms``, ``mass_kg``, ``segment`` (the arc flown; at a boundary the next
    one), ``thrusting``, the position in the Sun–Earth rotating frame of the flight's Sun
    (``x_se_km``, ``y_se_km``, ``z_se_km``: x away from the Sun, z along the Sun's apparent
    orbital pole), ``thrust_kms2`` (the thrust acceleration's norm, 0 when off) and
    ``sun_gradient_kms2`` (the norm of the Sun's gradient acceleration, Horyu-VI's Eq. (9)).
    ``arcs``: the arcs as flown, each input arc split at the shadow switches: ``segment``,
    ``start_tdb_s``, ``end_tdb_s``, ``start_date``, ``end_date`` (UTC), ``thrusting``,
    ``shadow`` (``earth``/``moon`` where the shadow kept the engine off), ``throttle`` (0
    where off), ``frame``, ``dir_x``, ``dir_y``, ``dir_z`` (unit, ICRF; zero for a coast).
    ``approaches``: every local minimum of the distance to the Moon (and the sample inside it of
    an impact): ``date``, ``tdb_s``, ``since_release_days``, ``distance_km``, ``alt_km`` (above
    1737.4 km), ``ecc`` and ``vinf_kms`` (osculating selenocentric, DE421's GM of the Moon; NaN
    v-infinity when bound), ``impact``, ``inside_soi`` (within the Moon's sphere of influence),
    ``state`` (geocentric r, v, m). ``shadows``: the shadow
    crossings (``date``, ``tdb_s``, ``segment``, ``entering``, ``body``). ``status``:
    ``completed``, ``propellant_exhausted``, ``moon_impact`` or ``earth_impact``."""

    spacecraft: Spacecraft
    release: Release
    table: ArcTable
    status: str
    sun_shift_deg: float
    theta_sm0_deg: float
    burn_days: float
    end_tdb_s: float
    end_state: npt.NDArray[np.float64]
    trajectory: pl.DataFrame
    arcs: pl.DataFrame
    approaches: pl.DataFrame
    shadows: pl.DataFrame

    @property
    def propellant_kg(self) -> float:
        """Propellant used, ``m0 - m(tf)``, kg."""
        return float(self.spacecraft.wet_mass_kg - self.end_state[6])

    @property
    def delta_v_kms(self) -> float:
        """The Δv of the thrusting, ``c ln(m0 / m(tf))``, km/s."""
        return self.spacecraft.delta_v_kms(float(self.end_state[6]))

    @property
    def tof_days(self) -> float:
        """From the release to the end of the flight, days."""
        return (self.end_tdb_s - self.release.tdb_s) / 86_400.0

    @property
    def mass(self) -> pl.DataFrame:
        """The mass history: ``tdb_s``, ``date``, ``mass_kg``."""
        return self.trajectory.select("tdb_s", "date", "mass_kg")

    def _oem_segments(self) -> Any:
        """One OEM segment per input arc (``moonhop_ephem::oem::thrust_arc_segments``)."""
        tr = self.trajectory
        return _moonhop.thrust_arc_segments(tr["tdb_s"].to_list(), tr.select(_STATE_COLUMNS).to_numpy().tolist(),
                                            tr["segment"].to_list())

    def to_oem(self, path: PathLike, object_name: str = "MOONHOP", object_id: str = "MOONHOP", *,
               comments: Sequence[str] = (), interpolation: Optional[str] = "LAGRANGE",
               interpolation_degree: int = 7, creation_date: Optional[str] = None) -> None:
        """Writes the trajectory as a CCSDS OEM 2.0 file (KVN; ``moonhop_ephem::oem``, as the
        chains write theirs): centre EARTH, frame ICRF, time system TDB, one segment per input
        arc. The mass is not in the file (an OEM carries states only); :meth:`to_parquet`
        keeps it."""
        segs, labels = self._oem_segments()
        head = [f"moonhop: low-thrust arcs flown in DE421 with the Moon's gravity, Sun moved {self.sun_shift_deg:g} deg",
                f"propellant {self.propellant_kg:.6f} kg; the mass is not in this file (see the Parquet export)"]
        _moonhop.write_oem(os.fspath(path), segs, str(object_name), str(object_id),
                           comments=head + [str(c) for c in comments], segment_comments=labels,
                           interpolation=interpolation, interpolation_degree=int(interpolation_degree),
                           creation_date=creation_date)

    def to_parquet(self, path: PathLike) -> None:
        """Writes :attr:`trajectory` as a Parquet file whose key-value metadata holds the frame
        (``ref_frame`` ICRF, ``center_name`` EARTH, ``time_system`` TDB), the spacecraft, the
        arcs as flown and the approaches (JSON), ``status`` and ``sun_shift_deg``."""
        sc = self.spacecraft
        meta = {"ref_frame": "ICRF", "center_name": "EARTH", "time_system": "TDB", "status": self.status,
                "sun_shift_deg": repr(self.sun_shift_deg),
                "spacecraft": json.dumps({"wet_mass_kg": sc.wet_mass_kg, "thrust_n": sc.thrust_n, "isp_s": sc.isp_s,
                                          "propellant_kg": sc.propellant_kg, "solar_electric": sc.solar_electric}),
                "moonhop_arcs": self.arcs.write_json(), "moonhop_approaches": self.approaches.drop("state").write_json()}
        self.trajectory.write_parquet(os.fspath(path), metadata=meta)

    def summary(self) -> str:
        """The arcs as flown, the close approaches and the propellant, as text."""
        lines = [f"release {self.release.date}; Sun moved {self.sun_shift_deg:g} deg (theta_sm0 {self.theta_sm0_deg:+.3f} deg); "
                 f"status {self.status}",
                 f"{'arc':>3} {'start (UTC)':<24} {'end (UTC)':<24} {'days':>8} {'engine':<14} {'dir_x':>8} {'dir_y':>8} {'dir_z':>8}"]
        for r in self.arcs.iter_rows(named=True):
            eng = "on" if r["thrusting"] else ("off (shadow: " + r["shadow"] + ")" if r["shadow"] else "coast")
            lines.append(f"{r['segment'] + 1:>3} {r['start_date']:<24} {r['end_date']:<24} "
                         f"{(r['end_tdb_s'] - r['start_tdb_s']) / 86_400.0:>8.3f} {eng:<14} "
                         f"{r['dir_x']:>8.4f} {r['dir_y']:>8.4f} {r['dir_z']:>8.4f}")
        lines.append(f"{'#':>3} {'closest to the Moon (UTC)':<24} {'day':>8} {'distance km':>12} {'altitude km':>12} {'e':>8}")
        for k, r in enumerate(self.approaches.iter_rows(named=True)):
            note = " (impact)" if r["impact"] else ""
            lines.append(f"{k + 1:>3} {r['date']:<24} {r['since_release_days']:>8.3f} {r['distance_km']:>12.1f} "
                         f"{r['alt_km']:>12.1f} {r['ecc']:>8.4f}{note}")
        lines.append(f"propellant {self.propellant_kg:.4f} kg of {self.spacecraft.propellant_kg:g}; engine on "
                     f"{self.burn_days:.3f} d of {self.tof_days:.3f} d; {self.shadows.height} shadow crossings")
        return "\n".join(lines)

    def plot_trajectory(self, frame: str = "icrf", ax: Any = None) -> Any:
        """The trajectory, thrust arcs drawn thicker (:func:`moonhop.plot.lowthrust_trajectory`)."""
        from . import plot

        return plot.lowthrust_trajectory(self, frame=frame, ax=ax)

    def plot_accelerations(self, ax: Any = None) -> Any:
        """Thrust and solar-gradient accelerations over time (:func:`moonhop.plot.lowthrust_accelerations`)."""
        from . import plot

        return plot.lowthrust_accelerations(self, ax=ax)

    def plot_mass(self, ax: Any = None) -> Any:
        """The mass over time (:func:`moonhop.plot.lowthrust_mass`)."""
        from . import plot

        return plot.lowthrust_mass(self, ax=ax)


def fly(spacecraft: Spacecraft, release: Release, arcs: ArcTable, sun_shift_deg: float = 0.0, *,
        coast_after_days: float = 0.0, step_fraction: Optional[float] = None, max_step_s: Optional[float] = None,
        ephemeris: Optional[PathLike] = None) -> LowThrustFlight:
    """Flies ``arcs`` from ``release`` with ``spacecraft`` (its wet mass at release) in DE421
    with the Moon's gravity (``moonhop_ephem::thrust_track::fly_release``).

    Args:
        spacecraft: the :class:`Spacecraft`.
        release: the :class:`Release`.
        arcs: the :class:`ArcTable`, flown one arc after the other.
        sun_shift_deg: move the Sun along its apparent orbit by this step of true anomaly
            from its DE421 position at the release (Horyu-VI's configurations; 0: DE421's).
        coast_after_days: a coast flown after the last arc (an extra row of the flown table).
        step_fraction, max_step_s: the sampling (a fraction of the local time scale, default
            0.05, at most ``max_step_s``, default 3600 s).
        ephemeris: the kernel (default: found as :func:`moonhop.dates.ephemeris` finds it).

    Raises :class:`moonhop.InvalidInputError` (one line) for a release inside the Earth or the
    Moon or outside the kernel's dates, a flight past the kernel's last date, a bad arc or
    setting."""
    if not isinstance(spacecraft, Spacecraft):
        raise InvalidInputError(f"invalid spacecraft = {spacecraft!r}: expected a moonhop.lowthrust.Spacecraft")
    if not isinstance(release, Release):
        raise InvalidInputError(f"invalid release = {release!r}: expected a moonhop.lowthrust.Release")
    if not isinstance(arcs, ArcTable):
        raise InvalidInputError(f"invalid arcs = {arcs!r}: expected a moonhop.lowthrust.ArcTable")
    shift = real("sun_shift_deg", sun_shift_deg)
    coast = real("coast_after_days", coast_after_days)
    eph = _open_ephemeris(ephemeris)
    d = _moonhop.fly_arcs(eph, spacecraft._tuple(), float(release.tdb_s), [float(x) for x in release.state], arcs.rows(),
                          sun_shift_deg=shift, coast_after_days=coast,
                          step_fraction=None if step_fraction is None else real("step_fraction", step_fraction),
                          max_step_s=None if max_step_s is None else real("max_step_s", max_step_s))
    s = d["samples"]
    y = np.asarray(s["y"], dtype=np.float64)
    se = np.asarray(s["r_se_rot_km"], dtype=np.float64)
    traj = pl.DataFrame({"tdb_s": np.asarray(s["tdb_s"]), "date": s["date"],
                         **{k: y[:, i] for i, k in enumerate(_STATE_COLUMNS)}, "mass_kg": y[:, 6],
                         "segment": pl.Series(s["segment"], dtype=pl.Int64), "thrusting": pl.Series(s["thrusting"], dtype=pl.Boolean),
                         "x_se_km": se[:, 0], "y_se_km": se[:, 1], "z_se_km": se[:, 2],
                         "thrust_kms2": np.asarray(s["thrust_kms2"]), "sun_gradient_kms2": np.asarray(s["sun_gradient_kms2"])})
    a = d["arcs"]
    flown = pl.DataFrame({**a, "shadow": pl.Series(a["shadow"], dtype=pl.String)},
                         schema_overrides={"segment": pl.Int64, "thrusting": pl.Boolean})
    ap = d["approaches"]
    approaches = pl.DataFrame({**{k: v for k, v in ap.items() if k != "state"},
                               "state": pl.Series(ap["state"], dtype=pl.Array(pl.Float64, 7))},
                              schema_overrides={"tdb_s": pl.Float64, "since_release_days": pl.Float64, "distance_km": pl.Float64,
                                                "alt_km": pl.Float64, "ecc": pl.Float64, "vinf_kms": pl.Float64,
                                                "impact": pl.Boolean, "inside_soi": pl.Boolean, "date": pl.String})
    sh = d["shadows"]
    shadows = pl.DataFrame(sh, schema_overrides={"tdb_s": pl.Float64, "date": pl.String, "segment": pl.Int64,
                                                 "entering": pl.Boolean, "body": pl.String})
    table = arcs
    if coast > 0.0:
        table = ArcTable.from_rows(arcs.rows() + [[coast, 0.0, 0.0, 0.0]])
    return LowThrustFlight(spacecraft=spacecraft, release=release, table=table, status=str(d["status"]),
                           sun_shift_deg=float(d["sun_shift_deg"]), theta_sm0_deg=float(d["theta_sm0_deg"]),
                           burn_days=float(d["burn_s"]) / 86_400.0, end_tdb_s=float(d["end_tdb_s"]),
                           end_state=np.asarray(d["end_state"], dtype=np.float64), trajectory=traj, arcs=flown,
                           approaches=approaches, shadows=shadows)



@dataclass(frozen=True)
class LowThrustDesign:
    """A low-thrust capture designed by :func:`capture`.

    ``status``: ``converged`` (every row of the transcription within its tolerance and no
    convex step lowers the merit), ``max_iterations``, ``infeasible`` or
    ``propellant_exceeded``. ``table``: the design as an :class:`ArcTable` (one row per
    segment of the transcription, ICRF); ``flight``: that table flown from the release by
    :func:`fly` (the trajectory, the arcs as flown, the approaches, OEM and Parquet exports,
    the plots). ``end``: the end's osculating elements about DE421's Moon at the design's last
    node (``alt_km``, ``radial_speed_kms``, ``eccentricity``, ``incl_lunar_equator_deg``).
    ``nodes``: the multiple-shooting nodes (``tdb_s``, the state ``x_km`` ... ``vz_kms`` and
    ``mass_kg``; the release first). ``history``: one row per convex step (``merit``,
    ``max_defect_km``, ``propellant_kg``, ``trust_radius``, ``accepted``, ``worst_row``: where
    the largest row is, ``7 k + i`` for component ``i`` (x, y, z, vx, vy, vz, m) of segment
    ``k``'s defect, then the capture's rows: altitude, radial speed, eccentricity,
    inclination)."""

    spacecraft: Spacecraft
    release: Release
    sun_shift_deg: float
    status: str
    iterations: int
    propellant_kg: float
    tof_days: float
    max_defect_km: float
    end: Dict[str, float]
    table: ArcTable
    nodes: pl.DataFrame
    history: pl.DataFrame
    flight: LowThrustFlight

    def warm_nodes(self) -> List[List[float]]:
        """The nodes after the release, for ``capture(..., nodes=...)`` (a warm start)."""
        return [[float(x) for x in r] for r in self.nodes.drop("tdb_s").slice(1).rows()]

    def summary(self) -> str:
        """The solve's outcome, the end's elements and the flight of the table, as text."""
        e = self.end
        head = [f"capture design: status {self.status} after {self.iterations} iterations; largest row {self.max_defect_km:.3g} km",
                f"time of flight {self.tof_days:.3f} d; propellant {self.propellant_kg:.4f} kg of {self.spacecraft.propellant_kg:g}",
                f"end: altitude {e['alt_km']:.3f} km, radial speed {e['radial_speed_kms'] * 1e3:.4f} m/s, "
                f"e {e['eccentricity']:.4f}, inclination to the lunar equator {e['incl_lunar_equator_deg']:.2f} deg"]
        return "\n".join(head + [self.flight.summary()])


def capture(spacecraft: Spacecraft, release: Release, guess: ArcTable, sun_shift_deg: float = 0.0, *,
            periapsis_alt_km: float = 200.0, max_eccentricity: float = 0.95,
            incl_band_deg: Optional[Sequence[float]] = None, segment_days: float = 2.0,
            duration_bounds: Optional[Sequence[float]] = None, objective: str = "propellant",
            max_iterations: Optional[int] = None, max_trust: Optional[float] = None,
            feas_tol_km: Optional[float] = None,
            max_arc_days: Optional[float] = None, min_coast_days: Optional[float] = None,
            nodes: Optional[Sequence[Sequence[float]]] = None, progress: bool = True,
            ephemeris: Optional[PathLike] = None) -> LowThrustDesign:
    """Designs a loose lunar capture from ``release`` with ``spacecraft``: multiple shooting
    over the ``guess`` arc table cut into segments of at most ``segment_days`` (each duration
    free within ``duration_bounds`` times its guess, default ``(0.05, 2)``), solved by
    sequential convex programming with Clarabel (``moonhop_ephem::shoot::lowthrust``) in DE421
    with the Moon's gravity, the Sun moved by ``sun_shift_deg``.

    The end is a periapsis ``periapsis_alt_km`` above the Moon with an osculating eccentricity
    of at most ``max_eccentricity`` (< 1), and an inclination to the lunar equator within
    ``incl_band_deg`` (``(lo, hi)`` deg) when given. ``objective``: ``propellant`` or
    ``time_of_flight``. ``max_iterations`` (default 1,000), ``max_trust``: the largest trust
    radius (in the unknowns' scales: 1,000 km, 10 m/s, 0.1 kg, 6 h; default 16),
    ``feas_tol_km``: the rows' tolerance (velocity rows are km/s times 1e5 s, mass rows kg
    times 1e4; default 1e-3): ``Settings::design()``'s. ``max_arc_days``/``min_coast_days``: the
    operations' longest arc and shortest coast. ``nodes``: a warm start
    (:meth:`LowThrustDesign.warm_nodes` of a design over the same ``guess`` and
    ``segment_days``). A progress bar on stderr when ``progress`` and stderr is a terminal.

    Raises :class:`moonhop.InvalidInputError` (one line) for bad input (the spacecraft, the
    release, an arc, a capture altitude outside the Moon's sphere of influence, an
    eccentricity not in [0, 1), a setting); how the solve ended is the design's ``status``."""
    for name, value, want in (("spacecraft", spacecraft, Spacecraft), ("release", release, Release), ("guess", guess, ArcTable)):
        if not isinstance(value, want):
            raise InvalidInputError(f"invalid {name} = {value!r}: expected a moonhop.lowthrust.{want.__name__}")
    band = None
    if incl_band_deg is not None:
        if len(incl_band_deg) != 2:
            raise InvalidInputError(f"invalid incl_band_deg = {incl_band_deg!r}: expected (lo, hi) in degrees")
        band = (real("incl_band_deg[0]", incl_band_deg[0]), real("incl_band_deg[1]", incl_band_deg[1]))
    bounds = None
    if duration_bounds is not None:
        if len(duration_bounds) != 2:
            raise InvalidInputError(f"invalid duration_bounds = {duration_bounds!r}: expected (lo, hi)")
        bounds = (real("duration_bounds[0]", duration_bounds[0]), real("duration_bounds[1]", duration_bounds[1]))
    shift = real("sun_shift_deg", sun_shift_deg)
    eph = _open_ephemeris(ephemeris)
    d = _moonhop.design_capture(
        eph, spacecraft._tuple(), float(release.tdb_s), [float(x) for x in release.state], guess.rows(),
        sun_shift_deg=shift, periapsis_alt_km=real("periapsis_alt_km", periapsis_alt_km),
        max_eccentricity=real("max_eccentricity", max_eccentricity), incl_band_deg=band,
        segment_days=real("segment_days", segment_days),
        duration_bounds=bounds, objective=text("objective", objective),
        max_iterations=None if max_iterations is None else whole("max_iterations", max_iterations),
        max_trust=None if max_trust is None else real("max_trust", max_trust),
        feas_tol_km=None if feas_tol_km is None else real("feas_tol_km", feas_tol_km),
        max_arc_days=None if max_arc_days is None else real("max_arc_days", max_arc_days),
        min_coast_days=None if min_coast_days is None else real("min_coast_days", min_coast_days),
        nodes=None if nodes is None else [[real("nodes", x) for x in n] for n in nodes],
        progress=switch("progress", progress))
    table = ArcTable.from_rows(d["rows"])
    y = np.asarray(d["nodes"], dtype=np.float64)
    nodes_df = pl.DataFrame({"tdb_s": np.asarray(d["node_tdb_s"], dtype=np.float64),
                             **{k: y[:, i] for i, k in enumerate(_STATE_COLUMNS)}, "mass_kg": y[:, 6]})
    history = pl.DataFrame(d["history"], schema={"merit": pl.Float64, "max_defect_km": pl.Float64, "propellant_kg": pl.Float64,
                                                 "trust_radius": pl.Float64, "accepted": pl.Boolean, "worst_row": pl.Int64})
    flight = fly(spacecraft, release, table, shift, ephemeris=ephemeris)
    return LowThrustDesign(spacecraft=spacecraft, release=release, sun_shift_deg=shift, status=str(d["status"]),
                           iterations=int(d["iterations"]), propellant_kg=float(d["propellant_kg"]),
                           tof_days=float(d["tof_s"]) / 86_400.0, max_defect_km=float(d["max_defect_km"]),
                           end={k: float(v) for k, v in d["end"].items()}, table=table, nodes=nodes_df,
                           history=history, flight=flight)
