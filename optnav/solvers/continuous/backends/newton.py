"""Lagrangian barrier-Newton solver of the reduced problem, O(N) per iteration.

For a multiplier ``lam >= 0`` it maximises the Lagrangian

    L_lam(x) = sum_k P(x_k) - lam * sum_k c(x_k, x_{k+1})

over the rate/D1 polytope with a logarithmic barrier. The Hessian of ``L_lam`` and of the
barrier is tridiagonal (each piece couples two neighbours), so every Newton step is one
banded Cholesky solve (``scipy.linalg.solveh_banded``), O(N) time and memory; no modelling
layer, no matrix of size N^2, nothing rebuilt per step. The outer loop moves ``lam`` by a
safeguarded secant (Illinois) search until the risk of the maximiser meets the budget.

When ``L_lam`` is concave (checked and used by :mod:`optnav.continuous.certificate`) the
maximiser with ``risk = eps`` is the global optimum; otherwise the result is a stationary
point and the certificate says how far from optimal it may be.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import scipy.linalg

from optnav._types import FloatArray
from optnav.errors import SolverError
from optnav.problem import DistanceProblem
from optnav.solvers.continuous.reduction import rate_limit, tent_risk, tent_risk_gradient, tent_risk_hessian

__all__ = ["LagrangianResult", "maximise_lagrangian", "solve_budget"]



@dataclasses.dataclass
class LagrangianResult:
    """Outcome of the multiplier search.

    Attributes
    ----------
    x : (N+1,) ndarray
        Samples of the best budget-feasible maximiser found, metres.
    lam : float
        Its multiplier.
    risk, value : float
        ``sum c`` and ``sum P`` of ``x``.
    iterations : int
        Newton steps in total.
    lam_steps : int
        Maximiser evaluations (multiplier values tried).
    converged : bool
        The complementary-slackness gap ``lam*(eps - risk)`` met the tolerance.
    """

    x: FloatArray
    lam: float
    risk: float
    value: float
    iterations: int
    lam_steps: int
    converged: bool


class _Lagrangian:
    """Value, gradient and tridiagonal Hessian of ``L_lam + mu * barrier`` in ``x_1..x_N``."""

    def __init__(self, problem: DistanceProblem) -> None:
        self.p = problem
        self.r = rate_limit(problem)
        self.d0 = problem.d0
        # Fast path: the paper's risk with D2 out of reach (apexes stay below d_max + r/2).
        s = problem.risk.reciprocal_scale
        self.fast = s is not None and problem.d_max + self.r < problem.D2
        self.s_h = s / problem.h if s is not None and self.fast else 0.0

    def _risk_terms(self, x: FloatArray) -> FloatArray:
        if self.fast:
            a, b = x[:-1], x[1:]
            d = b - a
            return self.s_h * (np.log1p(0.5 * (self.r + d) / a) + np.log1p(0.5 * (self.r - d) / b))
        return tent_risk(self.p, x[:-1], x[1:])

    def _risk_derivatives(
        self, x: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        a, b = x[:-1], x[1:]
        if self.fast:
            m = 0.5 * (a + b + self.r)
            k = self.s_h
            inv_m2 = 1.0 / (m * m)
            ga = k * (1.0 / m - 1.0 / a)
            gb = k * (1.0 / m - 1.0 / b)
            haa = k * (1.0 / (a * a) - 0.5 * inv_m2)
            hbb = k * (1.0 / (b * b) - 0.5 * inv_m2)
            hab = -0.5 * k * inv_m2
            return ga, gb, haa, hbb, hab
        ga, gb = tent_risk_gradient(self.p, a, b)
        haa, hbb, hab = tent_risk_hessian(self.p, a, b)
        return ga, gb, haa, hbb, hab

    def full(self, y: FloatArray) -> FloatArray:
        return np.concatenate([[self.d0], y])

    def slacks(self, y: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        x = self.full(y)
        d = np.diff(x)
        return self.r - d, self.r + d, y - self.p.D1

    def value(self, y: FloatArray, lam: float, mu: float) -> float:
        up, dn, lo = self.slacks(y)
        if up.min() <= 0 or dn.min() <= 0 or lo.min() <= 0:
            return -math.inf
        x = self.full(y)
        obj = float(np.sum(self.p.reception(y))) - lam * float(np.sum(self._risk_terms(x)))
        bar = float(np.sum(np.log(up)) + np.sum(np.log(dn)) + np.sum(np.log(lo)))
        return obj + mu * bar

    def derivatives(
        self, y: FloatArray, lam: float, mu: float
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Gradient (N,), Hessian diagonal (N,) and super-diagonal (N-1,)."""
        p = self.p
        x = self.full(y)
        ga, gb, haa, hbb, hab = self._risk_derivatives(x)
        up, dn, lo = self.slacks(y)
        # barrier on d_k = x_{k+1} - x_k: mu*(log(r - d) + log(r + d))
        bd = mu * (-1.0 / up + 1.0 / dn)
        bq = mu * (1.0 / up**2 + 1.0 / dn**2)
        g = p.reception.derivative(y) + mu / lo
        g = g - lam * gb
        g[:-1] -= lam * ga[1:]
        g += bd
        g[:-1] -= bd[1:]
        diag = p.reception.second_derivative(y) - mu / lo**2 - lam * hbb - bq
        diag[:-1] -= lam * haa[1:] + bq[1:]
        off = -lam * hab[1:] + bq[1:]
        return g, diag, off


def _newton_direction(g: FloatArray, diag: FloatArray, off: FloatArray) -> tuple[FloatArray, float]:
    """Solve ``(-H + shift*I) dx = g`` with ``-H`` tridiagonal; returns ``dx`` and the shift."""
    n = g.size
    A = np.zeros((2, n))
    A[1] = -diag
    A[0, 1:] = -off
    scale = float(np.max(np.abs(diag))) if n else 1.0
    shift = 0.0
    for _ in range(60):
        try:
            B = A.copy()
            B[1] += shift
            if n == 1:  # solveh_banded rejects a 1x1 band (N = 1): solve the scalar directly
                if not B[1, 0] > 0:
                    raise np.linalg.LinAlgError("not positive definite")
                return g / B[1, 0], shift
            return scipy.linalg.solveh_banded(B, g, lower=False, check_finite=False), shift
        except np.linalg.LinAlgError:
            shift = max(1e-12 * scale, shift * 10.0)
    raise SolverError("newton", "hessian-regularisation-failed", "could not make the Newton matrix definite")


def _max_step(obj: _Lagrangian, y: FloatArray, dy: FloatArray) -> float:
    """Largest step keeping every slack positive (fraction 0.995 of the boundary)."""
    up, dn, lo = obj.slacks(y)
    dd = np.diff(np.concatenate([[0.0], dy]))
    alpha = 1.0
    for s, ds in ((up, -dd), (dn, dd), (lo, dy)):
        neg = ds < 0
        if neg.any():
            alpha = min(alpha, 0.995 * float(np.min(-s[neg] / ds[neg])))
    return alpha


def maximise_lagrangian(
    problem: DistanceProblem,
    lam: float,
    y0: FloatArray,
    *,
    mu_start: float,
    mu_end: float,
    deadline: float = math.inf,
) -> tuple[FloatArray, int]:
    """Barrier path-following maximisation of ``L_lam`` from a strictly interior ``y0``.

    Parameters
    ----------
    problem : DistanceProblem
    lam : float
        Multiplier of the risk budget.
    y0 : (N,) ndarray
        Strictly feasible start ``x_1..x_N``, metres.
    mu_start, mu_end : float
        Barrier weights; divided by 100 from the first to the last.
    deadline : float
        ``time.perf_counter()`` value after which the current iterate is returned.

    Returns
    -------
    y : (N,) ndarray
        Strictly feasible approximate maximiser.
    iterations : int
        Newton steps taken.
    """
    obj = _Lagrangian(problem)
    y = y0.copy()
    its = 0
    mu = mu_start
    floor = 1e-14 * max(1.0, float(np.sum(np.abs(problem.reception(y)))))
    while True:
        F = obj.value(y, lam, mu)
        for _ in range(80):
            its += 1
            step = _newton_step(obj, y, F, lam, mu, floor)
            if step is None:
                break  # centred (decrement below the floor, or no ascent at this precision)
            y, F = step
            if time.perf_counter() > deadline:
                return y, its
        if mu <= mu_end:
            return y, its
        mu = max(mu_end, mu / 100.0)


def _center(
    obj: _Lagrangian, y: FloatArray, lam: float, mu: float, floor: float, deadline: float,
    max_steps: int = 200,
) -> tuple[FloatArray, int]:
    """Newton steps at fixed ``(lam, mu)`` until the decrement is below ``floor``."""
    F = obj.value(y, lam, mu)
    its = 0
    for _ in range(max_steps):
        its += 1
        step = _newton_step(obj, y, F, lam, mu, floor)
        if step is None:
            break
        gain = step[1] - F
        y, F = step
        if gain <= floor or time.perf_counter() > deadline:
            break  # progress below the rounding level of F
    return y, its


def _newton_step(
    obj: _Lagrangian, y: FloatArray, F: float, lam: float, mu: float, floor: float
) -> tuple[FloatArray, float] | None:
    """One damped Newton ascent step of the barrier Lagrangian (Armijo backtracking).

    Returns the new point and its objective, or ``None`` when ``y`` is centred: the Newton
    decrement is below ``floor`` (or not finite), or no step gives ascent at this precision.
    """
    g, diag, off = obj.derivatives(y, lam, mu)
    dy, _shift = _newton_direction(g, diag, off)
    dec = float(g @ dy)
    if dec <= max(1e-9 * mu * y.size, floor) or not math.isfinite(dec):
        return None
    alpha = _max_step(obj, y, dy)
    while alpha > 1e-12:
        y_new = y + alpha * dy
        F_new = obj.value(y_new, lam, mu)
        if F_new >= F + 1e-4 * alpha * dec:
            return y_new, F_new
        alpha *= 0.5
    return None


def _polish(p: DistanceProblem, x_in: FloatArray, x_out: FloatArray) -> tuple[FloatArray, float, float]:
    """Move from a within-budget point toward an over-budget one while the budget holds.

    The segment lies in the (convex) rate/D1 polytope; the largest admissible fraction is
    found by bisection on the exact tent risk, so the result is feasible by construction.
    """
    def risk(x: FloatArray) -> float:
        return math.fsum(tent_risk(p, x[:-1], x[1:]))

    lo, hi = 0.0, 1.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if risk((1 - mid) * x_in + mid * x_out) <= p.eps:
            lo = mid
        else:
            hi = mid
    x = (1 - lo) * x_in + lo * x_out
    V = math.fsum(p.reception(x))
    if V < math.fsum(p.reception(x_in)):
        x = x_in
        V = math.fsum(p.reception(x))
    return x, risk(x), V


def solve_budget(
    problem: DistanceProblem,
    *,
    start: FloatArray | None = None,
    lam0: float | None = None,
    tol: float = 1e-9,
    max_lam_steps: int = 200,
    deadline: float = math.inf,
    coarse: int = 2000,
) -> LagrangianResult:
    """Find the multiplier whose Lagrangian maximiser meets ``risk <= eps`` with equality.

    The barrier weight is lowered in stages; at each stage the multiplier is re-bracketed
    around the previous one and refined by the Illinois method, every maximisation warm
    started from the nearest previous maximiser, so that each costs a few Newton steps.

    Parameters
    ----------
    problem : DistanceProblem
        The budget must be binding (the nearest profile is infeasible) and feasible (the
        retreat profile meets it); :func:`optnav.continuous.solve_continuous` checks both.
    start : (N+1,) ndarray, optional
        A feasible profile to start from (e.g. the best discrete plan); blended with an
        interior point so that the barrier is finite.
    lam0 : float, optional
        Initial multiplier guess.
    tol : float
        Final stage: stop when ``lam*(eps - risk) <= tol * value`` on the feasible side.
    max_lam_steps : int
        Multiplier values tried at most (all stages together).
    deadline : float
        ``time.perf_counter()`` deadline.
    coarse : int
        Above this many samples, first solve the same window with ``N/10`` samples (and so
        on recursively), interpolate its samples and scale its multiplier by the sample
        ratio: the fine solve then starts a few barrier stages from the end.

    Returns
    -------
    LagrangianResult
        The best budget-feasible maximiser found at the final barrier weight.

    Raises
    ------
    SolverError
        If no budget-feasible maximiser was found.
    """
    p = problem
    N = p.N
    r = rate_limit(p)
    obj = _Lagrangian(p)
    k = np.arange(1, N + 1, dtype=float)
    interior = p.d0 + 0.5 * r * k
    warm_levels = None
    coarse_its = 0
    if N > coarse and start is None:
        sub = solve_budget(p.replace(N=max(coarse // 2, N // 10)), tol=max(tol, 1e-9),
                           deadline=deadline, coarse=coarse)
        start = np.interp(p.times, np.linspace(0.0, p.T, sub.x.size), sub.x)
        lam0 = sub.lam * N / (sub.x.size - 1)
        warm_levels = 4
        coarse_its = sub.iterations
    y = interior if start is None else 0.9 * np.asarray(start, float)[1:] + 0.1 * interior
    slope = float(abs(p.reception.derivative(np.array([p.d0]))[0])) + 1e-300
    value_scale = float(np.sum(p.reception(interior))) + 1e-300
    floor = 1e-14 * value_scale
    mus = [1e-2 * slope * r]
    mu_end = 1e-13 * value_scale / (3 * N)
    while mus[-1] > mu_end:
        mus.append(max(mu_end, mus[-1] / 100.0))
    if warm_levels is not None:
        mus = mus[-warm_levels:]
    if lam0 is None or not lam0 > 0:
        dC = abs(float(p.risk.derivative(np.array([p.d0]))[0])) + 1e-300
        lam0 = slope / (p.delta * dC)

    total_its = coarse_its
    steps = 0
    lam = lam0
    best: tuple[float, FloatArray, float, float] | None = None
    for stage, mu in enumerate(mus):
        final = stage == len(mus) - 1
        pts: dict[float, tuple[FloatArray, float, float]] = {}
        moved: list[bool] = []

        def at(
            lam_: float,
            mu_: float = mu,
            pts: dict[float, tuple[FloatArray, float, float]] = pts,
            moved: list[bool] = moved,
            y_first: FloatArray = y,
        ) -> tuple[float, float]:
            nonlocal total_its, steps
            ref = min(pts, key=lambda q: abs(q - lam_)) if pts else None
            y0 = y_first if ref is None else pts[ref][0]
            ys, its = _center(obj, y0, lam_, mu_, floor, deadline)
            total_its += its
            steps += 1
            x = np.concatenate([[p.d0], ys])
            R = math.fsum(tent_risk(p, x[:-1], x[1:]))
            V = math.fsum(p.reception(x))
            pts[lam_] = (ys, R, V)
            moved.append(its > 1)
            return R - p.eps, V

        f, V = at(lam)
        lo: tuple[float, float] | None = (lam, f) if f > 0 else None
        hi: tuple[float, float] | None = (lam, f) if f <= 0 else None
        factor = 1.0 + 1e-4 if (stage or warm_levels) else 2.0
        grow = 4.0 if (stage or warm_levels) else 1.0
        expansions = 0
        while (lo is None or hi is None) and steps < max_lam_steps and expansions < 40:
            expansions += 1
            lam = lam * factor if hi is None else lam / factor
            factor = min(factor * grow, 64.0)
            f, V = at(lam)
            if f > 0:
                lo = (lam, f)
            else:
                hi = (lam, f)
        if lo is None or hi is None:
            break
        rtol = tol if final else 1e-6
        side = 0
        while steps < max_lam_steps and time.perf_counter() < deadline:
            lam_h, f_h = hi
            Vh = pts[lam_h][2]
            if lam_h * (-f_h) <= rtol * Vh:
                break
            (l1, f1), (l2, f2) = lo, hi
            new = l1 - f1 * (l2 - l1) / (f2 - f1)
            if not (min(l1, l2) < new < max(l1, l2)):
                new = 0.5 * (l1 + l2)
            if abs(l2 - l1) <= 1e-13 * max(l1, l2) or (len(moved) >= 3 and not any(moved[-3:])):
                break  # the maximiser no longer moves at this precision
            f, V = at(new)
            if f > 0:
                lo = (new, f)
                if side == 1:  # Illinois: halve the retained end's residual
                    hi = (hi[0], 0.5 * hi[1])
                side = 1
            else:
                hi = (new, f)
                if side == -1:
                    lo = (lo[0], 0.5 * lo[1])
                side = -1
        lam = hi[0]
        y = pts[lam][0]
        if final:
            ys, R, V = pts[lam]
            xb = np.concatenate([[p.d0], ys])
            xo = np.concatenate([[p.d0], pts[lo[0]][0]])
            xb, R, V = _polish(p, xb, xo)
            best = (lam, xb, R, V)
    if best is None:
        raise SolverError(
            "newton", "budget-not-met",
            f"the multiplier search did not bracket the budget (last multiplier {lam:.6g})",
        )
    lam_b, xb, Rb, Vb = best
    return LagrangianResult(
        x=xb, lam=lam_b, risk=Rb, value=Vb, iterations=total_its, lam_steps=steps,
        converged=lam_b * (p.eps - Rb) <= tol * Vb,
    )
