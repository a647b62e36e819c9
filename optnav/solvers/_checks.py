"""Option checks shared by the solvers (numbers in general: :func:`optnav._validate.real`)."""

from __future__ import annotations

import math
import numbers
from typing import Any

from optnav.errors import InvalidParameterError

__all__ = ["time_limit_seconds"]


def time_limit_seconds(value: Any) -> float:
    """A solver's ``time_limit`` in seconds: ``None`` (and ``inf``) mean no limit.

    :func:`optnav._validate.real` is not used because it refuses ``inf``, which is a valid
    (unlimited) time limit here.

    Raises
    ------
    InvalidParameterError
        ``"time_limit must be a positive number of seconds"`` for anything but a real number
        ``> 0`` (``bool`` and ``nan`` included).
    """
    if value is None:
        return math.inf
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not float(value) > 0:
        raise InvalidParameterError("time_limit", value, "must be a positive number of seconds")
    return float(value)
