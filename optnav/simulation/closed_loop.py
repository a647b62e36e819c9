"""Closed-loop simulation of NL1/NL2 over consecutive planning windows (section 5 of the paper).

Timeline (as in the paper): from ``t = 0`` both vehicles steer to the common heading ``theta0``
with the sliding-mode laws (8) and (10) while cruising at the AUV's speed; at ``t0`` and then
every ``T`` seconds (``K`` windows) the USV measures the distance ``d``, chooses the window's
risk budget ``eps`` (:mod:`optnav.budget`), plans ``D(t)`` with the chosen planner and applies
NL2 (eq. 15) so that ``dd/dt = dD/dt``. Messages: at every sample instant
``t0 + k*delta`` (``k = 0..K*N``, each instant counted once even where two windows meet) the
AUV transmits with probability ``p`` and the USV receives with probability ``P(d)``.

The NL1-only baseline of Figure 7 (the USV matches the AUV's course and speed, no distance
control) is simulated as its own closed loop, in the same run, under the same disturbance
realisation and the same random numbers for transmission and reception (common random
numbers: a message the baseline receives at a larger distance the NL2 USV receives too).

Integration is explicit Euler with a fixed step ``dt``; the loop is plain scalar Python over
pre-drawn noise, which is what keeps a 520 s run at ``dt = 0.01`` (52,000 steps, two
closed loops) around a second.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
import warnings
from typing import Any

import numpy as np

from optnav._types import FloatArray
from optnav.errors import InfeasibleError, InvalidParameterError
from optnav.navigation.ratebound import SpeedRateBound
from optnav.navigation.tracking import SpeedTracker
from optnav.plan import Plan
from optnav.problem import DistanceProblem
from optnav.simulation.budget import risk_range
from optnav.simulation.scenarios import ScenarioConfig

__all__ = ["COLUMNS", "PLANNERS", "SimulationResult", "simulate"]


#: Planner names accepted by :func:`simulate`.
PLANNERS = ("exact", "brute", "continuous")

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
        The planner actually used (``"brute"`` when ``"exact"`` was asked but is unavailable).
    columns : dict of str to (M,) ndarray
        The recorded table (every ``record_dt`` seconds), keys :data:`COLUMNS`.
    windows : list of dict
        Per window: start time, measured ``d0``, ``rho``, risk range, ``eps`` asked and used,
        plan value and risk, realised risk, planner status, seconds, notes.
    stats : dict
        Full-resolution statistics (see :meth:`summary`).
    notes : list of str
        Fallbacks and other remarks.
    traces : dict of str to (n_steps + 1,) ndarray
        Full-resolution traces at every integrator step: ``t``, ``theta_auv``, ``theta_usv``
        (rad), ``d``, ``D_plan`` (m). The recorded table can alias the sign law's two-step
        chattering; these cannot.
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
        """Write :meth:`to_frame` as CSV, atomically."""
        from optnav.io import atomic_write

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


def _resolve_planner(planner: str, notes: list[str]) -> str:
    from optnav.solvers.discrete import DISCRETE_METHODS

    if planner not in PLANNERS:
        raise InvalidParameterError("planner", planner, f"must be one of {list(PLANNERS)}")
    if planner == "exact" and "exact" not in DISCRETE_METHODS:
        notes.append(
            "planner 'exact' is not available in this build (optnav.discrete.exact missing); "
            "used the complete search 'brute', which returns the same optimum"
        )
        warnings.warn(notes[-1], RuntimeWarning, stacklevel=3)
        return "brute"
    if planner == "continuous":
        try:
            from optnav.solvers.continuous import solve_continuous  # type: ignore[attr-defined,unused-ignore]  # noqa: F401
        except ImportError as exc:
            raise InvalidParameterError(
                "planner",
                planner,
                "is not available in this build (optnav.continuous.solve_continuous missing)",
            ) from exc
    return planner


def _solve(problem: DistanceProblem, planner: str, n_e: int, N_e: int, options: dict[str, Any]) -> Plan:
    if planner == "continuous":
        from optnav.solvers.continuous import solve_continuous  # type: ignore[attr-defined,unused-ignore]

        plan: Plan = solve_continuous(problem, **options)
        return plan
    from optnav.solvers.discrete import solve_discrete

    return solve_discrete(problem, n_e, N_e, method=planner, **options)


def _plan_window(
    problem: DistanceProblem, planner: str, n_e: int, N_e: int, options: dict[str, Any]
) -> tuple[Plan, float, str]:
    """Plan one window; an infeasible budget is raised to the class's smallest risk."""
    try:
        return _solve(problem, planner, n_e, N_e, options), problem.eps, ""
    except InfeasibleError as exc:
        if not math.isfinite(exc.min_risk):
            raise
        eps = exc.min_risk * (1 + 1e-9) + 1e-15
        plan = _solve(problem.replace(eps=eps), planner, n_e, N_e, options)
        return plan, eps, f"eps={problem.eps:.6g} infeasible in the class, raised to its min risk {eps:.6g}"


def _noise(
    rng: np.random.Generator, var: tuple[float, ...] | float, n_hold: int, hold: int, n_steps: int
) -> list[list[float]] | None:
    """Zero-order-hold white noise: ``n_hold`` N(0, var) samples, each held ``hold`` steps."""
    v = np.atleast_1d(np.asarray(var, dtype=float))
    if not np.any(v > 0):
        return None
    samples = rng.standard_normal((n_hold, v.size)) * np.sqrt(v)
    per_step = np.repeat(samples, hold, axis=0)[:n_steps]
    return [per_step[:, j].tolist() for j in range(v.size)]


def simulate(
    config: ScenarioConfig,
    seed: int = 0,
    *,
    planner: str = "exact",
    n_e: int = 5,
    N_e: int = 5,
    planner_options: dict[str, Any] | None = None,
) -> SimulationResult:
    """Simulate the AUV under NL1 and the USV under NL2 (and the NL1-only baseline).

    Parameters
    ----------
    config : ScenarioConfig
        From :func:`optnav.scenario` (every field overridable).
    seed : int, default 0
        Seeds the disturbances and the message realisation (independent streams).
    planner : {"exact", "brute", "continuous"}
        Window planner: the exact discrete solver, the paper's complete search, or the
        continuous optimiser (``n_e``, ``N_e`` ignored). ``"exact"`` falls back to ``"brute"``
        (same optimum, slower) when it is not installed, with a note and a warning.
    n_e, N_e : int, default 5
        The discrete class (eqs. 11-12).
    planner_options : dict, optional
        Passed to the planner (e.g. ``{"tol": 1e-6}`` for ``"continuous"``).

    Returns
    -------
    SimulationResult

    Raises
    ------
    InvalidParameterError
        For an invalid configuration, planner or seed.
    """
    if not isinstance(config, ScenarioConfig):
        raise InvalidParameterError("config", config, "must be a ScenarioConfig (use optnav.scenario(k))")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidParameterError("seed", seed, "must be a non-negative integer")
    wall0 = time.perf_counter()
    notes: list[str] = []
    planner = _resolve_planner(planner, notes)
    options = dict(planner_options or {})
    cfg = config
    dt = cfg.dt
    n_steps = round(cfg.duration / dt)
    i_t0 = round(cfg.t0 / dt)
    win_steps = round(cfg.T / dt)
    delta_steps = round(cfg.T / cfg.N / dt)
    rec_every = round(cfg.record_dt / dt)
    theta0 = math.radians(cfg.theta0_deg)
    c0, s0_ = math.cos(theta0), math.sin(theta0)
    two_pi = 2.0 * math.pi

    noise_seq, msg_seq = np.random.SeedSequence(int(seed)).spawn(2)
    noise_rng = np.random.default_rng(noise_seq)
    msg_rng = np.random.default_rng(msg_seq)
    hold = round(cfg.noise_period / dt)
    n_hold = n_steps // hold + 2
    wa = _noise(noise_rng, cfg.auv_noise_var, n_hold, hold, n_steps)
    wu = _noise(noise_rng, cfg.usv_noise_var, n_hold, hold, n_steps)
    wm = _noise(noise_rng, cfg.usv_speed_noise_var, n_hold, hold, n_steps)
    n_samples = cfg.K * cfg.N + 1
    u_tx = msg_rng.random(n_samples)
    u_rx = msg_rng.random(n_samples)

    # vehicle limits and initial states
    W_a, W_s = cfg.auv.W_max, cfg.usv.W_max
    V_lo, V_hi = cfg.usv.speed_range
    Zlo, Zhi = -cfg.auv.Z_max, -cfg.auv.Z_min
    v = cfg.auv_speed
    phi = cfg.boundary_layer
    kfb = cfg.distance_feedback
    xa, ya, za = cfg.auv_position
    tha = math.radians(cfg.auv_heading_deg)
    xs, ys, zs = cfg.usv_position
    ths = math.radians(cfg.usv_heading_deg)
    xb, yb, thb = xs, ys, ths
    vs_act = v if cfg.usv_speed is None else cfg.usv_speed
    v_align = vs_act
    wave_a, wave_w, wave_p = cfg.wave_amplitude, cfg.wave_frequency, cfg.wave_phase

    tracker = SpeedTracker(cfg.tracking, V_lo, V_hi) if cfg.tracking is not None else None
    a_step = cfg.tracking.a_max * dt if cfg.tracking is not None else math.inf
    tau_steps = round(cfg.tracking.tau / dt) if cfg.tracking is not None else 0
    u_target = vs_act

    n_rec = n_steps // rec_every + 1
    rec = {k: np.full(n_rec, np.nan) for k in COLUMNS}
    d_full = np.empty(n_steps + 1)
    tha_full = np.empty(n_steps + 1)
    ths_full = np.empty(n_steps + 1)
    dplan_full = np.full(n_steps + 1, np.nan)
    sat_steps = 0
    sat_steps_nl1 = 0
    exp_nl2 = exp_nl1 = 0.0
    got_nl2 = got_nl1 = 0
    windows: list[dict[str, Any]] = []
    spent: list[float] = []
    plan_seconds = 0.0
    P = cfg.reception
    sample_k = 0
    window = -1
    eps_now = math.nan
    D_steps: list[float] = []
    e_steps: list[float] = []
    risk_acc = 0.0
    risk_model = cfg.risk
    D2 = cfg.D2
    rho_w, side_w = 0.0, 1.0
    v_cmd = vs_act
    e_now = math.nan
    D_now = math.nan
    sat_flag = False

    for i in range(n_steps + 1):
        # -- measurement of the NL2 geometry (3-D, along/across theta0) -----------------------
        rx, ry, rz = xs - xa, ys - ya, zs - za
        s_al = rx * c0 + ry * s0_
        cr = -rx * s0_ + ry * c0
        d = math.sqrt(rx * rx + ry * ry + rz * rz)
        bx, by = xb - xa, yb - ya
        d_b = math.sqrt(bx * bx + by * by + rz * rz)
        d_full[i] = d
        tha_full[i] = tha
        ths_full[i] = ths

        # -- window start: measure, budget, plan -------------------------------------------------
        if i >= i_t0 and (i - i_t0) % win_steps == 0 and (i - i_t0) // win_steps < cfg.K:
            if window >= 0:
                spent.append(risk_acc)
                windows[-1]["risk_realised"] = risk_acc
            window = (i - i_t0) // win_steps
            risk_acc = 0.0
            rho_w = math.hypot(cr, rz)
            side_w = 1.0 if s_al >= 0 else -1.0
            tp = time.perf_counter()
            info: dict[str, Any] = {
                "window": window,
                "t_start": i * dt,
                "d0": d,
                "rho": rho_w,
                "side": int(side_w),
            }
            if d < cfg.D1:
                # noise pushed d below D1: no plan can start there; retreat at full rate
                local = np.arange(win_steps + 1) * dt
                D_arr = d + cfg.h * local
                info.update(
                    eps=math.nan,
                    eps_used=math.nan,
                    r_min=math.nan,
                    r_max=math.nan,
                    plan_value=math.nan,
                    plan_risk=math.nan,
                    status="retreat",
                    note=f"measured d={d:.3f} < D1: retreat at +h",
                )
                notes.append(f"window {window}: {info['note']}")
                eps_now = math.nan
            else:
                rb = None
                if cfg.speed_feasible:
                    rb = SpeedRateBound(
                        V_max=V_hi, V_min=V_lo, v=v, rho=rho_w, side=int(side_w), margin=cfg.rate_margin
                    )
                base = DistanceProblem(
                    d0=d,
                    T=cfg.T,
                    N=cfg.N,
                    D1=cfg.D1,
                    D2=cfg.D2,
                    h=cfg.h,
                    eps=1.0,
                    reception=cfg.reception,
                    risk=cfg.risk,
                    rate_bound=rb,
                )
                r_min, r_max = risk_range(base)
                eps_now = float(cfg.eps_policy.choose(window, cfg.K, r_min, r_max, spent))
                plan, eps_used, note = _plan_window(base.replace(eps=eps_now), planner, n_e, N_e, options)
                plan.verify()
                local = np.arange(win_steps + 1) * dt
                D_arr = np.interp(local, plan.knot_times, plan.knot_values)
                info.update(
                    eps=eps_now,
                    eps_used=eps_used,
                    r_min=r_min,
                    r_max=r_max,
                    plan_value=plan.value,
                    plan_risk=plan.risk,
                    status=str(plan.status),
                    method=plan.method,
                    note=note,
                    rates=None if plan.rates is None else [float(x) for x in plan.rates],
                )
                if note:
                    notes.append(f"window {window}: {note}")
            info["plan_seconds"] = time.perf_counter() - tp
            plan_seconds += info["plan_seconds"]
            windows.append(info)
            D_np = np.asarray(D_arr, dtype=float)
            e_np = np.diff(D_np) / dt
            D_steps = D_np.tolist()
            e_steps = e_np.tolist()
            j0 = i

        in_window = window >= 0 and i < n_steps and i - i_t0 < cfg.K * win_steps
        if window >= 0:
            jl = i - j0
            D_now = D_steps[jl] if jl < len(D_steps) else D_steps[-1]
            dplan_full[i] = D_now

        # -- messages at the sample instants ---------------------------------------------------
        if i >= i_t0 and (i - i_t0) % delta_steps == 0 and sample_k < n_samples:
            p_nl2 = float(P(d)) if d > 0 else 1.0
            p_nl1 = float(P(d_b)) if d_b > 0 else 1.0
            exp_nl2 += cfg.p * p_nl2
            exp_nl1 += cfg.p * p_nl1
            if u_tx[sample_k] < cfg.p:
                got_nl2 += u_rx[sample_k] < p_nl2
                got_nl1 += u_rx[sample_k] < p_nl1
            sample_k += 1

        # -- controls --------------------------------------------------------------------------
        err = (tha - theta0 + math.pi) % two_pi - math.pi
        if phi > 0:
            om_a = -W_a * max(-1.0, min(1.0, err / phi))
        else:
            om_a = -W_a if err > 0 else (W_a if err < 0 else 0.0)
        err = (ths - theta0 + math.pi) % two_pi - math.pi
        if phi > 0:
            om_s = -W_s * max(-1.0, min(1.0, err / phi))
        else:
            om_s = -W_s if err > 0 else (W_s if err < 0 else 0.0)
        err = (thb - theta0 + math.pi) % two_pi - math.pi
        if phi > 0:
            om_b = -W_s * max(-1.0, min(1.0, err / phi))
        else:
            om_b = -W_s if err > 0 else (W_s if err < 0 else 0.0)

        if in_window:
            e_now = e_steps[jl]
            # NL2 (eq. 15); with distance_feedback > 0 the rate also corrects the drift D - d
            e_cmd = e_now + kfb * (D_now - d) if kfb > 0 else e_now
            if e_cmd == 0.0:
                v_cmd = v
            elif abs(s_al) > 1e-9:
                v_cmd = v + e_cmd * d / s_al
            else:
                v_cmd = math.copysign(math.inf, e_cmd * side_w)
        else:
            e_now = math.nan if window < 0 else 0.0
            v_cmd = v_align if window < 0 else v
        sat_flag = not (V_lo <= v_cmd <= V_hi)
        v_sat = min(max(v_cmd, V_lo), V_hi)
        if in_window and sat_flag:
            sat_steps += 1

        if tracker is not None:
            if in_window and (i - i_t0) % tau_steps == 0:
                H = tracker.config.horizon
                jj = np.minimum(jl + np.arange(1, H + 1) * tau_steps, win_steps)
                D_h = D_np[jj]
                e_h = e_np[np.minimum(jj, win_steps - 1)]
                side_now = 1.0 if s_al >= 0 else -1.0
                abs_ref = np.sqrt(np.maximum(D_h * D_h - rho_w * rho_w, 0.0))
                s_ref = side_now * abs_ref
                with np.errstate(divide="ignore", invalid="ignore"):
                    vc = np.where(abs_ref > 1e-6, v + e_h * D_h / s_ref, v + e_h * side_now * 1e6)
                    cap = np.where(abs_ref > 1e-6, cfg.h * D_h / abs_ref, 1e6)
                d_lim = cfg.D1 + tracker.config.d1_margin
                s_min = math.sqrt(max(d_lim * d_lim - rho_w * rho_w, 0.0))
                u_target = tracker.command(vs_act, v, s_al, s_ref, vc, s_min=s_min, rate_cap=cap)
            elif not in_window:
                u_target = v_sat
            vs_act += max(-a_step, min(a_step, u_target - vs_act))
        else:
            vs_act = v_sat

        # -- disturbances on the speeds ----------------------------------------------------------
        t = i * dt
        dv = wave_a * math.sin(wave_w * t + wave_p) if wave_a > 0 else 0.0
        if wu is not None and i < n_steps:
            dv += wu[3][i]
        if wm is not None and i < n_steps:
            dv += wm[0][i]
        vs_eff = vs_act + dv
        vb_cmd = v if window >= 0 else v_align
        vb_eff = vb_cmd + dv
        if not (V_lo <= vb_cmd <= V_hi):
            sat_steps_nl1 += in_window

        # -- record ------------------------------------------------------------------------------
        if i % rec_every == 0:
            r = i // rec_every
            rec["t"][r] = t
            rec["x_auv"][r], rec["y_auv"][r], rec["z_auv"][r] = xa, ya, za
            rec["theta_auv"][r], rec["v_auv"][r] = tha, v
            rec["x_usv"][r], rec["y_usv"][r], rec["theta_usv"][r] = xs, ys, ths
            rec["v_usv"][r], rec["v_cmd"][r], rec["saturated"][r] = vs_eff, v_cmd, float(sat_flag)
            rec["d"][r], rec["D_plan"][r] = d, D_now if window >= 0 else math.nan
            rec["e"][r] = e_now if in_window else (e_steps[-1] if window >= 0 else math.nan)
            rec["eps"][r] = eps_now
            rec["expected_received"][r], rec["expected_received_nl1"][r] = exp_nl2, exp_nl1
            rec["received"][r], rec["received_nl1"][r] = got_nl2, got_nl1
            rec["window"][r] = window
            rec["x_usv_nl1"][r], rec["y_usv_nl1"][r], rec["theta_usv_nl1"][r] = xb, yb, thb
            rec["v_usv_nl1"][r], rec["d_nl1"][r] = vb_eff, d_b
        if i == n_steps:
            break

        # -- realised risk of the window (trapezoid over the step) ---------------------------------
        if in_window:
            risk_acc += 0.5 * dt * (float(risk_model(d)) if d < D2 else 0.0)

        # -- Euler step ------------------------------------------------------------------------
        ca, sa = math.cos(tha), math.sin(tha)
        cs, ss = math.cos(ths), math.sin(ths)
        cb, sb = math.cos(thb), math.sin(thb)
        if wa is not None:
            xa += (v * ca + wa[0][i]) * dt
            ya += (v * sa + wa[1][i]) * dt
            tha += (om_a + wa[2][i]) * dt
            za = min(max(za - wa[3][i] * dt, Zlo), Zhi)  # depth noise; eq. (2) kept by depth holding
        else:
            xa += v * ca * dt
            ya += v * sa * dt
            tha += om_a * dt
        if wu is not None:
            n0, n1, n2 = wu[0][i], wu[1][i], wu[2][i]
            xs += (vs_eff * cs + n0) * dt
            ys += (vs_eff * ss + n1) * dt
            ths += (om_s + n2) * dt
            xb += (vb_eff * cb + n0) * dt
            yb += (vb_eff * sb + n1) * dt
            thb += (om_b + n2) * dt
        else:
            xs += vs_eff * cs * dt
            ys += vs_eff * ss * dt
            ths += om_s * dt
            xb += vb_eff * cb * dt
            yb += vb_eff * sb * dt
            thb += om_b * dt
        if in_window:
            # the other half of the trapezoid, at the new distance
            nx, ny = xs - xa, ys - ya
            dn = math.sqrt(nx * nx + ny * ny + (zs - za) ** 2)
            risk_acc += 0.5 * dt * (float(risk_model(dn)) if dn < D2 else 0.0)

    if window >= 0:
        spent.append(risk_acc)
        windows[-1]["risk_realised"] = risk_acc

    # -- full-resolution statistics -------------------------------------------------------------------
    lo, hi = i_t0, i_t0 + cfg.K * win_steps
    dw = d_full[lo : hi + 1]
    rate = np.diff(dw) / dt
    trk = np.abs(d_full[lo : hi + 1] - dplan_full[lo : hi + 1])
    tcol = rec["t"]

    def settle(theta: FloatArray) -> float:
        # first time the heading error is within HEADING_TOL_DEG (inf if never)
        errd = np.degrees(np.abs(wrap_angle_arr(theta - theta0)))
        good = np.nonzero(errd <= HEADING_TOL_DEG)[0]
        return float(tcol[good[0]]) if good.size else math.inf

    def max_err(theta: FloatArray) -> float:
        after = tcol >= cfg.t0
        return float(np.max(np.degrees(np.abs(wrap_angle_arr(theta[after] - theta0)))))

    stats: dict[str, Any] = {
        "messages_expected_nl1_nl2": exp_nl2,
        "messages_expected_nl1": exp_nl1,
        "messages_received_nl1_nl2": int(got_nl2),
        "messages_received_nl1": int(got_nl1),
        "message_gain": exp_nl2 / exp_nl1 - 1.0 if exp_nl1 > 0 else math.nan,
        "min_distance": float(dw.min()),
        "max_distance": float(dw.max()),
        "min_distance_nl1": float(np.nanmin(rec["d_nl1"][tcol >= cfg.t0])),
        "d_start": float(dw[0]),
        "d_end": float(dw[-1]),
        "max_abs_rate": float(np.max(np.abs(rate))) if rate.size else 0.0,
        "time_saturated": sat_steps * dt,
        "time_saturated_nl1": sat_steps_nl1 * dt,
        "tracking_error_max": float(np.max(trk)),
        "tracking_error_rms": float(np.sqrt(np.mean(trk * trk))),
        "heading_settle_auv": settle(rec["theta_auv"]),
        "heading_settle_usv": settle(rec["theta_usv"]),
        "heading_error_max_auv": max_err(rec["theta_auv"]),
        "heading_error_max_usv": max_err(rec["theta_usv"]),
        "depth_min": float(-np.nanmax(rec["z_auv"])),
        "depth_max": float(-np.nanmin(rec["z_auv"])),
        "planning_seconds": plan_seconds,
        "n_steps": n_steps,
        "dt": dt,
        "finite": bool(
            all(
                np.all(np.isfinite(rec[k]))
                for k in ("x_auv", "y_auv", "z_auv", "x_usv", "y_usv", "d", "v_usv", "expected_received")
            )
        ),
    }
    if tracker is not None:
        stats["tracking_qp"] = tracker.stats()
    stats["seconds"] = time.perf_counter() - wall0
    traces = {
        "t": np.arange(n_steps + 1) * dt,
        "theta_auv": tha_full,
        "theta_usv": ths_full,
        "d": d_full,
        "D_plan": dplan_full,
    }
    return SimulationResult(
        config=cfg,
        seed=int(seed),
        planner=planner,
        columns=rec,
        windows=windows,
        stats=stats,
        notes=notes,
        traces=traces,
    )


def wrap_angle_arr(a: FloatArray) -> FloatArray:
    """Wrap angles to ``[-pi, pi)`` (vectorised helper)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi
