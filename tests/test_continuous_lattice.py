"""The budget-lattice bound and primal path (optnav/solvers/continuous/certificate/lattice.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import optnav
from optnav.evaluate import evaluate_path
from optnav.solvers.continuous import solve_continuous
from optnav.solvers.continuous.certificate.lattice import HAVE_NUMBA, lattice_budget
from optnav.solvers.continuous.reduction import (
    path_knots,
    rate_limit,
    repair,
    retreat_profile,
    total_risk,
)

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="the lattice kernel needs numba")


def _logistic(centre: float, scale: float) -> optnav.CallableReception:
    return optnav.CallableReception(
        lambda d: 1.0 / (1.0 + np.exp((np.asarray(d, dtype=float) - centre) / scale)),
        name="logistic")


def _admissible(p: optnav.DistanceProblem, rng: np.random.Generator) -> np.ndarray:
    """A random admissible profile: random or bang-bang steps, blended toward retreat."""
    r = rate_limit(p)
    if rng.random() < 0.5:
        steps = rng.uniform(-1.0, 1.0, p.N) * r
    else:  # close at full rate for a while, then open (near-optimal shapes)
        k = int(rng.integers(0, p.N + 1))
        steps = np.where(np.arange(p.N) < k, -r, r) * rng.uniform(0.9, 1.0)
    x = [p.d0]
    for s in steps:
        x.append(max(p.D1, x[-1] + s))
    return repair(p, np.asarray(x))  # blended toward the retreat profile until within eps


def _instance(kind: int, N: int, d0: float, slack: float, centre: float,
              scale: float) -> optnav.DistanceProblem:
    base = optnav.paper_problem(N=N, d0=d0)
    if kind == 1:
        base = base.replace(reception=_logistic(centre, scale))
    eps = slack * max(total_risk(base, retreat_profile(base)), 0.005 * N)
    return base.replace(eps=eps)


@settings(derandomize=True, max_examples=12, deadline=None)
@given(kind=st.integers(0, 1), N=st.integers(3, 7), d0=st.floats(95.0, 116.0),
       slack=st.floats(1.05, 2.5), centre=st.floats(90.0, 115.0), scale=st.floats(1.0, 6.0),
       lam=st.floats(0.0, 2.0))
def test_lattice_bound_dominates_exact_discrete_and_random_profiles(
    kind: int, N: int, d0: float, slack: float, centre: float, scale: float, lam: float
) -> None:
    """Near-D2 starts, paper P or an S-shaped P: the bound (any multiplier, with or without
    pruning) is >= the exact discrete optimum and every random admissible profile."""
    p = _instance(kind, N, d0, slack, centre, scale)
    disc = optnav.solve_discrete(p, 4, 4, method="exact")
    ub_plain, _ = lattice_budget(p, 3, 200, lam=lam)
    ub_pruned, _ = lattice_budget(p, 3, 200, lam=lam, incumbent=disc.value, mu=0.5)
    rng = np.random.default_rng(7)
    best = disc.value
    for _ in range(300):
        x = _admissible(p, rng)
        best = max(best, float(np.sum(p.reception(x))))
    assert ub_plain >= best
    assert ub_pruned >= best
    assert ub_pruned <= ub_plain * (1 + 1e-9) + 1e-12  # pruning never loosens the bound
    _, xl = lattice_budget(p, 3, 400, primal=True)
    if xl is not None:  # the lattice path is admissible and below the bound
        ev = evaluate_path(p, *path_knots(p, xl))
        assert ev.feasible
        assert ev.value <= ub_plain


@pytest.mark.slow
def test_d2_instance_gap() -> None:
    """d0 = 115 m, eps = 0.2: profiles cross D2 = 110 m (measured gap 1.1e-3, was 1.0e-2)."""
    plan = solve_continuous(optnav.paper_problem(d0=115.0, eps=0.2))
    plan.verify()
    lat = [b for b in plan.info["bounds"] if b["method"] == "budget-lattice"]
    assert lat and math.isfinite(lat[0]["value"])
    assert plan.gap <= 2e-3


@pytest.mark.slow
def test_s_shaped_instance_gap() -> None:
    """Logistic P centred at 45 m on the paper window, N = 50 (measured 4.8e-2, was 0.30)."""
    plan = solve_continuous(optnav.paper_problem(reception=_logistic(45.0, 4.0)))
    plan.verify()
    assert plan.gap <= 0.07
