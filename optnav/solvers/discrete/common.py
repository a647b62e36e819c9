"""Pieces shared by the discrete solvers: argument checks, the rate grid, and plan assembly."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from optnav._validate import integer
from optnav.errors import VerificationError
from optnav.evaluate import FEASIBILITY_RTOL, evaluate_rates, value_rounding
from optnav.plan import Plan, Status
from optnav.problem import DistanceProblem

#: Solvers accept ``D >= D1 * (1 - DISTANCE_SLACK)``: the evaluator's own relative tolerance
#: (it was 1e-10, so a level 5e-11 below ``D1`` passed the solver and failed the evaluator);
#: the evaluator adds a few ulp of the distances (:func:`optnav.evaluate.distance_floor`),
#: which covers the different rounding of the solvers' level arithmetic.
DISTANCE_SLACK = FEASIBILITY_RTOL
#: Solvers accept ``risk <= eps * (1 + RISK_SLACK)``: the evaluator's own tolerance
#: (:data:`optnav.evaluate.FEASIBILITY_RTOL`), so that no solver has one of its own.
RISK_SLACK = FEASIBILITY_RTOL
#: Relative width of the band around ``eps * (1 + RISK_SLACK)`` inside which a solver's own
#: risk sum (other rounding than the evaluator's) does not decide: the evaluator does
#: (:func:`evaluator_accepts`). Sums of ``N_e`` rounded piece risks differ by far less.
BOUNDARY_RTOL = 1e-9


def risk_threshold(problem: DistanceProblem) -> float:
    """``eps * (1 + RISK_SLACK)``: the largest risk the evaluator accepts."""
    return problem.eps * (1 + RISK_SLACK)


def evaluator_accepts(problem: DistanceProblem, rates: NDArray[np.float64]) -> bool:
    """Whether the independent evaluator finds the rate profile ``rates`` (N_e,) feasible.

    The discrete solvers call it for the candidates whose own risk lies within
    :data:`BOUNDARY_RTOL` of :func:`risk_threshold`, so that brute and exact accept exactly the
    plans the evaluator accepts (their own sums round differently).
    """
    return bool(evaluate_rates(problem, rates).feasible)


def check_class(n_e: Any, N_e: Any) -> tuple[int, int]:
    """Validate the discrete class ``(n_e, N_e)`` (eqs. 11-12): positive integers."""
    return integer("n_e", n_e, lo=1), integer("N_e", N_e, lo=1)


def rate_grid(problem: DistanceProblem, n_e: int) -> NDArray[np.float64]:
    """The ``2*n_e + 1`` admissible rates ``j*h/n_e``, ``j = -n_e..n_e`` (eq. 12), m/s."""
    return np.arange(-n_e, n_e + 1, dtype=np.float64) * (problem.h / n_e)


def sample_layout(problem: DistanceProblem, N_e: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """For each sample time, the rate interval it lies in and its offset into it (seconds).

    The sample at an interval boundary belongs to the interval that starts there; the last
    sample (``t = T``) belongs to the last interval.
    """
    k = np.arange(problem.N + 1)
    seg = np.minimum((k * N_e) // problem.N, N_e - 1)
    offset = problem.times - seg * (problem.T / N_e)
    return seg.astype(np.int64), offset


def plan_from_rates(
    problem: DistanceProblem,
    rates: NDArray[np.float64],
    *,
    method: str,
    n_e: int,
    N_e: int,
    seconds: float,
    claimed_value: float,
    status: Status = Status.OPTIMAL,
    upper_bound: float | None = None,
    iterations: int = 0,
    message: str = "",
    info: dict[str, Any] | None = None,
) -> Plan:
    """Assemble a :class:`Plan` from a solver's rates, re-evaluated independently and verified.

    Raises
    ------
    VerificationError
        If the evaluator's value differs from the solver's own by more than 1e-9 relative, or
        the profile violates a constraint.
    """
    ev = evaluate_rates(problem, rates)
    times = np.linspace(0.0, problem.T, N_e + 1)
    knots = problem.d0 + np.concatenate([[0.0], np.cumsum(rates * (problem.T / N_e))])
    # beyond 1e-9 relative, the value is known only to the rounding of the samples (which is
    # many digits near D1 after an excursion of h*T >> D1): docs/guide/numerics.md
    rounding = value_rounding(problem, ev.distance, float(np.max(np.abs(knots))), N_e + 1)
    if not math.isclose(ev.value, claimed_value, rel_tol=1e-9, abs_tol=max(1e-12, rounding)):
        raise VerificationError(
            f"{method}: solver value {claimed_value!r} disagrees with the evaluator's {ev.value!r}"
        )
    plan = Plan(
        problem=problem,
        method=method,
        status=status,
        value=ev.value,
        risk=ev.risk,
        seconds=seconds,
        distance=ev.distance,
        knot_times=times,
        knot_values=knots,
        rates=np.asarray(rates, dtype=float),
        n_e=n_e,
        N_e=N_e,
        upper_bound=ev.value if upper_bound is None else max(float(upper_bound), ev.value),
        iterations=iterations,
        message=message,
        info=dict(info or {}),
    )
    plan.verify()
    return plan
