"""The runnable examples (examples/escape.py, examples/capture.py): they run, print their
tables, save their plots, and what they claim holds in the independent scipy model."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import polars as pl
import pytest

_HERE = os.path.dirname(os.path.abspath(__file__))
_REPO = os.path.dirname(os.path.dirname(_HERE))
sys.path.insert(0, os.path.join(_REPO, "scripts", "reference"))
import model as ref  # noqa: E402

pytest.importorskip("matplotlib")


def run(name: str, out: str) -> str:
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.run([sys.executable, os.path.join(_REPO, "examples", name), "--out", out],
                       capture_output=True, text=True, env=env, cwd=out, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    return p.stdout


def legs_land_on_the_moon(legs: list) -> None:
    for leg in legs:
        _, miss, _, _ = ref.propagate_final(leg["vinf_kms"], leg["theta0_deg"], leg["departure"], leg["lat0_deg"],
                                            leg["tof_days"])
        assert miss < 1e-2, f"scipy misses the Moon by {miss:.2e} km"


def test_escape_example(tmp_path) -> None:  # type: ignore[no-untyped-def]
    out = run("escape.py", str(tmp_path))
    assert "Chain from" in out and "feasible" in out and "Escape flyby" in out
    assert (tmp_path / "escape.png").stat().st_size > 20_000
    s = json.loads((tmp_path / "escape.json").read_text())
    v = s["vinf_kms"]
    assert len(s["names"]) >= 2 and all(b > a for a, b in zip(v, v[1:])), v
    assert all(s["flyby_feasible"])
    legs_land_on_the_moon(s["legs"])
    e = s["escape"]
    sol = ref.propagate_dense(e["vinf_kms"], e["theta0_deg"], e["departure"], e["lat_deg"], 365.0)
    r = np.hypot(*sol.sol(np.linspace(0.0, 365 * 86400.0, 3651))[:2])
    assert r.max() > 3e6, f"scipy: farthest {r.max():.3e} km"
    # The costed version meets its floor and its total is its flyby impulses.
    k = s["costed"]
    assert k["status"] == "converged", k
    assert k["final_vinf_kms"] >= k["target_vinf_kms"] - 1e-6
    assert k["total_dv_kms"] == pytest.approx(sum(k["flyby_dv_kms"]), abs=1e-12)
    # The paper's sequence: a found chain keeps its three names, flies ballistically and lands
    # on the Moon in scipy; otherwise the levels it reports for each family are the database's
    # (read here with polars) and a family it misses has no converged row.
    p = s["paper_sequence"]
    seq = ["Bii", "BDii", "Dii"]
    if p["found"]:
        assert p["names"] == seq and all(p["flyby_feasible"])
        legs_land_on_the_moon(p["legs"])
    else:
        from moonhop import _data

        df = pl.read_parquet(_data.default_database_path()).filter(pl.col("status") == "converged")
        for name in seq:
            levels = sorted({float(v) for v in df.filter(pl.col("name") == name)["vinf_kms"]})
            assert p["present"][name] == levels, name
            if not levels:
                assert name in p["why"], p["why"]


def test_capture_example(tmp_path) -> None:  # type: ignore[no-untyped-def]
    out = run("capture.py", str(tmp_path))
    assert "Chain from" in out and "capture burn" in out
    assert (tmp_path / "capture.png").stat().st_size > 20_000
    s = json.loads((tmp_path / "capture.json").read_text())
    v = s["vinf_kms"]
    assert all(b < a for a, b in zip(v, v[1:])), v
    assert v[-1] < 0.5 * v[0]
    assert all(s["flyby_feasible"])
    legs_land_on_the_moon(s["legs"])
    # The capture burn (hand formula) falls with the arrival v-infinity.
    mu, rp, ra = 4902.800066, 1737.4 + 100.0, 1737.4 + 10_000.0
    dv = [math.sqrt(x * x + 2 * mu / rp) - math.sqrt(mu * (2 / rp - 2 / (rp + ra))) for x in (v[0], v[-1])]
    assert s["capture_dv_kms"] == pytest.approx(dv, rel=1e-9)
    # The optimised sequence: converged, no dearer than the ballistic chain plus its capture
    # burn, and its total is its flyby impulses plus the capture burn (hand formula).
    o = s["optimized"]
    assert o["status"] == "converged", o
    assert o["total_dv_kms"] <= dv[1] + 1e-6
    assert o["total_dv_kms"] == pytest.approx(sum(o["flyby_dv_kms"]) + o["capture_dv_kms"], abs=1e-12)


def test_artemis_i_example(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Both chains from the Artemis I launch day, flown in DE421: every leg re-converged in its
    own family, departing at the real Moon (jplephem) when the previous leg arrives; the printed
    costs add up, and the capture burn is the hand formula at the real arrival v-infinity."""
    pytest.importorskip("jplephem")
    from test_ephem_legs import _close_kernel, bodies  # noqa: F401

    out = run("artemis_i.py", str(tmp_path))
    assert "Escape" in out and "Capture burn" in out
    s = json.loads((tmp_path / "artemis_i.json").read_text())
    assert s["date"] == "2022-11-16T06:47:44Z"
    for png in ("artemis_i_escape.png", "artemis_i_capture.png"):
        assert (tmp_path / png).stat().st_size > 20_000
    for key in ("escape", "capture"):
        c = s[key]
        assert c["dates"][0].startswith("2022-11-16T06:47:44")
        assert all(st == "converged" for st in c["status"]) and all(c["flyby_feasible"])
        rm, _, _ = bodies(c["dates"][0])(0.0)
        assert np.linalg.norm(np.array(c["r0_km"][0]) - rm) < 1e-6
        for k in range(1, len(c["tdb_s"])):
            assert c["tdb_s"][k] - c["tdb_s"][k - 1] == pytest.approx(c["tof_days"][k - 1] * 86_400.0, abs=1e-6)
        assert c["total_dv_kms"] == pytest.approx(sum(c["flyby_dv_kms"]), abs=1e-12)
        assert c["extra_dv_kms"] == pytest.approx(c["total_dv_kms"] - c["model_dv_kms"], abs=1e-12)
    v = s["escape"]["vinf_f_kms"]
    assert max(v) > 0.9, v
    # Flown again with the Moon's gravity from a 100 km release (test_ephem_gravity.py checks
    # such chains against scipy): the escape flies, its impulses add up, every periapsis is
    # at or above 100 km; so does the capture, its last periapsis at 100 km.
    g = s["escape"]["gravity"]
    assert g["status"] in ("converged", "max_iterations"), g
    assert g["kinds"][0] == "release" and g["alt_km"][0] == pytest.approx(100.0, abs=1e-6)
    assert min(g["alt_km"]) >= 100.0 - 1e-6
    assert g["total_dv_kms"] == pytest.approx(sum(g["dv_kms"]), abs=1e-12)
    assert g["total_dv_kms"] <= g["restored_dv_kms"] + 1e-12
    mu, rp, ra = 4902.800066, 1737.4 + 100.0, 1737.4 + 10_000.0
    c = s["capture"]
    burn = lambda x: math.sqrt(x * x + 2 * mu / rp) - math.sqrt(mu * (2 / rp - 2 / (rp + ra)))  # noqa: E731
    assert c["capture_dv_kms"] == pytest.approx(burn(c["vinf_f_kms"][-1]), rel=1e-12)
    assert c["model_capture_dv_kms"] == pytest.approx(burn(c["model_vinf_f_kms"][-1]), rel=1e-12)
    g = c["gravity"]
    assert g["status"] in ("converged", "max_iterations"), g
    assert len(g["kinds"]) == len(g["names"]) + 1 and g["kinds"][0] == "release" and g["kinds"][-1] == "end"
    assert g["alt_km"][0] == pytest.approx(100.0, abs=1e-6) and g["alt_km"][-1] == pytest.approx(100.0, abs=1e-6)
    assert min(g["alt_km"]) >= 100.0 - 1e-6
    assert g["capture_dv_kms"] == pytest.approx(burn(g["vinf_in_kms"][-1]), rel=1e-12)


def test_horyu_vi_table1_example(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """examples/horyu_vi_table1.py flies Table 1 as printed: its propellant is the mass flow
    F / (Isp g0) of Horyu-VI's engine (600 uN, 1000 s) times the table's 81.539 d (all in
    sunlight at full throttle), it says the arcs do not return to the Moon, and it saves its
    three plots and the docs page."""
    env = dict(os.environ, MPLBACKEND="Agg")
    page = tmp_path / "page.md"
    p = subprocess.run([sys.executable, os.path.join(_REPO, "examples", "horyu_vi_table1.py"), str(tmp_path), "--docs", str(page)],
                       capture_output=True, text=True, env=env, cwd=str(tmp_path), timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    used = 600e-6 / (1000.0 * 9.80665) * 81.539 * 86_400.0
    line = [ln for ln in p.stdout.splitlines() if ln.strip().startswith("propellant, kg")][0]
    assert float(line.split()[-1]) == pytest.approx(used, abs=1e-4)
    assert "do not return to the Moon in DE421" in p.stdout
    for name in ("trajectory", "accelerations", "mass"):
        assert (tmp_path / f"horyu_vi_table1_{name}.png").stat().st_size > 10_000
    words = " ".join(page.read_text().split())
    assert "The printed arcs miss the Moon in DE421." in words and "a guess for the optimiser to re-target, not an answer" in words
