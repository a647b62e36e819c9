"""A primal polish: the Lagrangian dynamic programme in a corridor around a profile.

The phase profiles of :mod:`.phases` are exact members of a few shapes, but the optimum of a
long horizon has arcs that are not (a slow entry into its hold level, a final descent): on
the long-T ``D2 = 1000`` geometry at N = 1e3 the best phase profile is 4.4e-3 below the
certified optimum. Where Newton cannot polish them (the risk's kink at ``D2``, a two-level
Lagrangian), this module does, by exact search in a corridor:

* samples on the rate-aligned lattice ``d0 + j r/K`` (``r = h delta``) within ``width`` metres
  of the profile, at or above ``D1``; consecutive samples at most ``K`` lattice steps apart,
  so every lattice path is rate-admissible;
* for a multiplier ``lam`` the path maximising ``sum P - lam * sum c`` over the corridor, with
  the exact tent risk of lattice points (the apex of two lattice points is a half-lattice
  point: ``c = (2 G(m) - G(a) - G(b))/h`` from one table of the antiderivative);
* a bisection on ``lam`` for the budget, then the splice of the best within-budget path with
  the nearest over-budget one (their convex combinations are admissible; the largest step
  within the budget by bisection), and the corridor re-centred on the result, a few times,
  alternating with a narrow corridor (4 lattice steps) where no stage is pinned.

The corridor keeps the two-level time share away (a path in it cannot move its switch to
``D2`` by more than ``width / r`` stages), so the budget is met by a unique maximiser up to
the lattice. Every returned profile is admissible by construction (the risk is recomputed with
:func:`~optnav.solvers.continuous.reduction.total_risk`); it is a primal only, never a
certificate.
"""

from __future__ import annotations

import math
import time

import numpy as np

from optnav._types import BoolArray, FloatArray
from optnav.problem import DistanceProblem
from optnav.solvers.continuous.certificate.tent_dp import corridor_dp
from optnav.solvers.continuous.reduction import (
    antiderivative,
    rate_limit,
    tent_risk,
    total_risk,
)

__all__ = ["corridor_polish", "transit_stages"]


class _Corridor:
    """The lattice, its tables and one corridor around a profile.

    The lattice ``anchor + j r/K`` holds ``D2`` when the profile reaches it (a hold there is
    then exact), ``D1`` otherwise; ``d0`` need not be on it: stage 1 is scored apart, with
    the exact tent risk from ``d0``."""

    def __init__(self, p: DistanceProblem, x: FloatArray, K: int, width: FloatArray) -> None:
        self.p, self.K = p, K
        r = rate_limit(p)
        self.w = w = r / K
        anchor = p.D2 if float(np.max(x)) >= p.D2 * (1.0 - 1e-12) else p.D1
        j_min = math.ceil((p.D1 - anchor) / w - 1e-9)  # lowest lattice point at or above D1
        j_lo = np.ceil((np.maximum(x - width, p.D1) - anchor) / w - 1e-9).astype(np.int64)
        j_hi = np.floor((x + width - anchor) / w + 1e-9).astype(np.int64)
        # stage 1 within one rate step of d0
        j_lo[1] = max(j_lo[1], math.ceil((p.d0 - r - anchor) / w - 1e-9))
        j_hi[1] = min(j_hi[1], math.floor((p.d0 + r - anchor) / w + 1e-9))
        j_lo = np.maximum(j_lo, j_min)
        if j_lo[1] > j_hi[1]:
            raise ValueError("the corridor holds no lattice point within one rate step of d0")
        j_hi = np.maximum(j_hi, j_lo)
        j_lo[0] = j_hi[0] = j_lo[1]
        self.j0 = int(np.min(j_lo))  # global index g = j - j0
        self.lo, self.hi = j_lo - self.j0, j_hi - self.j0
        M = int(np.max(self.hi)) + 1
        self.base = anchor + self.j0 * w  # lattice point g at base + g w
        self.pts = np.maximum(self.base + w * np.arange(M), p.D1)
        self.Pl = np.asarray(p.reception(self.pts), dtype=float)
        half = np.maximum(self.base + 0.5 * w * np.arange(2 * M + K + 1), p.D1)
        self.Gh = np.asarray(antiderivative(p, half), dtype=float)
        g1 = np.arange(self.lo[1], self.hi[1] + 1)
        x1 = self.pts[g1]
        ok = np.abs(x1 - p.d0) <= r
        self.first_g = g1[ok]
        d0 = np.full(self.first_g.size, p.d0)
        self.first_P = float(p.reception(np.array([p.d0]))[0]) + self.Pl[self.first_g]
        self.first_c = np.asarray(tent_risk(p, d0, self.pts[self.first_g]), dtype=float)
        if self.first_g.size == 0:
            raise ValueError("the corridor holds no lattice point within one rate step of d0")
        self.back = np.zeros((p.N + 1, int(np.max(self.hi - self.lo)) + 1), dtype=np.int8)
        self.V = np.full(M, -np.inf)
        self.W = np.full(M, -np.inf)

    def path(self, lam: float) -> FloatArray:
        """The corridor path maximising ``L_lam`` (N+1,), metres."""
        self.V[self.first_g] = self.first_P - lam * self.first_c
        g = corridor_dp(self.Pl, self.Gh, self.lo, self.hi, self.K, float(lam), self.p.h,
                         self.back, self.V, self.W)
        if self.p.N == 1:
            g = int(self.first_g[np.argmax(self.first_P - lam * self.first_c)])
            self.V[:] = -np.inf
        idx = np.empty(self.p.N + 1, dtype=np.int64)
        for k in range(self.p.N, 1, -1):
            idx[k] = g
            g += int(self.back[k, g - self.lo[k]])
        idx[1] = idx[0] = g
        x = self.pts[idx].copy()
        x[0] = self.p.d0
        return x


def _splice(p: DistanceProblem, x_in: FloatArray, x_out: FloatArray) -> FloatArray:
    """The point of the segment from ``x_in`` (within budget) toward ``x_out`` farthest from
    ``x_in`` within the budget (bisection, 50 steps); ``x_in`` if none."""
    lo, hi = 0.0, 1.0
    for _ in range(50):
        t = 0.5 * (lo + hi)
        if total_risk(p, x_in + t * (x_out - x_in)) <= p.eps:
            lo = t
        else:
            hi = t
    return x_in + lo * (x_out - x_in)


def _search(p: DistanceProblem, c: _Corridor, lam0: float, deadline: float,
            steps: int) -> tuple[FloatArray | None, float]:
    """Bisection on ``log lam`` for the budget in corridor ``c``; the best admissible
    profile found (spliced) and its value (``None, -inf`` when none met the budget)."""
    def risk_of(lam: float) -> tuple[FloatArray, float]:
        x = c.path(lam)
        return x, total_risk(p, x)

    lam = max(lam0, 1e-12)
    x, r = risk_of(lam)
    lo: tuple[float, FloatArray] | None = None  # over budget (lam too small)
    hi: tuple[float, FloatArray] | None = None  # within budget
    if r > p.eps:
        lo = (lam, x)
    else:
        hi = (lam, x)
    n = 0
    while (lo is None or hi is None) and n < 40 and time.perf_counter() < deadline:
        lam = lam * 2.0 if hi is None else lam / 2.0
        x, r = risk_of(lam)
        if r > p.eps:
            lo = (lam, x)
        else:
            hi = (lam, x)
        n += 1
    if hi is None:
        return None, -math.inf
    if lo is not None:
        for _ in range(steps):
            if time.perf_counter() > deadline or hi[0] / lo[0] < 1.0 + 1e-9:
                break
            mid = math.sqrt(lo[0] * hi[0])
            x, r = risk_of(mid)
            if r > p.eps:
                lo = (mid, x)
            else:
                hi = (mid, x)
    best = hi[1] if lo is None else _splice(p, hi[1], lo[1])
    if total_risk(p, best) > p.eps:  # rounding at the budget: keep the lattice path
        best = hi[1]
    return best, math.fsum(np.asarray(p.reception(best), dtype=float))


def transit_stages(p: DistanceProblem, x: FloatArray) -> BoolArray:
    """Stages (N+1,) of the full-rate moves after the first hold: a two-level profile's move
    between its levels, whose timing the Lagrangian leaves free (value and risk are both
    linear in it), so the corridor pins it."""
    r = rate_limit(p)
    full = np.abs(np.diff(x)) >= r * (1.0 - 1e-9)
    first = int(np.argmin(full)) if not full.all() else full.size  # the initial approach ends
    moving = np.zeros(x.size, dtype=bool)
    moving[1:] |= full
    moving[:-1] |= full
    moving[: first + 1] = False
    return moving


def corridor_polish(p: DistanceProblem, x: FloatArray, lam: float | None = None, *, K: int = 16,
                    width: float | None = None, pinned: BoolArray | None = None,
                    rounds: int = 8, steps: int = 14,
                    deadline: float = math.inf) -> tuple[FloatArray, float]:
    """Polish an admissible profile by exact Lagrangian search in a corridor around it.

    Parameters
    ----------
    p : DistanceProblem
    x : (N+1,) ndarray
        An admissible profile, metres (the corridor's centre in the first round).
    lam : float, optional
        A multiplier guess (units of ``P`` per unit of risk, ``> 0``); default:
        :func:`.switch.multiplier_guess` of ``x`` (value over risk of holding at its lowest
        sample instead of at ``D2``).
    K : int
        Lattice points per rate step ``r = h delta`` (1..127).
    width : float, optional
        Half-width of the corridor, metres (default ``5 r``).
    pinned : (N+1,) bool ndarray, optional
        Stages whose corridor is one lattice step wide (default :func:`transit_stages` of
        ``x``): a two-level profile's move between its levels keeps its timing.
    rounds : int
        Rounds at most (each: the wide corridor with the pinned stages, then a narrow one, 4
        lattice steps, with every stage free: it shifts the move between the levels by a
        fraction of a stage and reshapes its ends), stopping when a round gains nothing.
    steps : int
        Bisection steps on the multiplier per round.
    deadline : float
        ``time.perf_counter()`` value checked between programmes.

    Returns
    -------
    x : (N+1,) ndarray
        The best admissible profile found (``x`` itself when nothing better), metres.
    value : float
        Its ``sum P``.
    """
    if not 1 <= K <= 127:
        raise ValueError(f"K must be in 1..127, got {K}")
    if lam is None:
        from optnav.solvers.continuous.certificate.switch import multiplier_guess

        lam = multiplier_guess(p, np.asarray(x, dtype=float))
    best_x = np.asarray(x, dtype=float)
    best_v = math.fsum(np.asarray(p.reception(best_x), dtype=float))
    r = rate_limit(p)
    half = 5.0 * r if width is None else float(width)
    pin = transit_stages(p, best_x) if pinned is None else np.asarray(pinned, dtype=bool)
    wide = np.where(pin, 1.01 * r / K, half)
    narrow = np.full(p.N + 1, 4.01 * r / K)  # everything free, within 4 lattice steps
    for _ in range(rounds):
        before = best_v
        for widths in (wide, narrow):
            if time.perf_counter() > deadline:
                return best_x, best_v
            try:
                corridor = _Corridor(p, best_x, K, widths)
            except ValueError:  # no lattice path leaves d0 inside the corridor
                continue
            xc, vc = _search(p, corridor, lam, deadline, steps)
            if xc is not None and vc > best_v:
                best_x, best_v = xc, vc
        if best_v <= before:
            break
    return best_x, best_v
