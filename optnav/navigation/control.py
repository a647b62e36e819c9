"""The paper's controllers: sliding-mode headings (eqs. 8-10) and NL2 (eq. 15) for the USV.

These are the functions :func:`optnav.simulate` calls at every integrator step, so they are
plain scalar Python (a NumPy call per step would dominate the Euler loop). NL1 of the AUV is
its constant speed ``v`` together with the heading law :func:`heading_rate`.

Geometry of NL2. With both vehicles on heading ``theta0`` (horizontal unit vector ``u``),
split the separation ``r = p_usv - p_auv`` (3-D) into the along-track part ``s = r . u`` and
the cross-track part ``rho = |r - s u|`` (horizontal offset across the track and the depth
together), so ``d**2 = s**2 + rho**2`` and, as both move along ``u``,

    dd/dt = (v_s - v) * s / d.

Hence ``v_s = v + e * d / s`` makes ``dd/dt = e`` exactly. This *is* eq. (15),
``v_s = v - e / cos(alpha)``, once ``alpha`` is read as the 3-D angle between the heading
``theta0`` and the line from the USV to the AUV (``cos(alpha) = -s/d``); the paper's eq. (19)
uses the opposite orientation of that line, so (15) and (19) agree only up to this sign, and
optnav takes the orientation that makes ``dd/dt = e`` hold (which is what the proof of
Theorem 1 needs).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from optnav._types import FloatArray
from optnav.errors import InvalidParameterError

__all__ = [
    "ABEAM",
    "Geometry",
    "cos_alpha",
    "distance_feedback",
    "heading_rate",
    "nl2_speed",
    "nl2_speed_geometric",
    "separation",
    "track_geometry",
    "wrap_angle",
]


#: Along-track separations within this of zero (metres) count as "abeam": NL2 is singular there.
ABEAM = 1e-9

_TWO_PI = 2.0 * math.pi


def wrap_angle(angle: ArrayLike) -> FloatArray:
    """Wrap angles to ``[-pi, pi)``.

    Parameters
    ----------
    angle : array_like
        Angles, radians, any shape.

    Returns
    -------
    ndarray
        Same shape, radians.
    """
    a = np.asarray(angle, dtype=float)
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def heading_rate(theta: float, theta0: float, w_max: float, boundary_layer: float = 0.0) -> float:
    """Sliding-mode heading controller, eqs. (8) and (10): ``omega = -W_max * sgn(theta - theta0)``.

    Parameters
    ----------
    theta : float
        Current heading, radians.
    theta0 : float
        Commanded heading, radians.
    w_max : float
        ``W_max`` (AUV) or ``W_s^max`` (USV), rad/s.
    boundary_layer : float, default 0
        Width ``phi`` (radians) of an optional boundary layer: ``sgn(x)`` is replaced by
        ``clip(x/phi, -1, 1)``, which removes the chattering of the discrete-time sign law.
        ``0`` is the paper's pure sign function (eq. 9).

    Returns
    -------
    float
        Turn rate, rad/s. The heading error is wrapped to ``[-pi, pi)`` so the vehicle turns
        the short way.

    Raises
    ------
    InvalidParameterError
        If ``boundary_layer`` is negative or not finite.
    """
    err = (theta - theta0 + math.pi) % _TWO_PI - math.pi
    if boundary_layer == 0.0:
        return -w_max if err > 0 else (w_max if err < 0 else 0.0)
    if 0.0 < boundary_layer < math.inf:
        return -w_max * max(-1.0, min(1.0, err / boundary_layer))
    raise InvalidParameterError("boundary_layer", boundary_layer, "must be finite and >= 0")


def separation(rx: float, ry: float, rz: float, cos0: float, sin0: float) -> tuple[float, float, float]:
    """Split the separation ``r = p_usv - p_auv`` along and across the heading ``theta0``.

    Parameters
    ----------
    rx, ry, rz : float
        Components of ``r``, metres (``z`` up).
    cos0, sin0 : float
        ``cos(theta0)``, ``sin(theta0)``.

    Returns
    -------
    s, cross, d : float
        Along-track separation ``r . u`` (positive: USV ahead), horizontal cross-track offset
        and 3-D distance ``|r|``, metres; ``rho = hypot(cross, rz)``.
    """
    return rx * cos0 + ry * sin0, -rx * sin0 + ry * cos0, math.sqrt(rx * rx + ry * ry + rz * rz)


def distance_feedback(e: float, D: float, d: float, gain: float) -> float:
    """The rate NL2 is asked for: the plan's ``e`` plus an optional correction ``gain * (D - d)``.

    Parameters
    ----------
    e : float
        Planned rate ``dD/dt``, m/s.
    D, d : float
        Planned and measured distance, metres.
    gain : float
        ``k >= 0``, 1/s; ``0`` is the paper's open-loop NL2 within a window.

    Returns
    -------
    float
        Rate command, m/s.
    """
    return e + gain * (D - d) if gain > 0 else e


def nl2_speed_geometric(s: float, d: float, v: float, e: float, side: float = 1.0) -> float:
    """NL2 (eq. 15) in the along-track form ``v_s = v + e * d / s`` (see the module docstring).

    Parameters
    ----------
    s : float
        Along-track separation, metres.
    d : float
        Distance, metres.
    v : float
        AUV speed, m/s.
    e : float
        Rate to realise, ``dd/dt``, m/s.
    side : float, default 1
        ``+1`` (USV ahead) or ``-1`` (behind): the sign of the infinite command when the USV is
        abeam (``|s| <= ABEAM``) and ``e != 0``.

    Returns
    -------
    float
        Commanded (unsaturated) USV speed, m/s: ``v`` when ``e = 0``, ``+-inf`` abeam (the
        singularity the speed-feasible planner avoids).
    """
    if e == 0.0:
        return v
    if abs(s) > ABEAM:
        return v + e * d / s
    return math.copysign(math.inf, e * side)


class Geometry:
    """Along-track / cross-track decomposition of the separation (see the module docstring).

    Attributes
    ----------
    s : ndarray
        Along-track separation ``(p_usv - p_auv) . u``, metres (positive: USV ahead).
    rho : ndarray
        Cross-track offset (horizontal and vertical together), metres, ``>= 0``.
    d : ndarray
        3-D distance ``sqrt(s**2 + rho**2)``, metres.
    """

    __slots__ = ("d", "rho", "s")

    def __init__(self, s: FloatArray, rho: FloatArray, d: FloatArray) -> None:
        self.s, self.rho, self.d = s, rho, d

    def __repr__(self) -> str:
        return f"Geometry(s={self.s!r}, rho={self.rho!r}, d={self.d!r})"


def track_geometry(p_auv: ArrayLike, p_usv: ArrayLike, theta0: float) -> Geometry:
    """Decompose ``p_usv - p_auv`` along and across the heading ``theta0`` (vectorised :func:`separation`).

    Parameters
    ----------
    p_auv, p_usv : (..., 3) array_like
        Positions ``[x, y, z]``, metres (``z`` up).
    theta0 : float
        Common heading, radians.

    Returns
    -------
    Geometry
        With arrays of shape ``(...)``, metres.
    """
    r = np.asarray(p_usv, dtype=float) - np.asarray(p_auv, dtype=float)
    if r.shape[-1] != 3:
        raise InvalidParameterError("p_auv", r.shape, "positions must have 3 coordinates [x, y, z]")
    c, sn = math.cos(theta0), math.sin(theta0)
    s = r[..., 0] * c + r[..., 1] * sn
    cross = -r[..., 0] * sn + r[..., 1] * c
    d = np.sqrt(r[..., 0] * r[..., 0] + r[..., 1] * r[..., 1] + r[..., 2] * r[..., 2])
    return Geometry(s, np.hypot(cross, r[..., 2]), d)


def cos_alpha(p_auv: ArrayLike, p_usv: ArrayLike, theta0: float) -> FloatArray:
    """``cos(alpha)`` of eq. (15): the 3-D angle between heading ``theta0`` and the line USV -> AUV.

    Equals ``-s / d`` (see the module docstring for the orientation); shape ``(...)`` of the
    positions ``(..., 3)``, dimensionless.
    """
    g = track_geometry(p_auv, p_usv, theta0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return -g.s / g.d


def nl2_speed(p_auv: ArrayLike, p_usv: ArrayLike, theta0: float, v: float, e: ArrayLike) -> FloatArray:
    """NL2, eq. (15), from positions: ``v_s = v - e / cos(alpha)`` with ``alpha`` measured in 3-D.

    Evaluates :func:`nl2_speed_geometric` (the function the simulation runs) on the geometry
    of :func:`track_geometry`.

    Parameters
    ----------
    p_auv, p_usv : (..., 3) array_like
        Positions, metres.
    theta0 : float
        Common heading, radians.
    v : float
        AUV speed, m/s.
    e : array_like
        Planned rate ``dD/dt``, m/s, broadcast against ``(...)``.

    Returns
    -------
    ndarray
        Commanded (unsaturated) USV speed, m/s, shape ``(...)`` broadcast with ``e``.
    """
    g = track_geometry(p_auv, p_usv, theta0)
    s, d, e_ = np.broadcast_arrays(g.s, g.d, np.asarray(e, dtype=float))
    out = [
        nl2_speed_geometric(si, di, float(v), ei, 1.0 if si >= 0 else -1.0)
        for si, di, ei in zip(s.ravel().tolist(), d.ravel().tolist(), e_.ravel().tolist(), strict=True)
    ]
    return np.asarray(out, dtype=float).reshape(s.shape)
