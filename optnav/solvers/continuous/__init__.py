"""Continuous trajectory optimisation of ``D(t)`` with a certified global optimality gap.

- :mod:`~optnav.solvers.continuous.reduction`: the exact reduction to the ``N + 1`` sample
  values with the pairwise tent risk ``c(a, b)``;
- :mod:`~optnav.solvers.continuous.backends`: the local solvers (Lagrangian barrier Newton,
  O(N) per step; the convex-concave loop in cvxpy and on Clarabel directly, exact at ``D2``),
  each returning a :class:`~optnav.solvers.continuous.backends.result.LocalResult`;
- :mod:`~optnav.solvers.continuous.certificate`: rigorous upper bounds (split-tent tangent
  bound, grid and lattice dynamic programmes) and
  :func:`~optnav.solvers.continuous.certificate.certify`, the order they are tried in;
- :func:`solve_continuous` (:mod:`~optnav.solvers.continuous.solve`): the public entry point.
"""

from __future__ import annotations

from optnav.solvers.continuous.solve import BACKENDS, solve_continuous
from optnav.solvers.registry import register_method

register_method(
    "continuous", "continuous", solve_continuous,
    summary="global optimum over every admissible D(t), with a certified gap",
    verifies=True,  # solve_continuous verifies its plan
)

__all__ = ["BACKENDS", "solve_continuous"]
