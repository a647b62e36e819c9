"""A second-order bound for windows that cross the risk jump at ``D2``: the jump-class DP.

The cut-off risk rate is split as ``C(d) = C1(d) + J*[d < D2]`` with ``J = C(D2-)`` (the
model's value at ``D2``) and ``C1(d) = max(C(d) - J, 0)``, convex and continuous when the
model is convex below ``D2``. The tent risk of a piece is then

``c(a, b) = c1(a, b) + J*tau(a, b)``,   ``tau = min(delta, g)``,   ``g = ((D2-a)^+ + (D2-b)^+)/h``,

with ``c1`` jointly convex and ``tau`` the time the tent spends below ``D2``. The only
non-convex part is ``min(delta, g)``: a piece is *deep* (``tau = delta``, the whole piece
below ``D2``) or *shallow* (``tau = g``). Every admissible profile, with each piece labelled
by the smaller of the two, has risk ``sum c1 + J*sum_shallow g + n*J*delta`` where ``n`` is its
number of deep pieces; so for every multiplier ``lam >= 0`` and every potential vector ``s``
(``s_0 = s_N = 0``)

``sum_{k>=1} P(x_k) <= sum_k L_k(x_k, x_{k+1}) + lam*(eps - n*J*delta)``,

``L_k(x, y) = P(y) - lam*(c1(x, y) + [shallow] J*g(x, y)) + s_k*x - s_{k+1}*y``

(the potentials telescope to zero). A dynamic programme over distance cells with the deep
count ``n`` as a second, exact state bounds the right-hand side: each cell pair's maximum of
``L_k`` is bounded above by replacing ``P`` by its chord over the cell (convex ``P``) or its
tangent (concave ``P``), ``c1`` by its tangent plane (a lower bound: ``c1`` is convex), and
maximising the resulting linear function over the cell pair cut by the rate band, a polygon
(exactly, at its vertices). The cells are aligned with ``D2`` so ``g`` is linear on each.

Every step is an upper bound, so ``max_n min_runs DP_run[n]`` is a rigorous bound for every
choice of ``lam`` and ``s`` (one run per choice; each class ``n`` takes its best run). Its
error is second order in the cell width when ``lam`` and ``s`` are the KKT multipliers of a
near-optimal profile of the class (:func:`potentials`), because then every cell pair's linear
function is stationary, or points into the rate bound, at that profile. The duality gap of
the jump is closed by the exact class state, not by the multiplier.

The primal is a local polish (:func:`polish`, SLSQP on the pattern-fixed, smooth split
formulation) of a budget-lattice path: a local optimum, certified only by the bound.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import numpy as np

from optnav._types import FloatArray, IntArray
from optnav.problem import DistanceProblem
from optnav.solvers.continuous.reduction import apex, rate_limit, repair, tent_risk

__all__ = ["JumpCertificate", "class_bounds", "decline_reason", "jump_certify", "polish",
           "potentials"]

#: Relative margin added to every rounded quantity of the bound.
_MARGIN = 1e-12


def decline_reason(problem: DistanceProblem) -> str:
    """Why the jump-class bound does not apply to ``problem`` (``""`` when it does).

    It needs a risk model that is convex below ``D2`` (``risk.convex``) and a reception model
    that is convex or concave (so a chord or a tangent bounds it on a cell).
    """
    p = problem
    if not getattr(p.risk, "convex", False):
        return "risk model not declared convex"
    if not (getattr(p.reception, "convex", False) or getattr(p.reception, "concave", False)):
        return "reception model neither convex nor concave"
    if not math.isfinite(p.D2):
        return "no cut-off D2"
    return ""


def _jump(p: DistanceProblem) -> float:
    """``J = C(D2-)``, the size of the risk jump at ``D2`` (per second)."""
    return float(p.risk(np.array([p.D2]))[0])


def _c1_rate(p: DistanceProblem, d: FloatArray, J: float) -> FloatArray:
    """``C1(d) = max(C(d) - J, 0)`` below ``D2`` and 0 above (per second)."""
    out = np.zeros(np.shape(d))
    below = d < p.D2
    if np.any(below):
        out[below] = np.maximum(p.risk(np.maximum(d[below], p.D1 * 0.5)) - J, 0.0)
    return out


def _tau(p: DistanceProblem, a: FloatArray, b: FloatArray) -> FloatArray:
    """Time (seconds) the tent between samples ``a`` and ``b`` spends below ``D2``."""
    g = (np.maximum(p.D2 - a, 0.0) + np.maximum(p.D2 - b, 0.0)) / p.h
    return np.minimum(p.delta, g)


def c1_and_gradient(p: DistanceProblem, a: FloatArray, b: FloatArray,
                    J: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``c1(a, b)`` and its gradient ``((C1(m) - C1(a))/h, (C1(m) - C1(b))/h)``.

    ``c1 = c - J*tau`` (risk units); ``m`` is the tent's apex.
    """
    c1 = tent_risk(p, a, b) - J * _tau(p, a, b)
    m = apex(p, a, b)
    Cm = _c1_rate(p, m, J)
    return np.maximum(c1, 0.0), (Cm - _c1_rate(p, a, J)) / p.h, (Cm - _c1_rate(p, b, J)) / p.h


def _pattern(p: DistanceProblem, x: FloatArray) -> np.ndarray:
    """Deep (True) where the piece's ``g >= delta`` (its whole tent below ``D2``)."""
    g = (np.maximum(p.D2 - x[:-1], 0.0) + np.maximum(p.D2 - x[1:], 0.0)) / p.h
    return np.asarray(g >= p.delta, dtype=bool)


def _split_risk(p: DistanceProblem, x: FloatArray, deep: np.ndarray, J: float) -> float:
    """Risk of ``x`` with the labels ``deep`` (``>=`` its true risk for any labels)."""
    c1, _, _ = c1_and_gradient(p, x[:-1], x[1:], J)
    g = (np.maximum(p.D2 - x[:-1], 0.0) + np.maximum(p.D2 - x[1:], 0.0)) / p.h
    return float(math.fsum(c1) + J * math.fsum(np.where(deep, p.delta, g)))


def polish(p: DistanceProblem, x0: FloatArray, deep: np.ndarray, *,
           maxiter: int = 300) -> tuple[FloatArray | None, float, float]:
    """Local optimum of the problem with the piece labels ``deep`` fixed (SLSQP).

    The labelled problem is smooth after the split ``t_j >= (D2 - x_j)^+``: maximise
    ``sum P(x_j)`` over ``(x_1..x_N, t_1..t_N)`` subject to the rate bound, ``x >= D1``,
    ``t >= 0``, ``t_j >= D2 - x_j`` and ``sum c1 + J/h*sum_shallow (t_k + t_{k+1})
    + n_deep*J*delta <= eps``. Its feasible profiles are admissible (labels only overstate
    the risk). A local optimum only, never called global.

    Parameters
    ----------
    p : DistanceProblem
    x0 : (N+1,) ndarray
        Start, metres (``x0[0] = d0``).
    deep : (N,) bool ndarray
        Piece labels.
    maxiter : int
        SLSQP iteration cap.

    Returns
    -------
    x : (N+1,) ndarray or None
        The repaired polished samples (None if SLSQP failed to produce a feasible point).
    value : float
        ``sum P(x)`` (``-inf`` on failure).
    lam : float
        SLSQP's multiplier of the budget, units of ``P`` per unit of risk (``nan`` if none).
    """
    from scipy.optimize import minimize

    N, r, J, h = p.N, rate_limit(p), _jump(p), p.h
    deep = np.asarray(deep, dtype=bool)
    sh = ~deep
    nsh = np.zeros(N + 1)
    nsh[:-1] += sh
    nsh[1:] += sh
    t0 = max(p.D2 - p.d0, 0.0)
    budget0 = p.eps - J * p.delta * int(deep.sum()) - J / h * t0 * float(sh[0])
    if budget0 < 0:
        return None, -math.inf, math.nan
    scale = 1.0 / max(abs(float(p.reception.derivative(np.array([p.d0]))[0])), 1e-300)

    def unpack(v: FloatArray) -> tuple[FloatArray, FloatArray]:
        return np.concatenate([[p.d0], v[:N]]), v[N:]

    def fun(v: FloatArray) -> float:
        return -scale * float(np.sum(p.reception(v[:N])))

    def jac(v: FloatArray) -> FloatArray:
        return np.concatenate([-scale * p.reception.derivative(v[:N]), np.zeros(N)])

    def bud(v: FloatArray) -> float:
        x, t = unpack(v)
        c1, _, _ = c1_and_gradient(p, x[:-1], x[1:], J)
        return (budget0 - float(np.sum(c1)) - J / h * float(np.dot(nsh[1:], t))) / p.eps

    def bud_jac(v: FloatArray) -> FloatArray:
        x, _ = unpack(v)
        _, ga, gb = c1_and_gradient(p, x[:-1], x[1:], J)
        gx = np.zeros(N + 1)
        gx[:-1] += ga
        gx[1:] += gb
        return -np.concatenate([gx[1:], J / h * nsh[1:]]) / p.eps

    D = np.zeros((N, 2 * N))  # x_{k+1} - x_k (k = 0..N-1) as a matrix on v (x_0 constant)
    D[np.arange(N), np.arange(N)] = 1.0
    D[np.arange(1, N), np.arange(N - 1)] = -1.0
    e0 = np.zeros(N)
    e0[0] = p.d0
    T = np.hstack([np.eye(N), np.eye(N)])  # t_j + x_j - D2 >= 0
    cons = [
        {"type": "ineq", "fun": bud, "jac": bud_jac},
        {"type": "ineq", "fun": lambda v: (r - (D @ v - e0)) / r, "jac": lambda v: -D / r},
        {"type": "ineq", "fun": lambda v: (r + (D @ v - e0)) / r, "jac": lambda v: D / r},
        {"type": "ineq", "fun": lambda v: T @ v - p.D2, "jac": lambda v: T},
    ]
    x0 = np.asarray(x0, dtype=float)
    v0 = np.concatenate([x0[1:], np.maximum(p.D2 - x0[1:], 0.0)])
    bounds = [(p.D1, None)] * N + [(0.0, None)] * N
    res = minimize(fun, v0, jac=jac, constraints=cons, bounds=bounds, method="SLSQP",
                   options={"maxiter": maxiter, "ftol": 1e-16})
    x, _ = unpack(np.asarray(res.x, dtype=float))
    if not np.all(np.isfinite(x)):
        return None, -math.inf, math.nan
    x = repair(p, x)
    if _split_risk(p, x, _pattern(p, x), J) > p.eps * (1 + 1e-12):
        return None, -math.inf, math.nan
    mult = getattr(res, "multipliers", None)
    lam = math.nan
    if mult is not None and len(mult) > 0:
        lam = float(mult[0]) / scale / p.eps
    return x, float(math.fsum(p.reception(x))), lam


def _theta_fixed(p: DistanceProblem, x: FloatArray) -> tuple[FloatArray, np.ndarray]:
    """Slope of ``(D2 - x)^+`` (``-theta``): ``theta = 1`` below, 0 above; kinks flagged."""
    kink = np.abs(x - p.D2) <= 1e-9 * p.D2
    return np.where(x < p.D2, 1.0, 0.0), kink


def potentials(p: DistanceProblem, x: FloatArray, deep: np.ndarray, lam: float) -> FloatArray:
    """Potentials ``s`` (N+1,) that make each piece's Lagrangian stationary at ``x``.

    A backward pass over the KKT conditions of the labelled problem: the rate multipliers
    ``mu_k`` are forced to zero on pieces whose rate bound is not active, using the free
    subgradient ``theta_j in [0, 1]`` of ``(D2 - x_j)^+`` at samples on ``D2`` and the
    multiplier of ``x_j >= D1`` at samples on ``D1``; then ``s_k = lam*d_x c_k + mu_k``.
    Any ``s`` gives a rigorous bound; these give a tight one when ``x`` is a KKT point.
    Units: ``P`` per metre; ``s_0 = s_N = 0``.
    """
    N, r, J, h = p.N, rate_limit(p), _jump(p), p.h
    sh = ~np.asarray(deep, dtype=bool)
    _, ga, gb = c1_and_gradient(p, x[:-1], x[1:], J)
    theta, kink = _theta_fixed(p, x)
    dP = p.reception.derivative(x)
    at_d1 = x <= p.D1 * (1 + 1e-9)
    mu = np.zeros(N + 1)          # mu[k]: multiplier of piece k's rate bound (signed)
    for j in range(N, 0, -1):
        n_j = float(sh[j - 1]) + (float(sh[j]) if j < N else 0.0)
        d1 = ga[j] if j < N else 0.0
        base0 = dP[j] - lam * (gb[j - 1] + d1)
        coef = lam * J * n_j / h            # d(base)/d(theta)
        step = x[j] - x[j - 1]
        active = abs(step) >= r * (1 - 1e-9)
        target = 0.0 if not active else math.nan
        th = theta[j]
        if kink[j] and coef > 0:
            want = mu[j] - base0 if not active else 0.5 * coef   # theta with mu_{j-1} = 0
            th = min(1.0, max(0.0, want / coef)) if not active else 0.5
            if active:  # keep the sign of an active bound's multiplier
                m_half = mu[j] - base0 - coef * th
                if step < 0 and m_half < 0:
                    th = min(1.0, max(0.0, (mu[j] - base0) / coef))
                elif step > 0 and m_half > 0:
                    th = min(1.0, max(0.0, (mu[j] - base0) / coef))
        theta[j] = th
        m = mu[j] - base0 - coef * th
        if at_d1[j] and not active and m > target:
            m = target          # the floor's multiplier takes the excess
        mu[j - 1] = m
    s = np.zeros(N + 1)
    dx = ga - J / h * sh * theta[:-1]
    s[1:N] = lam * dx[1:] + mu[1:N]
    return s


@dataclasses.dataclass(frozen=True)
class _Geometry:
    """Cells aligned with ``D2`` and, per cell offset, the vertices of every cell pair's polygon.

    ``lower, upper`` (M,) cell edges (metres); ``offs`` (n_off,) offsets; ``vx, vy`` (n_off,
    12, M) candidate vertices and ``ok`` their feasibility; ``zx, zy`` (n_off, M) the tangent
    points; ``linked`` (n_off, M).
    """

    lower: FloatArray
    upper: FloatArray
    offs: IntArray
    vx: FloatArray
    vy: FloatArray
    ok: np.ndarray
    zx: FloatArray
    zy: FloatArray
    linked: np.ndarray


def _vertices(xl: FloatArray, xu: FloatArray, yl: FloatArray, yu: FloatArray,
              r: float) -> tuple[FloatArray, FloatArray, np.ndarray]:
    """Candidate vertices (12, M) of ``[xl, xu] x [yl, yu]`` cut by ``|y - x| <= r``.

    Every true vertex is a candidate marked feasible (a tolerance of ``1e-9`` m only adds
    points just outside, which enlarges the polygon: the maximum stays an upper bound).
    """
    vx = np.stack([xl, xl, xu, xu, xl, xu, yl - r, yu - r, xl, xu, yl + r, yu + r])
    vy = np.stack([yl, yu, yl, yu, xl + r, xu + r, yl, yu, xl - r, xu - r, yl, yu])
    tol = 1e-9
    ok = ((vx >= xl - tol) & (vx <= xu + tol) & (vy >= yl - tol) & (vy <= yu + tol)
          & (np.abs(vy - vx) <= r * (1 + 1e-12) + tol))
    vx = np.clip(vx, xl, xu)
    vy = np.clip(vy, yl, yu)
    return vx, vy, ok


def _geometry(p: DistanceProblem, K: int) -> _Geometry:
    """The cells of width ``h*delta/K`` with an edge on ``D2``, covering the reachable range."""
    r = rate_limit(p)
    w = r / K
    lo_d = max(p.D1, p.d0 - p.N * r)
    hi_d = p.d0 + p.N * r
    j_lo = math.floor((lo_d - p.D2) / w) - 1
    j_hi = math.ceil((hi_d - p.D2) / w) + 1
    edges = p.D2 + np.arange(j_lo, j_hi + 1) * w
    lower, upper = np.maximum(edges[:-1], p.D1), edges[1:]
    keep = (upper > p.D1) & (upper >= lo_d - w) & (lower <= hi_d + w)
    lower, upper = lower[keep], upper[keep]
    M = lower.size
    offs = np.arange(-K - 1, K + 2, dtype=np.int64)
    n_off = offs.size
    VX = np.zeros((n_off, 12, M))
    VY = np.zeros((n_off, 12, M))
    OK = np.zeros((n_off, 12, M), dtype=bool)
    ZX = np.zeros((n_off, M))
    ZY = np.zeros((n_off, M))
    idx = np.arange(M)
    for n, o in enumerate(offs):
        jv = np.clip(idx + o, 0, M - 1)
        vx, vy, ok = _vertices(lower, upper, lower[jv], upper[jv], r)
        ok &= ((idx + o >= 0) & (idx + o < M))[None, :]
        cnt = ok.sum(axis=0)
        zx = np.where(cnt > 0, np.where(ok, vx, 0.0).sum(axis=0) / np.maximum(cnt, 1), lower)
        zy = np.where(cnt > 0, np.where(ok, vy, 0.0).sum(axis=0) / np.maximum(cnt, 1), lower)
        zy = np.clip(zy, zx - r, zx + r)
        VX[n], VY[n], OK[n], ZX[n], ZY[n] = vx, vy, ok, zx, zy
    return _Geometry(lower, upper, offs, VX, VY, OK, ZX, ZY, np.asarray(OK.any(axis=1)))


def _chord(p: DistanceProblem, lo: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``P(y) <= a + b*y`` on ``[lo, u]``: the chord (convex ``P``) or the tangent at the middle."""
    if getattr(p.reception, "convex", False):
        Pl, Pu = p.reception(lo), p.reception(u)
        wid = np.where(u > lo, u - lo, 1.0)
        b = np.where(u > lo, (Pu - Pl) / wid, p.reception.derivative(lo))
        a = Pl - b * lo
        return a + _MARGIN * np.abs(Pl), b
    m = 0.5 * (lo + u)
    b = p.reception.derivative(m)
    return p.reception(m) - b * m + _MARGIN * np.abs(p.reception(m)), b


def _coefficients(p: DistanceProblem, lam: float, xl: FloatArray, xu: FloatArray,
                  yl: FloatArray, yu: FloatArray, zx: FloatArray, zy: FloatArray,
                  J: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Constant and slopes ``(C, ax, ay)`` (2, ...) of each pair's linear majorant of ``L``
    without the potentials; index 0 shallow, 1 deep."""
    h = p.h
    Pa, Pb = _chord(p, yl, yu)
    c1z, g1, g2 = c1_and_gradient(p, zx, zy, J)
    c1z = c1z * (1 - _MARGIN) - 1e-300
    bx = (xu <= p.D2).astype(float)   # (D2 - x)^+ linear on the cell; 0 (an upper bound) else
    by = (yu <= p.D2).astype(float)
    const = Pa - lam * (c1z - g1 * zx - g2 * zy)
    ax = -lam * g1
    ay = Pb - lam * g2
    C = np.stack([const - lam * J * (bx + by) * p.D2 / h, const])  # deep: J*delta in the credit
    AX = np.stack([ax + lam * J * bx / h, ax])
    AY = np.stack([ay + lam * J * by / h, ay])
    return C, AX, AY


def _dp_kernel(F: FloatArray, offs: IntArray, VX: FloatArray, VY: FloatArray, OK: np.ndarray,
               C: FloatArray, AX: FloatArray, AY: FloatArray, s: FloatArray,
               n_opt: int, parents: IntArray, XL: FloatArray, XU: FloatArray,
               YL: FloatArray, YU: FloatArray, xs: FloatArray, rho: FloatArray,
               r: float) -> FloatArray:  # pragma: no cover - numba
    """Stages ``1..N-1`` of the class DP (``F`` (M, n_cls) after stage 1), in place.

    ``parents`` (N, M, n_cls) receives the source cell of each state when its first
    dimension is ``N`` (a diagnostic; pass a (1, 1, 1) array to skip it).
    """
    M, n_cls = F.shape
    n_off = offs.size
    N = s.size - 1
    new = np.empty_like(F)
    for k in range(1, N):
        for j in range(M):
            for n in range(n_cls):
                new[j, n] = -np.inf
        for i in range(M):
            alive = False
            for n in range(n_cls):
                if F[i, n] > -np.inf:
                    alive = True
                    break
            if not alive:
                continue
            for o in range(n_off):
                j = i + offs[o]
                if j < 0 or j >= M:
                    continue
                xl, xu = XL[i], XU[i]
                yl, yu = YL[o, i], YU[o, i]
                rk, rk1 = rho[k], rho[k + 1]
                ck, ck1 = xs[k], xs[k + 1]
                for sg in range(n_opt):
                    ax = AX[sg, o, i] + s[k]
                    ay = AY[sg, o, i] - s[k + 1]
                    cst = C[sg, o, i]
                    w = -np.inf
                    for v in range(12):
                        if OK[o, v, i]:
                            vx = VX[o, v, i]
                            vy = VY[o, v, i]
                            t = (ax * vx + ay * vy - 0.5 * rk * (vx - ck) ** 2
                                 + 0.5 * rk1 * (vy - ck1) ** 2)
                            if t > w:
                                w = t
                    if w == -np.inf:
                        continue
                    # the quadratic potentials make the piece's function concave in x and
                    # convex in y: besides the vertices, its maximum over the polygon can
                    # only lie at a stationary point of a horizontal or a diagonal edge
                    if rk > 0.0:
                        for e in range(4):
                            if e < 2:
                                yy = yl if e == 0 else yu
                                lo_ = max(xl, yy - r)
                                hi_ = min(xu, yy + r)
                                if lo_ > hi_:
                                    continue
                                xx = min(hi_, max(lo_, ck + ax / rk))
                            else:
                                sgn = 1.0 if e == 2 else -1.0
                                lo_ = max(xl, yl - sgn * r)
                                hi_ = min(xu, yu - sgn * r)
                                if lo_ > hi_:
                                    continue
                                den = rk - rk1
                                if den <= 0.0:
                                    continue
                                xx = (ax + ay + rk * ck + rk1 * (sgn * r - ck1)) / den
                                xx = min(hi_, max(lo_, xx))
                                yy = xx + sgn * r
                            t = (ax * xx + ay * yy - 0.5 * rk * (xx - ck) ** 2
                                 + 0.5 * rk1 * (yy - ck1) ** 2)
                            if t > w:
                                w = t
                    w += cst
                    for n in range(n_cls - sg):
                        fv = F[i, n]
                        if fv > -np.inf:
                            val = fv + w
                            if val > new[j, n + sg]:
                                new[j, n + sg] = val
                                if parents.shape[0] == N:
                                    parents[k, j, n + sg] = 2 * i + sg
        for j in range(M):
            for n in range(n_cls):
                F[j, n] = new[j, n]
    return F


_compiled: list[Callable[..., FloatArray]] = []


def _kernel() -> Callable[..., FloatArray] | None:
    """The compiled DP (numba imported lazily); ``None`` without numba."""
    if not _compiled:
        try:
            import numba
        except ImportError:  # pragma: no cover - numba is an optional dependency
            return None
        _compiled.append(numba.njit(cache=True)(_dp_kernel))
    return _compiled[0]


def class_bounds(p: DistanceProblem, K: int, lam: float, s: FloatArray,
                 geom: _Geometry | None = None, rho: FloatArray | None = None,
                 centre: FloatArray | None = None, parents: IntArray | None = None,
                 final: list[FloatArray] | None = None) -> FloatArray:
    """Rigorous upper bound on ``sum P`` for each deep-piece class ``n = 0..n_max``.

    Parameters
    ----------
    p : DistanceProblem
    K : int
        Cells per rate step (width ``h*delta/K`` metres).
    lam : float
        Multiplier ``>= 0`` of the budget (``P`` per unit of risk).
    s : (N+1,) ndarray
        Potentials, ``P`` per metre (``s_0`` and ``s_N`` are ignored: taken as 0).
    geom : optional
        The cached cell geometry of this ``p`` and ``K``.
    rho, centre : (N+1,) ndarray, optional
        Quadratic potentials ``-(rho_k/2)*(x - centre_k)^2`` added to ``s_k*x`` (``rho`` in
        ``P`` per square metre, ``centre`` in metres): they telescope like ``s`` and stop
        the cells' slack from accumulating along a chain of full-rate pieces.
    parents, final : optional
        Diagnostics: an (N, M, n_max+1) int array filled with each state's source cell, and
        a list that receives the last DP table (M, n_max+1).

    Returns
    -------
    (n_max+1,) ndarray
        ``-inf`` for a class no cell sequence reaches; ``inf`` everywhere if numba is missing.
    """
    J = _jump(p)
    n_max = math.floor(p.eps / (J * p.delta) * (1 + 1e-12)) if J > 0 else 0
    n_max = min(n_max, p.N)
    kernel = _kernel()
    if kernel is None or not (lam >= 0 and math.isfinite(lam)):
        return np.full(n_max + 1, math.inf)
    g = geom if geom is not None else _geometry(p, K)
    r = rate_limit(p)
    s = np.asarray(s, dtype=float).copy()
    s[0] = s[-1] = 0.0
    M = g.lower.size
    jv = np.clip(np.arange(M)[None, :] + g.offs[:, None], 0, M - 1)
    C, AX, AY = _coefficients(p, lam, g.lower[None, :], g.upper[None, :], g.lower[jv],
                              g.upper[jv], g.zx, g.zy, J)
    # stage 0 from the point d0
    d0 = np.full(M, p.d0)
    vx, vy, ok = _vertices(d0, d0, g.lower, g.upper, r)
    zx = d0
    cnt = ok.sum(axis=0)
    zy = np.where(cnt > 0, np.where(ok, vy, 0.0).sum(axis=0) / np.maximum(cnt, 1), p.d0)
    zy = np.clip(zy, p.d0 - r, p.d0 + r)
    C0, AX0, AY0 = _coefficients(p, lam, d0, d0, g.lower, g.upper, zx, zy, J)
    n_opt = 2 if n_max > 0 else 1
    P0 = float(p.reception(np.array([p.d0]))[0])
    F = np.full((M, n_max + 1), -np.inf)
    r1 = 0.0 if rho is None or centre is None else float(rho[1])
    c1_ = 0.0 if centre is None else float(centre[1])
    quad0 = 0.5 * r1 * (vy - c1_) ** 2      # convex in y: its maximum is at a vertex
    for sg in range(n_opt):
        val = (AX0[sg][None, :] * vx + (AY0[sg] - s[1])[None, :] * vy) + quad0
        w = np.where(ok, val, -np.inf).max(axis=0) + C0[sg]
        F[:, sg] = np.maximum(F[:, sg], P0 + w)
    par = parents if parents is not None else np.zeros((1, 1, 1), dtype=np.int64)
    if rho is None or centre is None:
        rho_, xs = np.zeros(p.N + 1), np.zeros(p.N + 1)
    else:
        rho_, xs = np.asarray(rho, dtype=float).copy(), np.asarray(centre, dtype=float)
    rho_[0] = rho_[-1] = 0.0
    F = kernel(F, g.offs, g.vx, g.vy, g.ok, C, AX, AY, s, n_opt, par, g.lower, g.upper,
               g.lower[jv], g.upper[jv], xs, rho_, r * (1 + 1e-12))
    if final is not None:
        final.append(F.copy())
    best = F.max(axis=0)
    n = np.arange(n_max + 1)
    out = best + lam * (p.eps - n * J * p.delta)
    # rounding allowance: every term of every piece, relative 1e-12
    mag = (P0 + lam * (p.eps + J * (p.delta + 2 * p.D2 / p.h)) + float(np.max(np.abs(s)))
           * (p.d0 + p.N * r) + float(np.max(np.abs(C[np.isfinite(C)])))
           + float(np.max(np.abs(AX))) * (p.d0 + p.N * r)
           + (float(np.max(np.abs(rho))) * (2 * p.N * r + p.d0) ** 2 if rho is not None else 0.0))
    return np.where(np.isfinite(out), out + 1e-12 * (p.N + 1) * mag, out)


@dataclasses.dataclass(frozen=True)
class JumpCertificate:
    """The jump-class bound and the best polished profile behind it.

    Attributes
    ----------
    x : (N+1,) ndarray or None
        Best admissible samples found (metres), verified by :func:`optnav.evaluate.evaluate_path`
        on the tent path; None when nothing admissible was found.
    value : float
        ``sum P(x)`` as the evaluator counts it (``-inf`` without ``x``).
    bound : float
        Rigorous upper bound on the continuous optimum (``inf`` when the method declined).
    classes : (n_max+1,) ndarray
        The bound of each deep-piece class (``-inf``: no profile of the class).
    runs : int
        Dynamic programmes run.
    detail : str
        Parameters, or why the method declined.
    """

    x: FloatArray | None
    value: float
    bound: float
    classes: FloatArray
    runs: int
    detail: str

    @property
    def gap(self) -> float:
        """Relative gap ``(bound - value)/value`` (``inf`` when either is missing)."""
        if self.x is None or not math.isfinite(self.bound):
            return math.inf
        return (self.bound - self.value) / max(abs(self.value), 1e-300)


def _verified(p: DistanceProblem, x: FloatArray | None) -> float:
    """``sum P`` of ``x`` if the independent evaluator accepts its tent path, else ``-inf``."""
    if x is None:
        return -math.inf
    from optnav.evaluate import evaluate_path
    from optnav.solvers.continuous.reduction import path_knots

    t, v = path_knots(p, x)
    ev = evaluate_path(p, t, v)
    return float(ev.value) if ev.feasible else -math.inf


def _candidates(p: DistanceProblem, starts: list[FloatArray],
                deadline: float) -> list[tuple[FloatArray, float, float, np.ndarray]]:
    """Polished profiles ``(x, value, lam, deep)``: every start and its label flips at the
    deep/shallow boundaries (each a local optimum of its labelled problem)."""
    out: list[tuple[FloatArray, float, float, np.ndarray]] = []
    seen: set[bytes] = set()
    queue = [(np.asarray(x, dtype=float), _pattern(p, np.asarray(x, dtype=float)))
             for x in starts]
    while queue and time.perf_counter() < deadline:
        x0, deep = queue.pop(0)
        key = np.packbits(deep).tobytes()
        if key in seen:
            continue
        seen.add(key)
        x, v, lam = polish(p, x0, deep)
        if x is None:
            continue
        out.append((x, v, lam, deep))
        if len(seen) > 6:
            continue
        for k in np.flatnonzero(deep[1:] != deep[:-1]):   # flip either side of a boundary
            for j in (k, k + 1):
                d2 = deep.copy()
                d2[j] = not d2[j]
                queue.append((x, d2))
    return out


#: Multiplier factors tried around each polished profile's own multiplier.
LAM_FACTORS: tuple[float, ...] = (0.05, 0.1, 0.2, 0.35, 0.5, 0.7, 0.85, 0.95, 0.98, 0.99,
                                  0.995, 1.0, 1.005, 1.01, 1.02, 1.05, 1.2, 1.5, 2.0, 3.0)


def _refine_worst(p: DistanceProblem, best: FloatArray, value: float, tol: float,
                  cand: tuple[FloatArray, float, float, np.ndarray],
                  run_args: list[tuple[FloatArray, FloatArray, FloatArray, float]],
                  run: Callable[[FloatArray, np.ndarray, FloatArray, float], FloatArray],
                  deadline: float) -> None:
    """Golden-section search on the multiplier for the class with the largest bound.

    Each class's bound is convex in the multiplier (a maximum of affine functions); the
    search brackets the best multiplier found for that class by its neighbours on the scan.
    Every evaluation is a rigorous bound (``run`` keeps the elementwise minimum).
    """
    x, _, _, deep = cand
    worst = int(np.argmax(best))
    if (best[worst] - value) / max(abs(value), 1e-300) <= tol:
        return
    own = sorted((float(b[worst]), lam, rho) for b, xx, rho, lam in run_args if xx is x)
    if not own:
        return
    lams = sorted(lam for _, lam, _ in own)
    lam0, rho = own[0][1], own[0][2]
    i = lams.index(lam0)
    lo, hi = lams[max(i - 1, 0)], lams[min(i + 1, len(lams) - 1)]
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    fa, fb = run(x, deep, rho, a)[worst], run(x, deep, rho, b)[worst]
    for _ in range(10):
        if time.perf_counter() > deadline or hi - lo < 1e-5 * lam0:
            break
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - g * (hi - lo)
            fa = run(x, deep, rho, a)[worst]
        else:
            lo, a, fa = a, b, fb
            b = lo + g * (hi - lo)
            fb = run(x, deep, rho, b)[worst]


def _work(p: DistanceProblem, K: int) -> float:
    """State transitions of one programme: ``N * cells * offsets * classes``."""
    J = _jump(p)
    n_cls = 1 + (min(p.N, math.floor(p.eps / (J * p.delta))) if J > 0 else 0)
    r = rate_limit(p)
    cells = (min(p.d0 + p.N * r, p.d_max) - max(p.D1, p.d0 - p.N * r)) / (r / K) + 3
    return float(p.N * cells * (2 * K + 3) * n_cls)


def jump_certify(problem: DistanceProblem, starts: list[FloatArray], *, tol: float = 1e-6,
                 K: int = 16, time_limit: float = 120.0,
                 max_work: float = 3e8) -> JumpCertificate:
    """Polish the ``starts``, then bound the optimum with the jump-class DP.

    Parameters
    ----------
    problem : DistanceProblem
    starts : list of (N+1,) ndarray
        Admissible (or nearly) sample vectors, metres; a budget-lattice path is added.
    tol : float
        Relative gap at which the multiplier refinement stops.
    K : int
        Cells per rate step (width ``h*delta/K``).
    time_limit : float
        Seconds (wall clock) after which no further programme is started; the bound so far
        is still rigorous.
    max_work : float
        Declined when one programme would exceed this many state transitions
        (``N * cells * (2K+3) * classes``; the d2_matters window needs 6.5e7, about 0.3 s).

    Returns
    -------
    JumpCertificate
    """
    p = problem
    reason = decline_reason(p)
    if not reason and _work(p, K) > max_work:
        reason = f"too large: {_work(p, K):.3g} state transitions per programme > {max_work:.3g}"
    if reason or _kernel() is None:
        return JumpCertificate(None, -math.inf, math.inf, np.full(1, math.inf), 0,
                               reason or "numba missing")
    deadline = time.perf_counter() + float(time_limit)
    from optnav.solvers.continuous.certificate.lattice import lattice_budget

    _, xl = lattice_budget(p, 8, 2000, primal=True)
    starts = [*starts, *([repair(p, xl)] if xl is not None else [])]
    cands = _candidates(p, [repair(p, np.asarray(s, dtype=float)) for s in starts], deadline)
    scored = [(_verified(p, c[0]), c) for c in cands]
    scored = [sc for sc in scored if math.isfinite(sc[0])]
    if not scored:
        return JumpCertificate(None, -math.inf, math.inf, np.full(1, math.inf), 0,
                               "no admissible polished profile")
    scored.sort(key=lambda sc: -sc[0])
    value, (x_best, _, _, _) = scored[0]
    geom = _geometry(p, K)
    best: FloatArray | None = None
    runs = 0
    run_args: list[tuple[FloatArray, FloatArray, FloatArray, float]] = []

    def run(x: FloatArray, deep: np.ndarray, rho: FloatArray, lam: float) -> FloatArray:
        nonlocal best, runs
        s = potentials(p, x, deep, lam)
        b = class_bounds(p, K, lam, s, geom=geom, rho=rho, centre=x)
        best = b if best is None else np.minimum(best, b)
        runs += 1
        return b

    for rank, (_, (x, _, lam, deep)) in enumerate(scored[:4]):
        lam = lam if math.isfinite(lam) and lam > 0 else 1.0
        rho = np.cumsum(p.reception.second_derivative(x)[::-1])[::-1]
        if not getattr(p.reception, "convex", False):
            rho = np.zeros_like(rho)
        for f in (LAM_FACTORS if rank == 0 else LAM_FACTORS[::3]):
            if time.perf_counter() > deadline:
                break
            run_args.append((run(x, deep, rho, lam * f), x, rho, lam * f))
    if best is not None and time.perf_counter() <= deadline:
        _refine_worst(p, best, value, tol / 4, scored[0][1], run_args, run, deadline)
    if best is None:   # the time limit ran out before the first programme
        return JumpCertificate(x_best, value, math.inf, np.full(1, math.inf), 0,
                               "time limit before the first programme")
    finite = best[np.isfinite(best)]
    bound = max(float(finite.max()) if finite.size else -math.inf, value)
    if np.any(best == math.inf):
        bound = math.inf
    detail = (f"jump-class DP: {runs} runs, {geom.lower.size} cells of {rate_limit(p) / K:.3g} m, "
              f"{best.size} classes, {len(scored)} polished profiles")
    return JumpCertificate(x_best, value, bound, best, runs, detail)
