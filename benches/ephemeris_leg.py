"""Time to re-converge one table leg in DE421 (massless Moon; target: <= 20 ms median), with
one scipy DOP853 flight of the same leg over jplephem bodies (the tests' reference) as the peer
measured in the same run.

Run from the repository root (the kernel from skyfield-data, or ``MOONHOP_EPHEMERIS``), on one
core for a per-leg time:

    taskset -c 0 .venv/bin/python benches/ephemeris_leg.py [--n 40] [--repeats 3] [--seed 5]

Legs: ``n`` random converged rows of the shipped database, each at the first date on or after
a random day of 2025-2035 whose solar phase is the row's theta0. For each leg the median of
``repeats`` re-convergences (``moonhop.ephemeris.reconverge``: direct Newton, homotopy where
needed); then the median over legs, the q90, and by method. The peer flies the re-converged
departure state once, plainly, for the leg's TOF in scipy (rtol 1e-12), for the first
``--peer`` re-converged legs; the ratio is of medians over those same legs. Every leg's status
is printed; the timing target counts only the legs that re-converged and is met only when all
did (benches/README.md).

Then a 3-leg chain from the Artemis I launch day (the first escape of examples/artemis_i.py's
search whose legs all re-converge) flown in DE421 with ``Chain.to_ephemeris`` (patched conics),
median of ``repeats``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np
import polars as pl

import moonhop
from moonhop import ephemeris as me

_REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(_REPO, "tests", "python"))
sys.path.insert(0, os.path.join(_REPO, "benches"))
from chain_optimize import median_time, verdict  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--peer", type=int, default=8)
    a = ap.parse_args()
    db = moonhop.Database.default()
    chain_time(db, max(a.repeats, 3))
    from test_ephem_legs import sample_legs  # the tests' sample: random legs at dates of their phase

    rows, dates = sample_legs(db, a.n, a.seed, max_tof_days=float("inf"))
    moonhop.dates.ephemeris()
    times, legs = [], []
    for r, d in zip(rows.iter_rows(named=True), dates):
        legs.append(me.reconverge(r, d))
        times.append(median_time(lambda: me.reconverge(r, d), a.repeats))
    for l, tm in zip(legs, times):
        print(f"  {l.name:14s} {l.status:16s} {l.method:9s} {tm * 1e3:7.1f} ms")
    ok = [i for i, l in enumerate(legs) if l.status == "converged"]
    t = np.array([times[i] for i in ok]) if ok else np.array([float("nan")])
    print(f"{len(ok)} of {a.n} legs re-converged; of those, median of {a.repeats} each: median {np.median(t) * 1e3:.1f} ms, q90 {np.quantile(t, 0.9) * 1e3:.1f} ms, "
          f"max {t.max() * 1e3:.1f} ms")
    print(verdict("median leg re-convergence", [times[i] for i in ok], a.n - len(ok), 0.020, statistics.median))
    print(f"{a.n} legs (every status), median of {a.repeats} each: median {np.median(t) * 1e3:.1f} ms, q90 {np.quantile(t, 0.9) * 1e3:.1f} ms, "
          f"max {t.max() * 1e3:.1f} ms")
    for m in ("direct", "homotopy"):
        k = [i for i, l in enumerate(legs) if l.method == m and l.status == "converged"]
        if k:
            print(f"  {m:9s} {len(k):3d} converged legs: median {np.median([times[i] for i in k]) * 1e3:.1f} ms")
    print("  status:", dict(pl.Series([l.status for l in legs]).value_counts().iter_rows()))
    from test_ephem_legs import fly_scipy  # the tests' independent reference flight

    peer, ours = [], []
    for l, tm in [(legs[i], times[i]) for i in ok][: a.peer]:
        y0 = np.concatenate([l.r0_km, l.v0_kms])
        t0 = time.perf_counter()
        fly_scipy(l.date, y0, l.tof_days * 86_400.0, False)
        peer.append(time.perf_counter() - t0)
        ours.append(tm)
    print(f"peer (one scipy + jplephem flight of the same {len(peer)} legs): median {statistics.median(peer) * 1e3:.0f} ms; "
          f"moonhop's whole re-convergence / one peer flight = {statistics.median(ours) / statistics.median(peer):.4f}")


def chain_time(db: moonhop.Database, repeats: int) -> None:
    from moonhop.chains import Encounter

    date = "2022-11-16T06:47:44Z"
    found = db.chains(Encounter.at_date(date, vinf_kms=0.6), fly=False, max_legs=3, min_legs=3, objective="max_vinf",
                      monotone=True, top=400, min_alt_km=100.0, max_leg_tof_days=120.0)
    for c in found.refine(only_ok=True):
        if c.to_ephemeris(date).lost_leg is None:
            t = median_time(lambda: c.to_ephemeris(date), repeats)
            print(f"3-leg chain {' > '.join(c.names)} from {date} in DE421: median {t * 1e3:.0f} ms")
            print(verdict("3-leg patched chain in DE421", [t], 0, 2.0))
            return
    print("no 3-leg chain from the Artemis I date survives DE421: nothing measured: NOT met")


if __name__ == "__main__":
    main()
