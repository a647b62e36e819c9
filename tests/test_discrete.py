"""The exact discrete solver against complete search, the evaluator, and rigorous bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import optnav
from optnav.solvers.discrete.common import RISK_SLACK
from optnav.solvers.discrete.exact import solve_exact

PAPER_VALUE = 0.9484233723
PAPER_RATES = [0.3, 0.3, -0.24, -0.24, -0.18]


def _solve(problem, n_e, N_e, method):
    """A plan, or the InfeasibleError raised."""
    try:
        return optnav.solve_discrete(problem, n_e, N_e, method=method)
    except optnav.InfeasibleError as exc:
        return exc


def _check_plan_independently(plan: optnav.Plan) -> None:
    """Re-check a discrete plan with the evaluator only (no solver code)."""
    prob = plan.problem
    ev = optnav.evaluate_rates(prob, plan.rates)
    assert ev.feasible, ev.violations
    assert math.isclose(ev.value, plan.value, rel_tol=1e-12)
    assert math.isclose(ev.risk, plan.risk, rel_tol=1e-12, abs_tol=1e-15)
    assert ev.risk <= prob.eps * (1 + 1e-9)
    assert ev.min_distance >= prob.D1 * (1 - 1e-9)
    steps = plan.rates * plan.n_e / prob.h
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    assert np.all(np.abs(np.round(steps)) <= plan.n_e)
    np.testing.assert_allclose(plan.distance, ev.distance, rtol=1e-12)
    plan.verify()


def _compare(problem, n_e, N_e):
    brute = _solve(problem, n_e, N_e, "brute")
    exact = _solve(problem, n_e, N_e, "exact")
    if isinstance(brute, optnav.InfeasibleError):
        assert isinstance(exact, optnav.InfeasibleError), f"exact found {exact!r}, brute none"
        assert math.isclose(exact.min_risk, brute.min_risk, rel_tol=1e-12, abs_tol=1e-15)
        assert exact.min_risk > problem.eps * (1 + RISK_SLACK)
        return brute, exact
    assert isinstance(exact, optnav.Plan), f"exact raised {exact!r}, brute found {brute!r}"
    assert math.isclose(exact.value, brute.value, rel_tol=1e-12), (exact, brute)
    assert exact.status is optnav.Status.OPTIMAL
    assert exact.upper_bound == exact.value
    assert exact.method == "exact"
    _check_plan_independently(exact)
    _check_plan_independently(brute)
    if not np.allclose(exact.rates, brute.rates):  # a tie: both profiles must score the same
        other = optnav.evaluate_rates(problem, exact.rates)
        assert math.isclose(other.value, brute.value, rel_tol=1e-12)
    return brute, exact


@st.composite
def instances(draw):
    """Small random classes (complete search is cheap) over varied geometry and budgets."""
    n_e = draw(st.integers(1, 4))
    N_e = draw(st.integers(1, 5 if n_e <= 2 else 4))
    D1 = draw(st.floats(1.0, 30.0))
    D2 = D1 + draw(st.floats(0.5, 120.0))
    regime = draw(st.sampled_from(["D1 binds", "D2 matters", "generic"]))
    T = draw(st.floats(5.0, 80.0))
    if regime == "D1 binds":  # start close to D1 with a fast rate: the floor is reachable
        d0 = D1 + draw(st.floats(0.0, 5.0))
        h = draw(st.floats(0.2, 3.0))
    elif regime == "D2 matters":  # start near or beyond D2: zero-risk stretches
        d0 = max(D1, D2 + draw(st.floats(-20.0, 10.0)))
        h = draw(st.floats(0.05, 2.0))
    else:
        d0 = D1 + draw(st.floats(0.0, 100.0))
        h = draw(st.floats(0.05, 1.5))
    N = draw(st.integers(1, 30))
    # budgets around the natural scale T*C(d0), infeasible ones included; generous ones
    # when D1 should bind (staying at D1 costs about T/D1)
    factor = draw(st.floats(0.5, 2.0) if regime == "D1 binds" else st.floats(0.02, 1.5))
    eps = max(1e-6, factor * T / d0)
    reception = draw(st.sampled_from(
        [optnav.ReciprocalReception(1.2), optnav.ReciprocalReception(0.3),
         optnav.ExponentialReception(1.0, 40.0)]))
    risk = draw(st.sampled_from([optnav.ReciprocalRisk(), optnav.ReciprocalRisk(3.0)]))
    prob = optnav.DistanceProblem(d0=d0, T=T, N=N, D1=D1, D2=D2, h=h, eps=eps,
                                  reception=reception, risk=risk)
    return prob, n_e, N_e


@settings(derandomize=True, max_examples=260, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(instances())
def test_exact_equals_brute_random(case):
    prob, n_e, N_e = case
    _compare(prob, n_e, N_e)


def test_random_instances_cover_both_outcomes_and_binding_constraints():
    """The random family above really contains infeasible budgets, binding D1/D2 cases and
    instances that need the label search (not just the Lagrangian shortcut)."""
    seen = {"infeasible": 0, "D1": 0, "D2": 0, "label search": 0}

    @settings(derandomize=True, max_examples=120, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow])
    @given(instances())
    def probe(case):
        prob, n_e, N_e = case
        brute, exact = _compare(prob, n_e, N_e)
        if isinstance(brute, optnav.InfeasibleError):
            seen["infeasible"] += 1
            return
        seen["label search"] += exact.info["labels"] > 0
        ev = brute.evaluate()
        if ev.min_distance <= prob.D1 * (1 + 1e-9):
            seen["D1"] += 1
        if float(np.max(brute.knot_values)) >= prob.D2 or prob.d0 >= prob.D2:
            seen["D2"] += 1

    probe()
    assert all(v >= 5 for v in seen.values()), seen


@pytest.mark.parametrize("n_e, N_e", [(2, 6), (3, 5), (5, 4), (7, 3)])
def test_exact_equals_brute_paper(n_e, N_e):
    _compare(optnav.paper_problem(), n_e, N_e)


@pytest.mark.parametrize("d0, eps", [(10.0, 5.0), (12.0, 2.0), (105.0, 0.2), (120.0, 0.01),
                                     (30.0, 1.5), (50.0, 0.6)])
def test_exact_equals_brute_paper_geometry(d0, eps):
    _compare(optnav.paper_problem(d0=d0, eps=eps), 4, 5)


def test_paper_reference_value():
    plan = optnav.solve_discrete(optnav.paper_problem(), 5, 5, method="exact")
    assert abs(plan.value - PAPER_VALUE) < 1e-10
    np.testing.assert_allclose(plan.rates, PAPER_RATES, atol=1e-12)
    assert plan.status is optnav.Status.OPTIMAL
    assert plan.upper_bound == plan.value
    assert plan.info["labels"] > 0
    _check_plan_independently(plan)


def test_infeasible_states_the_least_risk():
    prob = optnav.paper_problem(eps=0.5)
    with pytest.raises(optnav.InfeasibleError) as info:
        optnav.solve_discrete(prob, 5, 5, method="exact")
    min_risk = info.value.min_risk
    with pytest.raises(optnav.InfeasibleError) as ref:
        optnav.solve_discrete(prob, 5, 5, method="brute")
    assert math.isclose(min_risk, ref.value.min_risk, rel_tol=1e-12)
    # the stated budget is exactly the threshold: a hair above it is feasible
    plan = optnav.solve_discrete(prob.replace(eps=min_risk * (1 + 1e-9)), 5, 5, method="exact")
    assert plan.risk <= min_risk * (1 + 1e-9)
    assert str(round(min_risk, 6))[:6] in str(info.value)


def test_time_limit_in_the_set_up_is_a_typed_error():
    """A deadline already past at the first check (in the stage tables, before any path is
    known) is a TimeLimitError naming the method and the limit. (This test pinned a bracketed
    plan before: the set-up used to ignore the deadline; tests/test_deadlines.py covers every
    later expiry point.)"""
    with pytest.raises(optnav.TimeLimitError, match=r"exact.*time_limit=1e-09") as err:
        optnav.solve_discrete(optnav.paper_problem(), 5, 5, method="exact", time_limit=1e-9)
    assert err.value.method == "exact" and err.value.time_limit == 1e-9


@pytest.mark.parametrize("options", [{"max_labels": 1}, {"max_labels": 100}])
def test_bracketed_under_limits_has_a_valid_bound(options):
    prob = optnav.paper_problem()
    best = optnav.solve_discrete(prob, 5, 5, method="brute").value
    plan = optnav.solve_discrete(prob, 5, 5, method="exact", **options)
    assert plan.status is optnav.Status.BRACKETED
    assert plan.upper_bound >= best
    assert plan.value <= best * (1 + 1e-12)
    assert plan.gap >= 0
    assert "limit" in plan.message
    _check_plan_independently(plan)


def test_bracketed_bound_is_tight_on_paper_instance():
    """Stopped right after the Lagrangian dual (a label cap of 1), the bound is within 1e-3
    relative of the optimum (the Lagrangian duality gap of the paper's window is tiny:
    7e-5 relative at (10, 10))."""
    prob = optnav.paper_problem()
    plan = optnav.solve_discrete(prob, 6, 6, method="exact", max_labels=1)
    assert plan.status is optnav.Status.BRACKETED
    exact = optnav.solve_discrete(prob, 6, 6, method="exact")
    assert exact.value <= plan.upper_bound < exact.value * (1 + 1e-3)
    assert plan.info["dual_bound"] >= exact.value


def test_unconstrained_optimum_shortcut():
    prob = optnav.paper_problem(eps=100.0)
    exact = optnav.solve_discrete(prob, 3, 4, method="exact")
    brute = optnav.solve_discrete(prob, 3, 4, method="brute")
    assert math.isclose(exact.value, brute.value, rel_tol=1e-12)
    assert exact.status is optnav.Status.OPTIMAL


class _ClosingBound:
    """A distance-dependent rate bound: closing speed at most ``c * (a - floor)`` per second."""

    def __init__(self, c: float, floor: float, opening: float) -> None:
        self.c, self.floor, self.opening = c, floor, opening

    def max_rate(self, d, direction):
        d = np.asarray(d, dtype=float)
        return np.where(np.asarray(direction) > 0, self.opening, self.c * (d - self.floor))

    def admissible(self, a, b, e):
        a, b, e = (np.asarray(x, dtype=float) for x in (a, b, e))
        closing = e < 0
        limit = self.c * (np.minimum(a, b) - self.floor)
        return np.where(closing, -e <= limit + 1e-12, e <= self.opening + 1e-12)


@settings(derandomize=True, max_examples=30, deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.floats(0.001, 0.02), st.floats(0.05, 0.3), st.floats(20.0, 90.0),
       st.floats(0.6, 1.3), st.integers(2, 4), st.integers(2, 4))
def test_rate_bound_support(c, opening, d0, eps, n_e, N_e):
    prob = optnav.paper_problem(d0=d0, eps=eps, rate_bound=_ClosingBound(c, 5.0, opening))
    _, exact = _compare(prob, n_e, N_e)
    if isinstance(exact, optnav.Plan):
        ok = prob.rate_bound.admissible(exact.knot_values[:-1], exact.knot_values[1:], exact.rates)
        assert np.all(ok)


def test_rate_bound_changes_the_answer():
    prob = optnav.paper_problem()
    bounded = prob.replace(rate_bound=_ClosingBound(0.004, 5.0, 0.3))
    free = optnav.solve_discrete(prob, 5, 5, method="exact")
    slow = optnav.solve_discrete(bounded, 5, 5, method="exact")
    assert slow.value < free.value
    assert math.isclose(slow.value, optnav.solve_discrete(bounded, 5, 5, method="brute").value,
                        rel_tol=1e-12)


def test_user_models_with_quadrature_risk():
    risk = optnav.CallableRisk(lambda d: 2.0 / (1.0 + d), name="2/(1+d)")
    prob = optnav.paper_problem(risk=risk, eps=1.6)
    _compare(prob, 3, 4)


@pytest.mark.parametrize("kwargs, match", [
    ({"time_limit": 0}, "time_limit"),
    ({"time_limit": -1.0}, "time_limit"),
    ({"time_limit": float("nan")}, "time_limit"),
    ({"time_limit": "1"}, "time_limit"),
    ({"max_labels": 0}, "max_labels"),
    ({"max_labels": 2.5}, "max_labels"),
    ({"max_labels": True}, "max_labels"),
])
def test_invalid_options(kwargs, match):
    with pytest.raises(optnav.InvalidParameterError, match=match):
        solve_exact(optnav.paper_problem(), 3, 3, **kwargs)


@pytest.mark.slow
def test_beyond_complete_search_matches_finer_dual_bound():
    """(8, 8) has 7e9 profiles: the exact optimum lies below its own dual bound and above
    every coarser class it contains ((4, 8) and (8, 4) are subclasses)."""
    prob = optnav.paper_problem()
    fine = optnav.solve_discrete(prob, 8, 8, method="exact")
    assert fine.status is optnav.Status.OPTIMAL
    _check_plan_independently(fine)
    assert fine.value <= fine.info["dual_bound"]
    for sub in [(4, 8), (8, 4), (2, 8)]:
        assert optnav.solve_discrete(prob, *sub, method="exact").value <= fine.value * (1 + 1e-12)


def test_progress_bar_does_not_change_the_answer(capsys):
    prob = optnav.paper_problem()
    quiet = optnav.solve_discrete(prob, 6, 6, method="exact")
    shown = optnav.solve_discrete(prob, 6, 6, method="exact", progress=True)
    assert shown.value == quiet.value
    np.testing.assert_array_equal(shown.rates, quiet.rates)
    assert capsys.readouterr().out == ""  # the bar goes to stderr only


@pytest.mark.parametrize("n_e, N_e", [(64, 2), (70, 2), (130, 1)])
def test_many_rates_use_wide_choice_indices(n_e, N_e):
    """More than 127 rates: the label history stores rate indices in int16."""
    _compare(optnav.paper_problem(), n_e, N_e)


def test_small_blocks_and_compaction_give_the_same_optimum(monkeypatch):
    """Tiny candidate blocks and in-layer compaction (the memory bounds) change nothing."""
    import optnav.solvers.discrete.exact as exact_module

    prob = optnav.paper_problem()
    ref = optnav.solve_discrete(prob, 5, 5, method="brute")
    monkeypatch.setattr(exact_module, "_BLOCK", 7)
    monkeypatch.setattr(exact_module, "_COMPACT", 10)
    plan = optnav.solve_discrete(prob, 5, 5, method="exact")
    assert math.isclose(plan.value, ref.value, rel_tol=1e-12)
    assert plan.status is optnav.Status.OPTIMAL
