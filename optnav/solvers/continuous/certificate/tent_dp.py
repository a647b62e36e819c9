"""Kernels of the exact Lagrangian DP over lattice paths, tent risks from a half-lattice table.

A lattice of spacing ``r/K`` (``r = h delta``, the rate step) holds the samples; the tent
between lattice points ``i`` and ``j`` has its apex on the half-lattice, so the table
``Gh[q]`` of the risk's antiderivative at half-lattice points ``q`` (point ``j`` is ``q = 2j``,
the apex of ``i, j`` is ``q = i + j + K``) gives every tent's exact risk
``(2 G(apex) - G(g_i) - G(g_j))/h``. :func:`relax_stage` is one stage of the DP of
``sum P - lam * risk``; :func:`grid_dp` runs it over the reachable band of a rate-aligned
grid (:mod:`.band`), :func:`corridor_dp` over per-stage corridors (:mod:`.corridor`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from optnav._types import FloatArray, IntArray
from optnav.solvers._jit import jit

__all__ = ["corridor_dp", "grid_dp", "relax_stage"]


@jit
def grid_dp(Pg: FloatArray, Gh: FloatArray, j0: int, K: int, k_lo: int, k_hi: int,
             lam: float, h: float, back: NDArray[np.int8], V: FloatArray,
             W: FloatArray) -> None:  # pragma: no cover - numba kernel
    """Forward DP of ``L_lam`` over grid profiles, one chunk of stages.

    The stages are ``k_lo`` to ``k_hi - 1``. ``V`` (M,) holds the scores of stage
    ``k_lo - 1`` on entry (``-inf`` but ``Pg[j0]`` at ``j0`` before stage 1) and of stage
    ``k_hi - 1`` on return; ``W`` (M,) is work space, ``-inf`` initially; ``back[k, j]`` the
    best offset into ``j``."""
    M = Pg.size
    scale = lam / h
    for k in range(k_lo, k_hi):
        lo = max(0, j0 - k * K)
        hi = min(M - 1, j0 + k * K)
        plo = max(0, j0 - (k - 1) * K)
        phi = min(M - 1, j0 + (k - 1) * K)
        relax_stage(V, Pg, Gh, K, scale, plo, phi, lo, hi, W, back[k], 0)
        for j in range(lo, hi + 1):
            V[j] = W[j]


@jit
def relax_stage(V: FloatArray, Pg: FloatArray, Gh: FloatArray, K: int, scale: float, plo: int,
                phi: int, lo: int, hi: int, W: FloatArray, back: NDArray[np.int8],
                off: int) -> None:  # pragma: no cover - numba kernel
    """One stage of the exact Lagrangian DP on a lattice of spacing ``r/K``.

    ``W[j] = Pg[j] + max_i (V[i] - scale (2 G(apex) - G(g_i) - G(g_j)))`` over the
    predecessors ``i`` in ``plo..phi`` within ``K`` steps of ``j``, for ``j`` in ``lo..hi``,
    and ``back[j - off]`` the best offset ``i - j``.

    ``Gh[q]``: the antiderivative ``G`` at half-lattice point ``q`` (lattice point ``j`` is
    ``q = 2j``, the apex of the tent between ``i`` and ``j`` is ``q = i + j + K``), so the
    tent's risk is ``(2 G(apex) - G(g_i) - G(g_j))/h``; ``scale = lam/h``. ``V[i] = -inf``
    marks unreachable predecessors; ``W[j]`` is ``-inf`` when ``j`` has none."""
    ninf = -np.inf
    for j in range(lo, hi + 1):
        best = ninf
        barg = 0
        g2j = Gh[2 * j]
        for i in range(max(plo, j - K), min(phi, j + K) + 1):
            v = V[i]
            if v == ninf:
                continue
            v -= scale * (2.0 * Gh[i + j + K] - Gh[2 * i] - g2j)
            if v > best:
                best = v
                barg = i - j
        W[j] = best + Pg[j]
        back[j - off] = barg


@jit
def corridor_dp(Pl: FloatArray, Gh: FloatArray, lo: IntArray, hi: IntArray, K: int,
                 lam: float, h: float, back: NDArray[np.int8], V: FloatArray,
                 W: FloatArray) -> int:  # pragma: no cover - numba kernel
    """Forward DP of ``L_lam`` over corridor lattice paths from stage 2, returning the best
    final index.

    ``Pl[g]``: ``P`` at lattice point ``g``; ``Gh[q]``: ``G`` at half-lattice point ``q``
    (lattice point ``g`` is ``q = 2g``, the apex of ``g1, g2`` is ``q = g1 + g2 + K``);
    ``lo[k]..hi[k]``: the corridor of stage ``k``; ``V`` (M,): the scores of stage 1 on entry
    (``-inf`` elsewhere), ``-inf`` on return; ``back[k, g - lo[k]]``: the best predecessor's
    offset ``g_prev - g``; ``W`` (M,): work, ``-inf``."""
    N = lo.size - 1
    scale = lam / h
    ninf = -np.inf
    for k in range(2, N + 1):
        a = lo[k]
        b = hi[k]
        pa = lo[k - 1]
        pb = hi[k - 1]
        relax_stage(V, Pl, Gh, K, scale, pa, pb, a, b, W, back[k], a)
        for i in range(pa, pb + 1):
            V[i] = ninf
        for g in range(a, b + 1):
            V[g] = W[g]
            W[g] = ninf
    best = ninf
    arg = lo[N]
    for g in range(lo[N], hi[N] + 1):
        if V[g] > best:
            best = V[g]
            arg = g
    for g in range(lo[N], hi[N] + 1):
        V[g] = ninf
    return arg
