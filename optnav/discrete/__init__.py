"""Old import path, kept for compatibility: use :mod:`optnav.solvers.discrete`."""

from __future__ import annotations

from optnav.solvers.discrete import DISCRETE_METHODS, solve_discrete

__all__ = ["DISCRETE_METHODS", "solve_discrete"]
