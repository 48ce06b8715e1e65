"""Checks of Python arguments shared by every module of the package: a number, a whole
number, a string, a bool, each named in its error (:class:`InvalidTypeError`). Imports no
other module of the package but the compiled one."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._moonhop import InvalidInputError

__all__ = ["InvalidTypeError", "real", "switch", "text", "whole"]


class InvalidTypeError(InvalidInputError, TypeError):
    """An argument of the wrong type: an :class:`InvalidInputError` (so a ``MoonhopError`` and a
    ``ValueError``) that is also a ``TypeError``, as Python's own wrong-type errors are."""


InvalidTypeError.__module__ = "moonhop"


def real(name: str, x: Any) -> float:
    """``x`` as a float, or :class:`InvalidTypeError` naming the argument."""
    if isinstance(x, (bool, np.bool_)) or (isinstance(x, np.ndarray) and x.ndim > 0):
        raise InvalidTypeError(f"invalid {name} = {x!r}: expected a number")
    try:
        return float(x)
    except (TypeError, ValueError, OverflowError):
        raise InvalidTypeError(f"invalid {name} = {x!r}: expected a number") from None


#: Whole-number arguments travel as 64-bit integers.
_I64 = 2**63


def whole(name: str, x: Any) -> int:
    """``x`` as an int (not a bool, not a float), or :class:`InvalidTypeError` naming the
    argument (:class:`moonhop.InvalidInputError` beyond 64 bits)."""
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, np.integer)):
        raise InvalidTypeError(f"invalid {name} = {x!r}: expected a whole number")
    if not -_I64 <= int(x) < _I64:
        raise InvalidInputError(f"invalid {name} = {x!r}: out of range")
    return int(x)


def text(name: str, x: Any) -> str:
    """``x`` if it is a string, else :class:`InvalidTypeError` naming the argument."""
    if not isinstance(x, str):
        raise InvalidTypeError(f"invalid {name} = {x!r}: expected a string")
    return x


def switch(name: str, x: Any) -> bool:
    """``x`` if it is a bool (Python or numpy), else :class:`InvalidTypeError`."""
    if not isinstance(x, (bool, np.bool_)):
        raise InvalidTypeError(f"invalid {name} = {x!r}: expected True or False")
    return bool(x)
