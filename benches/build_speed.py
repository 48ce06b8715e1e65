"""Wall time and peak memory of a database build: this tree's `moonhop` against another binary
(a former commit's, built into its own target directory; the config's `integrator` and
`scan_rtol` lines, which former binaries refuse, are left out for it) and against this tree's scalar integrator
(`integrator = "scalar"`), in one run on one machine.

    python3 benches/build_speed.py --config data/default-build.toml \
        --old-bin /path/to/old/release/moonhop [--threads 2] [--rounds 1] [--no-scalar] \
        [--keep OUT.parquet] [--keep-old OLD.parquet] [--old-config OLD.toml]

Builds the config with each binary in turn (the order alternates between rounds), each into a
fresh temporary directory with `--force`, and prints per build the wall time, the user CPU time, the peak RSS
(`/usr/bin/time`) and the rows, then the median wall times and their ratios (old / new and
scalar / new). `--keep` and `--keep-old` copy the last new and old builds' outputs; `--old-config`
gives the old binary its own config (the former default, when the new one changed). Build the
old binary with, e.g.,

    git worktree add /tmp/old <commit> && cp -a $CARGO_TARGET_DIR /tmp/old-target &&
    (cd /tmp/old && CARGO_TARGET_DIR=/tmp/old-target cargo build --release -p moonhop-cli)
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# Config keys that former binaries do not know (each takes its former behaviour by default).
NEWER_KEYS = ("integrator", "scan_rtol", "scan_refine_levels", "seed_tof_margin_days")


def build(exe: str, config: str, threads: int, extra_toml: str = "", old: bool = False) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        cfg = os.path.join(tmp, "config.toml")
        with open(config) as f, open(cfg, "w") as g:
            text = f.read()
            if old or extra_toml:
                # Binaries before these keys refuse them; the scalar run sets its own integrator.
                text = "\n".join(l for l in text.splitlines() if not l.strip().startswith(NEWER_KEYS))
            g.write(text + ("\n" + extra_toml + "\n" if extra_toml else ""))
        out = os.path.join(tmp, "out.parquet")
        cmd = ["/usr/bin/time", "-f", "TIME %e %M %U", exe, "build", "--config", cfg, "--out", out, "--threads",
               str(threads), "--force"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            sys.exit(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
        m = re.search(r"TIME ([0-9.]+) ([0-9]+) ([0-9.]+)", r.stderr)
        rows = re.search(r"([0-9]+) rows", r.stdout + r.stderr)
        res = {"wall_s": float(m.group(1)), "rss_mib": int(m.group(2)) / 1024, "user_s": float(m.group(3)),
               "rows": int(rows.group(1)) if rows else -1}
        fd, keep = tempfile.mkstemp(prefix="build_speed_", suffix=".parquet")
        os.close(fd)
        shutil.copy(out, keep)
        res["out"] = keep
        return res


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default=os.path.join(ROOT, "data", "default-build.toml"))
    ap.add_argument("--new-bin", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(
        os.path.expanduser("~"), ".cache", "moonhop-target")), "release", "moonhop"))
    ap.add_argument("--old-bin", help="the binary of a former commit (skipped when absent)")
    ap.add_argument("--old-config", help="the former binary's config when it differs from --config (e.g. the former "
                    "default: `git show COMMIT:data/default-build.toml > F`)")
    ap.add_argument("--no-scalar", action="store_true", help="skip this tree's scalar-integrator build")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--keep", help="copy the last new build's output here")
    ap.add_argument("--keep-old", help="copy the last old build's output here")
    a = ap.parse_args()
    runs = {"new": (a.new_bin, "")}
    if not a.no_scalar:
        runs["scalar"] = (a.new_bin, 'integrator = "scalar"')
    if a.old_bin:
        runs["old"] = (a.old_bin, "")
    times: dict[str, list[float]] = {k: [] for k in runs}
    users: dict[str, list[float]] = {k: [] for k in runs}
    last_new = None
    for rnd in range(a.rounds):
        order = list(runs) if rnd % 2 == 0 else list(reversed(runs))
        for k in order:
            exe, extra = runs[k]
            config = a.old_config if k == "old" and a.old_config else a.config
            r = build(exe, config, a.threads, extra, old=(k == "old"))
            times[k].append(r["wall_s"])
            users[k].append(r["user_s"])
            print(f"round {rnd} {k:6s}: {r['wall_s']:8.1f} s  user {r['user_s']:8.1f} s  peak RSS {r['rss_mib']:7.1f} MiB  {r['rows']} rows",
                  flush=True)
            if k == "new":
                if last_new:
                    os.remove(last_new)
                last_new = r["out"]
            else:
                if k == "old" and a.keep_old:
                    shutil.copy(r["out"], a.keep_old)
                os.remove(r["out"])
    med = {k: statistics.median(v) for k, v in times.items()}
    med_user = {k: statistics.median(v) for k, v in users.items()}
    print("median wall: " + ", ".join(f"{k} {v:.1f} s" for k, v in med.items()))
    print("median user CPU: " + ", ".join(f"{k} {v:.1f} s" for k, v in med_user.items()))
    for k in med:
        if k != "new":
            print(f"ratio {k} / new: wall {med[k] / med['new']:.2f}, user CPU {med_user[k] / med_user['new']:.2f}")
    if a.keep and last_new:
        shutil.copy(last_new, a.keep)
        print(f"kept {a.keep}")
    if last_new:
        os.remove(last_new)


if __name__ == "__main__":
    main()
