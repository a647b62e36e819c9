"""Rigorous upper bounds on the continuous optimum (the certificate).

- :mod:`~optnav.solvers.continuous.certificate.bound`: :class:`Bound`, the result of every bound;
- :mod:`~optnav.solvers.continuous.certificate.tangent`: the split-tent tangent bound (any N);
- :mod:`~optnav.solvers.continuous.certificate.grid`: the grid dynamic programmes (Lagrangian
  and budget), small N, any non-increasing models;
- :mod:`~optnav.solvers.continuous.certificate.lattice`: the budget-lattice bound and primal
  lattice path (numba);
- :mod:`~optnav.solvers.continuous.certificate.band` and
  :mod:`~optnav.solvers.continuous.certificate.tube`: band DP bounds linear in the grid size
  (any N, second-order cell corrections from the models' derivative bounds);
- :mod:`~optnav.solvers.continuous.certificate.lagrange`: the long-horizon Lagrangian
  certificate (multiplier search, splices, Newton polish);
- :mod:`~optnav.solvers.continuous.certificate.jump`: the jump-class bound (windows crossing
  ``D2``, small N);
- :mod:`~optnav.solvers.continuous.certificate.switch` and
  :mod:`~optnav.solvers.continuous.certificate.phases`: the mode-class bound and the phase
  profiles (long horizons reaching ``D2``);
- :mod:`~optnav.solvers.continuous.certificate.corridor`: the exact lattice polish of a
  profile in a corridor around it (primal, long horizons);
- :mod:`~optnav.solvers.continuous.certificate.tent_dp`: the kernels of the exact Lagrangian
  DP over lattice paths that the band DP start and the corridor share;
- :mod:`~optnav.solvers.continuous.certificate.policy`: :func:`certify`, which bounds are
  tried in which order.
"""

from __future__ import annotations

from optnav.solvers.continuous.certificate.bound import Bound
from optnav.solvers.continuous.certificate.grid import budget_grid_bound, grid_bound
from optnav.solvers.continuous.certificate.lattice import HAVE_NUMBA, lattice_budget
from optnav.solvers.continuous.certificate.policy import Certificate, certify
from optnav.solvers.continuous.certificate.tangent import chain_lp_bound, split_tangent_bound

__all__ = [
    "HAVE_NUMBA",
    "Bound",
    "Certificate",
    "budget_grid_bound",
    "certify",
    "chain_lp_bound",
    "grid_bound",
    "lattice_budget",
    "split_tangent_bound",
]
