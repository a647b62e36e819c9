"""Exact solver for the discrete class: bidirectional label search with Lagrangian bounds.

The class of section 4 of the paper (rates ``j*h/n_e`` constant on ``N_e`` equal intervals) is a
resource-constrained longest path on a layered DAG (see :mod:`.stages`): layer ``i`` holds the
lattice levels ``D = d0 + L*s`` at time ``i*T/N_e``, an edge is a (level, rate) pair with a
value (``P`` summed over the interval's samples) and a risk (the exact integral of ``C``).

Why not plain Pareto labels: on the paper's models ``P/C`` is nearly constant, so value and
risk are almost proportional and nearly every partial path is Pareto-optimal (a label that
gains value pays for it in risk at almost the same exchange rate, so dominance prunes little).
The solver therefore combines

1. **Lagrangian relaxation** solved exactly by dynamic programming over the levels: for a
   multiplier ``lambda >= 0`` the best path of ``value - lambda*(risk - eps)`` is a plain
   longest path; minimising over ``lambda`` (by intersecting the lines of the paths found,
   alternating with secant steps on the risk, down to a bracket of :data:`DUAL_RTOL`) gives
   the dual bound and feasible incumbents, and the backward/forward DP tables
   ``G_lambda(i, L)`` / ``F_lambda(i, L)`` give, for several multipliers, an upper bound on
   every completion of a partial path.
2. **A beam search** (:data:`BEAM_WIDTH` labels a layer, forward, on the ``G`` tables) seeds
   the incumbent with a near-optimal feasible path; the prefix tables ``F`` are then built
   skipping every level whose node bound ``F + G + lambda*eps`` misses that incumbent.
3. **Label search from both ends** (meet in the middle): forward labels (prefix value, prefix
   risk) from ``d0`` and backward labels (suffix value, suffix risk) from every end level,
   extending whichever side is smaller, with three prunings: *feasibility* (prefix risk +
   least risk to finish ``> eps``), *bound* (the Lagrangian bound of the best completion is
   below the incumbent) and *dominance* per level (sort by risk, keep strict running maxima
   of value; compiled as a counting sort by level and a sort by risk per level).
4. **Combination** at the meeting layer: per level, each forward label is paired with the
   best backward label that fits the remaining budget (a sorted search), which is exact.

The result is the optimum of the class, the same as complete search (:mod:`.enumerate`), with the
same feasibility slacks. When a time or label limit stops the search, the best plan found is
returned as ``BRACKETED`` with a rigorous upper bound: the smaller of the Lagrangian dual bound
and the largest completion bound over the last complete layer of labels, plus a rounding margin.

The Lagrangian and least-risk programmes, the label extension, the dominance and the best
completions are compiled with numba (:mod:`.kernels`, bitwise the same tables and labels as
the numpy code used without numba); the candidates of a layer go into one reused buffer (fresh
memory is slow to fault in on the benchmark machine). ``plan.info["phase_seconds"]`` and
``["phase_cpu_seconds"]`` time the phases.

Reach (``benchmarks/discrete.py --speedup``, medians of 3 fresh processes, 2 shared cores):
the paper's window at (100, 100) in 6.6 s wall / 4.2 s CPU at a load of 4 and 11 s / 4.9 s
at a load of 10 (2.9e5 labels; the code before the beam, the node pruning and the compiled
dominance: 14.5 s / 9.1 s and 21 s / 10.8 s, 3.0e6 labels), and the window starting beyond
``D2`` at (50, 50) in 0.39 s wall / 0.23 s CPU (1.1e4 labels; before: 41-60 s, 30-33 s CPU,
2.3e6 labels). Two things end the reach: the level
lattice (``2 n_e N_e + 1`` levels times ``2 n_e + 1`` rates per layer) makes every dynamic
programme cost ``O(n_e^2 N_e^2)``, and the labels that survive are those whose bound lies
within the duality gap of the incumbent, so a larger gap means more labels. The Lagrangian
programmes only visit levels some feasible profile can visit, which tightens the dual: its
gap is 7e-5 relative at (10, 10), 5e-7 at (30, 30) and 5e-8 at (100, 100) on the paper's
window, and 7e-4 to 8e-5 on a window starting beyond ``D2`` (where ``C`` jumps).
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from optnav._types import FloatArray, IntArray
from optnav._validate import integer, time_limit_seconds
from optnav.errors import InfeasibleError, TimeLimitError
from optnav.evaluate import evaluate_rates
from optnav.plan import Plan, Status
from optnav.problem import DistanceProblem
from optnav.solvers._deadline import Deadline, DeadlineReached
from optnav.solvers.discrete.common import (
    BOUNDARY_RTOL,
    check_class,
    evaluator_accepts,
    plan_from_rates,
    risk_threshold,
)
from optnav.solvers.discrete.kernels import (
    HAVE_NUMBA,
    admissible_max_abs,
    best_completion,
    dominance_kernel,
    extend_into,
    prefilter_counts,
)
from optnav.solvers.discrete.stages import ChoiceArray, StageTables, build_stages

__all__ = ["DEFAULT_MAX_LABELS", "LAMBDA_FACTORS", "DualBound", "solve_exact"]


#: Default cap on the labels stored (all layers; about 5 bytes each for the history plus 40 for
#: the current layers): beyond it the plan is bracketed.
DEFAULT_MAX_LABELS = 10_000_000
#: Multipliers used for completion bounds, as multiples of the optimal dual multiplier.
LAMBDA_FACTORS = (0.9, 1.0, 1.1)
#: Relative rounding margin added to every floating-point bound (sums of at most a few
#: hundred terms of size <= the scale, each rounded to 1e-16 relative).
BOUND_RTOL = 1e-11
#: Labels per layer of the beam search that seeds the incumbent (:meth:`_Search.beam_incumbent`;
#: 0: none), run when the dual's relative gap exceeds :data:`BEAM_GAP` (every time the dual does not
#: settle the class). Paper window (100, 100): 3.0e6 labels without it, 2.9e5 with it at
#: widths 300-2000 (same incumbent; beam 0.12 s CPU at 300, 0.8 s at 2000); D2 window (50, 50):
#: 2.3e6 without, 1.1e4 at 300.
BEAM_WIDTH = 300
BEAM_GAP = 0.0
#: Candidate labels generated per vectorised block (small temporaries stay in cache).
_BLOCK = 2**16
#: Candidates accumulated in one layer before dominance is applied to them (memory bound).
_COMPACT = 2**22


class _Phases:
    """Wall and CPU seconds of the solver's phases (``plan.info["phase_seconds"]`` and
    ``["phase_cpu_seconds"]``): :meth:`mark` charges the time since the previous mark."""

    def __init__(self) -> None:
        self.wall: dict[str, float] = {}
        self.cpu: dict[str, float] = {}
        self._t, self._c = time.perf_counter(), time.process_time()

    def mark(self, name: str) -> None:
        """Charge the wall and CPU seconds since the last mark to phase ``name``."""
        t, c = time.perf_counter(), time.process_time()
        self.wall[name] = self.wall.get(name, 0.0) + (t - self._t)
        self.cpu[name] = self.cpu.get(name, 0.0) + (c - self._c)
        self._t, self._c = t, c

    def record(self, info: dict[str, Any]) -> None:
        """Store the phases in ``info``."""
        info["phase_seconds"] = dict(self.wall)
        info["phase_cpu_seconds"] = dict(self.cpu)


class _Buffer:
    """Candidate labels of the layer being built, reused from layer to layer (fresh memory is
    slow to fault in; a layer's candidates are written in place, never concatenated).

    Arrays: ``lev`` (int64), ``val``, ``rsk``, ``ub`` (float64), ``src`` (int64) and ``kk``
    (the search's choice dtype), each of capacity :attr:`capacity`; ``fill`` entries used.
    """

    def __init__(self, choice_dtype: Any) -> None:
        self.choice_dtype = choice_dtype
        self.fill = 0
        self.arrays = self._alloc(0)

    def _alloc(self, n: int) -> list[NDArray[Any]]:
        return [np.empty(n, dtype=np.int64), np.empty(n), np.empty(n), np.empty(n),
                np.empty(n, dtype=np.int64), np.empty(n, dtype=self.choice_dtype)]

    @property
    def capacity(self) -> int:
        """Entries each array holds."""
        return int(self.arrays[0].size)

    def ensure(self, n: int) -> None:
        """Grow (keeping the first ``fill`` entries) to hold at least ``n`` entries."""
        if n <= self.capacity:
            return
        new = self._alloc(max(n, 2 * self.capacity))
        for a, b in zip(new, self.arrays, strict=True):
            a[: self.fill] = b[: self.fill]
        self.arrays = new

    def view(self) -> tuple[Any, ...]:
        """The ``fill`` candidates (views, not copies)."""
        return tuple(a[: self.fill] for a in self.arrays)

    def replace(self, parts: tuple[Any, ...]) -> None:
        """Make ``parts`` (six arrays of one length) the buffer's contents."""
        self.fill = 0
        self.ensure(int(parts[0].size))
        for a, b in zip(self.arrays, parts, strict=True):
            a[: b.size] = b
        self.fill = int(parts[0].size)


class _Limit(Exception):
    """Internal: a time or label limit was hit."""


class _Acceptance:
    """Which paths the solver may return: exactly those the independent evaluator accepts.

    The search itself runs with the loose budget :attr:`loose` (``eps * (1 + RISK_SLACK) *
    (1 + BOUNDARY_RTOL)``), so that no path the evaluator accepts is pruned by the solver's
    own rounding; a path whose own risk is within the band around the evaluator's threshold
    is decided by the evaluator (:func:`~.common.evaluator_accepts`), the others by their
    own risk. Every bound is taken for the loose budget, hence valid for the accepted paths.
    """

    def __init__(self, problem: DistanceProblem, rates: FloatArray) -> None:
        self.problem = problem
        self.rates = rates
        thr = risk_threshold(problem)
        self.sure = thr * (1 - BOUNDARY_RTOL)
        self.loose = thr * (1 + BOUNDARY_RTOL)
        self.checked = 0

    def __call__(self, ks: Any, risk: float) -> bool:
        """Whether the path with rate indices ``ks`` (N_e,) and own risk ``risk`` is feasible."""
        if risk <= self.sure:
            return True
        if not risk <= self.loose:
            return False
        self.checked += 1
        return evaluator_accepts(self.problem, self.rates[np.asarray(ks, dtype=np.int64)])


@dataclasses.dataclass
class _Side:
    """Labels of one search direction at its current layer, with the history for backtracking."""

    layer: int
    level: IntArray
    value: FloatArray
    risk: FloatArray
    bound: FloatArray
    parents: list[IntArray] = dataclasses.field(default_factory=list)
    choices: list[NDArray[np.integer[Any]]] = dataclasses.field(default_factory=list)

    @property
    def size(self) -> int:
        """Number of labels held."""
        return int(self.level.size)


def _check_options(time_limit: Any, max_labels: Any) -> tuple[float, int]:
    """The time limit (seconds, ``inf`` for none) and the label cap."""
    limit = time_limit_seconds(time_limit)
    if max_labels is None:
        labels = DEFAULT_MAX_LABELS
    else:
        labels = integer("max_labels", max_labels, lo=1, reason="must be a positive integer")
    return limit, labels


def _dominance(level: IntArray, value: FloatArray, risk: FloatArray) -> IntArray:
    """Indices of the labels not dominated at their level (value >= and risk <=), sorted by
    (level, risk ascending); within a level the kept values then increase strictly."""
    if level.size == 0:
        return np.zeros(0, dtype=np.int64)
    order = np.lexsort((-value, risk, level))
    lv, vv = level[order], value[order]
    _, vrank = np.unique(vv, return_inverse=True)  # dense ranks: ties get equal ranks
    n = np.int64(vv.size + 1)
    key = lv.astype(np.int64) * n + vrank.astype(np.int64)
    best = np.maximum.accumulate(key)
    keep = np.empty(order.size, dtype=bool)
    keep[0] = True
    keep[1:] = key[1:] > best[:-1]
    return order[keep]


def _runs(keys: IntArray) -> list[tuple[int, int]]:
    """``(start, end)`` of the runs of equal values in a non-decreasing array."""
    if keys.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(keys)) + 1
    bounds = np.concatenate([[0], cuts, [keys.size]])
    return [(int(a), int(b)) for a, b in itertools.pairwise(bounds)]


def _prefilter(cs: FloatArray, row: IntArray, thr: FloatArray) -> IntArray:
    """Per label: the number of leading entries of its non-increasing row ``cs[row]`` that are
    ``>= thr`` (a binary search; compiled with numba, else vectorised over the labels)."""
    if HAVE_NUMBA:
        return np.asarray(prefilter_counts(cs, row, thr))
    n, K = row.size, cs.shape[1]
    rows = cs[row]  # (n, K), decreasing along each row
    lo = np.zeros(n, dtype=np.int64)
    hi = np.full(n, K, dtype=np.int64)
    for _ in range(int(np.ceil(np.log2(K + 1))) + 1):
        active = lo < hi
        if not active.any():
            break
        mid = (lo + hi) // 2
        go = rows[np.arange(n), np.minimum(mid, K - 1)] >= thr
        lo = np.where(active & go, mid + 1, lo)
        hi = np.where(active & ~go, mid, hi)
    return lo


class _Search:
    """Bidirectional label search on the stage tables of one problem (see the module text)."""

    def __init__(
        self,
        st: StageTables,
        eps: float,
        eps_tol: float,
        lams: FloatArray,
        lam_star: float,
        incumbent: float,
        scale: float,
        deadline: Deadline,
        max_labels: int,
        progress: Any,
        min_risk_suffix: FloatArray,
        min_risk_prefix: FloatArray,
        accept: _Acceptance,
    ) -> None:
        self.st = st
        self.eps = eps
        self.eps_tol = eps_tol
        self.accept = accept
        self.lams = lams
        # completions: bounds and incumbents (DeadlineReached past the deadline); the prefix
        # table follows in :meth:`prefix_tables`, once the beam has raised the incumbent
        self.Gt = st.lagrangian_backward(lams, deadline)
        # bound tables laid out (layer, level, multiplier) so a label's row is contiguous
        self.G = self.Gt.score
        self.lead = int(np.argmin(np.abs(lams - lam_star)))  # a first, cheap filter
        self.Rsuf = min_risk_suffix
        self.Rpre = min_risk_prefix
        self.incumbent = incumbent
        self.incumbent_path: list[int] | None = None  # set when the search improves on it
        self.improvements = 0
        self.choice_dtype = np.int8 if st.n_rates <= 127 else np.int16
        self.buffer = _Buffer(self.choice_dtype)
        self.margin = BOUND_RTOL * scale
        self.pad = 1e-12 * scale  # rounding allowance of the sorted-edge prefilter
        self.deadline = deadline
        self.max_labels = max_labels
        self.progress = progress
        self.labels_created = 0
        self.peak_labels = 0
        self.pruned_bound = 0
        self.pruned_dominance = 0
        self.pruned_feasibility = 0

    def prefix_tables(self) -> None:
        """The forward (prefix) Lagrangian tables, skipping the levels whose node bound misses
        the current incumbent (raises ``DeadlineReached`` past the deadline)."""
        self.Ft = self.st.lagrangian_forward(
            self.lams, self.deadline, prune=(self.Gt.score, self.eps, self.incumbent, self.margin))
        self.F = self.Ft.score

    # -- bounds --------------------------------------------------------------------------
    def _ub(self, table: FloatArray, layer: int, level: IntArray, value: FloatArray,
            risk: FloatArray) -> FloatArray:
        """min over multipliers of value + lambda*(eps - risk) + table[lambda, layer, level]."""
        if level.size == 0:
            return np.zeros(0)
        rows = table[layer, level]  # (n, nl)
        out = value[:, None] + (self.eps - risk)[:, None] * self.lams[None, :] + rows
        return out.min(axis=1)

    def _check_limits(self, extra: int) -> None:
        """Raise ``_Limit`` past the deadline or the label cap (``extra`` labels pending)."""
        if self.deadline.expired():
            raise _Limit("time limit")
        if self.labels_created + extra > self.max_labels:
            raise _Limit("label limit")

    # -- a primal heuristic -----------------------------------------------------------------
    def beam_incumbent(self, width: int) -> int:
        """Raise the incumbent by a forward beam search before the exact search.

        The same extension as the search (feasibility, bound and dominance pruning, the
        Lagrangian completions of :meth:`improve_incumbent`), keeping at each layer only the
        ``width`` labels of largest bound; the best complete path the evaluator accepts
        replaces the incumbent when better. Only a feasible path is taken, so the exact
        search after it is unchanged but for a higher incumbent (tighter pruning). Label
        counts are not charged to the search; a time or label limit ends the beam quietly
        (the search then stops at its first check).

        Returns
        -------
        int
            Labels the beam created.
        """
        saved = (self.labels_created, self.pruned_bound, self.pruned_dominance,
                 self.pruned_feasibility)
        side = self.forward_start()
        try:
            while side.layer < self.st.N_e:
                self._extend(side, forward=True)
                if side.size > width:
                    keep = np.sort(np.argpartition(-side.bound, width - 1)[:width])
                    side.level, side.value = side.level[keep], side.value[keep]
                    side.risk, side.bound = side.risk[keep], side.bound[keep]
                    side.parents[-1], side.choices[-1] = side.parents[-1][keep], side.choices[-1][keep]
        except _Limit:
            pass
        created = self.labels_created - saved[0]
        (self.labels_created, self.pruned_bound, self.pruned_dominance,
         self.pruned_feasibility) = saved
        if side.layer < self.st.N_e or side.size == 0:
            return created
        order = np.argsort(-side.value, kind="stable")
        for idx in order[:8]:  # complete paths, best first (a few boundary checks at most)
            v, r = float(side.value[idx]), float(side.risk[idx])
            if not v > self.incumbent:
                break
            ks = self.forward_path(side, int(idx))
            if self.accept(ks, r):
                self.incumbent, self.incumbent_path = v, ks
                self.improvements += 1
                break
        return created

    # -- sides ---------------------------------------------------------------------------
    def forward_start(self) -> _Side:
        """The single forward label at ``d0``, layer 0."""
        st = self.st
        lev = np.array([st.start], dtype=np.int64)
        z = np.zeros(1)
        ub = self._ub(self.G, 0, lev, z, z)
        return _Side(0, lev, z, z.copy(), ub)

    def backward_start(self) -> _Side:
        """Backward labels at every end level some feasible profile reaches, not bound-pruned."""
        st = self.st
        last = st.N_e
        lev = np.flatnonzero(self.Rpre[last] <= self.eps_tol).astype(np.int64)
        z = np.zeros(lev.size)
        ub = self._ub(self.F, last, lev, z, z)
        keep = ub + self.margin >= self.incumbent
        lev = lev[keep]
        return _Side(last, lev, z[keep], z[keep].copy(), ub[keep])

    def _compact(self, parts: list[tuple[Any, ...]]) -> tuple[Any, ...]:
        """Concatenate candidate blocks, prune against the incumbent, drop dominated ones."""
        if len(parts) == 1:
            lev, val, rsk, ub, par, ch = parts[0]
        elif parts:
            lev, val, rsk, ub, par, ch = (np.concatenate(x) for x in zip(*parts, strict=True))
        else:
            lev = par = np.zeros(0, dtype=np.int64)
            val = rsk = ub = np.zeros(0)
            ch = np.zeros(0, dtype=self.choice_dtype)
        # the incumbent may have improved during the layer: prune again, then dominance
        if HAVE_NUMBA:
            idx, passed = dominance_kernel(lev, val, rsk, ub, self.margin, self.incumbent,
                                           self.st.n_levels)
            idx = np.asarray(idx)
            self.pruned_bound += int(lev.size - passed)
            self.pruned_dominance += int(passed - idx.size)
            return lev[idx], val[idx], rsk[idx], ub[idx], par[idx], ch[idx]
        keep = ub + self.margin >= self.incumbent
        self.pruned_bound += int(keep.size - keep.sum())
        lev, val, rsk, ub, par, ch = lev[keep], val[keep], rsk[keep], ub[keep], par[keep], ch[keep]
        idx = _dominance(lev, val, rsk)
        self.pruned_dominance += int(lev.size - idx.size)
        return lev[idx], val[idx], rsk[idx], ub[idx], par[idx], ch[idx]

    def _finish_layer(self, side: _Side, layer: int, parts: list[tuple[Any, ...]]) -> None:
        """Make the compacted candidates the labels of ``side`` at ``layer``."""
        lev, val, rsk, ub, par, ch = self._compact(parts)
        side.layer = layer
        side.level, side.value, side.risk, side.bound = lev, val, rsk, ub
        side.parents.append(par.astype(np.int32))
        side.choices.append(ch.astype(self.choice_dtype, copy=False))
        self.labels_created += int(lev.size)

    def improve_incumbent(self, side: _Side, forward: bool) -> None:
        """Complete every label of ``side`` by the Lagrangian-optimal completion of each
        multiplier; a feasible completion better than the incumbent replaces it."""
        if side.size == 0:
            return
        table = self.Gt if forward else self.Ft
        lev = side.level
        if HAVE_NUMBA:
            li, idx, top = best_completion(lev, side.value, side.risk, side.layer, table.score,
                                           table.value, table.risk, self.eps_tol)
            li, idx = int(li), int(idx)
            if idx < 0 or not top > self.incumbent:
                return
        else:
            # (nl, n) views of (n, nl) rows: the first maximiser in multiplier-major order
            tv = (side.value[:, None] + table.value[side.layer, lev]).T
            tr = (side.risk[:, None] + table.risk[side.layer, lev]).T
            ok = np.isfinite(table.score[side.layer, lev].T) & (tr <= self.eps_tol)
            tv = np.where(ok, tv, -np.inf)
            li, idx = divmod(int(np.argmax(tv)), side.size)
            if not tv[li, idx] > self.incumbent:
                return
        m = int(lev[idx])
        if forward:
            ks = self.forward_path(side, idx) + self.st.backward_completion(table, li, side.layer, m)
        else:
            ks = self.st.forward_completion(table, li, side.layer, m) + self.backward_path(side, idx)
        v, r, adm = self.st.path_totals(np.asarray(ks, dtype=np.int64))
        if adm and v > self.incumbent and self.accept(ks, r):
            self.incumbent, self.incumbent_path = v, ks
            self.improvements += 1

    def extend_forward(self, side: _Side) -> None:
        """Replace the labels of layer ``i`` by their pruned extensions to layer ``i + 1``."""
        self._extend(side, forward=True)

    def extend_backward(self, side: _Side) -> None:
        """Replace the labels of layer ``i + 1`` by their pruned extensions back to layer ``i``."""
        self._extend(side, forward=False)

    def _sorted_edges(self, i: int, forward: bool, levels: IntArray
                      ) -> tuple[IntArray, FloatArray, IntArray]:
        """Edges of interval ``i`` per label level, sorted by their lead-multiplier bound term.

        For a label at level ``m`` (value ``V``, risk ``R``) and an edge ``k``, the bound of
        the extension for the lead multiplier ``lam`` is ``V + lam*(eps - R) + c[m, k]`` with
        ``c = value - lam*risk + (completion or prefix bound of the edge's far end)``. Sorting
        each row of ``c`` in decreasing order makes the edges that can pass the bound test a
        prefix of the row, found by binary search: candidates are generated only for them.
        Only the rows of ``levels`` (U,), the distinct levels of the labels, are computed.

        Returns
        -------
        order : (U, K) int ndarray
            Rate indices of each row by decreasing ``c``.
        c_sorted : (U, K) ndarray
            ``c`` in that order (``-inf`` for inadmissible edges).
        start : (U, K) int ndarray
            Start level of each edge of each row (the label's level forward, the
            predecessor backward).
        """
        st, lam = self.st, self.lams[self.lead]
        if forward:
            # (U, K) by start level, -inf where inadmissible
            w = st.value(i)[levels] - lam * st.risk0[levels]
            c = w + self.G[i + 1, :, self.lead][st.dest[levels]]
            start = np.broadcast_to(levels[:, None], (levels.size, st.n_rates))
        else:
            # the predecessors of the label levels only (``StageTables.predecessors`` rows)
            kidx = np.arange(st.n_rates)[None, :]
            raw = levels[:, None] - (kidx - st.n_e)
            pu = np.clip(raw, 0, st.n_levels - 1)
            valid = (raw >= 0) & (raw < st.n_levels) & st.admissible[pu, kidx]
            w = st.value(i)[pu, kidx] - lam * st.risk0[pu, kidx]
            c = np.where(valid, w + self.F[i, :, self.lead][pu], -np.inf)
            start = pu
        c = np.where(np.isnan(c), -np.inf, c)
        order = np.argsort(-c, axis=1, kind="stable")
        return order, np.take_along_axis(c, order, axis=1), np.asarray(start)

    def _block(self, side: _Side, forward: bool, c_lo: int, c_hi: int, counts: IntArray,
               row: IntArray, order: IntArray, start: IntArray, i: int, new_layer: int,
               rest: FloatArray, budget: float, total: int) -> None:
        """Append the candidates of labels ``c_lo:c_hi`` (at most ``total``) to the buffer by
        the compiled loop (the same candidates, in the same order, as the numpy block of
        :meth:`_extend`); compact the buffer when it holds more than ``_COMPACT``."""
        st, buf = self.st, self.buffer
        table = self.G if forward else self.F
        buf.ensure(buf.fill + total)
        b_lev, b_val, b_rsk, b_ub, b_src, b_kk = buf.arrays
        n_out, n_feas, n_bound = extend_into(
            c_lo, c_hi, counts, row, order, start, st.dest, forward, side.level, side.value,
            side.risk, st.risk, st.value(i), rest, table[new_layer], self.lams, self.eps,
            budget, self.margin, self.incumbent, b_lev, b_val, b_rsk, b_ub, b_src, b_kk,
            buf.fill)
        buf.fill += int(n_out)
        self.pruned_feasibility += int(n_feas)
        self.pruned_bound += int(n_bound)
        if buf.fill > _COMPACT:  # bound the memory of a layer
            self._check_limits(0)
            buf.replace(self._compact([buf.view()]))

    def _extend(self, side: _Side, forward: bool) -> None:
        """Extend ``side`` by one interval, pruning by feasibility, bound and dominance."""
        st = self.st
        i = side.layer if forward else side.layer - 1  # the interval whose edges are added
        new_layer = i + 1 if forward else i
        K, n = st.n_rates, side.size
        vt = st.value(i)
        rest = self.Rsuf[i + 1] if forward else self.Rpre[i]
        table = self.G if forward else self.F
        budget = self.eps_tol * (1 + 1e-14)
        parts: list[tuple[Any, ...]] = []
        if n == 0:
            self._finish_layer(side, new_layer, parts)
            return
        levels, row = np.unique(side.level, return_inverse=True)
        order, cs, start = self._sorted_edges(i, forward, levels)
        lam = self.lams[self.lead]
        # edges with c >= thr can pass the lead-multiplier bound (thr loosened by a pad, so
        # the prefilter never drops what the exact test below would keep)
        thr = (self.incumbent - self.margin - self.pad) - side.value - lam * (self.eps - side.risk)
        counts = _prefilter(cs, row, thr)
        self.pruned_bound += int(n * K - counts.sum())
        ends = np.cumsum(counts)
        chunk_id = ends // _BLOCK
        self.buffer.fill = 0
        for c_lo, c_hi in _runs(chunk_id):
            if HAVE_NUMBA:
                self._check_limits(self.buffer.fill)
                total = int(ends[c_hi - 1] - (ends[c_lo - 1] if c_lo else 0))
                self._block(side, forward, c_lo, c_hi, counts, row, order, start, i,
                            new_layer, rest, budget, total)
                parts = [self.buffer.view()]
                continue
            self._check_limits(sum(p[0].size for p in parts))
            cnt = counts[c_lo:c_hi]
            src = np.repeat(np.arange(c_lo, c_hi), cnt)
            first = np.cumsum(cnt) - cnt
            rank = np.arange(src.size) - np.repeat(first, cnt)
            kk = order[row[src], rank]
            m = start[row[src], kk]  # edge start level
            lev = st.dest[m, kk] if forward else m  # the new label's level
            rsk = side.risk[src] + st.risk[m, kk]
            feas = rsk + rest[lev] <= budget
            self.pruned_feasibility += int(feas.size - feas.sum())
            src, kk, m, lev, rsk = src[feas], kk[feas], m[feas], lev[feas], rsk[feas]
            val = side.value[src] + vt[m, kk]
            ub = self._ub(table, new_layer, lev, val, rsk)
            good = ub + self.margin >= self.incumbent
            self.pruned_bound += int(good.size - good.sum())
            parts.append((lev[good], val[good], rsk[good], ub[good], src[good],
                          kk[good].astype(self.choice_dtype)))
            if sum(p[0].size for p in parts) > _COMPACT:  # bound the memory of a layer
                self._check_limits(0)
                parts = [self._compact(parts)]
        self._finish_layer(side, new_layer, parts)
        self.improve_incumbent(side, forward=forward)

    # -- reconstruction ------------------------------------------------------------------
    @staticmethod
    def forward_path(side: _Side, index: int) -> list[int]:
        """Rate indices of the prefix ending at label ``index`` of the current forward layer."""
        ks: list[int] = []
        for par, ch in zip(reversed(side.parents), reversed(side.choices), strict=True):
            ks.append(int(ch[index]))
            index = int(par[index])
        return ks[::-1]

    @staticmethod
    def backward_path(side: _Side, index: int) -> list[int]:
        """Rate indices of the suffix starting at label ``index`` of the current backward layer."""
        ks: list[int] = []
        for par, ch in zip(reversed(side.parents), reversed(side.choices), strict=True):
            ks.append(int(ch[index]))
            index = int(par[index])
        return ks

    def combine(self, fwd: _Side, bwd: _Side, cap: float | None = None
                ) -> tuple[float, int, int]:
        """Best pair (forward label, backward label) at the same level with total risk within
        ``cap`` (default: the search budget)."""
        cap = self.eps_tol if cap is None else cap
        best, bf, bb = -np.inf, -1, -1
        if fwd.size == 0 or bwd.size == 0:
            return best, bf, bb
        # both sides are sorted by (level, risk) with strictly increasing value per level
        f_levels, f_start = np.unique(fwd.level, return_index=True)
        f_end = np.append(f_start[1:], fwd.size)
        b_levels, b_start = np.unique(bwd.level, return_index=True)
        b_end = np.append(b_start[1:], bwd.size)
        common, fi, bi = np.intersect1d(f_levels, b_levels, assume_unique=True, return_indices=True)
        for a, b in zip(fi, bi, strict=True):
            fs, fe, bs, be = f_start[a], f_end[a], b_start[b], b_end[b]
            rb = bwd.risk[bs:be]
            pos = np.searchsorted(rb, cap - fwd.risk[fs:fe], side="right") - 1
            ok = pos >= 0
            if not ok.any():
                continue
            tot = np.where(ok, fwd.value[fs:fe] + bwd.value[bs:be][np.maximum(pos, 0)], -np.inf)
            t = int(np.argmax(tot))
            if tot[t] > best:
                best, bf, bb = float(tot[t]), int(fs + t), int(bs + pos[t])
        del common
        return best, bf, bb


@dataclasses.dataclass(frozen=True)
class DualBound:
    """The Lagrangian dual of the discrete class, minimised exactly (by ``_dual``).

    Attributes
    ----------
    lam : float
        Multiplier of the smallest dual value found, units of ``P`` per unit of risk.
    bound : float
        That dual value: an upper bound on the class optimum, before the rounding margin.
    path : (N_e,) int ndarray
        Rate indices of the best feasible path seen (the incumbent).
    value, risk : float
        The incumbent's ``sum P`` and exact risk.
    steps : int
        Lagrangian longest-path programmes solved.
    optimal : bool
        The unconstrained optimum meets the budget (then it is the incumbent and optimal).
    stopped : bool
        The deadline stopped the search before the dual was minimised.
    """

    lam: float
    bound: float
    path: IntArray
    value: float
    risk: float
    steps: int
    optimal: bool
    stopped: bool


def _least_risk_path(st: StageTables, min_choice: ChoiceArray) -> IntArray:
    """Rate indices (N_e,) of a least-risk path from ``d0``, following ``min_choice``."""
    ksm = np.empty(st.N_e, dtype=np.int64)
    m = st.start
    for i in range(st.N_e):
        ksm[i] = min_choice[i, m]
        m = int(st.dest[m, ksm[i]])
    return ksm


#: The dual stops once its bracket of multipliers is this narrow (relative): the search's
#: multipliers (:data:`LAMBDA_FACTORS` times the best one) need no more, every value of the
#: dual is a valid bound, and the beam search then supplies the incumbent. 0: to the end.
DUAL_RTOL = 1e-4


def _dual(st: StageTables, eps_tol: float, min_choice: ChoiceArray, deadline: Deadline,
          accept: _Acceptance) -> DualBound:
    """Minimise the Lagrangian dual ``g(lam) = max_path [value - lam*(risk - eps_tol)]``.

    ``g`` is the upper envelope of one line per path; starting from the best unconstrained path
    (risk above the budget) and the least-risk path (feasible), each step evaluates ``g`` by
    dynamic programming at the intersection of the current two lines (every other step, once
    both ends are finite, at the root of the secant of the risk instead) and keeps the new
    path on the side of the budget it falls; it stops when the new path lies on the
    intersection (the exact minimum), when the bracket of multipliers is :data:`DUAL_RTOL`
    narrow, or at the deadline. Every ``g`` evaluated is a valid bound; the smallest is
    returned.

    Parameters
    ----------
    st : StageTables
    eps_tol : float
        The search budget (the evaluator's threshold with the boundary band,
        :attr:`_Acceptance.loose`): every bound holds for all paths within it.
    min_choice : (N_e, M) int ndarray
        First edges of least-risk completions (from :meth:`StageTables.min_risk_backward`).
    deadline : Deadline
        Checked before every step and inside each programme (by chunks of layers); the first
        programme (``lam = 0``) raises ``DeadlineReached``, later ones stop the search.
    accept : _Acceptance
        Decides which incumbents are feasible.

    Returns
    -------
    DualBound
    """
    eps = eps_tol
    ks0, v0, r0 = st.lagrangian_path(0.0, deadline)
    if r0 <= eps_tol and accept(ks0, r0):
        return DualBound(lam=0.0, bound=v0, path=ks0, value=v0, risk=r0, steps=1, optimal=True,
                         stopped=False)
    ksm = _least_risk_path(st, min_choice)
    vm, rm, _ = st.path_totals(ksm)
    inc = (ksm, vm, rm)
    lo, hi = (v0, r0), (vm, rm)
    lam_lo, lam_hi = 0.0, np.inf  # multipliers at which lo and hi are Lagrangian-optimal
    bound, best_lam, steps, stopped = v0, 0.0, 1, False
    secant = False
    for _ in range(200):
        if lo[1] - hi[1] <= 0:
            break
        lam = max(0.0, (lo[0] - hi[0]) / (lo[1] - hi[1]))  # where the two lines meet
        cut = True
        if secant and np.isfinite(lam_hi):
            # every other step: the root of the risk's secant between the bracket's ends
            # (g' = eps - risk); only a step at the lines' meeting point can end the search
            sec = lam_lo + (lo[1] - eps) * (lam_hi - lam_lo) / (lo[1] - hi[1])
            if lam_lo < sec < lam_hi and sec != lam:
                lam, cut = sec, False
        secant = not secant
        try:
            deadline.check("Lagrangian dual")
            ks, v, r = st.lagrangian_path(lam, deadline)
        except DeadlineReached:
            stopped = True
            break
        steps += 1
        g = v - lam * (r - eps)
        if g < bound:
            bound, best_lam = g, lam
        if r <= eps_tol and v > inc[1] and accept(ks, r):
            inc = (ks, v, r)
        line = hi[0] - lam * (hi[1] - eps)
        if cut and g <= line + 1e-13 * max(1.0, abs(line)):
            break
        if r > eps:
            lo, lam_lo = (v, r), lam
        else:
            hi, lam_hi = (v, r), lam
        if lam_lo > 0 and np.isfinite(lam_hi) and lam_hi - lam_lo <= DUAL_RTOL * lam_hi:
            # close enough for the search's multipliers
            break
    return DualBound(lam=best_lam, bound=bound, path=inc[0], value=inc[1], risk=inc[2],
                     steps=steps, optimal=False, stopped=stopped)


@dataclasses.dataclass(frozen=True)
class _Prepared:
    """Everything :func:`solve_exact` sets up before the label search."""

    st: StageTables
    eps_tol: float
    Rsuf: FloatArray
    Rpre: FloatArray
    dual: DualBound
    scale: float
    info: dict[str, Any]
    accept: _Acceptance


def _prepare(problem: DistanceProblem, n_e: int, N_e: int, deadline: Deadline,
             partial: dict[str, Any]) -> _Prepared:
    """Stage tables, least-risk programmes, the restriction to useful levels and the dual.

    ``partial`` receives what is known when the deadline interrupts the set-up: once the
    least-risk programme has run (on the risk tables, before the value tables), the rates
    (N_e,) of the least-risk path (``"least"``), a feasible plan.

    Raises
    ------
    InfeasibleError
        When no profile of the class meets the budget.
    DeadlineReached
        When the deadline passes before the first Lagrangian programme is complete.
    """
    eps = problem.eps
    phases = partial.setdefault("phases", _Phases())

    def risk_ready(st0: StageTables) -> None:  # before the value tables: feasibility first
        phases.mark("stage tables")
        accept = _Acceptance(problem, st0.rates)
        Rsuf, min_choice = st0.min_risk_backward(deadline)
        phases.mark("least-risk programmes")
        min_risk = float(Rsuf[0, st0.start])
        ksm = _least_risk_path(st0, min_choice)
        if not (min_risk <= accept.loose and accept(ksm, min_risk)):
            raise InfeasibleError(eps, min_risk, f"rate profiles with n_e={n_e}, N_e={N_e}")
        partial.update(least=st0.rates[ksm], accept=accept, Rsuf=Rsuf, min_choice=min_choice,
                       min_risk=min_risk)

    st = build_stages(problem, n_e, N_e, deadline, risk_ready=risk_ready)
    accept, Rsuf, min_choice = partial["accept"], partial["Rsuf"], partial["min_choice"]
    min_risk = partial["min_risk"]
    eps_tol = accept.loose
    # levels no feasible profile visits (least risk to get there and to finish > eps) are
    # left out of every Lagrangian programme: the bounds stay valid and get cheaper
    phases.mark("stage tables")
    Rpre = st.min_risk_forward(deadline)
    st = st.restrict(Rpre + Rsuf <= eps_tol * (1 + 1e-12))
    phases.mark("least-risk programmes")
    if HAVE_NUMBA:
        pat_max, risk_max = admissible_max_abs(st.patterns, st.admissible, st.risk)
        value_scale = float(np.asarray(pat_max)[st.pattern].sum())
        risk_scale = float(risk_max) * N_e
    else:
        finite_values = np.where(st.admissible[None], st.patterns, 0.0)
        value_scale = float(np.abs(finite_values).max(axis=(1, 2))[st.pattern].sum())
        risk_scale = float(np.where(st.admissible, st.risk, 0.0).max()) * N_e

    def scale_at(lam: float) -> float:  # size of the terms of a bound at multiplier lam
        return max(1.0, value_scale + lam * (eps + risk_scale))

    dual = _dual(st, eps_tol, min_choice, deadline, accept)
    scale = scale_at(dual.lam)
    phases.mark("Lagrangian dual")
    info: dict[str, Any] = {
        "candidates": (2 * n_e + 1) ** N_e,
        "levels": st.n_levels,
        "lambda": dual.lam,
        "dual_bound": dual.bound + BOUND_RTOL * scale,
        "dual_steps": dual.steps,
        "min_risk": min_risk,
    }
    return _Prepared(st=st, eps_tol=eps_tol, Rsuf=Rsuf, Rpre=Rpre, dual=dual, scale=scale,
                     info=info, accept=accept)


def _run_search(search: _Search, fwd: _Side, bwd: _Side, N_e: int, progress: bool | None) -> str:
    """Extend the smaller side until the two meet; the limit hit (``""``: none)."""
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=N_e, unit="layer", desc="exact", leave=False)
    stopped = ""
    try:
        while fwd.layer < bwd.layer:
            if fwd.size <= bwd.size:
                search.extend_forward(fwd)
            else:
                search.extend_backward(bwd)
            search.peak_labels = max(search.peak_labels, fwd.size + bwd.size)
            if bar is not None:
                bar.update(1)
    except _Limit as exc:
        stopped = str(exc)
    finally:
        if bar is not None:
            bar.close()
    return stopped


def _best_path(search: _Search, fwd: _Side, bwd: _Side, dual: DualBound,
               stopped: str) -> tuple[IntArray, float]:
    """Rate indices and value of the best path: the dual's incumbent, the search's, or the best
    combination at the meeting layer (only when the search met)."""
    ks_best = np.asarray(dual.path, dtype=np.int64)
    v_best = dual.value
    if search.incumbent_path is not None:
        ks_best = np.asarray(search.incumbent_path, dtype=np.int64)
        v_best = search.incumbent
    if not stopped:
        cap = search.eps_tol
        for _ in range(8):  # a pair the evaluator rejects is excluded by a lower cap
            best, bf, bb = search.combine(fwd, bwd, cap)
            if bf < 0 or not best > v_best:
                break
            ks = np.asarray(search.forward_path(fwd, bf) + search.backward_path(bwd, bb),
                            dtype=np.int64)
            r = float(fwd.risk[bf] + bwd.risk[bb])
            if search.accept(ks, r):
                return ks, best
            cap = min(cap, r) * (1 - 1e-15)
    return ks_best, v_best


def _search_info(search: _Search, fwd: _Side) -> dict[str, Any]:
    """Label counts of the search, for ``plan.info``."""
    return dict(
        labels=search.labels_created,
        peak_labels=search.peak_labels,
        pruned_bound=search.pruned_bound,
        pruned_dominance=search.pruned_dominance,
        pruned_feasibility=search.pruned_feasibility,
        incumbent_improvements=search.improvements,
        meet_layer=fwd.layer,
    )


def solve_exact(
    problem: DistanceProblem,
    n_e: int,
    N_e: int,
    *,
    time_limit: float | None = None,
    max_labels: int | None = None,
    progress: bool | None = None,
) -> Plan:
    """Optimum of the discrete class without complete search. See :func:`optnav.solve_discrete`.

    Parameters
    ----------
    problem : DistanceProblem
    n_e, N_e : int
        The class: rates ``j*h/n_e``, ``|j| <= n_e``, constant on ``N_e`` equal intervals.
    time_limit : float, optional
        Seconds (``time.perf_counter()``), counted from the call, set-up included. The
        deadline is checked between chunks of the value tables (2**18 evaluations of ``P``),
        between chunks of layers of every dynamic programme (the numba kernels run a few
        layers per call, :func:`~optnav.solvers._deadline.stage_chunk`), between steps of the
        Lagrangian dual and between blocks of labels. At the deadline the best plan found is
        returned as ``BRACKETED``: with the rigorous dual bound once the first Lagrangian
        programme is complete, with ``upper_bound = inf`` before (the least-risk path is
        then the plan); before the least-risk programme has a path,
        :class:`~optnav.errors.TimeLimitError`. Not covered: numba's compilation of the
        kernels on their first call in a process (about 1-2 s; cached on disk afterwards),
        the piece-risk table of the edges (one vectorised call) and the final verification
        of the plan.
    max_labels : int, optional
        Cap on the labels held (default :data:`DEFAULT_MAX_LABELS`); when exceeded the plan is
        ``BRACKETED``.
    progress : bool, optional
        Show a progress bar over the label layers (default: never).

    Returns
    -------
    Plan
        ``OPTIMAL`` with ``upper_bound == value``, or ``BRACKETED`` with a rigorous
        ``upper_bound``. ``info`` holds label counts and the dual bound.

    Raises
    ------
    InfeasibleError
        When no profile of the class meets the budget, with the exact least risk of the class.
    TimeLimitError
        When the deadline passes before any feasible path is known.
    """
    t0 = time.perf_counter()
    n_e, N_e = check_class(n_e, N_e)
    limit, label_cap = _check_options(time_limit, max_labels)
    deadline = Deadline(limit)
    partial: dict[str, Any] = {}
    try:
        prep = _prepare(problem, n_e, N_e, deadline, partial)
    except DeadlineReached as exc:
        return _setup_expired(problem, n_e, N_e, partial, deadline, t0, exc.where)
    st, dual, info = prep.st, prep.dual, prep.info
    phases: _Phases = partial["phases"]

    def plan(ks: IntArray, value: float, status: Status, upper: float | None, message: str,
             seconds: float, iterations: int = 0) -> Plan:
        phases.record(info)
        return plan_from_rates(
            problem, st.rates[ks], method="exact", n_e=n_e, N_e=N_e, seconds=seconds,
            claimed_value=value, status=status, upper_bound=upper, iterations=iterations,
            message=message, info=info,
        )

    if dual.optimal:
        info.update(labels=0, peak_labels=0)
        return plan(dual.path, dual.value, Status.OPTIMAL, None,
                    "unconstrained optimum meets the budget", time.perf_counter() - t0)

    def dual_bracket(where: str, search: _Search | None = None) -> Plan:
        info.update(labels=0, peak_labels=0, stopped="time limit")
        seconds = time.perf_counter() - t0
        ks, value = dual.path, dual.value
        if search is not None and search.incumbent_path is not None:  # the beam's
            ks, value = np.asarray(search.incumbent_path, dtype=np.int64), search.incumbent
        return plan(ks, value, Status.BRACKETED, info["dual_bound"],
                    f"time limit reached after {seconds:.3g} s (in the {where}); "
                    "best plan with the dual bound", seconds)

    if dual.stopped or deadline.expired():
        return dual_bracket("Lagrangian dual")
    search, expired = _search_setup(prep, deadline, label_cap, progress, phases)
    if expired:
        return dual_bracket(expired, search)
    assert search is not None
    ks_best, value, upper, stopped, layer = _label_search(search, prep, N_e, progress)
    phases.mark("label search")
    seconds = time.perf_counter() - t0
    if stopped:
        return plan(ks_best, value, Status.BRACKETED, upper,
                    f"{stopped} reached after {seconds:.3g} s; best plan with a rigorous bound",
                    seconds, search.labels_created)
    return plan(ks_best, value, Status.OPTIMAL, None,
                f"label search met at layer {layer}; {search.labels_created} labels",
                seconds, search.labels_created)


def _search_setup(prep: _Prepared, deadline: Deadline, label_cap: int, progress: bool | None,
                  phases: _Phases) -> tuple[_Search | None, str]:
    """The label search's tables and the beam's incumbent: the completion tables, the beam
    (when the dual leaves a gap), then the prefix tables pruned by the incumbent.

    Returns the search (``None`` if its first table did not finish) and where the deadline
    stopped the set-up (``""``: it did not).
    """
    dual, info = prep.dual, prep.info
    lams = np.unique(np.asarray(LAMBDA_FACTORS) * dual.lam)
    search: _Search | None = None
    try:
        search = _Search(prep.st, prep.eps_tol, prep.eps_tol, lams, dual.lam, dual.value,
                         prep.scale, deadline, label_cap, progress, prep.Rsuf, prep.Rpre,
                         prep.accept)
        phases.mark("bound tables")
        gap = (dual.bound - dual.value) / max(abs(dual.bound), 1e-300)
        if BEAM_WIDTH and gap > BEAM_GAP:  # before the prefix table: it prunes by the incumbent
            info["beam_labels"] = search.beam_incumbent(BEAM_WIDTH)
            info["beam_incumbent"] = search.incumbent
            phases.mark("beam search")
        search.prefix_tables()
    except DeadlineReached as exc:
        return search, exc.where
    phases.mark("bound tables")
    return search, ""


def _label_search(search: _Search, prep: _Prepared, N_e: int, progress: bool | None
                  ) -> tuple[IntArray, float, float, str, int]:
    """Run the label search from both ends and pick the best path.

    Returns its rate indices (N_e,), its value, a rigorous upper bound (meaningful when
    stopped), the limit that stopped the search (``""``: none) and the meeting layer; fills
    ``prep.info`` with the label counts.
    """
    fwd = search.forward_start()
    bwd = search.backward_start()
    stopped = _run_search(search, fwd, bwd, N_e, progress)
    ks_best, v_best = _best_path(search, fwd, bwd, prep.dual, stopped)
    prep.info.update(_search_info(search, fwd))
    prep.info["boundary_checks"] = prep.accept.checked
    v_chk, _, _ = prep.st.path_totals(ks_best)
    upper = v_chk
    if stopped:
        side_bounds = [prep.dual.bound]
        for side in (fwd, bwd):
            side_bounds.append(max(v_best, float(side.bound.max()) if side.size else -np.inf))
        upper = max(min(side_bounds) + BOUND_RTOL * prep.scale, v_chk)
        prep.info["stopped"] = stopped
    return ks_best, v_chk, upper, stopped, fwd.layer


def _setup_expired(problem: DistanceProblem, n_e: int, N_e: int, partial: dict[str, Any],
                   deadline: Deadline, t0: float, where: str) -> Plan:
    """The plan when the deadline interrupts the set-up: the least-risk path, if known, as
    ``BRACKETED`` with ``upper_bound = inf`` (no bound is known yet).

    Raises
    ------
    TimeLimitError
        When not even the least-risk path is known.
    """
    seconds = time.perf_counter() - t0
    if "least" not in partial:
        raise TimeLimitError("exact", deadline.limit, seconds, f"stopped in the {where}")
    rates = partial["least"]
    return plan_from_rates(
        problem, rates, method="exact", n_e=n_e, N_e=N_e, seconds=seconds,
        claimed_value=evaluate_rates(problem, rates).value, status=Status.BRACKETED,
        upper_bound=np.inf,
        message=(f"time limit reached after {seconds:.3g} s (in the {where}); the least-risk "
                 "path, no bound yet"),
        info={"candidates": (2 * n_e + 1) ** N_e, "stopped": "time limit", "labels": 0,
              "peak_labels": 0},
    )
