"""The budget at (or within rounding of) the least achievable risk.

With ``eps`` equal to the risk of the full-rate retreat ``R(t) = d0 + h t`` (the least
achievable risk) every admissible profile lies below ``R`` (``D' <= h``), so the deficit
``g = R - D`` is non-decreasing, ``g(0) = 0`` and ``2h``-Lipschitz. Below ``D2`` the risk
rate falls by at least ``m = inf(-C')``, so a profile's risk exceeds the retreat's by at
least ``m * integral u dt`` with ``u = max(min(R, D2) - D, 0)``: a budget slack ``s`` allows
``integral u <= s/m``. Around each sample ``t_k`` (``k >= 1``) the window
``[t_k - delta/2, t_k + delta/2]`` holds at least ``psi(u_k)`` of that integral (``u`` is
``2h``-Lipschitz and one half-window of width ``delta/2`` always lies in ``[0, T]``), the
windows are disjoint and ``psi`` is convex, so (Jensen) the mean deficit at the samples is at
most ``psi^-1(s / (m N))``, and the value at most
``sum_k P(x*_k) + Lp * N * psi^-1(s / (m N))`` with ``x* = min(R, D2)`` sampled (the best
least-risk profile: retreat until ``D2``, then hold) and ``Lp = sup(-P')``. Both constants come
from the models' rigorous :meth:`~optnav.models.base.Model.derivative_bound` on the range the
deficit allows. At ``s = 0`` the bound equals the value of ``x*``: it is optimal.

The bound declines (``nan``) when ``m = 0`` (a flat risk: other least-risk profiles exist), when
the reception may jump at a breakpoint (an upward jump of ``P`` below a sample would break the
Lipschitz step), or when the risk's integral is a quadrature (its rounding is not bounded here).
"""

from __future__ import annotations

import math

import numpy as np

from optnav._types import FloatArray
from optnav.problem import DistanceProblem
from optnav.solvers.continuous.reduction import rate_limit

__all__ = ["least_risk_bound", "least_risk_profile"]

#: Relative allowance for the rounding of the retreat profile's computed risk (closed-form
#: integrals of a few hundred thousand pieces summed with compensation: far below this).
_RISK_ROUNDING = 1e-14


def least_risk_profile(problem: DistanceProblem) -> FloatArray:
    """Samples (N+1,), metres, of the best least-risk profile: ``min(d0 + k h delta, max(D2,
    d0 - k h delta))`` (retreat at the full rate until ``D2``, then hold; from ``d0 >= D2``
    close to ``D2`` and hold). Its risk is the retreat profile's (``C = 0`` at ``D >= D2``)."""
    k = np.arange(problem.N + 1, dtype=float)
    r = rate_limit(problem)
    hold = np.maximum(problem.D2, problem.d0 - k * r)
    return np.minimum(problem.d0 + k * r, hold)


def _psi_inverse(y: float, lipschitz: float, half: float) -> float:
    """Largest ``u`` with ``psi(u) <= y``: ``psi(u) = u^2/(2L)`` for ``u <= L w``, else
    ``u w - L w^2/2`` (the least integral of a nonnegative ``L``-Lipschitz function peaking at
    ``u``, over a half-window of width ``w``)."""
    if y <= 0.0:
        return 0.0
    if y <= lipschitz * half * half / 2.0:
        return math.sqrt(2.0 * lipschitz * y)
    return (y + lipschitz * half * half / 2.0) / half


def _slopes(problem: DistanceProblem, lo: float, hi: float) -> tuple[float, float]:
    """``inf(-C')`` and ``sup(-P')`` on ``[lo, hi]`` (metres) from the derivative bounds."""
    _c_lo, c_hi = problem.risk.derivative_bound(np.array([lo]), np.array([hi]))
    p_lo, _p_hi = problem.reception.derivative_bound(np.array([lo]), np.array([hi]))
    return max(0.0, -float(c_hi[0])), -float(p_lo[0])


def least_risk_bound(problem: DistanceProblem, min_risk: float, value: float) -> float:
    """Rigorous upper bound on the value when ``eps`` is close to the least risk.

    Parameters
    ----------
    problem : DistanceProblem
    min_risk : float
        The retreat profile's risk (same units as ``eps``).
    value : float
        ``sum_k P`` of :func:`least_risk_profile` (dimensionless).

    Returns
    -------
    float
        An upper bound on ``sum_k P(D(t_k))`` over every admissible profile with risk
        ``<= max(eps, min_risk)``; ``nan`` where the argument does not apply (see the module
        text).
    """
    p = problem
    jumps = bool(p.reception.breakpoints()) and not p.reception.continuous_at_breakpoints
    if jumps or not p.risk.exact_integral or p.d0 >= p.D2:
        return math.nan
    slack = max(p.eps, min_risk) - min_risk * (1.0 - _RISK_ROUNDING)
    lipschitz, half = 2.0 * p.h, 0.5 * p.delta
    top = min(p.D2, p.d0 + p.h * p.T)
    m_all, _ = _slopes(p, p.D1, top)
    if not m_all > 0.0:
        return math.nan
    reach = _psi_inverse(slack / m_all, lipschitz, half)  # the deficit anywhere, metres
    lo = max(p.D1, p.d0 - reach)
    m, lp = _slopes(p, lo, top)
    if not (m > 0.0 and math.isfinite(lp)):
        return math.nan
    mean = _psi_inverse(slack / (m * p.N), lipschitz, half)
    return value + max(lp, 0.0) * p.N * mean
