"""The moonhop dynamical model (SPEC.md §1, §2) integrated with heyoka's Taylor method.

Same equations as scripts/reference/model.py, in the Earth-centred inertial frame, with the
time-dependent Sun written through heyoka's `time` expression:

    r'' = -muE r/|r|^3 - muS (r + f(q) rS)/|r - rS|^3,   q = r.(r - 2 rS)/|rS|^2,
    f(q) = q (3 + 3q + q^2) / (1 + (1 + q)^(3/2))        (Battin),
    rS(t) = -aS [cos(wS t), sin(wS t)].

State [x, y, vx, vy] in km and km/s, time in s (the units of model.py). heyoka's
tolerance is applied to the whole state (relative where the state's infinity norm
exceeds 1, i.e. relative to the ~4e5 km positions here).

    python scripts/reference/heyoka_model.py     # propagates transfers (a) and (b)
"""

from __future__ import annotations

import math
import os
import sys
import time

import heyoka as hy
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import model as M  # noqa: E402


def equations():
    """The ODE system as a list of (variable, rhs) pairs."""
    x, y, vx, vy = hy.make_vars("x", "y", "vx", "vy")
    t = hy.time
    xs = -M.A_SUN * hy.cos(M.W_SUN * t)
    ys = -M.A_SUN * hy.sin(M.W_SUN * t)
    r2 = x * x + y * y
    ke = -M.MU_EARTH * r2 ** -1.5
    q = (x * (x - 2.0 * xs) + y * (y - 2.0 * ys)) / (M.A_SUN * M.A_SUN)
    fq = q * (3.0 + q * (3.0 + q)) / (1.0 + (1.0 + q) ** 1.5)
    dx, dy = x - xs, y - ys
    kd = -M.MU_SUN * (dx * dx + dy * dy) ** -1.5
    return [(x, vx), (y, vy),
            (vx, ke * x + kd * (x + fq * xs)),
            (vy, ke * y + kd * (y + fq * ys))]


_CACHE: dict = {}


def integrator(tol=1e-15, stm=False, compact_mode=False):
    """A (cached) heyoka taylor_adaptive for the model; with stm=True it carries the
    first-order variational equations with respect to the initial state (4x4 STM)."""
    key = (tol, stm, compact_mode)
    if key not in _CACHE:
        sys_ = equations()
        if stm:
            sys_ = hy.var_ode_sys(sys_, hy.var_args.vars, order=1)
        _CACHE[key] = hy.taylor_adaptive(sys_, [M.A_MOON, 0.0, 0.0, 1.0], tol=tol,
                                         compact_mode=compact_mode)
    return _CACHE[key]


def set_initial(ta, s0):
    """Reset ta to state s0 at t = 0 (identity STM if variational)."""
    st = ta.state
    st[:4] = s0
    if ta.dim > 4:
        st[4:] = np.eye(4).ravel()
    ta.time = 0.0


def propagate_final(vinf_kms, theta0_deg, departure, lat_deg, tof_days, tol=1e-15, stm=False):
    """Propagate a departure to TOF with heyoka.

    Returns (state, miss_km, steps) and, with stm=True, (state, miss_km, steps, phi) where
    phi is the 4x4 STM d state(TOF) / d state(0) (rows: x, y, vx, vy).
    """
    ta = integrator(tol, stm)
    s0 = M.initial_state(vinf_kms, theta0_deg, departure, lat_deg)
    set_initial(ta, s0)
    t1 = tof_days * M.DAY
    res = ta.propagate_until(t1)
    if res[0] != hy.taylor_outcome.time_limit:
        raise RuntimeError(f"heyoka integration failed: {res[0]}")
    sf = ta.state[:4].copy()
    m = M.moon_state(theta0_deg, t1)
    miss = float(math.hypot(sf[0] - m[0], sf[1] - m[1]))
    steps = int(res[3])
    if stm:
        phi = ta.state[4:20].reshape(4, 4).copy()
        return sf, miss, steps, phi
    return sf, miss, steps


def transfer_sensitivity(vinf_kms, theta0_deg, departure, lat_deg, tof_days, tol=1e-15):
    """2x2 Jacobian of r(TOF) - rM(TOF) with respect to (lat [deg], TOF [d]), from the STM."""
    sf, miss, steps, phi = propagate_final(vinf_kms, theta0_deg, departure, lat_deg, tof_days,
                                           tol=tol, stm=True)
    m = M.moon_state(theta0_deg, 0.0)
    rhat = m[:2] / np.linalg.norm(m[:2])
    vhat = m[2:] / np.linalg.norm(m[2:])
    lat = math.radians(lat_deg)
    sinlon = math.sin(math.radians(M.departure_lon_deg(departure)))
    dv_dlat = vinf_kms * (-math.sin(lat) * sinlon * rhat + math.cos(lat) * vhat) * math.pi / 180.0
    d_lat = phi[:2, 2:] @ dv_dlat
    mf = M.moon_state(theta0_deg, tof_days * M.DAY)
    d_tof = (sf[2:] - mf[2:]) * M.DAY
    return np.column_stack([d_lat, d_tof])


def _main():
    for name, tr in M.TRANSFERS.items():
        print(f"transfer ({name}): {tr}")
        ref = None
        for tol in (1e-15, 1e-12):
            integrator(tol)  # JIT compilation outside the timing
            t0 = time.perf_counter()
            sf, miss, steps = propagate_final(**tr, tol=tol)
            dt = time.perf_counter() - t0
            if ref is None:
                ref = sf
            err = math.hypot(*(sf[:2] - ref[:2]))
            print(f"  heyoka tol {tol:.0e}: steps {steps:4d}, miss {miss:.3e} km, "
                  f"|r - r(tol 1e-15)| = {err:.2e} km, {dt * 1e3:.3f} ms")
        integrator(1e-15, stm=True)
        t0 = time.perf_counter()
        sf, miss, steps, phi = propagate_final(**tr, tol=1e-15, stm=True)
        dt = time.perf_counter() - t0
        print(f"  heyoka tol 1e-15 + STM: steps {steps:4d}, miss {miss:.3e} km, "
              f"det(STM) - 1 = {np.linalg.det(phi) - 1.0:.2e}, {dt * 1e3:.3f} ms")
        J = transfer_sensitivity(**tr)
        print(f"  d(r - rM)/d(lat [deg], TOF [d]) =\n{J}")
        sfs, misss, steps_s, nfev = M.propagate_final(**tr, rtol=1e-13)
        print(f"  scipy DOP853 rtol 1e-13: steps {steps_s}, miss {misss:.3e} km, "
              f"|r - r_heyoka| = {math.hypot(*(sfs[:2] - ref[:2])):.2e} km")


if __name__ == "__main__":
    _main()
