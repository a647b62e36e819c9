"""The paper's controllers: sliding-mode headings (eqs. 8-10), NL1 for the AUV and NL2 (eq. 15) for the USV.

Geometry of NL2 (NOTES.md section 7). With both vehicles on heading ``theta0`` (horizontal
unit vector ``u``), split the separation ``r = p_usv - p_auv`` (3-D) into the along-track part
``s = r . u`` and the cross-track part ``rho = |r - s u|`` (horizontal offset across the track
and the depth together), so ``d**2 = s**2 + rho**2`` and, as both move along ``u``,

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
    "Geometry",
    "cos_alpha",
    "heading_rate",
    "nl1_inputs",
    "nl2_speed",
    "nl2_speed_geometric",
    "track_geometry",
    "wrap_angle",
]


#: Along-track separations below this (metres) count as "abeam": NL2 is singular there.
ABEAM = 1e-9


def wrap_angle(angle: ArrayLike) -> FloatArray:
    """Wrap angles to ``[-pi, pi)``, radians (same shape)."""
    a = np.asarray(angle, dtype=float)
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def heading_rate(theta: ArrayLike, theta0: float, w_max: float, boundary_layer: float = 0.0) -> FloatArray:
    """Sliding-mode heading controller, eqs. (8) and (10): ``omega = -W_max * sgn(theta - theta0)``.

    Parameters
    ----------
    theta : array_like
        Current heading(s), radians.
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
    ndarray
        Turn rate(s), rad/s, same shape as ``theta``. The heading error is wrapped to
        ``[-pi, pi)`` so the vehicle turns the short way.
    """
    if boundary_layer < 0 or not math.isfinite(boundary_layer):
        raise InvalidParameterError("boundary_layer", boundary_layer, "must be finite and >= 0")
    err = wrap_angle(np.asarray(theta, dtype=float) - theta0)
    if boundary_layer > 0:
        return -w_max * np.clip(err / boundary_layer, -1.0, 1.0)
    return -w_max * np.sign(err)


def nl1_inputs(
    theta: ArrayLike, theta0: float, speed: float, w_max: float, boundary_layer: float = 0.0
) -> tuple[float, FloatArray, float]:
    """Navigation law NL1 of the AUV: constant speed, heading law (10), no vertical motion.

    Parameters
    ----------
    theta : array_like
        AUV heading, radians.
    theta0 : float
        Commanded heading, radians.
    speed : float
        The constant speed ``0 < v <= V_hat``, m/s.
    w_max : float
        ``W_max``, rad/s.
    boundary_layer : float, default 0
        See :func:`heading_rate`.

    Returns
    -------
    v, omega, u
        Speed (m/s), turn rate (rad/s, shape of ``theta``) and vertical speed ``u = 0``.
    """
    if not speed > 0:
        raise InvalidParameterError("speed", speed, "must be > 0 (NL1: 0 < v <= V_hat)")
    return float(speed), heading_rate(theta, theta0, w_max, boundary_layer), 0.0


class Geometry:
    """Along-track / cross-track decomposition of the separation (NOTES.md section 7).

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
    """Decompose ``p_usv - p_auv`` along and across the heading ``theta0``.

    Parameters
    ----------
    p_auv, p_usv : (..., 3) array_like
        Positions ``[x, y, z]``, metres (``z`` up).
    theta0 : float
        Common heading, radians.

    Returns
    -------
    Geometry
        With arrays of shape ``(...)``.
    """
    r = np.asarray(p_usv, dtype=float) - np.asarray(p_auv, dtype=float)
    if r.shape[-1] != 3:
        raise InvalidParameterError("p_auv", r.shape, "positions must have 3 coordinates [x, y, z]")
    c, sn = math.cos(theta0), math.sin(theta0)
    s = r[..., 0] * c + r[..., 1] * sn
    cross = -r[..., 0] * sn + r[..., 1] * c
    rho = np.hypot(cross, r[..., 2])
    return Geometry(s, rho, np.hypot(s, rho))


def cos_alpha(p_auv: ArrayLike, p_usv: ArrayLike, theta0: float) -> FloatArray:
    """``cos(alpha)`` of eq. (15): the 3-D angle between heading ``theta0`` and the line USV -> AUV.

    Equals ``-s / d`` (see the module docstring for the orientation).
    """
    g = track_geometry(p_auv, p_usv, theta0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return -g.s / g.d


def nl2_speed(p_auv: ArrayLike, p_usv: ArrayLike, theta0: float, v: ArrayLike, e: ArrayLike) -> FloatArray:
    """NL2, eq. (15): ``v_s = v - e / cos(alpha)`` with ``alpha`` measured in 3-D.

    Parameters
    ----------
    p_auv, p_usv : (..., 3) array_like
        Positions, metres.
    theta0 : float
        Common heading, radians.
    v : array_like
        AUV speed, m/s.
    e : array_like
        Planned rate ``dD/dt``, m/s.

    Returns
    -------
    ndarray
        Commanded (unsaturated) USV speed, m/s; ``+-inf`` when the USV is exactly abeam and
        ``e != 0`` (the singularity the speed-feasible planner avoids).
    """
    ca = cos_alpha(p_auv, p_usv, theta0)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.asarray(v, dtype=float) - np.asarray(e, dtype=float) / ca
    return np.where(np.asarray(e) == 0, np.broadcast_to(np.asarray(v, dtype=float), out.shape), out)


def nl2_speed_geometric(s: ArrayLike, d: ArrayLike, v: ArrayLike, e: ArrayLike) -> FloatArray:
    """NL2 in the along-track form of NOTES.md section 7: ``v_s = v + e * d / s``.

    Identical to :func:`nl2_speed` (``cos(alpha) = -s/d``); cheaper when ``s`` and ``d`` are
    at hand. ``s`` within ``ABEAM`` of zero gives ``+-inf`` (or ``v`` when ``e = 0``).
    """
    s_ = np.asarray(s, dtype=float)
    e_ = np.asarray(e, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.asarray(v, dtype=float) + e_ * np.asarray(d, dtype=float) / s_
    return np.where(e_ == 0, np.broadcast_to(np.asarray(v, dtype=float), out.shape), out)
