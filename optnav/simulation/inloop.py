"""The closed loop's integrator for one window (see :mod:`optnav.simulation.feedback`).

:class:`ClosedLoop` replaces the open-loop NL2 of :meth:`optnav.simulation.closed_loop._Run.drive`
inside the windows when ``ScenarioConfig.closed_loop`` is set. It is plain scalar Python, like
the rest of the Euler loop, and calls the laws of :mod:`optnav.navigation` (LOS guidance, the
heading-aware NL2, the barrier filter, the Kalman estimate of the AUV).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from optnav.navigation.control import heading_rate
from optnav.navigation.estimation import AuvEstimator
from optnav.navigation.guidance import los_heading, nl2_speed_heading
from optnav.navigation.safety import barrier_speed_bounds, filter_speed
from optnav.simulation.feedback import Replanner, clip, replan_due, risk_rate, safety_margin, sample_knots

__all__ = ["ClosedLoop"]

#: Quantile of the estimation error added to the barrier when the USV uses its estimate.
EST_Z = 3.0


class ClosedLoop:
    """Replanning, feedback, guidance, barrier and estimation of one simulation run.

    Parameters
    ----------
    run : _Run
        The simulation it belongs to (its constants, state and window records).
    seed : int
        The run's seed (the estimation's range noise is its third stream).
    """

    def __init__(self, run: Any, seed: int) -> None:
        cfg = run.cfg
        self.run, self.cl = run, cfg.closed_loop
        self.d_safe = cfg.D1 + (safety_margin(cfg) if self.cl.safety else 0.0)
        self.replanner = Replanner(cfg, run.planner, run.options, self.d_safe)
        period = self.cl.replan_period
        self.replan_steps = 0 if period is None else round(period / cfg.dt)
        tau = self.cl.observer_tau
        if tau is None:
            tau = 3 * cfg.dt if cfg.noise_period is not None else 2.0
        self.beta = 0.0 if (tau <= 0 or self.cl.estimation) else min(1.0, cfg.dt / tau)
        self.est: AuvEstimator | None = None
        self.est_step = 0
        self.barrier_steps = 0
        if self.cl.estimation:
            xa, ya, za = cfg.auv_position
            q = cfg.noise_hold
            self.est = AuvEstimator(
                xa, ya, za, math.radians(cfg.auv_heading_deg), cfg.auv_speed, run.theta0, cfg.auv.W_max,
                cfg.auv_noise_var[0] * q, cfg.auv_noise_var[1] * q, self.cl.position_std, self.cl.range_std,
            )
            rng = np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(3)[2])
            self.range_noise = rng.standard_normal(cfg.K * cfg.N + 1) * self.cl.range_std

    # -- estimation ---------------------------------------------------------------------------
    def _sense(
        self, i: int, xa: float, ya: float, za: float, tha: float, xs: float, ys: float, d: float
    ) -> None:
        """Advance the estimate to step ``i`` and fuse a message received there (true ``d``, m)."""
        est, run = self.est, self.run
        assert est is not None
        while self.est_step < i:
            est.predict(run.dt)
            self.est_step += 1
        off = i - run.i_t0
        if off < 0 or off % run.delta_steps:
            return
        kk = off // run.delta_steps
        if kk >= len(run.noise.u_tx):
            return
        p_rx = float(run.cfg.reception(d)) if d > 0 else 1.0
        if run.noise.u_tx[kk] < run.cfg.p and run.noise.u_rx[kk] < p_rx:
            est.message(xa, ya, za, tha)
            est.range(xs, ys, run.zs, d + float(self.range_noise[kk]))

    # -- replanning ---------------------------------------------------------------------------
    def _replan(self, win: Any, j: int, d_m: float, eps_left: float) -> None:
        """Re-plan steps ``j..W`` of ``win`` from ``d_m`` (m) with ``eps_left`` of its budget."""
        run, cfg = self.run, self.run.cfg
        W, dt = run.win_steps, run.dt
        t_rem = (W - j) * dt
        n_rem = round(cfg.N * (W - j) / W)
        eps_rem = eps_left - self.replanner.reserve(t_rem, d_m)
        prev = np.asarray(win.D_list[j :: run.delta_steps], dtype=float)
        knots = self.replanner.replan(d_m, t_rem, n_rem, eps_rem, prev)
        new = sample_knots(knots, dt, W - j)
        rates = np.diff(new) / dt
        win.D_list[j:] = new
        win.e_list[j:] = rates.tolist()
        win.D[j:] = new
        win.e[j:] = rates

    # -- the window ---------------------------------------------------------------------------
    def drive(self, a: int, b: int, ol: dict[str, list[float]], win: Any) -> dict[str, list[Any]]:
        """The closed loop over steps ``a .. b-1`` of window ``win`` (same outputs as ``_Run.drive``)."""
        run, cl = self.run, self.cl
        cfg, st, dt, n, v, zs = run.cfg, run.state, run.dt, run.n_steps, run.v, run.zs
        c0, s0, th0, h = run.c0, run.s0, run.theta0, cfg.h
        V_lo, V_hi, W_s, phi = run.V_lo, run.V_hi, cfg.usv.W_max, cfg.boundary_layer
        kfb, gamma, beta, L = cl.feedback_gain, cl.barrier_gain, self.beta, cl.lookahead
        D_l, e_l, est = win.D_list, win.e_list, self.est
        wu = run.noise.segment(a, b)[1]
        xa_l, ya_l, za_l, tha_l, dv_l = (ol[k] for k in ("xa", "ya", "za", "tha", "dv"))
        keys = ("d", "xs", "ys", "v_usv", "v_cmd", "sat", "d_next", "ths")
        out: dict[str, list[Any]] = {k: [] for k in keys}
        xs, ys, w_r = st.xs, st.ys, st.w_r
        ths2 = st.ths2 if st.ths2 == st.ths2 else ol["ths"][0]
        eps_w = run.windows[-1].get("eps_used", math.nan)
        eps_w = math.inf if eps_w != eps_w else eps_w
        spent, sat_steps, bar_steps, replans = 0.0, 0, 0, 0
        free = (-math.inf, math.inf)
        rp = self.replanner
        w0 = run.windows[-1]
        rp.retreating = w0.get("eps_planned", math.inf) <= w0.get("r_min", -math.inf) * (1 + 1e-9)
        for k in range(b - a):
            i = a + k
            j = i - win.start
            xa, ya, za = xa_l[k], ya_l[k], za_l[k]
            d = math.sqrt((xs - xa) ** 2 + (ys - ya) ** 2 + (zs - za) ** 2)
            d_safe = self.d_safe
            if est is not None:
                self._sense(i, xa, ya, za, tha_l[k], xs, ys, d)
                xa, ya, za = est.x, est.y, est.z
            rx, ry, rz = xs - xa, ys - ya, zs - za
            d_m = math.sqrt(rx * rx + ry * ry + rz * rz)
            if est is not None:
                d_safe += EST_Z * est.radial_std(rx / d_m, ry / d_m)
            if replan_due(j, self.replan_steps) and (
                cl.replan_tolerance == 0.0 or rp.retreating or abs(d_m - D_l[j]) > cl.replan_tolerance
            ):
                self._replan(win, j, d_m, eps_w - spent)
                replans += 1
            e_cmd = clip(e_l[j] + kfb * (D_l[j] - d_m), -h, h)
            psi = th0 if L is None else los_heading(-rx * s0 + ry * c0, th0, L, cl.cross_ref, cl.max_angle)
            cs, ss = math.cos(ths2), math.sin(ths2)
            tha = tha_l[k] if est is None else est.theta
            ca, sa = math.cos(tha), math.sin(tha)
            q, qa = (rx * cs + ry * ss) / d_m, (rx * ca + ry * sa) / d_m
            if rp.retreating:  # the risk governor: open at full authority
                v_nom = V_hi if q > 0.0 else V_lo
            else:
                v_nom = nl2_speed_heading(rx, ry, d_m, v, ca, sa, cs, ss, e_cmd, w_r)
            lo, hi = barrier_speed_bounds(q, qa, v, d_m, d_safe, gamma, w_r) if cl.safety else free
            v_f, active = filter_speed(v_nom, lo, hi, V_lo, V_hi)
            vs_eff = v_f + dv_l[k]
            out["d"].append(d)
            out["xs"].append(xs)
            out["ys"].append(ys)
            out["v_usv"].append(vs_eff)
            out["v_cmd"].append(v_nom)
            out["sat"].append(not (V_lo <= v_nom <= V_hi))
            out["ths"].append(ths2)
            if i == n:
                break
            om = heading_rate(ths2, psi, W_s, phi)
            if wu is not None:
                xs += (vs_eff * cs + wu[0][k]) * dt
                ys += (vs_eff * ss + wu[1][k]) * dt
                ths2 += (om + wu[2][k]) * dt
            else:
                xs += vs_eff * cs * dt
                ys += vs_eff * ss * dt
                ths2 += om * dt
            spent += dt * risk_rate(d_m, cfg.D2, cfg.risk)
            sat_steps += out["sat"][-1]
            bar_steps += active
            nx, ny, nz = xs - xa_l[k + 1], ys - ya_l[k + 1], zs - za_l[k + 1]
            d_next = math.sqrt(nx * nx + ny * ny + nz * nz)
            out["d_next"].append(d_next)
            if beta > 0.0:
                w_r += beta * ((d_next - d) / dt - (q * v_f - v * qa) - w_r)
        st.xs, st.ys, st.ths2, st.w_r, st.vs_act = xs, ys, ths2, w_r, v_f
        run.sat_steps += sat_steps
        self.barrier_steps += bar_steps
        run.windows[-1].update(replans=replans, barrier_seconds=bar_steps * dt, risk_measured=spent)
        return out
