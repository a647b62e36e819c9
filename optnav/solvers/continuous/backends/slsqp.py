"""A dense local polish of short horizons: SLSQP on the N+1 reduction.

The Newton backend follows one barrier path from its start and the corridor polish searches a
lattice within a few rate steps of a profile; neither leaves the basin it starts in. On short
horizons (``N <= SLSQP_MAX_N``) a dense sequential quadratic programme is cheap and reaches
the continuous local optimum of whatever basin its start lies in: maximise ``sum_k P(x_k)``
over ``x_1..x_N`` (``x_0 = d0``) subject to ``|x_{k+1} - x_k| <= h delta``, ``x_k >= D1`` and
the exact tent risk ``<= eps`` (analytic gradients: :func:`~.reduction.tent_risk_gradient` and
the reception's derivative). It is a primal only: the answer is repaired (rates, ``D1``, budget)
and kept by the caller when it is better; it is never called optimal by itself.

On a piecewise-linear table risk at N = 100 (long ``T``) the best answer of the other routes
holds 0.4 % below the optimum's basin (it dips before approaching; the optimum retreats
first): the budget lattice's path, polished in a corridor and then here, reaches it.
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np

from optnav._types import FloatArray
from optnav.problem import DistanceProblem
from optnav.solvers.continuous.reduction import (
    rate_limit,
    repair,
    tent_risk,
    tent_risk_gradient,
)

__all__ = ["SLSQP_MAX_N", "slsqp_polish"]

#: Longest horizon (samples) the dense polish is tried on: its quadratic programmes are dense
#: in ``N`` (N = 100: about 25 ms an iteration, 2.5 s for 100).
SLSQP_MAX_N = 120


def slsqp_polish(p: DistanceProblem, x: FloatArray, *, max_iter: int = 200,
                 deadline: float = math.inf) -> tuple[FloatArray, float] | None:
    """SLSQP from an admissible profile; the repaired result and its ``sum P``.

    Parameters
    ----------
    p : DistanceProblem
    x : (N+1,) ndarray
        The start, metres (admissible or nearly: it is only a start).
    max_iter : int
        SLSQP iterations at most.
    deadline : float
        ``time.perf_counter()`` value: the iterations stop at the first check past it (the
        last iterate is still repaired and returned).

    Returns
    -------
    tuple or None
        ``(x, value)``: samples (N+1,), metres, admissible (``repair``), and their ``sum P``;
        ``None`` when ``N`` exceeds :data:`SLSQP_MAX_N`, the deadline has passed, or SLSQP
        raised.
    """
    from scipy.optimize import minimize

    N = p.N
    if N > SLSQP_MAX_N or N < 1 or time.perf_counter() > deadline:
        return None
    r = rate_limit(p)
    d0 = float(p.d0)

    def full(y: FloatArray) -> FloatArray:
        return np.concatenate([[d0], y])

    def objective(y: FloatArray) -> tuple[float, FloatArray]:
        return (-float(np.sum(p.reception(y))) - float(p.reception(np.array([d0]))[0]),
                -np.asarray(p.reception.derivative(y), float))

    def budget(y: FloatArray) -> float:
        z = full(y)
        return float(p.eps - np.sum(tent_risk(p, z[:-1], z[1:])))

    def budget_jac(y: FloatArray) -> FloatArray:
        z = full(y)
        ga, gb = tent_risk_gradient(p, z[:-1], z[1:])
        g = np.zeros(N + 1)
        g[:-1] += ga
        g[1:] += gb
        return -g[1:]

    # rate rows: r - (x_{k+1} - x_k) >= 0 and r + (x_{k+1} - x_k) >= 0, with x_0 = d0
    D = np.zeros((N, N))
    D[np.arange(N), np.arange(N)] = 1.0
    D[np.arange(1, N), np.arange(N - 1)] = -1.0
    shift = np.zeros(N)
    shift[0] = d0
    cons = [{"type": "ineq", "fun": budget, "jac": budget_jac},
            {"type": "ineq", "fun": lambda y: r - (D @ y - shift), "jac": lambda y: -D},
            {"type": "ineq", "fun": lambda y: r + (D @ y - shift), "jac": lambda y: D}]

    def stop(_y: FloatArray) -> None:
        if time.perf_counter() > deadline:
            raise StopIteration

    y0 = np.maximum(np.asarray(x, float)[1:], p.D1)
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            res = minimize(objective, y0, jac=True, method="SLSQP", constraints=cons,
                           bounds=[(p.D1, None)] * N, callback=stop,
                           options={"maxiter": int(max_iter), "ftol": 1e-14})
    except (ValueError, ArithmeticError, np.linalg.LinAlgError):
        return None
    y = np.asarray(res.x, float)
    if not np.all(np.isfinite(y)):
        return None
    z = repair(p, full(y))
    return z, math.fsum(p.reception(z))
