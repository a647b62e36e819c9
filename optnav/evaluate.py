"""Exact evaluation of a distance profile: the independent checker every plan passes.

A profile is piecewise linear in time (knots ``(t_i, D_i)``). Its value is the sum of
``P`` at the ``N + 1`` sample times; its risk is the integral of the cut-off risk rate
``C(D(t))`` (zero at ``D >= D2``), taken exactly piece by piece: on a linear piece from ``a``
to ``b`` lasting ``tau`` seconds,

    integral_0^tau C(D(t)) dt = tau / (b - a) * integral_{min(a,b)}^{min(max(a,b), D2)} C(x) dx

(``tau * C(a)`` when ``a = b``), with the model's closed-form integral where it has one.

Nothing here is shared with the solvers' search code: they build profiles their own way and
this module recomputes every number from the returned knots.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from optnav._types import FloatArray
from optnav.errors import InvalidParameterError
from optnav.problem import DistanceProblem

__all__ = [
    "FEASIBILITY_RTOL",
    "RATE_RTOL",
    "Evaluation",
    "distance_floor",
    "evaluate_path",
    "evaluate_rates",
    "piece_risk",
    "rate_allowance",
    "rates_to_knots",
    "value_rounding",
]


#: Relative tolerance on ``risk <= eps`` and ``D >= D1`` shared by all solvers and the
#: evaluator, so that every method agrees on which profiles are feasible; it is the
#: documented feasibility tolerance of every returned plan (docs/continuous.md).
FEASIBILITY_RTOL = 1e-12
#: Relative tolerance on ``|dD/dt| <= h``: slopes of knots are differences of rounded knot
#: values over short rounded durations (a tent apex may lie 5e-7 relative from a sample), so
#: their rounding error reaches ~1e-10 relative on an exact-rate path; 1e-9 covers it.
RATE_RTOL = 1e-9
#: Rounding allowance of the rate check, in units in the last place (ulp): a piece's change
#: ``|D_{i+1} - D_i|`` may exceed ``h * dt_i`` by ``RATE_ULPS`` ulp of the largest ``|D|`` of the
#: path (the knots themselves are rounded to that spacing) plus ``h`` times ``RATE_ULPS`` ulp of
#: ``T`` (the knot times are rounded too). See :func:`rate_allowance`.
RATE_ULPS = 4.0

_GL_SHORT = np.polynomial.legendre.leggauss(12)


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """Exact numbers of one profile.

    Attributes
    ----------
    value : float
        ``sum_k P(D(t_k))`` over the ``N + 1`` samples (expected messages received per unit
        transmit probability).
    risk : float
        Exact ``integral_0^T C(D(t)) dt`` with the ``D2`` cut-off.
    min_distance : float
        ``min_t D(t)``, metres.
    max_abs_rate : float
        ``max_t |dD/dt|``, m/s.
    distance : (N+1,) ndarray
        ``D`` at the sample times, metres.
    feasible : bool
        All constraints hold (within ``FEASIBILITY_RTOL``).
    violations : tuple of str
        Human-readable list of violated constraints (empty when feasible).
    """

    value: float
    risk: float
    min_distance: float
    max_abs_rate: float
    distance: FloatArray
    feasible: bool
    violations: tuple[str, ...]


def rate_allowance(problem: DistanceProblem, knot_values: ArrayLike, durations: ArrayLike) -> FloatArray:
    """Largest change of ``D`` each piece may show and still pass the rate check (metres).

    The rule, scale-free in distance and in time::

        |D_{i+1} - D_i| <= h * dt_i * (1 + RATE_RTOL)
                           + RATE_ULPS * ulp(max_i |D_i|) + h * RATE_ULPS * ulp(T)

    ``ulp(x)`` is the spacing of doubles at ``x`` (``numpy.spacing``, about ``2.2e-16 * x``).
    The two ulp terms are what rounding the knot values and the knot times to doubles can add
    to an exact-rate path; without them a path at ``D ~ 1e9`` with ``h * dt ~ 1e-3`` would fail
    its own check. Solvers refuse problems whose rate step ``h * delta`` is below
    :data:`optnav.problem.MIN_RATE_STEP_ULPS` ulp of the distances
    (:meth:`~optnav.problem.DistanceProblem.check_scale`), so the allowance never exceeds
    ``RATE_ULPS / MIN_RATE_STEP_ULPS`` (4e-4) of a sample-to-sample step of a solved problem.

    Parameters
    ----------
    problem : DistanceProblem
    knot_values : (M,) array_like
        ``D`` at the knots, metres.
    durations : (M-1,) array_like
        Length of each piece, seconds.

    Returns
    -------
    (M-1,) ndarray
        The allowed ``|D_{i+1} - D_i|`` of each piece, metres.
    """
    v = np.asarray(knot_values, dtype=float)
    dt = np.asarray(durations, dtype=float)
    scale = float(np.max(np.abs(v))) if v.size else 0.0
    slack = RATE_ULPS * (float(np.spacing(scale)) + problem.h * float(np.spacing(problem.T)))
    return np.asarray(problem.h * dt * (1.0 + RATE_RTOL) + slack, dtype=float)


def distance_floor(problem: DistanceProblem, knot_values: ArrayLike) -> float:
    """Smallest ``min D`` of a path that passes the ``D >= D1`` check (metres).

    ``D1 * (1 - FEASIBILITY_RTOL) - RATE_ULPS * ulp(max_i |D_i|)``: the relative tolerance of
    every constraint, less the rounding of the knots themselves (a solver's level
    ``d0 + j*step`` and the evaluator's ``d0 + sum(e*tau)`` differ by about one ulp of the
    largest distance, which near ``D1`` can exceed ``1e-12 * D1`` when ``d0 >> D1``).
    """
    v = np.asarray(knot_values, dtype=float)
    scale = float(np.max(np.abs(v))) if v.size else 0.0
    return problem.D1 * (1 - FEASIBILITY_RTOL) - RATE_ULPS * float(np.spacing(scale))


def value_rounding(problem: DistanceProblem, distance: ArrayLike, knot_scale: float,
                   terms: int) -> float:
    """How much ``sum_k P(D_k)`` can move when each sample moves by its rounding.

    Two computations of the same path (a solver's level arithmetic ``d0 + j*step`` and the
    evaluator's ``d0 + sum(e*tau)``) give samples that differ by up to ``terms`` ulp of the
    largest knot ``knot_scale``. Near ``D1`` after an excursion far above it (``h*T >> D1``)
    that is many digits of the sample, and ``P`` may be steep there. The bound is
    ``sum_k |P'(D_k)| * terms * ulp(knot_scale)``.

    Parameters
    ----------
    problem : DistanceProblem
    distance : (N+1,) array_like
        Samples, metres.
    knot_scale : float
        Largest ``|D|`` of the knots, metres.
    terms : int
        Number of rounded terms summed to form a knot (``N_e + 1`` for a discrete profile).

    Returns
    -------
    float
        Units of the value (expected messages).
    """
    d = np.asarray(distance, dtype=float)
    slope = np.abs(np.asarray(problem.reception.derivative(d), dtype=float))
    slope = np.where(np.isfinite(slope), slope, 0.0)
    return float(np.sum(slope)) * terms * float(np.spacing(abs(knot_scale)))


def piece_risk(problem: DistanceProblem, a: ArrayLike, b: ArrayLike, duration: ArrayLike) -> FloatArray:
    """Exact risk integral of linear pieces of ``D(t)``.

    Parameters
    ----------
    problem : DistanceProblem
    a, b : array_like
        Distance at the start and at the end of each piece, metres (broadcast together).
    duration : array_like
        Length of each piece, seconds.

    Returns
    -------
    ndarray
        Risk of each piece (broadcast shape).
    """
    a_, b_, tau = np.broadcast_arrays(
        np.asarray(a, dtype=float), np.asarray(b, dtype=float), np.asarray(duration, dtype=float)
    )
    lo = np.minimum(a_, b_)
    hi = np.maximum(a_, b_)
    top = np.minimum(hi, problem.D2)
    out = np.zeros(lo.shape)
    active = lo < problem.D2
    if not active.any():
        return out
    lo_a, hi_a, top_a, tau_a = lo[active], hi[active], top[active], tau[active]
    width = hi_a - lo_a
    # thresholds relative to the distances themselves: the same in metres as in millimetres
    flat = width <= 1e-13 * np.abs(lo_a)
    res = np.empty(lo_a.shape)
    model = problem.risk
    if flat.any():
        res[flat] = tau_a[flat] * model(0.5 * (lo_a[flat] + hi_a[flat]))
    slope = ~flat
    if slope.any():
        l_, t_, w_ = lo_a[slope], top_a[slope], width[slope]
        if model.exact_integral:
            integ = model.integral(l_, t_)
        else:
            integ = np.empty(l_.shape)
            short = (t_ - l_) <= 1e-3 * np.abs(l_)
            if (~short).any():
                integ[~short] = model.integral(l_[~short], t_[~short])
            if short.any():
                integ[short] = _short_integral(model, l_[short], t_[short])
        res[slope] = tau_a[slope] / w_ * integ
    out[active] = res
    return out


def _short_integral(model: Any, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """``integral_lo^hi C`` on short intervals (n,) by 12-point Gauss-Legendre, split at the
    model's declared breakpoints inside them (so a kink or jump there is integrated exactly
    to the rule's accuracy on each smooth side)."""
    nodes, weights = _GL_SHORT
    breaks = np.asarray([b for b in model.breakpoints()], dtype=float)
    inside = (breaks[None, :] > lo[:, None]) & (breaks[None, :] < hi[:, None]) if breaks.size else None
    if inside is None or not inside.any():
        half = 0.5 * (hi - lo)
        pts = lo[:, None] + half[:, None] * (nodes + 1.0)
        return np.asarray(half * np.sum(weights * model(pts), axis=1), dtype=float)
    # cut points per interval: lo, the breakpoints clipped into [lo, hi], hi (sorted)
    cuts = np.concatenate([lo[:, None], np.clip(breaks[None, :], lo[:, None], hi[:, None]),
                           hi[:, None]], axis=1)
    a, b = cuts[:, :-1], cuts[:, 1:]
    half = 0.5 * (b - a)
    pts = a[..., None] + half[..., None] * (nodes + 1.0)
    return np.asarray(np.sum(half * np.sum(weights * model(pts), axis=-1), axis=1), dtype=float)


def rates_to_knots(problem: DistanceProblem, rates: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Knots of the profile ``D(t) = d0 + integral e`` for ``e`` constant on ``N_e`` equal intervals.

    Parameters
    ----------
    problem : DistanceProblem
    rates : (N_e,) array_like
        Rate on each interval, m/s.

    Returns
    -------
    times : (N_e+1,) ndarray
        Interval boundaries ``i*T/N_e``, seconds.
    values : (N_e+1,) ndarray
        ``D`` at the boundaries, metres.
    """
    try:
        e = np.asarray(rates, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError("rates", rates, "must be an array of numbers (m/s)") from exc
    if e.ndim != 1 or e.size < 1:
        raise InvalidParameterError("rates", rates, "must be a non-empty 1-D array of rates (m/s)")
    if not np.all(np.isfinite(e)):
        raise InvalidParameterError("rates", rates, "must be finite")
    n_e = e.size
    times = np.linspace(0.0, problem.T, n_e + 1)
    values = problem.d0 + np.concatenate([[0.0], np.cumsum(e * (problem.T / n_e))])
    return times, values


def evaluate_path(
    problem: DistanceProblem, knot_times: ArrayLike, knot_values: ArrayLike
) -> Evaluation:
    """Evaluate the piecewise-linear profile through the given knots exactly.

    Parameters
    ----------
    problem : DistanceProblem
    knot_times : (M,) array_like
        Strictly increasing, from 0 to ``T``, seconds.
    knot_values : (M,) array_like
        ``D`` at the knots, metres.

    Returns
    -------
    Evaluation

    Notes
    -----
    The path is feasible when, with ``ulp(x) = numpy.spacing(x)`` and ``M = max_i |D_i|``:

    - ``|D_0 - d0| <= 1e-9 * d0``;
    - ``min_i D_i >= D1 * (1 - FEASIBILITY_RTOL) - RATE_ULPS * ulp(M)`` (:func:`distance_floor`);
    - every piece has ``|D_{i+1} - D_i| <= h * dt_i * (1 + RATE_RTOL) + RATE_ULPS * ulp(M)
      + h * RATE_ULPS * ulp(T)`` (:func:`rate_allowance`);
    - ``risk <= eps * (1 + FEASIBILITY_RTOL)``;
    - the problem's ``rate_bound``, if any, admits every piece's slope less the ulp terms
      above (divided by ``dt_i``).

    Every tolerance is relative to the problem's own scales, so the verdict is the same in
    any units (docs/guide/numerics.md).
    """
    try:
        t = np.asarray(knot_times, dtype=float)
        v = np.asarray(knot_values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidParameterError("knot_values", knot_values, "must be arrays of numbers") from exc
    if t.ndim != 1 or v.shape != t.shape or t.size < 2:
        raise InvalidParameterError(
            "knot_times", t.shape, "must be a 1-D array of at least 2 times matching knot_values"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
        raise InvalidParameterError("knot_values", v, "must be finite")
    dt = np.diff(t)
    if np.any(dt <= 0) or abs(t[0]) > 1e-12 * problem.T or abs(t[-1] - problem.T) > 1e-9 * problem.T:
        raise InvalidParameterError(
            "knot_times", t, "must increase strictly from 0 to T", context=f"T={problem.T!r}"
        )
    samples = np.interp(problem.times, t, v)
    value = float(np.sum(problem.reception(samples)))
    risk = float(np.sum(piece_risk(problem, v[:-1], v[1:], dt)))
    steps = np.diff(v)
    slopes = steps / dt
    max_rate = float(np.max(np.abs(slopes)))
    min_d = float(np.min(v))
    tol = FEASIBILITY_RTOL
    violations: list[str] = []
    if abs(v[0] - problem.d0) > 1e-9 * problem.d0:
        violations.append(f"D(0)={v[0]:.12g} differs from d0={problem.d0:.12g}")
    if min_d < distance_floor(problem, v):
        violations.append(f"min D={min_d:.12g} < D1={problem.D1:.12g}")
    allowance = rate_allowance(problem, v, dt)
    excess = np.abs(steps) - allowance
    if np.any(excess > 0):
        i = int(np.argmax(excess))
        violations.append(
            f"max |dD/dt|={max_rate:.12g} > h={problem.h:.12g} (piece {i}: |dD|={abs(steps[i]):.12g} "
            f"over {dt[i]:.12g} s)"
        )
    if risk > problem.eps * (1 + tol):
        violations.append(f"risk={risk:.12g} > eps={problem.eps:.12g}")
    if problem.rate_bound is not None:
        # the bound sees each slope less the knots' rounding (the ulp part of the allowance)
        rounding = allowance - problem.h * dt * (1.0 + RATE_RTOL)
        netted = np.sign(slopes) * np.maximum(np.abs(steps) - rounding, 0.0) / dt
        ok = np.asarray(problem.rate_bound.admissible(v[:-1], v[1:], netted), dtype=bool)
        if not ok.all():
            i = int(np.argmin(ok))
            violations.append(
                f"rate {slopes[i]:.6g} m/s on piece {i} exceeds the distance-dependent rate bound"
            )
    return Evaluation(
        value=value,
        risk=risk,
        min_distance=min_d,
        max_abs_rate=max_rate,
        distance=samples,
        feasible=not violations,
        violations=tuple(violations),
    )


def evaluate_rates(problem: DistanceProblem, rates: ArrayLike) -> Evaluation:
    """Evaluate the profile of a piecewise-constant rate ``e`` on ``N_e`` equal intervals.

    Parameters
    ----------
    problem : DistanceProblem
    rates : (N_e,) array_like
        Rate on each interval, m/s (eqs. 11-13 of the paper).

    Returns
    -------
    Evaluation

    Examples
    --------
    >>> import optnav
    >>> ev = optnav.evaluate_rates(optnav.paper_problem(), [0.3, 0.3, -0.24, -0.24, -0.18])
    >>> round(ev.value, 10), ev.feasible
    (0.9484233723, True)
    """
    times, values = rates_to_knots(problem, rates)
    return evaluate_path(problem, times, values)
