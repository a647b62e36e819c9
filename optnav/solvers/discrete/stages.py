"""Stage tables of the discrete class on its level lattice, and exact dynamic programmes over them.

With the rate constant on each of the ``N_e`` intervals (length ``tau = T/N_e``) and equal to
``j*h/n_e``, the distance at an interval boundary lies on the lattice

    D_L = d0 + L * s,    s = (h / n_e) * tau,    |L| <= n_e * N_e.

An interval's contribution to the objective (``P`` summed over its samples) and its exact risk
depend only on the interval, the level ``L`` it starts from and the rate index ``j``. The
discrete problem is thus a longest path with one resource (the risk) on a layered DAG whose
layer ``i`` (boundary ``i*tau``) holds the levels, and whose edges are the admissible
``(level, rate)`` pairs. This module builds those tables and runs the label-free dynamic
programmes that the exact solver needs: Lagrangian longest paths (value minus ``lambda`` times
risk) forward and backward, and shortest-risk paths forward and backward.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from optnav._types import FloatArray, IntArray
from optnav.errors import ProblemTooLargeError
from optnav.evaluate import piece_risk
from optnav.problem import DistanceProblem
from optnav.solvers._deadline import Deadline, stage_chunk
from optnav.solvers.discrete.common import DISTANCE_SLACK, rate_grid, sample_layout
from optnav.solvers.discrete.kernels import (
    HAVE_NUMBA,
    lagrangian_backward_kernel,
    lagrangian_forward_kernel,
    lagrangian_path_kernel,
    min_risk_backward_kernel,
    min_risk_forward_kernel,
)

ChoiceArray = NDArray[np.integer[Any]]

__all__ = ["MAX_TABLE_ENTRIES", "LagrangianTable", "StageTables", "build_stages"]


def _layer_chunks(n: int, work_per_layer: float, backward: bool) -> list[tuple[int, int]]:
    """``(i_lo, i_hi)`` ranges covering the ``n`` intervals, each about
    :data:`~optnav.solvers._deadline.CHUNK_WORK` operations, in the programme's order."""
    step = stage_chunk(work_per_layer, n)
    out = [(a, min(n, a + step)) for a in range(0, n, step)]
    return out[::-1] if backward else out


def _check(deadline: Deadline | None, where: str) -> None:
    """:meth:`Deadline.check` when there is a deadline."""
    if deadline is not None:
        deadline.check(where)

#: Largest number of (pattern, level, rate) value entries tabulated (8 bytes each); the
#: Lagrangian tables and temporaries are a small multiple of ``levels x rates`` on top.
MAX_TABLE_ENTRIES = 40_000_000


@dataclasses.dataclass(frozen=True)
class LagrangianTable:
    """Dynamic-programme table of ``sum(value - lambda*risk)`` for several multipliers.

    Attributes
    ----------
    score : (N_e + 1, M, nl) ndarray
        Best Lagrangian score per layer, level and multiplier (a level's multipliers are
        contiguous: the label search reads them together).
    value, risk : (N_e + 1, M, nl) ndarray
        Value and risk of the maximising partial path.
    choice : (nl, N_e, M) int ndarray
        Rate index of the first (backward table) or last (forward table) edge of that path.
    """

    score: FloatArray
    value: FloatArray
    risk: FloatArray
    choice: ChoiceArray


@dataclasses.dataclass(frozen=True)
class StageTables:
    """Per-edge data of the layered DAG of one discrete class.

    Attributes
    ----------
    n_e, N_e : int
        The class (rate resolution, number of intervals).
    level_min : int
        Lattice index ``L`` of level index 0 (levels are stored as ``m = L - level_min``).
    distance : (M,) ndarray
        ``D`` of each stored level, metres (all ``>= D1`` up to ``DISTANCE_SLACK``).
    start : int
        Level index of ``d0`` (``L = 0``).
    rates : (K,) ndarray
        The ``K = 2 n_e + 1`` rates ``j*h/n_e``, m/s; column ``k`` is ``j = k - n_e``.
    admissible : (M, K) bool ndarray
        Edge from level ``m`` with rate index ``k`` stays on stored levels (``D >= D1``) and
        satisfies the problem's ``rate_bound``.
    dest : (M, K) int ndarray
        End level index ``m + k - n_e`` (clipped into range where inadmissible).
    risk : (M, K) ndarray
        Exact risk integral of the edge (``+inf`` where inadmissible).
    patterns : (P, M, K) ndarray
        Sum of ``P`` over the samples of an interval, for each distinct pattern of sample
        offsets inside an interval (``-inf`` where inadmissible).
    pattern : (N_e,) int ndarray
        Offset pattern of each interval: interval ``i`` has value table ``patterns[pattern[i]]``.
    risk0 : (M, K) ndarray
        ``risk`` with 0 instead of ``+inf`` where inadmissible (for Lagrangian weights).
    bands : tuple of slice, optional
        Per layer, the levels the Lagrangian programmes consider (see :meth:`restrict`);
        ``None``: every level reachable from ``d0``.
    """

    n_e: int
    N_e: int
    level_min: int
    distance: FloatArray
    start: int
    rates: FloatArray
    admissible: NDArray[np.bool_]
    dest: IntArray
    risk: FloatArray
    patterns: FloatArray
    pattern: IntArray
    risk0: FloatArray = dataclasses.field(repr=False)
    bands: tuple[slice, ...] | None = dataclasses.field(default=None, repr=False)

    def value(self, i: int) -> FloatArray:
        """Value table of interval ``i``, shape (M, K): sum of ``P`` over its samples."""
        return self.patterns[self.pattern[i]]

    @property
    def n_levels(self) -> int:
        """Number of stored levels ``M``."""
        return int(self.distance.size)

    @property
    def n_rates(self) -> int:
        """Number of rates ``K = 2 n_e + 1``."""
        return int(self.rates.size)

    def path_totals(self, ks: IntArray) -> tuple[float, float, bool]:
        """Value, risk and admissibility of the path with rate indices ``ks`` (shape (N_e,))."""
        m = self.start
        v = r = 0.0
        ok = True
        for i, k in enumerate(ks):
            ok = ok and bool(self.admissible[m, k])
            v += float(self.patterns[self.pattern[i], m, k])
            r += float(self.risk[m, k])
            m = int(self.dest[m, k])
        return v, r, ok

    def band(self, layer: int) -> slice:
        """The levels of ``layer`` the Lagrangian programmes consider: those reachable from
        ``d0`` (``|L| <= n_e * layer``), within :attr:`bands` when set."""
        reach = self.n_e * layer
        lo, hi = max(0, self.start - reach), min(self.n_levels, self.start + reach + 1)
        if self.bands is not None:
            lo, hi = max(lo, self.bands[layer].start), min(hi, self.bands[layer].stop)
        return slice(lo, max(lo, hi))

    def band_limits(self) -> tuple[IntArray, IntArray]:
        """:meth:`band` of every layer as arrays of starts and stops, each (N_e + 1,)."""
        bands = [self.band(i) for i in range(self.N_e + 1)]
        return (np.array([b.start for b in bands], dtype=np.int64),
                np.array([b.stop for b in bands], dtype=np.int64))

    def restrict(self, useful: NDArray[np.bool_]) -> StageTables:
        """A copy whose Lagrangian programmes only visit the levels marked useful.

        Parameters
        ----------
        useful : (N_e + 1, M) bool ndarray
            Levels some feasible path may visit (e.g. least risk to reach plus least risk to
            finish within the budget). Each layer keeps the smallest slice covering its marks,
            so the Lagrangian optimum over the restricted lattice still bounds every feasible
            path (a relaxation that is at least as tight).
        """
        bands = []
        for row in useful:
            idx = np.flatnonzero(row)
            bands.append(slice(int(idx[0]), int(idx[-1]) + 1) if idx.size else slice(0, 0))
        return dataclasses.replace(self, bands=tuple(bands))

    def pattern_weights(self, lams: FloatArray) -> list[FloatArray]:
        """Edge weights ``value - lambda*risk`` for each distinct sample pattern (intervals share
        them): one (nl, M, K) array per pattern, ``-inf`` where inadmissible.

        Parameters
        ----------
        lams : (nl,) ndarray
            Multipliers ``lambda >= 0``, units of ``P`` per unit of risk.
        """
        lam = np.asarray(lams, dtype=float)[:, None, None]
        return [pat[None] - lam * self.risk0[None] for pat in self.patterns]

    # -- label-free dynamic programmes -----------------------------------------------------
    def lagrangian_backward(self, lams: FloatArray, deadline: Deadline | None = None
                            ) -> LagrangianTable:
        """Best ``sum(value - lams[l]*risk)`` from each level of each layer to the end.

        Parameters
        ----------
        lams : (nl,) ndarray
            Multipliers ``lambda >= 0``.
        deadline : Deadline, optional
            Checked between chunks of layers (raises ``DeadlineReached``).

        Returns
        -------
        LagrangianTable
            ``score[i, m, l]`` (``-inf`` where no admissible completion exists), the value and
            risk of the maximising completion, and its first rate index.
        """
        lams = np.asarray(lams, dtype=float)
        M, N_e, nl = self.n_levels, self.N_e, lams.size
        choice = np.zeros((nl, N_e, M), dtype=np.int16)
        if HAVE_NUMBA:
            G = np.full((N_e + 1, M, nl), -np.inf)
            Gv = np.zeros((N_e + 1, M, nl))
            Gr = np.zeros((N_e + 1, M, nl))
            G[N_e] = 0.0
            lo, hi = self.band_limits()
            for i_lo, i_hi in _layer_chunks(N_e, nl * M * self.n_rates, backward=True):
                _check(deadline, "Lagrangian backward programme")
                lagrangian_backward_kernel(self.patterns, self.pattern, self.risk0, self.n_e,
                                           lams, lo, hi, G, Gv, Gr, choice, i_lo, i_hi)
            return LagrangianTable(score=G, value=Gv, risk=Gr, choice=choice)
        G = np.full((nl, N_e + 1, M), -np.inf)
        Gv = np.zeros((nl, N_e + 1, M))
        Gr = np.zeros((nl, N_e + 1, M))
        G[:, N_e, :] = 0.0
        rows = np.arange(M)[None, :]
        lidx = np.arange(nl)[:, None]
        weights = self.pattern_weights(lams)
        for i in range(N_e - 1, -1, -1):
            _check(deadline, "Lagrangian backward programme")
            b = self.band(i)  # only levels reachable from d0 at layer i are ever queried
            r = rows[:, b]
            w = weights[self.pattern[i]][:, b] + G[:, i + 1, :][:, self.dest[b]]
            ch = np.argmax(w, axis=2)
            choice[:, i, b] = ch
            G[:, i, b] = np.take_along_axis(w, ch[:, :, None], axis=2)[:, :, 0]
            nxt = self.dest[r, ch]
            Gv[:, i, b] = self.value(i)[r, ch] + Gv[:, i + 1, :][lidx, nxt]
            Gr[:, i, b] = self.risk0[r, ch] + Gr[:, i + 1, :][lidx, nxt]
        return _table_layout(G, Gv, Gr, choice)

    @functools.cached_property
    def predecessors(self) -> tuple[IntArray, NDArray[np.bool_]]:
        """``pred[m, k]``: start level of the edge with rate index ``k`` ending at level ``m``, and
        whether that edge exists and is admissible; both (M, K)."""
        M, K = self.n_levels, self.n_rates
        raw = np.arange(M)[:, None] - (np.arange(K)[None, :] - self.n_e)
        inside = (raw >= 0) & (raw < M)
        pred = np.clip(raw, 0, M - 1)
        return pred, inside & self.admissible[pred, np.arange(K)[None, :]]

    def lagrangian_forward(self, lams: FloatArray, deadline: Deadline | None = None,
                           prune: tuple[FloatArray, float, float, float] | None = None
                           ) -> LagrangianTable:
        """Best ``sum(value - lams[l]*risk)`` from ``d0`` to each level of each layer
        (``deadline`` as for :meth:`lagrangian_backward`).

        ``prune = (G, eps, incumbent, margin)``, with ``G`` the ``score`` (N_e + 1, M, nl) of
        :meth:`lagrangian_backward` at the same multipliers: the levels of layers
        ``0..N_e - 1`` whose node bound ``min_l (F + G + lams[l]*eps)`` plus ``margin`` is
        below ``incumbent`` get score ``-inf`` and extend no prefix (no path through them
        beats the incumbent; for every other path the table still bounds its prefixes).

        Returns
        -------
        LagrangianTable
            ``score[i, m, l]`` (``-inf`` where level ``m`` is unreachable at layer ``i``), the
            value and risk of the maximising prefix, and the rate index of its last edge.
        """
        lams = np.asarray(lams, dtype=float)
        M, N_e, nl = self.n_levels, self.N_e, lams.size
        choice = np.zeros((nl, N_e, M), dtype=np.int16)
        if HAVE_NUMBA:
            F = np.full((N_e + 1, M, nl), -np.inf)
            Fv = np.zeros((N_e + 1, M, nl))
            Fr = np.zeros((N_e + 1, M, nl))
            F[0, self.start] = 0.0
            lo, hi = self.band_limits()
            scratch = np.zeros((M, nl), dtype=np.int64)
            Gp, eps_p, inc_p, margin_p = prune if prune is not None else (F, 0.0, 0.0, 0.0)
            for i_lo, i_hi in _layer_chunks(N_e, nl * M * self.n_rates, backward=False):
                _check(deadline, "Lagrangian forward programme")
                lagrangian_forward_kernel(self.patterns, self.pattern, self.risk0,
                                          self.admissible, self.n_e, self.start, lams, lo, hi,
                                          F, Fv, Fr, choice, scratch, i_lo, i_hi, Gp,
                                          float(eps_p), float(inc_p), float(margin_p),
                                          prune is not None)
            return LagrangianTable(score=F, value=Fv, risk=Fr, choice=choice)
        F = np.full((nl, N_e + 1, M), -np.inf)
        Fv = np.zeros((nl, N_e + 1, M))
        Fr = np.zeros((nl, N_e + 1, M))
        F[:, 0, self.start] = 0.0
        finite_risk = self.risk0
        pred, valid = self.predecessors
        kidx = np.broadcast_to(np.arange(self.n_rates)[None, :], pred.shape)
        rows = np.arange(M)[None, :]
        lidx = np.arange(nl)[:, None]
        # weights by end level (nl, M, K), -inf where no admissible edge ends there
        weights = [np.where(valid[None], w[:, pred, kidx], -np.inf) for w in self.pattern_weights(lams)]
        for i in range(N_e):
            _check(deadline, "Lagrangian forward programme")
            if prune is not None:  # the node bound of the kernel, the same operations
                Gp, eps_p, inc_p, margin_p = prune
                node = ((F[:, i, :] + Gp[i].T) + lams[:, None] * eps_p).min(axis=0)
                F[:, i, ~(node + margin_p >= inc_p)] = -np.inf
            b = self.band(i + 1)  # levels reachable at layer i + 1
            cand = F[:, i, :][:, pred[b]] + weights[self.pattern[i]][:, b]
            ch = np.argmax(cand, axis=2)
            choice[:, i, b] = ch
            F[:, i + 1, b] = np.take_along_axis(cand, ch[:, :, None], axis=2)[:, :, 0]
            src = pred[rows[:, b], ch]
            Fv[:, i + 1, b] = Fv[:, i, :][lidx, src] + self.value(i)[src, ch]
            Fr[:, i + 1, b] = Fr[:, i, :][lidx, src] + finite_risk[src, ch]
        return _table_layout(F, Fv, Fr, choice)

    def backward_completion(self, table: LagrangianTable, li: int, layer: int, m: int) -> list[int]:
        """Rate indices of the maximising completion of ``table`` (from :meth:`lagrangian_backward`)."""
        ks = []
        for i in range(layer, self.N_e):
            k = int(table.choice[li, i, m])
            ks.append(k)
            m = int(self.dest[m, k])
        return ks

    def forward_completion(self, table: LagrangianTable, li: int, layer: int, m: int) -> list[int]:
        """Rate indices of the maximising prefix of ``table`` (from :meth:`lagrangian_forward`)."""
        ks = []
        for i in range(layer - 1, -1, -1):
            k = int(table.choice[li, i, m])
            ks.append(k)
            m -= k - self.n_e
        return ks[::-1]

    def lagrangian_path(self, lam: float, deadline: Deadline | None = None
                        ) -> tuple[IntArray, float, float]:
        """A path maximising ``sum(value - lam*risk)``: its rate indices, value and risk
        (``deadline`` checked between chunks of layers)."""
        M, N_e = self.n_levels, self.N_e
        if HAVE_NUMBA:
            lo, hi = self.band_limits()
            G = np.zeros(M)
            choice = np.zeros((N_e, M), dtype=np.int16)
            for i_lo, i_hi in _layer_chunks(N_e, M * self.n_rates, backward=True):
                _check(deadline, "Lagrangian programme")
                lagrangian_path_kernel(self.patterns, self.pattern, self.risk0, self.n_e,
                                       float(lam), lo, hi, G, choice, i_lo, i_hi)
            return self._trace(choice)
        G = np.zeros(M)
        choice = np.zeros((N_e, M), dtype=np.int16)
        weights = [w[0] for w in self.pattern_weights(np.array([lam]))]
        for i in range(N_e - 1, -1, -1):
            _check(deadline, "Lagrangian programme")
            b = self.band(i)
            w = weights[self.pattern[i]][b] + G[self.dest[b]]
            choice[i, b] = np.argmax(w, axis=1)
            Gn = np.full(M, -np.inf)
            Gn[b] = np.take_along_axis(w, choice[i, b][:, None], axis=1)[:, 0]
            G = Gn
        return self._trace(choice)

    def _trace(self, choice: ChoiceArray) -> tuple[IntArray, float, float]:
        """The path from ``d0`` following the first rates ``choice`` (N_e, M): rate indices
        (N_e,), value and risk."""
        ks = np.empty(self.N_e, dtype=np.int64)
        m = self.start
        for i in range(self.N_e):
            ks[i] = choice[i, m]
            m = int(self.dest[m, ks[i]])
        v, r, _ = self.path_totals(ks)
        return ks, v, r

    def min_risk_backward(self, deadline: Deadline | None = None
                          ) -> tuple[FloatArray, ChoiceArray]:
        """``R[i, m]``: smallest risk from level ``m`` at layer ``i`` to the end, and the argmin
        rates (``deadline`` checked between chunks of layers).

        Returns
        -------
        R : (N_e + 1, M) ndarray
            ``+inf`` where no admissible completion exists.
        choice : (N_e, M) int ndarray
            Rate index of a minimising first edge.
        """
        M, N_e = self.n_levels, self.N_e
        R = np.full((N_e + 1, M), np.inf)
        R[N_e] = 0.0
        choice = np.zeros((N_e, M), dtype=np.int16)
        if HAVE_NUMBA:
            for i_lo, i_hi in _layer_chunks(N_e, M * self.n_rates, backward=True):
                _check(deadline, "least-risk programme")
                min_risk_backward_kernel(self.risk, self.n_e, self.start, R, choice, i_lo, i_hi)
            return R, choice
        for i in range(N_e - 1, -1, -1):
            _check(deadline, "least-risk programme")
            w = self.risk + R[i + 1][self.dest]
            choice[i] = np.argmin(w, axis=1)
            R[i] = w[np.arange(M), choice[i]]
        return R, choice

    def min_risk_forward(self, deadline: Deadline | None = None) -> FloatArray:
        """``R[i, m]``: smallest risk from ``d0`` to level ``m`` at layer ``i`` (``+inf``:
        unreachable; ``deadline`` checked between chunks of layers).

        Returns
        -------
        (N_e + 1, M) ndarray
        """
        M, N_e = self.n_levels, self.N_e
        R = np.full((N_e + 1, M), np.inf)
        R[0, self.start] = 0.0
        if HAVE_NUMBA:
            for i_lo, i_hi in _layer_chunks(N_e, M * self.n_rates, backward=False):
                _check(deadline, "least-risk programme")
                min_risk_forward_kernel(self.risk, self.admissible, self.n_e, self.start, R,
                                        i_lo, i_hi)
            return R
        pred, valid = self.predecessors
        edge = np.where(valid, self.risk[pred, np.arange(self.n_rates)[None, :]], np.inf)
        for i in range(N_e):
            _check(deadline, "least-risk programme")
            R[i + 1] = np.min(R[i][pred] + edge, axis=1)
        return R


def _table_layout(score: FloatArray, value: FloatArray, risk: FloatArray,
                  choice: ChoiceArray) -> LagrangianTable:
    """The table of the numpy programmes, computed as (nl, N_e + 1, M), in the layout of
    :class:`LagrangianTable` ((N_e + 1, M, nl), as the compiled kernels write it)."""
    def lay(a: FloatArray) -> FloatArray:
        return np.ascontiguousarray(a.transpose(1, 2, 0))

    return LagrangianTable(score=lay(score), value=lay(value), risk=lay(risk), choice=choice)


def build_stages(problem: DistanceProblem, n_e: int, N_e: int,
                 deadline: Deadline | None = None,
                 risk_ready: Callable[[StageTables], None] | None = None) -> StageTables:
    """Tabulate value, risk and admissibility of every (interval, level, rate) edge.

    Uses the same sample layout as the complete search (:func:`.common.sample_layout`: a sample
    on an interval boundary belongs to the interval that starts there) and the same ``D1``
    slack, so that both methods search exactly the same class.

    Parameters
    ----------
    problem : DistanceProblem
    n_e, N_e : int
        The class.
    deadline : Deadline, optional
        Checked between chunks of the value tables (at most 2**18 evaluations of ``P``
        each); raises ``DeadlineReached``.
    risk_ready : callable, optional
        Called with the tables before the (costlier) value tables are computed: everything
        but ``patterns`` is final (``patterns`` is then zeros of shape (1, M, K)), so the
        least-risk programmes can run, and find a feasible path, first.

    Returns
    -------
    StageTables
    """
    tau = problem.T / N_e
    step = (problem.h / n_e) * tau
    # Refuse oversized classes before allocating anything: the levels at or above D1 number
    # n_e*N_e - L_low + 1 (up to rounding of L_low by one), each with 2*n_e + 1 rates.
    # The dynamic programmes also hold (N_e + 1) x levels tables, so N_e >> n_e is bounded too.
    top = n_e * N_e
    below = (problem.D1 * (1 - DISTANCE_SLACK) - problem.d0) / step  # <= 0; -inf for huge d0
    L_low = -top if not below > -top else math.ceil(below)
    for what, count, shape in (
        ("stage-table entries", (top - L_low) * (2 * n_e + 1), f"{2 * n_e + 1} rates"),
        ("dynamic-programme entries", (top - L_low) * (N_e + 1), f"{N_e + 1} interval boundaries"),
    ):
        if count > MAX_TABLE_ENTRIES:
            raise ProblemTooLargeError(
                what, count, MAX_TABLE_ENTRIES,
                f"the lattice has about {top - L_low + 1} levels x {shape}; "
                "use a coarser class or the continuous solver",
            )
    L_all = np.arange(-n_e * N_e, n_e * N_e + 1)
    D_all: FloatArray = np.asarray(problem.d0 + L_all * step, dtype=np.float64)
    keep = D_all >= problem.D1 * (1 - DISTANCE_SLACK)
    keep[L_all == 0] = True  # d0 >= D1 is validated; never lose the start to rounding
    first = int(np.argmax(keep))  # levels above D1 form a contiguous top range
    L = L_all[first:]
    D = D_all[first:]
    M = L.size
    start = int(-L[0])
    rates = rate_grid(problem, n_e)
    K = rates.size
    js = np.arange(K) - n_e
    _check(deadline, "stage tables")
    # (M, K) tables built in place: at (100, 100) each is 4e6 entries (32 MB)
    dest = np.arange(M)[:, None] + js[None, :]
    adm = (dest >= 0) & (dest < M)  # inside the stored levels
    np.clip(dest, 0, M - 1, out=dest)
    a = np.broadcast_to(D[:, None], (M, K))
    b = D[dest]
    np.copyto(b, a, where=~adm)
    e = np.broadcast_to(rates[None, :], (M, K))
    _check(deadline, "stage tables")
    if problem.rate_bound is not None:
        adm &= np.asarray(problem.rate_bound.admissible(a, b, e), dtype=bool).reshape(M, K)
    risk = _edge_risk(problem, a, b, tau, adm, deadline)
    seg, offset = sample_layout(problem, N_e)
    keys: dict[bytes, int] = {}
    pattern = np.empty(N_e, dtype=np.int64)
    offsets: list[FloatArray] = []
    for i in range(N_e):
        off = offset[seg == i]
        pattern[i] = keys.setdefault(off.tobytes(), len(keys))
        if pattern[i] == len(offsets):
            offsets.append(off)
    entries = M * K * len(offsets)
    if entries > MAX_TABLE_ENTRIES:
        raise ProblemTooLargeError(
            "stage-table entries", entries, MAX_TABLE_ENTRIES,
            f"the lattice has {M} levels x {K} rates x {len(offsets)} sample patterns; "
            "use a coarser class or the continuous solver",
        )
    risk0 = np.where(adm, risk, 0.0)
    if risk_ready is not None:
        risk_ready(StageTables(
            n_e=n_e, N_e=N_e, level_min=int(L[0]), distance=D, start=start, rates=rates,
            admissible=adm, dest=dest, risk=risk, patterns=np.zeros((1, M, K)),
            pattern=np.zeros(N_e, dtype=np.int64), risk0=risk0,
        ))
    patterns = _value_tables(problem, a, e, adm, offsets, deadline)
    return StageTables(
        n_e=n_e, N_e=N_e, level_min=int(L[0]), distance=D, start=start, rates=rates,
        admissible=adm, dest=dest, risk=risk, patterns=patterns, pattern=pattern,
        risk0=risk0,
    )


def _value_tables(problem: DistanceProblem, a: FloatArray, e: FloatArray,
                  adm: NDArray[np.bool_], offsets: list[FloatArray],
                  deadline: Deadline | None) -> FloatArray:
    """``patterns`` (P, M, K): the sum of ``P`` over the sample offsets of each pattern for the
    edge from ``D = a`` (M, K) at rate ``e`` (M, K), ``-inf`` where inadmissible; evaluated in
    chunks of at most 2**18 samples (of offsets, then of rows of levels), ``deadline`` checked
    before each."""
    M, K = adm.shape
    patterns = np.zeros((len(offsets), M, K))
    for p, off in enumerate(offsets):
        for chunk in np.array_split(off, max(1, off.size * M * K // 2**18)):
            if not chunk.size:
                continue
            # rows of levels too: one sample offset alone is M*K points (4e6 at (100, 100))
            rows = max(1, 2**18 // (K * chunk.size))
            for r0 in range(0, M, rows):
                _check(deadline, "stage tables")
                r1 = min(M, r0 + rows)
                pts = a[r0:r1, :, None] + e[r0:r1, :, None] * chunk[None, None, :]
                patterns[p, r0:r1] += problem.reception(pts).sum(axis=2)
    blocked = ~adm
    for p in range(len(offsets)):  # in place, one table at a time (each M*K)
        _check(deadline, "stage tables")
        patterns[p][blocked] = -np.inf
    return patterns


def _edge_risk(problem: DistanceProblem, a: FloatArray, b: FloatArray, tau: float,
               adm: NDArray[np.bool_], deadline: Deadline | None) -> FloatArray:
    """Exact risk (M, K) of the edges from ``a`` to ``b`` (M, K), metres, lasting ``tau``
    seconds (``+inf`` where inadmissible), by chunks of rows of at most 2**18 edges with
    ``deadline`` checked before each (one vectorised call took 7 s at (100, 100) under load)."""
    M, K = adm.shape
    risk = np.empty((M, K))
    rows = max(1, 2**18 // K)
    for r0 in range(0, M, rows):
        _check(deadline, "risk tables")
        r1 = min(M, r0 + rows)
        risk[r0:r1] = np.where(adm[r0:r1], piece_risk(problem, a[r0:r1], b[r0:r1], tau), np.inf)
    return risk
