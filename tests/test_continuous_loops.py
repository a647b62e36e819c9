"""Stopping rules of the convex-concave loops: AlmostSolved is not Solved."""

from __future__ import annotations

import numpy as np

import optnav
from optnav.solvers.continuous.backends.ascent import Ascent
from optnav.solvers.continuous.reduction import retreat_profile


def _start() -> tuple[optnav.DistanceProblem, np.ndarray]:
    p = optnav.paper_problem().replace(N=20)
    return p, retreat_profile(p)


def test_non_improving_inaccurate_subproblem_is_not_convergence() -> None:
    p, x0 = _start()
    a = Ascent(p, x0)
    assert a.offer(x0, 1.0, 1e-9, solved=False)  # stops ...
    assert not a.converged  # ... but not converged
    assert a.result("clarabel", 1, ["AlmostSolved"]).status == "stopped"


def test_non_improving_solved_subproblem_is_convergence() -> None:
    p, x0 = _start()
    a = Ascent(p, x0)
    assert a.offer(x0, 1.0, 1e-9, solved=True)
    assert a.converged


def test_small_improvement_needs_a_solved_subproblem() -> None:
    p, x0 = _start()
    x1 = x0.copy()
    x1[1:] -= 1e-9 * np.arange(1, x0.size)  # a tiny admissible improvement (closer)
    a = Ascent(p, x0)
    assert not a.offer(x1, 1.0, 1e-3, solved=False)  # accepted, the loop goes on
    assert a.value > optnav.paper_problem().replace(N=20).reception(x0).sum() - 1e-15
    b = Ascent(p, x0)
    assert b.offer(x1, 1.0, 1e-3, solved=True) and b.converged
