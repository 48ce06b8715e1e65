"""Packaging: the shipped database is found through the package (moonhop._data), both in the
source tree (editable install) and in an installed wheel (scripts/test.sh checks the latter
in a throwaway venv)."""

from __future__ import annotations

from pathlib import Path

import polars as pl
import pytest

import moonhop
from moonhop import _data


def test_default_database_path_is_a_moonhop_database() -> None:
    path = _data.default_database_path()
    assert path.is_absolute() and path.is_file()
    assert path.name == _data.DEFAULT_DATABASE_NAME
    meta = dict(pl.read_parquet_metadata(path))
    assert "schema_version" in meta and meta["kind"] == "database"


def test_source_tree_link_points_at_data() -> None:
    pkg = Path(moonhop.__file__).resolve().parent
    link = pkg / "data" / _data.DEFAULT_DATABASE_NAME
    repo_data = pkg.parent.parent / "data" / _data.DEFAULT_DATABASE_NAME
    if not link.is_symlink():
        pytest.skip("installed package: the database is a copy, not the source tree's link")
    # A relative link, so that it survives a clone anywhere, to the file the build rewrites.
    assert not Path(link.readlink()).is_absolute()
    assert link.resolve() == repo_data.resolve()
    assert _data.default_database_path() == repo_data.resolve()


def test_missing_database_raises_not_found(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    junk = tmp_path / _data.DEFAULT_DATABASE_NAME
    junk.write_text("../../../data/moonhop-default.parquet")  # a link checked out as text
    monkeypatch.setattr(_data, "_candidates", lambda: [junk, tmp_path / "nowhere" / junk.name])
    with pytest.raises(FileNotFoundError, match="looked at") as info:
        _data.default_database_path()
    assert isinstance(info.value, moonhop.MoonhopError)
    assert str(junk) in str(info.value)
