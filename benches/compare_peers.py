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
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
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


def main(argv=None):
    ap = argparse.ArgumentParser(description="moonhop vs heyoka vs scipy propagation benchmark")
    ap.add_argument("--quick", action="store_true", help="shorter timings (smoke test)")
    ap.add_argument("--batch", type=int, default=1000, help="batch size for moonhop batch runs")
    args = ap.parse_args(argv)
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
        if HAVE_HEYOKA:
            run_heyoka(name, tr, ref, rows, target_s, repeats)
        run_scipy(name, tr, ref, rows, scipy_repeats)
        if moonhop is not None:
            run_moonhop(moonhop, name, tr, ref, rows, target_s, repeats, batch)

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
