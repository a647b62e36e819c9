"""Exponential reception ``P(d) = p0 * exp(-d / length)``."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from optnav._types import FloatArray
from optnav.errors import InvalidParameterError
from optnav.models.base import ReceptionModel, _as_float_array, _check_positive, register_model

__all__ = ["ExponentialReception"]


class ExponentialReception(ReceptionModel):
    """``P(d) = p0 * exp(-d / length)`` (convex, decreasing).

    Parameters
    ----------
    p0 : float, default 1.0
        Reception probability at zero range, in (0, 1].
    length : float, default 100.0
        Decay length, metres.
    """

    kind: ClassVar[str] = "exponential"
    convex = True
    concave = False
    exact_integral = True
    monotone_curvature = True

    def __init__(self, p0: float = 1.0, length: float = 100.0) -> None:
        self.p0 = _check_positive("reception.p0", p0)
        if self.p0 > 1:
            raise InvalidParameterError("reception.p0", p0, "must be a probability in (0, 1]")
        self.length = _check_positive("reception.length", length)

    def __call__(self, d: ArrayLike) -> FloatArray:
        return self.p0 * np.exp(-_as_float_array(d) / self.length)

    def derivative(self, d: ArrayLike) -> FloatArray:
        return -self(d) / self.length

    def second_derivative(self, d: ArrayLike) -> FloatArray:
        """Second derivative, per square metre."""
        return self(d) / self.length**2

    def integral(self, a: ArrayLike, b: ArrayLike) -> FloatArray:
        """``integral_a^b P = length * P(a) * (1 - exp(-(b - a)/length))``.

        Written with ``expm1`` of the difference, so it keeps its relative accuracy when
        ``b`` is close to ``a`` (the difference ``P(a) - P(b)`` would lose every digit).
        """
        a_ = _as_float_array(a)
        return self.length * self(a_) * -np.expm1(-(_as_float_array(b) - a_) / self.length)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "p0": self.p0, "length": self.length}


register_model("reception", ExponentialReception.kind, ExponentialReception)
