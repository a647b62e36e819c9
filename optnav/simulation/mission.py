"""Mission-level budgets: the windows planned jointly instead of one at a time (issue 11).

Why per-window planning loses. Window ``k`` ends where window ``k + 1`` starts, so a plan that
is optimal for its own window can be myopic: it is free to end wherever its own messages are
best, and the windows after it inherit that end. With a budget spread evenly
(:class:`~optnav.simulation.budget.MissionBudget`) or a fixed fraction of each window's range
(:class:`~optnav.simulation.budget.FractionEps`) no window knows what the others will need.

:class:`JointBudget` plans the rest of the mission as one profile: at the start of window ``k``
it solves the continuous problem (:func:`optnav.solve`, method ``"continuous"``) over the
remaining ``K - k`` windows, ``(K - k) T`` seconds and ``(K - k) N`` samples, from the measured
distance, with the mission budget left (``total`` minus the risk measured in the earlier
windows). The risk that joint profile spends inside window ``k`` (exact, piece by piece) is
window ``k``'s ``eps``; the window is then planned as before by the chosen planner (any method
of :data:`optnav.METHODS`) within that ``eps``. So

* every window keeps the per-window constraint: its realised risk is checked against the
  ``eps`` the mission assigned to it;
* the windows together never plan to spend more than ``total`` (risk a window does not use
  stays in the mission; the next joint plan redistributes it);
* the joint profile is a local optimum of the mission problem with a certified upper bound
  (``plan.upper_bound``), not a proven global optimum.

By default the joint plan is solved once, at the first window, and each later window gets the
joint plan's risk up to its end less the risk measured so far (unused risk carried forward,
an overdraft taken back); ``replan=True`` re-solves it at every window start instead,
warm-started from the previous joint plan's remainder. Each joint solve is capped by
``time_limit`` seconds if given (its best profile so far is used when the limit is reached;
the run then depends on the machine's load, so the default has no limit).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from optnav._types import FloatArray
from optnav._validate import real
from optnav.errors import InfeasibleError, OptnavError
from optnav.evaluate import piece_risk
from optnav.problem import DistanceProblem

__all__ = ["JointBudget", "MissionState", "joint_problem", "mission_eps", "segment_risk"]

#: eps is never set below ``r_min * (1 + FEASIBLE_MARGIN)`` (as in :mod:`optnav.simulation.budget`).
FEASIBLE_MARGIN = 1e-9


@dataclasses.dataclass(frozen=True)
class JointBudget:
    """A mission risk budget ``total`` allocated to the windows by a joint plan of the mission.

    Parameters
    ----------
    total : float
        Mission risk budget, the bound on the sum over all windows of ``integral C(d) dt``
        (seconds), > 0.
    replan : bool, default False
        Re-solve the joint plan at every window start (from the measured distance, with the
        budget left, warm-started); ``False`` (measured better and 3-4 times faster in
        Scenario I, docs/simulation.md section 13) solves it once at the first window and
        carries the difference between planned and measured risk forward.
    time_limit : float or None, default None
        Seconds per joint solve (``None``: no limit). A limit makes the run depend on the
        machine's load (the best profile found so far is used), so by default there is none:
        a run is then reproducible from its configuration.
    """

    total: float = 27.5
    replan: bool = False
    time_limit: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "total", real("total", self.total, lo=0.0, lo_open=True))
        if self.time_limit is not None:
            object.__setattr__(
                self, "time_limit", real("time_limit", self.time_limit, lo=0.0, lo_open=True)
            )
        object.__setattr__(self, "replan", bool(self.replan))

    def choose(self, k: int, n_windows: int, r_min: float, r_max: float, spent: Sequence[float]) -> float:
        """Without the window's problem: the even share of the budget left (as ``MissionBudget``).

        The simulation calls :func:`mission_eps` instead, which plans the mission jointly.
        """
        share = (float(self.total) - float(sum(spent))) / max(1, n_windows - k)
        return max(min(share, r_max), r_min * (1 + FEASIBLE_MARGIN), 1e-300)

    def to_dict(self) -> dict[str, Any]:
        return {
            "policy": "joint", "total": float(self.total), "replan": self.replan,
            "time_limit": None if self.time_limit is None else float(self.time_limit),
        }


@dataclasses.dataclass
class MissionState:
    """What a run remembers between windows under :class:`JointBudget`.

    Attributes
    ----------
    times, values : (M,) ndarray or None
        Knots of the last joint plan (seconds from its window's start, metres).
    planned : list of float
        The ``eps`` assigned to each window so far.
    solves, seconds : int, float
        Joint solves and their wall time.
    values_joint, bounds_joint : list of float
        Each joint plan's value (expected messages over the rest of the mission) and upper bound.
    """

    times: FloatArray | None = None
    values: FloatArray | None = None
    planned: list[float] = dataclasses.field(default_factory=list)
    solves: int = 0
    seconds: float = 0.0
    values_joint: list[float] = dataclasses.field(default_factory=list)
    bounds_joint: list[float] = dataclasses.field(default_factory=list)


def joint_problem(window: DistanceProblem, n_left: int, eps: float) -> DistanceProblem:
    """The rest of the mission as one problem: ``n_left`` windows like ``window`` back to back.

    Parameters
    ----------
    window : DistanceProblem
        The current window (its ``d0``, floor ``D1``, models; ``rate_bound`` is dropped: the
        joint plan only splits the budget, the window's own plan keeps the bound).
    n_left : int
        Windows left, including the current one, >= 1.
    eps : float
        Mission budget left, > 0.
    """
    return window.replace(T=window.T * n_left, N=window.N * n_left, eps=eps, rate_bound=None)


def segment_risk(problem: DistanceProblem, times: FloatArray, values: FloatArray, t_end: float) -> float:
    """Exact risk of the piecewise-linear profile ``(times, values)`` over ``[times[0], t_end]``.

    Parameters
    ----------
    problem : DistanceProblem
        Supplies ``C`` and ``D2``.
    times, values : (M,) ndarray
        Knots, seconds (increasing) and metres.
    t_end : float
        End of the segment, seconds.

    Returns
    -------
    float
        ``integral C(D(t)) dt`` over the segment.
    """
    t = np.asarray(times, dtype=float)
    x = np.asarray(values, dtype=float)
    inside = t < t_end
    tt = np.append(t[inside], t_end)
    xx = np.append(x[inside], np.interp(t_end, t, x))
    dur = np.diff(tt)
    keep = dur > 0
    return float(np.sum(piece_risk(problem, xx[:-1][keep], xx[1:][keep], dur[keep])))


def _solve_joint(
    policy: JointBudget, window: DistanceProblem, n_left: int, eps_left: float, state: MissionState
) -> tuple[FloatArray, FloatArray] | None:
    """Knots of the joint plan of the rest of the mission, or None if no plan is possible."""
    import time

    from optnav.solvers import solve

    problem = joint_problem(window, n_left, eps_left)
    opts: dict[str, Any] = {}
    if policy.time_limit is not None:
        opts["time_limit"] = float(policy.time_limit)
    start = None
    if state.times is not None and state.values is not None:
        # the previous joint plan's remainder, from the measured distance on: a warm start
        samples = np.interp(window.T + problem.times, state.times, state.values)
        samples = samples - samples[0] + problem.d0
        start = np.maximum(samples, problem.D1)
    t0 = time.perf_counter()
    try:
        try:
            plan = solve(problem, method="continuous", start=start, **opts)
        except OptnavError:
            if start is None:
                raise
            plan = solve(problem, method="continuous", **opts)
    except InfeasibleError:
        return None
    finally:
        state.seconds += time.perf_counter() - t0
        state.solves += 1
    state.values_joint.append(float(plan.value))
    state.bounds_joint.append(float(plan.upper_bound) if plan.upper_bound is not None else math.nan)
    return np.asarray(plan.knot_times, dtype=float), np.asarray(plan.knot_values, dtype=float)


def mission_eps(
    policy: JointBudget, window: DistanceProblem, k: int, n_windows: int, r_min: float,
    spent: Sequence[float], state: MissionState,
) -> tuple[float, str]:
    """Window ``k``'s ``eps`` under :class:`JointBudget`, and a note (empty if none).

    Parameters
    ----------
    policy : JointBudget
    window : DistanceProblem
        Window ``k`` from the measured distance (its ``eps`` is ignored).
    k, n_windows : int
        Window number (0-based) and number of windows.
    r_min : float
        The window's least achievable risk (the full-rate retreat), seconds.
    spent : sequence of float
        Risk measured in windows ``0..k-1``.
    state : MissionState
        The run's mission memory (updated).

    Returns
    -------
    eps : float
        The risk of the joint plan inside window ``k`` (with ``replan=False``: the joint plan's
        risk up to the window's end less the risk measured so far, so what earlier windows left
        unused is carried forward and an overdraft taken back), at least ``r_min (1 + 1e-9)``.
    note : str
    """
    n_left = max(1, n_windows - k)
    eps_left = float(policy.total) - float(sum(spent))
    floor = r_min * (1 + FEASIBLE_MARGIN)
    note = ""
    if policy.replan or state.times is None:
        try:
            knots = _solve_joint(policy, window, n_left, eps_left, state) if eps_left > floor else None
        except OptnavError as exc:  # e.g. TimeLimitError: no joint plan, the even share instead
            eps = policy.choose(k, n_windows, r_min, math.inf, spent)
            state.planned.append(eps)
            return eps, f"joint solve failed ({type(exc).__name__}): the even share {eps:.6g} of what is left"
        if knots is None:
            state.times = state.values = None
            state.planned.append(floor)
            return floor, (
                f"mission budget left {eps_left:.6g} below the least risk of the remaining windows: retreat"
            )
        state.times, state.values = knots
        eps = segment_risk(window, state.times, state.values, window.T)
    else:
        assert state.times is not None and state.values is not None
        # the joint plan's risk up to the window's end, less what the earlier windows spent:
        # its share plus what they left unused (or minus what they overdrew)
        t_end = (k + 1) * window.T
        eps = segment_risk(window, state.times, state.values, t_end) - float(sum(spent))
    if eps < floor:
        note = f"joint plan's share {eps:.6g} below the window's least risk, raised to {floor:.6g}"
        eps = floor
    state.planned.append(eps)
    return eps, note
