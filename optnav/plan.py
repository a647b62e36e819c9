"""The one result type every planner returns, and its statuses."""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from optnav._types import FloatArray
from optnav.errors import InvalidParameterError, VerificationError
from optnav.evaluate import Evaluation, evaluate_path
from optnav.problem import DistanceProblem

__all__ = ["CERTIFIED", "Plan", "Status"]



class Status(enum.StrEnum):
    """How much is known about a plan's optimality.

    ``OPTIMAL``
        Certified global optimum of the searched class (exact search, or a rigorous upper
        bound within the requested gap).
    ``BRACKETED``
        Feasible, with a rigorous upper bound, but the gap is larger than requested (e.g. a
        time or size limit was hit).
    ``LOCAL``
        Feasible and locally optimal; no certificate.
    """

    OPTIMAL = "optimal"
    BRACKETED = "bracketed"
    LOCAL = "local"


#: Statuses that carry a rigorous upper bound.
CERTIFIED = frozenset({Status.OPTIMAL, Status.BRACKETED})


@dataclasses.dataclass(frozen=True, kw_only=True, eq=False)
class Plan:
    """A planned distance profile and what is known of it.

    Attributes
    ----------
    problem : DistanceProblem
    method : str
        ``"brute"``, ``"exact"``, ``"continuous"``, ...
    status : Status
    value : float
        ``sum_k P(D(t_k))``, recomputed by the independent evaluator.
    risk : float
        Exact risk integral of :meth:`path`, recomputed by the evaluator.
    seconds : float
        Wall-clock solve time, seconds.
    distance : (N+1,) ndarray
        ``D`` at the sample times ``k*T/N``, metres.
    knot_times, knot_values : (M,) ndarray
        Knots of the piecewise-linear path (seconds, metres).
    rates : (N_e,) ndarray or None
        For discrete plans, the rate on each of the ``N_e`` intervals (m/s, multiples of
        ``h/n_e``).
    n_e, N_e : int or None
        The discrete class searched (``None`` for continuous plans).
    upper_bound : float
        Rigorous upper bound on the optimum of the class the method addresses (``nan`` when
        no bound is known, status ``LOCAL``).
    iterations : int
        Solver iterations (outer iterations, labels, ... as the method defines).
    message : str
        Free-form detail (backend, fallbacks, limits hit).
    info : dict
        Method-specific numbers (counts, timings, backend statuses).
    """

    problem: DistanceProblem
    method: str
    status: Status
    value: float
    risk: float
    seconds: float
    distance: FloatArray
    knot_times: FloatArray
    knot_values: FloatArray
    rates: FloatArray | None = None
    n_e: int | None = None
    N_e: int | None = None
    upper_bound: float = math.nan
    iterations: int = 0
    message: str = ""
    info: dict[str, Any] = dataclasses.field(default_factory=dict)

    @property
    def gap(self) -> float:
        """Relative optimality gap ``(upper_bound - value) / value`` (``nan`` if no bound)."""
        if math.isnan(self.upper_bound):
            return math.nan
        if not self.value:  # a zero value: no gap only when the bound is zero too
            return 0.0 if self.upper_bound <= 1e-300 else math.inf
        return max(0.0, (self.upper_bound - self.value) / abs(self.value))

    @property
    def success(self) -> bool:
        """True when the plan is feasible (every plan returned is) and certified optimal."""
        return self.status is Status.OPTIMAL

    def path(self, t: ArrayLike) -> FloatArray:
        """``D`` at arbitrary times (seconds from the window start), the piecewise-linear path.

        Parameters
        ----------
        t : array_like
            Times in ``[0, T]``.

        Returns
        -------
        ndarray
            Same shape as ``t``, metres.
        """
        try:
            tt = np.asarray(t, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidParameterError("t", t, "must be finite times in [0, T]") from exc
        T = self.problem.T
        if not np.all(np.isfinite(tt)) or np.any(tt < -1e-9 * T) or np.any(tt > T * (1 + 1e-9)):
            raise InvalidParameterError("t", t, "must be finite times in [0, T]", context=f"T={T!r}")
        return np.interp(tt, self.knot_times, self.knot_values)

    def evaluate(self) -> Evaluation:
        """Recompute every number of the plan with the independent evaluator."""
        return evaluate_path(self.problem, self.knot_times, self.knot_values)

    def verify(self, *, rtol: float = 1e-9) -> Evaluation:
        """Re-check the plan; raise :class:`VerificationError` if anything is off.

        Checks feasibility (``D >= D1`` and risk ``<= eps`` within the evaluator's
        ``FEASIBILITY_RTOL = 1e-12`` relative, ``|dD/dt| <= h`` within its ``RATE_RTOL =
        1e-9``, each plus the rounding of the knots, a few ulp: the documented feasibility
        tolerances of every plan, see :func:`~optnav.evaluate.evaluate_path`; the rate
        bound), that the reported value matches the evaluator's to ``rtol`` relative, the risk
        to ``rtol`` of ``max(risk, eps)``, that the sampled distances match (``rtol``
        relative), that discrete rates lie on the grid ``j*h/n_e``, and that
        ``upper_bound >= value``. Every tolerance is relative, so the verdict does not depend
        on the units.
        """
        ev = self.evaluate()
        problems = list(ev.violations)
        if abs(ev.value - self.value) > rtol * max(1.0, abs(ev.value)):
            problems.append(f"reported value {self.value!r} != evaluated {ev.value!r}")
        # risk relative to the budget, distances relative to the largest sample: unit-free
        if abs(ev.risk - self.risk) > rtol * max(abs(ev.risk), self.problem.eps):
            problems.append(f"reported risk {self.risk!r} != evaluated {ev.risk!r}")
        scale = float(np.max(np.abs(ev.distance))) if ev.distance.size else 0.0
        if self.distance.shape != ev.distance.shape or not np.allclose(
            self.distance, ev.distance, rtol=rtol, atol=1e-12 * scale
        ):
            problems.append("reported distance samples differ from the path")
        if self.rates is not None and self.n_e is not None:
            steps = self.rates * self.n_e / self.problem.h
            if np.any(np.abs(steps - np.round(steps)) > 1e-9) or np.any(np.abs(steps) > self.n_e + 1e-9):
                problems.append("rates are not on the grid j*h/n_e, |j| <= n_e")
        if not math.isnan(self.upper_bound) and self.upper_bound < ev.value * (1 - rtol):
            problems.append(f"upper bound {self.upper_bound!r} < value {ev.value!r}")
        if problems:
            raise VerificationError(f"{self.method} plan failed verification: " + "; ".join(problems))
        return ev

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: value, risk, rates, distance, status, method, seconds, bound, gap."""

        def num(x: float) -> float | None:
            return None if x is None or not math.isfinite(x) else float(x)

        out: dict[str, Any] = {
            "method": self.method,
            "status": str(self.status),
            "value": float(self.value),
            "risk": float(self.risk),
            "seconds": float(self.seconds),
            "upper_bound": num(self.upper_bound),
            "gap": num(self.gap),
            "iterations": int(self.iterations),
            "rates": None if self.rates is None else [float(r) for r in self.rates],
            "n_e": self.n_e,
            "N_e": self.N_e,
            "distance": [float(x) for x in self.distance],
            "knot_times": [float(x) for x in self.knot_times],
            "knot_values": [float(x) for x in self.knot_values],
            "message": self.message,
        }
        return out

    def __repr__(self) -> str:
        return (
            f"Plan(method={self.method!r}, status={self.status.value!r}, value={self.value:.10g}, "
            f"risk={self.risk:.10g}, upper_bound={self.upper_bound:.10g}, seconds={self.seconds:.3g})"
        )
