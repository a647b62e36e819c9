"""Safety layer: a control-barrier filter on the USV's speed and the tube that sizes its margin.

The barrier is ``b = d - D_safe`` with ``D_safe = D1 + margin``. The filter keeps
``db/dt >= -gamma * b`` on the model ``dd/dt = q v_s - v q_a + w_r`` (see
:func:`optnav.navigation.guidance.nl2_speed_heading`), i.e. a bound on the commanded speed:
``v_s >= (-gamma b + v q_a - w_r) / q`` when ``q > 0`` (speeding up opens the distance),
``v_s <=`` the same when ``q < 0``. The nominal command (NL2) passes unchanged whenever it
satisfies the bound, so the filter is inactive far from ``D1``.

The margin is the *tube* the noise can push ``d`` below the barrier while the filter pushes
back with the USV's speed authority ``a`` (m/s). The range rate is disturbed by white noise of
intensity ``q_w = sigma_r**2 * tau`` (m^2/s; ``sigma_r**2`` the variance of the range-rate
disturbance, ``tau`` the time one noise sample is held: the integrator step when it is drawn
every step, ``noise_period`` when it is held). Below the barrier the filter restores at the
rate ``gamma |b|`` (an Ornstein-Uhlenbeck process) until that reaches ``a``, then at ``a`` (a
Brownian motion with drift). :func:`tube_margin` sizes the margin for a failure probability
per *run* (not per excursion: a run at the barrier makes hundreds of them), and adds the
displacement of one held sample that the filter cannot see coming, ``z sigma_r tau``.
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


def _ou_quantile(rate: float) -> float:
    """The ``x > 1`` with ``x phi(x) = rate`` (``phi`` the standard normal density), by bisection."""
    if rate >= 0.24:  # x phi(x) peaks at 0.242 (x = 1)
        return 1.0
    lo, hi = 1.0, 40.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if mid * math.exp(-0.5 * mid * mid) / math.sqrt(2.0 * math.pi) > rate:
            lo = mid
        else:
            hi = mid
    return hi


def tube_margin(
    sigma2: float,
    tau: float,
    authority: float,
    p_fail: float = 1e-4,
    z: float = 2.0,
    floor: float = 0.1,
    *,
    gamma: float = 1.0,
    exposure: float = 500.0,
) -> float:
    """The margin (m) that keeps ``d >= D1`` over a whole run with probability ``1 - p_fail``.

    Below the barrier the filter restores ``b = d - D_safe`` at the rate ``gamma |b|`` until
    that reaches the USV's authority ``a``; the range-rate noise has intensity
    ``q_w = sigma2 tau``. Two regimes:

    * **linear** (``gamma m <= a``): ``b`` is an Ornstein-Uhlenbeck process of stationary std
      ``s = sqrt(q_w / (2 gamma))``, whose escape rate past ``-m`` is
      ``gamma (m/s) phi(m/s)``; over ``exposure`` seconds at the barrier the failure
      probability is at most ``p_fail`` when ``x phi(x) = p_fail / (gamma exposure)``,
      ``m = x s``;
    * **saturated** (``gamma m > a``): past ``a/gamma`` the restoring drift is ``a``, and one
      excursion of a Brownian motion with drift ``a`` goes deeper than ``m'`` with probability
      ``exp(-2 a m'/q_w)``; with ``n = exposure / max(tau, 1/gamma)`` excursions per run,
      ``m = a/gamma + q_w/(2a) ln(n / p_fail)``.

    Plus the displacement of one held sample the filter cannot see coming, ``z sqrt(sigma2) tau``.

    Parameters
    ----------
    sigma2 : float
        Variance of the range-rate disturbance, m^2/s^2 (:func:`range_rate_variance`).
    tau : float
        Hold time of one noise sample, seconds (the integrator step when drawn every step).
    authority : float
        Range rate the USV can oppose to the noise, m/s (> 0).
    p_fail : float, default 1e-4
        Accepted probability that a run goes below ``D1``.
    z : float, default 2
        Quantile for the unseen displacement of one held sample.
    floor : float, default 0.1
        Smallest margin, metres (the integrator's and the chattering headings' own error).
    gamma : float, default 1
        Barrier gain, 1/s.
    exposure : float, default 500
        Seconds the run may spend at the barrier (the mission's planned time ``K T``).

    Returns
    -------
    float
        Metres.
    """
    if sigma2 <= 0:
        return 0.0
    a = max(authority, 1e-3)
    g = max(gamma, 1e-6)
    q_w = sigma2 * tau
    s = math.sqrt(q_w / (2.0 * g))
    m = _ou_quantile(p_fail / (g * max(exposure, 1e-9))) * s
    if g * m > a:
        n = max(1.0, exposure / max(tau, 1.0 / g))
        m = a / g + q_w / (2.0 * a) * math.log(n / p_fail)
    return max(floor, m + z * math.sqrt(sigma2) * tau)


def risk_reserve(
    sigma2: float,
    tau: float,
    gain: float,
    d_low: float,
    t_rem: float,
    z: float = 3.0,
    rate_cap: float = math.inf,
) -> float:
    """Risk kept back from a window's budget for the tracking error the noise leaves (s/m units of C).

    With the distance feedback of gain ``k`` the error ``e = d - D`` is an Ornstein-Uhlenbeck
    process of stationary std ``s_e = sqrt(q_w / (2 k))``, ``q_w = sigma2 tau``. The feedback's
    correction is capped at ``rate_cap = c`` (m/s): a capped law restores no faster than the
    bang-bang law of drift ``c``, whose errors are Laplace of std ``sqrt(2) q_w / (2 c)``, so
    ``s_e`` is at least that, and when ``z s_e`` exceeds ``c / k`` the gain is taken as
    ``k_eff = c / (z s_e)``. The
    realised risk differs from the plan's by ``integral C'(D) e dt``, whose std over ``t_rem``
    is at most ``|C'(d_low)|`` times ``min(sqrt(q_w t)/k_eff, sqrt(q_w t^3 / 3))`` (the OU
    limit and the uncorrected random walk) for ``C = 1/d`` (``|C'| = 1/d**2``), plus the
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
    rate_cap : float, default inf
        Largest correction of the rate the feedback may ask for, m/s.

    Returns
    -------
    float
        Risk units (seconds per metre for ``C = 1/d``).
    """
    if sigma2 <= 0 or t_rem <= 0:
        return 0.0
    k = max(gain, 1e-3)
    q_w = sigma2 * tau
    s_e = math.sqrt(q_w / (2.0 * k))
    if math.isfinite(rate_cap) and rate_cap > 0:
        # a correction capped at c restores like a bang-bang law: Laplace errors of std sqrt(2) q_w/(2c)
        s_e = max(s_e, math.sqrt(2.0) * q_w / (2.0 * rate_cap))
    k_eff = min(k, rate_cap / (z * s_e)) if z * s_e > 0 else k
    spread = min(math.sqrt(q_w * t_rem) / max(k_eff, 1e-6), math.sqrt(q_w * t_rem**3 / 3.0))
    s_b = min(s_e, math.sqrt(q_w * t_rem))
    c1, c2 = 1.0 / d_low**2, 2.0 / d_low**3
    return z * c1 * spread + 0.5 * c2 * s_b * s_b * t_rem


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
