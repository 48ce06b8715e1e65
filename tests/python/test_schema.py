"""One schema: the column table of ``moonhop_db::schema::COLUMNS`` (``_moonhop.schema()``) is
what the shipped file holds, what SCHEMA.md lists and what ``moonhop query --json`` describes."""

from __future__ import annotations

import json
import re
from pathlib import Path

import polars as pl

import moonhop
from moonhop import _moonhop

from hostile_common import DEFAULT_DB, run

SCHEMA_MD = Path(__file__).resolve().parents[2] / "crates" / "moonhop-db" / "SCHEMA.md"
#: The unit that each name suffix promises (STYLE: units in the names).
SUFFIX_UNITS = {"_kms": "km/s", "_km": "km", "_deg": "deg", "_days": "d"}


def test_the_table_is_the_shipped_file_and_schema_md() -> None:
    cols = _moonhop.schema()
    names = [c["name"] for c in cols]
    assert names == pl.read_parquet_schema(DEFAULT_DB).names()
    assert names == moonhop.Database.default().transfers.columns
    md = re.findall(r"^\| `(\w+)` \| ([^|]+) \| ([^|]*) \|", SCHEMA_MD.read_text(encoding="utf-8"), flags=re.M)
    assert [m[0] for m in md] == names
    for c, (_, ty, unit) in zip(cols, md):
        assert ty.strip() == c["type"] + (", nullable" if c["nullable"] else "")
        assert unit.strip() == c["unit"]
    for c in cols:
        want = next((u for s, u in SUFFIX_UNITS.items() if c["name"].endswith(s)), None)
        if want is not None:
            assert c["unit"] == want, c


def test_query_json_is_an_envelope_described_by_the_table() -> None:
    r = run(["query", str(DEFAULT_DB), "--json", "--family", "Bii", "--vinf-kms", "0.9"])
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["schema_version"] == moonhop.database.SCHEMA_VERSION == _moonhop.SCHEMA_VERSION
    meta = dict(pl.read_parquet_metadata(DEFAULT_DB))
    assert out["config_hash"] == meta["config_hash"]
    assert [{k: f[k] for k in ("name", "type", "unit")} for f in out["fields"]] == [
        {k: c[k] for k in ("name", "type", "unit")} for c in _moonhop.schema()]
    db = moonhop.Database.default()
    want = db.query(name="Bii", vinf_kms=0.9)  # both at the default status, converged
    assert out["count"] == len(out["data"]) == want.height > 0
    rows = [dict(zip([f["name"] for f in out["fields"]], row)) for row in out["data"]]
    assert sorted(r["theta0_deg"] for r in rows) == sorted(want["theta0_deg"].to_list())
