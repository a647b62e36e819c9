"""Solvers for the paper's discrete class of piecewise-constant rate profiles (section 4).

``e(t)`` is constant on ``N_e`` equal intervals with values ``j*h/n_e``, ``|j| <= n_e``
(eqs. 11-13). Two methods return the same optimum: ``"brute"``, the paper's complete search
of all ``(2 n_e + 1) ** N_e`` profiles, and ``"exact"``, which proves optimality without it.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from optnav.errors import InvalidParameterError
from optnav.plan import Plan
from optnav.problem import DistanceProblem
from optnav.solvers.discrete.common import check_class
from optnav.solvers.discrete.enumerate import solve_brute
from optnav.solvers.discrete.exact import solve_exact
from optnav.solvers.registry import register_method

__all__ = ["DISCRETE_METHODS", "solve_discrete"]

#: Discrete methods: name -> solver(problem, n_e, N_e, **options) -> Plan.
DISCRETE_METHODS: dict[str, Callable[..., Plan]] = {"brute": solve_brute, "exact": solve_exact}


def solve_discrete(
    problem: DistanceProblem,
    n_e: int = 5,
    N_e: int = 5,
    method: str = "exact",
    **options: Any,
) -> Plan:
    """Best profile in the class of piecewise-constant rates (eqs. 11-14 of the paper).

    Parameters
    ----------
    problem : DistanceProblem
    n_e : int, default 5
        Rate resolution: ``e`` takes the ``2*n_e + 1`` values ``j*h/n_e``.
    N_e : int, default 5
        Number of equal intervals ``T/N_e`` on which ``e`` is constant.
    method : {"exact", "brute"}
        ``"brute"``: complete search; ``"exact"``: the same optimum without complete search.
    **options
        Method options, e.g. ``max_candidates`` (brute's refusal threshold, default 1e8),
        ``time_limit`` (both methods: seconds, set-up included, before returning the best plan
        so far as bracketed, or raising :class:`~optnav.errors.TimeLimitError` without one),
        ``max_labels`` (exact), ``progress``.

    Returns
    -------
    Plan
        With ``rates`` (N_e,), ``distance`` (N+1,), status ``"optimal"`` (or ``"bracketed"``
        with a rigorous ``upper_bound`` when a limit stops the search: ``inf`` when no bound is
        known yet, e.g. after a partial complete search).

    Raises
    ------
    InvalidParameterError
        For invalid ``n_e``, ``N_e`` or ``method``.
    ProblemTooLargeError
        When ``brute`` would enumerate more than ``max_candidates`` profiles.
    TimeLimitError
        When ``time_limit`` passes before any feasible profile is known.
    InfeasibleError
        When no profile of the class meets the budget; ``min_risk`` says which budget would.
    """
    if not isinstance(problem, DistanceProblem):
        raise InvalidParameterError("problem", problem, "must be a DistanceProblem")
    problem.check_scale()  # ScaleError before any work
    n_e, N_e = check_class(n_e, N_e)
    solver = DISCRETE_METHODS.get(method) if isinstance(method, str) else None
    if solver is None:
        raise InvalidParameterError("method", method, f"must be one of {sorted(DISCRETE_METHODS)}")
    accepted = list(inspect.signature(solver).parameters)[3:]
    for key in options:
        if key not in accepted:
            raise InvalidParameterError(
                key, options[key], f"is not an option of method {method!r}", context=f"options: {accepted}"
            )
    return solver(problem, n_e, N_e, **options)


def _register(method: str, summary: str) -> None:
    """Register a discrete method in :data:`~optnav.solvers.registry.METHODS`."""
    def run(problem: DistanceProblem, n_e: int = 5, N_e: int = 5, **options: Any) -> Plan:
        return solve_discrete(problem, n_e, N_e, method=method, **options)

    run.__name__ = f"solve_{method}"
    run.__doc__ = f"``solve(problem, method={method!r}, n_e=..., N_e=...)``: {summary}."
    extra = tuple(list(inspect.signature(DISCRETE_METHODS[method]).parameters)[3:])
    register_method(method, "discrete", run, options=("n_e", "N_e", *extra), summary=summary,
                    verifies=True)  # plan_from_rates verifies


_register("brute", "the paper's complete enumeration of the (2 n_e + 1) ** N_e rate profiles")
_register("exact", "the discrete class's optimum by Lagrangian dual and label search, without enumeration")
