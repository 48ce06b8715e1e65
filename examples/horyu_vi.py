"""Horyu-VI's transfer and capture designed by moonhop, beside the paper's (moonhop.lowthrust).

The release of the Horyu-VI trajectory paper's Eq. (1) (2017-12-15 14:56:42.2 TDB), its
spacecraft (20 kg, 600 uN, Isp 1000 s, a 3 kg tank, the engine off in shadow) and the paper's
theta_sm0 = -5.78 deg configuration (the Sun moved by -30 deg of true anomaly along its
apparent orbit; DE421 gives -5.15 deg for that move). The guess is the paper's Table 1 (six
inertial arcs, 81.539 d), which flown as printed in DE421 misses the Moon by 505,000 km
(docs/horyu-vi-arcs.md). `moonhop.lowthrust.capture` cuts it into segments of at most 2 days
and re-targets it, by sequential convex programming over multiple shooting, to a loose lunar
capture: a periapsis 200 km above the Moon with e <= 0.95 (the paper's e = 0.93), the
propellant minimised. Prints the solve, the design as an arc table, its flight (the
approaches, the propellant), the comparison with the paper's 81.5 d, 0.43 kg, e = 0.93,
h_p = 200 km, and saves the design's arc table and three plots.

Run from anywhere:  python examples/horyu_vi.py OUT_DIR [--docs docs/horyu-vi.md] [--table FILE]
"""

from __future__ import annotations

import argparse
import io
import os
import time
from contextlib import redirect_stdout

import moonhop
from moonhop import lowthrust as lt

EPOCH = "2017-12-15T14:56:42.2 TDB"
#: The paper's Eq. (1): a km, e, i, RAAN, argument of perigee, true anomaly (deg), EME2000.
ELEMENTS = (206_076.92, 0.9667, 28.61, 65.96, 47.92, 148.41)
SUN_SHIFT_DEG = -30.0
PERIAPSIS_ALT_KM = 200.0
MAX_ECCENTRICITY = 0.95
SEGMENT_DAYS = 2.0
MAX_ITERATIONS = 3000
#: The paper's results for Table 1 (its Sec. IV, Fig. 3).
PAPER = {"tof_days": 81.5, "propellant_kg": 0.43, "ecc": 0.93, "h_p_km": 200.0, "theta_sm0_deg": -5.78}


def design(table_out: str) -> lt.LowThrustDesign:
    sc = lt.Spacecraft.horyu_vi()
    rel = lt.Release.from_elements(EPOCH, ELEMENTS, lt.MU_EARTH_HORYU_KM3S2)
    guess = lt.ArcTable.horyu_vi(1)
    print(f"Horyu-VI released {rel.date} ({EPOCH}), Eq. (1) elements, muE = {lt.MU_EARTH_HORYU_KM3S2}")
    print(f"Spacecraft: {sc.wet_mass_kg:g} kg, {sc.thrust_n * 1e6:g} uN, Isp {sc.isp_s:g} s, "
          f"{sc.propellant_kg:g} kg tank, engine off in shadow")
    print(f"Guess: the paper's Table 1 ({len(guess)} arcs, {guess.duration_days:.3f} d) cut into segments of at most "
          f"{SEGMENT_DAYS:g} d; target: a periapsis {PERIAPSIS_ALT_KM:g} km up with e <= {MAX_ECCENTRICITY:g}")
    t = time.perf_counter()
    d = lt.capture(sc, rel, guess, SUN_SHIFT_DEG, periapsis_alt_km=PERIAPSIS_ALT_KM, max_eccentricity=MAX_ECCENTRICITY,
                   segment_days=SEGMENT_DAYS, max_iterations=MAX_ITERATIONS)
    wall = time.perf_counter() - t
    f = d.flight
    print(f"Sun moved {SUN_SHIFT_DEG:g} deg of true anomaly: theta_sm0 {f.theta_sm0_deg:+.3f} deg in DE421 "
          f"(the paper prints {PAPER['theta_sm0_deg']:+.2f} deg)")
    print(f"solve: {wall:.0f} s wall on this machine, {d.history['accepted'].sum()} of {d.iterations} steps accepted\n")
    print(d.summary())
    with open(table_out, "w") as fh:
        fh.write(f"# Horyu-VI capture designed by examples/horyu_vi.py (moonhop {moonhop.__version__}): status {d.status}\n")
        fh.write("# duration_days alpha_deg beta_deg throttle (ICRF; the Sun moved -30 deg)\n")
        for r in d.table.rows():
            fh.write(" ".join(f"{x:.12f}" for x in r) + "\n")
    flyby = f.approaches.row(0, named=True)
    print("\nComparison with the paper (Table 1, theta_sm0 = -5.78 deg)")
    print(f"  {'':<40} {'paper':>10} {'moonhop':>12}")
    print(f"  {'time of flight, d':<40} {PAPER['tof_days']:>10.1f} {d.tof_days:>12.3f}")
    print(f"  {'propellant, kg':<40} {PAPER['propellant_kg']:>10.2f} {d.propellant_kg:>12.4f}")
    print(f"  {'first flyby altitude, km':<40} {'':>10} {flyby['alt_km']:>12.1f}")
    print(f"  {'lunar orbit e at the end':<40} {PAPER['ecc']:>10.2f} {d.end['eccentricity']:>12.4f}")
    print(f"  {'periapsis altitude h_p, km':<40} {PAPER['h_p_km']:>10.0f} {d.end['alt_km']:>12.3f}")
    print(f"  {'inclination to the lunar equator, deg':<40} {'':>10} {d.end['incl_lunar_equator_deg']:>12.2f}")
    print(f"  {'largest row of the transcription, km':<40} {'':>10} {d.max_defect_km:>12.3g}")
    if d.status != "converged":
        print(f"\nNot converged ({d.status}): the end's elements are the last node's, and the segments still miss "
              f"each other by up to {d.max_defect_km:.3g} km (velocity rows: km/s times 1e5 s).")
    return d


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", help="directory for the plots and the design's arc table")
    p.add_argument("--docs", help="also write this Markdown page with the printed output")
    args = p.parse_args()
    os.makedirs(args.out, exist_ok=True)
    table_out = os.path.join(args.out, "horyu_vi_capture_arcs.txt")
    buf = io.StringIO()
    with redirect_stdout(buf):
        d = design(table_out)
    text = buf.getvalue()
    print(text, end="")
    import matplotlib

    matplotlib.use("Agg")
    from moonhop import plot

    f = d.flight
    plot.lowthrust_figures(f, args.out, "horyu_vi_capture", title="Horyu-VI capture in DE421: thrust vs solar gradient (the paper's Fig. 5)")
    print(f"\nwrote {table_out} and {args.out}/horyu_vi_capture_trajectory.png, _accelerations.png, _mass.png")
    if args.docs:
        with open(args.docs, "w") as fh:
            verdict = "converged" if d.status == "converged" else f"not converged: {d.status}, see below"
            fh.write(PAGE.format(version=moonhop.__version__, output=text.rstrip(), verdict=verdict))
        print(f"wrote {args.docs}")
    return 0


PAGE = """# Horyu-VI's capture re-targeted in DE421 from the paper's Table 1

*Generated by `examples/horyu_vi.py OUT_DIR --docs docs/horyu-vi.md` (moonhop {version}); do not
edit by hand.*

Horyu-VI's trajectory paper designs a low-thrust transfer from the Artemis upper stage's
release to a loose lunar capture, and prints its best case (`theta_sm0 = -5.78 deg`, the Sun
moved by -30 deg of true anomaly) as six inertial arcs (its Table 1). Flown as printed in
DE421 those arcs miss the Moon by about 505,000 km ([horyu-vi-arcs.md](horyu-vi-arcs.md)).
Here moonhop re-targets the capture from that table as a guess ({verdict}):
`moonhop.lowthrust.capture` cuts the arcs into segments of at most 2 days (one thrust
direction and throttle per segment, constant in ICRF), and solves for the segments, their
durations and the multiple-shooting nodes by sequential convex programming with Clarabel
(`moonhop_ephem::shoot::lowthrust`) in DE421 with the Moon's gravity, the Sun moved as the
paper moves it, the engine off in the shadows of the Earth and the Moon, to a periapsis
200 km above the Moon with an osculating eccentricity of at most 0.95, the propellant
minimised. The design is then flown from the release by `moonhop.lowthrust.fly` (the
approaches and the propellant below are that flight's).

```text
{output}
```

The status line says whether the solve converged: only a `converged` design meets every row
of the transcription (the segments' defects within 1e-3 km, the capture's rows); the
comparison with the paper is that of the design as it stands. The design's arc table
(`horyu_vi_capture_arcs.txt`) can be flown again with `moonhop lowthrust fly --arcs FILE
--sun-shift-deg -30 ...` or `moonhop.lowthrust.fly`. The plots
(`horyu_vi_capture_trajectory.png`, `_accelerations.png`, `_mass.png`) are written to
`OUT_DIR`.
"""


if __name__ == "__main__":
    raise SystemExit(main())
