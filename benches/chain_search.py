"""Time of a 4-leg chain search over the shipped database (target: <= 50 ms median, one core).

Run from the repository root, pinned to one core:

    taskset -c 0 .venv/bin/python benches/chain_search.py [--repeats 7] [--no-reference]

For start encounters at several solar phases (v-infinity 0.9 km/s, free direction, and from a
database leg), it times ``Database.chains(max_legs=4)`` (the Rust search plus the Python
``Chain`` objects) for each objective, the bare Rust search (``_moonhop.search_chains``), and
the former pure-Python search kept as the reference in ``tests/python/test_chain_search.py``
(the same chains; the ratio is printed). The branch index is built once and timed
separately.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from typing import Any, Callable, List

import moonhop
from moonhop import _moonhop
from moonhop.chains import Encounter

_REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def timed(f: Callable[[], Any], repeats: int) -> List[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--no-reference", action="store_true", help="skip the former Python search")
    args = ap.parse_args()
    ref_search = None
    if not args.no_reference:
        sys.path.insert(0, os.path.join(_REPO, "tests", "python"))
        from test_chain_search import ref_search  # type: ignore[no-redef]
    t0 = time.perf_counter()
    db = moonhop.Database.default()
    t_open = time.perf_counter() - t0
    t0 = time.perf_counter()
    index = db.chain_index
    t_index = time.perf_counter() - t0
    print(f"open {t_open * 1e3:.0f} ms, branch index {t_index * 1e3:.0f} ms ({len(index)} segments), "
          f"cpus allowed: {len(os.sched_getaffinity(0))}")
    starts = [("encounter 0.9 km/s theta0 %d" % th, Encounter(theta_deg=th, vinf_kms=0.9)) for th in (0, 90, 200, 300)]
    leg = db.query(name="Bii", vinf_kms=0.9).row(0, named=True)
    starts.append(("leg Bii 0.9 km/s", leg))
    print(f"{'start':30} {'objective':9} {'chains ms':>9} {'rust ms':>8} {'max ms':>7} {'python ms':>9} {'ratio':>6} {'n':>3}")
    worst, ratios = 0.0, []
    for label, start in starts:
        enc = start if isinstance(start, Encounter) else Encounter.after(moonhop.Transfer.from_row(start))
        vloc = None if enc.vinf_local_kms is None else tuple(enc.vinf_local_kms)
        for obj in ("max_vinf", "min_vinf", "min_tof", "min_dv"):
            t_chains = timed(lambda: db.chains(start, max_legs=4, objective=obj, top=10), args.repeats)
            t_rust = timed(lambda: _moonhop.search_chains(
                index, enc.theta_deg, epoch_days=enc.epoch_days, vinf_kms=None if vloc else enc.vinf_kms,
                vinf_local_kms=vloc, max_legs=4, objective=obj, top=10), args.repeats)
            n = len(db.chains(start, max_legs=4, objective=obj, top=10))
            med = statistics.median(t_chains)
            worst = max(worst, med)
            py = ""
            ratio = ""
            if ref_search is not None and obj != "min_dv":
                t_py = timed(lambda: ref_search(db, enc, max_legs=4, objective=obj, top=10), max(1, args.repeats // 3))
                r = statistics.median(t_py) / med
                ratios.append(r)
                py, ratio = f"{statistics.median(t_py) * 1e3:9.0f}", f"{r:6.0f}"
            print(f"{label:30} {obj:9} {med * 1e3:9.1f} {statistics.median(t_rust) * 1e3:8.1f} "
                  f"{max(t_chains) * 1e3:7.1f} {py:>9} {ratio:>6} {n:3d}")
    print(f"slowest median 4-leg search (Database.chains): {worst * 1e3:.1f} ms (target <= 50 ms): "
          f"{'met' if worst <= 0.05 else 'NOT met'}")
    if ratios:
        print(f"former Python search / Database.chains: median ratio {statistics.median(ratios):.0f}x "
              f"(min {min(ratios):.0f}x, max {max(ratios):.0f}x)")


if __name__ == "__main__":
    main()
