"""Lagrangian dual bound at the dual-optimal multiplier, with a spliced and polished primal.

Relaxing the budget with a multiplier ``lam >= 0`` gives the dual function

    g(lam) = lam * eps + max_x [ sum_k P(x_k) - lam * sum_k c(x_k, x_{k+1}) ]  >=  OPT,

convex in ``lam``, with subgradient ``eps - risk(x_lam)`` (``x_lam`` a maximiser). The risk
of the maximiser falls as ``lam`` grows, so bisection on the budget finds the multiplier
``lam*`` where it crosses ``eps``: the minimiser of ``g``. This module

1. brackets ``lam*`` with the exact grid maximiser of the Lagrangian
   (:func:`~optnav.solvers.continuous.certificate.band.grid_path`, a band DP linear in the
   grid size per stage), bisecting on ``log lam`` (one DP per step, the deadline checked
   between steps);
2. bounds ``g`` rigorously with the two-level split-tent band bound
   (:func:`~optnav.solvers.continuous.certificate.band.band_search`: grid rounding with
   second-order cell corrections from the models' derivative bounds, the budget's
   multiplier, floating-point margins), taking the split times from the Lagrangian
   maximisers and from the polished primal (the relaxation is tight where the split times
   are the maximiser's apex times);
3. builds a primal by splicing the two maximisers that bracket the breakpoint (the
   over-budget one up to a stage ``j``, then the within-budget one, joined within the rate
   bound; ``j`` by bisection on the exact risk), in both orders, and polishes the best
   splice with the barrier Newton solver of the reduced problem.

What it can and cannot prove: ``min_lam g(lam)`` is the concave hull of the value as a
function of the budget. When the two Lagrangian maximisers at ``lam*`` are far apart (on the
paper's models with ``D2`` in reach: one stays near ``D1``, the other at ``D2``) every path
between them pays a transition of ``(D2 - D1)/(h*delta)`` stages whatever ``N``, so the
duality gap is a constant (about that transition's Lagrangian loss), i.e. ``O(1/N)``
relative, not the O(one stage) a separable problem would have. Such instances stay
``bracketed`` here; the gap reported is then the true duality gap plus the grid's share.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from optnav._types import FloatArray
from optnav.errors import SolverError
from optnav.problem import DistanceProblem
from optnav.solvers.continuous.certificate.band import grid_path
from optnav.solvers.continuous.certificate.bound import Bound
from optnav.solvers.continuous.certificate.tube import tube_bound, tube_search
from optnav.solvers.continuous.reduction import rate_limit, repair, total_risk

__all__ = ["PHASE_MIN_N", "PHASE_MIN_SECONDS", "DualPoint", "LagrangeResult",
           "lagrange_certify", "multiplier_search", "splice"]

#: Horizons from which the phase profiles (:mod:`.phases`) join the primal candidates, and the
#: time that must be left before the deadline (their search takes about 2-5 s whatever N
#: and does not check the deadline).
PHASE_MIN_N = 1000
PHASE_MIN_SECONDS = 30.0


@dataclasses.dataclass(frozen=True)
class DualPoint:
    """One end of the multiplier bracket: a grid maximiser of the Lagrangian.

    Attributes
    ----------
    lam : float
        Multiplier, units of ``P`` per unit of risk.
    x : (N+1,) ndarray
        The grid maximiser of ``L_lam``, metres.
    risk : float
        Its exact tent risk.
    lagrangian : float
        ``max L_lam`` over grid profiles (a lower estimate of the continuous maximum).
    """

    lam: float
    x: FloatArray
    risk: float
    lagrangian: float


@dataclasses.dataclass(frozen=True)
class LagrangeResult:
    """Outcome of :func:`lagrange_certify`.

    Attributes
    ----------
    bound : Bound
        The smallest rigorous bound found (method ``"lagrange"``).
    x : (N+1,) ndarray
        The best admissible profile seen (the given one unless beaten), metres.
    value : float
        ``sum P`` of ``x``.
    primal : str
        How ``x`` was obtained (``""``: the given profile).
    dps : int
        Grid Lagrangian DPs run by the multiplier search.
    duality_gap : float
        When the grid dual at the bracketed multiplier lies more than ``100 * tol`` above the
        best primal: that lower estimate of the relative gap every Lagrangian bound leaves
        (no refinement closes it); ``nan`` otherwise.
    """

    bound: Bound
    x: FloatArray
    value: float
    primal: str
    dps: int
    duality_gap: float = math.nan


def _point(p: DistanceProblem, lam: float, K: int) -> DualPoint:
    """The grid maximiser of ``L_lam`` with its exact risk."""
    x, lv = grid_path(p, lam, K)
    return DualPoint(lam=lam, x=x, risk=total_risk(p, x), lagrangian=lv)


def multiplier_search(p: DistanceProblem, *, lam0: float = math.nan, K: int = 1,
                      rtol: float = 1e-6, deadline: float = math.inf,
                      max_dps: int = 80) -> tuple[DualPoint | None, DualPoint | None, int]:
    """Bracket the multiplier where the grid maximiser's risk crosses the budget.

    Parameters
    ----------
    p : DistanceProblem
    lam0 : float
        First guess (the local solver's multiplier); ``nan``: start from 1.
    K : int
        Grid cells per rate step ``h*delta`` of the maximisation.
    rtol : float
        Stop when ``hi/lo - 1 <= rtol``.
    deadline : float
        ``time.perf_counter()`` value checked between DPs.
    max_dps : int
        DPs at most.

    Returns
    -------
    over, within : DualPoint or None
        The maximisers at the bracket's ends: ``over.risk > eps`` (``None`` when even
        ``lam = 0`` meets the budget), ``within.risk <= eps`` (``None`` when no multiplier
        tried met it).
    dps : int
        DPs run.
    """
    lam = lam0 if math.isfinite(lam0) and lam0 > 0.0 else 1.0
    pt = _point(p, lam, K)
    dps = 1
    over: DualPoint | None = None
    within: DualPoint | None = None
    step = 1.05 if math.isfinite(lam0) and lam0 > 0.0 else 4.0
    while dps < max_dps and time.perf_counter() <= deadline:  # bracket
        if pt.risk > p.eps:
            over = pt
            if within is not None:
                break
            pt = _point(p, pt.lam * step, K)
        else:
            within = pt
            if over is not None:
                break
            if pt.lam < 1e-12:
                zero = _point(p, 0.0, K)
                dps += 1
                if zero.risk <= p.eps:
                    return None, zero, dps
                over = zero
                break
            pt = _point(p, pt.lam / step, K)
        dps += 1
        step = min(step * step, 1e3)
    while (over is not None and within is not None and dps < max_dps
           and within.lam - over.lam > rtol * within.lam and time.perf_counter() <= deadline):
        lo, hi = over.lam, within.lam
        mid = 0.5 * (lo + hi) if lo <= 0.0 or hi / lo > 4.0 else math.sqrt(lo * hi)
        pt = _point(p, mid, K)
        dps += 1
        if pt.risk > p.eps:
            over = pt
        else:
            within = pt
    return over, within, dps


def splice(p: DistanceProblem, first: FloatArray, second: FloatArray, *,
           deadline: float = math.inf) -> FloatArray | None:
    """Best admissible splice: ``first`` up to stage ``j``, then toward ``second`` at most
    at the full rate (never below ``D1``), ``j`` the largest stage keeping the budget.

    Parameters
    ----------
    p : DistanceProblem
    first, second : (N+1,) ndarray
        Rate-feasible samples, metres (``first[0] = second[0] = d0``).
    deadline : float, optional
        ``time.perf_counter()`` value: the bisection stops there with the splice it has
        (within budget); each step is one O(N) pass.

    Returns
    -------
    (N+1,) ndarray or None
        Admissible samples, metres; ``None`` when no splice meets the budget. The risk is not
        monotone in ``j`` in general: the bisection finds a within-budget ``j`` whose
        successor is over budget, not necessarily the best one.
    """
    r = rate_limit(p)

    def spliced(j: int) -> FloatArray:
        y = first.copy()
        for k in range(j + 1, y.size):
            y[k] = min(max(second[k], y[k - 1] - r, p.D1), y[k - 1] + r)
        return y

    lo, hi = 0, p.N
    if total_risk(p, spliced(lo)) > p.eps:
        return None
    if total_risk(p, spliced(hi)) <= p.eps:
        return spliced(hi)
    while hi - lo > 1 and time.perf_counter() <= deadline:
        mid = (lo + hi) // 2
        if total_risk(p, spliced(mid)) <= p.eps:
            lo = mid
        else:
            hi = mid
    return spliced(lo)


def _polish(p: DistanceProblem, x0: FloatArray | None, lam0: float,
            deadline: float) -> tuple[FloatArray | None, float]:
    """Newton on the reduced problem from ``x0``; ``(repaired samples, multiplier)`` or
    ``(None, nan)`` when it fails."""
    from optnav.solvers.continuous.backends.newton import solve_budget

    try:
        res = solve_budget(p, start=x0, lam0=lam0, tol=1e-10, max_lam_steps=200,
                           deadline=deadline)
    except SolverError:
        return None, math.nan
    return repair(p, np.asarray(res.x, dtype=float)), float(res.lam)


def _primal(p: DistanceProblem, x: FloatArray, value: float, over: DualPoint | None,
            within: DualPoint, deadline: float, t0: float,
            polish: bool = True, phases: bool = False) -> tuple[FloatArray, float, str, float]:
    """Best of the given profile, the splices, and the polished best splice (Newton until
    ``deadline`` or twice the time since ``t0``, a ``perf_counter`` value).

    Returns ``(x, value, note, lam)``, ``lam`` the polished multiplier (``nan``: none)."""
    cands: list[tuple[float, str, FloatArray]] = [(value, "", x)]
    w = repair(p, within.x)
    cands.append((math.fsum(p.reception(w)), "Lagrangian maximiser within budget", w))
    if phases and p.N >= PHASE_MIN_N and deadline - time.perf_counter() > PHASE_MIN_SECONDS:
        # long stationary horizons: the best phase profile (approach, hold, move to or
        # from D2, hold); exact and admissible, O(transition) per trial whatever N
        from optnav.solvers.continuous.certificate.phases import phase_primal

        for v, family, x_ph, _a in phase_primal(p, iters=30)[:1]:
            cands.append((v, f"phase profile ({family})", x_ph))
    if over is not None:
        for a, b, name in ((over.x, within.x, "over->within"), (within.x, over.x,
                                                               "within->over")):
            if time.perf_counter() > deadline:
                break
            y = splice(p, a, b, deadline=deadline)
            if y is not None:
                y = repair(p, y)
                cands.append((math.fsum(p.reception(y)), f"splice {name}", y))
    v0, note, x0 = max(cands, key=lambda c: c[0])
    lam_pol = math.nan
    starts: tuple[tuple[FloatArray | None, str], ...] = ((x0, f"{note or 'given profile'}, "
                                                          "Newton-polished"),
                                                      (None, "Newton from its own start"))
    # Newton gets a bounded share of time: twice what the multiplier search took
    budget = min(deadline, time.perf_counter() + max(1.0, 2.0 * (time.perf_counter() - t0)))
    for start, label in starts if polish else ():  # the second only when the first fails
        if time.perf_counter() >= budget:
            break
        xp, lam_pol = _polish(p, start, within.lam, budget)
        if xp is not None:
            vp = math.fsum(p.reception(xp))
            if vp > v0:
                v0, note, x0 = vp, label, xp
            break
    return x0, v0, note, lam_pol


def lagrange_certify(p: DistanceProblem, x: FloatArray, value: float, *, tol: float,
                     lam: float = math.nan, deadline: float = math.inf,
                     K_search: int = 1, phases: bool = False,
                     known_bound: float = math.inf) -> LagrangeResult:
    """Lagrangian dual bound at the dual-optimal multiplier, and the best primal met on the way.

    Parameters
    ----------
    p : DistanceProblem
    x : (N+1,) ndarray
        An admissible profile (repaired), metres.
    value : float
        Its ``sum P``.
    tol : float
        Target relative gap; the fine grid of the tube bound
        (:func:`~optnav.solvers.continuous.certificate.tube.tube_search`) is refined until it
        is met (or it stops falling, or the next grid would pass ``deadline``).
    lam : float
        A multiplier guess (the local solver's), ``nan`` if none.
    deadline : float
        ``time.perf_counter()`` value checked between DPs; every bound computed so far stays
        valid when it stops early.
    K_search : int
        Grid cells per rate step of the multiplier search.
    phases : bool
        Also try the best phase profile (:func:`.phases.phase_primal`) as a primal when
        ``N >= PHASE_MIN_N`` and more than ``PHASE_MIN_SECONDS`` are left (exp-reception,
        N = 1e4: 5098.0488 instead of the splice's 5097.9348; about 2-5 s more).
    known_bound : float
        A rigorous bound the caller already holds (``inf``: none). When a duality gap above
        ``100 * tol`` is detected and this is finite, the single coarse tube pass is skipped
        (on the step risk at N = 1e3 it took 1.75 s and was above the band bound): the bound
        is then ``inf`` and ``duality_gap`` says why.

    Returns
    -------
    LagrangeResult
        ``bound.value`` is ``inf`` when no multiplier was bracketed before the deadline.
    """
    t0 = time.perf_counter()
    over, within, dps = multiplier_search(p, lam0=lam, K=K_search, deadline=deadline)
    if within is None:
        return LagrangeResult(Bound(math.inf, "lagrange", math.nan, "no multiplier bracketed"),
                              x, value, "", dps)
    xb, vb, note, lam_pol = _primal(p, x, value, over, within, deadline, t0, phases=phases)
    # min over lam of the grid dual is a lower estimate of min g: far above the primal, the
    # duality gap is real and no grid refinement can close it (one coarse bound then)
    grid_dual = within.lagrangian + within.lam * p.eps
    if over is not None:
        grid_dual -= (within.lam - over.lam) * abs(p.eps - over.risk)
    hopeless = (grid_dual - vb) / max(abs(vb), 1e-300) > 100.0 * tol
    gap_note = (grid_dual - vb) / max(abs(vb), 1e-300) if hopeless else math.nan
    if hopeless and math.isfinite(known_bound):
        detail = (f"duality gap >= {gap_note:.2e}; tube pass skipped (a bound "
                  f"{known_bound:.10g} is known); lam bracket [{over.lam if over else 0.0:.9g}, "
                  f"{within.lam:.9g}] by {dps} grid DPs (r/{K_search})")
        return LagrangeResult(Bound(math.inf, "lagrange", within.lam, detail), xb, vb, note,
                              dps, gap_note)
    if not math.isfinite(lam_pol) and not hopeless and time.perf_counter() < deadline:
        # no polish: the grid's turnpike levels limit the splice (second order in the
        # spacing, all stages at once); bracket again on a grid four times finer
        o2, w2, d2 = multiplier_search(p, lam0=within.lam, K=4 * K_search, rtol=1e-9,
                                       deadline=deadline)
        dps += d2
        if w2 is not None:
            x2, v2, note2, _ = _primal(p, xb, vb, o2, w2, deadline, t0, polish=False)
            if v2 > vb:
                xb, vb, note = x2, v2, f"{note2} (grid r/{4 * K_search})"
    best, best_lam, best_K = math.inf, math.nan, ""
    trials: list[tuple[float, FloatArray]] = []
    if math.isfinite(lam_pol) and lam_pol >= 0.0:
        trials.append((lam_pol, xb))
    trials.append((within.lam, within.x))
    if over is not None:
        trials.append((over.lam, over.x))
        trials.append((within.lam, xb))
    if hopeless:  # the dual-optimal multiplier (Newton's, when cut short, may be far off)
        trials = [(within.lam, xb)]
    for lam_t, x_split in trials:
        if best < math.inf and time.perf_counter() > deadline:
            break
        if hopeless:  # one modest fine grid (no refinement can close a duality gap)
            b, d = tube_bound(p, lam_t, x_split, vb * (1.0 + tol), m=4, max_cells=5e7,
                              deadline=deadline)
        else:
            b, d = tube_search(p, lam_t, x_split, vb, tol, deadline)
        if b < best:
            best, best_lam, best_K = b, lam_t, d
        if (best - vb) / max(abs(vb), 1e-300) <= tol:
            break
    detail = (f"{'duality gap >= ' + format((grid_dual - vb) / vb, '.2e') + '; ' if hopeless else ''}"
              f"lam bracket [{over.lam if over else 0.0:.9g}, {within.lam:.9g}] by {dps} grid "
              f"DPs (r/{K_search}); tube bound {best_K}")
    return LagrangeResult(Bound(best, "lagrange", best_lam, detail), xb, vb, note, dps,
                          gap_note)
