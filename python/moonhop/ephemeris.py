"""Table legs flown in the real ephemeris: DE421, 3-D, Earth, Moon and Sun point masses (SPEC §8).

A leg of the tables lives in the idealised model (circular coplanar Moon and Sun). At a date
whose solar phase is the leg's ``theta0_deg``, :func:`reconverge` starts from the table's
``(lat0, TOF)`` with ``beta = 0`` and corrects ``(lat0, beta, TOF)`` until the leg, flown in
DE421 with a massless Moon, meets the real Moon (miss below ``miss_tol_km``, 1e-4 km by
default). The corrector is a trust-region Newton; where it fails or lands on another family it
continues the leg from the model (laid on the real Moon's orbital plane at the date) to DE421
in a homotopy parameter. All of it runs in Rust (``moonhop-ephem``); this module converts.

Each re-converged leg is a row: ``date`` (departure, ISO 8601 UTC, to the millisecond),
``tdb_s`` (the same, exactly: TDB seconds past J2000), ``status``
(``converged``: in the table's family; ``family_changed``: converged in another family, i.e.
another arrival subscript, or revolutions that do not pair up with the table leg's within
5 d once the real Moon's distance swing is set aside; ``impact``: its perigee is inside the
Earth; ``failed``), ``method`` (``direct`` or ``homotopy``) and ``homotopy_steps``, ``name``
(the solution's family: the table's when it kept it), ``flown_name`` (the name the DE421
flight gives by the tables' rule with the Moon's instantaneous distance; it differs from
``name`` where the swing of that distance adds or moves a revolution break of a leg that
kept its family),
``lat0_deg``, ``beta_deg`` (out of the Moon's orbital plane), ``tof_days``, ``miss_km``, the
departure state ``r0_km``, ``v0_kms`` (geocentric ICRF), the arrival excess velocity
``vinf_f_icrf_kms`` (ICRF), ``vinf_f_kms``, ``lat_f_deg``, ``beta_f_deg``, ``arrival``,
``min_perigee_km``, ``theta_f_deg`` (the real solar phase at the arrival), ``arrival_date``,
``iterations``, and the changes from the table ``d_lat0_deg``,
``d_tof_days``, ``d_vinf_f_kms``.

A release ("bus stop": a geocentric state or Keplerian elements at an epoch) is flown with the
Moon's gravity to its first lunar flyby by :func:`first_flyby` (:class:`FirstFlyby`), whose
:meth:`FirstFlyby.encounter` is where a chain search starts.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt
import polars as pl

from . import _moonhop
from ._checks import real
from ._moonhop import InvalidInputError
from ._encounter import Encounter
from .dates import DateLike, _date_text, _open_ephemeris

#: Columns of a geocentric ICRF state, km and km/s.
_STATE_COLUMNS = ("x_km", "y_km", "z_km", "vx_kms", "vy_kms", "vz_kms")

__all__ = ["EphemerisLeg", "EphemerisChain", "FirstFlyby", "GravityChain", "chain", "first_flyby", "reconverge", "reconverge_many",
           "states", "LEG_FIELDS", "MU_EARTH_HORYU_KM3S2"]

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
    tdb_s: float
    status: str
    method: str
    homotopy_steps: int
    name: str
    flown_name: str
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
    theta_f_deg: float
    arrival_date: str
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
    keys = _STATE_COLUMNS
    cols = {"t_days": t} | {k: y[:, i] for i, k in enumerate(keys)} | {"moon_" + k: m[:, i] for i, k in enumerate(keys)}
    return pl.DataFrame(cols)


@dataclass(frozen=True)
class GravityChain:
    """A chain flown in DE421 with the Moon's gravity on (``Chain.to_ephemeris(date,
    gravity=True)``): multiple shooting between lunar periapses from the patched chain, the
    impulses minimised (``moonhop_ephem::shoot``).

    ``status``: ``converged`` (flyable, no step lowers the impulses any more),
    ``max_iterations`` (flyable, the optimisation's budget spent) or ``infeasible`` (no flyable
    chain was found near the patched one; the other fields then describe the last iterate).
    ``periapses``: one row per lunar periapsis, ``kind`` (``release``, ``flyby``, ``end``),
    ``date``, ``tdb_s``, ``alt_km``, ``dv_kms`` (the impulse there, along the velocity),
    ``speed_in_kms`` / ``speed_out_kms`` (relative to the Moon; at the release, "in" is the
    nominal release before its impulse), ``vinf_in_kms`` / ``vinf_out_kms`` (osculating),
    ``incl_lunar_equator_deg``, ``incl_ecliptic_deg`` (of the hyperbola's plane), ``b_t_km``,
    ``b_r_km`` (the B-plane parameters of the osculating selenocentric hyperbola: on its
    outgoing asymptote at the release, its incoming one elsewhere; ``T = S x k / |S x k|`` with
    ``S`` the asymptote's direction and ``k`` the ICRF pole, ``R = S x T``).
    ``trajectory``: ``tdb_s``, ``date`` and the geocentric ICRF state ``x_km`` ... ``vz_kms``.
    ``nodes``: the shooting's nodes, ``kind`` (the periapses', ``free`` and, for a chain from a
    release state, ``deployment`` first), ``date``, ``tdb_s`` and the
    states arriving and leaving (``y_in``, ``y_out``: lists of six)."""

    status: str
    periapses: pl.DataFrame
    trajectory: pl.DataFrame
    nodes: pl.DataFrame
    #: Sum of the impulses at the release and the flybys, km/s (a capture burn is not counted).
    total_dv_kms: float
    #: The same sum at the first flyable chain found, before the impulses were minimised.
    restored_dv_kms: float
    max_pos_defect_km: float
    max_vel_defect_kms: float
    newton_steps: int
    scp_steps: int
    #: The kernel it was flown in (None: the default one).
    ephemeris: Optional[str] = None
    #: The correction manoeuvre at a release state (a chain from
    #: :meth:`FirstFlyby.encounter`; included in ``total_dv_kms``), km/s; 0 otherwise.
    deploy_dv_kms: float = 0.0
    #: True when the restoration with the Moon's full gravity found no flyable chain and the one
    #: that turned the Moon's gravity on in steps did (``moonhop_ephem::shoot::GRAVITY_RAMP``).
    gravity_ramp: bool = False

    @property
    def ok(self) -> bool:
        """A flyable chain was found (``converged`` or ``max_iterations``)."""
        return self.status != "infeasible"

    def se_rot(self, ephemeris: Optional[PathLike] = None) -> pl.DataFrame:
        """:attr:`trajectory` in the real ``se-rot`` frame (see :meth:`EphemerisChain.se_rot`):
        ``tdb_s``, ``x_km``, ``y_km``, ``z_km``."""
        t = self.trajectory
        r = np.column_stack([t["x_km"].to_numpy(), t["y_km"].to_numpy(), t["z_km"].to_numpy()])
        p = _moonhop.ephemeris_se_rot(_open_ephemeris(self.ephemeris if ephemeris is None else ephemeris),
                                      t["tdb_s"].to_list(), r.tolist())
        return pl.DataFrame({"tdb_s": t["tdb_s"], "x_km": p[:, 0], "y_km": p[:, 1], "z_km": p[:, 2]})

    def samples(self, step_fraction: Optional[float] = None, max_step_s: Optional[float] = None,
                ephemeris: Optional[PathLike] = None) -> pl.DataFrame:
        """The trajectory flown again from :attr:`nodes` and sampled densely enough to be
        interpolated (``moonhop_ephem::sampling``: steps of ``step_fraction`` of the local time
        scale, default 0.05, at most ``max_step_s``, default 3600 s): ``leg`` (1 from the release
        on; each leg from a periapsis, its state after the impulse, to the next, its state
        before), ``tdb_s`` and the geocentric ICRF state ``x_km`` ... ``vz_kms``."""
        arcs = self._arcs(step_fraction, max_step_s, ephemeris)
        legs = np.concatenate([np.full(len(t), k + 1, dtype=np.int64) for k, (t, _) in enumerate(arcs)])
        t = np.concatenate([a[0] for a in arcs])
        y = np.concatenate([a[1] for a in arcs])
        return pl.DataFrame({"leg": legs, "tdb_s": t, **{k: y[:, i] for i, k in enumerate(_STATE_COLUMNS)}})

    def _arcs(self, step_fraction: Optional[float], max_step_s: Optional[float],
              ephemeris: Optional[PathLike]) -> List[Any]:
        if not self.ok:
            raise InvalidInputError(f"invalid chain: it did not fly (status {self.status}), there is no trajectory to sample")
        n = self.nodes
        return list(_moonhop.gravity_samples(
            _open_ephemeris(self.ephemeris if ephemeris is None else ephemeris), n["kind"].to_list(),
            n["tdb_s"].to_list(), n["y_in"].to_list(), n["y_out"].to_list(),
            step_fraction=None if step_fraction is None else real("step_fraction", step_fraction),
            max_step_s=None if max_step_s is None else real("max_step_s", max_step_s)))

    def _comments(self) -> List[str]:
        out = [f"moonhop: a chain flown in DE421 with the Moon's gravity (Earth, Moon, Sun point masses), "
               f"status {self.status}, impulses {self.total_dv_kms * 1e3:.3f} m/s",
               "periapses (B-plane: T = S x k / |S x k|, k the ICRF pole, R = S x T; outgoing asymptote "
               "at the release, incoming elsewhere):"]
        for r in self.periapses.iter_rows(named=True):
            out.append(f"  {r['kind']} {r['date']} alt {r['alt_km']:.3f} km dv {r['dv_kms'] * 1e3:.3f} m/s "
                       f"B.T {r['b_t_km']:.3f} km B.R {r['b_r_km']:.3f} km")
        return out

    def to_oem(self, path: PathLike, object_name: str = "MOONHOP", object_id: str = "MOONHOP", *,
               comments: Sequence[str] = (), originator: str = "moonhop", interpolation: Optional[str] = "LAGRANGE",
               interpolation_degree: int = 7, step_fraction: Optional[float] = None,
               max_step_s: Optional[float] = None, creation_date: Optional[str] = None,
               ephemeris: Optional[PathLike] = None) -> None:
        """Writes the flown trajectory as a CCSDS OEM 2.0 file (KVN; ``moonhop_ephem::oem``): centre
        EARTH, frame ICRF, time system TDB, one segment per leg (:meth:`samples`), the periapses
        with their B-plane parameters and ``comments`` as header comments. GMAT and STK read it
        (``INTERPOLATION = LAGRANGE``, degree 7 by default; ``HERMITE`` or ``None`` otherwise)."""
        arcs = self._arcs(step_fraction, max_step_s, ephemeris)
        kinds = self.periapses["kind"].to_list()
        _moonhop.write_oem(os.fspath(path), [(t.tolist(), y.tolist()) for t, y in arcs], str(object_name), str(object_id),
                           originator=str(originator), comments=self._comments() + [str(c) for c in comments],
                           segment_comments=[[f"leg {k + 1}: {a} -> {b}"] for k, (a, b) in enumerate(zip(kinds, kinds[1:]))],
                           interpolation=interpolation, interpolation_degree=int(interpolation_degree),
                           creation_date=creation_date)

    def to_parquet(self, path: PathLike, step_fraction: Optional[float] = None, max_step_s: Optional[float] = None,
                   ephemeris: Optional[PathLike] = None) -> None:
        """Writes :meth:`samples` as a Parquet file whose key-value metadata holds the periapses
        (``moonhop_periapses``: :attr:`periapses` as JSON, with their B-plane parameters), the
        frame (``ref_frame`` ICRF, ``center_name`` EARTH, ``time_system`` TDB: ``tdb_s`` is TDB
        seconds past J2000), ``status`` and ``total_dv_kms``."""
        meta = {"moonhop_periapses": self.periapses.write_json(), "ref_frame": "ICRF", "center_name": "EARTH",
                "time_system": "TDB", "status": self.status, "total_dv_kms": repr(self.total_dv_kms)}
        self.samples(step_fraction, max_step_s, ephemeris).write_parquet(os.fspath(path), metadata=meta)

    @staticmethod
    def _from_rust(d: Mapping[str, Any], ephemeris: Optional[str]) -> "GravityChain":
        tr = d["trajectory"]
        y = np.asarray(tr["y"])
        t = np.asarray(tr["tdb_s"])
        traj = pl.DataFrame({"tdb_s": t, **{k: y[:, i] for i, k in enumerate(_STATE_COLUMNS)}})
        nd = d["nodes"]
        nodes = pl.DataFrame({"kind": nd["kind"], "date": nd["date"], "tdb_s": np.asarray(nd["tdb_s"]),
                              "y_in": np.asarray(nd["y_in"]).tolist(), "y_out": np.asarray(nd["y_out"]).tolist()})
        return GravityChain(status=str(d["status"]), periapses=pl.DataFrame(dict(d["periapses"])), trajectory=traj,
                            nodes=nodes, total_dv_kms=float(d["total_dv_kms"]),
                            restored_dv_kms=float(d["restored_dv_kms"]), max_pos_defect_km=float(d["max_pos_defect_km"]),
                            max_vel_defect_kms=float(d["max_vel_defect_kms"]), newton_steps=int(d["newton_steps"]),
                            scp_steps=int(d["scp_steps"]), ephemeris=ephemeris,
                            deploy_dv_kms=float(d.get("deploy_dv_kms", 0.0)),
                            gravity_ramp=bool(d.get("gravity_ramp", False)))


@dataclass(frozen=True)
class EphemerisChain:
    """A model chain flown in DE421 from a start date (:meth:`moonhop.chains.Chain.to_ephemeris`):
    its legs re-converged one after the other with a massless Moon, each departing when the
    previous one really arrives, and patched-conic flybys between them (the bend is the 3-D
    angle between the real incoming and outgoing v-infinity vectors).

    ``legs``: one row per leg (the columns of :func:`reconverge_many`, plus ``leg``,
    ``table_name`` and ``table_theta0_deg``: the table leg it started from, the model chain's
    for the first leg, the same family's at the real arrival phase of the previous leg after). ``flybys``: one row per flyby between legs: ``leg`` (the leg it starts),
    ``date``, ``tdb_s``, ``vinf_in_kms``, ``vinf_out_kms``, ``bend_deg``, ``alt_km`` (the periapsis the
    bend needs), ``dv_kms`` (the periapsis impulse, at ``min_alt_km`` where the bend needs a
    lower periapsis), ``feasible``, ``incl_lunar_equator_deg``, ``incl_ecliptic_deg`` (of the
    hyperbola's plane), ``model_dv_kms`` (the same flyby's impulse in the model chain) and the
    ICRF vectors. ``lost_leg``: the first leg that did not re-converge (the chain stops there:
    the leg failed or changed family, or its real departure phase drifted more than 8 deg from
    the model's), ``lost_reason`` says which."""

    date: str
    legs: pl.DataFrame
    flybys: pl.DataFrame
    lost_leg: Optional[int]
    min_alt_km: float
    lost_reason: Optional[str] = None
    #: Sum of the flyby impulses in DE421, km/s.
    total_dv_kms: float = 0.0
    ephemeris: Optional[str] = None
    #: The model chain it was flown from.
    model: Any = None
    #: The same chain flown with the Moon's gravity (``gravity=True``; None otherwise or when a
    #: leg was lost).
    gravity: Optional[GravityChain] = None

    @property
    def ok(self) -> bool:
        """Every leg re-converged in its own family and every flyby reachable above ``min_alt_km``."""
        return (self.lost_leg is None and bool((self.legs["status"] == "converged").all())
                and bool(self.flybys["feasible"].all()))


    @property
    def model_dv_kms(self) -> float:
        """Sum of the same flybys' impulses in the model chain, km/s."""
        return float(self.flybys["model_dv_kms"].sum()) if self.flybys.height else 0.0

    @property
    def extra_dv_kms(self) -> float:
        """What the real ephemeris costs on top of the model, km/s."""
        return self.total_dv_kms - self.model_dv_kms

    def trajectory(self, n_per_leg: int = 200) -> pl.DataFrame:
        """The chain's trajectory in DE421: ``leg``, ``date`` of the leg's departure, ``t_days``
        (from the leg's departure), ``tdb_s`` (the epoch, TDB seconds past J2000) and the
        geocentric ICRF states of the spacecraft and the Moon (see :func:`states`),
        ``n_per_leg`` points per leg."""
        out = []
        for r in self.legs.iter_rows(named=True):
            if r["status"] == "failed":
                break
            tr = states(r["date"], r["r0_km"], r["v0_kms"], np.linspace(0.0, r["tof_days"], n_per_leg), ephemeris=self.ephemeris)
            out.append(tr.with_columns(pl.lit(r["leg"]).alias("leg"), pl.lit(r["date"]).alias("date"),
                                       (pl.col("t_days") * 86_400.0 + r["tdb_s"]).alias("tdb_s")))
        return pl.concat(out).select("leg", "date", "tdb_s", pl.exclude("leg", "date", "tdb_s")) if out else pl.DataFrame()

    def se_rot(self, n_per_leg: int = 500) -> pl.DataFrame:
        """:meth:`trajectory` in the real ``se-rot`` frame (Earth at the origin, the Sun on -x,
        z the normal of the Earth-Sun orbit): ``leg``, ``tdb_s``, ``x_km``, ``y_km``, ``z_km``."""
        tr = self.trajectory(n_per_leg)
        r = np.column_stack([tr["x_km"].to_numpy(), tr["y_km"].to_numpy(), tr["z_km"].to_numpy()])
        p = _moonhop.ephemeris_se_rot(_open_ephemeris(self.ephemeris), tr["tdb_s"].to_list(), r.tolist())
        return pl.DataFrame({"leg": tr["leg"], "tdb_s": tr["tdb_s"], "x_km": p[:, 0], "y_km": p[:, 1], "z_km": p[:, 2]})

    def to_oem(self, path: PathLike, object_name: str = "MOONHOP", object_id: str = "MOONHOP", *,
               comments: Sequence[str] = (), originator: str = "moonhop", interpolation: Optional[str] = "LAGRANGE",
               interpolation_degree: int = 7, step_fraction: Optional[float] = None,
               max_step_s: Optional[float] = None, creation_date: Optional[str] = None) -> None:
        """Writes the patched chain's legs (massless Moon, each from the Moon's centre to the
        next encounter, up to the first leg that failed) as a CCSDS OEM 2.0 file, one segment
        per leg, sampled as :meth:`GravityChain.samples`; see :meth:`GravityChain.to_oem`. The
        legs meet at the Moon's centre with the flybys' velocity jumps between segments."""
        eph = _open_ephemeris(self.ephemeris)
        arcs, labels = [], []
        for r in self.legs.iter_rows(named=True):
            if r["status"] == "failed":
                break
            t, y = _moonhop.leg_samples(eph, float(r["tdb_s"]), [*r["r0_km"], *r["v0_kms"]], float(r["tof_days"]) * 86_400.0,
                                        moon_gravity=False,
                                        step_fraction=None if step_fraction is None else real("step_fraction", step_fraction),
                                        max_step_s=None if max_step_s is None else real("max_step_s", max_step_s))
            arcs.append((t.tolist(), y.tolist()))
            labels.append([f"leg {r['leg']}: {r['name']} ({r['status']}), massless Moon"])
        if not arcs:
            raise InvalidInputError("invalid chain: no leg was flown, there is no trajectory to export")
        head = [f"moonhop: a chain patched in DE421 (massless Moon), flybys {self.total_dv_kms * 1e3:.3f} m/s"]
        _moonhop.write_oem(os.fspath(path), arcs, str(object_name), str(object_id), originator=str(originator),
                           comments=head + [str(c) for c in comments], segment_comments=labels,
                           interpolation=interpolation, interpolation_degree=int(interpolation_degree),
                           creation_date=creation_date)

    def plot(self, ax: Any = None, **kw: Any) -> Any:
        """The DE421 trajectory in ``se-rot`` over the model chain's (:func:`moonhop.plot.ephemeris_chain`)."""
        from . import plot

        return plot.ephemeris_chain(self, ax=ax, **kw)


def chain(c: Any, date: DateLike, min_alt_km: Optional[float] = None, ephemeris: Optional[PathLike] = None,
          gravity: bool = False, start_alt_km: Optional[float] = None, capture_alt_km: Optional[float] = None,
          segment_days: Optional[float] = None) -> EphemerisChain:
    """The model chain ``c`` (a :class:`moonhop.chains.Chain`) flown in DE421 from ``date``; see
    :class:`EphemerisChain`. The first leg's theta0 should be the date's solar phase (search the
    chain from ``Encounter.at_date(date, ...)``); each later leg may differ from the real phase at
    its departure by up to 8 deg (the re-convergence starts from the model at the real phase).

    With ``gravity=True`` the patched chain (when no leg was lost) is then flown with the Moon's
    gravity (:class:`GravityChain`, in ``.gravity``): released at a lunar periapsis
    ``start_alt_km`` high (default ``min_alt_km``) at ``date``, every periapsis at least
    ``min_alt_km`` high, the last one at ``capture_alt_km`` when given (a capture: its speed is
    minimised with the impulses), free states at most ``segment_days`` apart (default 12, at least 0.5)."""
    legs = c.legs
    if legs.height == 0:
        raise InvalidInputError("invalid chain: it has no legs")
    alt = real("min_alt_km", c.min_alt_km if min_alt_km is None else min_alt_km)
    eph = _open_ephemeris(ephemeris)
    name, vinf, dep, th, lat, tof, vf = _columns(legs.to_dicts())
    # Each later leg departs at the real arrival of the one before, whose phase drifts from the
    # model's: Rust takes it as its family's table leg at that real phase.
    out = _moonhop.ephemeris_chain(eph, _date_text("date", date), [str(n) for n in name], [float(v) for v in vinf],
                                   [str(d) for d in dep], [float(x) for x in th], [float(x) for x in lat],
                                   [float(x) for x in tof], [float(x) for x in vf], alt, index=c.db.chain_index,
                                   gravity=bool(gravity),
                                   start_alt_km=None if start_alt_km is None else real("start_alt_km", start_alt_km),
                                   capture_alt_km=None if capture_alt_km is None else real("capture_alt_km", capture_alt_km),
                                   segment_days=None if segment_days is None else real("segment_days", segment_days),
                                   **c.db._table_tolerances())
    return _from_rust(c, out, alt, date, ephemeris)


def _from_rust(c: Any, out: Mapping[str, Any], alt: float, date: DateLike, ephemeris: Optional[PathLike]) -> EphemerisChain:
    """The :class:`EphemerisChain` of the model chain ``c`` from the dict of
    ``_moonhop.ephemeris_chain`` (or of one chain of ``_moonhop.fly_chains``)."""
    legs = c.legs
    lg = pl.DataFrame({k: (v.tolist() if k in _VECTORS else v) for k, v in out["legs"].items()})
    used = out["table_theta0_deg"][: lg.height]
    lg = lg.with_columns(pl.Series("leg", legs["leg"].to_list()[: lg.height], dtype=pl.Int64),
                         pl.Series("table_name", legs["name"].to_list()[: lg.height]),
                         pl.Series("table_theta0_deg", used, dtype=pl.Float64))
    lg = lg.select("leg", "table_name", "table_theta0_deg", pl.exclude("leg", "table_name", "table_theta0_deg"))
    fb = pl.DataFrame({k: (v.tolist() if k.endswith("_icrf_kms") else v) for k, v in out["flybys"].items()})
    # A one-leg chain has no flyby: the empty columns take their types.
    fb = fb.with_columns([pl.col(k).cast(pl.Boolean if k == "feasible" else pl.String if k == "date"
                                         else pl.List(pl.Float64) if k.endswith("_icrf_kms") else pl.Float64)
                          for k in fb.columns if fb[k].dtype == pl.Null])
    # An unrefined chain's flybys have no impulse of their own: null.
    dv_model = pl.col("powered_dv_kms") if "powered_dv_kms" in c.flybys.columns else pl.lit(None, dtype=pl.Float64)
    model = c.flybys.filter(pl.col("leg") >= 1).select("leg", dv_model.alias("model_dv_kms"))
    fb = fb.with_columns(pl.Series("leg", list(range(1, fb.height + 1)), dtype=pl.Int64)).join(model, on="leg", how="left")
    fb = fb.select("leg", pl.exclude("leg"))
    p = None if ephemeris is None else os.fspath(ephemeris)
    return EphemerisChain(date=str(lg["date"][0]) if lg.height else _date_text("date", date), legs=lg, flybys=fb,
                          lost_leg=out["lost_leg"], min_alt_km=alt, lost_reason=out["lost_reason"],
                          total_dv_kms=float(out["total_dv_kms"]), ephemeris=p, model=c,
                          gravity=None if out.get("shot") is None else GravityChain._from_rust(out["shot"], p))


#: GM of the Earth Horyu-VI's release elements were written with (its trajectory paper's
#: Eq. (1)), km^3/s^2.
MU_EARTH_HORYU_KM3S2 = 398_600.4418


@dataclass(frozen=True)
class FirstFlyby:
    """The first lunar flyby of a release (:func:`first_flyby`): its first periapsis about the
    Moon inside the Moon's sphere of influence, flown in DE421 with the Moon's gravity.

    Dates are ISO 8601 UTC strings (to the millisecond) with their TDB seconds past J2000
    (``*_tdb_s``); states are geocentric ICRF (``state``, km and km/s) and selenocentric ICRF
    (``moon_state``, relative to DE421's Moon). ``alt_km`` is above the Moon's mean radius
    (1737.4 km), ``speed_kms`` relative to the Moon. ``ecc`` and ``vinf_kms`` are the
    osculating selenocentric hyperbola's (DE421's GM of the Moon); with ``ecc < 1`` the release
    is already captured (``captured``) and every v-infinity field is NaN.
    ``vinf_in_icrf_kms`` is the incoming v-infinity vector (the incoming asymptote's direction
    times ``vinf_kms``), ``vinf_in_moon_frame_kms`` the same in the Moon's orbital frame
    (Rhat, Vhat, Hhat; SPEC §8), ``vinf_local_kms`` its in-plane form in the tables' local
    (Rhat, Vhat) basis (magnitude ``vinf_kms``, latitude ``lat_f_deg``, subscript ``arrival``:
    an arrival as a chain search takes it) and ``beta_f_deg`` its angle out of the Moon's
    orbital plane. ``b_t_km``, ``b_r_km``: the B-plane parameters of the incoming asymptote
    (``T = S x k / |S x k|``, ``k`` the ICRF pole, ``R = S x T``). ``incl_lunar_equator_deg``,
    ``incl_ecliptic_deg``: the inclination of the orbit's plane. ``theta_deg``: the Moon's solar
    phase at the periapsis."""

    release_date: str
    release_tdb_s: float
    release_state: npt.NDArray[np.float64]
    date: str
    tdb_s: float
    since_release_days: float
    state: npt.NDArray[np.float64]
    moon_state: npt.NDArray[np.float64]
    alt_km: float
    speed_kms: float
    ecc: float
    captured: bool
    vinf_kms: float
    vinf_in_icrf_kms: npt.NDArray[np.float64]
    vinf_in_moon_frame_kms: npt.NDArray[np.float64]
    vinf_local_kms: Tuple[float, float]
    lat_f_deg: float
    arrival: str
    beta_f_deg: float
    b_t_km: float
    b_r_km: float
    incl_lunar_equator_deg: float
    incl_ecliptic_deg: float
    theta_deg: float
    #: The kernel it was flown in (None: the default one).
    ephemeris: Optional[str] = None

    def encounter(self) -> Encounter:
        """The :class:`moonhop.chains.Encounter` at the periapsis date with the incoming
        ``vinf_local_kms``: ``db.chains(flyby.encounter(), ...)`` searches chains from this
        flyby, and flies them in DE421 from the release state itself (a correction manoeuvre
        there retargets the flyby; ``GravityChain.deploy_dv_kms``). Raises :class:`moonhop.InvalidInputError` for a
        captured release (it has no v-infinity)."""
        if self.captured:
            raise InvalidInputError(f"invalid flyby on {self.date}: the release is captured by the Moon "
                                    f"(eccentricity {self.ecc:.6f} < 1), it has no v-infinity to start a chain from")
        enc = Encounter.at_date(self.date, vinf_local_kms=self.vinf_local_kms, ephemeris=self.ephemeris)
        state = tuple(float(x) for x in self.release_state)
        return replace(enc, release=(float(self.release_tdb_s), state, self.since_release_days + 1.0))


def _six(name: str, x: Any) -> List[float]:
    try:
        a = np.asarray(x, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise InvalidInputError(f"invalid {name} = {x!r}: expected 6 numbers") from None
    if a.shape != (6,):
        raise InvalidInputError(f"invalid {name} = {x!r}: expected 6 numbers, got {a.size}")
    return [float(v) for v in a]


def first_flyby(epoch: DateLike, state: Any = None, elements: Any = None, mu_km3s2: Optional[float] = None,
                max_days: float = 60.0, ephemeris: Optional[PathLike] = None) -> FirstFlyby:
    """A release flown in DE421 (Earth, Moon and Sun point masses, the Moon's gravity on) to its
    first periapsis about the Moon inside the Moon's sphere of influence (``moonhop_ephem::release``).

    Args:
        epoch: the release's date: an ISO 8601 string (UTC unless it names a time scale, e.g.
            ``"2017-12-15T14:56:42.2 TDB"``), a datetime, a date or a numpy datetime64 (UTC),
            as :meth:`moonhop.chains.Encounter.at_date` takes.
        state: the geocentric ICRF state ``(x, y, z, vx, vy, vz)``, km and km/s; or
        elements: Keplerian elements ``(a_km, e, i_deg, raan_deg, argp_deg, nu_deg)`` about
            the Earth in EME2000 (taken as ICRF: the frame bias, ~0.02 arcsec, is negligible
            here); a hyperbola has ``e > 1`` and ``a_km < 0``.
        mu_km3s2: the Earth's GM the elements were written with (required with them; Horyu-VI's
            is :data:`MU_EARTH_HORYU_KM3S2`).
        max_days: the longest flight searched, days.
        ephemeris: the kernel (default: found as :func:`moonhop.dates.ephemeris` finds it).

    Raises :class:`moonhop.InvalidInputError` (one line) for bad input (both or neither of
    ``state`` and ``elements``, non-finite numbers, an ellipse with ``a_km <= 0``, a hyperbola
    with ``a_km >= 0``, a parabola, ``mu_km3s2 <= 0``, a release inside the Earth or the Moon,
    an epoch outside the kernel), for a release that impacts the Earth or the Moon first (with
    the date and the osculating periapsis), and when no lunar periapsis lies inside the sphere of
    influence within ``max_days`` (with the closest approach to the Moon and its date)."""
    if (state is None) == (elements is None):
        raise InvalidInputError("invalid release: give exactly one of state and elements")
    if elements is not None and mu_km3s2 is None:
        raise InvalidInputError("invalid mu_km3s2 = None: elements need the mu they were written with")
    if state is not None and mu_km3s2 is not None:
        raise InvalidInputError(f"invalid mu_km3s2 = {mu_km3s2!r}: it goes with elements, not with a state")
    days = real("max_days", max_days)
    mu = None if mu_km3s2 is None else real("mu_km3s2", mu_km3s2)
    if mu is not None and not (math.isfinite(mu) and mu > 0):
        raise InvalidInputError(f"invalid mu_km3s2 = {mu}: must be finite and > 0")
    st = None if state is None else _six("state", state)
    el = None if elements is None else _six("elements", elements)
    eph = _open_ephemeris(ephemeris)
    d = _moonhop.first_flyby(eph, _date_text("epoch", epoch), state=st, elements=el, mu_km3_s2=mu, max_days=days)
    vec: Dict[str, Any] = {k: np.asarray(d[k], dtype=np.float64) for k in
           ("release_state", "state", "moon_state", "vinf_in_icrf_kms", "vinf_in_moon_frame_kms")}
    loc = d["vinf_local_kms"]
    scal = {k: v for k, v in d.items() if k not in vec and k != "vinf_local_kms"}
    return FirstFlyby(**scal, **vec, vinf_local_kms=(float(loc[0]), float(loc[1])),
                      ephemeris=None if ephemeris is None else os.fspath(ephemeris))
