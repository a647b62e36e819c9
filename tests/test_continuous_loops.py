"""Stopping rules of the convex-concave loops: AlmostSolved is not Solved."""

from __future__ import annotations

import numpy as np
import pytest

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


class _AlmostSolved:
    """Clarabel's solution with its status replaced by ``AlmostSolved``."""

    def __init__(self, sol: object) -> None:
        self._sol = sol
        self.status = "AlmostSolved"

    def __getattr__(self, name: str) -> object:
        return getattr(self._sol, name)


def _almost_solver(real: type) -> type:
    class Solver:  # the real solver, every status reported as AlmostSolved
        def __init__(self, *args: object) -> None:
            self._s = real(*args)

        def update(self, **kwargs: object) -> None:
            self._s.update(**kwargs)

        def solve(self) -> _AlmostSolved:
            return _AlmostSolved(self._s.solve())

    return Solver


def test_clarabel_loop_end_to_end_almost_solved_never_converges(monkeypatch: pytest.MonkeyPatch) -> None:
    """Through the whole Clarabel loop: the same subproblems, only reported AlmostSolved,
    end ``stopped`` (success False), while the real statuses end ``converged``."""
    from optnav.solvers.continuous.backends import clarabel_loop

    p, x0 = _start()
    good = clarabel_loop.ccp_clarabel(p, x0, tol=1e-4, max_iterations=50)
    assert good.success and good.status == "converged" and good.statuses[-1] == "Solved"
    monkeypatch.setattr(clarabel_loop.clarabel, "DefaultSolver",
                        _almost_solver(clarabel_loop.clarabel.DefaultSolver))
    bad = clarabel_loop.ccp_clarabel(p, x0, tol=1e-4, max_iterations=50)
    assert set(bad.statuses) == {"AlmostSolved"}
    assert not bad.success and bad.status == "stopped"
    # the objective test alone never ends it: it goes on past the converged run's count
    assert bad.nit > good.nit


def test_cvxpy_loop_end_to_end_inaccurate_never_converges(monkeypatch: pytest.MonkeyPatch) -> None:
    """The cvxpy loop: subproblems reported ``optimal_inaccurate`` stop it unconverged."""
    import cvxpy as cp

    from optnav.solvers.continuous.backends import cvxpy_loop

    p, x0 = _start()
    real = cvxpy_loop._solve

    def inaccurate(prob: object, solver: str, deadline: float = float("inf")) -> str:
        real(prob, solver, deadline)
        return str(cp.OPTIMAL_INACCURATE)

    monkeypatch.setattr(cvxpy_loop, "_solve", inaccurate)
    res = cvxpy_loop.ccp(p, x0, tol=1e-4, max_iterations=30, solver="CLARABEL")
    assert set(res.statuses) == {cp.OPTIMAL_INACCURATE}
    assert not res.success and res.status == "stopped"
