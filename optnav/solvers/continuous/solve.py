"""The public entry point :func:`solve_continuous`: orchestration only.

Argument checks, the closed-form cases, the local solve with its fallbacks
(:mod:`~optnav.solvers.continuous.backends`), the certificate
(:func:`~optnav.solvers.continuous.certificate.certify`) and the verified plan.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from optnav._types import FloatArray
from optnav._validate import integer, real, time_limit_seconds
from optnav.errors import InfeasibleError, InvalidParameterError, OptnavError, SolverError
from optnav.evaluate import FEASIBILITY_RTOL, evaluate_path
from optnav.plan import Plan, Status
from optnav.problem import DistanceProblem
from optnav.solvers import registry
from optnav.solvers._deadline import Deadline, DeadlineReached, within
from optnav.solvers.continuous.backends.result import LocalResult
from optnav.solvers.continuous.backends.warm import (
    estimate_multiplier,
    pull_to_budget,
    shift_start,
    solve_warm,
)
from optnav.solvers.continuous.certificate import certify
from optnav.solvers.continuous.certificate.band import HAVE_NUMBA as HAVE_BAND
from optnav.solvers.continuous.certificate.band import dp_start
from optnav.solvers.continuous.certificate.least_risk import least_risk_bound, least_risk_profile
from optnav.solvers.continuous.reduction import (
    path_knots,
    rate_limit,
    repair,
    retreat_profile,
    tent_risk_gradient,
    total_risk,
)

__all__ = ["BACKENDS", "solve_continuous"]

#: The repair of :func:`~optnav.solvers.continuous.reduction.repair` under its former name
#: (``benchmarks/continuous.py`` imports it from here).
_repair = repair


def _newton(problem: DistanceProblem, start: FloatArray | None, tol: float,
            max_iterations: int, deadline: float,
            max_newton_steps: int | None = None) -> LocalResult:
    """The Newton backend: ``max_iterations`` bounds the multiplier values (at least 20),
    ``max_newton_steps`` the Newton steps (``SolverError`` ``"step-limit"`` past them)."""
    from optnav.solvers.continuous.backends.newton import solve_budget

    return solve_budget(problem, start=start, tol=tol, deadline=deadline,
                        max_lam_steps=max(20, max_iterations),
                        max_newton_steps=max_newton_steps)


def _cvxpy(solver: str) -> Callable[..., LocalResult]:
    """The cvxpy backend with the conic ``solver`` (from the retreat profile if no start)."""

    def run(problem: DistanceProblem, start: FloatArray | None, tol: float,
            max_iterations: int, deadline: float) -> LocalResult:
        from optnav.solvers.continuous.backends.cvxpy_loop import ccp

        x0 = retreat_profile(problem) if start is None else start
        return ccp(problem, x0, tol=tol, max_iterations=max_iterations, solver=solver,
                   deadline=deadline)

    return run


def _clarabel(problem: DistanceProblem, start: FloatArray | None, tol: float,
              max_iterations: int, deadline: float) -> LocalResult:
    """The direct Clarabel backend (from the retreat profile if no start)."""
    from optnav.solvers.continuous.backends.clarabel_loop import ccp_clarabel

    x0 = retreat_profile(problem) if start is None else start
    return ccp_clarabel(problem, x0, tol=tol, max_iterations=max_iterations, deadline=deadline)


#: Backends: name -> runner(problem, start, tol, max_iterations, deadline) -> LocalResult;
#: ``start`` is (N+1,) samples or ``None``, ``deadline`` a ``time.perf_counter()`` value.
BACKENDS: dict[str, Callable[..., LocalResult]] = {
    "newton": _newton,
    "clarabel": _clarabel,
    "cvxpy": _cvxpy("CLARABEL"),
    "cvxpy-scs": _cvxpy("SCS"),
}
#: Seconds left below which a fallback needing a first import of cvxpy is not started (the
#: import takes 1.3 s on an idle machine, up to 4 s under load; a deadline cannot interrupt it).
_CVXPY_IMPORT_SECONDS = 4.0
#: Fallback order after a backend fails.
_FALLBACK = {"newton": ["clarabel", "cvxpy-scs"], "clarabel": ["cvxpy", "cvxpy-scs", "newton"],
             "cvxpy": ["cvxpy-scs", "newton"], "cvxpy-scs": ["newton"]}


def _auto_backend(problem: DistanceProblem) -> str:
    """Newton, unless profiles can reach ``D2`` with a risk ``s/d`` (then the exact DC split)."""
    reaches_D2 = problem.d_max + rate_limit(problem) >= problem.D2
    if reaches_D2 and problem.risk.reciprocal_scale is not None:
        return "clarabel"  # the exact DC split handles the jump of C at D2
    return "newton"


def _as_samples(problem: DistanceProblem, start: Any) -> tuple[FloatArray | None, float]:
    """The ``start`` option as samples (N+1,), metres, or ``None``, and its multiplier.

    The samples are checked for shape and finiteness only: a start from a neighbouring
    window (another ``d0`` or ``eps``) is moved onto this one later (shift and repair). The
    multiplier is the plan's ``info["multiplier"]`` when ``start`` is a Plan (``nan`` if it
    has none, or for plain samples).
    """
    if start is None:
        return None, math.nan
    lam = math.nan
    if isinstance(start, Plan):
        x = np.asarray(start.distance, dtype=float)
        lam_info = start.info.get("multiplier") if isinstance(start.info, dict) else None
        if isinstance(lam_info, (int, float)) and math.isfinite(lam_info) and lam_info > 0:
            lam = float(lam_info)
    else:
        try:
            x = np.asarray(start, dtype=float)
        except (TypeError, ValueError):
            raise InvalidParameterError(
                "start", start, f"must be a Plan or {problem.N + 1} finite samples") from None
    if x.shape != (problem.N + 1,) or not np.all(np.isfinite(x)):
        raise InvalidParameterError("start", start, f"must be a Plan or {problem.N + 1} finite samples")
    return x, lam


def _admissible_start(problem: DistanceProblem, x: FloatArray, info: dict[str, Any]) -> FloatArray:
    """``x`` (N+1,) itself when admissible, else shifted to ``d0`` and repaired (noted in
    ``info["start"]``)."""
    ev = evaluate_path(problem, *path_knots(problem, x))
    if ev.feasible:
        return x
    info["start"] = "given start shifted to d0 and repaired: " + "; ".join(ev.violations)
    return repair(problem, shift_start(problem, x))


def _warm_route(p: DistanceProblem, x: FloatArray, lam: float, inner_tol: float,
                deadline: float, info: dict[str, Any]) -> tuple[FloatArray, float, int] | None:
    """Primal-dual Newton from a nearby plan (:func:`solve_warm`): admissible samples
    (N+1,), the multiplier and the Newton steps; ``None`` when it did not converge."""
    x0 = shift_start(p, x)
    if not (math.isfinite(lam) and lam > 0):
        lam = estimate_multiplier(p, x0)
        if not (math.isfinite(lam) and lam > 0):
            info["warm"] = "no multiplier estimate"
            return None
    res = solve_warm(p, x0, lam, tol=inner_tol, deadline=deadline)
    info["warm"] = res.message
    if not res.success:
        return None
    ret = retreat_profile(p)
    # a relative margin of 1e-10 below eps (worth ~1e-10 of the value) so that the plan's
    # knots, where tiny tents become chords, stay within the evaluator's tolerance 1e-12
    y = pull_to_budget(p, res.x, res.risk, ret, total_risk(p, ret), target=p.eps * (1 - 1e-10))
    if y is None:
        return None
    info["start"] = "warm start: the given plan shifted to d0"
    info["backends"].append({"backend": "warm-newton", "status": res.message})
    return y, res.lam, res.nit


def _discrete_start(problem: DistanceProblem, deadline: Deadline | None = None
                    ) -> tuple[FloatArray | None, str]:
    """Samples (N+1,) of the discrete (5, 5) optimum and a note (``None`` if it fails).

    Under a ``deadline`` the exact solver gets the time that remains as its own
    ``time_limit`` (a bracketed plan is still an admissible start; none when no time is
    left or it has no plan by then).
    """
    options: dict[str, Any] = {}
    if deadline is not None and not deadline.unlimited:
        left = deadline.remaining()
        if not left > 0:
            return None, "no discrete start (time limit)"
        options["time_limit"] = left
    try:
        plan = registry.solve(problem, method="exact", n_e=5, N_e=5, **options)
    except OptnavError as exc:
        return None, f"no discrete start ({type(exc).__name__})"
    return np.asarray(plan.distance, dtype=float), f"discrete exact (5,5) start {plan.value:.10g}"


def _fallback_start(problem: DistanceProblem, x_start: FloatArray | None,
                    deadline: Deadline | None = None) -> tuple[FloatArray, str]:
    """An admissible point of the reduced problem when no local backend succeeded."""
    candidates: list[tuple[FloatArray, str]] = []
    if x_start is not None:
        candidates.append((np.asarray(x_start, dtype=float), "the given start"))
    xd, note = _discrete_start(problem, deadline)
    if xd is not None:
        candidates.append((xd, note))
    candidates.append((retreat_profile(problem), "the least-risk retreat profile"))
    best, best_note, best_value = None, "", -math.inf
    for x, text in candidates:
        y = repair(problem, x)
        v = math.fsum(problem.reception(y))
        # the evaluator's feasibility tolerance: a budget of exactly the least risk must
        # admit the retreat profile, whose risk a model's lazily extended quadrature table
        # may recompute an ulp higher
        if total_risk(problem, y) <= problem.eps * (1.0 + FEASIBILITY_RTOL) and v > best_value:
            best, best_note, best_value = y, text, v
    if best is None:  # cannot happen once eps >= the retreat risk has been checked
        raise SolverError("fallback", "no-admissible-start", "not even the retreat profile fits")
    return best, f"all local backends failed; certified fallback from {best_note}"


def solve_continuous(
    problem: DistanceProblem,
    tol: float = 1e-6,
    *,
    backend: str = "auto",
    max_iterations: int = 200,
    time_limit: float | None = None,
    start: Plan | ArrayLike | None = None,
    exhaustive: bool = False,
) -> Plan:
    """Best admissible distance profile of the continuous problem, with a certified gap.

    Solves ``max sum_k P(D(t_k))`` over *all* profiles with ``D >= D1``, ``|dD/dt| <= h`` and
    ``integral C(D) dt <= eps`` through the exact reduction to the ``N + 1`` sample values
    (tent paths between samples; :mod:`~optnav.solvers.continuous.reduction`), and bounds
    the optimum from above rigorously (:mod:`~optnav.solvers.continuous.certificate`).

    Parameters
    ----------
    problem : DistanceProblem
    tol : float, default 1e-6
        Target relative gap ``(upper_bound - value)/value``.
    backend : {"auto", "newton", "clarabel", "cvxpy", "cvxpy-scs"}
        ``"newton"``: Lagrangian barrier Newton with tridiagonal solves, O(N) per step (any
        N); ``"clarabel"``: the convex-concave loop on Clarabel directly, sparse data built
        once and updated in place (exact at the ``D2`` jump); ``"cvxpy"``: the same loop in
        cvxpy with Clarabel (the reference formulation); ``"cvxpy-scs"``: cvxpy with SCS.
        ``"auto"`` picks Newton unless profiles can reach ``D2``, then ``"clarabel"``.
    max_iterations : int, default 200
        Convex-concave iterations, or multiplier values for Newton.
    time_limit : float, optional
        Seconds (``time.perf_counter()``), counted from the call. Checked cooperatively: in
        the band DP start (between chunks of stages of its numba kernel), before every local
        backend and inside their iterations (Clarabel and SCS also get the time left as
        their own limit), by the discrete (5, 5) start (the time left is its
        ``time_limit``) and by the certificate (no bound is started past it; the band bound
        stops between chunks of stages). Past it the best admissible profile so far (at
        worst the least-risk retreat, always admissible) is certified with the bounds
        already computed plus the cheap split-tangent bound, and returned ``BRACKETED``
        (``upper_bound = inf`` if no bound applies; ``OPTIMAL`` only if the bound still
        proves ``tol``). Not covered: numba's compilation on the first call in a process,
        a single lattice or grid programme (N <= 2000) already running, and the final
        verification (a few O(N) evaluations).
    start : Plan or (N+1,) array_like, optional
        An admissible profile to start from; by default the best discrete plan (5, 5) for
        the convex-concave loop.
    exhaustive : bool, default False
        When the standard bounds leave a gap above ``tol``, also run the costly ones: the
        mode-class bound with its phase profiles for long horizons (N > 200) that reach
        ``D2`` (10-20 s of CPU), the jump-class bound for windows (N <= 200) crossing ``D2``
        (up to about a minute). Either may also improve the plan. Subject to ``time_limit``.

    Returns
    -------
    Plan
        ``method="continuous"``; ``distance`` (N+1,); ``knot_times``/``knot_values`` the tent
        path (samples and apexes) whose exact risk is ``plan.risk``; ``upper_bound``
        rigorous; status ``OPTIMAL`` when ``gap <= tol``, ``BRACKETED`` otherwise, ``LOCAL``
        if no bound applied. ``info`` holds the backend statuses, bounds and fallbacks.

    Raises
    ------
    InvalidParameterError
        For invalid arguments, or a problem with a ``rate_bound`` (not supported here).
    InfeasibleError
        When even retreating at the full rate (the least-risk profile) exceeds
        ``eps * (1 + FEASIBILITY_RTOL)``, the evaluator's allowance (the same rule as the
        discrete methods); the message names the least feasible budget. A budget within that
        tolerance of the least risk returns the best least-risk profile (retreat to ``D2``,
        hold), certified by the least-risk bound where the models allow it.
    SolverError
        When the arithmetic overflows (absurd magnitudes such as ``T = 1e308``); a failure of
        every local backend is not an error but a certified fallback (see ``plan.message``).
    """
    try:
        return _solve_continuous(problem, tol, backend, max_iterations, time_limit, start,
                                 exhaustive)
    except ArithmeticError as exc:  # overflow deep in the numerics: say so, typed
        raise SolverError(
            "continuous", "numerical-overflow",
            f"{type(exc).__name__}: {exc}; rescale the problem (seconds, metres) to moderate magnitudes",
        ) from exc


def _check_arguments(problem: Any, tol: Any, backend: Any, max_iterations: Any,
                     time_limit: Any) -> tuple[float, float]:
    """Validate the arguments of :func:`solve_continuous`; ``tol`` and the time limit (s)."""
    if not isinstance(problem, DistanceProblem):
        raise InvalidParameterError("problem", problem, "must be a DistanceProblem")
    problem.check_scale()  # ScaleError before any work
    tol = real("tol", tol, lo=0.0, lo_open=True)
    if backend != "auto" and backend not in BACKENDS:
        raise InvalidParameterError("backend", backend, f"must be 'auto' or one of {sorted(BACKENDS)}")
    integer("max_iterations", max_iterations, lo=1, reason="must be an integer >= 1")
    limit = time_limit_seconds(time_limit)
    if problem.rate_bound is not None:
        raise InvalidParameterError(
            "rate_bound", problem.rate_bound,
            "is not supported by the continuous method (its tent reduction assumes the constant "
            "bound h); use solve_discrete, which honours distance-dependent rate bounds",
        )
    return tol, limit


#: Budgets at most this relative amount above the least risk get the least-risk candidate and
#: its bound (:mod:`~optnav.solvers.continuous.certificate.least_risk`): the local backends
#: have no interior to work in there, and the standard bounds stay loose (2.8e-6 on the paper
#: window at 1e-9 above the least risk).
_NEAR_LEAST = 1e-8


def _least_feasible(p: DistanceProblem, min_risk: float) -> float:
    """The least budget the feasibility tolerance accepts: ``min_risk / (1 + FEASIBILITY_RTOL)``."""
    return min_risk / (1.0 + FEASIBILITY_RTOL)


def _closed_form(p: DistanceProblem, t0: float, info: dict[str, Any],
                 tol: float = 1e-6) -> Plan | None:
    """The plan when the budget does not bind or sits at the least risk; ``None`` otherwise.

    A budget within the evaluator's ``FEASIBILITY_RTOL`` below the least risk (the full-rate
    retreat's) is feasible, as it is for the discrete methods. Near the least risk (within
    ``_NEAR_LEAST`` above it) the best least-risk profile (retreat to ``D2``, hold) is returned
    ``OPTIMAL`` when its bound proves ``tol``; otherwise it and its bound are left in
    ``info["least_risk"]`` for :func:`_solve_continuous`.

    Raises
    ------
    InfeasibleError
        When the least risk exceeds ``eps * (1 + FEASIBILITY_RTOL)``; its text names the least
        feasible budget.
    """
    retreat = retreat_profile(p)
    min_risk = total_risk(p, retreat)
    if min_risk > p.eps * (1.0 + FEASIBILITY_RTOL):
        least = _least_feasible(p, min_risk)
        raise InfeasibleError(
            p.eps, min_risk,
            "admissible profiles of the continuous problem (retreating at the full rate h "
            f"minimises the risk; with the feasibility tolerance {FEASIBILITY_RTOL:g} the least "
            f"feasible budget is {least:.17g})",
        )
    info["min_risk"] = min_risk
    k = np.arange(p.N + 1, dtype=float)
    nearest = np.maximum(p.D1, p.d0 - k * rate_limit(p))
    if total_risk(p, nearest) <= p.eps:
        # P is non-increasing and this profile is pointwise the lowest admissible one.
        return _plan(p, nearest, t0, Status.OPTIMAL, math.fsum(p.reception(nearest)), 0,
                     "budget not binding: closing at the full rate is optimal", info)
    if p.eps <= min_risk * (1.0 + _NEAR_LEAST):
        x = least_risk_profile(p)
        value = _value(p, x)
        bound = least_risk_bound(p, min_risk, value)
        info["least_risk"] = (x, value, bound)
        if math.isfinite(bound) and (bound - value) / max(abs(value), 1e-300) <= tol:
            info["bounds"] = [{"method": "least-risk", "value": bound, "lam": math.nan,
                               "detail": "budget within 1e-8 of the least risk"}]
            return _plan(p, x, t0, Status.OPTIMAL, bound, 0,
                         "budget at the least risk: retreating to D2 and holding is optimal "
                         "(least-risk bound)", info, tol)
    return None


def _local_solve(
    p: DistanceProblem, name: str, x_start: FloatArray | None, inner_tol: float,
    max_iterations: int, deadline: float, info: dict[str, Any], fallbacks: bool = True,
) -> tuple[FloatArray, float | None, int, list[str]]:
    """Run ``name``, then its fallbacks, until one succeeds; record each in ``info``.

    Returns
    -------
    x : (N+1,) ndarray
        Samples, metres (not yet repaired).
    lam : float or None
        The backend's multiplier (``None`` for the certified fallback start).
    iterations : int
        Iterations of the backend that succeeded.
    errors : list of str
        One line per failed backend.
    """
    order = [name, *[b for b in _FALLBACK[name] if b != name]] if fallbacks else [name]
    errors: list[str] = []
    for b in order:
        if time.perf_counter() > deadline:  # no backend is started past the deadline
            errors.append(f"{b}: not started (time limit)")
            break
        if (b != name and b.startswith("cvxpy") and "cvxpy" not in sys.modules
                and deadline - time.perf_counter() < _CVXPY_IMPORT_SECONDS):
            # importing cvxpy alone (1-4 s under load) would pass the deadline
            errors.append(f"{b}: not started (importing cvxpy would pass the time limit)")
            continue
        try:
            res = BACKENDS[b](p, x_start, inner_tol, max_iterations, deadline)
        except (SolverError, InvalidParameterError) as exc:
            errors.append(f"{b}: {exc}")
            info["backends"].append({"backend": b, "status": getattr(exc, "status", "invalid"),
                                     "detail": str(exc)})
            continue
        info["backends"].append({"backend": b, "status": res.message})
        if errors:
            info["fallbacks"] = errors
        return res.x, res.lam, res.nit, errors
    # Every local backend failed: fall back to the best admissible start we have (the
    # discrete optimum's samples, whose tents are no riskier than its straight pieces; else
    # the least-risk retreat) and still certify it. Never called optimal unless the bound
    # proves it.
    x, note = _fallback_start(p, x_start, _as_deadline(deadline))
    info["fallback_start"] = note
    info["backends"].append({"backend": "fallback", "status": note})
    info["fallbacks"] = errors
    return x, None, 0, errors


#: Relative budget left unused below which the final budget pull is not tried.
_PULL_MIN_SLACK = 1e-13


def _pull_directions(p: DistanceProblem, x: FloatArray) -> tuple[FloatArray, list[FloatArray]]:
    """The risk gradient ``g`` (N+1,) of the samples (``<= 0``) and two directions on the
    samples free to move (not ``x_0``, not at ``D1``, no adjacent step at the rate limit; 0
    elsewhere): ``g`` itself (the budget's gradient) and the reception's gradient ``P'``. Both
    lower free samples (toward the approach side); ``alpha * d`` raises the risk at the rate
    ``alpha * sum(g * d)`` to first order."""
    ga, gb = tent_risk_gradient(p, x[:-1], x[1:])
    g = np.zeros_like(x)
    g[:-1] += ga
    g[1:] += gb
    r = rate_limit(p)
    slack = np.abs(np.diff(x)) < r * (1.0 - 1e-9)
    free = np.zeros(x.shape, dtype=bool)
    free[1:] = slack
    free[1:-1] &= slack[1:]
    free &= x > p.D1 * (1.0 + 1e-9)
    dp = np.minimum(np.asarray(p.reception.derivative(x), dtype=float), 0.0)
    return g, [np.where(free, g, 0.0), np.where(free & np.isfinite(dp), dp, 0.0)]


def _pull_along(p: DistanceProblem, x: FloatArray, g: FloatArray, d: FloatArray,
                v0: float) -> tuple[FloatArray, float] | None:
    """One secant pull of ``x`` along ``d`` (capped so no rate step passes ``h delta`` and no
    sample ``D1``), shortened until the exact risk meets ``eps``; the samples and the
    evaluator's value when it accepts them and the value exceeds ``v0``, else ``None``."""
    risk0 = total_risk(p, x)
    slope = float(np.dot(g, d))
    if not (slope > 0.0 and risk0 < p.eps):
        return None
    r = rate_limit(p)
    step, dstep = np.diff(x), np.diff(d)
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(dstep > 0, (r - step) / dstep,
                        np.where(dstep < 0, (-r - step) / dstep, np.inf))
        below = np.where(d < 0, (p.D1 - x) / np.where(d < 0, d, 1.0), np.inf)
    alpha = min((p.eps - risk0) / slope, float(np.min(room)), float(np.min(below)))
    for _ in range(8):  # shortened by the secant ratio until the exact risk meets eps
        if not alpha > 0.0:
            return None
        y = x + alpha * d
        risk = total_risk(p, y)
        if risk <= p.eps:
            ev = evaluate_path(p, *path_knots(p, y))
            return (y, ev.value) if ev.feasible and ev.value > v0 else None
        alpha *= max(0.5, min(0.999, (p.eps - risk0) / max(risk - risk0, 1e-300)))
    return None


def _budget_pull(p: DistanceProblem, x: FloatArray, info: dict[str, Any]) -> FloatArray:
    """``x`` (N+1,) moved toward the approach side until its exact tent risk meets ``eps``
    (along the budget's gradient or the reception's, whichever gains more; three secant
    passes); kept only when the evaluator accepts it and the value rises (else ``x``)."""
    risk0 = total_risk(p, x)
    if not risk0 < p.eps * (1.0 - _PULL_MIN_SLACK):
        return x
    v_start = v_best = evaluate_path(p, *path_knots(p, x)).value
    best = x
    for _ in range(3):
        if not total_risk(p, best) < p.eps * (1.0 - _PULL_MIN_SLACK):
            break
        g, dirs = _pull_directions(p, best)
        tries = [t for t in (_pull_along(p, best, g, d, v_best) for d in dirs) if t is not None]
        if not tries:
            break
        best, v_best = max(tries, key=lambda t: t[1])
    if best is not x:
        info["budget_pull"] = (f"value +{v_best - v_start:.3g}, unused budget "
                               f"{(p.eps - risk0) / p.eps:.3g} -> "
                               f"{(p.eps - total_risk(p, best)) / p.eps:.3g}")
    return best


def _as_deadline(deadline: float) -> Deadline:
    """The float ``time.perf_counter()`` deadline as a :class:`Deadline`."""
    out = Deadline(math.inf)
    out.limit = deadline - out.start if math.isfinite(deadline) else math.inf
    out.at = deadline
    return out


def _value(p: DistanceProblem, x: FloatArray) -> float:
    """``sum P`` of samples ``x`` (N+1,) (compensated summation: within an ulp of fsum)."""
    from optnav.solvers.continuous.backends.newton import _sum

    return _sum(p.reception(x))


#: Newton steps (at least; ``3 N`` when more) the band DP route's polish may take: the model
#: families certified through this route need 130-870 at N = 1e2 to 1e3, a piecewise-linear
#: table risk and the beyond-D2 geometry at N = 100 took 8124 and 14487 for a bracketed answer.
_DP_ROUTE_NEWTON_STEPS = 3000


def _dp_route(p: DistanceProblem, inner_tol: float, max_iterations: int, deadline: float,
              info: dict[str, Any]) -> tuple[FloatArray, float | None, int]:
    """Global start from the band DP (multiplier bisection, splice), polished by Newton.

    Returns the (repaired) samples (N+1,), the multiplier (``None`` when Newton failed,
    then the samples are the DP start itself; the DP start's own multiplier when Newton ran
    out of steps, so that no local solve follows) and the Newton steps.
    """
    x_dp, lam_dp = dp_start(p, deadline=_as_deadline(deadline))
    x_dp = repair(p, x_dp)
    info["start"] = f"band DP start (grid r/2, lam {lam_dp:.6g})"
    info["dp_multiplier"] = lam_dp
    try:  # bounded: a kinked risk can take 1e4 steps (the corridor and SLSQP polish after)
        res = BACKENDS["newton"](p, x_dp, inner_tol, max_iterations, deadline,
                                 max_newton_steps=max(_DP_ROUTE_NEWTON_STEPS, 3 * p.N))
    except (SolverError, InvalidParameterError) as exc:
        status = getattr(exc, "status", "invalid")
        if status == "step-limit":  # the DP start stands (no slower local solve after it)
            info["backends"].append({"backend": "newton", "detail": str(exc), "status":
                                     "newton polish stopped at its step limit (band DP start)"})
            return x_dp, lam_dp, 0
        info["backends"].append({"backend": "newton", "status": status, "detail": str(exc)})
        return x_dp, None, 0
    info["backends"].append({"backend": "newton", "status": res.message})
    x, lam, its = res.x, res.lam, res.nit
    if lam is None:
        return x_dp, None, 0
    x = repair(p, np.asarray(x, dtype=float))
    if _value(p, x) < _value(p, x_dp):
        return x_dp, lam_dp, its
    return x, lam, its


#: Newton steps the Newton-first attempt may take in all before the band DP route runs
#: instead (a long horizon whose Lagrangian is not concave took 7 s at N = 1e3 unbounded).
_NEWTON_FIRST_STEPS = 1000


def _newton_first(p: DistanceProblem, inner_tol: float, max_iterations: int, deadline: float,
                  tol: float, info: dict[str, Any]) -> tuple[FloatArray, float, int, bool] | None:
    """Newton from its interior start, tried before the band DP route where it is cheap.

    Only on the compiled fast path (reception ``sp/(op + d)``, risk ``s/d``, ``D2`` out of
    reach: :attr:`~.backends.newton._Lagrangian.compiled`), where the Lagrangian is concave
    near the optimum and the split-tangent bound is tight; elsewhere ``None`` at once.

    Returns
    -------
    tuple or None
        The repaired samples (N+1,), the multiplier, the Newton steps and whether the
        split-tangent bound at that multiplier already proves the relative gap ``<= tol``
        (then the band DP route is skipped: the answer is certified by the same bound in
        :func:`certify`); ``None`` when it does not apply or Newton failed.
    """
    from optnav.solvers.continuous.backends.newton import _Lagrangian
    from optnav.solvers.continuous.certificate.tangent import split_tangent_bound

    # the compiled kernels: exact below D2, or the surrogate for long horizons whose
    # profiles (not necessarily the optimum) can reach D2
    if not _Lagrangian(p, surrogate=True).kernel:
        return None
    from optnav.solvers.continuous.backends.newton import solve_budget

    try:  # a bounded attempt: the paper window needs 130-370 steps from N = 1e2 to 1e4
        res = solve_budget(p, tol=inner_tol, deadline=deadline,
                           max_lam_steps=max(20, max_iterations),
                           max_newton_steps=_NEWTON_FIRST_STEPS)
    except (SolverError, InvalidParameterError) as exc:
        info["newton_first"] = f"failed: {exc}"
        return None
    if res.lam is None or not (math.isfinite(res.lam) and res.lam >= 0):
        return None
    x = repair(p, np.asarray(res.x, dtype=float))
    value = _value(p, x)
    # only when cheap: a Lagrangian non-concave at many stages needs the envelope there
    # (6.5 s at a long horizon N = 1e3), and then the band DP route is the better bet
    bound = split_tangent_bound(p, x, float(res.lam), max_envelope_stages=16).value
    proved = (bound - value) / max(abs(value), 1e-300) <= tol
    if not proved and HAVE_BAND and float(np.max(x)) + rate_limit(p) < p.D2:
        # long horizons kept below D2: the rounded-down band bound with the hold skipped
        # (0.05-3.4 s from N = 1e3 to 1e6); certify() finds the same bound again
        from optnav.solvers.continuous.certificate.band import long_horizon_bound

        try:
            long, _K = long_horizon_bound(p, x, float(res.lam), value, tol,
                                          _as_deadline(deadline))
        except DeadlineReached:
            long = math.inf
        bound = min(bound, long)
        proved = (bound - value) / max(abs(value), 1e-300) <= tol
    info["newton_first"] = (f"{res.message}; first bound gap {(bound - value) / value:.3g}"
                            + ("" if proved else " above tol: band DP route"))
    if proved:
        info["backends"].append({"backend": "newton", "status": res.message})
        info["start"] = "interior start (Newton first: the split-tangent bound proves tol)"
    return x, float(res.lam), res.nit, proved


#: Horizons (samples) above which a window that can reach ``D2`` tries the phase route.
PHASE_ROUTE_MIN_N = 200
#: Largest horizon whose phase profile is polished in a corridor (long-T paper geometry:
#: 0.5 s at N = 1e3 and 2 s at N = 3000 for +1.7e-3, at load 4).
CORRIDOR_MAX_N = 5000


def _corridor(p: DistanceProblem, x: FloatArray, deadline: float, info: dict[str, Any],
              where: str) -> FloatArray:
    """``x`` polished by the corridor search of :mod:`.certificate.corridor` when that is
    better (up to ``CORRIDOR_MAX_N`` samples and while time is left); ``info["primal"]``
    records it, ``where`` naming the profile polished."""
    if p.N > CORRIDOR_MAX_N or not HAVE_BAND or time.perf_counter() >= deadline:
        return x
    from optnav.solvers.continuous.certificate.corridor import corridor_polish

    before = _value(p, x)
    xc, _ = corridor_polish(p, x, deadline=deadline)
    xc = repair(p, xc)
    if _value(p, xc) > before:
        info["primal"] = f"{where} polished in a corridor: {before:.12g} -> {_value(p, xc):.12g}"
        info["corridor"] = True
        return xc
    return x


def _dense_polish(p: DistanceProblem, x: FloatArray, value: float, deadline: float,
                  info: dict[str, Any]) -> tuple[FloatArray, float]:
    """``x`` polished by SLSQP (:mod:`.backends.slsqp`, short horizons only) when that is
    better; ``info["primal"]`` records it."""
    from optnav.solvers.continuous.backends.slsqp import SLSQP_MAX_N, slsqp_polish

    if p.N > SLSQP_MAX_N:
        return x, value
    out = slsqp_polish(p, x, max_iter=100, deadline=deadline)
    if out is None or not out[1] > value:
        return x, value
    where = str(info.get("primal", "the profile"))
    info["primal"] = f"{where}, then SLSQP: {value:.12g} -> {out[1]:.12g}"
    return out


def _polish_bracketed(p: DistanceProblem, x: FloatArray, value: float, deadline: float,
                      info: dict[str, Any]) -> tuple[FloatArray, float]:
    """A gap the bounds could not close: the primal may be what is short. In turn, each kept
    only when better:

    1. the discrete (5, 5) optimum's samples, a cheap global guard (admissible: tents are no
       riskier than its straight pieces; at most 5 s);
    2. the corridor polish, unless the route's profile already had it (a step risk's band DP
       start held 0.1 m off both its levels, 0.7 % below the polished profile);
    3. SLSQP on short horizons (:func:`_dense_polish`).

    Returns the samples (N+1,) and their ``sum P``."""
    x_d, note = _discrete_start(p, _as_deadline(min(deadline, time.perf_counter() + 5.0)))
    if x_d is not None and time.perf_counter() < deadline:
        x_d = repair(p, x_d)
        if _value(p, x_d) > value:
            x, value = x_d, _value(p, x_d)
            info["primal"] = f"{note} (better than the route's profile)"
            info.pop("corridor", None)
    if not info.get("corridor"):
        xc = _corridor(p, x, deadline, info, str(info.get("primal", "the profile")))
        if xc is not x:
            x, value = xc, _value(p, xc)
    return _dense_polish(p, x, value, deadline, info)


def _phase_route(p: DistanceProblem, deadline: float,
                 info: dict[str, Any]) -> tuple[FloatArray, float | None] | None:
    """The primal of a long horizon that can reach ``D2``: the best phase profile.

    There the Lagrangian has two maximisers far apart (a hold near ``D1`` and one at
    ``D2``): Newton cannot bracket the budget and the band DP's splice of the two is
    poorer than the best two-level phase profile (:mod:`.certificate.phases`: approach,
    hold, full-rate move to or from ``D2``, hold; long-T paper geometry, N = 1e3: 44.7493
    against the band DP's 44.7345 and 21 s of failing local solves before), then polished by
    the corridor search of :mod:`.certificate.corridor` up to ``CORRIDOR_MAX_N`` (its move
    between the levels keeps its timing; N = 1e3: 44.7521). The band DP start still runs up
    to N = 2000 (0.2 s at N = 1e3); the better of the two is the one polished (a step risk
    at N = 1e3: the band DP start, 44.2753 -> 44.5764).

    Returns
    -------
    tuple or None
        The samples (N+1,) and the multiplier (``None`` when unknown); ``None`` when ``D2``
        is out of reach, no two-level profile beats the best hold at ``D1`` or at the hold
        profile's level (:func:`.certificate.phases.two_level_promising`, a cheap test), or
        the best phase profile does not use ``D2`` (then the usual route runs).
    """
    from optnav.solvers.continuous.certificate.phases import phase_primal, two_level_promising

    if p.N <= PHASE_ROUTE_MIN_N or p.d0 + p.h * p.T < p.D2 or not two_level_promising(p):
        return None
    cands = phase_primal(p)
    if not cands or cands[0][1] == "hold":
        return None
    value, family, x, a = cands[0]
    x = repair(p, x)
    info["start"] = f"phase profile ({family}, hold level {a:.9g} m)"
    info["backends"].append({"backend": "phases",
                             "status": f"phase profile ({family}) {value:.12g}"})
    lam: float | None = None
    if HAVE_BAND and p.N <= 2000 and time.perf_counter() < deadline:
        x_dp, lam_dp = dp_start(p, deadline=_as_deadline(deadline))
        x_dp = repair(p, x_dp)
        info["dp_multiplier"] = lam_dp
        lam = lam_dp
        if _value(p, x_dp) > _value(p, x):
            x = x_dp
            info["primal"] = "band DP start (better than the phase profiles)"
    where = str(info.get("primal", f"phase profile ({family})"))
    x = _corridor(p, x, deadline, info, where)
    return x, lam


def _primal(
    p: DistanceProblem, name: str, backend: str, x_given: FloatArray | None, lam_given: float,
    inner_tol: float, max_iterations: int, deadline: float, info: dict[str, Any], tol: float,
) -> tuple[FloatArray, float | None, int, list[str]]:
    """The primal phase: warm start, band DP route, or local solve with fallbacks.

    Returns the samples (N+1,), the multiplier (``None`` if unknown), the iterations and
    the backends' errors.

    Raises
    ------
    DeadlineReached
        When the deadline passes before the band DP has any within-budget profile.
    """
    dp: tuple[FloatArray, float | None, int] | None = None
    lam: float | None = None
    errors: list[str] = []
    x_start: FloatArray | None = None
    if x_given is not None and backend == "auto":
        warm = _warm_route(p, x_given, lam_given, inner_tol, deadline, info)
        if warm is not None:
            return warm[0], warm[1], warm[2], errors
    elif x_given is not None:
        x_start = _admissible_start(p, x_given, info)
    first: tuple[FloatArray, float, int, bool] | None = None
    if x_start is None and backend == "auto" and HAVE_BAND:
        # before the phase route: when D2 is in reach of profiles but not of the optimum the
        # surrogate Newton and the long-horizon band bound prove tol at any N
        first = _newton_first(p, inner_tol, max_iterations, deadline, tol, info)
        if first is not None and first[3]:  # the cheap bound already proves tol
            return first[0], first[1], first[2], errors
    if x_start is None and backend == "auto":
        two = _phase_route(p, deadline, info)
        if two is not None and first is not None and _value(p, first[0]) > _value(p, two[0]):
            info["primal"] = "Newton from the interior start (better than the phase profiles)"
            return first[0], first[1], first[2], errors
        if two is not None:
            return two[0], two[1], 0, errors
    if x_start is None and backend == "auto" and HAVE_BAND and p.N <= 20_000:
        dp = _dp_route(p, inner_tol, max_iterations, deadline, info)
        if first is not None and _value(p, first[0]) > _value(p, dp[0]):
            info["primal"] = "Newton from the interior start (better than the band DP route)"
            info["backends"].append({"backend": "newton (interior start)",
                                     "status": str(info.get("newton_first", ""))})
            return first[0], first[1], first[2], errors
        if dp[1] is not None:  # Newton polished the DP start: done
            return dp[0], dp[1], dp[2], errors
    if x_start is None and name != "newton" and p.N <= 20_000:
        x_start, info["start"] = _discrete_start(p, _as_deadline(deadline))
    x, lam, iterations, errors = _local_solve(p, name, x_start, inner_tol, max_iterations,
                                              deadline, info)
    if dp is not None and _value(p, dp[0]) > _value(p, repair(p, np.asarray(x, float))):
        x, lam, iterations = dp[0], info.get("dp_multiplier"), dp[2]
        info["primal"] = "band DP start (better than the local backends)"
    return x, lam, iterations, errors


def _solve_continuous(
    problem: DistanceProblem,
    tol: float,
    backend: str,
    max_iterations: int,
    time_limit: float | None,
    start: Plan | ArrayLike | None,
    exhaustive: bool = False,
) -> Plan:
    """:func:`solve_continuous` without the overflow guard."""
    t0 = time.perf_counter()
    if not isinstance(exhaustive, bool):
        raise InvalidParameterError("exhaustive", exhaustive, "must be True or False")
    tol, limit = _check_arguments(problem, tol, backend, max_iterations, time_limit)
    deadline = t0 + limit
    p = problem
    info: dict[str, Any] = {"backends": [], "bounds": []}
    closed = _closed_form(p, t0, info, tol)
    if closed is not None:
        return closed
    original = p
    if p.eps < info["min_risk"]:  # within the feasibility tolerance below the least risk
        info["budget"] = f"eps raised to the least risk {info['min_risk']:.17g} for the solve"
        p = p.replace(eps=info["min_risk"])
    x_given, lam_given = _as_samples(p, start)
    name = _auto_backend(p) if backend == "auto" else backend
    inner_tol = min(1e-6, max(1e-12, 1e-2 * tol))
    try:
        x, lam, iterations, errors = _primal(p, name, backend, x_given, lam_given, inner_tol,
                                             max_iterations, deadline, info, tol)
    except DeadlineReached as exc:  # no admissible profile but the least-risk one yet
        x, lam, iterations, errors = retreat_profile(p), None, 0, []
        info["start"] = f"the least-risk retreat profile (time limit in the {exc.where})"
        info["backends"].append({"backend": "retreat", "status": "time limit"})
    x = repair(p, np.asarray(x, dtype=float))
    lam_v = float(lam) if lam is not None and math.isfinite(lam) and lam >= 0 else math.nan
    lam_c = lam_v
    lam_dp = info.get("dp_multiplier")
    if math.isnan(lam_c) and time.perf_counter() > deadline and isinstance(lam_dp, float) \
            and math.isfinite(lam_dp) and lam_dp >= 0:
        lam_c = lam_dp  # past the deadline: the band DP's multiplier still gives a cheap bound
    try:  # band DPs reached without a deadline of their own check this one
        with within(_as_deadline(deadline)):
            cert = certify(p, x, lam_c, tol=tol, deadline=deadline, exhaustive=exhaustive)
    except DeadlineReached as exc:  # again past the deadline: the cheap bounds only
        info["certificate"] = f"time limit in the {exc.where}"
        cert = certify(p, x, lam_c, tol=tol, deadline=-math.inf)
    if cert.primal:
        info["primal"] = cert.primal
    info["bounds"] = [{"method": b.method, "value": b.value, "lam": b.lam, "detail": b.detail}
                      for b in cert.bounds]
    upper, x_out = cert.upper_bound, repair(p, np.asarray(cert.x, dtype=float))
    value_out = _value(p, x_out)
    near = info.pop("least_risk", None)
    if near is not None:  # the least-risk candidate and its bound (budget near the least risk)
        x_near, v_near, b_near = near
        if v_near > value_out:
            x_out, value_out = x_near, v_near
            info["primal"] = "the best least-risk profile (retreat to D2, hold)"
        if math.isfinite(b_near):
            info["bounds"].append({"method": "least-risk", "value": b_near, "lam": math.nan,
                                   "detail": "budget within 1e-8 of the least risk"})
            upper = b_near if math.isnan(upper) else min(upper, max(b_near, value_out))
    x_out = _budget_pull(p, x_out, info)
    value_out = max(value_out, _value(p, x_out))
    if not (upper - value_out) / max(abs(value_out), 1e-300) <= tol:
        x_out, value_out = _polish_bracketed(p, x_out, value_out, deadline, info)
    expired = time.perf_counter() > deadline
    if expired:
        info["stopped"] = "time limit"
    if math.isnan(upper):
        # past the deadline a plan without any bound is still a bracket: [value, inf]
        status, upper = (Status.BRACKETED, math.inf) if expired else (Status.LOCAL, upper)
    elif upper - value_out <= max(tol * abs(value_out), 1e-300):  # (a zero value: bound 0)
        status = Status.OPTIMAL
    else:
        status = Status.BRACKETED
    info["multiplier"] = lam_v
    msg = "; ".join(str(e["status"]) for e in info["backends"])
    if errors:
        msg += " | fallback after: " + "; ".join(errors)
    if expired:
        msg += f" | time limit {limit:.4g} s reached"
    return _plan(original, x_out, t0, status, upper, iterations, msg, info, tol)


def _plan(p: DistanceProblem, x: FloatArray, t0: float, status: Status, upper: float,
          iterations: int, message: str, info: dict[str, Any], tol: float = 1e-6) -> Plan:
    """The verified plan of the tent path through ``x`` (N+1,), pulled toward the retreat
    profile if the evaluator's chord knots add risk beyond ``eps``. A pull lowers the value:
    ``OPTIMAL`` is then kept only if ``upper`` still proves the relative gap ``<= tol``."""
    times, values = path_knots(p, x)
    ev = evaluate_path(p, times, values)
    if not ev.feasible:
        # Apexes too close to a sample are replaced by chords (exact slopes), which adds a
        # little risk: pull toward the retreat profile by the fraction that removes it
        # (risk is convex along the segment), doubling until the evaluator accepts.
        ret = retreat_profile(p)
        room = max(ev.risk - total_risk(p, ret), 1e-300)
        frac = min(1.0, 1.2 * max(ev.risk - p.eps, 0.0) / room + 1e-15)
        def attempt(f: float) -> tuple[FloatArray, FloatArray, FloatArray, Any]:
            y = (1 - f) * x + f * ret
            ty, vy = path_knots(p, y)
            return y, ty, vy, evaluate_path(p, ty, vy)

        good = None
        for _ in range(60):
            cand = attempt(frac)
            if cand[3].feasible:
                good = (frac, cand)
                break
            frac = min(1.0, 2.0 * frac)
        if good is not None:
            lo_f, (hi_f, best) = 0.0, good
            v_unpulled = ev.value  # the evaluator's value of x itself (over eps)
            for _ in range(10):  # shrink the fraction: each step keeps a feasible path
                if v_unpulled - best[3].value <= 1e-4 * tol * abs(v_unpulled):
                    break  # the pull costs far less than the tolerance: nothing to win
                mid = 0.5 * (lo_f + hi_f)
                cand = attempt(mid)
                if cand[3].feasible:
                    hi_f, best = mid, cand
                else:
                    lo_f = mid
            x, times, values, ev = best
            info["pulled"] = f"toward the retreat profile by {hi_f:.3g} (evaluator's knots)"
    if not math.isnan(upper):
        upper = max(upper, ev.value)
        if status is Status.OPTIMAL and upper - ev.value > max(tol * abs(ev.value), 1e-300):
            status = Status.BRACKETED
    plan = Plan(
        problem=p, method="continuous", status=status, value=ev.value, risk=ev.risk,
        seconds=time.perf_counter() - t0, distance=ev.distance, knot_times=times,
        knot_values=values, upper_bound=upper, iterations=iterations, message=message,
        info=info,
    )
    plan.verify()
    return plan

