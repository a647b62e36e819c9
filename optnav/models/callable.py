"""User-supplied reception and risk functions (checked for range and monotonicity by the problem)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from optnav._types import FloatArray
from optnav.errors import InvalidParameterError
from optnav.models.base import Model, ReceptionModel, RiskModel, _as_float_array

__all__ = ["CallableReception", "CallableRisk"]


class _CallableMixin:
    def __init__(
        self,
        func: Callable[[FloatArray], ArrayLike],
        *,
        derivative: Callable[[FloatArray], ArrayLike] | None = None,
        convex: bool | None = None,
        concave: bool | None = None,
        name: str | None = None,
        breakpoints: Iterable[float] | None = None,
    ) -> None:
        if not callable(func):
            raise InvalidParameterError(type(self).role, func, "must be callable")
        self._breaks = _check_breakpoints(str(getattr(self, "role", "model")), breakpoints)
        self._func = func
        self._derivative = derivative
        self.convex = convex
        self.concave = concave
        self.name = name or getattr(func, "__name__", "callable")

    def __call__(self, d: ArrayLike) -> FloatArray:
        x = _as_float_array(d)
        out = np.asarray(self._func(x), dtype=np.float64)
        if out.shape != x.shape:
            out = np.broadcast_to(out, x.shape).astype(np.float64)
        return out

    def derivative(self, d: ArrayLike) -> FloatArray:
        if self._derivative is None:
            return Model.derivative(self, d)  # type: ignore[arg-type]
        return np.asarray(self._derivative(_as_float_array(d)), dtype=np.float64)

    def breakpoints(self) -> tuple[float, ...]:
        """The declared distances (metres, increasing) of kinks and jumps of ``func``."""
        return self._breaks

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name})"


def _check_breakpoints(role: str, breakpoints: Iterable[float] | None) -> tuple[float, ...]:
    """Declared breakpoints as an increasing tuple of distinct finite positive floats."""
    if breakpoints is None:
        return ()
    try:
        values = [float(b) for b in breakpoints]
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError(role, breakpoints, "breakpoints must be numbers (metres)") from exc
    if not all(math.isfinite(b) and b > 0 for b in values):
        raise InvalidParameterError(role, breakpoints, "breakpoints must be finite and positive (metres)")
    return tuple(sorted(set(values)))


class CallableReception(_CallableMixin, ReceptionModel):
    """A user-supplied reception probability ``P(d)``.

    Parameters
    ----------
    func : callable
        Vectorised: maps an ndarray of distances (metres) to probabilities of the same shape.
    derivative : callable, optional
        ``dP/dd``; central differences when omitted.
    convex, concave : bool, optional
        What is known of the shape; ``None`` (unknown) makes solvers use shape-free methods.
    name : str, optional
        A label for messages.
    breakpoints : iterable of float, optional
        Distances (metres) where ``func`` has a kink or a jump. Quadrature splits there, so
        integrals of a piecewise-smooth ``func`` are exact to the quadrature's accuracy
        (1e-12 relative) across the declared points; an undeclared jump is integrated only
        as accurately as adaptive refinement around it allows.

    Notes
    -----
    The problem checks numerically that ``func`` is finite, in [0, 1] and non-increasing on
    the reachable distance range, and raises :class:`~optnav.errors.InvalidParameterError`
    otherwise.
    """

    kind: ClassVar[str] = "callable"


class CallableRisk(_CallableMixin, RiskModel):
    """A user-supplied risk rate ``C(d) >= 0``, non-increasing (see :class:`CallableReception`)."""

    kind: ClassVar[str] = "callable"
