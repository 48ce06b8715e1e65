#!/usr/bin/env python3
"""Reference low-thrust arcs in DE421, flown with scipy only (no moonhop code).

The force of the project SPEC (section 8: Earth, Moon and Sun as point masses at their DE421
positions, geocentric, with the Earth's indirect acceleration, DE421's GM values) plus an
electric engine (section 10): a = (F / m) u converted to km/s^2, dm/dt = -F |u| / (Isp g0),
the direction held in ICRF or in the along-track / normal / co-normal frame of the velocity
relative to the Earth or to the Moon. A solar-electric engine is off while any part of the
Sun's disc is hidden by the Earth or the Moon (conical shadows, the Sun's radius 695,700 km):
the switches are terminal events of `solve_ivp`, and the flight restarts from them.

Integrator: scipy `solve_ivp(method="DOP853")`, rtol 1e-12, atol 1e-6 km, 1e-12 km/s, 1e-9 kg.
Ephemeris: `jplephem` over `de421.bsp` (the `skyfield-data` copy unless --kernel is given).

Writes `data/reference/thrust/thrust_scipy.csv` (one row per case: the spacecraft, the start,
the segments, the end state) and `thrust_scipy_shadows.csv` (the crossings of the shadows'
outer edges, which switch the engine, and of the umbrae, recorded only), see
`data/reference/thrust/README.md`.

    .venv/bin/python scripts/reference/thrust_scipy.py
"""

import argparse
import csv
import math
import os

import numpy as np
from jplephem.spk import SPK
from scipy.integrate import solve_ivp

G0_M_S2 = 9.80665
# DE421 (Folkner et al. 2009; the Sun's from k^2 AU^3 / day^2).
MU_EARTH = 398600.436233
MU_MOON = 4902.800076
MU_SUN = 132712440040.944
R_SUN_KM = 695700.0
R_EARTH_KM = 6378.137
R_MOON_KM = 1737.4
J2000_JD = 2451545.0
DAY_S = 86400.0
RTOL = 1e-12
ATOL = np.array([1e-6] * 3 + [1e-12] * 3 + [1e-9])

# Epoch of every case, TDB seconds past J2000 (2022-11-17T23:33:20 TDB, the LunaH-Map season).
T0_TDB_S = 722_000_000.0

LUNAH_MAP = dict(name="lunah_map", thrust_n=0.65e-3, isp_s=1200.0, wet_mass_kg=14.0, propellant_kg=1.5)
HORYU_VI = dict(name="horyu_vi", thrust_n=600e-6, isp_s=1000.0, wet_mass_kg=20.0, propellant_kg=3.0)


class Kernel:
    """Geocentric Moon and Sun from the four DE segments."""

    def __init__(self, path):
        self.spk = SPK.open(path)
        self.sun = self.spk[0, 10]
        self.emb = self.spk[0, 3]
        self.earth = self.spk[3, 399]
        self.moon = self.spk[3, 301]

    def sun_km(self, tdb_s):
        fr = tdb_s / DAY_S
        return self.sun.compute(J2000_JD, fr) - self.emb.compute(J2000_JD, fr) - self.earth.compute(J2000_JD, fr)

    def moon_km(self, tdb_s):
        fr = tdb_s / DAY_S
        return self.moon.compute(J2000_JD, fr) - self.earth.compute(J2000_JD, fr)

    def moon_state(self, tdb_s):
        fr = tdb_s / DAY_S
        pm, vm = self.moon.compute_and_differentiate(J2000_JD, fr)
        pe, ve = self.earth.compute_and_differentiate(J2000_JD, fr)
        return pm - pe, (vm - ve) / DAY_S


def gravity(kernel, tdb_s, r):
    """SPEC section 8 with the Moon's gravity."""
    a = -MU_EARTH * r / np.linalg.norm(r) ** 3
    for mu, p in ((MU_SUN, kernel.sun_km(tdb_s)), (MU_MOON, kernel.moon_km(tdb_s))):
        d = r - p
        a -= mu * (d / np.linalg.norm(d) ** 3 + p / np.linalg.norm(p) ** 3)
    return a


def direction_icrf(kernel, tdb_s, frame, u, r, v):
    """The segment's u written in ICRF."""
    if frame == "icrf":
        return np.array(u)
    if frame == "moon_velocity":
        rm, vm = kernel.moon_state(tdb_s)
        r, v = r - rm, v - vm
    t_hat = v / np.linalg.norm(v)
    h = np.cross(r, v)
    n_hat = h / np.linalg.norm(h)
    b_hat = np.cross(t_hat, n_hat)
    return u[0] * t_hat + u[1] * n_hat + u[2] * b_hat


def margins(kernel, tdb_s, r):
    """Angles (rad) by which the Sun's disc clears the Earth's and the Moon's, seen from r."""
    s = kernel.sun_km(tdb_s) - r
    a = math.asin(R_SUN_KM / np.linalg.norm(s))
    out = {}
    for name, body, radius in (("earth", np.zeros(3), R_EARTH_KM), ("moon", kernel.moon_km(tdb_s), R_MOON_KM)):
        d = body - r
        b = math.asin(radius / np.linalg.norm(d))
        c = math.atan2(np.linalg.norm(np.cross(s, d)), np.dot(s, d))
        out[name] = c - a - b
    return out


def umbra_margin(kernel, tdb_s, r, body_name):
    """c - (b - a) for one body: < 0 exactly in its umbra."""
    s = kernel.sun_km(tdb_s) - r
    body, radius = (np.zeros(3), R_EARTH_KM) if body_name == "earth" else (kernel.moon_km(tdb_s), R_MOON_KM)
    d = body - r
    c = math.atan2(np.linalg.norm(np.cross(s, d)), np.dot(s, d))
    return c - (math.asin(radius / np.linalg.norm(d)) - math.asin(R_SUN_KM / np.linalg.norm(s)))


def margin(kernel, tdb_s, r):
    """The smaller margin: > 0 exactly when the whole solar disc is visible."""
    return min(margins(kernel, tdb_s, r).values())


def margin_body(kernel, tdb_s, r):
    g = margins(kernel, tdb_s, r)
    return "earth" if g["earth"] <= g["moon"] else "moon"


def fly(kernel, sc, solar_electric, y0, segments):
    """Flies the segments from y0 at T0; returns the end state, the burn time, the crossings."""
    dry = sc["wet_mass_kg"] - sc["propellant_kg"]
    c_m_s = sc["isp_s"] * G0_M_S2
    t, y = 0.0, np.array(y0, dtype=float)
    lit = (not solar_electric) or margin(kernel, T0_TDB_S, y[:3]) > 0.0
    burn_s, shadows, umbra = 0.0, [], []
    for k, (frame, u, duration_s) in enumerate(segments):
        t_end = t + duration_s
        throttle = float(np.linalg.norm(u))
        while t < t_end:
            on = throttle > 0.0 and lit

            def rhs(s, y, frame=frame, u=u, on=on):
                tdb = T0_TDB_S + s
                r, v, m = y[:3], y[3:6], y[6]
                a = gravity(kernel, tdb, r)
                mdot = 0.0
                if on:
                    a = a + 1e-3 * sc["thrust_n"] / m * direction_icrf(kernel, tdb, frame, u, r, v)
                    mdot = -sc["thrust_n"] * throttle / c_m_s
                return np.concatenate([v, a, [mdot]])

            events = []
            if solar_electric:

                def shadow_event(s, y):
                    return margin(kernel, T0_TDB_S + s, y[:3])

                shadow_event.terminal = True
                shadow_event.direction = -1.0 if lit else 1.0
                events.append(shadow_event)
            if on:

                def empty_event(s, y):
                    return y[6] - dry

                empty_event.terminal = True
                empty_event.direction = -1.0
                events.append(empty_event)
            n_terminal = len(events)
            umbra_kinds = []
            if solar_electric:
                # Umbra entries and exits, recorded only (not switches: the engine is already off).
                for body_name in ("earth", "moon"):
                    for direction in (-1.0, 1.0):

                        def umbra_event(s, y, body_name=body_name):
                            return umbra_margin(kernel, T0_TDB_S + s, y[:3], body_name)

                        umbra_event.direction = direction
                        events.append(umbra_event)
                        umbra_kinds.append((body_name, direction < 0.0))
            sol = solve_ivp(rhs, (t, t_end), y, method="DOP853", rtol=RTOL, atol=ATOL, events=events or None)
            if not sol.success:
                raise RuntimeError(sol.message)
            for (body_name, entering), times in zip(umbra_kinds, sol.t_events[n_terminal:]):
                umbra.extend((k, float(te), entering, body_name) for te in times)
            if sol.status == 1:
                hits = [(te[0], ye[0], i) for i, (te, ye) in enumerate(zip(sol.t_events[:n_terminal], sol.y_events[:n_terminal])) if len(te)]
                te, ye, which = min(hits, key=lambda h: h[0])
                if on:
                    burn_s += te - t
                t, y = te, ye
                if solar_electric and which == 0:
                    shadows.append((k, t, lit, margin_body(kernel, T0_TDB_S + t, y[:3])))
                    lit = not lit
                else:
                    raise RuntimeError("propellant exhausted: the reference cases must not")
            else:
                if on:
                    burn_s += t_end - t
                t, y = t_end, sol.y[:, -1]
    return y, burn_s, shadows, sorted(umbra, key=lambda e: e[1])


def unit(x):
    x = np.asarray(x, dtype=float)
    return x / np.linalg.norm(x)


def rot_z(deg, x):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([c * x[0] - s * x[1], s * x[0] + c * x[1], x[2]])


def cases(kernel):
    rm, vm = kernel.moon_state(T0_TDB_S)
    sun = kernel.sun_km(T0_TDB_S)
    out = []
    # 1. A constant ICRF arc at the Moon's distance, 60 deg ahead of it (far from it).
    y0 = np.concatenate([rot_z(60.0, rm), rot_z(60.0, vm), [LUNAH_MAP["wet_mass_kg"]]])
    out.append(("icrf_moon_distance", LUNAH_MAP, False, y0, [("icrf", list(unit([0.3, -0.5, 0.8])), 5.0 * DAY_S)]))
    # 2. An Earth-velocity-frame arc at 0.7 of the Moon's distance, throttle 0.9.
    y0 = np.concatenate([0.7 * rot_z(-90.0, rm), 1.15 * rot_z(-90.0, vm), [HORYU_VI["wet_mass_kg"]]])
    out.append(("earth_velocity", HORYU_VI, False, y0, [("earth_velocity", list(0.9 * unit([0.8, 0.3, -0.52])), 5.0 * DAY_S)]))
    # 3. A Moon-velocity-frame anti-velocity arc on a 20,000 km selenocentric orbit.
    h_hat = unit(np.cross(rm, vm))
    rho = 20_000.0 * unit(rm)
    u_rel = math.sqrt(MU_MOON / 20_000.0) * unit(np.cross(h_hat, rho))
    y0 = np.concatenate([rm + rho, vm + u_rel, [LUNAH_MAP["wet_mass_kg"]]])
    out.append(("moon_velocity", LUNAH_MAP, False, y0, [("moon_velocity", [-1.0, 0.0, 0.0], 5.0 * DAY_S)]))
    # 4. Solar-electric, two segments, a 100,000 km orbit through the Earth's shadow.
    s_hat = unit(sun)
    p_hat = unit(np.cross(s_hat, [0.0, 0.0, 1.0]))
    y0 = np.concatenate([1e5 * p_hat, -math.sqrt(MU_EARTH / 1e5) * s_hat, [HORYU_VI["wet_mass_kg"]]])
    segs = [("icrf", [0.0, 0.6, 0.8], 3.0 * DAY_S), ("earth_velocity", [1.0, 0.0, 0.0], 2.0 * DAY_S)]
    out.append(("earth_shadow", HORYU_VI, True, y0, segs))
    # 5. Solar-electric LunaH-Map with a coast between two arcs, at the Moon's distance.
    y0 = np.concatenate([rot_z(-40.0, rm), rot_z(-40.0, vm), [LUNAH_MAP["wet_mass_kg"]]])
    segs = [("earth_velocity", [-1.0, 0.0, 0.0], 2.0 * DAY_S), ("icrf", [0.0, 0.0, 0.0], 0.5 * DAY_S), ("icrf", list(unit([-0.2, 0.9, 0.1])), 2.5 * DAY_S)]
    out.append(("coast_between_arcs", LUNAH_MAP, True, y0, segs))
    # 6. Solar-electric, a 10,000 km selenocentric orbit through the Moon's shadow.
    s_moon = unit(sun - rm)
    p_hat = unit(np.cross(s_moon, h_hat))
    y0 = np.concatenate([rm + 1e4 * p_hat, vm - math.sqrt(MU_MOON / 1e4) * s_moon, [LUNAH_MAP["wet_mass_kg"]]])
    out.append(("moon_shadow", LUNAH_MAP, True, y0, [("moon_velocity", [1.0, 0.0, 0.0], 2.0 * DAY_S)]))
    return out


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.dirname(os.path.dirname(here))
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--kernel", help="path to de421.bsp (default: the skyfield-data copy)")
    p.add_argument("--out-dir", default=os.path.join(root, "data", "reference", "thrust"))
    args = p.parse_args()
    path = args.kernel
    if path is None:
        import skyfield_data

        path = os.path.join(os.path.dirname(skyfield_data.__file__), "data", "de421.bsp")
    kernel = Kernel(path)
    os.makedirs(args.out_dir, exist_ok=True)
    rows, shadow_rows = [], []
    for name, sc, solar, y0, segs in cases(kernel):
        yf, burn_s, shadows, umbra = fly(kernel, sc, solar, y0, segs)
        seg_text = ";".join(f"{f}:{float(u[0])!r}:{float(u[1])!r}:{float(u[2])!r}:{float(d)!r}" for f, u, d in segs)
        rows.append(
            [name, sc["name"], repr(sc["thrust_n"]), repr(sc["isp_s"]), repr(sc["wet_mass_kg"]), repr(sc["propellant_kg"]), int(solar), repr(T0_TDB_S)]
            + [repr(float(x)) for x in y0]
            + [seg_text]
            + [repr(float(x)) for x in yf]
            + [repr(float(burn_s))]
        )
        for edge, crossings in (("penumbra", shadows), ("umbra", umbra)):
            for k, t, entering, body in crossings:
                shadow_rows.append([name, k, repr(float(t)), int(entering), body, edge])
        print(f"{name}: m_f = {yf[6]:.9f} kg, burn {burn_s / DAY_S:.6f} d, {len(shadows)} shadow crossings, {len(umbra)} umbra")
    head = ["case", "spacecraft", "thrust_n", "isp_s", "wet_mass_kg", "propellant_kg", "solar_electric", "t0_tdb_s"]
    head += ["x0_km", "y0_km", "z0_km", "vx0_kms", "vy0_kms", "vz0_kms", "m0_kg", "segments"]
    head += ["xf_km", "yf_km", "zf_km", "vxf_kms", "vyf_kms", "vzf_kms", "mf_kg", "burn_s"]
    with open(os.path.join(args.out_dir, "thrust_scipy.csv"), "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(head)
        w.writerows(rows)
    with open(os.path.join(args.out_dir, "thrust_scipy_shadows.csv"), "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["case", "segment", "t_s", "entering", "body", "edge"])
        w.writerows(shadow_rows)


if __name__ == "__main__":
    main()
