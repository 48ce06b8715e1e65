"""Horyu-VI's Sun-Earth-Moon configurations (`data/reference/horyu/sun_moved.csv`, which the
Rust test `sun_moved::tests::val_jplephem_configurations` compares moonhop with): the file is
what its script writes, and its unmoved row is DE421's own geometry, computed here directly from
jplephem (the Moon's and the Sun's geocentric directions, no orbit, no Kepler solve).
"""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from pathlib import Path

import numpy as np

from ephem_reference import J2000_JD, kernel_path

ROOT = Path(__file__).resolve().parents[2]
CSV = ROOT / "data" / "reference" / "horyu" / "sun_moved.csv"
SCRIPT = ROOT / "scripts" / "reference" / "horyu_sun_moved.py"
#: Agreement of two double-precision computations of one angle, deg, and of one position, km.
ANGLE_TOL_DEG = 1e-9
POSITION_TOL_KM = 1e-6


def rows() -> list[dict[str, float]]:
    with open(CSV) as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def test_regress_the_reference_is_what_its_script_writes(tmp_path: Path) -> None:
    out = tmp_path / "sun_moved.csv"
    subprocess.run([sys.executable, str(SCRIPT), "--kernel", kernel_path(), "--out", str(out)], check=True, capture_output=True)
    assert out.read_bytes() == CSV.read_bytes()


def test_val_unmoved_row_is_de421_geometry() -> None:
    from jplephem.spk import SPK

    (row,) = [r for r in rows() if r["dnu_deg"] == 0.0]
    t0 = row["t0_tdb_s"]
    # 2017-12-15 14:56:42.2 TDB: 6558 days and 2 h 56 min 42.2 s after 2000-01-01 12:00 TDB.
    assert abs(t0 - (6558 * 86400.0 + 2 * 3600 + 56 * 60 + 42.2)) < 1e-6
    k = SPK.open(kernel_path())
    try:
        jd, frac = J2000_JD, t0 / 86400.0
        earth = k[3, 399].compute_and_differentiate(jd, frac)
        moon = k[3, 301].compute_and_differentiate(jd, frac)
        sun = k[0, 10].compute(jd, frac) - k[0, 3].compute(jd, frac) - earth[0]
    finally:
        k.close()
    rm, vm = moon[0] - earth[0], moon[1] - earth[1]
    assert row["tau_s"] == 0.0
    assert np.linalg.norm(sun - [row["sun_x_km"], row["sun_y_km"], row["sun_z_km"]]) < POSITION_TOL_KM
    cos = rm @ sun / (np.linalg.norm(rm) * np.linalg.norm(sun))
    sign = 1.0 if np.cross(rm, sun) @ np.cross(rm, vm) > 0 else -1.0
    theta = sign * math.degrees(math.acos(cos))
    assert abs(theta - row["theta_sm0_deg"]) < ANGLE_TOL_DEG, (theta, row["theta_sm0_deg"])
    # The Sun is ahead of the Moon three days before the new moon of 2017-12-18.
    assert 25.0 < theta < 35.0
