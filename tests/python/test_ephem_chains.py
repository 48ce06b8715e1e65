"""Chains in DE421 (SPEC §8, patched conics): Chain.to_ephemeris against jplephem and
the tests' own flyby formulas.

The Moon's states come from jplephem on the same kernel (moon_tdb here), the powered
flyby impulse from test_optimize.signed_impulse (SPEC §5 written out there), the ecliptic's
pole from the J2000 obliquity written here.
"""

from __future__ import annotations

import datetime as dt
import math

import numpy as np
import pytest

import moonhop
from moonhop.chains import Encounter

from test_ephem_legs import _close_kernel, fly_scipy  # noqa: F401  (the fixture closes jplephem)
from test_optimize import signed_impulse

DATE = "2022-11-16T06:47:44Z"
OBLIQUITY_DEG = 84381.406 / 3600.0


def moon_tdb(tdb_s: float):  # type: ignore[no-untyped-def]
    """The geocentric Moon (km, km/s) at TDB seconds past J2000, from jplephem."""
    from jplephem.spk import SPK

    from ephem_reference import J2000_JD, kernel_path

    k = SPK.open(kernel_path())
    try:
        rm, vm = k[3, 301].compute_and_differentiate(J2000_JD, tdb_s / 86_400.0)
        re, ve = k[3, 399].compute_and_differentiate(J2000_JD, tdb_s / 86_400.0)
    finally:
        k.close()
    return rm - re, (vm - ve) / 86_400.0


def unix(d: str) -> float:
    return dt.datetime.fromisoformat(d.replace("Z", "+00:00")).timestamp()


@pytest.fixture(scope="module")
def chain():  # type: ignore[no-untyped-def]
    db = moonhop.Database.default()
    found = db.chains(Encounter.at_date(DATE, vinf_kms=0.9), fly=False, max_legs=2, min_legs=2, objective="min_vinf",
                      monotone=True, top=30, min_alt_km=100.0)
    for c in found.refine(only_ok=True):
        e = c.to_ephemeris(DATE)
        if e.lost_leg is None:
            return c, e
    pytest.fail("no 2-leg chain from the Artemis I date re-converges in DE421")


def test_legs_follow_each_other_and_start_at_the_real_moon(chain) -> None:  # type: ignore[no-untyped-def]
    c, e = chain
    assert e.legs.height == c.legs.height == 2
    assert e.legs["date"][0].startswith("2022-11-16T06:47:44")
    # Dates are UTC to the millisecond, TOFs TDB: TDB - UTC moves by < 2 ms over a leg.
    for a, b in zip(e.legs.iter_rows(named=True), list(e.legs.iter_rows(named=True))[1:]):
        assert unix(b["date"]) - unix(a["date"]) == pytest.approx(a["tof_days"] * 86_400.0, abs=5e-3)
    for r in e.legs.iter_rows(named=True):
        rm, _ = moon_tdb(r["tdb_s"])
        assert np.linalg.norm(np.array(r["r0_km"]) - rm) < 1e-6
    # The first leg meets the real Moon when flown again in scipy.
    r = e.legs.row(0, named=True)
    y, at = fly_scipy(r["date"], np.concatenate([r["r0_km"], r["v0_kms"]]), r["tof_days"] * 86_400.0, False)
    assert np.linalg.norm(y[:3] - at(r["tof_days"] * 86_400.0)[0]) < 1e-2


def test_flybys_recompute_from_jplephem_and_the_formulas(chain) -> None:  # type: ignore[no-untyped-def]
    c, e = chain
    assert e.flybys.height == 1
    f = e.flybys.row(0, named=True)
    prev, nxt = e.legs.row(0, named=True), e.legs.row(1, named=True)
    _, vm = moon_tdb(nxt["tdb_s"])
    vin = np.array(prev["vinf_f_icrf_kms"])
    vout = np.array(nxt["v0_kms"]) - vm
    assert np.allclose(f["vinf_in_icrf_kms"], vin, atol=1e-12) and np.allclose(f["vinf_out_icrf_kms"], vout, atol=1e-9)
    assert f["vinf_in_kms"] == pytest.approx(np.linalg.norm(vin), abs=1e-12)
    assert f["vinf_out_kms"] == pytest.approx(np.linalg.norm(vout), abs=1e-9)
    d = math.atan2(np.linalg.norm(np.cross(vin, vout)), vin @ vout)
    assert f["bend_deg"] == pytest.approx(math.degrees(d), abs=1e-9)
    p, q = np.linalg.norm(vin), np.linalg.norm(vout)
    dv, margin = signed_impulse(np.array([p, 0.0]), np.array([q * math.cos(d), q * math.sin(d)]), 1737.4 + 100.0)
    assert f["dv_kms"] == pytest.approx(abs(dv), abs=1e-9)
    assert f["feasible"] == (margin >= 0)
    h = np.cross(vin, vout)
    eps = math.radians(OBLIQUITY_DEG)
    pole = np.array([0.0, -math.sin(eps), math.cos(eps)])
    assert f["incl_ecliptic_deg"] == pytest.approx(math.degrees(math.acos(h @ pole / np.linalg.norm(h))), abs=1e-7)
    # The lunar equator is ~1.5 deg from the ecliptic: the two inclinations differ by no more.
    assert abs(f["incl_lunar_equator_deg"] - f["incl_ecliptic_deg"]) < 1.7
    assert e.extra_dv_kms == pytest.approx(e.total_dv_kms - e.model_dv_kms)
    assert e.model_dv_kms == pytest.approx(float(c.flybys.filter(c.flybys["leg"] >= 1)["powered_dv_kms"].sum()))
    tr = e.trajectory(20)
    assert tr.height == 40 and set(tr["leg"].to_list()) == {0, 1}


def test_a_date_far_from_the_chain_phase_is_refused(chain) -> None:  # type: ignore[no-untyped-def]
    c, _ = chain
    with pytest.raises(moonhop.InvalidInputError, match="solar phase"):
        c.to_ephemeris("2022-11-26T06:47:44Z")
    with pytest.raises(moonhop.InvalidInputError):
        c.to_ephemeris("not a date")
    with pytest.raises(moonhop.InvalidInputError):
        c.to_ephemeris(DATE, min_alt_km=-1.0)


def test_plot_and_se_rot(chain, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The DE421 trajectory in the real se-rot frame: the Earth-Sun line on -x at every epoch
    (jplephem's Sun, rotated here), and the plot draws one line per leg over the model's."""
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    from jplephem.spk import SPK

    from ephem_reference import J2000_JD, kernel_path

    _, e = chain
    p = e.se_rot(30)
    tr = e.trajectory(30)
    k = SPK.open(kernel_path())
    try:
        for i in (0, 17, 45):
            t = float(tr["tdb_s"][i])
            re = k[3, 399].compute(J2000_JD, t / 86_400.0)
            s = k[0, 10].compute(J2000_JD, t / 86_400.0) - k[0, 3].compute(J2000_JD, t / 86_400.0) - re
            x = -s / np.linalg.norm(s)
            r = np.array([tr["x_km"][i], tr["y_km"][i], tr["z_km"][i]])
            assert p["x_km"][i] == pytest.approx(float(r @ x), abs=1e-3)
            assert math.hypot(p["x_km"][i], p["y_km"][i], p["z_km"][i]) == pytest.approx(float(np.linalg.norm(r)), rel=1e-12)
    finally:
        k.close()
    ax = e.plot()
    lines = [ln for ln in ax.get_lines() if ln.get_gid() == "moonhop-ephemeris"]
    assert len(lines) == e.legs.height
    assert any(ln.get_gid() == "moonhop-trajectory" for ln in ax.get_lines())
    ax.figure.savefig(tmp_path / "eph.png")
    assert (tmp_path / "eph.png").stat().st_size > 10_000


def test_capture_dv_is_the_hand_formula() -> None:
    mu, rp, ra = 4902.800066, 1737.4 + 100.0, 1737.4 + 10_000.0
    v = np.array([0.2, 0.8, 1.4])
    want = np.sqrt(v * v + 2 * mu / rp) - math.sqrt(mu * (2 / rp - 2 / (rp + ra)))
    assert np.allclose(moonhop.flyby.capture_dv(v, 100.0, 10_000.0), want, rtol=1e-14)
    with pytest.raises(moonhop.InvalidInputError):
        moonhop.flyby.capture_dv(v, 100.0, 50.0)
