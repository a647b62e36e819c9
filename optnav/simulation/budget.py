"""Per-window risk budgets ``eps``: the paper says only that eps is "selected carefully".

Every policy sees, for window ``k``, the window's *achievable risk range*

* ``r_min``: the risk of retreating at the full rate ``+h`` from the measured ``d0`` (the
  pointwise-highest admissible path, hence the smallest risk any profile can have, and a
  member of every discrete class);
* ``r_max``: the risk of the unconstrained best profile, the pointwise-lowest admissible path
  ``max(D1, d0 - h t)`` (it maximises every ``P(D(t_k))`` at once; no profile needs more),

both exact (closed form for the paper's ``C``) via :func:`optnav.evaluate.piece_risk`, and the
risks actually incurred in the earlier windows. Policies are frozen dataclasses with no hidden
state, so a simulation is reproducible from its configuration.

Default: :class:`FractionEps` with ``fraction = 0.5`` (the middle of the achievable range).
It is always feasible (``eps >= r_min`` by construction), it adapts to the distance measured
at each window start without mission-level tuning, and of the three families it is the one
that reproduces both of the paper's Scenario I observations (measured with the paper's
parameters, see docs/simulation.md): the separation decreases over the windows and NL1+NL2
receives more messages than NL1 alone. A fixed ``eps`` near ``T/d0`` (e.g. 0.95) instead makes
``d`` oscillate around its initial level (each window closes at its end, the next one has to
reopen) and can receive *fewer* messages than NL1; a mission budget spent evenly behaves like
a fixed ``eps`` when there is no noise. With the fraction rule ``eps`` rises as ``d`` falls
(the risk range moves up), and the separation settles just above ``D1``; smaller fractions
(0.42 - 0.45) slow the descent down.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

from optnav._validate import real
from optnav.errors import InvalidParameterError
from optnav.evaluate import piece_risk
from optnav.problem import DistanceProblem

__all__ = [
    "DEFAULT_POLICY",
    "PAPER_MISSION_RISK",
    "EpsPolicy",
    "FixedEps",
    "FractionEps",
    "MissionBudget",
    "closed_loop_policy",
    "policy_from_spec",
    "risk_range",
]

#: eps is never set below ``r_min * (1 + FEASIBLE_MARGIN)`` (so the retreat profile stays feasible).
FEASIBLE_MARGIN = 1e-9


def risk_range(problem: DistanceProblem) -> tuple[float, float]:
    """The achievable risk range ``(r_min, r_max)`` of one window (see the module docstring).

    Parameters
    ----------
    problem : DistanceProblem
        The window (its ``eps`` is ignored).

    Returns
    -------
    r_min, r_max : float
        Risk of the full-rate retreat and of the lowest admissible path.
    """
    d0, h, T, D1 = problem.d0, problem.h, problem.T, problem.D1
    r_min = float(piece_risk(problem, d0, d0 + h * T, T))
    t_hit = (d0 - D1) / h
    if t_hit >= T:
        r_max = float(piece_risk(problem, d0, d0 - h * T, T))
    else:
        r_max = float(piece_risk(problem, d0, D1, t_hit) + piece_risk(problem, D1, D1, T - t_hit))
    return r_min, max(r_min, r_max)


def _floor(eps: float, r_min: float) -> float:
    return max(eps, r_min * (1 + FEASIBLE_MARGIN), 1e-300)


@runtime_checkable
class EpsPolicy(Protocol):
    """What the simulation asks of a budget policy."""

    def choose(self, k: int, n_windows: int, r_min: float, r_max: float, spent: Sequence[float]) -> float:
        """``eps`` for window ``k`` (0-based) of ``n_windows``, given the window's range and the
        risks ``spent`` in windows ``0..k-1``."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """Plain data describing the policy."""
        ...


@dataclasses.dataclass(frozen=True)
class FixedEps:
    """The same ``eps`` in every window (raised to ``r_min`` where it would be infeasible).

    Parameters
    ----------
    eps : float
        Budget per window, > 0.
    """

    eps: float = 0.95

    def __post_init__(self) -> None:
        object.__setattr__(self, "eps", real("eps", self.eps, lo=0.0, lo_open=True))

    def choose(self, k: int, n_windows: int, r_min: float, r_max: float, spent: Sequence[float]) -> float:
        return _floor(float(self.eps), r_min)

    def to_dict(self) -> dict[str, Any]:
        return {"policy": "fixed", "eps": float(self.eps)}


@dataclasses.dataclass(frozen=True)
class FractionEps:
    """``eps = r_min + fraction * (r_max - r_min)``: a fixed position inside each window's range.

    Parameters
    ----------
    fraction : float, default 0.5
        In ``[0, 1]``: 0 retreats at full rate, 1 allows the unconstrained best profile.
    """

    fraction: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "fraction", real("fraction", self.fraction, lo=0.0, hi=1.0))

    def choose(self, k: int, n_windows: int, r_min: float, r_max: float, spent: Sequence[float]) -> float:
        return _floor(r_min + float(self.fraction) * (r_max - r_min), r_min)

    def to_dict(self) -> dict[str, Any]:
        return {"policy": "fraction", "fraction": float(self.fraction)}


@dataclasses.dataclass(frozen=True)
class MissionBudget:
    """A mission budget spread evenly over the windows, unused risk carried forward.

    Window ``k`` gets ``(total - sum(spent)) / (n_windows - k)``: what earlier windows did not
    use is shared among the remaining ones; an overdraft (a window forced above its share,
    e.g. by noise) is taken from them. Clipped to ``[r_min, r_max]``: below ``r_min`` nothing
    is feasible, above ``r_max`` extra budget changes nothing, so it is kept for later.

    Parameters
    ----------
    total : float
        Mission risk budget (sum over all windows), > 0.
    """

    total: float = 9.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "total", real("total", self.total, lo=0.0, lo_open=True))

    def choose(self, k: int, n_windows: int, r_min: float, r_max: float, spent: Sequence[float]) -> float:
        remaining = float(self.total) - float(sum(spent))
        share = remaining / max(1, n_windows - k)
        return _floor(min(share, r_max), r_min)

    def to_dict(self) -> dict[str, Any]:
        return {"policy": "mission", "total": float(self.total)}


#: The default policy of the paper's open-loop law (see the module docstring for why).
DEFAULT_POLICY = FractionEps(0.5)

#: The risk (seconds, ``sum_k integral C(D(t)) dt``) the paper's law (``FractionEps(0.5)``, exact
#: planner) realises over Scenario I's 10 windows without noise: 27.4847
#: (``tests/test_control.py`` recomputes it). The closed loop's mission budget per window is this
#: over 10 (:func:`closed_loop_policy`).
PAPER_MISSION_RISK = 27.485
#: Windows of the paper's mission (Scenario I's ``K``).
PAPER_WINDOWS = 10


def closed_loop_policy(n_windows: int) -> MissionBudget:
    """The closed loop's default budget: the paper's mission risk spread evenly, carried forward.

    ``MissionBudget(PAPER_MISSION_RISK * n_windows / PAPER_WINDOWS)``: the same total risk as the
    paper's noise-free law (27.485 for its 10 windows), not tied to where each window starts.
    Why: the fraction rule ties window ``k``'s eps to the distance the previous window ended
    at, and under noise the closed loop's reserve (kept back so that a window's realised risk
    stays within its eps) is lost each window; a mission budget carries what a window did not
    use to the next (docs/simulation.md section 13).

    Parameters
    ----------
    n_windows : int
        Windows of the mission ``K``, >= 1.
    """
    return MissionBudget(PAPER_MISSION_RISK * (n_windows / PAPER_WINDOWS))

_KINDS: dict[str, tuple[Callable[..., EpsPolicy], str]] = {
    "fixed": (FixedEps, "eps"),
    "fraction": (FractionEps, "fraction"),
    "mission": (MissionBudget, "total"),
}


def _kinds() -> dict[str, tuple[Callable[..., EpsPolicy], str]]:
    """:data:`_KINDS` plus ``"joint"`` (:class:`optnav.simulation.mission.JointBudget`, imported
    here: mission.py imports this module)."""
    from optnav.simulation.mission import JointBudget

    return {**_KINDS, "joint": (JointBudget, "total")}


def policy_from_spec(spec: str | Mapping[str, Any] | EpsPolicy) -> EpsPolicy:
    """Build a policy from ``"fixed:0.95"``, ``"fraction:0.5"``, ``"mission:9.5"``,
    ``"joint:27.5"`` (the mission planned jointly, :mod:`optnav.simulation.mission`) or a dict.

    Raises
    ------
    InvalidParameterError
        For an unknown policy name or a bad value.
    """
    if isinstance(spec, (FixedEps, FractionEps, MissionBudget)):
        return spec
    kinds = _kinds()
    if isinstance(spec, Mapping):
        data = dict(spec)
        name = data.pop("policy", None)
        if name not in kinds:
            raise InvalidParameterError("eps_policy", spec, f"policy must be one of {sorted(kinds)}")
        cls, _ = kinds[name]
        try:
            return cls(**data)
        except TypeError as exc:
            raise InvalidParameterError("eps_policy", spec, f"has invalid keys ({exc})") from exc
    if isinstance(spec, str):
        name, _, value = spec.partition(":")
        if name not in kinds:
            raise InvalidParameterError(
                "eps_policy", spec, f"must be one of {sorted(kinds)} as 'name:value'"
            )
        cls, _ = kinds[name]
        if not value:
            return cls()
        try:
            number = float(value)
        except ValueError as exc:
            raise InvalidParameterError("eps_policy", spec, "value after ':' must be a number") from exc
        return cls(number)
    if isinstance(spec, EpsPolicy):
        return spec
    raise InvalidParameterError("eps_policy", spec, "must be a policy, a 'name:value' string or a dict")
