"""Chains flown with the Moon's gravity (SPEC §8): Chain.to_ephemeris(date, gravity=True)
against scipy and jplephem.

Every segment between two nodes of the result is flown again by scipy's DOP853 with the
jplephem bodies and the Moon's gravity (test_ephem_legs.fly_scipy) and must meet the next node;
the periapses are checked against the jplephem Moon with the tests' own two-body formulas.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import moonhop
from moonhop.chains import Encounter

from test_ephem_chains import moon_tdb
from test_ephem_legs import GM_MOON, _close_kernel, fly_scipy  # noqa: F401  (the fixture closes jplephem)

DATE = "2022-11-16T06:47:44Z"
R_MOON = 1737.4


@pytest.fixture(scope="module")
def one_leg():  # type: ignore[no-untyped-def]
    """The Coo leg from a 1.2 km/s release on the Artemis I date, with the Moon's gravity."""
    pytest.importorskip("jplephem")
    db = moonhop.Database.default()
    found = db.chains(Encounter.at_date(DATE, vinf_kms=1.2), fly=False, max_legs=1, min_legs=1, top=200, min_alt_km=100.0)
    for c in found:
        if list(c.names) == ["Coo"]:
            e = c.to_ephemeris(DATE, gravity=True)
            assert e.lost_leg is None and e.gravity is not None
            return e.gravity
    pytest.fail("no Coo leg from the Artemis I date")


@pytest.fixture(scope="module")
def three_legs():  # type: ignore[no-untyped-def]
    """The first 3-leg escape from a 0.6 km/s release on the Artemis I date (legs of at most
    120 d) that flies with the Moon's gravity, of the first four that survive DE421."""
    pytest.importorskip("jplephem")
    db = moonhop.Database.default()
    found = db.chains(Encounter.at_date(DATE, vinf_kms=0.6), fly=False, max_legs=3, min_legs=3, top=400, min_alt_km=100.0,
                      max_leg_tof_days=120.0)
    tried = 0
    for c in found.refine(only_ok=True):
        if c.to_ephemeris(DATE).lost_leg is not None:
            continue
        g = c.to_ephemeris(DATE, gravity=True).gravity
        if g.ok:
            return g
        tried += 1
        if tried == 4:
            break
    pytest.fail("no 3-leg escape from the Artemis I date flies with the Moon's gravity")


@pytest.mark.parametrize("shot", ["one_leg", "three_legs"])
def test_val_every_segment_flies_again_in_scipy_with_jplephem(shot, request) -> None:  # type: ignore[no-untyped-def]
    g = request.getfixturevalue(shot)
    assert g.status in ("converged", "max_iterations"), g.status
    nodes = list(g.nodes.iter_rows(named=True))
    assert len(nodes) >= 8
    for a, b in zip(nodes, nodes[1:]):
        dt = b["tdb_s"] - a["tdb_s"]
        assert dt > 0.0
        y, _ = fly_scipy(a["date"], np.array(a["y_out"]), dt, True)
        assert np.linalg.norm(y[:3] - np.array(b["y_in"])[:3]) < 1e-2, (a["kind"], b["kind"], a["date"])
        assert np.linalg.norm(y[3:] - np.array(b["y_in"])[3:]) < 1e-6


def test_periapses_against_the_jplephem_moon(one_leg) -> None:  # type: ignore[no-untyped-def]
    g = one_leg
    peri = [n for n in g.nodes.iter_rows(named=True) if n["kind"] != "free"]
    rows = list(g.periapses.iter_rows(named=True))
    assert [p["kind"] for p in peri] == [r["kind"] for r in rows] == ["release", "end"]
    for n, r in zip(peri, rows):
        rm, vm = moon_tdb(n["tdb_s"])
        for side in ("y_in", "y_out"):
            y = np.array(n[side])
            rho, u = y[:3] - rm, y[3:] - vm
            # A periapsis: the velocity relative to the Moon is normal to the position.
            assert abs(rho @ u) < 1e-6 * np.linalg.norm(rho) * np.linalg.norm(u)
            assert np.linalg.norm(rho) - R_MOON == pytest.approx(r["alt_km"], abs=1e-6)
        assert r["alt_km"] >= 100.0 - 1e-6
        rho = np.array(n["y_in"])[:3] - rm
        vinf = lambda y: math.sqrt(np.sum((y[3:] - vm) ** 2) - 2.0 * GM_MOON / np.linalg.norm(rho))  # noqa: E731
        assert r["vinf_in_kms"] == pytest.approx(vinf(np.array(n["y_in"])), abs=1e-9)
        # The impulse is the jump of the velocity at the node.
        assert r["dv_kms"] == pytest.approx(np.linalg.norm(np.array(n["y_out"])[3:] - np.array(n["y_in"])[3:]), abs=1e-12)
    # Released at 100 km on the date at the table's 1.2 km/s.
    assert rows[0]["date"].startswith("2022-11-16T06:47:44")
    assert rows[0]["alt_km"] == pytest.approx(100.0, abs=1e-6)
    assert rows[0]["vinf_in_kms"] == pytest.approx(1.2, abs=1e-9)
    assert g.total_dv_kms == pytest.approx(sum(r["dv_kms"] for r in rows), abs=1e-12)
    assert g.total_dv_kms <= g.restored_dv_kms + 1e-12


def test_three_leg_periapses(three_legs) -> None:  # type: ignore[no-untyped-def]
    """Two flybys between the release and the end, in time order, each a periapsis of the
    jplephem Moon at or above 100 km whose impulse is the node's velocity jump."""
    g = three_legs
    peri = [n for n in g.nodes.iter_rows(named=True) if n["kind"] != "free"]
    rows = list(g.periapses.iter_rows(named=True))
    assert [r["kind"] for r in rows] == ["release", "flyby", "flyby", "end"]
    assert all(b["tdb_s"] > a["tdb_s"] for a, b in zip(peri, peri[1:]))
    for n, r in zip(peri, rows):
        rm, vm = moon_tdb(n["tdb_s"])
        y = np.array(n["y_in"])
        rho, u = y[:3] - rm, y[3:] - vm
        assert abs(rho @ u) < 1e-6 * np.linalg.norm(rho) * np.linalg.norm(u)
        assert np.linalg.norm(rho) - R_MOON == pytest.approx(r["alt_km"], abs=1e-6)
        assert r["alt_km"] >= 100.0 - 1e-6
        assert r["dv_kms"] == pytest.approx(np.linalg.norm(np.array(n["y_out"])[3:] - y[3:]), abs=1e-12)
    assert g.total_dv_kms == pytest.approx(sum(r["dv_kms"] for r in rows), abs=1e-12)
    assert g.total_dv_kms <= g.restored_dv_kms + 1e-12


def test_trajectory_table_is_the_nodes_flown_forward(one_leg) -> None:  # type: ignore[no-untyped-def]
    g = one_leg
    t = g.trajectory
    assert t.columns == ["tdb_s", "x_km", "y_km", "z_km", "vx_kms", "vy_kms", "vz_kms"]
    assert (t["tdb_s"].diff().drop_nulls() > 0).all()
    first = g.nodes.row(0, named=True)
    assert t["tdb_s"][0] == first["tdb_s"]
    assert [t[c][0] for c in t.columns[1:]] == pytest.approx(first["y_out"], abs=1e-9)
    last = g.nodes.row(g.nodes.height - 1, named=True)
    assert t["tdb_s"][-1] == last["tdb_s"]
