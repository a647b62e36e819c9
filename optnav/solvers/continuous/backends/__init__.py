"""Local solvers of the reduced continuous problem; each returns a :class:`LocalResult`.

- :mod:`~optnav.solvers.continuous.backends.newton`: Lagrangian barrier Newton, O(N) per step;
- :mod:`~optnav.solvers.continuous.backends.cvxpy_loop`: the convex-concave loop in cvxpy;
- :mod:`~optnav.solvers.continuous.backends.clarabel_loop`: the same loop on Clarabel directly.
"""
