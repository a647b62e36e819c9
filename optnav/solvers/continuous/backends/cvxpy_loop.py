"""Convex-concave (minorise-maximise) loop on the reduced problem, in cvxpy.

The tent risk is a difference of convex functions for every non-increasing ``C``:
``c(a, b) = (2 G(m) - G(a) - G(b))/h`` with ``G`` concave (``G' = C >= 0``, ``G'' = C' <= 0``;
the cut-off at ``D2`` only adds a concave kink). Replacing the concave ``2 G(m)`` by its
tangent at the current samples gives a convex *majorant* of the risk; replacing a convex
``P`` by its tangent gives a *minorant* of the objective. Each iteration solves

    maximise   sum_k P'(x^_k) x_k
    subject to x_0 = d0, x_k >= D1, -h*delta <= x_{k+1} - x_k <= h*delta,
               sum_k [2 (G(m^_k) + C(m^_k)(m_k - m^_k)) - G(x_k) - G(x_{k+1})] / h <= eps,

whose solution is feasible for the true problem (majorant) and no worse than the current
point (minorant, tangent at a feasible point): the loop ascends monotonically. For
``C(d) = s/d``, ``-G(x) = -s*log(min(x, D2)/D1)`` is DCP (exponential cones), and the cut-off
at ``D2`` is handled exactly.
"""

from __future__ import annotations

import math
import time

import numpy as np

from optnav._types import FloatArray
from optnav.errors import InvalidParameterError, SolverError
from optnav.problem import DistanceProblem
from optnav.solvers.continuous.backends.ascent import Ascent
from optnav.solvers.continuous.backends.result import LocalResult
from optnav.solvers.continuous.reduction import apex, rate_limit

__all__ = ["ccp"]


#: The conic solvers' own time-limit options (seconds), as cvxpy passes them on.
_TIME_OPTION = {"CLARABEL": "time_limit", "SCS": "time_limit_secs"}


def _solve(prob: object, solver: str, deadline: float = math.inf) -> str:
    """Solve one cvxpy subproblem; its status, or a :class:`SolverError` when not solved.

    A finite ``deadline`` (``time.perf_counter()`` value) becomes the conic solver's own
    time limit, so that one subproblem cannot overrun it.
    """
    import cvxpy as cp

    assert isinstance(prob, cp.Problem)
    options: dict[str, float] = {}
    if math.isfinite(deadline) and solver in _TIME_OPTION:
        options[_TIME_OPTION[solver]] = max(1e-3, deadline - time.perf_counter())
    try:
        prob.solve(solver=solver, ignore_dpp=True, **options)
    except cp.error.SolverError as exc:
        raise SolverError(solver.lower(), "solver-error", str(exc)) from exc
    status = str(prob.status)
    if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise SolverError(solver.lower(), status, "convex-concave subproblem not solved")
    return status


def ccp(
    problem: DistanceProblem,
    x0: FloatArray,
    *,
    tol: float = 1e-9,
    max_iterations: int = 100,
    solver: str = "CLARABEL",
    deadline: float = math.inf,
) -> LocalResult:
    """Run the convex-concave loop from a feasible profile.

    Parameters
    ----------
    problem : DistanceProblem
        Its risk model must expose a ``reciprocal_scale`` ``s`` (``C(d) = s/d`` below
        ``D2``), which makes ``-G`` expressible in cvxpy; other risk models: use the Newton
        backend.
    x0 : (N+1,) ndarray
        Samples of a feasible profile (e.g. the best discrete plan), metres.
    tol : float
        Stop when an iteration improves ``sum P`` by less than ``tol`` relative.
    max_iterations : int
    solver : str
        cvxpy solver name (``"CLARABEL"``, ``"SCS"``, ...).
    deadline : float
        ``time.perf_counter()`` deadline.

    Returns
    -------
    LocalResult
        The last accepted (admissible) iterate, its value and the last subproblem's
        multiplier; ``values`` and ``statuses`` per iteration; ``message`` headed
        ``"cvxpy-<solver>:"``.

    Raises
    ------
    SolverError
        If a subproblem fails (status reported).
    """
    import cvxpy as cp

    p = problem
    s = p.risk.reciprocal_scale
    if s is None:
        raise InvalidParameterError(
            "backend", "cvxpy", "needs a risk model of the form s/d (use backend='newton')"
        )
    h, r, N = p.h, rate_limit(p), p.N
    ascent = Ascent(p, x0)
    statuses: list[str] = []
    w = np.full(N + 1, 2.0)
    w[0] = w[-1] = 1.0
    x = cp.Variable(N + 1)
    base = [x[0] == p.d0, x >= p.D1, cp.diff(x) <= r, cp.diff(x) >= -r]
    negG = -s * cp.log(cp.minimum(x, p.D2))  # -G(x) up to the constant s*log(D1)
    its = 0
    for _ in range(max_iterations):
        its += 1
        m_hat = apex(p, ascent.x[:-1], ascent.x[1:])
        mc = np.minimum(m_hat, p.D2)
        Cm = p.risk_rate(m_hat)
        # 2 G(m^) + 2 C(m^) (m - m^), with G(x) = s log(min(x, D2)) (same constant dropped)
        lin_const = float(np.sum(2.0 * s * np.log(mc) - 2.0 * Cm * m_hat))
        m_expr = 0.5 * (x[:-1] + x[1:] + r)
        risk_major = (lin_const + 2.0 * (Cm @ m_expr) + w @ negG) / h
        grad = p.reception.derivative(ascent.x)
        prob = cp.Problem(cp.Maximize(grad @ x), [*base, risk_major <= p.eps])
        try:
            status = _solve(prob, solver, deadline)
        except SolverError:
            if time.perf_counter() > deadline:
                break  # the solver's time limit: keep the best admissible iterate
            raise
        statuses.append(status)
        x_new = np.asarray(x.value, dtype=float)
        dual = prob.constraints[-1].dual_value
        lam_new = float(np.asarray(dual).item()) if dual is not None else math.nan
        if (ascent.offer(x_new, lam_new, tol, solved=status == cp.OPTIMAL)
                or time.perf_counter() > deadline):
            break
    return ascent.result(f"cvxpy-{solver.lower()}", its, statuses)


