#!/usr/bin/env python3
"""Horyu-VI's Sun-Earth-Moon configurations in DE421, computed with jplephem only (no moonhop code).

At the paper's epoch (2017-12-15 14:56:42.2 TDB) the Sun is moved along its apparent orbit by
steps of 10 deg of true anomaly (SPEC section 10), by the rule moonhop documents in
`crates/moonhop-ephem/src/sun_moved.rs`: the osculating conic of the Sun relative to the
Earth-Moon barycentre at the epoch (GM_sun + GM_earth + GM_moon of DE421), the time tau to move
by dnu from Kepler's equation (the eccentric anomaly here by the half-angle tangent formula,
unwrapped by whole turns), and the moved geocentric Sun = (Sun - barycentre) at t0 + tau minus
(Earth - barycentre) at t0. theta_sm0 = +-acos(Rm . Rs), + when (Rm x Rs) . (rM x vM) > 0.

Writes `data/reference/horyu/sun_moved.csv` (see `data/reference/horyu/README.md`).

    .venv/bin/python scripts/reference/horyu_sun_moved.py
"""

import argparse
import csv
import math
import os

import numpy as np
from jplephem.spk import SPK

# DE421 (Folkner et al. 2009; the Sun's from k^2 AU^3 / day^2).
MU_EARTH = 398600.436233
MU_MOON = 4902.800076
MU_SUN = 132712440040.944
J2000_JD = 2451545.0
DAY_S = 86400.0
# 2017-12-15 14:56:42.2 TDB in TDB seconds past J2000 (2000-01-01 12:00 TDB): 6558 days and
# 2 h 56 min 42.2 s.
T0_TDB_S = (6558.0 + (2 * 3600 + 56 * 60 + 42.2) / DAY_S) * DAY_S


def kernel_path():
    p = os.environ.get("MOONHOP_EPHEMERIS")
    if p:
        return p
    import skyfield_data

    return os.path.join(os.path.dirname(skyfield_data.__file__), "data", "de421.bsp")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kernel", default=kernel_path())
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "..", "data", "reference", "horyu", "sun_moved.csv"))
    args = ap.parse_args()
    spk = SPK.open(args.kernel)

    def state(seg, t):
        p, v = seg.compute_and_differentiate(J2000_JD, t / DAY_S)
        return np.asarray(p), np.asarray(v) / DAY_S

    sun, emb, earth, moon = spk[0, 10], spk[0, 3], spk[3, 399], spk[3, 301]

    def sun_wrt_emb(t):
        (rs, vs), (rb, vb) = state(sun, t), state(emb, t)
        return rs - rb, vs - vb

    t0 = T0_TDB_S
    re0, _ = state(earth, t0)
    rm0, _ = state(moon, t0)
    rm, vm = rm0 - re0, state(moon, t0)[1] - state(earth, t0)[1]
    pole_moon = np.cross(rm, vm)
    r, v = sun_wrt_emb(t0)
    mu = MU_SUN + MU_EARTH + MU_MOON
    a = 1.0 / (2.0 / np.linalg.norm(r) - v @ v / mu)
    h = np.cross(r, v)
    ev = np.cross(v, h) / mu - r / np.linalg.norm(r)
    e = np.linalg.norm(ev)
    # The true anomaly at the epoch, from the perigee direction towards the motion.
    nu0 = math.atan2(np.cross(ev, r) @ h / (e * np.linalg.norm(r) * np.linalg.norm(h)), ev @ r / (e * np.linalg.norm(r)))
    n = math.sqrt(mu / a**3)

    def mean_anomaly(nu):
        big_e = 2.0 * math.atan(math.sqrt((1 - e) / (1 + e)) * math.tan(nu / 2.0))
        big_e += 2.0 * math.pi * round((nu - big_e) / (2.0 * math.pi))
        return big_e - e * math.sin(big_e)

    rows = []
    for dnu in range(-180, 181, 10):
        tau = (mean_anomaly(nu0 + math.radians(dnu)) - mean_anomaly(nu0)) / n
        rs, _ = sun_wrt_emb(t0 + tau)
        # Geocentric moved Sun: (Sun - EMB)(t0 + tau) - (Earth - EMB)(t0); jplephem's [3, 399]
        # segment is the Earth relative to the barycentre.
        s = rs - re0
        ang = math.degrees(math.acos(np.clip(rm @ s / (np.linalg.norm(rm) * np.linalg.norm(s)), -1.0, 1.0)))
        theta = ang if np.cross(rm, s) @ pole_moon > 0 else -ang
        rows.append((dnu, tau, *s, theta))
    with open(args.out, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["t0_tdb_s", "dnu_deg", "tau_s", "sun_x_km", "sun_y_km", "sun_z_km", "theta_sm0_deg"])
        for row in rows:
            w.writerow([repr(t0), row[0]] + [repr(float(x)) for x in row[1:]])
    print(f"t0 {t0!r} TDB s; apparent orbit a {a:.3f} km e {e:.8f} nu0 {math.degrees(nu0):.6f} deg; wrote {len(rows)} rows")


if __name__ == "__main__":
    main()
