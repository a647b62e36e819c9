"""Continuous trajectory optimisation of ``D(t)`` with a certified global optimality gap.

- :mod:`~optnav.continuous.reduction`: the exact reduction to the ``N + 1`` sample values
  with the pairwise tent risk ``c(a, b)``;
- :mod:`~optnav.continuous.newton`: Lagrangian barrier Newton, O(N) per step (long horizons);
- :mod:`~optnav.continuous.ccp`: the convex-concave loop in cvxpy (reference, exact at ``D2``);
- :mod:`~optnav.continuous.certificate`: rigorous upper bounds (split-tent tangent bound,
  grid dynamic programme);
- :func:`solve_continuous`: the public entry point.
"""

from __future__ import annotations

from optnav.solvers.continuous.solve import BACKENDS, solve_continuous
from optnav.solvers.registry import register_method

register_method(
    "continuous", "continuous", solve_continuous,
    summary="global optimum over every admissible D(t), with a certified gap",
)

__all__ = ["BACKENDS", "solve_continuous"]
