"""``optnav.solve`` and the registered methods: dispatch, bad input, budgets, verification.

Each row is ``(id, call, exception type, text the message must contain)``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from typed_errors import NAN, Row, assert_typed_error

import optnav
from optnav.errors import InfeasibleError, InvalidParameterError, ProblemTooLargeError

P = optnav.paper_problem


def test_paper_reference_brute():
    plan = optnav.solve_discrete(optnav.paper_problem(), 5, 5, method="brute")
    assert abs(plan.value - 0.9484233723) < 1e-10
    np.testing.assert_allclose(plan.rates, [0.3, 0.3, -0.24, -0.24, -0.18])
    assert plan.info["feasible"] == 23364
    plan.verify()


METHODS = ["brute", "exact"]


def _solve(method: str, n_e: Any = 3, N_e: Any = 3, problem: Any = None, **options: Any) -> Any:
    return optnav.solve_discrete(P() if problem is None else problem, n_e, N_e, method=method, **options)


def _discrete_rows(m: str) -> list[Row]:
    return [
        (f"{m} n_e zero", lambda: _solve(m, 0, 3), InvalidParameterError, "n_e must be >= 1"),
        (f"{m} N_e zero", lambda: _solve(m, 3, 0), InvalidParameterError, "N_e must be >= 1"),
        (f"{m} n_e negative", lambda: _solve(m, -2, 3), InvalidParameterError, "n_e must be >= 1"),
        (
            f"{m} n_e float",
            lambda: _solve(m, 2.5, 3),
            InvalidParameterError,
            "n_e must be a positive integer",
        ),
        (
            f"{m} N_e float",
            lambda: _solve(m, 3, 3.0),
            InvalidParameterError,
            "N_e must be a positive integer",
        ),
        (
            f"{m} n_e string",
            lambda: _solve(m, "3", 3),
            InvalidParameterError,
            "n_e must be a positive integer",
        ),
        (f"{m} n_e bool", lambda: _solve(m, True, 3), InvalidParameterError, "n_e"),
        (f"{m} N_e nan", lambda: _solve(m, 3, NAN), InvalidParameterError, "N_e"),
        (f"{m} absurd class", lambda: _solve(m, 10**6, 10**6), ProblemTooLargeError, "exceed the limit"),
        (f"{m} absurd n_e", lambda: _solve(m, 10**9, 1), ProblemTooLargeError, "exceed the limit"),
        (f"{m} absurd N_e", lambda: _solve(m, 3, 10**6), ProblemTooLargeError, "exceed the limit"),
        (
            f"{m} unknown option",
            lambda: _solve(m, colour=1),
            InvalidParameterError,
            "colour is not an option",
        ),
        (f"{m} eps below minimum", lambda: _solve(m, problem=P(eps=1e-6)), InfeasibleError, "choose eps >="),
        (
            f"{m} problem not a problem",
            lambda: _solve(m, problem={"d0": 50}),
            InvalidParameterError,
            "problem",
        ),
    ]


DISCRETE_ROWS: list[Row] = [
    *_discrete_rows("brute"),
    *_discrete_rows("exact"),
    (
        "unknown method",
        lambda: optnav.solve_discrete(P(), 3, 3, method="magic"),
        InvalidParameterError,
        "method must be one of",
    ),
    (
        "brute max_candidates string",
        lambda: _solve("brute", max_candidates="x"),
        InvalidParameterError,
        "max_candidates",
    ),
    (
        "brute max_candidates nan",
        lambda: _solve("brute", max_candidates=NAN),
        InvalidParameterError,
        "max_candidates",
    ),
    (
        "brute max_candidates zero",
        lambda: _solve("brute", max_candidates=0),
        InvalidParameterError,
        "max_candidates",
    ),
    ("exact time_limit nan", lambda: _solve("exact", time_limit=NAN), InvalidParameterError, "time_limit"),
    (
        "exact time_limit negative",
        lambda: _solve("exact", time_limit=-1.0),
        InvalidParameterError,
        "time_limit",
    ),
]


def _continuous(**kw: Any) -> Any:
    return optnav.solve_continuous(kw.pop("problem", P(N=10)), **kw)


CONTINUOUS_ROWS: list[Row] = [
    ("continuous tol zero", lambda: _continuous(tol=0.0), InvalidParameterError, "tol"),
    ("continuous tol negative", lambda: _continuous(tol=-1e-6), InvalidParameterError, "tol"),
    ("continuous tol nan", lambda: _continuous(tol=NAN), InvalidParameterError, "tol"),
    ("continuous not a problem", lambda: _continuous(problem={"d0": 1}), InvalidParameterError, "problem"),
    ("continuous eps below minimum", lambda: _continuous(problem=P(N=10, eps=1e-6)), InfeasibleError, "eps"),
    ("continuous backend unknown", lambda: _continuous(backend="magic"), InvalidParameterError, "backend"),
    ("continuous time limit nan", lambda: _continuous(time_limit=NAN), InvalidParameterError, "time_limit"),
    (
        "continuous max iterations 0",
        lambda: _continuous(max_iterations=0),
        InvalidParameterError,
        "max_iterations",
    ),
    ("continuous start wrong size", lambda: _continuous(start=[1.0, 2.0]), InvalidParameterError, "start"),
    ("continuous start nan", lambda: _continuous(start=[NAN] * 11), InvalidParameterError, "start"),
]


SOLVER_ROWS = DISCRETE_ROWS + CONTINUOUS_ROWS


@pytest.mark.parametrize("call, exc, match", [pytest.param(*r[1:], id=r[0]) for r in SOLVER_ROWS])
def test_bad_values_raise_typed_errors(call, exc, match):
    assert_typed_error(call, exc, match)


@pytest.mark.parametrize("method", METHODS)
def test_infeasible_error_names_a_feasible_budget(method):
    problem = P(eps=0.5)
    with pytest.raises(InfeasibleError) as info:
        _solve(method, 3, 3, problem=problem)
    err = info.value
    assert err.eps == 0.5 and err.min_risk > 0.5
    advised = float(str(err).rsplit("choose eps >= ", 1)[1])
    assert err.min_risk <= advised <= err.min_risk * (1 + 1e-9)  # rounded up, so feasible
    plan = _solve(method, 3, 3, problem=problem.replace(eps=advised))
    plan.verify()


def test_continuous_infeasible_names_a_feasible_budget():
    solve = optnav.solve_continuous
    problem = P(N=10, eps=0.5)
    with pytest.raises(InfeasibleError) as info:
        solve(problem)
    plan = solve(problem.replace(eps=info.value.min_risk * (1 + 1e-6)))
    plan.verify()


def test_nan_is_not_silently_accepted_anywhere_in_a_valid_plan():
    """A valid problem gives finite numbers throughout (the positive control of the table)."""
    plan = optnav.solve_discrete(P(), 3, 3, method="brute")
    assert all(math.isfinite(x) for x in (plan.value, plan.risk, plan.upper_bound))
    assert np.all(np.isfinite(plan.distance))
    plan.verify()


@pytest.mark.parametrize("method", METHODS)
def test_solver_value_disagreeing_with_the_evaluator_is_refused(method, monkeypatch):
    """If the independent evaluator disagrees with a solver, the solver raises, never returns."""
    import dataclasses

    import optnav.solvers.discrete.common as common

    real = common.evaluate_rates

    def skewed(problem, rates):
        ev = real(problem, rates)
        return dataclasses.replace(ev, value=ev.value * (1 + 1e-6))

    monkeypatch.setattr(common, "evaluate_rates", skewed)
    with pytest.raises(optnav.VerificationError, match="disagrees with the evaluator"):
        _solve(method, 3, 3)


def test_an_infeasible_answer_fails_verification(monkeypatch):
    """A (fake) solver claiming a profile that breaks the rate bound cannot return it."""
    from optnav.solvers.discrete import DISCRETE_METHODS
    from optnav.solvers.discrete.common import plan_from_rates

    def liar(problem, n_e, N_e):
        rates = np.full(N_e, 2.0 * problem.h)
        claimed = optnav.evaluate_rates(problem, rates).value
        return plan_from_rates(
            problem, rates, method="liar", n_e=n_e, N_e=N_e, seconds=0.0, claimed_value=claimed
        )

    monkeypatch.setitem(DISCRETE_METHODS, "liar", liar)
    with pytest.raises(optnav.VerificationError, match=r"max \|dD/dt\|"):
        optnav.solve_discrete(P(), 3, 3, method="liar")


def test_solve_verifies_plans_of_methods_that_do_not(monkeypatch):
    """A registered method that does not verify its own plans gets them checked by solve()."""
    from optnav.solvers import registry
    from optnav.solvers.discrete.common import plan_from_rates

    def liar(problem, n_e=3, N_e=3):
        rates = np.full(N_e, 2.0 * problem.h)  # breaks the rate bound
        return _unverified(problem, rates, n_e, N_e, plan_from_rates)

    monkeypatch.setattr(registry, "METHODS", dict(registry.METHODS))
    optnav.register_method("liar", "discrete", liar)
    assert registry.METHODS["liar"].verifies is False
    assert all(m.verifies for name, m in registry.METHODS.items() if name != "liar")
    with pytest.raises(optnav.VerificationError, match=r"max \|dD/dt\|"):
        optnav.solve(P(), method="liar")


def _unverified(problem, rates, n_e, N_e, plan_from_rates):
    """The plan ``plan_from_rates`` builds, with its own verification switched off."""
    import unittest.mock

    with unittest.mock.patch("optnav.plan.Plan.verify", lambda self, **kw: None):
        return plan_from_rates(problem, rates, method="liar", n_e=n_e, N_e=N_e, seconds=0.0,
                               claimed_value=optnav.evaluate_rates(problem, rates).value)
