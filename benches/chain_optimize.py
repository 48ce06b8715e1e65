"""Time of a 4-leg minimum-delta-v optimisation (Chain.optimize; target: <= 1 s median, one core).

Run from the repository root:

    .venv/bin/python benches/chain_optimize.py [--repeats 7]

For 4-leg chains found in the shipped database from encounters at several solar phases
(v-infinity 0.9 km/s, free direction, highest final v-infinity), it times ``Chain.optimize`` (objectives ``min_dv`` and
``capture``) and, in the same run on the same chain, ``Chain.refine`` (the ballistic
refinement, leg by leg), and prints the medians and their ratio, the optimiser's status,
iterations and total delta-v; the target counts only the optimisations that converged and is
met only when all did (benches/README.md). Pin it to one core with ``taskset -c 0``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import moonhop
from moonhop.chains import Encounter


def median_time(f, repeats: int) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def verdict(what: str, ok_times: list, failed: int, target_s: float, stat=max) -> str:  # type: ignore[no-untyped-def,type-arg]
    """The benches' one rule (benches/README.md): a case whose computation failed measures
    nothing; the target is timed over the cases that succeeded (``stat`` of their medians)
    and is met only when every case succeeded."""
    n = len(ok_times) + failed
    if not ok_times:
        return f"{what}: no case of {n} succeeded (target <= {target_s:g} s): NOT met"
    t = stat(ok_times)
    met = failed == 0 and t <= target_s
    why = f", {failed} of {n} cases failed" if failed else ""
    return (f"{what}: {t:.3f} s over the {len(ok_times)} of {n} cases that succeeded (target <= {target_s:g} s"
            f"{why}): {'met' if met else 'NOT met'}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    db = moonhop.Database.default()
    print(f"{'start theta0':>12} {'objective':9} {'optimize s':>10} {'refine s':>9} {'ratio':>6} "
          f"{'status':>22} {'iter':>4} {'total m/s':>9}")
    ok_times: list = []  # type: ignore[type-arg]
    failed = 0
    for th in (0.0, 90.0, 200.0):
        found = db.chains(Encounter(theta_deg=th, vinf_kms=0.9), max_legs=4, min_legs=4, objective="max_vinf", top=3)
        if not len(found):
            print(f"{th:12.0f} no 4-leg chain")
            continue
        chain = found[0]
        t_ref = median_time(chain.refine, args.repeats)
        for obj in ("min_dv", "capture"):
            t_opt = median_time(lambda: chain.optimize(objective=obj), args.repeats)
            o = chain.optimize(objective=obj).optimization or {}
            if o.get("status") == "converged":
                ok_times.append(t_opt)
            else:
                failed += 1
            print(f"{th:12.0f} {obj:9} {t_opt:10.3f} {t_ref:9.3f} {t_opt / t_ref:6.1f} {o.get('status'):>22} "
                  f"{o.get('iterations'):4d} {1000 * o.get('total_dv_kms', float('nan')):9.1f}")
    n = len(ok_times) + failed
    if not n:
        print("no 4-leg chain found: nothing measured: NOT met")
        return
    print(f"converged: {len(ok_times)} of {n}")
    print(verdict("slowest median 4-leg optimisation", ok_times, failed, 1.0))


if __name__ == "__main__":
    main()
