"""Continuous solver edge cases: the budget at (or within the tolerance of) the least risk.

One rule for every method: a budget within ``FEASIBILITY_RTOL`` of the least achievable risk
(the full-rate retreat's) is feasible; below that it is infeasible, and the continuous error
names the least feasible budget. At the least risk the continuous plan is the best least-risk
profile, certified by the least-risk bound
(:mod:`optnav.solvers.continuous.certificate.least_risk`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import optnav
from optnav.errors import InfeasibleError
from optnav.evaluate import FEASIBILITY_RTOL
from optnav.models import ReciprocalReception, ReciprocalRisk
from optnav.solvers.continuous.certificate.least_risk import (
    least_risk_bound,
    least_risk_profile,
)
from optnav.solvers.continuous.reduction import retreat_profile, total_risk

TABLE6 = ([10.0, 30.0, 50.0, 70.0, 90.0, 110.0], [0.9, 0.75, 0.5, 0.3, 0.15, 0.05])


def _in_units(metres: float, seconds: float) -> optnav.DistanceProblem:
    """The paper's window in other units (as ``tests/test_units.py``)."""
    p = optnav.paper_problem()
    return optnav.DistanceProblem(
        d0=p.d0 * metres, T=p.T * seconds, N=p.N, D1=p.D1 * metres, D2=p.D2 * metres,
        h=p.h * metres / seconds, eps=p.eps * seconds,
        reception=ReciprocalReception(offset=1.2 * metres, scale=metres),
        risk=ReciprocalRisk(scale=metres),
    )


INSTANCES: dict[str, Any] = {
    "paper": lambda: optnav.paper_problem(),
    "long-T": lambda: optnav.paper_problem(T=300.0, N=300),
    "table6": lambda: optnav.paper_problem(reception=optnav.TableReception(*TABLE6)),
    "mm+hours": lambda: _in_units(1e3, 1.0 / 3600.0),
}
FEASIBLE = [1 - 1e-13, 1.0, 1 + 1e-13]
METHODS = [("brute", {"n_e": 3, "N_e": 3}), ("exact", {"n_e": 3, "N_e": 3}), ("continuous", {})]


def least_risk(p: optnav.DistanceProblem) -> float:
    """The retreat profile's risk (same units as ``eps``)."""
    return total_risk(p, retreat_profile(p))


@pytest.mark.parametrize("factor", FEASIBLE, ids=["minus1e-13", "equal", "plus1e-13"])
@pytest.mark.parametrize("name", sorted(INSTANCES))
def test_budget_at_the_least_risk_is_feasible_for_every_method(name: str, factor: float) -> None:
    """brute, exact and continuous all return a verified plan; continuous's is certified
    optimal and at least the discrete optima."""
    base = INSTANCES[name]()
    p = base.replace(eps=least_risk(base) * factor)
    plans = {m: optnav.solve(p, method=m, **o) for m, o in METHODS}
    for method, plan in plans.items():
        plan.verify()
        assert plan.risk <= p.eps * (1 + FEASIBILITY_RTOL), method
    cont = plans["continuous"]
    assert cont.status is optnav.Status.OPTIMAL, cont.message
    assert cont.gap <= 1e-6
    for method in ("brute", "exact"):
        assert cont.upper_bound >= plans[method].value * (1 - 1e-12), method
        assert cont.value >= plans[method].value * (1 - 1e-12), method


@pytest.mark.parametrize("name", sorted(INSTANCES))
def test_budget_below_the_tolerance_is_infeasible_for_every_method(name: str) -> None:
    """At ``(1 - 1e-6)`` times the least risk every method refuses; the continuous error
    names the least risk and the least feasible budget."""
    base = INSTANCES[name]()
    r = least_risk(base)
    p = base.replace(eps=r * (1 - 1e-6))
    for method, options in METHODS:
        with pytest.raises(InfeasibleError) as info:
            optnav.solve(p, method=method, **options)
        assert info.value.min_risk == pytest.approx(r, rel=1e-9), method
        assert info.value.eps == p.eps
    with pytest.raises(InfeasibleError, match="least feasible budget is") as info:
        optnav.solve(p, method="continuous")
    text = str(info.value).split("least feasible budget is ")[1]
    least = float(text.split(")")[0])
    assert least == pytest.approx(r / (1 + FEASIBILITY_RTOL), rel=1e-15)
    optnav.solve(base.replace(eps=least), method="continuous").verify()


def test_least_risk_profile_retreats_to_D2_and_holds() -> None:
    """On a long horizon the profile reaches D2 and holds there, at the retreat's risk."""
    p = optnav.paper_problem(T=300.0, N=300)
    x = least_risk_profile(p)
    assert x[0] == p.d0 and x[-1] == p.D2
    assert np.all(np.abs(np.diff(x)) <= p.h * p.delta * (1 + 1e-12))
    assert total_risk(p, x) <= least_risk(p) * (1 + 1e-14)
    assert math.fsum(p.reception(x)) > math.fsum(p.reception(retreat_profile(p)))


def test_least_risk_bound_declines_on_a_flat_risk() -> None:
    """A step risk (zero slope between its breakpoints) has other least-risk profiles."""
    risk = optnav.CallableRisk(
        lambda d: np.where(np.asarray(d) < 40.0, 0.05, 0.01), breakpoints=[40.0],
        derivative_bound=lambda lo, hi: (np.zeros(np.shape(lo)), np.zeros(np.shape(lo))),
        antiderivative=lambda d: np.where(np.asarray(d) < 40.0, 0.05 * np.asarray(d),
                                          2.0 + 0.01 * (np.asarray(d) - 40.0)),
        name="step")
    p = optnav.paper_problem(risk=risk)
    p = p.replace(eps=least_risk(p))
    x = least_risk_profile(p)
    assert math.isnan(least_risk_bound(p, least_risk(p), math.fsum(p.reception(x))))


@settings(max_examples=12, deadline=None, derandomize=True)
@given(name=st.sampled_from(["paper", "table6", "mm+hours"]),
       log_slack=st.floats(min_value=-6.0, max_value=-2.0))
def test_least_risk_bound_is_above_the_solved_value(name: str, log_slack: float) -> None:
    """With some budget slack the bound is loose but never below a feasible plan's value."""
    base = INSTANCES[name]()
    r = least_risk(base)
    p = base.replace(eps=r * (1 + 10.0 ** log_slack))
    plan = optnav.solve(p, method="continuous", tol=1e-4)
    value = math.fsum(p.reception(least_risk_profile(p)))
    assert least_risk_bound(p, r, value) >= plan.value


def test_a_duality_gap_skips_the_bounds_that_cannot_close_it() -> None:
    """The step risk on a long horizon has a true Lagrangian duality gap: the Lagrangian step
    reports it and neither its tube pass nor the grid bound runs (the band bound stands)."""
    from benchmarks.continuous_models import case_problem

    p = case_problem("step", 400)
    plan = optnav.solve(p, method="continuous", tol=1e-6)
    plan.verify()
    methods = [b["method"] for b in plan.info["bounds"]]
    assert "grid" not in methods
    lagrange = [b for b in plan.info["bounds"] if b["method"] == "lagrange"]
    assert len(lagrange) == 1 and math.isinf(lagrange[0]["value"])
    assert "duality gap >=" in lagrange[0]["detail"]
    gap = float(lagrange[0]["detail"].split("duality gap >= ")[1].split(";")[0])
    assert gap > 100 * 1e-6
    finite = [b["value"] for b in plan.info["bounds"] if math.isfinite(b["value"])]
    assert plan.upper_bound == max(min(finite), plan.value)
    assert plan.status is optnav.Status.BRACKETED


def test_the_final_budget_pull_uses_the_budget_left() -> None:
    """The acoustic long-range-lf plan left 1.1e-7 of the budget unused; the final pull moves
    the samples toward the approach side until the exact risk meets eps."""
    from benchmarks.continuous_models import case_problem

    p = case_problem("acoustic:long-range-lf", 1000)
    plan = optnav.solve(p, method="continuous", tol=1e-6)
    plan.verify()
    assert plan.risk <= p.eps * (1 + FEASIBILITY_RTOL)
    assert plan.risk >= p.eps * (1 - 1e-9)
    assert "budget_pull" in plan.info


@settings(max_examples=10, deadline=None, derandomize=True)
@given(name=st.sampled_from(["paper", "long-T", "table6"]),
       blend=st.floats(min_value=0.05, max_value=0.95))
def test_budget_pull_keeps_the_plan_admissible_and_never_lowers_the_value(
        name: str, blend: float) -> None:
    """From an admissible profile with budget to spare the pull returns an admissible profile
    (the evaluator's verdict) no worse in value, with risk at most eps."""
    from optnav.evaluate import evaluate_path
    from optnav.solvers.continuous.reduction import path_knots, repair
    from optnav.solvers.continuous.solve import _budget_pull

    p = INSTANCES[name]()
    k = np.arange(p.N + 1, dtype=float)
    nearest = np.maximum(p.D1, p.d0 - k * p.h * p.delta)
    p = p.replace(eps=0.5 * (least_risk(p) + total_risk(p, nearest)))  # the budget binds
    x = repair(p, (1 - blend) * nearest + blend * retreat_profile(p))
    x = 0.5 * x + 0.5 * retreat_profile(p)  # strictly inside the budget
    before = evaluate_path(p, *path_knots(p, x))
    assert before.feasible
    info: dict[str, Any] = {}
    y = _budget_pull(p, x, info)
    after = evaluate_path(p, *path_knots(p, y))
    assert after.feasible
    assert after.value >= before.value
    assert total_risk(p, y) <= p.eps
    if "budget_pull" in info:
        assert after.value > before.value and total_risk(p, y) > total_risk(p, x)
