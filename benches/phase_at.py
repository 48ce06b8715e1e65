"""Throughput of the vectorised solar phase ``moonhop.phase_at`` (target: >= 1e6 dates/s), with
the same computation in numpy over ``jplephem`` (same ``de421.bsp``) in the same run.

Run from the repository root (the kernel from skyfield-data, or ``MOONHOP_EPHEMERIS``):

    .venv/bin/python benches/phase_at.py [--n 1000000] [--repeats 7]

Input: ``n`` random UTC dates 1950-2049 as a ``datetime64[s]`` array. moonhop converts UTC to
TDB with the leap seconds and evaluates DE421 (Rust, all cores); the peer converts with the
leap-second table in numpy and evaluates the Chebyshev series with jplephem (numpy, one core).
Prints the median time of each, the dates per second and the ratio, moonhop's CPU time (which,
unlike the wall time, does not count other processes on a shared machine), and the largest
difference between the two results.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import sys
import time

import numpy as np

import moonhop

_REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(_REPO, "tests", "python"))
sys.path.insert(0, os.path.join(_REPO, "benches"))
import ephem_reference as ref  # noqa: E402  (the independent jplephem computation of the tests)
from chain_optimize import median_time  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    rng = np.random.default_rng(12)
    lo = int((dt.datetime(1950, 1, 1) - dt.datetime(1970, 1, 1)).total_seconds())
    hi = int((dt.datetime(2050, 1, 1) - dt.datetime(1970, 1, 1)).total_seconds())
    s = rng.integers(lo, hi, size=a.n)
    dates = s.astype("datetime64[s]")
    moonhop.phase_at(dates[:20_000])  # opens the kernel, builds the UTC table
    t_moonhop = median_time(lambda: moonhop.phase_at(dates), a.repeats)
    t_peer = median_time(lambda: ref.phase_deg(s.astype(np.float64)), max(1, a.repeats // 2))
    c0 = time.process_time()
    moonhop.phase_at(dates)
    cpu = time.process_time() - c0
    diff = np.max(np.abs(ref.wrap180(moonhop.phase_at(dates) - ref.phase_deg(s.astype(np.float64)))))
    print(f"phase_at, {a.n} random dates 1950-2049 (datetime64), {os.cpu_count()} cores")
    print(f"  moonhop:          median {t_moonhop * 1e3:8.1f} ms  {a.n / t_moonhop:12.3e} dates/s")
    print(f"  jplephem (numpy): median {t_peer * 1e3:8.1f} ms  {a.n / t_peer:12.3e} dates/s")
    print(f"  ratio jplephem / moonhop: {t_peer / t_moonhop:.2f}")
    # On a shared machine the wall time counts other processes' work; CPU time does not.
    print(f"  moonhop CPU time (all threads): {cpu * 1e3:.1f} ms = {a.n / cpu:.3e} dates per CPU-second "
          f"(load average {os.getloadavg()[0]:.1f})")
    print(f"  largest difference: {diff:.2e} deg")


if __name__ == "__main__":
    main()
