#!/usr/bin/env python3
"""The small low-thrust problem solved with scipy SLSQP over the same transcription (no moonhop code).

The problem (the same as `shoot::lowthrust`'s test `val_scipy_slsqp_small_problem`): LunaH-Map
(0.65 mN, Isp 1,200 s, 14 kg, 1.5 kg of propellant; its engine not switched by the shadows) from
the start of the reference arc `icrf_moon_distance` (`data/reference/thrust/thrust_scipy.csv`,
at the Moon's distance 60 deg ahead of it, TDB 722,000,000 s), three segments held in ICRF:
thrust arc, coast, thrust arc. The target is the geocentric state (r, v) where a known control
flies: arcs of 1.5 d at throttles 0.8 along (0.3, -0.5, 0.8) and 0.7 along (-0.2, 0.9, 0.1),
a coast of 1 d between them.

The transcription: unknowns the node states and masses x_1 .. x_3 (x_0 the start), each arc's
control u (3, ICRF) and throttle bound sigma, each segment's duration T (arcs 0.5-2.5 d, the
coast 0.5-2 d); equalities: each segment flown from its node (at t_k = t0 + sum of the earlier
durations) meets the next node (position km, velocity times 1e5 s, mass times 1e4 km/kg) and the
last node's (r, v) is the target; inequalities |u| <= sigma <= 1, the masses between the dry and
the wet mass. Objective: the propellant's surrogate (F / c) sum sigma_k T_k, which is the
propellant at the solution (sigma = |u|, no shadow). First guess: no thrust, durations 1.2,
1.4, 1.4 d, the nodes where that guess flies.

Dynamics written here: the SPEC section 8 force (Earth, Moon and Sun point masses at their
DE421 positions from `jplephem`, the indirect terms, DE421's GM values: `thrust_scipy.py`'s
`gravity`) plus the thrust (F / m) u (km/s^2 after the factor 1e-3) and the mass flow
-F |u| / (Isp g0), flown by scipy `solve_ivp(method="DOP853")` at rtol 1e-12. The constraints'
Jacobian is central differences of each segment's flight in its start state, control, duration
and start epoch. SLSQP runs in the unknowns divided by their scales.

With `--single-shooting` the nodes are eliminated (flown from the controls): SLSQP over the
controls, throttle bounds and durations alone, the rows the end's (r, v) less the target and
the end's mass above the dry mass; the same optimisation problem. That is how the committed
reference was made: over the multiple-shooting transcription SLSQP drifted away from
feasibility while its objective fell (rows of 245 km after 173 iterations with the objective
in kg and mass rows weighted 100 km/kg; of 839 km after 86 with the objective in g and 1e4
km/kg) and was stopped.

Writes `data/reference/lowthrust/small_slsqp.json` (see `data/reference/lowthrust/README.md`).

    .venv/bin/python scripts/reference/lowthrust_slsqp.py --single-shooting
"""

import argparse
import csv
import json
import math
import os
import platform
import sys
import time

import numpy as np
import scipy
from scipy.integrate import solve_ivp
from scipy.optimize import minimize

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from thrust_scipy import G0_M_S2, Kernel, gravity  # noqa: E402

DAY_S = 86400.0
RTOL = 1e-12
ATOL = np.array([1e-6] * 3 + [1e-12] * 3 + [1e-9])
VEL_ROW_S = 1e5
MASS_ROW_KM_PER_KG = 1e4
# Scales of the unknowns (SLSQP works in the unknowns divided by them).
POS_SCALE_KM, VEL_SCALE_KMS, MASS_SCALE_KG, CONTROL_SCALE, DURATION_SCALE_S = 1e3, 1e-2, 1e-1, 1.0, 0.25 * DAY_S
# Central-difference steps: r km, v km/s, m kg, u, duration s, start epoch s.
STEPS = [1.0] * 3 + [1e-5] * 3 + [3e-3] + [1e-3] * 3 + [1.0, 10.0]
OBJECTIVE_G_PER_KG = 1e3
MAX_ITER = 400
# SLSQP's stop (its `acc`: on the objective's change, g, and on the rows' violation, km):
# 1e-6 g is 1e-9 kg; tighter, the rows' noise (~3e-8 km, the flights' tolerances) kept it
# iterating at the optimum (measured: 25 iterations at 8.890258 g with 1e-9 and 1e-12).
FTOL_G = 1e-6
ROW_WEIGHTS = np.array([1.0] * 3 + [VEL_ROW_S] * 3 + [MASS_ROW_KM_PER_KG])


def unit(x):
    x = np.asarray(x, dtype=float)
    return x / np.linalg.norm(x)


def start_case(root):
    path = os.path.join(root, "data", "reference", "thrust", "thrust_scipy.csv")
    with open(path) as f:
        row = next(r for r in csv.DictReader(f) if r["case"] == "icrf_moon_distance")
    sc = dict(thrust_n=float(row["thrust_n"]), isp_s=float(row["isp_s"]), wet_mass_kg=float(row["wet_mass_kg"]), propellant_kg=float(row["propellant_kg"]))
    y0 = np.array([float(row[k]) for k in ("x0_km", "y0_km", "z0_km", "vx0_kms", "vy0_kms", "vz0_kms", "m0_kg")])
    return sc, float(row["t0_tdb_s"]), y0


def fly_segment(kernel, sc, tdb0_s, y0, u, duration_s):
    """One zero-order-hold segment in ICRF from y0 at TDB tdb0_s: the end state (r, v, m)."""
    throttle = float(np.linalg.norm(u))
    u = np.asarray(u, dtype=float)
    c_m_s = sc["isp_s"] * G0_M_S2

    def rhs(s, y):
        r, m = y[:3], y[6]
        a = gravity(kernel, tdb0_s + s, r)
        mdot = 0.0
        if throttle > 0.0:
            a = a + 1e-3 * sc["thrust_n"] / m * u
            mdot = -sc["thrust_n"] * throttle / c_m_s
        return np.concatenate([y[3:6], a, [mdot]])

    if duration_s == 0.0:
        return np.array(y0, dtype=float)
    sol = solve_ivp(rhs, (0.0, duration_s), np.array(y0, dtype=float), method="DOP853", rtol=RTOL, atol=ATOL)
    if not sol.success:
        raise RuntimeError(sol.message)
    return sol.y[:, -1]


class Transcription:
    def __init__(self, kernel, sc, t0, y0, kinds, bounds, target):
        self.kernel, self.sc, self.t0, self.y0 = kernel, sc, t0, y0
        self.kinds, self.bounds, self.target = kinds, bounds, np.asarray(target)
        self.n = len(kinds)
        # Layout: the nodes x_1 .. x_n (7 each), then per segment (u, sigma) for an arc and T.
        self.ctrl = []
        o = 7 * self.n
        for kind in kinds:
            if kind == "arc":
                self.ctrl.append((o, o + 3, o + 4))
                o += 5
            else:
                self.ctrl.append((None, None, o))
                o += 1
        self.size = o
        s = np.zeros(o)
        for k in range(self.n):
            s[7 * k : 7 * k + 3] = POS_SCALE_KM
            s[7 * k + 3 : 7 * k + 6] = VEL_SCALE_KMS
            s[7 * k + 6] = MASS_SCALE_KG
        for ou, osig, ot in self.ctrl:
            if ou is not None:
                s[ou : ou + 3] = CONTROL_SCALE
                s[osig] = CONTROL_SCALE
            s[ot] = DURATION_SCALE_S
        self.scales = s
        self.flow_kg_s = sc["thrust_n"] / (sc["isp_s"] * G0_M_S2)
        self.cache = {}

    def node(self, z, k):
        return self.y0 if k == 0 else z[7 * (k - 1) : 7 * k]

    def control(self, z, k):
        ou, _, ot = self.ctrl[k]
        u = np.zeros(3) if ou is None else z[ou : ou + 3]
        return u, z[ot]

    def starts(self, z):
        t = [0.0]
        for k in range(self.n):
            t.append(t[-1] + self.control(z, k)[1])
        return t

    def segment_rows(self, z, k, jac):
        """Segment k's 7 defect rows and, with jac, their partials in (x_k, u_k, T_k, t_k)."""
        t = self.starts(z)
        x, (u, dur) = self.node(z, k), self.control(z, k)
        f = lambda x, u, dur, ts: fly_segment(self.kernel, self.sc, self.t0 + ts, x, u, dur)
        y = f(x, u, dur, t[k])
        rows = ROW_WEIGHTS * (y - self.node(z, k + 1))
        if not jac:
            return rows, None
        cols = []
        for j, h in enumerate(STEPS):
            args = [np.array(x, dtype=float), np.array(u, dtype=float), dur, t[k]]
            plus, minus = [a.copy() if isinstance(a, np.ndarray) else a for a in args], [a.copy() if isinstance(a, np.ndarray) else a for a in args]
            if j < 7:
                plus[0][j] += h
                minus[0][j] -= h
            elif j < 10:
                plus[1][j - 7] += h
                minus[1][j - 7] -= h
            elif j == 10:
                plus[2] += h
                minus[2] -= h
            else:
                plus[3] += h
                minus[3] -= h
            cols.append(ROW_WEIGHTS * (f(*plus) - f(*minus)) / (2.0 * h))
        return rows, np.array(cols).T  # 7 x 12

    def evaluate(self, xi, jac):
        key = (xi.tobytes(), jac)
        if key in self.cache:
            return self.cache[key]
        z = xi * self.scales
        c = np.zeros(7 * self.n + 6)
        g = np.zeros((7 * self.n + 6, self.size)) if jac else None
        for k in range(self.n):
            rows, d = self.segment_rows(z, k, jac)
            c[7 * k : 7 * k + 7] = rows
            if jac:
                ou, _, ot = self.ctrl[k]
                if k > 0:
                    g[7 * k : 7 * k + 7, 7 * (k - 1) : 7 * k] = d[:, :7]
                if ou is not None:
                    g[7 * k : 7 * k + 7, ou : ou + 3] = d[:, 7:10]
                g[7 * k : 7 * k + 7, ot] = d[:, 10]
                for j in range(k):
                    g[7 * k : 7 * k + 7, self.ctrl[j][2]] += d[:, 11]
                g[7 * k : 7 * k + 7, 7 * k : 7 * k + 7] -= np.diag(ROW_WEIGHTS)
        last = self.node(z, self.n)
        c[7 * self.n :] = ROW_WEIGHTS[:6] * (last[:6] - self.target)
        if jac:
            g[7 * self.n :, 7 * (self.n - 1) : 7 * (self.n - 1) + 6] = np.diag(ROW_WEIGHTS[:6])
            g = g * self.scales  # in the scaled unknowns
        self.cache = {key: (c, g)} if len(self.cache) > 8 else {**self.cache, key: (c, g)}
        return c, g

    def evaluate_nodes(self, xi):
        """The scaled nodes where the controls of `xi` fly from the start."""
        z = xi * self.scales
        t, y = 0.0, self.y0
        for k in range(self.n):
            u, d = self.control(z, k)
            y = fly_segment(self.kernel, self.sc, self.t0 + t, y, u, d)
            z[7 * k : 7 * k + 7] = y
            t += d
        return z[: 7 * self.n] / self.scales[: 7 * self.n]

    def objective(self, xi):
        z = xi * self.scales
        return sum(self.flow_kg_s * z[osig] * z[ot] for _, osig, ot in self.ctrl if osig is not None)

    def objective_grad(self, xi):
        z = xi * self.scales
        g = np.zeros(self.size)
        for _, osig, ot in self.ctrl:
            if osig is not None:
                g[osig] = self.flow_kg_s * z[ot] * self.scales[osig]
                g[ot] = self.flow_kg_s * z[osig] * self.scales[ot]
        return g

    def cones(self, xi):
        """sigma^2 - |u|^2 >= 0 per arc."""
        z = xi * self.scales
        return np.array([z[osig] ** 2 - float(np.dot(z[ou : ou + 3], z[ou : ou + 3])) for ou, osig, _ in self.ctrl if ou is not None])

    def cones_jac(self, xi):
        z = xi * self.scales
        out = []
        for ou, osig, _ in self.ctrl:
            if ou is None:
                continue
            row = np.zeros(self.size)
            row[osig] = 2.0 * z[osig] * self.scales[osig]
            row[ou : ou + 3] = -2.0 * z[ou : ou + 3] * self.scales[ou : ou + 3]
            out.append(row)
        return np.array(out)

    def box(self):
        dry, wet = self.sc["wet_mass_kg"] - self.sc["propellant_kg"], self.sc["wet_mass_kg"]
        lo, hi = np.full(self.size, -np.inf), np.full(self.size, np.inf)
        for k in range(self.n):
            lo[7 * k + 6], hi[7 * k + 6] = dry, wet
        for (ou, osig, ot), (tmin, tmax) in zip(self.ctrl, self.bounds):
            if osig is not None:
                lo[osig], hi[osig] = 0.0, 1.0
                lo[ou : ou + 3], hi[ou : ou + 3] = -1.0, 1.0
            lo[ot], hi[ot] = tmin, tmax
        return list(zip(lo / self.scales, hi / self.scales))


class SingleShooting:
    """The same problem without the interior nodes (`--single-shooting`): the unknowns are the
    controls, throttle bounds and durations alone (scaled as in `Transcription`), the rows the
    last segment's end (r, v) less the target, and the end's mass above the dry mass."""

    def __init__(self, ms):
        self.ms, self.n0 = ms, 7 * ms.n
        self.size = ms.size - self.n0
        durations = {ot - self.n0 for _, _, ot in ms.ctrl}
        # Central-difference steps in the scaled unknowns: u and sigma 1e-3, a duration 1 s.
        self.steps = np.array([STEPS[10] / ms.scales[self.n0 + j] if j in durations else STEPS[7] for j in range(self.size)])
        self.cache = {}

    def pad(self, xc):
        return np.concatenate([np.zeros(self.n0), xc])

    def end(self, xc):
        key = xc.tobytes()
        if key not in self.cache:
            ms, z = self.ms, self.pad(xc) * self.ms.scales
            t, y = 0.0, ms.y0
            for k in range(ms.n):
                u, d = ms.control(z, k)
                y = fly_segment(ms.kernel, ms.sc, ms.t0 + t, y, u, d)
                t += d
            self.cache = {key: y} if len(self.cache) > 64 else {**self.cache, key: y}
        return self.cache[key]

    def rows(self, xc):
        return ROW_WEIGHTS[:6] * (self.end(xc)[:6] - self.ms.target)

    def rows_jac(self, xc):
        cols = []
        for j, h in enumerate(self.steps):
            p, m = xc.copy(), xc.copy()
            p[j] += h
            m[j] -= h
            cols.append((self.rows(p) - self.rows(m)) / (2.0 * h))
        return np.array(cols).T

    def mass_margin(self, xc):
        return np.array([(self.end(xc)[6] - (self.ms.sc["wet_mass_kg"] - self.ms.sc["propellant_kg"])) / MASS_SCALE_KG])


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(os.path.dirname(here))
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--kernel", help="path to de421.bsp (default: the skyfield-data copy)")
    p.add_argument("--out", default=os.path.join(root, "data", "reference", "lowthrust", "small_slsqp.json"))
    p.add_argument("--single-shooting", action="store_true", help="SLSQP over the controls and durations alone (the nodes flown)")
    args = p.parse_args()
    path = args.kernel
    if path is None:
        import skyfield_data

        path = os.path.join(os.path.dirname(skyfield_data.__file__), "data", "de421.bsp")
    kernel = Kernel(path)
    sc, t0, y0 = start_case(root)
    # The known control and the target it flies to.
    known = [(0.8 * unit([0.3, -0.5, 0.8]), 1.5 * DAY_S), (np.zeros(3), 1.0 * DAY_S), (0.7 * unit([-0.2, 0.9, 0.1]), 1.5 * DAY_S)]
    y, t = y0, 0.0
    for u, d in known:
        y = fly_segment(kernel, sc, t0 + t, y, u, d)
        t += d
    target, known_kg = y[:6], sc["wet_mass_kg"] - y[6]
    kinds = ["arc", "coast", "arc"]
    bounds = [(0.5 * DAY_S, 2.5 * DAY_S), (0.5 * DAY_S, 2.0 * DAY_S), (0.5 * DAY_S, 2.5 * DAY_S)]
    tr = Transcription(kernel, sc, t0, y0, kinds, bounds, target)
    # The first guess: the known control, the nodes on its flight.
    z = np.zeros(tr.size)
    for (ou, osig, ot), (u, d) in zip(tr.ctrl, known):
        z[ot] = d
        if ou is not None:
            z[ou : ou + 3] = u
            z[osig] = np.linalg.norm(u)
    y, t = y0, 0.0
    for k in range(tr.n):
        u, d = tr.control(z, k)
        y = fly_segment(kernel, sc, t0 + t, y, u, d)
        z[7 * k : 7 * k + 7] = y
        t += d
    xi0 = z / tr.scales
    guess_miss = float(np.max(np.abs(tr.evaluate(xi0, False)[0])))
    iterations = []

    def callback(xi):
        c, _ = tr.evaluate(xi, False)
        iterations.append((tr.objective(xi), float(np.max(np.abs(c)))))
        print(f"iteration {len(iterations)}: surrogate {iterations[-1][0]:.9f} kg, largest row {iterations[-1][1]:.3e} km", flush=True)

    start = time.time()
    if args.single_shooting:
        ss = SingleShooting(tr)
        cons = [
            dict(type="eq", fun=ss.rows, jac=ss.rows_jac),
            dict(type="ineq", fun=lambda xc: tr.cones(ss.pad(xc)), jac=lambda xc: tr.cones_jac(ss.pad(xc))[:, ss.n0 :]),
            dict(type="ineq", fun=ss.mass_margin),
        ]

        def callback(xc):
            iterations.append((tr.objective(ss.pad(xc)), float(np.max(np.abs(ss.rows(xc))))))
            print(f"iteration {len(iterations)}: surrogate {iterations[-1][0]:.9f} kg, largest row {iterations[-1][1]:.3e} km", flush=True)

        res = minimize(
            lambda xc: OBJECTIVE_G_PER_KG * tr.objective(ss.pad(xc)),
            xi0[ss.n0 :],
            jac=lambda xc: OBJECTIVE_G_PER_KG * tr.objective_grad(ss.pad(xc))[ss.n0 :],
            method="SLSQP",
            bounds=tr.box()[ss.n0 :],
            constraints=cons,
            callback=callback,
            options=dict(maxiter=MAX_ITER, ftol=FTOL_G),
        )
        # The nodes where the solution flies, for the rows of the multiple shooting below.
        xi = np.concatenate([tr.evaluate_nodes(ss.pad(res.x)), res.x])
    else:
        cons = [
            dict(type="eq", fun=lambda xi: tr.evaluate(xi, False)[0], jac=lambda xi: tr.evaluate(xi, True)[1]),
            dict(type="ineq", fun=tr.cones, jac=tr.cones_jac),
        ]
        # The objective in grams (SLSQP's merit weighs it against rows in km).
        res = minimize(lambda xi: OBJECTIVE_G_PER_KG * tr.objective(xi), xi0, jac=lambda xi: OBJECTIVE_G_PER_KG * tr.objective_grad(xi), method="SLSQP", bounds=tr.box(), constraints=cons, callback=callback, options=dict(maxiter=MAX_ITER, ftol=FTOL_G))
        xi = res.x
    elapsed = time.time() - start
    z = xi * tr.scales
    c, _ = tr.evaluate(xi, False)
    segments = []
    for k in range(tr.n):
        u, d = tr.control(z, k)
        _, osig, _ = tr.ctrl[k]
        segments.append(dict(kind=kinds[k], u=[float(x) for x in u], sigma=float(z[osig]) if osig is not None else 0.0, duration_s=float(d), min_duration_s=bounds[k][0], max_duration_s=bounds[k][1]))
    # The propellant of the solution flown again from the start in one flight.
    y, t = y0, 0.0
    for s in segments:
        y = fly_segment(kernel, sc, t0 + t, y, np.array(s["u"]), s["duration_s"])
        t += s["duration_s"]
    out = dict(
        problem="small: LunaH-Map from icrf_moon_distance's start, ICRF arc - coast - arc, to the known control's end state",
        transcription="single shooting (the nodes flown from the controls)" if args.single_shooting else "multiple shooting",
        success=bool(res.success),
        message=str(res.message),
        slsqp_iterations=int(res.nit),
        function_evaluations=int(res.nfev),
        seconds=round(elapsed, 1),
        t0_tdb_s=t0,
        spacecraft=sc,
        start=[float(x) for x in y0],
        target=[float(x) for x in target],
        known_control_propellant_kg=float(known_kg),
        guess_largest_row_km=guess_miss,
        largest_row_km=float(np.max(np.abs(c))),
        segments=segments,
        surrogate_kg=float(tr.objective(xi)),
        propellant_kg=float(sc["wet_mass_kg"] - y[6]),
        tof_s=float(t),
        reflown_miss_km=float(np.linalg.norm(y[:3] - target[:3])),
        software=dict(python=platform.python_version(), numpy=np.__version__, scipy=scipy.__version__),
    )
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out, "w") as f:
        json.dump(out, f, indent=2)
        f.write("\n")
    print(json.dumps({k: out[k] for k in ("success", "message", "slsqp_iterations", "largest_row_km", "propellant_kg", "tof_s", "seconds")}, indent=2))


if __name__ == "__main__":
    main()
