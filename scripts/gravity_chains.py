"""Chains from the Artemis I launch day flown with the Moon's gravity: which fly, what they cost.

For each search below (a release v-infinity, a number of legs, a capture periapsis altitude or
none), the first chains the shipped database finds from the date's solar phase (legs of at
most 120 d, refined, in the search's order) whose legs all re-converge in DE421 with a massless
Moon are flown again with ``Chain.to_ephemeris(date, gravity=True)``: multiple shooting between
lunar periapses from a 100 km release (escapes searched for the highest final v-infinity,
captures for the lowest). The script prints one Markdown row per chain (the
patched-conic impulses, the status, the impulses with gravity, the arrival v-infinity, the
periapsis altitudes and the time taken; one run, 2 threads), then one summary row per search.

    python scripts/gravity_chains.py            # about a minute on 2 cores
"""

from __future__ import annotations

import statistics
import time
from typing import List, Optional, Tuple

import moonhop
from moonhop.chains import Encounter

DATE = "2022-11-16T06:47:44Z"
MIN_ALT_KM = 100.0
MAX_LEG_TOF_DAYS = 120.0
#: (release v-infinity in km/s, legs, capture periapsis altitude in km or None, chains flown).
SEARCHES: List[Tuple[float, int, Optional[float], int]] = [
    (0.6, 2, None, 4),
    (0.6, 3, None, 6),
    (1.2, 3, None, 3),
    (1.2, 1, 100.0, 2),
    (1.2, 2, 100.0, 3),
    (1.2, 3, 100.0, 3),
    (0.6, 2, 100.0, 3),
]


def main() -> int:
    db = moonhop.Database.default()
    print(f"Release {DATE}, {MIN_ALT_KM:.0f} km above the Moon\n")
    print("| chain | release v∞ (km/s) | capture | patched impulses (m/s) | with gravity | impulses (m/s) "
          "| arrival v∞ (km/s) | periapsis altitudes (km) | time (s) |")
    print("| --- | ---: | --- | ---: | --- | ---: | ---: | --- | ---: |")
    summary = []
    for vinf, n, cap, k in SEARCHES:
        # Escapes raise v-infinity, captures lower it (the search's objective).
        found = db.chains(Encounter.at_date(DATE, vinf_kms=vinf), fly=False, max_legs=n, min_legs=n, top=400, min_alt_km=MIN_ALT_KM,
                          max_leg_tof_days=MAX_LEG_TOF_DAYS, objective="max_vinf" if cap is None else "min_vinf")
        capture = f"{cap:.0f} km" if cap is not None else "—"
        times, fly, lost, seen = [], 0, 0, set()
        for c in found.refine(only_ok=True):
            if len(times) == k:
                break
            if tuple(c.names) in seen:  # two chains of the search refined into one
                continue
            seen.add(tuple(c.names))
            if c.to_ephemeris(DATE).lost_leg is not None:
                lost += 1
                continue
            t = time.perf_counter()
            e = c.to_ephemeris(DATE, gravity=True, capture_alt_km=cap)
            times.append(time.perf_counter() - t)
            g = e.gravity
            fly += g.ok
            p = g.periapses
            alts = ", ".join(f"{a:,.0f}" for a in p["alt_km"].to_list()) if g.ok else ""
            dv = f"{g.total_dv_kms * 1e3:.1f}" if g.ok else "—"
            arrival = f"{p['vinf_in_kms'][-1]:.3f}" if g.ok else "—"
            print(f"| {' > '.join(c.names)} | {vinf} | {capture} | {e.total_dv_kms * 1e3 + 0.0:.1f} | {g.status} | {dv} "
                  f"| {arrival} | {alts} | {times[-1]:.1f} |", flush=True)
        summary.append((vinf, n, capture, len(times), fly, lost, statistics.median(times) if times else float("nan")))
    print("\n| release v∞ (km/s) | legs | capture | flown | fly | skipped (a leg lost in DE421) | median time (s) |")
    print("| ---: | ---: | --- | ---: | ---: | ---: | ---: |")
    for vinf, n, capture, flown, fly, lost, med in summary:
        print(f"| {vinf} | {n} | {capture} | {flown} | {fly} | {lost} | {med:.1f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
