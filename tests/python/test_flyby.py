"""Lunar flyby checks against hand-computed cases and the limits of SPEC §5."""

import math

import numpy as np
import pytest

import moonhop
from moonhop import flyby

MU = 4902.800066
RM = 1737.4


def test_hand_computed_max_bend_at_1_kms_100_km() -> None:
    # e = 1 + (1737.4 + 100) * 1^2 / 4902.800066 = 1.374766...; delta_max = 2 asin(1/e).
    e = 1.0 + 1837.4 / MU
    expected = math.degrees(2.0 * math.asin(1.0 / e))
    assert abs(expected - 93.34) < 0.01  # by hand: asin(0.72740) = 46.67 deg
    df = flyby.check([1.0, 0.0], [0.0, 1.0], min_alt_km=100.0)
    assert df["max_bend_deg"][0] == pytest.approx(expected, rel=1e-12)
    assert df["bend_deg"][0] == pytest.approx(90.0, rel=1e-12)
    # rp = mu/v^2 (1/sin(45 deg) - 1) = 4902.8 * 0.414214 = 2030.8 km.
    assert df["rp_km"][0] == pytest.approx(MU * (math.sqrt(2.0) - 1.0), rel=1e-12)
    assert abs(df["alt_km"][0] - 293.4) < 0.1
    assert df["feasible"][0]


def test_limits_zero_bend_max_bend_and_impact() -> None:
    v = 0.8
    df0 = flyby.check([v, 0.0], [v, 0.0])
    assert df0["bend_deg"][0] == 0.0 and math.isinf(df0["rp_km"][0]) and df0["feasible"][0]
    dmax = 2.0 * math.asin(1.0 / (1.0 + (RM + 100.0) * v * v / MU))
    at = [v * math.cos(dmax), v * math.sin(dmax)]
    df1 = flyby.check([v, 0.0], at, min_alt_km=100.0)
    assert df1["alt_km"][0] == pytest.approx(100.0, abs=1e-6)
    assert df1["feasible"][0]
    beyond = [v * math.cos(dmax + 0.01), v * math.sin(dmax + 0.01)]
    df2 = flyby.check([v, 0.0], beyond, min_alt_km=100.0)
    assert df2["alt_km"][0] < 100.0 and not df2["feasible"][0]


def test_speed_mismatch_makes_ballistic_infeasible() -> None:
    df = flyby.check([1.0, 0.0], [1.01, 0.0], vinf_tol_kms=1e-3)
    assert df["mismatch_kms"][0] == pytest.approx(0.01) and not df["feasible"][0]


def test_powered_dv_limits_and_bend_equation() -> None:
    # Equal speeds: the ballistic flyby needs no impulse.
    assert flyby.powered_dv([1.0, 0.0], [0.0, 1.0])[0] == pytest.approx(0.0, abs=1e-12)
    # No bend: the periapsis is at infinity, dv = difference of speeds.
    assert flyby.powered_dv([1.0, 0.0], [1.2, 0.0])[0] == pytest.approx(0.2, rel=1e-12)
    # A general case: the returned dv is the formula at the rp that solves the bend equation.
    vin, vout, d = 1.0, 1.1, math.radians(60.0)
    dv = flyby.powered_dv([vin, 0.0], [vout * math.cos(d), vout * math.sin(d)])[0]
    from scipy.optimize import brentq

    f = lambda rp: math.asin(1 / (1 + rp * vin**2 / MU)) + math.asin(1 / (1 + rp * vout**2 / MU)) - d
    rp = brentq(f, RM, 1e9, xtol=1e-9)
    ref = abs(math.sqrt(vout**2 + 2 * MU / rp) - math.sqrt(vin**2 + 2 * MU / rp))
    assert dv == pytest.approx(ref, rel=1e-9)
    assert 0.0 < dv < 0.1
    # Too large a bend for the minimum altitude: no solution.
    assert math.isnan(flyby.powered_dv([1.5, 0.0], [-1.5, 0.0])[0])


def test_vectorised_over_pairs() -> None:
    a = np.array([[1.0, 0.0], [0.5, 0.5]])
    b = np.array([[0.0, 1.0], [0.5, 0.5]])
    df = flyby.check(a, b)
    assert df.height == 2 and df["bend_deg"][1] == pytest.approx(0.0, abs=1e-12)
    assert flyby.powered_dv(a, b).shape == (2,)


@pytest.mark.parametrize(
    "args",
    [
        ([float("nan"), 0.0], [1.0, 0.0], 100.0),
        ([1.0, 0.0, 0.0], [1.0, 0.0], 100.0),
        ([0.0, 0.0], [1.0, 0.0], 100.0),
        ([1.0, 0.0], [1.0, 0.0], -5.0),
        (np.ones((3, 2)), np.ones((2, 2)), 100.0),
        ("abc", [1.0, 0.0], 100.0),
    ],
)
def test_bad_input(args: tuple) -> None:
    with pytest.raises(moonhop.InvalidInputError):
        flyby.check(*args)
    with pytest.raises(ValueError):
        flyby.powered_dv(*args)
