"""Brute-force search of Moon-to-Moon transfers with scipy only (no moonhop code).

For one v-infinity level and one solar phase theta0, and both departure subscripts:

1. Scan: every latitude of a fine grid (default 0.05 deg over [-90, 90]) is propagated with
   DOP853 (rtol 1e-10, dense output) to TMAX + 1 d. The distance to the Moon is sampled every
   0.05 d; each sampled local minimum is refined on the dense output (root of the radial rate
   (r - rM).(v - vM)), and the signed impact parameter
   b = [(r - rM) x (v - vM)]_z / |v - vM| is recorded there (|b| is the miss distance).
2. Candidates: closest approaches of neighbouring latitudes are matched by time, both ways
   (nearest in time from each side); a sign change of b between matched approaches is a
   bracket. Approaches already within 50,000 km of the Moon are candidates too (only where
   the distance is a local minimum along the latitude grid, to avoid running the corrector
   dozens of times for the same window).
3. Refine: a bracket is first narrowed by bisection on b in latitude (rtol 1e-11) until
   |b| < 200 km; then every candidate goes through a damped Newton iteration on (lat, TOF)
   with residual r(TOF) - rM(TOF) (2x2; d/dTOF analytic, d/dlat by central differences)
   with DOP853 at rtol 1e-13. Accepted: miss < 1e-3 km, 1 d <= TOF <= TMAX.
4. Duplicates (same lat to 1e-6 deg and TOF to 1e-6 d) are removed; the perigee of each
   solution is computed from the rtol-1e-13 dense solution and solutions with perigee below
   R_earth + 100 km are flagged (they pass through the Earth: the model has a point Earth).

A scan propagation stops if the trajectory passes within 1 km of the Earth's centre (the point
mass is singular there); later closest approaches of that latitude are not used. A Newton trial
whose propagation fails at such a pass is rejected like a step that does not reduce the miss.

The scan and the refinement are checkpointed in a cache directory (default
/tmp/bruteforce_cache/) so that an interrupted run resumes where it stopped.

Usage:
    python scripts/reference/brute_force_scan.py            # full run, writes the CSV + README
    python scripts/reference/brute_force_scan.py --quick    # a few latitudes, for testing
"""

from __future__ import annotations

import argparse
import datetime as _dt
import hashlib
import json
import math
import os
import platform
import sys
import time

import numpy as np
import scipy
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize_scalar

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import model as M  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# ---------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------
VINF = 1.2            # km/s
THETA0 = 60.0         # deg
TMAX_D = 120.0        # longest TOF wanted (d)
T_SCAN_D = TMAX_D + 1.0
LAT_STEP = 0.05       # deg
SAMPLE_D = 0.05       # d, sampling of the distance to the Moon
RTOL_SCAN = 1e-10
RTOL_BISECT = 1e-11
RTOL_FINE = 1e-13
R_COLLIDE = 1.0       # km: a scan propagation stops if |r| drops below this (point-Earth singularity)
NEAR_KM = 50000.0     # closest approaches already this near are candidates
MATCH_DT_D = 5.0      # max time difference (d) for matching closest approaches of neighbours
T_MIN_D = 1.0         # ignore closest approaches before this (the departure itself)
B_SWITCH_KM = 200.0   # bisection hands over to Newton below this |b|
ACCEPT_KM = 1e-3
NEWTON_TOL_KM = 1e-5
DLAT_FD = 1e-6        # deg, central-difference step for d/dlat
PERIGEE_FLAG_KM = M.R_EARTH + 100.0
CHUNK = 100           # latitudes per scan checkpoint file
DAY = M.DAY


def _collide(t, s):
    return s[0] * s[0] + s[1] * s[1] - R_COLLIDE * R_COLLIDE


_collide.terminal = True
_collide.direction = -1


# ---------------------------------------------------------------------------
# Scan of one latitude
# ---------------------------------------------------------------------------
def rel_state(sol, t):
    """Spacecraft state minus Moon state at time(s) t (s); shape (4,) or (4, n)."""
    y = sol.sol(t)
    m = M.moon_state(THETA0, t)
    return y - (m.T if np.ndim(t) else m)


def closest_approaches(sol, t_end_s, t_start_s=T_MIN_D * DAY):
    """Local minima in time of |r - rM| on the dense solution: list of (t_s, d_km, b_km, vrel)."""
    tt = np.arange(0.0, t_end_s + 1.0, SAMPLE_D * DAY)
    tt = tt[tt <= t_end_s]
    rel = rel_state(sol, tt)
    d = np.hypot(rel[0], rel[1])
    g = rel[0] * rel[2] + rel[1] * rel[3]   # d/dt of |r - rM|^2 / 2
    out = []
    idx = np.nonzero((d[1:-1] <= d[:-2]) & (d[1:-1] < d[2:]))[0] + 1
    for i in idx:
        if tt[i + 1] < t_start_s:
            continue
        ta, tb = tt[i - 1], tt[i + 1]
        if g[i - 1] < 0.0 < g[i + 1]:
            # the root of g in [ta, tb] nearest to the sampled minimum
            if g[i] < 0.0:
                ta = tt[i]
            elif g[i] > 0.0:
                tb = tt[i]
            else:
                ta = tb = tt[i]
            if ta == tb:
                tm = ta
            else:
                tm = brentq(lambda t: float(np.dot(rel_state(sol, t)[:2], rel_state(sol, t)[2:])),
                            ta, tb, xtol=1e-3, rtol=1e-14)
        else:
            res = minimize_scalar(lambda t: float(np.hypot(*rel_state(sol, t)[:2])),
                                  bounds=(ta, tb), method="bounded", options={"xatol": 1e-3})
            tm = float(res.x)
        if tm < t_start_s:
            continue
        rl = rel_state(sol, tm)
        vr = math.hypot(rl[2], rl[3])
        b = (rl[0] * rl[3] - rl[1] * rl[2]) / vr
        out.append((float(tm), float(math.hypot(rl[0], rl[1])), float(b), float(vr)))
    return out


def propagate_lat(dep, lat, t_end_s, rtol):
    s0 = M.initial_state(VINF, THETA0, dep, lat)
    sol = solve_ivp(M.rhs, (0.0, t_end_s), s0, method="DOP853", rtol=rtol,
                    atol=M.atol_array(rtol), dense_output=True, events=_collide)
    # status -1 (step size underflow at a pass through the Earth's centre) is treated like a
    # collision: the solution up to that point is kept
    return sol


def scan_latitude(dep, lat):
    sol = propagate_lat(dep, lat, T_SCAN_D * DAY, RTOL_SCAN)
    t_end = float(sol.t[-1])
    collided = bool(sol.status != 0)
    ca = closest_approaches(sol, t_end)
    rmin = float(np.min(np.hypot(sol.y[0], sol.y[1])[1:])) if sol.t.size > 1 else M.A_MOON
    return {"lat": float(lat), "t_end_d": t_end / DAY, "collided": collided, "r_collide_km": R_COLLIDE,
            "steps": int(sol.t.size - 1), "rmin_steps_km": rmin,
            "ca": [[t / DAY, d, b, v] for (t, d, b, v) in ca]}


def lat_grid(step=LAT_STEP, lo=-90.0, hi=90.0, offset=0.0):
    """lo + offset + k step for k = 0, 1, ... while <= hi."""
    n = int(math.floor((hi - lo - offset) / step + 1e-9))
    return np.round(lo + offset + step * np.arange(n + 1), 10)


def run_scan(dep, lats, cache_dir):
    records = []
    nchunks = (len(lats) + CHUNK - 1) // CHUNK
    t0 = time.time()
    for k in range(nchunks):
        part = lats[k * CHUNK:(k + 1) * CHUNK]
        fn = os.path.join(cache_dir, f"scan_{dep}_{part[0]:+09.4f}_{part[-1]:+09.4f}_{len(part)}.json")
        if os.path.exists(fn):
            with open(fn) as f:
                recs = json.load(f)
            # latitudes stopped by a larger collision radius in an earlier run are redone
            redo = [i for i, r in enumerate(recs)
                    if r["collided"] and r.get("r_collide_km", 100.0) > R_COLLIDE]
            if redo:
                for i in redo:
                    recs[i] = scan_latitude(dep, recs[i]["lat"])
                tmp = fn + ".tmp"
                with open(tmp, "w") as f:
                    json.dump(recs, f)
                os.replace(tmp, fn)
        else:
            recs = [scan_latitude(dep, float(lat)) for lat in part]
            tmp = fn + ".tmp"
            with open(tmp, "w") as f:
                json.dump(recs, f)
            os.replace(tmp, fn)
        records.extend(recs)
        el = time.time() - t0
        print(f"[scan {dep}] chunk {k + 1}/{nchunks} lat {part[0]:.2f}..{part[-1]:.2f} "
              f"({el:.0f} s elapsed)", flush=True)
    return records


# ---------------------------------------------------------------------------
# Candidates
# ---------------------------------------------------------------------------
def _nearest(ts, t):
    if len(ts) == 0:
        return -1
    return int(np.argmin(np.abs(ts - t)))


def match_pairs(ca1, ca2):
    """Index pairs (i, j) of closest approaches matched by time, both ways."""
    t1 = np.array([c[0] for c in ca1])
    t2 = np.array([c[0] for c in ca2])
    pairs = set()
    for i, t in enumerate(t1):
        j = _nearest(t2, t)
        if j >= 0 and abs(t2[j] - t) <= MATCH_DT_D:
            pairs.add((i, j))
    for j, t in enumerate(t2):
        i = _nearest(t1, t)
        if i >= 0 and abs(t1[i] - t) <= MATCH_DT_D:
            pairs.add((i, j))
    return sorted(pairs)


def find_candidates(records):
    """Brackets (sign changes of b) and near approaches; returns a list of dicts."""
    cands = []
    n = len(records)
    # matched neighbours of each approach, for the local-minimum test of near approaches
    nb = [[[] for _ in rec["ca"]] for rec in records]
    for k in range(n - 1):
        ca1, ca2 = records[k]["ca"], records[k + 1]["ca"]
        for i, j in match_pairs(ca1, ca2):
            nb[k][i].append(ca2[j][1])
            nb[k + 1][j].append(ca1[i][1])
            b1, b2 = ca1[i][2], ca2[j][2]
            if b1 == 0.0 or b2 == 0.0 or (b1 > 0.0) != (b2 > 0.0):
                cands.append({"kind": "bracket",
                              "lat_a": records[k]["lat"], "t_a": ca1[i][0], "b_a": b1,
                              "lat_b": records[k + 1]["lat"], "t_b": ca2[j][0], "b_b": b2})
    for k, rec in enumerate(records):
        for i, c in enumerate(rec["ca"]):
            if c[1] < NEAR_KM and c[0] <= TMAX_D + 0.5:
                ds = nb[k][i]
                # keep it unless a matched neighbour on each side is nearer still
                if len(ds) < 2 or all(c[1] <= d for d in ds):
                    cands.append({"kind": "near", "lat": rec["lat"], "t": c[0], "d": c[1]})
    return cands


def cand_key(dep, c):
    if c["kind"] == "bracket":
        return f"{dep}|B|{c['lat_a']:.4f}|{c['t_a']:.6f}|{c['lat_b']:.4f}|{c['t_b']:.6f}"
    return f"{dep}|N|{c['lat']:.4f}|{c['t']:.6f}"


# ---------------------------------------------------------------------------
# Refinement
# ---------------------------------------------------------------------------
def bisect_bracket(dep, c, log):
    """Narrow a b-sign-change bracket in latitude; returns (lat, t_d) or None."""
    la, ta, ba = c["lat_a"], c["t_a"], c["b_a"]
    lb, tb, bb = c["lat_b"], c["t_b"], c["b_b"]
    for it in range(60):
        if min(abs(ba), abs(bb)) < B_SWITCH_KM:
            return (la, ta) if abs(ba) <= abs(bb) else (lb, tb)
        if abs(lb - la) < 1e-11:
            log(f"    bracket collapsed at lat {la:.10f} with |b| = {min(abs(ba), abs(bb)):.1f} km "
                f"(discontinuity)")
            return None
        # regula falsi on b with a bisection safeguard
        w = ba / (ba - bb)
        w = min(max(w, 0.1), 0.9) if it % 3 != 2 else 0.5
        lm = la + w * (lb - la)
        tguess = ta + w * (tb - ta)
        t_end = min(max(ta, tb) + MATCH_DT_D, T_SCAN_D) * DAY
        sol = propagate_lat(dep, lm, t_end, RTOL_BISECT)
        ca = closest_approaches(sol, float(sol.t[-1]))
        if not ca:
            log(f"    no closest approach at lat {lm:.8f}")
            return None
        tcs = np.array([x[0] * 1.0 for x in ca]) / DAY
        j = _nearest(tcs, tguess)
        if abs(tcs[j] - tguess) > MATCH_DT_D:
            log(f"    lost the closest approach at lat {lm:.8f}")
            return None
        tm, bm = float(tcs[j]), ca[j][2]
        if (bm > 0.0) == (ba > 0.0):
            la, ta, ba = lm, tm, bm
        else:
            lb, tb, bb = lm, tm, bm
    return (la, ta) if abs(ba) <= abs(bb) else (lb, tb)


def residual(dep, lat, tof_d, rtol=RTOL_FINE):
    """F = r(TOF) - rM(TOF) (km) and d F/d TOF = v - vM (km/s)."""
    s0 = M.initial_state(VINF, THETA0, dep, lat)
    t1 = tof_d * DAY
    sol = M.propagate_state(s0, 0.0, t1, rtol=rtol)
    y = sol.y[:, -1]
    m = M.moon_state(THETA0, t1)
    return y[:2] - m[:2], y[2:] - m[2:]


def newton(dep, lat, tof_d, log, max_iter=40):
    """Damped Newton on (lat [deg], TOF [d]); returns (lat, tof_d, miss_km, iterations) or None.

    A propagation that fails (a pass through the Earth's centre to within round-off) rejects
    a trial step, or the candidate if it happens at the start or in the finite differences.
    """
    try:
        F, dFdt = residual(dep, lat, tof_d)
    except RuntimeError as exc:
        log(f"    propagation failed at the start: {exc}")
        return None
    nF = float(np.hypot(*F))
    for it in range(max_iter):
        if nF < NEWTON_TOL_KM:
            return lat, tof_d, nF, it
        try:
            Fp, _ = residual(dep, lat + DLAT_FD, tof_d)
            Fm, _ = residual(dep, lat - DLAT_FD, tof_d)
        except RuntimeError as exc:
            log(f"    propagation failed in the Jacobian: {exc}")
            return (lat, tof_d, nF, it) if nF < ACCEPT_KM else None
        J = np.column_stack([(Fp - Fm) / (2.0 * DLAT_FD), dFdt * DAY])   # per deg, per day
        try:
            dx = -np.linalg.solve(J, F)
        except np.linalg.LinAlgError:
            log("    singular Jacobian")
            return None
        # limit the step: the windows are narrow
        scale = max(1.0, abs(dx[0]) / 0.5, abs(dx[1]) / 5.0)
        dx = dx / scale
        lam = 1.0
        ok = False
        for _ in range(12):
            ln, tn = lat + lam * dx[0], tof_d + lam * dx[1]
            if abs(ln) > 90.0 or tn < 0.5 or tn > T_SCAN_D + 5.0:
                lam *= 0.5
                continue
            try:
                Fn, dFdtn = residual(dep, ln, tn)
            except RuntimeError:
                lam *= 0.5
                continue
            nFn = float(np.hypot(*Fn))
            if nFn < nF or nFn < NEWTON_TOL_KM:
                ok = True
                break
            lam *= 0.5
        if not ok:
            log(f"    Newton stalled at lat {lat:.9f} tof {tof_d:.6f} miss {nF:.3e} km")
            return (lat, tof_d, nF, it) if nF < ACCEPT_KM else None
        lat, tof_d, F, dFdt, nF = ln, tn, Fn, dFdtn, nFn
    return (lat, tof_d, nF, max_iter) if nF < ACCEPT_KM else None


def refine_candidate(dep, c, log):
    if c["kind"] == "bracket":
        start = bisect_bracket(dep, c, log)
        if start is None:
            return None
    else:
        start = (c["lat"], c["t"])
    return newton(dep, start[0], start[1], log)


# ---------------------------------------------------------------------------
# Solution properties
# ---------------------------------------------------------------------------
def solution_properties(dep, lat, tof_d):
    sol = M.propagate_dense(VINF, THETA0, dep, lat, tof_d, rtol=RTOL_FINE)
    # perigee: minima of |r| from the step points plus 16 dense samples per step, refined on r.v = 0
    ts = sol.t
    tt = np.unique(np.concatenate([ts, (ts[:-1, None] + np.diff(ts)[:, None]
                                        * np.linspace(0, 1, 17)[None, 1:-1]).ravel()]))
    y = sol.sol(tt)
    r = np.hypot(y[0], y[1])
    rv = y[0] * y[2] + y[1] * y[3]
    rp = float(r[1:].min())
    for i in range(len(tt) - 1):
        if rv[i] < 0.0 <= rv[i + 1]:
            tm = brentq(lambda t: float(sol.sol(t)[0] * sol.sol(t)[2] + sol.sol(t)[1] * sol.sol(t)[3]),
                        tt[i], tt[i + 1], xtol=1e-6, rtol=1e-15)
            yy = sol.sol(tm)
            rp = min(rp, float(math.hypot(yy[0], yy[1])))
    yf = sol.y[:, -1]
    m = M.moon_state(THETA0, tof_d * DAY)
    miss = float(math.hypot(yf[0] - m[0], yf[1] - m[1]))
    vinf_f = yf[2:] - m[2:]
    rhat = m[:2] / np.linalg.norm(m[:2])
    arrival = "i" if float(np.dot(vinf_f, rhat)) < 0.0 else "o"
    return {"miss_km": miss, "perigee_km": rp, "arrival": arrival,
            "vinf_f_kms": float(np.linalg.norm(vinf_f)), "steps": int(sol.t.size - 1)}


# ---------------------------------------------------------------------------
# Driver
# ---------------------------------------------------------------------------
def main(argv=None):
    global VINF, THETA0, TMAX_D, T_SCAN_D, RTOL_SCAN
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="scan a few latitudes only (test)")
    ap.add_argument("--lat-min", type=float, default=-90.0)
    ap.add_argument("--lat-max", type=float, default=90.0)
    ap.add_argument("--lat-offset", type=float, default=0.0,
                    help="shift of the latitude grid (deg), for a verification scan")
    ap.add_argument("--departures", default="io")
    ap.add_argument("--vinf", type=float, default=VINF, help="v-infinity at departure (km/s)")
    ap.add_argument("--theta0", type=float, default=THETA0, help="solar phase at departure (deg)")
    ap.add_argument("--tmax", type=float, default=TMAX_D, help="longest TOF wanted (d)")
    ap.add_argument("--rtol-scan", type=float, default=RTOL_SCAN,
                    help="rtol of the scan propagations (the refinement stays at 1e-13)")
    ap.add_argument("--cache-dir", default="/tmp/bruteforce_cache")
    ap.add_argument("--out", default=os.path.join(REPO, "data", "reference",
                                                  "bruteforce_vinf1.2_theta60.csv"))
    args = ap.parse_args(argv)
    VINF, THETA0, TMAX_D, RTOL_SCAN = args.vinf, args.theta0, args.tmax, args.rtol_scan
    T_SCAN_D = TMAX_D + 1.0
    t_start = time.time()
    cpu_start = time.process_time()
    if args.quick:
        args.lat_min, args.lat_max = -34.0, -32.0
        args.cache_dir = args.cache_dir.rstrip("/") + "_quick"
        args.out = os.path.join(args.cache_dir, "bruteforce_quick.csv")
    os.makedirs(args.cache_dir, exist_ok=True)
    lats = lat_grid(LAT_STEP, args.lat_min, args.lat_max, args.lat_offset)
    logf = open(os.path.join(args.cache_dir, "log.txt"), "a")

    def log(msg):
        print(msg, flush=True)
        logf.write(msg + "\n")
        logf.flush()

    log(f"=== run started {_dt.datetime.now().isoformat(timespec='seconds')} "
        f"vinf {VINF} theta0 {THETA0} tmax {TMAX_D} rtol_scan {RTOL_SCAN} lat [{args.lat_min}, {args.lat_max}] step {LAT_STEP} "
        f"offset {args.lat_offset} ({len(lats)} latitudes)")
    solutions = []
    stats = {}
    for dep in args.departures:
        records = run_scan(dep, lats, args.cache_dir)
        ncoll = sum(r["collided"] for r in records)
        cands = find_candidates(records)
        nbr = sum(c["kind"] == "bracket" for c in cands)
        log(f"[{dep}] scan: {len(records)} latitudes, {ncoll} stopped at |r| < {R_COLLIDE} km, "
            f"{nbr} brackets, {len(cands) - nbr} near approaches")
        # refinement with a per-departure cache of candidate results
        cfn = os.path.join(args.cache_dir, f"refine_{dep}.jsonl")
        done = {}
        if os.path.exists(cfn):
            with open(cfn) as f:
                for line in f:
                    if line.strip():
                        e = json.loads(line)
                        done[e["key"]] = e["result"]
        t0 = time.time()
        with open(cfn, "a") as cf:
            for ic, c in enumerate(cands):
                key = cand_key(dep, c)
                if key not in done:
                    res = refine_candidate(dep, c, log)
                    done[key] = list(res) if res is not None else None
                    cf.write(json.dumps({"key": key, "cand": c, "result": done[key]}) + "\n")
                    cf.flush()
                    r = done[key]
                    log(f"[refine {dep}] {ic + 1}/{len(cands)} {key} -> "
                        + (f"lat {r[0]:.9f} tof {r[1]:.9f} miss {r[2]:.2e}" if r else "none")
                        + f" ({time.time() - t0:.0f} s)")
        # accepted and deduplicated
        sols = []
        for c in cands:   # only this run's candidates (the cache may hold others)
            r = done[cand_key(dep, c)]
            if r is None:
                continue
            lat, tof, miss, _ = r
            if miss >= ACCEPT_KM or not (T_MIN_D <= tof <= TMAX_D):
                continue
            if any(abs(lat - s[0]) < 1e-6 and abs(tof - s[1]) < 1e-6 for s in sols):
                continue
            sols.append((lat, tof))
        sols.sort(key=lambda s: (s[1], s[0]))
        nflag = 0
        for lat, tof in sols:
            p = solution_properties(dep, lat, tof)
            p.update(departure=dep, lat0_deg=lat, tof_days=tof)
            nflag += p["perigee_km"] < PERIGEE_FLAG_KM
            solutions.append(p)
        stats[dep] = {"latitudes": len(records), "collided": ncoll, "brackets": nbr,
                      "near": len(cands) - nbr, "solutions": len(sols), "earth_flagged": nflag}
        log(f"[{dep}] {len(sols)} transfers ({nflag} with perigee < {PERIGEE_FLAG_KM:.3f} km)")

    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    cols = ["departure", "lat0_deg", "tof_days", "miss_km", "perigee_km", "arrival", "vinf_f_kms"]
    with open(args.out, "w") as f:
        f.write(",".join(cols) + "\n")
        for p in solutions:
            f.write(f"{p['departure']},{p['lat0_deg']:.12f},{p['tof_days']:.12f},"
                    f"{p['miss_km']:.3e},{p['perigee_km']:.3f},{p['arrival']},"
                    f"{p['vinf_f_kms']:.9f}\n")
    with open(args.out, "rb") as f:
        sha = hashlib.sha256(f.read()).hexdigest()
    wall = time.time() - t_start
    cpu = time.process_time() - cpu_start
    log(f"wrote {args.out} ({len(solutions)} rows, sha256 {sha}); "
        f"this invocation: {wall:.0f} s wall, {cpu:.0f} s CPU")
    summary = {"stats": stats, "sha256": sha, "out": args.out, "wall_s": wall, "cpu_s": cpu,
               "argv": sys.argv, "numpy": np.__version__, "scipy": scipy.__version__,
               "python": platform.python_version(),
               "date": _dt.datetime.now().isoformat(timespec="seconds")}
    with open(os.path.join(args.cache_dir, "summary.json"), "w") as f:
        json.dump(summary, f, indent=1)
    return summary


if __name__ == "__main__":
    main()
