"""The certificate policy: which upper bounds are tried, in which order, and when.

Every bound is rigorous on its own (:mod:`.tangent`, :mod:`.grid`, :mod:`.lattice`); the
policy only decides which are worth their cost. In order, each only while the relative gap
``(bound - value)/value`` still exceeds ``tol``:

1. the split-tent tangent bound at the local solver's multiplier (any N, cheap), then the
   band DP bound (:mod:`.band`, split times from the profile, grid refined until ``tol``);
2. N > 200: the Lagrangian bound of :mod:`.lagrange` at the dual-optimal multiplier (long
   horizons); then the Lagrangian grid bound, minimised over the multiplier (N <= 2000),
   unless the Lagrangian step found a duality gap above ``100 * tol`` (then no Lagrangian
   bound can close it: both its tube pass and the grid bound are skipped, the best bound
   found so far stands; the step risk at N = 1e3 spent 3 s in them for nothing);
   N > 200 with ``D2`` in reach: when the profile holds at ``D2`` and comes within 5 % of
   ``D2 - D1`` of ``D1`` (a two-level profile, the phase route of the solver) the band DP and
   Lagrangian steps are skipped, and then, or
   after the Lagrangian step found a duality gap, the mode-class bound of :mod:`.switch`
   with the phase primal of :mod:`.phases` runs (the Lagrangian dual time-shares a hold near
   ``D1`` and one at ``D2``; 10-20 s of CPU from N = 1e3 to 1e6);
3. with numba and N <= 200: the best admissible lattice path (it replaces the local answer
   when better), then the budget-lattice bound minimised over the multiplier;
4. without the lattice (N <= 200): the coarser budget grid.

With ``exhaustive=True`` costlier bounds follow when the gap still exceeds ``tol``:

5. N > 200: the mode-class bound, where step 2 did not run it;
6. N <= 200: the jump-class bound of :mod:`.jump` (windows crossing ``D2``, where the risk
   jumps; up to about a minute on a 50-sample window).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from optnav._types import FloatArray
from optnav.problem import DistanceProblem
from optnav.solvers.continuous.certificate.band import HAVE_NUMBA as HAVE_BAND
from optnav.solvers.continuous.certificate.band import band_search
from optnav.solvers.continuous.certificate.bound import Bound
from optnav.solvers.continuous.certificate.grid import budget_grid_bound, grid_bound
from optnav.solvers.continuous.certificate.jump import decline_reason, jump_certify
from optnav.solvers.continuous.certificate.lagrange import lagrange_certify
from optnav.solvers.continuous.certificate.lattice import HAVE_NUMBA, lattice_budget
from optnav.solvers.continuous.certificate.switch import switch_certify
from optnav.solvers.continuous.certificate.tangent import split_tangent_bound
from optnav.solvers.continuous.reduction import rate_limit, repair

__all__ = ["Certificate", "certify"]


@dataclasses.dataclass(frozen=True)
class Certificate:
    """The bounds tried on one admissible profile, and the profile they certify.

    Attributes
    ----------
    bounds : tuple of Bound
        Every bound computed, in the order tried (``inf`` values: the method declined).
    x : (N+1,) ndarray
        Samples certified, metres: the given profile, or a better admissible lattice path.
    value : float
        ``sum P`` of ``x``.
    primal : str
        How ``x`` was improved (``""`` when it is the given profile).
    """

    bounds: tuple[Bound, ...]
    x: FloatArray
    value: float
    primal: str = ""

    @property
    def upper_bound(self) -> float:
        """The smallest finite bound, never below ``value``; ``nan`` when none applied."""
        finite = [b.value for b in self.bounds if math.isfinite(b.value)]
        return max(min(finite), self.value) if finite else math.nan


def _gap(bound: float, value: float) -> float:
    """Relative gap of ``bound`` above ``value``."""
    return (bound - value) / max(abs(value), 1e-300)


def certify(problem: DistanceProblem, x: FloatArray, lam: float, *, tol: float,
            deadline: float = math.inf, exhaustive: bool = False) -> Certificate:
    """Bound the continuous optimum above, trying the bounds in the policy's order.

    Parameters
    ----------
    problem : DistanceProblem
    x : (N+1,) ndarray
        Samples of an admissible profile (repaired), metres.
    lam : float
        The local solver's multiplier of the budget (``>= 0``), units of ``P`` per unit of
        risk; ``nan`` when it has none (then only the multiplier-free steps run).
    tol : float
        Target relative gap: no further bound is tried once it is met.
    deadline : float
        ``time.perf_counter()`` value after which no further bound is started (the cheap
        split-tangent bound always runs), the band DP stops between chunks of stages and
        the multiplier searches stop early (every value they have evaluated is still a valid
        bound). A single lattice or grid programme already running is not interrupted
        (N <= 2000 only, a fraction of a second each).

    Returns
    -------
    Certificate
    """
    p = problem
    N = p.N
    bounds: list[Bound] = []
    value = math.fsum(p.reception(x))
    primal = ""

    def live() -> bool:  # past the deadline only the cheap tangent bound is computed
        return time.perf_counter() <= deadline

    # a long horizon whose profile holds near D1 and at D2 (the mode-class bound's regions):
    # the Lagrangian dual time-shares the two levels at no cost
    two_level = (N > 200 and HAVE_BAND and float(np.max(x)) >= p.D2 * (1.0 - 1e-9)
                 and float(np.min(x)) <= p.D1 + 0.05 * (p.D2 - p.D1))
    if math.isfinite(lam):
        bounds.append(split_tangent_bound(p, x, lam))
        best = min(b.value for b in bounds)
        if _gap(best, value) > tol and HAVE_BAND and lam >= 0.0 and not two_level and live():
            band, K = band_search(p, x, lam, value, tol, deadline)
            bounds.append(Bound(band, "band-dp", lam, f"K={K}"))
            best = min(best, band)
    best = min((b.value for b in bounds), default=math.inf)
    duality_gap = False
    if _gap(best, value) > tol and N > 200 and HAVE_BAND and live():
        if not two_level:
            lg = lagrange_certify(p, x, value, tol=tol, lam=lam, deadline=deadline,
                                  known_bound=best)
            bounds.append(lg.bound)
            if lg.value > value:
                x, value, primal = lg.x, lg.value, lg.primal
            best = min(best, lg.bound.value)
            # a duality gap above 100 tol: the grid bound (a Lagrangian bound too) cannot
            # close it
            duality_gap = math.isfinite(lg.duality_gap)
        if (two_level or duality_gap) and p.d0 + p.h * p.T >= p.D2 \
                and _gap(best, value) > tol and live():
            x, value, primal, extra = _switch(p, x, value, primal, tol, deadline)
            bounds.extend(extra)
            best = min(b.value for b in bounds)
            duality_gap = True
    if (math.isfinite(lam) and _gap(best, value) > tol and N <= 2000 and not duality_gap
            and live()):
        bounds.append(_grid_search(p, lam, deadline))
        best = min(best, bounds[-1].value)
    if _gap(best, value) > tol and N <= 200 and HAVE_NUMBA and live():
        xl, vl, how = _lattice_primal(p, deadline)
        if xl is not None and vl > value:
            x, value = xl, vl
            primal = f"budget-lattice path{how} {vl:.10g}"
        lams = [b.lam for b in bounds if math.isfinite(b.lam) and math.isfinite(b.value)]
        bounds.append(_lattice_search(p, lam, value, deadline, lam_max=max(lams, default=0.0)))
        best = min(b.value for b in bounds)
    lattice_ran = any(b.method == "budget-lattice" and math.isfinite(b.value) for b in bounds)
    if _gap(best, value) > tol and N <= 200 and not lattice_ran and live():
        side = min(400, int(math.sqrt(2e7 / N / 5.0)))  # cells * buckets * N ~ 2e7 at most
        bounds.append(budget_grid_bound(p, cells=max(50, side), buckets=max(250, 5 * side)))
    if exhaustive:
        best = min((b.value for b in bounds), default=math.inf)
        ran = any(b.method == "switch" for b in bounds)
        x, value, primal, extra = _exhaustive(p, x, value, primal, best, tol, deadline, ran)
        bounds.extend(extra)
    return Certificate(bounds=tuple(bounds), x=x, value=value, primal=primal)


def _exhaustive(p: DistanceProblem, x: FloatArray, value: float, primal: str, best: float,
                tol: float, deadline: float,
                ran_switch: bool = False) -> tuple[FloatArray, float, str, list[Bound]]:
    """Steps 5 and 6 of the policy: the mode-class bound (N > 200, with its phase primal) or
    the jump-class bound (N <= 200, with its polished primal), while the gap exceeds ``tol``
    and the deadline has not passed; returns the (possibly better) profile and the bounds."""
    if _gap(best, value) <= tol or time.perf_counter() > deadline:
        return x, value, primal, []
    if p.N > 200:
        if not HAVE_BAND or ran_switch:
            return x, value, primal, []
        return _switch(p, x, value, primal, tol, deadline)
    if decline_reason(p) or not HAVE_NUMBA:
        return x, value, primal, []
    left = deadline - time.perf_counter() if math.isfinite(deadline) else 3600.0
    jc = jump_certify(p, [x], tol=tol, time_limit=max(0.0, left))
    if jc.x is not None and jc.value > value:
        x, value, primal = repair(p, jc.x), math.fsum(p.reception(repair(p, jc.x))), \
            "jump-class polish"
    return x, value, primal, [Bound(jc.bound, "jump-class", math.nan, jc.detail)]


def _switch(p: DistanceProblem, x: FloatArray, value: float, primal: str, tol: float,
            deadline: float) -> tuple[FloatArray, float, str, list[Bound]]:
    """The mode-class bound of :mod:`.switch` with its phase primal; returns the (possibly
    better) profile, its value, how it was found and the bound."""
    sw = switch_certify(p, x, value, tol=tol, deadline=deadline)
    if sw.value > value:
        x, value, primal = sw.x, sw.value, sw.primal or "phase profile"
    bounds = [sw.bound]
    # a profile that stays well above D1: its two maximisers are "the profile's own depth"
    # and D2, so the low region is put just below that depth (any regions give a valid
    # bound; paper models, N = 259, minimum 33 m of [5, 137]: gap 3.9e-2 -> 6.6e-4)
    f = (float(np.min(x)) - p.D1) / (p.D2 - p.D1)
    if f > 0.05 and _gap(min(b.value for b in bounds), value) > tol:
        for low in (f + 0.01, f + 0.035, f + 0.07):
            if not low < 0.99 or time.perf_counter() > deadline:
                break
            extra = switch_certify(p, x, value, tol=tol, low=low, deadline=deadline).bound
            bounds.append(extra)
            if _gap(extra.value, value) <= tol:
                break
    return x, value, primal, bounds


def _lattice_primal(p: DistanceProblem,
                    deadline: float = math.inf) -> tuple[FloatArray | None, float, str]:
    """The best admissible lattice path, repaired, polished in a corridor around it when
    that is better, with its ``sum P`` and a note (``None, -inf, ""``: none).

    The lattice is coarse (the budget in risk units), but its path is a global search: it
    may lie in a better basin than the local answer (a table risk at N = 100: the path
    retreats first where the local answer dips first; 2.1881 as it is, 2.2515 polished,
    against the local answer's 2.2447)."""
    N = p.N
    Kp = max(2, min(8, int(400 / N)))
    Bp = int(min(2000, 3e7 / (N * (2 * N * Kp + 3))))  # parent table <= 30 MB
    _, xl = lattice_budget(p, Kp, max(Bp, 50), primal=True)
    if xl is None:
        return None, -math.inf, ""
    xl = repair(p, xl)
    vl = math.fsum(p.reception(xl))
    if not HAVE_BAND or time.perf_counter() > deadline:
        return xl, vl, ""
    from optnav.solvers.continuous.certificate.corridor import corridor_polish

    xc, _ = corridor_polish(p, xl, deadline=deadline)
    xc = repair(p, xc)
    vc = math.fsum(p.reception(xc))
    return (xc, vc, " polished in a corridor") if vc > vl else (xl, vl, "")


def _grid_search(p: DistanceProblem, lam: float, deadline: float) -> Bound:
    """Grid bound at the best multiplier: a coarse golden-section search on log(lam) around the
    solver's multiplier, then one fine DP there (every DP value is a rigorous bound)."""
    def coarse(log_lam: float) -> float:
        return grid_bound(p, math.exp(log_lam), work=2e6, deadline=deadline).value

    outer = deadline  # the solver's: the fine programme below may run past the search's 3 s
    deadline = min(deadline, time.perf_counter() + 3.0)  # a bounded search: any value is valid
    lo, hi = math.log(lam) - math.log(100.0), math.log(lam) + math.log(100.0)
    phi = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = hi - phi * (hi - lo), lo + phi * (hi - lo)
    fa, fb = coarse(a), coarse(b)
    best_l, best_v = (a, fa) if fa < fb else (b, fb)
    f0 = coarse(math.log(lam))
    if f0 <= best_v:
        best_l, best_v = math.log(lam), f0
    for _ in range(14):
        if time.perf_counter() > deadline:
            break
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - phi * (hi - lo)
            fa = coarse(a)
        else:
            lo, a, fa = a, b, fb
            b = lo + phi * (hi - lo)
            fb = coarse(b)
        for ll, ff in ((a, fa), (b, fb)):
            if ff < best_v:
                best_l, best_v = ll, ff
    fine = grid_bound(p, math.exp(best_l), deadline=outer)
    if fine.value <= best_v:
        return fine
    return grid_bound(p, math.exp(best_l), work=2e6, deadline=outer)


def _lattice_search(p: DistanceProblem, lam: float, value: float, deadline: float,
                    work: float = 1.2e9, lam_max: float = 0.0) -> Bound:
    """Budget-lattice bound minimised over the multiplier.

    The bound is a maximum of affine functions of ``lam`` (one per cell sequence), hence
    convex: a golden-section search on a coarser lattice over ``[0, 2*lam]`` (``lam`` the
    solver's multiplier) picks the multiplier, then one fine lattice is run there. Every
    evaluation is a rigorous bound (states that cannot beat the admissible ``value`` are
    pruned), so the search needs no accuracy.
    """
    N = p.N
    B = 1000
    K = int(max(2, min(40, math.sqrt(work / (2.0 * N * N * B)))))
    Kc, Bc = max(2, K // 2), 500
    hi = 2.0 * max(lam if math.isfinite(lam) else 0.0, lam_max)
    hi = hi if hi > 0 else 1.0
    lam_hat = lam if math.isfinite(lam) and lam > 0 else 0.0

    def run(x: float, k: int, b: int) -> float:  # inf (no bound) once past the deadline
        if time.perf_counter() > deadline:
            return math.inf
        return lattice_budget(p, k, b, lam=x, incumbent=value, mu=max(lam_hat - x, 0.0))[0]

    g = (math.sqrt(5.0) - 1.0) / 2.0
    lo_, hi_ = 0.0, hi
    a, b = hi_ - g * (hi_ - lo_), lo_ + g * (hi_ - lo_)
    fa, fb = run(a, Kc, Bc), run(b, Kc, Bc)
    cands = [(run(0.0, Kc, Bc), 0.0), (fa, a), (fb, b)]
    for _ in range(8):
        if time.perf_counter() > deadline:
            break
        if fa < fb:
            hi_, b, fb = b, a, fa
            a = hi_ - g * (hi_ - lo_)
            fa = run(a, Kc, Bc)
            cands.append((fa, a))
        else:
            lo_, a, fa = a, b, fb
            b = lo_ + g * (hi_ - lo_)
            fb = run(b, Kc, Bc)
            cands.append((fb, b))
    best_v, best_l = min(cands)
    # the coarse lattice's minimiser sits near, not at, the fine one (the dual function has
    # steep kinks): try a few multipliers just below it on the fine lattice
    fine, fine_l = math.inf, best_l
    for f in (1.0, 0.9, 0.8):
        if time.perf_counter() > deadline:  # then the coarse bound stands
            break
        v = run(f * best_l, K, B)
        if v < fine:
            fine, fine_l = v, f * best_l
    r = rate_limit(p)
    # the same work spent on risk resolution instead (it limits S-shaped P at large lam)
    K2, B2 = max(2, int(K / 1.7)), 3 * B
    if time.perf_counter() <= deadline:
        v2 = run(fine_l, K2, B2)
        if v2 < min(fine, best_v):
            return Bound(v2, "budget-lattice", fine_l,
                         f"{K2} cells per rate step ({r / K2:.3g} m), {B2} risk units")
    if fine <= best_v:
        return Bound(fine, "budget-lattice", fine_l,
                     f"{K} cells per rate step ({r / K:.3g} m), {B} risk units")
    return Bound(best_v, "budget-lattice", best_l,
                 f"{Kc} cells per rate step ({r / Kc:.3g} m), {Bc} risk units")
