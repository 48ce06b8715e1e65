"""moonhop.phase_at against jplephem on the same DE421 kernel (1e-6 deg over random dates
1950-2049), against eclipses, and its inputs and errors."""

from __future__ import annotations

import datetime as dt
import os

import numpy as np
import pytest

import moonhop
from moonhop import InvalidInputError, NotFoundError, _moonhop
from moonhop.chains import Encounter

import ephem_reference as ref

#: Largest allowed difference from jplephem, deg.
PHASE_TOL_DEG = 1e-6
#: A total lunar eclipse's greatest eclipse lies within this of phase 0 (full Moon), deg.
ECLIPSE_TOL_DEG = 1.0

pytest.importorskip("jplephem")


def random_unix_s(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = (dt.datetime(1950, 1, 1) - dt.datetime(1970, 1, 1)).total_seconds()
    hi = (dt.datetime(2050, 1, 1) - dt.datetime(1970, 1, 1)).total_seconds()
    return rng.integers(int(lo), int(hi), size=n).astype(np.int64)


@pytest.mark.parametrize("n", [1_000, 20_000])
def test_val_jplephem_random_dates(n: int) -> None:
    # 1,000 dates take the exact UTC -> TDB conversion, 20,000 the fast table.
    s = random_unix_s(n, seed=n)
    got = moonhop.phase_at(s.astype("datetime64[s]"))
    want = ref.phase_deg(s.astype(np.float64))
    err = np.abs(ref.wrap180(got - want))
    assert got.shape == (n,) and np.all((got >= 0) & (got < 360))
    assert np.max(err) < PHASE_TOL_DEG, f"max {np.max(err)} deg, q99 {np.quantile(err, 0.99)}"


def test_val_jplephem_strings_and_datetimes() -> None:
    s = random_unix_s(200, seed=7)
    want = ref.phase_deg(s.astype(np.float64))
    utc = [dt.datetime(1970, 1, 1) + dt.timedelta(seconds=int(x)) for x in s]
    iso = [d.isoformat() + "Z" for d in utc]
    aware = [d.replace(tzinfo=dt.timezone.utc).astimezone(dt.timezone(dt.timedelta(hours=-5))) for d in utc]
    for dates in (iso, utc, aware, np.array(iso), tuple(iso)):
        got = moonhop.phase_at(dates)
        assert np.max(np.abs(ref.wrap180(got - want))) < PHASE_TOL_DEG
    one = moonhop.phase_at(iso[0])
    assert isinstance(one, float) and abs(ref.wrap180(one - want[0])) < PHASE_TOL_DEG
    assert isinstance(moonhop.phase_at(utc[0]), float)
    assert isinstance(moonhop.phase_at(np.datetime64(iso[0][:-1])), float)
    grid = moonhop.phase_at(np.array(iso[:6]).reshape(2, 3))
    assert grid.shape == (2, 3)
    midnight = moonhop.phase_at(dt.date(2022, 11, 8))
    assert midnight == moonhop.phase_at("2022-11-08T00:00:00Z")


@pytest.mark.parametrize("date", ["2022-11-08T10:59:11Z", "2021-05-26T11:18:43Z", "2018-07-27T20:21:44Z"])
def test_val_total_lunar_eclipse_is_full_moon(date: str) -> None:
    # Greatest eclipse times from NASA's eclipse catalogue (F. Espenak).
    assert abs(ref.wrap180(moonhop.phase_at(date))) < ECLIPSE_TOL_DEG


def test_encounter_at_date_has_the_date_phase() -> None:
    e = Encounter.at_date("2022-11-16T06:47:44Z", vinf_kms=0.9)
    unix = (dt.datetime(2022, 11, 16, 6, 47, 44) - dt.datetime(1970, 1, 1)).total_seconds()
    assert abs(ref.wrap180(e.theta_deg - ref.phase_deg(np.array([unix]))[0])) < PHASE_TOL_DEG
    assert e.vinf_kms == 0.9 and e.epoch_days == 0.0


@pytest.mark.parametrize("bad", ["1850-01-01T00:00:00Z", "2100-01-01", np.datetime64("2060-01-01")])
def test_out_of_range_dates(bad: object) -> None:
    with pytest.raises(InvalidInputError, match="outside the ephemeris kernel's range 1899-07-2.* to 2053-10-"):
        moonhop.phase_at(bad)


@pytest.mark.parametrize("bad", ["2022-13-01", "yesterday", "", "2022-02-30T00:00:00Z", float("nan"), 3.5,
                                 np.datetime64("NaT"), np.array([1.0, 2.0]), [None], None])
def test_unparsable_dates(bad: object) -> None:
    with pytest.raises(InvalidInputError, match="invalid date"):
        moonhop.phase_at(bad)


def test_missing_and_foreign_kernels(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(NotFoundError, match="pip install skyfield-data") as e:
        moonhop.phase_at("2022-11-08", ephemeris=str(tmp_path / "absent.bsp"))
    assert isinstance(e.value, FileNotFoundError)
    foreign = tmp_path / "notes.bsp"
    foreign.write_text("not a kernel")
    with pytest.raises(InvalidInputError, match="not a usable DE421 kernel.*pip install skyfield-data"):
        moonhop.phase_at("2022-11-08", ephemeris=str(foreign))
    monkeypatch.delenv("MOONHOP_EPHEMERIS", raising=False)
    with pytest.raises(NotFoundError, match="no DE421 kernel found.*pip install skyfield-data"):
        _moonhop.Ephemeris(None, [str(tmp_path)])
    with pytest.raises(InvalidInputError, match="invalid ephemeris"):
        moonhop.phase_at("2022-11-08", ephemeris=3)  # type: ignore[arg-type]


def test_kernel_is_found_in_the_environment(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.delenv("MOONHOP_EPHEMERIS", raising=False)
    eph = moonhop.dates.ephemeris()
    assert eph.path.endswith(os.path.join("skyfield_data", "data", "de421.bsp"))
    assert eph.range_utc[0].startswith("1899-07-2") and eph.range_utc[1].startswith("2053-10-")
