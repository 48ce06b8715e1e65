"""A release flown to its first lunar flyby (moonhop.ephemeris.first_flyby) against scipy and
jplephem.

Each release is flown again here by scipy's DOP853 (rtol 1e-12) with the Earth-Moon-Sun
point-mass force written out below, the bodies from jplephem on the same de421.bsp and DE421's
GM values (test_ephem_legs, from Folkner et al. 2009); the periapsis is located by scipy's own
event finder, the osculating hyperbola and its B-plane by the formulas of this file, the
elements converted to a state through the eccentric anomaly (not the true anomaly moonhop
uses). Nothing of moonhop enters the expected values.
"""

from __future__ import annotations

import datetime as dt
import json
import math
from typing import Callable, Dict, List, Tuple

import numpy as np
import numpy.typing as npt
import pytest

import moonhop
from moonhop import ephemeris as me
from moonhop.chains import Encounter

from ephem_reference import J2000_JD, kernel_path, tdb_jd
from hostile_common import assert_one_line_error, run
from test_ephem_legs import GM_EARTH, GM_MOON, GM_SUN, fly_scipy

pytest.importorskip("jplephem")
scipy_integrate = pytest.importorskip("scipy.integrate")

F = npt.NDArray[np.float64]

#: Horyu-VI's release, Eq. (1) of its trajectory paper: 2017-12-15 14:56:42.2 TDB, a, e, i,
#: RAAN, argument of perigee, true anomaly (km, deg), with the GM it was written with.
HORYU_TDB = dt.datetime(2017, 12, 15, 14, 56, 42, 200_000)
HORYU = (206_076.92, 0.9667, 28.61, 65.96, 47.92, 148.41)
MU_HORYU = 398_600.4418
R_MOON = 1737.4
#: The Moon's sphere of influence, km: aM (muM / muE)^(2/5) with the model's aM (SPEC §1).
SOI_KM = 384_400.0 * (4_902.800066 / 398_600.4418) ** 0.4

#: Agreement asked of moonhop and the re-flown release.
EPOCH_TOL_S = 1.0
POS_TOL_KM = 1.0
VINF_TOL_KMS = 1e-4
B_TOL_KM = 1.0


def tdb_s_of(t: dt.datetime) -> float:
    """TDB seconds past J2000 of a TDB calendar date."""
    return (t - dt.datetime(2000, 1, 1, 12)).total_seconds()


def tdb_s_of_utc(utc: str) -> float:
    """TDB seconds past J2000 of an ISO UTC date (ephem_reference's leap seconds)."""
    unix = dt.datetime.fromisoformat(utc.replace("Z", "+00:00")).timestamp()
    jd, frac = tdb_jd(np.array([unix]))
    return float(((jd[0] - J2000_JD) + frac[0]) * 86_400.0)


def elements_to_state(a: float, e: float, i_deg: float, raan_deg: float, argp_deg: float, nu_deg: float,
                      mu: float) -> F:
    """An ellipse's state through its eccentric anomaly E: r = a (cos E - e, sqrt(1 - e^2) sin E),
    v = sqrt(mu a) / r (-sin E, sqrt(1 - e^2) cos E) in the perifocal frame, then rotated by
    R3(-RAAN) R1(-i) R3(-argp) as matrices."""
    nu = math.radians(nu_deg)
    big_e = 2.0 * math.atan(math.sqrt((1 - e) / (1 + e)) * math.tan(nu / 2))
    b = math.sqrt(1 - e * e)
    r_pf = a * np.array([math.cos(big_e) - e, b * math.sin(big_e), 0.0])
    r = float(np.linalg.norm(r_pf))
    v_pf = math.sqrt(mu * a) / r * np.array([-math.sin(big_e), b * math.cos(big_e), 0.0])

    def r3(x: float) -> F:
        c, s = math.cos(x), math.sin(x)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])

    def r1(x: float) -> F:
        c, s = math.cos(x), math.sin(x)
        return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])

    m = r3(math.radians(raan_deg)) @ r1(math.radians(i_deg)) @ r3(math.radians(argp_deg))
    return np.concatenate([m @ r_pf, m @ v_pf])


_KERNEL: List = []


@pytest.fixture(scope="module", autouse=True)
def _close_kernel():  # type: ignore[no-untyped-def]
    yield
    while _KERNEL:
        _KERNEL.pop().close()


def bodies(tdb0_s: float) -> Callable[[float], Tuple[F, F, F]]:
    """Geocentric Moon position, Moon velocity (km/s) and Sun position t s after `tdb0_s`."""
    from jplephem.spk import SPK

    if not _KERNEL:
        _KERNEL.append(SPK.open(kernel_path()))
    k = _KERNEL[0]

    def at(t: float) -> Tuple[F, F, F]:
        fr = (tdb0_s + t) / 86_400.0
        rm, vm = k[3, 301].compute_and_differentiate(J2000_JD, fr)
        re, ve = k[3, 399].compute_and_differentiate(J2000_JD, fr)
        sun = k[0, 10].compute(J2000_JD, fr) - k[0, 3].compute(J2000_JD, fr) - re
        return rm - re, (vm - ve) / 86_400.0, sun

    return at


def reflown(tdb0_s: float, y0: F, days: float = 10.0) -> Dict[str, float]:
    """The release flown by scipy with the Moon's gravity to its first lunar periapsis inside the
    sphere of influence (or its first crossing of the Moon's surface): the epoch (s after the
    release) and the selenocentric state there."""
    at = bodies(tdb0_s)

    def third(mu: float, r: F, p: F) -> F:
        d = r - p
        return -mu * (d / np.linalg.norm(d) ** 3 + p / np.linalg.norm(p) ** 3)

    def rhs(t: float, y: F) -> F:
        rm, _, rs = at(t)
        a = -GM_EARTH * y[:3] / np.linalg.norm(y[:3]) ** 3 + third(GM_SUN, y[:3], rs) + third(GM_MOON, y[:3], rm)
        return np.concatenate([y[3:], a])

    def rel(t: float, y: F) -> Tuple[F, F]:
        rm, vm, _ = at(t)
        return y[:3] - rm, y[3:] - vm

    def periapsis(t: float, y: F) -> float:
        rho, u = rel(t, y)
        return float(rho @ u)

    def surface(t: float, y: F) -> float:
        return float(np.linalg.norm(rel(t, y)[0]) - R_MOON)

    periapsis.direction = 1  # type: ignore[attr-defined]
    surface.direction = -1  # type: ignore[attr-defined]
    surface.terminal = True  # type: ignore[attr-defined]
    sol = scipy_integrate.solve_ivp(rhs, (0.0, days * 86_400.0), y0, method="DOP853", rtol=1e-12, atol=1e-9,
                                    events=(periapsis, surface))
    assert sol.status >= 0, sol.message
    hits = [(t, y, False) for t, y in zip(sol.t_events[0], sol.y_events[0])]
    hits += [(t, y, True) for t, y in zip(sol.t_events[1], sol.y_events[1])]
    for t, y, impact in sorted(hits, key=lambda h: h[0]):
        rho, u = rel(t, y)
        if impact or np.linalg.norm(rho) < SOI_KM:
            return {"t_s": float(t), "impact": impact, "rho": rho, "u": u}  # type: ignore[dict-item]
    pytest.fail("the re-flown release meets no lunar periapsis inside the sphere of influence")
    raise AssertionError


def hyperbola(rho: F, u: F) -> Dict[str, float]:
    """The osculating selenocentric orbit: eccentricity, v-infinity, periapsis radius, the
    incoming asymptote's direction S and (B . T, B . R). S from the asymptote's true anomaly
    nu_inf = acos(-1/e); B is the limit of the position's part normal to S far back along the
    incoming branch (the conic equation at nu just inside -nu_inf); T = S x z / |S x z|,
    R = S x T."""
    mu = GM_MOON
    r, v = float(np.linalg.norm(rho)), float(np.linalg.norm(u))
    h = np.cross(rho, u)
    energy = v * v / 2 - mu / r
    a = -mu / (2 * energy)
    e = math.sqrt(1 + 2 * energy * float(h @ h) / mu**2)
    # The periapsis direction: the eccentricity vector written as (v x h)/mu - rho/r.
    ehat = np.cross(u, h) / mu - rho / r
    ehat /= np.linalg.norm(ehat)
    qhat = np.cross(h / np.linalg.norm(h), ehat)
    nu_inf = math.acos(-1 / e)
    pos = lambda nu: a * (1 - e * e) / (1 + e * math.cos(nu)) * (math.cos(nu) * ehat + math.sin(nu) * qhat)  # noqa: E731
    # Far back on the incoming branch the position points along -nu_inf; the motion is opposite.
    s = -(math.cos(nu_inf) * ehat - math.sin(nu_inf) * qhat)
    far = pos(-nu_inf + 1e-8)
    b = far - (far @ s) * s
    t_ax = np.cross(s, [0.0, 0.0, 1.0])
    t_ax /= np.linalg.norm(t_ax)
    r_ax = np.cross(s, t_ax)
    return {"ecc": e, "vinf": math.sqrt(2 * energy), "rp": a * (1 - e), "s": s, "bt": float(b @ t_ax),  # type: ignore[dict-item]
            "br": float(b @ r_ax)}


def check_flyby(f: me.FirstFlyby, tdb0_s: float, y0: F) -> None:
    ref = reflown(tdb0_s, y0)
    assert not ref["impact"]
    assert abs(f.release_tdb_s - tdb0_s) < 1e-3
    assert np.allclose(f.release_state, y0, rtol=0, atol=1e-6)
    assert abs(f.tdb_s - (tdb0_s + ref["t_s"])) < EPOCH_TOL_S, (f.tdb_s - tdb0_s, ref["t_s"])
    assert abs(f.since_release_days * 86_400.0 - ref["t_s"]) < EPOCH_TOL_S
    rho = np.asarray(ref["rho"])
    assert np.linalg.norm(f.moon_state[:3] - rho) < POS_TOL_KM, f.moon_state[:3] - rho
    assert abs(f.alt_km - (np.linalg.norm(rho) - R_MOON)) < POS_TOL_KM
    hy = hyperbola(rho, np.asarray(ref["u"]))
    assert abs(f.vinf_kms - hy["vinf"]) < VINF_TOL_KMS
    assert abs(f.ecc - hy["ecc"]) < 1e-4
    assert np.linalg.norm(f.vinf_in_icrf_kms - hy["vinf"] * np.asarray(hy["s"])) < VINF_TOL_KMS
    assert abs(f.b_t_km - hy["bt"]) < B_TOL_KM and abs(f.b_r_km - hy["br"]) < B_TOL_KM, (f.b_t_km, f.b_r_km, hy)
    # The Moon's frame at the periapsis (SPEC §8) from jplephem, and the tables' local form.
    rm, vm, sun = bodies(tdb0_s)(ref["t_s"])
    rh = rm / np.linalg.norm(rm)
    hh = np.cross(rm, vm) / np.linalg.norm(np.cross(rm, vm))
    vh = np.cross(hh, rh)
    w = f.vinf_in_icrf_kms
    assert np.allclose(f.vinf_in_moon_frame_kms, [w @ rh, w @ vh, w @ hh], atol=1e-6)
    radial, along = w @ rh, w @ vh
    assert f.arrival == ("o" if radial > 0 else "i")
    local = f.vinf_kms * np.array([radial, along]) / math.hypot(radial, along)
    assert np.allclose(f.vinf_local_kms, local, atol=1e-9)
    assert abs(f.beta_f_deg - math.degrees(math.asin(w @ hh / f.vinf_kms))) < 1e-6
    # The solar phase (SPEC §8) at the periapsis.
    a = -sun + (sun @ hh) * hh
    theta = math.degrees(math.atan2(rh @ np.cross(hh, a), rh @ a)) % 360.0
    assert abs((f.theta_deg - theta + 180) % 360 - 180) < 1e-4
    # Inclinations of the orbit's plane: the ecliptic pole (0, -sin eps, cos eps).
    eps = math.radians(84_381.406 / 3600)
    h = np.cross(rho, np.asarray(ref["u"]))
    incl = math.degrees(math.acos(h @ np.array([0.0, -math.sin(eps), math.cos(eps)]) / np.linalg.norm(h)))
    assert abs(f.incl_ecliptic_deg - incl) < 1e-3


def test_val_elements_to_state_via_the_eccentric_anomaly() -> None:
    """Horyu-VI's elements: moonhop's state (true anomaly) against the eccentric anomaly's."""
    f = me.first_flyby(dt.datetime(2017, 12, 15, 16, 55, 33), elements=HORYU, mu_km3s2=MU_HORYU)
    want = elements_to_state(*HORYU, mu=MU_HORYU)
    assert np.linalg.norm(f.release_state[:3] - want[:3]) < 1e-6
    assert np.linalg.norm(f.release_state[3:] - want[3:]) < 1e-12
    # 70,000 km above the Earth, as the paper says.
    assert abs(np.linalg.norm(want[:3]) - 6378.137 - 70_000.0) < 500.0


def test_val_horyu_release_impacts_the_moon_in_de421() -> None:
    """Eq. (1)'s release at its TDB epoch: re-flown, it crosses the Moon's surface 4.2 d later,
    at the date moonhop reports (to 1 s), on the osculating orbit whose periapsis moonhop
    reports (to 1 km)."""
    t0 = tdb_s_of(HORYU_TDB)
    with pytest.raises(moonhop.InvalidInputError, match="impacts the Moon before any lunar flyby") as info:
        me.first_flyby("2017-12-15 14:56:42.2 TDB", elements=HORYU, mu_km3s2=MU_HORYU)
    msg = str(info.value)
    assert "\n" not in msg
    ref = reflown(t0, elements_to_state(*HORYU, mu=MU_HORYU))
    assert ref["impact"]
    date = msg.split("surface on ")[1].split(" ")[0]
    assert abs(tdb_s_of_utc(date) - (t0 + ref["t_s"])) < EPOCH_TOL_S, (date, ref["t_s"])
    rho, u = np.asarray(ref["rho"]), np.asarray(ref["u"])
    h = np.cross(rho, u)
    e = np.linalg.norm(np.cross(u, h) / GM_MOON - rho / np.linalg.norm(rho))
    rp = float(h @ h) / (GM_MOON * (1 + e))
    got = float(msg.split("osculating periapsis ")[1].split(" km")[0])
    assert abs(got - rp) < POS_TOL_KM, (got, rp)


@pytest.fixture(scope="module")
def horyu_later() -> me.FirstFlyby:
    """Eq. (1)'s elements released 2 h later (the Moon ~1.1 deg further along its orbit, as the
    paper's sensitivity study moves it), the epoch given in TDB."""
    return me.first_flyby("2017-12-15T16:56:42.2 TDB", elements=HORYU, mu_km3s2=MU_HORYU)


def test_val_horyu_two_hours_later_flies_by_as_scipy_flies_it(horyu_later: me.FirstFlyby) -> None:
    t0 = tdb_s_of(HORYU_TDB + dt.timedelta(hours=2))
    check_flyby(horyu_later, t0, elements_to_state(*HORYU, mu=MU_HORYU))
    assert not horyu_later.captured and 0.0 < horyu_later.alt_km < 1000.0


def test_val_cartesian_release_flies_by_as_scipy_flies_it() -> None:
    """A state 50,000 km behind the Moon (jplephem's, 2024-05-01 UTC), 1 km/s along its motion,
    offset 5,000 km out of its plane and 3,000 km outward: a flyby some 1,000 km up."""
    utc = "2024-05-01T00:00:00Z"
    t0 = tdb_s_of_utc(utc)
    rm, vm, _ = bodies(t0)(0.0)
    rh = rm / np.linalg.norm(rm)
    hh = np.cross(rm, vm) / np.linalg.norm(np.cross(rm, vm))
    vh = np.cross(hh, rh)
    y0 = np.concatenate([rm - 5e4 * vh + 5e3 * hh + 3e3 * rh, vm + 1.0 * vh])
    f = me.first_flyby(utc, state=y0)
    check_flyby(f, t0, y0)
    assert f.release_date == "2024-05-01T00:00:00.000Z"


def test_encounter_starts_a_chain_search_from_the_flyby(horyu_later: me.FirstFlyby) -> None:
    enc = horyu_later.encounter()
    assert isinstance(enc, Encounter)
    assert enc.date == horyu_later.date and enc.vinf_local_kms == horyu_later.vinf_local_kms
    assert abs(enc.vinf_kms - horyu_later.vinf_kms) < 1e-12  # type: ignore[operator]
    assert abs(enc.theta_deg - horyu_later.theta_deg) < 1e-5
    found = moonhop.Database.default().chains(enc, max_legs=1, fly=False, top=3)
    assert len(found) > 0


def test_a_captured_release_is_flagged() -> None:
    """Circular 500 km above the Moon: its first periapsis has e < 1, no v-infinity, and no
    encounter."""
    utc = "2024-05-01T00:00:00Z"
    rm, vm, _ = bodies(tdb_s_of_utc(utc))(0.0)
    hh = np.cross(rm, vm) / np.linalg.norm(np.cross(rm, vm))
    rc = R_MOON + 500.0
    side = np.cross(hh, rm / np.linalg.norm(rm))
    y0 = np.concatenate([rm + rc * side, vm + math.sqrt(GM_MOON / rc) * hh])
    f = me.first_flyby(utc, state=y0)
    assert f.captured and f.ecc < 1 and math.isnan(f.vinf_kms) and math.isnan(f.b_t_km)
    with pytest.raises(moonhop.InvalidInputError, match="captured"):
        f.encounter()


BAD = [
    (dict(state=(7000.0, 0, 0, 0, 8.0, 0), elements=HORYU), "exactly one of state and elements"),
    (dict(), "exactly one of state and elements"),
    (dict(elements=HORYU), "mu_km3s2 = None"),
    (dict(state=(7000.0, 0, 0, 0, 8.0, 0), mu_km3s2=MU_HORYU), "it goes with elements"),
    (dict(state=(7000.0, 0, 0)), "expected 6 numbers"),
    (dict(state=(math.nan, 0, 0, 0, 8.0, 0)), "release position = NaN"),
    (dict(state=(6000.0, 0, 0, 0, 8.0, 0)), "inside the Earth"),
    (dict(elements=(206_076.92, -0.1, 28.61, 65.96, 47.92, 148.41), mu_km3s2=MU_HORYU), "invalid e = -0.1"),
    (dict(elements=(206_076.92, 1.0, 28.61, 65.96, 47.92, 148.41), mu_km3s2=MU_HORYU), "a parabola"),
    (dict(elements=(206_076.92, 1.2, 28.61, 65.96, 47.92, 148.41), mu_km3s2=MU_HORYU), "must be < 0 for a hyperbola"),
    (dict(elements=(-206_076.92, 0.5, 28.61, 65.96, 47.92, 148.41), mu_km3s2=MU_HORYU), "must be > 0 for an ellipse"),
    (dict(elements=HORYU, mu_km3s2=0.0), "invalid mu_km3s2 = 0"),
    (dict(elements=HORYU, mu_km3s2=math.inf), "invalid mu_km3s2 = inf"),
    (dict(elements=HORYU, mu_km3s2=MU_HORYU, max_days=0.0), "invalid max_days = 0"),
    (dict(elements=HORYU, mu_km3s2=MU_HORYU, max_days="x"), "invalid max_days"),
]


@pytest.mark.parametrize("kwargs,needle", BAD, ids=[n for _, n in BAD])
def test_bad_input_is_one_line_invalid_input(kwargs: Dict[str, object], needle: str) -> None:
    with pytest.raises(moonhop.InvalidInputError) as info:
        me.first_flyby("2017-12-15T14:56:42.2 TDB", **kwargs)  # type: ignore[arg-type]
    assert needle in str(info.value) and "\n" not in str(info.value), str(info.value)
    assert isinstance(info.value, ValueError)


def test_bad_dates_and_a_missed_moon_are_one_line_errors() -> None:
    for date, needle in [("2017-13-15", "invalid date"), ("2070-01-01", "outside the ephemeris kernel's range")]:
        with pytest.raises(moonhop.InvalidInputError, match=needle):
            me.first_flyby(date, state=(7000.0, 0, 0, 0, 8.0, 0))
    # A low orbit in 2 days: no periapsis about the Moon, the closest approach named.
    with pytest.raises(moonhop.InvalidInputError, match="closest approach to the Moon .* km on 2017-12-1") as info:
        me.first_flyby("2017-12-15", elements=(7000.0, 0.001, 28.6, 0, 0, 0), mu_km3s2=MU_HORYU, max_days=2.0)
    assert "\n" not in str(info.value)


HORYU_CLI = ["--release-elements", ",".join(str(x) for x in HORYU), "--mu", str(MU_HORYU)]


def test_cli_flyby_json_matches_the_python_api(horyu_later: me.FirstFlyby) -> None:
    r = run(["flyby", "--epoch", "2017-12-15T16:56:42.2 TDB", *HORYU_CLI, "--ephemeris", kernel_path(), "--json"])
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    fb = out["flyby"]
    assert fb["utc"] == horyu_later.date and fb["tdb_s"] == horyu_later.tdb_s
    assert fb["alt_km"] == horyu_later.alt_km and fb["vinf_kms"] == horyu_later.vinf_kms
    assert fb["vinf_local_kms"] == list(horyu_later.vinf_local_kms)
    table = run(["flyby", "--epoch", "2017-12-15T16:56:42.2 TDB", *HORYU_CLI, "--ephemeris", kernel_path()])
    assert table.returncode == 0 and horyu_later.date in table.stdout and "b_t_km" in table.stdout


@pytest.mark.parametrize("args,names", [
    (["--epoch", "2017-12-15T14:56:42.2 TDB", *HORYU_CLI], ["impacts the Moon"]),
    (["--epoch", "2017-13-15", *HORYU_CLI], ["--epoch"]),
    (["--epoch", "2017-12-15", "--release-state", "1,2,3"], ["--release-state"]),
    (["--epoch", "2017-12-15", "--release-state", "7000,0,0,0,8,nan"], ["release velocity"]),
    (["--epoch", "2017-12-15", "--release-elements", "206076.92,1,28.61,65.96,47.92,148.41", "--mu", "398600.4418"], ["parabola"]),
    (["--epoch", "2017-12-15", "--release-elements", ",".join(str(x) for x in HORYU)], ["--mu"]),
    (["--epoch", "2017-12-15", "--release-state", "7000,0,0,0,8,0", *HORYU_CLI], ["--release-elements", "--release-state"]),
    (["--epoch", "2017-12-15"], ["--release-state", "--release-elements"]),
    (["--epoch", "2017-12-15", *HORYU_CLI, "--mu", "-1"], ["--mu"]),
    (["--epoch", "2017-12-15", "--release-elements", ",".join(str(x) for x in HORYU), "--mu", "-1"], ["--mu"]),
    (["--epoch", "2017-12-15", *HORYU_CLI, "--max-days", "nan"], ["--max-days"]),
])
def test_cli_bad_input_is_one_line_exit_2(args: List[str], names: List[str]) -> None:
    r = run(["flyby", *args, "--ephemeris", kernel_path()])
    assert_one_line_error(r, " ".join(args), names)


def test_val_chains_from_a_release_fly_from_the_release_state(horyu_later: me.FirstFlyby) -> None:
    """A search from the flyby of a release flies its chains from the release state itself: the
    first node is the deployment, at the release epoch with the release state arriving; its
    correction manoeuvre is the jump of the velocity there and is counted in the impulses; the
    first periapsis is a flyby (the natural one, retargeted); every segment between two nodes,
    flown again by scipy's DOP853 over jplephem's bodies (test_ephem_legs.fly_scipy), meets the
    next node within 1 km."""
    found = moonhop.Database.default().chains(horyu_later.encounter(), max_legs=2, top=1, objective="max_vinf")
    assert len(found) == 1, found.flights
    g = found[0].gravity
    assert g is not None and g.ok, g
    nodes = list(g.nodes.iter_rows(named=True))
    first = nodes[0]
    assert first["kind"] == "deployment" and abs(first["tdb_s"] - horyu_later.release_tdb_s) < 1e-6
    assert np.allclose(first["y_in"], horyu_later.release_state, rtol=0, atol=1e-9)
    dv = np.array(first["y_out"]) - np.array(first["y_in"])
    assert np.allclose(dv[:3], 0.0) and abs(np.linalg.norm(dv[3:]) - g.deploy_dv_kms) < 1e-12
    assert g.deploy_dv_kms > 0.0
    assert abs(g.total_dv_kms - g.deploy_dv_kms - float(g.periapses["dv_kms"].sum())) < 1e-9
    assert g.periapses["kind"].to_list()[0] == "flyby" and "release" not in g.periapses["kind"].to_list()
    for a, b in zip(nodes, nodes[1:]):
        y, _ = fly_scipy(a["date"], np.array(a["y_out"]), b["tdb_s"] - a["tdb_s"], True)
        assert np.linalg.norm(y[:3] - np.array(b["y_in"])[:3]) < 1.0, (found[0].names, a["kind"], a["date"])
