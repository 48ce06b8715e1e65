"""Time to fly a 3-leg chain with the Moon's gravity in DE421 (target: <= 2 s), with one scipy
DOP853 flight of the same trajectory over jplephem bodies (the tests' reference) as the peer
measured in the same run.

Run from the repository root (the kernel from skyfield-data, or ``MOONHOP_EPHEMERIS``):

    .venv/bin/python benches/gravity_chain.py [--chains 4] [--repeats 3]

Chains: the 3-leg escapes at 0.6 km/s from the Artemis I launch day (2022-11-16T06:47:44Z) found
in the shipped database (legs of at most 120 d, refined), in the search's order, skipping those
whose massless chain loses a leg in DE421. For each, the median of ``repeats`` runs of
``Chain.to_ephemeris(date, gravity=True)`` (multiple shooting from a 100 km release: the
restoration, then the convex programs), its status and impulses; the peer flies the result's
nodes once, segment after segment, in scipy (rtol 1e-12) with the Moon's gravity. The ratio is
moonhop's whole solve over one peer flight; the summary gives the median over the chains that
fly, and over all chains tried; the target is timed over the chains that fly and met only
when every chain tried flies (benches/README.md).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

import moonhop
from moonhop.chains import Encounter

_REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(_REPO, "tests", "python"))
sys.path.insert(0, os.path.join(_REPO, "benches"))
from chain_optimize import median_time, verdict  # noqa: E402

DATE = "2022-11-16T06:47:44Z"


def peer_flight(g) -> float:  # type: ignore[no-untyped-def]
    """Seconds for one scipy + jplephem flight of every segment of the result."""
    from test_ephem_legs import fly_scipy  # the tests' independent reference flight

    nodes = list(g.nodes.iter_rows(named=True))
    t0 = time.perf_counter()
    for a, b in zip(nodes, nodes[1:]):
        fly_scipy(a["date"], np.array(a["y_out"]), b["tdb_s"] - a["tdb_s"], True)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chains", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    db = moonhop.Database.default()
    found = db.chains(Encounter.at_date(DATE, vinf_kms=0.6), fly=False, max_legs=3, min_legs=3, top=400, min_alt_km=100.0,
                      max_leg_tof_days=120.0)
    moonhop.dates.ephemeris()
    flying, every, ratios = [], [], []
    for c in found.refine(only_ok=True):
        if len(every) >= a.chains:
            break
        if c.to_ephemeris(DATE).lost_leg is not None:
            continue
        runs = []
        t = median_time(lambda: runs.append(c.to_ephemeris(DATE, gravity=True)), a.repeats)
        g = runs[-1].gravity
        every.append(t)
        line = (f"{' > '.join(c.names):24s} {g.status:15s} impulses {g.total_dv_kms * 1e3:6.1f} m/s  "
                f"median {t:5.2f} s  ({g.newton_steps} restoration steps, {g.scp_steps} convex programs)")
        if g.ok:
            flying.append(t)
            p = peer_flight(g)
            ratios.append(t / p)
            line += f"  peer flight {p:5.2f} s, ratio {t / p:5.2f}"
        print(line, flush=True)
    if flying:
        print(f"{len(flying)} of {len(every)} chains fly: median {statistics.median(flying):.2f} s "
              f"(max {max(flying):.2f} s); over all {len(every)}: median {statistics.median(every):.2f} s; "
              f"moonhop's whole solve / one scipy flight of its result: median {statistics.median(ratios):.2f}")
    print(verdict("median 3-leg gravity chain", flying, len(every) - len(flying), 2.0, statistics.median))


if __name__ == "__main__":
    main()
