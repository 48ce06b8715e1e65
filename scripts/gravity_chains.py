"""Chains from the Artemis I launch day flown with the Moon's gravity: which fly, what they cost.

For each chain named below (found from the date's phase in the shipped database, refined, its
legs re-converged in DE421 with a massless Moon), ``Chain.to_ephemeris(date, gravity=True)``
flies it again by multiple shooting between lunar periapses from a 100 km release, and the
script prints one Markdown row per chain: the patched-conic impulses, the status, the impulses
with gravity, the periapsis altitudes and the time taken (one run, 2 threads; the machine is
shared, so read the times as orders of magnitude).

    python scripts/gravity_chains.py            # about 10 minutes on 2 cores
"""

from __future__ import annotations

import time
from typing import List, Optional, Tuple

import moonhop
from moonhop.chains import Encounter

DATE = "2022-11-16T06:47:44Z"
MIN_ALT_KM = 100.0
#: (names, release v-infinity in km/s, capture periapsis altitude in km or None).
CHAINS: List[Tuple[str, float, Optional[float]]] = [
    ("AAio > Doi", 0.6, None),
    ("AAAoi > Dii", 0.6, None),
    ("AAAAAAAio > Coi", 0.6, None),
    ("AAAAAAAAio > Doi", 0.6, None),
    ("Coo", 1.2, None),
    ("Coo", 1.2, 100.0),
    ("Dii", 1.2, 100.0),
    ("Dii > AAAAii", 1.2, 100.0),
]


def find(db: moonhop.Database, names: str, vinf: float):  # type: ignore[no-untyped-def]
    n = names.count(">") + 1
    found = db.chains(Encounter.at_date(DATE, vinf_kms=vinf), max_legs=n, min_legs=n, top=400, min_alt_km=MIN_ALT_KM)
    for c in found.refine(only_ok=True):
        if " > ".join(c.names) == names:
            return c
    return None


def main() -> int:
    db = moonhop.Database.default()
    print(f"Release {DATE}, {MIN_ALT_KM:.0f} km above the Moon\n")
    print("| chain | release v∞ (km/s) | capture | patched impulses (m/s) | with gravity | impulses (m/s) "
          "| periapsis altitudes (km) | time (s) |")
    print("| --- | ---: | --- | ---: | --- | ---: | --- | ---: |")
    for names, vinf, cap in CHAINS:
        c = find(db, names, vinf)
        if c is None:
            print(f"| {names} | {vinf} | | | not found | | | |")
            continue
        t = time.perf_counter()
        e = c.to_ephemeris(DATE, gravity=True, capture_alt_km=cap)
        dt = time.perf_counter() - t
        g = e.gravity
        capture = f"{cap:.0f} km" if cap is not None else "—"
        if g is None:
            print(f"| {names} | {vinf} | {capture} | | leg lost in DE421: {e.lost_reason} | | | {dt:.0f} |")
            continue
        alts = ", ".join(f"{a:,.0f}" for a in g.periapses["alt_km"].to_list())
        dv = f"{g.total_dv_kms * 1e3:.1f}" if g.ok else "—"
        print(f"| {names} | {vinf} | {capture} | {e.total_dv_kms * 1e3 + 0.0:.1f} | {g.status} | {dv} | {alts if g.ok else ''} "
              f"| {dt:.0f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
