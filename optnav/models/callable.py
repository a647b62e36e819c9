"""User-supplied reception and risk functions (checked for range and monotonicity by the problem)."""

from __future__ import annotations

from collections.abc import Callable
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
    ) -> None:
        if not callable(func):
            raise InvalidParameterError(type(self).role, func, "must be callable")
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

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name})"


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
