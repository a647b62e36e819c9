"""Reference values of the paper's instance at (n_e, N_e) = (5, 5): optimum, rates and feasible count."""

import numpy as np

import optnav


def test_paper_reference_brute():
    plan = optnav.solve_discrete(optnav.paper_problem(), 5, 5, method="brute")
    assert abs(plan.value - 0.9484233723) < 1e-10
    np.testing.assert_allclose(plan.rates, [0.3, 0.3, -0.24, -0.24, -0.18])
    assert plan.info["feasible"] == 23364
    plan.verify()
