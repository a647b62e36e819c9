"""Speed-feasible planning: the distance-dependent rate bound that NL2's speed limits imply.

With both vehicles on the common heading, ``dd/dt = (v_s - v) * s / d`` where
``s = +-sqrt(d**2 - rho**2)`` is the along-track separation and ``rho`` the cross-track offset
(:mod:`optnav.navigation.control`). A USV limited to ``V_min <= v_s <= V_max`` can therefore realise
the rate ``e`` at distance ``d`` only if

    |e| <= c(side, direction) * g(d),      g(d) = sqrt(d**2 - rho**2) / d  (0 for d <= rho),

with ``c = V_max - v`` when the USV must go faster than the AUV (ahead and opening, or behind
and closing) and ``c = v - V_min`` when it must go slower (ahead and closing, behind and
opening). ``g`` is increasing in ``d``, so on a linear piece of ``D(t)`` from ``a`` to ``b``
the bound binds at ``min(a, b)``: :meth:`SpeedRateBound.admissible` is exact along the whole
piece, not only at its ends. Assumption 2 (eq. 18) of the paper is a conservative,
``d``-independent version of this bound.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from optnav._types import FloatArray
from optnav._validate import real
from optnav.errors import InvalidParameterError

__all__ = ["SpeedRateBound", "rate_bound_from_dict"]


#: Relative slack on ``|e| <= bound`` (absorbs rounding of the planners' level arithmetic).
RATE_RTOL = 1e-9


@dataclasses.dataclass(frozen=True, kw_only=True)
class SpeedRateBound:
    """The rate bound of a USV with speed range ``[V_min, V_max]`` beside an AUV at speed ``v``.

    Implements the :class:`optnav.problem.RateBound` protocol.

    Parameters
    ----------
    V_max : float
        Largest USV speed, m/s (the paper's ``V_s^max``).
    v : float
        AUV speed, m/s, ``V_min < v < V_max``.
    rho : float
        Cross-track offset, metres, ``>= 0`` (horizontal offset and depth together).
    side : {+1, -1}
        ``+1`` when the USV is ahead of the AUV (``s > 0``), ``-1`` when behind.
    V_min : float, optional
        Smallest USV speed, m/s; ``-V_max`` by default (eq. 3).
    margin : float, default 0
        Speed reserve, m/s, kept on both sides (e.g. for waves or a tracking layer):
        the bound uses ``[V_min + margin, V_max - margin]``.
    """

    V_max: float
    v: float
    rho: float
    side: int = 1
    V_min: float | None = None
    margin: float = 0.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in ("V_max", "v", "rho", "margin"):
            set_(self, name, real(name, getattr(self, name)))
        set_(self, "V_min", -self.V_max if self.V_min is None else real("V_min", self.V_min))
        if self.V_max <= 0:
            raise InvalidParameterError("V_max", self.V_max, "must be > 0")
        if self.rho < 0:
            raise InvalidParameterError("rho", self.rho, "must be >= 0")
        if self.margin < 0:
            raise InvalidParameterError("margin", self.margin, "must be >= 0")
        if self.side not in (1, -1) or isinstance(self.side, bool):
            raise InvalidParameterError("side", self.side, "must be +1 (USV ahead) or -1 (USV behind)")
        lo, hi = self.speed_range
        if not lo < self.v < hi:
            raise InvalidParameterError(
                "v",
                self.v,
                "must lie strictly inside the usable USV speed range",
                context=f"range=({lo!r}, {hi!r})",
            )

    @property
    def speed_range(self) -> tuple[float, float]:
        """Usable USV speeds ``(V_min + margin, V_max - margin)``, m/s."""
        return float(self.V_min) + self.margin, self.V_max - self.margin  # type: ignore[arg-type]

    def coefficients(self) -> tuple[float, float]:
        """``(c_open, c_close)``: the speed surplus available for opening and for closing, m/s."""
        lo, hi = self.speed_range
        faster, slower = hi - self.v, self.v - lo
        return (faster, slower) if self.side == 1 else (slower, faster)

    def shape(self, d: ArrayLike) -> FloatArray:
        """``g(d) = sqrt(d**2 - rho**2) / d`` (0 for ``d <= rho``), dimensionless, same shape as ``d``."""
        x = np.asarray(d, dtype=float)
        with np.errstate(invalid="ignore", divide="ignore"):
            g = np.sqrt(np.maximum(x * x - self.rho * self.rho, 0.0)) / x
        return np.where(x > self.rho, g, 0.0)

    def max_rate(self, d: ArrayLike, direction: ArrayLike) -> FloatArray:
        """Largest admissible ``|e|`` (m/s) at distance ``d`` (m) moving in ``direction``.

        Parameters
        ----------
        d : array_like
            Distances, metres.
        direction : array_like
            ``+1`` opening (``e > 0``), ``-1`` closing; broadcast against ``d``.

        Returns
        -------
        ndarray
            Broadcast shape, m/s.
        """
        c_open, c_close = self.coefficients()
        dirn = np.asarray(direction, dtype=float)
        c = np.where(dirn > 0, c_open, c_close)
        return c * self.shape(d)

    def admissible(self, a: ArrayLike, b: ArrayLike, e: ArrayLike) -> NDArray[np.bool_]:
        """Whether the constant rate ``e`` is realisable all along the linear piece from ``a`` to ``b``.

        Exact: ``g`` increases with ``d``, so the piece is admissible iff the bound holds at
        ``min(a, b)``. ``e = 0`` (``v_s = v``) is always admissible.

        Parameters
        ----------
        a, b : array_like
            Distance at the start and end of the piece, metres.
        e : array_like
            Rate on the piece, m/s (broadcast with ``a`` and ``b``).

        Returns
        -------
        ndarray of bool
        """
        a_, b_, e_ = np.broadcast_arrays(
            np.asarray(a, dtype=float), np.asarray(b, dtype=float), np.asarray(e, dtype=float)
        )
        low = np.minimum(a_, b_)
        bound = self.max_rate(low, np.sign(e_))
        return (e_ == 0) | (np.abs(e_) <= bound * (1 + RATE_RTOL))

    def to_dict(self) -> dict[str, Any]:
        """Plain data, readable back by :func:`rate_bound_from_dict`."""
        return {
            "kind": "speed",
            "V_max": self.V_max,
            "v": self.v,
            "rho": self.rho,
            "side": self.side,
            "V_min": self.V_min,
            "margin": self.margin,
        }


def rate_bound_from_dict(data: Mapping[str, Any]) -> SpeedRateBound:
    """Build a rate bound from plain data (a TOML ``[rate_bound]`` table).

    Parameters
    ----------
    data : mapping
        ``kind = "speed"`` (optional) and the fields of :class:`SpeedRateBound`.

    Raises
    ------
    InvalidParameterError
        For an unknown ``kind``, unknown keys or invalid values.
    """
    if not isinstance(data, Mapping):
        raise InvalidParameterError("rate_bound", data, "must be a table")
    fields = dict(data)
    kind = fields.pop("kind", "speed")
    if kind != "speed":
        raise InvalidParameterError("rate_bound.kind", kind, "must be 'speed'")
    names = {f.name for f in dataclasses.fields(SpeedRateBound)}
    unknown = sorted(set(fields) - names)
    if unknown:
        raise InvalidParameterError(
            f"rate_bound.{unknown[0]}",
            fields[unknown[0]],
            "is not a SpeedRateBound field",
            context=f"known fields: {sorted(names)}",
        )
    for req in ("V_max", "v", "rho"):
        if req not in fields:
            raise InvalidParameterError(f"rate_bound.{req}", None, "is required")
    return SpeedRateBound(**fields)
