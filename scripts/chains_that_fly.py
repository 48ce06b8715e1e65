"""Chains that fly: the default search from a real date, and what the real solar system keeps.

For the Artemis I launch day and ten dates of 2025-2030, escapes (``max_vinf``) and captures
(``min_vinf``) from a release at 0.6 and at 1.2 km/s: ``db.chains(Encounter.at_date(date,
vinf_kms=v), objective=..., top=5)`` with its defaults (up to 3 legs; the candidates flown in
DE421 with a massless Moon, then with the Moon's gravity, until 5 fly or 40 were tried, after the
model screen of ``moonhop_chains::screen``). One row
per call: how many of the 5 fly, the candidates tried and why the others were dropped, the best
real cost beside the model's best of the same call (the model search alone, ``fly=False``), and
the time. Writes docs/chains-that-fly.md.

    python scripts/chains_that_fly.py            # about half an hour on 2 cores
    python scripts/chains_that_fly.py --from-log LOG   # the page from the rows a run printed
    python scripts/chains_that_fly.py --no-screen --dates 4 --out /tmp/p.md   # the model's order

Each row is printed as soon as its call returns; ``--from-log`` writes the page from the rows
of an interrupted run (its complete dates).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import List

import moonhop
from moonhop.chains import Encounter

_REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATES = ["2022-11-16T06:47:44Z", "2025-02-03", "2025-08-19", "2026-03-07", "2026-10-22", "2027-06-09",
         "2028-01-25", "2028-09-11", "2029-04-28", "2029-12-14", "2030-07-31"]
SEARCHES = [("max_vinf", 0.6), ("max_vinf", 1.2), ("min_vinf", 0.6), ("min_vinf", 1.2)]


def model_best(db: moonhop.Database, date: str, v: float, objective: str) -> str:
    c = db.chains(Encounter.at_date(date, vinf_kms=v), objective=objective, top=1, fly=False)
    if not len(c):
        return "—"
    if objective == "max_vinf":
        return f"{c[0].final_vinf_kms:.3f} km/s"
    return f"{c[0].final_vinf_kms:.3f} km/s"


def real_best(c: moonhop.chains.Chain, objective: str) -> str:
    if objective == "max_vinf":
        return f"{-c.real_cost:.3f} km/s"
    return f"{1000 * c.real_cost:.0f} m/s"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=os.path.join(_REPO, "docs", "chains-that-fly.md"))
    ap.add_argument("--dates", type=int, default=len(DATES))
    ap.add_argument("--from-log", help="write the page from the rows printed by a run")
    ap.add_argument("--no-screen", action="store_true", help="fly the model search's order (screen=False)")
    ap.add_argument("--dump", help="also write every candidate looked at (Chains.tried) of every call, as JSON lines")
    ap.add_argument("--searches", default="escape,capture", help="the searches to run, of escape,capture (the page needs both)")
    ap.add_argument("--skip-dates", type=int, default=0, help="start at this date of the list (a run resumed)")
    a = ap.parse_args()
    if a.from_log:
        with open(a.from_log) as fh:
            rows = [ln.rstrip("\n") for ln in fh if ln.startswith("| ")]
        per_date = len(SEARCHES)
        rows = rows[: len(rows) // per_date * per_date]
        write_page(a.out, rows, len(rows) // per_date)
        return 0
    db = moonhop.Database.default()
    rows: List[str] = []
    kinds = {"escape": "max_vinf", "capture": "min_vinf"}
    wanted = {kinds[k] for k in a.searches.split(",")}
    for date in DATES[a.skip_dates: a.dates]:
        for objective, v in [s for s in SEARCHES if s[0] in wanted]:
            t0 = time.perf_counter()
            cs = db.chains(Encounter.at_date(date, vinf_kms=v), objective=objective, top=5, screen=not a.no_screen)
            dt = time.perf_counter() - t0
            f = cs.flights or {}
            best = real_best(cs[0], objective) if len(cs) else "—"
            names = " > ".join(cs[0].names) if len(cs) else "—"
            rank = cs[0].model_rank if len(cs) else "—"
            row = (f"| {date[:10]} | {'escape' if objective == 'max_vinf' else 'capture'} | {v} | {len(cs)} | "
                   f"{f.get('tried', 0)} of {f.get('candidates', 0)} | {f.get('leg_lost', 0)} | {f.get('infeasible', 0)} | "
                   f"{f.get('outside_soi', 0)} | {f.get('duplicate', 0)} | "
                   f"{f.get('failed', 0)} | {f.get('screened', 0)} | "
                   f"{names} | {rank} | {best} | {model_best(db, date, v, objective)} | {dt:.1f} |")
            rows.append(row)
            print(row, flush=True)
            if a.dump and cs.tried is not None:
                with open(a.dump, "a") as fh:
                    fh.write(json.dumps({"date": date, "objective": objective, "vinf_kms": v, "seconds": dt,
                                         "tried": cs.tried.to_dicts()}) + "\n")
    write_page(a.out, rows, a.dates)
    return 0


def _database() -> str:
    """The shipped database the rows were measured on: its sha256's first 8 digits, its rows."""
    import hashlib

    path = os.path.join(_REPO, "data", "moonhop-default.parquet")
    with open(path, "rb") as fh:
        sha = hashlib.sha256(fh.read()).hexdigest()
    return f"the shipped database (data/moonhop-default.parquet, sha `{sha[:8]}…`, {moonhop.Database.default().transfers.height:,} rows)"


#: How the rows were measured and what came before them (the page's history).
HISTORY = """The rows: the escapes of the first 8 dates from one run, the escapes of the last 3 and every
capture from two runs after captures were limited to 2 legs (the escapes' code is the same in
all three; `--searches` and `--skip-dates`, then `--from-log`). Builds and tests ran on the
machine meanwhile: the *s* column is not a benchmark (benches/chain_fly.py is).

Before: with the flights in batches of 8, flights whose last periapsis left the Moon's sphere
of influence (up to 528,000 km up) counted as flying, and captures of up to 3 legs, 28 of 44
calls returned 5 (means of 5 asked: escapes 4.7 and 4.4, captures 2.7 and 4.6 from 0.6 and 1.2
km/s). With the sphere's rule and still 3 legs for captures (the first run of these rows,
stopped after 8 dates), the captures from 0.6 km/s returned 5 in 0 of 8 calls (mean 1.9) and
from 1.2 km/s in 3 of 7 (3.9). Before the screen, its fallback and the gravity ramp: 16 of 44
(4.3, 4.1, 0.7, 2.1)."""


def write_page(out: str, rows: List[str], n_dates: int) -> None:
    """docs/chains-that-fly.md from its table rows."""
    head = f"""# Chains that fly (DE421, the Moon's gravity)

`db.chains(Encounter.at_date(date, vinf_kms=v), objective=..., top=5)` (and `moonhop chain DB
--date D --vinf-kms V --top 5`) flies the model search's candidates from the date before it
answers (`moonhop_ephem::fly`): each candidate's legs re-converged in DE421 with a massless
Moon, each later leg its family's table leg at the real arrival phase, then the whole chain
flown with the Moon's gravity (multiple shooting between lunar periapses from a release 100 km
above the Moon, the impulses minimised; a restoration that stalls on a chain arriving slower
than 0.6 km/s is tried again with the Moon's gravity turned on in steps, `moonhop_ephem::shoot`),
one per thread at a time in the screen's order, until 5 fly or 40 candidates were tried. The candidates: the model search's first 320 chains of up to 3 legs for escapes and 2 for captures
(`moonhop_ephem::fly::DEFAULT_MAX_CAPTURE_LEGS` says why), flybys between 100
and 30,000 km up, legs of at most 3 revolutions (ARCHITECTURE.md says why), screened in the
model first (`moonhop_chains::screen`: legs continued to their exact speeds and phases; dropped
when a leg has no solution there, passes inside the Moon's sphere of influence mid-leg, or lies
within 3 deg of the end of its family's coverage, or a flyby leaves the band) and flown best
first by the objective on their exact legs. A flight whose flyby or last periapsis lies
outside the Moon's sphere of influence (66,183 km: no lunar encounter there) or that flies the
trajectory of a cheaper one does not count. What is returned flies, best first by its real
cost. Reproduce with

    python scripts/chains_that_fly.py

Measured on {_database()}.

{HISTORY}

- *fly*: chains returned (asked: 5).
- *tried*: candidates flown, of those the model search proposed; *leg lost*: a leg did not
  re-converge in DE421; *infeasible*: no flyable chain with gravity near the patched one;
  *outside SOI*: flown, but a flyby or the last periapsis outside the Moon's sphere of
  influence; *dup*: flown onto the trajectory of a cheaper chain that flies; *failed*: a
  flight's integration failed (a trial through the Earth or the Moon); *screened*: dropped by
  the model screen, never flown.
- *best*: the first chain returned, its rank in the model search (0 the first) and its real
  cost: the osculating v∞ at its last periapsis for escapes, the impulses plus the burn into a
  100 km x 10,000 km-class orbit at its last periapsis for captures.
- *model's best*: the model search's first chain of the same call (`fly=False`), its final v∞.
- *s*: seconds for the call with the flights, one run on a shared 2-core machine.

| date | search | release v∞ (km/s) | fly | tried | leg lost | infeasible | outside SOI | dup | failed | screened | best chain | its model rank | best real | model's best | s |
| --- | --- | ---: | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: | ---: | ---: | ---: |
"""
    fly5 = sum(r.split("|")[4].strip() == "5" for r in rows)
    tail = (f"\n{fly5} of {len(rows)} calls returned 5 chains that fly (dates: the first {n_dates} of "
            f"`scripts/chains_that_fly.py`'s {len(DATES)}).\n\n| search | release v∞ (km/s) | calls with 5 that fly | "
            f"chains that fly, mean of 5 asked |\n| --- | ---: | ---: | ---: |\n")
    for kind in ("escape", "capture"):
        for v in ("0.6", "1.2"):
            got = [int(r.split("|")[4]) for r in rows if r.split("|")[2].strip() == kind and r.split("|")[3].strip() == v]
            if got:
                tail += f"| {kind} | {v} | {sum(g == 5 for g in got)} of {len(got)} | {sum(got) / len(got):.1f} |\n"
    with open(out, "w") as fh:
        fh.write(head + "\n".join(rows) + "\n" + tail)
    print(tail)


if __name__ == "__main__":
    sys.exit(main())
