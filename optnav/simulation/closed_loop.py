"""Closed-loop simulation of NL1/NL2 over consecutive planning windows (section 5 of the paper).

Timeline (as in the paper): from ``t = 0`` both vehicles steer to the common heading ``theta0``
with the sliding-mode laws (8) and (10) while cruising at the AUV's speed; at ``t0`` and then
every ``T`` seconds (``K`` windows) the USV measures the distance ``d``, chooses the window's
risk budget ``eps`` (:mod:`optnav.simulation.budget`), plans ``D(t)`` with the chosen planner
(any method of :data:`optnav.METHODS`, through :func:`optnav.solve`) and applies NL2 (eq. 15)
so that ``dd/dt = dD/dt``. Messages: at every sample instant ``t0 + k*delta``
(``k = 0..K*N``, each instant counted once even where two windows meet) the AUV transmits with
probability ``p`` and the USV receives with probability ``P(d)``.

The NL1-only baseline of Figure 7 (the USV matches the AUV's course and speed, no distance
control) is simulated as its own closed loop, in the same run, under the same disturbance
realisation and the same random numbers for transmission and reception (common random
numbers: a message the baseline receives at a larger distance the NL2 USV receives too).

Every control law comes from :mod:`optnav.navigation.control` (headings, NL2) and
:mod:`optnav.navigation.tracking` (the optional acceleration-limited tracking QP); this module
only schedules them. Integration is explicit Euler with a fixed step ``dt`` over noise drawn
segment by segment (the alignment phase, each window, the final instant). Nothing the AUV, the
USV's heading or the NL1 baseline does depends on the plans, so :meth:`_Run.steer` integrates
them first for each segment (compiled: :func:`optnav.simulation._kernels.steer_steps`, the same
operations as the scalar :meth:`_Run.steer_python`); :meth:`_Run.drive` then closes the NL2 loop
on the USV's speed (the paper's open loop in scalar Python; the closed loop's windows compiled
between re-plans, :mod:`optnav.simulation.inloop`). A 520 s run of Scenario III at
``dt = 0.01`` (52,000 steps, closed loop) takes about 0.1-0.2 s of CPU.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from optnav._types import FloatArray
from optnav.errors import InfeasibleError, InvalidParameterError
from optnav.navigation.control import (
    distance_feedback,
    heading_rate,
    nl2_speed_geometric,
    separation,
    wrap_angle,
)
from optnav.navigation.estimation import risk_error_reserve
from optnav.navigation.ratebound import SpeedRateBound
from optnav.navigation.tracking import SpeedTracker, horizon_reference
from optnav.plan import Plan
from optnav.problem import DistanceProblem
from optnav.simulation import _kernels
from optnav.simulation._kernels import STEER_PAR, steer_steps
from optnav.simulation.budget import risk_range
from optnav.simulation.inloop import ClosedLoop
from optnav.simulation.mission import JointBudget, MissionState, mission_eps
from optnav.simulation.noise import RunNoise
from optnav.simulation.scenarios import ScenarioConfig
from optnav.solvers import METHODS, solve

__all__ = ["COLUMNS", "LargeOutputWarning", "SimulationResult", "simulate"]


#: Columns of :meth:`SimulationResult.to_frame`, in order.
COLUMNS = (
    "t",
    "x_auv",
    "y_auv",
    "z_auv",
    "theta_auv",
    "v_auv",
    "x_usv",
    "y_usv",
    "theta_usv",
    "v_usv",
    "v_cmd",
    "saturated",
    "d",
    "D_plan",
    "e",
    "eps",
    "expected_received",
    "expected_received_nl1",
    "received",
    "received_nl1",
    "window",
    "x_usv_nl1",
    "y_usv_nl1",
    "theta_usv_nl1",
    "v_usv_nl1",
    "d_nl1",
)

#: Estimated bytes of one value in the CSV, and the size above which to_csv warns.
CSV_BYTES_PER_VALUE = 12
CSV_WARN_BYTES = 10**9


class LargeOutputWarning(UserWarning):
    """An output file is about to be very large (see :meth:`SimulationResult.to_csv`)."""


#: Largest number of steps the full-resolution traces keep; longer runs keep every n-th step.
TRACE_STEPS = 1_000_001

#: Heading tolerance for the settling times of the summary, degrees.
HEADING_TOL_DEG = 1.0


@dataclasses.dataclass(frozen=True, eq=False)
class SimulationResult:
    """The outcome of :func:`simulate`.

    Attributes
    ----------
    config : ScenarioConfig
    seed : int
    planner : str
        The method every window was planned with (a key of :data:`optnav.METHODS`).
    columns : dict of str to (M,) ndarray
        The recorded table (every ``record_dt`` seconds), keys :data:`COLUMNS`.
    windows : list of dict
        Per window: start time, measured ``d0``, ``rho``, risk range, ``eps`` asked and used,
        plan value and risk, realised risk, planner status, seconds, notes.
    stats : dict
        Full-resolution statistics (see :meth:`summary`).
    notes : list of str
        Fallbacks and other remarks.
    traces : dict of str to ndarray
        Full-resolution traces at every integrator step: ``t``, ``theta_auv``, ``theta_usv``
        (rad), ``d``, ``D_plan`` (m). The recorded table can alias the sign law's two-step
        chattering; these cannot. Runs longer than :data:`TRACE_STEPS` steps keep every
        ``stats["trace_stride"]``-th step (the summary's statistics are still computed at
        every step, as the run goes), so memory stays bounded by the recorded rows.
    """

    config: ScenarioConfig
    seed: int
    planner: str
    columns: dict[str, FloatArray]
    windows: list[dict[str, Any]]
    stats: dict[str, Any]
    notes: list[str]
    traces: dict[str, FloatArray] = dataclasses.field(default_factory=dict)

    def to_frame(self) -> Any:
        """The recorded table as a :class:`pandas.DataFrame` (columns :data:`COLUMNS`)."""
        import pandas as pd

        frame = pd.DataFrame({k: self.columns[k] for k in COLUMNS})
        frame["window"] = frame["window"].astype(int)
        frame["saturated"] = frame["saturated"].astype(bool)
        return frame

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write :meth:`to_frame` as CSV, atomically.

        Warns (:class:`LargeOutputWarning`) before writing a table estimated above
        :data:`CSV_WARN_BYTES`.
        """
        from optnav.io import atomic_write

        rows = int(self.columns["t"].size)
        size = rows * len(COLUMNS) * CSV_BYTES_PER_VALUE
        if size > CSV_WARN_BYTES:
            warnings.warn(
                f"writing a CSV of about {size / 1e9:.1f} GB ({rows} rows); raise record_dt to shrink it",
                LargeOutputWarning,
                stacklevel=2,
            )

        with atomic_write(path, newline="") as fh:
            self.to_frame().to_csv(fh, index=False, float_format="%.10g")

    def summary(self) -> dict[str, Any]:
        """Key numbers, JSON-ready.

        Keys include ``messages_expected_nl1_nl2`` / ``messages_expected_nl1`` (expected
        received messages with and without NL2), ``messages_received_nl1_nl2`` /
        ``messages_received_nl1`` (the seeded realisation), ``min_distance`` (m, after ``t0``),
        ``max_abs_rate`` (max ``|dd/dt|`` over the windows, m/s, by finite differences at the
        integrator step), ``time_saturated`` (s the NL2 speed command exceeded the USV's speed
        range), ``tracking_error_max`` / ``tracking_error_rms`` (``|d - D|`` over the windows,
        m), heading settling times (first time within 1 deg of theta0) and the largest heading
        error after t0 (deg), run and planning seconds, and the per-window table.
        """
        out = dict(self.stats)
        out.update(
            scenario=self.config.name,
            seed=self.seed,
            planner=self.planner,
            notes=list(self.notes),
            windows=[dict(w) for w in self.windows],
        )
        return _json_ready(out)


def _json_ready(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_ready(v) for v in x]
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _as_list(x: Any) -> list[float]:
    """``x`` as a list of Python floats (lists pass unchanged: the scalar loops index them)."""
    return x if isinstance(x, list) else np.asarray(x, dtype=float).tolist()


def _check_planner(planner: Any) -> str:
    """``planner`` if it names a registered method, else an error listing them all."""
    if not isinstance(planner, str) or planner not in METHODS:
        raise InvalidParameterError("planner", planner, f"must be one of {list(METHODS)}")
    return planner


@dataclasses.dataclass(frozen=True)
class _Window:
    """One window's plan, sampled at the integrator steps.

    Attributes
    ----------
    index : int
        Window number ``k`` (0-based).
    start : int
        Integrator step at which it starts.
    D : (W + 1,) ndarray
        Planned distance at the window's steps, metres (``W = T/dt``).
    e : (W,) ndarray
        Planned rate ``dD/dt`` on each step, m/s.
    D_list, e_list : list of float
        The same, for the scalar loop.
    rho : float
        Cross-track offset measured at the start, metres.
    side : float
        ``+1`` if the USV was ahead of the AUV at the start, ``-1`` if behind.
    eps : float
        The budget the policy chose (NaN for a retreat).
    """

    index: int
    start: int
    D: FloatArray
    e: FloatArray
    D_list: list[float]
    e_list: list[float]
    rho: float
    side: float
    eps: float


@dataclasses.dataclass
class _Vehicles:
    """The integrator state carried from one segment to the next (metres, radians, m/s).

    ``xa, ya, za, tha``: the AUV; ``ths``: the heading of both USVs (the NL2 USV and the NL1
    baseline steer with the same law, from the same start, under the same heading noise);
    ``xb, yb``: the baseline USV; ``xs, ys``: the NL2 USV; ``vs_act``: its actuated speed and
    ``u_target`` the tracking layer's latest command; ``ths2``: the NL2 USV's own heading once
    the closed loop's LOS guidance steers it (NaN until then), ``w_r`` the observer's estimate
    of the range-rate disturbance (m/s).
    """

    xa: float
    ya: float
    za: float
    tha: float
    ths: float
    xb: float
    yb: float
    xs: float
    ys: float
    vs_act: float
    u_target: float
    ths2: float = math.nan
    w_r: float = 0.0


class _WindowStats:
    """Running statistics of ``d`` over steps ``lo .. hi`` (the windows), fed segment by segment.

    Minimum, maximum, first and last ``d`` (m), the largest ``|dd/dt|`` between consecutive
    steps (m/s), and the largest and summed squared ``|d - D|`` (m, m^2) with their count.
    """

    def __init__(self, lo: int, hi: int, dt: float) -> None:
        self.lo, self.hi, self.dt = lo, hi, dt
        self.d_min, self.d_max = math.inf, -math.inf
        self.d_first = self.d_last = math.nan
        self.rate_max = 0.0
        self.trk_max, self.trk_sq, self.count = 0.0, 0.0, 0

    def add(self, a: int, d: FloatArray, D: FloatArray) -> None:
        """Steps ``a .. a + len(d) - 1`` of the run: distances ``d`` and plan ``D`` (m)."""
        i0, i1 = max(a, self.lo), min(a + d.size - 1, self.hi)
        if i1 < i0:
            return
        dw, Dw = d[i0 - a : i1 - a + 1], D[i0 - a : i1 - a + 1]
        prev = [] if self.count == 0 else [self.d_last]
        steps = np.diff(np.concatenate([prev, dw])) if dw.size + len(prev) > 1 else np.zeros(0)
        if steps.size:
            self.rate_max = max(self.rate_max, float(np.max(np.abs(steps / self.dt))))
        if self.count == 0:
            self.d_first = float(dw[0])
        self.d_min, self.d_max = min(self.d_min, float(dw.min())), max(self.d_max, float(dw.max()))
        trk = np.abs(dw - Dw)
        self.trk_max = max(self.trk_max, float(np.max(trk)))
        self.trk_sq += float(np.dot(trk, trk))
        self.count += dw.size
        self.d_last = float(dw[-1])


class _Run:
    """One closed-loop simulation: constants, state and outputs shared by its phases."""

    def __init__(
        self, cfg: ScenarioConfig, seed: int, planner: str, n_e: int, N_e: int, options: dict[str, Any]
    ) -> None:
        self.cfg, self.planner = cfg, planner
        self.options = dict(options)
        if METHODS[planner].family == "discrete":
            self.options.update(n_e=n_e, N_e=N_e)
        self.dt = dt = cfg.dt
        self.n_steps = n = round(cfg.duration / dt)
        self.i_t0 = round(cfg.t0 / dt)
        self.win_steps = round(cfg.T / dt)
        self.delta_steps = round(cfg.T / cfg.N / dt)
        self.rec_every = round(cfg.record_dt / dt)
        self.theta0 = math.radians(cfg.theta0_deg)
        self.c0, self.s0 = math.cos(self.theta0), math.sin(self.theta0)
        self.v = cfg.auv_speed
        self.V_lo, self.V_hi = cfg.usv.speed_range
        self.noise = RunNoise(cfg, seed)
        xs, ys, self.zs = cfg.usv_position
        v_start = self.v if cfg.usv_speed is None else cfg.usv_speed
        self.v_align = v_start
        xa, ya, za = cfg.auv_position
        ths = math.radians(cfg.usv_heading_deg)
        self.state = _Vehicles(
            xa, ya, za, math.radians(cfg.auv_heading_deg), ths, xs, ys, xs, ys, v_start, v_start
        )
        trk = cfg.tracking
        self.tracker = SpeedTracker(trk, self.V_lo, self.V_hi) if trk is not None else None
        self.a_step = trk.a_max * dt if trk is not None else math.inf
        self.tau_steps = round(trk.tau / dt) if trk is not None else 0
        n_rec = n // self.rec_every + 1
        self.rec = {k: np.full(n_rec, np.nan) for k in COLUMNS}
        self.rec["t"] = np.arange(n_rec) * self.rec_every * dt
        self.rec["v_auv"][:] = self.v
        #: traces keep every ``trace_stride``-th step (every step up to TRACE_STEPS steps)
        self.trace_stride = stride = max(1, -(-(n + 1) // TRACE_STEPS))
        self.traces: dict[str, FloatArray] = {
            k: np.full(n // stride + 1, np.nan) for k in ("theta_auv", "theta_usv", "d", "D_plan", "d_nl1")
        }
        self.sample_steps = self.i_t0 + self.delta_steps * np.arange(cfg.K * cfg.N + 1)
        self.sample_steps = self.sample_steps[self.sample_steps <= n]
        self.d_at = np.full(self.sample_steps.size, np.nan)  # d and d_nl1 at the sample instants
        self.db_at = np.full(self.sample_steps.size, np.nan)
        self.win_stats = _WindowStats(self.i_t0, self.i_t0 + cfg.K * self.win_steps, dt)
        self.windows: list[dict[str, Any]] = []
        self.spent: list[float] = []
        self.notes: list[str] = []
        self.plan_seconds = 0.0
        self.sat_steps = 0
        self.window_steps = 0
        self.loop = ClosedLoop(self, seed) if cfg.closed_loop is not None else None

    # -- planning ---------------------------------------------------------------------------------
    def _solve(self, problem: DistanceProblem) -> tuple[Plan, float, str]:
        """Plan one window; an infeasible budget is raised to the class's smallest risk."""
        try:
            return solve(problem, method=self.planner, **self.options), problem.eps, ""
        except InfeasibleError as exc:
            if not math.isfinite(exc.min_risk):
                raise
            eps = exc.min_risk * (1 + 1e-9) + 1e-15
            plan = solve(problem.replace(eps=eps), method=self.planner, **self.options)
            note = f"eps={problem.eps:.6g} infeasible in the class, raised to its min risk {eps:.6g}"
            return plan, eps, note

    def plan_window(self, k: int, i: int, s: float, cross: float, rz: float, d: float) -> _Window:
        """Measure, budget and plan window ``k`` starting at step ``i``.

        Parameters
        ----------
        k, i : int
            Window number and its first integrator step.
        s, cross, rz, d : float
            Along-track, horizontal cross-track and vertical separation and the distance
            measured at step ``i``, metres.
        """
        cfg, dt, W = self.cfg, self.dt, self.win_steps
        loop = self.loop
        est = None if loop is None else loop.est
        if loop is not None and est is not None:  # Remark 3: the USV plans from its estimate
            while loop.est_step < i:  # the prediction up to step i (drive fuses its message)
                est.predict(dt)
                loop.est_step += 1
            rz = self.zs - est.z
            s, cross, d = separation(self.state.xs - est.x, self.state.ys - est.y, rz, self.c0, self.s0)
        rho, side = math.hypot(cross, rz), 1.0 if s >= 0 else -1.0
        tp = time.perf_counter()
        info: dict[str, Any] = {"window": k, "t_start": i * dt, "d0": d, "rho": rho, "side": int(side)}
        local = np.arange(W + 1) * dt
        if d < (cfg.D1 if self.loop is None else self.loop.d_safe):
            # noise pushed d below D1 (closed loop: below D_safe): no plan starts there; retreat at +h
            D_arr = d + cfg.h * local
            note = f"measured d={d:.3f} < D1: retreat at +h"
            nan = math.nan
            info.update(eps=nan, eps_used=nan, r_min=nan, r_max=nan, plan_value=nan, plan_risk=nan)
            info.update(status="retreat", note=note)
            eps = nan
        else:
            rb = None
            if cfg.speed_feasible:
                rb = SpeedRateBound(
                    V_max=self.V_hi, V_min=self.V_lo, v=self.v, rho=rho, side=int(side),
                    margin=cfg.rate_margin,
                )
            D1p = cfg.D1 if self.loop is None else self.loop.d_safe
            base = DistanceProblem(
                d0=max(d, D1p), T=cfg.T, N=cfg.N, D1=D1p, D2=cfg.D2, h=cfg.h, eps=1.0,
                reception=cfg.reception, risk=cfg.risk, rate_bound=rb,
            )
            r_min, r_max = risk_range(base)
            m_note = ""
            if isinstance(cfg.eps_policy, JointBudget):  # the mission planned jointly (mission.py)
                state = self.__dict__.setdefault("mission", MissionState())
                eps, m_note = mission_eps(cfg.eps_policy, base, k, cfg.K, r_min, self.spent, state)
                info.update(joint_value=state.values_joint[-1] if state.values_joint else math.nan)
            else:
                eps = float(cfg.eps_policy.choose(k, cfg.K, r_min, r_max, self.spent))
            reserve = 0.0 if self.loop is None else self.loop.replanner.reserve(cfg.T, d)
            est_res = 0.0
            if loop is not None and est is not None:  # the booked (estimated) risk differs from the true
                ux, uy = (s * self.c0 - cross * self.s0) / d, (s * self.s0 + cross * self.c0) / d
                d_low = max(D1p, d - 0.5 * cfg.h * cfg.T)  # the plan's lowest mean distance
                tau_m = cfg.T / cfg.N / (cfg.p * float(cfg.reception(d_low)))
                est_res = risk_error_reserve(
                    est, ux, uy, cfg.T, tau_m, float(cfg.risk.derivative(d_low)), loop.replanner.risk_z
                )
            eps_plan = max(eps - reserve, r_min * (1 + 1e-9), 1e-9 * eps)
            plan, eps_used, note = self._solve(base.replace(eps=eps_plan))
            note = "; ".join(x for x in (m_note, note) if x)
            # closed loop: the window commits to at least the retreat's risk plus the noise reserve
            # estimation: the window commits to est_res more than the USV steers to (eps_target)
            eps_used = max(eps, eps_used, eps_plan + reserve) + est_res
            info.update(eps_planned=eps_plan, reserve=reserve)
            if est is not None:  # the loop steers to less than the window's eps (inloop.py)
                info.update(reserve_estimation=est_res, eps_target=eps_used - est_res)
            D_arr = np.interp(local, plan.knot_times, plan.knot_values)
            info.update(
                eps=eps, eps_used=eps_used, r_min=r_min, r_max=r_max, plan_value=plan.value,
                plan_risk=plan.risk, status=str(plan.status), method=plan.method, note=note,
                rates=None if plan.rates is None else [float(x) for x in plan.rates],
            )
        if note:
            self.notes.append(f"window {k}: {note}")
        info["plan_seconds"] = time.perf_counter() - tp
        self.plan_seconds += info["plan_seconds"]
        self.windows.append(info)
        D_np = np.asarray(D_arr, dtype=float)
        e_np = np.diff(D_np) / dt
        return _Window(k, i, D_np, e_np, D_np.tolist(), e_np.tolist(), rho, side, eps)

    def close_window(self, d: list[float], d_next: list[float]) -> None:
        """Book the risk ``integral C(d) dt`` the last window realised (trapezoid over each step).

        ``d`` and ``d_next`` are the distances (m) at the start and end of each of its steps.
        """
        half = 0.5 * self.dt
        ra, rb = np.asarray(self._risk_rate(d)), np.asarray(self._risk_rate(d_next))
        if ra.size != rb.size:
            raise ValueError(f"close_window: {ra.size} start distances, {rb.size} end distances")
        # acc += half * C(d_k); acc += half * C(d_next_k), step by step: cumsum keeps that order
        terms = np.empty(2 * ra.size + 1)
        terms[0], terms[1::2], terms[2::2] = 0.0, half * ra, half * rb
        acc = float(np.cumsum(terms)[-1])
        self.spent.append(acc)
        self.windows[-1]["risk_realised"] = acc

    def _risk_rate(self, d: list[float]) -> list[float]:
        """``C(d)`` below ``D2``, 0 from ``D2`` on, 1/s (the problem's cut-off)."""
        x = np.asarray(d, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            rate: list[float] = np.where(x < self.cfg.D2, self.cfg.risk(x), 0.0).tolist()
        return rate

    def track_target(self, win: _Window, j: int, s: float, v_now: float) -> float:
        """The tracking QP's speed command (m/s) at step ``j`` of window ``win``.

        ``s`` is the measured along-track separation (m), ``v_now`` the actuated speed (m/s).
        """
        assert self.tracker is not None
        cfg, W, H = self.cfg, self.win_steps, self.tracker.config.horizon
        jj = np.minimum(j + np.arange(1, H + 1) * self.tau_steps, W)
        side = 1.0 if s >= 0 else -1.0
        s_ref, v_cmd, cap = horizon_reference(
            win.D[jj], win.e[np.minimum(jj, W - 1)], win.rho, side, self.v, cfg.h
        )
        d_lim = cfg.D1 + self.tracker.config.d1_margin
        s_min = math.sqrt(max(d_lim * d_lim - win.rho * win.rho, 0.0))
        return self.tracker.command(v_now, self.v, s, s_ref, v_cmd, s_min=s_min, rate_cap=cap)

    # -- integration ------------------------------------------------------------------------------
    def steer(self, a: int, b: int) -> dict[str, list[float]]:
        """Integrate what does not depend on the plans over steps ``a .. b-1`` (eqs. 1, 3, 8-10).

        The compiled kernel :func:`optnav.simulation._kernels.steer_steps` (the same operations
        in the same order as :meth:`steer_python`, which ``OPTNAV_PYTHON_LOOP=1`` selects);
        the same values as :meth:`steer_python`, as 1-D arrays instead of lists.
        """
        if _kernels.PYTHON_LOOP:
            return self.steer_python(a, b)
        cfg, st, dt = self.cfg, self.state, self.dt
        heading_rate(0.0, 0.0, 1.0, cfg.boundary_layer)  # the Python law's typed error for a bad phi
        wa, wu, wm = self.noise.segment(a, b)
        vals = {
            "dt": dt, "n": self.n_steps, "th0": self.theta0, "phi": cfg.boundary_layer, "v": self.v,
            "zs": self.zs, "W_a": cfg.auv.W_max, "W_s": cfg.usv.W_max, "Zlo": -cfg.auv.Z_max,
            "Zhi": -cfg.auv.Z_min, "wave_a": cfg.wave_amplitude, "wave_w": cfg.wave_frequency,
            "wave_p": cfg.wave_phase, "vb_cmd": self.v_align if a < self.i_t0 else self.v,
        }
        par = np.array([float(vals[k]) for k in STEER_PAR])
        state = np.array([st.xa, st.ya, st.za, st.tha, st.ths, st.xb, st.yb])
        none = np.zeros((4, 0))
        out = np.empty((12, b - a + 1))
        m = steer_steps(
            a, b, par, state, none if wa is None else np.asarray(wa, dtype=float), wa is not None,
            none if wu is None else np.asarray(wu, dtype=float), wu is not None,
            np.zeros(0) if wm is None else np.asarray(wm, dtype=float), wm is not None, out,
        )
        keys = ("tha", "ths", "xa", "ya", "za", "cos", "sin", "dv", "xb", "yb", "vb", "db")
        res: dict[str, Any] = {
            key: out[r, : m + 1 if key in ("xa", "ya", "za") else m] for r, key in enumerate(keys)
        }
        st.xa, st.ya, st.za, st.tha, st.ths, st.xb, st.yb = (float(x) for x in state)
        return res

    def steer_python(self, a: int, b: int) -> dict[str, list[float]]:
        """:meth:`steer` in scalar Python (the reference of the kernel).

        The AUV under NL1 (speed ``v``, heading law (10), depth held in the band of eq. 2), the
        USV heading under law (8) and the NL1 baseline USV (the AUV's speed, no distance
        control). Ends at the final instant ``n_steps`` without stepping past it.

        Returns
        -------
        dict of str to list of float
            Per step: ``tha``, ``ths`` (rad), ``cos``, ``sin`` (of ``ths``), ``dv`` (speed
            disturbance of both USVs, m/s), ``xb``, ``yb`` (m), ``vb`` (baseline speed, m/s),
            ``db`` (baseline distance, m); ``xa``, ``ya``, ``za`` (m) have one more value, the
            AUV's position after the last step.
        """
        cfg, st, dt, n = self.cfg, self.state, self.dt, self.n_steps
        theta0, phi, v, zs = self.theta0, cfg.boundary_layer, self.v, self.zs
        W_a, W_s = cfg.auv.W_max, cfg.usv.W_max
        Zlo, Zhi = -cfg.auv.Z_max, -cfg.auv.Z_min
        wave_a, wave_w, wave_p = cfg.wave_amplitude, cfg.wave_frequency, cfg.wave_phase
        wa, wu, wm = self.noise.segment(a, b)
        vb_cmd = self.v_align if a < self.i_t0 else v  # segments never straddle t0
        xa, ya, za, tha, ths, xb, yb = st.xa, st.ya, st.za, st.tha, st.ths, st.xb, st.yb
        out: dict[str, list[float]] = {
            k: [] for k in ("tha", "ths", "xa", "ya", "za", "cos", "sin", "dv", "xb", "yb", "vb", "db")
        }
        tha_l, ths_l, xa_l, ya_l, za_l = out["tha"], out["ths"], out["xa"], out["ya"], out["za"]
        cs_l, ss_l, dv_l = out["cos"], out["sin"], out["dv"]
        xb_l, yb_l, vb_l, db_l = out["xb"], out["yb"], out["vb"], out["db"]
        for i in range(a, b):
            k = i - a
            cs, ss = math.cos(ths), math.sin(ths)
            t = i * dt
            dv = wave_a * math.sin(wave_w * t + wave_p) if wave_a > 0 else 0.0
            if wu is not None and i < n:
                dv += wu[3][k]
            if wm is not None and i < n:
                dv += wm[k]
            vb_eff = vb_cmd + dv
            bx, by, rz = xb - xa, yb - ya, zs - za
            tha_l.append(tha)
            ths_l.append(ths)
            xa_l.append(xa)
            ya_l.append(ya)
            za_l.append(za)
            cs_l.append(cs)
            ss_l.append(ss)
            dv_l.append(dv)
            xb_l.append(xb)
            yb_l.append(yb)
            vb_l.append(vb_eff)
            db_l.append(math.sqrt(bx * bx + by * by + rz * rz))
            if i == n:
                break
            om_a = heading_rate(tha, theta0, W_a, phi)
            om_s = heading_rate(ths, theta0, W_s, phi)
            ca, sa = math.cos(tha), math.sin(tha)
            if wa is not None:
                xa += (v * ca + wa[0][k]) * dt
                ya += (v * sa + wa[1][k]) * dt
                tha += (om_a + wa[2][k]) * dt
                za = min(max(za - wa[3][k] * dt, Zlo), Zhi)  # depth noise; eq. (2) kept by depth holding
            else:
                xa += v * ca * dt
                ya += v * sa * dt
                tha += om_a * dt
            if wu is not None:
                xb += (vb_eff * cs + wu[0][k]) * dt
                yb += (vb_eff * ss + wu[1][k]) * dt
                ths += (om_s + wu[2][k]) * dt
            else:
                xb += vb_eff * cs * dt
                yb += vb_eff * ss * dt
                ths += om_s * dt
        xa_l.append(xa)
        ya_l.append(ya)
        za_l.append(za)
        st.xa, st.ya, st.za, st.tha, st.ths, st.xb, st.yb = xa, ya, za, tha, ths, xb, yb
        return out

    def drive(
        self, a: int, b: int, ol: dict[str, list[float]], win: _Window | None, planned: bool
    ) -> dict[str, list[Any]]:
        """Close the NL2 loop on the USV's speed over steps ``a .. b-1`` (eq. 15, eq. 3).

        Parameters
        ----------
        a, b : int
            First step and end of the segment.
        ol : dict
            :meth:`steer`'s output for the same steps.
        win : _Window or None
            The current window's plan (None before the first window).
        planned : bool
            Whether the steps lie inside ``win`` (NL2 follows its rate); otherwise the USV
            cruises at the AUV's speed (at ``usv_speed`` before ``t0``).

        Returns
        -------
        dict of str to list
            Per step: ``d`` (m), ``xs``, ``ys`` (m), ``v_usv`` (actual speed, m/s), ``v_cmd``
            (NL2's command, m/s), ``sat`` (bool: command outside the speed range); ``d_next``
            (m, distance after each step) inside a window.
        """
        if planned and self.loop is not None:
            assert win is not None
            return self.loop.drive(a, b, ol, win)
        st, dt, n, v, zs, c0, s0 = self.state, self.dt, self.n_steps, self.v, self.zs, self.c0, self.s0
        V_lo, V_hi, kfb, tracker = self.V_lo, self.V_hi, self.cfg.distance_feedback, self.tracker
        a_step, tau_steps, i_t0 = self.a_step, self.tau_steps, self.i_t0
        v_coast = self.v_align if win is None else v
        D_l, e_l = (win.D_list, win.e_list) if win is not None else ([], [])
        side = win.side if win is not None else 1.0
        wu = self.noise.segment(a, b)[1]
        wu0, wu1 = (wu[0], wu[1]) if wu is not None else ([], [])
        xa_l, ya_l, za_l, cs_l, ss_l, dv_l = (_as_list(ol[k]) for k in ("xa", "ya", "za", "cos", "sin", "dv"))
        out: dict[str, list[Any]] = {k: [] for k in ("d", "xs", "ys", "v_usv", "v_cmd", "sat", "d_next")}
        d_l, xs_l, ys_l, vu_l = out["d"], out["xs"], out["ys"], out["v_usv"]
        vc_l, sat_l, dn_l = out["v_cmd"], out["sat"], out["d_next"]
        xs, ys, vs_act, u_target, sat_steps = st.xs, st.ys, st.vs_act, st.u_target, 0
        for k in range(b - a):
            i = a + k
            s, _, d = separation(xs - xa_l[k], ys - ya_l[k], zs - za_l[k], c0, s0)
            if planned:
                v_cmd = nl2_speed_geometric(s, d, v, distance_feedback(e_l[k], D_l[k], d, kfb), side)
            else:
                v_cmd = v_coast
            sat = not (V_lo <= v_cmd <= V_hi)
            v_sat = min(max(v_cmd, V_lo), V_hi)
            if tracker is None:
                vs_act = v_sat
            else:
                if not planned:
                    u_target = v_sat
                elif (i - i_t0) % tau_steps == 0:
                    assert win is not None
                    u_target = self.track_target(win, k, s, vs_act)
                vs_act += max(-a_step, min(a_step, u_target - vs_act))
            vs_eff = vs_act + dv_l[k]
            d_l.append(d)
            xs_l.append(xs)
            ys_l.append(ys)
            vu_l.append(vs_eff)
            vc_l.append(v_cmd)
            sat_l.append(sat)
            if i == n:
                break
            if wu is not None:
                xs += (vs_eff * cs_l[k] + wu0[k]) * dt
                ys += (vs_eff * ss_l[k] + wu1[k]) * dt
            else:
                xs += vs_eff * cs_l[k] * dt
                ys += vs_eff * ss_l[k] * dt
            if planned:
                sat_steps += sat
                nx, ny = xs - xa_l[k + 1], ys - ya_l[k + 1]
                dn_l.append(math.sqrt(nx * nx + ny * ny + (zs - za_l[k + 1]) ** 2))
        st.xs, st.ys, st.vs_act, st.u_target = xs, ys, vs_act, u_target
        self.sat_steps += sat_steps
        return out

    # -- outputs ----------------------------------------------------------------------------------
    def record(
        self, a: int, ol: dict[str, list[float]], us: dict[str, list[Any]], win: _Window | None, planned: bool
    ) -> None:
        """Store a segment starting at step ``a``: full-resolution traces and the table's rows."""
        m = len(us["d"])
        W = self.win_steps
        if win is None:
            D_seg = e_seg = np.full(m, np.nan)
        elif planned:
            D_seg, e_seg = win.D[:m], win.e[:m]
        else:  # after the window's end: the plan's final value, and its last rate in the table
            D_seg = win.D[np.minimum(np.arange(a, a + m) - win.start, W)]
            e_seg = np.full(m, win.e[-1])
        ths = us.get("ths", ol["ths"])
        d_seg, db_seg = np.asarray(us["d"], dtype=float), np.asarray(ol["db"][:m], dtype=float)
        self.win_stats.add(a, d_seg, np.asarray(D_seg, dtype=float))
        pick = (self.sample_steps >= a) & (self.sample_steps < a + m)
        self.d_at[pick] = d_seg[self.sample_steps[pick] - a]
        self.db_at[pick] = db_seg[self.sample_steps[pick] - a]
        tr, st = self.traces, self.trace_stride
        o = (-a) % st
        tsl, t0 = slice(o, m, st), (a + o) // st
        t1 = t0 + len(range(o, m, st))
        tr["theta_auv"][t0:t1] = np.asarray(ol["tha"][:m])[tsl]
        tr["theta_usv"][t0:t1] = np.asarray(ths[:m])[tsl]
        tr["d"][t0:t1] = d_seg[tsl]
        tr["d_nl1"][t0:t1] = db_seg[tsl]
        tr["D_plan"][t0:t1] = np.asarray(D_seg)[tsl]
        re = self.rec_every
        off = (-a) % re
        sl = slice(off, m, re)
        r0 = (a + off) // re
        rows = slice(r0, r0 + len(range(off, m, re)))
        rec = self.rec
        for col, key in (
            ("x_auv", "xa"), ("y_auv", "ya"), ("z_auv", "za"), ("theta_auv", "tha"),
            ("x_usv_nl1", "xb"), ("y_usv_nl1", "yb"), ("theta_usv_nl1", "ths"), ("v_usv_nl1", "vb"),
            ("d_nl1", "db"),
        ):
            rec[col][rows] = ol[key][sl]
        for col, key in (
            ("x_usv", "xs"), ("y_usv", "ys"), ("v_usv", "v_usv"), ("v_cmd", "v_cmd"), ("d", "d"),
        ):
            rec[col][rows] = us[key][sl]
        rec["theta_usv"][rows] = ths[sl]
        rec["saturated"][rows] = np.asarray(us["sat"][sl], dtype=float)
        rec["D_plan"][rows] = D_seg[sl]
        rec["e"][rows] = e_seg[sl]
        rec["eps"][rows] = math.nan if win is None else win.eps
        rec["window"][rows] = -1 if win is None else win.index

    def count_messages(self) -> tuple[float, float, int, int]:
        """Messages at the sample instants, with and without NL2 (common random numbers).

        Fills the table's running counts and returns the expected and the realised numbers of
        received messages, NL1+NL2 then NL1 alone.
        """
        P, p = self.cfg.reception, self.cfg.p
        steps = self.sample_steps
        u_tx, u_rx = self.noise.u_tx, self.noise.u_rx
        exp2 = exp1 = 0.0
        got2 = got1 = 0
        running: list[tuple[float, float, int, int]] = [(exp2, exp1, got2, got1)]
        d_at = self.d_at.tolist()
        db_at = self.db_at.tolist()
        for k, (d, d_b) in enumerate(zip(d_at, db_at, strict=True)):
            p_nl2 = float(P(d)) if d > 0 else 1.0
            p_nl1 = float(P(d_b)) if d_b > 0 else 1.0
            exp2 += p * p_nl2
            exp1 += p * p_nl1
            if u_tx[k] < p:
                got2 += bool(u_rx[k] < p_nl2)
                got1 += bool(u_rx[k] < p_nl1)
            running.append((exp2, exp1, got2, got1))
        # the table's row at step i holds the counts after every instant <= i
        row_steps = np.arange(len(self.rec["t"])) * self.rec_every
        table = np.asarray(running, dtype=float)[np.searchsorted(steps, row_steps, side="right")]
        for j, col in enumerate(("expected_received", "expected_received_nl1", "received", "received_nl1")):
            self.rec[col][:] = table[:, j]
        return exp2, exp1, got2, got1

    def summarise(self, messages: tuple[float, float, int, int]) -> dict[str, Any]:
        """Full-resolution statistics of the run (the keys of :meth:`SimulationResult.summary`)."""
        cfg, dt, rec, theta0 = self.cfg, self.dt, self.rec, self.theta0
        exp2, exp1, got2, got1 = messages
        ws = self.win_stats
        tcol = rec["t"]

        def settle(theta: FloatArray) -> float:
            # first time the heading error is within HEADING_TOL_DEG (inf if never)
            good = np.nonzero(np.degrees(np.abs(wrap_angle(theta - theta0))) <= HEADING_TOL_DEG)[0]
            return float(tcol[good[0]]) if good.size else math.inf

        def max_err(theta: FloatArray) -> float:
            return float(np.max(np.degrees(np.abs(wrap_angle(theta[tcol >= cfg.t0] - theta0)))))

        nl1_saturated = not (self.V_lo <= self.v <= self.V_hi)
        stats: dict[str, Any] = {
            "messages_expected_nl1_nl2": exp2,
            "messages_expected_nl1": exp1,
            "messages_received_nl1_nl2": int(got2),
            "messages_received_nl1": int(got1),
            "message_gain": exp2 / exp1 - 1.0 if exp1 > 0 else math.nan,
            "min_distance": ws.d_min,
            "max_distance": ws.d_max,
            "min_distance_nl1": float(np.nanmin(rec["d_nl1"][tcol >= cfg.t0])),
            "d_start": ws.d_first,
            "d_end": ws.d_last,
            "max_abs_rate": ws.rate_max,
            "time_saturated": self.sat_steps * dt,
            "time_saturated_nl1": (self.window_steps if nl1_saturated else 0) * dt,
            "tracking_error_max": ws.trk_max,
            "tracking_error_rms": math.sqrt(ws.trk_sq / max(ws.count, 1)),
            "heading_settle_auv": settle(rec["theta_auv"]),
            "heading_settle_usv": settle(rec["theta_usv"]),
            "heading_error_max_auv": max_err(rec["theta_auv"]),
            "heading_error_max_usv": max_err(rec["theta_usv"]),
            "depth_min": float(-np.nanmax(rec["z_auv"])),
            "depth_max": float(-np.nanmin(rec["z_auv"])),
            "planning_seconds": self.plan_seconds,
            "n_steps": self.n_steps,
            "trace_stride": self.trace_stride,
            "recorded_rows": int(rec["t"].size),
            "dt": dt,
            "finite": bool(
                all(
                    np.all(np.isfinite(rec[k]))
                    for k in ("x_auv", "y_auv", "z_auv", "x_usv", "y_usv", "d", "v_usv", "expected_received")
                )
            ),
        }
        stats.update(self._closed_loop_stats())
        if self.tracker is not None:
            stats["tracking_qp"] = self.tracker.stats()
        return stats

    def _closed_loop_stats(self) -> dict[str, Any]:
        """Safety, budget and closed-loop numbers of the run (scalars, for sweeps and the report).

        ``risk_ratio_max``: the largest ``risk_realised / eps_used`` over the planned windows
        (retreat windows have no budget); ``windows_over_eps``: how many exceed 1;
        ``below_D1``: whether ``min_distance < D1``; ``max_abs_rate_1s``: ``max |dd/dt|`` with
        the rate taken over the sampling interval ``T/N`` (m/s); ``rho_max``: the largest
        cross-track offset (horizontal and depth) after ``t0``, m; ``nl2_ahead``: NL1+NL2
        expects more messages than NL1 alone; ``risk_realised_total``: the realised risk summed
        over the windows (seconds); ``messages_tube_bound``: the most messages any USV that keeps
        ``d >= d_safe`` can expect, ``p P(d_safe)`` at every sample instant (``P`` decreasing),
        so a run with ``messages_expected_nl1`` above it cannot have NL1+NL2 ahead of NL1 without
        leaving the tube.
        """
        cfg, dt, rec = self.cfg, self.dt, self.rec
        ratios = [
            w["risk_realised"] / w["eps_used"] for w in self.windows
            if math.isfinite(w.get("eps_used", math.nan)) and w["eps_used"] > 0
        ]
        d_s = self.d_at
        after = rec["t"] >= cfg.t0
        rx = rec["x_usv"][after] - rec["x_auv"][after]
        ry = rec["y_usv"][after] - rec["y_auv"][after]
        rz = self.zs - rec["z_auv"][after]
        cross = -rx * self.s0 + ry * self.c0
        loop = self.loop
        rate_1s = float(np.max(np.abs(np.diff(d_s)))) / (self.delta_steps * dt) if d_s.size > 1 else 0.0
        return {
            "risk_ratio_max": max(ratios) if ratios else math.nan,
            "windows_over_eps": int(sum(r > 1.0 for r in ratios)),
            "below_D1": bool(self.win_stats.d_min < cfg.D1),
            "max_abs_rate_1s": rate_1s,
            "rho_max": float(np.max(np.hypot(cross, rz))) if cross.size else math.nan,
            "d_safe": cfg.D1 if loop is None else loop.d_safe,
            "replans": int(sum(w.get("replans", 0) for w in self.windows)),
            "replan_solves": 0 if loop is None else loop.replanner.solves,
            "replan_seconds": 0.0 if loop is None else loop.replanner.seconds,
            "barrier_seconds": 0.0 if loop is None else loop.barrier_steps * dt,
            "estimator_updates": 0 if loop is None or loop.est is None else loop.est.updates,
            "nl2_ahead": bool(self.rec["expected_received"][-1] > self.rec["expected_received_nl1"][-1]),
            "risk_realised_total": float(sum(w.get("risk_realised", 0.0) for w in self.windows)),
            "messages_tube_bound": self._tube_bound(cfg.D1 if loop is None else loop.d_safe),
        }

    def _tube_bound(self, d_safe: float) -> float:
        """``p max P`` over ``[d_safe, d_safe + 2 D2]`` (1 m grid) summed over the sample instants.

        The most messages a USV kept at ``d >= d_safe`` can expect; exact for a decreasing
        reception ``P`` (the paper's, where the maximum is ``P(d_safe)``).
        """
        grid = d_safe + np.arange(0.0, 2.0 * self.cfg.D2 + 1.0)
        best = float(np.max(np.asarray(self.cfg.reception(grid), dtype=float)))
        return float(self.cfg.p * best * self.sample_steps.size)

    # -- the whole run ----------------------------------------------------------------------------
    def segments(self) -> list[tuple[int, int, int, bool]]:
        """``(first step, end, window, planned)``: alignment, the K windows, then to the final instant.

        ``window`` is -1 before ``t0``; the last segment includes the final instant ``n_steps``.
        """
        n, i_t0, W, K = self.n_steps, self.i_t0, self.win_steps, self.cfg.K
        out = [(0, i_t0, -1, False)] if i_t0 > 0 else []
        out += [(i_t0 + k * W, min(i_t0 + (k + 1) * W, n), k, True) for k in range(K) if i_t0 + k * W < n]
        out.append((min(i_t0 + K * W, n), n + 1, out[-1][2], False))
        return out

    def run(self, progress: Callable[[float], None] | None = None) -> None:
        """Integrate every segment in time order, planning each window at its first step.

        ``progress`` is called with the fraction of the steps done after each segment.
        """
        win: _Window | None = None
        for a, b, k, planned in self.segments():
            ol = self.steer(a, b)
            if planned:
                rx, ry, rz = self.state.xs - ol["xa"][0], self.state.ys - ol["ya"][0], self.zs - ol["za"][0]
                s, cross, d = separation(rx, ry, rz, self.c0, self.s0)
                win = self.plan_window(k, a, s, cross, rz, d)
            us = self.drive(a, b, ol, win, planned)
            self.record(a, ol, us, win, planned)
            if planned:
                self.window_steps += b - a
                self.close_window(us["d"], us["d_next"])
            if progress is not None:
                progress(min(1.0, b / (self.n_steps + 1)))


def simulate(
    config: ScenarioConfig,
    seed: int = 0,
    *,
    planner: str = "exact",
    n_e: int = 5,
    N_e: int = 5,
    planner_options: dict[str, Any] | None = None,
    progress: Callable[[float], None] | None = None,
) -> SimulationResult:
    """Simulate the AUV under NL1 and the USV under NL2 (and the NL1-only baseline).

    Parameters
    ----------
    config : ScenarioConfig
        From :func:`optnav.scenario` (every field overridable).
    seed : int, default 0
        Seeds the disturbances and the message realisation (independent streams).
    planner : str, default "exact"
        The window planner, any key of :data:`optnav.METHODS` (``"exact"``, ``"brute"``,
        ``"continuous"``, or a method registered with :func:`optnav.register_method`); every
        window is planned by :func:`optnav.solve`.
    n_e, N_e : int, default 5
        The discrete class (eqs. 11-12), passed to methods of the ``"discrete"`` family only.
    planner_options : dict, optional
        Further options of the method (e.g. ``{"tol": 1e-6}`` for ``"continuous"``).
    progress : callable, optional
        Called with the fraction of the run done (0-1) after each segment (the alignment
        phase, each window, the final instant): progress for long runs.

    Notes
    -----
    The per-window budget is ``config.eps_policy``; ``eps_policy="joint:<total>"``
    (:class:`optnav.simulation.mission.JointBudget`) plans the remaining windows as one profile
    and gives each window its share of a mission budget (docs/simulation.md section 13). With
    ``config.closed_loop = ClosedLoopConfig(estimation=True)`` the USV knows the AUV only from
    the received messages and the modem's range (a Kalman filter, the paper's Remark 3): each
    window is planned from the estimate and its record carries ``reserve_estimation`` and
    ``eps_target`` (what the USV steers to; the window's ``eps_used`` is that plus the reserve).

    Returns
    -------
    SimulationResult
        Table every ``record_dt`` seconds, full-resolution traces (``n_steps + 1`` values),
        per-window records and the summary statistics.

    Raises
    ------
    InvalidParameterError
        For an invalid configuration or seed, or a planner that is not registered (the
        message lists the registered methods).
    """
    if not isinstance(config, ScenarioConfig):
        raise InvalidParameterError("config", config, "must be a ScenarioConfig (use optnav.scenario(k))")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidParameterError("seed", seed, "must be a non-negative integer")
    wall0, cpu0 = time.perf_counter(), time.thread_time()
    run = _Run(config, int(seed), _check_planner(planner), n_e, N_e, dict(planner_options or {}))
    run.run(progress)
    stats = run.summarise(run.count_messages())
    stats["seconds"] = time.perf_counter() - wall0
    stats["cpu_seconds"] = time.thread_time() - cpu0  # this thread's CPU: robust to the machine's load
    t_tr = np.arange(0, run.n_steps + 1, run.trace_stride, dtype=float) * run.dt
    traces: dict[str, FloatArray] = {"t": t_tr}
    traces.update((k, run.traces[k]) for k in ("theta_auv", "theta_usv", "d", "D_plan"))
    return SimulationResult(
        config=config,
        seed=int(seed),
        planner=run.planner,
        columns=run.rec,
        windows=run.windows,
        stats=stats,
        notes=run.notes,
        traces=traces,
    )
