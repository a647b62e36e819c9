"""Direct Clarabel backend of the convex-concave loop: solver data built once, updated in place.

The subproblem of :mod:`~optnav.solvers.continuous.backends.cvxpy_loop` is written straight
into Clarabel's conic form ``min q.v  s.t.  A v + s = b, s in K`` with
``v = (x_0..x_N, t_0..t_N)``:

- zero cone: ``x_0 = d0``;
- non-negative cone: the ``2N`` rate rows, the ``N+1`` rows ``x_k >= D1``, the ``N+1`` rows
  ``t_k >= -log(D2)`` (the cut-off), and the linearised risk row
  ``sum_k (C(m^_{k-1}) + C(m^_k)) x_k / h + (s/h) sum_k w_k t_k <= eps - const``;
- one exponential cone per sample, ``(-t_k, 1, x_k)``: ``x_k >= exp(-t_k)``, i.e.
  ``t_k >= -log x_k``.

So ``t_k >= -log(min(x_k, D2))`` exactly (the D2 jump included). Between iterations only the
objective ``q``, the risk row's coefficients and its right-hand side change: they are passed to
``solver.update`` (presolve off), so the sparse matrix is assembled once, with no modelling
layer at any N (cvxpy's parametrised DPP path runs out of memory at N = 1e5).

OSQP is not used here: none of the subproblems is a QP (the certificate's chain LP has a
closed form, see :func:`optnav.solvers.continuous.certificate.tangent.chain_lp_bound`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import clarabel
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from optnav._types import FloatArray, IntArray
from optnav.errors import InvalidParameterError, SolverError
from optnav.problem import DistanceProblem
from optnav.solvers.continuous.backends.ascent import Ascent
from optnav.solvers.continuous.backends.result import LocalResult
from optnav.solvers.continuous.reduction import apex, rate_limit

__all__ = ["ccp_clarabel"]


@dataclasses.dataclass
class _ConicForm:
    """Clarabel's data of the subproblem, ``v = (x_0..x_N, t_0..t_N)`` (see the module text).

    Attributes
    ----------
    A : scipy.sparse.csc_matrix
        Constraint matrix, shape (rows, 2(N+1)), with explicit entries for every risk-row
        coefficient (so that updates keep its sparsity pattern).
    b : (rows,) ndarray
        Right-hand side; ``b[risk_row]`` is set per iteration.
    risk_row : int
        Row index of the linearised risk constraint.
    x_pos : (N+1,) int ndarray
        Positions in ``A.data`` of the risk row's ``x_k`` coefficients.
    cones : list
        Clarabel cones: zero (1), non-negative, then one exponential cone per sample.
    """

    A: Any
    b: FloatArray
    risk_row: int
    x_pos: IntArray
    cones: list[Any]


def _conic_form(p: DistanceProblem, s: float) -> _ConicForm:
    """Assemble the sparse conic data once (risk-row coefficients are placeholders).

    Parameters
    ----------
    p : DistanceProblem
    s : float
        Scale of the risk ``C(d) = s/d`` (units of risk per second times metres).
    """
    h, r, N = p.h, rate_limit(p), p.N
    n = N + 1
    w = np.full(n, 2.0)
    w[0] = w[-1] = 1.0
    kx = np.arange(n)
    kt = n + kx
    rows: list[NDArray[np.int64]] = []
    cols: list[NDArray[np.int64]] = []
    vals: list[FloatArray] = []
    b_parts: list[FloatArray] = []
    row = 0

    def add(rr: NDArray[np.int64], cc: NDArray[np.int64], vv: FloatArray) -> None:
        rows.append(rr)
        cols.append(cc)
        vals.append(vv)

    # zero cone: x_0 = d0
    add(np.array([0]), np.array([0]), np.array([1.0]))
    b_parts.append(np.array([p.d0]))
    row = 1
    # rate rows: x_{k+1} - x_k <= r and x_k - x_{k+1} <= r
    k = np.arange(N)
    for sign in (1.0, -1.0):
        rr = row + k
        add(rr, k + 1, np.full(N, sign))
        add(rr, k, np.full(N, -sign))
        b_parts.append(np.full(N, r))
        row += N
    # -x_k <= -D1 ; -t_k <= log(D2)
    add(row + kx, kx, -np.ones(n))
    b_parts.append(np.full(n, -p.D1))
    row += n
    add(row + kx, kt, -np.ones(n))
    b_parts.append(np.full(n, math.log(p.D2)))
    row += n
    # risk row (coefficients filled per iteration; explicit entries for every x_k and t_k)
    risk_row = row
    add(np.full(n, risk_row), kx, np.ones(n))
    add(np.full(n, risk_row), kt, (s / h) * w)
    b_parts.append(np.array([0.0]))
    row += 1
    n_nonneg = row - 1
    # exponential cones (-t_k, 1, x_k): rows 3k, 3k+1, 3k+2 after the non-negative block
    base = row + 3 * kx
    add(base, kt, np.ones(n))           # s1 = 0 - t_k
    add(base + 2, kx, -np.ones(n))      # s3 = 0 + x_k
    exp_b = np.zeros(3 * n)
    exp_b[1::3] = 1.0                   # s2 = 1
    b_parts.append(exp_b)
    row += 3 * n
    A = sp.csc_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(row, 2 * n)
    )
    A.sort_indices()
    # positions of the risk row's x coefficients in A.data (CSC: ordered by column)
    risk_pos = np.flatnonzero(A.indices == risk_row)
    risk_cols = np.repeat(np.arange(2 * n), np.diff(A.indptr))[risk_pos]
    cones = [clarabel.ZeroConeT(1), clarabel.NonnegativeConeT(n_nonneg)] + [
        clarabel.ExponentialConeT() for _ in range(n)
    ]
    return _ConicForm(A=A, b=np.concatenate(b_parts), risk_row=risk_row,
                      x_pos=risk_pos[risk_cols < n], cones=cones)


def _settings() -> Any:
    """Quiet Clarabel settings with presolve off (updates in place need the full pattern)."""
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.presolve_enable = False
    if hasattr(settings, "input_sparse_dropzeros"):
        settings.input_sparse_dropzeros = False
    return settings


def _linearise(p: DistanceProblem, s: float, form: _ConicForm, x_hat: FloatArray) -> FloatArray:
    """Write the risk majorant tangent at ``x_hat`` (N+1,) into ``form``; return ``A.data``.

    The majorant is ``[sum 2 s log(mc) - 2 Cm m^ + 2 Cm (x_k + x_{k+1} + r)/2]/h + (s/h) w.t``
    with ``m^`` the apexes of ``x_hat``, ``mc = min(m^, D2)`` and ``Cm = C(m^)``.
    """
    h, r, n = p.h, rate_limit(p), p.N + 1
    m_hat = apex(p, x_hat[:-1], x_hat[1:])
    mc = np.minimum(m_hat, p.D2)
    Cm = p.risk_rate(m_hat)
    coef = np.zeros(n)
    coef[:-1] += Cm / h
    coef[1:] += Cm / h
    const = float(np.sum(2.0 * s * np.log(mc) - 2.0 * Cm * m_hat + Cm * r)) / h
    data = form.A.data.copy()
    data[form.x_pos] = coef
    form.A.data = data
    form.b[form.risk_row] = p.eps - const
    return data


def ccp_clarabel(
    problem: DistanceProblem,
    x0: FloatArray,
    *,
    tol: float = 1e-9,
    max_iterations: int = 100,
    deadline: float = math.inf,
) -> LocalResult:
    """The convex-concave loop of :func:`~optnav.solvers.continuous.backends.cvxpy_loop.ccp`
    on Clarabel directly.

    Parameters
    ----------
    problem : DistanceProblem
        Its risk model must expose a ``reciprocal_scale`` (``C(d) = s/d`` below ``D2``).
    x0 : (N+1,) ndarray
        Samples of an admissible profile, metres.
    tol : float
        Stop when an iteration improves ``sum P`` by less than ``tol`` relative.
    max_iterations : int
        Subproblems solved at most.
    deadline : float
        ``time.perf_counter()`` deadline.

    Returns
    -------
    LocalResult
        As :func:`~optnav.solvers.continuous.backends.cvxpy_loop.ccp`, message headed
        ``"clarabel:"``.

    Raises
    ------
    InvalidParameterError
        When the risk model has no ``reciprocal_scale``.
    SolverError
        With Clarabel's status when a subproblem is neither ``Solved`` nor ``AlmostSolved``
        (an ``AlmostSolved`` subproblem never counts toward convergence: see
        :meth:`~optnav.solvers.continuous.backends.ascent.Ascent.offer`).
    """
    p = problem
    s = p.risk.reciprocal_scale
    if s is None:
        raise InvalidParameterError(
            "backend", "clarabel", "needs a risk model of the form s/d (use backend='newton')"
        )
    n = p.N + 1
    form = _conic_form(p, s)
    settings = _settings()
    P = sp.csc_matrix((2 * n, 2 * n))
    ascent = Ascent(p, x0)
    statuses: list[str] = []
    solver = None
    its = 0
    for _ in range(max_iterations):
        its += 1
        data = _linearise(p, s, form, ascent.x)
        q = np.concatenate([-p.reception.derivative(ascent.x), np.zeros(n)])
        if solver is None:
            solver = clarabel.DefaultSolver(P, q, form.A, form.b, form.cones, settings)
        else:
            solver.update(q=q, A=data, b=form.b)
        if math.isfinite(deadline):
            # Clarabel's own limit, set after its set-up (about 1 s at N = 6e4): one
            # subproblem cannot overrun the deadline
            left = deadline - time.perf_counter()
            if left <= 0 and its > 1:
                break
            settings.time_limit = max(1e-3, left)
            solver.update(settings=settings)
        sol = solver.solve()
        status = str(sol.status)
        statuses.append(status)
        if status == "MaxTime":
            break  # the deadline: the ascent keeps its best admissible iterate (not converged)
        if status not in ("Solved", "AlmostSolved"):
            raise SolverError("clarabel", status, "convex-concave subproblem not solved")
        v = np.asarray(sol.x, dtype=float)
        lam_new = float(np.asarray(sol.z)[form.risk_row])
        if (ascent.offer(v[:n], lam_new, tol, solved=status == "Solved")
                or time.perf_counter() > deadline):
            break
    return ascent.result("clarabel", its, statuses)
