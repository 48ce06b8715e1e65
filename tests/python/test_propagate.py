"""Tests of moonhop.propagate and moonhop.propagate_final (shapes, frames, accuracy, STM).

Expected values come from SPEC §1-2 formulas re-implemented in conftest.py (`spec`), from
transfers solved independently with heyoka (`val_heyoka_*`), or from moonhop itself under a
different path (`regress_*`).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import polars as pl
import pytest

import moonhop
from moonhop import _moonhop

#: Converged-transfer criterion of SPEC §4, km.
MISS_TOL_KM = 1e-3
#: Position agreement of two evaluations of one exact formula, km.
SAME_POS_KM = 1e-9
#: Velocity agreement of two evaluations of one exact formula, km/s.
SAME_VEL_KMS = 1e-15
#: STM against central differences of propagate_final, relative.
STM_FD_REL = 1e-5
#: Latitude step of the central differences, degrees.
FD_STEP_DEG = 1e-4
#: Conservation of the Jacobi integral along a propagation, km^2/s^2.
JACOBI_TOL = 1e-8

STATE = ["x_km", "y_km", "vx_kms", "vy_kms"]
STM = [f"stm_{i}{j}" for i in range(4) for j in range(4)]


def _args(tr):
    return tr["vinf_kms"], tr["theta0_deg"], tr["departure"]


def _final(tr, **kw):
    return moonhop.propagate_final(*_args(tr), tr["lat_deg"], tr["tof_days"], **kw)


def _state(df, row):
    return np.array([df[c][row] for c in STATE], dtype=float)


def _stm(df, row):
    return np.array([df[c][row] for c in STM], dtype=float).reshape(4, 4)


# ---------------------------------------------------------------------------
# shapes, columns, dtypes
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("stm", [False, True])
def test_propagate_columns_and_dtypes(transfer_a, stm):
    df = moonhop.propagate(**transfer_a, n_points=7, stm=stm)
    assert isinstance(df, pl.DataFrame)
    assert df.columns == ["t_days", *STATE] + (STM if stm else [])
    assert df.height == 7
    assert all(dt == pl.Float64 for dt in df.dtypes)


@pytest.mark.parametrize("stm", [False, True])
def test_propagate_final_columns_and_dtypes(transfer_a, stm):
    df = moonhop.propagate_final(*_args(transfer_a), np.array([-20.0, -18.97, 10.0]),
                                 np.array([5.0, 81.0, 30.0]), stm=stm)
    assert isinstance(df, pl.DataFrame)
    assert df.columns == ["lat_deg", "tof_days", *STATE, "miss_km", "steps"] + (STM if stm else [])
    assert df.height == 3
    assert df.schema["steps"] == pl.Int64
    assert all(dt == pl.Float64 for c, dt in df.schema.items() if c != "steps")
    assert (df["steps"] > 0).all()
    assert df["lat_deg"].to_list() == [-20.0, -18.97, 10.0]
    assert df["tof_days"].to_list() == [5.0, 81.0, 30.0]


def test_raw_propagate_returns_arrays_and_scalars(transfer_a, spec):
    out = _moonhop.propagate(**transfer_a, n_points=4)
    assert set(out) == {"t_days", *STATE, "jacobi", "steps"}
    for c in ["t_days", *STATE]:
        assert isinstance(out[c], np.ndarray) and out[c].dtype == np.float64 and out[c].shape == (4,)
    assert isinstance(out["steps"], int) and out["steps"] > 0
    assert isinstance(out["jacobi"], float)
    # The Jacobi constant of the departure state, from SPEC §1 (rotating velocity v - w x r).
    s0 = spec.departure_eci(*_args(transfer_a), transfer_a["lat_deg"])
    rot = np.array([s0[0], s0[1], s0[2] + spec.w_sun * s0[1], s0[3] - spec.w_sun * s0[0]])
    assert abs(out["jacobi"] - spec.jacobi_se_rot(rot)[0]) < 1e-9


def test_raw_propagate_final_dtypes(transfer_a):
    out = _moonhop.propagate_final(*_args(transfer_a), np.array([1.0, 2.0]), np.array([3.0, 4.0]), stm=True)
    assert set(out) == {"lat_deg", "tof_days", *STATE, "miss_km", "steps", *STM}
    assert out["steps"].dtype == np.int64
    assert all(out[c].dtype == np.float64 and out[c].shape == (2,) for c in out if c != "steps")


def test_sample_times_are_equally_spaced_and_end_at_tof(transfer_a):
    n = 101
    t = moonhop.propagate(**transfer_a, n_points=n)["t_days"].to_numpy()
    assert t[0] == 0.0
    assert t[-1] == transfer_a["tof_days"]
    np.testing.assert_allclose(np.diff(t), transfer_a["tof_days"] / (n - 1), rtol=1e-12)


def test_two_points_are_the_ends(transfer_a, spec):
    df = moonhop.propagate(**transfer_a, n_points=2)
    assert df["t_days"].to_list() == [0.0, transfer_a["tof_days"]]
    np.testing.assert_allclose(_state(df, 0), spec.departure_eci(*_args(transfer_a), transfer_a["lat_deg"]),
                               rtol=0, atol=SAME_POS_KM)


# ---------------------------------------------------------------------------
# accuracy against independent solutions
# ---------------------------------------------------------------------------
def test_val_heyoka_transfer_lands_on_the_moon(transfer, spec):
    df = _final(transfer)
    assert df["miss_km"][0] < MISS_TOL_KM
    # miss_km is the distance to SPEC's rM(TOF).
    m = spec.moon_eci(transfer["theta0_deg"], np.array(transfer["tof_days"]))
    s = _state(df, 0)
    assert abs(math.hypot(s[0] - m[0], s[1] - m[1]) - df["miss_km"][0]) < SAME_POS_KM
    traj = moonhop.propagate(**transfer, n_points=50)
    s = _state(traj, -1)
    assert math.hypot(s[0] - m[0], s[1] - m[1]) < MISS_TOL_KM


def test_val_heyoka_transfer_lands_on_the_moon_with_tighter_rtol(transfer):
    df = _final(transfer, rtol=1e-13)
    assert df["miss_km"][0] < MISS_TOL_KM
    assert df["steps"][0] > _final(transfer)["steps"][0]


def test_regress_last_sample_is_the_final_state(transfer):
    traj = moonhop.propagate(**transfer, n_points=33)
    fin = _final(transfer, simd=False)
    np.testing.assert_array_equal(_state(traj, -1), _state(fin, 0))
    # The lane-parallel integrator: same method, another operation order.
    fast = _final(transfer)
    np.testing.assert_allclose(_state(fast, 0)[:2], _state(fin, 0)[:2], rtol=0, atol=1e-6)
    np.testing.assert_allclose(_state(fast, 0)[2:], _state(fin, 0)[2:], rtol=0, atol=1e-11)
    traj_stm = moonhop.propagate(**transfer, n_points=33, stm=True)
    fin_stm = _final(transfer, stm=True)
    np.testing.assert_array_equal(_state(traj_stm, -1), _state(fin, 0))
    np.testing.assert_array_equal(_stm(traj_stm, -1), _stm(fin_stm, 0))
    np.testing.assert_array_equal(_state(traj_stm, 5), _state(traj, 5))


def test_steps_agree_between_the_two_functions(transfer):
    raw = _moonhop.propagate(**transfer, n_points=10)
    assert raw["steps"] == _final(transfer)["steps"][0]


def test_jacobi_integral_is_conserved_in_se_rot(transfer, spec):
    raw = _moonhop.propagate(**transfer, n_points=400, frame="se-rot")
    s = np.stack([raw[c] for c in STATE], axis=1)
    c = spec.jacobi_se_rot(s)
    assert np.ptp(c) < JACOBI_TOL
    assert abs(c[0] - raw["jacobi"]) < 1e-9


# ---------------------------------------------------------------------------
# frames
# ---------------------------------------------------------------------------
def test_frames_at_departure(transfer, spec):
    eci = moonhop.propagate(**transfer, n_points=5, frame="eci")
    se = moonhop.propagate(**transfer, n_points=5, frame="se-rot")
    moon = moonhop.propagate(**transfer, n_points=5, frame="moon-rot")
    m0 = spec.moon_eci(transfer["theta0_deg"], np.array(0.0))
    # eci: the spacecraft starts at the Moon's position, with SPEC's departure velocity.
    np.testing.assert_allclose(_state(eci, 0)[:2], m0[:2], rtol=0, atol=SAME_POS_KM)
    np.testing.assert_allclose(_state(eci, 0)[2:], spec.departure_eci(*_args(transfer), transfer["lat_deg"])[2:],
                               rtol=0, atol=SAME_VEL_KMS)
    # se-rot and eci coincide in position at t = 0; velocities differ by w_sun x r.
    np.testing.assert_allclose(_state(se, 0)[:2], _state(eci, 0)[:2], rtol=0, atol=SAME_POS_KM)
    s, e = _state(se, 0), _state(eci, 0)
    np.testing.assert_allclose(s[2:], [e[2] + spec.w_sun * e[1], e[3] - spec.w_sun * e[0]],
                               rtol=0, atol=SAME_VEL_KMS)
    # moon-rot: the Moon (hence the departure point) sits at (aM, 0).
    np.testing.assert_allclose(_state(moon, 0)[:2], [spec.a_moon, 0.0], rtol=0, atol=SAME_POS_KM)


def test_frames_agree_along_the_trajectory(transfer, spec):
    n = 60
    eci = moonhop.propagate(**transfer, n_points=n, frame="eci")
    se = moonhop.propagate(**transfer, n_points=n, frame="se-rot")
    moon = moonhop.propagate(**transfer, n_points=n, frame="moon-rot")
    t = eci["t_days"].to_numpy()
    r_eci = np.stack([eci["x_km"], eci["y_km"]], axis=1)
    # |r| is frame-independent.
    for df in (se, moon):
        np.testing.assert_allclose(np.hypot(df["x_km"], df["y_km"]), np.hypot(*r_eci.T), rtol=1e-13)
    # se-rot is eci rotated by -w_sun t.
    ang = spec.w_sun * t * spec.day_s
    x_se = np.cos(ang) * r_eci[:, 0] + np.sin(ang) * r_eci[:, 1]
    y_se = -np.sin(ang) * r_eci[:, 0] + np.cos(ang) * r_eci[:, 1]
    np.testing.assert_allclose(se["x_km"], x_se, rtol=0, atol=1e-6)
    np.testing.assert_allclose(se["y_km"], y_se, rtol=0, atol=1e-6)
    # In moon-rot the Moon is fixed at (aM, 0): the distance to it matches the eci one.
    m = spec.moon_eci(transfer["theta0_deg"], t)
    d_eci = np.hypot(r_eci[:, 0] - m[:, 0], r_eci[:, 1] - m[:, 1])
    d_moon = np.hypot(moon["x_km"].to_numpy() - spec.a_moon, moon["y_km"].to_numpy())
    np.testing.assert_allclose(d_moon, d_eci, rtol=1e-9, atol=1e-6)
    # ... and the transfer ends on it.
    assert d_moon[-1] < MISS_TOL_KM


# ---------------------------------------------------------------------------
# parallel execution
# ---------------------------------------------------------------------------
def _batch(threads):
    lats = np.linspace(-85.0, 85.0, 24)
    tofs = np.linspace(5.0, 120.0, 24)[::-1].copy()
    return moonhop.propagate_final(0.6, 137.0, "i", lats, tofs, stm=True, threads=threads)


def test_regress_threads_do_not_change_results():
    one = _batch(1)
    assert one.equals(_batch(2))
    assert one.equals(_batch(None))


def test_regress_batch_rows_equal_single_calls():
    batch = _batch(2)
    for k in (0, 7, 23):
        single = moonhop.propagate_final(0.6, 137.0, "i", batch["lat_deg"][k], batch["tof_days"][k], stm=True)
        assert single.equals(batch[k])


def test_concurrent_calls_from_python_threads():
    with ThreadPoolExecutor(max_workers=3) as ex:
        results = list(ex.map(lambda _: _batch(1), range(3)))
    assert all(r.equals(results[0]) for r in results)


# ---------------------------------------------------------------------------
# argument forms
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("lat, tof", [
    ([10.0, 20.0], [30.0, 40.0]),
    ((10.0, 20.0), (30.0, 40.0)),
    (np.array([10, 20]), np.array([30, 40])),          # integer arrays
    (np.array([10.0, 99.0, 20.0])[::2], np.array([30.0, 40.0])),   # strided view
    (np.array([10.0, 20.0], dtype=np.float32), [30, 40]),
])
def test_propagate_final_accepts_sequences(lat, tof):
    ref = moonhop.propagate_final(0.9, 10.0, "o", np.array([10.0, 20.0]), np.array([30.0, 40.0]))
    assert moonhop.propagate_final(0.9, 10.0, "o", lat, tof).equals(ref)


def test_propagate_final_broadcasts_scalars():
    lats = np.array([-5.0, 0.0, 5.0])
    df = moonhop.propagate_final(0.9, 10.0, "o", lats, 30)
    assert df.height == 3 and df["tof_days"].to_list() == [30.0] * 3
    df = moonhop.propagate_final(0.9, 10.0, "o", 5.0, [10.0, 30.0])
    assert df["lat_deg"].to_list() == [5.0, 5.0]
    assert df[1].equals(moonhop.propagate_final(0.9, 10.0, "o", 5, 30.0))
    assert moonhop.propagate_final(0.9, 10.0, "o", np.float64(5.0), np.array(30.0)).height == 1


def test_propagate_final_empty_input_gives_empty_frame():
    df = moonhop.propagate_final(0.9, 10.0, "o", [], [], stm=True)
    assert df.height == 0
    assert df.columns == ["lat_deg", "tof_days", *STATE, "miss_km", "steps", *STM]


def test_propagate_accepts_ints_and_numpy_scalars(transfer_a):
    a = moonhop.propagate(1.2, 60, "o", -18, 81, n_points=3)
    b = moonhop.propagate(np.float64(1.2), np.int64(60), "o", -18.0, 81.0, n_points=np.int64(3))
    assert a.equals(b)


# ---------------------------------------------------------------------------
# state transition matrix
# ---------------------------------------------------------------------------
def test_stm_is_identity_at_departure(transfer_a):
    df = moonhop.propagate(**transfer_a, n_points=3, stm=True)
    np.testing.assert_allclose(_stm(df, 0), np.eye(4), rtol=0, atol=1e-15)


def test_stm_matches_central_differences_in_latitude(transfer, spec):
    """d(final eci state)/d(lat) by central differences equals STM x d(initial state)/d(lat)."""
    args, lat, tof = _args(transfer), transfer["lat_deg"], transfer["tof_days"]
    phi = _stm(_final(transfer, stm=True), 0)
    pred = phi @ spec.ddeparture_dlat_deg(*args, lat)
    pair = moonhop.propagate_final(*args, [lat - FD_STEP_DEG, lat + FD_STEP_DEG], tof)
    fd = (_state(pair, 1) - _state(pair, 0)) / (2.0 * FD_STEP_DEG)
    for part in (slice(0, 2), slice(2, 4)):
        rel = np.linalg.norm(fd[part] - pred[part]) / np.linalg.norm(pred[part])
        assert rel < STM_FD_REL, f"{part}: relative difference {rel:.2e}"


def test_stm_is_volume_preserving(transfer):
    # The flow is Hamiltonian: det(STM) = 1 (Liouville).
    phi = _stm(_final(transfer, stm=True), 0)
    assert abs(np.linalg.det(phi) - 1.0) < 1e-6


def test_stm_of_samples_matches_final_stm_at_each_time(transfer_a):
    traj = moonhop.propagate(**transfer_a, n_points=5, stm=True)
    tofs = traj["t_days"].to_numpy()[1:]
    fin = moonhop.propagate_final(*_args(transfer_a), transfer_a["lat_deg"], tofs, stm=True)
    for k in range(len(tofs)):
        # Different step sequences: agreement to integration accuracy, not bitwise.
        np.testing.assert_allclose(_stm(traj, k + 1), _stm(fin, k), rtol=1e-6, atol=1e-6)


def test_simd_final_states_do_not_depend_on_threads_and_match_the_sequential_path(transfer):
    n = 600  # more than two chunks of the batched call
    lat = np.linspace(transfer["lat_deg"] - 0.5, transfer["lat_deg"] + 0.5, n)
    one = moonhop.propagate_final(*_args(transfer), lat, transfer["tof_days"], threads=1)
    two = moonhop.propagate_final(*_args(transfer), lat, transfer["tof_days"], threads=2)
    assert one.equals(two)
    seq = moonhop.propagate_final(*_args(transfer), lat, transfer["tof_days"], threads=2, simd=False)
    assert (one["x_km"] - seq["x_km"]).abs().max() < 1e-5
    assert (one["y_km"] - seq["y_km"]).abs().max() < 1e-5
