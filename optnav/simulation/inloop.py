"""The closed loop's integrator for one window (see :mod:`optnav.simulation.feedback`).

:class:`ClosedLoop` replaces the open-loop NL2 of :meth:`optnav.simulation.closed_loop._Run.drive`
inside the windows when ``ScenarioConfig.closed_loop`` is set, with the laws of
:mod:`optnav.navigation` (LOS guidance, the heading-aware NL2, the barrier filter, the Kalman
estimate of the AUV). Without estimation the steps between two re-plan instants run in the
compiled kernel :func:`optnav.simulation._kernels.window_steps` (re-planning stays in Python);
with it, in the scalar Python loop :meth:`ClosedLoop.drive_python`, the kernel's reference.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from optnav.navigation.control import heading_rate
from optnav.navigation.estimation import AuvEstimator
from optnav.navigation.guidance import los_heading, nl2_speed_heading
from optnav.navigation.safety import barrier_speed_bounds, filter_speed
from optnav.simulation import _kernels
from optnav.simulation._kernels import PAR, new_out, window_steps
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
    def drive(self, a: int, b: int, ol: dict[str, list[float]], win: Any) -> dict[str, Any]:
        """The closed loop over steps ``a .. b-1`` of window ``win`` (same outputs as ``_Run.drive``).

        Without estimation the steps between re-plan instants run in the compiled kernel
        :func:`optnav.simulation._kernels.window_steps` (:meth:`drive_compiled`); with it, or
        with ``OPTNAV_PYTHON_LOOP=1`` in the environment, in the scalar Python loop
        :meth:`drive_python`. Both give the same outputs up to floating-point rounding.
        """
        if self.est is None and not _kernels.PYTHON_LOOP:
            return self.drive_compiled(a, b, ol, win)
        return self.drive_python(a, b, ol, win)

    def _par(self, win: Any) -> np.ndarray:
        """The constants of :func:`window_steps` (order :data:`PAR`) for this run."""
        run, cl, cfg = self.run, self.cl, self.run.cfg
        vals = {
            "dt": run.dt, "n": run.n_steps, "v": run.v, "th0": run.theta0, "c0": run.c0, "s0": run.s0,
            "h": cfg.h, "V_lo": run.V_lo, "V_hi": run.V_hi, "W_s": cfg.usv.W_max, "phi": cfg.boundary_layer,
            "kfb": cl.feedback_gain, "gamma": cl.barrier_gain, "beta": self.beta,
            "los": 0.0 if cl.lookahead is None else 1.0,
            "L": 1.0 if cl.lookahead is None else cl.lookahead, "cross_ref": cl.cross_ref,
            "max_angle": cl.max_angle, "safety": 1.0 if cl.safety else 0.0, "d_safe": self.d_safe,
            "retreating": 0.0, "zs": run.zs,
        }
        return np.array([float(vals[k]) for k in PAR])

    def drive_compiled(self, a: int, b: int, ol: dict[str, list[float]], win: Any) -> dict[str, Any]:
        """:meth:`drive_python` with the steps between re-plan instants in the compiled kernel."""
        run, cl, cfg = self.run, self.cl, self.run.cfg
        st, dt, m = run.state, run.dt, b - a
        if cfg.boundary_layer < 0 or not math.isfinite(cfg.boundary_layer):
            heading_rate(0.0, 0.0, 1.0, cfg.boundary_layer)  # the typed error of the Python law
        wu = run.noise.segment(a, b)[1]
        arr = {k: np.asarray(ol[k], dtype=float) for k in ("xa", "ya", "za", "tha", "dv")}
        none = np.zeros(0)
        wu0, wu1, wu2 = (np.asarray(wu[c], dtype=float) for c in range(3)) if wu is not None else (none,) * 3
        ths2 = st.ths2 if st.ths2 == st.ths2 else float(ol["ths"][0])
        state = np.array([st.xs, st.ys, ths2, st.w_r, st.vs_act])
        eps_w = run.windows[-1].get("eps_target", run.windows[-1].get("eps_used", math.nan))
        eps_w = math.inf if eps_w != eps_w else eps_w
        rp = self.replanner
        w0 = run.windows[-1]
        rp.retreating = w0.get("eps_planned", math.inf) <= w0.get("r_min", -math.inf) * (1 + 1e-9)
        par = self._par(win)
        out = new_out(m)
        j0 = a - win.start
        rs = self.replan_steps  # local steps k with replan_due(j0 + k, rs), then m
        due = ([] if rs <= 0 else list(range(max(1, -(-j0 // rs)) * rs - j0, m, rs))) + [m]
        spent, sat_steps, bar_steps, replans, k, k_end = 0.0, 0, 0, 0, 0, m
        zs, last = run.zs, run.n_steps - a  # local index of the final step (recorded, not integrated)
        while k < min(m, last + 1):
            if k > 0 or due[0] == 0:  # a re-plan instant: measure, maybe re-plan
                rx, ry, rz = state[0] - arr["xa"][k], state[1] - arr["ya"][k], zs - arr["za"][k]
                d_m = math.sqrt(rx * rx + ry * ry + rz * rz)
                off = abs(d_m - win.D[j0 + k])
                if cl.replan_tolerance == 0.0 or rp.retreating or off > cl.replan_tolerance:
                    self._replan(win, j0 + k, d_m, eps_w - spent)
                    replans += 1
            k1 = next(x for x in due if x > k)
            par[PAR.index("retreating")] = 1.0 if rp.retreating else 0.0
            k_end, s1, b1 = window_steps(
                k, k1, a, j0, par, state, arr["xa"], arr["ya"], arr["za"], arr["tha"], arr["dv"],
                wu0, wu1, wu2, wu is not None, win.D, win.e, out,
            )
            sat_steps += s1
            bar_steps += b1
            stepped = out[8, k : min(k1, last)]
            if stepped.size:  # spent += dt C(d_m) step by step (cumsum keeps the loop's order)
                spent = float(np.cumsum(np.concatenate(([spent], dt * self._risk_rates(stepped))))[-1])
            k = k_end
        keys = ("d", "xs", "ys", "v_usv", "v_cmd", "sat", "ths", "d_next")
        res: dict[str, Any] = {key: out[r, :k_end] for r, key in enumerate(keys)}
        res["sat"] = res["sat"] != 0.0
        res["d_next"] = out[7, : min(k_end, last)]
        st.xs, st.ys, st.ths2, st.w_r, st.vs_act = (float(x) for x in state)
        run.sat_steps += sat_steps
        self.barrier_steps += bar_steps
        run.windows[-1].update(replans=replans, barrier_seconds=bar_steps * dt, risk_measured=spent)
        return res

    def _risk_rates(self, d: np.ndarray) -> np.ndarray:
        """:func:`risk_rate` of every distance in ``d`` (m), 1/s."""
        cfg = self.run.cfg
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(d > 0, np.asarray(cfg.risk(np.where(d > 0, d, 1.0)), dtype=float), math.inf)
        return np.where(d >= cfg.D2, 0.0, r)

    def drive_python(self, a: int, b: int, ol: dict[str, list[float]], win: Any) -> dict[str, list[Any]]:
        """The closed loop over steps ``a .. b-1`` in scalar Python (the reference of the kernel)."""
        run, cl = self.run, self.cl
        cfg, st, dt, n, v, zs = run.cfg, run.state, run.dt, run.n_steps, run.v, run.zs
        c0, s0, th0, h = run.c0, run.s0, run.theta0, cfg.h
        V_lo, V_hi, W_s, phi = run.V_lo, run.V_hi, cfg.usv.W_max, cfg.boundary_layer
        kfb, gamma, beta, L = cl.feedback_gain, cl.barrier_gain, self.beta, cl.lookahead
        D_l, e_l, est = win.D_list, win.e_list, self.est
        wu = run.noise.segment(a, b)[1]
        xa_l, ya_l, za_l, tha_l, dv_l = (
            np.asarray(ol[k], dtype=float).tolist() for k in ("xa", "ya", "za", "tha", "dv")
        )
        keys = ("d", "xs", "ys", "v_usv", "v_cmd", "sat", "d_next", "ths")
        out: dict[str, list[Any]] = {k: [] for k in keys}
        xs, ys, w_r = st.xs, st.ys, st.w_r
        ths2 = st.ths2 if st.ths2 == st.ths2 else float(ol["ths"][0])
        eps_w = run.windows[-1].get("eps_target", run.windows[-1].get("eps_used", math.nan))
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
