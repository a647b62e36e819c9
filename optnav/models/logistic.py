"""Logistic reception ``P(d) = p0 / (1 + exp((d - midpoint)/width))`` (an S-shaped curve)."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from optnav._types import FloatArray
from optnav.errors import InvalidParameterError
from optnav.models.base import ReceptionModel, _as_float_array, _check_positive, register_model

__all__ = ["LogisticReception"]

#: Zeros of ``d/dq [q (1 - q)(1 - 2q)]``: where ``P''`` is extreme as a function of ``q = P/p0``.
_Q_CRIT = np.array([(3.0 - 3.0**0.5) / 6.0, (3.0 + 3.0**0.5) / 6.0])


class LogisticReception(ReceptionModel):
    """``P(d) = p0 / (1 + exp((d - midpoint)/width))``: neither convex nor concave.

    With ``q = P/p0`` (decreasing in ``d``), ``P' = -p0 q (1 - q)/width`` and
    ``P'' = p0 q (1 - q)(1 - 2q)/width^2``, polynomials in ``q``: their exact range on an
    interval of distances follows from the range of ``q`` there and the polynomials'
    critical points, which gives the continuous certificate its second-order cell bounds.

    Parameters
    ----------
    midpoint : float, default 50.0
        Distance (metres) where ``P = p0/2``; any real number.
    width : float, default 8.0
        Metres (> 0); ``P`` falls from ``0.73 p0`` to ``0.27 p0`` over ``2 width``.
    p0 : float, default 1.0
        The limit of ``P`` at short range, in (0, 1].
    """

    kind: ClassVar[str] = "logistic"
    convex = None
    concave = None
    exact_integral = False

    def __init__(self, midpoint: float = 50.0, width: float = 8.0, p0: float = 1.0) -> None:
        try:
            self.midpoint = float(midpoint)
        except (TypeError, ValueError) as exc:
            raise InvalidParameterError("reception.midpoint", midpoint, "must be a number (metres)") from exc
        if not np.isfinite(self.midpoint):
            raise InvalidParameterError("reception.midpoint", midpoint, "must be finite (metres)")
        self.width = _check_positive("reception.width", width)
        self.p0 = _check_positive("reception.p0", p0)
        if self.p0 > 1.0:
            raise InvalidParameterError("reception.p0", p0, "must be a probability in (0, 1]")

    def _q(self, d: ArrayLike) -> FloatArray:
        z = (_as_float_array(d) - self.midpoint) / self.width
        with np.errstate(over="ignore"):
            return np.asarray(1.0 / (1.0 + np.exp(z)), dtype=np.float64)

    def __call__(self, d: ArrayLike) -> FloatArray:
        return self.p0 * self._q(d)

    def derivative(self, d: ArrayLike) -> FloatArray:
        """``dP/dd = -p0 q (1 - q)/width``, per metre."""
        q = self._q(d)
        return -self.p0 * q * (1.0 - q) / self.width

    def second_derivative(self, d: ArrayLike) -> FloatArray:
        """``P'' = p0 q (1 - q)(1 - 2q)/width^2``, per square metre."""
        q = self._q(d)
        return self.p0 * q * (1.0 - q) * (1.0 - 2.0 * q) / self.width**2

    def _q_range(self, lo: ArrayLike, hi: ArrayLike) -> tuple[FloatArray, FloatArray]:
        a, b = np.broadcast_arrays(_as_float_array(lo), _as_float_array(hi))
        # q is decreasing in d; pad by a few ulps outward (q in [0, 1])
        return (np.clip(self._q(b) - 4e-16, 0.0, 1.0), np.clip(self._q(a) + 4e-16, 0.0, 1.0))

    def derivative_bound(self, lo: ArrayLike, hi: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Exact range of ``P'`` on each ``[lo, hi]`` (metres), padded by a few ulps:
        ``-p0 q (1 - q)/width`` over the range of ``q``, extreme at its ends or ``q = 1/2``."""
        qa, qb = self._q_range(lo, hi)
        g = [q * (1.0 - q) for q in (qa, qb)]
        mid = np.where((qa <= 0.5) & (qb >= 0.5), 0.25, np.maximum(g[0], g[1]))
        scale = self.p0 / self.width
        lower = -scale * mid * (1.0 + 1e-14)
        upper = -scale * np.minimum(g[0], g[1]) * (1.0 - 1e-14)
        return lower, upper

    def second_derivative_bound(self, lo: ArrayLike,
                                hi: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Exact range of ``P''`` on each ``[lo, hi]`` (metres), padded by a few ulps: the cubic
        ``q (1 - q)(1 - 2q)`` over the range of ``q``, extreme at its ends or its two
        critical points ``(3 -+ sqrt 3)/6``."""
        qa, qb = self._q_range(lo, hi)

        def u(q: FloatArray) -> FloatArray:
            return np.asarray(q * (1.0 - q) * (1.0 - 2.0 * q), dtype=np.float64)

        vals = [u(qa), u(qb)]
        for qc in _Q_CRIT:
            vals.append(np.where((qa <= qc) & (qb >= qc), u(np.full(qa.shape, qc)), vals[0]))
        stack = np.stack(vals)
        scale = self.p0 / self.width**2
        pad = 1e-14 * 0.1  # |u| <= 0.1: a few ulps of the cubic, absolute
        return scale * (stack.min(axis=0) - pad), scale * (stack.max(axis=0) + pad)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kind": self.kind, "midpoint": self.midpoint, "width": self.width}
        if self.p0 != 1.0:
            out["p0"] = self.p0
        return out


register_model("reception", LogisticReception.kind, LogisticReception)
