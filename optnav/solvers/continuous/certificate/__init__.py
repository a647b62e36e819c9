"""Rigorous upper bounds on the continuous optimum (the certificate).

- :mod:`~optnav.solvers.continuous.certificate.tangent`: the split-tent tangent bound and the
  grid dynamic programmes;
- :mod:`~optnav.solvers.continuous.certificate.lattice`: the budget-lattice bound.
"""
