"""Safety layer: a control-barrier filter on the USV's speed and the tube that sizes its margin.

The barrier is ``b = d - D_safe`` with ``D_safe = D1 + margin``. The filter keeps
``db/dt >= -gamma * b`` on the model ``dd/dt = q v_s - v q_a + w_r`` (see
:func:`optnav.navigation.guidance.nl2_speed_heading`), i.e. a bound on the commanded speed:
``v_s >= (-gamma b + v q_a - w_r) / q`` when ``q > 0`` (speeding up opens the distance),
``v_s <=`` the same when ``q < 0``. The nominal command (NL2) passes unchanged whenever it
satisfies the bound, so the filter is inactive far from ``D1``.

The margin is the *tube* the noise can push ``d`` below the barrier while the filter pushes
back at its full authority ``a`` (m/s): for a range rate disturbed by white noise of
intensity ``q_w = sigma_r**2 * tau`` (m^2/s; ``sigma_r**2`` the variance of the range-rate
disturbance, ``tau`` the time over which one noise sample is held: the integrator step when it
is drawn every step, ``noise_period`` when it is held) against a restoring drift ``a``, the
excursion below the barrier exceeds ``m`` with probability ``exp(-2 a m / q_w)``
(the sup of a Brownian motion with drift). :func:`tube_margin` inverts it for a failure
probability ``p`` per excursion and adds the displacement of one held sample that the filter
cannot see coming, ``z sigma_r tau``.
"""

from __future__ import annotations

import math

__all__ = ["barrier_speed_bounds", "filter_speed", "range_rate_variance", "risk_reserve", "tube_margin"]


def range_rate_variance(auv_var: tuple[float, ...], usv_var: tuple[float, ...], speed_var: float) -> float:
    """Variance of the disturbance of ``dd/dt`` (m^2/s^2) from the scenario's noise variances.

    The worst horizontal direction of the position-rate noises of both vehicles, plus the
    speed noises of the USV (which act along its heading, i.e. along the line of sight when
    the USV is ahead or behind).

    Parameters
    ----------
    auv_var : (4,) floats
        Variances of the AUV's ``[dx/dt, dy/dt, dtheta/dt, dz/dt]`` noise.
    usv_var : (4,) floats
        Variances of the USV's ``[dx/dt, dy/dt, dtheta/dt, v_s]`` noise.
    speed_var : float
        Variance of the extra speed noise ``M(t)``.

    Returns
    -------
    float
    """
    return max(auv_var[0], auv_var[1]) + max(usv_var[0], usv_var[1]) + usv_var[3] + speed_var


def tube_margin(
    sigma2: float, tau: float, authority: float, p_fail: float = 1e-6, z: float = 3.0, floor: float = 0.25
) -> float:
    """The margin (m) that keeps ``d >= D1`` with probability ``1 - p_fail`` per excursion.

    Parameters
    ----------
    sigma2 : float
        Variance of the range-rate disturbance, m^2/s^2 (:func:`range_rate_variance`).
    tau : float
        Hold time of one noise sample, seconds.
    authority : float
        Range rate the USV can oppose to the noise, m/s (> 0).
    p_fail : float, default 1e-6
        Accepted probability that one excursion goes deeper than the margin.
    z : float, default 3
        Quantile for the unseen displacement of one held sample.
    floor : float, default 0.25
        Smallest margin, metres (the integrator's and the chattering headings' own error).

    Returns
    -------
    float
        Metres.
    """
    if sigma2 <= 0:
        return 0.0
    a = max(authority, 1e-3)
    q_w = sigma2 * tau
    return max(floor, q_w / (2.0 * a) * math.log(1.0 / p_fail) + z * math.sqrt(sigma2) * tau)


def risk_reserve(sigma2: float, tau: float, gain: float, d_low: float, t_rem: float, z: float = 3.0) -> float:
    """Risk kept back from a window's budget for the tracking error the noise leaves (s/m units of C).

    With the distance feedback of gain ``k`` the error ``d - D`` is an Ornstein-Uhlenbeck
    process of stationary std ``s_e = sqrt(q_w / (2 k))``; the realised risk differs from the
    plan's by ``integral C'(D) (d - D) dt``, whose std over ``t_rem`` is at most
    ``|C'(d_low)| s_e sqrt(2 t_rem / k)`` for ``C = 1/d`` (``|C'| = 1/d**2``), plus the
    second-order bias ``C''(d_low) s_e**2 t_rem / 2``.

    Parameters
    ----------
    sigma2, tau : float
        As in :func:`tube_margin`.
    gain : float
        Distance-feedback gain ``k``, 1/s (> 0).
    d_low : float
        Lowest planned distance, metres.
    t_rem : float
        Time left in the window, seconds.
    z : float, default 3
        Quantile.

    Returns
    -------
    float
        Risk units (seconds per metre for ``C = 1/d``).
    """
    if sigma2 <= 0 or t_rem <= 0:
        return 0.0
    k = max(gain, 1e-3)
    s_e = math.sqrt(sigma2 * tau / (2.0 * k))
    c1, c2 = 1.0 / d_low**2, 2.0 / d_low**3
    return z * c1 * s_e * math.sqrt(2.0 * t_rem / k) + 0.5 * c2 * s_e * s_e * t_rem


def barrier_speed_bounds(
    q: float, qa: float, v: float, d: float, d_safe: float, gamma: float, w_r: float = 0.0
) -> tuple[float, float]:
    """The speeds ``(lo, hi)`` (m/s) that keep ``db/dt >= -gamma b``, ``b = d - d_safe``.

    Parameters
    ----------
    q, qa : float
        ``(r . u_s)/d`` and ``(r . u_a)/d`` (:func:`optnav.navigation.guidance.range_rate_gain`).
    v : float
        AUV speed, m/s.
    d, d_safe : float
        Distance and barrier level, metres.
    gamma : float
        Barrier gain, 1/s.
    w_r : float, default 0
        Estimated disturbance of ``dd/dt``, m/s.

    Returns
    -------
    lo, hi : float
        ``-inf``/``inf`` where unconstrained.
    """
    need = -gamma * (d - d_safe) + v * qa - w_r
    if q > 1e-9:
        return need / q, math.inf
    if q < -1e-9:
        return -math.inf, need / q
    return -math.inf, math.inf


def filter_speed(v_nom: float, lo: float, hi: float, v_min: float, v_max: float) -> tuple[float, bool]:
    """The admissible speed nearest to ``v_nom`` (m/s) and whether the barrier moved it.

    The barrier bounds ``[lo, hi]`` take precedence over NL2 and the vehicle's range
    ``[v_min, v_max]`` over the barrier (when they conflict the extreme speed on the safe side
    is returned).
    """
    v_f = min(max(v_nom, lo), hi)
    active = v_f != v_nom
    return min(max(v_f, v_min), v_max), active
