"""Phase-structured primal profiles for long stationary horizons.

On a long horizon the optimum of the stationary problem has few phases: a full-rate
approach (or retreat) to a hold level, a hold, possibly a full-rate move to ``D2`` (or from
it) and a hold there. This module searches three such families exactly (every profile is
admissible and its risk is the exact tent risk):

* ``hold``: to level ``a`` at the full rate, then hold; ``a`` by bisection on the budget;
* ``low-high``: to ``a``, hold, from the (fractional) stage ``s`` up to ``D2`` at the full
  rate, hold; for each ``a`` the largest ``s`` within budget by bisection, ``a`` by golden
  section;
* ``high-low``: to ``D2`` (up, or down from a start beyond it), hold, from ``s`` down to
  ``a`` at the full rate, hold.

A profile's value and risk are computed from its few non-constant stretches plus the counts of
its holds, ``O(transition length)`` per profile, so ``N = 1e6`` costs no more than ``N = 1e3``.
These are local, structured guesses: a primal (lower bound), never a certificate.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from optnav._types import FloatArray
from optnav.evaluate import RATE_RTOL
from optnav.problem import DistanceProblem
from optnav.solvers.continuous.reduction import rate_limit, repair, tent_risk

__all__ = ["phase_primal", "phase_profile", "two_level_promising"]

Shape = Callable[[FloatArray], FloatArray]

#: The last few results of :func:`phase_primal`, by (problem, iters): problems are immutable.
_CACHE: dict[tuple[DistanceProblem, int], list[tuple[float, str, FloatArray, float]]] = {}


def _shape(p: DistanceProblem, family: str, a: float, s: float) -> Shape:
    """``x_k`` as a function of the stage index array ``k`` (float), metres."""
    r = rate_limit(p)
    d0, top = p.d0, p.D2

    def to_a(k: FloatArray) -> FloatArray:
        return np.maximum(d0 - r * k, a) if d0 >= a else np.minimum(d0 + r * k, a)

    def to_top(k: FloatArray) -> FloatArray:  # to D2 at the full rate, from either side
        return np.minimum(d0 + r * k, top) if d0 <= top else np.maximum(d0 - r * k, top)

    if family == "hold":
        return to_a
    if family == "low-high":  # (the cap at D2 only once the path is below it: d0 may not be)
        return lambda k: np.minimum(np.maximum(to_a(k), a + r * (k - s)),
                                    np.maximum(to_a(k), top))
    s = max(s, _s_min(p, family))  # from beyond D2 the descent starts once D2 is reached
    return lambda k: np.maximum(np.minimum(to_top(k), top - r * (k - s)), np.minimum(a, top))


def _s_min(p: DistanceProblem, family: str) -> float:
    """The least switch stage of ``family``: a ``high-low`` profile from ``d0`` beyond ``D2``
    cannot start down from ``D2`` before it has reached it."""
    if family == "high-low" and p.d0 > p.D2:
        return min(float(p.N), (p.d0 - p.D2) / rate_limit(p))
    return 0.0


def _knots(p: DistanceProblem, family: str, a: float, s: float) -> FloatArray:
    """Stage indices (sorted, unique, float) such that the profile is constant between two
    consecutive ones that are not adjacent."""
    r = rate_limit(p)
    n_a = math.ceil(abs(p.d0 - a) / r) + 2
    n_top = math.ceil(abs(p.D2 - min(a, p.d0)) / r) + 2
    blocks = [np.arange(0, n_a + n_top + 1)]
    if family != "hold":
        c = math.floor(s)
        blocks.append(np.arange(c - 2, c + n_top + 2))
    blocks.append(np.array([p.N]))
    k = np.unique(np.concatenate(blocks))
    return np.asarray(k[(k >= 0) & (k <= p.N)], dtype=float)


def _stats(p: DistanceProblem, family: str, a: float, s: float) -> tuple[float, float]:
    """``(sum P, tent risk)`` of the profile, exactly, from its knots and hold counts."""
    k = _knots(p, family, a, s)
    x = np.maximum(_shape(p, family, a, s)(k), p.D1)
    gaps = np.diff(k) - 1.0  # holds between two knots (constant profile there)
    value = math.fsum(np.asarray(p.reception(x), float)) + math.fsum(
        gaps * np.asarray(p.reception(x[:-1]), float))
    risk = math.fsum(tent_risk(p, x[:-1], x[1:])) + math.fsum(
        gaps * tent_risk(p, x[:-1], x[:-1]))
    return value, risk


def phase_profile(p: DistanceProblem, family: str, a: float, s: float = 0.0) -> FloatArray:
    """The profile (N+1,) of ``family`` (``"hold"``, ``"low-high"``, ``"high-low"``) with hold
    level ``a`` (metres) and switch stage ``s`` (float), metres."""
    k = np.arange(p.N + 1, dtype=float)
    return np.asarray(np.maximum(_shape(p, family, a, s)(k), p.D1), dtype=float)


def _best_s(p: DistanceProblem, family: str, a: float) -> tuple[float, float] | None:
    """The switch stage keeping the budget with the most time at ``a`` (bisection, 48
    steps: ``N 2^-48`` stages) and its value; ``None`` when no ``s`` in ``[0, N]`` keeps the
    budget."""
    low_first = family == "low-high"
    ok = lambda s: _stats(p, family, a, s)[1] <= p.eps  # noqa: E731
    lo, hi = _s_min(p, family), float(p.N)
    if low_first:  # more time low = more risk: the largest s within budget
        if not ok(lo):
            return None
        if ok(hi):
            return hi, _stats(p, family, a, hi)[0]
        for _ in range(48):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        return lo, _stats(p, family, a, lo)[0]
    if not ok(hi):
        return None
    if ok(lo):
        return lo, _stats(p, family, a, lo)[0]
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi, _stats(p, family, a, hi)[0]


def _hold_level(p: DistanceProblem) -> float | None:
    """The lowest hold level within budget (bisection on ``a``, 80 steps)."""
    ok = lambda a: _stats(p, "hold", a, 0.0)[1] <= p.eps  # noqa: E731
    lo, hi = p.D1, p.D2
    if ok(lo):
        return lo
    if not ok(hi):
        return None
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return hi


def _golden(f: Callable[[float], float], lo: float, hi: float, iters: int) -> float:
    """Maximiser of a unimodal ``f`` on ``[lo, hi]`` (golden section)."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a1, a2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = f(a1), f(a2)
    for _ in range(iters):
        if f1 >= f2:
            hi, a2, f2 = a2, a1, f1
            a1 = hi - g * (hi - lo)
            f1 = f(a1)
        else:
            lo, a1, f1 = a1, a2, f2
            a2 = lo + g * (hi - lo)
            f2 = f(a2)
    return a1 if f1 >= f2 else a2


def two_level_promising(p: DistanceProblem) -> bool:
    """Whether a two-level phase profile (``low-high``, ``high-low``) beats the best hold at
    one of two hold levels, ``D1`` and the hold family's level: a cheap test (about 200 profile
    evaluations, against some 3000 for :func:`phase_primal`) before the full search."""
    a_h = _hold_level(p)
    v_h = _stats(p, "hold", a_h, 0.0)[0] if a_h is not None else -math.inf
    levels = {p.D1} if a_h is None else {p.D1, a_h}
    for family in ("low-high", "high-low"):
        for a in levels:
            best = _best_s(p, family, a)
            if best is not None and best[1] > v_h:
                return True
    return False


def _admissible(p: DistanceProblem, value: float, family: str, x: FloatArray,
                a: float) -> tuple[float, str, FloatArray, float]:
    """The candidate as returned: a guard that it starts at ``d0``, stays at or above ``D1``
    and keeps the rate bound (to the evaluator's tolerance), else ``x`` through
    :func:`~.reduction.repair` with its value recomputed (the budget holds by construction:
    :func:`_best_s`, :func:`_hold_level`)."""
    r = rate_limit(p)
    if (x[0] == p.d0 and float(np.min(x)) >= p.D1
            and float(np.max(np.abs(np.diff(x)))) <= r * (1.0 + RATE_RTOL)):
        return value, family, x, a
    y = repair(p, x)
    return math.fsum(np.asarray(p.reception(y), float)), family, y, a


def phase_primal(p: DistanceProblem, iters: int = 30) -> list[tuple[float, str, FloatArray, float]]:
    """The best profile of each phase family.

    Parameters
    ----------
    p : DistanceProblem
    iters : int
        Golden-section steps over the hold level ``a``.

    Returns
    -------
    list of (value, family, profile (N+1,), a)
        Admissible profiles (within the budget by construction, rate-feasible, ``>= D1``),
        best first; a family without an admissible member is left out.
    """
    key = (p, iters)
    if key in _CACHE:  # the solve's route and the mode-class certificate ask alike
        return [(v, f, x.copy(), a) for v, f, x, a in _CACHE[key]]
    out: list[tuple[float, str, FloatArray, float]] = []
    a_h = _hold_level(p)
    if a_h is not None:
        out.append((_stats(p, "hold", a_h, 0.0)[0], "hold", phase_profile(p, "hold", a_h), a_h))
    upper = a_h if a_h is not None else p.D2
    for family in ("low-high", "high-low"):
        def val(a: float, fam: str = family) -> float:
            r = _best_s(p, fam, a)
            return -math.inf if r is None else r[1]

        a = _golden(val, p.D1, max(p.D1, min(upper, p.D2)), iters)
        best = _best_s(p, family, a)
        if best is not None:
            out.append((best[1], family, phase_profile(p, family, a, best[0]), a))
    out = [_admissible(p, v, f, x, a) for v, f, x, a in out]
    out.sort(key=lambda c: -c[0])
    if len(_CACHE) >= 4:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = [(v, f, x.copy(), a) for v, f, x, a in out]
    return out
