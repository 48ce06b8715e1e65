"""Chains of Moon-to-Moon legs linked by lunar flybys (SPEC §5): search and refinement.

A chain starts from a leg (a :class:`~moonhop.Transfer` or a database row) or from a lunar
:class:`Encounter` (the Moon's solar phase, the incoming v-infinity). Leg k + 1 departs where
leg k arrives: its theta0 is leg k's arrival phase ``theta0_k + (wM - wS) TOF_k`` and the epochs
add up. The flyby between them is ballistic when the speeds agree (``| |v_out| - |v_in| | <=
vinf_tol_kms``) and the bend between the two v-infinity vectors (both in the Moon's local
(Rhat, Vhat) basis) is reachable above ``min_alt_km``.

:func:`search` walks the database's branches (in Rust, ``moonhop_chains::search``): at every
encounter it interpolates each family's branch segments at the exact arrival phase (no
rounding to the table grid) for every table level within ``vinf_tol_kms`` of the arrival speed
(or, with a powered-flyby budget ``max_dv_kms``, every level the budget reaches), keeps the
legs whose flyby is feasible, and grows chains breadth first, keeping the ``beam`` best partial
chains per depth by the objective (a beam search: with ``beam`` at least the number of partial
chains it is exhaustive).

:meth:`Chain.refine` then re-solves every leg at the exact incoming speed and phase
(continuation in v-infinity from the table level, Rust corrector), so that each speed mismatch
vanishes, and reports what remains (bend against the maximum, miss distances).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import polars as pl

from . import _moonhop, flyby
from .flyby import bend_rad, max_bend_rad
from ._moonhop import IntegrationError, InvalidInputError
from ._checks import real, switch, text
from ._propagate import propagate
from ._encounter import Encounter as Encounter
from ._table import Table
from ._transfer import Transfer, arrival_phase_deg, vinf_local

__all__ = ["Chain", "Chains", "Encounter", "OBJECTIVES", "escapes", "search"]

#: The objectives of :func:`search`: final arrival v-infinity up or down, total TOF down,
#: estimated total flyby impulse down.
OBJECTIVES = ("max_vinf", "min_vinf", "min_tof", "min_dv")

_LEG_COLS = ["name", "vinf_kms", "theta0_deg", "departure", "lat0_deg", "tof_days", "vinf_f_kms", "arrival",
             "lat_f_deg", "theta_f_deg", "epoch_days", "branch_id", "status", "miss_km"]
_LEG_SCHEMA: Dict[str, Any] = {
    "leg": pl.Int64, "name": pl.String, "vinf_kms": pl.Float64, "theta0_deg": pl.Float64, "departure": pl.String,
    "lat0_deg": pl.Float64, "tof_days": pl.Float64, "vinf_f_kms": pl.Float64, "arrival": pl.String,
    "lat_f_deg": pl.Float64, "theta_f_deg": pl.Float64, "epoch_days": pl.Float64, "branch_id": pl.Int64,
    "status": pl.String, "miss_km": pl.Float64, "table_name": pl.String,
}


def _start(db: Table, start: Any) -> Tuple[Optional[Transfer], Encounter]:
    if isinstance(start, Encounter):
        return None, start
    if isinstance(start, pl.DataFrame):
        if start.height != 1:
            raise InvalidInputError(f"invalid start: a DataFrame of {start.height} rows (expected one leg)")
        start = start.row(0, named=True)
    if isinstance(start, Mapping):
        start = Transfer.from_row(start)
    if isinstance(start, Transfer):
        if not all(math.isfinite(x) for x in (start.vinf_f_kms, start.lat_f_deg, start.theta_f_deg)):
            raise InvalidInputError("invalid start: the leg has no arrival (vinf_f_kms, lat_f_deg, theta_f_deg)")
        return start, Encounter.after(start)
    raise InvalidInputError(f"invalid start {type(start).__name__}: expected a Transfer, a row, or an Encounter")


def search(
    db: Table,
    start: Any,
    max_legs: Optional[int] = None,
    min_alt_km: float = 100.0,
    vinf_tol_kms: float = 0.15,
    max_tof_days: Optional[float] = None,
    families: Optional[Union[str, Sequence[str]]] = None,
    objective: str = "max_vinf",
    top: int = 10,
    beam: int = 200,
    min_legs: int = 1,
    max_leg_tof_days: Optional[float] = None,
    monotone: bool = False,
    max_dv_kms: Optional[float] = None,
    max_total_dv_kms: Optional[float] = None,
    min_final_vinf_kms: Optional[float] = None,
    max_final_vinf_kms: Optional[float] = None,
    max_alt_km: Optional[float] = None,
    fly: Optional[bool] = None,
    max_tried: Optional[int] = None,
    capture_alt_km: Optional[float] = None,
    max_leg_revs: Optional[int] = None,
    screen: Optional[bool] = None,
) -> "Chains":
    """Search chains of up to ``max_legs`` legs (after ``start``) linked by lunar flybys.

    The search runs in Rust (``moonhop_chains::search``) over the database's branch index,
    built once (:attr:`Database.chain_index`).

    Args:
        db: the database whose branches provide the legs.
        start: a leg (:class:`~moonhop.Transfer`, a row dict or a one-row DataFrame; the chain
            continues from its arrival) or an :class:`Encounter`.
        max_legs: most legs after the start, >= 1 (default 3; with the flights, 2 for
            ``min_vinf``: ``moonhop_ephem::fly::DEFAULT_MAX_CAPTURE_LEGS`` says why).
        min_alt_km: lowest flyby periapsis altitude, km (>= 0).
        max_alt_km: highest flyby periapsis altitude, km (default 30,000 km,
            ``moonhop_chains::search::DEFAULT_MAX_ALT_KM``: far above it the Earth's tide is
            no longer small beside the Moon's pull, and the flyby no hyperbola; ``math.inf``
            for no bound). A ballistic flyby's periapsis is the one its bend needs at the
            mean speed.
        vinf_tol_kms: largest | |v_out| - |v_in| | at a ballistic flyby, km/s: a table level
            within it of the arrival speed provides the next legs (refinement removes the
            mismatch).
        max_tof_days: largest total time of flight of the new legs, days.
        families: allowed leg names (glob/regex pattern or list, see
            :func:`moonhop.database.name_pattern`), e.g. ``["B*ii", "D*"]``.
        objective: ``max_vinf`` (highest final arrival v-infinity), ``min_vinf`` (lowest),
            ``min_tof`` (shortest total TOF), ``min_dv`` (lowest estimated total flyby
            impulse: the powered-flyby impulse of each flyby).
        top: number of chains returned.
        beam: partial chains kept per depth (the best by the objective).
        min_legs: fewest legs of a returned chain.
        max_leg_tof_days: largest TOF of a single leg, days.
        monotone: with ``max_vinf`` (``min_vinf``), keep only legs that raise (lower) the
            v-infinity: arrival speed above (below) the departure speed.
        max_dv_kms: with it (or ``max_total_dv_kms``) flybys are powered: a flyby is
            accepted when the periapsis impulse that joins the two v-infinity vectors, with
            periapsis above ``min_alt_km``, is at most this (km/s); levels are tried where the
            cheapest impulse between the two speeds fits.
        max_total_dv_kms: largest sum of the impulses of a chain, km/s.
        min_final_vinf_kms, max_final_vinf_kms: requested window of the final arrival
            v-infinity (km/s); partial chains that cannot end in it are pruned by the SPEC §7
            invariant (``moonhop_chains::search`` documents the bound).
        fly: fly the candidates in DE421 from the start's date (the default when the start
            carries one, :meth:`Encounter.at_date`; False for the model search alone, a quick
            look). Up to ``max_tried`` candidates of the model search are then flown (default 40,
            legs of at most ``max_leg_revs`` revolutions, default 3:
            ``moonhop_ephem::fly::DEFAULT_MAX_LEG_REVS`` says why); they are flown in
            order, one per thread at a time, each leg re-converged with a massless Moon, then
            the chain with the Moon's gravity from a release ``min_alt_km`` above the Moon
            (captured at ``capture_alt_km`` when given), until ``top`` fly
            (``moonhop_ephem::fly``); a flight with a flyby or its last periapsis outside the
            Moon's sphere of influence, or onto a cheaper chain's trajectory, does not count.
            The chains returned fly, best first by their real cost: the real final
            v-infinity for ``max_vinf``, the impulses plus the burn into a capture orbit at
            the last periapsis (apoapsis 10,000 km up) for ``min_vinf``, the impulses for
            ``min_dv``, the time for ``min_tof``. Each has :attr:`Chain.flown` (the
            :class:`~moonhop.ephemeris.EphemerisChain`, its ``.gravity`` the flight with
            gravity) and :attr:`Chain.real_cost`; :attr:`Chains.flights` counts the
            candidates tried and :attr:`Chains.dropped` lists the others with the reason.
        max_leg_revs: most revolutions of one leg (any by default without flights).
        screen: with the flights (default True), the model search proposes several times
            ``max_tried`` candidates (``moonhop_ephem::fly::POOL_PER_TRIED``) and each is
            screened in the model first (``moonhop_chains::screen``): its legs continued to
            their exact speeds and phases, dropped when a leg has no solution there, passes
            through the Moon's sphere of influence mid-leg, lies near the end of its family's
            coverage, or a flyby leaves the altitude band; the others are flown best first by
            the objective on their exact legs, then (if they run out before ``max_tried``
            flights) the dropped ones in the model's order. False flies the candidates in the
            model search's order, as it gave them.

    Returns:
        :class:`Chains`, best first (ties broken by fewer legs then TOF; with flights, by
        real cost).
    """
    if objective not in OBJECTIVES:
        raise InvalidInputError(f"invalid objective = {objective!r}: expected one of {', '.join(OBJECTIVES)}")
    first, enc = _start(db, start)
    flights = enc.date is not None if fly is None else switch("fly", fly)
    if max_legs is None:
        max_legs = _moonhop.FLY_MAX_CAPTURE_LEGS if flights and objective == "min_vinf" else 3
    for nm, val, lo in (("max_legs", max_legs, 1), ("top", top, 1), ("beam", beam, 1), ("min_legs", min_legs, 1)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < lo:
            raise InvalidInputError(f"invalid {nm} = {val!r}: expected an integer >= {lo}")
    if min_legs > max_legs:
        raise InvalidInputError(f"invalid min_legs = {min_legs}: larger than max_legs = {max_legs}")
    min_alt_km, vinf_tol_kms = real("min_alt_km", min_alt_km), real("vinf_tol_kms", vinf_tol_kms)
    for nm, x in (("min_alt_km", min_alt_km), ("vinf_tol_kms", vinf_tol_kms)):
        if not (math.isfinite(x) and x >= 0):
            raise InvalidInputError(f"invalid {nm} = {x!r}: must be finite and >= 0")
    for nm, opt in (("max_tof_days", max_tof_days), ("max_leg_tof_days", max_leg_tof_days)):
        if opt is not None and not (math.isfinite(x := real(nm, opt)) and x > 0):
            raise InvalidInputError(f"invalid {nm} = {opt!r}: must be positive")
    budgets = {}
    for nm, opt in (("max_dv_kms", max_dv_kms), ("max_total_dv_kms", max_total_dv_kms),
                    ("min_final_vinf_kms", min_final_vinf_kms), ("max_final_vinf_kms", max_final_vinf_kms)):
        if opt is not None:
            if not (math.isfinite(x := real(nm, opt)) and x >= 0):
                raise InvalidInputError(f"invalid {nm} = {opt!r}: must be finite and >= 0")
            budgets[nm] = x
    if max_alt_km is not None:
        max_alt_km = real("max_alt_km", max_alt_km)  # its bounds: SearchOptions::validate
    if flights and enc.date is None:
        raise InvalidInputError("fly=True needs a start with a date (Encounter.at_date)")
    for nm, opt in (("max_tried", max_tried), ("capture_alt_km", capture_alt_km), ("screen", screen)):
        if opt is not None and not flights:
            raise InvalidInputError(f"{nm} needs the flights from a date (a start from Encounter.at_date, fly not False)")
    if max_tried is not None and (isinstance(max_tried, bool) or not isinstance(max_tried, (int, np.integer)) or max_tried < 1):
        raise InvalidInputError(f"invalid max_tried = {max_tried!r}: expected an integer >= 1")
    if max_leg_revs is not None and (isinstance(max_leg_revs, bool) or not isinstance(max_leg_revs, (int, np.integer))):
        raise InvalidInputError(f"invalid max_leg_revs = {max_leg_revs!r}: expected an integer")
    if flights and max_leg_revs is None:
        max_leg_revs = _moonhop.FLY_MAX_LEG_REVS
    screened = True if screen is None else switch("screen", screen)
    want = int(top)
    if flights:
        top = _moonhop.fly_pool(None if max_tried is None else int(max_tried), screened)
    names = db.family_names(families) if families is not None else None
    res = _moonhop.search_chains(
        db.chain_index, enc.theta_deg, epoch_days=enc.epoch_days,
        vinf_kms=None if enc.vinf_local_kms is not None else enc.vinf_kms,
        vinf_local_kms=None if enc.vinf_local_kms is None else (float(enc.vinf_local_kms[0]), float(enc.vinf_local_kms[1])),
        max_legs=int(max_legs), min_legs=int(min_legs), min_alt_km=min_alt_km, vinf_tol_kms=vinf_tol_kms,
        max_tof_days=None if max_tof_days is None else real("max_tof_days", max_tof_days),
        max_leg_tof_days=None if max_leg_tof_days is None else real("max_leg_tof_days", max_leg_tof_days),
        families=names, objective=objective, top=int(top), beam=int(beam), monotone=bool(monotone),
        max_alt_km=max_alt_km, max_leg_revs=None if max_leg_revs is None else int(max_leg_revs), **budgets)
    n_chains = len(res["score"])
    if n_chains == 0:
        out = Chains()
        if flights:
            out.flights = dict.fromkeys(_FLIGHT_COUNTS, 0)
        return out
    chain_of = np.asarray(res["chain"], dtype=np.int64)
    leg_no = np.arange(len(chain_of), dtype=np.int64) - np.searchsorted(chain_of, chain_of, side="left")
    table = pl.DataFrame({
        "chain": chain_of, "leg": leg_no, **{c: res[c] for c in _LEG_COLS[:11]},
        "branch_id": np.asarray(res["branch_id"], dtype=np.int64),
        "status": ["interpolated"] * len(chain_of), "miss_km": np.full(len(chain_of), np.nan),
        "table_name": res["name"],
    }, schema_overrides=_LEG_SCHEMA)
    parts = table.partition_by("chain", maintain_order=True, include_key=False)
    found = Chains([Chain(db=db, start=first, encounter=enc, legs=part, min_alt_km=min_alt_km,
                          vinf_tol_kms=vinf_tol_kms) for part in parts])
    if not flights:
        return found
    return _fly(db, found, res, objective, want, min_alt_km, capture_alt_km, max_tried,
                {"screen": screened, "max_alt_km": max_alt_km, "max_dv_kms": budgets.get("max_dv_kms")})


#: The counts of :attr:`Chains.flights`.
_FLIGHT_COUNTS = ("candidates", "tried", "fly", "leg_lost", "infeasible", "outside_soi", "duplicate", "failed", "screened")


def _fly(db: Table, found: "Chains", res: Mapping[str, Any], objective: str, want: int, min_alt_km: float,
         capture_alt_km: Optional[float], max_tried: Optional[int], screen: Mapping[str, Any]) -> "Chains":
    """The candidates ``found`` (and their columns ``res``) flown from their start's date by
    ``_moonhop.fly_chains``: the ones that fly, best first by real cost."""
    from . import ephemeris as eph_mod
    from .dates import _open_ephemeris

    enc = found[0].encounter
    kernel = _open_ephemeris(enc.ephemeris)
    cap = None if capture_alt_km is None else real("capture_alt_km", capture_alt_km)
    rel: Dict[str, Any] = {}
    if enc.release is not None:
        tdb_s, state, max_days = enc.release
        rel = {"release_tdb_s": float(tdb_s), "release_state": [float(x) for x in state], "release_max_days": float(max_days)}
    out = _moonhop.fly_chains(
        kernel, str(enc.date), db.chain_index, [int(x) for x in res["chain"]], [str(n) for n in res["name"]],
        [float(x) for x in res["vinf_kms"]], [str(d) for d in res["departure"]], [float(x) for x in res["theta0_deg"]],
        [float(x) for x in res["lat0_deg"]], [float(x) for x in res["tof_days"]], [float(x) for x in res["vinf_f_kms"]],
        objective, want, min_alt_km, max_tried=max_tried, capture_alt_km=cap, **rel, **screen, **db._table_tolerances())
    tried = out["tried"]
    best = Chains()
    for i in out["best"]:
        t = tried[i]
        c = found[int(t["rank"])]
        c.flown = eph_mod._from_rust(c, t["ephemeris"], min_alt_km, str(enc.date), enc.ephemeris)
        c.real_cost = float(t["cost"])
        c.model_rank = int(t["rank"])
        best.append(c)
    best.flights = {k: int(out["counts"][k]) for k in _FLIGHT_COUNTS}
    best.tried = pl.DataFrame({
        "model_rank": [int(t["rank"]) for t in tried],
        "names": [" > ".join(found[int(t["rank"])].names) for t in tried],
        "outcome": [str(t["outcome"]) for t in tried], "cost": [float(t["cost"]) for t in tried],
        "reason": [str(t["reason"]) for t in tried],
    }, schema={"model_rank": pl.Int64, "names": pl.String, "outcome": pl.String, "cost": pl.Float64, "reason": pl.String})
    best.dropped = best.tried.filter(pl.col("outcome") != "flies").drop("cost")
    return best


def launch_window(
    db: Table,
    start: Any,
    end: Any,
    vinf_kms: float,
    step_days: float = 1.0,
    objectives: Sequence[str] = ("max_vinf", "min_vinf"),
    max_legs: Optional[int] = None,
    top: int = 5,
    max_tried: Optional[int] = None,
    min_alt_km: float = 100.0,
    ephemeris: Optional[str] = None,
    client: Any = None,
    chunk_dates: int = 4,
    progress: bool = True,
) -> pl.DataFrame:
    """A launch window: for each date from ``start`` to ``end`` every ``step_days`` and each
    objective, the best chain that flies from an encounter at the date with a release at
    ``vinf_kms`` (``moonhop_ephem::sweep``: the search, the model screen and the flights with
    the Moon's gravity of :func:`search`, until ``top`` fly or ``max_tried`` were flown; the
    best of them by real cost). ``max_vinf`` is the best escape (highest real final
    v-infinity), ``min_vinf`` the best capture (lowest impulses plus the burn into a capture
    orbit at the last periapsis). Chains of up to ``max_legs`` legs (default: as
    :func:`search` with the flights, 3 for ``max_vinf`` and 2 for ``min_vinf``).

    The dates run in parallel in Rust (a progress bar on stderr when it is a terminal). With
    ``client`` (a ``dask.distributed.Client``), the dates go to its workers ``chunk_dates`` at a
    time, each chunk the same computation as a local run, so the rows are the same. The
    workers open the database from its path and the kernel from ``ephemeris`` (or their own
    discovery).

    Returns one row per (date, objective), date-major, with the columns of
    ``_moonhop.SWEEP_COLUMNS``: ``date`` (UTC), ``tdb_s``, ``theta_deg`` (the date's solar
    phase), ``objective``, ``candidates`` / ``tried`` / ``fly`` / ``screened`` (as
    :attr:`Chains.flights`), and for the best chain ``names``, ``model_rank``, ``real_cost``
    (:attr:`Chain.real_cost`), ``final_vinf_kms`` (osculating at the last periapsis),
    ``dv_kms`` (the flight's impulses), ``tof_days``, ``end_alt_km``; null when none flies,
    ``error`` when the date's search or flights failed. :func:`moonhop.plot.launch_window`
    draws it.
    """
    from .dates import _date_text, _open_ephemeris

    v = real("vinf_kms", vinf_kms)
    objs = [text("objectives", o) for o in ([objectives] if isinstance(objectives, str) else list(objectives))]
    for o in objs:
        if o not in OBJECTIVES:
            raise InvalidInputError(f"invalid objectives: {o!r} is not one of {', '.join(OBJECTIVES)}")
    if not objs:
        raise InvalidInputError("invalid objectives: none given")
    given = ((("max_tried", max_tried),) if max_tried is not None else ()) + ((("max_legs", max_legs),) if max_legs is not None else ())
    for nm, val in (("top", top), ("chunk_dates", chunk_dates)) + given:
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 1:
            raise InvalidInputError(f"invalid {nm} = {val!r}: expected an integer >= 1")
    kernel = _open_ephemeris(ephemeris)
    dates = _moonhop.sweep_dates(_date_text("start", start), _date_text("end", end), real("step_days", step_days))
    kw: Dict[str, Any] = dict(vinf_kms=v, objectives=objs, max_legs=None if max_legs is None else int(max_legs), want=int(top),
                              max_tried=None if max_tried is None else int(max_tried),
                              min_alt_km=real("min_alt_km", min_alt_km), **db._table_tolerances())
    if client is None:
        cols = _moonhop.sweep_window(kernel, db.chain_index, dates, progress=bool(progress), **kw)
        return _window_frame([cols])
    if db.path is None:
        raise InvalidInputError("client= needs a database opened from a file (its workers open it by path)")
    chunks = [dates[i:i + int(chunk_dates)] for i in range(0, len(dates), int(chunk_dates))]
    futures = client.map(db._sweep_chunk, [os.fspath(db.path)] * len(chunks), [ephemeris] * len(chunks), chunks,
                         [kw] * len(chunks), pure=False)
    return _window_frame(client.gather(futures))


def _window_frame(parts: Sequence[Mapping[str, Any]]) -> pl.DataFrame:
    """The rows of :func:`launch_window` from the binding's column dicts (of
    ``_moonhop.sweep_window``), in order."""
    schema = {"date": pl.String, "tdb_s": pl.Float64, "theta_deg": pl.Float64, "objective": pl.String,
              "candidates": pl.Int64, "tried": pl.Int64, "fly": pl.Int64, "screened": pl.Int64, "names": pl.String,
              "model_rank": pl.Int64, "real_cost": pl.Float64, "final_vinf_kms": pl.Float64, "dv_kms": pl.Float64,
              "tof_days": pl.Float64, "end_alt_km": pl.Float64, "error": pl.String}
    assert list(schema) == list(_moonhop.SWEEP_COLUMNS), "the columns are moonhop_ephem::sweep::COLUMNS"
    frames = [pl.DataFrame({c: p[c] for c in schema}, schema=schema) for p in parts]
    df = pl.concat(frames) if frames else pl.DataFrame(schema=schema)
    return df.with_columns([pl.col(c).fill_nan(None) for c in schema if schema[c] == pl.Float64 and c not in ("tdb_s", "theta_deg")])


def _real_pair(name: str, value: Any, expected: str) -> Tuple[float, float]:
    """Two real numbers given as a pair (``(lo, hi)``, ``(periapsis, apoapsis)``), checked."""
    try:
        a, b = value
    except (TypeError, ValueError):
        raise InvalidInputError(f"invalid {name} = {value!r}: expected {expected}") from None
    return real(name, a), real(name, b)


#: A leg on its way into a :class:`Chain`: the first twelve columns of ``_LEG_COLS`` by name.
_Leg = Dict[str, Any]


def _leg(res: Mapping[str, Any], k: int, theta0_deg: float, epoch_days: float, branch_id: int) -> _Leg:
    """Leg `k` of a dict of corrector columns (``_moonhop.correct``, ``optimize_chain``)."""
    return {"name": res["name"][k], "vinf_kms": float(res["vinf_kms"][k]), "theta0_deg": theta0_deg,
            "departure": res["departure"][k], "lat0_deg": float(res["lat0_deg"][k]),
            "tof_days": float(res["tof_days"][k]), "vinf_f_kms": float(res["vinf_f_kms"][k]),
            "arrival": res["arrival"][k], "lat_f_deg": float(res["lat_f_deg"][k]),
            "theta_f_deg": float(res["theta_f_deg"][k]), "epoch_days": epoch_days, "branch_id": branch_id}


def _table_legs(legs: pl.DataFrame) -> List[_Leg]:
    """The rows of a chain's legs table as legs (the first twelve columns)."""
    return [{c: x[c] for c in _LEG_COLS[:12]} for x in legs.iter_rows(named=True)]


def _chain(db: Table, first: Optional[Transfer], enc: Encounter, legs: Sequence[_Leg],
           min_alt_km: float, vinf_tol_kms: float, refined: bool = False, status: Optional[List[str]] = None,
           miss: Optional[List[float]] = None, table_names: Optional[List[str]] = None) -> "Chain":
    rows = [{c: leg[c] for c in _LEG_COLS[:12]} for leg in legs]
    for k, r in enumerate(rows):
        r["status"] = status[k] if status else "interpolated"
        r["miss_km"] = miss[k] if miss else float("nan")
    df = pl.DataFrame(rows, schema={c: _LEG_SCHEMA[c] for c in _LEG_COLS}, orient="row") if rows else pl.DataFrame(schema={c: pl.Float64 for c in _LEG_COLS})
    df = df.with_row_index("leg").with_columns(pl.col("leg").cast(pl.Int64))
    df = df.with_columns(pl.Series("table_name", table_names if table_names is not None else df["name"].to_list(),
                                   dtype=pl.String))
    return Chain(db=db, start=first, encounter=enc, legs=df, min_alt_km=min_alt_km, vinf_tol_kms=vinf_tol_kms,
                 refined=refined)


@dataclass
class Chain:
    """One chain: :attr:`legs` (one row per leg: ``leg``, ``name``, ``vinf_kms``,
    ``theta0_deg``, ``departure``, ``lat0_deg``, ``tof_days``, ``vinf_f_kms``, ``arrival``,
    ``lat_f_deg``, ``theta_f_deg``, ``epoch_days`` (departure epoch from the chain's start),
    ``branch_id``, ``status`` (``interpolated`` from the tables, or the corrector's outcome
    after :meth:`refine`), ``miss_km``, ``table_name`` (the name in the tables; :meth:`refine`
    can change ``name``)) and :attr:`flybys` (one row per flyby, see there). The
    ``start`` leg, when the chain started from one, is not among the legs."""

    db: Table
    start: Optional[Transfer]
    encounter: Encounter
    legs: pl.DataFrame
    min_alt_km: float
    vinf_tol_kms: float
    refined: bool = False
    _flybys: Optional[pl.DataFrame] = field(default=None, repr=False)
    #: After :meth:`optimize`: ``status``, ``iterations``, ``total_dv_kms``,
    #: ``capture_dv_kms``, ``epoch_shift_days``, ``lost_leg``, ``lost_status``, ``lost_reason``,
    #: ``edge_leg``.
    optimization: Optional[Dict[str, Any]] = None
    #: From a search that flies its candidates (a start with a date): the chain flown in DE421
    #: (:class:`~moonhop.ephemeris.EphemerisChain`; ``flown.gravity`` the flight with the
    #: Moon's gravity), its real cost (km/s, or s for ``min_tof``; smaller is better: minus the
    #: final v-infinity for ``max_vinf``) and its rank in the model search (0 the first).
    flown: Optional[Any] = None
    real_cost: Optional[float] = None
    model_rank: Optional[int] = None

    @property
    def gravity(self) -> Optional[Any]:
        """The flight with the Moon's gravity (:class:`~moonhop.ephemeris.GravityChain`) of a
        chain returned by a search from a date, else None."""
        return None if self.flown is None else self.flown.gravity

    def __len__(self) -> int:
        return self.legs.height

    @property
    def ok(self) -> bool:
        """Every leg a solution (converged, or interpolated before refinement) and every
        flyby feasible."""
        legs_ok = all(st in ("converged", "interpolated") for st in self.legs["status"])
        fb = self.flybys
        return legs_ok and (fb.height == 0 or "feasible" not in fb.columns or bool(fb["feasible"].all()))

    @property
    def names(self) -> List[str]:
        """Family names of the legs, in order."""
        return list(self.legs["name"])

    @property
    def final_vinf_kms(self) -> float:
        """Arrival v-infinity of the last leg, km/s."""
        return float(self.legs["vinf_f_kms"][-1])

    @property
    def tof_days(self) -> float:
        """Total time of flight of the legs, days."""
        return float(self.legs["tof_days"].sum())

    @property
    def flybys(self) -> pl.DataFrame:
        """One row per flyby before leg ``leg`` (0 = the flyby of the start encounter, when it
        has an incoming vector): ``epoch_days``, ``theta_deg`` (Moon's solar phase),
        ``vinf_in_kms``, ``vinf_out_kms``, and the columns of :func:`moonhop.flyby.check`
        (``mismatch_kms``, ``bend_deg``, ``max_bend_deg``, ``rp_km``, ``alt_km``,
        ``feasible``) plus ``powered_dv_kms`` (the periapsis impulse that would make it exact)."""
        if self._flybys is None:
            self._flybys = self._make_flybys()
        return self._flybys

    def _make_flybys(self) -> pl.DataFrame:
        L = self.legs
        vin = [None if self.encounter.vinf_local_kms is None else np.asarray(self.encounter.vinf_local_kms)]
        vin += list(vinf_local(L["vinf_f_kms"].to_numpy()[:-1], L["lat_f_deg"].to_numpy()[:-1], L["arrival"].to_numpy()[:-1]))
        vout = vinf_local(L["vinf_kms"].to_numpy(), L["lat0_deg"].to_numpy(), L["departure"].to_numpy())
        idx = [k for k in range(L.height) if vin[k] is not None]
        if not idx:
            return pl.DataFrame(schema={"leg": pl.Int64, "epoch_days": pl.Float64, "theta_deg": pl.Float64,
                                        "vinf_in_kms": pl.Float64, "vinf_out_kms": pl.Float64})
        a = np.stack([np.asarray(vin[k]) for k in idx])
        b = vout[idx]
        chk = flyby.check(a, b, self.min_alt_km, vinf_tol_kms=self.vinf_tol_kms if not self.refined else 1e-6)
        dv = flyby.powered_dv(a, b, self.min_alt_km)
        head = pl.DataFrame({
            "leg": np.asarray(idx, dtype=np.int64), "epoch_days": L["epoch_days"].to_numpy()[idx],
            "theta_deg": L["theta0_deg"].to_numpy()[idx], "vinf_in_kms": np.hypot(a[:, 0], a[:, 1]),
            "vinf_out_kms": np.hypot(b[:, 0], b[:, 1]),
        })
        return pl.concat([head, chk, pl.DataFrame({"powered_dv_kms": dv})], how="horizontal")

    def to_ephemeris(self, date: Any, min_alt_km: Optional[float] = None, ephemeris: Optional[str] = None,
                     gravity: bool = False, **gravity_options: Any) -> Any:
        """This chain flown in DE421 from ``date``: its legs re-converged one after the other,
        patched-conic flybys; with ``gravity=True`` then flown with the Moon's gravity
        (``start_alt_km``, ``capture_alt_km``, ``segment_days``); see
        :func:`moonhop.ephemeris.chain`."""
        from .ephemeris import chain

        return chain(self, date, min_alt_km=min_alt_km, ephemeris=ephemeris, gravity=gravity, **gravity_options)

    def plot(self, frame: str = "se-rot", ax: Any = None, **kw: Any) -> Any:
        """Draw the chain with :func:`moonhop.plot.chain` (needs ``moonhop[plot]``); returns
        the matplotlib Axes."""
        from . import plot

        return plot.chain(self.legs, frame=frame, ax=ax, **kw)

    def summary(self) -> Dict[str, Any]:
        """Legs, names, total TOF, final v-infinity, worst flyby."""
        fb = self.flybys
        has = fb.height > 0 and "feasible" in fb.columns
        return {
            "legs": len(self), "names": " > ".join(self.names), "tof_days": self.tof_days,
            "vinf_start_kms": float(self.legs["vinf_kms"][0]), "vinf_final_kms": self.final_vinf_kms,
            "max_mismatch_kms": float(fb["mismatch_kms"].abs().max()) if has else 0.0,  # type: ignore[arg-type]
            "min_alt_km": float(fb["alt_km"].min()) if has else float("inf"),  # type: ignore[arg-type]
            "feasible": bool(fb["feasible"].all()) if has else True,
            "refined": self.refined,
            "total_dv_kms": (self.optimization["total_dv_kms"] if self.optimization
                             else float(fb["powered_dv_kms"].sum()) if has else 0.0),
        }

    def optimize(
        self,
        min_alt_km: Optional[float] = None,
        objective: str = "min_dv",
        capture_orbit_km: Optional[Tuple[float, float]] = None,
        min_final_vinf_kms: Optional[float] = None,
        epoch_window_days: Optional[Tuple[float, float]] = None,
        max_iterations: Optional[int] = None,
    ) -> "Chain":
        """The cheapest flyable version of this sequence of families (SPEC §9).

        Each leg's departure v-infinity (and, with ``epoch_window_days = (lo, hi)``, the
        start's epoch) is optimised by sequential convex programming (STM sensitivities, a
        second-order-cone subproblem solved with Clarabel in a trust region, every leg
        re-corrected at each step) to minimise the sum of the powered-flyby impulses with
        every periapsis at least ``min_alt_km`` (km; the chain's own by default) above the
        Moon. Objectives: ``min_dv`` (the impulses alone), ``capture`` (plus the burn at the
        last arrival into the lunar orbit ``capture_orbit_km = (periapsis, apoapsis)``
        altitudes, km; default 100 x 10,000 km) and ``escape`` (the last arrival v-infinity at
        least ``min_final_vinf_kms``). A start encounter without an incoming vector (a
        release) keeps the first leg at its speed. ``max_iterations``: the budget of convex
        subproblems (default the optimiser's, ``moonhop_chains::optimize::Settings``: 300).

        Returns a new chain: its legs converged at the optimum, :attr:`flybys` with each
        impulse ``powered_dv_kms`` (km/s) and periapsis, and :attr:`optimization` with the
        outcome: ``status`` (``converged``, ``infeasible``, ``trust_region_collapsed``,
        ``max_iterations``, ``leg_lost``) and totals; ``lost_leg``, ``lost_status`` and
        ``lost_reason`` (the leg that could not be solved at the start point, the corrector's
        status and, in words, why: e.g. its branch does not reach the phase where the exact
        legs before it arrive; -1, ``''`` and ``''`` otherwise); ``edge_leg``, the leg that could not follow the last step when the run
        stopped there (the step promised less than 0.1 m/s and the leg's family folds or ends
        within it, or its correction ran out of budget: the optimum of these families to about
        0.2 m/s), else -1. The best point found is returned whatever the
        status.
        """
        if objective not in ("min_dv", "capture", "escape"):
            raise InvalidInputError(f"invalid objective {objective!r}: expected 'min_dv', 'capture' or 'escape'")
        alt = self.min_alt_km if min_alt_km is None else real("min_alt_km", min_alt_km)
        if not (math.isfinite(alt) and alt >= 0):
            raise InvalidInputError(f"invalid min_alt_km = {alt}: must be finite and >= 0")
        if objective == "capture":
            capture_orbit_km = capture_orbit_km if capture_orbit_km is not None else (100.0, 10_000.0)
        elif capture_orbit_km is not None:
            raise InvalidInputError("capture_orbit_km needs objective='capture'")
        if objective == "escape":
            if min_final_vinf_kms is None:
                raise InvalidInputError("objective='escape' needs min_final_vinf_kms")
            min_final_vinf_kms = real("min_final_vinf_kms", min_final_vinf_kms)
        elif min_final_vinf_kms is not None:
            raise InvalidInputError("min_final_vinf_kms needs objective='escape'")
        cap = None if capture_orbit_km is None else _real_pair("capture_orbit_km", capture_orbit_km, "(periapsis, apoapsis)")
        win = None if epoch_window_days is None else _real_pair("epoch_window_days", epoch_window_days, "(lo, hi)")
        if max_iterations is not None and (isinstance(max_iterations, bool) or not isinstance(max_iterations, int)):
            raise InvalidInputError(f"invalid max_iterations = {max_iterations!r}: expected an integer")
        L = self.legs
        if L.height == 0:
            raise InvalidInputError("invalid chain: no legs to optimise")
        enc = self.encounter
        args = self.db._corrector_args()
        guess, unreached = self._start_guesses()
        res = _moonhop.optimize_chain(
            enc.theta_deg, float(enc.vinf_kms or 0.0), list(enc.vinf_local_kms) if enc.vinf_local_kms else None,
            list(L["departure"]), [g[0] for g in guess], [g[1] for g in guess], [g[2] for g in guess],
            [g[3] for g in guess], min_alt_km=alt,
            capture_orbit_km=cap, min_final_vinf_kms=min_final_vinf_kms, epoch_window_days=win,
            max_iterations=max_iterations, miss_tol_km=args["miss_tol_km"], rtol=args["rtol"],
            impact_alt_km=float(args.get("impact_alt_km", 100.0)))
        shift = float(res["epoch_shift_days"])
        enc2 = replace(enc, theta_deg=float(arrival_phase_deg(enc.theta_deg, shift)), epoch_days=enc.epoch_days + shift)
        g = res["legs"]
        legs: List[_Leg] = []
        epoch = enc2.epoch_days
        for k in range(len(g["name"])):
            legs.append(_leg(g, k, float(g["theta0_deg"][k]), epoch, int(L["branch_id"][k])))
            epoch += float(g["tof_days"][k])
        n = len(legs)
        rest = _table_legs(L.slice(n))
        status = [str(x) for x in g["status"]] + [res["lost_status"] or "not_solved"] * len(rest)
        chain = _chain(self.db, self.start, enc2, legs + rest, alt, self.vinf_tol_kms, refined=True, status=status,
                       miss=[float(x) for x in g["miss_km"]] + [float("nan")] * len(rest),
                       table_names=list(L["table_name"]))
        fb = res["flybys"]
        at = np.asarray(fb["leg"], dtype=np.int64)
        vin = np.hypot(fb["vinf_in_r_kms"], fb["vinf_in_v_kms"])
        vout = np.hypot(fb["vinf_out_r_kms"], fb["vinf_out_v_kms"])
        cl = chain.legs
        chain._flybys = pl.DataFrame({
            "leg": at, "epoch_days": cl["epoch_days"].to_numpy()[at] if n else np.zeros(0),
            "theta_deg": cl["theta0_deg"].to_numpy()[at] if n else np.zeros(0),
            "vinf_in_kms": vin, "vinf_out_kms": vout, "mismatch_kms": vout - vin,
            "bend_deg": np.degrees(fb["bend_rad"]), "max_bend_deg": np.degrees(fb["max_bend_rad"]),
            "rp_km": fb["rp_km"], "alt_km": np.asarray(fb["rp_km"]) - flyby.R_MOON_KM,
            "feasible": np.asarray(fb["feasible"], dtype=bool), "powered_dv_kms": fb["dv_kms"],
        })
        chain.optimization = {key: res[key] for key in ("status", "iterations", "total_dv_kms", "capture_dv_kms",
                                                         "epoch_shift_days", "lost_leg", "lost_status", "edge_leg")}
        lost = int(res["lost_leg"])
        reason = ""
        if lost >= 0:
            reason = f"leg {lost} ({L['name'][lost]}): the corrector's status {res['lost_status']}"
            if unreached is not None and unreached[0] == lost:
                reason += (f"; its branch on the {L['vinf_kms'][lost]:g} km/s level does not reach the phase "
                           f"{unreached[1]:.3f} deg where the exact legs before it arrive (the search "
                           f"interpolated {L['theta0_deg'][lost]:.3f} deg)")
        chain.optimization["lost_reason"] = reason
        return chain

    def refine(self, threads: Optional[int] = None) -> "Chain":
        """Re-solve every leg at the exact incoming v-infinity magnitude and phase.

        Leg by leg: theta0 is the previous leg's exact arrival phase, and the departure speed
        its exact arrival speed (the start encounter's for the first leg, when it has one),
        reached by continuation in v-infinity from the leg's table level with the Rust
        corrector (the database's tolerances). Each flyby's speed mismatch then vanishes (to
        the corrector's precision); its bend is checked against the maximum in :attr:`flybys`.
        A leg's name can change on the way (a revolution crossing a multiple of 30 days turns a
        D into an E): ``name`` is then the refined name and ``table_name`` the one searched. A
        leg that fails to converge ends the refinement: it and the legs after it keep the
        corrector's status (``max_iterations``, ``integration_failed`` ...) and NaN misses.
        """
        L = self.legs
        prev_theta = self.encounter.theta_deg % 360.0
        prev_v: Optional[float] = self.encounter.vinf_kms
        epoch = self.encounter.epoch_days
        out: List[_Leg] = []
        status: List[str] = []
        miss: List[float] = []
        args = self.db._corrector_args()
        for k, r in enumerate(L.iter_rows(named=True)):
            target = prev_v if prev_v is not None else r["vinf_kms"]
            v0, lat0, tof0 = self._guess(r, prev_theta)
            res = _moonhop.correct([v0], [prev_theta], [r["departure"]], [lat0], [tof0],
                                   vinf_to_kms=[target], threads=threads, **args)
            st = res["status"][0]
            if st != "converged":
                rest = _table_legs(L.slice(k))
                return _chain(self.db, self.start, self.encounter, out + rest, self.min_alt_km, self.vinf_tol_kms,
                              refined=True, status=status + [st] * len(rest), miss=miss + [float("nan")] * len(rest),
                              table_names=list(L["table_name"]))
            leg = _leg(res, 0, prev_theta, epoch, int(r["branch_id"]))
            out.append(leg)
            status.append("converged")
            miss.append(float(res["miss_km"][0]))
            prev_theta, prev_v, epoch = leg["theta_f_deg"], leg["vinf_f_kms"], epoch + leg["tof_days"]
        return _chain(self.db, self.start, self.encounter, out, self.min_alt_km, self.vinf_tol_kms, refined=True,
                      status=status, miss=miss, table_names=list(L["table_name"]))


    def _start_guesses(self) -> Tuple[List[Tuple[float, float, float, float]], Optional[Tuple[int, float]]]:
        """(v-infinity, theta0, lat0, TOF) per leg for the optimiser's start point, leg by leg
        at the exact phase that the corrected legs before it give: each leg re-interpolated on
        its branch there and continued in v-infinity to the incoming speed (as :meth:`refine`;
        the release speed for the first leg of a release), kept when it keeps its family's name
        and the next leg's branch reaches the phase it then arrives at; otherwise corrected at
        its table level (the speed
        the search chained it at, the flyby's mismatch then an impulse for the optimiser to
        remove). A leg that converges neither way keeps its table values, and so do the legs
        after it.

        The look-ahead matters on long legs: a leg moved by a few hundredths of a km/s from
        its level can arrive days later (an ``Eii`` leg of 147 d continued from 0.9 to 0.87
        km/s became an ``AEio`` leg of 155 d), 100 deg of phase away from where the next
        leg's family exists; the optimiser started there lost that leg (``leg_lost``, the
        corrector singular or out of range at the first point). Also returns the first leg
        whose branch does not reach the phase that the legs before it arrive at, with that
        phase (deg), or None. A walk in v-infinity that
        changes the name has usually left the branch (an ``ADCio`` leg of 179 d walked from 2.1
        to 2.104 km/s arrived as ``DDii`` 5 d later); the optimiser's own moves are guarded
        against such jumps (``moonhop_chains::leg::accepts``), the walk is not."""
        args = self.db._corrector_args()
        theta = self.encounter.theta_deg % 360.0
        v_in: Optional[float] = self.encounter.vinf_kms
        rows = list(self.legs.iter_rows(named=True))
        out: List[Tuple[float, float, float, float]] = []
        unreached: Optional[Tuple[int, float]] = None
        for k, r in enumerate(rows):
            level, lat0, tof0 = self._guess(r, theta)
            nxt = rows[k + 1] if k + 1 < len(rows) else None
            res = None
            for target in ([v_in] if v_in else []) + [level]:
                res = _moonhop.correct([level], [theta], [r["departure"]], [lat0], [tof0], vinf_to_kms=[target], **args)
                if res["status"][0] != "converged":
                    continue
                if target == level or (res["name"][0] == r["name"]
                                       and (nxt is None or self._reaches(nxt, float(res["theta_f_deg"][0])))):
                    break
            if res is None or res["status"][0] != "converged":
                out.append((float(r["vinf_kms"]), float(r["theta0_deg"]), float(r["lat0_deg"]), float(r["tof_days"])))
                out.extend((float(x["vinf_kms"]), float(x["theta0_deg"]), float(x["lat0_deg"]), float(x["tof_days"]))
                           for x in rows[k + 1:])
                return out, unreached
            free = k > 0 or self.encounter.vinf_local_kms is not None
            if free and nxt is not None and not self._reaches(nxt, float(res["theta_f_deg"][0])):
                res = self._aim(r, nxt, theta, level, res, args)
            if nxt is not None and unreached is None and not self._reaches(nxt, float(res["theta_f_deg"][0])):
                unreached = (k + 1, float(res["theta_f_deg"][0]) % 360.0)
            out.append((float(res["vinf_kms"][0]), theta, float(res["lat0_deg"][0]), float(res["tof_days"][0])))
            theta, v_in = float(res["theta_f_deg"][0]), float(res["vinf_f_kms"][0])
        return out, unreached

    def _aim(self, r: Mapping[str, Any], nxt: Mapping[str, Any], theta: float, level: float,
             res: Dict[str, Any], args: Dict[str, Any]) -> Dict[str, Any]:
        """Leg row `r` at phase `theta` continued in its departure v-infinity (secant steps,
        at most ``vinf_tol_kms`` from its level) until it arrives where the next leg's branch
        exists: at the next leg's searched phase, which lies on that branch. The search
        interpolates long legs' TOF between table members, and a hundredth of a day is a
        tenth of a degree of arrival phase: an ``ABBBio`` leg searched at 104.37 deg, 0.26 deg
        inside the end of its branch, was out of reach from the exact arrival at 104.63 deg.
        Returns the corrected leg whose arrival the next branch reaches, else `res`."""
        target = float(nxt["theta0_deg"])

        def miss(x: Dict[str, Any]) -> float:
            return (float(x["theta_f_deg"][0]) - target + 180.0) % 360.0 - 180.0

        def at(v: float) -> Optional[Dict[str, Any]]:
            x = _moonhop.correct([float(res["vinf_kms"][0])], [theta], [r["departure"]], [float(res["lat0_deg"][0])],
                                 [float(res["tof_days"][0])], vinf_to_kms=[v], **args)
            ok = x["status"][0] == "converged" and x["name"][0] == res["name"][0]
            return x if ok else None

        v0, f0 = float(res["vinf_kms"][0]), miss(res)
        v1 = v0 + 1e-4
        for _ in range(8):
            x = at(v1)
            if x is None or not (abs(v1 - level) <= self.vinf_tol_kms):
                return res
            if self._reaches(nxt, float(x["theta_f_deg"][0])):
                return x
            f1 = miss(x)
            if f1 == f0:
                return res
            v0, f0, v1 = v1, f1, v1 - f1 * (v1 - v0) / (f1 - f0)
        return res

    def _reaches(self, r: Mapping[str, Any], theta: float) -> bool:
        """Whether the branch of leg row `r` reaches the phase `theta` (deg) on its level."""
        return self.db.chain_index.on_branch(float(r["vinf_kms"]), r["departure"], float(theta) % 360.0,
                                             int(r["branch_id"]), float(r["lat0_deg"]), float(r["tof_days"])) is not None

    def _guess(self, r: Mapping[str, Any], theta: float) -> Tuple[float, float, float]:
        """(v-infinity level, lat0, TOF) of the leg's branch re-interpolated at `theta` (the
        refined phase can differ from the searched one by degrees), nearest to the searched
        leg; the searched values when the branch does not reach `theta`
        (``moonhop_chains::segments::BranchIndex::on_branch``)."""
        hit = self.db.chain_index.on_branch(float(r["vinf_kms"]), r["departure"], float(theta), int(r["branch_id"]),
                                            float(r["lat0_deg"]), float(r["tof_days"]))
        if hit is None:
            return float(r["vinf_kms"]), float(r["lat0_deg"]), float(r["tof_days"])
        return float(hit[0]), float(hit[1]), float(hit[2])


class Chains(List[Chain]):
    """The chains of a search, best first, with their tables stacked (column ``chain``).

    After a search that flies its candidates (a start with a date): :attr:`flights`, the
    counts ``candidates`` (the model search's), ``tried`` (flown), ``fly``, ``leg_lost`` (a leg
    did not re-converge in DE421 with a massless Moon), ``infeasible`` (no flyable chain with
    the Moon's gravity), ``outside_soi`` (flown with gravity, but a flyby or the last periapsis
    outside the Moon's sphere of influence: no lunar encounter there), ``duplicate`` (flown onto the trajectory of
    a cheaper chain that flies), ``failed`` (a flight's integration failed), ``screened``
    (dropped by the model screen, never flown); :attr:`tried`, one row per candidate looked at,
    in the order flown (those the screen dropped that no flight reached last): ``model_rank``,
    ``names``, ``outcome``, ``cost`` (the real cost, NaN unless it flies), ``reason``;
    :attr:`dropped`, the rows of :attr:`tried` that do not fly (without ``cost``)."""

    flights: Optional[Dict[str, int]] = None
    tried: Optional[pl.DataFrame] = None
    dropped: Optional[pl.DataFrame] = None

    @property
    def legs(self) -> pl.DataFrame:
        """Every chain's legs, with a ``chain`` column (its index here)."""
        return _stack([c.legs for c in self])

    @property
    def flybys(self) -> pl.DataFrame:
        """Every chain's flybys, with a ``chain`` column."""
        return _stack([c.flybys for c in self])

    def summary(self) -> pl.DataFrame:
        """One row per chain (:meth:`Chain.summary`)."""
        return pl.DataFrame([dict(chain=i, **c.summary()) for i, c in enumerate(self)])

    def refine(self, threads: Optional[int] = None, only_ok: bool = False) -> "Chains":
        """Every chain refined (:meth:`Chain.refine`), in order; with ``only_ok``, only those
        whose legs all converged and whose flybys are all feasible (:attr:`Chain.ok`)."""
        out = [c.refine(threads=threads) for c in self]
        return Chains([c for c in out if c.ok or not only_ok])


def _stack(frames: List[pl.DataFrame]) -> pl.DataFrame:
    if not frames:
        return pl.DataFrame()
    return pl.concat([f.with_columns(pl.lit(i, dtype=pl.Int64).alias("chain")).select(["chain", *f.columns])
                      for i, f in enumerate(frames)], how="vertical_relaxed")


def escapes(
    encounter: Encounter,
    min_alt_km: float = 100.0,
    distance_km: float = 3.0e6,
    within_days: float = 365.0,
    lat_step_deg: float = 1.0,
    rtol: Optional[float] = None,
) -> pl.DataFrame:
    """Departures from ``encounter`` that leave the Earth-Moon system.

    Scans departure latitudes (both subscripts, grid ``lat_step_deg``) at the encounter's
    speed, keeps those reachable by a ballistic flyby of its incoming vector above
    ``min_alt_km`` (every direction when it has none), propagates each for ``within_days``
    and returns those that get farther than ``distance_km`` from the Earth: columns
    ``departure``, ``lat_deg``, ``bend_deg``, ``max_bend_deg``, ``days_to_distance``,
    ``r_final_km``, sorted by ``days_to_distance``.
    """

    lat_step_deg, min_alt_km = real("lat_step_deg", lat_step_deg), real("min_alt_km", min_alt_km)
    distance_km, within_days = real("distance_km", distance_km), real("within_days", within_days)
    if not (math.isfinite(lat_step_deg) and 0 < lat_step_deg <= 90):
        raise InvalidInputError(f"invalid lat_step_deg = {lat_step_deg}: must lie in (0, 90]")
    if not (math.isfinite(min_alt_km) and min_alt_km >= 0):
        raise InvalidInputError(f"invalid min_alt_km = {min_alt_km}: must be finite and >= 0")
    if not (math.isfinite(distance_km) and distance_km > 0):
        raise InvalidInputError(f"invalid distance_km = {distance_km}: must be positive")
    if not (math.isfinite(within_days) and 0 < within_days <= 10_000):
        raise InvalidInputError(f"invalid within_days = {within_days}: must lie in (0, 10000]")
    v = float(encounter.vinf_kms or 0.0)
    rows = []
    lats = np.arange(-90.0 + 0.5 * lat_step_deg, 90.0, lat_step_deg)
    maxb = float(max_bend_rad(v, min_alt_km))
    for dep in ("i", "o"):
        vout = vinf_local(v, lats, dep)
        bend = (bend_rad(np.asarray(encounter.vinf_local_kms)[None, :], vout) if encounter.vinf_local_kms is not None
                else np.zeros(len(lats)))
        for lat, b in zip(lats, bend):
            if b > maxb:
                continue
            try:
                tr = propagate(v, encounter.theta_deg, dep, float(lat), within_days, n_points=int(within_days) + 1,
                               frame="eci", rtol=rtol)
            except IntegrationError:  # a collision course with the Earth
                continue
            r = np.hypot(tr["x_km"].to_numpy(), tr["y_km"].to_numpy())
            far = np.nonzero(r > distance_km)[0]
            if len(far):
                rows.append({"departure": dep, "lat_deg": float(lat), "bend_deg": math.degrees(b),
                             "max_bend_deg": math.degrees(maxb), "days_to_distance": float(tr["t_days"][int(far[0])]),
                             "r_final_km": float(r[-1])})
    schema = {"departure": pl.String, "lat_deg": pl.Float64, "bend_deg": pl.Float64, "max_bend_deg": pl.Float64,
              "days_to_distance": pl.Float64, "r_final_km": pl.Float64}
    return pl.DataFrame(rows, schema=schema).sort("days_to_distance")
