"""Old import path, kept for compatibility: use :mod:`optnav.solvers.continuous`."""

from __future__ import annotations

from optnav.solvers.continuous import BACKENDS, solve_continuous

__all__ = ["BACKENDS", "solve_continuous"]
