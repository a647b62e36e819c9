"""The paper's models: reception ``P(d) = 1/(offset + d)`` and risk ``C(d) = scale/d`` (section 5)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from optnav._types import FloatArray
from optnav.models.base import ReceptionModel, RiskModel, _as_float_array, _check_positive, register_model

__all__ = ["ReciprocalReception", "ReciprocalRisk"]


class ReciprocalReception(ReceptionModel):
    """The paper's reception model ``P(d) = scale / (offset + d)`` (convex, decreasing).

    Parameters
    ----------
    offset : float, default 1.2
        Metres; the paper uses 1.2. ``P`` is a probability for ``d >= scale - offset``.
    scale : float, default 1.0
        Metres; the paper's model has 1. Changing the unit of length multiplies both
        ``offset`` and ``scale`` by the same factor and leaves ``P`` the same function of the
        physical distance (in kilometres the paper's model is ``0.001 / (0.0012 + d)``).
    """

    kind: ClassVar[str] = "reciprocal"
    convex = True
    concave = False
    exact_integral = True
    monotone_curvature = True

    def __init__(self, offset: float = 1.2, scale: float = 1.0) -> None:
        self.offset = _check_positive("reception.offset", offset)
        self.scale = _check_positive("reception.scale", scale)

    def __call__(self, d: ArrayLike) -> FloatArray:
        return self.scale / (self.offset + _as_float_array(d))

    def derivative(self, d: ArrayLike) -> FloatArray:
        return -self.scale / (self.offset + _as_float_array(d)) ** 2

    def second_derivative(self, d: ArrayLike) -> FloatArray:
        """Second derivative, per square metre."""
        return 2.0 * self.scale / (self.offset + _as_float_array(d)) ** 3

    def integral(self, a: ArrayLike, b: ArrayLike) -> FloatArray:
        lo = self.offset + _as_float_array(a)
        return self.scale * np.log1p((self.offset + _as_float_array(b) - lo) / lo)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kind": self.kind, "offset": self.offset}
        if self.scale != 1.0:  # the paper's model stays {kind, offset}
            out["scale"] = self.scale
        return out


class ReciprocalRisk(RiskModel):
    """The paper's risk model ``C(d) = scale / d`` (convex, decreasing on ``d > 0``).

    The cut-off ``C(d) = 0`` for ``d >= D2`` is applied by the problem.

    Parameters
    ----------
    scale : float, default 1.0
        Risk rate at 1 m, per second times metres.
    """

    kind: ClassVar[str] = "reciprocal"
    convex = True
    concave = False
    exact_integral = True

    monotone_curvature = True

    def __init__(self, scale: float = 1.0) -> None:
        self.scale = _check_positive("risk.scale", scale)

    @property
    def reciprocal_scale(self) -> float:  # type: ignore[override]
        """The model is exactly ``scale / d``."""
        return self.scale

    def __call__(self, d: ArrayLike) -> FloatArray:
        return self.scale / _as_float_array(d)

    def derivative(self, d: ArrayLike) -> FloatArray:
        return -self.scale / _as_float_array(d) ** 2

    def second_derivative(self, d: ArrayLike) -> FloatArray:
        """Second derivative, per square metre."""
        return 2.0 * self.scale / _as_float_array(d) ** 3

    def integral(self, a: ArrayLike, b: ArrayLike) -> FloatArray:
        lo = _as_float_array(a)
        return self.scale * np.log1p((_as_float_array(b) - lo) / lo)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "scale": self.scale}


register_model("reception", ReciprocalReception.kind, ReciprocalReception)
register_model("risk", ReciprocalRisk.kind, ReciprocalRisk)
