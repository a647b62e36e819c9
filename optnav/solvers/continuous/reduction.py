"""The exact reduction of the continuous problem to the ``N + 1`` sample values.

The objective ``sum_k P(D(t_k))`` sees ``D`` only at the sample times. Between two samples
``a = D(t_k)`` and ``b = D(t_{k+1})`` every admissible path satisfies
``D(t_k + s) <= min(a + h*s, b + h*(delta - s))`` (rate bound), and the right-hand side, the
*tent*, is itself admissible (slopes ``+-h``, minimum ``min(a, b) >= D1``). The risk rate
``C`` (with its cut-off at ``D2``) is non-increasing, so the tent has the least risk of all
admissible paths between the two samples. Hence the continuous problem is exactly

    maximise   sum_{k=0}^{N} P(x_k)
    subject to x_0 = d0, x_k >= D1, |x_{k+1} - x_k| <= h*delta,
               sum_{k=0}^{N-1} c(x_k, x_{k+1}) <= eps,

with the pairwise tent risk (``G`` an antiderivative of the cut-off ``C``)

    c(a, b) = (2 G(m) - G(a) - G(b)) / h,      m = (a + b + h*delta) / 2   (the apex).

For ``C(d) = s/d`` below ``D2``: ``G(x) = s*log(min(x, D2))``. ``G`` is concave for every
non-increasing ``C`` (``G' = C``), which gives the difference-of-convex split used by the
convex-concave loop; when ``C`` is convex and decreasing, ``c`` is jointly convex.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from optnav._types import FloatArray
from optnav.models import RiskModel
from optnav.problem import DistanceProblem

__all__ = [
    "antiderivative",
    "apex",
    "path_knots",
    "rate_limit",
    "reachable_range",
    "repair",
    "retreat_profile",
    "risk_rate_derivative",
    "tent_risk",
    "tent_risk_gradient",
    "tent_risk_hessian",
    "total_risk",
]


def rate_limit(problem: DistanceProblem) -> float:
    """Largest change of ``D`` between two samples, ``h * delta`` (metres)."""
    return problem.h * problem.delta


def antiderivative(problem: DistanceProblem, x: ArrayLike) -> FloatArray:
    """``G(x) = integral_{D1}^{min(x, D2)} C(d) dd``, the antiderivative of the cut-off risk rate.

    Closed form ``s*log(min(x, D2)/D1)`` for a risk model with a ``reciprocal_scale`` ``s``
    (``C(d) = s/d``), the model's own integral otherwise.

    Parameters
    ----------
    problem : DistanceProblem
    x : array_like
        Distances, metres (``>= D1`` for a meaningful value; ``> 0`` required).

    Returns
    -------
    ndarray
        Same shape as ``x``; units of ``C`` times metres.
    """
    xx = np.minimum(np.asarray(x, dtype=float), problem.D2)
    model = problem.risk
    if model.reciprocal_scale is not None:
        return model.reciprocal_scale * np.log(xx / problem.D1)
    return np.asarray(model.integral(np.full(xx.shape, problem.D1), xx), dtype=float)


def apex(problem: DistanceProblem, a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Apex ``m = (a + b + h*delta)/2`` of the tent between samples ``a`` and ``b`` (metres).

    For ``|b - a| <= h*delta`` it lies in ``[max(a, b), max(a, b) + h*delta/2]``.
    """
    return 0.5 * (np.asarray(a, dtype=float) + np.asarray(b, dtype=float) + rate_limit(problem))


def tent_risk(problem: DistanceProblem, a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Exact risk integral of the tent between consecutive samples ``a`` and ``b``.

    ``c(a, b) = (2 G(m) - G(a) - G(b)) / h``. For a risk model with a ``reciprocal_scale``
    (``C(d) = s/d``) the three logarithms are combined into ``log1p`` terms, so the value keeps its relative
    accuracy when ``h*delta`` is tiny (``N = 1e6``).

    Parameters
    ----------
    problem : DistanceProblem
    a, b : array_like
        Sample values, metres, with ``|b - a| <= h*delta`` (broadcast together).

    Returns
    -------
    ndarray
        Risk of each piece (broadcast shape), same units as ``eps``.
    """
    a_ = np.asarray(a, dtype=float)
    b_ = np.asarray(b, dtype=float)
    h = problem.h
    r = rate_limit(problem)
    m = apex(problem, a_, b_)
    D2 = problem.D2
    mc = np.minimum(m, D2)
    ac = np.minimum(a_, D2)
    bc = np.minimum(b_, D2)
    # The legs' rises m - a = (b - a + h*delta)/2 and m - b = (a - b + h*delta)/2, formed from
    # the difference of the samples: m - a itself would lose log10(a/(h*delta)) digits.
    below = m < D2
    da = np.where(below, 0.5 * (b_ - a_ + r), mc - ac)
    db = np.where(below, 0.5 * (a_ - b_ + r), mc - bc)
    model = problem.risk
    s = model.reciprocal_scale
    if s is not None:
        # log(mc/ac) + log(mc/bc), each written as log1p of a small non-negative ratio.
        return (s / h) * (np.log1p(da / ac) + np.log1p(db / bc))
    # (2 G(m) - G(a) - G(b)) / h as two integrals over the legs (no cancellation of G values)
    return (_leg_integral(model, ac, da) + _leg_integral(model, bc, db)) / h


def _leg_integral(model: RiskModel, start: FloatArray, rise: FloatArray) -> FloatArray:
    """``integral_start^{start + rise} C`` with the exact ``rise``: the model's integral over the
    rounded interval, rescaled by ``rise`` over the interval's rounded width (its mean value
    times ``rise``); ``C(start) * rise`` where the width rounds to zero."""
    top = start + rise
    width = top - start
    integ = np.asarray(model.integral(start, top), dtype=float)
    ok = width > 0
    return np.where(ok, integ * (rise / np.where(ok, width, 1.0)), np.asarray(model(start)) * rise)


def total_risk(problem: DistanceProblem, x: ArrayLike) -> float:
    """Risk ``sum_k c(x_k, x_{k+1})`` of the tent path through the samples ``x`` (N+1,)."""
    xx = np.asarray(x, dtype=float)
    return math.fsum(tent_risk(problem, xx[:-1], xx[1:]))


def _cut_rate(problem: DistanceProblem, x: FloatArray) -> FloatArray:
    """The risk rate with its cut-off at ``D2``, ``C(x)`` (same shape as ``x``)."""
    return problem.risk_rate(x)


def risk_rate_derivative(problem: DistanceProblem, x: ArrayLike) -> FloatArray:
    """``C'(x)`` below ``D2`` and 0 above (the jump at ``D2`` itself is not a derivative)."""
    xx = np.asarray(x, dtype=float)
    out = np.zeros(xx.shape)
    below = xx < problem.D2
    if below.any():
        out[below] = problem.risk.derivative(xx[below])
    return out


def tent_risk_gradient(
    problem: DistanceProblem, a: ArrayLike, b: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Partial derivatives ``(dc/da, dc/db) = ((C(m) - C(a))/h, (C(m) - C(b))/h)``.

    Both are ``<= 0``: raising either sample raises the tent and lowers its risk.
    """
    a_ = np.asarray(a, dtype=float)
    b_ = np.asarray(b, dtype=float)
    m = apex(problem, a_, b_)
    Cm = _cut_rate(problem, m)
    h = problem.h
    return (Cm - _cut_rate(problem, a_)) / h, (Cm - _cut_rate(problem, b_)) / h


def tent_risk_hessian(
    problem: DistanceProblem, a: ArrayLike, b: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Second derivatives ``(c_aa, c_bb, c_ab)`` of the tent risk (smooth part, below ``D2``).

    ``c_aa = (C'(m)/2 - C'(a))/h``, ``c_bb = (C'(m)/2 - C'(b))/h``, ``c_ab = C'(m)/(2h)``.
    """
    a_ = np.asarray(a, dtype=float)
    b_ = np.asarray(b, dtype=float)
    m = apex(problem, a_, b_)
    dm = risk_rate_derivative(problem, m)
    h = problem.h
    return (
        (0.5 * dm - risk_rate_derivative(problem, a_)) / h,
        (0.5 * dm - risk_rate_derivative(problem, b_)) / h,
        0.5 * dm / h,
    )


def path_knots(problem: DistanceProblem, x: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Knots of the tent path through the samples: the samples plus each interior apex.

    Parameters
    ----------
    problem : DistanceProblem
    x : (N+1,) array_like
        Sample values, metres, with ``|x_{k+1} - x_k| <= h*delta``.

    Returns
    -------
    knot_times, knot_values : (M,) ndarray
        Strictly increasing times (seconds) and the path's values there (metres). An apex is
        kept when both legs of its tent change ``D`` by more than ``5e-7`` relative;
        otherwise the piece is the chord, at (numerically) full rate.
    """
    xx = np.asarray(x, dtype=float)
    t = problem.times
    h = problem.h
    a, b = xx[:-1], xx[1:]
    m = apex(problem, a, b)
    ta = t[:-1] + (m - a) / h
    # Apex kept only where both legs rise by >= 5e-7 relative: their slopes, recomputed
    # from the rounded knot, then stay within h to ~5e-10 relative. Otherwise the piece is
    # the chord (|slope| <= h); the risk it adds is covered by the caller's re-evaluation.
    rel = 5e-7 * np.abs(m)  # relative to the distance itself: the same knots in any unit
    keep = (m - a > rel) & (m - b > rel) & (ta > t[:-1]) & (ta < t[1:])
    m = np.minimum(m, np.minimum(a + h * (ta - t[:-1]), b + h * (t[1:] - ta)))
    n = xx.size
    idx = np.flatnonzero(keep)
    times = np.empty(n + idx.size)
    values = np.empty(n + idx.size)
    shift = np.concatenate([[0], np.cumsum(keep)])
    times[np.arange(n) + shift] = t
    values[np.arange(n) + shift] = xx
    pos = idx + shift[idx] + 1
    times[pos] = ta[idx]
    values[pos] = m[idx]
    return times, values


def reachable_range(problem: DistanceProblem) -> tuple[FloatArray, FloatArray]:
    """Bounds ``lo_k <= x_k <= hi_k`` implied by ``x_0 = d0``, the rate bound and ``D1``.

    Returns
    -------
    lo, hi : (N+1,) ndarray
        ``max(D1, d0 - k*h*delta)`` and ``d0 + k*h*delta``, metres.
    """
    k = np.arange(problem.N + 1, dtype=float)
    r = rate_limit(problem)
    return np.maximum(problem.D1, problem.d0 - k * r), problem.d0 + k * r


def retreat_profile(problem: DistanceProblem) -> FloatArray:
    """Samples of the profile that opens at the full rate ``h`` from ``d0``: ``d0 + k*h*delta``.

    It is pointwise the highest admissible profile, so its risk is the smallest achievable:
    any budget below it is infeasible.
    """
    return problem.d0 + np.arange(problem.N + 1, dtype=float) * rate_limit(problem)


def repair(problem: DistanceProblem, x: FloatArray) -> FloatArray:
    """Make samples admissible: clip rates, clamp at ``D1``, then blend toward the retreat
    profile (bisection) until the exact tent risk meets the budget.

    Parameters
    ----------
    problem : DistanceProblem
    x : (N+1,) ndarray
        Samples, metres (``x[0]`` is replaced by ``d0``).

    Returns
    -------
    (N+1,) ndarray
        Admissible samples, metres, with ``total_risk <= eps`` (provided the retreat profile
        meets the budget).
    """
    r = rate_limit(problem)
    y = np.empty_like(x)
    y[0] = problem.d0
    steps = np.clip(np.diff(x), -r, r)
    y[1:] = problem.d0 + np.cumsum(steps)
    if float(np.min(y)) < problem.D1:
        for k in range(1, y.size):
            y[k] = max(problem.D1, y[k - 1] + steps[k - 1])
    if total_risk(problem, y) <= problem.eps:
        return y
    ret = retreat_profile(problem)
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if total_risk(problem, (1 - mid) * y + mid * ret) <= problem.eps:
            hi = mid
        else:
            lo = mid
    return (1 - hi) * y + hi * ret
