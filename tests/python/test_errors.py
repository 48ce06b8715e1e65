"""Errors of the moonhop Python API: every bad input raises moonhop.InvalidInputError (a
MoonhopError and a ValueError), integrator failures raise moonhop.IntegrationError, and no
Rust panic (pyo3_runtime.PanicException, a BaseException) ever reaches Python."""

from __future__ import annotations

import math
import pickle
import re

import numpy as np
import pytest

import moonhop
from moonhop import _moonhop

GOOD = dict(vinf_kms=1.2, theta0_deg=60.0, departure="o", lat_deg=-18.97, tof_days=20.0)
NAN, INF = math.nan, math.inf
#: The longest propagation, days: 2^30 s (moonhop_core::propagate::MAX_TOF_S, README).
MAX_TOF_DAYS = 2**30 / 86400.0
#: A departure at rest in eci (v-infinity cancels the Moon's orbital speed aM wM, lat -90 deg)
#: at full Moon: it falls straight at the Earth's centre and the integrator fails (a step-size
#: underflow at 179 d) on valid input.
FREE_FALL = dict(vinf_kms=384400.0 * math.sqrt((398600.4418 + 4902.800066) / 384400.0**3), theta0_deg=0.0,
                 departure="o", lat_deg=-90.0, tof_days=400.0)


def _raises_invalid(fn, *args, match=None, **kwargs):
    """Call fn and check the error is an InvalidInputError, a MoonhopError and a ValueError."""
    with pytest.raises(moonhop.InvalidInputError, match=match) as info:
        fn(*args, **kwargs)
    assert isinstance(info.value, moonhop.MoonhopError)
    assert isinstance(info.value, ValueError)
    assert type(info.value).__name__ == "InvalidInputError"
    return info.value


def test_hierarchy():
    assert issubclass(moonhop.MoonhopError, Exception)
    assert issubclass(moonhop.InvalidInputError, moonhop.MoonhopError)
    assert issubclass(moonhop.InvalidInputError, ValueError)
    assert issubclass(moonhop.IntegrationError, moonhop.MoonhopError)
    assert not issubclass(moonhop.IntegrationError, ValueError)
    assert not issubclass(moonhop.MoonhopError, ValueError)
    assert moonhop.InvalidInputError is _moonhop.InvalidInputError
    for cls in (moonhop.MoonhopError, moonhop.InvalidInputError, moonhop.IntegrationError):
        assert cls.__module__ == "moonhop"
        assert cls.__doc__


@pytest.mark.parametrize("cls", ["MoonhopError", "InvalidInputError", "IntegrationError"])
def test_exceptions_pickle(cls):
    err = getattr(moonhop, cls)("message")
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is type(err) and back.args == ("message",)


BAD_PROPAGATE = [
    ("vinf_kms", NAN), ("vinf_kms", INF), ("vinf_kms", -INF), ("vinf_kms", -1.0), ("vinf_kms", 0.0),
    ("theta0_deg", NAN), ("theta0_deg", INF),
    ("lat_deg", 91.0), ("lat_deg", -90.0001), ("lat_deg", NAN), ("lat_deg", INF),
    ("tof_days", 0.0), ("tof_days", -1.0), ("tof_days", NAN), ("tof_days", INF), ("tof_days", 1e300),
    ("tof_days", 1e7), ("tof_days", 12427.5675),
    ("departure", "x"), ("departure", ""), ("departure", "I"), ("departure", "io"),
    ("frame", "ECI"), ("frame", "sun-rot"), ("frame", ""),
    ("n_points", 1), ("n_points", 0), ("n_points", -5), ("n_points", 10**6 + 1),
    ("rtol", 0.0), ("rtol", -1e-12), ("rtol", NAN), ("rtol", INF), ("rtol", 1.0),
]


@pytest.mark.parametrize("name, value", BAD_PROPAGATE, ids=[f"{n}={v!r}" for n, v in BAD_PROPAGATE])
@pytest.mark.parametrize("fn", [moonhop.propagate, _moonhop.propagate], ids=["df", "raw"])
def test_propagate_rejects(fn, name, value):
    err = _raises_invalid(fn, **{**GOOD, name: value})
    assert name in str(err)


@pytest.mark.parametrize("frame", ["se-rot", "moon-rot"])
def test_stm_needs_eci(frame):
    _raises_invalid(moonhop.propagate, **GOOD, frame=frame, stm=True, match="frame='eci'")


def test_extreme_but_valid_inputs_work():
    for lat in (-90.0, 90.0):
        assert moonhop.propagate(**{**GOOD, "lat_deg": lat}, n_points=2).height == 2
    assert moonhop.propagate(**{**GOOD, "theta0_deg": -720.0}, n_points=2).height == 2
    assert moonhop.propagate(**GOOD, n_points=10**6).height == 10**6


def _final(lat=(-18.97, 10.0), tof=(20.0, 30.0), **kw):
    args = dict(vinf_kms=1.2, theta0_deg=60.0, departure="o")
    args.update(kw)
    return moonhop.propagate_final(args.pop("vinf_kms"), args.pop("theta0_deg"), args.pop("departure"),
                                   np.asarray(lat, dtype=float), np.asarray(tof, dtype=float), **args)


@pytest.mark.parametrize("kw", [
    dict(vinf_kms=NAN), dict(vinf_kms=-1.0), dict(theta0_deg=INF), dict(departure="x"),
    dict(threads=0), dict(threads=-2), dict(rtol=0.0),
], ids=lambda kw: ",".join(f"{k}={v!r}" for k, v in kw.items()))
def test_propagate_final_rejects_shared_arguments(kw):
    _raises_invalid(_final, **kw)


def test_propagate_final_rejects_wrong_lengths():
    _raises_invalid(_final, lat=[1.0, 2.0, 3.0], tof=[10.0, 20.0], match="equal lengths")
    _raises_invalid(_moonhop.propagate_final, 1.2, 60.0, "o", np.zeros(3), np.ones(2), match="equal lengths")


@pytest.mark.parametrize("lat, tof, index", [
    ([10.0, 91.0, 20.0], [10.0, 10.0, 10.0], 1),
    ([10.0, 20.0, NAN], [10.0, 10.0, 10.0], 2),
    ([10.0, 20.0, 30.0], [10.0, 10.0, -1.0], 2),
    ([10.0, 20.0, 30.0], [INF, 10.0, 10.0], 0),
    ([10.0, 20.0, 30.0], [10.0, NAN, 0.0], 1),   # the first bad entry is named
    ([10.0, 20.0, 30.0], [10.0, 10.0, 1e300], 2),
])
def test_propagate_final_names_the_bad_entry(lat, tof, index):
    _raises_invalid(_final, lat=lat, tof=tof, match=rf"^entry {index}: ")


@pytest.mark.parametrize("lat", [np.zeros((2, 2)), [[1.0], [2.0]], ["a", "b"], "north", [1.0, None]])
def test_propagate_final_rejects_non_numeric_or_nd(lat):
    _raises_invalid(moonhop.propagate_final, 1.2, 60.0, "o", lat, 10.0, match="lat_deg")


def test_raw_propagate_final_wants_float_arrays():
    with pytest.raises(TypeError, match="lat_deg"):
        _moonhop.propagate_final(1.2, 60.0, "o", [1.0, 2.0], 10.0)
    with pytest.raises(TypeError, match="tof_days"):
        _moonhop.propagate_final(1.2, 60.0, "o", 1.0, np.array([1, 2]))


@pytest.mark.parametrize("simd, stm", [(True, False), (False, False), (False, True)])
def test_too_long_a_time_of_flight_is_bad_input_naming_the_bound(simd, stm):
    # 1e300 d ran the integrator's step budget out (IntegrationError) instead.
    bound = f"{MAX_TOF_DAYS:.2f} days (2^30 s"
    for tof in (1e300, MAX_TOF_DAYS * (1 + 1e-15)):
        _raises_invalid(moonhop.propagate, **{**GOOD, "tof_days": tof}, stm=stm, match=r"tof_days.*" + re.escape(bound))
        _raises_invalid(_final, tof=[10.0, tof], simd=simd, stm=stm, match=r"^entry 1: invalid tof_days.*" + re.escape(bound))
    # The bound itself is a valid time of flight.
    assert moonhop.propagate(**{**GOOD, "tof_days": MAX_TOF_DAYS}, n_points=2)["t_days"][1] == MAX_TOF_DAYS
    assert _final(tof=[10.0, MAX_TOF_DAYS], simd=simd, stm=stm).height == 2


def test_integration_failure_names_the_entry():
    lat = [10.0, FREE_FALL["lat_deg"]]
    for simd in (True, False):
        with pytest.raises(moonhop.IntegrationError, match=r"^entry 1: .*step size underflow") as info:
            _final(lat=lat, tof=[10.0, FREE_FALL["tof_days"]], vinf_kms=FREE_FALL["vinf_kms"], theta0_deg=0.0,
                   simd=simd)
        assert isinstance(info.value, moonhop.MoonhopError)
        assert not isinstance(info.value, ValueError)


def test_integration_failure_in_propagate():
    with pytest.raises(moonhop.IntegrationError, match="step size underflow"):
        moonhop.propagate(**FREE_FALL, n_points=3)


def test_errors_leave_the_module_usable():
    for _ in range(3):
        with pytest.raises(moonhop.MoonhopError):
            _final(lat=[95.0], tof=[1.0])
    assert _final().height == 2


def test_wrong_types_are_type_errors():
    with pytest.raises(TypeError):
        moonhop.propagate(**{**GOOD, "vinf_kms": "fast"})
    with pytest.raises(TypeError):
        moonhop.propagate(**GOOD, n_points=2.5)
    with pytest.raises(TypeError):
        moonhop.propagate(**GOOD, stm="yes")
