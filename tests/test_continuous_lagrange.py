"""The Lagrangian dual certificate (certificate/lagrange.py): bracket, splice, rigorous bound."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import optnav
from optnav.evaluate import evaluate_path
from optnav.models.exponential import ExponentialReception
from optnav.problem import DistanceProblem, paper_problem
from optnav.solvers.continuous.certificate.band import HAVE_NUMBA
from optnav.solvers.continuous.certificate.lagrange import (
    lagrange_certify,
    multiplier_search,
    splice,
)
from optnav.solvers.continuous.reduction import (
    path_knots,
    rate_limit,
    retreat_profile,
    total_risk,
)

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="numba (extra 'fast') not installed")


def long_t(N: int, frac: float = 0.5, **changes: object) -> DistanceProblem:
    """The long-T family: 1-second sampling (T = N), eps a fraction of the way from the
    risk of always retreating to that of always approaching (0.5: halfway)."""
    p = paper_problem(N=N, T=float(N), eps=1.0, **changes)
    k = np.arange(N + 1.0)
    near = np.maximum(p.D1, p.d0 - k * rate_limit(p))
    lo, hi = total_risk(p, retreat_profile(p)), total_risk(p, near)
    return p.replace(eps=lo + frac * (hi - lo))


def _admissible(p: DistanceProblem, x: np.ndarray) -> bool:
    r = rate_limit(p)
    return bool(abs(x[0] - p.d0) < 1e-12 and np.all(np.abs(np.diff(x)) <= r * (1 + 1e-12))
                and x.min() >= p.D1 * (1 - 1e-12) and total_risk(p, x) <= p.eps * (1 + 1e-12))


@settings(max_examples=10, deadline=None, derandomize=True)
@given(N_e=st.sampled_from([3, 4, 5]), per=st.integers(2, 6), d0=st.floats(20.0, 105.0),
       frac=st.floats(0.1, 0.9))
def test_bound_never_below_the_exact_discrete_optimum(N_e, per, d0, frac):
    """Every discrete plan is an admissible continuous profile: the bound dominates the
    exact discrete optimum (method "exact"), and the returned profile is admissible."""
    p = long_t(N_e * per, frac, d0=d0)
    plan = optnav.solve(p, method="exact", n_e=3, N_e=N_e)
    x0 = retreat_profile(p)
    res = lagrange_certify(p, x0, math.fsum(p.reception(x0)), tol=1e-6)
    assert res.bound.value >= plan.value * (1 - 1e-12)
    assert res.bound.value >= res.value * (1 - 1e-12)
    assert res.value >= math.fsum(p.reception(x0))
    assert _admissible(p, res.x)


@settings(max_examples=6, deadline=None, derandomize=True)
@given(d0=st.floats(30.0, 100.0), frac=st.floats(0.2, 0.8))
def test_bound_never_below_brute_force(d0, frac):
    """Against complete enumeration at (n_e, N_e) = (2, 4) (625 profiles)."""
    p = long_t(12, frac, d0=d0)
    plan = optnav.solve(p, method="brute", n_e=2, N_e=4)
    x0 = retreat_profile(p)
    res = lagrange_certify(p, x0, math.fsum(p.reception(x0)), tol=1e-6)
    assert res.bound.value >= plan.value * (1 - 1e-12)


def test_bracket_and_splice():
    """The bracket's ends lie on both sides of the budget; the splice meets it."""
    p = long_t(300)
    over, within, dps = multiplier_search(p)
    assert over is not None and within is not None and dps >= 2
    assert over.risk > p.eps >= within.risk
    assert over.lam < within.lam <= over.lam * (1 + 1e-5)
    y = splice(p, over.x, within.x)
    assert y is not None and _admissible(p, y)


def test_certifies_a_long_horizon_without_D2_in_reach():
    """Exponential reception, T = N = 1000: the duality gap is tiny and the bound closes
    it to the tolerance from a poor start (the retreat profile)."""
    p = long_t(1000, reception=ExponentialReception(length=30.0))
    x0 = retreat_profile(p)
    res = lagrange_certify(p, x0, math.fsum(p.reception(x0)), tol=1e-6)
    assert _admissible(p, res.x)
    gap = (res.bound.value - res.value) / res.value
    assert 0.0 <= gap <= 1e-6
    ev = evaluate_path(p, *path_knots(p, res.x))  # the independent evaluator
    assert ev.feasible
    assert ev.value == pytest.approx(res.value, rel=1e-12)


def test_duality_gap_reported_when_D2_is_in_reach():
    """Paper geometry, T = N = 1000: the Lagrangian maximisers at the breakpoint sit near D1
    and at D2; the bound stays a bound and the detail names the duality gap."""
    p = long_t(1000)
    x0 = retreat_profile(p)
    res = lagrange_certify(p, x0, math.fsum(p.reception(x0)), tol=1e-6)
    gap = (res.bound.value - res.value) / res.value
    assert 1e-3 < gap < 0.1
    assert "duality gap" in res.bound.detail


def test_policy_tries_the_lagrangian_bound_on_long_horizons():
    """certify() adds the "lagrange" bound when the band bound misses the tolerance."""
    from optnav.solvers.continuous.certificate import certify

    p = long_t(400, reception=ExponentialReception(length=30.0))
    x0 = retreat_profile(p)
    cert = certify(p, x0, math.nan, tol=1e-6)
    assert any(b.method == "lagrange" for b in cert.bounds)
    assert cert.value > math.fsum(p.reception(x0))
    assert (cert.upper_bound - cert.value) / cert.value <= 1e-6


@settings(max_examples=12, deadline=None, derandomize=True)
@given(N=st.integers(5, 60), d0=st.floats(20.0, 105.0), frac=st.floats(0.1, 0.9),
       lam=st.floats(0.05, 3.0), m=st.sampled_from([1, 3, 8]), cut=st.floats(0.0, 1.0))
def test_tube_bound_dominates_random_admissible_profiles(N, d0, frac, lam, m, cut):
    """tube bound >= L_lam(x) + lam*eps for rate-admissible x (D2 reachable), whatever the
    pruning target (paths below it are covered by the largest pruned coarse bound) and the
    split times (those of an unrelated profile)."""
    from optnav.solvers.continuous.certificate.tube import tube_bound

    p = long_t(N, frac, d0=d0)
    rng = np.random.default_rng(N)
    r = rate_limit(p)
    Ls = []
    for _ in range(30):
        x = np.empty(N + 1)
        x[0] = p.d0
        for k in range(1, N + 1):
            x[k] = min(max(x[k - 1] + rng.uniform(-r, r), p.D1), p.D2 + 5.0)
        Ls.append(math.fsum(p.reception(x)) - lam * (total_risk(p, x) - p.eps))
    split = np.maximum(p.d0 + np.cumsum(np.concatenate([[0.0], rng.uniform(-r, r, N)])), p.D1)
    target = min(Ls) + cut * (max(Ls) - min(Ls))
    bound, _ = tube_bound(p, lam, split, target, K_c=1, m=m)
    assert bound >= max(Ls) - 1e-12 * abs(max(Ls))


def test_phase_primal_candidate_on_exp_reception():
    """``phases=True`` adds the best phase profile to the primal candidates: never worse, still
    admissible, and the bound stays above it (exp-reception, N = 1000)."""
    p = long_t(1000, reception=ExponentialReception(length=30.0))
    x0 = retreat_profile(p)
    v0 = math.fsum(p.reception(x0))
    base = lagrange_certify(p, x0, v0, tol=1e-6)
    with_ph = lagrange_certify(p, x0, v0, tol=1e-6, phases=True)
    assert with_ph.value >= base.value * (1 - 1e-12)
    assert _admissible(p, with_ph.x)
    assert with_ph.bound.value >= with_ph.value * (1 - 1e-12)
