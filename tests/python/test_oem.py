"""Flown chains as CCSDS OEM files and Parquet (GravityChain.to_oem / to_parquet,
EphemerisChain.to_oem), read back with a third-party parser (python-oem, on astropy time).

The states and epochs read back are the samples written, to the printed precision; the epochs
are TDB by astropy's own calendar and its UTC -> TDB; a degree-7 Lagrange reader (as GMAT's)
interpolates the samples to well below a kilometre; the B-plane parameters of the periapses
are recomputed here from the jplephem Moon with the tests' own geometry.
"""

from __future__ import annotations

import json
import math

import numpy as np
import polars as pl
import pytest

import moonhop
from moonhop.chains import Encounter

from test_ephem_chains import moon_tdb
from test_ephem_gravity import DATE, one_leg  # noqa: F401  (the fixture: the Coo leg flown with gravity)
from test_ephem_legs import GM_MOON, _close_kernel  # noqa: F401  (the fixture closes jplephem)

oem = pytest.importorskip("oem")

J2000_JD = 2451545.0
#: Printed precision of the data lines (km, km/s) and of the epochs (s); reading back adds
#: the rounding of a double (`printed` below).
POS_PRINTED_KM = 0.5e-9
VEL_PRINTED_KMS = 0.5e-12
EPOCH_PRINTED_S = 0.5e-6 + 1e-7
#: hifitime's ET (the kernels' time, SPICE's formula) against astropy's TDB (ERFA's series).
ET_TDB_S = 1e-4
#: The largest interpolation error allowed of a degree-7 Lagrange reader, km.
INTERP_MAX_KM = 1.0
COLUMNS = ("x_km", "y_km", "z_km", "vx_kms", "vy_kms", "vz_kms")


def printed(x: np.ndarray, digits: float) -> np.ndarray:
    """Half the last printed digit plus two doubles' rounding of the value read back."""
    return digits + 2.0 * np.spacing(np.abs(x))


def tdb_s_of(t) -> float:  # type: ignore[no-untyped-def]
    """TDB seconds past J2000 of an astropy Time (its TDB calendar)."""
    return ((t.tdb.jd1 - J2000_JD) + t.tdb.jd2) * 86_400.0


@pytest.fixture(scope="module")
def written(one_leg, tmp_path_factory):  # type: ignore[no-untyped-def]
    path = tmp_path_factory.mktemp("oem") / "coo.oem"
    one_leg.to_oem(path, "MOONHOP COO", "2022-999A", comments=["a test"], creation_date="2026-12-22T00:00:00Z")
    return path, one_leg.samples()


def test_oem_reads_back_with_python_oem(written, one_leg) -> None:  # type: ignore[no-untyped-def]
    path, samples = written
    msg = oem.OrbitEphemerisMessage.open(path)
    assert msg.version == "2.0"
    assert msg.header["ORIGINATOR"] == "moonhop"
    assert len(msg.segments) == one_leg.periapses.height - 1 == samples["leg"].n_unique()
    for seg in msg.segments:
        m = seg.metadata
        assert (m["OBJECT_NAME"], m["OBJECT_ID"]) == ("MOONHOP COO", "2022-999A")
        assert (m["CENTER_NAME"], m["REF_FRAME"], m["TIME_SYSTEM"]) == ("EARTH", "ICRF", "TDB")
        assert (m["INTERPOLATION"], m["INTERPOLATION_DEGREE"]) == ("LAGRANGE", 7)
    states = list(msg.states)
    assert len(states) == samples.height
    t = np.array([tdb_s_of(s.epoch) for s in states])
    y = np.array([s.vector for s in states])
    assert all(s.epoch.scale == "tdb" and s.frame == "ICRF" and s.center == "EARTH" for s in states)
    want = samples.select(COLUMNS).to_numpy()
    assert np.max(np.abs(t - samples["tdb_s"].to_numpy())) < EPOCH_PRINTED_S
    assert (np.abs(y[:, :3] - want[:, :3]) <= printed(want[:, :3], POS_PRINTED_KM)).all()
    assert (np.abs(y[:, 3:] - want[:, 3:]) <= printed(want[:, 3:], VEL_PRINTED_KMS)).all()
    # The first epoch is the release, DATE in UTC, by astropy's UTC -> TDB.
    from astropy.time import Time

    assert tdb_s_of(Time(DATE.rstrip("Z"), scale="utc")) == pytest.approx(t[0], abs=ET_TDB_S)
    assert t[0] == pytest.approx(one_leg.periapses["tdb_s"][0], abs=EPOCH_PRINTED_S)
    text = path.read_text()
    assert "COMMENT a test\n" in text and "B.T" in text
    assert text.count("META_START") == len(msg.segments)


def test_samples_are_the_trajectory(one_leg) -> None:  # type: ignore[no-untyped-def]
    """Every leg runs from a periapsis to the next; at the trajectory's own epochs inside a
    shooting segment the samples are the same flight (the dense samples fly each segment from
    its node, as the trajectory table does)."""
    s = one_leg.samples()
    p = one_leg.periapses
    assert s["tdb_s"][0] == p["tdb_s"][0] and s["tdb_s"][-1] == p["tdb_s"][-1]
    assert (s["tdb_s"].diff().drop_nulls() > 0).all()
    nodes = one_leg.nodes
    first, last = nodes.row(0, named=True), nodes.row(nodes.height - 1, named=True)
    assert s.select(COLUMNS).row(0) == pytest.approx(first["y_out"], abs=0.0)
    assert s.select(COLUMNS).row(s.height - 1) == pytest.approx(last["y_in"], abs=0.0)
    # Every node's epoch is a sample (each segment starts at its node).
    assert set(nodes["tdb_s"].to_list()) <= set(s["tdb_s"].to_list())
    steps = np.diff(s["tdb_s"].to_numpy())
    assert steps.max() <= moonhop._moonhop.sampling_defaults()[1] * (1.0 + 1e-9)


def lagrange(t_nodes: np.ndarray, y_nodes: np.ndarray, t: np.ndarray, degree: int) -> np.ndarray:
    """Degree-`degree` Lagrange interpolation over the `degree + 1` samples around each `t`
    (the window centred on it, clipped to the segment), as an OEM reader does."""
    n = degree + 1
    i = np.searchsorted(t_nodes, t)
    w0 = np.clip(i - n // 2, 0, len(t_nodes) - n)
    idx = w0[:, None] + np.arange(n)[None, :]
    tn = t_nodes[idx]
    scale = tn[:, -1:] - tn[:, :1]
    x = (t[:, None] - tn[:, :1]) / scale
    xn = (tn - tn[:, :1]) / scale
    out = np.zeros((len(t), y_nodes.shape[1]))
    for j in range(n):
        basis = np.ones(len(t))
        for k in range(n):
            if k != j:
                basis *= (x[:, 0] - xn[:, k]) / (xn[:, j] - xn[:, k])
        out += basis[:, None] * y_nodes[idx[:, j]]
    return out


def test_degree_7_lagrange_reader_errs_below_a_km(written, one_leg) -> None:  # type: ignore[no-untyped-def]
    """The file's samples interpolated (degree 7, per segment) at the epochs of a sampling 8
    times finer of the same flights: the largest position error is far below 1 km, lunar
    passes included; python-oem's own interpolator agrees at a few epochs."""
    _, samples = written
    fine = one_leg.samples(step_fraction=moonhop._moonhop.sampling_defaults()[0] / 8.0, max_step_s=450.0)
    worst_km = 0.0
    for leg in samples["leg"].unique().to_list():
        a = samples.filter(pl.col("leg") == leg)
        b = fine.filter(pl.col("leg") == leg)
        t0 = a["tdb_s"][0]
        ta, tb = a["tdb_s"].to_numpy() - t0, b["tdb_s"].to_numpy() - t0
        # Across a free node the samples jump by the shooting's defect (below 1e-3 km): part
        # of the error.
        got = lagrange(ta, a.select(COLUMNS).to_numpy(), tb, 7)
        err = np.linalg.norm(got[:, :3] - b.select(COLUMNS).to_numpy()[:, :3], axis=1)
        worst_km = max(worst_km, float(err.max()))
    assert worst_km < INTERP_MAX_KM, worst_km
    # A lunar pass is where the steps are shortest: the error there is part of the maximum.
    assert np.diff(samples["tdb_s"].to_numpy()).min() < 60.0
    # python-oem's Lagrange (its own windows, its own arithmetic) at a few epochs after the
    # release agrees with this one.
    msg = oem.OrbitEphemerisMessage.open(written[0])
    from astropy.time import TimeDelta

    start = msg.segments[0].useable_start_time
    a = samples.filter(pl.col("leg") == 1)
    for dt in (17.0, 600.0, 3 * 3600.0 + 5.0):
        e = start + TimeDelta(dt, format="sec")
        mine = lagrange(a["tdb_s"].to_numpy() - a["tdb_s"][0], a.select(COLUMNS).to_numpy(),
                        np.array([tdb_s_of(e) - a["tdb_s"][0]]), 7)[0]
        assert np.linalg.norm(msg(e).position - mine[:3]) < 1e-3


def b_plane(rho: np.ndarray, u: np.ndarray, incoming: bool) -> tuple:  # type: ignore[type-arg]
    """B . T, B . R (km) of the hyperbola through the periapsis (rho, u): the asymptote is the
    periapsis velocity turned by half the bend, asin(1/e), towards (incoming) or away from
    (outgoing) the periapsis direction; B is the impact parameter along the part of rho normal
    to it; T = S x k / |S x k| with k the ICRF pole."""
    r = np.linalg.norm(rho)
    vinf2 = u @ u - 2.0 * GM_MOON / r
    e = 1.0 + r * vinf2 / GM_MOON
    half = math.asin(1.0 / e)
    rh, uh = rho / r, u / np.linalg.norm(u)
    s = math.cos(half) * uh + (1.0 if incoming else -1.0) * math.sin(half) * rh
    bdir = rh - (rh @ s) * s
    b = r * math.sqrt(1.0 + 2.0 * GM_MOON / (r * vinf2)) * bdir / np.linalg.norm(bdir)
    t = np.cross(s, [0.0, 0.0, 1.0])
    t /= np.linalg.norm(t)
    return float(b @ t), float(b @ np.cross(s, t))


def test_b_plane_against_the_jplephem_moon(one_leg) -> None:  # type: ignore[no-untyped-def]
    g = one_leg
    peri = [n for n in g.nodes.iter_rows(named=True) if n["kind"] != "free"]
    rows = list(g.periapses.iter_rows(named=True))
    assert [r["kind"] for r in rows] == ["release", "end"]
    for n, r in zip(peri, rows):
        rm, vm = moon_tdb(n["tdb_s"])
        # The release's hyperbola leaves it (after its impulse); the others' arrive.
        incoming = r["kind"] != "release"
        y = np.array(n["y_in"] if incoming else n["y_out"])
        rho, u = y[:3] - rm, y[3:] - vm
        assert abs(rho @ u) < 1e-6 * np.linalg.norm(rho) * np.linalg.norm(u)
        bt, br = b_plane(rho, u, incoming)
        assert math.hypot(bt, br) > 1000.0
        assert r["b_t_km"] == pytest.approx(bt, abs=1e-6), r["kind"]
        assert r["b_r_km"] == pytest.approx(br, abs=1e-6), r["kind"]


def test_parquet_holds_the_samples_and_the_periapses(one_leg, tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "coo.parquet"
    one_leg.to_parquet(path)
    back = pl.read_parquet(path)
    assert back.equals(one_leg.samples())
    meta = pl.read_parquet_metadata(path)
    assert (meta["ref_frame"], meta["center_name"], meta["time_system"]) == ("ICRF", "EARTH", "TDB")
    assert meta["status"] == one_leg.status
    peri = pl.DataFrame(json.loads(meta["moonhop_periapses"]))
    assert peri.select("kind", "tdb_s", "b_t_km", "b_r_km").equals(one_leg.periapses.select("kind", "tdb_s", "b_t_km", "b_r_km"))


def test_patched_chain_to_oem(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The massless-Moon legs of the same chain: one segment from the Moon's centre at the
    release to the next encounter, read back by python-oem."""
    db = moonhop.Database.default()
    found = db.chains(Encounter.at_date(DATE, vinf_kms=1.2), fly=False, max_legs=1, min_legs=1, top=200, min_alt_km=100.0)
    c = next(c for c in found if list(c.names) == ["Coo"])
    e = c.to_ephemeris(DATE)
    path = tmp_path / "patched.oem"
    e.to_oem(path)
    msg = oem.OrbitEphemerisMessage.open(path)
    assert len(msg.segments) == e.legs.height == 1
    states = list(msg.states)
    leg = e.legs.row(0, named=True)
    assert (np.abs(states[0].position - leg["r0_km"]) <= printed(np.array(leg["r0_km"]), POS_PRINTED_KM)).all()
    assert tdb_s_of(states[0].epoch) == pytest.approx(leg["tdb_s"], abs=EPOCH_PRINTED_S)
    assert tdb_s_of(states[-1].epoch) == pytest.approx(leg["tdb_s"] + leg["tof_days"] * 86_400.0, abs=EPOCH_PRINTED_S)


def test_bad_exports_are_refused(one_leg, tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(moonhop.InvalidInputError, match="object_name"):
        one_leg.to_oem(tmp_path / "a.oem", "two\nlines")
    with pytest.raises(moonhop.InvalidInputError, match="interpolation"):
        one_leg.to_oem(tmp_path / "a.oem", interpolation="SPLINE")
    with pytest.raises(moonhop.InvalidInputError, match="step_fraction"):
        one_leg.samples(step_fraction=0.0)
    with pytest.raises(moonhop.MoonhopError, match="cannot write"):
        one_leg.to_oem(tmp_path / "no" / "such" / "a.oem")
    assert not (tmp_path / "a.oem").exists()


def test_hermite_file_reads_back(one_leg, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """INTERPOLATION = HERMITE (positions with their velocities, degree 5: 3 states a window):
    python-oem's Hermite reader agrees with a degree-7 Lagrange one near the release."""
    path = tmp_path / "h.oem"
    one_leg.to_oem(path, interpolation="HERMITE", interpolation_degree=5)
    msg = oem.OrbitEphemerisMessage.open(path)
    assert (msg.segments[0].metadata["INTERPOLATION"], msg.segments[0].metadata["INTERPOLATION_DEGREE"]) == ("HERMITE", 5)
    from astropy.time import TimeDelta

    s = one_leg.samples().filter(pl.col("leg") == 1)
    e = msg.segments[0].useable_start_time + TimeDelta(1234.5, format="sec")
    want = lagrange(s["tdb_s"].to_numpy() - s["tdb_s"][0], s.select(COLUMNS).to_numpy(),
                    np.array([tdb_s_of(e) - s["tdb_s"][0]]), 7)[0]
    assert np.linalg.norm(msg(e).position - want[:3]) < 1e-2
