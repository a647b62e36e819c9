"""The closed loop inside a window: replanning (MPC), distance feedback, LOS guidance, barrier.

:class:`ClosedLoopConfig` switches it on (``ScenarioConfig.closed_loop``; ``None`` keeps the
paper's open-loop NL2 within each window). At every integrator step of a window the USV

1. measures ``d`` and the along/cross-track separations (the true ones, or those of the
   Kalman estimate of the AUV, :mod:`optnav.navigation.estimation`);
2. every ``replan_period`` seconds re-plans the rest of the window from the measured ``d``
   with the budget left, ``eps - risk spent so far - reserve`` (:meth:`Replanner.replan`,
   through :func:`optnav.solve`, warm-started where the method takes ``start``);
3. asks NL2 for the rate ``e + k (D - d)`` (clipped to ``[-h, h]``) with the heading-aware
   NL2 of :func:`optnav.navigation.guidance.nl2_speed_heading`;
4. passes the speed through the barrier filter of :mod:`optnav.navigation.safety`
   (``d >= D_safe = D1 + margin``, the margin from the noise variances and the USV's speed
   authority: :func:`tube_margin`); the planner plans with ``D1`` raised to the same
   ``D_safe`` (a tightened constraint), so plan and filter agree;
5. steers its heading to the LOS reference that drives the cross-track offset to
   ``cross_ref`` (:func:`optnav.navigation.guidance.los_heading`).
"""

from __future__ import annotations

import dataclasses
import math
from statistics import NormalDist
from typing import Any

import numpy as np

from optnav._validate import real
from optnav.errors import InfeasibleError, InvalidParameterError, OptnavError
from optnav.navigation.safety import range_rate_variance, risk_reserve, tube_margin
from optnav.problem import DistanceProblem
from optnav.simulation.budget import risk_range
from optnav.solvers import METHODS, solve

__all__ = ["ClosedLoopConfig", "Replanner", "safety_margin"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class ClosedLoopConfig:
    """Settings of the closed loop within a window (see the module docstring).

    Attributes
    ----------
    replan_period : float or None
        Seconds between re-plans (a multiple of ``T/N``); ``None`` = plan once per window.
    replan_tolerance : float
        Re-solve only when ``|d - D| >`` this (m) or the risk spent runs ahead of the plan;
        ``0`` re-solves at every period.
    feedback_gain : float
        Gain ``k`` of the distance feedback ``e + k (D - d)``, 1/s.
    lookahead : float or None
        LOS look-ahead distance, metres; ``None`` = the paper's heading law (8) to ``theta0``.
    cross_ref : float
        Planned horizontal cross-track offset, metres.
    max_angle : float
        Largest departure of the LOS heading from ``theta0``, radians.
    safety : bool
        Apply the barrier filter (and plan with ``D1`` raised to ``D_safe``).
    barrier_gain : float
        ``gamma`` of the barrier, 1/s.
    p_fail : float
        Probability that a run goes below ``D1`` the tube is sized for (per run, not per
        excursion: :func:`optnav.navigation.safety.tube_margin`).
    margin : float or None
        Fixed margin ``D_safe - D1`` (m) instead of the tube's.
    risk_z : float or None
        Quantile of the risk reserve; ``None`` = the normal quantile of a per-window failure
        probability ``p_fail / K`` (4.26 for ``p_fail = 1e-4``, ``K = 10``).
    governor_slack : float
        The risk governor opens the distance at full authority once the budget left is within
        ``governor_slack (r_max - r_min)`` of the least achievable risk ``r_min``.
    observer_tau : float or None
        Time constant (s) of the range-rate disturbance observer; ``None`` = ``3 dt`` when the
        noise is held, off when it is drawn every step (white noise is not predictable);
        ``0`` = off.
    estimation : bool
        The USV knows the AUV only from received messages and the modem's range (Kalman
        filter, :mod:`optnav.navigation.estimation`).
    position_std, range_std : float
        Std of the position a message reports and of the modem's range, metres.
    """

    replan_period: float | None = 1.0
    replan_tolerance: float = 0.5
    feedback_gain: float = 1.0
    lookahead: float | None = 25.0
    cross_ref: float = 0.0
    max_angle: float = 0.5
    safety: bool = True
    barrier_gain: float = 1.0
    p_fail: float = 1e-4
    margin: float | None = None
    risk_z: float | None = None
    governor_slack: float = 0.0
    observer_tau: float | None = None
    estimation: bool = False
    position_std: float = 1.0
    range_std: float = 0.5

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in ("replan_tolerance", "feedback_gain", "cross_ref", "governor_slack"):
            lo = None if name == "cross_ref" else 0.0
            set_(self, name, real(name, getattr(self, name), lo=lo))
        for name in ("max_angle", "barrier_gain", "position_std", "range_std"):
            set_(self, name, real(name, getattr(self, name), lo=0.0, lo_open=True))
        set_(self, "p_fail", real("p_fail", self.p_fail, lo=0.0, hi=1.0, lo_open=True, hi_open=True))
        for name in ("replan_period", "lookahead"):
            if getattr(self, name) is not None:
                set_(self, name, real(name, getattr(self, name), lo=0.0, lo_open=True))
        for name in ("margin", "observer_tau", "risk_z"):
            if getattr(self, name) is not None:
                set_(self, name, real(name, getattr(self, name), lo=0.0))

    def replace(self, **changes: Any) -> ClosedLoopConfig:
        """A validated copy with some fields changed."""
        return dataclasses.replace(self, **changes)


def safety_margin(cfg: Any, extra_var: float = 0.0) -> float:
    """``D_safe - D1`` (m) for scenario ``cfg``: the tube of :func:`tube_margin`.

    The authority is the USV's speed margin on the side it keeps (ahead: ``V_max - v``;
    behind: ``v - V_min``), less the amplitude of the sea-wave sinusoid; ``extra_var`` adds
    the variance (m^2/s^2) of an estimation error's rate.
    """
    cl = cfg.closed_loop
    if cl is not None and cl.margin is not None:
        return float(cl.margin)
    sigma2 = range_rate_variance(cfg.auv_noise_var, cfg.usv_noise_var, cfg.usv_speed_noise_var) + extra_var
    lo, hi = cfg.usv.speed_range
    ahead = cfg.usv_ahead
    authority = (hi - cfg.auv_speed if ahead else cfg.auv_speed - lo) - cfg.wave_amplitude
    p, gamma = (1e-4, 1.0) if cl is None else (cl.p_fail, cl.barrier_gain)
    return tube_margin(
        sigma2, cfg.noise_hold, authority, p_fail=p, z=2.0, floor=0.1, gamma=gamma, exposure=cfg.K * cfg.T
    )


#: Relative risk kept back for the integration of the true risk on the loop's time grid (see
#: :meth:`Replanner.reserve`).
INTEGRATION_RESERVE = 1e-5


class Replanner:
    """Re-plans the rest of a window from the measured distance with the budget left.

    Parameters
    ----------
    cfg : ScenarioConfig
    planner : str
        Method of :data:`optnav.METHODS`.
    options : dict
        The method's options.
    d_safe : float
        The planning floor ``D1 + margin``, metres.
    """

    def __init__(self, cfg: Any, planner: str, options: dict[str, Any], d_safe: float) -> None:
        self.cfg, self.planner, self.options, self.d_safe = cfg, planner, dict(options), d_safe
        self.takes_start = "start" in METHODS[planner].options
        self.discrete = METHODS[planner].family == "discrete"
        self.sigma2 = range_rate_variance(cfg.auv_noise_var, cfg.usv_noise_var, cfg.usv_speed_noise_var)
        self.tau = cfg.noise_hold
        cl = cfg.closed_loop
        #: quantile of the risk reserve (per window, so that a run of K windows fails with p_fail)
        self.risk_z = cl.risk_z if cl.risk_z is not None else NormalDist().inv_cdf(1.0 - cl.p_fail / cfg.K)
        self.solves = 0
        self.seconds = 0.0
        self.shortcuts = 0
        #: Whether the last re-plan found the budget left at or below the least achievable risk:
        #: the USV then opens the distance at its full speed authority (the risk governor).
        self.retreating = False
        self.governor_replans = 0

    def reserve(self, t_rem: float, d0: float) -> float:
        """Risk kept back for the noise over the ``t_rem`` seconds left from ``d0`` (m).

        :func:`risk_reserve` at the lowest distance a plan can reach, ``max(D_safe, d0 - h t_rem)``.
        """
        cl = self.cfg.closed_loop
        d_low = max(self.d_safe, d0 - self.cfg.h * t_rem)
        noise = risk_reserve(
            self.sigma2, self.tau, cl.feedback_gain, d_low, t_rem, self.risk_z, rate_cap=2.0 * self.cfg.h
        )
        # The loop's Euler integration of the true risk differs from the plan's exact integral
        # (a plan that spends its budget exactly realised 4e-7 relative more in Scenario I):
        # INTEGRATION_RESERVE of the most the rest of the window can cost, C(d_low) t_rem.
        return noise + INTEGRATION_RESERVE * float(self.cfg.risk(d_low)) * t_rem

    def problem(self, d0: float, t_rem: float, n_rem: int) -> DistanceProblem:
        """The window's remainder as a problem (``eps`` still to be set)."""
        c = self.cfg
        return DistanceProblem(
            d0=min(max(d0, self.d_safe), c.D2), T=t_rem, N=n_rem, D1=self.d_safe, D2=c.D2, h=c.h,
            eps=1.0, reception=c.reception, risk=c.risk,
        )

    def replan(
        self, d0: float, t_rem: float, n_rem: int, eps_rem: float, prev: np.ndarray | None
    ) -> np.ndarray:
        """Knots ``(times, values)`` of the new plan for the remaining ``t_rem`` s, as a (2, M) array.

        Below ``D_safe`` or with a budget under the least achievable risk: the full-rate
        retreat; with a budget above the most any profile needs: the lowest admissible path
        (no solve needed); otherwise :func:`optnav.solve`. Below ``D_safe`` or out of budget
        :attr:`retreating` is set: the risk governor then drives the USV at its full opening
        speed until a later re-plan finds budget again.
        """
        h, tp = self.cfg.h, 0.0
        self.retreating = False
        if d0 < self.d_safe or n_rem < 1:
            self.retreating = n_rem >= 1
            return np.array([[0.0, t_rem], [d0, d0 + h * t_rem]])
        base = self.problem(d0, t_rem, n_rem)
        r_min, r_max = risk_range(base)
        d0 = base.d0
        slack = self.cfg.closed_loop.governor_slack * (r_max - r_min)
        if eps_rem <= r_min * (1 + 1e-9) + slack:
            self.retreating = True
            self.governor_replans += 1
            return np.array([[0.0, t_rem], [d0, d0 + h * t_rem]])
        if eps_rem >= r_max:
            self.shortcuts += 1
            t_hit = min((d0 - self.d_safe) / h, t_rem)
            return np.array([[0.0, t_hit, t_rem], [d0, d0 - h * t_hit, max(self.d_safe, d0 - h * t_rem)]])
        import time

        tp = time.perf_counter()
        opts = dict(self.options)
        if self.discrete:
            opts["N_e"] = max(1, min(int(opts.get("N_e", 5)), n_rem))
        problem = base.replace(eps=eps_rem)
        plan = None
        if self.takes_start and prev is not None and prev.size == n_rem + 1:
            try:
                plan = solve(problem, method=self.planner, start=np.maximum(prev, self.d_safe), **opts)
            except (InvalidParameterError, InfeasibleError):
                plan = None
        if plan is None:
            try:
                plan = solve(problem, method=self.planner, **opts)
            except OptnavError:
                self.seconds += time.perf_counter() - tp
                return np.array([[0.0, t_rem], [d0, d0 + h * t_rem]])
        self.solves += 1
        self.seconds += time.perf_counter() - tp
        return np.vstack([np.asarray(plan.knot_times, float), np.asarray(plan.knot_values, float)])


def sample_knots(knots: np.ndarray, dt: float, m: int) -> list[float]:
    """The plan of :meth:`Replanner.replan` at ``m + 1`` steps of ``dt`` seconds, metres."""
    return np.interp(np.arange(m + 1) * dt, knots[0], knots[1]).tolist()


def replan_due(j: int, steps: int) -> bool:
    """Whether local step ``j`` of a window is a re-plan instant (every ``steps`` steps, not 0)."""
    return steps > 0 and j > 0 and j % steps == 0


def clip(x: float, lo: float, hi: float) -> float:
    """``x`` clipped to ``[lo, hi]``."""
    return lo if x < lo else (hi if x > hi else x)


def risk_rate(d: float, D2: float, risk: Any) -> float:
    """``C(d)`` below ``D2`` and 0 from ``D2`` on (1/s), ``inf`` at ``d <= 0``."""
    if d >= D2:
        return 0.0
    return float(risk(d)) if d > 0 else math.inf
