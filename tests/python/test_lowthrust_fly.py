"""Low-thrust arcs flown from a release (``moonhop.lowthrust.fly``) against an independent flight.

The reference flight is written out here: Horyu-VI's release elements turned into a state
(COE2RV), the SPEC §8 force with the Moon's gravity at jplephem's DE421 positions, the Sun
moved along its apparent orbit by the time shift that `scripts/reference/horyu_sun_moved.py`
(jplephem only) writes into `data/reference/horyu/sun_moved.csv`, the thrust
``1e-3 F u / m`` and the mass flow ``-F |u| / (Isp g0)``, integrated by scipy's DOP853.
The arcs chosen stay in sunlight: the reference checks that its own trajectory never enters a
shadow (conical, the Sun's radius 695,700 km), and moonhop must report no shadow crossing.
Nothing of moonhop enters the reference but the arc table's numbers.
"""

from __future__ import annotations

import csv
import datetime as dt
import math
from pathlib import Path
from typing import Any, Tuple

import numpy as np
import pytest

import moonhop
from moonhop import lowthrust as lt

from ephem_reference import J2000_JD
from thrust_reference import DAY_S, F, G0_M_S2, GM_MOON, GM_SUN, R_MOON_KM, Sky, flight, lit_margin

pytest.importorskip("jplephem")
scipy_integrate = pytest.importorskip("scipy.integrate")
oem = pytest.importorskip("oem")

ROOT = Path(__file__).resolve().parents[2]
#: Horyu-VI (its trajectory paper): 20 kg, 600 uN, Isp 1000 s, a 3 kg tank.
THRUST_N, ISP_S, WET_KG, PROPELLANT_KG = 600e-6, 1000.0, 20.0, 3.0
#: The paper's Eq. (1) release, 2017-12-15 14:56:42.2 TDB, elements with muE = 398600.4418.
EPOCH = "2017-12-15T14:56:42.2 TDB"
ELEMENTS = (206_076.92, 0.9667, 28.61, 65.96, 47.92, 148.41)
MU_ELEMENTS = 398_600.4418
SUN_SHIFT_DEG = -30.0
#: Three arcs: thrust, a coast, thrust; the lunar flyby (day 4.2) inside the last one.
ROWS = [(2.0, 112.106, 11.059, 1.0), (1.0, 0.0, 0.0, 0.0), (3.5, 129.573, 0.563, 0.8)]
#: The issue's bounds on the end state of an independent re-flight.
END_POS_KM = 1.0
END_MASS_KG = 1e-6
#: moonhop's reading of the TDB epoch text against the calendar's (hifitime's parse), s.
EPOCH_S = 1e-5
#: Agreement of two computations of one osculating eccentricity from one state.
ECC_TOL = 1e-9
#: The reference's and moonhop's closest approach: distance, km, and time, s.
APPROACH_KM = 1.0
APPROACH_S = 5.0


def t0_tdb_s() -> float:
    """2017-12-15 14:56:42.2 TDB in TDB seconds past J2000 (2000-01-01 12:00 TDB), by calendar."""
    d = dt.datetime(2017, 12, 15, 14, 56, 42, 200_000) - dt.datetime(2000, 1, 1, 12, 0, 0)
    return d.days * DAY_S + d.seconds + d.microseconds * 1e-6


def coe2rv(a: float, e: float, i: float, raan: float, argp: float, nu: float, mu: float) -> F:
    """Vallado's COE2RV: perifocal position and velocity rotated by R3(-RAAN) R1(-i) R3(-argp)."""
    i, raan, argp, nu = (math.radians(x) for x in (i, raan, argp, nu))
    p = a * (1.0 - e * e)
    r = p / (1.0 + e * math.cos(nu))
    rp = np.array([r * math.cos(nu), r * math.sin(nu), 0.0])
    vp = math.sqrt(mu / p) * np.array([-math.sin(nu), e + math.cos(nu), 0.0])

    def r3(x: float) -> F:
        return np.array([[math.cos(x), -math.sin(x), 0.0], [math.sin(x), math.cos(x), 0.0], [0.0, 0.0, 1.0]])

    r1 = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(i), -math.sin(i)], [0.0, math.sin(i), math.cos(i)]])
    q = r3(raan) @ r1 @ r3(argp)
    return np.concatenate([q @ rp, q @ vp])


def tau_s(dnu_deg: float) -> float:
    """The Sun's time shift for ``dnu_deg`` from the jplephem-only reference file."""
    with open(ROOT / "data" / "reference" / "horyu" / "sun_moved.csv") as f:
        for r in csv.DictReader(f):
            if float(r["dnu_deg"]) == dnu_deg:
                return float(r["tau_s"])
    raise AssertionError(dnu_deg)


def reference_flight(sky: Sky, y0: F) -> Tuple[F, list]:  # type: ignore[type-arg]
    """The arcs of ROWS flown by the independent flight; the end state and one dense solution
    per arc."""
    return flight(sky, y0, ROWS, THRUST_N, ISP_S)


@pytest.fixture(scope="module")
def flown() -> Any:
    sc = lt.Spacecraft(WET_KG, THRUST_N, ISP_S, PROPELLANT_KG, solar_electric=True)
    rel = lt.Release.from_elements(EPOCH, ELEMENTS, MU_ELEMENTS)
    return lt.fly(sc, rel, lt.ArcTable.from_rows(ROWS), SUN_SHIFT_DEG)


@pytest.fixture(scope="module")
def reference(flown: Any) -> Any:
    sky = Sky(t0_tdb_s(), tau_s(SUN_SHIFT_DEG))
    y0 = np.concatenate([coe2rv(*ELEMENTS, MU_ELEMENTS), [WET_KG]])
    yf, sols = reference_flight(sky, y0)
    yield sky, y0, yf, sols
    sky.close()


def test_val_scipy_end_state_and_mass(flown: Any, reference: Any) -> None:
    """The reported end state is the independent flight's within 1 km and 1e-6 kg, the release
    is the independent COE2RV at the calendar's TDB epoch, the flight stays in sunlight (the
    reference's margin is positive at every one of its steps) and moonhop reports no shadow."""
    sky, y0, yf, sols = reference
    assert flown.release.tdb_s == pytest.approx(t0_tdb_s(), abs=EPOCH_S)
    assert np.max(np.abs(flown.release.state - y0[:6])) < 1e-6
    for sol in sols:
        for t, y in zip(sol.t, sol.y.T):
            assert lit_margin(y[:3], sky.sun(t), sky.moon(t)[0]) > 0.0
    assert flown.shadows.height == 0 and flown.arcs["thrusting"].to_list() == [True, False, True]
    assert flown.status == "completed"
    dr = float(np.linalg.norm(flown.end_state[:3] - yf[:3]))
    dm = abs(float(flown.end_state[6] - yf[6]))
    print(f"end state vs scipy: {dr:.3e} km, {dm:.3e} kg")
    assert dr < END_POS_KM and dm < END_MASS_KG
    assert flown.end_tdb_s == pytest.approx(t0_tdb_s() + sum(r[0] for r in ROWS) * DAY_S, abs=EPOCH_S)
    used = THRUST_N / (ISP_S * G0_M_S2) * (ROWS[0][0] * ROWS[0][3] + ROWS[2][0] * ROWS[2][3]) * DAY_S
    assert flown.propellant_kg == pytest.approx(used, abs=END_MASS_KG)
    # The mass history is the reference's at the samples.
    tr = flown.trajectory
    t = tr["tdb_s"].to_numpy() - t0_tdb_s()
    bounds = np.cumsum([0.0] + [r[0] * DAY_S for r in ROWS])
    k = np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, len(sols) - 1)
    m_ref = np.array([sols[j].sol(s)[6] for j, s in zip(k, t)])
    assert np.max(np.abs(tr["mass_kg"].to_numpy() - m_ref)) < END_MASS_KG


def test_val_closest_approach_recomputed(flown: Any, reference: Any) -> None:
    """The flyby: its eccentricity recomputed from the reported state and jplephem's Moon, and
    its distance and time the reference trajectory's own minimum distance to the Moon."""
    sky, _, _, sols = reference
    ap = flown.approaches.row(0, named=True)
    assert not ap["impact"]
    t = ap["tdb_s"] - t0_tdb_s()
    rm, vm = sky.moon(t)
    y = np.asarray(ap["state"])
    rho, u = y[:3] - rm, y[3:6] - vm
    ev = ((u @ u - GM_MOON / np.linalg.norm(rho)) * rho - (rho @ u) * u) / GM_MOON
    assert float(np.linalg.norm(ev)) == pytest.approx(ap["ecc"], abs=ECC_TOL)
    assert float(np.linalg.norm(rho)) == pytest.approx(ap["distance_km"], abs=1e-6)
    assert ap["alt_km"] == pytest.approx(ap["distance_km"] - R_MOON_KM, abs=1e-9)
    # The reference's periapsis: the root of its radial rate, by scipy's brentq on its dense output.
    from scipy.optimize import brentq

    sol = sols[2]

    def radial(s: float) -> float:
        x = sol.sol(s)
        pm, wm = sky.moon(s)
        return float((x[:3] - pm) @ (x[3:6] - wm))

    ts = brentq(radial, t - 600.0, t + 600.0, xtol=1e-6)
    d_ref = float(np.linalg.norm(sol.sol(ts)[:3] - sky.moon(ts)[0]))
    print(f"closest approach vs scipy: {ap['distance_km'] - d_ref:.3e} km, {t - ts:.3e} s; alt {ap['alt_km']:.1f} km, e {ap['ecc']:.4f}")
    assert abs(ap["distance_km"] - d_ref) < APPROACH_KM and abs(t - ts) < APPROACH_S


def test_oem_reads_back(flown: Any, tmp_path: Path) -> None:
    """The OEM read back by python-oem is the trajectory (one segment per arc, the arcs'
    boundary samples in both), and the Parquet file keeps the mass."""
    path = tmp_path / "lt.oem"
    flown.to_oem(path, "HORYU-VI", "2017-000A", creation_date="2026-12-22T00:00:00Z")
    msg = oem.OrbitEphemerisMessage.open(path)
    assert len(msg.segments) == len(ROWS)
    states = list(msg.states)
    tt = np.array([((s.epoch.tdb.jd1 - J2000_JD) + s.epoch.tdb.jd2) * DAY_S for s in states])
    yy = np.array([s.vector for s in states])
    assert all(s.frame == "ICRF" and s.center == "EARTH" and s.epoch.scale == "tdb" for s in states)
    _, first = np.unique(np.round(tt, 3), return_index=True)
    tr = flown.trajectory
    assert len(first) == tr.height
    want = tr.select("x_km", "y_km", "z_km", "vx_kms", "vy_kms", "vz_kms").to_numpy()
    assert np.max(np.abs(tt[first] - tr["tdb_s"].to_numpy())) < 1e-6
    assert np.max(np.abs(yy[first, :3] - want[:, :3])) < 1e-8 * max(1.0, float(np.max(np.abs(want[:, :3]))))
    assert np.max(np.abs(yy[first, 3:] - want[:, 3:])) < 1e-11
    assert "mass is not in this file" in path.read_text()
    import polars as pl

    pq = tmp_path / "lt.parquet"
    flown.to_parquet(pq)
    back = pl.read_parquet(pq)
    assert back["mass_kg"].to_list() == tr["mass_kg"].to_list()


def one_line(excinfo: Any, needle: str) -> None:
    msg = str(excinfo.value)
    assert isinstance(excinfo.value, moonhop.InvalidInputError) and needle in msg and "\n" not in msg, msg


@pytest.mark.parametrize("kw,needle", [
    ({"thrust_n": -1e-3}, "thrust_n"),
    ({"isp_s": -1000.0}, "isp_s"),
    ({"propellant_kg": 25.0}, "propellant_kg"),
    ({"wet_mass_kg": 0.0}, "wet_mass_kg"),
])
def test_bad_spacecraft(kw: Any, needle: str) -> None:
    args = {"wet_mass_kg": WET_KG, "thrust_n": THRUST_N, "isp_s": ISP_S, "propellant_kg": PROPELLANT_KG, **kw}
    with pytest.raises(moonhop.InvalidInputError) as e:
        lt.Spacecraft(**args)
    one_line(e, needle)


@pytest.mark.parametrize("table,needle", [
    ("1 2\n", "line 1"),
    ("1 2 3\n1 x 3\n", "line 2"),
    ("-1 2 3\n", "duration_days"),
    ("1 2 95\n", "beta_deg"),
    ("1 2 3 1.5\n", "throttle"),
])
def test_bad_arc_table(table: str, needle: str) -> None:
    with pytest.raises(moonhop.InvalidInputError) as e:
        lt.ArcTable.parse(table)
    one_line(e, needle)


def test_bad_release() -> None:
    sc = lt.Spacecraft.horyu_vi()
    arcs = lt.ArcTable.from_rows([(1.0, 0.0, 0.0)])
    for rel, needle in [
        (lt.Release.from_state(EPOCH, [6000.0, 0.0, 0.0, 0.0, 8.0, 0.0]), "inside the Earth"),
        (lt.Release.from_state("1850-01-01T00:00:00Z", [70_000.0, 0.0, 0.0, 0.0, 2.0, 0.0]), "outside the ephemeris kernel's range"),
        (lt.Release.from_state("2060-01-01T00:00:00Z", [70_000.0, 0.0, 0.0, 0.0, 2.0, 0.0]), "outside the ephemeris kernel's range"),
    ]:
        with pytest.raises(moonhop.InvalidInputError) as e:
            lt.fly(sc, rel, arcs)
        one_line(e, needle)
    # A flight that runs past the kernel's last date (2053-10-09).
    late = lt.Release.from_state("2053-10-05T00:00:00Z", [70_000.0, 0.0, 0.0, 0.0, 2.0, 0.0])
    with pytest.raises(moonhop.InvalidInputError) as e:
        lt.fly(sc, late, lt.ArcTable.from_rows([(10.0, 0.0, 0.0)]))
    one_line(e, "needed by a flight of")
    rel = lt.Release.from_elements(EPOCH, ELEMENTS, MU_ELEMENTS)
    for shift, needle in [(float("nan"), "sun_shift_deg"), (1e308, "invalid sun_shift_deg = 1e308: is too large")]:
        with pytest.raises(moonhop.InvalidInputError) as e:
            lt.fly(sc, rel, arcs, shift)
        one_line(e, needle)
    with pytest.raises(moonhop.InvalidInputError) as e:
        lt.Release.from_elements(EPOCH, (-1.0, 0.5, 0.0, 0.0, 0.0, 0.0), MU_ELEMENTS)
    one_line(e, "a_km")
    with pytest.raises(moonhop.InvalidInputError) as e:
        lt.Release.from_state(EPOCH, [1.0, 2.0])
    one_line(e, "state")


def test_presets_are_the_papers() -> None:
    """The presets are the missions' numbers (the issue's: LunaH-Map 14 kg, 0.65 mN, 1,200 s,
    1.5 kg; Horyu-VI 20 kg, 600 uN, 1,000 s, the 3 kg tank), solar-electric."""
    assert lt.Spacecraft.lunah_map() == lt.Spacecraft(14.0, 0.65e-3, 1200.0, 1.5, True)
    assert lt.Spacecraft.horyu_vi() == lt.Spacecraft(WET_KG, THRUST_N, ISP_S, PROPELLANT_KG, True)
    t1 = lt.ArcTable.horyu_vi(1)
    assert len(t1) == 6 and t1.duration_days == pytest.approx(81.539, abs=1e-9)
    a, b = math.radians(131.268), math.radians(48.833)
    assert t1.arcs.row(3, named=True)["dir_z"] == pytest.approx(math.sin(b), abs=1e-15)
    assert t1.arcs.row(3, named=True)["dir_x"] == pytest.approx(math.cos(a) * math.cos(b), abs=1e-15)


def test_plots_draw_the_thrust_arcs(flown: Any) -> None:
    """The three plots (Agg): the thrust arcs are the thrusting samples (two runs here: the
    coast between them is thin), both frames; the accelerations and the mass are the columns."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for frame, cols in (("icrf", ("x_km", "y_km")), ("se-rot", ("x_se_km", "y_se_km"))):
        ax = flown.plot_trajectory(frame)
        thick = [ln for ln in ax.get_lines() if ln.get_gid() == "moonhop-thrust"]
        assert len(thick) == 2
        on = flown.trajectory.filter(flown.trajectory["thrusting"])
        xs = np.concatenate([ln.get_xdata() for ln in thick])
        assert np.isin(on[cols[0]].to_numpy() / 1e6, xs).all()
        plt.close("all")
    ax = flown.plot_accelerations()
    g = [ln for ln in ax.get_lines() if ln.get_gid() == "moonhop-sun-gradient"][0]
    assert np.array_equal(g.get_ydata(), flown.trajectory["sun_gradient_kms2"].to_numpy())
    ax = flown.plot_mass()
    m = [ln for ln in ax.get_lines() if ln.get_gid() == "moonhop-mass"][0]
    assert np.array_equal(m.get_ydata(), flown.trajectory["mass_kg"].to_numpy())
    plt.close("all")
    with pytest.raises(moonhop.InvalidInputError):
        flown.plot_trajectory("eci")


def test_lowthrust_figures_are_saved(flown: Any, tmp_path: Path) -> None:
    """``plot.lowthrust_figures`` writes the three PNGs it names and leaves no figure open."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from moonhop import plot

    paths = plot.lowthrust_figures(flown, str(tmp_path), "t", title="x")
    assert [Path(p).name for p in paths] == ["t_trajectory.png", "t_accelerations.png", "t_mass.png"]
    assert all(Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)
    assert plt.get_fignums() == []


def test_val_thrust_and_solar_gradient_accelerations(flown: Any, reference: Any) -> None:
    """The columns of the paper's Fig. 5: the thrust acceleration ``1e-3 F |u| / m`` where the
    engine is on, and the Sun's gradient ``-muS ((r - rS)/|r - rS|^3 + rS/|rS|^3)`` with the
    reference's moved Sun, recomputed here at a few samples."""
    sky = reference[0]
    tr = flown.trajectory
    for k in range(0, tr.height, max(1, tr.height // 7)):
        r = tr.row(k, named=True)
        t = r["tdb_s"] - t0_tdb_s()
        thr = ROWS[r["segment"]][3] if r["thrusting"] else 0.0
        assert r["thrust_kms2"] == pytest.approx(1e-3 * THRUST_N * thr / r["mass_kg"], rel=1e-12)
        p = np.array([r["x_km"], r["y_km"], r["z_km"]])
        s = sky.sun(t)
        g = -GM_SUN * ((p - s) / np.linalg.norm(p - s) ** 3 + s / np.linalg.norm(s) ** 3)
        assert r["sun_gradient_kms2"] == pytest.approx(float(np.linalg.norm(g)), rel=1e-6)
