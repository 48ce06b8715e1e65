"""What the searches read of a transfer table (:class:`Table`), so that :mod:`moonhop.chains`
and :mod:`moonhop.dates` take a :class:`moonhop.Database` without importing
:mod:`moonhop.database`, which sits above them and hands its methods on to them
(:meth:`~moonhop.Database.chains`, :meth:`~moonhop.Database.launch_window`,
:meth:`~moonhop.Database.windows`).
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Protocol, Sequence, Union

from . import _moonhop

__all__ = ["Table"]


class Table(Protocol):
    """A transfer table as the chain and window searches use it; :class:`moonhop.Database` is
    the one implementation."""

    #: The file it was read from (None: built in memory).
    path: Optional[str]

    @property
    def chain_index(self) -> "_moonhop.ChainIndex":
        """The branch segments of every level and departure, in Rust."""
        ...

    def family_names(self, pattern: Union[str, Sequence[str]]) -> List[str]:
        """The family names of the table that match ``pattern``, sorted."""
        ...

    def _table_tolerances(self) -> Dict[str, Any]:
        """The table's ``rtol`` and ``miss_tol_km``."""
        ...

    def _corrector_args(self) -> Dict[str, Any]:
        """The corrector's ``rtol`` and ``miss_tol_km`` for re-corrections of the table's
        transfers."""
        ...

    @staticmethod
    def _sweep_chunk(db_path: str, ephemeris: Optional[str], dates: List[float], kw: Dict[str, Any]) -> Dict[str, Any]:
        """One chunk of a distributed launch window, on a Dask worker."""
        ...
