"""The paper's three simulation scenarios (section 5) as frozen, fully overridable configurations.

Parameter reading (docs/simulation.md section 4; the paper's list is ambiguous): AUV ``V_max = 2.24``,
``W_max = 0.12``, ``U_max = 2``, depth band ``[2, 150]`` m; USV ``V_s^max = 2.74``,
``W_s^max = 0.12``; AUV speed ``v = 1.7`` m/s (the paper's "v_s = 1.7" is the AUV's speed).
Noise vectors follow the state order of eq. (1), ``[x, y, theta, z]`` for the AUV; for the USV,
whose model (3) has no fourth state, the fourth component is applied to its speed ``v_s``
(see docs/simulation.md).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from optnav._validate import integer, real, real_vector
from optnav.errors import InvalidParameterError, ProblemTooLargeError
from optnav.models import ReceptionModel, ReciprocalReception, ReciprocalRisk, RiskModel
from optnav.navigation.kinematics import AUV, USV
from optnav.navigation.tracking import TrackingConfig
from optnav.simulation.budget import DEFAULT_POLICY, EpsPolicy, closed_loop_policy, policy_from_spec
from optnav.simulation.feedback import ClosedLoopConfig

#: Largest number of fixed integration steps a scenario may ask for (run time; memory no longer
#: grows with the steps: the noise is drawn per segment, the traces thinned past 1e6 steps).
MAX_STEPS = 2 * 10**7

#: Largest number of rows of the recorded table (26 float columns, about 200 bytes per row in
#: memory and 250 in the CSV): 1e7 rows are about 2 GB.
MAX_ROWS = 10**7

__all__ = ["ScenarioConfig", "scenario"]

Vec3 = tuple[float, float, float]
Vec4 = tuple[float, float, float, float]


@dataclasses.dataclass(frozen=True, kw_only=True)
class ScenarioConfig:
    """Everything a closed-loop simulation needs (section 5 of the paper, plus optnav's extensions).

    Attributes
    ----------
    name : str
    theta0_deg : float
        Common heading chosen by the USV, degrees (60).
    t0 : float
        Heading-alignment phase, seconds (20).
    T : float
        Window length, seconds (50).
    K : int
        Number of windows (10).
    N : int
        Samples per window (50, so ``delta = 1`` s).
    D1, D2, h : float
        Collision distance, safe distance (m), rate bound (m/s): 10, 110, 0.3.
    p : float
        Transmit probability per sample instant, ``0 < p <= 1`` (the paper gives none; 1).
    reception, risk : model
        ``P(d) = 1/(1.2 + d)``, ``C(d) = 1/d``.
    auv, usv : AUV, USV
        Vehicle limits.
    auv_position : (3,) floats
        ``[x, y, z]`` metres, ``z`` up (``[0, 0, -5]``).
    auv_heading_deg, auv_speed : float
        25 deg, 1.7 m/s.
    usv_position : (3,) floats
        ``[27, 46.75, 0]``.
    usv_heading_deg : float
        0 deg.
    usv_speed : float or None
        USV speed during the alignment phase (m/s); ``None`` = the AUV's speed.
    auv_noise_var : (4,) floats
        Variances of the white noise on ``[dx/dt, dy/dt, dtheta/dt, dz/dt]`` of the AUV.
    usv_noise_var : (4,) floats
        Variances of the noise on ``[dx/dt, dy/dt, dtheta/dt, v_s]`` of the USV.
    usv_speed_noise_var : float
        Variance of the extra speed noise ``M(t)`` (Scenario III: 1e-4).
    wave_amplitude, wave_frequency, wave_phase : float
        Sea-wave sinusoid added to ``v_s``: m/s, rad/s, rad (Scenario III: 0.2, 0.07, 0).
    noise_period : float or None
        ``None`` (default): the white noise is drawn afresh at every integrator step (the
        reading that reproduces the paper's figures and claims, docs/simulation.md section 5);
        a number: each sample is held that many seconds (e.g. 1 s, the sampling interval
        delta; the default before issue 11).
    dt : float
        Integrator step, seconds (0.01).
    record_dt : float
        Spacing of the rows of the output table, seconds (0.1); a multiple of ``dt``.
    boundary_layer : float
        Boundary layer of the sign controllers, radians (0 = the paper's pure sign law).
    eps_policy : EpsPolicy or None
        Per-window budget (:mod:`optnav.simulation.budget`). ``None`` (the default) picks it from
        ``closed_loop``: the paper's ``FractionEps(0.5)`` for the open loop (``closed_loop=None``),
        :func:`~optnav.simulation.budget.closed_loop_policy` (a mission budget of the paper's
        total risk, ``MissionBudget(27.485 K / 10)``) for the closed loop; :meth:`replace`
        re-picks it when ``closed_loop`` changes unless a policy was given.
    speed_feasible : bool
        Give the planner the distance-dependent rate bound of :mod:`optnav.navigation.ratebound`.
    rate_margin : float
        Speed reserve of that bound, m/s.
    tracking : TrackingConfig or None
        Acceleration-limited speed tracking (None = NL2 speeds applied directly).
    distance_feedback : float
        Gain ``k`` (1/s) of an optional correction ``e + k (D - d)`` of NL2's rate (0 = the
        paper's open-loop NL2 within a window).
    closed_loop : ClosedLoopConfig or None
        Replanning, LOS guidance, barrier filter, estimation within each window
        (:mod:`optnav.simulation.feedback`); ``None`` = the paper's open-loop NL2 (the default
        of Scenario I; Scenarios II and III default to ``ClosedLoopConfig()``).
    """

    name: str = "Scenario I"
    theta0_deg: float = 60.0
    t0: float = 20.0
    T: float = 50.0
    K: int = 10
    N: int = 50
    D1: float = 10.0
    D2: float = 110.0
    h: float = 0.3
    p: float = 1.0
    reception: ReceptionModel = dataclasses.field(default_factory=ReciprocalReception)
    risk: RiskModel = dataclasses.field(default_factory=ReciprocalRisk)
    auv: AUV = dataclasses.field(default_factory=AUV)
    usv: USV = dataclasses.field(default_factory=USV)
    auv_position: Vec3 = (0.0, 0.0, -5.0)
    auv_heading_deg: float = 25.0
    auv_speed: float = 1.7
    usv_position: Vec3 = (27.0, 46.75, 0.0)
    usv_heading_deg: float = 0.0
    usv_speed: float | None = None
    auv_noise_var: Vec4 = (0.0, 0.0, 0.0, 0.0)
    usv_noise_var: Vec4 = (0.0, 0.0, 0.0, 0.0)
    usv_speed_noise_var: float = 0.0
    wave_amplitude: float = 0.0
    wave_frequency: float = 0.07
    wave_phase: float = 0.0
    noise_period: float | None = None
    dt: float = 0.01
    record_dt: float = 0.1
    boundary_layer: float = 0.0
    # None: picked from closed_loop in __post_init__ (an EpsPolicy from then on)
    eps_policy: EpsPolicy = None  # type: ignore[assignment]
    speed_feasible: bool = False
    rate_margin: float = 0.0
    tracking: TrackingConfig | None = None
    distance_feedback: float = 0.0
    closed_loop: ClosedLoopConfig | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in ("theta0_deg", "auv_heading_deg", "usv_heading_deg", "wave_phase", "wave_frequency"):
            set_(self, name, real(name, getattr(self, name)))
        if self.noise_period is not None:
            set_(self, "noise_period", real("noise_period", self.noise_period, lo=0.0, lo_open=True))
        for name in ("T", "D1", "D2", "h", "p", "auv_speed", "dt", "record_dt"):
            set_(self, name, real(name, getattr(self, name), lo=0.0, lo_open=True))
        for name in (
            "t0",
            "usv_speed_noise_var",
            "wave_amplitude",
            "boundary_layer",
            "rate_margin",
            "distance_feedback",
        ):
            set_(self, name, real(name, getattr(self, name), lo=0.0))
        if self.usv_speed is not None:
            set_(self, "usv_speed", real("usv_speed", self.usv_speed))
        for name in ("K", "N"):
            set_(self, name, integer(name, getattr(self, name), lo=1, reason="must be an integer >= 1"))
        if self.p > 1:
            raise InvalidParameterError("p", self.p, "must be a probability in (0, 1]")
        if not self.D1 < self.D2:
            raise InvalidParameterError("D1", self.D1, "must be < D2", context=f"D2={self.D2!r}")
        set_(self, "auv_position", real_vector("auv_position", self.auv_position, 3))
        set_(self, "usv_position", real_vector("usv_position", self.usv_position, 3))
        set_(self, "auv_noise_var", real_vector("auv_noise_var", self.auv_noise_var, 4, lo=0.0))
        set_(self, "usv_noise_var", real_vector("usv_noise_var", self.usv_noise_var, 4, lo=0.0))
        if not isinstance(self.auv, AUV):
            raise InvalidParameterError("auv", self.auv, "must be an optnav.AUV")
        if not isinstance(self.usv, USV):
            raise InvalidParameterError("usv", self.usv, "must be an optnav.USV")
        if self.auv_speed > self.auv.V_max:
            raise InvalidParameterError(
                "auv_speed", self.auv_speed, "must be <= auv.V_max (NL1)", context=f"V_max={self.auv.V_max!r}"
            )
        if not -self.auv.Z_max <= self.auv_position[2] <= -self.auv.Z_min:
            raise InvalidParameterError(
                "auv_position",
                self.auv_position,
                "depth -z must lie in [Z_min, Z_max] (Assumption 1, eq. 16)",
            )
        # None: the budget follows the loop (open: the paper's fraction rule; closed: the mission
        # budget); remembered so that replace(closed_loop=...) re-picks it
        set_(self, "_auto_budget", self.eps_policy is None)
        if self.eps_policy is None:
            auto = DEFAULT_POLICY if self.closed_loop is None else closed_loop_policy(self.K)
            set_(self, "eps_policy", auto)
        set_(self, "eps_policy", policy_from_spec(self.eps_policy))
        if self.closed_loop is not None and not isinstance(self.closed_loop, ClosedLoopConfig):
            raise InvalidParameterError("closed_loop", self.closed_loop, "must be a ClosedLoopConfig or None")
        if self.closed_loop is not None and self.closed_loop.replan_period is not None:
            steps = self.closed_loop.replan_period / (self.T / self.N)
            if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
                raise InvalidParameterError(
                    "closed_loop.replan_period", self.closed_loop.replan_period,
                    "must be a multiple of the sampling interval T/N", context=f"T/N={self.T / self.N!r}",
                )
        if self.tracking is not None and not isinstance(self.tracking, TrackingConfig):
            raise InvalidParameterError("tracking", self.tracking, "must be a TrackingConfig or None")
        n_steps = self.duration / self.dt
        if n_steps > MAX_STEPS:
            raise ProblemTooLargeError(
                "integrator steps", n_steps, MAX_STEPS,
                f"increase dt (got dt={self.dt!r}) or shorten the mission (t0 + K*T = {self.duration!r} s)",
            )
        rows = self.duration / self.record_dt + 1
        if rows > MAX_ROWS:
            raise ProblemTooLargeError(
                "recorded rows", rows, MAX_ROWS,
                f"increase record_dt (got record_dt={self.record_dt!r}) or shorten the mission",
            )
        steps = self.record_dt / self.dt
        if abs(steps - round(steps)) > 1e-9 * steps or round(steps) < 1:
            raise InvalidParameterError(
                "record_dt", self.record_dt, "must be a multiple of dt", context=f"dt={self.dt!r}"
            )
        periods = (("T", self.T), ("t0", self.t0)) + (
            (("noise_period", self.noise_period),) if self.noise_period is not None else ()
        )
        for name, period in periods + (
            (("tracking.tau", self.tracking.tau),) if self.tracking is not None else ()
        ):
            steps = period / self.dt
            if abs(steps - round(steps)) > 1e-6:
                raise InvalidParameterError(
                    name, period, "must be a multiple of dt", context=f"dt={self.dt!r}"
                )
        delta_steps = self.T / self.N / self.dt
        if abs(delta_steps - round(delta_steps)) > 1e-6 or round(delta_steps) < 1:
            raise InvalidParameterError(
                "dt", self.dt, "must divide the sampling interval T/N", context=f"T/N={self.T / self.N!r}"
            )

    @property
    def duration(self) -> float:
        """Total simulated time ``t0 + K*T``, seconds."""
        return self.t0 + self.K * self.T

    @property
    def noisy(self) -> bool:
        """Whether any random disturbance is present."""
        return any(self.auv_noise_var) or any(self.usv_noise_var) or self.usv_speed_noise_var > 0

    @property
    def noise_hold(self) -> float:
        """Seconds one noise sample is held: ``noise_period``, or ``dt`` when drawn every step."""
        return self.dt if self.noise_period is None else self.noise_period

    @property
    def usv_ahead(self) -> bool:
        """Whether the USV starts ahead of the AUV along ``theta0``."""
        th = math.radians(self.theta0_deg)
        rx = self.usv_position[0] - self.auv_position[0]
        ry = self.usv_position[1] - self.auv_position[1]
        return rx * math.cos(th) + ry * math.sin(th) >= 0.0

    def replace(self, **changes: Any) -> ScenarioConfig:
        """A validated copy with some fields changed (an automatic ``eps_policy`` is re-picked)."""
        if getattr(self, "_auto_budget", False) and "eps_policy" not in changes:
            changes["eps_policy"] = None
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description of every parameter."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if hasattr(v, "to_dict"):
                v = v.to_dict()
            elif dataclasses.is_dataclass(v) and not isinstance(v, type):
                v = dataclasses.asdict(v)
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out


_SCENARIOS: dict[int, dict[str, Any]] = {
    1: {"name": "Scenario I"},
    2: {
        "name": "Scenario II",
        "auv_noise_var": (1.5, 1.5, 0.001, 0.009),
        "usv_noise_var": (2.5, 2.5, 0.001, 0.1),
        "closed_loop": ClosedLoopConfig(),
    },
    3: {
        "name": "Scenario III",
        "auv_noise_var": (1.0, 1.0, 0.001, 0.01),
        "usv_noise_var": (1.5, 1.5, 0.002, 0.005),
        "usv_speed_noise_var": 0.0001,
        "wave_amplitude": 0.2,
        "wave_frequency": 0.07,
        "closed_loop": ClosedLoopConfig(),
    },
}


def scenario(k: int, **overrides: Any) -> ScenarioConfig:
    """Scenario ``k`` (1, 2 or 3) of the paper's section 5, with any field overridden.

    Parameters
    ----------
    k : {1, 2, 3}
        I: noise-free; II: white noise on both motion models; III: noise plus speed noise and
        a sea-wave sinusoid on the USV speed. II and III run the closed loop
        (``closed_loop=ClosedLoopConfig()``); ``closed_loop=None`` gives the paper's open loop.
    **overrides
        Fields of :class:`ScenarioConfig`, e.g. ``dt=0.05``, ``K=2``, ``eps_policy="fixed:0.95"``.

    Raises
    ------
    InvalidParameterError
        For an unknown scenario, an unknown field or an invalid value.
    """
    if isinstance(k, bool) or k not in _SCENARIOS:
        raise InvalidParameterError("scenario", k, "must be 1, 2 or 3")
    names = {f.name for f in dataclasses.fields(ScenarioConfig)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise InvalidParameterError(
            unknown[0],
            overrides[unknown[0]],
            "is not a ScenarioConfig field",
            context=f"known fields: {sorted(names)}",
        )
    params = dict(_SCENARIOS[k])
    params.update(overrides)
    return ScenarioConfig(**params)
