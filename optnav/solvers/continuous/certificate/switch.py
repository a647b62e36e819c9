"""A Lagrangian bound per crossing class: the duality gap of a two-level time share, priced.

The Lagrangian dual ``min_lam g(lam)`` of the whole problem is the concave hull of the value
as a function of the budget. When the two maximisers at the dual-optimal multiplier are far
apart (one holds near ``D1``, the other at ``D2``) the hull time-shares them at no cost,
while every path pays a transition of about ``(D2 - D1)/(h delta)`` stages between them: a
duality gap of constant size (see :mod:`.lagrange`).

This module partitions the paths instead. Fix a threshold ``theta`` (a grid point) and count
the *crossings* of a path: the stages ``k`` at which ``x_{k-1}`` and ``x_k`` lie on different
sides of ``theta`` (side "high" means ``x > theta`` when samples are rounded up to the grid,
``x >= theta`` when rounded down). Class ``c < L - 1`` holds the paths with exactly ``c``
crossings, class ``L - 1`` those with at least ``L - 1``. Every path lies in exactly one
class, so

    OPT = max_c OPT_c <= max_c min_lam g_c(lam),
    g_c(lam) = lam*eps + max { sum_k P(x_k) - lam * risk(x) : x in class c },

a separate multiplier per class. Within a class the time share of the two levels is no longer
free: the class of the optimum must pay its transitions, and the classes that avoid them (fewer
crossings) cannot reach the other level at all. Each ``g_c`` is bounded from above exactly as
in :mod:`.tube` (split-tent relaxation with split times from a profile, samples rounded to the
rate-aligned grid ``d0 + j r/K``, cell bounds of :func:`.tube.cell_bounds` with second-order
corrections, floating-point margins): the cell of a sample determines its side of ``theta``
(``theta`` is a grid point), so the rounded cell path has the same crossings as the path, and
a band DP whose state is (cell, crossing count) bounds every class at once. Each stage costs
``O(L M)`` for ``M`` cells (two sliding-window maxima per layer, restricted to a side).

The bound is rigorous for any regions, layer count, grid, buckets and multipliers: it is never
below the value of any admissible path (tested against exact/brute discrete optima and against
random paths, each below its own class's bound).

Two relaxations are provided: :func:`class_bounds` takes the split times from a profile (as
:mod:`.tube`), :func:`dir_bounds` from each tent's own move (the state also holds the bucket of
the next cell offset), which makes the operator stage-independent so that long runs of stages
are jumped over with a max-plus super-solution (``T(W) <= W + rho`` per layer, ``rho``
non-decreasing along the layer graph, hence ``T^m(W) <= W + m rho``): N = 1e6 costs about what
N = 1e4 does.

What it achieves (long-T family, paper and beyond-D2): the mode classes remove the
time-share gap of the Lagrangian certificate (3.5e-2 and 6.9e-2 at N = 1e3). With five move
buckets a relative gap of about 5e-4 stayed at *every* N up to 1e6. Its cause, measured with
``python -m benchmarks.continuous_longt --rates``: the optimum holds at ``D1``, and with the
buckets ``-K | -K+1..-2 | -1..1 | 2..K-1 | K`` a relaxed path near ``D1`` zig-zags by two
cells or more, its tents split at the bucket centre's apex time while its samples (anywhere
in their cells) move by nearly nothing; by the concavity of ``A(x, t)`` in ``t`` its relaxed
risk falls below any exact hold's (per-stage excess over the exact best hold 4.5e-5 at
``K = 4`` and at ``K = 8``, 1.1e-5 at ``K = 16``). With *three* buckets (full-rate down,
everything strictly between, full-rate up; the default) every tent that is not a full-rate
move is split at ``delta/2``, the exact apex of a hold, so holds are relaxed only by the cell
bounds' second-order term: excess 5.8e-7 at ``K = 4``, 3.3e-8 at ``K = 8`` (full-rate moves,
the transitions of the optimum, keep their exact apex times 0 and ``delta``). Long-T gaps with
``K = 8`` and three buckets (``benchmarks/results/continuous/continuous_longT.md``, load about
6 on 2 cores), against ``K = 4`` with five buckets in the same run: paper 4.8e-4 (7.1e-4) at
N = 1e3, 6.4e-5 (5.9e-4) at 1e4, 7.3e-6 (5.4e-4) at 1e5, 1.75e-6 (5.5e-4) at 1e6 in 16.7 s of
CPU; beyond-D2 2.9e-4, 2.7e-5, 3.9e-6, 1.6e-6 (5.4e-4 to 6.6e-4). Still ``bracketed`` at the
1e-6 target. What stays is a constant of about 0.02 in value (N = 1e3 and 1e4 alike),
which dominates at small N (paper N = 100: 1.4e-3 against 9.7e-4 with five buckets). A likely
cause, estimated but not isolated: the middle bucket also splits near-full-rate moves at
``delta/2``, up to ``delta/2`` off their apex, which lowers the relaxed risk of a fast
transition (summed over a D1-to-D2 transition, about ``lam h (delta/2)^2 (1/D1 - 1/D2)/r``
= 0.018 here).
The jump loses a constant (not growing with N) when a layer inherits a predecessor's higher
rate.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import numpy as np

from optnav._types import FloatArray, IntArray
from optnav.problem import DistanceProblem
from optnav.solvers._jit import jit
from optnav.solvers.continuous.certificate.band import Grid
from optnav.solvers.continuous.certificate.bound import Bound
from optnav.solvers.continuous.certificate.tube import (
    _A,
    _cells,
    _margin,
    _ranges,
    _splits,
    _stage_times,
    _start,
    cell_bounds,
)
from optnav.solvers.continuous.reduction import rate_limit

__all__ = ["SwitchCertificate", "SwitchResult", "class_bounds", "dir_bounds", "multiplier_guess",
           "switch_bound", "switch_certify"]


@jit
def _wmax(V: FloatArray, K: int, plo: int, phi: int, jlo: int, jhi: int, out: FloatArray,
          dq: IntArray) -> None:  # pragma: no cover - numba kernel
    """``out[j] = max(V[i] : |i - j| <= K, plo <= i <= phi)`` for ``jlo <= j <= jhi``
    (``-inf`` when empty), by a monotone deque over ``i``."""
    head = 0
    tail = 0
    i = max(plo, jlo - K)
    for j in range(jlo, jhi + 1):
        top = min(phi, j + K)
        while i <= top:
            while tail > head and V[dq[tail - 1]] <= V[i]:
                tail -= 1
            dq[tail] = i
            tail += 1
            i += 1
        while tail > head and dq[head] < j - K:
            head += 1
        out[j] = V[dq[head]] if tail > head else -np.inf


@jit
def _counted_dp(U: FloatArray, pair: IntArray, lo: IntArray, hi: IntArray, K: int, ja: int,
                jb: int, k_lo: int, k_hi: int, V: FloatArray,
                W: FloatArray) -> None:  # pragma: no cover - numba kernel
    """Band DP over (cell, mode layer) for the stages ``k_lo..k_hi-1``.

    ``V`` (L, M), ``L = 2C + 3``: the scores of stage ``k_lo - 1`` on entry (``-inf``
    outside its range), of stage ``k_hi - 1`` on return. Cells ``j <= ja`` are the low
    region, ``j >= jb`` the high one. Layer 0: neither region met yet; layer ``1 + 2c``: last
    region met low, after ``c`` switches (``c = C``: at least ``C``); layer ``2 + 2c``: last
    region high. ``W`` (L, M): work space. ``U[pair[k - 1], j]``: the cell bound of stage
    ``k`` at cell ``j`` (one row per distinct pair of split times)."""
    L = V.shape[0]
    M = V.shape[1]
    C = (L - 3) // 2
    dq = np.empty(M + 2 * K + 2, dtype=np.int64)
    for k in range(k_lo, k_hi):
        a = lo[k]
        b = hi[k]
        for c in range(L):
            _wmax(V[c], K, lo[k - 1], hi[k - 1], a, b, W[c], dq)
        row = U[pair[k - 1]]
        for j in range(a, b + 1):
            u = row[j]
            if ja < j < jb:  # middle: the mode is kept
                for c in range(L):
                    V[c, j] = W[c, j] + u
                continue
            low = j <= ja
            V[0, j] = -np.inf
            for c in range(C + 1):
                same = 1 + 2 * c if low else 2 + 2 * c  # the layer entered
                other = 2 + 2 * c if low else 1 + 2 * c  # the layer it cannot be in
                best = W[same, j]
                if c == 0:
                    best = max(best, W[0, j])
                else:
                    best = max(best, W[other - 2, j])  # a switch from c - 1
                if c == C:
                    best = max(best, W[other, j])
                V[same, j] = best + u
                V[other, j] = -np.inf


def _regions(p: DistanceProblem, g: Grid, low: float, high: float) -> tuple[int, int]:
    """Cell indices ``(ja, jb)``: cells ``j <= ja`` form the low region, ``j >= jb`` the high
    one (``ja < jb``); ``low``, ``high`` are fractions of ``[D1, D2]``."""
    ja = round((p.D1 + low * (p.D2 - p.D1) - g.base) / g.s)
    jb = round((p.D1 + high * (p.D2 - p.D1) - g.base) / g.s)
    ja = int(min(max(ja, -1), g.M - 2))
    return ja, int(min(max(jb, ja + 1), g.M))


def _layer0(j: int, ja: int, jb: int) -> int:
    """The layer of the start cell ``j``: 0 (middle), 1 (low), 2 (high)."""
    return 1 if j <= ja else (2 if j >= jb else 0)


def _tables(p: DistanceProblem, lam: float, g: Grid, x_split: FloatArray,
            Q: int) -> tuple[FloatArray, IntArray, float]:
    """Cell-bound rows ``U`` (one per distinct pair of split times rounded to ``delta/Q``),
    the row of each stage ``1..N`` and the stage-0 term ``phi_0(d0)`` (as in
    :func:`.tube._coarse`: rounding the split times keeps the relaxation valid)."""
    s = np.asarray(_splits(p, np.asarray(x_split, dtype=float)), dtype=float)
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
    return U, pair.ravel().astype(np.int64), v0


def _chains(L: int) -> list[list[int]]:
    """Predecessor layers of each layer (itself included): the layers a path can have been in
    before (a switch from ``c - 1`` enters ``c``; the last two layers feed each other)."""
    C = (L - 3) // 2
    pred: list[list[int]] = [[0]]
    for c in range(C + 1):
        for side in (1, 2):  # 1: low, 2: high
            me = side + 2 * c
            prev = [0] if c == 0 else pred[(3 - side) + 2 * (c - 1)]
            pred.append(sorted(set(prev) | {me}))
    last = sorted(set(pred[L - 2]) | set(pred[L - 1]))
    pred[L - 2] = pred[L - 1] = last
    return pred


def _rates(Vp: FloatArray, V: FloatArray, pred: list[list[int]], slack: float) -> FloatArray:
    """Per layer ``rho_c`` with ``V <= Vp + rho`` entrywise (``V = T(Vp)``), made
    non-decreasing along the predecessor sets (so that ``T^m(Vp) <= Vp + m rho`` for every
    ``m``): ``inf`` where an entry of ``V`` is finite but ``Vp``'s is not."""
    L = V.shape[0]
    own = np.full(L, -np.inf)
    for c in range(L):
        fin = np.isfinite(V[c])
        if not fin.any():
            continue
        if not np.all(np.isfinite(Vp[c][fin])):
            own[c] = np.inf
            continue
        own[c] = float(np.max(V[c][fin] - Vp[c][fin])) + slack
    return np.array([max(own[i] for i in pred[c]) for c in range(L)])


def _run(U: FloatArray, pair: IntArray, lo: IntArray, hi: IntArray, g: Grid, ja: int, jb: int,
         V: FloatArray, deadline: float, block: int, rtol: float) -> tuple[bool, int]:
    """The counted DP over the stages ``1..N`` in place, jumping over the rest of a run of
    stages with one table row once the layers' increments have settled (a max-plus
    super-solution, see :func:`_rates`). Returns ``(finished, stages jumped)``."""
    N = pair.size
    L, M = V.shape
    W = np.full((L, M), -np.inf)
    pred = _chains(L)
    Umax = float(np.max(np.abs(U)))
    change = np.flatnonzero(np.diff(pair)) + 1  # run starts (0-based stage index - 1)
    ends = np.concatenate([change, [N]]) + 1  # run r covers stages starts[r] .. ends[r] - 1
    starts = np.concatenate([[0], change]) + 1
    jumped = 0
    for a, e in zip(starts.tolist(), ends.tolist(), strict=True):
        k = a
        rho_prev = np.full(L, np.inf)
        while e - k > 2 * block:
            if time.perf_counter() > deadline:
                return False, jumped
            _counted_dp(U, pair, lo, hi, g.K, ja, jb, k, k + block - 1, V, W)
            Vp = V.copy()
            _counted_dp(U, pair, lo, hi, g.K, ja, jb, k + block - 1, k + block, V, W)
            k += block
            if lo[k - 2] > 0 or hi[k - 2] < M - 1:
                continue  # the reachable range still grows: another operator
            fin = np.isfinite(V)
            scale = float(np.max(np.abs(V[fin]))) if fin.any() else 0.0
            rho = _rates(Vp, V, pred, 4.0 * (np.spacing(scale) + np.spacing(Umax)))
            m = e - k  # Vp is stage k - 1: a jump to stage k - 1 + m leaves stage e - 1
            ok = np.all(~np.isinf(rho) | (rho < 0))
            settled = np.all(np.where(np.isfinite(rho), (rho_prev - rho) * m, 0.0)
                             <= rtol * max(scale, 1e-300))
            if ok and settled and m > 0:
                with np.errstate(invalid="ignore"):
                    V[...] = Vp + (m * np.where(np.isfinite(rho), rho, 0.0))[:, None]
                V[~np.isfinite(Vp)] = -np.inf
                jumped += m - 1
                k = k - 1 + m
                break
            rho_prev = rho
        if k < e:
            if time.perf_counter() > deadline:
                return False, jumped
            _counted_dp(U, pair, lo, hi, g.K, ja, jb, k, e, V, W)
    return True, jumped


def class_bounds(p: DistanceProblem, lam: float, x_split: FloatArray, *, K: int = 16,
                 low: float = 0.05, high: float = 0.999, switches: int = 2,
                 down: bool = False, Q: int = 64, jump: bool = True, block: int = 256,
                 rtol: float = 1e-10, deadline: float = math.inf) -> FloatArray:
    """Rigorous upper bounds ``g_c(lam)`` on the value of every mode class.

    Parameters
    ----------
    p : DistanceProblem
    lam : float
        Multiplier ``>= 0``, units of ``P`` per unit of risk.
    x_split : (N+1,) ndarray
        Samples whose tent apex times, rounded to ``delta/Q``, are the split times, metres
        (any profile gives a valid bound; a class's bound is tight when they are that
        class's maximiser's).
    K : int
        Grid cells per rate step ``h*delta``.
    low, high : float
        The low region is the cells up to ``D1 + low (D2 - D1)``, the high one the cells from
        ``D1 + high (D2 - D1)`` on (rounded to grid points; ``0 <= low < high <= 1``).
    switches : int
        ``C >= 0``: classes with ``0..C-1`` switches between the regions, and ``>= C``.
    down : bool
        Round samples down instead of up (as in :func:`.tube.tube_bound`).
    Q : int
        Split times are rounded to multiples of ``delta/Q``.
    jump : bool
        Jump over the rest of a run of identical stages once the increments have settled
        (rigorous: a max-plus super-solution; loses at most about ``rtol`` times the value
        scale per jump).
    block, rtol : int, float
        Stages between checks of the increments, and the settling tolerance.
    deadline : float
        ``time.perf_counter()`` value checked between blocks of stages.

    Returns
    -------
    (2C + 3,) ndarray
        Per layer (0: neither region met; ``1 + 2c``: the last region met is the low one,
        after ``c`` switches; ``2 + 2c``: the high one), ``lam*eps + max over the class of
        the relaxed Lagrangian + margins``; ``-inf``: the class is empty. All ``inf`` when
        ``lam`` is not a finite number ``>= 0`` or the deadline passed.
    """
    L = 2 * max(int(switches), 0) + 3
    if not (math.isfinite(lam) and lam >= 0.0):
        return np.full(L, math.inf)
    N = p.N
    g = Grid(p, K)
    ja, jb = _regions(p, g, low, high)
    U, pair, v0 = _tables(p, lam, g, x_split, Q)
    lo, hi = _ranges(g, N, down)
    st = _start(g, down)
    lo[0] = hi[0] = st
    V = np.full((L, g.M), -np.inf)
    V[_layer0(st, ja, jb), st] = v0
    done, _ = _run(U, pair, lo, hi, g, ja, jb, V, deadline, block if jump else N + 1, rtol)
    if not done:
        return np.full(L, math.inf)
    best = np.max(V[:, lo[N]:hi[N] + 1], axis=1)
    absmax = float(np.max(np.abs(U))) + abs(v0)
    return np.asarray(best + lam * p.eps + _margin(p, lam, absmax), dtype=float)


@dataclasses.dataclass(frozen=True)
class SwitchResult:
    """Outcome of :func:`switch_bound`.

    Attributes
    ----------
    bound : Bound
        ``max_c min_lam g_c(lam)`` over the multipliers tried (method ``"switch"``).
    class_bounds : (L,) ndarray
        The smallest bound found for each class.
    class_lams : (L,) ndarray
        The multiplier of each.
    dps : int
        Counted DPs run.
    """

    bound: Bound
    class_bounds: FloatArray
    class_lams: FloatArray
    dps: int


def multiplier_guess(p: DistanceProblem, x: FloatArray) -> float:
    """A multiplier guess from a profile's hold: ``(P(a) - P(D2)) / c(a, a)`` at its lowest
    sample ``a`` (the rate at which time held low trades value for risk), else 1."""
    from optnav.solvers.continuous.reduction import tent_risk

    a = float(np.min(x))
    c = float(tent_risk(p, np.array([a]), np.array([a]))[0])
    num = float(p.reception(np.array([a]))[0] - p.reception(np.array([p.D2]))[0])
    return num / c if c > 0.0 and num > 0.0 else 1.0


def switch_bound(p: DistanceProblem, x: FloatArray, value: float, *, tol: float = 1e-6,
                 lam0: float = math.nan, K: int = 8, low: float = 0.05, high: float = 0.999,
                 switches: int = 2, buckets: int = 3, max_dps: int = 40,
                 deadline: float = math.inf, down: bool = False) -> SwitchResult:
    """``max_c min_lam g_c(lam)``: a rigorous upper bound on the optimum, one multiplier per
    mode class.

    Parameters
    ----------
    p : DistanceProblem
    x : (N+1,) ndarray
        An admissible profile (for the first multiplier guess only), metres.
    value : float
        Its ``sum P``: classes whose bound is at most ``value (1 + tol)`` are not refined.
    tol : float
        Target relative gap.
    lam0 : float
        First multiplier (``nan``: :func:`multiplier_guess` of ``x``).
    K, low, high, switches, down, buckets
        As in :func:`dir_bounds` (the bound of every multiplier tried).
    max_dps : int
        Counted DPs at most (each bounds every class at one multiplier).
    deadline : float
        ``time.perf_counter()`` value; every bound found before it stays valid.

    Returns
    -------
    SwitchResult
        ``bound.value`` is ``inf`` when not one DP finished.
    """
    lam = lam0 if math.isfinite(lam0) and lam0 > 0.0 else multiplier_guess(p, x)
    L = 2 * max(int(switches), 0) + 3
    best = np.full(L, math.inf)
    best_lam = np.full(L, math.nan)
    target = value + tol * abs(value)
    cache: dict[float, FloatArray] = {}
    dps = 0

    def at(lm: float) -> FloatArray:
        nonlocal dps
        if lm not in cache:
            if dps >= max_dps or time.perf_counter() > deadline:
                return np.full(L, math.inf)
            b = dir_bounds(p, lm, K=K, buckets=buckets, low=low, high=high,
                           switches=switches, down=down, deadline=deadline)
            dps += 1
            cache[lm] = b
            better = b < best
            best[better] = b[better]
            best_lam[better] = lm
        return cache[lm]

    at(lam)
    done: set[int] = set()
    for _ in range(4 * L):  # the worst class next, until all are at the target or no DPs left
        c = int(np.argmax(best))
        if best[c] <= target or not math.isfinite(best_lam[c]) or c in done:
            break
        # a class need only fall below the next worst (the bound is their maximum); every
        # DP so far bounds every class, so its samples start where the others left off
        others = max((float(best[j]) for j in range(L) if j != c), default=-math.inf)
        known = {math.log(lm): float(v[c]) for lm, v in cache.items()
                 if lm > 0.0 and math.isfinite(v[c])}
        spent = dps
        settled = _minimise_class(at, known, c, float(best_lam[c]), max(target, others))
        if settled or dps == spent:
            done.add(c)
        if dps >= max_dps or time.perf_counter() > deadline:
            break
    c = int(np.argmax(best))
    detail = (f"{L} mode classes (low <= {low:g}, high >= {high:g} of [D1, D2], {switches} "
              f"switches, {buckets} move buckets), r/{K}, {dps} counted DPs; worst class {c} "
              f"at lam {best_lam[c]:.9g}")
    return SwitchResult(Bound(float(best[c]), "switch", float(best_lam[c]), detail),
                        best.copy(), best_lam.copy(), dps)


def _v_vertex(t: list[float], f: list[float], i: int) -> float | None:
    """Abscissa where the line through points ``i-2, i-1`` meets the line through ``i, i+1``
    (or ``i-1, i`` with ``i+1, i+2``), inside ``(t[i-1], t[i+1])``: the vertex of a convex
    piecewise-linear ``f`` with two pieces there (``None`` when neither applies)."""
    def meet(a: int, b: int, c: int, d: int) -> float | None:
        if min(a, b, c, d) < 0 or max(a, b, c, d) >= len(t):
            return None
        s1 = (f[b] - f[a]) / (t[b] - t[a])
        s2 = (f[d] - f[c]) / (t[d] - t[c])
        if not (s1 < 0.0 < s2):
            return None
        x = (f[c] - s2 * t[c] - f[a] + s1 * t[a]) / (s1 - s2)
        return x if t[i - 1] < x < t[i + 1] else None

    for cand in (meet(i - 2, i - 1, i, i + 1), meet(i - 1, i, i + 1, i + 2)):
        if cand is not None and min(abs(cand - v) for v in t) > 1e-12:
            return cand
    return None


def _floor(t: list[float], f: list[float], i: int) -> float:
    """A lower bound of ``min f`` for a convex ``f`` sampled at the sorted ``t`` whose least
    sample ``i`` is interior: on ``[t[i-1], t[i]]`` ``f`` lies above the chords through
    ``i-2, i-1`` and through ``i, i+1`` extended (convexity), on ``[t[i], t[i+1]]`` above those
    through ``i-1, i`` and ``i+1, i+2``; the least of the two pieces' lowest crossings
    (``-inf`` when a side has too few samples)."""
    def line(a: int, b: int) -> tuple[float, float] | None:
        if min(a, b) < 0 or max(a, b) >= len(t):
            return None
        s = (f[b] - f[a]) / (t[b] - t[a])
        return s, f[a] - s * t[a]

    def low(l1: tuple[float, float] | None, l2: tuple[float, float] | None, x0: float,
            x1: float) -> float:
        if l1 is None or l2 is None:
            return -math.inf
        (s1, c1), (s2, c2) = l1, l2

        def up(x: float) -> float:
            return max(s1 * x + c1, s2 * x + c2)

        cands = [x0, x1]
        if s1 != s2:
            x = (c2 - c1) / (s1 - s2)
            if x0 < x < x1:
                cands.append(x)
        return min(up(x) for x in cands)

    lo, hi = max(i - 2, 0), min(i + 2, len(t) - 1)
    gaps = [t[k + 1] - t[k] for k in range(lo, hi)]
    if min(gaps) <= 0.0:
        return -math.inf
    # rounding: a chord's slope is off by about ulp(f)/gap, extrapolated over the bracket
    err = 8.0 * np.spacing(max(abs(v) for v in f[lo:hi + 1])) * (
        1.0 + (t[i + 1] - t[i - 1]) / min(gaps))
    return min(low(line(i - 2, i - 1), line(i, i + 1), t[i - 1], t[i]),
               low(line(i - 1, i), line(i + 1, i + 2), t[i], t[i + 1])) - float(err)


def _minimise_class(at: Callable[[float], FloatArray], known: dict[float, float], c: int,
                    lam: float, target: float, iters: int = 14, stall: float = 0.01) -> bool:
    """Minimise the convex ``g_c`` over ``log lam`` from ``lam``: walk downhill with doubling
    steps until the minimum is bracketed, then take the vertex of the two-piece linear fit
    (exact for a "V", the usual shape: two maximisers meet at the class's multiplier), a
    golden step when no fit applies; stops at the target, after ``iters`` steps, when the
    bracket is 1e-10 wide, or when convexity shows that no multiplier can lower the class's
    bound by more than ``stall`` times its distance to the target (:func:`_floor`: further
    DPs could not change the outcome by more than that). ``known``: samples ``log lam ->
    g_c`` already evaluated. Returns ``False`` when it stopped at the target, ``True`` when
    the class is settled (stalled, converged or out of steps)."""
    g = lambda t: float(at(math.exp(t))[c])  # noqa: E731
    pts: dict[float, float] = {}

    def ev(t: float) -> float:
        if t not in pts:
            pts[t] = g(t)
        return pts[t]

    pts.update(known)
    t0 = math.log(lam)
    step = 2e-3
    if len(pts) < 3:
        for t in (t0 - step, t0, t0 + step):
            ev(t)
    for _ in range(iters):
        ts = sorted(pts)
        fs = [pts[t] for t in ts]
        if not all(math.isfinite(v) for v in fs):
            return True
        if min(fs) <= target:
            return False
        i = int(np.argmin(fs))
        if i == 0 or i == len(ts) - 1:  # not bracketed: step outward, doubling
            step *= 2.0
            a, b = (0, 1) if i == 0 else (-1, -2)  # the end and its neighbour
            slope = abs((fs[a] - fs[b]) / (ts[a] - ts[b]))
            if slope > 0.0:  # convexity: the tangent's target crossing is never past g's
                step = max(step, min((fs[a] - target) / slope, 64.0 * step))
            ev(ts[0] - step if i == 0 else ts[-1] + step)
            continue
        if ts[i + 1] - ts[i - 1] < 1e-10:
            return True
        if fs[i] - _floor(ts, fs, i) <= stall * (fs[i] - target):
            return True
        x = _v_vertex(ts, fs, i)
        if x is None:
            wide = (ts[i - 1], ts[i]) if ts[i] - ts[i - 1] > ts[i + 1] - ts[i] else (ts[i],
                                                                                  ts[i + 1])
            x = 0.5 * (wide[0] + wide[1])
        ev(x)
    return True


# --- direction-bucketed relaxation: split times from the path's own moves -----------------


@jit
def _wmax2(V: FloatArray, dlo: int, dhi: int, plo: int, phi: int, jlo: int, jhi: int,
           out: FloatArray, dq: IntArray) -> None:  # pragma: no cover - numba kernel
    """``out[j] = max(V[i] : j + dlo <= i <= j + dhi, plo <= i <= phi)`` for ``jlo <= j <=
    jhi`` (``-inf`` when empty; ``dlo <= dhi``), by a monotone deque over ``i``."""
    head = 0
    tail = 0
    i = max(plo, jlo + dlo)
    for j in range(jlo, jhi + 1):
        top = min(phi, j + dhi)
        while i <= top:
            while tail > head and V[dq[tail - 1]] <= V[i]:
                tail -= 1
            dq[tail] = i
            tail += 1
            i += 1
        while tail > head and dq[head] < j + dlo:
            head += 1
        out[j] = V[dq[head]] if tail > head else -np.inf


@jit
def _dir_dp(U: FloatArray, lo: IntArray, hi: IntArray, olo: IntArray, ohi: IntArray,
            ja: int, jb: int, k_lo: int, k_hi: int, V: FloatArray, X: FloatArray,
            K: int) -> None:  # pragma: no cover - numba kernel
    """Band DP over (committed move bucket, mode layer, cell) for the stages ``k_lo..k_hi-1``.

    ``V`` (B, L, M): ``V[b, c, j]`` the best relaxed score of a path at cell ``j`` in layer
    ``c`` whose *next* move (cell offset) lies in bucket ``b``, i.e. in ``olo[b]..ohi[b]``;
    ``U[b, b2, j]`` the cell bound of a stage entered by a move of bucket ``b`` and left by
    one of bucket ``b2`` (its split times are the buckets'); ``U.shape[1] < B`` (the last
    stage: one "no next move" bucket) writes ``V[:U.shape[1]]`` only. ``X`` (B, L, M): work.
    Layers as in :func:`_counted_dp`."""
    B = V.shape[0]
    L = V.shape[1]
    M = V.shape[2]
    B2 = U.shape[1]
    C = (L - 3) // 2
    dq = np.empty(M + 2 * K + 2, dtype=np.int64)
    Z = np.empty(L)
    for k in range(k_lo, k_hi):
        a = lo[k]
        b = hi[k]
        for s in range(B):
            for c in range(L):
                _wmax2(V[s, c], -ohi[s], -olo[s], lo[k - 1], hi[k - 1], a, b, X[s, c], dq)
        for j in range(a, b + 1):
            middle = ja < j < jb
            low = j <= ja
            for s in range(B):
                for c in range(L):
                    Z[c] = X[s, c, j] if middle else -np.inf
                if not middle:
                    for c in range(C + 1):
                        same = 1 + 2 * c if low else 2 + 2 * c
                        other = 2 + 2 * c if low else 1 + 2 * c
                        z = X[s, same, j]
                        z = max(z, X[s, 0, j]) if c == 0 else max(z, X[s, other - 2, j])
                        if c == C:
                            z = max(z, X[s, other, j])
                        Z[same] = z
                for c in range(L):
                    X[s, c, j] = Z[c]
            for s2 in range(B2):
                for c in range(L):
                    best = -np.inf
                    for s in range(B):
                        v = X[s, c, j] + U[s, s2, j]
                        if v > best:
                            best = v
                    V[s2, c, j] = best


def _buckets(K: int, n: int) -> tuple[IntArray, IntArray, FloatArray]:
    """Offset ranges ``olo..ohi`` of ``n`` move buckets (odd, ``>= 3``: full-rate down, ...,
    the middle around 0, ..., full-rate up) and each bucket's offset at its centre."""
    inner = max((n - 2) // 2 * 2 + 1, 1)  # buckets strictly inside (-K, K)
    edges = np.linspace(-(K - 1) - 0.5, (K - 1) + 0.5, inner + 1)
    olo = [-K] + [math.ceil(e) for e in edges[:-1]] + [K]
    ohi = [-K] + [math.floor(e) if e != math.floor(e) else int(e) - 1 for e in edges[1:]] + [K]
    olo_a = np.asarray(olo, dtype=np.int64)
    ohi_a = np.asarray(ohi, dtype=np.int64)
    keep = olo_a <= ohi_a
    olo_a, ohi_a = olo_a[keep], ohi_a[keep]
    return olo_a, ohi_a, 0.5 * (olo_a + ohi_a).astype(float)


def _dir_tables(p: DistanceProblem, lam: float, g: Grid, olo: IntArray, ohi: IntArray,
                mid: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(U, U_end, first)``: cell bounds (B, B, M) of inner stages, (B, 1, M) of the last
    stage, and the stage-0 terms (B,) at ``d0`` (one per committed bucket)."""
    s_b = np.clip((mid * g.s + rate_limit(p)) / (2.0 * p.h), 0.0, p.delta)  # apex times
    lo_c, up_c = _cells(p, g, np.arange(g.M))
    B = mid.size
    U = np.empty((B, B, g.M))
    U_end = np.empty((B, 1, g.M))
    ones = np.ones(g.M)
    for i in range(B):
        for k in range(B):
            U[i, k] = cell_bounds(p, lam, lo_c, up_c, (p.delta - s_b[i]) * ones, s_b[k] * ones)
        U_end[i, 0] = cell_bounds(p, lam, lo_c, up_c, (p.delta - s_b[i]) * ones, 0.0 * ones)
    x0 = np.array([p.d0])
    first = np.array([float(p.reception(x0)[0] - lam * _A(p, x0, np.array([s]))[0])
                      for s in s_b])
    return U, U_end, first


def _dir_run(U: FloatArray, lo: IntArray, hi: IntArray, olo: IntArray, ohi: IntArray,
             g: Grid, ja: int, jb: int, V: FloatArray, N: int, deadline: float, block: int,
             rtol: float) -> tuple[bool, int]:
    """Stages ``1..N-1`` of :func:`_dir_dp` in place, with the jump of :func:`_run` (the
    operator is the same at every stage once the reachable range is full). Returns
    ``(finished, stages jumped)``."""
    B, L, M = V.shape
    X = np.full((B, L, M), -np.inf)
    pred = _chains(L)
    Umax = float(np.max(np.abs(U[np.isfinite(U)]))) if np.isfinite(U).any() else 0.0
    k, e = 1, N
    rho_prev = np.full(L, np.inf)
    jumped = 0
    while e - k > 2 * block:
        if time.perf_counter() > deadline:
            return False, jumped
        _dir_dp(U, lo, hi, olo, ohi, ja, jb, k, k + block - 1, V, X, g.K)
        Vp = V.copy()
        _dir_dp(U, lo, hi, olo, ohi, ja, jb, k + block - 1, k + block, V, X, g.K)
        k += block
        if lo[k - 2] > 0 or hi[k - 2] < M - 1:
            continue
        fin = np.isfinite(V)
        scale = float(np.max(np.abs(V[fin]))) if fin.any() else 0.0
        Vl, Vpl = V.transpose(1, 0, 2).reshape(L, -1), Vp.transpose(1, 0, 2).reshape(L, -1)
        rho = _rates(Vpl, Vl, pred, 4.0 * (np.spacing(scale) + np.spacing(Umax)))
        m = e - k
        ok = bool(np.all(~np.isinf(rho) | (rho < 0)))
        with np.errstate(invalid="ignore"):
            drift = np.where(np.isfinite(rho), (rho_prev - rho) * m, 0.0)
        if ok and m > 0 and bool(np.all(drift <= rtol * max(scale, 1e-300))):
            with np.errstate(invalid="ignore"):
                V[...] = Vp + (m * np.where(np.isfinite(rho), rho, 0.0))[None, :, None]
            V[~np.isfinite(Vp)] = -np.inf
            jumped += m - 1
            k = k - 1 + m
            break
        rho_prev = rho
    if k < e:
        if time.perf_counter() > deadline:
            return False, jumped
        _dir_dp(U, lo, hi, olo, ohi, ja, jb, k, e, V, X, g.K)
    return True, jumped


def dir_bounds(p: DistanceProblem, lam: float, *, K: int = 8, buckets: int = 3,
               low: float = 0.05, high: float = 0.999, switches: int = 2, down: bool = False,
               jump: bool = True, block: int = 256, rtol: float = 1e-10,
               deadline: float = math.inf) -> FloatArray:
    """:func:`class_bounds` with the split time of every tent chosen by the tent's own move.

    The state also holds the bucket of the next move's cell offset (``buckets`` buckets:
    full-rate down, full-rate up, and equal ranges between), and each tent's split time is
    the apex time of its bucket's central move, so holds, full-rate moves and everything in
    between are split (nearly) at their apex whatever the stage: no profile is needed, the
    operator is the same at every stage and long horizons are jumped over (see
    :func:`class_bounds`). The bucket is a function of the rounded path (its cell offsets),
    so every path has one state sequence and the bound stays rigorous.

    Parameters
    ----------
    p : DistanceProblem
    lam : float
        Multiplier ``>= 0``.
    K, low, high, switches, down, jump, block, rtol, deadline
        As in :func:`class_bounds`.
    buckets : int
        Move buckets (odd, ``>= 3``; ``2K + 1`` makes every offset its own bucket). The
        default 3 splits every tent that is not a full-rate move at ``delta/2``, a hold's
        exact apex: near ``D1`` it is far tighter than finer buckets (module docstring).

    Returns
    -------
    (2C + 3,) ndarray
        As :func:`class_bounds`.
    """
    L = 2 * max(int(switches), 0) + 3
    if not (math.isfinite(lam) and lam >= 0.0):
        return np.full(L, math.inf)
    N = p.N
    g = Grid(p, K)
    ja, jb = _regions(p, g, low, high)
    olo, ohi, mid = _buckets(g.K, buckets)
    U, U_end, first = _dir_tables(p, lam, g, olo, ohi, mid)
    lo, hi = _ranges(g, N, down)
    st = _start(g, down)
    lo[0] = hi[0] = st
    V = np.full((mid.size, L, g.M), -np.inf)
    V[:, _layer0(st, ja, jb), st] = first
    if N >= 2:
        done, _ = _dir_run(U, lo, hi, olo, ohi, g, ja, jb, V, N, deadline,
                           block if jump else N + 1, rtol)
        if not done:
            return np.full(L, math.inf)
    X = np.full(V.shape, -np.inf)
    _dir_dp(U_end, lo, hi, olo, ohi, ja, jb, N, N + 1, V, X, g.K)
    best = np.max(V[0, :, lo[N]:hi[N] + 1], axis=1)
    absmax = float(np.max(np.abs(U))) + float(np.max(np.abs(first)))
    return np.asarray(best + lam * p.eps + _margin(p, lam, absmax), dtype=float)


@dataclasses.dataclass(frozen=True)
class SwitchCertificate:
    """Outcome of :func:`switch_certify`.

    Attributes
    ----------
    bound : Bound
        The mode-class bound (method ``"switch"``).
    x : (N+1,) ndarray
        The best admissible profile: the given one or a phase profile, metres.
    value : float
        Its ``sum P``.
    primal : str
        Where ``x`` came from (``""``: the given profile).
    result : SwitchResult
        The per-class bounds and multipliers.
    """

    bound: Bound
    x: FloatArray
    value: float
    primal: str
    result: SwitchResult


def switch_certify(p: DistanceProblem, x: FloatArray, value: float, *, tol: float = 1e-6,
                   K: int | None = None, switches: int = 1, buckets: int = 3, max_dps: int = 24,
                   low: float = 0.05, deadline: float = math.inf) -> SwitchCertificate:
    """Phase primal plus mode-class bound: the long-T certificate when ``D2`` is in reach.

    Parameters
    ----------
    p : DistanceProblem
    x : (N+1,) ndarray
        An admissible profile, metres; kept when no phase profile beats it.
    value : float
        Its ``sum P``.
    tol : float
        Target relative gap (classes at or below it are not refined).
    K : int, optional
        Cells per rate step; default 4 up to N = 2000 (there it is both tighter and twice as
        fast as 8: long-T paper geometry, excess over the primal 8.4e-3 against 9.6e-3 at
        N = 300, 0.0200 against 0.0213 at N = 1e3), 8 above (the holds' second-order cell
        error, 5.8e-7 per stage at ``K = 4`` and 3.3e-8 at 8, takes over).
    switches, buckets, max_dps, low
        As in :func:`switch_bound`.
    deadline : float
        ``time.perf_counter()`` value.

    Returns
    -------
    SwitchCertificate
    """
    from optnav.solvers.continuous.certificate.phases import phase_primal

    xb, vb, note = np.asarray(x, dtype=float), float(value), ""
    for v, family, xp, _a in phase_primal(p):
        if v > vb:
            xb, vb, note = xp, v, f"phase profile ({family})"
        break
    K = (4 if p.N <= 2000 else 8) if K is None else K
    res = switch_bound(p, xb, vb, tol=tol, K=K, switches=switches, buckets=buckets,
                       max_dps=max_dps, low=low, deadline=deadline)
    return SwitchCertificate(res.bound, xb, vb, note, res)
