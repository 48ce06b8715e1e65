"""Independent reference implementation of the moonhop dynamical model (SPEC.md §1, §2, §7).

Planar Sun-Earth circular restricted three-body problem written in the
Earth-centred inertial (ECI) frame:

    r'' = -muE r/|r|^3 - muS ((r - rS)/|r - rS|^3 + rS/|rS|^3)
    rS(t) = -aS [cos(wS t), sin(wS t)]

The Moon is massless and moves on a circular coplanar orbit
rM(t) = aM [cos(theta0 + wM t), sin(theta0 + wM t)].

Only numpy and scipy are used; nothing here depends on moonhop, so the project's
tests and benchmarks can use it as an independent check.

Units: km, s, km/s, rad internally; the public functions take km/s, degrees and
days (1 day = 86400 s) where the name says so.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

# ---------------------------------------------------------------------------
# Constants
# ---------------------------------------------------------------------------
MU_EARTH = 398600.4418        # km^3/s^2, EGM96 / WGS-84 GM of the Earth
MU_MOON = 4902.800066         # km^3/s^2, DE421 lunar GM
MU_SUN = 1.32712440018e11     # km^3/s^2, DE421 / IERS heliocentric GM
A_SUN = 149597870.7           # km, astronomical unit (IAU 2012)
A_MOON = 384400.0             # km, mean Earth-Moon distance
R_MOON = 1737.4               # km, IAU mean lunar radius
R_EARTH = 6378.137            # km, WGS-84 equatorial radius
DAY = 86400.0                 # s

W_SUN = math.sqrt((MU_SUN + MU_EARTH) / A_SUN**3)    # rad/s, apparent solar rate
W_MOON = math.sqrt((MU_EARTH + MU_MOON) / A_MOON**3)  # rad/s, lunar sidereal rate

# Default absolute-tolerance scales: positions ~ 4e5 km, velocities ~ 1 km/s.
POS_SCALE = 4.0e5
VEL_SCALE = 1.0


# ---------------------------------------------------------------------------
# Ephemerides of the Sun and the Moon
# ---------------------------------------------------------------------------
def sun_position(t_s):
    """Sun position rS(t) = -aS [cos wS t, sin wS t] (km)."""
    a = W_SUN * np.asarray(t_s, dtype=float)
    return np.stack([-A_SUN * np.cos(a), -A_SUN * np.sin(a)], axis=-1)


def moon_state(theta0_deg, t_s):
    """Moon ECI state [x, y, vx, vy] (km, km/s) at t_s seconds after departure.

    Works for scalar or array t_s (the state is on the last axis).
    """
    th = math.radians(theta0_deg) + W_MOON * np.asarray(t_s, dtype=float)
    c, s = np.cos(th), np.sin(th)
    v = W_MOON * A_MOON
    return np.stack([A_MOON * c, A_MOON * s, -v * s, v * c], axis=-1)


# ---------------------------------------------------------------------------
# Equations of motion
# ---------------------------------------------------------------------------
def battin_f(q):
    """Battin's f(q) = (1 + q)^(3/2) - 1, evaluated without cancellation."""
    return q * (3.0 + q * (3.0 + q)) / (1.0 + (1.0 + q) ** 1.5)


def solar_tide(t, x, y):
    """Solar tidal acceleration -muS (d/|d|^3 + rS/|rS|^3), d = r - rS (km/s^2).

    Written with Battin's f(q): with q = r.(r - 2 rS)/|rS|^2 one has |d|^2 = |rS|^2 (1 + q) and

        d/|d|^3 + rS/|rS|^3 = (r + f(q) rS) / |d|^3 ,

    which has no difference of two nearly equal ~6e-6 km/s^2 terms.
    """
    a = W_SUN * t
    xs = -A_SUN * math.cos(a)
    ys = -A_SUN * math.sin(a)
    rs2 = xs * xs + ys * ys
    q = (x * (x - 2.0 * xs) + y * (y - 2.0 * ys)) / rs2
    fq = battin_f(q)
    dx, dy = x - xs, y - ys
    d2 = dx * dx + dy * dy
    kd = -MU_SUN / (d2 * math.sqrt(d2))
    return kd * (x + fq * xs), kd * (y + fq * ys)


def acceleration(t, x, y):
    """ECI acceleration (km/s^2) at position (x, y) km and time t s: Earth + solar tide."""
    r2 = x * x + y * y
    ke = -MU_EARTH / (r2 * math.sqrt(r2))
    tx, ty = solar_tide(t, x, y)
    return ke * x + tx, ke * y + ty


def rhs(t, s):
    """Right-hand side of the first-order system s = [x, y, vx, vy]."""
    ax, ay = acceleration(t, s[0], s[1])
    return np.array([s[2], s[3], ax, ay])


def rhs_vec(t, s):
    """Vectorised right-hand side: s has shape (4, n) (scipy's vectorized=True)."""
    x, y = s[0], s[1]
    a = W_SUN * t
    xs = -A_SUN * math.cos(a)
    ys = -A_SUN * math.sin(a)
    r2 = x * x + y * y
    ke = -MU_EARTH / (r2 * np.sqrt(r2))
    q = (x * (x - 2.0 * xs) + y * (y - 2.0 * ys)) / (xs * xs + ys * ys)
    fq = battin_f(q)
    dx, dy = x - xs, y - ys
    d2 = dx * dx + dy * dy
    kd = -MU_SUN / (d2 * np.sqrt(d2))
    return np.array([s[2], s[3], ke * x + kd * (x + fq * xs), ke * y + kd * (y + fq * ys)])


# ---------------------------------------------------------------------------
# Departure on the v-infinity globe
# ---------------------------------------------------------------------------
def departure_lon_deg(departure: str) -> float:
    if departure == "o":
        return 90.0
    if departure == "i":
        return -90.0
    raise ValueError(f"departure must be 'i' or 'o', got {departure!r}")


def initial_state(vinf_kms, theta0_deg, departure, lat_deg):
    """ECI state at departure (SPEC §2): r0 = rM(0),

    v0 = vM(0) + vinf [cos(lat) sin(lon) Rhat + sin(lat) Vhat],
    lon = +90 deg for departure 'o', -90 deg for 'i'.
    """
    m = moon_state(theta0_deg, 0.0)
    rhat = m[:2] / np.linalg.norm(m[:2])
    vhat = m[2:] / np.linalg.norm(m[2:])
    lat = math.radians(lat_deg)
    lon = math.radians(departure_lon_deg(departure))
    dv = vinf_kms * (math.cos(lat) * math.sin(lon) * rhat + math.sin(lat) * vhat)
    return np.array([m[0], m[1], m[2] + dv[0], m[3] + dv[1]])


def atol_array(rtol):
    """Per-component absolute tolerance: rtol times a typical magnitude."""
    return np.array([rtol * POS_SCALE, rtol * POS_SCALE, rtol * VEL_SCALE, rtol * VEL_SCALE])


# ---------------------------------------------------------------------------
# Propagation
# ---------------------------------------------------------------------------
def propagate_state(s0, t0_s, t1_s, rtol=1e-13, atol=None, dense_output=False, t_eval=None):
    """Integrate an ECI state from t0_s to t1_s with DOP853; returns scipy's OdeResult."""
    if atol is None:
        atol = atol_array(rtol)
    sol = solve_ivp(rhs, (t0_s, t1_s), np.asarray(s0, dtype=float), method="DOP853",
                    rtol=rtol, atol=atol, dense_output=dense_output, t_eval=t_eval)
    if sol.status != 0:
        raise RuntimeError(f"integration failed: {sol.message}")
    return sol


def propagate_final(vinf_kms, theta0_deg, departure, lat_deg, tof_days, rtol=1e-13, atol=None):
    """Propagate a departure to t = TOF.

    Returns (state, miss_km, steps, nfev): the final ECI state [x, y, vx, vy] (km, km/s),
    the distance |r(TOF) - rM(TOF)| (km), the number of accepted steps and the number of
    right-hand-side evaluations.
    """
    s0 = initial_state(vinf_kms, theta0_deg, departure, lat_deg)
    t1 = tof_days * DAY
    sol = propagate_state(s0, 0.0, t1, rtol=rtol, atol=atol)
    sf = sol.y[:, -1].copy()
    m = moon_state(theta0_deg, t1)
    miss = float(math.hypot(sf[0] - m[0], sf[1] - m[1]))
    return sf, miss, int(sol.t.size - 1), int(sol.nfev)


def propagate_dense(vinf_kms, theta0_deg, departure, lat_deg, tof_days, rtol=1e-13, atol=None):
    """Propagate to TOF with dense output; returns scipy's OdeResult (time in seconds)."""
    s0 = initial_state(vinf_kms, theta0_deg, departure, lat_deg)
    return propagate_state(s0, 0.0, tof_days * DAY, rtol=rtol, atol=atol, dense_output=True)


# ---------------------------------------------------------------------------
# Frames and the Jacobi integral
# ---------------------------------------------------------------------------
def eci_to_se_rot(t_s, state):
    """ECI state(s) -> Earth-centred frame rotating at wS with the Sun fixed on -x.

    state has shape (4,) or (n, 4); t_s is a scalar or an array of length n.
    """
    st = np.asarray(state, dtype=float)
    t = np.asarray(t_s, dtype=float)
    a = W_SUN * t
    c, s = np.cos(a), np.sin(a)
    x, y, vx, vy = st[..., 0], st[..., 1], st[..., 2], st[..., 3]
    xr = c * x + s * y
    yr = -s * x + c * y
    # v_rot = R(-wS t) v - wS z x r_rot
    vxr = c * vx + s * vy + W_SUN * yr
    vyr = -s * vx + c * vy - W_SUN * xr
    return np.stack([xr, yr, vxr, vyr], axis=-1)


def solar_tide_potential(x, y):
    """T = 1/|d| - 1/aS + x/aS^2 with d = (x + aS, y), written without cancellation.

    With D2 = |d|^2 - aS^2 = 2 aS x + x^2 + y^2 and |d| computed as usual,

        T = -rho^2 / (aS |d| (aS + |d|)) + x D2 (1 + aS/(aS + |d|)) / (aS^2 |d| (aS + |d|)),

    which tends to (3 x^2 - rho^2) / (2 aS^3) near the Earth.
    """
    rho2 = x * x + y * y
    d2p = 2.0 * A_SUN * x + rho2
    d = np.sqrt((x + A_SUN) ** 2 + y * y)
    den = d * (A_SUN + d)
    return -rho2 / (A_SUN * den) + x * d2p * (1.0 + A_SUN / (A_SUN + d)) / (A_SUN**2 * den)


def jacobi_tidal(t_s, state):
    """Jacobi integral without its constant 2 muS/aS:

    C - 2 muS/aS = wS^2 (x^2+y^2) + 2 muE/r + 2 muS T - (x'^2 + y'^2),

    in the rotating frame of SPEC §1; this is the form to use for conservation tests.
    """
    rot = eci_to_se_rot(t_s, state)
    x, y, vx, vy = rot[..., 0], rot[..., 1], rot[..., 2], rot[..., 3]
    rho2 = x * x + y * y
    return (W_SUN**2 * rho2 + 2.0 * MU_EARTH / np.sqrt(rho2)
            + 2.0 * MU_SUN * solar_tide_potential(x, y) - (vx * vx + vy * vy))


def jacobi(t_s, state):
    """Jacobi integral of SPEC §1 (km^2/s^2), for an ECI state at time t_s:

    C = wS^2 (x^2+y^2) + 2 muE/r + 2 muS/|r - rS| + 2 muS x/aS^2 - (x'^2 + y'^2)

    in the frame rotating at wS with the Earth at the origin and the Sun fixed at (-aS, 0).
    The solar part is grouped as 2 muS (1/|d| - 1/aS + x/aS^2) + 2 muS/aS.
    """
    return jacobi_tidal(t_s, state) + 2.0 * MU_SUN / A_SUN


def tisserand_k(vinf_kms, lat_deg):
    """K = c vinf sin(lat) + vinf^2/2 with c = (wM - wS) aM (SPEC §7)."""
    c = (W_MOON - W_SUN) * A_MOON
    return c * vinf_kms * math.sin(math.radians(lat_deg)) + 0.5 * vinf_kms**2


# ---------------------------------------------------------------------------
# Benchmark transfers (SPEC §7 peers)
# ---------------------------------------------------------------------------
TRANSFER_A = dict(vinf_kms=1.2, theta0_deg=60.0, departure="o",
                  lat_deg=-18.971629169184, tof_days=81.058874902232)
TRANSFER_B = dict(vinf_kms=1.2, theta0_deg=60.0, departure="i",
                  lat_deg=-33.085975799239, tof_days=78.923854927461)
TRANSFERS = {"a": TRANSFER_A, "b": TRANSFER_B}


def _main():
    import time
    np.set_printoptions(precision=15)
    for name, tr in TRANSFERS.items():
        t0 = time.perf_counter()
        sf, miss, steps, nfev = propagate_final(**tr, rtol=1e-13)
        dt = time.perf_counter() - t0
        sol = propagate_dense(**tr, rtol=1e-13)
        tt = np.linspace(0.0, tr["tof_days"] * DAY, 4001)
        yy = sol.sol(tt).T
        rr = np.hypot(yy[:, 0], yy[:, 1])
        cj = jacobi_tidal(tt, yy)
        print(f"transfer ({name}): {tr}")
        print(f"  final ECI state [x, y, vx, vy] = "
              f"[{sf[0]:.9f}, {sf[1]:.9f}, {sf[2]:.12f}, {sf[3]:.12f}]")
        print(f"  miss = {miss:.3e} km, steps = {steps}, nfev = {nfev}, {dt:.3f} s")
        print(f"  min |r| = {rr.min():.1f} km, max |r| = {rr.max():.1f} km, "
              f"Jacobi drift = {np.ptp(cj):.2e} km^2/s^2")


if __name__ == "__main__":
    _main()
