"""Inverse-power risk ``C(d) = scale / d**power`` (``power = 2``: the 1/d^2 risk)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from optnav._types import FloatArray
from optnav.errors import InvalidParameterError
from optnav.models.base import RiskModel, _as_float_array, _check_positive, register_model

__all__ = ["PowerRisk"]


class PowerRisk(RiskModel):
    """``C(d) = scale / d**power`` on ``d > 0`` (convex, decreasing; the problem cuts it at ``D2``).

    ``C'`` is negative and increasing and ``C''`` positive and decreasing
    (``monotone_curvature``), so the derivative bounds on an interval are the values at its
    ends. The integral is a closed form, written with ``log1p``/``expm1`` of the relative
    width so it keeps its relative accuracy for close limits.

    Parameters
    ----------
    scale : float, default 1.0
        Risk rate at 1 m, per second times metres**power.
    power : float, default 2.0
        The exponent (> 0); ``power = 1`` is the paper's risk (and then declares
        ``reciprocal_scale``).
    """

    kind: ClassVar[str] = "power"
    convex = True
    concave = False
    exact_integral = True
    monotone_curvature = True

    def __init__(self, scale: float = 1.0, power: float = 2.0) -> None:
        self.scale = _check_positive("risk.scale", scale)
        self.power = _check_positive("risk.power", power)
        if not np.isfinite(self.power) or self.power > 50.0:
            raise InvalidParameterError("risk.power", power, "must be finite and at most 50")

    @property
    def reciprocal_scale(self) -> float | None:  # type: ignore[override]
        """``scale`` when ``power == 1`` (exactly the paper's ``scale/d``), else ``None``."""
        return self.scale if self.power == 1.0 else None

    def __call__(self, d: ArrayLike) -> FloatArray:
        return self.scale / _as_float_array(d) ** self.power

    def derivative(self, d: ArrayLike) -> FloatArray:
        """``C' = -power * scale / d**(power + 1)``, per metre."""
        x = _as_float_array(d)
        return -self.power * self.scale / x ** (self.power + 1.0)

    def second_derivative(self, d: ArrayLike) -> FloatArray:
        """``C'' = power (power + 1) scale / d**(power + 2)``, per square metre."""
        x = _as_float_array(d)
        return self.power * (self.power + 1.0) * self.scale / x ** (self.power + 2.0)

    def integral(self, a: ArrayLike, b: ArrayLike) -> FloatArray:
        """``scale a^(1-k) expm1((1-k) log1p((b-a)/a)) / (1-k)`` (``k = power``; ``log1p``
        at ``k = 1``), metres times the risk rate."""
        lo = _as_float_array(a)
        rel = np.log1p((_as_float_array(b) - lo) / lo)
        k = self.power
        if k == 1.0:
            return np.asarray(self.scale * rel, dtype=np.float64)
        return np.asarray(self.scale * lo ** (1.0 - k) * np.expm1((1.0 - k) * rel) / (1.0 - k),
                          dtype=np.float64)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "scale": self.scale, "power": self.power}


register_model("risk", PowerRisk.kind, PowerRisk)
