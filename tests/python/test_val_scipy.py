"""Validation of moonhop against the independent scipy reference (scripts/reference/model.py).

The reference integrates the SPEC §1 model in the Earth-centred inertial frame with
scipy's DOP853 at rtol 1e-13 (per-component atol), whose own error on these cases is
below ~2e-4 km in position and ~2e-9 km/s in velocity (checked against heyoka at tol 1e-15).

These tests require the compiled moonhop binding: they fail (they do not skip) if it is
missing.
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

_HERE = os.path.dirname(os.path.abspath(__file__))
_REPO = os.path.dirname(os.path.dirname(_HERE))
sys.path.insert(0, os.path.join(_REPO, "scripts", "reference"))
import model as ref  # noqa: E402

try:
    import moonhop as _moonhop
    _IMPORT_ERROR = None
except Exception as exc:  # noqa: BLE001
    _moonhop = None
    _IMPORT_ERROR = f"{type(exc).__name__}: {exc}"

POS_TOL_KM = 2e-3
VEL_TOL_KMS = 1e-8
RTOL = 1e-13
SEED = 20240611
N_PAIRS = 20           # random (lat, tof) pairs per (vinf, departure)
N_DRAW = 30            # drawn before screening out close Earth passes
R_SCREEN_KM = 8000.0   # pairs passing closer than this to the Earth centre are not used


@pytest.fixture(scope="module")
def mh():
    if _moonhop is None:
        pytest.fail(f"moonhop is not importable ({_IMPORT_ERROR}); build the binding first")
    return _moonhop


def _final_from_df(df, i=0):
    return np.array([float(df["x_km"][i]), float(df["y_km"][i]),
                     float(df["vx_kms"][i]), float(df["vy_kms"][i])])


def _check_final(mine, theirs, what):
    dr = math.hypot(mine[0] - theirs[0], mine[1] - theirs[1])
    dv = math.hypot(mine[2] - theirs[2], mine[3] - theirs[3])
    assert dr <= POS_TOL_KM, f"{what}: position differs by {dr:.3e} km"
    assert dv <= VEL_TOL_KMS, f"{what}: velocity differs by {dv:.3e} km/s"


# ---------------------------------------------------------------------------
# (i) final states
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["a", "b"])
def test_val_scipy_benchmark_transfer_final_state(mh, name):
    tr = ref.TRANSFERS[name]
    sf, miss, _, _ = ref.propagate_final(**tr, rtol=RTOL)
    assert miss < 1e-3, f"reference itself misses the Moon by {miss} km"
    df = mh.propagate_final(tr["vinf_kms"], tr["theta0_deg"], tr["departure"],
                            np.array([tr["lat_deg"]]), np.array([tr["tof_days"]]))
    for col in ("lat_deg", "tof_days", "x_km", "y_km", "vx_kms", "vy_kms", "miss_km", "steps"):
        assert col in df.columns, f"column {col} missing from propagate_final output"
    assert df.height == 1
    _check_final(_final_from_df(df), sf, f"transfer ({name})")
    assert float(df["miss_km"][0]) < 1e-3
    assert abs(float(df["miss_km"][0]) - miss) < POS_TOL_KM
    assert int(df["steps"][0]) > 0


def _screen(vinf, theta0, dep, lat, tof):
    """True if the trajectory stays beyond R_SCREEN_KM from the Earth (cheap rtol-1e-9 run)."""
    s0 = ref.initial_state(vinf, theta0, dep, lat)

    def near_earth(t, s):
        return s[0] * s[0] + s[1] * s[1] - R_SCREEN_KM**2

    near_earth.terminal = True
    sol = solve_ivp(ref.rhs, (0.0, tof * ref.DAY), s0, method="DOP853", rtol=1e-9,
                    atol=ref.atol_array(1e-9), events=near_earth)
    return sol.status == 0


def _random_cases(vinf, dep):
    rng = np.random.default_rng([SEED, int(vinf * 10), ord(dep)])
    cases = []
    for _ in range(N_DRAW):
        lat = float(rng.uniform(-90.0, 90.0))
        tof = float(rng.uniform(5.0, 200.0))
        theta0 = float(rng.uniform(0.0, 360.0))
        if _screen(vinf, theta0, dep, lat, tof):
            cases.append((theta0, lat, tof))
        if len(cases) == N_PAIRS:
            break
    return cases


@pytest.mark.parametrize("vinf", [0.6, 1.2])
@pytest.mark.parametrize("dep", ["i", "o"])
def test_val_scipy_random_final_states(mh, vinf, dep):
    cases = _random_cases(vinf, dep)
    assert len(cases) >= 10, "screening left too few cases"
    # one theta0 per case: call with length-1 arrays
    failures = []
    for theta0, lat, tof in cases:
        sf, _, _, _ = ref.propagate_final(vinf, theta0, dep, lat, tof, rtol=RTOL)
        df = mh.propagate_final(vinf, theta0, dep, np.array([lat]), np.array([tof]))
        mine = _final_from_df(df)
        dr = math.hypot(*(mine[:2] - sf[:2]))
        dv = math.hypot(*(mine[2:] - sf[2:]))
        if dr > POS_TOL_KM or dv > VEL_TOL_KMS:
            failures.append(f"theta0 {theta0:.6f} lat {lat:.6f} tof {tof:.6f}: "
                            f"dr {dr:.3e} km, dv {dv:.3e} km/s")
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("dep", ["i", "o"])
def test_val_scipy_batch_matches_single(mh, dep):
    """A batch with one theta0 agrees with the reference row by row (order preserved)."""
    vinf, theta0 = 0.6, 137.0
    lats = np.array([-50.0, -10.0, 25.0, 70.0])
    tofs = np.array([40.0, 90.0, 15.0, 120.0])
    df = mh.propagate_final(vinf, theta0, dep, lats, tofs)
    assert df.height == len(lats)
    np.testing.assert_allclose(df["lat_deg"].to_numpy(), lats, rtol=0, atol=1e-12)
    np.testing.assert_allclose(df["tof_days"].to_numpy(), tofs, rtol=0, atol=1e-12)
    for i, (lat, tof) in enumerate(zip(lats, tofs)):
        sf, _, _, _ = ref.propagate_final(vinf, theta0, dep, float(lat), float(tof), rtol=RTOL)
        _check_final(_final_from_df(df, i), sf, f"batch row {i} (lat {lat}, tof {tof})")


# ---------------------------------------------------------------------------
# (ii) trajectory output
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["a", "b"])
def test_val_scipy_propagate_eci_points(mh, name):
    tr = ref.TRANSFERS[name]
    n = 50
    df = mh.propagate(tr["vinf_kms"], tr["theta0_deg"], tr["departure"], tr["lat_deg"],
                      tr["tof_days"], frame="eci", n_points=n)
    for col in ("t_days", "x_km", "y_km", "vx_kms", "vy_kms"):
        assert col in df.columns, f"column {col} missing from propagate output"
    assert df.height == n
    t_days = df["t_days"].to_numpy()
    assert np.all(np.diff(t_days) > 0.0)
    assert abs(t_days[0]) < 1e-12
    assert abs(t_days[-1] - tr["tof_days"]) < 1e-9
    sol = ref.propagate_dense(**tr, rtol=RTOL)
    y = sol.sol(t_days * ref.DAY)
    dr = np.hypot(df["x_km"].to_numpy() - y[0], df["y_km"].to_numpy() - y[1])
    dv = np.hypot(df["vx_kms"].to_numpy() - y[2], df["vy_kms"].to_numpy() - y[3])
    assert dr.max() <= POS_TOL_KM, f"position differs by up to {dr.max():.3e} km"
    # dense-output interpolation error of the reference near perigee is larger in velocity
    assert dv.max() <= 1e-7, f"velocity differs by up to {dv.max():.3e} km/s"
    # first row is the departure state
    s0 = ref.initial_state(tr["vinf_kms"], tr["theta0_deg"], tr["departure"], tr["lat_deg"])
    first = np.array([df[c][0] for c in ("x_km", "y_km", "vx_kms", "vy_kms")], dtype=float)
    np.testing.assert_allclose(first, s0, rtol=0, atol=1e-9)


# ---------------------------------------------------------------------------
# (iii) sanity of the reference itself
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("case", [
    ref.TRANSFER_A, ref.TRANSFER_B,
    dict(vinf_kms=0.6, theta0_deg=200.0, departure="o", lat_deg=-40.0, tof_days=200.0),
])
def test_val_scipy_jacobi_conserved(case):
    sol = ref.propagate_dense(**case, rtol=RTOL)
    tt = np.linspace(0.0, case["tof_days"] * ref.DAY, 2001)
    tt = np.union1d(tt, sol.t)   # include the step points (no interpolation error there)
    cj = ref.jacobi_tidal(tt, sol.sol(tt).T)
    assert np.ptp(cj) < 1e-9, f"Jacobi integral varies by {np.ptp(cj):.3e} km^2/s^2"
    full = ref.jacobi(tt, sol.sol(tt).T)
    assert abs(np.ptp(full) - np.ptp(cj)) < 1e-9


def test_val_scipy_jacobi_formula():
    """The grouped (cancellation-free) Jacobi integral equals the plain formula of SPEC §1,
    and at departure differs from the Moon's own value by -2K (SPEC §7)."""
    rng = np.random.default_rng(SEED)
    for _ in range(20):
        t = rng.uniform(0.0, 200.0 * ref.DAY)
        st = np.array([rng.uniform(-1e6, 1e6), rng.uniform(-1e6, 1e6),
                       rng.uniform(-2, 2), rng.uniform(-2, 2)])
        rot = ref.eci_to_se_rot(t, st)
        x, y, vx, vy = (np.longdouble(v) for v in rot)
        aS = np.longdouble(ref.A_SUN)
        d = np.sqrt((x + aS) ** 2 + y * y)
        plain = (np.longdouble(ref.W_SUN) ** 2 * (x * x + y * y)
                 + 2 * np.longdouble(ref.MU_EARTH) / np.sqrt(x * x + y * y)
                 + 2 * np.longdouble(ref.MU_SUN) * (1 / d + x / aS**2) - (vx * vx + vy * vy))
        assert abs(float(plain) - float(ref.jacobi(t, st))) < 1e-10
    for vinf, lat, dep, th in [(0.6, 30.0, "o", 10.0), (1.2, -70.0, "i", 250.0)]:
        s0 = ref.initial_state(vinf, th, dep, lat)
        cm = ref.jacobi_tidal(0.0, ref.moon_state(th, 0.0))
        k = -(ref.jacobi_tidal(0.0, s0) - cm) / 2.0
        assert abs(k - ref.tisserand_k(vinf, lat)) < 1e-12


def test_val_scipy_tide_cancellation_free():
    """Battin's form of the solar tide equals the direct difference evaluated in extended
    precision, to round-off of the tide itself (not of the ~6e-6 km/s^2 terms it is made of)."""
    rng = np.random.default_rng(SEED + 1)
    L = np.longdouble
    if np.finfo(L).eps > 1e-18:
        pytest.skip("no extended precision long double on this platform")
    for _ in range(20):
        t = rng.uniform(0.0, 200.0 * ref.DAY)
        x, y = rng.uniform(-2e6, 2e6, size=2)
        tx, ty = ref.solar_tide(t, x, y)
        xs, ys = (L(v) for v in ref.sun_position(t))
        X, Y = L(x), L(y)
        d3 = ((X - xs) ** 2 + (Y - ys) ** 2) ** L(1.5)
        s3 = (xs * xs + ys * ys) ** L(1.5)
        ex = -L(ref.MU_SUN) * ((X - xs) / d3 + xs / s3)
        ey = -L(ref.MU_SUN) * ((Y - ys) / d3 + ys / s3)
        scale = math.hypot(float(ex), float(ey))
        assert math.hypot(tx - float(ex), ty - float(ey)) < 1e-14 * scale
