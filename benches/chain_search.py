"""Time of a 4-leg chain search over the shipped database (target: <= 1 s).

Run from the repository root:

    .venv/bin/python benches/chain_search.py [--repeats 7]

For start encounters at several solar phases (v-infinity 0.9 km/s, free direction, and from a
database leg), it times ``Database.chains(max_legs=4)`` for each objective and prints the
median and the worst of the repeats, plus the time of ``refine()`` on the best chain. The
database is opened once (its branch index is built on first use and timed separately).
"""

from __future__ import annotations

import argparse
import statistics
import time

import moonhop
from moonhop.chains import Encounter


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    t0 = time.perf_counter()
    db = moonhop.Database.default()
    t_open = time.perf_counter() - t0
    t0 = time.perf_counter()
    for v in db.levels:
        for d in ("i", "o"):
            db.segments(v, d)
    t_index = time.perf_counter() - t0
    print(f"open {t_open * 1e3:.0f} ms, branch index {t_index * 1e3:.0f} ms "
          f"({sum(len(db.segments(v, d)) for v in db.levels for d in 'io')} segments)")
    starts = [("encounter 0.9 km/s theta0 %d" % th, Encounter(theta_deg=th, vinf_kms=0.9)) for th in (0, 90, 200, 300)]
    starts.append(("leg Bii 0.9 km/s", db.query(name="Bii", vinf_kms=0.9).row(0, named=True)))
    print(f"{'start':32} {'objective':9} {'median s':>9} {'max s':>7} {'chains':>6} {'refine s':>8}")
    worst = 0.0
    for label, start in starts:
        for obj in ("max_vinf", "min_vinf", "min_tof"):
            times = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                ch = db.chains(start, max_legs=4, objective=obj, top=10)
                times.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            if len(ch):
                ch[0].refine()
            t_ref = time.perf_counter() - t0
            med = statistics.median(times)
            worst = max(worst, med)
            print(f"{label:32} {obj:9} {med:9.3f} {max(times):7.3f} {len(ch):6d} {t_ref:8.3f}")
    print(f"slowest median 4-leg search: {worst:.3f} s (target <= 1 s): {'met' if worst <= 1.0 else 'NOT met'}")


if __name__ == "__main__":
    main()
