"""The corridor polish (``certificate/corridor.py``): every profile it returns is admissible,
never worse than its input and never above a certified bound; it recovers the arcs the phase
profiles miss."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import optnav
from benchmarks.continuous_longt import longt_problem
from optnav.solvers.continuous.certificate.corridor import corridor_polish, transit_stages
from optnav.solvers.continuous.certificate.phases import phase_primal
from optnav.solvers.continuous.reduction import rate_limit, retreat_profile, total_risk


def _admissible(p: optnav.DistanceProblem, x: np.ndarray) -> bool:
    r = rate_limit(p)
    return bool(x[0] == p.d0 and np.all(np.abs(np.diff(x)) <= r * (1.0 + 1e-12))
                and np.all(x >= p.D1) and total_risk(p, x) <= p.eps)


def test_the_polish_recovers_the_arcs_of_a_long_hold() -> None:
    """Long T, D2 out of reach (N = 1000): the best phase profile (approach at the full rate,
    hold) is 4.4e-3 below the certified optimum; three rounds of the polish come within 2e-4
    of it (the final descent is 5 m deep: each round moves the corridor by at most 1.5 m)."""
    p = longt_problem("D2=1000", 1000)
    v0, family, x0, _ = phase_primal(p)[0]
    assert family == "hold"
    x, v = corridor_polish(p, x0, rounds=3, steps=30)
    plan = optnav.solve(p, method="continuous")
    assert plan.status == optnav.Status.OPTIMAL
    assert _admissible(p, x)
    assert v == math.fsum(p.reception(x))
    assert v >= v0 + 4e-3
    assert plan.value - 2e-4 <= v <= plan.upper_bound


def test_the_move_between_two_levels_is_pinned_and_the_approach_is_not() -> None:
    p = longt_problem("paper", 1000)
    _, family, x, _ = phase_primal(p)[0]
    assert family == "low-high"
    pin = transit_stages(p, x)
    r = rate_limit(p)
    moves = np.abs(np.diff(x)) >= r * (1.0 - 1e-9)
    first_hold = int(np.argmin(moves))
    assert not pin[: first_hold + 1].any()  # the initial approach is free
    assert pin.sum() >= (p.D2 - x.min()) / r - 2  # the whole move up to D2 is pinned
    assert x[np.flatnonzero(pin)].max() >= p.D2 - r  # up to the last full-rate step
    xp, vp = corridor_polish(p, x)
    assert _admissible(p, xp) and vp >= math.fsum(p.reception(x))


@settings(max_examples=12, deadline=None, derandomize=True)
@given(d0=st.floats(20.0, 120.0), frac=st.floats(0.05, 0.95), N=st.integers(20, 60),
       T=st.floats(20.0, 120.0), K=st.sampled_from([4, 8, 16]))
def test_the_polish_is_admissible_never_worse_and_below_the_bound(
        d0: float, frac: float, N: int, T: float, K: int) -> None:
    """Random windows (some reaching D2): from the retreat profile, the polish returns an
    admissible profile no worse than its input and never above the certified bound."""
    base = optnav.paper_problem(d0=d0, N=N, T=T, eps=1.0)
    k = np.arange(N + 1.0)
    near = np.maximum(base.D1, d0 - k * rate_limit(base))
    lo, hi = total_risk(base, retreat_profile(base)), total_risk(base, near)
    p = base.replace(eps=lo + frac * (hi - lo))
    x0 = retreat_profile(p)
    v0 = math.fsum(p.reception(x0))
    x, v = corridor_polish(p, x0, K=K)
    assert _admissible(p, x)
    assert v >= v0
    plan = optnav.solve(p, method="continuous")
    assert v <= plan.upper_bound * (1.0 + 1e-12)
