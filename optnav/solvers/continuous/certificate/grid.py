"""Grid dynamic programmes: rigorous upper bounds for any non-increasing ``P`` and ``C``.

Both map every admissible profile to a sequence of distance cells and bound it by the cells.
For a pair of cells the largest ``P`` is at the lower cell edge and the smallest tent risk at
the dominating compatible pair (``P`` and ``c`` are non-increasing in each argument); two
cells are linked when they contain a rate-compatible pair. Only monotonicity is used, so the
bounds hold for S-shaped ``P``, for the jump of ``C`` at ``D2`` and for any user model.

``grid_bound`` (small N)
    Weak duality, ``OPT <= lam*eps + max_X L_lam``, with the maximum bounded by a dynamic
    programme over the linked cell sequences.

``budget_grid_bound`` (small N, no multiplier)
    The same cells with the accumulated risk as a second state (rounded down per piece): no
    multiplier, hence no duality gap, for non-concave Lagrangians (S-shaped P, D2).

The finer rate-aligned version of the second is :mod:`.lattice`.
"""

from __future__ import annotations

import itertools
import math
import time

import numpy as np
from numpy.typing import NDArray

from optnav.problem import DistanceProblem
from optnav.solvers.continuous.certificate.bound import Bound
from optnav.solvers.continuous.reduction import rate_limit, tent_risk

__all__ = ["budget_grid_bound", "grid_bound"]


def grid_bound(problem: DistanceProblem, lam: float, *, cells: int | None = None,
               work: float = 4e7, deadline: float = math.inf) -> Bound:
    """Lagrangian dynamic programme over distance cells (see the module docstring).

    Parameters
    ----------
    problem : DistanceProblem
    lam : float
        Multiplier ``>= 0`` of the budget, units of ``P`` per unit of risk.
    cells : int, optional
        Number of distance cells; by default as many as ``work`` element operations allow.
    work : float
        Budget of element operations when ``cells`` is not given.
    deadline : float
        ``time.perf_counter()`` value checked between cell-pair risk rows and between DP
        stages: past it the programme stops and declines (``inf``, no partial bound).

    Returns
    -------
    Bound
        ``method="grid"``, ``detail`` the number and width (metres) of the cells.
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
    # risk lower bounds for linked cell pairs (i, i+o), independent of the stage
    offs = np.arange(-K, K + 1)
    cmin = np.empty((offs.size, M))  # every row is set below (pages touched row by row)
    idx = np.arange(M)
    late = Bound(math.inf, name, lam, "time limit")
    for n, o in enumerate(offs):
        if time.perf_counter() > deadline:
            return late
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
        if time.perf_counter() > deadline:
            return late
        best = np.full(M, -np.inf)
        for n, o in enumerate(offs):
            j = idx + o
            valid = (j >= 0) & (j < M)
            cand = np.full(M, -np.inf)
            cand[valid] = V[j[valid]] - lam * cmin[n][valid]
            np.maximum(best, cand, out=best)
        V = Pbest + best
    # stage 0: x_0 = d0 exactly
    dist = np.maximum(lower - p.d0, p.d0 - upper)
    link = dist <= r
    a_s = np.minimum(p.d0, upper + r)
    b_s = np.minimum(upper, p.d0 + r)
    c0 = tent_risk(p, a_s, b_s)
    first = np.where(link, V - lam * c0, -np.inf)
    P0 = float(p.reception(np.array([p.d0]))[0])
    val = P0 + float(np.max(first)) + lam * p.eps
    scale = float(np.sum(np.abs(Pbest[:1]))) * (N + 1) + lam * (p.eps + float(np.max(c0[link])) * N)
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
        Distance cells over ``[D1, d0 + h*T]`` and risk units ``beta = eps/buckets``.
    max_N : int
        Larger problems are declined (work grows like ``N * cells * buckets``).

    Returns
    -------
    Bound
        ``method="budget-grid"``, ``lam = nan`` (no multiplier); ``inf`` when declined.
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
