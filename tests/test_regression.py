"""Pinned numbers of the paper's instance: any refactoring must leave them unchanged.

The values were recorded from the code before the package was reorganised (issue: one layout
that shows the architecture). They pin the paper window's discrete and continuous plans,
Scenario I's expected messages (NL1+NL2 against NL1 alone), and one Theorem 1 table.
"""

from __future__ import annotations

import numpy as np
import pytest

import optnav
from optnav.studies.convergence import convergence_study

REL = 1e-12  # same machine kind, same code path: the numbers agree to rounding


def test_paper_window_discrete_plans_pinned() -> None:
    problem = optnav.paper_problem()
    plan = optnav.solve(problem, method="exact", n_e=5, N_e=5)
    assert plan.status == "optimal"
    assert plan.value == pytest.approx(0.9484233723060919, rel=REL)
    assert plan.risk == pytest.approx(0.9499746558502918, rel=REL)
    np.testing.assert_allclose(plan.rates, [0.3, 0.3, -0.24, -0.24, -0.18], rtol=0, atol=1e-15)
    plan10 = optnav.solve(problem, method="exact", n_e=10, N_e=10)
    assert plan10.value == pytest.approx(0.948621753963111, rel=REL)
    np.testing.assert_allclose(
        plan10.rates, [0.3, 0.3, 0.3, 0.3, -0.09, -0.3, -0.3, -0.27, -0.3, -0.27], rtol=0, atol=1e-15
    )


def test_paper_window_continuous_plan_pinned() -> None:
    plan = optnav.solve(optnav.paper_problem(), method="continuous", tol=1e-6)
    assert plan.status == "optimal"
    assert plan.value == pytest.approx(0.9491516309261888, rel=1e-10)
    assert plan.upper_bound == pytest.approx(0.9491516309925252, rel=1e-10)
    assert plan.risk <= 0.95 * (1 + 1e-12)
    np.testing.assert_allclose(
        plan.path(np.array([0.0, 12.5, 30.0, 50.0])),
        [50.0, 52.93091392371955, 53.72603743126474, 50.23637278077476],
        rtol=1e-8,
    )


@pytest.mark.slow
def test_scenario_one_messages_pinned() -> None:
    summary = optnav.simulate(optnav.scenario(1)).summary()
    assert summary["messages_expected_nl1_nl2"] == pytest.approx(25.5158751043532, rel=1e-9)
    assert summary["messages_expected_nl1"] == pytest.approx(9.344942792665663, rel=1e-9)
    assert summary["min_distance"] == pytest.approx(10.451621727790423, rel=1e-9)


def test_theorem_one_table_pinned() -> None:
    table = convergence_study(
        optnav.paper_problem(), (1, 2, 4), (1, 5, 10), method="exact", time_limit_per_cell=None
    )
    assert list(table["status"]) == ["optimal"] * 9
    expected = [
        0.8737920968864464, 0.9296192851372391, 0.9296192851372391,
        0.9477656815757263, 0.9481015585616727, 0.948308104739109,
        0.9482046563198311, 0.9482456576824123, 0.9484932229028501,
    ]
    np.testing.assert_allclose(table["V"].to_numpy(float), expected, rtol=REL)
    assert table["V_star"].iloc[0] == pytest.approx(0.9491516309261888, rel=1e-10)
    assert table["V_star_upper"].iloc[0] == pytest.approx(0.9491516309925252, rel=1e-10)
