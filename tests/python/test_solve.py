"""The direct solve from Python: transfers solved independently (heyoka) are found, and every
returned row re-propagates to the Moon."""

import pytest

import moonhop

# Transfer (b) of the benchmarks: solved independently with heyoka at tol 1e-15.
LAT_B = -33.085975799239
TOF_B = 78.923854927461


def test_val_heyoka_solve_finds_transfer_b() -> None:
    df = moonhop.solve(1.2, 60.0, "i", 120.0)
    assert df.height > 5
    hit = df.filter(((df["lat0_deg"] - LAT_B).abs() < 1e-6) & ((df["tof_days"] - TOF_B).abs() < 1e-6))
    assert hit.height == 1
    assert hit["name"][0] == "ABBio"
    assert hit["revs"][0] == 2
    assert (df["status"] == "converged").all()
    assert df["tof_days"].is_sorted()


def test_solve_rows_repropagate_to_the_moon() -> None:
    df = moonhop.solve(1.2, 60.0, "o", 90.0)
    fin = moonhop.propagate_final(1.2, 60.0, "o", df["lat0_deg"].to_numpy(), df["tof_days"].to_numpy())
    assert (fin["miss_km"] < 1e-3).all()


def test_max_revs_filters() -> None:
    df = moonhop.solve(1.2, 60.0, "i", 120.0, max_revs=0)
    assert df.height > 0
    assert (df["revs"] == 0).all()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"vinf_kms": -1.0},
        {"vinf_kms": float("nan")},
        {"theta0_deg": float("inf")},
        {"departure": "x"},
        {"max_tof_days": 0.0},
        {"max_tof_days": 1e5},
        {"lat_step_deg": 0.0},
        {"lat_step_deg": 1e-6},
        {"max_revs": -1},
    ],
)
def test_solve_bad_input(kwargs: dict) -> None:
    args = {"vinf_kms": 1.2, "theta0_deg": 60.0, "departure": "i", "max_tof_days": 60.0}
    args.update(kwargs)
    with pytest.raises(moonhop.InvalidInputError) as e:
        moonhop.solve(**args)
    assert isinstance(e.value, ValueError)
    assert isinstance(e.value, moonhop.MoonhopError)
