"""User-supplied reception and risk functions (checked for range and monotonicity by the problem)."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from optnav._types import FloatArray
from optnav.errors import InvalidParameterError
from optnav.models.base import Model, ReceptionModel, RiskModel, _as_float_array

__all__ = ["CallableReception", "CallableRisk"]

#: ``(lo, hi) -> (lower, upper)``: bounds of a derivative on each interval (arrays, metres).
BoundFunc = Callable[[FloatArray, FloatArray], tuple[ArrayLike, ArrayLike]]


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
        derivative_bound: BoundFunc | None = None,
        second_derivative_bound: BoundFunc | None = None,
        continuous: bool = False,
        antiderivative: Callable[[FloatArray], ArrayLike] | None = None,
    ) -> None:
        if not callable(func):
            raise InvalidParameterError(type(self).role, func, "must be callable")
        self._breaks = _check_breakpoints(str(getattr(self, "role", "model")), breakpoints)
        self._func = func
        self._derivative = derivative
        self.convex = convex
        self.concave = concave
        self.name = name or getattr(func, "__name__", "callable")
        for key, fb in (("derivative_bound", derivative_bound),
                        ("second_derivative_bound", second_derivative_bound)):
            if fb is not None and not callable(fb):
                raise InvalidParameterError(f"{type(self).role}.{key}", fb, "must be callable")
        self._dbound = derivative_bound
        self._d2bound = second_derivative_bound
        if not isinstance(continuous, bool):
            raise InvalidParameterError(f"{type(self).role}.continuous", continuous, "must be True or False")
        self.continuous_at_breakpoints = continuous
        if antiderivative is not None and not callable(antiderivative):
            raise InvalidParameterError(f"{type(self).role}.antiderivative", antiderivative,
                                        "must be callable")
        self._anti = antiderivative
        self.exact_integral = antiderivative is not None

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

    def integral(self, a: ArrayLike, b: ArrayLike) -> FloatArray:
        """``antiderivative(b) - antiderivative(a)`` when one was given (exact up to a few ulps
        of the antiderivative's magnitude), else the generic quadrature."""
        if self._anti is None:
            return Model.integral(self, a, b)  # type: ignore[arg-type]
        a_, b_ = np.broadcast_arrays(_as_float_array(a), _as_float_array(b))
        G = self._anti
        return np.asarray(np.asarray(G(b_), dtype=np.float64) - np.asarray(G(a_), dtype=np.float64),
                          dtype=np.float64)

    def derivative_bound(self, lo: ArrayLike, hi: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The user's ``derivative_bound(lo, hi)``; without one, only ``f' <= 0`` is known."""
        return _user_bound(self, self._dbound, lo, hi, Model.derivative_bound)

    def second_derivative_bound(self, lo: ArrayLike,
                                hi: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The user's ``second_derivative_bound(lo, hi)``; without one, unknown (``-inf, inf``)."""
        return _user_bound(self, self._d2bound, lo, hi, Model.second_derivative_bound)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name})"


def _user_bound(model: Any, func: BoundFunc | None, lo: ArrayLike, hi: ArrayLike,
                default: Callable[..., tuple[FloatArray, FloatArray]]) -> tuple[FloatArray, FloatArray]:
    """``func(lo, hi)`` as two float arrays of the broadcast shape (``default`` without one)."""
    a, b = np.broadcast_arrays(_as_float_array(lo), _as_float_array(hi))
    if func is None:
        return default(model, a, b)
    lower, upper = func(a, b)
    return (np.broadcast_to(np.asarray(lower, dtype=np.float64), a.shape).copy(),
            np.broadcast_to(np.asarray(upper, dtype=np.float64), a.shape).copy())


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
    derivative_bound, second_derivative_bound : callable, optional
        ``(lo, hi) -> (lower, upper)``: rigorous bounds of ``f'`` (per metre) and ``f''``
        (per square metre) on each interval ``[lo, hi]`` (arrays), valid between the
        declared breakpoints (see :meth:`optnav.models.base.Model.derivative_bound`). With
        them the continuous certificate bounds the grid error to second order and can
        certify to ``1e-6``; without them it knows only ``f' <= 0`` (first order: a
        ``1e-6`` gap is then usually out of reach at long horizons). A step function has
        both ``(0, 0)``.
    continuous : bool, default False
        True when ``func`` is continuous at the declared breakpoints (kinks only).
    antiderivative : callable, optional
        An exact antiderivative ``F`` of ``func`` (vectorised, metres times the model's
        unit): integrals are then ``F(b) - F(a)`` (``exact_integral = True``) instead of
        the adaptive Gauss-Legendre quadrature, which evaluates ``func`` 40 times per
        integral (for a step risk, the cost of most of the certificate).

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
