"""Warm re-solve of a slightly changed window: Newton on the budget KKT system, O(N) per step.

For model-predictive use: the window is solved again after a small change of ``d0`` and
``eps``, from the previous plan (samples and budget multiplier). Instead of the cold route's
nested search (barrier stages, a multiplier bracket, a Lagrangian maximisation per
multiplier), one Newton iteration moves the samples *and* the multiplier together on the
first-order conditions of

    max sum_k P(x_k) + mu * barrier(x)   s.t.   R(x) = eps

(``R`` the exact tent risk, the barrier on the rate and ``D1`` slacks), with ``mu`` lowered
by a fixed factor per step from a small value to a final one. The Jacobian is a tridiagonal
block bordered by the budget gradient: one banded Cholesky solve with two right-hand sides
per step. A step is rejected (halved) when it leaves the polytope or makes the KKT residual
grow; the iteration stops after a few steps at the final ``mu`` once the residual is at the
rounding level, or reports failure (the caller then runs the cold route).

The result is a local stationary point; nothing here claims optimality. The caller
certifies it (:func:`~optnav.solvers.continuous.certificate.certify`) and makes it
admissible (:func:`~optnav.solvers.continuous.reduction.repair`).
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from optnav._types import FloatArray
from optnav.problem import DistanceProblem
from optnav.solvers._jit import HAVE_NUMBA, jit
from optnav.solvers.continuous.backends.newton import _Lagrangian
from optnav.solvers.continuous.backends.result import LocalResult
from optnav.solvers.continuous.reduction import rate_limit, tent_risk

__all__ = ["HAVE_NUMBA", "estimate_multiplier", "pull_to_budget", "shift_start", "solve_warm"]

@jit
def _ldl_solve2(a: FloatArray, b: FloatArray, r1: FloatArray, r2: FloatArray
                ) -> tuple[FloatArray, FloatArray, bool]:
    """Solve ``M u = r1`` and ``M v = r2`` for the symmetric tridiagonal ``M`` (diagonal
    ``a`` (n,), off-diagonal ``b`` (n-1,)) by ``LDL^T``; ``ok`` is False unless ``M`` is
    positive definite (then ``u``, ``v`` are meaningless)."""
    n = a.size
    d = np.empty(n)
    ell = np.empty(n)
    u = r1.copy()
    v = r2.copy()
    d[0] = a[0]
    if not d[0] > 0.0:
        return u, v, False
    for i in range(1, n):
        ell[i] = b[i - 1] / d[i - 1]
        d[i] = a[i] - ell[i] * b[i - 1]
        if not d[i] > 0.0:
            return u, v, False
        u[i] -= ell[i] * u[i - 1]
        v[i] -= ell[i] * v[i - 1]
    u[n - 1] /= d[n - 1]
    v[n - 1] /= d[n - 1]
    for i in range(n - 2, -1, -1):
        u[i] = u[i] / d[i] - ell[i + 1] * u[i + 1]
        v[i] = v[i] / d[i] - ell[i + 1] * v[i + 1]
    return u, v, True


def _solve2(a: FloatArray, b: FloatArray, r1: FloatArray, r2: FloatArray
            ) -> tuple[FloatArray, FloatArray] | None:
    """Two solves with the positive definite tridiagonal ``M`` (see :func:`_ldl_solve2`);
    ``None`` when ``M`` is not positive definite."""
    if HAVE_NUMBA or a.size == 1:
        u, v, ok = _ldl_solve2(a, b, r1, r2)
        return (u, v) if ok else None
    A = np.empty((2, a.size))
    A[1] = a
    A[0, 0] = 0.0
    A[0, 1:] = b
    try:
        from scipy.linalg import solveh_banded  # first use: import optnav stays light

        sol = solveh_banded(A, np.stack([r1, r2], axis=1), lower=False, check_finite=False)
    except np.linalg.LinAlgError:
        return None
    return sol[:, 0], sol[:, 1]


def shift_start(problem: DistanceProblem, x: FloatArray) -> FloatArray:
    """Previous samples moved to the new ``d0``: same steps, rates clipped, ``D1`` enforced.

    Parameters
    ----------
    problem : DistanceProblem
    x : (N+1,) ndarray
        Samples of the previous plan, metres (``x[0]`` may differ from ``problem.d0``).

    Returns
    -------
    (N+1,) ndarray
        Samples, metres, with ``x[0] = d0``, every step within ``h*delta`` and every sample at
        least ``D1``; the budget is *not* enforced (the warm Newton moves onto it).
    """
    r = rate_limit(problem)
    steps = np.clip(np.diff(np.asarray(x, dtype=float)), -r, r)
    y = problem.d0 + np.concatenate([[0.0], np.cumsum(steps)])
    if float(np.min(y)) < problem.D1:
        for k in range(1, y.size):
            y[k] = max(problem.D1, y[k - 1] + steps[k - 1])
    return y


def _interior(problem: DistanceProblem, x: FloatArray, weight: float) -> FloatArray:
    """``x_1..x_N`` (N,) blended toward a strictly interior profile by ``weight`` in (0, 1)."""
    r = rate_limit(problem)
    k = np.arange(1, problem.N + 1, dtype=float)
    inner = np.maximum(problem.d0, problem.D1 + r) + 0.5 * r * k
    return (1.0 - weight) * x[1:] + weight * inner


class _KKT:
    """Primal-dual Newton system of the budget KKT conditions in ``(y, lam, z)``.

    ``y = x_1..x_N``; the inequalities are the opening and closing rate slacks and the ``D1``
    slacks (N each), ``c(y) > 0``, with duals ``z > 0`` (3N,) and the perturbed
    complementarity ``z*c = mu``. Eliminating ``dz`` leaves a tridiagonal matrix (the model
    curvature, the budget's tent-risk curvature and the weights ``z/c``) bordered by the
    budget gradient.
    """

    def __init__(self, problem: DistanceProblem) -> None:
        self.p = problem
        self.obj = _Lagrangian(problem)
        self.N = problem.N

    def slacks(self, y: FloatArray) -> FloatArray:
        """Opening, closing and ``D1`` slacks stacked, (3N,), metres."""
        return np.concatenate(self.obj.slacks(y))

    def slack_change(self, dy: FloatArray) -> FloatArray:
        """Change of the stacked slacks (3N,) along ``dy`` (N,) (the slacks are affine)."""
        dd = np.diff(np.concatenate([[0.0], dy]))
        return np.concatenate([-dd, dd, dy])

    def _apply(self, g: FloatArray, w: FloatArray) -> None:
        """Add ``sum_i w_i grad c_i`` to ``g`` (N,) in place, ``w`` stacked (3N,)."""
        N = self.N
        bd = w[N:2 * N] - w[:N]
        g += bd + w[2 * N:]
        g[:-1] -= bd[1:]

    def prepare(self, y: FloatArray, lam: float, z: FloatArray) -> _Point | None:
        """Everything a Newton direction at ``(y, lam, z)`` needs (see :class:`_Point`);
        ``None`` when the condensed matrix is not positive definite."""
        p, o, N = self.p, self.obj, self.N
        c = self.slacks(y)
        x = o.full(y)
        ga, gb, haa, hbb, hab = o._risk_derivatives(x)
        g_r = gb.copy()
        g_r[:-1] += ga[1:]
        dP = p.reception.derivative(y) - lam * g_r
        res = dP.copy()
        self._apply(res, z)  # true stationarity residual
        wq = z / c
        bq = wq[:N] + wq[N:2 * N]
        diag = p.reception.second_derivative(y) - lam * hbb - bq - wq[2 * N:]
        diag[:-1] -= lam * haa[1:] + bq[1:]
        off = -lam * hab[1:] + bq[1:]
        F2 = math.fsum(o._risk_terms(x)) - p.eps
        # the budget column once: M v = g_r
        sol = _solve2(-diag, -off, g_r, g_r)
        if sol is None:
            return None
        v = sol[0]
        denom = float(g_r @ v)
        if not denom > 0:
            return None
        return _Point(c, z, dP, g_r, -diag, -off, v, denom, float(np.max(np.abs(res))), F2)

    def direction(self, pt: _Point, target: FloatArray
                  ) -> tuple[FloatArray, float, FloatArray] | None:
        """Newton direction ``(dy, dlam, dz)`` for the complementarity target ``z*c = target``
        (3N,) (``mu`` plus a Mehrotra correction); ``None`` if the solve fails."""
        g = pt.dP.copy()
        self._apply(g, target / pt.c)
        sol = _solve2(pt.a, pt.b, g, pt.g_r)
        if sol is None:
            return None
        u = sol[0]
        dlam = (float(pt.g_r @ u) + pt.F2) / pt.denom
        dy = u - dlam * pt.v
        dz = (target - pt.z * pt.c) / pt.c - (pt.z / pt.c) * self.slack_change(dy)
        return dy, dlam, dz


class _Point(NamedTuple):
    """The linearisation at one iterate: slacks ``c`` and duals ``z`` (3N,), the model part
    ``dP`` of the stationarity (N,), the budget gradient ``g_r`` (N,), the condensed matrix
    (diagonal ``a`` (N,), off-diagonal ``b`` (N-1,)), ``v = M^-1 g_r``, ``g_r.v``, the
    stationarity residual (max norm) and the budget residual ``R - eps``."""

    c: FloatArray
    z: FloatArray
    dP: FloatArray
    g_r: FloatArray
    a: FloatArray
    b: FloatArray
    v: FloatArray
    denom: float
    res: float
    F2: float


def _fraction_np(s: FloatArray, ds: FloatArray, tau: float = 0.995) -> float:
    """Largest step (at most 1) keeping ``s + alpha*ds > 0`` (fraction ``tau`` of the boundary)."""
    neg = ds < 0
    if not neg.any():
        return 1.0
    return min(1.0, tau * float(np.min(-s[neg] / ds[neg])))


@jit
def _fraction_jit(s: FloatArray, ds: FloatArray, tau: float = 0.995) -> float:
    """:func:`_fraction_np` as one compiled loop."""
    alpha = 1.0
    for i in range(s.size):
        if ds[i] < 0.0:
            a = -tau * s[i] / ds[i]
            if a < alpha:
                alpha = a
    return alpha


_fraction = _fraction_jit if HAVE_NUMBA else _fraction_np


def solve_warm(
    problem: DistanceProblem,
    start: FloatArray,
    lam0: float,
    *,
    tol: float = 1e-9,
    max_steps: int = 30,
    deadline: float = math.inf,
) -> LocalResult:
    """Primal-dual Newton on the budget KKT system from a nearby solution.

    Parameters
    ----------
    problem : DistanceProblem
        The budget must bind (the nearest profile exceeds ``eps``).
    start : (N+1,) ndarray
        Samples near the solution, metres, with ``start[0] = d0`` and inside the rate/``D1``
        polytope (e.g. :func:`shift_start` of the previous plan); the budget need not hold.
    lam0 : float
        The previous multiplier of the budget (``> 0``), units of ``P`` per unit of risk.
    tol : float
        Relative accuracy: stop when the complementarity ``sum z*c`` is below
        ``1e-2 * tol * value``, the budget residual below ``1e-3 * tol * eps`` and the
        stationarity residual below ``1e-9`` times the largest ``|P'|``.
    max_steps : int
        Newton steps at most.
    deadline : float
        ``time.perf_counter()`` value after which the iteration stops (failure).

    Returns
    -------
    LocalResult
        ``x`` (N+1,) samples (not repaired: the risk may exceed ``eps`` at the rounding
        level), ``lam`` the multiplier, ``risk`` the tent risk of ``x``; ``success`` when the
        three residuals reached their targets.
    """
    p = problem
    N = p.N
    kkt = _KKT(p)
    y = _interior(p, np.asarray(start, dtype=float), 1e-2)
    lam = float(lam0)
    r = rate_limit(p)
    value_scale = float(np.sum(p.reception(y))) + 1e-300
    slope = float(np.max(np.abs(p.reception.derivative(y)))) + 1e-300
    gap_end = 1e-2 * tol * value_scale / (3 * N)  # mean complementarity
    mu = 1e-3 * slope * r
    z = mu / kkt.slacks(y)
    scale_g = 1e-9 * slope
    scale_r = 1e-3 * tol * p.eps
    its, ok = 0, False
    n3 = 3 * N
    while its < max_steps:
        its += 1
        pt = kkt.prepare(y, lam, z)
        if pt is None or time.perf_counter() > deadline:
            break
        gap = float(z @ pt.c) / n3
        if pt.res <= scale_g and abs(pt.F2) <= scale_r and gap <= gap_end:
            ok = True
            break
        # Mehrotra: an affine predictor, then a centred and corrected step
        aff = kkt.direction(pt, np.zeros(n3))
        if aff is None:
            break
        dc_a = kkt.slack_change(aff[0])
        a_pa, a_da = _fraction(pt.c, dc_a, 1.0), _fraction(z, aff[2], 1.0)
        gap_aff = float((z + a_da * aff[2]) @ (pt.c + a_pa * dc_a)) / n3
        mu = max(0.1 * gap_end, gap * min(1.0, gap_aff / max(gap, 1e-300)) ** 3)
        d = kkt.direction(pt, mu - aff[2] * dc_a)
        if d is None:
            break
        dy, dlam, dz = d
        a_p = _fraction(pt.c, kkt.slack_change(dy))
        a_d = _fraction(z, dz)
        if abs(dlam) > 0.5 * lam:  # damp: the multiplier moves by at most half its value
            a_p = min(a_p, 0.5 * lam / abs(dlam))
        y, lam, z = y + a_p * dy, lam + a_p * dlam, z + a_d * dz
    x = kkt.obj.full(y)
    R = math.fsum(kkt.obj._risk_terms(x))
    V = math.fsum(p.reception(x))
    status = "converged" if ok else "stopped"
    return LocalResult(x=x, fun=V, lam=lam, nit=its, success=ok, status=status,
                       message=f"warm-newton:{status} ({its} steps)", risk=R)


def pull_to_budget(problem: DistanceProblem, x: FloatArray, risk: float,
                   retreat: FloatArray, retreat_risk: float,
                   target: float | None = None) -> FloatArray | None:
    """Samples moved toward the retreat profile just enough to meet the budget.

    For a convex risk ``C`` the tent risk of each piece is convex in its two samples, so
    along the segment from ``x`` to ``retreat`` the risk lies below the chord and the
    fraction ``(risk - eps)/(risk - retreat_risk)`` (slightly enlarged) meets the budget. For
    any model the fraction is checked on the exact tent risk and doubled until it does.

    Parameters
    ----------
    problem : DistanceProblem
    x : (N+1,) ndarray
        Samples inside the rate/``D1`` polytope, metres.
    risk : float
        Tent risk of ``x``.
    retreat, retreat_risk : (N+1,) ndarray, float
        The least-risk (retreat) profile and its risk (``<= eps``).
    target : float, optional
        The risk to meet (default ``eps``; a little below it leaves room for the chords
        that replace tiny tents in the plan's knots).

    Returns
    -------
    (N+1,) ndarray or None
        ``x`` itself when it meets the target; ``None`` if no fraction up to 1 did.
    """
    eps = problem.eps if target is None else max(target, retreat_risk)
    if risk <= eps:
        return x
    room = max(risk - retreat_risk, 1e-300)
    frac = min(1.0, (risk - eps) / room * (1.0 + 1e-9) + 1e-15)
    for _ in range(60):
        y = (1.0 - frac) * x + frac * retreat
        if math.fsum(tent_risk(problem, y[:-1], y[1:])) <= eps:
            return y
        if frac >= 1.0:
            return None
        frac = min(1.0, 2.0 * frac)
    return None


def estimate_multiplier(problem: DistanceProblem, x: FloatArray) -> float:
    """Least-squares budget multiplier at samples ``x`` (N+1,): ``lam`` minimising
    ``|grad P - lam * grad R|`` over ``x_1..x_N`` (a starting guess, nothing more)."""
    obj = _Lagrangian(problem)
    ga, gb, _haa, _hbb, _hab = obj._risk_derivatives(np.asarray(x, dtype=float))
    g_r = gb.copy()
    g_r[:-1] += ga[1:]
    g_p = problem.reception.derivative(np.asarray(x, dtype=float)[1:])
    den = float(g_r @ g_r)
    return float(g_p @ g_r) / den if den > 0 else math.nan
