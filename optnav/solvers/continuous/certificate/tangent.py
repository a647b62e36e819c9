"""Rigorous upper bounds on the optimum of the continuous problem.

Both bounds start from weak duality: for any ``lam >= 0`` and any admissible profile with
samples ``x`` (risk ``R(x) <= eps``),

    sum_k P(x_k) <= sum_k P(x_k) - lam*(R(x) - eps) =: L_lam(x) + lam*eps,

so ``OPT <= lam*eps + max_{x in X} L_lam(x)`` over the rate/D1 polytope ``X`` (the budget
dropped). Each bound over-estimates that maximum rigorously.

``split_tangent_bound`` (any N, built-in smooth models, profiles below ``D2``)
    Split every tent at a time ``s_k`` in its interval: the tent is ``<= a + h*t`` before
    and ``<= b + h*(delta - t)`` after, so ``c(a, b) >= A(a, s_k) + A(b, delta - s_k)``
    with ``A(x, tau) = (G(x + h*tau) - G(x))/h`` for *every* ``s_k`` (equality at the
    apex time). This makes ``L_lam <= sum_k phi_k(x_k)``, separable. Each ``phi_k`` is
    checked concave on the whole reachable interval of ``x_k`` (cell bounds from the
    monotone curvature of the models); a concave function lies below its tangent, and the
    maximum of the resulting linear function over ``X`` is a chain LP solved exactly in
    closed form (D1 handled by weak LP duality with any multipliers ``nu >= 0``). The split
    times are the apex times of the solver's profile, lowered where needed for concavity.
    No solver's reported objective enters the bound.

``budget_grid_bound`` (small N, any non-increasing P and C)
    The same cells with the accumulated risk as a second state (rounded down per piece):
    no multiplier, hence no duality gap, for non-concave Lagrangians (S-shaped P, D2).

``grid_bound`` (small N, any non-increasing P and C, jumps allowed)
    Dynamic programme over a grid of distance cells: for a pair of cells the largest
    ``P`` is at the lower cell edge and the smallest tent risk at the dominating compatible
    pair (``P`` and ``c`` are non-increasing in each argument), and two cells are linked
    when they contain a rate-compatible pair. Every admissible profile maps to a linked
    cell sequence whose cell bounds dominate it, so the DP value is a rigorous bound.

Floating-point error is covered by an explicit margin on every returned bound.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
from numpy.typing import NDArray

from optnav._types import FloatArray
from optnav.problem import DistanceProblem
from optnav.solvers.continuous.reduction import rate_limit, reachable_range, tent_risk

__all__ = ["Bound", "budget_grid_bound", "chain_lp_bound", "grid_bound", "split_tangent_bound"]


#: Relative margin added to every bound for rounding (the sums themselves use math.fsum).
ROUNDING_MARGIN = 1e-11


@dataclasses.dataclass(frozen=True)
class Bound:
    """A rigorous upper bound and how it was obtained.

    Attributes
    ----------
    value : float
        The bound (``inf`` when the method does not apply).
    method : str
        ``"split-tangent"`` or ``"grid"``.
    lam : float
        Multiplier used.
    detail : str
        Why the method did not apply, or its parameters.
    """

    value: float
    method: str
    lam: float
    detail: str = ""


def chain_lp_bound(
    problem: DistanceProblem, g: FloatArray, nu: FloatArray | None = None
) -> float:
    """Upper bound on ``max g.x`` over ``x_0 = d0``, ``|x_{k+1} - x_k| <= h*delta``, ``x >= D1``.

    Weak duality with multipliers ``nu >= 0`` on ``x_k >= D1``: with ``g~ = g + nu`` and
    suffix sums ``S_j = sum_{k >= j} g~_k``,

        g.x <= g~.x - D1*sum(nu) <= d0*S_1 + h*delta*sum_{j=1}^{N} |S_j| - D1*sum(nu),

    the last step being the exact maximum without ``D1`` (each step ``x_{j} - x_{j-1}``
    takes ``+-h*delta`` by the sign of ``S_j``). Exact (the LP optimum) when ``nu`` are
    optimal multipliers, e.g. ``nu = 0`` when the maximiser stays above ``D1``.

    Parameters
    ----------
    problem : DistanceProblem
    g : (N,) ndarray
        Coefficients of ``x_1..x_N``.
    nu : (N,) ndarray, optional
        Multipliers of ``x_k >= D1`` (clipped at 0).

    Returns
    -------
    float
    """
    gg = np.asarray(g, dtype=float)
    nn = np.zeros(gg.shape) if nu is None else np.maximum(np.asarray(nu, dtype=float), 0.0)
    gt = gg + nn
    S = np.cumsum(gt[::-1])[::-1]
    r = rate_limit(problem)
    val = math.fsum([problem.d0 * S[0], r * math.fsum(np.abs(S)), -problem.D1 * math.fsum(nn)])
    err = 1e-13 * (abs(problem.d0 * S[0]) + r * float(np.sum(np.abs(S))) * gg.size
                   + problem.D1 * float(np.sum(nn)))
    return val + err


def _chain_lp_argmax(problem: DistanceProblem, g: FloatArray) -> FloatArray:
    """Maximiser of ``g.x`` over the chain without the D1 constraint, samples (N+1,)."""
    S = np.cumsum(g[::-1])[::-1]
    steps = rate_limit(problem) * np.sign(S)
    return problem.d0 + np.concatenate([[0.0], np.cumsum(steps)])


def _d1_multipliers(problem: DistanceProblem, g: FloatArray) -> FloatArray | None:
    """Multipliers of ``x >= D1`` from an LP solve (HiGHS); only their sign-feasibility matters."""
    try:
        import scipy.sparse as sp
        from scipy.optimize import linprog
    except ImportError:  # pragma: no cover
        return None
    N = g.size
    r = rate_limit(problem)
    D = sp.diags([np.ones(N), -np.ones(N - 1)], [0, -1], shape=(N, N), format="csr")
    b = np.full(N, r)
    b[0] += problem.d0
    b2 = np.full(N, r)
    b2[0] -= problem.d0
    A = sp.vstack([D, -D], format="csr")
    res = linprog(-g, A_ub=A, b_ub=np.concatenate([b, b2]),
                  bounds=[(problem.D1, None)] * N, method="highs")
    if res.status != 0:
        return None
    return np.maximum(np.asarray(res.lower.marginals, dtype=float), 0.0)


def _risk_scale(problem: DistanceProblem) -> float:
    """``s`` of a risk ``C(d) = s/d`` (the callers check the capability first)."""
    s = problem.risk.reciprocal_scale
    if s is None:  # pragma: no cover - guarded by split_tangent_bound
        raise TypeError("the split-tangent bound needs a risk model of the form s/d")
    return s


def _A(problem: DistanceProblem, x: FloatArray, tau: FloatArray) -> FloatArray:
    """Risk ``(G(x + h*tau) - G(x))/h`` of opening at full rate from ``x`` for ``tau`` s."""
    s = _risk_scale(problem)
    h = problem.h
    return (s / h) * np.log1p(h * tau / x)


def _A_prime(problem: DistanceProblem, x: FloatArray, tau: FloatArray) -> FloatArray:
    """``dA/dx = (C(x + h*tau) - C(x))/h = -s*tau/(x*(x + h*tau))``."""
    return -_risk_scale(problem) * tau / (x * (x + problem.h * tau))


def _tau_required(
    problem: DistanceProblem, lam: float, edges: FloatArray
) -> FloatArray:
    """Per distance cell, the opening time ``tau`` making ``P - lam*A(., tau)`` concave there.

    On a cell ``[x0, x1]``: ``P''(x) <= P''(x0)`` and ``A''(x, tau) >= A''(x1, tau)`` (both
    curvatures decrease with distance), and ``A''(x1, tau) = (s/h)(1/x1^2 - 1/(x1+h tau)^2)``
    increases with ``tau``; the returned ``tau`` solves ``lam*A''(x1, tau) = P''(x0)`` (with
    a relative safety factor), ``inf`` when no ``tau`` suffices, 0 when ``P'' <= 0``.
    """
    x0, x1 = edges[:-1], edges[1:]
    q = problem.reception.second_derivative(x0) * (1.0 + 1e-9)
    s = _risk_scale(problem)
    h = problem.h
    out = np.zeros(x0.shape)
    pos = q > 0
    if lam <= 0:
        out[pos] = np.inf
        return out
    arg = 1.0 / x1[pos] ** 2 - q[pos] * h / (lam * s)
    tau = np.full(arg.shape, np.inf)
    ok = arg > 0
    tau[ok] = (1.0 / np.sqrt(arg[ok]) - x1[pos][ok]) / h
    out[pos] = tau * (1.0 + 1e-9)
    return out


def _envelope_at(
    problem: DistanceProblem, lam: float, lo: float, hi: float, tau1: float, tau2: float,
    x_hat: float, points: int = 4097,
) -> tuple[float, float]:
    """Value and slope at ``x_hat`` of a concave majorant of ``phi`` on ``[lo, hi]``.

    ``phi(x) = P(x) - lam*(A(x, tau1) + A(x, tau2))``. The upper hull of ``phi`` on a uniform
    grid, raised by ``P''(lo) * w^2 / 8`` (``phi'' <= P'' <= P''(lo)`` as ``A'' >= 0`` and ``P''``
    decreases; the interpolation error of a function with curvature at most ``c`` on a cell of
    width ``w`` is at most ``c w^2/8``), lies above ``phi`` everywhere on the interval and is
    concave, so its tangent at ``x_hat`` bounds ``phi`` on the interval.
    """
    p = problem
    lo_, hi_ = min(lo, x_hat), max(hi, x_hat)
    if hi_ - lo_ <= 0:
        v = float(p.reception(np.array([x_hat]))[0]) - lam * float(
            (_A(p, np.array([x_hat]), np.array([tau1])) + _A(p, np.array([x_hat]), np.array([tau2])))[0])
        return v, 0.0
    y = np.linspace(lo_, hi_, points)
    f = p.reception(y) - lam * (_A(p, y, np.full(points, tau1)) + _A(p, y, np.full(points, tau2)))
    hull: list[int] = []
    for j in range(points):  # monotone chain, upper hull
        while len(hull) >= 2:
            a, b = hull[-2], hull[-1]
            if (f[b] - f[a]) * (y[j] - y[a]) <= (f[j] - f[a]) * (y[b] - y[a]):
                hull.pop()
            else:
                break
        hull.append(j)
    hx, hf = y[hull], f[hull]
    w = (hi_ - lo_) / (points - 1)
    c = max(0.0, float(p.reception.second_derivative(np.array([lo_]))[0]))
    margin = c * w * w / 8.0 + 1e-12 * (float(np.max(np.abs(f))) + 1.0)
    i = int(np.clip(np.searchsorted(hx, x_hat, side="right") - 1, 0, len(hx) - 2))
    slope = (hf[i + 1] - hf[i]) / (hx[i + 1] - hx[i])
    return float(hf[i] + slope * (x_hat - hx[i]) + margin), float(slope)


def split_tangent_bound(
    problem: DistanceProblem, x_hat: FloatArray, lam: float, *, cells: int = 4096
) -> Bound:
    """Split-tent tangent bound (see the module docstring).

    Parameters
    ----------
    problem : DistanceProblem
    x_hat : (N+1,) ndarray
        Samples of an admissible profile (the solver's answer), metres.
    lam : float
        Multiplier ``>= 0`` of the budget (the solver's).
    cells : int
        Distance cells used for the concavity check.

    Returns
    -------
    Bound
        ``value = inf`` with the reason in ``detail`` when the method does not apply.
    """
    p = problem
    name = "split-tangent"
    if p.risk.reciprocal_scale is None:
        return Bound(math.inf, name, lam, "needs a risk model of the form s/d")
    concave_P = p.reception.concave is True
    if not (concave_P or p.reception.monotone_curvature):
        return Bound(math.inf, name, lam, "needs a reception model with known curvature")
    if not lam >= 0 or not math.isfinite(lam):
        return Bound(math.inf, name, lam, "invalid multiplier")
    N, h, dt = p.N, p.h, p.delta
    r = rate_limit(p)
    lo, hi = reachable_range(p)
    x = np.asarray(x_hat, dtype=float)
    lo = np.minimum(lo, x)
    hi = np.maximum(hi, x)
    if float(np.max(hi)) + r >= p.D2:
        return Bound(math.inf, name, lam, "profiles can reach D2, where the risk jumps")
    # -- split times: apex times of x_hat, lowered (backward pass) for concavity ----------
    s_star = np.clip(0.5 * (dt + np.diff(x) / h), 0.0, dt)
    if concave_P:
        tau_req = np.zeros(N + 1)
    else:
        edges = np.linspace(float(np.min(lo)), float(np.max(hi)), cells + 1)
        tau_cell = _tau_required(p, lam, edges)
        j0 = int(np.clip(np.searchsorted(edges, p.d0, side="right") - 1, 0, cells - 1))
        left = np.maximum.accumulate(tau_cell[: j0 + 1][::-1])[::-1]   # max over j..j0
        right = np.maximum.accumulate(tau_cell[j0:])                    # max over j0..j
        jl = np.clip(np.searchsorted(edges, lo, side="right") - 1, 0, j0)
        jh = np.clip(np.searchsorted(edges, hi, side="left") - 1, j0, cells - 1)
        tau_req = np.maximum(left[jl], right[jh - j0])
    s = s_star.copy()
    # Stages that no split can make concave on their whole range (tau_req > delta) get a
    # concave envelope instead (below); the others are made concave by lowering split times.
    env = np.zeros(N + 1, dtype=bool)
    env[1:] = tau_req[1:] > dt
    req = np.where(env, 0.0, tau_req)
    # stage N: tau = delta - s_{N-1}; stage k: tau = s_k + delta - s_{k-1}
    s[N - 1] = min(s[N - 1], dt - req[N])
    for k in range(N - 1, 0, -1):
        s[k - 1] = min(s[k - 1], s[k] + dt - req[k])
    s = np.clip(s, 0.0, dt)
    tau1 = np.concatenate([s[1:], [0.0]])   # stages 1..N: opening after the sample
    tau2 = dt - s                            # stages 1..N: closing into the sample
    env[1:] |= tau1 + tau2 < req[1:]
    env_idx = np.flatnonzero(env[1:])
    if env_idx.size > 2000:
        return Bound(math.inf, name, lam,
                     f"the Lagrangian is not concave at {env_idx.size} stages at this multiplier")
    xs = x[1:]
    P = p.reception
    A1, A2 = _A(p, xs, tau1), _A(p, xs, tau2)
    phi = P(xs) - lam * (A1 + A2)
    slack = 0.0
    if P.monotone_curvature:
        dP = P.derivative(xs)  # closed form for the built-in models
    else:
        # A user's concave P: its derivative may be numerical, so use secant slopes, which
        # bracket every supergradient of a concave function (sL <= P'(x) <= sR); the
        # half-width, plus their rounding, is paid for over the reachable range of x_k.
        eta = 1e-6 * np.maximum(1.0, np.abs(xs))
        Px = P(xs)
        sR = (Px - P(xs - eta)) / eta
        sL = (P(xs + eta) - Px) / eta
        dP = 0.5 * (sL + sR)
        half = 0.5 * np.abs(sR - sL) + 8.0 * 2.2e-16 * (np.abs(Px) + 1.0) / eta
        reach = np.maximum(xs - lo[1:], hi[1:] - xs)
        slack = math.fsum(half * reach) * (1 + 1e-9)
    g = dP - lam * (_A_prime(p, xs, tau1) + _A_prime(p, xs, tau2))
    if env_idx.size:
        if not P.monotone_curvature:
            return Bound(math.inf, name, lam, "non-concave stages need a built-in reception model")
        phi = phi.copy()
        g = g.copy()
        for i in env_idx:
            phi[i], g[i] = _envelope_at(p, lam, float(lo[i + 1]), float(hi[i + 1]),
                                        float(tau1[i]), float(tau2[i]), float(xs[i]))
    const = float(P(np.array([p.d0]))[0]) - lam * float(_A(p, np.array([p.d0]), np.array([s[0]]))[0])
    # -- exact chain LP of the tangent --------------------------------------------------
    x_lp = _chain_lp_argmax(p, g)
    nu = None
    if float(np.min(x_lp)) < p.D1:
        nu = _d1_multipliers(p, g)
        if nu is None:
            return Bound(math.inf, name, lam, "LP multipliers for D1 unavailable")
    lp = chain_lp_bound(p, g, nu)
    gx = math.fsum(g * xs)
    total = math.fsum([lam * p.eps, const, math.fsum(phi), lp, -gx, slack])
    scale = (lam * p.eps + abs(const) + float(np.sum(np.abs(P(xs)))) + lam * float(np.sum(A1 + A2))
             + abs(lp) + float(np.sum(np.abs(g * xs))))
    return Bound(total + ROUNDING_MARGIN * scale, name, lam,
                 f"{int(np.sum(s < s_star - 1e-15 * dt))} split times lowered, "
                 f"{env_idx.size} stages by concave envelope")


def grid_bound(problem: DistanceProblem, lam: float, *, cells: int | None = None,
               work: float = 4e7) -> Bound:
    """Lagrangian dynamic programme over distance cells (see the module docstring).

    Parameters
    ----------
    problem : DistanceProblem
    lam : float
        Multiplier ``>= 0``.
    cells : int, optional
        Number of distance cells; by default as many as ``work`` element operations allow.
    work : float
        Budget of element operations when ``cells`` is not given.

    Returns
    -------
    Bound
    """
    p = problem
    name = "grid"
    if not lam >= 0 or not math.isfinite(lam):
        return Bound(math.inf, name, lam, "invalid multiplier")
    N = p.N
    r = rate_limit(p)
    lo_all, hi_all = p.D1, p.d_max
    span = hi_all - lo_all
    if cells is None:
        # N * M * (2K + 1) ~ work with K ~ r*M/span
        M = 64
        while True:
            M2 = M * 2
            K2 = math.ceil(r * M2 / span) + 1
            if N * M2 * (2 * K2 + 1) > work or M2 > 200000:
                break
            M = M2
    else:
        M = int(cells)
    edges = np.linspace(lo_all, hi_all, M + 1)
    width = span / M
    K = math.ceil(r / width) + 1
    lower, upper = edges[:-1], edges[1:]
    Pbest = p.reception(lower)
    d0_cell = int(np.clip(np.searchsorted(edges, p.d0, side="right") - 1, 0, M - 1))
    # risk lower bounds for linked cell pairs (i, i+o), independent of the stage
    offs = np.arange(-K, K + 1)
    cmin = np.full((offs.size, M), np.inf)
    idx = np.arange(M)
    for n, o in enumerate(offs):
        j = idx + o
        valid = (j >= 0) & (j < M)
        i_v, j_v = idx[valid], j[valid]
        gapd = np.maximum(lower[j_v] - upper[i_v], lower[i_v] - upper[j_v])
        linked = gapd <= r
        a_hi, b_hi = upper[i_v], upper[j_v]
        a_s = np.minimum(a_hi, b_hi + r)
        b_s = np.minimum(b_hi, a_hi + r)
        c = tent_risk(p, a_s, b_s)
        row = np.full(M, np.inf)
        row[i_v[linked]] = c[linked]
        cmin[n] = row
    # backward DP: V[i] bound on sum_{k' >= k} P - lam * risk from stage k in cell i
    V = Pbest.copy()
    for _ in range(N - 1):
        best = np.full(M, -np.inf)
        for n, o in enumerate(offs):
            j = idx + o
            valid = (j >= 0) & (j < M)
            cand = np.full(M, -np.inf)
            cand[valid] = V[j[valid]] - lam * cmin[n][valid]
            np.maximum(best, cand, out=best)
        V = Pbest + best
    # stage 0: x_0 = d0 exactly
    j = np.arange(M)
    dist = np.maximum(lower - p.d0, p.d0 - upper)
    link = (dist <= r) & (j >= 0)
    a_s = np.minimum(p.d0, upper + r)
    b_s = np.minimum(upper, p.d0 + r)
    c0 = tent_risk(p, a_s, b_s)
    first = np.where(link, V - lam * c0, -np.inf)
    P0 = float(p.reception(np.array([p.d0]))[0])
    val = P0 + float(np.max(first)) + lam * p.eps
    scale = float(np.sum(np.abs(Pbest[:1]))) * (N + 1) + lam * (p.eps + float(np.max(c0[link])) * N)
    _ = d0_cell
    return Bound(val + 1e-10 * abs(scale) + 1e-12 * abs(val) * N, name, lam,
                 f"{M} cells of {width:.3g} m")


def budget_grid_bound(problem: DistanceProblem, *, cells: int = 400, buckets: int = 2000,
                      max_N: int = 200) -> Bound:
    """Dynamic programme over distance cells *and* accumulated risk: no multiplier, no duality gap.

    The state is (cell of ``x_k``, accumulated risk lower bound in units of
    ``beta = eps/buckets``). Each piece adds its cell-pair risk lower bound (as in
    :func:`grid_bound`) *rounded down* to a whole number of units, so the accumulated count
    never exceeds the true risk of any profile mapped to the cell sequence; states above
    ``eps`` are dropped. Every admissible profile therefore survives with a value dominated by
    its cells' ``P`` upper bounds: the best surviving value is a rigorous bound, valid for
    any non-increasing ``P`` and ``C`` (S-shaped, jumps at ``D2``). Its looseness comes from the
    cells (first order in their width) and at most ``N*beta`` of under-counted risk.

    Parameters
    ----------
    problem : DistanceProblem
    cells, buckets : int
        Grid sizes.
    max_N : int
        Larger problems are declined (work grows like ``N * cells * buckets``).

    Returns
    -------
    Bound
    """
    p = problem
    name = "budget-grid"
    N = p.N
    if N > max_N:
        return Bound(math.inf, name, math.nan, f"N > {max_N}")
    r = rate_limit(p)
    M, B = int(cells), int(buckets)
    edges = np.linspace(p.D1, p.d_max, M + 1)
    lower, upper = edges[:-1], edges[1:]
    beta = p.eps / B
    Pbest = p.reception(lower)
    width = (p.d_max - p.D1) / M
    K = math.ceil(r / width) + 1
    if N * M * (2 * K + 1) > 5e7:
        return Bound(math.inf, name, math.nan, "grid too large for the rate window")
    idx = np.arange(M)
    groups: list[tuple[int, list[tuple[int, NDArray[np.int64]]]]] = []
    for o in range(-K, K + 1):
        j = idx + o
        valid = (j >= 0) & (j < M)
        i_v, j_v = idx[valid], j[valid]
        gapd = np.maximum(lower[j_v] - upper[i_v], lower[i_v] - upper[j_v])
        link = gapd <= r
        i_v, j_v = i_v[link], j_v[link]
        if i_v.size == 0:
            continue
        a_s = np.minimum(upper[i_v], upper[j_v] + r)
        b_s = np.minimum(upper[j_v], upper[i_v] + r)
        units = np.floor(tent_risk(p, a_s, b_s) * (1 - 1e-12) / beta).astype(np.int64)
        keep = units <= B
        i_v, units = i_v[keep], units[keep]
        order = np.argsort(units, kind="stable")
        i_v, units = i_v[order], units[order]
        starts = np.flatnonzero(np.diff(np.concatenate([[-1], units])))
        bounds_ = np.concatenate([starts, [units.size]])
        groups.append((o, [(int(units[s0]), i_v[s0:s1]) for s0, s1 in itertools.pairwise(bounds_)]))
    # stage 1 from x_0 = d0
    F = np.full((M, B + 1), -np.inf)
    dist = np.maximum(lower - p.d0, p.d0 - upper)
    link0 = np.flatnonzero(dist <= r)
    a0 = np.minimum(p.d0, upper[link0] + r)
    b0 = np.minimum(upper[link0], p.d0 + r)
    u0 = np.floor(tent_risk(p, a0, b0) * (1 - 1e-12) / beta).astype(np.int64)
    P0 = float(p.reception(np.array([p.d0]))[0])
    ok = u0 <= B
    F[link0[ok], u0[ok]] = P0 + Pbest[link0[ok]]
    for _ in range(N - 1):
        new = np.full((M, B + 1), -np.inf)
        for o, grp in groups:
            for s, rows in grp:
                cols_src = F[rows, : B + 1 - s]
                tgt = rows + o
                new[tgt, s:] = np.maximum(new[tgt, s:], cols_src)
        new += Pbest[:, None]
        F = new
    val = float(np.max(F))
    if not math.isfinite(val):
        return Bound(math.inf, name, math.nan, "no cell sequence within the budget")
    return Bound(val * (1 + 1e-12) + 1e-12 * (N + 1), name, math.nan,
                 f"{M} cells of {width:.3g} m, {B} risk units of {beta:.3g}")
