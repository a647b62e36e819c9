"""Vehicle kinematics of the paper: the AUV (eq. 1) with its depth limits (eq. 2) and the USV (eq. 3).

Conventions used throughout optnav's simulation:

* positions are metres in a right-handed frame with ``z`` *up*: the sea surface is ``z = 0``
  and the AUV's paper position ``[0, 0, -5]`` is 5 m deep. The paper's depth (eq. 2) is
  ``depth = -z`` and must stay in ``[Z_min, Z_max]``;
* headings are radians, measured from the ``x`` axis towards ``y``;
* every control input is saturated at the limits of eqs. (1) and (3) before it is applied.

The kinematics are integrated with a fixed-step explicit Euler scheme (exact for the
straight-line motion that NL1/NL2 produce once the headings have converged, and the scheme
under which the sliding-mode controller chatters as the paper's Figures 1-2 show).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from optnav._types import FloatArray
from optnav._validate import real
from optnav.errors import InvalidParameterError

__all__ = ["AUV", "USV", "saturate"]


def saturate(value: ArrayLike, limit: float, lower: float | None = None) -> FloatArray:
    """Clip ``value`` to ``[lower, limit]`` (``lower = -limit`` by default).

    Parameters
    ----------
    value : array_like
        Control input(s), any shape.
    limit : float
        Upper limit (and, negated, the default lower limit).
    lower : float, optional
        Lower limit when it is not ``-limit``.

    Returns
    -------
    ndarray
        Same shape as ``value``.
    """
    lo = -limit if lower is None else lower
    return np.clip(np.asarray(value, dtype=float), lo, limit)


def _positive(name: str, value: Any) -> float:
    return real(name, value, lo=0.0, lo_open=True)


@dataclasses.dataclass(frozen=True, kw_only=True)
class AUV:
    """Limits of the AUV model (eqs. 1-2).

    Parameters
    ----------
    V_max : float
        Largest horizontal speed ``|v|``, m/s (paper reading: 2.24).
    W_max : float
        Largest turn rate ``|omega|``, rad/s (0.12).
    U_max : float
        Largest vertical speed ``|u|``, m/s (2).
    Z_min, Z_max : float
        Depth limits of eq. (2), metres, ``0 < Z_min < Z_max`` (2 and 150).
    """

    V_max: float = 2.24
    W_max: float = 0.12
    U_max: float = 2.0
    Z_min: float = 2.0
    Z_max: float = 150.0

    def __post_init__(self) -> None:
        for name in ("V_max", "W_max", "U_max", "Z_min", "Z_max"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        if not self.Z_min < self.Z_max:
            raise InvalidParameterError(
                "Z_min", self.Z_min, "must be < Z_max", context=f"Z_max={self.Z_max!r}"
            )

    def saturate(
        self, v: ArrayLike, omega: ArrayLike, u: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Clip the inputs ``(v, omega, u)`` to ``|v| <= V_max``, ``|omega| <= W_max``, ``|u| <= U_max``."""
        return saturate(v, self.V_max), saturate(omega, self.W_max), saturate(u, self.U_max)

    def derivative(self, state: ArrayLike, v: ArrayLike, omega: ArrayLike, u: ArrayLike) -> FloatArray:
        """Right-hand side of eq. (1) with saturated inputs.

        Parameters
        ----------
        state : (..., 4) array_like
            ``[x, y, z, theta]`` (metres, metres, metres up, radians).
        v, omega, u : array_like
            Horizontal speed (m/s), turn rate (rad/s), vertical speed (m/s, positive *down*
            as in the paper's depth coordinate), broadcast against ``state[..., 0]``.

        Returns
        -------
        (..., 4) ndarray
            ``[dx/dt, dy/dt, dz/dt, dtheta/dt]``.
        """
        s = np.asarray(state, dtype=float)
        v_, w_, u_ = self.saturate(v, omega, u)
        theta = s[..., 3]
        return np.stack(
            np.broadcast_arrays(v_ * np.cos(theta), v_ * np.sin(theta), -u_, w_ + 0.0 * theta), axis=-1
        )

    def clamp_depth(self, z: ArrayLike) -> FloatArray:
        """Project the vertical coordinate ``z`` (up) onto the depth band of eq. (2).

        Returns ``z`` clipped to ``[-Z_max, -Z_min]``: the AUV's depth keeping holds it
        inside the band whatever disturbance acts on it.
        """
        return np.clip(np.asarray(z, dtype=float), -self.Z_max, -self.Z_min)

    def depth_ok(self, z: ArrayLike) -> NDArray[np.bool_]:
        """Whether eq. (2) holds, ``Z_min <= -z <= Z_max``."""
        depth = -np.asarray(z, dtype=float)
        return (depth >= self.Z_min) & (depth <= self.Z_max)


@dataclasses.dataclass(frozen=True, kw_only=True)
class USV:
    """Limits of the USV model (eq. 3), plus an optional acceleration limit.

    Parameters
    ----------
    V_max : float
        Largest speed ``|v_s|``, m/s (paper reading: 2.74).
    W_max : float
        Largest turn rate ``|omega_s|``, rad/s (0.12).
    V_min : float, optional
        Smallest speed, m/s; ``-V_max`` by default as in eq. (3) (the USV may back up).
    A_max : float, optional
        Largest ``|dv_s/dt|``, m/s^2; ``None`` (the default, the paper's model) lets the speed
        jump. Used by the acceleration-limited tracking layer (:mod:`optnav.navigation.tracking`).
    """

    V_max: float = 2.74
    W_max: float = 0.12
    V_min: float | None = None
    A_max: float | None = None

    def __post_init__(self) -> None:
        for name in ("V_max", "W_max"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        if self.V_min is None:
            object.__setattr__(self, "V_min", -self.V_max)
        else:
            vmin = real("V_min", self.V_min)
            if not -self.V_max <= vmin < self.V_max:
                raise InvalidParameterError(
                    "V_min", vmin, "must lie in [-V_max, V_max)", context=f"V_max={self.V_max!r}"
                )
            object.__setattr__(self, "V_min", vmin)
        if self.A_max is not None:
            object.__setattr__(self, "A_max", _positive("A_max", self.A_max))

    @property
    def speed_range(self) -> tuple[float, float]:
        """``(V_min, V_max)``, m/s."""
        return float(self.V_min), self.V_max  # type: ignore[arg-type]

    def saturate(self, v_s: ArrayLike, omega_s: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Clip ``v_s`` to ``[V_min, V_max]`` and ``omega_s`` to ``[-W_max, W_max]``."""
        lo, hi = self.speed_range
        return saturate(v_s, hi, lo), saturate(omega_s, self.W_max)

    def derivative(self, state: ArrayLike, v_s: ArrayLike, omega_s: ArrayLike) -> FloatArray:
        """Right-hand side of eq. (3) with saturated inputs.

        Parameters
        ----------
        state : (..., 3) array_like
            ``[x, y, theta]`` (metres, metres, radians); the USV stays at ``z = 0``.
        v_s, omega_s : array_like
            Speed (m/s) and turn rate (rad/s).

        Returns
        -------
        (..., 3) ndarray
            ``[dx/dt, dy/dt, dtheta/dt]``.
        """
        s = np.asarray(state, dtype=float)
        v_, w_ = self.saturate(v_s, omega_s)
        theta = s[..., 2]
        return np.stack(
            np.broadcast_arrays(v_ * np.cos(theta), v_ * np.sin(theta), w_ + 0.0 * theta), axis=-1
        )
