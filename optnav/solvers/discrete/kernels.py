"""Compiled (numba) loops of the Lagrangian dynamic programmes of :mod:`.stages`.

Each kernel performs the same floating-point operations in the same order as the vectorised
numpy code it replaces (``(value - lam*risk) + completion`` and ``prefix + (value -
lam*risk)``, the first maximising rate on ties), so its tables are identical; it only avoids
the ``(multipliers, levels, rates)`` temporaries. Without numba, :data:`HAVE_NUMBA` is False
and :mod:`.stages` keeps its numpy code.

Shapes: ``M`` levels, ``K`` rates, ``N_e`` intervals, ``nl`` multipliers; ``patterns`` (P, M, K)
sums of ``P`` (``-inf`` where inadmissible), ``pattern`` (N_e,) the pattern of each interval,
``risk0`` (M, K) edge risks (0 where inadmissible), ``dest`` (M, K) end levels (the
backward kernels use its closed form ``clip(m + k - n_e, 0, M - 1)``, as
:func:`~optnav.solvers.discrete.stages.build_stages` makes it), ``pred``/``valid``
(M, K) start levels of the edges ending at a level and whether they exist, ``lo``/``hi``
(N_e + 1,) the band of levels of each layer.
"""

from __future__ import annotations

import numpy as np

from optnav._types import FloatArray, IntArray
from optnav.solvers._jit import HAVE_NUMBA, jit

__all__ = [
    "HAVE_NUMBA",
    "admissible_max_abs",
    "best_completion",
    "dominance_kernel",
    "extend_into",
    "lagrangian_backward_kernel",
    "lagrangian_forward_kernel",
    "lagrangian_path_kernel",
    "min_risk_backward_kernel",
    "min_risk_forward_kernel",
    "prefilter_counts",
]

@jit
def _dest(m: int, k: int, n_e: int, M: int) -> int:
    """End level of the edge with rate index ``k`` from level ``m``: ``clip(m + k - n_e, 0,
    M - 1)`` (``StageTables.dest``; the clipped edges are inadmissible)."""
    d = m + k - n_e
    if d < 0:
        return 0
    if d > M - 1:
        return M - 1
    return d


@jit
def _dest_range(m: int, n_e: int, K: int, d_lo: int, d_hi: int) -> tuple[int, int]:
    """The rate indices ``k`` whose end level ``m + k - n_e`` lies in ``[d_lo, d_hi)``."""
    return max(0, d_lo - m + n_e), min(K, d_hi - m + n_e)


@jit
def lagrangian_path_kernel(patterns: FloatArray, pattern: IntArray, risk0: FloatArray,
                           n_e: int, lam: float, lo: IntArray, hi: IntArray, G: FloatArray,
                           choice: np.ndarray, i_lo: int, i_hi: int) -> None:
    """Backward programme of ``sum(value - lam*risk)`` for one multiplier, intervals
    ``i_hi - 1`` down to ``i_lo`` (a chunk: the caller checks its deadline in between).

    ``G`` (M,) holds the completion scores of layer ``i_hi`` on entry (zeros at ``N_e``) and
    of layer ``i_lo`` on return; ``choice`` (N_e, M) int16 (zeros outside the bands, as
    ``StageTables.lagrangian_path`` makes it) receives the maximising first rate indices.
    Only the edges ending inside the next layer's band are visited (every other one scores
    ``-inf``): the first maximiser, and so the tables, are those of all edges.
    """
    M, K = risk0.shape
    N_e = choice.shape[0]
    Gn = np.empty(M)
    for i in range(i_hi - 1, i_lo - 1, -1):
        pat = patterns[pattern[i]]
        Gn[:] = -np.inf
        d_lo, d_hi = (0, M) if i + 1 == N_e else (lo[i + 1], hi[i + 1])
        for m in range(lo[i], hi[i]):
            best = -np.inf
            bk = 0
            k0, k1 = _dest_range(m, n_e, K, d_lo, d_hi)
            for k in range(k0, k1):
                w = (pat[m, k] - lam * risk0[m, k]) + G[m + k - n_e]
                if w > best:
                    best = w
                    bk = k
            choice[i, m] = bk
            Gn[m] = best
        G[:] = Gn


@jit
def lagrangian_backward_kernel(patterns: FloatArray, pattern: IntArray, risk0: FloatArray,
                               n_e: int, lams: FloatArray, lo: IntArray, hi: IntArray,
                               G: FloatArray, Gv: FloatArray, Gr: FloatArray,
                               choice: np.ndarray, i_lo: int, i_hi: int) -> None:
    """Fill the backward tables ``G``, ``Gv``, ``Gr`` (N_e + 1, M, nl) and ``choice``
    (nl, N_e, M) in place for intervals ``i_hi - 1`` down to ``i_lo`` (initialised by the
    caller as ``StageTables.lagrangian_backward`` does: ``G`` -inf with a zero last layer,
    ``Gv``, ``Gr``, ``choice`` zero). A level's multipliers are contiguous, so one edge is
    read once for all of them; edges ending outside the next band score ``-inf`` and are
    skipped (the same first maximisers)."""
    M, K = risk0.shape
    nl = lams.size
    N_e = G.shape[0] - 1
    best = np.empty(nl)
    bk = np.zeros(nl, dtype=np.int64)
    for i in range(i_hi - 1, i_lo - 1, -1):
        pat = patterns[pattern[i]]
        Gi = G[i + 1]
        d_lo, d_hi = (0, M) if i + 1 == N_e else (lo[i + 1], hi[i + 1])
        for m in range(lo[i], hi[i]):
            best[:] = -np.inf
            bk[:] = 0
            k0, k1 = _dest_range(m, n_e, K, d_lo, d_hi)
            for k in range(k0, k1):
                d = m + k - n_e
                pk = pat[m, k]
                rk = risk0[m, k]
                for li in range(nl):
                    w = (pk - lams[li] * rk) + Gi[d, li]
                    if w > best[li]:
                        best[li] = w
                        bk[li] = k
            for li in range(nl):
                b = bk[li]
                choice[li, i, m] = b
                G[i, m, li] = best[li]
                nxt = _dest(m, b, n_e, M)
                Gv[i, m, li] = pat[m, b] + Gv[i + 1, nxt, li]
                Gr[i, m, li] = risk0[m, b] + Gr[i + 1, nxt, li]


@jit
def lagrangian_forward_kernel(patterns: FloatArray, pattern: IntArray, risk0: FloatArray,
                              admissible: np.ndarray, n_e: int, start: int, lams: FloatArray,
                              lo: IntArray, hi: IntArray, F: FloatArray, Fv: FloatArray,
                              Fr: FloatArray, choice: np.ndarray, bk: IntArray, i_lo: int,
                              i_hi: int, G: FloatArray, eps: float, incumbent: float,
                              margin: float, prune: bool) -> None:
    """Fill the forward tables ``F``, ``Fv``, ``Fr`` (N_e + 1, M, nl) and ``choice``
    (nl, N_e, M) in place for intervals ``i_lo`` to ``i_hi - 1`` (initialised as
    ``StageTables.lagrangian_forward`` does: ``F`` -inf but 0 at ``d0`` in layer 0); the band
    of layer ``i + 1`` is ``lo[i + 1]:hi[i + 1]``; ``bk`` (M, nl) int64 is scratch.

    Edges are pushed from their start level (rows of the edge tables read in order) in
    decreasing start order, so the edges reaching one level arrive by increasing rate index
    and a strict ``>`` keeps the first maximiser: the same tables as pulling every rate index
    of every level (only the finite starts of layer ``i`` and the edges ending in the band
    of layer ``i + 1`` are visited; every other edge scores ``-inf``).

    With ``prune``, a start level whose node bound ``min_l (F[i, s, l] + G[i, s, l]) +
    lams[l]*eps`` plus ``margin`` is below ``incumbent`` (``G`` (N_e + 1, M, nl) the backward
    scores at the same multipliers) is on no path better than the incumbent: its score is set
    to ``-inf`` and nothing is pushed from it.
    """
    M, K = risk0.shape
    nl = lams.size
    for i in range(i_lo, i_hi):
        pat = patterns[pattern[i]]
        a, b = lo[i + 1], hi[i + 1]
        bk[a:b] = 0
        Fi = F[i]
        Fn = F[i + 1]
        s_lo, s_hi = (start, start + 1) if i == 0 else (lo[i], hi[i])
        for s in range(s_hi - 1, s_lo - 1, -1):
            if prune:
                node = np.inf
                for li in range(nl):
                    t = (Fi[s, li] + G[i, s, li]) + lams[li] * eps
                    if t < node:
                        node = t
                if not node + margin >= incumbent:
                    Fi[s, :] = -np.inf
                    continue
            k0, k1 = _dest_range(s, n_e, K, a, b)
            for k in range(k0, k1):
                if not admissible[s, k]:
                    continue
                m = s + k - n_e
                pk = pat[s, k]
                rk = risk0[s, k]
                for li in range(nl):
                    c = Fi[s, li] + (pk - lams[li] * rk)
                    if c > Fn[m, li]:
                        Fn[m, li] = c
                        bk[m, li] = k
        for m in range(a, b):
            for li in range(nl):
                kb = bk[m, li]
                choice[li, i, m] = kb
                src = _dest(m, 2 * n_e - kb, n_e, M)  # the start level, clipped as ``pred``
                Fv[i + 1, m, li] = Fv[i, src, li] + pat[src, kb]
                Fr[i + 1, m, li] = Fr[i, src, li] + risk0[src, kb]


@jit
def min_risk_backward_kernel(risk: FloatArray, n_e: int, start: int, R: FloatArray,
                             choice: np.ndarray, i_lo: int, i_hi: int) -> None:
    """Least risk to the end from every (layer, level) reachable from ``d0`` (level
    ``start``), ``R`` (N_e + 1, M), and the first rate of a minimising completion, ``choice``
    (N_e, M) int16 (the first minimiser on ties), as ``StageTables.min_risk_backward``
    computes them, filled in place for the layers ``i_hi - 1`` down to ``i_lo`` (``R`` inf
    with a zero last layer on the first call). Levels farther than ``n_e * i`` from ``d0``
    at layer ``i`` are left at ``inf``/0: no path from ``d0`` visits them."""
    M, K = risk.shape
    for i in range(i_hi - 1, i_lo - 1, -1):
        reach = n_e * i
        for m in range(max(0, start - reach), min(M, start + reach + 1)):
            best = np.inf
            bk = 0
            for k in range(K):
                w = risk[m, k] + R[i + 1, _dest(m, k, n_e, M)]
                if k == 0 or w < best:
                    best = w
                    bk = k
            choice[i, m] = bk
            R[i, m] = best


@jit
def min_risk_forward_kernel(risk: FloatArray, admissible: np.ndarray, n_e: int, start: int,
                            R: FloatArray, i_lo: int, i_hi: int) -> None:
    """Least risk from ``d0`` (level ``start``) to every (layer, level), ``R`` (N_e + 1, M),
    filled in place for the layers ``i_lo + 1`` to ``i_hi`` (``R`` inf but 0 at ``d0`` in
    layer 0 on the first call), as ``StageTables.min_risk_forward`` computes it; only the
    levels within ``n_e * (i + 1)`` of ``d0`` are visited (the others stay ``inf``)."""
    M, K = risk.shape
    for i in range(i_lo, i_hi):
        reach = n_e * (i + 1)
        for m in range(max(0, start - reach), min(M, start + reach + 1)):
            best = np.inf
            for k in range(K):
                s = m - (k - n_e)
                if s < 0 or s >= M or not admissible[s, k]:
                    continue
                w = R[i, s] + risk[s, k]
                if w < best:
                    best = w
            R[i + 1, m] = best


@jit
def prefilter_counts(cs: FloatArray, row: IntArray, thr: FloatArray) -> IntArray:
    """Per label ``j``: how many leading entries of the non-increasing row ``cs[row[j]]``
    (U, K) are ``>= thr[j]`` (n,) (a binary search, as the numpy prefilter of the label
    search computes it); int64 (n,)."""
    n = row.size
    K = cs.shape[1]
    out = np.empty(n, dtype=np.int64)
    for j in range(n):
        r = row[j]
        t = thr[j]
        lo = 0
        hi = K
        while lo < hi:
            mid = (lo + hi) // 2
            if cs[r, mid] >= t:
                lo = mid + 1
            else:
                hi = mid
        out[j] = lo
    return out


@jit
def extend_into(c_lo: int, c_hi: int, counts: IntArray, row: IntArray, order: IntArray,
                start: IntArray, dest: IntArray, forward: bool, level: IntArray,
                value: FloatArray, risk: FloatArray, edge_risk: FloatArray,
                edge_value: FloatArray, rest: FloatArray, bound_rows: FloatArray,
                lams: FloatArray, eps: float, budget: float, margin: float,
                incumbent: float, lev_o: IntArray, val_o: FloatArray, rsk_o: FloatArray,
                ub_o: FloatArray, src_o: IntArray, kk_o: np.ndarray, offset: int
                ) -> tuple[int, int, int]:
    """The extensions of labels ``c_lo:c_hi`` that pass the feasibility and bound tests,
    written into the candidate buffers from index ``offset`` on.

    For each label ``j`` (level ``level[j]``, value, risk) and each of its first
    ``counts[j]`` edges in the order ``order[row[j]]``: the edge start ``m = start[row[j], k]``
    (``start`` (U, K): one row per distinct label level, as ``order``),
    the new level (``dest[m, k]`` forward, ``m`` backward), the risk ``risk[j] +
    edge_risk[m, k]`` (kept when ``+ rest[new level] <= budget``), the value ``value[j] +
    edge_value[m, k]`` and the bound ``min_l (value + (eps - risk)*lams[l]) +
    bound_rows[new level, l]`` (kept when ``bound + margin >= incumbent``), in the order the
    numpy code generates them. The buffers ``lev_o``, ``val_o``, ``rsk_o``, ``ub_o``,
    ``src_o``, ``kk_o`` (new levels, values, risks, bounds, source labels, rate indices)
    must hold ``offset + sum(counts[c_lo:c_hi])`` entries. Returns the number written and
    the counts pruned by feasibility and by bound.
    """
    nl = lams.size
    n_out = offset
    n_feas = 0
    n_bound = 0
    for j in range(c_lo, c_hi):
        rj = row[j]
        for rank in range(counts[j]):
            k = order[rj, rank]
            m = start[rj, k]
            lev = dest[m, k] if forward else m
            rs = risk[j] + edge_risk[m, k]
            if not rs + rest[lev] <= budget:
                n_feas += 1
                continue
            v = value[j] + edge_value[m, k]
            ub = (v + (eps - rs) * lams[0]) + bound_rows[lev, 0]
            for li in range(1, nl):
                u = (v + (eps - rs) * lams[li]) + bound_rows[lev, li]
                if u < ub:
                    ub = u
            if not ub + margin >= incumbent:
                n_bound += 1
                continue
            lev_o[n_out] = lev
            val_o[n_out] = v
            rsk_o[n_out] = rs
            ub_o[n_out] = ub
            src_o[n_out] = j
            kk_o[n_out] = k
            n_out += 1
    return n_out - offset, n_feas, n_bound


@jit
def admissible_max_abs(patterns: FloatArray, admissible: np.ndarray, risk: FloatArray
                       ) -> tuple[FloatArray, float]:
    """``max(|patterns[q]|)`` over admissible edges (0 if none) per pattern, (P,), and the
    largest admissible edge risk (0 if none): the scales of the solver's rounding margin."""
    P = patterns.shape[0]
    M, K = admissible.shape
    out = np.zeros(P)
    rmax = 0.0
    for m in range(M):
        for k in range(K):
            if admissible[m, k]:
                for q in range(P):
                    a = abs(patterns[q, m, k])
                    if a > out[q]:
                        out[q] = a
                if risk[m, k] > rmax:
                    rmax = risk[m, k]
    return out, rmax


@jit
def dominance_kernel(level: IntArray, value: FloatArray, risk: FloatArray, ub: FloatArray,
                     margin: float, incumbent: float, n_levels: int) -> tuple[IntArray, int]:
    """Indices of the labels kept by the bound test and dominance, in (level, risk) order.

    A label passes the bound test when ``ub + margin >= incumbent``. Among those, per level, a
    label is kept when no other label has risk ``<=`` and value ``>=`` it, ties going to the
    first in input order: exactly the labels (and the order) that ``numpy.lexsort((-value,
    risk, level))`` followed by a strict running maximum of value per level keeps (the numpy
    ``_dominance`` of :mod:`.exact`). Buckets by level (a counting sort, ``n_levels`` (int)
    the level count), then a stable sort by risk inside each bucket: ``O(n log b)`` for
    buckets of ``b`` labels, no ``(n,)`` sort of the whole layer.

    Parameters
    ----------
    level : (n,) int ndarray
        Level index of each label, in ``[0, n_levels)``.
    value, risk, ub : (n,) ndarray
        Prefix (or suffix) value, risk and completion bound of each label.
    margin, incumbent : float
        Rounding margin and incumbent value of the bound test.

    Returns
    -------
    keep : (k,) int64 ndarray
        The kept labels.
    passed : int
        How many labels passed the bound test.
    """
    n = level.size
    count = np.zeros(n_levels + 1, dtype=np.int64)
    for j in range(n):
        if ub[j] + margin >= incumbent:
            count[level[j] + 1] += 1
    for m in range(n_levels):
        count[m + 1] += count[m]
    first = count[:-1].copy()
    bucket = np.empty(count[n_levels], dtype=np.int64)
    for j in range(n):  # input order kept inside each bucket
        if ub[j] + margin >= incumbent:
            lv = level[j]
            bucket[first[lv]] = j
            first[lv] += 1
    out = np.empty(count[n_levels], dtype=np.int64)
    n_out = 0
    for m in range(n_levels):
        a, b = count[m], count[m + 1]
        if a == b:
            continue
        idx = bucket[a:b]
        rs = np.empty(b - a)
        for t in range(b - a):
            rs[t] = risk[idx[t]]
        srt = idx[np.argsort(rs, kind="mergesort")]  # by risk, stable
        best = -np.inf
        t = 0
        nb = b - a
        while t < nb:  # runs of equal risk: their best value, first in input order
            r0 = risk[srt[t]]
            top = srt[t]
            tv = value[top]
            u = t + 1
            while u < nb and risk[srt[u]] == r0:
                if value[srt[u]] > tv:
                    top = srt[u]
                    tv = value[top]
                u += 1
            if t == 0 or tv > best:  # the first run of a level is always kept
                out[n_out] = top
                n_out += 1
                best = tv
            t = u
    return out[:n_out], count[n_levels]


@jit
def best_completion(level: IntArray, value: FloatArray, risk: FloatArray, layer: int,
                    score: FloatArray, t_value: FloatArray, t_risk: FloatArray,
                    budget: float) -> tuple[int, int, float]:
    """The best label completed by a Lagrangian-optimal completion within ``budget``.

    For each multiplier ``l`` (outer) and label ``j`` (inner) with a finite ``score[layer,
    level[j], l]`` and ``risk[j] + t_risk[layer, level[j], l] <= budget``, the total value
    ``value[j] + t_value[layer, level[j], l]``; tables (N_e + 1, M, nl). Returns ``(l, j,
    total)`` of the first largest total in that order (``(-1, -1, -inf)`` if none): what
    ``argmax`` over the ``(nl, n)`` array of totals (``-inf`` where excluded) picks.
    """
    nl = score.shape[2]
    best = -np.inf
    bl = -1
    bj = -1
    for li in range(nl):
        for j in range(level.size):
            m = level[j]
            if not np.isfinite(score[layer, m, li]):
                continue
            if not risk[j] + t_risk[layer, m, li] <= budget:
                continue
            tv = value[j] + t_value[layer, m, li]
            if tv > best:
                best = tv
                bl = li
                bj = j
    return bl, bj, best
