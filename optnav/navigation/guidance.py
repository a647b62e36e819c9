"""Cross-track guidance and the heading-aware NL2 for the USV (beyond the paper).

The paper's USV steers its heading to ``theta0`` with the sign law (8) and controls only its
speed (NL2); nothing steers against a cross-track offset, so under noise ``rho`` performs a
random walk and NL2, which acts along the track only, loses its grip on ``d`` as the USV comes
abeam. Line-of-sight (LOS) guidance turns the heading reference towards the track line shifted
by the planned offset:

    psi_ref = theta0 - atan(k_y * (y_e - y_ref) / L),

with ``y_e`` the horizontal cross-track offset, ``L`` the look-ahead distance, ``k_y = +-1`` the
side so that the USV moves towards the reference whichever way it travels, and ``psi_ref``
within ``max_angle`` of ``theta0``; the sign law (8) (or its boundary layer) then tracks
``psi_ref`` at no more than ``W_s^max``. Once the USV's heading differs from the AUV's, NL2's
along-track form no longer gives ``dd/dt = e``; :func:`nl2_speed_heading` solves the exact
relation ``dd/dt = r . (v_s u_s - v u_a) / d`` for ``v_s`` instead.
"""

from __future__ import annotations

import math

__all__ = ["los_heading", "nl2_speed_heading", "range_rate_gain"]


def los_heading(
    cross: float, theta0: float, lookahead: float, cross_ref: float = 0.0, max_angle: float = 0.6,
    direction: float = 1.0,
) -> float:
    """LOS heading reference that drives the cross-track offset to ``cross_ref``.

    Parameters
    ----------
    cross : float
        Horizontal cross-track offset of the USV from the AUV's track, metres (positive to
        the left of ``theta0``).
    theta0 : float
        Track heading, radians.
    lookahead : float
        Look-ahead distance ``L > 0``, metres (larger: gentler convergence).
    cross_ref : float, default 0
        The planned offset, metres.
    max_angle : float, default 0.6
        Largest departure of the reference from ``theta0``, radians.
    direction : float, default 1
        Sign of the USV's speed along the track (``-1`` when it backs up).

    Returns
    -------
    float
        Heading reference, radians.
    """
    err = (cross - cross_ref) / lookahead
    ang = math.atan(err) * (1.0 if direction >= 0 else -1.0)
    return theta0 - max(-max_angle, min(max_angle, ang))


def range_rate_gain(rx: float, ry: float, d: float, cos_s: float, sin_s: float) -> float:
    """How much one m/s of USV speed changes ``d``: ``q = (r·u_s)/d`` (dimensionless).

    Parameters
    ----------
    rx, ry : float
        Horizontal separation ``p_usv - p_auv``, metres.
    d : float
        3-D distance, metres (> 0).
    cos_s, sin_s : float
        The USV's heading unit vector ``u_s``.

    Returns
    -------
    float
        In ``[-1, 1]``; positive when speeding up opens the distance.
    """
    return (rx * cos_s + ry * sin_s) / d if d > 0 else 0.0


def nl2_speed_heading(
    rx: float, ry: float, d: float, v: float, cos_a: float, sin_a: float, cos_s: float, sin_s: float,
    e: float, w_r: float = 0.0, q_min: float = 1e-3,
) -> float:
    """NL2 for any two headings: the speed ``v_s`` that makes ``dd/dt = e``.

    ``dd/dt = (r . (v_s u_s - v u_a)) / d + w_r`` with ``u_a``, ``u_s`` the AUV's and USV's
    heading unit vectors and ``w_r`` a known (estimated) disturbance of the range rate; with
    ``u_s = u_a = u`` it is :func:`optnav.navigation.control.nl2_speed_geometric`.

    Parameters
    ----------
    rx, ry : float
        Horizontal separation ``p_usv - p_auv``, metres.
    d : float
        3-D distance, metres.
    v : float
        AUV speed, m/s.
    cos_a, sin_a, cos_s, sin_s : float
        Heading unit vectors of the AUV and the USV.
    e : float
        Range rate to realise, m/s.
    w_r : float, default 0
        Estimated disturbance of ``dd/dt``, m/s.
    q_min : float, default 1e-3
        Below this ``|q|`` (USV abeam) the command is ``+-inf`` in the direction of ``e``.

    Returns
    -------
    float
        Commanded (unsaturated) USV speed, m/s.
    """
    q = range_rate_gain(rx, ry, d, cos_s, sin_s)
    qa = range_rate_gain(rx, ry, d, cos_a, sin_a)
    need = e - w_r + v * qa
    if abs(q) < q_min:
        return v if need == 0.0 else math.copysign(math.inf, need * (q if q != 0 else 1.0))
    return need / q
