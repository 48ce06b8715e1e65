"""Chains for a CubeSat released on the Artemis I launch day, flown in the real ephemeris.

The launch date of a rideshare is fixed: here 2022-11-16T06:47:44Z. Its solar phase (DE421)
fixes which legs of the tables exist; this example searches two chains from it, both starting
from a release at the Moon:

- an escape (in the spirit of NEA Scout): released at 0.6 km/s, a chain of three legs that
  raises v-infinity leg by leg;
- a capture in the LunaH-Map style: released at 1.2 km/s, a chain that lowers the arrival
  v-infinity, then a burn into a 100 km x 10,000 km lunar orbit.

Each chain is refined to exact ballistic flybys in the model, then flown in DE421
(``Chain.to_ephemeris``): its legs re-converged one after the other in 3-D (massless Moon),
each departing when the previous one really arrives, the flybys patched conics between the
real v-infinity vectors. The example prints what the real ephemeris costs on top of the model:
the flyby impulses (zero in the model) and, for the capture, the change of the capture burn.
Then both are flown again with the Moon's gravity (``gravity=True``): multiple shooting
between lunar periapses from a release 100 km above the Moon, the impulses minimised (for the
capture, with the speed at its last periapsis, put at 100 km). It prints the impulses they
need.

Run from anywhere:  python examples/artemis_i.py [--out DIR] [--date ISO]
It prints the chains, writes DIR/artemis_i.json and DIR/artemis_i_{escape,capture}.png (the DE421
trajectory in se-rot over the model's, and the one with the Moon's gravity). Needs DE421 (``pip install skyfield-data``).
"""

from __future__ import annotations

import argparse
import json
import os
from typing import Any, Dict, Iterator, Optional, Tuple

import polars as pl

import moonhop
from moonhop.chains import Encounter

LAUNCH = "2022-11-16T06:47:44Z"
MIN_ALT_KM = 100.0
PERI_ALT_KM, APO_ALT_KM = 100.0, 10_000.0
#: Patched flybys higher than this are far from hyperbolas (the Moon's sphere of influence is
#: ~66,000 km): such chains are not taken.
MAX_PATCHED_ALT_KM = 20_000.0
#: Longest leg searched, days. The tables reach 180 d, but their long legs of many revolutions
#: (up to 15 perigee passes) rarely re-converge in DE421: each revolution adds to what the real
#: Moon's eccentric, inclined orbit and the real Sun change.
MAX_LEG_TOF_DAYS = 120.0
#: Chains flown with the Moon's gravity before giving up (about a second each).
MAX_GRAVITY_TRIES = 4


def capture_dv_kms(vinf_kms: float) -> float:
    """Burn at a 100 km periapsis from a hyperbola of ``vinf_kms`` into the 100 x 10,000 km orbit."""
    return float(moonhop.flyby.capture_dv(vinf_kms, PERI_ALT_KM, APO_ALT_KM))


def flyable(found: Any, date: str) -> Iterator[Tuple[Any, Any]]:
    """The refined chains whose every leg re-converges in DE421 in its own family with flybys
    above 100 km and below MAX_PATCHED_ALT_KM, in order, each with its ephemeris version."""
    for chain in found.refine(only_ok=True):
        eph = chain.to_ephemeris(date)
        if eph.ok and bool((eph.flybys["alt_km"] < MAX_PATCHED_ALT_KM).all()):
            yield chain, eph
            continue
        why = eph.lost_reason or ("a leg changes family or a flyby needs a periapsis below 100 km" if not eph.ok else
                                  f"a patched flyby above {MAX_PATCHED_ALT_KM:,.0f} km")
        print(f"  {' > '.join(chain.names)} does not survive DE421 ({why})")


def first_flyable(found: Any, date: str) -> Optional[Tuple[Any, Any]]:
    """The first of :func:`flyable`."""
    return next(flyable(found, date), None)


def report(title: str, chain: Any, eph: Any) -> Dict[str, Any]:
    print(f"\n== {title}: {' > '.join(chain.names)} (model) -> {' > '.join(eph.legs['name'].to_list())} (DE421)")
    print(chain.legs.select("leg", "name", "theta0_deg", "vinf_kms", "lat0_deg", "tof_days", "vinf_f_kms"))
    print(eph.legs.select("leg", "date", "name", "status", "method", "lat0_deg", "beta_deg", "tof_days", "d_tof_days",
                          "vinf_f_kms", "d_vinf_f_kms"))
    print(eph.flybys.select("leg", "date", "vinf_in_kms", "vinf_out_kms", "bend_deg", "alt_km", "dv_kms", "model_dv_kms",
                            "feasible", "incl_lunar_equator_deg", "incl_ecliptic_deg"))
    print(f"Flyby impulses: {eph.total_dv_kms * 1e3:.1f} m/s in DE421, {eph.model_dv_kms * 1e3:.1f} m/s in the model: "
          f"the real ephemeris costs {eph.extra_dv_kms * 1e3:.1f} m/s on top")
    return {
        "model_names": chain.names, "names": eph.legs["name"].to_list(), "status": eph.legs["status"].to_list(),
        "dates": eph.legs["date"].to_list(), "tdb_s": eph.legs["tdb_s"].to_list(), "tof_days": eph.legs["tof_days"].to_list(),
        "model_tof_days": chain.legs["tof_days"].to_list(), "r0_km": eph.legs["r0_km"].to_list(),
        "v0_kms": eph.legs["v0_kms"].to_list(), "vinf_f_kms": eph.legs["vinf_f_kms"].to_list(),
        "model_vinf_f_kms": chain.legs["vinf_f_kms"].to_list(), "flyby_dv_kms": eph.flybys["dv_kms"].to_list(),
        "model_flyby_dv_kms": eph.flybys["model_dv_kms"].to_list(), "flyby_feasible": eph.flybys["feasible"].to_list(),
        "total_dv_kms": eph.total_dv_kms, "model_dv_kms": eph.model_dv_kms, "extra_dv_kms": eph.extra_dv_kms,
    }


def with_gravity(chain: Any, eph: Any, date: str, png: str, capture_alt_km: Optional[float] = None) -> Dict[str, Any]:
    """The chain flown again with the Moon's gravity (multiple shooting between lunar
    periapses, the impulses minimised), from a release 100 km above the Moon."""
    flown = chain.to_ephemeris(date, gravity=True, start_alt_km=MIN_ALT_KM, capture_alt_km=capture_alt_km)
    g = flown.gravity
    print(f"With the Moon's gravity: {g.status} ({g.newton_steps} restoration steps, {g.scp_steps} convex programs)")
    print(g.periapses.select("kind", "date", "alt_km", "dv_kms", "vinf_in_kms", "vinf_out_kms", "incl_lunar_equator_deg",
                             "incl_ecliptic_deg"))
    if g.ok:
        print(f"Impulses with the Moon's gravity: {g.total_dv_kms * 1e3:.1f} m/s (release and flybys; patched conics: "
              f"{eph.total_dv_kms * 1e3:.1f} m/s, the model: {eph.model_dv_kms * 1e3:.1f} m/s)")
    else:
        print("No flyable chain with the Moon's gravity was found near the patched one")
    try:
        ax = flown.plot()
        ax.figure.savefig(png, dpi=110)
        print(f"wrote {png}")
    except ImportError:
        print("(no matplotlib: no plot)")
    return {"status": g.status, "total_dv_kms": g.total_dv_kms, "restored_dv_kms": g.restored_dv_kms,
            "kinds": g.periapses["kind"].to_list(), "alt_km": g.periapses["alt_km"].to_list(),
            "vinf_in_kms": g.periapses["vinf_in_kms"].to_list(), "speed_in_kms": g.periapses["speed_in_kms"].to_list(),
            "dv_kms": g.periapses["dv_kms"].to_list(), "max_pos_defect_km": g.max_pos_defect_km}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join("out", "examples"), help="output directory")
    ap.add_argument("--date", default=LAUNCH, help="release date (ISO 8601 UTC)")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    pl.Config.set_tbl_width_chars(180)
    pl.Config.set_tbl_cols(14)

    db = moonhop.Database.default()
    theta = moonhop.phase_at(args.date)
    print(f"Release {args.date}: the Moon's solar phase in DE421 is {theta:.3f} deg")
    out: Dict[str, Any] = {"date": args.date, "theta0_deg": theta}

    # The escape: the first chain that survives DE421 and then flies with the Moon's gravity
    # (of the first MAX_GRAVITY_TRIES that survive DE421).
    found = db.chains(Encounter.at_date(args.date, vinf_kms=0.6), fly=False, max_legs=3, min_legs=3, objective="max_vinf",
                      monotone=True, top=30, min_alt_km=MIN_ALT_KM, max_leg_tof_days=MAX_LEG_TOF_DAYS)
    for k, esc in enumerate(flyable(found, args.date)):
        out["escape"] = report("Escape (v-infinity raised from 0.6 km/s)", *esc)
        g = out["escape"]["gravity"] = with_gravity(*esc, args.date, os.path.join(args.out, "artemis_i_escape.png"))
        if g["status"] != "infeasible" or k + 1 == MAX_GRAVITY_TRIES:
            break
    if "escape" not in out:
        print("no escape chain re-converges in DE421 from this date")
        return 1

    # The capture: the first chain that survives DE421 and then flies with the Moon's gravity into
    # a 100 km periapsis (of the first MAX_GRAVITY_TRIES); where none does, the one-leg capture
    # from the same release is flown with gravity instead.
    found = db.chains(Encounter.at_date(args.date, vinf_kms=1.2), fly=False, max_legs=3, min_legs=2, objective="min_vinf",
                      monotone=True, top=30, min_alt_km=MIN_ALT_KM, max_leg_tof_days=MAX_LEG_TOF_DAYS)
    png = os.path.join(args.out, "artemis_i_capture.png")
    for k, cap in enumerate(flyable(found, args.date)):
        c = out["capture"] = report("Capture (v-infinity lowered from 1.2 km/s)", *cap)
        print(f"\n== Capture with the Moon's gravity into a {PERI_ALT_KM:.0f} km periapsis")
        g = c["gravity"] = with_gravity(*cap, args.date, png, capture_alt_km=PERI_ALT_KM)
        g["names"] = list(cap[0].names)
        if g["status"] != "infeasible" or k + 1 == MAX_GRAVITY_TRIES:
            break
    if "capture" not in out:
        print("no capture chain re-converges in DE421 from this date")
        return 1
    c = out["capture"]
    if c["gravity"]["status"] == "infeasible":
        one = first_flyable(db.chains(Encounter.at_date(args.date, vinf_kms=1.2), fly=False, max_legs=1, min_legs=1, objective="min_vinf",
                                      top=30, min_alt_km=MIN_ALT_KM, max_leg_tof_days=MAX_LEG_TOF_DAYS), args.date)
        if one is not None:
            print(f"\n== Capture with the Moon's gravity: the one-leg {one[0].names[0]} into a {PERI_ALT_KM:.0f} km periapsis")
            cap = one
            g = c["gravity"] = with_gravity(*one, args.date, png, capture_alt_km=PERI_ALT_KM)
            g["names"] = list(one[0].names)
    g = c["gravity"]
    if g["status"] != "infeasible":
        g["capture_dv_kms"] = capture_dv_kms(g["vinf_in_kms"][-1])
        patched = capture_dv_kms(float(cap[1].legs["vinf_f_kms"][-1]))
        # An arrival slower than the Moon's escape speed at the periapsis (osculating
        # v-infinity 0) is already bound: the burn from a parabola bounds its burn.
        bound = g["vinf_in_kms"][-1] == 0.0
        arrival = (f"arrives bound to the Moon, {g['speed_in_kms'][-1]:.3f} km/s at the periapsis: at most" if bound else
                   f"arrival v-inf {g['vinf_in_kms'][-1]:.3f} km/s:")
        print(f"Capture burn into {PERI_ALT_KM:.0f} x {APO_ALT_KM:.0f} km with the Moon's gravity ({arrival} "
              f"{g['capture_dv_kms'] * 1e3:.1f} m/s); with the impulses "
              f"{(g['capture_dv_kms'] + g['total_dv_kms']) * 1e3:.1f} m/s, against {patched * 1e3:.1f} m/s plus "
              f"{cap[1].total_dv_kms * 1e3:.1f} m/s of flyby impulses for the same chain with a massless Moon")
    burn_model, burn_real = capture_dv_kms(c["model_vinf_f_kms"][-1]), capture_dv_kms(c["vinf_f_kms"][-1])
    c["capture_dv_kms"], c["model_capture_dv_kms"] = burn_real, burn_model
    print(f"Capture burn into {PERI_ALT_KM:.0f} x {APO_ALT_KM:.0f} km: {burn_model * 1e3:.1f} m/s in the model, "
          f"{burn_real * 1e3:.1f} m/s in DE421 (arrival v-inf {c['model_vinf_f_kms'][-1]:.3f} -> {c['vinf_f_kms'][-1]:.3f} km/s); "
          f"with the flyby impulses the real ephemeris costs {(burn_real - burn_model + c['extra_dv_kms']) * 1e3:+.1f} m/s")
    with open(os.path.join(args.out, "artemis_i.json"), "w") as f:
        json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
