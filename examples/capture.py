"""Low-energy return: lower the arrival v-infinity at the Moon with lunar flybys (in the spirit
of LunaH-Map and Horyu-VI).

A spacecraft that meets the Moon at 1.2 km/s needs a large burn to be captured into lunar orbit.
The Sun can lower its v-infinity between encounters: this example searches the shipped database
for a chain that lowers the arrival v-infinity leg by leg, refines it to exact ballistic flybys,
and compares the capture burn into a 100 km x 10,000 km lunar orbit at the first and the last
encounter. Then the same sequence is optimised for minimum total delta-v (powered flybys plus the
capture burn, Chain.optimize) and the saving over the ballistic chain is printed in m/s.

Run from anywhere:  python examples/capture.py [--out DIR] [--theta0-deg 0]
It prints the legs and flybys, writes DIR/capture.png and DIR/capture.json.
"""

from __future__ import annotations

import argparse
import json
import math
import os

import polars as pl

import moonhop
from moonhop.chains import Encounter

PERI_ALT_KM = 100.0
APO_ALT_KM = 10_000.0


def capture_dv_kms(vinf_kms: float) -> float:
    """Burn at a 100 km periapsis from a hyperbola of ``vinf_kms`` into the 100 x 10,000 km orbit."""
    return float(moonhop.flyby.capture_dv(vinf_kms, PERI_ALT_KM, APO_ALT_KM))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join("out", "examples"), help="output directory")
    ap.add_argument("--theta0-deg", type=float, default=0.0, help="Moon's solar phase at the first encounter, deg")
    ap.add_argument("--vinf-kms", type=float, default=1.2, help="v-infinity at the first encounter, km/s")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)

    db = moonhop.Database.default()
    start = Encounter(theta_deg=args.theta0_deg, vinf_kms=args.vinf_kms)
    found = db.chains(start, max_legs=3, objective="min_vinf", monotone=True, top=30, min_alt_km=100.0)
    refined = found.refine(only_ok=True)
    if not refined:
        print("no chain survived refinement")
        return 1
    chain = refined[0]

    pl.Config.set_tbl_width_chars(160)
    pl.Config.set_tbl_cols(12)
    print(f"Chain from v-inf {args.vinf_kms} km/s at theta0 {args.theta0_deg} deg: {' > '.join(chain.names)}")
    print(chain.legs.select("leg", "name", "theta0_deg", "vinf_kms", "lat0_deg", "tof_days", "vinf_f_kms",
                            "epoch_days", "miss_km"))
    print(chain.flybys.select("leg", "vinf_in_kms", "vinf_out_kms", "mismatch_kms", "bend_deg", "max_bend_deg",
                              "alt_km", "feasible"))
    v_end = chain.final_vinf_kms
    dv0, dv1 = capture_dv_kms(args.vinf_kms), capture_dv_kms(v_end)
    print(f"Arrival v-inf {args.vinf_kms:.3f} -> {v_end:.3f} km/s after {chain.tof_days:.0f} d; capture burn into "
          f"{PERI_ALT_KM:.0f} x {APO_ALT_KM:.0f} km: {dv0 * 1000:.0f} -> {dv1 * 1000:.0f} m/s")

    # The cheapest version of the same sequence: each leg's departure v-infinity optimised
    # (powered flybys allowed) for the flyby impulses plus the capture burn.
    opt = chain.optimize(objective="capture", capture_orbit_km=(PERI_ALT_KM, APO_ALT_KM))
    o = opt.optimization or {}
    print(f"Optimised {' > '.join(opt.names)} ({o.get('status')}, {o.get('iterations')} iterations):")
    print(opt.flybys.select("leg", "vinf_in_kms", "vinf_out_kms", "bend_deg", "alt_km", "powered_dv_kms"))
    flyby_ms = float(opt.flybys["powered_dv_kms"].sum()) * 1000 if opt.flybys.height else 0.0
    total_ms = float(o.get("total_dv_kms", math.nan)) * 1000
    print(f"Costs: ballistic chain + capture {dv1 * 1000:.1f} m/s; optimised: flybys {flyby_ms:.1f} m/s + capture "
          f"{float(o.get('capture_dv_kms', math.nan)) * 1000:.1f} m/s = {total_ms:.1f} m/s; saved "
          f"{dv1 * 1000 - total_ms:.1f} m/s")

    summary = {
        "names": chain.names,
        "vinf_kms": [float(chain.legs["vinf_kms"][0])] + [float(v) for v in chain.legs["vinf_f_kms"]],
        "legs": chain.legs.select("vinf_kms", "theta0_deg", "departure", "lat0_deg", "tof_days",
                                  "vinf_f_kms").to_dicts(),
        "flyby_feasible": [bool(x) for x in chain.flybys["feasible"]],
        "capture_dv_kms": [dv0, dv1],
        "optimized": {"status": o.get("status"), "total_dv_kms": o.get("total_dv_kms"),
                      "flyby_dv_kms": [float(x) for x in opt.flybys["powered_dv_kms"]],
                      "capture_dv_kms": o.get("capture_dv_kms"), "names": opt.names},
    }
    with open(os.path.join(args.out, "capture.json"), "w") as f:
        json.dump(summary, f, indent=2)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from moonhop import plot

    fig, axes = plt.subplots(1, 2, figsize=(13, 6))
    plot.chain(chain.legs, frame="se-rot", ax=axes[0])
    axes[0].set_title("Chain in the Sun-Earth rotating frame")
    vs = summary["vinf_kms"]
    axes[1].plot(range(len(vs)), vs, "o-")
    axes[1].set_xticks(range(len(vs)), ["start"] + [f"after {n}" for n in chain.names])
    axes[1].set_ylabel("v-infinity at the Moon (km/s)")
    axes[1].set_title(f"Capture burn {dv0 * 1000:.0f} -> {dv1 * 1000:.0f} m/s")
    axes[1].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "capture.png"), dpi=110)
    print(f"wrote {os.path.join(args.out, 'capture.png')} and capture.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
