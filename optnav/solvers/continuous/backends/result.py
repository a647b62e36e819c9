"""The one result type of the local solvers of the reduced continuous problem."""

from __future__ import annotations

import dataclasses
import math

from optnav._types import FloatArray

__all__ = ["LocalResult"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class LocalResult:
    """Outcome of one local backend (Newton, the cvxpy or the direct Clarabel loop).

    Modelled on :class:`scipy.optimize.OptimizeResult` (``x``, ``fun``, ``nit``, ``success``,
    ``status``, ``message``), with the fields of the budget-constrained problem added.

    Attributes
    ----------
    x : (N+1,) ndarray
        Samples of the returned profile, metres (``x[0] = d0``); admissible up to the
        solver's tolerances (the caller repairs and verifies it).
    fun : float
        Objective ``sum_k P(x_k)`` (dimensionless reception probabilities summed).
    lam : float
        Multiplier of the risk budget, units of ``P`` per unit of risk; ``nan`` when the
        backend produced none.
    nit : int
        Iterations: Newton steps in total, or convex-concave subproblems solved.
    success : bool
        The backend's own stopping test was met (not stopped by a limit).
    status : str
        ``"converged"`` or ``"stopped"``.
    message : str
        One line naming the backend, its status and its last detail, e.g.
        ``"newton:converged (14 multipliers)"``; it is what the plan reports.
    risk : float
        Exact tent risk ``sum_k c(x_k, x_{k+1})`` of ``x`` when the backend computed it
        (Newton), ``nan`` otherwise.
    lam_steps : int
        Newton only: multiplier values tried (Lagrangian maximisations).
    values : tuple of float
        Convex-concave loops only: ``sum P`` after each accepted iteration (non-decreasing).
    statuses : tuple of str
        Convex-concave loops only: the conic solver's status of each subproblem.
    """

    x: FloatArray
    fun: float
    lam: float
    nit: int
    success: bool
    status: str
    message: str
    risk: float = math.nan
    lam_steps: int = 0
    values: tuple[float, ...] = ()
    statuses: tuple[str, ...] = ()
