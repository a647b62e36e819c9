"""The band DP of the continuous certificate: rigorous bound, grid maximiser, start."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from optnav.problem import paper_problem
from optnav.solvers.continuous.certificate.band import HAVE_NUMBA, band_bound, dp_start, grid_path
from optnav.solvers.continuous.reduction import rate_limit, retreat_profile, total_risk

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="numba (extra 'fast') not installed")


def _long(N: int, d0: float, frac: float):
    p = paper_problem(N=N, T=float(N), d0=d0, eps=1.0)
    k = np.arange(N + 1.0)
    near = np.maximum(p.D1, p.d0 - k * rate_limit(p))
    lo, hi = total_risk(p, retreat_profile(p)), total_risk(p, near)
    return p.replace(eps=lo + frac * (hi - lo))


@settings(max_examples=12, deadline=None, derandomize=True)
@given(N=st.integers(5, 60), d0=st.floats(20.0, 105.0), frac=st.floats(0.1, 0.9),
       lam=st.floats(0.05, 3.0), K=st.sampled_from([1, 2, 4]))
def test_band_bound_dominates_random_admissible_profiles(N, d0, frac, lam, K):
    """lam*eps + band bound >= L_lam(x) + lam*eps >= sum P(x) for admissible x (long T, D2
    reachable); the split times of an unrelated profile keep it valid."""
    p = _long(N, d0, frac)
    rng = np.random.default_rng(N)
    r = rate_limit(p)
    split = p.d0 + np.cumsum(np.concatenate([[0.0], rng.uniform(-r, r, N)]))
    bound = band_bound(p, lam, np.maximum(split, p.D1), K)
    for _ in range(20):
        x = np.empty(N + 1)
        x[0] = p.d0
        for k in range(1, N + 1):
            x[k] = min(max(x[k - 1] + rng.uniform(-r, r), p.D1), p.D2 + 5.0)
        L = math.fsum(p.reception(x)) - lam * (total_risk(p, x) - p.eps)
        assert bound >= L - 1e-12 * abs(L)


def test_grid_path_is_rate_admissible_and_start_feasible():
    p = _long(80, 50.0, 0.5)
    x, _ = grid_path(p, 0.9, 3)
    assert np.all(np.abs(np.diff(x)) <= rate_limit(p) * (1 + 1e-9))
    assert x.min() >= p.D1 and x.max() <= p.D2
    xs, lam = dp_start(p)
    assert total_risk(p, xs) <= p.eps and lam > 0


def test_band_bound_tight_on_the_paper_window():
    import optnav

    p = paper_problem()
    plan = optnav.solve(p, method="continuous")
    b = band_bound(p, plan.info["multiplier"], np.asarray(plan.distance), 16, Q=2**20)
    assert plan.value <= b <= plan.value * (1 + 1e-7)


def test_dp_start_splices_both_orders_on_a_step_risk():
    """A step risk (jump at 40 m) at long T: the two grid maximisers bracketing the budget
    use different turnpikes; the splice in the other order (the within-budget turnpike
    first, the costly near one at the end, with no return) is admissible and at least as
    good as the within-budget maximiser, and dp_start returns the better of both orders."""
    import optnav
    from optnav.solvers.continuous.certificate.band import _ordered_splice

    risk = optnav.CallableRisk(lambda d: np.where(d < 40.0, 0.05, 0.01), breakpoints=[40.0],
                               derivative_bound=lambda lo, hi: (0.0, 0.0),
                               second_derivative_bound=lambda lo, hi: (0.0, 0.0))
    p = _long(300, 50.0, 0.5).replace(risk=risk)
    k = np.arange(301.0)
    near = np.maximum(p.D1, p.d0 - k * rate_limit(p))
    p = p.replace(eps=0.5 * (total_risk(p, retreat_profile(p)) + total_risk(p, near)))
    x, lam = dp_start(p)
    within, _ = grid_path(p, lam, 2)
    over, _ = grid_path(p, 0.8 * lam, 2)
    assert total_risk(p, over) > p.eps >= total_risk(p, within)
    z = _ordered_splice(p, within, over)
    assert z is not None
    r = rate_limit(p)
    for y in (z, x):
        assert abs(y[0] - p.d0) < 1e-12 and y.min() >= p.D1
        assert np.all(np.abs(np.diff(y)) <= r * (1 + 1e-12))
        assert total_risk(p, y) <= p.eps
    value = math.fsum(p.reception(x))
    assert math.fsum(p.reception(z)) >= math.fsum(p.reception(within))
    assert value >= math.fsum(p.reception(within))  # dp_start's within-budget end is this one
