"""The public entry point: :func:`solve_continuous`."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from optnav._types import FloatArray
from optnav.errors import InfeasibleError, InvalidParameterError, OptnavError, SolverError
from optnav.evaluate import evaluate_path
from optnav.plan import Plan, Status
from optnav.problem import DistanceProblem
from optnav.solvers.continuous.certificate.lattice import HAVE_NUMBA, lattice_budget
from optnav.solvers.continuous.certificate.tangent import (
    Bound,
    budget_grid_bound,
    grid_bound,
    split_tangent_bound,
)
from optnav.solvers.continuous.reduction import path_knots, rate_limit, retreat_profile, total_risk

__all__ = ["BACKENDS", "solve_continuous"]



def _newton(problem: DistanceProblem, start: FloatArray | None, tol: float,
            max_iterations: int, deadline: float) -> tuple[FloatArray, float, int, str]:
    from optnav.solvers.continuous.backends.newton import solve_budget

    res = solve_budget(problem, start=start, tol=tol, deadline=deadline,
                       max_lam_steps=max(20, max_iterations))
    status = "converged" if res.converged else "stopped"
    return res.x, res.lam, res.iterations, f"newton:{status} ({res.lam_steps} multipliers)"


def _cvxpy(solver: str) -> Callable[..., tuple[FloatArray, float, int, str]]:
    def run(problem: DistanceProblem, start: FloatArray | None, tol: float,
            max_iterations: int, deadline: float) -> tuple[FloatArray, float, int, str]:
        from optnav.solvers.continuous.backends.cvxpy_loop import ccp

        x0 = retreat_profile(problem) if start is None else start
        res = ccp(problem, x0, tol=tol, max_iterations=max_iterations, solver=solver,
                  deadline=deadline)
        last = res.statuses[-1] if res.statuses else "none"
        return res.x, res.lam, res.iterations, (
            f"cvxpy-{solver.lower()}:{'converged' if res.converged else 'stopped'} "
            f"(last status {last})"
        )

    return run


def _clarabel(problem: DistanceProblem, start: FloatArray | None, tol: float,
              max_iterations: int, deadline: float) -> tuple[FloatArray, float, int, str]:
    from optnav.solvers.continuous.backends.clarabel_loop import ccp_clarabel

    x0 = retreat_profile(problem) if start is None else start
    res = ccp_clarabel(problem, x0, tol=tol, max_iterations=max_iterations, deadline=deadline)
    last = res.statuses[-1] if res.statuses else "none"
    return res.x, res.lam, res.iterations, (
        f"clarabel:{'converged' if res.converged else 'stopped'} (last status {last})"
    )


#: Backends: name -> runner(problem, start, tol, max_iterations, deadline)
#: -> (samples, multiplier, iterations, status text).
BACKENDS: dict[str, Callable[..., tuple[FloatArray, float, int, str]]] = {
    "newton": _newton,
    "clarabel": _clarabel,
    "cvxpy": _cvxpy("CLARABEL"),
    "cvxpy-scs": _cvxpy("SCS"),
}
#: Fallback order after a backend fails.
_FALLBACK = {"newton": ["clarabel", "cvxpy-scs"], "clarabel": ["cvxpy", "cvxpy-scs", "newton"],
             "cvxpy": ["cvxpy-scs", "newton"], "cvxpy-scs": ["newton"]}


def _auto_backend(problem: DistanceProblem) -> str:
    reaches_D2 = problem.d_max + rate_limit(problem) >= problem.D2
    if reaches_D2 and problem.risk.reciprocal_scale is not None:
        return "clarabel"  # the exact DC split handles the jump of C at D2
    return "newton"


def _as_samples(problem: DistanceProblem, start: Any) -> FloatArray | None:
    if start is None:
        return None
    if isinstance(start, Plan):
        x = np.asarray(start.distance, dtype=float)
    else:
        x = np.asarray(start, dtype=float)
    if x.shape != (problem.N + 1,) or not np.all(np.isfinite(x)):
        raise InvalidParameterError("start", start, f"must be a Plan or {problem.N + 1} finite samples")
    ev = evaluate_path(problem, *path_knots(problem, x))
    if not ev.feasible:
        raise InvalidParameterError("start", "profile", "must be admissible: " + "; ".join(ev.violations))
    return x


def _discrete_start(problem: DistanceProblem) -> tuple[FloatArray | None, str]:
    from optnav.solvers.discrete import DISCRETE_METHODS, solve_discrete

    method = "exact" if "exact" in DISCRETE_METHODS else "brute"
    try:
        plan = solve_discrete(problem, 5, 5, method=method)
    except OptnavError as exc:
        return None, f"no discrete start ({type(exc).__name__})"
    return np.asarray(plan.distance, dtype=float), f"discrete {method} (5,5) start {plan.value:.10g}"


def _fallback_start(problem: DistanceProblem, x_start: FloatArray | None) -> tuple[FloatArray, str]:
    """An admissible point of the reduced problem when no local backend succeeded."""
    candidates: list[tuple[FloatArray, str]] = []
    if x_start is not None:
        candidates.append((np.asarray(x_start, dtype=float), "the given start"))
    xd, note = _discrete_start(problem)
    if xd is not None:
        candidates.append((xd, note))
    candidates.append((retreat_profile(problem), "the least-risk retreat profile"))
    best, best_note, best_value = None, "", -math.inf
    for x, text in candidates:
        y = _repair(problem, x)
        v = math.fsum(problem.reception(y))
        if total_risk(problem, y) <= problem.eps and v > best_value:
            best, best_note, best_value = y, text, v
    if best is None:  # cannot happen once eps >= the retreat risk has been checked
        raise SolverError("fallback", "no-admissible-start", "not even the retreat profile fits")
    return best, f"all local backends failed; certified fallback from {best_note}"


def _repair(problem: DistanceProblem, x: FloatArray) -> FloatArray:
    """Make samples admissible: clip rates, clamp at D1, then blend toward the retreat profile
    (bisection) until the exact tent risk meets the budget."""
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


def _grid_search(p: DistanceProblem, lam: float, deadline: float) -> Bound:
    """Grid bound at the best multiplier: a coarse golden-section search on log(lam) around the
    solver's multiplier, then one fine DP there (every DP value is a rigorous bound)."""
    def coarse(log_lam: float) -> float:
        return grid_bound(p, math.exp(log_lam), work=2e6).value

    deadline = min(deadline, time.perf_counter() + 3.0)  # a bounded search: any value is valid
    lo, hi = math.log(lam) - math.log(100.0), math.log(lam) + math.log(100.0)
    phi = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = hi - phi * (hi - lo), lo + phi * (hi - lo)
    fa, fb = coarse(a), coarse(b)
    best_l, best_v = (a, fa) if fa < fb else (b, fb)
    f0 = coarse(math.log(lam))
    if f0 <= best_v:
        best_l, best_v = math.log(lam), f0
    for _ in range(14):
        if time.perf_counter() > deadline:
            break
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - phi * (hi - lo)
            fa = coarse(a)
        else:
            lo, a, fa = a, b, fb
            b = lo + phi * (hi - lo)
            fb = coarse(b)
        for ll, ff in ((a, fa), (b, fb)):
            if ff < best_v:
                best_l, best_v = ll, ff
    fine = grid_bound(p, math.exp(best_l))
    return fine if fine.value <= best_v else grid_bound(p, math.exp(best_l), work=2e6)


def _lattice_search(p: DistanceProblem, lam: float, value: float, deadline: float,
                    work: float = 1.2e9, lam_max: float = 0.0) -> Bound:
    """Budget-lattice bound minimised over the multiplier.

    The bound is a maximum of affine functions of ``lam`` (one per cell sequence), hence
    convex: a golden-section search on a coarser lattice over ``[0, 2*lam]`` (``lam`` the
    solver's multiplier) picks the multiplier, then one fine lattice is run there. Every
    evaluation is a rigorous bound (states that cannot beat the admissible ``value`` are
    pruned), so the search needs no accuracy.
    """
    N = p.N
    B = 1000
    K = int(max(2, min(40, math.sqrt(work / (2.0 * N * N * B)))))
    Kc, Bc = max(2, K // 2), 500
    hi = 2.0 * max(lam if math.isfinite(lam) else 0.0, lam_max)
    hi = hi if hi > 0 else 1.0
    lam_hat = lam if math.isfinite(lam) and lam > 0 else 0.0

    def run(x: float, k: int, b: int) -> float:
        return lattice_budget(p, k, b, lam=x, incumbent=value, mu=max(lam_hat - x, 0.0))[0]

    g = (math.sqrt(5.0) - 1.0) / 2.0
    lo_, hi_ = 0.0, hi
    a, b = hi_ - g * (hi_ - lo_), lo_ + g * (hi_ - lo_)
    fa, fb = run(a, Kc, Bc), run(b, Kc, Bc)
    cands = [(run(0.0, Kc, Bc), 0.0), (fa, a), (fb, b)]
    for _ in range(8):
        if time.perf_counter() > deadline:
            break
        if fa < fb:
            hi_, b, fb = b, a, fa
            a = hi_ - g * (hi_ - lo_)
            fa = run(a, Kc, Bc)
            cands.append((fa, a))
        else:
            lo_, a, fa = a, b, fb
            b = lo_ + g * (hi_ - lo_)
            fb = run(b, Kc, Bc)
            cands.append((fb, b))
    best_v, best_l = min(cands)
    # the coarse lattice's minimiser sits near, not at, the fine one (the dual function has
    # steep kinks): try a few multipliers just below it on the fine lattice
    fine, fine_l = math.inf, best_l
    for f in (1.0, 0.9, 0.8):
        if f < 1.0 and time.perf_counter() > deadline:
            break
        v = run(f * best_l, K, B)
        if v < fine:
            fine, fine_l = v, f * best_l
    r = rate_limit(p)
    # the same work spent on risk resolution instead (it limits S-shaped P at large lam)
    K2, B2 = max(2, int(K / 1.7)), 3 * B
    if time.perf_counter() <= deadline:
        v2 = run(fine_l, K2, B2)
        if v2 < min(fine, best_v):
            return Bound(v2, "budget-lattice", fine_l,
                         f"{K2} cells per rate step ({r / K2:.3g} m), {B2} risk units")
    if fine <= best_v:
        return Bound(fine, "budget-lattice", fine_l,
                     f"{K} cells per rate step ({r / K:.3g} m), {B} risk units")
    return Bound(best_v, "budget-lattice", best_l,
                 f"{Kc} cells per rate step ({r / Kc:.3g} m), {Bc} risk units")


def solve_continuous(
    problem: DistanceProblem,
    tol: float = 1e-6,
    *,
    backend: str = "auto",
    max_iterations: int = 200,
    time_limit: float | None = None,
    start: Plan | ArrayLike | None = None,
) -> Plan:
    """Best admissible distance profile of the continuous problem, with a certified gap.

    Solves ``max sum_k P(D(t_k))`` over *all* profiles with ``D >= D1``, ``|dD/dt| <= h`` and
    ``integral C(D) dt <= eps`` through the exact reduction to the ``N + 1`` sample values
    (tent paths between samples; :mod:`optnav.continuous.reduction`), and bounds the
    optimum from above rigorously (:mod:`optnav.continuous.certificate`).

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
        Seconds; the best plan so far is returned (status ``BRACKETED``) when it runs out.
    start : Plan or (N+1,) array_like, optional
        An admissible profile to start from; by default the best discrete plan (5, 5) for
        the convex-concave loop.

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
        When even retreating at the full rate (the least-risk profile) exceeds ``eps``.
    SolverError
        When the arithmetic overflows (absurd magnitudes such as ``T = 1e308``); a failure of
        every local backend is not an error but a certified fallback (see ``plan.message``).
    """
    try:
        return _solve_continuous(problem, tol, backend, max_iterations, time_limit, start)
    except ArithmeticError as exc:  # overflow deep in the numerics: say so, typed
        raise SolverError(
            "continuous", "numerical-overflow",
            f"{type(exc).__name__}: {exc}; rescale the problem (seconds, metres) to moderate magnitudes",
        ) from exc


def _solve_continuous(
    problem: DistanceProblem,
    tol: float,
    backend: str,
    max_iterations: int,
    time_limit: float | None,
    start: Plan | ArrayLike | None,
) -> Plan:
    t0 = time.perf_counter()
    if not isinstance(problem, DistanceProblem):
        raise InvalidParameterError("problem", problem, "must be a DistanceProblem")
    if isinstance(tol, bool) or not isinstance(tol, int | float) or not (tol > 0 and math.isfinite(tol)):
        raise InvalidParameterError("tol", tol, "must be a finite number > 0")
    if backend != "auto" and backend not in BACKENDS:
        raise InvalidParameterError("backend", backend, f"must be 'auto' or one of {sorted(BACKENDS)}")
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int) or max_iterations < 1:
        raise InvalidParameterError("max_iterations", max_iterations, "must be an integer >= 1")
    if time_limit is not None and not (isinstance(time_limit, int | float) and time_limit > 0):
        raise InvalidParameterError("time_limit", time_limit, "must be a number of seconds > 0")
    if problem.rate_bound is not None:
        raise InvalidParameterError(
            "rate_bound", problem.rate_bound,
            "is not supported by the continuous method (its tent reduction assumes the constant "
            "bound h); use solve_discrete, which honours distance-dependent rate bounds",
        )
    deadline = math.inf if time_limit is None else t0 + float(time_limit)
    p = problem
    N = p.N
    r = rate_limit(p)
    info: dict[str, Any] = {"backends": [], "bounds": []}
    k = np.arange(N + 1, dtype=float)

    # -- closed-form cases ----------------------------------------------------------------
    retreat = retreat_profile(p)
    min_risk = total_risk(p, retreat)
    if min_risk > p.eps:
        raise InfeasibleError(
            p.eps, min_risk,
            "admissible profiles of the continuous problem (retreating at the full rate h "
            "minimises the risk)",
        )
    nearest = np.maximum(p.D1, p.d0 - k * r)
    if total_risk(p, nearest) <= p.eps:
        # P is non-increasing and this profile is pointwise the lowest admissible one.
        return _plan(p, nearest, t0, Status.OPTIMAL, math.fsum(p.reception(nearest)), 0,
                     "budget not binding: closing at the full rate is optimal", info)

    # -- local solve with fallbacks -------------------------------------------------------
    x_start = _as_samples(p, start)
    name = _auto_backend(p) if backend == "auto" else backend
    if x_start is None and name != "newton" and N <= 20_000:
        x_start, note = _discrete_start(p)
        info["start"] = note
    order = [name, *[b for b in _FALLBACK[name] if b != name]]
    x = lam = None
    iterations = 0
    inner_tol = min(1e-6, max(1e-12, 1e-2 * tol))
    errors: list[str] = []
    for b in order:
        try:
            x, lam, its, text = BACKENDS[b](p, x_start, inner_tol, max_iterations, deadline)
        except (SolverError, InvalidParameterError) as exc:
            errors.append(f"{b}: {exc}")
            info["backends"].append({"backend": b, "status": getattr(exc, "status", "invalid"),
                                     "detail": str(exc)})
            continue
        iterations += its
        info["backends"].append({"backend": b, "status": text})
        break
    if x is None:
        # Every local backend failed: fall back to the best admissible start we have (the
        # discrete optimum's samples, whose tents are no riskier than its straight pieces; else
        # the least-risk retreat) and still certify it below. Never called optimal unless the
        # bound proves it.
        x, note = _fallback_start(p, x_start)
        lam = None
        info["fallback_start"] = note
        info["backends"].append({"backend": "fallback", "status": note})
    if errors:
        info["fallbacks"] = errors
    x = _repair(p, np.asarray(x, dtype=float))

    # -- certificate ----------------------------------------------------------------------
    bounds: list[Bound] = []
    lam_v = float(lam) if lam is not None and math.isfinite(lam) and lam >= 0 else math.nan
    value = math.fsum(p.reception(x))
    if math.isfinite(lam_v):
        bounds.append(split_tangent_bound(p, x, lam_v))
        best = min(b.value for b in bounds)
        if (best - value) / max(abs(value), 1e-300) > tol and N <= 2000:
            bounds.append(_grid_search(p, lam_v, deadline))
    best = min((b.value for b in bounds), default=math.inf)
    if (best - value) / max(abs(value), 1e-300) > tol and N <= 200 and HAVE_NUMBA:
        # primal: the best admissible lattice path, if it beats the local solver
        Kp = max(2, min(8, int(400 / N)))
        Bp = int(min(2000, 3e7 / (N * (2 * N * Kp + 3))))  # parent table <= 30 MB
        _, xl = lattice_budget(p, Kp, max(Bp, 50), primal=True)
        if xl is not None:
            xl = _repair(p, xl)
            vl = math.fsum(p.reception(xl))
            if vl > value:
                x, value = xl, vl
                info["primal"] = f"budget-lattice path {vl:.10g}"
        lams = [b.lam for b in bounds if math.isfinite(b.lam) and math.isfinite(b.value)]
        bounds.append(_lattice_search(p, lam_v, value, deadline, lam_max=max(lams, default=0.0)))
        best = min(b.value for b in bounds)
    lattice_ran = any(b.method == "budget-lattice" and math.isfinite(b.value) for b in bounds)
    if (best - value) / max(abs(value), 1e-300) > tol and N <= 200 and not lattice_ran:
        side = min(400, int(math.sqrt(2e7 / N / 5.0)))  # cells * buckets * N ~ 2e7 at most
        bounds.append(budget_grid_bound(p, cells=max(50, side), buckets=max(250, 5 * side)))
    info["bounds"] = [{"method": b.method, "value": b.value, "lam": b.lam, "detail": b.detail}
                      for b in bounds]
    finite = [b.value for b in bounds if math.isfinite(b.value)]
    upper = max(min(finite), value) if finite else math.nan
    if math.isnan(upper):
        status = Status.LOCAL
    elif (upper - value) / max(abs(value), 1e-300) <= tol:
        status = Status.OPTIMAL
    else:
        status = Status.BRACKETED
    info["multiplier"] = lam_v
    msg = "; ".join(str(e["status"]) for e in info["backends"])
    if errors:
        msg += " | fallback after: " + "; ".join(errors)
    return _plan(p, x, t0, status, upper, iterations, msg, info)


def _plan(p: DistanceProblem, x: FloatArray, t0: float, status: Status, upper: float,
          iterations: int, message: str, info: dict[str, Any]) -> Plan:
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
            for _ in range(10):  # shrink the fraction: each step keeps a feasible path
                mid = 0.5 * (lo_f + hi_f)
                cand = attempt(mid)
                if cand[3].feasible:
                    hi_f, best = mid, cand
                else:
                    lo_f = mid
            x, times, values, ev = best
    if not math.isnan(upper):
        upper = max(upper, ev.value)
    plan = Plan(
        problem=p, method="continuous", status=status, value=ev.value, risk=ev.risk,
        seconds=time.perf_counter() - t0, distance=ev.distance, knot_times=times,
        knot_values=values, upper_bound=upper, iterations=iterations, message=message,
        info=info,
    )
    plan.verify()
    return plan

