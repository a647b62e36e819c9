"""Solvers of the distance-profile problem, all behind :func:`solve`.

- :mod:`~optnav.solvers.registry`: the method registry and :func:`solve`;
- :mod:`~optnav.solvers.discrete`: the paper's class of piecewise-constant rates
  (``"brute"``: complete enumeration; ``"exact"``: the same optimum without it);
- :mod:`~optnav.solvers.continuous`: every admissible ``D(t)``, with a certified gap.
"""

from __future__ import annotations

from optnav.solvers.continuous import solve_continuous
from optnav.solvers.discrete import DISCRETE_METHODS, solve_discrete
from optnav.solvers.registry import METHODS, Method, method_family, register_method, solve

__all__ = [
    "DISCRETE_METHODS",
    "METHODS",
    "Method",
    "method_family",
    "register_method",
    "solve",
    "solve_continuous",
    "solve_discrete",
]
