"""Where the data shipped with moonhop lie, in a source tree and after ``pip install``.

The default database lives in the repository as ``data/moonhop-default.parquet`` (rebuilt in
place by ``moonhop build``). The package reaches it through ``moonhop/data/moonhop-default.parquet``,
which in the source tree is a symbolic link to that file: ``maturin develop`` (an editable
install of ``python/``) follows the link, and ``maturin build`` / ``pip install .`` copy the
file it points to into the wheel, so an installed moonhop holds a real copy next to this module.
"""

from __future__ import annotations

from pathlib import Path
from typing import List

from ._moonhop import NotFoundError

__all__ = ["DEFAULT_DATABASE_NAME", "default_database_path"]

#: File name of the shipped database.
DEFAULT_DATABASE_NAME = "moonhop-default.parquet"

#: First bytes of every Parquet file.
_PARQUET_MAGIC = b"PAR1"


def _candidates() -> List[Path]:
    here = Path(__file__).resolve().parent
    return [
        # Installed wheel, or the source tree's symbolic link.
        here / "data" / DEFAULT_DATABASE_NAME,
        # Source tree where the link did not survive (e.g. a checkout without symlink support):
        # python/moonhop/_data.py -> <repo>/data/.
        here.parent.parent / "data" / DEFAULT_DATABASE_NAME,
    ]


def _is_parquet(path: Path) -> bool:
    try:
        with path.open("rb") as f:
            return f.read(4) == _PARQUET_MAGIC
    except OSError:
        return False


def default_database_path() -> Path:
    """The path of the database shipped with moonhop (``moonhop-default.parquet``).

    Returns:
        An absolute path to a Parquet file (symbolic links resolved).

    Raises:
        NotFoundError: (a ``FileNotFoundError`` and a ``MoonhopError``) the file is not where an
            installed or source-tree moonhop keeps it; the message lists the places looked at.
    """
    tried = _candidates()
    for p in tried:
        if p.is_file() and _is_parquet(p):
            return p.resolve()
    looked = ", ".join(str(p) for p in tried)
    raise NotFoundError(
        f"the default moonhop database ({DEFAULT_DATABASE_NAME}) was not found; looked at: {looked}. "
        "Reinstall moonhop (pip install .), or build it with "
        "`cargo run --release -p moonhop-cli -- build` and open it by path."
    )
