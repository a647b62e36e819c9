"""Lagrangian band dynamic programmes on a rate-aligned distance grid.

Relaxing the budget with a multiplier ``lam >= 0`` leaves the chain

    L_lam(x) = sum_k P(x_k) - lam * sum_k c(x_k, x_{k+1})

whose only coupling is ``|x_{k+1} - x_k| <= r`` (a band). Samples can be restricted to
``[D1, D2]`` without loss: clipping a profile at ``D2`` keeps it admissible, raises ``P`` and
never raises the tent risk (``C = 0`` from ``D2`` on). On the grid ``g_j = d0 + j*s`` with
``s = r/K`` every rate-feasible step is a whole number of cells, so:

* :func:`grid_path` maximises ``L_lam`` *exactly* over grid profiles (any model: the tent
  risk of two grid points needs ``G`` only at grid and half-grid points, tabulated once), and
  returns the profile: the primal start, any non-increasing ``P`` and ``C``;
* :func:`band_bound` bounds ``max L_lam`` over *all* profiles from above through the
  split-tent relaxation ``c(a, b) >= A(a, s_k) + A(b, delta - s_k)`` (any split times
  ``s_k``, equality at the apex times), which makes the chain separable,
  ``sum_k phi_k(x_k)``; rounding every sample *up* to the grid keeps the band, and
  ``phi_k`` on the cell ``(g_{j-1}, g_j]`` is bounded by its values at the cell edges and
  the breakpoints inside, plus ``s^2/8`` times a bound on ``-phi_k''`` when the models
  declare ``monotone_curvature`` (second order); otherwise by monotonicity alone,
  ``P(l) - lam (A(u, .) + A(u, .))`` (first order). The DP over cells is a sliding-window
  maximum (van Herk / Gil-Werman, three comparisons per cell), linear in the grid size.

Weak duality makes ``lam*eps + band_bound`` an upper bound on the optimum for every
``lam >= 0``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from optnav._types import FloatArray, IntArray
from optnav.problem import DistanceProblem
from optnav.solvers._deadline import Deadline, ambient, stage_chunk
from optnav.solvers._jit import HAVE_NUMBA, jit
from optnav.solvers.continuous.certificate.tent_dp import grid_dp
from optnav.solvers.continuous.reduction import antiderivative, rate_limit

__all__ = ["HAVE_NUMBA", "Grid", "band_bound", "band_search", "dp_start", "grid_path",
           "long_horizon_bound"]

class Grid:
    """The rate-aligned grid ``g_j = base + j*s`` covering ``[D1, D2]``, ``s = r/K``.

    Samples are rounded up to the grid (cell ``j`` is ``(g_{j-1}, g_j]``) or, with ``down``,
    down (cell ``j`` is ``[g_j, g_{j+1})``); either keeps the band ``|j_k - j_{k-1}| <= K``.
    Rounding down is exact for a full-rate descent whose stage Lagrangian falls with the
    distance (the long horizons' approach), where rounding up loses ``|phi'| s`` a stage.

    Attributes
    ----------
    s : float
        Spacing, metres.
    K : int
        Cells per rate step.
    base : float
        ``g_0``: the smallest ``d0 + i*s >= D1`` (metres); with ``down`` the largest
        ``<= D1``.
    M : int
        Number of points; ``g_{M-1} >= D2`` (the cell of ``D2`` is the last); with ``down``
        ``g_{M-1} <= D2``.
    j0 : int
        Index of ``d0``.
    down : bool
        The rounding direction.
    """

    def __init__(self, p: DistanceProblem, K: int, down: bool = False) -> None:
        r = rate_limit(p)
        self.K = int(K)
        self.s = r / self.K
        self.down = bool(down)
        if self.down:
            lo = math.floor((p.D1 - p.d0) / self.s + 1e-12)
            hi = math.floor((p.D2 - p.d0) / self.s + 1e-12)
        else:
            lo = math.ceil((p.D1 - p.d0) / self.s - 1e-12)
            hi = math.ceil((p.D2 - p.d0) / self.s - 1e-12)
        hi = max(hi, 0)
        lo = min(lo, 0)
        # Only d0 +- N*K steps are reachable: without this clip a tiny h*delta against
        # D2 - D1 made the grid (and the DP) as large as (D2 - D1)/(h*delta/K) (2e8 points at
        # h = 1e-6 on the paper's window, a hang).
        lo = max(lo, -p.N * self.K)
        hi = min(hi, p.N * self.K)
        self.base = p.d0 + lo * self.s
        self.j0 = -lo
        self.M = hi - lo + 1

    def points(self) -> FloatArray:
        """Grid points (M,), metres."""
        return np.asarray(self.base + self.s * np.arange(self.M), dtype=np.float64)


def _check(deadline: Deadline | None, where: str) -> None:
    """:meth:`Deadline.check` of ``deadline``, else of the solver call's ambient deadline
    (:func:`optnav.solvers._deadline.ambient`), when there is one."""
    deadline = ambient(deadline)
    if deadline is not None:
        deadline.check(where)


def grid_path(p: DistanceProblem, lam: float, K: int,
              deadline: Deadline | None = None) -> tuple[FloatArray, float]:
    """The profile maximising ``L_lam`` over the grid ``d0 + j r/K`` within ``[D1, D2]``.

    Parameters
    ----------
    p : DistanceProblem
    lam : float
        Multiplier, units of ``P`` per unit of risk (``>= 0``).
    K : int
        Grid cells per rate step ``r = h*delta`` (``1 <= K <= 60``).
    deadline : Deadline, optional
        Checked between chunks of stages (:func:`~optnav.solvers._deadline.stage_chunk`:
        about 4e6 inner steps each); raises ``DeadlineReached``. Without one, the deadline
        of the solver call in progress is checked (``optnav.solvers._deadline.ambient``).

    Returns
    -------
    x : (N+1,) ndarray
        Admissible up to the budget (rates and ``[D1, D2]`` hold exactly up to rounding of
        ``d0 + j*s``), metres.
    value : float
        ``max L_lam`` over grid profiles (not a bound).
    """
    g = Grid(p, K)
    pts = g.points()
    half = g.base + 0.5 * g.s * np.arange(2 * g.M + K + 1)
    Pg = np.asarray(p.reception(pts), dtype=float)
    Gh = np.asarray(antiderivative(p, half), dtype=float)
    back = np.zeros((p.N + 1, g.M), dtype=np.int8)
    V = np.full(g.M, -np.inf)
    W = np.full(g.M, -np.inf)
    V[g.j0] = Pg[g.j0]
    step = stage_chunk(g.M * (2 * K + 1), p.N)
    for k_lo in range(1, p.N + 1, step):
        _check(deadline, "band DP start")
        grid_dp(Pg, Gh, g.j0, K, k_lo, min(p.N + 1, k_lo + step), float(lam), p.h, back, V, W)
    j = int(np.argmax(V))
    value = float(V[j])
    idx = np.empty(p.N + 1, dtype=np.int64)
    for k in range(p.N, 0, -1):
        idx[k] = j
        j = j + int(back[k, j])
    idx[0] = j
    x = g.base + g.s * idx.astype(float)
    x[0] = p.d0
    x = np.clip(x, p.D1, p.D2)
    return x, value


@jit
def _band_max(V: FloatArray, K: int, lo: int, hi: int, out: FloatArray,
              pre: FloatArray, suf: FloatArray) -> None:  # pragma: no cover - numba kernel
    """``out[j] = max(V[j-K .. j+K])`` for every j (van Herk / Gil-Werman, -inf outside)."""
    M = V.size
    w = 2 * K + 1
    ninf = -np.inf
    # padded index q = j + K, q in [0, M + 2K)
    L = M + 2 * K
    for q in range(L):
        j = q - K
        v = V[j] if 0 <= j < M and lo <= j <= hi else ninf
        if q % w == 0:
            pre[q] = v
        else:
            pre[q] = max(pre[q - 1], v)
    for q in range(L - 1, -1, -1):
        j = q - K
        v = V[j] if 0 <= j < M and lo <= j <= hi else ninf
        if q % w == w - 1 or q == L - 1:
            suf[q] = v
        else:
            suf[q] = max(suf[q + 1], v)
    for j in range(M):
        # window in padded indices [j, j + 2K]
        out[j] = max(suf[j], pre[j + 2 * K])


@jit
def _bound_dp(U: FloatArray, pair: IntArray, j0: int, K: int, V: FloatArray, k_lo: int,
              k_hi: int) -> None:
    """``max sum_k U[pair[k], j_k]`` over grid index paths with ``|j_k - j_{k-1}| <= K``,
    stages ``k_lo .. k_hi - 1`` (a chunk): ``V`` (M,) holds the best sums of stage
    ``k_lo - 1`` on entry (``-inf`` but ``v0`` at ``j0`` before stage 1: ``j_0 = j0``
    contributes ``v0``) and of stage ``k_hi - 1`` on return. ``pair`` has one entry per
    stage ``1..N``."""
    M = U.shape[1]
    out = np.empty(M)
    pre = np.empty(M + 2 * K)
    suf = np.empty(M + 2 * K)
    for k in range(k_lo, k_hi):
        plo = max(0, j0 - (k - 1) * K)
        phi = min(M - 1, j0 + (k - 1) * K)
        _band_max(V, K, plo, phi, out, pre, suf)
        row = U[pair[k - 1]]
        lo = max(0, j0 - k * K)
        hi = min(M - 1, j0 + k * K)
        for j in range(M):
            V[j] = out[j] + row[j] if lo <= j <= hi else -np.inf


@jit
def _window_max(e: FloatArray, K: int, out: FloatArray, pre: FloatArray,
                suf: FloatArray) -> None:  # pragma: no cover - numba kernel
    """``out[j] = max(e[j-K .. j+K])`` over the whole array (:func:`_band_max`)."""
    _band_max(e, K, 0, e.size - 1, out, pre, suf)


@jit
def _set_potential(rp: FloatArray, in_s: NDArray[np.bool_], on_s: FloatArray, K: int,
                   passes: int, out: FloatArray) -> float:  # pragma: no cover - numba kernel
    """A super-solution ``out`` (M,) of ``out[j] >= rp[j] + max_{|i-j| <= K} out[i]`` off the
    set ``in_s``, ``out = on_s`` on it: best monotone paths out of the set, then Bellman
    passes (at most ``passes``) until nothing changes. Returns ``eta >= 0``: the largest
    remaining violation plus an allowance for the rounding of its own check, so that the
    inequality holds exactly with ``out[j] + eta`` on the left."""
    M = rp.size
    for j in range(M):
        out[j] = on_s[j] if in_s[j] else -np.inf
    for j in range(M):  # rightward: from the set's cells on the left
        if not in_s[j]:
            best = -np.inf
            for i in range(max(0, j - K), j):
                if out[i] > best:
                    best = out[i]
            out[j] = rp[j] + best
    for j in range(M - 1, -1, -1):  # leftward
        if not in_s[j]:
            best = -np.inf
            for i in range(j + 1, min(M, j + K + 1)):
                if out[i] > best:
                    best = out[i]
            v = rp[j] + best
            if v > out[j]:
                out[j] = v
    w = np.empty(M)
    pre = np.empty(M + 2 * K)
    suf = np.empty(M + 2 * K)
    for _ in range(passes):
        _band_max(out, K, 0, M - 1, w, pre, suf)
        changed = False
        for j in range(M):
            if not in_s[j]:
                v = rp[j] + w[j]
                if v > out[j]:
                    out[j] = v
                    changed = True
        if not changed:
            break
    _band_max(out, K, 0, M - 1, w, pre, suf)
    eta = 0.0
    scale = 0.0
    for j in range(M):
        if not in_s[j]:
            v = (rp[j] + w[j]) - out[j]
            if v > eta:
                eta = v
            a = abs(rp[j]) + abs(w[j]) + abs(out[j])
            if a > scale:
                scale = a
    return eta + 4.5e-16 * scale


def _skip_bound(V: FloatArray, row: FloatArray, K: int, m: int, c: float
                ) -> tuple[FloatArray, float] | None:
    """An upper bound of ``T^m V`` for the stationary band operator ``(T V)(j) = row[j] +
    max_{|i-j| <= K} V(i)``, and its rounding allowance; ``None`` when it does not apply.

    With ``lam = max(row)``, ``r' = row - lam <= 0`` and the set ``S = {j: r'(j) >= -eps}``,
    ``eps = (max V - A0 + c)/m`` (``A0 = max(V + F)`` below, at ``eps = c/m`` first): a path
    of ``m`` stages either never enters ``S`` (value ``<= max V + m (lam - eps)``), or
    enters it first after a stretch worth at most ``F(i)`` (relative to ``lam`` a stage) and
    leaves it last for a stretch worth at most ``E(j)``, holding at most ``lam`` a stage
    between (every row is ``<= lam``):

        T^m V (j) <= max(max_i [V(i) + F(i)] + m lam + E(j), max V + m (lam - eps)),

    ``E = 0`` on ``S`` and ``F = window max of H``, ``H = r'`` on ``S`` (super-solutions of
    :func:`_set_potential`, each step's remaining violation ``eta`` paid ``m`` times). ``c``
    prices a path's freedom to leave ``S`` anywhere: larger ``c``, a wider ``S``.
    """
    M = row.size
    if not np.all(np.isfinite(row)):
        return None
    lam = float(np.max(row))
    rp = row - lam
    fin = np.isfinite(V)
    if not fin.any():
        return None
    Bv = float(np.max(V[fin]))
    eps = c / m
    Vf = np.where(fin, V, -np.inf)
    pre = np.empty(M + 2 * K)
    suf = np.empty(M + 2 * K)
    for attempt in range(2):  # eps from c alone, then widened once by the entry deficit
        in_s = rp >= -eps
        E = np.empty(M)
        eta_e = float(_set_potential(rp, in_s, np.zeros(M), K, _POTENTIAL_PASSES, E))
        H = np.empty(M)
        eta_h = float(_set_potential(rp, in_s, rp, K, _POTENTIAL_PASSES, H))
        F = np.empty(M)
        _window_max(H, K, F, pre, suf)
        A0 = float(np.max(Vf + F))
        wider = (Bv - A0 + c) / m
        if attempt == 1 or wider <= eps:
            break  # S, E, F and A0 are those of this eps
        eps = wider
    first = A0 + m * (lam + eta_e + eta_h) + E
    # a cell outside S has a computed r' < -eps: its exact one is below -eps + u |r'|
    second = Bv + m * (lam - eps + 1.2e-16 * float(np.max(np.abs(rp))))
    out = np.maximum(first, second)
    amax = float(np.max(np.abs(out)))
    err = 4.5e-16 * (amax + float(np.max(np.abs(E))) + float(np.max(np.abs(F)))
                     + m * abs(lam) + abs(Bv))
    return out, err


def _A(p: DistanceProblem, x: FloatArray, t: float) -> FloatArray:
    """``A(x, t) = (G(x + h t) - G(x))/h``: risk of rising from ``x`` at rate ``h`` for ``t`` s."""
    if t <= 0.0:
        return np.zeros(x.shape)
    return (antiderivative(p, x + p.h * t) - antiderivative(p, x)) / p.h


def _dC(p: DistanceProblem, x: FloatArray) -> FloatArray:
    """``C'(x)`` below ``D2``, 0 from ``D2`` on."""
    out = np.zeros(x.shape)
    below = x < p.D2
    if below.any():
        out[below] = p.risk.derivative(x[below])
    return out


def _second_order_ok(p: DistanceProblem) -> bool:
    """Whether the models give the curvature bounds of :func:`second_order_cells`: a finite
    lower bound of ``P''`` and of ``C'`` on ``[D1, D2]`` (the models' own
    ``second_derivative_bound`` / ``derivative_bound``; a callable without them has none)."""
    lo, hi = np.array([p.D1]), np.array([p.D2])
    P2, _ = p.reception.second_derivative_bound(lo, hi)
    C1, _ = p.risk.derivative_bound(lo, hi)
    return bool(np.all(np.isfinite(P2)) and np.all(np.isfinite(C1)))


def _candidates(p: DistanceProblem, t_in: FloatArray,
                t_out: FloatArray) -> list[tuple[Any, Any, bool]]:
    """Points where ``phi = P - lam (A(., t_in) + A(., t_out))`` may have a concave kink or a
    jump: ``(where, valid, P may jump there)`` triples. ``C`` jumps (or kinks) at ``D2`` and at
    its breakpoints ``c``, so ``A(., t)`` kinks at ``c`` and ``c - h t``; ``P`` kinks or jumps at
    its own breakpoints."""
    out: list[tuple[Any, Any, bool]] = []
    cs = [c for c in p.risk.breakpoints() if c < p.D2]
    for t in (t_in, t_out):
        out.append((p.D2 - p.h * t, t > 0.0, False))
        out.extend((c - p.h * t, t > 0.0, False) for c in cs)
    out.extend((c, True, False) for c in cs)
    jumps = not p.reception.continuous_at_breakpoints
    out.extend((c, True, jumps) for c in p.reception.breakpoints() if p.D1 < c < p.D2)
    return out


def second_order_cells(p: DistanceProblem, lam: float, lo: FloatArray, up: FloatArray,
                       t_in: FloatArray, t_out: FloatArray, phi_lo: FloatArray,
                       phi_up: FloatArray, P2_lo: FloatArray | None = None,
                       C1_lo: FloatArray | None = None) -> FloatArray:
    """Second-order upper bounds of ``phi = P - lam (A(., t_in) + A(., t_out))`` on the cells
    ``[lo, up]`` (within ``[D1, D2]``), ``inf`` where the models give no curvature bound.

    Split at the candidate points of :func:`_candidates` inside the cell (``phi`` has only
    convex kinks elsewhere), ``phi`` is at most the largest of its values at the ends and at
    those points plus ``(up - lo)^2/8`` times a bound ``M >= -phi''``:

        M = -inf P'' + lam * sum_t (sup C'(x + h t) - inf C'(x)) / h,

    the infimum and suprema over the cell (``C' = 0`` from ``D2`` on), from the models'
    :meth:`~optnav.models.base.Model.second_derivative_bound` and
    :meth:`~optnav.models.base.Model.derivative_bound`. At a breakpoint where ``P`` may jump,
    both one-sided limits of ``P`` are at most ``P(lo)`` (``P`` non-increasing).

    Parameters
    ----------
    p : DistanceProblem
    lam : float
        Multiplier ``>= 0``.
    lo, up : (n,) ndarray
        Cell ends, metres.
    t_in, t_out : (n,) ndarray
        Times of the two half-tents, seconds in ``[0, delta]``.
    phi_lo, phi_up : (n,) ndarray
        ``phi`` at the cell ends.
    P2_lo, C1_lo : (n,) ndarray, optional
        The lower bounds of ``P''`` and of ``C'`` on the cells, when the caller has them
        (they do not depend on the times or ``lam``).

    Returns
    -------
    (n,) ndarray
    """
    P, C = p.reception, p.risk
    t_in = np.broadcast_to(np.asarray(t_in, float), lo.shape)
    t_out = np.broadcast_to(np.asarray(t_out, float), lo.shape)
    top = np.maximum(phi_lo, phi_up)
    split = np.zeros(lo.shape, dtype=bool)  # a candidate point inside the cell
    for where, valid, jump in _candidates(p, t_in, t_out):
        b = np.broadcast_to(np.asarray(where, float), lo.shape)
        inside = np.asarray(valid) & (b > lo) & (b < up)
        if inside.any():
            split |= inside
            bi = b[inside]
            Pb = np.asarray(P(lo[inside] if jump else bi), float)
            phi_b = Pb - lam * (_A_t(p, bi, t_in[inside]) + _A_t(p, bi, t_out[inside]))
            top[inside] = np.maximum(top[inside], phi_b)
    if P2_lo is None:
        P2_lo, _ = P.second_derivative_bound(lo, up)
    curv = -np.asarray(P2_lo, float)
    if lam > 0.0:
        if C1_lo is None:
            C1_lo, _ = C.derivative_bound(lo, np.minimum(up, p.D2))
        for t in (t_in, t_out):
            ht = p.h * t
            _, sup = C.derivative_bound(np.minimum(lo + ht, p.D2), np.minimum(up + ht, p.D2))
            sup = np.where(up + ht >= p.D2, np.maximum(sup, 0.0), sup)
            with np.errstate(invalid="ignore"):
                curv = curv + lam * np.where(t > 0.0, (sup - C1_lo) / p.h, 0.0)
    with np.errstate(invalid="ignore"):
        M = np.maximum(curv, 0.0)
        second = top + (up - lo) ** 2 / 8.0 * M
        whole = ~split
        if whole.any():
            second[whole] = np.minimum(second[whole], _majorant_max(
                phi_lo[whole], phi_up[whole], (up - lo)[whole], M[whole]))
    return np.where(np.isfinite(second), second, np.inf)


def _majorant_max(f_a: FloatArray, f_b: FloatArray, w: FloatArray, M: FloatArray) -> FloatArray:
    """The maximum over ``[0, w]`` of ``q(u) = f_a + sig u + (M/2) u (w - u)``, ``sig = (f_b -
    f_a)/w``: a bound of any ``phi`` with ``phi(0) = f_a``, ``phi(w) = f_b`` and ``phi'' >= -M``
    on the interval (``phi - q`` is convex and vanishes at both ends). It is ``f_b`` exactly
    when the chord rises faster than ``M w/2`` (``f_a`` when it falls that fast), so a cell on
    which ``phi`` is steep costs no curvature term at all; at most ``max(f_a, f_b) + M w^2/8``.
    All arrays (n,); ``M >= 0``, ``w >= 0`` (``inf`` entries give ``inf`` or ``nan``, which the
    caller replaces)."""
    out = np.maximum(f_a, f_b)
    live = (w > 0.0) & (M > 0.0)
    if live.any():
        a, b, ww, m = f_a[live], f_b[live], w[live], M[live]
        sig = (b - a) / ww
        u = np.clip(0.5 * ww + sig / m, 0.0, ww)
        q = a + sig * u + 0.5 * m * u * (ww - u)
        # rounding: q is computed in floating point; add a few ulps of the terms' scale
        scale = np.abs(a) + np.abs(b) + np.abs(m) * ww * ww
        out[live] = np.maximum(q + 8.0 * np.spacing(scale), np.maximum(a, b))
    return out


def _A_t(p: DistanceProblem, x: FloatArray, t: FloatArray) -> FloatArray:
    """``(G(x + h t) - G(x))/h`` elementwise (``t`` an array of seconds, ``0`` gives 0)."""
    return np.where(t > 0.0, (antiderivative(p, x + p.h * t) - antiderivative(p, x)) / p.h, 0.0)


class _GridTerms:
    """What the cell bounds of one grid need that depends neither on the split times nor on
    ``lam``: the cells' ends, ``P`` and ``G`` there, and the models' curvature bounds."""

    def __init__(self, p: DistanceProblem, grid: Grid) -> None:
        g = grid.points()
        if grid.down:  # cell j is [g_j, g_{j+1}) within [D1, D2]
            self.lo = np.minimum(np.maximum(g, p.D1), p.D2)
            self.up = np.maximum(np.minimum(g + grid.s, p.D2), self.lo)
        else:
            self.up = np.minimum(g, p.D2)
            lo = np.maximum(np.concatenate([[g[0] - grid.s], g[:-1]]), p.D1)
            self.lo = np.minimum(lo, self.up)
        self.P_lo = np.asarray(p.reception(self.lo), float)
        self.P_up = np.asarray(p.reception(self.up), float)
        self.G_lo = np.asarray(antiderivative(p, self.lo), float)
        self.G_up = np.asarray(antiderivative(p, self.up), float)
        self.second = _second_order_ok(p)
        self.P2_lo: FloatArray | None = None
        self.C1_lo: FloatArray | None = None
        if self.second:
            self.P2_lo = np.asarray(p.reception.second_derivative_bound(self.lo, self.up)[0], float)
            self.C1_lo = np.asarray(p.risk.derivative_bound(self.lo, self.up)[0], float)

    def A(self, p: DistanceProblem, at_up: bool, t: float) -> FloatArray:
        """``A(x, t)`` at the cells' tops (``at_up``) or bottoms."""
        x, G = (self.up, self.G_up) if at_up else (self.lo, self.G_lo)
        if t <= 0.0:
            return np.zeros(x.shape)
        return (antiderivative(p, x + p.h * t) - G) / p.h


def _cell_bounds(p: DistanceProblem, grid: Grid, lam: float, t_in: float,
                 t_out: float, terms: _GridTerms | None = None) -> FloatArray:
    """Upper bounds (M,) of ``phi = P - lam (A(., t_in) + A(., t_out))`` on each cell
    ``(g_{j-1}, g_j] cap [D1, D2]``: first order, or the smaller of that and
    :func:`second_order_cells` when the models give curvature bounds. ``terms``: the grid's
    cached :class:`_GridTerms` (computed here when not given)."""
    T = terms if terms is not None else _GridTerms(p, grid)
    A_up = T.A(p, True, t_in) + T.A(p, True, t_out)
    first = T.P_lo - lam * A_up
    if not T.second:
        return first
    phi_up = T.P_up - lam * A_up
    phi_lo = T.P_lo - lam * (T.A(p, False, t_in) + T.A(p, False, t_out))
    tt = np.full(T.lo.shape, 1.0)
    second = second_order_cells(p, lam, T.lo, T.up, t_in * tt, t_out * tt, phi_lo, phi_up,
                                P2_lo=T.P2_lo, C1_lo=T.C1_lo)
    return np.minimum(first, second)


def _split_codes(p: DistanceProblem, x: FloatArray, Q: int, snap: float = 0.0) -> IntArray:
    """Split times of the tents of ``x`` (N+1,), quantised to ``delta/Q`` (N,) integers.

    With ``snap > 0`` a piece whose step is at most ``snap * h * delta`` gets the hold's split
    ``delta/2`` exactly, and one within ``snap * h * delta`` of the full rate the split ``0``
    or ``delta`` (any split is valid; these cost a second-order term in the offset), so that
    the stages of a long hold share one cell table and can be skipped (:func:`band_bound`)
    and a full-rate approach shares another."""
    r = rate_limit(p)
    d = np.diff(x)
    if snap > 0.0:  # holds, and steps within snap of the full rate (splits 0 and delta)
        d = np.where(np.abs(d) <= snap * r, 0.0, d)
        d = np.where(np.abs(d) >= (1.0 - snap) * r, np.sign(d) * r, d)
    s = np.clip((d + r) / (2.0 * p.h), 0.0, p.delta)
    q = np.rint(s / p.delta * Q).astype(np.int64)
    if snap > 0.0:
        q[d == 0.0] = Q // 2
    return q


#: Stationary runs shorter than this many stages (plus ``K``) are not skipped.
_MIN_RUN = 64
#: Bellman passes allowed to the potentials of a skipped run (:func:`_set_potential`).
_POTENTIAL_PASSES = 32


def _runs(pairs: IntArray, min_run: int) -> list[tuple[int, int]]:
    """Stage ranges ``[a, b)`` (stages numbered from 1) of at least ``min_run`` consecutive
    stages sharing one cell table (``pairs`` (N,), stage ``k`` uses ``pairs[k-1]``)."""
    if pairs.size == 0:
        return []
    change = np.flatnonzero(np.diff(pairs) != 0) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [pairs.size]])
    keep = ends - starts >= min_run
    return [(int(a) + 1, int(b) + 1) for a, b in zip(starts[keep], ends[keep], strict=True)]


def _dp_stages(U: FloatArray, pairs: IntArray, grid: Grid, V: FloatArray, k_lo: int,
               k_hi: int, deadline: Deadline | None) -> float:
    """Stages ``k_lo .. k_hi - 1`` of the bound DP in chunks (deadline checked between);
    returns the rounding allowance of those stages: each addition errs by at most ``u`` of
    its result, and ``|V|`` grows by at most ``max|U|`` per stage."""
    step = stage_chunk(grid.M * 8, max(k_hi - k_lo, 1))
    umax = float(np.max(np.abs(U[np.isfinite(U)]))) if U.size else 0.0
    err = 0.0
    for a in range(k_lo, k_hi, step):
        _check(deadline, "band bound")
        b = min(k_hi, a + step)
        fin = V[np.isfinite(V)]
        vmax = float(np.max(np.abs(fin))) if fin.size else 0.0
        _bound_dp(U, pairs, grid.j0, grid.K, V, a, b)
        n = b - a
        err += 1.2e-16 * n * (vmax + n * umax)
    return err


def _dp_with_skips(U: FloatArray, pairs: IntArray, grid: Grid, V: FloatArray, N: int,
                   deadline: Deadline | None, hold: int) -> tuple[float, int]:
    """The bound DP over stages ``1..N`` with the longest run of hold stages (cell table
    ``hold``: both splits at ``delta/2``) skipped in one step (:func:`_skip_bound`, rigorous
    for any run length), ``V`` (M,) updated in place to the last stage's scores.

    The skip's price ``c`` is chosen by finishing the DP for each of a few values and keeping
    the smallest maximum (each is a bound). Returns the rounding allowance and the number of
    stages skipped (0 when no hold run is long enough: the plain DP)."""
    runs = [(a, b) for a, b in _runs(pairs, _MIN_RUN + grid.K) if int(pairs[a - 1]) == hold]
    if not runs:
        return _dp_stages(U, pairs, grid, V, 1, N + 1, deadline), 0
    a, b = max(runs, key=lambda ab: ab[1] - ab[0])
    err = _dp_stages(U, pairs, grid, V, 1, a, deadline)
    row = U[hold]
    lam = float(np.max(row))
    best: tuple[float, FloatArray, float] | None = None
    for c in (1.0, 16.0, 256.0, 4096.0, 65536.0):
        _check(deadline, "band bound")
        sk = _skip_bound(V, row, grid.K, b - a, c * max(abs(lam), 1e-300))
        if sk is None:
            break
        W, e_skip = sk
        e_rest = _dp_stages(U, pairs, grid, W, b, N + 1, deadline)
        top = float(np.max(W)) + e_skip + e_rest
        if best is None or top < best[0]:
            best = (top, W, e_skip + e_rest)
    if best is None:  # no skip applies: the plain DP from the run on
        return err + _dp_stages(U, pairs, grid, V, a, N + 1, deadline), 0
    V[:] = best[1]
    return err + best[2], b - a


def band_bound(p: DistanceProblem, lam: float, x_split: FloatArray, K: int,
               Q: int = 4096, deadline: Deadline | None = None, snap: float = 0.0,
               skip: bool = False, down: bool = False) -> float:
    """Rigorous upper bound ``lam*eps + max sum_k phi_k(x_k)`` on the continuous optimum.

    Parameters
    ----------
    p : DistanceProblem
    lam : float
        Multiplier ``>= 0``, units of ``P`` per unit of risk.
    x_split : (N+1,) ndarray
        Samples whose tent apex times give the split times (any profile: the bound is valid
        for every choice, and tight when it is the maximiser), metres.
    K : int
        Cells per rate step (spacing ``r/K``).
    Q : int
        Split times are rounded to multiples of ``delta/Q`` (any value is valid); stages with
        equal (incoming, outgoing) split share their cell bounds.
    deadline : Deadline, optional
        Checked between cell tables and between chunks of stages of the DP; raises
        ``DeadlineReached`` (no partial DP is a bound).
    snap : float, default 0
        Pieces of ``x_split`` whose step is at most ``snap * h * delta`` are split at
        ``delta/2`` (:func:`_split_codes`).
    skip : bool, default False
        Skip every run of at least ``64 + K`` stages sharing one cell table in one step
        (:func:`_dp_with_skips`): long horizons, O(M) per run instead of O(M) per stage.
        The rounding allowance is then accumulated chunk by chunk from ``max |V|``.
    down : bool, default False
        Round samples down to the grid instead of up (:class:`Grid`).

    Returns
    -------
    float
        The bound, units of ``sum P``; ``inf`` when ``lam`` is not a finite number ``>= 0``.
    """
    if not (math.isfinite(lam) and lam >= 0.0):
        return math.inf
    grid = Grid(p, K, down)
    N = p.N
    q = _split_codes(p, x_split, Q, snap)
    q_in = q  # stage k = 1..N: incoming piece k-1 (opening time delta - s_{k-1})
    q_out = np.concatenate([q[1:], [-1]])  # outgoing piece k (none at stage N)
    code = q_in * (Q + 2) + (q_out + 1)
    uniq, pair = np.unique(code, return_inverse=True)
    U = np.empty((uniq.size, grid.M))
    terms = _GridTerms(p, grid)
    for i, c in enumerate(uniq):
        if i % 64 == 0:
            _check(deadline, "band bound")
        qi, qo = divmod(int(c), Q + 2)
        t_in = p.delta - qi * p.delta / Q
        t_out = (qo - 1) * p.delta / Q if qo > 0 else 0.0
        U[i] = _cell_bounds(p, grid, lam, max(t_in, 0.0), max(t_out, 0.0), terms)
    s0 = q[0] * p.delta / Q
    v0 = float(p.reception(np.array([p.d0]))[0] - lam * _A(p, np.array([p.d0]), s0)[0])
    # Rounding: quadrature-based antiderivatives carry 1e-12 relative error, closed forms a
    # few ulps; the N-term sums of the DP add at most N * 2^-53 of the absolute total.
    rel = 1e-14 if p.risk.exact_integral else 4e-12
    Gmax = float(np.max(np.abs(antiderivative(p, np.array([p.D1, p.D2]))))) + 1e-300
    V = np.full(grid.M, -np.inf)
    V[grid.j0] = v0
    pairs = pair.astype(np.int64)
    absmax = float(np.max(np.abs(U))) + abs(v0)
    if skip:
        hold_code = (Q // 2) * (Q + 2) + Q // 2 + 1
        at = np.flatnonzero(uniq == hold_code)
        hold = int(at[0]) if at.size else -1
        err, _skipped = _dp_with_skips(U, pairs, grid, V, N, deadline, hold)
        best = float(np.max(V))
        margin = N * (rel * lam * 4.0 * Gmax / p.h + 2.3e-16 * absmax) + err \
            + 2.3e-16 * abs(best)
        return best + lam * p.eps + margin
    step = stage_chunk(grid.M * 8, N)
    for k_lo in range(1, N + 1, step):
        _check(deadline, "band bound")
        _bound_dp(U, pairs, grid.j0, grid.K, V, k_lo, min(N + 1, k_lo + step))
    best = float(np.max(V))
    margin = N * (rel * lam * 4.0 * Gmax / p.h + 2.3e-16 * absmax) + N * N * 1.2e-16 * absmax
    return best + lam * p.eps + margin


#: Pieces with a step at most this fraction of ``h delta`` count as holds for the split
#: times of :func:`long_horizon_bound` (:func:`_split_codes`).
_SNAP = 1e-4


#: The last call of :func:`long_horizon_bound` (arguments, result): the solver's Newton-first
#: step and its certificate ask for the same bound on the same profile.
_LONG_CACHE: list[tuple[tuple[Any, ...], tuple[float, int]]] = []


def long_horizon_bound(p: DistanceProblem, x: FloatArray, lam: float, value: float,
                       tol: float, deadline: Deadline | None = None, K0: int = 8,
                       K_max: int = 64) -> tuple[float, int]:
    """The band bound for long horizons: samples rounded down (:class:`Grid`), hold pieces
    split at ``delta/2`` (``snap`` :data:`_SNAP`) and the longest hold run skipped
    (:func:`_dp_with_skips`), refined once or twice (``K`` up to ``4 K`` a step, at most
    ``K_max``) while the gap is within ``100 tol`` of its target.

    Rounding down is exact on the approach at the full rate, where rounding up loses a cell
    a stage (first order); the hold is second order in the spacing and the skip makes a hold
    of any length cost one potential. Long-T, ``D2`` out of the optimum's reach, ``K = 8``:
    gap 2.3e-7 to 2.9e-7 (``D2 = 1000``) and 4.4e-7 to 5.3e-7 (exponential reception) from
    N = 1e3 to 1e6, 0.05-3.4 s.

    Parameters
    ----------
    p : DistanceProblem
    x : (N+1,) ndarray
        Admissible samples (split times), metres.
    lam : float
        Multiplier ``>= 0``.
    value : float
        ``sum P`` of ``x`` (to measure the gap).
    tol : float
        Target relative gap.
    deadline : Deadline, optional
        Raises ``DeadlineReached`` from inside a DP (no partial DP is a bound).
    K0, K_max : int
        First and largest cells per rate step.

    Returns
    -------
    tuple of (float, int)
        The smallest bound computed (``inf`` when ``lam`` is invalid) and its ``K``; the
        last call's result is kept and returned again for the same arguments (the same
        problem, multiplier, samples, value, tol and grid sizes).
    """
    import hashlib

    key = (p, float(lam), hashlib.sha1(np.ascontiguousarray(x, dtype=float).tobytes()).digest(),
           float(value), float(tol), int(K0), int(K_max))
    if _LONG_CACHE and _LONG_CACHE[0][0] == key:
        return _LONG_CACHE[0][1]
    K = K0
    best, best_K = math.inf, K0
    for _ in range(3):
        b = band_bound(p, lam, x, K, Q=_q_for(p, x, K, down=True, snap=_SNAP), deadline=deadline,
                       snap=_SNAP, skip=True, down=True)
        if b < best:
            best, best_K = b, K
        gap = (best - value) / max(abs(value), 1e-300)
        if not math.isfinite(gap) or gap <= tol or gap > 100.0 * tol or K >= K_max:
            break
        K = min(K_max, 4 * K, max(2 * K, math.ceil(K * math.sqrt(gap / (0.3 * tol)))))
    _LONG_CACHE[:] = [(key, (best, best_K))]
    return best, best_K


def band_search(p: DistanceProblem, x: FloatArray, lam: float, value: float, tol: float,
                deadline: float, K0: int = 8, K_max: int = 512) -> tuple[float, int]:
    """The band bound at ``lam`` with split times from ``x``, refining the grid until the
    relative gap to ``value`` is below ``tol`` or the next grid would pass ``deadline``.

    The second-order cell error falls like ``K^-2``, so the next ``K`` is predicted from
    the last gap. Returns ``(bound, K of the last evaluation)``; every evaluation is a
    valid bound and the smallest is returned.

    Long horizons (``N > 200``): when the first grid misses ``tol`` (by at most 1 %), the
    refinement is the
    two-level tube bound's (:func:`.tube.tube_search`, same relaxation, fine grid only in
    the cells that can still beat ``value``, both rounding directions: on stages that run
    at the full rate, rounding up lets a descent gain a cell per stage, a first-order error
    that refining the band grid only halves per doubling). Its bound is returned when
    smaller, with ``K = -1``.

    Before all that (with numba), :func:`long_horizon_bound` (rounded down, hold runs
    skipped): when it proves ``tol`` it is returned with its ``K``, else it stands as the
    bound to beat. (Long-T at N = 100: gap 5.0e-8 on ``D2 = 1000``, 1.1e-7 with the
    exponential reception, where the other bounds of the policy gave 7.7e-7 in 0.28 s.)
    """
    from optnav.solvers import _deadline

    K = K0
    best = math.inf
    last_gap = math.inf
    stop = Deadline(math.inf)
    stop.at = deadline  # the caller's deadline, a reading of the deadline clock
    if HAVE_NUMBA:
        try:
            best, K_long = long_horizon_bound(p, x, lam, value, tol, stop, K0)
        except _deadline.DeadlineReached:
            return best, K
        if (best - value) / max(abs(value), 1e-300) <= tol:
            return best, K_long
    while True:
        t = _deadline.clock()
        try:
            b = band_bound(p, lam, x, K, Q=_q_for(p, x, K), deadline=stop)
        except _deadline.DeadlineReached:
            return best, K  # every completed evaluation is a bound; inf when none
        best = min(best, b)
        gap = (best - value) / max(abs(value), 1e-300)
        spent = _deadline.clock() - t
        if tol < gap <= 1e-2 and p.N > 200 and math.isinf(last_gap):
            # (a gap above 1 % at r/8 is not the grid's: a duality gap no grid can close)
            from optnav.solvers.continuous.certificate.tube import tube_search

            tb, _detail = tube_search(p, lam, x, value, tol, deadline)
            return (tb, -1) if tb < best else (best, K)
        if gap <= tol or K >= K_max or gap > 0.5 * last_gap:
            return best, K  # met, or the gap is not the grid's (a duality gap)
        last_gap = gap
        K_new = min(K_max, max(2 * K, math.ceil(K * math.sqrt(gap / (0.3 * tol)))))
        if _deadline.clock() + spent * (K_new / K) ** 1.2 > deadline:
            return best, K
        if K_new > 4 * K and gap < 100 * tol:
            K_new = 4 * K
        K = K_new


def _q_for(p: DistanceProblem, x: FloatArray, K: int, cap: float = 3e7,
           down: bool = False, snap: float = 0.0) -> int:
    """The finest split-time quantum ``delta/Q`` whose shared cell tables fit ``cap`` floats
    (grid rounded ``down`` or up; split codes with ``snap`` as :func:`_split_codes`)."""
    M = Grid(p, K, down).M
    Q = 2 ** 20
    while Q > 64:
        q = _split_codes(p, x, Q, snap)
        n_pairs = np.unique(q[:-1] * (Q + 2) + q[1:]).size + 1
        if n_pairs * M <= cap:
            return Q
        Q //= 4
    return Q


def dp_start(p: DistanceProblem, K: int = 2, iterations: int = 30,
             deadline: Deadline | None = None) -> tuple[FloatArray, float]:
    """The grid maximiser of ``L_lam`` within budget at the multiplier found by bisection.

    The risk of the grid maximiser falls as ``lam`` grows; bisection on ``log lam`` brackets
    the budget and the within-budget end is returned with its multiplier. It is a global
    start: every grid profile competes, whatever the shape of ``P`` and ``C``.

    ``deadline`` is checked inside every grid DP (by chunks of stages): once it has passed,
    the within-budget end found so far is returned (unspliced), and ``DeadlineReached`` is
    raised when there is none yet.
    """
    from optnav.solvers._deadline import DeadlineReached
    from optnav.solvers.continuous.reduction import total_risk

    lo, hi = 0.0, 1.0
    x_hi, _ = grid_path(p, hi, K, deadline)
    for _ in range(60):
        if total_risk(p, x_hi) <= p.eps:
            break
        lo, hi = hi, 4.0 * hi
        x_hi, _ = grid_path(p, hi, K, deadline)
    if not total_risk(p, x_hi) <= p.eps:
        return x_hi, hi  # the caller repairs it (as before)
    try:
        for _ in range(iterations):
            mid = 0.5 * (lo + hi) if lo == 0.0 or hi / lo > 4 else math.sqrt(lo * hi)
            xm, _ = grid_path(p, mid, K, deadline)
            if total_risk(p, xm) <= p.eps:
                hi, x_hi = mid, xm
            else:
                lo = mid
            if hi - lo <= 1e-7 * hi:
                break
        x_lo, _ = grid_path(p, lo, K, deadline) if lo > 0.0 else grid_path(p, 0.0, K, deadline)
    except DeadlineReached:
        return x_hi, hi
    return _splice(p, x_lo, x_hi), hi


def _ordered_splice(p: DistanceProblem, first: FloatArray,
                    second: FloatArray) -> FloatArray | None:
    """``first`` up to stage ``j``, then toward ``second`` within the rate bound (never
    below ``D1``), with ``j`` at the budget's crossing found by bisection (the end of the
    range that meets the budget decides the direction); ``None`` when neither end does."""
    from optnav.solvers.continuous.reduction import total_risk

    r = rate_limit(p)

    def spliced(j: int) -> FloatArray:
        y = first.copy()
        for k in range(j + 1, y.size):
            y[k] = max(min(max(second[k], y[k - 1] - r), y[k - 1] + r), p.D1)
        return y

    ok_lo = total_risk(p, spliced(0)) <= p.eps
    ok_hi = total_risk(p, spliced(p.N)) <= p.eps
    if not (ok_lo or ok_hi):
        return None
    if ok_lo and ok_hi:
        a, b = spliced(0), spliced(p.N)
        return a if math.fsum(p.reception(a)) >= math.fsum(p.reception(b)) else b
    good, bad = (0, p.N) if ok_lo else (p.N, 0)  # spliced(good) within budget, (bad) over
    while abs(good - bad) > 1:
        mid = (good + bad) // 2
        if total_risk(p, spliced(mid)) <= p.eps:
            good = mid
        else:
            bad = mid
    return spliced(good)


def _splice(p: DistanceProblem, x_over: FloatArray, x_in: FloatArray) -> FloatArray:
    """Best admissible time splice of the two maximisers bracketing the multiplier's
    breakpoint: ``x_over`` (over budget) up to stage ``j``, then opening at the full rate
    toward ``x_in`` (never above it... capped at ``D2``); ``j`` by bisection on the risk."""
    from optnav.solvers.continuous.reduction import total_risk

    r = rate_limit(p)

    def spliced(j: int) -> FloatArray:
        y = x_over.copy()
        for k in range(j + 1, y.size):
            y[k] = max(min(y[k - 1] + r, max(x_in[k], y[k - 1] - r)), y[k - 1] - r)
            y[k] = max(y[k], p.D1)
        return y

    best, best_v = x_in, math.fsum(p.reception(x_in))
    lo, hi = 0, p.N  # risk grows with j: spliced(0) ~ x_in side, spliced(N) = x_over
    if total_risk(p, spliced(lo)) <= p.eps:
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if total_risk(p, spliced(mid)) <= p.eps:
                lo = mid
            else:
                hi = mid
        y = spliced(lo)
        v = math.fsum(p.reception(y))
        if v > best_v:
            best, best_v = y, v
    # the other order (x_in first, then toward x_over): better when the over-budget
    # maximiser's costly part is best spent at the end (no return from it)
    z = _ordered_splice(p, x_in, x_over)
    if z is not None and math.fsum(p.reception(z)) > best_v:
        best = z
    return best
