"""Budget dynamic programme on a rate-aligned lattice: a fine rigorous bound and a primal path.

The distance axis is cut at ``z_j = d0 + j*w`` with ``w = h*delta/K`` (``K`` cells per rate
step), so the cells reachable at stage ``k`` are exactly ``|j| <= k*K`` (plus one cell of
rounding slack each side) and only ``2K + 3`` cell offsets can be linked. The state is (cell,
accumulated risk in units ``beta = eps/B``), as in
:func:`~optnav.solvers.continuous.certificate.grid.budget_grid_bound`:

* **bound** (cells): ``P`` at the lower cell edge (max of a non-increasing ``P`` on the cell),
  the cell-pair tent-risk lower bound at the dominating compatible pair, rounded *down* to
  whole units; every admissible profile survives with a dominated value, so the best value is
  a rigorous upper bound on the continuous optimum (any non-increasing ``P`` and ``C``).
* **primal** (points): the lattice points themselves, exact ``P`` and exact tent risk rounded
  *up*; the best path is an admissible profile (its exact risk is re-checked by the caller).

Only the reachable band of each stage is swept, which makes the grid 4x finer than a grid over
``[D1, d0 + h*T]`` for the same work on a window like ``d0 = 115`` m. The kernel is compiled
with numba when it is installed (an optional dependency); without numba the caller falls
back to the coarser vectorised budget grid.
"""

from __future__ import annotations

import importlib.util
import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from optnav._types import BoolArray, FloatArray, IntArray
from optnav.problem import DistanceProblem
from optnav.solvers.continuous.reduction import rate_limit, tent_risk

__all__ = ["HAVE_NUMBA", "lattice_budget"]



def _sweep(F: FloatArray, U: IntArray, W: FloatArray, offs: IntArray, Pc: FloatArray,
           lo: IntArray, hi: IntArray, parents: NDArray[np.int8], store: bool,
           V: FloatArray, mub: float, thresh: float) -> FloatArray:  # pragma: no cover
    """Run ``len(lo) - 1`` transitions of the budget DP in place (numba-compiled).

    ``F`` (M, B+1) best value per (cell, units); ``U[o, i]`` units added moving from cell ``i``
    to ``i + offs[o]`` (-1: not linked) and ``W[o, i]`` the value added with it; ``Pc`` (M,)
    the value added on arrival; ``lo[t]..hi[t]`` the active cells of step ``t``;
    ``parents[t, j, b]`` the offset index used (if ``store``).
    A source state ``(i, b)`` of step ``t`` is skipped when its optimistic completion
    ``F[i, b] + V[t, i] + mub*(B - b)`` is ``<= thresh`` (``V`` a Lagrangian completion bound;
    ``thresh = -inf`` disables pruning).
    """
    M, B1 = F.shape
    n_off = offs.size
    new = np.empty_like(F)
    first = np.full(M, B1, dtype=np.int64)
    for i in range(lo[0], hi[0] + 1):
        for b in range(B1):
            if F[i, b] > -np.inf:
                first[i] = b
                break
    for t in range(lo.size - 1):
        lt, ht = lo[t + 1], hi[t + 1]
        for j in range(lt, ht + 1):
            for b in range(B1):
                new[j, b] = -np.inf
        for i in range(lo[t], hi[t] + 1):
            f0 = first[i]
            if f0 >= B1:
                continue
            lim = thresh - V[t, i]
            for oi in range(n_off):
                u = U[oi, i]
                if u < 0:
                    continue
                wv = W[oi, i]
                j = i + offs[oi]
                if j < lt or j > ht:
                    continue
                for b in range(f0, B1 - u):
                    fb = F[i, b]
                    if fb + mub * (B1 - 1 - b) <= lim:
                        continue
                    v = fb + wv
                    if v > new[j, b + u]:
                        new[j, b + u] = v
                        if store:
                            parents[t, j, b + u] = oi
        for j in range(lt, ht + 1):
            first[j] = B1
            pj = Pc[j]
            for b in range(B1):
                if new[j, b] > -np.inf:
                    new[j, b] += pj
                    if first[j] == B1:
                        first[j] = b
        for j in range(lt, ht + 1):
            for b in range(B1):
                F[j, b] = new[j, b]
        # cells of step t that are not in step t+1 keep stale values: clear them
        for i in range(lo[t], hi[t] + 1):
            if i < lt or i > ht:
                for b in range(B1):
                    F[i, b] = -np.inf
                first[i] = B1
    return F


#: numba is optional: the lattice bound is skipped (callers fall back) without it.
HAVE_NUMBA = importlib.util.find_spec("numba") is not None
_compiled: list[Callable[..., FloatArray]] = []


def _kernel_fn() -> Callable[..., FloatArray] | None:
    """The compiled sweep (numba imported lazily: ``import optnav`` stays fast)."""
    if not HAVE_NUMBA:
        return None
    if not _compiled:
        import numba

        _compiled.append(numba.njit(cache=True)(_sweep))
    return _compiled[0]


def _layout(p: DistanceProblem, K: int, extra: int) -> tuple[int, int, IntArray, IntArray]:
    """Index offset ``j0`` (cell index = j - j0), count M, and per-stage active ranges."""
    N = p.N
    w = rate_limit(p) / K
    j_d1 = math.floor((p.D1 - p.d0) / w) - 1          # a cell at or below D1
    j0 = max(-N * K - extra, j_d1)
    j_top = N * K + extra
    M = j_top - j0 + 1
    k = np.arange(N + 1)
    lo = np.maximum(-k * K - extra, j0) - j0
    hi = np.minimum(k * K + extra, j_top) - j0
    return j0, M, lo.astype(np.int64), hi.astype(np.int64)


def _point_links(p: DistanceProblem, z: FloatArray, valid: BoolArray, offs: IntArray, B: int,
                 beta: float) -> IntArray:
    """Risk units (rounded up) of every lattice-point pair ``(i, i + offs[o])``; -1 unlinked.

    Parameters
    ----------
    z : (M,) ndarray
        Lattice points, metres; ``valid`` marks those ``>= D1``.
    offs : (n_off,) int ndarray
        Point offsets one stage can move.
    B, beta : int, float
        Risk units and their size (``eps/B``).

    Returns
    -------
    (n_off, M) int ndarray
    """
    M = z.size
    U = np.full((offs.size, M), -1, dtype=np.int64)
    for n, o in enumerate(offs):
        it = np.arange(M)
        jt = it + o
        ok = (jt >= 0) & (jt < M)
        ok[ok] &= valid[it[ok]] & valid[jt[ok]]
        c = tent_risk(p, z[it[ok]], z[jt[ok]])
        u = np.ceil(c * (1.0 + 1e-9) / beta)
        u = np.where(u <= B, u, -1).astype(np.int64)
        U[n, it[ok]] = u
    return U


def _primal_path(p: DistanceProblem, K: int, B: int,
                 kernel: Callable[..., FloatArray]) -> tuple[float, FloatArray | None]:
    """Best admissible lattice path: its counted value and samples (N+1,), metres."""
    N, r = p.N, rate_limit(p)
    beta = p.eps / B
    w = r / K * (1.0 - 1e-12)   # strictly inside the rate bound after rounding
    j0, M, lo, hi = _layout(p, K, 0)
    z = np.asarray(p.d0 + (np.arange(M) + j0) * w, dtype=np.float64)
    valid = z >= p.D1
    Pc = np.where(valid, p.reception(np.maximum(z, p.D1)), -np.inf)
    offs = np.arange(-K, K + 1, dtype=np.int64)
    U = _point_links(p, z, valid, offs, B, beta)
    F = np.full((M, B + 1), -np.inf)
    F[-j0, 0] = float(p.reception(np.array([p.d0]))[0])
    parents = np.zeros((N, M, B + 1), dtype=np.int8)
    W = np.zeros(U.shape)
    F = kernel(F, U, W, offs, Pc.astype(float), lo, hi, parents, True,
               np.zeros((N + 1, M)), 0.0, -math.inf)
    flat = int(np.argmax(F))
    jj_, bb_ = divmod(flat, B + 1)
    j, b = int(jj_), int(bb_)
    val = float(F[j, b])
    if not math.isfinite(val):
        return -math.inf, None
    idx = np.empty(N + 1, dtype=np.int64)
    idx[N] = j
    for t in range(N - 1, -1, -1):  # backtrack through the stored offsets
        oi = int(parents[t, j, b])
        src = j - int(offs[oi])
        b -= int(U[oi, src])
        j = src
        idx[t] = j
    x = np.asarray(z[idx], dtype=np.float64)
    x[0] = p.d0
    return val, x


def _cell_links(p: DistanceProblem, lower: FloatArray, upper: FloatArray, valid: BoolArray,
                offs: IntArray, B: int, beta: float, lam: float) -> tuple[IntArray, FloatArray]:
    """Counted units ``U`` (rounded down, -1 unlinked) and value ``W = -lam*c_lb`` of every cell
    pair ``(i, i + offs[o])``, both (n_off, M); cells ``[lower, upper]`` in metres."""
    r = rate_limit(p)
    M = lower.size
    U = np.full((offs.size, M), -1, dtype=np.int64)
    W = np.zeros((offs.size, M))
    for n, o in enumerate(offs):
        ia = np.arange(M)
        ja = ia + o
        ok = (ja >= 0) & (ja < M)
        ok[ok] &= valid[ia[ok]] & valid[ja[ok]]
        ii, jv = ia[ok], ja[ok]
        gap = np.maximum(lower[jv] - upper[ii], lower[ii] - upper[jv])
        link = gap <= r * (1.0 + 1e-12)
        ii, jv = ii[link], jv[link]
        a_s = np.minimum(upper[ii], upper[jv] + r)
        b_s = np.minimum(upper[jv], upper[ii] + r)
        c_lb = tent_risk(p, a_s, b_s) * (1.0 - 1e-12)
        u = np.floor(c_lb / beta)
        U[n, ii] = np.where(u <= B, u, -1).astype(np.int64)
        W[n, ii] = -lam * c_lb
    return U, W


def _first_stage(p: DistanceProblem, cells: IntArray, lower: FloatArray, upper: FloatArray,
                 valid: BoolArray, Pc: FloatArray, B: int, beta: float,
                 lam: float) -> tuple[FloatArray, float]:
    """DP table (M, B+1) after the first piece from the point ``x_0 = d0``, and ``P(d0)``.

    ``cells`` are the indices active at stage 1.
    """
    r = rate_limit(p)
    F = np.full((lower.size, B + 1), -np.inf)
    a1 = cells[valid[cells]]
    dist = np.maximum(lower[a1] - p.d0, p.d0 - upper[a1])
    a1 = a1[dist <= r * (1.0 + 1e-12)]
    c0 = tent_risk(p, np.minimum(p.d0, upper[a1] + r), np.minimum(upper[a1], p.d0 + r))
    c0 = c0 * (1.0 - 1e-12)
    u0 = np.floor(c0 / beta)
    keep = u0 <= B
    P0 = float(p.reception(np.array([p.d0]))[0])
    F[a1[keep], u0[keep].astype(np.int64)] = P0 + Pc[a1[keep]] - lam * c0[keep]
    return F, P0


def _completion_bound(U: IntArray, W: FloatArray, Pc: FloatArray, offs: IntArray,
                      lo: IntArray, hi: IntArray, mu_beta: float) -> FloatArray:
    """Backward Lagrangian DP for pruning, shape (N+1, M).

    ``V[k, i]`` is at least the best sum over stages ``k+1..N`` of ``W - mu*beta*U + Pc`` from
    cell ``i`` at stage ``k`` over linked cells (``mu_beta = mu*beta``); row 0 and row N are 0.
    """
    N, M = lo.size - 1, Pc.size
    V = np.zeros((N + 1, M))
    Wm = np.where(U >= 0, W - mu_beta * U, -np.inf)
    for k in range(N - 1, 0, -1):
        nxt = np.full(M, -np.inf)
        nxt[lo[k + 1]: hi[k + 1] + 1] = (Pc + V[k + 1])[lo[k + 1]: hi[k + 1] + 1]
        best_k = np.full(M, -np.inf)
        for n, o in enumerate(offs):
            ia = np.arange(M)
            ja = ia + o
            ok = (ja >= 0) & (ja < M)
            cand = np.full(M, -np.inf)
            cand[ok] = Wm[n, ok] + nxt[ja[ok]]
            np.maximum(best_k, cand, out=best_k)
        V[k] = best_k
    return V


def _cell_bound(p: DistanceProblem, K: int, B: int, lam: float, incumbent: float, mu: float,
                kernel: Callable[..., FloatArray]) -> float:
    """The rigorous bound over cells (see :func:`lattice_budget`), units of ``sum P``."""
    N, r = p.N, rate_limit(p)
    beta = p.eps / B
    j0, M, lo, hi = _layout(p, K, 1)
    edges = np.asarray(p.d0 + (np.arange(M + 1) + j0) * (r / K), dtype=np.float64)
    lower = np.maximum(edges[:-1], p.D1)
    upper = edges[1:]
    valid = upper > p.D1
    Pc = np.where(valid, p.reception(lower), -np.inf)
    offs = np.arange(-K - 1, K + 2, dtype=np.int64)
    U, W = _cell_links(p, lower, upper, valid, offs, B, beta, lam)
    F, P0 = _first_stage(p, np.arange(lo[1], hi[1] + 1), lower, upper, valid, Pc, B, beta, lam)
    parents = np.zeros((1, 1, 1), dtype=np.int8)
    scale = float(np.max(np.abs(Pc[np.isfinite(Pc)]))) * (N + 1) + 2.0 * lam * p.eps + abs(P0)
    mu = float(mu) if math.isfinite(mu) and mu > 0 else 0.0
    V = np.zeros((N + 1, M))
    thresh = -math.inf
    if math.isfinite(incumbent):
        V = _completion_bound(U, W, Pc, offs, lo, hi, mu * beta)
        # prune when completion + lam*eps <= incumbent, with a rounding allowance
        thresh = incumbent - lam * p.eps - 1e-9 * scale
        V = V + 1e-9 * scale * np.isfinite(V)
    F = kernel(F, U, W, offs, Pc.astype(float), lo[1:], hi[1:], parents, False,
               V[1:], mu * beta, thresh)
    best = float(np.max(F))
    val = max(best + lam * p.eps, incumbent) if math.isfinite(incumbent) else best + lam * p.eps
    if not math.isfinite(val):
        return math.inf   # no cell sequence within the budget: claim nothing here
    return val + 1e-12 * (N + 1) * (scale + abs(val)) + 1e-300


def lattice_budget(problem: DistanceProblem, K: int, B: int, *, lam: float = 0.0,
                   primal: bool = False, incumbent: float = -math.inf, mu: float = 0.0
                   ) -> tuple[float, FloatArray | None]:
    """Rigorous upper bound (cells) or best lattice path (points) of the budget DP.

    Parameters
    ----------
    problem : DistanceProblem
    K : int
        Cells per rate step ``h*delta`` (cell width ``h*delta/K`` metres).
    B : int
        Risk units (``beta = eps/B``).
    lam : float
        Multiplier ``>= 0`` (bound only): the DP maximises ``sum P - lam*sum c_lb`` over the
        cell sequences whose counted units fit, plus ``lam*eps``. Every admissible profile
        has ``R <= eps`` and ``sum c_lb <= R``, so its value is still dominated; the penalty
        makes the relaxed budget (floor rounding, up to one unit per piece) nearly free.
    incumbent : float
        Value of an admissible profile (bound only). States whose optimistic completion
        cannot exceed it are pruned: a Lagrangian chain DP over the same cells, with the
        extra multiplier ``mu >= 0`` on the counted units, bounds every completion by
        ``V_k[i] + mu*beta*(B - b)``. The result is then ``max(DP value, incumbent)``,
        still an upper bound on the optimum (the optimum is either the incumbent's or
        above it, and then none of its states is pruned).
    mu : float
        The extra multiplier of the pruning bound.
    primal : bool
        False: return the bound over cells. True: the best admissible lattice path.

    Returns
    -------
    value : float
        The bound (``inf`` if numba is missing), or the path's counted value (``-inf`` if no
        lattice path meets the budget).
    x : (N+1,) ndarray or None
        The path's samples (metres) when ``primal``.
    """
    kernel = _kernel_fn()
    if kernel is None:
        return (math.inf if not primal else -math.inf), None
    K, B = int(K), int(B)
    if primal:
        return _primal_path(problem, K, B, kernel)
    lam = float(lam)
    if not (lam >= 0.0 and math.isfinite(lam)):
        return math.inf, None
    return _cell_bound(problem, K, B, lam, incumbent, mu, kernel), None
