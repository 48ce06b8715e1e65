#!/usr/bin/env python3
"""What a low-thrust design costs, beside its peer measured in the same run.

1. The small problem (`shoot::lowthrust`'s tests: LunaH-Map, ICRF arc - coast - arc over 4 d
   to a fixed state, from no thrust): moonhop's solve (`examples/lowthrust_small.rs`, the median
   of its solves) against scipy SLSQP over the same transcription
   (`scripts/reference/lowthrust_slsqp.py --single-shooting`, one run): the ratio of the times.
2. The small capture of `tests/python/test_lowthrust_capture.py` (`moonhop.lowthrust.capture`
   from a 3-arc guess to a periapsis 420 km up, 1.5 d): the median of `--repeats` solves on 1
   and on 2 threads (RAYON_NUM_THREADS), and the ratio.
3. With `--horyu`: Horyu-VI's capture from its Table 1 (`examples/horyu_vi.py`'s problem),
   one solve on 1 thread against the issue's target (<= 60 s on one core).

Every case prints its status; only the converged ones are timed, and a target is "NOT met"
when a case failed or is slower.

    .venv/bin/python benches/lowthrust.py [--repeats 5] [--horyu] [--no-slsqp]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HORYU_TARGET_S = 60.0

CAPTURE = r"""
import json, math, sys, time
sys.path.insert(0, "tests/python")
import numpy as np
import test_lowthrust_capture as t
from thrust_reference import Sky, R_MOON_KM, DAY_S
from moonhop import lowthrust as lt
import datetime as dt
case = sys.argv[1]
if case == "small":
    sky = Sky(t.tdb_s(dt.datetime(2022, 11, 20)))
    rm, vm = sky.moon(0.0)
    s = t.ellipse_state(t.ECC, R_MOON_KM + t.PERI_ALT_KM, t.BEFORE_DAYS * DAY_S)
    rel = lt.Release.from_state(t.EPOCH, np.concatenate([rm + s[:3], vm + s[3:]]))
    sc = lt.Spacecraft(14.0, 0.65e-3, 1200.0, 1.5, False)
    guess = lt.ArcTable.from_rows([(t.BEFORE_DAYS / 3.0, 90.0, 0.0, 0.2)] * 3)
    kw = dict(periapsis_alt_km=t.TARGET_ALT_KM, max_eccentricity=t.MAX_ECC, segment_days=1.0, max_iterations=600)
    shift = 0.0
else:
    sys.path.insert(0, "examples")
    import horyu_vi as h
    sc = lt.Spacecraft.horyu_vi()
    rel = lt.Release.from_elements(h.EPOCH, h.ELEMENTS, lt.MU_EARTH_HORYU_KM3S2)
    guess = lt.ArcTable.horyu_vi(1)
    kw = dict(periapsis_alt_km=h.PERIAPSIS_ALT_KM, max_eccentricity=h.MAX_ECCENTRICITY, segment_days=h.SEGMENT_DAYS,
              max_iterations=h.MAX_ITERATIONS)
    shift = h.SUN_SHIFT_DEG
t0 = time.perf_counter()
d = lt.capture(sc, rel, guess, shift, progress=False, **kw)
print(json.dumps({"seconds": time.perf_counter() - t0, "status": d.status, "iterations": d.iterations,
                  "propellant_kg": d.propellant_kg}))
"""


def run_capture(case: str, threads: int) -> dict:
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    out = subprocess.run([sys.executable, "-c", CAPTURE, case], cwd=ROOT, env=env, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--horyu", action="store_true", help="also time Horyu-VI's capture from Table 1 (minutes)")
    p.add_argument("--no-slsqp", action="store_true", help="skip the SLSQP peer of the small problem (~100 s)")
    args = p.parse_args()
    met = True

    print("== 1. small fixed-state problem: moonhop vs scipy SLSQP (same transcription) ==")
    env = dict(os.environ)
    out = subprocess.run(["cargo", "run", "--release", "-q", "-p", "moonhop-ephem", "--example", "lowthrust_small"], cwd=ROOT,
                         env=env, check=True, capture_output=True, text=True).stdout
    print(out.rstrip())
    line = next(w for w in out.splitlines() if w.startswith("small solve, median"))
    median = float(line.split(": ")[1].split(" s;")[0])
    ok = "status converged" in line
    if not args.no_slsqp:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "scripts/reference/lowthrust_slsqp.py", "--single-shooting", "--out",
                            os.path.join(tmp, "slsqp.json")], cwd=ROOT, check=True, capture_output=True, text=True)
            slsqp_s = time.perf_counter() - t0
            ref = json.load(open(os.path.join(tmp, "slsqp.json")))
        print(f"SLSQP: success {ref['success']}, {ref['slsqp_iterations']} iterations, {slsqp_s:.1f} s wall")
        if ok and ref["success"]:
            print(f"ratio SLSQP / moonhop: {slsqp_s / median:.1f}")
        else:
            print("a case failed: no ratio")

    print(f"\n== 2. small capture, median of {args.repeats} ==")
    medians = {}
    for threads in (1, 2):
        runs = [run_capture("small", threads) for _ in range(args.repeats)]
        for r in runs:
            print(f"  {threads} thread(s): {r['status']}, {r['iterations']} iterations, {r['propellant_kg']:.6f} kg, {r['seconds']:.2f} s")
        good = [r["seconds"] for r in runs if r["status"] == "converged"]
        if len(good) < len(runs):
            met = False
        medians[threads] = statistics.median(good) if good else float("nan")
        print(f"  median {medians[threads]:.2f} s ({len(good)} of {len(runs)} converged)")
    print(f"  ratio 1 thread / 2 threads: {medians[1] / medians[2]:.2f}")

    if args.horyu:
        print("\n== 3. Horyu-VI capture from its Table 1, 1 thread ==")
        r = run_capture("horyu", 1)
        print(f"  {r['status']}, {r['iterations']} iterations, {r['propellant_kg']:.4f} kg, {r['seconds']:.1f} s")
        if r["status"] != "converged" or r["seconds"] > HORYU_TARGET_S:
            met = False
            print(f"  target <= {HORYU_TARGET_S:g} s on one core: NOT met")
        else:
            print(f"  target <= {HORYU_TARGET_S:g} s on one core: met")
    print("\nall cases converged" if met else "\nNOT met: a case failed or a target was missed")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
