"""Propagation speed and accuracy of moonhop against peer integrators.

Run from the repository root:

    .venv/bin/python benches/compare_peers.py [--quick]

For the two benchmark transfers of scripts/reference/model.py (SPEC §7 peers):
(a) vinf 1.2 km/s, theta0 60 deg, departure 'o', 81 d, far from the Earth;
(b) vinf 1.2 km/s, theta0 60 deg, departure 'i', 79 d, perigee passes at ~11,000 km;
it measures, in one run and on one core each:

- heyoka (Taylor) at tol 1e-15 and 1e-12, with and without the variational equations (STM):
  repeated `propagate_until` from a fresh state, JIT compilation excluded;
- scipy `solve_ivp(method="DOP853")` at rtol 1e-12 and 1e-13 (per-component atol);
- moonhop through its Python API: `moonhop.propagate_final` called with length-1 arrays in
  a loop (includes the per-call Python/DataFrame overhead), on a batch of identical entries
  with `threads=1`, on the same batch with the default thread pool, and with `stm=True`.

For every configuration it prints propagations per second (median of several repeats),
the number of steps, and the final-position error against a heyoka tol-1e-15 reference
(km). moonhop's error is shown next to each peer's, so that the peer configuration of
matching accuracy can be read off; the ratio column is moonhop (single thread) / peer.

Then, in the same run, the Rust paths without Python in the way (the `throughput` binary of
benches/, built here with cargo): moonhop's scalar `final_state` and its batched
`batch::final_states` (SIMD lanes, one thread) at several rtol, interleaved round by round with
heyoka tol 1e-12 and 1e-15 so that load from other processes hits every configuration alike.
It prints the median rate of each configuration, the median of the per-round ratios
moonhop/heyoka, and the matched-accuracy ratio: the loosest batched rtol whose final-position
error is no larger than heyoka tol 1e-12's. `--cpu K` pins the whole run (and the binary) to
core K; `--all-isas` adds the batched path forced to AVX2 and to the portable loops (what
CPUs without AVX-512 run); `--same-run-only` skips the Python-API and scipy measurements.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(REPO, "scripts", "reference"))
import model as M  # noqa: E402

try:
    import heyoka as hy  # noqa: F401
    import heyoka_model as HM  # noqa: E402
    HAVE_HEYOKA = True
except ImportError as exc:  # pragma: no cover - heyoka is in the project venv
    print(f"heyoka not importable ({exc}); heyoka peers skipped")
    HAVE_HEYOKA = False


def bench(fn, n_inner, repeats):
    """Median rate (calls/s) of fn over `repeats` timed batches of `n_inner` calls."""
    fn()  # warm-up
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n_inner):
            fn()
        dt = time.perf_counter() - t0
        rates.append(n_inner / dt)
    return statistics.median(rates)


def calibrate(fn, target_s):
    """Number of calls of fn that takes about target_s seconds."""
    t0 = time.perf_counter()
    fn()
    dt = max(time.perf_counter() - t0, 1e-7)
    return max(1, int(target_s / dt))


def pos_err(state, ref):
    return float(math.hypot(state[0] - ref[0], state[1] - ref[1]))


class Row:
    def __init__(self, transfer, config, rate, steps, err, note=""):
        self.transfer, self.config, self.rate = transfer, config, rate
        self.steps, self.err, self.note = steps, err, note


def run_heyoka(name, tr, ref, rows, target_s, repeats):
    s0 = M.initial_state(tr["vinf_kms"], tr["theta0_deg"], tr["departure"], tr["lat_deg"])
    t1 = tr["tof_days"] * M.DAY
    for stm in (False, True):
        for tol in (1e-15, 1e-12):
            ta = HM.integrator(tol, stm)          # JIT compilation happens here, untimed
            eye = np.eye(4).ravel()

            def once(ta=ta):
                st = ta.state
                st[:4] = s0
                if stm:
                    st[4:] = eye
                ta.time = 0.0
                return ta.propagate_until(t1)

            res = once()
            steps = int(res[3])
            err = pos_err(ta.state, ref)
            n = calibrate(once, target_s)
            rate = bench(once, n, repeats)
            cfg = f"heyoka tol {tol:.0e}" + (" + STM" if stm else "")
            rows.append(Row(name, cfg, rate, steps, err))
            print(f"  {cfg:28s} {rate:12.1f} prop/s  steps {steps:5d}  err {err:.2e} km", flush=True)


def run_scipy(name, tr, ref, rows, repeats):
    for rtol in (1e-12, 1e-13):
        out = {}

        def once():
            out["r"] = M.propagate_final(**tr, rtol=rtol)

        rate = bench(once, 2, repeats)
        sf, miss, steps, nfev = out["r"]
        err = pos_err(sf, ref)
        cfg = f"scipy DOP853 rtol {rtol:.0e}"
        rows.append(Row(name, cfg, rate, steps, err, note=f"nfev {nfev}"))
        print(f"  {cfg:28s} {rate:12.1f} prop/s  steps {steps:5d}  err {err:.2e} km", flush=True)


def run_moonhop(moonhop, name, tr, ref, rows, target_s, repeats, batch):
    args = (tr["vinf_kms"], tr["theta0_deg"], tr["departure"])
    lat1 = np.array([tr["lat_deg"]])
    tof1 = np.array([tr["tof_days"]])
    latb = np.full(batch, tr["lat_deg"])
    tofb = np.full(batch, tr["tof_days"])

    def record(cfg, rate, df, per_call):
        x = float(df["x_km"][0])
        y = float(df["y_km"][0])
        steps = int(df["steps"][0]) if "steps" in df.columns else -1
        err = pos_err((x, y), ref)
        rows.append(Row(name, cfg, rate, steps, err, note=per_call))
        print(f"  {cfg:28s} {rate:12.1f} prop/s  steps {steps:5d}  err {err:.2e} km", flush=True)

    # (1) length-1 arrays in a loop
    try:
        def once():
            return moonhop.propagate_final(*args, lat1, tof1)

        df = once()
        n = calibrate(once, target_s)
        record("moonhop loop (n=1 calls)", bench(once, n, repeats), df, "per call")
    except Exception as exc:  # noqa: BLE001
        print(f"  moonhop loop: failed ({type(exc).__name__}: {exc})")

    # (2) batch, one thread; (3) batch, default threads
    for label, kw in (("moonhop batch threads=1", {"threads": 1}),
                      ("moonhop batch (all threads)", {})):
        try:
            def once_b(kw=kw):
                return moonhop.propagate_final(*args, latb, tofb, **kw)

            df = once_b()
            reps = max(3, repeats // 2)
            rate = bench(once_b, 1, reps) * batch
            record(f"{label}", rate, df, f"batch {batch}")
        except TypeError as exc:
            print(f"  {label}: keyword not supported ({exc})")
        except Exception as exc:  # noqa: BLE001
            print(f"  {label}: failed ({type(exc).__name__}: {exc})")

    # (2b) batch, one thread, tighter tolerances (for the matched-accuracy comparison)
    for rtol in (1e-13, 1e-14):
        label = f"moonhop batch threads=1 rtol {rtol:.0e}"
        try:
            def once_r(rtol=rtol):
                return moonhop.propagate_final(*args, latb, tofb, threads=1, rtol=rtol)

            df = once_r()
            rate = bench(once_r, 1, max(3, repeats // 2)) * batch
            record(label, rate, df, f"batch {batch}")
        except TypeError as exc:
            print(f"  {label}: keyword not supported ({exc})")
        except Exception as exc:  # noqa: BLE001
            print(f"  {label}: failed ({type(exc).__name__}: {exc})")

    # (4) with the STM
    for label, kw in (("moonhop STM threads=1", {"stm": True, "threads": 1}),
                      ("moonhop STM loop (n=1)", {"stm": True})):
        try:
            if "threads" in kw:
                def once_s(kw=kw):
                    return moonhop.propagate_final(*args, latb, tofb, **kw)
                df = once_s()
                rate = bench(once_s, 1, max(3, repeats // 2)) * batch
                record(label, rate, df, f"batch {batch}")
            else:
                def once_s(kw=kw):
                    return moonhop.propagate_final(*args, lat1, tof1, **kw)
                df = once_s()
                n = calibrate(once_s, target_s)
                record(label, bench(once_s, n, repeats), df, "per call")
        except TypeError as exc:
            print(f"  {label}: not supported ({exc})")
        except Exception as exc:  # noqa: BLE001
            print(f"  {label}: failed ({type(exc).__name__}: {exc})")


def moonhop_reference_row(rows, name, stm):
    """The moonhop row used for ratios: single-thread batch if present, else the loop."""
    prefs = (["moonhop STM threads=1", "moonhop STM loop (n=1)"] if stm else
             ["moonhop batch threads=1", "moonhop loop (n=1 calls)"])
    for p in prefs:
        for r in rows:
            if r.transfer == name and r.config == p:
                return r
    return None


def matched_row(rows, name, err):
    """Fastest single-thread, non-STM moonhop row at least as accurate as err."""
    best = None
    for r in rows:
        if (r.transfer == name and r.config.startswith("moonhop batch threads=1")
                and r.err <= err and (best is None or r.rate > best.rate)):
            best = r
    return best


# ---- same-run comparison of the Rust paths (scalar and batched) with heyoka ----

SAME_RUN_RTOLS = (1e-12, 5e-13, 3e-13, 2e-13, 1e-13)


def build_throughput_binary():
    """Builds benches/src/bin/throughput.rs (release) and returns its path."""
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(REPO, "target"))
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "moonhop-benches", "--bin", "throughput"],
                   cwd=REPO, check=True)
    return os.path.join(target, "release", "throughput")


def rust_sample(binary, transfer, mode, rtol, batch, target_s, isa="auto"):
    """One timed sample of the Rust path: the binary's JSON (props_per_s, steps, eci)."""
    cmd = [binary, "--transfer", transfer, "--mode", mode, "--rtol", repr(rtol), "--batch", str(batch),
           "--repeats", "1", "--target-s", str(target_s), "--isa", isa]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def available_isas(binary):
    """Instruction sets of the batched loops that this CPU runs, best first."""
    out = []
    for isa in ("avx512", "avx2", "portable"):
        r = subprocess.run([binary, "--isa", isa, "--repeats", "1", "--target-s", "0", "--batch", "1"],
                           capture_output=True, text=True)
        if r.returncode == 0:
            out.append(isa)
    return out


def same_run(binary, name, tr, ref, rounds, target_s, batch, extra_isas=()):
    """Interleaved rounds of heyoka (tol 1e-15, 1e-12) and moonhop scalar/batched; returns rows."""
    s0 = M.initial_state(tr["vinf_kms"], tr["theta0_deg"], tr["departure"], tr["lat_deg"])
    t1 = tr["tof_days"] * M.DAY
    configs = []  # (label, sampler) ; sampler() -> (rate, steps, err)

    def heyoka_sampler(tol):
        ta = HM.integrator(tol, False)

        def once():
            ta.state[:4] = s0
            ta.time = 0.0
            return ta.propagate_until(t1)

        res = once()
        steps, err = int(res[3]), pos_err(ta.state, ref)

        def sample():
            n = calibrate(once, target_s / 4)
            n = max(1, int(n * 4))
            t0 = time.perf_counter()
            for _ in range(n):
                once()
            return n / (time.perf_counter() - t0), steps, err
        return sample

    def rust_sampler(mode, rtol, isa="auto"):
        def sample():
            d = rust_sample(binary, name, mode, rtol, batch, target_s, isa)
            return d["props_per_s"], d["steps"], pos_err(d["eci"], ref)
        return sample

    if HAVE_HEYOKA:
        configs.append(("heyoka tol 1e-15", heyoka_sampler(1e-15)))
        configs.append(("heyoka tol 1e-12", heyoka_sampler(1e-12)))
    configs.append(("moonhop scalar rtol 1e-12", rust_sampler("scalar", 1e-12)))
    configs.append(("moonhop scalar rtol 1e-13", rust_sampler("scalar", 1e-13)))
    for rtol in SAME_RUN_RTOLS:
        configs.append((f"moonhop batched rtol {rtol:.0e}", rust_sampler("batch", rtol)))
    # The lesser instruction sets (CPUs without AVX-512, or non-x86): two tolerances each.
    for isa in extra_isas:
        for rtol in (1e-12, 2e-13):
            configs.append((f"moonhop batched [{isa}] rtol {rtol:.0e}", rust_sampler("batch", rtol, isa)))
    samples = {label: [] for label, _ in configs}
    info = {}
    for k in range(rounds):
        # Rotate the order every round so that no configuration always runs first or last.
        order = configs[k % len(configs):] + configs[:k % len(configs)]
        for label, sampler in order:
            rate, steps, err = sampler()
            samples[label].append(rate)
            info[label] = (steps, err)
        print(f"  round {k + 1}/{rounds} done", flush=True)
    rows = []
    for label, _ in configs:
        steps, err = info[label]
        med = statistics.median(samples[label])
        ratios = {}
        for peer in ("heyoka tol 1e-12", "heyoka tol 1e-15"):
            if peer in samples and label.startswith("moonhop"):
                ratios[peer] = statistics.median(a / b for a, b in zip(samples[label], samples[peer]))
        rows.append(dict(transfer=name, config=label, rate=med, steps=steps, err=err, ratios=ratios,
                         samples=samples[label]))
    return rows


def print_same_run(rows, rounds, batch):
    print(f"\n## Same run, one core: heyoka scalar vs moonhop Rust paths "
          f"(median of {rounds} interleaved rounds; batched = {batch} propagations per call)\n")
    print("| transfer | configuration | prop/s (median) | steps | final-position error (km) "
          "| moonhop / heyoka 1e-12 | moonhop / heyoka 1e-15 |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for r in rows:
        q12 = r["ratios"].get("heyoka tol 1e-12")
        q15 = r["ratios"].get("heyoka tol 1e-15")
        print(f"| ({r['transfer']}) | {r['config']} | {r['rate']:,.0f} | {r['steps']} | {r['err']:.1e} "
              f"| {'' if q12 is None else f'{q12:.2f}'} | {'' if q15 is None else f'{q15:.2f}'} |")
    print()
    for name in dict.fromkeys(r["transfer"] for r in rows):
        peer = next((r for r in rows if r["transfer"] == name and r["config"] == "heyoka tol 1e-12"), None)
        if peer is None:
            continue
        ok = [r for r in rows if r["transfer"] == name and r["config"].startswith("moonhop batched rtol")
              and r["err"] <= peer["err"]]
        if not ok:
            print(f"({name}) matched accuracy: no batched rtol reaches heyoka tol 1e-12's error "
                  f"{peer['err']:.1e} km")
            continue
        # The loosest rtol that is accurate enough (fewest steps): not the fastest noisy median.
        best = min(ok, key=lambda r: r["steps"])
        q = best["ratios"]["heyoka tol 1e-12"]
        verdict = "meets" if q >= 2.0 else "does NOT meet"
        print(f"({name}) matched accuracy: {best['config']} (error {best['err']:.1e} km <= heyoka tol 1e-12's "
              f"{peer['err']:.1e} km): {best['rate']:,.0f} vs {peer['rate']:,.0f} prop/s, ratio {q:.2f} "
              f"-> {verdict} the 2x target")


def main(argv=None):
    ap = argparse.ArgumentParser(description="moonhop vs heyoka vs scipy propagation benchmark")
    ap.add_argument("--quick", action="store_true", help="shorter timings (smoke test)")
    ap.add_argument("--batch", type=int, default=1000, help="batch size for moonhop batch runs")
    ap.add_argument("--rust-batch", type=int, default=64,
                    help="propagations per call of the batched Rust path (same-run section)")
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds of the same-run section")
    ap.add_argument("--cpu", type=int, default=None, help="pin the run (and its subprocesses) to this core")
    ap.add_argument("--all-isas", action="store_true",
                    help="also measure the batched path with the lesser instruction sets (AVX2, portable)")
    ap.add_argument("--same-run-only", action="store_true",
                    help="only the same-run heyoka vs Rust comparison (skip Python API and scipy)")
    args = ap.parse_args(argv)
    if args.cpu is not None:
        os.sched_setaffinity(0, {args.cpu})
        print(f"pinned to core {args.cpu}")
    target_s = 0.05 if args.quick else 0.3
    repeats = 3 if args.quick else 7
    scipy_repeats = 1 if args.quick else 3
    batch = 100 if args.quick else args.batch

    try:
        import moonhop
        mh_version = getattr(moonhop, "__version__", "?")
        print(f"moonhop {mh_version} from {os.path.dirname(moonhop.__file__)}")
    except Exception as exc:  # noqa: BLE001
        moonhop = None
        print(f"moonhop NOT importable ({type(exc).__name__}: {exc}); reporting peers only")

    import scipy
    print(f"numpy {np.__version__}, scipy {scipy.__version__}"
          + (f", heyoka {hy.__version__}" if HAVE_HEYOKA else "")
          + f", cpus {os.cpu_count()}")

    binary = build_throughput_binary()
    isas = available_isas(binary)
    extra_isas = isas[1:] if args.all_isas else []
    print(f"batched loops: {isas[0] if isas else '?'} (auto)"
          + (f"; also measured: {', '.join(extra_isas)}" if extra_isas else ""))
    rounds = 3 if args.quick else args.rounds
    same_rows = []
    rows: list[Row] = []
    for name, tr in M.TRANSFERS.items():
        print(f"\ntransfer ({name}): vinf {tr['vinf_kms']} km/s, theta0 {tr['theta0_deg']} deg, "
              f"departure {tr['departure']}, lat {tr['lat_deg']} deg, TOF {tr['tof_days']} d")
        if HAVE_HEYOKA:
            ref, miss, _ = HM.propagate_final(**tr, tol=1e-15)
            print(f"  reference: heyoka tol 1e-15, miss {miss:.2e} km")
        else:
            ref, miss, _, _ = M.propagate_final(**tr, rtol=1e-13)
            print(f"  reference: scipy DOP853 rtol 1e-13 (heyoka missing), miss {miss:.2e} km")
        same_rows += same_run(binary, name, tr, ref, rounds, target_s, args.rust_batch, extra_isas)
        if args.same_run_only:
            continue
        if HAVE_HEYOKA:
            run_heyoka(name, tr, ref, rows, target_s, repeats)
        run_scipy(name, tr, ref, rows, scipy_repeats)
        if moonhop is not None:
            run_moonhop(moonhop, name, tr, ref, rows, target_s, repeats, batch)

    print_same_run(same_rows, rounds, args.rust_batch)
    if args.same_run_only:
        return

    # ---- summary table ----
    print("\n| transfer | configuration | prop/s (median) | steps | final-position error (km) "
          "| moonhop error (km) | moonhop/peer | moonhop/peer, matched accuracy |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        is_mh = r.config.startswith("moonhop")
        mh = None if is_mh else moonhop_reference_row(rows, r.transfer, "STM" in r.config)
        ratio = f"{mh.rate / r.rate:.2f}" if mh is not None and r.rate > 0 else "–"
        mh_err = f"{mh.err:.1e}" if mh is not None else "–"
        steps = str(r.steps) if r.steps >= 0 else "?"
        matched = "–"
        if not is_mh and "STM" not in r.config:
            mr = matched_row(rows, r.transfer, r.err)
            if mr is not None:
                cfg = mr.config.replace("moonhop batch threads=1", "").strip() or "default rtol"
                matched = f"{mr.rate / r.rate:.2f} ({cfg}, {mr.err:.1e} km)"
        print(f"| ({r.transfer}) | {r.config}{' (' + r.note + ')' if is_mh and r.note else ''} "
              f"| {r.rate:,.0f} | {steps} | {r.err:.1e} | {mh_err if not is_mh else ''} | {ratio} "
              f"| {matched} |")
    if moonhop is None:
        print("\nmoonhop was not importable: peers only.")
    else:
        print("\nmoonhop/peer uses moonhop's single-thread batch at its default rtol (STM rows: "
              "STM batch) where the `threads` keyword exists, else its per-call loop. The matched-"
              "accuracy column uses the fastest single-thread moonhop tolerance whose final-position "
              "error is no larger than the peer's ('–': none is).")


if __name__ == "__main__":
    main()
