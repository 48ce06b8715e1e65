"""Branch segments of a database: linear interpolation along continuation branches.

A branch is stored as rows with the same ``branch_id`` numbered by ``branch_seq`` along the
continuation curve (SCHEMA.md). Two consecutive members (seq k and k + 1, both converged, same
family name and arrival subscript) bound a *segment*. At a solar phase ``theta0`` every segment
whose theta0 interval contains it gives one solution, interpolated linearly in the segment's
parameter ``u``; this follows the family through folds in theta0 (two segments of one branch
then contain the same theta0) and across 360 deg. Continuation steps are <= ~1 deg of theta0,
so the interpolated latitude and TOF are good guesses for the corrector, not solutions.

Segments are kept sorted by their start angle so that a query only looks at the few whose start
lies within the widest segment of the angle (``searchsorted``), not at every row.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Dict, Optional

import numpy as np
import numpy.typing as npt
import polars as pl

F = npt.NDArray[np.float64]

#: Segments wider than this in theta0 (deg) are not interpolated (a branch that jumped).
MAX_SEGMENT_DEG = 5.0
#: ... nor those whose TOF jumps by more than this (days).
MAX_SEGMENT_TOF_DAYS = 5.0


def wrap180(x: F) -> F:
    """Angles (deg) to [-180, 180)."""
    out: F = (np.asarray(x) + 180.0) % 360.0 - 180.0
    return out


@dataclass
class Hits:
    """Interpolated solutions at one theta0: one entry per segment hit (arrays)."""

    seg: npt.NDArray[np.int64]
    u: F
    lat0_deg: F
    tof_days: F
    vinf_f_kms: F
    lat_f_deg: F


class Segments:
    """The segments of one set of rows (typically one v-infinity level and departure)."""

    def __init__(self, rows: pl.DataFrame) -> None:
        rows = rows.filter(pl.col("status") == "converged").sort(["branch_id", "branch_seq"])
        n = rows.height
        bid = rows["branch_id"].to_numpy()
        seq = rows["branch_seq"].to_numpy().astype(np.int64)
        name = rows["name"].to_numpy()
        arr = rows["arrival"].to_numpy()
        th = rows["theta0_deg"].to_numpy()
        lat = rows["lat0_deg"].to_numpy()
        tof = rows["tof_days"].to_numpy()
        vf = rows["vinf_f_kms"].to_numpy()
        latf = rows["lat_f_deg"].to_numpy()
        if n >= 2:
            a = np.arange(n - 1)
            b = a + 1
            dth = wrap180(th[b] - th[a])
            ok = (
                (bid[a] == bid[b])
                & (seq[b] == seq[a] + 1)
                & (name[a] == name[b])
                & (arr[a] == arr[b])
                & (np.abs(dth) <= MAX_SEGMENT_DEG)
                & (np.abs(tof[b] - tof[a]) <= MAX_SEGMENT_TOF_DAYS)
            )
            a, b, dth = a[ok], b[ok], dth[ok]
        else:
            a = b = np.zeros(0, dtype=np.int64)
            dth = np.zeros(0)
        # A segment is the last of its run when no segment starts at its end row; there an
        # exact hit on the end node (u = 1) counts, elsewhere it belongs to the next segment.
        starts = np.zeros(max(n, 1), dtype=bool)
        starts[a] = True
        last = ~starts[b] if len(b) else np.zeros(0, dtype=bool)
        th_a = th[a] % 360.0
        order = np.argsort(th_a, kind="stable")
        self.row_a = a[order]
        self.row_b = b[order]
        self.th_a: F = th_a[order]
        self.dth: F = dth[order]
        self.last = last[order]
        self.width = float(np.max(np.abs(self.dth))) if len(self.dth) else 0.0
        self.rows = rows
        self._cols: Dict[str, F] = {"lat0_deg": lat, "tof_days": tof, "vinf_f_kms": vf, "lat_f_deg": latf}
        self.name = name
        self.arrival = arr
        self.branch_id = bid

    def name_mask(self, rx: "re.Pattern[str]") -> npt.NDArray[np.bool_]:
        """Rows (``self.rows`` order) whose family name matches ``rx`` in full, for :meth:`at`."""
        unique, inverse = np.unique(self.name.astype(str), return_inverse=True)
        hit = np.array([rx.fullmatch(n) is not None for n in unique], dtype=bool)
        out: npt.NDArray[np.bool_] = hit[inverse] if len(unique) else np.zeros(len(self.name), dtype=bool)
        return out

    def __len__(self) -> int:
        return len(self.th_a)

    def _window(self, theta: float) -> npt.NDArray[np.int64]:
        """Indices of the segments whose start lies within `width` of `theta` (deg)."""
        w = self.width + 1e-9
        lo, hi = (theta - w) % 360.0, (theta + w) % 360.0
        i0 = int(np.searchsorted(self.th_a, lo, side="left"))
        i1 = int(np.searchsorted(self.th_a, hi, side="right"))
        if lo <= hi:
            return np.arange(i0, i1)
        return np.concatenate([np.arange(i0, len(self.th_a)), np.arange(0, i1)])

    def at(self, theta0_deg: float, names: Optional[npt.NDArray[np.bool_]] = None) -> Hits:
        """Every segment containing `theta0_deg` (deg), interpolated there.

        `names`, when given, is a boolean mask over rows (``self.rows`` order) of the family
        names allowed; a segment is kept when its start row is allowed.
        """
        idx = self._window(float(theta0_deg) % 360.0)
        if names is not None and len(idx):
            idx = idx[names[self.row_a[idx]]]
        rel = wrap180(theta0_deg - self.th_a[idx])
        d = self.dth[idx]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(d != 0.0, rel / d, np.where(rel == 0.0, 0.0, np.nan))
        keep = (u >= 0.0) & ((u < 1.0) | ((u <= 1.0) & self.last[idx]))
        idx, u = idx[keep], u[keep]
        a, b = self.row_a[idx], self.row_b[idx]

        def lerp(col: str) -> F:
            v = self._cols[col]
            out: F = v[a] + u * (v[b] - v[a])
            return out

        return Hits(idx.astype(np.int64), u, lerp("lat0_deg"), lerp("tof_days"), lerp("vinf_f_kms"), lerp("lat_f_deg"))
