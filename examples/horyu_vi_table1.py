"""Horyu-VI's printed design flown as printed, through the Python API (moonhop.lowthrust).

The release of the Horyu-VI trajectory paper's Eq. (1) (2017-12-15 14:56:42.2 TDB, Keplerian
elements written with muE = 398,600.4418 km^3/s^2), its spacecraft (20 kg, 600 uN, Isp
1000 s, solar-electric) and its Table 1 arcs (the theta_sm0 = -5.78 deg case: the Sun moved by
-30 deg of true anomaly along its apparent orbit) flown in DE421 with the Moon's gravity, then
10 days of coast. Prints the arcs as flown, every close approach to the Moon and the
propellant beside the paper's 81.5 d, 0.43 kg, e = 0.93, h_p = 200 km, and saves three plots:
the trajectory in ICRF and in the Sun-Earth rotating frame with the thrust arcs drawn, the
thrust and solar-gradient accelerations over time (the paper's Fig. 5), the mass over time.

The arcs are a guess to re-target, not an answer: DE421 is not the paper's ephemeris and the
table is rounded, and flown as printed they do not return to the Moon.

Run from anywhere:  python examples/horyu_vi_table1.py OUT_DIR [--docs docs/horyu-vi-arcs.md]
"""

from __future__ import annotations

import argparse
import io
import os
import sys
from contextlib import redirect_stdout

import moonhop
from moonhop import lowthrust as lt

EPOCH = "2017-12-15T14:56:42.2 TDB"
#: The paper's Eq. (1): a km, e, i, RAAN, argument of perigee, true anomaly (deg), EME2000.
ELEMENTS = (206_076.92, 0.9667, 28.61, 65.96, 47.92, 148.41)
SUN_SHIFT_DEG = -30.0
COAST_AFTER_DAYS = 10.0
#: The paper's results for Table 1 (its Sec. IV, Fig. 3).
PAPER = {"tof_days": 81.5, "propellant_kg": 0.43, "ecc": 0.93, "h_p_km": 200.0, "theta_sm0_deg": -5.78}


def report() -> lt.LowThrustFlight:
    sc = lt.Spacecraft.horyu_vi()
    rel = lt.Release.from_elements(EPOCH, ELEMENTS, lt.MU_EARTH_HORYU_KM3S2)
    table = lt.ArcTable.horyu_vi(1)
    f = lt.fly(sc, rel, table, SUN_SHIFT_DEG, coast_after_days=COAST_AFTER_DAYS)
    print(f"Horyu-VI released {rel.date} ({EPOCH}), Eq. (1) elements, muE = {lt.MU_EARTH_HORYU_KM3S2}")
    print(f"Spacecraft: {sc.wet_mass_kg:g} kg, {sc.thrust_n * 1e6:g} uN, Isp {sc.isp_s:g} s, "
          f"{sc.propellant_kg:g} kg tank, engine off in shadow")
    print(f"Sun moved {SUN_SHIFT_DEG:g} deg of true anomaly: theta_sm0 {f.theta_sm0_deg:+.3f} deg in DE421 "
          f"(the paper prints {PAPER['theta_sm0_deg']:+.2f} deg)")
    print(f"Table 1 as printed: {len(table)} arcs, {table.duration_days:.3f} d, full throttle, ICRF; "
          f"then {COAST_AFTER_DAYS:g} d of coast\n")
    print(f.summary())
    arcs_end = f.arcs.filter(f.arcs["segment"] == len(table) - 1)["end_tdb_s"].max()
    end = f.trajectory.filter(f.trajectory["tdb_s"] == arcs_end).row(0, named=True)
    after = f.approaches.filter(f.approaches["since_release_days"] > 10.0)
    flyby = f.approaches.row(0, named=True)
    print("\nComparison with the paper (Table 1, theta_sm0 = -5.78 deg)")
    print(f"  {'':<34} {'paper':>10} {'DE421':>12}")
    print(f"  {'time of flight, d':<34} {PAPER['tof_days']:>10.1f} {table.duration_days:>12.3f}")
    used = lt.Spacecraft.horyu_vi().wet_mass_kg - end["mass_kg"]
    print(f"  {'propellant, kg':<34} {PAPER['propellant_kg']:>10.2f} {used:>12.4f}")
    print(f"  {'first flyby altitude, km':<34} {'':>10} {flyby['alt_km']:>12.1f}")
    if after.height:
        c = after.sort("distance_km").row(0, named=True)
        print(f"  {'closest after the flyby, km':<34} {'':>10} {c['distance_km']:>12.1f}  (day {c['since_release_days']:.1f})")
    print(f"  {'lunar orbit e at the end':<34} {PAPER['ecc']:>10.2f} {'none':>12}")
    print(f"  {'periapsis altitude h_p, km':<34} {PAPER['h_p_km']:>10.0f} {'none':>12}")
    back = after.filter(after["inside_soi"]).height
    if back == 0:
        print("\nAfter the flyby no close approach comes inside the Moon's sphere of influence: the arcs as printed do "
              "not return to the Moon in DE421. They are a guess to re-target (the paper names no ephemeris and rounds "
              "its inputs), not an answer.")
    else:
        print(f"\n{back} close approach(es) after the flyby inside the Moon's sphere of influence (see the table above).")
    return f


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", help="directory for the plots")
    p.add_argument("--docs", help="also write this Markdown page with the printed output")
    args = p.parse_args()
    os.makedirs(args.out, exist_ok=True)
    buf = io.StringIO()
    with redirect_stdout(buf):
        f = report()
    text = buf.getvalue()
    print(text, end="")
    import matplotlib

    matplotlib.use("Agg")
    from moonhop import plot

    plot.lowthrust_figures(f, args.out, "horyu_vi_table1", title="Horyu-VI Table 1 in DE421: thrust vs solar gradient (the paper's Fig. 5)")
    print(f"\nwrote {args.out}/horyu_vi_table1_trajectory.png, _accelerations.png, _mass.png")
    if args.docs:
        with open(args.docs, "w") as fh:
            fh.write(PAGE.format(version=moonhop.__version__, output=text.rstrip()))
        print(f"wrote {args.docs}")
    return 0


PAGE = """# Horyu-VI's Table 1 flown as printed

*Generated by `examples/horyu_vi_table1.py OUT_DIR --docs docs/horyu-vi-arcs.md` (moonhop {version});
do not edit by hand.*

Horyu-VI's trajectory paper prints its best design (the `theta_sm0 = -5.78 deg` case, the Sun
moved by -30 deg of true anomaly along its apparent orbit) as six inertial thrust arcs (its
Table 1). This page flies those arcs exactly as printed, from the paper's release state
(Eq. (1)), with moonhop's low-thrust flight (`moonhop.lowthrust.fly`): DE421 positions of the
Moon and the Sun, the Moon's gravity, the Sun moved as the paper moves it, Horyu-VI's engine
(600 uN, Isp 1000 s, 20 kg) off in the shadows of the Earth and the Moon.

**The printed arcs miss the Moon in DE421.** The first flyby happens, and the propellant is the
paper's (the thrust is on for the whole 81.5 d), but the spacecraft does not come back to the
Moon: no close approach after the flyby is within the Moon's sphere of influence, and there is
no lunar orbit to compare with the paper's e = 0.93 and h_p = 200 km. The paper names no
ephemeris and rounds its table to 0.001 d and 0.001 deg; over 81 days of a trajectory shaped by
the Sun's gradient either may be enough to lose the Moon (which one is not established here).
These arcs are therefore a guess for the optimiser to re-target, not an answer.

```text
{output}
```

The plots (`horyu_vi_table1_trajectory.png`, `_accelerations.png`, `_mass.png`) are written to
`OUT_DIR`: the trajectory in ICRF and in the Sun-Earth rotating frame with the thrust arcs drawn
thick, the norms of the thrust and of the solar-gradient acceleration (Eq. (9)) over time as in
the paper's Fig. 5, and the mass over time.
"""


if __name__ == "__main__":
    sys.exit(main())
