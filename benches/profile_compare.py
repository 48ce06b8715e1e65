"""Integrator throughput with the workspace's release profile against the same code built with
thin LTO and one codegen unit everywhere (the profile before LTO was dropped), in one run.

Run from the repository root (builds both; the LTO build goes to its own target directory):

    python3 benches/profile_compare.py [--rounds 5] [--cpu 1]

For transfers (a) and (b) of the README, scalar and batched, it runs `benches/src/bin/
throughput.rs` of both builds interleaved round by round (alternating which goes first), pinned
to one CPU, and prints the median rates and the median of the per-round ratios (ratio > 1:
the workspace profile is faster). Load from other processes hits both builds alike.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys


def build(target_dir: str, env_extra: dict) -> str:
    env = dict(os.environ, CARGO_TARGET_DIR=target_dir, **env_extra)
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "moonhop-benches", "--bin", "throughput"], env=env,
                   check=True)
    return os.path.join(target_dir, "release", "throughput")


def rate(exe: str, transfer: str, mode: str, cpu: int) -> float:
    out = subprocess.run(["taskset", "-c", str(cpu), exe, "--transfer", transfer, "--mode", mode, "--repeats", "3",
                          "--target-s", "0.3"], capture_output=True, text=True, check=True).stdout
    return float(json.loads(out)["props_per_s"])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--cpu", type=int, default=1)
    args = ap.parse_args()
    here = os.environ.get("CARGO_TARGET_DIR", os.path.join(os.getcwd(), "target"))
    workspace = build(here, {})
    lto = build(os.path.join(os.path.dirname(here.rstrip("/")), "moonhop-target-lto"),
                {"CARGO_PROFILE_RELEASE_LTO": "thin", "CARGO_PROFILE_RELEASE_CODEGEN_UNITS": "1"})
    cases = [("a", "scalar"), ("b", "scalar"), ("a", "batch"), ("b", "batch")]
    rates = {c: {"workspace": [], "lto": []} for c in cases}
    for r in range(args.rounds):
        for c in cases:
            order = [("workspace", workspace), ("lto", lto)]
            for name, exe in order if r % 2 == 0 else order[::-1]:
                rates[c][name].append(rate(exe, c[0], c[1], args.cpu))
    print(f"{'transfer':8} {'mode':6} {'workspace props/s':>18} {'thin LTO props/s':>17} {'ratio':>6}")
    for c in cases:
        w, l = rates[c]["workspace"], rates[c]["lto"]
        ratio = statistics.median(a / b for a, b in zip(w, l))
        print(f"{c[0]:8} {c[1]:6} {statistics.median(w):18,.0f} {statistics.median(l):17,.0f} {ratio:6.3f}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
