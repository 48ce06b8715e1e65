"""Plots of transfer databases, single transfers and flyby chains (matplotlib).

Needs the optional extra: ``pip install 'moonhop[plot]'``. matplotlib is imported when a
function of this module is first called, never by ``import moonhop`` or ``import moonhop.plot``.

Every function draws into ``ax`` (a new figure and axes when ``ax`` is None) and returns the
matplotlib Axes, so that plots can be overlaid, arranged in subplots and saved by the caller.

- :func:`coverage`: the solar phase angles covered by each family (the paper's Figure 8).
- :func:`vs_theta0`, :func:`tof_vs_theta0`, :func:`vinf_f_vs_theta0`: a column against theta0,
  one colour per family.
- :func:`trajectory`: one transfer in ``eci`` (departure rotated onto +x, as in the paper's
  Figures 10-12), ``se-rot`` (Sun on -x, Figures 14-16) or ``moon-rot``.
- :func:`chain`: the legs of a flyby chain, one colour per leg, in a frame common to every leg.
- :func:`globe`: departure and arrival v-infinity vectors in the Moon's (Rhat, Vhat) plane.
- :func:`launch_window`: the cost of the best chain that flies against the launch date.
- :func:`lowthrust_trajectory`, :func:`lowthrust_accelerations`, :func:`lowthrust_mass`: a
  low-thrust flight (:class:`moonhop.lowthrust.LowThrustFlight`): its path in ICRF or in the
  Sun–Earth rotating frame with the thrust arcs drawn thicker, its thrust and solar-gradient
  accelerations over time (Horyu-VI's Fig. 5), its mass over time.

Conventions (SPEC §1, §6): positions are Earth-centred, in km and drawn in units of
``km_per_unit`` km (default 10^6 km, named in the axis labels); angles in degrees; ``theta0``
is the Moon's angle from the anti-Sun direction at departure (0 = full Moon).

Artists that tests and callers may want to find carry a ``gid``: ``"moonhop-trajectory"``
(the sampled path of a transfer or of a chain leg), ``"moonhop-moon-orbit"``, ``"moonhop-earth"``,
``"moonhop-departure"``, ``"moonhop-arrival"``, ``"moonhop-flyby"``; Sun arrows ``"moonhop-sun-<angle deg>"``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
import numpy.typing as npt
import polars as pl

from ._moonhop import InvalidInputError, constants
from ._checks import real, text
from ._propagate import propagate

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["chain", "coverage", "ephemeris_chain", "flyby_dv", "globe", "lowthrust_accelerations", "lowthrust_figures", "lowthrust_mass",
           "lowthrust_trajectory", "tof_vs_theta0", "trajectory", "vinf_f_vs_theta0", "vs_theta0"]

_C = constants()
A_MOON_KM: float = _C["a_moon_km"]
R_EARTH_KM: float = _C["r_earth_km"]
W_SUN_RAD_S: float = _C["w_sun_rad_s"]
SECONDS_PER_DAY: float = _C["seconds_per_day"]

FRAMES = ("eci", "se-rot", "moon-rot")

#: Default largest theta0 step (deg) between two solutions of one branch that still counts as
#: continuous coverage. The shipped database samples branches at <= 1 deg.
GAP_DEG = 2.0

#: Axis labels of the database columns that are commonly plotted against theta0.
_LABELS: Dict[str, str] = {
    "tof_days": "time of flight (days)",
    "vinf_kms": "departure v∞ (km/s)",
    "vinf_f_kms": "arrival v∞ (km/s)",
    "lat0_deg": "departure latitude (deg)",
    "lat_f_deg": "arrival latitude (deg)",
    "theta_f_deg": "arrival solar phase θf (deg)",
    "perigee_km": "perigee radius (km)",
    "apogee_km": "apogee radius (km)",
    "apogee_angle_deg": "apogee angle from the Sun direction (deg)",
    "miss_km": "miss distance (km)",
    "jacobi": "Jacobi constant (km²/s²)",
}

_THETA0_LABEL = "solar phase angle at departure θ0 (deg)"

_LEG_COLUMNS = ("leg", "name", "vinf_kms", "theta0_deg", "departure", "lat0_deg", "tof_days", "epoch_days")


# --------------------------------------------------------------------------------------------
# helpers


def _pyplot() -> Any:
    """Import matplotlib.pyplot, or explain how to install it."""
    try:
        import matplotlib.pyplot as plt
    except ImportError as e:
        raise ImportError(
            "moonhop.plot needs matplotlib, an optional dependency: pip install 'moonhop[plot]'"
        ) from e
    return plt


def _axes(ax: Optional["Axes"], figsize: Tuple[float, float]) -> "Axes":
    if ax is not None:
        return ax
    plt = _pyplot()
    fig = plt.figure(figsize=figsize, layout="constrained")
    new: "Axes" = fig.add_subplot()
    return new


def _positive(name: str, x: Any) -> float:
    """``x`` as a positive finite float, or :class:`InvalidInputError` naming the argument."""
    v = real(name, x)
    if not (v > 0.0 and math.isfinite(v)):
        raise InvalidInputError(f"invalid {name} = {x}: must be positive and finite")
    return v


def _check_frame(frame: str) -> None:
    if text("frame", frame) not in FRAMES:
        raise InvalidInputError(f"unknown frame {frame!r}: expected one of {', '.join(FRAMES)}")


def _check_table(df: Any, columns: Sequence[str], what: str) -> pl.DataFrame:
    if not isinstance(df, pl.DataFrame):
        raise InvalidInputError(f"{what} must be a polars DataFrame, got {type(df).__name__}")
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise InvalidInputError(f"{what} lacks column(s) {', '.join(missing)}")
    if df.height == 0:
        raise InvalidInputError(f"{what} is empty")
    return df


def _select(
    df: pl.DataFrame,
    vinf_kms: Optional[float],
    departure: Optional[str],
    names: Optional[Sequence[str]],
    statuses: Optional[Sequence[str]],
    what: str,
) -> pl.DataFrame:
    """Filter the rows of a transfers table; refuse an empty result."""
    if vinf_kms is not None:
        _check_table(df, ["vinf_kms"], what)
        v = real("vinf_kms", vinf_kms)
        df = df.filter((pl.col("vinf_kms") - v).abs() <= 1e-9 * max(1.0, abs(v)))
    if departure is not None:
        if departure not in ("i", "o"):
            raise InvalidInputError(f"invalid departure {departure!r}: expected 'i' or 'o'")
        _check_table(df, ["departure"], what)
        df = df.filter(pl.col("departure") == departure)
    if names is not None:
        df = df.filter(pl.col("name").is_in(_strings("names", names)))
    if statuses is not None and "status" in df.columns:
        df = df.filter(pl.col("status").is_in(_strings("statuses", statuses)))
    if df.height == 0:
        raise InvalidInputError(
            f"{what} has no rows with vinf_kms={vinf_kms}, departure={departure}, names={names}, "
            f"status in {statuses}"
        )
    return df


def _strings(name: str, xs: Any) -> List[str]:
    """A list of strings (not one string: that is a list of letters), or InvalidInputError."""
    if isinstance(xs, str) or not isinstance(xs, (list, tuple, set, frozenset)):
        raise InvalidInputError(f"invalid {name} = {xs!r}: expected a list of strings")
    return [text(name, x) for x in xs]


def _groups(df: pl.DataFrame) -> List[Tuple[str, Optional[float], pl.DataFrame]]:
    """Split by family name, and by v-infinity level when the table holds several levels."""
    by_level = "vinf_kms" in df.columns and df["vinf_kms"].n_unique() > 1
    keys = ["name", "vinf_kms"] if by_level else ["name"]
    out: List[Tuple[str, Optional[float], pl.DataFrame]] = []
    for key, sub in df.group_by(keys, maintain_order=True):
        level = float(key[1]) if by_level else None
        out.append((str(key[0]), level, sub))
    return out


def _label(name: str, vinf: Optional[float]) -> str:
    return name if vinf is None else f"{name} ({vinf:g} km/s)"


def _order(groups: List[Tuple[str, Optional[float], pl.DataFrame]], order: str) -> None:
    """Sort family groups in place: by median TOF (then name), or by name."""
    if order == "tof":
        def key(g: Tuple[str, Optional[float], pl.DataFrame]) -> Tuple[float, float, str]:
            tof = g[2]["tof_days"].median() if "tof_days" in g[2].columns else None
            return (g[1] or 0.0, float(tof) if tof is not None else math.inf, g[0])  # type: ignore[arg-type]
        groups.sort(key=key)
    elif order == "name":
        groups.sort(key=lambda g: (g[1] or 0.0, len(g[0]), g[0]))
    else:
        raise InvalidInputError(f"invalid order {order!r}: expected 'tof' or 'name'")


def _styles(n: int) -> List[Tuple[Any, str]]:
    """n distinguishable (colour, marker) pairs: tab10/tab20 colours, then marker shapes."""
    plt = _pyplot()
    cmap = plt.get_cmap("tab10" if n <= 10 else "tab20")
    k = cmap.N
    markers = "os^Dv<>ph"
    return [(cmap(i % k), markers[(i // k) % len(markers)]) for i in range(n)]


def _revs(name: str, rows: pl.DataFrame) -> int:
    """Revolutions of a family: the table's ``revs`` column; for a hand-made table without it,
    the name's capital letters minus one (SPEC §3)."""
    if "revs" in rows.columns and rows.height:
        return int(rows["revs"][0])
    return max(sum(ch.isupper() for ch in name) - 1, 0)


def _unit_label(km_per_unit: float) -> str:
    if km_per_unit == 1.0:
        return "km"
    p = math.log10(km_per_unit)
    if abs(p - round(p)) < 1e-12:
        return f"$10^{{{int(round(p))}}}$ km"
    return f"{km_per_unit:g} km"


def _rot(x: npt.NDArray[np.float64], y: npt.NDArray[np.float64], ang_rad: float) -> Tuple[
    npt.NDArray[np.float64], npt.NDArray[np.float64]
]:
    """Rotate points counter-clockwise by ``ang_rad`` about the Earth."""
    c, s = math.cos(ang_rad), math.sin(ang_rad)
    return c * x - s * y, s * x + c * y


def _field(transfer: Any, key: str, *aliases: str) -> Any:
    """A transfer's field, from a mapping (a DataFrame row) or an object's attribute."""
    for k in (key, *aliases):
        if isinstance(transfer, Mapping):
            if k in transfer:
                return transfer[k]
        elif hasattr(transfer, k):
            return getattr(transfer, k)
    raise InvalidInputError(f"transfer lacks field {key!r}")


def _as_transfer(transfer: Any) -> Dict[str, Any]:
    if isinstance(transfer, pl.DataFrame):
        if transfer.height != 1:
            raise InvalidInputError(f"transfer must be one row, got a DataFrame of {transfer.height} rows")
        transfer = transfer.row(0, named=True)
    out = {
        "vinf_kms": real("vinf_kms", _field(transfer, "vinf_kms")),
        "theta0_deg": real("theta0_deg", _field(transfer, "theta0_deg")),
        "departure": text("departure", _field(transfer, "departure")),
        "lat0_deg": real("lat0_deg", _field(transfer, "lat0_deg", "lat_deg")),
        "tof_days": real("tof_days", _field(transfer, "tof_days")),
    }
    try:
        out["name"] = str(_field(transfer, "name"))
    except InvalidInputError:
        out["name"] = ""
    return out


def _path(t: Dict[str, Any], frame: str, n_points: int) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    df = propagate(t["vinf_kms"], t["theta0_deg"], t["departure"], t["lat0_deg"], t["tof_days"],
                   n_points=n_points, frame=frame)
    return df["x_km"].to_numpy(), df["y_km"].to_numpy()


def _has_gid(ax: "Axes", gid: str) -> bool:
    return any(a.get_gid() == gid for a in ax.get_children())


def _scene(ax: "Axes", km_per_unit: float, show_moon_orbit: bool, show_earth: bool) -> None:
    """Draw the lunar orbit and the Earth once per Axes; equal aspect; axis labels."""
    if show_moon_orbit and not _has_gid(ax, "moonhop-moon-orbit"):
        a = np.linspace(0.0, 2.0 * math.pi, 721)
        ax.plot(A_MOON_KM * np.cos(a) / km_per_unit, A_MOON_KM * np.sin(a) / km_per_unit,
                color="0.6", lw=0.8, ls="--", gid="moonhop-moon-orbit", label="_nolegend_", zorder=1)
    if show_earth and not _has_gid(ax, "moonhop-earth"):
        ax.plot([0.0], [0.0], marker="o", ms=7, color="tab:blue", mec="navy", ls="none",
                gid="moonhop-earth", label="_nolegend_", zorder=4)
        ax.annotate("Earth", (0.0, 0.0), xytext=(6, -10), textcoords="offset points", fontsize="small")
    unit = _unit_label(km_per_unit)
    ax.set_xlabel(f"x ({unit})")
    ax.set_ylabel(f"y ({unit})")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3, alpha=0.5)


def _sun_arrow(ax: "Axes", angle_rad: float, reach: float, text: str, colour: Any = "orange") -> None:
    """An arrow towards the Sun, at ``angle_rad``, ending ``reach`` (axis units) from the Earth;
    drawn once per Axes and direction."""
    gid = f"moonhop-sun-{round(math.degrees(angle_rad) % 360.0, 3)}"
    if _has_gid(ax, gid):
        return
    u = np.array([math.cos(angle_rad), math.sin(angle_rad)])
    tail, tip = 0.7 * reach * u, reach * u
    ax.update_datalim(np.array([tail, tip]))
    ax.annotate("", xy=(float(tip[0]), float(tip[1])), xytext=(float(tail[0]), float(tail[1])), gid=gid,
                arrowprops={"arrowstyle": "-|>", "color": colour, "lw": 2})
    ax.annotate(text, xy=(float(tail[0]), float(tail[1])), xytext=(0, 6), textcoords="offset points",
                color=colour, fontsize="small", ha="center")


def _reach(x: npt.NDArray[np.float64], y: npt.NDArray[np.float64], angle_rad: float, km_per_unit: float) -> float:
    """How far the drawing extends from the Earth towards ``angle_rad`` (at least past the
    lunar orbit), in axis units."""
    along = x * math.cos(angle_rad) + y * math.sin(angle_rad)
    return max(float(np.max(along)), 1.25 * A_MOON_KM / km_per_unit)


# --------------------------------------------------------------------------------------------
# families against theta0


def _intervals(theta_deg: npt.NDArray[np.float64], gap_deg: float) -> List[Tuple[float, float]]:
    """Arcs of [0, 360) deg covered by the sorted samples of one branch.

    Consecutive samples closer than ``gap_deg`` belong to one arc; the arc ending below 360 and
    the one starting above 0 join when the wrap-around step is also closer than ``gap_deg``.
    Arcs are returned inside [0, 360]; an arc crossing 360 is returned as two.
    """
    t = np.unique(np.mod(theta_deg, 360.0))
    if t.size == 1:
        return [(float(t[0]), float(t[0]))]
    cut = np.nonzero(np.diff(t) > gap_deg)[0]
    starts = np.concatenate([[0], cut + 1])
    ends = np.concatenate([cut, [t.size - 1]])
    arcs = [(float(t[s]), float(t[e])) for s, e in zip(starts, ends)]
    if t[0] + 360.0 - t[-1] <= gap_deg:
        if len(arcs) == 1:
            return [(0.0, 360.0)]
        first, last = arcs[0], arcs[-1]
        arcs = [(0.0, first[1])] + arcs[1:-1] + [(last[0], 360.0)]
    return arcs


def _union(arcs: List[Tuple[float, float]]) -> List[Tuple[float, float]]:
    out: List[Tuple[float, float]] = []
    for lo, hi in sorted(arcs):
        if out and lo <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], hi))
        else:
            out.append((lo, hi))
    return out


def coverage(
    transfers: pl.DataFrame,
    vinf_kms: Optional[float] = None,
    departure: Optional[str] = None,
    names: Optional[Sequence[str]] = None,
    gap_deg: float = GAP_DEG,
    statuses: Optional[Sequence[str]] = ("converged",),
    order: str = "tof",
    min_width_deg: float = 0.5,
    height: float = 0.7,
    ax: Optional["Axes"] = None,
    **bar_kw: Any,
) -> "Axes":
    """Draw which solar phase angles each family covers (the paper's Figure 8).

    One horizontal row per family name (per name and v-infinity level when the selection holds
    several levels), with bars over the theta0 intervals, deg in [0, 360], where the family has
    solutions. An interval is a run of one branch's theta0 values (column ``branch_id``) whose
    steps are at most ``gap_deg``; runs across theta0 = 360/0 join when the step across it is
    small too. The intervals of every branch of a name are merged. Bars are coloured by the
    number of revolutions of the name (legend).

    Args:
        transfers: database rows (``polars.read_parquet("data/moonhop-default.parquet")``), with
            at least ``name``, ``branch_id`` and ``theta0_deg`` (deg); ``vinf_kms`` (km/s),
            ``departure`` and ``status`` are used to filter when present.
        vinf_kms: keep only this departure v-infinity level, km/s.
        departure: keep only ``"i"`` or ``"o"`` departures.
        names: keep only these family names.
        gap_deg: largest theta0 step, deg, that still counts as continuous coverage.
        statuses: keep only rows with these ``status`` values (None: all rows).
        order: row order, ``"tof"`` (median time of flight, shortest at the top) or ``"name"``.
        min_width_deg: drawn width, deg, of an interval holding a single solution.
        height: bar height as a fraction of the row spacing.
        ax: Axes to draw into; a new figure when None.
        **bar_kw: passed to :meth:`matplotlib.axes.Axes.broken_barh` (overrides the colours).

    Returns:
        The Axes. It holds one bar collection per row (``ax.collections``, top row first).

    Raises:
        InvalidInputError (a ValueError): not a DataFrame, a column missing, no rows selected,
            ``gap_deg`` not positive.
    """
    df = _check_table(transfers, ["name", "branch_id", "theta0_deg"], "transfers")
    gap_deg = _positive("gap_deg", gap_deg)
    min_width_deg, height = _positive("min_width_deg", min_width_deg), _positive("height", height)
    df = _select(df, vinf_kms, departure, names, statuses, "transfers")
    groups = _groups(df)
    _order(groups, order)

    ax = _axes(ax, (8.0, 0.28 * len(groups) + 1.6))
    plt = _pyplot()
    revs = sorted({_revs(g[0], g[2]) for g in groups})
    cmap = plt.get_cmap("viridis")
    colour = {r: cmap(0.85 * i / max(len(revs) - 1, 1)) for i, r in enumerate(revs)}
    seen = set()
    for row, (name, _, sub) in enumerate(groups):
        arcs: List[Tuple[float, float]] = []
        for (_bid,), branch in sub.group_by(["branch_id"], maintain_order=True):
            arcs += _intervals(branch["theta0_deg"].to_numpy(), gap_deg)
        spans = [(lo, max(hi - lo, min_width_deg) if hi == lo else hi - lo) for lo, hi in _union(arcs)]
        r = _revs(name, sub)
        kw = {"facecolors": colour[r], "edgecolor": "none"}
        kw.update(bar_kw)
        label = f"{r} rev" if r not in seen else "_nolegend_"
        seen.add(r)
        ax.broken_barh(spans, (row - height / 2.0, height), label=label, **kw)
    ax.set_yticks(range(len(groups)), [_label(n, v) for n, v, _ in groups], fontsize="small")
    ax.set_ylim(len(groups) - 0.5, -0.5)
    ax.set_xlim(0.0, 360.0)
    ax.set_xticks(np.arange(0.0, 361.0, 45.0))
    ax.set_xlabel(_THETA0_LABEL)
    ax.set_ylabel("family")
    ax.grid(True, axis="x", lw=0.3, alpha=0.6)
    levels = df["vinf_kms"].unique().sort().to_list() if "vinf_kms" in df.columns else []
    title = "Family coverage in solar phase"
    if len(levels) == 1:
        title += f", v∞ = {levels[0]:g} km/s"
    if departure is not None:
        title += f", departure {departure}"
    ax.set_title(title)
    handles = [h for h in ax.collections if not str(h.get_label()).startswith("_")]
    handles.sort(key=lambda h: int(str(h.get_label()).split()[0]))
    ax.legend(handles=handles, fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return ax


def vs_theta0(
    transfers: pl.DataFrame,
    y: str = "tof_days",
    vinf_kms: Optional[float] = None,
    departure: Optional[str] = None,
    names: Optional[Sequence[str]] = None,
    statuses: Optional[Sequence[str]] = ("converged",),
    connect: bool = False,
    gap_deg: float = GAP_DEG,
    order: str = "tof",
    legend: bool = True,
    ax: Optional["Axes"] = None,
    **line_kw: Any,
) -> "Axes":
    """Draw a column against the solar phase angle theta0 (deg), one colour per family name.

    Args:
        transfers: database rows with ``name``, ``theta0_deg`` (deg) and ``y``; ``vinf_kms``,
            ``departure``, ``status`` filter when present. With several v-infinity levels
            selected, each (name, level) pair gets its own colour.
        y: the column on the vertical axis, e.g. ``"tof_days"`` (days) or ``"vinf_f_kms"``
            (km/s); any numeric column, in its own unit.
        vinf_kms: keep only this departure v-infinity level, km/s.
        departure: keep only ``"i"`` or ``"o"`` departures.
        names: keep only these family names.
        statuses: keep only rows with these ``status`` values (None: all rows).
        connect: join the samples of each branch (``branch_id``) with lines, broken where the
            theta0 step exceeds ``gap_deg`` (deg); samples are taken in ``branch_seq`` order
            when that column exists, else in theta0 order. Default: markers only.
        gap_deg: see ``connect``.
        order: legend order, ``"tof"`` (median time of flight) or ``"name"``.
        legend: draw a legend (outside the axes, on the right).
        ax: Axes to draw into; a new figure when None.
        **line_kw: passed to :meth:`matplotlib.axes.Axes.plot`.

    Returns:
        The Axes; ``ax.lines`` holds one line per family, in legend order.

    Raises:
        InvalidInputError (a ValueError): not a DataFrame, a column missing, no rows selected.
    """
    df = _check_table(transfers, ["name", "theta0_deg", text("y", y)], "transfers")
    gap_deg = _positive("gap_deg", gap_deg)
    if connect:
        _check_table(df, ["branch_id"], "transfers")
    df = _select(df, vinf_kms, departure, names, statuses, "transfers")
    groups = _groups(df)
    _order(groups, order)
    ax = _axes(ax, (9.0, 5.0))
    styles = _styles(len(groups))
    for (name, vinf, sub), (colour, marker) in zip(groups, styles):
        if connect:
            xs: List[npt.NDArray[np.float64]] = []
            ys: List[npt.NDArray[np.float64]] = []
            for _, branch in sub.group_by(["branch_id"], maintain_order=True):
                branch = branch.sort("branch_seq" if "branch_seq" in branch.columns else "theta0_deg")
                bx = branch["theta0_deg"].to_numpy().astype(np.float64)
                by = branch[y].to_numpy().astype(np.float64)
                cut = np.nonzero(np.abs(np.diff(bx)) > gap_deg)[0] + 1
                xs.append(np.insert(bx, cut, np.nan))
                ys.append(np.insert(by, cut, np.nan))
                xs.append(np.array([np.nan]))
                ys.append(np.array([np.nan]))
            x, yv = np.concatenate(xs)[:-1], np.concatenate(ys)[:-1]
        else:
            x = sub["theta0_deg"].to_numpy().astype(np.float64)
            yv = sub[y].to_numpy().astype(np.float64)
        kw: Dict[str, Any] = {"color": colour, "marker": marker, "ms": 2.5,
                              "ls": "-" if connect else "none", "lw": 1.0}
        kw.update(line_kw)
        ax.plot(x, yv, label=_label(name, vinf), **kw)
    ax.set_xlim(0.0, 360.0)
    ax.set_xticks(np.arange(0.0, 361.0, 45.0))
    ax.set_xlabel(_THETA0_LABEL)
    ax.set_ylabel(_LABELS.get(y, y))
    ax.grid(True, lw=0.3, alpha=0.5)
    levels = df["vinf_kms"].unique().sort().to_list() if "vinf_kms" in df.columns else []
    if len(levels) == 1:
        ax.set_title(f"v∞ = {levels[0]:g} km/s" + (f", departure {departure}" if departure else ""))
    if legend:
        ax.legend(fontsize="x-small", loc="upper left", bbox_to_anchor=(1.01, 1.0),
                  ncol=max(1, math.ceil(len(groups) / 25)), markerscale=2.0)
    return ax


def tof_vs_theta0(transfers: pl.DataFrame, **kwargs: Any) -> "Axes":
    """Draw the time of flight (days) against theta0 (deg) per family: :func:`vs_theta0` with
    ``y="tof_days"``; takes the same keyword arguments and returns the Axes."""
    return vs_theta0(transfers, y="tof_days", **kwargs)


def vinf_f_vs_theta0(transfers: pl.DataFrame, **kwargs: Any) -> "Axes":
    """Draw the arrival v-infinity (km/s) against theta0 (deg) per family: :func:`vs_theta0`
    with ``y="vinf_f_kms"``; takes the same keyword arguments and returns the Axes."""
    return vs_theta0(transfers, y="vinf_f_kms", **kwargs)


# --------------------------------------------------------------------------------------------
# trajectories


def trajectory(
    transfer: Any,
    frame: str = "eci",
    n_points: int = 3000,
    rotate_departure: bool = True,
    km_per_unit: float = 1e6,
    show_moon_orbit: bool = True,
    show_earth: bool = True,
    show_sun: bool = True,
    label: Optional[str] = None,
    legend: bool = True,
    ax: Optional["Axes"] = None,
    **line_kw: Any,
) -> "Axes":
    """Propagate one transfer and draw its path, Earth-centred.

    Call it several times on one Axes to overlay transfers (the lunar orbit, the Earth and the
    Sun arrow are drawn once).

    Args:
        transfer: a mapping (a database row, ``df.row(i, named=True)``), a one-row DataFrame or
            an object with the fields ``vinf_kms`` (km/s), ``theta0_deg`` (deg), ``departure``
            (``"i"``/``"o"``), ``lat0_deg`` (deg; ``lat_deg`` also accepted), ``tof_days``
            (days) and optionally ``name``.
        frame: ``"eci"`` (inertial, Sun on -x at departure), ``"se-rot"`` (rotating with the
            Sun direction, Sun on -x) or ``"moon-rot"`` (rotating with the Moon, on +x).
        n_points: samples from departure to arrival inclusive (>= 2).
        rotate_departure: in ``eci``, rotate the plot by -theta0 so that the departure point
            (the Moon at t = 0) lies on +x, as in the paper's figures; the Sun arrow then points
            to the Sun's direction at departure, at 180 deg - theta0.
        km_per_unit: km per axis unit (default 10^6 km; 1.0 for km); named in the axis labels.
        show_moon_orbit, show_earth: draw the lunar orbit (radius ``a_moon_km``) and the Earth.
        show_sun: draw an arrow towards the Sun: in ``se-rot`` (orange), in ``eci`` its direction
            at departure, in the path's colour.
        label: legend text (default: name, v-infinity and theta0).
        legend: draw a legend.
        ax: Axes to draw into; a new figure when None.
        **line_kw: passed to :meth:`matplotlib.axes.Axes.plot` for the path.

    Returns:
        The Axes. The path is the line with gid ``"moonhop-trajectory"``, in units of
        ``km_per_unit``; departure and arrival markers have gids ``"moonhop-departure"`` and
        ``"moonhop-arrival"``.

    Raises:
        InvalidInputError (a ValueError): unknown frame, a field missing, bad values.
        IntegrationError: the integrator gave up.
    """
    _check_frame(frame)
    km_per_unit = _positive("km_per_unit", km_per_unit)
    t = _as_transfer(transfer)
    x, y = _path(t, frame, n_points)
    th0 = math.radians(t["theta0_deg"])
    sun_angle = math.pi
    if frame == "eci" and rotate_departure:
        x, y = _rot(x, y, -th0)
        sun_angle = math.pi - th0
    x, y = x / km_per_unit, y / km_per_unit

    ax = _axes(ax, (7.0, 7.0))
    _scene(ax, km_per_unit, show_moon_orbit, show_earth)
    if label is None:
        label = f"{t['name']} " if t["name"] else ""
        label += f"v∞ {t['vinf_kms']:g} km/s, θ0 {t['theta0_deg']:.1f}°, {t['tof_days']:.1f} d"
    kw: Dict[str, Any] = {"lw": 1.2}
    kw.update(line_kw)
    (line,) = ax.plot(x, y, label=label, gid="moonhop-trajectory", zorder=3, **kw)
    c = line.get_color()
    ax.plot(x[:1], y[:1], marker="o", ms=7, mfc="white", mec=c, mew=1.8, ls="none",
            gid="moonhop-departure", label="_nolegend_", zorder=5)
    ax.plot(x[-1:], y[-1:], marker="s", ms=6, color=c, ls="none",
            gid="moonhop-arrival", label="_nolegend_", zorder=5)
    if show_sun and frame in ("eci", "se-rot"):
        reach = _reach(x, y, sun_angle, km_per_unit)
        if frame == "se-rot":
            _sun_arrow(ax, sun_angle, reach, "Sun")
        else:
            _sun_arrow(ax, sun_angle, reach, "Sun at departure", colour=c)
    ax.set_title(f"{frame}" + (", departure on +x" if frame == "eci" and rotate_departure else "")
                 + "  (○ departure, ■ arrival)", fontsize="medium")
    if legend:
        ax.legend(fontsize="small", loc="best")
    return ax


def chain(
    legs: pl.DataFrame,
    frame: str = "se-rot",
    n_points: int = 2000,
    rotate_departure: bool = True,
    km_per_unit: float = 1e6,
    show_moon_orbit: bool = True,
    show_earth: bool = True,
    show_sun: bool = True,
    legend: bool = True,
    ax: Optional["Axes"] = None,
    **line_kw: Any,
) -> "Axes":
    """Propagate every leg of a flyby chain and draw them in one frame, one colour per leg.

    Leg k is propagated on its own, in its own ``eci`` frame (Sun on -x at ITS departure,
    ``epoch_days`` after the chain's first departure). ``se-rot`` and ``moon-rot`` are the same
    for every leg, so legs are drawn as they come; in ``eci``, leg k is rotated into the first
    leg's inertial frame by the Sun's motion over its epoch, ``+wS * epoch_days`` (the Sun's
    angle is ``pi + wS t`` in the first leg's frame, SPEC §1). For a real chain the legs then
    join at the flybys (starred and labelled F1, F2, ...).

    Args:
        legs: one row per leg, columns ``leg`` (0, 1, ...), ``name``, ``vinf_kms`` (km/s),
            ``theta0_deg`` (deg), ``departure``, ``lat0_deg`` (deg), ``tof_days`` (days),
            ``epoch_days`` (departure epoch from the chain's first departure, days).
        frame: ``"se-rot"`` (default), ``"eci"`` or ``"moon-rot"``.
        n_points: samples per leg (>= 2).
        rotate_departure: in ``eci``, rotate by the first leg's -theta0 so that the chain's first
            departure lies on +x.
        km_per_unit: km per axis unit (default 10^6 km; 1.0 for km).
        show_moon_orbit, show_earth: draw the lunar orbit and the Earth.
        show_sun: draw an arrow towards the Sun (``se-rot``; ``eci`` at the first departure).
        legend: draw a legend, one entry per leg.
        ax: Axes to draw into; a new figure when None.
        **line_kw: passed to :meth:`matplotlib.axes.Axes.plot` for every leg.

    Returns:
        The Axes; the legs are the lines with gid ``"moonhop-trajectory"``, in leg order, in
        units of ``km_per_unit``.

    Raises:
        InvalidInputError (a ValueError): unknown frame, not a DataFrame, a column missing,
            no legs, bad values.
        IntegrationError: the integrator gave up on a leg.
    """
    _check_frame(frame)
    df = _check_table(legs, _LEG_COLUMNS, "legs").sort("leg")
    km_per_unit = _positive("km_per_unit", km_per_unit)
    rows = df.to_dicts()
    th00 = math.radians(float(rows[0]["theta0_deg"]))
    base = -th00 if frame == "eci" and rotate_departure else 0.0

    ax = _axes(ax, (7.5, 7.5))
    _scene(ax, km_per_unit, show_moon_orbit, show_earth)
    colours = _styles(len(rows))
    ends: List[Tuple[float, float]] = []
    paths: List[Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]] = []
    for row, (colour, _) in zip(rows, colours):
        t = _as_transfer(row)
        x, y = _path(t, frame, n_points)
        if frame == "eci":
            x, y = _rot(x, y, W_SUN_RAD_S * float(row["epoch_days"]) * SECONDS_PER_DAY + base)
        x, y = x / km_per_unit, y / km_per_unit
        paths.append((x, y))
        kw: Dict[str, Any] = {"lw": 1.2, "color": colour}
        kw.update(line_kw)
        label = (f"leg {row['leg']}: {row['name']}, v∞ {t['vinf_kms']:.3g} km/s, "
                 f"{t['tof_days']:.1f} d")
        ax.plot(x, y, label=label, gid="moonhop-trajectory", zorder=3, **kw)
        if not ends:
            ax.plot(x[:1], y[:1], marker="o", ms=7, mfc="white", mec=colour, mew=1.8, ls="none",
                    gid="moonhop-departure", label="_nolegend_", zorder=5)
        ends.append((float(x[-1]), float(y[-1])))
    for k, (ex, ey) in enumerate(ends[:-1]):
        ax.plot([ex], [ey], marker="*", ms=12, color="black", ls="none",
                gid="moonhop-flyby", label="_nolegend_", zorder=6)
        ax.annotate(f"F{k + 1}", (ex, ey), xytext=(6, 6), textcoords="offset points",
                    fontsize="small", fontweight="bold")
    ax.plot([ends[-1][0]], [ends[-1][1]], marker="s", ms=6, color=colours[-1][0], ls="none",
            gid="moonhop-arrival", label="_nolegend_", zorder=5)
    if show_sun and frame in ("eci", "se-rot"):
        reach = max(_reach(px, py, math.pi + base, km_per_unit) for px, py in paths)
        _sun_arrow(ax, math.pi + base, reach, "Sun" if frame == "se-rot" else "Sun at first departure")
    ax.set_title(f"Chain of {len(rows)} legs, {frame}"
                 + (", first departure on +x" if frame == "eci" and rotate_departure else "")
                 + "  (○ departure, ★ flyby, ■ arrival)", fontsize="medium")
    if legend:
        ax.legend(fontsize="small", loc="best")
    return ax


def ephemeris_chain(
    e: Any,
    n_points: int = 1000,
    km_per_unit: float = 1e6,
    show_model: bool = True,
    legend: bool = True,
    ax: Optional["Axes"] = None,
    **line_kw: Any,
) -> "Axes":
    """A chain flown in DE421 (:class:`moonhop.ephemeris.EphemerisChain`) in the real ``se-rot``
    frame (Earth at the origin, the Sun on -x, the plane of the Earth-Sun orbit; projected on
    it), over the model chain it came from in the model's ``se-rot`` (grey, dashed), and, when
    it was flown with the Moon's gravity, that trajectory (black, thin).

    Args:
        e: the EphemerisChain (``Chain.to_ephemeris``).
        n_points: samples per leg (>= 2).
        km_per_unit: km per axis unit (default 10^6 km).
        show_model: draw the model chain (:func:`chain`) underneath.
        legend: draw a legend.
        ax: Axes to draw into; a new figure when None.
        **line_kw: passed to :meth:`matplotlib.axes.Axes.plot` for every DE421 leg.

    Returns:
        The Axes; the DE421 legs are the lines with gid ``"moonhop-ephemeris"``, in leg order,
        and the chain flown with the Moon's gravity (``to_ephemeris(..., gravity=True)``), when
        it flies, the line with gid ``"moonhop-gravity"``.
    """
    n = int(_positive("n_points", n_points))
    if n < 2:
        raise InvalidInputError(f"invalid n_points = {n_points}: must be >= 2")
    km_per_unit = _positive("km_per_unit", km_per_unit)
    ax = _axes(ax, (7.5, 7.5))
    model = getattr(e, "model", None)
    if show_model and model is not None:
        chain(model.legs, frame="se-rot", n_points=n, km_per_unit=km_per_unit, legend=False, ax=ax,
              color="0.6", ls="--", lw=0.9)
    else:
        _scene(ax, km_per_unit, True, True)
    p = e.se_rot(n)
    colours = _styles(max(int(p["leg"].max()) + 1, 1)) if p.height else []
    for k, rows in p.group_by("leg", maintain_order=True):
        leg = int(k[0])
        kw: Dict[str, Any] = {"lw": 1.4, "color": colours[leg][0]}
        kw.update(line_kw)
        r = e.legs.filter(pl.col("leg") == leg).row(0, named=True)
        ax.plot(rows["x_km"].to_numpy() / km_per_unit, rows["y_km"].to_numpy() / km_per_unit, gid="moonhop-ephemeris",
                label=f"leg {leg}: {r['name']} in DE421 ({r['status']}), {r['tof_days']:.1f} d", zorder=4, **kw)
    g = getattr(e, "gravity", None)
    if g is not None and g.ok:
        q = g.se_rot()
        ax.plot(q["x_km"].to_numpy() / km_per_unit, q["y_km"].to_numpy() / km_per_unit, gid="moonhop-gravity", color="k",
                lw=0.7, zorder=5, label=f"with the Moon's gravity ({g.status}), impulses {g.total_dv_kms * 1e3:.1f} m/s")
    ax.set_title(f"{' > '.join(e.legs['name'].to_list())} from {e.date[:10]} in DE421, se-rot"
                 + (" (model dashed)" if show_model and model is not None else ""), fontsize="medium")
    if legend:
        ax.legend(fontsize="small", loc="best")
    return ax


# --------------------------------------------------------------------------------------------
# v-infinity globe


def flyby_dv(chain: Any, ax: Optional["Axes"] = None, **bar_kw: Any) -> "Axes":
    """Bars of a chain's periapsis impulse per flyby (m/s), labelled with the flyby's leg and
    periapsis altitude, with the capture burn of an optimised chain (``Chain.optimize``) as a
    last bar and the total in the title.

    Args:
        chain: a :class:`moonhop.chains.Chain` (its ``flybys`` table: ``leg``,
            ``powered_dv_kms``, ``alt_km``; ``optimization`` when optimised).
        ax: Axes to draw into (a new figure when None).
        **bar_kw: passed to ``Axes.bar``.
    """
    fb = _check_table(getattr(chain, "flybys", None), ["leg", "powered_dv_kms", "alt_km"], "chain.flybys")
    ax = _axes(ax, (7.0, 4.0))
    labels = [f"F{int(k)} ({a:,.0f} km)" if np.isfinite(a) else f"F{int(k)}" for k, a in
              zip(fb["leg"].to_list(), fb["alt_km"].to_list())]
    dv = [1000.0 * float(x) for x in fb["powered_dv_kms"].to_list()]
    opt = getattr(chain, "optimization", None) or {}
    cap = float(opt.get("capture_dv_kms", float("nan")))
    if math.isfinite(cap):
        labels.append("capture")
        dv.append(1000.0 * cap)
    ax.bar(range(len(dv)), dv, **bar_kw)
    ax.set_xticks(range(len(dv)), labels, rotation=20)
    ax.set_ylabel("impulse (m/s)")
    total = float(np.nansum(dv))
    status = f", {opt['status']}" if "status" in opt else ""
    ax.set_title(f"Delta-v per flyby: total {total:.1f} m/s{status}")
    ax.grid(alpha=0.3, axis="y")
    return ax


def launch_window(window: pl.DataFrame, ax: Optional["Axes"] = None, **plot_kw: Any) -> "Axes":
    """The cost of the best chain that flies against the launch date (the porkchop of a launch
    slip), one line per objective: the real final v-infinity (km/s) of the best escape
    (``max_vinf``), the impulses plus capture burn (m/s) of the best capture (``min_vinf``) on a
    second axis, the impulses (m/s) for ``min_dv``, the time (days) for ``min_tof``; dates where
    none flies are left out (a gap in the line, marked by an ``x`` on the date axis).

    Args:
        window: the table of :func:`moonhop.chains.launch_window` (``tdb_s``, ``date``,
            ``objective``, ``real_cost``, ``final_vinf_kms``, ``dv_kms``, ``tof_days``).
        ax: Axes to draw into (a new figure when None).
        **plot_kw: passed to ``Axes.plot``.
    """
    df = _check_table(window, ["tdb_s", "date", "objective", "real_cost", "final_vinf_kms", "dv_kms", "tof_days"], "window")
    ax = _axes(ax, (8.0, 4.5))
    t0 = float(df["tdb_s"].to_numpy().min()) if df.height else 0.0
    what = {"max_vinf": ("final_vinf_kms", 1.0, "best escape: real final v-infinity (km/s)"),
            "min_vinf": ("real_cost", 1000.0, "best capture: impulses + capture burn (m/s)"),
            "min_dv": ("dv_kms", 1000.0, "least impulses (m/s)"),
            "min_tof": ("tof_days", 1.0, "shortest time (days)")}
    axes = [ax]
    styles = _styles(len(what))
    for k, (obj, (col, scale, label)) in enumerate(what.items()):
        rows = df.filter(pl.col("objective") == obj).sort("tdb_s")
        if not rows.height:
            continue
        target = ax if len(axes) == 1 and not ax.get_lines() else ax.twinx()
        if target is not ax:
            axes.append(target)
        days = (rows["tdb_s"].to_numpy() - t0) / 86400.0
        y = rows[col].cast(pl.Float64).fill_null(float("nan")).to_numpy() * scale
        colour, _ = styles[k]
        target.plot(days, y, marker="o", color=colour, label=label, gid="moonhop-window", **plot_kw)
        miss = ~np.isfinite(y)
        if miss.any():
            floor = float(np.nanmin(y)) if np.isfinite(y).any() else 0.0
            target.plot(days[miss], np.full(int(miss.sum()), floor), "x", color=colour, gid="moonhop-window-none")
        target.set_ylabel(label, color=colour)
    first = df["date"][0] if df.height else ""
    ax.set_xlabel(f"days after {first}")
    ax.set_title("Launch window: the best chain that flies from each date")
    ax.grid(alpha=0.3)
    return ax


def globe(
    transfers: pl.DataFrame,
    arrows: Optional[bool] = None,
    ax: Optional["Axes"] = None,
    **kw: Any,
) -> "Axes":
    """Draw departure and arrival v-infinity vectors in the Moon's (Rhat, Vhat) plane, km/s.

    A vector of magnitude v at latitude lat and longitude lon (+90 deg outward, -90 deg inward)
    is ``v (cos(lat) sin(lon), sin(lat))`` (SPEC §2): Rhat, radial from the Earth, on the
    horizontal axis; Vhat, along the Moon's velocity, vertical. A ballistic flyby can turn an
    arrival vector into a departure vector of the same length, within its maximum bend.

    Args:
        transfers: rows with ``vinf_kms`` (km/s), ``lat0_deg`` (deg), ``departure``,
            ``vinf_f_kms`` (km/s), ``lat_f_deg`` (deg), ``arrival``.
        arrows: draw arrows from the Moon (origin) to the departure vectors' tips; otherwise
            markers only (default: arrows for at most 30 rows).
        ax: Axes to draw into; a new figure when None.
        **kw: passed to :meth:`matplotlib.axes.Axes.plot` for both marker sets.

    Returns:
        The Axes; ``ax.lines[0]`` holds the departure tips, ``ax.lines[1]`` the arrival tips
        (km/s), then circles of the departure speeds.

    Raises:
        InvalidInputError (a ValueError): not a DataFrame, a column missing, empty.
    """
    cols = ["vinf_kms", "lat0_deg", "departure", "vinf_f_kms", "lat_f_deg", "arrival"]
    df = _check_table(transfers, cols, "transfers")

    def comps(v: str, lat: str, sub: str) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        vv = df[v].to_numpy().astype(np.float64)
        la = np.radians(df[lat].to_numpy().astype(np.float64))
        sl = np.where(df[sub].to_numpy() == "o", 1.0, -1.0)
        return vv * np.cos(la) * sl, vv * np.sin(la)

    dr, dv = comps("vinf_kms", "lat0_deg", "departure")
    ar, av = comps("vinf_f_kms", "lat_f_deg", "arrival")
    ax = _axes(ax, (6.5, 6.5))
    base: Dict[str, Any] = {"ls": "none", "ms": 4}
    base.update(kw)
    ax.plot(dr, dv, marker="o", color="tab:blue", label="departure", **base)
    ax.plot(ar, av, marker="s", color="tab:red", label="arrival", **base)
    if arrows is None:
        arrows = df.height <= 30
    if arrows:
        for x, y in zip(dr, dv):
            ax.annotate("", xy=(x, y), xytext=(0.0, 0.0),
                        arrowprops={"arrowstyle": "->", "color": "tab:blue", "lw": 0.6, "alpha": 0.6})
    a = np.linspace(0.0, 2.0 * math.pi, 361)
    for v in np.unique(df["vinf_kms"].to_numpy()):
        ax.plot(v * np.cos(a), v * np.sin(a), color="0.7", lw=0.6, ls=":", label="_nolegend_")
    ax.axhline(0.0, color="0.5", lw=0.5)
    ax.axvline(0.0, color="0.5", lw=0.5)
    ax.set_xlabel("v∞ · Rhat (km/s), outward >0")
    ax.set_ylabel("v∞ · Vhat (km/s), along the Moon's motion >0")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.legend(fontsize="small", loc="best")
    return ax


# --------------------------------------------------------------------------------------------
# Low thrust


def _days(flight: Any) -> npt.NDArray[np.float64]:
    """Days since the release of each sample of a :class:`moonhop.lowthrust.LowThrustFlight`."""
    t: npt.NDArray[np.float64] = (flight.trajectory["tdb_s"].to_numpy() - flight.release.tdb_s) / SECONDS_PER_DAY
    return t


def lowthrust_trajectory(flight: Any, frame: str = "icrf", km_per_unit: float = 1e6, legend: bool = True,
                         ax: Optional["Axes"] = None) -> "Axes":
    """A low-thrust flight's path projected on the x-y plane of ``frame``: ``"icrf"``
    (geocentric ICRF, its equator) or ``"se-rot"`` (the Sun–Earth rotating frame of the flight's
    Sun: x away from the Sun, the plane of the Sun's apparent orbit; the trajectory's
    ``x_se_km``, ``y_se_km``). Coasts and shadows thin and grey, thrust arcs thick and
    coloured (gid ``"moonhop-thrust"``), the whole path gid ``"moonhop-trajectory"``, the close
    approaches to the Moon dots (gid ``"moonhop-approach"``), the Earth gid ``"moonhop-earth"``.
    Returns the Axes."""
    frame = text("frame", frame)
    if frame not in ("icrf", "se-rot"):
        raise InvalidInputError(f"invalid frame = {frame!r}: expected 'icrf' or 'se-rot'")
    km_per_unit = _positive("km_per_unit", km_per_unit)
    ax = _axes(ax, (7.0, 7.0))
    tr = flight.trajectory
    xc, yc = ("x_km", "y_km") if frame == "icrf" else ("x_se_km", "y_se_km")
    x, y = tr[xc].to_numpy() / km_per_unit, tr[yc].to_numpy() / km_per_unit
    on = tr["thrusting"].to_numpy()
    ax.plot(x, y, color="0.55", lw=0.8, gid="moonhop-trajectory", label="coast or shadow", zorder=3)
    # The thrust arcs: each run of thrusting samples, joined to the sample that ends it.
    edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(np.int8), [0]])))
    for k, (a, b) in enumerate(zip(edges[::2], edges[1::2])):
        stop = min(b + 1, len(x))
        ax.plot(x[a:stop], y[a:stop], color="tab:blue", lw=2.2, gid="moonhop-thrust", zorder=4,
                label="thrust" if k == 0 else None)
    ax.plot([0.0], [0.0], "o", color="tab:green", ms=6, gid="moonhop-earth", label="Earth", zorder=5)
    ap = flight.approaches
    if ap.height:
        idx = np.searchsorted(tr["tdb_s"].to_numpy(), ap["tdb_s"].to_numpy()).clip(0, len(x) - 1)
        ax.plot(x[idx], y[idx], "o", color="0.2", ms=4, gid="moonhop-approach", label="closest to the Moon", zorder=6)
    ax.set_aspect("equal", adjustable="datalim")
    u = _unit_label(km_per_unit)
    names = ("x ICRF", "y ICRF") if frame == "icrf" else ("x se-rot (anti-Sun)", "y se-rot")
    ax.set_xlabel(f"{names[0]} ({u})")
    ax.set_ylabel(f"{names[1]} ({u})")
    ax.set_title(f"low thrust from {flight.release.date[:10]}, Sun moved {flight.sun_shift_deg:g} deg, {frame}", fontsize="medium")
    if legend:
        ax.legend(fontsize="small", loc="best")
    return ax


def lowthrust_accelerations(flight: Any, ax: Optional["Axes"] = None) -> "Axes":
    """The norms of the thrust acceleration (gid ``"moonhop-thrust-acceleration"``) and of the
    Sun's gradient acceleration (gid ``"moonhop-sun-gradient"``) of a low-thrust flight against
    the days since the release, log scale, km/s^2 (Horyu-VI's trajectory paper, Fig. 5).
    Returns the Axes."""
    ax = _axes(ax, (7.5, 4.0))
    t = _days(flight)
    tr = flight.trajectory
    thrust = tr["thrust_kms2"].to_numpy().copy()
    thrust[thrust <= 0.0] = np.nan
    ax.semilogy(t, tr["sun_gradient_kms2"].to_numpy(), color="tab:red", gid="moonhop-sun-gradient", label="solar gradient")
    ax.semilogy(t, thrust, color="tab:blue", gid="moonhop-thrust-acceleration", label="thrust")
    ax.set_xlabel("days since release")
    ax.set_ylabel("acceleration (km/s²)")
    ax.legend(fontsize="small", loc="best")
    return ax


def lowthrust_mass(flight: Any, ax: Optional["Axes"] = None) -> "Axes":
    """The mass of a low-thrust flight against the days since the release (gid
    ``"moonhop-mass"``), the dry mass dashed. Returns the Axes."""
    ax = _axes(ax, (7.5, 4.0))
    ax.plot(_days(flight), flight.trajectory["mass_kg"].to_numpy(), color="tab:purple", gid="moonhop-mass", label="mass")
    ax.axhline(flight.spacecraft.dry_mass_kg, color="0.5", ls="--", lw=0.8, label="dry mass")
    ax.set_xlabel("days since release")
    ax.set_ylabel("mass (kg)")
    ax.legend(fontsize="small", loc="best")
    return ax


def lowthrust_figures(flight: Any, out_dir: str, prefix: str, title: Optional[str] = None) -> List[str]:
    """Saves the three figures of a low-thrust flight in ``out_dir``: ``PREFIX_trajectory.png``
    (ICRF and the Sun–Earth rotating frame side by side, :func:`lowthrust_trajectory`),
    ``PREFIX_accelerations.png`` (:func:`lowthrust_accelerations`, titled ``title`` when
    given) and ``PREFIX_mass.png`` (:func:`lowthrust_mass`); closes them and returns the paths."""
    import os

    plt = _pyplot()
    paths = [os.path.join(out_dir, f"{prefix}_{k}.png") for k in ("trajectory", "accelerations", "mass")]
    fig, (a, b) = plt.subplots(1, 2, figsize=(13, 6.5), layout="constrained")
    lowthrust_trajectory(flight, "icrf", ax=a)
    lowthrust_trajectory(flight, "se-rot", ax=b)
    fig.savefig(paths[0], dpi=110)
    for path, draw in ((paths[1], lowthrust_accelerations), (paths[2], lowthrust_mass)):
        one = plt.figure(figsize=(7.5, 4.0), layout="constrained")
        ax = draw(flight, ax=one.add_subplot())
        if title is not None and draw is lowthrust_accelerations:
            ax.set_title(title, fontsize="medium")
        one.savefig(path, dpi=110)
    plt.close("all")
    return paths
