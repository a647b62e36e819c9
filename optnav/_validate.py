"""The one number validator: every public parameter is checked here before any work starts."""

from __future__ import annotations

import math
import numbers
from typing import Any

from optnav.errors import InvalidParameterError

__all__ = ["integer", "real", "real_vector", "time_limit_seconds"]


def real(
    name: str,
    value: Any,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    """``value`` as a finite float within the stated bounds, or a typed error naming ``name``.

    Parameters
    ----------
    name : str
        The parameter's name as the user wrote it (``"reception.offset"``, ``"W[2]"``).
    value : object
        Any real number (``bool`` is refused: ``True`` is not a distance).
    lo, hi : float, optional
        Bounds; closed unless ``lo_open`` / ``hi_open``.

    Returns
    -------
    float

    Raises
    ------
    InvalidParameterError
        ``"<name> must be a real number"``, ``"... must be finite"`` or ``"... must be > lo"``,
        with the value given.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InvalidParameterError(name, value, "must be a real number")
    v = float(value)
    if not math.isfinite(v):
        raise InvalidParameterError(name, value, "must be finite")
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise InvalidParameterError(name, value, f"must be {'>' if lo_open else '>='} {lo:g}")
    if hi is not None and (v >= hi if hi_open else v > hi):
        raise InvalidParameterError(name, value, f"must be {'<' if hi_open else '<='} {hi:g}")
    return v


def real_vector(name: str, value: Any, n: int, *, lo: float | None = None) -> tuple[float, ...]:
    """``value`` as ``n`` finite floats (each checked by :func:`real` as ``name[i]``)."""
    if isinstance(value, (str, bytes)):
        raise InvalidParameterError(name, value, f"must be a sequence of {n} numbers")
    try:
        items = tuple(value)
    except TypeError as exc:
        raise InvalidParameterError(name, value, f"must be a sequence of {n} numbers") from exc
    if len(items) != n:
        raise InvalidParameterError(name, value, f"must have {n} components")
    return tuple(real(f"{name}[{i}]", x, lo=lo) for i, x in enumerate(items))


def integer(name: str, value: Any, *, lo: int | None = None, reason: str | None = None) -> int:
    """``value`` as an ``int`` of at least ``lo``, or a typed error naming ``name``.

    ``reason``, when given, is the message of every refusal (``"must be an integer >= 2"``).

    Raises
    ------
    InvalidParameterError
        ``"<name> must be a positive integer"`` (``lo = 1``) or ``"... must be an integer"``
        when ``value`` is no integer (``bool`` and ``1.5`` are refused), ``"... must be >= lo"``
        when it is too small, with the value given.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        kind = "a positive integer" if lo == 1 else "an integer"
        raise InvalidParameterError(name, value, reason or f"must be {kind}")
    v = int(value)
    if lo is not None and v < lo:
        raise InvalidParameterError(name, value, reason or f"must be >= {lo}")
    return v


def time_limit_seconds(value: Any, name: str = "time_limit") -> float:
    """A solver's ``time_limit`` in seconds: ``None`` (and ``inf``) mean no limit.

    :func:`real` is not used because it refuses ``inf``, which is a valid (unlimited) limit.

    Raises
    ------
    InvalidParameterError
        ``"time_limit must be a positive number of seconds"`` for anything but a real number
        ``> 0`` (``bool`` and ``nan`` included).
    """
    if value is None:
        return math.inf
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not float(value) > 0:
        raise InvalidParameterError(name, value, "must be a positive number of seconds")
    return float(value)
