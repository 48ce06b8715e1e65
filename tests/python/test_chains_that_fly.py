"""A search from a real date flies its candidates (moonhop_ephem::fly): what it returns flies.

From the Artemis I launch day, the default call of ``db.chains`` with a dated start: every
chain returned is flown with the Moon's gravity, each segment between two of its nodes flown
again by scipy's DOP853 over the jplephem bodies (test_ephem_legs.fly_scipy) must meet the next
node within 1 km; its real cost is recomputed from its periapses; the chains come best first by
that cost; the flights' counts add up; and the CLI answers the same call with the same chains.
"""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

import moonhop
from moonhop import InvalidInputError
from moonhop.chains import Encounter

from test_chain_search import cli_chains, moonhop_bin  # noqa: F401  (the binary's fixture)
from test_ephem_legs import _close_kernel, bodies, fly_scipy  # noqa: F401  (the fixture closes jplephem)

DATE = "2022-11-16T06:47:44Z"
SEARCH = dict(max_legs=2, top=2, objective="max_vinf")


@pytest.fixture(scope="module")
def db() -> moonhop.Database:
    return moonhop.Database.default()


@pytest.fixture(scope="module")
def flown(db):  # type: ignore[no-untyped-def]
    pytest.importorskip("jplephem")
    return db.chains(Encounter.at_date(DATE, vinf_kms=0.6), **SEARCH)


def test_val_returned_chains_fly_again_in_scipy_with_jplephem(flown) -> None:  # type: ignore[no-untyped-def]
    assert len(flown) == 2, flown.flights
    for c in flown:
        g = c.gravity
        assert g is not None and g.ok, g
        nodes = list(g.nodes.iter_rows(named=True))
        for a, b in zip(nodes, nodes[1:]):
            y, _ = fly_scipy(a["date"], np.array(a["y_out"]), b["tdb_s"] - a["tdb_s"], True)
            assert np.linalg.norm(y[:3] - np.array(b["y_in"])[:3]) < 1.0, (c.names, a["kind"], a["date"])


def test_val_returned_chains_meet_the_moon_inside_its_sphere_of_influence(flown) -> None:  # type: ignore[no-untyped-def]
    """Every flyby and last periapsis of a returned chain is a lunar encounter: its distance
    from the Moon (jplephem's Moon at the node's epoch) inside Laplace's sphere of influence,
    aM (muM / muE)^(2/5) with the SPEC's constants (66,183 km)."""
    soi = 384_400.0 * (4_902.800066 / 398_600.4418) ** 0.4  # SPEC: aM, muM, muE
    for c in flown:
        nodes = [n for n in c.gravity.nodes.iter_rows(named=True) if n["kind"] in ("flyby", "end")]
        assert nodes and nodes[-1]["kind"] == "end"
        at = bodies(c.flown.legs["date"][0])
        t0 = c.gravity.nodes["tdb_s"][0]
        for n in nodes:
            rm, _, _ = at(n["tdb_s"] - t0)
            d = np.linalg.norm(np.array(n["y_in"])[:3] - rm)
            assert 1737.4 + 100.0 - 1.0 < d <= soi, (c.names, n["kind"], d)


def test_real_cost_order_and_counts(flown) -> None:  # type: ignore[no-untyped-def]
    costs = []
    for c in flown:
        end = c.gravity.periapses.filter(pl.col("kind") == "end")
        assert end.height == 1
        # max_vinf: the real cost is minus the osculating v-infinity at the last periapsis.
        assert c.real_cost == pytest.approx(-float(end["vinf_in_kms"][0]), abs=1e-12)
        # The flight starts at the date, at the model chain's first leg.
        assert c.flown.legs["date"][0].startswith("2022-11-16T06:47:44")
        costs.append(c.real_cost)
    assert costs == sorted(costs)
    f = flown.flights
    lost = f["leg_lost"] + f["infeasible"] + f["outside_soi"] + f["duplicate"] + f["failed"]
    assert f["tried"] == f["fly"] + lost and f["fly"] >= len(flown)
    assert f["tried"] <= moonhop._moonhop.FLY_MAX_TRIED
    # Flown, dropped by the screen, or left when enough flew.
    assert f["tried"] + f["screened"] <= f["candidates"] <= moonhop._moonhop.fly_pool()
    assert flown.dropped.height == lost + f["screened"]
    # Chains.tried: every candidate looked at, in the order flown; its costs those returned.
    assert flown.tried.height == f["tried"] + f["screened"]
    flies = flown.tried.filter(pl.col("outcome") == "flies")
    assert sorted(flies["cost"].to_list())[: len(flown)] == pytest.approx([c.real_cost for c in flown], abs=1e-12)
    assert all(r for r in flown.dropped["reason"])
    rules = {"no_exact_leg", "flyby_altitude", "mid_leg_pass", "near_coverage_end"}
    for r in flown.dropped.filter(pl.col("outcome") == "screened")["reason"]:
        assert r.split("(")[1].split(")")[0] in rules, r
    ranks = [c.model_rank for c in flown] + flown.dropped["model_rank"].to_list()
    # Those that fly beyond the chains returned (a batch can bring more than asked) are in neither.
    assert len(set(ranks)) == len(ranks) == f["tried"] + f["screened"] - (f["fly"] - len(flown))


def test_cli_flies_the_same_chains(flown, moonhop_bin) -> None:  # type: ignore[no-untyped-def]
    d = cli_chains(moonhop_bin, "--date", DATE, "--vinf-kms", "0.6", "--max-legs", "2", "--top", "2")
    assert [[l["name"] for l in c["legs"]] for c in d["chains"]] == [c.names for c in flown]
    assert [c["real_cost"] for c in d["chains"]] == pytest.approx([c.real_cost for c in flown], abs=1e-9)


def test_without_the_screen_the_model_order_is_flown(db, flown) -> None:  # type: ignore[no-untyped-def]
    """screen=False: the model search's first candidates flown in its order, none screened."""
    few = db.chains(Encounter.at_date(DATE, vinf_kms=0.6), max_tried=4, screen=False, **SEARCH)
    f = few.flights
    assert f["screened"] == 0 and f["candidates"] == moonhop._moonhop.fly_pool(4, False) == 4
    assert f["tried"] == f["fly"] + f["leg_lost"] + f["infeasible"] + f["outside_soi"] + f["duplicate"] + f["failed"] <= 4
    tried = sorted([c.model_rank for c in few] + few.dropped["model_rank"].to_list())
    assert tried == list(range(f["tried"]))
    with pytest.raises(InvalidInputError, match="screen"):
        db.chains(Encounter(theta_deg=10.0, vinf_kms=0.6), screen=False)


def test_model_only_and_bad_input(db) -> None:  # type: ignore[no-untyped-def]
    enc = Encounter.at_date(DATE, vinf_kms=0.6)
    quick = db.chains(enc, max_legs=2, top=3, fly=False)
    assert len(quick) == 3 and all(c.flown is None and c.gravity is None for c in quick)
    with pytest.raises(InvalidInputError, match="needs a start with a date"):
        db.chains(Encounter(theta_deg=10.0, vinf_kms=0.6), fly=True)
    with pytest.raises(InvalidInputError, match="max_tried"):
        db.chains(Encounter(theta_deg=10.0, vinf_kms=0.6), max_tried=3)
    with pytest.raises(InvalidInputError, match="max_tried"):
        db.chains(enc, max_tried=0)
    with pytest.raises(InvalidInputError, match="max_alt_km"):
        db.chains(enc, max_alt_km=50.0, fly=False)


def test_val_chains_flown_along_the_gravity_ramp_fly_again_in_scipy(db) -> None:  # type: ignore[no-untyped-def]
    """Slow one-leg captures from 0.6 km/s at the Artemis I date: the restoration with the Moon's
    full gravity stalls on most of them, the one that turns the Moon's gravity on in steps flies
    them (``gravity_ramp``); each is flown again by scipy with the Moon's full gravity between
    its nodes, within 1 km."""
    pytest.importorskip("jplephem")
    found = db.chains(Encounter.at_date(DATE, vinf_kms=0.6), max_legs=1, top=3, objective="min_vinf")
    assert len(found) == 3, found.flights
    ramped = [c for c in found if c.gravity.gravity_ramp]
    assert ramped, [c.names for c in found]
    for c in ramped:
        g = c.gravity
        assert g.ok and g.max_pos_defect_km < 1e-3, g
        nodes = list(g.nodes.iter_rows(named=True))
        for a, b in zip(nodes, nodes[1:]):
            y, _ = fly_scipy(a["date"], np.array(a["y_out"]), b["tdb_s"] - a["tdb_s"], True)
            assert np.linalg.norm(y[:3] - np.array(b["y_in"])[:3]) < 1.0, (c.names, a["kind"], a["date"])
