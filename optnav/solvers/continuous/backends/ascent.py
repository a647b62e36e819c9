"""Bookkeeping shared by the convex-concave loops (cvxpy and direct Clarabel)."""

from __future__ import annotations

import math

import numpy as np

from optnav._types import FloatArray
from optnav.problem import DistanceProblem
from optnav.solvers.continuous.backends.result import LocalResult
from optnav.solvers.continuous.reduction import rate_limit, tent_risk

__all__ = ["Ascent"]


class Ascent:
    """The accepted iterates of a convex-concave loop.

    A step is accepted only if it raises the value and keeps the exact tent risk within the
    budget, so the accepted values ascend monotonically and every iterate is admissible.

    Parameters
    ----------
    problem : DistanceProblem
    x0 : (N+1,) ndarray
        Samples of an admissible start, metres.
    """

    def __init__(self, problem: DistanceProblem, x0: FloatArray) -> None:
        self.problem = problem
        self.x = np.asarray(x0, dtype=float).copy()
        self.value = math.fsum(problem.reception(self.x))
        self.values = [self.value]
        self.lam = math.nan
        self.converged = False

    def offer(self, x_new: FloatArray, lam_new: float, tol: float, solved: bool = True) -> bool:
        """Consider a subproblem's solution; return True when the loop should stop.

        The loop has *converged* only when the objective test is met on a subproblem the
        conic solver reports fully solved. An inaccurately solved one (Clarabel's
        ``AlmostSolved``, cvxpy's ``optimal_inaccurate``) may still supply an improving
        admissible iterate (checked here on the exact risk), but never convergence: when it
        does not improve, the loop stops *not* converged.

        Parameters
        ----------
        x_new : (N+1,) ndarray
            The subproblem's samples, metres (projected onto the rate/D1 polytope here).
        lam_new : float
            The subproblem's multiplier of the risk constraint.
        tol : float
            Stop when the relative improvement of ``sum P`` is below it.
        solved : bool, default True
            The subproblem was solved to the conic solver's full accuracy.
        """
        p = self.problem
        x_new = _clean(p, x_new)
        v_new = math.fsum(p.reception(x_new))
        if v_new <= self.value or math.fsum(tent_risk(p, x_new[:-1], x_new[1:])) > p.eps:
            if math.isnan(self.lam):
                self.lam = lam_new  # the multiplier at the (unchanged) current point
            self.converged = solved
            return True
        improvement = (v_new - self.value) / abs(self.value)
        self.x, self.value, self.lam = x_new, v_new, lam_new
        self.values.append(v_new)
        if improvement < tol and solved:
            self.converged = True
            return True
        return False

    def result(self, name: str, iterations: int, statuses: list[str]) -> LocalResult:
        """The loop's outcome; ``name`` (e.g. ``"clarabel"``) heads its message."""
        status = "converged" if self.converged else "stopped"
        last = statuses[-1] if statuses else "none"
        return LocalResult(
            x=self.x, fun=self.value, lam=self.lam, nit=iterations, success=self.converged,
            status=status, message=f"{name}:{status} (last status {last})",
            values=tuple(self.values), statuses=tuple(statuses),
        )


def _clean(p: DistanceProblem, x: FloatArray) -> FloatArray:
    """Project a solver's samples onto the rate/D1 polytope (tiny solver-tolerance violations)."""
    r = rate_limit(p)
    steps = np.clip(np.diff(x), -r, r)
    out = p.d0 + np.concatenate([[0.0], np.cumsum(steps)])
    if float(np.min(out)) < p.D1:  # clamp at D1 (then each step stays within the rate bound)
        for k in range(1, x.size):
            out[k] = max(p.D1, out[k - 1] + steps[k - 1])
    return out
