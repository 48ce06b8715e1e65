"""Where a build's wall time goes, round by round: runs `moonhop build` with the round log of
`moonhop_families::rounds` (`MOONHOP_ROUND_LOG`) and summarises it.

    python3 benches/round_profile.py --config data/default-build.toml [--bin PATH] [--threads 2]

Each round of a build gathers the requests of every task under way (polling them: the corrector
and continuation arithmetic, and the seed scans, which a task runs when it starts a scan), then
answers them at once on the thread pool (evaluations: state-and-tangent propagations of
corrections and continuation steps; descriptions: one propagation with events per row). Printed:
the build's wall time, the totals, and per round size (requests per round) the rounds, requests
and seconds of gathering and answering.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SIZES = [1, 16, 64, 256, 1024, 4096, 1 << 30]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default=os.path.join(ROOT, "data", "default-build.toml"))
    ap.add_argument("--bin", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(
        os.path.expanduser("~"), ".cache", "moonhop-target")), "release", "moonhop"))
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        log = os.path.join(tmp, "rounds.log")
        env = dict(os.environ, MOONHOP_ROUND_LOG=log)
        t0 = time.perf_counter()
        r = subprocess.run([a.bin, "build", "--config", a.config, "--out", os.path.join(tmp, "out.parquet"),
                            "--threads", str(a.threads), "--force"], env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if r.returncode != 0:
            sys.exit(r.stderr[-2000:])
        with open(log) as f:
            rounds = [(int(e), int(d), float(g), float(s)) for e, d, g, s in (line.split() for line in f)]
    print(r.stdout.strip().splitlines()[0])
    ev, de = sum(x[0] for x in rounds), sum(x[1] for x in rounds)
    gather, answer = sum(x[2] for x in rounds), sum(x[3] for x in rounds)
    print(f"wall {wall:.1f} s: {len(rounds)} rounds, {ev} evaluations, {de} descriptions; "
          f"gathering {gather:.1f} s, answering {answer:.1f} s, the rest {wall - gather - answer:.1f} s")
    print(f"{'requests per round':>20} {'rounds':>7} {'evaluations':>12} {'descriptions':>13} {'gather s':>9} {'answer s':>9}")
    for lo, hi in zip(SIZES, SIZES[1:]):
        sel = [x for x in rounds if lo <= x[0] + x[1] < hi]
        label = f"{lo}-{hi - 1}" if hi < 1 << 30 else f">= {lo}"
        print(f"{label:>20} {len(sel):7d} {sum(x[0] for x in sel):12d} {sum(x[1] for x in sel):13d} "
              f"{sum(x[2] for x in sel):9.1f} {sum(x[3] for x in sel):9.1f}")


if __name__ == "__main__":
    main()
