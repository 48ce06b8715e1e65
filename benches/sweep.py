"""Time of a launch-window sweep (target: a 30-day sweep at 1-day steps <= 3 min on 2 cores,
``moonhop sweep DB --from D --to D+30 --step-days 1 --vinf-kms V``), on 1 and 2 threads in
the same run.

Run from the repository root (the kernel from skyfield-data, or ``MOONHOP_EPHEMERIS``; the
binary from ``$CARGO_TARGET_DIR/release/moonhop``, built with ``cargo build --release -p
moonhop-cli``):

    .venv/bin/python benches/sweep.py [--days 30] [--repeats 1]

The sweep starts at the Artemis I launch day, from 0.6 km/s, both objectives (the best escape
and the best capture of each date). For each thread count: the wall time (median of
``repeats``), the rows whose date has a chain that flies, and the ratio of the two times. A
row without a chain that flies is reported; a sweep with a failed row (an error) measures
nothing and the target is NOT met. ``--days`` below 30 measures a shorter window: the target
is then judged on the time per date times 31 (said so in the verdict).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import statistics
import subprocess
import sys
import time

_REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(_REPO, "benches"))
from chain_optimize import verdict  # noqa: E402

START = "2022-11-16T06:47:44Z"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=1)
    a = ap.parse_args()
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(_REPO, "target"))
    exe = os.path.join(target, "release", "moonhop")
    db = os.path.join(_REPO, "data", "moonhop-default.parquet")
    end = (datetime.datetime(2022, 11, 16, 6, 47, 44) + datetime.timedelta(days=a.days)).strftime("%Y-%m-%dT%H:%M:%SZ")
    medians, failed, fly_rows, n_rows = {}, 0, 0, 0
    print(f"sweep {START} to {end}, 1-day steps, 0.6 km/s, max_vinf and min_vinf")
    print(f"{'threads':>7} {'median s':>9} {'rows':>5} {'with a flying chain':>20} {'errors':>7}")
    for threads in ("1", "2"):
        times = []
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            out = subprocess.run([exe, "sweep", db, "--from", START, "--to", end, "--vinf-kms", "0.6", "--json"],
                                 capture_output=True, text=True, env={**os.environ, "RAYON_NUM_THREADS": threads})
            times.append(time.perf_counter() - t0)
            if out.returncode != 0:
                print(f"  threads {threads}: the sweep failed: {out.stderr.strip()}")
                failed += 1
                break
        else:
            rows = json.loads(out.stdout)
            errors = sum(r["error"] is not None for r in rows)
            failed += errors > 0
            n_rows, fly_rows = len(rows), sum(r["names"] is not None for r in rows)
            medians[threads] = statistics.median(times)
            print(f"{threads:>7} {medians[threads]:9.1f} {n_rows:5d} {fly_rows:20d} {errors:7d}", flush=True)
            for r in rows:
                if r["names"] is None:
                    print(f"  {r['date']} {r['objective']}: no chain flies ({r['tried']} flown, {r['screened']} screened)"
                          + (f": {r['error']}" if r["error"] else ""))
    if len(medians) == 2:
        print(f"  1 thread / 2 threads: {medians['1'] / medians['2']:.2f}")
    scale = 31 / (a.days + 1)
    ok = [medians["2"] * scale] if "2" in medians and not failed else []
    what = "30-day sweep, 2 threads" + ("" if a.days == 30 else f" (from {a.days + 1} dates, times {scale:.2f})")
    print(verdict(what, ok, failed, 180.0))


if __name__ == "__main__":
    main()
