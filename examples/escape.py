"""Escape from cislunar space by raising v-infinity with lunar flybys (in the spirit of NEA Scout).

A CubeSat released at the Moon with a low v-infinity (0.6 km/s) cannot leave the Earth-Moon
system on its own. The Sun can raise its v-infinity between two lunar encounters: this example
searches the shipped database for a chain of ``ii`` legs that raises v-infinity leg by leg,
refines it to exact ballistic flybys, then picks a last flyby that sends the spacecraft beyond
3 million km from the Earth within a year. Costed: 0.1 km/s more at the last encounter, bought
either with a burn at that flyby or by optimising the sequence (powered flybys on the way, the
Sun doing the rest); both costs in m/s.

Last, it looks for the paper's own NEA Scout sequence, Bii > BDii > Dii, from every release phase
(2 deg steps) at the database's v-infinity levels up to 0.9 km/s, refined to exact ballistic
flybys, and prints the first one found or why there is none.

Run from anywhere:  python examples/escape.py [--out DIR] [--theta0-deg 0] [--database PATH]
It prints the legs and flybys, writes DIR/escape.png and DIR/escape.json. ``--database`` takes
another database file.
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import os
from typing import Any, Dict

import numpy as np
import polars as pl

import moonhop
from moonhop.chains import Encounter, escapes

ESCAPE_KM = 3.0e6
#: Extra v-infinity asked at the last encounter in the costed version, km/s.
EXTRA_VINF_KMS = 0.1
#: Highest final v-infinity of the searched chains, km/s.
TOP_FINAL_VINF_KMS = 1.9
#: Least rise of v-infinity at every leg of the chosen chain, km/s.
RISE_KMS = 0.01
#: The escape sequence of the paper's NEA Scout example.
PAPER_SEQUENCE = ["Bii", "BDii", "Dii"]
#: Largest | |v_out| - |v_in| | at a flyby when the legs are linked at the table's levels, km/s.
LINK_TOL_KMS = 0.15


def paper_sequence(db: Any, step_deg: float = 2.0, max_release_kms: float = 0.9) -> Dict[str, Any]:
    """The first Bii > BDii > Dii chain that keeps its names when refined to exact ballistic
    flybys, searched from every release phase (``step_deg`` apart) at the database's levels up
    to ``max_release_kms``; otherwise why there is none: where the three families exist and
    what the refinement turned the candidates into."""
    fam = db.families().filter(pl.col("name").is_in(PAPER_SEQUENCE))
    present = {n: sorted({float(v) for v in fam.filter(pl.col("name") == n)["vinf_kms"]}) for n in PAPER_SEQUENCE}
    missing = [n for n in PAPER_SEQUENCE if not present[n]]
    levels = [] if missing else [v for v in present["Bii"] if v <= max_release_kms + 1e-9]
    candidates, became = 0, collections.Counter()
    for v in levels:
        for th in np.arange(0.0, 360.0, step_deg):
            found = db.chains(Encounter(theta_deg=float(th), vinf_kms=v), max_legs=3, min_legs=3, objective="max_vinf",
                              top=50, families=PAPER_SEQUENCE, min_alt_km=100.0,
                              vinf_tol_kms=LINK_TOL_KMS)
            for c in found:
                if list(c.names) != PAPER_SEQUENCE:
                    continue
                candidates += 1
                r = c.refine()
                if r.ok and list(r.names) == PAPER_SEQUENCE:
                    return {"found": True, "candidates": candidates, "present": present, "chain": r,
                            "release_vinf_kms": v, "release_theta0_deg": float(th)}
                became[" > ".join(r.names) + ("" if r.ok else " (not ballistic)")] += 1
    if missing:
        why = f"no {' or '.join(missing)} leg in this database"
    elif not levels:
        why = f"no Bii leg departs at a level up to {max_release_kms} km/s"
    elif candidates == 0:
        why = f"no chain of the three families links at the levels (v-infinity within {LINK_TOL_KMS} km/s)"
    else:
        why = (f"{candidates} chains link at the levels, but refined to exact flybys each changes family: "
               + ", ".join(f"{k} ({n})" for k, n in became.most_common(4)))
    return {"found": False, "candidates": candidates, "present": present, "why": why, "became": dict(became)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join("out", "examples"), help="output directory")
    ap.add_argument("--theta0-deg", type=float, default=0.0, help="Moon's solar phase at release, deg")
    ap.add_argument("--vinf-kms", type=float, default=0.6, help="v-infinity at release, km/s")
    ap.add_argument("--database", default=None, help="database file (default: the shipped one)")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)

    db = moonhop.Database.open(args.database) if args.database else moonhop.Database.default()
    start = Encounter(theta_deg=args.theta0_deg, vinf_kms=args.vinf_kms)
    # The search's top ends below the table's highest level (2.1 km/s), leaving room for the
    # costed version's extra 0.1 km/s below.
    # The model's escapes of these families rise through far flybys: no bound on the flyby
    # altitude here (the search's default stops at 30,000 km, where a real flyby is still a
    # hyperbola; examples/artemis_i.py flies chains in DE421).
    found = db.chains(start, max_legs=3, min_legs=3, objective="max_vinf", monotone=True, top=20,
                      families=["B*ii", "C*ii", "D*ii", "*D*ii"], min_alt_km=100.0,
                      max_final_vinf_kms=TOP_FINAL_VINF_KMS, max_alt_km=math.inf)
    # Refined to exact flybys, the arrival speeds move off the levels: the first chain whose
    # v-infinity still rises by RISE_KMS at every leg, and whose optimised version (below)
    # reaches its extra v-infinity.
    c = moonhop.constants()
    mu, rp = c["mu_moon_km3_s2"], c["r_moon_km"] + 100.0
    chain = opt = None
    for cand in found.refine(only_ok=True):
        v = [cand.encounter.vinf_kms, *cand.legs["vinf_f_kms"]]
        if not all(b > a + RISE_KMS for a, b in zip(v, v[1:])):
            continue
        o = cand.optimize(objective="escape", min_final_vinf_kms=cand.final_vinf_kms + EXTRA_VINF_KMS)
        if (o.optimization or {}).get("status") == "converged":
            chain, opt = cand, o
            break
    if chain is None or opt is None:
        print("no refined chain raises v-infinity at every leg and reaches the extra v-infinity when optimised")
        return 1

    pl.Config.set_tbl_width_chars(160)
    pl.Config.set_tbl_cols(12)
    print(f"Chain from v-inf {args.vinf_kms} km/s at theta0 {args.theta0_deg} deg: {' > '.join(chain.names)}")
    print(chain.legs.select("leg", "name", "theta0_deg", "vinf_kms", "lat0_deg", "tof_days", "vinf_f_kms",
                            "epoch_days", "miss_km"))
    print(chain.flybys.select("leg", "vinf_in_kms", "vinf_out_kms", "mismatch_kms", "bend_deg", "max_bend_deg",
                              "alt_km", "feasible"))

    last = moonhop.Transfer.from_row(chain.legs.row(-1, named=True))
    enc = Encounter.after(last, epoch_days=float(chain.legs["epoch_days"][-1]))
    out = escapes(enc, min_alt_km=100.0, distance_km=ESCAPE_KM, within_days=365.0, lat_step_deg=1.0)
    if out.height == 0:
        print("no escape from the last encounter")
        return 1
    esc = out.row(0, named=True)
    print(f"Escape flyby at epoch {enc.epoch_days:.1f} d: v-inf {enc.vinf_kms:.3f} km/s, departure "
          f"{esc['departure']} lat {esc['lat_deg']:.1f} deg (bend {esc['bend_deg']:.1f} of max "
          f"{esc['max_bend_deg']:.1f} deg); beyond {ESCAPE_KM:.0e} km after {esc['days_to_distance']:.0f} d")

    # Costed: 0.1 km/s more v-infinity for the escape flyby. Either burn it at the last
    # encounter (a powered flyby, periapsis at 100 km), or let the Sun do part of the work: the
    # same sequence optimised (Chain.optimize) so that the last leg arrives 0.1 km/s faster.
    v_end, target = chain.final_vinf_kms, chain.final_vinf_kms + EXTRA_VINF_KMS
    burn_kms = math.sqrt(target**2 + 2 * mu / rp) - math.sqrt(v_end**2 + 2 * mu / rp)
    o = opt.optimization or {}
    print(f"Costed: +{EXTRA_VINF_KMS} km/s at the last encounter ({v_end:.3f} -> {target:.3f} km/s).")
    print(opt.flybys.select("leg", "vinf_in_kms", "vinf_out_kms", "bend_deg", "alt_km", "powered_dv_kms"))
    print(f"Ballistic chain + burn at the last flyby: {burn_kms * 1000:.1f} m/s; optimised sequence "
          f"({o.get('status')}, arrives at {opt.final_vinf_kms:.3f} km/s): {o.get('total_dv_kms', math.nan) * 1000:.1f} m/s; "
          f"saved {(burn_kms - o.get('total_dv_kms', math.nan)) * 1000:.1f} m/s")

    traj = moonhop.propagate(enc.vinf_kms, enc.theta_deg, esc["departure"], esc["lat_deg"], 365.0,
                             n_points=2000, frame="se-rot")
    r = np.hypot(traj["x_km"].to_numpy(), traj["y_km"].to_numpy())
    summary = {
        "names": chain.names,
        "vinf_kms": [float(chain.legs["vinf_kms"][0])] + [float(v) for v in chain.legs["vinf_f_kms"]],
        "legs": chain.legs.select("vinf_kms", "theta0_deg", "departure", "lat0_deg", "tof_days").to_dicts(),
        "flyby_feasible": [bool(x) for x in chain.flybys["feasible"]],
        "escape": {"vinf_kms": enc.vinf_kms, "theta0_deg": enc.theta_deg, "departure": esc["departure"],
                   "lat_deg": esc["lat_deg"], "days_to_distance": esc["days_to_distance"],
                   "max_r_km": float(r.max())},
        "costed": {"target_vinf_kms": target, "burn_at_last_flyby_kms": burn_kms, "status": o.get("status"),
                   "total_dv_kms": o.get("total_dv_kms"), "final_vinf_kms": opt.final_vinf_kms,
                   "flyby_dv_kms": [float(x) for x in opt.flybys["powered_dv_kms"]]},
    }
    # The paper's sequence.
    paper = paper_sequence(db)
    print("\nThe paper's NEA Scout sequence " + " > ".join(PAPER_SEQUENCE) + ": families at the levels "
          + "; ".join(f"{n} {v}" for n, v in paper["present"].items()))
    if paper["found"]:
        pc = paper["chain"]
        print(f"found from v-inf {paper['release_vinf_kms']} km/s at theta0 {paper['release_theta0_deg']} deg "
              f"(candidate {paper['candidates']}), exact ballistic flybys:")
        print(pc.legs.select("leg", "name", "theta0_deg", "vinf_kms", "lat0_deg", "tof_days", "vinf_f_kms"))
        print(pc.flybys.select("leg", "vinf_in_kms", "vinf_out_kms", "bend_deg", "max_bend_deg", "alt_km", "feasible"))
        summary["paper_sequence"] = {
            "found": True, "names": pc.names,
            "legs": pc.legs.select("vinf_kms", "theta0_deg", "departure", "lat0_deg", "tof_days").to_dicts(),
            "flyby_feasible": [bool(x) for x in pc.flybys["feasible"]]}
    else:
        print(f"not found: {paper['why']}")
        summary["paper_sequence"] = {"found": False, "why": paper["why"], "present": paper["present"],
                                     "candidates": paper["candidates"], "became": paper["became"]}
    with open(os.path.join(args.out, "escape.json"), "w") as f:
        json.dump(summary, f, indent=2)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from moonhop import plot

    fig, axes = plt.subplots(1, 2, figsize=(13, 6))
    plot.chain(chain.legs, frame="se-rot", ax=axes[0])
    axes[0].set_title("Chain in the Sun-Earth rotating frame")
    plot.chain(chain.legs, frame="se-rot", ax=axes[1], legend=False)
    shown_days = min(365.0, 1.5 * esc["days_to_distance"])
    esc_leg = {"name": "escape", "vinf_kms": enc.vinf_kms, "theta0_deg": enc.theta_deg,
               "departure": esc["departure"], "lat0_deg": esc["lat_deg"], "tof_days": shown_days}
    plot.trajectory(esc_leg, frame="se-rot", ax=axes[1], label=f"escape (first {shown_days:.0f} d)", color="k")
    axes[1].set_title(f"... and the escape: {r.max() / 1e6:.0f} million km from the Earth within a year")
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "escape.png"), dpi=110)
    print(f"wrote {os.path.join(args.out, 'escape.png')} and escape.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
