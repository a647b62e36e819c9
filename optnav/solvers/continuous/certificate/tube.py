"""A two-level split-tent band bound: a coarse pass prunes, a fine pass runs in the tube left.

Same relaxation as :mod:`.band` (budget relaxed with ``lam``, tent risk split at fixed
times ``s_k`` so that the chain is separable, ``sum_k phi_k(x_k)`` under ``|x_k - x_{k-1}|
<= r``, samples rounded up to a rate-aligned grid ``d0 + j*s``, cell bounds of ``phi_k``
from the cell's ends plus ``s^2/8`` times a bound on ``-phi_k''``), organised for long
horizons:

1. *coarse pass* on the grid ``r/K_c`` with the split times rounded to ``delta/Q`` (shared
   tables): a backward DP stores ``B_k(j)``, the best relaxed value of the stages after
   ``k`` from cell ``j`` (float32 rounded up, so still an upper bound), then a forward DP
   gives ``F_k(j)``; ``F_k(j) + B_k(j)`` bounds every path through cell ``j`` at stage
   ``k``. Cells whose bound is below the target (the incumbent times ``1 + tol``) are
   pruned; the largest pruned value is kept.
2. *fine pass* on the grid ``r/(m K_c)`` (nested in the coarse one, so a sample rounded up
   to the fine grid stays in its coarse cell) over the hull of the live cells of each
   stage only, with each stage's exact split times (no table sharing needed: the tube is
   narrow), the window maximum by a monotone deque.

Every continuous path either stays in live coarse cells, so the fine pass bounds it, or
meets a pruned cell, so the coarse bound through that cell bounds it: the result
``max(fine, largest pruned) + lam*eps + margins`` is a rigorous upper bound on the optimum.
Memory: the coarse ``B`` table, ``4 N M_c`` bytes (``M_c = (D2 - D1) K_c / r`` cells).
"""

from __future__ import annotations

import math
import time

import numpy as np

from optnav._types import FloatArray, IntArray
from optnav.problem import DistanceProblem
from optnav.solvers._jit import jit
from optnav.solvers.continuous.certificate.band import Grid, _second_order_ok, second_order_cells
from optnav.solvers.continuous.reduction import antiderivative, rate_limit

__all__ = ["tube_bound"]


def _A(p: DistanceProblem, x: FloatArray, t: FloatArray) -> FloatArray:
    """``(G(x + h t) - G(x))/h`` elementwise (``t >= 0`` seconds): risk of rising at rate ``h``."""
    return (antiderivative(p, x + p.h * t) - antiderivative(p, x)) / p.h


def cell_bounds(p: DistanceProblem, lam: float, lo: FloatArray, up: FloatArray,
                t_in: FloatArray, t_out: FloatArray) -> FloatArray:
    """Upper bounds of ``phi = P - lam (A(., t_in) + A(., t_out))`` on cells ``[lo, up]``.

    All arrays have one shape; cells within ``[D1, D2]``, metres; times in ``[0, delta]``.
    First order (``P`` and ``A`` non-increasing): ``P(lo) - lam A(up)``. Second order when
    the models give curvature bounds (:func:`.band.second_order_cells`: ``P''`` and ``C'``
    bounded on each cell by the models' ``second_derivative_bound``/``derivative_bound``,
    breakpoints and the kinks ``D2 - h t`` as candidate points): the largest of ``phi`` at
    the ends and candidates plus ``(up-lo)^2/8`` times a bound on ``-phi''``. The smaller of
    the two.
    """
    A_up = _A(p, up, t_in) + _A(p, up, t_out)
    P_lo = np.asarray(p.reception(lo), float)
    first = P_lo - lam * A_up
    if not _second_order_ok(p):
        return first
    phi_up = np.asarray(p.reception(up), float) - lam * A_up
    phi_lo = P_lo - lam * (_A(p, lo, t_in) + _A(p, lo, t_out))
    return np.minimum(first, second_order_cells(p, lam, lo, up, t_in, t_out, phi_lo, phi_up))


def _splits(p: DistanceProblem, x: FloatArray) -> FloatArray:
    """Apex times of the tents of ``x`` (N+1,), seconds (N,)."""
    return np.clip((np.diff(x) + rate_limit(p)) / (2.0 * p.h), 0.0, p.delta)


@jit
def _window_max(V: FloatArray, K: int, plo: int, phi: int, lo: int, hi: int,
                out: FloatArray, dq: IntArray) -> None:  # pragma: no cover - numba kernel
    """``out[j - lo] = max(V[i] : |i - j| <= K, plo <= i <= phi)`` for ``lo <= j <= hi``
    (``-inf`` when empty), by a monotone deque over ``i``."""
    head = 0
    tail = 0
    i = max(plo, lo - K)
    for j in range(lo, hi + 1):
        top = min(phi, j + K)
        while i <= top:
            while tail > head and V[dq[tail - 1]] <= V[i]:
                tail -= 1
            dq[tail] = i
            tail += 1
            i += 1
        while tail > head and dq[head] < j - K:
            head += 1
        out[j - lo] = V[dq[head]] if tail > head else -np.inf


@jit
def _coarse_backward(U: FloatArray, pair: IntArray, lo: IntArray, hi: IntArray, K: int,
                     B: np.ndarray) -> None:  # pragma: no cover - numba kernel
    """``B[k, j]``: best ``sum_{i>k} U[pair[i-1], j_i]`` from ``j_k = j`` (stages ``1..N``;
    ``lo/hi`` the reachable cells per stage), float32 rounded up."""
    N = pair.size
    M = U.shape[1]
    Vn = np.zeros(M)
    W = np.empty(M)
    out = np.empty(M)
    dq = np.empty(M + 2 * K + 2, dtype=np.int64)
    for j in range(M):
        B[N, j] = 0.0
    for k in range(N - 1, -1, -1):
        row = U[pair[k]]  # stage k+1
        for j in range(M):
            W[j] = Vn[j] + row[j] if lo[k + 1] <= j <= hi[k + 1] else -np.inf
        _window_max(W, K, lo[k + 1], hi[k + 1], lo[k], hi[k], out, dq)
        for j in range(M):
            Vn[j] = -np.inf
        for j in range(lo[k], hi[k] + 1):
            v = out[j - lo[k]]
            Vn[j] = v
            f = np.float32(v)
            if f < v:
                f = np.nextafter(f, np.float32(np.inf))
            B[k, j] = f


@jit
def _coarse_forward(U: FloatArray, pair: IntArray, lo: IntArray, hi: IntArray, K: int,
                    B: np.ndarray, v0: float, thresh: float, alo: IntArray,
                    ahi: IntArray) -> float:  # pragma: no cover - numba kernel
    """Forward DP with pruning: ``alo/ahi[k]`` the hull of the cells whose ``F + B`` reaches
    ``thresh`` (``alo > ahi``: none); returns the largest ``F + B`` of a pruned cell."""
    N = pair.size
    M = U.shape[1]
    V = np.full(M, -np.inf)
    V[lo[0]] = v0
    out = np.empty(M)
    dq = np.empty(M + 2 * K + 2, dtype=np.int64)
    pruned = -np.inf
    alo[0] = lo[0]
    ahi[0] = hi[0]
    for k in range(1, N + 1):
        _window_max(V, K, lo[k - 1], hi[k - 1], lo[k], hi[k], out, dq)
        row = U[pair[k - 1]]
        a = M
        b = -1
        for j in range(M):
            V[j] = -np.inf
        for j in range(lo[k], hi[k] + 1):
            f = out[j - lo[k]] + row[j]
            V[j] = f
            through = f + B[k, j]
            if through >= thresh:
                a = min(a, j)
                b = max(b, j)
            elif through > pruned:
                pruned = through
        alo[k] = a
        ahi[k] = b
    return pruned


@jit
def _fine_dp(Uf: FloatArray, off: IntArray, lo: IntArray, hi: IntArray, K: int,
             k_lo: int, k_hi: int, V: FloatArray) -> bool:  # pragma: no cover - numba kernel
    """Band DP over the per-stage ranges ``lo[k]..hi[k]`` for the stages ``k_lo..k_hi-1``;
    ``V`` (M,) the scores of stage ``k_lo - 1`` on entry (``-inf`` outside its range), of
    stage ``k_hi - 1`` on return; ``Uf[off[k - k_lo] + j - lo[k]]`` the cell bound of stage
    ``k`` at cell ``j``. Returns False when a stage has no live cell (every path pruned)."""
    M = V.size
    out = np.empty(M)
    dq = np.empty(M + 2 * K + 2, dtype=np.int64)
    for k in range(k_lo, k_hi):
        if lo[k] > hi[k]:
            return False
        _window_max(V, K, lo[k - 1], hi[k - 1], lo[k], hi[k], out, dq)
        for j in range(lo[k - 1], hi[k - 1] + 1):
            V[j] = -np.inf
        base = off[k - k_lo] - lo[k]
        for j in range(lo[k], hi[k] + 1):
            V[j] = out[j - lo[k]] + Uf[base + j]
    return True


def _start(g: Grid, down: bool) -> int:
    """Cell of ``d0``: ``j0`` (samples rounded up, ``d0`` the top of its cell) or ``j0 + 1``
    (rounded down: ``d0`` the bottom of the closed cell ``[g_j0, g_j0+1]``)."""
    return min(g.j0 + 1, g.M - 1) if down else g.j0


def _ranges(g: Grid, N: int, down: bool) -> tuple[IntArray, IntArray]:
    """Reachable cells ``lo[k]..hi[k]`` of each stage ``0..N`` on the grid ``g``."""
    k = np.arange(N + 1, dtype=np.int64)
    j0 = _start(g, down)
    return (np.maximum(0, j0 - k * g.K).astype(np.int64),
            np.minimum(g.M - 1, j0 + k * g.K).astype(np.int64))


def _cells(p: DistanceProblem, g: Grid, j: IntArray) -> tuple[FloatArray, FloatArray]:
    """Ends ``(lo, up)`` of the cells ``(g_{j-1}, g_j] cap [D1, D2]`` (metres)."""
    up = np.minimum(g.base + g.s * j, p.D2)
    lo = np.minimum(np.maximum(g.base + g.s * (j - 1), p.D1), up)
    return lo, up


def _stage_times(p: DistanceProblem, s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(t_in, t_out)`` of the stages ``1..N`` from the apex times ``s`` (N,), seconds."""
    return p.delta - s, np.concatenate([s[1:], [0.0]])


def _margin(p: DistanceProblem, lam: float, absmax: float) -> float:
    """Floating-point allowance of an ``N``-stage DP (as in :func:`.band.band_bound`)."""
    rel = 1e-14 if p.risk.exact_integral else 4e-12
    Gmax = float(np.max(np.abs(antiderivative(p, np.array([p.D1, p.D2]))))) + 1e-300
    N = p.N
    return N * (rel * lam * 4.0 * Gmax / p.h + 2.3e-16 * absmax) + N * N * 1.2e-16 * absmax


def _coarse(p: DistanceProblem, lam: float, s: FloatArray, K: int, Q: int,
            target: float, down: bool) -> tuple[Grid, IntArray, IntArray, float, float]:
    """Coarse pass: ``(grid, live lo, live hi, largest pruned bound, coarse bound)``, the
    bounds including ``lam*eps`` and the margin."""
    g = Grid(p, K)
    N = p.N
    q = np.rint(s / p.delta * Q).astype(np.int64)
    sq = np.asarray(q * (p.delta / Q), dtype=np.float64)
    t_in, t_out = _stage_times(p, sq)
    codes = np.stack([q, np.concatenate([q[1:], [-1]])], axis=1)
    uniq, first, pair = np.unique(codes, axis=0, return_index=True, return_inverse=True)
    lo_c, up_c = _cells(p, g, np.arange(g.M))
    U = np.empty((uniq.shape[0], g.M))
    for i in range(uniq.shape[0]):
        k = int(first[i])
        U[i] = cell_bounds(p, lam, lo_c, up_c, np.full(g.M, t_in[k]), np.full(g.M, t_out[k]))
    x0 = np.array([p.d0])
    v0 = float(p.reception(x0)[0] - lam * _A(p, x0, np.array([sq[0]]))[0])
    lo, hi = _ranges(g, N, down)
    B = np.empty((N + 1, g.M), dtype=np.float32)
    pair = pair.ravel().astype(np.int64)
    _coarse_backward(U, pair, lo, hi, g.K, B)
    margin = _margin(p, lam, float(np.max(np.abs(U))) + abs(v0))
    coarse = v0 + float(B[0, _start(g, down)]) + lam * p.eps + margin
    alo = np.empty(N + 1, dtype=np.int64)
    ahi = np.empty(N + 1, dtype=np.int64)
    pruned = _coarse_forward(U, pair, lo, hi, g.K, B, v0, target - lam * p.eps - margin,
                             alo, ahi)
    return g, alo, ahi, pruned + lam * p.eps + margin, coarse


def _stage_cells(p: DistanceProblem, lam: float, g: Grid, first: IntArray, w: IntArray,
                 t_in: FloatArray, t_out: FloatArray) -> FloatArray:
    """:func:`cell_bounds` of consecutive stages, cells ``first[i] .. first[i] + w[i] - 1``
    of stage ``i`` (times ``t_in[i], t_out[i]``), concatenated; the model is evaluated once
    per grid point (each point is the top of one cell and the bottom of the next)."""
    npts = w + 1
    poff = np.concatenate([[0], np.cumsum(npts)[:-1]])
    j = np.arange(int(npts.sum())) - np.repeat(poff, npts) + np.repeat(first - 1, npts)
    x = np.clip(g.base + g.s * j, p.D1, p.D2)
    ti, to = np.repeat(t_in, npts), np.repeat(t_out, npts)
    G0 = antiderivative(p, x)
    Ain = (antiderivative(p, x + p.h * ti) - G0) / p.h
    Aout = (antiderivative(p, x + p.h * to) - G0) / p.h
    Pp = np.asarray(p.reception(x), float)
    # cell c of stage i: points poff[i] + c (bottom) and poff[i] + c + 1 (top)
    coff = np.concatenate([[0], np.cumsum(w)[:-1]])
    cb = np.arange(int(w.sum())) - np.repeat(coff, w) + np.repeat(poff, w)
    ct = cb + 1
    A_up = Ain[ct] + Aout[ct]
    first_order = Pp[cb] - lam * A_up
    if not _second_order_ok(p):
        return first_order
    phi = Pp - lam * (Ain + Aout)
    second = second_order_cells(p, lam, x[cb], x[ct], ti[ct], to[ct], phi[cb], phi[ct])
    return np.minimum(first_order, second)


def tube_bound(p: DistanceProblem, lam: float, x_split: FloatArray, target: float, *,
               K_c: int = 2, m: int = 64, Q: int = 256, max_cells: float = 2e8,
               deadline: float = math.inf, down: bool = False) -> tuple[float, str]:
    """Rigorous upper bound ``lam*eps + max sum_k phi_k(x_k) + margins`` on the optimum.

    Parameters
    ----------
    p : DistanceProblem
    lam : float
        Multiplier ``>= 0``, units of ``P`` per unit of risk.
    x_split : (N+1,) ndarray
        Samples whose tent apex times are the split times (tight when they are the
        maximiser's), metres.
    target : float
        Paths whose coarse bound is below this are pruned (the incumbent times ``1 + tol``),
        units of ``sum P``.
    K_c, m : int
        Coarse cells per rate step, and fine cells per coarse cell.
    Q : int
        Coarse split times are rounded to multiples of ``delta/Q``.
    max_cells : float
        The fine pass is skipped (the coarse bound returned) beyond this many cells.
    deadline : float
        ``time.perf_counter()`` value checked between chunks of fine stages.
    down : bool
        Round samples down instead of up (``d0`` at the bottom of its cell instead of the
        top; both are valid). The cell relaxation lets a full-rate run from ``d0`` gain one
        cell per stage toward the cell's far end, a first-order error: rounding down
        removes it for runs that descend, rounding up for runs that ascend.

    Returns
    -------
    bound : float
        ``inf`` when ``lam`` is not a finite number ``>= 0``.
    detail : str
        The grids, the tube's size, or why the fine pass did not run.
    """
    if not (math.isfinite(lam) and lam >= 0.0):
        return math.inf, "no multiplier"
    N = p.N
    s = np.asarray(_splits(p, np.asarray(x_split, dtype=float)), dtype=float)
    gc, alo, ahi, pruned, coarse = _coarse(p, lam, s, K_c, Q, target, down)
    gf = Grid(p, K_c * m)
    lo_c = round((gc.base - p.d0) / gc.s)
    lo_f = round((gf.base - p.d0) / gf.s)
    rlo, rhi = _ranges(gf, N, down)
    flo = np.maximum(rlo, (alo + lo_c - 1) * m - lo_f + 1)
    fhi = np.minimum(rhi, (ahi + lo_c) * m - lo_f)
    flo[0] = fhi[0] = _start(gf, down)
    width = np.maximum(fhi - flo + 1, 0)
    total = float(width[1:].sum())
    if total > max_cells:
        return coarse, f"coarse r/{K_c} only (tube of {total:.3g} fine cells)"
    if np.any(width[1:] == 0):  # every path pruned
        return min(coarse, max(pruned, -math.inf)), f"every path pruned at r/{K_c}"
    t_in, t_out = _stage_times(p, s)
    x0 = np.array([p.d0])
    v0 = float(p.reception(x0)[0] - lam * _A(p, x0, np.array([s[0]]))[0])
    V = np.full(gf.M, -np.inf)
    V[_start(gf, down)] = v0
    absmax = abs(v0)
    k = 1
    chunk = max(1.0, 2e6)
    while k <= N:
        if time.perf_counter() > deadline:
            return coarse, "deadline during the fine pass"
        csum = np.cumsum(width[k:])
        k_hi = k + int(np.searchsorted(csum, chunk)) + 1
        k_hi = min(max(k_hi, k + 1), N + 1)
        w = width[k:k_hi]
        off = np.concatenate([[0], np.cumsum(w)[:-1]]).astype(np.int64)
        Uf = _stage_cells(p, lam, gf, flo[k:k_hi], w, t_in[k - 1:k_hi - 1], t_out[k - 1:k_hi - 1])
        absmax = max(absmax, float(np.max(np.abs(Uf))))
        if not _fine_dp(Uf, off, flo, fhi, gf.K, k, k_hi, V):
            break
        k = k_hi
    fine = float(np.max(V[flo[N]:fhi[N] + 1])) if k > N else -math.inf
    bound = max(fine + lam * p.eps + _margin(p, lam, absmax), pruned)
    return min(bound, coarse), (f"coarse r/{K_c}, fine r/{K_c * m} on {total:.3g} cells "
                                f"({total / max(N, 1):.0f} per stage)")


def tube_search(p: DistanceProblem, lam: float, x_split: FloatArray, value: float, tol: float,
                deadline: float = math.inf, m0: int = 8, m_max: int = 1024) -> tuple[float, str]:
    """:func:`tube_bound` with the fine grid refined until the relative gap to ``value`` is
    at most ``tol`` (or it stops falling: a duality gap, or ``m_max``, or the deadline).

    The fine pass's error is first order in the spacing on the stages where the rate bound
    is active (and second order elsewhere), so the next ``m`` is predicted from the last
    gap as ``m * gap / (0.4 tol)``. When the models give no curvature bounds every cell is
    first order, the gap falls only as ``1/m``, and the search stops once even ``m_max``
    cannot reach ``tol`` (a 1/d^2 callable at N = 1e3: gap 1.2e-3 at r/16 in about 3 s per
    pass, where refining to ``m_max`` took over 15 minutes). Returns the smallest bound and
    its detail.
    """
    K_c = 2 if p.N <= 200_000 else 1
    target = value + 0.5 * tol * abs(value)
    first_order = not _second_order_ok(p)
    m = m0
    best, detail, last = math.inf, "", math.inf
    down = False
    # the better rounding direction, on the first grid: the profile's dominant direction at
    # the full rate first (rounding down suits descents), the other only when it misses tol
    r = rate_limit(p)
    steps = np.diff(np.asarray(x_split, dtype=float))
    descends = float(np.sum(steps < -0.5 * r)) > float(np.sum(steps > 0.5 * r))
    for trial in ((True, False) if descends else (False, True)):
        b, d = tube_bound(p, lam, x_split, target, K_c=K_c, m=m, deadline=deadline, down=trial)
        if b < best:
            best, detail, down = b, f"{d}, rounded {'down' if trial else 'up'}", trial
        if (best - value) / max(abs(value), 1e-300) <= tol or time.perf_counter() > deadline:
            return best, detail
    while True:
        t = time.perf_counter()
        b, d = tube_bound(p, lam, x_split, target, K_c=K_c, m=m, deadline=deadline, down=down)
        if b < best:
            best, detail = b, f"{d}, rounded {'down' if down else 'up'}"
        gap = (best - value) / max(abs(value), 1e-300)
        if gap <= tol or m >= m_max or gap > 0.7 * last:
            return best, detail
        if first_order and gap * m / m_max > tol:
            # first-order cells (models without curvature bounds): the gap falls only as
            # 1/m, so even m_max misses tol; a finer pass would cost m_max/m times this one
            return best, f"{detail}; first-order cells: tol out of reach at r/{K_c * m_max}"
        last = gap
        m_new = min(m_max, max(2 * m, math.ceil(m * gap / (0.4 * tol))))
        if time.perf_counter() + (time.perf_counter() - t) * m_new / m > deadline:
            return best, detail
        m = m_new
