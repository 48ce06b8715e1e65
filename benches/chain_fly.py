"""Time of the search that flies its candidates from a date (target: <= 10 s on 2 cores for
``moonhop chain DB --date D --vinf-kms V --top 5``), on 1 and 2 threads in the same run.

Run from the repository root (the kernel from skyfield-data, or ``MOONHOP_EPHEMERIS``; the
binary from ``$CARGO_TARGET_DIR/release/moonhop``, built with ``cargo build --release -p
moonhop-cli``):

    .venv/bin/python benches/chain_fly.py [--repeats 3]

Cases: escapes (``max_vinf``) and captures (``min_vinf``) from 0.6 km/s at the Artemis I launch
day. For each, the whole command's wall time (median of ``repeats``) with ``RAYON_NUM_THREADS``
1 and 2, how many of the 5 asked for fly, and the ratio of the two times. A case that returns
fewer than 5 chains that fly failed (benches/README.md: it is not counted in the target and the
target is NOT met).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

_REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(_REPO, "benches"))
from chain_optimize import verdict  # noqa: E402

DATE = "2022-11-16T06:47:44Z"
CASES = [("max_vinf", "0.6"), ("min_vinf", "0.6")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(_REPO, "target"))
    exe = os.path.join(target, "release", "moonhop")
    db = os.path.join(_REPO, "data", "moonhop-default.parquet")
    ok_times, failed = [], 0
    print(f"{'objective':9} {'v':>4} {'threads':>7} {'median s':>9} {'fly':>4} {'tried':>6}")
    for objective, v in CASES:
        medians = {}
        fly = 0
        for threads in ("1", "2"):
            times = []
            for _ in range(a.repeats):
                t0 = time.perf_counter()
                out = subprocess.run([exe, "chain", db, "--date", DATE, "--vinf-kms", v, "--objective", objective,
                                      "--top", "5", "--json"], capture_output=True, text=True, check=True,
                                     env={**os.environ, "RAYON_NUM_THREADS": threads})
                times.append(time.perf_counter() - t0)
            d = json.loads(out.stdout)
            fly = len(d["chains"])
            medians[threads] = statistics.median(times)
            print(f"{objective:9} {v:>4} {threads:>7} {medians[threads]:9.2f} {fly:4d} {d['flights']['tried']:6d}", flush=True)
        print(f"  1 thread / 2 threads: {medians['1'] / medians['2']:.2f}")
        if fly == 5:
            ok_times.append(medians["2"])
        else:
            failed += 1
            print(f"  {objective} from {v} km/s: {fly} of 5 fly: this case failed")
    print(verdict("slowest median flying search, 2 threads", ok_times, failed, 10.0))


if __name__ == "__main__":
    main()
