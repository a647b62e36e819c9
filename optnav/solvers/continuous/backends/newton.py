"""Lagrangian barrier-Newton solver of the reduced problem, O(N) per iteration.

For a multiplier ``lam >= 0`` it maximises the Lagrangian

    L_lam(x) = sum_k P(x_k) - lam * sum_k c(x_k, x_{k+1})

over the rate/D1 polytope with a logarithmic barrier. The Hessian of ``L_lam`` and of the
barrier is tridiagonal (each piece couples two neighbours), so every Newton step is one
banded Cholesky solve (``scipy.linalg.solveh_banded``), O(N) time and memory; no modelling
layer, no matrix of size N^2, nothing rebuilt per step. The outer loop moves ``lam`` by a
safeguarded secant (Illinois) search until the risk of the maximiser meets the budget.

When ``L_lam`` is concave (checked and used by :mod:`optnav.solvers.continuous.certificate`) the
maximiser with ``risk = eps`` is the global optimum; otherwise the result is a stationary
point and the certificate says how far from optimal it may be.
"""

from __future__ import annotations

import math
import time

import numpy as np

from optnav._types import FloatArray
from optnav.errors import SolverError
from optnav.models.exponential import ExponentialReception
from optnav.models.paper import ReciprocalReception
from optnav.problem import DistanceProblem
from optnav.solvers.continuous.backends import newton_kernels as _nk
from optnav.solvers.continuous.backends.newton_kernels import HAVE_NUMBA as HAVE_KERNELS
from optnav.solvers.continuous.backends.result import LocalResult
from optnav.solvers.continuous.reduction import rate_limit, tent_risk, tent_risk_gradient, tent_risk_hessian

__all__ = ["solve_budget"]


class _Lagrangian:
    """Value, gradient and tridiagonal Hessian of ``L_lam + mu * barrier`` in ``x_1..x_N``.

    Parameters
    ----------
    problem : DistanceProblem
    surrogate : bool, default False
        With a risk ``s/d`` whose ``D2`` the profiles can reach, use the closed form
        ``s/d`` everywhere anyway (``fast``): it over-estimates the risk of tents above
        ``D2`` (where ``C = 0``), so a maximiser of this Lagrangian is a valid primal
        candidate whose exact risk the caller measures; exact wherever the profile stays
        below ``D2 - r/2``. Used by :func:`solve_budget` for long horizons whose optimum
        keeps away from ``D2``.
    """

    def __init__(self, problem: DistanceProblem, surrogate: bool = False) -> None:
        self.p = problem
        self.r = rate_limit(problem)
        self.d0 = problem.d0
        # Fast path: a risk s/d (reciprocal_scale) with D2 out of reach (apexes stay below
        # d_max + r/2): closed-form logarithms and derivatives of the tent risk.
        s = problem.risk.reciprocal_scale
        self.exact = s is not None and problem.d_max + self.r < problem.D2
        self.surrogate = bool(surrogate and s is not None and not self.exact)
        self.fast = self.exact or self.surrogate
        self.s_h = s / problem.h if s is not None and self.fast else 0.0
        # Compiled centring (newton_kernels): the fast path with the paper's reception or an
        # exponential one. ``compiled`` keeps its meaning (exact closed form, compiled);
        # ``kernel`` also covers the surrogate.
        P = problem.reception
        kinds = {ReciprocalReception: _nk.RECEPTION_RECIPROCAL,
                 ExponentialReception: _nk.RECEPTION_EXPONENTIAL}
        self.kind = kinds.get(type(P), -1)
        self.kernel = bool(self.fast and HAVE_KERNELS and self.kind >= 0)
        self.compiled = bool(self.kernel and self.exact)
        if isinstance(P, ReciprocalReception):
            self.P_offset, self.P_scale = float(P.offset), float(P.scale)
        elif isinstance(P, ExponentialReception):
            self.P_offset, self.P_scale = float(P.length), float(P.p0)
        else:
            self.P_offset, self.P_scale = 0.0, 0.0

    def _risk_terms(self, x: FloatArray) -> FloatArray:
        """Tent risk of each piece of the samples ``x`` (N+1,), shape (N,)."""
        if self.fast:
            a, b = x[:-1], x[1:]
            d = b - a
            return self.s_h * (np.log1p(0.5 * (self.r + d) / a) + np.log1p(0.5 * (self.r - d) / b))
        return tent_risk(self.p, x[:-1], x[1:])

    def _risk_derivatives(
        self, x: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(c_a, c_b, c_aa, c_bb, c_ab)`` of each piece of ``x`` (N+1,), each (N,)."""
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
        """Samples ``(d0, y)`` (N+1,) from the free samples ``y = x_1..x_N``."""
        return np.concatenate([[self.d0], y])

    def slacks(self, y: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Slacks of the rate bounds (opening, closing; N each) and of ``x >= D1`` (N), metres."""
        x = self.full(y)
        d = np.diff(x)
        return self.r - d, self.r + d, y - self.p.D1

    def value(self, y: FloatArray, lam: float, mu: float) -> float:
        """``L_lam + mu * barrier`` at ``y`` (N,); ``-inf`` outside the open polytope."""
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
    if HAVE_KERNELS:  # the compiled LDL^T with the same shift rule (no scipy import)
        dy, dd, ell = np.empty(n), np.empty(n), np.empty(n)
        shift_out = np.zeros(1)
        if _nk.direction(g, diag, off, dy, dd, ell, shift_out):
            return dy, float(shift_out[0])
        raise SolverError("newton", "hessian-regularisation-failed",
                          "could not make the Newton matrix definite")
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
            from scipy.linalg import solveh_banded  # first use: import optnav stays light

            return solveh_banded(B, g, lower=False, check_finite=False), shift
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


def _center(
    obj: _Lagrangian, y: FloatArray, lam: float, mu: float, floor: float, deadline: float,
    max_steps: int = 200,
) -> tuple[FloatArray, int]:
    """Newton steps at fixed ``(lam, mu)`` until the decrement is below ``floor``."""
    if obj.kernel:
        return _center_compiled(obj, y, lam, mu, floor, deadline, max_steps)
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


#: Compiled Newton steps between two deadline checks.
_CHUNK = 8


def _center_compiled(
    obj: _Lagrangian, y: FloatArray, lam: float, mu: float, floor: float, deadline: float,
    max_steps: int,
) -> tuple[FloatArray, int]:
    """:func:`_center` by :func:`~.newton_kernels.center_steps`, the deadline checked every
    :data:`_CHUNK` steps (the numpy path checks it after every step)."""
    p = obj.p
    args = (float(p.d0), float(obj.r), float(obj.s_h), float(p.D1), obj.P_offset, obj.P_scale,
            float(lam), float(mu))
    y = np.ascontiguousarray(y, dtype=float)
    F = _nk.objective(y, *args, obj.kind)
    its = 0
    while its < max_steps:
        y, F, steps, centred, failed = _nk.center_steps(
            y, F, *args, float(floor), min(_CHUNK, max_steps - its), obj.kind)
        its += steps
        if failed:
            raise SolverError("newton", "hessian-regularisation-failed",
                              "could not make the Newton matrix definite")
        if centred or time.perf_counter() > deadline:
            break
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
    with np.errstate(over="ignore", invalid="ignore"):  # a huge direction: not finite, centred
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


def _sum(v: FloatArray) -> float:
    """The sum of ``v`` (n,): compiled compensated summation (within an ulp of
    :func:`math.fsum` here, several times faster at large n), or :func:`math.fsum`."""
    if HAVE_KERNELS:
        return float(_nk.compensated_sum(np.ascontiguousarray(v, dtype=float)))
    return math.fsum(v)


def _polish(p: DistanceProblem, x_in: FloatArray, x_out: FloatArray) -> tuple[FloatArray, float, float]:
    """Move from a within-budget point toward an over-budget one while the budget holds.

    The segment lies in the (convex) rate/D1 polytope; the largest admissible fraction is
    found by bisection on the exact tent risk, so the result is feasible by construction.
    """
    def risk(x: FloatArray) -> float:
        return _sum(tent_risk(p, x[:-1], x[1:]))

    # Illinois (regula falsi with the retained end's residual halved) on the fraction: the
    # feasible end ``lo`` is kept, and it stops once the bracket is as narrow as 50
    # bisections would leave it or the budget is met to 1e-15 (5-12 risk evaluations where
    # bisection took 50: 2.5 s of a 15 s solve at N = 1e6)
    lo, hi = 0.0, 1.0
    f_lo, f_hi = risk(x_in) - p.eps, risk(x_out) - p.eps
    if f_hi <= 0.0:
        lo = hi = 1.0
    side = 0
    for _ in range(60):
        if hi - lo <= 2.0 ** -50 or -f_lo <= 1e-15 * p.eps:
            break
        mid = lo - f_lo * (hi - lo) / (f_hi - f_lo) if f_hi > f_lo else 0.5 * (lo + hi)
        if not lo < mid < hi:
            mid = 0.5 * (lo + hi)
        f_mid = risk((1 - mid) * x_in + mid * x_out) - p.eps
        if f_mid <= 0.0:
            lo, f_lo = mid, f_mid
            if side == -1:
                f_hi *= 0.5
            side = -1
        else:
            hi, f_hi = mid, f_mid
            if side == 1:
                f_lo *= 0.5
            side = 1
    x = (1 - lo) * x_in + lo * x_out
    V = _sum(p.reception(x))
    if V < _sum(p.reception(x_in)):
        x = x_in
        V = _sum(p.reception(x))
    return x, risk(x), V


#: A maximiser at one multiplier: ``x_1..x_N`` (N,) metres, its exact risk and ``sum P``.
_Point = tuple[FloatArray, float, float]
#: One end of a multiplier bracket: ``(lam, risk - eps)`` of its maximiser.
_End = tuple[float, float]


class _Search:
    """What every Lagrangian maximisation of one :func:`solve_budget` call shares.

    Attributes
    ----------
    iterations : int
        Newton steps so far (those of the coarse solve included).
    steps : int
        Maximisations so far (multiplier values tried, all stages together).
    """

    def __init__(self, problem: DistanceProblem, floor: float, deadline: float,
                 max_lam_steps: int, iterations: int, max_newton_steps: int | None = None,
                 surrogate: bool = False) -> None:
        self.p = problem
        self.obj = _Lagrangian(problem, surrogate=surrogate)
        self.floor = floor
        self.deadline = deadline
        self.max_lam_steps = max_lam_steps
        self.iterations = iterations
        self.max_newton_steps = max_newton_steps
        self.steps = 0


class _Stage:
    """The multiplier search at one barrier weight ``mu``: the maximisers found so far."""

    def __init__(self, search: _Search, mu: float, y_first: FloatArray) -> None:
        self.search = search
        self.mu = mu
        self.y_first = y_first
        self.pts: dict[float, _Point] = {}
        self.moved: list[bool] = []  # per maximisation: did Newton take more than one step

    def at(self, lam: float) -> float:
        """Maximise ``L_lam`` (warm started at the nearest multiplier tried); ``risk - eps``."""
        s, p = self.search, self.search.p
        ref = min(self.pts, key=lambda q: abs(q - lam)) if self.pts else None
        y0 = self.y_first if ref is None else self.pts[ref][0]
        ys, its = _center(s.obj, y0, lam, self.mu, s.floor, s.deadline)
        s.iterations += its
        if s.max_newton_steps is not None and s.iterations > s.max_newton_steps:
            raise SolverError("newton", "step-limit",
                              f"more than {s.max_newton_steps} Newton steps (multiplier {lam:.6g})")
        s.steps += 1
        x = np.concatenate([[p.d0], ys])
        R = _sum(tent_risk(p, x[:-1], x[1:]))
        V = _sum(p.reception(x))
        self.pts[lam] = (ys, R, V)
        self.moved.append(its > 1)
        return R - p.eps


def _coarse_solution(p: DistanceProblem, tol: float, deadline: float, coarse: int,
                     max_newton_steps: int | None = None,
                     surrogate: bool = False) -> tuple[FloatArray, float, int]:
    """Solve the window with ``N/10`` samples: interpolated start (N+1,), scaled multiplier
    (the risk per sample scales with the sample spacing) and its Newton steps."""
    sub = solve_budget(p.replace(N=max(coarse // 2, p.N // 10)), tol=max(tol, 1e-9),
                       deadline=deadline, coarse=coarse, max_newton_steps=max_newton_steps,
                       surrogate=surrogate)
    start = np.interp(p.times, np.linspace(0.0, p.T, sub.x.size), sub.x)
    return start, sub.lam * p.N / (sub.x.size - 1), sub.nit


def _schedule(p: DistanceProblem, start: FloatArray | None, lam0: float | None,
              warm_levels: int | None, approach: bool = False
              ) -> tuple[FloatArray, list[float], float, float]:
    """Set-up: strictly interior start ``x_1..x_N`` (N,), the barrier weights (divided by 100
    per stage, the last ``warm_levels`` only after a coarse solve), the first multiplier and
    the centring floor (units of ``P``).

    The interior point opens at half the rate, or with ``approach`` closes at half the rate
    to ``D1 + max(d0 - D1, r)/2`` and holds there (the surrogate's start: an opening start
    runs ``N r/2`` beyond ``D2`` at long horizons, where ``P'`` is too flat to pull it back
    and the surrogate over-states the risk).
    """
    N = p.N
    r = rate_limit(p)
    k = np.arange(1, N + 1, dtype=float)
    if approach:
        interior = np.maximum(p.d0 - 0.5 * r * k, p.D1 + 0.5 * max(p.d0 - p.D1, r))
    else:
        interior = p.d0 + 0.5 * r * k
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
    return y, mus, lam0, floor


def _bracket(stage: _Stage, lam: float, warm: bool) -> tuple[_End | None, _End | None, float]:
    """Multipliers ``lo`` (risk above ``eps``) and ``hi`` (within it) around ``lam``.

    The step beyond 1 grows 4-fold per expansion from ``1 + 0.05`` (cold start: the
    first multiplier is an estimate from ``P'`` and ``C'`` at ``d0``) or ``1 + 1e-4`` (warm:
    the previous stage's multiplier is close), capped at a factor 64; ``None`` for an end
    not found within the step budget. Also returns the last multiplier tried. (Until this
    rule the warm factor itself was multiplied by 4, ``1.0001 -> 4.0004``: a fine stage whose
    multiplier sat 1e-3 below the coarse one jumped a factor 4 and spent 3 x 200 Newton
    steps getting back; the paper window at N = 1e4 took 1299 steps, now 363.)
    """
    s = stage.search
    f = stage.at(lam)
    lo: _End | None = (lam, f) if f > 0 else None
    hi: _End | None = (lam, f) if f <= 0 else None
    factor = 1.0 + 1e-4 if warm else 1.05
    grow = 4.0
    expansions = 0
    while ((lo is None or hi is None) and s.steps < s.max_lam_steps and expansions < 40
           and time.perf_counter() < s.deadline):
        expansions += 1
        lam = lam * factor if hi is None else lam / factor
        factor = min(1.0 + (factor - 1.0) * grow, 64.0)  # the step beyond 1 grows
        f = stage.at(lam)
        if f > 0:
            lo = (lam, f)
        else:
            hi = (lam, f)
    return lo, hi, lam


def _illinois(stage: _Stage, lo: _End, hi: _End, rtol: float) -> tuple[_End, _End]:
    """Shrink the bracket by the Illinois method until ``lam*(eps - risk) <= rtol*value`` at
    ``hi`` (complementary slackness), the maximiser stops moving, or a limit is hit."""
    s = stage.search
    side = 0
    while s.steps < s.max_lam_steps and time.perf_counter() < s.deadline:
        lam_h, f_h = hi
        Vh = stage.pts[lam_h][2]
        if lam_h * (-f_h) <= rtol * Vh:
            break
        (l1, f1), (l2, f2) = lo, hi
        new = l1 - f1 * (l2 - l1) / (f2 - f1)
        if not (min(l1, l2) < new < max(l1, l2)):
            new = 0.5 * (l1 + l2)
        moved = stage.moved
        if abs(l2 - l1) <= 1e-13 * max(l1, l2) or (len(moved) >= 3 and not any(moved[-3:])):
            break  # the maximiser no longer moves at this precision
        f = stage.at(new)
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
    return lo, hi


def _surrogate_default(p: DistanceProblem, start: FloatArray | None) -> bool:
    """Whether :func:`solve_budget` uses the surrogate by default: a risk ``s/d`` whose ``D2``
    profiles can reach, a reception with a compiled kernel, and ``start`` (N+1,) (if any)
    below ``D2 - h delta``."""
    obj = _Lagrangian(p, surrogate=True)
    if not (obj.surrogate and obj.kernel):
        return False
    return start is None or float(np.max(start)) + obj.r < p.D2


def solve_budget(
    problem: DistanceProblem,
    *,
    start: FloatArray | None = None,
    lam0: float | None = None,
    tol: float = 1e-9,
    max_lam_steps: int = 200,
    max_newton_steps: int | None = None,
    deadline: float = math.inf,
    coarse: int = 2000,
    surrogate: bool | None = None,
) -> LocalResult:
    """Find the multiplier whose Lagrangian maximiser meets ``risk <= eps`` with equality.

    The barrier weight is lowered in stages; at each stage the multiplier is re-bracketed
    around the previous one and refined by the Illinois method, every maximisation warm
    started from the nearest previous maximiser, so that each costs a few Newton steps.

    Parameters
    ----------
    problem : DistanceProblem
        The budget must be binding (the nearest profile is infeasible) and feasible (the
        retreat profile meets it); :func:`~optnav.solvers.continuous.solve_continuous`
        checks both.
    start : (N+1,) ndarray, optional
        A feasible profile to start from, metres (e.g. the best discrete plan); blended with
        an interior point so that the barrier is finite.
    lam0 : float, optional
        Initial multiplier guess.
    tol : float
        Final stage: stop when ``lam*(eps - risk) <= tol * value`` on the feasible side.
    max_lam_steps : int
        Multiplier values tried at most (all stages together).
    max_newton_steps : int, optional
        Newton steps allowed in all (the coarse solves' included); past them
        :class:`SolverError` ``"step-limit"`` (a cheap first attempt gives up early).
    deadline : float
        ``time.perf_counter()`` deadline.
    coarse : int
        Above this many samples, first solve the same window with ``N/10`` samples (and so
        on recursively), interpolate its samples and scale its multiplier by the sample
        ratio: the fine solve then starts a few barrier stages from the end.
    surrogate : bool, optional
        Maximise the closed-form ``s/d`` Lagrangian although profiles reach ``D2``
        (:class:`_Lagrangian`; risks measured exactly), cold, from a start closing toward
        ``D1``. Default: :func:`_surrogate_default`.

    Returns
    -------
    LocalResult
        The best budget-feasible maximiser found at the final barrier weight, moved toward
        the last over-budget maximiser as far as the budget allows; ``risk`` its exact tent
        risk, ``lam_steps`` the maximisations, ``success`` the complementary-slackness test.

    Raises
    ------
    SolverError
        If no budget-feasible maximiser was found.
    """
    p = problem
    if surrogate is None:
        surrogate = _surrogate_default(p, start)
    warm_levels, coarse_its = None, 0
    # The surrogate solves cold: its coarse levels (ten times the rate step per level) let
    # long-horizon tents run so far out that the coarse budget stops binding (the multiplier
    # search fails there), and a coarse start with the last four barrier levels took 475
    # Newton steps at N = 1e6 against 167 cold (26 s against 14-19 s).
    if p.N > coarse and start is None and not surrogate:
        start, lam0, coarse_its = _coarse_solution(p, tol, deadline, coarse, max_newton_steps,
                                                   surrogate)
        warm_levels = 4
    y, mus, lam, floor = _schedule(p, start, lam0, warm_levels,
                                   approach=_Lagrangian(p, surrogate).surrogate)
    search = _Search(p, floor, deadline, max_lam_steps, coarse_its, max_newton_steps,
                     surrogate)
    for i, mu in enumerate(mus):
        if i > 0 and time.perf_counter() > deadline:
            break  # the deadline: the last stage's feasible maximiser stands (not converged)
        stage = _Stage(search, mu, y)
        lo_, hi_, lam = _bracket(stage, lam, warm=bool(i) or warm_levels is not None)
        if lo_ is None or hi_ is None:
            late = time.perf_counter() > deadline
            raise SolverError(
                "newton", "time-limit" if late else "budget-not-met",
                f"the multiplier search did not bracket the budget (last multiplier {lam:.6g})"
                + (" before the deadline" if late else ""),
            )
        lo, hi = _illinois(stage, lo_, hi_, tol if i == len(mus) - 1 else 1e-6)
        lam = hi[0]
        y = stage.pts[lam][0]
    # the final stage's feasible maximiser, pushed toward its over-budget neighbour
    xb, R, V = _polish(p, np.concatenate([[p.d0], y]),
                       np.concatenate([[p.d0], stage.pts[lo[0]][0]]))
    converged = lam * (p.eps - R) <= tol * V
    status = "converged" if converged else "stopped"
    return LocalResult(
        x=xb, fun=V, lam=lam, nit=search.iterations, success=converged, status=status,
        message=f"newton:{status} ({search.steps} multipliers)", risk=R,
        lam_steps=search.steps,
    )
