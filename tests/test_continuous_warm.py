"""Warm re-solve (MPC): a plan of a neighbouring window as ``start``."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import optnav
from optnav.evaluate import FEASIBILITY_RTOL
from optnav.plan import Status
from optnav.solvers.continuous.backends.warm import pull_to_budget, shift_start, solve_warm
from optnav.solvers.continuous.reduction import rate_limit, retreat_profile, total_risk


@pytest.fixture(scope="module")
def paper_plan() -> optnav.Plan:
    return optnav.solve(optnav.paper_problem(), method="continuous")


@pytest.mark.parametrize(("dd0", "feps"), [(0.5, 0.99), (-0.5, 0.99), (-0.5, 0.97), (0.2, 1.01)])
def test_warm_resolve_matches_cold_and_is_certified(paper_plan: optnav.Plan, dd0: float,
                                                    feps: float) -> None:
    p = paper_plan.problem
    q = dataclasses.replace(p, d0=p.d0 + dd0, eps=p.eps * feps)
    warm = optnav.solve(q, method="continuous", start=paper_plan)
    cold = optnav.solve(q, method="continuous")
    assert warm.info["warm"].startswith("warm-newton:converged")
    assert warm.status is Status.OPTIMAL
    assert warm.upper_bound >= warm.value
    assert (warm.upper_bound - warm.value) / warm.value <= 1e-6
    assert warm.risk <= q.eps * (1 + FEASIBILITY_RTOL)
    assert abs(warm.value - cold.value) <= 1e-6 * cold.value
    assert warm.upper_bound >= cold.value  # each bound holds for the other's primal
    assert cold.upper_bound >= warm.value


def test_chained_resolves_stay_certified(paper_plan: optnav.Plan) -> None:
    rng = np.random.default_rng(7)
    plan = paper_plan
    for _ in range(8):
        p = plan.problem
        q = dataclasses.replace(p, d0=float(np.clip(p.d0 + rng.uniform(-0.5, 0.5), 40, 60)),
                                eps=p.eps * float(rng.uniform(0.99, 1.005)))
        plan = optnav.solve(q, method="continuous", start=plan)
        assert plan.status is Status.OPTIMAL
        assert plan.risk <= q.eps * (1 + FEASIBILITY_RTOL)


def test_plain_samples_start_estimates_the_multiplier(paper_plan: optnav.Plan) -> None:
    p = paper_plan.problem
    q = dataclasses.replace(p, d0=p.d0 - 0.3)
    plan = optnav.solve(q, method="continuous", start=np.asarray(paper_plan.distance))
    assert plan.status is Status.OPTIMAL
    assert "warm" in plan.info


def test_inadmissible_start_is_repaired_for_explicit_backends(paper_plan: optnav.Plan) -> None:
    p = paper_plan.problem
    q = dataclasses.replace(p, d0=p.d0 - 0.5, eps=p.eps * 0.99)
    plan = optnav.solve(q, method="continuous", backend="newton", start=paper_plan)
    assert "shifted to d0 and repaired" in plan.info["start"]
    assert plan.risk <= q.eps * (1 + FEASIBILITY_RTOL)


def test_shift_start_is_in_the_polytope() -> None:
    p = optnav.paper_problem()
    q = dataclasses.replace(p, d0=11.0)
    x = np.linspace(30.0, 10.0, p.N + 1)
    y = shift_start(q, x)
    assert y[0] == q.d0
    assert np.all(np.abs(np.diff(y)) <= rate_limit(q) + 1e-15)
    assert np.all(y >= q.D1)


def test_solve_warm_reports_failure_instead_of_guessing(paper_plan: optnav.Plan) -> None:
    p = paper_plan.problem
    res = solve_warm(p, np.asarray(paper_plan.distance), 1.0, max_steps=1)
    assert not res.success and res.status == "stopped"


def test_pull_to_budget_meets_eps() -> None:
    p = optnav.paper_problem()
    k = np.arange(p.N + 1, dtype=float)
    x = np.maximum(p.D1, p.d0 - 0.5 * rate_limit(p) * k)
    ret = retreat_profile(p)
    y = pull_to_budget(p, x, total_risk(p, x), ret, total_risk(p, ret))
    assert y is not None
    assert total_risk(p, y) <= p.eps
    assert math.isclose(y[0], p.d0)


@pytest.mark.parametrize("N", [50, 200])
def test_optimal_status_always_proved_by_the_returned_bound(N: int) -> None:
    p = optnav.paper_problem(N=N)
    plan = optnav.solve(p, method="continuous")
    assert plan.status is Status.OPTIMAL
    assert (plan.upper_bound - plan.value) / plan.value <= 1e-6
    assert "pulled" not in plan.info or plan.value > 0.99 * plan.upper_bound
    retreat = retreat_profile(p)
    assert plan.value > float(np.sum(p.reception(retreat))) * 1.01  # not the retreat profile


@settings(max_examples=12, deadline=None, derandomize=True)
@given(dd0=st.floats(-1.0, 1.0), feps=st.floats(0.97, 1.02))
def test_warm_property_value_and_bound_bracket_the_cold_answer(paper_plan: optnav.Plan,
                                                                dd0: float, feps: float
                                                                ) -> None:
    p = paper_plan.problem
    q = dataclasses.replace(p, d0=p.d0 + dd0, eps=p.eps * feps)
    warm = optnav.solve(q, method="continuous", start=paper_plan)
    cold = optnav.solve(q, method="continuous")
    assert warm.risk <= q.eps * (1 + FEASIBILITY_RTOL)
    assert warm.upper_bound >= cold.value * (1 - 1e-12)  # the bound holds for any admissible
    assert cold.upper_bound >= warm.value * (1 - 1e-12)
    if warm.status is Status.OPTIMAL:
        assert (warm.upper_bound - warm.value) / warm.value <= 1e-6
